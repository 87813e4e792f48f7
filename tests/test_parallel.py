"""quad_env.parallel.ServedBlocks: calls whose helper threads serve the next calls from inside
the kernel (module docstring of quad_env.parallel, "Served blocks")."""

import threading

import numba
import numpy as np
import pytest

from quad_env import parallel
from quad_env.parallel import (
    CALL,
    DONE,
    SERVE_GAPS,
    SERVE_SECONDS_MAX,
    SERVE_SECONDS_MIN,
    SERVING,
    ServedBlocks,
    block_done,
    claim_block,
    current_call,
    next_call,
    serve_window,
)


@numba.njit(nogil=True)
def _served_kernel(blocks, ran, who, spin, fail, mine, thread):
    """Count each block's runs in ``ran`` (one row per call number) and who ran it, as a kernel of
    ServedBlocks does: claim, run, block_done, and next_call when out of blocks. With ``fail``,
    helper 1 fails on the first block it claims."""
    call = current_call(blocks)
    ib = claim_block(blocks)
    while True:
        if ib < 0:
            call = next_call(blocks, thread, call)
            if call < 0:
                return
            ib = claim_block(blocks)
            continue
        if fail and thread == 1:
            raise ValueError("helper failed")
        x = 0.0
        for i in range(spin):  # some work, so that the threads overlap
            x += i * 1e-9
        row = min(current_call(blocks), ran.shape[0] - 1)
        ran[row, ib] += 1 if x >= 0 else 2
        who[ib] = thread
        block_done(blocks)
        ib = claim_block(blocks)


def _served(n_blocks, threads, calls, spin, fail=False):
    ran = np.zeros((calls + 2, n_blocks), dtype=np.int64)
    who = np.full(n_blocks, -1, dtype=np.int64)
    served = ServedBlocks(_served_kernel, n_blocks, threads, (ran, who, spin, fail), [None] * threads)
    return served, ran, who


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_every_block_of_every_call_runs_exactly_once(threads):
    served, ran, who = _served(64, threads, 200, 2000)
    for _ in range(200):
        served()
        assert served.control[DONE] == 64  # (the call returns when all are done)
    first = served.control[CALL] - 200 + 1
    np.testing.assert_array_equal(ran[first:first + 200], 1)
    assert ran.sum() == 200 * 64
    assert set(who.tolist()) <= set(range(threads))


def test_a_helper_serves_successive_calls_without_the_pool_and_returns_when_none_come():
    """With polls enough, one wake-up through the pool serves every later call; with none
    (control[SPINS] = 0) the helper returns to the pool, marked not serving, and the next call
    wakes it again."""
    if numba.get_num_threads() < 2:
        pytest.skip("needs two threads")
    served, ran, _ = _served(32, 2, 300, 2000)
    served.spins = 1 << 50  # (the helper never gives up waiting, whatever the machine's load)
    submits = []
    pool = parallel._serve_pool()
    original = pool.submit

    def counting(*args, **kwargs):
        submits.append(1)
        return original(*args, **kwargs)

    pool.submit = counting
    try:
        for _ in range(100):
            served()
        assert len(submits) == 1 and not served._helpers[1].done()
        served.spins = 0
        served._helpers[1].result(timeout=10)  # (it returns)
        assert served.control[SERVING + 1] == 0
        served.spins = 1 << 50
        served()
        assert len(submits) == 2 and served.control[SERVING + 1] == 1
    finally:
        pool.submit = original
        served.spins = 0
    assert ran.sum() == 101 * 32


def test_a_helper_that_fails_is_an_error_of_the_call_not_a_hang():
    if numba.get_num_threads() < 2:
        pytest.skip("needs two threads")
    served = _served(64, 2, 50, 20000, fail=True)[0]
    result = []

    def call():
        try:
            for _ in range(50):  # (one call where the helper claims a block before the caller takes all)
                served()
        except RuntimeError as error:
            result.append(error)

    caller = threading.Thread(target=call)
    caller.start()
    caller.join(timeout=60)
    assert not caller.is_alive(), "the call hangs"
    assert result and "helper thread" in str(result[0]) and isinstance(result[0].__cause__, ValueError)


def test_the_calling_thread_never_waits_for_a_helper_that_is_not_there():
    """A helper marked serving that is not (the state a forked child starts from, before the
    fork handler clears it) takes no block: the caller runs them all."""
    served, ran, who = _served(16, 2, 5, 10)
    served.control[SERVING + 1] = 1  # (no helper was woken: none will come)
    served()
    assert ran.sum() == 16 and set(who.tolist()) == {0}
    parallel._after_fork_in_child()
    assert served.control[SERVING:].tolist() == [0, 0]


def test_the_serve_window_follows_the_gaps_between_calls_within_its_bounds():
    assert serve_window([]) == SERVE_SECONDS_MIN
    assert serve_window([10e-6] * 16) == SERVE_SECONDS_MIN  # (calls close together: the shortest window)
    assert serve_window([400e-6] * 16) == pytest.approx(600e-6)  # (1.5 times the upper quartile)
    gaps = [100e-6] * 11 + [500e-6] * 5  # (a quarter of the gaps long: the upper quartile is theirs)
    assert serve_window(gaps) == pytest.approx(750e-6)
    assert serve_window([0.9e-3] * 16) == SERVE_SECONDS_MAX
    # calls further apart than the longest window (a policy's update between steps): no long spin
    assert serve_window([5e-3] * 16) == SERVE_SECONDS_MIN
    assert serve_window([100e-6] * 11 + [5e-3] * 5) == SERVE_SECONDS_MIN


def test_polls_turn_seconds_into_polls_of_this_machine():
    assert parallel.poll_seconds() > 0
    assert parallel.polls(1e-3) == pytest.approx(1e-3 / parallel.poll_seconds(), rel=1e-6, abs=1)
    assert parallel.polls(0.0) == 1


def test_served_calls_set_the_helpers_spin_from_their_gaps_unless_it_is_fixed(monkeypatch):
    clock = [0.0]
    monkeypatch.setattr(parallel, "perf_counter", lambda: clock[0])
    served = _served(4, 2, 3 * SERVE_GAPS + 4, 10)[0]
    assert served.spins == parallel.polls(SERVE_SECONDS_MIN)
    for _ in range(SERVE_GAPS + 1):  # (the first call has no gap before it)
        served()
        clock[0] += 400e-6  # (gaps of 0.4 ms: the window grows beyond the shortest)
    assert served.spins == parallel.polls(600e-6)
    for _ in range(SERVE_GAPS):
        served()
        clock[0] += 10e-3  # (calls far apart: back to the shortest)
    assert served.spins == parallel.polls(SERVE_SECONDS_MIN)
    served.spins = 0  # (fixed: the calls leave it)
    for _ in range(SERVE_GAPS + 1):
        served()
        clock[0] += 400e-6
    assert served.spins == 0
