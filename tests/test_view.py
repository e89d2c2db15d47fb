"""``cftlab view``: the scene it computes, the page in a real headless Chromium (it draws; the slider moves the
arms), the server's bounds (what it serves, Ctrl-C, its port) and its one-line errors with their exit codes.

References: the planar arms' drawn poses against MuJoCo's kinematics of the same arm written as MJCF (whose
dynamics match cftlab's to 1e-15, tests/test_mujoco_oracle.py: the drawing uses the angle convention of the
dynamics); the URDF arms' against their forward kinematics (checked against Pinocchio in tests/test_urdf.py);
the page against what Chromium draws. Chromium is Debian's (``.ci/run`` installs it); the tests are never
skipped. No time limit here is tight: each is a hang limit (``CFTLAB_BROWSER_TIMEOUT``, 300 s per browser step).
"""

from __future__ import annotations

import io
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import mujoco
import numpy as np
import pytest
from PIL import Image

import cftlab as cft
from cftlab import view
from cftlab.results import Result

from .clitools import SCRIPT, cli
from .test_mujoco_oracle import planar_mjcf

HANG = 600.0   # seconds: a limit for a hung process, not a bound a slow machine could reach

pytestmark = pytest.mark.xdist_group("view")


@pytest.fixture(scope="module")
def result_path(tmp_path_factory) -> Path:
    """The paper scenario for 1 s with two events (an edge dropped on [0.3, 0.6) s, an actuator fault at 0.5 s)."""
    sc = cft.load_scenario("paper", {"simulation.t_end": 1.0, "events": [
        {"kind": "edge_drop", "edge": [2, 3], "interval": [0.3, 0.6]},
        {"kind": "actuator", "robots": [5], "joints": [1], "effectiveness": 0.5, "t": 0.5}]})
    path = tmp_path_factory.mktemp("view") / "result.nc"
    cft.simulate(sc, seed=0, progress=False).save(path)
    return path


@pytest.fixture(scope="module")
def data(result_path) -> view.SceneData:
    return view.scene_data(Result.load(result_path, lazy=True))


def png(data: bytes) -> np.ndarray:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB")).astype(int)


def canvas(img: np.ndarray) -> np.ndarray:
    """The 3-D canvas: the page left of the control panel (fixed at the right, under 340 px wide)."""
    return img[:, : img.shape[1] - 340]


def cluster_pixels(img: np.ndarray) -> dict[str, int]:
    """How many pixels of the canvas are clearly blue, orange and green (the first three clusters' tab10 hues,
    shaded)."""
    c = canvas(img)
    r, g, b = c[..., 0], c[..., 1], c[..., 2]
    return {"blue": int(((b > r + 50) & (b > g + 10)).sum()),
            "orange": int(((r > b + 90) & (g > b + 30) & (r > g + 30)).sum()),
            "green": int(((g > r + 40) & (g > b + 40)).sum())}


# ------------------------------------------------------------------------------------------------- the scene
def test_scene_of_a_result(data, result_path):
    ds = Result.load(result_path).ds
    assert data.title == "paper" and data.model == "two_link" and len(data.robots) == 10
    np.testing.assert_array_equal(data.times, ds["time"].values)
    k = [list(ds["leader"].values).index(c) for c in ds["cluster"].values]
    np.testing.assert_allclose(data.slot, ds["x0"].values[:, k] + ds["offsets"].values[None], rtol=0, atol=1e-6)
    np.testing.assert_allclose(data.estimate, ds["xhat"].values + ds["offsets"].values[None], rtol=0, atol=1e-6)
    np.testing.assert_allclose(data.max_e, np.abs(ds["e"].values).max(axis=(1, 2)), rtol=1e-6)
    # colour by cluster: one colour per cluster, distinct between clusters
    cols = {tuple(c) for c in data.colors}
    assert len(cols) == 3
    for c in np.unique(data.cluster_of):
        assert len({tuple(x) for x in data.colors[data.cluster_of == c]}) == 1
    # the events, numbered as in the scenario (index_base 1)
    assert [(a, lab.split(":")[0]) for a, _, lab in data.events] == [(0.3, "E1"), (0.5, "E2")]
    assert data.events[0][1] == pytest.approx(0.6) and "edge_drop 2->3" in data.events[0][2]
    # every arm stands on its own base; the paths hold every robot
    assert len({tuple(b) for b in data.bases.round(6)}) == 10
    assert data.paths["slots"].shape[1:] == (10, 3) and data.paths["leaders"].shape[1:] == (3, 3)
    assert data.frame(0.504) == 50 and data.frame(-1.0) == 0 and data.frame(5.0) == len(data.times) - 1


