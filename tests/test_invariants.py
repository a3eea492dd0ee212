"""The invariants after every avalanche: the check mode, and stored frames of long runs.

Two predicates, written differently, judge every stored frame:

* ``granclog.engine.invariants.check_grains``: the cell grid's neighbours, the engine's
  own rule (``grain_update`` makes no move) and a held-from-below test;
* ``reference.hanging``: all pairs in numpy, no rule, no grid -- a grain off the
  floor must touch a grain more than eta below, or an edge it overhangs;

and ``reference.is_at_rest`` (brute force with a sampled roll) checks a sample of
grains of every frame.
"""
from __future__ import annotations

import math

import h5py
import numpy as np
import pytest

from granclog.engine import invariants as inv
from granclog.config import parse_config
from granclog.engine import Engine, EngineParams
from granclog.runner.experiment import run_experiment
from granclog.engine.kparams import eta_of
from granclog.store import load_run
from tests import reference as ref
from tests.conftest import SMALL_TOML

R0 = 1 / math.sqrt(2)


def pile(**kw):
    p = EngineParams(**{**dict(Lx=20.0, Ly=60.0, N=300, R=1.5, radius=R0), **kw})
    e = Engine(p, seed=3)
    e.deposit(p.N)
    e.open_hole()
    for _ in range(5):
        e.avalanche()
    return e


def with_positions(e, pos):
    st = e.state_dict()
    st["positions"] = pos
    return Engine.from_state(e.params, e.seed, e.measure, st)


def test_violation_names_each_broken_invariant():
    e = pile()
    assert e.violation(brute_force=True) is None
    pos = e.state_dict()["positions"]
    top = int(np.argmax(pos[:, 1]))
    lifted = pos.copy()
    lifted[top, 1] += 3.0                       # in the air, nothing near it
    msg = with_positions(e, lifted).violation()
    # the lifted grain, or a neighbour it held by blocking its roll
    assert "not at rest: the rule moves it" in msg and "np." not in msg
    assert inv.brute_force(lifted, 20.0, R0, 1.5, "corner", 1e-6, eta_of(1e-6)) == (inv.HANGS, top)
    assert list(ref.hanging(lifted, 20.0, R0, 1.5, "corner", 1e-6, eta_of(1e-6))) == [top]
    # an overlap: a grain moved into its neighbour by 1e-3 (not in the same cell)
    a = int(np.argmin(np.abs(pos[:, 1] - 10.0)))
    d = pos - pos[a]
    d[:, 0] -= 20.0 * np.round(d[:, 0] / 20.0)
    dist = np.hypot(d[:, 0], d[:, 1])
    dist[a] = np.inf
    b = int(np.argmin(dist))
    squeezed = pos.copy()
    squeezed[a] += (dist[b] - (2 * R0 - 1e-3)) * d[b] / dist[b]
    squeezed[a, 0] %= 20.0
    st, i = inv.brute_force(squeezed, 20.0, R0, 1.5, "corner", 1e-6, eta_of(1e-6))
    da = squeezed - squeezed[a]
    da[:, 0] -= 20.0 * np.round(da[:, 0] / 20.0)
    near = np.hypot(da[:, 0], da[:, 1]) < 2 * R0 - 1e-6     # a and every grain it now overlaps
    assert st == inv.OVERLAP and near[b] and (i == a or near[i])
    assert inv.brute_force(pos, 20.0, R0, 1.5, "corner", 1e-6, eta_of(1e-6)) == (inv.OK, -1)
    outside = pos.copy()
    outside[7] = (25.0, 50.0)                   # beyond Lx, in an empty cell
    assert "grain 7 at (25.0, 50.0) is not a finite position inside the bin" in \
        with_positions(e, outside).violation()


