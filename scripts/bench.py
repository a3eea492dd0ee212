"""granclog benchmark: the reference `sweep` scheduler and the `active` one,
side by side in one process, on the same steady-state scene; then a scaling
series. Speed is only ever quoted as measured here, never asserted in tests.

    python scripts/bench.py                 # main scene + scaling series
    python scripts/bench.py --quick         # smaller, for a smoke test
    python scripts/bench.py --json out.json --plot docs/figures/bench_scaling.png

Figures (CPU time of this process, time.process_time, so that a loaded
machine inflates them less than wall time; medians over repeats):
  avalanches/s, moves per avalanche, grain checks (visits) per move,
  ns per move, deposition in grains/s, peak memory (max RSS), and the
  first-call compile time (measured in a child process with an empty cache).

``--breakdown`` adds where a visit's time goes: snapshots of the candidates
at random steps of real avalanches, whose neighbour search (geometry.gather)
and move rule (geometry.grain_update) are then timed alone, class by class.

``--against TREE`` runs the engine of another checkout (a folder holding its
``granclog/`` package, e.g. ``git worktree add /tmp/m1 <commit>``), loaded
under another name, alternately with this one from the same saved state of
the main scene (3 rounds), and reports the per-round ratios: what a change of
the model costs per move. ``--check`` times ``dynamics.check`` (the invariant
check after every avalanche, and the all-pairs brute force) against the
avalanches of the main scene.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import replace

import numba
import numpy as np

from granclog.engine import grid
from granclog.engine import geometry as geo
from granclog.engine import kparams as kp
from granclog.engine import Engine, EngineParams
from granclog.runner import protocol


def steady_engine(N, Lx, Ly, R, schedule="active", seed=1, burnin=50, delta=0.1):
    p = EngineParams(Lx=Lx, Ly=Ly, N=N, R=R, delta=delta, schedule=schedule)
    e = Engine(p, seed)
    t = time.process_time()
    e.deposit(N)
    dep = time.process_time() - t
    for _ in protocol.burn_in(e, burnin):
        pass
    return e, N / dep if dep > 0 else float("inf")


def run_once(params, seed, spec, state, n_av):
    """n_av avalanches from `state` with `params`: speed and work figures."""
    eng = Engine.from_state(params, seed, spec, state)
    c0 = eng.counters
    t = time.process_time()
    recs = [eng.avalanche() for _ in range(n_av)]
    dt = time.process_time() - t
    c1 = eng.counters
    moves = c1["moves"] - c0["moves"]
    visits = c1["visits"] - c0["visits"]
    return {"av_per_s": n_av / dt, "moves_per_av": moves / n_av,
            "checks_per_move": visits / max(moves, 1),
            "ns_per_move": dt / max(moves, 1) * 1e9,
            "s_per_av": dt / n_av, "rho": float(np.mean([r.rho for r in recs])),
            "records": [tuple(r) for r in recs], "final": eng.positions.copy()}


def medians(rows):
    return {k: statistics.median(r[k] for r in rows) for k in rows[0] if k not in ("records", "final")}


def measure(e, n_av):
    """The figures of n_av avalanches from the state of e (e itself is left as it is)."""
    return medians([run_once(e.params, e.seed, e.measure, e.state_dict(), n_av)])


def measure_pair(e, n_av, rounds=3):
    """The reference sweep and the active scheduler on the same state of e,
    alternating (sweep, active) `rounds` times, so that each ratio compares
    two runs made one after the other. Medians, the per-round ratios, and
    whether every run gave the same records and final positions."""
    state = e.state_dict()
    p_sw = replace(e.params, schedule="sweep")
    p_act = replace(e.params, schedule="active")
    sw, act = [], []
    for _ in range(rounds):
        sw.append(run_once(p_sw, e.seed, e.measure, state, n_av))
        act.append(run_once(p_act, e.seed, e.measure, state, n_av))
    ref = act[0]
    same = all(r["records"] == ref["records"] and np.array_equal(r["final"], ref["final"])
               for r in sw + act)
    ratios = [a_["av_per_s"] / s_["av_per_s"] for s_, a_ in zip(sw, act)]
    return medians(sw), medians(act), ratios, same


def other_engine(tree):
    """The ``granclog.engine`` module of another checkout, imported as ``granclog_other``."""
    import importlib
    import shutil
    from pathlib import Path

    d = tempfile.mkdtemp()
    shutil.copytree(Path(tree) / "granclog", Path(d) / "granclog_other")
    sys.path.insert(0, d)
    return importlib.import_module("granclog_other.engine")


def measure_against(e, other, n_av, rounds=3):
    """This engine and another checkout's (module ``other``) on the same state of
    e, alternating (other, this) ``rounds`` times. Returns the medians of each and
    the per-round ratios of ns per move and of avalanches per second (this / other)."""
    state = e.state_dict()
    p = e.params
    po = other.EngineParams(**{f: getattr(p, f) for f in p.__dataclass_fields__
                               if f in other.EngineParams.__dataclass_fields__})   # an older tree may lack eta
    mo = other.MeasureSpec(**{f: getattr(e.measure, f) for f in e.measure.__dataclass_fields__})
    this, theirs = [], []
    other.Engine.from_state(po, e.seed, mo, state).avalanche()   # compile or load its kernels
    for _ in range(rounds):
        eo = other.Engine.from_state(po, e.seed, mo, state)
        c0 = eo.counters
        t = time.process_time()
        recs = [eo.avalanche() for _ in range(n_av)]
        dt = time.process_time() - t
        moves = eo.counters["moves"] - c0["moves"]
        theirs.append({"av_per_s": n_av / dt, "moves_per_av": moves / n_av,
                       "ns_per_move": dt / max(moves, 1) * 1e9,
                       "rho": float(np.mean([r.rho for r in recs]))})
        this.append(run_once(p, e.seed, e.measure, state, n_av))
    ns = [a_["ns_per_move"] / b_["ns_per_move"] for a_, b_ in zip(this, theirs)]
    av = [a_["av_per_s"] / b_["av_per_s"] for a_, b_ in zip(this, theirs)]
    return medians(this), medians(theirs), ns, av


def check_cost(e, n_av, brute_every=1000):
    """CPU time of dynamics.check against the avalanches it follows, on the state of e."""
    eng = Engine.from_state(e.params, e.seed, e.measure, e.state_dict())
    eng.violation(brute_force=True)          # compile or load the check kernel
    t_av = t_chk = t_brute = 0.0
    for _ in range(n_av):
        t = time.process_time()
        eng.avalanche()
        t_av += time.process_time() - t
        t = time.process_time()
        assert eng.violation() is None
        t_chk += time.process_time() - t
    for _ in range(3):
        t = time.process_time()
        assert eng.violation(brute_force=True) is None
        t_brute += (time.process_time() - t) / 3
    per_av = t_av / n_av
    return {"s_per_av": per_av, "check_s": t_chk / n_av, "brute_s": t_brute,
            "overhead": (t_chk / n_av + t_brute / brute_every) / per_av}


def compile_time():
    """First-call time with an empty numba cache (compile) and with a warm one (load)."""
    code = ("import time; t=time.perf_counter();"
            "from granclog.engine import Engine, EngineParams;"
            "e=Engine(EngineParams(Lx=20,Ly=40,N=50,R=1.0),1); e.deposit(50); e.open_hole(); e.avalanche();"
            "print(time.perf_counter()-t)")
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d)
        cold = float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                    text=True, check=True).stdout)
        warm = float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                    text=True, check=True).stdout)
    return cold, warm


@numba.njit
def _time_gathers(pts, skip, cells, fp, ip, reach, bj, bdx, by, reps):
    tot = 0
    for _ in range(reps):
        for k in range(pts.shape[0]):
            tot += geo.gather(skip[k], pts[k, 0], pts[k, 1], cells, fp, ip, reach, bj, bdx, by)
    return tot


@numba.njit
def _time_updates(pts, cnt, bdx, by, fp, ip, delta, status, reps):
    """grain_update on each stored neighbour buffer (rows of bdx, by)."""
    acc = 0.0
    for _ in range(reps):
        for k in range(pts.shape[0]):
            st, nx, ny = geo.grain_update(pts[k, 0], pts[k, 1], bdx[k], by[k], cnt[k], fp, ip, delta)
            status[k] = st
            acc += nx
    return acc


@numba.njit
def _snapshot_buffers(cand, pos, cells, fp, ip, reach, bj, bdx, by, cnt):
    for m in range(cand.size):
        j = cand[m]
        cnt[m] = geo.gather(j, pos[j, 0], pos[j, 1], cells, fp, ip, reach, bj[m], bdx[m], by[m])


def _per_call_ns(fn, args, n, repeats=5):
    """Median CPU ns per item of fn(*args, reps) over n items, with reps
    chosen for at least 2 x 10^5 calls per timing."""
    reps = max(1, -(-200000 // max(n, 1)))
    fn(*args, 1)
    best = []
    for _ in range(repeats):
        t = time.process_time()
        fn(*args, reps)
        best.append((time.process_time() - t) / (reps * n) * 1e9)
    return statistics.median(best)


def breakdown(e, n_snap=40, seed=7):
    """Where a visit's time goes, on the state of e: the candidates at the
    start of a random step (uniform over its duration) of each of n_snap
    successive avalanches, the avalanche truncated there; their neighbour
    searches and move rules timed alone, by the class of the result. Returns
    a dict of figures."""
    rng = np.random.default_rng(seed)
    state = e.state_dict()
    p = e.params
    pts, skip, bufs = [], [], []
    reach_g = float(e.fp[kp.GATHER])
    for _ in range(n_snap):
        nxt = Engine.from_state(p, e.seed, e.measure, state)
        duration = nxt.avalanche().duration
        if duration >= 1:
            s = int(rng.integers(1, duration + 1))
            cut = Engine.from_state(replace(p, max_steps=s), e.seed, e.measure, state)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                cut.avalanche()
            cand = cut.state_dict()["candidates"]
            m = cand.size
            bj = np.empty((m, grid.NBUF), dtype=np.int64)
            bdx, by = np.empty((m, grid.NBUF)), np.empty((m, grid.NBUF))
            cnt = np.empty(m, dtype=np.int64)
            _snapshot_buffers(cand, cut.positions, cut.arrays.cells, cut.fp, cut.ip, reach_g, bj, bdx, by, cnt)
            # the gathers are timed on this snapshot's own grid
            pts.append(cut.positions[cand])
            skip.append(cand)
            bufs.append((bdx, by, cnt, cut.arrays.cells.copy()))
        state = nxt.state_dict()
    n = sum(len(c) for c in skip)
    if n == 0:
        raise RuntimeError("breakdown: no avalanche of this scene lasted a step")
    t_gather = sum(_per_call_ns(_time_gathers, (pt, sk, b[3], e.fp, e.ip, reach_g, np.empty(grid.NBUF, np.int64),
                                                 np.empty(grid.NBUF), np.empty(grid.NBUF)), len(sk)) * len(sk)
                   for pt, sk, b in zip(pts, skip, bufs)) / n
    P = np.concatenate(pts)
    CNT = np.concatenate([b[2] for b in bufs])
    cmax = max(int(CNT.max()), 1)
    BDX = np.ascontiguousarray(np.concatenate([b[0] for b in bufs])[:, :cmax])
    BY = np.ascontiguousarray(np.concatenate([b[1] for b in bufs])[:, :cmax])
    delta = float(p.delta)
    status = np.empty(n, dtype=np.int64)
    _time_updates(P, CNT, BDX, BY, e.fp, e.ip, delta, status, 1)
    cap = 5000   # rows timed at once, so that the buffers stay in the L2 cache as in the real loop

    def update_ns(sel):
        sel = rng.permutation(sel)[:cap]
        return _per_call_ns(_time_updates, (P[sel], CNT[sel], BDX[sel], BY[sel], e.fp, e.ip, delta,
                                            np.empty(sel.size, dtype=np.int64)), sel.size)
    classes = {}
    for code, name in enumerate(geo.ST_NAMES):
        sel = np.nonzero(status == code)[0]
        if sel.size:
            classes[name] = {"fraction": sel.size / n, "ns_per_visit": update_ns(sel)}
    return {"visits": n, "neighbours_per_visit": float(CNT.mean()), "gather_ns": t_gather,
            "update_ns": update_ns(np.arange(n)), "classes": classes}


def plot_scaling(rows, path):
    """ns per move and time per avalanche against N (taller piles) and Lx (wider bins)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for kind, ax, xkey in (("N", axes[0], "N"), ("Lx", axes[1], "Lx")):
        rr = [r for r in rows if r["series"] == kind]
        if not rr:
            continue
        xs = [r[xkey] for r in rr]
        ax.loglog(xs, [r["ns_per_move"] for r in rr], "o-", label="ns per move")
        ax.loglog(xs, [r["s_per_av"] * 1e6 for r in rr], "s--", label="µs per avalanche")
        ax.set_xticks(xs, [f"{v:g}" for v in xs])
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("N (Lx = 50, taller piles)" if kind == "N" else "Lx (Ly = 100, N = 40 Lx)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("cost (active scheduler)")
    axes[0].set_title("taller piles")
    axes[1].set_title("wider bins")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    print(f"plot: {path}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--avalanches", type=int, default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--plot", default=None)
    ap.add_argument("--no-scaling", action="store_true")
    ap.add_argument("--series", choices=["N", "Lx", "both"], default="both",
                    help="which scaling series to run")
    ap.add_argument("--no-main", action="store_true", help="skip the main scene")
    ap.add_argument("--breakdown", action="store_true",
                    help="also time the neighbour search and the move rule alone (main scene)")
    ap.add_argument("--against", metavar="TREE", default=None,
                    help="also run another checkout's engine alternately with this one (main scene)")
    ap.add_argument("--check", action="store_true",
                    help="also time dynamics.check against the avalanches (main scene)")
    ap.add_argument("--replot", metavar="JSON", default=None,
                    help="only redraw --plot from the scaling rows of an earlier --json")
    a = ap.parse_args()
    if a.replot:
        with open(a.replot) as f:
            plot_scaling(json.load(f)["scaling"], a.plot or "bench_scaling.png")
        return
    n_av = a.avalanches or (5 if a.quick else 30)

    result = {}
    steady_engine(50, 20.0, 40.0, 1.0, burnin=1)   # load the cached kernels before timing
    if not a.no_main:
        cold, warm = compile_time()
        print(f"first call: {cold:.1f} s with an empty numba cache (compile), {warm:.2f} s with it warm")

        N, Lx, Ly, R = (1000, 50.0, 80.0, 1.25) if a.quick else (4000, 50.0, 200.0, 1.25)
        e_act, dep_rate = steady_engine(N, Lx, Ly, R, "active", burnin=20 if a.quick else 100)
        sw, act, ratios, same = measure_pair(e_act, n_av)
        print(f"\nmain scene: N={N}, Lx={Lx:g}, Ly={Ly:g}, R={R}, delta=0.1, {n_av} avalanches; "
              f"sweep and active alternating, 3 rounds, medians")
        print("| scheduler | avalanches/s | moves/avalanche | checks/move | ns/move | <rho> |")
        print("|---|---|---|---|---|---|")
        for name, m in (("sweep (reference)", sw), ("active", act)):
            print(f"| {name} | {m['av_per_s']:.2f} | {m['moves_per_av']:.0f} | {m['checks_per_move']:.2f} | "
                  f"{m['ns_per_move']:.0f} | {m['rho']:.2f} |")
        print(f"active / sweep speed ratio: median {statistics.median(ratios):.2f}x "
              f"(rounds: {', '.join(f'{r:.2f}x' for r in ratios)}); identical records and final "
              f"positions in all {2 * len(ratios)} runs: {same}")
        print(f"deposition: {dep_rate:.3g} grains/s")
        result = {"compile_s": cold, "load_s": warm, "main": {"N": N, "Lx": Lx, "R": R,
                  "active": act, "sweep": sw, "ratio": statistics.median(ratios),
                  "ratios": ratios, "identical": same,
                  "deposit_per_s": dep_rate}}
        if a.against:
            mine, theirs, ns, av = measure_against(e_act, other_engine(a.against), n_av)
            print(f"\nagainst {a.against} (its engine, then this one, alternating, 3 rounds, medians)")
            print("| engine | avalanches/s | moves/avalanche | ns/move | <rho> |")
            print("|---|---|---|---|---|")
            for name, m in ((a.against, theirs), ("this checkout", mine)):
                print(f"| {name} | {m['av_per_s']:.2f} | {m['moves_per_av']:.0f} | "
                      f"{m['ns_per_move']:.0f} | {m['rho']:.2f} |")
            print(f"ns per move, this / other: median {statistics.median(ns):.3f} "
                  f"(rounds: {', '.join(f'{r:.3f}' for r in ns)}); avalanches/s, this / other: "
                  f"median {statistics.median(av):.3f}")
            result["against"] = {"tree": a.against, "this": mine, "other": theirs,
                                 "ns_ratios": ns, "av_ratios": av}
        if a.check:
            c = check_cost(e_act, n_av)
            print(f"\ndynamics.check: {c['check_s'] * 1e3:.3f} ms per avalanche (every grain, on the "
                  f"grid), brute force {c['brute_s'] * 1e3:.1f} ms per call, against "
                  f"{c['s_per_av'] * 1e3:.1f} ms per avalanche: overhead {100 * c['overhead']:.2f}% "
                  "with check_every = 1000")
            result["check"] = c
        if a.breakdown:
            b = breakdown(e_act, 10 if a.quick else 40)
            cpm = act["checks_per_move"]
            print(f"\nbreakdown: {b['visits']} visits (the candidates at the start of a random step of "
                  f"each avalanche), {b['neighbours_per_visit']:.2f} neighbours "
                  f"in the buffer; each part timed alone, on at most 5000 buffers at a time")
            print("| part | fraction of visits | ns/visit | ns/move (x checks/move) |")
            print("|---|---|---|---|")
            print(f"| neighbour search (gather) | 1 | {b['gather_ns']:.0f} | {b['gather_ns'] * cpm:.0f} |")
            print(f"| move rule (grain_update), this mix | 1 | {b['update_ns']:.0f} | "
                  f"{b['update_ns'] * cpm:.0f} |")
            for name, c in b["classes"].items():
                print(f"| move rule, {name} only | {c['fraction']:.3f} | {c['ns_per_visit']:.0f} | |")
            print(f"| the whole loop (active, above) | | | {act['ns_per_move']:.0f} |")
            result["breakdown"] = b

    if not a.no_scaling:
        series = []
        Ns = [1000, 4000, 16000] if a.quick else [1000, 4000, 16000, 64000]
        Lxs = [50.0, 200.0] if a.quick else [50.0, 200.0, 800.0]
        if a.series in ("N", "both"):
            for n in Ns:   # taller piles at fixed width
                series.append(("N", n, 50.0, n * 2.0 / 50.0 * 1.15 + 10))
        if a.series in ("Lx", "both"):
            for lx in Lxs:  # wider bins at fixed height (about 80)
                series.append(("Lx", int(lx / 50.0 * 2000), lx, 100.0))
        rows = []
        print("\nscaling (active scheduler, R = 1.25, a few avalanches after a short burn-in)")
        print("| series | N | Lx | Ly | s/avalanche | moves/avalanche | checks/move | ns/move | deposit grains/s |")
        print("|---|---|---|---|---|---|---|---|---|")
        for kind, n, lx, ly in series:
            e, dr = steady_engine(n, lx, ly, 1.25, burnin=3 if a.quick else 10)
            m = measure(e, 3 if a.quick else 8)
            rows.append({"series": kind, "N": n, "Lx": lx, "Ly": ly, "deposit_per_s": dr,
                         **m})
            print(f"| {kind} | {n} | {lx:g} | {ly:g} | {m['s_per_av']:.3f} | {m['moves_per_av']:.0f} | "
                  f"{m['checks_per_move']:.2f} | {m['ns_per_move']:.0f} | {dr:.3g} |")
        result["scaling"] = rows
        if a.plot:
            plot_scaling(rows, a.plot)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak memory (max RSS of this process): {rss:.0f} MB")
    result["peak_rss_mb"] = rss
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
