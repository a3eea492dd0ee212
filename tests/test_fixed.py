"""Fixed grains (docs/model.md, "Fixed grains"): the scene generators, the refusals,
the kernels against their brute-force twins (tests/reference.py) in scenes with fixed
grains, the invariants over runs, the feet, the run file and resume."""
import math

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from granclog.config import parse_config
from granclog.engine import Engine, EngineParams, Trace, layout
from granclog.engine import kparams as kp
from granclog.engine.params import PACKING_BOUND
from granclog.engine.scene import fixed_grains, scene_error
from granclog.errors import ConfigError
from granclog.runner.experiment import run_experiment
from granclog.store import load_run
from tests import reference as ref
from tests.conftest import assert_same_run

R0 = 1.0 / math.sqrt(2.0)
EPS = 1e-6
SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])

#: small scenes of each kind of fixed grains
ROUGH = dict(Lx=16.0, Ly=50.0, N=160, R=1.5, walls="rough")
HOPPER = dict(Lx=16.0, Ly=50.0, N=160, R=1.2, hopper_angle_deg=50.0)
OBSTACLE = dict(Lx=16.0, Ly=50.0, N=160, R=1.5, obstacle_height=4.0, obstacle_diameter=4.0)
LISTED = dict(Lx=16.0, Ly=50.0, N=160, R=1.5, fixed=((3.0, R0), (12.0, 6.0)))
#: smooth walls (no fixed grains), and a hopper between them
SMOOTH = dict(Lx=16.0, Ly=50.0, N=160, R=1.5, walls="smooth")
SMOOTH_HOPPER = dict(HOPPER, walls="smooth")
KINDS = {"rough": ROUGH, "hopper": HOPPER, "obstacle": OBSTACLE, "listed": LISTED, "smooth": SMOOTH,
         "smooth-hopper": SMOOTH_HOPPER}


def params(**kw):
    return EngineParams(radius=R0, epsilon=EPS, **kw)


# ---------------------------------------------------------------- the generators


def _consecutive(pos, Lx):
    d = np.diff(pos, axis=0)
    d[:, 0] = ref.mi(d[:, 0], Lx)
    return np.hypot(d[:, 0], d[:, 1])


def _assert_valid(p, pos):
    """Inside the bin, on or above the floor, no two closer than 2r - eps (all pairs, by
    the reference's own minimum image)."""
    assert np.all((pos[:, 0] >= 0) & (pos[:, 0] < p.Lx))
    assert np.all(pos[:, 1] >= p.radius - p.epsilon) and np.all(pos[:, 1] + p.radius <= p.Ly)
    if len(pos) > 1:
        assert ref.pair_min_distance(pos, p.Lx) >= 2 * p.radius - p.epsilon


@SETTINGS
@given(st.floats(8.0, 60.0), st.floats(20.0, 150.0), st.floats(0.3, 1.5))
def test_rough_wall_is_a_touching_zigzag_column_on_the_seam(Lx, Ly, r):
    p = EngineParams(Lx=Lx, Ly=Ly, N=1, radius=r, R=min(1.0, Lx / 4), epsilon=1e-3 * r, walls="rough")
    pos = fixed_grains(p)
    _assert_valid(p, pos)
    side = ref.mi(pos[:, 0], Lx)                  # signed offset from the seam
    np.testing.assert_allclose(side, r / 2 * (-1.0) ** np.arange(len(pos)), rtol=1e-12, atol=1e-12 * Lx)
    assert pos[0, 1] == r
    np.testing.assert_allclose(_consecutive(pos, Lx), 2 * r, rtol=1e-12)
    # the pockets of one side are 2 sqrt(3) r > 2r apart: grains in them never touch
    assert np.all(np.diff(pos[::2, 1]) > 2 * r + 1.4 * r)
    h = math.sqrt(3) * r
    assert pos[-1, 1] <= Ly - 3 * r < pos[-1, 1] + h + 1e-9 * Ly   # as high as a drop onto it stays in the bin


@SETTINGS
@given(st.floats(4.0, 20.0), st.floats(0.0, 10.0), st.floats(0.0, 1.0))
def test_obstacle_is_a_closed_ring_above_the_hole(D, h, R):
    p = params(Lx=40.0, Ly=60.0, N=1, R=R, obstacle_height=2 * R0 + h, obstacle_diameter=D * R0)
    assert scene_error(p, PACKING_BOUND) is None
    pos = fixed_grains(p)
    _assert_valid(p, pos)
    rho = D * R0 / 2 - R0
    c = (20.0, p.obstacle_height + D * R0 / 2)
    np.testing.assert_allclose(np.hypot(pos[:, 0] - c[0], pos[:, 1] - c[1]), rho, rtol=1e-12)
    assert pos[:, 1].min() - R0 == pytest.approx(p.obstacle_height, abs=1e-12)
    gaps = _consecutive(np.vstack([pos, pos[:1]]), p.Lx) - 2 * R0
    assert gaps.min() >= -1e-9 and gaps.max() < 2 * R0      # touching, and no grain passes a gap


