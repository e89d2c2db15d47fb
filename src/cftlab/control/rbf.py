r"""Gaussian RBF network :math:`\hat g(z)=\hat K^{\mathsf T}\varphi(z)` (spec §4, paper eq. (4)).

:math:`\varphi_j(z)=\exp(-\|z-\rho_j\|^2/(2\iota_j^2))` (``form="half"``, default) or
:math:`\exp(-\|z-\rho_j\|^2/\iota_j^2)` (``form="full"``). The Haykin width rule
:math:`\iota=d_{\max}/\sqrt{2m}` is available as :meth:`RBFNetwork.haykin_width`.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError

__all__ = ["RBFNetwork"]


class RBFNetwork:
    """Centres ``rho`` of shape ``(m, b)`` and widths ``iota`` of shape ``(m,)``.

    Parameters
    ----------
    centers : array_like, shape (m, b)
    widths : float or array_like, shape (m,)
    form : {"half", "full"}
        Denominator ``2 iota^2`` or ``iota^2``.
    """

    def __init__(self, centers: ArrayLike, widths: float | ArrayLike,
                 form: Literal["half", "full"] = "half") -> None:
        c = np.asarray(centers, dtype=float)
        if c.ndim != 2 or c.shape[0] < 1:
            raise ConfigError(f"rbf: centers must have shape (m, b) with m >= 1, got {c.shape}")
        w = np.broadcast_to(np.asarray(widths, dtype=float), (c.shape[0],)).copy()
        if not np.all(np.isfinite(w) & (w > 0)):
            raise ConfigError(f"rbf.width = {np.asarray(widths).tolist()}: every width must be > 0")
        if form not in ("half", "full"):
            raise ConfigError(f"rbf.form = {form!r}: expected 'half' or 'full'")
        self.centers, self.widths, self.form = c, w, form
        self.n_neurons, self.n_inputs = c.shape
        denom = (2.0 if form == "half" else 1.0) * w**2
        self._inv = 1.0 / denom                 # (m,)
        self._c2 = (c**2).sum(-1)              # (m,)

    @classmethod
    def diagonal_grid(cls, n_neurons: int, n_inputs: int, low: float = -2 * math.pi, high: float = 2 * math.pi,
                      width: float | str = 20.0, form: Literal["half", "full"] = "half") -> RBFNetwork:
        r"""Centres :math:`\rho_j=c_j\mathbf 1_b`, :math:`c_j` evenly spaced in ``[low, high]`` (spec §6.4).

        ``width="haykin"`` applies the rule :math:`\iota=d_{\max}/\sqrt{2m}`.
        """
        if int(n_neurons) != n_neurons or n_neurons < 1:
            raise ConfigError(f"rbf.n_neurons = {n_neurons!r}: expected a positive integer")
        if not low < high:
            raise ConfigError(f"rbf.center_range = [{low}, {high}]: expected low < high")
        cj = np.linspace(low, high, int(n_neurons))
        centers = np.repeat(cj[:, None], n_inputs, axis=1)
        if isinstance(width, str):
            if width != "haykin":
                raise ConfigError(f"rbf.width = {width!r}: expected a positive number or 'haykin'")
            width = cls.haykin_width(centers)
        return cls(centers, width, form)

    @staticmethod
    def haykin_width(centers: ArrayLike) -> float:
        r"""Width rule :math:`\iota=d_{\max}/\sqrt{2m}` (Haykin), ``d_max`` the largest centre distance."""
        c = np.asarray(centers, dtype=float)
        m = c.shape[0]
        if m < 2:
            raise ConfigError("rbf: the Haykin width rule needs at least two centres")
        d = np.sqrt(((c[:, None, :] - c[None, :, :]) ** 2).sum(-1)).max()
        return float(d / math.sqrt(2 * m))

    def features(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        r""":math:`\varphi(z)` of shape ``(..., m)`` for ``z`` of shape ``(..., b)``."""
        d2 = (z * z).sum(-1)[..., None] - 2.0 * (z @ self.centers.T) + self._c2
        return np.exp(-np.maximum(d2, 0.0) * self._inv)

    def output(self, K: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray[np.float64]:
        r""":math:`K^{\mathsf T}\varphi` for ``K`` of shape ``(..., m, d)`` and ``phi`` ``(..., m)``."""
        return (K * phi[..., :, None]).sum(-2)
