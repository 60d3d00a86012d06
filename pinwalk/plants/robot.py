"""The seven-link multibody robot as a plant of the shared walking loop.

Each tick (1 kHz):

1. measure the robot in thesis quantities: CoM x, ẋ, height y, ẏ, angular momentum H about
   the CoM (``H = −h_G,pitch``: Pinocchio's pitch about +y is clockwise in the thesis plane);
2. the momentum controller (3-34) (:func:`pinwalk.lipm.momentum.momentum_forces`, the *same*
   function the CWM and the torso walker integrate) turns the stabilizer's CoP reference
   z_i + Δz into resultant forces, i.e. the momentum-rate reference
   ``ḣ_ref = (F_x, F_y − M g, −T_z)``;
3. the whole-body QP (:mod:`pinwalk.multibody.wbc`) realises ḣ_ref with the stance foot (or feet) fixed,
   the swing foot on its trajectory (:mod:`pinwalk.multibody.swing`) towards ``z_i + L_i`` at ``T_i``
   (from ``T_i`` on it is *landing*: its vertical and horizontal rows take the QP's landing
   weights);
4. the contact simulator (:mod:`pinwalk.multibody.simulator`) integrates one step with the QP's torques.

Phases of a step (support switching on *detected* touchdown, not on the clock): a short double
support of ``ds_s`` after touchdown during which the trailing foot is unloaded (its normal-force
cap ramps to zero — the thesis's "instant" weight transfer (Assumption 4) made physical), then
single support with the trailing foot swinging. Touchdown is declared when the swing foot carries
more than ``touchdown_force_N`` after at least ``min_swing_fraction`` of its swing.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from pinwalk.errors import ModelError, ParameterError, check_choice, check_range
from pinwalk.lipm.cwm import MomentumReferences
from pinwalk.lipm.momentum import MomentumGains, momentum_forces
from pinwalk.multibody.catalogue import cycle_for, walker_for
from pinwalk.multibody.model import PostureTargets, Robot, load_robot, share_robot
from pinwalk.multibody.mujoco_sim import MujocoParams, make_simulator
from pinwalk.multibody.simulator import SimParams
from pinwalk.multibody.swing import SWING_PROFILES, SwingTrajectory
from pinwalk.multibody.wbc import FootTask, WbcParams, WbcTask, WholeBodyController
from pinwalk.params import WalkerParams
from pinwalk.plants.base import ZERO_WRENCH, InitialState, Measurement, Plant, StepLimits, Wrench

__all__ = ["RobotPlantParams", "RobotPlant", "QP_STATUS_CODES", "robot_plant_params",
           "robot_wbc_params"]

_OTHER = {"left": "right", "right": "left"}
_NAN3 = np.full(3, math.nan)
_NAN3.flags.writeable = False  # shared by every measurement without a swing reference
#: RobotPlant._step_limits' swing-speed bound per robot and gait parameters (it costs ~0.1 s)
_SWING_BOUND_CACHE: dict = {}
#: RobotPlant._stance_reach per robot, gait and controller limits
_STANCE_REACH_CACHE: dict = {}
#: the logged ``qp_status`` code of each controller status (−1: no tick yet; 99: other)
QP_STATUS_CODES = {"solved": 0, "max_iter": 1, "primal_infeasible": 2, "dual_infeasible": 3,
                   "closest_primal_feasible": 4, "not_run": 5, "solved_without_torque_limits": 6,
                   "solved_relaxed_joint_limits": 7, "solved_relaxed_contact_limits": 8,
                   "solved_relaxed_joint_limits_feasible_point": 9,
                   "solved_relaxed_contact_limits_feasible_point": 10,
                   "non_finite_input": 11}


@dataclass(frozen=True)
class RobotPlantParams:
    """Gait-execution parameters of the multibody plant.

    Attributes:
        ds_s: double-support (weight-transfer) time after each touchdown [s] (= thesis T_0).
        clearance_m: swing apex height [m]. v_touchdown: aimed landing speed [m/s] (< 0).
        touchdown_force_N: swing-foot normal force that declares touchdown [N].
        min_swing_fraction: touchdown is not accepted before this fraction of the swing.
        gains: momentum-controller gains (3-34) (height PD; the angular loop is not used).
        kd_angular: damping of the angular momentum towards zero, Ḣ_ref = −k H [1/s].
        push_frame: body frame the external push acts on.
        start_lift_m: a walking (moving) start begins in single support with the trailing
            sole this high [m]; a standing start begins in double support.
        swing_profile, swing_ramp_fraction: the swing foot's horizontal profile and the
            fraction of the swing in each of its speed ramps
            (:class:`~pinwalk.multibody.swing.SwingTrajectory`): "cruise" (default, peak
            speed 1/(1 − α) of the mean) or "quintic" (15/8).
        landing_lead_s: the swing foot counts as landing (``FootTask.landing``: the QP's
            landing weights on its vertical and horizontal rows,
            :class:`~pinwalk.multibody.wbc.WbcParams` ``swing_z_priority``,
            ``swing_x_priority``) from this long before the planned landing time T_i on [s].
    """

    ds_s: float = 0.05
    clearance_m: float = 0.06
    v_touchdown: float = -0.25
    touchdown_force_N: float = 30.0
    min_swing_fraction: float = 0.5
    gains: MomentumGains = MomentumGains(kp_y=400.0, kv_y=40.0, kp_theta=0.0, kv_theta=0.0)
    kd_angular: float = 0.0
    push_frame: str = "torso"
    start_lift_m: float = 0.015
    reach_margin_m: float = 0.01
    swing_profile: str = "cruise"
    swing_ramp_fraction: float = 0.3
    landing_lead_s: float = 0.0

    def __post_init__(self) -> None:
        check_range("ds_s", self.ds_s, 0.0, 1.0, unit="s")
        check_range("touchdown_force_N", self.touchdown_force_N, 0.0, 1e4, lo_open=True,
                    unit="N")
        check_range("min_swing_fraction", self.min_swing_fraction, 0.0, 1.0)
        check_choice("swing_profile", self.swing_profile, SWING_PROFILES)
        check_range("swing_ramp_fraction", self.swing_ramp_fraction, 0.0, 0.5, lo_open=True,
                    hi_open=True)
        check_range("landing_lead_s", self.landing_lead_s, 0.0, 10.0, unit="s")
        # (angular-momentum *damping*: a negative gain would drive H away from zero)
        check_range("kd_angular", self.kd_angular, 0.0, 1e4, unit="1/s")
        check_range("clearance_m", self.clearance_m, 0.0, 0.5, lo_open=True, unit="m")
        check_range("v_touchdown", self.v_touchdown, -5.0, 0.0, unit="m/s")
        check_range("start_lift_m", self.start_lift_m, 0.0, 0.5, unit="m")


def robot_plant_params(robot, **overrides) -> RobotPlantParams:
    """The gait-execution parameters of ``robot``: :class:`RobotPlantParams` with its catalogue
    description's values (``robot.description.plant``; robot-specific defaults come from there,
    never from the plant), then ``overrides`` (field name -> value)."""
    return replace(RobotPlantParams(), **{**getattr(getattr(robot, "description", None),
                                                    "plant", {}), **overrides})


def robot_wbc_params(robot, **overrides) -> WbcParams:
    """The whole-body QP parameters of ``robot``: :class:`WbcParams` with its catalogue
    description's values (``robot.description.wbc``), then ``overrides``."""
    return replace(WbcParams(), **{**getattr(getattr(robot, "description", None), "wbc", {}),
                                   **overrides})


