"""The command line: error boundary, bad configs and files, info, stage commands."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from granclog import MODEL_VERSION
from granclog.analysis import outflow_stats
from granclog.store import load_run
from tests.conftest import SMALL_TOML, assert_same_run, cli_env, granclog_proc, snapshot_dir


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A finished small run (made once for this module)."""
    from granclog.config import parse_config
    from granclog.runner.experiment import run_experiment

    d = tmp_path_factory.mktemp("finished")
    out = d / "done.h5"
    s = run_experiment(parse_config(SMALL_TOML), out)
    assert s.status == "done"
    return out


def test_help_is_light():
    code = ("import sys; from granclog.cli import run_cli; rc = run_cli(['--help']); "
            "heavy = [m for m in ('numba', 'h5py', 'matplotlib', 'dask', 'scipy') if m in sys.modules]; "
            "print('HEAVY', heavy); sys.exit(rc)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(), timeout=60)
    assert p.returncode == 0, p.stderr
    assert "HEAVY []" in p.stdout
    for cmd in ("run", "init", "burnin", "info", "plot", "sweep", "tradeoff"):
        assert cmd in p.stdout


def test_the_cli_package_keeps_its_entry_points():
    """granclog.cli is a package of modules by concern; the entry point `granclog.cli:main`,
    `python -m granclog.cli` and the names the tests import from granclog.cli stay."""
    import tomllib

    import click

    import granclog.cli as cli
    from tests.conftest import REPO

    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts == {"granclog": "granclog.cli:main"} and callable(cli.main)
    assert set(cli.cli.commands) == {"run", "init", "burnin", "info", "config", "configs", "plot",
                                     "sweep", "tradeoff", "replay", "export", "plan"}
    assert all(isinstance(getattr(cli, n), click.Command) for n in ("run", "info", "plot", "replay"))
    p = subprocess.run([sys.executable, "-m", "granclog.cli", "--version"], capture_output=True, text=True,
                       env=cli_env(), timeout=60)
    assert p.returncode == 0 and p.stdout.startswith("granclog, version"), p.stderr


# (description, config text or None for "no config file", extra args, key expected in the message)
BAD_CLI = [
    ("toml syntax", "[bin\nLx = 3\n", [], "cfg.toml"),
    ("unknown section", SMALL_TOML + "[extra]\na = 1\n", [], "extra"),
    ("unknown key", SMALL_TOML.replace("N = 150", "N = 150\nNN = 3"), [], "grains.NN"),
    ("negative Lx", SMALL_TOML.replace("Lx = 20.0", "Lx = -20.0"), [], "bin.Lx"),
    ("nan delta", SMALL_TOML + "[dynamics]\ndelta = nan\n", [], "dynamics.delta"),
    ("bool N", SMALL_TOML.replace("N = 150", "N = true"), [], "grains.N"),
    ("R wider than bin", SMALL_TOML.replace("R = 1.0", "R = 10.0"), [], "hole.R"),
    ("R list in run", SMALL_TOML.replace("R = 1.0", "R = [1.0, 1.5]"), [], "hole.R"),
    ("negative count", SMALL_TOML.replace("avalanches = 40", "avalanches = -40"), [], "protocol.avalanches"),
    ("pile too high", SMALL_TOML.replace("N = 150", "N = 5000"), [], "bin.Ly"),
    ("set negative N", SMALL_TOML, ["--set", "grains.N=-5"], "grains.N"),
    ("set float N", SMALL_TOML, ["--set", "grains.N=1.5"], "grains.N"),
    ("set bool N", SMALL_TOML, ["--set", "grains.N=true"], "grains.N"),
    ("set R list", SMALL_TOML, ["--set", "hole.R=[1,2]"], "hole.R"),
    ("set R huge", SMALL_TOML, ["--set", "hole.R=100"], "hole.R"),
    ("set R nan", SMALL_TOML, ["--set", "hole.R=nan"], "hole.R"),
    ("set delta > stencil", SMALL_TOML, ["--set", "dynamics.delta=0.8"], "dynamics.delta"),
    ("set delta inf", SMALL_TOML, ["--set", "dynamics.delta=inf"], "dynamics.delta"),
    ("set epsilon 0", SMALL_TOML, ["--set", "dynamics.epsilon=0"], "dynamics.epsilon"),
    ("set edge", SMALL_TOML, ["--set", "hole.edge=square"], "hole.edge"),
    ("set unknown", SMALL_TOML, ["--set", "nosuch.key=1"], "nosuch.key"),
    ("set without =", SMALL_TOML, ["--set", "grains.N"], "grains.N"),
    ("set snapshot_every", SMALL_TOML, ["--set", "measure.snapshot_every=-1"], "measure.snapshot_every"),
    ("set checkpoint str", SMALL_TOML, ["--set", "output.checkpoint_every_s=abc"], "output.checkpoint_every_s"),
    ("set Ly too low", SMALL_TOML, ["--set", "bin.Ly=10"], "bin.Ly"),
    ("set tiny radius", SMALL_TOML, ["--set", "grains.radius=0.0001"], "grains.radius"),
    ("set seed", SMALL_TOML, ["--set", "seed=-1"], "seed"),
    ("set angle bin", SMALL_TOML, ["--set", "measure.angle_bin_deg=0"], "measure.angle_bin_deg"),
    ("set max_steps", SMALL_TOML, ["--set", "dynamics.max_steps=0"], "dynamics.max_steps"),
    ("set schedule", SMALL_TOML, ["--set", "dynamics.schedule=fast"], "dynamics.schedule"),
    ("set angles every", SMALL_TOML, ["--set", "measure.contact_angles_every=0"], "measure.contact_angles_every"),
    ("missing config file", None, [], "cfg.toml"),
]


def _one_error_line(err: str, key: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("Error: "), err
    assert key in lines[0], err
    assert "Traceback" not in err


@pytest.mark.parametrize("desc,text,args,key", BAD_CLI, ids=[b[0] for b in BAD_CLI])
def test_bad_config_exit_2_and_nothing_written(tmp_path, run_cli, finished_run, desc, text, args, key):
    cfg = tmp_path / "cfg.toml"
    if text is not None:
        cfg.write_text(text)
    # 1) output does not exist: no file may appear
    before = snapshot_dir(tmp_path)
    code, out, err = run_cli(["run", cfg, "-o", tmp_path / "new.h5", *args])
    assert code == 2, (out, err)
    _one_error_line(err, key)
    assert snapshot_dir(tmp_path) == before
    # 2) output is an existing run file: it stays byte-for-byte the same
    existing = tmp_path / "existing.h5"
    shutil.copy2(finished_run, existing)
    before = snapshot_dir(tmp_path)
    code, out, err = run_cli(["run", cfg, "-o", existing, *args])
    assert code == 2, (out, err)
    _one_error_line(err, key)
    assert snapshot_dir(tmp_path) == before


def test_resume_with_other_config_names_key(tmp_path, run_cli, finished_run):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL_TOML)
    existing = tmp_path / "existing.h5"
    shutil.copy2(finished_run, existing)
    before = snapshot_dir(tmp_path)
    code, _, err = run_cli(["run", cfg, "-o", existing, "--set", "hole.R=1.5"])
    assert code == 2
    _one_error_line(err, "hole.R")
    assert "differs" in err and "existing.h5" in err
    assert snapshot_dir(tmp_path) == before


@pytest.mark.parametrize("args,key", [
    (["tradeoff", "{cfg}", "--delta", "abc", "--epsilon", "1e-6"], "--delta"),
    (["tradeoff", "{cfg}", "--delta", "0.1", "--epsilon", "-1"], "--epsilon"),
    (["sweep", "{cfg}", "-o", "{dir}/sw", "--seeds", "0"], "--seeds"),
    (["run", "{cfg}", "--bogus"], "--bogus"),
    (["info"], "PATH"),
])
def test_bad_arguments_exit_2(tmp_path, run_cli, args, key):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL_TOML)
    before = snapshot_dir(tmp_path)
    argv = [a.format(cfg=cfg, dir=tmp_path) for a in args]
    code, _, err = run_cli(argv)
    assert code == 2, err
    assert key in err and "Traceback" not in err
    assert snapshot_dir(tmp_path) == before


