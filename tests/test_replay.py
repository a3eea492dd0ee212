"""Replay (granclog.runner.replay, granclog replay): avalanches recomputed from a snapshot bit for
bit, checked against the run file, traced time step by time step, written as H5MD, a movie, PNGs."""

from __future__ import annotations

import math
import shutil

import h5py
import numpy as np
import pytest

from granclog.config import parse_config
from granclog.engine import Engine, EngineParams, Trace
from granclog.runner.experiment import run_experiment
from granclog.runner.frames import FrameBuilder
from granclog.runner.replay import ReplayMismatchError, replay
from granclog.store import load_run, read_snapshot

from tests.conftest import SMALL_TOML


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    """SMALL_TOML run: burn-in 1 .. 5, measured 6 .. 45, snapshots at 15, 25, 35, 45."""
    path = tmp_path_factory.mktemp("replay") / "small.h5"
    run_experiment(parse_config(SMALL_TOML), path, quiet=True)
    return path


@pytest.fixture
def copy(run_file, tmp_path):
    """A copy of the run file to edit."""
    path = tmp_path / "copy.h5"
    shutil.copy(run_file, path)
    return path


def _quick(run_file, lo, hi, count=1):
    """The first of ``count`` consecutive avalanches in lo .. hi with the fewest time steps."""
    d = load_run(run_file, arrays=False)
    steps = d.observable_steps
    ran = d.observables["duration"] + 1 - d.observables["truncated"]
    return min(range(lo, hi - count + 2), key=lambda k: ran[(steps >= k) & (steps < k + count)].sum())


def test_replay_across_a_snapshot_reproduces_the_records_and_the_snapshot(run_file):
    d = load_run(run_file, arrays=False)
    assert list(d.snapshot_states.steps) == list(d.snapshot_steps) == [15, 25, 35, 45]
    rep = replay(run_file, 23, 4)                        # from the snapshot at 15, through 25
    assert rep.start == 15 and [a.step for a in rep.avalanches] == [23, 24, 25, 26]
    k = {int(s): i for i, s in enumerate(d.observable_steps)}
    ends = []
    for a in rep.avalanches:
        i = k[a.step]
        assert tuple(a.record) == tuple(int(d.observables[n][i]) for n in a.record._fields)
        assert rep.frame_steps[a.last] == d.observable_times[i]          # the same clock
        assert rep.frame_rho[a.last] == a.record.rho
        ends.append(rep.frames[a.last])
    np.testing.assert_array_equal(ends[2], read_snapshot(run_file, 25))   # bit for bit
    # every time step is a frame; frame 0 is the pile before avalanche 23's break
    ran = [a.record.duration + 1 - a.record.truncated for a in rep.avalanches]
    assert len(rep.frames) == 1 + sum(ran)
    np.testing.assert_array_equal(np.diff(rep.frame_steps), 1)
    # the events: one row per time step; the grains out of the bin are rho
    ev = rep.events
    assert len(ev.steps) == sum(ran)
    for a in rep.avalanches:
        here = ev.avalanche == a.step
        assert ev.lists["left"][1][here].sum() == a.record.rho == ev.rho[here][-1]
        assert a.foot in ev.lists["redeposited"][0]


def test_thinned_frames_keep_the_end_of_every_avalanche(run_file):
    full, thin = replay(run_file, 23, 2), replay(run_file, 23, 2, every=4)
    ran = [a.record.duration + 1 - a.record.truncated for a in full.avalanches]
    assert len(thin.frames) == 1 + sum(math.ceil(n / 4) for n in ran)
    for a, b in zip(full.avalanches, thin.avalanches):
        np.testing.assert_array_equal(full.frames[a.last], thin.frames[b.last])
    np.testing.assert_array_equal(full.events.steps, thin.events.steps)   # events are not thinned


