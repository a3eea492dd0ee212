"""The trade-off study (granclog tradeoff, granclog.runner.tradeoff) on a small scene,
and its statistics, selection and timing on made-up numbers."""
import contextlib
import dataclasses
import csv
import io
import math
import shutil

import numpy as np
import pytest
from scipy.stats import t as student_t

from granclog.analysis.groups import RunGroup
from granclog.config import parse_config, tomllib
from granclog.errors import ConfigError
from granclog.runner import tradeoff as tr
from granclog.runner.experiment import run_experiment
from granclog.runner.resume import is_complete
from granclog.runner.sweep_plan import derive_seed
from granclog.store import load_run
from tests.conftest import SMALL_TOML, assert_same_run

A = 12                       # measured avalanches per run
STUDY = dict(deltas=[0.2, 0.1], epsilons=[1e-6], seeds=2, cost_avalanches=3, cost_rounds=2, workers=1,
             quiet=True)
COST_COLUMNS = {"cost_ratio", "cost_ratio_lo", "cost_ratio_hi", "cpu_ms_per_aval", "segment_moves_per_aval"}


def _cfg():
    return parse_config(SMALL_TOML, [f"protocol.avalanches={A}"])


def _step_axes(deltas, epsilons, etas=None):
    items = [("dynamics.delta", deltas, "--delta"), ("dynamics.epsilon", epsilons, "--epsilon")]
    return tr.axes_of(items + ([("dynamics.eta", etas, "--eta")] if etas is not None else []))


def _settings(cfg, deltas, epsilons, etas=None):
    return tr.settings_of(cfg, _step_axes(deltas, epsilons, etas))


def _study(outdir, **kw):
    table = io.StringIO()
    res = tr.run_tradeoff(_cfg(), outdir, **{**STUDY, **kw}, out=table)
    return res, table.getvalue()


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """A study run uninterrupted, through the command line."""
    from granclog.cli import run_cli

    root = tmp_path_factory.mktemp("tradeoff")
    cfg = root / "small.toml"
    cfg.write_text(SMALL_TOML)
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = run_cli([str(a) for a in ["tradeoff", cfg, "--delta", "0.2,0.1", "--epsilon", "1e-6",
                                         "--seeds", 2, "--avalanches", A, "--cost-avalanches", 3,
                                         "--cost-rounds", 2, "--workers", 1, "--tolerance", "rho=0.5,p1=0.3",
                                         "-o", root / "study", "-q"]])
    assert code == 0, out.getvalue()
    return root / "study", out.getvalue()


def test_study_writes_one_run_file_per_setting_and_seed(whole):
    outdir, text = whole
    cfg = _cfg()
    plan = tr.plan_study(cfg, _settings(cfg, [0.2, 0.1], [1e-6]), 2, outdir)
    assert [r.path.relative_to(outdir).as_posix() for r in plan] == [
        "delta=0.2_eps=1e-06/seed=0.h5", "delta=0.2_eps=1e-06/seed=1.h5",
        "delta=0.1_eps=1e-06/seed=0.h5", "delta=0.1_eps=1e-06/seed=1.h5"]
    for r in plan:
        assert is_complete(r.path, r.cfg)            # an ordinary, finished run file
        d = load_run(r.path, arrays=False)
        assert d.config["dynamics"]["delta"] == float(r.setting.split("_")[0][6:])
        assert d.config["seed"] == derive_seed(7, r.index)      # the same seeds in every setting
        assert d.burnin["rho"].size >= 1 + 5                     # the opening flow and the full burn-in
    stored = tomllib.loads((outdir / tr.STUDY_FILE).read_text())
    assert stored["seeds"] == 2 and stored["reference"] == "delta=0.1_eps=1e-06"
    assert [s["label"] for s in stored["settings"]] == ["delta=0.2_eps=1e-06", "delta=0.1_eps=1e-06"]
    assert stored["config"]["grains"]["N"] == 150
    with open(outdir / tr.CSV_FILE, newline="") as fh:
        rows = list(csv.DictReader(fh))
    obs = tr.observables_of(cfg)
    assert list(rows[0]) == tr.columns(obs) and len(rows) == 2
    assert {o.name for o in obs} == {o.name for o in tr.OBSERVABLES}   # SMALL measures everything
    for f in ("tradeoff.png", "tradeoff.pdf"):
        assert (outdir / f).stat().st_size > 10_000
    assert "deviation from the limit" in text and "within tolerance rho=0.5, p1=0.3:" in text
    assert text.count("delta=0.2_eps=1e-06") >= 2


