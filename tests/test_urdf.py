"""URDF robots (``cftlab.robots.from_urdf``) against Pinocchio, dynamics properties, scale factors and errors.

Pinocchio is the oracle: its model is built from the same file, reduced to the actuated joints (the others
locked at the same values), and its joints are matched to ours by name (``idx_q``/``idx_v``; continuous joints
have nq = 2 there, (cos, sin)). The random robots come from :func:`tests.reference.random_urdf.random_urdf`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

import cftlab as cft
from cftlab.errors import RuleError
from cftlab.model.robots.urdf import parse_urdf, resolve_path

from .reference.random_urdf import random_urdf

PANDA = "example-robot-data:panda_description/urdf/panda.urdf"
PANDA_JOINTS = [f"panda_joint{k}" for k in range(1, 8)]
PANDA_LOCKED = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
PANDA_OURS = {"panda_finger_joint1": 0.02}   # finger 2 mimics finger 1: locking it is an error
UR5 = "example-robot-data:ur_description/urdf/ur5_robot.urdf"
UR5_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
              "wrist_3_joint"]

# (seed, n_joints, branch, prismatic, fixed)
RANDOM = {
    "chain5": (0, 5, False, True, True),
    "tree7": (1, 7, True, True, True),
    "single": (2, 1, False, True, True),
    "chain6-revolute-nofixed": (3, 6, False, False, False),
    "tree9": (4, 9, True, True, True),
    "tree4-revolute": (5, 4, True, False, True),
}
TOL = 1e-9
N_STATES = 20


# ------------------------------------------------------------------------------------------------- helpers
def close(got, ref, tol=TOL, what=""):
    """|got - ref| <= tol * max(1, max |ref|)."""
    got, ref = np.asarray(got), np.asarray(ref)
    assert got.shape == ref.shape, (what, got.shape, ref.shape)
    scale = max(1.0, float(np.abs(ref).max()))
    err = float(np.abs(got - ref).max())
    assert err <= tol * scale, f"{what}: max error {err:.3e} > {tol:.0e} * {scale:.3g}"


def _set_joint(model, q, name, value):
    jid = model.getJointId(name)
    assert jid < model.njoints, name
    j = model.joints[jid]
    if j.nq == 1:
        q[j.idx_q] = value
    else:   # unbounded revolute: (cos, sin)
        assert j.nq == 2, (name, j.nq)
        q[j.idx_q], q[j.idx_q + 1] = np.cos(value), np.sin(value)


class PinRef:
    """Pinocchio model of ``path`` reduced to ``joints`` (in our order), the rest locked at ``locked``."""

    def __init__(self, path, joints, locked=None, gravity=None):
        full = pin.buildModelFromUrdf(str(resolve_path(path)))
        q0 = pin.neutral(full)
        for n, v in (locked or {}).items():
            _set_joint(full, q0, n, v)
        lock = [full.getJointId(n) for n in full.names[1:] if n not in joints]
        self.model = pin.buildReducedModel(full, lock, q0) if lock else full
        if gravity is not None:
            self.model.gravity.linear = np.asarray(gravity, float)
        self.data = self.model.createData()
        self.joints = list(joints)
        self.ids = [self.model.getJointId(n) for n in joints]
        assert all(i < self.model.njoints for i in self.ids)
        assert self.model.nv == len(joints)
        self.iv = np.array([self.model.joints[i].idx_v for i in self.ids])

    def q(self, q):
        qp = pin.neutral(self.model)
        for n, v in zip(self.joints, q, strict=True):
            _set_joint(self.model, qp, n, v)
        return qp

    def v(self, qd):
        vp = np.zeros(self.model.nv)
        vp[self.iv] = qd
        return vp

    def terms(self, q, qd):
        """(M, bias, g, C, oMi) in our joint order."""
        m, d = self.model, self.data
        qp, vp = self.q(q), self.v(qd)
        M = pin.crba(m, d, qp).copy()
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(m, d, qp, vp).copy()
        g = pin.computeGeneralizedGravity(m, d, qp).copy()
        C = pin.computeCoriolisMatrix(m, d, qp, vp).copy()
        pin.forwardKinematics(m, d, qp)
        T = np.stack([d.oMi[i].homogeneous for i in self.ids])
        ix = np.ix_(self.iv, self.iv)
        return M[ix], h[self.iv], g[self.iv], C[ix], T

    def with_scales(self, sm, sc, si):
        """A copy whose every moving body has m' = sm m, c' = sc c, I_c' = si I_c."""
        new = object.__new__(PinRef)
        new.__dict__.update(self.__dict__)
        new.model = self.model.copy()
        for i in self.ids:
            Y = new.model.inertias[i]
            new.model.inertias[i] = pin.Inertia(sm * Y.mass, sc * Y.lever, si * Y.inertia)
        new.data = new.model.createData()
        return new


