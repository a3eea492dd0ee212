"""The bucket queue of (key, index): the candidates of one time step in order.

The candidates of one step in increasing (key, index). The order keys are
uniform 64-bit hashes, so a step's candidates are spread over ``nb`` buckets
by their top bits (about two buckets per candidate): bucket b holds the keys
in [b, b + 1) * 2^shift as a linked list (``bhead[b]``, ``bnext[j]``), and a
pop takes the smallest (key, index) of the lowest non-empty bucket, found
with a bit scan of the occupancy mask ``bits`` (bit b of word b / 64 is set
while bucket b is non-empty), so that skipping empty buckets costs no
mispredicted branches. A grain woken during the step has a key above the
current one, so it lands in the current bucket or a later one, and the
order stays exact. Buckets are emptied as they are passed, so the queue is
empty at the end of every step.
"""
import numba
import numpy as np

from ._jit import jit

if numba.config.DISABLE_JIT:
    def trailing_zeros(m):
        """Index of the lowest set bit of m > 0: the pure-Python twin of numba's
        intrinsic, so that the kernels run (and can be stepped through) with
        ``NUMBA_DISABLE_JIT=1``."""
        m = int(m)
        return (m & -m).bit_length() - 1
else:
    from numba.cpython.unsafe.numbers import trailing_zeros

U1 = np.uint64(1)
U6 = np.uint64(6)
U63 = np.uint64(63)


@jit
def less(ka, ia, kb, ib):
    return ka < kb or (ka == kb and ia < ib)


def new_bucket_queue(n):
    """Bucket heads for up to n candidates (empty; a power of two >= 2n)."""
    nb = 16
    while nb < 2 * n:
        nb *= 2
    return np.full(nb, -1, dtype=np.int64)


def new_bucket_bits(nb_max):
    """The occupancy mask of a bucket queue with nb_max buckets (all empty)."""
    return np.zeros(nb_max // 64 + 1, dtype=np.uint64)


@jit
def bq_shift(n_cand, nb_max):
    """Shift (64 - log2 nb) for about two buckets per candidate, nb <= nb_max."""
    lg = 4
    while (1 << lg) < 2 * n_cand and (1 << lg) < nb_max:
        lg += 1
    return np.uint64(64 - lg), 1 << lg


@jit
def bq_push(bhead, bnext, keys, bits, shift, key, j):
    b = key >> shift
    keys[j] = key
    bnext[j] = bhead[b]
    bhead[b] = j
    bits[b >> U6] |= U1 << (b & U63)


@jit
def bq_pop(bhead, bnext, keys, bits, nb, p):
    """Smallest (key, index) from bucket p on: (index or -1 when empty, bucket)."""
    if p >= nb:
        return -1, p
    w = np.uint64(p) >> U6
    m = bits[w] & (~np.uint64(0) << (np.uint64(p) & U63))
    nw = np.uint64((nb + 63) >> 6)
    while m == 0:
        w += U1
        if w >= nw:
            return -1, nb
        m = bits[w]
    p = np.int64((w << U6) + np.uint64(trailing_zeros(m)))
    h = bhead[p]
    best = h
    kb = keys[h]
    before = -1
    prev = h
    q = bnext[h]
    while q >= 0:
        kq = keys[q]
        if less(kq, q, kb, best):
            best = q
            kb = kq
            before = prev
        prev = q
        q = bnext[q]
    if before < 0:
        bhead[p] = bnext[best]
        if bhead[p] < 0:
            bits[w] &= ~(U1 << (np.uint64(p) & U63))
    else:
        bnext[before] = bnext[best]
    return best, p
