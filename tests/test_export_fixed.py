"""granclog export among fixed grains: every frame holds the N grains, then the F fixed
grains as a second particle type (extended XYZ species ``fixed``, GSD type ``fixed``, LAMMPS
type 2) where the run file has them, read back with the real readers (OVITO, gsd, freud;
each test skips, saying why, without); the paper's bin exports byte for byte as before."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from granclog import __version__
from granclog.config import parse_config
from granclog.export import FORMATS, export
from granclog.export.frames import open_frames
from granclog.runner.experiment import run_experiment
from granclog.store import load_run

from tests.test_export import SUFFIX, read_dump

#: a rough wall and a hopper (49 fixed grains), N = 100: snapshots at 5, 8 and 10
SCENE_TOML = """\
seed = 3

[bin]
Lx = 16.0
Ly = 50.0

[grains]
N = 100

[hole]
R = 1.2

[scene]
walls = "rough"
hopper.angle_deg = 50.0

[protocol]
burnin_avalanches = 2
avalanches = 8

[measure]
snapshot_every = 3
contact_angles_every = 5

[output]
checkpoint_every_s = 0.0
"""
#: the same bin without fixed grains
PLAIN_TOML = SCENE_TOML.replace('walls = "rough"\nhopper.angle_deg = 50.0\n', 'walls = "periodic"\n')
N = 100


def _reader(name: str, pip: str):
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        pytest.skip(f"{name} is not installed ({exc}); `pip install {pip}` (the test extra) runs this test")


def _run(toml, folder, name):
    path = folder / f"{name}.h5"
    run_experiment(parse_config(toml), path, quiet=True)
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("export_fixed")
    return {"scene": _run(SCENE_TOML, folder, "scene"), "plain": _run(PLAIN_TOML, folder, "plain")}


@pytest.fixture(scope="module")
def exports(runs, tmp_path_factory):
    """Every snapshot of the run with fixed grains in each format that can be written here."""
    from granclog.errors import ConfigError

    out, folder = {}, tmp_path_factory.mktemp("exports_fixed")
    for fmt in FORMATS:
        try:
            out[fmt] = export(runs["scene"], folder / f"scene.{SUFFIX[fmt]}", fmt).path
        except ConfigError as exc:          # gsd without the gsd package (>= 5.0)
            assert fmt == "gsd" and exc.key == "--format", exc
    return out


def read_xyz(path) -> list[dict]:
    """The frames of an export's extended XYZ, read with numpy: the comment line and the columns."""
    frames, lines = [], open(path).read().splitlines()
    i = 0
    while i < len(lines):
        n = int(lines[i])
        rows = [r.split() for r in lines[i + 2:i + 2 + n]]
        num = np.array([r[1:] for r in rows], dtype=float)
        frames.append({"head": lines[i + 1], "species": [r[0] for r in rows], "x": num[:, 0], "y": num[:, 1],
                       "id": num[:, 3], "radius": num[:, 4], "grain": num[:, 5], "dr": num[:, 6],
                       "moved": num[:, 7], "redeposited": num[:, 8]})
        i += 2 + n
    return frames


def _mobile_frames(path):
    src = open_frames(path)
    return list(src.iterate(np.arange(len(src.steps)), lambda: None))


def _check_text_frames(frames, d, mine, types):
    """The columns of a text export against the run file: the grains as the export's own
    frames have them, then the fixed grains, the same in every frame."""
    F = len(d.fixed)
    assert F > 0 and len(frames) == len(d.snapshot_steps) == len(mine)
    for k, f in enumerate(frames):
        xy = np.column_stack([f["x"], f["y"]])
        np.testing.assert_array_equal(xy[:N], d.snapshots[k])
        np.testing.assert_array_equal(xy[N:], d.fixed)               # exact: repr round-trips
        assert list(types(f)) == [1] * N + [2] * F
        np.testing.assert_array_equal(f["id"], np.arange(1, N + F + 1))
        np.testing.assert_array_equal(f["grain"], np.arange(N + F))
        np.testing.assert_array_equal(f["radius"], d.config["grains"]["radius"])
        for name in ("dr", "moved", "redeposited"):
            np.testing.assert_array_equal(f[name][N:], 0)
            np.testing.assert_array_equal(f[name][:N], getattr(mine[k], name))


