"""The text formats: extended XYZ and the LAMMPS dump, one frame after another.

Both write every number so that it reads back exactly (Python's shortest
round-trip ``repr`` of a float64), ``z = 0`` for every grain, and NaN as
``nan``.  Each frame carries the mark :data:`MARK` that
:func:`granclog.export.formats.written_by_export` looks for (in the first
frame's comment line, or its ``ITEM: TIMESTEP`` line).
"""

from __future__ import annotations

from granclog import __version__

from .frames import Frame, Scene

__all__ = ["MARK", "ExtxyzWriter", "LammpsWriter"]

#: the words that mark a file as written by ``granclog export``
MARK = "granclog export"

#: the per-grain columns of an extended XYZ frame, as its ``Properties`` key names them
XYZ_PROPERTIES = "species:S:1:pos:R:3:id:I:1:radius:R:1:grain:I:1:dr:R:1:moved:I:1:redeposited:I:1"

#: the per-grain columns of a LAMMPS dump frame
LAMMPS_COLUMNS = "id type x y z radius grain dr moved redeposited"


def _columns(frame: Frame):
    """Each grain's index, x, y, dr, moved and redeposited as Python numbers."""
    pos = frame.positions
    return enumerate(zip(pos[:, 0].tolist(), pos[:, 1].tolist(), frame.dr.tolist(),
                         frame.moved.tolist(), frame.redeposited.tolist()))


class _TextWriter:
    def __init__(self, path, scene: Scene):
        self.scene = scene
        self.fh = open(path, "w", encoding="ascii", newline="\n")

    def close(self) -> None:
        self.fh.close()


class ExtxyzWriter(_TextWriter):
    """Extended XYZ (as OVITO and ASE read it): one block of ``N + 2`` lines a frame.

    The comment line holds the cell (``Lattice``: ``Lx``, ``Ly`` and a slab
    ``2r`` thick around ``z = 0``, from ``Origin = (0, 0, -r)``),
    ``pbc="T F F"``, ``Properties`` (:data:`XYZ_PROPERTIES`; ``id`` is the
    grain index + 1, ``grain`` the index), the frame's ``step`` and ``time``,
    and the floor and the hole: ``floor_y=0``, ``hole="x0 x1"``, ``hole_edge``.
    """

    def write(self, frame: Frame) -> None:
        s, r = self.scene, repr(self.scene.radius)
        head = (f'Lattice="{s.Lx!r} 0 0 0 {s.Ly!r} 0 0 0 {2 * s.radius!r}" Origin="0 0 {-s.radius!r}" '
                f'pbc="T F F" Properties={XYZ_PROPERTIES} step={frame.step} time={frame.time!r} '
                f'floor_y=0 hole="{s.hole[0]!r} {s.hole[1]!r}" hole_edge={s.edge} '
                f'file_type="{s.file_type}" granclog_export="{MARK} {__version__}"')
        rows = "".join(f"grain {x!r} {y!r} 0 {g + 1} {r} {g} {d!r} {m} {p}\n"
                       for g, (x, y, d, m, p) in _columns(frame))
        self.fh.write(f"{s.N}\n{head}\n{rows}")


class LammpsWriter(_TextWriter):
    """A LAMMPS text dump: ``ITEM: TIMESTEP`` (the frame's step), ``ITEM: NUMBER OF ATOMS``,
    ``ITEM: BOX BOUNDS pp ff pp`` (``0 Lx``, ``0 Ly``, ``-r r``) and ``ITEM: ATOMS``
    with :data:`LAMMPS_COLUMNS` (``id`` is the grain index + 1, LAMMPS's ids being
    positive; ``type`` 1).  The words after ``ITEM: TIMESTEP`` (which readers skip)
    carry :data:`MARK`, the time, the floor and the hole."""

    def write(self, frame: Frame) -> None:
        s, r = self.scene, repr(self.scene.radius)
        note = (f"({MARK} {__version__}; {s.file_type}; time {frame.time!r}; floor y = 0; "
                f"hole {s.hole[0]!r} < x < {s.hole[1]!r}, {s.edge})")
        rows = "".join(f"{g + 1} 1 {x!r} {y!r} 0 {r} {g} {d!r} {m} {p}\n"
                       for g, (x, y, d, m, p) in _columns(frame))
        self.fh.write(f"ITEM: TIMESTEP {note}\n{frame.step}\nITEM: NUMBER OF ATOMS\n{s.N}\n"
                      f"ITEM: BOX BOUNDS pp ff pp\n0 {s.Lx!r}\n0 {s.Ly!r}\n{-s.radius!r} {s.radius!r}\n"
                      f"ITEM: ATOMS {LAMMPS_COLUMNS}\n{rows}")
