"""In-step flow, touchdown and the step-to-step map of the SWM: spec ch2 §13 P4–P10.

Tolerances:
* closed-form identities: ~1e-12 relative to the magnitudes involved (a few roundings; the
  exponentials e^{±ωT} with ωT ≤ 3 are accurate to a few ulp);
* ODE reference (scipy DOP853, rtol = 1e-12): the error of (s, ṡ) is ~1e-12 of their size,
  which grows like |q|; p is a cancellation s − ṡ/ω, so its *absolute* error is ~1e-12·|q|.
  Hence the ODE comparison uses 1e-9·(1 + |p| + |q|) (three orders of margin).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from pinwalk.lipm.components import from_pq, to_pq
from pinwalk.lipm.step import (
    estimated_initial,
    flow,
    leg_distances,
    mean_speed,
    predict_next,
    step_map,
    swing_speed,
    touchdown,
)

W = 3.1  # Chapter-2 omega (spec A10)

SETTINGS = settings(max_examples=100, deadline=None)
# flush |v| < 1e-6 to 0: subnormal states make DOP853's error norm underflow to 0/0
comp = st.floats(-1.0, 1.0, allow_nan=False).map(lambda v: 0.0 if abs(v) < 1e-6 else v)
nonzero_comp = st.floats(1e-3, 1.0).flatmap(lambda a: st.sampled_from([a, -a]))
step_len = st.floats(-0.7, 0.7, allow_nan=False).map(lambda v: 0.0 if abs(v) < 1e-6 else v)
step_time = st.floats(0.2, 0.8, allow_nan=False)
frac = st.floats(0.0, 1.0, allow_nan=False)


def _close(a, b, rel=1e-12, scale=1.0):
    return abs(float(a) - float(b)) <= rel * (scale + abs(float(b)))


@SETTINGS
@given(p0=comp, q0=comp, t=st.floats(0.0, 1.0))
def test_P4_pq_invariant_within_step(p0, q0, t):
    """P4 (2-13): p·q = p₀q₀ along the step (Δz = 0) and equals s² − ṡ²/ω².

    p(t)q(t) = p₀e^{−ωt}·q₀e^{ωt}: two exponentials each within ~2 ulp ⇒ ~1e-15 relative; the
    s² − ṡ²/ω² form cancels terms of size |q(t)|², so it gets 1e-13·(|p|+|q|)² absolute.
    """
    p, q = (float(v) for v in flow(p0, q0, t, W))
    assert p * q == pytest.approx(p0 * q0, rel=1e-13, abs=1e-300)
    s, sd = (float(v) for v in from_pq(p, q, W))
    assert s * s - sd * sd / W**2 == pytest.approx(p * q, abs=1e-13 * (abs(p) + abs(q)) ** 2)


@SETTINGS
@given(p0=nonzero_comp, q0=nonzero_comp)
def test_P5_signs_preserved_within_step(p0, q0):
    """P5 (property 2): sign(p) and sign(q) never change within a step with Δz = 0."""
    t = np.linspace(0.0, 2.0, 201)
    p, q = flow(p0, q0, t, W)
    assert np.all(np.sign(p) == math.copysign(1.0, p0))
    assert np.all(np.sign(q) == math.copysign(1.0, q0))


@SETTINGS
@given(p0=nonzero_comp, q0=nonzero_comp, t=st.floats(0.0, 1.0), dt=st.floats(0.0, 0.5))
def test_P6_geometric_evolution(p0, q0, t, dt):
    """P6 (2-14): p(t+Δt)/p(t) = e^{−ωΔt}, q(t+Δt)/q(t) = e^{ωΔt}, independent of t.

    Ratios of exponentials: ~4 ulp each ⇒ 1e-13 relative.
    """
    p1, q1 = flow(p0, q0, t, W)
    p2, q2 = flow(p0, q0, t + dt, W)
    assert float(p2 / p1) == pytest.approx(math.exp(-W * dt), rel=1e-13)
    assert float(q2 / q1) == pytest.approx(math.exp(W * dt), rel=1e-13)
    # the same step from the mid-step state (2-14): flow is a semigroup
    p3, q3 = flow(p1, q1, dt, W)
    assert float(p3) == pytest.approx(float(p2), rel=1e-13)
    assert float(q3) == pytest.approx(float(q2), rel=1e-13)


@SETTINGS
@given(p0=comp, q0=nonzero_comp)
def test_P7_forward_backward_by_sign_of_q(p0, q0):
    """P7 (Section 2-3-2): q > 0 ⇒ ẋ > 0 for all large t and ẋ → +∞; q < 0 ⇒ ẋ → −∞.

    ẋ = ω(q e^{ωt} − p e^{−ωt})/2 vanishes only at e^{2ωt} = p/q, so after
    t* = max(0, ln(p/q)/(2ω)) the sign of ẋ is the sign of q.
    """
    t_star = max(0.0, math.log(p0 / q0) / (2 * W)) if p0 / q0 > 0 else 0.0
    t = t_star + np.linspace(1e-3, 3.0, 300)
    p, q = flow(p0, q0, t, W)
    _, xd = from_pq(p, q, W)
    assert np.all(np.sign(xd) == math.copysign(1.0, q0))
    # |ẋ| grows monotonically once ẍ·sign(q) > 0, i.e. after e^{2ωt} > |p/q|
    t_m = math.log(abs(p0 / q0)) / (2 * W) if abs(p0) > abs(q0) else 0.0
    late = t > t_m
    assert np.all(np.diff(np.abs(xd[late])) > 0)
    assert abs(float(xd[-1])) > 0.5 * W * abs(q0) * math.exp(W * t[-1]) * 0.99


@pytest.mark.parametrize("p0", [-0.5, -0.01, 0.3])
def test_P7_capture_condition_q_zero(p0):
    """P7: q = 0 ⇒ ẋ → 0 and s → 0 (the CoM comes to rest over the foot, A15)."""
    t = np.array([0.0, 1.0, 5.0, 10.0])
    p, q = flow(p0, 0.0, t, W)
    assert np.all(q == 0.0)
    s, xd = from_pq(p, q, W)
    # exact: s = p₀e^{−ωt}/2, ẋ = −ωp₀e^{−ωt}/2 (after 10 s: e^{−31} ≈ 3e-14)
    np.testing.assert_allclose(s, 0.5 * p0 * np.exp(-W * t), rtol=1e-13)
    np.testing.assert_allclose(xd, -0.5 * W * p0 * np.exp(-W * t), rtol=1e-13)
    assert abs(float(s[-1])) < 1e-13 and abs(float(xd[-1])) < 1e-12
    assert np.all(np.diff(np.abs(xd)) < 0)


@SETTINGS
@given(x=st.floats(-3, 3), xd=st.floats(-4, 4), z_i=st.floats(-3, 3), L=step_len)
def test_P8_touchdown_jump(x, xd, z_i, L):
    """P8 (2-16)/(2-17): x, ẋ continuous, support moved by L ⇒ (p, q) → (p − L, q − L).

    Both sides differ only in the order of three additions of numbers ≤ 7: 1e-14 absolute.
    """
    p_minus, q_minus = to_pq(x - z_i, xd, W)
    p_plus, q_plus = touchdown(p_minus, q_minus, L)
    p_ref, q_ref = to_pq(x - (z_i + L), xd, W)
    assert float(p_plus) == pytest.approx(float(p_ref), abs=1e-14 * 10)
    assert float(q_plus) == pytest.approx(float(q_ref), abs=1e-14 * 10)
    # the thesis prints (2-16) with "+ẋ/ω" for p (A1): that would NOT give this jump unless ẋ=0
    if abs(xd) > 1e-3:
        assert abs(float(p_plus) - ((x - z_i - L) + xd / W)) > 1e-4


def _simulate_steps(p0, q0, Ls, Ts, dz=0.0):
    """Integrate ẍ = ω²(x − z_i − Δz) with a touchdown event at t_i = T_i (2-17)."""
    z = 0.0
    s, sd = (float(v) for v in from_pq(p0, q0, W))
    x, xd = z + s, sd
    out = []
    for L, T in zip(Ls, Ts, strict=True):
        zc = z + dz
        sol = solve_ivp(lambda t, u, zc=zc: [u[1], W * W * (u[0] - zc)], (0.0, T), [x, xd],
                        method="DOP853", rtol=1e-12, atol=1e-14)
        assert sol.success
        x, xd = float(sol.y[0, -1]), float(sol.y[1, -1])
        z += L  # touchdown: support moves, x and ẋ continuous
        out.append(tuple(float(v) for v in to_pq(x - z, xd, W)))
    return out


@settings(max_examples=60, deadline=None)
@given(p0=comp, q0=comp,
       seq=st.lists(st.tuples(step_len, step_time), min_size=1, max_size=4),
       dz=st.sampled_from([0.0, 0.05, -0.08]))
def test_P9_step_map_equals_ode_with_events(p0, q0, seq, dz):
    """P9 (2-19): ODE + touchdown events reproduce the closed-form map for any (L_i, T_i).

    Also the [D] form with a constant CoP offset Δz (2-39). Tolerance: module docstring.
    """
    Ls, Ts = zip(*seq, strict=True)
    sim = _simulate_steps(p0, q0, Ls, Ts, dz)
    p, q = p0, q0
    for (L, T), (ps, qs) in zip(seq, sim, strict=True):
        p, q = (float(v) for v in step_map(p, q, L, T, W, dz))
        tol = 1e-9 * (1.0 + abs(p) + abs(q))
        assert abs(ps - p) <= tol and abs(qs - q) <= tol


@SETTINGS
@given(p0=comp, q0=comp, L=step_len, T=step_time, f=frac)
def test_P10_predictor_undisturbed(p0, q0, L, T, f):
    """P10 (2-20)–(2-22): with no disturbance, (2-21) returns (p₀, q₀) and the mid-step
    prediction is independent of t_i and equals (2-19); estimated_initial∘step_map ≡
    predict_next. Round-off of a product of two exponentials: 1e-12 relative."""
    t_i = f * T
    p_t, q_t = flow(p0, q0, t_i, W)
    pE, qE = estimated_initial(p_t, q_t, t_i, W)
    assert _close(pE, p0, scale=1e-300) and _close(qE, q0, scale=1e-300)
    pn, qn = predict_next(p_t, q_t, t_i, L, T, W)
    pm, qm = step_map(p0, q0, L, T, W)
    sc = 1.0 + abs(float(pm)) + abs(float(qm))
    assert _close(pn, pm, scale=sc) and _close(qn, qm, scale=sc)
    pc, qc = step_map(pE, qE, L, T, W)
    assert _close(pc, pn, scale=sc) and _close(qc, qn, scale=sc)


@SETTINGS
@given(p0=comp, q0=comp, L=step_len, T=step_time, fd=st.floats(0.05, 0.9),
       fi=st.floats(0.0, 1.0), dv=st.floats(0.01, 0.5).flatmap(
           lambda a: st.sampled_from([a, -a])))
def test_P10_predictor_captures_disturbance(p0, q0, L, T, fd, fi, dv):
    """P10: a velocity jump Δẋ at t_d (a push) is captured exactly by (2-22) evaluated at any
    t_i ≥ t_d; (2-19) from the original initial state misses it by exactly
    (−Δẋ/ω·e^{−ω(T−t_d)}, +Δẋ/ω·e^{ω(T−t_d)})."""
    t_d = fd * T
    t_i = t_d + fi * (T - t_d)
    p_d, q_d = flow(p0, q0, t_d, W)
    s, sd = from_pq(p_d, q_d, W)
    p_d, q_d = to_pq(s, sd + dv, W)  # the disturbance: x continuous, ẋ jumps
    p_i, q_i = flow(p_d, q_d, t_i - t_d, W)
    actual = step_map(p_d, q_d, L, T - t_d, W)  # rest of the step, then touchdown
    pred = predict_next(p_i, q_i, t_i, L, T, W)
    sc = 1.0 + abs(float(actual[0])) + abs(float(actual[1]))
    assert _close(pred[0], actual[0], scale=sc) and _close(pred[1], actual[1], scale=sc)
    nominal = step_map(p0, q0, L, T, W)
    miss_q = float(actual[1] - nominal[1])
    miss_p = float(actual[0] - nominal[0])
    assert abs(miss_q) >= abs(dv) / W * 0.999  # (2-19) is wrong by at least |Δẋ|/ω in q
    assert miss_q == pytest.approx(dv / W * math.exp(W * (T - t_d)), rel=1e-10)
    assert miss_p == pytest.approx(-dv / W * math.exp(-W * (T - t_d)), rel=1e-9, abs=1e-12)


@SETTINGS
@given(p0=comp, q0=comp, L=step_len, T=step_time, L_prev=step_len)
def test_ch3_per_step_quantities_match_flow(p0, q0, L, T, L_prev):
    """(3-17), (3-38)/(3-39), (3-40) as closed forms agree with the in-step flow (1e-12)."""
    pT, qT = (float(v) for v in flow(p0, q0, T, W))
    x0 = 0.5 * (p0 + q0)
    xT = 0.5 * (pT + qT)
    sc = 1.0 + abs(pT) + abs(qT)
    assert _close(mean_speed(p0, q0, T, W), (xT - x0) / T, scale=sc / T)
    d1, d2 = leg_distances(p0, q0, L, T, W)
    assert _close(d1, xT, scale=sc) and _close(d2, L - xT, scale=sc)
    T0 = 0.05
    assert _close(swing_speed(p0, q0, L_prev, L, T, W, T0),
                  (L_prev + L - (xT - x0)) / (T - T0), scale=sc / (T - T0))


@settings(max_examples=300, deadline=None)
@given(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(0.0, 2.0), st.floats(-0.8, 0.8),
       st.floats(0.06, 1.5))
def test_scalar_paths_equal_the_array_formulas(p, q, t, L, T):
    """Float arguments take the scalar (math) path of (2-21) and (3-40)/(3-41) and return
    floats; they are the array formulas' values to an ulp (the same operations; NumPy's exp
    may be its own SIMD one), and overflow still gives NumPy's inf."""
    pe, qe = estimated_initial(p, q, t, W)
    pa, qa = estimated_initial(np.array(p), np.array(q), np.array(t), W)
    assert type(pe) is float and type(qe) is float
    assert pe == pytest.approx(float(pa), rel=4e-16, abs=1e-300)
    assert qe == pytest.approx(float(qa), rel=4e-16, abs=1e-300)
    v = swing_speed(p, q, 0.5, L, T, W, 0.05)
    va = swing_speed(np.array(p), q, 0.5, L, np.array(T), W, 0.05)
    assert type(v) is float
    # an ulp of each exponential term, over T - T_0 (the sum may cancel)
    tol = 4 * 2.2e-16 * (abs(p) + abs(q) * math.exp(W * T) + 1.0) / (T - 0.05)
    assert abs(v - float(va)) <= tol
    with np.errstate(over="ignore"):
        assert math.isinf(estimated_initial(1.0, 1.0, 1e3, W)[0])
        assert math.isinf(abs(swing_speed(1.0, 1.0, 0.0, 0.0, 1e3, W, 0.05)))
