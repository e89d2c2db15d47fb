r"""Random, physically valid URDF robots (serial chains or trees), used as test inputs.

Written with :mod:`xml.etree.ElementTree` and numpy only (it never imports cftlab). Every number is written
with ``repr`` (shortest round-trip form), so a parser reads back exactly the values drawn here.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

__all__ = ["random_inertia", "random_rotation", "random_urdf"]

_AXES = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [-1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])


def _f(x: float) -> str:
    return repr(float(x))


def _vec(v: np.ndarray) -> str:
    return " ".join(_f(x) for x in v)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A random rotation matrix (uniform on SO(3), by QR of a Gaussian matrix).

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness.

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        Orthogonal with determinant +1.
    """
    Q, R = np.linalg.qr(rng.standard_normal((3, 3)))
    Q = Q * np.sign(np.diag(R))
    if np.linalg.det(Q) < 0:
        Q[:, 0] = -Q[:, 0]
    return Q


def random_inertia(rng: np.random.Generator, mass: float) -> np.ndarray:
    r"""A random, full (off-diagonal) inertia tensor about the centre of mass of a rigid body.

    The principal moments are built from second moments of the mass distribution
    :math:`\sigma_x,\sigma_y,\sigma_z>0` as :math:`(\sigma_y+\sigma_z,\ \sigma_x+\sigma_z,\ \sigma_x+\sigma_y)`,
    so they are positive and satisfy the triangle inequality :math:`I_a+I_b\ge I_c` strictly; they are then
    turned by a random rotation :math:`R`: :math:`I=R\,\mathrm{diag}(I_1,I_2,I_3)\,R^{\mathsf T}`.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness.
    mass : float
        Mass of the body (kg); the second moments scale with it.

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        Symmetric positive definite inertia (kg m^2).
    """
    s = mass * rng.uniform(2e-4, 1.5e-2, 3)
    principal = np.array([s[1] + s[2], s[0] + s[2], s[0] + s[1]])
    R = random_rotation(rng)
    inertia = R @ np.diag(principal) @ R.T
    return 0.5 * (inertia + inertia.T)


def _origin(parent: ET.Element, rng: np.random.Generator, scale: float = 0.25) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(rng.uniform(-scale, scale, 3)),
                  rpy=_vec(rng.uniform(-math.pi, math.pi, 3)))


def _link(robot: ET.Element, rng: np.random.Generator, name: str, inertial: bool = True) -> None:
    link = ET.SubElement(robot, "link", name=name)
    if not inertial:
        return
    m = float(rng.uniform(0.3, 3.0))
    J = random_inertia(rng, m)
    el = ET.SubElement(link, "inertial")
    _origin(el, rng, 0.15)   # centre of mass and principal-ish axes (the tensor below is full anyway)
    ET.SubElement(el, "mass", value=_f(m))
    ET.SubElement(el, "inertia", ixx=_f(J[0, 0]), ixy=_f(J[0, 1]), ixz=_f(J[0, 2]),
                  iyy=_f(J[1, 1]), iyz=_f(J[1, 2]), izz=_f(J[2, 2]))


def _fixed(robot: ET.Element, rng: np.random.Generator, name: str, parent: str, child: str) -> None:
    j = ET.SubElement(robot, "joint", name=name, type="fixed")
    _origin(j, rng)
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)


