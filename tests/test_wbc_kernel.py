"""The compiled assembly of the reduced QP (pinwalk/multibody/_wbc_kernel.c) equals the NumPy one.

Both compute, from the same workspace, X = K⁻¹ B, Q = YᵀY, the inequality rows D and the
unconstrained minimiser — the C code with its own LU and Cholesky, NumPy with LAPACK. Over the
controller inputs of a recorded walk (single support, double-support weight transfer, ticks on
both solve paths) they must take the same path and give the same solution. Round-off differs
only through the factorisations: on a tick whose optimum is well conditioned (one foot on the
ground) 1e-9 relative bounds it (measured 1e-13); with two feet down the split of the load
between them is conditioned by the 1e-6 force regularisation only, so there the accelerations
(1e-8) are compared and the torques relative 1e-6 (measured 2e-9).
"""

import numpy as np
import pytest

from pinwalk.multibody import wbc as wbc_mod
from pinwalk.multibody.wbc import FootTask, WbcParams, WbcTask, WholeBodyController

needs_kernel = pytest.mark.skipif(wbc_mod._wbc_kernel is None,
                                  reason="the C extension pinwalk.multibody._wbc_kernel is not built")


@needs_kernel
def test_compiled_assembly_equals_numpy_assembly(recorded_walk):
    robot, inputs = recorded_walk.robot, recorded_walk.controller_inputs
    wc = WholeBodyController(robot, WbcParams(assembly="compiled"))
    wn = WholeBodyController(robot, WbcParams(assembly="numpy"))
    assert wc.assembly == "compiled" and wn.assembly == "numpy"
    paths = set()
    for q, v, task in inputs:
        a, b = wc.solve(q, v, task), wn.solve(q, v, task)
        assert a.path == b.path and a.status == b.status == "solved"
        paths.add(a.path)
        scale = 1.0 + np.max(np.abs(b.tau))
        one_foot = sum(ft.mode != "swing" for ft in task.feet.values()) == 1
        tol = 1e-9 if one_foot else 1e-6
        assert np.max(np.abs(a.tau - b.tau)) <= tol * scale
        assert np.max(np.abs(a.vdot - b.vdot)) <= 1e-8 * (1.0 + np.max(np.abs(b.vdot)))
        assert np.max(np.abs(a.hdot_achieved - b.hdot_achieved)) <= tol * robot.mass * 10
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
