"""Motion Cycle Stabilizer 2: successive step-length change.

Thesis Section 3-2-3, equations (3-18)–(3-24).

Once per step, from the step-initial divergent component (3-18):

    T_i = T_c,   L_i = L_c + k_i (q_{i,0} − q_c),   Δz_i = 0.

The closed loop on the SWM (3-19)/(3-20) is ``(q_{i+1,0} − q_c)/(q_{i,0} − q_c) = E_c − k_i``
with ``E_c = e^{ωT_c}``; it converges for ``E_c − 1 < k_i < E_c + 1`` (3-21) and is deadbeat at
``k_i = E_c``. The step-length limit ``|L_i| < L_max`` bounds the gain (3-23); the gain used is
the admissible one closest to the target (``E_c``, or a user-fixed gain), i.e. the minimum-α
choice of the thesis. The region of controllable ``q_{i,0}`` is (3-24),
``|q_{i,0}| < L_max/(E_c − 1)`` for a forward cycle.

``enforce_L_max=False`` drops (3-23): the thesis's backward-start scenario (Fig. 3-28) only
reproduces that way (spec ch3 A7; its deadbeat first step is L_1 ≈ −1.50 m).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from pinwalk.errors import ParameterError, check_finite
from pinwalk.params import Cycle, Limits, WalkerParams
from pinwalk.stabilizers.base import StepDecision, StepStabilizer

__all__ = ["StepLength", "convergence_interval", "length_gain_limits", "length_gain_bounds",
           "check_gain", "clamp_array"]


def convergence_interval(E_c: float) -> tuple[float, float]:
    """Open gain interval (E_c − 1, E_c + 1) giving |α| < 1, thesis (3-21) (and (3-26), (3-30))."""
    return E_c - 1.0, E_c + 1.0


def check_gain(name: str, k: float, E_c: float) -> float:
    """Raise :class:`ParameterError` unless ``k`` is inside the convergence interval (3-21)."""
    k = check_finite(name, k)
    lo, hi = convergence_interval(E_c)
    if not lo < k < hi:
        raise ParameterError(f"{name} = {k:.6g} is outside the convergence interval "
                             f"({lo:.6g}, {hi:.6g}) = (e^(w T_c) - 1, e^(w T_c) + 1), (3-21)")
    return k


def length_gain_bounds(e, L_c: float, L_max: float):
    """``(−L_max/|e| − L_c/e, L_max/|e| − L_c/e)`` of (3-23) for ``e ≠ 0``.

    Plain arithmetic, so one formula serves the scalar laws (floats) and their ``decide_batch``
    (arrays; the caller masks ``e = 0``).
    """
    a = L_max / abs(e)
    b = L_c / e
    return -a - b, a - b


def length_gain_limits(e: float, L_c: float, L_max: float) -> tuple[float, float]:
    """Gain interval keeping |L_c + k e| < L_max, thesis (3-23).

    ``−L_max/|e| − L_c/e < k < L_max/|e| − L_c/e``; unbounded when ``e = 0``.
    """
    if e == 0.0:
        return -math.inf, math.inf
    return length_gain_bounds(e, L_c, L_max)


def clamp_array(x, lo, hi) -> np.ndarray:
    """Elementwise ``lo if x < lo else hi if x > hi else x`` (the scalar laws' clamp)."""
    return np.where(x < lo, lo, np.where(x > hi, hi, x))


class StepLength(StepStabilizer):
    """Stabilizer 2 of the thesis: step-length feedback, (3-18).

    Args:
        cycle, walker, limits, replan: see :class:`~pinwalk.stabilizers.base.StepStabilizer`.
        k: fixed target gain [-] inside the convergence interval (3-21); ``None`` (default)
            targets the deadbeat gain E_c = e^{ωT_c}.
        enforce_L_max: clip the gain to (3-23) so |L_i| ≤ L_max (default True; see A7).
    """

    name = "s2"

    def __init__(self, cycle: Cycle | None = None, walker: WalkerParams | None = None,
                 limits: Limits | None = None, replan: str = "touchdown", *,
                 k: float | None = None, enforce_L_max: bool = True) -> None:
        super().__init__(cycle, walker, limits, replan)
        self.k_target = self.E_c if k is None else check_gain("k", k, self.E_c)
        self.enforce_L_max = bool(enforce_L_max)
        self.L_max = float(self.limits.L_max)

    def __repr__(self) -> str:
        return (f"StepLength(L_c={self.L_c:g} m, T_c={self.T_c:g} s, k={self.k_target:.6g}, "
                f"enforce_L_max={self.enforce_L_max}, replan={self.replan!r})")

    def gain_limits(self, q0: float) -> tuple[float, float]:
        """Gain interval from |L_i| < L_max, thesis (3-23)."""
        return length_gain_limits(check_finite("q0", q0) - self.q_c, self.L_c, self.L_max)

    def controllable_region(self) -> tuple[float, float]:
        """q_c − (L_max + L_c)/(E_c − 1) < q_{i,0} < q_c + (L_max − L_c)/(E_c − 1), (3-24).

        Unbounded when ``enforce_L_max`` is False (then every q_{i,0} converges in one step).
        """
        if not self.enforce_L_max:
            return -math.inf, math.inf
        d = self.E_c - 1.0
        return self.q_c - (self.L_max + self.L_c) / d, self.q_c + (self.L_max - self.L_c) / d

    def decide(self, p0: float, q0: float, L_prev: float = 0.0) -> StepDecision:
        """L_i = L_c + k_i e_i with k_i = clamp(target, (3-23)), T_i = T_c, thesis (3-18).

        ``alpha = E_c − k_i`` (3-20); ``feasible`` iff |alpha| < 1 (3-21).
        """
        p0 = check_finite("p0", p0)
        q0 = check_finite("q0", q0)
        e = q0 - self.q_c
        k = self.k_target
        if self.enforce_L_max and e != 0.0:
            lo, hi = length_gain_bounds(e, self.L_c, self.L_max)
            if k > hi:
                k = hi
            elif k < lo:
                k = lo
        alpha = self.E_c - k
        return StepDecision(L=self.L_c + k * e, T=self.T_c, p0=p0, q0=q0, alpha=alpha,
                            gains={"k": k}, saturated=k != self.k_target,
                            feasible=abs(alpha) < 1.0)

    def decide_batch(self, p0: ArrayLike, q0: ArrayLike,
                     L_prev: ArrayLike = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`decide`: arrays (L_i, T_i) for arrays of (p_{i,0}, q_{i,0})."""
        q0 = np.asarray(q0, dtype=float)
        e = q0 - self.q_c
        k = np.full(q0.shape, self.k_target)
        if self.enforce_L_max:
            with np.errstate(divide="ignore", invalid="ignore"):
                lo, hi = length_gain_bounds(e, self.L_c, self.L_max)
            k = np.where(e != 0.0, clamp_array(k, lo, hi), k)
        return self.L_c + k * e, np.full(q0.shape, self.T_c)
