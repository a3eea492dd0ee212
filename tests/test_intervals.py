"""Intervals of means of correlated series (granclog.analysis.intervals), checked
against AR(1) series, whose truth is known: mean 0 and, for
x_t = phi x_{t-1} + e_t, tau_int = (1 + phi) / (1 - phi)."""

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.signal import lfilter

from granclog import analysis as an
from tests.conftest import cli_env


def ar1(n_series, n, tau, seed):
    """n_series stationary AR(1) series of n samples with tau_int = tau, mean 0."""
    rng = np.random.default_rng(seed)
    phi = (tau - 1) / (tau + 1)
    x0 = rng.standard_normal(n_series) / math.sqrt(1 - phi * phi)    # stationary start
    e = rng.standard_normal((n_series, n))
    return lfilter([1.0], [1.0, -phi], e, axis=1, zi=phi * x0[:, None])[0]


def binomial_tolerance(n_trials, p=0.95, z=3.0):
    """Half-width of the band in which a coverage rate of n_trials falls (z sigma)."""
    return z * math.sqrt(p * (1 - p) / n_trials)


def coverage(tau, n, n_series, seed, tau_int=None):
    """Coverage of the true mean 0 by the 95% interval of runs_mean_ci (that of
    outflow_stats) and by the naive iid interval, the rate of batches_short, and
    the mean batch count. tau_int: as for batch_design (default estimated)."""
    hit = naive = short = batches = 0
    for start in range(0, n_series, 100):           # 100 series at a time: memory stays small
        for x in ar1(min(100, n_series - start), n, tau, seed + start):
            d = an.batch_design([x], tau_int=tau_int)
            _, lo, hi, _, _ = an.runs_mean_ci([x], tau_int=d.tau_int)   # tau_int estimated once
            hit += lo < 0.0 < hi
            short += d.batches_short
            batches += d.n_batches
            naive += abs(x.mean()) < 1.96 * x.std(ddof=1) / math.sqrt(n)
    return hit / n_series, naive / n_series, short / n_series, batches / n_series


# ---------------------------------------------------------------- tau_int

@pytest.mark.parametrize("phi", [0.0, 0.5, 0.9, 0.98])
def test_integrated_autocorr_time_of_ar1(phi):
    """AR(1): tau_int = (1 + phi) / (1 - phi) (1, 3, 19, 99); 2e5 samples, several runs pooled."""
    from granclog.analysis import integrated_autocorr_time

    rng = np.random.default_rng(5)
    runs = []
    for _ in range(4):
        e = rng.standard_normal(50_000)
        x = np.empty_like(e)
        x[0] = e[0] / math.sqrt(1 - phi * phi)
        for t in range(1, x.size):
            x[t] = phi * x[t - 1] + e[t]
        runs.append(x)
    true = (1 + phi) / (1 - phi)
    assert integrated_autocorr_time(runs) == pytest.approx(true, rel=0.12)
    assert integrated_autocorr_time(runs[0]) == pytest.approx(true, rel=0.3)
    assert math.isnan(integrated_autocorr_time(np.ones(100)))


def test_integrated_autocorr_time_of_slow_ar1():
    """tau_int = 400, four runs of 1250 tau_int pooled: within 15%. The
    estimator's relative scatter is about sqrt(2 (2W + 1) / n) ~ sqrt(4 c
    tau_int / n) ~ 6% (Sokal's window W = c tau_int, c = 5, n = 2e6 samples),
    its bias from subtracting each run's mean about -2 c tau_int / run = -1%."""
    x = ar1(4, 500_000, 400, seed=1)
    assert an.integrated_autocorr_time(list(x)) == pytest.approx(400, rel=0.15)


# ---------------------------------------------------------------- coverage on AR(1)

@pytest.mark.parametrize("tau, run_tau, n_series", [(10, 500, 1000), (100, 150, 1000), (400, 100, 400)])
def test_batch_means_cover_the_mean_of_ar1(tau, run_tau, n_series):
    """Series of 100-500 tau_int: up to 20 batches of 5 tau_int or more; the 95% interval
    covers the true mean at 0.95 within the binomial tolerance (at batches of
    5 tau_int the expected rate is about 0.94), and the batches are seldom
    flagged. The naive iid interval covers 0.46, 0.15 and 0.08 at tau_int =
    10, 100, 400 (about 2 Phi(1.96 / sqrt(tau_int)) - 1), and the moving-block
    bootstrap with n^(1/3) blocks that batch means replaced covered 0.28 at
    tau_int = 400: either fails here."""
    tol = binomial_tolerance(n_series)
    hit, naive, short, _ = coverage(tau, run_tau * tau, n_series, seed=tau)
    assert abs(hit - 0.95) < tol, hit
    assert short < 0.1
    assert naive < 0.95 - tol


@pytest.mark.parametrize("tau", [100, 400])
def test_batch_count_adapts_to_tau(tau):
    """Series of 30 tau_int: 20 fixed batches would be 1.5 tau_int long and
    cover about 0.90 (tau_int = 1 passed below keeps them: outside the
    tolerance); fewer batches of 5 estimated tau_int or more cover 0.95
    within it. Runs of 30 tau_int are under MIN_RUN_TAU, so most are flagged
    all the same: their tau_int comes out low."""
    n_series = 1000
    tol = binomial_tolerance(n_series)
    hit, _, short, batches = coverage(tau, 30 * tau, n_series, seed=7 * tau)
    assert abs(hit - 0.95) < tol, hit
    assert 2 < batches < 15 and short > 0.5
    fixed, _, _, fixed_batches = coverage(tau, 30 * tau, n_series, seed=7 * tau, tau_int=1.0)
    assert fixed_batches == 20 and fixed < 0.95 - tol, fixed


