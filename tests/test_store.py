"""Run-file layout, atomic checkpoints, lock, bad-file detection and older schemas (granclog.store)."""

from __future__ import annotations

import os
import shutil

import h5py
import numpy as np
import pytest

from granclog.config import parse_config
from granclog.errors import FileFormatError
from granclog.records import NOT_RECORDED, RECORD_FIELDS
from granclog.store import (
    SCHEMA_VERSION,
    Pending,
    RunLock,
    RunLockedError,
    check_file,
    load_run,
    write_checkpoint,
)

from tests.conftest import SMALL_TOML

#: SMALL_TOML with the arch records on
ARCH_TOML = SMALL_TOML.replace("[measure]\n", "[measure]\narches = true\n")


def record(i):
    """A made-up record of every required series but the counts."""
    return dict(rho=i + 1, duration=2 * i, moves=3 * i, moved_grains=i, foot=i % 2, truncated=0)


def left(i):
    """Made-up re-deposited grains of record ``i``: i % 3 + 1 of them."""
    return {"redeposited": np.arange(i % 3 + 1) + i}


def engine_state(N, pos=None):
    """A made-up engine state of ``N`` deposited grains: what a run file's positions are read from."""
    pos = np.zeros((N, 2)) if pos is None else pos
    return {"positions": pos, "moved_since": np.zeros(N, np.uint8), "scalars": np.array([N, 1, 1])}


def _write(path, cfg, n_meas, stage="measure", pending=None, start=0):
    N = cfg.grains.N
    pending = Pending() if pending is None else pending
    for i in range(start, start + n_meas):
        pending.add(record(i), step=i + 1, time=10.0 * i, burnin=False, events=left(i))
    pos = np.random.default_rng(0).uniform(1, 10, size=(N, 2))
    write_checkpoint(path, cfg, stage=stage,
                     counters={"deposited": N, "measured": start + n_meas, "elapsed_s": 1.5},
                     engine_state=engine_state(N, pos),
                     histograms={"angles_initial": np.ones(360, np.int64)}, pending=pending)
    return pos


