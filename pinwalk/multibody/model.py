"""Planar bipeds (the seven-link robot, Talos legs, ...) as Pinocchio models with a planar base.

:func:`load_robot` parses a robot's URDF as a fixed-base model (default ``robots/seven_link.urdf``,
6 revolute pitch joints; other robots come from :mod:`pinwalk.multibody.catalogue`, which says which subtrees
to drop, which lateral joints to lock with ``pin.buildReducedModel`` and which frames to alias to
the canonical names ``left_sole``, ``torso``, ...) and prepends a planar floating base made of
**three separate one-dof joints** ``base_x`` (PX) -> ``base_z`` (PZ) -> ``base_pitch`` (RY) with
massless intermediate bodies, so ``q = v`` coordinates are Euclidean (nq = nv = 9). A
``JointModelComposite`` base is *not* used: in Pinocchio 4.1 its time-variation Jacobians
(``dJ``, ``dA_G``) are wrong (shared notes §1.6; ``tests/test_robot.py`` pins both facts).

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

from pinwalk.errors import ModelError, check_range
from pinwalk.multibody.catalogue import cycle_for, describe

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
    "limit_violations",
    "load_robot",
    "share_robot",
]

#: Default URDF shipped with the repository.
DEFAULT_URDF = pathlib.Path(__file__).resolve().parents[2] / "robots" / "seven_link.urdf"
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


def _raise_missing(origin: str, missing_j: list, missing_f: list) -> None:
    """ModelError naming every missing joint and frame, if any."""
    if missing_j or missing_f:
        parts = []
        if missing_j:
            parts.append(f"joints {missing_j}")
        if missing_f:
            parts.append(f"frames (links) {missing_f}")
        raise ModelError(f"{origin} lacks required " + " and ".join(parts))


def _check_names(root: ET.Element, origin: str) -> None:
    joints = {j.get("name"): j for j in root.iter("joint")}
    links = {lk.get("name") for lk in root.iter("link")}
    _raise_missing(origin, [n for n in ACTUATED_JOINTS if n not in joints],
                   [n for n in REQUIRED_FRAMES if n not in links])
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
        armature: reflected rotor inertia of the actuated joints [kg m²] (6,), ``model.armature``
            (0 unless :func:`load_robot` is asked for it, ``armature=True``: then from the
            description,
            :meth:`~pinwalk.multibody.catalogue.RobotDescription.armature`). Pinocchio's crba,
            aba, rnea, computeMinverse and computeKineticEnergy include it: M gains it on the
            actuated joints' diagonal, so the simulator, the QP and the energy see one M. It
            adds no momentum to the bodies: the centroidal momentum map A_G and the base rows
            of M are unchanged (the rotors' own spin is not part of the thesis's H).
        q_standing, q_walking: nominal postures (nq,) found by :meth:`solve_posture` at load.
        description: the :class:`~pinwalk.multibody.catalogue.RobotDescription` it was built from
            (default: the seven-link robot's).
        name: the description's name.
        joint_names: canonical joint name (``left_hip`` ...) -> model joint name.
        com_height: nominal CoM height h [m] (given by the description, or the CoM height of
            its reference posture, e.g. Talos' half_sitting).
        foot_offsets: per side, (heel x, toe x) along the sole frame [m].
        leg_length_m: hip-pitch joint -> sole, straight leg [m].
        step_reach_m: largest double-support foot distance with both legs straight at the
            walking posture's hip height [m], ``2 sqrt(leg_length² − z_hip²)``.
    """

    model: pin.Model
    visual_model: pin.GeometryModel
    collision_model: pin.GeometryModel
    urdf: str
    description: object | None = None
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
    armature: np.ndarray = field(init=False)
    q_standing: np.ndarray = field(init=False)
    q_walking: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        if self.description is None:
            self.description = describe("seven_link")
        desc = self.description
        self.name = desc.name
        m = self.model
        self.data = m.createData()
        self.mass = float(pin.computeTotalMass(m))
        self.joint_names = {n: desc.model_joint(n) for n in BASE_JOINTS + ACTUATED_JOINTS}
        self.idx_q, self.idx_v = {}, {}
        for name in BASE_JOINTS + ACTUATED_JOINTS:
            mname = self.joint_names[name]
            if not m.existJointName(mname):
                raise ModelError(f"{self.urdf}: model has no joint {mname!r}")
            j = m.joints[m.getJointId(mname)]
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
        self.armature = np.asarray(m.armature)[self.actuated_v].copy()
        for k, n in enumerate(ACTUATED_JOINTS):
            if n in desc.tau_max_Nm:
                self.tau_max[k] = float(desc.tau_max_Nm[n])
            if n in desc.v_max_radps:
                self.v_max[k] = float(desc.v_max_radps[n])
        self.foot_offsets = {s: (desc.feet[s].heel_x_m, desc.feet[s].toe_x_m) for s in SIDES}
        self.com_height = (float(desc.com_height_m) if desc.com_height_m is not None
                           else self._reference_com_height(desc.reference_angles()))
        q0 = pin.neutral(m)
        self.leg_length_m = float(np.linalg.norm(self.frame_position(q0, "left_hip")
                                                 - self.frame_position(q0, "left_sole")))
        step = desc.walking_step_m
        if step is None:
            step = cycle_for(self).L_c
        h_stand = desc.standing_com_height_m
        self.standing_targets = PostureTargets(0.0, self.com_height if h_stand is None
                                               else float(h_stand))
        self.walking_targets = PostureTargets(float(step), self.com_height)
        self.q_standing = self.solve_posture(self.standing_targets)
        self.q_walking = self.solve_posture(self.walking_targets)
        z_hip = float(self.frame_position(self.q_walking, "left_hip")[2])
        self.step_reach_m = 2.0 * math.sqrt(max(self.leg_length_m ** 2 - z_hip ** 2, 0.0))

    def _reference_com_height(self, angles: dict[str, float]) -> float:
        """CoM height above the soles in a reference posture (joint angles by canonical name)."""
        q = pin.neutral(self.model)
        for n, a in angles.items():
            q[self.idx_q[n]] = a
        c, _ = self.com(q)
        soles = [self.sole_pose(q, s) for s in SIDES]
        if max(abs(p[2]) for p in soles) > 1e-3:
            raise ModelError(f"{self.name}: the reference posture does not keep the soles flat "
                             f"(pitch {[round(float(p[2]), 4) for p in soles]} rad)")
        return float(c[2] - 0.5 * (soles[0][1] + soles[1][1]))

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

    def contact_gravity_torques(self, q: np.ndarray) -> np.ndarray:
        """Static actuated torques (6,) [N m] that hold ``q`` with all four sole points loaded.

        The least-norm solution over (τ, f) of ``Sᵀ τ + J_cᵀ f = g(q)`` (gravity compensation
        through the contacts), for posture controllers in tests and benchmarks.
        """
        m, d = self.model, self.data
        g = pin.computeGeneralizedGravity(m, d, q)
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        Jc = np.vstack([pin.getFrameJacobian(m, d, self.frame_id(n), pin.LOCAL_WORLD_ALIGNED)
                        [[0, 2]] for n in CONTACT_POINTS])
        return np.linalg.lstsq(np.hstack([self.S.T, Jc.T]), g, rcond=None)[0][:6]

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
        """Bent-knee seed (angles from the description), base placed for the CoM height."""
        hip, knee, ankle = self.description.ik_seed
        q = pin.neutral(self.model)
        q[self.idx_q["base_pitch"]] = t.torso_pitch_rad
        for s, sign in (("left", -1.0), ("right", 1.0)):
            q[self.idx_q[f"{s}_hip"]] = hip + sign * 0.2 * t.step_length_m
            q[self.idx_q[f"{s}_knee"]] = knee
            q[self.idx_q[f"{s}_ankle"]] = ankle
        below = self.description.ik_seed_base_below_com_m
        if below is None:
            q[self.idx_q["base_z"]] = t.com_height_m - float(self.com(q)[0][2])
        else:
            q[self.idx_q["base_z"]] = t.com_height_m - below
        return q

    # ------------------------------------------------------------------ misc
    def __repr__(self) -> str:
        return (
            f"Robot(name={self.name!r}, urdf={self.urdf!r}, mass={self.mass:.2f} kg, "
            f"nq={self.nq}, nv={self.nv}, "
            f"base={BASE_JOINTS}, actuated={ACTUATED_JOINTS}, "
            f"tau_max={np.round(self.tau_max, 1).tolist()} N m)"
        )


