"""Running lane kernels on several cores: blocks of drones split over threads.

The compiled loops release the GIL (``nogil=True``), so Python threads run them in parallel.
:func:`run_blocks` runs a kernel on several threads (the calling one and a small shared
pool) and waits for all; the threads claim ``n_blocks`` blocks of drones one at a time
from a shared counter (:func:`claim_block`). Each drone belongs to exactly one block, so
the result does not depend on the number of threads, on which thread runs a block, or on
the order in which they run.

The number of threads is ``numba.get_num_threads()`` (``NUMBA_NUM_THREADS`` sets it; one
per core by default).

Served blocks
-------------
A vector environment calls its kernel once per step, and a call of :func:`run_blocks` pays
for the hand-off each time: the submit to the pool, the pool thread's wake-up and the
wait for its result, each a system call and, on a virtual machine, a sleeping virtual CPU
woken by the host (tens of microseconds per call on the 2-core machine of
docs/PERFORMANCE.md). :class:`ServedBlocks` hands off without them while the calls come in
quick succession: a helper thread, once woken, stays inside the compiled kernel after its
blocks and spins on the shared control array (:data:`CONTROL_SLOTS`) for the next call's
(:func:`next_call`), and the calling thread waits for the last block in compiled code too
(:func:`wait_blocks`). How long a helper spins follows the gaps between the calls
(:func:`serve_window`: from a quarter of a millisecond up to 1 ms where the calls come that
close), timed in polls of this machine (:func:`poll_seconds`). A fixed quarter of a millisecond,
until 2026-12-24, was shorter than a step's Python part at 4096 drones on a slower machine
(350-500 us on a 2 GHz Zen 1), whose helper then went back to the pool at nearly every step
(297 of 300) and was woken again through it. A helper that sees no call within its spins
returns to the pool; the next call wakes it again through the pool. The calling thread never
depends on a helper: it claims blocks like the helpers do, so a late or absent helper only
takes fewer of them.
"""

from __future__ import annotations

import os
import platform
import threading
import weakref
from concurrent.futures import ThreadPoolExecutor
from time import perf_counter

import llvmlite.ir as ir
import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

_POOL: ThreadPoolExecutor | None = None
_POOL_SIZE = 0
_LOCK = threading.Lock()

#: The slots of a :class:`ServedBlocks` control array: the block claims (``NEXT``, ``END``,
#: ``PARTS``: :func:`claim_block`), the blocks done in the current call (``DONE``), the number
#: of the call (``CALL``), the polls a helper makes for the next call before it returns to the
#: pool (``SPINS``: :attr:`ServedBlocks.spins`), and from ``SERVING`` on, one flag per
#: helper thread t >= 1 (slot ``SERVING + t``): 1 while it serves the calls or has been woken to.
NEXT, END, PARTS, DONE, CALL, SPINS, SERVING = 0, 1, 2, 3, 4, 5, 6
CONTROL_SLOTS = ("next", "end", "parts", "done", "call", "spins", "serving")

_X86 = platform.machine().lower() in ("x86_64", "amd64", "i386", "i686")

#: How long a helper spins for the next call before it returns to the pool (seconds): at least
#: :data:`SERVE_SECONDS_MIN`, and up to :data:`SERVE_SECONDS_MAX` where the calls of a
#: :class:`ServedBlocks` come that close together (:func:`serve_window`: the gaps between its
#: recent calls, which a vector env's step spends outside its kernel: 50-120 us at 4096 drones on
#: the Zen 3 machine of docs/PERFORMANCE.md, 350-500 us on a Zen 1 machine of 2 GHz), and never
#: longer: what the caller does between the calls may need the helper's core (a policy's update
#: or forward pass on two threads), and a helper that spins meanwhile takes it for as long.
SERVE_SECONDS_MIN = 250e-6
SERVE_SECONDS_MAX = 1e-3

#: Gaps between calls that :func:`serve_window` looks at (and how often it looks).
SERVE_GAPS = 16

#: How long the calling thread spins for the last block before it looks at its helpers (whether
#: one failed) and waits again (seconds).
WAIT_SECONDS = 3e-3

_POLL_SECONDS: float | None = None


