"""The record schema (granclog.records) against the kernel, the engine and the runner's buffers."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from granclog.records import EVENTS, RECORD_FIELDS, SERIES, AvalancheRecord, required_names
from granclog.store import Pending
from tests.conftest import cli_env


def test_kernel_record_slots_are_in_schema_order():
    """The kernel fills rec[R_*]; the engine reads rec[:len(RECORD_FIELDS)] in schema order."""
    from granclog.engine import layout

    kernel = [s for s in SERIES if s.slot is not None]
    assert [s.name for s in kernel] == list(RECORD_FIELDS)
    for i, s in enumerate(kernel):
        assert getattr(layout, s.slot) == i, s.name
    assert layout.NREC == len(RECORD_FIELDS)
    assert {n for n in dir(layout) if n.startswith("R_")} == {s.slot for s in kernel}
    assert SERIES[:len(kernel)] == tuple(kernel)  # the kernel's series come first


def test_engine_record_is_the_schema_record():
    from granclog import engine

    assert engine.AvalancheRecord is AvalancheRecord and engine.RECORD_FIELDS == RECORD_FIELDS
    assert AvalancheRecord._fields == RECORD_FIELDS
    for name in RECORD_FIELDS:
        assert f"{name} : int" in AvalancheRecord.__doc__


def test_schema_is_consistent():
    names = [s.name for s in SERIES] + [e.name for e in EVENTS]
    assert len(set(names)) == len(names) and "burnin" not in names  # /observables/burnin is a group
    for s in SERIES:
        assert np.dtype(s.dtype).kind in "if" and s.doc and "\n" not in s.doc
        assert s.required or s.slot is None  # the kernel fills every avalanche's record
    assert SERIES[0].required  # the store keeps a group's shared step and time under it
    by_name = {s.name: s for s in SERIES}
    for e in EVENTS:
        count = by_name[e.count]
        assert count.required and count.dtype == "int64" and count.since == e.since
    assert required_names(1) == RECORD_FIELDS
    assert required_names(2) == RECORD_FIELDS + ("redeposits", "redeposited")
    assert not {"arch_size", "arch_span"} & set(required_names(2))


def test_records_import_nothing_heavy():
    code = ("import sys, granclog.records\n"
            "heavy = [m for m in ('numba', 'h5py', 'granclog.engine', 'granclog.store') if m in sys.modules]\n"
            "print(heavy)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=cli_env(),
                       timeout=60)
    assert p.returncode == 0 and p.stdout.strip() == "[]", p.stdout + p.stderr


def _row(i):
    return dict(rho=i + 1, duration=2 * i, moves=3 * i, moved_grains=i, foot=i % 2, truncated=0)


def test_pending_derives_the_counts_and_refuses_bad_records():
    p = Pending()
    p.add(_row(0), step=6, time=10.0, burnin=False, events={"redeposited": [4, 9]})
    p.add(_row(1), step=7, time=12.0, burnin=False, events={"redeposited": [3]})
    cols = p.measured.columns()
    np.testing.assert_array_equal(cols.values["redeposits"], [2, 1])
    vals, steps, times = cols.events["redeposited"]
    np.testing.assert_array_equal(vals, [4, 9, 3])
    np.testing.assert_array_equal(steps, [6, 6, 7])
    np.testing.assert_array_equal(times, [10.0, 10.0, 12.0])
    assert len(p) == 2
    with pytest.raises(ValueError, match="unknown series \\['colour'\\]"):
        p.add({**_row(2), "colour": 1}, step=8, time=1.0, burnin=False, events={"redeposited": []})
    bad = _row(2)
    del bad["foot"]
    with pytest.raises(ValueError, match="missing required series \\['foot'\\]"):
        p.add(bad, step=8, time=1.0, burnin=False, events={"redeposited": []})
    with pytest.raises(ValueError, match="lacks the event lists \\['redeposited'\\]"):
        p.add(_row(2), step=8, time=1.0, burnin=False, events={})
    with pytest.raises(ValueError, match="unknown series \\['redeposits'\\]"):  # derived, not given
        p.add({**_row(2), "redeposits": 1}, step=8, time=1.0, burnin=False, events={"redeposited": [1]})
    with pytest.raises(ValueError, match="for every avalanche of a run or for none"):
        p.add({**_row(2), "arch_size": 3, "arch_span": 2.0}, step=8, time=1.0, burnin=False,
              events={"redeposited": [1]})
    assert len(p) == 2 and len(p.measured.events["redeposited"]) == 2  # nothing half-added


def _engine(arches=False, N=300, seed=3):
    from granclog.engine import Engine, EngineParams, MeasureSpec

    e = Engine(EngineParams(Lx=20.0, Ly=60.0, N=N, R=1.5), seed, MeasureSpec(arches=arches))
    e.deposit(N)
    return e


def test_left_grains_against_the_positions():
    """The grains left_grains names are those that jumped up (re-deposited on the pile):
    a grain that stays in the bin only falls and rolls down, by at most delta per time step."""
    e = _engine()
    assert e.left_grains().size == 0  # nothing ran yet
    rec = e.open_hole()
    assert 0 <= e.left_grains().size <= rec.rho
    delta = e.params.delta
    total = 0
    for _ in range(200):
        before, feet = e.positions.copy(), e.feet()
        rec = e.avalanche()
        left = e.left_grains()
        assert left.dtype == np.int64 and np.all(np.diff(left) > 0)  # sorted, each once
        assert 1 <= left.size <= rec.rho and feet[rec.foot] in left  # the deleted foot left
        dx = (e.positions[:, 0] - before[:, 0] + 10.0) % 20.0 - 10.0
        dy = e.positions[:, 1] - before[:, 1]
        np.testing.assert_array_equal(np.flatnonzero(dy > 0), left)
        stayed = np.setdiff1d(np.arange(e.params.N), left)
        assert np.all(np.hypot(dx, dy)[stayed] <= rec.duration * delta * (1 + 1e-9))
        total += left.size
    assert e.counters["avalanches"] == 201 and total > 200


def test_the_engine_gives_one_arch_per_measured_avalanche():
    from granclog.engine import Engine
    from granclog.engine.arch import arch_stats

    e = _engine(arches=True)
    e.open_hole()
    e.avalanche()
    assert e.last_arch is None  # not measuring yet
    e.begin_measurement()
    assert e.last_arch is None
    p = e.params
    for _ in range(30):
        expect = arch_stats(e.positions.copy(), p.Lx, p.radius, p.R, p.epsilon, p.edge)
        e.avalanche()
        size, span = e.last_arch
        assert isinstance(size, int) and isinstance(span, float)
        assert size == expect[0] and size >= 1 and 0 <= span < 10
        np.testing.assert_equal(span, expect[1])
    assert "arch_size" not in e.state_dict()  # the records go to the run file, not the state
    again = Engine.from_state(e.params, e.seed, e.measure, e.state_dict())
    assert again.last_arch is None and again.left_grains().size == 0
    assert _engine(arches=False).last_arch is None
