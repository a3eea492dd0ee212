"""The command line at its edges: empty or malformed options, a hole no grain can pass,
nothing to average, `info --json`, light imports, shipped configs, a first run's compile,
refused sweep runs, `python -m granclog`."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from granclog import __version__
from granclog.config import load_config, parse_config
from granclog.store import load_run
from tests.conftest import SMALL_TOML, cli_env, granclog_proc, snapshot_dir


def _one_error_line(err: str, *keys: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("Error: "), err
    for k in keys:
        assert k in lines[0], err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture(scope="module")
def done_run(tmp_path_factory) -> Path:
    from granclog.runner.experiment import run_experiment

    out = tmp_path_factory.mktemp("done") / "done.h5"
    assert run_experiment(parse_config(SMALL_TOML), out).status == "done"
    return out


# ----------------------------------------------------------------------------- options


def test_python_dash_m_granclog():
    p = subprocess.run([sys.executable, "-m", "granclog", "--version"], capture_output=True, text=True,
                       env=cli_env(), timeout=60)
    assert p.returncode == 0, p.stderr
    assert __version__ in p.stdout
    p = subprocess.run([sys.executable, "-m", "granclog", "config", "--set", "grains.N=100"],
                       capture_output=True, text=True, env=cli_env(), timeout=60)
    assert p.returncode == 0, p.stderr
    assert parse_config(p.stdout).grains.N == 100


@pytest.mark.parametrize("argv", [
    ["run", "{cfg}", "-o", ""],
    ["run", "-o", " "],
    ["init", "{cfg}", "-o", ""],
    ["init", "{cfg}", "--out="],
    ["plot", "{cfg}", "-o", ""],
    ["sweep", "{cfg}", "-o", ""],
    ["tradeoff", "{cfg}", "--delta", "0.1", "--epsilon", "1e-6", "-o", ""],
], ids=lambda a: " ".join(a))
def test_empty_out_is_refused(tmp_path, monkeypatch, run_cli, argv):
    """`-o ""` used to fall back to the default name (small.h5) without a word."""
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "small.toml"
    cfg.write_text(SMALL_TOML)
    before = snapshot_dir(tmp_path)
    code, _, err = run_cli([a.format(cfg=cfg) for a in argv])
    assert code == 2, err
    _one_error_line(err, "'-o' / '--out'", "empty")
    assert snapshot_dir(tmp_path) == before  # no small.h5, no granclog_default.h5, nothing


@pytest.mark.parametrize("address", ["not an address", "tcp://127.0.0.1", "foo://h:1", "tcp://h:99999", ""])
def test_bad_scheduler_address_is_one_line(tmp_path, run_cli, address):
    cfg = tmp_path / "sweep.toml"
    cfg.write_text(SMALL_TOML.replace("R = 1.0", "R = [1.0, 1.5]"))
    before = snapshot_dir(tmp_path)
    code, _, err = run_cli(["sweep", cfg, "-o", tmp_path / "sw", "--scheduler", address])
    assert code == 2, err
    _one_error_line(err, "--scheduler")
    assert snapshot_dir(tmp_path) == before and not (tmp_path / "sw").exists()


def test_check_scheduler_address_accepts_dask_forms():
    from granclog.errors import ConfigError
    from granclog.runner._dask import check_scheduler_address

    for ok in ("tcp://127.0.0.1:8786", "127.0.0.1:8786", "tls://node-1.cluster:8786", "tcp://[::1]:8786",
               " tcp://localhost:1 "):
        assert check_scheduler_address(ok) == ok.strip()
    with pytest.raises(ConfigError) as e:
        check_scheduler_address("scheduler.json")
    assert e.value.key == "--scheduler" and "tcp://HOST:PORT" in e.value.message


# ----------------------------------------------------------------------------- configs


def test_hole_no_grain_can_pass_is_warned_once(tmp_path, run_cli):
    """One warning line for a run, and one for a whole sweep (not one per run)."""
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL_TOML)
    out = tmp_path / "blocked.h5"
    code, _, err = run_cli(["run", cfg, "-o", out, "--set", "hole.R=0.5", "--set", "protocol.avalanches=5", "-q"])
    assert code == 0, err
    assert err.splitlines() == ["warning: hole.R = 0.5 < grains.radius = 0.707107: the hole's edges are 1 "
                                "apart, narrower than a grain (2 grains.radius = 1.41421): no grain can "
                                "pass the hole; every avalanche has rho = 1"]
    assert (load_run(out).observables["rho"] == 1).all()  # what the warning says
    # the line model lets grains through any R > 0: no warning there
    code, _, err = run_cli(["config", cfg, "--set", "hole.R=0.5", "--set", "hole.edge=line"])
    assert code == 0 and "warning" not in err
    # a sweep over four sizes, two of them blocked: one line, before anything runs
    sweep_dir = tmp_path / "sw"
    sweep_dir.mkdir()
    (sweep_dir / "sweep.toml").write_text("[config]\nseed = 1\n")  # another sweep: refused after the warning
    code, _, err = run_cli(["sweep", cfg, "-o", sweep_dir, "--seeds", "2", "--set", "hole.R=[0.25, 0.5, 1.0, 1.5]"])
    assert code == 2
    warnings = [ln for ln in err.splitlines() if ln.startswith("warning:")]
    assert warnings == ["warning: hole.R = 0.25, 0.5 < grains.radius = 0.707107: the hole's edges are at "
                        "most 1 apart, narrower than a grain (2 grains.radius = 1.41421): no grain can "
                        "pass the hole; every avalanche there has rho = 1"]


def test_zero_avalanches_prints_no_mean(tmp_path, run_cli):
    """protocol.avalanches = 0: nothing to average, so no "<rho> = 0.0000"."""
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL_TOML)
    out = tmp_path / "zero.h5"
    code, _, err = run_cli(["run", cfg, "-o", out, "--set", "protocol.avalanches=0"])
    assert code == 0, err
    assert "finished 0 avalanches, nothing to average" in err and "0.0000" not in err
    code, out_text, _ = run_cli(["info", out])
    assert code == 0 and "measured  0/0 avalanches" in out_text and "<rho>" not in out_text
    assert json.loads(run_cli(["info", out, "--json"])[1])["rho"] is None


def test_info_shows_no_target_of_zero(tmp_path, run_cli):
    """A burn-in without an outflow target shows "7 grains out", not "7/0 grains out"."""
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL_TOML)
    out = tmp_path / "pile.h5"
    assert run_cli(["init", cfg, "-o", out, "-q"])[0] == 0
    code, text, err = run_cli(["info", out])
    assert code == 0, err
    assert "(hole closed, 0/5 avalanches, 0 grains out)" in text
    code, text, err = run_cli(["init", cfg, "-o", tmp_path / "p2.h5", "-q", "--set", "protocol.burnin_outflow=9",
                               "--set", "protocol.burnin_avalanches=0"])
    code, text, err = run_cli(["info", tmp_path / "p2.h5"])
    assert "(hole closed, 0 avalanches, 0/9 grains out)" in text


def test_config_command_prints_the_resolved_toml(tmp_path, run_cli):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL_TOML)
    code, out, err = run_cli(["config", cfg, "--set", "hole.R=[1.0, 1.25]", "--set", "seed=11"])
    assert code == 0, err
    assert parse_config(out) == load_config(cfg, ["hole.R=[1.0, 1.25]", "seed=11"])
    assert "[dynamics]" in out and "epsilon = " in out  # every key, defaults included
    code, out, err = run_cli(["config", "fig2_quick"])
    assert code == 0 and parse_config(out) == load_config("fig2_quick")
    code, out, err = run_cli(["config"])
    assert code == 0 and parse_config(out) == load_config(None)
    # the same checks and one-line errors as `run`
    for args, key in ((["--set", "dynamics.delta=-1"], "dynamics.delta"), (["--set", "bin.Ly=1e308"], "bin.Ly"),
                      (["--set", "grains.N=5000"], "bin.Ly")):
        code, out, err = run_cli(["config", cfg, *args])
        assert code == 2 and out == ""
        _one_error_line(err, key)
        assert run_cli(["run", cfg, "-o", tmp_path / "x.h5", *args])[2] == err
    assert not (tmp_path / "x.h5").exists()


def test_configs_command_and_a_bare_name(tmp_path, monkeypatch, run_cli):
    """`granclog configs` lists the shipped configs; `granclog run NAME` runs one."""
    monkeypatch.chdir(tmp_path)
    code, out, err = run_cli(["configs"])
    assert code == 0, err
    names = [ln.split()[0] for ln in out.splitlines()]
    for n in ("default", "fig1", "fig1_quick", "fig2_quick", "fig3_N300_quick", "fig4", "fig4_wide_quick",
              "arches_quick"):
        assert n in names
    assert any(ln.startswith("fig2_quick") and "Fig. 2, quick" in ln for ln in out.splitlines())
    code, _, err = run_cli(["run", "fig2_quick", "-q", "--set", "grains.N=60", "--set", "protocol.burnin_avalanches=1",
                            "--set", "protocol.avalanches=2", "--set", "measure.snapshot_every=0"])
    assert code == 0, err
    d = load_run(tmp_path / "fig2_quick.h5", arrays=False)  # named after the config, in the current folder
    assert d.stage == "done" and d.config["seed"] == 2 and d.config["bin"]["Lx"] == 25.0
    code, _, err = run_cli(["run", "fig9_quick", "-q"])
    assert code == 2
    _one_error_line(err, "fig9_quick", "granclog configs")


# ----------------------------------------------------------------------------- info


def test_info_json_for_a_file_and_a_folder(tmp_path, run_cli, done_run):
    import shutil

    import numpy as np

    code, out, err = run_cli(["info", done_run, "--json"])
    assert code == 0, err
    assert out.count("\n") == 1
    rec = json.loads(out)
    d = load_run(done_run)
    assert rec["path"] == str(done_run) and rec["stage"] == "done" and rec["n_measured"] == 40
    assert rec["config"] == d.config and rec["counters"]["measured"] == 40
    assert rec["model_version"] == d.model_version and rec["model_current"] is True
    assert rec["snapshots"] == 4 and rec["snapshot_steps"] == [15, 25, 35, 45]   # 5 burn-in avalanches
    rho = rec["rho"]
    assert rho["mean"] == pytest.approx(float(np.mean(d.observables["rho"])))
    assert rho["ci_lo"] < rho["mean"] < rho["ci_hi"] and rho["ci"] == 0.95
    assert isinstance(rho["batches_short"], bool) and rho["tau_int"] > 0

    (tmp_path / "R=1.0").mkdir()
    shutil.copy2(done_run, tmp_path / "R=1.0" / "seed=0.h5")
    (tmp_path / "R=1.0" / "seed=1.h5").write_bytes(b"junk")
    code, out, err = run_cli(["info", tmp_path, "--json"])
    assert code == 0, err
    recs = [json.loads(ln) for ln in out.splitlines()]
    assert [Path(r["path"]).name for r in recs] == ["seed=0.h5", "seed=1.h5"]
    assert recs[0]["rho"]["mean"] == rho["mean"] and "error" not in recs[0]
    assert set(recs[1]) == {"path", "error"} and "not an HDF5 file" in recs[1]["error"]


def test_info_imports_scipy_only_for_an_interval(tmp_path, done_run):
    """`granclog info` of a folder, or of a file without two measured avalanches, needs
    no confidence interval and so no scipy (importing scipy.stats took seconds)."""
    import shutil

    from granclog.runner.experiment import run_experiment

    folder = tmp_path / "folder"
    folder.mkdir()
    shutil.copy2(done_run, folder / "a.h5")
    pile = tmp_path / "pile.h5"
    run_experiment(parse_config(SMALL_TOML), pile, until="init")
    code = ("import sys; from granclog.cli import run_cli; "
            f"rc = [run_cli(['info', {str(folder)!r}]), run_cli(['info', {str(pile)!r}]), "
            f"run_cli(['info', {str(pile)!r}, '--json'])]; "
            "heavy = [m for m in ('scipy', 'numba', 'matplotlib', 'dask') if m in sys.modules]; "
            "print('RC', rc, 'HEAVY', heavy)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(), timeout=120)
    assert "RC [0, 0, 0] HEAVY []" in p.stdout, p.stdout + p.stderr
    # a finished file's interval needs scipy.special only, not scipy.stats (seconds to import)
    code = ("import sys; from granclog.cli import run_cli; "
            f"rc = run_cli(['info', {str(done_run)!r}]); "
            "print('RC', rc, 'STATS', 'scipy.stats' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(), timeout=120)
    assert "RC 0 STATS False" in p.stdout and "95% CI" in p.stdout, p.stdout + p.stderr


# ----------------------------------------------------------------------------- figures, progress, compile


def test_figure_count_counts_figures_not_files():
    from granclog.cli.common import figure_count

    files = [Path(f"d/{n}.{e}") for n in ("fig1_snapshot", "fig2_angles", "laws") for e in ("png", "pdf")]
    assert figure_count(files + [Path("d/summary.json")]) == "3 figures (pdf, png)"
    assert figure_count([Path("d/a.png")]) == "1 figure (png)"
    assert figure_count([]) == "0 figures"


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_progress_rate_starts_after_the_first_update():
    """The first unit pays for the numba kernels (a 100 s compile here): it must not
    enter the rate, which would make the ETA 20 times too long."""
    from granclog.progress import Progress

    clock, buf = _Clock(), io.StringIO()
    p = Progress("measure", 1000, stream=buf, log_every=0.0, clock=clock)
    clock.t = 100.0  # first avalanche: compile + 0.1 s
    p.update(1)
    assert p.rate() is None and "ETA ?" in buf.getvalue()
    clock.t = 110.0  # 100 more avalanches in 10 s
    p.update(100, rho=1.5)
    assert p.rate() == pytest.approx(10.0)
    last = buf.getvalue().splitlines()[-1]
    assert last == "granclog: measure: 101/1000 aval (10.0 aval/s, ETA 90s) <rho>=1.500"
    clock.t = 200.0
    p.update(899)
    p.close()
    lines = buf.getvalue().splitlines()
    assert lines[-1].startswith("granclog: measure: 1000/1000 aval (10.0 aval/s, ETA 0s)")
    assert sum("1000/1000" in ln for ln in lines) == 1  # the final count once, not again at close


def test_kernels_cached(tmp_path):
    from granclog.progress import COMPILE_MESSAGE, compile_notice, kernels_cached

    assert kernels_cached()  # the tests before compiled them (or this suite's conftest did)
    assert not kernels_cached(str(tmp_path / "missing"))
    assert not kernels_cached(str(tmp_path))
    buf = io.StringIO()
    assert compile_notice(buf) is False and buf.getvalue() == ""
    assert "compiling the numba kernels" in COMPILE_MESSAGE


def test_first_run_says_it_compiles(tmp_path):
    """A cold numba cache (a fresh machine): one line says why the first run is slow; the
    next run loads the cache and says nothing.  (The one cold compile of the default
    suite: a pile of 20 grains, so only the deposit kernels, about 10-40 s.)"""
    from granclog.progress import COMPILE_MESSAGE

    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL_TOML.replace("N = 150", "N = 20"))
    env = dict(cli_env(), NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    from tests.conftest import GRANCLOG

    p = subprocess.run([*GRANCLOG, "init", str(cfg), "-o", str(tmp_path / "a.h5")], capture_output=True,
                       text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr
    lines = p.stderr.splitlines()
    assert lines.count(COMPILE_MESSAGE) == 1 and lines[0] == COMPILE_MESSAGE
    assert any(ln.startswith("granclog: deposit: 20/20 grain") for ln in lines[1:])
    p = subprocess.run([*GRANCLOG, "init", str(cfg), "-o", str(tmp_path / "b.h5")], capture_output=True,
                       text=True, env=env, timeout=600)
    assert p.returncode == 0 and COMPILE_MESSAGE not in p.stderr, p.stderr
    assert any(Path(tmp_path / "cache").rglob("*.nbi"))


# ----------------------------------------------------------------------------- refused sweep runs


def test_sweep_reports_each_refused_run_once(tmp_path):
    """A run another process is writing, and a file at a run's path that is not a run
    file: one clear line each (no class names, no "rerun to retry" for a bad file), the
    other runs go on, exit 1 with what to do."""
    from granclog.store import RunLock

    cfg = tmp_path / "sweep.toml"
    cfg.write_text(SMALL_TOML.replace("R = 1.0", "R = [1.0, 1.5, 2.0]").replace("avalanches = 40", "avalanches = 5"))
    out = tmp_path / "sw"
    locked, bad, good = out / "R=1.0" / "seed=0.h5", out / "R=1.5" / "seed=0.h5", out / "R=2.0" / "seed=0.h5"
    bad.parent.mkdir(parents=True)
    bad.write_bytes(b"not a run file")
    locked.parent.mkdir(parents=True)
    with RunLock(locked):  # "another process": this one
        p = granclog_proc("sweep", cfg, "-o", out, "--workers", 1, "-q", timeout=300)
    assert p.returncode == 1, p.stdout + p.stderr
    err = p.stderr
    assert "Traceback" not in err and "RunLockedError" not in err and "FileFormatError" not in err
    assert "rerun" not in err
    lines = err.splitlines()
    lk = [ln for ln in lines if "R=1.0 seed 0" in ln]
    assert lk == [f"granclog sweep: R=1.0 seed 0: another process (pid {os.getpid()}) is writing {locked}; "
                  "run the same command again when that process is done"]
    bd = [ln for ln in lines if "R=1.5 seed 0" in ln]
    assert len(bd) == 1 and str(bad) in bd[0] and bd[0].endswith(
        f"move {bad} away, then run the same command again"), err
    assert lines[-1].startswith("Error: 2 of 3 runs did not finish: 1 with a file at its path")
    assert "1 being written by another process" in lines[-1]
    assert len(lines) == 3, err
    rows = {ln.split()[0]: ln.split()[2] for ln in p.stdout.splitlines()[1:4]}
    assert rows == {"1.0": "locked", "1.5": "bad-file", "2.0": "done"}
    assert load_run(good, arrays=False).stage == "done"
    assert bad.read_bytes() == b"not a run file"  # never touched