def test_killed_study_resumes_and_gives_the_same_table(whole, tmp_path):
    outdir, text = whole
    part = tmp_path / "part"
    cfg = _cfg()
    plan = tr.plan_study(cfg, _settings(cfg, [0.2, 0.1], [1e-6]), 2, part)
    # "killed": one run stopped in its measurement, one finished, two never started
    assert run_experiment(plan[0].cfg, plan[0].path, stop_after=8).status == "stopped"
    assert load_run(plan[0].path, arrays=False).stage == "measure"
    run_experiment(plan[3].cfg, plan[3].path)
    shutil.copy(outdir / tr.COST_FILE, part / tr.COST_FILE)   # the timing of the first study
    res, table = _study(part, tolerance="rho=0.5,p1=0.3")
    assert [r.status for r in res.records] == ["resumed", "done", "done", "skipped"]
    assert res.records[0].from_measured > 0
    for r in plan:
        assert_same_run(load_run(r.path), load_run(outdir / r.path.relative_to(part)))
    # the very same tables, but for the wall seconds per seed, which the resumed runs spent otherwise
    tail = text[text.index("deviation from the limit"):text.index(str(outdir / tr.CSV_FILE))]
    assert tail in table
    with open(outdir / tr.CSV_FILE, newline="") as fh:
        first = list(csv.DictReader(fh))
    cols = [c for c in first[0] if not c.startswith("wall_s_per_seed") and c != "within"]
    assert [[str(r.columns()[c]) for c in cols] for r in res.rows] == [[r[c] for c in cols] for r in first]
    # a rerun checks the files, touches none, reuses the timing and prints it again
    before = {r.path: r.path.stat().st_mtime_ns for r in plan}
    again, table2 = _study(part, tolerance="rho=0.5,p1=0.3")
    assert [r.status for r in again.records] == ["skipped"] * 4
    assert {r.path: r.path.stat().st_mtime_ns for r in plan} == before
    assert tail in table2
    assert again.rows == res.rows


def test_intervals_come_from_the_seeds(whole):
    outdir, _ = whole
    res, _ = _study(outdir)
    for row in res.rows:
        per = [RunGroup([load_run(outdir / row.label / f"seed={k}.h5", arrays=False)], ()).rho()
               for k in range(2)]
        means = [float(np.mean(x)) for x in per]
        m, h = np.mean(means), math.tan(0.475 * math.pi) * np.std(means, ddof=1) / math.sqrt(2)  # t(0.975, 1)
        rho = row.observables["rho"]
        assert (rho.mean, rho.lo, rho.hi) == pytest.approx((m, m - h, m + h), rel=1e-9)
        assert row.seeds == 2 and row.avalanches == A
    ref = next(r for r in res.rows if r.reference)
    assert ref.label == "delta=0.1_eps=1e-06" and ref.cost_ratio == 1.0
    assert all((e.dev, e.dev_lo, e.dev_hi) == (0, 0, 0) for e in ref.observables.values() if math.isfinite(e.mean))
    coarse = next(r for r in res.rows if not r.reference)
    assert 0 < coarse.cost_ratio_lo <= coarse.cost_ratio <= coarse.cost_ratio_hi


