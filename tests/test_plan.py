"""granclog plan: the variance decomposition and the (seeds, avalanches) optimisation on
made-up numbers with known answers, and the command on a tiny real sweep, study and run file."""
import json
import math
import shlex
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.stats import chi2
from scipy.stats import t as student_t

from granclog.analysis import plan as pl
from granclog.analysis.groups import RunGroup
from granclog.config import load_config, parse_config
from granclog.runner.experiment import run_experiment
from granclog.runner.resume import check_existing
from granclog.runner.sweep_plan import check_sweep_file, plan_sweep, sweep_toml
from granclog.store import load_run
from tests.conftest import snapshot_dir

# ------------------------------------------------------------------ decomposition


def _ar1(rng, n, phi, sigma):
    """An AR(1) series of marginal variance sigma^2, started in its stationary law."""
    e = rng.normal(0, sigma * math.sqrt(1 - phi * phi), n)
    x = np.empty(n)
    x[0] = rng.normal(0, sigma)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


@pytest.mark.parametrize("phi", [0.0, 0.6])
def test_decompose_recovers_the_between_and_within_variances(phi):
    rng = np.random.default_rng(1)
    K, A, sb2, sw2 = 300, 400, 0.5, 4.0
    tau = (1 + phi) / (1 - phi)                     # 1 + 2 sum phi^t
    runs = [10 + rng.normal(0, math.sqrt(sb2)) + _ar1(rng, A, phi, math.sqrt(sw2)) for _ in range(K)]
    c = pl.decompose(runs)
    assert c.seeds == K and c.estimated
    # S^2 of 300 seed means has a relative sd of sqrt(2/299) = 8%; sigma_b^2 is 80% of it
    assert c.sigma_b2 == pytest.approx(sb2, rel=0.3)
    assert c.sigma_w2 == pytest.approx(sw2, rel=0.05)
    # batches of 20 = 5 tau_int at phi = 0.6: their variance is low by about 10%
    assert c.g == pytest.approx(sw2 * tau, rel=0.15)
    assert c.tau_int == pytest.approx(tau, rel=0.15)
    assert float(c.var_seed(A, upper=False)) == pytest.approx(sb2 + sw2 * tau / A, rel=0.3)
    # 300 seeds: the 80% bound on Var(seed mean) is S^2 299 / chi2_{0.2,299} = 1.07 S^2
    assert float(c.var_seed(A)) == pytest.approx(1.07 * float(c.var_seed(A, upper=False)), rel=0.01)


def test_without_a_pile_level_sigma_b_is_clipped_at_zero():
    rng = np.random.default_rng(2)
    base = rng.normal(0, 1, 200)
    runs = [rng.permutation(base) for _ in range(5)]     # the same mean in every run
    c = pl.decompose(runs)
    assert c.sigma_b2_raw < 0 and c.sigma_b2 == 0.0
    assert float(c.var_seed(100, upper=False)) == pytest.approx(c.g / 100)
    assert c.sigma_b2_upper == 0.0            # no scatter at all: even the bound has no room for a pile level
    noisy = pl.decompose([rng.normal(0, 1, 200) for _ in range(400)])   # sigma_b = 0, by chance either side
    assert 0 <= noisy.sigma_b2 < 0.2 * noisy.g / 200


def test_without_within_run_noise_only_the_levels_remain():
    levels = [1.0, 2.0, 4.0, 7.0]
    c = pl.decompose([np.full(50, v) for v in levels])
    assert c.g == 0 and c.sigma_w2 == 0 and math.isnan(c.tau_int)
    assert c.sigma_b2 == pytest.approx(np.var(levels, ddof=1))
    assert float(c.var_seed(10**6, upper=False)) == pytest.approx(np.var(levels, ddof=1))
    bound = 3 * np.var(levels, ddof=1) / chi2.ppf(1 - 0.8, 3)         # (K - 1) S^2 / chi2_{0.2, K-1}
    assert c.sigma_b2_upper == pytest.approx(bound) and float(c.var_seed(10**6)) == pytest.approx(bound)


