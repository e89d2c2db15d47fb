r"""Explicit Runge-Kutta tableaux (Butcher tables): fixed-step methods and embedded pairs with dense output.

A step is :math:`Y_s=x+h\sum_{p<s}a_{sp}k_p`, :math:`k_s=f(t+c_sh,Y_s)`, :math:`x\leftarrow x+h\sum_sb_sk_s`;
the generated kernel runs this loop for any table here. Fixed-step methods: ``rk4``, ``heun``, ``euler`` (stage
times :math:`c_s\in\{0,\tfrac12,1\}`, so ``python`` leaders can be tabulated on the half-step grid) and the
stabilised second-order ``rkcS`` with S = 2..20 stages (:func:`rkc`, docs/model.md §Integration), whose real
stability interval grows as :math:`0.65\,S^2` (:func:`stability_limit`, from the Chebyshev closed form of the
stability polynomial, :func:`rkc_polynomial`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.typing import NDArray

from .part import law

__all__ = ["ADAPTIVE", "LINEARLY_IMPLICIT", "TABLEAUX", "EmbeddedTableau", "RosenbrockTableau", "Tableau",
           "fixed_tableau", "integrator_names", "n_steps", "rkc", "rkc_coefficients", "rkc_polynomial",
           "stability_function", "stability_limit",
           "step_accepted", "step_rejected"]


@dataclass(frozen=True)
class Tableau:
    """Butcher table ``(A, b, c)`` and the classical order."""

    name: str
    A: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    order: int
    damping: float | None = None   # RKC's damping epsilon (the rkcS tables only)

    @property
    def stages(self) -> int:
        return len(self.b)

    def stability(self, z: complex | NDArray[np.complex128]) -> NDArray[np.complex128]:
        r""":math:`R(z)=1+z\,b^{\mathsf T}(I-zA)^{-1}\mathbf 1`: the Chebyshev closed form for RKC
        (:func:`rkc_polynomial`), else the explicit table's sum of monomials (few stages)."""
        z = np.asarray(z, dtype=complex)
        if self.damping is not None:
            return rkc_polynomial(self.stages, z, self.damping)
        return _polynomial(self.A, self.b, z)


def _t(name: str, A: list[list[float]], b: list[float], c: list[float], order: int) -> Tableau:
    return Tableau(name, np.asarray(A, float), np.asarray(b, float), np.asarray(c, float), order)


RKC_DAMPING = 2 / 13
RKC_STAGES = range(2, 21)


