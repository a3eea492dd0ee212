"""Shared helpers for the runner tests (config, store, CLI, resume)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest


# The signal tests send SIGHUP and SIGTERM to granclog and expect it to stop, as in a terminal.
# Under nohup (or a harness that ignores them) the children would inherit SIG_IGN, which granclog
# keeps on purpose (README: `nohup granclog run ... &` outlives the terminal): the test processes
# start from a terminal's dispositions instead.
for _sig in (signal.SIGHUP, signal.SIGTERM):
    if signal.getsignal(_sig) is signal.SIG_IGN:
        signal.signal(_sig, signal.SIG_DFL)

REPO = Path(__file__).resolve().parents[1]

#: a small, fast scene (~150 grains); checkpoints after every avalanche
SMALL_TOML = """\
seed = 7

[bin]
Lx = 20.0
Ly = 40.0

[grains]
N = 150

[hole]
R = 1.0

[protocol]
burnin_avalanches = 5
avalanches = 40

[measure]
snapshot_every = 10
contact_angles_every = 5
displacements = true

[output]
checkpoint_every_s = 0.0
"""


def cli_env() -> dict:
    """Environment for subprocesses: this source tree first on the path, one numba thread."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("NUMBA_NUM_THREADS", "1")
    return env


#: the granclog command line, run from this source tree with the current interpreter
GRANCLOG = [sys.executable, "-c", "from granclog.cli import main; main()"]


def granclog_proc(*args, **kw) -> subprocess.CompletedProcess:
    """Run ``granclog ARGS`` in a subprocess; returns the completed process (text)."""
    kw.setdefault("capture_output", True)
    kw.setdefault("text", True)
    kw.setdefault("timeout", 300)
    return subprocess.run([*GRANCLOG, *map(str, args)], env=cli_env(), **kw)


def granclog_popen(*args, **kw) -> subprocess.Popen:
    kw.setdefault("stdout", subprocess.PIPE)
    kw.setdefault("stderr", subprocess.PIPE)
    kw.setdefault("text", True)
    return subprocess.Popen([*GRANCLOG, *map(str, args)], env=cli_env(), **kw)


@pytest.fixture
def small_config(tmp_path) -> Path:
    p = tmp_path / "small.toml"
    p.write_text(SMALL_TOML)
    return p


@pytest.fixture
def run_cli(capsys):
    """In-process CLI: ``code, out, err = run_cli([...])``."""
    from granclog.cli import run_cli as _run

    def call(argv):
        capsys.readouterr()
        code = _run([str(a) for a in argv])
        cap = capsys.readouterr()
        return code, cap.out, cap.err

    return call


def snapshot_dir(path: Path) -> dict:
    """{name: (size, mtime_ns, bytes)} of every file under ``path`` (to prove nothing changed)."""
    out = {}
    for p in sorted(Path(path).rglob("*")):
        if p.is_file():
            st = p.stat()
            out[str(p.relative_to(path))] = (st.st_size, st.st_mtime_ns, p.read_bytes())
    return out


def assert_same_run(a, b) -> None:
    """Two RunData hold identical records, positions, snapshots and histograms."""
    import numpy as np

    assert a.stage == b.stage
    assert set(a.observables) == set(b.observables)
    for k in a.observables:
        np.testing.assert_array_equal(a.observables[k], b.observables[k], err_msg=k)
    assert set(a.burnin) == set(b.burnin)
    for k in a.burnin:
        np.testing.assert_array_equal(a.burnin[k], b.burnin[k], err_msg=f"burnin {k}")
    np.testing.assert_array_equal(a.observable_steps, b.observable_steps)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.moved_since, b.moved_since)
    np.testing.assert_array_equal(a.snapshots, b.snapshots)
    np.testing.assert_array_equal(a.snapshot_steps, b.snapshot_steps)
    assert set(a.histograms) == set(b.histograms)
    for k in a.histograms:
        np.testing.assert_array_equal(a.histograms[k], b.histograms[k], err_msg=k)
    ca = {k: v for k, v in a.counters.items() if k != "elapsed_s"}
    cb = {k: v for k, v in b.counters.items() if k != "elapsed_s"}
    assert ca == cb
