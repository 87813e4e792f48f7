"""Lane access: one kernel for values shared by all drones and values that differ per drone.

The compiled kernels work on *lanes*: drone ``b`` of a batch is column ``b`` of every
lane-major array (rows are state components or channels, columns drones), and a kernel
loops over ``b in range(lo, hi)`` so that LLVM vectorises the loop (SIMD over drones).

Every lane loop runs over :func:`lane_range` (unsigned drone indices).

The plant's parameters are the same for every drone in the simulator but differ per drone
in the environments (a float per field, or an array over drones): :func:`lane` reads either
form; numba resolves the choice when it compiles, so there is no run-time branch.

:func:`zero_lanes` and :func:`copy_lane` work on a whole record of lane arrays (a
controller's persistent state), whatever its fields.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import types
from numba.extending import overload


@numba.njit(cache=True, nogil=True, inline="always")
def lane_range(lo, hi):
    """The bounds of ``range(lo, hi)`` over drones as unsigned integers.

    Kernels loop over ``for b in range(*lane_range(lo, hi))``: with signed indices numba
    cannot prove ``b >= 0`` and guards every array access against negative-index
    wraparound, which keeps LLVM from vectorising the loop.
    """
    return np.uint64(lo), np.uint64(hi)


def lane(value, b):
    """``value[b]`` if ``value`` is an array over drones, else ``value`` (a scalar shared by all)."""
    return value[b] if hasattr(value, "shape") else value


@overload(lane, jit_options={"cache": True})
def _lane(value, b):
    if isinstance(value, types.Array):
        return lambda value, b: value[b]
    return lambda value, b: value


# --------------------------------------------------------------------------------------
# Whole records of lane arrays (a controller's state): zero lanes, copy a lane
# --------------------------------------------------------------------------------------
def _zero_field(arr, lo, hi):
    arr[..., lo:hi] = 0


@overload(_zero_field, jit_options={"cache": True})
def _zero_field_impl(arr, lo, hi):
    if isinstance(arr, types.Array) and arr.ndim == 1:
        def impl(arr, lo, hi):
            for b in range(lo, hi):
                arr[b] = 0
        return impl
    if isinstance(arr, types.Array) and arr.ndim == 2:
        def impl(arr, lo, hi):
            for j in range(arr.shape[0]):
                for b in range(lo, hi):
                    arr[j, b] = 0
        return impl
    if isinstance(arr, types.BaseTuple):  # a nested record (a cascade's laws)
        return lambda arr, lo, hi: zero_lanes(arr, lo, hi)
    raise numba.core.errors.TypingError(f"record fields must be lane arrays (N,) or (rows, N), got {arr}")


def zero_lanes(record, lo, hi):
    """Set drones lo..hi of every field of ``record`` (lane arrays (N,) or (rows, N), or nested
    records of them) to zero."""
    for arr in record:
        _zero_field(arr, lo, hi)


@overload(zero_lanes, jit_options={"cache": True})
def _zero_lanes(record, lo, hi):
    if len(record) == 0:
        return lambda record, lo, hi: None

    def impl(record, lo, hi):  # first field, then the rest (numba types each level)
        _zero_field(record[0], lo, hi)
        zero_lanes(record[1:], lo, hi)
    return impl


def _copy_field(dst, src, b):
    dst[..., b] = src[..., b]


@overload(_copy_field, jit_options={"cache": True})
def _copy_field_impl(dst, src, b):
    if isinstance(dst, types.Array) and dst.ndim == 1:
        def impl(dst, src, b):
            dst[b] = src[b]
        return impl
    if isinstance(dst, types.Array) and dst.ndim == 2:
        def impl(dst, src, b):
            for j in range(dst.shape[0]):
                dst[j, b] = src[j, b]
        return impl
    if isinstance(dst, types.BaseTuple):
        return lambda dst, src, b: copy_lane(dst, src, b)
    raise numba.core.errors.TypingError(f"record fields must be lane arrays (N,) or (rows, N), got {dst}")


def copy_lane(dst, src, b):
    """Copy drone b of every field of the record ``src`` into ``dst`` (a record of the same type)."""
    for d, s in zip(dst, src):
        _copy_field(d, s, b)


@overload(copy_lane, jit_options={"cache": True})
def _copy_lane(dst, src, b):
    if len(dst) == 0:
        return lambda dst, src, b: None

    def impl(dst, src, b):
        _copy_field(dst[0], src[0], b)
        copy_lane(dst[1:], src[1:], b)
    return impl


def _copy_field_range(dst, src, lo, hi):
    dst[..., lo:hi] = src[..., lo:hi]


@overload(_copy_field_range, jit_options={"cache": True})
def _copy_field_range_impl(dst, src, lo, hi):
    if isinstance(dst, types.Array) and dst.ndim == 1:
        def impl(dst, src, lo, hi):
            for b in range(lo, hi):
                dst[b] = src[b]
        return impl
    if isinstance(dst, types.Array) and dst.ndim == 2:
        def impl(dst, src, lo, hi):
            for j in range(dst.shape[0]):
                for b in range(lo, hi):
                    dst[j, b] = src[j, b]
        return impl
    if isinstance(dst, types.BaseTuple):
        return lambda dst, src, lo, hi: copy_lanes(dst, src, lo, hi)
    raise numba.core.errors.TypingError(f"record fields must be lane arrays (N,) or (rows, N), got {dst}")


def copy_lanes(dst, src, lo, hi):
    """Copy drones lo..hi of every field of the record ``src`` into ``dst`` (field by field, so
    that each copy is one loop over drones)."""
    for d, s in zip(dst, src):
        _copy_field_range(d, s, lo, hi)


@overload(copy_lanes, jit_options={"cache": True})
def _copy_lanes(dst, src, lo, hi):
    if len(dst) == 0:
        return lambda dst, src, lo, hi: None

    def impl(dst, src, lo, hi):
        _copy_field_range(dst[0], src[0], lo, hi)
        copy_lanes(dst[1:], src[1:], lo, hi)
    return impl