def poll_seconds() -> float:
    """Seconds one poll of a spin takes on this machine (an atomic read and :func:`spin_pause`),
    measured once per process: the fastest of a few runs of :func:`wait_blocks` on a call that
    never ends. The spins are counted in polls, whose duration depends on the processor (x86's
    ``pause`` takes from a few cycles to over a hundred, by generation) and on the hypervisor;
    about 30 ns on the Zen 3 and 35 ns on the Zen 1 machine of docs/PERFORMANCE.md.
    :func:`polls` turns seconds into polls with it."""
    global _POLL_SECONDS
    if _POLL_SECONDS is None:
        control = np.zeros(SERVING + 1, dtype=np.int64)
        control[END] = 1  # (DONE stays 0: every poll fails)
        n = 1 << 14
        wait_blocks(control, 1)  # (compiles or loads it)
        best = float("inf")
        for _ in range(5):
            start = perf_counter()
            wait_blocks(control, n)
            best = min(best, perf_counter() - start)
        _POLL_SECONDS = max(best / n, 1e-10)
    return _POLL_SECONDS


def polls(seconds: float) -> int:
    """The polls of a spin of about ``seconds`` on this machine (:func:`poll_seconds`), at least 1."""
    return max(1, int(round(seconds / poll_seconds())))


