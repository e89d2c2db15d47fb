"""Arrays on the stack of a compiled function: the per-robot scratch of the kernel loops (docs/design.md).

``stack_array(rows, cols)`` in numba-compiled code returns a C-contiguous float64 array of shape ``(rows,)``
(``cols == 0``) or ``(rows, cols)``, whose memory is an ``alloca`` in the calling function's entry block. Both
sizes must be compile-time constants (the generated kernels pass their module constants ``D``, and the
controller's state and work sizes as literals). Such an array has no reference count (the loops run with
numba's NRT off), cannot alias the state arrays, and lives until the function returns; it must not be
returned or stored. Against the same scratch allocated on the heap and passed in, the paper run is about a fifth
faster with bit-identical results (CHANGELOG).

With ``NUMBA_DISABLE_JIT=1`` (the whole loop in plain Python, for a debugger) ``stack_array`` is ``np.empty``.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

__all__ = ["stack_array"]


def _heap_array(rows: int, cols: int) -> Any:
    """The uncompiled stand-in: a new array of the same shape."""
    return np.empty(rows) if cols == 0 else np.empty((rows, cols))


@intrinsic
def _stack_array(typingctx: Any, rows: Any, cols: Any) -> Any:
    """A float64 array of shape ``(rows,)`` (``cols == 0``) or ``(rows, cols)`` on the caller's stack."""
    if not isinstance(rows, types.IntegerLiteral) or not isinstance(cols, types.IntegerLiteral):
        return None
    r, c = int(rows.literal_value), int(cols.literal_value)
    nd = 1 if c == 0 else 2
    arrty = types.Array(types.float64, nd, "C")

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        def ip(v: int) -> Any:
            return context.get_constant(types.intp, v)

        ptr = cgutils.alloca_once(builder, context.get_value_type(types.float64), size=ip(r * max(c, 1)))
        ary = make_array(arrty)(context, builder)
        shape = [ip(r)] if nd == 1 else [ip(r), ip(c)]
        strides = [ip(8)] if nd == 1 else [ip(8 * c), ip(8)]
        populate_array(ary, data=ptr, shape=shape, strides=strides, itemsize=ip(8), meminfo=None)
        return ary._getvalue()

    return arrty(rows, cols), codegen


stack_array: Any = _heap_array if numba.config.DISABLE_JIT else _stack_array
