"""The kernel cache: a precise key, verified entries, a visible compile (used by :mod:`cftlab.engine.compose`).

The key
    :func:`code_digest` hashes the versions of Python, numba and llvmlite and the code of every function a
    composed module can reach: its functions, the laws and constants bound in its namespace and, transitively,
    every function, intrinsic and constant their code refers to (user modules included). A function's code is
    its bytecode, constants and names, not its file: an edit to a docstring, a comment or an unrelated function
    recompiles nothing, an edit to a helper a law calls recompiles every kernel that calls it.

The entries are data, never code
    The cache holds no source: the composed functions are copies of real code in the package. numba's cache
    entries (``.nbi`` index, ``.nbc`` machine code) are pickles: cftlab writes them with an HMAC-SHA256 tag keyed
    by a secret that lives outside the cache (``CFTLAB_CACHE_SECRET``, or ``~/.config/cftlab/cache-secret``,
    created with mode 0600), and checks the tag before unpickling; an entry that fails (tampered, truncated,
    unreadable, or written under another secret) is compiled again, with one warning line. Processes that share
    a cache (Dask workers) share the secret through that variable or that file.

The directory
    ``CFTLAB_CACHE_DIR`` overrides it (default ``~/.cache/cftlab/kernels``); each configuration's entries are in
    a subdirectory named by its key. A directory that cannot be created or written (read-only, under a file) is
    replaced for the process by a fresh temporary one, with a warning.

The compile
    The first compile of a kernel in a process prints ``compiling the kernel for <configuration> (once; cached in
    <dir>)`` and then each entry point's time, on stdout whether or not it is a terminal
    (``CFTLAB_COMPILE_NOTICE=0`` silences it; the test suite does, so that no test's output depends on which
    test compiled a kernel first); :func:`compile_seconds` is the (wall) time spent so far, which the
    simulation reports apart from its own.
"""

from __future__ import annotations

import hashlib
import hmac
import inspect
import io
import os
import pickle
import sys
import tempfile
import threading
import time
import types as pytypes
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = ["cache_dir", "code_digest", "compile_seconds"]

_LOADED: dict[str, ModuleType] = {}
_WARNED: set[str] = set()
_MODULE_PREFIX = "cftlab_kernel_"
_SECRET_ENV = "CFTLAB_CACHE_SECRET"


def _warn(text: str) -> None:
    """One warning line on stderr (once per text and process)."""
    if text not in _WARNED:
        _WARNED.add(text)
        print(f"cftlab: warning: {text}", file=sys.stderr, flush=True)


def cache_dir() -> Path:
    """Directory of the kernels' numba cache (as configured; see :func:`_usable_dir`)."""
    root = os.environ.get("CFTLAB_CACHE_DIR")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "cftlab" / "kernels"


_FALLBACK: dict[str, Path] = {}


def _usable_dir() -> Path:
    """:func:`cache_dir` if it can be created and written, else a temporary directory for this process."""
    d = cache_dir()
    try:
        d.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=d, prefix=".probe-")
        os.close(fd)
        os.unlink(probe)
        return d
    except OSError as exc:
        if str(d) not in _FALLBACK:
            _FALLBACK[str(d)] = Path(tempfile.mkdtemp(prefix="cftlab-kernels-"))
            reason = exc.strerror or type(exc).__name__
            _warn(f"kernel cache directory {d} is not usable ({reason}); compiling into {_FALLBACK[str(d)]} for "
                  f"this process (set CFTLAB_CACHE_DIR to a writable directory)")
        return _FALLBACK[str(d)]


# ---------------------------------------------------------------------------------------------------- the key
_MEANINGFUL_FLAGS = inspect.CO_VARARGS | inspect.CO_VARKEYWORDS | inspect.CO_GENERATOR | inspect.CO_COROUTINE | \
    inspect.CO_ASYNC_GENERATOR | inspect.CO_ITERABLE_COROUTINE


def _code_bytes(code: pytypes.CodeType, doc: str | None, out: list[bytes], refs: list[tuple[str, ...]]) -> None:
    """What of a code object changes compiled code: bytecode, names, constants (not the docstring, not lines)."""
    out.append(code.co_code)
    # of the flags only those that change what the code means (varargs, generators): CPython may rewrite the others
    # of a live code object (seen under cProfile: co_flags 0x1000003 became 0x2), which would move the key
    out.append(repr((code.co_names, code.co_varnames, code.co_freevars, code.co_argcount,
                     code.co_kwonlyargcount, code.co_flags & _MEANINGFUL_FLAGS)).encode())
    refs.append(code.co_names)
    for i, c in enumerate(code.co_consts):
        if isinstance(c, pytypes.CodeType):
            _code_bytes(c, None, out, refs)
        elif not (i == 0 and doc is not None and c == doc):
            out.append(repr(c).encode())