def test_text_exports_hold_the_fixed_grains_after_the_grains(runs, exports):
    d = load_run(runs["scene"])
    mine = _mobile_frames(runs["scene"])
    dump = read_dump(exports["lammps"])
    _check_text_frames(dump, d, mine, lambda f: f["type"].astype(int))
    for f in dump:
        assert f["head"].endswith(f"; {len(d.fixed)} fixed grains, type 2)")
    xyz = read_xyz(exports["extxyz"])
    _check_text_frames(xyz, d, mine, lambda f: [1 if s == "grain" else 2 if s == "fixed" else 0
                                                for s in f["species"]])
    for f in xyz:
        assert f' hole_edge=corner fixed_grains={len(d.fixed)} file_type=' in f["head"]


@pytest.mark.parametrize("fmt", FORMATS)
def test_ovito_reads_the_fixed_grains_as_a_second_type(runs, exports, fmt):
    if fmt not in exports:
        _reader("gsd", "gsd")
    io = _reader("ovito.io", "ovito")
    d = load_run(runs["scene"])
    F = len(d.fixed)
    pipeline = io.import_file(str(exports[fmt]))
    assert pipeline.source.num_frames == len(d.snapshot_steps)
    for k in range(pipeline.source.num_frames):
        data = pipeline.compute(k)
        assert data.particles.count == N + F
        cell = np.asarray(data.cell[...])
        pos = np.asarray(data.particles.positions)[:, :2] - cell[:2, 3]
        np.testing.assert_allclose(pos[:N], d.snapshots[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(pos[N:], d.fixed, rtol=0, atol=1e-12)
        ptypes = data.particles.particle_types
        ids = np.asarray(ptypes)
        if fmt == "lammps":                       # numeric types, no names
            np.testing.assert_array_equal(ids, [1] * N + [2] * F)
        else:
            names = [ptypes.type_by_id(int(t)).name for t in ids]
            assert names == ["grain"] * N + ["fixed"] * F
        for name in ("moved", "redeposited", "dr"):
            np.testing.assert_array_equal(np.asarray(data.particles[name])[N:], 0)
        np.testing.assert_allclose(np.asarray(data.particles["Radius"]), d.config["grains"]["radius"],
                                   rtol=1e-7)


def test_gsd_holds_the_fixed_grains_as_type_fixed(runs, exports):
    hoomd = _reader("gsd.hoomd", "gsd")
    d = load_run(runs["scene"])
    F, Lx, Ly, r = len(d.fixed), d.config["bin"]["Lx"], d.config["bin"]["Ly"], d.config["grains"]["radius"]
    with hoomd.open(str(exports["gsd"]), "r") as traj:
        assert len(traj) == len(d.snapshot_steps)
        for k, f in enumerate(traj):
            assert f.particles.N == N + F
            assert list(f.particles.types) == ["grain", "fixed"]
            np.testing.assert_array_equal(f.particles.typeid, [0] * N + [1] * F)
            xy = f.particles.position[:, :2] + [Lx / 2, Ly / 2]
            np.testing.assert_allclose(xy[:N], d.snapshots[k], rtol=0, atol=4e-15)
            np.testing.assert_allclose(xy[N:], d.fixed, rtol=0, atol=4e-15)
            np.testing.assert_array_equal(f.particles.diameter, np.full(N + F, 2 * r))
            np.testing.assert_array_equal(f.log["particles/grain"], np.arange(N + F))
            for name in ("dr", "moved", "redeposited"):
                np.testing.assert_array_equal(f.log[f"particles/{name}"][N:], 0)


def test_freud_contact_angles_with_the_fixed_grains_equal_granclogs_own(runs, exports):
    """P(phi) counts the contacts of a grain with a fixed grain too (docs/model.md), not those
    of two fixed grains: from the export's particles (freud's neighbours, pairs i < j with i a
    grain), binned as granclog bins them, they equal Engine.contact_angle_counts."""
    freud = _reader("freud", "freud-analysis")
    from granclog.engine import Engine

    d = load_run(runs["scene"])
    cfg = d.config_obj()
    r, eps, Lx, Ly = cfg.grains.radius, cfg.dynamics.epsilon, cfg.bin.Lx, cfg.bin.Ly
    frame = read_dump(exports["lammps"])[-1]
    xy = np.column_stack([frame["x"], frame["y"]])
    reach = 2 * r + eps
    box = freud.box.Box(Lx, Ly + 4 * reach, is2D=True)
    pts = np.column_stack([xy - [Lx / 2, Ly / 2], np.zeros(len(xy))])
    nl = freud.locality.AABBQuery(box, pts).query(pts, dict(r_max=reach + 0.01, exclude_ii=True)) \
        .toNeighborList()
    i, j = nl.query_point_indices, nl.point_indices
    keep = (i < j) & (i < N)
    i, j = i[keep], j[keep]
    dx = xy[j, 0] - xy[i, 0]
    dx = np.where(dx > Lx / 2, dx - Lx, np.where(dx < -Lx / 2, dx + Lx, dx))
    dy = xy[j, 1] - xy[i, 1]
    touch = dx * dx + dy * dy <= reach * reach
    assert (j[touch] >= N).sum() > 20                      # grains touching fixed grains
    phi = np.degrees(np.arctan2(dy[touch], dx[touch]))
    w = cfg.measure.angle_bin_deg
    bins = (((np.concatenate([phi, phi + 180]) + w / 2) % 360) / w).astype(int) % int(round(360 / w))
    counts = np.bincount(bins, minlength=int(round(360 / w)))
    eng = Engine.from_state(cfg.engine_params(), cfg.seed, cfg.measure_spec(), d.engine_state)
    np.testing.assert_array_equal(eng.positions, xy[:N])
    np.testing.assert_array_equal(eng.fixed_positions, xy[N:])
    np.testing.assert_array_equal(counts, eng.contact_angle_counts())


def test_a_replay_export_holds_the_fixed_grains_in_every_frame(runs, tmp_path):
    from granclog.runner.replay import read_replay, replay
    from granclog.store.replay import write_replay

    d = load_run(runs["scene"])
    rp = write_replay(replay(runs["scene"], 6, 2), tmp_path / "r.h5")
    rep = read_replay(rp)
    frames = read_dump(export(rp, tmp_path / "r.dump", "lammps").path)
    assert len(frames) == len(rep.frames) > 2
    F = len(d.fixed)
    for k, f in enumerate(frames):
        xy = np.column_stack([f["x"], f["y"]])
        np.testing.assert_array_equal(xy[:N], rep.frames[k])
        np.testing.assert_array_equal(xy[N:], d.fixed)
        np.testing.assert_array_equal(f["type"], [1] * N + [2] * F)
        np.testing.assert_array_equal(f["moved"][N:], 0)


# ------------------------------------------------------------ the paper's bin, as before


def _old_writers():
    """The writers as they were before fixed grains (granclog 600103e), verbatim but for the
    names of what they import: the paper's bin must export exactly this."""
    from granclog.export import gsdfile, text
    from granclog.export.text import LAMMPS_COLUMNS, MARK, XYZ_PROPERTIES

    def _columns(frame):
        pos = frame.positions
        return enumerate(zip(pos[:, 0].tolist(), pos[:, 1].tolist(), frame.dr.tolist(),
                             frame.moved.tolist(), frame.redeposited.tolist()))

    class Extxyz(text.ExtxyzWriter):
        def write(self, frame) -> None:
            s, r = self.scene, repr(self.scene.radius)
            head = (f'Lattice="{s.Lx!r} 0 0 0 {s.Ly!r} 0 0 0 {2 * s.radius!r}" Origin="0 0 {-s.radius!r}" '
                    f'pbc="T F F" Properties={XYZ_PROPERTIES} step={frame.step} time={frame.time!r} '
                    f'floor_y=0 hole="{s.hole[0]!r} {s.hole[1]!r}" hole_edge={s.edge} '
                    f'file_type="{s.file_type}" granclog_export="{MARK} {__version__}"')
            rows = "".join(f"grain {x!r} {y!r} 0 {g + 1} {r} {g} {d!r} {m} {p}\n"
                           for g, (x, y, d, m, p) in _columns(frame))
            self.fh.write(f"{s.N}\n{head}\n{rows}")

    class Lammps(text.LammpsWriter):
        def write(self, frame) -> None:
            s, r = self.scene, repr(self.scene.radius)
            note = (f"({MARK} {__version__}; {s.file_type}; time {frame.time!r}; floor y = 0; "
                    f"hole {s.hole[0]!r} < x < {s.hole[1]!r}, {s.edge})")
            rows = "".join(f"{g + 1} 1 {x!r} {y!r} 0 {r} {g} {d!r} {m} {p}\n"
                           for g, (x, y, d, m, p) in _columns(frame))
            self.fh.write(f"ITEM: TIMESTEP {note}\n{frame.step}\nITEM: NUMBER OF ATOMS\n{s.N}\n"
                          f"ITEM: BOX BOUNDS pp ff pp\n0 {s.Lx!r}\n0 {s.Ly!r}\n{-s.radius!r} {s.radius!r}\n"
                          f"ITEM: ATOMS {LAMMPS_COLUMNS}\n{rows}")

    class Gsd(gsdfile.GsdWriter):
        def write(self, frame) -> None:
            s, N = self.scene, self.scene.N
            f = self.hoomd.Frame()
            f.configuration.step = frame.step
            f.configuration.dimensions = 2
            f.configuration.box = [s.Lx, s.Ly, 0, 0, 0, 0]
            f.particles.N = N
            f.particles.types = ["grain"]
            f.particles.typeid = np.zeros(N, np.uint32)
            f.particles.position = np.column_stack([frame.positions - self.shift, np.zeros(N)])
            f.particles.diameter = np.full(N, 2 * s.radius)
            f.log.update({"particles/grain": np.arange(N, dtype=np.int64), "particles/dr": frame.dr,
                          "particles/moved": frame.moved, "particles/redeposited": frame.redeposited,
                          "granclog/time": np.array([frame.time]),
                          "granclog/floor_y": np.array([-self.shift[1]]),
                          "granclog/hole": np.array(s.hole) - self.shift[0],
                          "granclog/pbc": np.array([1, 0], np.int32)})
            self.traj.append(f)

    return {"extxyz": Extxyz, "lammps": Lammps, "gsd": Gsd}


@pytest.mark.parametrize("fmt", FORMATS)
def test_the_papers_bin_exports_byte_for_byte_as_before(runs, tmp_path, fmt):
    """A run (and a replay) without fixed grains: the export is the old writers' output, byte
    for byte; no particle of a second type, no word of fixed grains."""
    from granclog.runner.replay import replay
    from granclog.store.replay import write_replay

    if fmt == "gsd":
        _reader("gsd.hoomd", "gsd")
    rp = write_replay(replay(runs["plain"], 6, 1), tmp_path / "plain_r.h5")
    for src in (runs["plain"], rp):
        new = export(src, tmp_path / f"new.{SUFFIX[fmt]}", fmt).path
        frames = open_frames(src)
        assert frames.scene.F == 0 and frames.scene.count == N
        old = tmp_path / f"old.{SUFFIX[fmt]}"
        writer = _old_writers()[fmt](old, frames.scene)
        for frame in frames.iterate(np.arange(len(frames.steps)), lambda: None):
            writer.write(frame)
        writer.close()
        assert new.read_bytes() == old.read_bytes()
        if fmt != "gsd":
            text = new.read_text()
            assert "fixed" not in text
        if fmt == "lammps":
            assert all((f["type"] == 1).all() and len(f["type"]) == N for f in read_dump(new))


#: the same bin between smooth walls (no fixed grains)
SMOOTH_TOML = SCENE_TOML.replace('walls = "rough"\nhopper.angle_deg = 50.0\n', 'walls = "smooth"\n')


def test_smooth_walls_export_a_box_closed_in_x(tmp_path):
    """Between smooth walls x has no periodic image: the extended XYZ says pbc="F F F",
    the LAMMPS dump ff ff pp and the GSD file's granclog/pbc [0, 0]; the paper's bin
    keeps "T F F", pp ff pp and [1, 0]."""
    for toml, xyz, dump, pbc in ((SMOOTH_TOML, 'pbc="F F F"', "BOX BOUNDS ff ff pp", [0, 0]),
                                 (PLAIN_TOML, 'pbc="T F F"', "BOX BOUNDS pp ff pp", [1, 0])):
        run = _run(toml, tmp_path, f"{pbc[0]}.h5")
        assert load_run(run).config["scene"]["walls"] == ("smooth" if pbc == [0, 0] else "periodic")
        export(run, tmp_path / f"{pbc[0]}.xyz", "extxyz")
        export(run, tmp_path / f"{pbc[0]}.dump", "lammps")
        assert xyz in (tmp_path / f"{pbc[0]}.xyz").read_text().splitlines()[1]
        assert f"ITEM: {dump}" in (tmp_path / f"{pbc[0]}.dump").read_text()
        gsd = _reader("gsd.hoomd", "gsd")
        export(run, tmp_path / f"{pbc[0]}.gsd", "gsd")
        with gsd.open(str(tmp_path / f"{pbc[0]}.gsd"), "r") as f:
            assert f[0].log["granclog/pbc"].tolist() == pbc
