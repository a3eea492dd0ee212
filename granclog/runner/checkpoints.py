"""When a run writes its file: the checkpoint policy of :class:`granclog.runner.experiment.Runner`.

A checkpoint (:meth:`CheckpointPolicy.checkpoint`) commits the records and
snapshots buffered since the last one, with the engine's whole state, atomically
(:func:`granclog.store.write_checkpoint`).  After every avalanche (and every
deposit chunk but the last) :meth:`CheckpointPolicy.after_work` decides:

* the run file's lock is verified (RunLockedError if another process took a
  deleted ``OUT.lock``);
* ``stop_after`` avalanches ran in this call: checkpoint, stop (``"stopped"``);
* a stop signal arrived (:meth:`CheckpointPolicy.install_signals`, or
  :meth:`CheckpointPolicy.request_stop` from another thread):
  checkpoint, raise :class:`granclog.runner.stop.Interrupted`;
* ``output.checkpoint_every_s`` passed since the last checkpoint: checkpoint.

Signals: the first SIGINT/SIGTERM/SIGHUP is only recorded, and acted on at the
end of the current avalanche (or deposit chunk); a second SIGINT aborts at once
with ``KeyboardInterrupt`` (the file still holds the previous checkpoint).
"""

from __future__ import annotations

import signal
import time

from granclog.store import ENGINE_PREFIX, write_checkpoint

from . import stop
from .state import RunState

__all__ = ["CheckpointPolicy", "StopRequested"]


class StopRequested(Exception):
    """``stop_after`` avalanches ran in this call (a checkpoint was written)."""


class CheckpointPolicy:
    """The checkpoints of a run and the signals that stop it (held by ``Runner``).

    Parameters
    ----------
    every_s : float
        ``output.checkpoint_every_s``: the longest time between two checkpoints.

    Attributes
    ----------
    signal : int or None
        The first stop signal that arrived (None: none).
    stop_after : int or None
        Stop after that many avalanches of this call (:meth:`start`).
    n_this_call : int
        The avalanches of this call so far.
    """

    def __init__(self, every_s: float):
        self.every_s = every_s
        self.signal: int | None = None
        self.stop_after: int | None = None
        self.n_this_call = 0
        self._last = time.monotonic()

    def start(self, stop_after: int | None) -> None:
        """Begin a call: no avalanche run yet, the clock of the checkpoints from now."""
        self.stop_after = stop_after
        self.n_this_call = 0
        self._last = time.monotonic()

    def request_stop(self, signum: int) -> None:
        """Stop as the signal ``signum`` stops a run (checkpoint at the end of the current
        avalanche, then Interrupted); for a run outside the main thread, which has no handlers."""
        self.signal = signum

    def install_signals(self) -> dict:
        """Record the first stop signal in :attr:`signal`; a second SIGINT raises
        KeyboardInterrupt.  Returns the old handlers (:func:`granclog.runner.stop.restore`)."""
        def handler(signum, frame):
            if self.signal is not None and signum == signal.SIGINT:
                raise KeyboardInterrupt
            self.signal = signum

        return stop.install(handler)

    def checkpoint(self, st: RunState) -> None:
        """Write the buffered records and snapshots and the engine's state to the run file."""
        eng = st.engine
        st.counters["deposited"] = int(eng.n_deposited)
        st.counters["elapsed_s"] = st.elapsed()
        counters = dict(st.counters)
        for k, v in eng.counters.items():
            counters[ENGINE_PREFIX + k] = int(v)
        hist = dict(eng.histograms())
        hist.update(st.own_hist)
        write_checkpoint(
            st.out, st.cfg, stage=st.stage, counters=counters,
            engine_state=eng.state_dict(), histograms=hist, pending=st.pending, lock=st.lock,
            author=st.cfg.output.author or None,
        )
        self._last = time.monotonic()

    def after_work(self, st: RunState, count_avalanche: bool = True) -> None:
        """The policy after an avalanche (or, ``count_avalanche=False``, a deposit chunk)."""
        st.lock.verify()  # one os.stat; recreates a deleted OUT.lock (granclog.store.lock)
        if count_avalanche:
            self.n_this_call += 1
            if self.stop_after is not None and self.n_this_call >= self.stop_after:
                self.checkpoint(st)
                raise StopRequested
        if self.signal is not None:
            self.checkpoint(st)
            name = signal.Signals(self.signal).name
            c = st.counters
            raise stop.Interrupted(
                self.signal,
                f"interrupted by {name}: checkpoint written to {st.out} at stage {st.stage!r} "
                f"({c['measured']}/{st.cfg.protocol.avalanches} avalanches measured); "
                "run the same command again to resume",
            )
        if time.monotonic() - self._last >= self.every_s:
            self.checkpoint(st)
