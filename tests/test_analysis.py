"""Tests of granclog.analysis on synthetic samples with a known law (intervals of
correlated series: tests/test_intervals.py)."""

import math

import numpy as np
import pytest
from scipy import special, stats

from granclog import analysis as an
from granclog.analysis.tails import _verdict


# ---------------------------------------------------------------- generators

def discrete_power_law(alpha, n, seed, xmin=1, kmax=200_000):
    """Exact inverse-transform sampling of P(k) = k^-alpha / zeta(alpha, xmin)."""
    rng = np.random.default_rng(seed)
    ks = np.arange(xmin, kmax + 1)
    ccdf = special.zeta(alpha, ks) / special.zeta(alpha, xmin)   # P(K >= k)
    u = rng.random(n)
    # K = largest k with P(K >= k) >= u
    i = np.searchsorted(-ccdf, -u, side="right") - 1
    return ks[np.clip(i, 0, ks.size - 1)]


def geometric(q, n, seed):
    """P(k) = (1-q) q^(k-1), k >= 1: rate lam = -ln q."""
    return np.random.default_rng(seed).geometric(1 - q, n)


# ---------------------------------------------------------------- densities

def test_discrete_density_matches_pmf_and_integrates():
    q = 0.7
    k = geometric(q, 50_000, 1)
    c, d, n = an.log_binned_density(k, bins_per_decade=10)
    assert n.sum() == k.size
    # bins are integer ranges; width = number of integers, so sum(d*width) = 1
    width = n / (d * k.size)
    assert np.allclose(width[n > 0], np.round(width[n > 0]))
    assert np.isclose(np.sum(d * width), 1.0)
    # first bins are single integers: density is the pmf there
    pmf = (1 - q) * q ** (c[:3] - 1)
    assert np.allclose(c[:3], [1, 2, 3])
    se = np.sqrt(pmf * (1 - pmf) / k.size)
    assert np.all(np.abs(d[:3] - pmf) < 4 * se)


def test_discrete_wide_bins_count_integers():
    # every integer 1..1000 once: the density per integer is exactly 1/1000
    k = np.arange(1, 1001)
    c, d, n = an.log_binned_density(k, bins_per_decade=5)
    assert np.allclose(d, 1 / 1000)
    assert n.sum() == 1000


def test_continuous_density_bin_probabilities():
    rng = np.random.default_rng(2)
    x = rng.exponential(2.0, 40_000)
    c, d, n = an.log_binned_density(x, bins_per_decade=8, discrete=False)
    lo = x.min() * 10 ** (np.arange(c.size) / 8)
    hi = lo * 10 ** (1 / 8)
    hi[-1] = max(hi[-1], x.max())
    prob = stats.expon(scale=2).cdf(hi) - stats.expon(scale=2).cdf(lo)
    # renormalise by the mass above the smallest sample
    prob /= stats.expon(scale=2).sf(x.min())
    got = d * (hi - lo)
    se = np.sqrt(prob * (1 - prob) / x.size) + 1e-12
    ok = prob * x.size > 20
    assert np.all(np.abs(got[ok] - prob[ok]) < 5 * se[ok])
    assert np.isclose(got.sum(), 1.0)


def test_density_normalisation_with_xmin_and_nonpositive():
    x = np.array([0, 0, 1, 2, 3, 4, 5, 6, 7, 8])
    c, d, n = an.log_binned_density(x, xmin=3)
    width = np.where(n > 0, n / np.where(d > 0, d * x.size, 1), 0)
    assert n.sum() == 6
    assert np.isclose(np.sum(d * width), 0.6)


def test_density_from_histogram():
    edges = np.geomspace(1e-6, 1.0, 31)
    rng = np.random.default_rng(3)
    s = 10 ** rng.uniform(-6, 0, 100_000)        # log-uniform: P(s) ~ 1/s
    counts, _ = np.histogram(s, edges)
    c, d, n = an.density_from_histogram(edges, counts)
    assert np.isclose(np.sum(d * np.diff(edges)), 1.0)
    assert np.all(n == counts)
    f = an.fit_loglog_slope(c, d, (1e-6, 1), counts=n)
    assert abs(f.slope + 1) < 3 * f.slope_err + 1e-3
    zeros = 25_000
    _, d2, _ = an.density_from_histogram(edges, counts, total=counts.sum() + zeros)
    assert np.isclose(np.sum(d2 * np.diff(edges)), 1 - zeros / (counts.sum() + zeros))
    with pytest.raises(ValueError):
        an.density_from_histogram(edges[:-1], counts)


