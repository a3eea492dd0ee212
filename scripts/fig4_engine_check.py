"""1000 avalanches of the paper's Fig. 4 scene with the invariants checked
after every avalanche (brute force), as issue #2 asks. Prints a summary.

    python scripts/fig4_engine_check.py [--avalanches 1000] [--burnin 200]
"""
import argparse
import time

import numpy as np
from scipy.spatial import cKDTree

from granclog.engine import Engine, EngineParams, MeasureSpec
import sys, pathlib
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from tests import reference as ref  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--avalanches", type=int, default=1000)
    ap.add_argument("--burnin", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    p = EngineParams(Lx=50, Ly=200, N=4000, R=1.25)
    e = Engine(p, a.seed, MeasureSpec(displacements=True))
    e.deposit(p.N)
    e.open_hole()
    for _ in range(a.burnin):
        e.avalanche()
    e.begin_measurement()
    recs, wall = [], 0.0
    rng = np.random.default_rng(0)
    for k in range(a.avalanches):
        t = time.perf_counter()
        recs.append(e.avalanche())
        wall += time.perf_counter() - t
        # N, inside the bin, no overlap (a periodic k-d tree, scipy's, not ours) after
        # every avalanche; the brute-force rest check on 20 random grains every
        # avalanche (20 000 grain checks over the run)
        pos = e.positions
        assert pos.shape == (p.N, 2) and np.all(np.isfinite(pos))
        assert np.all((pos[:, 0] >= 0) & (pos[:, 0] < p.Lx) & (pos[:, 1] > 0) & (pos[:, 1] < p.Ly))
        tree = cKDTree(np.column_stack([pos[:, 0], pos[:, 1]]), boxsize=[p.Lx, 4 * p.Ly])
        close = tree.query_pairs(2 * p.radius - p.epsilon)
        assert not close, f"overlap after avalanche {k}: {sorted(close)[:3]}"
        ref.check_invariants(e, at_rest=True, check_rest_of=rng.choice(p.N, 20, replace=False),
                             overlaps=False)
    rec = np.array(recs)
    print(f"avalanches {len(recs)} (after {a.burnin} burn-in), invariants held after every one")
    print(f"<rho> = {rec[:, 0].mean():.3f}, mean duration = {rec[:, 1].mean():.1f} steps, "
          f"mean moves = {rec[:, 2].mean():.0f}, mean grains moved = {rec[:, 3].mean():.0f}, "
          f"truncated = {int(rec[:, 5].sum())}")
    print(f"engine wall time {wall:.1f} s = {len(recs) / wall:.1f} avalanches/s, "
          f"{wall / rec[:, 2].sum() * 1e9:.0f} ns per move")


if __name__ == "__main__":
    main()