def test_check_mode_changes_nothing_on_a_healthy_run(tmp_path):
    plain = tmp_path / "plain.h5"
    checked = tmp_path / "checked.h5"
    run_experiment(parse_config(SMALL_TOML), plain)
    cfg = parse_config(SMALL_TOML + "\n[dynamics]\ncheck = true\ncheck_every = 1\n")
    assert run_experiment(cfg, checked)["status"] == "done"
    a, b = load_run(plain), load_run(checked)
    for k in a.observables:
        assert np.array_equal(a.observables[k], b.observables[k])
    assert np.array_equal(a.positions, b.positions)


def test_check_mode_stops_at_a_hanging_grain_and_keeps_the_file(tmp_path, run_cli):
    """A pile with a grain planted in the air: the check stops the run after the next
    avalanche, in one line naming the grain, exit 1, and writes nothing."""
    cfgp = tmp_path / "small.toml"
    cfgp.write_text(SMALL_TOML)
    out = tmp_path / "run.h5"
    run_experiment(parse_config(SMALL_TOML), out, until="burnin")
    with h5py.File(out, "r+") as f:
        pos = f["granclog/state/engine/positions"][()]
        top = int(np.argmax(pos[:, 1]))
        pos[top, 1] += 3.0
        f["granclog/state/engine/positions"][...] = pos
    before = out.read_bytes()
    code, _, err = run_cli(["run", cfgp, "-o", out, "--set", "dynamics.check=true"])
    assert code == 1, err
    errors = [ln for ln in err.splitlines() if ln.startswith("Error:")]
    assert len(errors) == 1 and "Traceback" not in err
    assert errors[0].startswith("Error: dynamics.check: after avalanche ")
    assert f"grain {top} " in errors[0] and "keeps its last checkpoint" in errors[0]
    assert out.read_bytes() == before
    # without the check the same file runs (the check changes no trajectory)
    code, _, err = run_cli(["run", cfgp, "-o", out, "--set", "protocol.avalanches=3"])
    assert code == 0, err


# ------------------------------------------------------------ stored frames of runs

R_EPS = 1e-6
#: (id, config overrides): every Fig. 4 hole and the wide ones, both edge models,
#: R = r and r -+ epsilon, epsilon from 1e-12 to 1e-3
SCENES = [
    *[(f"corner-R{R:g}", {"hole.R": R}) for R in (0.75, 1.0, 1.25, 1.5, 2.0, 2.25, 2.5)],
    *[(f"line-R{R:g}", {"hole.R": R, "hole.edge": "line"}) for R in (1.25, 2.0)],
    ("R=r", {"hole.R": R0, "grains.N": 200}),
    ("R=r-eps", {"hole.R": R0 - R_EPS, "grains.N": 200}),
    ("R=r+eps", {"hole.R": R0 + R_EPS, "grains.N": 200}),
    ("eps=1e-12", {"hole.R": 2.0, "dynamics.epsilon": 1e-12}),
    ("eps=1e-3", {"hole.R": 2.0, "dynamics.epsilon": 1e-3}),
    ("line-eps=1e-3", {"hole.R": 2.0, "hole.edge": "line", "dynamics.epsilon": 1e-3}),
    # fixed grains (docs/model.md, "Fixed grains"): a rough wall, a hopper, an obstacle
    ("rough", {"hole.R": 1.5, "scene.walls": "rough"}),
    ("hopper", {"hole.R": 1.2, "scene.hopper.angle_deg": 55.0}),
    ("obstacle", {"hole.R": 1.5, "scene.obstacle.height": 4.0, "scene.obstacle.diameter": 4.0}),
    # smooth walls (docs/model.md, "Smooth walls"), alone, with a wide outlet and with a hopper
    ("smooth", {"hole.R": 1.5, "scene.walls": "smooth"}),
    ("smooth-R2.5", {"hole.R": 2.5, "scene.walls": "smooth"}),
    ("smooth-hopper", {"hole.R": 1.2, "scene.walls": "smooth", "scene.hopper.angle_deg": 55.0}),
]

FRAMES_TOML = """\
seed = 1
[bin]
Lx = 20.0
Ly = 80.0
[grains]
N = 400
[dynamics]
max_steps = 200000
[protocol]
burnin_avalanches = 0
avalanches = {avalanches}
[measure]
contact_angles = false
snapshot_every = 1
[output]
checkpoint_every_s = 600.0
"""


