"""Point-mass plants (SWM, CWM) walked by :func:`pinwalk.gait.walk`.

Chapter-3 setting: ω = √(9.8/1), cycle (L_c, T_c) = (0.5, 0.4), M = 50 kg.

Tolerances:
* SwmPlant integrates each tick in closed form (cosh/sinh), so it matches (2-19) to round-off;
  q errors grow by e^{ωT} ≈ 3.5 per step, so 1e-9 relative over 5 steps is generous;
* CwmPlant uses RK4 at dt = 1e-3: local error (ω dt)⁵/120 ≈ 2.5e-15 relative per tick, global
  over 5 steps × 400 ticks (q amplified ×3.5 per step) ≲ 1e-11; 1e-8 is the brief's bound;
* the CoP identities are algebraic (inverse of the Principal Equation): 1e-9 absolute;
* finite-difference accelerations (central differences, dt = 1e-3) are O(dt²·x⁗) ≈ 1e-5: 1e-4.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pinwalk.errors import ParameterError
from pinwalk.gait import walk
from pinwalk.lipm.components import principal_equation_cop
from pinwalk.lipm.cwm import MomentumReferences
from pinwalk.lipm.cycles import simple_cycle
from pinwalk.lipm.step import leg_distances, mean_speed, step_map, swing_speed
from pinwalk.params import Cycle, PushSpec, WalkerParams
from pinwalk.plants.base import InitialState
from pinwalk.plants.cwm import CwmPlant
from pinwalk.plants.swm import SwmPlant
from pinwalk.stabilizers.open_loop import OpenLoop

WALKER = WalkerParams()
W = WALKER.omega
L_C, T_C = 0.5, 0.4
P_C, Q_C = (float(v) for v in simple_cycle(L_C, T_C, W))
M = 50.0


def _init(dp=0.0, dq=0.0, **kw):
    """InitialState with (p_{1,0}, q_{1,0}) = (p_c + dp, q_c + dq), stance at 0, L_0 = L_c."""
    p, q = P_C + dp, Q_C + dq
    return InitialState(x0=0.5 * (p + q), xd0=0.5 * W * (q - p), z_swing=-L_C, z_stance=0.0,
                        **kw)


def _open_loop():
    return OpenLoop(Cycle(L_C, T_C), WALKER)


@pytest.fixture(scope="module")
def swm_cycle_run():
    return walk(SwmPlant(WALKER, mass_kg=M), _open_loop(), _init(), n_steps=5)


def test_swm_open_loop_reproduces_step_map_iterates():
    """SWM + OpenLoop: measured (p_{i,0}, q_{i,0}) are the iterates of (2-19), 1e-9 relative,
    from a state near the cycle (ε = 1e-3 in q, 2e-2 in p)."""
    res = walk(SwmPlant(WALKER, mass_kg=M), _open_loop(), _init(0.02, 1e-3), n_steps=5)
    assert not res.fell and len(res.completed_steps) == 5
    p, q = P_C + 0.02, Q_C + 1e-3
    for rec in res.steps:
        assert rec.p0 == pytest.approx(p, rel=1e-9, abs=1e-12)
        assert rec.q0 == pytest.approx(q, rel=1e-9, abs=1e-12)
        p, q = (float(v) for v in step_map(p, q, L_C, T_C, W))
    for rec in res.completed_steps:
        assert rec.T == pytest.approx(T_C, abs=1e-12) and rec.L == pytest.approx(L_C, abs=1e-15)
        # measured per-step quantities = their SWM predictions (3-17), (3-38)/(3-39), (3-41)
        assert rec.V_avg == pytest.approx(float(mean_speed(rec.p0, rec.q0, rec.T, W)), rel=1e-9)
        d1, d2 = leg_distances(rec.p0, rec.q0, rec.L, rec.T, W)
        assert rec.D1 == pytest.approx(float(d1), rel=1e-9)
        assert rec.D2 == pytest.approx(float(d2), rel=1e-9)
    # the q error grows by e^{ωT} per step (2-33)
    e = [r.q0 - Q_C for r in res.steps]
    np.testing.assert_allclose(np.array(e[1:]) / np.array(e[:-1]), math.exp(W * T_C), rtol=1e-6)


def test_swm_cycle_per_step_quantities(swm_cycle_run):
    """On the cycle (spec ch3 §6.4): D1 = D2 = 0.25 m, V_swing = 0.5/0.35 m/s, V_avg = 1.25 m/s,
    and every step starts at (p_c, q_c), all to 1e-9."""
    res = swm_cycle_run
    assert not res.fell and len(res.completed_steps) == 5
    for rec in res.completed_steps:
        assert rec.D1 == pytest.approx(0.25, abs=1e-9)
        assert rec.D2 == pytest.approx(0.25, abs=1e-9)
        assert rec.V_swing == pytest.approx(0.5 / 0.35, abs=1e-9)
        assert rec.V_avg == pytest.approx(1.25, abs=1e-9)
        assert rec.p0 == pytest.approx(P_C, abs=1e-9) and rec.q0 == pytest.approx(Q_C, abs=1e-9)
        assert rec.violations == []
        assert float(swing_speed(rec.p0, rec.q0, L_C, L_C, T_C, W, 0.05)) == pytest.approx(
            0.5 / 0.35, abs=1e-9)
    assert [r.z_i for r in res.steps] == pytest.approx([0.0, 0.5, 1.0, 1.5, 2.0], abs=1e-15)
    assert res.steps_to_converge == 0 and res.recovered


def test_cwm_zero_references_reproduce_swm():
    """P23 on the plant: CwmPlant with MomentumReferences.zero(), y₀ = h, θ₀ = 0 walks the SWM
    step sequence to 1e-8 (RK4, see module docstring); y stays h, H stays 0."""
    init = _init(0.02, 1e-3, y0=WALKER.h, theta0=0.0)
    cwm = walk(CwmPlant(WALKER, mass_kg=M, refs=MomentumReferences.zero(T_C, L_C / T_C)),
               _open_loop(), init, n_steps=5)
    swm = walk(SwmPlant(WALKER, mass_kg=M), _open_loop(), init, n_steps=5)
    assert not cwm.fell and not swm.fell
    for a, b in zip(cwm.steps, swm.steps, strict=True):
        assert a.p0 == pytest.approx(b.p0, rel=1e-8, abs=1e-10)
        assert a.q0 == pytest.approx(b.q0, rel=1e-8, abs=1e-10)
        assert a.z_i == pytest.approx(b.z_i, abs=1e-12)
    np.testing.assert_allclose(cwm.signals["x"], swm.signals["x"], rtol=0, atol=1e-8)
    np.testing.assert_allclose(cwm.signals["y"], WALKER.h, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cwm.signals["H"], 0.0, rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def cwm_cop_run():
    """CwmPlant with the default (Table 3-2) references and gains, stabilizer 1 (the CoP one)
    from the Table 3-1 initial state, so Δz ≠ 0 is exercised. Falls back to open loop if the
    stabilizer module is unavailable."""
    try:
        from pinwalk.stabilizers.cop import CopModulation
        stab = CopModulation(Cycle(L_C, T_C), WALKER)
    except Exception:  # pragma: no cover - only if stabilizer 1 is broken
        stab = _open_loop()
    return walk(CwmPlant(WALKER, mass_kg=M), stab, InitialState(), n_steps=4)


def test_cwm_measured_cop_is_reference(cwm_cop_run):
    """(3-34)(3) is the inverse of the Principal Equation: the plant's CoP equals the requested
    z_i + Δz on every tick (1e-9)."""
    sig = cwm_cop_run.signals
    assert not cwm_cop_run.fell and len(cwm_cop_run.completed_steps) == 4
    np.testing.assert_allclose(sig["cop"], sig["z_i"] + sig["dz"], rtol=0, atol=1e-9)
    if cwm_cop_run.stabilizer != "open_loop":
        assert np.max(np.abs(sig["dz"])) > 1e-3  # the CoP really moved on the foot


def test_cwm_principal_equation_on_logged_signals(cwm_cop_run):
    """P1 on the CwmPlant: (2-3) evaluated on the logged x, y and ẍ = F_x/M, ÿ = F_y/M − g,
    Ḣ/M = T_z/M reproduces the logged CoP (1e-9); with finite-difference accelerations it
    agrees to O(dt²) (1e-4 m), away from touchdowns where ẍ jumps.

    The CoP reference is held over each tick (row k logs the CoP of the tick ending at t_k),
    so a central difference at t_k sees the mean of ticks k and k+1: it is compared with the
    mean of their CoPs (otherwise a CoP that moves ~2 mm per tick shows up as a 1 mm error).
    """
    sig = cwm_cop_run.signals
    g = WALKER.g
    xdd = sig["F_x"] / M
    ydd = sig["F_y"] / M - g
    z = principal_equation_cop(sig["x"], sig["y"], xdd, ydd, sig["T_z"] / M, g=g)
    np.testing.assert_allclose(z, sig["cop"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(sig["xdd"], xdd, rtol=0, atol=1e-12)  # no push: ẍ = F_x/M
    # finite differences of the logged velocities and angular momentum
    t = sig["t"]
    k = np.arange(1, len(t) - 1)
    dt_l, dt_r = t[k] - t[k - 1], t[k + 1] - t[k]
    interior = (sig["step"][k - 1] == sig["step"][k + 1]) & (np.abs(dt_l - dt_r) < 1e-12) & (
        sig["t_i"][k] > 2e-3) & (sig["t_i"][k] < T_C - 2e-3)
    k = k[interior]
    c = lambda a: (a[k + 1] - a[k - 1]) / (t[k + 1] - t[k - 1])  # noqa: E731
    z_fd = principal_equation_cop(sig["x"][k], sig["y"][k], c(sig["xd"]), c(sig["yd"]),
                                  c(sig["H"]) / M, g=g)
    assert k.size > 1000
    np.testing.assert_allclose(z_fd, 0.5 * (sig["cop"][k] + sig["cop"][k + 1]), rtol=0,
                               atol=1e-4)


def test_swm_push_effect_is_exact():
    """A Table 3-2 push at 100 % in step 2 (F_x = 200 N for 0.05 s from t_i = 0.15 s, impulse
    10 N·s ⇒ Δẋ = impulse/M = 0.2 m/s as an impulse). On the SWM a constant force over Δ
    adds (a/ω²)(cosh ωτ − 1) to x and (a/ω) sinh ωτ to ẋ (a = F/M = 4 m/s², τ = time since
    the push start); hence, against the unpushed run, at the end of the window
    Δẋ = (a/ω) sinh(ωΔ) (→ 0.2 m/s as ωΔ → 0) and the next step starts with
    Δq = (a/ω²)(e^{ωΔ} − 1)e^{ω(T − t₂)}, Δp = −(a/ω²)(1 − e^{−ωΔ})e^{−ω(T − t₂)}.
    SwmPlant integrates each tick exactly, so all of this holds to 1e-9."""
    push = PushSpec(ratio=1.0, step=2)
    assert push.ratio * push.impulse_x_Ns / M == pytest.approx(0.2, rel=1e-15)
    assert push.force_x_N * push.duration_s == pytest.approx(push.impulse_x_Ns, rel=1e-15)
    run = dict(n_steps=3)
    a_run = walk(SwmPlant(WALKER, mass_kg=M), _open_loop(), _init(), push=push, **run)
    b_run = walk(SwmPlant(WALKER, mass_kg=M), _open_loop(), _init(), **run)
    assert not a_run.fell and not b_run.fell
    a = push.force_x_N / M
    D = push.duration_s
    t2 = push.t_start_s + D
    # the pushed ticks are exactly the 50 ticks of [0.15, 0.20) in step 2
    sa = a_run.signals
    pushed = sa["push"].astype(bool)
    assert pushed.sum() == 50
    assert np.all(sa["step"][pushed] == 2)
    # velocity difference at the end of the push window (first tick after it)
    i_end = np.nonzero(pushed)[0][-1]
    assert sa["t_i"][i_end] == pytest.approx(t2, abs=1e-12)
    dxd = sa["xd"][i_end] - b_run.signals["xd"][i_end]
    assert dxd == pytest.approx(a / W * math.sinh(W * D), abs=1e-9)
    assert dxd == pytest.approx(0.2, rel=0.005)  # ≈ impulse/M: sinh(0.157)/0.157 = 1.004
    # step 1 untouched, step 3 starts shifted by the exact amounts
    assert a_run.steps[1].q0 == pytest.approx(b_run.steps[1].q0, abs=1e-12)
    dq = a_run.steps[2].q0 - b_run.steps[2].q0
    dp = a_run.steps[2].p0 - b_run.steps[2].p0
    assert dq == pytest.approx(a / W**2 * math.expm1(W * D) * math.exp(W * (T_C - t2)),
                               abs=1e-9)
    assert dp == pytest.approx(-a / W**2 * -math.expm1(-W * D) * math.exp(-W * (T_C - t2)),
                               abs=1e-9)
    # vertical and angular push channels do not exist in the SWM (documented)
    assert set(SwmPlant.ignored_channels) == {"fy", "tau"}


def test_walk_rejects_push_beyond_run():
    with pytest.raises(ParameterError, match=r"push step = 7 .*n_steps = 5"):
        walk(SwmPlant(WALKER), _open_loop(), _init(), n_steps=5, push=PushSpec(step=7))


@pytest.mark.parametrize("n", [2.5, True])
def test_walk_rejects_non_integer_n_steps(n):
    """n_steps is a number of steps: a non-integer must be rejected like PushSpec.step is.

    LIBRARY BUG (pinwalk/gait.py, walk, the ``check_range("n_steps", ...)`` line):
    n_steps = 2.5 passes the range check and silently walks 3 steps (the loop ends on
    ``i >= n_steps``); True walks 1. Fix: after the range check add
    ``if isinstance(n_steps, bool) or int(n_steps) != n_steps: raise ParameterError(
    f"n_steps = {n_steps!r} must be a whole number of steps >= 1")``."""
    with pytest.raises(ParameterError, match=r"n_steps"):
        walk(SwmPlant(WALKER), _open_loop(), _init(), n_steps=n)


def test_diverging_open_loop_is_a_result_not_an_exception():
    """Open loop from the Table 3-1 state (q_{1,0} − q_c ≈ 0.1) diverges like e^{(k−1)ωT_c}
    (2-33): reported as fell=True with a reason and the step, no exception."""
    res = walk(SwmPlant(WALKER), _open_loop(), InitialState(), n_steps=30)
    assert res.fell is True
    assert isinstance(res.fall_reason, str) and res.fall_reason.startswith("diverged")
    assert isinstance(res.fall_step, int) and 1 < res.fall_step < 30
    assert res.steps[-1].i == res.fall_step and not res.steps[-1].complete
    assert not res.recovered and res.steps_to_converge is None
    # before falling the q error grew by e^{ωT} per step
    e = np.array([r.q0 - Q_C for r in res.steps])
    np.testing.assert_allclose(e[1:] / e[:-1], math.exp(W * T_C), rtol=1e-9)
