"""Motion Cycle Stabilizer 1: continuous CoP modulation within each step.

Thesis Section 3-2-2, equations (3-8)–(3-16).

The steps are fixed at the desired cycle, ``L_i = L_c``, ``T_i = T_c``, and the CoP is moved on
the stance foot during the step by the divergent-component error (3-8):

    Δz_i(t_i) = k_i e_i(t_i),   e_i(t_i) = q_i(t_i) − q_c e^{ω t_i}.

On the SWM (3-7) the error obeys ``ė = −ω(k−1) e`` (3-9), so ``e(t) = e_0 e^{−ω(k−1)t}`` (3-10)
and, because ``L_c = q_c(e^{ωT_c} − 1)``, the q error contracts by
``α = e^{−ω(k−1)T_c}`` per step (3-11); ``k > 1`` is the convergence interval.

The CoP must stay on the foot, ``Δz_min ≤ Δz ≤ Δz_max`` (3-15). The thesis's simulation gain
``k = 5`` violates (3-15) from its own initial condition (spec ch3 A4); this module offers both
readings:

* ``gain_mode="constant"`` (default, spec recommendation): constant ``k`` with saturation,
  ``Δz = clamp(k e, Δz_min, Δz_max)``. Under saturation ``ė = ω(e − Δz_sat)``, which shrinks
  ``|e|`` iff ``|e| < |Δz_sat|``, so the region of attraction is exactly (3-16).
* ``gain_mode="adaptive"``: a per-step gain ``k_i = min(k, margin · k_sup(q_{i,0}))``, the largest
  admissible gain of (3-15) (shrunk by ``margin`` so the CoP stays strictly inside the foot);
  it must exceed 1. When it does not, the step falls back to the saturated constant law.

The signed convention ``Δz_min < 0 < Δz_max`` is used throughout (spec A3).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from pinwalk.errors import ParameterError, check_finite, check_range
from pinwalk.params import Cycle, Limits, WalkerParams
from pinwalk.stabilizers.base import StepDecision, StepStabilizer, StepState

__all__ = ["CopModulation", "GAIN_MODES"]

GAIN_MODES = ("constant", "adaptive")


class CopModulation(StepStabilizer):
    """Stabilizer 1 of the thesis: CoP modulation with fixed steps, (3-8).

    Args:
        cycle, walker, limits, replan: see :class:`~pinwalk.stabilizers.base.StepStabilizer`;
            ``limits.dz_min``/``dz_max`` [m] are the CoP range on the foot.
        k: CoP gain [-], must lie in the convergence interval k > 1 (3-11). Thesis: 5.
        gain_mode: "constant" (saturated constant gain) or "adaptive" (per-step maximal
            admissible gain of (3-15)), see the module docstring.
        adaptive_margin: fraction of the (3-15) supremum used in adaptive mode, in (0, 1].
    """

    name = "s1"
    uses_cop = True

    def __init__(self, cycle: Cycle | None = None, walker: WalkerParams | None = None,
                 limits: Limits | None = None, replan: str = "touchdown", *, k: float = 5.0,
                 gain_mode: str = "constant", adaptive_margin: float = 0.999) -> None:
        super().__init__(cycle, walker, limits, replan)
        k = check_finite("k", k)
        if not k > 1.0:
            raise ParameterError(f"k = {k:.6g} is outside the convergence interval (1, inf) of "
                                 "stabilizer 1, (3-11)")
        if gain_mode not in GAIN_MODES:
            raise ParameterError(f"gain_mode = {gain_mode!r} is not a gain mode; allowed: "
                                 f"{', '.join(GAIN_MODES)}")
        self.k = k
        self.gain_mode = gain_mode
        self.adaptive_margin = check_range("adaptive_margin", adaptive_margin, 0.0, 1.0,
                                           lo_open=True)
        self.dz_min = float(self.limits.dz_min)
        self.dz_max = float(self.limits.dz_max)

    def __repr__(self) -> str:
        return (f"CopModulation(L_c={self.L_c:g} m, T_c={self.T_c:g} s, k={self.k:g}, "
                f"gain_mode={self.gain_mode!r}, dz=[{self.dz_min:g}, {self.dz_max:g}] m, "
                f"replan={self.replan!r})")

    # -- analysis ---------------------------------------------------------------------------
    def contraction(self, k: float) -> float:
        """Unsaturated per-step ratio α = e^{−ω(k−1)T_c}, thesis (3-11)."""
        return math.exp(-self.omega * (k - 1.0) * self.T_c)

    def gain_limits(self, q0: float) -> tuple[float, float]:
        """Open gain interval keeping the CoP on the foot at t = 0, thesis (3-15).

        ``e_0 > 0``: Δz_min/e_0 < k < Δz_max/e_0; ``e_0 < 0``: Δz_max/e_0 < k < Δz_min/e_0
        (signed Δz_min); ``e_0 = 0``: any k.
        """
        e0 = check_finite("q0", q0) - self.q_c
        if e0 > 0.0:
            return self.dz_min / e0, self.dz_max / e0
        if e0 < 0.0:
            return self.dz_max / e0, self.dz_min / e0
        return -math.inf, math.inf

    def controllable_region(self) -> tuple[float, float]:
        """q_c + Δz_min < q_{i,0} < q_c + Δz_max, thesis (3-16)."""
        return self.q_c + self.dz_min, self.q_c + self.dz_max

    def error_at(self, e0: float, t: float, k: float | None = None) -> float:
        """Exact SWM error e(t) = q(t) − q_c e^{ωt} under the saturated law, (3-9)/(3-10).

        Unsaturated (``Δz_min ≤ k e_0 ≤ Δz_max``): ``e = e_0 e^{−ω(k−1)t}``. Saturated at
        ``u`` (= Δz_max for e_0 > 0, Δz_min for e_0 < 0): ``e = u + (e_0 − u) e^{ωt}`` until
        ``k e = u`` at ``t_1``, then exponential decay from ``u/k``.
        """
        k = self.k if k is None else k
        w = self.omega
        if e0 == 0.0:
            return 0.0
        u = self.dz_max if e0 > 0.0 else self.dz_min
        ke = k * e0
        if self.dz_min <= ke <= self.dz_max:
            return e0 * math.exp(-w * (k - 1.0) * t)
        if abs(e0) >= abs(u):                       # never leaves saturation: diverges
            return u + (e0 - u) * math.exp(w * t)
        # saturated phase ends when e = u/k:  u/k − u = (e0 − u) e^{ω t1}
        t1 = math.log(u * (1.0 - 1.0 / k) / (u - e0)) / w
        if t <= t1:
            return u + (e0 - u) * math.exp(w * t)
        return (u / k) * math.exp(-w * (k - 1.0) * (t - t1))

    # -- the law ----------------------------------------------------------------------------
    def step_gain(self, q0: float) -> tuple[float, bool]:
        """The gain k_i of this step and whether (3-15) clipped it."""
        if self.gain_mode == "constant":
            return self.k, False
        e0 = q0 - self.q_c
        if e0 == 0.0:
            return self.k, False
        u = self.dz_max if e0 > 0.0 else self.dz_min
        k_sup = self.adaptive_margin * u / e0          # largest admissible gain of (3-15)
        if k_sup >= self.k:
            return self.k, False
        if k_sup > 1.0:
            return k_sup, True
        return self.k, True                            # no admissible k > 1: saturate

    def step_gain_batch(self, q0: ArrayLike) -> np.ndarray:
        """Vectorised :meth:`step_gain`: the gains k_i for an array of q_{i,0}."""
        q0 = np.asarray(q0, dtype=float)
        k = np.full(q0.shape, self.k)
        if self.gain_mode == "constant":
            return k
        e0 = q0 - self.q_c
        u = np.where(e0 > 0.0, self.dz_max, self.dz_min)
        with np.errstate(divide="ignore", invalid="ignore"):
            k_sup = self.adaptive_margin * u / e0
        return np.where((e0 == 0.0) | (k_sup >= self.k) | ~(k_sup > 1.0), k, k_sup)

    def decide(self, p0: float, q0: float, L_prev: float = 0.0) -> StepDecision:
        """Fixed steps L_i = L_c, T_i = T_c and the step gain k_i, thesis (3-8).

        ``alpha`` is the exact SWM ratio (q_{i+1,0} − q_c)/(q_{i,0} − q_c) = e(T_c)/e_0 of the
        (possibly saturated) law; (3-11) when unsaturated.
        """
        p0 = check_finite("p0", p0)
        q0 = check_finite("q0", q0)
        e0 = q0 - self.q_c
        k, clipped = self.step_gain(q0)
        ke = k * e0
        saturated = clipped or not (self.dz_min <= ke <= self.dz_max)
        if e0 == 0.0 or not saturated:
            alpha = math.exp(-self.omega * (k - 1.0) * self.T_c)
        else:
            alpha = self.error_at(e0, self.T_c, k) / e0
        return StepDecision(L=self.L_c, T=self.T_c, p0=p0, q0=q0, alpha=alpha,
                            gains={"k": k}, saturated=saturated, feasible=abs(alpha) < 1.0)

    def decide_batch(self, p0: ArrayLike, q0: ArrayLike,
                     L_prev: ArrayLike = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`decide`: arrays (L_i, T_i) = (L_c, T_c) for arrays of (p_{i,0},
        q_{i,0}); the step gains are :meth:`step_gain_batch`."""
        shape = np.shape(q0)
        return np.full(shape, self.L_c), np.full(shape, self.T_c)

    def cop_offset(self, state: StepState, decision: StepDecision) -> float:
        """Δz(t_i) = clamp(k_i (q(t_i) − q_c e^{ωt_i}), Δz_min, Δz_max), thesis (3-8)/(3-15).

        ``q(t_i)`` is computed from the measured state, (2-15).
        """
        w = self.omega
        q = (state.x - state.z_i) + state.xd / w
        dz = decision.gains["k"] * (q - self.q_c * math.exp(w * state.t_i))
        if dz > self.dz_max:
            return self.dz_max
        if dz < self.dz_min:
            return self.dz_min
        return dz
