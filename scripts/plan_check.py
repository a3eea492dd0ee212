"""Does `granclog plan` predict the interval a planned run reaches?  On a tiny scene:

    for each repeat (its own root seed):
        granclog sweep SCENE -o REP/sweep --seeds P                 # the pilot
        granclog plan REP/sweep --target T --json                  # the plan and its extension command
        run that command (with --workers 1 -q)                     # the planned size (A >= the pilot's)
        reached = the 95% between-seed t interval of the seed means of rho
    print predicted against reached half-width, per repeat and on average, and whether
    each pilot's bound covers Var(seed mean) at the pilot's length pooled over all repeats

    python scripts/plan_check.py [--dir DIR] [--repeats 3] [--target rho=0.08]
                                 [--pilot-seeds 4] [--pilot-avalanches 40] [--R 1.0]
                                 [--confidence C]

The plan uses the upper bound on the between-seed variance (``--confidence``,
granclog's default when not given), so the predicted half-width is an upper
bound too: reached/predicted should be at most 1 in about a fraction C of the
repeats (where sigma_b^2 dominates), and below 1 on average.  The half-width
reached by K seeds scatters by about 1/sqrt(2 (K - 1)) (the sd of a sample sd)
on top of that.
"""
from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

SCENE = """\
seed = {seed}
[bin]
Lx = 12.0
Ly = 30.0
[grains]
N = 80
[hole]
R = {R}
[protocol]
burnin_avalanches = 5
avalanches = {A}
[measure]
snapshot_every = 1000
contact_angles = false
[output]
checkpoint_every_s = 1000.0
"""

GRANCLOG = [sys.executable, "-m", "granclog"]


