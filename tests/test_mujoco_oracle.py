"""MuJoCo as a third oracle for the arms' dynamics, beside Pinocchio (tests/test_urdf.py, tests/test_robots.py).

The same arm is loaded in MuJoCo with its joint damping, armature and friction loss zeroed (MuJoCo's ``qM`` holds
the armature, its passive forces the damping; neither is in cftlab's model), and cftlab's mass matrix M(q) and
bias forces h(q, qd) = C(q, qd) qd + g(q) are compared with MuJoCo's ``mj_fullM`` of ``qM`` and ``qfrc_bias`` at
random states:

* the Franka Panda from example-robot-data's URDF (the file the ``panda`` scenario uses), loaded by MuJoCo's own
  URDF importer. Its visual meshes are COLLADA (.dae), which MuJoCo does not read, and their ``package://`` paths
  do not resolve: the compiler options ``discardvisual`` + ``strippath`` + ``meshdir`` (the package's collision
  STL folder) make the URDF load offline, with the collision meshes. The fingers are MuJoCo slide joints (the
  mimic is not a joint coupling there) held at 0.02 m with zero velocity: the arm's rows and columns are then
  exactly cftlab's model with ``panda_finger_joint1`` locked at 0.02 (finger 2 follows it);
* the paper's two-link arms (all ten robots, Table 1) and six three-link arms, written here as MJCF from their
  physical parameters (masses, lengths, centres of mass, inertias about the centre of mass), all robots of a
  network in one MuJoCo model (its M is block diagonal).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco  # the mujoco extra (in dev): never skipped
import numpy as np

import cftlab as cft
from cftlab.model.robots.three_link import ThreeLinkArm, default_parameters
from cftlab.model.robots.two_link import TwoLinkArm, paper_parameters
from cftlab.model.robots.urdf import resolve_path

PANDA = "example-robot-data:panda_description/urdf/panda.urdf"
PANDA_JOINTS = [f"panda_joint{k}" for k in range(1, 8)]
FINGER = 0.02
TOL = 1e-8          # relative to the largest entry of MuJoCo's value (measured: 3e-15 at worst)
N_STATES = 25


def rel_err(got: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(np.asarray(got) - np.asarray(ref)).max() / max(1e-300, float(np.abs(ref).max())))


def zero_passive(m) -> None:
    """No damping, armature or friction loss: what cftlab's model does not have."""
    m.dof_damping[:] = 0.0
    m.dof_armature[:] = 0.0
    m.dof_frictionloss[:] = 0.0


def terms(m, d, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's dense M (mj_fullM of its sparse inertia) and qfrc_bias at (qpos, qvel)."""
    d.qpos[:] = qpos
    d.qvel[:] = qvel
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    if hasattr(d, "qM"):          # MuJoCo 3: mj_fullM(m, dst, d.qM)
        mujoco.mj_fullM(m, M, d.qM)
    else:                         # MuJoCo 4: the sparse inertia is d.M; mj_fullM(m, d, dst)
        mujoco.mj_fullM(m, d, M)
    return M, d.qfrc_bias.copy()


# ------------------------------------------------------------------------------------------------------ Panda
def panda_mujoco():
    """The Panda URDF as MuJoCo loads it offline (the compiler element the importer reads; see the module text)."""
    path = resolve_path(PANDA)
    root = ET.fromstring(path.read_text())
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", discardvisual="true", strippath="true", fusestatic="true",
                  balanceinertia="false", meshdir=str(path.parent.parent / "meshes" / "collision"))
    m = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    zero_passive(m)
    return m


def test_panda_matches_mujoco():
    m = panda_mujoco()
    d = mujoco.MjData(m)
    assert m.nv == 9 and m.ngeom > 0 and m.nmesh > 0   # 7 arm joints, 2 finger slides; the STL meshes loaded
    arm = cft.robots.from_urdf(PANDA, PANDA_JOINTS, locked={"panda_finger_joint1": FINGER})
    qa = np.array([m.joint(n).qposadr[0] for n in PANDA_JOINTS])
    va = np.array([m.joint(n).dofadr[0] for n in PANDA_JOINTS])
    fingers = [m.joint(f"panda_finger_joint{k}").qposadr[0] for k in (1, 2)]
    assert np.allclose(m.opt.gravity, arm.gvec)
    rng = np.random.default_rng(7)
    lo, hi, _ = arm.joint_limits()
    q = rng.uniform(lo, hi, (N_STATES, 7))
    qd = rng.uniform(-2.0, 2.0, (N_STATES, 7))
    M, h = arm.inertia(q[:, None])[:, 0], arm.bias(q[:, None], qd[:, None])[:, 0]
    worst_M = worst_h = 0.0
    for s in range(N_STATES):
        qpos, qvel = np.zeros(m.nq), np.zeros(m.nv)
        qpos[qa], qpos[fingers], qvel[va] = q[s], FINGER, qd[s]
        Mr, hr = terms(m, d, qpos, qvel)
        worst_M = max(worst_M, rel_err(M[s], Mr[np.ix_(va, va)]))
        worst_h = max(worst_h, rel_err(h[s], hr[va]))
    print(f"Panda against MuJoCo: M {worst_M:.2e}, bias {worst_h:.2e} (max relative error, {N_STATES} states)")
    assert worst_M <= TOL, f"Panda M: relative error {worst_M:.2e}"
    assert worst_h <= TOL, f"Panda bias: relative error {worst_h:.2e}"
    # the comparison resolves even the fingers (15 g each): closed instead of at 0.02 m, M moves by ~4e-6
    qpos[fingers] = 0.0
    assert rel_err(M[-1], terms(m, d, qpos, qvel)[0][np.ix_(va, va)]) > 100 * TOL


