"""Part laws against closed forms: powers, boundary-layer signs, deadzone, disturbance, leaders, RBF features,
observer equilibrium, and the configuration rules of each part (checked in the part's file only)."""

import math

import numba as nb
import numpy as np
import pytest
from pydantic import ValidationError

from cftlab.model import actuator as act
from cftlab.model import disturbance as dist
from cftlab.model import leaders as ld
from cftlab.model import observer as obs
from cftlab.model.local import hfna, rbf
from cftlab.model.powers import lane_absp, lane_exp, lane_log, lane_sigp2, lane_tanh, odd_parity, sigp, smooth
from cftlab.model.robots import two_link
from cftlab.model.trig import LANE_TRIG_RANGE, lane_sincos, libm_sincos


@nb.njit
def _call_sigp(x, p):
    return np.array([sigp(v, p) for v in x])


@nb.njit
def _call_smooth(x, mode, w):
    return np.array([smooth(v, mode, w) for v in x])


@nb.njit
def _call_tanh(x):
    return np.array([lane_tanh(v) for v in x])


@nb.njit
def _call_sincos(x, which):
    S = np.empty_like(x)
    C = np.empty_like(x)
    for j in range(x.shape[0]):
        if which == 0:
            S[j], C[j] = lane_sincos(x[j])
        else:
            S[j], C[j] = libm_sincos(x[j])
    return S, C


