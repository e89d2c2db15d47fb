"""Leaders, deadzone, disturbance, RBF network, observer and HFNA controller as separate parts."""

import math

import numpy as np
import pytest

from cftlab.actuators import Deadzone, NoDeadzone, Saturation
from cftlab.control import HFNAController, RBFNetwork
from cftlab.disturbances import SinusoidalDisturbance
from cftlab.errors import ConfigError
from cftlab.graph import Topology
from cftlab.leaders import CallableLeader, CircleLeader, LeaderSet, PolynomialLeader, SinusoidLeader
from cftlab.observer import FixedTimeObserver


def test_circle_leader_paper():
    ld = CircleLeader(1.5, 0.5, 2 * math.pi / 3)
    t = 1.7
    x, v, a = ld.state(t)
    th = 0.5 * t + 2 * math.pi / 3
    np.testing.assert_allclose(x, 1.5 * np.array([math.cos(th), math.sin(th)]))
    np.testing.assert_allclose(a, -0.25 * x)
    h = 1e-6
    np.testing.assert_allclose((ld.state(t + h)[0] - ld.state(t - h)[0]) / (2 * h), v, atol=1e-8)
    assert ld.acceleration_bound() == pytest.approx(0.375)
    assert ld.jerk_bound() == pytest.approx(0.1875)
    assert CircleLeader(1.5, 0.5).acceleration_bound() == pytest.approx(LeaderSet([ld]).acceleration_bounds()[0])


def test_leader_set_gamma_matches_states():
    lds = [CircleLeader(1.5, 0.5, k * 2 * math.pi / 3) for k in range(3)]
    s = LeaderSet(lds)
    g = s.gamma(2.3)
    for k, ld in enumerate(lds):
        np.testing.assert_allclose(g[k], np.stack(ld.state(2.3)), atol=1e-15)
    mixed = LeaderSet([lds[0], SinusoidLeader([1.0, 0.5], [2.0, 1.0], dim=2)])
    np.testing.assert_allclose(mixed.gamma(0.4)[1], np.stack(mixed.leaders[1].state(0.4)))


def test_other_leaders_and_bounds():
    sl = SinusoidLeader([1.0, 2.0], [2.0, 1.0])
    assert sl.acceleration_bound() == pytest.approx(math.hypot(4.0, 2.0))
    pl = PolynomialLeader([[0.0, 1.0], [1.0, 0.0], [0.5, 0.0]])  # x = (t + 0.5 t^2, 1)
    x, v, a = pl.state(2.0)
    np.testing.assert_allclose(x, [4.0, 1.0])
    np.testing.assert_allclose(v, [3.0, 0.0])
    np.testing.assert_allclose(a, [1.0, 0.0])
    assert pl.acceleration_bound(10.0) == pytest.approx(1.0)
    cl = CallableLeader(lambda t: ([t, 0.0], [1.0, 0.0], [0.0, 0.0]))
    np.testing.assert_allclose(cl.state(3.0)[0], [3.0, 0.0])
    assert cl.acceleration_bound(5.0) == 0.0
    with pytest.raises(ConfigError, match="radius"):
        CircleLeader(-1.0, 0.5)
    with pytest.raises(ConfigError, match="same dimension"):
        LeaderSet([CircleLeader(1, 1), SinusoidLeader([1, 1, 1], [1, 1, 1])])


def test_paper_deadzone_closed_form():
    dz = Deadzone()  # paper defaults (spec §9.3)
    tau = np.array([-3.0, -0.5, -0.2, 0.0, 0.3, 0.5, 2.0])
    ref = np.array([(0.8 - 0.2 * math.cos(-3.0)) * (-2.5), 0.0, 0.0, 0.0, 0.0, 0.0,
                    (1 - 0.3 * math.sin(2.0)) * 1.5])
    np.testing.assert_allclose(dz(tau), ref)
    # continuous at the breakpoints and sign-preserving
    eps = 1e-9
    assert abs(dz(np.array([0.5 + eps]))[0]) < 1e-8
    t = np.linspace(-20, 20, 4001)
    assert np.all(np.sign(dz(t)) * np.sign(t) >= 0)
    lin = Deadzone.linear(0.2, -0.3, 2.0, 1.5)
    np.testing.assert_allclose(lin(np.array([1.2, -1.3, 0.0])), [2.0, -1.5, 0.0])
    np.testing.assert_allclose(NoDeadzone()(tau), tau)
    np.testing.assert_allclose(Saturation(1.0)(tau), np.clip(tau, -1, 1))
    with pytest.raises(ConfigError, match="delta_l"):
        Deadzone(delta_h=-1.0, delta_l=1.0)
    with pytest.raises(ConfigError, match="reach zero"):
        Deadzone(right=(0.2, -0.3, 0.0))


