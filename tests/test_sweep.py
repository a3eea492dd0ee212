"""granclog sweep: R x seeds on Dask (LocalCluster and an external scheduler), resume, failures.

The scenes are tiny (150 grains in Lx = 20); each Dask test starts real worker
processes on loopback only.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from granclog.config import parse_config, tomllib
from granclog.runner.resume import is_complete
from granclog.runner.sweep import run_sweep
from granclog.runner.sweep_plan import SWEEP_FILE, derive_seed, format_R, plan_sweep, sweep_toml
from granclog.runner.sweep_records import format_summary
from granclog.store import load_run
from tests.conftest import REPO, SMALL_TOML, assert_same_run, cli_env, granclog_popen, granclog_proc

#: the small scene at two hole sizes; rare checkpoints (the cadence does not change results)
SWEEP_TOML = SMALL_TOML.replace("R = 1.0", "R = [1.0, 1.5]").replace(
    "checkpoint_every_s = 0.0", "checkpoint_every_s = 1000.0")
KILL_A = 80
#: long enough (seconds per run, checkpoint after every avalanche) to be killed midway
KILL_TOML = SMALL_TOML.replace("R = 1.0", "R = [1.0, 1.5]").replace(
    "avalanches = 40", f"avalanches = {KILL_A}").replace("snapshot_every = 10", "snapshot_every = 20")


@pytest.fixture
def sweep_config(tmp_path) -> Path:
    p = tmp_path / "sweep.toml"
    p.write_text(SWEEP_TOML)
    return p


def _env_with_venv() -> dict:
    env = cli_env()
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    return env


def _file_state(path: Path):
    """(stage, measured, mtime_ns, bytes) of a run file, or None if there is none."""
    if not path.exists():
        return None
    d = load_run(path, arrays=False)
    return d.stage, int(d.counters.get("measured", 0)), path.stat().st_mtime_ns, path.read_bytes()


# ----------------------------------------------------------------------------- plan (no Dask)


def test_derived_seeds_are_deterministic_distinct_and_in_range():
    assert derive_seed(7, 0) == 7  # seed index 0 keeps the root seed
    seeds = [derive_seed(7, k) for k in range(50)]
    assert seeds == [derive_seed(7, k) for k in range(50)]
    assert len(set(seeds)) == 50
    assert all(0 <= s < 2**63 for s in seeds)
    assert derive_seed(8, 1) != derive_seed(7, 1)
    assert derive_seed(2**63 - 1, 3) < 2**63


def test_plan_names_files_by_R_and_seed_index(tmp_path):
    cfg = parse_config(SWEEP_TOML)
    runs = plan_sweep(cfg, tmp_path, seeds=3)
    assert [(r.R, r.index) for r in runs] == [(R, k) for R in (1.0, 1.5) for k in range(3)]
    assert [r.path.relative_to(tmp_path).as_posix() for r in runs][:4] == [
        "R=1.0/seed=0.h5", "R=1.0/seed=1.h5", "R=1.0/seed=2.h5", "R=1.5/seed=0.h5"]
    for r in runs:
        assert r.cfg.hole.R == r.R and r.cfg.seed == r.seed == derive_seed(7, r.index)
        assert not r.cfg.is_sweep and r.cfg.bin == cfg.bin and r.cfg.protocol == cfg.protocol
    assert format_R(1) == "1.0" and format_R(1.25) == "1.25" and float(format_R(0.1 + 0.2)) == 0.1 + 0.2


def test_other_sweep_in_folder_is_refused_before_running(tmp_path, run_cli, sweep_config):
    out = tmp_path / "sw"
    out.mkdir()
    other = parse_config(SWEEP_TOML.replace("N = 150", "N = 160"))
    (out / SWEEP_FILE).write_text(sweep_toml(other, plan_sweep(other, out, 1), 1, out))
    before = sorted(p.name for p in out.rglob("*"))
    code, _, err = run_cli(["sweep", sweep_config, "-o", out, "-q"])
    assert code == 2
    assert "grains.N" in err and SWEEP_FILE in err
    assert sorted(p.name for p in out.rglob("*")) == before


# ----------------------------------------------------------------------------- LocalCluster


def test_local_cluster_sweep_equals_one_by_one_runs(tmp_path, run_cli, sweep_config):
    out = tmp_path / "sweep"
    table = io.StringIO()
    recs = run_sweep(parse_config(SWEEP_TOML), out, seeds=2, workers=2, quiet=True, out=table)
    assert [(r.R, r.index, r.status) for r in recs] == [
        (1.0, 0, "done"), (1.0, 1, "done"), (1.5, 0, "done"), (1.5, 1, "done")]
    assert all(r.numba_threads == 1 and r.measured == 40 and r.error == "" for r in recs)
    assert [r.numba_compiled for r in recs] == [0] * 4  # the warmed cache served every kernel
    assert "4 runs: 4 done" in table.getvalue()
    plan = plan_sweep(parse_config(SWEEP_TOML), out, 2)
    stored = tomllib.loads((out / SWEEP_FILE).read_text())
    assert stored["seeds"] == 2 and [r["seed"] for r in stored["runs"]] == [r.seed for r in plan]

    # the same four runs one by one: seed index 0 with the shell loop, index 1 with `granclog run`
    ref = tmp_path / "ref"
    one_R = tmp_path / "one.toml"
    one_R.write_text(SWEEP_TOML.replace("R = [1.0, 1.5]", "R = 1.0"))
    p = subprocess.run(["bash", str(REPO / "scripts" / "sweep_R.sh"), str(one_R), str(ref), "1.0", "1.5"],
                       env={**_env_with_venv(), "FIGDIR": ""}, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    for R in (1.0, 1.5):
        code, _, err = run_cli(["run", one_R, "--set", f"hole.R={R}", "--set", f"seed={derive_seed(7, 1)}",
                                "-o", ref / f"R={format_R(R)}" / "seed=1.h5", "-q"])
        assert code == 0, err
    for r in plan:
        mine, theirs = load_run(r.path), load_run(ref / r.path.relative_to(out))
        assert mine.config == theirs.config
        assert_same_run(mine, theirs)
    # different seeds really differ
    a, b = load_run(plan[0].path), load_run(plan[1].path)
    assert not np.array_equal(a.positions, b.positions)

    # `granclog plot DIR` combines the seeds of each R
    from granclog.plot import collect_runs, group_runs

    groups = group_runs(collect_runs([out]))
    assert [(g.R, len(g.runs), g.n_avalanches) for g in groups] == [(1.0, 2, 80), (1.5, 2, 80)]

    # a rerun verifies the files and touches nothing; no cluster is needed (the address is dead)
    before = {r.path: _file_state(r.path) for r in plan}
    recs2 = run_sweep(parse_config(SWEEP_TOML), out, seeds=2, scheduler="tcp://127.0.0.1:9", quiet=True,
                      out=io.StringIO())
    assert [r.status for r in recs2] == ["skipped"] * 4
    assert [r.rho_mean for r in recs2] == [r.rho_mean for r in recs]
    assert {r.path: _file_state(r.path) for r in plan} == before


def test_killed_sweep_resumes_without_redoing_runs(tmp_path):
    cfg_path = tmp_path / "kill.toml"
    cfg_path.write_text(KILL_TOML)
    cfg = parse_config(KILL_TOML)
    out = tmp_path / "sweep"
    plan = plan_sweep(cfg, out, 1)
    proc = granclog_popen("sweep", cfg_path, "-o", out, "--workers", 1, "-q",
                          start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        # kill once one run has finished and another is part-way through its measurement
        t0 = time.monotonic()
        while True:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() - t0 < 150, "no run finished"
            states = []
            for r in plan:
                try:
                    states.append(_file_state(r.path))
                except Exception:  # noqa: BLE001 - a file being replaced
                    states.append(None)
            done = [s for s in states if s and s[0] == "done"]
            partial = [s for s in states if s and s[0] == "measure" and s[1] > 0]
            if done and partial:
                break
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    time.sleep(0.5)  # any orphan would keep writing: make sure nothing does
    at_kill = {r.path: _file_state(r.path) for r in plan}
    assert {r.path: _file_state(r.path) for r in plan} == at_kill
    finished = [p for p, s in at_kill.items() if s and s[0] == "done"]
    assert 1 <= len(finished) < len(plan)

    recs = run_sweep(cfg, out, seeds=1, workers=1, quiet=True, out=io.StringIO())
    for r, rec in zip(plan, recs):
        s = at_kill[r.path]
        assert rec.error == "", rec
        if s is not None and s[0] == "done":
            assert rec.status == "skipped"
            assert _file_state(r.path) == s  # not rewritten: same bytes, same mtime
        elif s is None:
            assert rec.status == "done" and rec.from_stage is None
        else:  # continued from the checkpoint found at the kill, not from scratch
            assert rec.status == "resumed"
            assert (rec.from_stage, rec.from_measured) == s[:2]
        assert is_complete(r.path, r.cfg)
        d = load_run(r.path)
        B = d.burnin["rho"].size - 1   # the global avalanche clock: measured ones follow the burn-in
        np.testing.assert_array_equal(d.observable_steps, np.arange(B + 1, B + KILL_A + 1))  # no duplicates
    assert any(rec.status == "resumed" and rec.from_measured > 0 for rec in recs)
    assert not list(out.rglob("*.tmp*"))


def test_ctrl_c_stops_the_worker_with_a_checkpoint_and_exits_130(tmp_path):
    """Ctrl-C: the worker checkpoints its run at the end of the current avalanche and stops
    (it used to compute on until the cluster killed it, losing that work); the table shows
    the run's own wall time; 130, no traceback, no orphans."""
    cfg_path = tmp_path / "kill.toml"
    # a run far longer than the test, and no timed checkpoint: the only checkpoint in the
    # measurement is the one the stop makes
    cfg_path.write_text(SWEEP_TOML.replace("R = [1.0, 1.5]", "R = 1.0").replace(
        "avalanches = 40", "avalanches = 1000000"))
    out = tmp_path / "sweep"
    f = out / "R=1.0" / "seed=0.h5"
    proc = granclog_popen("sweep", cfg_path, "-o", out, "--workers", 1, start_new_session=True)
    try:
        t0 = time.monotonic()
        while True:  # the measurement has begun (its first checkpoint, nothing measured)
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() - t0 < 120, "no checkpoint appeared"
            try:
                s = _file_state(f)
            except Exception:  # noqa: BLE001 - a file being replaced
                s = None
            if s and s[0] == "measure":
                break
            time.sleep(0.02)
        t_signal = time.time()
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        stdout, stderr = proc.communicate(timeout=240)  # generous: a loaded machine closes the cluster slowly
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    assert "interrupted by SIGINT" in stderr and "run the same command again" in stderr
    # the workers got the SIGINT too (the whole group, as from a terminal): they ignore it,
    # and the cluster's shutdown logs nothing
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    row = [ln.split() for ln in stdout.splitlines() if ln.strip().startswith("1.0")]
    assert row and row[0][2] == "interrupted"
    t0 = time.monotonic()  # no orphans: the worker processes (and the resource tracker) go away
    while subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True).returncode == 0:
        assert time.monotonic() - t0 < 15, "processes of the sweep are still running"
        time.sleep(0.1)
    d = load_run(f, arrays=False)  # the table shows what the file holds after the workers stopped
    assert d.stage == "measure" and d.n_measured >= 1 and row[0][3] == f"{d.n_measured}/1000000"
    # the stop's checkpoint came soon (about 1 s; the cluster killed the worker after 4 s before)
    assert f.stat().st_mtime - t_signal < 10
    assert float(row[0][5]) > 0  # the run's wall time, not 0.0


