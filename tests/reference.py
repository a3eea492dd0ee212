"""Brute-force, obviously-correct references for the engine's geometry.

Independent on purpose: do not replace anything here by the engine's rule (its
minimum image, floor or edge tests); the engine is checked against it.

Everything here is O(N) or O(N^2) plain numpy over *all* grains (with the
periodic image taken by minimum image), without cells, stencils or analytic
shortcuts: the roll is found by sampling the arc finely and bisecting.  The
twins of whole kernels build on the ones of the geometry: :func:`deposit`
(``engine.deposit.redeposit``, with the random numbers of :func:`uniform`, the
twin of ``engine.rng``) and :func:`contact_angle_counts`
(``engine.contacts.contact_angle_counts``).
"""
import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Scene:
    Lx: float
    r: float
    R: float
    edge: str
    eps: float
    walls: str = "periodic"

    @property
    def period(self):
        """The period of x: none (inf) between smooth walls."""
        return math.inf if self.walls == "smooth" else self.Lx

    def inside(self, x):
        """Is a centre at x inside the bin in x: ``[0, Lx)``, and with smooth walls no
        nearer a wall than ``r - eps``?"""
        x = np.asarray(x)
        ok = (x >= 0) & (x < self.Lx)
        if self.walls == "smooth":
            ok &= (x >= self.r - self.eps) & (x <= self.Lx - self.r + self.eps)
        return ok

    def deposit_x(self, u):
        """Where a deposit with the uniform number u in [0, 1) is dropped: ``u Lx``, or
        uniform over the free width ``[r, Lx - r)`` between smooth walls."""
        if self.walls == "smooth":
            return self.r + u * (self.Lx - 2 * self.r)
        return u * self.Lx

    @property
    def xc(self):
        return self.Lx / 2

    def edges(self):
        if self.edge != "corner" or self.R <= 0:
            return []
        return [(0, self.xc - self.R), (1, self.xc + self.R)]

    def floor_under(self, x):
        return self.edge != "corner" or abs(x - self.xc) >= self.R

    def leaves(self, x, y):
        """Does a grain that has just moved to (x, y) leave through the hole?
        corner: its centre reached y <= 0; line: it touches the floor line inside the hole."""
        if self.edge == "corner":
            return y <= 0.0
        return y - self.r <= self.eps and abs(x - self.xc) < self.R


def mi(dx, Lx):
    """Minimum image of ``dx`` in a bin of width ``Lx``, by modulo. Independent on
    purpose: do not replace by the engine's rule (``space.min_image``,
    ``space_np.min_image``); this module is the reference it is checked against."""
    if Lx == math.inf:                       # smooth walls: no image
        return np.asarray(dx)
    return (np.asarray(dx) + Lx / 2) % Lx - Lx / 2


def neighbours(pos, x, y, Lx, reach, skip=-1):
    dx = mi(pos[:, 0] - x, Lx)
    dy = pos[:, 1] - y
    ok = dx * dx + dy * dy <= reach * reach
    if skip >= 0:
        ok[skip] = False
    return set(np.flatnonzero(ok).tolist())


def supports(sc: Scene, x, y, others, eta=None):
    """-> (left, right, floor) where left/right are ('grain', j) / ('edge', side) / None."""
    floor = y - sc.r <= sc.eps and sc.floor_under(x)
    eta = max(1e-3 * sc.eps, 1e-12) if eta is None else eta   # "strictly below": by more than eta
    cands = []  # (side, score, kind, ref)
    for j, (xj, yj) in enumerate(others):
        dx = float(mi(xj - x, sc.period))
        dy = yj - y
        d = math.hypot(dx, dy)
        if abs(d - 2 * sc.r) <= sc.eps and dy < -eta:
            cands.append(("L" if dx <= 0 else "R", -dy / d, "grain", j))
    for side, ex in sc.edges():
        dx = float(mi(ex - x, sc.period))
        d = math.hypot(dx, y)
        if abs(d - sc.r) <= sc.eps and y > eta and abs(dx) < sc.r:   # the grain overhangs the edge
            cands.append(("L" if dx <= 0 else "R", y / d, "edge", side))
    best = {}
    for s, score, kind, ref in cands:
        if s not in best or score > best[s][0]:
            best[s] = (score, kind, ref)
    left = best["L"][1:] if "L" in best else None
    right = best["R"][1:] if "R" in best else None
    return left, right, floor


