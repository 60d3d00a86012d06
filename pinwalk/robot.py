"""The seven-link planar biped as a Pinocchio model with a planar floating base.

:func:`load_robot` parses ``robots/seven_link.urdf`` (fixed base, 6 revolute pitch joints) and
prepends a planar floating base made of **three separate one-dof joints**
``base_x`` (PX) -> ``base_z`` (PZ) -> ``base_pitch`` (RY) with massless intermediate bodies, so
``q = v`` coordinates are Euclidean (nq = nv = 9). A ``JointModelComposite`` base is *not* used:
in Pinocchio 4.1 its time-variation Jacobians (``dJ``, ``dA_G``) are wrong (shared notes §1.6;
``tests/test_robot.py`` pins both facts).

Conventions: x forward, z up, pitch about +y. A positive pitch rotates z toward x; seen with x to
the right and z up (y into the page) that is *clockwise*, the opposite sense of the thesis'
counter-clockwise angles. Planar quantities are ordered ``(x, z, pitch)`` = rows ``[0, 2, 4]`` of
Pinocchio's 6-d ``[linear; angular]`` vectors expressed in ``LOCAL_WORLD_ALIGNED``.

Style: model/data split. :class:`Robot` owns an immutable ``model`` (plus visual/collision
geometry models for a Meshcat viewer) and one ``data`` workspace used by its helper methods;
a simulator or controller that runs concurrently should use its own ``robot.model.createData()``.
"""

from __future__ import annotations

import math
import pathlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .errors import ModelError, check_range

__all__ = [
    "ACTUATED_JOINTS",
    "BASE_JOINTS",
    "CONTACT_POINTS",
    "DEFAULT_URDF",
    "FOOT_FRAMES",
    "PLANAR_ROWS",
    "SIDES",
    "PostureTargets",
    "Robot",
    "load_robot",
]

#: Default URDF shipped with the repository.
DEFAULT_URDF = pathlib.Path(__file__).resolve().parent.parent / "robots" / "seven_link.urdf"
#: Planar rows (x, z, pitch) of a Pinocchio 6-d [linear; angular] vector.
PLANAR_ROWS = (0, 2, 4)
SIDES = ("left", "right")
BASE_JOINTS = ("base_x", "base_z", "base_pitch")
ACTUATED_JOINTS = tuple(f"{s}_{j}" for s in SIDES for j in ("hip", "knee", "ankle"))
#: Per foot: heel, toe and sole-centre frame names (sole centre = thesis z_i).
FOOT_FRAMES = {s: {"heel": f"{s}_heel", "toe": f"{s}_toe", "sole": f"{s}_sole"} for s in SIDES}
#: The four candidate contact points, in the order every contact array uses.
CONTACT_POINTS = ("left_heel", "left_toe", "right_heel", "right_toe")
#: Frames a valid URDF must provide (besides the actuated joints).
REQUIRED_FRAMES = ("torso", "pelvis", "shoulder", "head_top") + tuple(
    f"{s}_{k}" for s in SIDES for k in ("thigh", "shank", "foot", "heel", "toe", "sole")
)


@dataclass(frozen=True)
class PostureTargets:
    """Targets of the posture inverse kinematics (all in the world frame).

    Attributes:
        step_length_m: horizontal distance between the two sole centres [m]; the left foot is
            ahead at ``+step_length_m/2``, the right one behind at ``-step_length_m/2``.
            0 = feet side by side (standing).
        com_height_m: whole-body CoM height above the ground [m] (thesis h).
        com_x_m: CoM abscissa [m]; default 0 = midway between the sole centres.
        torso_pitch_rad: torso (base) pitch [rad], 0 = upright.
    """

    step_length_m: float = 0.0
    com_height_m: float = 1.0
    com_x_m: float = 0.0
    torso_pitch_rad: float = 0.0


#: Nominal standing posture: feet together, CoM over the sole centres, knees slightly bent.
STANDING = PostureTargets(step_length_m=0.0, com_height_m=1.03)
#: Nominal walking posture: double support, one thesis step L_c = 0.5 m, CoM at h = 1.0 m.
WALKING = PostureTargets(step_length_m=0.5, com_height_m=1.0)


def _validate_urdf_text(text: str, origin: str) -> ET.Element:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"malformed URDF XML in {origin}: {exc}") from None
    if root.tag != "robot":
        raise ModelError(f"{origin}: root element is <{root.tag}>, expected <robot>")
    return root