# libraries whose code the version string already covers: not followed into
_LIBRARIES = ("numba", "numpy", "llvmlite", "scipy", "math", "cmath", "builtins", "typing", "functools", "pydantic",
              "collections", "operator")


def _library(mod: str) -> bool:
    return mod.split(".", 1)[0] in _LIBRARIES


def code_digest(roots: dict[str, Any]) -> str:
    """SHA-256 of the code reachable from ``roots`` (name -> law, intrinsic or constant), transitively.

    Follows a function's globals by the names its code uses (a module's attributes by the same names, for
    ``module.function``), closure cells, defaults, numba dispatchers (``py_func``, and their options) and
    intrinsics (``_defn``).
    Constants (numbers, strings, tuples, arrays) enter by value; classes by their qualified name.
    """
    import llvmlite
    import numba

    h = hashlib.sha256(f"py{sys.version_info[:3]} numba {numba.__version__} llvmlite {llvmlite.__version__}".encode())
    seen: set[int] = set()
    stack: list[tuple[str, Any]] = sorted(roots.items(), key=lambda kv: kv[0])[::-1]
    while stack:
        name, v = stack.pop()
        fn = getattr(v, "py_func", None) or getattr(v, "_defn", None) or v
        if isinstance(fn, pytypes.FunctionType) and not _library(fn.__module__ or ""):
            if id(fn) in seen:
                continue
            seen.add(id(fn))
            # a dispatcher's options (inlining, reference counting, error model) change its machine code too
            opts = sorted((k, repr(o)) for k, o in getattr(v, "targetoptions", {}).items())
            out: list[bytes] = [f"{name}={fn.__module__}.{fn.__qualname__} {opts}".encode()]
            refs: list[tuple[str, ...]] = []
            _code_bytes(fn.__code__, fn.__doc__, out, refs)
            h.update(b"\0".join(out))
            g = fn.__globals__
            names = {n for r in refs for n in r}
            nxt: list[tuple[str, Any]] = []
            for n in sorted(names):
                if n in g:
                    gv = g[n]
                    if isinstance(gv, ModuleType) and not _library(gv.__name__):
                        nxt.extend((f"{n}.{a}", getattr(gv, a)) for a in sorted(names) if hasattr(gv, a))
                    else:
                        nxt.append((n, gv))
            for i, cell in enumerate(fn.__closure__ or ()):
                try:
                    nxt.append((f"<cell {i}>", cell.cell_contents))
                except ValueError:   # an empty cell
                    pass
            nxt.extend((f"<default {i}>", d) for i, d in enumerate(fn.__defaults__ or ()))
            stack.extend(nxt[::-1])
        elif isinstance(v, ModuleType | type | pytypes.FunctionType | pytypes.BuiltinFunctionType):
            h.update(f"{name}:{getattr(v, '__module__', '')}.{getattr(v, '__qualname__', v.__name__)}".encode())
        elif isinstance(v, int | float | complex | str | bytes | bool | tuple | frozenset) or v is None:
            h.update(f"{name}:{v!r}".encode())
        elif hasattr(v, "tobytes") and hasattr(v, "dtype"):
            h.update(f"{name}:{v.dtype}{getattr(v, 'shape', ())}".encode() + v.tobytes())
        else:   # another object (a typing template, a numba type): its type names it
            h.update(f"{name}:{type(v).__module__}.{type(v).__qualname__}".encode())
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------------- signed entries
_SECRET: bytes | None = None
_SECRET_LOCK = threading.Lock()


def _secret() -> bytes:
    """The key of the cache entries' tags: ``CFTLAB_CACHE_SECRET``, else a private file outside the cache."""
    global _SECRET
    with _SECRET_LOCK:
        if _SECRET is not None:
            return _SECRET
        env = os.environ.get(_SECRET_ENV)
        if env:
            _SECRET = env.encode()
            return _SECRET
        base = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config")
        path = base / "cftlab" / "cache-secret"
        try:
            if not path.exists():
                path.parent.mkdir(parents=True, exist_ok=True)
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
                with os.fdopen(fd, "w") as fh:
                    fh.write(os.urandom(32).hex())
            _SECRET = path.read_bytes().strip()
            if len(_SECRET) < 16:
                raise OSError("too short")
        except (OSError, ValueError) as exc:
            _SECRET = os.urandom(32)
            _warn(f"no usable cache secret ({path}: {getattr(exc, 'strerror', None) or exc}; set {_SECRET_ENV}): "
                  f"kernels compiled by other processes are not trusted and compile again")
        return _SECRET


def _tag(name: str, body: bytes) -> bytes:
    return hmac.new(_secret(), name.encode() + b"\0" + body, hashlib.sha256).digest()


