"""Principal Equation (2-1)–(2-6) and the p/q transform (2-10)–(2-15): spec ch2 §13 P1–P3.

Tolerances:
* algebraic identities evaluated in floating point: ~1e-12 relative (a handful of roundings of
  O(1) numbers, amplified at most ~10× by the divisions by g + ÿ and by ω);
* the ODE integrated by scipy's DOP853 at rtol = 1e-13: see the comment in the P3 test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from pinwalk.lipm.components import (
    T_INV,
    T_MATRIX,
    from_pq,
    principal_equation_cop,
    principal_equation_cop_momentum,
    to_pq,
)

W2 = 3.1  # Chapter-2 omega (spec A10)
G = 9.8

SETTINGS = settings(max_examples=100, deadline=None)
coord = st.floats(-2.0, 2.0, allow_nan=False)
height = st.floats(0.3, 2.0, allow_nan=False)
acc = st.floats(-20.0, 20.0, allow_nan=False)
ydd_ok = st.floats(-9.0, 20.0, allow_nan=False)  # g + ÿ ≥ 0.8 > 0: unilateral contact
omega = st.floats(0.5, 10.0, allow_nan=False)


@SETTINGS
@given(x=coord, y=height, xdd=acc, ydd=ydd_ok, hdm=acc, M=st.floats(1.0, 200.0))
def test_P1_principal_equation_moment_balance(x, y, xdd, ydd, hdm, M):
    """P1: the GRF (Mẍ, M(g+ÿ)) acting at (z, 0), z from (2-3), has CCW moment Ḣ about the CoM."""
    z = float(principal_equation_cop(x, y, xdd, ydd, hdm, g=G))
    grf_x, grf_y = M * xdd, M * (G + ydd)
    # moment of the GRF about the CoM, r = (z − x, 0 − y), CCW positive: r_x F_y − r_y F_x
    moment = (z - x) * grf_y - (0.0 - y) * grf_x
    Hdot = M * hdm
    # the moment is a difference of products of size ≤ M·(|x|+|z|)·|F|: round-off ~1e-13 of that
    scale = M * (abs(y * xdd) + abs(hdm) + (abs(x) + abs(z)) * (G + ydd) + 1.0)
    assert moment == pytest.approx(Hdot, abs=1e-12 * scale)
    # (2-1) third line written the thesis's way: y·GRF_X − (x − z)·GRF_Y = Ḣ
    assert y * grf_x - (x - z) * grf_y == pytest.approx(Hdot, abs=1e-12 * scale)
    # (2-2) momentum form gives the same CoP (M cancels): ~1e-12 relative
    z2 = float(principal_equation_cop_momentum(x, y, M * xdd, M * ydd, M * hdm, M, g=G))
    assert z2 == pytest.approx(z, rel=1e-12, abs=1e-12)


@SETTINGS
@given(x=coord, xdd=acc, h=height)
def test_P2_principal_equation_reduces_to_lipm(x, xdd, h):
    """P2: y ≡ h, ÿ = 0, Ḣ = 0 ⇒ (2-3) is exactly z = x − ẍ/ω² with ω² = g/h (2-6)."""
    w2 = G / h
    z = float(principal_equation_cop(x, h, xdd, 0.0, 0.0, g=G))
    # two roundings differently ordered: 1e-13 of the magnitudes involved
    assert z == pytest.approx(x - xdd / w2, abs=1e-13 * (abs(x) + abs(xdd / w2) + 1.0))


def test_P2_principal_equation_broadcasts():
    """(2-3) accepts arrays (it is used on whole logged signals)."""
    x = np.linspace(-1, 1, 7)
    z = principal_equation_cop(x, 1.0, 2.0 * x, 0.0, 0.0, g=G)
    np.testing.assert_allclose(z, x - 2.0 * x / G, rtol=0, atol=1e-15)


def test_P3_transform_inverse():
    """P3: T·T⁻¹ = I (2-10), for several ω; entries O(ω) ⇒ round-off ≤ 1e-15·ω."""
    for w in (0.5, W2, math.sqrt(9.8), 10.0):
        np.testing.assert_allclose(T_MATRIX(w) @ T_INV(w), np.eye(2), rtol=0, atol=1e-14)
        np.testing.assert_allclose(T_INV(w) @ T_MATRIX(w), np.eye(2), rtol=0, atol=1e-14)
        np.testing.assert_allclose(np.linalg.inv(T_MATRIX(w)), T_INV(w), rtol=1e-14, atol=1e-15)


@SETTINGS
@given(s=coord, sd=st.floats(-5.0, 5.0), w=omega)
def test_P3_to_pq_from_pq_are_inverses(s, sd, w):
    """(2-15) both ways; and to_pq is the matrix T of (2-10). Round-off: 1e-14 of |s|+|ṡ|/ω."""
    p, q = to_pq(s, sd, w)
    s2, sd2 = from_pq(p, q, w)
    scale = abs(s) + abs(sd) / w + 1e-300
    assert float(s2) == pytest.approx(s, abs=1e-14 * scale)
    assert float(sd2) == pytest.approx(sd, abs=1e-14 * scale * w)
    pq = T_MATRIX(w) @ np.array([s, sd])
    assert float(p) == pytest.approx(pq[0], abs=1e-14 * scale)
    assert float(q) == pytest.approx(pq[1], abs=1e-14 * scale)
    p2, q2 = to_pq(*from_pq(p, q, w), w)
    assert float(p2) == pytest.approx(float(p), abs=1e-14 * scale)
    assert float(q2) == pytest.approx(float(q), abs=1e-14 * scale)


def test_P3_integrated_lipm_is_diagonal_in_pq():
    """P3: integrate ẍ = ω²(x − z_i) numerically, map by T: p = p₀e^{−ωt}, q = q₀e^{ωt}.

    DOP853 at rtol = 1e-13 / atol = 1e-15 gives s, ṡ to ~1e-13 of their size, which is set by
    q·e^{ωt}. p is obtained by cancellation (s − ṡ/ω), so its relative error is
    ~1e-13·|q(t)/p(t)| ≤ 1e-13·(|q₀|/|p₀|)·e^{2ωt}; with |q₀/p₀| ≤ 4 and t ≤ 0.6 (e^{3.72} ≈ 41)
    this is ≤ 2e-11, well inside the spec's 1e-9.
    """
    rng = np.random.default_rng(3)
    z_i = 0.3
    for _ in range(12):
        p0 = rng.uniform(0.2, 1.0) * rng.choice([-1.0, 1.0])
        q0 = rng.uniform(0.2, 0.8) * rng.choice([-1.0, 1.0])
        s0, sd0 = (float(v) for v in from_pq(p0, q0, W2))
        ts = np.linspace(0.0, 0.6, 13)
        sol = solve_ivp(lambda t, u: [u[1], W2**2 * (u[0] - z_i)], (0.0, 0.6),
                        [z_i + s0, sd0], method="DOP853", rtol=1e-13, atol=1e-15, t_eval=ts)
        assert sol.success
        p, q = to_pq(sol.y[0] - z_i, sol.y[1], W2)
        np.testing.assert_allclose(p, p0 * np.exp(-W2 * ts), rtol=1e-9)
        np.testing.assert_allclose(q, q0 * np.exp(W2 * ts), rtol=1e-9)