@pytest.mark.parametrize("schedule", ["active", "sweep"])
def test_the_trace_rebuilds_the_engine_positions(schedule):
    p = EngineParams(Lx=20.0, Ly=60.0, N=250, radius=1.0 / math.sqrt(2.0), R=1.5, schedule=schedule)
    traced, plain = Engine(p, seed=3), Engine(p, seed=3)
    for e in (traced, plain):
        e.deposit(p.N)
        e.open_hole()
    cfg = parse_config(SMALL_TOML).with_values(**{"grains.N": 250, "hole.R": 1.5})
    trace, builder = Trace(capacity=2), FrameBuilder(traced.positions, 1)
    reruns = 0
    for step in range(12):
        t0 = traced.counters["step"]
        rec = traced.avalanche(trace=trace)
        reruns += trace.reruns
        assert rec == plain.avalanche()                              # tracing changes nothing
        np.testing.assert_array_equal(traced.positions, plain.positions)
        builder.avalanche(step, rec, trace, t0, traced.counters["step"] - t0, cfg)
        np.testing.assert_array_equal(builder.pos, traced.positions)
        assert (trace.kind == Trace.LEAVE).sum() == rec.rho
        assert ((trace.kind == Trace.MOVE) | ((trace.kind == Trace.LEAVE) & (trace.step > 0)
                                              & ~np.isnan(trace.xy[:, 0]))).sum() == rec.moves
    assert reruns > 0 and traced.counters == plain.counters     # the full buffer was rerun


def test_the_replay_file_is_h5md(run_file, tmp_path, run_cli):
    code, out, err = run_cli(["replay", run_file, "--avalanche", 24, "--count", 2, "-o",
                              tmp_path / "r", "--png", "-q"])
    assert code == 0, err
    assert out.split() == [str(tmp_path / n) for n in ("r.h5", "r_before_a24.png", "r_clog_a24.png",
                                                       "r_before_a25.png", "r_clog_a25.png")]
    rep = replay(run_file, 24, 2)
    with h5py.File(tmp_path / "r.h5", "r") as f:
        assert f["h5md/creator"].attrs["name"] == b"granclog" and "name" in f["h5md/author"].attrs
        assert f.attrs["file_type"] == "granclog replay"
        pos = f["particles/grains/position"]
        np.testing.assert_array_equal(pos["value"][()], rep.frames)
        np.testing.assert_array_equal(pos["step"][()], rep.frame_steps)
        np.testing.assert_array_equal(pos["time"][()], rep.frame_steps.astype(float))
        obs = f["observables"]
        assert obs["rho/step"].id == obs["n_moved/step"].id            # one clock per time step
        for name in ("moved", "left", "redeposited"):
            assert obs[f"{name}/value"].shape == (obs[f"n_{name}/value"][()].sum(),)
            assert obs[f"{name}/step"].shape == obs[f"{name}/value"].shape
        assert f["replay"].attrs["first_avalanche"] == 24 and f["replay"].attrs["start_snapshot"] == 15
    # commands that read run files say what the file is instead
    for cmd in (["info"], ["replay", "--avalanche", "24"]):
        code, _, err = run_cli([cmd[0], tmp_path / "r.h5", *cmd[1:]])
        assert code == 2 and err.strip().endswith("a granclog replay file, not a run file "
                                                  "(`granclog plot` draws its frames)"), err


def test_a_tampered_record_or_snapshot_fails_in_one_line(run_file, copy, tmp_path, run_cli):
    d = load_run(run_file, arrays=False)
    i = int(np.flatnonzero(d.observable_steps == 20)[0])
    with h5py.File(copy, "r+") as f:
        f["observables/rho/value"][i] += 1
    code, out, err = run_cli(["replay", copy, "--avalanche", 20, "-o", tmp_path / "bad", "-q"])
    assert code == 1 and out == ""
    assert err.count("\n") == 1 and "avalanche 20 replays with rho =" in err and "Traceback" not in err
    assert not list(tmp_path.glob("bad*"))                         # never a silent movie
    shutil.copy(run_file, copy)
    with h5py.File(copy, "r+") as f:
        f["particles/grains/position/value"][1, 7, 1] += 1e-12     # the snapshot at 25
    code, _, err = run_cli(["replay", copy, "--avalanche", 25, "-o", tmp_path / "bad", "-q"])
    assert code == 1 and "differs from its snapshot" in err and not list(tmp_path.glob("bad*"))