def test_seed_interval_and_paired_deviation_by_hand():
    v = [1.0, 2.0, 4.0, 3.5]
    m, lo, hi = tr.seed_interval(v)
    h = student_t.ppf(0.975, 3) * np.std(v, ddof=1) / 2
    assert (m, lo, hi) == pytest.approx((2.625, 2.625 - h, 2.625 + h), rel=1e-12)
    assert tr.seed_interval([1.0, float("nan")])[0] == 1.0 and math.isnan(tr.seed_interval([1.0])[1])
    obs = [o for o in tr.OBSERVABLES if o.name in ("rho", "p1")]
    mine = {"rho": {0: 2.2, 1: 2.4, 2: 2.0}, "p1": {0: 0.5, 1: 0.45, 2: 0.52}}
    ref = {"rho": {0: 2.0, 1: 2.0, 2: 2.0, 3: 9.0}, "p1": {0: 0.55, 1: 0.5, 2: 0.5, 3: 0.0}}
    row = tr.setting_row(mine, ref, obs)
    rho = row["rho"]
    d = np.array([0.2, 0.4, 0.0])                    # paired: seed 3 has no partner
    hd = student_t.ppf(0.975, 2) * d.std(ddof=1) / math.sqrt(3)
    scale = np.mean([2.0, 2.0, 2.0, 9.0])            # relative to the reference's mean
    assert (rho.dev, rho.dev_lo, rho.dev_hi) == pytest.approx(
        ((d.mean()) / scale, (d.mean() - hd) / scale, (d.mean() + hd) / scale), rel=1e-12)
    dp = np.array([-0.05, -0.05, 0.02])              # p1: absolute
    assert row["p1"].dev == pytest.approx(dp.mean(), rel=1e-12)
    assert rho.mean == pytest.approx(2.2)


def _row(label, cost, reference=False, cost_range=None, observables=None, **devs):
    """A row of these costs and deviations (every observable 1.0), the rest placeholders."""
    lo, hi = cost_range or (cost, cost)
    if observables is None:
        observables = {o.name: _estimate(*devs.get(o.name, (0.0, 0.0))) for o in tr.OBSERVABLES}
    nan = float("nan")
    return tr.TradeoffRow(
        label=label, axis_values={}, delta=0.1, epsilon=1e-6, eta=0.0, eta_used=0.0, reference=reference,
        deviation="ref" if reference else "paired", seeds=2, avalanches=A, truncated=0, cost_unit="the unit",
        cost_ratio=cost, cost_ratio_lo=lo, cost_ratio_hi=hi, cpu_ms_per_aval=nan, segment_moves_per_aval=nan,
        wall_s_per_seed=nan, wall_s_per_seed_lo=nan, wall_s_per_seed_hi=nan, burnin_avalanches_per_seed=nan,
        work={}, observables=observables, series="", point="", order=0, point_name="delta")


def _estimate(dev_lo, dev_hi):
    return tr.Estimate(1.0, 1.0, 1.0, (dev_lo + dev_hi) / 2, dev_lo, dev_hi)


def _with_dev(row, name, lo, hi):
    """``row`` with the deviation interval [lo, hi] of ``name``."""
    e = dataclasses.replace(row.observables[name], dev_lo=lo, dev_hi=hi)
    return dataclasses.replace(row, observables={**row.observables, name: e})


def test_tolerance_picks_the_cheapest_within_or_none():
    rows = [_row("fine", 1.0, True),
            _row("mid", 0.5, rho=(-0.01, 0.015), p1=(-0.004, 0.008)),
            _row("coarse", 0.2, rho=(0.01, 0.05), p1=(-0.002, 0.002)),
            _row("noisy", 0.3, rho=(-0.019, 0.019), p1=(-0.02, 0.02))]
    tol = tr.parse_tolerance("rho=0.02, p1=0.01", tr.OBSERVABLES)
    assert tol == {"rho": 0.02, "p1": 0.01}
    assert [tr.within(r, tol) for r in rows] == [True, True, False, False]
    assert tr.cheapest(rows, tol).label == "mid"
    assert tr.cheapest(rows, {"p1": 0.03}).label == "coarse"
    assert tr.cheapest(rows, {"rho": 0.005}).label == "fine"
    assert "the reference itself" in tr.choice_line(rows, {"rho": 0.005})
    rows[0] = _with_dev(rows[0], "rho", float("nan"), float("nan"))  # one seed: not even the reference is within
    assert tr.cheapest(rows, {"rho": 0.005}) is None
    assert "none" in tr.choice_line(rows, {"rho": 0.005})
    rows[0] = _with_dev(rows[0], "rho", 0.0, 0.0)
    rows[1] = _with_dev(rows[1], "rho", rows[1].observables["rho"].dev_lo, float("nan"))  # not measured: not within
    assert tr.cheapest(rows, tol).label == "fine"
    no_angles = tr.observables_of(parse_config(SMALL_TOML, ["measure.contact_angles=false"]))
    for text, what in (("rho", "NAME=VALUE"), ("rhoo=0.1", "unknown"), ("rho=-1", "positive"),
                       ("rho=x", "positive"), ("peak60=0.1", "measure.contact_angles")):
        with pytest.raises(ConfigError) as e:
            tr.parse_tolerance(text, no_angles)
        assert e.value.key == "--tolerance" and what in e.value.message
    # a hole no grain passes (Fig. 3's R < r): every avalanche has rho = 1, so no outflow observables
    closed = parse_config(SMALL_TOML, ["hole.R=0.7"])
    names = [o.name for o in tr.observables_of(closed)]
    assert not set(names) & {"rho", "p1", "alpha"} and "slope" in names and "cutoff" in names
    with pytest.raises(ConfigError, match="hole.R < grains.radius"):
        tr.parse_tolerance("p1=0.01", tr.observables_of(closed))
    # the same hole in the line edge model lets grains pass (only R = 0 blocks it there)
    line = parse_config(SMALL_TOML, ["hole.R=0.7", "hole.edge=line"])
    assert "rho" in [o.name for o in tr.observables_of(line)]