def test_layout_is_h5md(tmp_path):
    cfg = parse_config(SMALL_TOML)
    out = tmp_path / "run.h5"
    p = Pending()
    p.add(record(0), step=0, time=3.0, burnin=True, events=left(0))
    p.add_snapshot(0, 12.0, np.zeros((cfg.grains.N, 2)))
    _write(out, cfg, 5, pending=p)
    with h5py.File(out, "r") as f:
        assert list(f["h5md"].attrs["version"]) == [1, 1]
        assert f["h5md/creator"].attrs["name"] == b"granclog"
        assert "name" in f["h5md/author"].attrs
        assert f["granclog"].attrs["schema_version"] == SCHEMA_VERSION == 3
        assert "positions" not in f["granclog/state"] and "moved_since" not in f["granclog/state"]
        box = f["particles/grains/box"]
        assert box.attrs["dimension"] == 2
        assert [b.decode() if isinstance(b, bytes) else b for b in box.attrs["boundary"]] == ["periodic", "none"]
        np.testing.assert_array_equal(box["edges"][()], [cfg.bin.Lx, cfg.bin.Ly])
        pos = f["particles/grains/position"]
        assert pos["value"].shape == (1, cfg.grains.N, 2) and pos["value"].dtype == np.float64
        assert pos["value"].maxshape == (None, cfg.grains.N, 2)
        assert pos["step"].shape == pos["time"].shape == (1,)
        for name in RECORD_FIELDS + ("redeposits",):
            assert f[f"observables/{name}/value"].shape == (5,)
            assert f[f"observables/{name}/value"].maxshape == (None,)
            assert f[f"observables/burnin/{name}/value"].shape == (1,)
            # one step and one time dataset per group, hard-linked into every series
            assert f[f"observables/{name}/step"].id == f["observables/rho/step"].id
            assert f[f"observables/{name}/time"].id == f["observables/rho/time"].id
        assert f["observables/rho/step"].id != f["observables/burnin/rho/step"].id
        assert "arch_size" not in f["observables"]  # optional: only when measured
        np.testing.assert_array_equal(f["observables/rho/step"][()], [1, 2, 3, 4, 5])
        np.testing.assert_array_equal(f["observables/rho/time"][()], [0, 10, 20, 30, 40])
        np.testing.assert_array_equal(f["observables/redeposits/value"][()], [1, 2, 3, 1, 2])
        np.testing.assert_array_equal(f["observables/redeposited/value"][()],
                                      [0, 1, 2, 2, 3, 4, 3, 4, 5])
        np.testing.assert_array_equal(f["observables/redeposited/step"][()],
                                      [1, 2, 2, 3, 3, 3, 4, 5, 5])
        np.testing.assert_array_equal(f["observables/burnin/redeposited/value"][()], [0])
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
    np.testing.assert_array_equal(d.observable_times, 10.0 * np.arange(7))
    np.testing.assert_array_equal(d.events["redeposited"],
                                  np.concatenate([left(i)["redeposited"] for i in range(7)]))
    assert d.schema_version == SCHEMA_VERSION and d.migrated == ""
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
    write_checkpoint(out, cfg, stage="measure",
                     counters={"deposited": cfg.grains.N, "measured": 5, "elapsed_s": 0.0},
                     engine_state=engine_state(cfg.grains.N),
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


# ------------------------------------------------------------------ schemas


def write_schema2(src, dst):
    """Rewrite ``src`` (a run file of this schema, made by ``run_experiment``) as the
    granclog of schema 2 (commit e3cbf27) wrote the same run.

    Schema 2 kept a copy of the engine state's positions (of the deposited grains,
    float64) and ``moved_since`` (bool) as ``/granclog/state/positions`` and
    ``moved_since``.  Checked against a file made by that code: the same objects,
    dtypes, shapes, attributes and values (but the wall time).
    """
    shutil.copyfile(src, dst)
    with h5py.File(dst, "r+") as f:
        f["granclog"].attrs["schema_version"] = 2
        st = f["granclog/state"]
        st["positions"] = st["engine/positions"][: int(st["counters"].attrs["deposited"])]
        st["moved_since"] = st["engine/moved_since"][()].astype(bool)
    return dst


def write_schema1(src, dst):
    """Rewrite ``src`` (a run file of this schema, made by ``run_experiment``) as the
    granclog of schema 1 (0.1.0, commit 3cc24fd) wrote the same run.

    Schema 1 had the state's copy of schema 2 (:func:`write_schema2`), measured
    records and frames numbered 1, 2, ... by measured avalanche, one step dataset
    per series and no time, the arch records in the
    engine state (empty arrays without ``measure.arches``), no re-deposits, no
    provenance, and variable-length strings in ``/h5md``.  Checked against files
    made by that code: the same objects, dtypes, shapes, attributes and values
    (but the wall time).
    """
    write_schema2(src, dst)
    with h5py.File(dst, "r+") as f:
        b = int(f["granclog/state/counters"].attrs["burnin_avalanches"])
        f["granclog"].attrs["schema_version"] = 1
        del f["granclog/provenance"]
        for where, key in (("h5md/creator", "name"), ("h5md/creator", "version"), ("h5md/author", "name")):
            f[where].attrs[key] = f[where].attrs[key].decode()
        eng = f["granclog/state/engine"]
        for key, dtype in (("arch_size", np.int64), ("arch_span", np.float64)):
            el = f.get(f"observables/{key}")
            eng.create_dataset(key, data=el["value"][()] if el is not None else np.zeros(0, dtype))
        for group, offset in (("observables", b), ("observables/burnin", 0)):
            g = f[group]
            steps = g["rho/step"][()] - offset
            values = {n: g[n]["value"][()] for n in RECORD_FIELDS}
            for name in [n for n in g if n != "burnin"]:
                del g[name]
            for name, value in values.items():
                el = g.create_group(name)
                for key, data in (("value", value), ("step", steps)):
                    el.create_dataset(key, data=data, maxshape=(None,), chunks=(1024,))
        step = f["particles/grains/position/step"]
        step[...] = step[()] - b
    return dst


@pytest.fixture(scope="module")
def arch_run(tmp_path_factory):
    """ARCH_TOML stopped in the measurement (this schema) and the same file in schema 1."""
    from granclog.runner.experiment import run_experiment

    d = tmp_path_factory.mktemp("arch")
    now = d / "now.h5"
    assert run_experiment(parse_config(ARCH_TOML), now, stop_after=20)["status"] == "stopped"
    return {"now": now, "old": write_schema1(now, d / "old.h5")}


def test_schema1_file_is_migrated_on_read(arch_run):
    now, old = load_run(arch_run["now"]), load_run(arch_run["old"])
    assert old.schema_version == 1 and now.schema_version == SCHEMA_VERSION
    assert now.migrated == "" and old.provenance == {} and now.provenance
    b = old.counters["burnin_avalanches"]
    assert str(arch_run["old"]) in old.migrated and "schema 1" in old.migrated
    assert f"measured avalanche k is step {b} + k" in old.migrated and "arch records" in old.migrated
    assert "\n" not in old.migrated
    assert now.n_measured == old.n_measured == 14  # opening + 5 burn-in + 14
    for name in now.observables:
        if name != "redeposits":
            np.testing.assert_array_equal(old.observables[name], now.observables[name], err_msg=name)
    for name in now.burnin:
        if name != "redeposits":
            np.testing.assert_array_equal(old.burnin[name], now.burnin[name], err_msg=name)
    assert set(old.observables) == set(now.observables)  # arch_size, arch_span from the state
    # the steps on the global clock and the times rebuilt from the durations: exactly
    for attr in ("observable_steps", "observable_times", "burnin_steps", "burnin_times",
                 "snapshot_steps", "snapshot_times"):
        np.testing.assert_array_equal(getattr(old, attr), getattr(now, attr), err_msg=attr)
    np.testing.assert_array_equal(old.observable_steps, b + np.arange(1, 15))
    assert (old.observables["redeposits"] == NOT_RECORDED).all() and old.events["redeposited"].size == 0
    assert (old.burnin["redeposits"] == NOT_RECORDED).all()
    assert set(old.engine_state) == set(now.engine_state)  # the arch records left the state
    for k in now.engine_state:
        np.testing.assert_array_equal(old.engine_state[k], now.engine_state[k], err_msg=k)
    cheap = load_run(arch_run["old"], arrays=False)  # the arch records need no engine state
    np.testing.assert_array_equal(cheap.observables["arch_size"], now.observables["arch_size"])


def test_schema2_file_is_migrated_on_read(arch_run, tmp_path):
    """Schema 2's copy of the positions and moved_since in /granclog/state is not read: the
    engine state's are, equal to it."""
    old_path = write_schema2(arch_run["now"], tmp_path / "v2.h5")
    now, old = load_run(arch_run["now"]), load_run(old_path)
    assert old.schema_version == 2 and now.schema_version == SCHEMA_VERSION == 3
    assert old.migrated == (f"{old_path}: a run file of schema 2, read as schema 3: the positions and "
                            "moved_since of its engine state read, their copy /granclog/state/positions, "
                            "moved_since dropped; the next checkpoint writes it in schema 3")
    with h5py.File(old_path, "r") as f:
        np.testing.assert_array_equal(old.positions, f["granclog/state/positions"][()])
        np.testing.assert_array_equal(old.moved_since, f["granclog/state/moved_since"][()])
    assert old.positions.shape == (150, 2) and old.moved_since.dtype == bool and old.moved_since.any()
    for attr in ("positions", "moved_since", "observable_steps", "observable_times", "snapshot_steps"):
        np.testing.assert_array_equal(getattr(old, attr), getattr(now, attr), err_msg=attr)
    np.testing.assert_array_equal(load_run(old_path, arrays=False).positions, now.positions)


def test_schema1_file_without_arches_or_burnin(tmp_path):
    """measure.arches off (empty arch arrays in the state) and no burn-in records kept."""
    from granclog.runner.experiment import run_experiment

    cfg = parse_config(SMALL_TOML, ["output.keep_burnin=false"])
    now = tmp_path / "now.h5"
    run_experiment(cfg, now, stop_after=15)
    old = load_run(write_schema1(now, tmp_path / "old.h5"))
    ref = load_run(now)
    assert "arch_size" not in old.observables and "arch records" not in old.migrated
    assert len(old.burnin_steps) == 0
    np.testing.assert_array_equal(old.observable_times, ref.observable_times)
    np.testing.assert_array_equal(old.observable_steps, ref.observable_steps)


def test_damaged_schema1_files(tmp_path, arch_run):
    path = shutil.copyfile(arch_run["old"], tmp_path / "a.h5")
    with h5py.File(path, "r+") as f:
        del f["observables/moves"]
    with pytest.raises(FileFormatError, match="damaged run file: /observables/moves is missing"):
        load_run(path)
    path = shutil.copyfile(arch_run["old"], tmp_path / "b.h5")
    with h5py.File(path, "r+") as f:
        size = f["granclog/state/engine/arch_size"][()]
        del f["granclog/state/engine/arch_size"]
        f["granclog/state/engine/arch_size"] = size[:-1]
    with pytest.raises(FileFormatError, match="13 arch sizes and 14 spans .* for 14 measured"):
        load_run(path)
    path = shutil.copyfile(arch_run["old"], tmp_path / "c.h5")
    with h5py.File(path, "r+") as f:
        f["granclog/state/counters"].attrs["engine_avalanches"] = 25
    with pytest.raises(FileFormatError, match="do not run without gaps to the engine's last avalanche 24"):
        load_run(path)


def test_optional_series_may_be_missing_required_ones_may_not(tmp_path, arch_run):
    path = shutil.copyfile(arch_run["now"], tmp_path / "a.h5")
    with h5py.File(path, "r+") as f:
        del f["observables/arch_span"]
    d = load_run(path)
    assert "arch_span" not in d.observables and "arch_size" in d.observables
    for name in ("redeposits", "duration", "redeposited"):
        path = shutil.copyfile(arch_run["now"], tmp_path / f"{name}.h5")
        with h5py.File(path, "r+") as f:
            del f[f"observables/burnin/{name}"]
        with pytest.raises(FileFormatError, match=f"damaged run file: /observables/burnin/{name} is missing"):
            load_run(path)


def test_mismatched_elements_are_damaged(tmp_path, arch_run):
    path = shutil.copyfile(arch_run["now"], tmp_path / "a.h5")
    with h5py.File(path, "r+") as f:
        f["observables/arch_size/value"].resize(13, axis=0)
    with pytest.raises(FileFormatError, match="/observables series of unequal lengths \\(arch_size\\)"):
        load_run(path)
    path = shutil.copyfile(arch_run["now"], tmp_path / "b.h5")
    with h5py.File(path, "r+") as f:
        f["observables/redeposits/value"][0] += 1
    with pytest.raises(FileFormatError, match="redeposited does not hold the rows that /observables/redeposits"):
        load_run(path)


@pytest.mark.parametrize("schema,match", [(4, "schema version 4 \\(written by a newer granclog\\)"),
                                          (0, "schema version 0, this granclog reads versions 1 to 3")])
def test_unknown_schemas_are_refused(tmp_path, arch_run, schema, match):
    path = shutil.copyfile(arch_run["now"], tmp_path / "a.h5")
    with h5py.File(path, "r+") as f:
        f["granclog"].attrs["schema_version"] = schema
    with pytest.raises(FileFormatError, match=match):
        load_run(path)


def test_an_optional_series_begins_with_the_run_or_never(tmp_path):
    cfg = parse_config(SMALL_TOML)
    out = tmp_path / "run.h5"
    _write(out, cfg, 2)
    p = Pending()
    p.add({**record(2), "arch_size": 3, "arch_span": 2.5}, step=3, time=1.0, burnin=False, events=left(2))
    with pytest.raises(ValueError, match="cannot begin the series 'arch_size' after 2 records"):
        write_checkpoint(out, cfg, stage="measure", counters={"measured": 3, "elapsed_s": 0.0},
                         engine_state={}, histograms={}, pending=p)
    assert load_run(out).n_measured == 2 and len(p) == 1


def test_info_says_how_an_old_file_was_read(arch_run, run_cli):
    """granclog info names the migration of a schema-1 file in one line; a current file has none."""
    code, out, _ = run_cli(["info", str(arch_run["old"])])
    assert code == 0
    line = [ln for ln in out.splitlines() if ln.startswith("  migrated  ")]
    assert len(line) == 1 and "a run file of schema 1, read as schema 3" in line[0]
    assert str(arch_run["old"]) not in line[0]
    code, out, _ = run_cli(["info", str(arch_run["now"])])
    assert code == 0 and "migrated" not in out
