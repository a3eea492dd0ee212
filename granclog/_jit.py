"""The one place where numba flags are set.

* ``cache=True`` keeps compiled kernels on disk (``NUMBA_CACHE_DIR`` moves
  the cache).
* ``fastmath`` stays off so that the kernels keep IEEE semantics: the
  exactness tests compare trajectories bit for bit, and NaN checks must work.
* ``jit`` kernels never allocate, so they are compiled without numba's
  reference counting (``_nrt=False``): passing arrays to a callee then costs
  no atomic increments, which halves the cost of a neighbour search.
  Kernels that allocate (buffers, sorts) use ``jit_alloc``.
"""
import numba

jit = numba.njit(cache=True, fastmath=False, nogil=True, _nrt=False)
jit_alloc = numba.njit(cache=True, fastmath=False, nogil=True)
