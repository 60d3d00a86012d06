"""Whole-body controller: a centroidal-momentum QP solved with ProxSuite.

Maps the momentum-rate reference of the step-level layer (thesis (3-34) through
:func:`pinwalk.momentum.momentum_forces`) to joint torques of the planar multibody robot — the
"mapping from momentum rates to joint accelerations" the thesis leaves as future work (Ch. 5,
suggestion 2), written with the centroidal momentum matrix A_G (Orin & Goswami 2008; Lee &
Goswami 2012 for the linear-over-angular priority).

Decision variables ``x = (v̇, f)``: the 9 generalised accelerations and the planar contact
forces (f_x, f_z) at the heel and toe of both feet (8), in :data:`~pinwalk.robot.CONTACT_POINTS`
order. Torques are recovered from the actuated rows of the dynamics,
``τ = (M v̇ + h − J_cᵀ f)_act``.

Equalities (9 rows, fixed size so one ``proxqp.dense.QP`` is reused every tick):

* floating-base rows of the dynamics: ``(M v̇ + h − J_cᵀ f)_base = 0`` (3);
* per stance foot, one planar sole constraint ``J_sole v̇ + J̇_sole v = −K_d J_sole v``
  (3 rows: x, z, pitch — not two point constraints, which over-determine a rotating foot, shared
  notes §2); a foot being unloaded in double support rolls about its toe (heel-off: the toe
  point is fixed, 2 rows, the heel carries no force); the rows of a foot in the air are zero.

Inequalities: the planar friction pyramid ``|f_x| ≤ μ f_z`` per point (8 rows), torque limits
``|τ| ≤ τ_max`` (6 rows); boxes ``f_min ≤ f_z ≤ f_max`` on loaded points (so the CoP stays in
the sole), ``f = 0`` on points of a swinging foot, an upper ramp on a foot being unloaded.

Cost (weighted least squares, every task as a residual of v̇ and f):

* centroidal momentum rate ``A_G v̇ + Ȧ_G v − ḣ_ref`` (rows x, z, pitch), linear weighted above
  angular, normalised by M;
* swing-foot planar acceleration ``J v̇ + J̇ v − a_ref`` (a PD around the swing trajectory);
* torso pitch (the base's pitch acceleration) and a weak joint posture task;
* regularisation of v̇ and f.

Every tick reports the ProxSuite status, iterations and solve time. If the QP fails (infeasible,
iteration cap) it is re-solved from a cold start; if that fails, once more without the torque
limits (the torques are then clipped, status ``solved_without_torque_limits``); if that fails
too, the previous tick's torques are held. Every fallback tick is flagged ``fallback=True`` —
the run never crashes on a QP.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from proxsuite import proxqp

from .errors import ParameterError, check_range
from .robot import CONTACT_POINTS, PLANAR_ROWS, SIDES, Robot

__all__ = ["WbcParams", "FootTask", "WbcTask", "WbcOutput", "WholeBodyController"]

_LWA = pin.LOCAL_WORLD_ALIGNED
_P = list(PLANAR_ROWS)
INF = 1e20
FOOT_MODES = ("stance", "unload", "swing")


@dataclass(frozen=True)
class WbcParams:
    """Weights, gains and limits of the whole-body QP (units in brackets).

    Attributes:
        mu: friction coefficient used by the controller (below the simulator's 0.8, margin).
        f_min_N: minimum normal force on each point of a stance foot [N].
        f_max_N: maximum normal force per point [N].
        w_lin, w_ang: weights of the linear (x, z) and angular momentum-rate residuals,
            normalised by M² (residuals in m/s² and m²/s²·... — see the module docstring);
            linear above angular as Lee & Goswami.
        w_swing: swing-foot acceleration task weight [per (m/s²)²].
        w_torso, w_posture: torso pitch and joint posture acceleration tasks.
        w_acc, w_force: regularisation of v̇ and of f/(M g).
        kp_swing, kd_swing: swing-foot PD around its trajectory [1/s², 1/s].
        kp_torso, kd_torso: torso pitch PD [1/s², 1/s].
        kp_posture, kd_posture: joint posture PD [1/s², 1/s].
        kd_contact: sole-velocity damping in the contact constraint [1/s].
        swing_z_factor: extra weight factor of the swing foot's vertical row (landing on time
            matters more than the exact horizontal path).
        w_roll: weight of the task keeping an unloading (toe-rolling) foot near flat.
        limit_margin, w_limit, kp_limit, kd_limit: soft joint-limit barrier: within
            ``limit_margin`` [rad] of a position limit a PD task (weight w_limit) pushes back.
        eps_abs: ProxSuite absolute tolerance. max_iter: ProxSuite iteration cap.
    """

    mu: float = 0.7
    f_min_N: float = 2.0
    f_max_N: float = 3000.0
    w_lin: float = 1000.0
    w_ang: float = 600.0
    w_swing: float = 1.0
    w_torso: float = 0.3
    w_posture: float = 1e-2
    w_acc: float = 1e-6
    w_force: float = 1e-6
    kp_swing: float = 900.0
    kd_swing: float = 60.0
    kp_torso: float = 100.0
    kd_torso: float = 20.0
    kp_posture: float = 100.0
    kd_posture: float = 20.0
    kd_contact: float = 20.0
    swing_z_factor: float = 30.0
    w_roll: float = 0.0
    limit_margin: float = 0.1
    w_limit: float = 0.0
    kp_limit: float = 400.0
    kd_limit: float = 40.0
    eps_abs: float = 1e-6
    max_iter: int = 200

    def __post_init__(self) -> None:
        check_range("mu", self.mu, 0.0, 10.0, lo_open=True)
        check_range("f_min_N", self.f_min_N, 0.0, 1e4, unit="N")
        check_range("f_max_N", self.f_max_N, self.f_min_N, 1e6, lo_open=True, unit="N")
        for n in ("w_lin", "w_ang", "w_swing", "w_torso", "w_posture", "w_acc", "w_force",
                  "kp_swing", "kd_swing", "kp_torso", "kd_torso", "kp_posture", "kd_posture",
                  "kd_contact", "swing_z_factor", "w_roll", "limit_margin", "w_limit",
                  "kp_limit", "kd_limit"):
            check_range(n, getattr(self, n), 0.0, 1e8)
        check_range("eps_abs", self.eps_abs, 0.0, 1.0, lo_open=True)
        check_range("max_iter", self.max_iter, 1, 1e6)


@dataclass
class FootTask:
    """What one foot does this tick.

    Attributes:
        mode: "stance" (sole fixed, loaded), "unload" (toe fixed, the foot free to roll about
            it, normal force capped by ``f_max_scale``·f_max — double-support weight transfer)
            or "swing".
        f_max_scale: cap on the normal force of an unloading foot, in [0, 1].
        pos, vel, acc: swing reference of the sole frame (x, z, pitch) [m, m, rad and rates],
            used in "swing" mode.
    """

    mode: str = "stance"
    f_max_scale: float = 1.0
    pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acc: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass
class WbcTask:
    """The references of one tick.

    Attributes:
        hdot_ref: desired centroidal momentum rate, Pinocchio planar rows
            (L̇_x [N], L̇_z [N], L̇_pitch about +y [N·m]).
        feet: a :class:`FootTask` per side ("left", "right").
        torso_pitch_ref: base pitch reference (Pinocchio sense) [rad].
        q_posture: actuated joint posture reference [rad] (None: the robot's walking posture).
    """

    hdot_ref: np.ndarray
    feet: dict[str, FootTask]
    torso_pitch_ref: float = 0.0
    q_posture: np.ndarray | None = None


@dataclass
class WbcOutput:
    """Result of one tick: torques, the QP's accelerations and forces, and diagnostics."""

    tau: np.ndarray
    vdot: np.ndarray
    forces: np.ndarray  # (4, 2) in CONTACT_POINTS order
    hdot_achieved: np.ndarray  # A_G v̇ + Ȧ_G v (planar rows), predicted by the QP
    status: str
    iterations: int
    solve_time_us: float
    build_time_us: float
    fallback: bool
    pinocchio_time_us: float = 0.0  # the Pinocchio calls inside build_time_us


_STATUS = {
    proxqp.PROXQP_SOLVED: "solved",
    proxqp.PROXQP_MAX_ITER_REACHED: "max_iter",
    proxqp.PROXQP_PRIMAL_INFEASIBLE: "primal_infeasible",
    proxqp.PROXQP_DUAL_INFEASIBLE: "dual_infeasible",
    proxqp.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: "closest_primal_feasible",
    proxqp.PROXQP_NOT_RUN: "not_run",
}


class WholeBodyController:
    """Centroidal-momentum QP for a planar :class:`~pinwalk.robot.Robot` (see module docstring).

    Args:
        robot: the robot; the controller keeps its own Pinocchio ``Data``.
        params: :class:`WbcParams`.
    """

    def __init__(self, robot: Robot, params: WbcParams | None = None) -> None:
        self.robot = robot
        self.params = params or WbcParams()
        m = robot.model
        self.model = m
        self.data = m.createData()
        self.nv = nv = m.nv
        self.n = n = nv + 8
        self.n_eq = 9
        self.n_in = 14
        self.M_total = robot.mass
        self.g = robot.gravity
        self._base = np.asarray(robot.base_v)
        self._act = np.asarray(robot.actuated_v)
        self._pitch = robot.idx_v["base_pitch"]
        self._pt_ids = [robot.frame_id(p) for p in CONTACT_POINTS]
        self._sole_ids = {s: robot.frame_id(f"{s}_sole") for s in SIDES}
        self._side_points = {"left": (0, 1), "right": (2, 3)}
        self.q_posture = robot.joint_angles(robot.q_walking).copy()
        self.tau_max = robot.tau_max.copy()
        # buffers
        self.H = np.zeros((n, n))
        self.gv = np.zeros(n)
        self.A = np.zeros((self.n_eq, n))
        self.b = np.zeros(self.n_eq)
        self.C = np.zeros((self.n_in, n))
        self.lo = np.zeros(self.n_in)
        self.up = np.zeros(self.n_in)
        self.lbox = np.full(n, -INF)
        self.ubox = np.full(n, INF)
        self.Jc = np.zeros((8, nv))
        mu = self.params.mu
        for k in range(4):  # friction pyramid rows: f_x - mu f_z <= 0, -f_x - mu f_z <= 0
            self.C[2 * k, nv + 2 * k] = 1.0
            self.C[2 * k, nv + 2 * k + 1] = -mu
            self.C[2 * k + 1, nv + 2 * k] = -1.0
            self.C[2 * k + 1, nv + 2 * k + 1] = -mu
        self.lo[:8] = -INF
        self.up[:8] = 0.0
        self.qp = proxqp.dense.QP(n, self.n_eq, self.n_in, True)
        s = self.qp.settings
        s.eps_abs = self.params.eps_abs
        s.eps_rel = 0.0
        s.max_iter = int(self.params.max_iter)
        s.verbose = False
        s.compute_timings = True
        s.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._initialized = False
        self._last_tau = np.zeros(6)
        self._zero_v = np.zeros(nv)
        self.last_pinocchio_us = 0.0
        self.ticks = 0

    def __repr__(self) -> str:
        return (f"WholeBodyController(n={self.n}, n_eq={self.n_eq}, n_in={self.n_in}, "
                f"params={self.params})")

    # ------------------------------------------------------------------ build
    def _build(self, q: np.ndarray, v: np.ndarray, task: WbcTask) -> dict:
        """Assemble H, g, A, b, C, l, u and the boxes for this tick; returns the terms."""
        p = self.params
        m, d, nv = self.model, self.data, self.nv
        t0 = time.perf_counter()
        pin.computeAllTerms(m, d, q, v)  # M, nle, J (joint Jacobians), Ag, com
        Mm = d.M
        nle = d.nle
        Ag = d.Ag[_P]
        bias = pin.computeCentroidalMomentumTimeVariation(m, d, q, v, self._zero_v).vector[_P]
        # forward kinematics with a = 0 is now in d: frame classical accelerations = drifts
        pin.updateFramePlacements(m, d)
        self.last_pinocchio_us = (time.perf_counter() - t0) * 1e6
        Jc = self.Jc
        for k, fid in enumerate(self._pt_ids):
            Jc[2 * k: 2 * k + 2] = pin.getFrameJacobian(m, d, fid, _LWA)[0:3:2]
        H, gv, A, b, C = self.H, self.gv, self.A, self.b, self.C
        H[:] = 0.0
        gv[:] = 0.0
        A[:] = 0.0
        b[:] = 0.0
        # --- equalities: floating-base dynamics
        A[0:3, :nv] = Mm[self._base]
        A[0:3, nv:] = -Jc[:, self._base].T
        b[0:3] = -nle[self._base]
        # --- boxes and sole constraints per foot
        lbox, ubox = self.lbox, self.ubox
        lbox[nv:] = -INF
        ubox[nv:] = INF
        Mg = self.M_total * self.g
        swing_terms = []
        for j, side in enumerate(SIDES):
            ft = task.feet[side]
            if ft.mode not in FOOT_MODES:
                raise ParameterError(f"foot mode = {ft.mode!r}; allowed: {', '.join(FOOT_MODES)}")
            fid = self._sole_ids[side]
            Js = pin.getFrameJacobian(m, d, fid, _LWA)[_P]
            drift = pin.getFrameClassicalAcceleration(m, d, fid, _LWA).vector[_P]
            pts = self._side_points[side]
            if ft.mode == "swing":
                for k in pts:
                    lbox[nv + 2 * k: nv + 2 * k + 2] = 0.0
                    ubox[nv + 2 * k: nv + 2 * k + 2] = 0.0
                vel = Js @ v
                pose = _planar_pose(d.oMf[fid])
                err = ft.pos - pose
                a_ref = ft.acc + p.kp_swing * err + p.kd_swing * (ft.vel - vel)
                ws = p.w_swing * np.array([1.0, p.swing_z_factor, 1.0])
                H[:nv, :nv] += (Js.T * ws) @ Js
                gv[:nv] += (Js.T * ws) @ (drift - a_ref)
                swing_terms.append((side, pose, vel))
            elif ft.mode == "stance":
                r = 3 + 3 * j
                A[r: r + 3, :nv] = Js
                b[r: r + 3] = -drift - p.kd_contact * (Js @ v)
                for k in pts:
                    lbox[nv + 2 * k + 1] = p.f_min_N
                    ubox[nv + 2 * k + 1] = p.f_max_N
            else:  # unload: roll about the toe (heel-off), toe force capped by the ramp
                r = 3 + 3 * j
                heel, toe = pts
                Jt = Jc[2 * toe: 2 * toe + 2]
                a_t = pin.getFrameClassicalAcceleration(m, d, self._pt_ids[toe], _LWA).linear
                A[r: r + 2, :nv] = Jt
                b[r: r + 2] = -a_t[0:3:2] - p.kd_contact * (Jt @ v)
                lbox[nv + 2 * heel: nv + 2 * heel + 2] = 0.0
                ubox[nv + 2 * heel: nv + 2 * heel + 2] = 0.0
                lbox[nv + 2 * toe + 1] = 0.0
                ubox[nv + 2 * toe + 1] = p.f_max_N * min(max(ft.f_max_scale, 0.0), 1.0)
                # keep the rolling foot's pitch near flat (a heel-off, not a tip-over)
                pitch = _planar_pose(d.oMf[fid])[2]
                jp = Js[2]
                a_ref = -p.kp_swing * pitch - p.kd_swing * float(jp @ v)
                H[:nv, :nv] += p.w_roll * np.outer(jp, jp)
                gv[:nv] += p.w_roll * jp * (drift[2] - a_ref)
        # --- inequalities: torque limits on the actuated rows
        act = self._act
        C[8:14, :nv] = Mm[act]
        C[8:14, nv:] = -Jc[:, act].T
        self.lo[8:14] = -self.tau_max - nle[act]
        self.up[8:14] = self.tau_max - nle[act]
        # --- cost: centroidal momentum rate (normalised by M)
        M2 = self.M_total ** 2
        w = np.array([p.w_lin, p.w_lin, p.w_ang]) / M2
        res0 = bias - task.hdot_ref
        H[:nv, :nv] += (Ag.T * w) @ Ag
        gv[:nv] += (Ag.T * w) @ res0
        # torso pitch (the base is the torso)
        ip = self._pitch
        a_t = p.kp_torso * (task.torso_pitch_ref - q[self.robot.idx_q["base_pitch"]]) \
            - p.kd_torso * v[ip]
        H[ip, ip] += p.w_torso
        gv[ip] -= p.w_torso * a_t
        # joint posture
        qa = self.robot.joint_angles(q)
        qref = self.q_posture if task.q_posture is None else task.q_posture
        a_p = p.kp_posture * (qref - qa) - p.kd_posture * v[act]
        H[act, act] += p.w_posture
        gv[act] -= p.w_posture * a_p
        # joint position limits as a soft barrier: inside ``limit_margin`` of a limit, a stiff
        # PD pushes the joint back (a hard bound could contradict the contact equalities)
        near_lo = qa < self.robot.q_min + p.limit_margin
        near_hi = qa > self.robot.q_max - p.limit_margin
        for k in np.nonzero(near_lo | near_hi)[0]:
            tgt = (self.robot.q_min[k] + p.limit_margin if near_lo[k]
                   else self.robot.q_max[k] - p.limit_margin)
            iv = act[k]
            a_l = p.kp_limit * (tgt - qa[k]) - p.kd_limit * v[iv]
            H[iv, iv] += p.w_limit
            gv[iv] -= p.w_limit * a_l
        # regularisation
        H[np.arange(nv), np.arange(nv)] += p.w_acc
        H[np.arange(nv, self.n), np.arange(nv, self.n)] += p.w_force / Mg ** 2
        return {"M": Mm, "nle": nle, "Ag": Ag, "bias": bias, "swing": swing_terms}

    # ------------------------------------------------------------------ solve
    def solve(self, q: np.ndarray, v: np.ndarray, task: WbcTask) -> WbcOutput:
        """One control tick: build, update + warm-started solve, recover the torques."""
        t0 = time.perf_counter()
        terms = self._build(q, v, task)
        t1 = time.perf_counter()
        qp = self.qp
        if not self._initialized:
            qp.init(self.H, self.gv, self.A, self.b, self.C, self.lo, self.up, self.lbox,
                    self.ubox)
            self._initialized = True
        else:
            qp.update(self.H, self.gv, self.A, self.b, self.C, self.lo, self.up, self.lbox,
                      self.ubox, update_preconditioner=False)
        qp.solve()
        info = qp.results.info
        status = _STATUS.get(info.status, str(info.status))
        iters = int(info.iter)
        fallback = False
        relaxed = False
        if status != "solved":  # fallback 1: cold start
            qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            qp.solve()
            info = qp.results.info
            status = _STATUS.get(info.status, str(info.status))
            iters += int(info.iter)
            if status != "solved":  # fallback 2: drop the torque limits (torques clipped below)
                lo, up = self.lo.copy(), self.up.copy()
                lo[8:14], up[8:14] = -INF, INF
                qp.update(l=lo, u=up, update_preconditioner=False)
                qp.solve()
                info = qp.results.info
                status = _STATUS.get(info.status, str(info.status))
                iters += int(info.iter)
                relaxed = status == "solved"
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        x = qp.results.x
        if status == "solved" and np.all(np.isfinite(x)):  # (also after fallback 2)
            vdot = x[: self.nv].copy()
            f = x[self.nv:].copy()
            tau = (terms["M"][self._act] @ vdot + terms["nle"][self._act]
                   - self.Jc[:, self._act].T @ f)
            tau = np.clip(tau, -self.tau_max, self.tau_max)
            self._last_tau = tau
        else:
            fallback = True
            vdot = np.full(self.nv, math.nan)
            f = np.full(8, math.nan)
            tau = self._last_tau.copy()
        t2 = time.perf_counter()
        self.ticks += 1
        hdot = terms["Ag"] @ vdot + terms["bias"] if not fallback else np.full(3, math.nan)
        if relaxed:
            status = "solved_without_torque_limits"
        return WbcOutput(tau=tau, vdot=vdot, forces=f.reshape(4, 2), hdot_achieved=hdot,
                         status=status, iterations=iters,
                         solve_time_us=(t2 - t1) * 1e6, build_time_us=(t1 - t0) * 1e6,
                         fallback=fallback or relaxed, pinocchio_time_us=self.last_pinocchio_us)


def _planar_pose(M: pin.SE3) -> np.ndarray:
    R = M.rotation
    return np.array([M.translation[0], M.translation[2], math.atan2(R[0, 2], R[2, 2])])
