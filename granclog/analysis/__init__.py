"""Statistical analysis of granclog measurements.

Pure numpy / scipy / powerlaw; no plotting here (see :mod:`granclog.plot`),
and nothing that imports the engine (numba). scipy and powerlaw are imported
inside the functions that use them, so that importing this package (as
``granclog info`` does) stays light.

The public names of the modules below are re-exported here
(``from granclog import analysis as an; an.fit_tail(...)``):

- :mod:`.binning`: log-binned densities of raw samples
  (:func:`log_binned_density`, integer-aware for discrete data such as the
  outflow ``rho``) and of histograms accumulated by the engine
  (:func:`density_from_histogram`, for ``disp_s/x/y``, and their quantiles
  :func:`histogram_quantile`); :func:`rebin`;
- :mod:`.fits`: least-squares lines (:func:`fit_linear`, the slope of a
  log-log density :func:`fit_loglog_slope`) and the finite-size
  extrapolation in ``L**power`` (:func:`extrapolate_finite_size`);
- :mod:`.tails`: maximum-likelihood tail fits with the ``powerlaw`` package
  (Clauset, Shalizi & Newman 2009): power law above ``xmin`` against the
  exponential (geometric for discrete data) alternative, with the normalised
  log-likelihood ratio test (:func:`fit_tail`), and a delete-one-batch
  jackknife of the exponent (:func:`tail_alpha_jackknife`);
- :mod:`.laws`: the exponential law of the mean outflow
  (:func:`fit_mean_outflow`, ``scipy.optimize.curve_fit``) and two
  alternative laws (:func:`fit_mean_law`, :data:`MEAN_LAWS`);
- :mod:`.angles`: contact-angle peak heights and widths
  (:func:`contact_angle_summary`, :func:`l1_distance`);
- :mod:`.intervals`: means of long-correlated series and of independent runs
  (:func:`runs_mean_ci`: batch means at least 5 ``tau_int`` long where the
  runs allow it, :func:`batch_design`, and the scatter between runs; used for
  <rho>, P(1) and arches), the integrated autocorrelation time
  (:func:`integrated_autocorr_time`) and the outflow summary of one hole
  (:func:`outflow_stats`).
"""

from __future__ import annotations

from .angles import NOMINAL_PEAKS_DEG, AngleSummary, PeakInfo, contact_angle_summary, l1_distance
from .binning import density_from_histogram, histogram_quantile, log_binned_density, rebin
from .fits import FiniteSizeFit, LineFit, extrapolate_finite_size, fit_linear, fit_loglog_slope
from .intervals import (
    MIN_BATCH_TAU,
    MIN_RUN_TAU,
    BatchDesign,
    OutflowStats,
    batch_design,
    integrated_autocorr_time,
    outflow_stats,
    runs_mean_ci,
)
from .laws import MEAN_LAWS, ExpLawFit, MeanLawFit, fit_mean_law, fit_mean_outflow
from .tails import ALPHA_RANGE, TailFit, fit_tail, tail_alpha_jackknife

__all__ = [
    "log_binned_density",
    "density_from_histogram",
    "histogram_quantile",
    "rebin",
    "LineFit",
    "fit_linear",
    "fit_loglog_slope",
    "FiniteSizeFit",
    "extrapolate_finite_size",
    "ALPHA_RANGE",
    "TailFit",
    "fit_tail",
    "tail_alpha_jackknife",
    "ExpLawFit",
    "fit_mean_outflow",
    "MEAN_LAWS",
    "MeanLawFit",
    "fit_mean_law",
    "NOMINAL_PEAKS_DEG",
    "PeakInfo",
    "AngleSummary",
    "contact_angle_summary",
    "l1_distance",
    "MIN_BATCH_TAU",
    "MIN_RUN_TAU",
    "integrated_autocorr_time",
    "BatchDesign",
    "batch_design",
    "runs_mean_ci",
    "OutflowStats",
    "outflow_stats",
]