def test_bad_config_real_process(tmp_path):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL_TOML)
    p = granclog_proc("run", cfg, "-o", tmp_path / "x.h5", "--set", "dynamics.delta=-1")
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [p.stderr.strip()]
    assert p.stderr.startswith("Error: dynamics.delta:")
    assert not (tmp_path / "x.h5").exists()
    p = granclog_proc("--debug", "run", cfg, "-o", tmp_path / "x.h5", "--set", "dynamics.delta=-1")
    assert p.returncode != 0 and "Traceback" in p.stderr


@pytest.fixture
def bad_files(tmp_path, finished_run):
    from tests.test_store import bad_files as make

    return make(tmp_path)


@pytest.mark.parametrize("kind", ["truncated", "random", "foreign", "empty"])
def test_bad_files_exit_2(tmp_path, run_cli, bad_files, kind):
    path = bad_files[kind]
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL_TOML)
    before = snapshot_dir(tmp_path)
    for argv in (["info", path], ["run", cfg, "-o", path], ["burnin", path], ["plot", path, "-o", tmp_path / "f"]):
        code, _, err = run_cli(argv)
        assert code == 2, (argv, err)
        _one_error_line(err, str(path))
    assert snapshot_dir(tmp_path) == before  # no lock file, no tmp, no figures


