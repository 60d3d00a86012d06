"""Baselines (capture-point stepping, DCM step-timing QP) and the capturability analysis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pinwalk.gait import walk
from pinwalk.lipm.capturability import (
    capturable_impulse_range,
    capturable_offset_range,
    capture_offset_inf,
    capture_offsets,
    capture_offsets_koolen,
    impulse_gain,
)
from pinwalk.stabilizers import STABILIZERS, make_stabilizer
from pinwalk.studies.sweep import Grid, SweepConfig, simulate_swm_batch

W = math.sqrt(9.8)
RNG = np.random.default_rng(12)
STATES = np.column_stack([RNG.normal(-0.7, 0.3, 400), RNG.normal(0.2, 0.25, 400)])


def test_registered():
    assert STABILIZERS["capture_point"].__name__ == "CapturePointStepping"
    assert STABILIZERS["dcm_qp"].__name__ == "DcmStepTimingQP"


# -- capture point ----------------------------------------------------------------------------
def test_capture_point_is_s2_deadbeat():
    """With T = T_c and offset = q_c the capture-point step is S2 at k = E_c (documented)."""
    cp, s2 = make_stabilizer("capture_point"), make_stabilizer("s2")
    for p, q in STATES:
        a, b = cp.decide(p, q), s2.decide(p, q)
        assert a.L == pytest.approx(b.L, abs=1e-12) and a.T == b.T


def test_capture_point_lands_on_offset_and_batch_matches():
    cp = make_stabilizer("capture_point")
    lo, hi = cp.capture_region()
    L, T = cp.decide_batch(STATES[:, 0], STATES[:, 1])
    for (p, q), Lb, Tb in zip(STATES, L, T, strict=True):
        d = cp.decide(p, q)
        assert d.L == Lb and d.T == Tb
        assert abs(d.L) <= cp.L_max
        if lo <= q <= hi:
            assert q * cp.E_T - d.L == pytest.approx(cp.offset, abs=1e-12)


def test_capture_point_recovers_every_push_in_its_one_step_region():
    """Push in step K; if q_{K+1,0} lies in the one-step capture region, step K+1 lands it on
    q_c and the walk recovers (vectorised engine, and walk() on a sample)."""
    cfg = SweepConfig(stabilizer="capture_point", grid=Grid(-60, 60, 121, 0.0, 0.35, 36),
                      n_steps=10, push_step=3)
    cp = cfg.make_stabilizer()
    J, t0 = cfg.grid.cases()
    r = simulate_swm_batch(cfg, J, t0)
    # q_{K+1,0}: on the cycle before the push, + the pulse's effect (exact, window = [t0, t0+d))
    d, M, T = cfg.duration_s, 50.0, cp.T_c
    shift = (J / d) / (M * W * W)
    dq = shift * (np.exp(W * (T - t0)) - np.exp(W * (T - t0 - d)))
    q1 = cp.q_c + dq
    lo, hi = cp.capture_region()
    inside = (q1 > lo + 1e-6) & (q1 < hi - 1e-6)
    assert inside.sum() > 1000
    assert r["recovered"][inside].all()
    plant, init = cfg.make_plant(), cfg.initial_state()
    for i in RNG.choice(np.flatnonzero(inside), 5, replace=False):
        assert walk(plant, cp, init, cfg.n_steps, cfg.push(J[i], t0[i]),
                    record_signals=False).recovered


# -- DCM QP -----------------------------------------------------------------------------------
def test_dcm_qp_solution_satisfies_bounds_and_equality():
    qp = make_stabilizer("dcm_qp")
    for q in np.concatenate([STATES[:, 1], [-1.0, -0.4, 0.0, 0.9, 2.0]]):
        x, status, _ = qp.solve(float(q))
        assert status == "PROXQP_SOLVED"
        L, tau, b = x
        tol = 1e-7
        assert -qp.L_max - tol <= L <= qp.L_max + tol
        assert qp.tau_min - tol <= tau <= qp.tau_max + tol
        assert abs(q * tau - L - b) < tol
        d = qp.decide(0.0, float(q))
        assert d.info["qp_status"] == "PROXQP_SOLVED" and "fallback" not in d.info
        assert qp.T_min - 1e-9 <= d.T <= qp.T_max + 1e-9 and abs(d.L) <= qp.L_max


def test_dcm_qp_near_cycle_and_batch_agrees_with_proxsuite():
    qp = make_stabilizer("dcm_qp")
    d = qp.decide(qp.p_c, qp.q_c)
    assert d.L == pytest.approx(qp.L_c, abs=1e-6) and d.T == pytest.approx(qp.T_c, abs=1e-6)
    L, T = qp.decide_batch(STATES[:, 0], STATES[:, 1])
    for (p, q), Lb, Tb in zip(STATES, L, T, strict=True):
        s = qp.decide(p, q)
        assert s.L == pytest.approx(Lb, abs=1e-6) and s.T == pytest.approx(Tb, abs=1e-6)


def test_dcm_qp_fallback_is_flagged(monkeypatch):
    qp = make_stabilizer("dcm_qp")
    monkeypatch.setattr(qp, "solve", lambda q0: (np.full(3, np.nan), "PROXQP_MAX_ITER_REACHED",
                                                  1))
    d = qp.decide(-0.7, 0.25)
    assert d.info["qp_status"] == "PROXQP_MAX_ITER_REACHED" and d.info["fallback"]
    assert d.T == qp.T_c and d.L == pytest.approx(0.25 * qp.E_c - qp.q_c)


# -- capturability ----------------------------------------------------------------------------
def test_koolen_closed_form_matches_recursion():
    w, l, dt, r = W, 0.75, 0.3, 0.11
    d = capture_offsets_koolen(6, w, l, dt, r)
    rec = [r]
    for _ in range(6):
        rec.append(r + math.exp(-w * dt) * (l + rec[-1] - r))
    assert np.allclose(d, rec, atol=1e-14)
    # ∞ limit with T = T_min(L_max): S4's controllable region (3-32)
    s4 = make_stabilizer("s4")
    lim = capture_offsets_koolen(400, w, l, dt)[-1]
    assert lim == pytest.approx(s4.controllable_region()[1], abs=1e-12)


def test_coupled_offsets_increase_to_their_limit():
    d = capture_offsets(60, W, 0.75, 3.0, 0.05)
    assert np.all(np.diff(d) >= 0) and np.all(np.diff(d[:10]) > 0)
    assert d[-1] == pytest.approx(capture_offset_inf(W, 0.75, 3.0, 0.05), abs=1e-9)
    assert capture_offset_inf(W, 0.75, 3.0, 0.05) > 0.4815      # beats constant L = L_max


def test_capturable_impulse_limits():
    assert impulse_gain(W, 50.0, 1e-12) == pytest.approx(1 / (50 * W), rel=1e-9)
    lo, hi = capturable_impulse_range(0.2, 0.1, math.inf, W, 50.0, 0.05, 0.75, 3.0, 0.05)
    lo1, hi1 = capturable_impulse_range(0.2, 0.1, 1, W, 50.0, 0.05, 0.75, 3.0, 0.05)
    assert lo < lo1 < 0 < hi1 < hi
    # 0 steps: only the foot
    assert capturable_offset_range(0, 0.1, W, 0.75, 3.0, 0.05, 0.11, 0.11) == (-0.11, 0.11)
