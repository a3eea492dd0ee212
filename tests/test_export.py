"""granclog export: a run file's snapshots and a replay's frames as extended XYZ, GSD and a
LAMMPS dump, checked against the run file with the real readers (OVITO, gsd, freud) where
they are installed (the `test` extra installs them; each test skips, saying why, without)."""

from __future__ import annotations

import importlib
import os

import numpy as np
import pytest

from granclog.config import parse_config
from granclog.errors import ConfigError
from granclog.export import FORMATS, export
from granclog.export.formats import written_by_export
from granclog.export.frames import pick
from granclog.runner.experiment import run_experiment
from granclog.store import load_run

from tests.conftest import SMALL_TOML

SUFFIX = {"extxyz": "xyz", "gsd": "gsd", "lammps": "dump"}


def _reader(name: str, pip: str):
    """The module ``name``, or a skip saying how to install it."""
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        pytest.skip(f"{name} is not installed ({exc}); `pip install {pip}` (the test extra) runs this test")


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    """SMALL_TOML run (N = 150): burn-in 1 .. 5, measured 6 .. 45, snapshots at 15, 25, 35, 45."""
    path = tmp_path_factory.mktemp("export") / "small.h5"
    run_experiment(parse_config(SMALL_TOML), path, quiet=True)
    return path


@pytest.fixture(scope="module")
def exports(run_file, tmp_path_factory):
    """Every snapshot of the run file in each format that can be written here."""
    out, folder = {}, tmp_path_factory.mktemp("exports")
    for fmt in FORMATS:
        try:
            out[fmt] = export(run_file, folder / f"small.{SUFFIX[fmt]}", fmt).path
        except ConfigError as exc:          # gsd without the gsd package (>= 5.0)
            assert fmt == "gsd" and exc.key == "--format", exc
    return out


@pytest.fixture(scope="module")
def replay_file(run_file, tmp_path_factory):
    """Avalanches 23 and 24 replayed from the snapshot at 15, every time step a frame."""
    from granclog.runner.replay import replay
    from granclog.store.replay import write_replay

    return write_replay(replay(run_file, 23, 2), tmp_path_factory.mktemp("replay") / "r.h5")


def read_dump(path) -> list[dict]:
    """The frames of an export's LAMMPS dump, read with numpy: step, box, and the columns."""
    frames, lines = [], open(path).read().splitlines()
    i = 0
    while i < len(lines):
        n = int(lines[i + 3])
        names = lines[i + 8].split()[2:]
        rows = np.array([r.split() for r in lines[i + 9:i + 9 + n]], dtype=float)
        frame = {name: rows[:, c] for c, name in enumerate(names)}
        frame.update(step=int(lines[i + 1]), head=lines[i],
                     box=[tuple(map(float, lines[i + 5 + d].split())) for d in range(3)])
        frames.append(frame)
        i += 9 + n
    return frames


def _distance(a, b, Lx):
    dx = (a[:, 0] - b[:, 0] + 0.5 * Lx) % Lx - 0.5 * Lx
    return np.hypot(dx, a[:, 1] - b[:, 1])


# -------------------------------------------------------------------------------- frames


def test_pick_all_last_one_step_and_ranges():
    steps = np.array([15, 25, 35, 45])
    assert list(pick(steps, "all", "f")) == [0, 1, 2, 3]
    assert list(pick(steps, "last", "f")) == [3]
    assert list(pick(steps, "25", "f")) == [1]
    assert list(pick(steps, "25:35", "f")) == [1, 2]
    assert list(pick(steps, ":25", "f")) == [0, 1]
    assert list(pick(steps, "35:", "f")) == [2, 3]
    for bad in ("26", "15:30", "first", "35:15", "1.5"):
        with pytest.raises(ConfigError) as e:
            pick(steps, bad, "f")
        assert e.value.key == "--frames"