def states(arm, n=N_STATES, seed=0):
    """Random (q, qd), shape (n, d): q within the joint limits (|q| <= pi where there are none)."""
    rng = np.random.default_rng(seed)
    lo, hi, _ = arm.joint_limits()
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    return rng.uniform(lo, hi, (n, arm.dof)), rng.uniform(-2.0, 2.0, (n, arm.dof))


def ours(arm, q, qd):
    """(M, bias, g, C, FK) of a 1-robot arm at states (S, d)."""
    Q, QD = q[:, None, :], qd[:, None, :]
    return (arm.inertia(Q)[:, 0], arm.bias(Q, QD)[:, 0], arm.gravity(Q)[:, 0], arm.coriolis(Q, QD)[:, 0],
            arm.forward_kinematics(q))


def compare(arm, ref, q, qd, coriolis=True, what=""):
    M, h, g, C, T = ours(arm, q, qd)
    for s in range(q.shape[0]):
        Mr, hr, gr, Cr, Tr = ref.terms(q[s], qd[s])
        close(M[s], Mr, what=f"{what} M, state {s}")
        close(h[s], hr, what=f"{what} bias, state {s}")
        close(g[s], gr, what=f"{what} gravity, state {s}")
        close(T[s], Tr, what=f"{what} forward kinematics, state {s}")
        if coriolis:
            close(C[s], Cr, what=f"{what} Coriolis matrix, state {s}")


@pytest.fixture(scope="module")
def random_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("random_urdf")
    out = {}
    for name, (seed, n, branch, prismatic, fixed) in RANDOM.items():
        p = root / f"{name}.urdf"
        p.write_text(random_urdf(np.random.default_rng(seed), n, branch=branch, prismatic=prismatic, fixed=fixed))
        out[name] = p
    return out


@pytest.fixture(scope="module")
def panda():
    return cft.robots.from_urdf(PANDA, PANDA_JOINTS, locked=PANDA_OURS)


def write(tmp_path, text, name="robot.urdf"):
    p = tmp_path / name
    p.write_text(text)
    return p


# ------------------------------------------------------------------------------------------- the generator
def test_random_urdf_is_valid_and_varied(random_files):
    for name, p in random_files.items():
        seed, n, branch, prismatic, fixed = RANDOM[name]
        tree = parse_urdf(p)
        assert tree.joint_names == tuple(f"j{k}" for k in range(n))
        assert np.all(tree.mass > 0)
        assert np.all(np.linalg.eigvalsh(tree.Icom) > 0)
        assert np.all(tree.parent < np.arange(n))
        children = np.bincount(tree.parent[tree.parent >= 0], minlength=n)
        assert (children.max() == 2) == branch, name
        assert bool(np.any(tree.jtype == 1)) == (prismatic and n >= 3), name
        if n >= 2:
            aligned = np.isclose(np.abs(tree.axis).max(axis=1), 1.0)
            assert aligned.any() and not aligned.all(), name
        # rotated joint frames, full inertias
        assert not np.allclose(tree.Xrot, np.eye(3))
        assert np.all(np.abs(tree.Icom[:, [0, 0, 1], [1, 2, 2]]) > 1e-7), name
    text = random_urdf(np.random.default_rng(0), 5)
    assert text == random_urdf(np.random.default_rng(0), 5)
    for kw in ("fixed_base", "fixed_mid", "fixed_tool", "fixed_tcp", 'type="continuous"', 'type="prismatic"'):
        assert kw in text
    assert "fixed" not in random_urdf(np.random.default_rng(0), 5, fixed=False)
    assert 'type="prismatic"' not in random_urdf(np.random.default_rng(0), 5, prismatic=False)
    with pytest.raises(ValueError, match="n_joints"):
        random_urdf(np.random.default_rng(0), 2, branch=True)


