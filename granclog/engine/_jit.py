"""The one place where numba flags are set.

* ``cache=True`` keeps compiled kernels on disk. numba keys a cached kernel
  by its own source file only, so a kernel that calls into another module
  would keep running stale code after that module changed. The cache
  therefore lives in a folder named by a hash of all kernel sources:
  ``$NUMBA_CACHE_DIR/granclog-<hash>`` (default base ``~/.cache``).
* ``fastmath`` stays off so that the kernels keep IEEE semantics: the
  exactness tests compare trajectories bit for bit, and NaN checks must work.
* ``jit`` kernels never allocate, so they are compiled without numba's
  reference counting (``_nrt=False``): passing arrays to a callee then costs
  no atomic increments, which halves the cost of a neighbour search.
  Kernels that allocate (buffers, sorts) use ``jit_alloc``. The avalanche
  kernels pass their arrays in tuples; unpacking a tuple of arrays inside a
  ``jit_alloc`` kernel costs a reference increment and decrement per array
  (it made the loop over the visits 2.7 times slower per move), so that
  loop is a ``jit`` kernel of its own (``avalanche._time_step``). A ``jit``
  kernel cannot call one that allocates: numba refuses to compile the
  sweep's sort under it.
* ``jit_inline`` kernels are inlined into their callers by numba itself (the
  contact geometry of one move: supports, fall, roll, entry angle), which
  saves the register spills of a call per neighbour; inlining the gather or
  the whole grain update as well made the avalanche loop slower.
"""
import hashlib
import os
from pathlib import Path

import numba

def kernel_sources() -> list[Path]:
    """Every source file that holds numba kernels: those of the engine package."""
    return sorted(Path(__file__).resolve().parent.glob("*.py"))


def _cache_dir() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for path in kernel_sources():
        h.update(path.read_bytes())
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(Path.home(), ".cache")
    return os.path.join(base, "granclog-" + h.hexdigest()[:16])


numba.config.CACHE_DIR = _cache_dir()

if numba.config.DISABLE_JIT:
    # pure Python (NUMBA_DISABLE_JIT=1, to step through or cover the kernels): the
    # counter-based hash wraps its uint64 arithmetic on purpose, as compiled code does
    import warnings

    warnings.filterwarnings("ignore", r"overflow encountered in scalar", RuntimeWarning,
                            r"granclog\.engine\.rng")

jit = numba.njit(cache=True, fastmath=False, nogil=True, _nrt=False)
jit_alloc = numba.njit(cache=True, fastmath=False, nogil=True)
jit_inline = numba.njit(cache=True, fastmath=False, nogil=True, _nrt=False, inline="always")
