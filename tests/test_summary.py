"""granclog.analysis.summary computes what the figures show, apart from drawing;
the registry of granclog.plot drives the command line without matplotlib."""

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from granclog import plot as gp
from granclog.analysis import summary as S
from granclog.engine.configuration import surface_profile
from granclog.analysis.groups import collect_runs, group_runs
from tests.conftest import cli_env
from tests.test_plot import _families_sweep, fake_run


def _light(code: str) -> list:
    """The heavy modules loaded after running ``code`` in a fresh interpreter."""
    code += ("\nimport sys; print('HEAVY', [m for m in ('matplotlib', 'numba', 'h5py', 'dask') "
             "if m in sys.modules])")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(),
                       timeout=120)
    assert p.returncode == 0, p.stderr
    return eval(p.stdout.rsplit("HEAVY", 1)[1])


@pytest.mark.parametrize("only", [None, ["fig4", "laws"], ["fig2", "arches", "fig1"]])
def test_summarize_is_the_summary_json_of_plot_runs(tmp_path, only):
    """The same runs: summarize gives the dict that plot writes to summary.json."""
    sweep, loader = _families_sweep(tmp_path)
    out = gp.plot_paths([sweep], tmp_path / "figs", loader=loader, only=only)
    written = json.loads((tmp_path / "figs" / "summary.json").read_text())
    assert out[-1].name == "summary.json"
    sections = [s.summary for s in gp.figure_specs(only) if s.summary]
    numbers = S.summarize(group_runs(collect_runs([sweep], loader)), sections)
    assert numbers == written
    assert set(written) == {"groups"} | set(sections)


def test_laws_read_the_tail_fits_of_the_outflow_computed_once(monkeypatch):
    runs = [fake_run(N=600, Lx=30, R=R, seed=s, n_aval=800, displacements=False, angles=False)
            for R in (1.0, 1.5, 2.0) for s in (1, 2)]
    from granclog.analysis.summary import _outflow

    calls = []
    monkeypatch.setattr(_outflow, "tail_fit", lambda rho, real=_outflow.tail_fit: calls.append(1) or real(rho))
    numbers = S.Summary(group_runs(runs))
    d = numbers.as_dict()
    assert len(calls) == 3                           # one fit per hole, shared by fig4 and laws
    (fam,), (lf,) = numbers.outflow, numbers.laws
    assert lf.sigma == [c.fit.alpha for c in fam.curves if c.fit is not None]
    law, out = d["laws"]["N600_Lx30"], d["outflow"]
    assert law["sigma"] == [out[t]["tail"]["alpha"] for t in out if "tail" in out[t]]
    assert law["mean_rho"] == pytest.approx([out[t]["mean"] for t in sorted(out, key=lambda t: out[t]["R"])])
    # every interval comes with its autocorrelation time, sample size and batch length
    n = len(law["mean_rho"])
    for k in ("tau_int", "ess", "batch_len", "batch_tau", "batches_short"):
        assert len(law[k]) == n, k
    assert all(isinstance(b, bool) for b in law["batches_short"])
    assert law["batch_tau"] == pytest.approx([b / t for b, t in zip(law["batch_len"], law["tau_int"])])


def test_summary_computes_without_matplotlib_or_numba():
    """Importing the summary loads neither; a summary of data without outflow
    tails (no powerlaw fit, whose package loads matplotlib) neither."""
    assert _light("import granclog.analysis.summary, granclog.analysis.groups") == []
    assert _light("from tests.test_plot import fake_run\n"
                  "from granclog.analysis.summary import summarize\n"
                  "from granclog.analysis.groups import group_runs\n"
                  "d = summarize(group_runs([fake_run(N=200, Lx=20, R=0.7, outflow=False)]))\n"
                  "assert set(d) == {'groups', 'angles', 'displacements'}, set(d)") == []


def test_help_and_registry_import_no_matplotlib():
    for argv in (["--help"], ["plot", "--help"]):
        assert _light(f"from granclog.cli import run_cli\nassert run_cli({argv!r}) == 0") == []
    assert _light("import granclog.plot as gp\nassert gp.FIGURES and gp.owned_files('.') is not None") == []


def test_registry_drives_the_cli_choices():
    from granclog import cli

    (only,) = [p for p in cli.plot.params if p.name == "only"]
    assert tuple(only.type.choices) == cli.PLOT_FIGURES == gp.FIGURES == tuple(gp.REGISTRY)
    for spec in gp.REGISTRY.values():
        assert f"{spec.name:<7} {spec.description}" in cli.plot.epilog
        mod = spec.load()
        assert callable(mod.steps) and getattr(gp, spec.function) is getattr(mod, spec.function)
        assert all(stem.startswith(spec.name + "_") for stem in spec.stems)
        assert spec.summary is None or spec.summary in S.SECTIONS
    assert {s.summary for s in gp.REGISTRY.values()} - {None} == set(S.SECTIONS)
    assert gp.FIGURE_FILES == {s.name: s.stems for s in gp.REGISTRY.values()}
    with pytest.raises(ValueError, match="fig9"):
        gp.figure_specs(["fig1", "fig9"])


def test_arch_records_prefer_the_observables_and_read_old_files():
    new = np.array([3, 4]), np.array([1.0, 2.0])
    old = np.array([5, 6, 7]), np.array([3.0, 4.0, 5.0])
    both = SimpleNamespace(observables={"arch_size": new[0], "arch_span": new[1]},
                           engine_state={"arch_size": old[0], "arch_span": old[1]})
    older = SimpleNamespace(observables={"rho": np.ones(3)}, engine_state={"arch_size": old[0],
                                                                           "arch_span": old[1]})
    for run, want in ((both, new), (older, old)):
        got = S.arch_records(run)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
    assert S.arch_records(SimpleNamespace(observables={}, engine_state={})) is None
    assert S.arch_records(SimpleNamespace(observables={"arch_size": np.ones(2), "arch_span": np.ones(3)})) is None


def test_surface_profile_is_the_highest_top_per_column():
    pos = np.array([[0.5, 1.0], [0.6, 3.0], [2.5, 1.0], [3.99, 2.0]])
    x, h = surface_profile(pos, 4.0, 0.5)
    np.testing.assert_allclose(x, [0.5, 1.5, 2.5, 3.5])
    np.testing.assert_allclose(h, [3.5, 0.0, 1.5, 2.5])
    snap = S.snapshot(fake_run(N=100, Lx=20, stage="burnin", n_aval=0))
    assert not snap.measured and snap.profile[1].max() == pytest.approx(snap.positions[:, 1].max() + snap.radius)
    assert S.snapshot(fake_run(N=100, Lx=20), profile=False).profile is None
