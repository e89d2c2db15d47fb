"""Bit casts between float64 and int64 in compiled code (numba has none for scalars): the branch-free exp and
log of :mod:`cftlab.model.powers` take a float's exponent and mantissa apart with them. With
``NUMBA_DISABLE_JIT=1`` they are numpy views of the same bits."""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

__all__ = ["as_f64", "as_i64"]


@intrinsic
def _as_i64(typingctx: Any, x: Any) -> Any:
    """The bits of a float64 as an int64."""
    if x != types.float64:
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _as_f64(typingctx: Any, x: Any) -> Any:
    """The float64 whose bits are the int64 ``x``."""
    if x != types.int64:
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


def _py_as_i64(x: float) -> int:
    return int(np.float64(x).view(np.int64))


def _py_as_f64(x: int) -> float:
    return float(np.int64(x).view(np.float64))


as_i64: Any = _py_as_i64 if numba.config.DISABLE_JIT else _as_i64
as_f64: Any = _py_as_f64 if numba.config.DISABLE_JIT else _as_f64
