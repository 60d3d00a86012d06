"""The joint-limit check every robot walking test makes on its log (DESIGN §1.2)."""

from pinwalk.multibody.model import limit_violations


def assert_within_joint_limits(signals, robot, speed_rows: bool = True) -> dict:
    """No tick with a joint more than 1e-3 rad beyond its URDF position limits, nor more than
    1 % above its velocity limit. With the project simulator's speed rows
    (``SimParams.velocity_limits``, the default: ``speed_rows``) that holds on every tick,
    touchdown impacts included; without them (MuJoCo, or the rows off) the 20 ms after a
    touchdown are exempt from the velocity check, since an inelastic impact changes the
    velocities within one simulator step (``pinwalk.multibody.model.limit_violations``).
    Returns the counts."""
    lim = limit_violations(signals, robot)
    short = {k: v for k, v in lim.items() if not isinstance(v, dict)}
    assert lim["position_ticks"] == 0, (short, lim["max_position_excess_rad"])
    key = "velocity_ticks" if speed_rows else "velocity_ticks_outside_impacts"
    assert lim[key] == 0, (short, lim["max_velocity_ratio"])
    return lim
