"""Fast geometry kernels against the brute-force references (hypothesis)."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from granclog.engine import deposit, grid, layout
from granclog.engine import geometry as geo
from granclog.engine import kparams as kp
from tests import reference as ref

R0 = 1 / math.sqrt(2)
LX = 20.0
EPS = 1e-6
DELTA = 0.3


def build(pos, R, edge, delta=DELTA, eps=EPS, Lx=LX, Ly=40.0):
    fp, ip = kp.pack(Lx, Ly, len(pos), R0, R, edge, delta, eps, 1000)
    ncx, ncy = ip[kp.NCX], ip[kp.NCY]
    cells = grid.new_grid(ncx, ncy)
    gcell = np.full(len(pos), -1, np.int64)
    coltop = np.full(ncx, -1, np.int64)
    pos = np.array(pos, dtype=float).reshape(-1, 2)
    assert grid.grid_build(pos, len(pos), cells, gcell, coltop, fp, ip) == layout.OK
    return pos, cells, coltop, fp, ip


def valid_spot(x, y, placed, R, edge):
    sc = ref.Scene(LX, R0, R, edge, EPS)
    if y <= 0.05 or y > 30:
        return False
    if sc.floor_under(x) and y < R0:
        return False
    if edge == "line" and y < R0:
        return False
    for _, ex in sc.edges():
        if math.hypot(float(ref.mi(ex - x, LX)), y) < R0:
            return False
    for (xj, yj) in placed:
        if math.hypot(float(ref.mi(xj - x, LX)), yj - y) < 2 * R0 - 1e-12:
            return False
    return True


@st.composite
def scenes(draw):
    edge = draw(st.sampled_from(["corner", "line"]))
    R = draw(st.sampled_from([0.0, 0.5, 0.7, R0, 1.0, 1.5, 2.0]))
    where = draw(st.sampled_from(["seam", "hole", "any"]))
    if where == "seam":
        x = draw(st.floats(-1.5, 1.5)) % LX
    elif where == "hole":
        x = LX / 2 + draw(st.sampled_from([-1, 1])) * (R + draw(st.floats(-1.0, 1.0)))
    else:
        x = draw(st.floats(0, LX, exclude_max=True))
    y = draw(st.one_of(st.just(R0), st.floats(0.1, 4.0)))
    assume(valid_spot(x, y, [], R, edge))
    placed = []
    n = draw(st.integers(0, 8))
    for _ in range(n):
        # horizontal neighbours (what a roll that ends on the horizontal leaves
        # behind), a hair above or below the centre, as well as any direction
        ang = draw(st.one_of(st.floats(0, 2 * math.pi), st.sampled_from([0.0, math.pi])))
        gap = draw(st.one_of(st.just(0.0), st.floats(1e-3, 1.2)))
        d = 2 * R0 + gap
        xj = (x + d * math.cos(ang)) % LX
        yj = y + d * math.sin(ang) + draw(st.sampled_from([0.0, 0.0, -8.9e-16, 1e-15, -5e-10, 5e-10, -2e-9]))
        if valid_spot(xj, yj, placed, R, edge):
            placed.append((xj, yj))
    return x, y, placed, R, edge


def kernel_view(x, y, placed, R, edge, delta=DELTA):
    pos, cells, coltop, fp, ip = build(placed if placed else np.zeros((0, 2)), R, edge, delta)
    m = grid.NBUF
    bj = np.empty(m, np.int64)
    bdx = np.empty(m)
    by = np.empty(m)
    cnt = geo.gather(-1, x, y, cells, fp, ip, fp[kp.REACH], bj, bdx, by)
    return pos, cells, coltop, fp, ip, bj[:cnt].copy(), bdx[:cnt].copy(), by[:cnt].copy(), cnt


SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])


@SETTINGS
@given(scenes())
def test_gather_matches_brute_force(sc):
    x, y, placed, R, edge = sc
    pos, cells, coltop, fp, ip, bj, bdx, by, cnt = kernel_view(x, y, placed, R, edge)
    expect = ref.neighbours(pos, x, y, LX, fp[kp.REACH]) if len(pos) else set()
    assert set(bj.tolist()) == expect
    assert len(set(bj.tolist())) == cnt  # each neighbour once, even across the seam


@SETTINGS
@given(scenes())
def test_supports_match_brute_force(sc):
    x, y, placed, R, edge = sc
    pos, cells, coltop, fp, ip, bj, bdx, by, cnt = kernel_view(x, y, placed, R, edge)
    lk, lr, rk, rr = geo.supports(x, y, bdx, by, cnt, fp, ip)
    left, right, floor = ref.supports(ref.Scene(LX, R0, R, edge, EPS), x, y, pos)

    def conv(kind, r_):
        if kind == geo.KIND_NONE:
            return None
        if kind == geo.KIND_GRAIN:
            return ("grain", int(bj[r_]))
        return ("edge", int(r_))

    assert conv(lk, lr) == left
    assert conv(rk, rr) == right
    assert (geo.floor_state(x, y, fp, ip) != geo.FLOOR_NONE) == floor


@pytest.mark.parametrize("ex, y, held", [
    (R0 - 1e-3, math.sqrt(R0**2 - (R0 - 1e-3) ** 2), True),   # overhangs the edge, touching
    (R0, 1e-4, False),               # beside the edge, distance r + 7e-9 <= r + eps
    (R0 + 0.5 * EPS, 1e-4, False),   # beside it within the tolerance
])
def test_edge_holds_only_a_grain_that_overhangs_it(ex, y, held):
    """docs/model.md: an edge supports a grain only when |x - x_edge| < r, the
    condition under which it stops a fall; engine and reference agree."""
    R = 1.25
    x = LX / 2 - R + ex          # the left edge is ex to the left of the centre
    pos, cells, coltop, fp, ip, bj, bdx, by, cnt = kernel_view(x, y, [], R, "corner")
    lk, lr, rk, rr = geo.supports(x, y, bdx, by, cnt, fp, ip)
    left, right, _ = ref.supports(ref.Scene(LX, R0, R, "corner", EPS), x, y, pos)
    assert (lk == geo.KIND_EDGE) == held == (left == ("edge", 0))
    assert rk == geo.KIND_NONE and right is None


def contact_height_tol(x, placed):
    """How far two roundings of a contact height y_j + sqrt(4r^2 - dx^2) may differ.

    The argument of the root carries the rounding of 4r^2 and of dx^2, whose dx
    is a difference of coordinates up to Lx (rounding 2 |dx| ulp(Lx)), and the
    root amplifies it by 1/(2 sqrt(.)): up to sqrt of it, about 1e-7, for a
    grain that grazes the falling one (|dx| within rounding of 2r). Elsewhere
    1e-12.
    """
    ds = 8 * np.spacing(4 * R0 * R0) + 8 * R0 * np.spacing(LX)
    tol = 1e-12
    for xj, _ in placed:
        dx = (xj - x + LX / 2) % LX - LX / 2
        s = max(4 * R0 * R0 - dx * dx, 0.0)
        if s < 1e-6:
            tol = max(tol, 1e-12 + ds / (math.sqrt(s + ds) + math.sqrt(s)))
    return tol


@SETTINGS
@given(scenes())
# found by hypothesis 6.80: a grain 2e-9 below whose |dx| is 2r to rounding
@example((1.0000000000000002, 1.0, [(2.414213562373095, 0.999999998)], 0.0, "corner"))
def test_fall_target_matches_brute_force(sc):
    x, y, placed, R, edge = sc
    pos, cells, coltop, fp, ip, bj, bdx, by, cnt = kernel_view(x, y, placed, R, edge)
    h = geo.fall_target(x, y, bdx, by, cnt, fp, ip)
    expect = ref.fall_target(ref.Scene(LX, R0, R, edge, EPS), x, y, pos)
    tol = contact_height_tol(x, placed)
    if expect >= y - DELTA:  # within reach of one step the stencil must see it
        assert h == pytest.approx(expect, abs=tol)
    # drop_height scans whole columns: it must match the brute force always
    hd = deposit.drop_height(x, y, pos, cells, coltop, fp, ip)
    assert hd == pytest.approx(expect, abs=tol) or (hd == expect == -math.inf)


@pytest.mark.parametrize("dy", [0.0, -8.9e-16, -5e-10, 1e-15])
@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_a_grain_beside_at_its_own_height_does_not_stop_a_fall(dy, side):
    """The hanging-grain defect of model version 1: a neighbour at the grain's
    own height (within eta) with |dx| one rounding step below 2r put the
    contact height above the centre, the fall was judged blocked, and the grain
    hung in the air. Only a grain more than eta below is an obstacle: it falls."""
    x, y = LX / 2 + 5.0, 6.0
    xj = x + side * 2 * R0
    while abs(xj - x) >= 2 * R0:      # the offset the kernel sees, one rounding step below 2r
        xj = np.nextafter(xj, x)
    placed = [(xj, y + dy)]
    pos, cells, coltop, fp, ip, bj, bdx, by, cnt = kernel_view(x, y, placed, 1.0, "corner")
    assert cnt == 1 and abs(bdx[0]) < 2 * R0
    assert geo.fall_target(x, y, bdx, by, cnt, fp, ip) == R0       # only the floor is below
    st_, nx, ny = geo.grain_update(x, y, bdx, by, cnt, fp, ip, 0.1)
    assert st_ == geo.ST_FALL and nx == x and ny == pytest.approx(y - 0.1, abs=1e-15)
    assert deposit.drop_height(x, y, pos, cells, coltop, fp, ip) == R0
    scn = ref.Scene(LX, R0, 1.0, "corner", EPS)
    assert not ref.is_at_rest(scn, np.vstack([pos, [[x, y]]]), 1, 0.1, fp[kp.ETA])
    assert list(ref.hanging(np.vstack([pos, [[x, y]]]), LX, R0, 1.0, "corner", EPS, fp[kp.ETA])) == [0, 1]


@SETTINGS
@given(scenes(), st.sampled_from([0.05, 0.3, 10.0]))
def test_roll_matches_brute_force(sc, delta):
    x, y, placed, R, edge = sc
    pos, cells, coltop, fp, ip, bj, bdx, by, cnt = kernel_view(x, y, placed, R, edge)
    scn = ref.Scene(LX, R0, R, edge, EPS)
    left, right, floor = ref.supports(scn, x, y, pos)
    assume(not floor and (left is None) != (right is None))
    pivot = left or right
    sigma = -1.0 if left else 1.0
    lk, lr, rk, rr = geo.supports(x, y, bdx, by, cnt, fp, ip)
    kind, kref = (lk, lr) if left else (rk, rr)
    if kind == geo.KIND_GRAIN:
        pdx, py, a = bdx[kref], by[kref], 2 * R0
    else:
        pdx, py, a = geo.edge_dx(x, kref, fp), 0.0, R0
    # a large delta needs the whole neighbourhood: gather everything
    m = len(pos) + 1
    bj2, bdx2, by2 = np.empty(m, np.int64), np.empty(m), np.empty(m)
    cnt2 = 0
    for j in range(len(pos)):
        bj2[cnt2], bdx2[cnt2], by2[cnt2] = j, float(ref.mi(pos[j, 0] - x, LX)), pos[j, 1]
        cnt2 += 1
    if kind == geo.KIND_GRAIN:
        kref = int(np.flatnonzero(bj2[:cnt2] == bj[kref])[0])
    t, lim, _ = geo.roll_limit(x, y, pdx, py, a, sigma, kind, kref, bdx2, by2, cnt2, fp, ip, delta / a)
    tr, limr = ref.roll(scn, x, y, pos, pivot, sigma, delta / a)
    names = {geo.LIM_DELTA: "delta", geo.LIM_HORIZON: "horizon", geo.LIM_OBSTACLE: "obstacle"}
    assert t == pytest.approx(tr, abs=2e-6)
    if abs(t - tr) < 1e-9 or limr != "obstacle":
        assert names[lim] == limr or t == pytest.approx(tr, abs=1e-12)


def test_roll_over_edge_at_R_equal_r_reaches_floor_level():
    """docs/model.md: at R = r a roll about one edge reaches y = 0 as it grazes the other."""
    R = R0
    xc = LX / 2
    x, y = xc - R + R0 * math.cos(1.0), R0 * math.sin(1.0)
    pos, cells, coltop, fp, ip = build(np.zeros((0, 2)), R, "corner")
    e = np.empty(0)
    stt, nx, ny = geo.grain_update(x, y, e, e, 0, fp, ip, 10.0)
    assert stt == geo.ST_LEAVE and ny == 0.0


def test_grain_balanced_on_top_rolls_right():
    """Contact point exactly below the centre counts as a left support."""
    placed = [(5.0, R0)]
    pos, cells, coltop, fp, ip = build(placed, 0.0, "corner")
    x, y = 5.0, R0 + 2 * R0
    bj, bdx, by = np.empty(grid.NBUF, np.int64), np.empty(grid.NBUF), np.empty(grid.NBUF)
    cnt = geo.gather(-1, x, y, cells, fp, ip, fp[kp.REACH], bj, bdx, by)
    stt, nx, ny = geo.grain_update(x, y, bdx, by, cnt, fp, ip, 0.1)
    assert stt == geo.ST_ROLL and nx > x and ny < y
    assert math.hypot(nx - 5.0, ny - R0) == pytest.approx(2 * R0, abs=1e-12)


def test_roll_ends_exactly_at_pivot_height():
    placed = [(5.0, 3.0)]
    pos, cells, coltop, fp, ip = build(placed, 0.0, "corner")
    x, y = 5.0 + 2 * R0 * math.cos(1e-9), 3.0 + 2 * R0 * math.sin(1e-9)
    bj, bdx, by = np.empty(grid.NBUF, np.int64), np.empty(grid.NBUF), np.empty(grid.NBUF)
    cnt = geo.gather(-1, x, y, cells, fp, ip, fp[kp.REACH], bj, bdx, by)
    stt, nx, ny = geo.grain_update(x, y, bdx, by, cnt, fp, ip, 0.1)
    assert stt == geo.ST_ROLL and ny == 3.0   # exactly, however short the roll


def test_grid_insert_reports_collision():
    pos, cells, coltop, fp, ip = build([(3.0, 3.0)], 0.0, "corner")
    gcell = np.zeros(2, np.int64)
    pos2 = np.vstack([pos, [[3.0 + 1e-9, 3.0]]])
    assert grid.grid_insert(1, 3.0 + 1e-9, 3.0, pos2, cells, gcell, coltop, fp, ip) == layout.ERR_COLLISION
    assert np.count_nonzero(cells[:, 2] == 0) == 1 and not np.any(cells[:, 2] == 1)  # not overwritten


def test_cell_holds_one_centre():
    for Lx in (20.0, 50.0):
        ncx, ncy, cell = kp.grid_shape(Lx, 10.0, R0, EPS)
        assert cell * math.sqrt(2) < 2 * R0 - EPS
    assert kp.grid_shape(50.0, 10, R0, 1e-6)[0] == 51
    assert kp.grid_shape(20.0, 10, R0, 1e-6)[0] == 21


@SETTINGS
@given(scenes(), st.sampled_from([0.05, 0.3]))
def test_update_is_mirror_symmetric(sc, delta):
    """The rule has no left-right bias: mirroring the scene mirrors the move."""
    x, y, placed, R, edge = sc

    def move(xx, pl):
        pos, cells, coltop, fp, ip, bj, bdx, by, cnt = kernel_view(xx, y, pl, R, edge, delta)
        return geo.grain_update(xx, y, bdx, by, cnt, fp, ip, delta)

    def mirror(v):
        return (LX - v) % LX

    # an exact balance (contact point straight below) is the rule's one asymmetry
    assume(all(abs(float(ref.mi(px - x, LX))) > 1e-9 for px, _ in placed))
    assume(abs(float(ref.mi(LX / 2 - R - x, LX))) > 1e-9 and abs(float(ref.mi(LX / 2 + R - x, LX))) > 1e-9)
    s1, x1, y1 = move(x, placed)
    s2, x2, y2 = move(mirror(x), [(mirror(px), py) for px, py in placed])
    assert s1 == s2
    assert y1 == pytest.approx(y2, abs=1e-9)
    assert float(ref.mi(mirror(x1) - x2, LX)) == pytest.approx(0.0, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, LX, exclude_max=True), st.floats(0.5, 39.0)),
                min_size=1, max_size=60),
       st.lists(st.tuples(st.integers(0, 59), st.floats(0.0, LX, exclude_max=True),
                          st.floats(0.5, 39.0)), max_size=60))
def test_ghost_columns_mirror_the_seam(spots, moves):
    """After any sequence of inserts and removes, each grid row's two ghost
    columns on either side hold exactly the cells across the periodic seam,
    and every other cell holds the grain whose centre lies in it."""
    fp, ip = kp.pack(LX, 40.0, 60, R0, 1.0, "corner", DELTA, EPS, 1000)
    ncx, ncy = int(ip[kp.NCX]), int(ip[kp.NCY])
    cells = grid.new_grid(ncx, ncy)
    gcell = np.full(60, -1, np.int64)
    coltop = np.full(ncx, -1, np.int64)
    pos = np.zeros((60, 2))
    for i, (x, y) in enumerate(spots):
        grid.grid_insert(i, x, y, pos, cells, gcell, coltop, fp, ip)   # a taken cell is refused
    for i, x, y in moves:
        if gcell[i] >= 0:
            grid.grid_remove(i, cells, gcell, ip)
            if grid.grid_insert(i, x, y, pos, cells, gcell, coltop, fp, ip) != layout.OK:
                gcell[i] = -1
    W = ncx + 4
    g = cells.reshape(ncy, W, 3)
    np.testing.assert_array_equal(g[:, :2], g[:, ncx:ncx + 2])       # left ghosts = columns ncx-2, ncx-1
    np.testing.assert_array_equal(g[:, ncx + 2:], g[:, 2:4])         # right ghosts = columns 0, 1
    held = {int(v) for v in g[:, 2:ncx + 2, 2].ravel() if v >= 0}
    assert held == {i for i in range(60) if gcell[i] >= 0}
    for i in held:
        cx, cy = geo.cell_of(pos[i, 0], pos[i, 1], fp, ip)
        assert gcell[i] == geo.cell_index(cx, cy, ip) and cells[gcell[i], 2] == i