def test_run_export_holds_every_snapshot_and_what_each_grain_did(run_file, exports):
    d = load_run(run_file)
    frames = read_dump(exports["lammps"])
    assert [f["step"] for f in frames] == list(d.snapshot_steps)
    grains, counts = d.events["redeposited"], d.observables["redeposits"]
    at = np.repeat(d.observable_steps, counts)
    Lx = d.config["bin"]["Lx"]
    for k, f in enumerate(frames):
        pos = d.snapshots[k]
        np.testing.assert_array_equal(np.column_stack([f["x"], f["y"]]), pos)   # exact text
        np.testing.assert_array_equal(f["id"], np.arange(1, 151))
        np.testing.assert_array_equal(f["grain"], np.arange(150))
        assert (f["z"] == 0).all() and (f["radius"] == d.config["grains"]["radius"]).all()
        assert f["box"] == [(0, Lx), (0, d.config["bin"]["Ly"]), (-f["radius"][0], f["radius"][0])]
        if k == 0:
            assert np.isnan(f["dr"]).all() and (f["redeposited"] == -1).all()
            continue
        np.testing.assert_allclose(f["dr"], _distance(pos, d.snapshots[k - 1], Lx), rtol=0, atol=1e-12)
        lo, hi = d.snapshot_steps[k - 1], d.snapshot_steps[k]
        want = np.zeros(150)
        want[grains[(at > lo) & (at <= hi)]] = 1
        np.testing.assert_array_equal(f["redeposited"], want)
    assert sum(f["redeposited"].clip(0).sum() for f in frames) > 0     # the small run re-deposits
    # the last snapshot is the file's state: moved is its moved-since flag, exactly
    np.testing.assert_array_equal(frames[-1]["moved"], d.moved_since.astype(float))
    for f in frames:                               # never moved up to the end: never moved before
        np.testing.assert_array_equal(f["moved"] == 0, ~d.moved_since)
    assert "floor y = 0; hole 9.0 < x < 11.0, corner" in frames[0]["head"]


@pytest.mark.parametrize("avalanches, frame", [(10, 0), (20, 1)])
def test_moved_agrees_with_a_run_that_stops_at_the_snapshot(run_file, exports, tmp_path, avalanches,
                                                            frame):
    """A shorter run's state is the longer run's pile at its last snapshot, with the flags of
    that moment: every value of ``moved`` that the export states there (not -1) is right."""
    short = tmp_path / "short.h5"
    run_experiment(parse_config(SMALL_TOML.replace("\navalanches = 40", f"\navalanches = {avalanches}")),
                   short, quiet=True)
    truth = load_run(short, arrays=False)
    f = read_dump(exports["lammps"])[frame]
    assert f["step"] == truth.snapshot_steps[-1]
    np.testing.assert_array_equal(np.column_stack([f["x"], f["y"]]), truth.positions)
    known = f["moved"] != -1
    np.testing.assert_array_equal(f["moved"][known], truth.moved_since[known])
    assert (f["moved"] == 1).sum() >= (100 if frame else 0)    # most are known at the second one


def test_a_flagged_grain_that_stays_put_moved_before_the_first_snapshot(run_file, tmp_path):
    """Edited copy: grain 7 at one place in every snapshot and the state, flagged as moved;
    grain 8 likewise, not flagged.  7 moved before the first snapshot (1 in every frame),
    8 never moved (0)."""
    import shutil

    import h5py

    path = tmp_path / "edited.h5"
    shutil.copy(run_file, path)
    with h5py.File(path, "r+") as f:
        value, state = f["particles/grains/position/value"], f["granclog/state/engine"]
        for g, flag in ((7, 1), (8, 0)):
            value[:, g, :] = state["positions"][g]
            state["moved_since"][g] = flag
    frames = read_dump(export(path, tmp_path / "e.dump", "lammps").path)
    assert [f["moved"][7] for f in frames] == [1, 1, 1, 1]
    assert [f["moved"][8] for f in frames] == [0, 0, 0, 0]
    assert [f["dr"][7] for f in frames][1:] == [0, 0, 0]