def test_a_corrupted_foreign_old_or_other_model_file_is_refused(run_file, copy, tmp_path, run_cli):
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(range(256)) * 4)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.arange(3)
    with h5py.File(copy, "r+") as f:
        f["granclog"].attrs["model_version"] = 1
    for path, says in ((junk, "cannot open as HDF5"), (foreign, "not a granclog run file"),
                       (copy, "model version 1")):
        code, out, err = run_cli(["replay", path, "--avalanche", 20, "-q"])
        assert code == 2 and out == "" and err.count("\n") == 1 and says in err, err
        assert "Traceback" not in err
    for k, count in ((5, 1), (45, 2), (0, 1)):                  # 5: burn-in; 46 was never run
        code, out, err = run_cli(["replay", run_file, "--avalanche", k, "--count", count, "-q"])
        assert code == 2 and err.count("\n") == 1 and "--avalanche" in err, err
        assert f"{run_file} measured the avalanches 6 .. 45" in err and "snapshot" not in err


def test_the_first_avalanches_replay_from_the_deposit(run_file, copy):
    """No snapshot precedes avalanches 6 .. 15: the replay starts from the deposit and the
    burn-in, rebuilt from the seed, says how many avalanches it recomputes, and reproduces the
    records and the first snapshot bit for bit."""
    said = []
    rep = replay(run_file, 14, 2, say=said.append)
    assert rep.start == -1 and [a.step for a in rep.avalanches] == [14, 15]
    assert said == [f"granclog replay: no snapshot of {run_file} precedes avalanche 14: starting from "
                    "the deposit of 150 grains, 14 avalanches (0 .. 13) to recompute first"]
    d = load_run(run_file, arrays=False)
    for a in rep.avalanches:
        i = int(np.flatnonzero(d.observable_steps == a.step)[0])
        assert tuple(a.record) == tuple(int(d.observables[n][i]) for n in a.record._fields)
        assert rep.frame_steps[a.last] == d.observable_times[i]
    np.testing.assert_array_equal(rep.frames[rep.avalanches[1].last], read_snapshot(run_file, 15))
    first = replay(run_file, 6)                                     # the first measured avalanche
    assert first.start == -1 and first.avalanches[0].step == 6
    said.clear()
    assert replay(run_file, 16, say=said.append).start == 15        # a snapshot precedes it
    assert said == ["granclog replay: starting from the snapshot of avalanche 15, 0 avalanches to "
                    "recompute first"]
    with h5py.File(copy, "r+") as f:                                # the burn-in is checked too
        f["observables/burnin/moves/value"][3] += 1
    with pytest.raises(ReplayMismatchError, match="avalanche 3 replays with moves"):
        replay(copy, 8)


def test_files_without_snapshots_before_k_replay_every_measured_avalanche(run_file, tmp_path, run_cli):
    """snapshot_every = 0 (one snapshot, at the end), a file written before replay (no replay
    states), and a file of `granclog init` (nothing measured yet)."""
    none = tmp_path / "none.h5"
    run_experiment(parse_config(SMALL_TOML, ["measure.snapshot_every=0", "protocol.avalanches=12"]), none,
                   quiet=True)
    assert list(load_run(none, arrays=False).snapshot_steps) == [17]
    code, out, err = run_cli(["replay", none, "--avalanche", 10, "-o", tmp_path / "n", "--png"])
    assert code == 0, err
    assert "precedes avalanche 10: starting from the deposit of 150 grains, 10 avalanches" in err
    code, _, err = run_cli(["replay", none, "--avalanche", 18, "-q"])
    assert code == 2 and "measured the avalanches 6 .. 17" in err and "after" not in err, err
    old = tmp_path / "old.h5"
    shutil.copy(run_file, old)
    with h5py.File(old, "r+") as f:
        del f["granclog/replay"]                                   # as written before replay
    assert load_run(old, arrays=False).snapshot_states.steps.size == 0     # still readable
    rep = replay(old, 26, 1)                                       # from the deposit, through 25
    assert rep.start == -1
    np.testing.assert_array_equal(rep.frames[-1], replay(run_file, 26, 1).frames[-1])
    init = tmp_path / "init.h5"
    run_experiment(parse_config(SMALL_TOML), init, quiet=True, until="init")
    code, out, err = run_cli(["replay", init, "--avalanche", 6, "-q"])
    assert code == 2 and err.count("\n") == 1 and "predate" not in err, err
    assert f"{init} holds no measured avalanche yet (stage 'burnin'); `granclog run` measures them" in err


