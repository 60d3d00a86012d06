"""The Ch. 3 torso walker (rigid torso, massless legs) as a plant of the shared walking loop."""

import math

import numpy as np
import pytest

from pinwalk.gait import walk
from pinwalk.lipm.cwm import MomentumReferences
from pinwalk.lipm.step import step_map
from pinwalk.params import PushSpec
from pinwalk.plants.base import InitialState
from pinwalk.plants.swm import SwmPlant
from pinwalk.plants.torso import TorsoWalker, joint_torques, stance_leg_ik
from pinwalk.stabilizers import make_stabilizer
from pinwalk.studies.scenarios import backward_initial_state, benchmark_initial_state


def test_leg_length_from_L_max_3_37():
    """(3-37): L_max = 2 sqrt((l1 + l2)^2 - h^2) with L_max = 0.75, h = 1 -> l1 + l2 = 1.0680."""
    tw = TorsoWalker()
    assert tw.l1 + tw.l2 == pytest.approx(1.0680005, abs=1e-6)
    assert 2 * math.sqrt((tw.l1 + tw.l2) ** 2 - 1.0) == pytest.approx(0.75, abs=1e-12)


@pytest.mark.parametrize("dx,dy", [(0.1, 0.95), (-0.3, 0.9), (0.25, 1.0)])
def test_stance_leg_ik_reaches_the_hip(dx, dy):
    """(3-35): the forward kinematics of the IK solution is the hip position (round-off)."""
    l1 = l2 = 0.534
    p1, p2, ok = stance_leg_ik(dx, dy, l1, l2)
    assert ok
    assert l1 * math.cos(p1) + l2 * math.cos(p1 + p2) == pytest.approx(dx, abs=1e-12)
    assert l1 * math.sin(p1) + l2 * math.sin(p1 + p2) == pytest.approx(dy, abs=1e-12)


def test_ankle_torque_is_cop_offset_times_Fy_3_36():
    """(3-36): with F_x from (3-34)(3), the ankle torque is exactly Δz·F_y (point feet suffice
    for the stepping stabilizers, whose Δz = 0)."""
    x, y, z_i, dz, fy, tz = 0.08, 0.97, 0.0, 0.04, 612.0, -7.5
    fx = (tz + (x - z_i - dz) * fy) / y
    p1, p2, _ = stance_leg_ik(x - z_i, y, 0.534, 0.534)
    t_ankle, t_knee, t_hip = joint_torques(p1, p2, 0.534, 0.534, fx, fy, tz)
    assert t_ankle == pytest.approx(dz * fy, rel=1e-12)
    assert t_hip == tz


@pytest.mark.parametrize("name", ["s1", "s2", "s3", "s4", "optimal"])
def test_torso_walker_reproduces_swm_without_excitation(name):
    """Spec ch3 §7.4: with A_y = A_H = 0, no push, y0 = h, θ0 = 0 the physical model is the SWM.

    The torso walker integrates (3-33) with RK4 at 1 ms; on the SWM the flow is exact. RK4's
    global error here is ~(ω dt)^4 ≈ 1e-10 per step, amplified by at most e^{ωT} ≈ 3.5 per
    step through q over a converging closed loop: 1e-7 m bounds it with margin.
    """
    init = benchmark_initial_state(name)
    tw = TorsoWalker(refs=MomentumReferences.zero())
    a = walk(tw, make_stabilizer(name), init, 12)
    b = walk(SwmPlant(), make_stabilizer(name), init, 12)
    pa, pb = a.initial_states(), b.initial_states()
    assert not a.fell and not b.fell
    assert np.max(np.abs(pa - pb)) < 1e-7
    assert max(abs(s.L - t.L) for s, t in zip(a.steps, b.steps, strict=True)) < 1e-7
    assert max(abs(s.T - t.T) for s, t in zip(a.steps, b.steps, strict=True)) < 1e-7


def test_torso_cop_equals_reference_and_principal_equation():
    """(3-34)(3) inverts the Principal Equation: the CoP of the control force is z_i + Δz each
    tick, and (2-3) evaluated on the logged motion (control part) gives it back (round-off)."""
    r = walk(TorsoWalker(), make_stabilizer("s1"), benchmark_initial_state("s1", True), 4)
    s = r.signals
    np.testing.assert_allclose(s["cop"][1:], (s["z_i"] + s["dz"])[1:], atol=1e-9)
    M, g = 50.0, 9.8
    x, y = s["x"], s["y"]
    z = x + (s["T_z"] / M - y * s["F_x"] / M) / (g + (s["F_y"] / M - g))
    np.testing.assert_allclose(z[1:], s["cop"][1:], atol=1e-9)