def test_frames_pick_one_snapshot_or_a_range(run_file, tmp_path):
    one = export(run_file, tmp_path / "a.dump", "lammps", frames="last")
    assert one.steps == (45,)
    [f] = read_dump(one.path)
    d = load_run(run_file)
    np.testing.assert_allclose(f["dr"], _distance(d.snapshots[3], d.snapshots[2], 20.0), atol=1e-12)
    assert export(run_file, tmp_path / "b.dump", "lammps", frames="25:35").steps == (25, 35)


def test_a_run_export_reads_the_snapshots_one_at_a_time(run_file, tmp_path, monkeypatch):
    """Never the whole run in memory: RunData's read of all snapshots is never called."""
    import granclog.store.data as data

    def whole(*a, **k):
        raise AssertionError("the export read every snapshot at once")

    monkeypatch.setattr(data, "_read_snapshots", whole)
    assert export(run_file, tmp_path / "a.xyz", "extxyz").steps == (15, 25, 35, 45)


def test_replay_export_holds_every_time_step(replay_file, tmp_path):
    from granclog.runner.replay import read_replay

    rep = read_replay(replay_file)
    frames = read_dump(export(replay_file, tmp_path / "r.dump", "lammps").path)
    assert [f["step"] for f in frames] == list(rep.frame_steps)
    grains, counts = rep.events.lists["redeposited"]
    at = np.repeat(rep.events.steps, counts)
    moved_grains = np.concatenate([rep.events.lists[n][0] for n in ("moved", "left")])
    moved_at = np.concatenate([np.repeat(rep.events.steps, rep.events.lists[n][1]) for n in ("moved", "left")])
    for k, f in enumerate(frames):
        np.testing.assert_array_equal(np.column_stack([f["x"], f["y"]]), rep.frames[k])
        want = np.full(150, -1.0)
        want[moved_grains[moved_at <= rep.frame_steps[k]]] = 1
        np.testing.assert_array_equal(f["moved"], want)
        if k:
            np.testing.assert_allclose(f["dr"], _distance(rep.frames[k], rep.frames[k - 1], 20.0),
                                       atol=1e-12)
            red = np.zeros(150)
            red[grains[(at > rep.frame_steps[k - 1]) & (at <= rep.frame_steps[k])]] = 1
            np.testing.assert_array_equal(f["redeposited"], red)
    assert sum(f["redeposited"].clip(0).sum() for f in frames) == len(grains) > 0
    a = rep.avalanches[1]
    one = export(replay_file, tmp_path / "a24.dump", "lammps", avalanche=24)
    assert one.steps == tuple(rep.frame_steps[a.first:a.last + 1])


# ---------------------------------------------------------------------------- the readers


def _ovito_frames(path):
    io = _reader("ovito.io", "ovito")
    pipeline = io.import_file(str(path))
    return [pipeline.compute(k) for k in range(pipeline.source.num_frames)]


@pytest.mark.parametrize("fmt", FORMATS)
def test_ovito_reads_each_export_as_the_run_file_holds_it(run_file, exports, fmt):
    if fmt not in exports:
        _reader("gsd", "gsd")
    d = load_run(run_file)
    frames = _ovito_frames(exports[fmt])
    assert len(frames) == len(d.snapshot_steps)
    r, Lx, Ly = d.config["grains"]["radius"], d.config["bin"]["Lx"], d.config["bin"]["Ly"]
    for k, data in enumerate(frames):
        cell = np.asarray(data.cell[...])
        assert data.particles.count == 150
        pos = np.asarray(data.particles.positions)
        np.testing.assert_allclose(pos[:, :2] - cell[:2, 3], d.snapshots[k], rtol=0, atol=1e-12)
        assert (pos[:, 2] == 0).all()
        np.testing.assert_allclose(np.asarray(data.particles["Radius"]), r, rtol=1e-7)  # float32
        np.testing.assert_array_equal(np.diag(cell[:2, :2]), [Lx, Ly])
        assert cell[0, 1] == cell[1, 0] == 0
        # HOOMD boxes are periodic in every direction (the GSD says y is not in log/granclog/pbc)
        assert tuple(data.cell.pbc[:2]) == ((True, True) if fmt == "gsd" else (True, False))
        for name in ("dr", "moved", "redeposited"):
            assert name in data.particles, name
        if fmt != "gsd":
            ids = np.asarray(data.particles.identifiers)
            np.testing.assert_array_equal(ids, np.arange(1, 151))


