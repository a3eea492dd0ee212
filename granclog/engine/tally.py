"""The work tally: where an engine's visits and moves go (``Engine.tally``).

The avalanche kernel keeps it in two small arrays, ``tally`` (int64, the
``layout.T_*`` slots) and ``tallyx`` (float64, ``layout.TX_*``), at the cost
of an increment per visit and a length per fall or roll. It counts visits by
outcome (``geometry.ST_*``) and falls and rolls by the length of the move
(the Euclidean distance from the old to the new centre, minimum image in x)
in the bins of ``MOVE_LENGTH_EDGES``. It also keeps the scratch of the
current time step (the avalanche's moves before it, its longest fall or
roll), which says why a truncated avalanche was cut (``truncation_text``).
The tally is never persisted: it is not part of the engine's state.
"""
import math

import numpy as np

from ._jit import jit
from .geometry import ST_NAMES, min_image
from .layout import NTALLY, NTALLYX, T_MOVE_LEN, T_STEP_MOVES0, T_VISITS, TX_STEP_LONGEST

#: the edges of the move length bins: < 1e-9, [1e-9, 1e-6), [1e-6, 1e-4), [1e-4, 1e-2), >= 1e-2
MOVE_LENGTH_EDGES = (1e-9, 1e-6, 1e-4, 1e-2)
NLENGTH_BINS = len(MOVE_LENGTH_EDGES) + 1


def new_tally():
    """The zeroed tally arrays ``(tally, tallyx)`` of one engine."""
    return np.zeros(NTALLY, dtype=np.int64), np.zeros(NTALLYX)


@jit
def length_bin(d):
    """The bin of a move of length d (0 .. 4, by ``MOVE_LENGTH_EDGES``)."""
    e = MOVE_LENGTH_EDGES
    return int(d >= e[0]) + int(d >= e[1]) + int(d >= e[2]) + int(d >= e[3])


@jit
def tally_step(moves, tally, tallyx):
    """A time step begins, after ``moves`` moves of its avalanche."""
    tally[T_STEP_MOVES0] = moves
    tallyx[TX_STEP_LONGEST] = 0.0


@jit
def tally_move(x, y, nx, ny, Lx, tally, tallyx):
    """A fall or roll from (x, y) to (nx, ny) was made."""
    dx = min_image(nx - x, Lx)
    dy = ny - y
    d = math.sqrt(dx * dx + dy * dy)
    tally[T_MOVE_LEN + length_bin(d)] += 1
    if d > tallyx[TX_STEP_LONGEST]:
        tallyx[TX_STEP_LONGEST] = d


def tally_dict(tally) -> dict:
    """The counts of the tally array ``tally`` (``Engine.tally`` documents them)."""
    return {"visits": {name: int(tally[T_VISITS + st]) for st, name in enumerate(ST_NAMES)},
            "moves_by_length": [int(v) for v in tally[T_MOVE_LEN:T_MOVE_LEN + NLENGTH_BINS]],
            "length_edges": MOVE_LENGTH_EDGES}


def truncation_text(moves, rho, tally, tallyx) -> str:
    """Why an avalanche of ``moves`` moves and ``rho`` exits was cut: its last time step."""
    return (f"its last time step made {moves - int(tally[T_STEP_MOVES0])} moves, the longest fall "
            f"or roll {float(tallyx[TX_STEP_LONGEST]):.3g}; {rho} grains left during it")
