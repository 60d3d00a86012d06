"""The momentum controller of thesis (3-34): the hand-off from a step plan to momentum rates.

Given the CoP the stabilizer wants (z_des = z_i + Δz), the controller returns the resultant
ground force and moment (thesis axes: X forward, Y up, moments counter-clockwise):

1. ``F_y = M (g + ÿ_des + k_v1 (ẏ_des − ẏ) + k_p1 (y_des − y))``
2. ``T_z = I (θ̈_des + k_v2 (θ̇_des − θ̇) + k_p2 (θ_des − θ))``, with ``θ̇ = H/I`` and
   ``θ = θ₀ + H̃/I`` (``H̃ = ∫H dt``) — i.e. ``Ḣ_des + k_v2 (H_des − H) + k_p2 ∫(H_des − H)``
3. ``F_x = (T_z + (x − z_des) F_y) / y`` — the inverse of the Principal Equation (2-3): with
   these resultants the CoP is exactly ``z_des``.

The same function drives the CWM / torso walker (whose dynamics *are* (3-33) with these forces)
and the multibody robot (whose whole-body QP tracks the momentum rates
``L̇_x = F_x``, ``L̇_y = F_y − M g``, ``Ḣ = T_z``) — the thesis's "same formulation in the
stability layer, a new formulation in the momentum layer" (Ch. 5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pinwalk.errors import check_range
from pinwalk.lipm.cwm import MomentumReferences

__all__ = ["MomentumGains", "momentum_forces"]


@dataclass(frozen=True)
class MomentumGains:
    """PD gains of the momentum controller (3-34) [1/s², 1/s].

    The thesis gives none (spec ch3 A8). Default: critically damped at 20 rad/s
    (k_p = 400, k_v = 40) for both loops; the spec reports push tolerances insensitive to
    (100, 20)…(900, 60). All zero = open-loop feed-forward (the Section 2-6 CWM).
    """

    kp_y: float = 400.0
    kv_y: float = 40.0
    kp_theta: float = 400.0
    kv_theta: float = 40.0

    def __post_init__(self) -> None:
        for n in ("kp_y", "kv_y", "kp_theta", "kv_theta"):
            check_range(n, getattr(self, n), 0.0, 1e6)

    @classmethod
    def open_loop(cls) -> MomentumGains:
        return cls(0.0, 0.0, 0.0, 0.0)


def momentum_forces(x: float, y: float, yd: float, H: float, H_int: float, z_des: float,
                    t_phase: float, T_i: float | None, refs: MomentumReferences,
                    gains: MomentumGains, M: float, I: float, h: float, g: float,
                    theta0: float = 0.0, y_cap: tuple[float, float] | None = None
                    ) -> tuple[float, float, float]:
    """Resultant stance force and moment (F_x, F_y, T_z) of (3-34), thesis axes.

    Args:
        x, y, yd: CoM horizontal position, height, vertical velocity [m, m, m/s].
        H: angular momentum about the CoM (CCW +) [kg·m²/s]; H_int: its time integral H̃.
        z_des: desired CoP [m]. t_phase: the references' phase time [s] (t_i, or t, see
            :class:`~pinwalk.lipm.cwm.MomentumReferences`); T_i: planned step duration.
        refs, gains: references and PD gains. M, I: mass [kg], rotational inertia [kg·m²].
        h, g: nominal height [m], gravity [m/s²]. theta0: initial rotation [rad].
        y_cap: a ceiling (height [m], its rate [m/s]) on the height reference: where y_des
            exceeds it, the height loop tracks (y_cap, ẏ_cap, ÿ = 0) instead (the multibody
            robot's stance-leg reach, :class:`~pinwalk.plants.robot.RobotPlant`); None: none.
    """
    k = gains
    # Zero references (refs.vanishes) make every reference term ±0 at a finite phase time, and
    # +0.0 in their place gives the same forces bit for bit without a sine: in F_y each one is
    # added to a nonzero sum (g first; y_des = h + ±0 = h); in T_z, if H = H̃ = θ₀ = 0, every
    # term is ±0 and the sum +0 either way (θ̈_des ∝ cos and k_p2 θ_des ∝ −cos are never both
    # −0, for k_p2 not −0.0); otherwise the pitch references are evaluated.
    if not refs.vanishes(T_i):
        y_des, yd_des, ydd_des, th_des, thd_des, thdd_des = refs.evaluate(t_phase, M, I, h, T_i)
    else:
        y_des, yd_des, ydd_des = h, 0.0, 0.0
        if H == 0.0 and H_int == 0.0 and theta0 == 0.0 and math.copysign(1.0, k.kp_theta) > 0.0:
            th_des = thd_des = thdd_des = 0.0
        else:
            th_des, thd_des, thdd_des = refs.pitch(t_phase, M, I, h, T_i)
    if y_cap is not None and y_des > y_cap[0]:
        y_des, yd_des, ydd_des = y_cap[0], y_cap[1], 0.0
    fy = M * (g + ydd_des + k.kv_y * (yd_des - yd) + k.kp_y * (y_des - y))
    tz = I * (thdd_des + k.kv_theta * (thd_des - H / I)
              + k.kp_theta * (th_des - (theta0 + H_int / I)))
    fx = (tz + (x - z_des) * fy) / y
    return fx, fy, tz
