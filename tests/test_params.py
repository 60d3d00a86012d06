"""Parameters: thesis defaults and the rejection of bad input with a message that names the
parameter and its allowed range (pinwalk.errors, pinwalk.params, describe_cycle)."""

from __future__ import annotations

import math
import re

import pytest

from pinwalk.errors import CycleInfeasibleError, ParameterError, check_finite, check_range
from pinwalk.lipm.cwm import MomentumReferences
from pinwalk.lipm.cycles import describe_cycle
from pinwalk.lipm.momentum import MomentumGains
from pinwalk.params import Cycle, Limits, PushSpec, WalkerParams
from pinwalk.plants.base import InitialState
from pinwalk.plants.cwm import CwmPlant
from pinwalk.plants.swm import SwmPlant

NONFINITE = [math.nan, math.inf, -math.inf]


def test_error_hierarchy():
    assert issubclass(ParameterError, ValueError)
    assert issubclass(CycleInfeasibleError, ParameterError)
    assert issubclass(CycleInfeasibleError, ValueError)


# --------------------------------------------------------------------------- defaults
def test_defaults_are_thesis_values():
    """Tables 3-1 / 3-2 (spec ch2 §11.2)."""
    w = WalkerParams()
    assert (w.g, w.h) == (9.8, 1.0)
    assert w.omega == pytest.approx(math.sqrt(9.8), rel=1e-15)
    lim = Limits()
    assert (lim.L_max, lim.V_max, lim.T_0, lim.dz_min, lim.dz_max) == (0.75, 3.0, 0.05,
                                                                       -0.11, 0.11)
    assert lim.T_min(0.5) == pytest.approx(0.5 / 3.0 + 0.05, rel=1e-15)
    assert lim.T_min(-0.5) == lim.T_min(0.5)
    c = Cycle()
    assert (c.L_c, c.T_c) == (0.5, 0.4)
    assert c.V_c == pytest.approx(1.25, rel=1e-15)
    push = PushSpec()
    assert (push.impulse_x_Ns, push.impulse_z_Ns, push.impulse_pitch_Nms) == (10.0, -10.0,
                                                                             -10.0)
    assert (push.step, push.t_start_s, push.duration_s, push.ratio) == (7, 0.15, 0.05, 1.0)
    assert push.force_x_N * push.duration_s == pytest.approx(10.0, rel=1e-15)
    init = InitialState()
    assert (init.x0, init.xd0, init.z_swing, init.z_stance) == (-0.1, 1.253, -0.2, 0.0)
    assert init.L_prev == pytest.approx(0.2, rel=1e-15)
    # Table 3-1: p_{1,0} = −0.5, q_{1,0} = 0.3 from x₀ = −0.1, ẋ₀ = 1.253 (3 printed digits)
    p0 = init.x0 - init.xd0 / w.omega
    q0 = init.x0 + init.xd0 / w.omega
    assert p0 == pytest.approx(-0.5, abs=5e-4) and q0 == pytest.approx(0.3, abs=5e-4)
    refs = MomentumReferences()
    assert (refs.A_y, refs.phi_y, refs.A_H_ratio, refs.T_ref, refs.V_c) == (
        0.025, -math.pi / 2, 0.05, 0.4, 1.25)
    cwm = CwmPlant()
    assert (cwm.M, cwm.I, cwm.dt) == (50.0, 4.0, 1e-3)
    assert SwmPlant().mass_kg == 50.0
    # the default cycle satisfies the default limits
    c.check_feasible(lim)


# --------------------------------------------------------------------------- ranges
@pytest.mark.parametrize("h", [0.0, -1.0])
def test_h_must_be_positive(h):
    with pytest.raises(ParameterError, match=r"^h = .* m is outside the allowed range \(0, "):
        WalkerParams(h=h)


@pytest.mark.parametrize("g", [0.0, -9.8])
def test_g_must_be_positive(g):
    with pytest.raises(ParameterError, match=r"^g = .* is outside the allowed range \(0, "):
        WalkerParams(g=g)


@pytest.mark.parametrize("T", [0.0, -0.4])
def test_T_c_must_be_positive(T):
    with pytest.raises(ParameterError, match=r"^T_c = .* s is outside the allowed range \(0, "):
        Cycle(L_c=0.5, T_c=T)
    with pytest.raises(ParameterError, match=r"^T = .* s is outside the allowed range \(0, "):
        describe_cycle(0.5, T)


def test_L_c_zero_is_infeasible():
    with pytest.raises(CycleInfeasibleError, match=r"L_c = 0 m .*allowed: L_c != 0"):
        Cycle(L_c=0.0)
    with pytest.raises(CycleInfeasibleError, match=r"L = 0 m .*allowed: 0 < \|L\| < L_max"):
        describe_cycle(0.0, 0.4)


@pytest.mark.parametrize("L", [0.8, -0.8, 0.75])
def test_step_longer_than_L_max(L):
    """(2-26): |L| < L_max (= 0.75 m), strict."""
    with pytest.raises(CycleInfeasibleError, match=r"violates \(2-26\): allowed .*L_max = 0\.75"):
        describe_cycle(L, 0.6)
    with pytest.raises(CycleInfeasibleError, match=r"\|L_c\| = .* allowed \|L_c\| < L_max"):
        Cycle(L_c=L, T_c=0.6).check_feasible(Limits())


