"""H5MD 1.1 conformance of real run files: an H5MD reader (pyh5md), one step clock, strings, provenance."""

from __future__ import annotations

import h5py
import numpy as np
import pyh5md
import pytest

from granclog.config import parse_config
from granclog.records import EVENTS, SERIES
from granclog.runner.experiment import run_experiment
from granclog.store import PROVENANCE_PACKAGES, load_run, provenance
from tests.test_store import ARCH_TOML


AUTHOR = "Zoë Ünlü"  # not ASCII: a fixed-length UTF-8 string


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    """A finished run of ARCH_TOML (arch records, burn-in kept), its author from GRANCLOG_AUTHOR."""
    mp = pytest.MonkeyPatch()
    mp.setenv("GRANCLOG_AUTHOR", AUTHOR)
    try:
        out = tmp_path_factory.mktemp("h5md") / "run.h5"
        assert run_experiment(parse_config(ARCH_TOML), out)["status"] == "done"
    finally:
        mp.undo()
    return out


def _elements(f):
    """Every time-dependent element (a group with value, step and time) outside /granclog."""
    out = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Group) and {"value", "step"} <= set(obj):
            out[obj.name.lstrip("/")] = obj

    for top in ("particles", "observables"):
        f[top].visititems(visit)
    return out


def test_pyh5md_reads_the_run_file(run_file):
    d = load_run(run_file)
    with pyh5md.File(str(run_file), "r") as f:
        assert list(f["h5md"].attrs["version"]) == [1, 1]
        creator, author = f["h5md/creator"].attrs, f["h5md/author"].attrs
        assert creator["name"].decode() == "granclog" and creator["version"].decode() == provenance()["granclog"]
        assert author["name"].decode("utf-8") == AUTHOR
        grains = f.particles_group("grains")
        np.testing.assert_array_equal(pyh5md.element(grains, "box/edges").value[()], [20.0, 40.0])
        assert grains["box"].attrs["dimension"] == 2
        assert [b.decode() for b in grains["box"].attrs["boundary"]] == ["periodic", "none"]
        pos = pyh5md.element(grains, "position")
        assert pos.element_type == "TimeElement"
        np.testing.assert_array_equal(pos.value[()], d.snapshots)
        np.testing.assert_array_equal(pos.step[()], d.snapshot_steps)
        np.testing.assert_array_equal(pos.time[()], d.snapshot_times)
        for name in ("rho", "arch_size", "redeposited"):
            el = pyh5md.element(f["observables"], name)
            assert el.element_type == "TimeElement"
            assert len(el.value) == len(el.step) == len(el.time)
        rho = pyh5md.element(f["observables"], "rho")
        np.testing.assert_array_equal(rho.value[()], d.observables["rho"])
        np.testing.assert_array_equal(rho.step[()], d.observable_steps)
        burnin = pyh5md.element(f["observables/burnin"], "rho")
        np.testing.assert_array_equal(burnin.value[()], d.burnin["rho"])


def test_h5md_strings_are_fixed_length(run_file):
    with h5py.File(run_file, "r") as f:
        for where, key in (("h5md/author", "name"), ("h5md/creator", "name"), ("h5md/creator", "version")):
            t = f[where].attrs.get_id(key).get_type()
            assert isinstance(t, h5py.h5t.TypeStringID) and not t.is_variable_str(), (where, key)
            assert t.get_cset() == h5py.h5t.CSET_UTF8
        t = f["particles/grains/box"].attrs.get_id("boundary").get_type()
        assert not t.is_variable_str()


