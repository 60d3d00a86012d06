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

Solving (fast path): with at most one foot on the ground (single support, flight) the QP is first
solved *exactly* from the previous tick's active set — one KKT system ``[[H, Eᵀ], [E, 0]]``
(LAPACK ``dgesv``), accepted only if every other inequality holds to ``eps_abs`` and every active
multiplier has the right sign, i.e. all KKT conditions of the convex QP hold: that is the unique
optimum (H is positive definite), which ProxSuite approaches within its tolerance (torques agree
to ~1e-4 N·m; only the heel/toe split of f_x, which no torque sees, differs — it is fixed by the
tiny force regularisation alone). A few primal-dual active-set steps follow a wrong guess; then
ProxSuite runs, warm-started from the last exact solution. With both feet on the ground the
split of the load between the feet is, again, fixed only by that regularisation, and the walk
depends on where ProxSuite's warm-started iterates stop, so those ticks always use ProxSuite
(as before). ``exact_active_set=False`` uses ProxSuite on every tick.

Every tick reports the status, iterations and solve time. If the QP fails (infeasible,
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
from scipy.linalg import lapack

from .errors import ParameterError, check_range
from .robot import CONTACT_POINTS, PLANAR_ROWS, SIDES, Robot

__all__ = ["WbcParams", "FootTask", "WbcTask", "WbcOutput", "WholeBodyController"]

_LWA = pin.LOCAL_WORLD_ALIGNED
_P = list(PLANAR_ROWS)
INF = 1e20
FOOT_MODES = ("stance", "unload", "swing")
_FOOT_ROWS = {"stance": 3, "unload": 2, "swing": 0}  # rows of A per foot mode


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
        eps_abs: ProxSuite absolute tolerance. max_iter: ProxSuite iteration cap.
        exact_active_set: with at most one foot on the ground, solve the QP exactly from the
            previous tick's active set (one KKT solve) before calling ProxSuite (see the
            module docstring); False: ProxSuite every tick.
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
    eps_abs: float = 1e-6
    max_iter: int = 200
    exact_active_set: bool = True

    def __post_init__(self) -> None:
        check_range("mu", self.mu, 0.0, 10.0, lo_open=True)
        check_range("f_min_N", self.f_min_N, 0.0, 1e4, unit="N")
        check_range("f_max_N", self.f_max_N, self.f_min_N, 1e6, lo_open=True, unit="N")
        for n in ("w_lin", "w_ang", "w_swing", "w_torso", "w_posture", "w_acc", "w_force",
                  "kp_swing", "kd_swing", "kp_torso", "kd_torso", "kp_posture", "kd_posture",
                  "kd_contact", "swing_z_factor"):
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
        self.tau_max = robot.tau_max.copy()  # (a property: keeps -tau_max in step)
        self._iq_pitch = robot.idx_q["base_pitch"]
        self._act_q = _as_index(robot.actuated_q)
        self._bs = _as_index(self._base)
        self._ac = _as_index(self._act)
        na = len(self._act)
        p = self.params
        Mg = self.M_total * self.g
        # --- QP buffers, written in place every tick; the constant blocks are set here once:
        # the force regularisation (H's f block), the friction rows of C and their bounds.
        self.H = np.zeros((n, n))
        self.gv = np.zeros(n)
        self.A = np.zeros((self.n_eq, n))
        self.b = np.zeros(self.n_eq)
        self.C = np.zeros((self.n_in, n))
        self.lo = np.zeros(self.n_in)
        self.up = np.zeros(self.n_in)
        self.lbox = np.full(n, -INF)
        self.ubox = np.full(n, INF)
        fi = np.arange(nv, n)
        self.H[fi, fi] = p.w_force / Mg ** 2
        mu = p.mu
        for k in range(4):  # friction pyramid rows: f_x - mu f_z <= 0, -f_x - mu f_z <= 0
            self.C[2 * k, nv + 2 * k] = 1.0
            self.C[2 * k, nv + 2 * k + 1] = -mu
            self.C[2 * k + 1, nv + 2 * k] = -1.0
            self.C[2 * k + 1, nv + 2 * k + 1] = -mu
        self.lo[:8] = -INF
        self.up[:8] = 0.0
        # Jacobians of this tick: rows 0:8 the (x, z) rows of the contact points, then the planar
        # rows (x, z, pitch) of the left and the right sole
        self._Jall = np.zeros((14, nv))
        self.Jc = self._Jall[0:8]  # (a view)
        # stacked weighted-least-squares task rows R (cost 1/2 |R v̇ + r|²_w): rows 0:3 momentum
        # rate, 3 torso pitch, 4:4+na posture, then 3 rows per foot (swing / roll), zero and
        # weight 0 when unused. H_vv = Rᵀ diag(w) R + w_acc I, g_v = Rᵀ diag(w) r.
        self._o_feet = o = 4 + na
        nr = o + 6
        self._R = np.zeros((nr, nv))
        self._RW = np.zeros((nr, nv))
        self._r = np.zeros(nr)
        self._w = np.zeros((nr, 1))
        M2 = self.M_total ** 2
        self._w[0:3, 0] = (p.w_lin / M2, p.w_lin / M2, p.w_ang / M2)
        self._R[3, self._pitch] = 1.0
        self._w[3, 0] = p.w_torso
        self._R[4 + np.arange(na), self._act] = 1.0
        self._w[4:o, 0] = p.w_posture
        self._D_acc = p.w_acc * np.eye(nv)
        self._Hvv = np.zeros((nv, nv))
        self._bias = np.zeros(3)
        self._modes = [None, None]  # foot modes of the last build (constant blocks per mode)
        self._box_dirty = True  # the boxes changed since the last ProxSuite update
        # rows of A: 0:3 floating base, 3:6 left sole, 6:9 right sole (zero rows when unused);
        # _eq_idx: the rows in use (a slice when contiguous), _n_eq_used: how many
        self._foot_r0 = [3, 6]
        self._n_eq_used = 3
        self._eq_idx: slice | list = slice(0, 3)
        self._ws = None  # last exact solve (solution, KKT structure), a ProxSuite warm start
        self._ws_rows: tuple = (slice(0, 3), 3)
        self._exact_ok = False
        self._fix_key: tuple = ()
        self._fix_cache: dict = {}
        self._kkt_cache: dict = {}
        # active-set guess for the exact solve: constraint id (0..n_in-1: rows of C;
        # n_in + i: box of x_i) -> side (+1 upper bound active, -1 lower)
        self._active: dict[int, int] | None = None
        self.last_path = "none"  # "active_set" (exact KKT solve) or "proxsuite"
        self.active_set_ticks = 0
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

    @property
    def tau_max(self) -> np.ndarray:
        """Torque limits used by the QP [N m] (assignable)."""
        return self._tau_max

    @tau_max.setter
    def tau_max(self, value: np.ndarray) -> None:
        self._tau_max = np.array(value, dtype=float)
        self._neg_tau_max = -self._tau_max

    def __repr__(self) -> str:
        return (f"WholeBodyController(n={self.n}, n_eq={self.n_eq}, n_in={self.n_in}, "
                f"params={self.params})")

    # ------------------------------------------------------------------ build
    def _set_mode(self, j: int, side: str, mode: str) -> None:
        """Write the blocks that only change with a foot's mode (boxes, zero rows, weights)."""
        if mode not in FOOT_MODES:
            raise ParameterError(f"foot mode = {mode!r}; allowed: {', '.join(FOOT_MODES)}")
        p, nv = self.params, self.nv
        lbox, ubox = self.lbox, self.ubox
        heel, toe = self._side_points[side]
        fh, ftoe = nv + 2 * heel, nv + 2 * toe
        o = self._o_feet + 3 * j
        self._R[o: o + 3] = 0.0
        self._r[o: o + 3] = 0.0
        w = self._w
        if mode == "swing":
            lbox[fh: fh + 2] = 0.0
            ubox[fh: fh + 2] = 0.0
            lbox[ftoe: ftoe + 2] = 0.0
            ubox[ftoe: ftoe + 2] = 0.0
            w[o: o + 3, 0] = (p.w_swing, p.w_swing * p.swing_z_factor, p.w_swing)
        elif mode == "stance":
            lbox[fh], ubox[fh] = -INF, INF
            lbox[ftoe], ubox[ftoe] = -INF, INF
            lbox[fh + 1] = lbox[ftoe + 1] = p.f_min_N
            ubox[fh + 1] = ubox[ftoe + 1] = p.f_max_N
            w[o: o + 3, 0] = 0.0
        else:  # unload: heel free of force; the toe's normal-force cap is set every tick
            lbox[fh: fh + 2] = 0.0
            ubox[fh: fh + 2] = 0.0
            lbox[ftoe], ubox[ftoe] = -INF, INF
            lbox[ftoe + 1] = 0.0
            w[o: o + 3, 0] = 0.0
        self._modes[j] = mode
        self._box_dirty = True

    def _layout(self) -> None:
        """Zero the sole rows of A and b; note the rows in use by the feet's modes."""
        self.A[3:] = 0.0
        self.b[3:] = 0.0
        rows = [0, 1, 2]
        for j in range(2):
            r0 = self._foot_r0[j]
            rows += range(r0, r0 + _FOOT_ROWS[self._modes[j]])
        self._n_eq_used = len(rows)
        contiguous = rows == list(range(len(rows)))
        self._eq_idx = slice(0, len(rows)) if contiguous else rows
        # exact solves only with at most one foot on the ground: with two, the split of the
        # load between the feet is fixed only by the tiny force regularisation, and ProxSuite's
        # warm-started iterates (to its tolerance) decide it — the walk depends on that path
        self._exact_ok = sum(md != "swing" for md in self._modes) <= 1

    def _build(self, q: np.ndarray, v: np.ndarray, task: WbcTask) -> dict:
        """Assemble H, g, A, b, C, l, u and the boxes for this tick (in place); returns the
        terms the torque recovery needs.

        Only the blocks that change are written: the force regularisation, the friction rows and
        the per-mode boxes / zero rows stay from :meth:`__init__` / :meth:`_set_mode`.
        """
        p = self.params
        m, d, nv = self.model, self.data, self.nv
        pc = time.perf_counter
        t0 = pc()
        pin.computeAllTerms(m, d, q, v)  # M, nle, J (joint Jacobians), Ag, com, frame drifts
        bias = pin.computeCentroidalMomentumTimeVariation(m, d, q, v, self._zero_v).vector
        self.last_pinocchio_us = (pc() - t0) * 1e6
        Mm, nle = d.M, d.nle
        bs, ac = self._bs, self._ac
        gfj, gfa = pin.getFrameJacobian, pin.getFrameClassicalAcceleration
        Jall, Jc = self._Jall, self.Jc
        pt = self._pt_ids
        Jc[0:2] = gfj(m, d, pt[0], _LWA)[0:3:2]
        Jc[2:4] = gfj(m, d, pt[1], _LWA)[0:3:2]
        Jc[4:6] = gfj(m, d, pt[2], _LWA)[0:3:2]
        Jc[6:8] = gfj(m, d, pt[3], _LWA)[0:3:2]
        sid = self._sole_ids
        Jall[8:11] = gfj(m, d, sid["left"], _LWA)[0:5:2]
        Jall[11:14] = gfj(m, d, sid["right"], _LWA)[0:5:2]
        vel = np.dot(Jall, v).tolist()
        A, b, C, R, r = self.A, self.b, self.C, self._R, self._r
        # --- equalities: floating-base dynamics; inequalities: torque limits (actuated rows)
        A[0:3, :nv] = Mm[bs]
        np.negative(Jc[:, bs].T, out=A[0:3, nv:])
        np.negative(nle[bs], out=b[0:3])
        C[8:14, :nv] = Mm[ac]
        np.negative(Jc[:, ac].T, out=C[8:14, nv:])
        nle_a = nle[ac]
        np.subtract(self._neg_tau_max, nle_a, out=self.lo[8:14])
        np.subtract(self.tau_max, nle_a, out=self.up[8:14])
        # --- momentum rate, torso and posture task rows (normalised by M via the weights)
        R[0:3] = d.Ag[0:5:2]
        bx, _, bz, _, bp, _ = bias.tolist()
        hx, hz, hp = task.hdot_ref.tolist()
        r[0:3] = (bx - hx, bz - hz, bp - hp)
        bias3 = self._bias
        bias3[:] = (bx, bz, bp)
        ip = self._pitch
        vip = float(v[ip])
        r[3] = -(p.kp_torso * (task.torso_pitch_ref - float(q[self._iq_pitch]))
                 - p.kd_torso * vip)
        qa = q[self._act_q]
        va = v[ac]
        qref = self.q_posture if task.q_posture is None else task.q_posture
        kpp, kdp = p.kp_posture, p.kd_posture
        r[4: self._o_feet] = [kpp * (a - b_) + kdp * c for a, b_, c in
                              zip(qa.tolist(), np.asarray(qref).tolist(), va.tolist(),
                                  strict=True)]
        # --- per foot: sole constraints, boxes, swing / roll tasks
        kdc = p.kd_contact
        feet = task.feet
        fl, fr = feet["left"], feet["right"]
        if fl.mode != self._modes[0] or fr.mode != self._modes[1]:
            if fl.mode != self._modes[0]:
                self._set_mode(0, "left", fl.mode)
            if fr.mode != self._modes[1]:
                self._set_mode(1, "right", fr.mode)
            self._layout()
        capz = [False, False]
        for j, side in enumerate(SIDES):
            ft = fl if j == 0 else fr
            mode = ft.mode
            fid = sid[side]
            o = self._o_feet + 3 * j
            js = 8 + 3 * j
            if mode == "stance":
                rr = self._foot_r0[j]
                A[rr: rr + 3, :nv] = Jall[js: js + 3]
                dx, _, dz, _, dp, _ = gfa(m, d, fid, _LWA).vector.tolist()
                b[rr] = -dx - kdc * vel[js]
                b[rr + 1] = -dz - kdc * vel[js + 1]
                b[rr + 2] = -dp - kdc * vel[js + 2]
            elif mode == "swing":
                dx, _, dz, _, dp, _ = gfa(m, d, fid, _LWA).vector.tolist()
                px, pz, pp = _planar_pose_f(pin.updateFramePlacement(m, d, fid))
                vx, vz, vp = vel[js: js + 3]
                rx, rz, rp = ft.pos.tolist()
                ux, uz, up = ft.vel.tolist()
                ax, az, ap = ft.acc.tolist()
                kp, kd = p.kp_swing, p.kd_swing
                R[o: o + 3] = Jall[js: js + 3]
                r[o] = dx - (ax + kp * (rx - px) + kd * (ux - vx))
                r[o + 1] = dz - (az + kp * (rz - pz) + kd * (uz - vz))
                r[o + 2] = dp - (ap + kp * (rp - pp) + kd * (up - vp))
            else:  # unload: roll about the toe (heel-off), toe force capped by the ramp
                rr = self._foot_r0[j]
                toe = self._side_points[side][1]
                jt = 2 * toe
                A[rr: rr + 2, :nv] = Jc[jt: jt + 2]
                a_t = gfa(m, d, pt[toe], _LWA).linear
                b[rr] = -float(a_t[0]) - kdc * vel[jt]
                b[rr + 1] = -float(a_t[2]) - kdc * vel[jt + 1]
                cap = p.f_max_N * min(max(ft.f_max_scale, 0.0), 1.0)
                self.ubox[nv + jt + 1] = cap
                capz[j] = cap == 0.0
                self._box_dirty = True
        self._fix_key = (self._modes[0], self._modes[1], capz[0], capz[1])
        # --- cost: H_vv = Rᵀ W R + w_acc I, g_v = Rᵀ W r (the f block of H is constant)
        RW = self._RW
        np.multiply(R, self._w, out=RW)
        Hvv = self._Hvv
        np.dot(RW.T, R, out=Hvv)
        H, gv = self.H, self.gv
        np.add(Hvv, self._D_acc, out=H[:nv, :nv])
        np.dot(RW.T, r, out=gv[:nv])
        return {"nle_act": nle_a, "Ag": R[0:3], "bias": bias3}


    # ------------------------------------------------------------------ exact active-set solve
    def _active_set_solve(self, max_solves: int = 4) -> tuple[np.ndarray, int] | None:
        """The QP's exact solution from the previous tick's active set, or None.

        With a guessed set of active inequalities, the QP's KKT conditions become one linear
        system ``[[H, Eᵀ], [E, 0]] (x, λ) = (−g, e)`` (E: the equality rows, the active rows of C
        and the active bounds). Its solution is accepted only if every other inequality holds
        (to ``eps_abs``) and every active inequality's multiplier has the right sign — then it
        satisfies all KKT conditions of the convex QP, i.e. it *is* the optimum (unique: H is
        positive definite), the one ProxSuite converges to within its tolerance. Otherwise the
        violated rows are added, the wrong-sign ones dropped, and the system solved again (a
        primal-dual active-set step), at most ``max_solves`` times; then None (ProxSuite runs).

        Points whose normal force is fixed by its box (a swing foot, an unloaded heel, a toe at
        the end of its ramp) have their friction rows replaced by ``f_x = 0``, the same feasible
        set without the linearly dependent rows. Returns ``(x, number of KKT solves)``.
        """
        act = self._active
        if act is None or not self._exact_ok or not self.params.exact_active_set:
            return None
        n, n_in = self.n, self.n_in
        fx = self._fix_cache.get(self._fix_key)
        if fx is None:
            fx = self._fixed_structure()
        fixed, skip = fx
        ma = self._n_eq_used
        H, C = self.H, self.C
        lbox, ubox, lo, up = self.lbox, self.ubox, self.lo, self.up
        tp = self.params.eps_abs
        if len(act) > len(skip) or any(i in skip for i in act):
            act = {i: sd for i, sd in act.items() if i not in skip}
        for ns in range(1, max_solves + 1):
            key = (self._fix_key, tuple(act.items()))
            st = self._kkt_cache.get(key)
            if st is None:
                st = self._kkt_structure(key, act, fixed, skip, ma)
            K0, c_ids, x_ids, chk_c, chk_x, sides, _ = st
            k = K0.shape[0]
            K = K0.copy()
            K[:n, :n] = H
            eq = self._eq_idx
            K[n: n + ma, :n] = self.A[eq]
            mc = len(c_ids)
            if mc:
                K[n + ma: n + ma + mc, :n] = C[c_ids]
            K[:n, n:] = K[n:, :n].T
            rhs = np.empty(k)
            np.negative(self.gv, out=rhs[:n])
            rhs[n: n + ma] = self.b[eq]
            if k > n + ma:
                tv = [float(up[i]) if act[i] > 0 else float(lo[i]) for i in c_ids]
                tv += [float(ubox[v]) if act[v + n_in] > 0 else float(lbox[v]) for v in x_ids]
                tv += [val for _, val in fixed]
                rhs[n + ma:] = tv
            _, _, sol, info = lapack.dgesv(K, rhs, overwrite_a=True, overwrite_b=True)
            if info != 0:
                return None
            sl = sol.tolist()
            if not math.isfinite(sum(sl)):
                return None
            x = sol[:n]
            new = None
            # multipliers of the active inequalities: λ ≥ 0 on an upper bound, ≤ 0 on a lower
            for pos, i, sd in sides:
                if sd * sl[pos] < 0.0:
                    new = dict(act) if new is None else new
                    del new[i]
            # the inactive inequalities must hold
            cx = np.dot(C, x).tolist()
            lol, upl = lo.tolist(), up.tolist()
            for i in chk_c:
                c = cx[i]
                if c > upl[i] + tp:
                    new = dict(act) if new is None else new
                    new[i] = 1
                elif c < lol[i] - tp:
                    new = dict(act) if new is None else new
                    new[i] = -1
            if chk_x:
                lbl, ubl = lbox.tolist(), ubox.tolist()
                for v in chk_x:
                    xv = sl[v]
                    if xv > ubl[v] + tp:
                        new = dict(act) if new is None else new
                        new[n_in + v] = 1
                    elif xv < lbl[v] - tp:
                        new = dict(act) if new is None else new
                        new[n_in + v] = -1
            if new is None:
                self._active = act
                self._ws = (sol, st)
                self._ws_rows = (eq, ma)
                return x, ns
            act = new
        return None

    def _fixed_structure(self) -> tuple[list, set]:
        """Force boxes held as equalities ``[(var, value)]`` and the ids not to check (the
        friction rows of a point whose normal force is fixed, fixed boxes), per foot modes."""
        nv, n_in = self.nv, self.n_in
        lbl, ubl = self.lbox.tolist(), self.ubox.tolist()
        fixed, skip = [], set()
        for k in range(4):
            ix, iz = nv + 2 * k, nv + 2 * k + 1
            if lbl[iz] == ubl[iz]:
                skip.update((2 * k, 2 * k + 1, n_in + ix, n_in + iz))
                fixed.append((iz, lbl[iz]))
                fixed.append((ix, lbl[ix] if lbl[ix] == ubl[ix] else 0.0))
            elif lbl[ix] == ubl[ix]:
                skip.add(n_in + ix)
                fixed.append((ix, lbl[ix]))
        if len(self._fix_cache) > 64:
            self._fix_cache.clear()
        self._fix_cache[self._fix_key] = fixed, skip
        return fixed, skip

    def _kkt_structure(self, key, act, fixed, skip, ma):
        """The constant part of the KKT system of an active set (the unit rows of the held
        bounds), the rows to check and the multipliers whose sign to check."""
        n, nv, n_in = self.n, self.nv, self.n_in
        c_ids = [i for i in act if i < n_in]
        x_ids = [i - n_in for i in act if i >= n_in]
        mc = len(c_ids)
        xv = x_ids + [v for v, _ in fixed]
        k = n + ma + mc + len(xv)
        K0 = np.zeros((k, k))
        r0 = n + ma + mc
        for j, v in enumerate(xv):
            K0[r0 + j, v] = 1.0
        chk_c = [i for i in range(n_in) if i not in act and i not in skip]
        chk_x = [v for v in range(nv, n) if n_in + v not in act and n_in + v not in skip
                 and (self.lbox[v] > -INF or self.ubox[v] < INF)]
        sides = [(n + ma + j, i, act[i]) for j, i in enumerate(c_ids)]
        sides += [(r0 + j, v + n_in, act[v + n_in]) for j, v in enumerate(x_ids)]
        st = (K0, c_ids, x_ids, chk_c, chk_x, sides, xv)
        if len(self._kkt_cache) > 256:
            self._kkt_cache.clear()
        self._kkt_cache[key] = st
        return st

    def _warm_start(self) -> tuple[np.ndarray, np.ndarray, None]:
        """ProxSuite's (x, y) from the last exact solve (its multipliers are ProxSuite's:
        ``H x + g + Aᵀ y + Cᵀ z_C + z_box = 0``). No z: in ProxSuite 0.8 a z warm start of a
        box-constrained QP corrupts the heap (it checks n_in entries, then writes n_in + n)."""
        sol, _ = self._ws
        self._ws = None
        n = self.n
        eq, ma = self._ws_rows
        y = np.zeros(self.n_eq)
        y[eq] = sol[n: n + ma]
        return sol[:n].copy(), y, None

    def _active_from_proxsuite(self) -> None:
        """Active-set guess for the next tick from ProxSuite's inequality multipliers."""
        z = self.qp.results.z.tolist()
        self._active = {i: (1 if zi > 0.0 else -1) for i, zi in enumerate(z) if zi != 0.0}

    def _proxsuite_solve(self) -> tuple[np.ndarray, str, int, bool]:
        """ProxSuite update + warm-started solve, with the cold-start / no-torque-limit
        fallbacks; returns ``(x, status, iterations, relaxed)``."""
        qp = self.qp
        if not self._initialized:
            qp.init(self.H, self.gv, self.A, self.b, self.C, self.lo, self.up, self.lbox,
                    self.ubox)
            self._initialized = True
        elif self._box_dirty:
            qp.update(self.H, self.gv, self.A, self.b, self.C, self.lo, self.up, self.lbox,
                      self.ubox, update_preconditioner=False)
        else:  # boxes unchanged: not passed (ProxSuite keeps the previous ones)
            qp.update(self.H, self.gv, self.A, self.b, self.C, self.lo, self.up,
                      update_preconditioner=False)
        self._box_dirty = False
        if self._ws is not None:  # the last tick was solved exactly: warm start from it
            qp.solve(*self._warm_start())
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        else:
            qp.solve()
        info = qp.results.info
        status = _STATUS.get(info.status) or str(info.status)
        iters = int(info.iter)
        relaxed = False
        if status != "solved":  # fallback 1: cold start
            qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            qp.solve()
            info = qp.results.info
            status = _STATUS.get(info.status) or str(info.status)
            iters += int(info.iter)
            if status != "solved":  # fallback 2: drop the torque limits (torques clipped below)
                lo, up = self.lo.copy(), self.up.copy()
                lo[8:14], up[8:14] = -INF, INF
                qp.update(l=lo, u=up, update_preconditioner=False)
                self._box_dirty = True  # (forces the full update next time)
                qp.solve()
                info = qp.results.info
                status = _STATUS.get(info.status) or str(info.status)
                iters += int(info.iter)
                relaxed = status == "solved"
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        if status == "solved" and not relaxed:
            self._active_from_proxsuite()
        else:
            self._active = None
        return qp.results.x, status, iters, relaxed

    # ------------------------------------------------------------------ solve
    def reference_solution(self, eps_abs: float = 1e-11) -> tuple[np.ndarray, np.ndarray]:
        """(v̇, τ) of the QP built by the last :meth:`solve`, re-solved cold by ProxSuite to
        ``eps_abs`` — the yardstick for the exact active-set path (tests, profiling)."""
        res = proxqp.dense.solve(self.H, self.gv, self.A, self.b, self.C, self.lo, self.up,
                                 l_box=self.lbox, u_box=self.ubox, eps_abs=eps_abs,
                                 eps_rel=0.0, max_iter=100000)
        x = res.x
        tau = np.clip(self.C[8:14] @ x + self.data.nle[self._act], -self.tau_max,
                      self.tau_max)
        return x[: self.nv].copy(), tau

    def solve(self, q: np.ndarray, v: np.ndarray, task: WbcTask) -> WbcOutput:
        """One control tick: build, update + warm-started solve, recover the torques."""
        pc = time.perf_counter
        t0 = pc()
        terms = self._build(q, v, task)
        t1 = pc()
        exact = self._active_set_solve() if self._initialized else None
        if exact is not None:
            x, iters = exact
            status = "solved"
            fallback = relaxed = False
            self.last_path = "active_set"
            self.active_set_ticks += 1
        else:
            x, status, iters, relaxed = self._proxsuite_solve()
            fallback = False
            self.last_path = "proxsuite"
        nv = self.nv
        if status == "solved" and math.isfinite(sum(x.tolist())):  # (also after fallback 2)
            vdot = x[:nv].copy()
            f = x[nv:].copy()
            # τ = (M v̇ + h − J_cᵀ f)_act: the torque rows of C times x, plus h_act
            tau = np.dot(self.C[8:14], x)
            tau += terms["nle_act"]
            np.minimum(tau, self.tau_max, out=tau)
            np.maximum(tau, self._neg_tau_max, out=tau)
            self._last_tau = tau
        else:
            fallback = True
            vdot = np.full(nv, math.nan)
            f = np.full(8, math.nan)
            tau = self._last_tau.copy()
        t2 = pc()
        self.ticks += 1
        if fallback:
            hdot = np.full(3, math.nan)
        else:
            hdot = np.dot(terms["Ag"], vdot)
            hdot += terms["bias"]
        if relaxed:
            status = "solved_without_torque_limits"
        return WbcOutput(tau=tau, vdot=vdot, forces=f.reshape(4, 2), hdot_achieved=hdot,
                         status=status, iterations=iters,
                         solve_time_us=(t2 - t1) * 1e6, build_time_us=(t1 - t0) * 1e6,
                         fallback=fallback or relaxed, pinocchio_time_us=self.last_pinocchio_us)


def _as_index(idx: np.ndarray) -> slice | np.ndarray:
    """A slice for contiguous indices (views instead of fancy-index copies), else the array."""
    idx = np.asarray(idx)
    if len(idx) and bool(np.all(np.diff(idx) == 1)):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _planar_pose_f(M: pin.SE3) -> tuple[float, float, float]:
    """(x, z, pitch) of a placement, as floats."""
    h = M.np.tolist()
    return h[0][3], h[2][3], math.atan2(h[0][2], h[2][2])
