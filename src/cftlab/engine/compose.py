"""Composing a configuration's compiled functions from real code: copies with bound globals, one cache per key.

A module of the engine (:mod:`cftlab.engine.loop`, :mod:`cftlab.engine.terms`) is ordinary Python whose
functions name the configuration's sizes, flags and part laws as module globals. :func:`compose` makes one copy
of every marked function (:func:`entry`, :func:`inline`, :func:`stage`) whose globals are those of the module
updated with the configuration's ``namespace``, and compiles the copies with numba. numba treats a global as a
compile-time constant: a branch on a flag that is off is pruned before anything in it is typed, a size is a
literal. No source text is generated, formatted or executed; under ``NUMBA_DISABLE_JIT=1`` the copies are the
plain Python functions, with the module's file and lines, so a breakpoint in a law or in the loop stops there.

Calls between compiled functions
    An entry point or stage called from another compiled copy is called through a pointer
    (:func:`cftlab.engine.farcall.far`), not linked into the caller: its machine code is made once, where numba
    would optimise and emit it again inside every caller (the stage of the robots' laws in each loop). Laws are
    compiled once each and inlined by LLVM (:mod:`cftlab.engine.inlining`); the small helpers marked
    :func:`inline` are inlined by numba.

The cache
    The key is :func:`cftlab.engine.codegen.code_digest` of every copy (their code and, transitively, every law,
    helper and constant they reach, user modules included). numba's cache entries of a configuration live in
    their own directory ``<cache>/<hint>_<key>/`` (a cache locator that numba consults first), written and
    checked with the HMAC tag of :mod:`cftlab.engine.codegen`; the index is stamped with the key.
"""

from __future__ import annotations

import os
import sys
import tempfile
import types as pytypes
from collections.abc import Callable
from functools import cache
from types import ModuleType
from typing import Any

__all__ = ["compose", "entry", "inline", "sequence", "stage", "unbound"]

_MARK = "__cftlab_jit__"
_FAR = "_far_"   # prefix of an entry point's copy that compiled code calls (without a Python wrapper)
_OPTIONS = {"nogil": True, "error_model": "numpy", "no_cfunc_wrapper": True}


def entry(nrt: bool = True) -> Callable[[Any], Any]:
    """Mark an entry point: compiled on its own and cached (``nrt=False``: without numba's reference counting,
    so it may not allocate)."""
    def mark(fn: Any) -> Any:
        setattr(fn, _MARK, {**_OPTIONS, "cache": True, "_nrt": nrt})
        return fn
    return mark


def inline(fn: Any) -> Any:
    """Mark a helper that numba inlines where it is called (its code becomes the caller's)."""
    setattr(fn, _MARK, {**_OPTIONS, "inline": "always"})
    return fn


def stage(fn: Any) -> Any:
    """Mark the robots' laws of one stage: compiled once per configuration (cached, without reference counting)
    and called by every loop, so that no loop compiles the laws again; called only from compiled code (no Python
    wrapper)."""
    setattr(fn, _MARK, {**_OPTIONS, "cache": True, "_nrt": False, "no_cpython_wrapper": True})
    return fn


def unbound(*args: Any) -> Any:
    """The placeholder of a law a module names but a configuration did not bind (never reached when compiled:
    its branch is pruned)."""
    raise RuntimeError("cftlab engine: a law of this configuration is not bound (cftlab.engine.compose)")


def sequence(laws: list[Any] | tuple[Any, ...]) -> Any:
    """One law ``f(P, t, G)`` that calls ``laws[j](P[j], t, G)`` for j = 0, 1, ... (the leaders of the clusters,
    one law per kind with a tuple of parameters): a chain of inlined closures, since a compiled loop cannot index
    a tuple of functions."""
    import numba as nb

    def none(P: Any, t: float, G: Any) -> None:
        pass

    f = nb.njit(inline="always", **_OPTIONS)(none)
    for j, law in enumerate(laws):
        f = _then(f, law, j)
    return f


def _then(prev: Any, law: Any, j: int) -> Any:
    import numba as nb

    def step(P: Any, t: float, G: Any) -> None:
        prev(P, t, G)
        law(P[j], t, G)
    return nb.njit(inline="always", **_OPTIONS)(step)


def marked(module: ModuleType) -> dict[str, Any]:
    """The module's functions marked for compiling, by name."""
    return {k: v for k, v in vars(module).items() if isinstance(v, pytypes.FunctionType) and hasattr(v, _MARK)}


def _copies(funcs: dict[str, Any], g: dict[str, Any]) -> dict[str, Any]:
    """A copy of every function in ``funcs`` whose globals are ``g`` (same code, name, defaults and closure)."""
    out = {}
    for name, fn in funcs.items():
        c = pytypes.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__)
        c.__qualname__, c.__doc__, c.__kwdefaults__ = fn.__qualname__, fn.__doc__, fn.__kwdefaults__
        out[name] = c
    return out