def rkc(s: int, damping: float = RKC_DAMPING) -> Tableau:
    r"""The s-stage Runge-Kutta-Chebyshev method of second order (RKC; Sommeijer, Shampine & Verwer,
    *J. Comput. Appl. Math.* 88, 1997, eqs. (2.5)-(2.9)) as a Butcher table.

    With :math:`w_0=1+\epsilon/s^2`, :math:`w_1=T_s'(w_0)/T_s''(w_0)` (Chebyshev polynomials :math:`T_j`),
    :math:`b_j=T_j''(w_0)/T_j'(w_0)^2` (:math:`b_0=b_1=b_2`) and :math:`a_j=1-b_jT_j(w_0)`, the stages are
    :math:`Y_0=x`, :math:`Y_1=Y_0+\tilde\mu_1hF_0`,
    :math:`Y_j=(1-\mu_j-\nu_j)Y_0+\mu_jY_{j-1}+\nu_jY_{j-2}+\tilde\mu_jhF_{j-1}+\tilde\gamma_jhF_0`, and
    :math:`x_{new}=Y_s`, where :math:`\tilde\mu_1=b_1w_1`, :math:`\mu_j=2b_jw_0/b_{j-1}`,
    :math:`\nu_j=-b_j/b_{j-2}`, :math:`\tilde\mu_j=2b_jw_1/b_{j-1}`, :math:`\tilde\gamma_j=-a_{j-1}\tilde\mu_j`.
    Every :math:`Y_j-Y_0` is linear in :math:`hF_0..hF_{j-1}`; its coefficients are the table's rows.
    Its stability polynomial is :math:`R(z)=a_s+b_sT_s(w_0+w_1z)` (:func:`rkc_polynomial`, evaluated in that
    closed form). On the negative real axis :math:`|R|\le1` up to :math:`\beta(s)`: for even s where
    :math:`T_s(w_0+w_1z)` is back at :math:`T_s(w_0)`, :math:`\beta=2w_0/w_1`; for odd s where :math:`R=-1`,
    :math:`\beta=\big(w_0+\cosh(\operatorname{arccosh}((1+a_s)/b_s)/s)\big)/w_1`. For small damping
    :math:`\beta(s)\approx\tfrac23(s^2-1)(1-\tfrac{2}{15}\epsilon)` (41.14 against the exact 41.22 for s = 8 at
    :math:`\epsilon=2/13`; at :math:`\epsilon=4` it gives 19.6 against 30.18: no formula for large damping).
    Between 0 and :math:`-\beta(s)` the local maxima of :math:`|R|` are :math:`a_s+b_s<1` (0.964 for s = 2 down
    to 0.951 for s = 20 at :math:`\epsilon=2/13`; the often quoted :math:`1-\epsilon/3=0.9487` is only their
    limit for large s and small :math:`\epsilon`), which keeps a thin strip around the real axis inside the
    region. :func:`stability_limit` finds :math:`\beta(s)` on the closed form (when first asked).
    """
    if s < 2:
        raise ValueError(f"rkc: s = {s}: expected at least 2 stages")
    w0 = 1 + damping / s**2
    T, dT, d2T = np.zeros(s + 1), np.zeros(s + 1), np.zeros(s + 1)
    T[0], T[1], dT[1] = 1.0, w0, 1.0
    for j in range(2, s + 1):
        T[j] = 2 * w0 * T[j - 1] - T[j - 2]
        dT[j] = 2 * T[j - 1] + 2 * w0 * dT[j - 1] - dT[j - 2]
        d2T[j] = 4 * dT[j - 1] + 2 * w0 * d2T[j - 1] - d2T[j - 2]
    w1 = dT[s] / d2T[s]
    b = np.zeros(s + 1)
    b[2:] = d2T[2:] / dT[2:] ** 2
    b[0] = b[1] = b[2]
    a = 1 - b * T
    alpha = np.zeros((s + 1, s))     # Y_j - Y_0 = h sum_k alpha[j, k] F_k
    alpha[1, 0] = b[1] * w1
    for j in range(2, s + 1):
        mut = 2 * b[j] * w1 / b[j - 1]
        alpha[j] = (2 * b[j] * w0 / b[j - 1]) * alpha[j - 1] - (b[j] / b[j - 2]) * alpha[j - 2]
        alpha[j, j - 1] += mut
        alpha[j, 0] -= a[j - 1] * mut
    A = alpha[:s].copy()
    return Tableau(f"rkc{s}", A, alpha[s].copy(), A.sum(axis=1), 2, float(damping))


def rkc_coefficients(s: int, damping: float = RKC_DAMPING) -> tuple[float, float, float, float]:
    r"""``(w0, w1, a_s, b_s)`` of the s-stage RKC method (:func:`rkc`): :math:`w_0=1+\epsilon/s^2`,
    :math:`w_1=T_s'(w_0)/T_s''(w_0)`, :math:`b_s=T_s''(w_0)/T_s'(w_0)^2`, :math:`a_s=1-b_sT_s(w_0)`, with
    :math:`T_s` and its derivatives at :math:`w_0\ge1` from the Chebyshev three-term recurrence (stable there)."""
    if s < 2:
        raise ValueError(f"rkc: s = {s}: expected at least 2 stages")
    w0 = 1 + damping / s**2
    t0, t1, d0, d1, dd0, dd1 = 1.0, w0, 0.0, 1.0, 0.0, 0.0
    for _ in range(2, s + 1):
        t0, t1, d0, d1, dd0, dd1 = (t1, 2 * w0 * t1 - t0, d1, 2 * t1 + 2 * w0 * d1 - d0, dd1,
                                    4 * d1 + 2 * w0 * dd1 - dd0)
    b = dd1 / d1**2
    return w0, d1 / dd1, 1 - b * t1, b


def rkc_polynomial(s: int, z: complex | NDArray[np.complex128], damping: float = RKC_DAMPING
                   ) -> NDArray[np.complex128]:
    r"""The stability polynomial :math:`R(z)=a_s+b_sT_s(w_0+w_1z)` of the s-stage RKC method (:func:`rkc`),
    evaluated in the Chebyshev closed form :math:`T_s(x)=\cosh(s\operatorname{arccosh}x)`
    (:math:`=\cos(s\arccos x)` on [-1, 1]).

    The Butcher table's sum of monomials :math:`1+\sum_kz^kb^{\mathsf T}A^{k-1}\mathbf 1` (:func:`_polynomial`)
    cancels terms of size :math:`|z|^k` with alternating signs and loses accuracy as s grows (3e-2 off at s = 20
    inside the stability interval); the closed form is accurate to round-off for every s.
    """
    w0, w1, a, b = rkc_coefficients(s, damping)
    x = w0 + w1 * np.asarray(z, dtype=complex)
    return a + b * np.cosh(s * np.arccosh(x))