def test_the_movie_has_one_frame_per_kept_time_step(run_file, tmp_path, run_cli, monkeypatch):
    from PIL import Image

    import granclog.plot.movie as movie

    monkeypatch.setattr(movie.shutil, "which", lambda name: None)       # no ffmpeg: a GIF
    k = _quick(run_file, 26, 34, count=2)
    code, out, err = run_cli(["replay", run_file, "--avalanche", k, "--count", 2, "--frames",
                              "every=2", "--color", "speed", "-o", tmp_path / "m", "-q"])
    assert code == 0, err
    assert out.split() == [str(tmp_path / "m.h5"), str(tmp_path / "m.gif")]
    d = load_run(run_file, arrays=False)
    here = (d.observable_steps >= k) & (d.observable_steps < k + 2)
    ran = d.observables["duration"][here] + 1 - d.observables["truncated"][here]
    with Image.open(tmp_path / "m.gif") as im:
        assert im.n_frames == 1 + sum(math.ceil(n / 2) for n in ran)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no temporary left


def _spine_rows(frame):
    """The rows of a movie frame where most pixels are dark: the axes' horizontal spines."""
    a = np.asarray(frame.convert("RGB")).astype(int)
    return tuple(np.flatnonzero(((a.sum(axis=2) < 150).mean(axis=1)) > 0.5))


def test_the_movie_does_not_jump_at_frame_0(run_file, tmp_path, monkeypatch):
    from PIL import Image, ImageSequence

    import granclog.plot.movie as movie

    monkeypatch.setattr(movie.shutil, "which", lambda name: None)       # no ffmpeg: a GIF
    rep = replay(run_file, _quick(run_file, 26, 34, count=2), 2)
    gif = movie.write_movie(rep, tmp_path / "m", region=(0.0, 20.0, -1.0, 30.0))
    with Image.open(gif) as im:
        rows = [_spine_rows(f) for f in ImageSequence.Iterator(im)]
    assert len(rows) == len(rep.frames) > 2 and rows[1]               # the spines are found
    assert rows.count(rows[0]) == len(rows), rows                      # frame 0 where the others are


def test_png_is_a_flag_and_each_avalanche_gets_its_pair(run_file, tmp_path, run_cli):
    k = _quick(run_file, 26, 34, count=3)
    code, out, err = run_cli(["replay", "--png", run_file, "--avalanche", k, "--count", 3, "-o",
                              tmp_path / "p", "-q"])
    assert code == 0, err
    names = ["p.h5"] + [f"p_{what}_a{a}.png" for a in (k, k + 1, k + 2) for what in ("before", "clog")]
    assert out.split() == [str(tmp_path / n) for n in names]
    pngs = [_pixels(tmp_path / n) for n in names[1:]]
    assert all(not (x.shape == y.shape and (x == y).all()) for i, x in enumerate(pngs) for y in pngs[i + 1:])


def test_a_region_outside_the_bin_is_refused(run_file, tmp_path, run_cli):
    from granclog.store.replay import write_replay

    good = write_replay(replay(run_file, 24), tmp_path / "r.h5")
    for region in ("21,30,0,5", "-9,-1,0,5", "0,20,41,50", "0,20,-3,0"):    # Lx = 20, Ly = 40
        for argv in (["replay", run_file, "--avalanche", 24, "-o", tmp_path / "x", "--png"],
                     ["plot", good, "-o", tmp_path / "figs"]):
            code, out, err = run_cli([*argv, "--region", region, "-q"])
            assert code == 2 and out == "" and err.count("\n") == 1, err
            assert err.startswith(f"Error: --region: '{region}' lies outside the bin of "), err
            assert sorted(p.name for p in tmp_path.iterdir()) == ["r.h5"]   # nothing written
    code, _, err = run_cli(["plot", good, "-o", tmp_path / "figs", "--region", "19,30,0,5", "-q"])
    assert code == 0, err                                                  # overlaps the bin


