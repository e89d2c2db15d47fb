r"""Any serial or tree-structured manipulator from a URDF file, compiled (docs/model.md §5.3).

The URDF is parsed with :mod:`yourdfpy` (never by hand) into a kinematic tree of d moving bodies, one per
actuated joint, numbered so that every body's parent comes before it. Fixed joints, and the joints that are
not actuated (``locked``, e.g. Panda's fingers), are merged into their parent body at their locked value: their
links' inertias are added to the parent's. Body k carries, in its own frame (the frame of joint k after its
motion):

* the fixed transform from its parent body's frame, rotation :math:`E_k` and origin :math:`p_k`
  (``Xrot``, ``Xpos``), and the joint axis :math:`a_k` (unit vector, revolute/continuous or prismatic);
* its spatial inertia about its origin: mass :math:`m_k`, first moment :math:`h_k=m_kc_k` and rotational
  inertia :math:`\bar I_k=I_{c,k}+m_k(|c_k|^2\mathbf 1-c_kc_k^{\mathsf T})`.

Joint motion: revolute :math:`{}^{\lambda}R_k=E_k\,\mathrm{Rot}(a_k,q_k)`, :math:`{}^{\lambda}p_k=p_k`;
prismatic :math:`{}^{\lambda}R_k=E_k`, :math:`{}^{\lambda}p_k=p_k+E_ka_kq_k`.

The dynamics are Featherstone's tree algorithms in 3-vector form (spatial motion :math:`(\omega,v_O)`, force
:math:`(n_O,f)` at the body origin):

* ``mass``: the composite-rigid-body algorithm (CRBA), eq. (U.1);
* ``bias``: the recursive Newton–Euler algorithm (RNEA) at :math:`\ddot q=0`, with gravity as a base acceleration
  :math:`a_0=-g`, i.e. :math:`C(q,\dot q)\dot q+g(q)`, eq. (U.2);
* ``gravity``: the same RNEA at :math:`\dot q=\ddot q=0`.

The true and nominal models differ by per-robot scale factors on every moving body's mass, centre of mass and
inertia about the centre of mass (``mass_scale``, ``com_scale``, ``inertia_scale``: the URDF counterpart of the
paper's Table 2), each 1 value or N values.

The rules of a URDF (checked here only, when the model is built; ``cftlab check`` reports them):

* every moving body has a positive mass (a link without ``<inertial>`` may be part of one, e.g. a tool frame);
* no link has a negative mass; every link's inertia about its centre of mass is positive semi-definite and
  its principal moments satisfy the triangle inequality :math:`I_a+I_b\ge I_c`;
* every actuated revolute or prismatic joint has limits with lower < upper (continuous joints have none; the
  RBF input normalisation ``controller.rbf.input_scale = "joint_limits"`` then needs their velocity limit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, field_validator, model_validator

from ...engine.part import Config, law
from ...errors import RuleError
from ...plants.mujoco import MujocoConfig
from .base import Robot

__all__ = ["UrdfArm", "UrdfConfig", "UrdfTree", "from_urdf", "parse_urdf", "resolve_path"]

Arr = NDArray[np.float64]
Scale = list[Annotated[float, Field(gt=0, allow_inf_nan=False)]]
ERD_PREFIX = "example-robot-data:"


def resolve_path(path: str | Path) -> Path:
    """The file a URDF reference names: a path, or ``example-robot-data:<robot>/urdf/<file>.urdf`` for the
    files of the ``example-robot-data`` package (the ``arms`` extra)."""
    s = str(path)
    if s.startswith(ERD_PREFIX):
        return _erd_root() / "robots" / s[len(ERD_PREFIX):]
    return Path(s).expanduser()


@lru_cache(maxsize=1)
def _erd_root() -> Path:
    import importlib.metadata as im

    try:
        return Path(str(im.distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data")))
    except im.PackageNotFoundError:
        raise RuleError("urdf", 'example-robot-data is not installed; install the arms extra: '
                        'pip install "cftlab[arms]"') from None


class UrdfConfig(Config):
    """``robots.true`` / ``robots.nominal`` of ``robots.model = "urdf"``.

    ``urdf``: a path (relative paths are relative to the working directory) or ``example-robot-data:<file>``;
    ``joints``: the actuated joints in order (default: every movable joint that does not mimic another);
    ``locked``: values (rad or m) of the other movable joints (default 0); ``gravity``: the gravity vector in
    the URDF's root frame (default :math:`(0,0,-g)` with ``robots.g``); the scale factors (1 or N values) make
    the nominal model of the paper's Table 2.
    """

    shared_keys: ClassVar[tuple[str, ...]] = ("urdf", "joints", "locked", "gravity", "model", "mujoco")   # not lists

    urdf: str
    joints: list[str] | None = None
    locked: dict[str, Annotated[float, Field(allow_inf_nan=False)]] = Field(default_factory=dict)
    gravity: Annotated[list[Annotated[float, Field(allow_inf_nan=False)]],
                       Field(min_length=3, max_length=3)] | None = None
    mass_scale: Scale = Field(default_factory=lambda: [1.0])
    com_scale: Scale = Field(default_factory=lambda: [1.0])
    inertia_scale: Scale = Field(default_factory=lambda: [1.0])
    # the true plant simulated by MuJoCo from the same file (robots.true only; None: cftlab's own equations)
    model: Literal["mujoco"] | None = None
    mujoco: MujocoConfig | None = None

    @field_validator("urdf")
    @classmethod
    def _exists(cls, v: str) -> str:
        p = resolve_path(v)
        if not p.is_file():
            raise RuleError("urdf", f"= {v!r}: no such file ({p})")
        return v

    @model_validator(mode="after")
    def _rules(self) -> UrdfConfig:
        self.tree()   # the URDF's rules (module docstring), checked in parse_urdf only
        return self

    def tree(self) -> UrdfTree:
        """The parsed kinematic tree (cached per file version, joints and locked values)."""
        p = resolve_path(self.urdf)
        return _tree(self.urdf, p.stat().st_mtime, tuple(self.joints) if self.joints is not None else None,
                     tuple(sorted(self.locked.items())))


@dataclass(frozen=True)
class UrdfTree:
    """The kinematic tree of the actuated joints (structure and inertias of the URDF as written)."""

    path: str
    joint_names: tuple[str, ...]
    body_links: tuple[str, ...]          # the child link of each actuated joint
    parent: NDArray[np.int64]            # (d,): parent body, -1 for the root
    jtype: NDArray[np.int64]             # (d,): 0 revolute/continuous, 1 prismatic
    axis: Arr                            # (d, 3), unit
    Xrot: Arr                            # (d, 3, 3): parent body frame <- joint frame at q = 0
    Xpos: Arr                            # (d, 3)
    mass: Arr                            # (d,)
    com: Arr                             # (d, 3): centre of mass in the body frame
    Icom: Arr                            # (d, 3, 3): inertia about the centre of mass, body axes
    lower: Arr                           # (d,): joint limits (-inf/inf when none)
    upper: Arr
    velocity: Arr                        # (d,): velocity limits (inf when none)
    effort: Arr
    link_frames: tuple[tuple[str, int, Arr], ...]   # (link, body, 4x4 link -> body) for drawing

    @property
    def dof(self) -> int:
        return len(self.joint_names)


def _rot(axis: Arr, angle: float) -> Arr:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def _motion(jtype: str, axis: Arr, value: float) -> Arr:
    T = np.eye(4)
    if jtype in ("revolute", "continuous"):
        T[:3, :3] = _rot(axis, value)
    elif jtype == "prismatic":
        T[:3, 3] = axis / np.linalg.norm(axis) * value
    return T


def _check_inertial(link: str, m: float, inertia: Arr) -> None:
    if not math.isfinite(m) or m < 0:
        raise RuleError("urdf", f"link {link!r} has mass {m}; expected a finite mass >= 0")
    J = inertia
    if not np.all(np.isfinite(J)):
        raise RuleError("urdf", f"link {link!r} has a non-finite inertia")
    if not np.allclose(J, J.T, rtol=0, atol=1e-12 * max(1.0, float(np.abs(J).max()))):
        raise RuleError("urdf", f"link {link!r} has a non-symmetric inertia")
    ev = np.linalg.eigvalsh(0.5 * (J + J.T))
    tol = 1e-9 * max(float(ev.max()), 1e-300)
    if ev[0] < -tol:
        raise RuleError("urdf", f"link {link!r} has an inertia with a negative principal moment "
                        f"({', '.join(f'{x:.4g}' for x in ev)}); expected positive semi-definite")
    if ev[0] + ev[1] < ev[2] - tol:
        raise RuleError("urdf", f"link {link!r} has principal moments {', '.join(f'{x:.4g}' for x in ev)} that "
                        "violate the triangle inequality I_a + I_b >= I_c (no rigid body has them)")


@lru_cache(maxsize=32)
def _load(path: str, mtime: float) -> Any:
    import yourdfpy

    try:
        return yourdfpy.URDF.load(str(resolve_path(path)), build_scene_graph=False, load_meshes=False,
                                  load_collision_meshes=False)
    except Exception as exc:  # lxml / yourdfpy raise many kinds
        raise RuleError("urdf", f"= {path!r}: not a readable URDF ({type(exc).__name__}: "
                        f"{str(exc).splitlines()[0] if str(exc) else ''})") from None


def parse_urdf(path: str | Path, joints: list[str] | tuple[str, ...] | None = None,
               locked: dict[str, float] | None = None) -> UrdfTree:
    """The kinematic tree of ``joints`` in the URDF ``path``; the other joints are fixed or locked.

    Raises
    ------
    RuleError
        (key ``urdf``, ``joints`` or ``locked``) naming the link or joint and the rule of the module docstring.
    """
    p = resolve_path(path)
    if not p.is_file():
        raise RuleError("urdf", f"= {str(path)!r}: no such file ({p})")
    u = _load(str(path), p.stat().st_mtime)
    robot = u.robot
    links = {lk.name: lk for lk in robot.links}
    by_parent: dict[str, list[Any]] = {}
    children: set[str] = set()
    for j in robot.joints:
        for role, ln in (("parent", j.parent), ("child", j.child)):
            if ln not in links:
                raise RuleError("urdf", f"joint {j.name!r} names the {role} link {ln!r}, which the file does not "
                                "define")
        if j.child in children:
            raise RuleError("urdf", f"link {j.child!r} is the child of two joints; a URDF is a tree")
        by_parent.setdefault(j.parent, []).append(j)
        children.add(j.child)
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise RuleError("urdf", f"= {str(path)!r}: expected one root link, found {roots}")
    movable = [j for j in robot.joints if j.type in ("revolute", "continuous", "prismatic")]
    known = {j.name: j for j in movable}
    if joints is None:
        sel = [j.name for j in movable if j.mimic is None]
    else:
        sel = list(joints)
        for n in sel:
            if n not in known:
                raise RuleError("joints", f"= {n!r}: not a movable joint of {str(path)!r} "
                                f"(movable: {', '.join(known)})")
        if len(set(sel)) != len(sel):
            raise RuleError("joints", f"= {sel}: a joint is named twice")
    if not sel:
        raise RuleError("joints", f"{str(path)!r} has no movable joint to actuate")
    locked = dict(locked or {})
    for n in locked:
        if n not in known:
            raise RuleError("locked", f"{n!r}: not a movable joint of {str(path)!r}")
        if n in sel:
            raise RuleError("locked", f"{n!r} is also in joints; a joint is either actuated or locked")
        if known[n].mimic is not None:
            raise RuleError("locked", f"{n!r} mimics {known[n].mimic.joint!r}; lock {known[n].mimic.joint!r} instead")
    for n in sel:
        j = known[n]
        if j.mimic is not None:
            raise RuleError("joints", f"= {n!r} mimics {j.mimic.joint!r}; lock it instead (it has no actuator)")
        if j.type != "continuous":
            lim = j.limit
            if lim is None or lim.lower is None or lim.upper is None or not lim.lower < lim.upper:
                raise RuleError("urdf", f"joint {n!r} ({j.type}) has no limits lower < upper; a {j.type} joint "
                                "needs <limit lower=... upper=...>")

    index = {n: k for k, n in enumerate(sel)}
    d = len(sel)
    body_of: dict[str, int] = {roots[0]: -1}
    T_of: dict[str, Arr] = {roots[0]: np.eye(4)}
    parent, jtype = np.full(d, -1, np.int64), np.zeros(d, np.int64)
    axis, Xrot, Xpos = np.zeros((d, 3)), np.zeros((d, 3, 3)), np.zeros((d, 3))
    lower, upper = np.full(d, -np.inf), np.full(d, np.inf)
    vel, eff = np.full(d, np.inf), np.full(d, np.inf)
    mass, h, Ibar = np.zeros(d), np.zeros((d, 3)), np.zeros((d, 3, 3))
    frames: list[tuple[str, int, Arr]] = []
    stack = [roots[0]]
    seen_bodies: list[int] = []
    while stack:
        name = stack.pop()
        b, T = body_of[name], T_of[name]
        frames.append((name, b, T))
        lk = links[name]
        if lk.inertial is not None and lk.inertial.mass is not None:
            m = float(lk.inertial.mass)
            To = lk.inertial.origin if lk.inertial.origin is not None else np.eye(4)
            Ic = np.asarray(lk.inertial.inertia if lk.inertial.inertia is not None else np.zeros((3, 3)), float)
            _check_inertial(name, m, Ic)
            if b >= 0:
                Tc = T @ To
                c, R = Tc[:3, 3], Tc[:3, :3]
                mass[b] += m
                h[b] += m * c
                Ibar[b] += R @ Ic @ R.T + m * (c @ c * np.eye(3) - np.outer(c, c))
        for j in sorted(by_parent.get(name, []), key=lambda j: j.name, reverse=True):
            To = j.origin if j.origin is not None else np.eye(4)
            ax = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), float)
            if j.name in index:
                k = index[j.name]
                if np.linalg.norm(ax) == 0:
                    raise RuleError("urdf", f"joint {j.name!r} has a zero axis")
                Tj = T @ To
                parent[k], Xrot[k], Xpos[k] = b, Tj[:3, :3], Tj[:3, 3]
                axis[k] = ax / np.linalg.norm(ax)
                jtype[k] = 1 if j.type == "prismatic" else 0
                if j.limit is not None:
                    if j.type != "continuous":
                        lower[k], upper[k] = float(j.limit.lower), float(j.limit.upper)
                    if j.limit.velocity:
                        vel[k] = float(j.limit.velocity)
                    if j.limit.effort:
                        eff[k] = float(j.limit.effort)
                body_of[j.child], T_of[j.child] = k, np.eye(4)
                seen_bodies.append(k)
            else:
                val = float(locked.get(j.name, 0.0))
                if j.mimic is not None:
                    ref = j.mimic.joint
                    if ref in sel:   # welding it at the master's locked value (0) would be silently wrong
                        raise RuleError("joints", f"= {sel}: joint {j.name!r} mimics the actuated joint {ref!r}, "
                                        "and a mimic of an actuated joint is not modelled; lock "
                                        f"{ref!r} (locked = {{{ref!r} = value}}) or leave it out of the arm")
                    val = float(j.mimic.multiplier or 1.0) * float(locked.get(ref, 0.0)) + float(j.mimic.offset or 0.0)
                body_of[j.child], T_of[j.child] = b, T @ To @ _motion(j.type, ax, val)
            stack.append(j.child)
    # number the bodies in the order of `joints` but require parents first (a tree order)
    for k in range(d):
        if parent[k] >= k:
            raise RuleError("joints", f"= {sel}: joint {sel[k]!r} is listed before the joint "
                            f"{sel[parent[k]]!r} that carries it; list parents first")
    unreached = [n for n in sel if known[n].child not in body_of]
    if unreached:
        raise RuleError("joints", f"joint {unreached[0]!r} is not connected to the root link {roots[0]!r}")
    for k in range(d):
        if mass[k] <= 0:
            raise RuleError("urdf", f"the body moved by joint {sel[k]!r} (link {known[sel[k]].child!r} and the links "
                            "fixed to it) has zero mass, so M(q) is singular; give it an <inertial> with mass > 0")
    com = h / mass[:, None]
    Icom = Ibar - mass[:, None, None] * (np.einsum("ki,ki->k", com, com)[:, None, None] * np.eye(3)
                                         - np.einsum("ki,kj->kij", com, com))
    return UrdfTree(str(path), tuple(sel), tuple(known[n].child for n in sel), parent, jtype, axis, Xrot, Xpos,
                    mass, com, Icom, lower, upper, vel, eff, tuple(frames))


@lru_cache(maxsize=64)
def _tree(path: str, mtime: float, joints: tuple[str, ...] | None, locked: tuple[tuple[str, float], ...]) -> UrdfTree:
    return parse_urdf(path, list(joints) if joints is not None else None, dict(locked))


class UrdfParams(NamedTuple):
    parent: NDArray[np.int64]   # (d,)
    jtype: NDArray[np.int64]    # (d,): 0 revolute, 1 prismatic
    axis: Arr                   # (d, 3)
    Xrot: Arr                   # (d, 3, 3)
    Xpos: Arr                   # (d, 3)
    mass: Arr                   # (N, d)
    h: Arr                      # (N, d, 3): first moments m c
    Ib: Arr                     # (N, d, 3, 3): rotational inertia about the body origin
    gvec: Arr                   # (3,): gravity in the root frame
    anc: NDArray[np.bool_]      # (d, d): anc[j, k] = body j is on the path from body k to the root


@law
def kinematics(P, q, K):
    r"""Joint transforms: ``K[k, :3]`` = :math:`{}^{\lambda}R_k`, ``K[k, 3]`` = :math:`{}^{\lambda}p_k`."""
    d = q.shape[0]
    for k in range(d):
        ax, ay, az = P.axis[k, 0], P.axis[k, 1], P.axis[k, 2]
        if P.jtype[k] == 0:
            c = math.cos(q[k])
            s = math.sin(q[k])
            v = 1.0 - c
            r00 = c + v * ax * ax
            r01 = v * ax * ay - s * az
            r02 = v * ax * az + s * ay
            r10 = v * ax * ay + s * az
            r11 = c + v * ay * ay
            r12 = v * ay * az - s * ax
            r20 = v * ax * az - s * ay
            r21 = v * ay * az + s * ax
            r22 = c + v * az * az
            for r in range(3):
                e0, e1, e2 = P.Xrot[k, r, 0], P.Xrot[k, r, 1], P.Xrot[k, r, 2]
                K[k, r, 0] = e0 * r00 + e1 * r10 + e2 * r20
                K[k, r, 1] = e0 * r01 + e1 * r11 + e2 * r21
                K[k, r, 2] = e0 * r02 + e1 * r12 + e2 * r22
                K[k, 3, r] = P.Xpos[k, r]
        else:
            for r in range(3):
                for c_ in range(3):
                    K[k, r, c_] = P.Xrot[k, r, c_]
                K[k, 3, r] = P.Xpos[k, r] + (P.Xrot[k, r, 0] * ax + P.Xrot[k, r, 1] * ay + P.Xrot[k, r, 2] * az) * q[k]


@law
def inertia_times(P, i, k, m, hx, hy, hz, wx, wy, wz, vx, vy, vz):
    r"""The spatial inertia of body k of robot i times the motion (ω, v): :math:`(\bar I\omega+h\times v,\;
    m v-h\times\omega)`, as six numbers (n then f)."""
    return (P.Ib[i, k, 0, 0] * wx + P.Ib[i, k, 0, 1] * wy + P.Ib[i, k, 0, 2] * wz + (hy * vz - hz * vy),
            P.Ib[i, k, 1, 0] * wx + P.Ib[i, k, 1, 1] * wy + P.Ib[i, k, 1, 2] * wz + (hz * vx - hx * vz),
            P.Ib[i, k, 2, 0] * wx + P.Ib[i, k, 2, 1] * wy + P.Ib[i, k, 2, 2] * wz + (hx * vy - hy * vx),
            m * vx - (hy * wz - hz * wy), m * vy - (hz * wx - hx * wz), m * vz - (hx * wy - hy * wx))


@law
def rnea(P, i, q, qd, out):
    r"""RNEA at :math:`\ddot q=0` (eq. (U.2)): ``out`` = :math:`C(q,\dot q)\dot q+g(q)` of robot i.

    Forward: :math:`\omega_k=E^{\mathsf T}\omega_\lambda+a\dot q_k` (revolute), :math:`v_k=E^{\mathsf T}(v_\lambda-
    p\times\omega_\lambda)(+a\dot q_k)`, accelerations likewise plus :math:`v_k\times_m S_k\dot q_k`, the base
    accelerating at :math:`-g`; :math:`f_k=I_ka_k+v_k\times_f I_kv_k`. Backward: :math:`\tau_k=S_k^{\mathsf T}f_k`,
    :math:`f_\lambda\mathrel{+}=X_k^{\mathsf T}f_k`.
    """
    d = q.shape[0]
    K = np.empty((d, 4, 3))
    kinematics(P, q, K)
    W = np.empty((d, 6, 3))   # omega, v, alpha, a, n, f (body frames)
    for k in range(d):
        lam = P.parent[k]
        px, py, pz = K[k, 3, 0], K[k, 3, 1], K[k, 3, 2]
        if lam < 0:
            w0 = w1 = w2 = 0.0
            v0 = v1 = v2 = 0.0
            al0 = al1 = al2 = 0.0
            a0, a1, a2 = -P.gvec[0], -P.gvec[1], -P.gvec[2]
        else:
            w0, w1, w2 = W[lam, 0, 0], W[lam, 0, 1], W[lam, 0, 2]
            v0 = W[lam, 1, 0] - (py * w2 - pz * w1)
            v1 = W[lam, 1, 1] - (pz * w0 - px * w2)
            v2 = W[lam, 1, 2] - (px * w1 - py * w0)
            al0, al1, al2 = W[lam, 2, 0], W[lam, 2, 1], W[lam, 2, 2]
            a0 = W[lam, 3, 0] - (py * al2 - pz * al1)
            a1 = W[lam, 3, 1] - (pz * al0 - px * al2)
            a2 = W[lam, 3, 2] - (px * al1 - py * al0)
        # rotate into body k: x_k = R^T x
        for c in range(3):
            W[k, 0, c] = K[k, 0, c] * w0 + K[k, 1, c] * w1 + K[k, 2, c] * w2
            W[k, 1, c] = K[k, 0, c] * v0 + K[k, 1, c] * v1 + K[k, 2, c] * v2
            W[k, 2, c] = K[k, 0, c] * al0 + K[k, 1, c] * al1 + K[k, 2, c] * al2
            W[k, 3, c] = K[k, 0, c] * a0 + K[k, 1, c] * a1 + K[k, 2, c] * a2
        sx, sy, sz = P.axis[k, 0] * qd[k], P.axis[k, 1] * qd[k], P.axis[k, 2] * qd[k]
        if P.jtype[k] == 0:
            W[k, 0, 0] += sx
            W[k, 0, 1] += sy
            W[k, 0, 2] += sz
            wx, wy, wz = W[k, 0, 0], W[k, 0, 1], W[k, 0, 2]
            vx, vy, vz = W[k, 1, 0], W[k, 1, 1], W[k, 1, 2]
            W[k, 2, 0] += wy * sz - wz * sy
            W[k, 2, 1] += wz * sx - wx * sz
            W[k, 2, 2] += wx * sy - wy * sx
            W[k, 3, 0] += vy * sz - vz * sy
            W[k, 3, 1] += vz * sx - vx * sz
            W[k, 3, 2] += vx * sy - vy * sx
        else:
            W[k, 1, 0] += sx
            W[k, 1, 1] += sy
            W[k, 1, 2] += sz
            wx, wy, wz = W[k, 0, 0], W[k, 0, 1], W[k, 0, 2]
            W[k, 3, 0] += wy * sz - wz * sy
            W[k, 3, 1] += wz * sx - wx * sz
            W[k, 3, 2] += wx * sy - wy * sx
        m = P.mass[i, k]
        hx, hy, hz = P.h[i, k, 0], P.h[i, k, 1], P.h[i, k, 2]
        wx, wy, wz = W[k, 0, 0], W[k, 0, 1], W[k, 0, 2]
        vx, vy, vz = W[k, 1, 0], W[k, 1, 1], W[k, 1, 2]
        bx, by, bz = W[k, 2, 0], W[k, 2, 1], W[k, 2, 2]
        ax_, ay_, az_ = W[k, 3, 0], W[k, 3, 1], W[k, 3, 2]
        # I v and I a (spatial inertia times a motion vector, :func:`inertia_times`)
        nvx, nvy, nvz, fvx, fvy, fvz = inertia_times(P, i, k, m, hx, hy, hz, wx, wy, wz, vx, vy, vz)
        nax, nay, naz, fax, fay, faz = inertia_times(P, i, k, m, hx, hy, hz, bx, by, bz, ax_, ay_, az_)
        # f = I a + v x* (I v) with v x* (n, f) = (w x n + v x f, w x f)
        W[k, 4, 0] = nax + (wy * nvz - wz * nvy) + (vy * fvz - vz * fvy)
        W[k, 4, 1] = nay + (wz * nvx - wx * nvz) + (vz * fvx - vx * fvz)
        W[k, 4, 2] = naz + (wx * nvy - wy * nvx) + (vx * fvy - vy * fvx)
        W[k, 5, 0] = fax + (wy * fvz - wz * fvy)
        W[k, 5, 1] = fay + (wz * fvx - wx * fvz)
        W[k, 5, 2] = faz + (wx * fvy - wy * fvx)
    for k in range(d - 1, -1, -1):
        row = 4 if P.jtype[k] == 0 else 5
        out[k] = P.axis[k, 0] * W[k, row, 0] + P.axis[k, 1] * W[k, row, 1] + P.axis[k, 2] * W[k, row, 2]
        lam = P.parent[k]
        if lam >= 0:
            px, py, pz = K[k, 3, 0], K[k, 3, 1], K[k, 3, 2]
            f0 = K[k, 0, 0] * W[k, 5, 0] + K[k, 0, 1] * W[k, 5, 1] + K[k, 0, 2] * W[k, 5, 2]
            f1 = K[k, 1, 0] * W[k, 5, 0] + K[k, 1, 1] * W[k, 5, 1] + K[k, 1, 2] * W[k, 5, 2]
            f2 = K[k, 2, 0] * W[k, 5, 0] + K[k, 2, 1] * W[k, 5, 1] + K[k, 2, 2] * W[k, 5, 2]
            n0 = K[k, 0, 0] * W[k, 4, 0] + K[k, 0, 1] * W[k, 4, 1] + K[k, 0, 2] * W[k, 4, 2]
            n1 = K[k, 1, 0] * W[k, 4, 0] + K[k, 1, 1] * W[k, 4, 1] + K[k, 1, 2] * W[k, 4, 2]
            n2 = K[k, 2, 0] * W[k, 4, 0] + K[k, 2, 1] * W[k, 4, 1] + K[k, 2, 2] * W[k, 4, 2]
            W[lam, 4, 0] += n0 + (py * f2 - pz * f1)
            W[lam, 4, 1] += n1 + (pz * f0 - px * f2)
            W[lam, 4, 2] += n2 + (px * f1 - py * f0)
            W[lam, 5, 0] += f0
            W[lam, 5, 1] += f1
            W[lam, 5, 2] += f2


@law(inline=False)
def mass(P, i, q, M):
    r"""CRBA (eq. (U.1)): composite inertias :math:`I^c_\lambda\mathrel{+}=X_k^{\mathsf T}I^c_kX_k` from the leaves,
    :math:`M_{kk}=S_k^{\mathsf T}I^c_kS_k`, and :math:`M_{jk}=S_j^{\mathsf T}X^{\mathsf T}\cdots I^c_kS_k` up the
    path to the root."""
    d = q.shape[0]
    K = np.empty((d, 4, 3))
    kinematics(P, q, K)
    C = np.empty((d, 13))   # composite: m, h (3), Ibar (9) in the body frame
    for k in range(d):
        C[k, 0] = P.mass[i, k]
        for r in range(3):
            C[k, 1 + r] = P.h[i, k, r]
            for c in range(3):
                C[k, 4 + 3 * r + c] = P.Ib[i, k, r, c]
    for k in range(d - 1, -1, -1):
        lam = P.parent[k]
        if lam < 0:
            continue
        m = C[k, 0]
        px, py, pz = K[k, 3, 0], K[k, 3, 1], K[k, 3, 2]
        hr = (K[k, 0, 0] * C[k, 1] + K[k, 0, 1] * C[k, 2] + K[k, 0, 2] * C[k, 3],
              K[k, 1, 0] * C[k, 1] + K[k, 1, 1] * C[k, 2] + K[k, 1, 2] * C[k, 3],
              K[k, 2, 0] * C[k, 1] + K[k, 2, 1] * C[k, 2] + K[k, 2, 2] * C[k, 3])
        # R Ibar R^T
        for r in range(3):
            t0 = K[k, r, 0] * C[k, 4] + K[k, r, 1] * C[k, 7] + K[k, r, 2] * C[k, 10]
            t1 = K[k, r, 0] * C[k, 5] + K[k, r, 1] * C[k, 8] + K[k, r, 2] * C[k, 11]
            t2 = K[k, r, 0] * C[k, 6] + K[k, r, 1] * C[k, 9] + K[k, r, 2] * C[k, 12]
            for c in range(3):
                C[lam, 4 + 3 * r + c] += t0 * K[k, c, 0] + t1 * K[k, c, 1] + t2 * K[k, c, 2]
        p = (px, py, pz)
        diag = m * (px * px + py * py + pz * pz) + 2.0 * (px * hr[0] + py * hr[1] + pz * hr[2])
        for r in range(3):
            for c in range(3):
                v = -(p[r] * hr[c] + hr[r] * p[c] + m * p[r] * p[c])
                if r == c:
                    v += diag
                C[lam, 4 + 3 * r + c] += v
            C[lam, 1 + r] += hr[r] + m * p[r]
        C[lam, 0] += m
    for k in range(d):
        ax, ay, az = P.axis[k, 0], P.axis[k, 1], P.axis[k, 2]
        hx, hy, hz = C[k, 1], C[k, 2], C[k, 3]
        if P.jtype[k] == 0:   # F = I^c (a, 0) = (Ibar a, a x h)
            n0 = C[k, 4] * ax + C[k, 5] * ay + C[k, 6] * az
            n1 = C[k, 7] * ax + C[k, 8] * ay + C[k, 9] * az
            n2 = C[k, 10] * ax + C[k, 11] * ay + C[k, 12] * az
            f0 = ay * hz - az * hy
            f1 = az * hx - ax * hz
            f2 = ax * hy - ay * hx
            M[k, k] = ax * n0 + ay * n1 + az * n2
        else:                 # F = I^c (0, a) = (h x a, m a)
            n0 = hy * az - hz * ay
            n1 = hz * ax - hx * az
            n2 = hx * ay - hy * ax
            f0, f1, f2 = C[k, 0] * ax, C[k, 0] * ay, C[k, 0] * az
            M[k, k] = ax * f0 + ay * f1 + az * f2
        j = k
        while P.parent[j] >= 0:
            px, py, pz = K[j, 3, 0], K[j, 3, 1], K[j, 3, 2]
            g0 = K[j, 0, 0] * f0 + K[j, 0, 1] * f1 + K[j, 0, 2] * f2
            g1 = K[j, 1, 0] * f0 + K[j, 1, 1] * f1 + K[j, 1, 2] * f2
            g2 = K[j, 2, 0] * f0 + K[j, 2, 1] * f1 + K[j, 2, 2] * f2
            m0 = K[j, 0, 0] * n0 + K[j, 0, 1] * n1 + K[j, 0, 2] * n2 + (py * g2 - pz * g1)
            m1 = K[j, 1, 0] * n0 + K[j, 1, 1] * n1 + K[j, 1, 2] * n2 + (pz * g0 - px * g2)
            m2 = K[j, 2, 0] * n0 + K[j, 2, 1] * n1 + K[j, 2, 2] * n2 + (px * g1 - py * g0)
            n0, n1, n2, f0, f1, f2 = m0, m1, m2, g0, g1, g2
            j = P.parent[j]
            if P.jtype[j] == 0:
                v = P.axis[j, 0] * n0 + P.axis[j, 1] * n1 + P.axis[j, 2] * n2
            else:
                v = P.axis[j, 0] * f0 + P.axis[j, 1] * f1 + P.axis[j, 2] * f2
            M[j, k] = v
            M[k, j] = v
    # entries of joints on different branches are zero
    for k in range(d):
        for j in range(k):
            if not P.anc[j, k]:
                M[j, k] = 0.0
                M[k, j] = 0.0


@law(inline=False)
def bias(P, i, q, qd, out):
    r"""Bias forces :math:`C(q,\dot q)\dot q+g(q)` of robot i (RNEA, eq. (U.2))."""
    rnea(P, i, q, qd, out)


@law(inline=False)
def gravity(P, i, q, G):
    """Gravity vector :math:`g(q)` of robot i (RNEA at rest)."""
    rnea(P, i, q, np.zeros(q.shape[0]), G)


def _per_robot(name: str, v: list[float], n: int) -> Arr:
    a = np.asarray(v, float)
    if a.size not in (1, n):
        raise RuleError(name, f"{a.size} values given; expected 1 or N = {n}")
    return np.broadcast_to(a, (n,)).copy()


class UrdfArm(Robot):
    r"""N copies of a URDF arm, with per-robot scale factors on the moving bodies' inertial parameters.

    Parameters
    ----------
    tree : UrdfTree
        From :func:`parse_urdf`.
    n_robots : int
        N.
    gravity : array_like, shape (3,)
        Gravity vector in the URDF's root frame (m/s^2).
    mass_scale, com_scale, inertia_scale : float or array_like, shape (N,)
        :math:`m'=s_mm`, :math:`c'=s_cc`, :math:`I_c'=s_II_c` for every moving body of robot i.
    """

    kind = "urdf"
    Config = UrdfConfig
    laws: ClassVar[dict[str, Any]] = {"mass": mass, "bias": bias, "gravity": gravity}

    def __init__(self, tree: UrdfTree, n_robots: int = 1, gravity: ArrayLike = (0.0, 0.0, -9.81),
                 mass_scale: ArrayLike = 1.0, com_scale: ArrayLike = 1.0, inertia_scale: ArrayLike = 1.0) -> None:
        n = int(n_robots)
        self.tree, self.n_robots, self.dof = tree, n, tree.dof
        g = np.asarray(gravity, float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise RuleError("gravity", f"= {g.tolist()}: expected 3 finite values")
        sm, sc, si = (_per_robot(k, np.atleast_1d(v).tolist(), n) for k, v in
                      (("mass_scale", mass_scale), ("com_scale", com_scale), ("inertia_scale", inertia_scale)))
        for k, v in (("mass_scale", sm), ("com_scale", sc), ("inertia_scale", si)):
            if np.any(~np.isfinite(v) | (v <= 0)):
                raise RuleError(k, f"= {v.tolist()}: expected finite values > 0")
        m = sm[:, None] * tree.mass[None, :]
        c = sc[:, None, None] * tree.com[None]
        Ic = si[:, None, None, None] * tree.Icom[None]
        cc = np.einsum("nki,nki->nk", c, c)[..., None, None] * np.eye(3) - np.einsum("nki,nkj->nkij", c, c)
        self.gvec = g
        self.masses = np.ascontiguousarray(m)
        self.h = np.ascontiguousarray(m[..., None] * c)
        self.Ib = np.ascontiguousarray(Ic + m[..., None, None] * cc)

    @classmethod
    def dof_of(cls, cfg: UrdfConfig) -> int:
        return cfg.tree().dof

    @classmethod
    def from_config(cls, cfg: UrdfConfig, n_robots: int, g: float) -> UrdfArm:
        tree = cfg.tree()
        grav = cfg.gravity if cfg.gravity is not None else (0.0, 0.0, -float(g))
        return cls(tree, n_robots, grav, _per_robot("mass_scale", cfg.mass_scale, n_robots),
                   _per_robot("com_scale", cfg.com_scale, n_robots),
                   _per_robot("inertia_scale", cfg.inertia_scale, n_robots))

    def params(self) -> UrdfParams:
        t = self.tree
        anc = np.zeros((t.dof, t.dof), dtype=np.bool_)
        for k in range(t.dof):
            j = k
            while j >= 0:
                anc[j, k] = True
                j = t.parent[j]
        return UrdfParams(t.parent, t.jtype, t.axis, t.Xrot, t.Xpos, self.masses, self.h, self.Ib, self.gvec, anc)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.tree.joint_names

    def joint_limits(self) -> tuple[Arr, Arr, Arr]:
        """(lower, upper, velocity) per joint; -inf/inf where the URDF gives none."""
        return self.tree.lower, self.tree.upper, self.tree.velocity

    def forward_kinematics(self, q: ArrayLike) -> Arr:
        """World (root-frame) poses of every body, shape ``(..., d, 4, 4)`` (numpy, for drawing)."""
        t = self.tree
        q = np.asarray(q, float)
        lead = q.shape[:-1]
        Q = q.reshape(-1, t.dof)
        out = np.empty((Q.shape[0], t.dof, 4, 4))
        for r in range(Q.shape[0]):
            for k in range(t.dof):
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = t.Xrot[k], t.Xpos[k]
                T = T @ _motion("prismatic" if t.jtype[k] else "revolute", t.axis[k], Q[r, k])
                out[r, k] = T if t.parent[k] < 0 else out[r, t.parent[k]] @ T
        return out.reshape(*lead, t.dof, 4, 4)

    def subset(self, index: Any) -> UrdfArm:
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.masses = np.ascontiguousarray(np.atleast_1d(self.masses[index]).reshape(-1, self.dof))
        new.h = np.ascontiguousarray(self.h[index].reshape(-1, self.dof, 3))
        new.Ib = np.ascontiguousarray(self.Ib[index].reshape(-1, self.dof, 3, 3))
        new.n_robots = new.masses.shape[0]
        return new

    def __repr__(self) -> str:
        return f"UrdfArm({Path(self.tree.path).name!r}, d={self.dof}, n_robots={self.n_robots})"


def from_urdf(path: str | Path, joints: list[str] | None = None, gravity: ArrayLike = (0.0, 0.0, -9.81), *,
              locked: dict[str, float] | None = None, n_robots: int = 1, mass_scale: ArrayLike = 1.0,
              com_scale: ArrayLike = 1.0, inertia_scale: ArrayLike = 1.0) -> UrdfArm:
    """An n-DOF robot model (N copies) from a URDF file; see :class:`UrdfArm` and :func:`parse_urdf`.

    Examples
    --------
    >>> import cftlab as cft
    >>> panda = cft.robots.from_urdf("example-robot-data:panda_description/urdf/panda.urdf",
    ...                              joints=[f"panda_joint{k}" for k in range(1, 8)])
    >>> panda.dof
    7
    """
    tree = parse_urdf(path, joints, locked)
    return UrdfArm(tree, n_robots, gravity, mass_scale, com_scale, inertia_scale)


def register(registry: Any) -> None:
    registry.register_robot(UrdfArm)
