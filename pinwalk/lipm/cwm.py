"""Complete Walking Model flow, thesis Section 2-6: (2-34)–(2-38), (2-40), Table 2-4.

The CWM drops Assumptions 1–3 of the SWM: the height y(t) and the angular momentum H(t) vary.
With ω(t) = √(g/y), f₁ = ÿ/y and f₂ = Ḣ/(M y) (2-34):

    s̈ − (ω² + f₁) s = f₂ − (ω² + f₁) Δz                                     (2-34)

and with the *constant* transform T of (2-10) the (p, q) form is (2-37)/(2-38). The thesis
prints the forcing of (2-36) with "+ (ω² + f₁)Δz"; the correct sign is "−" (spec ch2 A5).
Because T depends on ω, (2-37) is exact only for a constant ω (spec ch2 A6); pinwalk therefore
integrates the CWM in physical coordinates (:func:`physical_rates`) and derives p, q with the
constant nominal ω₀ = √(g/h). :func:`pq_rates` is (2-38) for a constant ω, tested against the
physical form.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pinwalk.errors import ParameterError, check_choice, check_range

#: the reference clocks (spec ch3 A9); "printed" and "step" are the two the benchmark reports
CLOCKS = ("printed", "step", "stretch", "global")
#: no earlier names are kept under another meaning ("step" used to name the printed clock)
CLOCK_ALIASES: dict[str, str] = {}

__all__ = ["CLOCKS", "CLOCK_ALIASES", "MomentumReferences", "table_2_4_case", "physical_rates",
           "physical_rates_floats", "pq_rates", "rk4_step", "rk4_step_floats", "integrate"]


@dataclass(frozen=True)
class MomentumReferences:
    """Periodic height and angular-momentum trajectories, thesis Table 2-4 / Table 3-2.

    ``y_des = h + A_y sin(2π t_i/T_ref + φ_y)``, ``H_des = A_H sin(2π t_i/T_ref + φ_H)`` with
    ``A_H = A_H_ratio · M · V_c · h``. ``θ_des`` is the zero-mean integral of ``H_des/I``
    (spec ch3 §6.2).

    ``clock`` chooses the time the phase runs on (spec ch3 A9):

    * ``"printed"`` (default) — Table 3-2 as written: the local step time t_i with period
      ``T_ref = T_c``, so the references jump at a touchdown when T_i ≠ T_c (S3, S4);
    * ``"step"`` — the period follows the planned duration T_i of the current step (pass
      ``T_i``): the references are stretched to the step, one period per step whatever T_i,
      amplitudes scaled so the rates keep their T_c peaks (A_y·(T_i/T_c)², A_H·(T_i/T_c));
      standing (T_i = ∞) keeps T_ref. Accepted under its earlier name ``"stretch"``;
    * ``"global"`` — the walk's time t since the start (the caller passes t as ``t_i``): smooth
      for any step durations, in phase with the steps on the cycle.

    Attributes:
        A_y: height oscillation amplitude [m] (Table 3-2: 0.025).
        phi_y: its phase [rad] (−π/2: lowest at touchdown, as in humans).
        A_H_ratio: angular-momentum amplitude as a fraction of M V_c h (Table 3-2: 0.05;
            Table 2-4 prints 0.2 and its text 0.1 — spec ch2 A7).
        phi_H: its phase [rad].
        T_ref: period [s] (= T_c). V_c: mean speed of the cycle [m/s] (= L_c/T_c).
    """

    A_y: float = 0.025
    phi_y: float = -math.pi / 2
    A_H_ratio: float = 0.05
    phi_H: float = 0.0
    T_ref: float = 0.4
    V_c: float = 1.25
    clock: str = "printed"

    def __post_init__(self) -> None:
        if self.clock in CLOCK_ALIASES:
            object.__setattr__(self, "clock", CLOCK_ALIASES[self.clock])
        check_choice("clock", self.clock, CLOCKS)
        check_range("A_y", self.A_y, 0.0, 0.5, unit="m")
        check_range("A_H_ratio", self.A_H_ratio, 0.0, 10.0)
        check_range("T_ref", self.T_ref, 0.0, 100.0, lo_open=True, unit="s")
        check_range("phi_y", self.phi_y, -10.0, 10.0, unit="rad")
        check_range("phi_H", self.phi_H, -10.0, 10.0, unit="rad")

    @classmethod
    def zero(cls, T_ref: float = 0.4, V_c: float = 1.25,
             clock: str = "printed") -> MomentumReferences:
        """Constant height h and zero angular momentum: the SWM assumptions (2-4)–(2-6)."""
        return cls(A_y=0.0, A_H_ratio=0.0, T_ref=T_ref, V_c=V_c, clock=clock)

    def vanishes(self, T_i: float | None = None) -> bool:
        """True when every reference term is ±0 at any finite phase time: both amplitudes are
        zero (the period ratio is always finite, see :meth:`_period`)."""
        return self.A_y == 0.0 and self.A_H_ratio == 0.0

    def _period(self, T_i: float | None) -> tuple[float, float]:
        """(period, T_i/T_ref) used at this instant. The "step" clock needs a step of finite
        duration; standing (T_i = ∞, the stop phase) keeps the reference period T_ref."""
        if self.clock in ("step", "stretch") and T_i is not None and 0.0 < T_i < math.inf:
            return T_i, (T_i / self.T_ref if self.clock == "stretch" else 1.0)
        return self.T_ref, 1.0

    def height(self, t_i: float, h: float,
               T_i: float | None = None) -> tuple[float, float, float]:
        """(y_des, ẏ_des, ÿ_des) [m, m/s, m/s²] at phase time t_i (T_i: see ``clock``)."""
        return self.evaluate(t_i, 1.0, 1.0, h, T_i)[:3]

    def angular_momentum(self, t_i: float, M: float, h: float,
                         T_i: float | None = None) -> tuple[float, float]:
        """(H_des, Ḣ_des) [kg·m²/s, N·m] at local time t_i."""
        period, r = self._period(T_i)
        w = 2.0 * math.pi / period
        amp = self.A_H_ratio * M * self.V_c * h * r
        a = w * t_i + self.phi_H
        return amp * math.sin(a), amp * w * math.cos(a)

    def pitch(self, t_i: float, M: float, I: float, h: float,
              T_i: float | None = None) -> tuple[float, float, float]:
        """(θ_des, θ̇_des, θ̈_des) of a rigid torso with I θ̇_des = H_des, zero-mean θ_des."""
        return self.evaluate(t_i, M, I, h, T_i)[3:]

    def evaluate(self, t_i: float, M: float, I: float, h: float, T_i: float | None = None
                 ) -> tuple[float, float, float, float, float, float]:
        """(y_des, ẏ_des, ÿ_des, θ_des, θ̇_des, θ̈_des) at phase time t_i: :meth:`height` and
        :meth:`pitch` together, one sine and cosine per channel (the walking loop's hot path;
        the same expressions, so the same bits, as :meth:`angular_momentum`)."""
        period, r = self._period(T_i)
        w = 2.0 * math.pi / period
        A = self.A_y * r * r
        a = w * t_i + self.phi_y
        sa = math.sin(a)
        amp = self.A_H_ratio * M * self.V_c * h * r
        b = w * t_i + self.phi_H
        sb, cb = math.sin(b), math.cos(b)
        H, Hd = amp * sb, amp * w * cb
        return (h + A * sa, A * w * math.cos(a), -A * w * w * sa,
                -(amp / I) / w * cb, H / I, Hd / I)


def table_2_4_case(case: int, T_c: float = 0.4, V_c: float = 1.25) -> MomentumReferences:
    """Candidate functions of thesis Table 2-4, cases 1–4 (A_H = 0.2 M V_c h as printed).

    1: y oscillates, φ_y = −π/2 (human-like); 2: φ_y = +π/2 (opposite);
    3: H oscillates, φ_H = 0 (human-like); 4: φ_H = π (opposite).
    """
    cases = {
        1: MomentumReferences(A_y=0.025, phi_y=-math.pi / 2, A_H_ratio=0.0, T_ref=T_c, V_c=V_c),
        2: MomentumReferences(A_y=0.025, phi_y=+math.pi / 2, A_H_ratio=0.0, T_ref=T_c, V_c=V_c),
        3: MomentumReferences(A_y=0.0, A_H_ratio=0.2, phi_H=0.0, T_ref=T_c, V_c=V_c),
        4: MomentumReferences(A_y=0.0, A_H_ratio=0.2, phi_H=math.pi, T_ref=T_c, V_c=V_c),
    }
    if case not in cases:
        raise ParameterError(f"Table 2-4 case = {case!r} is not a case; allowed: 1, 2, 3, 4")
    return cases[case]


def physical_rates(s: np.ndarray, z: float, f1: float, f2: float, g: float,
                   a_dist: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """CWM flow in physical coordinates, (2-34) with (2-40).

    State ``s = (x, ẋ, y, ẏ, H/M, H̃/M)`` (angular quantities per unit mass, so M drops out):
    ``ẍ = (g/y + f₁)(x − z) + f₂``, ``ÿ = y f₁``, ``d(H/M)/dt = y f₂``, ``d(H̃/M)/dt = H/M``,
    where z = z_i + Δz is the CoP of the ground reaction. ``a_dist`` adds accelerations of an
    external (non-ground) disturbance at the CoM: (F_x/M, F_y/M, T/M).
    """
    return np.array(physical_rates_floats(tuple(s), z, f1, f2, g, a_dist))


def physical_rates_floats(s: tuple, z: float, f1: float, f2: float, g: float,
                          a_dist: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> tuple:
    """:func:`physical_rates` on a tuple of six floats, returning a tuple (the plants' tick)."""
    x, xd, y, yd, Hm, _ = s
    return (xd, (g / y + f1) * (x - z) + f2 + a_dist[0], yd, y * f1 + a_dist[1],
            y * f2 + a_dist[2], Hm)


def pq_rates(p: float, q: float, omega: float, f1: float, f2: float,
             dz: float = 0.0) -> tuple[float, float]:
    """(ṗ, q̇) of the CWM in (p, q) form for a constant ω, thesis (2-37)/(2-38).

    ``ṗ = −(ω + f₁/2ω) p − (f₁/2ω) q − f₂/ω + (ω + f₁/ω) Δz``,
    ``q̇ = (ω + f₁/2ω) q + (f₁/2ω) p + f₂/ω − (ω + f₁/ω) Δz``.
    With f₁ = f₂ = 0 this is the SWM (2-39).
    """
    a = omega + f1 / (2.0 * omega)
    b = f1 / (2.0 * omega)
    c = f2 / omega - (omega + f1 / omega) * dz
    return -a * p - b * q - c, a * q + b * p + c


def rk4_step(f: Callable[[float, np.ndarray], np.ndarray], t: float, s: np.ndarray,
             h: float) -> np.ndarray:
    """One classical Runge–Kutta-4 step of ``ṡ = f(t, s)`` (global error O(h⁴))."""
    k1 = f(t, s)
    k2 = f(t + 0.5 * h, s + 0.5 * h * k1)
    k3 = f(t + 0.5 * h, s + 0.5 * h * k2)
    k4 = f(t + h, s + h * k3)
    return s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_step_floats(f: Callable[[float, tuple], tuple], t: float, s: tuple,
                    h: float) -> tuple:
    """:func:`rk4_step` on a tuple of floats: the same operations in the same order (so the
    same bits) without the cost of small NumPy arrays, for the plants' 1 kHz tick."""
    hh = 0.5 * h
    k1 = f(t, s)
    k2 = f(t + hh, tuple([a + hh * b for a, b in zip(s, k1, strict=True)]))
    k3 = f(t + hh, tuple([a + hh * b for a, b in zip(s, k2, strict=True)]))
    k4 = f(t + h, tuple([a + h * b for a, b in zip(s, k3, strict=True)]))
    h6 = h / 6.0
    return tuple([a + h6 * (b + 2.0 * c + 2.0 * d + e)
                  for a, b, c, d, e in zip(s, k1, k2, k3, k4, strict=True)])


def integrate(refs: MomentumReferences, x0: float, xd0: float, z: float, T: float,
              g: float = 9.8, h: float = 1.0, dt: float = 1e-3,
              dz: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Integrate one CWM step open loop, the Section 2-6 experiment (Figs. 2-18, 2-19).

    y(t) and H(t) follow the candidate functions exactly: ``f₁ = ÿ_des/y``,
    ``f₂ = Ḣ_des/(M y)`` with the state started on the references. Fixed RK4 ticks; the last
    one is shortened so the step ends exactly at T.

    Returns:
        (t, S): times (n+1,) and states (n+1, 6) with columns (x, ẋ, y, ẏ, H/M, H̃/M).
    """
    check_range("T", T, 0.0, 100.0, lo_open=True, unit="s")
    check_range("dt", dt, 0.0, 1.0, lo_open=True, unit="s")
    y0, yd0, _ = refs.height(0.0, h)
    H0, _ = refs.angular_momentum(0.0, 1.0, h)

    def f(t: float, s: np.ndarray) -> np.ndarray:
        _, _, ydd = refs.height(t, h)
        _, Hdot = refs.angular_momentum(t, 1.0, h)
        y = s[2]
        return physical_rates(s, z + dz, ydd / y, Hdot / y, g)

    n = max(1, math.ceil(T / dt - 1e-9))
    ts = np.linspace(0.0, T, n + 1)
    S = np.empty((n + 1, 6))
    S[0] = (x0, xd0, y0, yd0, H0, 0.0)
    for k in range(n):
        S[k + 1] = rk4_step(f, ts[k], S[k], ts[k + 1] - ts[k])
    return ts, S
