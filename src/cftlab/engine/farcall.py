"""Calls between compiled entry points through a pointer cell: each entry's machine code is made once.

numba links a compiled callee's LLVM module into every caller and optimises and emits it again there: the stage
that holds every law of the robots was optimised and turned into machine code in each loop that calls it (the
stepping loop, the block loop, the evaluation of f(t, x)), a large part of a cold compile. :func:`far` instead
gives the callers an intrinsic that loads the callee's address from a named cell (a process-wide symbol,
``cftlab.far.<module>.<name>.<signature hash>``, registered with LLVM's symbol table) and calls it with numba's
own calling convention, the way numba calls a function it has not linked (its recursion support). The callee is
compiled, or loaded from the cache, when a caller is typed; a cached caller's entry carries a reload hook
(numba's ``reload_init``) that loads the callee and fills the cell before the caller's machine code is loaded, so
no cell is empty when code that reads it runs. A call costs what a numba call costs; the entry points called this
way are coarse (a stage of a block of robots, a chunk of steps), so LLVM would not inline them anyway.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import sys
from typing import Any

__all__ = ["far"]

_CELLS: dict[str, ctypes.c_void_p] = {}


def _cell(sym: str) -> ctypes.c_void_p:
    """The process's pointer cell named ``sym`` (registered with LLVM on first use; empty until bound)."""
    import llvmlite.binding as ll

    c = _CELLS.get(sym)
    if c is None:
        c = _CELLS[sym] = ctypes.c_void_p(0)
        ll.add_symbol(sym, ctypes.addressof(c))
    return c


def _symbol(module: str, name: str, argtys: tuple[Any, ...]) -> str:
    return f"cftlab.far.{module}.{name}." + hashlib.sha256(repr(argtys).encode()).hexdigest()[:16]


def _bind(module: str, name: str, argtys: tuple[Any, ...]) -> Any:
    """Compile (or load from the cache) ``module.name`` for ``argtys`` and point its cell at its machine code.

    Also the reload hook of a cached caller (pickled with it: a module-level function and strings and numba types).
    """
    disp = vars(sys.modules[module])[name]
    cres = disp.overloads.get(argtys)
    if cres is None:
        disp.compile(argtys)
        cres = disp.overloads[argtys]
    addr = cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)
    if not addr:
        raise RuntimeError(f"cftlab engine: no machine code for {module}.{name}{argtys}")
    _cell(_symbol(module, name, argtys)).value = addr
    return cres


def far(module: str, name: str) -> Any:
    """An intrinsic that calls the compiled function ``name`` of the module ``module`` (in ``sys.modules``; a numba
    dispatcher) through its pointer cell, for the argument types of each call site."""
    from llvmlite import ir
    from numba.core import cgutils, types
    from numba.extending import intrinsic

    @intrinsic
    def call(typingctx: Any, *args: Any) -> Any:
        argtys = tuple(types.unliteral(a) for a in args)
        cres = _bind(module, name, argtys)
        sym = _symbol(module, name, argtys)
        restype = cres.signature.return_type
        hook = functools.partial(_bind, module, name, argtys)

        def codegen(context: Any, builder: Any, sig: Any, llargs: Any) -> Any:
            fnty = context.call_conv.get_function_type(restype, argtys)
            mod = builder.module
            try:
                gv = mod.get_global(sym)
            except KeyError:
                gv = ir.GlobalVariable(mod, ir.IntType(8).as_pointer(), name=sym)
                gv.linkage = "external"
            fn = builder.bitcast(builder.load(gv), fnty.as_pointer())
            tup = sig.args[0]
            vals = [context.cast(builder, v, a, b)
                    for v, a, b in zip(cgutils.unpack_tuple(builder, llargs[0]), tup.types, argtys, strict=True)]
            status, res = context.call_conv.call_function(builder, fn, restype, argtys, vals)
            with cgutils.if_unlikely(builder, status.is_error):
                context.call_conv.return_status_propagate(builder, status)
            context.active_code_library._reload_init.add(hook)
            return res

        return restype(types.StarArgTuple.from_types(args)), codegen

    call.__name__ = call.__qualname__ = f"far_{name}"
    return call
