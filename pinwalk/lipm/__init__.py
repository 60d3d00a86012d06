"""Point-mass walking models of thesis Chapter 2: SWM mathematics and the CWM flow.

* :mod:`.components` — Principal Equation (2-2)/(2-3), p/q transform (2-10)/(2-15).
* :mod:`.step` — in-step flow (2-12)/(2-39), touchdown (2-17), step map (2-19),
  predictor (2-20)–(2-22), per-step quantities of Ch. 3 ((3-2), (3-17), (3-38)–(3-41)).
* :mod:`.cycles` — simple/compound/idle cycles (2-23)–(2-30), limits (2-26)–(2-28),
  stability (2-31)–(2-33).
* :mod:`.cwm` — the Complete Walking Model flow (2-34)–(2-38), (2-40) and Table 2-4.
"""

from pinwalk.lipm.components import (
    from_pq,
    principal_equation_cop,
    principal_equation_cop_momentum,
    to_pq,
)
from pinwalk.lipm.cycles import describe_cycle, idle_cycle, simple_cycle, two_step_cycle
from pinwalk.lipm.step import estimated_initial, flow, predict_next, step_map, touchdown

__all__ = [
    "describe_cycle", "estimated_initial", "flow", "from_pq", "idle_cycle", "predict_next",
    "principal_equation_cop", "principal_equation_cop_momentum", "simple_cycle", "step_map",
    "to_pq", "touchdown", "two_step_cycle",
]
