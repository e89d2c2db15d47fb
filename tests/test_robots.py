import numpy as np
import pytest

from cftlab.errors import ConfigError
from cftlab.model.robots import TwoLinkArm, paper_parameters


def arms(paper):
    sc = paper
    out = {}
    for which in ("true", "nominal"):
        tab = getattr(sc.robots, which)
        out[which] = TwoLinkArm.from_table(tab.model_dump(), g=sc.robots.g)
    return out


def test_tables_match_spec_formula(paper):
    for which in ("true", "nominal"):
        tab = getattr(paper.robots, which).model_dump()
        ref = paper_parameters(which)
        for k, v in ref.items():
            np.testing.assert_allclose(tab[k], v, atol=1e-12, err_msg=f"{which}.{k}")


def test_lambda_of_robot_1_matches_spec(paper):
    a = arms(paper)
    np.testing.assert_allclose(a["true"].lam[0], [0.6147, 0.1200, 0.1167, 0.7800, 0.2000], atol=5e-5)
    np.testing.assert_allclose(a["nominal"].lam[0], [0.4705, 0.0864, 0.0857, 0.6000, 0.1440], atol=5e-5)


def test_inertia_spd_on_grid(paper):
    g = np.linspace(-np.pi, np.pi, 25)
    q1, q2 = np.meshgrid(g, g, indexing="ij")
    q = np.stack([q1.ravel(), q2.ravel()], -1)[:, None, :].repeat(10, axis=1)  # (625, 10, 2)
    for which, arm in arms(paper).items():
        H = arm.inertia(q)
        assert H.shape == (625, 10, 2, 2)
        np.testing.assert_array_equal(H, np.swapaxes(H, -1, -2))
        ev = np.linalg.eigvalsh(H)
        assert ev.min() > 0.03, which  # spec §9.1: lambda_min(H) = 0.047 true, 0.037 nominal
        assert ev.min() == pytest.approx(0.047 if which == "true" else 0.037, abs=2e-3)


def test_hdot_minus_2c_skew(paper):
    rng = np.random.default_rng(1)
    q = rng.uniform(-5, 5, (50, 10, 2))
    qd = rng.uniform(-3, 3, (50, 10, 2))
    h = 1e-6
    for arm in arms(paper).values():
        Hdot = (arm.inertia(q + h * qd) - arm.inertia(q - h * qd)) / (2 * h)
        S = Hdot - 2 * arm.coriolis(q, qd)
        assert np.abs(S + np.swapaxes(S, -1, -2)).max() < 1e-9
        assert np.abs(S).max() > 1e-3  # not trivially zero


def test_closed_form_robot1():
    m1, m2, l1, l2, c1, c2, g = 1.0, 0.8, 0.6, 0.5, 0.3, 0.25, 9.8
    I1, I2 = m1 * l1**2 / 3, m2 * l2**2 / 3
    L1 = m1 * c1**2 + m2 * (l1**2 + c2**2) + I1 + I2
    L2, L3, L4, L5 = m2 * l1 * c2, m2 * c2**2 + I2, m1 * c1 + m2 * l1, m2 * c2
    q, qd = np.array([0.3, -0.7]), np.array([0.5, 1.2])
    H = np.array([[L1 + 2 * L2 * np.cos(q[1]), L3 + L2 * np.cos(q[1])], [L3 + L2 * np.cos(q[1]), L3]])
    C = np.array([[-L2 * np.sin(q[1]) * qd[1], -L2 * np.sin(q[1]) * (qd[0] + qd[1])],
                  [L2 * np.sin(q[1]) * qd[0], 0.0]])
    G = np.array([g * L4 * np.cos(q[0]) + g * L5 * np.cos(q[0] + q[1]), g * L5 * np.cos(q[0] + q[1])])
    arm = TwoLinkArm.from_physical(m1, m2, l1, l2, c1, c2, g=g)
    np.testing.assert_allclose(arm.inertia(q[None])[0], H, rtol=0, atol=1e-12)
    np.testing.assert_allclose(arm.coriolis(q[None], qd[None])[0], C, rtol=0, atol=1e-12)
    np.testing.assert_allclose(arm.gravity(q[None])[0], G, rtol=0, atol=1e-12)
    np.testing.assert_allclose(arm.bias(q[None], qd[None])[0], C @ qd + G, atol=1e-12)
    b = np.array([[1.5, -0.4]])
    np.testing.assert_allclose(arm.solve(q[None], b)[0], np.linalg.solve(H, b[0]), atol=1e-12)


def test_bad_parameters_raise():
    with pytest.raises(ConfigError, match="m1"):
        TwoLinkArm.from_physical(-1.0, 0.8, 0.6, 0.5, 0.3, 0.25)
    with pytest.raises(ConfigError, match="positive definite"):
        TwoLinkArm([[0.1, 0.2, 0.1, 1.0, 1.0]])
    with pytest.raises(ConfigError, match="shape"):
        TwoLinkArm([[1.0, 2.0]])