def _real_limit(R: Callable[[NDArray[np.complex128]], NDArray[np.complex128]], upto: float) -> float:
    """Largest x <= ``upto`` with |R(-y)| <= 1 for every 0 <= y <= x: the first exit of a scan of 2000
    intervals, refined by bisection to 1e-9 relative."""
    ys = np.linspace(0.0, upto, 2001)
    out = np.nonzero(np.abs(R(-ys + 0j)) > 1 + 1e-12)[0]
    if not out.size:
        return float(upto)
    lo, hi = float(ys[out[0] - 1]), float(ys[out[0]])
    while hi - lo > 1e-9 * hi:
        mid = 0.5 * (lo + hi)
        if abs(R(np.array([-mid + 0j]))[0]) > 1 + 1e-12:
            hi = mid
        else:
            lo = mid
    return lo


def _polynomial(A: NDArray[np.float64], b: NDArray[np.float64], z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """R(z) = 1 + z b^T (I - z A)^{-1} 1 for an explicit table: sum_k z^k b^T A^(k-1) 1 (A is nilpotent).
    Accurate for the few stages of rk4, heun, euler and the embedded pairs; RKC uses its closed form."""
    z = np.asarray(z, dtype=complex)
    out = np.ones_like(z)
    v = np.ones(len(b))
    zk = np.ones_like(z)
    for _ in range(len(b)):
        zk = zk * z
        out = out + zk * float(b @ v)
        v = A @ v
    return out


TABLEAUX = {
    "rk4": _t("rk4", [[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1, 0]], [1 / 6, 1 / 3, 1 / 3, 1 / 6],
              [0, 0.5, 0.5, 1], 4),
    "heun": _t("heun", [[0, 0], [1, 0]], [0.5, 0.5], [0, 1], 2),
    "euler": _t("euler", [[0]], [1], [0], 1),
    **{f"rkc{s}": rkc(s) for s in RKC_STAGES},
}


@dataclass(frozen=True)
class EmbeddedTableau:
    r"""An explicit embedded pair with the FSAL property and a continuous extension (docs/model.md, Integration).

    ``A`` is :math:`(S+1)\times(S+1)`: its last row is ``b``, so stage :math:`S` (0-based) is the new state
    and its derivative is the next step's first stage. The error estimate is :math:`h\sum_s e_sk_s`, and
    the dense output is :math:`y(t+\theta h)=y+h\sum_sk_s\sum_mP_{sm}\theta^{m+1}`. ``stiff_stage``
    names a stage with :math:`c=1` besides the last (Hairer's stiffness test), or is -1.
    """

    name: str
    A: NDArray[np.float64]
    b: NDArray[np.float64]
    e: NDArray[np.float64]
    c: NDArray[np.float64]
    P: NDArray[np.float64]
    order: int            # order of the propagated solution
    error_order: int      # order of the embedded one (the step-size exponent is 1 / (error_order + 1))
    stiff_stage: int
    stability_limit: float   # |h lambda| on the negative real axis

    @property
    def stages(self) -> int:
        return len(self.b) - 1


def _dopri5() -> EmbeddedTableau:
    """Dormand & Prince (1980), RK5(4)7FM, with Shampine's dense output (the coefficients of scipy's RK45)."""
    A = np.zeros((7, 7))
    A[1, :1] = [1 / 5]
    A[2, :2] = [3 / 40, 9 / 40]
    A[3, :3] = [44 / 45, -56 / 15, 32 / 9]
    A[4, :4] = [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]
    A[5, :5] = [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]
    b = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0])
    A[6] = b
    e = np.array([-71 / 57600, 0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
    c = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1, 1])
    P = np.array([
        [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
        [0, 0, 0, 0],
        [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
        [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
        [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
        [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
        [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423]])
    return EmbeddedTableau("dopri5", A, b, e, c, P, 5, 4, 5, 3.3066)


def _bs3() -> EmbeddedTableau:
    """Bogacki & Shampine (1989), RK3(2)4FSAL, with its cubic Hermite dense output (scipy's RK23)."""
    A = np.zeros((4, 4))
    A[1, :1] = [1 / 2]
    A[2, :2] = [0, 3 / 4]
    b = np.array([2 / 9, 1 / 3, 4 / 9, 0])
    A[3] = b
    e = np.array([5 / 72, -1 / 12, -1 / 9, 1 / 8])
    c = np.array([0, 1 / 2, 3 / 4, 1])
    P = np.array([[1, -4 / 3, 5 / 9], [0, 1, -2 / 3], [0, 4 / 3, -8 / 9], [0, -1, 1]])
    return EmbeddedTableau("bs3", A, b, e, c, P, 3, 2, -1, 2.5127)


ADAPTIVE = {"dopri5": _dopri5(), "bs3": _bs3()}


@law
def step_rejected(err, kexp):
    r"""Step factor after a rejected trial with error ``err`` (> 1 or not finite):
    :math:`\max(0.2, 0.9\,err^{-k})`, or 1/4 for a non-finite trial (k = 1 / (embedded order + 1))."""
    if math.isfinite(err):
        return max(0.2, 0.9 * err ** (-kexp))
    return 0.25


@law
def step_accepted(err, errold, kexp, rejected):
    r"""Step factor after an accepted step, the PI controller of Hairer & Wanner (*Solving ODEs II*, §IV.2):
    :math:`\min(10, \max(0.2, 0.9\,err^{-0.7k}\,err_{old}^{0.4k}))`, not above 1 right after a rejection.
    Shared by the explicit pairs' kernel loop and the linearly implicit driver."""
    fac = 0.9 * max(err, 1e-10) ** (-0.7 * kexp) * errold ** (0.4 * kexp)
    fac = min(10.0, max(0.2, fac))
    if rejected:
        fac = min(fac, 1.0)
    return fac


@dataclass(frozen=True)
class RosenbrockTableau:
    r"""A Rosenbrock-W method with an embedded solution (Hairer & Wanner, *Solving ODEs II*, §IV.7 and §IV.11).

    In the published form, with a matrix :math:`W\approx\partial f/\partial x` and
    :math:`\Gamma=(\gamma_{ij})`, :math:`\gamma_{ii}=\gamma`,

    .. math::
        (I-h\gamma W)k_i=hf\Big(t+c_ih,\;x+\sum_{j<i}\alpha_{ij}k_j\Big)+hW\sum_{j<i}\gamma_{ij}k_j,\qquad
        x_{new}=x+\sum_ib_ik_i,\quad \hat x_{new}=x+\sum_i\hat b_ik_i.

    A W-method keeps its order for *any* W, so W may be an approximation of the Jacobian (here: its
    block-triangular difference approximation, :mod:`cftlab.engine.rosenbrock`). The stages are solved in
    the variables :math:`u_i=\sum_j\gamma_{ij}k_j`, which avoid products with W:
    :math:`(I/(h\gamma)-W)u_i=f(t+c_ih,\,x+\sum_{j<i}a_{ij}u_j)+\sum_{j<i}(C_{ij}/h)u_j` with
    :math:`A=\alpha\Gamma^{-1}`, :math:`C=\mathrm{diag}(1/\gamma)-\Gamma^{-1}`, :math:`m=b^{\mathsf T}\Gamma^{-1}`
    (``x_new = x + sum m_i u_i``) and :math:`e=(b-\hat b)^{\mathsf T}\Gamma^{-1}` (the error estimate). The
    non-autonomous term :math:`\gamma_ih^2\partial f/\partial t` is left out (the time column of W is 0),
    which a W-method allows.
    """

    name: str
    gamma: float
    alpha: NDArray[np.float64]      # (s, s) strictly lower
    Gamma: NDArray[np.float64]      # (s, s) lower, gamma on the diagonal
    b: NDArray[np.float64]
    bhat: NDArray[np.float64]
    order: int
    error_order: int

    @property
    def stages(self) -> int:
        return len(self.b)

    @property
    def c(self) -> NDArray[np.float64]:
        return self.alpha.sum(axis=1)

    @property
    def transformed(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                                   NDArray[np.float64]]:
        """``(A, C, m, e)`` of the u-form above."""
        Gi = np.linalg.inv(self.Gamma)
        return (self.alpha @ Gi, np.eye(self.stages) / self.gamma - Gi, self.b @ Gi, (self.b - self.bhat) @ Gi)

    def stability(self, z: NDArray[np.complex128]) -> NDArray[np.complex128]:
        r""":math:`R(z)=1+z\,b^{\mathsf T}(I-z(\alpha+\Gamma))^{-1}\mathbf 1` (W the exact Jacobian)."""
        B = self.alpha + self.Gamma
        one = np.ones(self.stages)
        return np.array([1 + zz * (self.b @ np.linalg.solve(np.eye(self.stages) - zz * B, one)) for zz in z.ravel()]
                        ).reshape(z.shape)


def _ros34pw2() -> RosenbrockTableau:
    """ROS34PW2 of Rang & Angermann (*BIT* 45, 2005, Table 4.2): 4 stages, order 3 with an embedded order-2
    solution, a W-method, L-stable, stiffly accurate (``b`` is the last row of alpha + Gamma)."""
    g = 4.3586652150845900e-01
    al = np.zeros((4, 4))
    al[1, 0] = 8.7173304301691801e-01
    al[2, :2] = [8.4457060015369423e-01, -1.1299064236484185e-01]
    al[3, :3] = [0.0, 0.0, 1.0]
    G = np.eye(4) * g
    G[1, 0] = -8.7173304301691801e-01
    G[2, :2] = [-9.0338057013044082e-01, 5.4180672388095326e-02]
    G[3, :3] = [2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01]
    b = np.array([2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00, g])
    bhat = np.array([3.7810903145819369e-01, -9.6042292212423178e-02, 0.5, 2.1793326075422950e-01])
    return RosenbrockTableau("ros34pw2", g, al, G, b, bhat, 3, 2)


LINEARLY_IMPLICIT = {"ros34pw2": _ros34pw2()}


def fixed_tableau(name: str, damping: float | None = None) -> Tableau:
    r"""The fixed-step table ``name``; for ``rkcS`` with ``damping`` given, RKC with that damping
    :math:`\epsilon` (``simulation.damping``; None: the default 2/13)."""
    if damping is not None and not name.startswith("rkc"):   # the rule's one place (schema and System report it)
        raise ValueError(f"= {damping:g}: applies to the rkc integrators only, not integrator = {name!r}")
    if damping is None or damping == RKC_DAMPING:
        return TABLEAUX[name]
    return _damped(int(name[3:]), float(damping))


@cache
def _damped(s: int, damping: float) -> Tableau:
    return rkc(s, damping)


def stability_limit(name: str, damping: float | None = None) -> float:
    r"""Largest :math:`|h\lambda|` on the negative real axis inside the method's stability region."""
    if name in ADAPTIVE:
        return ADAPTIVE[name].stability_limit
    if name in LINEARLY_IMPLICIT:
        return math.inf      # L-stable: the whole left half-plane
    return _fixed_limit(name, None if damping is None else float(damping))


@cache
def _fixed_limit(name: str, damping: float | None) -> float:
    """A fixed-step table's limit, from its stability polynomial (computed once, on first use)."""
    t = fixed_tableau(name, damping)
    return _real_limit(t.stability, 0.8 * t.stages**2 + 2)


def integrator_names() -> str:
    """The accepted ``simulation.integrator`` values, for messages."""
    plain = ", ".join(repr(k) for k in TABLEAUX if not k.startswith("rkc"))
    return (f"{plain}, 'rkc{RKC_STAGES[0]}'..'rkc{RKC_STAGES[-1]}' (fixed step) or "
            f"{', '.join(repr(k) for k in ADAPTIVE)} (error-controlled) or "
            f"{', '.join(repr(k) for k in LINEARLY_IMPLICIT)} (error-controlled, linearly implicit: stiff problems)")


def stability_function(name: str, z: complex | NDArray[np.complex128], damping: float | None = None
                       ) -> NDArray[np.complex128]:
    r""":math:`R(z)=1+z\,b^{\mathsf T}(I-zA)^{-1}\mathbf 1` of a method: a step of size h is stable for the mode
    :math:`\lambda` when :math:`|R(h\lambda)|\le1`."""
    if name in LINEARLY_IMPLICIT:
        return LINEARLY_IMPLICIT[name].stability(np.atleast_1d(np.asarray(z, dtype=complex)))
    if name in ADAPTIVE:
        t = ADAPTIVE[name]
        S = t.stages
        A, b = t.A[:S, :S], t.b[:S]
    else:
        return fixed_tableau(name, damping).stability(np.atleast_1d(np.asarray(z, dtype=complex)))
    return _polynomial(A, b, np.atleast_1d(np.asarray(z, dtype=complex)))


def n_steps(span: float, dt: float, what: str = "t_end") -> int:
    """Number of steps of size ``dt`` in ``span``; raises ``ValueError`` unless ``span`` is a multiple of ``dt``."""
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt = {dt}: expected a positive step")
    if not (math.isfinite(span) and span >= 0):
        raise ValueError(f"{what} = {span}: expected a non-negative duration")
    k = round(span / dt)
    if abs(k * dt - span) > 1e-9 * max(1.0, span):
        raise ValueError(f"{what} = {span}: expected a whole multiple of dt = {dt}")
    return int(k)
