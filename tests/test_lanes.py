"""quad_env.lanes: borrowed records (arrays numba does not reference-count), shifted records, the
block claims, and the helpers on whole records of lane arrays."""

from typing import NamedTuple

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_env.lanes import BorrowedArray, borrowed, copy_lane, copy_lanes, shifted, zero_lanes
from quad_env.parallel import CALL, NEXT, SERVING, SPINS, claim_block, next_call, start_call


class Record(NamedTuple):
    a: np.ndarray
    b: np.ndarray
    scale: float
    inner: tuple


@numba.njit
def _write(b, i, value):
    if value != value:
        raise ValueError("NaN")
    b[i] = value


@numba.njit
def _scale_into(rec):
    a, b, inner = rec.a, rec.b, rec.inner
    for i in range(a.shape[0]):
        _write(b, i, rec.scale * a[i] + inner[0][i])


@numba.njit
def _run_borrowed(rec):
    _scale_into(borrowed(rec))


@numba.njit
def _run_plain(rec):
    _scale_into(rec)


def _record():
    return Record(np.arange(5.0), np.zeros(5), 2.0, (np.full(5, 10.0), np.ones((2, 3))))


def test_borrowed_record_writes_the_numpy_arrays():
    rec = _record()
    _run_borrowed(rec)
    np.testing.assert_array_equal(rec.b, 2.0 * np.arange(5.0) + 10.0)


def test_borrowed_types_every_array_nested_and_keeps_the_rest():
    rec = _record()
    _run_borrowed(rec)
    borrowed_sig = [s for s in _scale_into.signatures if isinstance(s[0].types[0], BorrowedArray)]
    assert len(borrowed_sig) == 1
    fields = borrowed_sig[0][0]
    assert isinstance(fields.types[0], BorrowedArray) and isinstance(fields.types[1], BorrowedArray)
    assert fields.types[2] == numba.float64
    assert all(isinstance(t, BorrowedArray) for t in fields.types[3].types)
    assert fields.instance_class is Record


def test_borrowed_arrays_take_no_part_in_reference_counting():
    """The kernel compiled for the borrowed record has no reference-count calls; the same
    kernel for the plain record has them (so the check can fail)."""
    rec = _record()
    _run_borrowed(rec)
    _run_plain(rec)
    irs = {isinstance(sig[0].types[0], BorrowedArray): _scale_into.inspect_llvm(sig)
           for sig in _scale_into.signatures}
    assert "@NRT_incref" not in irs[True] and "@NRT_decref" not in irs[True]
    assert "@NRT_incref" in irs[False]


class Lanes(NamedTuple):
    one: np.ndarray
    rows: np.ndarray
    nested: tuple


@numba.njit
def _fill_shifted(rec, lo, hi):
    s = shifted(borrowed(rec), lo)
    for b in range(lo, hi):
        s.one[b] = b
        for j in range(s.rows.shape[0]):
            s.rows[j, b] = 100 * j + b
        s.nested[0][1, b] = -b


def test_shifted_record_addresses_the_block_from_its_first_drone():
    """Column b of a record shifted by lo is column b - lo of the block-wide arrays."""
    rec = Lanes(np.zeros(4), np.zeros((3, 4)), (np.zeros((2, 4)),))
    _fill_shifted(rec, 1000, 1004)
    drones = np.arange(1000, 1004)
    np.testing.assert_array_equal(rec.one, drones)
    np.testing.assert_array_equal(rec.rows, 100 * np.arange(3)[:, None] + drones)
    np.testing.assert_array_equal(rec.nested[0], np.stack([np.zeros(4), -drones]))


def test_run_blocks_hands_each_thread_its_own_item():
    from quad_env.parallel import run_blocks

    seen = []

    def kernel(blocks, tag, mine):
        seen.append((tuple(blocks), tag, mine))

    run_blocks(kernel, 5, "t", threads=2, per_thread=["a", "b"])
    assert sorted(x[1:] for x in seen) == [("t", "a"), ("t", "b")]
    assert seen[0][0] == (0, 5, 2)  # one shared counter [next, end, parts]
    seen.clear()
    run_blocks(kernel, 5, "t", threads=1, per_thread=["a"])
    assert seen == [((0, 5, 1), "t", "a")]
    with pytest.raises(ValueError, match="per_thread"):
        run_blocks(kernel, 5, "t", threads=2, per_thread=["a"])
    seen.clear()  # a tuple item is spread over the last arguments
    run_blocks(lambda blocks, mine, index: seen.append((mine, index)), 5, threads=2, per_thread=[("a", 0), ("b", 1)])
    assert sorted(seen) == [("a", 0), ("b", 1)]


@numba.njit(nogil=True)
def _claim_all(blocks, ran, spin):
    ib = claim_block(blocks)
    while ib >= 0:
        ran[ib] += 1
        x = 0.0
        for i in range(spin):  # some work, so that the threads overlap
            x += i * 1e-9
        ran[ib] += 0 if x >= 0 else 1
        ib = claim_block(blocks)


def test_claimed_blocks_run_exactly_once_on_any_number_of_threads():
    from quad_env.parallel import run_blocks

    for threads in (1, 2, 4):
        ran = np.zeros(500, dtype=np.int64)
        run_blocks(_claim_all, 500, ran, 20000, threads=threads)
        np.testing.assert_array_equal(ran, 1)


@numba.njit
def _claim_order(blocks, out):
    k = 0
    ib = claim_block(blocks)
    while ib >= 0:
        out[k] = ib
        k += 1
        ib = claim_block(blocks)
    return k