@cache
def _signed_class() -> type:
    """numba's cache file with tagged entries (made on first use: importing numba's caching is not free)."""
    from numba.core.caching import IndexDataCacheFile

    class SignedCacheFile(IndexDataCacheFile):   # type: ignore[misc]
        """An index and data files whose bytes carry an HMAC tag, checked before anything is unpickled."""

        def _read(self, path: str) -> bytes | None:
            try:
                with open(path, "rb") as fh:
                    raw = fh.read()
            except FileNotFoundError:
                return None
            except OSError as exc:
                _warn(f"kernel cache entry {path} is unreadable ({exc.strerror}); compiling again")
                return None
            body = raw[32:]
            if len(raw) < 32 or not hmac.compare_digest(raw[:32], _tag(os.path.basename(path), body)):
                _warn(f"kernel cache entry {path} failed its check (tampered, truncated or written under another "
                      f"secret); compiling again")
                return None
            return body

        def _write(self, path: str, body: bytes) -> None:
            with self._open_for_write(path) as fh:
                fh.write(_tag(os.path.basename(path), body) + body)

        def _load_index(self) -> dict[Any, Any]:
            body = self._read(self._index_path)
            if body is None:
                return {}
            f = io.BytesIO(body)
            if pickle.load(f) != self._version:
                return {}
            stamp, overloads = pickle.loads(f.read())
            return overloads if stamp == self._source_stamp else {}

        def _save_index(self, overloads: dict[Any, Any]) -> None:
            body = pickle.dumps(self._version, protocol=-1) + self._dump((self._source_stamp, overloads))
            self._write(self._index_path, body)

        def _load_data(self, name: str) -> Any:
            body = self._read(self._data_path(name))
            if body is None:
                raise OSError(f"kernel cache entry {name} is missing or failed its check")
            return pickle.loads(body)

        def _save_data(self, name: str, data: Any) -> None:
            self._write(self._data_path(name), self._dump(data))

    return SignedCacheFile


def _sign_dispatchers(module: ModuleType) -> None:
    """Give every cached dispatcher of ``module`` the tagged cache file (before any of them loads or compiles)."""
    import numba.core.registry

    cls = _signed_class()
    for v in vars(module).values():
        cache_obj = getattr(v, "_cache", None)
        cf = getattr(cache_obj, "_cache_file", None)
        # only the kernel's own functions: a law compiled on its own (``@law(inline=False)``) caches beside its
        # module, as trusted as that module's code
        own = getattr(getattr(v, "py_func", None), "__module__", None) == module.__name__
        if own and isinstance(v, numba.core.registry.CPUDispatcher) and cf is not None and not isinstance(cf, cls):
            base = cf._index_name[:-len(".nbi")]
            cache_obj._cache_file = cls(cf._cache_path, base, cf._source_stamp)


# ---------------------------------------------------------------------------------------------------- the compile
class _CompileMonitor:
    """numba compile events of the kernel modules: the notice on stdout and the time spent."""

    def __init__(self) -> None:
        self.total = 0.0
        self.labels: dict[str, tuple[str, str]] = {}
        self.announced: set[str] = set()
        self.depth = threading.local()
        self.lock = threading.Lock()
        self.quiet = os.environ.get("CFTLAB_COMPILE_NOTICE", "1") == "0"

    def listener(self) -> Any:
        from numba.core import event

        mon = self

        class Listener(event.Listener):   # type: ignore[misc]
            def on_start(self, ev: Any) -> None:
                mon.start(ev.data["dispatcher"])

            def on_end(self, ev: Any) -> None:
                mon.end(ev.data["dispatcher"])

        return Listener()

    def _module(self, disp: Any) -> str | None:
        mod = getattr(getattr(disp, "py_func", None), "__module__", "") or ""
        return mod if mod.startswith(_MODULE_PREFIX) else None

    def start(self, disp: Any) -> None:
        stack = getattr(self.depth, "stack", None)
        if stack is None:
            stack = self.depth.stack = []
        mod = self._module(disp)
        if not stack and mod is not None:
            with self.lock:
                if mod not in self.announced:
                    self.announced.add(mod)
                    label, where = self.labels.get(mod, (mod, ""))
                    self._print(f"compiling the kernel for {label} (once; cached in {where})")
        stack.append((mod, time.perf_counter()))

    def end(self, disp: Any) -> None:
        stack = self.depth.stack
        mod, t0 = stack.pop()
        if not stack and mod is not None:
            dt = time.perf_counter() - t0
            with self.lock:
                self.total += dt
            self._print(f"  compiled {disp.py_func.__name__} in {dt:.1f} s")

    def _print(self, text: str) -> None:
        if not self.quiet:
            print(text, file=sys.stdout, flush=True)


_MONITOR: _CompileMonitor | None = None


def _monitor() -> _CompileMonitor:
    global _MONITOR
    if _MONITOR is None:
        from numba.core import event

        _MONITOR = _CompileMonitor()
        event.register("numba:compile", _MONITOR.listener())
    return _MONITOR


def compile_seconds() -> float:
    """Seconds this process has spent compiling kernels so far (their entry points, as numba timed them)."""
    return 0.0 if _MONITOR is None else _MONITOR.total