#: rows of a log per block in :func:`limit_violations` (~2 MB per derived array)
LIMIT_CHECK_ROWS = 1 << 15


def limit_violations(log, robot: Robot, *, pos_tol_rad: float = 1e-3, vel_tol: float = 0.01,
                     impact_window_s: float = 0.02) -> dict:
    """Ticks of a robot walk's log outside the URDF joint limits.

    Args:
        log: a robot walk's signals (``WalkResult.signals`` or a ``log.npz``) with
            ``robot_q`` (n, nq) and ``robot_v`` (n, nv); ``t`` and ``contact_forces``
            (n, 4, 2) if present (for the touchdown impacts).
        robot: the :class:`Robot` that walked (its ``q_min``/``q_max``, ``v_max``).
        pos_tol_rad: a joint counts as beyond its position limits past this [rad].
        vel_tol: a joint counts as beyond its velocity limit past ``(1 + vel_tol) v_max``.
        impact_window_s: the ticks this long from a touchdown (a foot's normal force
            appearing) are counted apart for the velocity: an inelastic impact changes the
            joint velocities within one simulator step, which no torque command can limit;
            the controller then brakes them back (at 20–40 rad/s², 0.4–0.8 rad/s within
            20 ms).

    Returns:
        ``ticks``, ``position_ticks`` / ``velocity_ticks`` (ticks with at least one joint
        beyond), ``position_ticks_outside_impacts`` / ``velocity_ticks_outside_impacts``,
        ``impacts``, per joint by canonical name ``position_ticks_by_joint`` /
        ``velocity_ticks_by_joint`` (ticks beyond), ``max_position_excess_rad`` and
        ``max_velocity_ratio`` (the largest excess beyond the position range, ≤ 0 if never
        reached, and the largest |v| / v_max). With a ``limit_tau`` signal (the simulator's
        joint-limit torques, :attr:`~pinwalk.multibody.simulator.StepResult.limit_torques`)
        also the speed governor's work (``SimParams.velocity_limits``): ``governor_ticks``
        (ticks with a limit torque on a joint farther than ``2 v_max dt`` from both stops,
        i.e. a speed row's braking), ``governor_over_effort_ticks`` (... above the joint's
        effort limit: braking a real drive of that effort could not give by itself) and per
        joint ``max_governor_torque_ratio`` (its largest |limit torque| / effort limit there).
    """
    # one signal at a time, its derived arrays by blocks of rows: a 2000-step walk's log has
    # 8e5 rows, whole-log temporaries (q, v, excess, ratio, forces) took ~0.3 GB at once
    rows = LIMIT_CHECK_ROWS
    sig = np.asarray(log["robot_q"])
    n = len(sig)
    dt = (float(np.median(np.diff(np.asarray(log["t"], dtype=float))))
          if "t" in log and n > 1 else None)
    # the speed governor's ticks (below) need, per joint, whether it was away from its stops:
    # a stop row binds only within v_max dt of the stop, so a joint farther than 2 v_max dt
    # after the step (excess < -2 v_max dt) was held, if at all, by a speed row
    governed = "limit_tau" in log
    free = np.zeros((n, len(ACTUATED_JOINTS)), dtype=bool) if governed else None
    free_margin = -2.0 * robot.v_max * (dt if dt is not None else 1e-3)
    max_excess = np.full(len(ACTUATED_JOINTS), -np.inf)
    outside = np.zeros(n, dtype=bool)
    q_by_joint = np.zeros(len(ACTUATED_JOINTS), dtype=np.int64)
    for a in range(0, n, rows):
        q = np.asarray(sig[a:a + rows], dtype=float)[:, robot.actuated_q]
        excess = np.maximum(q - robot.q_max, robot.q_min - q)
        out_q = excess > pos_tol_rad
        outside[a:a + rows] = np.any(out_q, axis=1)
        q_by_joint += out_q.sum(axis=0)
        max_excess = np.maximum(max_excess, np.max(excess, axis=0))
        if governed:
            free[a:a + rows] = excess < free_margin
    del sig  # (before the next signal is read)
    sig = np.asarray(log["robot_v"])
    fast = np.zeros(n, dtype=bool)
    v_by_joint = np.zeros(len(ACTUATED_JOINTS), dtype=np.int64)
    max_ratio = np.full(len(ACTUATED_JOINTS), -np.inf)
    for a in range(0, n, rows):
        ratio = np.abs(np.asarray(sig[a:a + rows], dtype=float)[:, robot.actuated_v]) / robot.v_max
        out_v = ratio > 1.0 + vel_tol
        fast[a:a + rows] = np.any(out_v, axis=1)
        v_by_joint += out_v.sum(axis=0)
        max_ratio = np.maximum(max_ratio, np.max(ratio, axis=0))
    del sig
    near_impact = np.zeros(n, dtype=bool)
    n_impacts = 0
    if "contact_forces" in log and "t" in log and n > 1:
        cf = np.asarray(log["contact_forces"])
        loaded = np.empty((n, 2), dtype=bool)
        for a in range(0, n, rows):
            fz = np.asarray(cf[a:a + rows, :, 1], dtype=float)
            loaded[a:a + rows, 0] = fz[:, 0] + fz[:, 1] > 0.0
            loaded[a:a + rows, 1] = fz[:, 2] + fz[:, 3] > 0.0
        del cf
        starts = np.nonzero(np.any(loaded[1:] & ~loaded[:-1], axis=1))[0] + 1
        width = max(1, int(round(impact_window_s / dt)))
        for k in starts:
            near_impact[k: k + width] = True
        n_impacts = int(len(starts))
    # the speed governor (SimParams.velocity_limits): a limit torque on a joint away from its
    # stops (``free``, above) is the speed rows' braking
    gov_ticks = gov_over = 0
    gov_ratio = np.zeros(len(ACTUATED_JOINTS))
    if governed:
        lt = np.asarray(log["limit_tau"])
        for a in range(0, n, rows):
            r = np.where(free[a:a + rows], np.abs(np.asarray(lt[a:a + rows], dtype=float)),
                         0.0) / robot.tau_max
            gov_ticks += int(np.sum(np.any(r > 0.0, axis=1)))
            gov_over += int(np.sum(np.any(r > 1.0, axis=1)))
            if len(r):
                gov_ratio = np.maximum(gov_ratio, np.max(r, axis=0))
        del lt
    return {
        "ticks": int(n),
        "governor_ticks": gov_ticks,
        "governor_over_effort_ticks": gov_over,
        "max_governor_torque_ratio": dict(zip(ACTUATED_JOINTS, gov_ratio.tolist(), strict=True)),
        "position_ticks": int(np.sum(outside)),
        "velocity_ticks": int(np.sum(fast)),
        "position_ticks_outside_impacts": int(np.sum(outside & ~near_impact)),
        "velocity_ticks_outside_impacts": int(np.sum(fast & ~near_impact)),
        "impacts": n_impacts,
        "position_ticks_by_joint": dict(zip(ACTUATED_JOINTS, q_by_joint.tolist(), strict=True)),
        "velocity_ticks_by_joint": dict(zip(ACTUATED_JOINTS, v_by_joint.tolist(), strict=True)),
        "max_position_excess_rad": dict(zip(ACTUATED_JOINTS, max_excess.tolist(), strict=True)),
        "max_velocity_ratio": dict(zip(ACTUATED_JOINTS, max_ratio.tolist(), strict=True)),
        "pos_tol_rad": pos_tol_rad, "vel_tol": vel_tol, "impact_window_s": impact_window_s,
    }


