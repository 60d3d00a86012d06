"""Open loop: always step with the cycle's (L_c, T_c) — the marginal stability of §2-5-3.

Not a stabilizer: it is the baseline that shows why one is needed. From q_{1,0} = q_c + ε the
error grows as ε e^{(k−1)ωT_c} (2-33).
"""

from __future__ import annotations

import math

from pinwalk.stabilizers.base import StepDecision, StepStabilizer

__all__ = ["OpenLoop"]


class OpenLoop(StepStabilizer):
    """Constant steps (L_c, T_c), thesis (2-31)–(2-33)."""

    name = "open_loop"

    def decide(self, p0: float, q0: float, L_prev: float = 0.0) -> StepDecision:
        return StepDecision(L=self.L_c, T=self.T_c, p0=p0, q0=q0, alpha=self.E_c,
                            feasible=math.isclose(q0, self.q_c, abs_tol=1e-12))

    def controllable_region(self) -> tuple[float, float]:
        return (self.q_c, self.q_c)