# ------------------------------------------------------------------------------------ against Pinocchio
def test_panda_matches_pinocchio(panda):
    assert panda.dof == 7 and panda.joint_names == tuple(PANDA_JOINTS)
    ref = PinRef(PANDA, PANDA_JOINTS, PANDA_LOCKED)
    q, qd = states(panda, seed=1)
    compare(panda, ref, q, qd, what="panda")
    # the mimic joint follows panda_finger_joint1 when only that one is given
    arm = cft.robots.from_urdf(PANDA, PANDA_JOINTS, locked={"panda_finger_joint1": 0.02})
    np.testing.assert_allclose(arm.inertia(q[:, None]), panda.inertia(q[:, None]), rtol=0, atol=1e-14)
    # locking the fingers elsewhere changes the merged hand and matches Pinocchio too
    closed = cft.robots.from_urdf(PANDA, PANDA_JOINTS, locked={"panda_finger_joint1": 0.0})
    assert np.abs(closed.inertia(q[:, None]) - panda.inertia(q[:, None])).max() > 1e-6
    compare(closed, PinRef(PANDA, PANDA_JOINTS, {}), q[:5], qd[:5], what="panda, fingers closed")
    b = np.random.default_rng(2).standard_normal((N_STATES, 1, 7))
    x = panda.solve(q[:, None], b)
    close(np.einsum("sij,sj->si", panda.inertia(q[:, None])[:, 0], x[:, 0]), b[:, 0], tol=1e-12, what="solve")


def test_panda_limits_match_pinocchio(panda):
    ref = PinRef(PANDA, PANDA_JOINTS, PANDA_LOCKED)
    iq = [ref.model.joints[i].idx_q for i in ref.ids]
    lo, hi, vel = panda.joint_limits()
    np.testing.assert_allclose(lo, ref.model.lowerPositionLimit[iq], rtol=0, atol=1e-12)
    np.testing.assert_allclose(hi, ref.model.upperPositionLimit[iq], rtol=0, atol=1e-12)
    np.testing.assert_allclose(vel, ref.model.velocityLimit[ref.iv], rtol=0, atol=1e-12)


def test_ur5_matches_pinocchio():
    arm = cft.robots.from_urdf(UR5)
    assert arm.joint_names == tuple(UR5_JOINTS)
    q, qd = states(arm, seed=3)
    compare(arm, PinRef(UR5, UR5_JOINTS), q, qd, what="ur5")


@pytest.mark.parametrize("name", list(RANDOM))
def test_random_urdf_matches_pinocchio(random_files, name):
    arm = cft.robots.from_urdf(random_files[name])
    ref = PinRef(random_files[name], arm.joint_names)
    q, qd = states(arm, seed=RANDOM[name][0] + 10)
    compare(arm, ref, q, qd, what=name)
    lo, hi, vel = arm.joint_limits()
    for k, jid in enumerate(ref.ids):
        j = ref.model.joints[jid]
        np.testing.assert_allclose(vel[k], ref.model.velocityLimit[j.idx_v], rtol=1e-15)
        if j.nq == 1:   # revolute, prismatic
            assert (lo[k], hi[k]) == (ref.model.lowerPositionLimit[j.idx_q], ref.model.upperPositionLimit[j.idx_q])
        else:           # continuous
            assert (lo[k], hi[k]) == (-np.inf, np.inf)


def test_random_urdf_tree_in_another_joint_order(random_files):
    """Any parents-first order of the joints gives the same dynamics, permuted."""
    p = random_files["tree7"]
    base = cft.robots.from_urdf(p)
    parent = base.tree.parent
    order = [0, 1, 5, 2, 6, 3, 4]
    assert all(parent[k] < 0 or order.index(int(parent[k])) < i for i, k in enumerate(order))
    arm = cft.robots.from_urdf(p, [f"j{k}" for k in order])
    q, qd = states(base, seed=4)
    close(arm.inertia(q[:, None, order]), base.inertia(q[:, None])[..., order, :][..., order], tol=1e-13)
    close(arm.bias(q[:, None, order], qd[:, None, order]), base.bias(q[:, None], qd[:, None])[..., order],
          tol=1e-13)
    compare(arm, PinRef(p, arm.joint_names), q[:5, order], qd[:5, order], what="tree7 reordered")


