"""Arch statistics on hand-built arches."""
import math

import numpy as np
import pytest

from granclog.engine.arch import arch_stats, find_arch
from granclog.engine import Engine, EngineParams, MeasureSpec
from tests import reference as ref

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


# ---------------------------------------------------------------- brute-force twin

def _find_arch_dense(pos, Lx, r, R, eps, edge="corner"):
    """The arch search as it was before the k-d tree / csgraph version: the window and
    the bases here, the chain by the dense breadth-first search of
    ``reference.lowest_chain``. The reference for find_arch."""
    from granclog.engine.space_np import min_image
    from granclog.engine.arch import WINDOW_DIAMETERS

    xc = 0.5 * Lx
    d = 2.0 * r
    rel = min_image(pos[:, 0] - xc, Lx)
    win = np.flatnonzero((np.abs(rel) <= R + WINDOW_DIAMETERS * d) & (pos[:, 1] <= WINDOW_DIAMETERS * d))
    if win.size == 0:
        return None
    x = rel[win]
    y = pos[win, 1]
    on_floor = (y - r <= eps) & ((edge != "corner") | (np.abs(x) >= R))
    if edge == "corner" and R > 0:
        touch_l = np.hypot(x + R, y) <= r + eps
        touch_r = np.hypot(x - R, y) <= r + eps
    else:
        touch_l = touch_r = np.zeros(win.size, bool)
    left = (on_floor & (x <= 0)) | touch_l
    right = (on_floor & (x > 0)) | touch_r
    if not left.any() or not right.any():
        return None
    path = ref.lowest_chain(x, y, left, right, d + eps)
    return None if path is None else win[np.array(path)]


def _same_arch(pos, Lx, R, eps, edge="corner"):
    new = find_arch(pos, Lx, r, R, eps, edge)
    old = _find_arch_dense(pos, Lx, r, R, eps, edge)
    assert (new is None) == (old is None), (new, old)
    if new is not None:
        assert new.tolist() == old.tolist()
    return new is not None


@pytest.mark.parametrize("Lx", [20.0, 50.0])
@pytest.mark.parametrize("R,edge", [(0.6, "corner"), (1.0, "corner"), (1.5, "corner"),
                                    (2.2, "corner"), (1.5, "line")])
def test_find_arch_matches_the_dense_search_on_real_piles(Lx, R, edge):
    """The k-d tree / csgraph search finds the very chain (same grains, same order)
    as the dense adjacency + Python BFS it replaced, after every avalanche of real
    piles: three seeds, holes from R < r (one-grain arches) to R = 2.2, both edges."""
    N = int(20 * Lx / d)            # a pile higher than the search window
    found = compared = 0
    for seed in (1, 2, 3):
        p = EngineParams(Lx=Lx, Ly=80.0, N=N, R=R, edge=edge)
        e = Engine(p, seed, MeasureSpec())
        e.deposit(N)
        e.open_hole()
        for _ in range(12):
            found += _same_arch(e.positions, Lx, R, p.epsilon, edge)
            compared += 1
            e.avalanche()
    assert found >= compared // 3, (found, compared)


def test_find_arch_matches_the_dense_search_on_exact_lattices():
    """Perfect triangular lattices (every row at one exact height, every contact at
    exactly 2r): many lowest chains of the same length, so the tie-breaking must be
    the dense search's (breadth-first, neighbours in index order), for any numbering
    of the grains, for holes of every size."""
    rng = np.random.default_rng(0)
    found = 0
    for Lx in (20.0, 50.0):
        for R in (0.5, 0.9, 1.3, 1.8, 2.5, 3.4):
            for shift in (0.0, 0.37, r):
                pts = []
                for row in range(12):
                    x0 = shift + (row % 2) * r
                    for k in range(int(Lx // d)):
                        pts.append(((x0 + r + k * d) % Lx, r + row * d * math.sqrt(3) / 2))
                pts = np.array(pts)
                # open the hole: drop the floor grains over it, and a few above
                over = (np.abs(pts[:, 0] - Lx / 2) < R) & (pts[:, 1] < r + 1e-9)
                pts = pts[~over]
                for _ in range(3):
                    perm = rng.permutation(len(pts))
                    found += _same_arch(pts[perm], Lx, R, 1e-6)
                    drop = rng.random(len(pts)) < 0.15
                    found += _same_arch(pts[perm][~drop[perm]], Lx, R, 1e-6)
    assert found >= 100, found


def test_find_arch_matches_the_dense_search_at_the_contact_threshold():
    """Two floor grains either side of a small hole, their distance stepped one
    floating-point ulp at a time through 2r + eps: the k-d tree contacts are the
    dense test's |dx|^2 + |dy|^2 <= (2r + eps)^2, bit for bit."""
    eps = 1e-6
    R = 0.6
    ax = XC - 0.7
    bx = ax + d + eps
    for _ in range(40):
        bx = np.nextafter(bx, -np.inf)
    seen = set()
    for _ in range(80):
        bx = np.nextafter(bx, np.inf)
        pos = np.array([(ax, r), (bx, r), (3.0, r)])
        seen.add(_same_arch(pos, LX, R, eps))
    assert seen == {True, False}


def test_arch_module_imports_scipy_lazily():
    """scipy is imported by find_arch, not by importing granclog.engine.arch, which
    loads no numba either."""
    import subprocess
    import sys

    code = ("import sys, granclog.engine.arch; "
            "print(any(m.partition('.')[0] in ('scipy', 'numba') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
