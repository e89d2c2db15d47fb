"""Fixed-step explicit integrators with decimated recording (RK4 default, Heun, Euler).

Time points are computed as ``t0 + k*dt`` (no accumulated round-off). Every step's state is checked
for NaN/Inf; the first non-finite step calls ``on_nonfinite(t, x)``, which must raise.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError

__all__ = ["METHODS", "integrate", "n_steps"]

Arr = NDArray[np.float64]
Method = Literal["rk4", "heun", "euler"]
METHODS = ("rk4", "heun", "euler")
ORDER = {"rk4": 4, "heun": 2, "euler": 1}


def n_steps(span: float, dt: float, what: str = "t_end") -> int:
    """Number of steps of size ``dt`` in ``span``; raises unless ``span`` is a multiple of ``dt``."""
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt = {dt}: expected a positive step")
    if not (math.isfinite(span) and span >= 0):
        raise ConfigError(f"{what} = {span}: expected a non-negative duration")
    k = round(span / dt)
    if abs(k * dt - span) > 1e-9 * max(1.0, span):
        raise ConfigError(f"{what} = {span}: expected a whole multiple of dt = {dt}")
    return int(k)


def _step(f: Callable[[float, Arr], Arr], method: str, t: float, x: Arr, h: float) -> Arr:
    if method == "rk4":
        k1 = f(t, x)
        k2 = f(t + h / 2, x + (h / 2) * k1)
        k3 = f(t + h / 2, x + (h / 2) * k2)
        k4 = f(t + h, x + h * k3)
        return x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    if method == "heun":
        k1 = f(t, x)
        k2 = f(t + h, x + h * k1)
        return x + (h / 2) * (k1 + k2)
    if method == "euler":
        return x + h * f(t, x)
    raise ConfigError(f"integrator = {method!r}: expected one of {', '.join(METHODS)}")


def integrate(f: Callable[[float, Arr], Arr], x0: Arr, t_end: float, dt: float, *,
              method: Method = "rk4", t0: float = 0.0, record_every: float | None = None,
              on_record: Callable[[int, float, Arr], None] | None = None,
              progress: Callable[[float], None] | None = None,
              on_nonfinite: Callable[[float, Arr], Exception] | None = None) -> tuple[Arr, Arr]:
    """Integrate ``x' = f(t, x)`` from ``t0`` to ``t_end`` with a fixed step.

    Parameters
    ----------
    f : callable
        Right-hand side, vectorised over any leading axes of ``x``.
    x0 : ndarray
        Initial state (any shape).
    t_end, dt : float
        Final time and step; ``t_end - t0`` must be a multiple of ``dt``.
    method : {"rk4", "heun", "euler"}
    record_every : float, optional
        Recording period (a multiple of ``dt``); default: every step.
    on_record : callable, optional
        ``on_record(k, t, x)`` for every recorded point ``k`` (streaming); when given, nothing is
        accumulated and the returned arrays are empty.
    progress : callable, optional
        ``progress(t)`` called about 200 times per run.
    on_nonfinite : callable, optional
        Builds the exception raised at the first non-finite state (default: a generic one).

    Returns
    -------
    ts, xs : ndarray
        Recorded times and states (``xs`` has shape ``(n_rec, *x0.shape)``).
    """
    if method not in METHODS:
        raise ConfigError(f"integrator = {method!r}: expected one of {', '.join(METHODS)}")
    n = n_steps(t_end - t0, dt)
    stride = 1 if record_every is None else n_steps(record_every, dt, "record_every")
    if stride < 1:
        raise ConfigError(f"record_every = {record_every}: expected at least one step dt = {dt}")
    x = np.array(x0, dtype=float, copy=True)
    ts: list[float] = []
    xs: list[Arr] = []
    k_rec = 0

    def record(t: float, x: Arr) -> None:
        nonlocal k_rec
        if on_record is not None:
            on_record(k_rec, t, x)
        else:
            ts.append(t)
            xs.append(x.copy())
        k_rec += 1

    def fail(t: float, x: Arr) -> Exception:
        if on_nonfinite is not None:
            return on_nonfinite(t, x)
        return FloatingPointError(f"non-finite state at t = {t:.6g}")

    if not np.all(np.isfinite(x)):
        raise fail(t0, x)
    record(t0, x)
    tick = max(1, n // 200)
    for k in range(1, n + 1):
        t_prev = t0 + (k - 1) * dt
        with np.errstate(all="ignore"):
            x = _step(f, method, t_prev, x, dt)
        t = t0 + k * dt
        if not np.isfinite(x).all():
            raise fail(t, x)
        if k % stride == 0:
            record(t, x)
        if progress is not None and (k % tick == 0 or k == n):
            progress(t)
    if on_record is not None:
        return np.empty(0), np.empty((0, *x.shape))
    return np.asarray(ts), np.stack(xs)
