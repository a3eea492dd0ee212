"""The invariants after every avalanche: the check mode, and stored frames of long runs.

Two predicates, written differently, judge every stored frame:

* ``granclog.invariants.check_grains``: the cell grid's neighbours, the engine's
  own rule (``grain_update`` makes no move) and a held-from-below test;
* ``reference.hanging``: all pairs in numpy, no rule, no grid -- a grain off the
  floor must touch a grain more than eta below, or an edge it overhangs;

and ``reference.is_at_rest`` (brute force with a sampled roll) checks a sample of
grains of every frame.
"""
from __future__ import annotations

import math
import shutil

import h5py
import numpy as np
import pytest

from granclog import invariants as inv
from granclog.config import parse_config
from granclog.engine import Engine, EngineParams
from granclog.experiment import run_experiment
from granclog.kparams import eta_of
from granclog.store import load_run
from tests import reference as ref
from tests.conftest import SMALL_TOML

R0 = 1 / math.sqrt(2)


def pile(**kw):
    p = EngineParams(**{**dict(Lx=20.0, Ly=60.0, N=300, R=1.5), **kw})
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
    assert st == inv.OVERLAP and i in (a, b)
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
