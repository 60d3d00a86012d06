"""One step of the Simplified Walking Model: in-step flow, touchdown jump, step-to-step map.

Thesis Sections 2-3 and 2-4, equations (2-12), (2-13), (2-17), (2-19)–(2-22), (2-39), and the
per-step quantities of Chapter 3: mean speed (3-17), index value p* (3-2), leg distances
D_1, D_2 (3-38)/(3-39), (3-41) and swing speed (3-40).

Every function broadcasts over numpy arrays, so a whole population of states (a push sweep,
a phase-plane grid) goes through one call.
"""

from __future__ import annotations

import contextlib
import math

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "flow",
    "touchdown",
    "step_map",
    "estimated_initial",
    "predict_next",
    "mean_speed",
    "index_p_star",
    "leg_distances",
    "swing_speed",
]


def _a(x: ArrayLike) -> np.ndarray:
    return np.asarray(x, dtype=float)


def _floats(*xs) -> bool:
    """All arguments plain Python floats: the per-tick calls (the stabilizer's plan, the walking
    loop's checks) then take the scalar path of a formula — the same operations in ``math``,
    returning floats, without NumPy's per-call cost of a few microseconds. ``math.exp`` /
    ``expm1`` equal NumPy's to the bit where NumPy calls the C library (as with its AVX2
    build), to an ulp where it has SIMD versions of its own (AVX-512)."""
    return all(type(x) is float for x in xs)


