"""Optimal Stability Controller (thesis Chapter 4) on the SWM.

Scenario checks iterate the exact SWM step map (2-19) with (p, q) at each touchdown taken from
the map, and measure the constraints with the exact SWM predictions (3-41) of the step actually
taken, so no tolerance is needed there beyond round-off.
"""

from __future__ import annotations

import math
import random

import pytest

from pinwalk.lipm.step import leg_distances, step_map, swing_speed
from pinwalk.stabilizers.optimal import (
    OptimalStabilityController,
    closed_form_step,
    goal_function,
    penalty_function,
)

W = math.sqrt(9.8)


def pq(x, xd):
    return x - xd / W, x + xd / W


def random_points(n, seed=0):
    rng = random.Random(seed)
    for _ in range(n):
        yield (rng.uniform(0.1, 0.8), rng.uniform(-0.8, 0.8), rng.uniform(-1.2, 1.2),
               rng.uniform(-0.6, 0.6), rng.uniform(-0.7, 0.7), rng.random() < 0.5)


def away_from_kinks(c, T, L, p0, q0, Lp, tol=1e-3):
    """True if no penalty argument s_j is within ``tol`` of its kink (PF is only C¹ there)."""
    o, cv = c.options, c.constraint_values(T, L, p0, q0, Lp)
    Lm2, half2 = c.L_max ** 2, 0.25 * c.L_max ** 2
    s = [1 + (L * L - Lm2) / o["dh1"], 1 + (cv["D1"] ** 2 - half2) / o["dh3"],
         1 + (cv["D2"] ** 2 - half2) / o["dh4"], 1 + (cv["V_swing"] ** 2 - 9.0) / o["dh5"],
         1 + (L * L - 9.0 * (T - 0.05) ** 2) / o["dh6"]]
    return all(abs(x) > tol for x in s)


def test_gradient_hessian_finite_differences():
    """(4-15)–(4-19): exact ∇U, ∇²U vs central differences, relative error < 1e-6.

    h = 1e-6 gives a truncation error O(h²·U''') and round-off O(eps·U/h) ≈ 1e-10 relative;
    points within 1e-3 of a penalty kink (where PF'' jumps) are skipped.
    """
    c = OptimalStabilityController()
    h = 1e-6
    checked = 0
    for T, L, p0, q0, Lp, near in random_points(400):
        if not away_from_kinks(c, T, L, p0, q0, Lp):
            continue
        Wt = (c._w1, c._w2_near, c._w3_near) if near else (c._w1, 0.0, 0.0)
        U, g, H = c.index_derivatives(T, L, p0, q0, Lp, Wt)

        def f(a, b, args=(p0, q0, Lp, Wt)):
            return c.index(a, b, *args)

        def grad(a, b, args=(p0, q0, Lp, Wt)):
            return c.index_derivatives(a, b, *args)[1]

        fd_g = ((f(T + h, L) - f(T - h, L)) / (2 * h), (f(T, L + h) - f(T, L - h)) / (2 * h))
        gp, gm = grad(T + h, L), grad(T - h, L)
        lp, lm = grad(T, L + h), grad(T, L - h)
        fd_H = ((gp[0] - gm[0]) / (2 * h), (gp[1] - gm[1]) / (2 * h), (lp[1] - lm[1]) / (2 * h))
        gs = max(math.hypot(*g), 1.0)
        Hs = max(max(abs(x) for x in H), 1.0)
        assert max(abs(a - b) for a, b in zip(fd_g, g, strict=True)) / gs < 1e-6
        assert max(abs(a - b) for a, b in zip(fd_H, H, strict=True)) / Hs < 1e-6
        assert abs((lp[0] - lm[0]) / (2 * h) - H[1]) / Hs < 1e-6      # symmetry
        checked += 1
    assert checked > 100