def test_paper_disturbance():
    d = SinusoidalDisturbance.paper()
    for t in (0.0, 0.7, 3.0):
        np.testing.assert_allclose(d(t), -0.1 * np.array([math.cos(t), math.sin(t)]), atol=1e-15)


def test_rbf_features():
    net = RBFNetwork.diagonal_grid(10, 4, width=20.0)
    np.testing.assert_allclose(net.centers[:, 0], -2 * math.pi + np.arange(10) * 4 * math.pi / 9)
    z = np.array([[0.3, -1.0, 2.0, 0.1]])
    phi = net.features(z)
    ref = np.exp(-((z[:, None, :] - net.centers[None]) ** 2).sum(-1) / (2 * 20.0**2))
    np.testing.assert_allclose(phi, ref, rtol=1e-12)
    full = RBFNetwork(net.centers, 20.0, form="full").features(z)
    np.testing.assert_allclose(full, ref**2, rtol=1e-12)
    K = np.arange(20.0).reshape(10, 2)
    np.testing.assert_allclose(net.output(K, phi[0]), K.T @ phi[0])
    assert RBFNetwork.haykin_width(net.centers) == pytest.approx(np.linalg.norm(net.centers[-1] - net.centers[0])
                                                                 / math.sqrt(20))
    with pytest.raises(ConfigError, match="width"):
        RBFNetwork(net.centers, -1.0)


def test_observer_equilibrium_and_sign():
    # one cluster of 2: 0 pinned, 0 -> 1; at xi = gamma the derivative is the leader chain (A3 gamma)
    topo = Topology.from_edges(2, [(0, 1, 1.0)], {0: 1.0}, [[0, 1]])
    obs = FixedTimeObserver()
    gamma = np.array([[[1.0, 2.0], [0.3, -0.1], [0.05, 0.2]]] * 2)
    d = obs.derivatives(topo.laplacian_sparse(), topo.pinning[:, None, None], gamma.copy(), gamma)
    np.testing.assert_allclose(d[:, 0], gamma[:, 1])
    np.testing.assert_allclose(d[:, 1], gamma[:, 2])
    np.testing.assert_allclose(d[:, 2], 0.0)
    # a scalar error e in x of robot 0 gives -sigma1 sig(e)^2 - eta1 sig(e)^(1/2)
    xi = gamma.copy()
    xi[0, 0, 0] += 0.25
    d = obs.derivatives(topo.laplacian_sparse(), topo.pinning[:, None, None], xi, gamma)
    assert d[0, 0, 0] - gamma[0, 1, 0] == pytest.approx(-8 * 0.0625 - 8 * 0.5)
    with pytest.raises(ConfigError, match="m1/n1"):
        FixedTimeObserver(m1=1, n1=1)
    with pytest.raises(ConfigError, match="sigma"):
        FixedTimeObserver(sigma=(1.0, -1.0, 1.0))


def test_controller_conditions():
    HFNAController()  # the paper's gains are valid
    with pytest.raises(ConfigError, match="m4 < n4"):
        HFNAController(m4=9, n4=9)
    with pytest.raises(ConfigError, match="n4 < 2\\*m4"):
        HFNAController(m4=3, n4=7)
    with pytest.raises(ConfigError, match="1 \\+ m4/n4"):
        HFNAController(m3=7, n3=5)
    with pytest.raises(ConfigError, match="odd integer"):
        HFNAController(m3=8)
    with pytest.raises(ConfigError, match="boundary_layer"):
        HFNAController(boundary_layer=0.0)


def test_sliding_vector_closed_form():
    c = HFNAController()
    e = np.array([[-0.7, 0.4]])
    ed = np.array([[0.3, -1.1]])
    s, D, w = c.sliding(e, ed)
    a = 9 / 5 - 7 / 9
    Dref = 1 + np.abs(e) ** a  # even numerator: |e|^a, so D >= eta0 > 0
    np.testing.assert_allclose(D, Dref)
    wref = ed / Dref
    np.testing.assert_allclose(s, e + np.sign(wref) * np.abs(wref) ** (9 / 7))
    # on s = 0 the reduced dynamics is ed = -sigma0 e^(9/5) - eta0 e^(7/9) (spec §6.2)
    e0 = np.array([[0.5, -0.2]])
    ed0 = -(np.sign(e0) * np.abs(e0) ** 1.8 + np.sign(e0) * np.abs(e0) ** (7 / 9))
    np.testing.assert_allclose(c.sliding(e0, ed0)[0], 0.0, atol=1e-12)


def test_rbf_input_size_must_match_joints():
    ctrl = HFNAController(rbf=RBFNetwork.diagonal_grid(10, 3))
    with pytest.raises(ConfigError, match="input size 3 != 2\\*d = 4"):
        ctrl.check_dims(10, 2)
    with pytest.raises(ConfigError, match="beta"):
        HFNAController(beta=[50.0, 40.0]).check_dims(10, 2)
