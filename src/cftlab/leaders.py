"""Virtual leader trajectories (spec §5, §9.3; Assumption 3).

Each leader returns ``(x0, v0, a0)`` of shape ``(d,)`` at a time ``t`` and reports a bound on its
acceleration (Assumption 3, ``||a_0|| <= delta_0``) and on its jerk (needed for exact convergence
of the acceleration estimate, spec §6.5).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError

__all__ = ["CallableLeader", "CircleLeader", "Leader", "LeaderSet", "PolynomialLeader", "SinusoidLeader"]

State = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


class Leader:
    """Base class: a trajectory ``t -> (x, v, a)`` in R^d."""

    dim: int = 2

    def state(self, t: float) -> State:
        raise NotImplementedError

    def acceleration_bound(self, t_end: float | None = None) -> float:
        """``delta_0 >= sup ||a_0(t)||`` (Assumption 3); sampled on ``[0, t_end]`` where no closed form exists."""
        return _sampled_bound(lambda t: self.state(t)[2], t_end)

    def jerk_bound(self, t_end: float | None = None) -> float:
        """An estimate of ``sup ||da_0/dt||`` (finite differences on ``[0, t_end]``)."""
        h = 1e-5
        return _sampled_bound(lambda t: (self.state(t + h)[2] - self.state(t)[2]) / h, t_end)


def _sampled_bound(f: Callable[[float], NDArray[np.float64]], t_end: float | None) -> float:
    te = 15.0 if t_end is None else float(t_end)
    ts = np.linspace(0.0, te, 3001)
    return float(max(np.linalg.norm(f(float(t))) for t in ts))


class CircleLeader(Leader):
    r"""Circle ``x0 = c + R col(cos(w t + phi), sin(w t + phi))`` (spec §9.3).

    ``||a0|| = R w^2`` and ``||da0/dt|| = R |w|^3`` exactly.
    """

    def __init__(self, radius: float, omega: float, phase: float = 0.0,
                 center: Sequence[float] = (0.0, 0.0)) -> None:
        if not (math.isfinite(radius) and radius > 0):
            raise ConfigError(f"circle leader: radius = {radius}, expected > 0")
        if not math.isfinite(omega):
            raise ConfigError(f"circle leader: omega = {omega}, expected a finite number")
        self.radius, self.omega, self.phase = float(radius), float(omega), float(phase)
        self.center = np.asarray(center, dtype=float)
        if self.center.shape != (2,):
            raise ConfigError(f"circle leader: center = {center!r}, expected 2 numbers")

    def state(self, t: float) -> State:
        th = self.omega * t + self.phase
        c, s = math.cos(th), math.sin(th)
        R, w = self.radius, self.omega
        return (self.center + R * np.array([c, s]), R * w * np.array([-s, c]),
                -R * w * w * np.array([c, s]))

    def acceleration_bound(self, t_end: float | None = None) -> float:
        return self.radius * self.omega**2

    def jerk_bound(self, t_end: float | None = None) -> float:
        return self.radius * abs(self.omega) ** 3


class SinusoidLeader(Leader):
    """Per-axis sinusoid ``x0_k = offset_k + A_k sin(w_k t + phi_k)``; bound ``||(A_k w_k^2)_k||``."""

    def __init__(self, amplitude: ArrayLike, omega: ArrayLike, phase: ArrayLike = 0.0,
                 offset: ArrayLike = 0.0, dim: int | None = None) -> None:
        arrs = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, dtype=float))
                                     for a in (amplitude, omega, phase, offset)))
        if dim is not None and arrs[0].size == 1:
            arrs = [np.full(dim, a[0]) for a in arrs]
        self.amplitude, self.omega, self.phase, self.offset = arrs
        self.dim = self.amplitude.size
        for name, a in zip(("amplitude", "omega", "phase", "offset"), arrs, strict=True):
            if not np.all(np.isfinite(a)):
                raise ConfigError(f"sinusoid leader: {name} = {a.tolist()} is not finite")

    def state(self, t: float) -> State:
        th = self.omega * t + self.phase
        A, w = self.amplitude, self.omega
        return (self.offset + A * np.sin(th), A * w * np.cos(th), -A * w * w * np.sin(th))

    def acceleration_bound(self, t_end: float | None = None) -> float:
        return float(np.linalg.norm(self.amplitude * self.omega**2))

    def jerk_bound(self, t_end: float | None = None) -> float:
        return float(np.linalg.norm(self.amplitude * np.abs(self.omega) ** 3))


class PolynomialLeader(Leader):
    """Polynomial ``x0(t) = sum_k c_k t^k``; ``coefficients`` has shape ``(degree + 1, d)``.

    The acceleration of a polynomial of degree > 2 is unbounded; its bound is taken over ``[0, t_end]``.
    """

    def __init__(self, coefficients: ArrayLike) -> None:
        c = np.asarray(coefficients, dtype=float)
        if c.ndim != 2 or c.shape[0] < 1:
            raise ConfigError(f"polynomial leader: coefficients must have shape (degree+1, d), got {c.shape}")
        self.c = c
        self.dim = c.shape[1]
        k = np.arange(c.shape[0], dtype=float)
        self._dc = (k[1:, None] * c[1:])
        self._ddc = (k[2:, None] * (k[2:, None] - 1) * c[2:])

    @staticmethod
    def _eval(c: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        if c.shape[0] == 0:
            return np.zeros(c.shape[1])
        return ((t ** np.arange(c.shape[0]))[:, None] * c).sum(0)

    def state(self, t: float) -> State:
        d = self.dim
        return (self._eval(self.c, t),
                self._eval(self._dc, t) if self._dc.size else np.zeros(d),
                self._eval(self._ddc, t) if self._ddc.size else np.zeros(d))


class CallableLeader(Leader):
    """Any user function ``f(t) -> (x, v, a)``; bounds are given or sampled on ``[0, t_end]``."""

    def __init__(self, func: Callable[[float], tuple[ArrayLike, ArrayLike, ArrayLike]], dim: int = 2,
                 accel_bound: float | None = None) -> None:
        if not callable(func):
            raise ConfigError(f"callable leader: {func!r} is not callable")
        self.func, self.dim, self._bound = func, dim, accel_bound

    def state(self, t: float) -> State:
        x, v, a = self.func(t)
        out = tuple(np.asarray(u, dtype=float).reshape(self.dim) for u in (x, v, a))
        return out  # type: ignore[return-value]

    def acceleration_bound(self, t_end: float | None = None) -> float:
        return self._bound if self._bound is not None else super().acceleration_bound(t_end)


class LeaderSet:
    """The K virtual leaders of a scenario; ``state(t)`` stacks them to shape ``(K, d)``."""

    def __init__(self, leaders: Sequence[Leader]) -> None:
        if not leaders:
            raise ConfigError("leaders: at least one leader is required")
        dims = {ld.dim for ld in leaders}
        if len(dims) != 1:
            raise ConfigError(f"leaders: all leaders must have the same dimension, got {sorted(dims)}")
        self.leaders = list(leaders)
        self.dim = dims.pop()
        self._circles = all(type(ld) is CircleLeader for ld in self.leaders)
        if self._circles:
            self._R = np.array([ld.radius for ld in self.leaders])[:, None]
            self._w = np.array([ld.omega for ld in self.leaders])
            self._ph = np.array([ld.phase for ld in self.leaders])
            self._c = np.stack([ld.center for ld in self.leaders])

    def __len__(self) -> int:
        return len(self.leaders)

    def state(self, t: float) -> State:
        if self._circles:  # vectorised over leaders, same formulas as CircleLeader.state
            th = self._w * t + self._ph
            cs = np.stack([np.cos(th), np.sin(th)], -1)
            w = self._w[:, None]
            return (self._c + self._R * cs, self._R * w * (cs[:, ::-1] * [-1.0, 1.0]),
                    -self._R * w * w * cs)
        xs, vs, as_ = zip(*(ld.state(t) for ld in self.leaders), strict=True)
        return np.stack(xs), np.stack(vs), np.stack(as_)

    def gamma(self, t: float) -> NDArray[np.float64]:
        """Stacked ``gamma_{0,k} = col(x0, v0, a0)`` of shape ``(K, 3, d)`` (paper eq. (7))."""
        if self._circles:
            th = self._w * t + self._ph
            c, s = np.cos(th), np.sin(th)
            out = np.empty((len(self.leaders), 3, 2))
            Rw = self._R[:, 0] * self._w
            out[:, 0, 0] = self._c[:, 0] + self._R[:, 0] * c
            out[:, 0, 1] = self._c[:, 1] + self._R[:, 0] * s
            out[:, 1, 0] = -Rw * s
            out[:, 1, 1] = Rw * c
            out[:, 2, 0] = -Rw * self._w * c
            out[:, 2, 1] = -Rw * self._w * s
            return out
        return np.stack(self.state(t), axis=1)

    def gamma_many(self, ts: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`gamma` at many times, shape ``(T, K, 3, d)`` (vectorised for circles)."""
        ts = np.asarray(ts, dtype=float)
        if not self._circles:
            return np.stack([self.gamma(float(t)) for t in ts])
        th = ts[:, None] * self._w + self._ph          # (T, K)
        c, s = np.cos(th), np.sin(th)
        R, w = self._R[:, 0], self._w
        out = np.empty((len(ts), len(self.leaders), 3, 2))
        out[:, :, 0, 0] = self._c[:, 0] + R * c
        out[:, :, 0, 1] = self._c[:, 1] + R * s
        out[:, :, 1, 0] = -(R * w) * s
        out[:, :, 1, 1] = (R * w) * c
        out[:, :, 2, 0] = -(R * w) * w * c
        out[:, :, 2, 1] = -(R * w) * w * s
        return out

    def acceleration_bounds(self, t_end: float | None = None) -> NDArray[np.float64]:
        return np.array([ld.acceleration_bound(t_end) for ld in self.leaders])
