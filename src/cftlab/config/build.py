"""Assembly of a validated scenario into the engine's :class:`~cftlab.engine.assemble.System`."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import RuleError, ScenarioError

__all__ = ["build_system", "joint_limit_violations", "sample_initial", "topology", "with_topology"]


def topology(sc: Any) -> Any:
    """The scenario's :class:`~cftlab.graph.Topology`."""
    from ..graph import Topology

    g = sc.graph
    return Topology.from_edges(g.n_robots, [tuple(e) for e in g.edges], {int(i): b for i, b in g.pinning},
                               g.clusters, index_base=g.index_base)


def with_topology(sc: Any, topo: Any, *, offsets: Any = None, leaders: Any = None) -> Any:
    """A new scenario on the network ``topo`` (a :class:`~cftlab.graph.Topology`), validated again.

    Parameters
    ----------
    sc : Scenario
        The scenario whose robots, gains and run are kept.
    topo : Topology
        The network, e.g. ``Topology.from_edges(n, edges=[(j, i, a_ij), ...], pinned={i: b_i},
        clusters=[[...], ...])``; its ``index_base`` becomes ``graph.index_base``.
    offsets : sequence of sequences of float, optional
        The formation offsets r_i, one row of d values per robot. Default: the scenario's first n rows.
    leaders : sequence of mappings, optional
        One leader table per cluster (e.g. ``[{"kind": "circle", "radius": 1.5, "omega": 0.5}]``). Default: the
        scenario's first K leaders.

    Returns
    -------
    Scenario
        The same scenario on the new network. Per-robot lists of the scenario that hold one value per robot
        (robot parameters, explicit initial rows) keep their first n values when the network is smaller. A larger
        network, or more clusters than the scenario has leaders, needs the values: the error names the key.

    Raises
    ------
    ScenarioError
        Naming the key that does not fit the new network.
    """
    from ..errors import ScenarioError
    from .loader import from_dict

    n, K, base = topo.n, topo.n_clusters, topo.index_base
    data = sc.to_dict()
    n_old = data["graph"]["n_robots"]
    data["graph"] = {
        "index_base": base, "n_robots": n,
        "clusters": [[int(i) + base for i in c] for c in topo.clusters],
        "edges": [[int(j) + base, int(i) + base, float(w)] for j, i, w in zip(topo.src, topo.dst, topo.weight,
                                                                            strict=True)],
        "pinning": [[int(i) + base, float(b)] for i, b in enumerate(topo.pinning) if b > 0],
    }

    def first(key: str, rows: list[Any], count: int, what: str, how: str) -> list[Any]:
        if len(rows) < count:
            raise ScenarioError(key, f"{len(rows)} {what} given; the topology has {count} robots: {how}")
        return list(rows[:count])

    if offsets is not None:
        data["formation"]["offsets"] = [[float(x) for x in row] for row in offsets]
    else:
        data["formation"]["offsets"] = first("formation.offsets", data["formation"]["offsets"], n, "offsets",
                                             "pass offsets=[...] (one row per robot) to with_topology")
    if leaders is not None:
        data["leaders"] = [dict(lc) if not hasattr(lc, "model_dump") else lc.model_dump(exclude_none=True)
                           for lc in leaders]
    else:
        if len(data["leaders"]) < K:
            raise ScenarioError("leaders", f"{len(data['leaders'])} leaders given; the topology has {K} clusters: pass "
                                "leaders=[{...}, ...] (one table per cluster) to with_topology")
        data["leaders"] = data["leaders"][:K]
    if n != n_old:
        for which in ("true", "nominal"):
            tab = data["robots"][which]
            shared = getattr(type(getattr(sc.robots, which)), "shared_keys", ())
            for key, v in tab.items():
                if key not in shared and isinstance(v, list) and len(v) == n_old and n_old != 1:
                    tab[key] = first(f"robots.{which}.{key}", v, n, "values (one per robot)",
                                     "give one value for every robot or n values (sc.with_overrides)")
        ini = data.get("initial", {})
        for key in ("q", "qd", "xhat", "vhat", "ahat"):
            rows = ini.get(key)
            if isinstance(rows, list) and rows and isinstance(rows[0], list):
                ini[key] = first(f"initial.{key}", rows, n, "rows", "give one row per robot (sc.with_overrides)")
    return from_dict(data, source=sc.source, allow_python=sc._allow_python, base_dir=sc._base_dir)


def _part(key: str, make: Any) -> Any:
    try:
        return make()
    except RuleError as exc:
        raise ScenarioError(f"{key}.{exc.key}" if key else exc.key, exc.message) from None


