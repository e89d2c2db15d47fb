r"""Plain-numpy reference of the paper's closed loop, used as a test oracle.

Liu et al., "Cluster formation tracking of networked perturbed robotic systems via hierarchical fixed-time
neural adaptive approach", Sci. Rep. 14, 25460 (2024). Written from the equations, independently of
``cftlab`` (only numpy and the standard library), vectorised over robots and deliberately unoptimised:

* plant, eq. (2): :math:`H_i(q_i)\ddot q_i+C_i(q_i,\dot q_i)\dot q_i+G_i(q_i)+d_i(t)=\psi(\tau_i)` with the
  *true* two-link parameters; the controller only sees the nominal :math:`H_{i0},C_{i0},G_{i0}`;
* observer, eq. (7): fixed-time estimates :math:`(\hat x_i,\hat v_i,\hat a_i)` of the cluster leader;
* local layer, eq. (6): the HFNA torque with the RBF network and the adaptive bound, or one of the
  comparison laws ``ft-no-compensation``, ``smc-sign``, ``pd-consensus``, ``ntsm``.

State blocks: ``q, qd`` (N, d), ``xi`` (N, 3, d) = ``col(x_hat, v_hat, a_hat)``, ``Khat`` (N, m, d),
``varpi`` (N,). Scenario mappings are the raw TOML tables of ``paper.toml``; missing optional keys take the
defaults of the scenario schema.

Powers (spec §1): the controller's ``x^(p/q)`` follow the parity rule of the reduced fraction (odd numerator:
``sgn(x)|x|^(p/q)``, even numerator: ``|x|^(p/q)``); the observer uses ``sig(x)^p = sgn(x)|x|^p``.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import numpy as np

__all__ = ["KINDS", "ReferenceLoop", "odd_power", "sig", "sign_fn", "two_link"]

KINDS = ("hfna", "ft-no-compensation", "smc-sign", "pd-consensus", "ntsm")
TABLES = {"hfna": "hfna", "ft-no-compensation": "hfna", "smc-sign": "hfna", "pd-consensus": "pd", "ntsm": "ntsm"}
PHYSICAL = ("m1", "m2", "l1", "l2", "chi1", "chi2")


# ---------------------------------------------------------------------------------------------- elementary maps
def sig(x: np.ndarray, p: float) -> np.ndarray:
    """``sgn(x)|x|^p`` element-wise."""
    return np.sign(x) * np.abs(x) ** p


def odd_power(x: np.ndarray, r: Fraction) -> np.ndarray:
    """``x^r`` with the parity rule: reduced numerator odd -> ``sgn(x)|x|^r``, even -> ``|x|^r``."""
    r = Fraction(r)
    if r <= 0 or r.denominator % 2 == 0:
        raise ValueError(f"odd power {r}: expected a positive exponent with an odd reduced denominator")
    ax = np.abs(x) ** float(r)
    return np.sign(x) * ax if r.numerator % 2 else ax


def sign_fn(x: np.ndarray, mode: str, width: float) -> np.ndarray:
    """The ``sgn(s)`` of eq. (6): ``tanh(x/width)``, ``clip(x/width, -1, 1)`` or the exact sign."""
    if mode == "tanh":
        return np.tanh(x / width)
    if mode == "sat":
        return np.clip(x / width, -1.0, 1.0)
    if mode == "sign":
        return np.sign(x)
    raise ValueError(f"sign mode {mode!r}")


def two_link(lam: np.ndarray, g: float, q: np.ndarray, qd: np.ndarray):
    r"""Terms of eq. (2) for N two-link arms: ``H`` (N, 2, 2), ``C`` (N, 2, 2), ``G`` (N, 2).

    :math:`H=\begin{bmatrix}\lambda_1+2\lambda_2c_2&\lambda_3+\lambda_2c_2\\ \lambda_3+\lambda_2c_2&\lambda_3
    \end{bmatrix}`, :math:`C=\begin{bmatrix}-\lambda_2s_2\dot q_2&-\lambda_2s_2(\dot q_1+\dot q_2)\\
    \lambda_2s_2\dot q_1&0\end{bmatrix}`, :math:`G=g\,(\lambda_4c_1+\lambda_5c_{12},\ \lambda_5c_{12})`.
    """
    l1, l2, l3, l4, l5 = lam.T
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    H = np.empty((len(q), 2, 2))
    H[:, 0, 0] = l1 + 2 * l2 * c2
    H[:, 0, 1] = H[:, 1, 0] = l3 + l2 * c2
    H[:, 1, 1] = l3
    C = np.zeros((len(q), 2, 2))
    C[:, 0, 0] = -l2 * s2 * qd[:, 1]
    C[:, 0, 1] = -l2 * s2 * (qd[:, 0] + qd[:, 1])
    C[:, 1, 0] = l2 * s2 * qd[:, 0]
    c12 = np.cos(q[:, 0] + q[:, 1])
    G = g * np.stack([l4 * np.cos(q[:, 0]) + l5 * c12, l5 * c12], axis=-1)
    return H, C, G


def _lambdas(table: dict[str, Any], n: int) -> np.ndarray:
    r"""``(N, 5)`` lambda parameters from masses, lengths, centre distances, :math:`I_k=m_kl_k^2/3`."""
    m1, m2, l1, l2, c1, c2 = (np.broadcast_to(np.asarray(table[k], float), (n,)) for k in PHYSICAL)
    I1, I2 = m1 * l1**2 / 3, m2 * l2**2 / 3
    return np.stack([m1 * c1**2 + m2 * (l1**2 + c2**2) + I1 + I2, m2 * l1 * c2, m2 * c2**2 + I2,
                     m1 * c1 + m2 * l1, m2 * c2], axis=-1)


def _leader(cfg: dict[str, Any]):
    """``t -> (x0, v0, a0)``, each of shape (2,), for a circle, sinusoid or polynomial leader."""
    kind = cfg["kind"]
    if kind == "circle":
        R, w, ph = float(cfg["radius"]), float(cfg["omega"]), float(cfg.get("phase", 0.0))
        c = np.asarray(cfg.get("center", [0.0, 0.0]), float)

        def circle(t: float):
            u = np.array([math.cos(w * t + ph), math.sin(w * t + ph)])
            return c + R * u, R * w * np.array([-u[1], u[0]]), -R * w * w * u
        return circle
    if kind == "sinusoid":
        arrs = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, float)) for v in (
            cfg["amplitude"], cfg["omega"], cfg.get("phase") or 0.0, cfg.get("offset") or 0.0)))
        A, w, ph, off = (np.broadcast_to(a, (2,)) for a in arrs)

        def sinusoid(t: float):
            th = w * t + ph
            return off + A * np.sin(th), A * w * np.cos(th), -A * w * w * np.sin(th)
        return sinusoid
    if kind == "polynomial":
        cf = np.asarray(cfg["coefficients"], float)              # (degree + 1, d): x0 = sum_k c_k t^k
        k = np.arange(len(cf))

        def polynomial(t: float):
            return ((t ** k) @ cf, (k[1:] * t ** k[:-1]) @ cf[1:],
                    (k[2:] * (k[2:] - 1) * t ** k[:-2]) @ cf[2:])
        return polynomial
    raise ValueError(f"leader kind {kind!r} is not supported by the reference")


# ---------------------------------------------------------------------------------------------- closed loop
def rkc_step(f, t: float, x: np.ndarray, h: float, s: int, eps: float = 2 / 13) -> np.ndarray:
    """One step of the s-stage Runge-Kutta-Chebyshev method in its three-term recurrence form (Sommeijer,
    Shampine & Verwer, J. Comput. Appl. Math. 88, 1997, eqs. (2.5)-(2.9), stage times c_j of eq. (2.10)), with
    the Chebyshev values from numpy's Chebyshev class: written from the paper, independently of the Butcher
    table that cftlab derives. ``f(t, y)``."""
    from numpy.polynomial import Chebyshev

    w0 = 1 + eps / s**2
    T = [Chebyshev.basis(j) for j in range(s + 1)]
    Tv = [float(p(w0)) for p in T]
    d1 = [float(p.deriv(1)(w0)) for p in T]
    d2 = [float(p.deriv(2)(w0)) for p in T]
    w1 = d1[s] / d2[s]
    b = [0.0] * (s + 1)
    for j in range(2, s + 1):
        b[j] = d2[j] / d1[j] ** 2
    b[0] = b[1] = b[2]
    a = [1 - b[j] * Tv[j] for j in range(s + 1)]
    c = [0.0] * (s + 1)
    for j in range(2, s + 1):
        c[j] = d1[s] / d2[s] * d2[j] / d1[j]
    c[1] = c[2] / d1[2]
    F0 = f(t, x)
    Y = [x, x + b[1] * w1 * h * F0]
    for j in range(2, s + 1):
        mu, nu = 2 * b[j] * w0 / b[j - 1], -b[j] / b[j - 2]
        mut = 2 * b[j] * w1 / b[j - 1]
        Y.append((1 - mu - nu) * x + mu * Y[-1] + nu * Y[-2] + mut * h * f(t + c[j - 1] * h, Y[-1])
                 - a[j - 1] * mut * h * F0)
    return Y[-1]


class ReferenceLoop:
    """The closed loop of eqs. (2), (6), (7) built from a raw scenario mapping (``tomllib.loads`` output)."""

    def __init__(self, data: dict[str, Any]) -> None:
        gr = data["graph"]
        base = int(gr.get("index_base", 1))
        N = self.N = int(gr["n_robots"])
        self.d = 2
        # graph: edge [j, i, a_ij] = robot i receives from j; l_ii = sum_j a_ij, l_ij = -a_ij
        A = np.zeros((N, N))
        for j, i, a in gr["edges"]:
            A[int(i) - base, int(j) - base] += float(a)
        self.L = np.diag(A.sum(axis=1)) - A
        self.b = np.zeros(N)
        for i, bi in gr["pinning"]:
            self.b[int(i) - base] = float(bi)
        self.cluster_of = np.full(N, -1)
        for k, members in enumerate(gr["clusters"]):
            for i in members:
                if self.cluster_of[int(i) - base] < 0:
                    self.cluster_of[int(i) - base] = k
        self.leaders = [_leader(lc) for lc in data["leaders"]]
        self.offsets = np.asarray(data["formation"]["offsets"], float)          # r_i, (N, d)
        rob = data["robots"]
        self.g = float(rob.get("g", 9.8))
        self.lam, self.lam0 = _lambdas(rob["true"], N), _lambdas(rob["nominal"], N)
        dist = data.get("disturbance", {})
        self.dist_kind = dist.get("kind", "sinusoid")
        self.dist = [np.asarray(dist.get(k, v), float) for k, v in
                     (("amplitude", [-0.1, -0.1]), ("omega", [1.0, 1.0]), ("phase", [0.0, -math.pi / 2]))]
        act = data.get("actuator", {})
        self.act_kind = act.get("kind", "deadzone")
        self.delta_h, self.delta_l = float(act.get("delta_h", 0.5)), float(act.get("delta_l", -0.5))
        self.right = [float(c) for c in act.get("right", [1.0, -0.3, 0.0])]
        self.left = [float(c) for c in act.get("left", [0.8, 0.0, -0.2])]
        self.saturation = act.get("saturation")
        ob = data.get("observer", {})
        self.obs_sigma = np.asarray(ob.get("sigma", [8.0, 9.0, 10.0]), float)[:, None]
        self.obs_eta = np.asarray(ob.get("eta", [8.0, 9.0, 10.0]), float)[:, None]
        self.obs_hi = ob.get("m1", 2) / ob.get("n1", 1)
        self.obs_lo = ob.get("m2", 1) / ob.get("n2", 2)
        self.varsigma = float(ob.get("varsigma", 0.0))
        self.obs_n = [int(ob.get(k, v)) for k, v in (("n1", 1), ("m1", 2), ("m2", 1), ("n2", 2))]
        self._controller(data.get("controller", {}))
        ini = data.get("initial", {})
        self.q_range, self.qd_range = ini.get("q", [-5.0, 5.0]), ini.get("qd", [-0.2, 0.2])
        self.blocks = {"q": (N, 2), "qd": (N, 2), "xi": (N, 3, 2), "Khat": (N, self.m, 2), "varpi": (N,)}

    def _controller(self, table: dict[str, Any]) -> None:
        self.kind = table.get("kind", "hfna")
        if self.kind not in KINDS:
            raise ValueError(f"controller.kind = {self.kind!r}")
        # the top-level keys are the chosen kind's table (or its sub-table [controller.<table>]); the other
        # kinds' tables are sub-tables
        tab = TABLES[self.kind]
        own = {k: v for k, v in table.items() if k != "kind" and not (k in TABLES.values() and isinstance(v, dict))}
        own.update(table.get(tab, {}))
        c = own if tab == "hfna" else table.get("hfna", {})
        pd = own if tab == "pd" else table.get("pd", {})
        nt = own if tab == "ntsm" else table.get("ntsm", {})
        self.sigma0, self.eta0 = float(c.get("sigma0", 1.0)), float(c.get("eta0", 1.0))
        self.sigma4, self.eta4 = float(c.get("sigma4", 1.0)), float(c.get("eta4", 1.0))
        m3, n3, m4, n4 = (int(c.get(k, v)) for k, v in (("m3", 9), ("n3", 5), ("m4", 7), ("n4", 9)))
        self.m3, self.n3, self.m4, self.n4 = m3, n3, m4, n4
        self.a = Fraction(m3, n3) - Fraction(m4, n4)                  # exponent of D_i = eta0 + sigma0 e^a
        beta = np.asarray((nt if self.kind == "ntsm" else c).get("beta", 50.0), float)
        self.beta = beta[:, None] if beta.ndim else beta
        self.alpha1, self.alpha2 = float(c.get("alpha1", 0.1)), float(c.get("alpha2", 1.01))
        self.sign = "sign" if self.kind == "smc-sign" else (nt if self.kind == "ntsm" else c).get("sign", "tanh")
        self.width = float((nt if self.kind == "ntsm" else c).get("boundary_layer", 0.05))
        self.leakage = float(c.get("leakage", 0.0))
        self.update_law = c.get("update_law", "paper")
        start = c.get("adapt_start", 0.0)
        if start == "Te":    # observer bound, eq. (15): n1/(sigma_min (m1 - n1)) + n2/(eta_min (n2 - m2))
            start = (self.obs_n[0] / (self.obs_sigma.min() * (self.obs_n[1] - self.obs_n[0]))
                     + self.obs_n[3] / (self.obs_eta.min() * (self.obs_n[3] - self.obs_n[2])))
        self.t_adapt = float(start)
        self.khat_max = c.get("khat_max")
        self.khat_boundary_tol = float(c.get("khat_boundary_tol", 1e-9))   # on the bound from (1 - tol) khat_max^2
        self.varpi_max = c.get("varpi_max")
        self.compensation = self.kind in ("hfna", "smc-sign")
        self.kp, self.kd = float(pd.get("kp", 100.0)), float(pd.get("kd", 20.0))
        self.nt_gamma, self.nt_k = float(nt.get("gamma", 1.0)), float(nt.get("k", 5.0))
        self.nt_p, self.nt_q = int(nt.get("p", 9)), int(nt.get("q", 7))
        if self.kind == "ntsm" and beta.ndim:
            raise ValueError("the ntsm baseline takes one beta for all robots")
        # RBF network, eq. (4): centres rho_j = c_j * 1 on the diagonal of [low, high]^4, z = col(q, qd)
        rb = c.get("rbf", {})
        self.m = int(rb.get("n_neurons", 10))
        lo, hi = rb.get("center_range", [-2 * math.pi, 2 * math.pi])
        self.centers = np.repeat(np.linspace(lo, hi, self.m)[:, None], 4, axis=1)        # (m, 4)
        width = rb.get("width", 20.0)
        if width == "haykin":           # iota = d_max / sqrt(2 m), d_max the largest centre distance
            dmax = np.sqrt(((self.centers[:, None] - self.centers[None]) ** 2).sum(-1)).max()
            width = dmax / math.sqrt(2 * self.m)
        self.rbf_denom = (2.0 if rb.get("form", "half") == "half" else 1.0) * float(width) ** 2

    # ------------------------------------------------------------------------------------------ parts
    def leader_gamma(self, t: float) -> np.ndarray:
        """``gamma_k = col(x0_k, v0_k, a0_k)`` of every leader, shape (K, 3, d)."""
        return np.stack([np.stack(ld(t)) for ld in self.leaders])

    def arm_terms(self, q: np.ndarray, qd: np.ndarray, nominal: bool = False):
        """``(H, C, G)`` of eq. (2) with the true (default) or nominal parameters."""
        return two_link(self.lam0 if nominal else self.lam, self.g, q, qd)

    def actuator(self, tau: np.ndarray) -> np.ndarray:
        r"""Deadzone :math:`\psi(\tau)` (slopes :math:`c_0+c_s\sin\tau+c_c\cos\tau`), then optional saturation."""
        psi = tau.copy()
        if self.act_kind == "deadzone":
            gr = self.right[0] + self.right[1] * np.sin(tau) + self.right[2] * np.cos(tau)
            gl = self.left[0] + self.left[1] * np.sin(tau) + self.left[2] * np.cos(tau)
            psi = np.where(tau >= self.delta_h, gr * (tau - self.delta_h),
                           np.where(tau <= self.delta_l, gl * (tau - self.delta_l), 0.0))
        if self.saturation is not None:
            psi = np.clip(psi, -self.saturation, self.saturation)
        return psi

    def disturbance(self, t: float) -> np.ndarray:
        """``d(t)`` of shape (d,), the same for every robot: ``A_k cos(w_k t + phi_k)`` or zero."""
        if self.dist_kind == "none":
            return np.zeros(2)
        A, w, ph = self.dist
        return A * np.cos(w * t + ph)

    def observer(self, t: float, xi: np.ndarray) -> np.ndarray:
        r"""Eq. (7), with :math:`\Phi_i=\sum_ja_{ij}(\xi_i-\xi_j)+b_i(\xi_i-\gamma_{k(i)})` row by row:

        :math:`\dot{\hat x}=\hat v-\sigma_1\mathrm{sig}(\Phi^x)^{m_1/n_1}-\eta_1\mathrm{sig}(\Phi^x)^{m_2/n_2}`,
        likewise :math:`\dot{\hat v}` with :math:`\hat a`, and :math:`\dot{\hat a}` without drift but with the
        optional :math:`-\varsigma\,\mathrm{sgn}(\Phi^a)`.
        """
        gam = self.leader_gamma(t)[self.cluster_of]                                  # (N, 3, d)
        Phi = (self.L @ xi.reshape(self.N, -1)).reshape(xi.shape) + self.b[:, None, None] * (xi - gam)
        dxi = -(self.obs_sigma * sig(Phi, self.obs_hi) + self.obs_eta * sig(Phi, self.obs_lo))
        dxi[:, :2] += xi[:, 1:]
        dxi[:, 2] -= self.varsigma * np.sign(Phi[:, 2])
        return dxi

    def features(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        r""":math:`\varphi_j(z)=\exp(-\|z-\rho_j\|^2/(2\iota^2))` (form "half") or :math:`/\iota^2` ("full")."""
        z = np.concatenate([q, qd], axis=-1)                                            # (N, 4)
        return np.exp(-((z[:, None, :] - self.centers[None]) ** 2).sum(-1) / self.rbf_denom)

    def control(self, t, q, qd, xi, K, varpi):
        r"""Local layer: eq. (6) (HFNA and its two variants) or a comparison law.

        HFNA, with :math:`\hat e=q-r-\hat x`, :math:`\dot{\hat e}=\dot q-\hat v`, :math:`a=m_3/n_3-m_4/n_4`:
        :math:`D=\eta_0+\sigma_0\hat e^a`, :math:`w=\dot{\hat e}/D`, :math:`\hat s=\hat e+w^{n_4/m_4}`,
        :math:`\Gamma=-\sigma_0a\hat e^{a-1}`, :math:`\delta=\sigma_4\hat s^{m_3/n_3}+\eta_4\hat s^{m_4/n_4}`,
        :math:`\tau_2=C_0\dot q+G_0+H_0[\hat a-\Gamma\dot{\hat e}^2/D-\tfrac{m_4}{n_4}D^2w^{(2m_4-n_4)/m_4}-\delta]`,
        :math:`\tau_1=-\hat K^{\mathsf T}\varphi-(\beta+\hat\varpi)\mathrm{sgn}(\hat s)`,
        :math:`\dot{\hat K}=\alpha_1\varphi\hat s^{\mathsf T}`, :math:`\dot{\hat\varpi}=\alpha_2\|\hat s\|_1`.
        Options: ``update_law = "lyapunov"`` puts :math:`y=H_0^{-1}(N\circ\hat s)`,
        :math:`N=\tfrac{n_4}{m_4}|w|^{(n_4-m_4)/m_4}/D`, in place of :math:`\hat s` in the sign term and both
        updates; no adaptation before ``adapt_start``; ``khat_max`` projects :math:`\dot{\hat K}` onto the
        tangent of the ball :math:`\|\hat K\|_F\le K_{\max}` when on or outside it and moving out;
        ``varpi_max`` stops :math:`\hat\varpi` from growing beyond its bound.
        Returns a dict of ``e_hat, ed_hat, s, tau1, tau2, nn, dK, dvarpi``.
        """
        e, ed, ah = q - self.offsets - xi[:, 0], qd - xi[:, 1], xi[:, 2]
        H0, C0, G0 = self.arm_terms(q, qd, nominal=True)
        base = np.einsum("nij,nj->ni", C0, qd) + G0                                   # C0 qd + G0
        nn, dK, dv = np.zeros_like(q), np.zeros_like(K), np.zeros_like(varpi)
        if self.kind == "pd-consensus":
            s = ed + (self.kp / self.kd) * e
            tau1 = -self.kp * e - self.kd * ed
            tau2 = base + np.einsum("nij,nj->ni", H0, ah)
        elif self.kind == "ntsm":       # Feng, Yu & Man (2002): s = e + ed^(p/q)/gamma
            r = Fraction(self.nt_p, self.nt_q)
            s = e + odd_power(ed, r) / self.nt_gamma
            inner = ah - self.nt_gamma * (self.nt_q / self.nt_p) * odd_power(ed, 2 - r)
            tau2 = base + np.einsum("nij,nj->ni", H0, inner)
            tau1 = -(self.nt_k + float(self.beta)) * sign_fn(s, self.sign, self.width)
        else:
            m4, n4 = self.m4, self.n4
            D = self.eta0 + self.sigma0 * odd_power(e, self.a)
            w = ed / D
            s = e + odd_power(w, Fraction(n4, m4))
            Gam = -self.sigma0 * float(self.a) * odd_power(e, self.a - 1)
            delta = self.sigma4 * odd_power(s, Fraction(self.m3, self.n3)) + self.eta4 * odd_power(s, Fraction(m4, n4))
            inner = ah - Gam * ed * ed / D - (m4 / n4) * D * D * odd_power(w, Fraction(2 * m4 - n4, m4)) - delta
            tau2 = base + np.einsum("nij,nj->ni", H0, inner)
            if self.compensation:
                y = s
                if self.update_law == "lyapunov":
                    Nf = (n4 / m4) * np.abs(w) ** ((n4 - m4) / m4) / D
                    y = np.linalg.solve(H0, (Nf * s)[..., None])[..., 0]
                phi = self.features(q, qd)                                              # (N, m)
                nn = np.einsum("nmd,nm->nd", K, phi)                                    # K^T phi
                tau1 = -nn - (self.beta + varpi[:, None]) * sign_fn(y, self.sign, self.width)
                if t >= self.t_adapt:
                    dK = self.alpha1 * phi[:, :, None] * y[:, None, :] - self.leakage * K
                    dv = self.alpha2 * np.abs(y).sum(-1) - self.leakage * varpi
                    if self.khat_max is not None:
                        nk2 = (K * K).sum(axis=(1, 2))
                        inner = (K * dK).sum(axis=(1, 2))
                        out = (nk2 >= (1 - self.khat_boundary_tol) * float(self.khat_max) ** 2) & (inner > 0)
                        dK = np.where(out[:, None, None], dK - K * (inner / np.where(out, nk2, 1.0))[:, None, None],
                                      dK)
                    if self.varpi_max is not None:
                        dv = np.where((varpi >= float(self.varpi_max)) & (dv > 0), 0.0, dv)
            else:                                                  # ft-no-compensation: Khat = 0, varpi = 0
                tau1 = -self.beta * sign_fn(s, self.sign, self.width)
        return {"e_hat": e, "ed_hat": ed, "s": s, "tau1": tau1, "tau2": tau2, "nn": nn, "dK": dK, "dvarpi": dv}

    # ------------------------------------------------------------------------------------------ evaluation
    def _evaluate(self, t: float, st: dict[str, np.ndarray]):
        q, qd, xi, K, varpi = (np.asarray(st[k], float) for k in self.blocks)
        c = self.control(t, q, qd, xi, K, varpi)
        tau = c["tau1"] + c["tau2"]
        psi = self.actuator(tau)
        H, C, G = self.arm_terms(q, qd)
        dist = self.disturbance(t)
        Cqd = np.einsum("nij,nj->ni", C, qd)
        qdd = np.linalg.solve(H, (psi - Cqd - G - dist)[..., None])[..., 0]          # eq. (2)
        dx = {"q": qd.copy(), "qd": qdd, "xi": self.observer(t, xi), "Khat": c["dK"], "varpi": c["dvarpi"]}
        # lumped uncertainty F_i (eq. (3)): what the nominal model misses, and the NN residual eps = F - K^T phi
        H0, C0, G0 = self.arm_terms(q, qd, nominal=True)
        F = (np.einsum("nij,nj->ni", H0 - H, qdd) + np.einsum("nij,nj->ni", C0 - C, qd) + (G0 - G)
             - dist - (tau - psi))
        gam = self.leader_gamma(t)
        sg = {"s": c["s"], "e_hat": c["e_hat"], "ed_hat": c["ed_hat"], "tau": tau, "tau1": c["tau1"],
              "tau2": c["tau2"], "psi": psi, "qdd": qdd, "F": F, "eps": F - c["nn"],
              "x0": gam[:, 0], "v0": gam[:, 1], "a0": gam[:, 2]}
        return dx, sg

    def rhs(self, t: float, state: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Time derivative of every state block (same keys and shapes as ``state``)."""
        return self._evaluate(t, state)[0]

    def signals(self, t: float, state: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``s, e_hat, ed_hat, tau, tau1, tau2, psi, qdd, F, eps`` (N, d) and ``x0, v0, a0`` (K, d)."""
        return self._evaluate(t, state)[1]

    def initial(self, seed: int) -> dict[str, np.ndarray]:
        """``q ~ U(initial.q)``, then ``qd ~ U(initial.qd)`` (one generator); observer and adaptive states at 0."""
        rng = np.random.default_rng(seed)
        st = {k: np.zeros(shp) for k, shp in self.blocks.items()}
        st["q"] = rng.uniform(self.q_range[0], self.q_range[1], size=(self.N, 2))
        st["qd"] = rng.uniform(self.qd_range[0], self.qd_range[1], size=(self.N, 2))
        return st

    # ------------------------------------------------------------------------------------------ integration
    def pack(self, state: dict[str, np.ndarray]) -> np.ndarray:
        return np.concatenate([np.asarray(state[k], float).reshape(-1) for k in self.blocks])

    def unpack(self, x: np.ndarray) -> dict[str, np.ndarray]:
        out, o = {}, 0
        for k, shp in self.blocks.items():
            n = math.prod(shp)
            out[k], o = x[o:o + n].reshape(shp).copy(), o + n
        return out

    def integrate(self, state: dict[str, np.ndarray], t_end: float, dt: float, method: str = "rk4",
                  record_every: float | None = None):
        """Fixed-step integration from t = 0; returns ``(times, states)`` recorded at t = 0 and every
        ``record_every`` (default ``t_end``: the initial and the final state). Time points are ``k * dt``."""
        n = round(t_end / dt)
        every = t_end if record_every is None else record_every
        stride = round(every / dt)
        for name, span, k in (("t_end", t_end, n), ("record_every", every, stride)):
            if k < 1 or abs(k * dt - span) > 1e-9 * max(1.0, span):
                raise ValueError(f"{name} = {span}: expected a positive multiple of dt = {dt}")
        f = lambda t, x: self.pack(self.rhs(t, self.unpack(x)))  # noqa: E731
        x = self.pack(state)
        times, states = [0.0], [self.unpack(x)]
        for k in range(1, n + 1):
            t, h = (k - 1) * dt, dt
            if method == "rk4":
                k1 = f(t, x)
                k2 = f(t + h / 2, x + (h / 2) * k1)
                k3 = f(t + h / 2, x + (h / 2) * k2)
                k4 = f(t + h, x + h * k3)
                x = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
            elif method == "heun":
                k1 = f(t, x)
                x = x + (h / 2) * (k1 + f(t + h, x + h * k1))
            elif method == "euler":
                x = x + h * f(t, x)
            elif method.startswith("rkc"):  # the recurrence form, not the package's Butcher table
                x = rkc_step(f, t, x, h, int(method[3:]))
            else:
                raise ValueError(f"method = {method!r}")
            if k % stride == 0:
                times.append(k * dt)
                states.append(self.unpack(x))
        return np.asarray(times), states

    # ------------------------------------------------------------------------------------------ sampled data
    def integrate_sampled(self, state: dict[str, np.ndarray], t_end: float, dt: float, period: float,
                          delay: bool = False, obs_period: float | None = None, resolution: float | None = None,
                          velocity: str = "exact", method: str = "rk4") -> dict[str, np.ndarray]:
        r"""RK4 (or ``rkcS``) from t = 0 to t_end of the plant under a sampled controller (zero-order hold),
        written out apart from :meth:`integrate`: at :math:`t_k=kT` the law on
        :math:`q_m=\Delta\lfloor q/\Delta+1/2\rceil` (with a resolution) and :math:`\dot q_m` (the plant's, or
        :math:`(q_m(t_k)-q_m(t_{k-1}))/T`), its adaptive state advanced by :math:`T` times its derivative, its
        torque held until :math:`t_{k+1}` (with ``delay``, from :math:`t_{k+1}` until :math:`t_{k+2}`); with
        ``obs_period``, the observer is the forward-Euler recursion of its period, held between its samples.
        Returns the final state."""
        n, kc = round(t_end / dt), round(period / dt)
        ko = round(obs_period / dt) if obs_period else 0
        st = {k: np.array(v, float) for k, v in state.items()}

        def quant(q: np.ndarray) -> np.ndarray:
            return q if not resolution else resolution * np.floor(q / resolution + 0.5)

        hold = np.zeros((self.N, self.d))
        pending = np.zeros((self.N, self.d))
        q_prev = quant(st["q"])

        def f(t: float, x: np.ndarray) -> np.ndarray:   # plant (and a continuous observer) under the held torque
            s = self.unpack(x)
            psi = self.actuator(hold)
            H, C, G = self.arm_terms(s["q"], s["qd"])
            rhs = psi - np.einsum("nij,nj->ni", C, s["qd"]) - G - self.disturbance(t)
            dx = {k: np.zeros_like(v) for k, v in s.items()}
            dx["q"], dx["qd"] = s["qd"], np.linalg.solve(H, rhs[..., None])[..., 0]
            if not ko:
                dx["xi"] = self.observer(t, s["xi"])
            return self.pack(dx)

        for k in range(n):
            t = k * dt
            if k % kc == 0:
                qm = quant(st["q"])
                qdm = (qm - q_prev) / period if velocity == "difference" else st["qd"]
                c = self.control(t, qm, qdm, st["xi"], st["Khat"], st["varpi"])
                st["Khat"] = st["Khat"] + period * c["dK"]
                st["varpi"] = st["varpi"] + period * c["dvarpi"]
                new = c["tau1"] + c["tau2"]
                if delay:
                    hold, pending = pending, new
                else:
                    hold = new
                q_prev = qm
            if ko and k % ko == 0:
                st["xi"] = st["xi"] + obs_period * self.observer(t, st["xi"])
            x = self.pack(st)
            if method.startswith("rkc"):
                st = self.unpack(rkc_step(f, t, x, dt, int(method[3:])))
                continue
            k1 = f(t, x)
            k2 = f(t + dt / 2, x + (dt / 2) * k1)
            k3 = f(t + dt / 2, x + (dt / 2) * k2)
            k4 = f(t + dt, x + dt * k3)
            st = self.unpack(x + (dt / 6) * (k1 + 2 * k2 + 2 * k3 + k4))
        return st
