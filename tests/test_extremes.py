"""The numerics at the edges of the allowed ranges (issue 6).

For every case: no overlap beyond epsilon and no NaN (``reference.check_invariants``,
brute force over all pairs), termination, and a clear ``ParamError`` naming
the parameter where a value is refused. Hand-placed configurations go through
``Engine.from_state`` with a state dict built from an empty engine's
``state_dict()``; ``open_hole()`` then relaxes them with every grain a
candidate.

The 10^5-avalanche run is ``@pytest.mark.validate`` (``pytest -m validate``).
"""
import math
import warnings
from dataclasses import replace

import numpy as np
import pytest

from granclog.engine import Engine, EngineParams, MeasureSpec
from granclog.errors import EngineError, ParamError
from tests import reference as ref

R0 = 1 / math.sqrt(2)
MEAS = MeasureSpec(displacements=True)


def small(**kw):
    base = dict(Lx=12.0, Ly=40.0, N=60, R=1.0, delta=0.1, epsilon=1e-6, max_steps=100_000)
    base.update(kw)
    return EngineParams(**base)


def filled(p, seed=5):
    e = Engine(p, seed, MEAS)
    e.deposit(p.N)
    ref.check_invariants(e)
    return e


def run_avalanches(e, n, at_rest_every=None):
    """Open the hole (if closed) and run n avalanches, checking the invariants after each."""
    recs = []
    if not e.opened:
        recs.append(e.open_hole())
        ref.check_invariants(e)
    for k in range(n):
        rec = e.avalanche()
        recs.append(rec)
        assert not rec.truncated
        ref.check_invariants(e, at_rest=at_rest_every is not None and k % at_rest_every == 0)
    ref.check_invariants(e)
    return recs


def placed(pos, seed=3, **kw):
    """An engine holding exactly the hand-placed positions (hole still closed)."""
    pos = np.array(pos, dtype=float).reshape(-1, 2)
    p = small(N=len(pos), **kw)
    st = Engine(p, seed, MEAS).state_dict()
    st["positions"] = pos.copy()
    st["scalars"][0] = len(pos)
    return Engine.from_state(p, seed, MEAS, st)


def refused(key, **kw):
    with pytest.raises(ParamError) as ei:
        small(**kw).validate()
    assert ei.value.param == key, ei.value
    return ei.value


# ----------------------------------------------------------------- delta

def test_tiny_delta_runs_and_stays_consistent():
    p = small(N=40, delta=1e-4, R=0.7)
    e = filled(p)
    recs = run_avalanches(e, 3)
    assert all(r.rho == 1 for r in recs[1:])           # R < r: no grain can pass
    assert e.counters["moves"] > 1000                   # tiny steps: many moves
    ref.check_invariants(e, at_rest=True)


def test_largest_delta_allowed_and_just_above_refused():
    p = small()
    dmax = p.max_delta()
    assert 0 < dmax < 2 * p.grid()[2]
    e = filled(replace(p, delta=dmax))
    run_avalanches(e, 20, at_rest_every=10)
    err = refused("delta", delta=dmax * (1 + 1e-6))
    assert "stencil" in str(err)
    assert str(err).startswith("delta")


def test_largest_delta_same_deposit_as_small_delta():
    """BDRM deposition is event driven: it does not depend on delta."""
    p = small()
    a = filled(p)
    b = filled(replace(p, delta=p.max_delta()))
    assert np.array_equal(a.positions, b.positions)


# ----------------------------------------------------------------- epsilon

@pytest.mark.parametrize("eps", [1e-12, 1e-3])
def test_epsilon_extremes(eps):
    e = filled(small(epsilon=eps, R=1.5))
    recs = run_avalanches(e, 30, at_rest_every=15)
    assert sum(r.rho for r in recs[1:]) > 30            # the hole passes grains
    assert e.grid_info()["eta"] == max(1e-3 * eps, 1e-12)


def test_epsilon_out_of_range_refused():
    refused("epsilon", epsilon=0.0)
    refused("epsilon", epsilon=0.99e-12)     # below the floor of eta: a blocked grain could hang
    refused("epsilon", epsilon=0.1 * R0 * (1 + 1e-9))
    refused("epsilon", epsilon=float("nan"))


# ----------------------------------------------------------------- eta

