"""Contact-angle distributions: peak heights, widths and distances.

:func:`contact_angle_summary` finds the peaks of ``P(phi)`` at the nominal
angles of a triangular packing (0, 60, ..., 300 deg); :func:`l1_distance`
compares two histograms.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

__all__ = ["NOMINAL_PEAKS_DEG", "PeakInfo", "AngleSummary", "contact_angle_summary", "l1_distance"]


NOMINAL_PEAKS_DEG = (0.0, 60.0, 120.0, 180.0, 240.0, 300.0)


@dataclass(frozen=True)
class PeakInfo:
    """One peak of a contact-angle distribution (:func:`contact_angle_summary`).

    Attributes
    ----------
    nominal_deg : float
        The nominal angle (0, 60, ...).
    at_deg : float
        Centre of the highest bin within the window.
    height : float
        P of that bin (distribution normalised to sum 1).
    fwhm_deg : float
        Full width at half height above the baseline; nan if unresolved.
    contrast : float
        Height over the uniform level ``bin_deg/360``.
    mass : float
        Sum of P over the bins whose centres lie within one bin width.
    """

    nominal_deg: float   # 0, 60, ...
    at_deg: float        # centre of the highest bin within the window
    height: float        # P of that bin (distribution normalised to sum 1)
    fwhm_deg: float      # full width at half height above the baseline; nan if unresolved
    contrast: float      # height / uniform level (bin_deg/360)
    mass: float          # sum of P over the bins whose centres lie within one bin width


@dataclass(frozen=True)
class AngleSummary:
    """Peaks of a contact-angle histogram (:func:`contact_angle_summary`).

    Attributes
    ----------
    bin_deg : float
        Bin width in degrees.
    p : ndarray
        The distribution, normalised to sum 1.
    centres_deg : ndarray
        Bin centres in [0, 360).
    n_contacts : int
        The histogram's total count (as an int).
    baseline : float
        Median of ``p``.
    uniform : float
        Level of a uniform distribution, ``bin_deg/360``.
    peaks : tuple of PeakInfo
        One per nominal angle.
    """

    bin_deg: float
    p: np.ndarray = field(repr=False)   # normalised distribution
    centres_deg: np.ndarray = field(repr=False)
    n_contacts: int
    baseline: float                     # median of p
    uniform: float                      # bin_deg / 360
    peaks: tuple

    def table(self) -> list[dict]:
        """The peaks as a list of plain dicts (one per :class:`PeakInfo`)."""
        return [asdict(pk) for pk in self.peaks]


def l1_distance(p, q) -> float:
    """L1 distance ``sum |p - q|`` of two histograms, each normalised to sum 1.

    Parameters
    ----------
    p, q : array_like
        Histograms of the same shape.

    Returns
    -------
    float
        In [0, 2].

    Raises
    ------
    ValueError
        The shapes differ.
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    if p.shape != q.shape:
        raise ValueError("histograms differ in shape")
    return float(np.abs(p / p.sum() - q / q.sum()).sum())


def _fwhm_periodic(p, i0, level, bin_deg, max_half_bins):
    """Width at ``level`` around bin ``i0`` of a periodic histogram (linear interp.)."""
    n = p.size
    h = p[i0]
    if h <= level:
        return float("nan")

    def walk(sign):
        for k in range(1, max_half_bins + 1):
            v = p[(i0 + sign * k) % n]
            if v <= level:
                prev = p[(i0 + sign * (k - 1)) % n]
                return (k - 1) + (prev - level) / (prev - v)
        return None

    left, right = walk(-1), walk(+1)
    if left is None or right is None:
        return float("nan")
    return float((left + right) * bin_deg)


def contact_angle_summary(counts, bin_deg: float, window_deg: float | None = None,
                          peaks=NOMINAL_PEAKS_DEG, start_deg: float = 0.0) -> AngleSummary:
    """Peak heights and widths of a contact-angle histogram ``P(phi)``.

    ``counts[i]`` counts the angles in ``[start + i bin_deg, start + (i+1)
    bin_deg)`` (``start_deg`` is -bin_deg/2 for the engine's histograms (bins centred on multiples of the width); use it for
    histograms rebinned with an offset, see :func:`rebin`). The
    distribution is normalised to sum 1. For each nominal angle (0, 60, ...,
    300 deg) the peak is the highest bin whose centre lies within
    ``window_deg`` of it (periodically; default ``max(5 deg, 2 bin_deg)``), so
    a peak split over the two bins next to an exact edge is still found. Its
    FWHM is the full width, interpolated linearly, at half height above the
    baseline (the median of ``P``), searched at most 30 deg to each side; it is
    ``nan`` when the peak does not rise above the baseline or is not resolved.
    ``contrast`` is the height over the uniform level ``bin_deg/360``.
    ``mass`` sums ``P`` over the bins whose centres lie within one bin width
    of the nominal angle: contacts at exactly 60 deg fall on a bin edge and are
    split between the two bins beside it by rounding, which halves the
    height of the highest bin but not the mass.

    Parameters
    ----------
    counts : array_like
        Counts per bin, covering 360 deg in bins of ``bin_deg``.
    bin_deg : float
        Bin width in degrees.
    window_deg : float, optional
        Half-width of the window searched around each nominal angle.
    peaks : sequence of float
        Nominal angles in degrees.
    start_deg : float
        Lower edge of bin 0.

    Returns
    -------
    AngleSummary

    Raises
    ------
    ValueError
        The bins do not cover 360 deg, or the histogram is empty.
    """
    c = np.asarray(counts, dtype=float)
    nb = c.size
    if nb == 0 or abs(nb * bin_deg - 360.0) > 1e-6 * 360:
        raise ValueError(f"{nb} bins of {bin_deg} deg do not cover 360 deg")
    tot = c.sum()
    if tot <= 0:
        raise ValueError("empty contact-angle histogram")
    p = c / tot
    centres = (start_deg + (np.arange(nb) + 0.5) * bin_deg) % 360.0
    if window_deg is None:
        window_deg = max(5.0, 2.0 * bin_deg)
    baseline = float(np.median(p))
    uniform = bin_deg / 360.0
    out = []
    for a in peaks:
        d = np.abs((centres - a + 180.0) % 360.0 - 180.0)
        idx = np.flatnonzero(d <= window_deg)
        i0 = int(idx[np.argmax(p[idx])])
        h = float(p[i0])
        level = baseline + 0.5 * (h - baseline)
        w = _fwhm_periodic(p, i0, level, bin_deg, max(1, int(round(30.0 / bin_deg))))
        mass = float(p[d <= bin_deg * (1 + 1e-9)].sum())
        out.append(PeakInfo(float(a), float(centres[i0]), h, w, h / uniform, mass))
    return AngleSummary(bin_deg=float(bin_deg), p=p, centres_deg=centres, n_contacts=int(tot),
                        baseline=baseline, uniform=uniform, peaks=tuple(out))
