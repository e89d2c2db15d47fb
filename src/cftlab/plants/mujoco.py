r"""MuJoCo as the true plant: N copies of one arm in one MuJoCo model, stepped by MuJoCo's own integrator.

:class:`MujocoNetwork` builds one ``MjModel`` holding N copies of an arm (a URDF through MuJoCo's own URDF
importer, or an MJCF file), each attached with the name prefix ``r{i}_`` at its own base position on a grid
spread so that no two arms can reach each other. The engine calls it once per control period: it writes the
joint torques of every robot into ``qfrc_applied`` and advances ``nstep`` MuJoCo steps in one call
(``mujoco.mj_step(m, d, nstep)``); states go in and out as (N, d) arrays through index arrays built once.

What the plant is, against cftlab's own model of the same URDF (docs/howto/mujoco.md):

* **Rigid bodies: the same.** Every joint that is not actuated is welded at its ``locked`` value (a mimic joint
  at ``multiplier * master + offset``, as :func:`cftlab.model.robots.urdf.parse_urdf` does), and MuJoCo's
  ``fusestatic`` merges the welded and fixed links into the moving body that carries them. The per-robot
  factors then act on that merged body, as :class:`cftlab.model.robots.urdf.UrdfArm` does: :math:`m'=s_mm`,
  :math:`c'=s_cc` (centre of mass in the body frame, the joint's frame), :math:`I_c'=s_II_c` (inertia about the
  centre of mass: MuJoCo's principal moments, its principal axes unchanged). With the passive terms zero,
  M(q) and the bias forces equal cftlab's to rounding (tests/test_mujoco_plant.py).
* **What cftlab's model lacks:** joint damping (:math:`-b\dot q`), rotor armature (added to M's diagonal) and
  dry friction loss (a constraint of MuJoCo's solver), by default the URDF's ``<dynamics damping friction>``
  (the Panda's: damping 0.003 N m s/rad, friction 0) and armature 0; the joint range as a one-sided limit
  constraint (``joint_limits``); self-collision of each arm's collision geometry (``contacts``); and MuJoCo's
  time stepping (``integrator``, ``timestep``) in place of cftlab's.
* **Not here:** torque saturation (the ``<limit effort>`` is reported by :meth:`MujocoNetwork.effort_limits`
  and applied by whoever computes the torque: ``qfrc_applied`` is not clamped by MuJoCo), sensors, actuators
  of an MJCF file (deleted: the torque is applied directly), a floor.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field

from ..engine.part import Config
from ..errors import RuleError

__all__ = ["INTEGRATORS", "MUJOCO_EXTRA", "MujocoConfig", "MujocoNetwork", "MujocoPlant", "require_mujoco"]

NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]

Arr = NDArray[np.float64]
MUJOCO_EXTRA = "pip install 'cftlab[mujoco]'"
INTEGRATORS = {"implicitfast": "mjINT_IMPLICITFAST", "rk4": "mjINT_RK4", "euler": "mjINT_EULER",
               "implicit": "mjINT_IMPLICIT"}
MESH_SUFFIXES = (".stl", ".obj", ".msh")   # the mesh files MuJoCo reads
CONTACT_BITS = 31                          # robots i, j with i != j (mod 31) never collide (contype/conaffinity)


def require_mujoco() -> Any:
    """The ``mujoco`` module, or a one-line :class:`~cftlab.errors.RuleError` naming the extra."""
    try:
        import mujoco
    except ImportError:
        raise RuleError("robots.true.model", f"= 'mujoco' needs the mujoco extra: {MUJOCO_EXTRA}") from None
    return mujoco


# ------------------------------------------------------------------------------------------------ small helpers
def _per_robot(name: str, value: ArrayLike, n: int) -> Arr:
    a = np.atleast_1d(np.asarray(value, float))
    if a.ndim != 1 or a.size not in (1, n):
        raise RuleError(name, f"{a.size} values given; expected 1 or N = {n}")
    if np.any(~np.isfinite(a) | (a <= 0)):
        raise RuleError(name, f"= {a.tolist()}: expected finite values > 0")
    return np.broadcast_to(a, (n,)).copy()


def _per_joint(name: str, value: ArrayLike, n: int, d: int) -> Arr:
    """A passive term given as a scalar, d values (per joint) or (N, d) values (per robot and joint)."""
    a = np.asarray(value, float)
    if a.ndim == 0 or a.shape in ((d,), (n, d)):
        a = np.broadcast_to(a, (n, d)).copy()
    else:
        raise RuleError(name, f"shape {a.shape}: expected a scalar, d = {d} values or (N, d) = ({n}, {d})")
    if np.any(~np.isfinite(a) | (a < 0)):
        raise RuleError(name, f"= {a.tolist()}: expected finite values >= 0")
    return a


def _quat_mul(a: Arr, b: Arr) -> Arr:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _quat_rot(q: Arr, v: Arr) -> Arr:
    w, x, y, z = q / np.linalg.norm(q)
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return R @ v


def _mesh_file(urdf: Path, ref: str) -> Path:
    """The file a URDF ``<mesh filename>`` names: ``package://pkg/rest`` is looked for above the URDF's folder (a
    folder named ``pkg``, or ``pkg/`` inside an ancestor: example-robot-data's layout), ``file://`` and absolute
    paths as they are, a relative path beside the URDF."""
    if ref.startswith("package://"):
        pkg, _, rest = ref[len("package://"):].partition("/")
        for a in urdf.resolve().parents:
            for cand in ((a / rest,) if a.name == pkg else ()) + (a / pkg / rest,):
                if cand.is_file():
                    return cand
        raise RuleError("urdf", f"collision mesh {ref!r}: package {pkg!r} not found above {urdf.parent} "
                        "(contacts = false drops the collision geometry)")
    p = Path(ref[len("file://"):] if ref.startswith("file://") else ref)
    p = p if p.is_absolute() else urdf.parent / p
    if not p.is_file():
        raise RuleError("urdf", f"collision mesh {ref!r}: no such file ({p}; contacts = false drops the collision "
                        "geometry)")
    return p


def _urdf_xml(path: Path, contacts: bool) -> tuple[str, dict[str, tuple[str, float, float]]]:
    """The URDF as MuJoCo's importer is given it, and its mimic joints {joint: (master, multiplier, offset)}.

    Visuals are dropped (MuJoCo does not read COLLADA, and a plant needs none); collisions too without contacts,
    else their mesh paths are made absolute. The compiler element: fuse static bodies (cftlab merges fixed and
    locked links the same way), no inertia from geometry (a link without ``<inertial>`` is massless in cftlab),
    no rebalancing of the inertias, angles in radians.
    """
    root = ET.fromstring(path.read_bytes())
    for link in root.iter("link"):
        for v in link.findall("visual"):
            link.remove(v)
        for c in link.findall("collision"):
            mesh = c.find("geometry/mesh")
            if not contacts:
                link.remove(c)
            elif mesh is not None:
                f = _mesh_file(path, mesh.get("filename", ""))
                if f.suffix.lower() not in MESH_SUFFIXES:
                    raise RuleError("urdf", f"collision mesh {f.name!r}: MuJoCo reads {', '.join(MESH_SUFFIXES)} "
                                    "meshes only (contacts = false drops the collision geometry)")
                mesh.set("filename", str(f))
    mimic = {}
    for j in root.iter("joint"):
        mm = j.find("mimic")
        if mm is not None:
            mimic[j.get("name", "")] = (mm.get("joint", ""), float(mm.get("multiplier", 1.0)),
                                        float(mm.get("offset", 0.0)))
    for old in root.findall("mujoco"):
        root.remove(old)
    ET.SubElement(ET.SubElement(root, "mujoco"), "compiler", angle="radian", discardvisual="true",
                  strippath="false", fusestatic="true", balanceinertia="false", inertiafromgeom="false")
    return ET.tostring(root, encoding="unicode"), mimic


# ------------------------------------------------------------------------------------------------------ the plant
class MujocoNetwork:
    r"""N copies of one arm in one MuJoCo model: the true plant of a network, stepped in one call per period.

    Parameters
    ----------
    urdf : str or Path, optional
        A URDF file or ``example-robot-data:<robot>/urdf/<file>.urdf``, loaded by MuJoCo's URDF importer. Exactly
        one of ``urdf`` and ``mjcf``.
    joints : list of str, optional
        The actuated joints, in order (the columns of q, qd and tau). Default: as cftlab's URDF arm (every
        movable joint that mimics none), for MJCF every hinge and slide joint in tree order.
    mjcf : str or Path, optional
        An MJCF file of one fixed-base arm whose hinge/slide joints include ``joints`` (its actuators, sensors and
        keyframes are deleted; the torques are applied directly).
    n_robots : int
        N.
    locked : dict, optional
        {joint: value} of the other movable joints, welded there (default 0; a URDF mimic joint follows its master
        as ``multiplier * value + offset``), e.g. ``{"panda_finger_joint1": 0.02}``.
    gravity : array_like, shape (3,)
        In the arm's root frame (every base is a pure translation of it), m/s^2.
    mass_scale, com_scale, inertia_scale : float or array_like, shape (N,)
        cftlab's :class:`~cftlab.model.robots.urdf.UrdfArm` semantics on every moving body after merging:
        :math:`m'=s_mm`, :math:`c'=s_cc`, :math:`I_c'=s_II_c`.
    damping, armature, frictionloss : float or array_like, shape (d,) or (N, d), optional
        MuJoCo's joint damping (N m s/rad), rotor armature (kg m^2, added to M's diagonal) and friction loss (N m).
        Default (None): the file's values (URDF ``<dynamics damping friction>``; armature 0); 0 where absent.
    timestep : float
        MuJoCo's step (s).
    integrator : str
        ``"implicitfast"`` (default), ``"RK4"``, ``"Euler"`` (semi-implicit) or ``"implicit"``.
    contacts : bool
        Self-collision of each arm's collision geometry (MuJoCo's default filter: a body never collides with its
        parent, nor with bodies welded to it). Arms never collide with one another: they stand ``spacing`` apart,
        and robot i's geoms carry contype = conaffinity = 2^(i mod 31). Off: no collision geometry is loaded.
    joint_limits : bool
        The joints' ranges as MuJoCo limit constraints (on: the arm stops at its range, as a real one would).
    spacing : float, optional
        Distance between neighbouring bases on the grid (m); default twice the arm's reach plus 0.5 m.

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        The one model and the data :meth:`step` advances.
    qpos_index, dof_index : ndarray of int, shape (N, d)
        ``data.qpos[qpos_index[i, k]]`` is joint k of robot i; ``dof_index`` likewise into qvel and the forces.
    base_positions : ndarray, shape (N, 3)
    """

    def __init__(self, urdf: str | Path | None = None, joints: list[str] | tuple[str, ...] | None = None, *,
                 mjcf: str | Path | None = None, n_robots: int = 1, locked: dict[str, float] | None = None,
                 gravity: ArrayLike = (0.0, 0.0, -9.81), mass_scale: ArrayLike = 1.0, com_scale: ArrayLike = 1.0,
                 inertia_scale: ArrayLike = 1.0, damping: ArrayLike | None = None,
                 armature: ArrayLike | None = None, frictionloss: ArrayLike | None = None,
                 timestep: float = 1e-3, integrator: str = "implicitfast", contacts: bool = True,
                 joint_limits: bool = True, spacing: float | None = None) -> None:
        mujoco = require_mujoco()
        self._mj = mujoco
        if (urdf is None) == (mjcf is None):
            raise RuleError("urdf", "give exactly one of urdf and mjcf")
        n = int(n_robots)
        if n < 1:
            raise RuleError("n_robots", f"= {n_robots}: expected >= 1")
        g = np.asarray(gravity, float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise RuleError("gravity", f"= {g.tolist()}: expected 3 finite values")
        if not (math.isfinite(timestep) and timestep > 0):
            raise RuleError("timestep", f"= {timestep}: expected a finite step > 0 s")
        key = str(integrator).lower()
        if key not in INTEGRATORS:
            raise RuleError("integrator", f"= {integrator!r}: expected one of implicitfast, RK4, Euler, implicit")
        sm, sc, si = (_per_robot(k, v, n) for k, v in
                      (("mass_scale", mass_scale), ("com_scale", com_scale), ("inertia_scale", inertia_scale)))
        locked = {str(k): float(v) for k, v in (locked or {}).items()}
        self.n_robots, self.tree, self.source = n, None, str(urdf if urdf is not None else mjcf)

        if urdf is not None:
            from ..model.robots.urdf import parse_urdf, resolve_path

            self.tree = parse_urdf(urdf, joints, locked)   # cftlab's rules of a URDF, its joints and limits
            names = list(self.tree.joint_names)
            xml, mimic = _urdf_xml(resolve_path(urdf), contacts)
            arm = mujoco.MjSpec.from_string(xml)
        else:
            p = Path(mjcf).expanduser()
            if not p.is_file():
                raise RuleError("mjcf", f"= {str(mjcf)!r}: no such file")
            arm = mujoco.MjSpec.from_file(str(p))
            arm.compiler.fusestatic = True
            mimic = {}
            movable = [j.name for j in arm.joints if j.type in (mujoco.mjtJoint.mjJNT_HINGE,
                                                                 mujoco.mjtJoint.mjJNT_SLIDE)]
            names = list(joints) if joints is not None else movable
        self.joint_names = tuple(names)
        self.dof = d = len(names)
        self._weld(arm, names, locked, mimic)
        if not contacts:
            for gm in list(arm.geoms):
                arm.delete(gm)

        one = arm.compile()                                  # one arm alone: its reach sets the spacing
        reach = self._reach(one)
        self.spacing = float(spacing) if spacing is not None else 2.0 * reach + 0.5
        cols = math.ceil(math.sqrt(n))
        self.base_positions = np.array([[(i % cols) * self.spacing, (i // cols) * self.spacing, 0.0]
                                        for i in range(n)])

        net = mujoco.MjSpec()
        net.modelname = f"cftlab_{n}x{Path(self.source).stem}"
        net.compiler.fusestatic = True
        net.compiler.inertiafromgeom = arm.compiler.inertiafromgeom
        net.compiler.balanceinertia = False
        for i in range(n):
            frame = net.worldbody.add_frame(pos=self.base_positions[i])
            _attach(net, arm, frame, f"r{i}_")
        if contacts:
            bit = {f"r{i}_": 1 << (i % CONTACT_BITS) for i in range(n)}
            for b in net.bodies:
                pre = b.name.split("_", 1)[0] + "_" if b.name.startswith("r") else ""
                for gm in b.geoms:
                    if pre in bit:
                        gm.contype = gm.conaffinity = bit[pre]
        m = net.compile()

        jid = np.array([[m.joint(f"r{i}_{nm}").id for nm in names] for i in range(n)], dtype=np.int64)
        self._jid = jid
        self.qpos_index = np.ascontiguousarray(m.jnt_qposadr[jid])
        self.dof_index = np.ascontiguousarray(m.jnt_dofadr[jid])
        if m.nv != n * d:
            extra = sorted(set(range(m.njnt)) - set(jid.ravel().tolist()))
            raise RuleError("joints", f"the model has {m.nv} degrees of freedom, N d = {n * d} expected: joints "
                            f"{[m.joint(k).name for k in extra][:4]} are neither actuated nor welded")

        # per-robot scale factors on the merged moving bodies (after fusestatic: cftlab's merge, then its scaling)
        for i in range(n):
            bodies = sorted(set(m.jnt_bodyid[jid[i]].tolist()))
            for b in bodies:
                m.body_mass[b] *= sm[i]
                m.body_ipos[b] *= sc[i]
                m.body_inertia[b] *= si[i]
            if not (sm[i] == sc[i] == si[i] == 1.0):
                self._check_merged(m, i, bodies)
        m.opt.gravity[:] = g
        m.opt.timestep = float(timestep)
        m.opt.integrator = getattr(mujoco.mjtIntegrator, INTEGRATORS[key])
        if hasattr(mujoco.mjtDisableBit, "mjDSBL_AUTORESET"):   # MuJoCo >= 3.3: never reset the state silently
            m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        if not contacts:
            m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        if not joint_limits:
            m.jnt_limited[jid.ravel()] = 0
        v = self.dof_index
        for name, value, field in (("damping", damping, m.dof_damping), ("armature", armature, m.dof_armature),
                                   ("frictionloss", frictionloss, m.dof_frictionloss)):
            if value is not None:
                field[v] = _per_joint(name, value, n, d)
        self.model = m
        self.data = mujoco.MjData(m)
        mujoco.mj_setConst(m, self.data)   # the constants that depend on the inertias (after the scaling)
        self._scratch = mujoco.MjData(m)   # for mass_matrix / bias: never the stepped state
        self.integrator, self.contacts, self.joint_limits = key, bool(contacts), bool(joint_limits)

    # ---------------------------------------------------------------------------------------------- building
    def _weld(self, arm: Any, names: list[str], locked: dict[str, float],
              mimic: dict[str, tuple[str, float, float]]) -> None:
        """Weld every movable joint that is not in ``names`` at its locked value; delete what refers to them."""
        mj = self._mj
        hinge, slide = mj.mjtJoint.mjJNT_HINGE, mj.mjtJoint.mjJNT_SLIDE
        joints = {j.name: j for j in arm.joints}
        for nm in names:
            if nm not in joints or joints[nm].type not in (hinge, slide):
                raise RuleError("joints", f"= {nm!r}: not a hinge or slide joint of {self.source!r} "
                                f"(movable: {', '.join(k for k, j in joints.items() if j.type in (hinge, slide))})")
        if len(set(names)) != len(names):
            raise RuleError("joints", f"= {names}: a joint is named twice")
        for nm in locked:
            if nm not in joints:
                raise RuleError("locked", f"{nm!r}: not a joint of {self.source!r}")
            if nm in names:
                raise RuleError("locked", f"{nm!r} is also in joints; a joint is either actuated or locked")
        weld = [j for k, j in joints.items() if k not in names]
        for j in weld:
            if j.type not in (hinge, slide):
                raise RuleError("joints", f"joint {j.name!r} of {self.source!r} is a free or ball joint; the plant "
                                "is a fixed-base arm of hinge and slide joints")
        welded = {j.name for j in weld}
        mimic = dict(mimic)
        for e in arm.equalities:   # an MJCF's joint coupling q1 = c0 + c1 q2 (+ ...): a mimic, as a URDF's
            if e.type == mj.mjtEq.mjEQ_JOINT and e.name1 in welded and e.name1 not in mimic:
                if e.name2 and e.name2 not in welded:
                    raise RuleError("locked", f"joint {e.name1!r} is coupled to the actuated joint {e.name2!r} "
                                    "(an equality of the MJCF); actuate it too, or lock both")
                c = np.asarray(e.data[:5], float)
                if np.any(c[2:] != 0) or (e.name2 and joints[e.name1].ref != 0) or \
                        (e.name2 and joints[e.name2].ref != 0):
                    raise RuleError("locked", f"joint {e.name1!r}: only a linear coupling to another joint, about "
                                    "zero references, is followed when welding")
                mimic[e.name1] = (e.name2, float(c[1]) if e.name2 else 0.0, float(c[0]))
        value = {}
        for j in weld:
            if j.name in mimic:
                ref, mult, off = mimic[j.name]
                value[j.name] = mult * locked.get(ref, 0.0) + off
            else:
                value[j.name] = locked.get(j.name, 0.0)
        for e in list(arm.equalities):   # a mimic as MuJoCo's importer writes it (a joint equality)
            if e.type == mj.mjtEq.mjEQ_JOINT and (e.name1 in welded or e.name2 in welded):
                arm.delete(e)
        for a in list(arm.actuators):
            arm.delete(a)
        for s in list(arm.sensors):
            arm.delete(s)
        for k in list(arm.keys):
            arm.delete(k)
        degree = bool(arm.compiler.degree)
        for j in weld:
            body = j.parent
            quat = np.asarray(body.quat, float)
            if body.alt.type != mj.mjtOrientation.mjORIENTATION_QUAT:
                quat = np.asarray(arm.resolve_orientation(degree, arm.compiler.eulerseq, body.alt), float)
                body.alt.type = mj.mjtOrientation.mjORIENTATION_QUAT
            axis = np.asarray(j.axis, float)
            axis = axis / np.linalg.norm(axis)
            ref = float(j.ref) * (math.pi / 180.0 if degree and j.type == hinge else 1.0)
            x = value[j.name] - ref
            if j.type == hinge:   # the body's frame after turning by x about the axis through the joint's pos
                qm = np.concatenate([[math.cos(x / 2)], math.sin(x / 2) * axis])
                pj = np.asarray(j.pos, float)
                tm = pj - _quat_rot(qm, pj)
            else:
                qm, tm = np.array([1.0, 0.0, 0.0, 0.0]), axis * x
            body.pos = np.asarray(body.pos, float) + _quat_rot(quat, tm)
            body.quat = _quat_mul(quat, qm)
            arm.delete(j)

    @staticmethod
    def _reach(m: Any) -> float:
        """An upper bound of the arm's reach from its base: the chain lengths plus the largest geom's radius."""
        depth = np.zeros(m.nbody)
        for b in range(1, m.nbody):
            depth[b] = depth[m.body_parentid[b]] + float(np.linalg.norm(m.body_pos[b])) + \
                float(np.linalg.norm(m.body_ipos[b]))
        geom = max((float(np.linalg.norm(m.geom_pos[k])) + float(m.geom_rbound[k]) for k in range(m.ngeom)),
                   default=0.0)
        return float(depth.max()) + geom

    def _check_merged(self, m: Any, i: int, moving: list[int]) -> None:
        """Scaling the moving bodies is cftlab's semantics only if every massive body of the arm is one of them."""
        pre = f"r{i}_"
        for b in range(1, m.nbody):
            if m.body(b).name.startswith(pre) and b not in moving and m.body_mass[b] > 0 and \
                    m.body_parentid[b] != 0:
                raise RuleError("mass_scale", f"body {m.body(b).name!r} has mass but no joint and was not merged into "
                                "its moving body by MuJoCo (fusestatic), so the scale factors cannot act on the "
                                "merged body as cftlab's do")

    # ------------------------------------------------------------------------------------------ batch interface
    def set_state(self, q: ArrayLike, qd: ArrayLike, time: float | None = None) -> None:
        """Put every robot at q, qd (N, d) (and the clock at ``time``); the solver's warm start is cleared."""
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        shape = (self.n_robots, self.dof)
        if q.shape != shape or qd.shape != shape:
            raise ValueError(f"set_state: q and qd must have shape {shape}, got {q.shape} and {qd.shape}")
        self.data.qpos[self.qpos_index] = q
        self.data.qvel[self.dof_index] = qd
        self.data.qacc_warmstart[:] = 0.0
        if time is not None:
            self.data.time = float(time)

    def step(self, tau: ArrayLike, nstep: int = 1) -> None:
        """Apply the joint torques tau (N, d), held constant, for ``nstep`` MuJoCo steps (one call)."""
        tau = np.asarray(tau, float)
        if tau.shape != (self.n_robots, self.dof):
            raise ValueError(f"step: tau must have shape {(self.n_robots, self.dof)}, got {tau.shape}")
        self.data.qfrc_applied[self.dof_index] = tau
        self._mj.mj_step(self.model, self.data, int(nstep))

    def acceleration(self, tau: ArrayLike) -> Arr:
        """q̈ (N, d) of the plant at its current state under the joint torques tau (N, d): MuJoCo's forward
        dynamics (passive terms and constraints included; the state does not move)."""
        self.data.qfrc_applied[self.dof_index] = np.asarray(tau, float)
        self._mj.mj_forward(self.model, self.data)
        return self.data.qacc[self.dof_index]

    @property
    def q(self) -> Arr:
        """Joint positions (N, d): a copy."""
        return self.data.qpos[self.qpos_index]

    @property
    def qd(self) -> Arr:
        """Joint velocities (N, d): a copy."""
        return self.data.qvel[self.dof_index]

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    # -------------------------------------------------------------------------------------------------- limits
    def effort_limits(self) -> Arr:
        """(d,) the joints' effort limits (N m or N): the URDF's ``<limit effort>`` (cftlab's parse), an MJCF
        joint's ``actuatorfrcrange`` (the smaller magnitude of its ends); inf where none."""
        if self.tree is not None:
            return self.tree.effort.copy()
        m, j = self.model, self._jid[0]
        lo, hi = m.jnt_actfrcrange[j, 0], m.jnt_actfrcrange[j, 1]
        return np.where(m.jnt_actfrclimited[j].astype(bool), np.minimum(-lo, hi), np.inf)

    def velocity_limits(self) -> Arr:
        """(d,) the URDF's ``<limit velocity>``; inf where none (MJCF has no velocity limit)."""
        return self.tree.velocity.copy() if self.tree is not None else np.full(self.dof, np.inf)

    def position_limits(self) -> tuple[Arr, Arr]:
        """(lower, upper), each (d,): the joints' ranges; -inf/inf where none."""
        m, j = self.model, self._jid[0]
        if self.tree is not None:
            return self.tree.lower.copy(), self.tree.upper.copy()
        lim = m.jnt_limited[j].astype(bool)
        return np.where(lim, m.jnt_range[j, 0], -np.inf), np.where(lim, m.jnt_range[j, 1], np.inf)

    # ------------------------------------------------------------------------------------ terms, for the tests
    def _at(self, i: int, q: ArrayLike, qd: ArrayLike | None) -> Any:
        s = self._scratch
        s.qpos[:] = self.model.qpos0
        s.qvel[:] = 0.0
        s.qpos[self.qpos_index[i]] = np.asarray(q, float)
        if qd is not None:
            s.qvel[self.dof_index[i]] = np.asarray(qd, float)
        self._mj.mj_forward(self.model, s)
        return s

    def mass_matrix(self, i: int, q: ArrayLike) -> Arr:
        """MuJoCo's M(q) of robot i (d, d), armature included (``mj_fullM``; MuJoCo 3 and 4)."""
        s = self._at(i, q, None)
        nv = self.model.nv
        M = np.zeros((nv, nv))
        if hasattr(s, "qM"):                       # MuJoCo 3: mj_fullM(m, dst, d.qM)
            self._mj.mj_fullM(self.model, M, s.qM)
        else:                                      # MuJoCo 4: mj_fullM(m, d, dst)
            self._mj.mj_fullM(self.model, s, M)
        v = self.dof_index[i]
        return M[np.ix_(v, v)]

    def bias(self, i: int, q: ArrayLike, qd: ArrayLike) -> Arr:
        """MuJoCo's bias forces ``qfrc_bias`` = C(q, qd) qd + g(q) of robot i (d,), passive terms excluded."""
        return self._at(i, q, qd).qfrc_bias[self.dof_index[i]].copy()

    def passive(self, i: int, q: ArrayLike, qd: ArrayLike) -> Arr:
        """MuJoCo's passive forces ``qfrc_passive`` of robot i (d,): the damping, -b qd."""
        return self._at(i, q, qd).qfrc_passive[self.dof_index[i]].copy()

    def __repr__(self) -> str:
        return (f"MujocoNetwork({Path(self.source).name!r}, d={self.dof}, n_robots={self.n_robots}, "
                f"{self.integrator} at {self.timestep:g} s)")