def test_push_impulse_matches_table_3_2():
    """Table 3-2: 100 % is ΔL_x = +10 N·s, ΔL_y = −10 N·s, ΔH = −10 N·m·s over 0.05 s."""
    p = PushSpec(1.0)
    assert p.force_x_N * p.duration_s == pytest.approx(10.0)
    assert p.force_z_N * p.duration_s == pytest.approx(-10.0)
    assert p.torque_Nm * p.duration_s == pytest.approx(-10.0)
    # the walking loop applies the pulse on exactly 50 ticks of 1 ms
    r = walk(TorsoWalker(), make_stabilizer("s2"), benchmark_initial_state("s2", True), 8,
             PushSpec(1.0))
    assert int(np.sum(r.signals["push"])) == 50


def test_backward_start_s2_s4_violate_leg_distances():
    """Spec ch3 §7.3 / P6: from the far backward start S2 (L_max limit off, spec A7) and S4 reach
    the forward cycle but violate D1/D2 (|D| > L_max/2), as the thesis reports."""
    back = backward_initial_state(physical=True)
    for name, kw in (("s2", {"enforce_L_max": False}), ("s4", {})):
        r = walk(TorsoWalker(), make_stabilizer(name, **kw), back, 20)
        assert not r.fell
        v = r.violation_counts()
        assert v["D1"] + v["D2"] > 0, (name, v)
        assert r.steps[-1].q0 > 0  # walking forward at the end


def test_s2_with_L_max_cannot_recover_the_backward_start():
    """(3-24): q_{1,0} = −0.37 is outside S2's region |q| < 0.300, so with |L| ≤ L_max it
    diverges (spec A7)."""
    r = walk(TorsoWalker(), make_stabilizer("s2"), backward_initial_state(physical=True), 20)
    assert r.fell or not r.recovered


def test_torso_bad_input():
    with pytest.raises(ValueError, match="shank_m"):
        TorsoWalker(shank_m=2.0)
    with pytest.raises(ValueError, match="mass_kg"):
        TorsoWalker(mass_kg=-1)
    with pytest.raises(ValueError, match="dt"):
        TorsoWalker(dt=0.0)


def test_unilateral_contact_makes_pulling_a_fall():
    """With unilateral=True a stance leg that would have to pull (F_y ≤ 0) ends the run."""
    init = InitialState(x0=-0.1, xd0=1.2, y0=1.0, yd0=3.0)  # launched upward: F_y < 0 needed
    r = walk(TorsoWalker(unilateral=True), make_stabilizer("s2"), init, 3)
    assert r.fell and "contact lost" in r.fall_reason
    r2 = walk(TorsoWalker(unilateral=False), make_stabilizer("s2"), init, 3)
    assert not r2.fell and "contact" in r2.steps[0].violations


def test_swm_step_map_consistency_of_torso_free_run():
    """Sanity: the first step of the excitation-free torso walker equals (2-19)."""
    init = benchmark_initial_state("s2")
    r = walk(TorsoWalker(refs=MomentumReferences.zero()), make_stabilizer("s2"), init, 2)
    s0 = r.steps[0]
    p1, q1 = step_map(s0.p0, s0.q0, s0.L, s0.T, r.omega)
    assert r.steps[1].p0 == pytest.approx(float(p1), abs=1e-9)
    assert r.steps[1].q0 == pytest.approx(float(q1), abs=1e-9)


def test_clock_option():
    """The torso walker's Table 3-2 references on a named clock (spec ch3 A9): printed by
    default, step on request, with T_ref = T_c either way; given references and a different
    clock contradict each other (one clear error)."""
    from pinwalk.errors import ParameterError

    assert TorsoWalker().refs.clock == "printed"
    tw = TorsoWalker(clock="step")
    assert tw.refs.clock == "step" and tw.refs.T_ref == 0.4
    with pytest.raises(ParameterError, match="contradicts"):
        TorsoWalker(refs=MomentumReferences(clock="printed"), clock="step")


def test_s3_settles_on_the_step_clock_only():
    """Spec ch3 A9 / issue 17: S3's only input is T_i. With the printed clock the reference
    phase at touchdown depends on T_i, so the per-step disturbance changes with S3's own choice
    and its deadbeat loop wanders (never five step starts within ±5 cm of q_c); with the step
    clock every step runs one reference period and S3 settles without a push."""
    init = benchmark_initial_state("s3", physical=True)
    printed = walk(TorsoWalker(), make_stabilizer("s3"), init, 20, record_signals=False)
    step = walk(TorsoWalker(clock="step"), make_stabilizer("s3"), init, 20,
                record_signals=False)
    assert not printed.fell and not printed.recovered
    assert step.recovered
