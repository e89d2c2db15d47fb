r"""Virtual leaders: one trajectory :math:`x_{0,k}(t)` per cluster (docs/model.md §5.4; Assumption 3).

Each kind's law writes :math:`\gamma_{0,k}=\mathrm{col}(x_0,v_0,a_0)` of its leaders into ``G[k]`` (shape (3, d))
at a time t; the kernel evaluates them at every stage time. Kinds:

* ``circle`` (d = 2): :math:`x_0=c+R\,\mathrm{col}(\cos(\omega t+\phi),\sin(\omega t+\phi))`;
* ``sinusoid``: :math:`x_{0,j}=o_j+A_j\sin(\omega_jt+\phi_j)` per joint;
* ``polynomial``: :math:`x_0=\sum_kc_kt^k`;
* ``python``: any ``module:function`` ``f(t) -> (x, v, a)``, tabulated at the fixed-step integrator's stage
  times :math:`(k+c_s)h` before the run, since a Python function cannot run inside the compiled loop.

Each leader reports a bound on its acceleration (Assumption 3, :math:`\|a_0\|\le\delta_0`) and on its jerk
(needed for exact convergence of the acceleration estimate, docs/model.md §6.5).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Sequence
from functools import cached_property
from typing import Annotated, Any, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from ..engine.part import Config, law
from ..errors import ConfigError, RuleError

__all__ = ["CircleLeaderCfg", "LeaderCfg", "LeaderSet", "PolynomialLeaderCfg", "PythonLeaderCfg",
           "SinusoidLeaderCfg"]

Finite = Annotated[float, Field(allow_inf_nan=False)]
PosFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Pair = Annotated[list[Finite], Field(min_length=2, max_length=2)]


class CircleLeaderCfg(Config):
    kind: Literal["circle"]
    radius: PosFloat
    omega: Finite
    phase: Finite = 0.0
    center: Pair = Field(default_factory=lambda: [0.0, 0.0])


class SinusoidLeaderCfg(Config):
    kind: Literal["sinusoid"]
    amplitude: list[Finite]
    omega: list[Finite]
    phase: list[Finite] | None = None
    offset: list[Finite] | None = None


class PolynomialLeaderCfg(Config):
    kind: Literal["polynomial"]
    coefficients: list[list[Finite]]


class PythonLeaderCfg(Config):
    kind: Literal["python"]
    target: str  # "module:function", f(t) -> (x, v, a)
    accel_bound: PosFloat | None = None


LeaderCfg = Annotated[CircleLeaderCfg | SinusoidLeaderCfg | PolynomialLeaderCfg | PythonLeaderCfg,
                      Field(discriminator="kind")]


# ----------------------------------------------------------------------------- laws
class CircleParams(NamedTuple):
    idx: NDArray[np.int64]       # cluster index of each circle leader
    radius: NDArray[np.float64]
    omega: NDArray[np.float64]
    phase: NDArray[np.float64]
    center: NDArray[np.float64]  # (n, 2)


@law
def circle(P, t, G):
    """Circle leaders into G[k] (3, 2)."""
    for j in range(P.idx.shape[0]):
        k = P.idx[j]
        th = P.omega[j] * t + P.phase[j]
        c = math.cos(th)
        s = math.sin(th)
        R = P.radius[j]
        w = P.omega[j]
        G[k, 0, 0] = P.center[j, 0] + R * c
        G[k, 0, 1] = P.center[j, 1] + R * s
        G[k, 1, 0] = -R * w * s
        G[k, 1, 1] = R * w * c
        G[k, 2, 0] = -R * w * w * c
        G[k, 2, 1] = -R * w * w * s


class SinusoidParams(NamedTuple):
    idx: NDArray[np.int64]
    amplitude: NDArray[np.float64]   # (n, d)
    omega: NDArray[np.float64]
    phase: NDArray[np.float64]
    offset: NDArray[np.float64]


@law
def sinusoid(P, t, G):
    """Per-joint sinusoid leaders into G[k] (3, d)."""
    for j in range(P.idx.shape[0]):
        k = P.idx[j]
        for a in range(P.amplitude.shape[1]):
            th = P.omega[j, a] * t + P.phase[j, a]
            A = P.amplitude[j, a]
            w = P.omega[j, a]
            s = math.sin(th)
            G[k, 0, a] = P.offset[j, a] + A * s
            G[k, 1, a] = A * w * math.cos(th)
            G[k, 2, a] = -A * w * w * s


class PolynomialParams(NamedTuple):
    idx: NDArray[np.int64]
    coef: NDArray[np.float64]   # (n, degree + 1, d), zero-padded


@law
def polynomial(P, t, G):
    """Polynomial leaders (Horner for x, v, a) into G[k]."""
    for j in range(P.idx.shape[0]):
        k = P.idx[j]
        for a in range(P.coef.shape[2]):
            G[k, 0, a] = _poly_d(P.coef, j, a, t, 0)
            G[k, 1, a] = _poly_d(P.coef, j, a, t, 1)
            G[k, 2, a] = _poly_d(P.coef, j, a, t, 2)


@law
def _poly_d(coef, j, a, t, order):
    """The ``order``-th derivative of one polynomial component at t (Horner)."""
    deg = coef.shape[1] - 1
    out = 0.0
    for p in range(deg, order - 1, -1):
        f = 1.0
        for r in range(order):
            f *= p - r
        out = out * t + f * coef[j, p, a]
    return out


class TableParams(NamedTuple):
    idx: NDArray[np.int64]
    table: NDArray[np.float64]   # (T, n, 3, d) at the times (k + c[j]) h, row k * len(c) + j
    h: float
    c: NDArray[np.float64]       # stage offsets in [0, 1), increasing, c[0] = 0


@law
def table(P, t, G):
    """Tabulated leaders (``python`` kind): the tabulated time nearest to t."""
    u = t / P.h
    k = int(math.floor(u + 1e-9))  # noqa: RUF046 (an int in numba and in Python alike)
    f = u - k
    m = P.c.shape[0]
    jb = 0
    best = abs(f)
    for j in range(1, m):
        dd = abs(f - P.c[j])
        if dd < best:
            best = dd
            jb = j
    if abs(1.0 - f) < best:  # nearer to the next step's start
        k += 1
        jb = 0
    j = min(max(k * m + jb, 0), P.table.shape[0] - 1)
    for q in range(P.idx.shape[0]):
        k = P.idx[q]
        for r in range(3):
            for a in range(P.table.shape[3]):
                G[k, r, a] = P.table[j, q, r, a]


class LeaderKind:
    """A leader kind: its ``Config`` (with ``kind: Literal[...]``), its ``law(P, t, G)`` writing the leaders of
    this kind into ``G[k]``, and how its parameters are stacked over the leaders of a scenario.
    Register a new kind with :func:`cftlab.register_leader`."""

    kind: str
    Config: type
    law: Any

    @classmethod
    def check(cls, key: str, cfg: Any, dof: int) -> None:
        """Raise :class:`RuleError` (``key`` relative to ``leaders``) if ``cfg`` does not fit d = ``dof``."""

    @classmethod
    def params(cls, idx: NDArray[np.int64], cfgs: list[Any], dof: int) -> Any:
        raise NotImplementedError

    @classmethod
    def accel_bound(cls, cfg: Any, dof: int) -> float | None:
        """A closed-form bound on the acceleration, or None (then it is sampled)."""
        return None


class CircleLeader(LeaderKind):
    kind = "circle"
    Config = CircleLeaderCfg
    law = circle

    @classmethod
    def check(cls, key: str, cfg: Any, dof: int) -> None:
        if dof != 2:
            raise RuleError(f"{key}.kind", f"= 'circle': a circle leader needs d = 2 joints, the robots have {dof}")

    @classmethod
    def params(cls, idx: NDArray[np.int64], cfgs: list[Any], dof: int) -> CircleParams:
        return CircleParams(idx, np.array([c.radius for c in cfgs]), np.array([c.omega for c in cfgs]),
                            np.array([c.phase for c in cfgs]), np.array([c.center for c in cfgs], float))

    @classmethod
    def accel_bound(cls, cfg: Any, dof: int) -> float:
        return cfg.radius * cfg.omega**2


class SinusoidLeader(LeaderKind):
    kind = "sinusoid"
    Config = SinusoidLeaderCfg
    law = sinusoid

    @classmethod
    def check(cls, key: str, cfg: Any, dof: int) -> None:
        for name in ("amplitude", "omega", "phase", "offset"):
            v = getattr(cfg, name)
            if v is not None and len(v) not in (1, dof):
                raise RuleError(f"{key}.{name}", f"{len(v)} values given; expected 1 or d = {dof}")

    @staticmethod
    def _col(cfgs: list[Any], name: str, dof: int) -> NDArray[np.float64]:
        return np.array([np.broadcast_to(np.asarray(getattr(c, name) if getattr(c, name) is not None else 0.0,
                                                    float), (dof,)) for c in cfgs])

    @classmethod
    def params(cls, idx: NDArray[np.int64], cfgs: list[Any], dof: int) -> SinusoidParams:
        return SinusoidParams(idx, *(cls._col(cfgs, n, dof) for n in ("amplitude", "omega", "phase", "offset")))

    @classmethod
    def accel_bound(cls, cfg: Any, dof: int) -> float:
        A = np.broadcast_to(np.asarray(cfg.amplitude, float), (dof,))
        w = np.broadcast_to(np.asarray(cfg.omega, float), (dof,))
        return float(np.linalg.norm(A * w**2))


class PolynomialLeader(LeaderKind):
    kind = "polynomial"
    Config = PolynomialLeaderCfg
    law = polynomial

    @classmethod
    def check(cls, key: str, cfg: Any, dof: int) -> None:
        co = cfg.coefficients
        if not co or any(len(row) != dof for row in co):
            raise RuleError(f"{key}.coefficients", f"expected rows of d = {dof} values (one row per power of t)")

    @classmethod
    def params(cls, idx: NDArray[np.int64], cfgs: list[Any], dof: int) -> PolynomialParams:
        deg = max(len(c.coefficients) for c in cfgs)
        co = np.zeros((len(cfgs), max(deg, 3), dof))
        for j, c in enumerate(cfgs):
            co[j, :len(c.coefficients)] = np.asarray(c.coefficients, float)
        return PolynomialParams(idx, co)


class PythonLeader(LeaderKind):
    """``module:function`` leaders, tabulated before a run (see :meth:`LeaderSet.tabulate`)."""

    kind = "python"
    Config = PythonLeaderCfg
    law = table

    @classmethod
    def check(cls, key: str, cfg: Any, dof: int) -> None:
        resolve_target(key, cfg.target)

    @classmethod
    def accel_bound(cls, cfg: Any, dof: int) -> float | None:
        return cfg.accel_bound


def resolve_target(key: str, target: str) -> Callable[[float], Any]:
    """Import ``module:function``; a RuleError names the key otherwise."""
    mod, _, fn = target.partition(":")
    if not fn:
        raise RuleError(f"{key}.target", f"= {target!r}: expected 'module:function'")
    try:
        func = getattr(importlib.import_module(mod), fn)
    except Exception as exc:
        raise RuleError(f"{key}.target", f"= {target!r}: cannot import ({type(exc).__name__}: {exc})") from None
    if not callable(func):
        raise RuleError(f"{key}.target", f"= {target!r}: not callable")
    return func


class LeaderSet:
    """The K leaders of a scenario (leader k drives cluster k), grouped by kind for the kernel.

    Parameters
    ----------
    configs : sequence of leader configurations (``[[leaders]]`` tables)
    dof : int
        Joints d of the robots.
    """

    def __init__(self, configs: Sequence[Any], dof: int) -> None:
        from ..registry import LEADERS

        if not configs:
            raise ConfigError("leaders: at least one leader is required")
        self.configs = list(configs)
        self.dim = dof
        self.K = len(configs)
        self._funcs: dict[int, Callable[[float], Any]] = {}
        groups: dict[str, list[int]] = {}
        for k, c in enumerate(self.configs):
            if c.kind not in LEADERS:
                raise RuleError(f"{k}.kind", f"= {c.kind!r}: unknown leader kind (known: {', '.join(LEADERS)})")
            LEADERS[c.kind].check(str(k), c, dof)
            groups.setdefault(c.kind, []).append(k)
            if c.kind == "python":
                self._funcs[k] = resolve_target(str(k), c.target)
        self.groups = groups
        self.kind_classes = [LEADERS[k] for k in groups]
        self._table_h: float | None = None
        self._table_T = 0.0
        self._table_c = np.zeros(1)

    def __len__(self) -> int:
        return self.K

    @property
    def has_table(self) -> bool:
        return "python" in self.groups

    def tabulate(self, t_end: float, h: float, stages: Sequence[float] | None = None) -> None:
        """Evaluate the ``python`` leaders at the times ``(k + c) h``, k = 0..t_end/h, for every stage offset
        c in [0, 1) of ``stages`` (a fixed-step method's c; default: the last ones, else 0), before a run."""
        if not self.has_table:
            return
        if stages is not None:
            cs = sorted({round(float(c) % 1.0, 15) for c in stages} | {0.0})
            self._table_c = np.asarray([c for c in cs if c < 1.0], dtype=float)
        c = self._table_c
        ts = (h * (np.arange(round(t_end / h) + 1)[:, None] + c[None, :])).reshape(-1)
        idx = self.groups["python"]
        tab = np.empty((len(ts), len(idx), 3, self.dim))
        for q, k in enumerate(idx):
            func = self._funcs[k]
            for j, t in enumerate(ts):
                try:
                    out = func(float(t))
                except Exception as exc:  # a user function: report, do not crash
                    raise RuleError(f"{k}.target", f"= {self.configs[k].target!r} raised {type(exc).__name__} at "
                                    f"t = {t:.6g}: {exc}") from None
                try:
                    arr = np.asarray(out, dtype=float)
                except (TypeError, ValueError):
                    arr = np.empty(0)
                if arr.shape != (3, self.dim):
                    raise RuleError(f"{k}.target", f"= {self.configs[k].target!r} returned shape "
                                    f"{np.shape(arr) if arr.size else 'ragged'} at t = {t:.6g}; expected (x, v, a) "
                                    f"of {self.dim} values each")
                if not np.all(np.isfinite(arr)):
                    raise RuleError(f"{k}.target", f"= {self.configs[k].target!r} returned a non-finite value at "
                                    f"t = {t:.6g}")
                tab[j, q] = arr
        self._table = tab
        self._table_h = h
        self._table_T = t_end

    def params(self) -> tuple[Any, ...]:
        """One NamedTuple per kind present, in the order of :attr:`groups`."""
        out = []
        for cls, (kind, idx) in zip(self.kind_classes, self.groups.items(), strict=True):
            ix = np.asarray(idx, dtype=np.int64)
            if kind == "python":
                if self._table_h is None:
                    raise ConfigError("leaders: the python leaders were not tabulated (LeaderSet.tabulate)")
                out.append(TableParams(ix, self._table, float(self._table_h), self._table_c))
            else:
                out.append(cls.params(ix, [self.configs[k] for k in idx], self.dim))
        return tuple(out)

    def laws(self) -> list[Any]:
        return [cls.law for cls in self.kind_classes]

    @cached_property
    def _many(self) -> Any:
        """The leaders' laws in sequence over many times (:func:`cftlab.engine.evals.leaders_many`)."""
        from ..engine import compose, evals

        return compose.compose(evals, {"leaders_at": compose.sequence(self.laws())}, "leaders")

    def gamma_many(self, ts: NDArray[np.float64]) -> NDArray[np.float64]:
        """:math:`\\gamma_{0,k}(t)` at many times, shape ``(T, K, 3, d)``, from the same compiled laws."""
        ts = np.ascontiguousarray(np.atleast_1d(np.asarray(ts, dtype=float)))
        if self.has_table and (self._table_h is None or ts.max(initial=0.0) > self._table_T + 1e-12):
            self.tabulate(float(ts.max(initial=0.0)), 1e-3 if self._table_h is None else self._table_h)
        G = np.zeros((len(ts), self.K, 3, self.dim))
        self._many.leaders_many(self.params(), ts, G)
        return G

    def gamma(self, t: float) -> NDArray[np.float64]:
        """Stacked ``col(x0, v0, a0)`` of shape ``(K, 3, d)``."""
        return self.gamma_many(np.array([t]))[0]

    def acceleration_bounds(self, t_end: float = 15.0) -> NDArray[np.float64]:
        """:math:`\\delta_0\\ge\\sup\\|a_0(t)\\|` per leader (Assumption 3): closed form where the kind has one,
        else sampled on ``[0, t_end]``."""
        from ..registry import LEADERS

        out = np.empty(self.K)
        sampled = None
        for k, c in enumerate(self.configs):
            bound = LEADERS[c.kind].accel_bound(c, self.dim)
            if bound is None:
                if sampled is None:
                    sampled = np.linalg.norm(self.gamma_many(np.linspace(0.0, t_end, 3001))[:, :, 2], axis=-1).max(0)
                bound = float(sampled[k])
            out[k] = bound
        return out


def register(registry: Any) -> None:
    for cls in (CircleLeader, SinusoidLeader, PolynomialLeader, PythonLeader):
        registry.register_leader(cls)
