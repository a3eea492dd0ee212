"""Whole kernels against their brute-force twins (tests/reference.py).

* ``engine.contacts.contact_angle_counts`` (the cell grid's 5 x 5 stencil, its
  ghost columns across the seam) against ``reference.contact_angle_counts`` (all
  pairs): the counts must be *equal*.  Both take a pair's offset with the same
  floating-point operations (``geometry.min_image``: one ``Lx`` added or
  subtracted) and bin its angle by the same expression, so what is compared is
  which pairs are found, and a pair exactly at the contact distance, or a
  contact exactly on a bin edge, lands on the same side in both (with the
  offset taken modulo ``Lx`` instead, 79 of 1200 random piles differ in a
  count).  Only grain-grain contacts count: the floor and the hole edges are no
  contacts of ``P(phi)`` (docs/model.md, "What is measured").
* ``engine.deposit.redeposit`` (drops on grid columns, analytic rolls in chunks
  of ``kparams.DEP_STEP``) against ``reference.deposit`` (the draws of the same
  counter-based random numbers, re-derived in plain Python; all grains, falls
  by the brute-force fall target, rolls by sampling the arc and bisecting).
  The twin rolls in the same chunks, as docs/model.md ("Deposition") says the
  deposit does, judging the supports anew after each (its sampled roll ignores a
  touched obstacle it moves away from for the whole roll, which is right for a
  chunk, not for a roll of most of a turn that may meet it again: 186 of 2720
  deposits, mostly in the narrowest bin, went through a grain so).  The number
  of draws must be equal, and the resting place
  equal to rounding, not bit for bit, since the first contact height, the
  contact angles and their trigonometry are computed by different formulas;
  where the last move ends tangent to an obstacle that rounding is amplified to
  about sqrt(ulp) (:func:`landing_tol`).
"""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from granclog.engine import Engine, EngineParams, MeasureSpec, deposit, grid, layout
from granclog.engine import kparams as kp
from granclog.engine.contacts import contact_angle_counts
from tests import reference as ref
from tests.test_geometry import EPS, R0, build

D = 2 * R0
#: the narrowest bins the engine takes (Lx > twice the reach) and a wide one
NARROW, WIDE = 4.0, 20.0
SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])


# ---------------------------------------------------------------- random piles


#: contact angles of the random piles: those of a triangular lattice of horizontal rows,
#: the edges of 1-degree bins, and the verticals and 30-degree steps
HEX_ANGLES = [0.0, 60.0, 120.0, 180.0, 240.0, 300.0]
ANGLES = HEX_ANGLES + [0.5, 2.5, 359.5, 30.0, 90.0, 150.0, 270.0]


@st.composite
def piles(draw, Lx, R=0.0, edge="corner", angles=ANGLES, n_max=30):
    """A valid pile in a bin of width Lx: centres at least 2r - eps/2 apart (minimum
    image), none below the floor, none in a hole edge; many exact contacts, at the
    given angles or any, some across the seam."""
    sc = ref.Scene(Lx, R0, R, edge, EPS)
    pts = []
    for _ in range(draw(st.integers(1, n_max))):
        if pts and draw(st.booleans()):
            xj, yj = pts[draw(st.integers(0, len(pts) - 1))]
            deg = draw(st.one_of(st.sampled_from(angles), st.floats(0.0, 360.0)))
            gap = draw(st.sampled_from([0.0, 0.0, -0.5 * EPS, 0.5 * EPS, EPS, 2 * EPS, 0.3]))
            x = xj + (D + gap) * math.cos(math.radians(deg))
            y = yj + (D + gap) * math.sin(math.radians(deg))
        else:
            x = draw(st.one_of(st.floats(-1.0, 1.0), st.floats(0.0, Lx)))   # the seam, anywhere
            y = draw(st.one_of(st.just(R0), st.floats(R0, 12.0)))
        x %= Lx
        if not (x < Lx and R0 <= y <= 30.0) or (sc.floor_under(x) and y < R0):
            continue
        if any(math.hypot(float(ref.mi(ex - x, Lx)), y) < R0 for _, ex in sc.edges()):
            continue
        if all(math.hypot(float(ref.mi(xj - x, Lx)), yj - y) >= D - 0.5 * EPS for xj, yj in pts):
            pts.append((x, y))
    return np.array(pts, dtype=float).reshape(-1, 2)