def test_eta_key():
    """eta given as it is: eta = epsilon runs with every invariant, the derived value
    given explicitly makes the default trajectory, and out-of-range values are refused."""
    e = filled(small(epsilon=1e-4, eta=1e-4, R=1.5))
    assert e.grid_info()["eta"] == 1e-4
    recs = run_avalanches(e, 20, at_rest_every=10)
    assert sum(r.rho for r in recs[1:]) > 20
    derived, explicit = filled(small(R=1.5)), filled(small(R=1.5, eta=1e-9))
    assert derived.grid_info()["eta"] == explicit.grid_info()["eta"] == 1e-9
    assert run_avalanches(derived, 10) == run_avalanches(explicit, 10)
    assert np.array_equal(derived.positions, explicit.positions)
    assert "epsilon" in str(refused("eta", eta=2e-6))       # above epsilon: a blocked grain could hang
    refused("eta", eta=0.99e-12)
    refused("eta", eta=-1e-7)
    refused("eta", eta=float("nan"))
    # the wake radius 2r + 2 eps + eta must stay inside the 5 x 5 stencil
    narrow = dict(Lx=3.9, Ly=60.0, N=4, R=0.5, delta=0.01, epsilon=0.07)
    small(**narrow).validate()
    assert "wake" in str(refused("eta", **narrow, eta=0.07))
    assert "wake" in str(refused("epsilon", **dict(narrow, Lx=3.85)))


# ----------------------------------------------------------------- R

def test_R_zero_deletes_a_floor_grain_only():
    e = filled(small(R=0.0))
    recs = run_avalanches(e, 30, at_rest_every=10)
    assert recs[0].rho == 0                               # opening a zero hole: nothing leaves
    assert all(r.rho == 1 for r in recs[1:])


@pytest.mark.parametrize("R", [R0, R0 + 1e-9], ids=["R=r", "R=r+1e-9"])
def test_R_at_and_just_above_r(R):
    e = filled(small(R=R))
    recs = run_avalanches(e, 40, at_rest_every=20)
    assert all(r.rho >= 1 for r in recs[1:])


# Found here: a delta step that ended a rounding step above the floor line
# (y = 1e-15) left the grain held by both edges. A support must now lie below
# the centre by more than eta (docs/model.md), so the grain falls on and leaves.
@pytest.mark.parametrize("R", [R0, R0 + 1e-9], ids=["R=r", "R=r+1e-9"])
def test_centred_grain_passes_hole_of_radius_r(R):
    """R = r: a grain centred over the hole fits (zero clearance) and must leave."""
    _drop_centred_grain(R, 5.0)


def _drop_centred_grain(R, y0):
    """Open the hole under one grain at (Lx / 2, y0): it must leave."""
    p = small(N=1, R=R)
    e = placed([(p.Lx / 2, y0)], R=R)
    rec = e.open_hole()
    ref.check_invariants(e, at_rest=False)
    assert rec.rho >= 1, f"held at {e.positions[0]}"


# Found here too: for r <= R < r + eps a delta step ending inside the epsilon
# band (eta < y <= sqrt((r+eps)^2 - R^2), ~1.2e-3 at R = r) left the grain
# touching both edges within the tolerance, held at y = 5e-4 inside the hole.
# An edge now holds only a grain that overhangs it (|x - x_edge| < r,
# docs/model.md), so the grain falls on and leaves.
@pytest.mark.parametrize("R", [R0, R0 + 1e-9], ids=["R=r", "R=r+1e-9"])
def test_centred_grain_in_the_epsilon_band_passes(R):
    _drop_centred_grain(R, 5.0005)


def test_centred_grain_rounding_free_start_leaves():
    """The same fall from a height whose last delta step jumps over the epsilon
    band (5.05 -> 0.05 -> -0.05) passes through the hole."""
    p = small(N=1, R=R0)
    e = placed([(p.Lx / 2, 5.05)], R=R0)
    rec = e.open_hole()
    ref.check_invariants(e, at_rest=False)
    assert rec.rho >= 1


@pytest.mark.parametrize("frac", [0.25, 0.45])
def test_huge_hole_is_cut_at_max_steps_not_hung(frac):
    p = small(Lx=12.0, N=60, R=frac * 12.0, max_steps=60)
    e = filled(p)
    with pytest.warns(RuntimeWarning, match="max_steps"):
        rec = e.open_hole()
    assert rec.truncated == 1 and rec.duration <= 60
    ref.check_invariants(e, at_rest=False)
    # the engine goes on after a truncation: either clogs or is cut again
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for _ in range(3):
            try:
                rec = e.avalanche()
            except EngineError as exc:      # no grain beside the hole: a clear error
                assert "hole" in str(exc)
                break
            assert rec.duration <= 60
            ref.check_invariants(e, at_rest=not rec.truncated)


def test_R_out_of_range_refused():
    refused("R", R=-1e-12)
    refused("R", R=6.0)            # R < Lx/2 required
    refused("R", R=float("inf"))


