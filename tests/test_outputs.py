"""No command that writes replaces a file granclog did not write (granclog.store.outputs):
``replay -o``, ``plot -o``, ``sweep -o``, ``tradeoff -o``, ``init -o``, ``run -o``."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest

from granclog.config import parse_config
from granclog.runner.experiment import run_experiment
from granclog.errors import ConfigError
from granclog.store import RunLock

from tests.conftest import SMALL_TOML, snapshot_dir

#: the small scene, shorter: burn-in 1 .. 5, measured 6 .. 20, snapshots at 15 and 20
SHORT = ["protocol.avalanches=15"]


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("outputs") / "small.h5"
    run_experiment(parse_config(SMALL_TOML, SHORT), path, quiet=True)
    return path


@pytest.fixture
def config(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(SMALL_TOML)
    return p


def _foreign(tmp_path):
    """A text file, an HDF5 file of someone else and a folder, each with what it holds."""
    text = tmp_path / "notes.h5"
    text.write_text("my notes\n")
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = np.arange(3)
    return {text: "a file that is not HDF5", other: "an HDF5 file that granclog did not write"}


def _refused(run_cli, argv, *says):
    code, out, err = run_cli(argv)
    assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert all(s in err for s in says), err
    return err


# ------------------------------------------------------------------------------------ replay -o


@pytest.mark.parametrize("suffix", ["", ".h5"])
def test_replay_never_replaces_a_run_file(run_file, tmp_path, run_cli, suffix):
    victim = tmp_path / "victim.h5"
    shutil.copy(run_file, victim)
    before = snapshot_dir(tmp_path)
    for source in (run_file, victim):                    # another run file, or the source itself
        _refused(run_cli, ["replay", source, "--avalanche", 16, "-o", f"{tmp_path / 'victim'}{suffix}",
                           "--png", "-q"],
                 f"Error: {victim}: is a granclog run file, not a replay file; granclog replay replaces "
                 "only its own replay files")
    assert snapshot_dir(tmp_path) == before              # untouched, nothing beside it


def test_replay_never_replaces_a_foreign_file(run_file, tmp_path, run_cli):
    for path, what in _foreign(tmp_path).items():
        before = snapshot_dir(tmp_path)
        _refused(run_cli, ["replay", run_file, "--avalanche", 16, "-o", path, "-q"], f"{path}: is {what}")
        assert snapshot_dir(tmp_path) == before
    (tmp_path / "r.gif").write_bytes(b"GIF89a my movie")  # a movie of no replay file
    before = snapshot_dir(tmp_path)
    _refused(run_cli, ["replay", run_file, "--avalanche", 16, "-o", tmp_path / "r", "-q"],
             f"{tmp_path / 'r.gif'}: exists, and no replay file {tmp_path / 'r.h5'} beside it")
    assert snapshot_dir(tmp_path) == before


def test_replay_replaces_its_own_outputs_and_accepts_name_or_name_h5(run_file, tmp_path, run_cli):
    from granclog.runner.replay import read_replay

    for out, k in ((tmp_path / "r", 16), (tmp_path / "r.h5", 17)):
        code, text, err = run_cli(["replay", run_file, "--avalanche", k, "-o", out, "--png", "-q"])
        assert code == 0, err
        assert text.split() == [str(tmp_path / n) for n in ("r.h5", f"r_before_a{k}.png", f"r_clog_a{k}.png")]
        assert read_replay(tmp_path / "r.h5").avalanches[0].step == k
    assert not (tmp_path / "r.h5.h5").exists()
    assert not list(tmp_path.glob("*.lock")) and not list(tmp_path.glob(".*"))   # no lock, no temporary


def test_replay_respects_the_writer_lock(run_file, tmp_path, run_cli):
    """A file a run is writing (here: one whose deposit has not reached its first checkpoint,
    so that only its lock exists) is not touched, and neither is one another replay writes."""
    out = tmp_path / "live.h5"
    with RunLock(out):                                   # "another process": this one
        code, text, err = run_cli(["replay", run_file, "--avalanche", 16, "-o", out, "--png", "-q"])
    assert code == 1 and text == "" and "another granclog process" in err and str(out) in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["live.h5.lock"]    # the writer's lock only


def test_replay_writes_a_png_atomically(run_file, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from granclog.plot.replay_step import fig_replay_step
    from granclog.runner.replay import replay

    rep = replay(run_file, 16)
    png = tmp_path / "p.png"
    png.write_bytes(b"the earlier picture")

    def broken(self, path, **kw):
        with open(path, "wb") as fh:
            fh.write(b"\x89PNG half")
        raise OSError("disk on fire")

    monkeypatch.setattr(Figure, "savefig", broken)
    with pytest.raises(OSError, match="disk on fire"):
        fig_replay_step(rep, 0, png)
    assert png.read_bytes() == b"the earlier picture" and sorted(tmp_path.iterdir()) == [png]


# -------------------------------------------------------------------------------------- plot -o


def test_plot_keeps_what_granclog_did_not_write(run_file, tmp_path, run_cli):
    figdir = tmp_path / "figs"
    (figdir / "mine").mkdir(parents=True)
    for name in ("notes.txt", "figure.png", "fig1.pdf", "mine/summary.json"):
        (figdir / name).write_text(f"{name} of mine\n")
    before = snapshot_dir(figdir)
    for _ in range(2):                                   # and again, over its own files
        code, out, err = run_cli(["plot", run_file, "-o", figdir, "-q"])
        assert code == 0 and "summary.json" in out, err
        now = snapshot_dir(figdir)
        assert {k: now[k] for k in before} == before
    assert len(now) > len(before) + 3


def test_plot_refuses_a_figdir_that_is_a_file_or_a_foreign_summary(run_file, tmp_path, run_cli):
    f = tmp_path / "figs"
    f.write_text("a file\n")
    _refused(run_cli, ["plot", run_file, "-o", f, "-q"], "-o", "is a file")
    assert f.read_text() == "a file\n"
    figdir = tmp_path / "out"
    figdir.mkdir()
    for text in ('{"groups": 1, "budget": 2}\n', "not json\n", "[1, 2]\n"):
        (figdir / "summary.json").write_text(text)
        _refused(run_cli, ["plot", run_file, "-o", figdir, "-q"],
                 f"Error: {figdir / 'summary.json'}: is not a summary.json that granclog plot wrote")
        assert [p.name for p in figdir.iterdir()] == ["summary.json"]
        assert (figdir / "summary.json").read_text() == text


# ------------------------------------------------------------------------- sweep -o, tradeoff -o


def test_sweep_and_tradeoff_refuse_a_folder_of_foreign_files(config, tmp_path, run_cli):
    sweep = ["sweep", config, "--set", "hole.R=[1.0, 1.5]", "-q"]
    trade = ["tradeoff", config, "--delta", "0.1", "--epsilon", "1e-6", "-q"]
    cases = [("notes.txt", "notes.txt", "notes.txt"), (".hidden", ".hidden", ".hidden"),
             ("R=1.0/notes.txt", "R=1.0/notes.txt", "R=1.0/notes.txt"),  # R=1.0 may name a setting (--axis hole.R)
             ("delta=0.1_eps=1e-06/seed=0.h5", "delta=0.1_eps=1e-06", None),
             ("tradeoff.toml", "tradeoff.toml", None), ("sweep.toml", None, "sweep.toml")]
    for name, *blamed in cases:
        out = tmp_path / "o"
        shutil.rmtree(out, ignore_errors=True)
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text("mine\n")
        before = snapshot_dir(out)
        for argv, what, entry in ((sweep, "sweep", blamed[0]), (trade, "trade-off study", blamed[1])):
            if entry is not None:
                _refused(run_cli, [*argv, "-o", out],
                         f"Error: {out}: holds {entry}, which is no part of a granclog {what}")
                assert snapshot_dir(out) == before


def test_a_sweep_folder_of_run_folders_is_accepted(tmp_path):
    """The layout `granclog run -o DIR/R=<R>/seed=<k>.h5` makes (shared with `granclog sweep`),
    with the writer's lock and a checkpoint's temporary."""
    from granclog.store.outputs import check_study_folder

    def check(folder):
        check_study_folder(folder, "sweep.toml", r"R=.+", "sweep")

    check(tmp_path / "new")
    check(tmp_path)                                                    # empty
    for name in ("R=1.0/seed=0.h5", "R=1.0/seed=0.h5.lock", "R=1.5/seed=12.h5.tmp"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_bytes(b"")
    check(tmp_path)
    (tmp_path / "R=1.5" / "seed=x.h5").write_bytes(b"")
    with pytest.raises(ConfigError, match="holds R=1.5/seed=x.h5"):
        check(tmp_path)
    (tmp_path / "sweep.toml").write_text("")                           # a sweep: its own checks judge it
    check(tmp_path)


def test_a_run_file_of_another_config_at_a_runs_path_is_not_touched(run_file, tmp_path):
    from granclog.runner.sweep_plan import plan_sweep
    from granclog.runner.sweep_records import run_one

    runs = plan_sweep(parse_config(SMALL_TOML, ["hole.R=[1.0, 1.5]", *SHORT]), tmp_path, 1)
    runs[1].path.parent.mkdir(parents=True)
    shutil.copy(run_file, runs[1].path)                  # a run of R = 1.0 where R = 1.5's goes
    before = snapshot_dir(tmp_path)
    rec = run_one(runs[1])
    assert rec.status == "bad-file" and "hole.R" in rec.error, rec
    assert snapshot_dir(tmp_path) == before


def test_tradeoff_refuses_a_study_of_another_config(config, tmp_path, run_cli):
    import granclog.runner.tradeoff as tr

    out = tmp_path / "study"
    other = parse_config(SMALL_TOML, ["grains.N=151"])
    axes = tr.axes_of([("dynamics.delta", [0.1], "--delta"), ("dynamics.epsilon", [1e-6], "--epsilon")])
    settings = tr.settings_of(other, axes)
    tr.write_study_file(other, axes, settings, tr.reference_of(settings, axes), tr.default_of(other, axes),
                        tr.plan_study(other, settings, 1, out), 1, out)
    before = snapshot_dir(out)
    _refused(run_cli, ["tradeoff", config, "--delta", "0.1", "--epsilon", "1e-6", "-o", out, "-q"],
             "grains.N", tr.STUDY_FILE)
    assert snapshot_dir(out) == before


# ---------------------------------------------------------------------------- init -o, run -o


def test_init_and_run_resume_only_a_granclog_run_file_of_their_config(run_file, config, tmp_path, run_cli):
    from granclog.runner.replay import replay
    from granclog.store.replay import write_replay

    files = _foreign(tmp_path)
    rep = write_replay(replay(run_file, 16), tmp_path / "rep.h5")
    files[rep] = "a granclog replay file, not a run file"
    other = tmp_path / "other_run.h5"
    shutil.copy(run_file, other)                          # a run of protocol.avalanches = 15
    before = snapshot_dir(tmp_path)
    files = dict(zip(files, ("not an HDF5 file", "an HDF5 file that is not a granclog run file",
                             "a granclog replay file, not a run file")))
    for cmd in ("init", "run"):
        for path, says in files.items():
            _refused(run_cli, [cmd, config, "-o", path, "-q"], f"Error: {path}: ", says)
        _refused(run_cli, ["run", config, "-o", other, "--set", "grains.N=151", "-q"], "grains.N", str(other))
    assert snapshot_dir(tmp_path) == before
