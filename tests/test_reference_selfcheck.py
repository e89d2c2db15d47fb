"""Self-checks of the plain-numpy reference loop ``tests/reference/paper_loop.py``.

Two groups:

* :class:`TestAgainstOldEngine` compares the reference with the current numpy path of cftlab
  (``cftlab.closed_loop.ClosedLoop``) and is skipped once that path is gone;
* the module-level tests use the reference alone (plant properties, RK4 order, API contract) and always run.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

from tests.reference.paper_loop import KINDS, ReferenceLoop

PAPER_TOML = Path(__file__).resolve().parents[1] / "src" / "cftlab" / "scenarios" / "paper.toml"
SIGNALS = ("s", "e_hat", "ed_hat", "tau", "tau1", "tau2", "psi", "qdd", "F", "eps")


def _paper_data() -> dict:
    if not PAPER_TOML.is_file():
        pytest.skip(f"{PAPER_TOML} not found")
    return tomllib.loads(PAPER_TOML.read_text())


def _random_state(ref: ReferenceLoop, rng: np.random.Generator) -> dict[str, np.ndarray]:
    N, m = ref.N, ref.m
    return {"q": rng.uniform(-5, 5, (N, 2)), "qd": rng.uniform(-1, 1, (N, 2)), "xi": rng.normal(size=(N, 3, 2)),
            "Khat": 0.1 * rng.normal(size=(N, m, 2)), "varpi": rng.uniform(0, 2, N)}


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """Norm-wise relative difference ``max|a - b| / max|b|`` (0 when both vanish)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = np.abs(b).max(initial=0.0)
    diff = np.abs(a - b).max(initial=0.0)
    return diff / scale if scale > 0 else diff


def test_two_link_properties():
    """Property 1 (H symmetric positive definite) and Property 2 (dH/dt - 2C skew-symmetric, by central
    differences along qd) for the true and the nominal arms at random states."""
    ref = ReferenceLoop(_paper_data())
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(5):
        q, qd = rng.uniform(-np.pi, np.pi, (ref.N, 2)), rng.uniform(-3, 3, (ref.N, 2))
        for nominal in (False, True):
            H, C, _ = ref.arm_terms(q, qd, nominal=nominal)
            np.testing.assert_array_equal(H, np.swapaxes(H, 1, 2))
            assert np.linalg.eigvalsh(H).min() > 0
            Hp, _, _ = ref.arm_terms(q + h * qd, qd, nominal=nominal)
            Hm, _, _ = ref.arm_terms(q - h * qd, qd, nominal=nominal)
            S = (Hp - Hm) / (2 * h) - 2 * C
            asym = np.abs(S + np.swapaxes(S, 1, 2)).max()
            assert asym <= 1e-7 * max(1.0, np.abs(S).max()), f"dH/dt - 2C not skew-symmetric: {asym:.3e}"


def _deadzone_inverse(ref: ReferenceLoop, target: np.ndarray) -> np.ndarray:
    """A torque outside the deadzone with ``psi(tau) = target`` (bisection on the branch of sign(target))."""
    assert np.all(np.abs(target) > 0.1)
    sgn = np.sign(target)
    edge = np.where(sgn > 0, ref.delta_h, ref.delta_l)
    lo, hi = np.zeros_like(target), np.abs(target) / 0.5        # both slopes of paper.toml are >= 0.6
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        over = sgn * ref.actuator(edge + sgn * mid) > np.abs(target)
        lo, hi = np.where(over, lo, mid), np.where(over, mid, hi)
    return edge + sgn * 0.5 * (lo + hi)


