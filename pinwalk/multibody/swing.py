"""Swing-foot trajectory: polynomial segments re-planned when the step plan changes.

The swing foot must land at ``z_i + L_i`` (thesis step length, sole centre) at ``T_i``. Both
may change during a step (continuous replanning, or a multibody touchdown that comes early or
late), so the reference is a *state* (position, velocity, acceleration of the sole frame in
x, z, pitch) that is propagated along polynomial segments; whenever the target or the landing
time changes, new segments start from the current reference state. The reference is therefore
C² in time whatever the plan does.

Horizontal, two profiles (``profile``):

* ``"cruise"`` (default): accelerate, cruise, decelerate — the velocity is a Hermite cubic
  ramp over the first ``ramp_fraction`` α of the swing (from the current (v, a) to the cruise
  speed v_c with zero acceleration), constant v_c, then a Hermite cubic ramp to rest over the
  last α; each ramp is a quartic in position (:func:`quintic` with those end conditions returns
  it). Rest to rest over a distance D in T: ``D = v_c (1 − α) T``, so the peak speed is
  ``1/(1 − α)`` of the mean (1.43 at α = 0.3) and the peak acceleration ``1.5 / (α (1 − α))
  D/T²`` (7.1 D/T²).
* ``"quintic"``: one quintic to (x_land, 0, 0) (minimum jerk, peak speed 15/8 = 1.875 of the
  mean, peak acceleration 5.77 D/T²; the profile before the cruise one).

Why the cruise profile (measured): kinematically — a still pelvis, the torso upright
— the two ask the seven-link robot's leg for about the same peak joint speed (0.57 and 0.56 of
the limits on the cycle step, the ankle at landing the largest); in the walk the swing hip also
carries the torso's counter-rotation and reached its 8 rad/s limit at mid-swing, where the
quintic's speed peaks (a ground speed of 6.2 m/s in the optimal controller's push step; the
cruise profile's peak for the same step is 1.43/1.875 = 0.76 of it): the foot lagged its
reference by up to 0.23 m while the vertical quintic landed it on time, 10 cm short of its
target (the push step of ``compare --push``'s 0.9 push, which the controller then lost).

Vertical: a quintic up to the apex (clearance, 0, 0) at mid-swing, then a quintic down to
(0, v_touchdown, 0) at the landing time, v_touchdown < 0 so the foot meets the ground instead
of hovering. Pitch: a quintic to 0 (flat foot).
"""

from __future__ import annotations

import numpy as np

from pinwalk.errors import check_choice, check_range

__all__ = ["quintic", "SwingTrajectory", "SWING_PROFILES", "peak_speed_factor"]

#: horizontal swing profiles (module docstring)
SWING_PROFILES = ("cruise", "quintic")


def peak_speed_factor(profile: str, ramp_fraction: float) -> float:
    """Peak / mean horizontal speed of a rest-to-rest swing with this profile: 15/8 for the
    quintic, ``1/(1 − α)`` for the cruise profile (module docstring)."""
    return 1.875 if profile == "quintic" else 1.0 / (1.0 - ramp_fraction)


def quintic(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float,
            T: float) -> np.ndarray:
    """Coefficients c (6,) of p(t) = Σ c_k t^k meeting (p, v, a) at t = 0 and t = T."""
    return np.array(_quintic(p0, v0, a0, p1, v1, a1, T))


def _quintic(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float,
             T: float) -> list[float]:
    """:func:`quintic`'s coefficients as a list of floats (the re-plan of every tick evaluates
    them with float arithmetic, :func:`_eval`)."""
    T2, T3 = T * T, T * T * T
    c0, c1, c2 = p0, v0, 0.5 * a0
    dp = p1 - (c0 + c1 * T + c2 * T2)
    dv = v1 - (c1 + 2 * c2 * T)
    da = a1 - 2 * c2
    c3 = (10 * dp - 4 * dv * T + 0.5 * da * T2) / T3
    c4 = (-15 * dp + 7 * dv * T - da * T2) / (T3 * T)
    c5 = (6 * dp - 3 * dv * T + 0.5 * da * T2) / (T3 * T2)
    return [c0, c1, c2, c3, c4, c5]


def _eval(c: list[float], t: float) -> tuple[float, float, float]:
    """(p, v, a) of the quintic with coefficients ``c`` (a list: float arithmetic) at ``t``."""
    c0, c1, c2, c3, c4, c5 = c
    return (c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * c5)))),
            c1 + t * (2 * c2 + t * (3 * c3 + t * (4 * c4 + t * 5 * c5))),
            2 * c2 + t * (6 * c3 + t * (12 * c4 + t * 20 * c5)))