def flow(p0: ArrayLike, q0: ArrayLike, t: ArrayLike, omega: float,
         dz: ArrayLike = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """In-step solution of the SWM with a constant CoP offset, (2-12) and (2-39).

    ``ṗ + ω p = ω Δz``, ``q̇ − ω q = −ω Δz`` ⇒
    ``p(t) = Δz + (p₀ − Δz) e^{−ωt}``, ``q(t) = Δz + (q₀ − Δz) e^{ωt}``.
    With Δz = 0 this is (2-12) and p·q is invariant (2-13).
    """
    p0, q0, t, dz = _a(p0), _a(q0), _a(t), _a(dz)
    return dz + (p0 - dz) * np.exp(-omega * t), dz + (q0 - dz) * np.exp(omega * t)


def touchdown(p_end: ArrayLike, q_end: ArrayLike, L: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Discrete part at touchdown, thesis (2-17): ``p⁺ = p⁻ − L``, ``q⁺ = q⁻ − L``.

    (The thesis's (2-16) prints ``+ẋ/ω`` for p; by (2-15) it is ``−ẋ/ω`` — spec A1. The jump
    itself is the same either way.)
    """
    L = _a(L)
    return _a(p_end) - L, _a(q_end) - L


def step_map(p0: ArrayLike, q0: ArrayLike, L: ArrayLike, T: ArrayLike, omega: float,
             dz: ArrayLike = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Step-to-step equation, thesis (2-19), optionally with a constant CoP offset.

    ``p_{i+1,0} = Δz + (p_{i,0} − Δz) e^{−ωT_i} − L_i``,
    ``q_{i+1,0} = Δz + (q_{i,0} − Δz) e^{ωT_i} − L_i`` (Δz = 0 is the thesis's form).

    Args:
        p0, q0: components at the start of the step [m].
        L: step length L_i = z_{i+1} − z_i [m]. T: step duration [s].
        omega: √(g/h) [1/s]. dz: constant CoP offset over the step [m].
    """
    p, q = flow(p0, q0, T, omega, dz)
    return touchdown(p, q, L)


def estimated_initial(p_t: ArrayLike, q_t: ArrayLike, t_i: ArrayLike,
                      omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Estimated initial conditions of the current step, thesis (2-21).

    ``p^E_{i,0}(t_i) = p(t_i) e^{ωt_i}``, ``q^E_{i,0}(t_i) = q(t_i) e^{−ωt_i}``. (Floats for
    float arguments.)
    """
    if _floats(p_t, q_t, t_i):
        with contextlib.suppress(OverflowError):  # (overflow: NumPy's inf below)
            return p_t * math.exp(omega * t_i), q_t * math.exp(-omega * t_i)
    t_i = _a(t_i)
    return _a(p_t) * np.exp(omega * t_i), _a(q_t) * np.exp(-omega * t_i)


def predict_next(p_t: ArrayLike, q_t: ArrayLike, t_i: ArrayLike, L: ArrayLike, T: ArrayLike,
                 omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Mid-step predictor of the next step's initial state, thesis (2-20)/(2-22).

    ``p_{i+1,0} = p(t_i) e^{−ω(T_i−t_i)} − L_i``, ``q_{i+1,0} = q(t_i) e^{ω(T_i−t_i)} − L_i``.
    Equals (2-19) on an undisturbed step; captures disturbances met before t_i.
    """
    pE, qE = estimated_initial(p_t, q_t, t_i, omega)
    return step_map(pE, qE, L, T, omega)


def mean_speed(p0: ArrayLike, q0: ArrayLike, T: ArrayLike, omega: float) -> np.ndarray:
    """Mean CoM speed over a step, thesis (3-17) (printed with ``t`` for ``T_i`` — spec A5).

    ``V_avg = [p₀(e^{−ωT} − 1) + q₀(e^{ωT} − 1)] / (2T)``.
    """
    T = _a(T)
    return (_a(p0) * np.expm1(-omega * T) + _a(q0) * np.expm1(omega * T)) / (2.0 * T)


def index_p_star(L: ArrayLike, T: ArrayLike, omega: float, dp: ArrayLike = 0.0) -> np.ndarray:
    """Index convergent component p*_i = (−L_i + Δp_i)/(1 − e^{−ωT_i}), thesis (3-2)."""
    return (-_a(L) + _a(dp)) / (-np.expm1(-omega * _a(T)))


def leg_distances(p0: ArrayLike, q0: ArrayLike, L: ArrayLike, T: ArrayLike,
                  omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Leg distances at touchdown predicted on the SWM, thesis (3-38), (3-39), (3-41).

    ``D_1 = x_{T} − z_i = (p₀e^{−ωT} + q₀e^{ωT})/2`` (trailing leg) and
    ``D_2 = z_{i+1} − x_T = L − D_1`` (leading leg). Both must satisfy |D| < L_max/2.
    """
    T = _a(T)
    d1 = 0.5 * (_a(p0) * np.exp(-omega * T) + _a(q0) * np.exp(omega * T))
    return d1, _a(L) - d1


def swing_speed(p0: ArrayLike, q0: ArrayLike, L_prev: ArrayLike, L: ArrayLike, T: ArrayLike,
                omega: float, T_0: float) -> np.ndarray:
    """Mean swing-foot speed relative to the body, thesis (3-40)/(3-41).

    The swing foot travels ``L_{i−1} + L_i`` while the body moves ``x_T − x_0`` in ``T_i − T_0``:
    ``V̄ = [L_{i−1} + L_i − (x_T − x_0)]/(T_i − T_0)`` with
    ``x_T − x_0 = (p₀e^{−ωT} + q₀e^{ωT} − p₀ − q₀)/2``. (A float for float arguments.)
    """
    if _floats(p0, q0, L_prev, L, T) and T != T_0:
        with contextlib.suppress(OverflowError):  # (overflow: NumPy's inf below)
            dx = 0.5 * (p0 * math.expm1(-omega * T) + q0 * math.expm1(omega * T))
            return (L_prev + L - dx) / (T - T_0)
    T = _a(T)
    p0, q0 = _a(p0), _a(q0)
    dx = 0.5 * (p0 * np.expm1(-omega * T) + q0 * np.expm1(omega * T))
    return (_a(L_prev) + _a(L) - dx) / (T - T_0)
