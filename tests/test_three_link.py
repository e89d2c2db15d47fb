"""ThreeLinkArm: closed-form M, C, g against an independent kinetic/potential-energy oracle.

The oracle builds the centre-of-mass Jacobians of the three links from planar kinematics written out here
in plain numpy (column j of link k: z x (p_k - o_j)), so it shares no formula with the model's eq. (3L.1-4).
"""

import numpy as np
import pytest
from pydantic import ValidationError

from cftlab.errors import ConfigError
from cftlab.model.robots import two_link
from cftlab.model.robots.three_link import ThreeLinkArm, ThreeLinkConfig, default_parameters
from cftlab.model.robots.two_link import TwoLinkArm

G0 = 9.8
KEYS = ("m1", "m2", "m3", "l1", "l2", "l3", "chi1", "chi2", "chi3")


def random_physical(n=4, seed=0, inertias=True):
    """n robots with clearly different parameters; I about the centre of mass (or None: uniform rod)."""
    rng = np.random.default_rng(seed)
    p = {}
    for k in (1, 2, 3):
        p[f"m{k}"] = rng.uniform(0.3, 2.0, n)
        p[f"l{k}"] = rng.uniform(0.2, 0.8, n)
        p[f"chi{k}"] = rng.uniform(0.1, 1.0, n) * p[f"l{k}"]
        p[f"I{k}"] = rng.uniform(0.2, 2.0, n) * p[f"m{k}"] * p[f"l{k}"] ** 2 / 12 if inertias else None
    return p


def inertias_of(p):
    return [p[f"I{k}"] if p.get(f"I{k}") is not None else p[f"m{k}"] * p[f"l{k}"] ** 2 / 12 for k in (1, 2, 3)]


# --- oracle: plain planar kinematics of one robot ------------------------------------------------------


def kinematics(p, r, q):
    """Centre-of-mass positions (3, 2) and Jacobians Jv (3, 2, 3), Jw (3, 3) of robot r at q (3,)."""
    th = np.cumsum(q)
    u = np.stack([np.cos(th), np.sin(th)], -1)  # unit vector along each link
    o = [np.zeros(2), p["l1"][r] * u[0], p["l1"][r] * u[0] + p["l2"][r] * u[1]]  # joint origins
    pc = np.array([o[k] + p[f"chi{k + 1}"][r] * u[k] for k in range(3)])
    Jv = np.zeros((3, 2, 3))
    Jw = np.zeros((3, 3))
    for k in range(3):
        for j in range(k + 1):
            d = pc[k] - o[j]
            Jv[k, :, j] = [-d[1], d[0]]  # z x d
            Jw[k, j] = 1.0
    return pc, Jv, Jw


def oracle_M(p, r, q):
    _, Jv, Jw = kinematics(p, r, q)
    inert = inertias_of(p)
    return sum(p[f"m{k + 1}"][r] * Jv[k].T @ Jv[k] + inert[k][r] * np.outer(Jw[k], Jw[k]) for k in range(3))


def oracle_U(p, r, q):
    pc, _, _ = kinematics(p, r, q)
    return G0 * sum(p[f"m{k + 1}"][r] * pc[k, 1] for k in range(3))


def oracle_g(p, r, q):
    _, Jv, _ = kinematics(p, r, q)
    return G0 * sum(p[f"m{k + 1}"][r] * Jv[k, 1, :] for k in range(3))


def oracle_C(p, r, q, qd, h=1e-5):
    """Christoffel symbols of the first kind with central-difference derivatives of the oracle M."""
    dM = np.array([(oracle_M(p, r, q + h * e) - oracle_M(p, r, q - h * e)) / (2 * h) for e in np.eye(3)])
    # dM[i, k, j] = d M_kj / d q_i ;  C_kj = sum_i 1/2 (dM_i[k,j] + dM_j[k,i] - dM_k[i,j]) qd_i
    return 0.5 * (np.einsum("ikj,i->kj", dM, qd) + np.einsum("jki,i->kj", dM, qd)
                  - np.einsum("kij,i->kj", dM, qd))


@pytest.fixture(scope="module")
def phys():
    return random_physical(4, seed=0, inertias=True)


@pytest.fixture(scope="module")
def arm(phys):
    return ThreeLinkArm.from_physical(**phys, g=G0)


# --- 1. M symmetric positive definite ------------------------------------------------------------------


