"""Judging a run file: readable (:func:`check_file`), and a stored pile the engine can
continue from (:func:`check_state`, :func:`bad_grain`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granclog.engine.space_np import centre_range, first_overlap, floor_under, x_period
from granclog.errors import FileFormatError

from .data import RunData
from .read import load_run


def check_file(path: str | Path) -> None:
    """Raise :class:`FileFormatError` unless ``path`` is a readable granclog run file.

    Parameters
    ----------
    path : str or Path
        The file to check; read as by ``load_run(path, arrays=False)``.

    Raises
    ------
    FileFormatError
        As :func:`load_run`.  Neither the model version nor the stored pile
        is judged (see :func:`require_model_version`, :func:`check_state`).
    """
    load_run(path, arrays=False)


def check_state(data: RunData) -> None:
    """Refuse a run file whose stored pile the engine cannot continue from.

    Judges the engine state (``/granclog/state/engine/positions``, what a
    resumed run starts from) and its copy ``/granclog/state/positions`` against
    the file's own config: ``N`` grains (the deposited ones at stage
    ``"init"``), each finite and inside the bin (``0 <= x < Lx``, ``y > 0``,
    ``y + r <= Ly``, and ``y >= r - epsilon`` wherever there is floor under
    the centre, i.e. everywhere but over the hole of the ``corner`` model), no
    two centres closer than ``2r - epsilon`` (all pairs, minimum image in x);
    ``/particles/fixed`` holding the fixed grains of the config, none of which
    a stored grain overlaps.
    It does not judge whether the pile is at rest (``dynamics.check`` does
    that as the run goes on).  :func:`load_run` does not call it, so that
    ``granclog info`` can still read a damaged file.

    Parameters
    ----------
    data : RunData
        Loaded with ``arrays=True`` (the engine state is needed).

    Raises
    ------
    FileFormatError
        One line naming the file, the first bad grain (index and position)
        and what is wrong with it.
    ValueError
        ``data`` has no engine state (loaded with ``arrays=False``).
    """
    if not data.engine_state:
        raise ValueError("check_state needs the engine state: load_run(path, arrays=True)")
    p, c = data.path, data.config
    N = int(c["grains"]["N"])
    eng = data.engine_state
    where = "/granclog/state/engine/positions"
    pos = np.asarray(eng.get("positions", np.zeros((0, 0))))
    if pos.shape != (N, 2) or not np.issubdtype(pos.dtype, np.floating):
        raise FileFormatError(f"{p}: {where} holds an array of shape {pos.shape} and type {pos.dtype}; "
                              f"the config's N = {N} grains need ({N}, 2) floats")
    sc = np.asarray(eng.get("scalars", ()))
    if sc.ndim != 1 or sc.size < 1 or not np.issubdtype(sc.dtype, np.integer):
        raise FileFormatError(f"{p}: /granclog/state/engine/scalars is missing or damaged")
    n_dep = int(sc[0])
    if not (0 <= n_dep <= N and (n_dep == N or data.stage == "init")):
        raise FileFormatError(f"{p}: the engine state says {n_dep} of N = {N} grains are deposited, "
                              f"impossible at stage {data.stage!r}")
    if int(data.counters.get("deposited", n_dep)) != n_dep:
        raise FileFormatError(f"{p}: the counters say {data.counters['deposited']} grains are "
                              f"deposited, the engine state {n_dep}")
    copy = np.asarray(data.positions)
    if copy.shape != (n_dep, 2) or not np.issubdtype(copy.dtype, np.floating):
        raise FileFormatError(f"{p}: /granclog/state/positions holds an array of shape {copy.shape} "
                              f"and type {copy.dtype}; the engine state has {n_dep} grains deposited")
    geom = dict(Lx=float(c["bin"]["Lx"]), Ly=float(c["bin"]["Ly"]), r=float(c["grains"]["radius"]),
                R=float(c["hole"]["R"]), edge=str(c["hole"]["edge"]),
                epsilon=float(c["dynamics"]["epsilon"]), walls=str(c.get("scene", {}).get("walls", "periodic")))
    for name, xy in ((where, pos[:n_dep]), ("/granclog/state/positions", copy)):
        xy = xy.astype(np.float64)
        bad = bad_grain(xy, **geom)
        if bad is not None:
            i, what = bad
            raise FileFormatError(f"{p}: grain {i} at {_xy(xy[i])} in {name} {what}")
    _check_fixed(data, pos[:n_dep].astype(np.float64), geom)


def _check_fixed(data: RunData, pos: np.ndarray, geom: dict) -> None:
    """The fixed grains of a run file: ``/particles/fixed/position`` holds those of
    its config (the engine rebuilds them from it), and no stored grain overlaps one."""
    p = data.path
    want = data.config_obj().engine_params().fixed_grains()
    got = np.asarray(data.fixed, dtype=np.float64).reshape(-1, 2)
    if not np.array_equal(got, want):
        raise FileFormatError(f"{p}: /particles/fixed holds {len(got)} fixed grains, not the "
                              f"{len(want)} of the file's config")
    if not len(want):
        return
    pair = first_overlap(np.vstack([pos, want]), x_period(geom["Lx"], geom["walls"]),
                         2.0 * geom["r"] - geom["epsilon"])
    if pair is not None and pair[0] < len(pos):
        i, j, d = pair
        raise FileFormatError(f"{p}: grain {i} at {_xy(pos[i])} overlaps fixed grain {j - len(pos)}: "
                              f"centres {d:.9g} apart, closer than 2r - epsilon")


def _xy(v) -> str:
    return f"({float(v[0])!r}, {float(v[1])!r})"


def bad_grain(positions, *, Lx: float, Ly: float, r: float, R: float, edge: str,
              epsilon: float, walls: str = "periodic") -> tuple[int, str] | None:
    """The first grain of a pile that breaks the geometry of the bin, or None.

    Parameters
    ----------
    positions : (n, 2) array
        Centres of the grains.
    Lx, Ly, r, R, edge, epsilon
        The bin's width and height, the grain radius, the hole's half-width
        and edge model (``"corner"`` or ``"line"``), the contact tolerance.
    walls : str
        ``scene.walls``: between ``"smooth"`` walls a centre lies within
        ``[r - epsilon, Lx - r + epsilon)`` (``space_np.centre_range``) and nothing
        wraps in x.

    Returns
    -------
    (int, str) or None
        The lowest index of a grain that is not finite, lies outside the bin,
        sinks into the floor or overlaps another grain (for an overlap, the
        lower index of the first pair), and a phrase saying what is wrong
        (the partner and the distance, for an overlap); None for a valid pile.
    """
    pos = np.asarray(positions, dtype=np.float64)
    x, y = pos[:, 0], pos[:, 1]
    floor_text = ("(the line model has floor everywhere)" if edge == "line"
                  else f"(there is floor where |x - Lx/2| >= R = {R:g})")
    lo, hi = centre_range(Lx, r, epsilon, walls)     # [0, Lx) but between smooth walls
    with np.errstate(invalid="ignore"):
        floor_here = floor_under(x, Lx, R, edge)
        tests = [
            (~(np.isfinite(x) & np.isfinite(y)), "is not a finite position"),
            (~((x >= 0.0) & (x < Lx)), f"lies outside the bin: x must be in [0, Lx = {Lx:g})"),
            (~((x >= lo) & (x < hi)), f"overlaps a smooth wall: x must be in [r - epsilon, "
             f"Lx - r + epsilon) = [{lo:.9g}, {hi:.9g})"),
            (~(y > 0.0), "lies below the floor: y must be > 0"),
            (floor_here & (y < r - epsilon), "sinks into the floor: a centre over the floor must have "
             f"y >= r - epsilon = {r - epsilon:.9g} {floor_text}"),
            (y + r > Ly, f"sticks out of the top of the bin: y + r must be <= Ly = {Ly:g}"),
        ]
    bad_any = np.zeros(len(x), bool)
    for mask, _ in tests:
        bad_any |= mask
    if bad_any.any():
        i = int(np.argmax(bad_any))
        return i, next(text for mask, text in tests if mask[i])
    pair = first_overlap(pos, x_period(Lx, walls), 2.0 * r - epsilon)
    if pair is None:
        return None
    i, j, d = pair
    return i, (f"overlaps grain {j} at {_xy(pos[j])}: centres {d:.9g} apart, closer than "
               f"2r - epsilon = {2.0 * r - epsilon:.9g}")