def test_gsd_reads_back_the_frames(run_file, exports):
    hoomd = _reader("gsd.hoomd", "gsd")
    d = load_run(run_file)
    Lx, Ly, r = d.config["bin"]["Lx"], d.config["bin"]["Ly"], d.config["grains"]["radius"]
    with hoomd.open(str(exports["gsd"]), "r") as traj:
        assert len(traj) == 4
        for k, f in enumerate(traj):
            assert f.configuration.step == d.snapshot_steps[k]
            assert f.configuration.dimensions == 2
            np.testing.assert_array_equal(f.configuration.box, [Lx, Ly, 0, 0, 0, 0])
            assert f.particles.position.dtype == np.float64
            # the box is centred: positions shifted by -(Lx, Ly)/2, equal to its rounding
            np.testing.assert_allclose(f.particles.position[:, :2] + [Lx / 2, Ly / 2], d.snapshots[k],
                                       rtol=0, atol=4e-15)
            np.testing.assert_array_equal(f.particles.diameter, np.full(150, 2 * r))
            np.testing.assert_array_equal(f.log["particles/grain"], np.arange(150))
            np.testing.assert_array_equal(f.log["granclog/hole"], [-1.0, 1.0])     # Lx/2 -+ R, shifted
            np.testing.assert_array_equal(f.log["granclog/floor_y"], [-Ly / 2])
            np.testing.assert_array_equal(f.log["granclog/pbc"], [1, 0])
            assert f.log["granclog/time"][0] == d.snapshot_times[k]


def test_freud_contact_angles_equal_granclogs_own_counts(run_file, exports):
    """P(phi) of Fig. 2 from the export: freud finds the neighbours, in a 2-d box periodic in x
    and padded in y; the contacts (centre distance <= 2r + epsilon) and their angles, binned as
    granclog bins them, equal granclog's own counts on the same pile."""
    freud = _reader("freud", "freud-analysis")
    from granclog.engine import Engine

    d = load_run(run_file)
    cfg = d.config_obj()
    r, eps, Lx, Ly = cfg.grains.radius, cfg.dynamics.epsilon, cfg.bin.Lx, cfg.bin.Ly
    frame = read_dump(exports["lammps"])[-1]                    # any export: exact text here
    xy = np.column_stack([frame["x"], frame["y"]])
    reach = 2 * r + eps
    box = freud.box.Box(Lx, Ly + 4 * reach, is2D=True)          # no contact through the top
    pts = np.column_stack([xy - [Lx / 2, Ly / 2], np.zeros(len(xy))])
    nl = freud.locality.AABBQuery(box, pts).query(pts, dict(r_max=reach + 0.01, exclude_ii=True)) \
        .toNeighborList()
    i, j = nl.query_point_indices, nl.point_indices
    i, j = i[i < j], j[i < j]
    dx = xy[j, 0] - xy[i, 0]                                    # as granclog: min image of xj - xi
    dx = np.where(dx > Lx / 2, dx - Lx, np.where(dx < -Lx / 2, dx + Lx, dx))
    dy = xy[j, 1] - xy[i, 1]
    touch = dx * dx + dy * dy <= reach * reach
    phi = np.degrees(np.arctan2(dy[touch], dx[touch]))
    w = cfg.measure.angle_bin_deg
    bins = (((np.concatenate([phi, phi + 180]) + w / 2) % 360) / w).astype(int) % int(round(360 / w))
    counts = np.bincount(bins, minlength=int(round(360 / w)))
    eng = Engine.from_state(cfg.engine_params(), cfg.seed, cfg.measure_spec(), d.engine_state)
    np.testing.assert_array_equal(eng.positions, xy)
    own = eng.contact_angle_counts()
    assert own.sum() > 300
    np.testing.assert_array_equal(counts, own)


