"""MuJoCo as the true plant (issue 30, item 2): :class:`cftlab.plants.mujoco.MujocoNetwork` against independent
references.

* **Terms.** With damping, armature and friction loss zero, each robot's M(q) and bias forces h(q, qd) in the
  N-arm model equal cftlab's :class:`~cftlab.model.robots.urdf.UrdfArm` (the ``panda`` scenario's true model, and
  a network with centre-of-mass and inertia factors too) and Pinocchio's (its reduced model with the fingers
  locked, its per-joint inertias scaled), at random states. The scale factors act on the merged bodies, as
  cftlab's do: scaling every URDF link before merging gives another M (shown, so the comparison resolves it).
* **Free motion.** Zero torque from a moving state: MuJoCo's trajectory over 0.2 s against cftlab's M and h
  integrated by scipy (DOP853, rtol 1e-10); the error shrinks 16x per halved step under RK4 and 2x under Euler and
  implicitfast (first order: semi-implicit Euler; with no damping implicitfast is the same update).
* **Energy.** Gravity off, passive terms zero: RK4 keeps the kinetic energy to 1e-10; with damping it decreases at
  every step.
* **Torque.** One Euler step from rest moves qd by h M^-1 (tau - h) of cftlab's model.
* **Batch.** N robots stepped in one model = each robot stepped alone, to 1e-12.
* **Extra.** Without ``mujoco`` the one-line error names the extra.
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import cftlab as cft
from cftlab.errors import RuleError
from cftlab.model.robots.urdf import resolve_path

mujoco = pytest.importorskip("mujoco")   # the extra; in dev it is installed
from cftlab.plants.mujoco import MujocoNetwork, require_mujoco  # noqa: E402

PANDA = "example-robot-data:panda_description/urdf/panda.urdf"
JOINTS = [f"panda_joint{k}" for k in range(1, 8)]
LOCK = {"panda_finger_joint1": 0.02}
MASS = [1.0, 1.02, 1.04, 1.06, 1.08, 1.1]   # the panda scenario's robots.true.mass_scale
HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
Q0 = HOME + np.array([0.2, -0.1, 0.3, 0.2, -0.2, 0.1, 0.3])
QD0 = np.array([0.5, -0.3, 0.4, 0.2, -0.6, 0.3, 0.8])
TOL = 1e-8                                  # relative to the largest entry (measured: 3e-15 at worst)
RIGID = {"damping": 0.0, "armature": 0.0, "frictionloss": 0.0}   # what cftlab's model does not have
BARE = {"contacts": False, "joint_limits": False, **RIGID}       # ... nor contacts and joint stops


def rel_err(got, ref) -> float:
    return float(np.abs(np.asarray(got) - np.asarray(ref)).max() / max(1e-300, float(np.abs(ref).max())))


def states(arm, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    lo, hi, _ = arm.joint_limits()
    rng = np.random.default_rng(seed)
    return rng.uniform(lo, hi, (n, arm.n_robots, arm.dof)), rng.uniform(-2.0, 2.0, (n, arm.n_robots, arm.dof))


def worst_terms(net: MujocoNetwork, arm, n_states: int, seed: int) -> tuple[float, float]:
    q, qd = states(arm, n_states, seed)
    M, h = arm.inertia(q), arm.bias(q, qd)
    wM = wh = 0.0
    for s in range(n_states):
        for i in range(net.n_robots):
            wM = max(wM, rel_err(net.mass_matrix(i, q[s, i]), M[s, i]))
            wh = max(wh, rel_err(net.bias(i, q[s, i], qd[s, i]), h[s, i]))
    return wM, wh


# ------------------------------------------------------------------------------------------------------- terms
def test_panda_scenario_true_model_matches_cftlab():
    net = MujocoNetwork(PANDA, JOINTS, n_robots=6, locked=LOCK, mass_scale=MASS, **RIGID)
    arm = cft.robots.from_urdf(PANDA, JOINTS, locked=LOCK, n_robots=6, mass_scale=MASS)
    assert net.model.nv == 42 and net.model.ngeom > 0          # 6 x 7 joints; the fingers welded; meshes loaded
    assert net.dof_index.shape == (6, 7) and len(set(net.dof_index.ravel())) == 42
    assert np.allclose(net.model.opt.gravity, arm.gvec)
    wM, wh = worst_terms(net, arm, 8, seed=1)
    print(f"panda (6 robots, mass_scale {MASS}) against cftlab: M {wM:.2e}, bias {wh:.2e}")
    assert wM <= TOL and wh <= TOL
    # the merged last body: link7, link8, the hand and both fingers (cftlab merges them the same way)
    b = net.model.jnt_bodyid[net._jid[5, 6]]
    assert net.model.body_mass[b] == pytest.approx(1.1 * (0.735522 + 0.73 + 2 * 0.015), rel=1e-14)


@pytest.mark.parametrize(("urdf", "joints", "locked"), [
    ("example-robot-data:panda_description/urdf/panda_collision.urdf", JOINTS, LOCK),   # STL collision meshes
    ("example-robot-data:ur_description/urdf/ur5_robot.urdf", None, {}),                # cftlab's default joints
])
def test_other_arms_match_cftlab(urdf, joints, locked):
    net = MujocoNetwork(urdf, joints, n_robots=2, locked=locked, mass_scale=[1.0, 1.07], **RIGID)
    arm = cft.robots.from_urdf(urdf, joints, locked=locked, n_robots=2, mass_scale=[1.0, 1.07])
    assert net.joint_names == arm.joint_names and net.model.ngeom > 0
    assert np.array_equal(net.effort_limits(), arm.tree.effort)
    assert max(worst_terms(net, arm, 3, seed=10)) <= TOL


def pinocchio_terms(scales: tuple[float, float, float], q, qd, finger: float):
    """M and h of Pinocchio's Panda with the fingers locked (buildReducedModel merges them into joint 7's inertia)
    and every joint's inertia scaled: Inertia(s_m m, s_c c, s_I I_c), its lever and I_c in the joint's frame."""
    pin = pytest.importorskip("pinocchio")
    full = pin.buildModelFromUrdf(str(resolve_path(PANDA)))
    qref = pin.neutral(full)
    ids = [full.getJointId(f"panda_finger_joint{k}") for k in (1, 2)]
    for j in ids:
        qref[full.joints[j].idx_q] = finger
    red = pin.buildReducedModel(full, ids, qref)
    sm, sc, si = scales
    for k in range(1, red.njoints):
        inertia = red.inertias[k]
        red.inertias[k] = pin.Inertia(sm * inertia.mass, sc * inertia.lever, si * inertia.inertia)
    data = red.createData()
    M = pin.crba(red, data, q)
    return np.triu(M) + np.triu(M, 1).T, pin.rnea(red, data, q, qd, np.zeros(red.nv))


def test_scale_factors_act_on_the_merged_bodies_as_cftlab_and_pinocchio():
    """Mass, centre-of-mass and inertia factors per robot, another finger opening (the mimic finger follows)."""
    sm, sc, si = [1.0, 0.8, 1.1], [1.0, 0.9, 1.2], [1.0, 0.8, 0.7]
    lock = {"panda_finger_joint1": 0.035}
    net = MujocoNetwork(PANDA, JOINTS, n_robots=3, locked=lock, mass_scale=sm, com_scale=sc, inertia_scale=si,
                        contacts=False, **RIGID)
    arm = cft.robots.from_urdf(PANDA, JOINTS, locked=lock, n_robots=3, mass_scale=sm, com_scale=sc,
                               inertia_scale=si)
    wM, wh = worst_terms(net, arm, 6, seed=2)
    q, qd = states(arm, 4, seed=3)
    wpM = wph = 0.0
    for s in range(4):
        for i in range(3):
            Mp, hp = pinocchio_terms((sm[i], sc[i], si[i]), q[s, i], qd[s, i], 0.035)
            wpM = max(wpM, rel_err(net.mass_matrix(i, q[s, i]), Mp))
            wph = max(wph, rel_err(net.bias(i, q[s, i], qd[s, i]), hp))
    print(f"scaled panda against cftlab: M {wM:.2e}, bias {wh:.2e}; against Pinocchio: M {wpM:.2e}, bias {wph:.2e}")
    assert max(wM, wh, wpM, wph) <= TOL


def test_scaling_each_link_before_merging_would_differ(tmp_path):
    """The comparison resolves the order of merging and scaling: the Panda with every URDF link's inertial
    scaled (c in the link's own frame, I_c about the link's centre) and then merged is another model."""
    sc, si = 0.9, 0.8
    root = ET.fromstring(resolve_path(PANDA).read_bytes())
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        origin = inertial.find("origin")
        if origin is not None:
            xyz = [sc * float(v) for v in origin.get("xyz", "0 0 0").split()]
            origin.set("xyz", " ".join(repr(v) for v in xyz))
        inertia = inertial.find("inertia")
        for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            inertia.set(k, repr(si * float(inertia.get(k))))
    per_link = tmp_path / "panda_per_link.urdf"
    per_link.write_bytes(ET.tostring(root))
    net = MujocoNetwork(PANDA, JOINTS, locked=LOCK, com_scale=sc, inertia_scale=si, contacts=False, **RIGID)
    merged = cft.robots.from_urdf(PANDA, JOINTS, locked=LOCK, com_scale=sc, inertia_scale=si)
    linkwise = cft.robots.from_urdf(per_link, JOINTS, locked=LOCK)
    q, qd = states(merged, 1, seed=4)
    Mn = net.mass_matrix(0, q[0, 0])
    assert rel_err(Mn, merged.inertia(q)[0, 0]) <= TOL
    gap = rel_err(Mn, linkwise.inertia(q)[0, 0])
    print(f"scaling links before merging: M differs by {gap:.2e}")
    assert gap > 1e4 * TOL


def full_terms(m, qpos, qvel):
    """MuJoCo's dense M and qfrc_bias of a raw model at (qpos, qvel) (MuJoCo 3 and 4)."""
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    if hasattr(d, "qM"):
        mujoco.mj_fullM(m, M, d.qM)
    else:
        mujoco.mj_fullM(m, d, M)
    return M, d.qfrc_bias.copy()