@pytest.mark.parametrize("inertias", [True, False])
def test_mass_matrix_spd(inertias):
    p = random_physical(4, seed=1 if inertias else 2, inertias=inertias)
    arm = ThreeLinkArm.from_physical(**p, g=G0)
    assert (arm.kind, arm.dof, arm.n_robots) == ("three_link", 3, 4)
    assert len({tuple(r) for r in np.round(arm.lam, 9)}) == 4  # four different robots
    q = np.random.default_rng(3).uniform(-np.pi, np.pi, (200, 4, 3))
    M = arm.inertia(q)
    assert M.shape == (200, 4, 3, 3)
    np.testing.assert_array_equal(M, np.swapaxes(M, -1, -2))
    ev = np.linalg.eigvalsh(M)
    assert ev.min() > 0
    np.linalg.cholesky(M)  # raises if any is not positive definite


# --- 2. Mdot - 2C skew-symmetric -----------------------------------------------------------------------


def test_mdot_minus_2c_skew(arm):
    rng = np.random.default_rng(4)
    q = rng.uniform(-np.pi, np.pi, (200, 4, 3))
    qd = rng.uniform(-3, 3, (200, 4, 3))
    h = 1e-6
    Mdot = (arm.inertia(q + h * qd) - arm.inertia(q - h * qd)) / (2 * h)
    S = Mdot - 2 * arm.coriolis(q, qd)
    scale = np.abs(Mdot).max()
    assert np.abs(S + np.swapaxes(S, -1, -2)).max() < 1e-7 * scale
    assert np.abs(S).max() > 1e-2 * scale  # not trivially zero
    # C is linear in qd and C(q, 0) = 0
    assert np.abs(arm.coriolis(q, np.zeros_like(qd))).max() == 0.0
    np.testing.assert_allclose(arm.coriolis(q, 2.5 * qd), 2.5 * arm.coriolis(q, qd), rtol=1e-13, atol=1e-13)


# --- 3. independent oracle -----------------------------------------------------------------------------


@pytest.mark.parametrize("inertias", [True, False])
def test_against_energy_oracle(inertias):
    p = random_physical(4, seed=5, inertias=inertias)
    arm = ThreeLinkArm.from_physical(**p, g=G0)
    rng = np.random.default_rng(6)
    q = rng.uniform(-np.pi, np.pi, (20, 4, 3))
    qd = rng.uniform(-3, 3, (20, 4, 3))
    M, C, G = arm.inertia(q), arm.coriolis(q, qd), arm.gravity(q)
    bias = arm.bias(q, qd)
    h = 1e-6
    for s in range(q.shape[0]):
        for r in range(4):
            qs, qds = q[s, r], qd[s, r]
            np.testing.assert_allclose(M[s, r], oracle_M(p, r, qs), rtol=0, atol=1e-12)
            np.testing.assert_allclose(G[s, r], oracle_g(p, r, qs), rtol=0, atol=1e-12)
            # g is the gradient of the potential energy (central differences of U)
            gfd = np.array([(oracle_U(p, r, qs + h * e) - oracle_U(p, r, qs - h * e)) / (2 * h)
                            for e in np.eye(3)])
            np.testing.assert_allclose(G[s, r], gfd, rtol=0, atol=1e-8)
            Co = oracle_C(p, r, qs, qds)
            np.testing.assert_allclose(C[s, r] @ qds, Co @ qds, rtol=0, atol=1e-8)
            np.testing.assert_allclose(C[s, r], Co, rtol=0, atol=1e-8)
            np.testing.assert_allclose(bias[s, r], Co @ qds + oracle_g(p, r, qs), rtol=0, atol=1e-8)


def test_oracle_jacobians_are_position_derivatives(phys):
    """Sanity of the oracle itself: Jv is the derivative of the centre-of-mass positions."""
    q = np.array([0.3, -1.1, 2.0])
    h = 1e-6
    _, Jv, _ = kinematics(phys, 2, q)
    for j, e in enumerate(np.eye(3)):
        d = (kinematics(phys, 2, q + h * e)[0] - kinematics(phys, 2, q - h * e)[0]) / (2 * h)
        np.testing.assert_allclose(Jv[:, :, j], d, atol=1e-9)


# --- 4. energy conservation ----------------------------------------------------------------------------