# ------------------------------------------------------------------------------------------ planar arms as MJCF
def num(x: float) -> str:
    """A float as MJCF text, every digit kept (repr of a Python float round-trips exactly)."""
    return repr(float(x))


def planar_mjcf(params: dict[str, np.ndarray], links: int, inertia: list[np.ndarray], g: float) -> str:
    """MJCF of N planar arms with ``links`` links each (one chain per robot, side by side), in the x-z plane.

    Joint k turns about -y (q = 0: the link along +x; q > 0 lifts it towards +z, against gravity -z): the
    convention of cftlab's two- and three-link arms, whose joint angles are measured from the horizontal.
    Link k: mass m_k at chi_k along the link, inertia about its centre of mass I_k about the joint axis (the other
    principal moments do not enter planar motion; they are set to keep the body's inertia physical).
    """
    n = len(params["m1"])
    root = ET.Element("mujoco", model=f"planar{links}")
    ET.SubElement(root, "option", gravity=f"0 0 {-g}", integrator="RK4")
    world = ET.SubElement(root, "worldbody")
    for i in range(n):
        parent = world
        for k in range(1, links + 1):
            pos = f"0 {2.0 * i} 0" if k == 1 else f"{num(params[f'l{k - 1}'][i])} 0 0"
            body = ET.SubElement(parent, "body", name=f"r{i}_l{k}", pos=pos)
            ET.SubElement(body, "joint", name=f"r{i}_q{k}", type="hinge", axis="0 -1 0", damping="0",
                          armature="0", frictionloss="0")
            Ik = inertia[k - 1][i]
            ET.SubElement(body, "inertial", pos=f"{num(params[f'chi{k}'][i])} 0 0", mass=num(params[f"m{k}"][i]),
                          diaginertia=f"{num(1e-3 * Ik)} {num(Ik)} {num(Ik)}")
            parent = body
    return ET.tostring(root, encoding="unicode")


def compare_planar(robot, m, states: int, seed: int) -> tuple[float, float]:
    d = mujoco.MjData(m)
    N, dof = robot.n_robots, robot.dof
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (states, N, dof))
    qd = rng.uniform(-3.0, 3.0, (states, N, dof))
    M, h = robot.inertia(q), robot.bias(q, qd)
    worst_M = worst_h = 0.0
    for s in range(states):
        Mr, hr = terms(m, d, q[s].reshape(-1), qd[s].reshape(-1))
        for i in range(N):
            sl = slice(i * dof, (i + 1) * dof)
            worst_M = max(worst_M, rel_err(M[s, i], Mr[sl, sl]))
            worst_h = max(worst_h, rel_err(h[s, i], hr[sl]))
            off = Mr[sl].copy()
            off[:, sl] = 0.0
            assert not off.any()   # the robots do not couple
    return worst_M, worst_h


def test_two_link_paper_arms_match_mujoco():
    p = paper_parameters("true", 10)
    robot = TwoLinkArm.from_physical(**p, g=9.8)
    inertia = [p["m1"] * p["l1"] ** 2 / 3.0, p["m2"] * p["l2"] ** 2 / 3.0]   # the paper's I_k (two_link.py)
    m = mujoco.MjModel.from_xml_string(planar_mjcf(p, 2, inertia, 9.8))
    zero_passive(m)
    assert m.nv == 20
    worst_M, worst_h = compare_planar(robot, m, N_STATES, seed=3)
    print(f"two-link against MuJoCo: M {worst_M:.2e}, bias {worst_h:.2e}")
    assert worst_M <= TOL, f"two-link M: relative error {worst_M:.2e}"
    assert worst_h <= TOL, f"two-link bias: relative error {worst_h:.2e}"


def test_three_link_arms_match_mujoco():
    p = default_parameters("true", 6)
    inertia = [p[f"m{k}"] * p[f"l{k}"] ** 2 / 12.0 for k in (1, 2, 3)]    # the default: uniform rods
    robot = ThreeLinkArm.from_physical(**p, g=9.8)
    m = mujoco.MjModel.from_xml_string(planar_mjcf(p, 3, inertia, 9.8))
    zero_passive(m)
    worst_M, worst_h = compare_planar(robot, m, N_STATES, seed=4)
    print(f"three-link against MuJoCo: M {worst_M:.2e}, bias {worst_h:.2e}")
    assert worst_M <= TOL, f"three-link M: relative error {worst_M:.2e}"
    assert worst_h <= TOL, f"three-link bias: relative error {worst_h:.2e}"
