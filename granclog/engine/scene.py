"""The fixed grains of a scene: where they are and whether the scene is possible.

Numba-free numpy (``params.EngineParams.validate`` calls it before any kernel
is compiled). Fixed grains are discs of the grains' radius ``r`` that never
move (docs/model.md, "Fixed grains"); a scene's fixed grains are, in this
order,

* the user's list (``EngineParams.fixed``, the config's ``[[scene.fixed]]``);
* ``walls = "rough"``: one zigzag column of touching grains on the seam, from
  the floor up, centre ``k`` at ``x = +-WALL_OFFSET r`` (alternately right and
  left of ``x = 0``), ``y = r + k sqrt(3) r``, up to a top centre at most
  ``Ly - 3r`` (so that a grain dropped onto the column lands inside the bin and
  rolls off). Under the periodic boundary that one column is a wall on both
  sides of the bin: the bin is closed at the seam below the column's top. The
  zigzag keeps the wall's pockets apart: a straight column's pockets lie
  exactly ``2r`` above each other, so grains stacked in them would hold each
  other up the wall without end;
* an obstacle (``obstacle_diameter > 0``): a ring of touching grains whose
  outer diameter is ``obstacle_diameter``, centred above the hole with its
  lowest point ``obstacle_height`` above the floor: ``n = floor(pi / asin(r / rho))``
  centres on the circle of radius ``rho = D/2 - r``, the first one lowest;
* a hopper (``hopper_angle_deg > 0``): two rows of touching grains rising
  from the hole's edges at that angle to the horizontal, mirror images of each
  other about ``x = Lx/2``; the lowest grain of each row rests on the floor
  beside the hole, its centre at ``(Lx/2 -+ (R + r), r)``, so that the outlet
  stays ``2R`` wide; each row goes on while its next centre stays ``(2 + WALL_OFFSET) r``
  or more from the seam (clear of a rough wall's column) and at most ``Ly - 3r`` high.
"""
from __future__ import annotations

import math

import numpy as np

from . import space_np

#: the bin's side (``EngineParams.walls``)
WALLS = ("periodic", "rough", "smooth")


#: the rough wall's zigzag: consecutive centres sit ``WALL_OFFSET r`` either
#: side of the seam (docs/model.md, "Fixed grains")
WALL_OFFSET = 0.5


def _wall(Lx, Ly, r):
    s = WALL_OFFSET * r
    h = math.sqrt(4.0 * r * r - 4.0 * s * s)       # touching neighbours
    n = max(0, int(math.floor((Ly - 4.0 * r) / h)) + 1)
    while n > 0 and r + h * (n - 1) > Ly - 3.0 * r:     # rounding
        n -= 1
    k = np.arange(n)
    xs = np.where(k % 2 == 0, s, Lx - s)
    return np.column_stack([xs, r + h * k])


def _ring(Lx, r, height, diameter):
    rho = 0.5 * diameter - r
    n = int(math.floor(math.pi / math.asin(min(1.0, r / rho))))
    a = -0.5 * math.pi + 2.0 * math.pi * np.arange(n) / n
    yc = height + 0.5 * diameter
    return np.column_stack([0.5 * Lx + rho * np.cos(a), yc + rho * np.sin(a)])


def _hopper(Lx, Ly, r, R, angle_deg):
    t = math.radians(angle_deg)
    xc = 0.5 * Lx
    left = []
    k = 0
    while True:
        dx = R + r + 2.0 * r * k * math.cos(t)
        y = r + 2.0 * r * k * math.sin(t)
        if dx > 0.5 * Lx - (2.0 + WALL_OFFSET) * r or y > Ly - 3.0 * r:
            break
        left.append((xc - dx, y))
        k += 1
    left = np.array(left).reshape(-1, 2)
    right = left.copy()
    right[:, 0] = Lx - left[:, 0]
    return np.concatenate([left, right])


def fixed_grains(p) -> np.ndarray:
    """The fixed grains of the scene ``p`` (an ``EngineParams``), ``(F, 2)`` float64
    in the order of the module docstring; ``(0, 2)`` for the paper's bin.
    Nothing is checked here (:func:`scene_error`)."""
    parts = [np.asarray(p.fixed, dtype=np.float64).reshape(-1, 2)]
    if p.walls == "rough":
        parts.append(_wall(p.Lx, p.Ly, p.radius))
    if p.obstacle_diameter > 0 and p.obstacle_diameter >= 4.0 * p.radius:
        parts.append(_ring(p.Lx, p.radius, p.obstacle_height, p.obstacle_diameter))
    if p.hopper_angle_deg > 0:
        parts.append(_hopper(p.Lx, p.Ly, p.radius, p.R, p.hopper_angle_deg))
    return np.ascontiguousarray(np.concatenate(parts), dtype=np.float64)


