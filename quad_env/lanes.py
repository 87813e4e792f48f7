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
from numba.core import cgutils
from numba.extending import intrinsic, models, overload, register_model

from quad_env._numba_cache import OVERLOAD_OPTIONS

#: float64's largest finite value: ``abs(v) <= LARGEST_FLOAT`` is false for inf and NaN (the
#: kernels' finiteness test, a comparison that vectorises)
LARGEST_FLOAT = 1.7976931348623157e308


@numba.njit(cache=True, nogil=True, inline="always")
def lane_range(lo, hi):
    """The bounds of ``range(lo, hi)`` over drones as unsigned integers.

    Kernels loop over ``for b in range(*lane_range(lo, hi))``: with signed indices numba
    cannot prove ``b >= 0`` and guards every array access against negative-index
    wraparound, which keeps LLVM from vectorising the loop.
    """
    return np.uint64(lo), np.uint64(hi)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def clear_beyond(within, rows, limit, lo, hi):
    """Set ``within[b] = 0.0`` for each drone b of lo..hi that has an entry of ``rows`` (a lane
    array, rows by drones) beyond ``limit`` in magnitude or NaN; leave the other drones' values.

    Row by row, so that the loops over drones vectorise; with ``limit = LARGEST_FLOAT`` it
    clears the drones with a non-finite entry. The kernels' checks of a new state against the
    divergence limit and of a law's command and sliding variable for overflow
    (:func:`quad_env.loop.plant_step`, :func:`quad_env.loop.control_step`, the environments'
    phases) are this pass on a row ``within`` that starts at 1.0.
    """
    for j in range(rows.shape[0]):
        for b in range(*lane_range(lo, hi)):
            within[b] = within[b] if abs(rows[j, b]) <= limit else 0.0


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
def record_arrays(record):
    """The NumPy arrays of ``record`` (an array, or tuples and NamedTuples of them, nested), in
    order; other values (floats, flags) are skipped. In Python, for the records' NumPy side
    (:meth:`quad_env.envs.batch.DroneBatch.state_arrays`, scripts/env_cost.py's byte counts)."""
    if isinstance(record, np.ndarray):
        yield record
    elif isinstance(record, tuple):
        for item in record:
            yield from record_arrays(item)


def _leaves(record, path: str = "") -> list:
    """(path, ndim) of every lane array of the record type ``record``, nested records followed:
    ``[("[0]", 2), ("[2][1]", 1), ...]``."""
    leaves = []
    for i, field in enumerate(record.types):
        if isinstance(field, types.Array) and field.ndim in (1, 2):
            leaves.append((f"{path}[{i}]", field.ndim))
        elif isinstance(field, types.BaseTuple):  # a nested record (a cascade's laws)
            leaves.extend(_leaves(field, f"{path}[{i}]"))
        else:
            raise numba.core.errors.TypingError(
                f"record fields must be lane arrays (N,) or (rows, N), or records of them, got {field}")
    return leaves


def _record_function(name: str, arguments: str, records: tuple, record, statement, *, lanes: bool):
    """A function ``name`` of ``arguments`` (numba compiles it) that runs ``statement(k, index)``
    on the k-th lane array of each of ``records`` (named ``dst_k``, ``src_k`` ...) for every lane
    array of the record type ``record``, over the drones lo..hi (``lanes``) or at drone b, with
    ``index`` ``"b"`` or ``"j, b"`` (every row j of a 2-d array): one flat body.

    numba then compiles one function per record type. Written as a recursion over a record's
    fields (the first field, then the rest), it compiled one per field and nested record, each
    optimised and emitted over all those below it: tens of functions for a cascade's state.
    """
    lines = [f"def {name}({arguments}):"]
    for k, (path, ndim) in enumerate(_leaves(record)):
        lines += [f"    {arg}_{k} = {arg}{path}" for arg in records]
        indent = "    "
        if ndim == 2:
            lines.append(f"{indent}for j in range({records[0]}_{k}.shape[0]):")
            indent += "    "
        if lanes:
            lines.append(f"{indent}for b in range(*lane_range(lo, hi)):")
            indent += "    "
        lines.append(indent + statement(k, "b" if ndim == 1 else "j, b"))
    lines.append("    return None")
    namespace = {"lane_range": lane_range}
    exec("\n".join(lines), namespace)  # (generated from the record's type, never from user input)
    return namespace[name]


