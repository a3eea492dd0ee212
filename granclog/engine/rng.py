"""Counter-based random numbers: a pure function of (seed, stream, counters).

A value is ``mix(mix(mix(seed ^ stream) ^ a) ^ b)`` with the splitmix64
finaliser ``mix`` (a bijection of 64-bit words with full avalanche). There is
no generator state: the engine stores only counters, so a resumed run draws
exactly the numbers an uninterrupted one would.

Streams (the first counter) keep different uses independent:

* ``STREAM_ORDER``: the order key of grain ``i`` in global time step ``t``,
  ``key(seed, t, i)``; grains are visited in increasing (key, i).
* ``STREAM_DEPOSIT``: the x of the ``n``-th deposited grain.
* ``STREAM_FOOT``: which foot the ``n``-th arch break deletes.
"""
import numpy as np

from ._jit import jit

STREAM_ORDER = np.uint64(0x6F72646572)    # "order"
STREAM_DEPOSIT = np.uint64(0x6465706F73)  # "depos"
STREAM_FOOT = np.uint64(0x666F6F74)       # "foot"

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53


@jit
def mix(z):
    """splitmix64 finaliser of a uint64."""
    z = z + _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@jit
def stream_base(seed, stream, a):
    """Hash of (seed, stream, a); combine with a last counter by ``mix(base ^ b)``."""
    return mix(mix(mix(np.uint64(seed)) ^ stream) ^ np.uint64(a))


@jit
def hash4(seed, stream, a, b):
    return mix(stream_base(seed, stream, a) ^ np.uint64(b))


@jit
def to_unit(h):
    """uint64 -> float64 uniform in [0, 1)."""
    return np.float64(h >> _S11) * _INV53


@jit
def uniform(seed, stream, a, b):
    return to_unit(hash4(seed, stream, a, b))
