"""Assembly of a validated scenario into the engine's :class:`~cftlab.engine.assemble.System`."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import RuleError, ScenarioError

__all__ = ["build_system", "sample_initial", "topology"]


def topology(sc: Any) -> Any:
    """The scenario's :class:`~cftlab.graph.Topology`."""
    from ..graph import Topology

    g = sc.graph
    return Topology.from_edges(g.n_robots, [tuple(e) for e in g.edges], {int(i): b for i, b in g.pinning},
                               g.clusters, index_base=g.index_base)


def _part(key: str, make: Any) -> Any:
    try:
        return make()
    except RuleError as exc:
        raise ScenarioError(f"{key}.{exc.key}" if key else exc.key, exc.message) from None


def build_system(sc: Any, check_graph: bool = True) -> Any:
    """Assemble the closed loop (the graph's assumptions are checked unless ``check_graph=False``)."""
    from .. import registry
    from ..engine.assemble import System
    from ..model.actuator import Actuator
    from ..model.disturbance import Disturbance
    from ..model.leaders import LeaderSet
    from ..model.observer import FixedTimeObserver
    from .loader import check_importable

    for k, lc in enumerate(sc.leaders):
        if lc.kind == "python":
            check_importable(f"leaders.{k}.target", lc.target.partition(":")[0], sc._allow_python)
    topo = topology(sc)
    if check_graph:
        topo.check()
    N = sc.graph.n_robots
    robot = registry.ROBOTS[sc.robots.model]
    d = robot.dof
    plant = _part("robots.true", lambda: robot.from_config(sc.robots.true, N, sc.robots.g))
    nominal = _part("robots.nominal", lambda: robot.from_config(sc.robots.nominal, N, sc.robots.g))
    leaders = _part("leaders", lambda: LeaderSet(sc.leaders, d))
    c = sc.controller
    if c.adapt_start == "Te":  # adaptation starts at the observer's settling bound T_e (docs/model.md §6.7)
        from ..bounds import observer_time

        c = c.model_copy(update={"adapt_start": observer_time(sc)})
    spec = registry.CONTROLLERS[c.kind]
    sub = getattr(c, spec.table) if spec.table else None
    ctrl = _part("controller", lambda: spec.build(c, sub, N, d))
    dist = _part("disturbance", lambda: Disturbance(sc.disturbance, dof=d))
    s = sc.simulation
    record = {"Khat": "full" if s.record_khat else "norm"}
    return System(topo, leaders, plant, nominal, np.asarray(sc.formation.offsets, float),
                  FixedTimeObserver(sc.observer), ctrl, Actuator(sc.actuator), dist, s.integrator, record)


def sample_initial(sc: Any, seed: int | np.random.SeedSequence) -> tuple[Any, ...]:
    """The initial state of one sample: ``(q0, qd0)`` of shape (N, d), then ``xi0`` (N, 3, d) and the controller
    states ``{block: value}`` when the scenario gives them.

    q0 and q̇0 are drawn uniformly from the ranges ``initial.q`` and ``initial.qd`` with
    ``numpy.random.default_rng(seed)`` (q first, then q̇), or taken from their rows when given explicitly.
    """
    from .. import registry

    rng = np.random.default_rng(seed)
    ini = sc.initial
    N = sc.graph.n_robots
    d = registry.ROBOTS[sc.robots.model].dof

    def value(name: str) -> np.ndarray:
        v = getattr(ini, name)
        if ini.explicit(name):
            return np.array(v, dtype=float)
        return rng.uniform(v[0], v[1], size=(N, d))

    q0 = value("q")
    qd0 = value("qd")
    if all(getattr(ini, k) is None for k in ("xhat", "vhat", "ahat")) and not ini.controller:
        return q0, qd0
    xi0 = np.zeros((N, 3, d))
    for j, k in enumerate(("xhat", "vhat", "ahat")):
        if getattr(ini, k) is not None:
            xi0[:, j] = np.array(getattr(ini, k), dtype=float)
    return q0, qd0, xi0, dict(ini.controller)
