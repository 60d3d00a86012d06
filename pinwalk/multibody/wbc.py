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
no equality and ≤ 14 inequality rows (8 contact rows, 6 two-sided joint-limit rows), the torque
limits being ProxSuite *box* constraints. It is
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

Joint limits (``WbcParams.joint_limits``): one two-sided row per actuated joint bounds its
acceleration, ``lb_j ≤ v̇_j ≤ ub_j`` — v̇ is affine in τ, so each is a row over τ — with the
bounds of :func:`joint_acceleration_bounds` (Del Prete, RA-L 2018): the next tick's velocity
within ±(v_max − ``v_margin_radps``), its position within the URDF limits moved in by
``q_margin_rad``, and the state after it still able to stop before the limit braking at A
(``a_brake_*_radps2``, per joint and per leg role: a supporting leg moves the body, a swinging
one only itself). The controller thus never asks for a motion the limits would stop; the
simulator integrates the QP's v̇ with the same semi-implicit Euler step the bounds are written for.

Cost (weighted least squares of residuals that are affine in (v̇, λ), hence in τ):

* centroidal momentum rate ``A_G v̇ + Ȧ_G v − ḣ_ref`` (rows x, z, pitch), linear weighted above
  angular, normalised by M²;
* swing-foot planar acceleration ``J v̇ + J̇ v − a_ref`` (a PD around the swing trajectory), its
  vertical row weighted more (``swing_z_factor``, ``swing_z_priority``: landing on time
  matters most), and a landing foot's horizontal row too (``swing_x_priority``: it meets the
  ground at rest along it) — see :class:`WbcParams`;
* torso pitch (the base's pitch acceleration) and a weak joint-posture PD;
* regularisation of v̇ and of λ/(M g) (both 1e-6);
* **load split** (``w_tau``): ``Σ_j (τ_j / τ_max,j)²``, the actuators' effort relative to
  their limits. With two feet down, torques that differ by an internal force between the feet
  (up to 130 N·m apart) give the same v̇, so no task sees them; before, only the 1e-6
  regularisation picked one. The criterion picks the least relative effort — the split that
  keeps every actuator farthest from its torque limit, hence the largest margin for the
  joint-limit braking and the next tick. A "least-norm" *force* criterion strong enough to
  decide alone (λ regularisation 1e-3) makes the trailing foot carry its full ramp during the
  weight transfer, which cost Talos its gait (q error 5.6 cm instead of 0.4 cm); the torque
  criterion keeps it (``tests/test_talos.py``). Measured over a recorded walk (S2, 2 steps)
  against w_tau = 0: in double support Σ (τ/τ_max)² halves (mean 0.18 → 0.09) with v̇
  unchanged (5e-3 rad/s²); single-support torques move by ≤ 0.04 N·m. It makes H positive
  definite in the internal directions (eigenvalue w_tau/τ_max² ≈ 1.3e-5), so ProxSuite's
  solution and the exact minimiser agree on the split to 0.07 N·m.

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
at most ``eps_abs``). Otherwise the **active-set step** (``active_set_solve`` in the kernel,
:func:`_active_set_numpy`): the rows active at the last constrained tick of the same foot
modes (the step's own answer, or ProxSuite's nonzero multipliers) are taken as equalities, the
KKT system ``H τ + D_Wᵀ μ = −g``, ``D_W (τ, 1) = 0`` is solved exactly (Cholesky of H and of
the Schur complement ``D_W H⁻¹ D_Wᵀ``), and the row of the most negative multiplier leaves
the set, else the most violated row joins it, at most 2n times; the answer is taken only when
every KKT condition verifies — every row ``D (τ, 1) ≤ eps_abs``, every multiplier ≥ 0, the
stationarity residual within ProxSuite's own stopping test ``eps_abs + eps_rel · max(‖H τ‖,
‖g‖, ‖D_Wᵀ μ‖)`` — and is then the optimum (KKT is sufficient for a convex QP), exact where
ProxSuite's is within its tolerance (``tests/test_wbc_active_set.py`` compares the two, and
the full problem, over every constrained tick of a recorded walk). Measured: every
constrained tick of a 4-step S2 walk verifies, and all but 29 of the ~2750 of the main job
(``pinwalk walk --plant robot --stabilizer optimal --push 1``); the step costs about as much
as the unconstrained check in the kernel (~3 µs with the outputs, against ProxSuite's
~50–100 µs). Path ``active_set``. Otherwise ProxSuite — the solver of
record — solves the QP on a QP object built for the tick (``_new_qp``: nothing of earlier
solves survives inside ProxSuite, so a copy of the controller solves on bit for bit),
warm-started from the previous ProxSuite solution's x, to ``eps_abs`` plus ``eps_rel``
relative (the cost's gradient reaches ~1e5 in single support, where an absolute 1e-6 on the
dual residual is below what double precision resolves: those solves used to end at the
iteration cap). Fallbacks, each flagged ``fallback=True`` except the first:

1. the warm-started solve failed: a new ProxSuite QP on this tick's problem is solved cold
   from zero (ProxSuite's vectorised builds compute a failed solve's state differently from
   run to run, see ``pinwalk._use_generic_proxsuite``: it is never reused);
