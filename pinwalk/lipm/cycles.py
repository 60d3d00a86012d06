"""Motion cycles of the SWM: simple, compound and idle cycles, their limits and stability.

Thesis Section 2-5, equations (2-23)–(2-33).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from pinwalk.errors import CycleInfeasibleError, check_finite, check_range
from pinwalk.params import Limits, WalkerParams

__all__ = [
    "simple_cycle",
    "cycle_from_pq",
    "cycle_from_speed",
    "cycle_speed",
    "cycle_direction",
    "q_upper_tmin_forward",
    "q_lower_tmin_backward",
    "admissible_q_range",
    "lambert_w0_series",
    "two_step_cycle",
    "idle_cycle",
    "iterate_constant",
    "step_map_jacobian",
    "CycleReport",
    "describe_cycle",
]


def simple_cycle(L: ArrayLike, T: ArrayLike, omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Simple (one-step) cycle initial state from (L_c, T_c), thesis (2-23).

    ``p_c = −L_c/(1 − e^{−ωT_c})``, ``q_c = L_c/(e^{ωT_c} − 1)``.
    """
    L = np.asarray(L, dtype=float)
    T = np.asarray(T, dtype=float)
    return L / np.expm1(-omega * T), L / np.expm1(omega * T)


def cycle_from_pq(p: ArrayLike, q: ArrayLike, omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of (2-23): ``L_c = −(p_c + q_c)``, ``T_c = ln(−p_c/q_c)/ω``.

    Real only inside the existence region (2-25); NaN elsewhere.
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = -p / q
        ok = np.isfinite(ratio) & (ratio > 1.0)
        T = np.where(ok, np.log(np.where(ok, ratio, 1.0)) / omega, np.nan)
    return -(p + q), T


def cycle_speed(p: ArrayLike, q: ArrayLike, omega: float) -> np.ndarray:
    """Mean speed of a simple cycle, thesis (2-24): ``V_c = −ω(p_c + q_c)/ln(−p_c/q_c)``."""
    L, T = cycle_from_pq(p, q, omega)
    return L / T


def cycle_from_speed(V: ArrayLike, L: ArrayLike, omega: float) -> tuple[np.ndarray, np.ndarray]:
    """(p_c, q_c) from mean speed and step length, thesis (2-24) inverse (T_c = L_c/V_c)."""
    L = np.asarray(L, dtype=float)
    return simple_cycle(L, L / np.asarray(V, dtype=float), omega)


def cycle_direction(p: float, q: float) -> str:
    """'forward', 'backward' or 'none' by the existence conditions (2-25)."""
    if p < 0 < q and p + q < 0:
        return "forward"
    if q < 0 < p and p + q > 0:
        return "backward"
    return "none"


def q_upper_tmin_forward(p: ArrayLike, omega: float, V_max: float, T_0: float) -> np.ndarray:
    """Upper bound on q_c of a forward cycle from T_c > T_min(L_c), thesis (2-27).

    ``q_c < −(V_max/ω) W₀((ωp_c/V_max) e^{ω(p_c/V_max − T_0)})``. The thesis prints the first
    line of (2-27) with "<" for ">" (spec A3); this is the correct bound. The argument of W₀ is
    ≥ −e^{−1−ωT_0} > −1/e, so the principal branch is real.
    """
    from scipy.special import lambertw  # lazy: scipy.special (~0.3 s) only for the bound

    p = np.asarray(p, dtype=float)
    X = (omega * p / V_max) * np.exp(omega * (p / V_max - T_0))
    return -(V_max / omega) * lambertw(X, 0).real


def q_lower_tmin_backward(p: ArrayLike, omega: float, V_max: float, T_0: float) -> np.ndarray:
    """Lower bound on q_c of a backward cycle, thesis (2-27): the point reflection of the forward
    bound, ``q_c > (V_max/ω) W₀(−(ωp_c/V_max) e^{−ω(p_c/V_max + T_0)})``."""
    from scipy.special import lambertw  # lazy: scipy.special (~0.3 s) only for the bound

    p = np.asarray(p, dtype=float)
    X = -(omega * p / V_max) * np.exp(-omega * (p / V_max + T_0))
    return (V_max / omega) * lambertw(X, 0).real


def admissible_q_range(p: ArrayLike, omega: float, limits: Limits) -> tuple[np.ndarray, np.ndarray]:
    """Admissible forward-cycle band of q_c for each p_c < 0, Fig. 2-12(b), (2-25)–(2-27).

    ``max(0, −L_max − p_c) < q_c < min(−p_c, q_upper_tmin_forward(p_c))``. Where the band is
    empty, lower ≥ upper. (Backward cycles: reflect (p, q) → (−p, −q).)
    """
    p = np.asarray(p, dtype=float)
    lo = np.maximum(0.0, -limits.L_max - p)
    hi = np.minimum(-p, q_upper_tmin_forward(p, omega, limits.V_max, limits.T_0))
    return lo, hi


def lambert_w0_series(x: ArrayLike, n_terms: int = 5) -> np.ndarray:
    """Truncated Taylor series of W₀, thesis (2-28): Σ (−n)^{n−1}/n! xⁿ (radius 1/e)."""
    x = np.asarray(x, dtype=float)
    out = np.zeros_like(x)
    for n in range(1, n_terms + 1):
        out = out + ((-n) ** (n - 1) / math.factorial(n)) * x**n
    return out


def two_step_cycle(L1: float, L2: float, T1: float, T2: float,
                   omega: float) -> tuple[float, float, float, float]:
    """Two-step compound cycle, thesis (2-29): returns (p_c1, q_c1, p_c2, q_c2)."""
    D = -math.expm1(-omega * (T1 + T2))
    Dq = math.expm1(omega * (T1 + T2))
    p1 = -(L1 * math.exp(-omega * T2) + L2) / D
    q1 = (L1 * math.exp(omega * T2) + L2) / Dq
    p2 = -(L2 * math.exp(-omega * T1) + L1) / D
    q2 = (L2 * math.exp(omega * T1) + L1) / Dq
    return p1, q1, p2, q2


def idle_cycle(L: float, T: float, omega: float) -> tuple[float, float]:
    """Symmetric idle (in-place) cycle, thesis (2-30).

    The cycle alternates (p_c, q_c) → (−p_c, −q_c) with steps ±L and equal durations T;
    ``L_c1 = p_c + q_c``, ``T = ln(p_c/q_c)/ω`` ⇒ ``q_c = L/(1 + e^{ωT})``, ``p_c = L − q_c``.
    """
    q = L / (1.0 + math.exp(omega * T))
    return L - q, q


def iterate_constant(p1: ArrayLike, q1: ArrayLike, L: float, T: float, omega: float,
                     k: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form k-th step state under constant (L_c, T_c), thesis (2-31).

    ``p_{k,0} = p_{1,0} − (p_{1,0} + L/(1−e^{−ωT}))(1 − e^{−(k−1)ωT})``,
    ``q_{k,0} = q_{1,0} + (q_{1,0} − L/(e^{ωT}−1))(e^{(k−1)ωT} − 1)``.
    """
    p1 = np.asarray(p1, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    km1 = np.asarray(k, dtype=float) - 1.0
    p = p1 - (p1 + L / -math.expm1(-omega * T)) * (-np.expm1(-km1 * omega * T))
    q = q1 + (q1 - L / math.expm1(omega * T)) * np.expm1(km1 * omega * T)
    return p, q


def step_map_jacobian(T: float, omega: float) -> np.ndarray:
    """∂(p⁺, q⁺)/∂(p, q) of (2-19) = diag(e^{−ωT}, e^{ωT}): a saddle (2-32)/(2-33)."""
    return np.diag([math.exp(-omega * T), math.exp(omega * T)])


@dataclass(frozen=True)
class CycleReport:
    """Everything `pinwalk cycles` prints about a simple cycle."""

    p_c: float
    q_c: float
    L_c: float
    T_c: float
    V_c: float
    omega: float
    direction: str
    eigenvalues: tuple[float, float]
    limits: dict = field(default_factory=dict)
    binding: str = ""

    def as_dict(self) -> dict:
        return {
            "p_c": self.p_c, "q_c": self.q_c, "L_c": self.L_c, "T_c": self.T_c, "V_c": self.V_c,
            "omega": self.omega, "direction": self.direction,
            "eigenvalues": list(self.eigenvalues), "limits": self.limits,
            "binding": self.binding,
        }


def describe_cycle(L: float, T: float, walker: WalkerParams | None = None,
                   limits: Limits | None = None) -> CycleReport:
    """Validate (L_c, T_c) against (2-25)–(2-27) and return the cycle with its limit margins.

    Raises:
        ParameterError / CycleInfeasibleError naming the violated limit and the allowed range.
    """
    walker = walker or WalkerParams()
    limits = limits or Limits()
    L = check_finite("L", L)
    T = check_range("T", T, 0.0, 100.0, lo_open=True, unit="s")
    if L == 0.0:
        raise CycleInfeasibleError("L = 0 m gives no simple cycle (2-25); allowed: 0 < |L| < "
                                   f"L_max = {limits.L_max:.6g} m")
    if abs(L) >= limits.L_max:
        raise CycleInfeasibleError(f"|L| = {abs(L):.6g} m violates (2-26): allowed 0 < |L| < "
                                   f"L_max = {limits.L_max:.6g} m")
    t_min = limits.T_min(L)
    if T <= t_min:
        raise CycleInfeasibleError(f"T = {T:.6g} s violates (2-27): allowed T > T_min(L) = "
                                   f"|L|/V_max + T_0 = {t_min:.6g} s")
    w = walker.omega
    p, q = (float(v) for v in simple_cycle(L, T, w))
    margins = {
        "L_max": {"value_m": abs(L), "limit_m": limits.L_max,
                  "margin": 1.0 - abs(L) / limits.L_max},
        "T_min": {"value_s": T, "limit_s": t_min, "margin": 1.0 - t_min / T},
    }
    binding = min(margins, key=lambda k: margins[k]["margin"])
    return CycleReport(p_c=p, q_c=q, L_c=L, T_c=T, V_c=L / T, omega=w,
                       direction=cycle_direction(p, q),
                       eigenvalues=(math.exp(-w * T), math.exp(w * T)),
                       limits=margins, binding=binding)
