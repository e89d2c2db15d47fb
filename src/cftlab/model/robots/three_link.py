r"""Three-link (3R) planar arm in a vertical plane, in nine constant :math:`\lambda` parameters.

Gravity acts along :math:`-y`; :math:`q_1` is measured from the horizontal :math:`x` axis, :math:`q_2` and
:math:`q_3` are relative angles (the convention of :mod:`cftlab.model.robots.two_link`). Shorthand:
:math:`c_k=\cos q_k`, :math:`s_k=\sin q_k`, :math:`c_{23}=\cos(q_2+q_3)`, :math:`c_{12}=\cos(q_1+q_2)`,
:math:`c_{123}=\cos(q_1+q_2+q_3)`.

Mass matrix (eq. (3L.1)), from the kinetic energy
:math:`T=\tfrac12\sum_k m_k|\dot p_k|^2+I_k\dot\theta_k^2` of the three links:

.. math::
    M=\begin{bmatrix}
    \lambda_1+2\lambda_2c_2+2\lambda_6c_3+2\lambda_7c_{23} & \lambda_3+\lambda_2c_2+2\lambda_6c_3+\lambda_7c_{23}
        & \lambda_8+\lambda_6c_3+\lambda_7c_{23}\\
    \cdot & \lambda_3+2\lambda_6c_3 & \lambda_8+\lambda_6c_3\\
    \cdot & \cdot & \lambda_8\end{bmatrix}\quad(\text{symmetric})

Coriolis matrix (eq. (3L.2)), :math:`C_{kj}=\sum_i\Gamma_{ijk}\dot q_i` with the Christoffel symbols of the
first kind :math:`\Gamma_{ijk}=\tfrac12(\partial_iM_{kj}+\partial_jM_{ki}-\partial_kM_{ij})`, so that
:math:`\dot M-2C` is skew-symmetric. With :math:`a=\lambda_2s_2`, :math:`b=\lambda_6s_3`,
:math:`e=\lambda_7s_{23}` and :math:`\sigma=\dot q_1+\dot q_2+\dot q_3`:

.. math::
    C=\begin{bmatrix}
    -a\dot q_2-b\dot q_3-e(\dot q_2+\dot q_3) & -a(\dot q_1+\dot q_2)-b\dot q_3-e\sigma & -(b+e)\sigma\\
    (a+e)\dot q_1-b\dot q_3 & -b\dot q_3 & -b\sigma\\
    (b+e)\dot q_1+b\dot q_2 & b(\dot q_1+\dot q_2) & 0\end{bmatrix}

Gravity vector (eq. (3L.3)), :math:`g=\partial U/\partial q` with :math:`U=g_0\sum_km_ky_k`:

.. math::
    g=g_0\begin{bmatrix}\lambda_4c_1+\lambda_5c_{12}+\lambda_9c_{123}\\ \lambda_5c_{12}+\lambda_9c_{123}\\
    \lambda_9c_{123}\end{bmatrix}

Parameters (eq. (3L.4)), with :math:`I_k` the inertia of link :math:`k` about its centre of mass:

.. math::
    \lambda_1&=I_1+I_2+I_3+m_1\chi_1^2+m_2(l_1^2+\chi_2^2)+m_3(l_1^2+l_2^2+\chi_3^2),\quad
    \lambda_2=(m_2\chi_2+m_3l_2)l_1,\quad \lambda_3=I_2+I_3+m_2\chi_2^2+m_3(l_2^2+\chi_3^2),\\
    \lambda_4&=m_1\chi_1+(m_2+m_3)l_1,\quad \lambda_5=m_2\chi_2+m_3l_2,\quad \lambda_6=m_3l_2\chi_3,\quad
    \lambda_7=m_3l_1\chi_3,\quad \lambda_8=I_3+m_3\chi_3^2,\quad \lambda_9=m_3\chi_3.

:math:`\lambda_1..\lambda_5` reduce to the two-link arm's when :math:`m_3\to0` (the two-link arm's
:math:`I_k=\tfrac13m_kl_k^2` corresponds to passing that value as the centre-of-mass inertia here).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated, Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, model_validator

from ...engine.part import Config, law
from ...errors import ConfigError
from ..trig import lane_features
from .base import Robot

__all__ = ["ThreeLinkArm", "ThreeLinkConfig", "default_parameters"]

PHYSICAL_KEYS = ("m1", "m2", "m3", "l1", "l2", "l3", "chi1", "chi2", "chi3")
INERTIA_KEYS = ("I1", "I2", "I3")
PosList = list[Annotated[float, Field(gt=0, allow_inf_nan=False)]]


def _check_physical(where: str, cols: dict[str, NDArray[np.float64] | None]) -> dict[str, NDArray[np.float64]]:
    """Broadcast the per-robot columns to a common length N and check the physical rules.

    Rules: every value finite and > 0 (masses, lengths, distances, inertias), and :math:`\\chi_k\\le l_k`.
    Missing inertias (``None``) become the uniform-rod value :math:`m_kl_k^2/12`. Returns the columns,
    each of shape (N,).
    """
    given = {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in cols.items() if v is not None}
    for k, a in given.items():
        if a.ndim != 1:
            raise ConfigError(f"{where}: {k} must be a scalar or a 1-d sequence, got shape {a.shape}")
    lengths = {a.size for a in given.values()} - {1}
    if len(lengths) > 1:
        sizes = ", ".join(f"{k}: {a.size}" for k, a in given.items())
        raise ConfigError(f"{where}: each parameter takes 1 or N values, got different lengths ({sizes})")
    n = lengths.pop() if lengths else 1
    out = {k: np.broadcast_to(a, (n,)).copy() for k, a in given.items()}
    for k, a in out.items():
        bad = np.flatnonzero(~np.isfinite(a) | (a <= 0))
        if bad.size:
            i = int(bad[0])
            raise ConfigError(f"{where}: {k} of robot {i} = {a[i]}, expected a finite value > 0")
    for j in (1, 2, 3):
        chi, ln = out[f"chi{j}"], out[f"l{j}"]
        bad = np.flatnonzero(chi > ln)
        if bad.size:
            i = int(bad[0])
            raise ConfigError(f"{where}: chi{j} of robot {i} = {chi[i]} exceeds l{j} = {ln[i]}, "
                              f"expected 0 < chi{j} <= l{j}")
        if f"I{j}" not in out:
            out[f"I{j}"] = out[f"m{j}"] * ln**2 / 12.0
    return out


class ThreeLinkConfig(Config):
    """Physical parameters per robot (1 value for all robots, or N values).

    ``I1 I2 I3`` are the link inertias about the centre of mass (kg m^2); ``None`` (default) means the
    uniform rod :math:`m_kl_k^2/12`. Rule checked here and in :meth:`ThreeLinkArm.from_physical`:
    :math:`0<\\chi_k\\le l_k`.
    """

    m1: PosList
    m2: PosList
    m3: PosList
    l1: PosList
    l2: PosList
    l3: PosList
    chi1: PosList
    chi2: PosList
    chi3: PosList
    I1: PosList | None = None
    I2: PosList | None = None
    I3: PosList | None = None

    @model_validator(mode="after")
    def _rules(self) -> ThreeLinkConfig:
        _check_physical("ThreeLinkConfig", {k: getattr(self, k) for k in PHYSICAL_KEYS + INERTIA_KEYS})
        return self


class ThreeLinkParams(NamedTuple):
    lam: NDArray[np.float64]   # (N, 9): lambda_1..lambda_9 per robot, eq. (3L.4)
    g: float                   # gravitational acceleration g_0 (m/s^2)


@law
def arm_trig(Q, o, F, j, sincos):
    r"""The trigonometry of one arm into ``F[:, j]``, with ``sincos`` (:func:`~cftlab.model.trig.lane_sincos` or
    :func:`~cftlab.model.trig.libm_sincos`): :math:`c_2, c_3, c_{23}, s_2, s_3, s_{23}, c_1, c_{12}, c_{123}`."""
    q1 = Q[o]
    q2 = Q[o + 1]
    q3 = Q[o + 2]
    s2, c2 = sincos(q2)
    s3, c3 = sincos(q3)
    s23, c23 = sincos(q2 + q3)
    F[0, j] = c2
    F[1, j] = c3
    F[2, j] = c23
    F[3, j] = s2
    F[4, j] = s3
    F[5, j] = s23
    F[6, j] = sincos(q1)[1]
    F[7, j] = sincos(q1 + q2)[1]
    F[8, j] = sincos(q1 + q2 + q3)[1]


@law
def features(Q, lo, n, F):
    r"""The trigonometry (:func:`arm_trig`) of n arms, arm j's angles at ``Q[lo + 3 j : lo + 3 j + 3]``, into
    ``F[:, j]``, by :func:`~cftlab.model.trig.lane_features` (vectorised; glibc's beyond its range)."""
    lane_features(Q, lo, n, 3, F, arm_trig)


@law
def mass(P, i, q, M, f):
    """Mass matrix of robot i, eq. (3L.1); ``f``: its :func:`features`."""
    c2 = f[0]
    c3 = f[1]
    c23 = f[2]
    l2c2 = P.lam[i, 1] * c2
    l6c3 = P.lam[i, 5] * c3
    l7c23 = P.lam[i, 6] * c23
    m12 = P.lam[i, 2] + l2c2 + 2.0 * l6c3 + l7c23
    m13 = P.lam[i, 7] + l6c3 + l7c23
    m23 = P.lam[i, 7] + l6c3
    M[0, 0] = P.lam[i, 0] + 2.0 * (l2c2 + l6c3 + l7c23)
    M[0, 1] = m12
    M[0, 2] = m13
    M[1, 0] = m12
    M[1, 1] = P.lam[i, 2] + 2.0 * l6c3
    M[1, 2] = m23
    M[2, 0] = m13
    M[2, 1] = m23
    M[2, 2] = P.lam[i, 7]


@law
def coriolis(P, i, q, qd, C, f):
    """Coriolis matrix of robot i from the Christoffel symbols of the first kind, eq. (3L.2)."""
    a = P.lam[i, 1] * f[3]
    b = P.lam[i, 5] * f[4]
    e = P.lam[i, 6] * f[5]
    w12 = qd[0] + qd[1]
    sig = w12 + qd[2]
    C[0, 0] = -a * qd[1] - b * qd[2] - e * (qd[1] + qd[2])
    C[0, 1] = -a * w12 - b * qd[2] - e * sig
    C[0, 2] = -(b + e) * sig
    C[1, 0] = (a + e) * qd[0] - b * qd[2]
    C[1, 1] = -b * qd[2]
    C[1, 2] = -b * sig
    C[2, 0] = (b + e) * qd[0] + b * qd[1]
    C[2, 1] = b * w12
    C[2, 2] = 0.0


@law
def gravity(P, i, q, G, f):
    """Gravity vector of robot i, eq. (3L.3)."""
    g3 = P.g * P.lam[i, 8] * f[8]
    g2 = P.g * P.lam[i, 4] * f[7] + g3
    G[0] = P.g * P.lam[i, 3] * f[6] + g2
    G[1] = g2
    G[2] = g3


def default_parameters(kind: str = "true", n: int = 6) -> dict[str, NDArray[np.float64]]:
    r"""Plausible physical parameters of ``n`` three-link arms (no inertias: uniform rods).

    Parameters
    ----------
    kind : {"true", "nominal"}
        ``"true"``: :math:`m_{ik}=\bar m_k(1+0.04(i-1))` with :math:`\bar m=(1.0,0.8,0.5)` kg,
        :math:`l=(0.5,0.4,0.3)` m, :math:`\chi=l/2`. ``"nominal"``: :math:`0.8m`, the same :math:`l`,
        :math:`0.9\chi`.
    n : int
        Number of robots.

    Returns
    -------
    dict of str to ndarray
        Keys ``m1 m2 m3 l1 l2 l3 chi1 chi2 chi3``, each of shape (n,).
    """
    if kind not in ("true", "nominal"):
        raise ConfigError(f"default_parameters: kind = {kind!r}, expected 'true' or 'nominal'")
    if int(n) != n or n < 1:
        raise ConfigError(f"default_parameters: n = {n!r}, expected a positive integer")
    scale = 1.0 + 0.04 * np.arange(int(n), dtype=float)
    out: dict[str, NDArray[np.float64]] = {}
    for k, (m, ln) in enumerate(((1.0, 0.5), (0.8, 0.4), (0.5, 0.3)), start=1):
        mk, lk = m * scale, np.full(int(n), ln)
        chik = lk / 2.0
        if kind == "nominal":
            mk, chik = 0.8 * mk, 0.9 * chik
        out[f"m{k}"], out[f"l{k}"], out[f"chi{k}"] = mk, lk, chik
    return {key: out[key] for key in PHYSICAL_KEYS}


class ThreeLinkArm(Robot):
    r"""N planar three-link arms in the :math:`\lambda` parameters of eq. (3L.4).

    Parameters
    ----------
    lam : array_like, shape (N, 9)
        :math:`\lambda_1..\lambda_9` per robot (build from masses and lengths with :meth:`from_physical`).
    g : float
        Gravitational acceleration :math:`g_0` (m/s^2).
    check_definite : bool
        Check :math:`\lambda_8>0` and :math:`M(q)\succ0` on a 5-degree grid of :math:`(q_2,q_3)` (the only
        angles :math:`M` depends on). :meth:`from_physical` turns it off: a kinetic energy with positive
        masses and inertias gives :math:`M(q)\succ0` for every :math:`q`, even when a nearly massless link
        makes the smallest eigenvalue smaller than the rounding error of a numerical check.
    """

    kind = "three_link"
    dof = 3
    n_features = 9
    Config = ThreeLinkConfig
    laws: ClassVar[dict[str, Any]] = {"features": features, "mass": mass, "coriolis": coriolis, "gravity": gravity}

    def __init__(self, lam: ArrayLike, g: float = 9.8, *, check_definite: bool = True) -> None:
        lam = np.atleast_2d(np.asarray(lam, dtype=float))
        if lam.ndim != 2 or lam.shape[1] != 9:
            raise ConfigError(f"ThreeLinkArm: lam must have shape (N, 9), got {lam.shape}")
        if not np.all(np.isfinite(lam)):
            raise ConfigError("ThreeLinkArm: lam contains a non-finite value")
        if not (math.isfinite(g) and g >= 0):
            raise ConfigError(f"ThreeLinkArm: g = {g}, expected a finite value >= 0")
        ev_min = _min_eigenvalue_on_grid(lam) if check_definite else np.ones(lam.shape[0])
        bad = np.flatnonzero((ev_min <= 0) | (lam[:, 7] <= 0))
        if bad.size:
            i = int(bad[0])
            raise ConfigError(
                f"ThreeLinkArm: robot {i} has lambda = {lam[i].tolist()}, for which M(q) is not positive "
                f"definite (need lambda8 > 0 and M(q) > 0 for all q; smallest eigenvalue {ev_min[i]:.4g})")
        self.lam = np.ascontiguousarray(lam)
        self.g = float(g)
        self.n_robots = lam.shape[0]

    def params(self) -> ThreeLinkParams:
        return ThreeLinkParams(self.lam, self.g)

    @staticmethod
    def lambdas(m1: ArrayLike, m2: ArrayLike, m3: ArrayLike, l1: ArrayLike, l2: ArrayLike, l3: ArrayLike,
                chi1: ArrayLike, chi2: ArrayLike, chi3: ArrayLike, I1: ArrayLike | None = None,
                I2: ArrayLike | None = None, I3: ArrayLike | None = None) -> NDArray[np.float64]:
        r"""The (N, 9) array :math:`\lambda_1..\lambda_9` of eq. (3L.4), after checking the physical rules.

        Raises
        ------
        ConfigError
            A value is not finite and > 0, :math:`\chi_k>l_k`, or the lengths are not 1 or a common N.
        """
        names = PHYSICAL_KEYS + INERTIA_KEYS
        p = _check_physical("ThreeLinkArm.from_physical",
                            dict(zip(names, (m1, m2, m3, l1, l2, l3, chi1, chi2, chi3, I1, I2, I3), strict=True)))
        m1_, m2_, m3_ = p["m1"], p["m2"], p["m3"]
        l1_, l2_ = p["l1"], p["l2"]
        c1, c2, c3 = p["chi1"], p["chi2"], p["chi3"]
        J1, J2, J3 = p["I1"], p["I2"], p["I3"]
        lam = np.stack([
            J1 + J2 + J3 + m1_ * c1**2 + m2_ * (l1_**2 + c2**2) + m3_ * (l1_**2 + l2_**2 + c3**2),
            (m2_ * c2 + m3_ * l2_) * l1_,
            J2 + J3 + m2_ * c2**2 + m3_ * (l2_**2 + c3**2),
            m1_ * c1 + (m2_ + m3_) * l1_,
            m2_ * c2 + m3_ * l2_,
            m3_ * l2_ * c3,
            m3_ * l1_ * c3,
            J3 + m3_ * c3**2,
            m3_ * c3,
        ], axis=-1)
        return lam

    @classmethod
    def from_physical(cls, m1: ArrayLike, m2: ArrayLike, m3: ArrayLike, l1: ArrayLike, l2: ArrayLike,
                      l3: ArrayLike, chi1: ArrayLike, chi2: ArrayLike, chi3: ArrayLike,
                      I1: ArrayLike | None = None, I2: ArrayLike | None = None, I3: ArrayLike | None = None,
                      *, g: float = 9.8) -> ThreeLinkArm:
        r"""Build from masses, lengths, centre-of-mass distances and inertias, eq. (3L.4).

        Parameters
        ----------
        m1, m2, m3 : float or array_like, shape (N,)
            Link masses (kg), > 0.
        l1, l2, l3 : float or array_like, shape (N,)
            Link lengths (m), > 0 (``l3`` only bounds ``chi3``; it does not enter the dynamics).
        chi1, chi2, chi3 : float or array_like, shape (N,)
            Distance of each link's centre of mass from its joint (m), :math:`0<\chi_k\le l_k`.
        I1, I2, I3 : float or array_like, shape (N,), optional
            Link inertias about the centre of mass (kg m^2), > 0; default :math:`m_kl_k^2/12` (uniform rod).
        g : float
            Gravitational acceleration (m/s^2).

        Raises
        ------
        ConfigError
            Naming the parameter, the robot index and the rule violated.
        """
        return cls(cls.lambdas(m1, m2, m3, l1, l2, l3, chi1, chi2, chi3, I1, I2, I3), g=g, check_definite=False)

    @classmethod
    def from_config(cls, cfg: ThreeLinkConfig, n_robots: int, g: float) -> ThreeLinkArm:
        """Build N arms from a validated table (each key: 1 or N values; ``I*`` may be omitted)."""
        cols = {}
        for k in PHYSICAL_KEYS + INERTIA_KEYS:
            v = getattr(cfg, k)
            if v is None:
                cols[k] = None
                continue
            if len(v) not in (1, n_robots):
                raise ConfigError(f"ThreeLinkConfig: {k} has {len(v)} values, expected 1 or N = {n_robots}")
            cols[k] = np.broadcast_to(np.asarray(v, float), (n_robots,))
        return cls.from_physical(**cols, g=g)

    @classmethod
    def from_table(cls, table: dict[str, Sequence[float]], g: float = 9.8) -> ThreeLinkArm:
        """Build from a mapping with the keys ``m1..chi3`` (and optionally ``I1 I2 I3``), lists of length N."""
        extra = set(table) - set(PHYSICAL_KEYS + INERTIA_KEYS)
        if extra:
            raise ConfigError(f"ThreeLinkArm.from_table: unknown keys {sorted(extra)}")
        missing = [k for k in PHYSICAL_KEYS if k not in table]
        if missing:
            raise ConfigError(f"ThreeLinkArm.from_table: missing keys {missing}")
        return cls.from_physical(**{k: table.get(k) for k in PHYSICAL_KEYS + INERTIA_KEYS}, g=g)

    def subset(self, index: Any) -> ThreeLinkArm:
        """The same model restricted to the robots ``index``."""
        return type(self)(np.atleast_2d(self.lam[index]), g=self.g, check_definite=False)

    def __repr__(self) -> str:
        return f"ThreeLinkArm(n_robots={self.n_robots}, g={self.g})"


def _min_eigenvalue_on_grid(lam: NDArray[np.float64], steps: int = 72) -> NDArray[np.float64]:
    """Smallest eigenvalue of :math:`M(q)` per robot over a ``steps`` x ``steps`` grid of :math:`(q_2,q_3)`."""
    t = np.linspace(-np.pi, np.pi, steps, endpoint=False)
    q2, q3 = (a.ravel() for a in np.meshgrid(t, t, indexing="ij"))
    c2, c3, c23 = np.cos(q2), np.cos(q3), np.cos(q2 + q3)
    L = [lam[:, k, None] for k in range(9)]
    M = np.empty((lam.shape[0], q2.size, 3, 3))
    M[..., 0, 0] = L[0] + 2 * L[1] * c2 + 2 * L[5] * c3 + 2 * L[6] * c23
    M[..., 0, 1] = M[..., 1, 0] = L[2] + L[1] * c2 + 2 * L[5] * c3 + L[6] * c23
    M[..., 0, 2] = M[..., 2, 0] = L[7] + L[5] * c3 + L[6] * c23
    M[..., 1, 1] = L[2] + 2 * L[5] * c3
    M[..., 1, 2] = M[..., 2, 1] = L[7] + L[5] * c3
    M[..., 2, 2] = L[7]
    return np.linalg.eigvalsh(M)[..., 0].min(axis=1)


def register(registry: Any) -> None:
    registry.register_robot(ThreeLinkArm)
