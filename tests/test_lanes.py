"""quad_env.lanes.borrowed: records whose arrays numba does not reference-count."""

from typing import NamedTuple

import numba
import numpy as np

from quad_env.lanes import BorrowedArray, borrowed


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
