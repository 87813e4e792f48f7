"""Running lane kernels on several cores: blocks of drones split over threads.

The compiled loops release the GIL (``nogil=True``), so Python threads run them in parallel.
:func:`run_blocks` runs a kernel on several threads (the calling one and a small shared
pool) and waits for all; the threads claim ``n_blocks`` blocks of drones one at a time
from a shared counter (:func:`claim_block`). Each drone belongs to exactly one block, so
the result does not depend on the number of threads, on which thread runs a block, or on
the order in which they run.

The number of threads is ``numba.get_num_threads()`` (``NUMBA_NUM_THREADS`` sets it; one
per core by default).
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

_POOL: ThreadPoolExecutor | None = None
_POOL_SIZE = 0
_LOCK = threading.Lock()


def thread_count() -> int:
    """Threads the kernels run on."""
    return max(1, int(numba.get_num_threads()))


def _pool(workers: int) -> ThreadPoolExecutor:
    global _POOL, _POOL_SIZE
    with _LOCK:
        if _POOL is None or _POOL_SIZE < workers:
            if _POOL is not None:
                _POOL.shutdown(wait=False)
            _POOL = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="quadtrack")
            _POOL_SIZE = workers
        return _POOL


@intrinsic
def _fetch_add(typingctx, counter):
    """``counter[0] += 1`` as one atomic operation; returns the value before."""
    if not (isinstance(counter, types.Array) and counter.dtype == types.int64):
        return None

    def codegen(context, builder, signature, args):
        array = context.make_array(signature.args[0])(context, builder, args[0])
        one = context.get_constant(types.int64, 1)
        return builder.atomic_rmw("add", array.data, one, "monotonic")
    return types.int64(counter), codegen


@numba.njit(cache=True, nogil=True, inline="always")
def claim_block(blocks):
    """The next unclaimed block of ``blocks`` (an int64 array [next, end] or [next, end, parts]
    shared by the threads of one :func:`run_blocks` call), or -1 when none is left.

    Every thread of a call loops ``ib = claim_block(blocks)`` until -1: a thread that the
    machine slows (another process, a late wake-up) takes fewer blocks instead of holding
    the others up, and each block is run exactly once.

    With ``parts`` p > 1 (:func:`run_blocks` passes its thread count) the blocks are handed out
    from p equal parts of the batch in turn: with two threads and 32 blocks, 0, 16, 1, 17, ...
    So the threads run blocks that are far apart at any moment, not neighbours: the cache lines
    that straddle the boundary of two neighbouring blocks (a drone's rows in the lane arrays, a
    drone-major output row, the per-drone flags) are then written by one thread at a time,
    instead of passing between the cores at every pass over the rows (false sharing). The
    order changes no number (each drone's computation is its own).
    """
    n = blocks[1]
    parts = blocks[2] if blocks.shape[0] > 2 else 1
    per_part = (n + parts - 1) // parts
    while True:
        i = _fetch_add(blocks)
        if i >= parts * per_part:
            return -1
        ib = (i % parts) * per_part + i // parts  # (a permutation of 0 .. parts * per_part - 1)
        if ib < n:
            return ib


def run_blocks(kernel, n_blocks: int, *args, threads: int | None = None, per_thread=None) -> None:
    """``kernel(blocks, *args)`` on up to ``threads`` threads, which claim the blocks
    0..n_blocks-1 one at a time (:func:`claim_block`; ``blocks`` is the shared counter).

    With ``per_thread`` (a sequence, at least one item per thread), the i-th thread's call
    gets ``per_thread[i]`` as its last argument: a thread's own scratch.
    """
    threads = max(1, min(thread_count() if threads is None else int(threads), int(n_blocks)))
    if per_thread is not None:
        if len(per_thread) < threads:
            raise ValueError(f"per_thread has {len(per_thread)} items for {threads} threads")
        extra = [(item,) for item in per_thread]
    else:
        extra = [()] * threads
    blocks = np.array([0, n_blocks, threads], dtype=np.int64)  # (the threads take blocks far apart: claim_block)
    if threads == 1:
        kernel(blocks, *args, *extra[0])
        return
    pool = _pool(threads - 1)
    futures = [pool.submit(kernel, blocks, *args, *extra[i]) for i in range(threads - 1)]
    kernel(blocks, *args, *extra[threads - 1])
    for future in futures:
        future.result()
