"""Recording a robot walk's controller and simulator inputs, for offline replays.

Benchmarks, profiling (``scripts/profile_tick.py``) and the tests that compare two
implementations of one computation (the compiled and the NumPy kernels, the reduced and the full
QP) replay the same ticks: :func:`record_robot_walk` walks the multibody robot once and keeps
the inputs of every ``WholeBodyController.solve`` and ``Simulator.step`` call.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from pinwalk.gait import walk
from pinwalk.plants.robot import RobotPlant
from pinwalk.stabilizers import make_stabilizer
from pinwalk.studies.scenarios import cycle_initial_state

__all__ = ["RecordedWalk", "record_robot_walk"]


@dataclass
class RecordedWalk:
    """A recorded robot walk.

    Attributes:
        robot: the :class:`~pinwalk.multibody.model.Robot`; sim_params: its simulator's parameters.
        q0, v0: the state the walk started from.
        controller_inputs: ``(q, v, task)`` of every controller tick.
        sim_inputs: ``(tau, f_ext)`` of every simulator step.
        sim_states: ``(q, v)`` after every simulator step.
        result: the :class:`~pinwalk.gait.WalkResult`.
    """

    robot: object
    sim_params: object
    q0: np.ndarray
    v0: np.ndarray
    controller_inputs: list = field(default_factory=list)
    sim_inputs: list = field(default_factory=list)
    sim_states: list = field(default_factory=list)
    result: object = None


def record_robot_walk(n_steps: int = 4, stabilizer: str = "s2",
                      record_signals: bool = False) -> RecordedWalk:
    """Walk the seven-link robot ``n_steps`` steps under ``stabilizer`` from the cycle (the
    benchmark's walk) and record it (see :class:`RecordedWalk`)."""
    st = make_stabilizer(stabilizer)
    plant = RobotPlant()
    init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
    plant.reset(init)
    rec = RecordedWalk(plant.robot, plant.sim.params, plant.sim.q.copy(), plant.sim.v.copy())
    solve0, step0 = plant.wbc.solve, plant.sim.step

    def solve(q, v, task):
        rec.controller_inputs.append((q.copy(), v.copy(), copy.deepcopy(task)))
        return solve0(q, v, task)

    def step(tau, f_ext=None):
        rec.sim_inputs.append((np.array(tau, dtype=float), copy.deepcopy(f_ext)))
        res = step0(tau, f_ext)
        rec.sim_states.append((plant.sim.q.copy(), plant.sim.v.copy()))
        return res

    plant.wbc.solve, plant.sim.step = solve, step
    rec.result = walk(plant, st, init, n_steps, record_signals=record_signals)
    return rec
