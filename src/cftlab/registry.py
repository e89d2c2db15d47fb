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

    def default_build(common: Any, sub: Any, n_robots: int, dof: int) -> Any:
        return cls(sub, n_robots=n_robots, dof=dof)

    CONTROLLERS[kind] = ControllerSpec(kind, build or default_build, tab, getattr(cls, "Config", None), doc,
                                       cls.__module__)
    _VERSION[0] += 1


def register_robot(cls: type) -> None:
    """Make ``robots.model = cls.kind`` available (``cls.from_config(cfg, n_robots, g)`` builds it)."""
    ROBOTS[cls.kind] = cls
    _VERSION[0] += 1


def register_leader(cls: type) -> None:
    """Make ``[[leaders]] kind = cls.kind`` available (see :class:`cftlab.model.leaders.LeaderKind`)."""
    LEADERS[cls.kind] = cls
    _VERSION[0] += 1


def _register_packaged() -> None:
    from .model import leaders as ld
    from .model.local.hfna import HFNAController
    from .model.local.ntsm import NTSMController
    from .model.local.pd import PDController
    from .model.robots.three_link import ThreeLinkArm
    from .model.robots.two_link import TwoLinkArm

    def hfna(compensation: bool, sign: str | None) -> Callable[..., Any]:
        def build(common: Any, sub: Any, n_robots: int, dof: int) -> Any:
            return HFNAController(common.hfna_config(), n_robots=n_robots, dof=dof, compensation=compensation,
                                  sign=sign)
        return build

    def ntsm(common: Any, sub: Any, n_robots: int, dof: int) -> Any:
        return NTSMController(sub, n_robots=n_robots, dof=dof, beta=common.beta, sign=common.sign,
                              boundary_layer=common.boundary_layer)

    for kind, b, doc in (("hfna", hfna(True, None), "the paper's HFNA local layer, eq. (6)"),
                         ("ft-no-compensation", hfna(False, None), "HFNA without the neural/adaptive part"),
                         ("smc-sign", hfna(True, "sign"), "HFNA with the exact sign")):
        CONTROLLERS[kind] = ControllerSpec(kind, b, None, None, doc)
    register_controller("pd-consensus", PDController, table="pd", doc="linear distributed PD")
    register_controller("ntsm", NTSMController, table="ntsm", build=ntsm, doc="Feng, Yu & Man (2002) NTSM")
    register_robot(TwoLinkArm)
    register_robot(ThreeLinkArm)
    for cls in (ld.CircleLeader, ld.SinusoidLeader, ld.PolynomialLeader, ld.PythonLeader):
        register_leader(cls)


_register_packaged()
