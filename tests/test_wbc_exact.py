"""The exact active-set path of the whole-body QP equals the QP's optimum.

With at most one foot on the ground the controller solves its QP from the previous tick's
active set with one KKT solve (and checks every optimality condition before accepting it).
This test records the controller's inputs over a short walk and re-solves every tick that took
that path with ProxSuite at eps_abs = 1e-11 (cold start): the accelerations and the torques
must agree. The QP is strictly convex in v̇ and the torques are linear in the solution, so the
two optima coincide up to ProxSuite's tolerance; 1e-6 rad/s² and 1e-4 N·m leave margin above
the measured 1e-10 / 1e-9. (The heel/toe split of f_x is not unique to this precision: only
its sum enters the dynamics, so it is not compared.)
"""

import copy

import numpy as np

from pinwalk.gait import walk
from pinwalk.plants.robot import RobotPlant
from pinwalk.scenarios import cycle_initial_state
from pinwalk.stabilizers import make_stabilizer
from pinwalk.wbc import WholeBodyController


def test_exact_active_set_matches_proxsuite():
    st = make_stabilizer("s2")
    plant = RobotPlant()
    inputs = []
    solve0 = plant.wbc.solve

    def recording_solve(q, v, task):
        inputs.append((q.copy(), v.copy(), copy.deepcopy(task)))
        return solve0(q, v, task)

    plant.wbc.solve = recording_solve
    res = walk(plant, st, cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega), 3,
               record_signals=False)
    assert not res.fell
    w = WholeBodyController(plant.robot)
    checked = 0
    for q, v, task in inputs:
        out = w.solve(q, v, task)
        if w.last_path != "active_set":
            continue
        vdot, tau = w.reference_solution(1e-11)
        assert np.max(np.abs(vdot - out.vdot)) < 1e-6
        assert np.max(np.abs(tau - out.tau)) < 1e-4
        checked += 1
    assert checked > 0.5 * len(inputs)  # most single-support ticks take the exact path
