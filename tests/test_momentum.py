"""The momentum controller (3-34): the zero-reference shortcut changes no bit."""

from __future__ import annotations

import math
import random
import struct

from pinwalk.lipm.cwm import MomentumReferences
from pinwalk.lipm.momentum import MomentumGains, momentum_forces


def _evaluated(x, y, yd, H, H_int, z_des, t, T_i, refs, k, M, I, h, g, theta0):
    """(3-34) with every reference evaluated (no shortcut)."""
    y_des, yd_des, ydd_des = refs.height(t, h, T_i)
    th_des, thd_des, thdd_des = refs.pitch(t, M, I, h, T_i)
    fy = M * (g + ydd_des + k.kv_y * (yd_des - yd) + k.kp_y * (y_des - y))
    tz = I * (thdd_des + k.kv_theta * (thd_des - H / I)
              + k.kp_theta * (th_des - (theta0 + H_int / I)))
    return (tz + (x - z_des) * fy) / y, fy, tz


def test_vanishes():
    assert MomentumReferences.zero().vanishes()
    assert not MomentumReferences().vanishes()
    stretch = MomentumReferences(A_y=0.0, A_H_ratio=0.0, clock="step")
    assert stretch.vanishes(0.4) and stretch.vanishes(math.inf)


def test_step_clock_while_standing_keeps_the_reference_period():
    """Standing (T_i = ∞, the stop phase) has no step to stretch to: the "step" clock then
    runs the references at T_ref, like the "printed" clock (it used to divide by zero)."""
    kw = dict(A_y=0.02, A_H_ratio=0.2, phi_H=0.3, T_ref=0.4)
    st, sp = MomentumReferences(clock="step", **kw), MomentumReferences(clock="printed", **kw)
    for t in (0.0, 0.13, 1.7):
        assert st.height(t, 0.9, math.inf) == sp.height(t, 0.9)
        assert st.pitch(t, 30.0, 5.0, 0.9, math.inf) == sp.pitch(t, 30.0, 5.0, 0.9)


def test_zero_references_bit_identical():
    """Signed zeros included: the shortcut must reproduce even the sign of a zero T_z."""
    rng = random.Random(3)
    zeros = (0.0, -0.0)

    def pick(lo, hi):
        return rng.choice(zeros) if rng.random() < 0.4 else rng.uniform(lo, hi)

    for _ in range(5000):
        refs = MomentumReferences(A_y=0.0, A_H_ratio=0.0, phi_y=rng.uniform(-3, 3),
                                  phi_H=rng.choice((0.0, math.pi, rng.uniform(-3, 3))),
                                  clock=rng.choice(("printed", "step", "global")))
        gains = MomentumGains(*(rng.choice((0.0, rng.uniform(0, 900))) for _ in range(4)))
        args = (pick(-1, 1), rng.uniform(0.6, 1.1), pick(-1, 1), pick(-5, 5), pick(-1, 1),
                pick(-1, 1), rng.uniform(0, 2), rng.choice((None, 0.3, 0.4, math.inf)), refs, gains,
                30.0, rng.uniform(1, 10), 0.9, 9.8, pick(-0.3, 0.3))
        got, want = momentum_forces(*args), _evaluated(*args)
        assert [struct.pack("<d", v) for v in got] == [struct.pack("<d", v) for v in want], args


def test_stop_phase_with_the_step_clock_walks():
    """A CWM walk that comes to a stop under the "step" clock stands still at the end."""
    from pinwalk.gait import walk
    from pinwalk.plants import make_plant
    from pinwalk.stabilizers import make_stabilizer
    from pinwalk.studies.scenarios import cycle_initial_state

    st = make_stabilizer("s2")
    plant = make_plant("cwm")
    plant.refs = MomentumReferences(clock="step")
    r = walk(plant, st, cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega), 5, stop_s=1.0)
    assert not r.fell and r.stop_speed_mps < 0.05  # gait.STOPPED_SPEED_MPS


def test_clock_names():
    """The benchmark's two clocks are "printed" (Table 3-2 as written, the default) and "step"
    (period T_i); "stretch" (period T_i, amplitudes scaled) and "global" remain for comparison;
    anything else is one clear error listing the clocks."""
    import pytest

    from pinwalk.errors import ParameterError

    assert MomentumReferences().clock == "printed"
    assert MomentumReferences(clock="stretch").clock == "stretch"
    with pytest.raises(ParameterError, match="clock = 'tick'.*printed, step, stretch, global"):
        MomentumReferences(clock="tick")


def test_step_clock_is_one_period_per_step():
    """With the step clock the references run one full period over the planned step T_i with
    the printed amplitudes: the height is lowest, h − A_y, at both ends of the step for any T_i
    (no jump at a touchdown between equal steps), and ÿ_des(0) = A_y (2π/T_i)² — at
    T_min(L_c) = 0.2167 s that is 21 m/s² > g, the stance-leg pull spec ch3 A9 warns of. The
    printed clock at T_i ≠ T_c ends the step elsewhere."""
    import pytest

    ref = MomentumReferences(clock="step")
    pr = MomentumReferences(clock="printed")
    for T_i in (0.2167, 0.3, 0.52):
        y0, yd0, ydd0 = ref.height(0.0, 1.0, T_i)
        yT, ydT, yddT = ref.height(T_i, 1.0, T_i)
        assert y0 == pytest.approx(0.975, abs=1e-15) and yT == pytest.approx(0.975, abs=1e-12)
        assert ydd0 == pytest.approx(0.025 * (2 * math.pi / T_i) ** 2, rel=1e-12)
        assert yddT == pytest.approx(ydd0, rel=1e-9)
        assert abs(pr.height(T_i, 1.0)[0] - pr.height(0.0, 1.0)[0]) > 1e-3
    assert ref.height(0.0, 1.0, 0.2167)[2] == pytest.approx(21.0, abs=0.05)
