"""The Meshcat replay (issue 7): a self-contained, deterministic HTML that renders offline.

The browser test opens ``replay.html`` from ``file://`` in headless Chromium (software GL),
takes two screenshots at different virtual times and checks that something is drawn and that
it moves. It is skipped, saying so, where Chromium is not installed.
"""

from __future__ import annotations

import base64
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
import umsgpack

from pinwalk.gait import walk
from pinwalk.multibody.model import load_robot
from pinwalk.output.viewer import LiveViewer, ReplayFrames, ViewerUnavailable, write_replay_html
from pinwalk.params import PushSpec
from pinwalk.plants.torso import TorsoWalker
from pinwalk.stabilizers import make_stabilizer
from pinwalk.studies.scenarios import benchmark_initial_state

CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
    "--no-first-run", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--hide-scrollbars", "--window-size=640,360",
)


@pytest.fixture(scope="module")
def torso_walk():
    init = benchmark_initial_state("s2", physical=True)
    res = walk(TorsoWalker(), make_stabilizer("s2"), init, n_steps=6,
               push=PushSpec(ratio=0.5, step=3))
    assert not res.fell
    return res, init


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def robot_motion(robot, duration_s: float = 1.0):
    """Standing -> walking posture blend with the base drifting forward, 1 kHz."""
    t = np.arange(0.0, duration_s + 1e-12, 1e-3)
    s = 0.5 - 0.5 * np.cos(2 * np.pi * t / duration_s)
    q = (1 - s)[:, None] * robot.q_standing + s[:, None] * robot.q_walking
    q[:, robot.idx_q["base_x"]] += 0.5 * t
    push = np.zeros((len(t), 2))
    push[400:450] = (150.0, 0.0)
    return ReplayFrames.from_robot_log(robot, t, q, cop=0.5 * t, dcm=0.5 * t + 0.1,
                                       footsteps_planned=[0.25], footsteps_taken=[-0.25, 0.25],
                                       push_force=push)


def _commands(html: str) -> list[dict]:
    return [umsgpack.unpackb(base64.b64decode(c)) for c in re.findall(r'_b64\("([^"]+)"\)', html)]


def _assert_self_contained(html: str) -> None:
    assert "<script src=" not in html.replace(" ", "")
    assert '<script src="http' not in html
    assert "fetch(" not in html.split("</script>", 1)[1]  # commands are decoded inline
    assert "MeshCat.Viewer" in html


# ------------------------------------------------------------------ HTML content
def test_point_mass_replay_is_self_contained_and_deterministic(torso_walk, tmp_path):
    res, init = torso_walk
    frames = ReplayFrames.from_walk(res, z0=init.z_swing)
    a = write_replay_html(tmp_path / "a" / "replay.html", frames)
    b = write_replay_html(tmp_path / "b.html", ReplayFrames.from_walk(res, z0=init.z_swing))
    html = a.read_text()
    _assert_self_contained(html)
    assert a.read_bytes() == b.read_bytes(), "same input must give the same bytes"
    cmds = _commands(html)
    assert cmds[-1]["type"] == "set_animation", "the animation comes after its objects"
    assert cmds[-1]["options"]["repetitions"] == float("inf"), "loops forever"
    paths = {c["path"] for c in cmds if c["type"] == "set_object"}
    for marker in ("body", "leg0", "leg1", "com", "cop", "dcm", "push/shaft"):
        assert f"/meshcat/world/pinwalk/{marker}" in paths
    assert sum("/steps/taken" in p for p in paths) == 8  # z_0 .. z_7
    # one planned foothold per completed step: z_i + L_i as planned at its touchdown
    assert sum("/steps/planned" in p for p in paths) == len(res.completed_steps) == 6


def test_animation_is_subsampled_to_30_fps(torso_walk, tmp_path):
    res, init = torso_walk
    frames = ReplayFrames.from_walk(res, z0=init.z_swing)
    html = write_replay_html(tmp_path / "r.html", frames, fps=30.0).read_text()
    anim = _commands(html)[-1]["animations"]
    com = next(a for a in anim if a["path"].endswith("/com"))
    keys = com["clip"]["tracks"][0]["keys"]
    duration = float(frames.t[-1] - frames.t[0])
    assert com["clip"]["fps"] == 30.0
    assert len(keys) == round(duration * 30) + 1  # 1 kHz log -> 30 keys per second
    # the camera follows: the world root moves opposite to the CoM
    world = next(a for a in anim if a["path"] == "/meshcat/world")
    x0 = world["clip"]["tracks"][0]["keys"][0]["value"][0]
    x1 = world["clip"]["tracks"][0]["keys"][-1]["value"][0]
    assert x1 < x0 - 1.0
    # the push arrow is shown only around the push
    push = next(a for a in anim if a["path"].endswith("/push"))
    vis = next(t for t in push["clip"]["tracks"] if t["name"] == ".visible")["keys"]
    shown = [k["time"] / 30.0 for k in vis if k["value"]]
    t_push = frames.t[np.linalg.norm(frames.push_force, axis=1) > 0]
    assert shown and t_push[0] - 1 / 30 <= shown[0] and shown[-1] <= t_push[-1] + 0.2 + 1e-9


