"""Arrays on the stack of a compiled function: the per-robot scratch of the kernel loops (docs/design.md).

``stack_array(rows, cols)`` in numba-compiled code returns a C-contiguous float64 array of shape ``(rows,)``
(``cols == 0``) or ``(rows, cols)``, whose memory is an ``alloca`` in the calling function's entry block. Both
sizes must be compile-time constants (the generated kernels pass their module constants ``D``, and the
controller's state and work sizes as literals). Such an array has no reference count (the loops run with
numba's NRT off), cannot alias the state arrays, and lives until the function returns; it must not be
returned or stored. Measured on the paper run (RK4, 30,000 steps): 0.437 s against 0.538 s for the same
scratch allocated on the heap and passed in (minimum of 7), bit-identical results.
"""

from __future__ import annotations

from typing import Any

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

__all__ = ["stack_array"]


@intrinsic
def stack_array(typingctx: Any, rows: Any, cols: Any) -> Any:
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
