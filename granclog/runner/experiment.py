"""The experiment runner: init -> burn-in -> measurement, with checkpoints and exact resume.

Public entry points:

* :func:`run_experiment` creates or resumes one run file (used by the CLI and
  by the sweep runner);
* :func:`granclog.runner.resume.is_complete` tells whether a file is a
  finished run of a config.

Resumption is exact because the engine's randomness is counter based and its
whole state is in ``Engine.state_dict()``: a resumed run recomputes the
avalanches lost since the last checkpoint and produces the same records.

Signals: on SIGINT/SIGTERM/SIGHUP (main thread only) the runner finishes the
current avalanche (or deposition chunk), writes a checkpoint and raises
:class:`granclog.runner.stop.Interrupted`; the CLI then exits with status 128 + signal number
(130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP: a closed terminal or ssh
login).  SIGINT's handler is installed even where it was inherited as
ignored (a background job of a script ignores SIGINT), so ``kill -INT`` still
checkpoints; SIGHUP and SIGTERM inherited as ignored (``nohup``) stay ignored
(:mod:`granclog.runner.stop`).  A second SIGINT aborts at once with ``KeyboardInterrupt`` (the
file still holds the previous checkpoint).

A file found at the output path is judged before anything runs: it must be a
readable run file (:func:`granclog.store.load_run`) of this model version and
config whose stored pile is valid (:func:`granclog.store.check_state`); any
problem is a one-line FileFormatError naming the file (exit 2).  Resuming a
file of an older schema (it is rewritten in the current one at the next
checkpoint), or one last written with other versions of granclog, Python or
the numerical packages (``granclog.store.provenance``), is said in one line on
stderr (``warning: ...``), and the run goes on.

Where each part lives: this module holds the entry points and the driver
(:class:`Runner`: set-up and the order of the stages); the stages themselves in
:mod:`granclog.runner.stages`; when to checkpoint and the signal handlers in
:mod:`granclog.runner.checkpoints`; judging and restoring a file found at the
output path (and ``is_complete``) in :mod:`granclog.runner.resume`;
``Interrupted`` and the stop signals in :mod:`granclog.runner.stop`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granclog.store import RunLock, remove_stale_tmp

from . import resume, stop
from .checkpoints import CheckpointPolicy, StopRequested
from .stages import Stages
from .state import RunState

__all__ = ["run_experiment", "RunSummary", "Runner", "UNTIL"]

#: how far run_experiment goes: "init" = deposited pile, "burnin" = steady state reached
#: (measurement begun, none measured), "done" = all measured
UNTIL = ("init", "burnin", "done")


@dataclass(frozen=True)
class RunSummary:
    """What :func:`run_experiment` did.

    Attributes
    ----------
    path : str
        The run file.
    status : str
        "done", "reached" (``until`` reached before "done"), "already-done"
        (nothing to do) or "stopped" (``stop_after`` hit).
    stage : str
        The run's stage now (the stage in progress or next to run).
    measured, avalanches : int
        Avalanches measured, and the config's target.
    rho_mean : float
        Mean outflow (NaN without measured avalanches).
    elapsed_s : float
        Run time over all calls.
    seed : int
    R : float
    N : int
    message : str
        The line the CLI prints.

    ``summary["status"]`` reads ``summary.status`` (the summary was a dict).
    """

    path: str
    status: str
    stage: str
    measured: int
    avalanches: int
    rho_mean: float
    elapsed_s: float
    seed: int
    R: float
    N: int
    message: str

    def __getitem__(self, key: str):
        if key not in self.__dataclass_fields__:
            raise KeyError(key)
        return getattr(self, key)


def run_experiment(cfg, out, *, quiet: bool = True, stop_after: int | None = None,
                   until: str = "done", handle_signals: bool = True) -> RunSummary:
    """Create or resume the run ``out`` of ``cfg`` and advance it to ``until``.

    Parameters
    ----------
    cfg : granclog.config.Config
        The run's config, with a single ``hole.R``.
    out : str or Path
        The run file; created (with its folder) or resumed.  A file already
        there must be a run of this model version and config (the keys of
        ``config.RESUME_EXEMPT`` may differ) with a valid stored pile.
    quiet : bool
        No progress bars.
    stop_after : int, optional
        Checkpoint and return after that many avalanches (the opening flow
        counts) in this call -- for tests and time-sliced workers.
    until : {"done", "burnin", "init"}
        How far to go: all avalanches measured, the burn-in finished
        (measurement begun, none measured), or the initial pile deposited.
    handle_signals : bool
        Install SIGINT/SIGTERM/SIGHUP handlers for the call (main thread
        only), which checkpoint and raise :class:`granclog.runner.stop.Interrupted`.

    Returns
    -------
    RunSummary

    Raises
    ------
    ValueError
        ``until`` is not one of :data:`UNTIL`.
    ConfigError
        A bad config (a list-valued ``hole.R`` included), a config that
        differs from the file's, or ``protocol.avalanches`` below the
        avalanches the file has measured.
    FileFormatError
        The file at ``out`` is not a resumable run file;
        :class:`ModelVersionError` when another model version made it.
    RunLockedError
        Another process is writing ``out``.
    granclog.runner.stop.Interrupted
        A signal arrived (with ``handle_signals``); a checkpoint was written.
    EngineError
        The simulation failed; everything measured before the failing
        avalanche is checkpointed.  :class:`InvariantError` with
        ``dynamics.check`` (nothing written since the last checkpoint).
    DiskFullError
        A checkpoint did not fit; the file keeps its last checkpoint.
    """
    if until not in UNTIL:
        raise ValueError(f"until must be one of {UNTIL}")
    runner = Runner(cfg, Path(out), quiet=quiet)
    return runner.run(until=until, stop_after=stop_after, handle_signals=handle_signals)


class Runner:
    """Drives one engine through the protocol and writes the run file.

    The set-up of :meth:`run` makes the run's :class:`~granclog.runner.state.RunState`
    (new, or restored from the file); :class:`~granclog.runner.stages.Stages` advance
    it and :attr:`policy` (:class:`~granclog.runner.checkpoints.CheckpointPolicy`)
    writes it.  :meth:`CheckpointPolicy.request_stop` of :attr:`policy` stops a run
    of another thread as a signal would.
    """

    def __init__(self, cfg, out: Path, *, quiet: bool = True):
        self.params = cfg.engine_params()  # ConfigError for a list-valued R
        self.params.validate()
        self.cfg = cfg
        self.out = Path(out)
        self.quiet = quiet
        self.policy = CheckpointPolicy(cfg.output.checkpoint_every_s)

    # ----------------------------------------------------------- summary
    def _summary(self, status: str, stage: str, counters: dict, message: str = "") -> RunSummary:
        c = counters
        measured = int(c.get("measured", 0))
        rho_mean = c["measured_outflow"] / measured if measured else float("nan")
        return RunSummary(
            path=str(self.out), status=status, stage=stage, measured=measured,
            avalanches=self.cfg.protocol.avalanches, rho_mean=rho_mean,
            elapsed_s=float(c.get("elapsed_s", 0.0)), seed=self.cfg.seed,
            R=float(self.cfg.hole.R), N=self.cfg.grains.N, message=message,
        )

    # ----------------------------------------------------------- main
    def run(self, until: str = "done", stop_after: int | None = None, handle_signals: bool = True) -> RunSummary:
        """Advance the run to ``until``.

        Main loop (pseudocode)::

            if OUT exists: check it and its stored pile (FileFormatError), compare its
                           config (ConfigError); if it already reached `until`: return
                           "already-done"
            lock OUT.lock (RunLockedError if held); delete a stale OUT.tmp
            engine = Engine.from_state(file state) if OUT exists else Engine(params, seed)
            # stage "init"
            while deposited < N:  deposit a chunk;  maybe_checkpoint()
            angles_initial = engine.contact_angle_counts()      # once, when the fill completes
            checkpoint(stage="burnin")                           # end of stage
            if until == "init": return
            # stage "burnin"
            if hole closed: rec = engine.open_hole(); keep(rec) as a burn-in record
            while burnin avalanches < burnin_avalanches or burnin outflow < burnin_outflow:
                rec = engine.avalanche(); keep(rec) as a burn-in record; after_avalanche()
                # (an EngineError in any avalanche: restore the engine state from just
                #  before it, checkpoint what was measured, re-raise;
                #  dynamics.check: engine.violation() after every avalanche, and a
                #  violation raises InvariantError with nothing written)
            engine.begin_measurement()                          # zero moved flags + histograms
            checkpoint(stage="measure")
            if until == "burnin": return
            # stage "measure"
            while measured < avalanches:
                rec = engine.avalanche(); measured += 1; keep(rec)
                if measured % snapshot_every == 0: buffer a snapshot (the pile, at that step)
                (the engine samples P(phi) every contact_angles_every measured avalanches)
                after_avalanche()
            buffer the final snapshot (unless just taken); checkpoint(stage="done")

            keep(rec) (burn-in records only with output.keep_burnin):
                buffer rec, engine.left_grains() (the re-deposited grains) and, while
                measuring with measure.arches, engine.last_arch, at step = the engine's
                avalanche index (0: the opening flow) and time = its time step counter

            after_avalanche():
                if stop_after avalanches ran in this call: checkpoint; return "stopped"
                verify the lock (RunLockedError if another process took a deleted OUT.lock)
                if SIGINT/SIGTERM/SIGHUP arrived: checkpoint; raise Interrupted
                if checkpoint_every_s elapsed since the last checkpoint: checkpoint

        Records and snapshots are buffered in memory between checkpoints; a
        checkpoint commits them and the full state atomically
        (:mod:`granclog.store.write`; the file: docs/file-format.md).
        The stage stored in the file is the one in progress or next to run:
        "init" (depositing), "burnin" (pile deposited; hole_open tells whether
        the opening flow ran), "measure", "done".
        """
        self.until = until
        data = None
        if self.out.exists():
            data = resume.check_existing(self.cfg, self.out)
            if data is not None and resume.reached(data.stage, data.counters, until,
                                                   self.cfg.protocol.avalanches):
                return self._summary("already-done", data.stage, data.counters,
                                     self._done_message(data.stage))
        self.out.parent.mkdir(parents=True, exist_ok=True)
        lock = RunLock(self.out).acquire()
        try:
            remove_stale_tmp(self.out)
            if self.out.exists():  # reload under the lock
                data = resume.check_existing(self.cfg, self.out)
            st = self._setup(data, lock)
            self.policy.start(stop_after)
            stages = Stages(st, self.policy)
            old = self.policy.install_signals() if handle_signals else None
            try:
                return self._loop(st, stages)
            except StopRequested:
                return self._summary("stopped", st.stage, st.counters,
                                     f"stopped after {self.policy.n_this_call} avalanches")
            finally:
                stages.cut_report()
                if old is not None:
                    stop.restore(old)
        finally:
            lock.release()

    def _done_message(self, stage: str) -> str:
        if stage == "done":
            return f"{self.out}: run already finished; nothing to do"
        return f"{self.out}: already at stage {stage!r}; nothing to do for {self.until!r}"

    def _setup(self, data, lock: RunLock) -> RunState:
        """The run's state: new (``data`` None), or restored from the checked file ``data``."""
        from granclog.engine import Engine

        m = self.cfg.measure_spec()
        if data is None:
            engine = Engine(self.params, self.cfg.seed, m)
            stage = "init"
            counters = dict(
                deposited=0, hole_open=0, burnin_avalanches=0, burnin_outflow=0,
                measured=0, measured_outflow=0, snapshots=0, last_snapshot=-1,
                elapsed_s=0.0,
            )
            nb = int(round(360.0 / self.cfg.measure.angle_bin_deg))
            own_hist = dict(angles_initial=np.zeros(nb, np.int64))
        else:
            engine, own_hist, stage, counters = resume.restore(self.params, self.cfg, self.out, data, m)
        return RunState(cfg=self.cfg, params=self.params, out=self.out, quiet=self.quiet, engine=engine,
                        stage=stage, counters=counters, own_hist=own_hist, lock=lock,
                        elapsed0=float(counters["elapsed_s"]))

    # ----------------------------------------------------------- stages
    def _loop(self, st: RunState, stages: Stages) -> RunSummary:
        c = st.counters
        if st.stage == "init":
            stages.deposit()
            st.stage = "burnin"
            self.policy.checkpoint(st)
        if self.until == "init":
            return self._summary("reached", st.stage, c,
                                 f"{self.out}: initial pile of {self.cfg.grains.N} grains deposited")
        if st.stage == "burnin":
            stages.burnin()
            st.engine.begin_measurement()
            st.stage = "measure"
            self.policy.checkpoint(st)
        if self.until == "burnin":
            return self._summary("reached", st.stage, c, f"{self.out}: burn-in finished after "
                                 f"{c['burnin_avalanches']} avalanches, {c['burnin_outflow']} grains out")
        if st.stage == "measure":
            stages.measure()
            st.stage = "done"
            self.policy.checkpoint(st)
        mean = (f"<rho> = {c['measured_outflow'] / c['measured']:.4f}" if c["measured"]
                else "nothing to average")
        return self._summary("done", st.stage, c, f"{self.out}: finished {c['measured']} avalanches, {mean}")