def test_locked_joints_of_random_chain_match_pinocchio(random_files):
    """Locking a continuous, a revolute and a prismatic joint inside a tree (merged at their values)."""
    p = random_files["tree9"]
    tree = parse_urdf(p)
    locked = {"j1": 0.7, "j3": -0.2, "j7": 0.1}
    kinds = {j.get("name"): j.get("type") for j in ET.parse(p).getroot().iter("joint")}
    assert [kinds[n] for n in locked] == ["continuous", "revolute", "prismatic"]
    joints = [n for n in tree.joint_names if n not in locked]
    arm = cft.robots.from_urdf(p, joints, locked=locked)
    assert arm.dof == 6
    q, qd = states(arm, n=8, seed=5)
    compare(arm, PinRef(p, joints, locked), q, qd, what=f"tree9 with {locked} locked")


@pytest.mark.parametrize("gravity", [(0.0, -9.81, 0.0), (1.5, -2.5, 7.0)])
def test_gravity_vector(random_files, panda, gravity):
    arm = cft.robots.from_urdf(PANDA, PANDA_JOINTS, gravity, locked=PANDA_OURS)
    q, qd = states(arm, n=6, seed=6)
    compare(arm, PinRef(PANDA, PANDA_JOINTS, PANDA_LOCKED, gravity=gravity), q, qd, coriolis=False,
            what=f"panda, gravity {gravity}")
    assert np.abs(arm.gravity(q[:, None]) - panda.gravity(q[:, None])).max() > 1.0
    p = random_files["tree7"]
    arm = cft.robots.from_urdf(p, gravity=gravity)
    q, qd = states(arm, n=6, seed=7)
    compare(arm, PinRef(p, arm.joint_names, gravity=gravity), q, qd, coriolis=False, what=f"tree7, {gravity}")
    zero = cft.robots.from_urdf(p, gravity=(0.0, 0.0, 0.0))
    qq = states(zero, n=4)[0][:, None]
    assert np.abs(zero.gravity(qq)).max() == 0.0


# --------------------------------------------------------------------------------------------- properties
def _property_cases(random_files, panda):
    yield "panda", panda
    for name in ("chain5", "tree7", "tree9"):
        yield name, cft.robots.from_urdf(random_files[name])


def test_mass_matrix_symmetric_positive_definite(random_files, panda):
    for name, arm in _property_cases(random_files, panda):
        q, _ = states(arm, seed=8)
        M = arm.inertia(q[:, None])
        np.testing.assert_array_equal(M, np.swapaxes(M, -1, -2), err_msg=name)
        assert np.linalg.eigvalsh(M).min() > 0, name


def test_mdot_minus_2c_skew_and_energy(random_files, panda):
    h = 1e-5
    for name, arm in _property_cases(random_files, panda):
        q, qd = states(arm, seed=9)
        Q, QD = q[:, None], qd[:, None]
        Mdot = (arm.inertia(Q + h * QD) - arm.inertia(Q - h * QD)) / (2 * h)
        C = arm.coriolis(Q, QD)
        scale = max(1.0, float(np.abs(Mdot).max()))
        S = Mdot - 2 * C
        assert np.abs(S + np.swapaxes(S, -1, -2)).max() < 1e-6 * scale, name
        assert np.abs(S).max() > 1e-3 * scale, name   # not trivially zero
        # C qd + g is the bias, and qd^T (bias - g) = 1/2 qd^T Mdot qd
        close(np.einsum("...ij,...j->...i", C, QD) + arm.gravity(Q), arm.bias(Q, QD), tol=1e-12, what=name)
        power = np.einsum("...i,...i->...", QD, arm.bias(Q, QD) - arm.gravity(Q))
        close(power, 0.5 * np.einsum("...i,...ij,...j->...", QD, Mdot, QD), tol=1e-6, what=f"{name} energy")
        # Christoffel symbols are symmetric: C(q, x) y = C(q, y) x
        y = np.random.default_rng(10).standard_normal(QD.shape)
        close(np.einsum("...ij,...j->...i", C, y), np.einsum("...ij,...j->...i", arm.coriolis(Q, y), QD),
              tol=1e-12, what=f"{name} Christoffel symmetry")


