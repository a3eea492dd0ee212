"""Resume exactness: kill -9 at random moments, SIGINT/SIGTERM, stop/resume, second writer."""

from __future__ import annotations

import os
import random
import signal
import time

import numpy as np
import pytest

from granclog.config import parse_config
from granclog.runner.experiment import run_experiment
from granclog.runner.resume import is_complete
from granclog.store import load_run
from tests.conftest import SMALL_TOML, assert_same_run, granclog_popen, granclog_proc

#: long enough that a run takes a few seconds when checkpointing after every avalanche
KILL_TOML = SMALL_TOML.replace("avalanches = 40", "avalanches = 600").replace(
    "snapshot_every = 10", "snapshot_every = 50")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """Uninterrupted runs of KILL_TOML (subprocess) and SMALL_TOML (in-process)."""
    d = tmp_path_factory.mktemp("ref")
    cfg = d / "kill.toml"
    cfg.write_text(KILL_TOML)
    out = d / "ref.h5"
    # the checkpoint cadence does not change the results: the reference checkpoints rarely
    p = granclog_proc("run", cfg, "-o", out, "-q", "--set", "output.checkpoint_every_s=1000")
    assert p.returncode == 0, p.stderr
    small = d / "small.h5"
    run_experiment(parse_config(SMALL_TOML), small)
    return {"kill": load_run(out), "small": load_run(small), "small_path": small}


def _file_id(path):
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