def _calm_state(ref: ReferenceLoop, P: float = 0.5, ed: float = 1.0) -> dict[str, np.ndarray]:
    """A start state of the paper loop that stays away from every non-smooth point for 0.05 s.

    The paper's own start (observer at 0 or at the leader, q random) is not in RK4's asymptotic regime at
    dt = 1e-3: within 0.05 s the fixed-time laws drive some e_hat, ed_hat, s or observer error Phi
    through 0, where sig-powers with exponent < 1 (1/45, 5/7, 7/9, 1/2) are not Lipschitz, and some
    torques through the deadzone corners +-0.5 (measured orders 0.8-4.3, errors up to 1e-2). Here instead:

    * observer: every neighbourhood error starts at Phi = P (xi = gamma + (L + B)^-1 P), its smooth
      fixed-time transient;
    * joints at multiples of pi (so C(q, qd) q' = 0 and |G| is large), shifted so that e_hat is in [1, 1 + pi),
      and ed_hat = +ed, so that e_hat, ed_hat and s_hat stay away from 0;
    * Khat chosen so that the torque balances the plant, psi(tau) = C qd + G + d (qdd(0) = 0), with every
      tau outside the deadzone.
    """
    st = ref.initial(0)
    gam = ref.leader_gamma(0.0)[ref.cluster_of]
    offs = np.linalg.solve(ref.L + np.diag(ref.b), np.full((ref.N, 6), P)).reshape(ref.N, 3, 2)
    st["xi"] = gam + offs
    c = ref.offsets + st["xi"][:, 0]
    st["q"] = c + 1.0 + np.mod(-c - 1.0, np.pi)
    st["qd"] = st["xi"][:, 1] + ed
    _, C, G = ref.arm_terms(st["q"], st["qd"])
    tau_star = _deadzone_inverse(ref, np.einsum("nij,nj->ni", C, st["qd"]) + G + ref.disturbance(0.0))
    phi = ref.features(st["q"], st["qd"])
    nn = ref.signals(0.0, st)["tau"] - tau_star               # Khat = 0 so far: tau = tau1 + tau2 without NN
    st["Khat"] = phi[:, :, None] * nn[:, None, :] / (phi**2).sum(1)[:, None, None]
    return st


def test_rk4_order_on_paper_loop():
    """RK4 on 0.05 s of the paper scenario: errors at dt = 1e-3, 5e-4, 2.5e-4 against dt = 1.25e-4."""
    ref = ReferenceLoop(_paper_data())
    st = _calm_state(ref)
    sg = ref.signals(0.0, st)
    assert np.abs(sg["qdd"]).max() < 1e-9 and np.abs(sg["e_hat"]).min() >= 1.0 and np.abs(sg["s"]).min() > 1.0
    dts = (1e-3, 5e-4, 2.5e-4, 1.25e-4)
    final = [ref.pack(ref.integrate(st, 0.05, dt)[1][-1]) for dt in dts]
    errs = np.array([np.abs(x - final[-1]).max() for x in final[:-1]])
    orders = np.log2(errs[:-1] / errs[1:])
    msg = f"RK4 errors {np.array2string(errs, precision=3)}, measured orders {np.array2string(orders, precision=2)}"
    assert np.all(orders > 3.7) and np.all(orders < 4.5), msg
    assert errs[-1] < 1e-8, msg


def test_api_contract():
    """Block shapes, initial state, rhs/signals keys and shapes, frozen adaptation of the baselines, recording."""
    base = _paper_data()
    for kind in KINDS:
        data = copy.deepcopy(base)
        data["controller"]["kind"] = kind
        ref = ReferenceLoop(data)
        N, m, K = ref.N, ref.m, len(data["leaders"])
        assert (N, ref.d, m) == (10, 2, 10)
        assert ref.blocks == {"q": (N, 2), "qd": (N, 2), "xi": (N, 3, 2), "Khat": (N, m, 2), "varpi": (N,)}
        st = ref.initial(5)
        assert {k: v.shape for k, v in st.items()} == ref.blocks
        assert np.all(np.abs(st["q"]) <= 5) and np.all(np.abs(st["qd"]) <= 0.2)
        assert not any(np.any(st[k]) for k in ("xi", "Khat", "varpi"))
        st = _random_state(ref, np.random.default_rng(0))
        dx = ref.rhs(0.3, st)
        assert {k: v.shape for k, v in dx.items()} == ref.blocks
        assert all(np.all(np.isfinite(v)) for v in dx.values())
        np.testing.assert_array_equal(dx["q"], st["qd"])
        if kind not in ("hfna", "smc-sign"):
            assert not np.any(dx["Khat"]) and not np.any(dx["varpi"])
        sg = ref.signals(0.3, st)
        assert all(sg[k].shape == (N, 2) for k in SIGNALS)
        assert all(sg[k].shape == (K, 2) for k in ("x0", "v0", "a0"))
        np.testing.assert_allclose(sg["tau"], sg["tau1"] + sg["tau2"], rtol=0, atol=0)
    times, states = ref.integrate(ref.initial(0), 0.004, 1e-3, record_every=2e-3)
    np.testing.assert_allclose(times, [0.0, 0.002, 0.004], rtol=0, atol=1e-15)
    assert len(states) == 3
    times, states = ref.integrate(ref.initial(0), 0.002, 1e-3, method="heun")
    np.testing.assert_allclose(times, [0.0, 0.002], rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="multiple of dt"):
        ref.integrate(ref.initial(0), 0.0025, 1e-3)
