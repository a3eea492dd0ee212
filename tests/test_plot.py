"""Tests of granclog.plot on synthetic RunData-like objects (and one real run)."""

import json
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from granclog import plot as gp
from granclog.analysis.summary import summarize

R0 = 1 / math.sqrt(2)


def _hex_pile(N, Lx, r, rng):
    d = 2 * r
    per_row = int(Lx // d)
    pos = []
    row = 0
    while len(pos) < N:
        off = (row % 2) * r
        for k in range(per_row):
            if len(pos) == N:
                break
            pos.append(((off + r + k * d) % Lx, r + row * d * math.sqrt(3) / 2))
        row += 1
    pos = np.array(pos) + rng.normal(0, 0.01, (N, 2))
    pos[:, 1] = np.maximum(pos[:, 1], r)
    return pos


def _angles(n, peaks, rng, bin_deg=1.0, sigma=2.0, background=0.3):
    a = [rng.uniform(0, 360, int(background * n))]
    for c in (0, 60, 120, 180, 240, 300):
        k = int((1 - background) * n * peaks.get(c, 0.0))
        a.append((c + rng.normal(0, sigma, k)) % 360)
    return np.histogram(np.concatenate(a), np.arange(0, 360 + bin_deg, bin_deg))[0].astype(np.int64)


def fake_run(N=300, Lx=20.0, R=1.0, seed=1, n_aval=3000, displacements=True, angles=True,
             outflow=True, stage="done", path="fake.h5"):
    rng = np.random.default_rng(seed)
    r = R0
    cfg = {"seed": seed, "bin": {"Lx": Lx, "Ly": 200.0}, "grains": {"N": N, "radius": r},
           "hole": {"R": R, "edge": "corner"},
           "dynamics": {"delta": 0.1, "epsilon": 1e-6, "schedule": "active", "max_steps": 10 ** 6},
           "protocol": {"burnin_avalanches": 5 * N, "burnin_outflow": 0, "avalanches": n_aval},
           "measure": {"contact_angles": angles, "displacements": displacements, "angle_bin_deg": 1.0,
                       "snapshot_every": 1000}}
    pos = _hex_pile(N, Lx, r, rng)
    moved = np.abs(pos[:, 0] - Lx / 2) < 0.25 * Lx + pos[:, 1] * 0.5
    if outflow and R > r:
        # geometric-ish outflow whose mean grows with R
        q = min(0.95, 0.25 * R)
        rho = rng.geometric(1 - q, n_aval)
    else:
        rho = np.ones(n_aval, dtype=np.int64)
    obs = {"rho": rho.astype(np.int64), "duration": rng.integers(0, 50, n_aval),
           "moves": rng.integers(0, 500, n_aval), "moved_grains": rng.integers(0, 100, n_aval),
           "foot": rng.integers(0, 2, n_aval), "truncated": np.zeros(n_aval, np.int64)}
    hist = {}
    if displacements:
        edges = 10.0 ** (-15 + np.arange(181) / 10)
        # P(ds) ~ ds^-(0.97 - 1.2 L^-1/2) between 1e-6 and 1, plus rounding noise at 1e-15
        tau = 0.97 - 1.2 * Lx ** -0.5
        u = rng.random(200_000)
        a, b = 1e-6, 1.0
        s = (a ** (1 - tau) + u * (b ** (1 - tau) - a ** (1 - tau))) ** (1 / (1 - tau))
        hs = np.histogram(s, edges)[0]
        hs[0] += 50
        hx = np.histogram(s * rng.random(s.size), edges)[0]
        hy = np.histogram(s * rng.random(s.size), edges)[0]
        hist.update(disp_edges=edges, disp_s=hs.astype(np.int64), disp_x=hx.astype(np.int64),
                    disp_y=hy.astype(np.int64), disp_zero=np.array([1000, 5000, 2000], np.int64))
    if angles:
        hist["angles_initial"] = _angles(20_000, {60: .22, 120: .22, 240: .22, 300: .22, 0: .06, 180: .06},
                                         rng, sigma=0.3)
        hist["angles"] = _angles(200_000, {60: .1, 120: .1, 240: .1, 300: .1, 0: .05, 180: .05}, rng,
                                 sigma=4.0, background=0.5)
        hist["angles_samples"] = np.int64(30)
    return SimpleNamespace(path=Path(path), config=cfg, config_toml="", stage=stage,
                           counters={"avalanches": n_aval}, positions=pos, moved_since=moved,
                           snapshots=pos[None], snapshot_steps=np.array([n_aval]),
                           observables=obs, burnin={k: v[:10] for k, v in obs.items()},
                           histograms=hist)


def _nonempty(paths, exts=("png", "pdf")):
    for p in paths:
        assert p.exists() and p.stat().st_size > 1000, p
    return {p.suffix[1:] for p in paths} >= set(exts)


def _png_ok(p):
    with open(p, "rb") as fh:
        return fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_fig_snapshot(tmp_path):
    run = fake_run(N=400, Lx=20)
    out = gp.fig_snapshot(run, tmp_path, name="snap")
    assert sorted(p.name for p in out) == ["snap.pdf", "snap.png"]
    assert _nonempty(out) and _png_ok(tmp_path / "snap.png")


def test_fig_snapshot_before_measurement_does_not_shade(tmp_path):
    run = fake_run(N=100, Lx=20, stage="burnin", n_aval=0)
    assert gp.fig_snapshot(run, tmp_path, name="s")


def test_fig_angles_and_summary(tmp_path):
    g = gp.group_runs([fake_run()])[0]
    out = gp.fig_angles(g, tmp_path)
    assert _nonempty(out)
    s = summarize([g], ["angles"])["angles"][g.tag]
    assert set(s) == {"1deg", "5deg"}
    init = {pk["nominal_deg"]: pk for pk in s["1deg"]["initial"]["peaks"]}
    steady = {pk["nominal_deg"]: pk for pk in s["1deg"]["steady"]["peaks"]}
    # synthetic truth: sharp initial peaks at 60.., broad low steady ones
    assert init[60]["height"] > 3 * steady[60]["height"]
    assert init[60]["fwhm_deg"] < steady[60]["fwhm_deg"]
    assert s["5deg"]["bin_start_deg"] == -2.5   # 5 centred 1-degree bins: [-2.5, 2.5)
    assert 0 < s["1deg"]["l1_initial_vs_steady"] <= 2


def test_fig_angles_skipped_without_data(tmp_path):
    g = gp.group_runs([fake_run(angles=False)])[0]
    assert gp.fig_angles(g, tmp_path) == []


def test_fig_displacements_family_and_extrapolation(tmp_path):
    runs = [fake_run(N=N, Lx=L, R=0.7, outflow=False, angles=False)
            for N, L in ((300, 20), (625, 40), (2500, 80), (10000, 160))]
    groups = gp.group_runs(runs)
    out = gp.fig_displacements(groups, tmp_path)
    names = {p.name for p in out}
    assert {"fig3_displacements_R0.7.png", "fig3_displacements_R0.7.pdf",
            "fig3_components_R0.7.png"} <= names
    assert _nonempty(out)
    d = summarize(groups, ["displacements"])["displacements"]
    for (N, L) in ((300, 20), (625, 40), (2500, 80), (10000, 160)):
        e = d[f"N{N}_Lx{L:g}_R0.7"]
        true = -(0.97 - 1.2 * L ** -0.5)
        assert abs(e["slope"] - true) < 0.03
        assert e["below_floor"] == 50 and e["zeros"] == 1000
    ext = d["extrapolation"]
    assert abs(ext["value"] - 0.97) < max(3 * ext["value_err"], 0.03)


def test_fig_displacements_skipped_without_histograms(tmp_path):
    assert gp.fig_displacements(gp.group_runs([fake_run(displacements=False)]), tmp_path) == []


def test_fig_outflow_and_laws(tmp_path):
    runs = [fake_run(N=1000, Lx=50, R=R, seed=s, n_aval=2000, displacements=False, angles=False)
            for R in (0.75, 1.0, 1.25, 1.5, 2.0) for s in (1, 2)]
    groups = gp.group_runs(runs)
    assert len(groups) == 5 and all(len(g.runs) == 2 for g in groups)
    out = gp.fig_outflow(groups, tmp_path)
    assert {p.name for p in out} == {"fig4_outflow_N1000_Lx50.png", "fig4_outflow_N1000_Lx50.pdf"}
    summary = summarize(groups, ["outflow", "laws"])
    o = summary["outflow"]
    assert o["N1000_Lx50_R2"]["avalanches"] == 4000
    # synthetic geometric tails: the test must not favour the power law
    assert all(v["tail"]["verdict"] != "power law favoured" for v in o.values() if "tail" in v)
    out2 = gp.fig_laws(groups, tmp_path)
    assert {p.name for p in out2} == {"laws_outflow_N1000_Lx50.png", "laws_outflow_N1000_Lx50.pdf"}
    law = summary["laws"]["N1000_Lx50"]
    q = np.minimum(0.95, 0.25 * np.array([0.75, 1.0, 1.25, 1.5, 2.0]))
    true_mean = 1 / (1 - q)
    assert np.all(np.array(law["ci_lo"]) < true_mean * 1.05)
    assert np.all(np.array(law["ci_hi"]) > true_mean * 0.95)
    assert np.all(np.diff(law["P1"]) < 0)
    assert "exp_fit" in law and "sigma_fit" in law


def test_outflow_skipped_when_nothing_flows(tmp_path):
    g = gp.group_runs([fake_run(R=0.7, outflow=False)])
    assert gp.fig_outflow(g, tmp_path) == [] and gp.fig_laws(g, tmp_path) == []


def test_plot_paths_on_sweep_folder(tmp_path):
    sweep = tmp_path / "sweep"
    fakes = {}
    for R in (0.75, 1.25, 2.0):
        for s in (3, 4):
            p = sweep / f"R={R:g}" / f"seed={s}.h5"
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(b"")
            fakes[p.resolve()] = fake_run(N=500, Lx=25, R=R, seed=s, n_aval=800, displacements=False,
                                          path=str(p))
    (sweep / "R=0.75" / "seed=3.h5.lock").write_text("")   # not a run file

    def loader(path):
        return fakes[Path(path).resolve()]

    figdir = tmp_path / "figs"
    out = gp.plot_paths([sweep], figdir, loader=loader)
    names = {p.name for p in out}
    for stem in ("fig4_outflow_N500_Lx25", "laws_outflow_N500_Lx25", "fig1_snapshot_N500_Lx25_R1.25",
                 "fig2_angles_N500_Lx25_R2"):
        assert f"{stem}.png" in names and f"{stem}.pdf" in names
    assert not any(n.startswith("fig3_") for n in names)     # no displacement data
    summ = json.loads((figdir / "summary.json").read_text())
    assert summ["groups"]["N500_Lx25_R1.25"]["avalanches"] == 1600     # seeds combined
    assert all(p.exists() for p in out)


def test_plot_paths_skips_damaged_file_in_folder(tmp_path):
    d = tmp_path / "runs"
    d.mkdir()
    (d / "a.h5").write_bytes(b"")
    (d / "b.h5").write_bytes(b"")
    good = fake_run(displacements=False, angles=False)

    def loader(path):
        if Path(path).name == "b.h5":
            raise OSError("truncated")
        return good

    with pytest.warns(UserWarning, match="skipping"):
        out = gp.plot_paths([d], tmp_path / "f", loader=loader)
    assert any(p.name.startswith("fig1_snapshot") for p in out)
    with pytest.raises(OSError):
        gp.plot_paths([d / "b.h5"], tmp_path / "f", loader=loader)


def test_plot_drawing_modules_are_the_only_matplotlib_users():
    """Only the drawing modules of granclog.plot import matplotlib: not its
    registry (__init__), not its driver, nothing outside it."""
    import granclog
    root = Path(granclog.__file__).parent
    pat = re.compile(r"^\s*(import matplotlib|from matplotlib)", re.M)
    users = sorted(str(p.relative_to(root)) for p in root.rglob("*.py") if pat.search(p.read_text()))
    assert users and all(u.startswith("plot/") for u in users), users
    assert "plot/__init__.py" not in users and "plot/driver.py" not in users
    modules = {f"plot/{s.module}.py" for s in gp.REGISTRY.values()} | {
        "plot/tradeoff.py", "plot/_style.py", "plot/movie.py", "plot/replay_step.py"}   # outside the registry
    assert set(users) <= modules


def test_plot_paths_on_real_sweep_folder(tmp_path):
    """End to end with the real engine and store: a tiny two-R, two-seed sweep."""
    pytest.importorskip("granclog.runner.experiment")
    from granclog.config import parse_config
    from granclog.runner.experiment import run_experiment
    from granclog.store import load_run
    from tests.conftest import SMALL_TOML

    sweep = tmp_path / "sweep"
    for R in (0.75, 1.25):
        for s in (1, 2):
            cfg = parse_config(SMALL_TOML, [f"hole.R={R}", f"seed={s}", "protocol.avalanches=25"])
            p = sweep / f"R={R:g}" / f"seed={s}.h5"
            p.parent.mkdir(parents=True, exist_ok=True)
            run_experiment(cfg, p)
    figdir = tmp_path / "figs"
    out = gp.plot_paths([sweep], figdir)
    names = {p.name for p in out}
    for stem in ("fig1_snapshot_N150_Lx20_R0.75", "fig2_angles_N150_Lx20_R1.25",
                 "fig3_displacements_N150_Lx20_R0.75", "fig3_displacements_N150_Lx20_R1.25",
                 "fig4_outflow_N150_Lx20"):
        assert f"{stem}.png" in names and f"{stem}.pdf" in names, stem
    assert _nonempty([p for p in out if p.suffix in (".png", ".pdf")])
    summ = json.loads((figdir / "summary.json").read_text())
    assert summ["groups"]["N150_Lx20_R1.25"]["avalanches"] == 50
    rho = np.concatenate([load_run(sweep / "R=1.25" / f"seed={s}.h5").observables["rho"] for s in (1, 2)])
    assert summ["outflow"]["N150_Lx20_R1.25"]["mean"] == pytest.approx(rho.mean())


def test_fig_arches(tmp_path):
    runs = []
    for R in (0.75, 1.25, 2.0):
        run = fake_run(N=200, Lx=20, R=R, n_aval=500, displacements=False, angles=False)
        rng = np.random.default_rng(int(R * 100))
        size = 2 + rng.poisson(R * 2, 500)
        run.observables["arch_size"] = size
        run.observables["arch_span"] = size * 1.2 + rng.normal(0, 0.1, 500)
        runs.append(run)
    groups = gp.group_runs(runs)
    out = gp.fig_arches(groups, tmp_path)
    summary = summarize(groups, ["arches"])
    assert _nonempty(out)
    assert {p.name for p in out} == {"arches_stats_N200_Lx20.png", "arches_stats_N200_Lx20.pdf"}
    m = [summary["arches"][f"N200_Lx20_R{R:g}"]["mean_grains"] for R in (0.75, 1.25, 2.0)]
    assert m[0] < m[1] < m[2]
    assert gp.fig_arches(gp.group_runs([fake_run()]), tmp_path) == []


def test_truncated_avalanches_left_out_of_rho():
    run = fake_run(R=1.5, n_aval=100, displacements=False, angles=False)
    run.observables["truncated"] = np.zeros(100, np.int64)
    run.observables["truncated"][:10] = 1
    run.observables["rho"][:10] = 10 ** 6
    g = gp.group_runs([run])[0]
    assert len(g.rho()) == 90 and g.rho().max() < 10 ** 6 and g.n_truncated == 10


# ---------------------------------------------------------------- naming scheme

_SCHEME = re.compile(r"(fig1|fig2|fig3|fig4|laws|arches)_([a-z]+)((?:_N\d+)?(?:_Lx[0-9.e+-]+)?(?:_R[0-9.e+-]+)?)"
                     r"((?:_[A-Za-z][A-Za-z_]*=[0-9a-z.+-]+)*)\.(png|pdf)")


def _families_sweep(tmp_path):
    """Two families (N = 500, Lx = 25 and N = 800, Lx = 40), two R each, arches,
    angles in the first, displacements in one run: every kind of figure."""
    sweep = tmp_path / "sweep"
    fakes = {}
    for N, Lx in ((500, 25.0), (800, 40.0)):
        for R in (1.25, 2.0):
            for s in (1,):
                p = sweep / f"N={N}" / f"R={R:g}" / f"seed={s}.h5"
                p.parent.mkdir(parents=True, exist_ok=True)
                p.write_bytes(b"")
                run = fake_run(N=N, Lx=Lx, R=R, seed=s, n_aval=600, path=str(p),
                               displacements=(N, R) == (500, 2.0), angles=N == 500)
                rng = np.random.default_rng(s)
                run.observables["arch_size"] = 2 + rng.poisson(2 * R, 600)
                run.observables["arch_span"] = 2 * R + rng.random(600)
                fakes[p.resolve()] = run
    return sweep, (lambda path: fakes[Path(path).resolve()])


def test_every_figure_follows_one_naming_scheme(tmp_path):
    """<figure>_<what>[_N<N>][_Lx<Lx>][_R<R>].png|pdf: the figure is the --only name,
    then the parameters with one value over what the figure shows, always in that
    order, and the same file name whether or not other data share the folder."""
    sweep, loader = _families_sweep(tmp_path)
    out = gp.plot_paths([sweep], tmp_path / "figs", loader=loader)
    figs = [p for p in out if p.name != "summary.json"]
    assert figs and all(_SCHEME.fullmatch(p.name) for p in figs), [p.name for p in figs]
    kinds = {_SCHEME.fullmatch(p.name).group(1) for p in figs}
    assert kinds == set(gp.FIGURES)
    for p in figs:
        m = _SCHEME.fullmatch(p.name)
        assert m.group(1) + "_" + m.group(2) in gp.FIGURE_FILES[m.group(1)]
    names = {p.stem for p in figs}
    assert {"fig1_snapshot_N500_Lx25_R1.25", "fig1_snapshot_N800_Lx40_R2", "fig2_angles_N500_Lx25_R2",
            "fig3_displacements_N500_Lx25_R2", "fig3_components_N500_Lx25_R2",
            "fig4_outflow_N500_Lx25", "fig4_outflow_N800_Lx40",
            "laws_outflow_N500_Lx25", "laws_outflow_N800_Lx40",
            "arches_stats_N500_Lx25", "arches_stats_N800_Lx40"} <= names      # an R family each
    assert not any("=" in n for n in names)      # N, Lx and R tell every figure apart
    # the same figure of one family alone: the same name
    alone = gp.plot_paths([sweep / "N=500"], tmp_path / "alone", loader=loader, only=["fig4", "laws"])
    assert {p.name for p in alone} == {"fig4_outflow_N500_Lx25.png", "fig4_outflow_N500_Lx25.pdf",
                                       "laws_outflow_N500_Lx25.png", "laws_outflow_N500_Lx25.pdf",
                                       "summary.json"}
    # and every file written is one that a later plot into the folder replaces
    assert gp.owned_files(tmp_path / "figs") == sorted(out)
