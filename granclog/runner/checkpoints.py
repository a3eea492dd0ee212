"""When a run writes its file: the checkpoint policy of :class:`granclog.runner.experiment.Runner`.

A checkpoint (:meth:`CheckpointPolicy.checkpoint`) commits the records and
snapshots buffered since the last one, with the engine's whole state, atomically
(:func:`granclog.store.write_checkpoint`).  After every avalanche (and every
deposit chunk but the last) :meth:`CheckpointPolicy._after_work` decides:

* the run file's lock is verified (RunLockedError if another process took a
  deleted ``OUT.lock``);
* ``stop_after`` avalanches ran in this call: checkpoint, stop (``"stopped"``);
* a stop signal arrived (:meth:`CheckpointPolicy._install_signals`):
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

__all__ = ["CheckpointPolicy", "StopRequested"]


class StopRequested(Exception):
    """``stop_after`` avalanches ran in this call (a checkpoint was written)."""


class CheckpointPolicy:
    """The checkpoints of a run and the signals that stop it (a base of ``Runner``).

    Reads the runner's ``engine``, ``cfg``, ``out``, ``stage``, ``counters``,
    ``own_hist``, ``pending``, ``stop_after`` and the bookkeeping its ``_setup``
    and ``run`` set (``_lock``, ``_signal``, ``_n_this_call``, ``_elapsed0``,
    ``_t_start``, ``_last_ckpt``).
    """

    def _install_signals(self) -> dict:
        """Record the first stop signal in ``_signal``; a second SIGINT raises
        KeyboardInterrupt.  Returns the old handlers (:func:`granclog.runner.stop.restore`)."""
        def handler(signum, frame):
            if self._signal is not None and signum == signal.SIGINT:
                raise KeyboardInterrupt
            self._signal = signum

        return stop.install(handler)

    def checkpoint(self) -> None:
        """Write the buffered records and snapshots and the engine's state to the run file."""
        eng = self.engine
        self.counters["deposited"] = int(eng.n_deposited)
        self.counters["elapsed_s"] = self._elapsed0 + (time.monotonic() - self._t_start)
        counters = dict(self.counters)
        for k, v in eng.counters.items():
            counters[ENGINE_PREFIX + k] = int(v)
        hist = dict(eng.histograms())
        hist.update(self.own_hist)
        write_checkpoint(
            self.out, self.cfg, stage=self.stage, counters=counters,
            engine_state=eng.state_dict(), histograms=hist, pending=self.pending, lock=self._lock,
            author=self.cfg.output.author or None,
        )
        self._last_ckpt = time.monotonic()

    def _after_work(self, count_avalanche: bool = True) -> None:
        """The policy after an avalanche (or, ``count_avalanche=False``, a deposit chunk)."""
        if self._lock is not None:
            self._lock.verify()  # one os.stat; recreates a deleted OUT.lock (see store.py)
        if count_avalanche:
            self._n_this_call += 1
            if self.stop_after is not None and self._n_this_call >= self.stop_after:
                self.checkpoint()
                raise StopRequested
        if self._signal is not None:
            self.checkpoint()
            name = signal.Signals(self._signal).name
            c = self.counters
            raise stop.Interrupted(
                self._signal,
                f"interrupted by {name}: checkpoint written to {self.out} at stage {self.stage!r} "
                f"({c['measured']}/{self.cfg.protocol.avalanches} avalanches measured); "
                "run the same command again to resume",
            )
        if time.monotonic() - self._last_ckpt >= self.cfg.output.checkpoint_every_s:
            self.checkpoint()
