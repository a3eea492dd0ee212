"""The text formats: extended XYZ and the LAMMPS dump, one frame after another.

Both write every number so that it reads back exactly (Python's shortest
round-trip ``repr`` of a float64), ``z = 0`` for every grain, and NaN as
``nan``.  Each frame carries the mark :data:`MARK` that
:func:`granclog.export.formats.written_by_export` looks for (in the first
frame's comment line, or its ``ITEM: TIMESTEP`` line).
"""

from __future__ import annotations

from granclog import __version__

from .frames import TYPES, Frame, Scene, particles

__all__ = ["MARK", "ExtxyzWriter", "LammpsWriter"]

#: the words that mark a file as written by ``granclog export``
MARK = "granclog export"

#: the per-grain columns of an extended XYZ frame, as its ``Properties`` key names them
XYZ_PROPERTIES = "species:S:1:pos:R:3:id:I:1:radius:R:1:grain:I:1:dr:R:1:moved:I:1:redeposited:I:1"

#: the per-grain columns of a LAMMPS dump frame
LAMMPS_COLUMNS = "id type x y z radius grain dr moved redeposited"


def _columns(scene: Scene, frame: Frame):
    """Each particle's index, type id, x, y, dr, moved and redeposited as Python numbers:
    the grains, then the fixed grains (:func:`granclog.export.frames.particles`)."""
    p = particles(scene, frame)
    pos = p.positions
    return enumerate(zip(p.typeid.tolist(), pos[:, 0].tolist(), pos[:, 1].tolist(), p.dr.tolist(),
                         p.moved.tolist(), p.redeposited.tolist()))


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
    With fixed grains the block holds ``N + F`` particles, the fixed grains
    last with the species ``fixed`` (the grains' is ``grain``), and the comment
    line says ``fixed_grains=F`` after ``hole_edge``.
    """

    def write(self, frame: Frame) -> None:
        s, r = self.scene, repr(self.scene.radius)
        fixed = f" fixed_grains={s.F}" if s.F else ""
        pbc = "T" if s.periodic_x else "F"
        head = (f'Lattice="{s.Lx!r} 0 0 0 {s.Ly!r} 0 0 0 {2 * s.radius!r}" Origin="0 0 {-s.radius!r}" '
                f'pbc="{pbc} F F" Properties={XYZ_PROPERTIES} step={frame.step} time={frame.time!r} '
                f'floor_y=0 hole="{s.hole[0]!r} {s.hole[1]!r}" hole_edge={s.edge}{fixed} '
                f'file_type="{s.file_type}" granclog_export="{MARK} {__version__}"')
        rows = "".join(f"{TYPES[t]} {x!r} {y!r} 0 {g + 1} {r} {g} {d!r} {m} {p}\n"
                       for g, (t, x, y, d, m, p) in _columns(s, frame))
        self.fh.write(f"{s.count}\n{head}\n{rows}")


class LammpsWriter(_TextWriter):
    """A LAMMPS text dump: ``ITEM: TIMESTEP`` (the frame's step), ``ITEM: NUMBER OF ATOMS``,
    ``ITEM: BOX BOUNDS pp ff pp`` (``0 Lx``, ``0 Ly``, ``-r r``) and ``ITEM: ATOMS``
    with :data:`LAMMPS_COLUMNS` (``id`` is the grain index + 1, LAMMPS's ids being
    positive; ``type`` 1).  The words after ``ITEM: TIMESTEP`` (which readers skip)
    carry :data:`MARK`, the time, the floor and the hole.  With fixed grains the
    frame holds ``N + F`` atoms, the fixed grains last with ``type`` 2, and the
    words say ``F fixed grains, type 2`` after the hole."""

    def write(self, frame: Frame) -> None:
        s, r = self.scene, repr(self.scene.radius)
        fixed = f"; {s.F} fixed grains, type 2" if s.F else ""
        note = (f"({MARK} {__version__}; {s.file_type}; time {frame.time!r}; floor y = 0; "
                f"hole {s.hole[0]!r} < x < {s.hole[1]!r}, {s.edge}{fixed})")
        rows = "".join(f"{g + 1} {t + 1} {x!r} {y!r} 0 {r} {g} {d!r} {m} {p}\n"
                       for g, (t, x, y, d, m, p) in _columns(s, frame))
        self.fh.write(f"ITEM: TIMESTEP {note}\n{frame.step}\nITEM: NUMBER OF ATOMS\n{s.count}\n"
                      f"ITEM: BOX BOUNDS {'pp' if s.periodic_x else 'ff'} ff pp\n0 {s.Lx!r}\n0 {s.Ly!r}\n{-s.radius!r} {s.radius!r}\n"
                      f"ITEM: ATOMS {LAMMPS_COLUMNS}\n{rows}")