def test_info(run_cli, finished_run):
    code, out, err = run_cli(["info", finished_run])
    assert code == 0, err
    d = load_run(finished_run)
    rho = d.observables["rho"].mean()
    assert "stage     done" in out
    assert "measured  40/40 avalanches" in out
    assert f"<rho>     {rho:.4f} [" in out
    st = outflow_stats(d.observables["rho"])
    assert f"[{st.mean_lo:.4f}, {st.mean_hi:.4f}] (95% CI, {st.n_batches} batch means)" in out
    # beside the interval: tau_int, the effective sample size, the batches in tau_int
    assert (f"tau_int {st.tau_int:.1f} avalanches, effective sample size {st.ess:.0f}, "
            f"batches of {st.batch_len:.0f} = {st.batch_tau:.1f} tau_int") in out
    assert ("warning: " in out) == ("pool independent seeds" in out) == st.batches_short
    assert "snapshots 4 at avalanches 15, 25, 35, 45" in out   # one clock: 5 burn-in avalanches first
    assert "N=150" in out and "R=1.0" in out


def test_run_creates_parent_folders(tmp_path, run_cli, small_config):
    out = tmp_path / "runs" / "R=1.25" / "seed=1.h5"
    code, _, err = run_cli(["run", small_config, "-o", out, "--set", "hole.R=1.25",
                            "--set", "protocol.avalanches=3", "-q"])
    assert code == 0, err
    d = load_run(out)
    assert d.stage == "done" and d.n_measured == 3 and d.config["hole"]["R"] == 1.25


def test_rerun_finished_does_nothing(tmp_path, run_cli, finished_run):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL_TOML)
    out = tmp_path / "done.h5"
    shutil.copy2(finished_run, out)
    before = snapshot_dir(tmp_path)
    code, _, err = run_cli(["run", cfg, "-o", out])
    assert code == 0
    assert "already finished" in err and "nothing to do" in err
    assert snapshot_dir(tmp_path) == before


def test_stage_commands_equal_one_run(tmp_path, run_cli, finished_run):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL_TOML)
    out = tmp_path / "staged.h5"
    code, _, err = run_cli(["init", cfg, "-o", out, "-q"])
    assert code == 0, err
    d = load_run(out)
    assert d.stage == "burnin" and d.counters["hole_open"] == 0 and d.counters["deposited"] == 150
    assert d.histograms["angles_initial"].sum() > 0
    code, _, err = run_cli(["burnin", out, "-q"])
    assert code == 0, err
    d = load_run(out)
    assert d.stage == "measure" and d.n_measured == 0 and len(d.burnin["rho"]) == 6  # opening + 5
    code, _, err = run_cli(["burnin", out])
    assert code == 0 and "nothing to do" in err
    code, _, err = run_cli(["run", cfg, "-o", out, "-q"])
    assert code == 0, err
    assert_same_run(load_run(out), load_run(finished_run))


def test_run_records_are_sane(finished_run):
    d = load_run(finished_run)
    assert d.stage == "done" and d.n_measured == 40
    B = d.burnin["rho"].size - 1   # one clock: the opening flow is avalanche 0, then the burn-in
    np.testing.assert_array_equal(d.observable_steps, np.arange(B + 1, B + 41))
    assert (d.observables["rho"] >= 1).all()
    assert set(np.unique(d.observables["foot"])) <= {0, 1}
    assert d.burnin["foot"][0] == -1  # the opening flow
    assert d.snapshots.shape == (4, 150, 2)
    np.testing.assert_array_equal(d.snapshots[-1], d.positions)
    assert d.positions.shape == (150, 2) and d.moved_since.dtype == bool
    assert d.counters["measured_outflow"] == d.observables["rho"].sum()
    assert d.histograms["angles_samples"] == 8  # 40 avalanches, one sample every 5


