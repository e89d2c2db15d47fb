"""3-D pictures of URDF arms from forward kinematics: their collision meshes (or visual STL meshes), posed by q.

Used by :func:`cftlab.plots.arms_figure` (snapshots) and :func:`cftlab.plots.animate` (the run in 3-D) for any
robot model with ``forward_kinematics`` and a URDF ``tree``. The meshes are read with :mod:`yourdfpy` and
:mod:`trimesh` (``package://`` paths of the example-robot-data package are resolved to its files); a link
without a mesh is drawn as a segment from its joint to its child joints, so a URDF without meshes still shows
its kinematic chain. The arms stand side by side: cluster k along the y axis, its robots along x.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["ArmMeshes", "arm_meshes", "base_positions", "pose_triangles"]

Arr = NDArray[np.float64]


@dataclass(frozen=True)
class ArmMeshes:
    """Triangles of every mesh of an arm in the frame of the body that moves it (-1: the fixed base)."""

    body: NDArray[np.int64]   # (n_meshes,)
    tris: tuple[Arr, ...]     # each (n_tri, 3, 3), in the body frame
    reach: float              # a radius that holds the arm in every pose (m)


def _resolve(fname: str, urdf_dir: Path) -> Path:
    from .model.robots.urdf import _erd_root

    if fname.startswith("package://example-robot-data/"):
        return _erd_root() / fname[len("package://example-robot-data/"):]
    if fname.startswith("package://"):
        return urdf_dir.parent / fname[len("package://"):].split("/", 1)[-1]
    if fname.startswith("file://"):
        return Path(fname[len("file://"):])
    p = Path(fname)
    return p if p.is_absolute() else urdf_dir / p


def geometry_mesh(G: Any, load: Any, sections: int) -> Any:
    """A trimesh of a URDF geometry ``G`` (yourdfpy): its mesh file by ``load(filename)`` (None: not read),
    scaled; or its box, cylinder (``sections`` sides) or sphere; None when there is none."""
    import trimesh

    if G.mesh is not None:
        mesh = load(G.mesh.filename)
        if mesh is not None and G.mesh.scale is not None:
            mesh.apply_scale(G.mesh.scale)
        return mesh
    if G.box is not None:
        return trimesh.creation.box(G.box.size)
    if G.cylinder is not None:
        return trimesh.creation.cylinder(G.cylinder.radius, G.cylinder.length, sections=sections)
    if G.sphere is not None:
        return trimesh.creation.icosphere(2, G.sphere.radius)
    return None


@lru_cache(maxsize=8)
def arm_meshes(urdf: str, joints: tuple[str, ...] | None, locked: tuple[tuple[str, float], ...] = (),
               max_triangles: int = 1500) -> ArmMeshes:
    """The meshes of the URDF ``urdf`` (collision geometry first, else visual), decimated to at most
    ``max_triangles`` per mesh, in the frames of the moving bodies of :func:`~cftlab.model.robots.urdf.parse_urdf`."""
    import trimesh
    import yourdfpy

    from .model.robots.urdf import parse_urdf, resolve_path

    tree = parse_urdf(urdf, list(joints) if joints is not None else None, dict(locked))
    path = resolve_path(urdf)
    u = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False)
    links = {lk.name: lk for lk in u.robot.links}
    bodies, tris = [], []
    unread: list[str] = []   # mesh files the URDF names that are missing or of a format not read here

    def read(fname: str) -> Any:
        f = _resolve(fname, path.parent)
        if f.is_file() and f.suffix.lower() in (".stl", ".obj", ".ply", ".off"):
            return trimesh.load(str(f), force="mesh")
        unread.append(fname)
        return None

    for name, body, T in tree.link_frames:
        lk = links[name]
        for geoms in (lk.collisions, lk.visuals):
            found = False
            for g in geoms:
                To = g.origin if g.origin is not None else np.eye(4)
                mesh = geometry_mesh(g.geometry, read, 16)
                if mesh is None or len(mesh.faces) == 0:
                    continue
                v = np.asarray(mesh.vertices, float)
                fc = np.asarray(mesh.faces)
                if len(fc) > max_triangles:
                    fc = fc[np.linspace(0, len(fc) - 1, max_triangles).astype(int)]
                A = T @ To
                vb = v @ A[:3, :3].T + A[:3, 3]
                bodies.append(body)
                tris.append(vb[fc])
                found = True
            if found:
                break
    if not tris:  # no mesh at all: segments of the kinematic chain as thin boxes
        for k in range(tree.dof):
            p = tree.Xpos[k]
            n = float(np.linalg.norm(p))
            if n < 1e-6:
                continue
            box = trimesh.creation.cylinder(0.02, n, sections=8)
            z = np.array([0.0, 0.0, 1.0])
            R = trimesh.geometry.align_vectors(z, p / n)
            box.apply_transform(R)
            box.apply_translation(p / 2)
            bodies.append(int(tree.parent[k]))
            tris.append(np.asarray(box.vertices)[np.asarray(box.faces)])
    if unread:   # said once (the meshes are cached): the picture is drawn without them, not silently
        import warnings

        from .errors import CftlabWarning

        warnings.warn(f"{urdf}: {len(unread)} mesh file(s) it names are missing or not .stl/.obj/.ply/.off (first: "
                      f"{unread[0]!r}); those links are drawn from their other geometry or as segments",
                      CftlabWarning, stacklevel=2)
    reach = float(np.linalg.norm(tree.Xpos, axis=1).sum())
    return ArmMeshes(np.asarray(bodies, np.int64), tuple(tris), reach)


def base_positions(cluster_of: NDArray[np.int64], spacing: float) -> Arr:
    """Base position of every robot: the k-th cluster on the line y = k * 1.3 * spacing, its robots along x."""
    out = np.zeros((len(cluster_of), 3))
    for r, c in enumerate(np.unique(cluster_of)):
        idx = np.flatnonzero(cluster_of == c)
        out[idx, 0] = (np.arange(len(idx)) - (len(idx) - 1) / 2) * spacing
        out[idx, 1] = r * 1.3 * spacing
    return out


def pose_triangles(meshes: ArmMeshes, poses: Arr, base: Arr) -> list[Arr]:
    """World triangles of one arm: ``poses`` (d, 4, 4) from ``forward_kinematics``, ``base`` (3,)."""
    out = []
    for b, tr in zip(meshes.body, meshes.tris, strict=True):
        if b < 0:
            out.append(tr + base)
        else:
            T = poses[b]
            out.append(tr @ T[:3, :3].T + T[:3, 3] + base)
    return out


def robot_of(res: Any) -> Any:
    """The plant model of a result's scenario (None when it is not a URDF arm)."""
    sc = res.scenario
    if sc.robots.model != "urdf":
        return None
    from .config.build import _part
    from .model.robots.urdf import UrdfArm

    return _part("robots.true", lambda: UrdfArm.from_config(sc.robots.true, sc.graph.n_robots, sc.robots.g))


