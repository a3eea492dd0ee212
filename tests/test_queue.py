"""The active scheduler's bucket queue pops in increasing (key, index), like a
sort, also when grains join it during the step (always with a key above the
one just popped)."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from granclog.engine import queue

U64 = st.integers(min_value=0, max_value=2**64 - 1)


def drain(n, first, joins, collide_bits):
    """Push ``first`` (index -> key), pop everything; after each pop, let the
    next entry of ``joins`` (index, offset) join with a key above the popped
    one. ``collide_bits`` zeroes the low bits of every key, so that equal keys
    (ties broken by index) and crowded buckets occur."""
    mask = np.uint64(~((1 << collide_bits) - 1) & (2**64 - 1))
    bq = queue.new_bucket_queue(n)
    bits = queue.new_bucket_bits(bq.size)
    bnext = np.full(n, -1, dtype=np.int64)
    keys = np.zeros(n, dtype=np.uint64)
    queued = np.zeros(n, dtype=bool)
    shift, nb = queue.bq_shift(len(first), bq.size)
    pushed = []
    for j, k in first.items():
        k = np.uint64(k) & mask
        queue.bq_push(bq, bnext, keys, bits, shift, k, j)
        queued[j] = True
        pushed.append((int(k), j))
    popped, p, joins = [], 0, list(joins)
    while True:
        g, p = queue.bq_pop(bq, bnext, keys, bits, nb, p)
        if g < 0:
            break
        popped.append((int(keys[g]), int(g)))
        queued[g] = False
        if joins:
            j, off = joins.pop()
            k = (int(keys[g]) + off) & int(mask)
            # only a larger (key, index) may join the current step (avalanche._wake_one)
            if not queued[j] and (k, j) > (int(keys[g]), int(g)) and (k, j) not in pushed:
                queue.bq_push(bq, bnext, keys, bits, shift, np.uint64(k), j)
                queued[j] = True
                pushed.append((k, j))
    return popped, pushed, bq, bits


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.integers(0, 199), U64, min_size=0, max_size=120),
       st.lists(st.tuples(st.integers(0, 199), st.integers(0, 2**40)), max_size=80),
       st.sampled_from([0, 20, 58, 62]))
def test_bucket_queue_pops_in_sorted_order(first, joins, collide_bits):
    popped, pushed, bq, bits = drain(200, first, joins, collide_bits)
    assert popped == sorted(pushed)
    assert np.all(bq == -1) and np.all(bits == 0)   # empty again at the end of the step