def scene_error(p, packing_bound: float):
    """Why the scene ``p`` cannot be run: ``(param, message)``, or None.

    Refused: an unknown ``walls``; a negative obstacle height, a diameter other
    than 0 below ``4r`` (the smallest ring, two grains) or an obstacle that
    leaves the bin; a hopper angle outside ``[0, 90)`` degrees or one whose
    rows hold no grain; fixed grains that are not finite, outside ``0 <= x <
    Lx``, below the floor (``y < r - epsilon``), above ``Ly - r``, closer to
    each other than ``2r - epsilon`` (minimum image), or overhanging the hole's
    opening (``|x - Lx/2| < R + r - epsilon``) lower than ``3r - epsilon``, which leaves
    no grain room to pass under it (a scene whose outlet is closed); with
    ``walls = "rough"``, a pile (estimated as ``EngineParams.validate``
    estimates it, at the packing fraction ``packing_bound``) that would reach
    over the wall's top.
    """
    r, eps, Lx, Ly = p.radius, p.epsilon, p.Lx, p.Ly
    if p.walls not in WALLS:
        return "walls", f"must be one of {', '.join(map(repr, WALLS))}, got {p.walls!r}"
    for name in ("obstacle_height", "obstacle_diameter", "hopper_angle_deg"):
        v = getattr(p, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            return name, f"must be a finite number, got {v!r}"
    if p.obstacle_height < 0:
        return "obstacle_height", f"must be >= 0 (above the floor), got {p.obstacle_height:g}"
    D = p.obstacle_diameter
    if D < 0 or 0 < D < 4.0 * r:
        return "obstacle_diameter", (f"must be 0 (no obstacle) or >= 4 r = {4 * r:.6g} (a ring of "
                                     f"two grains or more), got {D:g}")
    if D > 0:
        if D > Lx - 4.0 * r:
            return "obstacle_diameter", f"{D:g} leaves no room beside the obstacle in a bin {Lx:g} wide"
        if p.obstacle_height + D > Ly - r:
            return "obstacle_height", (f"the obstacle's top, {p.obstacle_height + D:g}, is outside "
                                       f"the bin (Ly - r = {Ly - r:.6g})")
    if not 0 <= p.hopper_angle_deg < 90:
        return "hopper_angle_deg", f"must be in [0, 90) degrees (0: no hopper), got {p.hopper_angle_deg:g}"
    try:
        [(float(a), float(b)) for a, b in p.fixed]
    except (TypeError, ValueError):
        return "fixed", "must be a list of (x, y) centres"
    pos = fixed_grains(p)
    if p.walls == "rough":
        w = _wall(Lx, Ly, r)
        top = float(w[-1, 1]) + r if len(w) else 0.0
        height = p.N * math.pi * r * r / (packing_bound * Lx) + 2 * r
        if height > top:
            return "Ly", (f"the rough wall reaches {top:.4g}, lower than the pile of N = {p.N} "
                          f"grains (about {height:.4g}): grains would spill across the seam")
    if p.hopper_angle_deg > 0 and len(pos) == len(fixed_grains(_no_hopper(p))):
        return "hopper_angle_deg", "the bin is too narrow or too low for a hopper beside this hole"
    if not np.all(np.isfinite(pos)):
        return "fixed", "a fixed grain's position is not finite"
    x, y = pos[:, 0], pos[:, 1]
    lo, hi = space_np.centre_range(Lx, r, eps, p.walls)      # [0, Lx), or clear of smooth walls
    for i in range(len(pos)):
        xi, yi = float(pos[i, 0]), float(pos[i, 1])
        if not lo <= xi < hi or yi + r > Ly:
            return _blame(p, i), f"the fixed grain at ({xi:g}, {yi:g}) is outside the bin [0, {Lx:g}) x (0, {Ly:g}]"
        if yi < r - eps:
            return _blame(p, i), f"the fixed grain at ({xi:g}, {yi:g}) overlaps the floor (y < r = {r:.6g})"
        if p.R > 0 and abs(xi - 0.5 * Lx) < p.R + r - eps and yi < 3.0 * r - eps:
            key = _blame(p, i)
            return ("obstacle_height" if key == "obstacle_diameter" else key), (
                f"the fixed grain at ({xi:g}, {yi:g}) closes the hole: it "
                                  f"overhangs the opening less than a grain's diameter above it")
    pair = space_np.first_overlap(pos, space_np.x_period(Lx, p.walls), 2.0 * r - eps)
    if pair is not None:
        i, j, _ = pair
        return _blame(p, j), (f"fixed grains at ({x[i]:g}, {y[i]:g}) and ({x[j]:g}, {y[j]:g}) "
                              f"overlap (closer than 2r - epsilon)")
    return None


def _no_hopper(p):
    from dataclasses import replace
    return replace(p, hopper_angle_deg=0.0)


def _blame(p, i):
    """The parameter that put fixed grain i there."""
    n = len(p.fixed)
    if i < n:
        return "fixed"
    i -= n
    if p.walls == "rough":
        w = len(_wall(p.Lx, p.Ly, p.radius))
        if i < w:
            return "walls"
        i -= w
    if p.obstacle_diameter > 0:
        w = len(_ring(p.Lx, p.radius, p.obstacle_height, p.obstacle_diameter))
        if i < w:
            return "obstacle_diameter"
    return "hopper_angle_deg"


def describe(p) -> str:
    """One line: the scene's walls and fixed grains (``granclog info``)."""
    parts = [f"walls {p.walls}"]
    if p.obstacle_diameter > 0:
        parts.append(f"obstacle: ring of diameter {p.obstacle_diameter:g} at height {p.obstacle_height:g}")
    if p.hopper_angle_deg > 0:
        parts.append(f"hopper at {p.hopper_angle_deg:g} deg")
    if p.fixed:
        parts.append(f"{len(p.fixed)} listed")
    parts.append(f"{len(fixed_grains(p))} fixed grains")
    return ", ".join(parts)