def _ignore_sigint():
    """preexec_fn: start with SIGINT ignored, as a background job of a script does (`cmd &`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.parametrize("signame,inherit_ignored,code", [
    ("SIGINT", True, 130),    # `kill -INT` to a sweep a script started in the background
    ("SIGHUP", False, 129),   # the ssh login closed
], ids=["SIGINT-inherited-ignored", "SIGHUP"])
def test_signal_to_a_background_sweep_stops_it_resumably(tmp_path, signame, inherit_ignored, code):
    """The sweep installs its own handlers for SIGINT, SIGTERM and SIGHUP: a SIGINT
    inherited as ignored still stops it, SIGHUP stops it like SIGTERM; it exits 128 +
    signal with the table, no traceback, and every run resumes from its checkpoint."""
    from granclog.runner.experiment import run_experiment

    cfg_path = tmp_path / "long.toml"
    cfg_path.write_text(KILL_TOML.replace(f"avalanches = {KILL_A}", "avalanches = 1000000"))
    cfg = parse_config(cfg_path.read_text())
    out = tmp_path / "sweep"
    plan = plan_sweep(cfg, out, 1)
    proc = granclog_popen("sweep", cfg_path, "-o", out, "--workers", 2, start_new_session=True,
                          preexec_fn=_ignore_sigint if inherit_ignored else None)
    try:
        t0 = time.monotonic()
        while True:  # both runs have measured a checkpointed avalanche
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() - t0 < 150, "no checkpoint appeared"
            try:
                states = [_file_state(r.path) for r in plan]
            except Exception:  # noqa: BLE001 - a file being replaced
                states = [None]
            if all(s and s[0] == "measure" and s[1] > 0 for s in states):
                break
            time.sleep(0.05)
        os.kill(proc.pid, getattr(signal, signame))  # the sweep's process only, as `kill` does
        stdout, stderr = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == code, stderr
    assert f"interrupted by {signame}" in stderr and "Traceback" not in stderr, stderr
    assert "2 runs: 2 interrupted" in stdout
    t0 = time.monotonic()  # the workers are gone
    while subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True).returncode == 0:
        assert time.monotonic() - t0 < 15, "processes of the sweep are still running"
        time.sleep(0.1)
    for r in plan:  # resumable: the checkpoint loads and the run goes on from it
        before = load_run(r.path, arrays=False).n_measured
        s = run_experiment(r.cfg, r.path, stop_after=2)
        assert s.status == "stopped" and s.measured == before + 2


def test_stop_handlers_are_installed_and_restored(monkeypatch):
    """The handlers replace even an inherited SIG_IGN, raise once, and are put back."""
    from granclog.runner.stop import STOP_SIGNAL_NAMES
    from granclog.runner.sweep_exec import install_stop_handlers

    names = [n for n in STOP_SIGNAL_NAMES if hasattr(signal, n)]
    assert {"SIGINT", "SIGTERM", "SIGHUP"} <= set(STOP_SIGNAL_NAMES)
    saved = {n: signal.getsignal(getattr(signal, n)) for n in names}
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        got = {}
        old = install_stop_handlers(got)
        assert old[signal.SIGINT] == signal.SIG_IGN
        for n in names:
            assert callable(signal.getsignal(getattr(signal, n)))
        with pytest.raises(KeyboardInterrupt):
            signal.getsignal(signal.SIGHUP)(signal.SIGHUP, None)
        assert got == {"signum": signal.SIGHUP}
        signal.getsignal(signal.SIGINT)(signal.SIGINT, None)  # a second signal: shutdown goes on
        assert got == {"signum": signal.SIGHUP}
        for sig, h in old.items():
            signal.signal(sig, h)
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        for n, h in saved.items():
            signal.signal(getattr(signal, n), h)


def test_run_one_reports_a_locked_and_a_bad_file(tmp_path):
    """Without Dask: a run another process is writing is "locked", a file at its path that
    is not a run file is "bad-file", each with the line that says what to do."""
    from granclog.store import RunLock
    from granclog.runner.sweep_records import failure_line, run_one, unfinished_message

    runs = plan_sweep(parse_config(SWEEP_TOML), tmp_path, 1)
    runs[0].path.parent.mkdir(parents=True)
    runs[1].path.parent.mkdir(parents=True)
    runs[1].path.write_bytes(b"junk")
    with RunLock(runs[0].path):
        recs = [run_one(r) for r in runs]
    assert [r.status for r in recs] == ["locked", "bad-file"]
    assert recs[0].error == f"another process (pid {os.getpid()}) is writing {runs[0].path}"
    assert failure_line(recs[0]).startswith("granclog sweep: R=1.0 seed 0: another process")
    line = failure_line(recs[1])
    assert line.startswith(f"granclog sweep: R=1.5 seed 0: {runs[1].path}: not an HDF5 file")
    assert line.endswith(f"; move {runs[1].path} away, then run the same command again")
    assert "Error" not in line and "rerun" not in line
    msg = unfinished_message(recs)
    assert msg.startswith("2 of 2 runs did not finish") and "move it away" in msg and "another process" in msg


def test_run_one_checkpoints_and_stops_when_the_sweep_stops(tmp_path):
    """Without Dask (a threading.Event for the sweep's stop): a running run checkpoints at
    the end of its avalanche and returns "interrupted" with its own wall time; the file
    resumes; a run that finds the stop set does not begin."""
    import threading

    from granclog.runner.experiment import run_experiment
    from granclog.runner.sweep_records import run_one
    from granclog.store import RunLock

    # far more avalanches than can run; no timed checkpoint, so only the stop writes one mid-measurement
    cfg = parse_config(SWEEP_TOML.replace("avalanches = 40", "avalanches = 1000000"))
    run = plan_sweep(cfg, tmp_path, 1)[0]
    stop, result = threading.Event(), []
    worker = threading.Thread(target=lambda: result.append(run_one(run, stop)), daemon=True)
    t0 = time.monotonic()
    worker.start()
    while True:  # the measurement has begun (its first checkpoint, nothing measured)
        assert worker.is_alive(), result
        assert time.monotonic() - t0 < 120, "the run never reached its measurement"
        try:
            s = _file_state(run.path)
        except Exception:  # noqa: BLE001 - a file being replaced
            s = None
        if s and s[0] == "measure":
            break
        time.sleep(0.01)
    t_stop = time.monotonic()
    stop.set()
    worker.join(timeout=120)  # generous: it stops at the end of the current avalanche
    assert not worker.is_alive(), "the run did not stop"
    got = result[0]
    assert got.status == "interrupted" and got.error == "" and got.traceback == "", got
    assert t_stop - t0 <= got.wall_s <= time.monotonic() - t0  # its own time, not 0.0
    d = load_run(run.path, arrays=False)
    assert d.stage == "measure" and d.n_measured == got.measured >= 1  # the stop's checkpoint
    with RunLock(run.path):  # released
        pass
    s = run_experiment(run.cfg, run.path, stop_after=2)  # and it resumes
    assert s.status == "stopped" and s.measured == got.measured + 2

    other = plan_sweep(cfg, tmp_path, 1)[1]
    rec = run_one(other, stop)  # the sweep is stopping: the run does not begin
    assert rec.status == "interrupted" and rec.measured == 0 and not other.path.exists()


# ----------------------------------------------------------------------------- external scheduler


def _stop(proc):
    if proc is None or proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=15)
    except ProcessLookupError:
        pass


def test_external_scheduler_and_contained_failure(tmp_path, sweep_config):
    env = _env_with_venv()
    env.pop("NUMBA_NUM_THREADS", None)  # the sweep itself must give the workers one thread
    sfile = tmp_path / "scheduler.json"
    logs = tmp_path / "logs"
    logs.mkdir()
    sched = worker = None
    try:
        sched = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(sfile)],
            env=env, start_new_session=True, stdout=open(logs / "s.out", "w"), stderr=subprocess.STDOUT)
        t0 = time.monotonic()
        while not (sfile.exists() and sfile.stat().st_size):
            assert sched.poll() is None, (logs / "s.out").read_text()
            assert time.monotonic() - t0 < 60, "scheduler did not start"
            time.sleep(0.1)
        address = json.loads(sfile.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        worker = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
             "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard"],
            env=env, start_new_session=True, stdout=open(logs / "w.out", "w"), stderr=subprocess.STDOUT)

        out = tmp_path / "sweep"
        bad = out / "R=1.5" / "seed=0.h5"
        bad.parent.mkdir(parents=True)
        bad.write_bytes(b"not an hdf5 file")
        p = granclog_proc("sweep", sweep_config, "-o", out, "--scheduler", address, "-q", timeout=300)
        assert p.returncode == 1, p.stdout + p.stderr
        good = out / "R=1.0" / "seed=0.h5"
        assert is_complete(good, plan_sweep(parse_config(SWEEP_TOML), out, 1)[0].cfg)
        lines = p.stdout.splitlines()
        assert any(" 1.5 " in ln and " bad-file " in ln for ln in lines), p.stdout
        assert any(" 1.0 " in ln and " done " in ln for ln in lines), p.stdout
        # reported once, with its parameters and the file to move away (a rerun cannot help)
        bad_lines = [ln for ln in p.stderr.splitlines() if "R=1.5 seed 0" in ln]
        assert len(bad_lines) == 1 and str(bad) in bad_lines[0] and f"move {bad} away" in bad_lines[0]
        assert "rerun" not in p.stderr and "FileFormatError" not in p.stderr

        # a rerun retries the failed run (once its file is fixed) and skips the finished one
        mtime = good.stat().st_mtime_ns
        bad.unlink()
        recs = run_sweep(parse_config(SWEEP_TOML), out, seeds=1, scheduler=address, quiet=True,
                         out=io.StringIO())
        assert [(r.R, r.status) for r in recs] == [(1.0, "skipped"), (1.5, "done")]
        assert recs[1].numba_threads == 1
        assert good.stat().st_mtime_ns == mtime
        assert is_complete(bad, plan_sweep(parse_config(SWEEP_TOML), out, 1)[1].cfg)
    finally:
        _stop(worker)
        _stop(sched)


def test_summary_table_lists_every_run():
    from granclog.runner.sweep_records import SweepRecord

    recs = [SweepRecord(R=1.0, index=0, seed=7, path="d/R=1.0/seed=0.h5", status="done", measured=40,
                        avalanches=40, rho_mean=1.7, wall_s=2.0),
            SweepRecord(R=1.5, index=1, seed=9, path="d/R=1.5/seed=1.h5", status="failed", measured=0,
                        avalanches=40, rho_mean=float("nan"), wall_s=0.1, error="EngineError: boom")]
    t = format_summary(recs)
    lines = t.splitlines()
    assert lines[0].split()[:6] == ["R", "seed", "status", "avalanches", "<rho>", "wall"]
    assert lines[1].split()[:5] == ["1.0", "0", "done", "40/40", "1.7000"]
    assert lines[2].split()[:5] == ["1.5", "1", "failed", "0/40", "-"]
    assert "2 runs: 1 failed, 1 done" in t
    # why a run failed is reported once, on stderr as it happens, not again under the table
    assert "boom" not in t and len(lines) == 4
    from granclog.runner.sweep_records import failure_line, unfinished_message

    recs[1] = dataclasses.replace(recs[1], wall_s=float("nan"))  # not known: "-"
    assert format_summary(recs).splitlines()[2].split()[5] == "-"
    assert failure_line(recs[1]) == ("granclog sweep: R=1.5 seed 1 (seed 9, d/R=1.5/seed=1.h5) failed: "
                                      "EngineError: boom")
    assert unfinished_message(recs) == "1 of 2 runs did not finish: 1 failed (the same command retries it)"
    assert unfinished_message(recs[:1]) is None


def test_sweep_folder_accepts_what_a_resume_may_change(tmp_path):
    """A sweep folder may gain R values, a higher avalanche target (which extends
    its finished runs) and the invariant checks; any other key is another sweep."""
    from granclog.errors import ConfigError
    from granclog.runner.sweep_plan import check_sweep_file

    cfg = parse_config(SWEEP_TOML)
    (tmp_path / SWEEP_FILE).write_text(sweep_toml(cfg, plan_sweep(cfg, tmp_path, 2), 2, tmp_path))
    for ok in (["protocol.avalanches=500"], ["dynamics.check=true", "dynamics.check_every=10"],
               ["hole.R=[1.0, 1.5, 2.0]"], ["output.checkpoint_every_s=5.0"]):
        check_sweep_file(parse_config(SWEEP_TOML, ok), tmp_path)
    with pytest.raises(ConfigError) as exc:
        check_sweep_file(parse_config(SWEEP_TOML, ["grains.N=151"]), tmp_path)
    assert exc.value.key == "grains.N"