def test_cost_ratio_is_timed_alternating_with_a_fake_timer():
    cost = {"a": 2.0, "b": 1.0, "c": 4.0}               # seconds per avalanche on an idle machine
    clock, calls, rounds = [0.0], [], []

    def prepare(label, i):
        rounds.append(i)

        def go():
            rnd = len(calls) // 3
            calls.append(label)
            clock[0] += 10 * cost[label] * (1 + 0.5 * rnd)    # the machine slows down round by round
            moves = 100 if i % 2 == 0 else 200                # round i starts from pile i mod 2
            return 10, moves, {"visits": {"rest": 3, "fall": 1}, "moves_by_length": [0, 0, 1, 0, 0]}
        return go

    c = tr.alternate(prepare, ["a", "b", "c"], "b", 4, timer=lambda: clock[0])
    assert calls == ["a", "b", "c", "c", "b", "a", "a", "b", "c", "c", "b", "a"]
    assert c.ratio("b") == (1.0, 1.0, 1.0)
    med, lo, hi = c.ratio("c")
    assert med == pytest.approx(4.0) and lo <= med <= hi
    assert c.ratio("a")[0] == pytest.approx(2.0)       # the drift cancels within a round
    assert rounds == [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3]
    assert c.moves == {"a": 15.0, "b": 15.0, "c": 15.0}      # over all rounds, so over the piles
    assert c.ms_per_avalanche("b") == pytest.approx(1e3 * np.median([1.0, 1.5, 2.0, 2.5]))
    with pytest.raises(ValueError):
        tr.alternate(prepare, ["a"], "b", 1)
    assert c.work["a"] == {"visits": {"rest": 12, "fall": 4}, "moves_by_length": [0, 0, 4, 0, 0]}


def test_work_fractions_of_a_tally():
    from granclog.runner.tradeoff.report import work_columns, work_fractions

    w = work_fractions({"visits": {"rest": 6, "blocked": 2, "fall": 1, "roll": 1, "leave": 0},
                        "moves_by_length": [1, 0, 2, 1, 4]})
    assert list(w) == work_columns()
    assert (w["visit_rest"], w["visit_blocked"], w["visit_fall"], w["visit_leave"]) == (0.6, 0.2, 0.1, 0.0)
    assert [w[c] for c in work_columns()[5:]] == [1 / 8, 1 / 8, 3 / 8, 4 / 8]
    assert all(math.isnan(v) for v in work_fractions({}).values())