def test_energy_conserved(arm, phys):
    rng = np.random.default_rng(7)
    q = rng.uniform(-np.pi, np.pi, (4, 3))
    qd = rng.uniform(-2, 2, (4, 3))

    def accel(q, qd):
        return arm.solve(q, -arm.bias(q, qd))

    def energy(q, qd):
        M = arm.inertia(q)
        T = 0.5 * np.einsum("ri,rij,rj->r", qd, M, qd)
        # potential from the oracle, shifted so that its minimum (every link hanging down) is 0
        U = np.array([oracle_U(phys, r, q[r]) for r in range(4)])
        U_min = -G0 * np.array([phys["m1"][r] * phys["chi1"][r]
                                + phys["m2"][r] * (phys["l1"][r] + phys["chi2"][r])
                                + phys["m3"][r] * (phys["l1"][r] + phys["l2"][r] + phys["chi3"][r])
                                for r in range(4)])
        return T + U - U_min

    dt, steps = 5e-4, 2000  # RK4 drift scales as dt^4 here (1e-3: 1.2e-6 on the lightest arm, 5e-4: 9e-8)
    E0 = energy(q, qd)
    drift = np.zeros(4)
    for n in range(steps):
        k1q, k1v = qd, accel(q, qd)
        k2q, k2v = qd + 0.5 * dt * k1v, accel(q + 0.5 * dt * k1q, qd + 0.5 * dt * k1v)
        k3q, k3v = qd + 0.5 * dt * k2v, accel(q + 0.5 * dt * k2q, qd + 0.5 * dt * k2v)
        k4q, k4v = qd + dt * k3v, accel(q + dt * k3q, qd + dt * k3v)
        q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        qd = qd + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if n % 20 == 19:
            drift = np.maximum(drift, np.abs(energy(q, qd) - E0) / E0)
    assert np.isfinite(q).all()
    assert drift.max() < 1e-6, drift
    # the arms really moved (not a trivially conserved rest state)
    assert np.abs(qd).max() > 1.0


# --- 5. two-link limit ---------------------------------------------------------------------------------


def two_link_terms(arm, q, qd):
    """M, C, g of a TwoLinkArm from its compiled laws, called one robot at a time (its features first).

    Not ``arm.inertia``: this calls the laws directly, apart from ``Robot._terms``'s generated evaluator (whose
    module key, in ``load_module``, includes the hint and the laws, so each robot kind gets its own).
    """
    P = arm.params()
    M = np.zeros((*q.shape, 2))
    C = np.zeros((*q.shape, 2))
    G = np.zeros(q.shape)
    F = np.zeros((TwoLinkArm.n_features, 1))
    for s in range(q.shape[0]):
        for i in range(q.shape[1]):
            qs, qds = np.ascontiguousarray(q[s, i]), np.ascontiguousarray(qd[s, i])
            two_link.features(qs, 0, 1, F)   # the arm's trigonometry, which its other laws read
            f = np.ascontiguousarray(F[:, 0])
            two_link.mass(P, i, qs, M[s, i], f)
            two_link.coriolis(P, i, qs, qds, C[s, i], f)
            two_link.gravity(P, i, qs, G[s, i], f)
    return M, C, G



def test_two_link_limit():
    """m3, l3, chi3 -> 0: the first 2 x 2 blocks approach TwoLinkArm (which uses I_k = m_k l_k^2 / 3 in
    addition to m_k chi_k^2; here that value is passed as the centre-of-mass inertia)."""
    m1, m2 = np.array([1.0, 1.3]), np.array([0.8, 0.6])
    l1, l2 = np.array([0.6, 0.7]), np.array([0.5, 0.45])
    chi1, chi2 = 0.5 * l1, np.array([0.25, 0.3])
    two = TwoLinkArm.from_physical(m1, m2, l1, l2, chi1, chi2, g=G0)
    rng = np.random.default_rng(8)
    q = rng.uniform(-np.pi, np.pi, (100, 2, 3))
    qd = rng.uniform(-2, 2, (100, 2, 3))
    M2, C2, G2 = two_link_terms(two, q[..., :2], qd[..., :2])
    errs = {}
    for eps in (1e-6, 1e-12):
        three = ThreeLinkArm.from_physical(m1, m2, eps, l1, l2, np.sqrt(eps), chi1, chi2, 0.5 * np.sqrt(eps),
                                           I1=m1 * l1**2 / 3, I2=m2 * l2**2 / 3, g=G0)
        M3, C3, G3 = three.inertia(q), three.coriolis(q, qd), three.gravity(q)
        errs[eps] = max(np.abs(M3[..., :2, :2] - M2).max(), np.abs(C3[..., :2, :2] - C2).max(),
                        np.abs(G3[..., :2] - G2).max())
        assert errs[eps] < 20 * eps, (eps, errs[eps])  # the difference is O(m3)
    # linear in m3 with no offset: the m3-independent parts agree to rounding (1e-12 -> ~1e-11 absolute)
    assert errs[1e-6] / errs[1e-12] == pytest.approx(1e6, rel=0.05)