2. the tick is infeasible: the rows are relaxed by the least amount that makes it feasible
   with the torque limits held (:meth:`WholeBodyController._least_violation`) — the
   joint-limit rows alone (``solved_relaxed_joint_limits``), else every row
   (``solved_relaxed_contact_limits``) — and solved again (if that solve fails, the
   relaxation's own feasible point is used, status ``..._feasible_point``);
3. if the relaxation fails, once more without the torque limits (the torques are then
   clipped, status ``solved_without_torque_limits``); if that fails too, or the inputs are not
   finite, the previous tick's torques are held.

The run never crashes on a QP. Every tick reports the status, iterations, the path taken and
its timings.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from proxsuite import proxqp

from pinwalk.errors import ParameterError, check_choice, check_range
from pinwalk.multibody.model import ACTUATED_JOINTS, SIDES, Robot, share_robot

try:  # the compiled assembly (setup.py builds it; optional: NumPy does the same otherwise)
    from pinwalk.multibody import _wbc_kernel
except ImportError:  # pragma: no cover - depends on the build
    _wbc_kernel = None

__all__ = ["WbcParams", "FootTask", "WbcTask", "WbcOutput", "WholeBodyController",
           "joint_acceleration_bounds", "PROXSUITE_BUILD"]

#: the ProxSuite extension in use ("proxsuite_pywrap": the generic build pinwalk selects for
#: bit-reproducible solves, see ``pinwalk._use_generic_proxsuite``; "..._avx2" / "..._avx512"
#: if proxsuite was imported before pinwalk)
PROXSUITE_BUILD = proxqp.__name__.split(".")[-2]

_LWA = pin.LOCAL_WORLD_ALIGNED
_LOCAL = pin.LOCAL
INF = 1e20
FOOT_MODES = ("stance", "unload", "swing")
_FOOT_ROWS = {"stance": 3, "unload": 2, "swing": 0}  # contact rows (= force variables) per mode
ASSEMBLIES = ("auto", "compiled", "numpy")
N_IN_PER_FOOT = 4  # inequality rows per foot (friction ×2, heel and toe normal force)
N_IN_FEET = N_IN_PER_FOOT * len(SIDES)  # the joint-limit rows follow the feet's


def joint_acceleration_bounds(q: np.ndarray, v: np.ndarray, q_lo: np.ndarray, q_hi: np.ndarray,
                              v_max: np.ndarray, a_brake: np.ndarray, dt: float
                              ) -> tuple[np.ndarray, np.ndarray]:
    """Bounds ``lb ≤ v̇ ≤ ub`` on joint accelerations that keep position and velocity limits
    viable in discrete time (Del Prete, "Joint position and velocity bounds in discrete-time
    acceleration/torque control of robot manipulators", IEEE RA-L 3(1), 2018; TSID's
    ``TaskJointPosVelAccBounds``), for the simulator's semi-implicit Euler step
    ``v⁺ = v + dt v̇``, ``q⁺ = q + dt v⁺`` (Del Prete integrates ``q⁺ = q + dt v + dt²/2 v̇``).

    Per joint, with the distances ``d_hi = q_hi − q`` and ``d_lo = q − q_lo`` to the limits:

    * velocity: ``|v⁺| ≤ v_max``, i.e. ``(−v_max − v)/dt ≤ v̇ ≤ (v_max − v)/dt``;
    * position and viability: after the step the joint must still be able to stop before
      the limit braking at ``A = a_brake``, ``v⁺² ≤ 2 A (q_hi − q⁺)``. With ``q⁺ = q + dt v⁺``
      this is a quadratic in ``v⁺``, ``v⁺² + 2 A dt v⁺ − 2 A d_hi ≤ 0``, so
      ``v⁺ ≤ u_hi = −A dt + √((A dt)² + 2 A d_hi)``. It contains the one-step position bound
      ``q⁺ ≤ q_hi`` (``dt u_hi = d_hi − u_hi²/(2A) ≤ d_hi``), and it is invariant: a state
      with ``v² ≤ 2 A d_hi`` admits ``v⁺ = v − A dt`` (``(v − A dt)² + 2 A dt (v − A dt) =
      v² − (A dt)² ≤ 2 A d_hi``) and leaves ``v⁺² ≤ 2 A (q_hi − q⁺)``. Past the limit
      (``d_hi < 0``) the one-step position bound ``v⁺ ≤ d_hi/dt`` (back to the limit in one
      step). The same for the lower limit, mirrored.
    * Braking is never asked beyond ``A``: ``ub ≥ −A`` and ``lb ≤ A`` (a state the viability
      bound cannot keep — after a touchdown impulse, or a switch to a smaller A — is steered
      back at the assumed deceleration instead of making the QP infeasible); and if the two
      sides cross (a joint both too fast and past a limit) both take their midpoint.

    Args:
        q, v: joint positions [rad] and velocities [rad/s].
        q_lo, q_hi: position limits the controller keeps [rad]; v_max: velocity limits
            [rad/s]; a_brake: the deceleration A [rad/s²] (all per joint).
        dt: control period = simulator step [s].

    Returns:
        (lb, ub) [rad/s²], per joint.
    """
    adt = a_brake * dt
    d_hi, d_lo = q_hi - q, q - q_lo
    u_hi = np.where(d_hi >= 0.0, np.sqrt(adt * adt + 2.0 * a_brake * np.maximum(d_hi, 0.0)) - adt,
                    d_hi / dt)
    u_lo = np.where(d_lo >= 0.0, adt - np.sqrt(adt * adt + 2.0 * a_brake * np.maximum(d_lo, 0.0)),
                    -d_lo / dt)
    ub = np.maximum(np.minimum(v_max, u_hi) - v, -adt) / dt  # (v⁺ ≤ ·) as a bound on v̇
    lb = np.minimum(np.maximum(-v_max, u_lo) - v, adt) / dt
    mid = 0.5 * (lb + ub)
    cross = lb > ub
    return np.where(cross, mid, lb), np.where(cross, mid, ub)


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
        swing_z_factor: weight factor of the swing foot's vertical row in flight (its row
            weighs ``w_swing · swing_z_factor``).
        swing_z_priority: the vertical row of a *landing* swing foot (``FootTask.landing``:
            the plant sets it from the planned landing time on) weighs
            ``max(w_swing · swing_z_factor, swing_z_priority · w_lin (m_leg/M)²)`` (m_leg: the
            mass of one leg, M the robot's). Accelerating the swing leg vertically at a
            changes the momentum rate by about m_leg·a, so below ``w_lin (m_leg/M)²`` (25.9
            on the seven-link robot, 12.1 of 75 kg; talos_legs 74.8, Talos 21.7) a vertical
            swing error is cheaper than the momentum error it removes, and the QP uses the
            swing leg as a reaction mass whenever the stance leg cannot give the momentum
            rate. It did at the end of long steps, where the stance knee's and hip's braking
            bounds bind: with the weight 30 (1.16 times that) the swing sole hovered 1–10 mm
            above the ground past its landing time (up to 126 ms), drifted forward with the
            body and landed late and long; every other S2/S4/capture-point step landed
            6–11 ms late (the period-2 alternation of the unpushed walks). The priority 8
            makes a landing foot's vertical error cost eight times the momentum rate it could
            buy (207 on the seven-link robot). Set by walking a battery of eight seven-link
            walks (S1, S3 from standing; S2, S4 from the cycle +0.1 m/s; S2, S4 pushed 0.2,
            S2 0.3; the optimal controller pushed 1.2) over the priorities 2, 4, 8 and
            landing from T_i − 0, 0.01, 0.02, 0.05 s and over the whole swing: from T_i on,
            priority 8 is the one that walks the first four; earlier or over the whole swing
            S1 fell from standing (the torso pitched to 0.43 rad in step 3: the swing leg no
            longer shared the angular momentum), priorities 2 and 4 let a perturbed S2 fall.
            The walks are sensitive: neighbouring settings change which pushed walks recover.
        swing_x_priority: the horizontal row of a landing swing foot weighs
            ``max(w_swing, swing_x_priority · w_lin (m_leg/M)²)`` (414 on the seven-link
            robot), ``w_swing`` in flight. The swing reference comes to rest horizontally at
            T_i and holds x after it, but with the weight ``w_swing`` (60 times below the
            ``w_lin (m_leg/M)²`` at which moving the leg costs the QP nothing) the QP used the
            landing leg as a horizontal reaction mass whenever the stance hip's braking bound
            and the CoP at the heel bound the stance leg, at the end of the long steps: the
            sole met the ground at 0.8–2.0 m/s forward (S2 unpushed with the rotor armature,
            20 steps from standing; 0.5–0.9 m/s without it). With the rotor armature the
            landing foot's effective mass grows (at the toe 1.8 → 2.7 kg along the ground,
            0.75 → 8.3 kg normal to it, the ankle's 0.1 kg·m² at the sole's lever) and the
            touchdown impulse the QP does not predict with it (2–4.6 N·s along x); the
            alternating long and short steps that followed grew to L 0.26 … 0.80 m.
            With the priority the same walk lands at 0.1–0.3 m/s and walks L 0.42 … 0.55 m.
            Measured over the seven stabilizers' unpushed walks from standing (with and
            without the armature) at 4, 8, 16, 32: all fourteen walk at 4, 16 and 32, at 8
            S3 fell once (armature); 16 for the smallest step-length alternation of S2/S4.
            0: the horizontal row keeps ``w_swing`` (the controller of before).
        eps_abs: ProxSuite absolute tolerance, and the tolerance to which the unconstrained
            minimiser must satisfy the inequalities to be accepted. max_iter: ProxSuite cap.
        exact_unconstrained: accept the unconstrained minimiser when it is feasible (the exact
            optimum); False: ProxSuite every tick.
        exact_active_set: when the unconstrained minimiser is infeasible, solve the
            equality-constrained KKT system of the rows active at the last constrained tick
            of the same foot modes (a few active-set changes) and accept it when every KKT
            condition verifies to ``eps_abs`` / ``eps_rel`` (module docstring, "Solving");
            ProxSuite otherwise. False: ProxSuite on every constrained tick.
        assembly: "compiled" (the C kernel :mod:`pinwalk.multibody._wbc_kernel`), "numpy" (the same
            steps with NumPy/LAPACK), or "auto" (compiled if it is built).
        w_tau: weight of the load-split criterion ``Σ_j (τ_j / τ_max,j)²`` (dimensionless;
            see the module docstring, "load split"): with two feet down it picks, among the
            torques that differ only by an internal force between the feet, the one of least
            torque relative to the limits. At 1 the internal directions of H get the
            eigenvalue 1/τ_max² ≈ 1.3e-5, which ProxSuite's 1e-6 tolerance resolves to
            0.07 N·m (at 1e-3: 74 N·m, measured over a recorded walk); single-support optima
            move by ≤ 0.04 N·m (ḣ by ≤ 0.03 N) against w_tau = 0.
        eps_rel: ProxSuite's relative tolerance (see the module docstring, "Solving").
        joint_limits: bound v̇ of every actuated joint so that its position and velocity limits
            stay viable in discrete time (:func:`joint_acceleration_bounds`; 2 × 6 inequality
            rows). False: no joint-limit rows (the controller of before; for comparisons).
        q_margin_rad: the controller keeps the joints this far inside the URDF position limits
            [rad] (room for what the controller does not command: touchdown impulses, the
            contact solver's corrections).
        v_margin_radps: the controller keeps the joint speeds this far below the URDF
            velocity limits [rad/s]. The simulators' actuator model gives a joint *at or above*
            its rated speed no torque along its motion; a joint the QP held exactly at v_max
            ended each step a round-off above it (the contact step's v differs from the QP's
            prediction by ~1e-6 rad/s), lost its drive torque for a step, fell 0.05 rad/s
            short, was driven back at the next — the swing hip's torque alternated between
            −24 and −77 N·m at tick rate over whole mid-swings of the main job (785 ticks of
            alternating > 10 N·m torque steps in its 8713; 0.01 rad/s is 1e4 times that
            prediction error and 0.1 % of the limit).
        a_brake_support_radps2, a_brake_swing_radps2: the deceleration [rad/s²] (hip, knee,
            ankle) the viability bound assumes a joint can always produce, for the joints of
            a leg whose foot is on the ground (stance or unloading) and of a swinging leg.
            Chosen below what the robot's torque limits give, measured as the least
            acceleration a linear programme over the QP's torque box and contact rows allows
            each joint alone over a recorded walk (S2, 4 steps, seven-link robot):
            *swing leg* — hip 1250, knee 1650 rad/s² (the ankle ~4e4); a hip moving the
            straight leg alone, I ≈ 2.9 kg·m² against (280 − 46) N·m, gets 80 rad/s², the
            rest comes from the torso moving with it; 200 rad/s² for all three;
            *support leg* — a joint moves the body: the stance knee's flexion (the braking of
            a straightening knee) as little as 48 rad/s², the hip 134, the ankle 100 (the
            knee alone against 63 kg within 0.45 m, I ≈ 16 kg·m², with a 118 N·m gravity
            moment: 10 rad/s²). Set by walking (``pinwalk walk --plant robot``, 20 steps
            from standing): knee 40 — at 20 the stance knee brakes so early that the optimal
            controller falls in step 10, at 60 the braking comes late and hard, conflicts
            with the contact rows (infeasible ticks relaxed) and it falls in step 8; hip and
            ankle 20 — at 50 S4 and the optimal controller still walk but settle on no cycle
            within 20 / 10 steps, at 100 (knee 20) S4 fell in step 9. The hip 25 with the
            landing foot's horizontal priority (``swing_x_priority``): at the end of the long
            steps the stance hip's viability bound binds (it moves at ~5 rad/s, 0.75 rad from
            its limit: at 20 rad/s² it brakes from v² = 2 A d on) with the CoP at the heel, the
            landing foot then hovers and lands late and long; measured with the priority over
            the seven stabilizers from standing and S2, S4 from the cycle +0.1 m/s, with and
            without the rotor armature, at 20, 25, 30, 35, 40: every walk walks at 20 and 25,
            at 30 S3 (armature) fell in step 8, at 35 and 40 S2 and S4 from the cycle fell in
            step 4; S2's alternation of step lengths from standing (mean |L_i+1 − L_i| over
            steps 5–20) is 0.087 m at 20 and 0.009 m at 25 without the armature (0.084 and
            0.081 m with it; 0.047 m and 0.249 m before the priority, at 20).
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
    swing_z_priority: float = 8.0
    swing_x_priority: float = 16.0
    eps_abs: float = 1e-6
    max_iter: int = 200
    exact_unconstrained: bool = True
    exact_active_set: bool = True
    assembly: str = "auto"
    eps_rel: float = 1e-9
    w_tau: float = 1.0
    joint_limits: bool = True
    q_margin_rad: float = 0.05
    v_margin_radps: float = 0.01
    a_brake_support_radps2: tuple[float, float, float] = (25.0, 40.0, 20.0)
    a_brake_swing_radps2: tuple[float, float, float] = (200.0, 200.0, 200.0)

    def __post_init__(self) -> None:
        check_choice("assembly", self.assembly, ASSEMBLIES)
        check_range("mu", self.mu, 0.0, 10.0, lo_open=True)
        check_range("f_min_N", self.f_min_N, 0.0, 1e4, unit="N")
        check_range("f_max_N", self.f_max_N, self.f_min_N, 1e6, lo_open=True, unit="N")
        for n in ("w_lin", "w_ang", "w_swing", "w_torso", "w_posture", "w_force",
                  "kp_swing", "kd_swing", "kp_torso", "kd_torso", "kp_posture", "kd_posture",
                  "kd_contact", "swing_z_factor", "swing_z_priority", "swing_x_priority"):
            check_range(n, getattr(self, n), 0.0, 1e8)
        # w_acc > 0 makes H positive definite (τ ↦ v̇ is injective)
        check_range("w_acc", self.w_acc, 0.0, 1e8, lo_open=True)
        check_range("eps_abs", self.eps_abs, 0.0, 1.0, lo_open=True)
        check_range("max_iter", self.max_iter, 1, 1e6)
        check_range("w_tau", self.w_tau, 0.0, 1e8)
        check_range("q_margin_rad", self.q_margin_rad, 0.0, 0.5, unit="rad")
        check_range("v_margin_radps", self.v_margin_radps, 0.0, 1.0, unit="rad/s")
        for n in ("a_brake_support_radps2", "a_brake_swing_radps2"):
            a = getattr(self, n)
            if not isinstance(a, tuple) or len(a) != 3:
                raise ParameterError(f"{n} = {a!r}: needs a tuple of 3 decelerations (hip, "
                                     "knee, ankle) in (0, 1e6] rad/s^2")
            for joint, x in zip(("hip", "knee", "ankle"), a, strict=True):
                check_range(f"{n} ({joint})", x, 0.0, 1e6, lo_open=True, unit="rad/s^2")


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
        landing: a swing foot due on the ground: its vertical and horizontal rows take the
            landing weights (:class:`WbcParams` ``swing_z_priority``, ``swing_x_priority``).
    """

    mode: str = "stance"
    f_max_scale: float = 1.0
    landing: bool = False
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
    unconstrained minimiser was feasible, hence optimal), "active_set" (the active-set step's
    KKT point verified, hence optimal) or "proxsuite".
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
      and gains; ``scal``: (K_d contact, kp swing, kd swing, eps_abs, dt, eps_rel, the
      active-set step's most changes of its working set — −1: no active-set step);
    * ``act``, ``mu``: per row of ``D`` the active set of this layout's last constrained tick
      (1/0: the active-set step's prediction) and its multipliers;
    * ``jl``: per actuated joint the limits the joint-limit rows keep — rows q_lo, q_hi,
      v_max and the braking deceleration A of this layout's foot modes
      (:func:`joint_acceleration_bounds`; rows ``N_IN_FEET + j`` of ``Sel``, bounds per tick);
      ``tauw``: the load-split weights ``w_tau / τ_max²`` added to the diagonal of Q;
    * outputs of the unconstrained path: ``tau1`` = (τ, 1), ``xs`` = (v̇, λ), ``hdot``, ``fl``.
    """

    _META = ("nv", "na", "k", "nr", "o_swing", "n_swing", "n_pd", "n2", "nD", "nj")
    _ARRAYS = ("K", "B", "X", "R", "r", "sw", "Y", "Q", "SelD", "bnd", "D", "F", "xs", "hdot",
               "fl", "tau1", "pdref", "pdkp", "pdkd", "inp", "scal", "LU", "H", "g", "C", "lo",
               "up", "jl", "tauw", "act", "mu")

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
                  "inp": (6 + 15 * n_sw,), "scal": (7,), "LU": (k, k), "H": (na, na),
                  "g": (na,), "C": (n_in, na), "lo": (n_in,), "up": (n_in,), "jl": (4, na),
                  "tauw": (na,), "act": (nD,), "mu": (nD,)}
        sizes = [math.prod(shapes[a]) for a in self._ARRAYS]
        offsets = np.cumsum([0] + sizes)
        self.ws = np.zeros(int(offsets[-1]))
        self._shapes, self._offsets = shapes, offsets
        self._out_len = k + 3 + 8 + na
        self._bind_views()
        nj = ctrl.n_joint_rows
        dims = dict(nv=nv, na=na, k=k, nr=nr, o_swing=o, n_swing=n_sw, n_pd=n_pd, n2=n2, nD=nD,
                    nj=nj)
        meta = [dims[d] for d in self._META] + list(offsets[:-1]) + list(ctrl.pd_q) \
            + list(ctrl.pd_v)
        self.B[ctrl.actuated_v, np.arange(na)] = 1.0
        self.tau1[na] = 1.0
        self.pdref[:] = ctrl.pd_ref
        self.pdkp[:] = np.r_[p.kp_torso, np.full(na, p.kp_posture)]
        self.pdkd[:] = np.r_[p.kd_torso, np.full(na, p.kd_posture)]
        # (with exact_unconstrained off no minimiser passes: every tick goes to ProxSuite)
        self.scal[:] = (p.kd_contact, p.kp_swing, p.kd_swing,
                        p.eps_abs if p.exact_unconstrained else -INF, ctrl.dt_s, p.eps_rel,
                        2 * na if p.exact_unconstrained and p.exact_active_set else -1)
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
        # joint-limit rows: v̇ of each actuated joint (bounds per tick, from q and v); the
        # braking deceleration of a joint depends on its leg's foot mode
        for j in range(nj):
            Sel[N_IN_FEET + j, ctrl.actuated_v[j]] = 1.0
        if nj:
            self.jl[0:3] = (ctrl.q_lo, ctrl.q_hi, ctrl.v_max)
            kinds = ("hip", "knee", "ankle")
            self.jl[3] = [(p.a_brake_swing_radps2 if modes[SIDES.index(side)] == "swing"
                           else p.a_brake_support_radps2)[kinds.index(kind)]
                          for side, kind in ctrl.joint_kind]
        self.sw[:] = np.sqrt(w)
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

    def _bind_views(self) -> None:
        """Every array as its view of ``ws``, ``sw_col`` and ``out`` (the outputs xs, hdot,
        fl, τ are contiguous in ws: one copy per tick hands them out)."""
        shapes, offsets = self._shapes, self._offsets
        for a, off in zip(self._ARRAYS, offsets, strict=False):
            setattr(self, a, self.ws[off: off + math.prod(shapes[a])].reshape(shapes[a]))
        self.sw_col = self.sw[:, None]
        o_xs = int(offsets[self._ARRAYS.index("xs")])
        self.out = self.ws[o_xs: o_xs + self._out_len]

    def __deepcopy__(self, memo: dict) -> _Layout:
        """A copy with its own workspace and the views re-made on it (a deep copy of a view
        is a detached array the kernel would not write)."""
        new = _Layout.__new__(_Layout)
        memo[id(self)] = new
        skip = (*self._ARRAYS, "sw_col", "out")
        new.__dict__.update({k: copy.deepcopy(v, memo) for k, v in self.__dict__.items()
                             if k not in skip})
        new._bind_views()
        return new


