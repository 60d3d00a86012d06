"""Meshcat viewer: a self-contained ``replay.html`` of a walk, and a live viewer.

Two ways to look at a run (DESIGN §6, issue 7):

* :func:`write_replay_html` records a :class:`ReplayFrames` as a Meshcat animation (~30 fps,
  subsampled from the 1 kHz log) and writes *one* HTML file: three.js, the Meshcat viewer and
  every scene command are inlined, so it plays offline from ``file://``, looping. No Meshcat
  server is needed to write it — the scene commands are recorded in memory
  (:class:`_RecordingWindow`) with deterministic object ids, so the same input gives the same
  bytes.
* :class:`LiveViewer` starts (or attaches to) a Meshcat server and moves the scene to frame k
  while a simulation runs. If no server can be started or reached it raises
  :class:`ViewerUnavailable`, so the caller can fall back to the HTML replay.

What is drawn (world frame: x forward, z up; the sagittal plane is y = 0):

* the multibody robot (its visual geometries posed by ``forwardKinematics`` +
  ``updateGeometryPlacements``) **or** a point-mass walker: a body box at the CoM (x, z) rotated
  by its pitch and two leg lines from the hip (= CoM) to the two feet;
* CoM (yellow sphere), CoP (red flat box on the ground), divergent-component ground point
  z_i + q (magenta sphere on the ground), footsteps planned (grey outlines) and taken (green
  plates, appearing at touchdown), the push as an arrow ending at its application point, shown
  only while the push acts (at least ``push_hold_s`` so a 50 ms pulse is visible at 30 fps);
* a ground plane with a 0.5 m grid spanning the walk. Meshcat's own grid and axes are hidden.

Markers are drawn in the plane y = ``MARKER_Y_M`` (between the robot and the camera) so the
robot's body does not hide them. The camera looks along +y at the sagittal plane, slightly from
above (so footprints on the ground are visible), and follows the CoM horizontally: the animation
shifts the node ``/meshcat/world`` (everything drawn) by −x_CoM(t), smoothed over 0.4 s, since
Meshcat's orbit camera always looks at the world origin (moving ``/Cameras/default`` instead
turns the view, verified by screenshots).

Meshcat's set_animation API is used as documented in meshcat-python 0.3.2; its server's own
``static_html`` is not used because it emits the animation before the objects it animates and
loads every command through asynchronous ``fetch`` calls.
"""

from __future__ import annotations

import base64
import math
import pathlib
import re
import threading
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

from pinwalk.output.files import atomic_write

if TYPE_CHECKING:  # pragma: no cover
    from pinwalk.gait import WalkResult
    from pinwalk.multibody.model import Robot

__all__ = [
    "MARKER_Y_M",
    "LiveViewer",
    "ReplayFrames",
    "ViewerUnavailable",
    "build_replay_html",
    "write_replay_html",
]

#: y of the marker plane [m]: in front of the robot (the camera is on the −y side).
MARKER_Y_M = -0.3
#: default animation frame rate [1/s]
DEFAULT_FPS = 30.0
#: camera position relative to the followed point [m]: along −y, slightly raised
CAMERA_OFFSET_M = (0.0, -3.6, 0.8)
#: vertical field of view of the camera [deg] (Meshcat's default is 75)
CAMERA_FOV_DEG = 40.0
#: height of the followed point (orbit target) above the ground [m]
CAMERA_TARGET_Z_M = 0.75
#: peak lift of a drawn point-mass swing foot [m]
SWING_LIFT_M = 0.08