def test_one_step_clock(run_file):
    """Every element's step has one row per value row, on the engine's global avalanche
    counter: equal steps are equal moments, with equal times."""
    d = load_run(run_file)
    c = d.counters
    B, A = c["burnin_avalanches"], c["measured"]
    last = c["engine_avalanches"] - 1
    assert last == B + A
    with h5py.File(run_file, "r") as f:
        elements = _elements(f)
        expected = {"particles/grains/position"} | {f"observables/{s.name}" for s in SERIES}
        expected |= {f"observables/burnin/{s.name}" for s in SERIES if not s.name.startswith("arch")}
        expected |= {f"observables/{e.name}" for e in EVENTS} | {f"observables/burnin/{e.name}" for e in EVENTS}
        assert set(elements) == expected
        time_at = {}
        for name, el in elements.items():
            step, time = el["step"][()], el["time"][()]
            assert step.dtype == np.int64 and time.dtype == np.float64, name
            assert len(step) == len(time) == el["value"].shape[0] > 0, name
            assert np.all(np.diff(step) >= 0) and np.all(np.diff(time) >= 0), name
            assert 0 <= step[0] and step[-1] <= last, name
            for s, t in zip(step, time):
                assert time_at.setdefault(int(s), t) == t, (name, s)
        obs, bur = f["observables"], f["observables/burnin"]
        np.testing.assert_array_equal(obs["rho/step"][()], np.arange(B + 1, last + 1))
        np.testing.assert_array_equal(bur["rho/step"][()], np.arange(0, B + 1))  # 0: the opening flow
        for g in (obs, bur):
            counts = g["redeposits/value"][()]
            assert (counts[g is bur:] >= 1).all()  # a broken arch loses at least its foot
            np.testing.assert_array_equal(g["redeposited/step"][()], np.repeat(g["rho/step"][()], counts))
        pos = f["particles/grains/position"]
        np.testing.assert_array_equal(pos["step"][()], B + np.arange(10, A + 1, 10))  # snapshot_every
    # the time is the engine's time step counter at the end of the avalanche of that step
    assert time_at[last] == c["engine_step"]
    runs = d.observables["duration"] + 1 - d.observables["truncated"]
    np.testing.assert_array_equal(np.diff(d.observable_times), runs[1:])


def test_redeposited_grains_follow_the_positions(run_file):
    """Between two snapshots, a grain that the file says left and was re-deposited is
    the only kind that can rise: a grain that stays only falls and rolls down."""
    d = load_run(run_file)
    frames, steps = d.snapshots, d.snapshot_steps
    ev = d.events["redeposited"]
    ev_steps = np.repeat(d.observable_steps, d.observables["redeposits"])
    for k in range(1, len(steps)):
        rose = np.flatnonzero(frames[k][:, 1] > frames[k - 1][:, 1])
        left = np.unique(ev[(ev_steps > steps[k - 1]) & (ev_steps <= steps[k])])
        assert set(rose) <= set(left), k


def test_provenance_is_recorded(run_file):
    d = load_run(run_file)
    assert set(d.provenance) == {"granclog", "python", "since_avalanche", *PROVENANCE_PACKAGES}
    assert d.provenance["numpy"] == np.__version__ and d.provenance["h5py"] == h5py.__version__
    assert {k: v for k, v in d.provenance.items() if k != "since_avalanche"} == provenance()
    assert d.provenance["since_avalanche"] == 0


def test_author_argument_environment_and_default(tmp_path, monkeypatch):
    from granclog.store import Pending, default_author, write_checkpoint

    cfg = parse_config(ARCH_TOML)

    def write(path, **kw):
        write_checkpoint(path, cfg, stage="init", counters={"elapsed_s": 0.0}, engine_state={},
                         histograms={}, pending=Pending(), **kw)
        with h5py.File(path, "r") as f:
            return f["h5md/author"].attrs["name"].decode("utf-8")

    monkeypatch.delenv("GRANCLOG_AUTHOR", raising=False)
    monkeypatch.setenv("USER", "alice")
    assert default_author() == "alice" and write(tmp_path / "a.h5") == "alice"
    monkeypatch.setenv("GRANCLOG_AUTHOR", "Bob B.")
    assert write(tmp_path / "b.h5") == "Bob B."
    assert write(tmp_path / "c.h5", author=AUTHOR) == AUTHOR   # the argument (config) first
    assert write(tmp_path / "c.h5", author="someone else") == AUTHOR   # an existing file keeps its own
