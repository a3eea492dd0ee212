"""Whether any grain can pass the hole: the kernels' rule, in floating point.

The kernels (numba, which this module does not import) decide where a grain
leaves; :func:`hole_passes` asks their floor and edge tests (the numpy twins of
``granclog.engine.space_np``) and repeats their other expressions operation for operation,
so that the warning "no grain can pass the hole" holds exactly where they let
no grain out (``tests/test_hole_passage.py`` drops grains at the float where
passage starts and checks it against the engine).

* ``line``: a grain touching the floor with ``abs(x - xc) < R`` leaves
  (``space.floor_state``), so any ``R > 0`` lets the grain at ``x = xc`` out.
* ``corner``: the edges are the points ``xc -+ R`` with ``xc = 0.5 Lx``
  (``kparams.pack``, ``space.edge_dx``). A grain leaves when its centre
  reaches ``y <= 0`` between them. Falling, it is stopped by an edge less
  than ``r`` away horizontally (``geometry.fall_target``), so it falls through
  only when the edges are ``2r`` or more apart. Rolling about one edge into
  the hole, it is stopped by the other unless the path comes no more than
  eta inside it (``geometry.entry_angle``: ``c - abs(D - a) < eta``, with
  ``c = a = r`` and ``D`` the distance between the edges): a grain then
  passes a gap narrower than ``2r`` by less than eta, overlapping the edge
  by that much. A path about a grain cannot reach ``y <= 0`` between the edges
  (the floor holds its pivot at ``y >= r`` beside the hole).
"""

from __future__ import annotations

from granclog.engine.space_np import FLOOR_LEAVE, floor_state, has_edges


def edge_gap(Lx: float, R: float) -> float:
    """The distance between the hole's edges as the kernels place them, at ``xc -+ R``."""
    xc = 0.5 * Lx
    return (xc + R) - (xc - R)


def hole_passes(p) -> bool:
    """Whether a grain can leave through the hole of ``p`` (an ``EngineParams``).

    In the ``corner`` model this is what the kernels require of any passage,
    so a hole it calls blocked lets no grain out. A grain placed beside an edge
    does pass from the first hole size it allows on (``tests/test_hole_passage.py``),
    unless ``delta`` is tiny or eta huge (``delta = 1e-5``, or ``eta = 0.03``):
    there a grain held by one edge reaches ``y = 0`` only in several roll steps,
    the other edge holds it in between, and the first few sizes it allows may
    still let grains out only by a coincidence of positions, or not at all.
    """
    if p.edge == "line":    # the grain resting on the floor line under the hole's centre leaves
        xc = 0.5 * p.Lx
        return bool(floor_state(xc, p.radius, p.Lx, p.radius, p.R, p.edge, p.epsilon)
                    == FLOOR_LEAVE)
    if not has_edges(p.R, p.edge):   # no edges, and the floor covers the hole
        return False
    r, D = p.radius, edge_gap(p.Lx, p.R)
    return D >= 2.0 * r or (D > r and r - abs(D - r) < p.shortest_move())