def test_mjcf_file_and_welded_hinge(tmp_path):
    """The arm as an MJCF file (MuJoCo's export of its URDF import, finger slides coupled by a joint equality),
    with joint 7 welded at 0.7 rad and finger 1 at 0.03 m: the plant equals the raw MuJoCo model of that file with
    those joints held there (finger 2 following finger 1), and the URDF plant so welded equals cftlab's model."""
    root = ET.fromstring(resolve_path(PANDA).read_bytes())
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    ET.SubElement(ET.SubElement(root, "mujoco"), "compiler", fusestatic="false", balanceinertia="false",
                  discardvisual="true")
    f = tmp_path / "panda.xml"
    f.write_text(mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode")).to_xml())
    six, lock = JOINTS[:6], {"panda_joint7": 0.7, "panda_finger_joint1": 0.03}
    net = MujocoNetwork(mjcf=f, joints=six, n_robots=2, locked=lock, **BARE)
    raw = mujoco.MjModel.from_xml_path(str(f))
    raw.dof_damping[:] = 0.0
    qa = [raw.joint(n).qposadr[0] for n in six]
    va = [raw.joint(n).dofadr[0] for n in six]
    rng = np.random.default_rng(5)
    worst = 0.0
    for i in range(2):
        q, qd = HOME[:6] + rng.uniform(-0.3, 0.3, 6), rng.uniform(-1, 1, 6)
        qpos, qvel = np.zeros(raw.nq), np.zeros(raw.nv)
        qpos[qa], qvel[va] = q, qd
        qpos[raw.joint("panda_joint7").qposadr[0]] = 0.7
        qpos[[raw.joint(f"panda_finger_joint{k}").qposadr[0] for k in (1, 2)]] = 0.03
        M, h = full_terms(raw, qpos, qvel)
        worst = max(worst, rel_err(net.mass_matrix(i, q), M[np.ix_(va, va)]), rel_err(net.bias(i, q, qd), h[va]))
        # resolving power: finger 2 left closed instead of following finger 1
        qpos[raw.joint("panda_finger_joint2").qposadr[0]] = 0.0
        assert rel_err(net.mass_matrix(i, q), full_terms(raw, qpos, qvel)[0][np.ix_(va, va)]) > 100 * TOL
    print(f"MJCF plant against the raw MJCF model: {worst:.2e}")
    assert worst <= TOL
    assert net.effort_limits().tolist() == [87.0] * 4 + [12.0] * 2      # the MJCF's actuatorfrcrange
    urdf = MujocoNetwork(PANDA, six, locked=lock, **BARE)
    arm = cft.robots.from_urdf(PANDA, six, locked=lock)
    assert max(worst_terms(urdf, arm, 4, seed=9)) <= TOL
    assert urdf.effort_limits().tolist() == [87.0] * 4 + [12.0] * 2    # cftlab's parse of <limit effort>
    assert urdf.velocity_limits().tolist() == [2.175] * 4 + [2.61] * 2


# ------------------------------------------------------------------------------------------------ the stepping
def cftlab_trajectory(arm, q0, qd0, t_end: float) -> np.ndarray:
    def f(_t, x):
        q, qd = x[:7][None], x[7:][None]
        return np.concatenate([x[7:], np.linalg.solve(arm.inertia(q)[0], -arm.bias(q, qd)[0])])

    sol = solve_ivp(f, (0.0, t_end), np.concatenate([q0, qd0]), method="DOP853", rtol=1e-10, atol=1e-12)
    assert sol.success
    return sol.y[:, -1]


@pytest.fixture(scope="module")
def free_reference():
    arm = cft.robots.from_urdf(PANDA, JOINTS, locked=LOCK, mass_scale=1.1)
    return cftlab_trajectory(arm, Q0, QD0, 0.2)


def free_error(integrator: str, h: float, ref: np.ndarray) -> float:
    net = MujocoNetwork(PANDA, JOINTS, locked=LOCK, mass_scale=1.1, timestep=h, integrator=integrator, **BARE)
    net.set_state(Q0[None], QD0[None])
    net.step(np.zeros((1, 7)), round(0.2 / h))
    assert net.time == pytest.approx(0.2, abs=1e-12)
    return float(np.abs(np.concatenate([net.q[0], net.qd[0]]) - ref).max())


@pytest.mark.parametrize(("integrator", "h", "ratio", "bound"), [
    ("RK4", 4e-3, 16.0, 1e-6),             # measured: 4.1e-7 -> 2.6e-8, ratio 15.7
    ("Euler", 1e-3, 2.0, 0.05),            # measured: 2.7e-2 -> 1.35e-2, ratio 2.00
    ("implicitfast", 1e-3, 2.0, 0.05),     # the same update without damping: ratio 2.00
])
def test_free_motion_matches_cftlab_at_the_integrators_order(free_reference, integrator, h, ratio, bound):
    e1, e2 = free_error(integrator, h, free_reference), free_error(integrator, h / 2, free_reference)
    print(f"{integrator}: max state error after 0.2 s {e1:.2e} at {h:g} s, {e2:.2e} at {h / 2:g} s, "
          f"ratio {e1 / e2:.2f}")
    assert e1 <= bound
    assert 0.8 * ratio <= e1 / e2 <= 1.25 * ratio


def kinetic(net: MujocoNetwork, i: int = 0) -> float:
    qd = net.qd[i]
    return 0.5 * float(qd @ net.mass_matrix(i, net.q[i]) @ qd)


def test_energy_conserved_under_rk4_and_dissipated_by_damping():
    net = MujocoNetwork(PANDA, JOINTS, locked=LOCK, gravity=(0, 0, 0), timestep=4e-3, integrator="RK4", **BARE)
    net.set_state(Q0[None], QD0[None])
    E0, drift = kinetic(net), 0.0
    for _ in range(50):
        net.step(np.zeros((1, 7)))
        drift = max(drift, abs(kinetic(net) - E0) / E0)
    print(f"RK4 at 4 ms, gravity off: kinetic energy {E0:.4f} J kept to {drift:.1e} over 0.2 s")
    assert drift <= 1e-10
    damped = MujocoNetwork(PANDA, JOINTS, locked=LOCK, gravity=(0, 0, 0), damping=0.5, armature=0.1,
                           frictionloss=0.0, contacts=False, joint_limits=False)
    damped.set_state(Q0[None], QD0[None])
    E = [kinetic(damped)]
    for _ in range(200):
        damped.step(np.zeros((1, 7)))
        E.append(kinetic(damped))
    dE = np.diff(E)
    assert np.all(dE < 0), f"kinetic energy rose at step {int(np.argmax(dE >= 0))}"
    assert E[-1] < 0.9 * E[0]


def test_torque_enters_as_cftlab_model_expects():
    """One semi-implicit Euler step: qd1 = qd0 + h M^-1 (tau - h(q0, qd0)), M and h of cftlab's model."""
    arm = cft.robots.from_urdf(PANDA, JOINTS, locked=LOCK, n_robots=2, mass_scale=[1.0, 1.1])
    net = MujocoNetwork(PANDA, JOINTS, n_robots=2, locked=LOCK, mass_scale=[1.0, 1.1], integrator="Euler",
                        timestep=1e-4, **BARE)
    rng = np.random.default_rng(6)
    q, qd, tau = HOME + rng.uniform(-0.3, 0.3, (2, 7)), rng.uniform(-1, 1, (2, 7)), rng.uniform(-5, 5, (2, 7))
    net.set_state(q, qd, time=1.5)
    net.step(tau)
    acc = np.linalg.solve(arm.inertia(q), (tau - arm.bias(q, qd))[..., None])[..., 0]
    assert rel_err((net.qd - qd) / 1e-4, acc) <= 1e-9
    assert np.allclose(net.q, q + 1e-4 * net.qd, rtol=0, atol=1e-15)
    assert net.time == pytest.approx(1.5001, abs=1e-12)
    assert np.array_equal(net.data.qfrc_applied[net.dof_index], tau)   # held for the period


def test_batch_equals_each_robot_alone():
    """Six robots in one model, stepped 50 periods of 2 substeps with random torques, damping, armature and friction
    loss on (the solver's 42 friction rows), contacts and joint limits on: each equals the same robot alone in its
    own model, to 1e-12 (measured 1e-15: MuJoCo solves each arm's constraints as its own island)."""
    rng = np.random.default_rng(8)
    kw = {"locked": LOCK, "damping": 0.2, "armature": 0.05, "frictionloss": 0.1, "timestep": 5e-4}
    net = MujocoNetwork(PANDA, JOINTS, n_robots=6, mass_scale=MASS, **kw)
    alone = [MujocoNetwork(PANDA, JOINTS, mass_scale=MASS[i], **kw) for i in range(6)]
    q, qd = HOME + rng.uniform(-0.3, 0.3, (6, 7)), rng.uniform(-0.5, 0.5, (6, 7))
    net.set_state(q, qd)
    for i in range(6):
        alone[i].set_state(q[i:i + 1], qd[i:i + 1])
    rows = 0
    for _ in range(50):
        tau = rng.uniform(-10, 10, (6, 7))
        net.step(tau, 2)
        rows = max(rows, net.data.nefc)
        for i in range(6):
            alone[i].step(tau[i:i + 1], 2)
    Q, QD = net.q, net.qd
    worst = max(max(np.abs(Q[i] - alone[i].q[0]).max(), np.abs(QD[i] - alone[i].qd[0]).max()) for i in range(6))
    print(f"batch of 6 against each alone after 0.05 s: {worst:.1e}")
    assert worst <= 1e-12
    assert rows == 42                        # the friction-loss rows were in the solver
    assert np.abs(QD - qd).max() > 0.1       # they moved
    Q[0, 0] = 99.0                           # q returns a copy
    assert net.q[0, 0] != 99.0


def test_interface_rules():
    net = MujocoNetwork(PANDA, JOINTS, n_robots=2, locked=LOCK, contacts=False)
    assert net.joint_names == tuple(JOINTS) and net.dof == 7
    assert np.min(np.linalg.norm(net.base_positions[0] - net.base_positions[1])) >= net.spacing
    with pytest.raises(ValueError, match=r"shape \(2, 7\)"):
        net.step(np.zeros((7,)))
    with pytest.raises(RuleError, match="mass_scale: 3 values given; expected 1 or N = 2"):
        MujocoNetwork(PANDA, JOINTS, n_robots=2, mass_scale=[1, 2, 3])
    with pytest.raises(RuleError, match="integrator"):
        MujocoNetwork(PANDA, JOINTS, integrator="rk45")
    with pytest.raises(RuleError, match="damping"):
        MujocoNetwork(PANDA, JOINTS, damping=[0.1, 0.2])
    with pytest.raises(RuleError, match="is also in joints"):
        MujocoNetwork(PANDA, JOINTS, locked={"panda_joint1": 0.0})
    # the URDF's damping by default (the Panda's 0.003 on every arm joint); per joint when given
    assert np.allclose(net.model.dof_damping[net.dof_index], 0.003)
    d = MujocoNetwork(PANDA, JOINTS, damping=np.arange(7) * 0.1, contacts=False)
    assert np.allclose(d.model.dof_damping[d.dof_index[0]], np.arange(7) * 0.1)


def test_missing_extra_names_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)   # `import mujoco` raises ImportError
    msg = "robots.true.model = 'mujoco' needs the mujoco extra: pip install 'cftlab[mujoco]'"
    with pytest.raises(RuleError) as exc:
        require_mujoco()
    assert str(exc.value) == msg
    with pytest.raises(RuleError, match="needs the mujoco extra"):
        MujocoNetwork(PANDA, JOINTS)