def draw_arms(ax: Any, res: Any, robot: Any, q: Arr, colors: list[Any], *, alpha: float = 0.9) -> list[Any]:
    """Draw every arm of ``res`` at the joint angles ``q`` (N, d) on the 3-D axes ``ax``; returns the artists."""
    from matplotlib.colors import to_rgb
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    cfg = res.scenario.robots.true
    meshes = arm_meshes(cfg.urdf, tuple(cfg.joints) if cfg.joints is not None else None,
                        tuple(sorted(cfg.locked.items())))
    bases = base_positions(np.asarray(res.ds["cluster"].values), meshes.reach)
    poses = robot.forward_kinematics(q)
    light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    artists = []
    for i in range(q.shape[0]):
        tris = np.concatenate(pose_triangles(meshes, poses[i], bases[i]))
        n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        shade = 0.45 + 0.55 * np.abs(n @ light)
        base_rgb = np.asarray(to_rgb(colors[i]))
        fc = np.clip(shade[:, None] * (0.35 + 0.65 * base_rgb[None, :]), 0, 1)
        coll = Poly3DCollection(tris, facecolors=fc, edgecolors="none", alpha=alpha)
        ax.add_collection3d(coll)
        artists.append(coll)
    lo = bases.min(0) - meshes.reach * 0.55
    hi = bases.max(0) + meshes.reach * 0.55
    lo[2], hi[2] = 0.0, meshes.reach * 0.95
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo)
    return artists
