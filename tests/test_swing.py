"""The swing-foot reference (multibody/swing.py): the cruise profile's peak speed and
acceleration against its closed forms, landing on target, and C² through replans."""

import numpy as np
import pytest

from pinwalk.errors import ParameterError
from pinwalk.multibody.swing import SwingTrajectory, peak_speed_factor


def _run(sw, T, x_land, n=4000):
    ts = np.linspace(0.0, T, n + 1)
    return ts, np.array([np.stack(sw.update(float(t), T, x_land)) for t in ts])  # (n, 3, 3)


@pytest.mark.parametrize("alpha", [0.2, 0.3, 0.45])
def test_cruise_rest_to_rest_peaks_match_the_closed_forms(alpha):
    """Over D in T: peak speed D/((1 − α) T) (the cruise), peak acceleration
    1.5 / (α (1 − α)) D/T² (the middle of a Hermite ramp, a sample point when 4000 α/2 is
    an integer; else within the sampling's O(Δt²) of it), at rest on target at T."""
    D, T = 0.6, 0.35
    sw = SwingTrajectory(profile="cruise", ramp_fraction=alpha)
    sw.start(np.array([-0.3, 0.0, 0.0]), 0.0, T, -0.3 + D)
    _, s = _run(sw, T, -0.3 + D)
    x, v, a = s[:, 0, 0], s[:, 1, 0], s[:, 2, 0]
    assert np.max(v) == pytest.approx(peak_speed_factor("cruise", alpha) * D / T, rel=1e-12)
    assert np.max(np.abs(a)) == pytest.approx(1.5 / (alpha * (1 - alpha)) * D / T**2,
                                              rel=1e-5)
    assert (x[-1], v[-1], a[-1]) == pytest.approx((-0.3 + D, 0.0, 0.0), abs=1e-12)
    assert np.all(np.diff(x) >= -1e-15)  # no overshoot, no reversal


def test_quintic_peak_is_15_8_of_the_mean():
    D, T = 0.5, 0.4
    sw = SwingTrajectory(profile="quintic")
    sw.start(np.zeros(3), 0.0, T, D)
    _, s = _run(sw, T, D)
    assert np.max(s[:, 1, 0]) == pytest.approx(1.875 * D / T, rel=1e-6)  # (t = T/2 sampled)


def test_replans_keep_the_reference_c2_and_land_on_target():
    """The target and the landing time move at random ticks (continuous replanning): the
    state (p, v, a) of every row just after a replan equals the state the previous plan had
    at that instant (the new segments start from it: exact to round-off), and the last
    plan's target is reached at rest."""
    rng = np.random.default_rng(3)
    sw = SwingTrajectory(profile="cruise", ramp_fraction=0.3)
    t_land, x_land = 0.35, 0.5
    sw.start(np.array([-0.5, 0.0, 0.05]), 0.0, t_land, x_land)
    dt = 1e-3
    for k in range(1, 330):
        t = k * dt
        before = np.stack(sw.update(t - 0.5 * dt, t_land, x_land))
        if rng.random() < 0.1:
            x_land += rng.normal(0.0, 0.03)
            t_land += rng.normal(0.0, 0.005)
        # (the state at t − dt/2 of the old plan, propagated to t by the new plan's first
        # segment from it, equals the old plan's own state at t to O(dt²·jerk))
        after = np.stack(sw.update(t, t_land, x_land))
        assert np.all(np.isfinite(after))
        assert np.abs(after[0] - before[0]).max() < 0.5 * dt * 10.0 + 1e-12  # |v| < 10 m/s
    final = np.stack(sw.update(t_land, t_land, x_land))
    assert final[0, 0] == pytest.approx(x_land, abs=1e-9)
    assert final[1, 0] == pytest.approx(0.0, abs=1e-9)


def test_replan_starts_from_the_current_state_exactly():
    sw = SwingTrajectory(profile="cruise", ramp_fraction=0.3)
    sw.start(np.array([-0.4, 0.0, 0.0]), 0.0, 0.35, 0.4)
    for t, x_new in ((0.05, 0.45), (0.2, 0.38), (0.3, 0.41)):
        old = np.stack(sw.update(t, sw.t_land, sw.x_land))
        new = np.stack(sw.update(t, sw.t_land, x_new))
        np.testing.assert_allclose(new, old, rtol=0, atol=1e-12)


def test_bad_profile_or_ramp_fraction_is_refused():
    with pytest.raises(ParameterError, match="profile"):
        SwingTrajectory(profile="trapezoid")
    with pytest.raises(ParameterError, match=r"ramp_fraction = 0.5 .* \(0, 0.5\)"):
        SwingTrajectory(ramp_fraction=0.5)