def fall_target(sc: Scene, x, y, others, eta=None):
    """Highest contact height below (x, y); only grains more than eta below are obstacles."""
    eta = max(1e-3 * sc.eps, 1e-12) if eta is None else eta
    h = -math.inf
    for xj, yj in others:
        dx = float(mi(xj - x, sc.period))
        if abs(dx) < 2 * sc.r and yj < y - eta:
            h = max(h, yj + math.sqrt(4 * sc.r**2 - dx * dx))
    if sc.floor_under(x):
        h = max(h, sc.r)
    for _, ex in sc.edges():
        dx = float(mi(ex - x, sc.period))
        if abs(dx) < sc.r:
            h = max(h, math.sqrt(sc.r**2 - dx * dx))
    return h


def _obstacles(sc, x, y, others, pivot):
    """Circles (centre relative x, absolute y, contact distance) except the pivot."""
    out = []
    for j, (xj, yj) in enumerate(others):
        if pivot == ("grain", j):
            continue
        out.append((float(mi(xj - x, sc.period)), yj, 2 * sc.r))
    for side, ex in sc.edges():
        if pivot == ("edge", side):
            continue
        out.append((float(mi(ex - x, sc.period)), 0.0, sc.r))
    return out


def pivot_circle(sc: Scene, x, y, others, pivot):
    """(px, py, a): the pivot's centre, x relative to the grain's and y absolute, and
    the radius of the roll about it (2r about a grain, r about a hole edge)."""
    kind, ref = pivot
    if kind == "grain":
        return float(mi(others[ref][0] - x, sc.period)), others[ref][1], 2 * sc.r
    return float(mi(dict(sc.edges())[ref] - x, sc.period)), 0.0, sc.r


def roll(sc: Scene, x, y, others, pivot, sigma, tmax, samples=20001):
    """First rotation angle at which the rolling grain touches something,
    found by sampling the arc and bisecting. Returns (t, lim) with lim in
    {'delta', 'horizon', 'obstacle'}.

    An obstacle touched at the start that the roll moves away from is ignored for
    the whole roll: right for a roll shorter than the way back into it (a step of
    delta, a chunk of a deposit), not for one of most of a turn."""
    px, py, a = pivot_circle(sc, x, y, others, pivot)
    theta0 = math.atan2(y - py, -px)
    th = theta0 if sigma < 0 else math.pi - theta0
    th = max(th, 0.0)
    T, lim = (th, "horizon") if th <= tmax else (tmax, "delta")
    obs = np.array(_obstacles(sc, x, y, others, pivot)).reshape(-1, 3)
    # an obstacle farther from the pivot than a + its contact distance (+ the eps the
    # centre may sit off the circle, and the eps of a touch) is never reached
    obs = obs[np.hypot(obs[:, 0] - px, obs[:, 1] - py) <= a + obs[:, 2] + 3 * sc.eps]

    def centre(t):
        th_ = theta0 + sigma * np.asarray(t)
        return px + a * np.cos(th_), py + a * np.sin(th_)

    # obstacles touched at the start: blocking if the roll moves into them, else ignored.
    # "Touched" is judged at the grain's actual centre (0, y), which may sit up to
    # eps off the roll circle; the direction is the roll's initial tangent.
    if sc.walls == "smooth":
        # a smooth wall touched at the start blocks a roll towards it (a roll moving
        # right for sigma < 0, left for sigma > 0)
        if (sigma < 0 and x >= sc.Lx - sc.r - sc.eps) or (sigma > 0 and x <= sc.r + sc.eps):
            return 0.0, "obstacle"
    d0 = np.hypot(obs[:, 0], obs[:, 1] - y) - obs[:, 2]
    touching = d0 <= sc.eps
    if touching.any():
        cxa, cya = centre(0.0)
        cx1, cy1 = centre(1e-7)
        d1 = np.hypot(obs[:, 0] - (cx1 - cxa), obs[:, 1] - (y + cy1 - cya)) - obs[:, 2]
        # the closest the whole path circle comes to O is |PO - a|; a path that
        # comes less than eta inside the contact distance only grazes O
        eta = max(1e-3 * sc.eps, 1e-12)
        enters = obs[:, 2] - np.abs(np.hypot(obs[:, 0] - px, obs[:, 1] - py) - a) >= eta
        if np.any(touching & (d1 < d0) & enters):
            return 0.0, "obstacle"
        obs = obs[~touching]

    def bad(t):
        cx, cy = centre(t)
        cx = np.atleast_1d(cx)
        cy = np.atleast_1d(cy)
        over = np.zeros(cx.shape, bool)
        if len(obs):
            d = np.hypot(obs[:, 0][None] - cx[:, None], obs[:, 1][None] - cy[:, None])
            over |= np.any(d < obs[:, 2][None], axis=1)
        xa = (x + cx) % sc.Lx
        fl = np.array([sc.floor_under(v) for v in xa])
        over |= fl & (cy < sc.r)
        if sc.walls == "smooth":
            over |= ((x + cx) < sc.r) | ((x + cx) > sc.Lx - sc.r)
        return over

    ts = np.linspace(0.0, T, samples)
    b = bad(ts)
    if not b.any():
        return T, lim
    k = int(np.argmax(b))
    if k == 0:
        return 0.0, "obstacle"
    lo, hi = ts[k - 1], ts[k]
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if bad(mid)[0]:
            hi = mid
        else:
            lo = mid
    return lo, "obstacle"


