"""Meshcat viewer: a live view while a walk simulates, and a self-contained ``replay.html``.

Two ways to look at a run (DESIGN §6, issues 7 and 19):

* :class:`LiveWalkView` is an observer of :func:`pinwalk.gait.walk` (its ``observer``
  argument): it draws the plant on a :class:`LiveViewer` (a Meshcat server it started or
  attached to) *while the walk simulates*, throttled to a display rate (``fps``, 30 Hz by
  default) and paced at ``realtime_factor`` × real time (``inf`` = as fast as the simulation
  runs). It sends **state, not history**: each node gets one ``set_transform`` per frame, only
  when it changed, and hiding a node is a transform with a vanishing scale, never a
  ``set_property`` (Meshcat's server keeps every ``set_property`` it ever received and replays
  them all to a browser that connects, but keeps only the last ``set_object`` and
  ``set_transform`` of a node). A browser that joins late therefore receives the current scene:
  one object and one transform per node.
* :func:`write_replay_html` records a :class:`ReplayFrames` (the logged run) as a Meshcat
  animation (three.js ``AnimationMixer`` tracks via ``meshcat.animation``, ~30 fps, keys kept
  only where a value changes) and writes *one* HTML file: three.js, the Meshcat viewer and every
  scene command are inlined, so it plays offline from ``file://``, looping, with a label (time,
  step, push) above the scene and Meshcat's own play/pause/time controls. ``replay.html#t=2.9``
  opens paused at t = 2.9 s. No server is needed to write it: the scene commands are recorded
  in memory (:class:`_RecordingWindow`) with deterministic object ids, so the same input gives
  the same bytes. (Meshcat's ``static_html`` is not used: it emits the animation before the
  objects it animates and loads every command through asynchronous ``fetch`` calls; its
  in-browser "record" button captures PNG frames, not a page.)

What is drawn (world frame: x forward, y left, z up; the sagittal plane is y = 0):

* the multibody robot (its visual geometries posed by ``forwardKinematics`` +
  ``updateGeometryPlacements``) **or** a point-mass walker: a body box at the CoM (x, z) rotated
  by its pitch and two leg lines from the hip (= CoM) to the two feet;
* CoM (yellow sphere), CoP (red flat box on the ground), divergent component ξ = z_i + q
  (magenta sphere on the ground, thesis (2-10)), footsteps planned (grey outlines, appearing when
  the step that plans them starts; live, the current plan as a blue outline) and taken (green
  plates, appearing at touchdown), the push as an orange arrow ending at its application point,
  shown while the push acts and ``push_hold_s`` after (a 50 ms pulse would show in one frame);
* a ground plane with a 0.5 m grid spanning the walk, reaching in front of the camera (no
  background band under it). Meshcat's own grid and axes are hidden.

Markers are drawn in the plane y = ``MARKER_Y_M`` (between the robot and the camera) so the
robot's body does not hide them. The camera looks along +y at the sagittal plane, slightly from
above, and follows the CoM horizontally: the node ``/meshcat/world`` (everything drawn) is
shifted by −x_CoM(t), smoothed (replay: a centred 0.4 s mean; live: a causal first-order filter
of time constant 0.2 s), since Meshcat's orbit camera always looks at the world origin (moving
``/Cameras/default`` instead turns the view, verified by screenshots).
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import math
import pathlib
import re
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import meshcat
import meshcat.geometry as mg
import meshcat.transformations as tf
import numpy as np
import umsgpack
from meshcat.animation import Animation
from meshcat.commands import SetAnimation
from meshcat.servers.tree import SceneTree, find_node, walk

from pinwalk.errors import ParameterError, check_range
from pinwalk.output.files import atomic_write

if TYPE_CHECKING:  # pragma: no cover
    from pinwalk.gait import WalkResult
    from pinwalk.multibody.model import Robot
    from pinwalk.params import PushSpec
    from pinwalk.plants.base import InitialState, Plant

__all__ = [
    "DEFAULT_FPS",
    "MARKER_Y_M",
    "LiveViewer",
    "LiveWalkView",
    "ReplayFrames",
    "ViewerUnavailable",
    "build_replay_html",
    "check_realtime_factor",
    "write_replay_html",
]

#: y of the marker plane [m]: in front of the robot (the camera is on the −y side).
MARKER_Y_M = -0.3
#: default animation / display frame rate [1/s]
DEFAULT_FPS = 30.0
#: camera position relative to the followed point [m]: along −y, slightly raised
CAMERA_OFFSET_M = (0.0, -3.6, 0.8)
#: vertical field of view of the camera [deg] (Meshcat's default is 75)
CAMERA_FOV_DEG = 40.0
#: height of the followed point (orbit target) above the ground [m]
CAMERA_TARGET_Z_M = 0.75
#: peak lift of a drawn point-mass swing foot [m]
SWING_LIFT_M = 0.08
#: the ground spans y in this range [m]: from behind the robot to past the camera
GROUND_Y_M = (-6.0, 2.0)
#: a hidden node's scale (a transform, not a visibility property: see the module docstring)
HIDDEN_SCALE = 1e-6
#: time constant of the live camera's follow filter [s]
LIVE_FOLLOW_TAU_S = 0.2

_COLORS = {
    "com": 0xF2C200, "cop": 0xD62728, "dcm": 0xC020C0, "planned": 0x606060, "plan": 0x1F5FD0,
    "taken": 0x2CA02C, "push": 0xFF7F0E, "body": 0x8C8C99, "leg0": 0x3366E6, "leg1": 0xE65933,
    "ground": 0xEDEDED, "grid": 0xB0B0B0,
}
_UUID_RE = re.compile(r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")
#: what the markers are (the replay's legend and the live view's second label line)
LEGEND = ("yellow: CoM · red: CoP · magenta: divergent component ξ · orange: push · "
          "outline: planned footstep · green: taken")


class ViewerUnavailable(RuntimeError):
    """No Meshcat server could be started or reached; use :func:`write_replay_html` instead."""


def check_realtime_factor(factor: float) -> float:
    """``factor`` as a pacing: > 0 and ≤ 100 × real time, or 0 / inf = as fast as possible
    (returned as inf). Raises :class:`~pinwalk.errors.ParameterError` otherwise."""
    f = float(factor)
    if f == 0.0 or f == math.inf:
        return math.inf
    if not math.isfinite(f) or not 0.0 < f <= 100.0:
        raise ParameterError(f"--realtime-factor = {factor!r} is outside the allowed range "
                             "(0, 100] (0 or inf: as fast as possible)")
    return f


# ---------------------------------------------------------------------------------- frames
@dataclass
class ReplayFrames:
    """Logged signals to replay, one row per log sample (any rate; subsampled on writing).

    All positions are in the world frame [m] (x forward, y left, z up); pitch is about +y [rad]
    (code sense, the opposite of the thesis' counter-clockwise θ). Every optional array has
    ``len(t)`` rows; leave a field ``None`` to not draw it.

    Attributes:
        t: sample times [s], (N,), non-decreasing.
        q: robot configurations (N, nq); requires ``robot``.
        robot: the :class:`~pinwalk.multibody.model.Robot` whose visual geometry is drawn.
        body: point-mass body pose (N, 3) = (x, z, pitch) [m, m, rad]; the hip is at (x, z).
        feet: point-mass feet (N, 2, 2): per leg (0 = left/blue, 1 = right/orange) the foot
            (x, z) [m]; each leg is drawn as a line from the hip to its foot.
        com: centre of mass (N, 3) [m].
        cop: centre of pressure on the ground, x (N,) [m].
        dcm: divergent-component ground point z_i + q, x (N,) [m] (thesis (2-10)).
        footsteps_planned: planned foothold centres x [m] (outlines).
        footsteps_planned_t: time each planned foothold appears [s]; None = always.
        footsteps_taken: foothold centres x actually stepped on [m] (solid plates).
        footsteps_taken_t: time each taken foothold appears [s] (touchdown); None = always.
        push_force: external push (N, 2) = (f_x, f_z) [N], zero when inactive.
        push_point: push application point (N, 3) [m]; None = the CoM.
        step_starts: (t_start [s], i) of every step, for the label; empty = no step label.
        n_steps: the number of steps asked for (the label's "step i of n"); None = unknown.
        label: a short description (HTML title).
    """

    t: np.ndarray
    q: np.ndarray | None = None
    robot: Robot | None = None
    body: np.ndarray | None = None
    feet: np.ndarray | None = None
    com: np.ndarray | None = None
    cop: np.ndarray | None = None
    dcm: np.ndarray | None = None
    footsteps_planned: list[float] = field(default_factory=list)
    footsteps_taken: list[float] = field(default_factory=list)
    footsteps_taken_t: list[float] | None = None
    push_force: np.ndarray | None = None
    push_point: np.ndarray | None = None
    label: str = "pinwalk replay"
    footsteps_planned_t: list[float] | None = None
    step_starts: list[tuple[float, int]] = field(default_factory=list)
    n_steps: int | None = None

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float).reshape(-1)
        n = len(self.t)
        if n == 0:
            raise ValueError("ReplayFrames.t is empty: nothing to replay")
        if not np.all(np.isfinite(self.t)) or np.any(np.diff(self.t) < 0):
            raise ValueError("ReplayFrames.t must be finite and non-decreasing [s]")
        shapes = {"q": None, "body": (3,), "feet": (2, 2), "com": (3,), "cop": (),
                  "dcm": (), "push_force": (2,), "push_point": (3,)}
        for name, tail in shapes.items():
            a = getattr(self, name)
            if a is None:
                continue
            a = np.asarray(a, dtype=float)
            if name == "q":
                if a.ndim != 2:
                    raise ValueError(f"ReplayFrames.q must be (N, nq), got shape {a.shape}")
                tail = a.shape[1:]
            if a.shape != (n, *tail):
                raise ValueError(f"ReplayFrames.{name} must have shape {(n, *tail)} "
                                 f"(N = len(t) = {n}), got {a.shape}")
            setattr(self, name, a)
        if self.q is not None:
            if self.robot is None:
                raise ValueError("ReplayFrames.q needs the robot whose geometry is drawn")
            if self.q.shape[1] != self.robot.nq:
                raise ValueError(f"ReplayFrames.q has {self.q.shape[1]} columns, the robot "
                                 f"has nq = {self.robot.nq}")
        if self.q is None and self.body is None and self.com is None:
            raise ValueError("ReplayFrames needs at least one of q (robot), body or com")
        for kind in ("planned", "taken"):
            xs = [float(x) for x in getattr(self, f"footsteps_{kind}")]
            setattr(self, f"footsteps_{kind}", xs)
            ts = getattr(self, f"footsteps_{kind}_t")
            if ts is not None:
                ts = [float(v) for v in ts]
                if len(ts) != len(xs):
                    raise ValueError(f"footsteps_{kind}_t must have one time per {kind} "
                                     "footstep")
                setattr(self, f"footsteps_{kind}_t", ts)
        self.step_starts = [(float(a), int(b)) for a, b in self.step_starts]

    def __len__(self) -> int:
        return len(self.t)

    def __repr__(self) -> str:
        drawn = [k for k in ("q", "body", "feet", "com", "cop", "dcm", "push_force")
                 if getattr(self, k) is not None]
        return (f"ReplayFrames(N={len(self.t)}, t=[{self.t[0]:.3f}, {self.t[-1]:.3f}] s, "
                f"drawn={drawn}, planned={len(self.footsteps_planned)}, "
                f"taken={len(self.footsteps_taken)}, label={self.label!r})")

    @property
    def push_on(self) -> np.ndarray:
        """(N,) bool: the push acts at this sample."""
        if self.push_force is None:
            return np.zeros(len(self.t), dtype=bool)
        return np.linalg.norm(self.push_force, axis=1) > 0

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_walk(cls, result: WalkResult, *, z0: float | None = None,
                  swing_lift_m: float = SWING_LIFT_M) -> ReplayFrames:
        """Frames of a point-mass walk (SWM, CWM or torso plant) from :func:`pinwalk.gait.walk`.

        The body is drawn at the CoM (x, y_thesis) rotated by the thesis pitch θ (counter-
        clockwise, so the code pitch is −θ); the stance leg goes from the hip to (z_i, 0). The
        swing foot moves linearly from z_{i−1} to z_{i+1} = z_i + L_i over the step with a lift
        ``swing_lift_m · sin(π t_i / T_i)`` (the plants have no swing-leg model, this is only
        a drawing). Step i's stance leg is leg ``i mod 2``.

        Args:
            result: a walk run with ``record_signals=True``.
            z0: the swing foot at t = 0 (thesis z_0) [m]; default z_1 − L_c (WalkResult does
                not store the initial state, pass ``init.z_swing`` to draw step 1 exactly).
            swing_lift_m: peak swing-foot lift [m].

        Planned footsteps are each step's planned foothold z_i + L_i (as decided at its
        touchdown), appearing when the step starts; taken footsteps are the measured z_i, each
        appearing at its touchdown.
        """
        s = result.signals
        if not s or "t" not in s or len(s["t"]) == 0:
            raise ValueError("the WalkResult has no signals; run walk(..., record_signals=True)")
        t = np.asarray(s["t"], dtype=float)
        step = np.asarray(s["step"], dtype=int)
        t_i = np.asarray(s["t_i"], dtype=float)
        x = np.asarray(s["x"], dtype=float)
        y = np.asarray(s["y"], dtype=float)
        theta = np.asarray(s["theta"], dtype=float)
        z_i = np.asarray(s["z_i"], dtype=float)
        steps = {r.i: r for r in result.steps}
        z1 = result.steps[0].z_i
        # footholds z_0, z_1, ..., z_{n+1}
        foot = {0: z1 - result.L_c if z0 is None else float(z0)}
        for r in result.steps:
            foot[r.i] = r.z_i
            if r.complete:
                foot[r.i + 1] = r.z_i + r.L
        feet = np.zeros((len(t), 2, 2))
        for k in range(len(t)):
            i = int(step[k])
            rec = steps[i]
            T = rec.T if rec.complete else max(result.T_c, float(t_i[k]))
            u = min(max(float(t_i[k]) / T, 0.0), 1.0) if T > 0 else 1.0
            feet[k] = point_mass_feet(i, float(z_i[k]), foot.get(i - 1, z_i[k]),
                                      foot.get(i + 1, z_i[k] + result.L_c), u, swing_lift_m)
        com = np.column_stack([x, np.zeros_like(x), y])
        push_force = None
        if "push" in s and result.push is not None and np.any(s["push"]):
            on = np.asarray(s["push"], dtype=bool)[:, None]
            push_force = on * np.array([result.push.force_x_N, result.push.force_z_N])
        taken = [foot[i] for i in sorted(foot)]
        taken_t = [0.0 if i <= 1 else steps[i].t_start_s if i in steps else float(t[-1])
                   for i in sorted(foot)]
        planned, planned_t = _planned_footsteps(result)
        return cls(t=t, body=np.column_stack([x, y, -theta]), feet=feet, com=com,
                   cop=np.asarray(s["cop"], dtype=float),
                   dcm=z_i + np.asarray(s["q"], dtype=float),
                   footsteps_planned=planned, footsteps_planned_t=planned_t,
                   footsteps_taken=taken, footsteps_taken_t=taken_t,
                   push_force=push_force, step_starts=[(r.t_start_s, r.i) for r in result.steps],
                   n_steps=result.n_steps, label=f"{result.plant} / {result.stabilizer}")

    @classmethod
    def from_robot_log(cls, robot: Robot, t: np.ndarray, q: np.ndarray,
                       com: np.ndarray | None = None, cop: np.ndarray | None = None,
                       dcm: np.ndarray | None = None,
                       footsteps_planned: list[float] | None = None,
                       footsteps_taken: list[float] | None = None,
                       push_force: np.ndarray | None = None, *,
                       push_point: np.ndarray | None = None,
                       footsteps_taken_t: list[float] | None = None,
                       footsteps_planned_t: list[float] | None = None,
                       step_starts: list[tuple[float, int]] | None = None,
                       n_steps: int | None = None,
                       label: str = "robot") -> ReplayFrames:
        """Frames of the multibody robot from its log.

        Args:
            robot: the robot (its ``visual_model`` is drawn).
            t: times [s] (N,). q: configurations (N, nq).
            com: CoM (N, 3) [m]; None = computed from q with Pinocchio.
            cop: CoP x (N,) [m]. dcm: divergent-component ground point x (N,) [m].
            footsteps_planned, footsteps_taken: foothold centres x [m].
            push_force: (N, 2) = (f_x, f_z) [N], zero when inactive.
            push_point: (N, 3) application point [m]; None = the CoM.
            footsteps_taken_t, footsteps_planned_t: appearance time of each footstep [s];
                None = always shown.
            step_starts: (t_start [s], i) per step for the label. n_steps: steps asked for.
            label: HTML title.
        """
        q = np.asarray(q, dtype=float)
        if com is None:
            com = np.array([robot.com(qk)[0] for qk in q]) if q.ndim == 2 else None
        return cls(t=t, q=q, robot=robot, com=com, cop=cop, dcm=dcm,
                   footsteps_planned=list(footsteps_planned or []),
                   footsteps_planned_t=footsteps_planned_t,
                   footsteps_taken=list(footsteps_taken or []),
                   footsteps_taken_t=footsteps_taken_t, push_force=push_force,
                   push_point=push_point, step_starts=list(step_starts or []),
                   n_steps=n_steps, label=label)


def _planned_footsteps(result: WalkResult) -> tuple[list[float], list[float]]:
    """Each step's planned foothold z_i + L_plan and the step's start time."""
    planned = [(r.z_i + r.info["L_plan"], r.t_start_s) for r in result.steps
               if "L_plan" in r.info]
    return [p for p, _ in planned], [ts for _, ts in planned]


def point_mass_feet(i: int, z_i: float, z_prev: float, z_next: float, u: float,
                    lift_m: float = SWING_LIFT_M) -> np.ndarray:
    """Drawn feet (2, 2) = per leg (x, z) [m] of a point-mass walker in step ``i``.

    Step i's stance leg is leg ``i mod 2``, on (z_i, 0); the swing foot moves linearly from
    ``z_prev`` to ``z_next`` as the step's phase ``u`` ∈ [0, 1] goes, lifted by
    ``lift_m · sin(π u)`` (a drawing: the point-mass plants have no swing leg).
    """
    feet = np.zeros((2, 2))
    feet[i % 2] = (z_i, 0.0)
    feet[1 - i % 2] = (z_prev + u * (z_next - z_prev), lift_m * math.sin(math.pi * u))
    return feet


# ---------------------------------------------------------------------------------- scene
def _rot_y(angle: float) -> np.ndarray:
    return tf.rotation_matrix(angle, [0.0, 1.0, 0.0])


def _segment(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, list[float]]:
    """Pose and scale of a unit Meshcat cylinder (axis +y, height 1) spanning a -> b in xz."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    length = float(np.linalg.norm(d))
    T = _rot_y(math.atan2(d[0], d[2])) @ tf.rotation_matrix(math.pi / 2, [1.0, 0.0, 0.0])
    T[:3, 3] = 0.5 * (np.asarray(a) + np.asarray(b))
    return T, [1.0, max(length, 1e-6), 1.0]


def _translation(x: float, y: float, z: float) -> np.ndarray:
    return tf.translation_matrix([x, y, z])


def _mat(color: int, opacity: float = 1.0) -> mg.MeshLambertMaterial:
    if opacity < 1.0:
        return mg.MeshLambertMaterial(color=color, opacity=opacity, transparent=True)
    return mg.MeshLambertMaterial(color=color)


def _moving_average(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1 or len(x) < 2:
        return x.copy()
    pad = np.pad(x, (n // 2, n - 1 - n // 2), mode="edge")
    return np.convolve(pad, np.ones(n) / n, mode="valid")


class _Plane(mg.Geometry):
    """three.js ``PlaneGeometry`` (in its xy plane, facing +z) of ``width`` × ``height`` [m]."""

    def __init__(self, width: float, height: float) -> None:
        super().__init__()
        self.width, self.height = width, height

    def lower(self, object_data: Any) -> dict:
        return {"uuid": self.uuid, "type": "PlaneGeometry", "width": self.width,
                "height": self.height}


class _TextTexture(mg.Texture):
    """Meshcat's ``_text`` texture: one line drawn centred on a 256 px canvas in the browser."""

    def __init__(self, text: str, font_size: int = 40, font_face: str = "sans-serif") -> None:
        super().__init__()
        self.text, self.font_size, self.font_face = text, font_size, font_face

    def lower(self, object_data: Any) -> dict:
        return {"uuid": self.uuid, "type": "_text", "text": self.text,
                "font_size": self.font_size, "font_face": self.font_face}


@dataclass
class _Pose:
    """What one node does in one frame: rigid transform, optional scale, optional visibility."""

    T: np.ndarray | None = None
    scale: list[float] | None = None
    visible: bool | None = None


@dataclass
class _State:
    """Everything drawn at one instant (one replay frame or one live frame).

    Attributes:
        q: robot configuration, or None. body: (x, z, pitch) of a point-mass body, or None.
        feet: (2, 2) point-mass feet (x, z), or None. com: (3,) or None.
        cop, dcm: ground x [m], NaN = not drawn. push: (f_x, f_z) [N] shown, or None.
        push_point: (3,) the arrow's tip [m]. follow_x: the camera's x [m].
    """

    q: np.ndarray | None = None
    body: np.ndarray | None = None
    feet: np.ndarray | None = None
    com: np.ndarray | None = None
    cop: float = math.nan
    dcm: float = math.nan
    push: tuple[float, float] | None = None
    push_point: np.ndarray | None = None
    plan_x: float = math.nan
    follow_x: float = 0.0


class _Scene:
    """The Meshcat objects of a run and their poses for a :class:`_State`.

    Args:
        robot: the multibody robot to draw (its visual geometry), or None.
        point_mass: draw a point-mass body and legs.
        markers: which of "com", "cop", "dcm", "push", "plan" to draw.
        push_len_m: drawn length of the push arrow [m].
    """

    WORLD = "world"
    ROOT = "world/pinwalk"

    def __init__(self, robot: Robot | None = None, point_mass: bool = False,
                 markers: tuple[str, ...] = ("com", "cop", "dcm", "push"),
                 push_len_m: float = 0.4) -> None:
        self.robot = robot
        self.point_mass = point_mass
        self.markers = tuple(markers)
        self.push_len = push_len_m
        self.footsteps = {"planned": [], "taken": []}
        self.ground_extent = (math.nan, math.nan)
        self._pin = None

    # ------------------------------------------------------------------ objects
    def build(self, vis: meshcat.Visualizer, x_lo: float, x_hi: float) -> None:
        """Send every object, the camera placement and the hidden defaults to ``vis``."""
        R = self.ROOT
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [CAMERA_OFFSET_M[0], CAMERA_OFFSET_M[2], -CAMERA_OFFSET_M[1]])
        vis["/Cameras/default/rotated/<object>"].set_property("fov", CAMERA_FOV_DEG)
        if self.robot is not None:  # first: a browser joining late gets it first
            self._build_robot(vis)
        self.build_ground(vis, x_lo, x_hi)
        if self.point_mass:
            vis[f"{R}/body"].set_object(mg.Box([0.26, 0.3, 0.46]), _mat(_COLORS["body"]))
            for leg in (0, 1):
                c = _COLORS[f"leg{leg}"]
                vis[f"{R}/leg{leg}"].set_object(mg.Cylinder(1.0, 0.025), _mat(c))
                vis[f"{R}/foot{leg}"].set_object(mg.Box([0.2, 0.1, 0.04]), _mat(c))
        if "com" in self.markers:
            vis[f"{R}/com"].set_object(mg.Sphere(0.05), _mat(_COLORS["com"]))
        if "cop" in self.markers:
            vis[f"{R}/cop"].set_object(mg.Box([0.07, 0.07, 0.02]), _mat(_COLORS["cop"]))
        if "dcm" in self.markers:
            vis[f"{R}/dcm"].set_object(mg.Sphere(0.035), _mat(_COLORS["dcm"]))
        if "plan" in self.markers:
            vis[f"{R}/plan"].set_object(self._outline(_COLORS["plan"], 3))
        if "push" in self.markers:
            L = self.push_len
            shaft = L - 0.12
            T = tf.rotation_matrix(-math.pi / 2, [0.0, 0.0, 1.0])  # cylinder axis +y -> +x
            vis[f"{R}/push/shaft"].set_object(mg.Cylinder(shaft, 0.02), _mat(_COLORS["push"]))
            vis[f"{R}/push/shaft"].set_transform(_translation(-L + 0.5 * shaft, 0, 0) @ T)
            vis[f"{R}/push/head"].set_object(mg.Cylinder(0.12, 0.0, 0.0, 0.06),
                                             _mat(_COLORS["push"]))
            vis[f"{R}/push/head"].set_transform(_translation(-0.06, 0, 0) @ T)

    def build_ground(self, vis: meshcat.Visualizer, x_lo: float, x_hi: float) -> None:
        """(Re)send the ground plane and its 0.5 m grid over [x_lo, x_hi] (snapped to 0.5 m)."""
        R = self.ROOT
        x_lo, x_hi = math.floor(x_lo * 2) / 2, math.ceil(x_hi * 2) / 2
        self.ground_extent = (x_lo, x_hi)
        w = x_hi - x_lo
        y0, y1 = GROUND_Y_M
        vis[f"{R}/ground/plane"].set_object(mg.Box([w, y1 - y0, 0.01]), _mat(_COLORS["ground"]))
        vis[f"{R}/ground/plane"].set_transform(
            _translation(0.5 * (x_lo + x_hi), 0.5 * (y0 + y1), -0.006))
        pts = []
        for x in np.arange(x_lo, x_hi + 1e-9, 0.5):
            pts += [[x, -1.0, 0.0], [x, 1.0, 0.0]]
        for y in np.arange(-1.0, 1.0 + 1e-9, 0.5):
            pts += [[x_lo, y, 0.0], [x_hi, y, 0.0]]
        vis[f"{R}/ground/grid"].set_object(mg.LineSegments(
            mg.PointsGeometry(np.array(pts, dtype=np.float32).T),
            mg.LineBasicMaterial(color=_COLORS["grid"])))

    @staticmethod
    def _outline(color: int, width: float = 2.0) -> mg.Line:
        hx, hy = 0.11, 0.25
        loop = np.array([[-hx, -hy, 0.002], [hx, -hy, 0.002], [hx, hy, 0.002],
                         [-hx, hy, 0.002], [-hx, -hy, 0.002]], dtype=np.float32)
        return mg.Line(mg.PointsGeometry(loop.T),
                       mg.LineBasicMaterial(color=color, linewidth=width))

    def add_footstep(self, vis: meshcat.Visualizer, kind: str, x: float) -> str:
        """Send one footstep marker ("planned" outline or "taken" plate) at x [m]; its path."""
        k = len(self.footsteps[kind])
        self.footsteps[kind].append(float(x))
        path = f"{self.ROOT}/steps/{kind}{k:03d}"
        if kind == "planned":
            vis[path].set_object(self._outline(_COLORS["planned"]))
        else:
            vis[path].set_object(mg.Box([0.2, 0.48, 0.004]), _mat(_COLORS["taken"], 0.85))
        return path

    def footstep_pose(self, kind: str, k: int, shown: bool) -> tuple[str, _Pose]:
        x = self.footsteps[kind][k]
        return f"{self.ROOT}/steps/{kind}{k:03d}", _Pose(_translation(x, 0.0, 0.0),
                                                         visible=shown)

    def _build_robot(self, vis: meshcat.Visualizer) -> None:
        # lazy: a point-mass view needs no Pinocchio
        import pinocchio as pin
        from pinocchio.visualize import MeshcatVisualizer

        robot = self.robot
        pv = MeshcatVisualizer(robot.model, collision_model=None, visual_model=robot.visual_model)
        pv.viewer = vis
        pv.loadViewerModel(rootNodeName=f"{self.WORLD}/robot")
        geoms = robot.visual_model.geometryObjects
        names = [pv.getViewerNodeName(go, pin.GeometryType.VISUAL) for go in geoms]
        scales = [np.asarray(go.meshScale, dtype=float) for go in geoms]
        self._pin = (pin, robot.model.createData(), robot.visual_model.createData(), names,
                     [None if np.allclose(s, 1.0) else s.tolist() for s in scales])

    def robot_node_paths(self) -> list[str]:
        """Meshcat paths (below ``/meshcat``) of the robot's visual geometries."""
        return [] if self._pin is None else list(self._pin[3])

    def frame_position(self, frame: str, q: np.ndarray | None = None) -> np.ndarray:
        """World position of a robot frame at ``q`` (default: the last posed configuration),
        from this scene's own Pinocchio data, so the plant's are never touched."""
        pin, data, _, _, _ = self._pin
        if q is not None:
            pin.forwardKinematics(self.robot.model, data, q)
        fid = self.robot.model.getFrameId(frame)
        pin.updateFramePlacement(self.robot.model, data, fid)
        return data.oMf[fid].translation.copy()

    # ------------------------------------------------------------------ poses
    def poses(self, s: _State) -> dict[str, _Pose]:
        """Node poses (paths below ``/meshcat``) of the state ``s``."""
        R = self.ROOT
        out: dict[str, _Pose] = {}
        if self._pin is not None and s.q is not None:
            pin, data, gdata, names, scales = self._pin
            pin.forwardKinematics(self.robot.model, data, s.q)
            pin.updateGeometryPlacements(self.robot.model, data, self.robot.visual_model, gdata)
            for i, name in enumerate(names):
                out[name] = _Pose(gdata.oMg[i].homogeneous.copy(), scales[i])
        if self.point_mass and s.body is not None:
            x, z, pitch = s.body
            out[f"{R}/body"] = _Pose(_translation(x, 0.0, z) @ _rot_y(pitch))
            hip = np.array([x, 0.0, z])
            for leg in (0, 1):
                y = 0.09 if leg == 0 else -0.09
                fx, fz = s.feet[leg]
                T, sc = _segment(hip + [0.0, y, 0.0], np.array([fx, y, fz + 0.02]))
                out[f"{R}/leg{leg}"] = _Pose(T, sc)
                out[f"{R}/foot{leg}"] = _Pose(_translation(fx, y, fz + 0.02))
        if "com" in self.markers and s.com is not None:
            out[f"{R}/com"] = _Pose(_translation(s.com[0], MARKER_Y_M, s.com[2]))
        for name, x, z in (("cop", s.cop, 0.01), ("dcm", s.dcm, 0.035), ("plan", s.plan_x, 0.0)):
            if name in self.markers:
                ok = bool(np.isfinite(x))
                out[f"{R}/{name}"] = _Pose(_translation(x if ok else 0.0, MARKER_Y_M, z),
                                           visible=ok)
        if "push" in self.markers:
            fx, fz = s.push if s.push is not None else (1.0, 0.0)
            p = s.push_point if s.push_point is not None else np.zeros(3)
            T = _translation(p[0], MARKER_Y_M, p[2]) @ _rot_y(-math.atan2(fz, fx))
            out[f"{R}/push"] = _Pose(T, visible=s.push is not None)
        # camera following: shift the whole world so that the followed point sits at the
        # origin, which is where Meshcat's orbit camera looks (OrbitControls.lookAt is in
        # world coordinates, so moving the camera node instead turns the view)
        out[self.WORLD] = _Pose(_translation(-float(s.follow_x), 0.0, -CAMERA_TARGET_Z_M))
        return out


# ---------------------------------------------------------------------------------- replay
class _Replay:
    """The states of a :class:`ReplayFrames` at animation frame times."""

    def __init__(self, frames: ReplayFrames, push_hold_s: float = 0.2) -> None:
        f = self.f = frames
        self.push_hold_s = push_hold_s
        fmax = 0.0
        if f.push_force is not None:
            fmax = float(np.max(np.linalg.norm(f.push_force, axis=1)))
        markers = tuple(m for m, a in (("com", f.com), ("cop", f.cop), ("dcm", f.dcm),
                                       ("push", f.push_force)) if a is not None)
        self.scene = _Scene(f.robot if f.q is not None else None, f.body is not None, markers,
                            push_len_m=min(0.8, max(0.3, 0.002 * fmax)))
        xs = [np.array(f.footsteps_planned + f.footsteps_taken)]
        for a in (f.com[:, 0] if f.com is not None else None,
                  f.body[:, 0] if f.body is not None else None, f.cop, f.dcm,
                  f.q[:, f.robot.idx_q["base_x"]] if f.q is not None else None):
            if a is not None:
                xs.append(a[np.isfinite(a)])
        allx = np.concatenate(xs)
        allx = allx if len(allx) else np.zeros(1)
        self.x_lo, self.x_hi = float(allx.min()) - 3.0, float(allx.max()) + 3.0
        # the camera follows the CoM (else the body, else the base) x, smoothed over 0.4 s
        if f.com is not None:
            xf = f.com[:, 0]
        elif f.body is not None:
            xf = f.body[:, 0]
        else:
            xf = f.q[:, f.robot.idx_q["base_x"]]
        ok = np.isfinite(xf)
        xf = np.where(ok, xf, float(np.mean(xf[ok])) if np.any(ok) else 0.0)
        dt = float(np.median(np.diff(f.t))) if len(f.t) > 1 else 1.0
        self.follow_x = _moving_average(xf, max(1, int(round(0.4 / max(dt, 1e-6)))))
        self.push_on = f.push_on

    def build(self, vis: meshcat.Visualizer) -> None:
        self.scene.build(vis, self.x_lo, self.x_hi)
        for kind in ("planned", "taken"):
            for x in getattr(self.f, f"footsteps_{kind}"):
                self.scene.add_footstep(vis, kind, x)

    def state(self, k: int, tau: float) -> _State:
        """The state of sample k, at frame time ``tau`` [s] (for the push hold)."""
        f = self.f
        s = _State(follow_x=float(self.follow_x[k]))
        s.q = f.q[k] if f.q is not None else None
        s.body = f.body[k] if f.body is not None else None
        s.feet = f.feet[k] if f.feet is not None else None
        s.com = f.com[k] if f.com is not None else None
        s.cop = float(f.cop[k]) if f.cop is not None else math.nan
        s.dcm = float(f.dcm[k]) if f.dcm is not None else math.nan
        if f.push_force is not None:
            on = np.flatnonzero(self.push_on & (f.t <= tau + 1e-9)
                                & (f.t >= tau - self.push_hold_s))
            if len(on):
                s.push = tuple(float(v) for v in f.push_force[on[-1]])
            s.push_point = self._push_point(k)  # the arrow ends at the current point
        return s

    def poses(self, k: int, tau: float) -> dict[str, _Pose]:
        out = self.scene.poses(self.state(k, tau))
        for kind in ("planned", "taken"):
            ts = getattr(self.f, f"footsteps_{kind}_t")
            for j in range(len(self.scene.footsteps[kind])):
                path, p = self.scene.footstep_pose(kind, j, ts is None or ts[j] <= tau + 1e-9)
                out[path] = p
        return out

    def _push_point(self, k: int) -> np.ndarray:
        f = self.f
        if f.push_point is not None:
            return f.push_point[k]
        if f.com is not None:
            return f.com[k]
        if f.body is not None:
            return np.array([f.body[k, 0], 0.0, f.body[k, 1]])
        return np.array([f.q[k, f.robot.idx_q["base_x"]], 0.0, f.q[k, f.robot.idx_q["base_z"]]])

    def frame_indices(self, fps: float) -> tuple[np.ndarray, np.ndarray]:
        """Sample index and frame time [s] of every animation frame at ``fps``."""
        t = self.f.t
        n = max(1, int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1)
        taus = t[0] + np.arange(n) / fps
        idx = np.clip(np.searchsorted(t, taus - 1e-9, side="left"), 0, len(t) - 1)
        return idx, taus

    def label_data(self, fps: float) -> dict:
        """What the page's label script needs: t_0, the steps and the push intervals."""
        f = self.f
        pushes = []
        on = self.push_on
        if on.any():
            edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
            for a, b in zip(edges[::2], edges[1::2], strict=True):
                fx, fz = (float(v) for v in f.push_force[a])
                dt = float(f.t[min(a + 1, len(f.t) - 1)] - f.t[a]) if len(f.t) > 1 else 0.0
                pushes.append([float(f.t[a]) - dt, float(f.t[b - 1]), fx, fz])
        return {"t0": float(f.t[0]), "t1": float(f.t[-1]), "fps": fps,
                "steps": [[ts, i] for ts, i in f.step_starts], "n_steps": f.n_steps,
                "pushes": pushes, "hold": self.push_hold_s, "legend": LEGEND}


# ---------------------------------------------------------------------------------- HTML
class _RecordingWindow:
    """In-memory stand-in for ``meshcat.visualizer.ViewerWindow``: keeps the scene tree.

    Same tree semantics as Meshcat's zmq server (a later ``set_object`` on a path replaces the
    earlier one, ``delete`` removes a subtree), but Meshcat's random ``uuid1`` object ids are
    replaced by sequential ones so the recorded bytes only depend on the input.
    """

    web_url = "(recording, no server)"
    zmq_url = None

    def __init__(self) -> None:
        self.tree = SceneTree()
        self.animation: bytes | None = None
        self._ids: dict[str, str] = {}

    def _canon(self, x: Any) -> Any:
        if isinstance(x, dict):
            return {k: self._canon(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [self._canon(v) for v in x]
        if isinstance(x, np.ndarray):
            return self._canon(x.tolist())
        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, str) and _UUID_RE.match(x):
            if x not in self._ids:
                self._ids[x] = str(uuid.UUID(int=len(self._ids) + 1))
            return self._ids[x]
        return x

    def send(self, command: Any) -> None:
        data = self._canon(command.lower())
        cmd = data["type"]
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        if cmd == "set_animation":
            self.animation = packed
        elif cmd == "set_object":
            node = find_node(self.tree, path)
            node.object, node.properties = packed, []
        elif cmd == "set_transform":
            find_node(self.tree, path).transform = packed
        elif cmd == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif cmd == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            raise ValueError(f"recording window cannot record Meshcat command {cmd!r}")

    def commands(self) -> list[bytes]:
        """Every scene command in order: objects, properties, transforms; the animation last."""
        out: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        if self.animation is not None:
            out.append(self.animation)
        return out

    def get_scene(self, title: str = "MeshCat", label: dict | None = None) -> str:
        """A self-contained HTML page (viewer JS inlined, commands decoded synchronously),
        with the time/step/push label of ``label`` (see :meth:`_Replay.label_data`)."""
        js_path = pathlib.Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
        main_js = js_path.read_text(encoding="utf-8")
        calls = "\n".join(
            f'viewer.handle_command_bytearray(_b64("{base64.b64encode(c).decode()}"));'
            for c in self.commands())
        title = re.sub(r"[<>&\"]", "", title)
        data = json.dumps(label or {}, allow_nan=False).replace("</", "<\\/")
        return f"""<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>html, body {{ margin: 0; height: 100%; overflow: hidden; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#pinwalk-label {{ position: absolute; left: 8px; top: 8px; padding: 4px 8px;
  font: 15px/1.35 monospace; color: #111; background: rgba(255, 255, 255, 0.8);
  border-radius: 4px; pointer-events: none; white-space: pre; }}
#pinwalk-label .push {{ color: #c05000; font-weight: bold; }}
#pinwalk-label .legend {{ font-size: 11px; color: #333; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="pinwalk-label"><span id="pw-title">{title}</span>
<span id="pw-time"></span>
<span class="legend" id="pw-legend"></span></div>
<script>
{main_js}
</script>
<script>
function _b64(s) {{
  const b = atob(s); const u = new Uint8Array(b.length);
  for (let i = 0; i < b.length; i++) u[i] = b.charCodeAt(i);
  return u;
}}
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{calls}
</script>
<script>
const PW = {data};
document.getElementById("pw-legend").textContent = PW.legend || "";
function pwTime() {{
  const a = viewer.animator;
  let tau = 0;
  for (const act of a.actions) tau = Math.max(tau, act.time);
  return PW.t0 + tau;
}}
function pwLabel() {{
  const t = pwTime();
  let txt = "t = " + t.toFixed(2) + " s";
  let step = null;
  for (const [ts, i] of PW.steps || []) if (ts <= t + 1e-9) step = i;
  if (step !== null) txt += "   step " + step + (PW.n_steps ? " of " + PW.n_steps : "");
  const el = document.getElementById("pw-time");
  el.textContent = txt;
  for (const [a, b, fx, fz] of PW.pushes || []) {{
    if (t >= a - 1e-9 && t <= b + PW.hold + 1e-9) {{
      const s = document.createElement("span");
      s.className = "push";
      s.textContent = "   push " + Math.hypot(fx, fz).toFixed(0) + " N" +
        (t > b + 1e-9 ? " (ended at " + b.toFixed(2) + " s)" : "");
      el.appendChild(s);
    }}
  }}
  requestAnimationFrame(pwLabel);
}}
// replay.html#t=SECONDS opens paused at that time
const m = /(?:^#|&)t=([0-9.eE+-]+)/.exec(location.hash);
if (m && viewer.animator.actions.length) {{
  viewer.animator.pause();
  viewer.animator.seek(parseFloat(m[1]) - PW.t0);
}}
pwLabel();
</script>
</body>
</html>
"""


def _compress_tracks(anim: Animation) -> None:
    """Keep a key only where its value differs from a neighbour's (three.js interpolates
    linearly, or holds booleans, between the kept keys: the same animation, fewer bytes);
    the first and last key of every track are kept, so every clip has the same duration."""
    for clip in anim.clips.values():
        for track in clip.tracks.values():
            v, fr = track.values, track.frames
            keep = [j for j in range(len(v))
                    if j == 0 or j == len(v) - 1 or v[j] != v[j - 1] or v[j] != v[j + 1]]
            track.values = [v[j] for j in keep]
            track.frames = [fr[j] for j in keep]


def _js_list(T: np.ndarray) -> tuple[list[float], list[float]]:
    """Meshcat's (position, quaternion xyzw) of a rigid transform, as plain floats.

    The quaternion by Shepperd's method on the largest of its four squared components, in
    Python floats (~1.5 µs; ``meshcat.transformations.quaternion_from_matrix``, an eigen-
    decomposition of a 4 × 4 matrix, ~45 µs: with ~50 nodes × 30 frames/s it was most of
    the replay's time). Same sign convention (w ≥ 0); for a rotation matrix the two agree to
    a few ulp (``tests/test_viewer.py``)."""
    (m00, m01, m02, px), (m10, m11, m12, py), (m20, m21, m22, pz), _ = T.tolist()
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        w, x, y, z = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        w, x, y, z = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        w, x, y, z = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    return [px, py, pz], [x, y, z, w]


def build_replay_html(frames: ReplayFrames, *, fps: float = DEFAULT_FPS,
                      push_hold_s: float = 0.2, loop: bool = True) -> str:
    """The replay page as a string (see :func:`write_replay_html`)."""
    if not (math.isfinite(fps) and 1.0 <= fps <= 240.0):
        raise ValueError(f"fps = {fps!r} is outside the allowed range [1, 240] 1/s")
    window = _RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    rep = _Replay(frames, push_hold_s=push_hold_s)
    rep.build(vis)
    idx, taus = rep.frame_indices(fps)
    for path, p in rep.poses(int(idx[0]), float(taus[0])).items():  # the still scene
        T = p.T if p.scale is None else p.T @ np.diag([*p.scale, 1.0])
        vis[path].set_transform(T)
        if p.visible is not None:
            vis[path].set_property("visible", bool(p.visible))
    anim = Animation(default_framerate=fps)
    for j, (k, tau) in enumerate(zip(idx, taus, strict=True)):
        with anim.at_frame(vis, j) as frame:
            for path, p in rep.poses(int(k), float(tau)).items():
                clip = frame[path].get_clip()
                if p.T is not None:
                    pos, quat = _js_list(p.T)
                    clip.set_property(j, "position", "vector3", pos)
                    clip.set_property(j, "quaternion", "quaternion", quat)
                if p.scale is not None:
                    clip.set_property(j, "scale", "vector3", [float(v) for v in p.scale])
                if p.visible is not None:
                    clip.set_property(j, "visible", "boolean", bool(p.visible))
    _compress_tracks(anim)
    # repetitions = inf: three.js loops forever (0 would play once)
    window.send(SetAnimation(anim, play=True, repetitions=math.inf if loop else 1))
    return window.get_scene(title=frames.label, label=rep.label_data(fps))


def write_replay_html(path: str | pathlib.Path, frames: ReplayFrames, *,
                      fps: float = DEFAULT_FPS, push_hold_s: float = 0.2,
                      loop: bool = True) -> pathlib.Path:
    """Write a self-contained Meshcat replay (``replay.html``) of ``frames``.

    Args:
        path: output file (parent directories are created; written atomically).
        frames: the logged signals.
        fps: animation frame rate [1/s]; the log is subsampled at the sample at or just after
            each frame time t_0 + j / fps (so a 1 kHz log gives ~30 keyframes per second).
        push_hold_s: the push arrow stays visible this long [s] after the last sample at
            which the push acts (a 50 ms pulse would otherwise show in one or two frames).
        loop: loop the animation forever (else play once).

    Returns:
        the written path. The page needs no network and no server: open it in a browser
        (``file://``); ``#t=SECONDS`` after its name opens it paused at that time. Same input,
        same bytes.
    """
    path = pathlib.Path(path)
    html = build_replay_html(frames, fps=fps, push_hold_s=push_hold_s, loop=loop)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, lambda tmp: tmp.write_text(html, encoding="utf-8"))


def _node_matrix(p: _Pose) -> np.ndarray:
    T = np.eye(4) if p.T is None else p.T
    if p.visible is False:
        return T @ np.diag([HIDDEN_SCALE, HIDDEN_SCALE, HIDDEN_SCALE, 1.0])
    if p.scale is not None:
        return T @ np.diag([*p.scale, 1.0])
    return T


# ---------------------------------------------------------------------------------- live
def _probe_server(zmq_url: str, timeout_s: float) -> str:
    """Ask a Meshcat zmq server for its web URL; ViewerUnavailable if it does not answer."""
    import zmq  # lazy: only the live viewer talks to a server

    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    try:
        sock.connect(zmq_url)
        sock.send(b"url")
        if not sock.poll(int(timeout_s * 1000)):
            raise ViewerUnavailable(
                f"no Meshcat server answered at {zmq_url} within {timeout_s:g} s; start one with "
                f"`meshcat-server --zmq-url {zmq_url}` or use the HTML replay "
                "(pinwalk.output.viewer.write_replay_html)")
        return sock.recv().decode("utf-8")
    except zmq.ZMQError as exc:
        raise ViewerUnavailable(f"cannot connect to a Meshcat server at {zmq_url}: {exc}; "
                                "use the HTML replay instead") from None
    finally:
        sock.close()


class _QueuedWindow:
    """Stand-in for ``meshcat.visualizer.ViewerWindow``: every command goes, in order, to the
    :class:`LiveViewer`'s sender thread (Meshcat's window would wait for the server's reply)."""

    def __init__(self, viewer: LiveViewer) -> None:
        self._viewer = viewer
        self.web_url, self.zmq_url = viewer.url, viewer.zmq_url

    def send(self, command: Any) -> None:
        data = command.lower()
        self._viewer._enqueue(data["type"], data["path"], umsgpack.packb(data))


class LiveViewer:
    """A Meshcat server (started, or attached to) and the scene state last sent to it.

    Args:
        zmq_url: a running Meshcat server (e.g. ``"tcp://127.0.0.1:6000"`` from
            ``meshcat-server``); None = start one as a subprocess (stopped by :meth:`close`
            or at exit).
        timeout_s: how long to wait for the server [s].
        push_hold_s: see :func:`write_replay_html` (for :meth:`show`).

    Raises:
        ViewerUnavailable: no server could be started or reached; the message says why.

    The web URL is kept in :attr:`url` (Meshcat's own print of it is suppressed; the caller
    says where it goes). Commands are sent by a sender thread, so the simulation never waits
    for the server: objects (``vis[path].set_object(...)``) in order, and the transforms of
    :meth:`send` as state — a node's newest transform replaces one not yet sent, and one equal
    to the last sent is not sent again. :meth:`flush` waits until everything is sent.
    """

    def __init__(self, zmq_url: str | None = None, *, timeout_s: float = 5.0,
                 push_hold_s: float = 0.2) -> None:
        # lazy: only the live viewer starts or talks to a server
        import zmq
        from meshcat.servers.zmqserver import start_zmq_server_as_subprocess
        from meshcat.visualizer import ViewerWindow

        self._proc = None
        self._replay: _Replay | None = None
        self._frames_id: int | None = None
        self._last: dict[str, bytes] = {}
        self.push_hold_s = push_hold_s
        self.messages = 0
        if zmq_url is None:
            box: dict[str, Any] = {}

            def start() -> None:
                try:
                    box["res"] = start_zmq_server_as_subprocess()
                except Exception as exc:  # noqa: BLE001 - reported as ViewerUnavailable
                    box["err"] = exc

            th = threading.Thread(target=start, daemon=True)
            th.start()
            th.join(timeout_s)
            if "res" not in box:
                why = box.get("err", f"it did not report its URL within {timeout_s:g} s")
                raise ViewerUnavailable(f"could not start a Meshcat server: {why}; use the "
                                        "HTML replay (pinwalk.output.viewer.write_replay_html)")
            self._proc, zmq_url, _ = box["res"]
        self.url = _probe_server(zmq_url, timeout_s)
        self.zmq_url = zmq_url
        with contextlib.redirect_stdout(io.StringIO()):  # Meshcat prints the URL on stdout
            window = ViewerWindow(zmq_url=zmq_url, start_server=False, server_args=[])
        window.zmq_socket.setsockopt(zmq.RCVTIMEO, int(timeout_s * 1000))
        window.zmq_socket.setsockopt(zmq.LINGER, 0)
        self._sock = window.zmq_socket  # used by the sender thread only from now on
        self._timeout_s = timeout_s
        self._cv = threading.Condition()
        self._queue: list[tuple[bytes, bytes, bytes]] = []
        self._frame: dict[str, bytes] = {}
        self._busy = False
        self._closing = False
        self.error: str | None = None
        self._thread = threading.Thread(target=self._sender, name="meshcat-sender", daemon=True)
        self._thread.start()
        self.vis = meshcat.Visualizer(window=_QueuedWindow(self))

    # ------------------------------------------------------------------ sending
    def _sender(self) -> None:
        import zmq  # lazy: only the live viewer talks to a server

        while True:
            with self._cv:
                while not (self._queue or self._frame or self._closing):
                    self._cv.wait()
                if self._closing and not (self._queue or self._frame):
                    return
                queue, self._queue = self._queue, []
                frame, self._frame = self._frame, {}
                self._busy = True
            try:
                for msg in queue:
                    self._sock.send_multipart(list(msg))
                    self._sock.recv()
                for path, data in frame.items():
                    self._sock.send_multipart([b"set_transform", path.encode(), data])
                    self._sock.recv()
                self.messages += len(queue) + len(frame)
            except zmq.ZMQError as exc:
                why = ("no reply within " f"{self._timeout_s:g} s" if isinstance(exc, zmq.Again)
                       else str(exc))
                self.error = f"the Meshcat server at {self.zmq_url} stopped answering ({why})"
            finally:
                with self._cv:
                    self._busy = False
                    if self.error is not None:
                        self._queue.clear()
                        self._frame.clear()
                        self._closing = True
                    self._cv.notify_all()
            if self.error is not None:
                return

    def _check(self) -> None:
        if self.error is not None:
            raise ViewerUnavailable(self.error)

    def _enqueue(self, cmd: str, path: str, data: bytes) -> None:
        self._check()
        with self._cv:
            self._queue.append((cmd.encode(), path.encode(), data))
            if cmd in ("set_object", "delete"):  # a new object: its transform is resent
                for p in [p for p in self._last if p == path or p.startswith(path + "/")]:
                    del self._last[p]
            self._cv.notify_all()

    def send(self, poses: dict[str, _Pose]) -> int:
        """Queue the transform of every node in ``poses`` that changed; returns how many.

        Paths are below ``/meshcat`` (``"world/robot/..."``) or absolute (``"/meshcat/..."``).
        """
        self._check()
        changed = {}
        for path, p in poses.items():
            full = path if path.startswith("/") else "/meshcat/" + path
            data = umsgpack.packb({"type": "set_transform", "path": full,
                                   "matrix": _node_matrix(p).T.reshape(-1).tolist()})
            if self._last.get(full) != data:
                changed[full] = self._last[full] = data
        if changed:
            with self._cv:
                self._frame.update(changed)
                self._cv.notify_all()
        return len(changed)

    @property
    def started_server(self) -> bool:
        """This viewer started its Meshcat server (it stops with :meth:`close`)."""
        return self._proc is not None

    @property
    def pending(self) -> bool:
        """Commands are queued or being sent."""
        with self._cv:
            return bool(self._queue or self._frame or self._busy)

    def flush(self, timeout_s: float | None = None) -> bool:
        """Wait until every queued command was sent (at most ``timeout_s``, default the server
        timeout × 4); False if time ran out. Raises ViewerUnavailable if the server failed."""
        timeout_s = 4 * self._timeout_s if timeout_s is None else timeout_s
        with self._cv:
            done = self._cv.wait_for(
                lambda: not (self._queue or self._frame or self._busy), timeout_s)
        self._check()
        return done

    def reset(self) -> None:
        """Delete everything pinwalk drew (a new scene follows)."""
        self.vis[_Scene.WORLD].delete()
        self.vis["/meshcat/labels"].delete()

    def show(self, frames: ReplayFrames, k: int = -1) -> None:
        """Move the scene to sample ``k`` of ``frames`` (default: the latest); the scene is
        (re)built when ``frames`` is a new object."""
        if self._replay is None or self._frames_id != id(frames):
            self.reset()
            self._replay = _Replay(frames, push_hold_s=self.push_hold_s)
            self._replay.build(self.vis)
            self._frames_id = id(frames)
        k = k % len(frames)
        self.send(self._replay.poses(k, float(frames.t[k])))

    def close(self) -> None:
        """Send what is queued (briefly), stop the sender and the server this viewer started."""
        with self._cv:
            self._closing = True
            self._cv.notify_all()
        self._thread.join(self._timeout_s)
        if self._proc is not None:
            self._proc.kill()
            self._proc.wait()
            self._proc = None

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"LiveViewer(url={self.url!r}, zmq_url={self.zmq_url!r})"


class LiveWalkView:
    """Draws a walk on a :class:`LiveViewer` while it simulates: pass it as
    ``walk(..., observer=view)`` (it is called as ``view(tick, plant)`` after every tick, see
    :func:`pinwalk.gait.walk`).

    Every tick it only notes touchdowns, the push and the plan, and returns unless a display
    frame is due: frames are ``realtime_factor / fps`` of simulated time apart (``fps`` frames
    per second of wall time), each drawn when the wall clock reaches ``t / realtime_factor``
    (it sleeps until then; with ``inf`` it never sleeps and frames are ``1/fps`` of wall time
    apart). A frame more than one period late is skipped
    (drawing less lets the simulation catch up); more than two periods late, the clock is
    re-anchored (the simulation itself is slower than the pacing), so the view never runs
    behind the simulation.

    Args:
        viewer: where to draw.
        plant: the plant that walks (a robot plant — one with ``robot`` and ``sim`` — is drawn
            with its meshes, any other as a point-mass body with two legs).
        init: the initial state (the first two footholds).
        omega: the LIPM ω = √(g/h) [1/s] of the divergent component ξ = x + ẋ/ω (2-10).
        push: the walk's push (drawn while it acts), or None.
        fps: display rate [1/s], 1…120. realtime_factor: pacing, see
            :func:`check_realtime_factor`.
        n_steps: steps asked for (the label's "step i of n"). push_hold_s: as the replay.
        stop: a callable returning True when the walk should stop (e.g. on Ctrl-C); the view
            returns its value to the walking loop.

    The stance foot z_i is not part of a tick: a touchdown is a new step index, the new
    foothold is then the robot's stance sole (its own forward kinematics of the plant's q) or,
    for a point mass, the last foothold plus the last plan's L_i (touchdown at z_i + L_i,
    (2-17)); the final drawing (:meth:`finish`) takes the measured footholds of the result.

    Attributes (after the walk): ``frames`` drawn, ``skipped`` frames, ``reanchored`` times,
    ``max_lag_s`` seen, ``wall_s`` and ``sim_s`` of the walk.
    """

    def __init__(self, viewer: LiveViewer, plant: Plant, init: InitialState, omega: float, *,
                 push: PushSpec | None = None, fps: float = DEFAULT_FPS,
                 realtime_factor: float = 1.0, n_steps: int | None = None,
                 push_hold_s: float = 0.2, stop=None) -> None:
        check_range("fps", fps, 1.0, 120.0, unit="1/s")
        self.viewer = viewer
        self.rtf = check_realtime_factor(realtime_factor)
        self.period_s = 1.0 / fps  # between frames, wall time [s]
        self.omega = float(omega)
        self.n_steps = n_steps
        self.push_hold_s = push_hold_s
        self.stop = stop
        self.push = push if push is not None and push.ratio > 0 else None
        self.dt = float(plant.dt)
        self.robot = getattr(plant, "robot", None) if hasattr(plant, "sim") else None
        self.push_frame = getattr(getattr(plant, "params", None), "push_frame", None)
        self.scene = _Scene(self.robot, self.robot is None, ("com", "cop", "dcm", "push", "plan"))
        self._init = init
        self.frames = self.skipped = self.reanchored = 0
        self.max_lag_s = self.wall_s = self.sim_s = 0.0
        self._i: int | None = None
        self._z = float(init.z_stance)
        self._plan = None
        self._push: tuple[float, float] | None = None
        self._push_until = -math.inf
        self._follow: float | None = None
        self._t_frame = 0.0
        self._next_t = -math.inf
        self._next_wall = -math.inf
        self._wall0: float | None = None
        self._wall_start = 0.0
        self._t0 = 0.0
        self._texts: dict[str, str] = {}
        self.broken: str | None = None
        self._foot: dict[int, float] = {}  # step -> foothold x (the point-mass swing foot)

    def _stop(self) -> bool:
        return bool(self.stop()) if self.stop is not None else False

    # ------------------------------------------------------------------ hook
    def __call__(self, tick, plant) -> bool:
        t, i, t_i, m, plan = tick
        if i != self._i and self.broken is None:
            self._new_step(i, plant)
        if plan is not None:
            self._plan = plan
        if self.push is not None:
            # the pulse runs on the push clock: from t_start_s after the push step began, for
            # duration_s of time, across a touchdown (pinwalk.params.PushSpec)
            if i == self.push.step and getattr(self, "_push_step_t0", None) is None:
                self._push_step_t0 = t - t_i
            t0 = getattr(self, "_push_step_t0", None)
            if t0 is not None and self.push.overlap_s(t - t0 - self.dt, self.dt) > 0.0:
                self._push = (self.push.force_x_N, self.push.force_z_N)
                self._push_until = t + self.push_hold_s
        if t < self._next_t:
            return self._stop()
        now = time.perf_counter()
        if self._wall0 is None:
            self._wall0, self._t0, self._wall_start = now, t, now
        if math.isinf(self.rtf):
            if now < self._next_wall:
                return self._stop()
            self._next_wall = now + self.period_s
        else:
            lag = now - (self._wall0 + (t - self._t0) / self.rtf)
            if lag < 0.0:
                time.sleep(-lag)
            else:
                self.max_lag_s = max(self.max_lag_s, lag)
                if lag > 2.0 * self.period_s:  # the simulation is slower: accept the lag
                    self._wall0 = now - (t - self._t0) / self.rtf
                    self.reanchored += 1
                elif lag > self.period_s:  # the display is slow: skip, the walk catches up
                    self.skipped += 1
                    self._next_t = t + self.period_s * self.rtf
                    return self._stop()
        # as fast as possible: also at most one frame per 1/fps simulated
        self._next_t = t + self.period_s * (1.0 if math.isinf(self.rtf) else self.rtf)
        try:
            self.draw(t, i, t_i, self._z, m, plant)
        except ViewerUnavailable as e:  # the server went away: the walk goes on, undrawn
            self.broken = str(e)
            self._next_t = math.inf
            print(f"live view stopped: {e}; the walk goes on", file=sys.stderr, flush=True)
        self.wall_s = time.perf_counter() - self._wall_start
        self.sim_s = t - self._t0
        return self._stop()

    # ------------------------------------------------------------------ drawing
    def build(self) -> None:
        """Send the scene's objects (done at the walk's first call)."""
        v = self.viewer
        v.reset()
        # the server sends a joining browser its scene tree in the order its nodes were first
        # named: the robot's node first, so that it comes before the markers and the footsteps
        # (which grow with the walk; a browser joining step 40 of a walk drew the robot after
        # ~120 messages, 1.2 s, instead of ~20)
        if self.scene.robot is not None:
            v.vis[f"{self.scene.WORLD}/robot"].set_transform(np.eye(4))
        # hidden before their objects exist (in the commands' order), so that a browser never
        # draws them at the origin before the first frame
        R = self.scene.ROOT
        for path in (f"{R}/push", f"{R}/plan", f"{R}/cop", f"{R}/dcm", "/meshcat/labels/push"):
            v.vis[path].set_transform(_node_matrix(_Pose(visible=False)))
        x0 = float(self._init.x0)
        self.scene.build(v.vis, x0 - 4.0, x0 + 12.0)
        for x in (self._init.z_stance, self._init.z_swing):
            self._add("taken", x)
        self._text("push", "PUSH")

    def _text(self, name: str, text: str) -> None:
        """A text label at a fixed place in the view (outside the followed world; Meshcat
        draws it black on a transparent square)."""
        if self._texts.get(name) == text:
            return
        self._texts[name] = text
        # alphaTest / depthWrite: the transparent part of a label hides nothing behind it
        mat = mg.MeshBasicMaterial(map=_TextTexture(text), transparent=True, alphaTest=0.05,
                                   depthWrite=False)
        self.viewer.vis[f"/meshcat/labels/{name}"].set_object(_Plane(*_LABEL_SIZE_M), mat)

    def _add(self, kind: str, x: float) -> None:
        path = self.scene.add_footstep(self.viewer.vis, kind, x)
        self.viewer.send({path: _Pose(_translation(x, 0.0, 0.0))})

    def _new_step(self, i: int, plant: Plant) -> None:
        if self._i is None:
            self.build()
        elif self._plan is not None:  # a touchdown: the step that ended planned this foothold
            planned = self._z + self._plan.decision.L
            if self.robot is not None:
                self._z = float(self.scene.frame_position(f"{plant.stance}_sole",
                                                          plant.sim.q)[0])
            else:
                self._z = planned
            self._add("planned", planned)
            self._add("taken", self._z)
        self._foot[i] = self._z
        self._foot.setdefault(i - 1, float(self._init.z_swing))
        self._i = i

    def draw(self, t: float, i: int, t_i: float, z_i: float, m, plant: Plant) -> None:
        """Send one frame: the plant's state now."""
        s = _State()
        d = self._plan.decision if self._plan is not None else None
        if self.robot is not None:
            s.q = plant.sim.q
        else:
            T = d.T if d is not None and math.isfinite(d.T) and d.T > 0 else math.inf
            z_next = z_i + (d.L if d is not None else 0.0)
            s.body = np.array([m.x, m.y, -m.theta])
            s.feet = point_mass_feet(i, z_i, self._foot.get(i - 1, z_i), z_next,
                                     min(max(t_i / T, 0.0), 1.0))
        s.com = np.array([m.x, 0.0, m.y])
        s.cop = float(m.cop)
        s.dcm = m.x + m.xd / self.omega
        if d is not None and math.isfinite(d.L) and d.L != 0.0:
            s.plan_x = z_i + d.L
        pushing = self._push is not None and t <= self._push_until + 1e-12
        if pushing:
            s.push = self._push
        # the camera: a first-order filter of the CoM x
        if self._follow is None:
            self._follow = m.x
        else:
            self._follow += min(1.0, (t - self._t_frame) / LIVE_FOLLOW_TAU_S) * (m.x - self._follow)
        self._t_frame = t
        s.follow_x = self._follow
        s.push_point = s.com
        poses = self.scene.poses(s)
        if pushing and self.robot is not None and self.push_frame:
            p = self.scene.frame_position(self.push_frame)
            fx, fz = self._push
            poses[f"{self.scene.ROOT}/push"] = _Pose(
                _translation(p[0], MARKER_Y_M, p[2]) @ _rot_y(-math.atan2(fz, fx)))
        lo, hi = self.scene.ground_extent
        if not lo + 4.0 < m.x < hi - 4.0:
            self.scene.build_ground(self.viewer.vis, m.x - 6.0, m.x + 12.0)
        self._text("time", f"t = {t:.1f} s")
        self._text("step", f"step {i}" + (f" of {self.n_steps}" if self.n_steps else ""))
        for name, (x, z) in _LABEL_AT.items():
            poses[f"/meshcat/labels/{name}"] = _Pose(_translation(x, _LABEL_Y_M, z) @ _LABEL_R,
                                                     visible=name != "push" or pushing)
        self.viewer.send(poses)
        self.frames += 1

    def finish(self, result: WalkResult, plant: Plant) -> None:
        """After the walk: the last landing's footsteps (the loop ends at it, no tick follows)
        and the final state (after a fall the last tick is no display frame)."""
        if self.broken is not None or not result.steps:
            return
        last = result.steps[-1]
        z = last.z_i
        try:
            if last.complete and self._i == last.i:
                self._add("planned", last.z_i + last.info.get("L_plan", last.L))
                self._add("taken", last.z_i + last.L)
                z = last.z_i + last.L
            t = float(result.signals["t"][-1]) if result.signals else self._t_frame
            self.draw(t, last.i, 0.0, z, plant.measure(), plant)
            status = ("FELL" if result.fell else "NUMERICAL FAILURE"
                      if result.numerical_failure else "INTERRUPTED" if result.interrupted
                      else None)
            if status is not None:  # the last label line says how the walk ended
                self._text("push", status)
                x, z_label = _LABEL_AT["push"]
                self.viewer.send({"/meshcat/labels/push": _Pose(
                    _translation(x, _LABEL_Y_M, z_label) @ _LABEL_R)})
        except ViewerUnavailable as e:
            self.broken = str(e)
            print(f"live view stopped: {e}", file=sys.stderr, flush=True)

    def report(self) -> str:
        """One line: frames, display rate, pacing achieved."""
        rate = self.frames / self.wall_s if self.wall_s > 0 else math.nan
        pace = self.sim_s / self.wall_s if self.wall_s > 0 else math.nan
        target = "as fast as possible" if math.isinf(self.rtf) else f"target {self.rtf:g}x"
        return (f"live view: {self.frames} frames at {rate:.1f} Hz; walk at {pace:.2f}x real "
                f"time ({target}); {self.skipped} frames skipped, {self.reanchored} clock "
                f"re-anchors, max lag {1e3 * self.max_lag_s:.0f} ms; {self.viewer.messages} "
                "Meshcat commands sent")

    def __repr__(self) -> str:
        return (f"LiveWalkView(fps={1 / self.period_s:g}, realtime_factor={self.rtf:g}, "
                f"robot={self.robot is not None})")


#: live text labels: a square plane [m] (Meshcat draws the text on a square canvas)
_LABEL_SIZE_M = (0.7, 0.7)
#: where the labels sit in the view, (x, z) in the plane facing the camera [m]
_LABEL_AT = {"time": (-1.05, 0.58), "step": (-1.05, 0.47), "push": (-1.05, 0.36)}
#: the labels' plane, y [m] (in front of the orbit target), and their rotation to face −y
_LABEL_Y_M = -1.2
_LABEL_R = tf.rotation_matrix(math.pi / 2, [1.0, 0.0, 0.0])