@pytest.mark.parametrize("n", [2000, 4000])
def test_short_series_are_flagged(n):
    """tau_int = 400 and 5 or 10 tau_int of samples: batches of 5 tau_int cannot
    be had, the estimated tau_int is about a third or half of the truth, so
    that the batches seem long enough (batch_tau >= 5 in most series), yet
    nearly every series is flagged (batches_short: a run under MIN_RUN_TAU).
    The interval covers about 0.92 here, the 20 fixed batches of the former
    design about 0.75 at 10 tau_int."""
    _, _, short, batches = coverage(400, n, 300, seed=n)
    assert short > 0.95
    assert batches < 6


# ---------------------------------------------------------------- batch design

def test_batch_design_counts():
    x = np.arange(1000.0)
    d = an.batch_design([x], tau_int=1.0)                  # 20 batches of 50 >= 5
    assert d.counts == (20,) and d.batch_len == 50 and d.batch_tau == 50 and not d.batches_short
    d = an.batch_design([x], tau_int=20.0)                 # 20 of 50 < 100: 10 of 100
    assert d.counts == (10,) and d.batch_tau == 5 and d.n_batches == 10
    assert d.ess == 50 and d.run_tau == 50 and not d.batches_short
    d = an.batch_design([x], tau_int=30.0)                 # run of 33 tau_int: flagged
    assert d.counts == (6,) and d.batches_short
    d = an.batch_design([x], tau_int=200.0)                # too short for 2 batches of 5 tau_int
    assert d.counts == (2,) and d.batch_tau == 2.5 and d.batches_short
    d = an.batch_design([x, x[:7], x[:1], []], tau_int=math.nan)   # nan: n_batches as given
    assert d.counts == (20, 7, 1) and d.sizes == (1000, 7, 1) and not d.batches_short
    assert math.isnan(d.ess) and math.isnan(d.batch_tau)
    with pytest.raises(ValueError):
        an.batch_design([x], n_batches=1)
    with pytest.raises(ValueError):
        an.batch_design([[]])


def test_batch_design_needs_no_scipy():
    """`granclog info FOLDER` flags short batches without importing scipy."""
    code = ("import sys; import numpy as np; from granclog.analysis import batch_design; "
            "d = batch_design([np.random.default_rng(0).normal(size=1000)]); "
            "print('OK', d.n_batches, 'scipy' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(),
                       timeout=120)
    assert "OK 20 False" in p.stdout, p.stdout + p.stderr


def test_runs_mean_ci_takes_tau_int():
    x = ar1(1, 3000, 100, seed=3)[0]
    est = an.runs_mean_ci([x])
    assert est == an.runs_mean_ci([x], tau_int=an.integrated_autocorr_time(x))
    assert est != an.runs_mean_ci([x], tau_int=1.0)


# ---------------------------------------------------------------- outflow_stats

def test_outflow_stats():
    k = np.random.default_rng(21).geometric(0.4, 5000)     # P(k) = 0.4 * 0.6^(k-1)
    s = an.outflow_stats(k)
    assert s.mean_lo < 2.5 < s.mean_hi          # mean of geometric = 1/(1-q)
    assert abs(s.p1 - 0.4) < 4 * s.p1_err
    assert s.method == "batch means" and s.run_means == (pytest.approx(k.mean()),)
    assert s.n_batches == 20 and not s.batches_short
    assert (s.mean, s.mean_lo, s.mean_hi, s.mean_err, s.method) == an.runs_mean_ci([k])
    s2 = an.outflow_stats([k[:2500], k[2500:]])
    assert s2.mean == pytest.approx(k.mean()) and len(s2.run_means) == 2
    assert s2.n_batches == 40 and s2.batch_len == 125
    with pytest.raises(ValueError):
        an.outflow_stats([1.0])


def test_outflow_stats_reports_tau_and_short_batches():
    rng = np.random.default_rng(2)
    slow = np.repeat(rng.integers(1, 10, 40), 250)      # levels kept for 250 avalanches
    st = an.outflow_stats(slow)
    assert st.tau_int > 100 and st.n_batches < 20 and st.batch_tau >= an.MIN_BATCH_TAU
    assert st.batch_len == pytest.approx(slow.size / st.n_batches)
    assert st.batches_short                             # 40 levels: a run of < 50 tau_int
    assert st.ess == pytest.approx(slow.size / st.tau_int)
    fast = rng.integers(1, 10, 10_000)
    st = an.outflow_stats(fast)
    assert st.tau_int == pytest.approx(1.0, abs=0.2) and not st.batches_short
    assert st.n_batches == 20 and st.batch_len == 500


def test_between_runs_interval_sees_a_quenched_offset():
    """Five runs, each iid around its own mean (offsets of sd 0.1, invisible
    inside a run): the interval comes from the scatter of the run means and
    covers the grand mean about 95% of the time; batch means alone would not."""
    rng = np.random.default_rng(6)
    hit = hit_batches_only = 0
    trials = 200
    for _ in range(trials):
        runs = [rng.normal(rng.normal(0, 0.1), 1.0, 4000) for _ in range(5)]
        m, lo, hi, se, method = an.runs_mean_ci(runs)
        assert method == "between runs"
        hit += lo < 0.0 < hi
        _, blo, bhi, _, _ = an.runs_mean_ci([np.concatenate(runs)])
        hit_batches_only += blo < 0.0 < bhi
    assert 0.88 < hit / trials
    assert hit_batches_only / trials < 0.8
    with pytest.raises(ValueError):
        an.runs_mean_ci([np.array([1.0])])
