"""Registries of the part kinds a scenario can name: controllers, robots and leaders.

The extension contract (README.md, "Writing your own part"): a new part is one Python file with a pydantic
``Config``, a NamedTuple of parameters and ``@cftlab.law`` functions; ``register_controller``,
``register_robot`` or ``register_leader`` makes its kind available to scenario files, ``cftlab run`` and
``cftlab.simulate``, and the engine compiles it into the kernel like the packaged parts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["CONTROLLERS", "LEADERS", "ROBOTS", "ControllerSpec", "register_controller", "register_leader",
           "register_robot", "version"]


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
        ``params()``; built as ``cls(cfg, n_robots=N, dof=d)`` unless ``build`` is given.
    table : str, optional
        The sub-table ``controller.<table>`` holding its configuration (default: the kind, with ``-`` as ``_``).
    """
    tab = table or kind.replace("-", "_")
    old = CONTROLLERS.get(kind)
    _refuse_builtin("controller", kind, old.module if old else None, cls.__module__)

    def default_build(common: Any, sub: Any, n_robots: int, dof: int) -> Any:
        return cls(sub, n_robots=n_robots, dof=dof)

    CONTROLLERS[kind] = ControllerSpec(kind, build or default_build, tab, getattr(cls, "Config", None), doc,
                                       cls.__module__)
    _VERSION[0] += 1


def register_robot(cls: type) -> None:
    """Make ``robots.model = cls.kind`` available (``cls.from_config(cfg, n_robots, g)`` builds it)."""
    old = ROBOTS.get(cls.kind)
    _refuse_builtin("robot", cls.kind, old.__module__ if old else None, cls.__module__)
    ROBOTS[cls.kind] = cls
    _VERSION[0] += 1


def register_leader(cls: type) -> None:
    """Make ``[[leaders]] kind = cls.kind`` available (see :class:`cftlab.model.leaders.LeaderKind`)."""
    old = LEADERS.get(cls.kind)
    _refuse_builtin("leader", cls.kind, old.__module__ if old else None, cls.__module__)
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


_register_packaged()
