r"""Gaussian RBF network :math:`\hat g(z)=\hat K^{\mathsf T}\varphi(z)` (paper eq. (4), docs/model.md §4).

:math:`\varphi_j(z)=\exp(-\|z-\rho_j\|^2/(2\iota_j^2))` (``form="half"``, default) or
:math:`\exp(-\|z-\rho_j\|^2/\iota_j^2)` (``form="full"``), with the input :math:`z=\mathrm{col}(q,\dot q)` of size
2d. The centres are a diagonal grid :math:`\rho_j=c_j\mathbf 1` with :math:`c_j` evenly spaced in
``center_range`` (the paper's choice); the Haykin width rule :math:`\iota=d_{\max}/\sqrt{2m}` is
``width = "haykin"``.

Input normalisation (docs/model.md §4): the network sees :math:`u_k=(z_k-o_k)/w_k` with a centre :math:`o` and a
half-range :math:`w` per input (``input_center``, ``input_scale``; default 0 and 1, the paper's network). With
``input_scale = "joint_limits"`` the scenario sets :math:`o` to the middle of each joint's range and :math:`w` to
its half-range for :math:`q`, and :math:`o=0`, :math:`w` = the velocity limit for :math:`\dot q`: centres and
widths are then in units of each joint's range, which arms with unequal joints (URDF arms) need.

For an evenly spaced diagonal grid with one width the exponents are a quadratic sequence in j, so the law
computes :math:`\varphi_{j+1}=\varphi_j\rho_j`, :math:`\rho_{j+1}=\rho_jQ` with two ``exp`` instead of m
(falls back to the direct form where the first or last exponent would underflow).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from ...engine.part import Config, law
from ...errors import RuleError

__all__ = ["RBFConfig", "RBFNetwork", "RBFParams", "features"]

Pair = Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=2, max_length=2)]


class RBFConfig(Config):
    """Neurons, centre range, width and form of the network."""

    n_neurons: Annotated[int, Field(gt=0)] = 10
    center_range: Pair = Field(default_factory=lambda: [-2 * math.pi, 2 * math.pi])
    width: Annotated[float, Field(gt=0, allow_inf_nan=False)] | Literal["haykin"] = 20.0
    form: Literal["half", "full"] = "half"
    input_center: list[Annotated[float, Field(allow_inf_nan=False)]] | None = None   # 2d values (q then qd)
    input_scale: list[Annotated[float, Field(gt=0, allow_inf_nan=False)]] | Literal["joint_limits"] | None = None

    @model_validator(mode="after")
    def _range(self) -> RBFConfig:
        lo, hi = self.center_range
        if not lo < hi:
            raise RuleError("center_range", f"= {self.center_range}: expected [low, high] with low < high")
        return self


class RBFParams(NamedTuple):
    centers: NDArray[np.float64]   # (m, 2d)
    inv: NDArray[np.float64]       # (m,): 1/(2 iota^2) or 1/iota^2
    grid: bool                     # evenly spaced diagonal grid, one width: use the recurrence
    c0: float                      # first grid value
    step: float                    # grid spacing
    q_ratio: float                 # exp(-inv * 2 n step^2), n = 2d
    shift: NDArray[np.float64]     # (2d,): input centres o
    iscale: NDArray[np.float64]    # (2d,): 1 / input half-ranges w


@law
def features(R, q, qd, out, off):
    r""":math:`\varphi_j(\mathrm{col}(q,\dot q))` into ``out[off + j]``, j = 0..m-1."""
    m = R.inv.shape[0]
    d = q.shape[0]
    if R.grid:
        ssum = 0.0
        z2 = 0.0
        for k in range(d):
            u = (q[k] - R.shift[k]) * R.iscale[k]
            v = (qd[k] - R.shift[d + k]) * R.iscale[d + k]
            ssum += u + v
            z2 += u * u + v * v
        n = 2.0 * d
        inv = R.inv[0]
        c_last = R.c0 + (m - 1) * R.step
        e0 = -inv * (z2 - 2.0 * R.c0 * ssum + n * R.c0 * R.c0)
        e1 = -inv * (z2 - 2.0 * c_last * ssum + n * c_last * c_last)
        if e0 > -600.0 and e1 > -600.0:
            ph = math.exp(min(e0, 0.0))
            rho = math.exp(inv * (2.0 * R.step * ssum - n * R.step * (2.0 * R.c0 + R.step)))
            for j in range(m):
                out[off + j] = ph
                ph *= rho
                rho *= R.q_ratio
            return
    for j in range(m):
        d2 = 0.0
        for k in range(d):
            t = (q[k] - R.shift[k]) * R.iscale[k] - R.centers[j, k]
            d2 += t * t
            t = (qd[k] - R.shift[d + k]) * R.iscale[d + k] - R.centers[j, d + k]
            d2 += t * t
        out[off + j] = math.exp(-d2 * R.inv[j])


class RBFNetwork:
    """Centres ``rho`` of shape ``(m, 2d)`` and widths ``iota`` of shape ``(m,)``."""

    def __init__(self, centers: NDArray[np.float64], widths: float | NDArray[np.float64],
                 form: Literal["half", "full"] = "half", grid: tuple[float, float] | None = None,
                 input_center: NDArray[np.float64] | None = None,
                 input_scale: NDArray[np.float64] | None = None) -> None:
        c = np.ascontiguousarray(centers, dtype=float)
        n = c.shape[1]
        self.input_center = np.zeros(n) if input_center is None else np.asarray(input_center, float).copy()
        self.input_scale = np.ones(n) if input_scale is None else np.asarray(input_scale, float).copy()
        w = np.broadcast_to(np.asarray(widths, dtype=float), (c.shape[0],)).copy()
        self.centers, self.widths, self.form = c, w, form
        self.n_neurons, self.n_inputs = c.shape
        self.inv = 1.0 / ((2.0 if form == "half" else 1.0) * w**2)
        self._grid = grid if grid is not None and np.all(w == w[0]) else None

    @classmethod
    def from_config(cls, cfg: RBFConfig, dof: int) -> RBFNetwork:
        """The diagonal grid of the configuration for input size 2 d, on the normalised inputs."""
        lo, hi = cfg.center_range
        cj = np.linspace(lo, hi, cfg.n_neurons)
        centers = np.repeat(cj[:, None], 2 * dof, axis=1)
        grid = (float(lo), float(cj[1] - cj[0]) if cfg.n_neurons > 1 else 0.0)
        if cfg.input_scale == "joint_limits":
            raise RuleError("rbf.input_scale", '= "joint_limits" needs the robot\'s joint limits: build the '
                            "controller from a scenario, or give 2d numbers")
        for key in ("input_center", "input_scale"):
            v = getattr(cfg, key)
            if v is not None and len(v) != 2 * dof:
                raise RuleError(f"rbf.{key}", f"{len(v)} values given; expected 2d = {2 * dof} (q, then qd)")
        width = cfg.width
        if width == "haykin":
            if cfg.n_neurons < 2:
                raise RuleError("rbf.width", "= 'haykin': the Haykin width rule needs at least two neurons")
            dmax = np.sqrt(((centers[:, None, :] - centers[None, :, :]) ** 2).sum(-1)).max()
            width = float(dmax / math.sqrt(2 * cfg.n_neurons))
        return cls(centers, float(width), cfg.form, grid if cfg.n_neurons > 1 else None, cfg.input_center,
                   cfg.input_scale)  # type: ignore[arg-type]

    def params(self) -> RBFParams:
        n = self.n_inputs
        if self._grid is not None:
            c0, step = self._grid
            return RBFParams(self.centers, self.inv, True, c0, step, math.exp(-self.inv[0] * 2.0 * n * step * step),
                             self.input_center, 1.0 / self.input_scale)
        return RBFParams(self.centers, self.inv, False, 0.0, 0.0, 1.0, self.input_center, 1.0 / self.input_scale)
