"""Motion cycles, their limits and their stability: spec ch2 §13 P11–P22.

Tolerances:
* golden numbers printed with 6 decimals: 1e-6 (half a unit of the last printed digit is
  5e-7; 1e-6 leaves room for the thesis's own rounding); 5 decimals (Fig 2-15): 1e-5;
  4 decimals (P14 speeds, §7.1 bound table): 5e-5 (+ rounding ⇒ 1e-4 where noted); 2 or 3
  significant digits (P21 factors): half a unit of the last printed digit;
* closed-form identities: ~1e-12 relative to the magnitudes involved (round-off of a few
  exponentials with ωT ≤ 3, amplified by at most e^{ωT} per iterated step in q);
* finite differences of an *affine* map are exact up to round-off: 1e-9 relative.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import lambertw

from pinwalk.lipm.components import from_pq
from pinwalk.lipm.cycles import (
    admissible_q_range,
    cycle_direction,
    cycle_from_pq,
    cycle_from_speed,
    cycle_speed,
    describe_cycle,
    idle_cycle,
    iterate_constant,
    lambert_w0_series,
    q_lower_tmin_backward,
    q_upper_tmin_forward,
    simple_cycle,
    step_map_jacobian,
    two_step_cycle,
)
from pinwalk.lipm.step import flow, step_map
from pinwalk.params import Limits, WalkerParams

W = 3.1  # Chapter-2 omega (spec A10): reproduces every printed Chapter-2 number
W3 = math.sqrt(9.8 / 1.0)  # Chapter-3 omega (Table 3-1: g = 9.8, h = 1)
V_MAX, T_0, L_MAX = 3.0, 0.05, 0.75

SETTINGS = settings(max_examples=100, deadline=None)
fwd_len = st.floats(0.05, 0.74)
any_len = st.floats(0.05, 0.74).flatmap(lambda a: st.sampled_from([a, -a]))
step_time = st.floats(0.2, 0.9)

FIG_2_11 = [  # (L_c, T_c, p_c, q_c) as printed, third cycle with T = 0.45 (spec A2)
    (0.4, 0.8, -0.436559, 0.036559),
    (0.6, 0.6, -0.710625, 0.110625),
    (0.7, 0.45, -0.930644, 0.230644),
]


def _f(x):
    return float(np.asarray(x))


# --------------------------------------------------------------------------- P11 – P14
@pytest.mark.parametrize("L, T, p_ref, q_ref", FIG_2_11)
@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["forward", "backward"])
def test_P11_fig_2_11_simple_cycles(L, T, p_ref, q_ref, sign):
    """P11 (2-23), Fig 2-11 (a) forward and (b) backward: printed to 6 decimals ⇒ 1e-6."""
    p, q = (_f(v) for v in simple_cycle(sign * L, T, W))
    assert p == pytest.approx(sign * p_ref, abs=1e-6)
    assert q == pytest.approx(sign * q_ref, abs=1e-6)
    # a fixed point of (2-19): round-off of one exponential and one subtraction
    p1, q1 = (_f(v) for v in step_map(p, q, sign * L, T, W))
    assert p1 == pytest.approx(p, abs=1e-14) and q1 == pytest.approx(q, abs=1e-14)
    # the inverse formulas of (2-23) return (L_c, T_c)
    L2, T2 = (_f(v) for v in cycle_from_pq(p, q, W))
    assert L2 == pytest.approx(sign * L, rel=1e-13)
    assert T2 == pytest.approx(T, rel=1e-12)
    assert cycle_direction(p, q) == ("forward" if sign > 0 else "backward")


def test_P11_fig_2_11_third_cycle_printed_T_is_a_typo():
    """A2: the printed T_c = 0.5 s gives (−0.888605, 0.188605), not the printed pair; the
    printed pair implies T_c = 0.45 s."""
    p, q = (_f(v) for v in simple_cycle(0.7, 0.5, W))
    assert p == pytest.approx(-0.888605, abs=1e-6) and q == pytest.approx(0.188605, abs=1e-6)
    assert _f(cycle_from_pq(-0.930644, 0.230644, W)[1]) == pytest.approx(0.45, abs=1e-5)


def test_P11_chapter3_cycle_via_describe_cycle():
    """Chapter-3 cycle with ω = √9.8 (h = 1): (0.5, 0.4) → (−0.700158, 0.200158) to 1e-6."""
    r = describe_cycle(0.5, 0.4)
    assert r.omega == pytest.approx(W3, rel=1e-15)
    assert r.p_c == pytest.approx(-0.700158, abs=1e-6)
    assert r.q_c == pytest.approx(0.200158, abs=1e-6)
    assert r.V_c == pytest.approx(1.25, rel=1e-15)
    assert r.direction == "forward"
    assert r.eigenvalues == pytest.approx((math.exp(-W3 * 0.4), math.exp(W3 * 0.4)), rel=1e-15)
    assert r.limits["T_min"]["limit_s"] == pytest.approx(0.5 / 3 + 0.05, rel=1e-15)


@SETTINGS
@given(L=any_len, T=step_time)
def test_P11_fixed_point_and_inverse_property(L, T):
    """P11 for any (L_c, T_c): fixed point of (2-19), inverse returns (L_c, T_c) (1e-12)."""
    p, q = (_f(v) for v in simple_cycle(L, T, W))
    p1, q1 = (_f(v) for v in step_map(p, q, L, T, W))
    assert abs(p1 - p) <= 1e-13 * (1 + abs(p)) and abs(q1 - q) <= 1e-13 * (1 + abs(q)) * 20
    L2, T2 = (_f(v) for v in cycle_from_pq(p, q, W))
    assert L2 == pytest.approx(L, rel=1e-12)
    assert T2 == pytest.approx(T, rel=1e-11)


@SETTINGS
@given(L=any_len, T=step_time)
def test_P12_cycle_speed(L, T):
    """P12 (2-24): V_c = −ω(p_c+q_c)/ln(−p_c/q_c) = L_c/T_c; the (V_c, L_c) inverse agrees."""
    p, q = simple_cycle(L, T, W)
    assert _f(cycle_speed(p, q, W)) == pytest.approx(L / T, rel=1e-11)
    p2, q2 = cycle_from_speed(L / T, L, W)
    assert _f(p2) == pytest.approx(_f(p), rel=1e-13)
    assert _f(q2) == pytest.approx(_f(q), rel=1e-13)


def test_P13_existence_region():
    """P13 (2-25): T_c from (2-23) is real and > 0 iff (p, q) is a forward or backward cycle.

    Random sweep of 2e5 points of [−2, 2]² (a point exactly on a boundary line has measure 0;
    points within 1e-9 of q = 0 or q = −p are excluded)."""
    rng = np.random.default_rng(13)
    p, q = rng.uniform(-2, 2, (2, 200_000))
    keep = (np.abs(q) > 1e-9) & (np.abs(p + q) > 1e-9)
    p, q = p[keep], q[keep]
    L, T = cycle_from_pq(p, q, W)
    real_pos = np.isfinite(T) & (T > 0)
    fwd = (p < 0) & (q > 0) & (p + q < 0)
    bwd = (p > 0) & (q < 0) & (p + q > 0)
    assert np.array_equal(real_pos, fwd | bwd)
    assert np.array_equal(L[fwd] > 0, np.ones(fwd.sum(), bool))  # forward ⇔ L_c > 0
    assert np.all(L[bwd] < 0)
    for i in range(0, p.size, 20_011):
        d = cycle_direction(float(p[i]), float(q[i]))
        assert d == ("forward" if fwd[i] else "backward" if bwd[i] else "none")


@pytest.mark.parametrize("p, q", [(-0.5, 0.0), (0.5, -0.0), (0.5, 0.0), (-0.5, -0.0)])
def test_P13_q_zero_boundary_is_not_a_cycle(p, q):
    """P13 on the boundary q_c = 0 (outside (2-25), which needs p_c·q_c < 0): the docstring of
    cycle_from_pq promises NaN outside the existence region, and no real T_c exists.

    LIBRARY BUG (pinwalk/lipm/cycles.py, cycle_from_pq): −p/q = ±inf passes ``ratio > 1.0``
    for (p < 0, q = +0) and (p > 0, q = −0), so T_c = inf is returned and cycle_speed reports
    V_c = 0 for a point that is not a cycle. Fix: use
    ``ok = np.isfinite(ratio) & (ratio > 1.0)`` (or ``(p * q < 0) & (ratio > 1.0)``)."""
    _, T = cycle_from_pq(p, q, W)
    assert np.isnan(T)
    assert cycle_direction(p, q) == "none"


@pytest.mark.parametrize(
    "L, T, v_td, v_min",
    [(0.4, 0.8, 0.7333, 0.3916), (0.6, 0.6, 1.2729, 0.8692), (0.7, 0.45, 1.8000, 1.4362),
     (0.7, 0.5, 1.6697, 1.2691)])
def test_P14_simple_cycle_kinematics(L, T, v_td, v_min):
    """P14 [D]: end state (−q_c, −p_c); s from −L/2 to +L/2; touchdown speed
    (ωL/2)coth(ωT/2); minimum speed ω√(−p_c q_c) at T/2. Speeds printed to 4 decimals ⇒ 5e-5;
    identities to round-off (1e-13)."""
    p, q = (_f(v) for v in simple_cycle(L, T, W))
    pT, qT = (_f(v) for v in flow(p, q, T, W))
    assert pT == pytest.approx(-q, abs=1e-13) and qT == pytest.approx(-p, abs=1e-13)
    s0, xd0 = (_f(v) for v in from_pq(p, q, W))
    sT, xdT = (_f(v) for v in from_pq(pT, qT, W))
    assert s0 == pytest.approx(-L / 2, abs=1e-13) and sT == pytest.approx(L / 2, abs=1e-13)
    assert xd0 == pytest.approx(xdT, rel=1e-12)
    assert xd0 == pytest.approx(W * L / 2 / math.tanh(W * T / 2), rel=1e-12)
    assert xd0 == pytest.approx(v_td, abs=5e-5)
    ts = np.linspace(0.0, T, 2001)
    _, xd = from_pq(*flow(p, q, ts, W), W)
    k = int(np.argmin(xd))
    assert ts[k] == pytest.approx(T / 2, abs=T / 2000)
    xd_mid = _f(from_pq(*flow(p, q, T / 2, W), W)[1])
    assert _f(from_pq(*flow(p, q, T / 2, W), W)[0]) == pytest.approx(0.0, abs=1e-13)
    assert xd_mid == pytest.approx(W * math.sqrt(-p * q), rel=1e-12)
    assert xd_mid == pytest.approx(W * L / 2 / math.sinh(W * T / 2), rel=1e-12)
    assert xd_mid == pytest.approx(v_min, abs=5e-5)


# --------------------------------------------------------------------------- P15 – P16
def test_P15_lambert_bound_equals_direct_tmin_test():
    """P15 (2-26)/(2-27), A3: T_c > |L_c|/V_max + T_0 ⇔ the Lambert-W bound on q_c, random
    sweep of 1e5 forward and 1e5 backward cycles: 0 mismatches (points within 1e-9 of the
    boundary, in q or in T, are excluded: there the two tests differ only by round-off)."""
    rng = np.random.default_rng(15)
    n = 100_000
    p = -rng.uniform(1e-3, 2.0, n)
    q = -p * rng.uniform(1e-6, 1.0 - 1e-6, n)  # inside the existence region (2-25)
    T = np.log(-p / q) / W
    tmin = np.abs(p + q) / V_MAX + T_0
    bound = q_upper_tmin_forward(p, W, V_MAX, T_0)
    keep = (np.abs(T - tmin) > 1e-9) & (np.abs(q - bound) > 1e-9)
    assert keep.mean() > 0.99
    direct, lam = (T > tmin)[keep], (q < bound)[keep]
    assert direct.any() and (~direct).any()  # both sides of the boundary are sampled
    assert np.count_nonzero(direct != lam) == 0
    # [D] no cycle with ω|q_c| ≥ V_max is feasible (only the principal branch matters)
    assert not np.any((T > tmin) & (W * q >= V_MAX))
    # backward cycles: the point reflection
    pb, qb = -p, -q
    boundb = q_lower_tmin_backward(pb, W, V_MAX, T_0)
    np.testing.assert_allclose(boundb, -bound, rtol=1e-13, atol=1e-15)
    keepb = (np.abs(T - tmin) > 1e-9) & (np.abs(qb - boundb) > 1e-9)
    assert np.count_nonzero((T > tmin)[keepb] != (qb > boundb)[keepb]) == 0


def test_P15_lambert_argument_stays_on_principal_branch():
    """[D] the W₀ argument is ≥ −e^{−1−ωT_0} > −1/e for every p_c (real principal branch)."""
    p = np.linspace(-5.0, 5.0, 100_001)
    X = (W * p / V_MAX) * np.exp(W * (p / V_MAX - T_0))
    assert X.min() >= -math.exp(-1.0 - W * T_0) * (1 + 1e-12)
    assert np.all(np.isfinite(q_upper_tmin_forward(p, W, V_MAX, T_0)))


@pytest.mark.parametrize("p, lo, hi", [(-0.2, 0.0, 0.1652), (-0.3, 0.0, 0.2420),
                                       (-0.5, 0.0, 0.3772), (-0.7, 0.0, 0.4752),
                                       (-0.9, 0.15, 0.5210), (-1.1, 0.35, 0.5143)])
def test_P15_admissible_band_table(p, lo, hi):
    """Spec §7.1 bound table (ω = 3.1, Chapter-3 limits), printed to 4 decimals ⇒ 5e-5."""
    a, b = admissible_q_range(p, W, Limits())
    assert _f(a) == pytest.approx(lo, abs=5e-5)
    assert _f(b) == pytest.approx(hi, abs=5e-5)


def test_P16_lambert_series_coefficients_and_accuracy():
    """P16 (2-28): coefficients 1, −1, 3/2, −8/3, 125/24; the 5-term series matches W₀ within
    its truncation bound for |x| ≤ 0.1.

    Bound: the first omitted term is |a₆x⁶| = (6⁵/720)|x|⁶ = 10.8|x|⁶; successive terms shrink
    by ≈ e|x| ≤ 0.28 (radius 1/e), so the tail is < 2·|a₆x⁶|. Plus 1e-16 of round-off.
    """
    coeffs = [_f(lambert_w0_series(1.0, n) - lambert_w0_series(1.0, n - 1)) for n in
              range(1, 6)]
    np.testing.assert_allclose(coeffs, [1, -1, 1.5, -8 / 3, 125 / 24], rtol=1e-14)
    x = np.linspace(-0.1, 0.1, 2001)
    err = np.abs(lambert_w0_series(x, 5) - lambertw(x, 0).real)
    bound = 2 * 6**5 / 720 * np.abs(x) ** 6 + 1e-16
    assert np.all(err <= bound)
    # and the series converges inside the radius 1/e: more terms, smaller error at x = 0.3
    e5 = abs(_f(lambert_w0_series(0.3, 5)) - lambertw(0.3).real)
    e20 = abs(_f(lambert_w0_series(0.3, 20)) - lambertw(0.3).real)
    assert e20 < e5 / 10


# --------------------------------------------------------------------------- P17 – P18
def test_P17_fig_2_15_two_step_cycles():
    """P17 (2-29), Fig 2-15 (5 printed decimals ⇒ 1e-5): a period-2 orbit of (2-19)."""
    p1, q1, p2, q2 = two_step_cycle(0.6, -0.4, 0.6, 0.4, W)
    assert (p1, q1) == pytest.approx((0.23705, 0.07894), abs=1e-5)
    assert (p2, q2) == pytest.approx((-0.56310, -0.09291), abs=1e-5)
    a = step_map(p1, q1, 0.6, 0.6, W)
    b = step_map(*a, -0.4, 0.4, W)
    np.testing.assert_allclose(a, (p2, q2), rtol=0, atol=1e-13)
    np.testing.assert_allclose(b, (p1, q1), rtol=0, atol=1e-13)
    m = two_step_cycle(-0.6, 0.4, 0.6, 0.4, W)  # the backward-drift case: the negatives
    np.testing.assert_allclose(m, (-p1, -q1, -p2, -q2), rtol=1e-15, atol=0)


@SETTINGS
@given(L1=any_len, L2=any_len, T1=step_time, T2=step_time)
def test_P17_two_step_cycle_is_period_two(L1, L2, T1, T2):
    """P17 for any inputs: (2-29) is a fixed point of the two-step map (1e-12 of the scale,
    the q error being amplified by e^{ωT} ≤ 16 per step)."""
    p1, q1, p2, q2 = two_step_cycle(L1, L2, T1, T2, W)
    a = [_f(v) for v in step_map(p1, q1, L1, T1, W)]
    b = [_f(v) for v in step_map(*a, L2, T2, W)]
    sc = 1.0 + abs(p1) + abs(q1) + abs(p2) + abs(q2)
    assert a == pytest.approx([p2, q2], abs=1e-12 * sc)
    assert b == pytest.approx([p1, q1], abs=1e-12 * sc)


FIG_2_16 = [(0.358538, 0.141462, 0.5, 0.3), (-0.358538, -0.141462, -0.5, 0.3),
            (0.542895, 0.157105, 0.7, 0.4), (-0.542895, -0.157105, -0.7, 0.4),
            (0.359009, 0.040991, 0.4, 0.7), (-0.359009, -0.040991, -0.4, 0.7)]


@pytest.mark.parametrize("p_ref, q_ref, L, T", FIG_2_16)
def test_P18_fig_2_16_idle_cycles(p_ref, q_ref, L, T):
    """P18 (2-30), all six Fig 2-16 tuples (6 decimals ⇒ 1e-6); (p,q) → (−p,−q) → (p,q)."""
    p, q = idle_cycle(L, T, W)
    assert p == pytest.approx(p_ref, abs=1e-6) and q == pytest.approx(q_ref, abs=1e-6)
    assert p + q == pytest.approx(L, rel=1e-14)
    assert math.log(p / q) / W == pytest.approx(T, rel=1e-12)
    a = step_map(p, q, L, T, W)
    np.testing.assert_allclose(a, (-p, -q), rtol=0, atol=1e-14)
    b = step_map(*a, -L, T, W)
    np.testing.assert_allclose(b, (p, q), rtol=0, atol=1e-14)


# --------------------------------------------------------------------------- P19 – P22
@SETTINGS
@given(p1=st.floats(-1.5, 1.5), q1=st.floats(-1.0, 1.0), L=any_len, T=step_time,
       k=st.integers(1, 7))
def test_P19_closed_form_iterate(p1, q1, L, T, k):
    """P19 (2-31) = the (k−1)-fold iterate of (2-19). Round-off ~1e-15 per operation, the q
    part amplified by e^{ωT} each step ⇒ 1e-12·(|q₁|+|q_c|+|L|)·e^{(k−1)ωT}."""
    p, q = p1, q1
    for _ in range(k - 1):
        p, q = (_f(v) for v in step_map(p, q, L, T, W))
    pk, qk = (_f(v) for v in iterate_constant(p1, q1, L, T, W, k))
    pc, qc = (_f(v) for v in simple_cycle(L, T, W))
    assert pk == pytest.approx(p, abs=1e-12 * (1 + abs(p1) + abs(pc)))
    grow = math.exp((k - 1) * W * T)
    assert qk == pytest.approx(q, abs=1e-12 * (abs(q1) + abs(qc) + abs(L)) * grow)
    # [D] equivalent deviation form
    assert pk - pc == pytest.approx((p1 - pc) * math.exp(-(k - 1) * W * T),
                                    abs=1e-12 * (1 + abs(p1) + abs(pc)))
    assert qk - qc == pytest.approx((q1 - qc) * grow,
                                    abs=1e-12 * (abs(q1) + abs(qc) + abs(L)) * grow)


@SETTINGS
@given(dp=st.floats(-1.0, 1.0), L=fwd_len, T=step_time)
def test_P20_convergent_component_converges(dp, L, T):
    """P20 (2-32): |p_{k,0} − p_c| = |p_{1,0} − p_c| e^{−(k−1)ωT_c} → 0, for any p_{1,0}."""
    pc, qc = (_f(v) for v in simple_cycle(L, T, W))
    p, q = pc + dp, qc
    for k in range(2, 12):
        p, q = (_f(v) for v in step_map(p, q, L, T, W))
        assert abs(p - pc) == pytest.approx(abs(dp) * math.exp(-(k - 1) * W * T),
                                            abs=1e-13 * (1 + abs(pc)))
    assert abs(p - pc) <= abs(dp) * math.exp(-10 * W * 0.2) + 1e-13  # e^{−6.2} ≈ 2e-3


@pytest.mark.parametrize("T, grow, shrink", [(0.8, 11.94, 0.0837), (0.6, 6.42, 0.156),
                                             (0.5, 4.71, 0.212), (0.45, 4.035, 0.248)])
def test_P21_growth_factors(T, grow, shrink):
    """P21 (2-33): per-step factors with ω = 3.1 (printed to 2 decimals ⇒ 5e-3; contraction
    to 3 significant digits ⇒ 5e-4 / 5e-5); the Jacobian equals finite differences of the
    (affine) map, exact up to round-off (1e-9).

    T = 0.45: spec §8 prints 4.04, but e^{1.395} = 4.03497 rounds to 4.03 — a rounding slip
    in the spec (not a thesis number), so the exact 4.035 is used here."""
    J = step_map_jacobian(T, W)
    assert J[1, 1] == pytest.approx(grow, abs=5e-3)
    assert J[0, 0] == pytest.approx(shrink, abs=5e-4 if shrink > 0.1 else 5e-5)
    assert J[0, 1] == 0.0 and J[1, 0] == 0.0
    L = 0.6
    pc, qc = (_f(v) for v in simple_cycle(L, T, W))
    d = 1e-3
    fd = np.empty((2, 2))
    for j, e in enumerate(np.eye(2)):
        plus = np.array(step_map(pc + d * e[0], qc + d * e[1], L, T, W), float)
        minus = np.array(step_map(pc - d * e[0], qc - d * e[1], L, T, W), float)
        fd[:, j] = (plus - minus) / (2 * d)
    np.testing.assert_allclose(fd, J, rtol=1e-9, atol=1e-10)
    lam = np.linalg.eigvals(fd)
    np.testing.assert_allclose(sorted(lam), [math.exp(-W * T), math.exp(W * T)], rtol=1e-9)
    # a saddle, not |λ| = 1 (spec A4)
    assert 0.0 < min(lam) < 1.0 < max(lam)


@pytest.mark.parametrize("L, T, steps, reach", [(0.6, 0.6, 5, 1.09), (0.4, 0.8, 4, 2.03)])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_P21_slightest_disturbance_diverges(L, T, steps, reach, sign):
    """P21: q_{1,0} = q_c + ε ⇒ q_{k,0} − q_c = ε e^{(k−1)ωT_c}, same sign as ε; ε = 1e-4
    reaches 1.09 m after 5 steps on (0.6, 0.6) and 2.03 m after 4 on (0.4, 0.8) (3 significant
    digits ⇒ 5e-3)."""
    eps = sign * 1e-4
    pc, qc = (_f(v) for v in simple_cycle(L, T, W))
    p, q = pc, qc + eps
    for k in range(2, steps + 2):
        p, q = (_f(v) for v in step_map(p, q, L, T, W))
        assert math.copysign(1.0, q - qc) == sign
        assert q - qc == pytest.approx(eps * math.exp((k - 1) * W * T), rel=1e-9)
        assert p == pytest.approx(pc, abs=1e-14)  # p untouched: the stable manifold is q = q_c
    assert abs(q - qc) == pytest.approx(reach, abs=5e-3)


def _fd_jacobian(fun, x0, d=1e-3):
    J = np.empty((2, 2))
    for j, e in enumerate(np.eye(2)):
        J[:, j] = (np.asarray(fun(x0 + d * e)) - np.asarray(fun(x0 - d * e))) / (2 * d)
    return J


@pytest.mark.parametrize("L1, L2, T1, T2", [(0.6, -0.4, 0.6, 0.4), (0.3, 0.5, 0.5, 0.3),
                                            (-0.5, 0.5, 0.3, 0.3)])
def test_P22_two_step_cycles_are_saddles(L1, L2, T1, T2):
    """P22: the two-step map at a two-step (and idle) cycle has eigenvalues e^{∓ω(T1+T2)}
    (finite differences of an affine map: exact up to round-off, 1e-9)."""
    p1, q1, _, _ = two_step_cycle(L1, L2, T1, T2, W)

    def two(x):
        a = step_map(x[0], x[1], L1, T1, W)
        return step_map(*a, L2, T2, W)

    x0 = np.array([p1, q1])
    np.testing.assert_allclose(two(x0), x0, atol=1e-12)
    J = _fd_jacobian(two, x0)
    lam = sorted(np.linalg.eigvals(J).real)
    np.testing.assert_allclose(lam, [math.exp(-W * (T1 + T2)), math.exp(W * (T1 + T2))],
                               rtol=1e-9)
    np.testing.assert_allclose(J, step_map_jacobian(T1, W) @ step_map_jacobian(T2, W),
                               rtol=1e-9, atol=1e-10)


def test_P22_idle_cycle_is_a_saddle():
    """P22 for the Fig 2-16 idle cycle (0.5, 0.3)."""
    p, q = idle_cycle(0.5, 0.3, W)

    def two(x):
        return step_map(*step_map(x[0], x[1], 0.5, 0.3, W), -0.5, 0.3, W)

    J = _fd_jacobian(two, np.array([p, q]))
    np.testing.assert_allclose(sorted(np.linalg.eigvals(J).real),
                               [math.exp(-0.6 * W), math.exp(0.6 * W)], rtol=1e-9)


def test_describe_cycle_uses_walker_omega():
    """describe_cycle with ω = 3.1 (h = 9.8/3.1²) reproduces Fig 2-11 (6 decimals)."""
    r = describe_cycle(0.6, 0.6, walker=WalkerParams(g=9.8, h=9.8 / W**2))
    assert r.omega == pytest.approx(W, rel=1e-15)
    assert (r.p_c, r.q_c) == pytest.approx((-0.710625, 0.110625), abs=1e-6)
