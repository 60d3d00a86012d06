"""Steps a plant's legs can take: the thesis's motion constraints with a plant's own numbers,
and the projection of a stabilizer's plan (L_i, T_i) onto them.

The constraints of a step, predicted on the SWM from its initial components (p_0, q_0) and the
previous step length L_{i−1} (thesis (3-37)–(3-41), ω = √(g/h), E = e^{ωT}):

* the stance leg's reach at touchdown, ``|D_1(T)| ≤ D_1,max(ẋ_T)`` with
  ``D_1 = (p_0/E + q_0 E)/2`` (3-38) and the touchdown speed ``ẋ_T = ω(q_0 E − p_0/E)/2``
  (a leg that must still extend fast reaches less far: :class:`StepLimits` ``stance_reach``);
* the landing leg's reach, ``|D_2| = |L − D_1(T)| ≤ D_max`` (3-39);
* the swing speed, ``|V̄_swing| = |L_{i−1} + L − Δx(T)| / (T − T_0) ≤ V̄_swing,max`` (3-40),
  ``Δx = x_T − x_0 = (p_0(1/E − 1) + q_0(E − 1))/2``;
* the thesis's own limits of the stabilizer: ``|L| ≤ L_max`` (2-26), ``T ≥ T_min(L) =
  |L|/V_max + T_0`` (2-27).

At a fixed T every constraint but the first is an interval of L, so the feasible set is
``{(L, T): T > T_0, |D_1(T)| ≤ D_1,max(ẋ_T), L ∈ [L_lo(T), L_hi(T)]}``
(:meth:`StepFeasibility.interval`). Two projections onto it ([not in thesis]: the thesis's
stabilizers assume a point mass whose legs do anything within L_max and V_max):

* :meth:`StepFeasibility.clip` — for laws that set one channel (S1, S2, S3 and the baselines):
  T clipped into the stance leg's reach, L clipped to the reach at that T (D_2, L_max), then T
  raised until the swing leg makes the distance (T ≥ distance / V̄_swing,max), the step
  shortened only if the stance leg's reach caps T first;
* :meth:`StepFeasibility.closest_outcome` — for a law of both channels (S4): its own equation
  re-solved with the bounds active, the feasible (L, T) whose predicted q_{i+1,0} = q_0 E − L
  (2-19) is nearest its target, and among those the nearest to the asked plan.

A feasible plan is returned unchanged, so a plant without limits (the point masses) walks
exactly as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pinwalk.errors import ParameterError, check_range
from pinwalk.params import Limits

__all__ = ["StepLimits", "StepFeasibility", "CONSTRAINTS"]

#: the constraints a plan is checked against, in the order they are reported
CONSTRAINTS = ("L_max", "T_min", "D1", "D2", "V_swing")
#: relative round-off allowed on a constraint (as :func:`pinwalk.gait.unexecutable`)
REL_TOL = 1e-9
#: the T grid of the projections [s] (then refined to :data:`T_TOL_S` by bisection / golden
#: section), and the relative weight of the outcome error against the distance to the plan
T_GRID_S = 1e-3
T_TOL_S = 1e-10
OUTCOME_WEIGHT = 1e6


@dataclass(frozen=True)
class StepLimits:
    """The thesis's motion constraints (3-37)–(3-40) evaluated with a plant's own numbers
    instead of the point mass's L_max and V_max.

    Attributes:
        D_max_m: largest |D2| [m] (and |D1| unless ``stance_reach`` says less) — the horizontal
            reach of a straight leg from the hip at its walking height, √(ℓ² − z_hip²)
            (3-37, the robot's leg length ℓ).
        V_swing_max_mps: largest |V̄_swing| [m/s] the swing leg's joint speed limits allow for
            the plant's own swing reference of its cycle step with the pelvis still.
        limiting_joint: the joint that sets ``V_swing_max_mps``.
        stance_reach: ((|ẋ| [m/s], D1_max [m]), ...) at increasing speeds: how far behind the
            CoM the stance foot can be at touchdown when the CoM moves at ẋ (the stance leg
            still extends there; its joints must stay viable); linear in between, the last
            value beyond the last speed; empty: ``D_max_m`` at every speed.
        stance_limiting_joint: the joint that sets ``stance_reach`` (at the cycle's speed).
    """

    D_max_m: float
    V_swing_max_mps: float
    limiting_joint: str = ""
    stance_reach: tuple = ()
    stance_limiting_joint: str = ""

    def __post_init__(self) -> None:
        check_range("D_max_m", self.D_max_m, 0.0, 100.0, lo_open=True, unit="m")
        check_range("V_swing_max_mps", self.V_swing_max_mps, 0.0, 1e3, lo_open=True,
                    unit="m/s")
        speeds = [s for s, _ in self.stance_reach]
        if any(b <= a for a, b in zip(speeds, speeds[1:], strict=False)):
            raise ParameterError(f"stance_reach speeds = {speeds} m/s; allowed: strictly "
                                 "increasing")

    def D1_max_m(self, xd_mps):
        """The stance leg's reach at touchdown [m] at CoM speed ``xd_mps`` (float or array).
        A float takes plain-float arithmetic (the per-tick check of every re-plan): NumPy's
        ``interp`` formula, slope (d1 - d0)/(s1 - s0) times (x - s0) plus d0, so the same
        number."""
        if not self.stance_reach:
            return np.full(np.shape(xd_mps), self.D_max_m) if np.ndim(xd_mps) else self.D_max_m
        if type(xd_mps) is float:
            return self._D1_max_float(xd_mps)
        s, d = zip(*self.stance_reach, strict=True)
        out = np.minimum(np.interp(np.abs(xd_mps), s, d), self.D_max_m)
        return float(out) if np.ndim(out) == 0 else out

    def _D1_max_float(self, xd_mps: float) -> float:
        x, table = abs(xd_mps), self.stance_reach
        if not x == x:  # NaN
            return math.nan
        if x <= table[0][0]:
            d = table[0][1]
        elif x >= table[-1][0]:
            d = table[-1][1]
        else:
            k = 1
            while table[k][0] <= x:
                k += 1
            (s0, d0), (s1, d1) = table[k - 1], table[k]
            d = (d1 - d0) / (s1 - s0) * (x - s0) + d0
        return min(d, self.D_max_m)


class StepFeasibility:
    """The feasible (L, T) of one step for a plant's :class:`StepLimits` and a stabilizer's
    :class:`~pinwalk.params.Limits` (module docstring), and the two projections onto it.

    Args:
        legs: the plant's numbers. limits: the stabilizer's L_max, V_max, T_0.
        omega: √(g/h) [1/s]. T_hi_s: the longest step the projections consider [s].
    """

    def __init__(self, legs: StepLimits, limits: Limits, omega: float, T_hi_s: float) -> None:
        self.legs = legs
        self.limits = limits
        self.omega = float(omega)
        self.T_hi_s = float(T_hi_s)

    def __repr__(self) -> str:
        return (f"StepFeasibility({self.legs}, L_max={self.limits.L_max:g} m, "
                f"T_hi={self.T_hi_s:g} s)")

    # -- the constraints ------------------------------------------------------------------
    def _at(self, T, p0: float, q0: float, L_prev: float):
        """(τ = T − T_0, D_1, Δx, ẋ_T) at the step times T (float or array), (3-38)–(3-41)."""
        w = self.omega
        # one time (the check of every re-plan): plain floats, the same operations; an array,
        # or an exponent that overflows (NumPy's inf / nan), below
        if type(T) is float and abs(w * T) < 700.0:
            E = math.exp(w * T)
            return (T - self.limits.T_0, 0.5 * (p0 / E + q0 * E),
                    0.5 * (p0 * math.expm1(-w * T) + q0 * math.expm1(w * T)),
                    0.5 * w * (q0 * E - p0 / E))
        T = np.asarray(T, dtype=float)
        with np.errstate(over="ignore", invalid="ignore"):
            E = np.exp(w * T)
            D1 = 0.5 * (p0 / E + q0 * E)
            dx = 0.5 * (p0 * np.expm1(-w * T) + q0 * np.expm1(w * T))
            xd = 0.5 * w * (q0 * E - p0 / E)
        return T - self.limits.T_0, D1, dx, xd

    def interval(self, T, p0: float, q0: float, L_prev: float, reach_only: bool = False):
        """(L_lo, L_hi) [m] of the feasible step lengths at step time T (arrays for an array
        T): L_max (2-26), D_2 (3-39), and unless ``reach_only`` T_min(L) (2-27) and V̄_swing
        (3-40); empty where L_lo > L_hi."""
        tau, D1, dx, _ = self._at(T, p0, q0, L_prev)
        lim, Dm = self.limits, self.legs.D_max_m
        lo = np.maximum(-lim.L_max, D1 - Dm)
        hi = np.minimum(lim.L_max, D1 + Dm)
        if not reach_only:
            Vs = self.legs.V_swing_max_mps
            lo = np.maximum.reduce([lo, -lim.V_max * tau, -Vs * tau - L_prev + dx])
            hi = np.minimum.reduce([hi, lim.V_max * tau, Vs * tau - L_prev + dx])
        return lo, hi

    def time_ok(self, T, p0: float, q0: float, L_prev: float):
        """True where step time T is allowed whatever L: T > T_0 and the stance leg reaches,
        |D_1(T)| ≤ D_1,max(ẋ_T) (3-38)."""
        tau, D1, _, xd = self._at(T, p0, q0, L_prev)
        with np.errstate(invalid="ignore"):
            return (tau > 0.0) & (np.abs(D1) <= self.legs.D1_max_m(xd) * (1 + REL_TOL)) \
                & np.isfinite(D1)

    def violations(self, L: float, T: float, p0: float, q0: float, L_prev: float) -> list[str]:
        """The constraints (of :data:`CONSTRAINTS`) that the plan (L, T) breaks, beyond a
        relative round-off of :data:`REL_TOL`."""
        lim, legs, e = self.limits, self.legs, REL_TOL
        if not (math.isfinite(L) and math.isfinite(T)):
            return list(CONSTRAINTS)
        tau, D1, dx, xd = (float(v) for v in self._at(float(T), p0, q0, L_prev))
        out = []
        if abs(L) > lim.L_max * (1 + e):
            out.append("L_max")
        if not tau > 0.0 or abs(L) > lim.V_max * tau * (1 + e) + 1e-15:
            out.append("T_min")
        if not abs(D1) <= legs.D1_max_m(xd) * (1 + e):
            out.append("D1")
        if not abs(L - D1) <= legs.D_max_m * (1 + e):
            out.append("D2")
        if not tau > 0.0 or abs(L_prev + L - dx) > legs.V_swing_max_mps * tau * (1 + e) + 1e-15:
            out.append("V_swing")
        return out

    def feasible(self, L: float, T: float, p0: float, q0: float, L_prev: float) -> bool:
        return not self.violations(L, T, p0, q0, L_prev)

    # -- helpers of the projections ---------------------------------------------------------
    def _grid(self, T_lo: float) -> np.ndarray:
        n = max(int(math.ceil((self.T_hi_s - T_lo) / T_GRID_S)), 1)
        return T_lo + (self.T_hi_s - T_lo) * np.arange(n + 1) / n

    @staticmethod
    def _boundary(ok, a: float, b: float) -> float:
        """The point of [a, b] where the predicate ``ok`` changes (ok(a) ≠ ok(b)), by bisection
        to :data:`T_TOL_S`; the end on the side where ``ok`` holds."""
        ok_a = ok(a)
        while b - a > T_TOL_S:
            m = 0.5 * (a + b)
            if ok(m) == ok_a:
                a = m
            else:
                b = m
        return a if ok_a else b

    def _time_segment(self, T: float, p0: float, q0: float, L_prev: float):
        """The allowed step time nearest T and the ends (lo, hi) of the allowed segment of
        step times containing it (:meth:`time_ok`), or None if no time is allowed."""
        T0 = self.limits.T_0
        G = self._grid(T0 + T_TOL_S)
        G = np.unique(np.append(G, min(max(T, G[0]), G[-1])))
        ok = self.time_ok(G, p0, q0, L_prev)
        if not ok.any():
            return None
        f = (lambda t: bool(self.time_ok(t, p0, q0, L_prev)))
        k = int(np.searchsorted(G, min(max(T, G[0]), G[-1])))
        if ok[k]:
            Tn = float(G[k])
        else:  # the nearest allowed grid point, then the exact boundary next to it
            idx = np.flatnonzero(ok)
            j = int(idx[np.argmin(np.abs(G[idx] - G[k]))])
            Tn = self._boundary(f, *((G[j], G[j + 1]) if j < k else (G[j - 1], G[j])))
            k = j
        lo_k, hi_k = k, k
        while lo_k > 0 and ok[lo_k - 1]:
            lo_k -= 1
        while hi_k < len(G) - 1 and ok[hi_k + 1]:
            hi_k += 1
        lo = float(G[0]) if lo_k == 0 else self._boundary(f, G[lo_k - 1], G[lo_k])
        hi = float(G[-1]) if hi_k == len(G) - 1 else self._boundary(f, G[hi_k], G[hi_k + 1])
        return min(max(Tn, lo), hi), lo, hi

    # -- the projections --------------------------------------------------------------------
    def clip(self, L: float, T: float, p0: float, q0: float,
             L_prev: float) -> tuple[float, float, list[str]]:
        """(L', T', broken): the plan unchanged if feasible (``broken`` empty), else clipped
        (module docstring): T into the stance leg's reach (the allowed time nearest T), L to the
        reach at that time (D_2, L_max), T raised to the first time at which the swing leg
        makes the distance within V̄_swing,max and T_min(L) — within the stance leg's reach;
        if that caps T first, the step at the cap shortened into the interval. ``broken``:
        the asked plan's violations; a plan with no feasible neighbour is returned unchanged
        (the walk then executes it, flagged)."""
        broken = self.violations(L, T, p0, q0, L_prev)
        if not broken:
            return L, T, []
        seg = self._time_segment(T, p0, q0, L_prev)
        if seg is None:
            return L, T, broken
        T1, _, T_end = seg
        lo, hi = (float(v) for v in self.interval(T1, p0, q0, L_prev, reach_only=True))
        L1 = min(max(L, lo), hi) if lo <= hi else 0.5 * (lo + hi)

        def fits(t: float) -> bool:
            a, b = self.interval(t, p0, q0, L_prev)
            return bool(a <= L1 <= b) and bool(self.time_ok(t, p0, q0, L_prev))

        if fits(T1):
            return float(L1), float(T1), broken
        G = self._grid(T1)
        G = G[G <= T_end]
        G = np.append(G, T_end) if G[-1] < T_end else G
        for a, b in zip(G[:-1], G[1:], strict=True):
            if fits(b):
                return float(L1), float(self._boundary(fits, a, b)), broken
        lo, hi = (float(v) for v in self.interval(T_end, p0, q0, L_prev))
        if lo > hi:
            return L, T, broken
        return float(min(max(L1, lo), hi)), float(T_end), broken

    def closest_outcome(self, L: float, T: float, p0: float, q0: float, L_prev: float,
                        q_target: float, scale_L_m: float,
                        scale_T_s: float) -> tuple[float, float, list[str]]:
        """(L', T', broken): the plan unchanged if feasible, else the feasible (L, T) whose
        predicted q_{i+1,0} = q_0 e^{ωT} − L (2-19) is nearest ``q_target``, and among those
        the nearest to the asked plan in (ΔL/scale_L)² + (ΔT/scale_T)² (the cycle's L_c, T_c;
        a T grid of :data:`T_GRID_S`, then golden section to :data:`T_TOL_S`; the outcome
        error weighs :data:`OUTCOME_WEIGHT` per metre against that distance)."""
        broken = self.violations(L, T, p0, q0, L_prev)
        if not broken:
            return L, T, []
        w = self.omega
        sL, sT = abs(scale_L_m), abs(scale_T_s)

        def score(t):
            t = np.asarray(t, dtype=float)
            lo, hi = self.interval(t, p0, q0, L_prev)
            with np.errstate(over="ignore", invalid="ignore"):
                qE = q0 * np.exp(w * t)
                Ls = np.minimum(np.maximum(qE - q_target, lo), hi)
                err = np.abs(qE - Ls - q_target)
                s = OUTCOME_WEIGHT * err + ((Ls - L) / sL) ** 2 + ((t - T) / sT) ** 2
            ok = self.time_ok(t, p0, q0, L_prev) & (lo <= hi) & np.isfinite(s)
            return np.where(ok, s, np.inf), Ls

        G = self._grid(self.limits.T_0 + T_TOL_S)
        s, _ = score(G)
        if not np.isfinite(s).any():
            return L, T, broken
        k = int(np.argmin(s))
        a, b = G[max(k - 1, 0)], G[min(k + 1, len(G) - 1)]
        g = 0.5 * (math.sqrt(5.0) - 1.0)
        c, d = b - g * (b - a), a + g * (b - a)
        fc, fd = float(score(c)[0]), float(score(d)[0])
        while b - a > T_TOL_S:
            if fc <= fd:
                b, d, fd = d, c, fc
                c = b - g * (b - a)
                fc = float(score(c)[0])
            else:
                a, c, fc = c, d, fd
                d = a + g * (b - a)
                fd = float(score(d)[0])
        cands = [G[k], c, d]
        for nb in (k - 1, k + 1):  # an allowed-time boundary next to the best grid point
            if 0 <= nb < len(G) and not np.isfinite(s[nb]):
                cands.append(self._boundary(lambda t: bool(np.isfinite(score(t)[0])),
                                            *sorted((G[k], G[nb]))))
        cands = np.array(cands)
        sc, Lc = score(cands)
        j = int(np.argmin(sc))
        return float(Lc[j]), float(cands[j]), broken