def kernel_grid(pos, Lx, R=0.0, edge="corner"):
    """The grid and parameters of a pile (a small delta: the narrow bin needs it)."""
    return build(pos, R, edge, delta=0.05, Lx=Lx)


# ---------------------------------------------------------------- contact angles


@SETTINGS
@given(st.sampled_from([NARROW, WIDE]).flatmap(lambda Lx: st.tuples(st.just(Lx), piles(Lx))),
       st.sampled_from([1.0, 5.0, 0.7]))
def test_contact_angles_match_all_pairs_on_random_piles(lx_pile, bin_deg):
    """Random piles with exact, just-inside and just-outside contacts, lattice angles and
    bin edges, across the seam of a narrow and a wide bin; bin widths that divide 360
    degrees and one that does not (0.7: its short last bin wraps to bin 0)."""
    Lx, pile = lx_pile
    pos, cells, coltop, fp, ip = kernel_grid(pile, Lx)
    got = contact_angle_counts(pos, cells, fp, ip, bin_deg)
    np.testing.assert_array_equal(got, ref.contact_angle_counts(pos, Lx, R0, EPS, bin_deg))


@pytest.mark.parametrize("Lx, R, edge, bin_deg", [(WIDE, 1.5, "corner", 1.0), (NARROW, 1.0, "corner", 5.0),
                                                  (WIDE, 1.0, "line", 1.0)])
def test_contact_angles_match_all_pairs_on_engine_piles(Lx, R, edge, bin_deg):
    """The engine's own histogram (its grid) of the deposit (ordered rows: contacts at
    exactly 60 and 120 degrees), of the pile after the opening flow and after each of a
    few avalanches."""
    N = int(8 * Lx / D)
    p = EngineParams(Lx=Lx, Ly=40.0, N=N, R=R, edge=edge)
    e = Engine(p, 5, MeasureSpec(angle_bin_deg=bin_deg))

    def same():
        want = ref.contact_angle_counts(e.positions, Lx, p.radius, p.epsilon, bin_deg)
        np.testing.assert_array_equal(e.contact_angle_counts(), want)
        assert want.sum() >= 2 * N      # a pile at rest: about two contacts per grain

    e.deposit(N)
    same()
    e.open_hole()
    same()
    for _ in range(4):
        e.avalanche()
        same()


# ---------------------------------------------------------------- deposition


def kernel_deposit(pile, Lx, R, edge, seed, counter):
    """``engine.deposit.redeposit`` of one more grain into ``pile`` (hole open at R), its
    draws starting at the deposit counter ``counter``: (x, y, draws, the deposition step)."""
    pos, cells, coltop, fp, ip = kernel_grid(pile, Lx, R, edge)
    n = len(pos)
    pos = np.vstack([pos, np.zeros((1, 2))])
    counters = np.zeros(layout.NCOUNTERS, dtype=np.int64)
    counters[layout.C_DEPOSITS] = counter
    bj, bdx, by = np.empty(grid.NBUF, dtype=np.int64), np.empty(grid.NBUF), np.empty(grid.NBUF)
    st_, extra = deposit.redeposit(n, np.uint64(seed), pos, cells, np.full(n + 1, -1, dtype=np.int64),
                                   coltop, fp, ip, counters, bj, bdx, by)
    assert st_ == layout.OK
    draws = int(counters[layout.C_DEPOSITS]) - counter
    assert extra == draws - 1 == counters[layout.C_OUTFLOW]    # each fell straight through
    return pos[n, 0], pos[n, 1], draws, fp[kp.DEP_STEP]


