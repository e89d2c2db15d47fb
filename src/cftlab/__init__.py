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

__version__ = "0.1.0"

_LAZY = {
    "load_scenario": ("cftlab.scenario", "load_scenario"),
    "Scenario": ("cftlab.scenario", "Scenario"),
    "simulate": ("cftlab.simulation", "simulate"),
    "simulate_batch": ("cftlab.simulation", "simulate_batch"),
    "Result": ("cftlab.results", "Result"),
    "Topology": ("cftlab.graph", "Topology"),
    "ClosedLoop": ("cftlab.closed_loop", "ClosedLoop"),
}
_SUBMODULES = {"robots", "control", "bounds", "metrics", "leaders", "actuators", "disturbances", "observer",
               "graph", "powers", "integrate", "errors", "closed_loop", "scenario", "results", "simulation"}

__all__ = [*sorted(_LAZY), *sorted(_SUBMODULES), "__version__"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        mod, attr = _LAZY[name]
        value = getattr(importlib.import_module(mod), attr)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f"cftlab.{name}")
    raise AttributeError(f"module 'cftlab' has no attribute {name!r}")
