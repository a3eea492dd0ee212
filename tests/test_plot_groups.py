"""granclog plot never pools runs of different settings, and their figures never
overwrite each other: runs that differ in a model key are groups (and figures)
of their own, named by the keys that tell them apart; summary.json lists every
file read under its group; the progress counts the figures written."""

import json
import re
from pathlib import Path

import pytest

from granclog import plot as gp
from granclog.analysis.groups import MODEL_KEYS, group_runs
from granclog.analysis.summary import summarize
from tests.conftest import SMALL_TOML
from tests.test_plot import fake_run

#: a value of each model key other than fake_run's
_OTHER = {"grains.N": 400, "bin.Lx": 30.0, "bin.Ly": 90.0, "grains.radius": 0.6, "hole.R": 1.5,
          "hole.edge": "line", "dynamics.delta": 0.05, "dynamics.epsilon": 1e-7, "dynamics.eta": 1e-9,
          "dynamics.max_steps": 5000, "protocol.burnin_avalanches": 7, "protocol.burnin_outflow": 9,
          "scene.walls": "rough", "scene.fixed": [{"x": 3.0, "y": 0.7071067811865476}],
          "scene.obstacle.height": 4.0, "scene.obstacle.diameter": 4.0, "scene.hopper.angle_deg": 50.0}
#: the short name of each model key, as the tags write it
_SHORT = {v: k for k, v in MODEL_KEYS.items()}


def _run(path="a.h5", keys=(), **kw):
    """A fake run (tests.test_plot.fake_run) with the config values ``keys`` (dotted -> value)."""
    kw = {"N": 300, "Lx": 20.0, "R": 1.25, "n_aval": 300, "displacements": False, "angles": False, **kw}
    run = fake_run(path=str(path), **kw)
    for dotted, v in dict(keys).items():
        *tables, name = dotted.split(".")
        d = run.config
        for t in tables:          # [scene.obstacle]: a sub-table
            d = d.setdefault(t, {})
        d[name] = v
    return run


def _folder(runs):
    """Empty *.h5 files at the runs' paths, and a loader that returns the runs for them."""
    fakes = {}
    for r in runs:
        r.path.parent.mkdir(parents=True, exist_ok=True)
        r.path.write_bytes(b"")
        fakes[r.path.resolve()] = r
    return lambda path: fakes[Path(path).resolve()]


def _stems(out, ext=".png"):
    return {p.stem for p in out if p.suffix == ext}


def test_model_keys_are_the_settings_that_are_never_pooled():
    assert set(MODEL_KEYS.values()) == set(_OTHER)


@pytest.mark.parametrize("dotted", sorted(_OTHER))
def test_runs_that_differ_in_a_model_key_are_never_pooled(dotted):
    """Two groups, whose tags differ (and carry the key unless N, Lx or R tells them apart);
    runs that differ in the seed, the scheduler, the run length or the measure are one group."""
    base = [_run("a.h5", seed=1), _run("b.h5", seed=2, n_aval=200),
            _run("c.h5", {"dynamics.schedule": "sweep", "measure.snapshot_every": 7})]
    other = _run("d.h5", {dotted: _OTHER[dotted]})
    groups = group_runs(base + [other])
    assert sorted(len(g.runs) for g in groups) == [1, 3]
    tags = [g.tag for g in groups]
    assert len(set(tags)) == 2
    name = _SHORT[dotted]
    if name not in ("N", "Lx", "R"):
        assert all(f"_{name}=" in t for t in tags), tags
    assert all("=" not in g.tag for g in group_runs(base))      # one setting: the plain name


def test_values_that_read_alike_are_written_in_full():
    groups = group_runs([_run("a.h5"), _run("b.h5", {"bin.Lx": 20.0000001})])
    assert len({g.tag for g in groups}) == 2
    assert {g.tag for g in groups} == {"N300_Lx20_R1.25_Lx=20", "N300_Lx20_R1.25_Lx=20.0000001"}


def test_mixed_files_corner_and_line(tmp_path, capsys):
    """The issue's `granclog plot w_base.h5 w_line.h5`: two settings of one N, Lx and R."""
    runs = [_run(tmp_path / f"w_{n}.h5", {"hole.edge": e}, angles=True)
            for n, e in (("base", "corner"), ("line", "line"))]
    loader = _folder(runs)
    figdir = tmp_path / "figs"
    out = gp.plot_paths([r.path for r in runs], figdir, loader=loader, quiet=False)
    names = [p.name for p in out]
    assert len(names) == len(set(names))
    assert _stems(out) == _stems(out, ".pdf")
    assert _stems(out) == {f"{stem}_N300_Lx20_R1.25_edge={e}" for e in ("corner", "line")
                           for stem in ("fig1_snapshot", "fig2_angles", "fig4_outflow")}
    # the progress counts the figures written
    (done, total), = re.findall(r"drawing figures: (\d+)/(\d+) figure", capsys.readouterr().err)[-1:]
    assert int(done) == int(total) == len(_stems(out))
    summ = json.loads((figdir / "summary.json").read_text())
    assert {t: (g["runs"], g["setting"]["edge"]) for t, g in summ["groups"].items()} == {
        "N300_Lx20_R1.25_edge=corner": ([str(runs[0].path)], "corner"),
        "N300_Lx20_R1.25_edge=line": ([str(runs[1].path)], "line")}
    assert [summ["outflow"][t]["avalanches"] for t in summ["groups"]] == [300, 300]
    # a later plot of one of them replaces every figure of both
    assert gp.owned_files(figdir) == sorted(out)
    again = gp.plot_paths([runs[1].path], figdir, loader=loader, only=["fig4"])
    assert sorted(p.name for p in figdir.iterdir()) == sorted(p.name for p in again) == [
        "fig4_outflow_N300_Lx20_R1.25.pdf", "fig4_outflow_N300_Lx20_R1.25.png", "summary.json"]


