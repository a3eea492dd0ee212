"""The per-avalanche record schema: every series a run file holds per avalanche.

This is the one definition of the records.  The engine's :class:`AvalancheRecord`
and :data:`RECORD_FIELDS` (the series the numba kernel fills, in the order of
its record slots ``granclog.engine.layout.R_*``), the runner's buffers and the
run file's ``/observables`` elements (:mod:`granclog.store`) all derive from
:data:`SERIES` and :data:`EVENTS`.  The module imports no numba (nor anything
of granclog), so that reading run files stays light.

Evolving the schema: a new series gets ``since`` = the new
``granclog.store.SCHEMA_VERSION``; a file of an older schema lacks it and is
read all the same (a required series is required only of files of its
schema or later).

Step clock (see :mod:`granclog.store`): the record of avalanche ``s`` (the
opening flow is 0, then 1, 2, ... over the burn-in and the measurement) has
``step = s`` and ``time`` = the engine's time step counter at its end.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

__all__ = ["Series", "EventList", "SERIES", "EVENTS", "RECORD_FIELDS", "AvalancheRecord",
           "NOT_RECORDED", "required_names"]

#: the value of a count series (``redeposits``) for an avalanche whose events
#: were not recorded (run by a granclog of an older schema, before they were)
NOT_RECORDED = -1


@dataclass(frozen=True)
class Series:
    """One per-avalanche series: one value per avalanche.

    Attributes
    ----------
    name : str
        The element name, ``/observables/<name>``.
    dtype : str
        The numpy dtype of its values (``"int64"``, ``"float64"``).
    doc : str
        What a value is, in one line.
    required : bool
        Written for every avalanche (True), or only when measured (optional,
        e.g. ``arch_size`` with ``measure.arches``).
    since : int
        The run-file schema version that introduced it: a required series is
        required only of files of that schema or later.
    slot : str or None
        For a series the kernel fills: the name of its record slot in
        ``granclog.engine.layout`` (``"R_RHO"``); its position among the
        kernel's series is that slot's index.
    """

    name: str
    dtype: str
    doc: str
    required: bool = True
    since: int = 1
    slot: str | None = None


@dataclass(frozen=True)
class EventList:
    """A variable number of values per avalanche, stored flat.

    Attributes
    ----------
    name : str
        The element name, ``/observables/<name>``; each row is one event and
        its ``step`` is the avalanche it happened in (non-decreasing).
    dtype : str
        The numpy dtype of its values.
    doc : str
        What a value is, in one line.
    count : str
        The per-avalanche series (in :data:`SERIES`) holding how many rows
        each avalanche has (:data:`NOT_RECORDED` where they were not recorded).
    since : int
        The run-file schema version that introduced it.
    """

    name: str
    dtype: str
    doc: str
    count: str
    since: int = 1


#: every per-avalanche series; the kernel's ones first, in the order of its record slots
SERIES: tuple[Series, ...] = (
    Series("rho", "int64", "outflow: grains that left through the hole, the deleted foot included "
           "(a re-deposited grain that falls straight through again counts once more)",
           slot="R_RHO"),
    Series("duration", "int64", "time steps in which at least one grain moved", slot="R_DURATION"),
    Series("moves", "int64", "grain moves made", slot="R_MOVES"),
    Series("moved_grains", "int64", "distinct grains that moved, left or were deleted",
           slot="R_MOVED"),
    Series("foot", "int64", "the deleted foot: 0 left, 1 right, -1 none (the opening flow)",
           slot="R_FOOT"),
    Series("truncated", "int64", "1 if the avalanche was cut at dynamics.max_steps time steps, else 0",
           slot="R_TRUNC"),
    Series("redeposits", "int64", "distinct grains that left and were re-deposited (the deleted foot "
           "included): the rows of redeposited at this step; -1: not recorded", since=2),
    Series("arch_size", "int64", "grains in the arch over the hole that the avalanche broke, both "
           "bases included, measured on the pile before it (0: no arch); only with measure.arches",
           required=False, since=2),
    Series("arch_span", "float64", "horizontal distance across the hole between the centres of that "
           "arch's end grains (0.0 for a one-grain arch, NaN without one); only with measure.arches",
           required=False, since=2),
)

#: every per-event element
EVENTS: tuple[EventList, ...] = (
    EventList("redeposited", "int64", "index of a grain that left in the avalanche of this step and "
              "was re-deposited (it keeps its index)", count="redeposits", since=2),
)

#: the series the engine's kernel fills, in the order of its record slots
RECORD_FIELDS: tuple[str, ...] = tuple(s.name for s in SERIES if s.slot is not None)


def required_names(schema_version: int) -> tuple[str, ...]:
    """The series and event lists a run file of ``schema_version`` must hold.

    Parameters
    ----------
    schema_version : int
        The file's schema.

    Returns
    -------
    tuple of str
        The required series introduced at or before that schema, then the
        event lists introduced at or before it, in schema order.
    """
    return (tuple(s.name for s in SERIES if s.required and s.since <= schema_version)
            + tuple(e.name for e in EVENTS if e.since <= schema_version))


def _record_doc() -> str:
    lines = ["What one avalanche (or the opening flow) did, as the kernel counts it (plain ints).",
             "",
             "Derived from :data:`granclog.records.SERIES`: its fields are :data:`RECORD_FIELDS`,",
             "in the order of the kernel's record slots.",
             "",
             "Attributes",
             "----------"]
    for s in SERIES:
        if s.slot is not None:
            lines += [f"{s.name} : int", f"    {s.doc[0].upper()}{s.doc[1:]}."]
    return "\n".join(lines) + "\n"


AvalancheRecord = NamedTuple("AvalancheRecord", [(name, int) for name in RECORD_FIELDS])
AvalancheRecord.__doc__ = _record_doc()
