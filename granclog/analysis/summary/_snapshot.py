"""The numbers of Fig. 1: one configuration, the hole, the grains never moved, h(x)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granclog.engine.configuration import surface_profile
from ..groups import config_value, observable

__all__ = ["Snapshot", "snapshot"]


@dataclass
class Snapshot:
    """The current configuration of a run, as Fig. 1 shows it.

    Attributes
    ----------
    positions : ndarray
        ``(n, 2)`` grain centres.
    radius, Lx, R : float
        Grain radius, bin width, hole half-width.
    edge : str
        Hole edge model (``"corner"`` or ``"line"``).
    stage : str
        The run's stage.
    moved : ndarray
        ``(n,)`` bool: grains moved since the measurement began.
    measured : bool
        The run has measured avalanches (stage ``"measure"`` or ``"done"``):
        only then does ``moved`` tell anything.
    n_avalanches : int
        Measured avalanche records.
    profile : tuple of ndarray or None
        The surface profile ``(x, h)`` (:func:`granclog.engine.configuration.surface_profile`).
    """

    positions: np.ndarray
    radius: float
    Lx: float
    R: float
    edge: str
    stage: str
    moved: np.ndarray
    measured: bool
    n_avalanches: int
    profile: tuple | None

    @property
    def n_still(self) -> int:
        """Grains never moved since the measurement began."""
        return int((~self.moved).sum())


def snapshot(run, profile: bool = True) -> Snapshot | None:
    """The numbers of Fig. 1 for one run.

    Parameters
    ----------
    run : RunData
        Its current positions, ``moved_since``, stage and config.
    profile : bool
        Compute the surface profile h(x) too.

    Returns
    -------
    Snapshot or None
        None when the run holds no positions.
    """
    pos = np.asarray(run.positions, dtype=float)
    if pos.ndim != 2 or pos.shape[0] == 0:
        return None
    r = float(config_value(run, "grains", "radius"))
    Lx = float(config_value(run, "bin", "Lx"))
    stage = getattr(run, "stage", "")
    n_aval = len(observable(run, "rho"))
    return Snapshot(positions=pos, radius=r, Lx=Lx, R=float(config_value(run, "hole", "R")),
                    edge=config_value(run, "hole", "edge", default="corner"), stage=stage,
                    moved=np.asarray(getattr(run, "moved_since", np.ones(len(pos), bool)), dtype=bool),
                    measured=stage in ("measure", "done") and n_aval > 0, n_avalanches=n_aval,
                    profile=surface_profile(pos, Lx, r) if profile else None)
