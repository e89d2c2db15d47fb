"""The scenario schema: the part configurations (each defined, with its rules, in its part's file) composed
into one document, plus the rules that span several tables (checked here only).

The schema depends on the registered kinds (controllers, robots, leaders), so :func:`scenario_model` builds it
from the registries and rebuilds it when a kind is registered.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

from pydantic import (
    BeforeValidator,
    Field,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    create_model,
    field_validator,
    model_serializer,
    model_validator,
)

from .. import registry
from ..engine.part import Config
from ..engine.tableau import ADAPTIVE, LINEARLY_IMPLICIT, TABLEAUX, fixed_tableau, integrator_names
from ..errors import RuleError
from ..model.actuator import ActuatorConfig
from ..model.disturbance import DisturbanceConfig
from ..model.events import event_config
from ..model.observer import ObserverConfig
from ..model.sampling import SensorsConfig

__all__ = ["ControllerBase", "GraphCfg", "InitialCfg", "ScenarioBase", "SimulationCfg", "UncertaintyCfg",
           "controller_model", "controller_table", "scenario_model", "switch_controller"]

PosFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Pair = Annotated[list[Finite], Field(min_length=2, max_length=2)]


class SimulationCfg(Config):
    t_end: PosFloat = 15.0
    dt: PosFloat = 5e-4
    integrator: str = "rk4"
    damping: PosFloat | None = None        # RKC's damping epsilon (rkcS only; default 2/13, docs/model.md §Integration)
    record_every: PosFloat = 0.01
    seed: Annotated[int, Field(ge=0, lt=2**63)] = 0
    backend: str = "auto"
    record_khat: bool = False
    rtol: Annotated[float, Field(gt=0, lt=1, allow_inf_nan=False)] = 1e-6   # relative: 1 or more means none
    atol: PosFloat | dict[str, PosFloat] = 1e-8
    max_step: PosFloat | None = None
    min_step: PosFloat = 1e-12
    stability_check: bool = True
    allow_assumption_violations: bool = False   # run although an events interval loses Assumption 1 or 2

    @field_validator("integrator")
    @classmethod
    def _integrator(cls, v: str) -> str:
        if v not in TABLEAUX and v not in ADAPTIVE and v not in LINEARLY_IMPLICIT:
            raise ValueError(f"= {v!r}: expected one of {integrator_names()}")
        return v

    @model_validator(mode="after")
    def _damping_is_rkc(self) -> SimulationCfg:
        if self.damping is not None:
            try:
                fixed_tableau(self.integrator, self.damping)
            except ValueError as exc:
                raise RuleError("damping", str(exc)) from None
        return self

    @property
    def adaptive(self) -> bool:
        """True for an error-controlled integrator (``dt`` is then not used)."""
        return self.integrator in ADAPTIVE or self.integrator in LINEARLY_IMPLICIT

    @field_validator("backend")
    @classmethod
    def _backend(cls, v: str) -> str:
        if v == "numpy":
            raise ValueError("= 'numpy': the numpy engine was removed; every run uses the compiled engine "
                             "(delete the key or write 'auto')")
        if v not in ("auto", "numba"):
            raise ValueError(f"= {v!r}: expected 'auto' or 'numba'")
        return v


Num = int | Annotated[float, Field(allow_inf_nan=False)]


class GraphCfg(Config):
    index_base: Literal[0, 1] = 1
    n_robots: Annotated[int, Field(gt=0)]
    clusters: list[list[int]]
    edges: list[Annotated[list[Num], Field(min_length=3, max_length=3)]]     # [j, i, a_ij]
    pinning: list[Annotated[list[Num], Field(min_length=2, max_length=2)]]   # [i, b_i]

    @field_validator("edges", "pinning")
    @classmethod
    def _indices(cls, rows: list[list[int | float]], info: ValidationInfo) -> list[list[int | float]]:
        """Robot indices are integers (written back as integers); weights stay as given."""
        n_idx = 2 if info.field_name == "edges" else 1
        out = []
        for k, row in enumerate(rows):
            idx = row[:n_idx]
            if any(float(v) != int(v) for v in idx):
                raise RuleError(f"{k}", f"= {row}: robot indices must be whole numbers")
            out.append([*(int(v) for v in idx), *row[n_idx:]])
        if info.field_name == "pinning":   # a second entry for a robot would silently replace the first
            seen: dict[int, int] = {}
            for k, row in enumerate(out):
                if row[0] in seen:
                    raise RuleError(f"{k}", f"= {row}: robot {row[0]} is pinned twice (also pinning.{seen[row[0]]});"
                                    " give each pinned robot once")
                seen[int(row[0])] = k
        return out


class FormationCfg(Config):
    offsets: list[list[Finite]]


Rows = list[list[Finite]]


class InitialCfg(Config):
    """``initial``: q(0), q̇(0) drawn uniformly from ``[low, high]`` with the seed (q around ``q_center``, d
    values, default 0: a URDF arm's home pose), or given row by row (one row of d values per robot);
    optional initial observer estimates (rows, default 0) and controller states (``controller = {block =
    value}``, a number, one value per robot, or the block's full shape)."""

    q: Pair | Rows = Field(default_factory=lambda: [-5.0, 5.0])
    qd: Pair | Rows = Field(default_factory=lambda: [-0.2, 0.2])
    q_center: list[Annotated[float, Field(allow_inf_nan=False)]] | None = None   # d values: draw around it
    xhat: Rows | None = None
    vhat: Rows | None = None
    ahat: Rows | None = None
    controller: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _ordered(self) -> InitialCfg:
        for name in ("q", "qd"):
            v = getattr(self, name)
            if not isinstance(v[0], list):
                lo, hi = v
                if lo > hi:
                    raise RuleError(name, f"= [{lo}, {hi}]: expected [low, high] with low <= high")
        return self

    def explicit(self, name: str) -> bool:
        """True when ``name`` (q or qd) is given row by row rather than as a range."""
        return isinstance(getattr(self, name)[0], list)


class UncertaintyCfg(Config):
    """``uncertainty``: what one sample of ``cftlab claims`` draws besides the initial state (docs/claims.md).

    Every range is ``[low, high]``, drawn uniformly and independently from the sample's seed; ``scale`` stretches
    each range about its centre (the half-width times ``scale``) and the ranges ``initial.q`` and ``initial.qd``
    with them. ``nominal_ratio`` maps a key of ``robots.true`` to the range of nominal / true, drawn per robot
    (the nominal model's error); ``disturbance_phase`` is added to each axis's phase (rad); ``edge_weight``
    multiplies every intra-cluster a_ij and every b_i, and every group of inter-cluster edges from one cluster into
    one robot by one common factor (so Assumption 2's zero sums hold; signs and structure, so Assumption 1, are
    kept)."""

    scale: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 1.0
    nominal_ratio: dict[str, Pair] = Field(default_factory=dict)
    disturbance_phase: Pair = Field(default_factory=lambda: [0.0, 0.0])
    edge_weight: Pair = Field(default_factory=lambda: [1.0, 1.0])

    @model_validator(mode="after")
    def _ranges(self) -> UncertaintyCfg:
        for name, (lo, hi) in [*((f"nominal_ratio.{k}", v) for k, v in self.nominal_ratio.items()),
                               ("disturbance_phase", self.disturbance_phase), ("edge_weight", self.edge_weight)]:
            if lo > hi:
                raise RuleError(name, f"= [{lo}, {hi}]: expected [low, high] with low <= high")
            if name != "disturbance_phase":
                low = self.scaled(lo, hi)[0]
                if not low > 0:
                    raise RuleError(name, f"= [{lo}, {hi}] at scale = {self.scale:g} reaches {low:g}: expected a "
                                    "range above 0 (a ratio or weight of 0 or below removes a mass or an edge)")
        return self

    def scaled(self, lo: float, hi: float) -> tuple[float, float]:
        """``[low, high]`` stretched by ``scale`` about its centre."""
        c, w = (lo + hi) / 2, (hi - lo) / 2 * self.scale
        return c - w, c + w


class ControllerBase(Config):
    """The ``controller`` table's generic fields, those every controller has (``kind``; fields such as a sampling
    period belong here too). The selected kind's own keys sit beside them at the top level of the table and are
    validated by the kind's ``Config`` (:func:`controller_table`); the table of another kind may be given as a
    sub-table (``[controller.pd]``), validated by that kind's ``Config`` and used when the kind is switched to it.

    A validated table is an instance of a model made per kind (:func:`controller_model`) whose fields are the
    kind's ``Config`` fields, these generic fields and the other kinds' sub-tables; :meth:`kind_config` gives the
    kind's own ``Config``."""

    kind: str = "hfna"
    period: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None   # s: sampled-data control (§13)
    delay: bool = False   # one period of computation delay (with a period)

    sub_tables: ClassVar[tuple[str, ...]] = ()   # the other kinds' tables (fields of a kind's model)

    @model_serializer(mode="wrap")
    def _dump(self, handler: Any, info: Any) -> dict[str, Any]:
        """The kind's own keys in full; another kind's sub-table with the keys given only (none: left out), so
        that a stored scenario says what was written, and a kind switch knows which keys were set."""
        out = handler(self)
        if not isinstance(out, dict):
            return out
        for tab in self.sub_tables:
            if tab in out:
                sub = getattr(self, tab).model_dump(mode=info.mode, exclude_unset=True, exclude_none=info.exclude_none)
                if sub:
                    out[tab] = sub
                else:
                    del out[tab]
        return out

    def kind_config(self) -> Config | None:
        """The selected kind's own table.

        Returns
        -------
        Config or None
            The top-level keys other than the generic ones, as the kind's ``Config`` (validated again, so a value
            that ``config/build.py`` resolved, such as ``adapt_start = "Te"``, is the resolved one); None for a kind
            registered without a ``Config``.
        """
        cfg = registry.CONTROLLERS[self.kind].config
        if cfg is None:
            return None
        return cfg.model_validate({k: getattr(self, k) for k in cfg.model_fields})

    def __getattr__(self, name: str) -> Any:
        # ``controller.<table>`` of the selected kind is its own table (config/build.py reads it so)
        spec = registry.CONTROLLERS.get(self.__dict__.get("kind", ""))
        if spec is not None and spec.config is not None and name == spec.table:
            return self.kind_config()
        return super().__getattr__(name)  # type: ignore[misc]


_MODELS: dict[tuple[int, str], type] = {}


def controller_model(kind: str) -> type:
    """The model of a ``controller`` table of ``kind`` for the kinds registered now (cached per registry version).

    Parameters
    ----------
    kind : str
        A registered controller kind.

    Returns
    -------
    type
        A subclass of :class:`ControllerBase` and of the kind's ``Config``: the kind's fields, the generic fields
        and one sub-table field per other registered table (its ``Config``, its defaults), named by the table.
    """
    key = (registry.version(), kind)
    if key in _MODELS:
        return _MODELS[key]
    spec = registry.CONTROLLERS[kind]
    own = spec.config
    bases: tuple[type, ...] = (ControllerBase, own) if own is not None else (ControllerBase,)
    taken = set(ControllerBase.model_fields) | set(own.model_fields if own is not None else ())
    subs: dict[str, Any] = {}
    for other in registry.CONTROLLERS.values():
        tab = other.table
        if tab and other.config is not None and tab != spec.table and tab not in taken and tab not in subs:
            subs[tab] = (other.config, Field(default_factory=other.config))
    name = "Controller_" + "".join(ch if ch.isalnum() else "_" for ch in kind)
    model = create_model(name, __base__=bases, **subs)
    model.sub_tables = tuple(subs)
    model.__doc__ = f"The controller table of kind {kind!r}."
    _MODELS[key] = model
    return model


def _kind_keys(spec: Any) -> set[str]:
    return set(spec.config.model_fields) if spec.config is not None else set()


def controller_table(v: Any) -> Any:
    """Validate a ``controller`` table (the validator of the scenario's ``controller`` field).

    Parameters
    ----------
    v : dict or ControllerBase
        The raw table: ``kind``, the generic fields, the kind's own keys (at the top level, or in its sub-table
        ``[controller.<table>]``, not both) and other kinds' sub-tables; or a validated table.

    Returns
    -------
    ControllerBase
        An instance of :func:`controller_model` of its kind.

    Raises
    ------
    RuleError
        An unknown kind; a top-level key that is not the kind's (naming the key, the kind and the kind whose key it
        is); a key given both at the top level and in the kind's sub-table.
    pydantic.ValidationError
        A value that breaks the kind's ``Config`` (keys from the kind's sub-table are located in it).
    """
    if isinstance(v, ControllerBase):
        if type(v) is controller_model(v.kind):
            return v
        v = v.model_dump()
    if not isinstance(v, dict):
        raise RuleError("<table>", f"= {v!r}: expected a table")
    kind = v.get("kind", ControllerBase.model_fields["kind"].default)
    if not isinstance(kind, str) or kind not in registry.CONTROLLERS:
        raise RuleError("kind", f"= {kind!r}: unknown controller (known: {', '.join(registry.CONTROLLERS)})")
    spec = registry.CONTROLLERS[kind]
    model = controller_model(kind)
    data = dict(v)
    moved: set[str] = set()
    tab = spec.table
    if tab and tab not in model.model_fields and isinstance(data.get(tab), dict):
        sub = data.pop(tab)
        for k, x in sub.items():
            if k in data:
                raise RuleError(f"{tab}.{k}", f"is given twice, as controller.{k} and controller.{tab}.{k}; "
                                "give it once")
            data[k] = x
        moved = set(sub)
    for k in data:
        if k not in model.model_fields:
            where = f"{tab}.{k}" if k in moved else k
            keys = ", ".join(spec.config.model_fields) if spec.config is not None else "none"
            owners = [s for s in registry.CONTROLLERS.values() if s.table and k in _kind_keys(s)]
            hint = (f"; it is a key of {owners[0].kind!r}: put it in [controller.{owners[0].table}]" if owners else "")
            raise RuleError(where, f"= {_short(data[k])}: unknown key (not one of the keys of controller.kind = "
                            f"{kind!r}: {keys}){hint}")
    if not moved:
        return model.model_validate(data)
    try:
        return model.model_validate(data)
    except ValidationError as exc:   # name the keys where they were written: controller.<table>.<key>
        raise _relocated(exc, tab, moved) from None


def _relocated(exc: ValidationError, tab: str, moved: set[str]) -> ValidationError:
    """``exc`` with the keys that came from the kind's sub-table ``tab`` located in it."""
    errs = []
    for e in exc.errors(include_url=False):
        loc = tuple(e["loc"])
        err = e.get("ctx", {}).get("error") if isinstance(e.get("ctx"), dict) else None
        if loc and str(loc[0]) in moved:
            loc = (tab, *loc)
        elif not loc and isinstance(err, RuleError) and err.key.split(".")[0] in moved:
            e = {**e, "ctx": {**e["ctx"], "error": RuleError(f"{tab}.{err.key}", err.message)}}
        errs.append({"type": e["type"], "loc": loc, "input": e.get("input"),
                     **({"ctx": e["ctx"]} if "ctx" in e else {})})
    return ValidationError.from_exception_data(exc.title, errs)  # type: ignore[arg-type]


def switch_controller(table: dict[str, Any], kind: str) -> dict[str, Any]:
    """A raw ``controller`` table switched to another kind, losing nothing (``--set controller.kind=...``,
    ``with_overrides({"controller.kind": ...})``, :func:`cftlab.robustness.robustness_study`).

    The old kind's own keys move into its sub-table ``[controller.<its table>]``; the new kind's keys come from its
    sub-table when given there, and otherwise from the old kind's keys of the same name (``beta``, ``sign``,
    ``boundary_layer`` of HFNA for ``ntsm``). Kinds that share a table (``hfna``, ``ft-no-compensation``,
    ``smc-sign``) keep it.

    Parameters
    ----------
    table : dict
        The raw table (as read from TOML or dumped by ``to_dict``); not modified.
    kind : str
        The new kind. An unknown kind only replaces ``kind`` (the schema then names it).

    Returns
    -------
    dict
        The switched table.
    """
    old = table.get("kind", ControllerBase.model_fields["kind"].default)
    a, b = registry.CONTROLLERS.get(old), registry.CONTROLLERS.get(kind)
    if old == kind or a is None or b is None or a.config is None or (a.table is not None and a.table == b.table):
        return {**table, "kind": kind}
    generic = set(ControllerBase.model_fields)
    tables = {s.table for s in registry.CONTROLLERS.values() if s.table}
    mine = {k: x for k, x in table.items() if k not in generic and not (k in tables and isinstance(x, dict)
                                                                         and k not in _kind_keys(a))}
    out = {k: x for k, x in table.items() if k not in mine}
    if a.table:
        prev = out.get(a.table)
        out[a.table] = {**(prev if isinstance(prev, dict) else {}), **mine}
    given = out.get(b.table, {}) if b.table else {}
    given = given if isinstance(given, dict) else {}
    for k, x in mine.items():
        if k in _kind_keys(b) and k not in given:
            out[k] = x
    out["kind"] = kind
    return out


def _short(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


class RobotsBase(Config):
    """``robots``: the registered model, g, and the ``true`` and ``nominal`` parameter tables, each validated by
    the model's own ``Config``."""

    model: str = "two_link"
    g: Finite = 9.8
    true: Any
    nominal: Any

    @field_validator("model")
    @classmethod
    def _model(cls, v: str) -> str:
        if v not in registry.ROBOTS:
            raise ValueError(f"= {v!r}: unknown robot model (known: {', '.join(registry.ROBOTS)})")
        return v

    @field_validator("true", "nominal")
    @classmethod
    def _table(cls, v: Any, info: ValidationInfo) -> Any:
        robot = registry.ROBOTS.get(info.data.get("model", "two_link"))
        if robot is None:
            return v
        if isinstance(v, robot.Config):
            return v
        try:
            return robot.Config.model_validate(v)
        except ValidationError as exc:
            e = exc.errors(include_url=False)[0]
            key = ".".join(str(p) for p in e["loc"]) or "<table>"
            if e["type"] == "missing":
                raise RuleError(key, "required key is missing") from None
            if e["type"] == "extra_forbidden":
                raise RuleError(key, f"= {e.get('input')!r}: unknown key (not part of the "
                                f"{info.data.get('model')} table)") from None
            err = e.get("ctx", {}).get("error")
            if isinstance(err, RuleError):
                raise RuleError(f"{key}.{err.key}" if key != "<table>" else err.key, err.message) from None
            raise RuleError(key, f"= {e.get('input')!r}: {e['msg']}") from None


class ScenarioBase(Config):
    """Fields and cross-table rules common to every schema version."""

    name: str = "unnamed"
    description: str = ""
    plugins: list[str] = Field(default_factory=list)  # modules imported first: they register their own parts
    simulation: SimulationCfg = Field(default_factory=SimulationCfg)
    graph: GraphCfg
    formation: FormationCfg
    disturbance: DisturbanceConfig = Field(default_factory=DisturbanceConfig)
    actuator: ActuatorConfig = Field(default_factory=ActuatorConfig)
    observer: ObserverConfig = Field(default_factory=ObserverConfig)
    sensors: SensorsConfig = Field(default_factory=SensorsConfig)   # encoders of a sampled controller (§13)
    initial: InitialCfg = Field(default_factory=InitialCfg)
    events: list[event_config] = Field(default_factory=list)   # type: ignore[valid-type]
    uncertainty: UncertaintyCfg | None = None   # cftlab claims: the sample distribution (None: initial state only)

    _source: str = PrivateAttr(default="<memory>")
    _allow_python: bool | None = PrivateAttr(default=False)
    _base_dir: str | None = PrivateAttr(default=None)   # the scenario file's folder: plugins are found there first

    @property
    def dof(self) -> int:
        return int(registry.ROBOTS[self.robots.model].dof_of(self.robots.true))  # type: ignore[attr-defined]

    def cross_check(self) -> list[tuple[str, str]]:
        """Rules spanning tables: ``[(key, message)]`` of the first violation (empty when valid)."""
        g = self.graph
        N, base = g.n_robots, g.index_base
        for k, c in enumerate(g.clusters):
            if not c:
                return [(f"graph.clusters.{k}", f"cluster {k + base} is empty; every cluster needs a robot")]
        leaders = self.leaders  # type: ignore[attr-defined]
        if len(leaders) != len(g.clusters):
            return [("leaders", f"{len(leaders)} leaders given for {len(g.clusters)} clusters; "
                     "expected one leader per cluster")]
        d = self.dof
        off = self.formation.offsets
        if len(off) != N:
            return [("formation.offsets", f"{len(off)} offsets given for graph.n_robots = {N}; "
                     "expected one offset per robot")]
        for i, o in enumerate(off):
            if len(o) != d:
                return [(f"formation.offsets.{i}", f"= {o}: expected d = {d} values (one per joint of "
                         f"robots.model = {self.robots.model!r})")]  # type: ignore[attr-defined]
        robot = registry.ROBOTS[self.robots.model]  # type: ignore[attr-defined]
        d_nom = robot.dof_of(self.robots.nominal)  # type: ignore[attr-defined]
        if d_nom != d:
            return [("robots.nominal", f"describes d = {d_nom} joints; robots.true has d = {d}")]
        for which in ("true", "nominal"):
            tab = getattr(self.robots, which)  # type: ignore[attr-defined]
            shared = getattr(type(tab), "shared_keys", ())
            for key, v in tab.model_dump().items():
                if key not in shared and isinstance(v, list) and len(v) not in (1, N):
                    return [(f"robots.{which}.{key}", f"{len(v)} values given; expected 1 or graph.n_robots = {N}")]
        dist = self.disturbance
        if dist.kind != "none":
            for name in ("amplitude", "omega", "phase"):
                v = getattr(dist, name)
                if len(v) != d:
                    return [(f"disturbance.{name}", f"= {v}: expected d = {d} values (one per joint of robots.model = "
                             f"{self.robots.model!r}); set disturbance.{name} with {d} values, leave it out to get "  # type: ignore[attr-defined]
                             f"the default for {d} joints, or set disturbance.kind = \"none\"")]
        ini = self.initial  # type: ignore[attr-defined]
        if ini.q_center is not None:
            if ini.explicit("q"):
                return [("initial.q_center", "is given with explicit initial.q rows; it shifts a seeded draw only")]
            if len(ini.q_center) != d:
                return [("initial.q_center", f"= {ini.q_center}: expected d = {d} values")]
        for name in ("q", "qd", "xhat", "vhat", "ahat"):
            rows = getattr(ini, name)
            if rows is None or (name in ("q", "qd") and not ini.explicit(name)):
                continue
            if len(rows) != N:
                return [(f"initial.{name}", f"{len(rows)} rows given for graph.n_robots = {N}; expected one row "
                         "per robot (or [low, high] for a seeded draw)" if name in ("q", "qd") else
                         f"{len(rows)} rows given for graph.n_robots = {N}; expected one row per robot")]
            for i, row in enumerate(rows):
                if len(row) != d:
                    return [(f"initial.{name}.{i}", f"= {row}: expected d = {d} values")]
        unc = self.uncertainty
        if unc is not None:
            true = self.robots.true.model_dump()  # type: ignore[attr-defined]
            for key in unc.nominal_ratio:
                v = true.get(key)
                if not (isinstance(v, list) and v and all(isinstance(x, int | float) for x in v)):
                    return [(f"uncertainty.nominal_ratio.{key}", f"is not a numeric per-robot key of robots.true "
                             f"(keys: {', '.join(k for k, x in true.items() if isinstance(x, list))})")]
        from ..model.events import check_events

        bad = check_events(self)
        if bad:
            return bad
        s = self.simulation
        from ..engine.tableau import n_steps

        if s.adaptive:  # dt is not used; records at k * record_every by dense output
            py = [k for k, lc in enumerate(self.leaders) if lc.kind == "python"]  # type: ignore[attr-defined]
            if py:
                return [(f"leaders.{py[0]}.kind", f"= 'python' is tabulated at the stage times of a fixed step; "
                         f"use a fixed-step integrator (rk4, heun, euler, rkcS), not simulation.integrator = "
                         f"{s.integrator!r}")]
            if s.max_step is not None and s.min_step >= s.max_step:
                return [("simulation.min_step", f"= {s.min_step}: expected < max_step = {s.max_step}")]
        for what, span in (("t_end", s.t_end), ("record_every", s.record_every)) if not s.adaptive else ():
            try:
                n_steps(span, s.dt, what)
            except Exception as exc:
                return [("simulation", str(exc))]
        if not s.adaptive and s.record_every < s.dt * (1 - 1e-9):
            return [("simulation.record_every", f"= {s.record_every}: expected >= dt = {s.dt}")]
        c = self.controller  # type: ignore[attr-defined]
        from ..model.sampling import Sampling, whole_steps

        for key, period in (("controller.period", c.period), ("observer.period", self.observer.period)):
            if period is None:
                continue
            if s.adaptive:
                return [(key, f"= {period:g}: a sampled layer needs a fixed-step integrator (its samples fall on "
                         f"steps); simulation.integrator = {s.integrator!r} adapts its step")]
            if whole_steps(period, s.dt) is None:
                return [(key, f"= {period:g}: expected a whole multiple of simulation.dt = {s.dt:g} (the samples "
                         "fall on steps)")]
        try:   # the sampling's own rules (delay and encoders need a period; one or d resolutions)
            Sampling(c.period, c.delay, self.observer.period, self.sensors, d)
        except RuleError as exc:
            return [(exc.key, exc.message)]
        if getattr(self.robots.nominal, "model", None) is not None:  # type: ignore[attr-defined]
            return [("robots.nominal.model", f"= {self.robots.nominal.model!r}: the controller's model is "  # type: ignore[attr-defined]
                     "cftlab's own (only robots.true can be simulated by MuJoCo)")]
        if getattr(self.robots.true, "model", None) == "mujoco":  # type: ignore[attr-defined]
            if c.period is None:
                return [("robots.true.model", "= 'mujoco' steps MuJoCo between the controller's samples: set "
                         "controller.period (e.g. 0.001 for 1 kHz)")]
            if self.events:
                return [("events", "are not available with robots.true.model = 'mujoco' (their faults and noise act "
                         "inside cftlab's plant)")]
            ts = (self.robots.true.mujoco.timestep if self.robots.true.mujoco is not None  # type: ignore[attr-defined]
                  else 1e-3)
            if whole_steps(s.dt, ts) is None:
                return [("robots.true.mujoco.timestep", f"= {ts:g}: expected a divisor of simulation.dt = {s.dt:g} "
                         "(MuJoCo steps a whole number of times per step of the engine)")]
        elif getattr(self.robots.true, "mujoco", None) is not None:  # type: ignore[attr-defined]
            return [("robots.true.mujoco", "is given but robots.true.model is not 'mujoco'")]
        if s.record_every > s.t_end * (1 + 1e-9):
            return [("simulation.record_every", f"= {s.record_every}: expected <= t_end = {s.t_end} (otherwise only "
                     "t = 0 is recorded)")]
        ratio = s.t_end / s.record_every
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
            return [("simulation.record_every", f"= {s.record_every}: expected a divisor of simulation.t_end = "
                     f"{s.t_end} (t_end / record_every = {ratio:.6g} is not a whole number, so the last record "
                     "would not be at t_end and the final metrics would describe an earlier time)")]
        return []


_CACHE: dict[int, type] = {}


def scenario_model() -> type:
    """The pydantic model of a scenario for the kinds registered now."""
    v = registry.version()
    if v in _CACHE:
        return _CACHE[v]
    leader_types = tuple(cls.Config for cls in registry.LEADERS.values())
    union: Any = leader_types[0]
    for t in leader_types[1:]:
        union = union | t
    leader = Annotated[union, Field(discriminator="kind")] if len(leader_types) > 1 else union
    model = create_model("Scenario", __base__=ScenarioBase,
                         leaders=(Annotated[list[leader], Field(min_length=1)], ...),  # type: ignore[valid-type]
                         robots=(RobotsBase, ...),
                         controller=(Annotated[Any, BeforeValidator(controller_table)],
                                     Field(default_factory=lambda: controller_table({}))))
    model.__doc__ = "A complete, validated scenario (see scenarios/paper.toml for every key)."
    _CACHE[v] = model
    return model


def _scenario_methods() -> None:
    """Construction, serialisation and assembly methods of every scenario model (kept apart from the fields)."""
    from .build import build_system, sample_initial, topology, with_topology
    from .loader import apply_overrides, from_dict

    def from_dict_(cls: type, data: dict[str, Any], source: str = "<memory>", allow_python: bool | None = False,
                   base_dir: str | None = None) -> ScenarioBase:
        """Validate a raw mapping; raises :class:`~cftlab.errors.ScenarioError` naming the first problem.
        ``base_dir``: the folder where the modules the scenario names are looked for first."""
        return from_dict(data, source, allow_python, base_dir)

    def to_dict(self: ScenarioBase) -> dict[str, Any]:
        """The scenario as a plain mapping. Sub-tables of plugin controllers other than the chosen one are left
        out, and the chosen kind's module is listed in ``plugins``, so the text loads in a fresh process."""
        from .. import registry

        out = self.model_dump(mode="python", exclude_none=True)
        kind = out["controller"]["kind"]
        for spec in registry.CONTROLLERS.values():
            if spec.table and not spec.module.startswith("cftlab") and spec.kind != kind:
                out["controller"].pop(spec.table, None)
        from pathlib import Path

        from .loader import is_plugin_path

        mod = registry.CONTROLLERS[kind].module
        stems = {Path(p).stem for p in out["plugins"] if is_plugin_path(p)}
        if not mod.startswith("cftlab") and mod not in out["plugins"] and mod not in stems:
            out["plugins"] = [*out["plugins"], mod]
        return out

    def to_toml(self: ScenarioBase) -> str:
        """The fully resolved scenario as TOML text (stored in every result)."""
        import tomli_w

        return tomli_w.dumps(self.to_dict())

    def with_overrides(self: ScenarioBase, overrides: list[str] | dict[str, Any]) -> ScenarioBase:
        """A new scenario with ``key.path=value`` overrides applied and validated again."""
        return from_dict(apply_overrides(self.to_dict(), overrides), self._source, self._allow_python, self._base_dir)

    ScenarioBase.from_dict = classmethod(from_dict_)  # type: ignore[attr-defined]
    ScenarioBase.to_dict = to_dict  # type: ignore[attr-defined]
    ScenarioBase.to_toml = to_toml  # type: ignore[attr-defined]
    ScenarioBase.with_overrides = with_overrides  # type: ignore[attr-defined]
    ScenarioBase.source = property(lambda self: self._source)  # type: ignore[attr-defined]
    ScenarioBase.topology = topology  # type: ignore[attr-defined]
    ScenarioBase.with_topology = with_topology  # type: ignore[attr-defined]
    ScenarioBase.build = build_system  # type: ignore[attr-defined]
    ScenarioBase.sample_initial = sample_initial  # type: ignore[attr-defined]
