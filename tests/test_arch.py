"""Arch statistics on hand-built arches."""
import math

import numpy as np
import pytest

from granclog.arch import arch_stats, find_arch
from granclog.engine import Engine, EngineParams, MeasureSpec

r = 1 / math.sqrt(2)
d = 2 * r
LX = 20.0
XC = LX / 2


def test_three_grain_arch_over_a_hole():
    R = 1.5
    # two bases on the floor beside the hole, a keystone touching both
    a = (XC - R - 0.2, r)
    b = (XC + R + 0.2, r)
    half = (b[0] - a[0]) / 2
    # the bases are farther apart than 2d? then put two grains in between
    assert half > d / 2
    hx = half / 2
    p1 = (a[0] + hx, r + math.sqrt(d * d - hx * hx))
    p2 = (b[0] - hx, p1[1])
    # p1, p2 must touch each other: choose hx so that |p2 - p1| = d
    hx = (b[0] - a[0] - d) / 2
    p1 = (a[0] + hx, r + math.sqrt(d * d - hx * hx))
    p2 = (p1[0] + d, p1[1])
    pos = np.array([a, p1, p2, b, (2.0, r), (2.0 + d, r), (XC, 6.0)])
    chain = find_arch(pos, LX, r, R, 1e-6)
    assert list(chain) == [0, 1, 2, 3]
    size, span = arch_stats(pos, LX, r, R, 1e-6)
    assert size == 4 and span == np.float64(b[0] - a[0])


def test_lowest_chain_is_chosen():
    R = 1.5
    a = (XC - R - 0.2, r)
    b = (XC + R + 0.2, r)
    hx = (b[0] - a[0] - d) / 2
    low1 = (a[0] + hx, r + math.sqrt(d * d - hx * hx))
    low2 = (low1[0] + d, low1[1])
    # a higher chain from the same bases, through a grain on top of the low pair
    top = (XC, low1[1] + math.sqrt(d * d - (d / 2) ** 2))
    pos = np.array([top, low2, b, low1, a])
    chain = find_arch(pos, LX, r, R, 1e-6)
    assert set(chain.tolist()) == {4, 3, 1, 2}


def test_single_grain_on_both_edges_and_no_arch():
    R = 0.6
    y = math.sqrt(r * r - R * R)
    pos = np.array([(XC, y), (3.0, r)])
    assert arch_stats(pos, LX, r, R, 1e-6) == (1, 0.0)
    # an open hole with nothing above: no arch
    pos = np.array([(3.0, r), (17.0, r)])
    size, span = arch_stats(pos, LX, r, 2.0, 1e-6)
    assert size == 0 and math.isnan(span)


def test_engine_records_one_arch_per_avalanche():
    p = EngineParams(Lx=20, Ly=50, N=300, R=1.5)
    e = Engine(p, 5, MeasureSpec(arches=True))
    e.deposit(300)
    e.open_hole()
    e.begin_measurement()
    for _ in range(30):
        e.avalanche()
    st = e.state_dict()
    assert st["arch_size"].size == 30 and np.all(st["arch_size"] >= 1)
    assert np.all(st["arch_span"] >= 0) and np.all(st["arch_span"] < 10)


def test_floor_grains_touching_across_the_seam_are_no_arch():
    """Lx = 20 (narrower than the search window): two floor grains that touch
    across the periodic seam, far from the hole, were taken for an arch of size
    2 and span 1.414."""
    pos = np.array([(0.17, r), (0.17 - d + LX, r)])
    assert find_arch(pos, LX, r, 2.0, 1e-6) is None
    assert arch_stats(pos, LX, r, 2.0, 1e-6)[0] == 0


def _smallest_valid_Lx(R):
    """The narrowest bin the engine accepts for this hole (stencil and R < Lx/2)."""
    Lx = 2 * R + 0.5
    while True:
        try:
            EngineParams(Lx=Lx, Ly=60.0, N=4, R=R).validate()
            return Lx
        except Exception:
            Lx += 0.25


@pytest.mark.parametrize("Lx", ["smallest", 8.0, 20.0, 34.0, 50.0, 200.0, 800.0])
def test_arches_of_real_piles_bridge_the_hole(Lx):
    """From the narrowest valid bin to Lx = 800: after every avalanche, the arch is a
    chain of touching grains with no contact across the seam, from a base left of
    the hole to one right of it, that bridges the hole (it spans at least 2R - 2r)."""
    R = 1.25
    Lx = _smallest_valid_Lx(R) if Lx == "smallest" else Lx
    N = max(int(6 * Lx / d), 12)
    p = EngineParams(Lx=Lx, Ly=40.0, N=N, R=R)
    e = Engine(p, 11, MeasureSpec())
    e.deposit(N)
    e.open_hole()
    found = 0
    for _ in range(25):
        e.avalanche()
        pos = e.positions
        chain = find_arch(pos, Lx, r, R, p.epsilon)
        if chain is None:
            continue
        found += 1
        rel = (pos[chain, 0] - Lx / 2 + Lx / 2) % Lx - Lx / 2
        steps = np.hypot(np.diff(rel), np.diff(pos[chain, 1]))
        assert np.all(steps <= d + p.epsilon), "a contact across the seam"
        assert rel[0] <= 0 < rel[-1] or len(chain) == 1
        size, span = arch_stats(pos, Lx, r, R, p.epsilon)
        assert size == len(chain) and span >= 2 * R - 2 * r - 1e-9
    assert found >= 5, found        # (a drained crater beside the hole holds no arch)