def test_too_few_seeds_leave_sigma_b_unestimated():
    rng = np.random.default_rng(3)
    c = pl.decompose([5 + rng.normal(0, 1, 100), rng.normal(0, 1, 100), [3.0]])  # the 1-sample run is left out
    assert c.seeds == 2 and not c.estimated and math.isnan(c.sigma_b2)
    assert math.isfinite(c.sigma_b2_raw) and c.sigma_b2_raw > 1       # seen, but not trusted
    assert float(c.var_seed(100)) == pytest.approx(c.g / 100)          # planned as 0: a lower bound
    assert math.isnan(c.sigma_b2_upper)
    with pytest.raises(ValueError):
        pl.decompose([[1.0], []])


# ------------------------------------------------------------------ the upper bound the plans use


@pytest.mark.parametrize("K, c", [(4, 0.8), (4, 0.9), (10, 0.8)])
def test_the_upper_bound_on_a_variance_covers_it_at_its_confidence(K, c):
    rng = np.random.default_rng(K)
    s2 = np.var(rng.normal(0, 3.0, (4000, K)), axis=1, ddof=1)
    cover = np.mean(pl.upper_variance(s2, K, c) >= 9.0)
    assert cover == pytest.approx(c, abs=0.025)                       # binomial sd 0.006 to 0.007


def _pilots(rng, n, K, A, phi, sb2, sw2):
    """n synthetic pilots of K seeds: a pile level N(0, sb2) plus AR(1) noise of variance sw2."""
    from scipy.signal import lfilter

    e = rng.normal(0, math.sqrt(sw2 * (1 - phi * phi)), (n, K, A))
    x = lfilter([1.0], [1.0, -phi], e, axis=-1) + rng.normal(0, math.sqrt(sw2), (n, K, 1)) * phi ** np.arange(1, A + 1)
    return x + rng.normal(0, math.sqrt(sb2), (n, K, 1))


@pytest.mark.parametrize("phi, A, sb2, c", [(0.0, 40, 0.2, 0.8), (0.5, 200, 0.05, 0.9)])
def test_over_2000_small_pilots_the_bound_covers_the_true_variance_at_its_confidence(phi, A, sb2, c):
    """4-seed pilots whose point estimate of sigma_b^2 is clipped at 0 a fifth to a third of the time: the
    bound is at least the true Var(seed mean) and the true sigma_b^2 in about the stated fraction."""
    rng = np.random.default_rng(7)
    sw2, tau = 4.0, (1 + phi) / (1 - phi)
    comps = [pl.decompose(list(p), confidence=c) for p in _pilots(rng, 2000, 4, A, phi, sb2, sw2)]
    var = sb2 + sw2 * tau / A
    assert np.mean([float(k.var_seed(A)) >= var for k in comps]) == pytest.approx(c, abs=0.03)
    # sigma_b^2's bound takes g as known: its scatter (and the batch means' small bias) loosen the coverage a little
    assert np.mean([k.sigma_b2_upper >= sb2 for k in comps]) == pytest.approx(c, abs=0.04)
    clipped = np.mean([k.sigma_b2 == 0 for k in comps])
    assert clipped > 0.15 and np.mean([k.sigma_b2_upper == 0 for k in comps]) < clipped / 3
    assert np.mean([float(k.var_seed(A, upper=False)) >= var for k in comps]) < 0.5   # the point estimate: no
    with pytest.raises(ValueError):
        pl.decompose([[1.0, 2.0]] * 4, confidence=1.0)


# ------------------------------------------------------------------ the cheapest (K, A)


def _comp(sb2, g, tau=1.0, seeds=10):
    """Components whose bound on sigma_b^2 is sb2 (the plans use it); the point estimate is half of it."""
    return pl.Components(mean=1.0, seeds=seeds, avalanches=(100,) * seeds, sigma_b2=sb2 / 2, sigma_b2_raw=sb2 / 2,
                         sigma_b2_upper=sb2, confidence=0.8, g=g, sigma_w2=g / tau if tau else 0.0, tau_int=tau,
                         batches=20 * seeds, batches_short=False)


def _hw(sb2, g, K, A):
    return student_t.ppf(0.975, K - 1) * np.sqrt((sb2 + g / A) / K)


def test_no_within_run_noise_needs_the_fewest_avalanches_and_enough_seeds():
    sb2, h = 0.3, 0.1
    p = pl.cheapest([(_comp(sb2, 0.0), h)], pl.SeedCost(10.0, 1.0, 1), a_min=7)
    K = next(k for k in range(4, 10**4) if _hw(sb2, 0, k, 1) <= h)
    assert (p.seeds, p.avalanches) == (K, 7)
    assert p.seconds == pytest.approx(K * (10 + 7))