def test_settings_labels_reference_and_checks():
    cfg = _cfg()
    s = _settings(cfg, [0.1, 0.05], [1e-6, 1e-8], [0.0, 1e-9])
    assert len(s) == 8
    assert s[0].label == "delta=0.1_eps=1e-06" and s[1].label == "delta=0.1_eps=1e-06_eta=1e-09"
    assert tr.reference_of(s).values == (("dynamics.delta", 0.05), ("dynamics.epsilon", 1e-8),
                                         ("dynamics.eta", 0.0))        # eta used 1e-11 < 1e-9
    assert tr.default_of(cfg, _step_axes([0.2], [1e-6])).label == "delta=0.1_eps=1e-06"
    for args, key in ((([0.1], [1e-6], [1e-5]), "dynamics.eta"),          # eta above epsilon
                      (([0.1, 0.05, 0.1], [1e-6]), "dynamics.delta")):     # a value given twice
        with pytest.raises(ConfigError) as e:
            _settings(cfg, *args)
        assert e.value.key == key
    with pytest.raises(ConfigError) as e:
        tr.plan_study(parse_config(SMALL_TOML, ["hole.R=[1.0, 1.5]"]),
                      _settings(parse_config(SMALL_TOML, ["hole.R=[1.0, 1.5]"]), [0.1], [1e-6]), 2, "x")
    assert e.value.key == "hole.R"


def test_a_folder_of_another_study_is_refused(whole, tmp_path):
    outdir, _ = whole
    tr.check_study_file(parse_config(SMALL_TOML, ["protocol.avalanches=99", "dynamics.delta=0.3"]), outdir)
    with pytest.raises(ConfigError) as e:
        tr.check_study_file(parse_config(SMALL_TOML, ["grains.N=151"]), outdir)
    assert e.value.key == "grains.N" and tr.STUDY_FILE in e.value.message


def test_cli_refuses_bad_settings_before_writing(tmp_path, run_cli, small_config):
    for args, key in ((["--epsilon", "1e-6", "--eta", "2e-6"], "dynamics.eta"),
                      (["--epsilon", "1e-6", "--eta", "-1"], "dynamics.eta"),
                      (["--epsilon", "1e-6", "--tolerance", "bogus=1"], "--tolerance")):
        code, _, err = run_cli(["tradeoff", small_config, "--delta", "0.1", *args, "-o", tmp_path / "s"])
        assert code == 2 and key in err and "Traceback" not in err
        assert not (tmp_path / "s").exists()


def test_small_quantities_print_in_powers_of_ten():
    from granclog.runner.tradeoff.report import plus_minus

    assert plus_minus(2.1, 2.0, 2.2) == "2.10±0.10"
    assert plus_minus(4.83e-8, 4.5e-8, 5.1e-8) == "4.83e-08±3.0e-09"
    assert plus_minus(1e-3, 0.9e-3, 1.1e-3, 100.0, True, "%") == "+0.100±0.010%"


# ------------------------------------------------------------------ axes of any config key