def _prune(root: ET.Element, joints: tuple[str, ...], origin: str) -> None:
    """Delete each named joint, its child link and the whole subtree below (and transmissions)."""
    if not joints:
        return
    by_parent: dict[str, list[ET.Element]] = {}
    by_name = {}
    for j in root.findall("joint"):
        by_name[j.get("name")] = j
        par = j.find("parent")
        if par is not None:
            by_parent.setdefault(par.get("link"), []).append(j)
    missing = [n for n in joints if n not in by_name]
    if missing:
        raise ModelError(f"{origin}: cannot prune below missing joints {missing}")
    drop_links, drop_joints = set(), set()
    stack = [by_name[n] for n in joints]
    while stack:
        j = stack.pop()
        drop_joints.add(j.get("name"))
        child = j.find("child").get("link")
        drop_links.add(child)
        stack.extend(by_parent.get(child, []))
    for el in list(root):
        if ((el.tag == "link" and el.get("name") in drop_links)
                or (el.tag == "joint" and el.get("name") in drop_joints)
                or el.tag == "transmission"):
            root.remove(el)


def _check_description(root: ET.Element, origin: str, desc) -> None:
    """Every joint and frame the description uses must be in the URDF (after pruning)."""
    if desc.strict_urdf:
        _check_names(root, origin)
        return
    # the robot's own <joint>s only: root.iter would also yield the <joint> references inside
    # <transmission> elements (kept when nothing is pruned) and shadow the real ones
    joints = {j.get("name"): j for j in root.findall("joint")}
    names = {lk.get("name") for lk in root.findall("link")} | set(joints)
    actuated = [desc.model_joint(n) for n in ACTUATED_JOINTS]
    missing_j = [n for n in actuated + list(desc.locked_joints) if n not in joints]
    srcs = []
    for s in SIDES:
        f = desc.feet[s]
        srcs += [f.sole_frame] + [x for x in (f.heel_frame, f.toe_frame) if x is not None]
    srcs += [src for src, _ in desc.frame_aliases.values()]
    missing_f = list(dict.fromkeys(n for n in srcs if n not in names))
    _raise_missing(f"{origin} (robot {desc.name!r})", missing_j, missing_f)
    for n in actuated:
        j = joints[n]
        if j.get("type") not in ("revolute", "continuous"):
            raise ModelError(f"{origin}: joint {n!r} has type {j.get('type')!r}, expected "
                             "'revolute'")
        axis = j.find("axis")
        xyz = [float(t) for t in (axis.get("xyz", "1 0 0") if axis is not None
                                  else "1 0 0").split()]
        if not np.allclose(xyz, [0.0, 1.0, 0.0]):
            raise ModelError(f"{origin}: joint {n!r} has axis {xyz}, expected pitch axis [0, 1, 0]")


