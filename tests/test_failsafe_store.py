"""The store against a hostile world: full disks, tampered run files, lazy snapshots.

* a full disk (ENOSPC, EDQUOT) is one line naming the file and the space needed,
  exit 1; the ``.tmp`` is removed and the committed file stays intact and
  resumable -- patched writes, a patched ``shutil.disk_usage``, and (as root,
  where mounting is allowed) a real 600 KB tmpfs;
* a run file whose stored pile is impossible (a ghost grain, NaN, overlaps, a
  grain in the floor, the wrong N) is refused on resume, extension and burn-in
  with one line naming the file and the grain (exit 2); ``granclog info`` still
  reads it;
* ``write_text_atomic``; snapshots read on first access.
"""

from __future__ import annotations

import errno
import math
import os
import shutil
import subprocess
import h5py
import numpy as np
import pytest

from granclog import store
from granclog.config import parse_config
from granclog.errors import ConfigError, DiskFullError, FileFormatError, GranclogError
from granclog.records import RECORD_FIELDS
from granclog.runner.experiment import run_experiment
from granclog.store import Pending, bad_grain, check_state, load_run, write_checkpoint, write_text_atomic
from tests.conftest import SMALL_TOML, assert_same_run, granclog_proc
from tests.test_store import engine_state

R0 = 1 / math.sqrt(2)
GEOM = dict(Lx=20.0, Ly=40.0, r=R0, R=1.0, edge="corner", epsilon=1e-6)  # SMALL_TOML's bin


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A finished SMALL_TOML run (the reference) and one stopped at the start of the measurement."""
    d = tmp_path_factory.mktemp("runs")
    cfg = parse_config(SMALL_TOML)
    done, burnt = d / "done.h5", d / "burnt.h5"
    assert run_experiment(cfg, done)["status"] == "done"
    assert run_experiment(cfg, burnt, until="burnin")["status"] == "reached"
    return {"done": done, "burnt": burnt}


def _copy(src, dst):
    shutil.copyfile(src, dst)
    return dst


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("Error: ") and "Traceback" not in err, err
    return lines[0]


# ------------------------------------------------------------------ full disk


class _FailingWrites:
    """os.write that writes ``ok`` chunks, then fails with ``code`` (a disk filling up)."""

    def __init__(self, code, ok=1):
        self.real, self.code, self.ok, self.calls = os.write, code, ok, 0

    def __call__(self, fd, data):
        self.calls += 1
        if self.calls > self.ok:
            raise OSError(self.code, os.strerror(self.code))
        return self.real(fd, data)


def _checkpoint(path, cfg, n, start=0, pending=None):
    N = cfg.grains.N
    pending = Pending() if pending is None else pending
    for i in range(start, start + n):
        pending.add(dict(zip(RECORD_FIELDS, (i + 1, 2 * i, 3 * i, i, i % 2, 0))), step=i + 1,
                    time=float(i), burnin=False, events={"redeposited": [i % 150]})
        pending.add_snapshot(i + 1, float(i), np.full((N, 2), float(i)))
    write_checkpoint(path, cfg, stage="measure",
                     counters={"deposited": N, "measured": start + n, "elapsed_s": 0.0},
                     engine_state=engine_state(N),
                     histograms={"angles_initial": np.zeros(360, np.int64)}, pending=pending)
    return pending


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EDQUOT], ids=["ENOSPC", "EDQUOT"])
def test_disk_full_part_way_keeps_the_committed_file(tmp_path, monkeypatch, code):
    cfg = parse_config(SMALL_TOML)
    out = tmp_path / "run.h5"
    _checkpoint(out, cfg, 3)
    before = out.read_bytes()
    monkeypatch.setattr(store.atomic, "_WRITE_CHUNK", 4096)
    fail = _FailingWrites(code, ok=2)
    pending = Pending()
    with monkeypatch.context() as m:
        m.setattr(os, "write", fail)
        with pytest.raises(DiskFullError) as e:
            _checkpoint(out, cfg, 20, start=3, pending=pending)
    assert fail.calls == 3  # two chunks of the .tmp were written before the disk was full
    msg = str(e.value)
    assert "\n" not in msg and str(out) in msg and " MB" in msg and "holds its last checkpoint" in msg
    need = float(msg.split("needs about ")[1].split(" MB")[0])
    assert need * 1e6 > len(before)  # at least the size of a copy of the committed file
    assert not isinstance(e.value, (ConfigError, FileFormatError))
    assert out.read_bytes() == before
    assert not (tmp_path / "run.h5.tmp").exists()
    assert len(pending) == 40  # kept for the next try
    _checkpoint(out, cfg, 0, start=23, pending=pending)  # room again: the same records commit
    d = load_run(out)
    np.testing.assert_array_equal(d.observables["rho"], np.arange(1, 24))
    assert len(d.snapshot_steps) == 23


def test_too_little_free_space_refuses_before_writing(tmp_path, monkeypatch):
    cfg = parse_config(SMALL_TOML)
    out = tmp_path / "run.h5"
    _checkpoint(out, cfg, 3)
    before = out.read_bytes()
    real = shutil.disk_usage

    def tiny(p):
        return real(p)._replace(free=1000)

    opened = []
    real_open = os.open
    with monkeypatch.context() as m:
        m.setattr(shutil, "disk_usage", tiny)
        m.setattr(os, "open", lambda p, *a, **k: (opened.append(str(p)), real_open(p, *a, **k))[1])
        with pytest.raises(DiskFullError, match=r"needs about 0\.\d+ MB free in .*, 0\.001 MB free"):
            _checkpoint(out, cfg, 5, start=3)
    assert not any(p.endswith(".tmp") for p in opened)  # refused before the .tmp was created
    assert out.read_bytes() == before


def test_a_run_on_a_full_disk_stops_in_one_line_and_resumes_exactly(tmp_path, runs, monkeypatch, run_cli):
    cfgp = tmp_path / "small.toml"
    cfgp.write_text(SMALL_TOML)
    out = tmp_path / "full.h5"
    assert run_experiment(parse_config(SMALL_TOML), out, stop_after=12)["status"] == "stopped"
    before = out.read_bytes()
    monkeypatch.setattr(store.atomic, "_WRITE_CHUNK", 4096)
    with monkeypatch.context() as m:
        m.setattr(os, "write", _FailingWrites(errno.ENOSPC, ok=3))
        code, _, err = run_cli(["run", cfgp, "-o", out, "-q"])
    assert code == 1, err
    line = _one_line(err)
    assert str(out) in line and "not enough disk space" in line and " MB" in line
    assert out.read_bytes() == before
    assert not (tmp_path / "full.h5.tmp").exists()
    code, _, err = run_cli(["run", cfgp, "-o", out, "-q"])
    assert code == 0, err
    assert_same_run(load_run(out), load_run(runs["done"]))


#: fills a 600 KB disk: a snapshot (2.4 KB) after every avalanche, a checkpoint after each
FULL_TOML = SMALL_TOML.replace("avalanches = 40", "avalanches = 300").replace(
    "snapshot_every = 10", "snapshot_every = 1")


@pytest.fixture
def tiny_tmpfs(tmp_path):
    """A real 600 KB tmpfs (root only, where mounting is allowed); skips otherwise."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if os.name != "posix" or os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("mounting a tmpfs needs root and mount(8)")
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=600k", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if p.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {p.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_real_full_disk(tmp_path, tiny_tmpfs):
    """The hostile trial: before, HDF5 wrote into the full disk and the process crashed
    (exit 139, or a RuntimeError over two lines) after tracebacks."""
    cfg = tmp_path / "full.toml"
    cfg.write_text(FULL_TOML)
    out = tiny_tmpfs / "OUT.h5"
    p = granclog_proc("run", cfg, "-o", out, "-q")
    assert p.returncode == 1, (p.returncode, p.stderr)
    line = _one_line(p.stderr)
    assert str(out) in line and " MB" in line and "not enough disk space" in line
    assert not (tiny_tmpfs / "OUT.h5.tmp").exists()
    d = load_run(out)  # the committed file is intact ...
    check_state(d)
    assert 0 < d.n_measured < 300
    subprocess.run(["mount", "-o", "remount,size=8m", str(tiny_tmpfs)], check=True)
    p = granclog_proc("run", cfg, "-o", out, "-q")  # ... and resumes where it stopped
    assert p.returncode == 0, p.stderr
    ref = tmp_path / "ref.h5"
    run_experiment(parse_config(FULL_TOML, ["output.checkpoint_every_s=1000"]), ref)
    assert_same_run(load_run(out), load_run(ref))


