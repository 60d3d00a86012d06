"""Thesis parameters as frozen, validated dataclasses (thesis Tables 3-1 and 3-2).

Axis convention: the thesis uses X forward / Y up; code uses x forward / **z up**. Every quantity
in these dataclasses is horizontal or a height, so no axis appears explicitly except ``h``
(thesis ``y`` = code ``z``).

Defaults are the thesis's Chapter 3 values: g = 9.8 m/s², h = 1.0 m, L_c = 0.5 m, T_c = 0.4 s,
L_max = 0.75 m, V_max = 3 m/s, T_0 = 0.05 s, CoP offset range ±0.11 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pinwalk.errors import CycleInfeasibleError, ParameterError, check_range

__all__ = ["WalkerParams", "Limits", "Cycle", "PushSpec", "PUSH_SNAP_S", "SIMULATORS",
           "check_robot_options"]

#: simulators of the multibody robot (``--sim``): the project's exact contact simulator
#: (:mod:`pinwalk.multibody.simulator`) and MuJoCo (:mod:`pinwalk.multibody.mujoco_sim`)
SIMULATORS = ("project", "mujoco")


def check_robot_options(plant: str, sim: str, armature: bool) -> None:
    """The options that only the multibody robot has (``--sim`` other than the project's
    simulator, ``--armature``) with another plant: one :class:`ParameterError` line."""
    if armature and plant != "robot":
        raise ParameterError(f"--armature is the multibody robot's rotor inertia: it needs "
                             f"--plant robot, got --plant {plant}")
    if sim != "project" and plant != "robot":
        raise ParameterError(f"--sim {sim} simulates the multibody robot: it needs "
                             f"--plant robot, got --plant {plant}")


@dataclass(frozen=True)
class WalkerParams:
    """Point-mass walker: gravity and nominal CoM height (Assumption 1, (2-4)).

    Attributes:
        g: gravitational acceleration [m/s²], > 0.
        h: nominal (constant) CoM height above the ground [m], > 0.
    """

    g: float = 9.8
    h: float = 1.0

    def __post_init__(self) -> None:
        check_range("g", self.g, 0.0, 1e3, lo_open=True, unit="m/s^2")
        check_range("h", self.h, 0.0, 100.0, lo_open=True, unit="m")

    @property
    def omega(self) -> float:
        """LIPM natural rate ω = √(g/h) [1/s], thesis (2-8)."""
        return math.sqrt(self.g / self.h)


@dataclass(frozen=True)
class Limits:
    """Walker limits (Table 3-1): step length, swing speed, swing overhead, CoP range.

    Attributes:
        L_max: maximum distance between the feet = maximum |step length| [m] (2-26).
        V_max: maximum mean swing-foot speed relative to the body [m/s] (2-27).
        T_0: total swing-foot lift-off + touch-down time [s] (2-27).
        dz_min: most negative (heel-side) CoP offset from the foot centre [m], signed.
        dz_max: most positive (toe-side) CoP offset from the foot centre [m].
    """

    L_max: float = 0.75
    V_max: float = 3.0
    T_0: float = 0.05
    dz_min: float = -0.11
    dz_max: float = 0.11

    def __post_init__(self) -> None:
        check_range("L_max", self.L_max, 0.0, 10.0, lo_open=True, unit="m")
        check_range("V_max", self.V_max, 0.0, 100.0, lo_open=True, unit="m/s")
        check_range("T_0", self.T_0, 0.0, 10.0, unit="s")
        check_range("dz_min", self.dz_min, -1.0, 0.0, unit="m")
        check_range("dz_max", self.dz_max, 0.0, 1.0, unit="m")

    def T_min(self, L: float) -> float:
        """Minimum step duration T_min(L) = |L|/V_max + T_0 [s], thesis (2-27)."""
        return abs(L) / self.V_max + self.T_0


@dataclass(frozen=True)
class Cycle:
    """A desired simple motion cycle, given by its step length and duration (2-23).

    The thesis's primary values are (L_c, T_c) = (0.5 m, 0.4 s) (spec ch3 §1.3 [ASSUMPTION]:
    (L_c, T_c) primary, p_c, q_c derived). Use :func:`pinwalk.lipm.cycles.simple_cycle` for
    (p_c, q_c) and :meth:`check_feasible` to test it against :class:`Limits`.

    Attributes:
        L_c: step length [m]; > 0 forward, < 0 backward, ≠ 0.
        T_c: step duration [s], > 0.
    """

    L_c: float = 0.5
    T_c: float = 0.4

    def __post_init__(self) -> None:
        check_range("L_c", self.L_c, -10.0, 10.0, unit="m")
        if self.L_c == 0.0:
            raise CycleInfeasibleError(
                "L_c = 0 m gives no simple cycle (2-23): use an idle cycle (2-30) for walking "
                "in place; allowed: L_c != 0"
            )
        check_range("T_c", self.T_c, 0.0, 100.0, lo_open=True, unit="s")

    @property
    def V_c(self) -> float:
        """Mean speed V_c = L_c/T_c [m/s], thesis (2-24)."""
        return self.L_c / self.T_c

    def check_feasible(self, limits: Limits) -> None:
        """Raise :class:`CycleInfeasibleError` unless |L_c| < L_max (2-26), T_c > T_min (2-27)."""
        if abs(self.L_c) >= limits.L_max:
            raise CycleInfeasibleError(
                f"|L_c| = {abs(self.L_c):.6g} m violates (2-26): allowed |L_c| < L_max = "
                f"{limits.L_max:.6g} m"
            )
        t_min = limits.T_min(self.L_c)
        if self.T_c <= t_min:
            raise CycleInfeasibleError(
                f"T_c = {self.T_c:.6g} s violates (2-27): allowed T_c > T_min(L_c) = "
                f"|L_c|/V_max + T_0 = {t_min:.6g} s"
            )


#: an overlap of a tick with the pulse shorter than this is round-off of the accumulated push
#: clock (1000 additions of 1 ms are off by ~1e-13 s), not a piece of the pulse [s]
PUSH_SNAP_S = 1e-9


@dataclass(frozen=True)
class PushSpec:
    """The Table 3-2 benchmark push, scaled by ``ratio``: a physical event in time.

    100 % is ΔL_x = +10 N·s, ΔL_y (up) = −10 N·s, ΔH = −10 N·m·s (clockwise), applied as a
    rectangular pulse (spec ch3 §7.1 [ASSUMPTION]) that starts ``t_start_s`` after the start of
    step ``step`` and lasts ``duration_s`` *of time*, whatever the steps do: a step that ends
    before the pulse is over does not end the pulse, so the whole impulse is delivered (a
    controller cannot dodge part of it by ending the push step early). The walking loop keeps
    the push clock τ (time since step ``step`` started) and gives each tick [τ, τ + h) the
    pulse's mean force over the tick (:meth:`overlap_s`), so the delivered impulse is exact.

    Attributes:
        ratio: multiple of the benchmark impulse, ≥ 0.
        step: 1-based index of the step in which the push starts, ≥ 1.
        t_start_s: time after the start of that step at which the push starts [s], ≥ 0.
        duration_s: pulse length [s], > 0.
        impulse_x_Ns, impulse_z_Ns, impulse_pitch_Nms: the 100 % impulses. The thesis's
            angular impulse is counter-clockwise positive in the X-forward/Y-up plane.
    """

    ratio: float = 1.0
    step: int = 7
    t_start_s: float = 0.15
    duration_s: float = 0.05
    impulse_x_Ns: float = 10.0
    impulse_z_Ns: float = -10.0
    impulse_pitch_Nms: float = -10.0

    def __post_init__(self) -> None:
        check_range("push ratio", self.ratio, 0.0, 1e3)
        check_range("push step", self.step, 1, 1e6)
        if int(self.step) != self.step:
            raise ParameterError(f"push step = {self.step!r} must be a whole step index >= 1")
        check_range("push t_start_s", self.t_start_s, 0.0, 100.0, unit="s")
        check_range("push duration_s", self.duration_s, 0.0, 100.0, lo_open=True, unit="s")

    @property
    def force_x_N(self) -> float:
        return self.ratio * self.impulse_x_Ns / self.duration_s

    @property
    def force_z_N(self) -> float:
        return self.ratio * self.impulse_z_Ns / self.duration_s

    @property
    def torque_Nm(self) -> float:
        """Thesis-convention (counter-clockwise positive) torque of the pulse [N·m]."""
        return self.ratio * self.impulse_pitch_Nms / self.duration_s

    @property
    def impulse_Ns(self) -> tuple[float, float, float]:
        """The whole impulse (ΔL_x [N·s], ΔL_y [N·s], ΔH [N·m·s]) at this ratio."""
        return (self.ratio * self.impulse_x_Ns, self.ratio * self.impulse_z_Ns,
                self.ratio * self.impulse_pitch_Nms)

    @property
    def t_end_s(self) -> float:
        """Push-clock time at which the pulse ends [s]."""
        return self.t_start_s + self.duration_s

    def overlap_s(self, tau: float, h: float) -> float:
        """Time [s] of the tick [τ, τ + h) inside the pulse [t_start, t_start + duration);
        τ is the push clock (time since step ``step`` started). Overlaps within
        :data:`PUSH_SNAP_S` of 0 or of h are snapped to 0 or h (round-off of τ)."""
        o = min(tau + h, self.t_end_s) - max(tau, self.t_start_s)
        if o <= PUSH_SNAP_S:
            return 0.0
        return h if o >= h - PUSH_SNAP_S else o