class WholeBodyController:
    """Centroidal-momentum QP over the joint torques of a planar :class:`~pinwalk.multibody.model.Robot`
    (see the module docstring).

    Args:
        robot: the robot; the controller keeps its own Pinocchio ``Data``.
        params: :class:`WbcParams`.
        dt_s: the control period [s], which is the simulator step: the joint-limit rows
            bound the next tick's velocity and position (:func:`joint_acceleration_bounds`).
    """

    def __init__(self, robot: Robot, params: WbcParams | None = None, *,
                 dt_s: float = 1e-3) -> None:
        self.robot = robot
        self.params = p = params or WbcParams()
        self.dt_s = check_range("dt_s", dt_s, 0.0, 0.1, lo_open=True, unit="s")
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
        # joint-limit rows: the controller's position limits (URDF limits moved inside by the
        # margin; a range narrower than twice the margin keeps its midpoint), velocity limits
        self.n_joint_rows = na if p.joint_limits else 0
        self.n_in = N_IN_FEET + self.n_joint_rows
        mid = 0.5 * (robot.q_min + robot.q_max)
        self.q_lo = np.minimum(robot.q_min + p.q_margin_rad, mid)
        self.q_hi = np.maximum(robot.q_max - p.q_margin_rad, mid)
        self.v_max = np.maximum(robot.v_max - p.v_margin_radps, 0.0)
        self.joint_kind = [tuple(n.split("_")) for n in ACTUATED_JOINTS]  # (side, kind)
        self._joint_rows = np.arange(N_IN_FEET, self.n_in)
        self._all_rows = np.arange(self.n_in)
        self.M_total = robot.mass
        # the swing foot's vertical weight (WbcParams.swing_z_factor, swing_z_priority): the
        # heavier leg's subtree mass
        d_sub = m.createData()
        pin.computeSubtreeMasses(m, d_sub)
        m_leg = max(float(d_sub.mass[m.getJointId(robot.joint_names[f"{s}_hip"])])
                    for s in SIDES)
        # √ of the vertical row's weight in flight and landing (set per tick, FootTask.landing)
        self._sw_z = math.sqrt(p.w_swing * p.swing_z_factor)
        self.w_swing_z_landing = max(p.w_swing * p.swing_z_factor,
                                     p.swing_z_priority * p.w_lin * (m_leg / robot.mass) ** 2)
        self._sw_z_landing = math.sqrt(self.w_swing_z_landing)
        # √ of the horizontal row's weight in flight and landing (WbcParams.swing_x_priority)
        self._sw_x = math.sqrt(p.w_swing)
        self.w_swing_x_landing = max(p.w_swing,
                                     p.swing_x_priority * p.w_lin * (m_leg / robot.mass) ** 2)
        self._sw_x_landing = math.sqrt(self.w_swing_x_landing)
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
        self.qp: proxqp.dense.QP | None = None  # the last tick's ProxSuite QP (its duals)
        self._x_warm: np.ndarray | None = None   # the last ProxSuite solution (its warm start)
        self.reinits = 0  # fallback-1 re-initialisations of the QP (diagnostics)
        self._last_tau = np.zeros(na)
        self.last_pinocchio_us = 0.0
        self.last_path = "none"
        self.ticks = 0
        self.unconstrained_ticks = 0
        self.active_set_ticks = 0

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
        for lay in self._layouts.values():
            self.write_torque_rows(lay)

    def write_torque_rows(self, lay: _Layout) -> None:
        """The torque-limit rows ``±τ − τ_max ≤ 0`` of a layout's ``D`` and the load-split
        weights ``w_tau / τ_max²`` (a zero limit counts as 1 N·m)."""
        lay.D[2 * self.n_in:, self.na] = -np.r_[self._tau_max, self._tau_max]
        lay.tauw[:] = self.params.w_tau / np.maximum(self._tau_max, 1.0) ** 2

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
        from scipy.linalg import lapack  # lazy: scipy only for the NumPy path (import: ~0.2 s)

        nv, na = self.nv, self.na
        K, B, Rr, r, inp = lay.K, lay.B, lay.R, lay.r, lay.inp
        kdc, kp, kd, eps, dt, eps_rel, changes = lay.scal.tolist()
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
        lay.Q.ravel()[: na * (na + 2): na + 2] += lay.tauw  # load split, Σ w_tau (τ/τ_max)²
        # 5. inequality rows D (τ, 1) ≤ 0 (the torque rows are constant); the joint-limit
        # rows' bounds from this tick's q, v
        D, n_in = lay.D, self.n_in
        n2 = 2 * n_in
        nj = self.n_joint_rows
        if nj:
            jl = lay.jl
            lb, ub = joint_acceleration_bounds(q[self.pd_q[1:]], v[self.pd_v[1:]], jl[0], jl[1],
                                               jl[2], jl[3], dt)
            lay.bnd[N_IN_FEET: N_IN_FEET + nj] = ub
            np.negative(lb, out=lay.bnd[n_in + N_IN_FEET: n_in + N_IN_FEET + nj])
        np.dot(lay.SelD, X, out=D[:n2])
        D[:n2, na] -= lay.bnd
        # 6. the unconstrained minimiser and its feasibility; else the QP for ProxSuite
        Q = lay.Q
        if not math.isfinite(float(Q.sum()) + float(D[:n2].sum())):
            return -2
        c, x, info = lapack.dposv(Q[:na, :na], Q[:na, na])
        tau1 = lay.tau1
        if info == 0:
            np.negative(x, out=tau1[:na])
        code = 1
        feasible = info == 0 and float(np.dot(D, tau1).max()) <= eps
        if not feasible and info == 0 and changes >= 0:  # 6b. the active-set step
            tau = _active_set_numpy(Q, np.triu(c).T, tau1[:na].copy(), D, lay.act, lay.mu, eps,
                                    eps_rel, int(changes))
            if tau is not None:
                tau1[:na] = tau
                feasible, code = True, 2
        if not feasible:
            lay.H[:] = Q[:na, :na]
            lay.g[:] = Q[:na, na]
            lay.C[:] = D[:n_in, :na]
            np.negative(D[:n_in, na], out=lay.up)  # C τ ≤ uc − c₀
            lay.lo[:] = D[n_in: n2, na]  # C τ ≥ lc − c₀
            return 0
        # 7. outputs, τ clipped to its limits (violated by at most eps)
        tau = np.clip(tau1[:na], self._neg_tau_max, self._tau_max)
        self._outputs(lay, tau)
        return code

    def _outputs(self, lay: _Layout, tau: np.ndarray) -> None:
        """xs = X (τ, 1), ḣ = A_G v̇ + Ȧ_G v and the contact-frame forces, for a solution τ."""
        lay.tau1[: self.na] = tau
        np.dot(lay.X, lay.tau1, out=lay.xs)
        np.dot(lay.R[0:3, : self.nv], lay.xs[: self.nv], out=lay.hdot)
        lay.hdot += lay.inp[3:6]
        np.dot(lay.F, lay.xs, out=lay.fl)

    # ------------------------------------------------------------------ solve
    def _new_qp(self, lay: _Layout, warm: bool) -> proxqp.dense.QP:
        """A ProxSuite dense QP of this controller's size and settings, initialised on the
        tick's problem ``lay`` (its own preconditioner, the torque limits as its box), to be
        solved warm from :attr:`_x_warm` or cold from zero (``NO_INITIAL_GUESS``).

        Every ProxSuite tick builds its QP afresh: the solver's state is then a function of
        the tick's problem and of ``_x_warm`` alone (a NumPy array), so a copy of the
        controller solves on bit for bit (:meth:`__deepcopy__`), and a walk does not depend on
        what earlier solves left inside ProxSuite. Only x is warm-started: passing the
        inequality duals back to ProxSuite 0.8 corrupted its heap (notes §11). ProxSuite
        solves a few ticks of a walk (the active-set step takes the others), so the
        preconditioner's set-up on each is cheap. The cold start is ``NO_INITIAL_GUESS``, not
        ProxSuite's default ``EQUALITY_CONSTRAINED_INITIAL_GUESS``: with the vectorised (AVX2)
        build, that start's solve of one stored hard QP took 1144 or 1235 iterations in fresh
        objects of one process (heap alignment), the zero start always the same; with the
        generic build pinwalk loads both are reproducible (``tests/test_wbc.py``). Measured on
        444 fallback-1 QPs of four pushed walks: the same 23 solved with either start, median
        iterations 1960 (zero start) vs 2062."""
        qp = proxqp.dense.QP(self.na, 0, self.n_in, True)
        s = qp.settings
        s.eps_abs = self.params.eps_abs
        s.eps_rel = self.params.eps_rel
        s.max_iter = int(self.params.max_iter)
        s.verbose = False
        s.initial_guess = (proxqp.InitialGuess.WARM_START if warm
                           else proxqp.InitialGuess.NO_INITIAL_GUESS)
        qp.init(lay.H, lay.g, None, None, lay.C, lay.lo, lay.up, self._neg_tau_max,
                self._tau_max)
        return qp

    def __deepcopy__(self, memo: dict) -> WholeBodyController:
        """A copy that solves on exactly as this controller would (bit for bit; the walking
        loop's snapshots): every attribute deep-copied but the last tick's ProxSuite QP, which
        does not copy (nor pickle with its box constraints and workspace) and which no later
        tick reads — each ProxSuite tick builds its own from the tick's problem and the warm
        start ``_x_warm`` (:meth:`_new_qp`)."""
        new = WholeBodyController.__new__(WholeBodyController)
        memo[id(self)] = new
        share_robot(self.robot, memo)
        new.__dict__.update({k: copy.deepcopy(v, memo) for k, v in self.__dict__.items()
                             if k != "qp"})
        new.qp = None
        return new

    def _run_qp(self, qp: proxqp.dense.QP, x0: np.ndarray | None = None) -> tuple[str, int]:
        if x0 is None:
            qp.solve()
        else:
            qp.solve(x0, None, None)
        info = qp.results.info
        return _STATUS.get(info.status) or str(info.status), int(info.iter)

    def _proxsuite_solve(self, lay: _Layout) -> tuple[np.ndarray | None, str, int, str]:
        """ProxSuite on the reduced QP, warm-started from the previous ProxSuite solution,
        with the fallbacks of the module docstring. Returns ``(τ or None, status, iterations,
        relaxed)``; ``relaxed``: "" (every constraint held), "joint_limits" or
        "torque_limits" (the rows dropped to find a solution)."""
        na = self.na
        lo, up = lay.lo, lay.up
        warm = self._x_warm
        qp = self.qp = self._new_qp(lay, warm is not None)
        status, iters = self._run_qp(qp, warm)
        relaxed = ""
        if status != "solved" and warm is not None:
            # fallback 1: a cold start — a new QP on this tick's problem, solved from zero
            # (the previous solution, far from this tick's, can make the solve fail)
            self.reinits += 1
            qp = self.qp = self._new_qp(lay, False)
            status, it = self._run_qp(qp)
            iters += it
        if status != "solved":
            # fallback 2: the tick is infeasible — relax the inequality rows by the least
            # amount that makes it feasible with the torque limits held (an auxiliary QP):
            # first the joint-limit rows alone, then every row
            tiers = [("joint_limits", self._joint_rows)] if self.n_joint_rows else []
            tiers.append(("contact_limits", self._all_rows))
            for name, rows in tiers:
                if status == "solved":
                    break
                least = self._least_violation(lay, rows)
                if least is None:
                    continue
                relax, tau_feasible = least
                relaxed = "relaxed_" + name
                qp.update(l=lo - relax, u=up + relax, update_preconditioner=False)
                status, it = self._run_qp(qp)
                iters += it
                if status != "solved":  # the relaxed problem's feasible point, not optimised
                    return tau_feasible, "solved", iters, relaxed + "_feasible_point"
            if status != "solved":  # fallback 3: without the torque limits (τ clipped)
                big = np.full(na, INF)
                qp.update(l_box=-big, u_box=big, update_preconditioner=False)
                status, it = self._run_qp(qp)
                iters += it
                relaxed = "without_torque_limits"
        if status != "solved":
            return None, status, iters, ""
        self._x_warm = qp.results.x.copy()
        return self._x_warm.copy(), status, iters, relaxed

    def _set_active(self, lay: _Layout) -> None:
        """The rows of ``D`` active at ProxSuite's solution (a nonzero multiplier: ProxSuite's
        ``z > 0`` on an upper side, ``z < 0`` on a lower one; the box duals follow the rows'),
        the active-set step's prediction for this layout's next constrained tick."""
        n_in, na = self.n_in, self.na
        z = self.qp.results.z
        act = lay.act
        act[:] = 0.0
        act[: n_in][z[:n_in] > 0.0] = 1.0
        act[n_in: 2 * n_in][z[:n_in] < 0.0] = 1.0
        if len(z) >= n_in + na:
            zb = z[n_in: n_in + na]
            act[2 * n_in: 2 * n_in + na][zb > 0.0] = 1.0
            act[2 * n_in + na:][zb < 0.0] = 1.0

    def _least_violation(self, lay: _Layout, rows: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray] | None:
        """The least relaxation of the inequality rows ``rows`` that makes the tick's QP
        feasible with the torque limits held: ``min Σ_i (s_i / σ_i)²`` over (τ, s ≥ 0) with
        ``lo_i − s_i ≤ C_i τ ≤ up_i + s_i`` for the rows in ``rows`` (the others as they are,
        τ in its box); σ_i = M g for a contact row (forces), the joint's braking deceleration
        for a joint-limit row. Returns the per-row relaxation (zeros outside ``rows``, plus
        10 eps_abs of room for the solver's tolerance), or None if it has no solution."""
        na, n_in = self.na, self.n_in
        m = len(rows)
        C, lo, up = lay.C, lay.lo, lay.up
        scale = np.full(n_in, self.M_total * self.g)
        nj = self.n_joint_rows
        scale[N_IN_FEET: N_IN_FEET + nj] = lay.jl[3, :nj]
        # rows: every row as it is, with −s (upper side) for the relaxed ones; then the relaxed
        # rows once more with +s (lower side)
        A = np.zeros((n_in + m, na + m))
        A[:n_in, :na] = C
        A[rows, na + np.arange(m)] = -1.0
        A[n_in:, :na] = C[rows]
        A[n_in + np.arange(m), na + np.arange(m)] = 1.0
        lo_a = np.r_[lo, lo[rows]]
        up_a = np.r_[up, np.full(m, INF)]
        lo_a[rows] = -INF
        H = np.zeros((na + m, na + m))
        H[na + np.arange(m), na + np.arange(m)] = 1.0 / scale[rows] ** 2
        lbox = np.r_[self._neg_tau_max, np.zeros(m)]
        ubox = np.r_[self._tau_max, np.full(m, INF)]
        res = proxqp.dense.solve(H, np.zeros(na + m), None, None, A, lo_a, up_a, l_box=lbox,
                                 u_box=ubox, eps_abs=self.params.eps_abs, eps_rel=0.0,
                                 max_iter=10000)
        if res.info.status != proxqp.PROXQP_SOLVED:
            return None
        relax = np.zeros(n_in)
        relax[rows] = np.maximum(res.x[na:], 0.0) + 10.0 * self.params.eps_abs
        return relax, np.clip(res.x[:na], self._neg_tau_max, self._tau_max)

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
        for _, side, o, _ in lay.swings:
            ft = feet[side]
            refs += (ft.pos, ft.vel, ft.acc)
            lay.sw[o + 1] = self._sw_z_landing if ft.landing else self._sw_z
            lay.sw[o] = self._sw_x_landing if ft.landing else self._sw_x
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
        relaxed = ""
        if code == 1:
            tau, status, iters, path = lay.tau1, "solved", 0, "unconstrained"
            self.unconstrained_ticks += 1
        elif code == 2:
            tau, status, iters, path = lay.tau1, "solved", 0, "active_set"
            self.active_set_ticks += 1
        elif code == -2:
            tau, status, iters, path = None, "non_finite_input", 0, "none"
        else:
            tau, status, iters, relaxed = self._proxsuite_solve(lay)
            path = "proxsuite"
            if tau is not None and not relaxed:  # the next tick's predicted active set
                self._set_active(lay)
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
            fallback = bool(relaxed)
        else:
            fallback = True
            vdot = np.full(nv, math.nan)
            f_local = np.full(8, math.nan)
            hdot = np.full(3, math.nan)
            tau = self._last_tau.copy()
        t2 = pc()
        if relaxed:
            status = f"solved_{relaxed}"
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
        H[k + np.arange(na), k + np.arange(na)] = lay.tauw  # the load-split criterion
        g = np.zeros(n)
        g[:k] = Rw.T @ rw
        C = np.zeros((n_in, n))
        C[:, :k] = lay.SelD[:n_in]
        lbox = np.r_[np.full(k, -INF), self._neg_tau_max]
        ubox = np.r_[np.full(k, INF), self._tau_max]
        res = proxqp.dense.solve(H, g, A, lay.B[:, na].copy(), C, -lay.bnd[n_in:],
                                 lay.bnd[:n_in], l_box=lbox, u_box=ubox, eps_abs=eps_abs,
                                 eps_rel=0.0, max_iter=100000)

        def cost(xs: np.ndarray, tau: np.ndarray) -> float:
            e = Rw @ xs + rw
            return 0.5 * float(e @ e) + 0.5 * float(lay.tauw @ (tau * tau))

        xs = np.dot(lay.X, lay.tau1)
        return {"vdot": res.x[: self.nv].copy(), "tau": res.x[k:].copy(),
                "cost": cost(res.x[:k], res.x[k:]),
                "cost_of_solve": cost(xs, lay.tau1[:na])}