def test_a_frame_looks_right(run_file, tmp_path):
    from granclog.plot.replay_step import FrameDrawer, fig_replay_step

    rep = replay(run_file, 24)
    cfg = rep.cfg
    drawer = FrameDrawer(rep)
    drawer.draw(0)
    drawer.fig.canvas.draw()
    img = np.asarray(drawer.fig.canvas.buffer_rgba())[:, :, :3].astype(int)

    def pixel(x, y):
        px, py = drawer.ax.transData.transform((x, y))
        return img[img.shape[0] - 1 - int(round(py)), int(round(px))]

    xc, R = cfg.bin.Lx / 2, cfg.hole.R
    for x in np.linspace(xc - 0.8 * R, xc + 0.8 * R, 5):
        assert (pixel(x, -0.6) == 255).all()                        # nothing below the hole
        red = pixel(x, 0.0)
        assert red[0] > 150 and red[1] < 100 and red[2] < 100       # the hole, drawn in red
    arch = set(rep.avalanches[0].arch_before)
    still = [g for g in range(cfg.grains.N) if rep.frames[0][g, 1] > 3 and g not in arch]
    centre = pixel(*rep.frames[0][still[0]])
    assert not (centre == 255).all() and (centre == pixel(*rep.frames[0][still[1]])).all()
    colours = {tuple(c) for c in img.reshape(-1, 3)[::7]}
    assert len(colours) > 20                                        # not blank
    png = fig_replay_step(rep, rep.avalanches[0].last, tmp_path / "clog.png", region=(5, 15, -1, 8))
    from PIL import Image

    with Image.open(png) as im:
        assert len(im.convert("RGB").getcolors(1 << 20)) > 20