@nb.njit
def _call_arm_features(Q):
    F = np.zeros((4, Q.shape[0] // 2))
    two_link.features(Q, 0, Q.shape[0] // 2, F)
    return F


@nb.njit
def _call_act(P, x):
    out = np.full_like(x, -7.0)
    act.actuate(P, x, out, x.shape[0])   # the lane law on the whole array: one block
    return out


@nb.njit
def _call_obs(P, r, nxt, phi):
    return obs.observer_law(P, r, nxt, phi)


@nb.njit
def _call_features(R, q, qd, m):
    out = np.zeros(m)
    rbf.features(R, q, qd, out, 0)
    return out


def test_sig_and_parity():
    x = np.array([-4.0, -1.0, 0.0, 1.0, 9.0])
    np.testing.assert_allclose(_call_sigp(x, 0.5), [-2.0, -1.0, 0.0, 1.0, 3.0])
    from fractions import Fraction as F
    assert not odd_parity(F(46, 45)) and odd_parity(F(1, 45)) and odd_parity(F(9, 7))
    assert not odd_parity(F(2, 7)) and odd_parity(F(5, 7)) and not odd_parity(F(4, 6))
    with pytest.raises(ValueError, match="even denominator"):
        odd_parity(F(1, 2))


def test_boundary_layer_signs():
    x = np.array([-1.0, -0.01, 0.0, 0.01, 1.0])
    np.testing.assert_allclose(_call_smooth(x, 2, 0.05), np.sign(x))
    np.testing.assert_allclose(_call_smooth(x, 0, 0.05), np.tanh(x / 0.05), rtol=1e-15)
    np.testing.assert_allclose(_call_smooth(x, 1, 0.05), [-1, -0.2, 0, 0.2, 1])


def test_branch_free_tanh_against_numpy():
    """lane_tanh (Cephes' form) within 2 ulps of numpy's tanh on both sides of its switch at |x| = 0.625 and
    out to the clamp at 20; exact limits, odd, NaN stays NaN."""
    x = np.concatenate([np.linspace(-25, 25, 200_001), np.linspace(-0.7, 0.7, 100_001),
                        [0.625, -0.625, np.nextafter(0.625, 0), 1e-300, -1e-300, 0.0]])
    got, want = _call_tanh(x), np.tanh(x)
    ulp = np.spacing(np.abs(want))
    assert np.max(np.abs(got - want) / np.maximum(ulp, 5e-324)) <= 2.0
    np.testing.assert_array_equal(_call_tanh(-x), -got)
    lim = _call_tanh(np.array([np.inf, -np.inf, 30.0, -30.0, np.nan]))
    np.testing.assert_array_equal(lim[:4], [1.0, -1.0, 1.0, -1.0])
    assert np.isnan(lim[4])


def test_branch_free_sincos_against_numpy():
    """lane_sincos (fdlibm's kernels after a Cody-Waite reduction by pi/2) within 2 ulps of numpy's sin and cos on
    [-LANE_TRIG_RANGE, LANE_TRIG_RANGE]: dense near 0, at and next to multiples of pi/4 (quadrant and kernel
    switches; next to a multiple of pi/2 the value is near 0, so this needs the reduction's tail), at random
    points out to the range; odd and even; sin x = x below 1e-8; NaN and inf give NaN."""
    rng = np.random.default_rng(3)
    k = np.arange(-400, 401) * (np.pi / 4)
    x = np.concatenate([np.linspace(-7, 7, 200_001), k, np.nextafter(k, np.inf), np.nextafter(k, -np.inf),
                        rng.uniform(-LANE_TRIG_RANGE, LANE_TRIG_RANGE, 200_000), [LANE_TRIG_RANGE, -LANE_TRIG_RANGE],
                        np.geomspace(1e-300, 1e-8, 50), [0.0, -0.0, 5e-324]])
    S, C = _call_sincos(x, 0)
    for got, want in ((S, np.sin(x)), (C, np.cos(x))):
        assert np.max(np.abs(got - want) / np.maximum(np.spacing(np.abs(want)), 5e-324)) <= 2.0
    np.testing.assert_array_equal(_call_sincos(-x, 0)[0], -S)
    np.testing.assert_array_equal(_call_sincos(-x, 0)[1], C)
    tiny = np.geomspace(1e-300, 1e-8, 50)
    np.testing.assert_array_equal(_call_sincos(tiny, 0)[0], tiny)
    bad = np.array([np.nan, np.inf, -np.inf])
    assert np.isnan(_call_sincos(bad, 0)[0]).all() and np.isnan(_call_sincos(bad, 0)[1]).all()
    big = np.array([2e5, -3.7e9, 1e300])   # beyond the range: glibc's, which is numpy's value
    Sb, Cb = _call_sincos(big, 1)
    np.testing.assert_array_equal(Sb, np.sin(big))
    np.testing.assert_array_equal(Cb, np.cos(big))


def test_two_link_features_are_the_trigonometry_of_the_angles():
    """The two-link arm's features law for a block of arms (the vectorised loop, then libm for an angle beyond
    LANE_TRIG_RANGE): cos q1, sin q2, cos q2, cos(q1 + q2) against numpy, including arms far outside the range."""
    rng = np.random.default_rng(4)
    Q = rng.uniform(-10, 10, (13, 2))
    Q[3] = [2.5e5, 0.3]
    Q[8] = [0.1, -7e12]
    F = _call_arm_features(Q.reshape(-1))
    want = np.stack([np.cos(Q[:, 0]), np.sin(Q[:, 1]), np.cos(Q[:, 1]), np.cos(Q[:, 0] + Q[:, 1])])
    np.testing.assert_allclose(F, want, rtol=0, atol=5e-16)
    np.testing.assert_array_equal(F[:, [3, 8]], want[:, [3, 8]])


def test_paper_deadzone_closed_form():
    P = act.Actuator().params()
    tau = np.linspace(-3, 3, 601)
    want = np.where(tau >= 0.5, (1 - 0.3 * np.sin(tau)) * (tau - 0.5),
                    np.where(tau <= -0.5, (0.8 - 0.2 * np.cos(tau)) * (tau + 0.5), 0.0))
    np.testing.assert_allclose(_call_act(P, tau), want, rtol=1e-15, atol=1e-15)
    big = np.array([3e5, -3e5, 1e12])   # beyond the branch-free sine's range: glibc's, exactly
    np.testing.assert_array_equal(_call_act(P, big), np.where(big > 0, (1 - 0.3 * np.sin(big)) * (big - 0.5),
                                                              (0.8 - 0.2 * np.cos(big)) * (big + 0.5)))
    # one block with torques inside the range, beyond it and NaN: each gets its own path's value, a NaN stays NaN
    mix = np.array([2.0, 3e5, -0.1, np.nan, -2.5, -1e12, 0.7])
    got = _call_act(P, mix)
    sn, cs = np.sin(mix), np.cos(mix)
    want = np.where(mix >= 0.5, (1 - 0.3 * sn) * (mix - 0.5),
                    np.where(mix <= -0.5, (0.8 - 0.2 * cs) * (mix + 0.5), 0.0))
    np.testing.assert_allclose(got[[0, 2, 4, 6]], want[[0, 2, 4, 6]], rtol=1e-15, atol=1e-15)
    np.testing.assert_array_equal(got[[1, 5]], want[[1, 5]])
    assert np.isnan(got[3])
    sat = act.Actuator(act.ActuatorConfig(saturation=1.0)).params()
    assert np.abs(_call_act(sat, tau)).max() == 1.0
    ideal = act.Actuator(act.ActuatorConfig(kind="none")).params()
    np.testing.assert_array_equal(_call_act(ideal, tau), tau)


def test_deadzone_rules():
    with pytest.raises(ValidationError, match="delta_l"):
        act.ActuatorConfig(delta_l=1.0, delta_h=0.5)
    with pytest.raises(ValidationError, match="sign-preserving"):
        act.ActuatorConfig(right=[0.2, 0.3, 0.0])


def test_leaders_closed_form_and_derivatives():
    cfgs = [ld.CircleLeaderCfg(kind="circle", radius=1.5, omega=0.5, phase=0.3),
            ld.SinusoidLeaderCfg(kind="sinusoid", amplitude=[1.0, 0.5], omega=[0.5, 0.7], offset=[0.3, -0.2]),
            ld.PolynomialLeaderCfg(kind="polynomial", coefficients=[[0.1, 0.2], [0.3, -0.1], [0.05, 0.02],
                                                                    [0.01, -0.003]])]
    ls = ld.LeaderSet(cfgs, 2)
    ts = np.linspace(0, 5, 11)
    G = ls.gamma_many(ts)
    th = 0.5 * ts + 0.3
    np.testing.assert_allclose(G[:, 0, 0], np.stack([1.5 * np.cos(th), 1.5 * np.sin(th)], -1), atol=1e-14)
    np.testing.assert_allclose(G[:, 0, 2], -0.25 * G[:, 0, 0], atol=1e-14)
    c = np.array([[0.1, 0.2], [0.3, -0.1], [0.05, 0.02], [0.01, -0.003]])
    x = sum(c[k] * ts[:, None] ** k for k in range(4))
    v = sum(k * c[k] * ts[:, None] ** (k - 1) for k in range(1, 4))
    a = sum(k * (k - 1) * c[k] * ts[:, None] ** (k - 2) for k in range(2, 4))
    np.testing.assert_allclose(G[:, 2, 0], x, atol=1e-14)
    np.testing.assert_allclose(G[:, 2, 1], v, atol=1e-14)
    np.testing.assert_allclose(G[:, 2, 2], a, atol=1e-14)
    # velocity is the derivative of position (central differences) for every kind
    h = 1e-5
    Gp, Gm = ls.gamma_many(ts + h), ls.gamma_many(ts - h)
    np.testing.assert_allclose((Gp[:, :, 0] - Gm[:, :, 0]) / (2 * h), G[:, :, 1], atol=1e-8)
    np.testing.assert_allclose((Gp[:, :, 1] - Gm[:, :, 1]) / (2 * h), G[:, :, 2], atol=1e-8)
    assert ls.acceleration_bounds(5.0)[0] == pytest.approx(1.5 * 0.25)


def test_paper_disturbance():
    d = dist.Disturbance(dof=2)
    P = d.params()
    np.testing.assert_allclose(P.amplitude * np.cos(P.omega * 1.3 + P.phase), -0.1 * np.array([np.cos(1.3),
                                                                                               np.sin(1.3)]))
    from cftlab.errors import RuleError
    with pytest.raises(RuleError, match="need 3 values each"):
        dist.Disturbance(dof=3)


@pytest.mark.parametrize(("width", "form", "lo", "hi"), [(20.0, "half", -2 * math.pi, 2 * math.pi),
                                                         (0.8, "full", -3.0, 4.0), (0.05, "half", -1, 1)])
def test_rbf_features_recurrence_equals_direct(width, form, lo, hi):
    cfg = rbf.RBFConfig(n_neurons=10, width=width, form=form, center_range=[lo, hi])
    net = rbf.RBFNetwork.from_config(cfg, 2)
    R = net.params()
    assert R.grid
    rng = np.random.default_rng(3)
    for _ in range(50):
        q, qd = rng.uniform(-5, 5, 2), rng.uniform(-2, 2, 2)
        z = np.concatenate([q, qd])
        den = (2.0 if form == "half" else 1.0) * width**2
        want = np.exp(-((z - net.centers) ** 2).sum(-1) / den)
        got = _call_features(R, q, qd, 10)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-300)


def test_observer_law_equilibrium_and_gains():
    P = obs.FixedTimeObserver().params()
    assert _call_obs(P, 0, 0.7, 0.0) == 0.7          # Phi = 0: x_hat' = v_hat
    assert _call_obs(P, 2, 0.0, 0.0) == 0.0
    phi = 0.3
    assert _call_obs(P, 1, 0.0, phi) == pytest.approx(-(9 * phi**2 + 9 * math.sqrt(phi)), rel=1e-15)
    Q = obs.FixedTimeObserver(obs.ObserverConfig(m1=3, n1=2, m2=2, n2=3, varsigma=0.5)).params()
    assert _call_obs(Q, 2, 0.0, -phi) == pytest.approx(10 * phi**1.5 + 10 * phi ** (2 / 3) + 0.5, rel=1e-14)


@pytest.mark.parametrize(("cfg", "pattern"), [
    ({"m4": 9}, "m4 = 9: expected m4 < n4 = 9"), ({"n4": 15}, "n4 = 15: expected n4 < 2"),
    ({"m3": 7}, "m3/n3 = 7/5"), ({"n3": 4}, "expected a positive odd integer")])
def test_controller_rules_live_in_the_config(cfg, pattern):
    with pytest.raises(ValidationError, match=pattern):
        hfna.HFNAConfig(**cfg)


@nb.njit
def _lane_values(x, p, q):
    out = np.empty((5, x.size))
    for j in range(x.size):
        out[0, j] = lane_exp(x[j] * 1e-2 * 7.0)           # arguments in [-700, 700]
        out[1, j] = lane_log(abs(x[j]) + 1e-300)
        out[2, j] = lane_absp(x[j], p)
        out[3, j], out[4, j] = lane_sigp2(x[j], p, q)
    return out


def test_branch_free_exp_and_log_are_within_an_ulp_of_the_library():
    """fdlibm's exp and log in branch-free form (model/powers.py, the HFNA lane law): against math.exp/log over
    their ranges (at most 1 ulp), |x|^p and sig(x)^p at 0, at tiny arguments and for NaN and inf."""
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-100, 100, 20000),
                        np.exp(rng.uniform(-690, 690, 20000)) * rng.choice([-1, 1], 20000),
                        [0.0, -0.0, 1.0, -1.0, 1e-300, 5e-310]])
    out = _lane_values(x, 46 / 45, 7 / 9)
    with np.errstate(over="ignore"):
        ref_exp = np.exp(x * 1e-2 * 7.0)
    ok = np.isfinite(ref_exp) & (ref_exp > 1e-300)
    assert (np.abs(out[0][ok] - ref_exp[ok]) <= np.spacing(ref_exp[ok])).all()
    ref_log = np.log(np.abs(x) + 1e-300)
    big = np.abs(x) + 1e-300 >= 2.3e-308
    assert (np.abs(out[1][big] - ref_log[big]) <= np.spacing(np.abs(ref_log[big]))).all()
    normal = np.abs(x) >= 1e-300
    small = (np.abs(x) >= 1e-2) & (np.abs(x) <= 100)
    for row, ref in ((2, np.abs(x) ** (46 / 45)), (3, np.sign(x) * np.abs(x) ** (46 / 45)),
                     (4, np.sign(x) * np.abs(x) ** (7 / 9))):
        # exp(p log|x|) carries log's rounding times |p log x| (up to 700 here), as the library version did
        np.testing.assert_allclose(out[row][normal], ref[normal], rtol=2e-13)
        np.testing.assert_allclose(out[row][small], ref[small], rtol=4e-15)
    assert out[2][x == 0].tolist() == [0.0, 0.0] and out[3][x == 0].tolist() == [0.0, 0.0]
    assert 0.0 < out[2][-1] < 1e-290   # below 1e-300: evaluated at 1e-300, never 0 for x != 0
    bad = _lane_values(np.array([np.nan, np.inf, -np.inf]), 46 / 45, 7 / 9)
    assert np.isnan(bad[2:]).all()
