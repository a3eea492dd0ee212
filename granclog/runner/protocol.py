"""The protocol of a run, shared by every runner (``run``, ``sweep``, ``tradeoff``, the benchmark).

After the deposit: open the hole (the opening flow, avalanche 0), then burn in
until ``burnin_avalanches`` avalanches ran after the opening *and*
``burnin_outflow`` grains left (the opening flow's outflow counts), then
measure. Each phase is a generator of :class:`~granclog.engine.AvalancheRecord`,
so that a runner does its own bookkeeping (progress, checkpoints, records)
between two avalanches, and resumes a phase from the counts it stored.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator


def _call(f):
    return f()


def burn_in(engine, avalanches: int, outflow: int = 0, *, done_avalanches: int = 0,
            done_outflow: int = 0, step: Callable = _call) -> Iterator:
    """The opening flow (if the hole is closed) and the burn-in avalanches.

    Parameters
    ----------
    engine : granclog.engine.Engine
        Fully deposited.
    avalanches, outflow : int
        The targets: burn-in avalanches after the opening, and grains that left
        (the opening flow included); both must be met.
    done_avalanches, done_outflow : int
        What a resumed run already did of each.
    step : callable, optional
        ``step(engine.avalanche)`` runs one avalanche and returns its record
        (default: call it); a runner passes its guarded call.

    Yields
    ------
    AvalancheRecord
        The opening flow first (``foot == -1``) when the hole was closed, then
        one record per burn-in avalanche.
    """
    n, out = done_avalanches, done_outflow
    if not engine.opened:
        rec = step(engine.open_hole)
        out += rec.rho
        yield rec
    while n < avalanches or out < outflow:
        rec = step(engine.avalanche)
        n += 1
        out += rec.rho
        yield rec


def measure(engine, avalanches: int, *, done: int = 0, step: Callable = _call) -> Iterator:
    """The measured avalanches: ``begin_measurement`` unless it was begun, then
    ``avalanches - done`` avalanches, yielding each record."""
    if not engine.measuring:
        engine.begin_measurement()
    for _ in range(done, avalanches):
        yield step(engine.avalanche)