@given(st.integers(1, 300), st.integers(1, 8))
@settings(max_examples=200, deadline=None)
def test_blocks_are_claimed_from_the_parts_in_turn_each_exactly_once(n, parts):
    """claim_block with [next, end, parts]: every block once, and (claims taken one after the
    other) from the parts of the batch in turn, so that threads claiming in turn run blocks far
    apart (false sharing at the blocks' boundaries); [next, end] is the plain order."""
    out = np.full(n + 1, -1, dtype=np.int64)
    count = _claim_order(np.array([0, n, parts], dtype=np.int64), out)
    assert count == n and sorted(out[:n].tolist()) == list(range(n))
    per_part = -(-n // parts)
    expected = [(i % parts) * per_part + i // parts for i in range(parts * per_part)]
    assert out[:n].tolist() == [b for b in expected if b < n]
    count = _claim_order(np.array([0, n], dtype=np.int64), out)
    assert count == n and out[:n].tolist() == list(range(n))


def test_two_parts_alternate_between_the_halves_of_the_batch():
    out = np.zeros(40, dtype=np.int64)
    assert _claim_order(np.array([0, 32, 2], dtype=np.int64), out) == 32
    assert out[:6].tolist() == [0, 16, 1, 17, 2, 18]
    assert _claim_order(np.array([0, 5, 2], dtype=np.int64), out) == 5
    assert out[:5].tolist() == [0, 3, 1, 4, 2]


def test_a_served_claim_after_the_next_call_started_runs_that_call_s_block():
    """The control array of quad_env.parallel.ServedBlocks (tests/test_parallel.py), on one
    thread: a claim that comes after start_call (of the next call) gets that call's first
    block, and next_call sees the new call number."""
    control = np.zeros(SERVING + 2, dtype=np.int64)
    control[1], control[2], control[SPINS] = 4, 2, 1
    start_call(control, 1)
    call = control[CALL]
    out = np.full(8, -1, dtype=np.int64)
    k = _claim_order(control, out)
    assert sorted(out[:k].tolist()) == [0, 1, 2, 3] and control[NEXT] > 4
    assert start_call(control, 2) == 0b10  # helper 1 was not serving: it is to be woken
    assert control[SERVING + 1] == 1 and start_call(control, 2) == 0  # (now marked)
    assert claim_block(control) == 0 and next_call(control, 1, call) == call + 2
    assert next_call(control, 0, call) == -1  # the calling thread serves one call


# --------------------------------------------------------------------------------------
# zero_lanes, copy_lane, copy_lanes: one flat function per record type
# --------------------------------------------------------------------------------------
class _Inner(NamedTuple):
    rows: np.ndarray
    flags: np.ndarray


class _State(NamedTuple):
    x: np.ndarray
    inner: _Inner
    y: np.ndarray


class _Empty(NamedTuple):
    pass


@numba.njit
def _record_ops(state, other, empty, lo, hi, b):
    zero_lanes(state, lo, hi)
    copy_lane(other, state, b)
    copy_lanes(other, state, hi, hi + 2)
    zero_lanes(empty, lo, hi)
    copy_lane(empty, empty, b)


def _state(rng, n):
    return _State(rng.normal(size=n), _Inner(rng.normal(size=(3, n)), rng.normal(size=n) > 0),
                  rng.normal(size=(2, n)))


def test_record_helpers_zero_and_copy_every_lane_array_of_nested_records():
    rng = np.random.default_rng(0)
    n, lo, hi, b = 9, 2, 5, 1
    state, other = _state(rng, n), _state(rng, n)
    before = [np.array(a) for a in (state.x, state.inner.rows, state.inner.flags, state.y)]
    target = [np.array(a) for a in (other.x, other.inner.rows, other.inner.flags, other.y)]
    _record_ops(state, other, _Empty(), lo, hi, b)
    for old, new, out, tgt in zip(before, (state.x, state.inner.rows, state.inner.flags, state.y),
                                  (other.x, other.inner.rows, other.inner.flags, other.y), target):
        expect = old.copy()
        expect[..., lo:hi] = 0
        np.testing.assert_array_equal(new, expect)  # zeroed lo..hi, nothing else
        tgt[..., b] = expect[..., b]
        tgt[..., hi:hi + 2] = expect[..., hi:hi + 2]
        np.testing.assert_array_equal(out, tgt)  # drone b and drones hi..hi+2 copied, nothing else


def test_record_helpers_refuse_a_field_that_is_not_a_lane_array():
    class Bad(NamedTuple):
        x: np.ndarray
        cube: np.ndarray

    @numba.njit
    def zero(record):
        zero_lanes(record, 0, 1)

    with pytest.raises(numba.core.errors.TypingError, match="lane arrays"):
        zero(Bad(np.zeros(3), np.zeros((2, 2, 3))))


def test_an_overload_serves_a_kernel_by_its_own_function_only_with_the_same_options():
    from controllers.arptnsmc import arptnsmc_channels
    from quad_env._numba_cache import implementation

    def wrapper():
        pass

    assert implementation(arptnsmc_channels, wrapper) is arptnsmc_channels.py_func
    assert implementation(lambda: None, wrapper) is wrapper  # not a numba dispatcher
    for options in ({}, {"nogil": True}, {"nogil": True, "error_model": "numpy", "fastmath": True}):
        other = numba.njit(**options)(_record_ops.py_func)
        assert implementation(other, wrapper) is wrapper  # other options: the wrapper keeps them