def joint_limit_inputs(rbf: Any, robot: Any) -> Any:
    """``rbf`` with ``input_scale = "joint_limits"`` replaced by the numbers of docs/model.md §4: the middle and
    half-range of each joint's position limits for q, 0 and the velocity limit for qd."""
    limits = getattr(robot, "joint_limits", None)
    if limits is None:
        raise RuleError("input_scale", f'= "joint_limits": robots.model = {robot.kind!r} has no joint limits; give '
                        f"2d = {2 * robot.dof} numbers")
    lo, hi, vel = limits()
    names = getattr(robot, "joint_names", tuple(str(k + 1) for k in range(robot.dof)))
    for k in range(robot.dof):
        if not (np.isfinite(lo[k]) and np.isfinite(hi[k]) and np.isfinite(vel[k])):
            raise RuleError("input_scale", f'= "joint_limits": joint {names[k]!r} has no position or velocity '
                            f"limit (lower {lo[k]}, upper {hi[k]}, velocity {vel[k]}); give 2d numbers")
    center = np.concatenate([(lo + hi) / 2, np.zeros(robot.dof)])
    scale = np.concatenate([(hi - lo) / 2, vel])
    return rbf.model_copy(update={"input_center": center.tolist(), "input_scale": scale.tolist()})


def build_system(sc: Any, check_graph: bool = True) -> Any:
    """Assemble the closed loop (the graph's assumptions are checked unless ``check_graph=False``)."""
    from .. import registry
    from ..engine.assemble import System
    from ..model.actuator import Actuator
    from ..model.disturbance import Disturbance
    from ..model.leaders import LeaderSet
    from ..model.observer import FixedTimeObserver
    from .loader import check_importable, scenario_path

    for k, lc in enumerate(sc.leaders):
        if lc.kind == "python":
            check_importable(f"leaders.{k}.target", lc.target, sc._allow_python)
    topo = topology(sc)
    if check_graph:
        topo.check()
    N = sc.graph.n_robots
    robot = registry.ROBOTS[sc.robots.model]
    d = sc.dof
    plant = _part("robots.true", lambda: robot.from_config(sc.robots.true, N, sc.robots.g))
    nominal = _part("robots.nominal", lambda: robot.from_config(sc.robots.nominal, N, sc.robots.g))
    with scenario_path(sc._base_dir):   # a python leader's module next to the scenario file is found first
        leaders = _part("leaders", lambda: LeaderSet(sc.leaders, d))
    c = sc.controller
    if getattr(c, "adapt_start", None) == "Te":  # adaptation from the observer's settling bound T_e (model.md §6.7)
        from ..bounds import observer_time

        c = c.model_copy(update={"adapt_start": observer_time(sc)})
    if getattr(getattr(c, "rbf", None), "input_scale", None) == "joint_limits":
        c = c.model_copy(update={"rbf": _part("controller.rbf", lambda: joint_limit_inputs(c.rbf, plant))})
    spec = registry.CONTROLLERS[c.kind]
    sub = getattr(c, spec.table) if spec.table else None
    ctrl = _part("controller", lambda: spec.build(c, sub, N, d))
    dist = _part("disturbance", lambda: Disturbance(sc.disturbance, dof=d))
    s = sc.simulation
    # the controller's record modes; simulation.record_khat = true records its "norm" blocks (HFNA's K_hat) in full
    record = {k: "full" if s.record_khat else m for k, m in getattr(ctrl, "record_modes", {}).items()}
    events = None
    if sc.events:
        from ..model.events import EventSet

        events = _part("events", lambda: EventSet(sc, topo, d))
        if check_graph:
            check_intervals(sc, events)
    from ..model.sampling import Sampling

    act = _part("actuator", lambda: Actuator(sc.actuator, dof=d, effort=getattr(getattr(plant, "tree", None),
                                                                               "effort", None),
                                                 robot=sc.robots.model))
    sampling = _part("", lambda: Sampling(sc.controller.period, sc.controller.delay, sc.observer.period, sc.sensors,
                                          d))
    system = System(topo, leaders, plant, nominal, np.asarray(sc.formation.offsets, float),
                    FixedTimeObserver(sc.observer), ctrl, act, dist, s.integrator, record, events,
                    damping=s.damping, sampling=sampling)
    if getattr(sc.robots.true, "model", None) == "mujoco":   # the true plant is MuJoCo's (docs/howto/mujoco.md)
        from ..plants.mujoco import MujocoPlant, require_mujoco

        _part("", require_mujoco)   # the extra, named in one line
        grav = sc.robots.true.gravity if sc.robots.true.gravity is not None else (0.0, 0.0, -sc.robots.g)
        system.external = _part("robots.true", lambda: MujocoPlant(sc.robots.true, N, grav))
    system.scenario_name, system.controller_kind = sc.name, sc.controller.kind
    system.check_nominal_terms()
    return system