def test_index_is_the_composite_of_goal_and_penalty_functions():
    """(4-12) = Σ R_i GF_i + C Σ PF_j with the goals (4-33) and constraints (4-34)."""
    c = OptimalStabilityController()
    o = c.options
    for T, L, p0, q0, Lp, near in random_points(200, seed=1):
        cv = c.constraint_values(T, L, p0, q0, Lp)
        b = q0 * math.exp(W * T)
        U = o["R1"] * goal_function(b - L, c.q_c, o["dg1"])
        if near:
            U += o["r"] * (goal_function(T, c.T_c, o["dg2"]) + goal_function(L, c.L_c, o["dg3"]))
        P = (penalty_function(L * L, c.L_max ** 2, o["dh1"], -1)
             + penalty_function(cv["D1"] ** 2, c.L_max ** 2 / 4, o["dh3"], -1)
             + penalty_function(cv["D2"] ** 2, c.L_max ** 2 / 4, o["dh4"], -1)
             + penalty_function(cv["V_swing"] ** 2, c.V_max ** 2, o["dh5"], -1)
             + penalty_function(L * L - c.V_max ** 2 * (T - c.T_0) ** 2, 0.0, o["dh6"], -1))
        U += o["C"] * P
        Wt = (c._w1, c._w2_near, c._w3_near) if near else (c._w1, 0.0, 0.0)
        assert c.index(T, L, p0, q0, Lp, Wt) == pytest.approx(U, rel=1e-12, abs=1e-12)


def test_penalty_shape():
    """(4-14) with the corrected sign (spec A1): 0 inside the margin, ½ at the limit, growing."""
    assert penalty_function(0.5625 - 0.05 - 1e-9, 0.5625, 0.05, -1) == 0.0
    assert penalty_function(0.3, 0.5625, 0.05, -1) == 0.0
    assert penalty_function(0.5625, 0.5625, 0.05, -1) == pytest.approx(0.5, abs=1e-15)
    vals = [penalty_function(0.5625 + d, 0.5625, 0.05, -1) for d in (0.0, 0.01, 0.05, 0.2)]
    assert vals == sorted(vals) and vals[-1] > vals[0]
    # lower bound (h_2): zero well above L_min², ½ at it
    assert penalty_function(0.1, 0.01, 0.01, +1) == 0.0
    assert penalty_function(0.01, 0.01, 0.01, +1) == pytest.approx(0.5)
    assert goal_function(0.25, 0.2, 0.05) == pytest.approx(0.5)


@pytest.mark.parametrize("eig_mode", ["abs", "clip"])
def test_newton_direction_descends_and_armijo(eig_mode):
    """(4-30): cos θ > 0 for the modified-Newton direction; (4-29) returns α ≤ 1 with (4-27-1)."""
    c = OptimalStabilityController(eig_mode=eig_mode)
    n = 0
    for T, L, p0, q0, Lp, near in random_points(300, seed=2):
        Wt = (c._w1, c._w2_near, c._w3_near) if near else (c._w1, 0.0, 0.0)
        U, g, H = c.index_derivatives(T, L, p0, q0, Lp, Wt)
        gn = math.hypot(*g)
        if gn < 1e-6:
            continue
        P = c.newton_direction(g, H)
        slope = g[0] * P[0] + g[1] * P[1]
        assert -slope / (gn * math.hypot(*P)) > 0.0
        alpha, k, Tt, Lt = c.backtrack(T, L, P[0], P[1], U, slope, p0, q0, Lp, Wt)
        if k <= c.options["max_backtracks"]:
            assert 0.0 < alpha <= 1.0 and Tt > c.T_0
            assert c.index(Tt, Lt, p0, q0, Lp, Wt) <= U + c.options["c1"] * alpha * slope
            n += 1
    assert n > 250