def _check_names(root: ET.Element, origin: str) -> None:
    joints = {j.get("name"): j for j in root.iter("joint")}
    links = {lk.get("name") for lk in root.iter("link")}
    missing_j = [n for n in ACTUATED_JOINTS if n not in joints]
    missing_f = [n for n in REQUIRED_FRAMES if n not in links]
    if missing_j or missing_f:
        parts = []
        if missing_j:
            parts.append(f"joints {missing_j}")
        if missing_f:
            parts.append(f"frames (links) {missing_f}")
        raise ModelError(f"{origin} lacks required " + " and ".join(parts))
    for n in ACTUATED_JOINTS:
        j = joints[n]
        if j.get("type") != "revolute":
            raise ModelError(
                f"{origin}: joint {n!r} has type {j.get('type')!r}, expected 'revolute'"
            )
        axis = j.find("axis")
        axis_text = axis.get("xyz", "1 0 0") if axis is not None else "1 0 0"
        xyz = [float(t) for t in axis_text.split()]
        if not np.allclose(xyz, [0.0, 1.0, 0.0]):
            raise ModelError(f"{origin}: joint {n!r} has axis {xyz}, expected pitch axis [0, 1, 0]")


def _planar_base() -> tuple[pin.Model, int]:
    base = pin.Model()
    base.name = "planar_base"
    jx = base.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), BASE_JOINTS[0])
    jz = base.addJoint(jx, pin.JointModelPZ(), pin.SE3.Identity(), BASE_JOINTS[1])
    jb = base.addJoint(jz, pin.JointModelRY(), pin.SE3.Identity(), BASE_JOINTS[2])
    return base, base.addJointFrame(jb, 0)