# ----------------------------------------------------------------- small and wide systems

@pytest.mark.parametrize("R", [0.0, 1.0])
@pytest.mark.parametrize("N", [1, 2])
def test_one_and_two_grains(N, R):
    e = filled(small(N=N, R=R))
    assert np.all(np.abs(e.positions[:, 1] - R0) <= 1e-6)   # on the floor
    recs = run_avalanches(e, 25, at_rest_every=5)
    assert all(r.rho >= 1 for r in recs[1:])
    assert e.positions.shape == (N, 2)


def min_Lx(p):
    """Smallest Lx that validate accepts, by bisection (accepted at hi, refused below)."""
    lo, hi = 0.5, 20.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        try:
            replace(p, Lx=mid).validate()
            hi = mid
        except ParamError as exc:
            assert exc.param in ("Lx", "R", "Ly"), exc
            lo = mid
        if hi - lo < 1e-12:
            break
    return hi


@pytest.mark.parametrize("R", [0.0, 0.5])
def test_smallest_Lx(R):
    p = small(N=3, Ly=40.0, R=R)
    L = min_Lx(p)
    assert 2 < L < 8
    with pytest.raises(ParamError) as ei:
        replace(p, Lx=L * (1 - 1e-9)).validate()
    assert ei.value.param == "Lx"
    e = filled(replace(p, Lx=L))
    recs = run_avalanches(e, 20, at_rest_every=5)
    assert all(r.rho == 1 for r in recs[1:])          # R < r: only the deleted foot leaves
    assert e.grid_info()["ncx"] >= 2 * e.grid_info()["stencil"] + 1


def min_Ly(p):
    lo, hi = 1.0, 1000.0
    while hi - lo > 1e-9:
        mid = 0.5 * (lo + hi)
        try:
            replace(p, Ly=mid).validate()
            hi = mid
        except ParamError as exc:
            assert exc.param == "Ly", exc
            lo = mid
    return hi


def deposits(p):
    try:
        return Engine(p, 5, MEAS).deposit(p.N) == p.N
    except EngineError as exc:
        assert "Ly" in str(exc), exc         # a clear error naming the parameter
        return False


def test_pile_nearly_filling_Ly():
    p = small(N=60, Ly=40.0)
    ref_pos = filled(p).positions.copy()
    top = float(np.max(ref_pos[:, 1])) + R0
    Ly = min_Ly(p)
    assert top < Ly < 1.25 * top          # the a-priori bound is conservative, but not by much
    with pytest.raises(ParamError) as ei:
        replace(p, Ly=Ly * (1 - 1e-6)).validate()
    assert ei.value.param == "Ly" and "too low" in str(ei.value)
    # the lowest Ly the deposit gets through (a grain's first contact must lie in the bin,
    # even if it then rolls lower): bisection between the accepted bound and 40
    lo, hi = Ly, 40.0
    if deposits(replace(p, Ly=lo)):
        hi = lo
    while hi - lo > 1e-6:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if deposits(replace(p, Ly=mid)) else (mid, hi)
    snug = replace(p, Ly=hi)
    e = filled(snug)
    assert np.array_equal(e.positions, ref_pos)      # the deposit does not depend on Ly
    assert top / snug.Ly > 0.75                      # the pile nearly fills the bin
    if hi > Ly:
        assert not deposits(replace(p, Ly=hi - 2e-6))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            run_avalanches(e, 100, at_rest_every=50)
        except EngineError as exc:        # a re-deposit lands above Ly: a clear error
            assert "Ly" in str(exc)
        assert float(np.max(e.positions[:, 1])) + R0 <= snug.Ly


def test_too_many_grains_for_Ly_refused():
    refused("Ly", N=400, Ly=20.0)


# ----------------------------------------------------------------- exact positions

def test_grains_on_cell_boundaries():
    p = small(N=1)
    _, _, cell, _ = p.grid()
    # a floor row at x = multiples of two cells (1.96 > 2r apart), a second row
    # whose centres sit exactly on cell corners (x and y multiples of the cell side)
    row1 = [(2 * k * cell, R0) for k in range(int(p.Lx / (2 * cell)))]
    row2 = [((2 * k + 1) * cell, 3 * cell) for k in range(int(p.Lx / (2 * cell)) - 1)]
    row3 = [(2 * k * cell, 6 * cell) for k in range(int(p.Lx / (2 * cell)))]
    pos = row1 + row2 + row3
    for i, a in enumerate(pos):
        for b in pos[:i]:
            d = math.hypot(float(ref.mi(a[0] - b[0], p.Lx)), a[1] - b[1])
            assert d >= 2 * R0, (a, b)
    e = placed(pos, R=1.0)
    ref.check_invariants(e, at_rest=False)
    rec = e.open_hole()
    assert not rec.truncated
    ref.check_invariants(e, at_rest=True)
    run_avalanches(e, 10, at_rest_every=5)


