"""The walking loop shared by every plant and every stabilizer.

``walk(plant, stabilizer, init, n_steps)`` runs step after step:

1. each tick, the plant is measured and the stabilizer returns a :class:`StepPlan`
   (L_i, T_i and the CoP offset Δz);
2. touchdown: for time-triggered plants (point masses, the thesis's setting) when t_i reaches
   T_i — the last tick of a step is shortened so the step lasts exactly T_i; for the multibody
   robot when the plant detects the swing foot's contact. Support then switches,
   z_{i+1} = z_i + L_i (2-17);
3. otherwise the plant integrates one tick with the CoP reference z_i + Δz and the push's
   mean force over the tick.

The push (:class:`~pinwalk.params.PushSpec`) is a physical event in time: its pulse starts
``t_start_s`` after the start of the push step and lasts ``duration_s``, across touchdowns if
the step ends first, so the whole impulse is delivered unless the walk ends (falls) before the
pulse does. The impulse the plant received is recorded (:attr:`WalkResult.delivered_impulse_Ns`).

Per step it records the thesis's discrete quantities (p_{i,0}, q_{i,0}, L_i, T_i, p*_i (3-2),
V_avg (3-17), D_{i,1}, D_{i,2} (3-38)/(3-39), V̄_swing (3-40)), all *measured* on the plant, and
the constraint violations. A run that diverges or falls is a result (``fell``, ``fall_reason``,
``fall_step``), never an exception. A run that the plant stops for a numerical failure (its
``fall_reason`` starts with one of :data:`NUMERICAL_FAILURE_PREFIXES`: a non-finite or blown-up
state, a contact the simulator did not hold) is one too, but not a fall:
``numerical_failure`` is True and ``fell`` False.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Generator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from pinwalk.errors import ParameterError, check_range
from pinwalk.lipm.feasibility import StepFeasibility
from pinwalk.lipm.step import index_p_star, swing_speed
from pinwalk.params import Limits, PushSpec
from pinwalk.plants.base import ZERO_WRENCH, InitialState, Measurement, Plant, Wrench
from pinwalk.progress import Progress
from pinwalk.signals import SignalStore, StreamedSignals
from pinwalk.stabilizers.base import StepDecision, StepPlan, StepStabilizer, StepState
from pinwalk.stabilizers.capture_point import CapturePointStepping
from pinwalk.stabilizers.stop import StandStill

__all__ = ["HARD_LIMITS", "NUMERICAL_FAILURE_PREFIXES", "SETTLE_STEPS", "STOP", "Observer",
           "StepRecord", "Tick", "WalkResult", "WalkSnapshot", "finish_walk", "push_wrench",
           "resume", "unexecutable", "walk", "walk_ticks"]

#: a point-mass CoM farther than this from its stance foot, or faster than this, has diverged
DIVERGED_DISTANCE_M = 3.0
DIVERGED_SPEED_MPS = 10.0
#: after the stop phase, a CoM speed below this counts as stopped
STOPPED_SPEED_MPS = 0.05
#: a plant's ``fall_reason`` starting with one of these is a numerical failure, not a fall (the
#: reasons of ``pinwalk.multibody.simulator.NUMERICAL_FAILURE_KINDS``; this module does not import the simulator)
NUMERICAL_FAILURE_PREFIXES = ("numerical_failure", "penetration")
#: the per-step limits a settled gait must respect (the kinematic constraints (3-37)–(3-40) and
#: the minimum step time (2-27)); other flags (``contact``, ``qp``) are reported, not judged
HARD_LIMITS = ("L_max", "T_min", "D1", "D2", "V_swing")
#: a walk is settled when at least this many consecutive last steps are settled (the window)
SETTLE_STEPS = 5
#: the longest step the projection onto a plant's step limits considers, in cycle periods
#: (the optimal controller's fallback grid ends there too)
FEASIBLE_T_HI_OVER_T_C = 3.0
#: the signals the loop records every tick (then the plant's ``Measurement.extra`` ones)
LOOP_SIGNALS = ("t", "step", "t_i", "x", "xd", "xdd", "y", "yd", "H", "theta", "z_i", "dz",
                "cop", "p", "q", "push")
#: what :func:`walk_ticks` yields: (t [s], step index i, t_i [s], the plant's Measurement,
#: the StepPlan executed in the tick, or None after the reset and in the standing phase)
Tick = tuple[float, int, float, Measurement, StepPlan | None]
#: send this to :func:`walk_ticks` to end the walk after the tick it just yielded
STOP = "stop"
#: the per-tick observer of :func:`walk`: ``observer(tick, plant) -> stop?``
Observer = Callable[[Tick, Plant], object]


@dataclass
class StepRecord:
    """Discrete quantities of step i, measured on the plant (thesis Ch. 3 discrete plots)."""

    i: int
    z_i: float
    t_start_s: float
    p0: float
    q0: float
    L: float = math.nan
    T: float = math.nan
    x0: float = math.nan
    xT: float = math.nan
    V_avg: float = math.nan
    D1: float = math.nan
    D2: float = math.nan
    V_swing: float = math.nan
    p_star: float = math.nan
    alpha: float = math.nan
    gains: dict = field(default_factory=dict)
    saturated: bool = False
    feasible: bool = True
    violations: list = field(default_factory=list)
    info: dict = field(default_factory=dict)
    complete: bool = False
    optimal_fallback: bool = False  # a plan of this step came from the optimal's safe fallback
    degenerate_plan: bool = False   # the stabilizer had no executable plan
    #: ... and the plant walked it anyway: a plant with legs (``Plant.step_limits``) executes
    #: it as its legs can (projected onto their limits) and its physics decides; a point mass,
    #: which would walk any plan, refuses it and the walk ends as a fall
    degenerate_executed: bool = False
    #: the motion constraints this step broke with the plant's own numbers (``Plant.
    #: step_limits``, a robot's reach and swing speed): "D1", "D2", "V_swing"; flags only
    robot_limits: list = field(default_factory=list)
    #: CoM speed at touchdown [m/s] (the stance reach D1 depends on it)
    xdT: float = math.nan
    #: the constraints (:data:`pinwalk.lipm.feasibility.CONSTRAINTS`) the stabilizer's own
    #: plan of this step broke with the plant's numbers, so that the executed plan is its
    #: projection (``info``: ``L_asked``, ``T_asked`` and ``L_plan``, ``T_plan``); empty
    #: when it was executed as asked (always on a plant without ``step_limits``)
    projected: list = field(default_factory=list)

    @property
    def hard_violations(self) -> list[str]:
        return [v for v in self.violations if v in HARD_LIMITS]


@dataclass
class WalkSnapshot:
    """The walking loop's whole state at the start of step ``i``, before its first plan:
    deep copies of the plant and the stabilizer and the steps so far (:func:`resume` continues
    from it; the walks are deterministic, so a resumed walk equals the walk it was taken
    from). Used to share the common part of walks that differ only from step ``i`` on, e.g.
    a push scan."""

    plant: Plant
    stabilizer: StepStabilizer
    init: InitialState
    i: int
    t: float
    z_i: float
    L_prev: float
    steps: list
    #: a copy of the in-memory signal store (None without record_signals); a walk that
    #: streams its signals to a sink cannot be snapshotted
    store: SignalStore | None
    extra_keys: tuple | None


@dataclass
class WalkResult:
    """Outcome of :func:`walk`: per-step records, continuous signals and the verdict.

    ``fall_reason`` and ``fall_step`` say why and in which step the walk ended early, for a fall
    (``fell``) or a numerical failure (``numerical_failure``; not a fall).
    """

    plant: str
    stabilizer: str
    omega: float
    p_c: float
    q_c: float
    L_c: float
    T_c: float
    steps: list[StepRecord]
    signals: dict[str, np.ndarray] | StreamedSignals
    fell: bool
    fall_reason: str | None
    fall_step: int | None
    push: PushSpec | None
    tol_m: float | None = None
    tol_cycle_m: float = 0.05
    stop_speed_mps: float = math.nan
    n_steps: int | None = None  # stabilizer steps (the stop steps, if any, come after)
    numerical_failure: bool = False
    interrupted: bool = False  # ended by STOP (an observer, e.g. on Ctrl-C): a partial walk
    settle_steps: int = SETTLE_STEPS
    #: impulse the plant received (ΔL_x [N·s], ΔL_y [N·s], ΔH [N·m·s]), channels it models
    delivered_impulse_Ns: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: the loop's state at the start of step ``snapshot_step`` when :func:`walk` was asked
    snapshot: WalkSnapshot | None = field(default=None, repr=False)

    @property
    def ended_early(self) -> bool:
        """The walk stopped before its end: a fall or a numerical failure."""
        return self.fell or self.numerical_failure

    @property
    def completed_steps(self) -> list[StepRecord]:
        return [s for s in self.steps if s.complete]

    def initial_states(self) -> np.ndarray:
        """(n, 2) array of (p_{i,0}, q_{i,0}) for every step started."""
        return np.array([[s.p0, s.q0] for s in self.steps])

    @property
    def _last_walk_step(self) -> int:
        """Index of the last stabilizer step (excluding stop steps)."""
        last = self.steps[-1].i
        return last if self.n_steps is None else min(last, self.n_steps)

    def _converged_from(self, first: int, last: int, window: int = 1,
                        judge_last_step: bool = True) -> int | None:
        """Smallest step index k in [first, last] from which the walk is *settled*: every step
        j ∈ [k, last] starts within ``tol_cycle_m`` of q_c — the divergent component, whose
        distance to q_c is the thesis's stability index (4-8) — and violates no
        :data:`HARD_LIMITS` (``judge_last_step=False`` leaves out the violations of step
        ``last``, e.g. a push step whose end the push disturbed); with ``tol_m`` set, also
        within ``tol_m`` of the state at ``last`` in p and q (steady, a finer count of
        convergence); None unless at least ``window`` steps qualify.

        The thesis never quantifies "full stability" (spec ch3 A13). On the CWM/torso walker
        the stabilizers settle on a periodic gait *near* the cycle (the Table 3-2 height and
        angular-momentum oscillation bias q by a few cm per step), hence a band about q_c
        rather than convergence onto it. The window of several steps keeps a gait that wanders
        and happens to pass near q_c at the last step from counting as settled.
        """
        idx = {s.i: s for s in self.steps}
        ref = idx.get(last)
        if ref is None:
            return None
        tol = self.tol_m
        k = None
        for j in range(last, first - 1, -1):
            s = idx.get(j)
            if s is None:
                return None
            ok = (abs(s.q0 - self.q_c) < self.tol_cycle_m
                  and (tol is None or (abs(s.q0 - ref.q0) < tol and abs(s.p0 - ref.p0) < tol))
                  and not (s.hard_violations if (j < last or judge_last_step) else ()))
            if not ok:
                break
            k = j
        if k is None or last - k + 1 < window:
            return None
        return k

    @property
    def _pushed(self) -> bool:
        return bool(self.push and self.push.ratio > 0)

    @property
    def steps_to_converge(self) -> int | None:
        """Steps taken from the start until the walk is settled (:meth:`_converged_from`): to
        the end of the run, over at least ``settle_steps`` steps, without a push; up to the
        push step (whose start is still undisturbed) with one. None if it never is or the walk
        ended early (fell or failed numerically)."""
        if self.ended_early or not self.steps:
            return None
        if self._pushed:
            k = self._converged_from(1, min(self.push.step, self.steps[-1].i),
                                     judge_last_step=False)
        else:
            last = min(self._last_walk_step, self.steps[-1].i)
            k = self._converged_from(1, last, self.settle_steps)
        return None if k is None else k - 1

    @property
    def steps_to_recover(self) -> int | None:
        """Steps after the push step until the walk is settled to the end of the run (over at
        least ``settle_steps`` steps): k − push step for the first such step k."""
        if self.ended_early or not self._pushed or not self.steps:
            return None
        last = min(self.steps[-1].i, self._last_walk_step)
        if last <= self.push.step:
            return None
        k = self._converged_from(self.push.step + 1, last, self.settle_steps)
        return None if k is None else k - self.push.step

    @property
    def recovered(self) -> bool:
        """Did not end early (fall or numerical failure) and ends settled (after the push, if
        any) over at least ``settle_steps`` steps."""
        if self.ended_early or not self.steps:
            return False
        if self._pushed:
            return self.steps_to_recover is not None
        return self.steps_to_converge is not None

    def violation_counts(self) -> dict[str, int]:
        out = {"L_max": 0, "T_min": 0, "D1": 0, "D2": 0, "V_swing": 0}
        for s in self.completed_steps:
            for v in s.violations:
                out[v] = out.get(v, 0) + 1
        return out

    def robot_limit_counts(self) -> dict[str, int]:
        """Completed steps beyond the plant's own reach / swing speed, per constraint
        (:attr:`StepRecord.robot_limits`; all 0 for a plant without ``step_limits``)."""
        out = {"D1": 0, "D2": 0, "V_swing": 0}
        for s in self.completed_steps:
            for v in s.robot_limits:
                out[v] += 1
        return out

    def summary(self) -> dict:
        c = self.completed_steps
        mx = (lambda key: max((abs(getattr(s, key)) for s in c), default=math.nan))
        return {
            "plant": self.plant, "stabilizer": self.stabilizer,
            "steps": len(c), "fell": self.fell, "numerical_failure": self.numerical_failure,
            "fall_reason": self.fall_reason, "fall_step": self.fall_step,
            "steps_to_converge": self.steps_to_converge,
            "steps_to_recover": self.steps_to_recover, "recovered": self.recovered,
            "violations": self.violation_counts(),
            "max_abs": {"L": mx("L"), "D1": mx("D1"), "D2": mx("D2"), "V_swing": mx("V_swing")},
            "min_T": min((s.T for s in c), default=math.nan),
            "cycle": {"p_c": self.p_c, "q_c": self.q_c, "L_c": self.L_c, "T_c": self.T_c},
            "tol_m": self.tol_m, "tol_cycle_m": self.tol_cycle_m,
            "stopped": bool(self.stop_speed_mps < STOPPED_SPEED_MPS),
            "stop_speed_mps": self.stop_speed_mps,
            "push": asdict(self.push) if self.push else None,
            "interrupted": self.interrupted,
            "push_impulse_Ns": list(self.push.impulse_Ns) if self.push else [0.0, 0.0, 0.0],
            "delivered_impulse_Ns": list(self.delivered_impulse_Ns),
            "settle_steps": self.settle_steps,
            "optimal_fallbacks": sum(s.optimal_fallback for s in self.steps),
            # executed plans that broke T_min(L), V_max or L_max (:func:`unexecutable`),
            # checked for the stabilizers that claim to respect the limits; a plan a
            # stabilizer itself flags is refused by a point mass, and the walk falls, and
            # walked by a plant with legs as they can (StepRecord.degenerate_executed)
            "degenerate_plans": sum(s.info.get("degenerate_plans", 0) for s in self.steps),
            "degenerate_plans_refused": sum(s.degenerate_plan and not s.degenerate_executed
                                            for s in self.steps),
            "degenerate_plans_executed": sum(s.degenerate_executed for s in self.steps),
            # steps whose plan was projected onto the plant's step limits (the asked plan
            # broke them: StepRecord.projected, steps.json L_asked/T_asked)
            "projected_steps": sum(bool(s.projected) for s in self.steps),
        }

    def step_table(self) -> list[dict]:
        keys = ("i", "z_i", "p0", "q0", "L", "T", "V_avg", "D1", "D2", "V_swing", "p_star",
                "alpha", "saturated", "feasible", "violations", "optimal_fallback",
                "degenerate_plan", "degenerate_executed", "robot_limits", "projected", "xdT")
        return [{k: getattr(s, k) for k in keys} for s in self.steps]


def push_wrench(push: PushSpec | None, tau: float | None, h: float) -> Wrench:
    """The push's mean CoM wrench over the tick [τ, τ + h) of the push clock τ (time since the
    push step started; None before it): the pulse's force times the fraction of the tick inside
    the pulse (:meth:`PushSpec.overlap_s`), so that the tick receives exactly its share of the
    impulse."""
    if push is None or tau is None or push.ratio == 0.0:
        return ZERO_WRENCH
    o = push.overlap_s(tau, h)
    if o == 0.0:
        return ZERO_WRENCH
    f = o / h
    if f == 1.0:
        return Wrench(push.force_x_N, push.force_z_N, push.torque_Nm)
    return Wrench(f * push.force_x_N, f * push.force_z_N, f * push.torque_Nm)


def resume(snapshot: WalkSnapshot, n_steps: int = 20, push: PushSpec | None = None,
           **kwargs) -> WalkResult:
    """Continue a walk from ``snapshot`` (the start of its step ``snapshot.i``) to ``n_steps``
    with ``push`` (whose step must not come before the snapshot's); ``kwargs`` as
    :func:`walk` (``record_signals`` as when the snapshot was taken; the signals are kept in
    memory, a ``signal_sink`` is refused). The snapshot is left unchanged, so it can be resumed
    again: a push scan walks the common part once."""
    return walk(snapshot.plant, snapshot.stabilizer, snapshot.init, n_steps, push,
                _resume=snapshot, **kwargs)


def unexecutable(d: StepDecision, L_prev: float, limits: Limits, omega: float) -> bool:
    """True when the swing leg cannot carry out the plan (T_i, L_i) of ``d`` from the state it
    was made for: T_i ≤ T_0, |L_i| > L_max, T_i < T_min(L_i) (2-27) or a predicted
    |V̄_swing| > V_max (3-41), each beyond a relative round-off of 1e-9."""
    T, L, e = d.T, d.L, 1e-9
    if not T > limits.T_0 or abs(L) > limits.L_max * (1 + e) or \
            T < limits.T_min(L) * (1 - e) or not math.isfinite(T + L):
        return True
    V = float(swing_speed(d.p0, d.q0, L_prev, L, T, omega, limits.T_0))
    return not abs(V) <= limits.V_max * (1 + e)


def _violations(rec: StepRecord, limits: Limits) -> list[str]:
    v = []
    if abs(rec.L) > limits.L_max:
        v.append("L_max")
    if rec.T < limits.T_min(rec.L) - 1e-12:
        v.append("T_min")
    if abs(rec.D1) > limits.L_max / 2:
        v.append("D1")
    if abs(rec.D2) > limits.L_max / 2:
        v.append("D2")
    if abs(rec.V_swing) > limits.V_max:
        v.append("V_swing")
    return v


def robot_limit_flags(rec: StepRecord, lim) -> list[str]:
    """The thesis's motion constraints with a robot's own numbers (``lim``: a
    :class:`~pinwalk.plants.base.StepLimits`): |D1| (3-38) against the stance leg's reach at
    the measured touchdown speed (``lim.D1_max_m(rec.xdT)``; ``D_max_m`` if the speed is not
    known), |D2| (3-39) against the leg's reach ``D_max_m``, |V̄_swing| (3-40) against the
    swing speed its joints allow."""
    v = []
    d1 = lim.D1_max_m(rec.xdT) if math.isfinite(rec.xdT) else lim.D_max_m
    if abs(rec.D1) > d1:
        v.append("D1")
    if abs(rec.D2) > lim.D_max_m:
        v.append("D2")
    if not abs(rec.V_swing) <= lim.V_swing_max_mps:
        v.append("V_swing")
    return v


def walk(plant: Plant, stabilizer: StepStabilizer, init: InitialState, n_steps: int = 20,
         push: PushSpec | None = None, *, observer: Observer | None = None,
         **options) -> WalkResult:
    """Walk ``plant`` under ``stabilizer`` for ``n_steps`` steps from ``init``: every tick of
    :func:`walk_ticks` (same arguments and options), returning its :class:`WalkResult`.

    ``observer``, if given, is called as ``observer(tick, plant)`` with every :data:`Tick`
    (the first right after the reset), the plant in its state after that tick (e.g. the live
    Meshcat view, :class:`pinwalk.output.viewer.LiveWalkView`); a truthy return ends the walk
    after that tick (:data:`STOP`), and the result is ``interrupted``. Whether to observe is
    decided once, before the loop: without an observer the ticks run as they would without
    the hook (``pinwalk bench``: ``observer_hook``).
    """
    ticks = walk_ticks(plant, stabilizer, init, n_steps, push, **options)
    if observer is None:
        return finish_walk(ticks)
    try:
        tick = next(ticks)
        while True:
            tick = ticks.send(STOP if observer(tick, plant) else None)
    except StopIteration as end:
        return end.value


def finish_walk(ticks: Generator[Tick, object, WalkResult]) -> WalkResult:
    """Run the rest of a :func:`walk_ticks` walk; its :class:`WalkResult`."""
    try:
        while True:
            next(ticks)
    except StopIteration as end:
        return end.value


def walk_ticks(plant: Plant, stabilizer: StepStabilizer, init: InitialState, n_steps: int = 20,
               push: PushSpec | None = None, *, tol_m: float | None = None,
               tol_cycle_m: float = 0.05, settle_steps: int = SETTLE_STEPS,
               record_signals: bool = True, signal_sink: str | Path | None = None,
               progress: bool = False, max_step_s: float = 5.0, stop_s: float = 0.0,
               stop_gain: float = 1.0, snapshot_step: int | None = None,
               _resume: WalkSnapshot | None = None) -> Generator[Tick, object, WalkResult]:
    """The walking loop, one tick at a time: walk ``plant`` under ``stabilizer`` for
    ``n_steps`` steps from ``init``.

    A generator: it yields a :data:`Tick` ``(t, step, t_i, measurement, plan)`` once after the
    reset (``plan`` None; after a :func:`resume`, once at the snapshot's state) and after every
    tick that advanced the plant, and returns the :class:`WalkResult`
    (``StopIteration.value``). Sending :data:`STOP` ends the walk after the tick just yielded
    (not a fall). :func:`walk` runs it to the end; ``pinwalk.Walker`` lets a caller run it
    from their own loop.

    Args:
        plant: any :class:`~pinwalk.plants.base.Plant`.
        stabilizer: any :class:`~pinwalk.stabilizers.base.StepStabilizer`.
        init: initial state (thesis Table 3-1/3-2).
        n_steps: number of steps to complete, ≥ 1.
        push: optional benchmark push (Table 3-2), applied as a CoM wrench: a pulse in time
            from ``push.t_start_s`` after the push step started, across touchdowns.
        tol_m: optional steadiness tolerance: every settled step start also within this
            distance of the last one in p and q [m] (default None: not required; the thesis
            gives no tolerance, spec ch3 A13 / ch4 §2.5).
        tol_cycle_m: every settled q_{i,0} must be this close to q_c [m] (default 0.05, a
            quarter of the benchmark q_c = 0.2 m).
        settle_steps: a walk ends settled when at least this many last steps are settled
            (:meth:`WalkResult._converged_from`), ≥ 1.
        record_signals: keep every tick's signals (off for fast sweeps).
        signal_sink: with ``record_signals``, a directory to stream the signals to in blocks
            (:class:`pinwalk.signals.SignalStore`): memory then stays bounded on any walk
            length, and ``WalkResult.signals`` is a :class:`~pinwalk.signals.StreamedSignals`
            reading them back; None keeps them in memory (a dict of arrays).
        progress: show a progress bar on stderr for runs longer than a second.
        max_step_s: a step longer than this is a fall ("stalled").
        stop_s: if > 0, come to a stop after the last step (:mod:`pinwalk.stabilizers.stop`):
            a step onto the instantaneous capture point (q_{n+1,0} = 0), a closing step of
            length 0, then ``stop_s`` seconds of standing, the CoP driven by divergent-component
            feedback z = ξ + k(ξ − z_i) clipped to the foot. These two steps are recorded.
        stop_gain: the feedback gain k (> 0) of the closing step and the standing phase.
        snapshot_step: keep a :class:`WalkSnapshot` of the start of this step in
            ``result.snapshot`` (for :func:`resume`). The snapshot copies the in-memory signal
            store, so with ``record_signals`` it needs ``signal_sink=None`` (refused otherwise).
    """
    check_range("n_steps", n_steps, 1, 1e6)
    check_range("stop_s", stop_s, 0.0, 60.0, unit="s")
    check_range("stop_gain", stop_gain, 0.0, 100.0, lo_open=True)
    check_range("settle_steps", settle_steps, 1, 1e6)
    check_range("tol_cycle_m", tol_cycle_m, 0.0, 100.0, lo_open=True, unit="m")
    if tol_m is not None:
        check_range("tol_m", tol_m, 0.0, 100.0, lo_open=True, unit="m")
    if isinstance(n_steps, bool) or int(n_steps) != n_steps:
        raise ParameterError(f"n_steps = {n_steps!r} must be a whole number of steps >= 1")
    if push is not None and push.ratio > 0 and push.step > n_steps:
        raise ParameterError(f"push step = {push.step} is beyond the run: allowed 1 <= push "
                             f"step <= n_steps = {n_steps}")
    limits = stabilizer.limits
    w = stabilizer.omega
    stab0 = stabilizer
    legs = plant.step_limits
    # the plans are projected onto what the plant's legs can do (none for the point masses)
    feasibility = (None if legs is None else
                   StepFeasibility(legs, limits, w, FEASIBLE_T_HI_OVER_T_C * stabilizer.T_c))
    stopping = False
    if snapshot_step is not None and push is not None and push.ratio > 0 \
            and push.step < snapshot_step:
        raise ParameterError(f"snapshot_step = {snapshot_step} is after the push step "
                             f"{push.step}; allowed: snapshot_step <= push step")
    if record_signals and signal_sink is not None and (snapshot_step is not None
                                                        or _resume is not None):
        raise ParameterError("a snapshot or resume keeps the signals in memory: signal_sink "
                             f"= {str(signal_sink)!r} with "
                             f"{'snapshot_step' if _resume is None else 'resume'}; allowed: "
                             "signal_sink=None (or record_signals=False)")
    if _resume is None:
        plant.record_signals = record_signals
        plant.reset(init)
        stabilizer.feasibility = feasibility
        stabilizer.reset()
        z_i = init.z_stance
        L_prev = init.L_prev
        i, t, t_i = 1, 0.0, 0.0
        steps: list[StepRecord] = []
        # signals: one row per tick (the loop's signals, then the plant's extra ones), turned
        # into arrays per signal a block at a time (kept, or streamed to signal_sink)
        store = SignalStore(signal_sink)
        extra_keys: tuple[str, ...] | None = None
    else:
        snap = _resume
        if record_signals != (snap.store is not None):
            raise ParameterError(f"record_signals = {record_signals} differs from the "
                                 f"snapshot's ({snap.store is not None}); allowed: the same")
        if push is not None and push.ratio > 0 and push.step < snap.i:
            raise ParameterError(f"push step = {push.step} is before the snapshot's step "
                                 f"{snap.i}; allowed: push step >= {snap.i}")
        if n_steps < snap.i:
            raise ParameterError(f"n_steps = {n_steps} is before the snapshot's step {snap.i}")
        plant, stabilizer, steps = copy.deepcopy((snap.plant, snap.stabilizer, snap.steps))
        stab0 = stabilizer
        z_i, L_prev, i, t, t_i = snap.z_i, snap.L_prev, snap.i, snap.t, 0.0
        store = snap.store.copy() if snap.store is not None else SignalStore()
        extra_keys = snap.extra_keys
    snapshot = None
    pushing = push is not None and push.ratio > 0
    tau: float | None = None   # push clock: time since the push step started (None before)
    # impulse received, per channel the plant models (the SWM ignores the vertical/angular ones)
    ignored = getattr(plant, "ignored_channels", ())
    J_got = [0.0, 0.0, 0.0]
    last_d = None
    fall_reason = None

    def start_step(m) -> StepRecord:
        nonlocal snapshot
        if i == snapshot_step:
            snapshot = WalkSnapshot(*copy.deepcopy((plant, stabilizer)), init, i, t, z_i,
                                    L_prev, copy.deepcopy(steps),
                                    store.copy() if record_signals else None, extra_keys)
        s = m.x - z_i
        rec = StepRecord(i=i, z_i=z_i, t_start_s=t, p0=s - m.xd / w, q0=s + m.xd / w, x0=m.x)
        steps.append(rec)
        return rec

    counts = {"optimal_fallback_plans": 0, "degenerate_plans": 0}  # of the current step

    checks_plans = getattr(stabilizer, "respects_limits", False)

    def executed(d: StepDecision) -> bool:
        """Count the flags of a decision about to be executed for the first time in this step
        (a held decision counts once, a continuously re-made one once per tick); False for a
        plan its stabilizer flags degenerate (no step within T_min(L), V_max and L_max
        exists): a point mass refuses it, and the walk ends as a fall; a plant with legs walks
        it as they can, and its physics decides. For a stabilizer that claims to respect the
        limits, every executed plan is checked here as well (:func:`unexecutable`)."""
        info = d.info
        if info.get("degenerate"):
            rec.degenerate_plan = True
            if legs is None:  # a point mass would walk it: refused, a fall
                return False
            # legs: the plan is walked as they can (projected onto their limits,
            # StepFeasibility), and the fall, if it comes, is physical
            rec.degenerate_executed = True
            return True
        if info.get("optimal_fallback"):
            rec.optimal_fallback = True
            counts["optimal_fallback_plans"] += 1
        if checks_plans and unexecutable(d, L_prev, limits, w):
            counts["degenerate_plans"] += 1
        return True

    def close_counts() -> None:
        rec.info.update((k, v) for k, v in counts.items() if v)
        counts.update(dict.fromkeys(counts, 0))

    def push_tick(h: float) -> Wrench:
        """The push's wrench over the next tick of length h; advances the push clock."""
        nonlocal tau
        if tau is None:
            return ZERO_WRENCH
        wr = push_wrench(push, tau, h)
        tau += h
        if not wr.is_zero:
            J_got[0] += wr.fx * h
            J_got[1] += wr.fy * h
            J_got[2] += wr.tau * h
        elif tau >= push.t_end_s:
            tau = None   # the pulse is over
        return wr

    def log(m, plan_dz: float, wrench: Wrench) -> None:
        nonlocal extra_keys
        ex = m.extra
        if extra_keys is None:  # the plant's signals are those of its first measurement
            extra_keys = tuple(ex)
            for k in extra_keys:
                if k in LOOP_SIGNALS:
                    raise ValueError(f"plant signal {k!r} clashes with a walking-loop signal")
            store.start(LOOP_SIGNALS + extra_keys)
        x, xd = m.x, m.xd
        s = x - z_i
        store.append((t, i, t_i, x, xd, m.xdd, m.y, m.yd, m.H, m.theta, z_i, plan_dz, m.cop,
                     s - xd / w, s + xd / w, not wrench.is_zero,
                     *(ex.values() if tuple(ex) == extra_keys
                       else (ex.get(k, math.nan) for k in extra_keys))))

    # m is always the measurement of the plant's current state: taken after every change of
    # state (reset, advance, touchdown) and used until the next one
    m = plant.measure()
    rec = start_step(m)
    if record_signals and i == 1:
        log(m, 0.0, ZERO_WRENCH)
    if pushing and push.step == i:
        tau = 0.0
    ended = (yield (t, i, t_i, m, None)) is STOP
    bar_total = n_steps
    with Progress(bar_total, f"walk {plant.name}/{stabilizer.name}", enabled=progress) as bar:
        while not ended:
            plan = stabilizer.plan(StepState(m.x, m.xd, z_i, t_i, i, L_prev, m.y, m.H))
            d = plan.decision
            if plant.time_triggered:
                landed = t_i >= plan.T - 1e-12
            else:
                landed = plant.touchdown_detected()
            if landed:
                z_new = plant.touchdown(z_i + plan.L)
                rec.L, rec.T = z_new - z_i, t_i
                rec.xT, rec.xdT = m.x, m.xd
                rec.V_avg = (rec.xT - rec.x0) / rec.T
                rec.D1 = rec.xT - z_i
                rec.D2 = z_new - rec.xT
                rec.V_swing = ((L_prev + rec.L - (rec.xT - rec.x0)) / (rec.T - limits.T_0)
                               if rec.T > limits.T_0 else math.inf)
                rec.p_star = float(index_p_star(rec.L, rec.T, w))
                rec.alpha, rec.gains = d.alpha, dict(d.gains)
                rec.saturated, rec.feasible, rec.info = d.saturated, d.feasible, dict(d.info)
                rec.info["L_plan"], rec.info["T_plan"] = d.L, d.T
                rec.projected = list(d.info.get("projected", ()))
                close_counts()
                extra = plant.step_extra()
                rec.violations = _violations(rec, limits) + list(extra.pop("violations", []))
                if plant.step_limits is not None:
                    rec.robot_limits = robot_limit_flags(rec, plant.step_limits)
                rec.info.update(extra)
                rec.complete = True
                bar.update(i)
                L_prev, z_i = rec.L, z_new
                if i >= n_steps + (2 if stop_s > 0 else 0):
                    stopping = stop_s > 0
                    break
                if i == n_steps:  # stop step 1: onto the capture point
                    stabilizer = CapturePointStepping(stab0.cycle, stab0.walker, stab0.limits,
                                                      offset=0.0)
                    stabilizer.feasibility = feasibility
                elif i == n_steps + 1:  # stop step 2: feet together
                    stabilizer = StandStill(stab0.cycle, stab0.walker, stab0.limits, stop_gain)
                i += 1
                t_i = 0.0
                m = plant.measure()
                rec = start_step(m)
                last_d = None
                if pushing and i == push.step:
                    tau = 0.0
                continue
            if t_i > max_step_s:
                fall_reason = f"stalled: step {i} lasted more than {max_step_s:g} s"
                break
            h = min(plant.dt, plan.T - t_i) if plant.variable_dt else plant.dt
            if d is not last_d:
                last_d = d
                if (d.info or checks_plans) and not executed(d):
                    fall_reason = (f"no executable step: from (p, q) = ({d.p0:.3g}, "
                                   f"{d.q0:.3g}) m the stabilizer found no (T, L) within "
                                   f"T_min(L), V_max and L_max")
                    break
            wrench = push_tick(h)
            plant.advance(z_i + plan.dz, z_i, t_i, h, wrench, plan)
            t_i += h
            t += h
            m = plant.measure()
            if record_signals:
                log(m, plan.dz, wrench)
            if plant.fallen:
                fall_reason = plant.fall_reason
                break
            if abs(m.x - z_i) > DIVERGED_DISTANCE_M or abs(m.xd) > DIVERGED_SPEED_MPS:
                fall_reason = (f"diverged: |x - z_i| = {abs(m.x - z_i):.3g} m, "
                               f"|xd| = {abs(m.xd):.3g} m/s")
                break
            ended = (yield (t, i, t_i, m, plan)) is STOP
    if not rec.complete:
        close_counts()
    stop_speed = math.nan
    if stopping and fall_reason is None and not ended:
        stand = StepDecision(L=0.0, T=math.inf, p0=math.nan, q0=math.nan)
        t_i = 0.0
        m = plant.measure()
        while t_i < stop_s - 1e-12:
            dz = stabilizer.cop_offset(StepState(m.x, m.xd, z_i, t_i, i + 1, L_prev), stand)
            h = min(plant.dt, stop_s - t_i) if plant.variable_dt else plant.dt
            wrench = push_tick(h)
            plant.advance(z_i + dz, z_i, t_i, h, wrench, StepPlan(stand, dz))
            t_i += h
            t += h
            m = plant.measure()
            if record_signals:
                log(m, dz, wrench)
            if plant.fallen:
                fall_reason = plant.fall_reason
                break
            if (yield (t, i, t_i, m, None)) is STOP:
                ended = True
                break
        stop_speed = abs(m.xd)
    signals = store.finish() if record_signals else {}
    failed = fall_reason is not None and fall_reason.startswith(NUMERICAL_FAILURE_PREFIXES)
    fell = fall_reason is not None and not failed
    return WalkResult(plant=plant.name, stabilizer=stab0.name, omega=w,
                      p_c=stabilizer.p_c, q_c=stabilizer.q_c, L_c=stabilizer.L_c,
                      T_c=stabilizer.T_c, steps=steps, signals=signals, fell=fell,
                      fall_reason=fall_reason,
                      fall_step=i if fall_reason is not None else None, push=push,
                      tol_m=tol_m, tol_cycle_m=tol_cycle_m, stop_speed_mps=stop_speed,
                      n_steps=n_steps, numerical_failure=failed, interrupted=ended,
                      settle_steps=settle_steps, snapshot=snapshot,
                      delivered_impulse_Ns=tuple(0.0 if c in ignored else v for c, v in
                                                 zip(("fx", "fy", "tau"), J_got, strict=True)))
