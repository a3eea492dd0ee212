"""Smooth walls (docs/model.md, "Smooth walls"): frictionless vertical lines at x = 0
and x = Lx. A wall contact is horizontal: it never holds a grain, a fall beside it is
free, and it stops a roll that would carry the centre into it. Nothing is seen across
it (no periodic image), and deposits are uniform over the free width. The kernels
against their brute-force twins (tests/reference.py), hand-built cases, and runs."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from granclog.engine import Engine, EngineParams, grid, layout
from granclog.engine import geometry as geo
from granclog.engine import kparams as kp
from tests import reference as ref

R0 = 1.0 / math.sqrt(2.0)
EPS = 1e-6
LX, LY = 12.0, 40.0
SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])


def view(x, y, placed, walls="smooth", R=1.0):
    """The kernel's neighbour buffer of a grain at (x, y) among ``placed`` (packed with
    delta = 0.3; a longer step is given to the move itself)."""
    fp, ip = kp.pack(LX, LY, len(placed), R0, R, "corner", 0.3, EPS, 1000, walls=walls)
    cells = grid.new_grid(ip[kp.NCX], ip[kp.NCY])
    pos = np.array(placed, dtype=float).reshape(-1, 2)
    gcell = np.full(len(pos), -1, np.int64)
    coltop = np.full(ip[kp.NCX], -1, np.int64)
    assert grid.grid_build(pos, len(pos), cells, gcell, coltop, fp, ip) == layout.OK
    bj = np.empty(grid.NBUF, np.int64)
    bdx, by = np.empty(grid.NBUF), np.empty(grid.NBUF)
    cnt = geo.gather(-1, x, y, cells, fp, ip, fp[kp.REACH], bj, bdx, by)
    return pos, fp, ip, bdx, by, cnt


def scene(walls="smooth", R=1.0):
    return ref.Scene(LX, R0, R, "corner", EPS, walls)


def test_the_papers_bin_packs_as_before():
    """Without smooth walls x wraps with period Lx and deposits span [0, Lx)."""
    fp, ip = kp.pack(LX, LY, 10, R0, 1.0, "corner", 0.1, EPS, 1000)
    assert ip[kp.WALLS] == kp.WALLS_PERIODIC and fp[kp.XPER] == LX
    assert (fp[kp.X_LO], fp[kp.X_HI], fp[kp.DEP_X0], fp[kp.DEP_W]) == (0.0, LX, 0.0, LX)
    fp, ip = kp.pack(LX, LY, 10, R0, 1.0, "corner", 0.1, EPS, 1000, walls="smooth")
    assert ip[kp.WALLS] == kp.WALLS_SMOOTH and fp[kp.XPER] == math.inf
    assert (fp[kp.DEP_X0], fp[kp.DEP_W]) == (R0, LX - 2 * R0)


@pytest.mark.parametrize("walls, seen", [("periodic", 1), ("smooth", 0)])
def test_nothing_is_seen_across_smooth_walls(walls, seen):
    """Two grains touching opposite walls at one height are 2r apart through the seam of
    the periodic bin, and nothing to each other between smooth walls."""
    *_, cnt = view(R0, 5.0, [(LX - R0, 5.0)], walls=walls)
    assert cnt == seen


@pytest.mark.parametrize("side", [-1, 1])
def test_a_grain_on_one_support_leaning_on_a_wall_rests(side):
    """A grain touching a wall, held by one grain below on the side away from the wall,
    would roll into the wall: the roll is blocked, the grain is at rest, nothing hangs."""
    xw = R0 if side < 0 else LX - R0          # the centre touching the wall
    a = math.radians(50.0)
    pivot = (xw - side * 2 * R0 * math.cos(a), 5.0)
    x, y = xw, 5.0 + 2 * R0 * math.sin(a)
    pos, fp, ip, bdx, by, cnt = view(x, y, [pivot])
    st_, nx, ny = geo.grain_update(x, y, bdx, by, cnt, fp, ip, 0.3)
    assert st_ == geo.ST_BLOCKED and (nx, ny) == (x, y)
    all_ = np.vstack([pos, [[x, y]]])
    assert ref.is_at_rest(scene(), all_, 1, 0.3, fp[kp.ETA])
    # in the periodic bin the same grain rolls on (to the seam and across it)
    pos, fp2, ip2, bdx, by, cnt = view(x, y, [pivot], walls="periodic")
    assert geo.grain_update(x, y, bdx, by, cnt, fp2, ip2, 0.3)[0] == geo.ST_ROLL
    assert not ref.is_at_rest(scene("periodic"), all_, 1, 0.3, fp[kp.ETA])


@pytest.mark.parametrize("xw", [R0, LX - R0, R0 + 0.5 * EPS])
def test_a_smooth_wall_never_holds_a_grain(xw):
    """A grain touching a wall with nothing below it falls, straight down, by delta."""
    pos, fp, ip, bdx, by, cnt = view(xw, 5.0, [])
    st_, nx, ny = geo.grain_update(xw, 5.0, bdx, by, cnt, fp, ip, 0.3)
    assert st_ == geo.ST_FALL and nx == xw and ny == pytest.approx(4.7, abs=1e-15)
    assert list(ref.hanging(np.array([[xw, 5.0]]), LX, R0, 1.0, "corner", EPS, fp[kp.ETA],
                            period=math.inf)) == [0]


@pytest.mark.parametrize("side", [-1, 1])
def test_a_roll_stops_where_the_centre_touches_the_wall(side):
    """A roll towards a wall ends with the centre at r from it (the next move is then
    blocked), and a roll away from a wall it touches is free."""
    pivot = (R0 + 0.6 if side < 0 else LX - R0 - 0.6, 5.0)
    a = math.radians(80.0)
    x = pivot[0] + side * 2 * R0 * math.cos(a)          # leaning towards the wall
    y = 5.0 + 2 * R0 * math.sin(a)
    pos, fp, ip, bdx, by, cnt = view(x, y, [pivot])
    st_, nx, ny = geo.grain_update(x, y, bdx, by, cnt, fp, ip, 10.0)
    assert st_ == geo.ST_ROLL
    assert nx == pytest.approx(R0 if side < 0 else LX - R0, abs=1e-12)
    assert math.hypot(nx - pivot[0], ny - pivot[1]) == pytest.approx(2 * R0, abs=1e-12)
    pos, fp, ip, bdx, by, cnt = view(nx, ny, [pivot])
    assert geo.grain_update(nx, ny, bdx, by, cnt, fp, ip, 10.0)[0] == geo.ST_BLOCKED
    # mirrored: the grain on the wall side of its pivot rolls away from the wall
    x2 = pivot[0] - side * 2 * R0 * math.cos(a)
    pos, fp, ip, bdx, by, cnt = view(x2, y, [pivot])
    st2, nx2, _ = geo.grain_update(x2, y, bdx, by, cnt, fp, ip, 0.3)
    assert st2 == geo.ST_ROLL and (nx2 - x2) * side < 0


@SETTINGS
@given(st.sampled_from([-1, 1]), st.floats(0.0, 3.0), st.floats(0.05, 3.0),
       st.sampled_from([0.05, 0.3, 10.0]), st.booleans(), st.floats(-1.0, 1.0))
def test_roll_towards_a_wall_matches_brute_force(side, gap, angle, delta, other, oy):
    """The roll limit (roll_limit, wall_angle) against the sampled arc of the twin, with
    the wall, the pivot and maybe a second grain in the way."""
    xw = R0 if side < 0 else LX - R0
    px = xw - side * gap
    pivot = (px, 5.0)
    x = px + 2 * R0 * math.cos(angle)
    y = 5.0 + 2 * R0 * math.sin(angle)
    assume(R0 - 1e-9 <= x <= LX - R0 + 1e-9)
    placed = [pivot]
    if other:
        placed.append((xw - side * 0.2, 5.0 + 2 * R0 + 1.2 + oy))
    assume(ref.pair_min_distance(np.vstack([placed, [[x, y]]]), math.inf) >= 2 * R0 - 1e-12)
    pos, fp, ip, bdx, by, cnt = view(x, y, placed)
    cnt = len(pos)                       # a long step needs every grain in the buffer
    bdx[:cnt], by[:cnt] = pos[:, 0] - x, pos[:, 1]
    sc = scene()
    left, right, floor = ref.supports(sc, x, y, pos)
    assume(not floor and (left is None) != (right is None))
    lk, lr, rk, rr = geo.supports(x, y, bdx, by, cnt, fp, ip)
    kind, kref = (lk, lr) if left else (rk, rr)
    assume(kind == geo.KIND_GRAIN)
    sigma = -1.0 if left else 1.0
    pdx, py, a = bdx[kref], by[kref], 2 * R0
    t, lim, _ = geo.roll_limit(x, y, pdx, py, a, sigma, kind, kref, bdx, by, cnt, fp, ip, delta / a)
    tr, limr = ref.roll(sc, x, y, pos, left or right, sigma, delta / a)
    assert t == pytest.approx(tr, abs=2e-6)
    names = {geo.LIM_DELTA: "delta", geo.LIM_HORIZON: "horizon", geo.LIM_OBSTACLE: "obstacle"}
    if abs(t - tr) < 1e-9 or limr != "obstacle":
        assert names[lim] == limr or t == pytest.approx(tr, abs=1e-12)
    st_, nx, ny = geo.grain_update(x, y, bdx, by, cnt, fp, ip, delta)
    assert R0 - 1e-12 <= nx <= LX - R0 + 1e-12


def test_deposits_fall_uniformly_over_the_free_width():
    """BDRM drops at x = r + u (Lx - 2r) between smooth walls (the twin's deposit_x), so
    the filling's grains cover the whole free width and none touches a wall closer than
    r - eps."""
    p = EngineParams(Lx=LX, Ly=LY, N=150, R=1.0, walls="smooth")
    e = Engine(p, 2)
    e.deposit(p.N)
    x = e.positions[:, 0]
    assert x.min() >= R0 - EPS and x.max() <= LX - R0 + EPS
    assert x.min() < R0 + 1e-9 and x.max() > LX - R0 - 1e-9        # grains rolled to both walls
    assert ref.Scene(LX, R0, 0.0, "corner", EPS, "smooth").deposit_x(0.0) == R0


def test_a_run_between_smooth_walls_keeps_its_grains_off_the_walls():
    """Over a run (the opening flow and 40 avalanches): every grain inside [r - eps,
    Lx - r + eps], the live and brute-force checks pass, and a grain touching a wall is
    common (the walls do act)."""
    p = EngineParams(Lx=LX, Ly=LY, N=150, R=1.5, walls="smooth")
    e = Engine(p, 4)
    e.deposit(p.N)
    e.open_hole()
    touching = 0
    for _ in range(40):
        e.avalanche()
        assert e.violation(brute_force=True) is None
        x = e.positions[:, 0]
        assert x.min() >= R0 - EPS and x.max() <= LX - R0 + EPS
        touching += int(np.sum((x < R0 + EPS) | (x > LX - R0 - EPS)))
    assert touching > 0
    ref.check_invariants(e)


def test_the_invariant_check_sees_a_grain_in_a_wall():
    p = EngineParams(Lx=LX, Ly=LY, N=60, R=1.0, walls="smooth")
    e = Engine(p, 1)
    e.deposit(60)
    assert e.violation() is None
    i = int(np.argmin(e.positions[:, 0]))
    e.arrays.pos[i, 0] = 0.5 * R0
    assert "is not a finite position inside the bin" in e.violation()


def test_a_stored_pile_with_a_grain_in_a_smooth_wall_is_refused():
    """The stored-pile check (store.check.bad_grain) and the kernels read one range of the
    centres (space_np.centre_range, packed as X_LO, X_HI) and one period (x_period)."""
    from granclog.engine import space_np
    from granclog.store.check import bad_grain

    geom = dict(Lx=LX, Ly=LY, r=R0, R=1.0, edge="corner", epsilon=EPS)
    for walls in ("periodic", "smooth"):
        fp, _ = kp.pack(LX, LY, 1, R0, 1.0, "corner", 0.1, EPS, 1000, walls=walls)
        assert (fp[kp.X_LO], fp[kp.X_HI]) == space_np.centre_range(LX, R0, EPS, walls)
        assert fp[kp.XPER] == space_np.x_period(LX, walls)
    pile = np.array([[R0, 3.0], [LX - R0, 3.0]])          # touching the walls: valid
    assert bad_grain(pile, walls="smooth", **geom) is None
    pile[1, 0] = LX - 0.5 * R0
    # in the periodic bin the two overlap through the seam; between smooth walls the second is in a wall
    assert bad_grain(pile, walls="periodic", **geom)[1].startswith("overlaps grain 1")
    i, what = bad_grain(pile, walls="smooth", **geom)
    assert i == 1 and what.startswith("overlaps a smooth wall")