def test_robot_replay_is_self_contained(robot, tmp_path):
    p = write_replay_html(tmp_path / "robot.html", robot_motion(robot))
    html = p.read_text()
    _assert_self_contained(html)
    paths = {c["path"] for c in _commands(html) if c["type"] == "set_object"}
    for g in robot.visual_model.geometryObjects:
        assert f"/meshcat/world/robot/visuals/{g.name}" in paths


def test_frames_reject_bad_shapes(robot):
    t = np.arange(5) * 1e-3
    with pytest.raises(ValueError, match="com must have shape"):
        ReplayFrames(t=t, com=np.zeros((4, 3)))
    with pytest.raises(ValueError, match="needs the robot"):
        ReplayFrames(t=t, q=np.zeros((5, 9)))
    with pytest.raises(ValueError, match="non-decreasing"):
        ReplayFrames(t=t[::-1], com=np.zeros((5, 3)))
    with pytest.raises(ValueError, match="nq"):
        ReplayFrames(t=t, q=np.zeros((5, 3)), robot=robot)


# ------------------------------------------------------------------ live viewer
def test_live_viewer_without_server_raises_named_error():
    with pytest.raises(ViewerUnavailable, match="no Meshcat server answered"):
        LiveViewer("tcp://127.0.0.1:6997", timeout_s=0.3)


def test_live_viewer_shows_recorded_frames_as_state(robot, capsys):
    from browser import join_scene

    try:
        viewer = LiveViewer(timeout_s=10.0)
    except ViewerUnavailable as exc:  # pragma: no cover - depends on the machine
        pytest.skip(f"no Meshcat server could be started: {exc}")
    with viewer:
        assert viewer.url.startswith("http")
        assert capsys.readouterr().out == "", "Meshcat's own URL print would break --json"
        frames = robot_motion(robot, 0.5)
        for k in range(0, 501, 10):
            viewer.show(frames, k)
        assert viewer.flush(30.0)
        cmds, _ = join_scene(viewer.url)
    # the server holds the scene: each robot geometry once, with one (the last) transform
    for g in robot.visual_model.geometryObjects:
        path = f"/meshcat/world/robot/visuals/{g.name}"
        assert [c["type"] for c in cmds if c["path"] == path].count("set_object") == 1
        assert [c["type"] for c in cmds if c["path"] == path].count("set_transform") == 1
    # 51 frames, but no per-frame history: far fewer commands than frames x nodes
    assert len(cmds) < 100


# ------------------------------------------------------------------ rendering
def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        exe = shutil.which(name)
        if exe:
            return exe
    pytest.skip("chromium not installed: `apt-get install -y chromium` (Debian) to run the "
                "headless rendering test of replay.html")


def _screenshot(exe: str, html: Path, virtual_ms: int, out: Path):
    from PIL import Image

    with tempfile.TemporaryDirectory() as profile:
        cmd = [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
               f"--virtual-time-budget={virtual_ms}", f"--screenshot={out}",
               html.resolve().as_uri()]
        subprocess.run(cmd, capture_output=True, timeout=60, check=False)
    assert out.is_file(), f"chromium wrote no screenshot: {' '.join(cmd)}"
    return np.asarray(Image.open(out).convert("L"), dtype=float)


@pytest.mark.parametrize("kind", ["point_mass", "robot"])
def test_replay_renders_and_animates_in_headless_chromium(kind, torso_walk, robot, tmp_path):
    exe = _chromium()
    if kind == "point_mass":
        res, init = torso_walk
        frames = ReplayFrames.from_walk(res, z0=init.z_swing)
    else:
        frames = robot_motion(robot, 1.5)
    html = write_replay_html(tmp_path / "replay.html", frames)
    a = _screenshot(exe, html, 300, tmp_path / "a.png")
    b = _screenshot(exe, html, 900, tmp_path / "b.png")
    assert a.std() > 20.0 and b.std() > 20.0, "blank canvas: nothing rendered"
    # the scene is more than sky and ground: rows through the robot have detail
    assert np.abs(a - b).mean() > 0.5, "the two frames are identical: no animation"
    assert (np.abs(a - b) > 40).sum() > 200
