"""``EngineArrays``: the engine's arrays, one object, and the kernel tuples built from it once."""
import dataclasses

import pytest

from granclog.engine import Engine, EngineParams
from granclog.engine.arrays import EngineArrays


def test_the_kernel_tuples_hold_the_arrays_themselves():
    e = Engine(EngineParams(Lx=12.0, Ly=40.0, N=20, R=1.5), seed=1)
    a = e.arrays
    assert isinstance(a, EngineArrays)
    assert a.grid == (a.pos, a.cells, a.gcell, a.coltop) and a.grid[0] is a.pos
    assert all(x is y for x, y in zip(a.queue, (a.counters, a.work, a.qkey, a.bq, a.bqbits)))
    assert all(x is y for x, y in zip(a.meas, (a.orig, a.moved_since, a.mflags, a.hist, a.hzero,
                                               a.rec, a.tally, a.tallyx)))
    assert len(a.kernel_arrays()) == 17
    e.deposit(20)
    assert e.positions.base is a.pos          # a view of the engine's own array


def test_the_arrays_are_never_rebound():
    a = Engine(EngineParams(Lx=12.0, Ly=40.0, N=20, R=1.5), seed=1).arrays
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.pos = a.pos.copy()