def test_long_runs_are_thinned_to_the_slider(result_path):
    d = view.scene_data(Result.load(result_path, lazy=True), max_frames=30)
    assert len(d.times) <= 31 and d.times[0] == 0.0 and d.times[-1] == pytest.approx(1.0)


def test_a_stopped_run_is_viewed_up_to_its_last_state(result_path, tmp_path):
    from cftlab.results import write_netcdf

    ds = Result.load(result_path).ds.copy(deep=True)
    ds["q"][ds["time"] > 0.6] = np.nan             # a diverged run's record: NaN after its last finite state
    ds.attrs.update(status="diverged", last_time=0.7)
    write_netcdf(ds, tmp_path / "partial.nc")
    d = view.scene_data(Result.load(tmp_path / "partial.nc"))
    assert d.times[-1] == pytest.approx(0.6) and np.isfinite(d.q).all()
    assert d.slot.shape == d.q.shape and d.estimate.shape == d.q.shape and len(d.max_e) == len(d.times)


@pytest.mark.parametrize("links", [2, 3])
def test_planar_poses_match_mujoco(links):
    """The drawn links are where MuJoCo puts the same arm: the body frames and the tip, random angles."""
    from cftlab.model.robots.three_link import default_parameters
    from cftlab.model.robots.two_link import paper_parameters

    p = paper_parameters("true", 4) if links == 2 else default_parameters("true", 4)
    inertia = [p[f"m{k}"] * p[f"l{k}"] ** 2 / 3.0 for k in range(1, links + 1)]
    m = mujoco.MjModel.from_xml_string(planar_mjcf(p, links, inertia, 9.8))
    d = mujoco.MjData(m)
    arms = view.PlanarArms(np.stack([p[f"l{k}"] for k in range(1, links + 1)], axis=1))
    rng = np.random.default_rng(links)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, (4, links))
        d.qpos[:] = q.reshape(-1)
        mujoco.mj_kinematics(m, d)
        poses = arms.poses(q, np.arange(4))
        tips = arms.tip(q, np.arange(4))
        for i in range(4):
            base = np.array([0.0, 2.0 * i, 0.0])
            for k in range(links):
                b = m.body(f"r{i}_l{k + 1}").id
                np.testing.assert_allclose(poses[i, k, :3, 3] + base, d.xpos[b], atol=1e-12)
                np.testing.assert_allclose(poses[i, k, :3, :3], d.xmat[b].reshape(3, 3), atol=1e-12)
            last = m.body(f"r{i}_l{links}").id
            tip = d.xpos[last] + d.xmat[last].reshape(3, 3) @ [p[f"l{links}"][i], 0.0, 0.0]
            np.testing.assert_allclose(tips[i] + base, tip, atol=1e-12)


def test_urdf_arms_use_the_forward_kinematics_and_the_urdf_meshes():
    from cftlab.config import load_scenario

    sc = load_scenario("panda")
    robot = cft.robots.from_urdf(sc.robots.true.urdf, sc.robots.true.joints, locked=sc.robots.true.locked)
    arms = view.UrdfArms(robot, sc.robots.true)
    q = np.random.default_rng(0).uniform(-1, 1, (5, 7))
    np.testing.assert_array_equal(arms.poses(q, np.zeros(5, int)), robot.forward_kinematics(q))
    T = robot.forward_kinematics(q)[:, 6]
    np.testing.assert_allclose(arms.tip(q, np.zeros(5, int)), T[:, :3, :3] @ arms.tip_offset + T[:, :3, 3])
    solid, ghost = arms.parts()
    # the solid arms: the URDF's visual (COLLADA) meshes, one part per body; the ghosts: its collision meshes
    assert sorted(p.body for p in solid) == [-1, 0, 1, 2, 3, 4, 5, 6]
    assert sum(len(p.faces) for p in solid) > 20 * sum(len(p.faces) for p in ghost)
    assert all(p.faces.max() < len(p.vertices) for p in solid + ghost)
    # the hand (on the last body) is where the tip is: within 0.25 m of the last joint
    assert 0.0 < np.linalg.norm(arms.tip_offset) < 0.25