def _active_set_numpy(Q: np.ndarray, L: np.ndarray, tu: np.ndarray, D: np.ndarray,
                      act: np.ndarray, mu: np.ndarray, eps: float, eps_rel: float,
                      max_changes: int) -> np.ndarray | None:
    """The active-set step of ``_wbc_kernel.c`` (``active_set_solve``) with NumPy, the
    reference of the compiled one: from the working set ``act`` (rows of ``D (τ, 1) ≤ 0``
    predicted active), solve the KKT system ``H τ + D_Wᵀ μ = −g``, ``D_W (τ, 1) = 0`` through
    the Schur complement ``S = D_W H⁻¹ D_Wᵀ`` (``H = L Lᵀ``, ``tu = −H⁻¹ g``); drop the row
    of the most negative multiplier, else add the most violated row, at most ``max_changes``
    times. Returns τ when every KKT condition holds — each row ≤ ``eps``, each multiplier
    ≥ 0, ``‖H τ + g + D_Wᵀ μ‖∞ ≤ eps + eps_rel max(‖H τ‖∞, ‖g‖∞, ‖D_Wᵀ μ‖∞)`` — and writes
    ``act``, ``mu``; else None (``act`` unchanged)."""
    from scipy.linalg import lapack  # lazy: scipy only for the NumPy path (import: ~0.2 s)

    n = len(tu)
    H, g = Q[:n, :n], Q[:n, n]
    Dt, d = D[:, :n], D[:, n]
    W = [int(i) for i in np.flatnonzero(act)]
    for _ in range(max_changes + 1):
        m = len(W)
        if m > n:
            return None
        if m:
            Dw = Dt[W]
            Z = lapack.dpotrs(L, Dw.T, lower=1)[0].T  # H⁻¹ D_Wᵀ, row per active row
            S = Dw @ Z.T
            Ls, info = lapack.dpotrf(S, lower=1)
            if info != 0:
                return None
            nu = lapack.dpotrs(Ls, Dw @ tu + d[W], lower=1)[0]
            tau = tu - nu @ Z
        else:
            Dw, nu, tau = Dt[:0], np.zeros(0), tu.copy()
        if m and nu.min() < 0.0:
            del W[int(np.argmin(nu))]
            continue
        s = Dt @ tau + d
        s[W] = -np.inf
        i = int(np.argmax(s))
        if not np.all(np.isfinite(s[s > -np.inf])):
            return None
        if s[i] > eps:
            W.append(i)
            continue
        ht, dn = H @ tau, Dw.T @ nu
        res = float(np.max(np.abs(ht + g + dn)))
        if not res <= eps + eps_rel * max(float(np.max(np.abs(ht))), float(np.max(np.abs(g))),
                                          float(np.max(np.abs(dn), initial=0.0))):
            return None
        act[:] = 0.0
        mu[:] = 0.0
        act[W] = 1.0
        mu[W] = nu
        return tau
    return None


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
