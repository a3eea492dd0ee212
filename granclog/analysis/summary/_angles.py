"""The numbers of Fig. 2: P(phi) of the initial deposit and of the steady state."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granclog import analysis as an

from ..groups import RunGroup

__all__ = ["AnglePanel", "Angles", "angles"]


@dataclass
class AnglePanel:
    """P(phi) at one bin width.

    Attributes
    ----------
    bin_deg : float
        Bin width (degrees).
    start_deg : float
        Start of bin 0: bin ``k`` covers ``[start + k w, start + (k+1) w)``.
    initial, steady : ndarray or None
        The normalised distributions of the initial deposit and of the steady
        state (None without counts).
    entry : dict
        Its summary.json entry: ``bin_start_deg``, the peak tables
        (:func:`granclog.analysis.contact_angle_summary`) of ``initial`` and
        ``steady``, and their L1 distance ``l1_initial_vs_steady``.
    """

    bin_deg: float
    start_deg: float
    initial: np.ndarray | None
    steady: np.ndarray | None
    entry: dict

    @property
    def centres(self) -> np.ndarray:
        """Bin centres in [0, 360) degrees, in bin order."""
        n = len(self.steady if self.steady is not None else self.initial)
        return (self.start_deg + (np.arange(n) + 0.5) * self.bin_deg) % 360.0


@dataclass
class Angles:
    """The contact angles of one group.

    Attributes
    ----------
    group : RunGroup
    panels : list of AnglePanel
        At the stored bin width and, when it divides 5 deg, rebinned to 5-deg
        bins centred on the multiples of 5.
    samples : int
        Configurations averaged in the steady state.
    """

    group: RunGroup
    panels: list
    samples: int

    def summary(self) -> dict:
        """The summary.json entry: one per panel, keyed ``"<bin>deg"``."""
        return {f"{p.bin_deg:g}deg": p.entry for p in self.panels}


def _normalised(counts, factor, offset):
    if counts is None:
        return None
    p = an.rebin(counts, factor, offset=offset)
    return p / p.sum()


def _panel(init, steady, fine_deg, factor, bin_deg, offset):
    start = -(offset + 0.5) * fine_deg    # engine bins are centred on multiples of fine_deg
    pi, ps = _normalised(init, factor, offset), _normalised(steady, factor, offset)
    entry = {"bin_start_deg": start}
    for lab, p in (("initial", pi), ("steady", ps)):
        if p is not None:
            s = an.contact_angle_summary(p, bin_deg, start_deg=start)
            entry[lab] = {"baseline": s.baseline, "uniform": s.uniform, "peaks": s.table()}
    if pi is not None and ps is not None:
        entry["l1_initial_vs_steady"] = an.l1_distance(pi, ps)
    return AnglePanel(bin_deg, start, pi, ps, entry)


def angles(group: RunGroup) -> Angles | None:
    """The numbers of Fig. 2 for one group (histograms summed over its runs).

    Parameters
    ----------
    group : RunGroup
        Its ``angles_initial`` and steady-state ``angles`` histograms are used.

    Returns
    -------
    Angles or None
        None when neither histogram holds counts.
    """
    init = group.hist_sum("angles_initial")
    steady = group.hist_sum("angles")
    samples = group.hist_sum("angles_samples")
    if steady is not None and (samples is not None and int(np.sum(samples)) == 0 or steady.sum() == 0):
        steady = None
    if init is not None and init.sum() == 0:
        init = None
    if init is None and steady is None:
        return None
    nb = len(init if init is not None else steady)
    bin_deg = float(group.cfg("measure", "angle_bin_deg", default=360.0 / nb))
    if abs(nb * bin_deg - 360) > 1e-6:
        bin_deg = 360.0 / nb
    panels = [_panel(init, steady, bin_deg, 1, bin_deg, 0)]
    factor = int(round(5.0 / bin_deg))
    if factor > 1 and abs(factor * bin_deg - 5.0) < 1e-9 and nb % factor == 0:
        # groups centred (to half a fine bin) on the multiples of 5 deg
        panels.append(_panel(init, steady, bin_deg, factor, 5.0, factor // 2))
    return Angles(group, panels, int(np.sum(samples)) if samples is not None else 0)
