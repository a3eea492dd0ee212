"""Arch statistics on hand-built arches."""
import math

import numpy as np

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