# ------------------------------------------------------------------------------------------ in the browser
def test_the_page_draws_and_the_slider_moves_the_arms(data):
    with view.Viewer(data, "127.0.0.1", 0) as v, view.HeadlessBrowser(1280, 800) as b:
        view.draw_in(b, v)
        first = png(b.screenshot())
        assert first.shape == (800, 1280, 3)
        assert canvas(first).std() > 10, "the canvas is blank"
        px = cluster_pixels(first)
        assert min(px.values()) > 150, f"not every cluster's colour is drawn: {px}"
        text = b.evaluate("document.body.innerText")
        assert "paper" in text and "time (s)" in text and "E1" in text and "E2" in text   # events on the slider
        before = v.arm_positions()
        j0 = v.j
        # a click on the slider's track, at 80 % of its length, as a user's
        x, y, w, h = b.evaluate("(() => { const r = document.querySelector('.mantine-Slider-root')"
                                ".getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; })()")
        b.click(x + 0.8 * w, y + h / 2)
        end = time.monotonic() + HANG
        while v.j == j0 and time.monotonic() < end:
            time.sleep(0.05)
        assert v.j != j0, "the slider did not move the scene"
        assert abs(v.t - 0.8) < 0.1, v.t
        after = v.arm_positions()
        assert np.abs(after - before).max() > 0.05    # the arms moved (m)
        # the page shows it: the status line names the new time, and the drawn arms moved
        b.frames(3)
        end = time.monotonic() + HANG
        while f"t = {v.data.times[v.j]:.3f} s" not in b.evaluate("document.body.innerText"):
            assert time.monotonic() < end, "the page never showed the new time"
            time.sleep(0.05)
        client = v.wait_for_client(HANG)
        client.get_render(64, 64, timeout=HANG)
        b.frames(3)
        second = png(b.screenshot())
        moved = (np.abs(canvas(second) - canvas(first)).sum(axis=2) > 60).sum()
        assert moved > 500, f"only {moved} pixels of the canvas changed"
        # play, then pause: the time advances while playing (and wraps at the end), stays when paused
        button = ("(() => { const b = [...document.querySelectorAll('button')].find(e => e.innerText.trim() === "
                  "'%s'); const r = b.getBoundingClientRect(); return [r.left + r.width / 2, r.top + r.height / 2];"
                  " })()")
        b.click(*b.evaluate(button % "play"))
        end = time.monotonic() + HANG
        while not v.playing and time.monotonic() < end:
            time.sleep(0.05)
        seen = {v.j}
        while len(seen) < 5 and time.monotonic() < end:
            seen.add(v.j)
            time.sleep(0.02)
        assert len(seen) >= 5, "playing did not move the time"
        end = time.monotonic() + HANG
        while "pause" not in b.evaluate("document.body.innerText") and time.monotonic() < end:
            time.sleep(0.05)
        b.click(*b.evaluate(button % "pause"))
        while v.playing and time.monotonic() < end:
            time.sleep(0.05)
        assert not v.playing
        j = v.j
        time.sleep(0.3)
        assert v.j == j


def test_cli_screenshot(result_path, tmp_path):
    out = tmp_path / "shots" / "frame.png"
    r = cli(["view", str(result_path), "--screenshot", str(out), "--time", "0.5", "--size", "960x600"])
    assert r.code == 0, r.err
    assert f"wrote {out} (960x600, t = 0.5 s" in r.text
    img = png(out.read_bytes())
    assert img.shape == (600, 960, 3) and canvas(img).std() > 10
    assert sorted(p.name for p in out.parent.iterdir()) == ["frame.png"]   # no temporary file left