def test_histogram_quantile_matches_the_samples():
    """Log-uniform inside log bins: the interpolated quantile is the sample
    quantile to within the sampling error, from the tails to the median; the
    ends are the first and last non-empty edges; an empty histogram is NaN."""
    edges = np.geomspace(1e-7, 10.0, 81)
    rng = np.random.default_rng(5)
    s = 10 ** rng.uniform(-6, 0, 200_000)
    counts, _ = np.histogram(s, edges)
    for q in (0.001, 0.01, 0.1, 0.5, 0.9):
        assert an.histogram_quantile(edges, counts, q) == pytest.approx(np.quantile(s, q), rel=0.02)
    e, c = np.array([0.0, 1.0, 10.0, 100.0, 1000.0]), np.array([0, 0, 10, 10])
    assert an.histogram_quantile(e, c, 0.0) == 10.0
    assert an.histogram_quantile(e, c, 0.5) == pytest.approx(100.0)
    assert an.histogram_quantile(e, c, 0.25) == pytest.approx(math.sqrt(10 * 100))
    assert an.histogram_quantile(e, c, 1.0) == pytest.approx(1000.0)
    assert an.histogram_quantile(np.array([0.0, 2.0]), np.array([4]), 0.25) == pytest.approx(0.5)
    assert math.isnan(an.histogram_quantile(e, np.zeros(4), 0.5))
    with pytest.raises(ValueError):
        an.histogram_quantile(e, c, 1.5)
    with pytest.raises(ValueError):
        an.histogram_quantile(e[:-1], c, 0.5)


# ---------------------------------------------------------------- tail fits

@pytest.mark.parametrize("seed", [0, 1])
def test_fit_tail_discrete_power_law_fixed_xmin(seed):
    k = discrete_power_law(2.5, 20_000, seed)
    f = an.fit_tail(k, discrete=True, xmin=1)
    assert f.xmin == 1 and f.xmin_fixed and f.n_tail == k.size
    assert abs(f.alpha - 2.5) < 3 * f.alpha_err
    assert f.R > 0 and f.p < 0.1
    assert f.verdict == "power law favoured"


def test_tail_jackknife_matches_ml_for_independent_and_grows_with_correlation():
    """iid samples: the batch jackknife agrees with the ML error; each sample
    repeated 9 times in a row (correlation time 9): it is about 3x larger."""
    k = discrete_power_law(3.0, 4000, 2)
    f = an.fit_tail(k, xmin=1)
    jk = an.tail_alpha_jackknife(k, 1)
    assert 0.6 < jk / f.alpha_err < 1.6
    kk = np.repeat(k, 9)
    f9 = an.fit_tail(kk, xmin=1)
    assert f9.alpha == pytest.approx(f.alpha)
    jk9 = an.tail_alpha_jackknife(kk, 1)
    assert 2.0 < jk9 / f9.alpha_err < 4.5


def test_fit_tail_steep_power_law_not_capped():
    # powerlaw's default alpha range [0, 3] would return 3.0 here
    k = discrete_power_law(3.6, 30_000, 4)
    f = an.fit_tail(k, discrete=True, xmin=1)
    assert abs(f.alpha - 3.6) < 3 * f.alpha_err
    assert f.alpha > 3.2


def test_fit_tail_discrete_power_law_estimated_xmin():
    k = discrete_power_law(2.2, 20_000, 5)
    f = an.fit_tail(k, discrete=True)
    assert not f.xmin_fixed
    assert abs(f.alpha - 2.2) < 3 * f.alpha_err
    assert f.verdict == "power law favoured"


def test_fit_tail_geometric_rate_and_verdict():
    q = 0.8
    k = geometric(q, 20_000, 7)
    f = an.fit_tail(k, discrete=True, xmin=1)
    lam = -math.log(q)
    assert abs(f.lam - lam) < 3 * f.lam_err
    assert f.R < 0 and f.p < 0.1
    assert f.verdict == "exponential favoured"


def test_fit_tail_discrete_exponential_is_geometric():
    # with discrete=True the alternative must be the geometric law: its MLE
    # rate at xmin=1 is -ln(m/(1+m)) with m the mean excess over xmin.
    k = geometric(0.5, 5_000, 11)
    f = an.fit_tail(k, discrete=True, xmin=1)
    m = np.mean(k - 1)
    assert math.isclose(f.lam, -math.log(m / (1 + m)), rel_tol=2e-3)
    # the continuous exponential MLE would be 1/mean(k - xmin), clearly different
    assert not math.isclose(f.lam, 1 / m, rel_tol=0.05)


def test_fit_tail_continuous():
    rng = np.random.default_rng(4)
    x = (1 - rng.random(20_000)) ** (-1 / 1.5)       # Pareto alpha = 2.5, xmin = 1
    f = an.fit_tail(x, discrete=False, xmin=1.0)
    assert abs(f.alpha - 2.5) < 3 * f.alpha_err
    assert f.verdict == "power law favoured"
    e = rng.exponential(1.0, 20_000) + 1.0
    g = an.fit_tail(e, discrete=False, xmin=1.0)
    assert abs(g.lam - 1.0) < 3 * g.lam_err
    assert g.verdict == "exponential favoured"


