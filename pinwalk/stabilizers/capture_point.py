"""Baseline: one-step capture-point stepping.

Reference: J. Pratt, J. Carff, S. Drakunov, A. Goswami, "Capture Point: a step toward humanoid
push recovery", IEEE-RAS Humanoids 2006.

The (instantaneous) capture point is ``ξ = x + ẋ/ω``; relative to the stance-foot centre it is
the thesis's divergent component, ``ξ − z_i = q`` (2-15). Pratt et al. step *onto* the capture
point so the walker comes to rest. For walking on the SWM the rule implemented here is:

* the step duration is fixed, ``T_i = T`` (default T_c);
* at touchdown, predict the capture point at the end of the step,
  ``ξ(T) = z_i + q_{i,0} e^{ωT}`` (2-12), and place the next stance-foot centre at
  ``ξ(T) − offset``:

      L_i = clip(q_{i,0} e^{ωT} − offset, −L_max, L_max),   Δz_i = 0,

  so that, unclipped, the next step starts with ``q_{i+1,0} = offset`` (2-19).
* ``offset = q_c`` (default) returns the walker to the desired cycle in one step;
  ``offset = 0`` is Pratt's literal "step to the capture point" and brings it to rest.

Relation to the thesis, stated plainly: with ``T = T_c`` and ``offset = q_c`` the rule is
``L_i = q_{i,0} E_c − q_c = L_c + E_c (q_{i,0} − q_c)``, which is **exactly stabilizer 2
(3-18) at its deadbeat gain k = E_c**, and clipping |L| ≤ L_max is what S2's gain limit (3-23)
does at its end points. The baseline is therefore a cross-check of S2 through an independent
derivation (capture point instead of gain), not a different controller; it differs from S2 only
through ``offset``/``T`` or S2 with a non-deadbeat gain. In "continuous" replanning it becomes
the usual ICP-tracking step adjustment ``L = q(t) e^{ω(T−t)} − offset`` (2-22).

One-step capture region (clip inactive, so the next step lands exactly):
``(offset − L_max)/e^{ωT} ≤ q_{i,0} ≤ (offset + L_max)/e^{ωT}`` (:meth:`capture_region`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from pinwalk.errors import check_finite, check_range
from pinwalk.params import Cycle, Limits, WalkerParams
from pinwalk.stabilizers.base import StepDecision, StepStabilizer

__all__ = ["CapturePointStepping"]


class CapturePointStepping(StepStabilizer):
    """One-step capture-point stepping (Pratt et al. 2006) on the SWM.

    Args:
        cycle, walker, limits, replan: see :class:`~pinwalk.stabilizers.base.StepStabilizer`.
        offset: desired ICP offset at the next touchdown, q_{i+1,0} [m]; ``None`` = q_c.
        T_step: step duration [s]; ``None`` = T_c. Must be ≥ T_min(L_max) so every step of
            length ≤ L_max is admissible (2-27).
    """

    name = "capture_point"

    def __init__(self, cycle: Cycle | None = None, walker: WalkerParams | None = None,
                 limits: Limits | None = None, replan: str = "touchdown", *,
                 offset: float | None = None, T_step: float | None = None) -> None:
        super().__init__(cycle, walker, limits, replan)
        self.offset = self.q_c if offset is None else check_finite("offset", offset)
        self.L_max = float(self.limits.L_max)
        t_lo = float(self.limits.T_min(self.L_max))
        self.T_step = (self.T_c if T_step is None else
                       check_range("T_step", T_step, t_lo, 100.0, unit="s"))
        self.E_T = math.exp(self.omega * self.T_step)

    def __repr__(self) -> str:
        return (f"CapturePointStepping(L_c={self.L_c:g} m, T_c={self.T_c:g} s, "
                f"offset={self.offset:.6g} m, T_step={self.T_step:g} s, L_max={self.L_max:g} m, "
                f"replan={self.replan!r})")

    def capture_region(self) -> tuple[float, float]:
        """Closed interval of q_{i,0} from which the next step lands unclipped [m]."""
        return (self.offset - self.L_max) / self.E_T, (self.offset + self.L_max) / self.E_T

    def controllable_region(self) -> tuple[float, float]:
        """Open interval of q_{i,0} from which the walker converges to ``offset``.

        Above the capture region the step is clipped, L = L_max, and q ↦ q e^{ωT} − L_max
        decreases iff q < q* = L_max/(e^{ωT} − 1) (its repelling fixed point); it then enters
        the capture region and the next step is deadbeat. Mirrored below. For T = T_c this is
        S2's region (3-24), |q_{i,0}| < L_max/(E_c − 1).
        """
        b = self.L_max / (self.E_T - 1.0)
        return -b, b

    def decide(self, p0: float, q0: float, L_prev: float = 0.0) -> StepDecision:
        """L_i = clip(q_{i,0} e^{ωT} − offset, ±L_max), T_i = T (module docstring)."""
        p0 = check_finite("p0", p0)
        q0 = check_finite("q0", q0)
        L_ideal = q0 * self.E_T - self.offset
        L = min(max(L_ideal, -self.L_max), self.L_max)
        q_next = q0 * self.E_T - L
        e = q0 - self.q_c
        alpha = (q_next - self.q_c) / e if e != 0.0 else 0.0
        return StepDecision(L=L, T=self.T_step, p0=p0, q0=q0, alpha=alpha,
                            gains={"offset": self.offset}, saturated=L != L_ideal,
                            feasible=abs(q_next - self.offset) < abs(q0 - self.offset)
                            or q_next == self.offset,
                            info={"capture_point_rel_m": q0 * self.E_T})

    def decide_batch(self, p0: ArrayLike, q0: ArrayLike,
                     L_prev: ArrayLike = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`decide`: arrays (L_i, T_i) for arrays of (p_{i,0}, q_{i,0})."""
        q0 = np.asarray(q0, dtype=float)
        L = np.clip(q0 * self.E_T - self.offset, -self.L_max, self.L_max)
        return L, np.full(q0.shape, self.T_step)