class SwingTrajectory:
    """Re-plannable swing reference of a sole frame in (x, z, pitch).

    Args:
        clearance_m: apex height of the sole above the ground [m].
        v_touchdown: vertical sole velocity aimed for at landing [m/s] (< 0).
        min_segment_s: below this remaining time the reference just coasts (no new quintic).
        profile: horizontal profile, ``"cruise"`` or ``"quintic"`` (:data:`SWING_PROFILES`).
        ramp_fraction: α of the cruise profile, the fraction of the swing spent in each of
            its speed ramps, in (0, 0.5).
    """

    def __init__(self, clearance_m: float = 0.06, v_touchdown: float = -0.25,
                 min_segment_s: float = 0.01, profile: str = "cruise",
                 ramp_fraction: float = 0.3) -> None:
        self.clearance_m = check_range("clearance_m", clearance_m, 0.0, 0.5, lo_open=True,
                                       unit="m")
        self.v_touchdown = check_range("v_touchdown", v_touchdown, -5.0, 0.0, unit="m/s")
        self.min_segment_s = min_segment_s
        self.profile = check_choice("profile", profile, SWING_PROFILES)
        self.ramp_fraction = check_range("ramp_fraction", ramp_fraction, 0.0, 0.5,
                                         lo_open=True, hi_open=True)
        self.peak_factor = peak_speed_factor(self.profile, self.ramp_fraction)
        # the reference state: (position, velocity, acceleration) of x, z and pitch
        self._x = self._z = self._pitch = (0.0, 0.0, 0.0)

    def start(self, pose: np.ndarray, t_now: float, t_land: float, x_land: float) -> None:
        """Lift-off at ``t_now`` from ``pose`` (x, z, pitch) at rest; land at ``t_land``."""
        x, z, pitch = pose.tolist()
        self._x, self._z, self._pitch = (x, 0.0, 0.0), (z, 0.0, 0.0), (pitch, 0.0, 0.0)
        self.t_lift = t_now
        self._plan(t_now, t_land, x_land)

    def _plan(self, t_now: float, t_land: float, x_land: float) -> None:
        self.t_land = t_land
        self.x_land = x_land
        T = max(t_land - t_now, self.min_segment_s)
        self._t0 = t_now
        self._sx = self._x_segments(t_now, T, x_land)
        self._cp = _quintic(*self._pitch, 0.0, 0.0, 0.0, T)
        t_apex = self.t_lift + 0.5 * (t_land - self.t_lift)
        if t_now < t_apex - self.min_segment_s:
            self._cz_up = _quintic(*self._z, self.clearance_m, 0.0, 0.0, t_apex - t_now)
            self._t_apex = t_apex
        else:
            self._cz_up = None
            self._t_apex = t_now
        zs = _eval(self._cz_up, t_apex - t_now) if self._cz_up is not None else self._z
        self._cz_down = _quintic(*zs, 0.0, self.v_touchdown, 0.0,
                                 max(t_land - self._t_apex, self.min_segment_s))

    def _x_segments(self, t_now: float, T: float, x_land: float) -> list:
        """The horizontal reference from the current state to (x_land, 0, 0) in ``T``: a list
        of (start time relative to ``t_now``, coefficients) (module docstring)."""
        x0, v0, a0 = self._x
        t_sw = self.t_land - self.t_lift
        t_dec = T - self.ramp_fraction * t_sw  # the deceleration ramp's start, from now
        if self.profile == "quintic" or t_dec < 2.0 * self.min_segment_s:
            return [(0.0, _quintic(x0, v0, a0, x_land, 0.0, 0.0, T))]
        # the acceleration ramp ends at α of the swing (a replan past it: a ramp of at least
        # α/2 of the swing, within the time left before the deceleration)
        t_acc = self.t_lift + self.ramp_fraction * t_sw - t_now
        ta = min(max(t_acc, 0.5 * self.ramp_fraction * t_sw), t_dec)
        tb, tc = t_dec - ta, T - t_dec  # cruise, deceleration
        # displacement: ta (v0 + vc)/2 + a0 ta²/12 + vc tb + vc tc/2 = x_land − x0
        vc = (x_land - x0 - 0.5 * ta * v0 - a0 * ta * ta / 12.0) / (0.5 * ta + tb + 0.5 * tc)
        xa = x0 + 0.5 * ta * (v0 + vc) + a0 * ta * ta / 12.0
        xb = xa + vc * tb
        return [(0.0, _quintic(x0, v0, a0, xa, vc, 0.0, ta)),
                (ta, [xa, vc, 0.0, 0.0, 0.0, 0.0]),
                (t_dec, _quintic(xb, vc, 0.0, x_land, 0.0, 0.0, tc))]

    def _eval_x(self, tl: float) -> tuple[float, float, float]:
        """The horizontal reference (p, v, a) at ``tl`` after the last plan."""
        seg = self._sx
        k = len(seg) - 1
        while k and tl < seg[k][0]:
            k -= 1
        return _eval(seg[k][1], tl - seg[k][0])

    def update(self, t: float, t_land: float, x_land: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance the reference to time ``t`` (re-planning if the target moved) and return
        its position, velocity and acceleration, each (3,) (x, z, pitch) [m, rad, rates]."""
        if (abs(t_land - self.t_land) > 1e-9 or abs(x_land - self.x_land) > 1e-9) and \
                t_land - t > self.min_segment_s:
            self._advance(t)
            self._plan(t, t_land, x_land)
        (x, xd, xdd), (z, zd, zdd), (pitch, pitchd, pitchdd) = self._advance(t)
        return (np.array((x, z, pitch)), np.array((xd, zd, pitchd)),
                np.array((xdd, zdd, pitchdd)))

    def _advance(self, t: float) -> tuple[tuple[float, float, float], ...]:
        """Move the reference state to time ``t``; returns it, (x, z, pitch) each (p, v, a)."""
        tl = t - self._t0
        t_land = self.t_land
        if t <= t_land:
            self._x = self._eval_x(tl)
            self._pitch = _eval(self._cp, tl)
        else:  # late: hold x and pitch
            self._x = (self._eval_x(t_land - self._t0)[0], 0.0, 0.0)
            self._pitch = (0.0, 0.0, 0.0)
        if self._cz_up is not None and t < self._t_apex:
            self._z = _eval(self._cz_up, tl)
        elif t <= t_land:
            self._z = _eval(self._cz_down, t - self._t_apex)
        else:  # past the planned landing: keep descending slowly until contact
            z_end = _eval(self._cz_down, t_land - self._t_apex)[0]
            self._z = (z_end + self.v_touchdown * (t - t_land), self.v_touchdown, 0.0)
        return self._x, self._z, self._pitch
