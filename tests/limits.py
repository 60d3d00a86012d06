"""The joint-limit check every robot walking test makes on its log (DESIGN §1.2)."""

from pinwalk.multibody.model import limit_violations


def assert_within_joint_limits(signals, robot) -> dict:
    """No tick with a joint more than 1e-3 rad beyond its URDF position limits, nor more than
    1 % above its velocity limit — except within 20 ms of a touchdown, whose inelastic impact
    changes the velocities within one simulator step (``pinwalk.multibody.model.limit_violations``).
    Returns the counts."""
    lim = limit_violations(signals, robot)
    short = {k: v for k, v in lim.items() if not isinstance(v, dict)}
    assert lim["position_ticks"] == 0, (short, lim["max_position_excess_rad"])
    assert lim["velocity_ticks_outside_impacts"] == 0, (short, lim["max_velocity_ratio"])
    return lim