def test_closed_form_4_3():
    """Spec ch4 §2.5 T-U1: (4-3) at the cycle gives (0, 0) and (T_c, L_c); Δ < 0 at both starts."""
    c = OptimalStabilityController()
    sols = closed_form_step(c.p_c, c.q_c, c.p_c, c.q_c, W)
    assert sols[0] == pytest.approx((0.0, 0.0), abs=1e-7)
    assert sols[1] == pytest.approx((c.T_c, c.L_c), abs=1e-12)
    assert closed_form_step(-0.67, 0.47, c.p_c, c.q_c, W) == []
    assert closed_form_step(0.57, -0.37, c.p_c, c.q_c, W) == []
    assert (0.2 + 0.7) ** 2 + 4 * -0.67 * 0.47 == pytest.approx(-0.4496, abs=1e-12)
    assert (0.2 + 0.7) ** 2 + 4 * 0.57 * -0.37 == pytest.approx(-0.0336, abs=1e-12)


def run_swm(ctrl, x0, xd0, L_prev, n=20):
    """Iterate the controller on the SWM; return per-step records."""
    p, q = pq(x0, xd0)
    rec = []
    for i in range(n):
        d = ctrl.decide(p, q, L_prev)
        D1, D2 = (float(v) for v in leg_distances(p, q, d.L, d.T, W))
        V = float(swing_speed(p, q, L_prev, d.L, d.T, W, ctrl.T_0))
        rec.append(dict(step=i + 1, p=p, q=q, L=d.L, T=d.T, D1=D1, D2=D2, V=V, info=d.info))
        p1, q1 = step_map(p, q, d.L, d.T, W)
        p, q, L_prev = float(p1), float(q1), d.L
    rec.append(dict(step=n + 1, p=p, q=q))
    return rec


def steps_to_converge(rec, qc, pc, tq=0.02, tp=0.05):
    """First step index from which |q − q_c| < tq and |p − p_c| < tp for the rest of the run."""
    k = None
    for r in rec:
        ok = abs(r["q"] - qc) < tq and abs(r["p"] - pc) < tp
        k = (k or r["step"]) if ok else None
    return k


@pytest.mark.parametrize("x0,xd0,L_prev", [(-0.1, 1.786, 0.2), (0.1, -1.473, -0.2)],
                         ids=["benchmark", "backward"])
def test_scenarios_converge_within_limits(x0, xd0, L_prev):
    """Table 3-2 start (S4's) and the backward start: converge to the forward cycle, every step
    within |L| < L_max, T > T_min(L), |V̄_swing| < V_max, |D_1|, |D_2| < L_max/2 (3-41)."""
    c = OptimalStabilityController()
    rec = run_swm(c, x0, xd0, L_prev)
    for r in rec[:-1]:
        assert abs(r["L"]) < c.L_max
        assert r["T"] > abs(r["L"]) / c.V_max + c.T_0
        assert abs(r["V"]) < c.V_max
        assert abs(r["D1"]) < c.L_max / 2 and abs(r["D2"]) < c.L_max / 2
    k = steps_to_converge(rec, c.q_c, c.p_c)
    assert k is not None and k <= 12
    assert abs(rec[-1]["q"] - c.q_c) < 1e-6 and abs(rec[-1]["p"] - c.p_c) < 1e-3
    assert rec[-2]["L"] == pytest.approx(c.L_c, abs=1e-5)
    assert rec[-2]["T"] == pytest.approx(c.T_c, abs=1e-5)
    if x0 > 0:
        assert rec[0]["L"] < 0.0            # the backward start first steps backward
    assert all(r["info"]["converged"] for r in rec[:-1])


def test_small_E_deadlocks():
    """Spec A6: with E = 0.1 the switching rule (4-10) never turns on; q locks onto q_c while
    p settles away from p_c — the reason the default E is large."""
    c = OptimalStabilityController(E=0.1)
    rec = run_swm(c, -0.1, 1.786, 0.2)
    assert abs(rec[-1]["q"] - c.q_c) < 1e-6
    assert abs(rec[-1]["p"] - c.p_c) > 0.1