def test_no_pile_level_and_dear_seeds_give_the_fewest_seeds_and_long_runs():
    g, h = 5.0, 0.05
    p = pl.cheapest([(_comp(0.0, g), h)], pl.SeedCost(1e6, 1e-3, 1))
    A = math.ceil(student_t.ppf(0.975, 3) ** 2 * g / (4 * h * h))
    assert (p.seeds, p.avalanches) == (4, A)
    assert p.half_widths[0] <= h * (1 + 1e-9) < _hw(0, g, 4, A - 1)


@pytest.mark.parametrize("sb2, g, setup, aval, h", [(0.2, 30.0, 50.0, 0.3, 0.2), (0.0, 8.0, 0.0, 1.0, 0.1),
                                                    (1.0, 100.0, 5.0, 0.01, 0.4), (0.05, 2.0, 1.0, 1.0, 0.15)])
def test_the_plan_is_the_cheapest_of_every_seeds_and_avalanches(sb2, g, setup, aval, h):
    cost = pl.SeedCost(setup, aval, 1)
    p = pl.cheapest([(_comp(sb2, g), h)], cost, k_max=400, a_min=3, a_max=5000)
    K, A = np.meshgrid(np.arange(4, 401), np.arange(3, 5001), indexing="ij")
    ok = _hw(sb2, g, K, A) <= h * (1 + 1e-9)
    secs = np.where(ok, K * (setup + A * aval), np.inf)
    assert p.seconds == pytest.approx(secs.min(), rel=1e-12)
    assert _hw(sb2, g, p.seeds, p.avalanches) <= h * (1 + 1e-9)


def test_several_targets_are_met_at_once_and_an_unreachable_one_is_none():
    a, b = _comp(0.1, 10.0), _comp(0.0, 50.0)
    cost = pl.SeedCost(3.0, 0.1, 1)
    both = pl.cheapest([(a, 0.3), (b, 0.2)], cost)
    one = [pl.cheapest([(c, h)], cost) for c, h in ((a, 0.3), (b, 0.2))]
    assert both.seconds >= max(p.seconds for p in one)
    assert both.half_widths[0] <= 0.3 * (1 + 1e-9) and both.half_widths[1] <= 0.2 * (1 + 1e-9)
    assert pl.cheapest([(a, 1e-3)], cost, k_max=50) is None     # sigma_b alone needs more seeds


def test_min_avalanches_is_one_batch_of_five_tau():
    assert pl.min_avalanches([_comp(0, 1, tau=3.2), _comp(0, 1, tau=0.4)]) == 16
    assert pl.min_avalanches([_comp(0, 0, tau=math.nan)]) == 2


def _fake_run(elapsed, engine_moves, moves, measured):
    return SimpleNamespace(counters={"elapsed_s": elapsed, "engine_moves": engine_moves},
                           n_measured=measured, observables={"moves": np.full(measured, moves / max(measured, 1))})


def test_seed_costs_split_the_wall_time_by_moves_and_take_the_median():
    runs = [_fake_run(10.0, 1000, 800, 40), _fake_run(110.0, 1000, 800, 40),   # this one compiled the kernels
            _fake_run(20.0, 2000, 1600, 40), _fake_run(0.0, 10, 5, 0)]         # a run without avalanches: out
    c = pl.seed_costs(runs)
    assert c.runs == 3
    assert c.aval == pytest.approx(0.8 * 20 / 40) and c.setup == pytest.approx(0.2 * 20)
    assert float(c.seconds(3, 100)) == pytest.approx(3 * (4 + 100 * 0.4))
    assert pl.seed_costs([_fake_run(0.0, 10, 5, 0)]) is None


# ------------------------------------------------------------------ the command on real run files

TINY = """\
seed = 3
[bin]
Lx = 12.0
Ly = 30.0
[grains]
N = 80
[hole]
R = [1.0, 1.5]
[protocol]
burnin_avalanches = 5
avalanches = 30
[measure]
snapshot_every = 1000
contact_angles = false
[output]
checkpoint_every_s = 1000.0
"""


