"""Step-level stabilizers of thesis Chapters 3 and 4, all behind :class:`StepStabilizer`.

* ``"s1"`` :class:`CopModulation` — CoP modulation within the step, Section 3-2-2, (3-8).
* ``"s2"`` :class:`StepLength` — step-length feedback, Section 3-2-3, (3-18).
* ``"s3"`` :class:`StepTime` — step-duration feedback, Section 3-2-4, (3-25).
* ``"s4"`` :class:`StepLengthTime` — both, Section 3-2-5, (3-29).
* ``"optimal"`` :class:`OptimalStabilityController` — penalty modified-Newton, Chapter 4.
* ``"capture_point"`` :class:`CapturePointStepping` — baseline, Pratt et al. 2006.
* ``"dcm_qp"`` :class:`DcmStepTimingQP` — baseline, Khadiv et al. 2020 (ProxSuite QP).

Use :func:`make_stabilizer` to build one by name.
"""

from __future__ import annotations

from pinwalk.errors import ParameterError, check_choice
from pinwalk.stabilizers.base import REPLAN_MODES, StepDecision, StepPlan, StepStabilizer, StepState
from pinwalk.stabilizers.capture_point import CapturePointStepping
from pinwalk.stabilizers.cop import CopModulation
from pinwalk.stabilizers.dcm_qp import DcmStepTimingQP
from pinwalk.stabilizers.optimal import OptimalStabilityController
from pinwalk.stabilizers.step_length import StepLength
from pinwalk.stabilizers.step_length_time import StepLengthTime
from pinwalk.stabilizers.step_time import StepTime

__all__ = [
    "STABILIZERS", "make_stabilizer", "StepStabilizer", "StepState", "StepDecision", "StepPlan",
    "REPLAN_MODES", "CopModulation", "StepLength", "StepTime", "StepLengthTime",
    "OptimalStabilityController", "CapturePointStepping", "DcmStepTimingQP",
]

STABILIZERS: dict[str, type[StepStabilizer]] = {
    "s1": CopModulation,
    "s2": StepLength,
    "s3": StepTime,
    "s4": StepLengthTime,
    "optimal": OptimalStabilityController,
    "capture_point": CapturePointStepping,
    "dcm_qp": DcmStepTimingQP,
}


def make_stabilizer(name: str, **kwargs) -> StepStabilizer:
    """Build the stabilizer registered as ``name`` (see :data:`STABILIZERS`) with ``kwargs``.

    Raises:
        ParameterError: for an unknown name, listing the available ones.
    """
    try:
        check_choice("stabilizer", name, STABILIZERS)
    except TypeError:  # an unhashable name
        raise ParameterError(f"stabilizer = {name!r} is not a known stabilizer; available: "
                             f"{', '.join(STABILIZERS)}") from None
    return STABILIZERS[name](**kwargs)
