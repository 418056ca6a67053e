"""Arrays passed to a compiled function by address: one small table instead of many arguments.

Numba's entry point converts every array argument of a compiled function
from its Python object on every call (about 0.05 µs an array here,
docs/performance.md). The serial planner takes some thirty arrays, most of
them a batch's constants and a workspace's buffers that stay where they are
from call to call: for a 5-vessel fleet, converting them costs about as
much as planning it. A
:class:`musv.engine.batch.Workspace` therefore writes each such array's
address and shape once into an int64 table (:func:`address_table`), and the
planner's by-address entry (:func:`musv.engine.plan.plan_batch_by_address`)
turns the table back into arrays (:func:`view1` to :func:`view4`), at the
cost of converting one array.

The table holds raw addresses, so whoever builds it keeps the arrays alive
and in place for as long as it is used (the workspace holds them in the same
record), and every array must have exactly the dtype and the number of
dimensions the compiled side reads it with: :func:`address_table` checks
both against the layout it is given and refuses anything else.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import carray, types
from numba.extending import intrinsic

from musv.compiled import kernel

#: Entries per array in a table: its address and up to four dimensions.
SLOT = 5


@intrinsic
def _pointer(typingctx, address, dtype):
    """The integer ``address`` as a pointer to ``dtype`` (a NumPy scalar type)."""
    pointer = types.CPointer(dtype.instance_type)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(pointer))

    return pointer(address, dtype), codegen


@kernel(inline="always")
def view1(table, k, dtype):
    """Array ``k`` of ``table``, one-dimensional."""
    i = SLOT * k
    return carray(_pointer(table[i], dtype), (table[i + 1],))


@kernel(inline="always")
def view2(table, k, dtype):
    """Array ``k`` of ``table``, two-dimensional."""
    i = SLOT * k
    return carray(_pointer(table[i], dtype), (table[i + 1], table[i + 2]))


@kernel(inline="always")
def view3(table, k, dtype):
    """Array ``k`` of ``table``, three-dimensional."""
    i = SLOT * k
    return carray(_pointer(table[i], dtype), (table[i + 1], table[i + 2], table[i + 3]))


@kernel(inline="always")
def view4(table, k, dtype):
    """Array ``k`` of ``table``, four-dimensional."""
    i = SLOT * k
    return carray(_pointer(table[i], dtype), (table[i + 1], table[i + 2], table[i + 3], table[i + 4]))


def address_table(arrays: Sequence[np.ndarray],
                  layout: Sequence[tuple[str, type, int]]) -> np.ndarray | None:
    """The table of ``arrays`` (their addresses and shapes), or None if one of them
    cannot be read by address: not C-contiguous, not aligned or not writeable (the
    compiled side reads every one as a writeable C array).

    Raises:
        TypeError: an array's dtype or dimensions differ from ``layout``'s
            entry for it (name, dtype, ndim), or the counts differ: the
            compiled side would misread it.
    """
    if len(arrays) != len(layout):
        raise TypeError(f"{len(arrays)} arrays for a layout of {len(layout)}")
    table = np.zeros(SLOT * len(arrays), dtype=np.int64)
    for k, (a, (name, dtype, ndim)) in enumerate(zip(arrays, layout, strict=True)):
        if not isinstance(a, np.ndarray) or a.dtype != dtype or a.ndim != ndim:
            raise TypeError(f"array {k} ({name}): expected {np.dtype(dtype)} with {ndim} dimensions, got "
                            f"{getattr(a, 'dtype', type(a).__name__)} with {getattr(a, 'ndim', '?')}")
        if not (a.flags.c_contiguous and a.flags.aligned and a.flags.writeable):
            return None
        table[SLOT * k] = a.ctypes.data
        table[SLOT * k + 1:SLOT * k + 1 + ndim] = a.shape
    return table
