"""The Chapter 3 physical walker: a rigid torso on two massless legs, thesis §3-3.

One rigid body (mass M = 50 kg, inertia I = 4 kg·m², Table 3-2) with the hip at its CoM carries
all the mass; the legs are massless two-link chains (shank l₁, thigh l₂). The stance leg
applies the momentum-controller forces (3-34) — this is the :class:`~pinwalk.plants.cwm.CwmPlant`
dynamics with the Table 3-2 references and gains — and this class adds what makes it a *legged*
walker:

* the stance-leg joint torques by the Jacobian transpose, (3-35)/(3-36):
  ``τ₁ = Δz F_y`` (ankle), ``τ₂ = −l₂ sin(φ₁+φ₂) F_x + l₂ cos(φ₁+φ₂) F_y + T_z`` (knee),
  ``τ₃ = T_z`` (hip), with the stance-leg angles φ from two-link inverse kinematics (knee
  ahead of the ankle–hip line, the thesis does not say which; joint angles are φ, not q,
  spec ch3 A18);
* the leg-reach limit: L_max = 2√((l₁ + l₂)² − h²) (3-37) ⇒ l₁ + l₂ = √(h² + (L_max/2)²);
  the stance leg is checked every tick (|hip − ankle| ≤ l₁ + l₂) and the per-step constraints
  D₁, D₂, V̄_swing (3-38)–(3-40) are measured by the walking loop;
* μ_required = |F_x/F_y| (plotted, not enforced, as in the thesis).

The thesis enforces none of the kinematic constraints (they are monitored, spec ch3 §6.4); so
an over-stretched stance leg is recorded (``extra["leg_overstretch_m"]``) but is not a fall.
"""

from __future__ import annotations

import math
from functools import partial

from pinwalk.errors import check_range
from pinwalk.lipm.cwm import MomentumReferences
from pinwalk.lipm.momentum import MomentumGains
from pinwalk.params import Cycle, Limits, WalkerParams
from pinwalk.plants.base import ZERO_WRENCH, InitialState, Measurement, Wrench
from pinwalk.plants.cwm import CwmPlant, _refs_with_clock

__all__ = ["TorsoWalker", "stance_leg_ik", "joint_torques"]


def stance_leg_ik(dx: float, dy: float, l1: float, l2: float) -> tuple[float, float, bool]:
    """Two-link IK of the stance leg (3-35): ankle at the origin, hip at (dx, dy).

    Returns (φ₁, φ₂, reachable): φ₁ the absolute shank angle from the horizontal, φ₂ the knee
    angle relative to the shank (φ₂ ≥ 0: knee ahead of the ankle–hip line); out of reach, the
    straightened leg.
    """
    r = math.hypot(dx, dy)
    reachable = r <= l1 + l2
    c2 = (r * r - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    c2 = max(-1.0, min(1.0, c2))
    phi2 = math.acos(c2)  # knee ahead of the ankle–hip line, as a human stance knee
    phi1 = math.atan2(dy, dx) - math.atan2(l2 * math.sin(phi2), l1 + l2 * math.cos(phi2))
    return phi1, phi2, reachable


def joint_torques(phi1: float, phi2: float, l1: float, l2: float, fx: float, fy: float,
                  tz: float) -> tuple[float, float, float]:
    """τ = Jᵀ [F_x; F_y; T_z], thesis (3-35)/(3-36): (ankle, knee, hip) torques [N·m]."""
    s1, c1 = math.sin(phi1), math.cos(phi1)
    s12, c12 = math.sin(phi1 + phi2), math.cos(phi1 + phi2)
    t1 = (-l1 * s1 - l2 * s12) * fx + (l1 * c1 + l2 * c12) * fy + tz
    t2 = -l2 * s12 * fx + l2 * c12 * fy + tz
    return t1, t2, tz


class TorsoWalker(CwmPlant):
    """Rigid torso on massless legs (thesis Fig. 3-14, Table 3-2).

    Args:
        walker: g, h. limits: gives L_max for the leg length (3-37).
        cycle: the desired cycle (period and speed of the Table 3-2 references).
        mass_kg, inertia_kgm2: M = 50 kg, I = 4 kg·m².
        shank_m: l₁; the thigh is l₂ = l_leg − l₁ (equal halves by default).
        refs, gains: override the Table 3-2 references / the (3-34) gains.
        clock: the Table 3-2 references' clock when ``refs`` is not given: "printed" (as
            written, period T_c on the local step time; default) or "step" (period T_i, the
            references stretched to the planned step), spec ch3 A9.
        kernel: where the tick runs (:data:`pinwalk.plants.cwm.KERNELS`).
        unilateral: default False — the thesis's model assumes the stance foot never leaves
            the ground (§3-3-1), so a pulling leg is flagged (violation ``"contact"``), not a
            fall. The Table 3-2 references jump at touchdown when T_i ≠ T_c (spec ch3 A9),
            which with S3/S4 briefly asks for F_y < 0. True makes that a fall.
    """

    name = "torso"

    def __init__(self, walker: WalkerParams | None = None, limits: Limits | None = None,
                 cycle: Cycle | None = None, mass_kg: float = 50.0, inertia_kgm2: float = 4.0,
                 shank_m: float | None = None, refs: MomentumReferences | None = None,
                 gains: MomentumGains | None = None, unilateral: bool = False,
                 dt: float = 1e-3, clock: str | None = None, kernel: str = "auto") -> None:
        walker = walker or WalkerParams()
        limits = limits or Limits()
        cycle = cycle or Cycle()
        refs = _refs_with_clock(refs, clock, partial(MomentumReferences, T_ref=cycle.T_c,
                                                     V_c=cycle.V_c))
        super().__init__(walker, mass_kg, inertia_kgm2, refs, gains or MomentumGains(),
                         unilateral, dt, kernel=kernel)
        self.leg_m = math.sqrt(walker.h**2 + (limits.L_max / 2) ** 2)
        self.l1 = check_range("shank_m", shank_m if shank_m is not None else self.leg_m / 2,
                              0.0, self.leg_m, lo_open=True, hi_open=True, unit="m")
        self.l2 = self.leg_m - self.l1

    def measure(self) -> Measurement:
        m = super().measure()
        if not self.record_signals:  # the joint torques and leg stretch are logged only
            return m
        fx, fy, tz = self._forces
        z_i = self._z_stance
        phi1, phi2, ok = stance_leg_ik(m.x - z_i, m.y, self.l1, self.l2)
        t1, t2, t3 = joint_torques(phi1, phi2, self.l1, self.l2, fx, fy, tz)
        m.extra.update({"tau_ankle": t1, "tau_knee": t2, "tau_hip": t3,
                        "leg_overstretch_m": max(0.0, math.hypot(m.x - z_i, m.y) - self.leg_m)})
        return m

    _z_stance = 0.0  # stance-foot centre, for the leg kinematics

    def reset(self, init: InitialState) -> None:
        self._z_stance = init.z_stance
        super().reset(init)

    def advance(self, z_cop_ref: float, z_i: float, t_i: float, h: float,
                wrench: Wrench = ZERO_WRENCH, plan=None) -> None:
        self._z_stance = z_i
        super().advance(z_cop_ref, z_i, t_i, h, wrench, plan)

    def touchdown(self, z_target: float) -> float:
        self._z_stance = z_target
        return super().touchdown(z_target)
