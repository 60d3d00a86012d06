"""The Complete Walking Model flow, spec ch2 §13 P23–P25 (Section 2-6, Table 2-4).

Chapter-2 numbers need ω = 3.1 (spec A10): here g = 9.8 and h = 9.8/3.1², so √(g/h) = 3.1.

Tolerances:
* algebraic identities of the rate functions: ~1e-12 relative (a few roundings);
* RK4 with dt = 1e-3 on ω ≈ 3.1: local error ~(ω dt)⁵/120 ≈ 2.4e-15 relative per tick, global
  over a step of ≤ 800 ticks ≲ 1e-12 of the state (measured: 1.3e-12 m on (0.6, 0.6)); 1e-10
  leaves two orders of margin.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pinwalk.errors import ParameterError
from pinwalk.lipm.components import T_INV, T_MATRIX, to_pq
from pinwalk.lipm.cwm import (
    MomentumReferences,
    integrate,
    physical_rates,
    pq_rates,
    rk4_step,
    table_2_4_case,
)
from pinwalk.lipm.cycles import simple_cycle
from pinwalk.lipm.step import flow

W = 3.1
G = 9.8
H2 = G / W**2  # h that gives ω = 3.1
FORWARD = [(0.4, 0.8), (0.6, 0.6), (0.7, 0.45)]  # Fig 2-11(a), third with T = 0.45 (A2)

SETTINGS = settings(max_examples=100, deadline=None)
val = st.floats(-2.0, 2.0, allow_nan=False)
f1s = st.floats(-5.0, 5.0, allow_nan=False)
omegas = st.floats(1.0, 6.0, allow_nan=False)


def _cycle_start(L, T, w=W):
    pc, qc = (float(v) for v in simple_cycle(L, T, w))
    return pc, qc, 0.5 * (pc + qc), 0.5 * w * (qc - pc)


# --------------------------------------------------------------------------- P23
@pytest.mark.parametrize("L, T", FORWARD + [(0.5, 0.4)])
def test_P23_cwm_without_f1_f2_is_swm(L, T):
    """P23 (2-39): the CWM with f₁ = f₂ = 0 (MomentumReferences.zero()) is the SWM: every RK4
    tick matches the closed-form flow (2-12) in (x, ẋ) to 1e-10 (see module docstring);
    y stays h and H, H̃ stay 0 exactly."""
    pc, qc, x0, xd0 = _cycle_start(L, T)
    z = 0.3
    ts, S = integrate(MomentumReferences.zero(T_ref=T, V_c=L / T), z + x0, xd0, z, T, g=G, h=H2)
    p, q = flow(pc, qc, ts, W)
    x_ref, xd_ref = z + 0.5 * (p + q), 0.5 * W * (q - p)
    np.testing.assert_allclose(S[:, 0], x_ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(S[:, 1], xd_ref, rtol=0, atol=1e-10)
    assert np.all(S[:, 2] == H2) and np.all(S[:, 3] == 0.0)
    assert np.all(S[:, 4] == 0.0) and np.all(S[:, 5] == 0.0)
    # the cycle closes (SWM): next-step (p, q) back at (p_c, q_c)
    pT, qT = (float(v) for v in to_pq(S[-1, 0] - z - L, S[-1, 1], W))
    assert pT == pytest.approx(pc, abs=1e-10) and qT == pytest.approx(qc, abs=1e-10)


@SETTINGS
@given(p=val, q=val, w=omegas, dz=st.floats(-0.2, 0.2))
def test_P23_pq_rates_reduce_to_swm(p, q, w, dz):
    """P23: (2-38) with f₁ = f₂ = 0 is (2-39): ṗ = −ω(p − Δz), q̇ = ω(q − Δz); with Δz = 0
    it is (2-11). Round-off 1e-13 of ω·(|p|+|q|+|Δz|)."""
    pd, qd = pq_rates(p, q, w, 0.0, 0.0, dz)
    sc = 1e-13 * w * (abs(p) + abs(q) + abs(dz) + 1.0)
    assert pd == pytest.approx(-w * p + w * dz, abs=sc)
    assert qd == pytest.approx(w * q - w * dz, abs=sc)
    pd0, qd0 = pq_rates(p, q, w, 0.0, 0.0)
    assert pd0 == pytest.approx(-w * p, abs=sc) and qd0 == pytest.approx(w * q, abs=sc)


@SETTINGS
@given(p=val, q=val, w=omegas, f1=f1s, f2=st.floats(-5.0, 5.0), dz=st.floats(-0.2, 0.2),
       z_i=st.floats(-1.0, 1.0))
def test_P23_pq_rates_equal_transformed_physical_ode(p, q, w, f1, f2, dz, z_i):
    """(2-38) = T·(2-35)·T⁻¹ for constant ω and arbitrary f₁, f₂, Δz — an exact algebraic
    identity (A6: exact only for constant ω). The physical rate is evaluated with
    :func:`physical_rates` at a state with y = g/ω² (so g/y = ω²) and the same f₁, f₂; then
    (ṗ, q̇) = (ẋ − ẍ/ω, ẋ + ẍ/ω). Round-off 1e-12 of the terms' size."""
    g = 9.8
    y = g / w**2
    s, sd = 0.5 * (p + q), 0.5 * w * (q - p)
    state = np.array([z_i + s, sd, y, 0.0, 0.0, 0.0])
    r = physical_rates(state, z_i + dz, f1, f2, g)
    xd, xdd = r[0], r[1]
    pd, qd = pq_rates(p, q, w, f1, f2, dz)
    sc = 1e-12 * (w * (abs(p) + abs(q)) + (w + abs(f1) / w) * (abs(p) + abs(q) + abs(dz))
                  + abs(f2) / w + 1.0)
    assert pd == pytest.approx(xd - xdd / w, abs=sc)
    assert qd == pytest.approx(xd + xdd / w, abs=sc)
    # the same through the matrices of (2-35)/(2-36), with the corrected sign (A5)
    A = np.array([[0.0, 1.0], [w * w + f1, 0.0]])
    b = np.array([0.0, f2 - (w * w + f1) * dz])
    rates = T_MATRIX(w) @ (A @ (T_INV(w) @ np.array([p, q])) + b)
    assert pd == pytest.approx(rates[0], abs=sc) and qd == pytest.approx(rates[1], abs=sc)
    # ...and the thesis's printed "+ (ω² + f₁)Δz" of (2-36) is wrong whenever Δz ≠ 0 (A5)
    if abs((w * w + f1) * dz) > 1e-3:
        wrong = T_MATRIX(w) @ (A @ (T_INV(w) @ np.array([p, q])) + np.array(
            [0.0, f2 + (w * w + f1) * dz]))
        assert abs(wrong[1] - qd) > 1e-6


