"""How a law reaches the loop: compiled once by numba, inlined by LLVM where it is called.

numba can inline a function into its caller at its own IR level (``inline="always"``): the callee's IR is copied
into every call site and typed and lowered again there, so the front end's cost grows with the number of sites and
with the size of the flattened function (a kernel with every law of a configuration inlined into it took most of
a cold compile in numba's inliner, type inference and lowering). Here a law is instead an ordinary compiled function
whose LLVM definition, in the copy that numba links into a caller, carries ``alwaysinline``: numba types and lowers
it once per signature, LLVM's inliner (which honours the attribute whatever the size) puts its code into each
caller, and the caller's optimiser then sees one function without calls, as before. numba has no option for this:
a law compiles with the pipeline :class:`LawCompiler`, whose pass :class:`MarkInlinedByLLVM` marks its code
library, and three methods of numba's ``CPUCodeLibrary``, wrapped once at import, treat a marked library apart:
its module for linking carries the attribute (:func:`_linking_module`) and it is not optimised on its own
(:func:`_optimize_functions`, :func:`_optimize_final_module`), since its callers optimise it after inlining.

The trade, measured in docs/design.md ("What a kernel costs to compile"): a shorter cold compile, and a loop
somewhat slower than with every law inlined by numba, for a reason not located. ``CFTLAB_INLINE=numba`` selects
numba's inlining for a long run.
"""

from __future__ import annotations

import ast
import inspect
import os
import sys
import textwrap
from functools import cache
from typing import Any

from numba.core import codegen as _codegen
from numba.core.compiler import CompilerBase, DefaultPassBuilder
from numba.core.compiler_machinery import FunctionPass, register_pass
from numba.core.typed_passes import NopythonTypeInference

__all__ = ["MODE", "LawCompiler", "calls_a_parameter"]

_MARK = "_cftlab_alwaysinline"


def _mode() -> str:
    v = os.environ.get("CFTLAB_INLINE", "llvm").strip().lower() or "llvm"
    if v not in ("llvm", "numba"):
        print(f"cftlab: CFTLAB_INLINE = {v!r}: expected 'llvm' or 'numba'; using 'llvm'", file=sys.stderr)
        v = "llvm"
    return v


#: How laws are inlined into the loop: ``"llvm"`` (the default, this module) or ``"numba"`` (numba's IR inlining,
#: ``CFTLAB_INLINE=numba``: a slower compile, a faster run).
MODE = _mode()
_CPULib = _codegen.CPUCodeLibrary
_numba_linking_module = _CPULib._get_module_for_linking
_numba_optimize_functions = _CPULib._optimize_functions
_numba_optimize_final_module = _CPULib._optimize_final_module


def _linking_module(self: Any) -> Any:
    """numba's module of a library for linking into a caller, with ``alwaysinline`` on a marked library's
    functions (numba makes them ``linkonce_odr`` there, so that an inlined copy leaves no definition behind)."""
    fresh = self._shared_module is None
    mod = _numba_linking_module(self)
    if fresh and getattr(self, _MARK, False):
        for fn in mod.functions:
            if fn.is_declaration or fn.name.startswith(("_ZN7cpython", "cfunc.")):
                continue
            if not any("noinline" in str(a) for a in fn.attributes):
                fn.add_function_attribute("alwaysinline")
    return mod


def _optimize_functions(self: Any, ll_module: Any) -> None:
    """numba's function passes, except on a marked library: its code is optimised once, inlined, in its callers
    (optimising it alone first is work the callers redo)."""
    if not getattr(self, _MARK, False):
        _numba_optimize_functions(self, ll_module)


def _optimize_final_module(self: Any) -> None:
    """numba's module passes, except on a marked library (see :func:`_optimize_functions`)."""
    if not getattr(self, _MARK, False):
        _numba_optimize_final_module(self)


_CPULib._get_module_for_linking = _linking_module
_CPULib._optimize_functions = _optimize_functions
_CPULib._optimize_final_module = _optimize_final_module


@register_pass(mutates_CFG=False, analysis_only=True)
class MarkInlinedByLLVM(FunctionPass):
    """Mark the code library of the function being compiled (created here as numba's lowering would) to be
    inlined by LLVM into its callers and left unoptimised on its own."""

    _name = "cftlab_mark_inlined_by_llvm"

    def __init__(self) -> None:
        FunctionPass.__init__(self)

    def run_pass(self, state: Any) -> bool:
        if state.library is None:
            state.library = state.targetctx.codegen().create_library(state.func_id.func_qualname)
            state.library.enable_object_caching()
        setattr(state.library, _MARK, True)
        return False


class LawCompiler(CompilerBase):   # type: ignore[misc]
    """numba's nopython pipeline with :class:`MarkInlinedByLLVM` after type inference (the pipeline of a law
    compiled with ``inline=True``)."""

    def define_pipelines(self) -> list[Any]:
        pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
        pm.add_pass_after(MarkInlinedByLLVM, NopythonTypeInference)
        pm.finalize()
        return [pm]


@cache
def _called_names(fn: Any) -> frozenset[str]:
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    except (OSError, TypeError, SyntaxError):
        return frozenset({"<unknown>"})
    return frozenset(n.func.id for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name))


def calls_a_parameter(fn: Any) -> bool:
    """Whether ``fn`` calls one of its own parameters (a function passed in), or its source cannot be read."""
    names = _called_names(fn)
    if "<unknown>" in names:
        return True
    return bool(names & set(inspect.signature(fn).parameters))


def code_roots() -> dict[str, Any]:
    """What of this module shapes a kernel's machine code, for its cache key (:func:`cftlab.engine.compose.compose`)."""
    return {"mode": MODE, "pipeline": LawCompiler.define_pipelines, "mark": MarkInlinedByLLVM.run_pass,
            "link": _linking_module, "functions": _optimize_functions, "module": _optimize_final_module}