def test_fit_tail_cannot_tell_on_tiny_sample():
    k = discrete_power_law(2.5, 60, 3)
    f = an.fit_tail(k, discrete=True, xmin=1)
    assert f.verdict in {"cannot tell", "power law favoured"}
    assert _verdict(1.0, 0.5) == "cannot tell"
    assert _verdict(-2.0, 0.01) == "exponential favoured"


def test_fit_tail_rejects_non_integers():
    with pytest.raises(ValueError):
        an.fit_tail(np.linspace(1.1, 9.3, 50), discrete=True)


def test_fit_tail_is_quiet(capsys):
    an.fit_tail(discrete_power_law(2.5, 2000, 9), discrete=True)
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""


# ---------------------------------------------------------------- lines and laws

def test_fit_linear_weighted_recovers_truth():
    rng = np.random.default_rng(5)
    x = np.linspace(1, 3, 8)
    err = np.full_like(x, 0.05)
    y = 1.6 * x + 0.3 + rng.normal(0, err)
    f = an.fit_linear(x, y, err)
    assert abs(f.slope - 1.6) < 3 * f.slope_err
    assert abs(f.intercept - 0.3) < 3 * f.intercept_err
    assert f.weighted and f.dof == 6
    g = an.fit_linear(x, y)
    assert abs(g.slope - 1.6) < 4 * g.slope_err


def test_fit_loglog_slope():
    rng = np.random.default_rng(6)
    c = np.geomspace(1e-5, 1, 40)
    d = 3 * c ** -1.3 * np.exp(rng.normal(0, 0.05, c.size))
    f = an.fit_loglog_slope(c, d, (1e-4, 1e-1))
    assert abs(f.slope + 1.3) < 3 * f.slope_err
    assert f.n == np.sum((c >= 1e-4) & (c <= 1e-1))
    with pytest.raises(ValueError):
        an.fit_loglog_slope(c, d, (2, 3))


def test_fit_mean_outflow_recovers_alpha_and_coverage():
    x = np.array([0.75, 1, 1.25, 1.5, 2]) / (1 / math.sqrt(2))
    truth = 2.0 * np.exp(0.7 * (x - 1))
    inside = 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        err = 0.04 * truth
        y = truth + rng.normal(0, err)
        f = an.fit_mean_outflow(x, y, err)
        inside += abs(f.alpha - 0.7) < f.alpha_err
        assert abs(f.alpha - 0.7) < 4 * f.alpha_err
        assert abs(f.A - 2.0) < 4 * f.A_err
    # 1-sigma coverage is 68%; allow for 40 trials
    assert 0.45 < inside / 40 < 0.9


@pytest.mark.parametrize("law, truth", [
    ("paper", {"A": 1.3, "alpha": 0.8}),
    ("area", {"A": 0.95, "C": 0.28}),
    ("divergence", {"A": 5.0, "xc": 3.5, "gamma": 1.6}),
])
def test_fit_mean_law_recovers_parameters(law, truth):
    x = np.array([0.75, 1, 1.25, 1.5, 1.75, 2]) / (1 / math.sqrt(2))
    model = an.MEAN_LAWS[law][2]
    y0 = model(x, *truth.values())
    inside = {k: 0 for k in truth}
    for seed in range(30):
        rng = np.random.default_rng(seed)
        err = 0.02 * y0
        f = an.fit_mean_law(x, y0 + rng.normal(0, err), err, law)
        assert f.dof == x.size - len(truth)
        for k, v in truth.items():
            assert abs(f.params[k] - v) < 4 * f.errors[k], (k, f.params, f.errors)
            inside[k] += abs(f.params[k] - v) < f.errors[k]
        assert np.allclose(f(x), model(x, *f.params.values()))
    # 1-sigma coverage is 68%; allow for 30 trials
    assert all(0.4 < n / 30 < 0.95 for n in inside.values()), inside


def test_fit_mean_law_tells_the_laws_apart():
    """Data made by the area law are fitted far worse by the paper's exponential."""
    x = np.array([0.75, 1, 1.25, 1.5, 2]) / (1 / math.sqrt(2))
    y = 0.97 * np.exp(0.28 * x * x)
    err = 0.01 * y
    area = an.fit_mean_law(x, y, err, "area")
    paper = an.fit_mean_law(x, y, err, "paper")
    assert area.chi2 < 1e-6 < 50 < paper.chi2
    with pytest.raises(ValueError):
        an.fit_mean_law(x, y, err, "nope")
    with pytest.raises(ValueError):
        an.fit_mean_law(x[:2], y[:2], err[:2], "divergence")