def ill_conditioned(pile, sc, at):
    """Which coordinates of the grain at ``at`` rounding moves by about sqrt(ulp), since
    its last move ended tangent to the contact circle of an obstacle it touches (grains
    within 2r + eps, hole edges within r + eps): ``"y"`` when it touches a grain side by
    side (within 1e-3 rad of the horizontal: its last move, a fall or a roll reaching
    the horizontal, was vertical, e.g. a fall past a grain at |dx| = 2r, a roll into the
    gap of a row); ``"xy"`` when it lies in line, otherwise, between two obstacles
    (within 1e-3 rad: a roll about one that grazes the other); else ``""``."""
    x, y = at
    dirs = [(float(ref.mi(xj - x, sc.Lx)), yj - y) for xj, yj in pile]
    dirs = [(u, v) for u, v in dirs if math.hypot(u, v) <= 2 * sc.r + sc.eps]
    dirs += [(float(ref.mi(ex - x, sc.Lx)), -y) for _, ex in sc.edges()
             if math.hypot(float(ref.mi(ex - x, sc.Lx)), y) <= sc.r + sc.eps]
    angles = [math.atan2(v, u) for u, v in dirs]
    beside = [abs(math.sin(a)) < 1e-3 for a in angles]
    if any(abs(abs(a - b) - math.pi) < 1e-3 and not (beside[i] and beside[k])
           for i, a in enumerate(angles) for k, b in enumerate(angles[:i])):
        return "xy"
    return "y" if any(beside) else ""


def landing_tol(pile, sc, got, want):
    """How far the engine's and the twin's resting places may lie apart: (in x, in y).

    To rounding (1e-12: the contact heights, the contact angles and their trigonometry
    come from different formulas), except in the coordinates in which the end of the
    last move of either is the root of a nearly tangent intersection
    (:func:`ill_conditioned`: a fall past a grain at |dx| = 2r ends at a height
    sqrt(4r^2 - dx^2) above it; a roll grazing a grain, at an intersection of two
    circles), which the rounding of the distances fixes only to about sqrt(ulp) times
    the radius (up to 5e-8 seen); the rule's answer there is a contact or a graze, both
    within 3e-7 of it.
    """
    loose = ill_conditioned(pile, sc, got) + ill_conditioned(pile, sc, want)
    return (3e-7 if "x" in loose else 1e-12), (3e-7 if "y" in loose else 1e-12)


def assert_same_deposit(pile, Lx, R, edge, seed, counter):
    """The kernel and the twin drop the same grains (the draws from ``counter`` on) and
    land the one that stays at the same place; returns where."""
    x, y, draws, step = kernel_deposit(pile, Lx, R, edge, seed, counter)
    sc = ref.Scene(Lx, R0, R, edge, EPS)
    rx, ry, rdraws = ref.deposit(sc, pile, seed, counter, step)
    assert draws == rdraws
    assert 0.0 <= x < Lx
    tol_x, tol_y = landing_tol(pile, sc, (x, y), (rx, ry))
    assert abs(float(ref.mi(x - rx, Lx))) <= tol_x and abs(y - ry) <= tol_y, ((x, y), (rx, ry))
    return x, y, draws


def counter_where(seed, Lx, *wanted):
    """The first deposit counter whose next draws land at x for which each ``wanted`` holds."""
    return next(c for c in range(100000)
                if all(w(ref.uniform(seed, ref.DEPOSIT, c + k, 0) * Lx) for k, w in enumerate(wanted)))


@pytest.mark.parametrize("Lx, seed, N", [(WIDE, 3, 40), (NARROW, 1, 24)])
def test_deposit_matches_the_twin_grain_by_grain(Lx, seed, N):
    """The initial filling, one grain at a time, each against the twin on the pile before
    it (so a difference cannot grow): the engine's own draws (its deposit counter), on
    the floor, on grains, across the seam.  Grain 36 of seed 3 ends in the gap of a row,
    between two grains of one height (:func:`landing_tol`)."""
    p = EngineParams(Lx=Lx, Ly=40.0, N=N, R=1.0, radius=R0)
    e = Engine(p, seed)
    for _ in range(N):
        before, counter = e.positions.copy(), e.counters["deposits"]
        e.deposit(1)
        x, y, draws = assert_same_deposit(before, Lx, 0.0, p.edge, seed, counter)
        assert e.counters["deposits"] == counter + draws == counter + 1   # the hole is closed
        assert (x, y) == tuple(e.positions[-1])