def check_stored_frames(path, rest_sample=1, seed=0):
    """Every stored frame of a run file, by both predicates, plus the brute-force rest
    test on ``rest_sample`` random grains per frame. Returns the number of frames."""
    d = load_run(path)
    c = d.config
    Lx, r, R, edge, eps = (c["bin"]["Lx"], c["grains"]["radius"], c["hole"]["R"], c["hole"]["edge"],
                           c["dynamics"]["epsilon"])
    eta = eta_of(eps)
    cfg = d.config_obj()
    base = Engine.from_state(cfg.engine_params(), cfg.seed, cfg.measure_spec(), d.engine_state)
    rng = np.random.default_rng(seed)
    sc = ref.Scene(Lx, r, R, edge, eps, c["scene"]["walls"])
    per = sc.period                            # inf between smooth walls: no image
    fixed = d.fixed                            # the fixed grains: obstacles, never judged
    np.testing.assert_array_equal(fixed, cfg.engine_params().fixed_grains())
    for k, frame in enumerate(d.snapshots):
        where = f"{path} frame {k} (avalanche {int(d.snapshot_steps[k])})"
        assert frame.shape == (c["grains"]["N"], 2), f"{where}: N not conserved"
        assert with_positions(base, frame).violation() is None, where
        assert inv.brute_force(frame, Lx, r, R, edge, eps, eta, fixed=fixed, period=per) == (inv.OK, -1), where
        assert np.all(sc.inside(frame[:, 0])), f"{where}: a grain outside the bin in x"
        allpos = np.vstack([frame, fixed])
        hang = ref.hanging(allpos, Lx, r, R, edge, eps, eta, period=per)
        hang = hang[hang < len(frame)]
        assert not len(hang), f"{where}: grains {hang.tolist()} hang"
        if len(fixed):
            assert ref.pair_min_distance(allpos, per) >= 2 * r - eps, f"{where}: overlaps a fixed grain"
        for i in rng.choice(len(frame), rest_sample, replace=False):
            assert ref.is_at_rest(sc, allpos, int(i), c["dynamics"]["delta"], eta), f"{where}: grain {i}"
    return len(d.snapshots)


def frames_run(tmp_path, overrides, avalanches):
    sets = [f"{k}={v!r}".replace("'", '"') for k, v in overrides.items()]
    cfg = parse_config(FRAMES_TOML.format(avalanches=avalanches), sets)
    out = tmp_path / "frames.h5"
    assert run_experiment(cfg, out)["status"] == "done"
    return out


@pytest.mark.parametrize("overrides", [s[1] for s in SCENES], ids=[s[0] for s in SCENES])
def test_no_grain_hangs_in_any_stored_frame(tmp_path, overrides):
    """250 avalanches per scene, every end-of-avalanche frame stored and checked.
    (Model version 1 had hanging grains in 225 of 300 such frames at R = 2.)"""
    assert check_stored_frames(frames_run(tmp_path, overrides, 250), rest_sample=2) == 250


@pytest.mark.validate
@pytest.mark.parametrize("overrides", [s[1] for s in SCENES], ids=[s[0] for s in SCENES])
def test_no_grain_hangs_in_long_runs(tmp_path, overrides):
    assert check_stored_frames(frames_run(tmp_path, overrides, 2000), rest_sample=2) == 2000


@pytest.mark.validate
def test_no_grain_hangs_on_the_papers_scene(tmp_path):
    """N = 4000, Lx = 50, R = 2 (Fig. 4), 300 frames after 100 burn-in avalanches
    (model version 1: a hanging grain in 9 of 60 such frames)."""
    out = frames_run(tmp_path, {"grains.N": 4000, "bin.Lx": 50.0, "bin.Ly": 200.0, "hole.R": 2.0,
                                "protocol.burnin_avalanches": 100}, 300)
    assert check_stored_frames(out, rest_sample=3) == 300