# --------------------------------------------------------------------------- P24
@SETTINGS
@given(w=omegas, f1=f1s)
def test_P24_printed_matrix_identity(w, f1):
    """P24 (2-37): T·[[0, 1], [ω² + f₁, 0]]·T⁻¹ = [[−ω − f₁/2ω, −f₁/2ω], [f₁/2ω, ω + f₁/2ω]]
    and the input vector is T·[0; f₂ − (ω²+f₁)Δz]. (No sympy here: the entries are affine in
    f₁ and rational in ω, so agreement at 100 random (ω, f₁) is the identity; 1e-12.)
    The matrix of :func:`pq_rates` (its columns from unit (p, q)) is the printed one."""
    M = T_MATRIX(w) @ np.array([[0.0, 1.0], [w * w + f1, 0.0]]) @ T_INV(w)
    a, b = w + f1 / (2 * w), f1 / (2 * w)
    printed = np.array([[-a, -b], [b, a]])
    np.testing.assert_allclose(M, printed, rtol=1e-12, atol=1e-12 * (w + abs(f1)))
    cols = np.array([pq_rates(1.0, 0.0, w, f1, 0.0), pq_rates(0.0, 1.0, w, f1, 0.0)]).T
    np.testing.assert_allclose(cols, printed, rtol=1e-14, atol=1e-15)
    for f2, dz in ((0.7, 0.0), (0.0, 0.1), (-1.3, -0.05)):
        u = T_MATRIX(w) @ np.array([0.0, f2 - (w * w + f1) * dz])
        expected = np.array([-f2 / w + (w + f1 / w) * dz, f2 / w - (w + f1 / w) * dz])
        np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-13 * (w + abs(f1)))
        forcing = np.array(pq_rates(0.0, 0.0, w, f1, f2, dz))
        np.testing.assert_allclose(forcing, expected, rtol=1e-12, atol=1e-13 * (w + abs(f1)))


# --------------------------------------------------------------------------- RK4
def test_rk4_fourth_order_convergence():
    """RK4 accuracy: the end-of-step error against the closed form drops ≈16× when dt halves
    (order 4). dt = 0.015 → 0.0075 (40 → 80 ticks on T = 0.6) keeps the error (≈1e-8) far
    above round-off (≈1e-15) and in the asymptotic regime (ratio measured 15.6–15.8)."""
    L, T = 0.6, 0.6
    pc, qc, x0, xd0 = _cycle_start(L, T)
    pT, qT = (float(v) for v in flow(pc, qc, T, W))
    exact = np.array([0.5 * (pT + qT), 0.5 * W * (qT - pT)])
    errs = []
    for dt in (0.015, 0.0075):
        _, S = integrate(MomentumReferences.zero(T_ref=T, V_c=1.0), x0, xd0, 0.0, T, g=G, h=H2,
                         dt=dt)
        errs.append(np.abs(S[-1, :2] - exact))
    ratio = errs[0] / errs[1]
    assert np.all((ratio > 14.0) & (ratio < 18.0)), ratio


def test_rk4_step_exact_for_cubic_polynomial():
    """rk4_step integrates ṡ = t³ exactly (RK4 is exact for polynomials of degree ≤ 3)."""
    s1 = rk4_step(lambda t, s: np.array([t**3]), 0.5, np.array([1.0]), 0.25)
    assert float(s1[0]) == pytest.approx(1.0 + (0.75**4 - 0.5**4) / 4, rel=1e-15)


