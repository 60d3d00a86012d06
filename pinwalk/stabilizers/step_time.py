"""Motion Cycle Stabilizer 3: successive landing-time (step-duration) change.

Thesis Section 3-2-4, equations (3-25)–(3-28).

Once per step, from the step-initial divergent component (3-25):

    T_i = T_c + (1/ω) ln(1 − k_i e_i / (q_{i,0} e^{ωT_c})),   L_i = L_c,   Δz_i = 0,

equivalently ``e^{ωT_i} = E_c − k_i e_i/q_{i,0}`` with ``e_i = q_{i,0} − q_c``. The closed loop
(3-26) equals that of stabilizer 2: ratio ``E_c − k_i``, convergence interval (3-21), deadbeat at
``k_i = E_c`` (``T_i = T_c + ln(q_c/q_{i,0})/ω``).

``T_i > T_min`` with ``T_min = T_min(L_c) = |L_c|/V_max + T_0`` (thesis choice) bounds the gain
(3-27): ``k_i e_i/q_{i,0} < E_c − e^{ωT_min}``; there is no upper bound on ``T_i``. The
controllable region is (3-28), ``0 < q_{i,0} < L_c/(e^{ωT_min} − 1)`` for a forward cycle.

A state with ``q_{i,0}`` of the opposite sign to ``q_c`` (a backward state for a forward cycle)
has no convergent gain: the decision uses the admissible gain closest to the target (the
minimum-|α| choice, here T_i = T_min) and is flagged ``feasible=False``. ``q_{i,0} = 0`` is
singular (T does not act on q): the decision is the open-loop step (k = 0, T_i = T_c), also
flagged infeasible. Neither case raises.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from pinwalk.errors import check_finite
from pinwalk.params import Cycle, Limits, WalkerParams
from pinwalk.stabilizers.base import StepDecision, StepStabilizer
from pinwalk.stabilizers.step_length import check_gain, clamp_array

__all__ = ["StepTime", "time_gain_limits", "time_gain_bounds_array", "step_duration_array"]


def time_gain_limits(q0: float, q_c: float, margin: float) -> tuple[float, float]:
    """Gain interval of T_i ≥ T_min, thesis (3-27).

    With ``r = (q0 − q_c)/q0`` and ``margin = E_c − e^{ωT_min}``: ``k r < margin``, i.e.
    ``k < margin/r`` for r > 0, ``k > margin/r`` for r < 0, any k for r = 0. Returns an empty
    interval (nan, nan) at the singular ``q0 = 0``.
    """
    if q0 == 0.0:
        return math.nan, math.nan
    r = (q0 - q_c) / q0
    if r > 0.0:
        return -math.inf, margin / r
    if r < 0.0:
        return margin / r, math.inf
    return -math.inf, math.inf


def time_gain_bounds_array(r: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`time_gain_limits` for an array of ``r = (q0 − q_c)/q0`` (the caller masks
    ``q0 = 0``): ``k < margin/r`` where r > 0, ``k > margin/r`` where r < 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        m = margin / r
    return np.where(r < 0.0, m, -math.inf), np.where(r > 0.0, m, math.inf)


def step_duration_array(E: np.ndarray, E_min: float, T_min: float, omega: float) -> np.ndarray:
    """``T = ln(E)/ω`` where ``E > e^{ωT_min}``, else ``T_min`` — the scalar laws' duration from
    ``E = e^{ωT}`` of (3-25)/(3-29), for arrays."""
    ok = E > E_min
    return np.where(ok, np.log(np.where(ok, E, 1.0)) / omega, T_min)


class StepTime(StepStabilizer):
    """Stabilizer 3 of the thesis: step-duration feedback, (3-25).

    Args:
        cycle, walker, limits, replan: see :class:`~pinwalk.stabilizers.base.StepStabilizer`.
        k: fixed target gain [-] inside the convergence interval (3-21); ``None`` (default)
            targets the deadbeat gain E_c.
    """

    name = "s3"

    def __init__(self, cycle: Cycle | None = None, walker: WalkerParams | None = None,
                 limits: Limits | None = None, replan: str = "touchdown", *,
                 k: float | None = None) -> None:
        super().__init__(cycle, walker, limits, replan)
        self.k_target = self.E_c if k is None else check_gain("k", k, self.E_c)
        self.T_min = float(self.limits.T_min(self.L_c))
        self.E_min = math.exp(self.omega * self.T_min)
        self.margin = self.E_c - self.E_min          # e^{ωT_c} − e^{ωT_min}, (3-27)

    def __repr__(self) -> str:
        return (f"StepTime(L_c={self.L_c:g} m, T_c={self.T_c:g} s, k={self.k_target:.6g}, "
                f"T_min={self.T_min:.6g} s, replan={self.replan!r})")

    def gain_limits(self, q0: float) -> tuple[float, float]:
        """Gain interval from T_i > T_min(L_c), thesis (3-27)."""
        return time_gain_limits(check_finite("q0", q0), self.q_c, self.margin)

    def controllable_region(self) -> tuple[float, float]:
        """0 < q_{i,0} < L_c/(e^{ωT_min} − 1) (forward cycle; mirrored if backward), (3-28)."""
        b = self.L_c / (self.E_min - 1.0)
        return (0.0, b) if b > 0.0 else (b, 0.0)

    def decide(self, p0: float, q0: float, L_prev: float = 0.0) -> StepDecision:
        """T_i from (3-25) with k_i = clamp(target, (3-27)), L_i = L_c.

        ``alpha = E_c − k_i`` (3-26); ``feasible`` iff |alpha| < 1.
        """
        p0 = check_finite("p0", p0)
        q0 = check_finite("q0", q0)
        if q0 == 0.0:                               # singular: T does not act on q
            return StepDecision(L=self.L_c, T=self.T_c, p0=p0, q0=q0, alpha=self.E_c,
                                gains={"k": 0.0}, saturated=True, feasible=False,
                                info={"singular": True})
        e = q0 - self.q_c
        r = e / q0
        k = self.k_target
        if r > 0.0:
            hi = self.margin / r
            if k > hi:
                k = hi
        elif r < 0.0:
            lo = self.margin / r
            if k < lo:
                k = lo
        E = self.E_c - k * r
        T = math.log(E) / self.omega if E > self.E_min else self.T_min
        alpha = self.E_c - k
        return StepDecision(L=self.L_c, T=T, p0=p0, q0=q0, alpha=alpha, gains={"k": k},
                            saturated=k != self.k_target, feasible=abs(alpha) < 1.0)

    def decide_batch(self, p0: ArrayLike, q0: ArrayLike,
                     L_prev: ArrayLike = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`decide`: arrays (L_i, T_i) for arrays of (p_{i,0}, q_{i,0})."""
        q0 = np.asarray(q0, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = (q0 - self.q_c) / q0
            k = clamp_array(np.full(q0.shape, self.k_target),
                            *time_gain_bounds_array(r, self.margin))
            T = step_duration_array(self.E_c - k * r, self.E_min, self.T_min, self.omega)
        return np.full(q0.shape, self.L_c), np.where(q0 == 0.0, self.T_c, T)