def _copy_statement(k: int, index: str) -> str:
    return f"dst_{k}[{index}] = src_{k}[{index}]"


# the package's kernel options but the cache: generated functions have no file to cache in
_RECORD_OPTIONS = {key: value for key, value in OVERLOAD_OPTIONS.items() if key != "cache"}


def zero_lanes(record, lo, hi):
    """Set drones lo..hi of every field of ``record`` (lane arrays (N,) or (rows, N), or nested
    records of them) to zero."""
    for arr in record:
        arr[..., lo:hi] = 0


@overload(zero_lanes, jit_options=_RECORD_OPTIONS)
def _zero_lanes(record, lo, hi):
    return _record_function("zero_lanes_of_record", "record, lo, hi", ("record",), record,
                            lambda k, i: f"record_{k}[{i}] = 0", lanes=True)


def copy_lane(dst, src, b):
    """Copy drone b of every field of the record ``src`` into ``dst`` (a record of the same type)."""
    for d, s in zip(dst, src):
        d[..., b] = s[..., b]


@overload(copy_lane, jit_options=_RECORD_OPTIONS)
def _copy_lane(dst, src, b):
    return _record_function("copy_lane_of_record", "dst, src, b", ("dst", "src"), dst, _copy_statement, lanes=False)


def copy_lanes(dst, src, lo, hi):
    """Copy drones lo..hi of every field of the record ``src`` into ``dst`` (field by field, so
    that each copy is one loop over drones)."""
    for d, s in zip(dst, src):
        d[..., lo:hi] = s[..., lo:hi]


@overload(copy_lanes, jit_options=_RECORD_OPTIONS)
def _copy_lanes(dst, src, lo, hi):
    return _record_function("copy_lanes_of_record", "dst, src, lo, hi", ("dst", "src"), dst, _copy_statement,
                            lanes=True)


# --------------------------------------------------------------------------------------
# Borrowed records
# --------------------------------------------------------------------------------------
class BorrowedArray(types.Array):
    """numba type of an array that numba does not reference-count (see :func:`borrowed`).

    Its data model is the array's with an untyped pointer in place of the meminfo, so
    numba emits no increment or decrement for it at all; views taken of it are ordinary
    arrays with a NULL meminfo (skipped by the counting, as :func:`numba.carray`'s).
    """

    def __init__(self, dtype, ndim, layout, readonly=False, aligned=True):
        super().__init__(dtype, ndim, layout, readonly=readonly, aligned=aligned,
                         name=f"borrowed array({dtype}, {ndim}d, {layout})")


@register_model(BorrowedArray)
class _BorrowedArrayModel(models.StructModel):
    def __init__(self, dmm, fe_type):
        members = [
            ("meminfo", types.voidptr),
            ("parent", types.pyobject),
            ("nitems", types.intp),
            ("itemsize", types.intp),
            ("data", types.CPointer(fe_type.dtype)),
            ("shape", types.UniTuple(types.intp, fe_type.ndim)),
            ("strides", types.UniTuple(types.intp, fe_type.ndim)),
        ]
        super().__init__(dmm, fe_type, members)


def _borrowed_type(typ):
    if isinstance(typ, types.Array):
        return BorrowedArray(typ.dtype, typ.ndim, typ.layout, readonly=not typ.mutable, aligned=typ.aligned)
    if isinstance(typ, types.BaseTuple):
        items = [_borrowed_type(t) for t in typ.types]
        if isinstance(typ, types.BaseNamedTuple):
            if isinstance(typ, types.NamedUniTuple):
                return types.NamedUniTuple(items[0], len(items), typ.instance_class)
            return types.NamedTuple(items, typ.instance_class)
        return types.Tuple(items)  # (a UniTuple when the items agree)
    return typ