@cache
def _install_locator() -> type:
    """A numba cache locator, consulted first, for the composed copies: their entries go to the directory of
    their configuration's key, stamped with the key (numba's own locators key by the source file alone, which
    every configuration shares)."""
    from numba.core.caching import CacheImpl, _CacheLocator

    class ConfigLocator(_CacheLocator):   # type: ignore[misc]
        def __init__(self, path: str, stamp: str) -> None:
            self._path, self._stamp = path, stamp
            self._py_file = path   # numba's warning for an entry it cannot cache names it

        def ensure_cache_path(self) -> None:
            os.makedirs(self._path, exist_ok=True)
            tempfile.TemporaryFile(dir=self._path).close()

        def get_cache_path(self) -> str:
            return self._path

        def get_source_stamp(self) -> str:
            return self._stamp

        def get_disambiguator(self) -> str:
            return ""

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            where = getattr(py_func, "__cftlab_cache__", None)
            return None if where is None else cls(*where)

    CacheImpl._locator_classes.insert(0, ConfigLocator)
    return ConfigLocator


def compose(template: ModuleType, namespace: dict[str, Any], hint: str, label: str | None = None) -> ModuleType:
    """The compiled functions of ``template`` for the configuration ``namespace`` (cached per process and on disk).

    Parameters
    ----------
    template : module
        A module of real code whose marked functions (:func:`entry`, :func:`inline`, :func:`stage`) read the
        configuration from their globals.
    namespace : dict
        The configuration: sizes, flags and tables (numbers, tuples, arrays) and the laws, by the names the
        module uses. Every name must already be defined in the module (its placeholder).
    hint : str
        Prefix of the cache directory's name (``loop_d2``).
    label : str, optional
        The configuration in words, for the compile notice.

    Returns
    -------
    module
        A module holding the compiled copies (numba dispatchers; plain functions under ``NUMBA_DISABLE_JIT``).
    """
    import numba as nb

    from . import codegen, farcall, inlining

    unknown = sorted(set(namespace) - set(vars(template)))
    if unknown:
        raise KeyError(f"{template.__name__} has no global {unknown[0]!r} to bind")
    funcs = marked(template)
    g0: dict[str, Any] = {**vars(template), **namespace}
    copies = _copies(funcs, g0)
    g0.update(copies)
    # the far calls and the LLVM inlining shape the machine code too: their code enters the key
    key = codegen.code_digest({**copies, **{k: namespace[k] for k in sorted(namespace)}, "<far>": farcall.far,
                               "<compose>": compose,
                               **{f"<inline {k}>": v for k, v in inlining.code_roots().items()}})[:20]
    full = f"{codegen._MODULE_PREFIX}{hint}_{key}"
    if full in codegen._LOADED:
        return codegen._LOADED[full]
    mon = codegen._monitor()
    d = codegen._usable_dir() / f"{hint}_{key}"
    module = ModuleType(full)
    g = module.__dict__
    g.update({k: v for k, v in g0.items() if k not in ("__name__", "__spec__", "__loader__")})
    g["__name__"] = full
    g["__file__"] = template.__file__
    g["__cache_dir__"] = str(d)   # where numba's entries of this configuration live
    mon.labels[full] = (label or hint, str(d))
    jit = not nb.config.DISABLE_JIT
    gj = g
    if jit:
        _install_locator()
        gj = dict(g)   # what the compiled copies see: an entry point called from compiled code is a far call
        for name, fn in funcs.items():
            opts = getattr(fn, _MARK)
            if opts.get("cache"):
                gj[name] = farcall.far(full, name if opts.get("no_cpython_wrapper") else _FAR + name)
    for name, c in _copies(funcs, gj).items():
        c.__module__ = full
        opts = getattr(funcs[name], _MARK)
        if opts.get("cache"):
            c.__cftlab_cache__ = (str(d), key)   # type: ignore[attr-defined]
        g[name] = nb.njit(**opts)(c) if jit else c
        if gj is g:
            continue
        if not opts.get("cache"):
            gj[name] = g[name]
        elif not opts.get("no_cpython_wrapper"):
            # the entry point as compiled code calls it: its own copy (own cache index, by its qualified name)
            # without the Python wrapper, whose unboxing of every NamedTuple field is most of a driver's LLVM
            # code; compiled only if compiled code calls it, as the Python one only if Python does
            f = _copies({name: funcs[name]}, gj)[name]
            f.__module__, f.__qualname__ = full, _FAR + name
            f.__cftlab_cache__ = (str(d), key)   # type: ignore[attr-defined]
            g[_FAR + name] = nb.njit(**{**opts, "no_cpython_wrapper": True})(f)
    sys.modules[full] = module
    if jit:
        codegen._sign_dispatchers(module)
    codegen._LOADED[full] = module
    return module
