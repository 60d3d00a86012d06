"""Motion Cycle Stabilizers S1–S4 (thesis Section 3-2) on the SWM, as properties of the thesis.

All closed-loop checks use the exact SWM step map (2-19) / flow (2-12), (2-39), so the
tolerances only cover floating-point round-off (≈1e-15 relative per operation, amplified by at
most e^{ωT} ≈ 3.5 per step) unless stated otherwise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from pinwalk.errors import CycleInfeasibleError, ParameterError
from pinwalk.lipm.step import index_p_star, step_map
from pinwalk.params import Cycle, Limits
from pinwalk.stabilizers import (
    STABILIZERS,
    CopModulation,
    OptimalStabilityController,
    StepLength,
    StepLengthTime,
    StepState,
    StepTime,
    make_stabilizer,
)

W = math.sqrt(9.8)


def pq(x: float, xd: float) -> tuple[float, float]:
    return x - xd / W, x + xd / W


def swm_step(stab, p0, q0):
    """One closed-loop SWM step of a stepping stabilizer (Δz = 0)."""
    d = stab.decide(p0, q0)
    p1, q1 = step_map(p0, q0, d.L, d.T, W)
    return float(p1), float(q1), d


def s1_step_ode(stab: CopModulation, p0: float, q0: float, rtol: float = 1e-12):
    """One S1 step integrated numerically through ``cop_offset`` (the law the walking loop runs).

    The state is (p, e) with e = q − q_c e^{ωt}, so the relative tolerance applies to the small
    error itself: ṗ = −ωp + ωΔz, ė = ωe − ωΔz (3-7), Δz from the stabilizer on the measured
    state (x − z_i = (p+q)/2, ẋ = ω(q−p)/2, (2-15)).
    """
    d = stab.decide(p0, q0)
    qc = stab.q_c

    def rhs(t, y):
        p, e = y
        q = e + qc * math.exp(W * t)
        s = StepState(x=0.5 * (p + q), xd=0.5 * W * (q - p), z_i=0.0, t_i=t, step=1)
        dz = stab.cop_offset(s, d)
        return [-W * p + W * dz, W * e - W * dz]

    # The clamp of (3-8) makes the right-hand side kink where k e crosses a CoP bound; an
    # embedded Runge-Kutta error estimate assumes smoothness, so a step across the kink can be
    # off by far more than rtol (1e-9 here, at rtol 1e-12). Integrate the smooth pieces
    # separately: stop at each crossing (terminal event) and restart from it.
    k = d.gains["k"]
    bounds = [stab.dz_min, stab.dz_max]
    t0, y0 = 0.0, [p0, q0 - qc]
    while True:
        events = [lambda t, y, b=b: k * y[1] - b for b in bounds]
        for ev in events:
            ev.terminal = True
        # max_step: the state at an event comes from the dense-output interpolant, less
        # accurate than the steps; short steps keep it at the steps' accuracy
        sol = solve_ivp(rhs, (t0, d.T), y0, method="DOP853", rtol=rtol, atol=1e-16,
                        events=events, max_step=d.T / 100)
        if sol.status != 1:  # reached d.T
            break
        # restart at the kink, without the bound just crossed (it would fire again at once)
        hit = next(n for n, te in enumerate(sol.t_events) if len(te))
        bounds.pop(hit)
        t0, y0 = float(sol.t[-1]), sol.y[:, -1]
    pT, eT = sol.y[:, -1]
    qT = eT + qc * math.exp(W * d.T)
    return pT - d.L, qT - d.L, d


# -- thesis numbers (spec ch3 §1.3, §4.5) -------------------------------------------------------
def test_benchmark_numbers():
    s2, s3, s4 = StepLength(), StepTime(), StepLengthTime()
    assert s2.omega == pytest.approx(3.130495, abs=1e-6)
    assert s2.E_c == pytest.approx(3.498023, abs=1e-6)
    assert s2.controllable_region()[1] == pytest.approx(0.30024, abs=1e-5)
    assert s2.controllable_region()[0] == pytest.approx(-0.30024, abs=1e-5)
    assert s3.T_min == pytest.approx(0.216667, abs=1e-6)
    assert s3.controllable_region() == pytest.approx((0.0, 0.51521), abs=1e-5)
    assert s4.T_min == pytest.approx(0.30, abs=1e-12)
    assert s4.controllable_region()[1] == pytest.approx(0.48145, abs=1e-5)
    lo, hi = s2.E_c - 1, s2.E_c + 1
    assert (lo, hi) == pytest.approx((2.498, 4.498), abs=1e-3)
    s1 = CopModulation()
    assert s1.contraction(5.0) == pytest.approx(0.00668, abs=1e-5)
    assert s1.controllable_region() == pytest.approx((0.0902, 0.3102), abs=1e-4)


# -- per-step contraction equals the analytic ratio -----------------------------------------------
@pytest.mark.parametrize("e0", [0.02, -0.02, 0.005, 1e-3])
def test_s1_contraction_ode(e0):
    """(3-11): unsaturated S1 contracts q_{i,0} − q_c by e^{−ω(k−1)T_c} per step.

    DOP853 at rtol 1e-12 on (p, e) bounds the relative error of e(T_c) by ~1e-10; 1e-9 is the
    asked tolerance with margin.
    """
    s = CopModulation(k=5.0)
    q0 = s.q_c + e0
    _, q1, d = s1_step_ode(s, s.p_c, q0)
    assert not d.saturated
    ratio = (q1 - s.q_c) / e0
    assert ratio == pytest.approx(math.exp(-W * 4.0 * s.T_c), rel=1e-9)
    assert d.alpha == pytest.approx(ratio, rel=1e-9)


@pytest.mark.parametrize("e0", [0.1, -0.1, 0.05, 0.109])
def test_s1_saturated_prediction_matches_ode(e0):
    """The saturated-law ratio ``alpha`` (piecewise exact solution) matches the ODE.

    The ODE is integrated piecewise between the clamp's kinks at rtol 1e-12 (global error
    ~1e-12 relative over one step); 1e-8 leaves four orders of margin for the restarts."""
    s = CopModulation(k=5.0)
    _, q1, d = s1_step_ode(s, s.p_c, s.q_c + e0)
    assert d.saturated
    assert d.alpha == pytest.approx((q1 - s.q_c) / e0, rel=1e-8, abs=1e-10)


def test_s1_adaptive_gain_is_max_admissible():
    s = CopModulation(gain_mode="adaptive")
    e0 = 0.05
    d = s.decide(s.p_c, s.q_c + e0)
    k = d.gains["k"]
    assert k == pytest.approx(0.999 * 0.11 / e0)
    lo, hi = s.gain_limits(s.q_c + e0)
    assert lo < k < hi and k > 1.0
    assert d.alpha == pytest.approx(math.exp(-W * (k - 1.0) * s.T_c), rel=1e-12)
    _, q1, _ = s1_step_ode(s, s.p_c, s.q_c + e0)
    assert (q1 - s.q_c) / e0 == pytest.approx(d.alpha, rel=1e-8)


@pytest.mark.parametrize("cls,k", [(StepLength, 3.0), (StepLength, 2.6), (StepTime, 3.0),
                                   (StepTime, 4.2), (StepLengthTime, 3.0),
                                   (StepLengthTime, 4.0)])
@pytest.mark.parametrize("de", [0.03, -0.03, 0.01])
def test_stepping_contraction(cls, k, de):
    """(3-20), (3-26), (3-30): ratio E_c − k when the gain is not clipped (abs 1e-9)."""
    s = cls(k=k)
    q0 = s.q_c + de
    _, q1, d = swm_step(s, s.p_c, q0)
    assert not d.saturated
    assert (q1 - s.q_c) / de == pytest.approx(s.E_c - k, abs=1e-9)
    assert d.alpha == pytest.approx(s.E_c - k, abs=1e-12)


@pytest.mark.parametrize("split", ["length_first", "time_first"])
def test_s4_split_same_sum(split):
    s = StepLengthTime(split=split)
    q0 = 0.45                               # both gains at their limits (spec A12)
    _, q1, d = swm_step(s, s.p_c, q0)
    assert (q1 - s.q_c) / (q0 - s.q_c) == pytest.approx(d.alpha, abs=1e-9)
    assert d.gains["k_L"] + d.gains["k_T"] == pytest.approx(s.E_c - d.alpha, abs=1e-12)


@pytest.mark.parametrize("cls", [StepLength, StepTime, StepLengthTime])
@pytest.mark.parametrize("de", [0.05, -0.05, 0.0])
def test_deadbeat_one_step(cls, de):
    """k = E_c (default): q_{2,0} = q_c after one step (abs 1e-12 ≈ 1e3·eps·|q|)."""
    s = cls()
    _, q1, d = swm_step(s, -0.9, s.q_c + de)
    assert d.alpha == pytest.approx(0.0, abs=1e-15)
    assert q1 == pytest.approx(s.q_c, abs=1e-12)


# -- controllable regions: just inside converges, just outside diverges -------------------------
def iterate(stab, q0, n=30, p0=-0.7):
    p, q = p0, q0
    for _ in range(n):
        if isinstance(stab, CopModulation):
            p, q, _ = s1_step_ode(stab, p, q, rtol=1e-10)
        else:
            p, q, _ = swm_step(stab, p, q)
        if abs(q) > 10.0:
            break
    return q


REGION_CASES = [
    (CopModulation, "hi"), (CopModulation, "lo"), (StepLength, "hi"), (StepLength, "lo"),
    (StepTime, "hi"), (StepTime, "lo"), (StepLengthTime, "hi"), (StepLengthTime, "lo"),
]


@pytest.mark.parametrize("cls,side", REGION_CASES)
def test_region_boundary(cls, side):
    """(3-16), (3-24), (3-28), (3-32): 2 mm inside converges to 1e-6, 2 mm outside diverges."""
    s = cls()
    lo, hi = s.controllable_region()
    d = 2e-3
    q_in, q_out = (hi - d, hi + d) if side == "hi" else (lo + d, lo - d)
    assert abs(iterate(s, q_in) - s.q_c) < 1e-6
    assert abs(iterate(cls(), q_out) - s.q_c) > 1.0
    assert s.decide(-0.7, q_in).feasible
    if not isinstance(s, CopModulation):
        assert not s.decide(-0.7, q_out).feasible


def test_s2_backward_start_needs_L_max_disabled():
    """Spec A7: the thesis's backward start (q = −0.37) diverges under (3-23) and converges
    in one (deadbeat, L ≈ −1.50 m) step without it."""
    p0, q0 = pq(0.1, -1.473)
    assert abs(iterate(StepLength(), q0, p0=p0) - 0.2) > 1.0
    s = StepLength(enforce_L_max=False)
    _, q1, d = swm_step(s, p0, q0)
    assert d.L == pytest.approx(-1.496, abs=2e-3)
    assert q1 == pytest.approx(s.q_c, abs=1e-12)


def test_s3_backward_state_infeasible_not_raising():
    s = StepTime()
    for q0 in (0.0, -0.2):
        d = s.decide(0.3, q0)
        assert not d.feasible
        assert math.isfinite(d.T) and d.T >= s.T_min - 1e-15
    assert s.decide(0.3, 0.0).T == s.T_c


def test_s3_clip_gives_T_min():
    s = StepTime()
    d = s.decide(-0.7, 0.505)
    assert d.saturated and d.T == pytest.approx(s.T_min, abs=1e-12)


def test_s4_singular_q0():
    s = StepLengthTime()
    d = s.decide(0.3, 0.0)
    assert d.gains["k_T"] == 0.0 and d.T == pytest.approx(s.T_c)


# -- theorem of §3-2-1 ---------------------------------------------------------------------------
LIM = Limits()
TMIN = LIM.T_min(LIM.L_max)


@settings(max_examples=200, deadline=None)
@given(p1=st.floats(-3.0, 3.0),
       steps=st.lists(st.tuples(st.floats(-0.7499, 0.7499), st.floats(TMIN + 1e-3, 2.0)),
                      min_size=1, max_size=30))
def test_boundedness_theorem(p1, steps):
    """(3-5): p_{i+1,0} strictly between p_{i,0} and p*_i; (3-3): p stays in the bounds."""
    den = -math.expm1(-W * TMIN)
    lo = min(-LIM.L_max / den, p1)
    hi = max(LIM.L_max / den, p1)
    p = p1
    for L, T in steps:
        p_star = float(index_p_star(L, T, W))
        p_next, _ = step_map(p, 0.0, L, T, W)
        p_next = float(p_next)
        if abs(p - p_star) > 1e-9:
            assert min(p, p_star) < p_next < max(p, p_star)
        assert lo - 1e-12 <= p_next <= hi + 1e-12
        p = p_next


# -- protocol and bad input ----------------------------------------------------------------------
def test_registry():
    assert set(STABILIZERS) == {"s1", "s2", "s3", "s4", "optimal", "capture_point", "dcm_qp"}
    assert isinstance(make_stabilizer("optimal"), OptimalStabilityController)
    assert make_stabilizer("s2", k=3.0).k_target == 3.0
    with pytest.raises(ParameterError, match="s1, s2, s3, s4, optimal, capture_point, dcm_qp"):
        make_stabilizer("s5")


@pytest.mark.parametrize("name,k,interval", [("s1", 1.0, "(1, inf)"), ("s2", 5.0, "2.49802"),
                                             ("s3", 2.0, "4.49802"), ("s4", 4.6, "2.49802")])
def test_gain_outside_interval(name, k, interval):
    with pytest.raises(ParameterError) as exc:
        make_stabilizer(name, k=k)
    assert f"{k:g}" in str(exc.value) and interval in str(exc.value)


@pytest.mark.parametrize("name", sorted(STABILIZERS))
def test_infeasible_cycle(name):
    with pytest.raises(CycleInfeasibleError, match="L_max"):
        make_stabilizer(name, cycle=Cycle(L_c=0.8))


@pytest.mark.parametrize("name", sorted(STABILIZERS))
def test_nan_state(name):
    s = make_stabilizer(name)
    with pytest.raises(ParameterError, match="state.x"):
        s.plan(StepState(x=math.nan, xd=1.0, z_i=0.0, t_i=0.0, step=1))
    with pytest.raises(ParameterError, match=r"q0.*nan"):
        s.decide(-0.7, math.nan)


def test_bad_options():
    with pytest.raises(ParameterError, match="gain_mode"):
        CopModulation(gain_mode="fast")
    with pytest.raises(ParameterError, match="split"):
        StepLengthTime(split="half")


@pytest.mark.parametrize("name", sorted(STABILIZERS))
def test_plan_touchdown_holds_decision(name):
    s = make_stabilizer(name)
    x, xd = -0.1, 1.25
    plan0 = s.plan(StepState(x=x, xd=xd, z_i=0.0, t_i=0.0, step=1, L_prev=0.2))
    plan1 = s.plan(StepState(x=x + 0.1, xd=xd, z_i=0.0, t_i=0.1, step=1, L_prev=0.2))
    assert plan1.decision is plan0.decision
    assert np.isfinite([plan0.L, plan0.T, plan0.dz]).all()
    assert s.limits.dz_min <= plan1.dz <= s.limits.dz_max
    if name != "s1":
        assert plan1.dz == 0.0
    assert repr(s).startswith(type(s).__name__)


def test_s1_cop_offset_saturates():
    s = CopModulation()
    st0 = StepState(x=0.0, xd=0.5 * W, z_i=0.0, t_i=0.0, step=1)     # q = 0.5, far above
    assert s.plan(st0).dz == s.limits.dz_max