@pytest.mark.skipif(importlib.util.find_spec("granclog.plot") is None, reason="granclog.plot not written yet")
def test_plot_command(tmp_path, run_cli, finished_run):
    code, out, err = run_cli(["plot", finished_run, "-o", tmp_path / "figs"])
    assert code == 0, err
    figs = [Path(ln) for ln in out.splitlines() if ln.strip()]
    assert figs and all(f.exists() and f.stat().st_size > 0 for f in figs)


def test_plot_only(tmp_path, run_cli, finished_run):
    """--only draws just the named figures; an unknown name is a usage error (exit 2)
    that writes nothing; the CLI's list is the library's."""
    from granclog.cli import PLOT_FIGURES
    from granclog.plot import FIGURES

    assert PLOT_FIGURES == FIGURES
    code, out, err = run_cli(["plot", finished_run, "-o", tmp_path / "f1", "--only", "fig1"])
    assert code == 0, err
    names = {Path(ln).name for ln in out.splitlines() if ln.strip()}
    assert names and all(n.startswith("fig1_snapshot") or n == "summary.json" for n in names)
    code, out, err = run_cli(["plot", finished_run, "-o", tmp_path / "f3", "--only", "arches"])
    assert code == 0 and out == "" and "none of the figures asked for (arches)" in err
    assert not (tmp_path / "f3").exists()
    code, out, err = run_cli(["plot", finished_run, "-o", tmp_path / "f2", "--only", "fig9"])
    assert code == 2 and "fig9" in err and not (tmp_path / "f2").exists()


