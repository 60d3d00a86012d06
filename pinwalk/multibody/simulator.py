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

5. ``v+ = v_free + M^-1 J^T lambda``; ``q+ = q + dt v+`` (exact ``integrate`` for this model,
   whose nine joints are all scalar: PX, PZ and RY).

Contact solver (why not Pinocchio's ``ADMMConstraintSolver``): at most 4 points x 2 dimensions,
so the exact planar NCP is tiny. We solve it in 2-d directly:

- *mode solve* (an active-set step): given a contact mode per point (separate / stick / slide
  forward / slide backward), the NCP reduces to one linear system (<= 8 x 8, LAPACK ``dposv`` /
  ``dgesv``), whose solution is accepted only if it satisfies every NCP condition. The mode is
  warm-started from the previous step, so steady standing, rolling and sliding cost one
  solve per step and give the *exact* NCP solution (to round-off). The structure of a mode's
  system (which impulses are free, which velocity rows are equations) depends on the mode
  only, so it is built once per mode and cached.
- if the guess fails (impact, lift-off, stick-slip transition): projected block Gauss-Seidel
  with the exact 2-d local solve per point (enumerating separate / stick / slide+ / slide-),
  warm-started, then a mode solve "polishes" the result to the exact solution.

A tiny Tikhonov term ``eps = regularization * mean(diag W)`` makes ``W`` positive definite: with
two points per flat foot the two tangential rows of a foot are identical, so ``W`` is singular
and the heel/toe split of the friction impulse is otherwise indeterminate (regularisation picks
the least-norm, equal split; the residual velocity is ``eps |lambda|`` ~ 1e-10 m/s). Compared to
the 3-d ADMM route of Pinocchio 4 (shared notes §10: degenerate lateral rows, 34 iterations,
~20 us per solve), this is exact, branch-for-branch deterministic, and cheaper. Everything is
plain floating-point arithmetic in a fixed order, so the same inputs give bit-identical outputs.

Numerics: the Pinocchio pass runs in Python; steps 2-5 after it (the contact Jacobians from
the joint Jacobians, W, the warm-started mode solve, v+, q+ and a screen of the fall
conditions) are a few hundred floating-point loops that NumPy would spend ~25 us of call
overhead on. They run in the C extension :mod:`pinwalk.multibody._sim_kernel` (``pinwalk/multibody/_sim_kernel.c``,
built by ``pip install``), or, if it is not built or ``SimParams.kernel = "numpy"``, in
:meth:`Simulator._step_numpy` - the readable reference of the same steps
(``tests/test_sim_kernel.py`` compares them). The rare Gauss-Seidel fallback is Python on both
paths (in a walk every step is a mode solve).

Falls (``sim.fallen`` + ``sim.fall_reason``; :meth:`Simulator.step` then refuses to integrate):
pelvis below a height, a non-foot body point (knee, pelvis, shoulder, head top) near the
ground, a contact point penetrating beyond a bound, or a non-finite / blown-up state.

Sign convention: contact impulses/forces are reported in the world frame as ``(f_x, f_z)``
(x forward, z up) on the robot.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from pinwalk.errors import ParameterError, check_choice, check_range
from pinwalk.multibody.model import ACTUATED_JOINTS, CONTACT_POINTS, Robot

try:  # the compiled step numerics (setup.py builds them; optional: NumPy does the same)
    from pinwalk.multibody import _sim_kernel
except ImportError:  # pragma: no cover - depends on the build
    _sim_kernel = None

__all__ = ["Push", "SimLog", "SimParams", "Simulator", "StepResult"]

_LWA = pin.LOCAL_WORLD_ALIGNED
_WORLD = pin.Convention.WORLD
#: Body points checked for "a non-foot body touches the ground".
BODY_CHECK_FRAMES = ("left_knee", "right_knee", "pelvis", "shoulder", "head_top")
KERNELS = ("auto", "compiled", "numpy")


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
    return sets


_CANDIDATES = _candidate_sets()
#: candidate pattern (4 bools) of each bit mask of the compiled kernel (bit k: point k)
_ACT_MASKS = tuple(tuple(bool(m >> k & 1) for k in range(4)) for m in range(16))
#: solver path of each kernel status (2: the mode solve failed, finished in Python)
_STATUS_SOLVER = ("none", "mode", None)
# meta entries holding workspace offsets (enum M_OVF.. M_OLAM in pinwalk/multibody/_sim_kernel.c)
_M_OVF, _M_OPHI, _M_OUTOL, _M_OB, _M_OW, _M_OMJT, _M_OLAM = range(3, 10)

# contact modes of one point
_SEP, _STICK, _SLIDE_POS, _SLIDE_NEG = 0, 1, 2, 3  # slide+: lambda_t = +mu lambda_n (u_t <= 0)


@dataclass(frozen=True)
class SimParams:
    """Simulator parameters (SI units).

    Attributes:
        dt_s: time step [s]; 1e-3 default, 5e-4 allowed (any value in (0, 0.01]).
        mu: Coulomb friction coefficient [-] (> 0).
        contact_gap_m: a heel/toe point closer than this to the ground is a contact candidate [m].
        baumgarte: fraction of a penetration depth removed per step, in (0, 1] [-].
        regularization: Tikhonov term on the Delassus matrix, relative to its mean diagonal [-].
        max_iterations: maximum Gauss-Seidel sweeps of the fallback contact solver.
        tolerance: Gauss-Seidel convergence threshold on the impulse change [N s]; also the
            slack accepted when checking the NCP conditions.
        clip_torques: clip actuated torques to the URDF effort limits (the applied torques are
            reported in :class:`StepResult`).
        fall_pelvis_height_m: fall if the pelvis (hip joint centre) drops below this [m].
        fall_body_clearance_m: fall if a knee, the pelvis, shoulder or head top comes closer than
            this to the ground [m].
        fall_penetration_m: fall if a contact point penetrates deeper than this [m].
        fall_max_speed: fall ("blow-up") if any |v_i| exceeds this [m/s or rad/s].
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
    max_iterations: int = 200
    tolerance: float = 1e-10
    clip_torques: bool = True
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
        check_range("max_iterations", self.max_iterations, 1, 100000)
        check_range("tolerance", self.tolerance, 0.0, 1.0, lo_open=True, unit="N s")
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
        fallen: the robot is in a fallen state (the step was refused or ended in a fall).
        fall_reason: why, or None.
        impulses: (4, 2) contact impulses (lambda_x, lambda_z) [N s], rows in
            :data:`CONTACT_POINTS` order.
        positions: (4, 3) world positions of the contact points at the start of the step [m].
        active_mask: (4,) candidate points (within the gap) of this step.
        tau: (6,) applied actuated torques [N m] (after clipping), :data:`ACTUATED_JOINTS` order.
        solver: "none" (no candidate), "mode" (warm-started exact mode solve), "gs" (Gauss-Seidel
            + polish) or "gs-inexact" (Gauss-Seidel result not polished to the exact NCP).
        iterations: mode solves ("mode") or Gauss-Seidel sweeps ("gs").

    Derived (properties): ``forces`` (4, 2) = impulses / dt [N] (mean force over the step),
    ``points`` (4, 2) world (x, z), ``active`` and ``in_contact`` (4,) bool arrays,
    ``total_force``, ``cop_x``; ``force(name)`` by point name.
    """

    t_s: float
    dt_s: float
    fallen: bool
    fall_reason: str | None
    impulses: np.ndarray
    positions: np.ndarray
    active_mask: tuple[bool, ...]
    tau: np.ndarray
    solver: str = "none"
    iterations: int = 0
    _forces: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def forces(self) -> np.ndarray:
        """(4, 2) contact forces (f_x, f_z) [N] = impulses / dt (computed once, read-only)."""
        f = self._forces
        if f is None:
            f = self._forces = self.impulses / self.dt_s
            f.flags.writeable = False
        return f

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
        """CoP on the ground z = 0 [m]: ``sum(x_i f_zi - z_i f_xi) / sum(f_zi)``; NaN if no load."""
        num = fz = 0.0
        for (fx, fzi), (px, _, pz) in zip(self.forces.tolist(), self.positions.tolist(),
                                          strict=True):
            num += px * fzi - pz * fx
            fz += fzi
        if fz <= 0.0:
            return math.nan
        return num / fz


@dataclass
class SimLog:
    """Signals of a :meth:`Simulator.run`, one row per completed step.

    ``q``/``v`` are the states at the *start* of each step (time ``t``); the state after the last
    step is ``q_final``/``v_final``. The log is kept when the run stops early (fall or an
    exception in the controller); ``stop_reason`` says why.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    forces: np.ndarray
    in_contact: np.ndarray
    q_final: np.ndarray
    v_final: np.ndarray
    fallen: bool
    fall_reason: str | None
    stop_reason: str
    contact_points: tuple[str, ...] = CONTACT_POINTS

    def __len__(self) -> int:
        return len(self.t)

    def as_dict(self) -> dict[str, np.ndarray]:
        """Arrays for ``np.savez`` (strings as 0-d arrays)."""
        d = {k: np.asarray(v) for k, v in asdict(self).items() if k != "contact_points"}
        d["contact_points"] = np.array(self.contact_points)
        d["fall_reason"] = np.array(self.fall_reason or "")
        return d


Controller = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


class Simulator:
    """Fixed-step contact simulator of a :class:`~pinwalk.multibody.model.Robot` on flat ground z = 0.

    Args:
        robot: the robot (its ``model`` is used read-only; the simulator has its own ``Data``).
        dt: shorthand for ``params.dt_s`` [s] (overrides it when given).
        mu: shorthand for ``params.mu`` [-] (overrides it when given).
        params: :class:`SimParams`; defaults documented there.
        pushes: scheduled external :class:`Push` wrenches.
        q0, v0: initial state (default: ``robot.q_standing`` at rest).

    ``kernel`` is the path of the step numerics in use: "compiled" or "numpy"
    (:attr:`SimParams.kernel` resolved).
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
        # live views of the frame positions in self.data (pinocchio returns references into
        # data.oMf): refreshed by the one updateFramePlacements of each step
        oMf = self.data.oMf
        self._contact_pos = [oMf[fid].translation for fid in self._contact_fids]
        self._body_pos = [oMf[fid].translation for fid in body_fids]
        self._pelvis_pos = oMf[robot.frame_id("pelvis")].translation
        self._frame_pos = (*self._contact_pos, self._pelvis_pos, *self._body_pos)
        self._mode_solver = _ModeSolver(self.params.mu, self.params.tolerance)
        if self.params.kernel == "compiled" and _sim_kernel is None:
            raise ParameterError("SimParams.kernel = 'compiled' but the extension "
                                 "pinwalk.multibody._sim_kernel is not built (reinstall with a C "
                                 "compiler: pip install -e .); allowed: 'auto', 'numpy'")
        self.kernel = ("numpy" if self.params.kernel == "numpy" or _sim_kernel is None
                       else "compiled")
        self._ws, self._meta = _kernel_workspace(self.params, model, self._contact_fids)
        o = self._meta
        self._ws_vfree = self._ws[o[_M_OVF]: o[_M_OVF] + self._nv]
        self._ws_phi = self._ws[o[_M_OPHI]: o[_M_OPHI] + 4]
        # warm start of the contact solve, shared by both paths: per point the contact mode of
        # the last step, and its impulses (8,)
        self._modes = np.zeros(4, dtype=np.int64)
        self._lam_prev = self._ws[o[_M_OLAM]: o[_M_OLAM] + 8]
        av = robot.actuated_v
        contiguous = bool(np.all(np.diff(av) == 1))
        self._act = slice(int(av[0]), int(av[-1]) + 1) if contiguous else av
        self._tau_max = robot.tau_max.copy()
        self._neg_tau_max = -self._tau_max
        self._tau_full = np.zeros(self._nv)
        self._Jc = np.zeros((8, self._nv))
        self._pushes: list[Push] = []
        for push in pushes:
            self.add_push(push)
        self.reset(q0, v0)

    # ------------------------------------------------------------------ state
    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None,
              t: float = 0.0) -> None:
        """Set the state (default ``robot.q_standing`` at rest) and clear the fall flag."""
        r = self.robot
        self.q = np.array(r.q_standing if q is None else q, dtype=float)
        self.v = np.zeros(self._nv) if v is None else np.array(v, dtype=float)
        if self.q.shape != (r.nq,) or self.v.shape != (r.nv,):
            raise ParameterError(f"q must have shape ({r.nq},) and v ({r.nv},), got "
                                 f"{self.q.shape} and {self.v.shape}")
        self.t = float(t)
        self.step_count = 0
        self.fallen = False
        self.fall_reason: str | None = None
        self._modes[:] = _SEP
        self._lam_prev[:] = 0.0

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
            :class:`StepResult`. If the robot has already fallen, nothing is integrated and the
            result has ``fallen=True`` (the simulation never continues in a fallen state).
        """
        p = self.params
        dt = p.dt_s
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (6,):
            raise ParameterError(f"tau must have shape (6,) for joints {ACTUATED_JOINTS}, got "
                                 f"{tau.shape}")
        if p.clip_torques:
            tau = np.minimum(np.maximum(tau, self._neg_tau_max), self._tau_max)
        if self.fallen:
            return self._result_fallen(tau)
        m, d, q, v = self.model, self.data, self.q, self.v
        tf = self._tau_full
        tf[self._act] = tau
        # --- one Pinocchio pass: kinematics + free acceleration (ABA), M^-1, joint Jacobians
        a_free = pin.aba(m, d, q, v, tf, _WORLD)  # WORLD convention: needed by computeMinverse
        Minv = pin.computeMinverse(m, d)
        J = pin.computeJointJacobians(m, d)
        pin.updateFramePlacements(m, d)  # refreshes the views self._contact_pos, _body_pos
        gen = self._generalized_wrench(f_ext) if self._pushes or f_ext else None
        # --- steps 2-5 of the module docstring
        if self.kernel == "compiled":
            act, lam, P, phi, solver, iters = self._step_compiled(q, v, a_free, Minv, J, gen)
        else:
            act, lam, P, phi, solver, iters = self._step_numpy(q, v, a_free, Minv, gen)
        self.t += dt
        self.step_count += 1
        reason = self._check_fall(self.v, phi)
        if reason is not None:
            self.fallen, self.fall_reason = True, reason
        return StepResult(self.t, dt, self.fallen, self.fall_reason, lam.reshape(4, 2), P, act,
                          tau, solver, iters)

    def _step_numpy(self, q: np.ndarray, v: np.ndarray, a_free: np.ndarray, Minv: np.ndarray,
                    gen: np.ndarray | None):
        """Steps 2-5 with NumPy (the reference of :mod:`pinwalk.multibody._sim_kernel`, and its stand-in
        when the extension is not built): sets ``q``, ``v`` and the warm start; returns
        ``(candidates, lambda (8,), positions (4, 3), phi, solver path, iterations)``."""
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
        solver, iters = "none", 0
        lam = np.zeros(8)
        if True in act:
            idx, rows = _CANDIDATES[act]
            lam_a, MJt, solver, iters = self._solve_contacts(idx, rows, Jc, Minv, u_free, phi)
            v_new = v_free + MJt @ lam_a
            lam[rows] = lam_a
        else:
            self._modes[:] = _SEP
            v_new = v_free
        self._lam_prev[:] = lam
        self.q, self.v = q + dt * v_new, v_new
        return act, lam, P, phi, solver, iters

    def _step_compiled(self, q: np.ndarray, v: np.ndarray, a_free: np.ndarray,
                       Minv: np.ndarray, J: np.ndarray, gen: np.ndarray | None):
        """Steps 2-5 in :mod:`pinwalk.multibody._sim_kernel`; when its mode solve fails, the step is
        finished here by the Gauss-Seidel fallback on the kernel's W and b. Same effects and
        result as :meth:`_step_numpy`; ``phi`` is None when the kernel's fall screen is clear."""
        nv = self._nv
        q_new, v_new, lam, P = np.empty(nv), np.empty(nv), np.empty(8), np.empty((4, 3))
        try:
            bits, status, iters, suspect = _sim_kernel.step(
                self._ws, self._meta, q, v, a_free, Minv, J, gen, self._modes, q_new, v_new,
                lam, P, *self._frame_pos)
        except TypeError as e:
            raise ParameterError(f"{e}: Simulator.q and .v must be float64 numpy arrays of "
                                 f"shape ({nv},)") from None
        act = _ACT_MASKS[bits]
        solver = _STATUS_SOLVER[status]
        if status == 2:  # the mode solve failed: Gauss-Seidel + polish on the kernel's W, b
            idx, rows = _CANDIDATES[act]
            n2 = 2 * len(idx)
            ws, o = self._ws, self._meta
            W = ws[o[_M_OW]: o[_M_OW] + n2 * n2].reshape(n2, n2)
            b = ws[o[_M_OB]: o[_M_OB] + n2]
            MJt = ws[o[_M_OMJT]: o[_M_OMJT] + nv * n2].reshape(nv, n2)
            lam_a, solver, iters = self._gauss_seidel(idx, W, b, float(ws[o[_M_OUTOL]]))
            v_new = self._ws_vfree + MJt @ lam_a
            lam[rows] = lam_a
            self._lam_prev[:] = lam
            q_new = q + self.params.dt_s * v_new
            suspect = True
        self.q, self.v = q_new, v_new
        return act, lam, P, (self._ws_phi.tolist() if suspect else None), solver, iters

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
                          np.zeros((4, 3)), (False,) * 4, tau)

    def _check_fall(self, v: np.ndarray, phi: list[float] | None) -> str | None:
        """Fall reasons, evaluated on the new velocity and the step-start kinematics.
        ``phi`` None: the compiled kernel screened these conditions and none holds."""
        if phi is None:
            return None
        p = self.params
        vl = v.tolist()
        vmax = max(max(vl), -min(vl))  # = max |v_i| for finite v (NaN: the sum check below)
        if not (vmax <= p.fall_max_speed and math.isfinite(sum(vl))):
            vmax = float(abs(v).max())  # NaN-propagating, as reported
            if not math.isfinite(vmax):
                return f"non-finite state at t = {self.t:.4f} s"
            if vmax > p.fall_max_speed:
                return f"blow-up: |v| = {vmax:.3g} > {p.fall_max_speed:g} at t = {self.t:.4f} s"
        dmin = min(phi)
        if dmin < -p.fall_penetration_m:
            k = phi.index(dmin)
            return (f"{CONTACT_POINTS[k]} penetrates {-dmin * 1e3:.1f} mm > "
                    f"{p.fall_penetration_m * 1e3:.1f} mm at t = {self.t:.4f} s")
        zp = float(self._pelvis_pos[2])
        if zp < p.fall_pelvis_height_m:
            return (f"pelvis height {zp:.3f} m < {p.fall_pelvis_height_m:.3f} m at "
                    f"t = {self.t:.4f} s")
        clearance = p.fall_body_clearance_m
        for pos in self._body_pos:
            if pos[2] < clearance:
                break
        else:
            return None
        for name, pos in zip(BODY_CHECK_FRAMES, self._body_pos, strict=True):
            z = float(pos[2])
            if z < clearance:
                return f"{name} touched the ground (z = {z:.3f} m) at t = {self.t:.4f} s"
        return None

    # ------------------------------------------------------------------ contact NCP
    def _solve_contacts(self, idx: tuple[int, ...], rows: slice | list[int], Jc: np.ndarray,
                        Minv: np.ndarray, u_free: np.ndarray, phi: list[float]
                        ) -> tuple[np.ndarray, np.ndarray, str, int]:
        """Solve the planar Coulomb NCP for the active points ``idx`` (contact rows ``rows``);
        see the module docstring. ``u_free`` is scratch: its active rows become ``b``.

        Returns ``(lambda (2n,), M^-1 J^T (nv, 2n), solver path, iterations)``.
        """
        p = self.params
        dt, tol = p.dt_s, p.tolerance
        n = len(idx)
        J = Jc[rows]
        b = u_free[rows]  # a view for contiguous rows (u_free is not needed afterwards)
        MJt = Minv @ J.T
        W = J @ MJt
        wbar = float(W[1, 1])  # scale of the Delassus matrix [1/kg] (first normal diagonal)
        W.ravel()[:: 2 * n + 1] += p.regularization * wbar + 1e-300
        beta = p.baumgarte
        cn = [phi[k] / dt if phi[k] >= 0.0 else beta * phi[k] / dt for k in idx]
        b[1::2] += cn
        utol = 10.0 * tol * wbar + 1e-12  # velocity slack matching the impulse slack
        # 1) warm-started contact modes, refined by active-set (mode) iterations
        prev = self._modes.tolist()
        bn = b[1::2].tolist()
        modes = [_STICK if prev[k] == _SEP and bn[j] < 0.0 else prev[k]
                 for j, k in enumerate(idx)]
        lam, modes, nsolve = self._mode_solver.iterate(W, b, modes, utol)
        if lam is not None:
            self._store(idx, modes)
            return lam, MJt, "mode", nsolve
        lam, solver, iters = self._gauss_seidel(idx, W, b, utol)
        return lam, MJt, solver, iters

    def _gauss_seidel(self, idx: tuple[int, ...], W: np.ndarray, b: np.ndarray, utol: float
                      ) -> tuple[np.ndarray, str, int]:
        """The fallback when the warm-started mode solve fails (both paths): projected block
        Gauss-Seidel with exact local 2-d solves, warm-started from the previous impulses, then
        the mode iterations from the modes of its result. Returns ``(lambda (2n,), solver
        path, sweeps)``."""
        p = self.params
        mu, tol = p.mu, p.tolerance
        n = len(idx)
        pl = self._lam_prev.tolist()
        lam_gs = [v for k in idx for v in (pl[2 * k], pl[2 * k + 1])]
        Wl = W.tolist()
        bl = b.tolist()
        it = 0
        for it in range(1, p.max_iterations + 1):  # noqa: B007
            delta = 0.0
            for j in range(n):
                jt, jn = 2 * j, 2 * j + 1
                rt, rn = bl[jt], bl[jn]
                Wt, Wn = Wl[jt], Wl[jn]
                for i in range(2 * n):
                    if i != jt and i != jn:
                        li = lam_gs[i]
                        rt += Wt[i] * li
                        rn += Wn[i] * li
                lt, ln = _local_solve(Wt[jt], Wt[jn], Wn[jn], rt, rn, mu)
                delta = max(delta, abs(lt - lam_gs[jt]), abs(ln - lam_gs[jn]))
                lam_gs[jt], lam_gs[jn] = lt, ln
            if delta < tol:
                break
        lam_arr = np.array(lam_gs)
        # polish: mode iterations started from the modes of the Gauss-Seidel result
        modes = _modes_of(lam_arr, W @ lam_arr + b, mu, tol)
        lam, modes2, _ = self._mode_solver.iterate(W, b, modes, utol)
        if lam is not None:
            self._store(idx, modes2)
            return lam, "gs", it
        self._store(idx, modes)
        return lam_arr, "gs-inexact", it

    def _store(self, idx: tuple[int, ...], modes: list[int]) -> None:
        """Keep the modes of this step's points ``idx`` as the next step's warm start (the
        step keeps its impulses in ``_lam_prev``)."""
        new_modes = [_SEP, _SEP, _SEP, _SEP]
        for j, k in enumerate(idx):
            new_modes[k] = modes[j]
        self._modes[:] = new_modes

    # ------------------------------------------------------------------ run loop
    def run(self, controller: Controller, T: float, *, stop_on_fall: bool = True) -> SimLog:
        """Run ``controller(t, q, v) -> tau (6,)`` for ``T`` seconds, logging every step.

        Stops early when the robot falls (``stop_on_fall``). If the controller raises, the log
        of the completed steps is stored in ``self.last_log`` before the exception propagates.
        """
        check_range("T", T, 0.0, 1e6, unit="s")
        n = int(round(T / self.params.dt_s))
        nq, nv = self.model.nq, self._nv
        ts = np.empty(n)
        qs, vs = np.empty((n, nq)), np.empty((n, nv))
        taus = np.empty((n, 6))
        fs = np.empty((n, 4, 2))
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
                forces=fs[:k].copy(), in_contact=cs[:k].copy(), q_final=self.q.copy(),
                v_final=self.v.copy(), fallen=self.fallen, fall_reason=self.fall_reason,
                stop_reason=stop,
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
    """Exact NCP impulses for fixed contact modes, and the active-set iterations on the modes.

    For a mode per point, the NCP reduces to linear equations: stick fixes ``u = 0`` with both
    impulses free, slide fixes ``u_n = 0`` with ``lambda_t = +-mu lambda_n`` (one free impulse),
    separate fixes ``lambda = 0``. With the generator ``lambda = G x`` of the free impulses and
    the rows E of the fixed velocities, ``E (W G x + b) = 0``. G and E depend on the modes (and
    mu) only, so they are built once per mode tuple and cached; when every point sticks, the
    system is ``W lambda = -b`` itself (W symmetric positive definite: Cholesky).

    Args:
        mu: friction coefficient. tol: impulse slack of the NCP checks [N s].
    """

    def __init__(self, mu: float, tol: float) -> None:
        self.mu, self.tol = mu, tol
        self._systems: dict[tuple[int, ...], tuple[np.ndarray | None, np.ndarray | None]] = {}

    def _system(self, modes: tuple[int, ...]) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``(G, E)`` of ``modes``; ``(None, None)`` when every point sticks."""
        sys_ = self._systems.get(modes)
        if sys_ is not None:
            return sys_
        if all(mk == _STICK for mk in modes):
            sys_ = (None, None)
        else:
            eq_rows: list[int] = []
            gcols: list[tuple[int, float | None]] = []  # (row of lambda_n or t, friction slope)
            for j, mk in enumerate(modes):
                jt, jn = 2 * j, 2 * j + 1
                if mk == _STICK:
                    gcols.append((jt, None))
                    gcols.append((jn, None))
                    eq_rows += [jt, jn]
                elif mk in (_SLIDE_POS, _SLIDE_NEG):
                    gcols.append((jn, self.mu if mk == _SLIDE_POS else -self.mu))
                    eq_rows.append(jn)
            G = np.zeros((2 * len(modes), len(gcols)))
            for ci, (row, slope) in enumerate(gcols):
                G[row, ci] = 1.0
                if slope is not None:
                    G[row - 1, ci] = slope
            sys_ = (G, np.array(eq_rows, dtype=np.intp))
        self._systems[modes] = sys_
        return sys_

    @staticmethod
    def solve(W: np.ndarray, b: np.ndarray, G: np.ndarray | None, E: np.ndarray | None
              ) -> np.ndarray | None:
        """Impulses of the mode system ``(G, E)``: one linear solve; None if singular."""
        if G is None:
            _, x, info = lapack.dposv(W, -b)
            return x if info == 0 else None
        if not len(E):  # every point separates
            return np.zeros(len(b))
        _, _, x, info = lapack.dgesv((W @ G)[E], -b[E])
        if info != 0:
            return None
        return G @ x

    def iterate(self, W: np.ndarray, b: np.ndarray, modes: list[int], utol: float,
                max_solves: int = 8) -> tuple[np.ndarray | None, list[int], int]:
        """Active-set iterations on the contact modes (primal-dual active-set style).

        Solve for the current modes; if an NCP condition fails, switch the offending points
        (negative normal impulse -> separate; penetrating separated point -> stick; stick
        outside the cone -> slide on that edge; slide whose velocity does not oppose the
        friction -> stick) and repeat. Returns ``(lambda, modes, number of solves)`` or
        ``(None, modes, n)``.

        The mode solve makes the mode's equalities hold exactly (stick: u = 0; slide: u_n = 0,
        lambda_t = +-mu lambda_n; separate: lambda = 0), so when no point needs a switch, every
        remaining NCP inequality has been checked and ``lambda`` solves the NCP. The
        velocities ``u`` are needed only by separated and sliding points, so an all-stick
        solve does not compute them.
        """
        mu, tol = self.mu, self.tol
        modes = list(modes)
        for ns in range(1, max_solves + 1):
            G, E = self._system(tuple(modes))
            lam = self.solve(W, b, G, E)
            if lam is None:
                return None, modes, ns
            u = (W @ lam + b).tolist() if G is not None else None
            ll = lam.tolist()
            changed = False
            for j, mk in enumerate(modes):
                lt, ln = ll[2 * j], ll[2 * j + 1]
                new = mk
                if mk == _SEP:
                    if u[2 * j + 1] < -utol:
                        new = _STICK
                elif ln < -tol:
                    new = _SEP
                elif mk == _STICK:
                    if abs(lt) > mu * ln + tol:
                        new = _SLIDE_POS if lt > 0.0 else _SLIDE_NEG
                elif mk == _SLIDE_POS:
                    if u[2 * j] > utol:
                        new = _STICK
                elif u[2 * j] < -utol:
                    new = _STICK
                if new != mk:
                    modes[j] = new
                    changed = True
            if not changed:
                return lam, modes, ns
        return None, modes, max_solves


def _modes_of(lam: np.ndarray, u: np.ndarray, mu: float, tol: float) -> list[int]:
    ll, uu = lam.tolist(), u.tolist()
    modes = []
    for j in range(len(ll) // 2):
        lt, ln = ll[2 * j], ll[2 * j + 1]
        if ln <= tol:
            modes.append(_SEP)
        elif abs(lt) < mu * ln * (1.0 - 1e-9) - tol:
            modes.append(_STICK)
        else:
            modes.append(_SLIDE_POS if lt > 0.0 or (lt == 0.0 and uu[2 * j] < 0.0)
                         else _SLIDE_NEG)
    return modes


# ---------------------------------------------------------------------- compiled kernel
def _kernel_workspace(p: SimParams, model: pin.Model, contact_fids: Sequence[int]
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The float64 workspace and int64 meta array of :mod:`pinwalk.multibody._sim_kernel`.

    The workspace holds the parameters (enum P_* of the kernel), then v_free (nv), phi (4), the
    velocity slack, b (8), W (8 x 8), M^-1 J^T (nv x 8) - the last three packed for the step's
    n active points, (2n,), (2n, 2n), (nv, 2n) - and the warm-start impulses (8). Meta holds
    nv, the workspace size, the offsets, then the support mask (4 x nv): 1 where joint
    velocity c moves contact point k (the columns of its frame Jacobian).
    """
    nv = model.nv
    par = (p.dt_s, p.mu, p.contact_gap_m, p.baumgarte, p.regularization, p.tolerance,
           p.fall_max_speed, p.fall_penetration_m, p.fall_pelvis_height_m,
           p.fall_body_clearance_m)
    sizes = (len(par), nv, 4, 1, 8, 64, 8 * nv, 8)  # par, v_free, phi, utol, b, W, MJt, lam
    offsets = np.cumsum((0, *sizes))
    mask = np.zeros((4, nv), dtype=np.int64)
    for k, fid in enumerate(contact_fids):
        for j in model.supports[model.frames[fid].parentJoint]:
            if j > 0:  # joint 0 is the universe
                jm = model.joints[j]
                mask[k, jm.idx_v: jm.idx_v + jm.nv] = 1
    meta = np.array([nv, offsets[-1], *offsets[:-1], *mask.ravel()], dtype=np.int64)
    ws = np.zeros(int(offsets[-1]))
    ws[: len(par)] = par
    return ws, meta
