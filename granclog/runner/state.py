"""The state of one call of a run: what its stages advance and its checkpoints write."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from granclog.store import Pending, RunLock

__all__ = ["RunState"]


@dataclass
class RunState:
    """One run while a call of :meth:`granclog.runner.experiment.Runner.run` advances it.

    Made by the runner's set-up (a new run, or one restored from its file);
    the stages (:class:`granclog.runner.stages.Stages`) advance it and the
    checkpoints (:class:`granclog.runner.checkpoints.CheckpointPolicy`) write it.

    Attributes
    ----------
    cfg : granclog.config.Config
        The run's config.
    params : granclog.engine.EngineParams
        ``cfg.engine_params()``.
    out : Path
        The run file.
    quiet : bool
        No progress bars.
    engine : granclog.engine.Engine
        The engine (replaced by its state from before an avalanche that failed).
    stage : str
        The stage in progress or next to run: "init", "burnin", "measure", "done".
    counters : dict
        The runner's counters (``deposited``, ``measured``, ``elapsed_s`` ...).
    own_hist : dict
        The runner's own histograms (``angles_initial``).
    lock : RunLock
        The run file's lock, held for the call.
    elapsed0 : float
        The run time over the earlier calls (the file's ``elapsed_s``).
    pending : Pending
        The records and snapshots buffered since the last checkpoint.
    t_start : float
        When this call began (``time.monotonic``).
    cuts : int
        The avalanches cut at ``dynamics.max_steps`` in this call.
    """

    cfg: Any
    params: Any
    out: Path
    quiet: bool
    engine: Any
    stage: str
    counters: dict
    own_hist: dict
    lock: RunLock
    elapsed0: float
    pending: Pending = field(default_factory=Pending)
    t_start: float = field(default_factory=time.monotonic)
    cuts: int = 0

    def elapsed(self) -> float:
        """The run time over all calls, up to now."""
        return self.elapsed0 + (time.monotonic() - self.t_start)
