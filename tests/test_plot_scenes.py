"""Scenes in the figures drawn to scale (granclog.plot.discs): the fixed grains as grey discs with
their periodic images, smooth walls as black lines without periodic images, and the paper's bin
drawn as before (no fixed grains, no new legend entry); in the Fig. 1 snapshot, the replay frames
and the movie."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import EllipseCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

from granclog.analysis.summary import snapshot
from granclog.cli import run_cli
from granclog.plot import fig1_snapshot, movie, replay_step
from granclog.plot.discs import (FIXED_COLOR, Scene, draw_scene, periodic_discs, scene_of_config,
                                 scene_of_run)
from granclog.runner.replay import read_replay
from granclog.store import load_run

from tests.conftest import SMALL_TOML

#: hopper_quick, small: 100 grains, 6 measured avalanches, snapshots at 4 and 7 (a few seconds)
ROUGH = ["hopper_quick", "--set", "grains.N=100", "--set", "bin.Ly=40", "--set", "protocol.burnin_outflow=20",
         "--set", "protocol.avalanches=6", "--set", "measure.snapshot_every=3"]

#: the paper's bin, small
PAPER = (SMALL_TOML.replace("N = 150", "N = 100").replace("burnin_avalanches = 5", "burnin_avalanches = 2")
         .replace("avalanches = 40", "avalanches = 6").replace("snapshot_every = 10", "snapshot_every = 3"))


def _cli(*argv):
    assert run_cli([str(a) for a in argv]) == 0, argv


def _shortest_after_a_snapshot(path) -> int:
    """The measured avalanche after the file's first snapshot with the fewest time steps."""
    d = load_run(path, arrays=False)
    after = d.observable_steps > d.snapshot_steps.min()
    ran = d.observables["duration"] + 1 - d.observables["truncated"]
    return int(d.observable_steps[after][np.argmin(ran[after])])


def _made(tmp, *run_args):
    """A run file and the replay file (its PNGs beside it) of one short avalanche of it."""
    path = tmp / "run.h5"
    _cli("run", *run_args, "-o", path, "-q")
    _cli("replay", path, "--avalanche", _shortest_after_a_snapshot(path), "--png", "-o", tmp / "rp", "-q")
    return path, tmp / "rp.h5"


@pytest.fixture(scope="module")
def rough(tmp_path_factory):
    """A rough-walled hopper (37 fixed grains): the run file and a replay file of it."""
    return _made(tmp_path_factory.mktemp("rough"), *ROUGH)


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    """The paper's bin: the run file and a replay file of it."""
    tmp = tmp_path_factory.mktemp("paper")
    (tmp / "small.toml").write_text(PAPER)
    return _made(tmp, tmp / "small.toml")


def _fixed_discs(ax):
    """The centres, face colours and radii of the fixed grains drawn (``(n, 2)``, two sets)."""
    discs = [p for p in ax.patches if p.get_gid() == "fixed grains"]
    xy = np.array([p.get_xy()[:-1].mean(axis=0) for p in discs]).reshape(-1, 2)
    radii = {round(float(np.hypot(*(p.get_xy()[0] - c))), 9) for p, c in zip(discs, xy)}
    return xy, {tuple(p.get_facecolor()) for p in discs}, radii


def _mobile_collection(ax):
    (c,) = [c for c in ax.collections if isinstance(c, EllipseCollection) and c.get_gid() is None]
    return c