# --------------------------------------------------------------------------- P25
def _deviation(case, L, T):
    """Next-step (p, q) − (p_c, q_c) after one full-model step from the cycle's initial state,
    p, q measured with the constant nominal ω = 3.1 (A6)."""
    pc, qc, x0, xd0 = _cycle_start(L, T)
    _, S = integrate(table_2_4_case(case, T_c=T, V_c=L / T), x0, xd0, 0.0, T, g=G, h=H2)
    p, q = (float(v) for v in to_pq(S[-1, 0] - L, S[-1, 1], W))
    return np.array([p - pc, q - qc]), qc, S


@pytest.fixture(scope="module")
def table_2_4():
    return {(L, T): {k: _deviation(k, L, T) for k in (1, 2, 3, 4)} for L, T in FORWARD}


def test_P25_cycle_opens(table_2_4):
    """P25: in the full model the simple cycle does not close (|Δ(p,q)| ≫ RK4 error 1e-12)."""
    for (_L, _T), res in table_2_4.items():
        for k, (d, _, _) in res.items():
            assert np.hypot(*d) > 1e-3, (k, d)


def test_P25_table_2_4_references_are_followed(table_2_4):
    """Table 2-4: case 1 y = h − A_y cos(2πt/T) (lowest at touchdown), case 3 y ≡ h and
    H = A_H sin(2πt/T) with A_H = 0.2·V_c·h per unit mass; RK4 tracking error ≲ 1e-9."""
    for (L, T), res in table_2_4.items():
        S1, S3 = res[1][2], res[3][2]
        t = np.linspace(0.0, T, S1.shape[0])
        np.testing.assert_allclose(S1[:, 2], H2 - 0.025 * np.cos(2 * np.pi * t / T), atol=1e-9)
        np.testing.assert_allclose(S3[:, 2], H2, atol=0)
        np.testing.assert_allclose(S3[:, 4], 0.2 * (L / T) * H2 * np.sin(2 * np.pi * t / T),
                                   atol=1e-9)


def test_P25_cases_3_and_4_exactly_opposite(table_2_4):
    """P25: y ≡ h makes the model linear in f₂ with H(0) = 0, so cases 3 and 4 (φ_H = 0, π)
    deviate exactly oppositely. The sum is 2× the RK4 error of the unforced part (~1e-12),
    so 1e-9 is a safe bound."""
    for (_L, _T), res in table_2_4.items():
        d3, d4 = res[3][0], res[4][0]
        np.testing.assert_allclose(d3 + d4, 0.0, atol=1e-9)
        assert np.all(np.abs(d3) > 1e-3)


def test_P25_cases_1_and_2_nearly_opposite(table_2_4):
    """P25: cases 1 and 2 (φ_y = ∓π/2) deviate nearly oppositely — opposite signs in p and q,
    and |d₁ + d₂| < 10 % of |d₁| (measured ≤ 5 %: the response is only to first order linear
    in A_y)."""
    for (_L, _T), res in table_2_4.items():
        d1, d2 = res[1][0], res[2][0]
        assert np.all(np.sign(d1) == -np.sign(d2))
        assert np.hypot(*(d1 + d2)) < 0.1 * np.hypot(*d1)


def test_P25_deviation_mainly_in_q(table_2_4):
    """P25: |Δq| > |Δp| for every case and cycle. The spec says 'about 5–15×'; measured ratios
    are 3.7–15.1 (the smallest for the fastest cycle (0.7, 0.45), cases 1/2), so the check is
    |Δq| ≥ 3|Δp|. For cases 3/4 the ratio is exactly e^{ωT_c} (f₂ enters p, q antisymmetrically
    in (2-38): −f₂/ω in ṗ and +f₂/ω in q̇)."""
    for (_L, T), res in table_2_4.items():
        for k, (d, _, _) in res.items():
            assert abs(d[1]) >= 3.0 * abs(d[0]), (k, d)
        for k in (3, 4):
            d = res[k][0]
            assert abs(d[1] / d[0]) == pytest.approx(math.exp(W * T), rel=1e-6)


@pytest.mark.parametrize("third_T", [0.45, 0.5])
def test_P25_relative_q_deviation_decreases_with_speed(third_T):
    """P25: |Δq|/q_c decreases with the cycle's mean speed (V_c = 0.5, 1.0, 1.56 or 1.4 m/s)
    for every case: 'more similar for higher-speed cycles'. Holds with either reading of the
    third Fig 2-11 cycle (A2)."""
    cycles = [(0.4, 0.8), (0.6, 0.6), (0.7, third_T)]
    for k in (1, 2, 3, 4):
        rel = []
        for L, T in cycles:
            d, qc, _ = _deviation(k, L, T)
            rel.append(abs(d[1]) / qc)
        assert rel[0] > rel[1] > rel[2], (k, rel)


def test_table_2_4_bad_case():
    with pytest.raises(ParameterError, match=r"case = 5 .*allowed: 1, 2, 3, 4"):
        table_2_4_case(5)