def serve_window(gaps) -> float:
    """How long a helper of a :class:`ServedBlocks` should spin for the next call (seconds),
    given the gaps between its recent calls (seconds, from the end of one to the start of the
    next): 1.5 times their upper quartile where that is within :data:`SERVE_SECONDS_MAX` (the
    calls come close enough that spinning beats a wake-up through the pool), clipped to
    [:data:`SERVE_SECONDS_MIN`, :data:`SERVE_SECONDS_MAX`]; else, and without gaps,
    :data:`SERVE_SECONDS_MIN`."""
    if not len(gaps):
        return SERVE_SECONDS_MIN
    upper = sorted(gaps)[(3 * len(gaps)) // 4]
    if upper > SERVE_SECONDS_MAX:
        return SERVE_SECONDS_MIN
    return min(SERVE_SECONDS_MAX, max(SERVE_SECONDS_MIN, 1.5 * upper))


def compiled_entry(function, *args):
    """``function(*args)`` (compiles or loads the numba function for these argument types), then
    the compiled function for those types itself, called without the dispatcher, which types
    every argument of every call; the dispatcher if the compiled one is not found."""
    function(*args)
    compiled = function.overloads.get(tuple(numba.typeof(a) for a in args))
    return function if compiled is None else compiled.entry_point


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
        return builder.atomic_rmw("add", array.data, one, "acq_rel")
    return types.int64(counter), codegen


def _slot(context, builder, signature, args):
    """The address of ``array[index]`` (a C-contiguous int64 array)."""
    array = context.make_array(signature.args[0])(context, builder, args[0])
    return builder.gep(array.data, [args[1]])


def _int64_array(array) -> bool:
    return isinstance(array, types.Array) and array.dtype == types.int64 and array.ndim == 1


@intrinsic
def atomic_add(typingctx, array, index):
    """``array[index] += 1`` as one atomic operation (acquire-release); returns the value before."""
    if not (_int64_array(array) and isinstance(index, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        one = context.get_constant(types.int64, 1)
        return builder.atomic_rmw("add", _slot(context, builder, signature, args), one, "acq_rel")
    return types.int64(array, types.intp), codegen


@intrinsic
def atomic_load(typingctx, array, index):
    """``array[index]``, read as one atomic operation (acquire: what the writer stored before it
    is seen too)."""
    if not (_int64_array(array) and isinstance(index, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        return builder.load_atomic(_slot(context, builder, signature, args), "acquire", 8)
    return types.int64(array, types.intp), codegen


@intrinsic
def atomic_store(typingctx, array, index, value):
    """``array[index] = value`` as one atomic operation (release: what this thread stored
    before is seen with it)."""
    if not (_int64_array(array) and isinstance(index, types.Integer) and isinstance(value, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        builder.store_atomic(args[2], _slot(context, builder, signature, args), "release", 8)
        return context.get_dummy_value()
    return types.void(array, types.intp, types.int64), codegen


@intrinsic
def atomic_swap(typingctx, array, index, expected, value):
    """``array[index] = value`` if it holds ``expected``, as one atomic operation; whether it did."""
    if not (_int64_array(array) and isinstance(index, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        result = builder.cmpxchg(_slot(context, builder, signature, args), args[2], args[3], "acq_rel", "acquire")
        return builder.extract_value(result, 1)
    return types.boolean(array, types.intp, types.int64, types.int64), codegen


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


@intrinsic
def spin_pause(typingctx):
    """A hint to the processor that this thread is spinning (x86's ``pause``: the other
    threads of its core run on meanwhile, and the spin ends without a memory-order stall);
    nothing elsewhere."""
    def codegen(context, builder, signature, args):
        if _X86:
            fn = builder.module.declare_intrinsic("llvm.x86.sse2.pause", fnty=ir.FunctionType(ir.VoidType(), []))
            builder.call(fn, [])
        return context.get_dummy_value()
    return types.void(), codegen


@numba.njit(cache=True, nogil=True, inline="always")
def block_done(blocks):
    """Count a block as finished (a :class:`ServedBlocks` call waits for all of them:
    :func:`wait_blocks`); nothing for a plain counter [next, end] or [next, end, parts]."""
    if blocks.shape[0] > DONE:
        atomic_add(blocks, DONE)


@numba.njit(cache=True, nogil=True, inline="always")
def current_call(blocks):
    """The number of the call a :class:`ServedBlocks` control array is at (0 for a plain counter)."""
    return atomic_load(blocks, CALL) if blocks.shape[0] > CALL else 0


@numba.njit(cache=True, nogil=True, inline="always")
def next_call(blocks, helper, seen):
    """Helper ``helper`` (>= 1) of a :class:`ServedBlocks` call, its blocks run: spin until the
    control array's call number moves on from ``seen``, then return the new one (claim its
    blocks); -1 when no call came within ``blocks[SPINS]`` polls (return to the pool), or
    for the calling thread (``helper`` 0) and a plain counter.

    It reads the number of polls from ``blocks[SPINS]`` as it goes (a test sets it). Before it
    leaves, a helper marks itself not serving (``blocks[SERVING + helper]``, which the
    caller sets again when it wakes the helper through the pool); a call that came in between
    is served if the helper can take the mark back, and else left to the helper the caller
    has just woken, so that one helper per slot claims blocks at any moment."""
    if helper == 0 or blocks.shape[0] <= SERVING + helper:
        return -1
    spins = 0
    while True:
        call = atomic_load(blocks, CALL)
        if call != seen:
            return call
        spin_pause()
        spins += 1
        if spins >= atomic_load(blocks, SPINS):
            atomic_store(blocks, SERVING + helper, 0)
            call = atomic_load(blocks, CALL)
            if call == seen or not atomic_swap(blocks, SERVING + helper, 0, 1):
                return -1
            return call


@numba.njit(cache=True, nogil=True)
def start_call(blocks, threads):
    """Start a :class:`ServedBlocks` call: no block claimed or done, the call number on by one;
    returns the helpers (a bit mask, bit t for helper t) that were not serving and are now
    marked as such: the caller wakes them through the pool."""
    atomic_store(blocks, DONE, 0)
    atomic_store(blocks, NEXT, 0)
    atomic_add(blocks, CALL)
    wake = 0
    for helper in range(1, threads):
        if atomic_swap(blocks, SERVING + helper, 0, 1):
            wake |= 1 << helper
    return wake


@numba.njit(cache=True, nogil=True)
def wait_blocks(blocks, spins):
    """Spin until every block of the current :class:`ServedBlocks` call is done; False if they
    were not within ``spins`` polls (the caller looks at its helpers, then waits again)."""
    end = blocks[END]
    for _ in range(spins):
        if atomic_load(blocks, DONE) >= end:
            return True
        spin_pause()
    return atomic_load(blocks, DONE) >= end


def run_blocks(kernel, n_blocks: int, *args, threads: int | None = None, per_thread=None) -> None:
    """``kernel(blocks, *args)`` on up to ``threads`` threads, which claim the blocks
    0..n_blocks-1 one at a time (:func:`claim_block`; ``blocks`` is the shared counter).

    With ``per_thread`` (a sequence, at least one item per thread), the i-th thread's call
    gets ``per_thread[i]`` as its last argument (a thread's own scratch), or as its last
    arguments if it is a tuple.
    """
    threads = max(1, min(thread_count() if threads is None else int(threads), int(n_blocks)))
    if per_thread is not None:
        if len(per_thread) < threads:
            raise ValueError(f"per_thread has {len(per_thread)} items for {threads} threads")
        extra = [item if isinstance(item, tuple) else (item,) for item in per_thread]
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


_SERVE_POOL: ThreadPoolExecutor | None = None
_SERVED: weakref.WeakSet = weakref.WeakSet()


def _serve_pool() -> ThreadPoolExecutor:
    """The pool the helpers of :class:`ServedBlocks` run in: its own, apart from
    :func:`run_blocks`'s, and with room for the helpers of several batches at once (a helper
    serving one batch's calls occupies its thread until it returns)."""
    global _SERVE_POOL
    with _LOCK:
        if _SERVE_POOL is None:
            _SERVE_POOL = ThreadPoolExecutor(max_workers=max(4, 4 * thread_count()),
                                             thread_name_prefix="quadtrack-serve")
        return _SERVE_POOL


def _after_fork_in_child() -> None:  # (a forked process has no helper threads: none serves)
    global _SERVE_POOL, _POOL, _POOL_SIZE
    _SERVE_POOL, _POOL, _POOL_SIZE = None, None, 0
    for served in list(_SERVED):
        served.control[SERVING:] = 0


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


class ServedBlocks:
    """Calls of ``kernel(control, *args, per_thread[t], t)`` on ``threads`` threads, the helpers
    serving successive calls from inside the kernel (module docstring, "Served blocks").

    ``kernel`` claims its blocks from ``control`` with :func:`claim_block`, counts each one run
    with :func:`block_done` and, out of blocks, asks :func:`next_call` for the next call (which
    returns -1 to the calling thread, t = 0). ``args`` are the same objects at every call: the
    helpers hold the ones of the call that woke them, so the caller changes what the arrays
    hold, never the arrays (the records in ``per_thread`` likewise).

    Parameters
    ----------
    kernel : callable
        The compiled kernel (a numba dispatcher or the entry point of one of its compilations).
    n_blocks, threads : int
        Blocks per call, threads (the calling one and ``threads - 1`` helpers).
    args : tuple
        The kernel's arguments between the control array and the thread's own item.
    per_thread : sequence
        One item per thread (its scratch): the calling thread's first.
    """

    def __init__(self, kernel, n_blocks: int, threads: int, args: tuple, per_thread) -> None:
        self.threads = threads = max(1, min(int(threads), int(n_blocks), 63))  # (start_call's bit mask)
        if len(per_thread) < threads:
            raise ValueError(f"per_thread has {len(per_thread)} items for {threads} threads")
        self.control = np.zeros(SERVING + threads, dtype=np.int64)
        self.control[END], self.control[PARTS] = n_blocks, threads
        self._fixed_spins: int | None = None
        self._gaps: list = []
        self._last_end: float | None = None
        self._wait_polls = polls(WAIT_SECONDS)
        self.control[SPINS] = polls(SERVE_SECONDS_MIN)
        self.kernel, self.args, self.per_thread = kernel, tuple(args), list(per_thread)[:threads]
        self._helpers: dict = {}
        # (called without the dispatcher; the two calls here find no helper and run no block)
        self._start = compiled_entry(start_call, self.control, 0)
        self._wait = compiled_entry(wait_blocks, self.control, 1)
        _SERVED.add(self)

    def __call__(self) -> None:
        """One call: every block run once, on the calling thread and the helpers."""
        control, args = self.control, self.args
        if self._last_end is not None and self._fixed_spins is None:  # (the helpers' spin follows the gaps)
            self._gaps.append(perf_counter() - self._last_end)
            if len(self._gaps) == SERVE_GAPS:
                control[SPINS] = polls(serve_window(self._gaps))
                self._gaps.clear()
        wake = self._start(control, self.threads)
        if wake:
            pool = _serve_pool()
            for helper in range(1, self.threads):
                if wake >> helper & 1:
                    self._helpers[helper] = pool.submit(self.kernel, control, *args, self.per_thread[helper], helper)
        self.kernel(control, *args, self.per_thread[0], 0)
        while not self._wait(control, self._wait_polls):
            self._check_helpers()
        self._last_end = perf_counter()

    @property
    def spins(self) -> int:
        """The polls a helper makes for the next call before it returns to the pool
        (``control[SPINS]``; a helper reads it as it spins). By default it follows the gaps
        between the calls (every :data:`SERVE_GAPS` calls, :func:`serve_window` of their gaps in
        :func:`polls`); set, it stays as set (a test's 0: return at once, or ``1 << 50``: never)."""
        return int(self.control[SPINS])

    @spins.setter
    def spins(self, value: int) -> None:
        self._fixed_spins = int(value)
        self.control[SPINS] = self._fixed_spins

    def _check_helpers(self) -> None:
        """Raise if a helper failed, or if all have returned and blocks are still not done (the
        calling thread is done with its own)."""
        for future in self._helpers.values():
            if future.done() and future.exception() is not None:
                raise RuntimeError("a helper thread of the kernel failed") from future.exception()
        if all(future.done() for future in self._helpers.values()) and not self._wait(self.control, 1):
            raise RuntimeError(f"{self.control[END] - self.control[DONE]} blocks of the call were not run")
