"""The protocol every walkable plant implements, and the shared initial-state description.

A plant is anything the walking loop :mod:`pinwalk.gait` can walk: the SWM, the CWM, the Ch. 3
torso walker and the multibody robot. It receives a CoP reference and a step plan, integrates
its own physics and reports thesis quantities (CoM x, ẋ, height y, angular momentum H). It never
imports a stabilizer.

Axes: the plant reports thesis quantities — horizontal ``x`` forward, height ``y`` (code z up),
angular momentum ``H`` counter-clockwise positive in the X-forward/Y-up plane (for a code frame
with pitch about +y that is ``H = −h_pitch``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

from pinwalk.errors import check_finite, check_range
from pinwalk.lipm.feasibility import StepLimits

__all__ = ["InitialState", "Measurement", "Wrench", "Plant", "StepLimits"]


@dataclass(frozen=True)
class InitialState:
    """Initial condition of a walk, thesis Table 3-1/3-2.

    Attributes:
        x0: horizontal CoM position [m]. xd0: horizontal CoM velocity [m/s].
        z_swing: centre of the foot that is about to swing (thesis z_0) [m].
        z_stance: centre of the stance foot of step 1 (thesis z_1) [m].
        y0: initial CoM height [m]; ``None`` = the walker's nominal h.
        yd0: initial vertical CoM velocity [m/s].
        theta0: initial torso pitch, thesis (counter-clockwise) sense [rad].
        thetad0: initial torso pitch rate [rad/s].
    """

    x0: float = -0.1
    xd0: float = 1.253
    z_swing: float = -0.2
    z_stance: float = 0.0
    y0: float | None = None
    yd0: float = 0.0
    theta0: float = 0.0
    thetad0: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x0", "xd0", "z_swing", "z_stance", "yd0", "theta0", "thetad0"):
            check_finite(name, getattr(self, name))
        if self.y0 is not None:
            check_range("y0", self.y0, 0.0, 100.0, lo_open=True, unit="m")

    @property
    def L_prev(self) -> float:
        """L_0 = z_1 − z_0, the step that ended at t = 0 (for the swing-speed limit (3-40))."""
        return self.z_stance - self.z_swing


@dataclass(frozen=True)
class Wrench:
    """External disturbance at the CoM, thesis convention: forces [N], torque [N·m] (CCW +)."""

    fx: float = 0.0
    fy: float = 0.0
    tau: float = 0.0

    @property
    def is_zero(self) -> bool:
        return self.fx == 0.0 and self.fy == 0.0 and self.tau == 0.0


ZERO_WRENCH = Wrench()


@dataclass
class Measurement:
    """What a plant reports each tick (thesis quantities; see the module docstring)."""

    x: float
    xd: float
    xdd: float = 0.0
    y: float = math.nan
    yd: float = 0.0
    H: float = 0.0
    theta: float = 0.0
    cop: float = math.nan
    extra: dict = field(default_factory=dict)


class Plant(ABC):
    """Base class of every walkable plant.

    Class attributes:
        name: short name used on the command line.
        variable_dt: True if :meth:`advance` accepts any tick length ``0 < h ≤ dt``; the loop
            then ends each step exactly at T_i (point-mass plants). Otherwise it runs fixed ticks.
        time_triggered: True if touchdown happens when t_i reaches T_i (thesis setting); False if
            the plant detects touchdown itself (multibody robot).
        record_signals: set by the walking loop: whether it logs each tick's
            ``Measurement.cop`` and ``Measurement.extra``; a plant whose signals are costly may
            leave them out (NaN, empty) when False.
        step_limits: None, or what this plant's legs can do, as :class:`StepLimits`
            (:mod:`pinwalk.lipm.feasibility`): the walking loop then projects every plan of
            the stabilizer onto it before executing it (:meth:`~pinwalk.stabilizers.base.
            StepStabilizer.project`), and each step's D1, D2 (3-38, 3-39) and V̄_swing (3-40)
            are checked against it too (``StepRecord.robot_limits``), beside the thesis's
            L_max/2 and V_max. None (the point masses): plans are executed as decided.
    """

    name: str = "plant"
    variable_dt: bool = True
    time_triggered: bool = True
    record_signals: bool = True
    step_limits: StepLimits | None = None

    def __init__(self, dt: float = 1e-3) -> None:
        self.dt = check_range("dt", dt, 0.0, 0.1, lo_open=True, unit="s")
        self.fall_reason: str | None = None

    @property
    def fallen(self) -> bool:
        return self.fall_reason is not None

    @abstractmethod
    def reset(self, init: InitialState) -> None:
        """Put the plant in the initial state; the stance foot is at ``init.z_stance``."""

    @abstractmethod
    def measure(self) -> Measurement:
        """The current measurement (after the last :meth:`advance`)."""

    @abstractmethod
    def advance(self, z_cop_ref: float, z_i: float, t_i: float, h: float,
                wrench: Wrench = ZERO_WRENCH, plan=None) -> None:
        """Integrate the plant over one tick of length ``h`` [s].

        Args:
            z_cop_ref: desired CoP z_des = z_i + Δz [m] for this tick.
            z_i: stance-foot centre [m]. t_i: time in the step at the start of the tick [s].
            wrench: external disturbance acting during the tick.
            plan: the current :class:`~pinwalk.stabilizers.base.StepPlan` (used by plants that
                move a swing foot; point masses ignore it).
        """

    def touchdown(self, z_target: float) -> float:
        """Switch support to the foot landing at ``z_target``; return the actual new z_i [m]."""
        return z_target

    def touchdown_detected(self) -> bool:
        """For plants that are not time-triggered: True once the swing foot has landed."""
        return False

    def step_extra(self) -> dict:
        """Per-step diagnostics the plant wants recorded (e.g. measured constraint values)."""
        return {}