@SETTINGS
@given(st.floats(5.0, 85.0), st.floats(0.8, 3.0), st.sampled_from(["periodic", "rough"]))
def test_hopper_rows_rise_from_the_hole_edges(angle, R, walls):
    p = params(Lx=30.0, Ly=60.0, N=1, R=R, hopper_angle_deg=angle, walls=walls)
    assert scene_error(p, PACKING_BOUND) is None
    pos = fixed_grains(p)
    _assert_valid(p, pos)
    hop = pos[len(fixed_grains(params(Lx=30.0, Ly=60.0, N=1, R=R, walls=walls))):]
    left, right = hop[: len(hop) // 2], hop[len(hop) // 2:]
    np.testing.assert_array_equal(right[:, 0], p.Lx - left[:, 0])
    np.testing.assert_array_equal(right[:, 1], left[:, 1])
    assert left[0, 1] == R0 and left[0, 0] == pytest.approx(15.0 - R - R0, abs=1e-12)
    np.testing.assert_allclose(_consecutive(left, p.Lx), 2 * R0, rtol=1e-9)
    slope = np.degrees(np.arctan2(left[-1, 1] - left[0, 1], left[0, 0] - left[-1, 0])) if len(left) > 1 else angle
    assert slope == pytest.approx(angle, abs=1e-9)


def test_the_papers_bin_has_no_fixed_grains():
    p = EngineParams()
    assert fixed_grains(p).shape == (0, 2)
    e = Engine(p, 1)
    assert e.ip[kp.NFIX] == 0 and e.arrays.pos.shape == (p.N, 2)
    assert e.fixed_positions.shape == (0, 2)


@pytest.mark.parametrize("toml, key, words", [
    ('[scene]\nwalls = "glass"', "scene.walls", "must be one of 'periodic', 'rough', 'smooth'"),
    ('[scene]\nwalls = "smooth"\n[[scene.fixed]]\nx = 0.3\ny = 5.0', "scene.fixed", "outside the bin"),
    ("[[scene.fixed]]\nx = 10.0\ny = 0.2", "scene.fixed", "overlaps the floor"),
    ("[[scene.fixed]]\nx = 10.0\ny = 5.0\n[[scene.fixed]]\nx = 10.5\ny = 5.0", "scene.fixed", "overlap"),
    ("[[scene.fixed]]\nx = 60.0\ny = 5.0", "scene.fixed", "outside the bin"),
    ("[[scene.fixed]]\nx = 25.0\ny = 1.0", "scene.fixed", "closes the hole"),
    ("[[scene.fixed]]\nx = 25.0", "scene.fixed", "expected a table"),
    ("[scene.obstacle]\nheight = 0.0\ndiameter = 6.0", "scene.obstacle.height", "closes the hole"),
    ("[scene.obstacle]\nheight = 5.0\ndiameter = 60.0", "scene.obstacle.diameter", "no room"),
    ("[scene.obstacle]\nheight = 115.0\ndiameter = 6.0", "scene.obstacle.height", "outside the bin"),
    ("[scene.obstacle]\nheight = -1.0\ndiameter = 6.0", "scene.obstacle.height", ">= 0"),
    ("[scene.obstacle]\nheight = 5.0\ndiameter = 2.0", "scene.obstacle.diameter", ">= 4 r"),
    ("[scene.hopper]\nangle_deg = 95.0", "scene.hopper.angle_deg", "[0, 90)"),
    ("[scene.hopper]\nangle_deg = 60.0\n[bin]\nLx = 6.0\n[grains]\nN = 50", "scene.hopper.angle_deg", "too narrow"),
    ('[scene]\nwalls = "rough"\n[bin]\nLy = 82.0', "bin.Ly", "spill across the seam"),
    ("[scene.obstacle]\nheigth = 3.0", "scene.obstacle.heigth", "did you mean scene.obstacle.height"),
])
def test_impossible_scenes_are_refused_under_their_key(toml, key, words):
    with pytest.raises(ConfigError) as e:
        parse_config(toml)
    assert e.value.key == key and words in e.value.message, (e.value.key, e.value.message)
    assert "\n" not in e.value.message


def test_scene_keys_round_trip_and_set():
    cfg = parse_config('[scene]\nwalls = "rough"\n[[scene.fixed]]\nx = 10.0\ny = 30.0\n'
                       "[scene.obstacle]\nheight = 5.0\ndiameter = 4.0\n")
    assert cfg.engine_params().fixed == ((10.0, 30.0),)
    assert parse_config(cfg.to_toml()) == cfg
    assert cfg.flat()["scene.obstacle.diameter"] == 4.0
    again = parse_config("", ["scene.walls=rough", "scene.fixed=[{x = 10.0, y = 30.0}]",
                              "scene.obstacle.height=5.0", "scene.obstacle.diameter=4.0"])
    assert again == cfg
    assert parse_config("").scene.walls == "periodic"


# ---------------------------------------------------------------- kernels against the twins


def _engine(kind, seed=3, **kw):
    return Engine(params(**{**KINDS[kind], **kw}), seed)


def _scene(e):
    p = e.params
    return ref.Scene(p.Lx, p.radius, float(e.fp[kp.HOLE_R]), p.edge, p.epsilon, p.walls)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_deposit_matches_the_twin_among_fixed_grains(kind):
    """Each deposit of the filling against the brute-force BDRM over the mobile and the
    fixed grains alike: a fixed grain is an obstacle like any grain."""
    from tests.test_twins import landing_tol

    e = _engine(kind, N=40)
    fixed = e.fixed_positions.copy()
    for _ in range(e.params.N):
        frozen = np.vstack([e.positions, fixed])
        counter = e.counters["deposits"]
        e.deposit(1)
        sc = _scene(e)
        rx, ry, draws = ref.deposit(sc, frozen, e.seed, counter, float(e.fp[kp.DEP_STEP]))
        x, y = e.positions[-1]
        assert draws == 1
        tx, ty = landing_tol(frozen, sc, (x, y), (rx, ry))
        assert abs(float(ref.mi(x - rx, sc.period))) <= tx and abs(y - ry) <= ty
        assert ref.pair_min_distance(np.vstack([e.positions, fixed]), sc.period) >= 2 * R0 - EPS
        assert sc.inside(x)


def _twin_feet(e):
    return ref.feet(_scene(e), e.positions, e.fixed_positions, e.params.shortest_move())


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_feet_and_rest_match_the_twins_over_a_run(kind):
    """After every avalanche: the feet are the twin's (mobile grains only), every mobile
    grain is at rest by the reference rule among the mobile and fixed grains, nothing
    hangs (the brute-force invariants), the fixed grains are where they were, N is
    conserved, and no fixed grain was ever visited or left."""
    e = _engine(kind, N=120)
    fixed0 = e.fixed_positions.copy()
    e.deposit(e.params.N)
    e.open_hole()
    n = e.params.N
    for k in range(25):
        feet = e.feet()
        assert feet == _twin_feet(e)
        assert all(f < n for f in feet)
        e.avalanche()
        assert e.violation(brute_force=True) is None
        np.testing.assert_array_equal(e.fixed_positions, fixed0)
        assert e.positions.shape == (n, 2) and np.isfinite(e.positions).all()
        assert np.all(e.left_grains() < n)
        if k % 8 == 0:
            ref.check_invariants(e)
    assert np.all(e.arrays.work[layout.W_STAMP, n:] == -1)      # never touched by an avalanche


def _place(e, pos):
    """Put the mobile grains of ``e`` at ``pos`` (all N of them) and open the hole."""
    from granclog.engine import grid

    a = e.arrays
    a.pos[:len(pos)] = pos
    e.n_deposited = len(pos)
    assert grid.grid_build(a.pos, len(pos), a.cells, a.gcell, a.coltop, e.fp, e.ip) == 0
    e.fp[kp.HOLE_R] = e.params.R


def test_a_grain_on_a_hopper_is_the_foot():
    """The hopper's lowest grains stand on the floor at the hole's edges: a mobile grain
    resting on one of them, beside the outlet, is the foot of its side; one higher up
    the hopper loses to it, and a grain on top of an obstacle loses to one on the floor
    beside the hole."""
    e = _engine("hopper", N=3)
    xc, R = e.params.Lx / 2, e.params.R
    fx = e.fixed_positions
    f = fx[0]                                 # the left row's lowest grain
    assert f[0] == pytest.approx(xc - R - R0) and f[1] == R0
    a = math.radians(60.0)
    low = (f[0] + 2 * R0 * math.cos(a), f[1] + 2 * R0 * math.sin(a))   # on its upper right shoulder
    up = (fx[3, 0], fx[3, 1] + 2 * R0)        # on top of the fourth grain of the row
    right = (fx[len(fx) // 2 + 3, 0], fx[len(fx) // 2 + 3, 1] + 2 * R0)
    _place(e, [up, low, right])
    assert e.feet() == (1, 2) == _twin_feet(e)
    e = _engine("obstacle", N=3)
    t = e.fixed_positions[e.fixed_positions[:, 1].argmax()]
    xc, R = e.params.Lx / 2, e.params.R
    _place(e, [(t[0], t[1] + 2 * R0), (xc - R - 3 * R0, R0), (xc + R + 3 * R0, R0)])
    assert e.feet() == (1, 2) == _twin_feet(e)


def test_no_grain_crosses_a_rough_wall():
    """Every move of a traced run keeps its grain on one side of the seam (a move
    never wraps around x = 0), and re-deposits land off the wall's column."""
    e = _engine("rough", N=140, seed=5)
    e.deposit(e.params.N)
    e.open_hole()
    tr = Trace()
    Lx = e.params.Lx
    for _ in range(20):
        before = e.positions.copy()
        e.avalanche(trace=tr)
        last = before.copy()
        for g, kind, (x, y) in zip(tr.grain, tr.kind, tr.xy):
            if kind == Trace.MOVE:
                assert abs(x - last[g, 0]) < Lx / 2, (g, last[g], (x, y))
            if kind in (Trace.MOVE, Trace.REDEPOSIT):
                last[g] = (x, y)
        np.testing.assert_array_equal(last, e.positions)


def test_the_invariant_check_sees_a_moved_fixed_grain():
    e = _engine("rough", N=60)
    e.deposit(60)
    assert e.violation() is None
    e.arrays.pos[60, 1] += 1e-9
    assert "fixed grain 0 moved" in e.violation()


@pytest.mark.parametrize("kind", ["rough", "hopper", "smooth", "smooth-hopper"])
def test_sweep_and_active_make_the_same_trajectory_among_fixed_grains(kind):
    runs = []
    for schedule in ("active", "sweep"):
        e = _engine(kind, N=100, schedule=schedule)
        e.deposit(100)
        recs = [e.open_hole()] + [e.avalanche() for _ in range(10)]
        runs.append((recs, e.positions.copy()))
    assert runs[0][0] == runs[1][0]
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


@pytest.mark.parametrize("kind", ["obstacle", "smooth"])
def test_from_state_continues_bit_for_bit_among_fixed_grains(kind):
    e = _engine(kind, N=120)
    e.deposit(120)
    e.open_hole()
    for _ in range(5):
        e.avalanche()
    e2 = Engine.from_state(e.params, e.seed, None, e.state_dict())
    np.testing.assert_array_equal(e2.fixed_positions, e.fixed_positions)
    assert [e.avalanche() for _ in range(8)] == [e2.avalanche() for _ in range(8)]
    np.testing.assert_array_equal(e.positions, e2.positions)


# ---------------------------------------------------------------- the run file

ROUGH_TOML = """\
seed = 7

[bin]
Lx = 16.0
Ly = 50.0

[grains]
N = 120

[hole]
R = 1.5

[scene]
walls = "rough"

[dynamics]
check = true

[protocol]
burnin_avalanches = 5
avalanches = 30

[measure]
snapshot_every = 10
contact_angles_every = 5
displacements = true

[output]
checkpoint_every_s = 0.0
"""


def test_run_file_stores_the_fixed_grains_and_resumes_exactly(tmp_path, run_cli):
    cfg = parse_config(ROUGH_TOML)
    whole = tmp_path / "whole.h5"
    run_experiment(cfg, whole)
    pieces = tmp_path / "pieces.h5"
    sizes = iter([1, 3, 7, 11] * 10)
    while run_experiment(cfg, pieces, stop_after=next(sizes)).status != "done":
        pass
    a, b = load_run(whole), load_run(pieces)
    assert_same_run(a, b)
    want = cfg.engine_params().fixed_grains()
    np.testing.assert_array_equal(a.fixed, want)
    with h5py.File(whole, "r") as f:
        assert f["particles/fixed/position"].shape == want.shape
        assert f["particles/fixed/box"] == f["particles/grains/box"]
    code, out, err = run_cli(["info", str(whole)])
    assert code == 0, err
    assert "walls=rough" in out and f"fixed     {len(want)} fixed grains: a rough wall on the seam" in out
    code, out, err = run_cli(["info", str(whole), "--json"])
    assert code == 0, err
    import json
    info = json.loads(out)
    assert info["fixed_grains"] == len(want) and info["config"]["scene"]["walls"] == "rough"
    # a replay rebuilds the fixed grains from the config and checks every record it recomputes
    from granclog.runner.replay import replay
    rep = replay(whole, 22, 3)                   # from the snapshot at avalanche 15
    assert len(rep.frames) and rep.frames[-1].shape == (cfg.grains.N, 2)


def test_the_papers_bin_writes_no_fixed_group(tmp_path):
    out = tmp_path / "plain.h5"
    run_experiment(parse_config(ROUGH_TOML.replace('walls = "rough"', 'walls = "periodic"')
                                .replace("check = true", "check = false")), out)
    with h5py.File(out, "r") as f:
        assert "particles/fixed" not in f
    assert load_run(out).fixed.shape == (0, 2)
