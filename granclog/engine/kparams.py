"""Packing of the scene parameters into two small arrays for the kernels.

Kernels take ``fp`` (float64) and ``ip`` (int64) instead of long argument
lists; the index names below are the only way to read them.
"""
import numpy as np

from .space_np import centre_range, x_period
from .params import cover_of, eta_of, gather_of, grid_shape, largest_step_of, reach_of, stencil_of, wake_of

# float parameters
# (the radii, REACH .. DEP_STEP, and their margins are computed here only, by the
# functions of granclog.engine.params: the kernels read them)
# (XPER: the period of x, Lx, or infinite with smooth walls, where no image exists;
# X_LO <= x < X_HI: where a centre may lie; DEP_X0 + u DEP_W: a deposited grain's x, u in [0, 1))
LX, LY, RAD, HOLE_R, XC, DELTA, EPS, ETA, CELL, REACH, WAKE, COVER, GATHER, DEP_STEP, \
    XPER, X_LO, X_HI, DEP_X0, DEP_W, NFP = range(20)
# int parameters (FUSED: the visited grain's search of radius GATHER also serves waking;
# N: the mobile grains, indices 0 .. N-1; NFIX: the fixed grains, indices N .. N+NFIX-1)
# WALLS: WALLS_PERIODIC (the paper's bin, and a rough wall, which is fixed grains) or WALLS_SMOOTH)
N, NCX, NCY, K, EDGE, MAX_STEPS, FUSED, NFIX, WALLS, NIP = range(10)

EDGE_CORNER = 0
EDGE_LINE = 1

WALLS_PERIODIC = 0
WALLS_SMOOTH = 1

def pack(Lx, Ly, n_grains, radius, R, edge, delta, epsilon, max_steps, eta=0.0, n_fixed=0,
         walls="periodic"):
    """The float and int parameter arrays of a scene.

    Parameters
    ----------
    Lx, Ly, n_grains, radius, R, edge, delta, epsilon, max_steps
        As in :class:`~granclog.engine.EngineParams` (``R``: the hole half-width
        in effect, 0 while the hole is closed).
    eta : float
        ``EngineParams.eta``: 0 derives the shortest move from epsilon
        (:func:`~granclog.engine.params.eta_of`).
    n_fixed : int
        The fixed grains, stored after the ``n_grains`` mobile ones.
    walls : str
        ``EngineParams.walls``: ``"smooth"`` puts frictionless walls at ``x = 0``
        and ``x = Lx`` (``XPER`` infinite: nothing wraps; centres in
        ``[r - epsilon, Lx - r + epsilon)``; deposits over ``[r, Lx - r)``);
        any other value is the periodic bin (a rough wall is fixed grains).

    Returns
    -------
    fp : ndarray of float64
        Indexed by ``LX`` .. ``DEP_STEP``: ``REACH`` (:func:`~granclog.engine.params.reach_of`),
        ``WAKE`` (the wake radius, :func:`~granclog.engine.params.wake_of`), ``COVER``
        (what the stencil covers, :func:`~granclog.engine.params.cover_of`), ``GATHER``
        (a visited grain's search radius, :func:`~granclog.engine.params.gather_of`) and
        ``DEP_STEP`` (the deposition roll chunk, :func:`~granclog.engine.params.largest_step_of`).
    ip : ndarray of int64
        Indexed by ``N`` .. ``NFIX``.

    Raises
    ------
    ValueError
        A stencil other than 5 x 5 (``EngineParams.validate`` refuses those first).
    """
    ncx, ncy, cell = grid_shape(Lx, Ly, radius, epsilon)
    reach = reach_of(radius, delta, epsilon)
    fp = np.zeros(NFP)
    fp[LX], fp[LY], fp[RAD], fp[HOLE_R] = Lx, Ly, radius, R
    fp[XC] = 0.5 * Lx
    fp[DELTA], fp[EPS], fp[ETA] = delta, epsilon, eta_of(epsilon, eta)
    fp[CELL], fp[REACH] = cell, reach
    ip = np.zeros(NIP, dtype=np.int64)
    ip[N], ip[NCX], ip[NCY] = n_grains, ncx, ncy
    ip[NFIX] = n_fixed
    k = stencil_of(reach, cell)
    if k != 2:
        # reach > 2r > sqrt(2) * cell gives k >= 2; EngineParams.validate refuses k > 2
        raise ValueError(f"the neighbour stencil must be 5 x 5 (k = 2), got k = {k}")
    ip[K] = k
    fp[WAKE] = wake_of(radius, epsilon, fp[ETA])
    fp[COVER] = cover_of(k, cell)
    fp[GATHER], fused = gather_of(reach, fp[WAKE], delta, fp[COVER])
    ip[FUSED] = fused
    fp[DEP_STEP] = largest_step_of(fp[COVER], radius, epsilon)
    ip[EDGE] = EDGE_CORNER if edge == "corner" else EDGE_LINE
    fp[XPER] = x_period(Lx, walls)
    fp[X_LO], fp[X_HI] = centre_range(Lx, radius, epsilon, walls)
    if walls == "smooth":
        ip[WALLS] = WALLS_SMOOTH
        fp[DEP_X0], fp[DEP_W] = radius, Lx - 2.0 * radius
    else:
        ip[WALLS] = WALLS_PERIODIC
        fp[DEP_X0], fp[DEP_W] = 0.0, Lx      # 0 + u Lx is u Lx, bit for bit
    ip[MAX_STEPS] = max_steps
    return fp, ip
