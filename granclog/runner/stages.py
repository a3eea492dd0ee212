"""The stages of a run: deposit, burn-in, measurement (driven by ``Runner``).

Each avalanche runs guarded (:meth:`Stages._guarded`: an engine error commits
what was measured before it; ``dynamics.check`` stops at a broken invariant,
writing nothing; an avalanche cut at ``dynamics.max_steps`` is one ``warning:``
line, the first at once and the count at the end, :meth:`Stages.cut_report`)
and is kept (:meth:`Stages._keep`: its record, its re-deposited
grains and, while measuring with ``measure.arches``, its arch, buffered until the
next checkpoint).  After each, the checkpoint policy runs
(:meth:`granclog.runner.checkpoints.CheckpointPolicy.after_work`).
"""

from __future__ import annotations

import warnings

import numpy as np

from granclog.progress import Progress
from granclog.runner import protocol

from .checkpoints import CheckpointPolicy
from .state import RunState

__all__ = ["Stages"]

_DEPOSIT_CHUNK = 64


def _is_no_foot(exc) -> bool:
    """Is this the engine's error "no grain rests beside the hole" (no foot to delete)?"""
    from granclog.engine.layout import ERR_NO_FOOT, ERROR_TEXT

    return str(exc) == ERROR_TEXT[ERR_NO_FOOT]