def test_write_text_atomic(tmp_path, monkeypatch):
    p = tmp_path / "sweep.toml"
    write_text_atomic(p, "a = 1\n")
    write_text_atomic(p, "a = 2\n")
    assert p.read_text() == "a = 2\n" and sorted(os.listdir(tmp_path)) == ["sweep.toml"]
    with monkeypatch.context() as m:
        m.setattr(os, "write", _FailingWrites(errno.ENOSPC, ok=0))
        with pytest.raises(DiskFullError, match="sweep.toml.*is unchanged"):
            write_text_atomic(p, "a = 3\n")
    assert p.read_text() == "a = 2\n" and sorted(os.listdir(tmp_path)) == ["sweep.toml"]


# ------------------------------------------------------------------ tampered run files


def _tamper(path, edit):
    """Apply ``edit(engine_positions) -> engine_positions`` to the file."""
    with h5py.File(path, "r+") as f:
        name = "granclog/state/engine/positions"
        old = f[name][()]
        new = edit(old.copy())
        if new.shape == old.shape:
            f[name][...] = new
        else:
            del f[name]
            f[name] = new


def _move(i, xy):
    def edit(eng):
        eng[i] = xy
        return eng
    return edit


def _near(i, j, dx):
    def edit(eng):
        eng[i] = ((eng[j, 0] + dx) % 20.0, eng[j, 1])
        return eng
    return edit


def _drop_last(eng):
    return eng[:-1]


TAMPER = {  # name: (edit, what the one line says)
    "ghost": (_move(3, (1e6, -50.0)), r"grain 3 at \(1000000\.0, -50\.0\) .*outside the bin"),
    "nan": (_move(5, (np.nan, 2.0)), r"grain 5 at \(nan, 2\.0\) .*not a finite position"),
    "in the floor": (_move(2, (1.0, 0.3)), r"grain 2 at \(1\.0, 0\.3\) .*sinks into the floor"),
    "under the hole": (_move(4, (10.0, -0.1)), r"grain 4 .*below the floor: y must be > 0"),
    "over the top": (_move(6, (5.0, 39.5)), r"grain 6 .*top of the bin"),
    "overlap": (_near(0, 100, 0.5), r"grain 0 at .* overlaps grain \d+ at .*closer than 2r - epsilon"),
    "wrong N": (_drop_last, r"engine/positions holds an array of shape \(149, 2\).*N = 150"),
}


@pytest.mark.parametrize("case", list(TAMPER))
def test_tampered_pile_is_refused_in_one_line(tmp_path, runs, run_cli, case):
    edit, what = TAMPER[case]
    path = _copy(runs["burnt"], tmp_path / "tampered.h5")
    _tamper(path, edit)
    with pytest.raises(FileFormatError, match=what):
        check_state(load_run(path))
    cfgp = tmp_path / "small.toml"
    cfgp.write_text(SMALL_TOML)
    before = path.read_bytes()
    code, _, err = run_cli(["run", cfgp, "-o", path, "-q"])
    assert code == 2, err
    line = _one_line(err)
    assert line.startswith(f"Error: {path}: ") and "move it away" in line
    assert path.read_bytes() == before and not (tmp_path / "tampered.h5.lock").exists()
    code, out, err = run_cli(["info", path])  # still readable for a look
    assert code == 0 and "measured  0/40" in out, err


def test_ghost_grain_refused_by_burnin_and_extension(tmp_path, runs, run_cli):
    cfgp = tmp_path / "small.toml"
    cfgp.write_text(SMALL_TOML)
    init = tmp_path / "init.h5"
    assert run_experiment(parse_config(SMALL_TOML), init, until="init")["status"] == "reached"
    done = _copy(runs["done"], tmp_path / "done.h5")
    for p in (init, done):
        _tamper(p, _move(3, (1e6, -50.0)))
    for argv in (["burnin", init, "-q"], ["run", cfgp, "-o", done, "--set", "protocol.avalanches=50"]):
        code, _, err = run_cli(argv)
        assert code == 2, (argv, err)
        assert "grain 3 at (1000000.0, -50.0)" in _one_line(err)


def test_unrestorable_engine_state_is_a_bad_file(tmp_path, runs, run_cli):
    path = _copy(runs["burnt"], tmp_path / "cut.h5")
    with h5py.File(path, "r+") as f:
        del f["granclog/state/engine/candidates"]
    cfgp = tmp_path / "small.toml"
    cfgp.write_text(SMALL_TOML)
    code, _, err = run_cli(["run", cfgp, "-o", path])
    assert code == 2, err
    line = _one_line(err)
    assert str(path) in line and "engine state cannot be restored" in line and "candidates" in line


def test_real_piles_pass_at_every_stage(tmp_path, runs, monkeypatch):
    """check_state accepts what the engine makes: mid-deposition, burnt in, finished."""
    from granclog.engine import Engine
    from granclog.errors import EngineError

    real, calls = Engine.deposit, {"n": 0}

    def stop_in_the_second_chunk(self, n):
        calls["n"] += 1
        if calls["n"] == 2:
            raise EngineError("stop (injected)")
        return real(self, n)

    cfg = parse_config(SMALL_TOML)
    mid = tmp_path / "mid.h5"
    with monkeypatch.context() as m:
        m.setattr(Engine, "deposit", stop_in_the_second_chunk)
        with pytest.raises(EngineError, match="injected"):
            run_experiment(cfg, mid)
    d = load_run(mid)
    assert d.stage == "init" and 0 < d.counters["deposited"] < cfg.grains.N
    check_state(d)
    check_state(load_run(runs["burnt"]))
    check_state(load_run(runs["done"]))
    for frame in load_run(runs["done"]).snapshots:
        assert bad_grain(frame, **GEOM) is None
    assert run_experiment(cfg, mid)["status"] == "done"  # resumes from the half-filled bin
    assert_same_run(load_run(mid), load_run(runs["done"]))


def test_bad_grain_geometry():
    r = R0
    assert bad_grain(np.array([[10.0, 0.3]]), **GEOM) is None  # over the hole: below floor level is fine
    assert bad_grain(np.array([[10.0, 0.3]]), **{**GEOM, "edge": "line"})[1].startswith("sinks into")
    assert bad_grain(np.array([[8.0, 0.3]]), **GEOM)[1].startswith("sinks into")  # beside the hole
    assert bad_grain(np.array([[8.0, r - 0.5e-6]]), **GEOM) is None  # within epsilon of the floor
    assert bad_grain(np.array([[20.0, 5.0]]), **GEOM)[1].startswith("lies outside the bin")  # x = Lx
    pair = np.array([[3.0, 5.0], [0.1, 5.0], [19.9, 5.0]])  # 1 and 2 touch across the seam
    i, what = bad_grain(pair, **GEOM)
    assert i == 1 and what.startswith("overlaps grain 2 at (19.9, 5.0): centres 0.2")
    ok = np.array([[0.0, 5.0], [2 * r - 0.5e-6, 5.0]])  # closer than 2r by less than epsilon
    assert bad_grain(ok, **GEOM) is None
    # many grains: the lowest index of an overlapping pair, wherever the pair is
    rng = np.random.default_rng(1)
    grid = np.array([(0.5 + 1.5 * i, 1.0 + 1.5 * j) for j in range(20) for i in range(13)])
    grid = grid[rng.permutation(len(grid))]
    assert bad_grain(grid, **GEOM) is None
    grid[117] = grid[42] + (0.3, 0.0)
    assert bad_grain(grid, **GEOM)[0] == 42


# ------------------------------------------------------------------ lazy snapshots


def test_snapshots_are_read_on_first_access(runs):
    full = load_run(runs["done"])
    assert full.snapshots.shape == (4, 150, 2)
    cheap = load_run(runs["done"], arrays=False)
    assert cheap._snapshots is None and cheap.engine_state == {}  # nothing big read yet
    assert cheap.counters == full.counters and cheap.n_measured == 40
    np.testing.assert_array_equal(cheap.snapshots, full.snapshots)
    lazy = load_run(runs["done"], lazy_snapshots=True)
    assert lazy._snapshots is None and lazy.engine_state
    np.testing.assert_array_equal(lazy.snapshots, full.snapshots)


def test_lazy_snapshots_of_a_vanished_file_are_a_file_error(tmp_path, runs):
    path = _copy(runs["done"], tmp_path / "gone.h5")
    d = load_run(path, arrays=False)
    path.unlink()
    with pytest.raises(FileFormatError, match="gone.h5: cannot read the snapshots"):
        d.snapshots  # noqa: B018


def test_an_hdf5_whose_images_do_not_reopen_is_refused_in_one_line(tmp_path, monkeypatch):
    """HDF5 1.14 writes in-memory images that fail to reopen: refuse before writing anything."""
    out = tmp_path / "run.h5"
    monkeypatch.setattr(h5py.version, "hdf5_version_tuple", (1, 14, 6))
    with pytest.raises(GranclogError) as e:
        run_experiment(parse_config(SMALL_TOML), out, until="init")
    assert "install h5py >= 3.16" in str(e.value) and "\n" not in str(e.value)
    assert not out.exists() and not list(tmp_path.glob("*.tmp*"))
