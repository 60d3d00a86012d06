"""Velocity-level time-stepping simulator with unilateral contact and Coulomb friction.

Scheme (one step of length dt, state ``(q, v)`` at time t; MuJoCo/Drake-style time stepping):

1. One Pinocchio pass: ``aba`` (WORLD convention) gives the free acceleration ``a_free = M^-1
   (S^T tau + tau_ext - h(q, v))`` and the kinematics; ``computeMinverse(model, data)`` reuses
   it for ``M^-1`` (with the default LOCAL convention it silently returns a wrong matrix in
   pin 4.1); ``computeJointJacobians(model, data)`` + one ``updateFramePlacements`` (all frames
   at once: cheaper than one call per needed frame) give the heel/toe points, their Jacobians
   and the body points of the fall check. No other Pinocchio algorithm runs in a step.
2. ``v_free = v + dt a_free`` (semi-implicit / symplectic Euler).
3. Candidate contact points: heel and toe of both feet (4 points, :data:`CONTACT_POINTS`), each
   with gap ``phi`` = height above the flat ground z = 0. A point is *active* if
   ``phi < contact_gap_m`` or it would cross the ground during the step.
4. For the active points, with ``J`` the rows (x, z) of their LOCAL_WORLD_ALIGNED Jacobians,
   the Delassus matrix ``W = J M^-1 J^T + eps I`` and ``u = W lambda + J v_free`` (post-step
   point velocities), find impulses ``lambda_i = (lambda_t, lambda_n)`` [N s] solving the
   **Coulomb-friction NCP** at every point:

   - ``0 <= lambda_n  _|_  u_n + c_i >= 0`` (unilateral, inelastic: no restitution), with
     ``c_i = phi_i/dt`` for ``phi_i >= 0`` (speculative contact: a point may close the gap but
     not cross it) and ``c_i = beta phi_i / dt`` for ``phi_i < 0`` (Baumgarte-like push-out of a
     fraction ``beta`` of the penetration per step, so resting contact does not drift);
   - ``|lambda_t| <= mu lambda_n``; ``u_t = 0`` inside the cone (stick), ``lambda_t = -mu
     lambda_n sign(u_t)`` on its boundary (slip). In the plane the cone is exactly this 2-d
     pyramid; no linearisation of the friction cone is involved.
   - the **joint-limit rows** (below) join the same NCP: ``0 <= lambda_l  _|_  u_l + c_l >= 0``
     [N m s] per candidate row, so a knee stop and a heel impact in one step share one exact
     solution.

5. ``v+ = v_free + M^-1 J^T lambda``; ``q+ = q + dt v+`` (exact ``integrate`` for this model,
   whose nine joints are all scalar: PX, PZ and RY). Before ``q+``, a post-check: a contact
   point or limit row left out of 4 that ``v+`` violates by more than 1e-9 m/s (rad/s) -
   another row's impulse drove it there, e.g. a knee stop swinging a toe into the ground -
   joins the candidates and 4-5 run again (each row joins at most once; rare in a walk).

**Joint limits** come from the URDF (``Robot.q_min``, ``q_max``, ``v_max``): per actuated joint
(velocity index c) and side, one 1-d unilateral row with Jacobian ``s e_c`` (``s = +1`` at the
lower side, ``-1`` at the upper side), row velocity ``u_l = s v_c`` and bias

    ``c_l = min(c_pos, v_max)``, ``c_pos = phi/dt`` if ``phi >= 0``, else ``max(beta phi/dt,
    -v_max)``, ``phi = q_c - q_min`` (lower side) or ``q_max - q_c`` (upper side),

i.e. ``s v_c+ >= -phi/dt`` - the joint may close the distance to its stop within the step but not
cross it (speculative, as the contact gap; a joint already beyond it is pushed back by
``beta`` of the excess per step, at most at ``v_max``) - and ``s v_c+ >= -v_max``, the speed
bound. A row is a candidate if the free motion violates it (``s v_free_c + c_l < 0``). Since the
joint coordinate is linear in ``q``, the speculative row is exact: a joint never ends a step
beyond its stop (to the solver's slack, ~1e-11 rad), unlike a contact point, which the rotation
of its link can carry ~1e-6 m past the ground. An impact on a stop is inelastic (the joint ends
the step on it, at rest relative to it). Energy: the impulses change the kinetic energy by
``lambda^T u+ - lambda^T W lambda / 2`` (``u+ = J v+``), where ``lambda_l u_l+ = -lambda_l c_l``
on a limit row, ``-lambda_n c_i`` on a normal row, and friction opposes the slip: with every bias
``>= 0`` they never add energy (only a Baumgarte push-out, phi < 0, can; it is meant for the
solver's slack, see :meth:`Simulator.reset`).

*Velocity limits: a speed-governed actuator (the model; ``SimParams.velocity_limits``, on by
default).* ``v_max`` is the actuator's rated
speed and the row ``s v_c+ >= -v_max`` is the drive's behaviour at it: it delivers no torque
that would turn the joint faster (the commanded torque beyond what holds the speed is not
delivered), and brakes when gravity, the other links or an impact would spin it faster - the
stiff limit of a motor's torque-speed envelope with back-EMF braking (the envelope cuts the
driving torque to zero at the no-load speed and brakes above it; here the braking is as strong
as needed). It only ever removes energy (``c_l = v_max > 0``), it is deterministic, and it is one
more row of the same NCP. Its impulse is logged (``StepResult.limit_impulses``); the braking it
needs is *not* bounded by the effort limit unless ``governor_effort_cap``: then a speed row (one
whose bound is the speed, ``c_pos >= v_max``; a stop row is a mechanical stop and stays
uncapped) is a *box* row, ``0 <= lambda_l <= lambda_max = dt max(0, tau_max - s tau)`` with
``tau`` the applied torque of the joint (after the effort clip and the speed model): the brake
has what the drive has left of its effort along the braking sense. Its modes: inactive
(``lambda = 0``, ``u_l >= 0``), active (``u_l = 0``, ``0 <= lambda <= lambda_max``) and
saturated (``lambda = lambda_max``, ``u_l <= 0``: the drive is overpowered - an impact, a link
swung by the others - and the joint exceeds its rated speed, braked at full effort). The mode
solve of the compiled kernel and of the NumPy path knows no caps; a solution above a cap is
finished by the shared Python fallback (Gauss-Seidel with the projection onto ``[0,
lambda_max]``, then the mode polish with saturated rows), so both paths stay identical. A
saturated impulse opposes the motion (``s v_c+ < -v_max < 0``), so it too only removes energy.
The commanded torque itself is clipped to the effort limits as before.

Why the project's own rows and not Pinocchio 4.1's ``JointLimitConstraintModel``: that model is
a position-level constraint set for Pinocchio's own constraint solvers (ADMM/PGS over its
Delassus operator; residual ``q - q_min``, ``q_max - q`` with a margin and Baumgarte gains). The
contacts here are solved by the exact planar mode solve below, not by those solvers (shared
notes §10: ADMM needs ~34 iterations and ~20 us on this model, PGS does not converge on its
degenerate cones); it has no velocity bound; and what it would contribute - a unit Jacobian row
and a distance to the bound - is two lines. Rows in the project's NCP keep the step exact,
deterministic and one solve long, with contacts and limits coupled in the same step.

Contact solver (why not Pinocchio's ``ADMMConstraintSolver``): at most 4 points x 2 dimensions,
so the exact planar NCP is tiny. We solve it in 2-d directly (with the limit rows: at most 20
rows, a limit row's mode being inactive / active):

- *mode solve* (an active-set step): given a contact mode per point (separate / stick / slide
  forward / slide backward), the NCP reduces to one linear system (<= 8 x 8, LAPACK ``dposv`` /
  ``dgesv``), whose solution is accepted only if it satisfies every NCP condition. The mode is
  warm-started from the previous step, so steady standing, rolling and sliding cost one
  solve per step and give the *exact* NCP solution (to round-off). The structure of a mode's
  system (which impulses are free, which velocity rows are equations) depends on the mode
  only, so it is built once per mode and cached. Candidate limit rows start active (the free
  motion violates them). When switching every offending entry at once would revisit modes
  (a heel toggling stick / separate while a stop settles), only the first one switches
  (Murty's least-index rule).
- if the guess fails (impact, lift-off, stick-slip transition): projected block Gauss-Seidel
  with the exact 2-d local solve per point (enumerating separate / stick / slide+ / slide-),
  warm-started, then a mode solve "polishes" the result to the exact solution. A limit row's
  local solve is the projection ``lambda_l = max(0, -r_l / W_ll)``.

A tiny Tikhonov term ``eps = regularization * mean(diag W)`` makes ``W`` positive definite: with
two points per flat foot the two tangential rows of a foot are (nearly) identical, so ``W`` is
(nearly) singular; the residual velocity is ``eps |lambda|`` ~ 1e-10 m/s. The heel/toe split
of a foot's friction impulse is then *not* the least-norm one: the mode solve accepts the first
mode whose solution satisfies the NCP, and a mode with the heel and the toe sliding on
opposite edges of their cones is one: the two rows differ only through the points' height
difference (the pitch rate's lever ``dz``; on a flat foot a difference of penetration), so the
pair is determined only through that small difference — ill-conditioned, and its moment is
``dz`` times the pair.
Measured: standing at rest on both feet, heel and toe carry opposite ±5e-6 N; in staggered stance
under the whole-body controller one foot carries +98.7 N / -154.6 N, each on its cone
(mu = 0.8), on every tick; in a 5-step walk 40-80 % of the ticks with both points of a foot
loaded. What the motion fixes, and what is meaningful, is each foot's total tangential impulse
(and the reported impulses reproduce the momentum rate, ``tests/test_sim.py``); the per-point
tangential impulses and per-point friction margins are not, so the figures draw the per-foot
sum (:func:`pinwalk.output.plots.robot_contact_forces`). Re-reporting a least-norm split was
tried and dropped: it moved the CoP off the momentum's (2-2) by 5e-6 m where the foot rolls.

Compared to the 3-d ADMM route of Pinocchio 4 (shared notes §10: degenerate lateral rows, 34
iterations, ~20 us per solve), this is exact, branch-for-branch deterministic, and cheaper. Everything is
plain floating-point arithmetic in a fixed order, so the same inputs give bit-identical outputs.
(Precisely: ``eps = regularization * W_11``, the first normal diagonal, on the contact rows, and
``regularization * W_ll`` on a limit row; many limit rows and two flat feet can also exceed the
9 degrees of freedom.)

Numerics: the Pinocchio pass runs in Python; steps 2-5 after it (the contact Jacobians from
the joint Jacobians, W, the warm-started mode solve, v+, q+ and a screen of the fall
conditions) are a few hundred floating-point loops that NumPy would spend ~25 us of call
overhead on. They run in the C extension :mod:`pinwalk.multibody._sim_kernel` (``pinwalk/multibody/_sim_kernel.c``,
built by ``pip install``), or, if it is not built or ``SimParams.kernel = "numpy"``, in
:meth:`Simulator._step_numpy` - the readable reference of the same steps
(``tests/test_sim_kernel.py`` compares them). The rare Gauss-Seidel fallback is Python on both
paths (in a walk every step is a mode solve). The limit rows and the post-check are part of
these steps. The compiled path binds, once per simulator (``_bind_views``), the buffers that
live as long as it (workspace, warm start, the Data's ``ddq``, ``Minv``, ``J`` and frame
positions, the full torque vector): a step hands the kernel only the state and its outputs,
and the applied torques (:meth:`Simulator._applied_torque`) are computed there too.

Falls and numerical failures (``sim.fallen`` + ``sim.fall_reason``, one line; ``sim.fall_kind``
tells them apart; :meth:`Simulator.step` then refuses to integrate):

- falls (:data:`FALL_KINDS`), reasons ``"fall: ..."``: ``"body_contact"`` - a non-foot body point
  (:data:`BODY_CHECK_FRAMES`: a knee, the pelvis, the shoulder, the head top) near the ground,
  named (``"fall: left_knee touched the ground ..."``); ``"pelvis_low"`` - the pelvis below a
  height. The reason adds the joints held at a stop or at their speed limit in that step;
- numerical failures (:data:`NUMERICAL_FAILURE_KINDS`), not falls: ``"numerical_failure"`` - a
  non-finite or blown-up state (reason ``"numerical_failure: ..."``, naming the coordinate);
  ``"penetration"`` - a contact point penetrating beyond a bound, which the contact step exists
  to prevent.

Sign convention: contact impulses/forces are reported in the world frame as ``(f_x, f_z)``
(x forward, z up) on the robot; limit impulses as the ``lambda >= 0`` of each joint's lower and
upper row (the generalized impulse on the joint is ``lambda_lower - lambda_upper``).
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np
import pinocchio as pin

from pinwalk.errors import ModelError, ParameterError, check_choice, check_range
from pinwalk.multibody.model import ACTUATED_JOINTS, BASE_JOINTS, CONTACT_POINTS, Robot, share_robot

try:  # the compiled step numerics (setup.py builds them; optional: NumPy does the same)
    from pinwalk.multibody import _sim_kernel
except ImportError:  # pragma: no cover - depends on the build
    _sim_kernel = None

__all__ = ["FALL_KINDS", "NUMERICAL_FAILURE_KINDS", "Push", "SimLog", "SimParams", "Simulator",
           "StepResult"]

_LWA = pin.LOCAL_WORLD_ALIGNED
_WORLD = pin.Convention.WORLD
#: Body points checked for "a non-foot body touches the ground".
BODY_CHECK_FRAMES = ("left_knee", "right_knee", "pelvis", "shoulder", "head_top")
KERNELS = ("auto", "compiled", "numpy")
#: ``Simulator.fall_kind`` of a physical fall (reason ``"fall: ..."``).
FALL_KINDS = ("body_contact", "pelvis_low")
#: ``Simulator.fall_kind`` of a numerical failure (not a fall; the reason starts with the kind).
NUMERICAL_FAILURE_KINDS = ("numerical_failure", "penetration")


def _candidate_sets() -> dict[tuple[bool, ...], tuple[tuple[int, ...], slice | list[int]]]:
    """Per activation pattern (4 bools, :data:`CONTACT_POINTS` order): the active points and
    their rows (x, z of each point) in the 8-row contact arrays; the rows are a slice when
    contiguous (one foot, two neighbours: views, no fancy-index copies), else an index list."""
    sets = {}
    for act in itertools.product((False, True), repeat=4):
        idx = tuple(k for k in range(4) if act[k])
        if idx:
            rows = [r for k in idx for r in (2 * k, 2 * k + 1)]
            contiguous = rows == list(range(rows[0], rows[-1] + 1))
            sets[act] = (idx, slice(rows[0], rows[-1] + 1) if contiguous else rows)
        else:
            sets[act] = ((), [])
    return sets


_CANDIDATES = _candidate_sets()
#: candidate pattern (4 bools) of each bit mask of the compiled kernel (bit k: point k)
_ACT_MASKS = tuple(tuple(bool(m >> k & 1) for k in range(4)) for m in range(16))
#: solver path of each kernel status (2: a mode solve failed, finished in Python)
_STATUS_SOLVER = ("none", "mode", None)
#: the worst solver path of a step's passes is reported
_PATH_RANK = {"none": 0, "mode": 1, "gs": 2, "gs-inexact": 3}
# meta entries holding workspace offsets (enum M_OVF.. M_OLIM in pinwalk/multibody/_sim_kernel.c)
_M_OVF, _M_OPHI, _M_OCL, _M_OUTOL, _M_OB, _M_OW, _M_OMJT, _M_OLAM, _M_OJC, _M_OLIM, _M_OCAP = \
    range(4, 15)
#: limited joints the kernel holds (NLMAX), limit rows (NLR: lower, upper of each) and rows of
#: the largest NCP (NROW: 4 contact points x 2 + NLR)
_NLMAX = len(ACTUATED_JOINTS)
_NLR = 2 * _NLMAX
_NROW = 8 + _NLR
#: a row left out of the solve that v+ violates by more than this [m/s or rad/s] joins it
_VIOLATION = 1e-9
#: a state handed to ``Simulator.reset`` may be beyond a stop by at most this [rad]
_Q_LIMIT_SLACK = 1e-6
#: solve passes of a step: the first, then at most one per row joining in the post-check
_MAX_PASSES = 4 + _NLR + 1

# contact modes of one point
_SEP, _STICK, _SLIDE_POS, _SLIDE_NEG = 0, 1, 2, 3  # slide+: lambda_t = +mu lambda_n (u_t <= 0)
# modes of a limit row (values after the contact modes: a mode tuple tells its row kinds)
_LSEP, _LACT, _LSAT = 4, 5, 6  # inactive, active (u = 0), saturated (lambda = its cap)
#: the modes of a step with no candidate row (4 contact points, then the limit rows)
_NO_MODES = [_SEP] * 4 + [_LSEP] * _NLR
_NO_LIMIT_MODES = np.full(_NLR, _LSEP, dtype=np.int64)


_FLAPACK = None


def _lapack():
    """SciPy's LAPACK wrappers (``dposv``, ``dgesv``) for the mode solves of the Python paths
    (the NumPy step, and the compiled step's rare Gauss-Seidel fallback): the extension
    ``scipy.linalg._flapack`` itself — the module ``scipy.linalg.lapack`` re-exports these
    functions from, the same function objects — loaded without ``scipy.linalg``'s package,
    whose import (its whole API) took 0.2–0.44 s of the main job's walk at its one
    Gauss-Seidel tick, against ~0.035 s for ``scipy`` and the extension (issue 18). If that
    file is not where SciPy keeps it, ``from scipy.linalg import lapack``."""
    global _FLAPACK
    if _FLAPACK is None:
        # lazy: scipy only when a Python-path mode solve runs (most walks never do)
        import importlib.machinery
        import importlib.util
        import pathlib
        import sys

        import scipy  # lazy: the package alone (~0.03 s), for the extension's path

        name = "scipy.linalg._flapack"
        mod = sys.modules.get(name)
        if mod is None:
            try:
                path = str(next((pathlib.Path(scipy.__file__).parent / "linalg")
                                .glob("_flapack.*")))
                loader = importlib.machinery.ExtensionFileLoader(name, path)
                spec = importlib.util.spec_from_file_location(name, path, loader=loader)
                mod = importlib.util.module_from_spec(spec)
                loader.exec_module(mod)
                mod.dposv, mod.dgesv  # noqa: B018 - the two used here
            except (StopIteration, ImportError, OSError, AttributeError):  # pragma: no cover
                from scipy.linalg import lapack as mod  # lazy: as above, the public module
        _FLAPACK = mod
    return _FLAPACK


@dataclass(frozen=True)
class SimParams:
    """Simulator parameters (SI units).

    Attributes:
        dt_s: time step [s]; 1e-3 default, 5e-4 allowed (any value in (0, 0.01]).
        mu: Coulomb friction coefficient [-] (> 0).
        contact_gap_m: a heel/toe point closer than this to the ground is a contact candidate [m].
        baumgarte: fraction of a penetration depth (of a contact point, or of a joint beyond its
            stop) removed per step, in (0, 1] [-].
        regularization: Tikhonov term on the Delassus matrix, relative to its first normal
            diagonal (contact rows) or to the row's own diagonal (limit rows) [-].
        max_mode_solves: active-set iterations (mode solves) before the Gauss-Seidel
            fallback, 1..32.
        max_iterations: maximum Gauss-Seidel sweeps of the fallback contact solver.
        tolerance: Gauss-Seidel convergence threshold on the impulse change [N s]; also the
            slack accepted when checking the NCP conditions.
        clip_torques: clip actuated torques to the URDF effort limits (the applied torques are
            reported in :class:`StepResult`).
        position_limits: the joints' URDF position limits are unilateral rows of the step's NCP
            (hard stops; module docstring); False: joints move freely (the old behaviour).
        velocity_limits: the joints' URDF velocity limits are hard rows of the NCP (an ideal
            speed governor whose braking is not capped by the effort limit, module docstring;
            default on). No joint ends a step above its rated speed; what the braking costs
            is logged (``StepResult.limit_impulses``; the robot plant's ``limit_tau`` signal)
            and counted (:func:`pinwalk.multibody.model.limit_violations`: ticks it brakes,
            ticks its braking exceeds the joint's effort limit). False: the actuator model alone
            (``actuator_speed_limit``), under which an impact or a falling robot's links drive
            joints past their rated speed (measured on the 300-case push campaign with rotor
            inertia: 23,270 ticks above 1.01 v_max, 260 of them in recovered walks). MuJoCo has
            no counterpart (:mod:`pinwalk.multibody.mujoco_sim` runs with it off).
        governor_effort_cap: with ``velocity_limits``, the speed rows are the actuator's speed
            governor *capped by its effort* (module docstring, "Velocity limits"): the braking
            impulse of a row held by the speed bound is at most what the drive has left,
            ``lambda <= dt (tau_max - s tau)`` (tau: the applied torque, s the row's sign), a
            box row (inactive / active / saturated); overpowered (an impact, a heavy link
            swinging it), the joint exceeds its rated speed, braked at the full effort. The
            stop rows (the position bound binding) are mechanical and uncapped. Off by default.
        actuator_speed_limit: the actuator model of the velocity limits (default): a joint at
            or above its URDF speed limit gets no torque that would drive it faster (the
            commanded torque's component along the motion is set to zero; braking torque
            passes). It only removes work, so it never adds energy; the controller's joint
            bounds keep the commanded motion within the limits.
        fall_pelvis_height_m: fall if the pelvis (hip joint centre) drops below this [m].
        fall_body_clearance_m: fall if a knee, the pelvis, shoulder or head top comes closer than
            this to the ground [m].
        fall_penetration_m: a contact point deeper than this in the ground is a numerical
            failure ("penetration") [m].
        fall_max_speed: any |v_i| above this is a numerical failure [m/s or rad/s].
        gravity_mps2: gravity magnitude along -z [m/s^2] (the model's gravity is set to it).
        kernel: where the numerics of a step after its Pinocchio pass run: "compiled" (the C
            extension :mod:`pinwalk.multibody._sim_kernel`), "numpy" (the same steps with NumPy, the
            reference), or "auto" (compiled if it is built).
    """

    dt_s: float = 1e-3
    mu: float = 0.8
    contact_gap_m: float = 2e-3
    baumgarte: float = 0.2
    regularization: float = 1e-9
    max_mode_solves: int = 16
    max_iterations: int = 200
    tolerance: float = 1e-10
    clip_torques: bool = True
    position_limits: bool = True
    velocity_limits: bool = True
    governor_effort_cap: bool = False
    actuator_speed_limit: bool = True
    fall_pelvis_height_m: float = 0.45
    fall_body_clearance_m: float = 0.02
    fall_penetration_m: float = 0.02
    fall_max_speed: float = 100.0
    gravity_mps2: float = 9.8
    kernel: str = "auto"

    def __post_init__(self) -> None:
        check_choice("kernel", self.kernel, KERNELS)
        check_range("dt_s", self.dt_s, 0.0, 0.01, lo_open=True, unit="s")
        check_range("mu", self.mu, 0.0, 10.0, lo_open=True)
        check_range("contact_gap_m", self.contact_gap_m, 0.0, 0.1, unit="m")
        check_range("baumgarte", self.baumgarte, 0.0, 1.0, lo_open=True)
        check_range("regularization", self.regularization, 0.0, 1e-3)
        check_range("max_mode_solves", self.max_mode_solves, 1, 32)
        check_range("max_iterations", self.max_iterations, 1, 100000)
        for name in ("max_mode_solves", "max_iterations"):
            if int(getattr(self, name)) != getattr(self, name):
                raise ParameterError(f"{name} = {getattr(self, name)!r} is not a whole number")
        check_range("tolerance", self.tolerance, 0.0, 1.0, lo_open=True, unit="N s")
        for name in ("clip_torques", "position_limits", "velocity_limits",
                     "governor_effort_cap", "actuator_speed_limit"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ParameterError(f"{name} = {getattr(self, name)!r} is not a bool; allowed: "
                                     "True, False")
        if self.governor_effort_cap and not self.velocity_limits:
            raise ParameterError("governor_effort_cap = True needs velocity_limits = True (it "
                                 "caps the speed rows' braking); allowed: False, or both True")
        check_range("fall_pelvis_height_m", self.fall_pelvis_height_m, -1.0, 5.0, unit="m")
        check_range("fall_body_clearance_m", self.fall_body_clearance_m, -1.0, 1.0, unit="m")
        check_range("fall_penetration_m", self.fall_penetration_m, 0.0, 1.0, lo_open=True,
                    unit="m")
        check_range("fall_max_speed", self.fall_max_speed, 0.0, math.inf, lo_open=True)
        check_range("gravity_mps2", self.gravity_mps2, 0.0, 100.0, unit="m/s^2")


@dataclass(frozen=True)
class Push:
    """A constant external wrench on a body frame over ``[t_start_s, t_start_s + duration_s)``.

    Attributes:
        frame: frame name (e.g. ``"torso"``, ``"pelvis"``, ``"shoulder"``); applied at its origin.
        t_start_s: start time [s].
        duration_s: duration [s] (> 0).
        force_N: (f_x, f_z) world-frame force [N].
        torque_Nm: moment about +y [N m] (positive rotates z toward x).
    """

    frame: str
    t_start_s: float
    duration_s: float
    force_N: tuple[float, float] = (0.0, 0.0)
    torque_Nm: float = 0.0

    def __post_init__(self) -> None:
        check_range("Push.t_start_s", self.t_start_s, 0.0, unit="s")
        check_range("Push.duration_s", self.duration_s, 0.0, lo_open=True, unit="s")
        if len(self.force_N) != 2:
            raise ParameterError(f"Push.force_N must be (f_x, f_z), got {self.force_N!r}")
        for k, f in zip(("f_x", "f_z"), self.force_N, strict=True):
            check_range(f"Push.force_N.{k}", f, unit="N")
        check_range("Push.torque_Nm", self.torque_Nm, unit="N m")

    def active(self, t: float) -> bool:
        """True if the push acts at time ``t`` [s]."""
        return self.t_start_s <= t < self.t_start_s + self.duration_s


@dataclass(slots=True)
class StepResult:
    """Outcome of one :meth:`Simulator.step`.

    Attributes:
        t_s: simulation time after the step [s].
        dt_s: the step length [s].
        fallen: the simulation has stopped - a fall or a numerical failure (``fall_kind``) -
            and the step was refused or ended it.
        fall_reason: why, in one line, or None.
        impulses: (4, 2) contact impulses (lambda_x, lambda_z) [N s], rows in
            :data:`CONTACT_POINTS` order (of a foot's lambda_x only the heel + toe sum is
            meaningful, see the module docstring).
        positions: (4, 3) world positions of the contact points at the start of the step [m].
        active_mask: (4,) candidate points (within the gap) of this step.
        tau: (6,) applied actuated torques [N m] (after clipping), :data:`ACTUATED_JOINTS` order.
        solver: "none" (no candidate row), "mode" (warm-started exact mode solve), "gs"
            (Gauss-Seidel + polish) or "gs-inexact" (Gauss-Seidel result not polished to the
            exact NCP); the worst path of the step's passes (module docstring, step 5).
        iterations: mode solves ("mode") or Gauss-Seidel sweeps ("gs"), summed over the passes.
        limit_impulses: (6, 2) joint-limit impulses [N m s] per :data:`ACTUATED_JOINTS` joint,
            columns (lower, upper) row, each >= 0: the reaction of the joint's stop, or of its
            speed-governed actuator at ``v_max`` (module docstring). The generalized impulse on
            the joint is ``lower - upper``.
        fall_kind: a :data:`FALL_KINDS` or :data:`NUMERICAL_FAILURE_KINDS` entry, or None.

    Derived (properties): ``forces`` (4, 2) = impulses / dt [N] (mean force over the step),
    ``limit_torques`` (6,) the net limit torque on each joint [N m], ``points`` (4, 2) world
    (x, z), ``active`` and ``in_contact`` (4,) bool arrays, ``total_force``, ``cop_x``;
    ``force(name)`` by point name.
    """

    t_s: float
    dt_s: float
    fallen: bool
    fall_reason: str | None
    impulses: np.ndarray
    positions: np.ndarray
    active_mask: tuple[bool, ...]
    tau: np.ndarray
    solver: str
    iterations: int
    limit_impulses: np.ndarray
    fall_kind: str | None = None
    _forces: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)
    _limit_torques: np.ndarray | None = field(default=None, init=False, repr=False,
                                              compare=False)
    #: (15,) forces, limit torques and CoP as the compiled step computed them (its kernel's
    #: ``derived()``: the same operations as the properties below), or None
    _derived: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def forces(self) -> np.ndarray:
        """(4, 2) contact forces (f_x, f_z) [N] = impulses / dt (computed once, read-only)."""
        f = self._forces
        if f is None:
            der = self._derived
            f = self._forces = (self.impulses / self.dt_s if der is None
                                else der[:8].reshape(4, 2))
            f.flags.writeable = False
        return f

    @property
    def limit_torques(self) -> np.ndarray:
        """(6,) net joint-limit torque on each joint [N m] (mean over the step; + toward +q;
        computed once, read-only)."""
        lt = self._limit_torques
        if lt is None:
            der, li = self._derived, self.limit_impulses
            lt = self._limit_torques = ((li[:, 0] - li[:, 1]) / self.dt_s if der is None
                                        else der[8:14])
            lt.flags.writeable = False
        return lt

    @property
    def numerical_failure(self) -> bool:
        """The step ended the simulation with a numerical failure, not a fall."""
        return self.fall_kind in NUMERICAL_FAILURE_KINDS

    @property
    def points(self) -> np.ndarray:
        """(4, 2) world (x, z) of the contact points at the start of the step [m]."""
        return self.positions[:, 0:3:2]

    @property
    def active(self) -> np.ndarray:
        return np.array(self.active_mask, dtype=bool)

    @property
    def in_contact(self) -> np.ndarray:
        """(4,) points carrying a positive normal impulse."""
        return self.impulses[:, 1] > 0.0

    def force(self, point: str) -> np.ndarray:
        """Contact force (f_x, f_z) [N] at a named point (e.g. ``"left_toe"``)."""
        return self.forces[CONTACT_POINTS.index(point)]

    @property
    def total_force(self) -> np.ndarray:
        """Net ground-reaction force (f_x, f_z) [N]."""
        return self.forces.sum(axis=0)

    @property
    def cop_x(self) -> float:
        """CoP on the ground z = 0 [m]: ``sum(x_i f_zi - z_i f_xi) / sum(f_zi)``; NaN if no load.
        (A compiled step computes it in its kernel, ``derived()`` in ``_sim_kernel.c``: the same
        operations in the same order.)"""
        if self._derived is not None:
            return float(self._derived[14])
        # the four points unrolled (the zip over nested lists cost ~3 µs a tick, logged
        # every tick); the same operations in the same order as the loop it replaces
        # (num = 0.0, then num += x_i f_zi - z_i f_xi for i = 0..3; likewise Σ f_zi)
        fx0, fz0, fx1, fz1, fx2, fz2, fx3, fz3 = self.forces.ravel().tolist()
        x0, _, z0, x1, _, z1, x2, _, z2, x3, _, z3 = self.positions.ravel().tolist()
        fz = 0.0 + fz0 + fz1 + fz2 + fz3
        if fz <= 0.0:
            return math.nan
        num = 0.0 + (x0 * fz0 - z0 * fx0) + (x1 * fz1 - z1 * fx1) + (x2 * fz2 - z2 * fx2) \
            + (x3 * fz3 - z3 * fx3)
        return num / fz


@dataclass
class SimLog:
    """Signals of a :meth:`Simulator.run`, one row per completed step.

    ``q``/``v`` are the states at the *start* of each step (time ``t``); the state after the last
    step is ``q_final``/``v_final``. ``limit_forces`` (n, 6, 2) are the steps' joint-limit
    impulses / dt [N m] (:attr:`StepResult.limit_impulses`). The log is kept when the run stops
    early (fall, numerical failure or an exception in the controller); ``stop_reason`` says why.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    forces: np.ndarray
    in_contact: np.ndarray
    limit_forces: np.ndarray
    q_final: np.ndarray
    v_final: np.ndarray
    fallen: bool
    fall_reason: str | None
    stop_reason: str
    fall_kind: str | None = None
    contact_points: tuple[str, ...] = CONTACT_POINTS

    def __len__(self) -> int:
        return len(self.t)

    def as_dict(self) -> dict[str, np.ndarray]:
        """Arrays for ``np.savez`` (strings as 0-d arrays)."""
        d = {k: np.asarray(v) for k, v in asdict(self).items() if k != "contact_points"}
        d["contact_points"] = np.array(self.contact_points)
        d["fall_reason"] = np.array(self.fall_reason or "")
        d["fall_kind"] = np.array(self.fall_kind or "")
        return d


Controller = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


class Simulator:
    """Fixed-step contact simulator of a :class:`~pinwalk.multibody.model.Robot` on flat ground z = 0.

    Args:
        robot: the robot (its ``model`` is used read-only; the simulator has its own ``Data``).
            Its position and velocity limits (``q_min``, ``q_max``, ``v_max``) are the limit
            rows of every step (``SimParams.position_limits`` / ``velocity_limits``).
        dt: shorthand for ``params.dt_s`` [s] (overrides it when given).
        mu: shorthand for ``params.mu`` [-] (overrides it when given).
        params: :class:`SimParams`; defaults documented there.
        pushes: scheduled external :class:`Push` wrenches.
        q0, v0: initial state (default: ``robot.q_standing`` at rest).

    ``kernel`` is the path of the step numerics in use: "compiled" or "numpy"
    (:attr:`SimParams.kernel` resolved). After a fall or a numerical failure, ``fallen`` is
    True, ``fall_reason`` says why and ``fall_kind`` which (module docstring).
    """

    def __init__(
        self,
        robot: Robot,
        dt: float | None = None,
        mu: float | None = None,
        params: SimParams | None = None,
        *,
        pushes: Sequence[Push] = (),
        q0: np.ndarray | None = None,
        v0: np.ndarray | None = None,
    ) -> None:
        p = params if params is not None else SimParams()
        over = {}
        if dt is not None:
            over["dt_s"] = check_range("dt", dt, 0.0, 0.01, lo_open=True, unit="s")
        if mu is not None:
            over["mu"] = check_range("mu", mu, 0.0, 10.0, lo_open=True)
        self.params = replace(p, **over) if over else p
        self.robot = robot
        model = robot.model
        if model.nq != model.nv:
            raise ParameterError(f"Simulator needs nq == nv (scalar joints), got {model.nq}, "
                                 f"{model.nv}")
        g_lin = np.array([0.0, 0.0, -self.params.gravity_mps2])
        if not np.array_equal(model.gravity.linear, g_lin):
            model = pin.Model(model)  # private copy: never mutate the robot's shared model
            model.gravity.linear = g_lin
        self.model = model
        self.data = model.createData()
        self._nv = model.nv
        self._contact_fids = [robot.frame_id(n) for n in CONTACT_POINTS]
        body_fids = []
        for n in BODY_CHECK_FRAMES:
            fid = robot.frame_ids.get(n)
            if fid is None:
                raise ParameterError(f"robot has no frame {n!r} needed by the fall detector")
            body_fids.append(fid)
        self._body_fids = body_fids
        self._pelvis_fid = robot.frame_id("pelvis")
        self._v_names = [""] * self._nv
        for name in BASE_JOINTS + ACTUATED_JOINTS:
            self._v_names[robot.idx_v[name]] = name
        self._init_limits()
        self._mode_solver = _ModeSolver(self.params.mu, self.params.tolerance,
                                        int(self.params.max_mode_solves))
        if self.params.kernel == "compiled" and _sim_kernel is None:
            raise ParameterError("SimParams.kernel = 'compiled' but the extension "
                                 "pinwalk.multibody._sim_kernel is not built (reinstall with a C "
                                 "compiler: pip install -e .); allowed: 'auto', 'numpy'")
        self.kernel = ("numpy" if self.params.kernel == "numpy" or _sim_kernel is None
                       else "compiled")
        self._ws, self._meta = _kernel_workspace(self.params, model, self._contact_fids,
                                                 self._lim_c, self._lim_lo, self._lim_hi,
                                                 self._lim_vmax)
        self._caps: list[float] | None = None
        # warm start of the solve, shared by both paths: per contact point the mode of the last
        # step, then the modes of the limit rows (logged; a candidate limit row starts active),
        # and the impulses (8 contact, then 12 limit: _lam_prev, a view of the workspace)
        self._modes = np.zeros(4 + _NLR, dtype=np.int64)
        av = robot.actuated_v
        contiguous = bool(np.all(np.diff(av) == 1))
        self._act = slice(int(av[0]), int(av[-1]) + 1) if contiguous else av
        self._tau_max = np.array(robot.tau_max, dtype=float)
        # rated speeds of the actuated joints (the actuator's speed limit)
        self._act_v = np.array([int(c) for c in robot.actuated_v], dtype=np.int64)
        self._v_rated = np.array(robot.v_max, dtype=float)
        self._neg_tau_max = -self._tau_max
        self._tau_max_l = self._tau_max.tolist()
        self._v_rated_l = list(zip(self._act_v.tolist(), self._v_rated.tolist(), strict=True))
        self._tau_full = np.zeros(self._nv)
        self._Jc = np.zeros((8, self._nv))
        self._bind_views()
        self._pushes: list[Push] = []
        for push in pushes:
            self.add_push(push)
        self.reset(q0, v0)

    #: attributes that are views (into ``data.oMf``, the kernel workspace ``_ws``), re-made by
    #: :meth:`_bind_views`, never copied
    _VIEWS = ("_contact_pos", "_body_pos", "_pelvis_pos", "_frame_pos", "_ws_vfree",
              "_ws_phi", "_ws_cl", "_ws_cap", "_ws_jc", "_lam_prev", "_ctx")

    def _bind_views(self, source: Simulator | None = None) -> None:
        """The live views: frame positions in ``self.data`` (Pinocchio returns references into
        ``data.oMf``, refreshed by the one updateFramePlacements of each step) and the parts
        of the kernel workspace the step reads (``source``: the simulator this one is a copy
        of, for subclasses whose engine state is not an attribute deepcopy copies)."""
        oMf = self.data.oMf
        self._contact_pos = [oMf[fid].translation for fid in self._contact_fids]
        self._body_pos = [oMf[fid].translation for fid in self._body_fids]
        self._pelvis_pos = oMf[self._pelvis_fid].translation
        self._frame_pos = (*self._contact_pos, self._pelvis_pos, *self._body_pos)
        o, nv, ws = self._meta, self._nv, self._ws
        self._ws_vfree = ws[o[_M_OVF]: o[_M_OVF] + nv]
        self._ws_phi = ws[o[_M_OPHI]: o[_M_OPHI] + 4]
        self._ws_cl = ws[o[_M_OCL]: o[_M_OCL] + _NLR]
        # the limit rows' impulse caps (governor_effort_cap; +inf: uncapped), set every step
        self._ws_cap = ws[o[_M_OCAP]: o[_M_OCAP] + _NLR]
        self._ws_jc = ws[o[_M_OJC]: o[_M_OJC] + 8 * nv].reshape(8, nv)
        self._lam_prev = ws[o[_M_OLAM]: o[_M_OLAM] + _NROW]
        # the compiled step's bound buffers (views of this Data's ddq, Minv, J, the frame
        # positions, the workspace, the warm start, the full torque vector): a step then
        # passes the kernel only q, v and its outputs
        d = self.data
        self._ctx = None if self.kernel != "compiled" else _sim_kernel.bind(
            ws, o, self._modes, d.ddq, d.Minv, d.J, self._tau_full, self._act_v,
            self._tau_max, self._v_rated, self.params.clip_torques,
            self.params.actuator_speed_limit, *self._frame_pos)

    def __deepcopy__(self, memo: dict) -> Simulator:
        """A copy that steps on exactly as this simulator would (bit for bit; the walking
        loop's snapshots, :class:`pinwalk.gait.WalkSnapshot`): every attribute deep-copied
        but the views, which are re-made on the copies (a deep copy of a view is a detached
        array the next step would not refresh)."""
        new = self.__class__.__new__(self.__class__)
        memo[id(self)] = new
        skip = self._VIEWS
        share_robot(self.robot, memo)
        new.__dict__.update({k: copy.deepcopy(v, memo) for k, v in self.__dict__.items()
                             if k not in skip})
        new._bind_views(self)
        return new

    def _init_limits(self) -> None:
        """The limit rows' data: per actuated joint its velocity (= configuration) index and
        its bounds (+-inf where ``SimParams`` switches a kind of limit off)."""
        r, p = self.robot, self.params
        if not np.array_equal(r.actuated_q, r.actuated_v):
            raise ModelError(f"Simulator needs the same configuration and velocity index per "
                             f"joint, got q {r.actuated_q.tolist()} and v {r.actuated_v.tolist()}")
        n = len(ACTUATED_JOINTS)
        lo, hi, vmax = np.full(n, -math.inf), np.full(n, math.inf), np.full(n, math.inf)
        for k, name in enumerate(ACTUATED_JOINTS):
            ql, qh, vm = float(r.q_min[k]), float(r.q_max[k]), float(r.v_max[k])
            if p.position_limits:
                if not ql < qh:  # also catches NaN
                    raise ModelError(f"joint {name!r} has position limits [{ql:g}, {qh:g}] rad; "
                                     "allowed: lower < upper (or SimParams(position_limits="
                                     "False))")
                lo[k], hi[k] = ql, qh
            if p.velocity_limits:
                if not vm > 0.0:
                    raise ModelError(f"joint {name!r} has velocity limit {vm:g} rad/s; allowed: "
                                     "> 0 (or SimParams(velocity_limits=False))")
                vmax[k] = vm
        self._lim_c = [int(c) for c in r.actuated_v]
        self._lim_lo, self._lim_hi, self._lim_vmax = lo.tolist(), hi.tolist(), vmax.tolist()
        # per joint: (its lower row, velocity index, q_min, q_max, v_max), for the loops
        self._lim_data = [(2 * j, c, self._lim_lo[j], self._lim_hi[j], self._lim_vmax[j])
                          for j, c in enumerate(self._lim_c)]

    # ------------------------------------------------------------------ state
    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None,
              t: float = 0.0) -> None:
        """Set the state (default ``robot.q_standing`` at rest) and clear the fall flag.

        A joint beyond a position limit by more than 1e-6 rad is refused (``ParameterError``):
        the push-out (``baumgarte`` of the excess per step) is meant for the solver's slack
        (~1e-11 rad), and a large excess would launch the joint. A joint faster than its speed
        limit is brought to it by the first step (inelastically)."""
        r = self.robot
        self.q = np.array(r.q_standing if q is None else q, dtype=float)
        self.v = np.zeros(self._nv) if v is None else np.array(v, dtype=float)
        if self.q.shape != (r.nq,) or self.v.shape != (r.nv,):
            raise ParameterError(f"q must have shape ({r.nq},) and v ({r.nv},), got "
                                 f"{self.q.shape} and {self.v.shape}")
        for j, name in enumerate(ACTUATED_JOINTS):
            qc, lo, hi = float(self.q[self._lim_c[j]]), self._lim_lo[j], self._lim_hi[j]
            if qc < lo - _Q_LIMIT_SLACK or qc > hi + _Q_LIMIT_SLACK:
                raise ParameterError(f"q: {name} = {qc:.6g} rad is beyond its position limits "
                                     f"[{lo:.6g}, {hi:.6g}] rad (allowed: within them, or "
                                     "SimParams(position_limits=False))")
        self.t = float(t)
        self.step_count = 0
        self.fallen = False
        self.fall_reason: str | None = None
        self.fall_kind: str | None = None
        self._modes[:] = _NO_MODES
        self._lam_prev[:] = 0.0

    @property
    def numerical_failure(self) -> bool:
        """The simulation stopped for a numerical failure (:data:`NUMERICAL_FAILURE_KINDS`)."""
        return self.fall_kind in NUMERICAL_FAILURE_KINDS

    def add_push(self, push: Push) -> None:
        """Schedule an external push (its frame must exist)."""
        self.robot.frame_id(push.frame)
        self._pushes.append(push)

    @property
    def pushes(self) -> tuple[Push, ...]:
        return tuple(self._pushes)

    def energy(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> float:
        """Mechanical energy ``1/2 v^T M v + m g z_com`` [J] (default: current state)."""
        q = self.q if q is None else q
        v = self.v if v is None else v
        m, d = self.model, self.data
        ek = pin.computeKineticEnergy(m, d, q, v)
        ep = pin.computePotentialEnergy(m, d, q)
        return float(ek + ep)

    # ------------------------------------------------------------------ stepping
    def step(self, tau: np.ndarray, f_ext: Mapping[str, Sequence[float]] | None = None
             ) -> StepResult:
        """Advance one step of ``dt``.

        Args:
            tau: (6,) actuated joint torques [N m] in :data:`ACTUATED_JOINTS` order; clipped to
                the effort limits if ``params.clip_torques``.
            f_ext: optional extra wrenches for this step only: frame name -> (f_x [N], f_z [N],
                torque_y [N m]), world-aligned, applied at the frame origin (added to the
                scheduled :class:`Push` es).

        Returns:
            :class:`StepResult`. If the simulation has stopped (a fall or a numerical failure),
            nothing is integrated and the result has ``fallen=True`` (the simulation never
            continues in a fallen state).
        """
        p = self.params
        dt = p.dt_s
        ctx = self._ctx
        m, d, q, v = self.model, self.data, self.q, self.v
        tf = self._tau_full
        if ctx is None:
            tau = self._applied_torque(tau)
            if self.fallen:
                return self._result_fallen(tau)
            tf[self._act] = tau
        else:  # the same torques, in the kernel (also into tf)
            tau = self._applied_torque_compiled(ctx, tau)
            if self.fallen:
                return self._result_fallen(tau)
        # --- one Pinocchio pass: kinematics + free acceleration (ABA), M^-1, joint Jacobians
        a_free = pin.aba(m, d, q, v, tf, _WORLD)  # WORLD convention: needed by computeMinverse
        Minv = pin.computeMinverse(m, d)
        pin.computeJointJacobians(m, d)  # (into d.J; the compiled step reads it there)
        pin.updateFramePlacements(m, d)  # refreshes the views self._contact_pos, _body_pos
        gen = self._generalized_wrench(f_ext) if self._pushes or f_ext else None
        if p.governor_effort_cap:
            self._set_caps(q, tau)
        # --- steps 2-5 of the module docstring
        if ctx is not None:  # a_free, Minv, J: read by the kernel from d.ddq, d.Minv, d.J
            act, lam, P, phi, solver, iters, der = self._step_compiled(ctx, q, v, Minv, gen)
        else:
            act, lam, P, phi, solver, iters = self._step_numpy(q, v, a_free, Minv, gen)
            der = None
        self.t += dt
        self.step_count += 1
        lim = lam[4:]  # lam (10, 2): 4 contact points (x, z), then 6 joints (lower, upper)
        fall = self._check_fall(self.v, phi, q, lim)
        if fall is not None:
            self.fallen = True
            self.fall_kind, self.fall_reason = fall
        res = StepResult(self.t, dt, self.fallen, self.fall_reason, lam[:4], P, act, tau,
                         solver, iters, lim, self.fall_kind)
        res._derived = der
        return res

    def _applied_torque(self, tau: np.ndarray) -> np.ndarray:
        """The (6,) torques the actuators apply in this step for the command ``tau`` (also the
        MuJoCo backend's): clipped to the effort limits (``clip_torques``), then the actuator
        speed model (``actuator_speed_limit``, :class:`SimParams`) on the step-start velocity:
        a joint at or above its rated speed gets no torque along its motion."""
        p = self.params
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (6,):
            raise ParameterError(f"tau must have shape (6,) for joints {ACTUATED_JOINTS}, got "
                                 f"{tau.shape}")
        clip, speed = p.clip_torques, p.actuator_speed_limit
        if not (clip or speed):
            return tau
        # on Python floats (six joints: ~1 µs, against ~6 µs for the eight NumPy calls of
        # np.minimum / np.maximum / the drive mask); the same comparisons, so the same values
        # (NaN kept, as np.maximum / np.minimum keep it)
        tl = tau.tolist()
        if clip:
            for k, hi in enumerate(self._tau_max_l):
                x = tl[k]
                if x > hi:
                    tl[k] = hi
                elif x < -hi:
                    tl[k] = -hi
        if speed:
            vl = self.v.tolist()
            for k, (c, vr) in enumerate(self._v_rated_l):
                va = vl[c]
                if abs(va) >= vr and tl[k] * va > 0.0:
                    tl[k] = 0.0
                    clip = True
        return np.array(tl) if clip else tau

    def _applied_torque_compiled(self, ctx, tau) -> np.ndarray:
        """:meth:`_applied_torque` in the kernel (the same comparisons in the same order: the
        same values, NaN kept), written also into ``_tau_full``; always a new array."""
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (6,):
            raise ParameterError(f"tau must have shape (6,) for joints {ACTUATED_JOINTS}, got "
                                 f"{tau.shape}")
        out = np.empty(6)
        try:
            _sim_kernel.torque(ctx, tau, self.v, out)
        except TypeError as e:
            raise ParameterError(f"{e}: Simulator.q and .v must be float64 numpy arrays of "
                                 f"shape ({self._nv},)") from None
        return out

    def _set_caps(self, q: np.ndarray, tau: np.ndarray) -> None:
        """The impulse cap of every limit row (``governor_effort_cap``): a row held by the speed
        bound (``c_pos >= v_max``, module docstring) brakes with what the drive has left of its
        effort, ``dt max(0, tau_max - s tau)`` (``s`` = +1 lower row, -1 upper row; ``tau`` the
        applied torque); a stop row (``c_pos < v_max``) is uncapped (+inf)."""
        p = self.params
        dt = p.dt_s
        ql, tl, caps = q.tolist(), tau.tolist(), self._ws_cap
        out = [math.inf] * _NLR
        for r, c, lo, hi, vmax in self._lim_data:
            j = r >> 1
            # c_pos >= v_max <=> phi >= v_max dt (phi < 0 never: then c_pos < 0 < v_max)
            if ql[c] - lo >= vmax * dt:
                x = self._tau_max[j] - tl[j]
                out[r] = dt * x if x > 0.0 else 0.0
            if hi - ql[c] >= vmax * dt:
                x = self._tau_max[j] + tl[j]
                out[r + 1] = dt * x if x > 0.0 else 0.0
        caps[:] = out
        self._caps = out

    def _step_numpy(self, q: np.ndarray, v: np.ndarray, a_free: np.ndarray, Minv: np.ndarray,
                    gen: np.ndarray | None):
        """Steps 2-5 with NumPy (the reference of :mod:`pinwalk.multibody._sim_kernel`, and its stand-in
        when the extension is not built): sets ``q``, ``v`` and the warm start; returns
        ``(candidates, lambda (10, 2), positions (4, 3), phi, solver path, iterations)``: the
        impulses of the 4 contact points, then of the 6 joints' (lower, upper) limit rows."""
        p = self.params
        dt = p.dt_s
        m, d = self.model, self.data
        v_free = v + dt * a_free
        if gen is not None:
            v_free += dt * (Minv @ gen)
        # --- contact candidates
        gfj = pin.getFrameJacobian
        f0, f1, f2, f3 = self._contact_fids
        P = np.array(self._contact_pos)
        Jc = self._Jc
        Jc[0:2] = gfj(m, d, f0, _LWA)[0:3:2]
        Jc[2:4] = gfj(m, d, f1, _LWA)[0:3:2]
        Jc[4:6] = gfj(m, d, f2, _LWA)[0:3:2]
        Jc[6:8] = gfj(m, d, f3, _LWA)[0:3:2]
        u_free = Jc @ v_free
        phi = P[:, 2].tolist()
        un = u_free[1::2].tolist()
        gap = p.contact_gap_m
        act = (
            phi[0] < gap or phi[0] + dt * un[0] < 0.0,
            phi[1] < gap or phi[1] + dt * un[1] < 0.0,
            phi[2] < gap or phi[2] + dt * un[2] < 0.0,
            phi[3] < gap or phi[3] + dt * un[3] < 0.0,
        )
        # --- limit-row candidates
        cl, lim = self._limit_rows(q, v_free)
        act, lam, v_new, solver, iters = self._solve_step(act, lim, Jc, Minv, v_free, u_free,
                                                          phi, cl)
        self.q, self.v = q + dt * v_new, v_new
        return act, lam, P, phi, solver, iters

    def _limit_rows(self, q: np.ndarray, v_free: np.ndarray) -> tuple[list[float], list[int]]:
        """The limit rows (module docstring): the bias ``c_l`` of every limit row (row ``r = 2 j +
        side``, side 0: lower, 1: upper) and the candidate rows (``s v_free + c_l < 0``)."""
        p = self.params
        dt, beta = p.dt_s, p.baumgarte
        ql, vl = q.tolist(), v_free.tolist()
        cl: list[float] = []
        lim: list[int] = []
        def bias(ph: float, vmax: float) -> float:
            """c_l of a row at signed distance ``ph`` from its stop (speculative when ph >= 0,
            Baumgarte push-out beyond it), bounded by the speed limit."""
            if ph >= 0.0:
                cp = ph / dt
            else:
                cp = beta * ph / dt
                cp = cp if cp > -vmax else -vmax
            return cp if cp < vmax else vmax

        for r, c, lo, hi, vmax in self._lim_data:
            qc, vc = ql[c], vl[c]
            cb = bias(qc - lo, vmax)  # lower side, row r: s = +1
            cl.append(cb)
            if vc + cb < 0.0:
                lim.append(r)
            cb = bias(hi - qc, vmax)  # upper side, row r + 1: s = -1
            cl.append(cb)
            if cb < vc:
                lim.append(r + 1)
        return cl, lim

    def _step_compiled(self, ctx, q: np.ndarray, v: np.ndarray, Minv: np.ndarray,
                       gen: np.ndarray | None):
        """Steps 2-5 in :mod:`pinwalk.multibody._sim_kernel` (``ctx``: the buffers bound by
        :meth:`_bind_views`, the Pinocchio pass's results among them); when a mode solve
        fails, the step is finished here (the Gauss-Seidel fallback on the kernel's W and b,
        then any further pass in Python). Same effects and result as :meth:`_step_numpy`;
        ``phi`` is None when the kernel's fall screen is clear."""
        nv = self._nv
        q_new, v_new, P = np.empty(nv), np.empty(nv), np.empty((4, 3))
        lam = np.empty((_NROW // 2, 2))  # (the kernel's 20 impulses, the shape of the result)
        der = np.empty(15)  # forces, limit torques, CoP (StepResult's derived properties)
        try:
            bits, lbits, status, iters, suspect = _sim_kernel.step_bound(
                ctx, q, v, gen, q_new, v_new, lam, P, der)
        except TypeError as e:
            raise ParameterError(f"{e}: Simulator.q and .v must be float64 numpy arrays of "
                                 f"shape ({nv},)") from None
        act = _ACT_MASKS[bits]
        solver = _STATUS_SOLVER[status]
        if status == 2:  # a mode solve failed: Gauss-Seidel + polish on the kernel's W, b
            idx, _ = _CANDIDATES[act]
            lim = [r for r in range(_NLR) if lbits >> r & 1]
            m = 2 * len(idx) + len(lim)
            ws, o = self._ws, self._meta
            W = ws[o[_M_OW]: o[_M_OW] + m * m].reshape(m, m)
            b = ws[o[_M_OB]: o[_M_OB] + m]
            MJt = ws[o[_M_OMJT]: o[_M_OMJT] + nv * m].reshape(nv, m)
            utol = ws[o[_M_OUTOL]: o[_M_OUTOL] + m].tolist()
            v_free, Jc = self._ws_vfree, self._ws_jc
            act, lam, v_new, solver, iters = self._solve_step(
                act, lim, Jc, Minv, v_free, Jc @ v_free, self._ws_phi.tolist(),
                self._ws_cl.tolist(), pending=(W, b, MJt, utol), iters=iters)
            q_new = q + self.params.dt_s * v_new
            suspect = True
            der = None  # (lam is the Python solver's now)
        self.q, self.v = q_new, v_new
        return act, lam, P, (self._ws_phi.tolist() if suspect else None), solver, iters, der

    def _solve_step(self, act: Sequence[bool], lim: Sequence[int], Jc: np.ndarray,
                    Minv: np.ndarray, v_free: np.ndarray, u_free: np.ndarray,
                    phi: list[float], cl: list[float], pending=None, iters: int = 0):
        """Steps 4-5 of the module docstring: solve the NCP of the candidate contact points
        ``act`` and limit rows ``lim``; add the rows the result violates and solve again, until
        none is. ``pending``: a pass's ``(W, b, M^-1 J^T, slack)`` whose mode solve failed (the
        compiled path), finished by Gauss-Seidel first. Sets the warm start; returns
        ``(candidates, lambda (10, 2), v+, solver path, iterations)``."""
        dt = self.params.dt_s
        act, lim = list(act), list(lim)
        lam2 = np.zeros((_NROW // 2, 2))
        lam = lam2.reshape(-1)  # a view: rows 0..7 contact, 8..19 limit
        v_new = v_free
        solver = "none"
        for _ in range(_MAX_PASSES):
            idx, rows = _CANDIDATES[tuple(act)]
            if not idx and not lim:
                self._modes[:] = _NO_MODES
                break
            if pending is not None:
                W, b, MJt, utol = pending
                pending = None
                lam_a, path, it = self._gauss_seidel(idx, lim, W, b, utol)
            else:
                lam_a, MJt, path, it = self._solve_rows(idx, rows, lim, Jc, Minv, v_free,
                                                        u_free, phi, cl)
            iters += it
            if _PATH_RANK[path] > _PATH_RANK[solver]:
                solver = path
            v_new = v_free + MJt @ lam_a
            if lim:
                n2 = 2 * len(idx)
                lam[:] = 0.0
                lam[rows] = lam_a[:n2]
                lam[[8 + r for r in lim]] = lam_a[n2:]
            else:  # no limit row in this pass nor before (candidates only grow): lam[rows]
                lam[rows] = lam_a  # covers every entry an earlier pass wrote
            # post-check: rows left out that v+ violates join the candidates
            added = False
            if len(idx) < 4:
                un = (Jc[1::2] @ v_new).tolist()
                for k in range(4):
                    if not act[k] and phi[k] / dt + un[k] < -_VIOLATION:
                        act[k] = added = True
            vl = v_new.tolist()
            for r, c, _, _, _ in self._lim_data:
                vc = vl[c]
                if vc + cl[r] < -_VIOLATION and r not in lim:
                    lim.append(r)
                    added = True
                if cl[r + 1] - vc < -_VIOLATION and r + 1 not in lim:
                    lim.append(r + 1)
                    added = True
            if not added:
                break
            lim.sort()
            u_free = Jc @ v_free  # (the pass may have used it as scratch)
        self._lam_prev[:] = lam
        return tuple(act), lam2, v_new, solver, iters

    def _generalized_wrench(self, f_ext) -> np.ndarray | None:
        """Generalized force (nv,) of the active pushes and ``f_ext``; None if there is none."""
        wrenches = self._active_wrenches(f_ext)
        if not wrenches:
            return None
        m, d = self.model, self.data
        gen = np.zeros(self._nv)
        for fid, w in wrenches:
            J = pin.getFrameJacobian(m, d, fid, _LWA)
            gen += J[0] * w[0] + J[2] * w[1] + J[4] * w[2]
        return gen

    def _active_wrenches(self, f_ext):
        out = []
        t = self.t
        for push in self._pushes:
            if push.active(t):
                fx, fz = push.force_N
                out.append((self.robot.frame_id(push.frame), (fx, fz, push.torque_Nm)))
        if f_ext:
            for name, w in f_ext.items():
                if len(w) != 3:
                    raise ParameterError(f"f_ext[{name!r}] must be (f_x, f_z, torque_y), got {w!r}")
                out.append((self.robot.frame_id(name), tuple(float(x) for x in w)))
        return out

    def _result_fallen(self, tau: np.ndarray) -> StepResult:
        return StepResult(self.t, self.params.dt_s, True, self.fall_reason, np.zeros((4, 2)),
                          np.zeros((4, 3)), (False,) * 4, tau, "none", 0,
                          np.zeros((_NLMAX, 2)), self.fall_kind)

    def _check_fall(self, v: np.ndarray, phi: list[float] | None, q_start: np.ndarray,
                    lim: np.ndarray) -> tuple[str, str] | None:
        """``(fall_kind, reason)`` of a fall or numerical failure, evaluated on the new velocity
        and the step-start kinematics; None if there is none. ``phi`` None: the compiled kernel
        screened these conditions and none holds."""
        if phi is None:
            return None
        p = self.params
        at = f"at t = {self.t:.4f} s"
        vl = v.tolist()
        vmax = max(max(vl), -min(vl))  # = max |v_i| for finite v (NaN: the sum check below)
        if not (vmax <= p.fall_max_speed and math.isfinite(sum(vl))):
            bad = [k for k, x in enumerate(vl) if not math.isfinite(x)]
            if bad:
                return ("numerical_failure", f"numerical_failure: non-finite velocity "
                        f"v[{self._v_names[bad[0]]}] = {vl[bad[0]]} {at}")
            k = int(np.argmax(np.abs(v)))
            if abs(vl[k]) > p.fall_max_speed:
                return ("numerical_failure", f"numerical_failure: |v[{self._v_names[k]}]| = "
                        f"{abs(vl[k]):.3g} > {p.fall_max_speed:g} {at}")
        dmin = min(phi)
        if dmin < -p.fall_penetration_m:
            k = phi.index(dmin)
            return ("penetration", f"penetration: {CONTACT_POINTS[k]} is {-dmin * 1e3:.1f} mm in "
                    f"the ground (> {p.fall_penetration_m * 1e3:.1f} mm) {at}: the contact "
                    "step did not hold it (a numerical failure, not a fall)")
        clearance = p.fall_body_clearance_m
        for name, pos in zip(BODY_CHECK_FRAMES, self._body_pos, strict=True):
            z = float(pos[2])
            if z < clearance:
                return ("body_contact", f"fall: {name} touched the ground (z = {z * 1e3:.1f} "
                        f"mm < {clearance * 1e3:.1f} mm) {at}{self._limits_held(q_start, lim)}")
        zp = float(self._pelvis_pos[2])
        if zp < p.fall_pelvis_height_m:
            return ("pelvis_low", f"fall: pelvis height {zp:.3f} m < "
                    f"{p.fall_pelvis_height_m:.3f} m {at}{self._limits_held(q_start, lim)}")
        return None

    def _limits_held(self, q: np.ndarray, lim: np.ndarray) -> str:
        """The joints whose limit rows carried an impulse in the step (fall reasons): at a stop
        (``c_pos <= v_max``: the stop bounds the row) or at the speed limit."""
        dt = self.params.dt_s
        held = []
        for j, name in enumerate(ACTUATED_JOINTS):
            vmax = self._lim_vmax[j]
            for side, bound in ((0, self._lim_lo[j]), (1, self._lim_hi[j])):
                if lim[j, side] > 0.0:
                    qc = float(q[self._lim_c[j]])
                    if (bound - qc if side else qc - bound) / dt <= vmax:
                        held.append(f"{name} {('lower', 'upper')[side]} stop ({bound:+.3g} rad)")
                    else:
                        held.append(f"{name} speed limit ({('-', '+')[side]}{vmax:g} rad/s)")
        return f"; at a limit: {', '.join(held)}" if held else ""

    # ------------------------------------------------------------------ limit/contact NCP
    def _solve_rows(self, idx: tuple[int, ...], rows: slice | list[int], lim: list[int],
                    Jc: np.ndarray, Minv: np.ndarray, v_free: np.ndarray, u_free: np.ndarray,
                    phi: list[float], cl: list[float]
                    ) -> tuple[np.ndarray, np.ndarray, str, int]:
        """Solve the NCP of the contact points ``idx`` (contact rows ``rows``) and the limit
        rows ``lim``; see the module docstring. ``u_free`` (the 8 contact rows' free
        velocities) is scratch.

        Returns ``(lambda (2n + nl,), M^-1 J^T (nv, 2n + nl), solver path, iterations)``.
        """
        p = self.params
        dt, tol, reg, beta = p.dt_s, p.tolerance, p.regularization, p.baumgarte
        n, nl = len(idx), len(lim)
        n2 = 2 * n
        m = n2 + nl
        if nl:
            J = np.zeros((m, self._nv))
            if n:
                J[:n2] = Jc[rows]
            for i, r in enumerate(lim):
                J[n2 + i, self._lim_c[r >> 1]] = -1.0 if r & 1 else 1.0
        else:
            J = Jc[rows]
        MJt = Minv @ J.T
        W = J @ MJt
        cn = [phi[k] / dt if phi[k] >= 0.0 else beta * phi[k] / dt for k in idx]
        if nl:
            b = np.empty(m)
            b[:n2] = u_free[rows]
            b[1:n2:2] += cn
        else:  # u_free is scratch (a later pass recomputes it): b may be a view of it
            b = u_free[rows]
            b[1::2] += cn
        if n:
            wbar = float(W[1, 1])  # scale of the contact rows [1/kg] (first normal diagonal)
            W.ravel()[: n2 * (m + 1): m + 1] += reg * wbar + 1e-300
            utol = [10.0 * tol * wbar + 1e-12] * m  # velocity slack ~ the impulse slack
        else:
            utol = [0.0] * m
        vl = v_free.tolist() if nl else None
        for i, r in enumerate(lim):
            ri = n2 + i
            wr = float(W[ri, ri])
            W[ri, ri] = wr + (reg * wr + 1e-300)
            utol[ri] = 10.0 * tol * wr + 1e-12
            vc = vl[self._lim_c[r >> 1]]
            b[ri] = (-vc if r & 1 else vc) + cl[r]
        # 1) warm-started contact modes (limit rows start active), refined by active-set
        #    (mode) iterations
        prev = self._modes.tolist()
        bn = b[1:n2:2].tolist()
        modes = [_STICK if prev[k] == _SEP and bn[j] < 0.0 else prev[k]
                 for j, k in enumerate(idx)] + [_LACT] * nl
        lam, modes, nsolve = self._mode_solver.iterate(W, b, modes, utol)
        if lam is not None and not self._over_cap(lam, lim, n2):
            self._store(idx, lim, modes)
            return lam, MJt, "mode", nsolve
        lam, solver, iters = self._gauss_seidel(idx, lim, W, b, utol)
        return lam, MJt, solver, iters

    def _over_cap(self, lam: np.ndarray, lim: list[int], n2: int) -> bool:
        """A limit row's impulse above its cap (+ the impulse slack): the mode solve, which
        knows no caps (as the compiled kernel's), is not the solution; Gauss-Seidel with the
        box projection and the mode polish with saturated rows finish the step."""
        caps = self._caps
        if caps is None or not lim:
            return False
        tol = self.params.tolerance
        ll = lam.tolist()
        return any(ll[n2 + i] > caps[r] + tol for i, r in enumerate(lim))

    def _gauss_seidel(self, idx: tuple[int, ...], lim: list[int], W: np.ndarray, b: np.ndarray,
                      utol: list[float]) -> tuple[np.ndarray, str, int]:
        """The fallback when the warm-started mode solve fails (both paths): projected block
        Gauss-Seidel with exact local 2-d solves per contact point and the 1-d projection
        ``lambda_l = max(0, -r_l / W_ll)`` per limit row, warm-started from the previous
        impulses, then the mode iterations from the modes of its result. Returns ``(lambda
        (2n + nl,), solver path, sweeps)``."""
        p = self.params
        mu, tol = p.mu, p.tolerance
        n, nl = len(idx), len(lim)
        n2 = 2 * n
        m = n2 + nl
        pl = self._lam_prev.tolist()
        lam_gs = ([v for k in idx for v in (pl[2 * k], pl[2 * k + 1])]
                  + [pl[8 + r] for r in lim])
        Wl = W.tolist()
        bl = b.tolist()
        caps = self._caps
        cap_l = [math.inf] * nl if caps is None else [caps[r] for r in lim]
        it = 0
        for it in range(1, p.max_iterations + 1):  # noqa: B007
            delta = 0.0
            for j in range(n):
                jt, jn = 2 * j, 2 * j + 1
                rt, rn = bl[jt], bl[jn]
                Wt, Wn = Wl[jt], Wl[jn]
                for i in range(m):
                    if i != jt and i != jn:
                        li = lam_gs[i]
                        rt += Wt[i] * li
                        rn += Wn[i] * li
                lt, ln = _local_solve(Wt[jt], Wt[jn], Wn[jn], rt, rn, mu)
                delta = max(delta, abs(lt - lam_gs[jt]), abs(ln - lam_gs[jn]))
                lam_gs[jt], lam_gs[jn] = lt, ln
            for ri in range(n2, m):
                Wr = Wl[ri]
                r = bl[ri]
                for i in range(m):
                    if i != ri:
                        r += Wr[i] * lam_gs[i]
                ll = -r / Wr[ri]
                if not ll > 0.0:
                    ll = 0.0
                elif ll > cap_l[ri - n2]:
                    ll = cap_l[ri - n2]
                delta = max(delta, abs(ll - lam_gs[ri]))
                lam_gs[ri] = ll
            if delta < tol:
                break
        lam_arr = np.array(lam_gs)
        # polish: mode iterations started from the modes of the Gauss-Seidel result
        modes = _modes_of(lam_arr, W @ lam_arr + b, mu, tol, n, cap_l)
        lam, modes2, _ = self._mode_solver.iterate(W, b, modes, utol, cap_l)
        if lam is not None:
            self._store(idx, lim, modes2)
            return lam, "gs", it
        self._store(idx, lim, modes)
        return lam_arr, "gs-inexact", it

    def _store(self, idx: tuple[int, ...], lim: list[int], modes: list[int]) -> None:
        """Keep the modes of this pass's contact points ``idx`` (the next step's warm start)
        and limit rows ``lim`` (the step keeps its impulses in ``_lam_prev``)."""
        new_modes = [_SEP, _SEP, _SEP, _SEP]
        for j, k in enumerate(idx):
            new_modes[k] = modes[j]
        self._modes[:4] = new_modes
        if lim:
            lim_modes = [_LSEP] * _NLR
            n = len(idx)
            for i, r in enumerate(lim):
                lim_modes[r] = modes[n + i]
            self._modes[4:] = lim_modes
        else:
            self._modes[4:] = _NO_LIMIT_MODES

    # ------------------------------------------------------------------ run loop
    def run(self, controller: Controller, T: float, *, stop_on_fall: bool = True) -> SimLog:
        """Run ``controller(t, q, v) -> tau (6,)`` for ``T`` seconds, logging every step.

        Stops early when the simulation stops (a fall or a numerical failure;
        ``stop_on_fall``). If the controller raises, the log of the completed steps is stored
        in ``self.last_log`` before the exception propagates.
        """
        check_range("T", T, 0.0, 1e6, unit="s")
        n = int(round(T / self.params.dt_s))
        nq, nv = self.model.nq, self._nv
        ts = np.empty(n)
        qs, vs = np.empty((n, nq)), np.empty((n, nv))
        taus = np.empty((n, 6))
        fs = np.empty((n, 4, 2))
        ls = np.empty((n, _NLMAX, 2))
        cs = np.empty((n, 4), dtype=bool)
        k = 0
        stop = "completed"
        try:
            while k < n:
                if self.fallen:
                    stop = f"fallen: {self.fall_reason}"
                    if stop_on_fall:
                        break
                t, q, v = self.t, self.q, self.v
                tau = controller(t, q, v)
                res = self.step(tau)
                ts[k], qs[k], vs[k] = t, q, v
                taus[k], fs[k], cs[k] = res.tau, res.forces, res.in_contact
                ls[k] = res.limit_impulses / res.dt_s
                k += 1
                if res.fallen and stop_on_fall:
                    stop = f"fallen: {res.fall_reason}"
                    break
        except BaseException as exc:
            stop = f"controller raised {type(exc).__name__}: {exc}"
            raise
        finally:
            self.last_log = SimLog(
                t=ts[:k].copy(), q=qs[:k].copy(), v=vs[:k].copy(), tau=taus[:k].copy(),
                forces=fs[:k].copy(), in_contact=cs[:k].copy(), limit_forces=ls[:k].copy(),
                q_final=self.q.copy(), v_final=self.v.copy(), fallen=self.fallen,
                fall_reason=self.fall_reason, stop_reason=stop, fall_kind=self.fall_kind,
            )
        return self.last_log

    def __repr__(self) -> str:
        ps = ", ".join(f"{f.name}={getattr(self.params, f.name)!r}" for f in fields(SimParams))
        return (f"Simulator(t={self.t:.4f} s, fallen={self.fallen}, pushes={len(self._pushes)}, "
                f"params=SimParams({ps}))")


# ---------------------------------------------------------------------- NCP helpers
def _local_solve(a: float, c: float, dd: float, bt: float, bn: float,
                 mu: float) -> tuple[float, float]:
    """Exact solution of the 2-d Coulomb NCP of one point.

    ``u = [[a, c], [c, dd]] lambda + (bt, bn)`` with rows (tangential, normal). Enumerates
    separation, sticking, and sliding on each edge of the friction pyramid.
    """
    if bn >= 0.0:
        return 0.0, 0.0
    det = a * dd - c * c
    if det > 0.0:
        lt = (-dd * bt + c * bn) / det
        ln = (c * bt - a * bn) / det
        if ln >= 0.0 and abs(lt) <= mu * ln:
            return lt, ln
    best = None
    for s in (1.0, -1.0):
        den = dd + s * mu * c
        if den <= 0.0:
            continue
        ln = -bn / den
        ut = (a * s * mu + c) * ln + bt
        if s * ut <= 0.0:
            return s * mu * ln, ln
        if best is None:
            best = (s * mu * ln, ln)
    if best is not None:
        return best
    return 0.0, max(0.0, -bn / dd) if dd > 0.0 else 0.0


class _ModeSolver:
    """Exact NCP impulses for fixed modes, and the active-set iterations on the modes.

    A mode tuple lists the contact points (modes ``_SEP`` .. ``_SLIDE_NEG``, two rows each:
    tangential, normal) and then the limit rows (``_LSEP`` / ``_LACT``, one row each). For a
    mode per entry, the NCP reduces to linear equations: stick fixes ``u = 0`` with both
    impulses free, slide fixes ``u_n = 0`` with ``lambda_t = +-mu lambda_n`` (one free impulse),
    separate fixes ``lambda = 0``; an active limit row fixes ``u_l = 0`` with its impulse free,
    an inactive one ``lambda_l = 0``. With the generator ``lambda = G x`` of the free impulses
    and the rows E of the fixed velocities, ``E (W G x + b) = 0``. G and E depend on the modes
    (and mu) only, so they are built once per mode tuple and cached; when every point sticks
    and every limit row is active, the system is ``W lambda = -b`` itself (W symmetric positive
    definite: Cholesky).

    Args:
        mu: friction coefficient. tol: impulse slack of the NCP checks [N s]. max_solves: mode
            solves before :meth:`iterate` gives up.
    """

    def __init__(self, mu: float, tol: float, max_solves: int = 16) -> None:
        self.mu, self.tol, self.max_solves = mu, tol, max_solves
        self._systems: dict[tuple[int, ...], tuple[np.ndarray | None, np.ndarray | None]] = {}

    def _system(self, modes: tuple[int, ...]) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``(G, E)`` of ``modes``; ``(None, None)`` when every row is an equation."""
        sys_ = self._systems.get(modes)
        if sys_ is not None:
            return sys_
        if all(mk == _STICK or mk == _LACT for mk in modes):
            sys_ = (None, None)  # (no saturated row: its impulse is fixed, not free)
        else:
            eq_rows: list[int] = []
            gcols: list[tuple[int, float | None]] = []  # (row of lambda_n or t, friction slope)
            row = 0
            for mk in modes:
                if mk >= _LSEP:  # a limit row
                    if mk == _LACT:
                        gcols.append((row, None))
                        eq_rows.append(row)
                    row += 1
                    continue
                jt, jn = row, row + 1
                if mk == _STICK:
                    gcols.append((jt, None))
                    gcols.append((jn, None))
                    eq_rows += [jt, jn]
                elif mk in (_SLIDE_POS, _SLIDE_NEG):
                    gcols.append((jn, self.mu if mk == _SLIDE_POS else -self.mu))
                    eq_rows.append(jn)
                row += 2
            G = np.zeros((row, len(gcols)))
            for ci, (r, slope) in enumerate(gcols):
                G[r, ci] = 1.0
                if slope is not None:
                    G[r - 1, ci] = slope
            sys_ = (G, np.array(eq_rows, dtype=np.intp))
        self._systems[modes] = sys_
        return sys_

    @staticmethod
    def solve(W: np.ndarray, b: np.ndarray, G: np.ndarray | None, E: np.ndarray | None,
              g0: np.ndarray | None = None) -> np.ndarray | None:
        """Impulses of the mode system ``(G, E)`` (``lambda = G x + g0``; ``g0``: the fixed
        impulses of saturated limit rows, None: none): one linear solve; None if singular."""
        lapack = _lapack()
        if G is None:
            _, x, info = lapack.dposv(W, -b)
            return x if info == 0 else None
        if g0 is not None:
            b = b + W @ g0
        if not len(E):  # every row separates or is saturated
            return np.zeros(len(b)) if g0 is None else g0.copy()
        _, _, x, info = lapack.dgesv((W @ G)[E], -b[E])
        if info != 0:
            return None
        return G @ x if g0 is None else G @ x + g0

    def iterate(self, W: np.ndarray, b: np.ndarray, modes: list[int], utol: Sequence[float],
                caps: Sequence[float] | None = None
                ) -> tuple[np.ndarray | None, list[int], int]:
        """Active-set iterations on the modes (primal-dual active-set style).

        Solve for the current modes; if an NCP condition fails, switch the offending entries
        (negative normal impulse -> separate; penetrating separated point -> stick; stick
        outside the cone -> slide on that edge; slide whose velocity does not oppose the
        friction -> stick; active limit row with a negative impulse -> inactive; inactive limit
        row whose velocity violates it -> active) and repeat. Switching all of them at once can
        cycle (a heel toggling between stick and separate while a limit row settles); when the
        switched modes were already visited, from then on only the first offending entry
        switches (Murty's least-index rule, finite for the LCP part; :func:`_single_switch`).
        ``utol``: the velocity slack of each row. ``caps``: per limit row the cap of its impulse
        (``governor_effort_cap``; None: uncapped): an active row above its cap saturates
        (``_LSAT``: lambda = cap, its velocity free but not above the bound), a saturated row
        whose velocity satisfies the bound with room becomes active. Returns ``(lambda, modes,
        number of solves)`` or ``(None, modes, n)``.

        The mode solve makes the mode's equalities hold exactly (stick: u = 0; slide: u_n = 0,
        lambda_t = +-mu lambda_n; separate: lambda = 0; limit row: u_l = 0 or lambda_l = 0),
        so when no entry needs a switch, every remaining NCP inequality has been checked and
        ``lambda`` solves the NCP. The velocities ``u`` are needed only by separated and
        sliding entries, so a solve where every row is an equation does not compute them.
        """
        mu, tol, max_solves = self.mu, self.tol, self.max_solves
        modes = list(modes)
        seen = None  # the modes visited (from the first switch on)
        single = False
        nc = len(modes) - (0 if caps is None else len(caps))  # entries before the limit rows
        m = len(b)
        for ns in range(1, max_solves + 1):
            G, E = self._system(tuple(modes))
            g0 = None
            if caps is not None and _LSAT in modes:
                g0 = np.zeros(m)
                for i, mk in enumerate(modes[nc:]):
                    if mk == _LSAT:
                        g0[m - len(caps) + i] = caps[i]
            lam = self.solve(W, b, G, E, g0)
            if lam is None:
                return None, modes, ns
            u = (W @ lam + b).tolist() if G is not None else None
            ll = lam.tolist()
            switches: list[tuple[int, int]] = []
            row = 0
            for j, mk in enumerate(modes):
                new = mk
                if mk >= _LSEP:  # a limit row
                    if mk == _LSEP:
                        if u[row] < -utol[row]:
                            new = _LACT
                    elif mk == _LSAT:
                        if u[row] > utol[row]:
                            new = _LACT
                    elif ll[row] < -tol:
                        new = _LSEP
                    elif caps is not None and ll[row] > caps[j - nc] + tol:
                        new = _LSAT
                    row += 1
                else:
                    jt, jn = row, row + 1
                    lt, ln = ll[jt], ll[jn]
                    if mk == _SEP:
                        if u[jn] < -utol[jn]:
                            new = _STICK
                    elif ln < -tol:
                        new = _SEP
                    elif mk == _STICK:
                        if abs(lt) > mu * ln + tol:
                            new = _SLIDE_POS if lt > 0.0 else _SLIDE_NEG
                    elif mk == _SLIDE_POS:
                        if u[jt] > utol[jt]:
                            new = _STICK
                    elif u[jt] < -utol[jt]:
                        new = _STICK
                    row += 2
                if new != mk:
                    switches.append((j, new))
            if not switches:
                return lam, modes, ns
            if seen is None:
                seen = {tuple(modes)}
            if not single:
                trial = list(modes)
                for j, new in switches:
                    trial[j] = new
                if tuple(trial) in seen:
                    single = True
                else:
                    modes = trial
            if single:
                modes = _single_switch(modes, switches, ll, seen)
            seen.add(tuple(modes))
        return None, modes, max_solves


def _single_switch(modes: list[int], switches: list[tuple[int, int]], ll: list[float],
                   seen: set[tuple[int, ...]]) -> list[int]:
    """One switch of :meth:`_ModeSolver.iterate` in its least-index phase: the first offending
    entry whose switch leads to modes not yet visited. A sticking point with a negative normal
    impulse whose separation was already tried (it penetrated) slides instead, in the sense of
    its sticking friction impulse ``ll[2 j]`` (contacts come first: entry j has rows 2j, 2j+1).
    If every switch revisits, the first one is taken."""
    for j, new in switches:
        options = [new]
        if modes[j] == _STICK and new == _SEP:
            options.append(_SLIDE_POS if ll[2 * j] > 0.0 else _SLIDE_NEG)
        for o in options:
            trial = list(modes)
            trial[j] = o
            if tuple(trial) not in seen:
                return trial
    trial = list(modes)
    trial[switches[0][0]] = switches[0][1]
    return trial


def _modes_of(lam: np.ndarray, u: np.ndarray, mu: float, tol: float, n: int,
              caps: Sequence[float] | None = None) -> list[int]:
    """The modes of impulses ``lam`` with row velocities ``u``: ``n`` contact points, then the
    limit rows (saturated at their ``caps``, if given)."""
    ll, uu = lam.tolist(), u.tolist()
    modes = []
    for j in range(n):
        lt, ln = ll[2 * j], ll[2 * j + 1]
        if ln <= tol:
            modes.append(_SEP)
        elif abs(lt) < mu * ln * (1.0 - 1e-9) - tol:
            modes.append(_STICK)
        else:
            modes.append(_SLIDE_POS if lt > 0.0 or (lt == 0.0 and uu[2 * j] < 0.0)
                         else _SLIDE_NEG)
    if caps is None:
        modes += [_LACT if x > tol else _LSEP for x in ll[2 * n:]]
    else:
        modes += [_LSAT if x >= c - tol else _LACT if x > tol else _LSEP
                  for x, c in zip(ll[2 * n:], caps, strict=True)]
    return modes


# ---------------------------------------------------------------------- compiled kernel
def _kernel_workspace(p: SimParams, model: pin.Model, contact_fids: Sequence[int],
                      lim_c: Sequence[int], lo: Sequence[float], hi: Sequence[float],
                      vmax: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The float64 workspace and int64 meta array of :mod:`pinwalk.multibody._sim_kernel`.

    The workspace holds the parameters (enum P_* of the kernel), then v_free (nv), phi (4), the
    limit rows' biases c_l (12), the per-row velocity slack (20), b (20), W (20 x 20), M^-1 J^T
    (nv x 20) - the last four packed for the pass's m candidate rows, (m,), (m,), (m, m),
    (nv, m) - the warm-start impulses (8 contact + 12 limit), the contact Jacobian rows (8 x nv)
    and the limits (q_min, q_max, v_max: 6 each; +-inf where switched off), then the limit
    rows' impulse caps (12; +inf: uncapped; :meth:`Simulator._set_caps`). Meta holds nv, the
    workspace size, the number of limited joints, the offsets, the velocity index of each
    limited joint (6 slots), then the support mask (4 x nv): 1 where joint velocity c moves
    contact point k (the columns of its frame Jacobian).
    """
    nv = model.nv
    par = (p.dt_s, p.mu, p.contact_gap_m, p.baumgarte, p.regularization, p.tolerance,
           p.fall_max_speed, p.fall_penetration_m, p.fall_pelvis_height_m,
           p.fall_body_clearance_m, float(p.max_mode_solves))
    # par, v_free, phi, c_l, utol, b, W, MJt, lam, Jc, limits, caps
    sizes = (len(par), nv, 4, _NLR, _NROW, _NROW, _NROW * _NROW, _NROW * nv, _NROW, 8 * nv,
             3 * _NLMAX, _NLR)
    offsets = np.cumsum((0, *sizes))
    mask = np.zeros((4, nv), dtype=np.int64)
    for k, fid in enumerate(contact_fids):
        for j in model.supports[model.frames[fid].parentJoint]:
            if j > 0:  # joint 0 is the universe
                jm = model.joints[j]
                mask[k, jm.idx_v: jm.idx_v + jm.nv] = 1
    nl = len(lim_c)
    if nl > _NLMAX:
        raise ParameterError(f"{nl} limited joints; the kernel holds at most {_NLMAX}")
    lidx = [*lim_c, *([0] * (_NLMAX - nl))]
    meta = np.array([nv, offsets[-1], nl, *offsets[:-1], *lidx, *mask.ravel()], dtype=np.int64)
    ws = np.zeros(int(offsets[-1]))
    ws[: len(par)] = par
    pad = [0.0] * (_NLMAX - nl)
    ws[offsets[-3]: offsets[-2]] = [*lo, *pad, *hi, *pad, *vmax, *pad]
    ws[offsets[-2]:] = math.inf  # the limit rows' impulse caps: none
    return ws, meta
