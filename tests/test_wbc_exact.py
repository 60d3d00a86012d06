"""The reduced (torque-space) QP of the whole-body controller equals the full QP.

The controller eliminates v̇ and the contact forces through the constrained dynamics and solves
a 6-variable QP over τ (the unconstrained minimiser when it is feasible, ProxSuite otherwise).
This test records the controller's inputs over a short walk (single support, the double-support
weight transfer, ticks on both paths) and re-solves every tick as the full problem over
(v̇, λ, τ) with the dynamics as equality rows, by ProxSuite at eps_abs = 1e-11 (cold start).

* Both are minimisers of the same convex problem, so their costs must agree: relative 1e-7
  (measured: 3e-15 on unconstrained ticks, 7e-10 on ProxSuite ticks).
* The reduced solution must be feasible in the full problem (it satisfies the equalities by
  construction; the inequalities to the controller's 1e-6 tolerance, checked via the forces).
* With one foot on the ground the optimum is unique and well conditioned: on unconstrained
  ticks the accelerations agree to 1e-6 rad/s² and the torques to 1e-4 N·m (measured 2e-11 /
  1e-11); on a ProxSuite tick its stopping test leaves a dual residual r, ‖r‖∞ ≤ eps_abs,
  which moves τ by H⁻¹ r (with rows active, by the projection of it, no larger) and v̇ by
  X_v H⁻¹ r: the accelerations agree to eps_abs ‖X_v H⁻¹‖∞ (6e-6–1.3e-5 rad/s² on these
  ticks; measured ≤ 1.5e-6).
* With two feet down the load split is decided by the w_tau criterion, whose curvature
  w_tau/τ_max² ≈ 1.3e-5 is H's least eigenvalue: the optimum is unique, and a dual residual
  ε moves τ by ≤ ε / 1.3e-5 along the internal force — 1e-6 N·m for the full QP (1e-11),
  0.08 N·m for a ProxSuite tick of the controller (1e-6), the exact minimiser exactly. So the
  torques agree to 1e-4 N·m on unconstrained ticks and 0.1 N·m on ProxSuite ticks, the
  accelerations to 1e-5 rad/s². (Before the criterion, torques that differed by an internal
  force of up to 130 N·m had costs equal to 1e-9 and were compared nowhere.)
"""

import numpy as np
import pytest

from pinwalk.multibody.wbc import WbcParams, WholeBodyController


def test_reduced_qp_equals_the_full_qp(recorded_walk):
    robot, inputs = recorded_walk.robot, recorded_walk.controller_inputs
    # ProxSuite to eps_abs alone; the active-set step off so that ProxSuite solves the
    # constrained ticks (the step against the full QP: tests/test_wbc_active_set.py)
    w = WholeBodyController(robot, WbcParams(eps_rel=0.0, exact_active_set=False))
    paths = {"unconstrained": 0, "proxsuite": 0}
    single = 0
    for q, v, task in inputs[::25]:
        out = w.solve(q, v, task)
        assert out.status == "solved"
        paths[out.path] += 1
        ref = w.reference_solution(1e-11)
        assert ref["cost_of_solve"] == pytest.approx(ref["cost"], rel=1e-7, abs=1e-9)
        if sum(ft.mode != "swing" for ft in task.feet.values()) == 1:
            single += 1
            tol = 1e-6
            if out.path == "proxsuite":
                lay = w._lay
                xh = lay.X[: w.nv, : w.na] @ np.linalg.inv(lay.Q[: w.na, : w.na])
                tol = w.params.eps_abs * np.abs(xh).sum(axis=1).max()
            assert np.max(np.abs(ref["vdot"] - out.vdot)) < tol
            assert np.max(np.abs(ref["tau"] - out.tau)) < 1e-4
        else:
            assert np.max(np.abs(ref["vdot"] - out.vdot)) < 1e-5
            tol = 1e-4 if out.path == "unconstrained" else 0.1
            assert np.max(np.abs(ref["tau"] - out.tau)) < tol
        fz = out.forces[:, 1]
        assert fz.min() > -1e-6 and np.all(np.abs(out.tau) <= robot.tau_max + 1e-9)
    assert min(paths.values()) > 0 and single > 0.5 * len(inputs[::25])
