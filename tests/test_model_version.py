"""The trajectory hash: the model version names the trajectories the engine makes.

A change to the engine that alters a trajectory must bump ``MODEL_VERSION`` (and
add its hash here) in a commit of its own; any other change, a refactor or a
speed-up, must leave the hash of the current version as it is, bit for bit.
"""
import hashlib
import math

import numpy as np
import pytest

from granclog import MODEL_VERSION
from granclog.engine import Engine, EngineParams

#: sha256 of the positions and records of ``trajectory_digest``'s run, per model version
TRAJECTORY_SHA256 = {
    1: "8a7617eb4529df82929fe9d14bc608077a8066b3c1f21b467e8d9bbdb2afc1fc",
    # only a grain more than eta below stops a fall; a roll that only grazes a
    # touched grain is not blocked by it (no grain hangs in the air)
    2: "7a10e9bca52c0e12a48630befe3ebed4e5d2e8caba7fcdf54b21fa4d712e0696",
}


def trajectory_digest(edge="corner", schedule="active"):
    """Deposit 400 grains, open a hole of R = 2 and run 80 avalanches; hash the
    final positions (their bytes) and every avalanche record."""
    p = EngineParams(Lx=20.0, Ly=80.0, N=400, radius=1.0 / math.sqrt(2.0), R=2.0, edge=edge,
                     schedule=schedule)
    e = Engine(p, seed=7)
    e.deposit(p.N)
    h = hashlib.sha256()
    h.update(np.asarray(e.open_hole(), dtype=np.int64).tobytes())
    for _ in range(80):
        h.update(np.asarray(e.avalanche(), dtype=np.int64).tobytes())
    h.update(np.ascontiguousarray(e.positions).tobytes())
    return h.hexdigest()


def test_trajectory_hash_of_this_model_version():
    assert MODEL_VERSION in TRAJECTORY_SHA256, "a new model version needs its trajectory hash"
    assert trajectory_digest() == TRAJECTORY_SHA256[MODEL_VERSION]


@pytest.mark.parametrize("edge", ["corner", "line"])
def test_sweep_makes_the_same_trajectory(edge):
    assert trajectory_digest(edge, "sweep") == trajectory_digest(edge, "active")