def pair_min_distance(pos, Lx):
    """Smallest centre distance over all pairs (min image), all N^2 pairs."""
    n = len(pos)
    best = math.inf
    for i0 in range(0, n, 512):
        blk = pos[i0:i0 + 512]
        dx = mi(blk[:, None, 0] - pos[None, :, 0], Lx)
        dy = blk[:, None, 1] - pos[None, :, 1]
        d2 = dx * dx + dy * dy
        rows = np.arange(len(blk))
        d2[rows, i0 + rows] = np.inf
        best = min(best, float(np.sqrt(d2.min())))
    return best


def is_at_rest(sc: Scene, pos, i, delta, eta):
    """Does grain i stay where it is by the rules (both supports, the floor,
    or a blocked move), judged by brute force over all grains?"""
    x, y = pos[i]
    others = np.delete(pos, i, axis=0)
    left, right, floor = supports(sc, x, y, others)
    if floor:
        return not sc.leaves(x, y)
    if left and right:
        return True
    if not left and not right:
        return y - fall_target(sc, x, y, others, eta) < eta
    pivot = left or right
    sigma = -1.0 if left else 1.0
    a = pivot_circle(sc, x, y, others, pivot)[2]
    t, lim = roll(sc, x, y, others, pivot, sigma, delta / a, samples=2001)
    return lim != "horizon" and a * t < eta * 10


def check_invariants(eng, at_rest=True, check_rest_of=None, overlaps=True):
    """The invariants of docs/model.md after an avalanche, by brute force.

    Fixed grains (``eng.fixed_positions``) are obstacles like any grain: no mobile
    grain may overlap one, and they hold a grain from below; they themselves are
    not judged (an obstacle's ring floats, by design)."""
    p = eng.params
    pos = eng.positions
    fixed = np.asarray(eng.fixed_positions, dtype=float).reshape(-1, 2)
    n = len(pos)
    allpos = np.vstack([pos, fixed])
    assert pos.shape == (p.N, 2), "N not conserved"
    assert np.all(np.isfinite(pos)), "NaN position"
    sc = Scene(p.Lx, p.radius, p.R if eng.opened else 0.0, p.edge, p.epsilon, p.walls)
    assert np.all(sc.inside(pos[:, 0])), "grain outside the bin in x"
    assert np.all((pos[:, 1] > 0) & (pos[:, 1] + p.radius <= p.Ly)), "grain outside the bin in y"
    if overlaps:
        dmin = pair_min_distance(allpos, sc.period)
        assert dmin >= 2 * p.radius - p.epsilon, f"overlap: min distance {dmin!r}"
    # nothing below the floor line where the floor exists
    over_floor = np.array([sc.floor_under(x) for x in pos[:, 0]], dtype=bool)
    assert np.all(pos[over_floor, 1] >= p.radius - p.epsilon), "grain sunk into the floor"
    if at_rest:
        eta = eng.grid_info()["eta"]
        hang = hanging(allpos, p.Lx, p.radius, sc.R, p.edge, p.epsilon, eta, period=sc.period)
        hang = hang[hang < n]
        assert not len(hang), f"grains {hang[:5].tolist()} hang in the air"
        idx = range(p.N) if check_rest_of is None else check_rest_of
        for i in idx:
            assert is_at_rest(sc, allpos, i, p.delta, eta), f"grain {i} at {pos[i]} is not at rest"