# ------------------------------------------------------------------------------------------- scale factors
def test_scaling_mass_and_inertia_scales_everything(panda):
    arm = cft.robots.from_urdf(PANDA, PANDA_JOINTS, locked=PANDA_OURS, mass_scale=2.0, inertia_scale=2.0)
    q, qd = states(arm, seed=11)
    Q, QD = q[:, None], qd[:, None]
    close(arm.inertia(Q), 2 * panda.inertia(Q), tol=1e-13)
    close(arm.bias(Q, QD), 2 * panda.bias(Q, QD), tol=1e-13)
    close(arm.gravity(Q), 2 * panda.gravity(Q), tol=1e-13)
    # mass alone: I_c is kept, so M is not doubled; gravity (m and m c) is
    m_only = cft.robots.from_urdf(PANDA, PANDA_JOINTS, locked=PANDA_OURS, mass_scale=2.0)
    close(m_only.gravity(Q), 2 * panda.gravity(Q), tol=1e-13)
    assert np.abs(m_only.inertia(Q) - 2 * panda.inertia(Q)).max() > 1e-4


def test_per_robot_scales_match_pinocchio(random_files):
    p = random_files["tree7"]
    sm, sc, si = [1.0, 2.0, 0.5], [1.0, 0.7, 1.3], [1.0, 1.5, 0.8]
    arm = cft.robots.from_urdf(p, n_robots=3, mass_scale=sm, com_scale=sc, inertia_scale=si)
    base = cft.robots.from_urdf(p)
    assert arm.n_robots == 3
    ref = PinRef(p, arm.joint_names)
    rng = np.random.default_rng(12)
    q, qd = rng.uniform(-2, 2, (4, 3, arm.dof)), rng.uniform(-2, 2, (4, 3, arm.dof))
    M, h, g = arm.inertia(q), arm.bias(q, qd), arm.gravity(q)
    assert M.shape == (4, 3, 7, 7) and h.shape == g.shape == (4, 3, 7)
    # robot 0 is unscaled
    close(M[:, 0], base.inertia(q[:, :1])[:, 0], tol=1e-14)
    for i in range(3):
        r = ref.with_scales(sm[i], sc[i], si[i])
        for s in range(q.shape[0]):
            Mr, hr, gr, _, _ = r.terms(q[s, i], qd[s, i])
            close(M[s, i], Mr, what=f"robot {i} M, state {s}")
            close(h[s, i], hr, what=f"robot {i} bias, state {s}")
            close(g[s, i], gr, what=f"robot {i} gravity, state {s}")
    # the same robot with scalar scales equals robot i
    one = cft.robots.from_urdf(p, mass_scale=sm[1], com_scale=sc[1], inertia_scale=si[1])
    close(one.inertia(q[:, 1:2]), M[:, 1:2], tol=1e-14)
    close(one.bias(q[:, 1:2], qd[:, 1:2]), h[:, 1:2], tol=1e-14)
    with pytest.raises(RuleError) as e:
        cft.robots.from_urdf(p, n_robots=3, mass_scale=[1.0, 2.0])
    assert e.value.key == "mass_scale" and "expected 1 or N = 3" in e.value.message
    with pytest.raises(RuleError) as e:
        cft.robots.from_urdf(p, com_scale=-1.0)
    assert e.value.key == "com_scale" and "> 0" in e.value.message


# ------------------------------------------------------------------------------------------ error paths
GOOD_INERTIAL = ('<inertial><origin xyz="0 0 0.1"/><mass value="1.0"/>'
                 '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>')
LIMIT = '<limit lower="-2" upper="2" effort="10" velocity="2"/>'


def small_urdf(link1=GOOD_INERTIAL, link2=GOOD_INERTIAL, limit0=LIMIT, extra="", type0="revolute"):
    return f"""<?xml version="1.0"?>
<robot name="small">
  <link name="base"/>
  <link name="l1">{link1}</link>
  <link name="l2">{link2}</link>
  <joint name="j0" type="{type0}"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>{limit0}</joint>
  <joint name="j1" type="revolute"><origin xyz="0 0 0.3"/><parent link="l1"/><child link="l2"/>
    <axis xyz="0 1 0"/>{LIMIT}</joint>
  {extra}
</robot>
"""


