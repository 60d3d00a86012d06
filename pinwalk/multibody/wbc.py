"""Whole-body controller: a centroidal-momentum QP over the joint torques, solved with ProxSuite.

Maps the momentum-rate reference of the step-level layer (thesis (3-34) through
:func:`pinwalk.lipm.momentum.momentum_forces`) to joint torques of the planar multibody robot — the
"mapping from momentum rates to joint accelerations" the thesis leaves as future work (Ch. 5,
suggestion 2), written with the centroidal momentum matrix A_G (Orin & Goswami 2008; Lee &
Goswami 2012 for the linear-over-angular priority).

**The QP is posed over the six joint torques τ only.** The equalities determine everything else:
with the stance contacts held rigid, the constrained dynamics

    [[M, −J_λᵀ], [J_c, 0]] (v̇, λ) = (Sᵀ τ − h, −J̇_c v − K_d J_c v)          (K)

give the accelerations v̇ and the contact forces λ as an affine function of τ,
``(v̇, λ) = X (τ, 1)`` — one LU solve of K (at most 15 × 15) with seven right-hand sides per
tick. Substituting it into the cost and the inequalities leaves a dense QP with n = 6 variables,
no equality and ≤ 8 inequality rows, the torque limits being ProxSuite *box* constraints. It is
the same optimisation problem as the one over (v̇, f, τ) with the dynamics as equality rows
(:meth:`WholeBodyController.reference_solution` solves that full problem and the tests compare
the two), only smaller: the old 17-variable, 9-equality formulation of this module spent most
of its time building and solving what the equalities already fix.

Contacts (per foot mode, rows of J_c; λ are the forces *on* the robot):

* ``stance``: the sole is fixed — three rows (x, z, pitch) of the sole frame's LOCAL Jacobian —
  and λ = (F_x, F_z, M_y) is the sole wrench in the sole frame, so K is symmetric. With the
  heel at x_h and the toe at x_t on the sole (r̄_z: their mean height above the sole frame), the
  normal forces at heel and toe are ``f_h = (M_y − r̄_z F_x + x_t F_z)/(x_t − x_h)`` and
  ``f_t = F_z − f_h``; the inequalities are ``f_min ≤ f_h, f_t ≤ f_max`` (the CoP stays in the
  sole) and the friction pyramid ``|F_x| ≤ μ F_z`` — the same feasible set as per-point
  pyramids, since any F_x inside the summed pyramid splits into the points' (tangential force
  split equally between heel and toe, the least-norm split the simulator also picks). The
  friction axes are the sole's; a stance sole is held flat, so they are the ground's.
* ``unload`` (double-support weight transfer, heel-off): the toe point is fixed (x, z rows of its
  LOCAL_WORLD_ALIGNED Jacobian), the foot rolls about it, λ = the toe force (f_x, f_z) with
  ``|f_x| ≤ μ f_z`` and ``0 ≤ f_z ≤ cap`` (the cap ramps to zero), the heel carries nothing.
* ``swing``: no rows, no force; the foot follows its trajectory through a cost task.

Cost (weighted least squares of residuals that are affine in (v̇, λ), hence in τ):

* centroidal momentum rate ``A_G v̇ + Ȧ_G v − ḣ_ref`` (rows x, z, pitch), linear weighted above
  angular, normalised by M²;
* swing-foot planar acceleration ``J v̇ + J̇ v − a_ref`` (a PD around the swing trajectory), its
  vertical row weighted ``swing_z_factor`` more (landing on time matters most);
* torso pitch (the base's pitch acceleration) and a weak joint-posture PD;
* regularisation of v̇ and of λ/(M g) (both 1e-6). In double support the split of the load
  between the feet is seen by no task, only by these terms and the weak posture task; a
  "least-norm" force regularisation strong enough to decide it alone (1e-3) makes the trailing
  foot carry its full ramp during the weight transfer, which costs Talos its gait (q error
  5.6 cm instead of 0.4 cm), so it is kept at 1e-6.

Stacking the weighted residual rows as ``Y = R X + r`` gives ``H = Y_τᵀ Y_τ`` and
``g = Y_τᵀ y₀`` in one product. H is positive definite (τ ↦ v̇ is injective and v̇ is
regularised).

Assembly: the Pinocchio calls of a tick (``computeAllTerms``, the centroidal bias, the frame
Jacobians, drifts and the swing sole's placement) are timed as one block. The rest of the tick
— copying those terms into a per-foot-mode workspace, (K)'s solve, Y, Q, D, the unconstrained
minimiser and its check — is a few hundred floating-point loops on which NumPy spends ~45 µs of
call overhead. They run in the C extension :mod:`pinwalk.multibody._wbc_kernel`
(``pinwalk/multibody/_wbc_kernel.c``, built by ``pip install``; it reads Pinocchio's arrays through their
strides; ~5 µs), or, if it is not built, in :meth:`WholeBodyController._write_numpy` and
:meth:`WholeBodyController._assemble_numpy` — the readable reference of the same steps
(``tests/test_wbc_kernel.py`` compares the two).

Solving: the unconstrained minimiser ``τ* = −H⁻¹ g`` (Cholesky) is taken when it satisfies
every inequality and torque limit to ``eps_abs`` — it is then the QP's optimum (all KKT
conditions hold with no active constraint; τ is clipped to its limits, which it may exceed by
at most ``eps_abs``). Otherwise ProxSuite solves the QP, warm-started from
the previous result. If ProxSuite fails (infeasible, iteration cap) it is re-run from a cold
start; if that fails, once more without the torque limits (the torques are then clipped, status
``solved_without_torque_limits``); if that fails too, or the inputs are not finite, the previous
tick's torques are held. Every fallback tick is flagged ``fallback=True`` — the run never
crashes on a QP. Every tick reports the status, iterations, the path taken and its timings.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from proxsuite import proxqp
from scipy.linalg import lapack

from pinwalk.errors import ParameterError, check_choice, check_range
from pinwalk.multibody.model import SIDES, Robot

try:  # the compiled assembly (setup.py builds it; optional: NumPy does the same otherwise)
    from pinwalk.multibody import _wbc_kernel
except ImportError:  # pragma: no cover - depends on the build
    _wbc_kernel = None

__all__ = ["WbcParams", "FootTask", "WbcTask", "WbcOutput", "WholeBodyController"]

_LWA = pin.LOCAL_WORLD_ALIGNED
_LOCAL = pin.LOCAL
INF = 1e20
FOOT_MODES = ("stance", "unload", "swing")
_FOOT_ROWS = {"stance": 3, "unload": 2, "swing": 0}  # contact rows (= force variables) per mode
ASSEMBLIES = ("auto", "compiled", "numpy")
N_IN_PER_FOOT = 4  # inequality rows per foot (friction ×2, heel and toe normal force)


@dataclass(frozen=True)
class WbcParams:
    """Weights, gains and limits of the whole-body QP (units in brackets).

    Attributes:
        mu: friction coefficient used by the controller (below the simulator's 0.8, margin).
        f_min_N: minimum normal force on the heel and on the toe of a stance foot [N].
        f_max_N: maximum normal force per point [N].
        w_lin, w_ang: weights of the linear (x, z) and angular momentum-rate residuals,
            normalised by M²; linear above angular as Lee & Goswami.
        w_swing: swing-foot acceleration task weight [per (m/s²)²].
        w_torso, w_posture: torso pitch and joint posture acceleration tasks.
        w_acc, w_force: regularisation of v̇ and of λ/(M g) (see the module docstring on the
            load split between the feet in double support).
        kp_swing, kd_swing: swing-foot PD around its trajectory [1/s², 1/s].
        kp_torso, kd_torso: torso pitch PD [1/s², 1/s].
        kp_posture, kd_posture: joint posture PD [1/s², 1/s].
        kd_contact: sole-velocity damping in the contact constraint [1/s].
        swing_z_factor: extra weight factor of the swing foot's vertical row.
        eps_abs: ProxSuite absolute tolerance, and the tolerance to which the unconstrained
            minimiser must satisfy the inequalities to be accepted. max_iter: ProxSuite cap.
        exact_unconstrained: accept the unconstrained minimiser when it is feasible (the exact
            optimum); False: ProxSuite every tick.
        assembly: "compiled" (the C kernel :mod:`pinwalk.multibody._wbc_kernel`), "numpy" (the same
            steps with NumPy/LAPACK), or "auto" (compiled if it is built).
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
    exact_unconstrained: bool = True
    assembly: str = "auto"

    def __post_init__(self) -> None:
        check_choice("assembly", self.assembly, ASSEMBLIES)
        check_range("mu", self.mu, 0.0, 10.0, lo_open=True)
        check_range("f_min_N", self.f_min_N, 0.0, 1e4, unit="N")
        check_range("f_max_N", self.f_max_N, self.f_min_N, 1e6, lo_open=True, unit="N")
        for n in ("w_lin", "w_ang", "w_swing", "w_torso", "w_posture", "w_force",
                  "kp_swing", "kd_swing", "kp_torso", "kd_torso", "kp_posture", "kd_posture",
                  "kd_contact", "swing_z_factor"):
            check_range(n, getattr(self, n), 0.0, 1e8)
        # w_acc > 0 makes H positive definite (τ ↦ v̇ is injective)
        check_range("w_acc", self.w_acc, 0.0, 1e8, lo_open=True)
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


@dataclass(slots=True)
class WbcOutput:
    """Result of one tick: torques, the QP's accelerations and forces, and diagnostics.

    ``forces``: the QP's (f_x, f_z) at the points of :data:`~pinwalk.multibody.model.CONTACT_POINTS`
    [N] in their contact frames — a stance foot's in its sole frame (the tangential force split
    equally between heel and toe; the contact holds the sole flat, so these are world axes up
    to the sole's pitch), an unloading toe's in world axes. ``path``: "unconstrained" (the
    unconstrained minimiser was feasible, hence optimal) or "proxsuite".
    """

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
    path: str = "proxsuite"


_STATUS = {
    proxqp.PROXQP_SOLVED: "solved",
    proxqp.PROXQP_MAX_ITER_REACHED: "max_iter",
    proxqp.PROXQP_PRIMAL_INFEASIBLE: "primal_infeasible",
    proxqp.PROXQP_DUAL_INFEASIBLE: "dual_infeasible",
    proxqp.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: "closest_primal_feasible",
    proxqp.PROXQP_NOT_RUN: "not_run",
}


class _Layout:
    """The structure of the reduced QP for one pair of foot modes (built once per pair).

    All arrays are views into one float64 workspace ``ws`` (offsets in the int64 ``meta``), so
    the compiled assembly (:mod:`pinwalk.multibody._wbc_kernel`) and the NumPy one work on the same data:

    * ``K``, ``B``: (K) with its constant blocks (zeros, Sᵀ); ``X``: its solution;
    * ``R``, ``sw``: the stacked residual rows over (v̇, λ) — 0:3 momentum rate (A_G, per tick),
      then the PD rows (torso pitch, joint posture: selectors of v̇), the swing-foot rows
      (Jacobian, per tick), the regularisation rows (identity) — and their √weights; ``r``:
      the residual offsets; ``Y``, ``Q = YᵀY``;
    * ``D``: the inequalities as ``D (τ, 1) ≤ 0``: rows 0:n_in ``Sel (v̇, λ) ≤ uc``, then
      ``−Sel (v̇, λ) ≤ −lc`` (``SelD``, ``bnd``), then the torque limits ``±τ ≤ τ_max``;
    * ``F``: λ ↦ the points' (f_x, f_z) in their contact frames;
    * ``inp``: ḣ_ref, the bias Ȧ_G v, then per swing foot its drift J̇ v, pose and reference
      (position, velocity, acceleration); ``pdref``/``pdkp``/``pdkd``: the PD rows' references
      and gains; ``scal``: (K_d contact, kp swing, kd swing, eps_abs);
    * outputs of the unconstrained path: ``tau1`` = (τ, 1), ``xs`` = (v̇, λ), ``hdot``, ``fl``.
    """

    _META = ("nv", "na", "k", "nr", "o_swing", "n_swing", "n_pd", "n2", "nD")
    _ARRAYS = ("K", "B", "X", "R", "r", "sw", "Y", "Q", "SelD", "bnd", "D", "F", "xs", "hdot",
               "fl", "tau1", "pdref", "pdkp", "pdkd", "inp", "scal", "LU", "H", "g", "C", "lo",
               "up")

    def __init__(self, ctrl: WholeBodyController, modes: tuple[str, str]) -> None:
        p, nv, na, n_in = ctrl.params, ctrl.nv, ctrl.na, ctrl.n_in
        self.modes = modes
        self.nl = nl = sum(_FOOT_ROWS[md] for md in modes)
        self.k = k = nv + nl
        c1 = na + 1
        n_pd = 1 + na
        n_sw = sum(md == "swing" for md in modes)
        self.o_swing = o = 3 + n_pd
        self.n_task = o + 3 * n_sw
        nr = self.n_task + nv + nl
        n2, nD = 2 * n_in, 2 * n_in + 2 * na
        shapes = {"K": (k, k), "B": (k, c1), "X": (k, c1), "R": (nr, k), "r": (nr,),
                  "sw": (nr,), "Y": (nr, c1), "Q": (c1, c1), "SelD": (n2, k), "bnd": (n2,),
                  "D": (nD, c1), "F": (8, k), "xs": (k,), "hdot": (3,), "fl": (8,),
                  "tau1": (c1,), "pdref": (n_pd,), "pdkp": (n_pd,), "pdkd": (n_pd,),
                  "inp": (6 + 15 * n_sw,), "scal": (4,), "LU": (k, k), "H": (na, na),
                  "g": (na,), "C": (n_in, na), "lo": (n_in,), "up": (n_in,)}
        sizes = [math.prod(shapes[a]) for a in self._ARRAYS]
        offsets = np.cumsum([0] + sizes)
        self.ws = np.zeros(int(offsets[-1]))
        for a, off, shp in zip(self._ARRAYS, offsets, (shapes[a] for a in self._ARRAYS),
                               strict=False):
            setattr(self, a, self.ws[off: off + math.prod(shp)].reshape(shp))
        dims = dict(nv=nv, na=na, k=k, nr=nr, o_swing=o, n_swing=n_sw, n_pd=n_pd, n2=n2, nD=nD)
        meta = [dims[d] for d in self._META] + list(offsets[:-1]) + list(ctrl.pd_q) \
            + list(ctrl.pd_v)
        self.B[ctrl.actuated_v, np.arange(na)] = 1.0
        self.tau1[na] = 1.0
        self.pdref[:] = ctrl.pd_ref
        self.pdkp[:] = np.r_[p.kp_torso, np.full(na, p.kp_posture)]
        self.pdkd[:] = np.r_[p.kd_torso, np.full(na, p.kd_posture)]
        # (with exact_unconstrained off no minimiser passes: every tick goes to ProxSuite)
        self.scal[:] = (p.kd_contact, p.kp_swing, p.kd_swing,
                        p.eps_abs if p.exact_unconstrained else -INF)
        # per contact foot: (side index, mode, first λ row in K); per swing foot: (side, row
        # in R, offset in inp)
        self.contacts: list[tuple[int, str, int]] = []
        self.swings: list[tuple[int, str, int, int]] = []
        M2, Mg = ctrl.M_total ** 2, ctrl.M_total * ctrl.g
        w = np.zeros(nr)
        w[0:3] = (p.w_lin / M2, p.w_lin / M2, p.w_ang / M2)
        self.R[3 + np.arange(n_pd), ctrl.pd_v] = 1.0
        w[3] = p.w_torso
        w[4: 3 + n_pd] = p.w_posture
        self.R[self.n_task + np.arange(nv), np.arange(nv)] = 1.0
        w[self.n_task: self.n_task + nv] = p.w_acc
        self.R[self.n_task + nv + np.arange(nl), nv + np.arange(nl)] = 1.0
        w[self.n_task + nv:] = p.w_force / Mg ** 2
        Sel = np.zeros((n_in, k))
        lc, uc = np.full(n_in, -INF), np.full(n_in, INF)
        self.cap_row: dict[int, int] = {}
        row, mu, s_in = nv, p.mu, 6
        for j, (side, md) in enumerate(zip(SIDES, modes, strict=True)):
            i0, fh, ft = N_IN_PER_FOOT * j, 4 * j, 4 * j + 2  # (F rows of heel and toe)
            if md == "swing":
                self.swings.append((j, side, o, s_in))
                w[o: o + 3] = (p.w_swing, p.w_swing * p.swing_z_factor, p.w_swing)
                o += 3
                s_in += 15
                continue
            self.contacts.append((j, md, row))
            Sel[i0, row: row + 2] = (1.0, -mu)  # f_x − μ f_z ≤ 0
            Sel[i0 + 1, row: row + 2] = (-1.0, -mu)  # −f_x − μ f_z ≤ 0
            uc[i0] = uc[i0 + 1] = 0.0
            if md == "stance":  # λ = (F_x, F_z, M_y) in the sole frame
                xh, xt, rz = ctrl.foot_geometry[side]
                ell = xt - xh
                Sel[i0 + 2, row: row + 3] = (-rz / ell, xt / ell, 1.0 / ell)  # heel f_z
                Sel[i0 + 3, row: row + 3] = (rz / ell, -xh / ell, -1.0 / ell)  # toe f_z
                lc[i0 + 2: i0 + 4] = p.f_min_N
                uc[i0 + 2: i0 + 4] = p.f_max_N
                self.F[fh, row] = self.F[ft, row] = 0.5  # f_x split equally
                self.F[fh + 1] = Sel[i0 + 2]
                self.F[ft + 1] = Sel[i0 + 3]
            else:  # unload: λ = toe force (f_x, f_z), world axes; 0 ≤ f_z ≤ cap (per tick)
                Sel[i0 + 2, row + 1] = 1.0
                lc[i0 + 2] = 0.0
                self.cap_row[j] = i0 + 2
                self.F[ft, row] = self.F[ft + 1, row + 1] = 1.0
            row += _FOOT_ROWS[md]
        self.sw[:] = np.sqrt(w)
        self.sw_col = self.sw[:, None]
        self.SelD[:] = np.vstack([Sel, -Sel])
        self.bnd[:] = np.r_[uc, -lc]  # (the unload cap, row cap_row, is written per tick)
        self.D[n2:, :na] = np.vstack([np.eye(na), -np.eye(na)])
        ctrl.write_torque_rows(self)
        # for the kernel: (kind, row) per contact foot, (row in R, offset in inp) per swing foot
        meta += [len(self.contacts)]
        for _, md, row in self.contacts:
            meta += [0 if md == "stance" else 1, row]
        for _, _, o_r, s_in in self.swings:
            meta += [o_r, s_in]
        self.meta = np.array(meta, dtype=np.int64)
        # the outputs xs, hdot, fl, τ are contiguous in ws: one copy per tick hands them out
        o_xs = int(offsets[self._ARRAYS.index("xs")])
        self.out = self.ws[o_xs: o_xs + k + 3 + 8 + na]


class WholeBodyController:
    """Centroidal-momentum QP over the joint torques of a planar :class:`~pinwalk.multibody.model.Robot`
    (see the module docstring).

    Args:
        robot: the robot; the controller keeps its own Pinocchio ``Data``.
        params: :class:`WbcParams`.
    """

    def __init__(self, robot: Robot, params: WbcParams | None = None) -> None:
        self.robot = robot
        self.params = p = params or WbcParams()
        if p.assembly == "compiled" and _wbc_kernel is None:
            raise ParameterError("WbcParams.assembly = 'compiled' but the extension "
                                 "pinwalk.multibody._wbc_kernel is not built (reinstall with a C "
                                 "compiler: pip install -e .); allowed: 'auto', 'numpy'")
        self.assembly = "numpy" if p.assembly == "numpy" or _wbc_kernel is None else "compiled"
        m = robot.model
        self.model = m
        self.data = m.createData()
        self.nv = nv = m.nv
        self.actuated_v = np.asarray(robot.actuated_v)
        self.na = na = len(self.actuated_v)
        self.n_in = N_IN_PER_FOOT * len(SIDES)
        self.M_total = robot.mass
        self.g = robot.gravity
        self._sole_ids = [robot.frame_id(f"{s}_sole") for s in SIDES]
        self._toe_ids = [robot.frame_id(f"{s}_toe") for s in SIDES]
        self.foot_geometry = {s: _foot_geometry(robot, s) for s in SIDES}
        # PD rows: torso pitch then the actuated joints; residual kp (q − q_ref) + kd v
        self.pd_v = np.r_[robot.idx_v["base_pitch"], self.actuated_v]
        self.pd_q = np.r_[robot.idx_q["base_pitch"], robot.actuated_q]
        self.pd_ref = np.r_[0.0, robot.joint_angles(robot.q_walking)]
        self._pd_tmp = np.zeros(1 + na)
        self._layouts: dict[tuple[str, str], _Layout] = {}
        self._lay: _Layout | None = None
        self._zero_v = np.zeros(nv)
        self._posture_override = False
        self.tau_max = robot.tau_max.copy()  # (a property: keeps the QP's bounds in step)
        self.qp = proxqp.dense.QP(na, 0, self.n_in, True)
        s = self.qp.settings
        s.eps_abs = p.eps_abs
        s.eps_rel = 0.0
        s.max_iter = int(p.max_iter)
        s.verbose = False
        s.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._initialized = False
        self._last_tau = np.zeros(na)
        self.last_pinocchio_us = 0.0
        self.last_path = "none"
        self.ticks = 0
        self.unconstrained_ticks = 0

    @property
    def q_posture(self) -> np.ndarray:
        """Default joint posture reference [rad] (the robot's walking posture; assignable)."""
        return self.pd_ref[1:].copy()

    @q_posture.setter
    def q_posture(self, value: np.ndarray) -> None:
        self.pd_ref[1:] = value
        for lay in self._layouts.values():
            lay.pdref[1:] = value

    @property
    def tau_max(self) -> np.ndarray:
        """Torque limits used by the QP [N m] (assignable; the QP's box bounds)."""
        return self._tau_max

    @tau_max.setter
    def tau_max(self, value: np.ndarray) -> None:
        tm = np.array(value, dtype=float)
        if tm.shape != (self.na,) or not np.all(tm >= 0.0):
            raise ParameterError(f"tau_max = {value!r}: needs {self.na} limits >= 0 N m")
        self._tau_max = tm
        self._neg_tau_max = -tm
        self._box_dirty = True
        for lay in self._layouts.values():
            self.write_torque_rows(lay)

    def write_torque_rows(self, lay: _Layout) -> None:
        """The torque-limit rows ``±τ − τ_max ≤ 0`` of a layout's ``D``."""
        lay.D[2 * self.n_in:, self.na] = -np.r_[self._tau_max, self._tau_max]

    def __repr__(self) -> str:
        return (f"WholeBodyController(n={self.na} torques, n_in={self.n_in}, "
                f"assembly={self.assembly!r}, params={self.params})")

    # ------------------------------------------------------------------ build
    def _layout(self, feet: dict[str, FootTask]) -> _Layout:
        key = (feet["left"].mode, feet["right"].mode)
        lay = self._layouts.get(key)
        if lay is None:
            for md in key:
                check_choice("foot mode", md, FOOT_MODES)
            lay = self._layouts[key] = _Layout(self, key)
        return lay

    def _pinocchio_terms(self, q: np.ndarray, v: np.ndarray, lay: _Layout) -> list:
        """The tick's Pinocchio calls, timed as one block (the benchmark's "unavoidable" part).

        Returns the raw arrays in the kernel's argument order: M, h, A_G, the bias Ȧ_G v, then
        per contact foot its Jacobian and drift J̇ v (a stance sole: LOCAL, rows x, z, pitch; an
        unloading toe: LOCAL_WORLD_ALIGNED, rows x, z), per swing foot its sole's
        LOCAL_WORLD_ALIGNED Jacobian, drift and placement."""
        m, d = self.model, self.data
        gfj, gfa = pin.getFrameJacobian, pin.getFrameClassicalAcceleration
        pc = time.perf_counter
        t0 = pc()
        pin.computeAllTerms(m, d, q, v)  # M, nle, joint Jacobians, A_G
        # Ȧ_G v; its forward pass with v̇ = 0 leaves the frames' drift accelerations J̇ v
        terms = [d.M, d.nle, d.Ag,
                 pin.computeCentroidalMomentumTimeVariation(m, d, q, v, self._zero_v).vector]
        for j, md, _ in lay.contacts:
            if md == "stance":
                fid = self._sole_ids[j]
                terms += (gfj(m, d, fid, _LOCAL), gfa(m, d, fid, _LOCAL).vector)
            else:
                fid = self._toe_ids[j]
                terms += (gfj(m, d, fid, _LWA), gfa(m, d, fid, _LWA).linear)
        for j, _, _, _ in lay.swings:
            fid = self._sole_ids[j]
            terms += (gfj(m, d, fid, _LWA), gfa(m, d, fid, _LWA).vector,
                      pin.updateFramePlacement(m, d, fid).np)
        self.last_pinocchio_us = (pc() - t0) * 1e6
        return terms

    def _write_numpy(self, lay: _Layout, terms: list, refs: list) -> None:
        """Step 0 of the assembly with NumPy: the Pinocchio terms and the references
        (ḣ_ref, then position, velocity, acceleration per swing foot) into the workspace."""
        nv, na = self.nv, self.na
        K, B, Rr, inp = lay.K, lay.B, lay.R, lay.inp
        Mm, nle, Ag, bias = terms[:4]
        K[:nv, :nv] = Mm
        np.negative(nle, out=B[:nv, na])
        Rr[0:3, :nv] = Ag[0:5:2]
        inp[3:6] = bias[0:5:2]
        a = 4
        for _, md, row in lay.contacts:
            J, a0 = terms[a: a + 2]
            n = 3 if md == "stance" else 2
            K[row: row + n, :nv] = J[0: 2 * n - 1: 2]
            B[row: row + n, na] = a0[0: 2 * n - 1: 2]
            a += 2
        inp[0:3] = refs[0]
        for k, (_, _, o, s) in enumerate(lay.swings):
            J, a0, Mh = terms[a: a + 3]
            Rr[o: o + 3, :nv] = J[0:5:2]
            inp[s: s + 3] = a0[0:5:2]
            inp[s + 3: s + 6] = (Mh[0, 3], Mh[2, 3], math.atan2(Mh[0, 2], Mh[2, 2]))
            inp[s + 6: s + 15] = np.concatenate(refs[1 + 3 * k: 4 + 3 * k])
            a += 3

    def _assemble_numpy(self, q: np.ndarray, v: np.ndarray, lay: _Layout) -> int:
        """Steps 1–7 of :mod:`pinwalk.multibody._wbc_kernel` with NumPy/LAPACK (the reference of the
        compiled assembly, and its stand-in when the extension is not built): X from (K),
        ``Q = YᵀY``, the rows D, the unconstrained minimiser and, if it is feasible, xs, ḣ and
        the contact-frame forces. Returns 1 (feasible), 0 (solve the QP) or −1 (K singular)."""
        nv, na = self.nv, self.na
        K, B, Rr, r, inp = lay.K, lay.B, lay.R, lay.r, lay.inp
        kdc, kp, kd, eps = lay.scal.tolist()
        # 1. (K): −J_λᵀ = −J_cᵀ; J_c v̇ = −J̇_c v − K_d J_c v (B holds J̇_c v so far)
        if lay.nl:
            Jc = K[nv:, :nv]
            np.negative(Jc.T, out=K[:nv, nv:])
            Jv = np.dot(Jc, v)
            Jv *= kdc
            b = B[nv:, na]
            b += Jv
            np.negative(b, out=b)
        # 2. X = K⁻¹ B
        _, _, X, info = lapack.dgesv(K, B)
        if info != 0:
            return -1
        lay.X[:] = X
        # 3. residual offsets: momentum rate, PD rows, swing foot
        np.subtract(inp[3:6], inp[0:3], out=r[0:3])
        rpd, tmp = r[3: lay.o_swing], self._pd_tmp
        np.take(q, self.pd_q, out=rpd)
        rpd -= lay.pdref
        rpd *= lay.pdkp
        np.take(v, self.pd_v, out=tmp)
        tmp *= lay.pdkd
        rpd += tmp
        for _, _, o, s in lay.swings:
            dr, pose, pos, vel, acc = inp[s: s + 15].reshape(5, 3)
            r[o: o + 3] = dr - (acc + kp * (pos - pose) + kd * (vel - np.dot(Rr[o: o + 3, :nv], v)))
        # 4. Y = (R X + r e_7ᵀ) √w, Q = Yᵀ Y
        Y = np.dot(Rr, X, out=lay.Y)
        Y[:, na] += r
        Y *= lay.sw_col
        np.dot(Y.T, Y, out=lay.Q)
        # 5. inequality rows D (τ, 1) ≤ 0 (the torque rows are constant)
        D, n2 = lay.D, 2 * self.n_in
        np.dot(lay.SelD, X, out=D[:n2])
        D[:n2, na] -= lay.bnd
        # 6. the unconstrained minimiser and its feasibility; else the QP for ProxSuite
        Q = lay.Q
        if not math.isfinite(float(Q.sum()) + float(D[:n2].sum())):
            return -2
        _, x, info = lapack.dposv(Q[:na, :na], Q[:na, na])
        tau1 = lay.tau1
        if info == 0:
            np.negative(x, out=tau1[:na])
        if info != 0 or not float(np.dot(D, tau1).max()) <= eps:
            n_in = self.n_in
            lay.H[:] = Q[:na, :na]
            lay.g[:] = Q[:na, na]
            lay.C[:] = D[:n_in, :na]
            np.negative(D[:n_in, na], out=lay.up)  # C τ ≤ uc − c₀
            lay.lo[:] = D[n_in: n2, na]  # C τ ≥ lc − c₀
            return 0
        # 7. outputs, τ clipped to its limits (violated by at most eps)
        tau = np.clip(tau1[:na], self._neg_tau_max, self._tau_max)
        self._outputs(lay, tau)
        return 1

    def _outputs(self, lay: _Layout, tau: np.ndarray) -> None:
        """xs = X (τ, 1), ḣ = A_G v̇ + Ȧ_G v and the contact-frame forces, for a solution τ."""
        lay.tau1[: self.na] = tau
        np.dot(lay.X, lay.tau1, out=lay.xs)
        np.dot(lay.R[0:3, : self.nv], lay.xs[: self.nv], out=lay.hdot)
        lay.hdot += lay.inp[3:6]
        np.dot(lay.F, lay.xs, out=lay.fl)

    # ------------------------------------------------------------------ solve
    def _proxsuite_solve(self, lay: _Layout) -> tuple[np.ndarray | None, str, int, bool]:
        """ProxSuite on the reduced QP (warm-started, with the fallbacks of the module
        docstring). Returns ``(τ or None, status, iterations, relaxed)``."""
        na = self.na
        H, g, C, lo, up = lay.H, lay.g, lay.C, lay.lo, lay.up
        qp = self.qp
        if not self._initialized:
            qp.init(H, g, None, None, C, lo, up, self._neg_tau_max, self._tau_max)
            self._initialized = True
            self._box_dirty = False
        elif self._box_dirty:
            qp.update(H, g, None, None, C, lo, up, self._neg_tau_max, self._tau_max,
                      update_preconditioner=False)
            self._box_dirty = False
        else:  # boxes unchanged: not passed (ProxSuite keeps them)
            qp.update(H, g, None, None, C, lo, up, update_preconditioner=False)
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
            if status != "solved":  # fallback 2: drop the torque limits (torques clipped)
                big = np.full(na, INF)
                qp.update(l_box=-big, u_box=big, update_preconditioner=False)
                self._box_dirty = True  # (restored at the next update)
                qp.solve()
                info = qp.results.info
                status = _STATUS.get(info.status) or str(info.status)
                iters += int(info.iter)
                relaxed = status == "solved"
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        if status != "solved":
            return None, status, iters, False
        return qp.results.x.copy(), status, iters, relaxed

    def solve(self, q: np.ndarray, v: np.ndarray, task: WbcTask) -> WbcOutput:
        """One control tick: write the Pinocchio terms and references, assemble the reduced
        QP (compiled or NumPy), take the unconstrained minimiser if it is feasible, else
        solve with ProxSuite; recover v̇, ḣ and the contact forces."""
        pc = time.perf_counter
        t0 = pc()
        lay = self._layout(task.feet)
        self._lay = lay
        terms = self._pinocchio_terms(q, v, lay)
        feet = task.feet
        refs = [task.hdot_ref]
        for _, side, _, _ in lay.swings:
            ft = feet[side]
            refs += (ft.pos, ft.vel, ft.acc)
        lay.pdref[0] = task.torso_pitch_ref
        if task.q_posture is not None or self._posture_override:
            self._posture_override = task.q_posture is not None
            lay.pdref[1:] = self.pd_ref[1:] if task.q_posture is None else task.q_posture
        for j, i in lay.cap_row.items():
            lay.bnd[i] = self.params.f_max_N * min(max(feet[SIDES[j]].f_max_scale, 0.0), 1.0)
        if self.assembly == "compiled":
            try:
                code = _wbc_kernel.tick(lay.ws, lay.meta, q, v, *terms, *refs)
            except TypeError as e:
                raise ParameterError(f"{e}: q, v, WbcTask.hdot_ref and FootTask.pos/vel/acc "
                                     "must be float64 numpy arrays (q of nq, v of nv, the "
                                     "others of 3)") from None
        else:
            self._write_numpy(lay, terms, refs)
            code = self._assemble_numpy(q, v, lay)
        if code == -1:
            raise ParameterError(f"contact dynamics singular for foot modes {lay.modes}: the "
                                 "contact Jacobian lost rank")
        t1 = pc()
        self.ticks += 1
        relaxed = False
        if code == 1:
            tau, status, iters, path = lay.tau1, "solved", 0, "unconstrained"
            self.unconstrained_ticks += 1
        elif code == -2:
            tau, status, iters, path = None, "non_finite_input", 0, "none"
        else:
            tau, status, iters, relaxed = self._proxsuite_solve(lay)
            path = "proxsuite"
            if tau is not None and math.isfinite(sum(tau.tolist())):
                np.minimum(tau, self._tau_max, out=tau)
                np.maximum(tau, self._neg_tau_max, out=tau)
                self._outputs(lay, tau)
            else:
                tau = None
        self.last_path = path
        nv, k = self.nv, lay.k
        if tau is not None:
            o = lay.out.copy()  # (v̇, λ, ḣ, forces, τ)
            vdot, hdot, f_local, tau = o[:nv], o[k: k + 3], o[k + 3: k + 11], o[k + 11:]
            self._last_tau = tau
            fallback = relaxed
        else:
            fallback = True
            vdot = np.full(nv, math.nan)
            f_local = np.full(8, math.nan)
            hdot = np.full(3, math.nan)
            tau = self._last_tau.copy()
        t2 = pc()
        if relaxed:
            status = "solved_without_torque_limits"
        return WbcOutput(tau=tau, vdot=vdot, hdot_achieved=hdot, status=status,
                         iterations=iters, solve_time_us=(t2 - t1) * 1e6,
                         build_time_us=(t1 - t0) * 1e6, fallback=fallback,
                         pinocchio_time_us=self.last_pinocchio_us, path=path,
                         forces=f_local.reshape(4, 2))

    def reference_solution(self, eps_abs: float = 1e-11) -> dict[str, np.ndarray | float]:
        """The last tick's problem posed *without* the elimination — variables (v̇, λ, τ), the
        constrained dynamics (K) as equality rows, the same cost and inequalities — solved cold
        by ProxSuite to ``eps_abs``: the yardstick for the reduced QP and its unconstrained
        shortcut (tests, profiling).

        Returns ``vdot``, ``tau`` of that solution, its ``cost``, and ``cost_of_solve``: the
        same cost at the last :meth:`solve`'s solution (the two optima have equal cost).
        """
        lay = self._lay
        if lay is None:
            raise RuntimeError("reference_solution() needs a solve() first")
        k, na, n_in = lay.k, self.na, self.n_in
        n = k + na
        A = np.hstack([lay.K, -lay.B[:, :na]])
        Rw, rw = lay.R * lay.sw_col, lay.r * lay.sw
        H = np.zeros((n, n))
        H[:k, :k] = Rw.T @ Rw
        g = np.zeros(n)
        g[:k] = Rw.T @ rw
        C = np.zeros((n_in, n))
        C[:, :k] = lay.SelD[:n_in]
        lbox = np.r_[np.full(k, -INF), self._neg_tau_max]
        ubox = np.r_[np.full(k, INF), self._tau_max]
        res = proxqp.dense.solve(H, g, A, lay.B[:, na].copy(), C, -lay.bnd[n_in:],
                                 lay.bnd[:n_in], l_box=lbox, u_box=ubox, eps_abs=eps_abs,
                                 eps_rel=0.0, max_iter=100000)

        def cost(z: np.ndarray) -> float:
            e = Rw @ z[:k] + rw
            return 0.5 * float(e @ e)

        xs = np.dot(lay.X, lay.tau1)
        return {"vdot": res.x[: self.nv].copy(), "tau": res.x[k:].copy(),
                "cost": cost(res.x), "cost_of_solve": cost(xs)}


def _foot_geometry(robot: Robot, side: str) -> tuple[float, float, float]:
    """(x_heel, x_toe, mean z of heel and toe) in the sole frame of ``side`` [m]."""
    m, d = robot.model, robot.model.createData()
    pin.framesForwardKinematics(m, d, pin.neutral(m))
    sole_inv = d.oMf[robot.frame_id(f"{side}_sole")].inverse()
    pts = [(sole_inv * d.oMf[robot.frame_id(f"{side}_{k}")]).translation for k in ("heel", "toe")]
    xh, xt = float(pts[0][0]), float(pts[1][0])
    if not xh < xt:
        raise ParameterError(f"{robot.name}: {side} heel x = {xh:.4f} m must lie behind the toe "
                             f"x = {xt:.4f} m in the sole frame")
    return xh, xt, 0.5 * float(pts[0][2] + pts[1][2])
