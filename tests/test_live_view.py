"""The live Meshcat view of a walk (issue 19): drawn while it simulates, paced, state not history.

The late-join tests connect to the Meshcat server after (or while) a walk is drawn, as a
browser would: a bare websocket client counts and decodes what the server sends, and headless
Chromium (skipped, saying so, where it is not installed) checks that the page's three.js scene
holds the robot's meshes.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from browser import MESHES_UNDER, Browser, chromium_exe, join_scene, meshes_under

from pinwalk.errors import ParameterError
from pinwalk.gait import walk
from pinwalk.output.viewer import (
    HIDDEN_SCALE,
    LiveViewer,
    LiveWalkView,
    ViewerUnavailable,
    check_realtime_factor,
)
from pinwalk.studies.runner import StopOnInterrupt, WalkSpec, prepare, walk_and_write


@pytest.fixture(scope="module")
def viewer():
    try:
        v = LiveViewer(timeout_s=10.0)
    except ViewerUnavailable as exc:  # pragma: no cover - depends on the machine
        pytest.skip(f"no Meshcat server could be started: {exc}")
    with v:
        yield v


# ------------------------------------------------------------------ the walking loop's hook
def _torso_walk(**kw):
    spec = WalkSpec(plant="torso", stabilizer="s2", steps=4, push_ratio=0.5, push_step=2)
    plant, stab, init, push = prepare(spec)
    return walk(plant, stab, init, 4, push, **kw)


def test_observer_sees_every_tick_and_does_not_change_the_walk():
    plain = _torso_walk()
    calls, plants = [], set()

    def observer(tick, plant):
        calls.append(tick[:3])
        plants.add(id(plant))

    seen = _torso_walk(observer=observer)
    for k, v in plain.signals.items():
        np.testing.assert_array_equal(seen.signals[k], v, err_msg=k)
    # once after the reset, then after every tick, with the logged t, i, t_i; and the plant
    assert len(calls) == len(plain.signals["t"]) and len(plants) == 1
    t, i, t_i = (np.array(c) for c in zip(*calls, strict=True))
    np.testing.assert_array_equal(t, plain.signals["t"])
    np.testing.assert_array_equal(i, plain.signals["step"])
    np.testing.assert_array_equal(t_i, plain.signals["t_i"])
    assert not seen.interrupted and not plain.interrupted


def test_observer_returning_true_stops_the_walk_after_that_tick():
    res = _torso_walk(observer=lambda tick, plant: tick[0] >= 0.5, stop_s=1.0)
    t = res.signals["t"]
    assert res.interrupted and not res.fell and res.fall_reason is None
    assert t[-1] >= 0.5 and t[-2] < 0.5  # the first tick at or after 0.5 s is the last
    assert res.summary()["interrupted"] is True
    assert not res.steps[-1].complete


def _live_walk(viewer, plant="robot", steps=2, **kw):
    spec = WalkSpec(plant=plant, stabilizer="s4", steps=steps)
    plant_, stab, init, push = prepare(spec)
    view = LiveWalkView(viewer, plant_, init, stab.omega, push=push, n_steps=steps, **kw)
    res = walk(plant_, stab, init, steps, push, observer=view)
    view.finish(res, plant_)
    assert viewer.flush(30.0), "the sender did not drain its queue"
    return res, view, plant_


def _by_path(cmds, kind):
    out = {}
    for c in cmds:
        if c["type"] == kind:
            out.setdefault(c["path"], []).append(c)
    return out


def test_late_join_receives_the_current_state_not_a_history(viewer):
    res, view, plant = _live_walk(viewer, steps=2, realtime_factor=math.inf)
    assert not res.fell and view.frames >= 2
    cmds, _ = join_scene(viewer.url)
    objects, transforms = _by_path(cmds, "set_object"), _by_path(cmds, "set_transform")
    props = [c for c in cmds if c["type"] == "set_property"]
    # the robot's meshes are there, each with one transform: the pose of the last frame
    robot = view.scene.robot
    names = view.scene.robot_node_paths()
    assert len(names) == len(robot.visual_model.geometryObjects)
    for name in names:
        assert len(objects["/meshcat/" + name]) == 1
        assert len(transforms["/meshcat/" + name]) == 1
    # state, not history: one transform per node, no per-frame property at all (only the
    # camera, Meshcat's grid and axes, and the robot's materials, set once)
    assert all(len(v) == 1 for v in transforms.values())
    assert all(len(v) == 1 for v in objects.values())
    assert len(props) <= 4 + len(names), [p["path"] for p in props]
    # two taken footholds at the start, then one taken and one planned per completed step
    assert sum("/steps/taken" in p for p in objects) == 2 + len(res.completed_steps)
    assert sum("/steps/planned" in p for p in objects) == len(res.completed_steps)
    # the robot first: its objects come before every marker and footstep, so a browser
    # joining a long walk draws it before it parses the footsteps (their number grows)
    order = [c["path"] for c in cmds if c["type"] == "set_object"]
    n_robot = len(names)
    assert sorted(order[:n_robot]) == sorted("/meshcat/" + n for n in names), order[:n_robot + 2]


def test_late_join_message_count_does_not_grow_with_the_walk(viewer):
    _live_walk(viewer, plant="swm", steps=2, realtime_factor=4.0)
    n2 = len(join_scene(viewer.url)[0])
    res, view, _ = _live_walk(viewer, plant="swm", steps=8, realtime_factor=4.0)
    n8 = len(join_scene(viewer.url)[0])
    # 3.2 s at 4x real time, 30 frames/s: ~100 frames of ~8 moving nodes each
    assert view.frames >= 20
    # six more steps add their footsteps (one taken plate and one planned outline each, an
    # object and a transform apiece): 4 commands a step, nothing per frame
    assert n8 - n2 <= 4 * 6 + 4, (n2, n8)


def test_the_last_frame_is_what_a_late_browser_gets(viewer):
    import pinocchio as pin

    res, view, plant = _live_walk(viewer, steps=2, realtime_factor=math.inf)
    cmds, _ = join_scene(viewer.url)
    transforms = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in cmds
                  if c["type"] == "set_transform"}
    robot = view.scene.robot
    data, gdata = robot.model.createData(), robot.visual_model.createData()
    pin.forwardKinematics(robot.model, data, plant.sim.q)
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, gdata)
    for k, name in enumerate(view.scene.robot_node_paths()):
        # the same float64 products, sent as float64: equal to rounding
        np.testing.assert_allclose(transforms["/meshcat/" + name], gdata.oMg[k].homogeneous,
                                   rtol=0, atol=1e-12)


def test_real_time_pacing_is_never_faster_than_real_time(viewer):
    fps = 30.0
    t0 = time.perf_counter()
    res, view, _ = _live_walk(viewer, plant="swm", steps=3, realtime_factor=1.0, fps=fps)
    wall = time.perf_counter() - t0
    sim = float(res.signals["t"][-1])
    # frames are due every 1/fps of simulated time and none is drawn before its wall time:
    # the walk takes at least its simulated time, less the last frame's period
    assert wall >= sim - 1.0 / fps
    assert view.frames + view.skipped <= sim * fps + 2
    assert view.frames >= 1


def test_push_arrow_shows_during_the_pulse_only(viewer):
    import umsgpack

    spec = WalkSpec(plant="torso", stabilizer="s2", steps=3, push_ratio=0.5, push_step=2)
    plant, stab, init, push = prepare(spec)
    # paced at half real time: a frame every 1/60 s simulated = 33 ms of wall time, so that
    # none is late (drawing takes a few ms)
    fps = 60.0
    view = LiveWalkView(viewer, plant, init, stab.omega, push=push, realtime_factor=0.5,
                        fps=fps, push_hold_s=0.2)
    seen = []
    draw = view.draw

    def spy(t, *a):
        draw(t, *a)
        M = umsgpack.unpackb(viewer._last["/meshcat/world/pinwalk/push"])["matrix"]
        seen.append((t, abs(M[0]) > 10 * HIDDEN_SCALE))  # the arrow's x-axis scale

    view.draw = spy
    res = walk(plant, stab, init, 3, push, observer=view)
    t_push = res.steps[1].t_start_s + push.t_start_s  # step 2's local push start
    shown = [t for t, on in seen if on]
    assert shown, "the push arrow was never shown"
    # shown from the pulse's start to the hold after its end (0.25 s), hidden before and after;
    # a frame may be late or skipped on a loaded machine: three frames of slack
    slack = 3.0 / fps
    assert t_push - 1e-9 <= min(shown) <= t_push + slack
    assert t_push + push.duration_s + 0.2 - slack <= max(shown)
    assert max(shown) <= t_push + push.duration_s + 0.2 + 1e-9
    assert any(t < min(shown) for t, _ in seen) and any(t > max(shown) for t, _ in seen)


def test_observer_stop_interrupts_the_walk_and_keeps_what_ran(tmp_path):
    # 10000 steps of the torso walker take minutes: Ctrl-C comes long before the end
    spec = WalkSpec(plant="torso", stabilizer="s4", steps=10000)

    def ctrl_c():
        time.sleep(0.3)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=ctrl_c, daemon=True).start()
    wr, files, _, view = walk_and_write(spec, tmp_path, viz="none", info=sys.stderr)
    assert wr.result.interrupted and not wr.result.fell and view is None
    assert 1 <= len(wr.result.steps) < 10000
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["interrupted"] is True
    assert (tmp_path / "log.npz").is_file() and (tmp_path / "phase_plane.png").is_file()


def test_stop_on_interrupt_outside_the_main_thread_does_nothing():
    box = {}

    def run():
        with StopOnInterrupt() as stop:
            box["stop"] = stop()

    th = threading.Thread(target=run)
    th.start()
    th.join()
    assert box["stop"] is False


@pytest.mark.parametrize("factor, expected", [(0, math.inf), (math.inf, math.inf), (1, 1.0),
                                              (100, 100.0)])
def test_realtime_factor_range(factor, expected):
    assert check_realtime_factor(factor) == expected


@pytest.mark.parametrize("factor", [-1.0, 101.0, math.nan])
def test_realtime_factor_out_of_range_names_the_range(factor):
    with pytest.raises(ParameterError, match=r"\(0, 100\]"):
        check_realtime_factor(factor)


@pytest.mark.slow
def test_cli_prints_the_url_before_the_walk_and_writes_summary_last(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.Popen([sys.executable, "-m", "pinwalk.cli", "walk", "--plant", "swm",
                          "--steps", "4", "--viz", "live", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        first = p.stdout.readline()
        if "live viewer unavailable" in first:  # pragma: no cover - depends on the machine
            pytest.skip(first.strip())
        assert first.startswith("Meshcat live view: http"), first
        # 4 steps at 1x real time last 1.6 s: nothing is written yet
        assert not (out / "summary.json").exists() and not (out / "log.npz").exists()
        rest, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert "live view:" in rest and (out / "summary.json").is_file()
    files = sorted(out.iterdir(), key=lambda f: f.stat().st_mtime_ns)
    assert files[-1].name == "summary.json"


# ------------------------------------------------------------------ headless Chromium
def test_browser_joining_late_draws_the_robot(viewer, tmp_path):
    exe = chromium_exe()
    if exe is None:
        pytest.skip("chromium not installed: `apt-get install -y chromium` (Debian) to run the "
                    "headless late-join test of the live view")
    res, view, _ = _live_walk(viewer, steps=2, realtime_factor=math.inf)
    with Browser(exe) as b:
        b.open(viewer.url)
        b.wait_for("typeof viewer !== 'undefined' && viewer.scene_tree.children.meshcat "
                   "!== undefined", 60)
        # the server sends the scene at once; give the page a second to parse it
        n = len(view.scene.robot_node_paths())
        b.wait_for(f"({MESHES_UNDER % json.dumps(['meshcat', 'world', 'robot'])}) === {n}", 10)
        assert meshes_under(b, "world", "robot") == len(view.scene.robot_node_paths())
        from PIL import Image

        img = np.asarray(Image.open(b.screenshot(tmp_path / "late.png")).convert("L"),
                         dtype=float)
    assert img.std() > 20.0, "blank canvas: nothing rendered"