def check_intervals(sc: Any, events: Any) -> None:
    """Refuse (or, with ``simulation.allow_assumption_violations``, warn about) an interval of the events that
    loses Assumption 1 or 2."""
    import warnings

    from ..errors import CftlabWarning, TopologyError

    bad = [(sp, msg) for sp, msg in zip(events.intervals, events.assumptions, strict=True) if msg is not None]
    if not bad:
        return
    (a, b), msg = bad[0]
    text = (f"events: on the interval [{a:g}, {b:g}) s the graph loses its assumptions: {msg}"
            + (f" (and {len(bad) - 1} more interval(s))" if len(bad) > 1 else ""))
    if sc.simulation.allow_assumption_violations:
        warnings.warn(text, CftlabWarning, stacklevel=3)
        return
    raise TopologyError(text + "; set simulation.allow_assumption_violations = true to run anyway")


def sample_initial(sc: Any, seed: int | np.random.SeedSequence) -> tuple[Any, ...]:
    """The initial state of one sample: ``(q0, qd0)`` of shape (N, d), then ``xi0`` (N, 3, d) and the controller
    states ``{block: value}`` when the scenario gives them.

    q0 and q̇0 are drawn uniformly from the ranges ``initial.q`` and ``initial.qd`` with
    ``numpy.random.default_rng(seed)`` (q first, then q̇), or taken from their rows when given explicitly.
    """
    rng = np.random.default_rng(seed)
    ini = sc.initial
    N = sc.graph.n_robots
    d = sc.dof

    def value(name: str) -> np.ndarray:
        v = getattr(ini, name)
        if ini.explicit(name):
            return np.array(v, dtype=float)
        return rng.uniform(v[0], v[1], size=(N, d))

    q0 = value("q")
    if ini.q_center is not None:
        q0 = q0 + np.asarray(ini.q_center, float)
    qd0 = value("qd")
    if all(getattr(ini, k) is None for k in ("xhat", "vhat", "ahat")) and not ini.controller:
        return q0, qd0
    xi0 = np.zeros((N, 3, d))
    for j, k in enumerate(("xhat", "vhat", "ahat")):
        if getattr(ini, k) is not None:
            xi0[:, j] = np.array(getattr(ini, k), dtype=float)
    return q0, qd0, xi0, dict(ini.controller)


def joint_limit_violations(sc: Any, system: Any, samples: int = 3001) -> list[str]:
    r"""Where the references :math:`r_i+x_{0,k(i)}(t)` on :math:`[0,t_\mathrm{end}]` (sampled) or the seeded initial
    range leave the robot's joint limits: one sentence per joint (empty when all stay inside, or when the
    robot model has no limits)."""
    limits = getattr(system.plant, "joint_limits", None)
    if limits is None:
        return []
    lo, hi, _ = limits()
    names = getattr(system.plant, "joint_names", tuple(str(k + 1) for k in range(system.dof)))
    ts = np.linspace(0.0, sc.simulation.t_end, samples)
    x0 = system.leaders.gamma_many(ts)[:, :, 0]                      # (T, K, d)
    ref = x0[:, system.cluster_of] + np.asarray(sc.formation.offsets, float)[None]   # (T, N, d)
    out = []
    base = sc.graph.index_base
    for k in range(system.dof):
        r = ref[:, :, k]
        for side, bad in (("below lower", r < lo[k]), ("above upper", r > hi[k])):
            if bad.any():
                tj, i = np.argwhere(bad)[0]
                out.append(f"joint {names[k]!r}: robot {i + base}'s reference {r[tj, i]:.4g} at t = {ts[tj]:.4g} s is "
                           f"{side} limit {lo[k] if side.startswith('below') else hi[k]:.4g}")
                break
    ini = sc.initial
    if not ini.explicit("q"):
        c = np.asarray(ini.q_center, float) if ini.q_center is not None else np.zeros(system.dof)
        q_lo, q_hi = c + ini.q[0], c + ini.q[1]
        for k in range(system.dof):
            if q_lo[k] < lo[k] or q_hi[k] > hi[k]:
                out.append(f"joint {names[k]!r}: the initial range [{q_lo[k]:.4g}, {q_hi[k]:.4g}] leaves the limits "
                           f"[{lo[k]:.4g}, {hi[k]:.4g}]")
    return out
