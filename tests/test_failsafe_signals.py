"""Stop signals at the edges: before a run's own handlers exist (while the slow modules
load), from a script's background job (SIGINT inherited as ignored), and click's
"Abort" of a KeyboardInterrupt.  Each is exit 128 + signal, one line, no traceback,
and nothing on disk harmed."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from granclog.config import parse_config
from tests.conftest import SMALL_TOML, cli_env, snapshot_dir

#: a run far longer than any test (it can only end by the signal)
LONG_TOML = SMALL_TOML.replace("avalanches = 40", "avalanches = 1000000")

#: ``python -m granclog ARGS``, sending itself SIGINT at the first import of a slow module
#: (numpy, numba, h5py, matplotlib, distributed, scipy): a signal that comes while they load
TRIP = r"""
import os, runpy, signal, sys
SLOW = {"numpy", "numba", "h5py", "matplotlib", "distributed", "scipy"}
class Trip:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in SLOW:
            sys.meta_path.remove(self)
            print("trip: SIGINT at the import of " + name, file=sys.stderr, flush=True)
            os.kill(os.getpid(), signal.SIGINT)
        return None
sys.meta_path.insert(0, Trip())
sys.argv = ["granclog"] + sys.argv[1:]
runpy.run_module("granclog", run_name="__main__", alter_sys=True)
"""


def _ignore_sigint():
    """preexec_fn: start with SIGINT ignored, as a background job of a script does (`cmd &`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _assert_interrupted(p_returncode, err, signame="SIGINT", code=130):
    assert p_returncode == code, err
    assert f"interrupted by {signame}" in err and "run the same command again" in err, err
    assert "Traceback" not in err and "aborted" not in err, err


@pytest.mark.parametrize("command,inherit_ignored,existing", [
    ("run", False, False),   # Ctrl-C in a terminal (job control on): was rc 1 "Error: aborted"
    ("run", True, True),     # kill -INT to a script's background job: was lost, the run went on
    ("sweep", True, False),
], ids=["run-terminal", "run-background-resume", "sweep-background"])
def test_signal_while_the_slow_modules_load(tmp_path, command, inherit_ignored, existing):
    """The handlers are in place before numpy, numba, h5py or matplotlib is imported: a
    SIGINT at the first such import stops the command with 130 and writes nothing."""
    cfg = tmp_path / "small.toml"
    cfg.write_text(SMALL_TOML)
    out = tmp_path / ("run.h5" if command == "run" else "sweep")
    if existing:  # a checkpoint to resume: it must come out untouched
        from granclog.runner.experiment import run_experiment

        assert run_experiment(parse_config(SMALL_TOML), out, stop_after=2).status == "stopped"
    before = snapshot_dir(tmp_path)
    p = subprocess.run([sys.executable, "-c", TRIP, command, str(cfg), "-o", str(out)],
                       capture_output=True, text=True, env=cli_env(), timeout=300,
                       preexec_fn=_ignore_sigint if inherit_ignored else None)
    assert "trip: SIGINT at the import of" in p.stderr, p.stderr
    _assert_interrupted(p.returncode, p.stderr)
    assert snapshot_dir(tmp_path) == before


def _catches(pid: int, sig: int) -> bool:
    """Whether process ``pid`` has a handler for ``sig`` (Linux: SigCgt of /proc/PID/status)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("SigCgt:"):
                    return bool(int(line.split()[1], 16) >> (sig - 1) & 1)
    except OSError:
        pass
    return False


def _start_long_run(tmp_path, preexec_fn):
    """``python -m granclog run`` of a run that can only end by a signal, started with
    ``preexec_fn`` (the dispositions it inherits); returns the process and its run file."""
    cfg = tmp_path / "long.toml"
    cfg.write_text(LONG_TOML)
    out = tmp_path / "long.h5"
    proc = subprocess.Popen([sys.executable, "-m", "granclog", "run", str(cfg), "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=cli_env(),
                            preexec_fn=preexec_fn)
    return proc, out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/PID/status")
@pytest.mark.parametrize("inherit_ignored", [False, True], ids=["terminal", "background"])
def test_sigint_right_after_start(tmp_path, inherit_ignored):
    """SIGINT as early as granclog can see it (the moment its handlers show in
    /proc/PID/status, before any slow import) to a run that cannot finish first:
    exit 130, and the file, if the run got as far as writing it, is a valid checkpoint."""
    from granclog.store import RunLock, load_run

    proc, out = _start_long_run(tmp_path, _ignore_sigint if inherit_ignored else None)
    try:
        t0 = time.monotonic()
        while not _catches(proc.pid, signal.SIGTERM):  # Python itself never catches SIGTERM
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() - t0 < 120, "granclog never installed its handlers"
            time.sleep(0.001)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    _assert_interrupted(proc.returncode, err)
    if out.exists():
        assert load_run(out, arrays=False).stage in ("init", "burnin", "measure")
        with RunLock(out):  # and no writer holds it
            pass


def _ignore_sighup():
    """preexec_fn: start with SIGHUP ignored, as `nohup` does."""
    signal.signal(signal.SIGHUP, signal.SIG_IGN)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/PID/status")
def test_nohup_keeps_sighup_ignored(tmp_path):
    """A run under `nohup` outlives its terminal: SIGHUP inherited as ignored stays ignored
    (granclog catches SIGINT and SIGTERM, not SIGHUP); SIGTERM still stops it with 143."""
    proc, out = _start_long_run(tmp_path, _ignore_sighup)
    try:
        t0 = time.monotonic()
        while not out.exists():  # the run's own handlers are in place once it writes its file
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() - t0 < 300, "the run never wrote its file"
            time.sleep(0.05)
        assert _catches(proc.pid, signal.SIGTERM) and _catches(proc.pid, signal.SIGINT)
        assert not _catches(proc.pid, signal.SIGHUP)
        proc.send_signal(signal.SIGHUP)
        time.sleep(0.5)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    _assert_interrupted(proc.returncode, err, "SIGTERM", 143)


def test_click_abort_of_a_keyboard_interrupt_is_130(run_cli, monkeypatch):
    """click turns a KeyboardInterrupt into Abort ("Error: aborted", 1): the boundary
    reports it as the interruption it is; a plain Abort stays "aborted"."""
    import click

    from granclog.cli import runs

    def raiser(exc):
        def f(*a, **k):
            raise exc
        return f

    monkeypatch.setattr(runs, "load", raiser(KeyboardInterrupt))
    code, _, err = run_cli(["config"])
    _assert_interrupted(code, err)
    monkeypatch.setattr(runs, "load", raiser(click.Abort))
    code, _, err = run_cli(["config"])
    assert code == 1 and err.strip() == "Error: aborted"


def test_early_handlers_hold_then_raise_and_are_restored():
    """hold(): a stop signal is only recorded; inside early() a held one, or a new one,
    raises KeyboardInterrupt and names itself; afterwards the old handlers are back."""
    from granclog.runner import stop

    saved = {s: signal.getsignal(s) for s in stop.STOP_SIGNUMS}
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        stop.hold()
        signal.getsignal(signal.SIGINT)(signal.SIGTERM, None)  # held: no exception
        with stop.early():
            with pytest.raises(KeyboardInterrupt):
                stop.raise_held()
            assert stop.early_signum() == signal.SIGTERM
        with stop.early():
            stop.raise_held()  # forgotten after the block
            with pytest.raises(KeyboardInterrupt):
                signal.getsignal(signal.SIGHUP)(signal.SIGHUP, None)
            assert stop.early_signum() == signal.SIGHUP
        assert stop.early_signum() == signal.SIGINT  # none
        assert signal.getsignal(signal.SIGHUP) == signal.getsignal(signal.SIGINT)  # hold()'s, restored
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
