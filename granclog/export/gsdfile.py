"""GSD (the HOOMD-blue schema), written with the ``gsd`` package in double precision.

A HOOMD box is centred on the origin, so every position is shifted by
``(-Lx/2, -Ly/2)``: the floor is at ``y = -Ly/2``, the hole at
``-R < x < R``.  ``configuration.box = [Lx, Ly, 0, 0, 0, 0]`` with
``configuration.dimensions = 2``; ``configuration.step`` is the frame's step.
HOOMD boxes are periodic in every direction: the file cannot say that ``y``
is not (the pile never reaches the top, so no grain meets its image there);
``log/granclog/pbc = [1, 0]`` says it.  Per grain: ``particles.diameter``
(``2r``), type ``grain`` and, as ``log/particles/<name>`` (which OVITO reads
as particle properties), ``grain``, ``dr``, ``moved``, ``redeposited``; the
particles are in the order of their index in every frame.  Per frame:
``log/granclog/time``, ``log/granclog/floor_y``, ``log/granclog/hole``
(``[x0, x1]``, shifted as the positions).  The GSD header's ``application``
is ``granclog export <version>``, the mark of :func:`written_by_export`.
With fixed grains every frame holds ``N + F`` particles: ``particles.types``
is ``["grain", "fixed"]`` and the fixed grains come last with ``typeid`` 1
(and ``grain`` their index ``N .. N + F - 1``, ``dr``, ``moved``,
``redeposited`` 0); without them ``particles.types`` is ``["grain"]``.
"""

from __future__ import annotations

import numpy as np

from granclog import __version__
from granclog.errors import ConfigError

from .frames import TYPES, Frame, Scene, particles
from .text import MARK

__all__ = ["GsdWriter", "require_gsd", "GSD_MAGIC"]

#: the first 8 bytes of every GSD file
GSD_MAGIC = bytes.fromhex("df65df65df65df65")
#: the offset and length of the ``application`` field in the GSD file header
APPLICATION = (48, 64)
#: the hoomd schema version of double-precision files (gsd >= 5.0)
SCHEMA = [2, 0]


def require_gsd():
    """The ``gsd`` package (>= 5.0, the first that writes double precision).

    Raises
    ------
    ConfigError
        (``--format``) it is not installed, or too old.
    """
    try:
        import gsd.fl
        import gsd.hoomd
        import gsd.version
    except ImportError:
        raise ConfigError("--format", "gsd needs the gsd package (>= 5.0, Python >= 3.11): "
                          "pip install gsd") from None
    if int(gsd.version.version.split(".")[0]) < 5:
        raise ConfigError("--format", f"gsd needs the gsd package >= 5.0 (double precision), "
                          f"found {gsd.version.version}: pip install -U gsd")
    return gsd


class GsdWriter:
    """A GSD file of hoomd schema 2.0 (double precision), one frame after another."""

    def __init__(self, path, scene: Scene):
        gsd = require_gsd()
        self.scene = scene
        self.shift = np.array([0.5 * scene.Lx, 0.5 * scene.Ly])
        self.file = gsd.fl.open(str(path), "w", application=f"{MARK} {__version__}", schema="hoomd",
                                schema_version=SCHEMA)
        self.traj = gsd.hoomd.HOOMDTrajectory(self.file, precision="double")
        self.hoomd = gsd.hoomd

    def write(self, frame: Frame) -> None:
        s, N = self.scene, self.scene.count
        p = particles(s, frame)
        f = self.hoomd.Frame()
        f.configuration.step = frame.step
        f.configuration.dimensions = 2
        f.configuration.box = [s.Lx, s.Ly, 0, 0, 0, 0]
        f.particles.N = N
        f.particles.types = list(TYPES if s.F else TYPES[:1])
        f.particles.typeid = p.typeid.astype(np.uint32)
        f.particles.position = np.column_stack([p.positions - self.shift, np.zeros(N)])
        f.particles.diameter = np.full(N, 2 * s.radius)
        f.log.update({"particles/grain": np.arange(N, dtype=np.int64), "particles/dr": p.dr,
                      "particles/moved": p.moved, "particles/redeposited": p.redeposited,
                      "granclog/time": np.array([frame.time]),
                      "granclog/floor_y": np.array([-self.shift[1]]),
                      "granclog/hole": np.array(s.hole) - self.shift[0],
                      "granclog/pbc": np.array([int(self.scene.periodic_x), 0], np.int32)})
        self.traj.append(f)

    def close(self) -> None:
        self.file.close()
