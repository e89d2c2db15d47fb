"""Validated scenario files (TOML) and their assembly into a closed loop.

A scenario is a TOML document checked by a pydantic schema with ``extra="forbid"``: every error is
one line naming the key path, the value and the rule. ``load_scenario("paper")`` loads a packaged
scenario; any other argument is a path. ``--set key.path=value`` overrides are applied to the raw
document before validation (list elements are addressed by a 0-based number: ``leaders.0.radius``).
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, model_validator

from .errors import ConfigError, ScenarioError

__all__ = ["Scenario", "apply_overrides", "load_scenario", "packaged_scenarios", "parse_override"]

PosFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
PosInt = Annotated[int, Field(gt=0)]
Pair = Annotated[list[Finite], Field(min_length=2, max_length=2)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=False)


class SimulationCfg(_Model):
    t_end: PosFloat = 15.0
    dt: PosFloat = 5e-4
    integrator: Literal["rk4", "heun", "euler"] = "rk4"
    record_every: PosFloat = 0.01
    seed: Annotated[int, Field(ge=0)] = 0
    backend: Literal["auto", "numpy", "numba"] = "auto"


class GraphCfg(_Model):
    index_base: Literal[0, 1] = 1
    n_robots: PosInt
    clusters: list[list[int]]
    edges: list[Annotated[list[float], Field(min_length=3, max_length=3)]]
    pinning: list[Annotated[list[float], Field(min_length=2, max_length=2)]]


class CircleLeaderCfg(_Model):
    kind: Literal["circle"]
    radius: PosFloat
    omega: Finite
    phase: Finite = 0.0
    center: Pair = Field(default_factory=lambda: [0.0, 0.0])


class SinusoidLeaderCfg(_Model):
    kind: Literal["sinusoid"]
    amplitude: list[Finite]
    omega: list[Finite]
    phase: list[Finite] | None = None
    offset: list[Finite] | None = None


class PolynomialLeaderCfg(_Model):
    kind: Literal["polynomial"]
    coefficients: list[list[Finite]]


class PythonLeaderCfg(_Model):
    kind: Literal["python"]
    target: str  # "module:function", f(t) -> (x, v, a)
    accel_bound: PosFloat | None = None


LeaderCfg = Annotated[CircleLeaderCfg | SinusoidLeaderCfg | PolynomialLeaderCfg | PythonLeaderCfg,
                      Field(discriminator="kind")]


class FormationCfg(_Model):
    offsets: list[Pair]


class ArmTable(_Model):
    m1: list[PosFloat]
    m2: list[PosFloat]
    l1: list[PosFloat]
    l2: list[PosFloat]
    chi1: list[PosFloat]
    chi2: list[PosFloat]


class RobotsCfg(_Model):
    model: Literal["two_link"] = "two_link"
    g: Finite = 9.8
    true: ArmTable
    nominal: ArmTable


class DisturbanceCfg(_Model):
    kind: Literal["sinusoid", "none"] = "sinusoid"
    amplitude: list[Finite] = Field(default_factory=lambda: [-0.1, -0.1])
    omega: list[Finite] = Field(default_factory=lambda: [1.0, 1.0])
    phase: list[Finite] = Field(default_factory=lambda: [0.0, -math.pi / 2])


class ActuatorCfg(_Model):
    kind: Literal["deadzone", "none"] = "deadzone"
    delta_h: Finite = 0.5
    delta_l: Finite = -0.5
    right: Annotated[list[Finite], Field(min_length=3, max_length=3)] = Field(
        default_factory=lambda: [1.0, -0.3, 0.0])
    left: Annotated[list[Finite], Field(min_length=3, max_length=3)] = Field(
        default_factory=lambda: [0.8, 0.0, -0.2])
    saturation: PosFloat | None = None


class ObserverCfg(_Model):
    sigma: Annotated[list[PosFloat], Field(min_length=3, max_length=3)] = Field(
        default_factory=lambda: [8.0, 9.0, 10.0])
    eta: Annotated[list[PosFloat], Field(min_length=3, max_length=3)] = Field(
        default_factory=lambda: [8.0, 9.0, 10.0])
    m1: PosFloat = 2
    n1: PosFloat = 1
    m2: PosFloat = 1
    n2: PosFloat = 2
    varsigma: NonNegFloat = 0.0


class RBFCfg(_Model):
    n_neurons: PosInt = 10
    center_range: Pair = Field(default_factory=lambda: [-2 * math.pi, 2 * math.pi])
    width: PosFloat | Literal["haykin"] = 20.0
    form: Literal["half", "full"] = "half"


class PDCfg(_Model):
    kp: PosFloat = 100.0
    kd: PosFloat = 20.0


class NTSMCfg(_Model):
    gamma: PosFloat = 1.0
    p: PosInt = 9
    q: PosInt = 7
    k: NonNegFloat = 5.0


class ControllerCfg(_Model):
    # hfna (the paper) or a comparison controller of cftlab.control.baselines
    kind: Literal["hfna", "ft-no-compensation", "smc-sign", "pd-consensus", "ntsm"] = "hfna"
    sigma0: PosFloat = 1.0
    eta0: PosFloat = 1.0
    sigma4: PosFloat = 1.0
    eta4: PosFloat = 1.0
    m3: PosInt = 9
    n3: PosInt = 5
    m4: PosInt = 7
    n4: PosInt = 9
    beta: NonNegFloat | list[NonNegFloat] = 50.0
    alpha1: NonNegFloat = 0.1
    alpha2: NonNegFloat = 1.01
    sign: Literal["tanh", "sat", "sign"] = "tanh"
    boundary_layer: PosFloat = 0.05
    leakage: NonNegFloat = 0.0
    rbf: RBFCfg = Field(default_factory=RBFCfg)
    pd: PDCfg = Field(default_factory=PDCfg)
    ntsm: NTSMCfg = Field(default_factory=NTSMCfg)


class InitialCfg(_Model):
    q: Pair = Field(default_factory=lambda: [-5.0, 5.0])
    qd: Pair = Field(default_factory=lambda: [-0.2, 0.2])

    @model_validator(mode="after")
    def _ordered(self) -> InitialCfg:
        for name in ("q", "qd"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"initial.{name} = [{lo}, {hi}]: expected [low, high] with low <= high")
        return self


class Scenario(_Model):
    """A complete, validated scenario (see ``scenarios/paper.toml`` for every key)."""

    name: str = "unnamed"
    description: str = ""
    simulation: SimulationCfg = Field(default_factory=SimulationCfg)
    graph: GraphCfg
    leaders: Annotated[list[LeaderCfg], Field(min_length=1)]
    formation: FormationCfg
    robots: RobotsCfg
    disturbance: DisturbanceCfg = Field(default_factory=DisturbanceCfg)
    actuator: ActuatorCfg = Field(default_factory=ActuatorCfg)
    observer: ObserverCfg = Field(default_factory=ObserverCfg)
    controller: ControllerCfg = Field(default_factory=ControllerCfg)
    initial: InitialCfg = Field(default_factory=InitialCfg)

    _source: str = PrivateAttr(default="<memory>")

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<memory>") -> Scenario:
        """Validate a raw mapping; raises :class:`ScenarioError` with the key path of the first problem."""
        try:
            sc = cls.model_validate(data)
        except ValidationError as exc:
            raise _first_error(exc, source) from None
        sc._source = source
        sc.semantic_check()
        return sc

    @property
    def source(self) -> str:
        return self._source

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="python", exclude_none=True)

    def to_toml(self) -> str:
        """The fully resolved scenario as TOML text (stored in every result)."""
        import tomli_w

        return tomli_w.dumps(self.to_dict())

    def with_overrides(self, overrides: list[str] | dict[str, Any]) -> Scenario:
        """A new scenario with ``key.path=value`` overrides applied and validated again."""
        data = apply_overrides(self.to_dict(), overrides)
        return Scenario.from_dict(data, source=self._source)

    # ---------------------------------------------------------------- checks
    def semantic_check(self) -> None:
        """Cross-field rules that the schema cannot express; raises :class:`ScenarioError`."""
        g = self.graph
        N, base = g.n_robots, g.index_base
        for k, c in enumerate(g.clusters):
            if not c:
                raise ScenarioError(f"graph.clusters.{k}", f"cluster {k + base} is empty; every cluster needs a robot")
        if len(self.leaders) != len(g.clusters):
            raise ScenarioError("leaders", f"{len(self.leaders)} leaders given for {len(g.clusters)} clusters; "
                                "expected one leader per cluster")
        if len(self.formation.offsets) != N:
            raise ScenarioError("formation.offsets", f"{len(self.formation.offsets)} offsets given for "
                                f"graph.n_robots = {N}; expected one offset per robot")
        for which in ("true", "nominal"):
            tab = getattr(self.robots, which)
            for key in ("m1", "m2", "l1", "l2", "chi1", "chi2"):
                v = getattr(tab, key)
                if len(v) not in (1, N):
                    raise ScenarioError(f"robots.{which}.{key}", f"{len(v)} values given; expected 1 or "
                                        f"graph.n_robots = {N}")
        c = self.controller
        for key in ("m3", "n3", "m4", "n4"):
            v = getattr(c, key)
            if v % 2 == 0:
                raise ScenarioError(f"controller.{key}", f"= {v}: expected a positive odd integer (paper, Lemma 1)")
        if not c.m4 < c.n4:
            raise ScenarioError("controller.m4", f"= {c.m4}: expected m4 < n4 = {c.n4} (non-singular TSM)")
        if not c.n4 < 2 * c.m4:
            raise ScenarioError("controller.n4", f"= {c.n4}: expected n4 < 2*m4 = {2 * c.m4} (non-singular TSM)")
        if c.m3 * c.n4 < c.n3 * (c.n4 + c.m4):
            raise ScenarioError("controller.m3", f"m3/n3 = {c.m3}/{c.n3}: expected m3/n3 >= 1 + m4/n4 = "
                                f"{1 + c.m4 / c.n4:.6g} (Gamma_i singular at e_hat = 0 otherwise, spec §11.2)")
        if isinstance(c.beta, list) and len(c.beta) != N:
            raise ScenarioError("controller.beta", f"{len(c.beta)} values given; expected a number or {N} values")
        if c.rbf.center_range[0] >= c.rbf.center_range[1]:
            raise ScenarioError("controller.rbf.center_range", f"= {c.rbf.center_range}: expected [low, high]")
        o = self.observer
        if not o.m1 > o.n1:
            raise ScenarioError("observer.m1", f"m1/n1 = {o.m1}/{o.n1}: expected m1 > n1")
        if not o.m2 < o.n2:
            raise ScenarioError("observer.m2", f"m2/n2 = {o.m2}/{o.n2}: expected m2 < n2")
        if self.disturbance.kind == "sinusoid":
            d = self.disturbance
            if not (len(d.amplitude) == len(d.omega) == len(d.phase) == 2):
                raise ScenarioError("disturbance", "amplitude, omega and phase need 2 values each (one per joint)")
        if self.actuator.delta_l > self.actuator.delta_h:
            raise ScenarioError("actuator.delta_l", f"= {self.actuator.delta_l}: expected delta_l <= delta_h = "
                                f"{self.actuator.delta_h}")
        s = self.simulation
        from .integrate import n_steps

        try:
            n_steps(s.t_end, s.dt)
            n_steps(s.record_every, s.dt, "record_every")
        except ConfigError as exc:
            raise ScenarioError("simulation", str(exc)) from None
        if s.record_every < s.dt * (1 - 1e-9):
            raise ScenarioError("simulation.record_every", f"= {s.record_every}: expected >= dt = {s.dt}")

    # ---------------------------------------------------------------- assembly
    def topology(self):
        from .graph import Topology

        g = self.graph
        return Topology.from_edges(g.n_robots, [tuple(e) for e in g.edges],
                                   {int(i): b for i, b in g.pinning}, g.clusters, index_base=g.index_base)

    def build(self, check_graph: bool = True):
        """Assemble the :class:`~cftlab.closed_loop.ClosedLoop` (graph checked unless ``check_graph=False``)."""
        from .actuators import Deadzone, NoDeadzone, Saturation
        from .closed_loop import ClosedLoop
        from .control.rbf import RBFNetwork
        from .disturbances import NoDisturbance, SinusoidalDisturbance
        from .leaders import LeaderSet
        from .observer import FixedTimeObserver
        from .robots.two_link import PHYSICAL_KEYS, TwoLinkArm

        topo = self.topology()
        if check_graph:
            topo.check()
        N = self.graph.n_robots
        arms = []
        for which in ("true", "nominal"):
            tab = getattr(self.robots, which)
            cols = [np.broadcast_to(np.asarray(getattr(tab, k), float), (N,)) for k in PHYSICAL_KEYS]
            arms.append(TwoLinkArm.from_physical(*cols, g=self.robots.g))
        leaders = LeaderSet([_build_leader(lc, k) for k, lc in enumerate(self.leaders)])
        a = self.actuator
        act = (Deadzone(a.delta_h, a.delta_l, a.right, a.left) if a.kind == "deadzone" else NoDeadzone())
        if a.saturation is not None:
            act = Saturation(a.saturation, act)
        d = self.disturbance
        dist = (SinusoidalDisturbance(d.amplitude, d.omega, d.phase) if d.kind == "sinusoid"
                else NoDisturbance(2))
        o = self.observer
        obs = FixedTimeObserver(o.sigma, o.eta, o.m1, o.n1, o.m2, o.n2, o.varsigma)
        c = self.controller
        rbf = RBFNetwork.diagonal_grid(c.rbf.n_neurons, 4, c.rbf.center_range[0], c.rbf.center_range[1],
                                       c.rbf.width, c.rbf.form)
        ctrl = self._controller(rbf)
        return ClosedLoop(topo, leaders, arms[0], arms[1], np.asarray(self.formation.offsets, float),
                          obs, ctrl, act, dist)

    def _controller(self, rbf):
        from .control.baselines import NTSMController, PDController
        from .control.hfna import HFNAController

        c = self.controller
        if c.kind == "pd-consensus":
            return PDController(c.pd.kp, c.pd.kd, rbf=rbf)
        if c.kind == "ntsm":
            if isinstance(c.beta, list):
                raise ScenarioError("controller.beta", "the ntsm baseline takes one beta for all robots")
            try:
                return NTSMController(c.ntsm.gamma, c.ntsm.p, c.ntsm.q, c.ntsm.k, float(c.beta), c.sign,
                                      c.boundary_layer, rbf=rbf)
            except ConfigError as exc:
                raise ScenarioError("controller.ntsm", str(exc)) from None
        return HFNAController(sigma0=c.sigma0, eta0=c.eta0, sigma4=c.sigma4, eta4=c.eta4, m3=c.m3, n3=c.n3,
                              m4=c.m4, n4=c.n4, beta=np.asarray(c.beta, float), alpha1=c.alpha1,
                              alpha2=c.alpha2, rbf=rbf, sign="sign" if c.kind == "smc-sign" else c.sign,
                              boundary_layer=c.boundary_layer, leakage=c.leakage,
                              compensation=c.kind in ("hfna", "smc-sign"))

    def sample_initial(self, seed: int | np.random.SeedSequence) -> tuple[np.ndarray, np.ndarray]:
        """``(q0, qd0)`` drawn uniformly from ``initial.q`` and ``initial.qd`` (q first, then qd)."""
        rng = np.random.default_rng(seed)
        N = self.graph.n_robots
        q0 = rng.uniform(self.initial.q[0], self.initial.q[1], size=(N, 2))
        qd0 = rng.uniform(self.initial.qd[0], self.initial.qd[1], size=(N, 2))
        return q0, qd0


def _build_leader(lc: Any, k: int):
    from .leaders import CallableLeader, CircleLeader, PolynomialLeader, SinusoidLeader

    try:
        if lc.kind == "circle":
            return CircleLeader(lc.radius, lc.omega, lc.phase, lc.center)
        if lc.kind == "sinusoid":
            return SinusoidLeader(lc.amplitude, lc.omega, lc.phase if lc.phase is not None else 0.0,
                                  lc.offset if lc.offset is not None else 0.0, dim=2)
        if lc.kind == "polynomial":
            return PolynomialLeader(lc.coefficients)
        import importlib

        mod, _, fn = lc.target.partition(":")
        if not fn:
            raise ConfigError(f"target = {lc.target!r}: expected 'module:function'")
        try:
            func = getattr(importlib.import_module(mod), fn)
        except (ImportError, AttributeError) as exc:
            raise ConfigError(f"target = {lc.target!r}: cannot import ({exc})") from None
        return CallableLeader(func, 2, lc.accel_bound)
    except ConfigError as exc:
        raise ScenarioError(f"leaders.{k}", str(exc)) from None


# -------------------------------------------------------------------- errors
_UNION_TAGS = {"circle", "sinusoid", "polynomial", "python"}


def _clean_loc(loc: tuple[Any, ...]) -> str:
    """Key path of a pydantic error location, without union-member tags such as ``constrained-float``."""
    parts: list[str] = []
    for i, p in enumerate(loc):
        p = str(p)
        if i > 0 and str(loc[i - 1]).isdigit() and p in _UNION_TAGS:
            continue
        if not (p.isidentifier() or p.isdigit()):
            continue
        parts.append(p)
    return ".".join(parts) or "<root>"


def _first_error(exc: ValidationError, source: str) -> ScenarioError:
    errs = exc.errors(include_url=False)
    keys = list(dict.fromkeys(_clean_loc(e["loc"]) for e in errs))
    e = errs[0]
    key = _clean_loc(e["loc"])
    msg = e["msg"]
    if e["type"] == "extra_forbidden":
        msg = "unknown key (not part of the scenario schema)"
    elif e["type"] == "missing":
        msg = "required key is missing"
    elif key.endswith("rbf.width"):
        msg = "expected a number > 0 or 'haykin'"
    more = f" (and {len(keys) - 1} more problem{'s' if len(keys) > 2 else ''})" if len(keys) > 1 else ""
    shown = "" if e["type"] == "missing" else f"= {_short(e.get('input'))}: "
    return ScenarioError(key, f"{shown}{msg}{more} (in {source})")


def _short(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


# -------------------------------------------------------------------- loading
def packaged_scenarios() -> list[str]:
    """Names of the scenarios shipped with cftlab."""
    root = resources.files("cftlab") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path, overrides: list[str] | dict[str, Any] | None = None) -> Scenario:
    """Load a packaged scenario by name (``"paper"``) or a TOML file by path, then apply overrides."""
    text, source = _read(name_or_path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("", f"{source}: not valid TOML ({exc})") from None
    if overrides:
        data = apply_overrides(data, overrides)
    return Scenario.from_dict(data, source=source)


def _read(name_or_path: str | Path) -> tuple[str, str]:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or "/" in str(name_or_path):
        if not p.is_file():
            raise ScenarioError("", f"scenario file {str(p)!r} does not exist")
        return p.read_text(), str(p)
    name = str(name_or_path)
    avail = packaged_scenarios()
    if name not in avail:
        raise ScenarioError("", f"scenario {name!r}: no packaged scenario of that name and no such file "
                            f"(packaged: {', '.join(avail)})")
    return (resources.files("cftlab") / "scenarios" / f"{name}.toml").read_text(), f"packaged:{name}"


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"a.b.2=value"`` -> ``(["a", "b", "2"], value)`` with the value read as a TOML value (else a string)."""
    if "=" not in item:
        raise ScenarioError("--set", f"{item!r}: expected key.path=value")
    key, _, raw = item.partition("=")
    key = key.strip()
    if not key or any(not p for p in key.split(".")):
        raise ScenarioError("--set", f"{item!r}: empty key path")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.split("."), value


def apply_overrides(data: dict[str, Any], overrides: list[str] | dict[str, Any]) -> dict[str, Any]:
    """Return a deep copy of ``data`` with each override set (key paths with dots, list indices as numbers)."""
    import copy

    out = copy.deepcopy(data)
    items = ([parse_override(s) for s in overrides] if isinstance(overrides, list)
             else [(k.split("."), v) for k, v in overrides.items()])
    for path, value in items:
        cur: Any = out
        for i, part in enumerate(path):
            last = i == len(path) - 1
            where = ".".join(path[: i + 1])
            if isinstance(cur, list):
                if not part.isdigit() or int(part) >= len(cur):
                    raise ScenarioError(where, f"list index {part!r} out of range (length {len(cur)})")
                if last:
                    cur[int(part)] = value
                else:
                    cur = cur[int(part)]
            elif isinstance(cur, dict):
                if last:
                    cur[part] = value
                else:
                    cur = cur.setdefault(part, {})
            else:
                raise ScenarioError(where, f"cannot set a key inside a value of type {type(cur).__name__}")
    return out