def test_info_folder(tmp_path, run_cli, finished_run):
    (tmp_path / "R=1.0").mkdir()
    shutil.copy2(finished_run, tmp_path / "R=1.0" / "seed=1.h5")
    (tmp_path / "R=1.0" / "seed=2.h5").write_bytes(b"junk")
    code, out, err = run_cli(["info", tmp_path])
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 2
    assert f"seed=1.h5: done    model {MODEL_VERSION}  40/40 avalanches" in lines[0]
    assert "seed=2.h5: unreadable" in lines[1]
    assert ("tau_int" in lines[0]) == outflow_stats(
        load_run(finished_run).observables["rho"]).batches_short
    # a run whose outflow keeps a slow level (first half 1, second half 9) is flagged:
    # tau_int comes out 4.6, and two batches of 20 are 4.4 tau_int
    with h5py.File(tmp_path / "R=1.0" / "seed=1.h5", "r+") as f:
        v = f["observables/rho/value"]
        v[...] = np.where(np.arange(v.shape[0]) < v.shape[0] // 2, 1, 9)
    code, out, err = run_cli(["info", tmp_path])
    assert (f"seed=1.h5: done    model {MODEL_VERSION}  40/40 avalanches  <rho> 5.0000  "
            "(batches shorter than 5 tau_int, tau_int ") in out
    assert out.splitlines()[0].endswith(" avalanches: see granclog info FILE)")
    code, _, err = run_cli(["info", tmp_path / "R=1.0" / "nothing"])
    assert code == 2 and "no such file" in err


def test_progress_log_lines_and_quiet():
    import io

    from granclog.progress import Progress

    buf = io.StringIO()  # not a terminal: plain log lines
    with Progress("measure", 10, stream=buf, log_every=0.0) as p:
        p.update(4, rho=2.5)
    text = buf.getvalue()
    assert "granclog: measure: 4/10 aval" in text and "aval/s" in text and "ETA" in text
    assert "<rho>=2.500" in text
    buf = io.StringIO()
    with Progress("measure", 10, stream=buf, quiet=True) as p:
        p.update(4, rho=2.5)
    assert buf.getvalue() == ""
    buf = io.StringIO()
    with Progress("measure", 10, stream=buf, log_every=1e9) as p:  # throttled: only the final line
        for _ in range(10):
            p.update(1, rho=1.0)
    assert buf.getvalue().count("\n") == 1 and "10/10" in buf.getvalue()


def test_readme_opens_with_two_commands_and_ci_runs_the_same_tests():
    import re

    from tests.conftest import REPO

    readme = (REPO / "README.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)```", readme, flags=re.S)
    install, tests = blocks[0].strip(), blocks[1].strip()
    assert install == "python3 -m venv .venv && . .venv/bin/activate && pip install . && granclog run"
    assert tests == "pip install '.[test]' && python -m pytest"
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert "set -euxo pipefail" in ci
    assert "pip install '.[test]'" in ci and "python -m pytest" in ci
    assert os.access(REPO / ".ci" / "run", os.X_OK)


def _as_model(path, version):
    """Stamp a run file as made by another model version (attribute absent: model 1)."""
    with h5py.File(path, "r+") as f:
        if version == 1:
            del f["granclog"].attrs["model_version"]
        else:
            f["granclog"].attrs["model_version"] = version


def test_other_model_version_is_refused(tmp_path, run_cli, finished_run):
    """Resume, extend and burn-in of a file of another model version: one line naming both
    versions, exit 2, the file untouched; info says so; plot and info never pool silently."""
    old = tmp_path / "old.h5"
    shutil.copy2(finished_run, old)
    _as_model(old, 1 if MODEL_VERSION != 1 else 99)
    theirs = load_run(old).model_version
    assert theirs != MODEL_VERSION
    before = old.read_bytes()
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(load_run(old).config_toml)
    for argv in (["run", cfg, "-o", old], ["run", cfg, "-o", old, "--set", "protocol.avalanches=80"],
                 ["burnin", old]):
        code, out, err = run_cli(argv)
        assert code == 2, (argv, err)
        assert err.strip().count("\n") == 0 and "Traceback" not in err
        assert f"model version {theirs}" in err and f"model version {MODEL_VERSION}" in err
    assert old.read_bytes() == before
    code, out, err = run_cli(["info", old])
    assert code == 0 and f"model version {theirs}" in out and "cannot resume" in out
    # a folder that mixes versions: info warns, plot refuses
    (tmp_path / "mix").mkdir()
    shutil.copy2(old, tmp_path / "mix" / "a.h5")
    shutil.copy2(finished_run, tmp_path / "mix" / "b.h5")
    code, out, err = run_cli(["info", tmp_path / "mix"])
    assert code == 0 and "mixes model versions" in out
    code, out, err = run_cli(["plot", tmp_path / "mix", "-o", tmp_path / "figs"])
    assert code == 2 and "model versions" in err and not (tmp_path / "figs").exists()
    code, out, err = run_cli(["plot", tmp_path / "mix" / "b.h5", "-o", tmp_path / "figs"])
    assert code == 0, err


def test_avalanches_cut_at_max_steps_are_one_line_each_and_the_stuck_pile_is_a_config_error(tmp_path, run_cli):
    """dynamics.max_steps = 1: the first cut is one `warning:` line (no Python warning with its
    source line), the number cut one more at the end; when the moving pile leaves no arch to
    break, `Error: dynamics.max_steps: ...`, exit 2, the file keeping what was measured, and a
    second run says the same."""
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL_TOML)
    out = tmp_path / "cut.h5"
    p = granclog_proc("run", cfg, "-o", out, "--set", "dynamics.max_steps=1", "-q")
    lines = p.stderr.splitlines()
    assert p.returncode == 2, p.stderr
    assert "RuntimeWarning" not in p.stderr and "rec = step()" not in p.stderr
    assert len(lines) == 3 and lines[0].startswith("warning: avalanche 0 cut at max_steps = 1: "), lines
    d = load_run(out)
    cut = int(d.observables["truncated"].sum() + d.burnin["truncated"].sum())
    assert cut > 1 and lines[1] == (f"warning: {cut} avalanches of this run were cut at dynamics.max_steps"
                                    " = 1 time steps (their records have truncated = 1)")
    assert lines[2].startswith("Error: dynamics.max_steps: ") and "no arch to break" in lines[2]
    assert f"keeps the {d.counters['measured']} avalanches" in lines[2]
    code, _, err = run_cli(["run", cfg, "-o", out, "--set", "dynamics.max_steps=1", "-q"])
    assert code == 2 and err.strip() == lines[2]
    again = load_run(out)
    assert {k: v for k, v in again.counters.items() if k != "elapsed_s"} == \
        {k: v for k, v in d.counters.items() if k != "elapsed_s"}
    assert np.array_equal(again.observables["rho"], d.observables["rho"])


def test_author_without_user_or_logname_is_the_login_name(tmp_path):
    """/h5md/author falls back on the password database, not "unknown", when neither USER nor
    LOGNAME is set (cron, `env -i`)."""
    pwd = pytest.importorskip("pwd")
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(SMALL_TOML)
    env = {k: v for k, v in cli_env().items() if k not in ("USER", "LOGNAME", "GRANCLOG_AUTHOR")}
    p = subprocess.run([sys.executable, "-c", "from granclog.cli import main; main()", "init", str(cfg),
                        "-o", str(tmp_path / "a.h5"), "-q"], env=env, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    with h5py.File(tmp_path / "a.h5", "r") as f:
        author = f["h5md/author"].attrs["name"].decode("utf-8")
    assert author == pwd.getpwuid(os.getuid()).pw_name != "unknown"