_COLORS = {
    "com": 0xF2C200, "cop": 0xD62728, "dcm": 0xC020C0, "planned": 0x606060,
    "taken": 0x2CA02C, "push": 0xFF7F0E, "body": 0x8C8C99, "leg0": 0x3366E6, "leg1": 0xE65933,
    "ground": 0xEDEDED, "grid": 0xB0B0B0,
}
_UUID_RE = re.compile(r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")


class ViewerUnavailable(RuntimeError):
    """No Meshcat server could be started or reached; use :func:`write_replay_html` instead."""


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
        footsteps_planned: planned foothold centres x [m] (drawn as outlines, always).
        footsteps_taken: foothold centres x actually stepped on [m] (solid plates).
        footsteps_taken_t: time each taken foothold appears [s] (touchdown); None = always.
        push_force: external push (N, 2) = (f_x, f_z) [N], zero when inactive.
        push_point: push application point (N, 3) [m]; None = the CoM.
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
        self.footsteps_planned = [float(x) for x in self.footsteps_planned]
        self.footsteps_taken = [float(x) for x in self.footsteps_taken]
        if self.footsteps_taken_t is not None:
            self.footsteps_taken_t = [float(x) for x in self.footsteps_taken_t]
            if len(self.footsteps_taken_t) != len(self.footsteps_taken):
                raise ValueError("footsteps_taken_t must have one time per taken footstep")

    def __len__(self) -> int:
        return len(self.t)

    def __repr__(self) -> str:
        drawn = [k for k in ("q", "body", "feet", "com", "cop", "dcm", "push_force")
                 if getattr(self, k) is not None]
        return (f"ReplayFrames(N={len(self.t)}, t=[{self.t[0]:.3f}, {self.t[-1]:.3f}] s, "
                f"drawn={drawn}, planned={len(self.footsteps_planned)}, "
                f"taken={len(self.footsteps_taken)}, label={self.label!r})")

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

        Planned footsteps are the desired cycle's footholds z_1 + k L_c; taken footsteps are
        the measured z_i, each appearing at its touchdown.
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
            stance, swing = i % 2, 1 - i % 2
            T = rec.T if rec.complete else max(result.T_c, float(t_i[k]))
            u = min(max(float(t_i[k]) / T, 0.0), 1.0) if T > 0 else 1.0
            a = foot.get(i - 1, z_i[k])
            b = foot.get(i + 1, z_i[k] + result.L_c)
            feet[k, stance] = (z_i[k], 0.0)
            feet[k, swing] = (a + u * (b - a), swing_lift_m * math.sin(math.pi * u))
        com = np.column_stack([x, np.zeros_like(x), y])
        push_force = None
        if "push" in s and result.push is not None and np.any(s["push"]):
            on = np.asarray(s["push"], dtype=bool)[:, None]
            push_force = on * np.array([result.push.force_x_N, result.push.force_z_N])
        taken = [foot[i] for i in sorted(foot)]
        taken_t = [0.0 if i <= 1 else steps[i].t_start_s if i in steps else float(t[-1])
                   for i in sorted(foot)]
        n_plan = max(foot) + 1
        planned = [z1 + k * result.L_c for k in range(-1, n_plan)]
        return cls(t=t, body=np.column_stack([x, y, -theta]), feet=feet, com=com,
                   cop=np.asarray(s["cop"], dtype=float),
                   dcm=z_i + np.asarray(s["q"], dtype=float),
                   footsteps_planned=planned, footsteps_taken=taken, footsteps_taken_t=taken_t,
                   push_force=push_force,
                   label=f"{result.plant} / {result.stabilizer}")

    @classmethod
    def from_robot_log(cls, robot: Robot, t: np.ndarray, q: np.ndarray,
                       com: np.ndarray | None = None, cop: np.ndarray | None = None,
                       dcm: np.ndarray | None = None,
                       footsteps_planned: list[float] | None = None,
                       footsteps_taken: list[float] | None = None,
                       push_force: np.ndarray | None = None, *,
                       push_point: np.ndarray | None = None,
                       footsteps_taken_t: list[float] | None = None,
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
            footsteps_taken_t: touchdown time of each taken foothold [s]; None = always shown.
            label: HTML title.
        """
        q = np.asarray(q, dtype=float)
        if com is None:
            com = np.array([robot.com(qk)[0] for qk in q]) if q.ndim == 2 else None
        return cls(t=t, q=q, robot=robot, com=com, cop=cop, dcm=dcm,
                   footsteps_planned=list(footsteps_planned or []),
                   footsteps_taken=list(footsteps_taken or []),
                   footsteps_taken_t=footsteps_taken_t, push_force=push_force,
                   push_point=push_point, label=label)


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


@dataclass
class _Pose:
    """What one node does in one frame: rigid transform, optional scale, optional visibility."""

    T: np.ndarray | None = None
    scale: list[float] | None = None
    visible: bool | None = None


class _Scene:
    """Builds the Meshcat objects for a :class:`ReplayFrames` and poses them per sample."""

    WORLD = "world"
    ROOT = "world/pinwalk"

    def __init__(self, frames: ReplayFrames, push_hold_s: float = 0.2) -> None:
        self.push_hold_s = push_hold_s
        self._pin = None
        self.refresh(frames)

    def refresh(self, frames: ReplayFrames) -> None:
        """Recompute what depends on the whole log (ground extent, camera path, push)."""
        f = self.f = frames
        xs = [np.array(f.footsteps_planned + f.footsteps_taken)]
        for a in (f.com[:, 0] if f.com is not None else None,
                  f.body[:, 0] if f.body is not None else None, f.cop, f.dcm,
                  f.q[:, f.robot.idx_q["base_x"]] if f.q is not None else None):
            if a is not None:
                xs.append(a[np.isfinite(a)])
        allx = np.concatenate(xs)
        allx = allx if len(allx) else np.zeros(1)
        self.x_lo = math.floor((float(allx.min()) - 1.5) * 2) / 2
        self.x_hi = math.ceil((float(allx.max()) + 1.5) * 2) / 2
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
        fmax = 0.0
        if f.push_force is not None:
            fmax = float(np.max(np.linalg.norm(f.push_force, axis=1)))
        self.push_len = min(0.8, max(0.3, 0.002 * fmax))
        self.push_on = (np.linalg.norm(f.push_force, axis=1) > 0 if f.push_force is not None
                        else np.zeros(len(f.t), dtype=bool))

    # ------------------------------------------------------------------ objects
    def build(self, vis: meshcat.Visualizer) -> None:
        """Send every object, the camera placement and the hidden defaults to ``vis``."""
        f, R = self.f, self.ROOT
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [CAMERA_OFFSET_M[0], CAMERA_OFFSET_M[2], -CAMERA_OFFSET_M[1]])
        vis["/Cameras/default/rotated/<object>"].set_property("fov", CAMERA_FOV_DEG)
        self.build_ground(vis)
        self.build_footsteps(vis)
        if f.q is not None:
            self._build_robot(vis)
        if f.body is not None:
            vis[f"{R}/body"].set_object(mg.Box([0.26, 0.3, 0.46]), _mat(_COLORS["body"]))
        if f.feet is not None:
            for leg in (0, 1):
                c = _COLORS[f"leg{leg}"]
                vis[f"{R}/leg{leg}"].set_object(mg.Cylinder(1.0, 0.025), _mat(c))
                vis[f"{R}/foot{leg}"].set_object(mg.Box([0.2, 0.1, 0.04]), _mat(c))
        if f.com is not None:
            vis[f"{R}/com"].set_object(mg.Sphere(0.05), _mat(_COLORS["com"]))
        if f.cop is not None:
            vis[f"{R}/cop"].set_object(mg.Box([0.07, 0.07, 0.02]), _mat(_COLORS["cop"]))
        if f.dcm is not None:
            vis[f"{R}/dcm"].set_object(mg.Sphere(0.035), _mat(_COLORS["dcm"]))
        if f.push_force is not None:
            L = self.push_len
            shaft = L - 0.12
            T = tf.rotation_matrix(-math.pi / 2, [0.0, 0.0, 1.0])  # cylinder axis +y -> +x
            vis[f"{R}/push/shaft"].set_object(mg.Cylinder(shaft, 0.02), _mat(_COLORS["push"]))
            vis[f"{R}/push/shaft"].set_transform(_translation(-L + 0.5 * shaft, 0, 0) @ T)
            vis[f"{R}/push/head"].set_object(mg.Cylinder(0.12, 0.0, 0.0, 0.06),
                                             _mat(_COLORS["push"]))
            vis[f"{R}/push/head"].set_transform(_translation(-0.06, 0, 0) @ T)
            vis[f"{R}/push"].set_property("visible", False)

    def build_ground(self, vis: meshcat.Visualizer) -> None:
        """(Re)send the ground plane and its 0.5 m grid over [x_lo, x_hi]."""
        R = self.ROOT
        self.ground_extent = (self.x_lo, self.x_hi)
        w = self.x_hi - self.x_lo
        vis[f"{R}/ground/plane"].set_object(mg.Box([w, 2.0, 0.01]), _mat(_COLORS["ground"]))
        vis[f"{R}/ground/plane"].set_transform(
            _translation(0.5 * (self.x_lo + self.x_hi), 0.0, -0.006))
        pts = []
        for x in np.arange(self.x_lo, self.x_hi + 1e-9, 0.5):
            pts += [[x, -1.0, 0.0], [x, 1.0, 0.0]]
        for y in np.arange(-1.0, 1.0 + 1e-9, 0.5):
            pts += [[self.x_lo, y, 0.0], [self.x_hi, y, 0.0]]
        vis[f"{R}/ground/grid"].set_object(mg.LineSegments(
            mg.PointsGeometry(np.array(pts, dtype=np.float32).T),
            mg.LineBasicMaterial(color=_COLORS["grid"])))

    def build_footsteps(self, vis: meshcat.Visualizer) -> None:
        """(Re)send the footstep markers (planned outlines, taken plates)."""
        R = self.ROOT
        vis[f"{R}/steps"].delete()
        hx, hy = 0.11, 0.25
        loop = np.array([[-hx, -hy, 0.002], [hx, -hy, 0.002], [hx, hy, 0.002],
                         [-hx, hy, 0.002], [-hx, -hy, 0.002]], dtype=np.float32)
        for k, x in enumerate(self.f.footsteps_planned):
            p = vis[f"{R}/steps/planned{k:03d}"]
            p.set_object(mg.Line(mg.PointsGeometry(loop.T),
                                 mg.LineBasicMaterial(color=_COLORS["planned"], linewidth=2)))
            p.set_transform(_translation(x, 0.0, 0.0))
        for k, x in enumerate(self.f.footsteps_taken):
            p = vis[f"{R}/steps/taken{k:03d}"]
            p.set_object(mg.Box([2 * hx - 0.02, 2 * hy - 0.02, 0.004]),
                         _mat(_COLORS["taken"], 0.85))
            p.set_transform(_translation(x, 0.0, 0.0))

    def _build_robot(self, vis: meshcat.Visualizer) -> None:
        # lazy: a point-mass replay needs no Pinocchio
        import pinocchio as pin
        from pinocchio.visualize import MeshcatVisualizer

        robot = self.f.robot
        pv = MeshcatVisualizer(robot.model, collision_model=None, visual_model=robot.visual_model)
        pv.viewer = vis
        pv.loadViewerModel(rootNodeName=f"{self.WORLD}/robot")
        self._pin = (pin, pv, robot.model.createData(), robot.visual_model.createData())

    # ------------------------------------------------------------------ poses
    def poses(self, k: int, tau: float | None = None) -> dict[str, _Pose]:
        """Node poses of sample k (``tau`` = the frame time [s] for time-windowed markers)."""
        f, R = self.f, self.ROOT
        tau = float(f.t[k]) if tau is None else tau
        out: dict[str, _Pose] = {}
        if self._pin is not None:
            pin, pv, data, gdata = self._pin
            pin.forwardKinematics(f.robot.model, data, f.q[k])
            pin.updateGeometryPlacements(f.robot.model, data, f.robot.visual_model, gdata)
            for i, go in enumerate(f.robot.visual_model.geometryObjects):
                T = gdata.oMg[i].homogeneous.copy()
                scale = np.asarray(go.meshScale, dtype=float)
                name = pv.getViewerNodeName(go, pin.GeometryType.VISUAL)
                out[name] = _Pose(T, None if np.allclose(scale, 1.0) else scale.tolist())
        if f.body is not None:
            x, z, pitch = f.body[k]
            T = _translation(x, 0.0, z) @ _rot_y(pitch)
            out[f"{R}/body"] = _Pose(T)
        if f.feet is not None:
            hip = (np.array([f.body[k, 0], 0.0, f.body[k, 1]]) if f.body is not None
                   else f.com[k])
            for leg in (0, 1):
                y = 0.09 if leg == 0 else -0.09
                fx, fz = f.feet[k, leg]
                T, s = _segment(hip + [0.0, y, 0.0], np.array([fx, y, fz + 0.02]))
                out[f"{R}/leg{leg}"] = _Pose(T, s)
                out[f"{R}/foot{leg}"] = _Pose(_translation(fx, y, fz + 0.02))
        if f.com is not None:
            out[f"{R}/com"] = _Pose(_translation(f.com[k, 0], MARKER_Y_M, f.com[k, 2]))
        if f.cop is not None and np.isfinite(f.cop[k]):
            out[f"{R}/cop"] = _Pose(_translation(f.cop[k], MARKER_Y_M, 0.01))
        if f.dcm is not None and np.isfinite(f.dcm[k]):
            out[f"{R}/dcm"] = _Pose(_translation(f.dcm[k], MARKER_Y_M, 0.035))
        if f.push_force is not None:
            # every frame gets a pose (three.js tracks that start late misbehave in Meshcat)
            on = np.flatnonzero(self.push_on & (f.t <= tau + 1e-9)
                                & (f.t >= tau - self.push_hold_s))
            j = int(on[-1]) if len(on) else k
            fx, fz = f.push_force[j] if len(on) else (1.0, 0.0)
            p = self._push_point(k)  # the arrow ends at the current application point
            T = _translation(p[0], MARKER_Y_M, p[2]) @ _rot_y(-math.atan2(fz, fx))
            out[f"{R}/push"] = _Pose(T, visible=bool(len(on)))
        if f.footsteps_taken_t is not None:
            for i, ts in enumerate(f.footsteps_taken_t):
                out[f"{R}/steps/taken{i:03d}"] = _Pose(visible=bool(ts <= tau + 1e-9))
        # camera following: shift the whole world so that the followed point sits at the
        # origin, which is where Meshcat's orbit camera looks (OrbitControls.lookAt is in
        # world coordinates, so moving the camera node instead turns the view)
        out[self.WORLD] = _Pose(_translation(-float(self.follow_x[k]), 0.0, -CAMERA_TARGET_Z_M))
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

    def get_scene(self, title: str = "MeshCat") -> str:
        """A self-contained HTML page (viewer JS inlined, commands decoded synchronously)."""
        js_path = pathlib.Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
        main_js = js_path.read_text(encoding="utf-8")
        calls = "\n".join(
            f'viewer.handle_command_bytearray(_b64("{base64.b64encode(c).decode()}"));'
            for c in self.commands())
        title = re.sub(r"[<>&\"]", "", title)
        return f"""<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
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
</body>
</html>
"""


def build_replay_html(frames: ReplayFrames, *, fps: float = DEFAULT_FPS,
                      push_hold_s: float = 0.2, loop: bool = True) -> str:
    """The replay page as a string (see :func:`write_replay_html`)."""
    if not (math.isfinite(fps) and 1.0 <= fps <= 240.0):
        raise ValueError(f"fps = {fps!r} is outside the allowed range [1, 240] 1/s")
    window = _RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    scene = _Scene(frames, push_hold_s=push_hold_s)
    scene.build(vis)
    idx, taus = scene.frame_indices(fps)
    first = scene.poses(int(idx[0]), float(taus[0]))
    _apply_live(vis, first)  # the still scene, before the animation starts
    anim = Animation(default_framerate=fps)
    for j, (k, tau) in enumerate(zip(idx, taus, strict=True)):
        with anim.at_frame(vis, j) as frame:
            for path, p in scene.poses(int(k), float(tau)).items():
                node = frame[path]
                if p.T is not None:
                    node.set_transform(p.T)
                if p.scale is not None:
                    node.set_property("scale", "vector3", [float(v) for v in p.scale])
                if p.visible is not None:
                    node.set_property("visible", "boolean", bool(p.visible))
    # repetitions = inf: three.js loops forever (0 would play once)
    window.send(SetAnimation(anim, play=True, repetitions=math.inf if loop else 1))
    return window.get_scene(title=frames.label)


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
        (``file://``). Same input, same bytes.
    """
    path = pathlib.Path(path)
    html = build_replay_html(frames, fps=fps, push_hold_s=push_hold_s, loop=loop)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, lambda tmp: tmp.write_text(html, encoding="utf-8"))


# ---------------------------------------------------------------------------------- live
def _apply_live(vis: meshcat.Visualizer, poses: dict[str, _Pose]) -> None:
    for path, p in poses.items():
        node = vis[path]
        if p.T is not None:
            T = p.T if p.scale is None else p.T @ np.diag([*p.scale, 1.0])
            node.set_transform(T)
        if p.visible is not None:
            node.set_property("visible", bool(p.visible))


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


class LiveViewer:
    """Live Meshcat view of a run: call :meth:`show` with the growing frames as it simulates.

    Args:
        zmq_url: a running Meshcat server (e.g. ``"tcp://127.0.0.1:6000"`` from
            ``meshcat-server``); None = start one as a subprocess (stopped by :meth:`close`
            or at exit).
        timeout_s: how long to wait for the server [s].
        push_hold_s: see :func:`write_replay_html`.

    Raises:
        ViewerUnavailable: no server could be started or reached; the message says why.

    The web URL is printed (and kept in :attr:`url`); open it in a browser.
    """

    def __init__(self, zmq_url: str | None = None, *, timeout_s: float = 5.0,
                 push_hold_s: float = 0.2) -> None:
        # lazy: only the live viewer starts or talks to a server
        from meshcat.servers.zmqserver import start_zmq_server_as_subprocess
        from meshcat.visualizer import ViewerWindow

        self._proc = None
        self._scene: _Scene | None = None
        self._frames_id: int | None = None
        self._n_steps = (-1, -1)
        self.push_hold_s = push_hold_s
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
        window = ViewerWindow(zmq_url=zmq_url, start_server=False, server_args=[])
        import zmq  # lazy: only the live viewer talks to a server

        window.zmq_socket.setsockopt(zmq.RCVTIMEO, int(timeout_s * 1000))
        window.zmq_socket.setsockopt(zmq.LINGER, 0)
        self.vis = meshcat.Visualizer(window=window)
        self._timeout_s = timeout_s

    def show(self, frames: ReplayFrames, k: int = -1) -> None:
        """Move the scene to sample ``k`` of ``frames`` (default: the latest).

        The scene objects are (re)built when ``frames`` is a new object, and the footstep
        markers when their number changed.
        """
        import zmq  # lazy: only the live viewer talks to a server

        try:
            if self._scene is None or self._frames_id != id(frames):
                self.vis[_Scene.WORLD].delete()
                self._scene = _Scene(frames, push_hold_s=self.push_hold_s)
                self._scene.build(self.vis)
                self._frames_id = id(frames)
                self._n_steps = (len(frames.footsteps_planned), len(frames.footsteps_taken))
            else:
                self._scene.refresh(frames)
                n = (len(frames.footsteps_planned), len(frames.footsteps_taken))
                if n != self._n_steps:
                    self._scene.build_footsteps(self.vis)
                    self._n_steps = n
                lo, hi = self._scene.ground_extent
                if self._scene.x_lo < lo or self._scene.x_hi > hi:
                    self._scene.build_ground(self.vis)
            k = k % len(frames)
            _apply_live(self.vis, self._scene.poses(k))
        except zmq.Again:
            raise ViewerUnavailable(f"the Meshcat server at {self.zmq_url} stopped answering "
                                    f"(no reply within {self._timeout_s:g} s)") from None

    def close(self) -> None:
        """Stop the server this viewer started (if any)."""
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