class Stages:
    """Deposit, burn-in and measurement of a run.

    Parameters
    ----------
    state : RunState
        The run: its ``engine``, ``counters``, ``own_hist``, ``pending`` and
        ``cuts`` are advanced.
    policy : CheckpointPolicy
        Its checkpoints, run after every avalanche and deposit chunk.
    """

    def __init__(self, state: RunState, policy: CheckpointPolicy):
        self.state = state
        self.policy = policy

    def deposit(self) -> None:
        eng, N = self.state.engine, self.state.cfg.grains.N
        with Progress("deposit", N, unit="grain", initial=eng.n_deposited, quiet=self.state.quiet) as bar:
            while eng.n_deposited < N:
                before = eng.n_deposited
                eng.deposit(min(_DEPOSIT_CHUNK, N - before))
                bar.update(eng.n_deposited - before)
                self.state.counters["deposited"] = int(eng.n_deposited)
                if eng.n_deposited < N:
                    self.policy.after_work(self.state, count_avalanche=False)
        self.state.own_hist["angles_initial"] = np.asarray(eng.contact_angle_counts(), dtype=np.int64).copy()

    def burnin(self) -> None:
        eng, c, p = self.state.engine, self.state.counters, self.state.cfg.protocol
        keep = self.state.cfg.output.keep_burnin
        if p.burnin_outflow > 0:
            bar = Progress("burn-in", p.burnin_outflow, unit="grain",
                           initial=min(c["burnin_outflow"], p.burnin_outflow), quiet=self.state.quiet)
        else:
            bar = Progress("burn-in", p.burnin_avalanches, unit="aval",
                           initial=c["burnin_avalanches"], quiet=self.state.quiet)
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
                self.policy.after_work(self.state)

    def measure(self) -> None:
        eng, c = self.state.engine, self.state.counters
        A = self.state.cfg.protocol.avalanches
        m = self.state.cfg.measure
        every = m.snapshot_every
        with Progress("measure", A, unit="aval", initial=c["measured"], quiet=self.state.quiet) as bar:
            for rec in protocol.measure(eng, A, done=c["measured"], step=self._guarded):
                c["measured"] += 1
                c["measured_outflow"] += int(rec.rho)
                k = c["measured"]
                self._keep(rec, burnin=False)
                if every and k % every == 0:
                    self._snapshot()
                bar.update(1, rho=c["measured_outflow"] / k)
                self.policy.after_work(self.state)
            if c["last_snapshot"] != c["measured"]:
                self._snapshot()

    def _guarded(self, step):
        """Run one avalanche; if the engine fails, commit what was measured before it.

        The engine's state from just before the failing avalanche is restored
        and checkpointed with the records buffered so far, then the
        EngineError propagates.  (Re-running fails the same way: the model is
        deterministic.)  When the avalanches cut at ``max_steps`` left the pile
        moving with no foot to delete, that is a ConfigError naming
        ``dynamics.max_steps``.  The engine's warning of a cut avalanche goes
        to :meth:`_cut`; any other warning passes on.
        """
        from granclog.engine import Engine
        from granclog.errors import EngineError

        before = self.state.engine.state_dict()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                rec = step()
            except EngineError as exc:
                failure = exc
            else:
                failure = None
        for w in caught:
            if issubclass(w.category, RuntimeWarning) and " cut at max_steps = " in str(w.message):
                self._cut(str(w.message))
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
        if failure is not None:
            st = self.state
            st.engine = Engine.from_state(st.params, st.cfg.seed, st.cfg.measure_spec(), before)
            self.policy.checkpoint(self.state)
            if len(before["candidates"]) and _is_no_foot(failure):   # the pile was left moving
                raise self._cut_stuck() from failure
            raise EngineError(
                f"{failure} (after {st.counters['measured']} measured avalanches; {st.out} keeps "
                "everything measured up to the failing avalanche)"
            ) from failure
        self._check_invariants()
        return rec

    def _cut(self, message: str) -> None:
        """An avalanche was cut at max_steps: the first is said at once, the others counted."""
        from granclog.runner.resume import warn

        if not self.state.cuts:
            warn(f"{message} (dynamics.max_steps; later cuts are counted at the end)")
        self.state.cuts += 1

    def cut_report(self) -> None:
        """The count of the avalanches cut at max_steps, in one line, when more than one was."""
        from granclog.runner.resume import warn

        if self.state.cuts > 1:
            warn(f"{self.state.cuts} avalanches of this run were cut at dynamics.max_steps = "
                 f"{self.state.cfg.dynamics.max_steps} time steps (their records have truncated = 1)")

    def _cut_stuck(self):
        """The ConfigError of a pile that cut avalanches left moving, with no arch to break."""
        from granclog.errors import ConfigError

        ms, n = self.state.cfg.dynamics.max_steps, self.state.engine.counters["avalanches"]
        return ConfigError(
            "dynamics.max_steps",
            f"avalanche {n} cannot start: the avalanches cut at max_steps = {ms} time steps left "
            "the pile moving, with no grain resting beside the hole, so there is no arch to break "
            "(running again stops here again); raise dynamics.max_steps (default 1000000; a smaller "
            "hole.R if the avalanches never clog) and start a new run file with -o; "
            f"{self.state.out} keeps the {self.state.counters['measured']} avalanches measured before it")

    def _check_invariants(self) -> None:
        """With ``dynamics.check``: stop at the first broken invariant, writing nothing
        (the file keeps its last checkpoint, made before the bad avalanche)."""
        from granclog.errors import InvariantError

        d = self.state.cfg.dynamics
        if not d.check:
            return
        n = self.state.engine.counters["avalanches"]
        bad = self.state.engine.violation(brute_force=d.check_every > 0 and n % d.check_every == 0)
        if bad is not None:
            raise InvariantError(
                f"dynamics.check: {bad}; stopped, {self.state.out} keeps its last checkpoint "
                "(what ran since then was not saved); please report this with the file and the config")

    def _keep(self, rec, *, burnin: bool) -> None:
        """Buffer the record of the avalanche that just ran, with its re-deposited grains and,
        when measured, its arch, at the engine's avalanche index and time step counter."""
        eng = self.state.engine
        values = rec._asdict()
        if eng.last_arch is not None:
            values["arch_size"], values["arch_span"] = eng.last_arch
        ec = eng.counters
        self.state.pending.add(values, step=ec["avalanches"] - 1, time=ec["step"], burnin=burnin,
                               events={"redeposited": eng.left_grains()})

    def _snapshot(self) -> None:
        """Buffer the pile with its replay state (the engine's counters, the candidates of
        the next time step, the opened flag: what the next avalanche depends on)."""
        c, eng = self.state.counters, self.state.engine
        ec, sd = eng.counters, eng.state_dict()
        replay = {"counters": sd["counters"], "candidates": sd["candidates"],
                  "opened": eng.opened}
        self.state.pending.add_snapshot(ec["avalanches"] - 1, ec["step"], eng.positions, replay=replay)
        c["snapshots"] += 1
        c["last_snapshot"] = c["measured"]