def test_grains_on_the_periodic_seam():
    p = small(N=1)
    below = np.nextafter(p.Lx, 0.0)
    pos = [(0.0, R0),                       # on the seam
           (p.Lx - 2 * R0, R0),             # touching it across the seam
           (below, 5.0),                    # just below Lx, falls onto the seam grain
           (3.0, R0)]
    e = placed(pos, R=1.0)
    ref.check_invariants(e, at_rest=False)
    e.open_hole()
    ref.check_invariants(e, at_rest=True)
    assert np.all(e.positions[:, 0] < p.Lx)
    run_avalanches(e, 5, at_rest_every=1)


def test_grain_balanced_exactly_on_top():
    """Contact point exactly below the centre: x_contact <= x is a left support,
    so the top grain rolls off to the right and comes to rest beside."""
    p = small(N=2, R=0.0)
    x0 = 3.0
    e = placed([(x0, R0), (x0, 3 * R0)], R=0.0)
    rec = e.open_hole()
    assert not rec.truncated
    ref.check_invariants(e, at_rest=True)
    top = e.positions[1]
    assert top[0] > x0 + 1e-3 or top[1] < 3 * R0 - 1e-3     # it did not stay balanced
    assert e.positions[0, 0] == x0 and e.positions[0, 1] == R0
    # on the periodic seam: the same, rolling across x = Lx -> 0
    e2 = placed([(0.0, R0), (0.0, 3 * R0)], R=0.0)
    e2.open_hole()
    ref.check_invariants(e2, at_rest=True)
    assert np.all(e2.positions[:, 0] < p.Lx)


@pytest.mark.parametrize("theta_deg", [30.0, 60.0, 90.0])
def test_grain_exactly_touching_an_edge(theta_deg):
    R = 1.0
    p = small(N=1, R=R)
    xc = p.Lx / 2
    th = math.radians(theta_deg)
    # centre at distance exactly r from the left edge point (xc - R, 0), on the hole side
    x = xc - R + R0 * math.cos(th)
    y = R0 * math.sin(th)
    e = placed([(x, y), (2.0, R0)], R=R)
    assert abs(math.hypot(x - (xc - R), y) - R0) < 1e-15
    rec = e.open_hole()
    ref.check_invariants(e, at_rest=True)
    if theta_deg < 90:
        # rolls over the edge into the hole and leaves (|x - xc| <= R - r reachable);
        # its re-deposit may fall through again, which counts again
        assert rec.rho >= 1 and e.counters["outflow"] == rec.rho
    else:
        # centre exactly above the edge point: the floor exists there (|x - xc| >= R)
        assert rec.rho == 0 and tuple(e.positions[0]) == (x, y)


def test_overlapping_hand_placed_state_is_an_error():
    p = small(N=1)
    _, _, cell, _ = p.grid()
    with pytest.raises(EngineError, match="overlap|cell"):
        placed([(1.0, R0), (1.0 + 0.1 * cell, R0)])


# ----------------------------------------------------------------- long run

@pytest.mark.validate
def test_long_run_no_overlap_growth_no_drift():
    p = small(N=60, Lx=12.0, Ly=40.0, R=1.5)
    e = filled(p, seed=17)
    e.open_hole()
    n_av = 100_000
    dmins, trunc = [], 0
    for k in range(n_av):
        trunc += e.avalanche().truncated
        if k % 100 == 99:
            pos = e.positions
            assert pos.shape == (60, 2) and np.all(np.isfinite(pos))
            dmins.append(ref.pair_min_distance(pos, p.Lx))
    ref.check_invariants(e, at_rest=False)
    dmins = np.array(dmins)
    assert dmins.min() >= 2 * R0 - p.epsilon
    # no growth of overlaps: the deepest overlap in the last tenth is no deeper than
    # rounding error beyond the first tenth's
    tenth = len(dmins) // 10
    assert dmins[-tenth:].min() >= dmins[:tenth].min() - 1e-12
    assert e.counters["avalanches"] == n_av + 1
    # under model 1 one avalanche of these 10^5 ran past max_steps = 10^5: a
    # conveyor held open by a hanging grain (docs/tradeoff.md, scripts/cut_avalanche.py);
    # model 2 cuts none of them, nor of seeds 18 to 24
    assert trunc == 0, f"{trunc} avalanches cut at max_steps"