def test_cycle_violating_T_min():
    """(2-27): T_c > T_min(L_c) = |L|/V_max + T_0 = 0.216667 s for L = 0.5."""
    with pytest.raises(CycleInfeasibleError,
                       match=r"^T = 0\.2 s violates \(2-27\): allowed T > T_min\(L\) = "
                             r"\|L\|/V_max \+ T_0 = 0\.216667 s"):
        describe_cycle(0.5, 0.2)
    with pytest.raises(CycleInfeasibleError, match=r"T_c = 0\.2 s violates \(2-27\)"):
        Cycle(L_c=0.5, T_c=0.2).check_feasible(Limits())


def test_limits_ranges():
    for kw, name in [({"L_max": 0.0}, "L_max"), ({"V_max": -1.0}, "V_max"),
                     ({"T_0": -0.01}, "T_0"), ({"dz_min": 0.1}, "dz_min"),
                     ({"dz_max": -0.1}, "dz_max")]:
        with pytest.raises(ParameterError, match=rf"^{name} = .* outside the allowed range"):
            Limits(**kw)


def test_push_spec_ranges():
    with pytest.raises(ParameterError, match=r"push ratio = -1 .*allowed range \[0, "):
        PushSpec(ratio=-1.0)
    with pytest.raises(ParameterError, match=r"push step = 0 .*allowed range \[1, "):
        PushSpec(step=0)
    with pytest.raises(ParameterError, match=r"push step = 2\.5 must be a whole step index"):
        PushSpec(step=2.5)
    with pytest.raises(ParameterError, match=r"push duration_s = 0 s .*allowed range \(0, "):
        PushSpec(duration_s=0.0)


# --------------------------------------------------------------------------- non-finite
@pytest.mark.parametrize("bad", NONFINITE)
@pytest.mark.parametrize(
    "build, name",
    [
        (lambda v: WalkerParams(g=v), "g"),
        (lambda v: WalkerParams(h=v), "h"),
        (lambda v: Limits(L_max=v), "L_max"),
        (lambda v: Limits(V_max=v), "V_max"),
        (lambda v: Limits(T_0=v), "T_0"),
        (lambda v: Limits(dz_min=v), "dz_min"),
        (lambda v: Limits(dz_max=v), "dz_max"),
        (lambda v: Cycle(L_c=v), "L_c"),
        (lambda v: Cycle(T_c=v), "T_c"),
        (lambda v: PushSpec(ratio=v), "push ratio"),
        (lambda v: PushSpec(step=v), "push step"),
        (lambda v: PushSpec(t_start_s=v), "push t_start_s"),
        (lambda v: PushSpec(duration_s=v), "push duration_s"),
        (lambda v: InitialState(x0=v), "x0"),
        (lambda v: InitialState(xd0=v), "xd0"),
        (lambda v: InitialState(z_swing=v), "z_swing"),
        (lambda v: InitialState(z_stance=v), "z_stance"),
        (lambda v: InitialState(y0=v), "y0"),
        (lambda v: InitialState(theta0=v), "theta0"),
        (lambda v: describe_cycle(v, 0.4), "L"),
        (lambda v: describe_cycle(0.5, v), "T"),
        (lambda v: MomentumReferences(A_y=v), "A_y"),
        (lambda v: MomentumReferences(A_H_ratio=v), "A_H_ratio"),
        (lambda v: MomentumReferences(T_ref=v), "T_ref"),
        (lambda v: MomentumGains(kp_y=v), "kp_y"),
        (lambda v: SwmPlant(mass_kg=v), "mass_kg"),
        (lambda v: SwmPlant(dt=v), "dt"),
        (lambda v: CwmPlant(inertia_kgm2=v), "inertia_kgm2"),
    ],
)
def test_nonfinite_rejected(build, name, bad):
    """NaN / ±inf anywhere ⇒ ParameterError naming the parameter and saying it must be finite
    (the exact wording is free; the name must lead the message)."""
    with pytest.raises(ParameterError, match=rf"^{re.escape(name)}\b.*finite"):
        build(bad)


def test_non_number_rejected():
    with pytest.raises(ParameterError, match=r"^x\b.*'a'.*number"):
        check_finite("x", "a")
    with pytest.raises(ParameterError, match=r"^x\b.*number"):
        check_finite("x", None)


def test_check_range_message_format():
    """Closed/open bounds are printed as [ / ( with the unit."""
    with pytest.raises(ParameterError, match=r"^a = 2 m is outside the allowed range \[0, 1\] m$"):
        check_range("a", 2.0, 0.0, 1.0, unit="m")
    with pytest.raises(ParameterError, match=r"^a = 0 is outside the allowed range \(0, 1\)$"):
        check_range("a", 0.0, 0.0, 1.0, lo_open=True, hi_open=True)
    assert check_range("a", 1.0, 0.0, 1.0) == 1.0
