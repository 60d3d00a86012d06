"""The compiled assembly of the reduced QP (pinwalk/multibody/_wbc_kernel.c) equals the NumPy one.

Both compute, from the same workspace, X = K⁻¹ B, Q = YᵀY (with the load-split weights on its
diagonal), the joint-limit rows' bounds, the inequality rows D and the unconstrained
minimiser — the C code with its own LU and Cholesky, NumPy with LAPACK. Over the controller
inputs of a recorded walk (single support, double-support weight transfer, ticks on both solve
paths, joint-limit rows active on most ProxSuite ticks) they must take the same path, and:

* the joint-limit bounds are the same formula in the same operations: equal bit for bit;
* the QP handed to ProxSuite (H, g, C, lo, up) differs only by the factorisations' round-off:
  1e-12 relative (measured 8e-15);
* on unconstrained ticks (the exact minimiser) one foot down makes the optimum well
  conditioned, 1e-9 relative (measured 9e-14); with two feet down the load split is set by
  the w_tau criterion alone (H's least eigenvalue w_tau/τ_max² ≈ 1.3e-5, against ~20),
  which amplifies the round-off: 1e-8 relative (measured 1e-10), the accelerations 1e-8;
* on ProxSuite ticks the two solves are warm-started from their own (round-off different)
  previous solutions and stop at ProxSuite's tolerance, eps_abs = 1e-6 plus eps_rel = 1e-9
  relative: torques and accelerations 1e-5 relative (measured 8e-14: both usually stop on
  the same iterate).
"""

import numpy as np
import pytest

from pinwalk.multibody import wbc as wbc_mod
from pinwalk.multibody.wbc import N_IN_FEET, FootTask, WbcParams, WbcTask, WholeBodyController

needs_kernel = pytest.mark.skipif(wbc_mod._wbc_kernel is None,
                                  reason="the C extension pinwalk.multibody._wbc_kernel is not built")


def _rel(a, b):
    return float(np.max(np.abs(a - b))) / (1.0 + float(np.max(np.abs(b))))


@needs_kernel
def test_compiled_assembly_equals_numpy_assembly(recorded_walk):
    """(With the active-set step off, so that the constrained ticks reach ProxSuite; the
    step itself: tests/test_wbc_active_set.py.)"""
    robot, inputs = recorded_walk.robot, recorded_walk.controller_inputs
    wc = WholeBodyController(robot, WbcParams(assembly="compiled", exact_active_set=False))
    wn = WholeBodyController(robot, WbcParams(assembly="numpy", exact_active_set=False))
    assert wc.assembly == "compiled" and wn.assembly == "numpy"
    paths = set()
    n_in, nj = wn.n_in, wn.n_joint_rows
    joint_rows = np.r_[N_IN_FEET: N_IN_FEET + nj, n_in + N_IN_FEET: n_in + N_IN_FEET + nj]
    for q, v, task in inputs:
        a, b = wc.solve(q, v, task), wn.solve(q, v, task)
        assert a.path == b.path and a.status == b.status == "solved"
        paths.add(a.path)
        la, lb = wc._lay, wn._lay
        assert la.bnd[joint_rows].tobytes() == lb.bnd[joint_rows].tobytes()
        one_foot = sum(ft.mode != "swing" for ft in task.feet.values()) == 1
        if a.path == "unconstrained":
            assert _rel(a.tau, b.tau) <= (1e-9 if one_foot else 1e-8)
            assert _rel(a.vdot, b.vdot) <= 1e-8
        else:
            for name in ("H", "g", "C"):
                assert _rel(getattr(la, name), getattr(lb, name)) <= 1e-12, name
            for name in ("lo", "up"):
                x, y = getattr(la, name), getattr(lb, name)
                fin = np.abs(y) < 1e19
                assert np.array_equal(fin, np.abs(x) < 1e19)
                assert np.all(np.abs(x - y)[fin] <= 1e-12 * (1.0 + np.abs(y)[fin])), name
            assert _rel(a.tau, b.tau) <= 1e-5 and _rel(a.vdot, b.vdot) <= 1e-5
        assert np.max(np.abs(a.hdot_achieved - b.hdot_achieved)) <= 1e-5 * robot.mass * 10
    assert paths == {"unconstrained", "proxsuite"}


@needs_kernel
def test_kernel_rejects_wrong_inputs(recorded_walk):
    """Wrong buffers reach the kernel as clear errors, never as a crash: a float32
    workspace, a missing argument, a reference given as a list (named by the controller)."""
    r = recorded_walk.robot
    w = WholeBodyController(r)
    q, v = r.q_walking, np.zeros(r.nv)
    with pytest.raises(TypeError, match="ws must be a contiguous array of format 'd'"):
        wbc_mod._wbc_kernel.tick(np.zeros(10, dtype=np.float32), np.zeros(40, dtype=np.int64),
                                 q, v, q, q, q, q, q)
    with pytest.raises(TypeError, match="at least 9 arguments"):
        wbc_mod._wbc_kernel.tick(q, v)
    feet = {"left": FootTask(), "right": FootTask("swing", pos=[0.3, 0.05, 0.0])}
    with pytest.raises(ValueError, match="FootTask.pos/vel/acc must be float64 numpy arrays"):
        w.solve(q, v, WbcTask(np.zeros(3), feet))


def test_assembly_choice_is_validated(recorded_walk):
    with pytest.raises(ValueError, match="assembly"):
        WbcParams(assembly="fortran")
    if wbc_mod._wbc_kernel is None:  # asking for what is not built is a clear error
        with pytest.raises(ValueError, match="not built"):
            WholeBodyController(recorded_walk.robot, WbcParams(assembly="compiled"))