def test_safe_answer_when_not_converged():
    """A capped solve returns the best hard-feasible iterate seen, flagged converged=False
    (from (T_c, L_c) the first feasible iterate of this start appears at iteration 5)."""
    c = OptimalStabilityController(max_iter=6)
    p0, q0 = pq(-0.1, 1.786)
    d = c.decide(p0, q0, 0.2)
    assert d.info["converged"] is False
    assert math.isfinite(d.T) and d.T > c.T_0 and math.isfinite(d.L)
    assert c.hard_feasible(d.T, d.L, p0, q0, 0.2)
    assert {"iterations", "grad_norm", "converged"} <= set(d.info)


def test_warm_start_and_reset():
    c = OptimalStabilityController()
    p0, q0 = pq(-0.1, 1.786)
    d1 = c.decide(p0, q0, 0.2)
    d2 = c.decide(p0, q0, 0.2)
    assert d2.info["iterations"] <= 1
    assert (d2.T, d2.L) == pytest.approx((d1.T, d1.L), abs=1e-6)
    c.reset()
    assert c._warm is None


def test_at_cycle_returns_cycle():
    c = OptimalStabilityController()
    d = c.decide(c.p_c, c.q_c, c.L_c)
    assert (d.T, d.L) == pytest.approx((c.T_c, c.L_c), abs=1e-9)
    assert d.info["converged"] and d.info["near"]


def test_L_min_option():
    c = OptimalStabilityController(L_min=0.1)
    rec = run_swm(c, 0.1, -1.473, -0.2)
    assert all(abs(r["L"]) >= 0.1 for r in rec[:-1])
    assert abs(rec[-1]["q"] - c.q_c) < 1e-3


def test_bad_options():
    from pinwalk.errors import ParameterError
    with pytest.raises(ParameterError, match="unknown option"):
        OptimalStabilityController(foo=1.0)
    with pytest.raises(ParameterError, match="C = -1"):
        OptimalStabilityController(C=-1.0)
    with pytest.raises(ParameterError, match="eig_mode"):
        OptimalStabilityController(eig_mode="flip")
    with pytest.raises(ParameterError, match="L_min"):
        OptimalStabilityController(L_min=0.6)


def _post_push_line_search_failure():
    """Walk the Table 3-2 benchmark with the 120 % push, controller once per step (the thesis's
    mode, printed clock), and return the first post-push step state (p0, q0, L_prev) at which
    the modified-Newton solve from (T_c, L_c) fails its line search."""
    from pinwalk.studies.reproduce import run_case

    res = run_case("optimal", "printed", 1.2)
    for s, prev in zip(res.steps[7:], res.steps[6:], strict=False):
        c = OptimalStabilityController()
        T, L, info = c.solve(s.p0, s.q0, prev.L)
        if info["reason"] == "line_search":
            return s.p0, s.q0, prev.L, (T, L)
    raise AssertionError("no line-search failure after the 120 % push")


def test_fallback_plan_after_the_120_percent_push_is_executable():
    """Issue 17, item 5: after the 120 % push the solver's line search fails and its iterate
    is a degenerate plan (T at T_0, an impossible swing speed); decide() returns instead a safe
    plan with T ≥ T_min(L) = |L|/V_max + T_0 (2-27) and |V̄_swing| ≤ V_max (3-41), flagged."""
    from pinwalk.lipm.step import swing_speed

    p0, q0, L_prev, (T_raw, L_raw) = _post_push_line_search_failure()
    c = OptimalStabilityController()
    assert not c.executable(T_raw, L_raw, p0, q0, L_prev)     # what used to be walked
    d = c.decide(p0, q0, L_prev)
    assert d.info["optimal_fallback"] and d.info["fallback_rule"] in ("hard_feasible",
                                                                      "executable")
    assert d.T >= abs(d.L) / c.V_max + c.T_0
    assert abs(float(swing_speed(p0, q0, L_prev, d.L, d.T, c.omega, c.T_0))) <= c.V_max
    assert abs(d.L) <= c.L_max and not d.info.get("degenerate")


