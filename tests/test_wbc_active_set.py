"""The active-set step of the whole-body controller (``_wbc_kernel.c: active_set_solve`` and its
NumPy reference ``wbc._active_set_numpy``) gives the QP's optimum, checked against ProxSuite.

When the unconstrained minimiser breaks a row, the controller solves the equality-constrained
KKT system of the rows active at the last constrained tick of the same foot modes, adds or
drops rows a few times, and accepts the answer only when it verifies every KKT condition:
each row ``D (τ, 1) ≤ eps_abs``, each multiplier ≥ 0, the stationarity residual within
ProxSuite's own stopping test. A point that satisfies them is the optimum of the convex QP,
so over every constrained tick of a recorded walk (single support with joint-limit rows
active, the double-support weight transfer):

* the full problem over (v̇, λ, τ) solved by ProxSuite at eps_abs = 1e-11 has the same cost,
  relative 1e-7 (the cost is ~1e2–1e5; ProxSuite's reduced solves agree to 7e-10);
* the torques agree to 1e-4 N·m: with one foot down the optimum is well conditioned; with two
  the internal-force direction has curvature w_tau/τ_max² ≈ 1.3e-5, so the reference's dual
  residual 1e-11 moves it by ≤ 1e-6 N·m, and the exact KKT solution has none;
* the ProxSuite path on the same reduced QPs (exact_active_set off) stops when its dual
  residual r is within eps_abs + eps_rel · max(‖H τ‖∞, ‖g‖∞) (1e-6 + 1e-9 · up to 1e5); r moves
  τ by at most ‖H⁻¹ r‖₂ ≤ √n ‖r‖∞ / λ_min(H) — per tick, from that tick's H and g — which
  is the tolerance between the two paths (in double support λ_min ≈ 1.3e-5: ~0.1–1 N·m);
* the compiled and NumPy steps solve the same KKT system with different factorisations:
  1e-8 relative (the conditioning above times double round-off).
"""

import numpy as np
import pytest

from pinwalk.multibody import wbc as wbc_mod
from pinwalk.multibody.wbc import WbcParams, WholeBodyController


def _constrained(recorded_walk):
    """(q, v, task) of the recorded ticks whose unconstrained minimiser is infeasible."""
    w = WholeBodyController(recorded_walk.robot, WbcParams(exact_active_set=False))
    return [(q, v, t) for q, v, t in recorded_walk.controller_inputs
            if w.solve(q, v, t).path == "proxsuite"]


def _double(task) -> bool:
    return all(ft.mode != "swing" for ft in task.feet.values())


@pytest.fixture(scope="module")
def constrained(recorded_walk):
    ticks = _constrained(recorded_walk)
    assert len(ticks) > 100 and sum(_double(t) for _, _, t in ticks) > 0
    return ticks


def test_active_set_solution_is_the_optimum_of_the_full_qp(recorded_walk, constrained):
    robot = recorded_walk.robot
    w = WholeBodyController(robot)
    p = w.params
    kinds = {True: 0, False: 0}
    for q, v, task in constrained:
        out = w.solve(q, v, task)
        assert out.status == "solved" and out.path == "active_set"
        kinds[_double(task)] += 1
        lay = w._lay
        # the KKT conditions, checked here again from the workspace
        tau1 = np.r_[out.tau, 1.0]
        assert np.max(lay.D @ tau1) <= p.eps_abs
        act = lay.act > 0
        assert act.any() and np.all(lay.mu[act] >= 0.0) and np.all(lay.mu[~act] == 0.0)
        na = w.na
        H, g = lay.Q[:na, :na], lay.Q[:na, na]
        grad = H @ out.tau + g + lay.D[act, :na].T @ lay.mu[act]
        scale = max(np.max(np.abs(H @ out.tau)), np.max(np.abs(g)))
        assert np.max(np.abs(grad)) <= p.eps_abs + p.eps_rel * scale * 10
        assert np.all(np.abs(lay.D[act] @ tau1) <= p.eps_abs)  # active rows hold with equality
        ref = w.reference_solution(1e-11)
        assert ref["cost_of_solve"] == pytest.approx(ref["cost"], rel=1e-7, abs=1e-9)
        assert np.max(np.abs(ref["tau"] - out.tau)) < 1e-4
        assert np.max(np.abs(ref["vdot"] - out.vdot)) < 1e-5
    assert min(kinds.values()) > 0


def test_active_set_equals_proxsuite_on_the_reduced_qp(recorded_walk, constrained):
    robot = recorded_walk.robot
    fast = WholeBodyController(robot)
    prox = WholeBodyController(robot, WbcParams(exact_active_set=False))
    p, na = prox.params, prox.na
    for q, v, task in constrained:
        a, b = fast.solve(q, v, task), prox.solve(q, v, task)
        assert a.path == "active_set" and b.path == "proxsuite" and b.status == "solved"
        H, g = prox._lay.H, prox._lay.g
        r = p.eps_abs + p.eps_rel * max(np.max(np.abs(H @ b.tau)), np.max(np.abs(g)))
        tol = np.sqrt(na) * r / np.linalg.eigvalsh(H)[0]
        assert np.linalg.norm(a.tau - b.tau) <= tol


@pytest.mark.skipif(wbc_mod._wbc_kernel is None, reason="the C extension is not built")
def test_compiled_active_set_equals_numpy(recorded_walk, constrained):
    wc = WholeBodyController(recorded_walk.robot, WbcParams(assembly="compiled"))
    wn = WholeBodyController(recorded_walk.robot, WbcParams(assembly="numpy"))
    for q, v, task in constrained:
        a, b = wc.solve(q, v, task), wn.solve(q, v, task)
        assert a.path == b.path == "active_set"
        assert np.array_equal(wc._lay.act, wn._lay.act)
        rel = np.max(np.abs(a.tau - b.tau)) / (1.0 + np.max(np.abs(b.tau)))
        assert rel <= 1e-8


@pytest.mark.parametrize("assembly", ["compiled", "numpy"])
def test_unverified_prediction_goes_to_proxsuite(recorded_walk, constrained, assembly):
    """A prediction that cannot verify (every row active: more rows than torques) leaves the
    tick to ProxSuite, which solves it; with no step allowed to change the set (the working
    set must verify as predicted) the same."""
    if assembly == "compiled" and wbc_mod._wbc_kernel is None:
        pytest.skip("the C extension is not built")
    w = WholeBodyController(recorded_walk.robot, WbcParams(assembly=assembly))
    q, v, task = constrained[len(constrained) // 2]
    ref = w.solve(q, v, task)
    assert ref.path == "active_set"
    w._lay.act[:] = 1.0
    out = w.solve(q, v, task)
    assert out.path == "proxsuite" and out.status == "solved"
    assert np.max(np.abs(out.tau - ref.tau)) < 0.1
    assert w._lay.act.sum() <= w.na  # ProxSuite's active set, the next prediction
    act = w._lay.act.copy()
    w._lay.scal[6] = 0  # no change allowed: the predicted set alone
    w._lay.act[:] = 0.0
    assert w.solve(q, v, task).path == "proxsuite"
    w._lay.act[:] = act
    assert w.solve(q, v, task).path == "active_set"
