"""The Complete Walking Model as a plant: (2-34)–(2-38), (2-40), with the (3-33)/(3-34) forces.

The CWM keeps the vertical and rotational degrees of freedom the SWM drops. Its continuous
inputs are the CoP offset Δz and f₁ = ÿ/y, f₂ = Ḣ/(M y) (2-34). Following spec ch2 A6 and §9.1,
the flow is integrated in physical coordinates (x, ẋ, y, ẏ, H, H̃) and p, q are derived with the
constant nominal ω = √(g/h).

The inputs are produced by the momentum controller of thesis (3-34), written with the
rigid-body mass M and inertia I:

1. ``F_y = M (g + ÿ_des + k_v1 (ẏ_des − ẏ) + k_p1 (y_des − y))``
2. ``T_z = I (θ̈_des + k_v2 (θ̇_des − θ̇) + k_p2 (θ_des − θ))`` with ``H = I θ̇``, ``H̃ = ∫H``
3. ``F_x = (T_z + (x − z_des) F_y) / y`` — the inverse of the Principal Equation (2-3), so the
   CoP of the control force is exactly ``z_des``.

and the equations of motion (3-33) ``M ẍ = F_x + F_x^d``, ``M ÿ = F_y + F_y^d − M g``,
``Ḣ = T_z + T_z^d``. The thesis reserves f₁, f₂ for regulating (y, ẏ) and (H, H̃) (Ch. 3
intro), so the default gains are the PD gains below; with all gains zero the controller is pure
feed-forward and y(t), H(t) follow the candidate functions open loop, as in the Section 2-6
experiment (:func:`pinwalk.lipm.cwm.integrate`). With A_y = A_H = 0 and y₀ = h the plant reduces
to the SWM (property P23). The Ch. 3 torso walker (:mod:`pinwalk.plants.torso`) is this plant
with the Table 3-2 initial posture, the massless legs and their constraints and joint torques.

Integration: classical RK4 on a fixed tick (1 ms default), CoP reference and disturbance held
constant over the tick, the reference trajectories evaluated at the RK4 stage times. The tick
runs in the optional C extension :mod:`pinwalk.plants._cwm_kernel` (``_cwm_kernel.c`` beside
this module: the same operations in the same order, so the same bits;
``tests/test_cwm_kernel.py``) when it is built, else in Python (``kernel="python"`` forces
that path).
"""

from __future__ import annotations

import math

import numpy as np

from pinwalk.errors import ParameterError, check_choice, check_range
from pinwalk.lipm.cwm import MomentumReferences, physical_rates_floats, rk4_step_floats
from pinwalk.lipm.momentum import MomentumGains, momentum_forces
from pinwalk.params import WalkerParams
from pinwalk.plants.base import ZERO_WRENCH, InitialState, Measurement, Plant, Wrench

try:  # the optional compiled tick (setup.py); the Python path computes the same bits
    from pinwalk.plants import _cwm_kernel
except ImportError:  # pragma: no cover - built without a C compiler
    _cwm_kernel = None

__all__ = ["MomentumGains", "CwmPlant", "KERNELS"]

#: where a tick runs: "auto" (compiled if built), "compiled" (required), "python"
KERNELS = ("auto", "compiled", "python")
_CLOCK_CODE = {"printed": 0, "step": 1, "stretch": 2, "global": 3}


def _refs_with_clock(refs: MomentumReferences | None, clock: str | None,
                     default) -> MomentumReferences:
    """``refs``, or ``default(clock=...)`` built with ``clock``; both given must agree."""
    if refs is None:
        return default(clock=clock or "printed")
    if clock is not None and MomentumReferences(clock=clock).clock != refs.clock:
        raise ParameterError(f"clock = {clock!r} contradicts the given references' clock "
                             f"{refs.clock!r}; give one of them")
    return refs