# ------------------------------------------------------------------------------------------------ the server
def _start(result_path: Path, port: int) -> tuple[subprocess.Popen[str], str, queue.Queue[str], threading.Thread]:
    env = {k: v for k, v in os.environ.items() if k != "CFTLAB_DEBUG"}
    proc = subprocess.Popen([str(SCRIPT), "view", str(result_path), "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    lines: queue.Queue[str] = queue.Queue()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.put(line)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    first = lines.get(timeout=HANG)
    assert first.startswith(f"serving the 3-D view of {result_path} at http://127.0.0.1:{port}/"), first
    return proc, f"http://127.0.0.1:{port}", lines, reader


def _get(url: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=HANG) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


def test_server_serves_the_page_only_and_stops_on_ctrl_c(result_path, tmp_path):
    port = view.free_port()
    proc, url, lines, reader = _start(result_path, port)
    try:
        code, body = _get(url + "/")
        assert code == 200 and b"<html" in body.lower()
        secret = tmp_path / "secret.txt"
        secret.write_text("do not serve me")
        nc = result_path.read_bytes()[:64]
        for path in ["/../../../../etc/passwd", "/%2e%2e/%2e%2e/%2e%2e/etc/passwd", "/..%2f..%2f..%2fetc%2fpasswd",
                     f"/{result_path}", f"/{result_path.name}", f"//{secret}", f"/..{secret}",
                     "/..\\..\\..\\etc\\passwd", "/?file=/etc/passwd", "/index.html/../../../etc/passwd"]:
            req = urllib.request.Request(url + path.replace(" ", "%20"))
            code, body = _get(req.full_url)
            assert b"root:" not in body and b"do not serve me" not in body and nc not in body, path
            assert code in (200, 404), (path, code)
            assert code == 404 or body.lower().startswith(b"<!doctype html"), path   # at most the page itself
        # the port is taken while it runs: a second viewer says so in one line, exit code 2
        r = cli(["view", str(result_path), "--port", str(port)])
        assert r.code == 2
        assert r.one_line_error() == (f"error: --port = {port}: already in use on 127.0.0.1 (another program listens "
                                      "there); choose another --port, or --port 0 for a free one")
        # a page is connected (its websocket open) when Ctrl-C comes
        import viser
        from websockets.sync.client import connect

        page = connect(url.replace("http://", "ws://"), max_size=None, open_timeout=HANG,
                       subprotocols=[f"viser-v{viser.__version__}"])
        page.recv(timeout=HANG)                # the scene starts arriving
    finally:
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=HANG)
    reader.join(timeout=HANG)
    err = proc.stderr.read() if proc.stderr else ""
    rest = "".join(lines.get() for _ in range(lines.qsize()))
    assert rc == 0, err
    assert "stopped; the port is released" in rest and "Traceback" not in err and "error" not in err
    view.check_port("127.0.0.1", port)      # free again: binding it succeeds


def test_share_tunnel_is_disabled(data):
    from viser import _messages

    with view.Viewer(data, "127.0.0.1", 0) as v:
        handlers = v.server._websock_server._incoming_handlers
        assert _messages.ShareUrlRequest not in handlers and _messages.ShareUrlDisconnect not in handlers
        assert v.server.request_share_url() is None
        assert v.server.get_host() == "127.0.0.1"


# ------------------------------------------------------------------------------------------------- errors
def test_errors_are_one_line_with_exit_codes(result_path, tmp_path):
    import xarray as xr

    other = tmp_path / "other.nc"
    xr.Dataset({"x": ("t", np.arange(3.0))}).to_netcdf(other)
    r = str(result_path)
    cases = [
        (["view", str(tmp_path / "missing.nc")], f"result file '{tmp_path / 'missing.nc'}' does not exist"),
        (["view", str(tmp_path)], f"result file '{tmp_path}' is a directory; expected a result.nc file"),
        (["view", str(other)], f"result file '{other}' is not a cftlab result (format attribute None"),
        (["view", r, "--time", "99", "--port", "0"], "--time = 99: outside the run [0, 1] s"),
        (["view", r, "--time", "-0.5"], "--time = -0.5: outside the run [0, 1] s"),
        (["view", r, "--time", "nan"], "--time = nan: expected a finite time in seconds"),
        (["view", r, "--port", "70000"], "--port = 70000: expected a port number 0..65535 (0: a free one)"),
        (["view", r, "--host", "256.1.2.3"], "--host = '256.1.2.3': not an address of this machine"),
        (["view", r, "--screenshot", str(tmp_path / "x.jpg")], f"--screenshot = '{tmp_path / 'x.jpg'}': expected a "
                                                               ".png file name"),
        (["view", r, "--screenshot", str(tmp_path / "x.png"), "--size", "10x10"],
         "--size = '10x10': expected WIDTHxHEIGHT in pixels, each 64..8192"),
    ]
    for args, msg in cases:
        out = cli(args)
        assert out.code == 2, (args, out.err)
        assert out.one_line_error().startswith("error: " + msg), (args, out.err)
    damaged = tmp_path / "damaged.nc"
    damaged.write_bytes(result_path.read_bytes())
    import netCDF4

    with netCDF4.Dataset(damaged, "r+") as nc:
        nc.setncattr("seed", 7)                  # edited after cftlab wrote it: the checksum no longer matches
    out = cli(["view", str(damaged)])
    assert out.code == 2 and "the variables do not match the checksum" in out.one_line_error()
    damaged.unlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.nc"]   # nothing written
    out = cli(["view", r, "--screenshot", str(tmp_path / "x.png")], env={"CFTLAB_CHROMIUM": "/no/such/chromium"})
    assert out.code == 2 and out.one_line_error() == "error: CFTLAB_CHROMIUM = '/no/such/chromium': no such program"


def test_without_the_viewer_extra(result_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "viser", None)    # import viser fails as when it is not installed
    out = cli(["view", str(result_path)])
    assert out.code == 2
    assert out.one_line_error() == 'error: cftlab view needs the viewer extra: pip install "cftlab[viewer]"'


def test_core_install_has_no_viewer_dependency():
    import tomllib

    meta = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    core = " ".join(meta["dependencies"]).lower()
    assert "viser" not in core and "mujoco" not in core and "pycollada" not in core
    extras = meta["optional-dependencies"]
    assert any(x.startswith("viser") for x in extras["viewer"]) and any(x.startswith("mujoco") for x in
                                                                          extras["mujoco"])
    assert json.dumps(extras).count("viser") == 1