@pytest.fixture(scope="module")
def pilot(tmp_path_factory):
    """A sweep folder of 2 holes x 3 seeds of 30 avalanches (N = 80), made run by run."""
    out = tmp_path_factory.mktemp("plan") / "pilot"
    cfg = parse_config(TINY)
    runs = plan_sweep(cfg, out, 3)
    out.mkdir()
    (out / "sweep.toml").write_text(sweep_toml(cfg, runs, 3, out))
    for r in runs:
        run_experiment(r.cfg, r.path)
    return out


def _command(text):
    """(config, out, seeds) that the printed granclog command would run with."""
    cmd = shlex.split(text.split("&& ")[-1])
    assert cmd[:3] in (["granclog", "sweep", "default"], ["granclog", "tradeoff", "default"])
    sets = [cmd[i + 1] for i, a in enumerate(cmd) if a == "--set"]
    opt = {a: cmd[i + 1] for i, a in enumerate(cmd) if a.startswith("--") and a != "--set"}
    return load_config(cmd[2], sets), Path(cmd[cmd.index("-o") + 1]), int(opt["--seeds"]), opt


def test_plan_of_a_sweep_folder(pilot, run_cli):
    before = snapshot_dir(pilot)
    code, out, err = run_cli(["plan", pilot, "--target", "rho=0.05,p1=0.02", "--json", "-q"])
    assert code == 0, err
    doc = json.loads(out)
    assert doc["kind"] == "sweep" and [g["group"] for g in doc["groups"]] == ["hole.R=1.0", "hole.R=1.5"]
    assert doc["confidence"] == pl.CONFIDENCE
    rhos = {}
    for g in doc["groups"]:
        runs = [load_run(pilot / f"R={g['group'][7:]}" / f"seed={k}.h5") for k in range(3)]
        rho = rhos[g["group"]] = pl.decompose([RunGroup([r], ()).rho() for r in runs])
        got = g["observables"]["rho"]
        assert got["g"] == pytest.approx(rho.g) and got["sigma_b2"] == pytest.approx(rho.sigma_b2)
        assert got["sigma_b2_upper"] == pytest.approx(rho.sigma_b2_upper) == pytest.approx(got["sigma_b2_planned"])
        t = g["targets"][0]
        assert t["half_width_target"] == pytest.approx(0.05 * rho.mean)
        assert t["plan"]["half_widths"][0] <= t["half_width_target"] * (1 + 1e-9)
        assert t["plan"]["half_widths"][0] == pytest.approx(float(pl.half_width(rho, t["plan"]["seeds"],
                                                                                t["plan"]["avalanches"])))
        assert t["plan"]["core_hours"] == pytest.approx(t["plan"]["seconds"] / 3600)
        assert "extend" not in g                              # one command for the whole folder
    ext = doc["extend"]
    needs = [ext["groups"][g["group"]]["needs"] for g in doc["groups"]]
    assert needs == [[g["extend_plan"]["seeds"], g["extend_plan"]["avalanches"]] for g in doc["groups"]]
    assert all(a >= 30 for _, a in needs)                     # the pilot's avalanches a seed at least
    assert ext["seeds"] == max(3, *(k for k, _ in needs)) and ext["avalanches"] == max(30, *(a for _, a in needs))
    assert ext["core_hours_added"] == pytest.approx(sum(x["core_hours_added"] for x in ext["groups"].values()))
    for label, rho in rhos.items():
        got = ext["groups"][label]["half_widths"]["rho"]
        assert got == pytest.approx(float(pl.half_width(rho, ext["seeds"], ext["avalanches"])))
    cfg, out_dir, K, _ = _command(ext["command"])
    assert out_dir == pilot and K == ext["seeds"] and cfg.protocol.avalanches == ext["avalanches"]
    assert cfg.R_values == (1.0, 1.5)                         # every hole
    check_sweep_file(cfg, pilot)                              # the folder accepts it
    planned = plan_sweep(cfg, pilot, K)
    assert {r.path for r in planned} >= set(pilot.rglob("*.h5"))
    for r in planned:
        if r.path.exists():
            check_existing(r.cfg, r.path)                     # each pilot run resumes (is extended)
    assert snapshot_dir(pilot) == before                      # nothing written
    code, text, err = run_cli(["plan", pilot, "--target", "rho=0.05,p1=0.02", "-q"])
    assert code == 0 and text.count("extend ") == 1 and text.count("granclog sweep default") == 1
    assert "hole.R=1.0: needs" in text and "hole.R=1.5: needs" in text
    assert "80% upper bound" in text and "the plans use the 80% upper bound" in text
    assert "wall time" in text and "rho 5%" in text and "p1 0.02" in text


