"""The run in 3-D in the browser: ``cftlab view RESULT.nc`` (the ``viewer`` extra: viser).

The scene of one result, computed here once (:class:`SceneData`, numpy only) and served by a
:class:`Viewer` (a viser server on one port):

* every arm posed by q(t), coloured by cluster: URDF arms with the URDF's meshes (its visual meshes, COLLADA read
  by pycollada, else its collision meshes; the poses from :meth:`~cftlab.model.robots.urdf.UrdfArm.
  forward_kinematics`); the planar two- and three-link arms as boxes of their link lengths in the x-z plane,
  on pedestals (joint angles from the horizontal, as in their dynamics);
* the formation slots: each robot's target pose x0_k(t) + r_i, drawn as a translucent ghost of the arm there,
  and the path its tip follows;
* the leaders: x0_k(t) of every cluster as a dark ghost arm at the head of its cluster's row, and its tip path;
* the estimates: where robot i's observer puts its slot, the tip of xhat_i(t) + r_i, and its path (it joins the
  slot's path when the observer has converged);
* a time slider with the events of the run marked on it (E1, E2, ... as in the scenario), play/pause and a
  speed choice, and a line with t, max|e| and the active events.

Joint-space formations (the paper's q_i -> x0_k + r_i) are seen here through the arm's kinematics: a slot
is a pose, not a point of the workspace. :func:`serve` runs the server until Ctrl-C; :func:`screenshot`
renders one frame in headless Chromium (:class:`HeadlessBrowser`, the DevTools protocol over a websocket) and
writes a PNG. The server binds 127.0.0.1 unless told otherwise and serves the page viser ships and this
scene only: no request path reaches a file of the result's directory, and viser's share tunnel is disabled.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import math
import os
import re
import shutil
import socket
import subprocess
import tempfile
import threading
import time
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import CftlabError, ResultError

__all__ = ["HeadlessBrowser", "SceneData", "Viewer", "ViewerError", "find_chromium", "scene_data", "screenshot",
           "serve"]

Arr = NDArray[np.float64]

VIEWER_EXTRA = 'pip install "cftlab[viewer]"'
MAX_ROBOTS = 256        # a scene of more arms is not readable (and its meshes would be large)
MAX_FRAMES = 2000       # slider positions (the recorded times, thinned to at most this many)
PATH_POINTS = 600       # points of each drawn path (fewer for large networks)
MODELS = ("two_link", "three_link", "urdf")
TAB10 = ["blue", "orange", "green", "red", "purple", "brown", "pink", "grey", "olive", "cyan"]
BROWSER_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--enable-unsafe-swiftshader", "--hide-scrollbars", "--mute-audio")


class ViewerError(CftlabError):
    """The viewer cannot start or draw (extra missing, port in use, no browser, a bad option): one line."""


def browser_timeout() -> float:
    """Seconds to wait for the browser at each step (``CFTLAB_BROWSER_TIMEOUT``, default 300: a hang limit,
    not a bound a loaded machine could reach)."""
    try:
        return max(1.0, float(os.environ.get("CFTLAB_BROWSER_TIMEOUT", "300")))
    except ValueError:
        return 300.0


def require_viser() -> Any:
    """The viser module, or :class:`ViewerError` naming the extra."""
    try:
        import viser
    except ImportError:
        raise ViewerError(f"cftlab view needs the viewer extra: {VIEWER_EXTRA}") from None
    return viser


# ------------------------------------------------------------------------------------------------ geometry
def _rot_to_wxyz(R: Arr) -> Arr:
    """Quaternions (w, x, y, z) of rotation matrices (..., 3, 3)."""
    from scipy.spatial.transform import Rotation

    sh = R.shape[:-2]
    xyzw = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    return np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1).reshape(*sh, 4)


@dataclass(frozen=True)
class Part:
    """One mesh of every arm, in the frame of the body that moves it (``body`` -1: the fixed base).
    ``scales`` (N, 3) scale the mesh per robot (the planar links' lengths), None: the same for all."""

    body: int
    vertices: NDArray[np.float32]
    faces: NDArray[np.uint32]
    scales: NDArray[np.float32] | None = None


def _box(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> tuple[Arr, NDArray[np.int64]]:
    import trimesh

    m = trimesh.creation.box(extents=np.subtract(hi, lo))
    return np.asarray(m.vertices) + (np.add(hi, lo) / 2.0), np.asarray(m.faces)


def _cylinder_y(radius: float, length: float, sections: int = 20) -> tuple[Arr, NDArray[np.int64]]:
    """A cylinder along y, centred at the origin."""
    import trimesh

    m = trimesh.creation.cylinder(radius, length, sections=sections)
    v = np.asarray(m.vertices)
    return v[:, [0, 2, 1]], np.asarray(m.faces)[:, ::-1]   # z -> y (a reflection: faces reversed)


def _merge(pieces: list[tuple[Arr, NDArray[np.int64]]]) -> tuple[NDArray[np.float32], NDArray[np.uint32]]:
    vs, fs, n = [], [], 0
    for v, f in pieces:
        vs.append(v)
        fs.append(f + n)
        n += len(v)
    return np.concatenate(vs).astype(np.float32), np.concatenate(fs).astype(np.uint32)


class PlanarArms:
    """The two- and three-link arms: link k of robot i is a box of length l_ik along its x axis, in the x-z
    plane; joint k turns about -y by q_k from the horizontal (q = 0: along +x; q > 0 lifts it)."""

    def __init__(self, lengths: Arr) -> None:
        self.lengths = np.asarray(lengths, float)       # (N, d)
        self.n, self.dof = self.lengths.shape
        self.reach = float(self.lengths.sum(axis=1).max())

    def poses(self, q: Arr, who: NDArray[np.int64]) -> Arr:
        """Body poses in the base frame, (M, d, 4, 4), of robots ``who`` (M,) at joint angles ``q`` (M, d)."""
        q = np.asarray(q, float)
        phi = np.cumsum(q, axis=1)
        c, s = np.cos(phi), np.sin(phi)
        out = np.zeros((*q.shape, 4, 4))
        out[..., 0, 0], out[..., 0, 2] = c, -s
        out[..., 2, 0], out[..., 2, 2] = s, c
        out[..., 1, 1] = out[..., 3, 3] = 1.0
        ell = self.lengths[who]
        ends = np.cumsum(np.stack([ell * c, np.zeros_like(c), ell * s], axis=-1), axis=1)
        out[:, 1:, :3, 3] = ends[:, :-1]
        return out

    def tip(self, q: Arr, who: NDArray[np.int64]) -> Arr:
        """Tip positions in the base frame, (M, 3)."""
        phi = np.cumsum(np.asarray(q, float), axis=1)
        ell = self.lengths[who]
        return np.stack([(ell * np.cos(phi)).sum(1), np.zeros(len(phi)), (ell * np.sin(phi)).sum(1)], axis=-1)

    def parts(self) -> tuple[list[Part], list[Part]]:
        """(solid parts, ghost parts): unit links scaled per robot, joints, and the pedestal (a post to z = 0)."""
        w = 0.045 * self.reach
        solid: list[Part] = []
        v, f = _box((0.0, -0.5, -0.5), (1.0, 0.5, 0.5))
        for k in range(self.dof):
            sc = np.stack([self.lengths[:, k], np.full(self.n, w * (1.0 - 0.15 * k)),
                           np.full(self.n, w * (1.0 - 0.15 * k))], axis=1).astype(np.float32)
            solid.append(Part(k, v.astype(np.float32), f.astype(np.uint32), sc))
            jv, jf = _cylinder_y(0.8 * w, 1.6 * w)
            solid.append(Part(k, jv.astype(np.float32), jf.astype(np.uint32)))
        ghost = [p for p in solid if p.scales is not None]
        h = self.pedestal
        pv, pf = _merge([_box((-0.6 * w, -0.6 * w, -h), (0.6 * w, 0.6 * w, 0.0)),
                         _box((-3 * w, -3 * w, -h), (3 * w, 3 * w, -h + 0.3 * w))])
        solid.append(Part(-1, pv, pf))
        return solid, ghost

    @property
    def pedestal(self) -> float:
        return 1.08 * self.reach


class UrdfArms:
    """URDF arms: poses from the model's forward kinematics, meshes from the URDF."""

    def __init__(self, robot: Any, cfg: Any) -> None:
        self.robot, self.cfg = robot, cfg
        self.dof = robot.dof
        self._ghost = self._ghost_parts()
        self.reach = float(np.linalg.norm(robot.tree.Xpos, axis=1).sum())
        last = [p for p in self._ghost if p.body == self.dof - 1]
        self.tip_offset = (np.concatenate([p.vertices for p in last]).mean(0).astype(float) if last
                           else np.zeros(3))

    def poses(self, q: Arr, who: NDArray[np.int64]) -> Arr:
        return self.robot.forward_kinematics(np.asarray(q, float))

    def tip(self, q: Arr, who: NDArray[np.int64]) -> Arr:
        T = self.robot.forward_kinematics(np.asarray(q, float))[:, self.dof - 1]
        return T[:, :3, :3] @ self.tip_offset + T[:, :3, 3]

    def _ghost_parts(self) -> list[Part]:
        """The meshes the figures draw (:func:`cftlab.scene3d.arm_meshes`: collision first), one part per body."""
        from .scene3d import arm_meshes

        c = self.cfg
        m = arm_meshes(c.urdf, tuple(c.joints) if c.joints is not None else None, tuple(sorted(c.locked.items())))
        out = []
        for b in sorted(set(m.body.tolist())):
            tris = np.concatenate([t for bb, t in zip(m.body, m.tris, strict=True) if bb == b])
            out.append(Part(int(b), tris.reshape(-1, 3).astype(np.float32),
                            np.arange(3 * len(tris), dtype=np.uint32).reshape(-1, 3)))
        return out

    def parts(self) -> tuple[list[Part], list[Part]]:
        solid = _urdf_visual_parts(self.cfg)
        return (solid or self._ghost), [p for p in self._ghost if p.body >= 0]


def _urdf_visual_parts(cfg: Any) -> list[Part]:
    """The URDF's visual meshes (COLLADA needs pycollada; STL/OBJ/PLY), merged per body, in the body frames of
    :func:`~cftlab.model.robots.urdf.parse_urdf`; [] when a link's visual mesh cannot be read (the caller then
    draws the collision meshes the figures use)."""
    import trimesh
    import yourdfpy

    from .model.robots.urdf import parse_urdf, resolve_path
    from .scene3d import _resolve, geometry_mesh

    tree = parse_urdf(cfg.urdf, list(cfg.joints) if cfg.joints is not None else None, dict(cfg.locked))
    path = resolve_path(cfg.urdf)
    u = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False)
    links = {lk.name: lk for lk in u.robot.links}

    def read(fname: str) -> Any:
        f = _resolve(fname, path.parent)
        if not f.is_file():
            return None
        try:
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                return trimesh.load(str(f), force="mesh")
        except Exception:   # a format trimesh cannot read here (COLLADA without pycollada)
            return None

    per_body: dict[int, list[tuple[Arr, NDArray[np.int64]]]] = {}
    for name, body, T in tree.link_frames:
        for g in links[name].visuals:
            A = T @ (g.origin if g.origin is not None else np.eye(4))
            mesh = geometry_mesh(g.geometry, read, 24)
            if mesh is None and g.geometry.mesh is not None:   # a visual mesh not read: the collision ones instead
                return []
            if mesh is None or len(mesh.faces) == 0:
                continue
            v = np.asarray(mesh.vertices, float) @ A[:3, :3].T + A[:3, 3]
            per_body.setdefault(body, []).append((v, np.asarray(mesh.faces)))
    return [Part(b, *_merge(pieces)) for b, pieces in sorted(per_body.items())]


# ------------------------------------------------------------------------------------------------ the scene
@dataclass
class SceneData:
    """Everything the page shows, computed from a result (numpy; no server needed)."""

    title: str
    model: str
    times: Arr                     # (T,) the slider's times (s)
    q: Arr                         # (T, N, d) joint positions
    slot: Arr                      # (T, N, d) x0_k(i)(t) + r_i
    leader: Arr                    # (T, K, d) x0_k(t)
    estimate: Arr | None           # (T, N, d) xhat_i(t) + r_i, None without an observer record
    max_e: Arr | None              # (T,) max_i |e_i|
    unit: str
    robots: list[str]
    clusters: list[str]            # the label of each leader / cluster
    cluster_of: NDArray[np.int64]  # (N,) index into clusters
    colors: NDArray[np.uint8]      # (N, 3)
    bases: Arr                     # (N, 3)
    leader_bases: Arr              # (K, 3)
    leader_arm: NDArray[np.int64]  # (K,) the robot whose geometry the leader's ghost uses
    arms: Any                      # PlanarArms or UrdfArms
    paths: dict[str, Arr] = field(default_factory=dict)   # name -> (P, M, 3) polylines
    events: list[tuple[float, float, str]] = field(default_factory=list)  # (start, end, "E1: label")

    @property
    def span(self) -> tuple[float, float]:
        return float(self.times[0]), float(self.times[-1])

    def frame(self, t: float) -> int:
        """Index of the slider time nearest to ``t``."""
        j = int(np.searchsorted(self.times, t))
        if j <= 0:
            return 0
        if j >= len(self.times):
            return len(self.times) - 1
        return j if self.times[j] - t < t - self.times[j - 1] else j - 1

    def world_poses(self, qs: Arr, who: NDArray[np.int64], bases: Arr) -> Arr:
        """World poses (M, d, 4, 4) of arms ``who`` at ``qs`` (M, d) standing at ``bases`` (M, 3)."""
        P = self.arms.poses(qs, who).copy()
        P[..., :3, 3] += bases[:, None, :]
        return P

    def bounds(self) -> tuple[Arr, Arr]:
        pts = np.concatenate([self.bases, self.leader_bases])
        r = self.arms.reach
        lo, hi = pts.min(0) - r, pts.max(0) + r
        lo[2] = 0.0
        hi[2] = max(hi[2], pts[:, 2].max() + r)
        return lo, hi


def _cluster_colors(cluster_of: NDArray[np.int64]) -> NDArray[np.uint8]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    return np.array([[int(255 * x) for x in cmap(int(c) % 10)[:3]] for c in cluster_of], np.uint8)


def scene_data(res: Any, max_frames: int = MAX_FRAMES) -> SceneData:
    """The scene of a result, computed once.

    Parameters
    ----------
    res : Result
        A :class:`~cftlab.results.Result` (``Result.load(path, lazy=True)`` reads only what is drawn).
    max_frames : int
        At most this many slider positions: the recorded times, thinned evenly (the last one kept).

    Returns
    -------
    SceneData

    Raises
    ------
    ResultError
        A variable the scene needs is missing, or nothing finite is recorded.
    ViewerError
        A robot model without geometry here, or more than :data:`MAX_ROBOTS` robots.
    """
    ds = res.ds
    res.check_variables(("q", "x0", "offsets", "cluster"), "cftlab view")
    sc = res.scenario
    model = sc.robots.model
    if model not in MODELS:
        raise ViewerError(f"robots.model = {model!r}: the viewer draws {', '.join(map(repr, MODELS))} arms; "
                          "this result's robots have no geometry it knows")
    n = int(ds.sizes["robot"])
    if n > MAX_ROBOTS:
        raise ViewerError(f"result: {n} robots; the viewer draws at most {MAX_ROBOTS} (a scene of more arms is "
                          "not readable); view a smaller run")
    t_all = np.asarray(ds["time"].values, float)
    if str(ds.attrs.get("status", "complete")) != "complete":   # a stopped run: the part it recorded
        try:
            t_all = t_all[t_all <= float(ds.attrs.get("last_time")) + 1e-12]
        except (TypeError, ValueError):
            pass
    if len(t_all) == 0 or not np.all(np.isfinite(t_all)):
        raise ResultError("result: the time coordinate is empty or not finite; nothing to view")
    stride = max(1, math.ceil(len(t_all) / max_frames))
    idx = np.arange(0, len(t_all), stride)
    if idx[-1] != len(t_all) - 1:
        idx = np.append(idx, len(t_all) - 1)
    q = np.asarray(ds["q"].isel(time=idx).values, float)
    finite = np.all(np.isfinite(q.reshape(len(idx), -1)), axis=1)
    if not finite[0]:
        raise ResultError("result: q holds values that are not finite from the start; nothing to view")
    if not finite.all():   # a diverged run's partial record: up to its last finite state
        idx = idx[: int(np.argmin(finite))]
        q = q[: len(idx)]
    x0 = np.asarray(ds["x0"].isel(time=idx).values, float)
    r = np.asarray(ds["offsets"].values, float)
    cl = np.asarray(ds["cluster"].values)
    labels = list(ds["leader"].values) if "leader" in ds.coords else list(dict.fromkeys(cl.tolist()))
    cluster_of = np.array([labels.index(c) for c in cl], np.int64)
    slot = x0[:, cluster_of, :] + r[None]
    est = None
    if "xhat" in ds:
        est = np.asarray(ds["xhat"].isel(time=idx).values, float) + r[None]
    max_e = None
    if "e" in ds:
        e = np.asarray(ds["e"].isel(time=idx).values, float)
        max_e = np.nanmax(np.abs(e.reshape(len(idx), -1)), axis=1)
    units = json.loads(ds.attrs.get("joint_units", '["rad"]')) if isinstance(ds.attrs.get("joint_units"), str) \
        else ["rad"]
    unit = ", ".join(dict.fromkeys(units)) or "rad"
    # geometry and layout
    if model == "urdf":
        from .scene3d import base_positions, robot_of

        arms: Any = UrdfArms(robot_of(res), sc.robots.true)
        bases = base_positions(cluster_of, arms.reach)
        leader_bases = np.array([[bases[cluster_of == k, 0].min() - arms.reach, bases[cluster_of == k, 1].mean(),
                                  0.0] for k in range(len(labels))])
    else:
        cfg = sc.robots.true
        cols = [np.broadcast_to(np.asarray(getattr(cfg, f"l{k}"), float), (n,)) for k in
                range(1, q.shape[2] + 1)]
        arms = PlanarArms(np.stack(cols, axis=1))
        gap, h = 0.55 * arms.reach, arms.pedestal
        bases = np.zeros((n, 3))
        leader_bases = np.zeros((len(labels), 3))
        for k in range(len(labels)):
            members = np.flatnonzero(cluster_of == k)
            bases[members] = np.stack([np.full(len(members), 2.6 * arms.reach * k), gap * (1 + np.arange(
                len(members))), np.full(len(members), h)], axis=1)
            leader_bases[k] = (2.6 * arms.reach * k, 0.0, h)
        mid = np.concatenate([bases, leader_bases]).mean(0)
        bases[:, :2] -= mid[:2]
        leader_bases[:, :2] -= mid[:2]
    leader_arm = np.array([int(np.flatnonzero(cluster_of == k)[0]) for k in range(len(labels))], np.int64)
    events = []
    if "event_starts" in ds.attrs and sc.events:
        base = int(ds.attrs.get("index_base", 0))
        try:
            names = json.loads(ds.attrs.get("event_labels", "[]"))
        except ValueError:
            names = []
        for k, ev in enumerate(sc.events):
            a, b = ev.span(sc.simulation.t_end)
            text = names[k] if k < len(names) else ev.kind
            events.append((float(a), float(b), f"E{k + base}: {text}"))
    data = SceneData(title=str(ds.attrs.get("scenario_name", "")), model=model, times=t_all[idx], q=q, slot=slot,
                     leader=x0, estimate=est, max_e=max_e, unit=unit,
                     robots=[str(x) for x in ds["robot"].values], clusters=[str(c) for c in labels],
                     cluster_of=cluster_of, colors=_cluster_colors(cluster_of), bases=bases,
                     leader_bases=leader_bases,
                     leader_arm=leader_arm, arms=arms, events=events)
    data.paths = _paths(data)
    return data


def _paths(data: SceneData) -> dict[str, Arr]:
    """Tip paths (P, M, 3): the slots', the estimates', the leaders' and the arms' own."""
    T, N, _ = data.q.shape
    p = max(50, min(PATH_POINTS, 20000 // max(1, N)))
    sel = np.unique(np.linspace(0, T - 1, min(p, T)).astype(int))
    who = np.arange(N)

    def tips(qs: Arr, arms_of: NDArray[np.int64], bases: Arr) -> Arr:
        Q = qs[sel].reshape(-1, qs.shape[2])
        W = np.tile(arms_of, len(sel))
        return data.arms.tip(Q, W).reshape(len(sel), len(arms_of), 3) + bases[None]

    out = {"slots": tips(data.slot, who, data.bases),
           "leaders": tips(data.leader, data.leader_arm, data.leader_bases),
           "arms": tips(data.q, who, data.bases)}
    if data.estimate is not None:
        out["estimates"] = tips(data.estimate, who, data.bases)
    return out


# ------------------------------------------------------------------------------------------------ the server
def check_port(host: str, port: int) -> None:
    """:class:`ViewerError` when ``host:port`` cannot be listened on (in use, or not an address of this machine)."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise ViewerError(f"--host = {host!r}: not an address of this machine ({exc.strerror})") from None
    fam, _, _, _, addr = infos[0]
    s = socket.socket(fam, socket.SOCK_STREAM)
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)   # as the server will: a port in TIME_WAIT is free
        s.bind(addr)
    except OSError as exc:
        import errno

        if exc.errno == errno.EADDRINUSE:
            raise ViewerError(f"--port = {port}: already in use on {host} (another program listens there); choose "
                              "another --port, or --port 0 for a free one") from None
        raise ViewerError(f"--host = {host!r}: cannot listen there ({exc.strerror or exc})") from None
    finally:
        s.close()


def free_port(host: str = "127.0.0.1") -> int:
    """A port nobody listens on now (the kernel's choice)."""
    fam = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)[0][0]
    with socket.socket(fam, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """viser prints a banner and a 'Server stopped' line of its own: cftlab prints its one line instead."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


class Viewer:
    """A viser server showing one :class:`SceneData`: start with :meth:`start`, move with :meth:`set_time`,
    stop with :meth:`close` (the port is released when it returns)."""

    def __init__(self, data: SceneData, host: str = "127.0.0.1", port: int = 8080) -> None:
        self.data, self.host, self.port = data, host, port
        self.server: Any = None
        self.j = -1
        self.t = data.span[0]
        self.playing = False
        self.speed = 1.0
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._handles: dict[str, Any] = {}
        self.updates = 0            # scene updates sent (tests)

    # -- life
    def start(self) -> Viewer:
        viser = require_viser()
        if self.port == 0:
            self.port = free_port(self.host)
        check_port(self.host, self.port)
        with _quiet():
            server = viser.ViserServer(host=self.host, port=self.port, label=f"cftlab · {self.data.title}",
                                       verbose=False)
        self.server = server
        if server.get_port() != self.port:   # viser moves to the next port when one is taken: not here
            self.close()
            raise ViewerError(f"--port = {self.port}: already in use on {self.host} (taken while starting); choose "
                              "another --port, or --port 0 for a free one")
        self._no_share(server)
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        self._thread = threading.Thread(target=self._play_loop, name="cftlab-view-play", daemon=True)
        self._thread.start()
        return self

    @property
    def url(self) -> str:
        h = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{h}:{self.port}/"

    def close(self) -> None:
        """Stop playback and the server; returns when the port is released."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=10)
        if self.server is not None:
            with _quiet():
                self.server.stop()
            self.server = None

    def __enter__(self) -> Viewer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @staticmethod
    def _no_share(server: Any) -> None:
        """viser's share button opens a tunnel to a public relay: hidden, and its message handlers removed (a
        page cannot ask this server to publish the scene)."""
        from viser import _messages

        server.gui.configure_theme(show_share_button=False, show_logo=False)
        if hasattr(server.gui, "main_panel"):   # the panel docked at the right: the scene is not under it
            server.gui.main_panel.dock_right()
        else:  # pragma: no cover - viser before main_panel
            server.gui.configure_theme(show_share_button=False, show_logo=False, control_layout="fixed")
        ws = server._websock_server
        for m in (_messages.ShareUrlRequest, _messages.ShareUrlDisconnect):
            if m in ws._incoming_handlers:
                ws.unregister_handler(m)
        server.request_share_url = lambda *a, **k: None

    # -- the scene
    def _build(self) -> None:
        d, s = self.data, self.server
        sc = s.scene
        sc.set_up_direction("+z")
        sc.configure_environment_map(None)
        sc.configure_default_lights(True, cast_shadow=False)
        sc.add_light_hemisphere("/light/sky", sky_color=(255, 255, 255), ground_color=(120, 120, 130),
                                intensity=1.6)
        lo, hi = d.bounds()
        size = hi - lo
        ctr = (lo + hi) / 2
        sc.add_grid("/ground", width=float(size[0] * 1.1), height=float(size[1] * 1.1), plane="xy",
                    position=(float(ctr[0]), float(ctr[1]), 0.0), cell_size=float(max(0.1, d.arms.reach / 4)),
                    section_size=float(max(0.5, d.arms.reach)))
        look = np.array([ctr[0], ctr[1], 0.4 * hi[2]])
        dist = 0.62 * float(np.linalg.norm(size))
        view_dir = np.array([0.35, -0.85, 0.5])
        s.initial_camera.look_at = tuple(float(x) for x in look)
        s.initial_camera.position = tuple(float(x) for x in look + dist * view_dir / np.linalg.norm(view_dir))
        solid, ghost = d.arms.parts()
        N, K = len(d.robots), len(d.clusters)
        ident = np.tile([1.0, 0.0, 0.0, 0.0], (N, 1))
        light = (255 - 0.45 * (255 - d.colors.astype(float))).astype(np.uint8)
        for k, p in enumerate(solid):
            kw = {} if p.scales is None else {"batched_scales": p.scales}
            self._handles[f"arm{k}"] = sc.add_batched_meshes_simple(
                f"/arms/part{k}", p.vertices, p.faces, ident, d.bases.astype(np.float32), batched_colors=d.colors,
                lod="off", cast_shadow=False, receive_shadow=False, **kw)
        for k, p in enumerate(ghost):
            kw = {} if p.scales is None else {"batched_scales": p.scales}
            self._handles[f"slot{k}"] = sc.add_batched_meshes_simple(
                f"/slots/part{k}", p.vertices, p.faces, ident, d.bases.astype(np.float32), batched_colors=d.colors,
                opacity=0.22, lod="off", cast_shadow=False, receive_shadow=False, **kw)
            kwl = {} if p.scales is None else {"batched_scales": p.scales[d.leader_arm]}
            self._handles[f"leader{k}"] = sc.add_batched_meshes_simple(
                f"/leaders/part{k}", p.vertices, p.faces, np.tile([1.0, 0, 0, 0], (K, 1)),
                d.leader_bases.astype(np.float32), batched_colors=(55, 55, 60), opacity=0.45, lod="off",
                cast_shadow=False, receive_shadow=False, **kwl)
        self._ghost_parts, self._solid_parts = ghost, solid
        r = 0.035 * d.arms.reach
        from trimesh.creation import icosphere

        ball = icosphere(2, 1.0)
        bv, bf = np.asarray(ball.vertices, np.float32), np.asarray(ball.faces, np.uint32)
        self._handles["slot_tip"] = sc.add_batched_meshes_simple(
            "/slots/tips", bv, bf, ident, d.bases.astype(np.float32), batched_scales=np.full(N, r, np.float32),
            batched_colors=d.colors, lod="off", cast_shadow=False, receive_shadow=False)
        self._handles["leader_tip"] = sc.add_batched_meshes_simple(
            "/leaders/tips", bv, bf, np.tile([1.0, 0, 0, 0], (K, 1)), d.leader_bases.astype(np.float32),
            batched_scales=np.full(K, 1.2 * r, np.float32), batched_colors=(20, 20, 20), lod="off",
            cast_shadow=False, receive_shadow=False)
        if d.estimate is not None:
            self._handles["est_tip"] = sc.add_batched_meshes_simple(
                "/estimates/tips", bv, bf, ident, d.bases.astype(np.float32),
                batched_scales=np.full(N, 0.6 * r, np.float32), batched_colors=light, lod="off",
                cast_shadow=False, receive_shadow=False)
        for name, path in d.paths.items():   # path (P, M, 3) -> segments (M (P - 1), 2, 3)
            seg = np.stack([path[:-1], path[1:]], axis=2).transpose(1, 0, 2, 3).reshape(-1, 2, 3)
            if name == "leaders":
                col = np.broadcast_to(np.array([40, 40, 45], np.uint8), seg.shape).copy()
            else:
                base_col = light if name == "estimates" else d.colors
                col = np.repeat(base_col, path.shape[0] - 1, axis=0)[:, None, :].repeat(2, axis=1)
            thick = {"leaders": 0.012, "slots": 0.008, "estimates": 0.005, "arms": 0.004}[name] * d.arms.reach
            self._handles[f"path_{name}"] = sc.add_line_segments(
                f"/paths/{name}", seg.astype(np.float32), col, thickness=float(thick), visible=name != "arms")
        for i in range(N):   # on the ground below each base
            sc.add_label(f"/labels/robot{i}", f"{d.robots[i]}", position=(float(d.bases[i, 0]),
                         float(d.bases[i, 1]), 0.0), font_screen_scale=0.65, anchor="top-center")
        for k in range(K):
            sc.add_label(f"/labels/leader{k}", f"leader {d.clusters[k]}", position=(float(d.leader_bases[k, 0]),
                         float(d.leader_bases[k, 1]), 0.0), font_screen_scale=0.65, anchor="top-center")
        self._build_gui()
        self.set_time(self.t)

    def _build_gui(self) -> None:
        d, g = self.data, self.server.gui
        t0, t1 = d.span
        legend = ", ".join(f"cluster {c} ({TAB10[k % 10]})" for k, c in enumerate(d.clusters))
        g.add_markdown(f"**{d.title}**: {len(d.robots)} {_model_name(d.model)}, {len(d.clusters)} clusters; "
                       f"t in [{t0:g}, {t1:g}] s  \n{legend}. Solid: the arms; translucent: the formation slots "
                       "x0 + r; grey: the leaders x0; small dots: the observers' estimates xhat + r.")
        step = float(np.median(np.diff(d.times))) if len(d.times) > 1 else 1.0
        marks: dict[float, list[str]] = {}
        for a, _, label in d.events:
            if t0 <= a <= t1:
                marks.setdefault(round(a, 9), []).append(label.split(":")[0])
        kw = {"marks": tuple((a, ",".join(v)) for a, v in sorted(marks.items()))} if marks else {}
        self.slider = g.add_slider("time (s)", min=t0, max=max(t1, t0 + step), step=step, initial_value=t0, **kw)
        self.slider.on_update(lambda _: self._from_slider())
        self.play = g.add_button("play", icon="player-play")
        self.play.on_click(lambda _: self.toggle())
        self.speed_menu = g.add_dropdown("speed", ("0.25x", "0.5x", "1x", "2x", "4x"), initial_value="1x")
        self.speed_menu.on_update(lambda _: setattr(self, "speed", float(self.speed_menu.value[:-1])))
        self.status = g.add_markdown("")
        with g.add_folder("show", expand_by_default=False):
            for name, label, on in (("slots", "formation slots", True), ("leaders", "leaders", True),
                                    ("estimates", "estimates", True), ("paths", "paths", True),
                                    ("arm_paths", "the arms' tip paths", False)):
                if name == "estimates" and d.estimate is None:
                    continue
                box = g.add_checkbox(label, on)
                box.on_update(lambda ev, n=name: self._show(n, ev.target.value))
        if d.events:
            g.add_markdown("**Events** (marked on the slider)  \n" + "  \n".join(lab for _, _, lab in d.events))

    def _show(self, name: str, on: bool) -> None:
        prefix = {"slots": ("slot", "path_slots"), "leaders": ("leader", "path_leaders"),
                  "estimates": ("est_tip", "path_estimates"), "paths": ("path_slots", "path_leaders",
                                                                        "path_estimates"),
                  "arm_paths": ("path_arms",)}[name]
        for key, h in self._handles.items():
            if any(key.startswith(p) for p in prefix):
                h.visible = on

    def _from_slider(self) -> None:
        self.set_time(float(self.slider.value), from_slider=True)

    def toggle(self) -> None:
        """Play or pause."""
        self.playing = not self.playing
        self.play.label = "pause" if self.playing else "play"
        self.play.icon = "player-pause" if self.playing else "player-play"

    def set_time(self, t: float, from_slider: bool = False) -> None:
        """Pose everything at the recorded time nearest to ``t`` and move the slider there."""
        with self._lock:
            d = self.data
            self.t = float(min(max(t, d.span[0]), d.span[1]))
            j = d.frame(self.t)
            if not from_slider and abs(float(self.slider.value) - float(d.times[j])) > 1e-12:
                self.slider.value = float(d.times[j])   # calls _from_slider, which lands below with the same j
                return
            if j == self.j:
                return
            self.j = j
            self._pose(j)

    def _pose(self, j: int) -> None:
        d = self.data
        N = len(d.robots)
        who = np.arange(N)
        arm = d.world_poses(d.q[j], who, d.bases)
        slot = d.world_poses(d.slot[j], who, d.bases)
        lead = d.world_poses(d.leader[j], d.leader_arm, d.leader_bases)
        h = self._handles
        with self.server.atomic():
            for k, p in enumerate(self._solid_parts):
                self._place(h[f"arm{k}"], arm, p.body, d.bases)
            for k, p in enumerate(self._ghost_parts):
                self._place(h[f"slot{k}"], slot, p.body, d.bases)
                self._place(h[f"leader{k}"], lead, p.body, d.leader_bases)
            h["slot_tip"].batched_positions = (d.arms.tip(d.slot[j], who) + d.bases).astype(np.float32)
            h["leader_tip"].batched_positions = (d.arms.tip(d.leader[j], d.leader_arm)
                                                 + d.leader_bases).astype(np.float32)
            if d.estimate is not None:
                h["est_tip"].batched_positions = (d.arms.tip(d.estimate[j], who) + d.bases).astype(np.float32)
            active = [lab.split(":")[0] for a, b, lab in d.events if a <= d.times[j] < b]
            err = f" · max\\|e\\| = {d.max_e[j]:.3g} {d.unit}" if d.max_e is not None else ""
            self.status.content = (f"t = {d.times[j]:.3f} s{err}"
                                   + (f" · active: {', '.join(active)}" if active else ""))
        self.updates += 1

    @staticmethod
    def _place(handle: Any, poses: Arr, body: int, bases: Arr) -> None:
        if body < 0:
            return
        T = poses[:, body]
        handle.batched_positions = T[:, :3, 3].astype(np.float32)
        handle.batched_wxyzs = _rot_to_wxyz(T[:, :3, :3]).astype(np.float32)

    def arm_positions(self) -> Arr:
        """Current positions of every arm's bodies (N, d, 3), as last sent (tests)."""
        d = self.data
        return d.world_poses(d.q[self.j], np.arange(len(d.robots)), d.bases)[..., :3, 3]

    def _play_loop(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(1 / 30):
            now = time.monotonic()
            dt, last = now - last, now
            if not self.playing or self.server is None:
                continue
            t0, t1 = self.data.span
            t = self.t + dt * self.speed
            try:
                self.set_time(t0 if t > t1 + 1e-9 else min(t, t1))
            except Exception:   # the server closing under the loop
                return

    def wait_for_client(self, timeout: float) -> Any:
        """The first browser connected (:class:`ViewerError` after ``timeout`` s)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            clients = self.server.get_clients()
            if clients:
                return next(iter(clients.values()))
            time.sleep(0.05)
        raise ViewerError(f"the page at {self.url} was not opened by the browser within {timeout:g} s")


def _model_name(model: str) -> str:
    return {"two_link": "two-link arms", "three_link": "three-link arms", "urdf": "URDF arms"}.get(model, model)


# ------------------------------------------------------------------------------------------------ headless
def find_chromium() -> str:
    """The Chromium to use: ``CFTLAB_CHROMIUM``, else chromium / chromium-browser / google-chrome on PATH."""
    env = os.environ.get("CFTLAB_CHROMIUM")
    if env:
        p = shutil.which(env) or (env if Path(env).is_file() else None)
        if p is None:
            raise ViewerError(f"CFTLAB_CHROMIUM = {env!r}: no such program")
        return p
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome"):
        p = shutil.which(name)
        if p:
            return p
    raise ViewerError("--screenshot needs a Chromium browser: none on PATH (Debian: apt-get install chromium; or "
                      "set CFTLAB_CHROMIUM to its path)")


class HeadlessBrowser:
    """Headless Chromium driven over the DevTools protocol (a websocket; no driver binary): open a page, run
    JavaScript, click, take screenshots. Its profile is a new empty directory, removed on :meth:`close`."""

    def __init__(self, width: int = 1280, height: int = 800, binary: str | None = None,
                 timeout: float | None = None) -> None:
        self.width, self.height = int(width), int(height)
        self.binary = binary or find_chromium()
        self.timeout = browser_timeout() if timeout is None else timeout
        self.proc: subprocess.Popen[str] | None = None
        self.profile = ""
        self._ws: Any = None
        self._id = 0
        self._stderr: list[str] = []

    def __enter__(self) -> HeadlessBrowser:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> HeadlessBrowser:
        from websockets.sync.client import connect

        self.profile = tempfile.mkdtemp(prefix="cftlab-chromium-")
        cmd = [self.binary, *BROWSER_FLAGS, f"--user-data-dir={self.profile}", "--remote-debugging-port=0",
               "--remote-debugging-address=127.0.0.1", f"--window-size={self.width},{self.height}", "about:blank"]
        try:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                         stderr=subprocess.PIPE, text=True, start_new_session=True)
        except OSError as exc:
            self.close()
            raise ViewerError(f"cannot start the browser {self.binary!r} ({exc.strerror or exc})") from None
        found: list[str] = []
        ready = threading.Event()

        def drain() -> None:
            assert self.proc is not None and self.proc.stderr is not None
            for line in self.proc.stderr:
                self._stderr.append(line.rstrip())
                del self._stderr[:-40]
                m = re.search(r"DevTools listening on (ws://\S+)", line)
                if m and not found:
                    found.append(m.group(1))
                    ready.set()
            ready.set()

        threading.Thread(target=drain, name="cftlab-chromium-stderr", daemon=True).start()
        if not ready.wait(self.timeout) or not found:
            last = next((ln for ln in reversed(self._stderr) if ln.strip()), "no output")
            self.close()
            raise ViewerError(f"the browser {self.binary!r} did not start its DevTools endpoint ({last[:200]})")
        port = int(re.search(r":(\d+)/", found[0]).group(1))  # type: ignore[union-attr]
        page = None
        end = time.monotonic() + self.timeout
        while page is None and time.monotonic() < end:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=self.timeout) as r:
                page = next((t for t in json.load(r) if t.get("type") == "page"), None)
            if page is None:
                time.sleep(0.1)
        if page is None:
            self.close()
            raise ViewerError("the browser opened no page")
        self._ws = connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=self.timeout)
        self.call("Emulation.setDeviceMetricsOverride", width=self.width, height=self.height, deviceScaleFactor=1,
                  mobile=False)
        self.call("Page.enable")
        return self

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        """One DevTools command; its result (:class:`ViewerError` on a protocol error)."""
        self._id += 1
        cid = self._id
        self._ws.send(json.dumps({"id": cid, "method": method, "params": params}))
        end = time.monotonic() + self.timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise ViewerError(f"the browser did not answer {method} within {self.timeout:g} s")
            msg = json.loads(self._ws.recv(timeout=left))
            if msg.get("id") == cid:
                if "error" in msg:
                    raise ViewerError(f"the browser refused {method}: {msg['error'].get('message')}")
                return msg.get("result", {})

    def open(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def evaluate(self, expression: str, await_promise: bool = False) -> Any:
        """The value of a JavaScript expression in the page."""
        r = self.call("Runtime.evaluate", expression=expression, awaitPromise=await_promise, returnByValue=True)
        if "exceptionDetails" in r:
            raise ViewerError(f"the page's script failed: {r['exceptionDetails'].get('text', '')}")
        return r.get("result", {}).get("value")

    def frames(self, n: int = 2) -> None:
        """Wait until the page has drawn ``n`` more animation frames."""
        self.evaluate(f"new Promise(r => {{ let k = {int(n)}; const f = () => (--k > 0 ? requestAnimationFrame(f) : "
                      "r(1)); requestAnimationFrame(f); })", await_promise=True)

    def click(self, x: float, y: float) -> None:
        """A left click at page coordinates (x, y): mouse moved, pressed and released, as a user's."""
        for kind, extra in (("mouseMoved", {}), ("mousePressed", {"button": "left", "clickCount": 1}),
                            ("mouseReleased", {"button": "left", "clickCount": 1})):
            self.call("Input.dispatchMouseEvent", type=kind, x=float(x), y=float(y), **extra)

    def screenshot(self) -> bytes:
        """The page as PNG bytes."""
        return base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])

    def close(self) -> None:
        if self._ws is not None:
            with contextlib.suppress(Exception):
                self._ws.send(json.dumps({"id": self._id + 1, "method": "Browser.close"}))
            with contextlib.suppress(Exception):
                self._ws.close()
            self._ws = None
        if self.proc is not None:
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, 15)
                try:
                    self.proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    with contextlib.suppress(ProcessLookupError):
                        os.killpg(self.proc.pid, 9)
                    self.proc.wait()
            self.proc = None
        if self.profile:
            shutil.rmtree(self.profile, ignore_errors=True)
            self.profile = ""


HIDE_NOTICES = ("(() => { const s = document.createElement('style'); s.textContent = "
                "'.mantine-Notifications-root { display: none !important; }'; document.head.appendChild(s); "
                "return 1; })()")


def draw_in(browser: HeadlessBrowser, viewer: Viewer) -> None:
    """Open the viewer's page in ``browser`` and wait until its scene is drawn."""
    browser.open(viewer.url)
    client = viewer.wait_for_client(browser.timeout)
    # a render of the client's canvas, sent back over the websocket: every scene message before it has been
    # applied and drawn (messages are handled in order)
    client.get_render(64, 64, timeout=browser.timeout)
    browser.evaluate(HIDE_NOTICES)
    browser.frames(3)


def screenshot(data: SceneData, out: Path, t: float | None = None, width: int = 1280, height: int = 800,
               write: Callable[[Path, bytes], None] | None = None) -> bytes:
    """Render the page at one time in headless Chromium (a server on a free loopback port for the occasion).

    Parameters
    ----------
    data : SceneData
        From :func:`scene_data`.
    out : Path
        The PNG file to write.
    t : float, optional
        Time shown (s); default the start.
    width, height : int
        Page size in pixels.
    write : callable, optional
        ``write(out, png)`` instead of writing the file directly (the command line writes atomically).

    Returns
    -------
    bytes
        The PNG.
    """
    binary = find_chromium()
    with Viewer(data, "127.0.0.1", 0) as v:
        if t is not None:
            v.set_time(t)
        with HeadlessBrowser(width, height, binary) as b:
            draw_in(b, v)
            png = b.screenshot()
    if write is not None:
        write(out, png)
    else:
        out.write_bytes(png)
    return png


def serve(data: SceneData, host: str = "127.0.0.1", port: int = 8080, t: float | None = None,
          announce: Callable[[str], None] = print) -> None:
    """Serve the scene until Ctrl-C (or SIGTERM); the port is released when this returns.

    Parameters
    ----------
    data : SceneData
        From :func:`scene_data`.
    host, port : str, int
        Where to listen (port 0: a free one). :class:`ViewerError` when the port is taken or the host is not an
        address of this machine.
    t : float, optional
        Time shown first (s).
    announce : callable
        Called with the page's address once the server listens.
    """
    import signal

    v = Viewer(data, host, port).start()
    old: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        def on_signal(signum: int, frame: Any) -> None:
            raise KeyboardInterrupt

        # SIGINT too: a shell starting the command in the background (`cftlab view ... &` in a script) passes it
        # on ignored, and Ctrl-C / kill -INT must still stop the server
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, on_signal)
    try:
        if t is not None:
            v.set_time(t)
        announce(v.url)
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        v.close()
        for sig, handler in old.items():
            signal.signal(sig, handler)