@dataclass(repr=False)
class Robot:
    """Planar seven-link biped: Pinocchio model, geometry, indices and kinematic helpers.

    Attributes:
        model: ``pin.Model`` with the planar base prepended (nq = nv = 9).
        data: a ``pin.Data`` workspace for this object's helper methods.
        visual_model, collision_model: ``pin.GeometryModel`` (boxes/cylinders from the URDF).
        urdf: where the description came from (a path or ``"<string>"``).
        mass: total mass [kg].
        idx_q, idx_v: configuration / velocity index of every 1-dof joint, by joint name.
        base_v: velocity indices of the unactuated base (x, z, pitch).
        actuated_v: velocity indices of :data:`ACTUATED_JOINTS` in that order.
        S: selection matrix (6 x nv), ``S v`` = actuated joint velocities.
        frame_ids: Pinocchio frame index by name for every frame in the model.
        tau_max: actuated torque limits [N m] (6,), from the URDF ``effort``.
        q_min, q_max: actuated position limits [rad] (6,); v_max: velocity limits [rad/s] (6,).
        q_standing, q_walking: nominal postures (nq,) found by :meth:`solve_posture` at load.
    """

    model: pin.Model
    visual_model: pin.GeometryModel
    collision_model: pin.GeometryModel
    urdf: str
    data: pin.Data = field(init=False)
    mass: float = field(init=False)
    idx_q: dict[str, int] = field(init=False)
    idx_v: dict[str, int] = field(init=False)
    base_v: np.ndarray = field(init=False)
    actuated_v: np.ndarray = field(init=False)
    S: np.ndarray = field(init=False)
    frame_ids: dict[str, int] = field(init=False)
    tau_max: np.ndarray = field(init=False)
    q_min: np.ndarray = field(init=False)
    q_max: np.ndarray = field(init=False)
    v_max: np.ndarray = field(init=False)
    q_standing: np.ndarray = field(init=False)
    q_walking: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        m = self.model
        self.data = m.createData()
        self.mass = float(pin.computeTotalMass(m))
        self.idx_q, self.idx_v = {}, {}
        for name in BASE_JOINTS + ACTUATED_JOINTS:
            if not m.existJointName(name):
                raise ModelError(f"{self.urdf}: model has no joint {name!r}")
            j = m.joints[m.getJointId(name)]
            if j.nq != 1 or j.nv != 1:
                raise ModelError(f"{self.urdf}: joint {name!r} must have 1 dof, has nq={j.nq}")
            self.idx_q[name], self.idx_v[name] = j.idx_q, j.idx_v
        self.base_v = np.array([self.idx_v[n] for n in BASE_JOINTS])
        self.actuated_v = np.array([self.idx_v[n] for n in ACTUATED_JOINTS])
        self.actuated_q = np.array([self.idx_q[n] for n in ACTUATED_JOINTS])
        self.S = np.zeros((len(ACTUATED_JOINTS), m.nv))
        self.S[np.arange(len(ACTUATED_JOINTS)), self.actuated_v] = 1.0
        self.frame_ids = {f.name: i for i, f in enumerate(m.frames)}
        for name in REQUIRED_FRAMES:
            if name not in self.frame_ids:
                raise ModelError(f"{self.urdf}: model has no frame {name!r}")
        self.tau_max = np.asarray(m.upperEffortLimit)[self.actuated_v].copy()
        self.q_min = np.asarray(m.lowerPositionLimit)[self.actuated_q].copy()
        self.q_max = np.asarray(m.upperPositionLimit)[self.actuated_q].copy()
        self.v_max = np.asarray(m.velocityLimit)[self.actuated_v].copy()
        self.q_standing = self.solve_posture(STANDING)
        self.q_walking = self.solve_posture(WALKING)

    # ------------------------------------------------------------------ basic accessors
    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def gravity(self) -> float:
        """Magnitude of gravity [m/s^2] along −z (thesis 9.8 by default, see load_robot)."""
        return float(-self.model.gravity.linear[2])

    def frame_id(self, name: str) -> int:
        """Frame index by name; :class:`ModelError` naming the frame if it does not exist."""
        try:
            return self.frame_ids[name]
        except KeyError:
            raise ModelError(f"robot has no frame {name!r}") from None

    def neutral(self) -> np.ndarray:
        """Zero configuration (straight legs, base at the origin)."""
        return pin.neutral(self.model)

    def joint_angles(self, q: np.ndarray) -> np.ndarray:
        """Actuated joint angles [rad] in :data:`ACTUATED_JOINTS` order."""
        return np.asarray(q)[self.actuated_q]

    # ------------------------------------------------------------------ kinematics
    def com(self, q: np.ndarray, v: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Whole-body CoM position [m] and velocity [m/s], both (3,) in the world frame."""
        if v is None:
            v = np.zeros(self.nv)
        c = pin.centerOfMass(self.model, self.data, q, v)
        return c.copy(), self.data.vcom[0].copy()

    def centroidal_map(self, q: np.ndarray) -> np.ndarray:
        """Centroidal momentum matrix A_G (6, nv): ``h_G = A_G v`` = [linear; angular about CoM]."""
        return pin.computeCentroidalMap(self.model, self.data, q).copy()

    def centroidal_map_time_variation(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """dA_G/dt (6, nv), from ``pin.computeCentroidalMapTimeVariation``.

        Pinocchio 4.1 pitfall (found here, ``tests/test_robot.py`` pins it): that function reads
        a stale ``data.vcom[0]`` left by an earlier ``centerOfMass(q, v)`` or
        ``computeCentroidalMomentum`` on the same ``Data`` and then returns a wrong dA_G. We zero
        ``data.vcom[0]`` first, which restores the fresh-``Data`` result (= finite differences).
        """
        self.data.vcom[0] = np.zeros(3)
        return pin.computeCentroidalMapTimeVariation(self.model, self.data, q, v).copy()

    def centroidal_bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Momentum-rate bias ``dA_G v`` (6,) = ``computeCentroidalMomentumTimeVariation(q, v, 0)``.

        Then ``hdot_G = A_G vdot + dA_G v``.
        """
        dh = pin.computeCentroidalMomentumTimeVariation(self.model, self.data, q, v, 0.0 * v)
        return dh.vector.copy()

    def centroidal_momentum(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h_G (6,) = [m c_dot; angular momentum about the CoM] [kg m/s; kg m^2/s]."""
        return pin.computeCentroidalMomentum(self.model, self.data, q, v).vector.copy()

    def frame_jacobian_planar(self, q: np.ndarray, frame: str) -> np.ndarray:
        """Planar Jacobian (3, nv) of a frame: rows (x, z, pitch) in LOCAL_WORLD_ALIGNED."""
        J = pin.computeFrameJacobian(
            self.model, self.data, q, self.frame_id(frame), pin.LOCAL_WORLD_ALIGNED
        )
        return J[PLANAR_ROWS, :]

    def frame_drift_planar(self, q: np.ndarray, v: np.ndarray, frame: str) -> np.ndarray:
        """Planar classical-acceleration drift ``dJ v`` (3,) of a frame: (x, z, pitch).

        From ``getFrameClassicalAcceleration`` with zero joint acceleration, LOCAL_WORLD_ALIGNED,
        so ``[xdd, zdd, pitch_dd] = J vdot + dJ v`` for the frame origin.
        """
        pin.forwardKinematics(self.model, self.data, q, v, np.zeros(self.nv))
        a = pin.getFrameClassicalAcceleration(
            self.model, self.data, self.frame_id(frame), pin.LOCAL_WORLD_ALIGNED
        )
        return a.vector[list(PLANAR_ROWS)].copy()

    def frame_position(self, q: np.ndarray, frame: str) -> np.ndarray:
        """World position (3,) [m] of a frame origin."""
        fid = self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[fid].translation.copy()

    def frame_pose_planar(self, q: np.ndarray, frame: str) -> np.ndarray:
        """Planar pose (x [m], z [m], pitch [rad]) of a frame; pitch about +y."""
        fid = self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        M = self.data.oMf[fid]
        R = M.rotation
        return np.array([M.translation[0], M.translation[2], math.atan2(R[0, 2], R[2, 2])])

    def sole_pose(self, q: np.ndarray, side: str) -> np.ndarray:
        """Planar pose (x, z, pitch) of a foot's sole-centre frame (thesis z_i is its x)."""
        return self.frame_pose_planar(q, self._sole(side))

    def foot_placements(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Sole-centre planar poses of both feet, by side."""
        return {s: self.sole_pose(q, s) for s in SIDES}

    def foot_velocities(self, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
        """Sole-centre planar velocities (vx, vz, pitch rate), LOCAL_WORLD_ALIGNED, by side."""
        pin.forwardKinematics(self.model, self.data, q, v)
        out = {}
        for s in SIDES:
            vel = pin.getFrameVelocity(
                self.model, self.data, self.frame_id(self._sole(s)), pin.LOCAL_WORLD_ALIGNED
            )
            out[s] = vel.vector[list(PLANAR_ROWS)].copy()
        return out

    def _sole(self, side: str) -> str:
        if side not in FOOT_FRAMES:
            raise ModelError(f"side must be one of {SIDES}, got {side!r}")
        return FOOT_FRAMES[side]["sole"]

    # ------------------------------------------------------------------ inverse kinematics
    def solve_posture(
        self, targets: PostureTargets, q0: np.ndarray | None = None, *, tol: float = 1e-10
    ) -> np.ndarray:
        """Configuration meeting ``targets`` by damped Gauss-Newton inverse kinematics.

        Residual (9 equations, 9 unknowns): both sole frames at ``(x_i, 0, 0)`` with
        ``x_left = +L/2``, ``x_right = -L/2``; CoM at ``(com_x, com_height)``; base pitch =
        torso pitch. Step: ``dq = -(J^T J + lambda I)^-1 J^T r`` with lambda = 1e-8, started from
        bent knees so that the solution is on the knee-forward branch.

        Raises:
            ModelError: the targets are unreachable (no convergence) or the solution violates a
                joint position limit; the message names the targets.
        """
        t = targets
        check_range("step_length_m", t.step_length_m, 0.0, 1.5, unit="m")
        check_range("com_height_m", t.com_height_m, 0.2, 2.0, unit="m")
        m, d = self.model, self.data
        q = self._ik_seed(t) if q0 is None else np.array(q0, dtype=float)
        sole_ids = [self.frame_id(self._sole(s)) for s in SIDES]
        x_goal = (0.5 * t.step_length_m, -0.5 * t.step_length_m)
        ib = self.idx_v["base_pitch"]
        J = np.zeros((9, m.nv))
        r = np.zeros(9)
        for _ in range(100):
            pin.computeJointJacobians(m, d, q)
            pin.updateFramePlacements(m, d)
            for k, fid in enumerate(sole_ids):
                M = d.oMf[fid]
                pitch = math.atan2(M.rotation[0, 2], M.rotation[2, 2])
                r[3 * k : 3 * k + 3] = (M.translation[0] - x_goal[k], M.translation[2], pitch)
                Jf = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
                J[3 * k : 3 * k + 3] = Jf[PLANAR_ROWS, :]
            c = pin.centerOfMass(m, d, q)
            Jc = pin.jacobianCenterOfMass(m, d, q)
            r[6:8] = (c[0] - t.com_x_m, c[2] - t.com_height_m)
            J[6:8] = Jc[[0, 2], :]
            r[8] = q[self.idx_q["base_pitch"]] - t.torso_pitch_rad
            J[8] = 0.0
            J[8, ib] = 1.0
            if float(r @ r) < tol**2:
                break
            dq = -np.linalg.solve(J.T @ J + 1e-8 * np.eye(m.nv), J.T @ r)
            q = pin.integrate(m, q, np.clip(dq, -0.3, 0.3))
        else:
            raise ModelError(
                f"posture IK did not converge for {t} (residual {math.sqrt(float(r @ r)):.3g}); "
                "the targets are probably out of reach of the legs"
            )
        qa = self.joint_angles(q)
        bad = [
            f"{n}={a:.3f} not in [{lo:.3f}, {hi:.3f}]"
            for n, a, lo, hi in zip(ACTUATED_JOINTS, qa, self.q_min, self.q_max, strict=True)
            if not lo - 1e-9 <= a <= hi + 1e-9
        ]
        if bad:
            raise ModelError(f"posture IK for {t} violates joint limits: {', '.join(bad)}")
        return q

    def _ik_seed(self, t: PostureTargets) -> np.ndarray:
        q = pin.neutral(self.model)
        q[self.idx_q["base_z"]] = t.com_height_m - 0.1
        q[self.idx_q["base_pitch"]] = t.torso_pitch_rad
        for s, sign in (("left", -1.0), ("right", 1.0)):
            q[self.idx_q[f"{s}_hip"]] = -0.3 + sign * 0.2 * t.step_length_m
            q[self.idx_q[f"{s}_knee"]] = 0.6
            q[self.idx_q[f"{s}_ankle"]] = -0.3
        return q

    # ------------------------------------------------------------------ misc
    def __repr__(self) -> str:
        return (
            f"Robot(urdf={self.urdf!r}, mass={self.mass:.2f} kg, nq={self.nq}, nv={self.nv}, "
            f"base={BASE_JOINTS}, actuated={ACTUATED_JOINTS}, "
            f"tau_max={np.round(self.tau_max, 1).tolist()} N m)"
        )


def load_robot(path: str | pathlib.Path | None = None, *, urdf_xml: str | None = None,
               gravity_mps2: float = 9.8) -> Robot:
    """Load the seven-link biped with a planar floating base x -> z -> pitch.

    Args:
        path: URDF file; default :data:`DEFAULT_URDF` (``robots/seven_link.urdf``).
        urdf_xml: URDF text instead of a file (then ``path`` must be None).
        gravity_mps2: gravity along −z [m/s²]; default the thesis's 9.8 (Pinocchio's own
            default is 9.81), so the robot and the point-mass models share one g.

    Returns:
        :class:`Robot` with nq = nv = 9: base (x, z, pitch) followed by the actuated joints,
        whose indices are looked up by name (never by file order).

    Raises:
        ModelError: the file is missing, the XML is malformed, or a required joint/frame is
            missing or of the wrong type; the message names the file and what is missing.
    """
    if urdf_xml is not None and path is not None:
        raise ModelError("give either path or urdf_xml, not both")
    if urdf_xml is None:
        p = pathlib.Path(DEFAULT_URDF if path is None else path)
        origin = str(p)
        if not p.is_file():
            raise ModelError(f"URDF file not found: {origin}")
        text = p.read_text()
    else:
        origin, text = "<string>", urdf_xml
    _check_names(_validate_urdf_text(text, origin), origin)
    try:
        fixed = pin.buildModelFromXML(text)
        vis = pin.buildGeomFromUrdfString(fixed, text, pin.GeometryType.VISUAL)
        col = pin.buildGeomFromUrdfString(fixed, text, pin.GeometryType.COLLISION)
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"Pinocchio could not parse URDF {origin}: {exc}") from None
    base, f_base = _planar_base()
    model, vis_model = pin.appendModel(base, fixed, pin.GeometryModel(), vis, f_base,
                                       pin.SE3.Identity())
    _, col_model = pin.appendModel(base, fixed, pin.GeometryModel(), col, f_base,
                                   pin.SE3.Identity())
    model.name = fixed.name
    model.gravity.linear = np.array([0.0, 0.0, -check_range("gravity_mps2", gravity_mps2, 0.0,
                                                            100.0, unit="m/s^2")])
    return Robot(model=model, visual_model=vis_model, collision_model=col_model, urdf=origin)