def _add_frame_alias(model: pin.Model, name: str, src: str, offset, origin: str) -> None:
    if model.existFrame(name):
        return
    if not model.existFrame(src):
        raise ModelError(f"{origin}: model has no frame {src!r} (needed for {name!r})")
    f = model.frames[model.getFrameId(src)]
    placement = f.placement * pin.SE3(np.eye(3), np.asarray(offset, dtype=float))
    model.addFrame(pin.Frame(name, f.parentJoint, model.getFrameId(src), placement,
                             pin.FrameType.OP_FRAME))


def _add_canonical_frames(model: pin.Model, desc, origin: str) -> None:
    """OP_FRAMEs with the canonical names where the model's names differ."""
    for n in ACTUATED_JOINTS:
        mj = desc.model_joint(n)
        if not model.existFrame(n):
            jid = model.getJointId(mj)
            model.addFrame(pin.Frame(n, jid, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    for s in SIDES:
        f = desc.feet[s]
        _add_frame_alias(model, f"{s}_sole", f.sole_frame, (0.0, 0.0, 0.0), origin)
        for k, fr, x in (("heel", f.heel_frame, f.heel_x_m), ("toe", f.toe_frame, f.toe_x_m)):
            if fr is None:
                _add_frame_alias(model, f"{s}_{k}", f.sole_frame, (x, 0.0, 0.0), origin)
            else:
                _add_frame_alias(model, f"{s}_{k}", fr, (0.0, 0.0, 0.0), origin)
    for name, (src, off) in desc.frame_aliases.items():
        _add_frame_alias(model, name, src, off, origin)
    # the heel/toe frames must lie on the sole at the described offsets
    d = model.createData()
    pin.framesForwardKinematics(model, d, pin.neutral(model))
    for s in SIDES:
        f = desc.feet[s]
        sole = d.oMf[model.getFrameId(f"{s}_sole")]
        for k, x in (("heel", f.heel_x_m), ("toe", f.toe_x_m)):
            p = sole.actInv(d.oMf[model.getFrameId(f"{s}_{k}")].translation)
            if abs(p[0] - x) > 1e-6 or abs(p[2]) > 1e-6:
                raise ModelError(f"{origin}: frame {s}_{k} is at {np.round(p, 4).tolist()} in "
                                 f"the sole frame, the description says x = {x}")


def _set_armature(model: pin.Model, desc) -> None:
    """``model.armature`` of each actuated joint from the description (reflected rotor inertia,
    :meth:`~pinwalk.multibody.catalogue.RobotDescription.armature`); the base joints keep 0."""
    arm = np.zeros(model.nv)
    for c, a in desc.armature().items():
        arm[model.joints[model.getJointId(desc.model_joint(c))].idx_v] = a
    model.armature = arm


def load_robot(name_or_path: str | pathlib.Path | None = None, *, urdf_xml: str | None = None,
               gravity_mps2: float = 9.8, description=None, armature: bool = True) -> Robot:
    """Load a planar biped with a planar floating base x -> z -> pitch.

    Args:
        name_or_path: a registered robot name (:data:`pinwalk.multibody.catalogue.ROBOTS`:
            ``"seven_link"``, ``"talos_legs"``), or a URDF file following the seven-link
            naming contract (a :class:`pathlib.Path`, or a string with a ``/`` or ending in
            ``.urdf``); default ``"seven_link"`` (``robots/seven_link.urdf``).
        urdf_xml: seven-link-style URDF text instead of a file (then ``name_or_path`` must be
            None).
        gravity_mps2: gravity along −z [m/s²]; default the thesis's 9.8 (Pinocchio's own
            default is 9.81), so the robot and the point-mass models share one g.
        description: a :class:`~pinwalk.multibody.catalogue.RobotDescription` to build instead of a
            registered one.
        armature: add the actuators' reflected rotor inertia
            (:meth:`~pinwalk.multibody.catalogue.RobotDescription.armature`, 0.1 kg m² per leg
            joint for both robots) to ``model.armature``; default True: a geared leg's
            physical model (without it the near-massless feet spin their ankles past
            100 rad/s in stop impacts: the numerical failures of the push campaign, issue 15).
            False: the rigid-body model of the URDF alone.

    Returns:
        :class:`Robot` with nq = nv = 9: base (x, z, pitch) followed by the six pitch joints,
        whose indices are looked up by name (never by file order); the canonical frame names
        (``left_sole``, ``left_heel``, ``left_toe``, ``torso``, ``pelvis``, ...) and joint keys
        (``left_hip`` ...) are the same for every robot.

    Raises:
        ModelError: an unknown robot name (the message lists the available ones), the file is
            missing, the XML is malformed, or a required joint/frame is missing or of the wrong
            type; the message names the file and what is missing.
    """
    if urdf_xml is not None and (name_or_path is not None or description is not None):
        raise ModelError("give either a robot name/path, a description or urdf_xml, not several")
    if description is not None and name_or_path is not None:
        raise ModelError("give either a robot name/path or a description, not both")
    desc = description
    path = None
    if desc is None:
        if name_or_path is None:
            desc = describe("seven_link")
        elif isinstance(name_or_path, pathlib.Path) or any(
                c in str(name_or_path) for c in ("/", "\\")) or str(name_or_path).endswith(
                ".urdf"):
            desc, path = describe("seven_link"), pathlib.Path(name_or_path)
        else:
            desc = describe(str(name_or_path))
    if urdf_xml is None:
        p = desc.urdf_path() if path is None else path
        origin = str(p)
        if not p.is_file():
            raise ModelError(f"URDF file not found: {origin}")
        text = p.read_text()
    else:
        origin, text = "<string>", urdf_xml
    root = _validate_urdf_text(text, origin)
    if desc.prune_below:
        _prune(root, tuple(desc.prune_below), origin)
        text = ET.tostring(root, encoding="unicode")
    _check_description(root, origin, desc)
    dirs = desc.resolved_package_dirs()
    try:
        fixed = pin.buildModelFromXML(text)
        vis = pin.buildGeomFromUrdfString(fixed, text, pin.GeometryType.VISUAL,
                                          package_dirs=dirs)
        col = pin.buildGeomFromUrdfString(fixed, text, pin.GeometryType.COLLISION,
                                          package_dirs=dirs)
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"Pinocchio could not parse URDF {origin}: {exc}") from None
    if desc.locked_joints:
        q_lock = pin.neutral(fixed)
        ids = []
        for n, val in desc.locked_joints.items():
            jid = fixed.getJointId(n)
            q_lock[fixed.joints[jid].idx_q] = float(val)
            ids.append(jid)
        fixed, (vis, col) = pin.buildReducedModel(fixed, [vis, col], ids, q_lock)
    if fixed.nq != len(ACTUATED_JOINTS):
        raise ModelError(f"{origin}: after locking, the model has nq = {fixed.nq}; a planar "
                         f"biped needs the {len(ACTUATED_JOINTS)} pitch joints only "
                         f"(joints: {list(fixed.names)[1:]})")
    base, f_base = _planar_base()
    model, vis_model = pin.appendModel(base, fixed, pin.GeometryModel(), vis, f_base,
                                       pin.SE3.Identity())
    _, col_model = pin.appendModel(base, fixed, pin.GeometryModel(), col, f_base,
                                   pin.SE3.Identity())
    model.name = fixed.name
    _add_canonical_frames(model, desc, origin)
    if armature:
        _set_armature(model, desc)
    model.gravity.linear = np.array([0.0, 0.0, -check_range("gravity_mps2", gravity_mps2, 0.0,
                                                            100.0, unit="m/s^2")])
    return Robot(model=model, visual_model=vis_model, collision_model=col_model, urdf=origin,
                 description=desc)


def share_robot(robot: Robot, memo: dict) -> None:
    """Make ``copy.deepcopy`` with ``memo`` share ``robot`` and its Pinocchio model instead of
    copying them (the snapshots of a walk: the robot is read-only — its model, limits and
    description; its ``data`` is scratch space every method refills — and its description
    holds read-only mappings that do not copy)."""
    memo.setdefault(id(robot), robot)
    memo.setdefault(id(robot.model), robot.model)