def test_extrapolate_finite_size():
    L = np.array([20, 40, 80, 160.0])
    errs = np.array([0.02, 0.015, 0.012, 0.01])
    rng = np.random.default_rng(8)
    s = 0.97 - 0.9 * L ** -0.5 + rng.normal(0, errs)
    f = an.extrapolate_finite_size(L, s, errs, power=-0.5)
    assert abs(f.value - 0.97) < 3 * f.value_err
    assert abs(f.fit.slope + 0.9) < 3 * f.fit.slope_err
    assert np.isclose(f(np.inf), f.value)
    with pytest.raises(ValueError):
        an.extrapolate_finite_size(L, s, errs, power=0.5)


# ---------------------------------------------------------------- contact angles

def _peaked_counts(bin_deg, sigma_deg, heights, n=2_000_000, background=0.2, seed=0):
    rng = np.random.default_rng(seed)
    angles = [rng.uniform(0, 360, int(background * n))]
    centres = np.array([0, 60, 120, 180, 240, 300.0])
    w = np.asarray(heights, float)
    m = rng.multinomial(int((1 - background) * n), w / w.sum())
    for a, k in zip(centres, m):
        angles.append((a + rng.normal(0, sigma_deg, k)) % 360)
    return np.histogram(np.concatenate(angles), bins=np.arange(0, 360 + bin_deg, bin_deg))[0]


def test_contact_angle_summary_peaks_and_widths():
    counts = _peaked_counts(1.0, 3.0, [1, 4, 4, 1, 4, 4])
    s = an.contact_angle_summary(counts, 1.0)
    assert np.isclose(s.p.sum(), 1.0)
    assert [pk.nominal_deg for pk in s.peaks] == [0, 60, 120, 180, 240, 300]
    big = [pk for pk in s.peaks if pk.nominal_deg % 180 != 0]
    small = [pk for pk in s.peaks if pk.nominal_deg % 180 == 0]
    assert min(p.height for p in big) > 2 * max(p.height for p in small)
    for pk in big:
        assert abs(pk.at_deg - pk.nominal_deg) <= 1.0
        assert abs(pk.fwhm_deg - 2.3548 * 3.0) < 1.2      # Gaussian FWHM, bin-limited
    # 0 deg peak wraps around 360
    assert np.isfinite(s.peaks[0].fwhm_deg)


def test_rebin_and_l1():
    counts = _peaked_counts(1.0, 3.0, [1, 4, 4, 1, 4, 4], n=200_000)
    r5 = an.rebin(counts, 5)
    assert r5.size == 72 and r5.sum() == counts.sum()
    s1 = an.contact_angle_summary(counts, 1.0)
    s5 = an.contact_angle_summary(r5, 5.0)
    # coarser bins collect more mass per bin
    assert s5.peaks[1].height > s1.peaks[1].height
    assert np.isclose(s5.uniform, 5 / 360)
    flat = np.full(360, 10)
    assert an.l1_distance(flat, flat) == 0
    assert 0.5 < an.l1_distance(counts, flat) <= 2
    with pytest.raises(ValueError):
        an.rebin(counts, 7)
    with pytest.raises(ValueError):
        an.contact_angle_summary(counts[:-1], 1.0)


def test_flat_angles_have_no_fwhm():
    flat = np.random.default_rng(1).multinomial(1_000_000, np.full(360, 1 / 360))
    s = an.contact_angle_summary(flat, 1.0)
    assert all(abs(pk.contrast - 1) < 0.2 for pk in s.peaks)


# ---------------------------------------------------------------- properties

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def _widths_discrete(c, d, n, total):
    m = n > 0
    return n[m] / (d[m] * total)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(1, 10 ** 6), min_size=1, max_size=300), st.integers(1, 20))
def test_property_discrete_density_normalised(values, bpd):
    k = np.array(values)
    c, d, n = an.log_binned_density(k, bins_per_decade=bpd)
    assert n.sum() == k.size
    w = _widths_discrete(c, d, n, k.size)
    assert np.allclose(w, np.round(w)) and np.all(w >= 1)      # integer widths
    assert np.isclose(np.sum(d[n > 0] * w), 1.0)
    assert np.all(np.diff(c) > 0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(1e-9, 1e9), min_size=2, max_size=300), st.integers(1, 20))
def test_property_continuous_density_normalised(values, bpd):
    x = np.array(values) * 1.0000001   # not integer-valued in general
    c, d, n = an.log_binned_density(x, bins_per_decade=bpd, discrete=False)
    assert n.sum() == x.size
    assert np.all(d >= 0) and np.all(np.diff(c) > 0)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 1000), min_size=72, max_size=72), st.integers(0, 4))
def test_property_rebin_keeps_total(counts, offset):
    c = np.array(counts)
    r = an.rebin(c, 3, offset=offset)
    assert r.sum() == c.sum() and r.size == 24
