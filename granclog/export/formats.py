"""The formats an export writes, and the mark by which it knows its own files again.

:data:`WRITERS` maps each name of :data:`granclog.export.FORMATS` to its writer
class (``Writer(path, scene)``, ``write(frame)``, ``close()``).
:func:`written_by_export` reads the head of a file: an export replaces only a
file of its own (of any of the formats), never another.
"""

from __future__ import annotations

from pathlib import Path

from .gsdfile import APPLICATION, GSD_MAGIC, GsdWriter
from .text import MARK, ExtxyzWriter, LammpsWriter

__all__ = ["WRITERS", "written_by_export"]

WRITERS = {"extxyz": ExtxyzWriter, "gsd": GsdWriter, "lammps": LammpsWriter}

_HEAD = 4096


def written_by_export(path) -> bool:
    """Whether the file ``path`` carries the mark of ``granclog export`` in any format.

    Extended XYZ: a first line with the number of grains and a comment line
    with the key ``granclog_export``; LAMMPS dump: a first line ``ITEM:
    TIMESTEP (granclog export ...``; GSD: the header's ``application``
    ``granclog export ...``.  False for anything else (an unreadable file too).
    """
    try:
        with open(Path(path), "rb") as fh:
            head = fh.read(_HEAD)
    except OSError:
        return False
    mark = MARK.encode()
    if head.startswith(GSD_MAGIC):
        at, n = APPLICATION
        return head[at:at + n].startswith(mark)
    lines = head.split(b"\n", 2)
    if lines[0].startswith(b"ITEM: TIMESTEP (" + mark):
        return True
    return len(lines) > 2 and lines[0].strip().isdigit() and b'granclog_export="' + mark in lines[1]