def test_a_higher_confidence_plans_more(pilot, run_cli):
    plans = []
    for c in ("0.5", "0.8", "0.95"):
        code, out, err = run_cli(["plan", pilot, "--target", "rho=0.1", "--confidence", c, "--json", "-q"])
        assert code == 0, err
        g = json.loads(out)["groups"][1]
        assert g["observables"]["rho"]["confidence"] == float(c)
        plans.append((g["observables"]["rho"]["sigma_b2_upper"], g["all"]["seconds"]))
    assert plans[0] < plans[1] < plans[2]


@pytest.mark.parametrize("value", ["0", "1", "1.5", "-0.2"])
def test_a_confidence_outside_0_1_is_a_one_line_error(pilot, run_cli, value):
    code, out, err = run_cli(["plan", pilot, "--target", "rho=0.1", "--confidence", value])
    assert code == 2 and out == "" and err.startswith("Error: --confidence: ") and err.count("\n") == 1


def test_the_printed_sweep_command_keeps_every_run_of_the_folder_listed(pilot, run_cli, tmp_path):
    """The folder as one command per hole left it (sweep.toml lists R = 1.0 only, the R = 1.5 runs are
    still there): the printed command, run, lists every run file of both holes again, and one more seed."""
    import shutil
    import tomllib

    from tests.conftest import granclog_proc

    folder = tmp_path / "pilot"
    shutil.copytree(pilot, folder)
    one = parse_config(TINY.replace("R = [1.0, 1.5]", "R = 1.0"))
    (folder / "sweep.toml").write_text(sweep_toml(one, plan_sweep(one, folder, 3), 3, folder))
    code, out, err = run_cli(["plan", folder, "--target", "rho=2", "--json", "-q"])
    assert code == 0, err
    ext = json.loads(out)["extend"]
    assert ext["seeds"] == pl.MIN_PLAN_SEEDS and ext["avalanches"] == 30   # a loose target: one seed more
    cmd = shlex.split(ext["command"])
    proc = granclog_proc(*cmd[1:], "--workers", "1", "-q", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    listed = {folder / r["path"] for r in tomllib.loads((folder / "sweep.toml").read_text())["runs"]}
    files = set(folder.rglob("*.h5"))
    assert len(files) == 2 * pl.MIN_PLAN_SEEDS and listed == files         # both holes, every seed listed


def test_plan_of_one_run_file_says_sigma_b_is_not_estimated(pilot, run_cli, tmp_path, monkeypatch):
    f = pilot / "R=1.0" / "seed=1.h5"
    monkeypatch.chdir(tmp_path)
    code, out, err = run_cli(["plan", f, "--target", "rho=0.05", "--json", "-q"])
    assert code == 0, err
    g = json.loads(out)["groups"][0]
    assert not g["observables"]["rho"]["estimated"] and "not estimated" in g["targets"][0]["notes"][0]
    cfg, new, K, _ = _command(g["extend"]["command"])
    assert "cp " in g["extend"]["command"] and not new.is_absolute()
    seed0 = plan_sweep(cfg, new, K)[0]
    assert seed0.path == new / "R=1.0" / "seed=0.h5"
    check_existing(seed0.cfg, f)                              # the copy resumes as the sweep's seed 0


def _tradeoff(text):
    """(settings, reference, runs) that the printed granclog tradeoff command would run, its options
    read as granclog tradeoff reads them (granclog.cli.studies); the folder's tradeoff.toml is checked against it."""
    from granclog.runner.tradeoff import axes as tr
    from granclog.runner.tradeoff import check_study_file, plan_study

    cmd = shlex.split(text)
    cfg, out_dir, K, opt = _command(text)
    many = [(cmd[i], cmd[i + 1]) for i, a in enumerate(cmd) if a in ("--axis", "--tie", "--reference")]
    axes = tr.axes_of([(*tr.parse_axis(v), o) for o, v in many if o == "--axis"],
                      [tr.parse_keys(v) for o, v in many if o == "--tie"])
    cfg = cfg.with_values(**{"protocol.avalanches": int(opt["--avalanches"])})
    settings = tr.settings_of(cfg, axes)
    ref = tr.reference_of(settings, axes, tr.parse_pairs("--reference", opt.get("--reference")))
    check_study_file(cfg, out_dir, axes)
    return settings, ref, plan_study(cfg, settings, K, out_dir)


def _resumes(text, folder):
    """The printed command's runs, each existing run file of ``folder`` among them and accepted."""
    settings, ref, runs = _tradeoff(text)
    assert {r.path for r in runs} >= set(folder.rglob("*.h5"))
    for r in runs:
        if r.path.exists():
            check_existing(r.cfg, r.path)                     # resumed (extended or skipped), not refused
    return settings, ref, runs


def test_plan_of_a_study_folder_of_the_earlier_layout(tmp_path, run_cli):
    """A study folder as granclog tradeoff wrote it before it had axes (settings delta=..._eps=...,
    no axes in tradeoff.toml): the command gives its deltas and epsilons as axes and resumes it."""
    from granclog.config import dump_toml
    from granclog.runner import tradeoff as tr
    from granclog.runner.sweep_plan import derive_seed

    cfg = parse_config(TINY.replace("R = [1.0, 1.5]", "R = 1.0").replace("avalanches = 30", "avalanches = 20"))
    old = tmp_path / "study"
    axes = tr.axes_of([("dynamics.delta", [0.2, 0.1], "--delta"), ("dynamics.epsilon", [1e-6], "--epsilon")])
    runs = tr.plan_study(cfg, tr.settings_of(cfg, axes), 3, old)
    labels = ["delta=0.2_eps=1e-06", "delta=0.1_eps=1e-06"]
    assert [r.setting for r in runs[::3]] == labels
    study = {"seeds": 3, "root_seed": 3, "reference": labels[1], "default": labels[1],
             "settings": [{"label": lab, "delta": d, "epsilon": 1e-6, "eta": 0.0, "eta_used": 1e-9}
                          for lab, d in zip(labels, (0.2, 0.1))],
             "runs": [{"setting": r.setting, "index": r.index, "seed": derive_seed(3, r.index),
                       "path": f"{r.setting}/seed={r.index}.h5"} for r in runs],
             "config": cfg.to_dict()}
    old.mkdir()
    (old / tr.STUDY_FILE).write_text("# granclog tradeoff\n" + dump_toml(study))
    for r in runs:
        run_experiment(r.cfg, r.path)
    code, out, err = run_cli(["plan", old, "--target", "rho=0.1", "--json", "-q"])
    assert code == 0, err
    doc = json.loads(out)
    assert doc["kind"] == "study"
    assert sorted(g["group"] for g in doc["groups"]) == ["dynamics.delta=0.1", "dynamics.delta=0.2"]
    ext = doc["extend"]
    assert ext["seeds"] == max([3] + [g["extend_plan"]["seeds"] for g in doc["groups"]])
    assert "--axis dynamics.delta=0.2,0.1 --axis dynamics.epsilon=1e-06 -o" in ext["command"]
    assert "--eta" not in ext["command"] and "--reference" not in ext["command"]
    settings, ref, planned = _resumes(ext["command"], old)
    assert [s.label for s in settings] == labels and ref.label == labels[1]
    assert {r.path for r in runs} <= {r.path for r in planned}


AXES = [("grains.N", [60, 100], "--axis"), ("bin.Lx", [8.0, 12.0], "--axis")]


@pytest.fixture(scope="module")
def axis_study(tmp_path_factory):
    """A study of the scene axes N and Lx tied (60 with 8, 100 with 12), 3 seeds x 12 avalanches, with the
    first setting its reference (not the one granclog tradeoff takes unasked), as granclog tradeoff writes it."""
    from granclog.runner import tradeoff as tr
    from granclog.runner.tradeoff.plan import write_study_file

    out = tmp_path_factory.mktemp("axes") / "study"
    cfg = parse_config(TINY.replace("R = [1.0, 1.5]", "R = 1.0").replace("avalanches = 30", "avalanches = 12"))
    axes = tr.axes_of(AXES, [("grains.N", "bin.Lx")])
    settings = tr.settings_of(cfg, axes)
    ref = tr.reference_of(settings, axes, [("grains.N", "60")])
    assert ref != tr.reference_of(settings, axes)
    runs = tr.plan_study(cfg, settings, 3, out)
    tr.check_study_file(cfg, out, axes)
    write_study_file(cfg, axes, settings, ref, tr.default_of(cfg, axes), runs, 3, out)
    for r in runs:
        run_experiment(r.cfg, r.path)
    return out


def test_plan_of_an_axis_study_keeps_its_axes_ties_and_reference(axis_study, run_cli):
    before = snapshot_dir(axis_study)
    code, out, err = run_cli(["plan", axis_study, "--target", "rho=0.05,p1=0.05", "--json", "-q"])
    assert code == 0, err
    doc = json.loads(out)
    assert sorted(g["group"] for g in doc["groups"]) == ["bin.Lx=12.0 grains.N=100", "bin.Lx=8.0 grains.N=60"]
    ext = doc["extend"]
    assert ext["avalanches"] >= 12 and ext["seeds"] >= 4
    cmd = ext["command"]
    assert "--axis grains.N=60,100 --axis bin.Lx=8.0,12.0 --tie grains.N,bin.Lx" in cmd
    assert "--reference grains.N=60,bin.Lx=8.0" in cmd
    settings, ref, planned = _resumes(cmd, axis_study)
    assert [s.label for s in settings] == ["N=60_Lx=8.0", "N=100_Lx=12.0"] and ref.label == "N=60_Lx=8.0"
    assert len(planned) == 2 * ext["seeds"] and all(r.cfg.protocol.avalanches == ext["avalanches"] for r in planned)
    assert snapshot_dir(axis_study) == before                  # nothing written


def test_the_printed_tradeoff_command_resumes_the_axis_study(axis_study, run_cli, tmp_path):
    """Run: every pilot run file is found and kept as it is (reused, not refused), the seed the plan adds
    runs in each setting, and tradeoff.toml keeps the axes, the ties and the reference."""
    import shutil
    import tomllib

    from tests.conftest import granclog_proc

    folder = tmp_path / "study"
    shutil.copytree(axis_study, folder)
    stored = tomllib.loads((folder / "tradeoff.toml").read_text())
    before = {k: v for k, v in snapshot_dir(folder).items() if k.endswith(".h5")}
    code, out, err = run_cli(["plan", folder, "--target", "rho=2", "--json", "-q"])
    assert code == 0, err
    ext = json.loads(out)["extend"]
    assert (ext["seeds"], ext["avalanches"]) == (pl.MIN_PLAN_SEEDS, 12)       # a loose target: one seed more
    cmd = shlex.split(ext["command"])
    proc = granclog_proc(*cmd[1:], "--workers", "1", "--cost-avalanches", "2", "--cost-rounds", "1", "-q",
                         cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    after = snapshot_dir(folder)
    assert all(after[k] == v for k, v in before.items())                       # reused as they were
    files = set(folder.rglob("*.h5"))
    assert len(files) == 2 * pl.MIN_PLAN_SEEDS and len(before) == 2 * 3
    now = tomllib.loads((folder / "tradeoff.toml").read_text())
    assert {folder / r["path"] for r in now["runs"]} == files
    assert (now["axes"], now["reference"], now["default"]) == (stored["axes"], stored["reference"], stored["default"])


def test_the_extension_never_plans_fewer_avalanches_than_the_pilot_holds(pilot, run_cli):
    """Each hole's plan for the command searches A >= the pilot's 30 avalanches a seed (it cannot shorten
    runs): the cheapest such (K, A), fewer seeds than the unconstrained plan's where that has A < 30; the
    unconstrained optimum stays in the table and is named as a fresh start when it costs less than the
    extension adds."""
    code, out, err = run_cli(["plan", pilot, "--target", "rho=0.1", "--json", "-q"])
    assert code == 0, err
    doc = json.loads(out)
    ext = doc["extend"]
    assert ext["least"] == {"seeds": 3, "avalanches": 30}
    shorter = 0
    for g in doc["groups"]:
        comp = pl.Components(**{k: v for k, v in g["observables"]["rho"].items()
                                if k in pl.Components.__dataclass_fields__})
        cost = pl.SeedCost(**g["cost"])
        h = g["targets"][0]["half_width_target"]
        K, A = np.meshgrid(np.arange(4, 3001), np.arange(max(30, g["min_avalanches"]), 400), indexing="ij")
        secs = np.where(pl.half_width(comp, K, A) <= h, cost.seconds(K, A), np.inf)
        i = np.unravel_index(np.argmin(secs), secs.shape)
        p, fresh = g["extend_plan"], g["all"]
        assert p["avalanches"] >= 30 and (p["seeds"], p["avalanches"]) == (K[i], A[i])
        assert p["seconds"] == pytest.approx(secs[i]) and fresh["seconds"] <= p["seconds"]
        assert ext["groups"][g["group"]]["needs"] == [p["seeds"], p["avalanches"]]
        assert ext["groups"][g["group"]]["fresh"] == [fresh["seeds"], fresh["avalanches"]]
        if fresh["avalanches"] < 30:
            shorter += 1
            assert p["seeds"] < fresh["seeds"]
    assert shorter, "the pilot should have a hole whose unconstrained plan has fewer than 30 avalanches"
    needs = [x["needs"] for x in ext["groups"].values()]
    assert (ext["seeds"], ext["avalanches"]) == (max(k for k, _ in needs), max(a for _, a in needs))
    Kf, Af = (max(x["fresh"][i] for x in ext["groups"].values()) for i in (0, 1))
    fresh_h = sum(float(pl.SeedCost(**g["cost"]).seconds(Kf, Af)) for g in doc["groups"]) / 3600
    if fresh_h < ext["core_hours_added"]:
        assert ext["fresh"]["seeds"] == Kf and ext["fresh"]["core_hours"] == pytest.approx(fresh_h)
    else:
        assert ext["fresh"] is None
    code, text, err = run_cli(["plan", pilot, "--target", "rho=0.1", "-q"])
    assert "no fewer than the pilot's 3 seeds x 30 avalanches: it extends runs, never shortens them" in text
    assert ("a fresh start (in a new folder) is cheaper" in text) == (ext["fresh"] is not None)
    assert "(a fresh start {} x {})".format(*ext["groups"]["hole.R=1.5"]["fresh"]) in text


@pytest.mark.parametrize("target, what", [
    ("bogus=1", "unknown observable"), ("alpha=0.1", "not a mean over avalanches"),
    ("rho=0", "positive number"), ("rho=-0.1", "positive number"), ("p1=nan", "positive number"),
    ("rho=0.1,rho=0.2", "given twice"), ("rho", "NAME=VALUE"), (",", "no targets")])
def test_bad_targets_are_one_line_errors(pilot, run_cli, target, what):
    code, out, err = run_cli(["plan", pilot, "--target", target])
    assert code == 2 and out == ""
    assert err.startswith("Error: --target: ") and what in err and err.count("\n") == 1


def test_a_folder_without_run_files_is_a_one_line_error(tmp_path, run_cli):
    code, out, err = run_cli(["plan", tmp_path, "--target", "rho=0.1"])
    assert code == 2 and err == f"Error: {tmp_path}: no run files (*.h5)\n"


@pytest.mark.validate
def test_the_planned_size_reaches_the_predicted_interval(tmp_path):
    """scripts/plan_check.py once: pilot, plan, the printed command, the interval reached. A
    half-width of K seeds scatters by about 1/sqrt(2 (K - 1)) (20% at K = 12) about its value, and
    the predicted one is an upper bound (a 4-seed pilot's 80% bound is 2.3 times the variance at its
    median, 7.8 times at its 95th percentile): reached/predicted is mostly below 1, and can be well below."""
    import importlib.util

    from tests.conftest import REPO

    spec = importlib.util.spec_from_file_location("plan_check", REPO / "scripts" / "plan_check.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    (r,) = mod.main(["--dir", str(tmp_path), "--repeats", "1"])
    assert r["predicted"] <= r["target_half_width"] * (1 + 1e-9)
    assert r["reached"]["seeds"] == r["extend"]["seeds"]
    assert r["reached"]["avalanches"] == [r["extend"]["avalanches"]]
    assert 0.2 < r["reached"]["half_width"] / r["predicted"] < 2.5