def feet(sc: Scene, pos, fixed, eta):
    """The feet of the arch by brute force (docs/model.md, "Fixed grains"), mobile
    grains (``pos``) only; sides by x <= xc (left) and x > xc.

    Without fixed grains: on each side, the grain nearest the hole in x (ties: the
    lower index) among those that rest on the floor or touch that side's hole edge
    from above. With fixed grains (``fixed`` not empty) a grain resting on a fixed
    grain (within ``2r + eps`` of it, its centre more than ``eta`` below) is a
    candidate too, and the foot is the candidate nearest the hole's centre
    ``(xc, 0)`` (squared distance; ties: the lower index). Returns (left, right),
    -1 for none. All grains, no cells."""
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    fixed = np.asarray(fixed, dtype=float).reshape(-1, 2)
    best = [(math.inf, -1), (math.inf, -1)]      # (distance key, index) per side
    for i, (x, y) in enumerate(pos):
        side = 0 if x <= sc.xc else 1
        ok = y - sc.r <= sc.eps and sc.floor_under(x)
        for s, ex in sc.edges():
            dx = float(mi(ex - x, sc.period))
            if s == side and abs(dx) < sc.r and math.hypot(dx, y) <= sc.r + sc.eps:
                ok = True
        if len(fixed):
            d = np.hypot(mi(fixed[:, 0] - x, sc.period), fixed[:, 1] - y)
            ok = ok or bool(np.any((d <= 2 * sc.r + sc.eps) & (fixed[:, 1] < y - eta)))
        if not ok:
            continue
        key = (x - sc.xc) ** 2 + y * y if len(fixed) else abs(x - sc.xc)
        if key < best[side][0] or (key == best[side][0] and i < best[side][1]):
            best[side] = (key, i)
    return best[0][1], best[1][1]


def hanging(pos, Lx, r, R, edge, eps, eta, period=None):
    """Indices of grains that hang in the air, judged without the engine's rule.

    A grain hangs when nothing below holds it: it is off the floor (or over the
    hole), and no grain whose centre lies more than ``eta`` below its own is
    within ``2r + eps`` of it, nor (corner model) does it overhang a hole edge
    it touches from above. Written as one all-pairs distance matrix, with no
    supports, sides, falls or rolls, so that it cannot share a blind spot with
    ``geometry.grain_update``.
    """
    pos = np.asarray(pos, dtype=float)
    x, y = pos[:, 0], pos[:, 1]
    xc = Lx / 2
    per = Lx if period is None else period      # inf between smooth walls
    floor = (y - r <= eps) & ((edge != "corner") | (np.abs(x - xc) >= R))
    held = floor.copy()
    n = len(pos)
    for i0 in range(0, n, 512):
        sl = slice(i0, i0 + 512)
        dx = mi(x[None, :] - x[sl, None], per)
        dy = y[None, :] - y[sl, None]
        below = (dy < -eta) & (dx * dx + dy * dy <= (2 * r + eps) ** 2)
        held[sl] |= below.any(axis=1)
    if edge == "corner" and R > 0:
        for ex in (xc - R, xc + R):
            dx = mi(ex - x, per)
            held |= (y > eta) & (np.abs(dx) < r) & (np.hypot(dx, y) <= r + eps)
    return np.flatnonzero(~held)


# ---------------------------------------------------------------- random numbers


_M64 = 2**64 - 1
#: the deposit stream: the bytes of "depos" (docs/model.md, "Schedulers and random numbers")
DEPOSIT = int.from_bytes(b"depos", "big")


def _mix(z):
    """The splitmix64 finaliser, on Python ints modulo 2^64."""
    z = (z + 0x9E3779B97F4A7C15) & _M64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
    return z ^ (z >> 31)


def uniform(seed, stream, a, b):
    """The engine's uniform in [0, 1) of (seed, stream, counters a, b): the top 53 bits of
    mix(mix(mix(mix(seed) ^ stream) ^ a) ^ b)."""
    h = _mix(_mix(_mix(_mix(seed) ^ stream) ^ a) ^ b)
    return (h >> 11) * 2.0**-53


# ---------------------------------------------------------------- whole kernels


def rest_position(sc: Scene, pos, x0, step, eta=None, samples=20001):
    """BDRM by brute force: where a grain dropped at x0 from above everything comes to rest
    among the frozen grains ``pos``, or None when it leaves through the hole.

    It falls to its first contact below (:func:`fall_target` over all grains), then moves
    by the rule (:func:`supports`) from one event to the next: the floor or a support on
    each side hold it; without support it falls to the next contact (a fall shorter than
    eta is not made: it rests); with one it rolls about that support (:func:`roll`, the arc
    sampled) until the horizontal through the pivot or a contact, but by an arc of at most
    ``step`` at a time (``kparams.DEP_STEP``, docs/model.md, "Deposition"), its
    supports judged anew after each; a roll shorter than eta (not ending on the
    horizontal) is not made.
    """
    eta = max(1e-3 * sc.eps, 1e-12) if eta is None else eta
    x = x0
    y = fall_target(sc, x, math.inf, pos, eta)
    if y == -math.inf or sc.leaves(x, y):
        return None
    for _ in range(10000):
        left, right, floor = supports(sc, x, y, pos, eta)
        if floor:
            return None if sc.leaves(x, y) else (x, y)
        if left and right:
            return x, y
        if not left and not right:
            h = fall_target(sc, x, y, pos, eta)
            if y - h < eta:
                return x, y
            y = h
            if y == -math.inf or sc.leaves(x, y):
                return None
            continue
        pivot = left or right
        sigma = -1.0 if left else 1.0
        px, py, a = pivot_circle(sc, x, y, pos, pivot)
        t, lim = roll(sc, x, y, pos, pivot, sigma, step / a, samples)
        if lim == "horizon":
            x, y = (x + px - sigma * a) % sc.Lx, py
        elif a * t < eta:
            return x, y
        else:
            th = math.atan2(y - py, -px) + sigma * t
            x, y = (x + px + a * math.cos(th)) % sc.Lx, py + a * math.sin(th)
        if sc.leaves(x, y):
            return None
    raise AssertionError(f"the grain dropped at x = {x0!r} does not come to rest")


