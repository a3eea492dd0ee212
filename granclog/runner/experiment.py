"""The experiment runner: init -> burn-in -> measurement, with checkpoints and exact resume.

Public entry points:

* :func:`run_experiment` creates or resumes one run file (used by the CLI and
  by the sweep runner);
* :func:`is_complete` tells whether a file is a finished run of a config.

Resumption is exact because the engine's randomness is counter based and its
whole state is in ``Engine.state_dict()``: a resumed run recomputes the
avalanches lost since the last checkpoint and produces the same records.

Signals: on SIGINT/SIGTERM/SIGHUP (main thread only) the runner finishes the
current avalanche (or deposition chunk), writes a checkpoint and raises
:class:`Interrupted`; the CLI then exits with status 128 + signal number
(130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP: a closed terminal or ssh
session).  The handlers are installed even where the signal was inherited as
ignored (a background job of a script ignores SIGINT), so ``kill -INT`` still
checkpoints.  A second SIGINT aborts at once with ``KeyboardInterrupt`` (the
file still holds the previous checkpoint).

A file found at the output path is judged before anything runs: it must be a
readable run file (:func:`granclog.store.load_run`) of this model version and
config whose stored pile is valid (:func:`granclog.store.check_state`); any
problem is a one-line FileFormatError naming the file (exit 2).  Resuming a
file of an older schema (it is rewritten in the current one at the next
checkpoint), or one last written with other versions of granclog, Python or
the numerical packages (``granclog.store.provenance``), is said in one line on
stderr (``warning: ...``), and the run goes on.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

from granclog import MODEL_VERSION
from granclog.errors import ConfigError, FileFormatError, GranclogError, ModelVersionError
from granclog.progress import Progress
from granclog.runner import protocol
from granclog.store import (
    STAGES,
    Pending,
    RunLock,
    check_state,
    load_run,
    provenance_changes,
    remove_stale_tmp,
    require_model_version,
    write_checkpoint,
)

__all__ = ["run_experiment", "is_complete", "Interrupted", "UNTIL"]

#: how far run_experiment goes: "init" = deposited pile, "burnin" = steady state reached
#: (measurement begun, none measured), "done" = all measured
UNTIL = ("init", "burnin", "done")
_DEPOSIT_CHUNK = 64
#: the signals that checkpoint and stop a run (those this platform has)
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
#: what to do about a run file that cannot be resumed
_MOVE_AWAY = "move it away and run again to start this run afresh"


def _bad_run_file(exc: FileFormatError) -> FileFormatError:
    """``exc`` with the advice for a file at the output path that cannot be resumed."""
    if isinstance(exc, ModelVersionError):  # says what to do already
        return exc
    return FileFormatError(f"{exc}; {_MOVE_AWAY}")


def _warn(message: str) -> None:
    """A warning: one line on stderr (also when quiet, which silences progress only)."""
    print(f"warning: {message}", file=sys.stderr, flush=True)


class Interrupted(GranclogError):
    """The run was stopped by a signal after writing a checkpoint.

    Parameters
    ----------
    signum : int
        The signal that stopped it (SIGINT, SIGTERM or SIGHUP).
    message : str
        What happened and how to resume.

    Attributes
    ----------
    signum : int
        As given; the CLI exits with status ``128 + signum``.
    """

    def __init__(self, signum: int, message: str):
        self.signum = signum
        super().__init__(message)


class _StopRequested(Exception):
    pass


def _stage_index(stage: str) -> int:
    return STAGES.index(stage)


def config_mismatch(cfg, stored, path) -> ConfigError | None:
    """A ConfigError naming the first key where ``cfg`` and the file's config differ.

    Parameters
    ----------
    cfg : granclog.config.Config
        The config asked for.
    stored : granclog.config.Config
        The config stored in the run file.
    path : str or Path
        The run file, for the message.

    Returns
    -------
    ConfigError or None
        Keyed by the first differing key of :meth:`Config.diff` (the keys of
        ``config.RESUME_EXEMPT`` may differ), with both values and the number
        of further differing keys in the message; None when nothing differs.
        It is returned, not raised.
    """
    diffs = cfg.diff(stored)
    if not diffs:
        return None
    key = diffs[0]
    mine, theirs = cfg.flat()[key], stored.flat()[key]
    more = f" (and {len(diffs) - 1} more keys)" if len(diffs) > 1 else ""
    return ConfigError(
        key,
        f"{mine!r} differs from {theirs!r} stored in {path}{more}; resume with the same "
        "config, or write to a new file with -o",
    )


def is_complete(path, cfg) -> bool:
    """True if ``path`` is a readable, finished run of exactly ``cfg``.

    Parameters
    ----------
    path : str or Path
        A run file (it need not exist).
    cfg : granclog.config.Config
        The config of the run.

    Returns
    -------
    bool
        True when the file is at stage ``"done"``, was made by this model
        version, its config equals ``cfg`` (but for the keys of
        ``config.RESUME_EXEMPT``), it holds exactly
        ``cfg.protocol.avalanches`` measured avalanches and its last
        snapshot is the pile after its last avalanche.  False otherwise, also
        for a missing or unreadable file or a stored config that does not
        parse (nothing is raised for those).
    """
    from granclog.errors import FileFormatError

    try:
        data = load_run(path, arrays=False)
        stored = data.config_obj()
    except (FileFormatError, ConfigError):
        return False
    if data.stage != "done" or cfg.diff(stored) or data.model_version != MODEL_VERSION:
        return False
    A = cfg.protocol.avalanches
    return (
        data.n_measured == A
        and int(data.counters.get("measured", -1)) == A
        and len(data.snapshot_steps) > 0
        and int(data.snapshot_steps[-1]) == int(data.counters.get("engine_avalanches", 0)) - 1
    )


def run_experiment(cfg, out, *, quiet: bool = True, stop_after: int | None = None,
                   until: str = "done", handle_signals: bool = True) -> dict:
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
        only), which checkpoint and raise :class:`Interrupted`.

    Returns
    -------
    dict
        A summary: ``path``, ``status``, ``stage``, ``measured``,
        ``avalanches`` (the config's target), ``rho_mean`` (NaN without
        measured avalanches), ``elapsed_s`` (run time over all calls),
        ``seed``, ``R``, ``N``, ``message``.  ``status`` is "done",
        "reached" (``until`` reached before "done"), "already-done"
        (nothing to do) or "stopped" (``stop_after`` hit).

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
    Interrupted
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
    """Drives one engine through the protocol and writes the run file."""

    def __init__(self, cfg, out: Path, *, quiet: bool = True):
        self.params = cfg.engine_params()  # ConfigError for a list-valued R
        self.params.validate()
        self.cfg = cfg
        self.out = Path(out)
        self.quiet = quiet
        self._signal = None
        self._lock: RunLock | None = None
        self._t_start = time.monotonic()

    # ----------------------------------------------------------- summary
    def _summary(self, status: str, message: str = "") -> dict:
        c = self.counters
        measured = int(c.get("measured", 0))
        rho_mean = c["measured_outflow"] / measured if measured else float("nan")
        return dict(
            path=str(self.out), status=status, stage=self.stage, measured=measured,
            avalanches=self.cfg.protocol.avalanches, rho_mean=rho_mean,
            elapsed_s=float(c.get("elapsed_s", 0.0)), seed=self.cfg.seed,
            R=float(self.cfg.hole.R), N=self.cfg.grains.N, message=message,
        )

    # ----------------------------------------------------------- main
    def run(self, until: str = "done", stop_after: int | None = None, handle_signals: bool = True) -> dict:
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
        checkpoint commits them and the full state atomically (see store.py).
        The stage stored in the file is the one in progress or next to run:
        "init" (depositing), "burnin" (pile deposited; hole_open tells whether
        the opening flow ran), "measure", "done".
        """
        self.until = until
        self.stop_after = stop_after
        self._n_this_call = 0
        data = None
        if self.out.exists():
            data = self._check_existing()
            if data is not None and self._reached(data.stage, data.counters, until):
                self.stage, self.counters = data.stage, data.counters
                return self._summary("already-done", self._done_message(data.stage))
        self.out.parent.mkdir(parents=True, exist_ok=True)
        lock = self._lock = RunLock(self.out).acquire()
        try:
            remove_stale_tmp(self.out)
            if self.out.exists():  # reload under the lock
                data = self._check_existing()
            self._setup(data)
            old = self._install_signals() if handle_signals else None
            try:
                return self._loop()
            except _StopRequested:
                return self._summary("stopped", f"stopped after {self._n_this_call} avalanches")
            finally:
                if old is not None:
                    for s, h in old.items():
                        signal.signal(s, h)
        finally:
            lock.release()
            self._lock = None

    def _done_message(self, stage: str) -> str:
        if stage == "done":
            return f"{self.out}: run already finished; nothing to do"
        return f"{self.out}: already at stage {stage!r}; nothing to do for {self.until!r}"

    def _reached(self, stage, counters, until) -> bool:
        if until == "done":
            # a finished run asked for more avalanches is not done (it is extended)
            return stage == "done" and int(counters["measured"]) >= self.cfg.protocol.avalanches
        if until == "burnin":
            return _stage_index(stage) >= _stage_index("measure")
        # init
        return _stage_index(stage) >= _stage_index("burnin")

    def _check_existing(self):
        try:
            data = load_run(self.out, lazy_snapshots=True)  # the runner needs no snapshots
        except FileFormatError as exc:
            raise _bad_run_file(exc) from None
        require_model_version(data, "resume or extend")
        err = config_mismatch(self.cfg, data.config_obj(), self.out)
        if err is not None:
            raise err
        n, A = int(data.counters.get("measured", 0)), self.cfg.protocol.avalanches
        if A < n:
            raise ConfigError("protocol.avalanches", f"{A} is below the {n} avalanches already "
                              f"measured in {self.out}; ask for at least {n}, or write to a new "
                              "file with -o")
        try:
            check_state(data)
        except FileFormatError as exc:
            raise _bad_run_file(exc) from None
        return data

    def _setup(self, data) -> None:
        from granclog.engine import Engine

        m = self.cfg.measure_spec()
        nb = int(round(360.0 / self.cfg.measure.angle_bin_deg))
        self.pending = Pending()
        if data is None:
            self.engine = Engine(self.params, self.cfg.seed, m)
            self.stage = "init"
            self.counters = dict(
                deposited=0, hole_open=0, burnin_avalanches=0, burnin_outflow=0,
                measured=0, measured_outflow=0, snapshots=0, last_snapshot=-1,
                elapsed_s=0.0,
            )
            self.own_hist = dict(angles_initial=np.zeros(nb, np.int64))
        else:
            from granclog.errors import EngineError

            try:
                self.engine = Engine.from_state(self.params, self.cfg.seed, m, data.engine_state)
                self.own_hist = {"angles_initial": np.array(data.histograms["angles_initial"])}
            except (KeyError, ValueError, TypeError, IndexError, EngineError) as exc:
                raise _bad_run_file(FileFormatError(
                    f"{self.out}: damaged run file: the engine state cannot be restored "
                    f"({type(exc).__name__}: {exc})")) from None
            self.stage = data.stage
            self.counters = {k: v for k, v in data.counters.items() if not k.startswith("engine_")}
            if data.migrated:
                _warn(data.migrated)
            changed = provenance_changes(data)
            if changed:
                _warn(f"{self.out}: last written with other versions ({changed}); going on with "
                      "the same model version")
            if self.stage == "done" and self.counters["measured"] < self.cfg.protocol.avalanches:
                self.stage = "measure"   # extend: the engine state is exactly where it stopped
        self._elapsed0 = float(self.counters["elapsed_s"])
        self._t_start = time.monotonic()
        self._last_ckpt = time.monotonic()

    # ----------------------------------------------------------- signals
    def _install_signals(self):
        if threading.current_thread() is not threading.main_thread():
            return None
        old = {}

        def handler(signum, frame):
            if self._signal is not None and signum == signal.SIGINT:
                raise KeyboardInterrupt
            self._signal = signum

        # installed whatever the inherited disposition (SIG_IGN for SIGINT in a background job)
        for s in STOP_SIGNALS:
            old[s] = signal.signal(s, handler)
        return old

    # ----------------------------------------------------------- checkpoints
    def checkpoint(self) -> None:
        eng = self.engine
        self.counters["deposited"] = int(eng.n_deposited)
        self.counters["elapsed_s"] = self._elapsed0 + (time.monotonic() - self._t_start)
        counters = dict(self.counters)
        for k, v in eng.counters.items():
            counters[f"engine_{k}"] = int(v)
        hist = dict(eng.histograms())
        hist.update(self.own_hist)
        write_checkpoint(
            self.out, self.cfg, stage=self.stage, counters=counters,
            engine_state=eng.state_dict(), positions=eng.positions,
            moved_since=eng.moved_since, histograms=hist, pending=self.pending, lock=self._lock,
            author=self.cfg.output.author or None,
        )
        self._last_ckpt = time.monotonic()

    def _after_work(self, count_avalanche: bool = True) -> None:
        if self._lock is not None:
            self._lock.verify()  # one os.stat; recreates a deleted OUT.lock (see store.py)
        if count_avalanche:
            self._n_this_call += 1
            if self.stop_after is not None and self._n_this_call >= self.stop_after:
                self.checkpoint()
                raise _StopRequested
        if self._signal is not None:
            self.checkpoint()
            name = signal.Signals(self._signal).name
            c = self.counters
            raise Interrupted(
                self._signal,
                f"interrupted by {name}: checkpoint written to {self.out} at stage {self.stage!r} "
                f"({c['measured']}/{self.cfg.protocol.avalanches} avalanches measured); "
                "run the same command again to resume",
            )
        if time.monotonic() - self._last_ckpt >= self.cfg.output.checkpoint_every_s:
            self.checkpoint()

    # ----------------------------------------------------------- stages
    def _loop(self) -> dict:
        c = self.counters
        if self.stage == "init":
            self._deposit()
            self.stage = "burnin"
            self.checkpoint()
        if self.until == "init":
            return self._summary("reached", f"{self.out}: initial pile of {self.cfg.grains.N} grains deposited")
        if self.stage == "burnin":
            self._burnin()
            self.engine.begin_measurement()
            self.stage = "measure"
            self.checkpoint()
        if self.until == "burnin":
            return self._summary("reached", f"{self.out}: burn-in finished after "
                                 f"{c['burnin_avalanches']} avalanches, {c['burnin_outflow']} grains out")
        if self.stage == "measure":
            self._measure()
            self.stage = "done"
            self.checkpoint()
        mean = (f"<rho> = {c['measured_outflow'] / c['measured']:.4f}" if c["measured"]
                else "nothing to average")
        return self._summary("done", f"{self.out}: finished {c['measured']} avalanches, {mean}")

    def _deposit(self) -> None:
        eng, N = self.engine, self.cfg.grains.N
        with Progress("deposit", N, unit="grain", initial=eng.n_deposited, quiet=self.quiet) as bar:
            while eng.n_deposited < N:
                before = eng.n_deposited
                eng.deposit(min(_DEPOSIT_CHUNK, N - before))
                bar.update(eng.n_deposited - before)
                self.counters["deposited"] = int(eng.n_deposited)
                if eng.n_deposited < N:
                    self._after_work(count_avalanche=False)
        self.own_hist["angles_initial"] = np.asarray(eng.contact_angle_counts(), dtype=np.int64).copy()

    def _burnin(self) -> None:
        eng, c, p = self.engine, self.counters, self.cfg.protocol
        keep = self.cfg.output.keep_burnin
        if p.burnin_outflow > 0:
            bar = Progress("burn-in", p.burnin_outflow, unit="grain",
                           initial=min(c["burnin_outflow"], p.burnin_outflow), quiet=self.quiet)
        else:
            bar = Progress("burn-in", p.burnin_avalanches, unit="aval",
                           initial=c["burnin_avalanches"], quiet=self.quiet)
        with bar:
            for rec in protocol.burn_in(eng, p.burnin_avalanches, p.burnin_outflow,
                                        done_avalanches=c["burnin_avalanches"],
                                        done_outflow=c["burnin_outflow"], step=self._guarded):
                c["burnin_outflow"] += int(rec.rho)
                if keep:
                    self._keep(rec, burnin=True)
                if rec.foot == -1:  # the opening flow: no burn-in avalanche, no bar step
                    c["hole_open"] = 1
                else:
                    c["burnin_avalanches"] += 1
                    done = min(c["burnin_outflow"], p.burnin_outflow) if p.burnin_outflow > 0 \
                        else c["burnin_avalanches"]
                    bar.update(done - bar.n, rho=c["burnin_outflow"] / c["burnin_avalanches"])
                self._after_work()

    def _measure(self) -> None:
        eng, c = self.engine, self.counters
        A = self.cfg.protocol.avalanches
        m = self.cfg.measure
        every = m.snapshot_every
        with Progress("measure", A, unit="aval", initial=c["measured"], quiet=self.quiet) as bar:
            for rec in protocol.measure(eng, A, done=c["measured"], step=self._guarded):
                c["measured"] += 1
                c["measured_outflow"] += int(rec.rho)
                k = c["measured"]
                self._keep(rec, burnin=False)
                if every and k % every == 0:
                    self._snapshot()
                bar.update(1, rho=c["measured_outflow"] / k)
                self._after_work()
            if c["last_snapshot"] != c["measured"]:
                self._snapshot()

    def _guarded(self, step):
        """Run one avalanche; if the engine fails, commit what was measured before it.

        The engine's state from just before the failing avalanche is restored
        and checkpointed with the records buffered so far, then the
        EngineError propagates.  (Re-running fails the same way: the model is
        deterministic.)
        """
        from granclog.engine import Engine
        from granclog.errors import EngineError

        before = self.engine.state_dict()
        try:
            rec = step()
        except EngineError as exc:
            self.engine = Engine.from_state(self.params, self.cfg.seed, self.cfg.measure_spec(), before)
            self.checkpoint()
            c = self.counters
            raise EngineError(
                f"{exc} (after {c['measured']} measured avalanches; {self.out} keeps everything "
                "measured up to the failing avalanche)"
            ) from exc
        self._check_invariants()
        return rec

    def _check_invariants(self) -> None:
        """With ``dynamics.check``: stop at the first broken invariant, writing nothing
        (the file keeps its last checkpoint, made before the bad avalanche)."""
        from granclog.errors import InvariantError

        d = self.cfg.dynamics
        if not d.check:
            return
        n = self.engine.counters["avalanches"]
        bad = self.engine.violation(brute_force=d.check_every > 0 and n % d.check_every == 0)
        if bad is not None:
            raise InvariantError(
                f"dynamics.check: {bad}; stopped, {self.out} keeps its last checkpoint "
                "(what ran since then was not saved); please report this with the file and the config")

    def _keep(self, rec, *, burnin: bool) -> None:
        """Buffer the record of the avalanche that just ran, with its re-deposited grains and,
        when measured, its arch, at the engine's avalanche index and time step counter."""
        eng = self.engine
        values = rec._asdict()
        if eng.last_arch is not None:
            values["arch_size"], values["arch_span"] = eng.last_arch
        ec = eng.counters
        self.pending.add(values, step=ec["avalanches"] - 1, time=ec["step"], burnin=burnin,
                         events={"redeposited": eng.left_grains()})

    def _snapshot(self) -> None:
        """Buffer the pile with its replay state (the engine's counters, the candidates of
        the next time step, the opened flag: what the next avalanche depends on)."""
        c, eng = self.counters, self.engine
        ec, state = eng.counters, eng.state_dict()
        replay = {"counters": state["counters"], "candidates": state["candidates"],
                  "opened": eng.opened}
        self.pending.add_snapshot(ec["avalanches"] - 1, ec["step"], eng.positions, replay=replay)
        c["snapshots"] += 1
        c["last_snapshot"] = c["measured"]
