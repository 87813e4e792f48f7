"""The closed loop, written once: control step, records, plant step, divergence, freezing.

Every closed loop of the package is made of the compiled steps below, applied to the drones
``lo <= b < hi`` of lane arrays (:mod:`quad_env.lanes`):

:func:`control_step`
    The controller's lane kernel (:func:`controllers.kernels.control_lanes`); a drone whose
    G(Gamma_1) is singular stops with status ``"singular"`` before its command is used.
:func:`record_step`
    State, command and sliding variable of the running drones into the records.
:func:`plant_step`
    Keep the state, integrate one control period (:func:`quad_env.plant.advance`), and stop a
    drone whose new state is non-finite or beyond the divergence limit, with status
    ``"diverged"``; a stopped drone stays at its last finite state.
:func:`freeze_records`
    After the run, the records of a stopped drone repeat its last finite sample, so no NaN
    or inf leaves a simulation.

:func:`closed_loop` is the fused loop of :func:`quad_env.simulator.simulate`: blocks of drones,
each stepped through the whole horizon while its lanes stay in cache, spread over the cores
by :func:`quad_env.parallel.run_blocks`. The
Python-controller loop of the simulator and the adaptive-period study of
:mod:`quad_env.experiments.sampling` call the same steps from Python.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from controllers.kernels import REF_NEXT, REF_ROWS, ControlScratch, control_lanes, model_terms
from quad_env.lanes import LARGEST_FLOAT, borrowed, clear_beyond, lane_range
from quad_env.parallel import claim_block
from quad_env.plant import PlantSpec, RK4Work, SharedDisturbance, advance, rk4_work

STATUS_OK = 0
STATUS_DIVERGED = 1
STATUS_SINGULAR = 2
STATUS_NAMES = {STATUS_OK: "ok", STATUS_DIVERGED: "diverged", STATUS_SINGULAR: "singular"}
_STATUS_STRINGS = np.array([STATUS_NAMES[c] for c in range(len(STATUS_NAMES))])


def status_names(codes: np.ndarray) -> np.ndarray:
    """The names (:data:`STATUS_NAMES`) of an array of status codes, by one indexing."""
    return _STATUS_STRINGS[codes]

BLOCK_SIZE = 128
"""Largest number of drones per block of the loops (lane arrays that stay in cache); smaller
batches are cut into at least four blocks per thread."""

jit = numba.njit(cache=True, nogil=True, error_model="numpy")
# The steps are thin: inlined into the loops that use them, so that the compiler optimises the
# controller's kernel once per loop rather than once per layer of calls.
step = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


class LoopBuffers(NamedTuple):
    """Lane arrays of a closed loop of N drones (allocated by :func:`loop_buffers`)."""

    command: np.ndarray    #: (inputs, N) the held command u
    reference: np.ndarray  #: (REF_ROWS, N) the reference of the current and the next sample, per drone
    sliding: np.ndarray    #: (6, N) the controller's sliding variable
    singular: np.ndarray   #: (N,) bool, written by the controller
    terms: ControlScratch      #: the controllers' scratch
    held: np.ndarray       #: (held_size, N) the plant's per-period values
    work: RK4Work          #: the integrator's scratch
    last: np.ndarray       #: (state_size, N) the state before the plant step
    stopped: np.ndarray    #: (N,) bool: diverged or singular
    code: np.ndarray       #: (N,) int64 status code (STATUS_*)
    done: np.ndarray       #: (N,) int64 control steps completed


def lane_width(n: int) -> int:
    """Columns of the (rows, width) lane arrays of n drones in the fused loop.

    A block of :data:`BLOCK_SIZE` drones touches 16 cache lines of each of a few hundred
    rows. Rows a multiple of 4 KiB apart (n = 4096: 32 KiB) put those lines into the same
    16 sets of the L1 and L2 caches, whose 8 ways cannot hold them, and the block streams
    from L3. The width makes the rows one block's segment (16 lines) plus a multiple of 64
    lines (4 KiB) apart, so that consecutive rows fill the next sets; n <= 504 (rows < 4 KiB
    apart) keeps n.
    """
    lines = -(-int(n) // 8)  # 8 doubles per 64-byte line
    if lines < 64:
        return int(n)
    segment = BLOCK_SIZE // 8
    return 8 * (lines + (segment - lines) % 64)


def loop_buffers(plant: PlantSpec, n: int, n_steps: int, width: int | None = None) -> LoopBuffers:
    """The :class:`LoopBuffers` of ``n`` drones on ``plant`` (``done`` starts at ``n_steps``); the
    (rows, N) lane arrays are ``width`` >= n wide (default n; :func:`lane_width` for speed), the
    (N,) status arrays n long (the fused loop's drone count is ``done``'s length)."""
    w = n if width is None else int(width)
    return LoopBuffers(np.zeros((plant.input_size, w)), np.zeros((REF_ROWS, w)), np.zeros((6, w)),
                       np.zeros(w, dtype=np.bool_), model_terms(w), np.zeros((plant.held_size, w)),
                       rk4_work(plant.state_size, w), np.empty((plant.state_size, w)), np.zeros(n, dtype=np.bool_),
                       np.zeros(n, dtype=np.int64),
                       np.full(n, n_steps, dtype=np.int64))


class Records(NamedTuple):
    """Records every ``every``-th control step (``every = 0``: none; arrays of length 0)."""

    state: np.ndarray      #: (R, N, state_size)
    command: np.ndarray    #: (R, N, inputs)
    sliding: np.ndarray    #: (R, N, 6)
    every: int


def records(plant: PlantSpec, n: int, n_steps: int, every: int) -> Records:
    """Zeroed :class:`Records` of ``n`` drones for ``n_steps`` control steps."""
    r = 0 if every == 0 else (n_steps + every - 1) // every
    return Records(np.zeros((r, n, plant.state_size)), np.zeros((r, n, plant.input_size)), np.zeros((r, n, 6)),
                   int(every))


def block_size(n: int) -> int:
    """Drones per block for a batch of n: at most :data:`BLOCK_SIZE`, at least 8, and at
    least four blocks per thread when the batch allows it."""
    from quad_env.parallel import thread_count

    per_thread = -(-n // (4 * thread_count()))
    return int(min(BLOCK_SIZE, max(8, per_thread)))


@step
def control_step(cp, pn, X, ref_row, ref_next, cst, dt, buf, k, lo, hi):
    """The controller's step at control step k with the reference ``ref_row`` (18,) at the
    sample and ``ref_next`` (>= 12,) at the next one, the same for every drone; newly singular
    drones stop with done = k, and so do drones whose command or sliding variable is not
    finite (the law overflowed: status diverged, the command zeroed), as in the loop of a
    controller written in Python, so that no non-finite value reaches the records."""
    for r in range(18):
        value = ref_row[r]
        for b in range(*lane_range(lo, hi)):
            buf.reference[r, b] = value
    for r in range(12):
        value = ref_next[r]
        for b in range(*lane_range(lo, hi)):
            buf.reference[REF_NEXT + r, b] = value
    # (borrowed, as the environments' records are: the law is compiled once for both, not once
    # for plain and once for borrowed arrays; quad_env.lanes.borrowed)
    control_lanes(cp, pn, borrowed(X), borrowed(buf.reference), borrowed(cst), dt, borrowed(buf.command),
                  borrowed(buf.sliding), borrowed(buf.singular), borrowed(buf.terms), lo, hi)
    # whether each drone's command and sliding variable are finite, row by row (loops over
    # drones that vectorise), into a row of the integrator's scratch, free until the plant step
    finite = buf.work.stage[0]
    for b in range(*lane_range(lo, hi)):
        finite[b] = 1.0
    clear_beyond(finite, buf.command, LARGEST_FLOAT, lo, hi)
    clear_beyond(finite, buf.sliding, LARGEST_FLOAT, lo, hi)
    for b in range(*lane_range(lo, hi)):
        if buf.stopped[b]:
            continue
        if buf.singular[b]:
            buf.stopped[b] = True
            buf.code[b] = STATUS_SINGULAR
            buf.done[b] = k
        elif finite[b] == 0.0:
            buf.stopped[b] = True
            buf.code[b] = STATUS_DIVERGED
            buf.done[b] = k
            for j in range(buf.command.shape[0]):
                buf.command[j, b] = 0.0


@step
def record_step(rec, k, X, buf, lo, hi):
    """Record the running drones at control step k (when k is a multiple of ``rec.every``)."""
    if rec.every <= 0 or k % rec.every != 0:
        return
    r = k // rec.every
    for b in range(*lane_range(lo, hi)):
        if buf.stopped[b]:
            continue
        for j in range(X.shape[0]):
            rec.state[r, b, j] = X[j, b]
        for j in range(buf.command.shape[0]):
            rec.command[r, b, j] = buf.command[j, b]
        for j in range(6):
            rec.sliding[r, b, j] = buf.sliding[j, b]


@step
def plant_step(pp, X, dsrc, n_sub, h, limit, buf, k, lo, hi):
    """Integrate one control period of the held command; returns how many drones still run.

    A drone whose new state has a non-finite entry or one beyond ``limit`` in magnitude stops
    with status diverged and done = k + 1; a stopped drone is put back to its last state.
    """
    n_state = X.shape[0]
    for j in range(n_state):
        for b in range(*lane_range(lo, hi)):
            buf.last[j, b] = X[j, b]
    advance(pp, X, buf.command, buf.held, dsrc, n_sub, h, buf.work, lo, hi)
    # whether each drone's new state is within the limit, row by row (loops over drones that
    # vectorise), into a row of the integrator's scratch, free after the step
    within = buf.work.stage[0]
    for b in range(*lane_range(lo, hi)):
        within[b] = 1.0
    clear_beyond(within, X, limit, lo, hi)  # (NaN too)
    running = 0
    for b in range(*lane_range(lo, hi)):
        if not buf.stopped[b]:
            if within[b] == 0.0:
                buf.stopped[b] = True
                buf.code[b] = STATUS_DIVERGED
                buf.done[b] = k + 1
            else:
                running += 1
        if buf.stopped[b]:
            for j in range(n_state):
                X[j, b] = buf.last[j, b]
    return running


@step
def freeze_records(rec, x0, buf, n_steps, lo, hi):
    """Records of a drone that stopped before ``n_steps`` repeat its last recorded sample
    (the initial state if it stopped before the first record)."""
    if rec.every <= 0:
        return
    n_rec = rec.state.shape[0]
    for b in range(*lane_range(lo, hi)):
        if buf.done[b] >= n_steps:
            continue
        first = (buf.done[b] + rec.every - 1) // rec.every
        for r in range(first, n_rec):
            if first > 0:  # element loops: a slice assignment compiles numba's shape-error formatting
                for j in range(rec.state.shape[2]):
                    rec.state[r, b, j] = rec.state[first - 1, b, j]
                for j in range(rec.command.shape[2]):
                    rec.command[r, b, j] = rec.command[first - 1, b, j]
                for j in range(rec.sliding.shape[2]):
                    rec.sliding[r, b, j] = rec.sliding[first - 1, b, j]
            else:
                for j in range(x0.shape[0]):
                    rec.state[r, b, j] = x0[j, b]


@jit
def closed_loop(blocks, block, cp, pn, pp, X, x0, cst, ref_table, dist_table, dt, n_sub, n_steps,
                limit, rec, buf):
    """The fused closed loop (module docstring) of the blocks of ``block`` drones that this
    thread claims from ``blocks`` (:func:`quad_env.parallel.claim_block`), in place on X
    (state_size, >= N) (N = the length of ``buf.done``: the lane arrays may be wider,
    :func:`lane_width`); run it on all blocks with :func:`quad_env.parallel.run_blocks`.

    ``x0`` is the initial state (for records of drones that stop at once); ``ref_table``
    (n_steps + 1, 18) (the reference at every sample and at the one after the last) and
    ``dist_table`` (n_steps, n_sub, 3, 6) hold the reference and the disturbance on the time
    grid, shared by all drones.
    """
    n = buf.done.shape[0]
    h = dt / n_sub
    ib = claim_block(blocks)
    while ib >= 0:
        lo = ib * block
        hi = min(n, lo + block)
        ib = claim_block(blocks)
        for k in range(n_steps):
            control_step(cp, pn, X, ref_table[k], ref_table[k + 1], cst, dt, buf, k, lo, hi)
            record_step(rec, k, X, buf, lo, hi)
            if plant_step(pp, X, SharedDisturbance(dist_table, k), n_sub, h, limit, buf, k, lo, hi) == 0:
                break
        freeze_records(rec, x0, buf, n_steps, lo, hi)
