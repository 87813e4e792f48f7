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
    """The next unclaimed block of ``blocks`` (an int64 array [next, end] shared by the
    threads of one :func:`run_blocks` call), or -1 when none is left.

    Every thread of a call loops ``ib = claim_block(blocks)`` until -1: a thread that the
    machine slows (another process, a late wake-up) takes fewer blocks instead of holding
    the others up, and each block is run exactly once.
    """
    ib = _fetch_add(blocks)
    return ib if ib < blocks[1] else -1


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
    blocks = np.array([0, n_blocks], dtype=np.int64)
    if threads == 1:
        kernel(blocks, *args, *extra[0])
        return
    pool = _pool(threads - 1)
    futures = [pool.submit(kernel, blocks, *args, *extra[i]) for i in range(threads - 1)]
    kernel(blocks, *args, *extra[threads - 1])
    for future in futures:
        future.result()
