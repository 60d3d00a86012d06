"""The protocol every step-level stabilizer implements (thesis Chapters 3 and 4).

A stabilizer maps a measured :class:`StepState` to a :class:`StepPlan`: the length ``L_i`` and
duration ``T_i`` of the current step and the CoP offset ``dz`` to apply now. It never imports a
plant: the same object drives the SWM, the CWM, the torso walker and the multibody robot (the
walking loop :mod:`pinwalk.gait` joins them).

Two replanning modes (spec ch3 A10):

* ``"touchdown"`` (the thesis's setting, default): ``(L_i, T_i)`` are decided once, from the
  measured ``(p_{i,0}, q_{i,0})`` at touchdown, and held for the whole step.
* ``"continuous"`` (the thesis's suggested future work, Ch. 5 item 9): ``(L_i, T_i)`` are
  re-decided every tick from the estimated initial conditions of the current step,
  ``p^E_{i,0}(t_i) = p(t_i) e^{ωt_i}``, ``q^E_{i,0}(t_i) = q(t_i) e^{−ωt_i}`` (2-21), so
  (2-22) is the prediction being controlled.

Subclasses implement :meth:`StepStabilizer.decide` (pure SWM mathematics on step-initial
components) and, where they modulate the CoP within the step, :meth:`StepStabilizer.cop_offset`.

Steps the legs can take ([not in thesis]): on a plant with its own step limits (a robot,
:class:`~pinwalk.lipm.feasibility.StepLimits`) the walking loop sets :attr:`StepStabilizer.
feasibility`, and every decision is projected onto what the legs can do before it is executed
(:meth:`StepStabilizer.project`: the clip rule by default; S4 re-solves its own equation with
the bounds active). A feasible decision is kept as it is; without limits (the point masses)
nothing changes.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from typing import NamedTuple

from pinwalk.errors import ParameterError, check_finite
from pinwalk.lipm.cycles import simple_cycle
from pinwalk.lipm.feasibility import StepFeasibility
from pinwalk.lipm.step import estimated_initial
from pinwalk.params import Cycle, Limits, WalkerParams

__all__ = ["StepState", "StepDecision", "StepPlan", "StepStabilizer", "REPLAN_MODES"]

REPLAN_MODES = ("touchdown", "continuous")


class StepState(NamedTuple):
    """What a stabilizer may measure, in thesis quantities (horizontal = x, height = y).

    Immutable (a named tuple: the walking loop builds one every tick).

    Attributes:
        x: horizontal CoM position [m].
        xd: horizontal CoM velocity [m/s].
        z_i: centre of the stance foot (thesis z_i) [m].
        t_i: time since the touchdown that started this step [s], ≥ 0.
        step: 1-based step index i.
        L_prev: previous step length L_{i−1} = z_i − z_{i−1} [m] (for the swing-speed limit).
        y: CoM height [m] (informative; the SWM stabilizers use the nominal h).
        H: angular momentum about the CoM [kg·m²/s] (informative).
    """

    x: float
    xd: float
    z_i: float
    t_i: float
    step: int
    L_prev: float = 0.0
    y: float = math.nan
    H: float = 0.0

    def pq(self, omega: float) -> tuple[float, float]:
        """Current (p_i, q_i), thesis (2-15)."""
        s = self.x - self.z_i
        return s - self.xd / omega, s + self.xd / omega


@dataclass(frozen=True)
class StepDecision:
    """A stabilizer's choice of (L_i, T_i) for one step, with its diagnostics.

    Attributes:
        L: step length L_i [m]. T: step duration T_i [s].
        p0, q0: the step-initial components the decision was based on [m].
        alpha: predicted contraction ratio of the q error, (q_{i+1,0} − q_c)/(q_{i,0} − q_c).
        gains: the gain(s) used, e.g. {"k": 3.498} or {"k_L": ..., "k_T": ...}.
        saturated: True when a limit (gain interval, CoP range) clipped the ideal choice.
        feasible: False when no admissible gain gives convergence (|alpha| ≥ 1); the plan is
            still executable and the walk reports the divergence as a result.
        info: solver diagnostics (e.g. iterations of the optimal controller).
    """

    L: float
    T: float
    p0: float
    q0: float
    alpha: float = math.nan
    gains: dict = field(default_factory=dict)
    saturated: bool = False
    feasible: bool = True
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class StepPlan:
    """What the walking loop executes now: the step decision plus the CoP offset Δz(t_i)."""

    decision: StepDecision
    dz: float = 0.0

    @property
    def L(self) -> float:
        return self.decision.L

    @property
    def T(self) -> float:
        return self.decision.T


class StepStabilizer(ABC):
    """Base class of the Motion Cycle Stabilizers and the Optimal Stability Controller.

    Args:
        cycle: desired simple cycle (L_c, T_c); must satisfy the limits.
        walker: gravity and nominal height, giving ω = √(g/h).
        limits: L_max, V_max, T_0 and the CoP offset range.
        replan: "touchdown" (default) or "continuous", see the module docstring.
    """

    name: str = "base"
    uses_cop: bool = False
    #: what the plant's legs can do (:class:`~pinwalk.lipm.feasibility.StepFeasibility`), set
    #: by the walking loop from the plant's ``step_limits``; None: decisions are executed as made
    feasibility: StepFeasibility | None = None

    def __init__(self, cycle: Cycle | None = None, walker: WalkerParams | None = None,
                 limits: Limits | None = None, replan: str = "touchdown") -> None:
        self.cycle = cycle or Cycle()
        self.walker = walker or WalkerParams()
        self.limits = limits or Limits()
        if replan not in REPLAN_MODES:
            raise ParameterError(f"replan = {replan!r} is not a replanning mode; allowed: "
                                 f"{', '.join(REPLAN_MODES)}")
        self.cycle.check_feasible(self.limits)
        self.replan = replan
        self.omega = self.walker.omega
        self.L_c = self.cycle.L_c
        self.T_c = self.cycle.T_c
        p_c, q_c = simple_cycle(self.L_c, self.T_c, self.omega)
        self.p_c = float(p_c)
        self.q_c = float(q_c)
        self.E_c = math.exp(self.omega * self.T_c)
        self._decision: StepDecision | None = None
        self._decision_step: int | None = None
        self._plan: StepPlan | None = None
        # a stepping stabilizer's CoP offset is identically zero: one StepPlan per decision
        self._constant_cop = type(self).cop_offset is StepStabilizer.cop_offset

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(L_c={self.L_c:g} m, T_c={self.T_c:g} s, "
                f"omega={self.omega:.6g} 1/s, replan={self.replan!r})")

    # -- the law -----------------------------------------------------------------------------
    @abstractmethod
    def decide(self, p0: float, q0: float, L_prev: float = 0.0) -> StepDecision:
        """Choose (L_i, T_i) from the step-initial components (p_{i,0}, q_{i,0})."""

    def cop_offset(self, state: StepState, decision: StepDecision) -> float:
        """CoP offset Δz(t_i) from the foot centre [m]; zero for the stepping stabilizers."""
        return 0.0

    def controllable_region(self) -> tuple[float, float]:
        """Open interval of q_{i,0} from which the law converges (thesis (3-16), (3-24), ...)."""
        return (-math.inf, math.inf)

    def project(self, d: StepDecision, L_prev: float) -> StepDecision:
        """The decision ``d`` projected onto what the plant's legs can do
        (:attr:`feasibility`): ``d`` itself if it is feasible, else a copy with the clipped
        (L, T) (:meth:`~pinwalk.lipm.feasibility.StepFeasibility.clip`) and in ``info`` the
        asked plan (``L_asked``, ``T_asked``) and what it broke (``projected``)."""
        L, T, broken = self.feasibility.clip(d.L, d.T, d.p0, d.q0, L_prev)
        return self._projected(d, L, T, broken)

    @staticmethod
    def _projected(d: StepDecision, L: float, T: float, broken: list) -> StepDecision:
        if not broken:
            return d
        return replace(d, L=L, T=T, info={**d.info, "L_asked": d.L, "T_asked": d.T,
                                          "projected": list(broken)})

    # -- the protocol the walking loop calls -------------------------------------------------
    def reset(self) -> None:
        """Forget the current step's decision (and any warm start)."""
        self._decision = None
        self._decision_step = None
        self._plan = None

    def plan(self, state: StepState) -> StepPlan:
        """The plan to execute at this instant.

        In "touchdown" mode the decision is made on the first call of each step (t_i = 0 at
        touchdown) and held; in "continuous" mode it is re-made every call from (2-21); with
        :attr:`feasibility` set, each decision is projected (:meth:`project`) once. A
        stabilizer without CoP modulation returns the same (immutable) plan while its decision
        is held.
        """
        x, xd, z_i, t_i, L_prev = state.x, state.xd, state.z_i, state.t_i, state.L_prev
        # one test for the five: a NaN or an infinity makes the sum non-finite (an overflow of
        # finite values only costs the detailed check)
        try:
            finite = math.isfinite(x + xd + z_i + t_i + L_prev)
        except TypeError:  # not a number: check_finite says which
            finite = False
        if not finite:
            for name, value in zip(("x", "xd", "z_i", "t_i", "L_prev"), (x, xd, z_i, t_i, L_prev),
                                   strict=True):
                check_finite(f"state.{name}", value)
        new_step = self._decision is None or self._decision_step != state.step
        if new_step or self.replan == "continuous":
            p, q = state.pq(self.omega)
            if state.t_i > 0.0:
                p, q = (float(v) for v in estimated_initial(p, q, state.t_i, self.omega))
            d = self.decide(p, q, state.L_prev)
            if self.feasibility is not None:
                d = self.project(d, state.L_prev)
            self._decision = d
            self._decision_step = state.step
        decision = self._decision
        assert decision is not None
        if not self._constant_cop:
            return StepPlan(decision, self.cop_offset(state, decision))
        if self._plan is None or self._plan.decision is not decision:
            self._plan = StepPlan(decision)
        return self._plan