def inertial(mass=1.0, ixx=0.01, iyy=0.01, izz=0.01, ixy=0.0, ixz=0.0, iyz=0.0):
    return (f'<inertial><mass value="{mass}"/><inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" '
            f'iyz="{iyz}" izz="{izz}"/></inertial>')


def rule_error(path, joints=None, locked=None):
    with pytest.raises(RuleError) as e:
        parse_urdf(path, joints, locked)
    return e.value


def test_small_urdf_is_fine(tmp_path):
    tree = parse_urdf(write(tmp_path, small_urdf()))
    assert tree.joint_names == ("j0", "j1")
    # a moving link without <inertial> is fine when a link with mass is fixed to it (a tool frame, say)
    extra = ('<link name="tool">' + GOOD_INERTIAL + '</link><joint name="f" type="fixed"><origin xyz="0.1 0 0"/>'
             '<parent link="l1"/><child link="tool"/></joint>')
    tree = parse_urdf(write(tmp_path, small_urdf(link1="", extra=extra), "tool.urdf"))
    assert tree.mass[0] == 1.0
    np.testing.assert_allclose(tree.com[0], [0.1, 0.0, 0.1], atol=1e-15)
    # a continuous joint needs no <limit>
    tree = parse_urdf(write(tmp_path, small_urdf(type0="continuous", limit0=""), "continuous.urdf"))
    assert tree.lower[0] == -np.inf and tree.upper[0] == np.inf and tree.velocity[0] == np.inf
    assert tree.lower[1] == -2.0 and tree.upper[1] == 2.0 and tree.velocity[1] == 2.0


@pytest.mark.parametrize(("case", "key", "fragment"), [
    (dict(link1=""), "urdf", "the body moved by joint 'j0' (link 'l1' and the links fixed to it) has zero mass"),
    (dict(link2=inertial(mass=0.0)), "urdf", "joint 'j1' (link 'l2' and the links fixed to it) has zero mass"),
    (dict(link1=inertial(mass=-1.0)), "urdf", "link 'l1' has mass -1.0; expected a finite mass >= 0"),
    (dict(link2=inertial(ixx=0.1, iyy=0.1, izz=1.0)), "urdf", "violate the triangle inequality"),
    (dict(link1=inertial(ixx=0.1, iyy=0.1, izz=0.1, ixy=0.2)), "urdf", "negative principal moment"),
    (dict(link1=inertial(ixx=-0.1, iyy=0.1, izz=0.1)), "urdf", "expected positive semi-definite"),
    (dict(limit0=""), "urdf", "joint 'j0' (revolute) has no limits lower < upper"),
    (dict(limit0='<limit lower="1" upper="1" effort="1" velocity="1"/>'), "urdf", "has no limits lower < upper"),
    (dict(extra='<link name="l3"/><joint name="j2" type="revolute"><parent link="l2"/><child link="l3"/>'
          '<axis xyz="0 0 1"/>' + LIMIT + '</joint>'), "urdf", "joint 'j2' (link 'l3' and the links fixed to it)"),
    (dict(type0="prismatic", limit0=""), "urdf", "joint 'j0' (prismatic) has no limits lower < upper"),
])
def test_bad_urdf(tmp_path, case, key, fragment):
    e = rule_error(write(tmp_path, small_urdf(**case)))
    assert e.key == key
    assert fragment in e.message, e.message
    with pytest.raises(RuleError):
        cft.robots.from_urdf(tmp_path / "robot.urdf")


def test_bad_inertia_of_a_fixed_link_is_reported(tmp_path):
    extra = ('<link name="tool">' + inertial(ixx=0.1, iyy=0.1, izz=1.0) + '</link><joint name="f" type="fixed">'
             '<parent link="l2"/><child link="tool"/></joint>')
    e = rule_error(write(tmp_path, small_urdf(extra=extra)))
    assert e.key == "urdf" and "link 'tool'" in e.message and "triangle inequality" in e.message


