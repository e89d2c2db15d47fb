"""cftlab: simulate and verify cluster formation tracking of networked robot manipulators.

The first implemented system is the hierarchical fixed-time neural adaptive (HFNA) controller of
Liu et al., Sci. Rep. 14, 25460 (2024). Heavy submodules are imported lazily so that the command
line starts fast::

    import cftlab as cft
    sc = cft.load_scenario("paper")
    res = cft.simulate(sc, seed=0)
    res.summary()
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.2.0"

_LAZY = {
    "load_scenario": ("cftlab.config", "load_scenario"),
    "Scenario": ("cftlab.config", "Scenario"),
    "simulate": ("cftlab.simulation", "simulate"),
    "simulate_batch": ("cftlab.simulation", "simulate_batch"),
    "Result": ("cftlab.results", "Result"),
    "Topology": ("cftlab.graph", "Topology"),
    "System": ("cftlab.engine.assemble", "System"),
    "law": ("cftlab.engine.part", "law"),
    "Part": ("cftlab.engine.part", "Part"),
    "register_controller": ("cftlab.registry", "register_controller"),
    "register_robot": ("cftlab.registry", "register_robot"),
    "register_leader": ("cftlab.registry", "register_leader"),
}
_ALIASES = {"robots": "cftlab.model.robots", "leaders": "cftlab.model.leaders", "observer": "cftlab.model.observer",
            "actuator": "cftlab.model.actuator", "disturbance": "cftlab.model.disturbance",
            "control": "cftlab.model.local", "powers": "cftlab.model.powers"}
_SUBMODULES = {"bounds", "metrics", "graph", "errors", "results", "simulation", "config", "engine", "model",
               "registry", "plots", "sweep", "study", "compare"}

__all__ = [*sorted(_LAZY), *sorted(_SUBMODULES), *sorted(_ALIASES), "__version__"]


def __dir__() -> list[str]:
    """The public API (the lazily imported names too), for ``dir(cftlab)`` and tab completion."""
    return sorted({*__all__, *(n for n in globals() if n.startswith("__"))})


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        mod, attr = _LAZY[name]
        value = getattr(importlib.import_module(mod), attr)
        globals()[name] = value
        return value
    if name in _ALIASES:
        return importlib.import_module(_ALIASES[name])
    if name in _SUBMODULES:
        return importlib.import_module(f"cftlab.{name}")
    raise AttributeError(f"module 'cftlab' has no attribute {name!r}")