def _attach(net: Any, arm: Any, frame: Any, prefix: str) -> None:
    """Attach a copy of ``arm``'s bodies to ``frame`` of ``net`` with ``prefix`` (MuJoCo >= 3.3: MjSpec.attach;
    3.2: MjsFrame.attach_body of the arm's root body)."""
    if hasattr(net, "attach"):
        net.attach(arm.copy(), prefix=prefix, frame=frame)
        return
    body = arm.worldbody.first_body()
    while body is not None:
        frame.attach_body(body, prefix, "")
        body = arm.worldbody.next_body(body)


# ------------------------------------------------------------------------------------------------ as a scenario's plant
class MujocoConfig(Config):
    """``[robots.true.mujoco]``: the MuJoCo plant of ``robots.true.model = "mujoco"`` (docs/howto/mujoco.md).

    ``mjcf``: an MJCF file of the arm instead of the table's URDF; ``timestep`` (s) and ``integrator`` (MuJoCo's
    ``implicitfast``, ``RK4``, ``Euler``, ``implicit``); ``damping`` (N m s/rad), ``armature`` (kg m^2) and
    ``frictionloss`` (N m): one value or one per joint (default: the file's); ``contacts``: each arm's
    self-collision; ``joint_limits``: the joint ranges as MuJoCo limit constraints."""

    mjcf: str | None = None
    timestep: Annotated[float, Field(gt=0, allow_inf_nan=False)] = 1e-3
    integrator: Literal["implicitfast", "RK4", "Euler", "implicit"] = "implicitfast"
    damping: NonNeg | list[NonNeg] | None = None
    armature: NonNeg | list[NonNeg] | None = None
    frictionloss: NonNeg | list[NonNeg] | None = None
    contacts: bool = True
    joint_limits: bool = True