def test_safe_plan_is_the_best_hard_feasible_grid_point():
    """When hard-feasible points exist the safe plan is one of them, and no point of the
    fallback grid that satisfies every hard constraint has a lower goal part of U."""
    c = OptimalStabilityController()
    p0, q0, L_prev = -0.677, 0.549, 0.461        # a post-push state (no plan lowers q)
    T, L, rule = c.safe_plan(p0, q0, L_prev)
    assert rule == "hard_feasible" and c.hard_feasible(T, L, p0, q0, L_prev)
    G = c._grid(p0, q0, L_prev)
    W1, W2, W3 = c.weights(p0, q0)
    goal = 0.5 * W1 * (q0 * math.exp(c.omega * T) - L - c.q_c) ** 2
    assert goal <= G["goal"][G["hard"]].min() + 1e-12
    assert c.lowest_next_q(p0, q0, L_prev) > q0   # beyond once-per-step recovery


def test_a_degenerate_plan_is_never_walked_by_a_point_mass():
    """From a state where no (T, L) is executable (the body at ~5 m/s ahead of a short last
    step: V̄_swing ≤ V_max needs the foot faster than T ≥ T_min(L) allows), the controller flags
    its plan degenerate and the walking loop ends the walk as a fall instead of letting the
    point mass, which has no legs to fail, walk it."""
    from pinwalk.gait import walk
    from pinwalk.plants.base import InitialState
    from pinwalk.plants.swm import SwmPlant

    c = OptimalStabilityController()
    p0, q0, L_prev = -0.646, 2.472, 0.09
    d = c.decide(p0, q0, L_prev)
    assert d.info["degenerate"] and not c.executable(d.T, d.L, p0, q0, L_prev)
    init = InitialState(x0=0.5 * (p0 + q0), xd0=0.5 * W * (q0 - p0), z_swing=-L_prev,
                        z_stance=0.0)
    r = walk(SwmPlant(), OptimalStabilityController(), init, 3)
    assert r.fell and "no executable step" in r.fall_reason
    s = r.summary()
    assert s["degenerate_plans"] == 0 and s["degenerate_plans_refused"] == 1
    assert r.steps[0].degenerate_plan


@pytest.mark.slow
def test_a_robot_walks_a_degenerate_plan_and_falls_physically():
    """The same kind of state on the seven-link robot (CoM over the stance foot at 5 m/s, q =
    1.6 m, a 0.1 m last step): the controller's plan is degenerate, and the robot, whose legs
    and contacts decide what the plan becomes, walks it — and falls by a physical cause (a body
    on the ground or the pelvis low), not by a verdict of the walking loop; its joints stay
    within their limits throughout."""
    from limits import assert_within_joint_limits

    from pinwalk.gait import walk
    from pinwalk.multibody.model import load_robot
    from pinwalk.multibody.simulator import FALL_KINDS
    from pinwalk.plants.base import InitialState
    from pinwalk.plants.robot import RobotPlant
    from pinwalk.studies.sweep import fall_kind

    p0, q0, L_prev = -1.6, 1.6, 0.1
    c = OptimalStabilityController()
    assert c.decide(p0, q0, L_prev).info["degenerate"]
    init = InitialState(x0=0.0, xd0=0.5 * c.omega * (q0 - p0), z_swing=-L_prev, z_stance=0.0)
    plant = RobotPlant(load_robot("seven_link"))
    r = walk(plant, OptimalStabilityController(), init, 3, record_signals=True)
    assert r.fell and fall_kind(r) in FALL_KINDS, r.fall_reason
    assert "no executable step" not in r.fall_reason
    assert r.steps[0].degenerate_plan and r.steps[0].degenerate_executed
    s = r.summary()
    assert s["degenerate_plans_executed"] >= 1 and s["degenerate_plans_refused"] == 0
    assert_within_joint_limits(r.signals, plant.robot)