@pytest.mark.parametrize("R, edge", [(1.5, "corner"), (1.0, "line"), (0.6, "corner")])
def test_redeposit_matches_the_twin_on_drained_piles(R, edge):
    """Grains re-deposited onto piles after avalanches, the hole open (an arch over it,
    a crater beside it), in both edge models and with a hole no grain passes."""
    N = int(6 * WIDE / D)
    e = Engine(EngineParams(Lx=WIDE, Ly=40.0, N=N, R=R, edge=edge, radius=R0), 4)
    e.deposit(N)
    e.open_hole()
    for k in range(3):
        e.avalanche()
        for c in range(4):
            assert_same_deposit(e.positions.copy(), WIDE, R, edge, 4, e.counters["deposits"] + 97 * c)


R_OPEN = 1.5
XC = WIDE / 2


def _in_hole(x):                 # a grain passes between the edges: |x - xc| <= R - r
    return abs(x - XC) < R_OPEN - R0 - 0.05


def _far_from_hole(x):
    return abs(x - XC) > R_OPEN + 2 * D


@pytest.mark.parametrize("case", ["floor", "through the hole", "onto an edge", "across the seam",
                                  "into the gap of a row"])
def test_deposit_matches_the_twin_in_hand_built_scenes(case):
    """One deposit each, the draws picked from the deposit stream: onto the bare floor
    (exactly y = r); through the open hole, then onto the floor (two draws); onto a
    hole edge, rolling into the hole and out (two draws); onto a floor grain across the
    periodic seam, rolling down beside it onto the floor (exactly y = r); onto a floor
    grain, rolling into the gap 4r wide between it and the next (the tangent case of
    :func:`landing_tol`)."""
    seed = 11
    if case == "floor":
        pile = np.zeros((0, 2))
        wanted = [_far_from_hole]
    elif case == "through the hole":
        pile = np.zeros((0, 2))
        wanted = [_in_hole, _far_from_hole]
    elif case == "onto an edge":
        pile = np.zeros((0, 2))
        wanted = [lambda x: XC - R_OPEN + 0.1 < x < XC - R_OPEN + 0.6, _far_from_hole]
    elif case == "across the seam":
        pile = np.array([[0.3, R0]])
        wanted = [lambda x: x > WIDE - D + 0.3 + 0.05]      # over its left shoulder, across the seam
    else:
        pile = np.array([[3.0, R0], [3.0 + 2 * D, R0]])
        wanted = [lambda x: 3.05 < x < 3.0 + R0]           # over the right shoulder of the first
    counter = counter_where(seed, WIDE, *wanted)
    x, y, draws = assert_same_deposit(pile, WIDE, R_OPEN, "corner", seed, counter)
    assert draws == (2 if case in ("through the hole", "onto an edge") else 1)
    if case in ("floor", "through the hole", "across the seam"):
        assert y == R0
    if case == "across the seam":
        assert x == pytest.approx(0.3 - D + WIDE)
    if case == "into the gap of a row":
        assert (x, y) == pytest.approx((3.0 + D, R0), abs=3e-7)


SCENES = [(WIDE, 1.5, "corner"), (WIDE, 1.0, "line"), (WIDE, 0.6, "corner"), (NARROW, 0.0, "corner")]


@SETTINGS
@given(st.sampled_from(SCENES).flatmap(lambda s: st.tuples(st.just(s), piles(*s, HEX_ANGLES))),
       st.integers(0, 2**63 - 1), st.integers(0, 10**6))
def test_deposit_matches_the_twin_on_random_piles(scene_pile, seed, counter):
    """Random piles (not at rest: everything is frozen in a deposit), any seed and
    counter: open holes in both edge models, a hole no grain passes, the narrowest bin
    (where most drops meet the seam; its hole closed, for a grain must be able to stay).

    The exact contacts of these piles lie at the angles of a triangular lattice: with
    contacts at 30 or 90 degrees a deposited grain can come to rest exactly on top of
    another, a knife edge (a contact point exactly below the centre is a left support,
    docs/model.md) that the rounding of its x decides, differently in the two
    (found by this test, before the angles were restricted)."""
    (Lx, R, edge), pile = scene_pile
    assert_same_deposit(pile, Lx, R, edge, seed, counter)