def _wait_for_new_checkpoint(proc, path, old_id, timeout=120):
    """Wait until ``proc`` has committed a checkpoint (the file was replaced)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            return False
        fid = _file_id(path)
        if fid is not None and fid != old_id:
            return True
        time.sleep(0.005)
    raise AssertionError("no checkpoint appeared")


def test_stop_and_resume_in_process_is_exact(tmp_path, reference):
    cfg = parse_config(SMALL_TOML)
    out = tmp_path / "pieces.h5"
    sizes = iter([1, 2, 3, 5, 8, 13, 21, 34] * 10)
    statuses = []
    while True:
        s = run_experiment(cfg, out, stop_after=next(sizes))
        statuses.append(s.status)
        if s.status == "done":
            break
        assert not is_complete(out, cfg)
    assert statuses.count("stopped") >= 3
    assert_same_run(load_run(out), reference["small"])
    assert is_complete(out, cfg)
    assert not is_complete(out, cfg.with_values(**{"hole.R": 1.5}))
    assert run_experiment(cfg, out).status == "already-done"


def test_sigkill_at_random_moments_resumes_exactly(tmp_path, reference):
    rnd = random.Random(12345)
    cfg = tmp_path / "kill.toml"
    cfg.write_text(KILL_TOML)
    out = tmp_path / "killed.h5"
    kills, stages_killed = 0, []
    for attempt in range(40):
        if kills >= 6:
            break
        old = _file_id(out)
        proc = granclog_popen("run", cfg, "-o", out, "-q")
        try:
            if not _wait_for_new_checkpoint(proc, out, old):
                break  # finished before we could kill it
            time.sleep(rnd.uniform(0.0, 0.5))
            if proc.poll() is not None:
                break
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
            kills += 1
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        d = load_run(out)  # every kill leaves a readable file
        stages_killed.append((d.stage, d.n_measured))
        assert d.n_measured == d.counters["measured"]
    print("kills landed at (stage, measured):", stages_killed)
    assert kills >= 5, f"only {kills} kills landed: {stages_killed}"
    assert any(stage != "done" for stage, _ in stages_killed)
    p = granclog_proc("run", cfg, "-o", out, "-q")
    assert p.returncode == 0, p.stderr
    assert_same_run(load_run(out), reference["kill"])
    assert not (tmp_path / "killed.h5.tmp").exists()


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.parametrize("sig,code,name,inherit_ignored", [
    (signal.SIGINT, 130, "SIGINT", False),
    (signal.SIGTERM, 143, "SIGTERM", False),
    (signal.SIGHUP, 129, "SIGHUP", False),
    # a background job of a script starts with SIGINT ignored; kill -INT must still checkpoint
    (signal.SIGINT, 130, "SIGINT", True),
], ids=["SIGINT", "SIGTERM", "SIGHUP", "SIGINT-inherited-ignored"])
def test_signal_checkpoints_and_exits_cleanly(tmp_path, reference, sig, code, name, inherit_ignored):
    cfg = tmp_path / "sig.toml"
    # far more avalanches than can run before the signal; a long checkpoint interval, so the
    # only mid-measurement checkpoint is the one the signal causes
    cfg.write_text(KILL_TOML.replace("avalanches = 600", "avalanches = 100000")
                   .replace("checkpoint_every_s = 0.0", "checkpoint_every_s = 1000.0"))
    out = tmp_path / "sig.h5"
    proc = granclog_popen("run", cfg, "-o", out, "-q",
                          preexec_fn=_ignore_sigint if inherit_ignored else None)
    t0 = time.monotonic()
    while True:  # wait until the measurement has begun (end-of-burn-in checkpoint)
        assert proc.poll() is None, proc.communicate()
        if out.exists() and load_run(out).stage == "measure":
            break
        assert time.monotonic() - t0 < 120
        time.sleep(0.01)
    time.sleep(0.2)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert f"interrupted by {name}" in err and "resume" in err and "Traceback" not in err
    d = load_run(out)
    n = d.n_measured
    assert d.stage == "measure" and 0 < n < 100000  # the signal's checkpoint
    ref = reference["kill"]  # same scene and seed: the records agree as far as both go
    m = min(n, ref.n_measured)
    for k in ref.observables:
        np.testing.assert_array_equal(d.observables[k][:m], ref.observables[k][:m], err_msg=k)
    # and it resumes where it stopped
    s = run_experiment(d.config_obj(), out, stop_after=3)
    assert s.status == "stopped" and s.measured == n + 3
    d2 = load_run(out)
    np.testing.assert_array_equal(d2.observables["rho"][:n], d.observables["rho"])
    if n + 3 <= ref.n_measured:
        np.testing.assert_array_equal(d2.observables["rho"], ref.observables["rho"][:n + 3])


def test_sighup_checkpoints_and_the_same_command_resumes_exactly(tmp_path, reference):
    """A closed ssh login: SIGHUP checkpoints like SIGTERM, exit 129; running the same
    command again finishes with the records of an uninterrupted run."""
    cfg = tmp_path / "hup.toml"
    cfg.write_text(KILL_TOML)  # a checkpoint after every avalanche: seconds to run
    out = tmp_path / "hup.h5"
    proc = granclog_popen("run", cfg, "-o", out, "-q")
    try:
        t0 = time.monotonic()
        while True:  # a checkpoint of the measurement
            assert proc.poll() is None, proc.communicate()
            if out.exists() and load_run(out, arrays=False).n_measured > 0:
                break
            assert time.monotonic() - t0 < 120
            time.sleep(0.01)
        proc.send_signal(signal.SIGHUP)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 129, err
    assert "interrupted by SIGHUP" in err and "Traceback" not in err
    d = load_run(out)
    assert d.stage == "measure" and 0 < d.n_measured < 600
    p = granclog_proc("run", cfg, "-o", out, "-q")
    assert p.returncode == 0, p.stderr
    assert_same_run(load_run(out), reference["kill"])


def test_second_writer_refused_after_the_lock_file_was_deleted(tmp_path):
    """Deleting OUT.lock under a running writer: the writer recreates it at once, and a
    second writer is refused in one line (exit 1) as if nothing had happened."""
    cfg = tmp_path / "long.toml"
    cfg.write_text(KILL_TOML.replace("avalanches = 600", "avalanches = 100000"))
    out = tmp_path / "busy.h5"
    lock = tmp_path / "busy.h5.lock"
    first = granclog_popen("run", cfg, "-o", out, "-q")
    try:
        assert _wait_for_new_checkpoint(first, out, None)
        lock.unlink()
        t0 = time.monotonic()
        while not (lock.exists() and lock.read_text().strip() == str(first.pid)):
            assert first.poll() is None, first.communicate()
            assert time.monotonic() - t0 < 60, "the writer did not recreate its lock file"
            time.sleep(0.01)
        _assert_second_writer_refused(first, cfg, out)
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=60)
    assert first.returncode == 143
    assert load_run(out).n_measured > 0


def _assert_second_writer_refused(first, cfg, out):
    """A second ``granclog run`` on the file that ``first`` is writing: one line, exit 1."""
    p = granclog_proc("run", cfg, "-o", out)
    assert first.poll() is None, "first writer ended too early for the test"
    assert p.returncode == 1, p.stderr
    assert "another granclog process" in p.stderr and f"pid {first.pid}" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_second_writer_refused(tmp_path):
    cfg = tmp_path / "long.toml"
    cfg.write_text(KILL_TOML.replace("avalanches = 600", "avalanches = 100000"))
    out = tmp_path / "busy.h5"
    first = granclog_popen("run", cfg, "-o", out, "-q")
    try:
        assert _wait_for_new_checkpoint(first, out, None)
        _assert_second_writer_refused(first, cfg, out)
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=60)
    assert first.returncode in (0, 143)
    load_run(out)


def test_config_mismatch_on_resume_in_process(tmp_path, reference):
    from granclog.errors import ConfigError

    out = tmp_path / "r.h5"
    out.write_bytes(reference["small_path"].read_bytes())
    with pytest.raises(ConfigError) as e:
        run_experiment(parse_config(SMALL_TOML, ["dynamics.delta=0.05"]), out)
    assert e.value.key == "dynamics.delta"
    # the checkpoint cadence may change on resume
    s = run_experiment(parse_config(SMALL_TOML, ["output.checkpoint_every_s=5"]), out)
    assert s.status == "already-done"


def test_raising_the_avalanche_target_extends_a_finished_run(tmp_path, reference):
    """A finished 20-avalanche run asked for 40 measures 20 more, exactly as the
    40-avalanche run from the start did; the file then says 40."""
    from granclog.errors import ConfigError

    cfg40 = parse_config(SMALL_TOML)
    cfg20 = parse_config(SMALL_TOML, ["protocol.avalanches=20"])
    out = tmp_path / "ext.h5"
    assert run_experiment(cfg20, out).status == "done"
    assert is_complete(out, cfg20) and not is_complete(out, cfg40)
    assert load_run(out).n_measured == 20
    with pytest.raises(ConfigError) as e:
        run_experiment(parse_config(SMALL_TOML, ["protocol.avalanches=19"]), out)
    assert e.value.key == "protocol.avalanches" and "20" in str(e.value)
    assert load_run(out).n_measured == 20          # the refused call changed nothing
    assert run_experiment(cfg40, out).status == "done"
    data = load_run(out)
    assert_same_run(data, reference["small"])
    assert data.config_obj().protocol.avalanches == 40
    assert is_complete(out, cfg40)
    assert run_experiment(cfg40, out).status == "already-done"


def test_engine_error_keeps_what_was_measured(tmp_path, reference, monkeypatch):
    from granclog.engine import Engine
    from granclog.errors import EngineError

    cfg = parse_config(SMALL_TOML)
    out = tmp_path / "fail.h5"
    real = Engine.avalanche
    calls = {"n": 0}

    def flaky(self):
        calls["n"] += 1
        if calls["n"] == 5 + 17:  # burn-in has 5 avalanches; fail in measured avalanche 17
            real(self)  # let it mutate the state, then fail
            raise EngineError("no foot to delete (injected)")
        return real(self)

    monkeypatch.setattr(Engine, "avalanche", flaky)
    with pytest.raises(EngineError, match="injected.*after 16 measured"):
        run_experiment(cfg, out)
    d = load_run(out)
    assert d.stage == "measure" and d.n_measured == 16
    monkeypatch.setattr(Engine, "avalanche", real)
    assert run_experiment(cfg, out).status == "done"
    assert_same_run(load_run(out), reference["small"])


# ------------------------------------------------------------------ arch records, older schemas


@pytest.fixture(scope="module")
def arch_reference(tmp_path_factory):
    """An uninterrupted in-process run of ARCH_TOML (the arch records on)."""
    from tests.test_store import ARCH_TOML

    out = tmp_path_factory.mktemp("arch") / "ref.h5"
    assert run_experiment(parse_config(ARCH_TOML), out).status == "done"
    return load_run(out)


def _assert_same_series(a, b, skip_before=0):
    """Records, events, steps, times, snapshots, state and histograms agree (the
    re-deposits from measured record ``skip_before`` on, and none of the burn-in's, when
    ``skip_before``).  The burn-in has no arch series: conftest.assert_same_run assumes
    the burn-in holds the series of the measurement."""
    assert a.stage == b.stage
    for k in b.observables:
        lo = skip_before if k == "redeposits" else 0
        np.testing.assert_array_equal(a.observables[k][lo:], b.observables[k][lo:], err_msg=k)
    for k in b.burnin:
        if not (skip_before and k == "redeposits"):
            np.testing.assert_array_equal(a.burnin[k], b.burnin[k], err_msg=f"burnin {k}")
    assert set(a.observables) == set(b.observables)
    n_old = int(b.observables["redeposits"][:skip_before].sum())
    np.testing.assert_array_equal(a.events["redeposited"], b.events["redeposited"][n_old:])
    if not skip_before:
        np.testing.assert_array_equal(a.burnin_events["redeposited"], b.burnin_events["redeposited"])
    for attr in ("observable_steps", "observable_times", "burnin_steps", "burnin_times",
                 "snapshot_steps", "snapshot_times"):
        np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr), err_msg=attr)
    np.testing.assert_array_equal(a.snapshots, b.snapshots)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.moved_since, b.moved_since)
    assert set(a.histograms) == set(b.histograms)
    for k in a.histograms:
        np.testing.assert_array_equal(a.histograms[k], b.histograms[k], err_msg=k)
    assert ({k: v for k, v in a.counters.items() if k != "elapsed_s"}
            == {k: v for k, v in b.counters.items() if k != "elapsed_s"})


def test_arch_records_resume_exactly(tmp_path, arch_reference):
    """Stopped and resumed in pieces = uninterrupted, the arch series and re-deposits included."""
    from tests.test_store import ARCH_TOML

    cfg = parse_config(ARCH_TOML)
    out = tmp_path / "pieces.h5"
    sizes = iter([1, 3, 7, 2, 9, 4] * 10)
    while run_experiment(cfg, out, stop_after=next(sizes)).status != "done":
        pass
    d = load_run(out)
    assert d.observables["arch_size"].size == 40 and (d.observables["arch_size"] >= 1).all()
    assert "arch_size" not in d.burnin
    _assert_same_series(d, arch_reference)


def test_schema1_file_resumes_exactly_and_is_rewritten(tmp_path, arch_reference, capsys):
    """A week-long run of schema 1 goes on: migrated at the first checkpoint, exact."""
    import h5py

    from tests.test_store import ARCH_TOML, write_schema1

    cfg = parse_config(ARCH_TOML)
    now = tmp_path / "now.h5"
    assert run_experiment(cfg, now, stop_after=23).status == "stopped"  # 17 measured
    old = write_schema1(now, tmp_path / "old.h5")
    capsys.readouterr()
    assert run_experiment(cfg, old, stop_after=1).status == "stopped"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"warning: {old}: a run file of schema 1")
    d = load_run(old)
    assert d.schema_version == 3 and d.migrated == "" and d.n_measured == 18
    with h5py.File(old, "r") as f:
        assert "arch_size" not in f["granclog/state/engine"]
        assert f["h5md/creator"].attrs["name"] == b"granclog"
        assert f["granclog/provenance"].attrs["since_avalanche"] == 23
    assert run_experiment(cfg, old).status == "done"
    assert capsys.readouterr().err == ""  # no more migration
    d = load_run(old)
    np.testing.assert_array_equal(d.observables["redeposits"][:17], -1)
    np.testing.assert_array_equal(d.burnin["redeposits"], -1)
    _assert_same_series(d, arch_reference, skip_before=17)
    assert is_complete(old, cfg)


def test_other_versions_are_said_and_the_run_goes_on(tmp_path, reference, capsys):
    import h5py

    cfg = parse_config(SMALL_TOML)
    out = tmp_path / "v.h5"
    assert run_experiment(cfg, out, stop_after=12).status == "stopped"
    with h5py.File(out, "r+") as f:
        f["granclog/provenance"].attrs["numpy"] = "1.0.0"
    capsys.readouterr()
    assert run_experiment(cfg, out).status == "done"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"warning: {out}: last written with other versions "
                                               f"(numpy 1.0.0 -> {np.__version__})")
    assert_same_run(load_run(out), reference["small"])
    with h5py.File(out, "r") as f:
        pv = f["granclog/provenance"]
        assert pv.attrs["numpy"] == np.__version__ and pv.attrs["since_avalanche"] == 12
        assert pv["0"].attrs["numpy"] == "1.0.0" and pv["0"].attrs["since_avalanche"] == 0