@pytest.mark.parametrize(("joints", "locked", "key", "fragment"), [
    (["j0", "nope"], None, "joints", "'nope': not a movable joint"),
    (["j0", "j1"], {"j1": 0.1}, "locked", "'j1' is also in joints"),
    (["j0"], {"nope": 0.1}, "locked", "'nope': not a movable joint"),
    (["j1", "j0"], None, "joints", "joint 'j1' is listed before the joint 'j0' that carries it"),
    (["j0", "j0"], None, "joints", "a joint is named twice"),
    ([], None, "joints", "no movable joint"),
])
def test_bad_joint_selection(tmp_path, joints, locked, key, fragment):
    e = rule_error(write(tmp_path, small_urdf()), joints, locked)
    assert e.key == key
    assert fragment in e.message, e.message


def test_missing_and_unreadable_files(tmp_path):
    e = rule_error(tmp_path / "missing.urdf")
    assert e.key == "urdf" and "no such file" in e.message
    e = rule_error("example-robot-data:nothing/urdf/none.urdf")
    assert e.key == "urdf" and "no such file" in e.message
    e = rule_error(write(tmp_path, "this is not <xml at all", "junk.urdf"))
    assert e.key == "urdf" and "not a readable URDF" in e.message
    e = rule_error(write(tmp_path, "", "empty.urdf"))
    assert e.key == "urdf" and "not a readable URDF" in e.message
    e = rule_error(write(tmp_path, "<foo/>", "not_a_robot.urdf"))
    assert e.key == "urdf" and "not a readable URDF" in e.message


@pytest.mark.parametrize("kind", ["revolute", "fixed"])
def test_joint_to_undefined_link(tmp_path, kind):
    """A joint whose child link is not defined is a rule error naming the link (not a KeyError)."""
    limit = LIMIT if kind == "revolute" else ""
    extra = f'<joint name="j2" type="{kind}"><parent link="l2"/><child link="ghost"/>{limit}</joint>'
    e = rule_error(write(tmp_path, small_urdf(extra=extra)), ["j0", "j1"])
    assert e.key == "urdf" and "ghost" in e.message, e.message


# ------------------------------------------------------------------------------------ forward kinematics
def test_panda_forward_kinematics_matches_pinocchio(panda):
    ref = PinRef(PANDA, PANDA_JOINTS, PANDA_LOCKED)
    q, _ = states(panda, seed=13)
    T = panda.forward_kinematics(q)
    assert T.shape == (N_STATES, 7, 4, 4)
    for s in range(N_STATES):
        pin.forwardKinematics(ref.model, ref.data, ref.q(q[s]))
        for k, jid in enumerate(ref.ids):
            close(T[s, k], ref.data.oMi[jid].homogeneous, tol=1e-12, what=f"state {s}, body {k}")
    # batch shapes
    assert panda.forward_kinematics(q.reshape(4, 5, 7)).shape == (4, 5, 7, 4, 4)
    close(panda.forward_kinematics(q.reshape(4, 5, 7)).reshape(T.shape), T, tol=0)


def test_locking_a_mimic_joint_is_an_error():
    """Finger 2 mimics finger 1: a value for it would be ignored, so naming it in ``locked`` is refused."""
    with pytest.raises(RuleError) as ei:
        cft.robots.from_urdf(PANDA, PANDA_JOINTS, locked=PANDA_LOCKED)
    assert ei.value.key == "locked" and "mimics 'panda_finger_joint1'" in ei.value.message


def test_link_with_two_parents_is_an_error(tmp_path):
    extra = f'<joint name="j2" type="revolute"><parent link="base"/><child link="l2"/>{LIMIT}</joint>'
    e = rule_error(write(tmp_path, small_urdf(extra=extra)), ["j0", "j1"])
    assert e.key == "urdf" and "child of two joints" in e.message, e.message


def test_a_mimic_of_an_actuated_joint_is_an_error():
    """Finger 2 mimics finger 1: with finger 1 actuated, finger 2 would have been welded at 0 (its master's
    locked value), a silently wrong arm; it is refused with the rule and the way out."""
    with pytest.raises(RuleError) as ei:
        cft.robots.from_urdf(PANDA, [*PANDA_JOINTS, "panda_finger_joint1"])
    assert ei.value.key == "joints"
    assert ("joint 'panda_finger_joint2' mimics the actuated joint 'panda_finger_joint1'" in ei.value.message
            and "lock 'panda_finger_joint1'" in ei.value.message)
