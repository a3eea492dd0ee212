"""The warning "no grain can pass the hole" holds exactly where the engine lets no grain out.

``Config.blocked_R`` (:mod:`granclog.config.hole`) repeats the kernels' rule in
floating point. Here the engine itself decides: single grains are dropped
beside each hole edge (from several heights, at offsets from a rounding step
to twice epsilon), and the hole lets a grain out when one of them leaves. The
rule must agree at the float where passage starts (found by bisection on the
rule), one float below it, and at ``R = r`` and one rounding step either side.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from granclog.config import PARAM_KEYS, parse_config
from granclog.config.hole import edge_gap
from granclog.engine import Engine, EngineParams, MeasureSpec

r = math.sqrt(0.5)
MEAS = MeasureSpec(contact_angles=False)


def _params(R, **kw):
    base = dict(Lx=20.0, Ly=40.0, N=1, radius=r, R=R, max_steps=100_000)
    base.update(kw)
    return EngineParams(**base)


def _leaves(p, x, y) -> bool:
    """Does one grain, placed at (x, y) with the hole open, leave through it?"""
    st = Engine(p, 3, MEAS).state_dict()
    st["positions"] = np.array([[x, y]])
    st["scalars"][0] = 1
    return Engine.from_state(p, 3, MEAS, st).open_hole().rho > 0


def engine_lets_out(p) -> bool:
    xc = 0.5 * p.Lx
    for base, side in ((xc - p.R + r, 1.0), (xc + p.R - r, -1.0)):
        for off in [0.0, *np.geomspace(1e-16, 2 * p.epsilon, 14)]:
            for y in (2.0, 0.55, 0.123):
                if _leaves(p, base + side * off, y):
                    return True
    return False


def _toml(v) -> str:
    """A parameter's value as a TOML value for --set (fixed grains: an array of tables)."""
    if isinstance(v, str):
        return f"'{v}'"
    if isinstance(v, tuple):
        return "[" + ", ".join(f"{{x = {x!r}, y = {y!r}}}" for x, y in v) + "]"
    return repr(v)


def config_of(p):
    """The config of these engine parameters."""
    cfg = parse_config("", [f"{PARAM_KEYS[k]}={_toml(v)}" for k, v in vars(p).items()])
    assert cfg.engine_params() == p
    return cfg


def blocked(p) -> bool:
    """Does the config of these parameters say that no grain can pass?"""
    cfg = config_of(p)
    assert (cfg.hole_warning() is None) == (cfg.blocked_R() == ())
    return bool(cfg.blocked_R())


def first_passing_R(**kw) -> float:
    """The smallest float hole.R through which the rule lets grains pass."""
    lo, hi = 0.5 * r, r + 0.1
    while (mid := lo + 0.5 * (hi - lo)) not in (lo, hi):
        if blocked(_params(mid, **kw)):
            lo = mid
        else:
            hi = mid
    return hi


@pytest.mark.parametrize("kw", [{}, {"Lx": 50.0, "eta": 1e-6}, {"Lx": 7.3, "epsilon": 1e-9}],
                         ids=["default", "Lx50-eta1e-6", "Lx7.3-eps1e-9"])
def test_blocked_exactly_where_the_engine_lets_no_grain_out(kw):
    R1 = first_passing_R(**kw)
    R0 = math.nextafter(R1, 0.0)
    # the flip lies eta/2 below r: a grain passes a gap narrower than 2r by less than eta
    eta = _params(R1, **kw).shortest_move()
    assert 0.4 * eta < r - R1 < 0.6 * eta
    for R in (math.nextafter(R0, 0.0), R0, R1, math.nextafter(r, 0.0), r, math.nextafter(r, 1.0)):
        p = _params(R, **kw)
        assert blocked(p) == (not engine_lets_out(p)), (R, edge_gap(p.Lx, R) - 2 * r)
    assert blocked(_params(R0, **kw)) and not blocked(_params(R1, **kw))


def test_a_rounding_step_below_r_lets_grains_out_with_no_warning():
    """The old rule (R < r) warned one rounding step below r, where the edges sit at the
    same floats as at R = r and a short run gives the same avalanches."""
    for R in (math.nextafter(r, 0.0), r, math.nextafter(r, 1.0)):
        cfg = parse_config("", [f"hole.R={R!r}", "bin.Lx=50.0"])
        assert cfg.hole_warning() is None and cfg.blocked_R() == ()
        assert engine_lets_out(_params(R, Lx=50.0))


def test_a_short_run_leaves_rho_1_exactly_where_it_warns():
    """A pile: where the warning is given every avalanche has rho = 1; one float up, some more."""
    def rhos(p):
        e = Engine(p, 7, MEAS)
        e.deposit(p.N)
        e.open_hole()
        return [e.avalanche().rho for _ in range(25)]

    R0 = math.nextafter(first_passing_R(), 0.0)
    p0, p1 = (_params(R, N=150) for R in (R0, math.nextafter(r, 0.0)))
    assert blocked(p0) and set(rhos(p0)) == {1}
    assert not blocked(p1) and max(rhos(p1)) > 1


def test_line_model_passes_from_the_first_float_above_zero():
    tiny = math.nextafter(0.0, 1.0)
    assert blocked(_params(0.0, edge="line"))
    p = _params(tiny, edge="line")
    assert not blocked(p)
    assert _leaves(p, 0.5 * p.Lx, 3.0)     # the grain at x = xc reaches the floor inside the hole


def test_warning_prints_numbers_that_round_alike_with_enough_digits():
    R = math.nextafter(first_passing_R(), 0.0)
    w = config_of(_params(R)).hole_warning()
    assert "\n" not in w and "no grain can pass the hole" in w and "rho = 1" in w
    head = w.split(":")[0]                  # "hole.R = X < grains.radius = Y"
    R_txt, r_txt = head.split(" = ")[1].split(" <")[0], head.split(" = ")[2]
    assert R_txt != r_txt and float(R_txt) < float(r_txt)
    assert abs(float(R_txt) - R) < 0.5 * (r - R) and abs(float(r_txt) - r) < 0.5 * (r - R)
    gap_txt = w.split("edges are ")[1].split(" apart")[0]
    two_r_txt = w.split("2 grains.radius = ")[1].split(")")[0]
    assert float(gap_txt) < float(two_r_txt)
