"""Run files of an older schema, read in this one.

Older schemas are migrated on read (:attr:`RunData.migrated` says how) and
rewritten in this schema by the next checkpoint.  Schemas 1 and 2 kept a copy
of the current positions and ``moved_since`` beside the engine state
(:data:`V2_STATE_COPY`; now the engine state's own are read, and the copy is
not rewritten).  Schema 1 also numbered the
measured records and frames 1, 2, ... by measured avalanche (now B + 1, ...,
with B the burn-in avalanches), stored no record times (rebuilt exactly: an
avalanche runs ``duration + 1 - truncated`` time steps, back from the engine's
counter), kept the arch records in the engine state (now
``/observables/arch_size``, ``arch_span``) and no re-deposits (``redeposits``
is ``records.NOT_RECORDED`` = -1 for its avalanches, ``redeposited`` has no
rows for them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granclog.errors import FileFormatError
from granclog.records import EVENTS, NOT_RECORDED, SERIES, required_names

from .layout import BURNIN, MEASURED, SCHEMA_VERSION, SERIES_BY_NAME
from .rows import Columns

#: where schema 1 kept the arch records: the engine state
V1_ARCH = ("arch_size", "arch_span")
#: the copy of the engine state's positions and moved_since that schemas 1 and 2 kept
V2_STATE_COPY = ("/granclog/state/positions", "/granclog/state/moved_since")


def read_groups_v1(f, path: Path, counters: dict) -> dict[str, Columns]:
    """The records of a schema-1 file, migrated (see the module docstring)."""
    burnin_avalanches = int(counters.get("burnin_avalanches", 0))
    out = {}
    for group, offset in ((MEASURED, burnin_avalanches), (BURNIN, 0)):
        g = f[group]
        values = {}
        for name in required_names(1):
            if name not in g:
                raise FileFormatError(f"{path}: damaged run file: {g.name}/{name} is missing")
            values[name] = g[name]["value"][()]
        steps = g[SERIES[0].name]["step"][()] + offset
        if {len(v) for v in values.values()} | {len(g[n]["step"]) for n in values} != {len(steps)}:
            raise FileFormatError(f"{path}: damaged run file: {g.name} series of unequal lengths")
        values["redeposits"] = np.full(len(steps), NOT_RECORDED, np.int64)
        events = {e.name: (np.zeros(0, e.dtype), np.zeros(0, np.int64), np.zeros(0)) for e in EVENTS}
        out[group] = Columns(steps, np.zeros(len(steps)), values, events)
    eng, meas = f["granclog/state/engine"], out[MEASURED]
    arch = [eng[k][()] if k in eng else np.zeros(0) for k in V1_ARCH]
    if any(len(a) for a in arch):
        if {len(a) for a in arch} != {len(meas.steps)}:
            raise FileFormatError(f"{path}: damaged run file: {len(arch[0])} arch sizes and "
                                  f"{len(arch[1])} spans in /granclog/state/engine for "
                                  f"{len(meas.steps)} measured avalanches")
        for s, a in zip(V1_ARCH, arch):
            meas.values[s] = a.astype(SERIES_BY_NAME[s].dtype)
    _rebuild_times(out, counters, path)
    return out


def _rebuild_times(groups: dict[str, Columns], counters: dict, path: Path) -> None:
    """Fill the record times of a schema-1 file: back from the engine's time step
    counter, avalanche ``s`` ran ``duration + 1 - truncated`` time steps."""
    cols = [groups[BURNIN], groups[MEASURED]]
    steps = np.concatenate([c.steps for c in cols])
    if not len(steps):
        return
    last = int(counters["engine_avalanches"]) - 1
    if not np.array_equal(steps, np.arange(last - len(steps) + 1, last + 1)):
        raise FileFormatError(f"{path}: damaged run file: the records of avalanches "
                              f"{int(steps[0])} .. {int(steps[-1])} do not run without gaps to the "
                              f"engine's last avalanche {last}")
    ran = np.concatenate([c.values["duration"] + 1 - c.values["truncated"] for c in cols])
    after = ran[::-1].cumsum()[::-1] - ran  # time steps run after each avalanche
    times = (int(counters["engine_step"]) - after).astype(np.float64)
    n = len(cols[0].steps)
    cols[0].times, cols[1].times = times[:n], times[n:]


def migration_note(path: Path, schema: int, counters: dict, arch: bool) -> str:
    """What reading a file of ``schema`` changed, in one sentence ("" for this schema)."""
    if schema == SCHEMA_VERSION:
        return ""
    changes = []
    if schema == 1:
        b = int(counters.get("burnin_avalanches", 0))
        moved = ", its arch records moved from the state to /observables" if arch else ""
        changes.append(f"steps on the global avalanche clock (measured avalanche k is step {b} + k), "
                       f"record times rebuilt{moved}; its avalanches' re-deposits were not recorded "
                       f"(redeposits = {NOT_RECORDED})")
    changes.append("the positions and moved_since of its engine state read, their copy "
                   "/granclog/state/positions, moved_since dropped")
    return (f"{path}: a run file of schema {schema}, read as schema {SCHEMA_VERSION}: "
            f"{'; '.join(changes)}; the next checkpoint writes it in schema {SCHEMA_VERSION}")