def random_urdf(rng: np.random.Generator, n_joints: int, *, branch: bool = False, prismatic: bool = True,
                fixed: bool = True) -> str:
    r"""URDF text of a random robot with ``n_joints`` actuated joints.

    The actuated joints are named ``j0``, ..., ``j{n_joints-1}`` and written in this (parents-first) order;
    joint ``jk`` moves link ``link{k}``. The robot has:

    * random masses (0.3–3 kg), random centres of mass and full inertia tensors about them, each built from
      random principal moments that satisfy the triangle inequality and a random rotation (see
      :func:`random_inertia`), given in an ``<inertial>`` frame with random ``xyz`` and ``rpy``;
    * joint origins with random ``xyz`` **and** random ``rpy`` (rotated joint frames);
    * joint axes that are random unit vectors for most joints and signed coordinate axes for some (at least one
      of each kind when ``n_joints >= 2``);
    * a mix of ``revolute`` and ``continuous`` joints and, if ``prismatic``, ``prismatic`` joints (every kind
      at least once when ``n_joints`` is large enough); revolute and prismatic joints have
      ``<limit lower upper effort velocity>``, continuous joints ``<limit effort velocity>``;
    * if ``fixed``: a fixed joint from the root link ``base_link`` to a ``mount`` link (so ``j0`` hangs from a
      rotated frame), a fixed link ``mid`` with its own inertia in the middle of the main chain (the next
      actuated joint hangs from it), and at the end of the main chain a fixed ``tool`` link with inertia
      followed by a fixed, massless ``tcp`` link (no ``<inertial>``); on a tree the branch ends with a fixed
      ``tool_b`` link with inertia. A model builder must merge these links into the moving bodies they are
      fixed to;
    * if ``branch`` (needs ``n_joints >= 3``): a tree with one branch point. The main chain is ``j0 ...
      j{m-1}``; the branch ``j{m} ... j{n_joints-1}`` starts at the body of a joint ``jb`` with
      ``b < m - 1``, so that body has two moving children.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness (the text is a deterministic function of its state).
    n_joints : int
        Number of actuated joints, >= 1 (>= 3 with ``branch``).
    branch : bool, optional
        Make a tree with one branch point instead of a serial chain.
    prismatic : bool, optional
        Allow prismatic joints.
    fixed : bool, optional
        Add the fixed joints and links described above.

    Returns
    -------
    str
        The URDF document (``<robot name="random">``).

    Raises
    ------
    ValueError
        If ``n_joints < 1``, or ``branch`` with ``n_joints < 3``.
    """
    n = int(n_joints)
    if n < 1 or (branch and n < 3):
        raise ValueError(f"n_joints = {n_joints}: expected >= 1 (>= 3 with branch)")
    if branch:
        n_branch = max(1, n // 3)
        m = n - n_branch
        b = int(rng.integers(0, m - 1))
    else:
        m, b = n, -1
    parent_body = [k - 1 for k in range(m)] + ([b, *range(m, n - 1)] if branch else [])

    kinds = ["revolute", "continuous"] + (["prismatic"] if prismatic else [])
    types = (kinds * n)[:n] if n <= len(kinds) else kinds + list(rng.choice(kinds, n - len(kinds)))
    types = [str(t) for t in rng.permutation(types)]
    aligned = rng.random(n) < 0.35
    if n >= 2:
        i1, i2 = rng.choice(n, 2, replace=False)
        aligned[i1], aligned[i2] = True, False

    robot = ET.Element("robot", name="random")
    _link(robot, rng, "base_link")
    attach = {-1: "base_link"}          # body -> the link its (main-chain) children hang from
    if fixed:
        _link(robot, rng, "mount")
        _fixed(robot, rng, "fixed_base", "base_link", "mount")
        attach[-1] = "mount"
    mid = int(rng.integers(0, m - 1)) if fixed and m >= 2 else -2
    for k in range(n):
        lam = parent_body[k]
        pl = attach[lam] if not (branch and k == m) else (f"link{lam}" if lam >= 0 else attach[-1])
        _link(robot, rng, f"link{k}")
        j = ET.SubElement(robot, "joint", name=f"j{k}", type=types[k])
        _origin(j, rng)
        ET.SubElement(j, "parent", link=pl)
        ET.SubElement(j, "child", link=f"link{k}")
        if aligned[k]:
            ax = _AXES[rng.integers(len(_AXES))]
        else:
            ax = rng.standard_normal(3)
            ax /= np.linalg.norm(ax)
        ET.SubElement(j, "axis", xyz=_vec(ax))
        effort, velocity = _f(rng.uniform(10, 100)), _f(rng.uniform(1, 4))
        if types[k] == "revolute":
            ET.SubElement(j, "limit", lower=_f(rng.uniform(-3, -0.5)), upper=_f(rng.uniform(0.5, 3)),
                          effort=effort, velocity=velocity)
        elif types[k] == "prismatic":
            ET.SubElement(j, "limit", lower=_f(rng.uniform(-0.4, -0.05)), upper=_f(rng.uniform(0.05, 0.4)),
                          effort=effort, velocity=velocity)
        else:
            ET.SubElement(j, "limit", effort=effort, velocity=velocity)
        attach[k] = f"link{k}"
        if k == mid:
            _link(robot, rng, "mid")
            _fixed(robot, rng, "fixed_mid", f"link{k}", "mid")
            attach[k] = "mid"
    if fixed:
        _link(robot, rng, "tool")
        _fixed(robot, rng, "fixed_tool", attach[m - 1], "tool")
        _link(robot, rng, "tcp", inertial=False)
        _fixed(robot, rng, "fixed_tcp", "tool", "tcp")
        if branch:
            _link(robot, rng, "tool_b")
            _fixed(robot, rng, "fixed_tool_b", attach[n - 1], "tool_b")
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