# --------------------------------------------------------------------------------- the CLI


def test_cli_writes_and_a_rerun_replaces_its_own_output(run_file, tmp_path, run_cli):
    out = tmp_path / "pile.xyz"
    code, stdout, err = run_cli(["export", run_file, "-o", out, "--format", "extxyz", "--quiet"])
    assert code == 0 and stdout.strip() == str(out) and err == ""
    assert written_by_export(out)
    first = out.read_bytes()
    code, _, _ = run_cli(["export", run_file, "-o", out, "--format", "lammps", "--frames", "last", "-q"])
    assert code == 0 and out.read_bytes() != first and written_by_export(out)
    assert sorted(os.listdir(tmp_path)) == ["pile.xyz"]


@pytest.mark.parametrize("args, key", [
    (["--frames", "26"], "--frames"),                 # a step that is not stored
    (["--frames", "15:30"], "--frames"),
    (["--format", "pdb"], "--format"),                 # a format that does not exist
    (["--avalanche", "23"], "--avalanche"),            # a run file has no replayed avalanches
])
def test_cli_bad_input_is_one_line_and_writes_nothing(run_file, tmp_path, run_cli, args, key):
    argv = ["export", run_file, "-o", tmp_path / "out.xyz", "--format", "extxyz", *args]
    code, _, err = run_cli(argv)
    assert code == 2 and len(err.strip().splitlines()) == 1 and key in err, err
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("content", [b"", b"150\nsome other xyz\n", b"ITEM: TIMESTEP\n0\n", b"\x89HDF\r\n"])
def test_cli_refuses_an_output_it_did_not_write(run_file, tmp_path, run_cli, content):
    out = tmp_path / "mine.xyz"
    out.write_bytes(content)
    code, _, err = run_cli(["export", run_file, "-o", out, "--format", "extxyz"])
    assert code == 2 and "was not written by `granclog export`" in err
    assert out.read_bytes() == content and os.listdir(tmp_path) == ["mine.xyz"]


def test_cli_refuses_a_file_that_is_not_a_run_file(tmp_path, run_cli):
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"not hdf5")
    code, _, err = run_cli(["export", bad, "-o", tmp_path / "o.xyz", "--format", "extxyz"])
    assert code == 2 and "not an HDF5 file" in err and sorted(os.listdir(tmp_path)) == ["x.h5"]


def test_a_failed_export_leaves_the_old_output_and_no_temporary(run_file, tmp_path, monkeypatch):
    from granclog.export import text

    out = export(run_file, tmp_path / "a.xyz", "extxyz", frames="last").path
    before = out.read_bytes()
    calls = []

    def fail(self, frame):
        calls.append(frame.step)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        self.fh.write("x\n")

    monkeypatch.setattr(text.ExtxyzWriter, "write", fail)
    with pytest.raises(OSError):
        export(run_file, out, "extxyz")
    assert out.read_bytes() == before and os.listdir(tmp_path) == ["a.xyz"]


def test_replay_cli_picks_an_avalanche_it_holds(replay_file, tmp_path, run_cli):
    code, _, err = run_cli(["export", replay_file, "-o", tmp_path / "r.xyz", "--format", "extxyz",
                            "--avalanche", "99"])
    assert code == 2 and "--avalanche" in err and "23, 24" in err
    assert not (tmp_path / "r.xyz").exists()


def test_cli_refuses_an_empty_out(run_file, tmp_path, run_cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(["export", run_file, "-o", "", "--format", "extxyz"])
    assert code == 2 and "'-o' / '--out'" in err and "empty" in err and os.listdir(tmp_path) == []