def _granclog(args, cwd) -> str:
    import os

    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run([*GRANCLOG, *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"granclog {' '.join(map(str, args))}: exit {proc.returncode}: {proc.stderr}")
    return proc.stdout


def reached(folder: Path, name: str = "rho") -> dict:
    """The seeds, avalanches, mean and 95% between-seed interval of ``name`` in a sweep folder."""
    import numpy as np

    from granclog.analysis.groups import collect_runs
    from granclog.analysis.plan import per_avalanche
    from granclog.runner.tradeoff.numbers import seed_interval

    runs = collect_runs([folder])
    means = [float(np.mean(x)) for x in per_avalanche(runs, name)]
    m, lo, hi = seed_interval(means)
    return {"seeds": len(runs), "avalanches": sorted({r.n_measured for r in runs}), "mean": m, "lo": lo, "hi": hi,
            "half_width": (hi - lo) / 2}


def pooled(folders, name: str, seeds: int, A: int, confidence: float, draws: int = 400) -> dict:
    """Var(seed mean) at ``A`` avalanches (each run's first ``A``) over every run of ``folders``
    (with the seeds of all repeats, close to the true value), and how often pilots of ``seeds``
    of those runs, drawn at random, bound it from above (the plan's bound) or reach it (the
    point estimate, ``max(S^2, g / A)``)."""
    import numpy as np

    from granclog.analysis.groups import collect_runs
    from granclog.analysis.plan import decompose, per_avalanche

    xs = [x[:A] for x in per_avalanche(collect_runs(list(folders)), name) if x.size >= A]
    V = float(np.var([x.mean() for x in xs], ddof=1))
    rng = np.random.default_rng(0)
    comps = [decompose([xs[i] for i in rng.choice(len(xs), seeds, replace=False)], confidence=confidence)
             for _ in range(draws)]
    return {"var": V, "seeds": len(xs), "draws": draws,
            "bound": float(np.mean([float(c.var_seed(A)) >= V for c in comps])),
            "point": float(np.mean([float(c.var_seed(A, upper=False)) >= V for c in comps]))}


def one(rep: Path, seed: int, target: str, pilot_seeds: int, pilot_A: int, R: float, confidence=None) -> dict:
    """One repeat: pilot, plan, the planned run; the predicted and reached half-widths."""
    rep.mkdir(parents=True, exist_ok=True)
    (rep / "scene.toml").write_text(SCENE.format(seed=seed, R=R, A=pilot_A))
    _granclog(["sweep", "scene.toml", "-o", "sweep", "--seeds", pilot_seeds, "--workers", 1, "-q"], rep)
    conf = [] if confidence is None else ["--confidence", confidence]
    doc = json.loads(_granclog(["plan", "sweep", "--target", target, *conf, "--json", "-q"], rep))
    g = doc["groups"][0]
    ext = doc["extend"]
    name = next(iter(doc["targets"]))
    cmd = shlex.split(ext["command"])
    assert cmd[0] == "granclog", ext["command"]
    _granclog(cmd[1:] + ["--workers", 1, "-q"], rep)
    got = reached(rep / "sweep", name)
    t = g["targets"][0]
    return {"seed": seed, "pilot": g["observables"][name], "pilot_targets": doc["targets"], "plan": t["plan"],
            "extend": ext,
            "target_half_width": t["half_width_target"], "predicted": ext["groups"][g["group"]]["half_widths"][name],
            "reached": got, "core_hours_predicted": ext["core_hours_added"]}


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", type=Path, default=Path("plan_check"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--target", default="rho=0.08")
    ap.add_argument("--pilot-seeds", type=int, default=4)
    ap.add_argument("--pilot-avalanches", type=int, default=40)
    ap.add_argument("--R", type=float, default=1.0)
    ap.add_argument("--confidence", type=float, default=None)
    ap.add_argument("--first-seed", type=int, default=100, help="root seed of repeat 0 (repeat i: this + i)")
    a = ap.parse_args(argv)
    out = []
    for i in range(a.repeats):
        r = one(a.dir / f"rep{i}", a.first_seed + i, a.target, a.pilot_seeds, a.pilot_avalanches, a.R,
                a.confidence)
        got = r["reached"]
        p = r["pilot"]
        print(f"repeat {i} (seed {r['seed']}): pilot {a.pilot_seeds} x {a.pilot_avalanches}, sigma_b^2 "
              f"{p['sigma_b2']:.3g} ({100 * p['confidence']:g}% bound {p['sigma_b2_upper']:.3g}), g {p['g']:.3g}; "
              f"planned {r['plan']['seeds']} x {r['plan']['avalanches']} from scratch, "
              f"{r['extend']['seeds']} x {r['extend']['avalanches']} as the extension (no fewer avalanches than "
              f"the pilot's), ran {got['seeds']} x {got['avalanches']}; target +-"
              f"{r['target_half_width']:.4g}, predicted +-{r['predicted']:.4g}, reached +-{got['half_width']:.4g} "
              f"({got['mean']:.4g} [{got['lo']:.4g}, {got['hi']:.4g}]), reached/predicted "
              f"{got['half_width'] / r['predicted']:.2f}, reached/target "
              f"{got['half_width'] / r['target_half_width']:.2f}")
        out.append(r)
    for what, key in (("predicted", "predicted"), ("target", "target_half_width")):
        ratios = [r["reached"]["half_width"] / r[key] for r in out]
        print(f"reached/{what} half-width over {len(out)} repeats: mean {sum(ratios) / len(ratios):.2f}, "
              f"range {min(ratios):.2f} .. {max(ratios):.2f}, at most 1 in {sum(x <= 1 for x in ratios)}")
    name, A, conf = next(iter(out[0]["pilot_targets"])), a.pilot_avalanches, out[0]["pilot"]["confidence"]
    pool = pooled([a.dir / f"rep{i}" / "sweep" for i in range(a.repeats)], name, a.pilot_seeds, A, conf)
    bound = sum(r["pilot"]["sigma_b2_planned"] + r["pilot"]["g"] / A >= pool["var"] for r in out)
    point = sum(r["pilot"]["sigma_b2"] + r["pilot"]["g"] / A >= pool["var"] for r in out)
    print(f"Var(seed mean) at {A} avalanches over the {pool['seeds']} seeds of all repeats: {pool['var']:.4g}; "
          f"the {100 * conf:g}% bound is at least that in {bound} of the {len(out)} pilots (point estimate: "
          f"{point}), and in {pool['bound']:.2f} of {pool['draws']} pilots of {a.pilot_seeds} of those seeds "
          f"drawn at random (point estimate: {pool['point']:.2f})")
    return out


if __name__ == "__main__":
    main()