def _assert_same_replay(a, b):
    """Two replays hold the same frames, time steps, events, avalanches and arches."""
    assert (a.source, a.cfg, a.start, a.every) == (b.source, b.cfg, b.start, b.every)
    for name in ("frames", "frame_steps", "frame_avalanche", "frame_rho", "frame_out"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    for name in ("steps", "avalanche", "rho"):
        np.testing.assert_array_equal(getattr(a.events, name), getattr(b.events, name))
    assert a.events.lists.keys() == b.events.lists.keys()
    for name, (grains, counts) in a.events.lists.items():
        np.testing.assert_array_equal(grains, b.events.lists[name][0])
        np.testing.assert_array_equal(counts, b.events.lists[name][1])
    assert len(a.avalanches) == len(b.avalanches)
    for x, y in zip(a.avalanches, b.avalanches):
        assert (x.step, x.record, x.foot, x.first, x.last) == (y.step, y.record, y.foot, y.first, y.last)
        assert type(x.record) is type(y.record)
        np.testing.assert_array_equal(x.foot_xy, y.foot_xy)
        for arch in ("arch_before", "arch_after"):
            u, v = getattr(x, arch), getattr(y, arch)
            assert (u is None) == (v is None) and (u is None or np.array_equal(u, v)), arch


@pytest.mark.parametrize("every", [1, 3])
def test_read_replay_rebuilds_the_replay_written(run_file, tmp_path, every):
    from granclog.runner.replay import read_replay
    from granclog.store.replay import write_replay

    k = _quick(run_file, 26, 34, count=3)
    rep = replay(run_file, k, 3, every=every)
    path = write_replay(rep, tmp_path / "r.h5")
    _assert_same_replay(rep, read_replay(path))
    with h5py.File(path, "r") as f:
        tab = f["replay/avalanches"]
        assert list(tab["step"][()]) == [k, k + 1, k + 2]
        assert list(tab["first_frame"][()]) == [a.first for a in rep.avalanches]
        assert list(tab["record/rho"][()]) == [a.record.rho for a in rep.avalanches]
        assert "arch_before" not in tab                              # found again on reading


def test_a_frame_drawn_as_the_start_of_the_next_avalanche(run_file):
    """The last frame of an avalanche is the first of the next: seen from the next one,
    nothing has moved or left yet."""
    rep = replay(run_file, 23, 2)
    a, b = rep.avalanches
    assert b.first == a.last and rep.avalanche_of(b.first) is a
    assert np.isnan(rep.displacement(a.last)).sum() == a.record.rho        # the grains that left
    assert (rep.displacement(b.first, b) == 0).all() and (rep.speed(b.first, b) == 0).all()
    np.testing.assert_array_equal(rep.displacement(0, a), rep.displacement(0))


def _pixels(path):
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGBA"))


def test_plot_draws_a_replay_file_as_replay_png_does(run_file, tmp_path, run_cli):
    from granclog.plot.replay_step import fig_replay_step

    k = _quick(run_file, 26, 34, count=2)
    code, out, err = run_cli(["replay", run_file, "--avalanche", k, "--count", 2, "-o", tmp_path / "r",
                              "--png", "-q"])
    assert code == 0, err
    code, out, err = run_cli(["plot", tmp_path / "r.h5", "-o", tmp_path / "figs", "-q"])
    assert code == 0, err
    names = [f"replay_{what}_a{a}.{ext}" for a in (k, k + 1) for what in ("before", "clog")
             for ext in ("png", "pdf")]
    assert out.split() == [str(tmp_path / "figs" / n) for n in names]
    figs = tmp_path / "figs"
    for a in (k, k + 1):                                      # every avalanche's pair, as replay --png
        for what in ("before", "clog"):
            assert (_pixels(figs / f"replay_{what}_a{a}.png") == _pixels(tmp_path / f"r_{what}_a{a}.png")).all()
    assert not (_pixels(figs / f"replay_before_a{k + 1}.png") == _pixels(figs / f"replay_before_a{k}.png")).all()
    rep = replay(run_file, k, 2)                                  # drawn from memory: the same image
    second = rep.avalanches[1]
    mem = fig_replay_step(rep, second.first, tmp_path / "mem.png", avalanche=second)
    assert (_pixels(figs / f"replay_before_a{k + 1}.png") == _pixels(mem)).all()
    # one frame, by its time step, with the colouring and the region of `replay`
    t = int(rep.frame_steps[3])
    argv = ["--color", "speed", "--region", "5,15,-1,8"]
    code, out, err = run_cli(["plot", tmp_path / "r.h5", "-o", tmp_path / "one", "--step", t, *argv, "-q"])
    assert code == 0, err
    assert out.split() == [str(tmp_path / "one" / f"replay_t{t}.{ext}") for ext in ("png", "pdf")]
    code, _, err = run_cli(["replay", run_file, "--avalanche", k, "--count", 2, "-o", tmp_path / "p",
                            "--png-step", t, *argv, "-q"])
    assert code == 0, err
    assert (_pixels(tmp_path / "one" / f"replay_t{t}.png") == _pixels(tmp_path / f"p_t{t}.png")).all()


def test_plot_refuses_bad_replay_inputs_in_one_line(run_file, tmp_path, run_cli):
    from granclog.store.replay import write_replay

    rep = replay(run_file, 24)
    good = write_replay(rep, tmp_path / "r.h5")
    twin = write_replay(rep, tmp_path / "twin.h5")

    def refused(argv, *says):
        code, out, err = run_cli(["plot", *argv, "-o", tmp_path / "figs", "-q"])
        assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
        assert all(s in err for s in says), err
        assert not (tmp_path / "figs").exists()                          # nothing written

    refused([good, "--step", "12"], "--step", "'12' is not the time step of a frame of", str(good))
    refused([run_file, "--step", "12"], "--step", "replay files", "run file")
    refused([run_file, "--region", "0,1,0,1"], "--region", "replay files")
    refused([run_file, "--color", "speed"], "--color", "replay files")
    refused([good, run_file], str(run_file), "replay file", "apart")
    refused([good, "--only", "fig1"], "--only", str(good))
    refused([good, twin], str(twin), f"replay_before_a24, as {good} does")
    code, out, err = run_cli(["plot", good, tmp_path / "." / "r.h5", "-o", tmp_path / "once", "-q"])
    assert code == 0 and len(out.split()) == 4, err                      # the same file, drawn once
    other = tmp_path / "other.h5"
    shutil.copy(good, other)
    with h5py.File(other, "r+") as f:
        f["replay"].attrs["model_version"] = 1
    refused([other], str(other), "model version 1")
    for edit, says in ((lambda f: f["replay/avalanches/last_frame"].__setitem__(0, 0), "damaged"),
                       (lambda f: f.__delitem__("observables/left/value"), "damaged"),
                       (lambda f: f["observables/avalanche/value"].__setitem__(1, 99), "out of order"),
                       (lambda f: f.__delitem__("replay/avalanches"), "without its table of avalanches")):
        shutil.copy(good, other)
        with h5py.File(other, "r+") as f:
            edit(f)
        refused([other], str(other), says)