def test_tradeoff_folder(tmp_path):
    """A folder laid out by `granclog tradeoff` (two settings x two seeds): the seeds of a
    setting are pooled, the settings are not, and the reference setting is there."""
    from granclog.config import parse_config
    from granclog.runner.tradeoff import axes_of, default_of, plan_study, reference_of, settings_of
    from granclog.runner.tradeoff.plan import write_study_file

    cfg = parse_config(SMALL_TOML, ["hole.R=1.25"])
    axes = axes_of([("dynamics.delta", [0.05, 0.1], "--delta"), ("dynamics.epsilon", [1e-6], "--epsilon")])
    settings = settings_of(cfg, axes)
    planned = plan_study(cfg, settings, 2, tmp_path / "study")
    write_study_file(cfg, axes, settings, reference_of(settings, axes), default_of(cfg, axes), planned, 2,
                     tmp_path / "study")
    runs = []
    for p in planned:
        run = _run(p.path, N=150, seed=p.seed)
        run.config = p.cfg.to_dict()
        runs.append(run)
    out = gp.plot_paths([tmp_path / "study"], tmp_path / "figs", loader=_folder(runs), only=["fig1", "fig4"])
    assert _stems(out) == {f"{fig}_N150_Lx20_R1.25_delta={d}" for fig in ("fig1_snapshot", "fig4_outflow")
                           for d in ("0.05", "0.1")}             # epsilon is the same: not in the names
    summ = json.loads((tmp_path / "figs" / "summary.json").read_text())
    listed = {t: sorted(g["runs"]) for t, g in summ["groups"].items()}
    assert listed == {f"N150_Lx20_R1.25_delta={s.delta:g}": sorted(str(p.path) for p in planned
                                                                 if p.setting == s.label)
                      for s in settings}
    ref = reference_of(settings)
    assert f"N150_Lx20_R1.25_delta={ref.delta:g}" in listed
    assert all(summ["outflow"][t]["avalanches"] == 600 for t in listed)     # two seeds each


def test_one_R_of_two_settings_is_never_one_point_of_the_laws(tmp_path):
    """An R sweep of two edge models: a Fig. 4 and a laws figure per edge model, each with its two R."""
    runs = [_run(tmp_path / "sweep" / e / f"R={R:g}" / "seed=1.h5", {"hole.edge": e}, R=R)
            for e in ("corner", "line") for R in (1.0, 1.5)]
    out = gp.plot_paths([tmp_path / "sweep"], tmp_path / "figs", loader=_folder(runs), only=["fig4", "laws"])
    assert _stems(out) == {f"{fig}_N300_Lx20_edge={e}" for fig in ("fig4_outflow", "laws_outflow")
                           for e in ("corner", "line")}
    laws = json.loads((tmp_path / "figs" / "summary.json").read_text())["laws"]
    assert {k: len(v["R_over_r"]) for k, v in laws.items()} == {"N300_Lx20_edge=corner": 2,
                                                               "N300_Lx20_edge=line": 2}


def test_families_of_sizes_carry_the_key_that_tells_them_apart(tmp_path):
    """Two families of sizes at one R that differ in delta: the names say delta even where
    one family has one size and the other two (their N and Lx parts differ)."""
    runs = [_run(f"{N}_{d}.h5", {"dynamics.delta": d}, N=N, Lx=Lx, R=0.7, outflow=False, displacements=True)
            for N, Lx, d in ((300, 20.0, 0.1), (625, 40.0, 0.1), (300, 20.0, 0.05))]
    groups = group_runs(runs)
    out = gp.fig_displacements(groups, tmp_path)
    assert _stems(out) >= {"fig3_displacements_R0.7_delta=0.1",
                           "fig3_displacements_N300_Lx20_R0.7_delta=0.05"}
    assert len(_stems(out)) == len({p.name for p in out}) / 2
    d = summarize(groups, ["displacements"])["displacements"]
    assert set(d) == {"R0.7_delta=0.1", "N300_Lx20_R0.7_delta=0.05"}
    assert set(d["R0.7_delta=0.1"]) == {"N300_Lx20_R0.7_delta=0.1", "N625_Lx40_R0.7_delta=0.1",
                                        "extrapolation"}


def test_two_figures_of_one_name_are_an_error(tmp_path):
    from granclog.plot.driver import _draw

    def step(stage):
        (stage / "x.png").write_text("")
        return [stage / "x.png"]

    with pytest.raises(RuntimeError, match="x.png"):
        _draw([step, step], tmp_path, quiet=True)