def deposit(sc: Scene, pos, seed, counter, step, eta=None, samples=20001):
    """The BDRM deposit of one grain, drawn as the engine draws it: the k-th draw of the
    deposit stream (k = counter, counter + 1, ...) gives x = ``sc.deposit_x(u)``, until a grain stays.

    Returns (x, y, draws): where it rests and how many draws it took (draws - 1 grains
    fell straight through the hole).
    """
    for k in range(1000):
        at = rest_position(sc, pos, sc.deposit_x(uniform(seed, DEPOSIT, counter + k, 0)), step, eta, samples)
        if at is not None:
            return at[0], at[1], k + 1
    raise AssertionError("no deposited grain stays in the bin")


def contact_angle_counts(pos, Lx, r, eps, bin_deg):
    """The contact-angle histogram of docs/model.md over all pairs: for every pair within
    2r + eps (minimum image) both directions phi and phi + 180 degrees count, bin b
    covering [b w - w/2, b w + w/2) of the width w = bin_deg (the last bin may be short:
    an angle beyond it goes to bin 0).

    The offsets are taken as the engine takes them (``geometry.min_image``: one Lx
    subtracted or added, not a modulo), so that a pair exactly at the contact distance or
    a contact exactly on a bin edge is judged on the same floating-point numbers.
    """
    nb = int(round(360.0 / bin_deg))
    counts = np.zeros(nb, dtype=np.int64)
    reach = 2.0 * r + eps
    for i in range(len(pos)):
        dx = pos[i + 1:, 0] - pos[i, 0]
        dx = np.where(dx > 0.5 * Lx, dx - Lx, np.where(dx < -0.5 * Lx, dx + Lx, dx))
        dy = pos[i + 1:, 1] - pos[i, 1]
        for k in np.flatnonzero(dx * dx + dy * dy <= reach * reach):
            phi = math.degrees(math.atan2(dy[k], dx[k]))
            for a in (phi, phi + 180.0):
                b = int(((a + 0.5 * bin_deg) % 360.0) / bin_deg)
                counts[b if b < nb else 0] += 1
    return counts


def lowest_chain(x, y, left, right, reach):
    """The arch's chain by brute force: the lowest chain of grains (centres ``x``, ``y``)
    touching within ``reach`` from a ``left`` base to a ``right`` base (boolean masks):
    a dense adjacency matrix and a breadth-first search (fewest grains), bisected over
    the grain heights for the smallest height limit that still connects. Returns the
    indices from the left base to the right one, or None."""
    from collections import deque

    dx = x[:, None] - x[None, :]        # no minimum image: the bin is cut at the seam
    dy = y[:, None] - y[None, :]
    adj = dx * dx + dy * dy <= reach ** 2
    np.fill_diagonal(adj, False)
    nbrs = [np.flatnonzero(row) for row in adj]

    def bfs(limit):
        ok = y <= limit
        prev = np.full(len(x), -2)
        q = deque()
        for s in np.flatnonzero(left & ok):
            prev[s] = -1
            q.append(s)
        while q:
            u = q.popleft()
            if right[u]:
                path = [u]
                while prev[path[-1]] >= 0:
                    path.append(prev[path[-1]])
                return path[::-1]
            for v in nbrs[u]:
                if ok[v] and prev[v] == -2:
                    prev[v] = u
                    q.append(v)
        return None

    heights = np.unique(y)
    if bfs(heights[-1]) is None:
        return None
    lo, hi = 0, len(heights) - 1          # smallest height limit that still connects
    while lo < hi:
        mid = (lo + hi) // 2
        if bfs(heights[mid]) is None:
            lo = mid + 1
        else:
            hi = mid
    return bfs(heights[lo])