def _borrow_value(context, builder, typ, borrowed_typ, value):
    """``value`` of numba type ``typ`` as a value of ``borrowed_typ``: every array's meminfo NULL."""
    if isinstance(typ, types.Array):
        source = context.make_array(typ)(context, builder, value=value)
        target = context.make_helper(builder, borrowed_typ)
        for name in ("parent", "nitems", "itemsize", "data", "shape", "strides"):
            setattr(target, name, getattr(source, name))
        target.meminfo = cgutils.get_null_value(target.meminfo.type)
        return target._getvalue()
    if isinstance(typ, types.BaseTuple):
        out = cgutils.get_null_value(context.get_value_type(borrowed_typ))
        for i, (item_type, borrowed_item) in enumerate(zip(typ.types, borrowed_typ.types)):
            item = builder.extract_value(value, i)
            out = builder.insert_value(out, _borrow_value(context, builder, item_type, borrowed_item, item), i)
        return out
    context.nrt.incref(builder, typ, value)  # anything else keeps numba's reference counting
    return value


@intrinsic
def borrowed(typingctx, record):
    """``record`` (an array, or a tuple or NamedTuple of arrays, nested) with its arrays as
    :class:`BorrowedArray`, which take no part in numba's reference counting.

    numba counts references to every array a compiled function passes on: a record of
    fifty arrays handed to a function that is not inlined costs fifty increments and
    fifty decrements, about a microsecond per call, whatever the function does with them.
    The environments' kernels pass their records to a dozen phases per call, and a single
    environment steps one drone per call, so the counting dominated its step.

    The caller owns the memory: the arrays must outlive every use of the borrowed record,
    as the NumPy arrays that :class:`~quad_env.envs.batch.DroneBatch` holds outlive its
    :class:`~quad_env.envs.kernels.EnvData`. A borrowed array must not be handed back to Python.
    """
    result = _borrowed_type(record)

    def codegen(context, builder, signature, args):
        return _borrow_value(context, builder, signature.args[0], signature.return_type, args[0])
    return result(record), codegen


def _shift_value(context, builder, typ, value, offset):
    """``value`` (a borrowed record) with every array's data pointer moved back by ``offset``
    columns of its last axis."""
    if isinstance(typ, BorrowedArray):
        array = context.make_helper(builder, typ, value=value)
        stride = builder.extract_value(array.strides, typ.ndim - 1)
        start = builder.bitcast(array.data, cgutils.voidptr_t)
        moved = builder.gep(start, [builder.neg(builder.mul(offset, stride))])
        array.data = builder.bitcast(moved, array.data.type)
        return array._getvalue()
    out = value
    for i, item_type in enumerate(typ.types):
        out = builder.insert_value(out, _shift_value(context, builder, item_type,
                                                     builder.extract_value(value, i), offset), i)
    return out


def _shiftable(typ) -> bool:
    if isinstance(typ, BorrowedArray):
        return True
    return isinstance(typ, types.BaseTuple) and all(_shiftable(t) for t in typ.types)


@intrinsic
def shifted(typingctx, record, offset):
    """A borrowed ``record`` (:func:`borrowed`) addressed from drone ``offset`` on: column
    ``b`` of each of its arrays is column ``b - offset`` of the original.

    The environments' scratch lanes are one block wide and shared by the blocks a thread
    runs: shifted to the block's first drone, the kernels index them by drone as they index
    the state, and a block's scratch stays in the cache whatever the batch size. Only
    columns ``offset .. offset + width - 1`` exist; the shape is the original's.
    """
    if not _shiftable(record) or not isinstance(offset, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        value, off = args
        off = context.cast(builder, off, signature.args[1], types.intp)
        return _shift_value(context, builder, signature.args[0], value, off)
    return record(record, offset), codegen
