"""Export a pile's frames in the formats of the field's tools (OVITO, freud, HOOMD-blue,
the LAMMPS tools): extended XYZ, GSD and the LAMMPS text dump.

The run file (H5MD) stays the record; an export is a view of it, made by
:func:`export` (``granclog export`` on the command line):

- from a run file, its stored snapshots (all, the last, one step or a range
  of steps); from a replay file (``granclog replay``), its frames: every time
  step of the replayed avalanches (or of one of them);
- per grain, in every format: the radius, the grain index (row ``i`` of every
  frame is grain ``i``; ``id = i + 1`` in the text formats), ``dr``,
  ``moved`` and ``redeposited`` (:mod:`granclog.export.frames` defines them);
- the box: ``Lx`` by ``Ly``, periodic in ``x`` only (GSD: see
  :mod:`granclog.export.gsdfile`), 2-d positions written with ``z = 0``; the
  floor (``y = 0``) and the hole (``Lx/2 - R < x < Lx/2 + R``) are properties
  of each frame, not particles, so that every frame holds exactly the N grains;
- a scene's fixed grains, if it has any, in every frame after the N grains, as
  a second particle type ``fixed`` (LAMMPS type 2), the same in every frame
  (:mod:`granclog.export.frames`); without them the files are as before;
- streamed frame by frame (a run file's snapshots are read one at a time)
  into ``OUT.tmp<pid>`` and renamed onto ``OUT``; each format carries a mark
  (:func:`granclog.export.formats.written_by_export`), and an export replaces
  only a file so marked.

Modules: :mod:`~granclog.export.frames` (what is read, per frame and grain),
:mod:`~granclog.export.text` (extended XYZ, LAMMPS), :mod:`~granclog.export.gsdfile`
(GSD), :mod:`~granclog.export.formats` (the writers, the mark),
:mod:`~granclog.export.write` (:func:`export`).  This module imports nothing
heavy, so that the command line can read :data:`FORMATS` at once.
"""

from __future__ import annotations

__all__ = ["FORMATS", "export"]

#: the formats, by the name ``--format`` takes
FORMATS = ("extxyz", "gsd", "lammps")


def export(path, out, fmt: str, **kw):
    """:func:`granclog.export.write.export` (imported on first use)."""
    from .write import export as _export

    return _export(path, out, fmt, **kw)
