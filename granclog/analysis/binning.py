"""Log-binned densities of raw samples and of accumulated histograms.

:func:`log_binned_density` bins raw samples (integer-aware for discrete data
such as the outflow ``rho``); :func:`density_from_histogram` normalises the
histograms the engine accumulates (``disp_s/x/y``) and
:func:`histogram_quantile` reads their quantiles; :func:`rebin` sums groups
of adjacent bins (e.g. of a contact-angle histogram).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["log_binned_density", "density_from_histogram", "histogram_quantile", "rebin"]


def is_integer_valued(x: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(x)) and np.all(x == np.round(x)))


def log_binned_density(samples, bins_per_decade: int = 10, xmin=None,
                       discrete: bool | None = None):
    """Log-binned probability density of positive samples.

    Parameters
    ----------
    samples : array_like
        1-D samples. Values ``<= 0`` (and non-finite ones) cannot sit on a log
        axis; they are left out of the bins but still count in the total, so
        that ``sum(density * width)`` is the fraction of samples that fall in
        the bins.
    bins_per_decade : int
        Number of logarithmic bins per factor 10.
    xmin : float, optional
        Lower edge of the first bin; default the smallest positive sample.
        Samples below ``xmin`` are left out of the bins (but counted in the
        total, as above).
    discrete : bool, optional
        Integer data (e.g. ``rho``). Default: detected (all samples integers).
        For discrete data the edges are integers and the bin *width* is the
        number of integers the bin holds, so the density is the probability
        mass per integer, ``P(k)``, directly comparable to a pmf. Narrow bins
        that would hold no integer are merged away, and the last bin ends at
        the largest sample.

    Returns
    -------
    centres : ndarray
        Geometric centre of each bin (for discrete bins: the geometric mean of
        the first and last integer in the bin, so a one-integer bin is centred
        on that integer).
    density : ndarray
        ``counts / (n_total * width)``.
    counts : ndarray of int
        Number of samples in each bin. Bins can be empty (density 0).

    Raises
    ------
    ValueError
        ``bins_per_decade <= 0``, no samples, no positive finite sample, or
        ``xmin <= 0``.
    """
    x = np.asarray(samples, dtype=float).ravel()
    if bins_per_decade <= 0:
        raise ValueError("bins_per_decade must be positive")
    n_total = x.size
    if n_total == 0:
        raise ValueError("no samples")
    pos = x[np.isfinite(x) & (x > 0)]
    if pos.size == 0:
        raise ValueError("no positive samples to bin")
    if discrete is None:
        discrete = is_integer_valued(pos)
    lo = float(pos.min()) if xmin is None else float(xmin)
    if lo <= 0:
        raise ValueError("xmin must be positive")
    hi = float(pos.max())
    if discrete:
        lo = math.ceil(lo)
        hi = math.floor(hi)
        ndec = max(math.log10((hi + 1) / lo), 0.0)
        nb = max(int(math.ceil(ndec * bins_per_decade)), 1)
        edges = np.unique(np.ceil(lo * 10.0 ** (np.arange(nb + 1) / bins_per_decade)))
        # the last bin ends at the largest sample: its width counts only the
        # integers up to the data maximum
        edges = np.append(edges[edges < hi + 1], hi + 1)
        # integer bin [e_i, e_{i+1}) holds e_i ... e_{i+1}-1
        width = np.diff(edges)
        centres = np.sqrt(edges[:-1] * (edges[1:] - 1))
        counts, _ = np.histogram(pos, bins=edges - 0.5)
    else:
        ndec = max(math.log10(hi / lo), 0.0)
        nb = max(int(math.ceil(ndec * bins_per_decade)), 1)
        edges = lo * 10.0 ** (np.arange(nb + 1) / bins_per_decade)
        edges[-1] = max(edges[-1], hi * (1 + 1e-12))
        width = np.diff(edges)
        centres = np.sqrt(edges[:-1] * edges[1:])
        counts, _ = np.histogram(pos, bins=edges)
    density = counts / (n_total * width)
    return centres, density, counts.astype(np.int64)


def density_from_histogram(edges, counts, total=None):
    """Density from pre-accumulated histogram counts.

    Parameters
    ----------
    edges : array_like, shape (nb+1,)
        Bin edges (log-spaced for the engine's displacement histograms).
    counts : array_like, shape (nb,)
        Counts per bin.
    total : int, optional
        Normalisation. Default ``counts.sum()``, so that
        ``sum(density * width) == 1``. Pass ``counts.sum() + zeros`` (e.g. the
        engine's ``disp_zero``) to normalise over all displacements, exact zeros
        included, which then integrate to ``1 - zeros/total``.

    Returns
    -------
    centres, density, counts : ndarray
        Geometric bin centres (arithmetic if an edge is 0), density
        ``counts / (total * width)``, and the counts as int64.

    Raises
    ------
    ValueError
        Shapes that do not match, edges that do not increase strictly,
        negative counts, or a total that is not positive.
    """
    e = np.asarray(edges, dtype=float)
    c = np.asarray(counts)
    if e.ndim != 1 or c.ndim != 1 or e.size != c.size + 1:
        raise ValueError(f"edges ({e.shape}) must have one more entry than counts ({c.shape})")
    if np.any(np.diff(e) <= 0):
        raise ValueError("edges must increase strictly")
    if np.any(c < 0):
        raise ValueError("counts must be non-negative")
    tot = float(c.sum()) if total is None else float(total)
    if tot <= 0:
        raise ValueError("total must be positive (empty histogram?)")
    width = np.diff(e)
    with np.errstate(invalid="ignore"):
        centres = np.where(e[:-1] > 0, np.sqrt(np.abs(e[:-1] * e[1:])), 0.5 * (e[:-1] + e[1:]))
    return centres, c / (tot * width), c.astype(np.int64)


def histogram_quantile(edges, counts, q: float) -> float:
    """The ``q`` quantile of the samples of a histogram, interpolated inside its bin.

    Inside a bin the samples are taken as spread uniformly in ``log x`` (the
    engine's displacement bins are log-spaced), so the quantile is
    interpolated geometrically between the bin's edges (linearly when an edge
    is not positive).

    Parameters
    ----------
    edges : array_like, shape (nb+1,)
        Increasing bin edges.
    counts : array_like, shape (nb,)
        Non-negative counts per bin.
    q : float
        In ``[0, 1]``.

    Returns
    -------
    float
        NaN for an empty histogram.

    Raises
    ------
    ValueError
        Shapes that do not match, or ``q`` outside ``[0, 1]``.
    """
    e = np.asarray(edges, dtype=float)
    c = np.asarray(counts, dtype=float)
    if e.ndim != 1 or c.ndim != 1 or e.size != c.size + 1:
        raise ValueError(f"edges ({e.shape}) must have one more entry than counts ({c.shape})")
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"q = {q} is not in [0, 1]")
    total = c.sum()
    if total <= 0:
        return float("nan")
    cum = np.concatenate(([0.0], np.cumsum(c)))
    target = q * total
    k = int(np.argmax((cum[1:] >= target) & (c > 0)))  # the first non-empty bin that reaches it
    f = (target - cum[k]) / c[k]
    lo, hi = e[k], e[k + 1]
    if lo > 0:
        return float(lo * (hi / lo) ** f)
    return float(lo + f * (hi - lo))


def rebin(counts, factor: int, offset: int = 0):
    """Sum groups of ``factor`` adjacent bins (e.g. 1 deg -> 5 deg with 5).

    With ``offset`` the groups start ``offset`` bins earlier, periodically:
    group ``k`` sums bins ``k*factor - offset ... k*factor - offset + factor - 1``
    (indices modulo the length). For angle histograms in ``[i b, (i+1) b)``
    bins, ``rebin(c, 5, offset=2)`` gives 5-bin groups ``[5k-2, 5k+3)`` whose
    centres sit half a fine bin from the multiples of 5: a peak at exactly 60 deg
    is then not split between two coarse bins.

    Parameters
    ----------
    counts : array_like
        1-D histogram, its length a multiple of ``factor``.
    factor : int
        Bins per group, >= 1.
    offset : int
        Fine bins by which the groups start earlier (periodic).

    Returns
    -------
    ndarray
        ``len(counts) // factor`` group sums.

    Raises
    ------
    ValueError
        ``factor < 1``, ``counts`` not 1-D, or its length not a multiple of ``factor``.
    """
    c = np.asarray(counts)
    factor = int(factor)
    if factor < 1 or c.ndim != 1 or c.size % factor:
        raise ValueError(f"cannot rebin {c.size} bins by {factor}")
    if offset:
        c = np.roll(c, int(offset))
    return c.reshape(-1, factor).sum(axis=1)
