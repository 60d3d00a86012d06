"""The library API: walk a plant under a stabilizer, with a push, and read named signals.

In the style of Pinocchio (an immutable model, a mutable workspace), TSID and pink (task and
solver objects) and the frozen parameter dataclasses of :mod:`pinwalk.params`:

* a **model**: :func:`~pinwalk.multibody.model.load_robot` (``"seven_link"``, ``"talos"``, or a
  URDF that meets the frame conventions of ``robots/README.md``) -> :class:`Robot`;
* a **plant** built on it, the workspace of a walk: :class:`~pinwalk.plants.robot.RobotPlant`
  (whole-body QP + contact simulator) or a point-mass plant (``SwmPlant``, ``CwmPlant``,
  ``TorsoWalker``);
* a **stabilizer** with its parameters (thesis defaults): ``StepLengthTime(k=...)`` (S4),
  ``StepLength``, ``StepTime``, ``CopModulation``, ``OptimalStabilityController``, ... — for a
  robot other than the seven-link one, built with :func:`robot_gait` (its Froude-scaled cycle,
  CoM height and limits);
* a :class:`Push` (absolute impulses [N·s, N·s, N·m·s] in code axes, start, duration, body);
* :func:`walk` — the one-call walk — or a :class:`Walker` stepped tick by tick from the caller's
  own loop. Both run the one walking loop (:func:`pinwalk.gait.walk_ticks`) and give a
  :class:`WalkLog`: the verdict, the per-step records, named signals with their shapes and
  units, and :meth:`WalkLog.write` (the run directory of ``pinwalk walk``).

Axes: code axes throughout this module — x forward, z up, pitch about +y (Pinocchio's; seen with
x to the right and z up, a positive pitch is clockwise, the opposite of the thesis's angles).
SI units. The thesis's own quantities (p, q (2-15), z_i) keep their names.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from pinwalk.errors import ParameterError, SignalError, check_range
from pinwalk.gait import STOP, WalkResult, finish_walk, walk_ticks
from pinwalk.multibody.catalogue import cycle_for, limits_for, walker_for
from pinwalk.multibody.model import ACTUATED_JOINTS, CONTACT_POINTS, Robot
from pinwalk.params import PushSpec
from pinwalk.plants.base import InitialState, Measurement, Plant
from pinwalk.plants.robot import QP_STATUS_CODES
from pinwalk.stabilizers.base import StepPlan, StepStabilizer
from pinwalk.studies.runner import (
    PUSH_REFERENCE_MASS_KG,
    WalkRun,
    WalkSpec,
    run,
    standing_start,
    write_run,
)
from pinwalk.studies.scenarios import cycle_initial_state

__all__ = ["MOMENTUM_AXES", "FORCE_AXES", "Push", "ContactForces", "TickState", "WalkLog",
           "Walker", "walk", "robot_gait", "run_spec"]

#: axes of a contact force: world x (tangential) and z (normal, up) [N]
FORCE_AXES = ("x", "z")
#: rows of a planar momentum rate: force x [N], force z [N], moment about +y [N·m]
MOMENTUM_AXES = ("x", "z", "pitch")


def robot_gait(robot: Robot) -> dict:
    """A robot's gait as keyword arguments of every stabilizer: ``cycle`` (the thesis cycle
    Froude-scaled to its CoM height h), ``walker`` (its g and h) and ``limits`` (Froude-scaled,
    the CoP range from its feet) — :mod:`pinwalk.multibody.catalogue`. For the seven-link robot
    (h = 1 m) these are the thesis's Table 3-1 values.

    ``pinwalk.StepLengthTime(**pinwalk.robot_gait(robot), k=3.0)``
    """
    return {"cycle": cycle_for(robot), "walker": walker_for(robot),
            "limits": limits_for(robot)}


@dataclass(frozen=True)
class Push:
    """An external push: a rectangular force pulse on a body, given by its impulse.

    The impulses are absolute (not a multiple of anything): the pulse's force is
    ``impulse / duration_s``. :meth:`table_3_2` gives the thesis's benchmark push.

    Attributes:
        impulse_Ns: (x [N·s], z [N·s], pitch [N·m·s]) in code axes: forward, up, and the moment
            about +y (positive pitches the body forward, i.e. clockwise in the thesis's plane).
        step: 1-based index of the step in which the push starts, ≥ 1.
        start_s: time after that step's touchdown at which the push starts [s], ≥ 0.
        duration_s: pulse length [s] of time, > 0: a pulse that outlasts its step continues
            across the touchdown, so the whole impulse is delivered unless the walk ends first
            (``WalkResult.delivered_impulse_Ns``).
        body: for the robot, the model frame the force acts at (its origin; default None = the
            plant's ``params.push_frame``, "torso"); point-mass plants are pushed at the CoM
            (body must be None).
    """

    impulse_Ns: tuple[float, float, float]
    step: int = 7
    start_s: float = 0.15
    duration_s: float = 0.05
    body: str | None = None

    def __post_init__(self) -> None:
        try:
            imp = tuple(self.impulse_Ns)
        except TypeError:
            imp = ()
        if len(imp) != 3:
            raise ParameterError(f"push impulse_Ns = {self.impulse_Ns!r} must be three numbers "
                                 f"(x [N s], z [N s], pitch [N m s])")
        imp = tuple(check_range(f"push impulse_Ns[{k}]", v, -1e5, 1e5,
                                unit="N m s" if k == 2 else "N s") for k, v in enumerate(imp))
        object.__setattr__(self, "impulse_Ns", imp)
        if isinstance(self.step, bool) or check_range("push step", self.step, 1, 1e6) != int(
                self.step):
            raise ParameterError(f"push step = {self.step!r} must be a whole step index >= 1")
        check_range("push start_s", self.start_s, 0.0, 100.0, unit="s")
        check_range("push duration_s", self.duration_s, 0.0, 100.0, lo_open=True, unit="s")
        if self.body is not None and not isinstance(self.body, str):
            raise ParameterError(f"push body = {self.body!r} must be a frame name or None")

    @classmethod
    def table_3_2(cls, ratio: float = 1.0, *, mass_kg: float = PUSH_REFERENCE_MASS_KG,
                  step: int = 7, **kw) -> Push:
        """``ratio`` × the thesis's Table 3-2 push (ΔL_x = 10 N·s, ΔL_z = −10 N·s,
        ΔH = −10 N·m·s counter-clockwise = +10 N·m·s about +y, over 0.05 s), scaled by
        ``mass_kg`` / 50 kg (the Ch. 3 torso model's mass) for the same CoM velocity change."""
        check_range("push ratio", ratio, 0.0, 1e3)
        k = ratio * check_range("mass_kg", mass_kg, 0.0, 1e5, lo_open=True, unit="kg") / \
            PUSH_REFERENCE_MASS_KG
        return cls(impulse_Ns=(10.0 * k, -10.0 * k, 10.0 * k), step=step, **kw)

    def spec(self) -> PushSpec | None:
        """The walking loop's :class:`~pinwalk.params.PushSpec` (ratio 1, these impulses; the
        pitch impulse in the thesis's counter-clockwise sense); None for a zero impulse."""
        fx, fz, my = self.impulse_Ns
        if fx == fz == my == 0.0:
            return None
        return PushSpec(ratio=1.0, step=self.step, t_start_s=self.start_s,
                        duration_s=self.duration_s, impulse_x_Ns=fx, impulse_z_Ns=fz,
                        impulse_pitch_Nms=-my if my else 0.0)


class ContactForces:
    """Contact forces of the robot's heel and toe points, one row per logged tick [N].

    ``forces["left_toe"]`` -> (n, 2) (x, z); ``forces["left_toe", "z"]`` -> (n,) the normal
    force; ``forces.total`` -> (n, 2) their sum (the ground reaction); ``np.asarray(forces)`` or
    ``forces.values`` -> (n, 4, 2) in :attr:`points` × :attr:`axes` order. World axes: x
    tangential (forward), z normal (up). Each is the contact impulse of a simulator step divided
    by its dt (the step's mean force); the first row (before any tick) is zero.
    """

    points: tuple[str, ...] = CONTACT_POINTS
    axes: tuple[str, ...] = FORCE_AXES

    def __init__(self, values: np.ndarray) -> None:
        self.values = np.asarray(values, dtype=float)

    def __array__(self, dtype=None, copy=None):
        return self.values if dtype is None else self.values.astype(dtype)

    def __len__(self) -> int:
        return len(self.values)

    def __getitem__(self, key) -> np.ndarray:
        point, axis = key if isinstance(key, tuple) else (key, None)
        if point not in self.points:
            raise SignalError(f"contact point {point!r} is not one of {', '.join(self.points)}")
        f = self.values[:, self.points.index(point)]
        if axis is None:
            return f
        if axis not in self.axes:
            raise SignalError(f"force axis {axis!r} is not one of {', '.join(self.axes)}")
        return f[:, self.axes.index(axis)]

    @property
    def total(self) -> np.ndarray:
        """(n, 2) sum over the points: the ground reaction force (x, z) [N]."""
        return self.values.sum(axis=1)

    def __repr__(self) -> str:
        return f"ContactForces({len(self)} ticks x {self.points} x {self.axes} [N])"


class WalkLog:
    """A finished walk: the verdict, the per-step records, named signals, :meth:`write`.

    Signals have one row per logged tick, ``n`` rows: the state after the reset (t = 0), then
    after every control tick (the stop phase included). Code axes (x forward, z up, pitch about
    +y), SI units. A signal the walk did not record (``record=False``, or a robot signal of a
    point-mass plant) raises :class:`~pinwalk.errors.SignalError`.

    Attributes:
        run: the :class:`~pinwalk.studies.runner.WalkRun` (plant, stabilizer, initial state,
            push, wall time) it writes.
        result: the walking loop's :class:`~pinwalk.gait.WalkResult` (raw ``signals`` dict,
            convergence judgement).
        stopped: True if the caller ended the walk early (:meth:`Walker.stop`).
    """

    joint_names: tuple[str, ...] = ACTUATED_JOINTS
    contact_points: tuple[str, ...] = CONTACT_POINTS
    momentum_axes: tuple[str, ...] = MOMENTUM_AXES

    def __init__(self, run: WalkRun, stopped: bool = False) -> None:
        self.run = run
        self.result: WalkResult = run.result
        self.stopped = stopped

    def __repr__(self) -> str:
        r = self.result
        verdict = (f"fell in step {r.fall_step}: {r.fall_reason}" if r.fell else
                   "recovered" if r.recovered else "no fall, not settled")
        return (f"WalkLog({r.plant} / {r.stabilizer}: {len(r.completed_steps)} steps, "
                f"{len(self)} ticks, {verdict})")

    def __len__(self) -> int:
        t = self.result.signals.get("t")
        return 0 if t is None else len(t)

    # ---------------------------------------------------------------- verdict and steps
    @property
    def steps(self):
        """Per-step records (:class:`~pinwalk.gait.StepRecord`: p_{i,0}, q_{i,0}, L_i, T_i,
        V_avg, D1, D2, V̄_swing, violations, ...), every step started."""
        return self.result.steps

    @property
    def fell(self) -> bool:
        return self.result.fell

    @property
    def fall_reason(self) -> str | None:
        return self.result.fall_reason

    @property
    def recovered(self) -> bool:
        """Did not fall and ends steady near the cycle (after the push, if any)."""
        return self.result.recovered

    @property
    def steps_to_converge(self) -> int | None:
        return self.result.steps_to_converge

    @property
    def steps_to_recover(self) -> int | None:
        return self.result.steps_to_recover

    def summary(self) -> dict:
        """The ``summary.json`` content (verdict, violations, cycle, timing, QP statistics)."""
        s = self.run.summary
        s["stopped_by_caller"] = self.stopped
        return s

    def write(self, out_dir: str | Path, *, force: bool = False, replay: bool = True
              ) -> dict[str, str]:
        """Write the run directory of ``pinwalk walk``: summary.json, steps.json, log.npz (every
        raw signal), the PNG plots and, if ``replay``, replay.html (Meshcat, offline).

        Refused (:class:`~pinwalk.errors.ParameterError`) if ``out_dir`` exists and is not
        empty, unless ``force``. Returns {kind: path}.
        """
        out = Path(out_dir)
        if out.exists() and (not out.is_dir() or (any(out.iterdir()) and not force)):
            raise ParameterError(f"out_dir = {str(out)!r} exists and is not an empty directory; "
                                 f"allowed: a new or empty directory, or force=True")
        return write_run(self.run, out, replay=replay)

    # ---------------------------------------------------------------- signals
    def _sig(self, key: str) -> np.ndarray:
        s = self.result.signals
        if key not in s:
            why = ("the walk recorded no signals (record=False)" if not s else
                   f"plant {self.result.plant!r} does not log it")
            raise SignalError(f"signal {key!r} is not available: {why}")
        return np.asarray(s[key])

    @property
    def t_s(self) -> np.ndarray:
        """(n,) time since the start [s]."""
        return self._sig("t")

    @property
    def step(self) -> np.ndarray:
        """(n,) step index i (1-based) of each row."""
        return self._sig("step")

    @property
    def com(self) -> np.ndarray:
        """(n, 2) centre-of-mass position (x, z) [m]: x forward, z the height above the ground."""
        return np.column_stack([self._sig("x"), self._sig("y")])

    @property
    def com_velocity(self) -> np.ndarray:
        """(n, 2) centre-of-mass velocity (ẋ, ż) [m/s]."""
        return np.column_stack([self._sig("xd"), self._sig("yd")])

    @property
    def cop_x(self) -> np.ndarray:
        """(n,) centre of pressure x [m] (NaN where the plant has none, e.g. in flight)."""
        return self._sig("cop")

    @property
    def stance_x(self) -> np.ndarray:
        """(n,) stance-foot centre z_i [m] (thesis z_i, (2-17))."""
        return self._sig("z_i")

    @property
    def cop_offset(self) -> np.ndarray:
        """(n,) CoP offset Δz commanded by the stabilizer, from z_i [m] (S1's (3-8))."""
        return self._sig("dz")

    @property
    def p(self) -> np.ndarray:
        """(n,) convergent component p = x − z_i − ẋ/ω [m], thesis (2-15)."""
        return self._sig("p")

    @property
    def q(self) -> np.ndarray:
        """(n,) divergent component q = x − z_i + ẋ/ω [m], thesis (2-15)."""
        return self._sig("q")

    @property
    def angular_momentum(self) -> np.ndarray:
        """(n,) centroidal angular momentum about +y [kg·m²/s] (= −H, the thesis's
        counter-clockwise H)."""
        return -self._sig("H")

    @property
    def torso_pitch(self) -> np.ndarray:
        """(n,) torso (base) pitch about +y [rad] (0 upright; = −θ of the thesis)."""
        return -self._sig("theta")

    @property
    def pushed(self) -> np.ndarray:
        """(n,) bool: the push acted during the tick ending at this row."""
        return self._sig("push").astype(bool)

    # robot signals
    @property
    def configuration(self) -> np.ndarray:
        """(n, nq) the robot's Pinocchio configuration q: base x [m], z [m], pitch [rad], then
        the joints by ``robot.idx_q`` (nq = 9)."""
        return self._sig("robot_q")

    @property
    def velocity(self) -> np.ndarray:
        """(n, nv) the robot's Pinocchio velocity v (nv = 9, same order as q)."""
        return self._sig("robot_v")

    @property
    def torques(self) -> np.ndarray:
        """(n, 6) joint torques commanded by the QP [N·m], in :attr:`joint_names` order
        (left hip, knee, ankle, right hip, knee, ankle); zero in the first row."""
        return self._sig("tau")

    @property
    def limit_torques(self) -> np.ndarray:
        """(n, 6) net torque of the simulator's joint-limit rows on each joint [N·m] (mean over
        the tick; + toward +q), :attr:`joint_names` order: a stop's reaction, or the speed
        governor's braking (``SimParams.velocity_limits``); zero in the first row."""
        return self._sig("limit_tau")

    @property
    def contact_forces(self) -> ContactForces:
        """(n, 4, 2) contact forces per heel/toe point and axis [N]: :class:`ContactForces`."""
        return ContactForces(self._sig("contact_forces"))

    @property
    def momentum_rate_ref(self) -> np.ndarray:
        """(n, 3) centroidal momentum rate the QP was asked for, ḣ_ref = (F_x, F_z − M g,
        moment about +y) [N, N, N·m] ((3-34) with the robot's angular row), rows
        :attr:`momentum_axes`."""
        return self._sig("hdot_ref")

    @property
    def momentum_rate(self) -> np.ndarray:
        """(n, 3) centroidal momentum rate the QP achieved, A_G v̇ + Ȧ_G v [N, N, N·m] (NaN in the
        first row)."""
        return self._sig("hdot_achieved")

    @property
    def qp_status(self) -> np.ndarray:
        """(n,) int QP status code (:attr:`qp_status_names`); −1 before the first tick."""
        return self._sig("qp_status")

    @property
    def qp_status_names(self) -> dict[int, str]:
        """Code -> ProxSuite status name of :attr:`qp_status` (9: any other status)."""
        return {-1: "no_tick_yet", **{v: k for k, v in QP_STATUS_CODES.items()}}

    @property
    def qp_solve_us(self) -> np.ndarray:
        """(n,) time of the QP solve in the tick [µs] (0 when the unconstrained minimiser
        held)."""
        return self._sig("qp_solve_us")

    @property
    def qp_fallback(self) -> np.ndarray:
        """(n,) bool: the QP failed and the controller fell back (flagged, never raised)."""
        return self._sig("qp_fallback").astype(bool)

    @property
    def stance_left(self) -> np.ndarray:
        """(n,) bool: the left foot is the stance foot."""
        return self._sig("stance_left").astype(bool)


class TickState(NamedTuple):
    """The state after one tick, as :meth:`Walker.tick` returns it (code axes, SI).

    Attributes:
        t_s: time since the start [s]. step: step index i. t_i_s: time in the step [s].
        com: (x, z) [m]. com_velocity: (ẋ, ż) [m/s]. cop_x: centre of pressure x [m] (NaN if
        not logged). plan: the :class:`~pinwalk.stabilizers.base.StepPlan` executed in the
        tick (L_i, T_i, Δz), None after the reset and while standing after the stop.
        measurement: the plant's full :class:`~pinwalk.plants.base.Measurement`.
    """

    t_s: float
    step: int
    t_i_s: float
    com: tuple[float, float]
    com_velocity: tuple[float, float]
    cop_x: float
    plan: StepPlan | None
    measurement: Measurement


def _tick_state(tick) -> TickState:
    t, i, t_i, m, plan = tick
    return TickState(t, i, t_i, (m.x, m.y), (m.xd, m.yd), m.cop, plan, m)


class Walker:
    """A walk stepped tick by tick from the caller's own loop.

    The walking loop is :func:`pinwalk.gait.walk_ticks` (the one :func:`walk` runs); building a
    Walker checks the arguments, resets the plant and the stabilizer and takes the first
    measurement. Then::

        walker = pinwalk.Walker(plant, stabilizer, n_steps=10, push=push)
        for tick in walker:                  # one TickState per control tick (1 ms)
            if tick.com[1] < 0.9:            # the caller's own check
                walker.stop()
        log = walker.log                     # a WalkLog, as from pinwalk.walk

    Args:
        plant: the plant to walk (reset here; it holds the state: a workspace, as Pinocchio's
            Data).
        stabilizer: any :class:`~pinwalk.stabilizers.base.StepStabilizer` (reset here).
        n_steps: steps to walk, ≥ 1.
        push: a :class:`Push`, or None. Its ``body`` (robot) replaces the plant's
            ``params.push_frame``.
        start: the :class:`~pinwalk.plants.base.InitialState`; default: the robot stands still
            in double support (feet ±0.3 L_c about the CoM), a point mass starts on the
            stabilizer's cycle (2-23).
        record: keep every tick's signals (False: verdict and steps only, faster).
        stop_s: if > 0, come to a stop after the last step and stand this long [s].
        progress: a progress bar on stderr for walks longer than a second.
        mismatch_ok: allow a stabilizer whose g or h differs from the plant's (a model-mismatch
            study); by default that is a :class:`~pinwalk.errors.ParameterError`.
    """

    def __init__(self, plant: Plant, stabilizer: StepStabilizer, n_steps: int = 20, *,
                 push: Push | None = None, start: InitialState | None = None,
                 record: bool = True, stop_s: float = 0.0, progress: bool = False,
                 mismatch_ok: bool = False) -> None:
        if not isinstance(plant, Plant):
            raise ParameterError(f"plant = {plant!r} is not a pinwalk plant (RobotPlant, "
                                 f"SwmPlant, CwmPlant, TorsoWalker)")
        if not isinstance(stabilizer, StepStabilizer):
            raise ParameterError(f"stabilizer = {stabilizer!r} is not a pinwalk stabilizer "
                                 f"(StepLengthTime, StepLength, ...)")
        if push is not None and not isinstance(push, Push):
            raise ParameterError(f"push = {push!r} must be a pinwalk.Push or None")
        if start is not None and not isinstance(start, InitialState):
            raise ParameterError(f"start = {start!r} must be a pinwalk.InitialState or None")
        self._check_model(plant, stabilizer, mismatch_ok)
        is_robot = plant.name == "robot"
        if push is not None and push.body is not None:
            if not is_robot:
                raise ParameterError(f"push body = {push.body!r}: plant {plant.name!r} is "
                                     f"pushed at its CoM; allowed: body=None")
            frames = plant.robot.frame_ids
            if push.body not in frames:
                raise ParameterError(f"push body = {push.body!r} is not a frame of robot "
                                     f"{plant.robot.name!r}; available: {', '.join(frames)}")
            plant.params = replace(plant.params, push_frame=push.body)
        if start is None:
            start = (standing_start(stabilizer.cycle) if is_robot else
                     cycle_initial_state(stabilizer.p_c, stabilizer.q_c, stabilizer.L_c,
                                         stabilizer.omega))
        self.plant, self.stabilizer, self.start, self.push = plant, stabilizer, start, push
        self._push_spec = None if push is None else push.spec()
        self._t0 = time.perf_counter()
        self._ticks = walk_ticks(plant, stabilizer, start, n_steps, self._push_spec,
                                 record_signals=record, progress=progress, stop_s=stop_s)
        self._log: WalkLog | None = None
        self._stopped = False
        self.state = _tick_state(next(self._ticks))  # validates, resets, first measurement

    @staticmethod
    def _check_model(plant: Plant, stabilizer: StepStabilizer, mismatch_ok: bool) -> None:
        w = getattr(plant, "walker", None)
        if w is None or mismatch_ok:
            return
        sw = stabilizer.walker
        if not (math.isclose(w.g, sw.g, rel_tol=1e-12) and math.isclose(w.h, sw.h,
                                                                           rel_tol=1e-12)):
            hint = (" (build it with **pinwalk.robot_gait(robot))" if plant.name == "robot"
                    else "")
            raise ParameterError(f"stabilizer walker (g = {sw.g:g} m/s^2, h = {sw.h:g} m) "
                                 f"differs from the plant's (g = {w.g:g} m/s^2, h = {w.h:g} m)"
                                 f"{hint}; allowed: the same, or mismatch_ok=True")

    @property
    def done(self) -> bool:
        """True once the walk has ended (all steps, a fall, or :meth:`stop`)."""
        return self._log is not None

    def _finish(self, result: WalkResult) -> None:
        run = WalkRun(result, self.plant, self.stabilizer, self.start, self._push_spec,
                      time.perf_counter() - self._t0)
        self._log = WalkLog(run, stopped=self._stopped)

    def tick(self) -> TickState | None:
        """Advance one control tick; the new state, or None once the walk has ended (then
        :attr:`log` holds its result). A touchdown switches support within the tick."""
        if self._log is not None:
            return None
        try:
            self.state = _tick_state(next(self._ticks))
        except StopIteration as end:
            self._finish(end.value)
            return None
        return self.state

    def __iter__(self) -> Iterator[TickState]:
        while (s := self.tick()) is not None:
            yield s

    def stop(self) -> WalkLog:
        """End the walk now (after the last tick; not a fall); its :class:`WalkLog`."""
        if self._log is None:
            self._stopped = True
            try:
                self._ticks.send(STOP)
            except StopIteration as end:
                self._finish(end.value)
        return self._log

    def run(self) -> WalkLog:
        """Walk the remaining ticks without returning to the caller; the :class:`WalkLog`."""
        if self._log is None:
            self._finish(finish_walk(self._ticks))
        return self._log

    @property
    def log(self) -> WalkLog:
        """The :class:`WalkLog` of the finished walk (``SignalError`` before it has ended)."""
        if self._log is None:
            raise SignalError("the walk has not ended yet: tick until tick() returns None, "
                              "or call run() or stop()")
        return self._log


def walk(plant: Plant, stabilizer: StepStabilizer, n_steps: int = 20, *,
         push: Push | None = None, start: InitialState | None = None, record: bool = True,
         stop_s: float = 0.0, progress: bool = False, mismatch_ok: bool = False) -> WalkLog:
    """Walk ``plant`` under ``stabilizer`` for ``n_steps`` steps; the :class:`WalkLog`.

    Arguments as :class:`Walker` (which this runs to the end)::

        robot = pinwalk.load_robot("seven_link")
        log = pinwalk.walk(pinwalk.RobotPlant(robot), pinwalk.StepLengthTime(k=3.0), 10,
                           push=pinwalk.Push(impulse_Ns=(-20.0, 0.0, 0.0), step=4))
        log.com, log.contact_forces["right_toe", "z"], log.write("runs/mine")

    A fall is a result (``log.fell``, ``log.fall_reason``), not an exception; bad arguments
    raise :class:`~pinwalk.errors.ParameterError` (one line naming the value and the allowed
    range) before the walk starts.
    """
    return Walker(plant, stabilizer, n_steps, push=push, start=start, record=record,
                  stop_s=stop_s, progress=progress, mismatch_ok=mismatch_ok).run()


def run_spec(spec: WalkSpec, *, progress: bool = True) -> WalkLog:
    """The walk of a :class:`~pinwalk.studies.runner.WalkSpec` (plant, stabilizer and robot by
    name, push as a multiple of Table 3-2 — what ``pinwalk walk`` runs); its :class:`WalkLog`.
    Bad names or numbers raise :class:`~pinwalk.errors.ParameterError` before the walk."""
    return WalkLog(run(spec, progress=progress))
