"""The delta/epsilon trade-off study (granclog.runner.tradeoff) on a tiny scene."""
import csv
import math
from dataclasses import replace

import numpy as np
import pytest

from granclog.runner import tradeoff as tr
from granclog.config import parse_config
from granclog.engine import Engine
from granclog.errors import EngineError
from tests.conftest import SMALL_TOML

TEXT_COLUMNS = {"tail_verdict"}
BOOL_COLUMNS = {c for c in tr.COLUMNS if c.endswith(("_vs_finest", "_vs_extrap"))} | {"l1_ok", "agrees"}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    cfg = parse_config(SMALL_TOML)
    out = tmp_path_factory.mktemp("tradeoff") / "t.csv"
    rows = tr.run_tradeoff(cfg, [0.2, 0.1], [1e-6], avalanches=30, out=out, burnin=5, workers=1,
                           quiet=True)
    return cfg, rows, out


def test_tiny_tradeoff_table_and_csv(tiny, capsys):
    cfg, rows, out = tiny
    assert len(rows) == 2
    assert {r["delta"] for r in rows} == {0.2, 0.1}
    with open(out, newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 2 and list(table[0].keys()) == tr.COLUMNS
    for row in table:
        for k, v in row.items():
            if k in TEXT_COLUMNS:
                assert v
            elif k in BOOL_COLUMNS:
                assert v in ("True", "False"), (k, v)
            else:
                assert math.isfinite(float(v)), (k, v)
    for r in rows:
        assert r["avalanches"] == 30 and r["burnin"] == 5 and r["batches"] >= 2
        assert r["s_per_aval_lo"] <= r["s_per_aval"] <= r["s_per_aval_hi"]
        assert r["mean_rho_lo"] <= r["mean_rho"] <= r["mean_rho_hi"]
        assert r["mean_rho"] >= 1 and 0 <= r["p1"] <= 1
        assert 0.5 < r["phi"] < 0.91
        assert 0 < r["median_ds"] < 20 and r["ds_nonzero"] > 0
        assert r["moves_per_aval"] > 0 and r["ns_per_move"] > 0
        assert r["tail_n"] > 0 and r["alpha"] > 1
    finest = min(rows, key=lambda r: r["delta"])
    assert finest["l1_phi"] == 0.0 and finest["mean_rho_vs_finest"] is True
    coarse = max(rows, key=lambda r: r["delta"])
    assert 0 <= coarse["l1_phi"] <= 2
    # two deltas: the delta -> 0 line goes through both points
    for stem, _ in tr.SCALARS:
        a, b = sorted(rows, key=lambda r: r["delta"])
        k = (b[stem] - a[stem]) / (b["delta"] - a["delta"])
        assert coarse[f"{stem}_extrap"] == pytest.approx(a[stem] - k * a["delta"], rel=1e-9, abs=1e-12)
    assert out.with_suffix(".png").stat().st_size > 10_000


def test_tiny_tradeoff_reproducible_from_the_same_deposit(tiny):
    cfg, rows, _ = tiny
    again = tr.run_tradeoff(cfg, [0.1], [1e-6], avalanches=30, burnin=5, workers=1, quiet=True)
    ref = next(r for r in rows if r["delta"] == 0.1)
    for k in ("mean_rho", "p1", "phi", "median_ds", "moves_per_aval"):
        assert again[0][k] == ref[k], k


def test_run_setting_starts_from_the_given_deposit():
    cfg = parse_config(SMALL_TOML)
    p = cfg.engine_params()
    m = replace(cfg.measure_spec(), displacements=True)
    dep = Engine(p, cfg.seed, m)
    dep.deposit(p.N)
    st = dep.state_dict()
    a = tr.run_setting(replace(p, delta=0.1), cfg.seed, m, st, 3, 0, 10)
    b = tr.run_setting(replace(p, delta=0.1), cfg.seed, m, st, 3, 0, 10)
    assert np.array_equal(a["rho"], b["rho"])
    assert a["batch_ds"].sum() == b["batch_ds"].sum() > 0
    assert a["batch_sizes"].sum() == 10
    with pytest.raises(EngineError, match="hole"):
        e = Engine.from_state(p, cfg.seed, m, st)
        e.open_hole()
        tr.run_setting(p, cfg.seed, m, e.state_dict(), 1, 0, 2)


def test_check_compatible_refuses_an_overlap():
    cfg = parse_config(SMALL_TOML)
    p = cfg.engine_params()
    dep = Engine(p, cfg.seed)
    dep.deposit(p.N)
    st = dep.state_dict()
    tr.check_compatible(st, replace(p, epsilon=1e-12))
    bad = dict(st, positions=st["positions"].copy())
    bad["positions"][1] = bad["positions"][0] + [2 * p.radius - 1e-4, 0.0]
    bad["positions"][1, 0] %= p.Lx
    with pytest.raises(EngineError, match="2r - epsilon"):
        tr.check_compatible(bad, replace(p, epsilon=1e-6))
    with pytest.raises(EngineError, match="grains"):
        tr.check_compatible(st, replace(p, N=p.N + 1))


def test_hist_median_against_numpy():
    rng = np.random.default_rng(0)
    x = 10 ** rng.uniform(-6, 1, 20000)
    edges = np.geomspace(1e-7, 100, 91)
    c, _ = np.histogram(x, edges)
    m = tr.hist_median(edges, c)
    assert abs(math.log10(m) - math.log10(np.median(x))) < 0.01
    assert tr.hist_median(edges, np.zeros(90)) != tr.hist_median(edges, np.zeros(90))  # nan
    lin = np.array([0.0, 1.0, 2.0])
    assert tr.hist_median(lin, [1, 1]) == pytest.approx(1.0)


def _row(delta, eps, v, se):
    r = {"delta": delta, "epsilon": eps, "l1_ok": True}
    for stem, _ in tr.SCALARS:
        r[stem], r[f"{stem}_lo"], r[f"{stem}_hi"] = v, v - tr.Z95 * se, v + tr.Z95 * se
    return r


def test_compare_and_choice_on_synthetic_rows():
    # y = 1 + 0.02 delta exactly, errors 1e-3: the limit is 1 (error 1.2e-3 from the
    # three finest points); 0.4 and 0.2 are 8e-3 and 4e-3 off, beyond 1.96 x 1.6e-3
    rows = [_row(d, 1e-6, 1 + 0.02 * d, 1e-3) for d in (0.4, 0.2, 0.1, 0.05, 0.025)]
    for r, cost in zip(rows, (1, 2, 4, 8, 16)):
        r["cpu_per_aval"] = cost
    tr._compare(rows, fi=4)
    for r in rows:
        assert r["mean_rho_extrap"] == pytest.approx(1.0)
        assert r["mean_rho_extrap_err"] == pytest.approx(math.sqrt(1.5e-6))
        assert r["mean_rho_vs_extrap"] == (0.02 * r["delta"] <= tr.Z95 * math.hypot(1e-3, r["mean_rho_extrap_err"]))
    assert [r["agrees"] for r in rows] == [False, False, True, True, True]
    assert tr.choose_default(rows)["delta"] == 0.1
    # large errors: everything agrees, the cheapest wins
    rows = [_row(d, 1e-6, 1 + 2 * d, 1.0) for d in (0.4, 0.2, 0.1)]
    for r, cost in zip(rows, (1, 2, 4)):
        r["cpu_per_aval"] = cost
    tr._compare(rows, fi=2)
    assert tr.choose_default(rows)["delta"] == 0.4
    rows[0]["l1_ok"] = False
    tr._compare(rows, fi=2)
    assert tr.choose_default(rows)["delta"] == 0.2


def test_cli_tradeoff(tmp_path):
    from click.testing import CliRunner

    from granclog.cli import cli

    cfg = tmp_path / "small.toml"
    cfg.write_text(SMALL_TOML)
    out = tmp_path / "sub" / "to.csv"
    res = CliRunner().invoke(cli, ["tradeoff", str(cfg), "--delta", "0.2", "--epsilon", "1e-6",
                                   "--avalanches", "12", "-o", str(out),
                                   "--set", "protocol.burnin_avalanches=3"])
    assert res.exit_code == 0, res.output
    assert "mean" in res.output or "<rho>" in res.output
    with open(out, newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 1 and int(table[0]["avalanches"]) == 12 and int(table[0]["burnin"]) == 3
    assert out.with_suffix(".png").exists()
    bad = CliRunner().invoke(cli, ["tradeoff", str(cfg), "--delta", "5.0", "--epsilon", "1e-6"])
    assert bad.exit_code != 0
    assert "dynamics.delta" in str(bad.exception) + bad.output


def test_replicate_sets_the_between_run_noise():
    cfg = parse_config(SMALL_TOML)
    rows = tr.run_tradeoff(cfg, [0.2, 0.1], [1e-6], avalanches=20, burnin=3, workers=1,
                           quiet=True, replicate=True)
    assert len(rows) == 2                      # the replicate is not a row of its own
    noise = {r["l1_noise"] for r in rows}
    assert len(noise) == 1 and 0 < noise.pop() < 2
    for r in rows:
        assert r["l1_ok"] == (r["l1_phi_lo"] <= r["l1_noise"])