class CwmPlant(Plant):
    """Complete Walking Model plant (see the module docstring).

    Args:
        walker: g and nominal h (ω for p, q). mass_kg, inertia_kgm2: M and I.
        refs: height/angular-momentum references (default Table 3-2).
        clock: the references' clock when ``refs`` is not given (:data:`~pinwalk.lipm.cwm.
            CLOCKS`: "printed" — Table 3-2 as written, default — or "step", period T_i;
            spec ch3 A9); with ``refs`` given it must be None or ``refs.clock``.
        gains: (3-34) PD gains (default :class:`MomentumGains`; ``open_loop()`` for none).
        unilateral: if True (default) a stance-leg force F_y ≤ 0 — the leg would have to pull
            on the ground — ends the run as a fall. If False the thesis's assumption that
            contact persists (§3-3-1) is kept: the force is applied, and every step in which it
            happened is flagged with the violation ``"contact"`` (``F_y_min_N`` per step).
        dt: tick [s].
        kernel: where the tick runs (:data:`KERNELS`; see the module docstring).
    """

    name = "cwm"

    def __init__(self, walker: WalkerParams | None = None, mass_kg: float = 50.0,
                 inertia_kgm2: float = 4.0, refs: MomentumReferences | None = None,
                 gains: MomentumGains | None = None, unilateral: bool = True,
                 dt: float = 1e-3, clock: str | None = None, kernel: str = "auto") -> None:
        super().__init__(dt)
        check_choice("kernel", kernel, KERNELS)
        if kernel == "compiled" and _cwm_kernel is None:
            raise ParameterError("kernel = 'compiled' but the extension "
                                 "pinwalk.plants._cwm_kernel is not built (reinstall with a C "
                                 "compiler); allowed: auto, python")
        self.kernel = kernel
        self._kpar_key = None
        self.unilateral = bool(unilateral)
        self._fy_min = math.inf
        self._T_i: float | None = None  # planned duration of the current step
        self._t = 0.0  # time since the start of the walk [s]
        self._t_step_start = 0.0  # time of the last touchdown [s]
        self.walker = walker or WalkerParams()
        self.M = check_range("mass_kg", mass_kg, 0.0, 1e5, lo_open=True, unit="kg")
        self.I = check_range("inertia_kgm2", inertia_kgm2, 0.0, 1e5, lo_open=True,
                             unit="kg m^2")
        self.refs = _refs_with_clock(refs, clock, MomentumReferences)
        self.gains = gains or MomentumGains()
        self.omega = self.walker.omega
        # x, ẋ, y, ẏ, H/M, H̃/M (lipm.cwm.physical_rates layout), six floats
        self.s: tuple = (0.0,) * 6
        self.theta0 = 0.0
        self._forces = (0.0, self.M * self.walker.g, 0.0)
        self._acc = (0.0, 0.0)

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(M={self.M:g} kg, I={self.I:g} kg m^2, "
                f"refs={self.refs}, gains={self.gains})")

    # -- state ---------------------------------------------------------------------------
    def reset(self, init: InitialState) -> None:
        h = self.walker.h
        y_des, yd_des, _ = self.refs.height(0.0, h)
        y0 = y_des if init.y0 is None else init.y0
        yd0 = yd_des if init.y0 is None else init.yd0
        self.theta0 = init.theta0
        self.s = (float(init.x0), float(init.xd0), float(y0), float(yd0),
                  self.I * init.thetad0 / self.M, 0.0)
        self._T_i = None
        self._t = self._t_step_start = 0.0
        self._fy_min = math.inf
        self.fall_reason = None
        self._forces = self.control_forces(self.s, init.z_stance, 0.0)
        self._acc = self._accelerations(self.s, self._forces, ZERO_WRENCH)

    @property
    def theta(self) -> float:
        """Torso pitch θ = θ₀ + H̃/I (H = I θ̇) [rad], thesis sense."""
        return self.theta0 + self.M * self.s[5] / self.I

    def measure(self) -> Measurement:
        x, xd, y, yd, Hm, _ = self.s
        H = self.M * Hm
        if not self.record_signals:  # the loop logs neither the CoP nor the extra signals
            return Measurement(x, xd, self._acc[0], y, yd, H, self.theta)
        fx, fy, tz = self._forces
        cop = x - (y * fx - tz) / fy if fy > 0 else math.nan
        return Measurement(x=x, xd=xd, xdd=self._acc[0], y=y, yd=yd, H=H, theta=self.theta,
                           cop=cop, extra={"F_x": fx, "F_y": fy, "T_z": tz,
                                           "mu_required": abs(fx / fy) if fy > 0 else math.inf})

    def touchdown(self, z_target: float) -> float:
        self._t_step_start = self._t
        return z_target

    def step_extra(self) -> dict:
        """Minimum stance-leg vertical force over the step just ended (then reset)."""
        out = {"F_y_min_N": self._fy_min}
        if self._fy_min <= 0.0:
            out["violations"] = ["contact"]
        self._fy_min = math.inf
        return out

    # -- physics -------------------------------------------------------------------------
    def control_forces(self, s: np.ndarray, z_des: float, t_i: float) -> tuple[float, float, float]:
        """Momentum controller (3-34): (F_x, F_y, T_z) of the stance leg for CoP z_des."""
        x, _, y, yd, Hm, Htm = s
        t_phase = t_i + self._t_step_start if self.refs.clock == "global" else t_i
        return momentum_forces(x, y, yd, self.M * Hm, self.M * Htm, z_des, t_phase, self._T_i,
                               self.refs, self.gains, self.M, self.I, self.walker.h,
                               self.walker.g, self.theta0)

    def _accelerations(self, s, forces, wrench: Wrench) -> tuple[float, float]:
        fx, fy, _ = forces
        return (fx + wrench.fx) / self.M, (fy + wrench.fy) / self.M - self.walker.g

    def _rates(self, t: float, s: tuple, z_des: float, wrench: Wrench) -> tuple:
        """(3-33) with the (3-34) forces, written as the CWM flow (2-34)/(2-40):
        f₁ = (F_y/M − g)/y, f₂ = T_z/(M y); the push enters as a CoM acceleration."""
        _, fy, tz = self.control_forces(s, z_des, t)
        y = s[2]
        return physical_rates_floats(s, z_des, (fy / self.M - self.walker.g) / y,
                                     tz / (self.M * y), self.walker.g,
                                     (wrench.fx / self.M, wrench.fy / self.M,
                                      wrench.tau / self.M))

    def _kernel_params(self) -> tuple | None:
        """The compiled tick's parameter tuple (see ``pinwalk/plants/_cwm_kernel.c``), or None
        when the tick must run in Python (no extension, ``kernel="python"``, or a subclass that
        overrides the dynamics)."""
        if (self.kernel == "python" or _cwm_kernel is None
                or type(self)._rates is not CwmPlant._rates
                or type(self).control_forces is not CwmPlant.control_forces):
            return None
        r, k, wk = self.refs, self.gains, self.walker
        t_off = self._t_step_start if r.clock == "global" else 0.0
        kk = self._kpar_key  # the objects themselves are kept, so `is` cannot see a reused id
        if (kk is None or kk[0] is not r or kk[1] is not k or kk[2] is not wk
                or kk[3] != (self.M, self.I, self.theta0, t_off)):
            self._kpar_key = (r, k, wk, (self.M, self.I, self.theta0, t_off))
            self._kpar = tuple(float(v) for v in (
                r.A_y, r.phi_y, r.A_H_ratio, r.phi_H, r.T_ref, r.V_c, _CLOCK_CODE[r.clock],
                k.kp_y, k.kv_y, k.kp_theta, k.kv_theta, self.M, self.I, self.walker.h,
                self.walker.g, self.theta0, t_off))
        return self._kpar

    def advance(self, z_cop_ref: float, z_i: float, t_i: float, h: float,
                wrench: Wrench = ZERO_WRENCH, plan=None) -> None:
        self._T_i = plan.T if plan is not None else None
        par = self._kernel_params()
        if par is not None:
            out = _cwm_kernel.tick(self.s, z_cop_ref, t_i,
                                   math.nan if self._T_i is None else self._T_i, h, wrench.fx,
                                   wrench.fy, wrench.tau, par)
            self.s, self._forces = out[:6], out[6:]
        else:
            self.s = rk4_step_floats(lambda t, s: self._rates(t, s, z_cop_ref, wrench), t_i,
                                     self.s, h)
            self._forces = self.control_forces(self.s, z_cop_ref, t_i + h)
        self._t += h
        self._acc = self._accelerations(self.s, self._forces, wrench)
        self._fy_min = min(self._fy_min, self._forces[1])
        if not math.isfinite(sum(self.s)):
            self.fall_reason = "numerical_failure: non-finite state"
        elif self._forces[1] <= 0.0 and self.unilateral:
            self.fall_reason = (f"contact lost: stance-leg vertical force F_y = "
                                f"{self._forces[1]:.3g} N <= 0")
        elif self.s[2] < 0.3 * self.walker.h:
            self.fall_reason = f"CoM height y = {self.s[2]:.3g} m below 0.3 h"