class MujocoPlant:
    """The external true plant of a scenario (:attr:`cftlab.engine.assemble.System.external`): makes one
    :class:`MujocoNetwork` per sample from the ``robots.true`` table and says how many MuJoCo steps one step of
    the engine is."""

    kind = "mujoco"

    def __init__(self, true: Any, n_robots: int, gravity: ArrayLike) -> None:
        self.true, self.n, self.gravity = true, int(n_robots), np.asarray(gravity, float)
        self.cfg: MujocoConfig = true.mujoco if true.mujoco is not None else MujocoConfig()
        self.make()   # its rules now (a file MuJoCo cannot load is a one-line error before the run)

    def make(self) -> MujocoNetwork:
        """A network of N arms in its initial configuration."""
        t, c = self.true, self.cfg
        src = {"mjcf": c.mjcf} if c.mjcf is not None else {"urdf": t.urdf}
        return MujocoNetwork(**src, joints=t.joints, n_robots=self.n, locked=t.locked, gravity=self.gravity,
                             mass_scale=t.mass_scale if len(t.mass_scale) > 1 else t.mass_scale[0],
                             com_scale=t.com_scale if len(t.com_scale) > 1 else t.com_scale[0],
                             inertia_scale=t.inertia_scale if len(t.inertia_scale) > 1 else t.inertia_scale[0],
                             damping=c.damping, armature=c.armature, frictionloss=c.frictionloss,
                             timestep=c.timestep, integrator=c.integrator, contacts=c.contacts,
                             joint_limits=c.joint_limits)

    def steps_per(self, h: float) -> int:
        """MuJoCo steps per engine step h (a one-line error unless h is a whole multiple of the timestep)."""
        from ..model.sampling import whole_steps

        ts = self.cfg.timestep
        k = whole_steps(h, ts)
        if k is None:
            raise RuleError("robots.true.mujoco.timestep", f"= {ts:g}: expected a divisor of simulation.dt = {h:g} "
                            "(MuJoCo steps a whole number of times per step of the engine)")
        return k

    def describe(self) -> str:
        c = self.cfg
        return (f"MuJoCo {c.integrator} at {c.timestep * 1e3:g} ms"
                f"{', contacts' if c.contacts else ''}{', joint limits' if c.joint_limits else ''}")
