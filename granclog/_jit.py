"""The one place where numba flags are set.

``cache=True`` keeps compiled kernels on disk (``NUMBA_CACHE_DIR`` moves the
cache), ``fastmath`` stays off so that the kernels keep IEEE semantics: the
exactness tests compare trajectories bit for bit, and NaN checks must work.
"""
import numba

jit = numba.njit(cache=True, fastmath=False, nogil=True)
