"""Coming to a stop: a closing step that puts the feet together, then standing still.

Not a thesis law: the thesis walks for ever on a cycle. pinwalk stops a walk (``walk(...,
stop_s=...)``) in three phases: a step onto the instantaneous capture point
(:class:`~pinwalk.stabilizers.capture_point.CapturePointStepping` with offset 0, Pratt et al.
2006, so q_{i+1,0} = 0 and the CoM comes to rest over the new foot), then this
:class:`StandStill` law: one closing step of length 0 (the trailing foot is placed beside the
stance foot) and standing. Throughout, the CoP is driven by divergent-component feedback,
``z = ξ + k (ξ − z_i)`` with ``ξ = x + ẋ/ω`` (so ``ξ̇ = −ω k (ξ − z_i)``), clipped to the foot.
"""

from __future__ import annotations

from pinwalk.errors import check_range
from pinwalk.params import Cycle, Limits, WalkerParams
from pinwalk.stabilizers.base import StepDecision, StepStabilizer, StepState

__all__ = ["StandStill"]


class StandStill(StepStabilizer):
    """Closing step of length 0 and duration T_c, with DCM feedback on the CoP.

    Args:
        gain: the DCM feedback gain k > 0 [-].
    """

    name = "stand_still"
    uses_cop = True

    def __init__(self, cycle: Cycle | None = None, walker: WalkerParams | None = None,
                 limits: Limits | None = None, gain: float = 1.0) -> None:
        super().__init__(cycle, walker, limits, "touchdown")
        self.gain = check_range("gain", gain, 0.0, 100.0, lo_open=True)

    def decide(self, p0: float, q0: float, L_prev: float = 0.0) -> StepDecision:
        return StepDecision(L=0.0, T=self.T_c, p0=p0, q0=q0, alpha=0.0)

    def cop_offset(self, state: StepState, decision: StepDecision) -> float:
        xi_rel = state.x - state.z_i + state.xd / self.omega
        dz = (1.0 + self.gain) * xi_rel
        return min(max(dz, self.limits.dz_min), self.limits.dz_max)