class RobotPlant(Plant):
    """Seven-link robot + whole-body QP + contact simulator (see the module docstring).

    Args:
        robot: a loaded :class:`~pinwalk.multibody.model.Robot` (default: the seven-link robot).
        walker: g (must equal the robot model's gravity) and the nominal CoM height h used by
            the stabilizers and the height reference; default the robot's own
            (:func:`~pinwalk.multibody.catalogue.walker_for`: its gravity and nominal h).
        wbc: QP parameters. sim: the simulator: the project's (None, ``"project"`` or its
            :class:`SimParams`) or MuJoCo (``"mujoco"`` or a
            :class:`~pinwalk.multibody.mujoco_sim.MujocoParams`), behind one interface
            (:func:`~pinwalk.multibody.mujoco_sim.make_simulator`). sim_params: the
            :class:`SimParams` of either simulator (joint-limit and torque switches, fall
            bounds, friction; MuJoCo refuses the project solver's own settings away from their
            defaults), e.g. ``sim=MujocoParams(solref=(0.002, 3)),
            sim_params=SimParams(position_limits=False)``. params: gait-execution
            parameters.
            ``wbc`` and ``params`` default to the robot description's (``robot.description``,
            :mod:`pinwalk.multibody.catalogue`), else to the :class:`WbcParams` / :class:`RobotPlantParams`
            defaults.
        dt: control/simulation tick [s].
        clock: clock of the momentum references (:data:`~pinwalk.lipm.cwm.CLOCKS`, spec ch3
            A9). The robot tracks the SWM references (constant height, zero angular momentum),
            which are the same on every clock: the option exists so a walk names its clock
            like the torso walker's, and takes effect with non-zero references.
    """

    name = "robot"
    variable_dt = False
    time_triggered = False

    def __init__(self, robot: Robot | None = None, walker: WalkerParams | None = None,
                 wbc: WbcParams | None = None,
                 sim: SimParams | MujocoParams | str | None = None,
                 params: RobotPlantParams | None = None, dt: float = 1e-3,
                 clock: str = "printed", sim_params: SimParams | None = None) -> None:
        super().__init__(dt)
        self.robot = robot or load_robot(gravity_mps2=(walker or WalkerParams()).g)
        self.walker = walker or walker_for(self.robot)
        if abs(self.robot.gravity - self.walker.g) > 1e-12:
            raise ParameterError(f"walker g = {self.walker.g} m/s^2 differs from the robot "
                                 f"model's gravity {self.robot.gravity} m/s^2")
        self.params = params or robot_plant_params(self.robot)
        if wbc is None:
            wbc = robot_wbc_params(self.robot)
        self.sim = make_simulator(self.robot, sim, dt, self.walker.g, sim_params)
        self.wbc = WholeBodyController(self.robot, wbc, dt_s=dt)
        self._leg_joints, self._leg_reach = self._stance_leg_reach()
        self.swing = SwingTrajectory(self.params.clearance_m, self.params.v_touchdown,
                                     profile=self.params.swing_profile,
                                     ramp_fraction=self.params.swing_ramp_fraction)
        self.step_limits = self._step_limits()
        self.M = self.robot.mass
        self.refs = MomentumReferences.zero(clock=clock)
        self._data = self.robot.model.createData()
        # live views into self._data, refreshed by computeCentroidalMomentum
        self._com_pos, self._hg = self._data.com[0], self._data.hg.vector
        self.stance = "right"
        self._landed = False
        self._step_qp_fail = 0
        self._I = 10.0
        self._com_key = self._meas_key = None
        # the controller's task objects, reused every tick (their fields are overwritten)
        self._ft_stance = FootTask("stance")
        self._ft_unload = FootTask("unload")
        self._ft_swing = FootTask("swing")
        self._task = WbcTask(np.zeros(3), {"left": self._ft_stance, "right": self._ft_stance})

    def __repr__(self) -> str:
        return f"RobotPlant(M={self.M:.2f} kg, dt={self.dt:g} s, params={self.params})"

    def __deepcopy__(self, memo: dict) -> RobotPlant:
        """A copy that walks on exactly as this plant would (bit for bit; the walking loop's
        snapshots, :func:`pinwalk.gait.resume`): its simulator and controller copy themselves
        (:meth:`Simulator.__deepcopy__`, :meth:`WholeBodyController.__deepcopy__`); the views
        into the plant's Pinocchio data are re-made on the copy's."""
        new = RobotPlant.__new__(RobotPlant)
        memo[id(self)] = new
        share_robot(self.robot, memo)
        new.__dict__.update({k: copy.deepcopy(v, memo) for k, v in self.__dict__.items()
                             if k not in ("_com_pos", "_hg")})
        new._com_pos, new._hg = new._data.com[0], new._data.hg.vector
        return new

    # ------------------------------------------------------------------ state
    def reset(self, init: InitialState) -> None:
        """Double support with the sole centres at ``init.z_stance`` and ``init.z_swing``, the
        CoM at ``init.x0`` and height h (IK), moving at ``init.xd0`` with both feet fixed."""
        r = self.robot
        zs, zw = init.z_stance, init.z_swing
        L = abs(zw - zs)
        mid = 0.5 * (zs + zw)
        y0 = self.walker.h if init.y0 is None else init.y0
        q = r.solve_posture(PostureTargets(step_length_m=L, com_height_m=y0,
                                           com_x_m=init.x0 - mid,
                                           torso_pitch_rad=-init.theta0))
        q[r.idx_q["base_x"]] += mid
        front, rear = ("left", "right")  # solve_posture puts the left foot ahead
        self.stance = rear if zs <= zw else front
        moving = init.xd0 != 0.0 or init.yd0 != 0.0
        if moving:
            # a walking start begins in single support: the trailing foot just lifted
            q = self._lift_foot(q, _OTHER[self.stance], self.params.start_lift_m)
        v = self._initial_velocity(q, init.xd0, init.yd0)
        self.sim.reset(q, v)
        self._landed = False
        self._swinging = False
        self._skip_ds = moving
        self._step_qp_fail = 0
        self._last_res = None
        self._last_out = None
        self._sim_us = 0.0
        self._com_key = self._meas_key = None
        self._hdot_ref = np.zeros(3)
        self.fall_reason = None
        d = self._data
        pin.ccrba(r.model, d, q, v)
        self._I = float(d.Ig.inertia[1, 1])
        self._z_stance = float(r.sole_pose(q, self.stance)[0])

    def _stance_leg_reach(self) -> tuple[dict, dict]:
        """Per side: (hip, ankle) joint ids and the leg's reach [m] — the largest hip–ankle
        distance over the knee range the controller keeps (:attr:`WholeBodyController.q_lo`,
        ``q_hi``)."""
        r, m = self.robot, self.robot.model
        d = m.createData()
        joints, reach = {}, {}
        for side in ("left", "right"):
            jh, jk, ja = (m.getJointId(r.joint_names[f"{side}_{j}"]) for j in ("hip", "knee",
                                                                           "ankle"))
            k = list(r.actuated_q).index(r.idx_q[f"{side}_knee"])
            q = pin.neutral(m)
            best = 0.0
            for a in np.linspace(self.wbc.q_lo[k], self.wbc.q_hi[k], 241):
                q[r.idx_q[f"{side}_knee"]] = a
                pin.forwardKinematics(m, d, q)
                best = max(best, float(np.linalg.norm(d.oMi[jh].translation
                                                      - d.oMi[ja].translation)))
            joints[side], reach[side] = (jh, ja), best
        return joints, reach

    #: samples (fractions of the swing) of the swing-speed bound's evaluation
    SWING_SAMPLES = 100

    def _step_limits(self) -> StepLimits:
        """The thesis's motion constraints with this robot's numbers (spec ch3 §6.4).

        * Reach (3-37)–(3-39): |D1|, |D2| < √(ℓ² − z_hip²) = ``robot.step_reach_m`` / 2, the
          straight leg's horizontal reach from the hip at its walking height (ℓ hip–sole);
          |D1| also below the stance leg's reach at the touchdown speed
          (``stance_reach``, :meth:`_stance_reach`: where a stance joint stops being viable).
        * Swing speed (3-40): the plant's own swing reference (:attr:`swing`: the horizontal
          profile and the clearance) for the robot's cycle step — the sole from D = L_c/2
          behind to D ahead of a still pelvis at walking height, torso upright — followed by
          the leg's IK at :attr:`SWING_SAMPLES` fractions of the swing: q̇ = J⁻¹ ṗ_ref (sole x,
          z, pitch; J over hip, knee, ankle). The swing time T at which the largest
          |q̇_j| / v_max,j is 1 gives the bound 2D / T. The rates scale as 1/T except the
          fixed landing speed ``v_touchdown``'s part, so T is found by the fixed-point
          iteration T ← T · r(T) (to 1e-6 relative, 3–4 passes). Kinematics only: the
          executed swing also carries the torso's counter-rotation, which the bound leaves
          out (it is an upper bound). Computed once per robot and gait parameters.
        """
        r, p = self.robot, self.params
        cyc = cycle_for(r)
        key = (r.name, r.mass, self.walker.h, cyc.L_c, cyc.T_c, p.clearance_m, p.v_touchdown,
               p.swing_profile, p.swing_ramp_fraction)
        if key not in _SWING_BOUND_CACHE:
            D = 0.5 * cyc.L_c
            T = cyc.T_c - p.ds_s
            for _ in range(20):
                ratio = self._swing_peak_ratios(D, T)
                T_new = T * float(np.max(ratio))
                done = abs(T_new - T) <= 1e-6 * T
                T = T_new
                if done:
                    break
            ratio = self._swing_peak_ratios(D, T)
            k = int(np.argmax(ratio))
            _SWING_BOUND_CACHE[key] = (2.0 * D / T, ("hip", "knee", "ankle")[k])
        v, joint = _SWING_BOUND_CACHE[key]
        D_max = 0.5 * r.step_reach_m
        w = self.wbc
        key_st = (r.name, r.mass, self.walker.h, D_max, tuple(w.q_lo), tuple(w.q_hi),
                  tuple(w.v_max), tuple(w.params.a_brake_support_radps2))
        if key_st not in _STANCE_REACH_CACHE:
            _STANCE_REACH_CACHE[key_st] = self._stance_reach(D_max)
        table, st_joint = _STANCE_REACH_CACHE[key_st]
        return StepLimits(D_max_m=D_max, V_swing_max_mps=v, limiting_joint=joint,
                          stance_reach=table, stance_limiting_joint=st_joint)

    #: CoM speeds [m/s] at which the stance leg's reach is tabulated (:meth:`_stance_reach`)
    STANCE_REACH_SPEEDS = tuple(0.25 * k for k in range(17))
    #: the reach's search: march step [m], then bisection to this [m]
    STANCE_REACH_STEP_M, STANCE_REACH_TOL_M = 0.01, 1e-5

    def _stance_reach(self, D_max: float) -> tuple[tuple, str]:
        """The stance leg's reach at touchdown (3-38) as a function of the CoM speed: per
        speed ẋ of :data:`STANCE_REACH_SPEEDS`, the largest D ≤ ``D_max`` at which the stance
        leg is within the controller's limits and *viable* as the QP keeps it
        (:func:`~pinwalk.multibody.wbc.joint_acceleration_bounds`: |q̇| ≤ v_max and
        q̇² ≤ 2 A d, d the distance to the limit the joint moves towards, A the support leg's
        braking deceleration ``a_brake_support_radps2``), in the touchdown state of a step:

        * posture: double support with the stance sole D behind the CoM and the landing
          sole the cycle's L_c/2 ahead, CoM at walking height, torso upright
          (:meth:`Robot.solve_posture`);
        * velocity: the CoM moving at (ẋ, 0), the stance sole still, the landing leg's joints
          still, and the centroidal angular momentum zero — the SWM's Assumption 3, which the
          QP's angular row keeps: the torso counter-rotates as the stance leg swings back
          under it, and the stance hip, measured from the torso, moves faster for it.

        A faster CoM reaches less far: the hip's braking room and the straightening knee's
        rate (q̇_knee = −D ẋ/(a b sin q_knee) on a two-link leg) both bind earlier. The state
        at D itself is judged (touchdown ends the stance): the largest viable D of a 1 cm
        grid, then bisection to :data:`STANCE_REACH_TOL_M`. Returns (((ẋ, D1_max), ...), the
        joint that binds first at or above the cycle's speed L_c/T_c).
        """
        r, w = self.robot, self.wbc
        m = r.model
        d = m.createData()
        cyc = cycle_for(r)
        D2, xd_c = 0.5 * abs(cyc.L_c), abs(cyc.L_c / cyc.T_c)
        st, sw = "right", "left"  # solve_posture puts the left foot ahead
        cols = [r.idx_v[f"{st}_{j}"] for j in ("hip", "knee", "ankle")]
        qcols = [r.idx_q[f"{st}_{j}"] for j in ("hip", "knee", "ankle")]
        k = [list(r.actuated_v).index(c) for c in cols]
        q_lo, q_hi, v_max = w.q_lo[k], w.q_hi[k], w.v_max[k]
        A = np.asarray(w.params.a_brake_support_radps2, dtype=float)
        S_sw = np.zeros((3, m.nv))
        S_sw[[0, 1, 2], [r.idx_v[f"{sw}_{j}"] for j in ("hip", "knee", "ankle")]] = 1.0

        def posture(D: float, q0):
            """(q, v per unit CoM speed) of the touchdown state with the stance sole D behind
            the CoM; None if the posture is out of reach or outside the joint limits."""
            try:
                q = r.solve_posture(PostureTargets(step_length_m=D + D2,
                                                   com_height_m=self.walker.h,
                                                   com_x_m=0.5 * (D - D2)), q0)
            except ModelError:
                return None
            pin.computeCentroidalMap(m, d, q)
            M = np.vstack([r.frame_jacobian_planar(q, f"{st}_sole"),
                           pin.jacobianCenterOfMass(m, d, q)[[0, 2]], d.Ag[4:5], S_sw])
            rhs = np.zeros(m.nv)
            rhs[3] = 1.0
            return q, np.linalg.solve(M, rhs)

        def binding(state, xd: float) -> np.ndarray:
            """The stance-leg joints (hip, knee, ankle) not viable in ``state`` at speed ẋ."""
            if state is None:
                return np.ones(3, dtype=bool)
            q, v1 = state
            v, qj = xd * v1[cols], q[qcols]
            room = np.where(v > 0.0, q_hi - qj, qj - q_lo)
            return (room < 0.0) | (np.abs(v) > v_max) | (v * v > 2.0 * A * np.maximum(room, 0.0))

        # the touchdown states on a grid of D (each IK from the previous), then per speed the
        # largest grid D whose state is viable, refined by bisection towards the next
        Ds = list(np.arange(0.0, D_max, self.STANCE_REACH_STEP_M)) + [D_max]
        states, q_prev = [], None
        for D in Ds:
            sd = posture(float(D), q_prev)
            states.append(sd)
            q_prev = sd[0] if sd is not None else q_prev
        table, joint = [], ""
        for xd in self.STANCE_REACH_SPEEDS:
            ok = [not binding(sd, xd).any() for sd in states]
            if ok[-1] or not any(ok):
                table.append((float(xd), float(D_max) if ok[-1] else 0.0))
                continue
            j = max(i for i, good in enumerate(ok) if good)
            lo, hi, s_ok = float(Ds[j]), float(Ds[j + 1]), states[j]
            s_hi = states[j + 1]
            while hi - lo > self.STANCE_REACH_TOL_M:
                mid = 0.5 * (lo + hi)
                sm = posture(mid, s_ok[0])
                if binding(sm, xd).any():
                    hi, s_hi = mid, sm
                else:
                    lo, s_ok = mid, sm
            table.append((float(xd), lo))
            if not joint and xd >= xd_c and s_hi is not None:
                joint = ("hip", "knee", "ankle")[int(np.argmax(binding(s_hi, xd)))]
        return tuple(table), joint or "none"

    def _swing_peak_ratios(self, D: float, T: float) -> np.ndarray:
        """Largest |q̇_j| / v_max,j of hip, knee, ankle of the swing leg along the plant's
        swing reference from D behind to D ahead of a still pelvis in T (:meth:`_step_limits`)."""
        r, p = self.robot, self.params
        q = r.solve_posture(PostureTargets(step_length_m=0.0, com_height_m=self.walker.h))
        side = "left"
        names = [f"{side}_{j}" for j in ("hip", "knee", "ankle")]
        cols = [r.idx_v[n] for n in names]
        vmax = np.array([r.v_max[list(r.actuated_v).index(c)] for c in cols])
        x0 = r.sole_pose(q, side)
        sw = SwingTrajectory(p.clearance_m, p.v_touchdown, profile=p.swing_profile,
                             ramp_fraction=p.swing_ramp_fraction)
        start = x0 - np.array([D, 0.0, 0.0])
        q = self._move_foot(q, side, start)
        sw.start(start, 0.0, T, x0[0] + D)
        worst = np.zeros(3)
        for f in np.linspace(0.0, 1.0, self.SWING_SAMPLES + 1):
            pos, vel, _ = sw.update(float(f * T), T, x0[0] + D)
            q = self._move_foot(q, side, pos)
            J = r.frame_jacobian_planar(q, f"{side}_sole")[:, cols]
            worst = np.maximum(worst, np.abs(np.linalg.solve(J, vel)) / vmax)
        return worst

    def _height_cap(self, y: float, yd: float) -> tuple[float, float] | None:
        """The highest CoM height the stance leg reaches now, and its rate: with the hip at
        (dx, dz) from the stance ankle and the leg's reach ℓ, the hip can be at most
        √(ℓ² − dx²) − margin above the ankle; the CoM moves with the hip (torso held upright)."""
        d = self._data  # (placements and velocities from computeCentroidalMomentum(q, v))
        jh, ja = self._leg_joints[self.stance]
        ell = self._leg_reach[self.stance]
        ph, pa = d.oMi[jh].translation, d.oMi[ja].translation
        dx, dz = float(ph[0] - pa[0]), float(ph[2] - pa[2])
        rad = ell * ell - dx * dx
        if rad <= 0.0:
            return y - dz, yd
        root = math.sqrt(rad)
        vh = pin.getVelocity(self.robot.model, d, jh, pin.LOCAL_WORLD_ALIGNED).linear
        va = pin.getVelocity(self.robot.model, d, ja, pin.LOCAL_WORLD_ALIGNED).linear
        dzmax_dt = -dx * float(vh[0] - va[0]) / root
        return (y + root - self.params.reach_margin_m - dz,
                yd + dzmax_dt - float(vh[2] - va[2]))

    def _lift_foot(self, q: np.ndarray, side: str, dz: float) -> np.ndarray:
        """Raise one sole by ``dz`` (same x, flat) by Gauss-Newton on that leg's three joints."""
        return self._move_foot(q, side, self.robot.sole_pose(q, side) + np.array([0.0, dz, 0.0]))

    def _move_foot(self, q: np.ndarray, side: str, target: np.ndarray) -> np.ndarray:
        """Put one sole at ``target`` (x, z, pitch) by Gauss-Newton on that leg's three joints."""
        r = self.robot
        q = q.copy()
        cols = [r.idx_v[f"{side}_{j}"] for j in ("hip", "knee", "ankle")]
        for _ in range(50):
            err = target - r.sole_pose(q, side)
            if float(err @ err) < 1e-24:
                break
            J = r.frame_jacobian_planar(q, f"{side}_sole")[:, cols]
            q[[r.idx_q[f"{side}_{j}"] for j in ("hip", "knee", "ankle")]] += np.linalg.solve(J, err)
        return q

    def _initial_velocity(self, q: np.ndarray, xd0: float, yd0: float) -> np.ndarray:
        """v with the stance sole at rest, torso pitch rate 0, the CoM at (xd0, yd0) and the
        swing leg's joints still (the swing foot moves with the hip)."""
        r = self.robot
        if xd0 == 0.0 and yd0 == 0.0:
            return np.zeros(r.nv)
        d = self._data
        Js = r.frame_jacobian_planar(q, f"{self.stance}_sole")
        Jcom = pin.jacobianCenterOfMass(r.model, d, q)[[0, 2]]
        Jp = np.zeros((1, r.nv))
        Jp[0, r.idx_v["base_pitch"]] = 1.0
        cols = list(r.base_v) + [r.idx_v[f"{self.stance}_{j}"] for j in ("hip", "knee", "ankle")]
        J = np.vstack([Js, Jcom, Jp])[:, cols]
        v = np.zeros(r.nv)
        v[cols] = np.linalg.solve(J, np.r_[0.0, 0.0, 0.0, xd0, yd0, 0.0])
        return v

    def _com(self) -> tuple[float, float, float, float, float]:
        """CoM x, z, velocity ẋ, ż and thesis-sense angular momentum H of the current state
        (computed once per simulator state: measure() and advance() share it)."""
        key = self.sim.step_count
        if self._com_key == key:
            return self._com_val
        pin.computeCentroidalMomentum(self.robot.model, self._data, self.sim.q, self.sim.v)
        cx, _, cz = self._com_pos.tolist()
        lx, _, lz, _, ay, _ = self._hg.tolist()  # (linear; angular)
        M = self.M
        self._com_key, self._com_val = key, (cx, cz, lx / M, lz / M, -ay)
        return self._com_val

    def measure(self) -> Measurement:
        key = (self.sim.step_count, self.stance)
        if self._meas_key != key:
            self._meas_key, self._meas = key, self._measure()
        return self._meas

    def _measure(self) -> Measurement:
        x, y, xd, yd, H = self._com()
        if not self.record_signals:  # (the loop logs neither the CoP nor the extra signals)
            return Measurement(x, xd, math.nan, y, yd, H, -float(self.sim.q[2]), math.nan, {})
        res, out = self._last_res, self._last_out
        if out is None:  # no tick yet: no controller output, no contact forces
            cop, f, tau, lim_tau = math.nan, np.zeros((4, 2)), np.zeros(6), np.zeros(6)
            hdot_achieved = np.full(3, math.nan)
            status, iterations, solve_us, build_us, pin_us, fallback = -1, 0, 0.0, 0.0, 0.0, False
        else:
            # no copies: the simulator replaces sim.q / sim.v every step, and the step result,
            # the controller output, _hdot_ref and the swing task's arrays are new every tick
            cop, f, tau, hdot_achieved = res.cop_x, res.forces, out.tau, out.hdot_achieved
            lim_tau = res.limit_torques
            status, iterations = QP_STATUS_CODES.get(out.status, 99), out.iterations
            solve_us, build_us, pin_us = (out.solve_time_us, out.build_time_us,
                                          out.pinocchio_time_us)
            fallback = bool(out.fallback)
        q = self.sim.q
        extra = {
            "robot_q": q, "robot_v": self.sim.v, "tau": tau, "contact_forces": f,
            "limit_tau": lim_tau,
            "hdot_ref": self._hdot_ref, "hdot_achieved": hdot_achieved,
            "qp_status": status, "qp_iterations": iterations, "qp_solve_us": solve_us,
            "qp_build_us": build_us, "qp_pinocchio_us": pin_us, "sim_step_us": self._sim_us,
            "qp_fallback": fallback, "stance_left": self.stance == "left",
            "swing_ref": self._ft_swing.pos if self._swinging else _NAN3,
        }
        return Measurement(x, xd, math.nan, y, yd, H, -float(q[2]), cop, extra)

    # ------------------------------------------------------------------ control + physics
    def advance(self, z_cop_ref: float, z_i: float, t_i: float, h: float,
                wrench: Wrench = ZERO_WRENCH, plan=None) -> None:
        p = self.params
        x, y, _, yd, H = self._com()
        if plan is None:
            T_i, L_i = 0.4, 0.0
        else:
            d = plan.decision
            T_i, L_i = d.T, d.L
        # (3-34) with T_z = 0 in part (3): F_x is the LIPM force that puts the CoP at z_des
        # under the SWM's Assumption 3 (Ḣ ≈ 0); the robot's real Ḣ (swing leg, torso) then
        # moves the CoP inside the foot instead of being folded into F_x (spec ch3 §6.2 note).
        # Angular momentum is regulated towards zero separately, in the QP's angular row.
        cap = self._height_cap(y, yd) if p.reach_margin_m >= 0.0 else None
        fx, fy, _ = momentum_forces(x, y, yd, 0.0, 0.0,
                                    z_cop_ref, t_i, T_i, self.refs, p.gains, self.M,
                                    self._I, self.walker.h, self.walker.g, y_cap=cap)
        tz = -p.kd_angular * H
        self._hdot_ref = np.array([fx, fy - self.M * self.walker.g, -tz])
        task = self._task
        task.hdot_ref = self._hdot_ref
        feet = task.feet
        feet[self.stance] = self._ft_stance
        other = _OTHER[self.stance]
        if math.isinf(T_i):  # standing (the stop phase): both feet down
            feet[other] = self._ft_stance
        elif t_i < p.ds_s and not self._swinging and not self._skip_ds:
            ft = self._ft_unload
            ft.f_max_scale = 1.0 - t_i / p.ds_s if p.ds_s else 0.0
            feet[other] = ft
        else:
            x_land = z_i + L_i
            if not self._swinging:
                self.swing.start(self.robot.sole_pose(self.sim.q, other), t_i, T_i, x_land)
                self._swinging = True
            ft = self._ft_swing
            ft.pos, ft.vel, ft.acc = self.swing.update(t_i, T_i, x_land)
            ft.landing = t_i >= T_i - p.landing_lead_s
            feet[other] = ft
        out = self.wbc.solve(self.sim.q, self.sim.v, task)
        if out.fallback:
            self._step_qp_fail += 1
        f_ext = None
        if not wrench.is_zero:
            f_ext = {p.push_frame: (wrench.fx, wrench.fy, -wrench.tau)}
        ts = time.perf_counter()
        res = self.sim.step(out.tau, f_ext)
        self._sim_us = (time.perf_counter() - ts) * 1e6
        self._last_res, self._last_out = res, out
        if res.fallen:
            self.fall_reason = res.fall_reason
            return
        if self._swinging:
            t_lift = self.swing.t_lift
            if (t_i - t_lift) / max(T_i - t_lift, 1e-6) >= p.min_swing_fraction:
                k0, k1 = (0, 1) if other == "left" else (2, 3)
                f = res.forces
                if f[k0, 1] + f[k1, 1] > p.touchdown_force_N:
                    self._landed = True

    def touchdown_detected(self) -> bool:
        return self._landed

    def touchdown(self, z_target: float) -> float:
        """The swing foot has landed: it becomes the stance foot; returns its sole-centre x."""
        self.stance = _OTHER[self.stance]
        self._landed = False
        self._swinging = False
        self._skip_ds = False
        self._z_stance = float(self.robot.sole_pose(self.sim.q, self.stance)[0])
        return self._z_stance

    def step_extra(self) -> dict:
        out = {"qp_fallback_ticks": self._step_qp_fail}
        if self._step_qp_fail:
            out["violations"] = ["qp"]
        self._step_qp_fail = 0
        return out
