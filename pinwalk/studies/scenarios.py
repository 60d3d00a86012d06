"""The thesis's named scenarios: benchmark initial conditions (Tables 3-1, 3-2, Ch. 4).

Each Chapter 3 stabilizer starts "near the upper limit of its boundary initial conditions"
(spec ch3 §5): x₀ = −0.1 m, swing foot z₀ = −0.2 m, stance foot z₁ = 0 and a stabilizer-specific
ẋ₀ (x₀, ẋ₀ primary, spec ch3 A17). On the physical (torso) model also y₀ = 0.95 m and
θ₀ = −10°. The optimal controller uses S4's start (Ch. 4 Scenario A). Scenario B is the far
backward start x₀ = +0.1, ẋ₀ = −1.473, z₀ = +0.2.
"""

from __future__ import annotations

import math

from pinwalk.errors import ParameterError
from pinwalk.plants.base import InitialState

__all__ = ["BENCHMARK_XD0", "benchmark_initial_state", "backward_initial_state",
           "cycle_initial_state"]

#: ẋ₀ [m/s] of each stabilizer's benchmark run (Table 3-1 / Figs. 3-1…3-12, 4-9)
BENCHMARK_XD0 = {"s1": 1.253, "s2": 1.222, "s3": 1.895, "s4": 1.786, "optimal": 1.786}

#: Table 3-2 initial posture of the physical model
TORSO_Y0_M = 0.95
TORSO_THETA0_RAD = math.radians(-10.0)


def benchmark_initial_state(stabilizer: str, physical: bool = False,
                            xd0: float | None = None, x0: float = -0.1) -> InitialState:
    """The Table 3-1/3-2 start of ``stabilizer`` (``physical`` adds y₀, θ₀ of Table 3-2)."""
    if xd0 is None:
        if stabilizer not in BENCHMARK_XD0:
            raise ParameterError(f"no benchmark initial velocity for stabilizer {stabilizer!r}; "
                                 f"known: {', '.join(BENCHMARK_XD0)} (or give xd0)")
        xd0 = BENCHMARK_XD0[stabilizer]
    if physical:
        return InitialState(x0=x0, xd0=xd0, z_swing=-0.2, z_stance=0.0, y0=TORSO_Y0_M,
                            theta0=TORSO_THETA0_RAD)
    return InitialState(x0=x0, xd0=xd0, z_swing=-0.2, z_stance=0.0)


def backward_initial_state(physical: bool = False) -> InitialState:
    """Far backward start of §3-3-5 / Ch. 4 Scenario B: (p, q) ≈ (0.57, −0.37)."""
    if physical:
        return InitialState(x0=0.1, xd0=-1.473, z_swing=0.2, z_stance=0.0, y0=TORSO_Y0_M,
                            theta0=TORSO_THETA0_RAD)
    return InitialState(x0=0.1, xd0=-1.473, z_swing=0.2, z_stance=0.0)


def cycle_initial_state(p_c: float, q_c: float, L_c: float, omega: float) -> InitialState:
    """A start exactly on the cycle: s = (p_c + q_c)/2, ẋ = ω(q_c − p_c)/2, z₀ = −L_c."""
    return InitialState(x0=0.5 * (p_c + q_c), xd0=0.5 * omega * (q_c - p_c), z_swing=-L_c,
                        z_stance=0.0)
