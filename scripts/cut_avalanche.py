"""Find and classify the avalanche that the `validate` long run cuts at max_steps.

The scene is the one of ``tests/test_extremes.py::test_long_run_no_overlap_growth_no_drift``,
built exactly as the test builds it: ``EngineParams(Lx=12, Ly=40, N=60, R=1.5,
delta=0.1, epsilon=1e-6, max_steps=10^5)``, ``MeasureSpec(displacements=True)``,
``Engine(p, seed)``, ``deposit(N)``, ``open_hole()``, then avalanches.  The state
before each avalanche is kept (``Engine.state_dict``); the first avalanche with
``truncated = 1`` is re-run from that state with a ``Trace`` and classified per
time step: moves, grains that left, the largest and median move length, the
pile's height, and whether the configuration (all positions, bit for bit) or
the set of moving grains recurs.

    python scripts/cut_avalanche.py                       # seed 17, 10^5 avalanches
    python scripts/cut_avalanche.py --seed 18 --max-avalanches 50000
    python scripts/cut_avalanche.py --png /tmp/cut.png    # moves and rho per step
    python scripts/cut_avalanche.py --save-state /tmp/cut.npz   # the state before the cut one
    python scripts/cut_avalanche.py --from-state /tmp/cut.npz   # classify that avalanche again

``--max-steps`` changes ``dynamics.max_steps`` (10^5 in the test).  A cut
avalanche that is re-run with the same parameters must give the same record;
the script checks that.  Exit status 0 whether or not an avalanche was cut.

``--tree DIR`` loads the ``granclog`` package of another checkout instead (a
folder holding it, e.g. ``mkdir /tmp/old && git archive 72b98bf granclog | tar -x -C /tmp/old``),
to look at the avalanche of an older engine.  An engine without ``Trace``
(before it existed) is re-run one time step at a time instead: the saved state,
``max_steps = 1``, ``avalanche()`` for the arch break and the first step, then
the old engine's own continuation ``_run(break_arch=False, all_candidates=False)``
for each further step (its random numbers hang on global counters, so the
steps are those of the single run; the script checks the end positions
against it).  Per step it then sees the record (moves, rho) and the positions,
so a move length is a grain's displacement in that step.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
import warnings

import numpy as np

if "--tree" in sys.argv:                      # before granclog is imported
    sys.path.insert(0, sys.argv[sys.argv.index("--tree") + 1])

from granclog.engine import Engine, EngineParams, MeasureSpec  # noqa: E402
from granclog.engine.invariants import hanging_grains  # noqa: E402
from granclog.engine.space_np import min_image  # noqa: E402
from granclog.errors import EngineError  # noqa: E402

try:
    from granclog.engine import Trace  # noqa: E402
except ImportError:                           # an engine older than the Trace
    Trace = None

def scene(max_steps: int) -> tuple[EngineParams, MeasureSpec]:
    """The parameters of the test: ``small(N=60, Lx=12.0, Ly=40.0, R=1.5)``."""
    p = EngineParams(Lx=12.0, Ly=40.0, N=60, R=1.5, delta=0.1, epsilon=1e-6,
                     max_steps=max_steps)
    return p, MeasureSpec(displacements=True)


def find_cut(seed: int, n_av: int, max_steps: int, run_all: bool = False):
    """Run the test's protocol to the first cut avalanche (``run_all``: through all ``n_av``).

    Returns (p, meas, index of the first cut or None, the state before it, its
    record, rhos, durations, indices of all cut avalanches seen, CPU seconds).
    """
    p, meas = scene(max_steps)
    e = Engine(p, seed, meas)
    e.deposit(p.N)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        e.open_hole()
        rhos = np.zeros(n_av, dtype=np.int64)
        durs = np.zeros(n_av, dtype=np.int64)
        t0 = time.process_time()
        first = (None, None, None)
        cuts = []
        for k in range(n_av):
            st = e.state_dict()
            try:
                rec = e.avalanche()
            except EngineError as err:       # reported, not analysed: the re-run fails alike
                print(f"seed {seed}: avalanche #{k + 1} stopped the engine: {err}")
                rhos, durs = rhos[:k], durs[:k]
                break
            rhos[k], durs[k] = rec.rho, rec.duration
            if rec.truncated:
                cuts.append(k)
                if first[0] is None:
                    first = (k, st, rec)
                if not run_all:
                    return (p, meas, *first, rhos[:k + 1], durs[:k + 1], cuts,
                            time.process_time() - t0)
    return p, meas, *first, rhos, durs, cuts, time.process_time() - t0


def per_step(p: EngineParams, st: dict, tr: Trace):
    """Replay the trace from the saved positions; one row per time step.

    Returns a dict of arrays indexed by time step (0 = the arch break):
    moves, left, max_move, median_move, height (highest centre after the step),
    last_seen (the latest earlier step with bit-identical positions after it, or -1),
    set_seen (the earlier step with the same sorted set of moving grains, or -1),
    and the list of moving-grain sets.
    """
    pos = np.array(st["positions"], dtype=np.float64)
    Lx = p.Lx
    step, grain, kind, xy = tr.step, tr.grain, tr.kind, tr.xy
    nsteps = int(step[-1]) + 1 if len(step) else 0
    bounds = np.searchsorted(step, np.arange(nsteps + 1))
    rows = _Rows(nsteps)
    for s in range(nsteps):
        a, b = bounds[s], bounds[s + 1]
        g, kd, w = grain[a:b], kind[a:b], xy[a:b]
        mv = kd == Trace.MOVE
        gm = g[mv]
        if len(np.unique(g)) == len(g):          # every grain once: vectorised
            d = w[mv] - pos[gm]
            d[:, 0] = min_image(d[:, 0], Lx)
            lens = np.hypot(d[:, 0], d[:, 1])
            pos[gm] = w[mv]
            rd = kd == Trace.REDEPOSIT
            pos[g[rd]] = w[rd]
        else:                                    # a grain appears twice: in order
            lens = []
            for gi, ki, wi in zip(g, kd, w):
                if ki == Trace.MOVE:
                    dx = float(min_image(wi[0] - pos[gi, 0], Lx))
                    lens.append(math.hypot(dx, wi[1] - pos[gi, 1]))
                    pos[gi] = wi
                elif ki == Trace.REDEPOSIT:
                    pos[gi] = wi
            lens = np.array(lens)
        rows.record(s, mv.sum(), (kd == Trace.LEAVE).sum(), lens, pos, np.unique(gm))
    out = rows.out
    out["sets"] = rows.sets
    return out, pos


class _Rows:
    """The per-step rows of :func:`per_step` and :func:`per_step_stepping`."""

    def __init__(self, n: int):
        self.out = {k: np.zeros(n, dtype=np.int64) for k in ("moves", "left")}
        self.out.update({k: np.full(n, -1, dtype=np.int64) for k in ("last_seen", "set_seen")})
        self.out.update({k: np.zeros(n) for k in ("max_move", "median_move", "min_move", "height")})
        self.seen_pos: dict[bytes, int] = {}
        self.seen_set: dict[bytes, int] = {}
        self.sets = []

    def record(self, s: int, moves: int, left: int, lens, pos, moving) -> None:
        """Step ``s``: its moves, exits, move lengths, positions after it and moving grains."""
        out = self.out
        out["moves"][s] = moves
        out["left"][s] = left
        out["max_move"][s] = lens.max() if len(lens) else 0.0
        out["median_move"][s] = np.median(lens) if len(lens) else 0.0
        out["min_move"][s] = lens.min() if len(lens) else 0.0
        out["height"][s] = pos[:, 1].max()
        key = pos.tobytes()
        out["last_seen"][s] = self.seen_pos.get(key, -1)
        self.seen_pos[key] = s
        self.sets.append(moving)
        skey = moving.tobytes()
        out["set_seen"][s] = self.seen_set.get(skey, -1)
        self.seen_set[skey] = s

    def truncate(self, n: int) -> None:
        for k in self.out:
            self.out[k] = self.out[k][:n]


def per_step_stepping(p: EngineParams, seed: int, meas, st: dict, nsteps: int):
    """The same rows as :func:`per_step`, for an engine without ``Trace``.

    Returns (rows, end positions).
    """
    from dataclasses import replace
    e = Engine.from_state(replace(p, max_steps=1), seed, meas, st)
    pos = np.array(st["positions"], dtype=np.float64)
    rows = _Rows(nsteps + 1)
    big = p.delta * (1 + 1e-9)                # one move is at most delta: more is a re-deposit
    for s in range(1, nsteps + 1):
        rec = e.avalanche() if s == 1 else e._run(break_arch=False, all_candidates=False)
        new = e.positions
        d = new - pos
        d[:, 0] = min_image(d[:, 0], p.Lx)
        dl = np.hypot(d[:, 0], d[:, 1])
        moving = np.flatnonzero((dl > 0) & (dl <= big))
        lens = dl[moving]
        pos = new.copy()
        left = rec.rho - (1 if s == 1 else 0)   # step 1 carries the deleted foot
        rows.record(s, rec.moves, left, lens, pos, moving)
        if not rec.truncated:
            rows.truncate(s + 1)
            break
    out = rows.out
    out["left"][0] = 1
    out["height"][0] = np.asarray(st["positions"])[:, 1].max()
    out["sets"] = [np.zeros(0, dtype=np.int64)] + rows.sets
    return out, pos


def window_summary(o, a, b, eta, eps):
    sl = slice(a, b)
    mv, lf = o["moves"][sl], o["left"][sl]
    mx, md = o["max_move"][sl], o["median_move"][sl]
    act = mv > 0
    n = b - a
    line = (f"  steps {a:>6}-{b - 1:<6}: moves/step {mv.mean():7.2f}, "
            f"left {lf.sum():5d} ({lf.sum() / max(n, 1) * 1000:6.2f} per 1000 steps), "
            f"steps with a move {act.sum()}/{n}")
    if act.any():
        line += (f"\n{'':22}max move: median {np.median(mx[act]):.3g}, largest {mx[act].max():.3g}; "
                 f"median move: median {np.median(md[act]):.3g} "
                 f"(eta = {eta:.3g}, eps = {eps:.3g}, delta = 0.1); "
                 f"smallest move {o['min_move'][sl][act].min():.3g}; "
                 f"height {o['height'][sl].min():.3f}..{o['height'][sl].max():.3f}")
    print(line)


def analyse(p, meas, seed, st, rec, label, args) -> None:
    """Re-run the avalanche of ``st`` with a trace and print its classification."""
    e2 = Engine.from_state(p, seed, meas, st)
    eta = e2.grid_info()["eta"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        if Trace is not None:
            tr = Trace(capacity=1 << 20)
            rec2 = e2.avalanche(tr)
            o, pos_end = per_step(p, st, tr)
            how = f"Trace of {len(tr)} entries"
        else:
            rec2 = e2.avalanche()
            o, pos_end = per_step_stepping(p, seed, meas, st, p.max_steps)
            how = "one time step at a time (no Trace in this engine)"
    if rec is not None:
        assert rec2 == rec, f"re-run differs: {rec2} vs {rec}"
    assert np.array_equal(pos_end, e2.positions), "the per-step replay does not end at the engine's positions"
    ns = len(o["moves"])
    print(f"  re-run from the saved state: {rec2}")
    print(f"  {'identical record, ' if rec is not None else ''}replay ends at the engine's positions; "
          f"{how}, {ns} time steps (0 = arch break)")
    r = p.radius
    h0 = hanging_grains(np.asarray(st["positions"]), p.Lx, r, p.R, p.edge, p.epsilon, eta)
    print(f"  grains hanging in the saved state (brute force): {h0.tolist()}")

    ev = np.flatnonzero(o["left"][1:]) + 1
    lf = o["left"]
    print(f"  grains left: {lf.sum()} (rho {rec2.rho}) in {len(ev) + 1} exit steps"
          f"{f'; last exit at step {int(ev[-1])}' if len(ev) else ''}")
    if len(ev) > 1:
        gaps = np.diff(ev)
        print(f"  steps between exits: median {np.median(gaps):.0f}, min {gaps.min()}, max {gaps.max()}; "
              f"grains per exit step: mean {lf[ev].mean():.2f}, max {lf[ev].max()} "
              f"(more than 1: re-deposits that fell straight through the hole)")
    edges = sorted(set([1, min(1000, ns), min(10_000, ns), max(ns // 2, 1), ns]))
    for a, b in zip(edges[:-1], edges[1:]):
        if b > a:
            window_summary(o, a, b, eta, p.epsilon)
    rec_pos = np.flatnonzero(o["last_seen"] >= 0)
    if len(rec_pos):
        per = rec_pos - o["last_seen"][rec_pos]
        vals, cnt = np.unique(per, return_counts=True)
        top = ", ".join(f"{v} ({c}x)" for v, c in sorted(zip(vals, cnt), key=lambda t: -t[1])[:3])
        print(f"  positions recur bit for bit: first at step {int(rec_pos[0])} (= step "
              f"{int(o['last_seen'][rec_pos[0]])}); {len(rec_pos)} of {ns} steps repeat an earlier "
              f"configuration; commonest gaps to its last occurrence: {top}")
    else:
        print("  positions never recur bit for bit")
    tail = o["sets"][max(ns - 1000, 1):]
    uniq = {t.tobytes() for t in tail}
    moved_tail = sorted(set(np.concatenate(tail).tolist())) if tail else []
    print(f"  moving-grain sets in the last {len(tail)} steps: {len(uniq)} distinct, "
          f"over grains {moved_tail}")
    moved_any = np.unique(np.concatenate(o["sets"][1:])) if ns > 1 else np.array([], dtype=int)
    print(f"  grains that moved at all: {len(moved_any)} of {p.N}; pile height (highest centre) "
          f"{o['height'].min():.3f}..{o['height'].max():.3f}")
    if rec2.truncated:
        still = np.setdiff1d(np.arange(p.N), moved_tail)
        hs = np.intersect1d(hanging_grains(pos_end, p.Lx, r, p.R, p.edge, p.epsilon, eta), still)
        print(f"  at the cut, grains that did not move in the last 1000 steps yet hang: {hs.tolist()}")
        for g in hs:                          # what a version-1 fall took for an obstacle
            dx = min_image(pos_end[:, 0] - pos_end[g, 0], p.Lx)
            dy = pos_end[:, 1] - pos_end[g, 1]
            side = np.flatnonzero((np.abs(dy) <= eta) & (np.abs(np.hypot(dx, dy) - 2 * r) <= p.epsilon))
            side = side[side != g]
            print(f"    grain {g} at ({pos_end[g, 0]:.4f}, {pos_end[g, 1]:.4f}): neighbours at its own "
                  f"height (|dy| <= eta): "
                  + ", ".join(f"{j} (|dx| - 2r = {abs(dx[j]) - 2 * r:.2g}, dy = {dy[j]:.2g})" for j in side))

    late = slice(ns // 2, ns)
    act = o["moves"][late] > 0
    if not rec2.truncated:
        verdict = "CLOGGED (not cut)"
    elif o["left"][late].sum() > 0:
        verdict = "FLOW: grains keep leaving in the second half"
    elif len(rec_pos):
        verdict = "CREEPING CYCLE: no exits in the second half, positions recur"
    else:
        verdict = "CREEP: no exits in the second half, no recurrence"
    if act.any():
        verdict += f" (median largest move {np.median(o['max_move'][late][act]):.3g})"
    print(f"  verdict: {verdict}")

    if args.png:
        import matplotlib
        matplotlib.use("Agg")
        from matplotlib.figure import Figure
        fig = Figure(figsize=(8, 7))
        ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
        st_ = np.arange(ns)
        ax1.plot(st_, o["moves"], lw=0.4)
        ax1.set_ylabel("moves per step")
        ax2.plot(st_, np.cumsum(o["left"]), lw=0.8)
        ax2.set_ylabel("rho (grains left so far)")
        mx = np.where(o["max_move"] > 0, o["max_move"], np.nan)
        ax3.semilogy(st_, mx, lw=0.4, label="largest move")
        ax3.axhline(eta, color="k", ls=":", lw=0.8, label="eta")
        ax3.axhline(p.epsilon, color="r", ls=":", lw=0.8, label="epsilon")
        ax3.set_ylabel("move length")
        ax3.set_xlabel("time step in the avalanche")
        ax3.legend(fontsize=7)
        fig.suptitle(f"{label}: N = 60, Lx = 12, R = 1.5")
        fig.savefig(args.png, dpi=90)
        print(f"  plot: {args.png}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=17)
    ap.add_argument("--max-avalanches", type=int, default=100_000)
    ap.add_argument("--max-steps", type=int, default=100_000)
    ap.add_argument("--png", help="save a plot of moves, rho and move length per time step here")
    ap.add_argument("--save-state", help="save the state before the cut avalanche (npz)")
    ap.add_argument("--from-state", help="skip the search: re-run and classify the avalanche "
                                         "that starts from this saved state (npz of --save-state)")
    ap.add_argument("--all", action="store_true",
                    help="run all --max-avalanches and count every cut one (the first is analysed)")
    ap.add_argument("--tree", help="load granclog from this folder (an older checkout)")
    args = ap.parse_args(argv)
    if args.tree:
        import granclog
        print(f"granclog loaded from {granclog.__file__}")

    if args.from_state:
        z = np.load(args.from_state)
        st = {k: z[k] for k in z.files if k not in ("seed", "max_steps")}
        p, meas = scene(args.max_steps)
        print(f"state {args.from_state} (seed {args.seed}), max_steps = {args.max_steps}")
        analyse(p, meas, args.seed, st, None, f"from {args.from_state}", args)
        return 0

    p, meas, k, st, rec, rhos, durs, cuts, cpu = find_cut(args.seed, args.max_avalanches,
                                                          args.max_steps, args.all)
    n = len(rhos)
    print(f"seed {args.seed}: {n} avalanches after the opening flow in {cpu:.1f} s CPU; "
          f"<rho> = {rhos.mean():.3f}, max rho {rhos.max()}, max duration {durs.max()}")
    if args.all:
        print(f"  cut at max_steps: {len(cuts)} of {n}: " + ", ".join(f"#{c + 1}" for c in cuts))
    if k is not None:
        ok = durs < args.max_steps
        print(f"  longest avalanches not cut: {np.sort(durs[ok])[-3:][::-1].tolist()} steps")
    if k is None:
        big = np.argsort(durs)[-3:][::-1]
        print(f"  none cut at max_steps = {args.max_steps}; longest: "
              + ", ".join(f"#{i + 1} ({durs[i]} steps, rho {rhos[i]})" for i in big))
        return 0
    print(f"  avalanche #{k + 1} (the opening flow is #0) cut: {rec}")
    if args.save_state:
        np.savez(args.save_state, seed=args.seed, max_steps=args.max_steps, **st)
        print(f"  state before it saved to {args.save_state}")
    analyse(p, meas, args.seed, st, rec, f"seed {args.seed}, avalanche #{k + 1}", args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
