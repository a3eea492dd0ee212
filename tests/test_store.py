"""Run-file layout, atomic checkpoints, lock and bad-file detection (granclog.store)."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest

from granclog.config import parse_config
from granclog.errors import FileFormatError
from granclog.store import (
    RECORD_FIELDS,
    SCHEMA_VERSION,
    Pending,
    RunLock,
    RunLockedError,
    check_file,
    load_run,
    write_checkpoint,
)

from tests.conftest import SMALL_TOML


class Rec:
    def __init__(self, i):
        self.rho, self.duration, self.moves, self.moved_grains, self.foot, self.truncated = (
            i + 1, 2 * i, 3 * i, i, i % 2, 0)


def _write(path, cfg, n_meas, stage="measure", pending=None, start=0):
    N = cfg.grains.N
    pending = Pending() if pending is None else pending
    for i in range(start, start + n_meas):
        pending.add(Rec(i), i + 1, burnin=False)
    pos = np.random.default_rng(0).uniform(1, 10, size=(N, 2))
    write_checkpoint(path, cfg, stage=stage, counters={"measured": start + n_meas, "elapsed_s": 1.5},
                     engine_state={"positions": pos, "scalars": np.arange(3)}, positions=pos,
                     moved_since=np.zeros(N, bool), histograms={"angles_initial": np.ones(360, np.int64)},
                     pending=pending)
    return pos


def test_layout_is_h5md(tmp_path):
    cfg = parse_config(SMALL_TOML)
    out = tmp_path / "run.h5"
    p = Pending()
    p.add(Rec(0), 0, burnin=True)
    p.add_snapshot(0, 12.0, np.zeros((cfg.grains.N, 2)))
    _write(out, cfg, 5, pending=p)
    with h5py.File(out, "r") as f:
        assert list(f["h5md"].attrs["version"]) == [1, 1]
        assert f["h5md/creator"].attrs["name"] == "granclog"
        assert "name" in f["h5md/author"].attrs
        assert f["granclog"].attrs["schema_version"] == SCHEMA_VERSION
        box = f["particles/grains/box"]
        assert box.attrs["dimension"] == 2
        assert [b.decode() if isinstance(b, bytes) else b for b in box.attrs["boundary"]] == ["periodic", "none"]
        np.testing.assert_array_equal(box["edges"][()], [cfg.bin.Lx, cfg.bin.Ly])
        pos = f["particles/grains/position"]
        assert pos["value"].shape == (1, cfg.grains.N, 2) and pos["value"].dtype == np.float64
        assert pos["value"].maxshape == (None, cfg.grains.N, 2)
        assert pos["step"].shape == pos["time"].shape == (1,)
        for name in RECORD_FIELDS:
            assert f[f"observables/{name}/value"].shape == (5,)
            assert f[f"observables/{name}/value"].maxshape == (None,)
            assert f[f"observables/burnin/{name}/value"].shape == (1,)
        np.testing.assert_array_equal(f["observables/rho/step"][()], [1, 2, 3, 4, 5])
        assert parse_config(f["parameters"].attrs["toml"]) == cfg
        assert f["parameters"].attrs["source_toml"] == SMALL_TOML
        assert f["parameters/grains"].attrs["N"] == cfg.grains.N


def test_checkpoints_append_without_duplicates(tmp_path):
    cfg = parse_config(SMALL_TOML)
    out = tmp_path / "run.h5"
    _write(out, cfg, 3)
    _write(out, cfg, 4, start=3)
    d = load_run(out)
    np.testing.assert_array_equal(d.observables["rho"], np.arange(1, 8))
    np.testing.assert_array_equal(d.observable_steps, np.arange(1, 8))
    assert d.counters["measured"] == 7 and d.stage == "measure"
    assert d.histograms["angles_initial"].sum() == 360
    assert d.config_obj() == cfg
    assert not (tmp_path / "run.h5.tmp").exists()


def test_failed_checkpoint_leaves_file_untouched(tmp_path, monkeypatch):
    cfg = parse_config(SMALL_TOML)
    out = tmp_path / "run.h5"
    _write(out, cfg, 3)
    before = out.read_bytes()

    def boom(*a, **k):
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "replace", boom)
    pending = Pending()
    with pytest.raises(OSError):
        _write(out, cfg, 2, start=3, pending=pending)
    assert out.read_bytes() == before
    assert not (tmp_path / "run.h5.tmp").exists()
    assert len(pending) == 2  # records not committed are kept for the next try
    monkeypatch.undo()
    write_checkpoint(out, cfg, stage="measure", counters={"measured": 5, "elapsed_s": 0.0},
                     engine_state={}, positions=np.zeros((cfg.grains.N, 2)),
                     moved_since=np.zeros(cfg.grains.N, bool),
                     histograms={"angles_initial": np.zeros(360, np.int64)}, pending=pending)
    np.testing.assert_array_equal(load_run(out).observables["rho"], np.arange(1, 6))


def test_counter_mismatch_is_detected(tmp_path):
    cfg = parse_config(SMALL_TOML)
    out = tmp_path / "run.h5"
    _write(out, cfg, 3)
    with h5py.File(out, "r+") as f:
        f["granclog/state/counters"].attrs["measured"] = 99
    with pytest.raises(FileFormatError, match="99"):
        load_run(out)


def test_second_lock_refused(tmp_path):
    out = tmp_path / "run.h5"
    with RunLock(out):
        with pytest.raises(RunLockedError, match="another granclog process"):
            RunLock(out).acquire()
    RunLock(out).acquire().release()  # free again


def test_deleted_lock_file_is_recreated_and_refuses_a_second_writer(tmp_path):
    out = tmp_path / "run.h5"
    lock_path = tmp_path / "run.h5.lock"
    first = RunLock(out).acquire()
    lock_path.unlink()  # a cleaner, a user
    first.verify()      # the runner does this after every avalanche and before every checkpoint
    assert lock_path.read_text() == f"{os.getpid()}\n"
    with pytest.raises(RunLockedError, match=f"another granclog process \\(pid {os.getpid()}\\)"):
        RunLock(out).acquire()
    first.release()
    RunLock(out).acquire().release()


def test_writer_whose_deleted_lock_was_taken_stops(tmp_path):
    out = tmp_path / "run.h5"
    first = RunLock(out).acquire()
    (tmp_path / "run.h5.lock").unlink()
    second = RunLock(out).acquire()  # came in before the first writer's next verify
    with pytest.raises(RunLockedError, match="was deleted while this process was writing"):
        first.verify()
    with pytest.raises(RunLockedError):
        first.verify()  # and it stays refused while the second one writes
    second.verify()
    first.release()
    second.release()


def test_lock_is_taken_on_the_file_the_path_names(tmp_path, monkeypatch):
    """The lock file is deleted between open and flock: the lock must not stay on the
    deleted inode (where it would exclude nobody)."""
    import fcntl

    out = tmp_path / "run.h5"
    lock_path = tmp_path / "run.h5.lock"
    real, calls = fcntl.flock, []

    def flock(fd, op):
        calls.append(op)
        if len(calls) == 1:
            lock_path.unlink()
        return real(fd, op)

    monkeypatch.setattr(fcntl, "flock", flock)
    lock = RunLock(out).acquire()
    monkeypatch.undo()
    assert len(calls) == 2
    assert os.fstat(lock._fd).st_ino == os.stat(lock_path).st_ino
    with pytest.raises(RunLockedError):
        RunLock(out).acquire()
    lock.release()


def test_a_run_stops_when_another_process_took_its_deleted_lock(tmp_path, monkeypatch):
    from granclog.engine import Engine
    from granclog.runner.experiment import run_experiment

    cfg = parse_config(SMALL_TOML)
    out = tmp_path / "run.h5"
    real, n, thief = Engine.avalanche, {"n": 0}, []

    def avalanche(self):
        n["n"] += 1
        if n["n"] == 10:
            (tmp_path / "run.h5.lock").unlink()
            thief.append(RunLock(out).acquire())
        return real(self)

    monkeypatch.setattr(Engine, "avalanche", avalanche)
    with pytest.raises(RunLockedError, match="was deleted while this process was writing"):
        run_experiment(cfg, out)
    d = load_run(out)  # the last checkpoint before the theft
    assert d.n_measured == 10 - 5 - 1  # burn-in: 5 avalanches; the 10th was not saved
    thief[0].release()


def test_importing_the_store_does_not_import_fcntl(tmp_path):
    """``fcntl`` only where a lock is taken: reading run files works without it (Windows)."""
    import subprocess
    import sys

    from tests.conftest import cli_env

    cfg = parse_config(SMALL_TOML)
    good = tmp_path / "good.h5"
    _write(good, cfg, 3)
    code = ("import sys\n"
            "import granclog.store, granclog.runner.experiment\n"
            "print('fcntl imported:', 'fcntl' in sys.modules)\n"
            "sys.modules['fcntl'] = None  # as on Windows: import fcntl fails\n"
            f"d = granclog.store.load_run({str(good)!r})\n"
            "print('measured', d.n_measured)\n"
            "try:\n"
            f"    granclog.store.RunLock({str(tmp_path / 'x.h5')!r}).acquire()\n"
            "except granclog.errors.GranclogError as exc:\n"
            "    print('lock:', exc)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(),
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert "fcntl imported: False" in p.stdout and "measured 3" in p.stdout
    assert "lock:" in p.stdout and "needs fcntl.flock" in p.stdout


def bad_files(tmp_path):
    cfg = parse_config(SMALL_TOML)
    good = tmp_path / "good.h5"
    _write(good, cfg, 5)
    data = good.read_bytes()
    trunc = tmp_path / "truncated.h5"
    trunc.write_bytes(data[: len(data) // 2])
    rnd = tmp_path / "random.h5"
    rnd.write_bytes(np.random.default_rng(1).bytes(5000))
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f.create_dataset("data", data=np.arange(10))
        f.attrs["creator"] = "someone else"
    h5md_other = tmp_path / "other_h5md.h5"
    with h5py.File(h5md_other, "w") as f:
        f.create_group("h5md/creator").attrs["name"] = "lammps"
    empty = tmp_path / "empty.h5"
    empty.write_bytes(b"")
    return {"truncated": trunc, "random": rnd, "foreign": foreign, "other_h5md": h5md_other,
            "empty": empty, "missing": tmp_path / "missing.h5", "directory": tmp_path}


@pytest.mark.parametrize("kind,match", [
    ("truncated", "truncated or corrupt"),
    ("random", "not an HDF5 file"),
    ("empty", "not an HDF5 file"),
    ("foreign", "not a granclog run file"),
    ("other_h5md", "lammps"),
    ("missing", "no such file"),
    ("directory", "directory"),
])
def test_bad_files(tmp_path, kind, match):
    path = bad_files(tmp_path)[kind]
    with pytest.raises(FileFormatError, match=match):
        load_run(path)
    with pytest.raises(FileFormatError):
        check_file(path)


def test_top_level_load_run_is_the_store_one_and_import_stays_light():
    import subprocess
    import sys

    import granclog
    from granclog import store

    assert granclog.load_run is store.load_run
    code = "import sys, granclog; assert 'h5py' not in sys.modules; granclog.load_run; print('ok')"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr
