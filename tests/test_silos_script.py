"""scripts/silos.py on a tiny study folder made by ``granclog sweep`` (quick scenes, 100 grains,
2 seeds x 20 avalanches): every folder read is printed with its runs (a missing one as missing,
an unfinished run counted as skipped), the tables hold the between-seed numbers of the runs, and
the four figures are written."""

from __future__ import annotations

import importlib.util
import shutil
import sys

import h5py
import numpy as np
import pytest

from granclog.cli import run_cli
from granclog.store import load_run

from tests.conftest import REPO

FLAT_R = 1.7677669529663689
SMALL = ["--seeds", "2", "-q", "--workers", "1", "--set", "grains.N=100", "--set", "bin.Ly=40",
         "--set", "protocol.burnin_outflow=20", "--set", "protocol.avalanches=20"]


def _sweep(config, out, *extra):
    assert run_cli(["sweep", config, "-o", str(out), *SMALL, *extra]) == 0


@pytest.fixture(scope="module")
def silos():
    sys.path.insert(0, str(REPO / "scripts"))   # silos.py imports fig4_fast and scenes beside it
    try:
        spec = importlib.util.spec_from_file_location("silos", REPO / "scripts" / "silos.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        yield mod
    finally:
        sys.path.remove(str(REPO / "scripts"))


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    """rough and periodic walls at D/d = 1.5 and 2.5, an obstacle at H = d and a hopper at 45
    degrees (D/d = 2.5); no smooth walls; one copy of a rough run marked unfinished."""
    root = tmp_path_factory.mktemp("walls")
    holes = f"hole.R=[1.0606601717798212,{FLAT_R}]"
    _sweep("silo_rough_quick", root / "rough", "--set", holes)
    _sweep("silo_rough_quick", root / "periodic", "--set", holes, "--set", 'scene.walls="periodic"')
    _sweep("silo_obstacle_quick", root / "obstacle_h1.4142135623730951",
           "--set", "scene.obstacle.height=1.4142135623730951")
    _sweep("hopper_quick", root / "hopper_45", "--set", "scene.hopper.angle_deg=45.0")
    src = root / "rough" / f"R={FLAT_R!r}" / "seed=0.h5"
    shutil.copy(src, src.with_name("seed=9.h5"))
    with h5py.File(src.with_name("seed=9.h5"), "r+") as f:
        f["granclog/state"].attrs["stage"] = "measure"
    return root


def test_the_tables_and_figures_of_a_tiny_study(silos, root, tmp_path, capsys):
    res = silos.main([str(root), "-o", str(tmp_path / "fig" / "silos")])
    out = capsys.readouterr().out
    for missing in ("smooth", "smooth_R4", "periodic_R4", "obstacle_h2.8284271247461903", "hopper_30"):
        assert f"`{root / missing}`: missing" in out
    assert f"`{root / 'rough'}`: N=100 Lx=14, Ly 40, walls rough" in out
    assert "run files 5: 4 done, 1 skipped (stage not done: running or failed)" in out
    assert f"`{root / 'periodic'}`: N=100 Lx=14, Ly 40, walls periodic" in out and "run files 4: 4 done, 0 skipped" in out

    # the between-seed numbers are those of the run files (the unfinished copy left out)
    runs = [load_run(root / "rough" / f"R={FLAT_R!r}" / f"seed={k}.h5", arrays=False) for k in (0, 1)]
    flat = res["walls"]["rough"][FLAT_R]
    rho = [np.mean(r.observables["rho"]) for r in runs]
    assert flat["seeds"] == 2 and flat["rho"][0] == pytest.approx(np.mean(rho))
    assert res["flat"] is flat
    assert f"| rough | 2.5 | 2 x 20 | {flat['rho'][0]:.3f} ± {flat['rho'][1]:.3f} |" in out
    assert "| periodic | 2.5 | 2 x 20 |" in out and "(ref) | (ref) |" in out
    assert "unpaired (Welch), between seeds" in out and "pooled" in out

    # the laws: two points cannot fit two parameters with a dof left, so no law is best and none is claimed
    assert "| rough | 1.5, 2.5 | paper |" in out and "lowest chi^2" not in out

    # the obstacle and the hopper against the flat silo
    ((h, obst),) = res["obstacle"]
    ((angle, hop),) = res["hopper"]
    assert h == pytest.approx(1.0) and angle == 45.0
    assert f"| 1 | 2 x 20 | {obst['rho'][0]:.3f} ± {obst['rho'][1]:.3f} |" in out
    assert f"| {obst['rho'][0] / flat['rho'][0]:.3f} |" in out
    assert f"| 45° | 2 x 20 | {hop['rho'][0]:.3f}" in out

    for name in ("walls", "shape", "obstacle", "hopper"):
        png = tmp_path / "fig" / f"silos_{name}.png"
        assert png.stat().st_size > 10_000, name


def test_another_baseline_for_the_obstacle(silos, root, capsys):
    """--obstacle-flat: the obstacle against another folder's outlet, the hopper still against ROOT/rough;
    a baseline in another bin is said below the table."""
    res = silos.main([str(root), "--obstacle-flat", str(root / "periodic"), "-o", ""])
    out = capsys.readouterr().out
    assert res["obstacle_flat"] is res["walls"]["periodic"][FLAT_R] and res["flat"] is res["walls"]["rough"][FLAT_R]
    assert f"against the flat silo `{root / 'periodic'}/R={FLAT_R!r}`" in out
    assert "| flat silo (Ly 40, periodic/) | 2 x 20 |" in out and "| flat silo (Ly 40, rough/) | 2 x 20 |" in out
    assert "not read" not in out and "figures:" not in out

    ((_, obst),) = res["obstacle"]
    tall = dict(obst, config={**obst["config"], "bin": {**obst["config"]["bin"], "Ly": 110.0}})
    table = silos.scene_table([(1.0, tall)], res["flat"], "H/d", "")
    assert "note: Ly differs: the flat silo's 40, these runs' 110" in table
    assert "differs" not in silos.scene_table([(1.0, obst)], res["flat"], "H/d", "")
