"""Motion Cycle Stabilizer 4: both step length and landing time.

Thesis Section 3-2-5, equations (3-29)–(3-32). (The thesis calls it "the third stabilizer" and
cites (3-25) in two places; it means this one and (3-29) — spec ch3 A6.)

Once per step (3-29):

    T_i = T_c + (1/ω) ln(1 − k_{i,T} e_i / (q_{i,0} e^{ωT_c})),
    L_i = L_c + k_{i,L} e_i,   Δz_i = 0,   e_i = q_{i,0} − q_c.

Closed loop (3-30): ``(q_{i+1,0} − q_c)/(q_{i,0} − q_c) = E_c − (k_{i,L} + k_{i,T})``; it
converges for ``E_c − 1 < k_L + k_T < E_c + 1``. Gain limits (3-31): ``k_L`` from |L_i| < L_max
(3-23), ``k_T`` from T_i > T_min (3-27) with the worst-case ``T_min = T_min(L_max)``, valid for
every admissible step length. Controllable region (3-32): ``|q_{i,0}| < L_max/(e^{ωT_min} − 1)``.

Split of the gain sum ([ASSUMPTION], spec ch3 A12 — the thesis says only "the gains that
minimise α"): the target sum is ``S* = clamp(target, [kL_lo + kT_lo, kL_hi + kT_hi])``;
``split="length_first"`` (default) takes ``k_L = clamp(S*, kL)`` and gives the remainder to
``k_T``; ``split="time_first"`` does the opposite. Length-first makes S4 behave like S2 near the
cycle (T_i = T_c), which keeps the step timing nominal whenever the length suffices.
For ``|q_{i,0}| < eps`` the time channel is singular and ``k_T = 0``.

On a plant with its own step limits ([not in thesis], :meth:`StepLengthTime.project`), a plan
the legs cannot take is replaced by the pair (L_i, T_i) on the boundary of what they can that
comes nearest S4's own target: the q_{i+1,0} of (3-30) with the target gain sum,
q_c + (E_c − k)(q_{i,0} − q_c) (deadbeat: q_c), and among those nearest the asked plan
(:meth:`~pinwalk.lipm.feasibility.StepFeasibility.closest_outcome`, distances in units of
L_c and T_c) — (3-29)'s two channels
re-split with the bounds active instead of clipped one by one.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike

from pinwalk.errors import ParameterError, check_finite, check_range
from pinwalk.params import Cycle, Limits, WalkerParams
from pinwalk.stabilizers.base import StepDecision, StepStabilizer
from pinwalk.stabilizers.step_length import (
    check_gain,
    clamp_array,
    length_gain_bounds,
    length_gain_limits,
)
from pinwalk.stabilizers.step_time import (
    step_duration_array,
    time_gain_bounds_array,
    time_gain_limits,
)

__all__ = ["StepLengthTime", "SPLITS"]

SPLITS = ("length_first", "time_first")


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _split_gains(length_first: bool, target, kL_lo, kL_hi, kT_lo, kT_hi, clamp):
    """(S*, k_L, k_T): the target sum clamped to the sum of the intervals (3-31), split length-
    or time-first (module docstring). ``clamp`` is :func:`_clamp` for floats (the scalar law)
    or :func:`~pinwalk.stabilizers.step_length.clamp_array` for arrays (``decide_batch``)."""
    S = clamp(target, kL_lo + kT_lo, kL_hi + kT_hi)
    if length_first:
        kL = clamp(S, kL_lo, kL_hi)
        return S, kL, clamp(S - kL, kT_lo, kT_hi)
    kT = clamp(S, kT_lo, kT_hi)
    return S, clamp(S - kT, kL_lo, kL_hi), kT


class StepLengthTime(StepStabilizer):
    """Stabilizer 4 of the thesis: step-length and step-duration feedback, (3-29).

    Args:
        cycle, walker, limits, replan: see :class:`~pinwalk.stabilizers.base.StepStabilizer`.
        k: fixed target gain sum k_L + k_T [-] inside the convergence interval (3-30);
            ``None`` (default) targets the deadbeat sum E_c.
        split: "length_first" (default) or "time_first", see the module docstring.
        enforce_L_max: clip k_L to (3-23) (default True; False reproduces the thesis's backward
            scenario the way spec ch3 A7 describes for S2).
        eps: |q_{i,0}| [m] below which the time gain is zero (singularity of (3-29)).
    """

    name = "s4"

    def __init__(self, cycle: Cycle | None = None, walker: WalkerParams | None = None,
                 limits: Limits | None = None, replan: str = "touchdown", *,
                 k: float | None = None, split: str = "length_first",
                 enforce_L_max: bool = True, eps: float = 1e-9) -> None:
        super().__init__(cycle, walker, limits, replan)
        if split not in SPLITS:
            raise ParameterError(f"split = {split!r} is not a gain split; allowed: "
                                 f"{', '.join(SPLITS)}")
        self.k_target = self.E_c if k is None else check_gain("k", k, self.E_c)
        self.split = split
        self.enforce_L_max = bool(enforce_L_max)
        self.eps = check_range("eps", eps, 0.0, 1.0, unit="m")
        self.L_max = float(self.limits.L_max)
        self.T_min = float(self.limits.T_min(self.L_max))
        self.E_min = math.exp(self.omega * self.T_min)
        self.margin = self.E_c - self.E_min

    def __repr__(self) -> str:
        return (f"StepLengthTime(L_c={self.L_c:g} m, T_c={self.T_c:g} s, "
                f"k={self.k_target:.6g}, split={self.split!r}, T_min={self.T_min:.6g} s, "
                f"replan={self.replan!r})")

    def gain_limits(self, q0: float) -> dict[str, tuple[float, float]]:
        """Gain intervals (3-31): k_L (3-23), k_T (3-27) with T_min(L_max), their sum (3-30)."""
        q0 = check_finite("q0", q0)
        e = q0 - self.q_c
        kL = length_gain_limits(e, self.L_c, self.L_max) if self.enforce_L_max else \
            (-math.inf, math.inf)
        kT = (0.0, 0.0) if abs(q0) < self.eps else time_gain_limits(q0, self.q_c, self.margin)
        return {"k_L": kL, "k_T": kT, "sum": (self.E_c - 1.0, self.E_c + 1.0)}

    def controllable_region(self) -> tuple[float, float]:
        """|q_{i,0}| < L_max/(e^{ωT_min(L_max)} − 1), thesis (3-32)."""
        b = self.L_max / (self.E_min - 1.0)
        return -b, b

    def decide(self, p0: float, q0: float, L_prev: float = 0.0) -> StepDecision:
        """(L_i, T_i) from (3-29) with the gains of (3-31) split as configured.

        ``alpha = E_c − k_L − k_T`` (3-30); ``feasible`` iff |alpha| < 1.
        """
        p0 = check_finite("p0", p0)
        q0 = check_finite("q0", q0)
        e = q0 - self.q_c
        inf = math.inf
        # k_L interval, (3-23)
        if self.enforce_L_max and e != 0.0:
            kL_lo, kL_hi = length_gain_bounds(e, self.L_c, self.L_max)
        else:
            kL_lo, kL_hi = -inf, inf
        # k_T interval, (3-27) with T_min(L_max)
        if abs(q0) < self.eps:
            kT_lo = kT_hi = 0.0
            r = 0.0
        else:
            r = e / q0
            if r > 0.0:
                kT_lo, kT_hi = -inf, self.margin / r
            elif r < 0.0:
                kT_lo, kT_hi = self.margin / r, inf
            else:
                kT_lo, kT_hi = -inf, inf
        target = self.k_target
        S, kL, kT = _split_gains(self.split == "length_first", target, kL_lo, kL_hi, kT_lo,
                                kT_hi, _clamp)
        E = self.E_c - kT * r
        T = math.log(E) / self.omega if E > self.E_min else self.T_min
        ksum = kL + kT
        alpha = self.E_c - ksum
        return StepDecision(L=self.L_c + kL * e, T=T, p0=p0, q0=q0, alpha=alpha,
                            gains={"k_L": kL, "k_T": kT}, saturated=S != target,
                            feasible=abs(alpha) < 1.0)

    def project(self, d: StepDecision, L_prev: float) -> StepDecision:
        """``d`` if the legs can take it, else the feasible (L, T) nearest S4's target
        q_{i+1,0} = q_c + (E_c − k)(q_{i,0} − q_c) of (3-30), then nearest ``d`` (module
        docstring); the predicted ratio ``alpha`` and ``feasible`` are those of the new pair."""
        q_target = self.q_c + (self.E_c - self.k_target) * (d.q0 - self.q_c)
        L, T, broken = self.feasibility.closest_outcome(d.L, d.T, d.p0, d.q0, L_prev, q_target,
                                                        self.L_c, self.T_c)
        out = self._projected(d, L, T, broken)
        if out is d:
            return d
        e = d.q0 - self.q_c
        alpha = (d.q0 * math.exp(self.omega * T) - L - self.q_c) / e if e != 0.0 else 0.0
        return replace(out, alpha=alpha, feasible=abs(alpha) < 1.0, saturated=True)

    def decide_batch(self, p0: ArrayLike, q0: ArrayLike,
                     L_prev: ArrayLike = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`decide`: arrays (L_i, T_i) for arrays of (p_{i,0}, q_{i,0})."""
        q0 = np.asarray(q0, dtype=float)
        shape = q0.shape
        inf = math.inf
        e = q0 - self.q_c
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.enforce_L_max:                               # k_L interval, (3-23)
                lo, hi = length_gain_bounds(e, self.L_c, self.L_max)
                nz = e != 0.0
                kL_lo, kL_hi = np.where(nz, lo, -inf), np.where(nz, hi, inf)
            else:
                kL_lo, kL_hi = np.full(shape, -inf), np.full(shape, inf)
            small = np.abs(q0) < self.eps                        # k_T interval, (3-27)
            r = np.where(small, 0.0, e / np.where(small, 1.0, q0))
            lo, hi = time_gain_bounds_array(r, self.margin)
            kT_lo, kT_hi = np.where(small, 0.0, lo), np.where(small, 0.0, hi)
            _, kL, kT = _split_gains(self.split == "length_first", np.full(shape, self.k_target),
                                    kL_lo, kL_hi, kT_lo, kT_hi, clamp_array)
            T = step_duration_array(self.E_c - kT * r, self.E_min, self.T_min, self.omega)
        return self.L_c + kL * e, T
