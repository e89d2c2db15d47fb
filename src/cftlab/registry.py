"""Registries of the part kinds a scenario can name: controllers, robots and leaders.

The extension contract (docs/howto/extending.md, "Writing your own part"): a new part is one Python file with a pydantic
``Config``, a NamedTuple of parameters and ``@cftlab.law`` functions; ``register_controller``,
``register_robot`` or ``register_leader`` makes its kind available to scenario files, ``cftlab run`` and
``cftlab.simulate``, and the engine compiles it into the kernel like the packaged parts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["CONTROLLERS", "LEADERS", "ROBOTS", "ControllerSpec", "check_law", "register_controller",
           "register_leader", "register_robot", "version"]


@dataclass(frozen=True)
class ControllerSpec:
    """A controller kind: ``build(table, sub, n_robots, dof) -> part``; ``table`` is the controller table,
    ``sub`` the validated sub-table ``controller.<table>`` (None for kinds without one)."""

    kind: str
    build: Callable[..., Any]
    table: str | None = None
    config: type | None = None
    doc: str = ""
    module: str = "cftlab"


CONTROLLERS: dict[str, ControllerSpec] = {}
ROBOTS: dict[str, type] = {}
LEADERS: dict[str, type] = {}
_VERSION = [0]


def _refuse_builtin(what: str, kind: str, existing_module: str | None, module: str) -> None:
    """A kind registered by a packaged module cannot be replaced by another module (a plugin registering
    ``hfna`` would silently change what every scenario naming ``hfna`` runs)."""
    if existing_module is not None and existing_module.startswith("cftlab") and existing_module != module:
        from .errors import ConfigError

        raise ConfigError(f"{what} kind = {kind!r}: already registered by {existing_module}; a plugin "
                          f"({module}) cannot replace a packaged kind (choose another name)")


def version() -> int:
    """Changes whenever a kind is registered (the scenario schema is rebuilt then)."""
    return _VERSION[0]


def register_controller(kind: str, cls: type, *, table: str | None = None,
                        build: Callable[..., Any] | None = None, doc: str = "") -> None:
    """Make ``controller.kind = kind`` available.

    Parameters
    ----------
    kind : str
        The name scenario files use.
    cls : type
        A :class:`cftlab.engine.part.Part` with ``Config``, ``laws = {"control": law}``, ``blocks`` and
        ``params()``; built as ``cls(cfg, n_robots=N, dof=d)`` unless ``build`` is given. Its laws are checked
        first (:func:`check_law`): a wrong signature, an undefined name or a plain helper function is a one-line
        :class:`~cftlab.errors.ConfigError` naming the law, its file and line.
    table : str, optional
        The sub-table ``controller.<table>`` holding its configuration (default: the kind, with ``-`` as ``_``).
    """
    tab = table or kind.replace("-", "_")
    old = CONTROLLERS.get(kind)
    _refuse_builtin("controller", kind, old.module if old else None, cls.__module__)
    for name, fn in getattr(cls, "laws", {}).items():
        check_law("controller", kind, name, fn)

    def default_build(common: Any, sub: Any, n_robots: int, dof: int) -> Any:
        return cls(sub, n_robots=n_robots, dof=dof)

    CONTROLLERS[kind] = ControllerSpec(kind, build or default_build, tab, getattr(cls, "Config", None), doc,
                                       cls.__module__)
    _VERSION[0] += 1


def register_robot(cls: type) -> None:
    """Make ``robots.model = cls.kind`` available (``cls.from_config(cfg, n_robots, g)`` builds it).

    The laws are checked first (:func:`check_law`): a wrong signature, an undefined name or a plain helper
    function is a one-line :class:`~cftlab.errors.ConfigError` naming the law, its file and line."""
    nf = int(getattr(cls, "n_features", 0))
    for name, fn in getattr(cls, "laws", {}).items():
        check_law("robot", cls.kind, name, fn, extra=1 if nf and name in ("mass", "coriolis", "bias", "gravity")
                  else 0)
    old = ROBOTS.get(cls.kind)
    _refuse_builtin("robot", cls.kind, old.__module__ if old else None, cls.__module__)
    ROBOTS[cls.kind] = cls
    _VERSION[0] += 1


def register_leader(cls: type) -> None:
    """Make ``[[leaders]] kind = cls.kind`` available (see :class:`cftlab.model.leaders.LeaderKind`); its law
    is checked first (:func:`check_law`)."""
    old = LEADERS.get(cls.kind)
    _refuse_builtin("leader", cls.kind, old.__module__ if old else None, cls.__module__)
    check_law("leader", cls.kind, "law", cls.law)
    LEADERS[cls.kind] = cls
    _VERSION[0] += 1


def _register_packaged() -> None:
    """Every module of the packaged layers registers its own kinds through a ``register(registry)`` function, so
    that a new packaged controller, robot or leader is one new file (found here by name)."""
    import importlib
    import pkgutil
    import sys

    from .model import leaders, local, robots

    me = sys.modules[__name__]
    for pkg in (local, robots):
        for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name):
            mod = importlib.import_module(f"{pkg.__name__}.{info.name}")
            if hasattr(mod, "register"):
                mod.register(me)
    leaders.register(me)



# ----------------------------------------------------------------------------- checks at registration
#: the parameters of each law a part may give, by part and law name (a robot law with features takes ``f`` last)
LAW_SIGNATURES: dict[str, dict[str, tuple[str, ...]]] = {
    "controller": {"control": ("P", "i", "t", "y", "est", "nom", "own", "out"),
                   "project": ("P", "i", "x", "o"), "lanes": ("P", "E", "ED", "OUT", "n")},
    "robot": {"mass": ("P", "i", "q", "M"), "coriolis": ("P", "i", "q", "qd", "C"), "bias": ("P", "i", "q", "qd", "h"),
              "gravity": ("P", "i", "q", "G"), "solve": ("P", "i", "M", "b", "x"), "features": ("Q", "lo", "n", "F")},
    "leader": {"law": ("P", "t", "G")},
}


def _where(fn: Any) -> tuple[Any, str]:
    py = getattr(fn, "py_func", fn)
    code = getattr(py, "__code__", None)
    return py, (f"{code.co_filename}:{code.co_firstlineno}" if code is not None else "?")


def check_law(part: str, kind: str, name: str, fn: Any, extra: int = 0) -> None:
    """Refuse a law at registration, in one line naming the law, its file and line: not a ``@cft.law``, the
    wrong number of parameters, or a global name that is undefined or a plain Python function (numba cannot call
    it from compiled code: it must be a ``@cft.law`` too). With ``NUMBA_DISABLE_JIT=1`` every law is a plain
    function, so only the signatures and the undefined names are checked."""
    import builtins
    import dis
    import inspect
    import types

    import numba

    from .errors import ConfigError

    jit_off = bool(numba.config.DISABLE_JIT)   # NUMBA_DISABLE_JIT=1 (docs/debugging.md): laws are plain functions
    py, where = _where(fn)
    label = f"{part} {kind!r}: law {name} = {getattr(py, '__qualname__', py)!r} ({where})"
    if not jit_off and not hasattr(fn, "py_func"):
        raise ConfigError(f"{label} is a plain Python function; decorate it with @cft.law")
    want = LAW_SIGNATURES.get(part, {}).get(name)
    if want is not None:
        got = list(inspect.signature(py).parameters)
        if len(got) != len(want) + extra:
            sig = ", ".join(want) + (", f" if extra else "")
            raise ConfigError(f"{label} takes {len(got)} parameters ({', '.join(got)}); expected {len(want) + extra}: "
                              f"{name}({sig})")
    seen: set[int] = set()

    def visit(f: Any, label: str) -> None:
        pyf, _ = _where(f)
        code = getattr(pyf, "__code__", None)
        if code is None or id(code) in seen:
            return
        seen.add(id(code))
        glob = getattr(pyf, "__globals__", {})
        codes = [code, *(c for c in code.co_consts if isinstance(c, types.CodeType))]
        for co in codes:
            for ins in dis.get_instructions(co):
                if ins.opname != "LOAD_GLOBAL":
                    continue
                g = ins.argval
                line = ins.positions.lineno if ins.positions is not None else co.co_firstlineno
                at = f"{co.co_filename}:{line}"
                if g not in glob and not hasattr(builtins, g):
                    raise ConfigError(f"{label}: name {g!r} is not defined ({at})")
                val = glob.get(g)
                if isinstance(val, types.FunctionType) and jit_off:
                    visit(val, label)
                elif isinstance(val, types.FunctionType):
                    raise ConfigError(f"{label}: calls {g}, a plain Python function ({at}); numba cannot call it from "
                                      f"compiled code: decorate {g} with @cft.law")
                if hasattr(val, "py_func"):
                    visit(val, label)

    visit(fn, label)


_register_packaged()