SCENE = ["--axis", "grains.N=60,100", "--axis", "bin.Lx=8,12", "--tie", "grains.N,bin.Lx"]


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A study of a scene axis (N and Lx tied), through the command line."""
    from granclog.cli import run_cli

    root = tmp_path_factory.mktemp("scene")
    cfg = root / "small.toml"
    cfg.write_text(SMALL_TOML)
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = run_cli([str(a) for a in ["tradeoff", cfg, *SCENE, "--seeds", 2, "--avalanches", A,
                                         "--cost-avalanches", 5, "--cost-rounds", 1, "--workers", 1,
                                         "-o", root / "study", "-q"]])
    assert code == 0, out.getvalue()
    return root / "study", out.getvalue()


def test_a_scene_axis_runs_its_own_piles_with_unpaired_deviations(scene):
    from scipy.stats import ttest_ind

    outdir, text = scene
    labels = ["N=60_Lx=8.0", "N=100_Lx=12.0"]
    for lab, (n, lx) in zip(labels, [(60, 8.0), (100, 12.0)]):
        for k in range(2):
            d = load_run(outdir / lab / f"seed={k}.h5", arrays=False)
            assert (d.config["grains"]["N"], d.config["bin"]["Lx"], d.config["bin"]["Ly"]) == (n, lx, 40.0)
            assert d.config["seed"] == derive_seed(7, k) and d.stage == "done"
    stored = tomllib.loads((outdir / tr.STUDY_FILE).read_text())
    assert stored["reference"] == "N=100_Lx=12.0"          # the last value of the (tied) axis
    assert stored["axes"] == [{"keys": ["grains.N", "bin.Lx"], "values": [[60, 8.0], [100, 12.0]]}]
    cost = tomllib.loads((outdir / tr.COST_FILE).read_text())
    # each scene timed from its own final piles; the config's scene (N = 150) is not in the study,
    # so the reference is the unit of cost
    assert cost["states"] == [f"{lab}/seed=0.h5" for lab in labels] and cost["default"] == "N=100_Lx=12.0"
    with open(outdir / tr.CSV_FILE, newline="") as fh:
        rows = {r["label"]: r for r in csv.DictReader(fh)}
    assert list(rows) == labels
    assert rows["N=60_Lx=8.0"]["grains.N"] == "60" and rows["N=60_Lx=8.0"]["bin.Lx"] == "8.0"
    assert rows["N=60_Lx=8.0"]["deviation"] == "unpaired" and rows["N=100_Lx=12.0"]["deviation"] == "ref"
    assert float(rows["N=100_Lx=12.0"]["cost_ratio"]) == 1.0
    # the deviation is Welch's interval between the independent seeds of the two scenes
    per = {lab: [float(np.mean(RunGroup([load_run(outdir / lab / f"seed={k}.h5", arrays=False)], ()).rho()))
                 for k in range(2)] for lab in labels}
    ci = ttest_ind(per[labels[0]], per[labels[1]], equal_var=False).confidence_interval(0.95)
    scale = np.mean(per[labels[1]])
    got = [float(rows[labels[0]][f"rho_dev{s}"]) for s in ("", "_lo", "_hi")]
    want = [(np.mean(per[labels[0]]) - scale) / scale, ci.low / scale, ci.high / scale]
    assert got == pytest.approx(want, rel=1e-9)
    # the cost per seed: the wall seconds the run files record
    walls = [load_run(outdir / labels[0] / f"seed={k}.h5", arrays=False).counters["elapsed_s"] for k in range(2)]
    assert float(rows[labels[0]]["wall_s_per_seed"]) == pytest.approx(np.mean(walls), rel=1e-9)
    assert float(rows[labels[0]]["wall_s_per_seed_hi"]) == pytest.approx(max(walls), rel=1e-9)
    assert "unpaired" in text and "wall s/seed" in text and "no CPU time per stage" in text
    assert (outdir / "tradeoff.png").stat().st_size > 10_000


def test_scene_and_step_axes_pair_only_within_a_scene():
    cfg = _cfg()
    axes = tr.axes_of([("grains.N", [60, 100], "--axis"), ("bin.Lx", [8, 12], "--axis"),
                       ("dynamics.delta", [0.2, 0.1], "--delta")], [("grains.N", "bin.Lx")])
    s = tr.settings_of(cfg, axes)
    assert [x.label for x in s] == ["N=60_Lx=8.0_delta=0.2", "N=60_Lx=8.0_delta=0.1",
                                    "N=100_Lx=12.0_delta=0.2", "N=100_Lx=12.0_delta=0.1"]
    ref = tr.reference_of(s, axes)
    assert ref.label == "N=100_Lx=12.0_delta=0.1"            # the last scene, the finest step
    assert [x.scene == ref.scene for x in s] == [False, False, True, True]
    assert tr.reference_of(s, axes, [("grains.N", "60")]).label == "N=60_Lx=8.0_delta=0.1"
    assert tr.pile_sources(s, 3, 2) == {x.scene: [f"{x.label}/seed={k}.h5" for k in (0, 1)]
                                        for x in (s[1], s[3])}   # the finest of each scene
    assert tr.default_of(cfg, axes).label == "N=150_Lx=20.0_delta=0.1"
    for given, what in (([("bin.Ly", "40")], "no axis"), ([("grains.N", "70")], "no setting")):
        with pytest.raises(ConfigError) as e:
            tr.reference_of(s, axes, given)
        assert e.value.key == "--reference" and what in e.value.message


def test_welch_interval_by_hand():
    a, b = [1.0, 2.0, 4.0], [3.0, 3.5, 5.0, 6.5]
    va, vb = np.var(a, ddof=1) / 3, np.var(b, ddof=1) / 4
    dof = (va + vb) ** 2 / (va ** 2 / 2 + vb ** 2 / 3)
    h = student_t.ppf(0.975, dof) * math.sqrt(va + vb)
    d = np.mean(a) - np.mean(b)
    assert tr.welch_interval(a, b + [float("nan")]) == pytest.approx((d, d - h, d + h), rel=1e-12)
    assert math.isnan(tr.welch_interval([1.0], b)[1]) and tr.welch_interval([2.0, 2.0], [1.0, 1.0]) == (1, 1, 1)


def test_cli_refuses_a_setting_that_cannot_hold_its_pile(tmp_path, run_cli, small_config):
    code, _, err = run_cli(["tradeoff", small_config, "--axis", "grains.N=60,2000", "--axis", "bin.Lx=8,12",
                            "--tie", "grains.N,bin.Lx", "-o", tmp_path / "s"])
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("Error: bin.Ly: 40 is too low for N = 2000 grains") and "grains.N=2000" in err
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("args,key,what", [
    (["--axis", "grains.N=60", "--axis", "grains.N=100"], "grains.N", "given twice"),
    (["--axis", "dynamics.delta=0.1", "--delta", "0.2"], "dynamics.delta", "given twice"),
    (["--axis", "grains.N=60,60"], "grains.N", "given twice"),
    (["--axis", "grains.N=60,100", "--axis", "bin.Lx=8", "--tie", "grains.N,bin.Lx"], "grains.N", "as many"),
    (["--axis", "grains.N=60,100", "--tie", "grains.N,bin.Lx"], "bin.Lx", "without values"),
    (["--axis", "grains.N=60.5"], "grains.N", "integer"),
    (["--axis", "grains.NN=60"], "grains.NN", "unknown key"),
    (["--axis", "seed=1,2"], "seed", "--seeds"),
    (["--axis", "grains.N=60,100", "--reference", "grains.N=70"], "--reference", "no setting"),
    ([], "--axis", "no settings"),
])
def test_cli_refuses_bad_axes_before_writing(tmp_path, run_cli, small_config, args, key, what):
    code, _, err = run_cli(["tradeoff", small_config, *args, "-o", tmp_path / "s"])
    assert code == 2 and err.startswith(f"Error: {key}: ") and what in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "s").exists()


def test_a_study_folder_of_the_earlier_layout_resumes(whole, tmp_path):
    """A folder as the tool wrote it before it had axes: its run files are found and
    skipped, its timing is read, and its description is rewritten with the axes."""
    from granclog.config import dump_toml

    outdir, _ = whole
    old = tmp_path / "old"
    labels = ["delta=0.2_eps=1e-06", "delta=0.1_eps=1e-06"]
    for lab in labels:
        shutil.copytree(outdir / lab, old / lab)
    cfg = _cfg()
    study = {"seeds": 2, "root_seed": 7, "reference": labels[1], "default": labels[1],
             "settings": [{"label": lab, "delta": d, "epsilon": 1e-6, "eta": 0.0, "eta_used": 1e-9}
                          for lab, d in zip(labels, (0.2, 0.1))],
             "runs": [{"setting": lab, "index": k, "seed": derive_seed(7, k), "path": f"{lab}/seed={k}.h5"}
                      for lab in labels for k in range(2)],
             "config": cfg.to_dict()}
    (old / tr.STUDY_FILE).write_text("# granclog tradeoff: one run file per (setting, seed index); rerunning "
                                     "the same command resumes it\n" + dump_toml(study))
    work = {"visits": {"rest": 3, "blocked": 0, "fall": 1, "roll": 0, "leave": 0}, "moves_by_length": [0, 0, 1, 0, 0]}
    cost = {"default": labels[1], "avalanches": 3, "rounds": 2, "states": [f"{labels[1]}/seed={k}.h5" for k in (0, 1)],
            "settings": sorted(labels), "seconds_per_avalanche": {labels[0]: [0.002, 0.003], labels[1]: [0.004, 0.004]},
            "moves_per_avalanche": {labels[0]: 100.0, labels[1]: 200.0}, "work": dict.fromkeys(labels, work)}
    (old / tr.COST_FILE).write_text("# granclog tradeoff: CPU seconds per avalanche\n" + dump_toml(cost))
    timing = (old / tr.COST_FILE).read_bytes()
    res, table = _study(old)
    assert [r.status for r in res.records] == ["skipped"] * 4
    assert (old / tr.COST_FILE).read_bytes() == timing          # read, not measured again
    coarse = res.rows[0]
    assert (coarse.cost_ratio, coarse.cost_ratio_lo, coarse.cost_ratio_hi) == (0.625, 0.5, 0.75)
    assert coarse.deviation == "paired" and "0.625 [0.5, 0.75]" in table
    stored = tomllib.loads((old / tr.STUDY_FILE).read_text())
    assert stored["axes"][0]["keys"] == ["dynamics.delta"] and stored["reference"] == labels[1]


def test_tolerance_names_given_twice_are_refused():
    for text in ("rho=0.1,rho=0.2", "rho=0.1, p1=0.2, rho=0.1"):
        with pytest.raises(ConfigError) as e:
            tr.parse_tolerance(text, tr.OBSERVABLES)
        assert e.value.key == "--tolerance" and "rho given twice" in e.value.message


def test_within_but_not_shown_cheaper_is_said():
    rows = [_row("delta=0.1", 1.0, True), _row("delta=0.2", 0.96, cost_range=(0.917, 1.59), rho=(-0.1, 0.15))]
    tol = {"rho": 0.2}
    assert tr.within(rows[1], tol) and not tr.shown_cheaper(rows[1], rows[0])
    assert tr.cheapest(rows, tol).label == "delta=0.1"
    line = tr.choice_line(rows, tol)
    assert "not shown cheaper" in line and "cheapest" not in line and "delta=0.2" in line and "0.917, 1.59" in line
    rows[1] = dataclasses.replace(rows[1], cost_ratio_lo=0.9, cost_ratio_hi=0.99)
    assert tr.cheapest(rows, tol).label == "delta=0.2" and "cheapest delta=0.2" in tr.choice_line(rows, tol)


def test_a_tolerance_without_data_says_so(tmp_path):
    """50 avalanches sampled every 100 take no contact-angle sample: no data, not "none"."""
    from granclog.runner.tradeoff.study import no_data_hints

    cfg = parse_config(SMALL_TOML, ["grains.N=60", "bin.Lx=8.0", "protocol.burnin_avalanches=2",
                                    "protocol.avalanches=6", "measure.contact_angles_every=100"])
    run_experiment(cfg, tmp_path / "r.h5")
    obs = tr.observables_of(cfg)
    v = tr.run_numbers(load_run(tmp_path / "r.h5"), tr.Context(obs, float("nan"), (1e-4, 0.1)))
    assert math.isnan(v["peak60"]) and math.isfinite(v["rho"])
    values = {o.name: {0: v[o.name], 1: v[o.name]} for o in obs}
    rows = [_row("ref", 1.0, True, observables=tr.setting_row(values, values, obs)),
            _row("coarse", 0.5, observables=tr.setting_row(values, values, obs))]
    hints = no_data_hints(tr.settings_of(cfg, _step_axes([0.1], [1e-6])))
    line = tr.choice_line(rows, {"peak60": 0.05}, hints)
    assert "no data for peak60" in line and "contact_angles_every = 100 > protocol.avalanches = 6" in line
    assert "more seeds" not in line and tr.cheapest(rows, {"peak60": 0.05}) is None
    assert "cheapest coarse" in tr.choice_line(rows, {"rho": 0.05})


def test_the_tables_say_what_each_moves_per_avalanche_counts(whole):
    _, text = whole
    values, work = text[text.index("values (mean"):], text[text.index("where the work goes"):]
    assert "moves/aval: grain moves per measured avalanche of the runs" in values
    assert "segment moves/aval" in work and "timing segments only" in work


def test_an_empty_panel_says_no_data():
    from granclog.plot.tradeoff import tradeoff_figure

    nan = float("nan")
    rows = [_row("fine", 1.0, True), _row("coarse", 0.5, rho=(-0.1, 0.1))]
    rows = [dataclasses.replace(r, observables={**r.observables, "peak60": tr.Estimate(1.0, 1.0, 1.0, nan, nan, nan)})
            for r in rows]
    obs = [o for o in tr.OBSERVABLES if o.name in ("rho", "peak60")]
    fig = tradeoff_figure(rows, obs, {})
    texts = [[t.get_text() for t in ax.texts] for ax in fig.axes]
    assert "no data" in texts[1] and "no data" not in texts[0]