def _legend_labels(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def _on_seam(fixed, r, Lx):
    return int(((fixed[:, 0] < r) | (fixed[:, 0] > Lx - r)).sum())


def _assert_grey_fixed(ax, fixed, r, Lx):
    """Grey discs of radius r, in one colour: every fixed grain and its periodic images."""
    xy, faces, radii = _fixed_discs(ax)
    assert len(xy) == len(fixed) + _on_seam(fixed, r, Lx)
    np.testing.assert_allclose(xy[:len(fixed)], fixed, atol=1e-12)
    assert faces == {to_rgba(FIXED_COLOR)} and radii == {round(r, 9)}
    assert f"fixed grains ({len(fixed)})" in _legend_labels(ax)


def _pixel(fig, ax, x, y):
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[:, :, :3]
    px, py = ax.transData.transform((x, y))
    return tuple(int(v) for v in img[img.shape[0] - 1 - int(round(py)), int(round(px))])


def _grey():
    return tuple(int(round(255 * v)) for v in to_rgba(FIXED_COLOR)[:3])


def test_the_scene_comes_from_the_run_file_and_from_the_config(rough, paper):
    run = load_run(rough[0])
    cfg = run.config_obj()
    s = scene_of_run(run)
    assert s.walls == "rough" and len(s.fixed) == 37 and _on_seam(s.fixed, cfg.grains.radius, cfg.bin.Lx) > 0
    np.testing.assert_array_equal(s.fixed, run.fixed)
    np.testing.assert_array_equal(scene_of_config(cfg).fixed, run.fixed)
    np.testing.assert_array_equal(scene_of_config(read_replay(rough[1]).cfg).fixed, run.fixed)
    # a loader that does not fill ``fixed``: the config's fixed grains
    from types import SimpleNamespace

    bare = SimpleNamespace(config=run.config, config_obj=run.config_obj)
    np.testing.assert_array_equal(scene_of_run(bare).fixed, run.fixed)
    p = scene_of_run(load_run(paper[0]))
    assert p.walls == "periodic" and p.fixed.shape == (0, 2)


def test_the_snapshot_draws_the_fixed_grains_grey_with_their_images(rough, tmp_path):
    run = load_run(rough[0])
    r, Lx = float(run.config["grains"]["radius"]), float(run.config["bin"]["Lx"])
    fig = fig1_snapshot._figure(snapshot(run), scene=scene_of_run(run))
    ax = fig.axes[0]
    _assert_grey_fixed(ax, run.fixed, r, Lx)
    assert len(_mobile_collection(ax).get_offsets()) == len(run.positions) + _on_seam(run.positions, r, Lx)
    hopper = run.fixed[(run.fixed[:, 0] > 2 * r) & (run.fixed[:, 0] < Lx - 2 * r)]
    assert len(hopper) and _pixel(fig, ax, *hopper[0]) == _grey()
    # and `granclog plot` writes it
    _cli("plot", rough[0], "-o", tmp_path / "figs", "--only", "fig1", "-q")
    assert len(list((tmp_path / "figs").glob("fig1_snapshot_*.png"))) == 1


def test_the_paper_bin_snapshot_is_drawn_as_before(paper):
    run = load_run(paper[0])
    s = snapshot(run)
    fig, before = fig1_snapshot._figure(s, scene=scene_of_run(run)), fig1_snapshot._figure(s)
    ax = fig.axes[0]
    assert len(_fixed_discs(ax)[0]) == 0 and not any("fixed" in t or "wall" in t for t in _legend_labels(ax))
    assert _legend_labels(ax) == _legend_labels(before.axes[0])
    for f in (fig, before):
        f.canvas.draw()
    np.testing.assert_array_equal(np.asarray(fig.canvas.buffer_rgba()), np.asarray(before.canvas.buffer_rgba()))


def test_a_replay_frame_draws_the_fixed_grains_once_for_every_frame(rough, paper):
    assert sorted(p.name for p in rough[1].parent.glob("rp_*.png"))[0].startswith("rp_before_a")
    rep = read_replay(rough[1])
    r, Lx = float(rep.cfg.grains.radius), float(rep.cfg.bin.Lx)
    fixed = rep.cfg.engine_params().fixed_grains()
    drawer = replay_step.FrameDrawer(rep)
    for frame in (0, len(rep.frames) - 1):
        drawer.draw(frame)
        _assert_grey_fixed(drawer.ax, fixed, r, Lx)
    on_floor = fixed[np.argmin(fixed[:, 1] + np.abs(fixed[:, 0] - Lx / 2))]
    assert _pixel(drawer.fig, drawer.ax, *on_floor) == _grey()
    # the paper's bin: nothing more than before
    drawer = replay_step.FrameDrawer(read_replay(paper[1]))
    drawer.draw(0)
    assert len(_fixed_discs(drawer.ax)[0]) == 0
    assert _legend_labels(drawer.ax) == ["hole (2R = 2)", "left, re-deposited", "broken foot", "arch"]


def test_the_movie_draws_the_fixed_grains(rough, tmp_path, monkeypatch):
    drawers = []

    class Recording(replay_step.FrameDrawer):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            drawers.append(self)

    monkeypatch.setattr(movie, "FrameDrawer", Recording)
    monkeypatch.setattr(movie, "movie_suffix", lambda: ".gif")
    rep = read_replay(rough[1])
    rep.frames = rep.frames[:2]
    out = movie.write_movie(rep, tmp_path / "m", dpi=30)
    assert out.exists() and len(drawers) == 1
    _assert_grey_fixed(drawers[0].ax, rep.cfg.engine_params().fixed_grains(), float(rep.cfg.grains.radius),
                       float(rep.cfg.bin.Lx))


def test_smooth_walls_are_black_lines_and_discs_have_no_images():
    r, Lx = 0.7, 10.0
    pos = np.array([[0.3, 0.7], [9.8, 2.0], [5.0, 0.7]])
    xy, grain = periodic_discs(pos, r, Lx, "smooth")
    np.testing.assert_array_equal(xy, pos)
    np.testing.assert_array_equal(grain, [0, 1, 2])
    assert len(periodic_discs(pos, r, Lx)[0]) == 5                  # periodic: two images

    ax = Figure().add_subplot()
    ax.set_xlim(0, Lx)
    handles = draw_scene(ax, Scene("smooth", pos), r, Lx, -1.0, 8.0)
    assert [h.get_label() for h in handles] == ["fixed grains (3)", "smooth walls"]
    assert len(_fixed_discs(ax)[0]) == 3                              # no image across the walls
    walls = [ln for ln in ax.lines if ln.get_gid() == "smooth wall"]
    assert sorted(tuple(ln.get_xdata()) for ln in walls) == [(0.0, 0.0), (Lx, Lx)]
    for ln in walls:
        assert tuple(ln.get_ydata()) == (0.0, 8.0) and to_rgba(ln.get_color()) == to_rgba("k")

    # a view that holds one wall draws that one; the paper's and a rough bin draw no line
    ax = Figure().add_subplot()
    ax.set_xlim(5, Lx)
    draw_scene(ax, Scene("smooth"), r, Lx, 0.0, 4.0)
    assert [tuple(ln.get_xdata()) for ln in ax.lines] == [(Lx, Lx)]
    for walls in ("periodic", "rough"):
        ax = Figure().add_subplot()
        ax.set_xlim(0, Lx)
        assert draw_scene(ax, Scene(walls), r, Lx, 0.0, 4.0) == [] and len(ax.lines) == len(ax.patches) == 0


def test_smooth_walls_in_the_snapshot_and_the_frames(rough, monkeypatch):
    run = load_run(rough[0])
    r, Lx = float(run.config["grains"]["radius"]), float(run.config["bin"]["Lx"])
    smooth = Scene("smooth", run.fixed)
    ax = fig1_snapshot._figure(snapshot(run), scene=smooth).axes[0]
    assert len(_mobile_collection(ax).get_offsets()) == len(run.positions)
    assert len(_fixed_discs(ax)[0]) == len(run.fixed)
    assert len([ln for ln in ax.lines if ln.get_gid() == "smooth wall"]) == 2
    assert "smooth walls" in _legend_labels(ax)

    monkeypatch.setattr(replay_step, "scene_of_config", lambda cfg: smooth)
    drawer = replay_step.FrameDrawer(read_replay(rough[1]))
    drawer.draw(0)
    assert len(_mobile_collection(drawer.ax).get_offsets()) == len(drawer.rep.frames[0])
    assert len(_fixed_discs(drawer.ax)[0]) == len(run.fixed)
    assert len([ln for ln in drawer.ax.lines if ln.get_gid() == "smooth wall"]) == 2
    assert "smooth walls" in _legend_labels(drawer.ax)