# --- 6. configuration ----------------------------------------------------------------------------------


def test_validation_errors(phys):
    bad = {**phys, "m2": phys["m2"].copy()}
    bad["m2"][2] = -0.5
    with pytest.raises(ConfigError, match=r"m2 of robot 2 = -0.5, expected a finite value > 0"):
        ThreeLinkArm.from_physical(**bad)
    bad = {**phys, "chi3": phys["chi3"].copy()}
    bad["chi3"][1] = 1.5 * phys["l3"][1]
    with pytest.raises(ConfigError, match=r"chi3 of robot 1 = .* exceeds l3 = .*expected 0 < chi3 <= l3"):
        ThreeLinkArm.from_physical(**bad)
    bad = {**phys, "I1": phys["I1"].copy()}
    bad["I1"][3] = 0.0
    with pytest.raises(ConfigError, match=r"I1 of robot 3"):
        ThreeLinkArm.from_physical(**bad)
    with pytest.raises(ConfigError, match="different lengths"):
        ThreeLinkArm.from_physical(**{**phys, "m1": [1.0, 2.0]})

    cfg = {k: [0.5] for k in KEYS}
    with pytest.raises(ValidationError, match="m1"):
        ThreeLinkConfig(**{**cfg, "m1": [-1.0]})
    with pytest.raises(ValidationError, match=r"chi2 of robot 1 = 0.9 exceeds l2 = 0.5"):
        ThreeLinkConfig(**{**cfg, "chi2": [0.5, 0.9]})
    with pytest.raises(ConfigError, match=r"m3 has 2 values, expected 1 or N = 3"):
        ThreeLinkArm.from_config(ThreeLinkConfig(**{**cfg, "m3": [0.5, 0.6]}), 3, G0)

    with pytest.raises(ConfigError, match=r"shape \(N, 9\)"):
        ThreeLinkArm(np.ones((2, 5)))
    lam = ThreeLinkArm.from_physical(**phys).lam.copy()
    lam[1, 7] = -lam[1, 7]
    with pytest.raises(ConfigError, match="robot 1 .* not positive definite"):
        ThreeLinkArm(lam)
    ThreeLinkArm(ThreeLinkArm.from_physical(**phys).lam)  # a physical lam passes the grid check


def test_config_broadcast_and_defaults():
    p = default_parameters("true", n=6)
    assert set(p) == set(KEYS) and all(v.shape == (6,) for v in p.values())
    np.testing.assert_allclose([p["m1"][0], p["m2"][0], p["m3"][0]], [1.0, 0.8, 0.5])
    np.testing.assert_allclose(p["m3"], 0.5 * (1 + 0.04 * np.arange(6)))
    np.testing.assert_allclose([p["l1"][5], p["l2"][5], p["l3"][5]], [0.5, 0.4, 0.3])
    np.testing.assert_allclose(p["chi2"], p["l2"] / 2)
    nom = default_parameters("nominal", n=6)
    np.testing.assert_allclose(nom["m2"], 0.8 * p["m2"])
    np.testing.assert_allclose(nom["chi3"], 0.9 * p["chi3"])
    np.testing.assert_allclose(nom["l1"], p["l1"])
    with pytest.raises(ConfigError, match="kind"):
        default_parameters("bogus")

    # scalars broadcast to N via the config; default inertia is the uniform rod: M33 = m3 (l3^2/12 + chi3^2)
    cfg = ThreeLinkConfig(**{k: [float(v[0])] for k, v in p.items()})
    arm = ThreeLinkArm.from_config(cfg, 5, G0)
    assert arm.n_robots == 5
    ref = ThreeLinkArm.from_physical(**{k: v[0] for k, v in p.items()}, g=G0)
    np.testing.assert_allclose(arm.lam, np.repeat(ref.lam, 5, axis=0), rtol=1e-15)
    np.testing.assert_allclose(arm.lam[:, 7], 0.5 * 0.3**2 / 3)
    full = ThreeLinkArm.from_config(ThreeLinkConfig(**{k: v.tolist() for k, v in p.items()}), 6, G0)
    np.testing.assert_allclose(full.lam, ThreeLinkArm.from_table(p, g=G0).lam, rtol=0, atol=0)
    sub = full.subset([1, 4])
    np.testing.assert_array_equal(sub.lam, full.lam[[1, 4]])
