"""Optimal Stability Controller: one-step penalty optimisation of (T, L) by modified Newton.

Thesis Chapter 4: problem (4-8)/(4-9) with the switching rule (4-10), composite index (4-12)
with goal functions (4-13) and penalty functions (4-14), gradient and Hessian (4-15)–(4-19),
goals (4-33), constraints (4-34), modified Newton (4-32) with backtracking (4-29) on the
sufficient-decrease condition (4-27-1) and the descent test (4-30). The rejected closed-form
approach (4-3) is kept as :func:`closed_form_step` for tests and analysis.

Decision vector ``X = (T, L)``. With ``a = p_0 e^{−ωT}``, ``b = q_0 e^{ωT}``, ``S = a + b``:

    U(T, L) = Σ_i R_i GF_i + C Σ_j PF_j,                                             (4-12)
    GF_i = ½ (g_i − g_i,opt)²/Δg_i,max²,                                             (4-13)
    PF_j = ½ max(0, 1 + σ_j (h_j − h_j,ext)/Δh_j,min)²,   σ_j = −dir_j,              (4-14)

goals (4-33): g_1 = q_{+1,0} = b − L → q_c, g_2 = T → T_c, g_3 = L → L_c; constraints (4-34):
h_1 = L² ≤ L_max², h_2 = L² ≥ L_min² (optional), h_3 = D_1² = (S/2)² ≤ (L_max/2)²,
h_4 = D_2² = (L − S/2)² ≤ (L_max/2)², h_5 = V̄_swing² ≤ V_max² with
V̄_swing = [L_prev + L − (S − p_0 − q_0)/2]/(T − T_0) (3-41).

Corrections and additions to the printed thesis (spec ch4 §5):

* A1 — the penalty sign: with the printed ``+dir_j`` the penalty rewards violation; the
  implemented sign is ``σ_j = −dir_j`` (upper bounds σ = +1, the lower bound σ = −1). Then
  PF = 0 for ``h ≤ h_ext − Δh`` (upper bound), PF = ½ at ``h = h_ext``, growing beyond.
* (4-16) lacks R_i on the goal part; it is included (consistent with (4-15)).
* A7 — trial points with ``T ≤ T_0`` are rejected in the line search (h_5 is singular there).
* ``h_6`` [not in thesis, on by default, ``enforce_T_min``]: the simplified minimum step time of
  (2-27), ``T ≥ T_min(L) = |L|/V_max + T_0``, written smoothly as
  ``h_6 = L² − V_max²(T − T_0)² ≤ 0``. The thesis enforces T_min only through h_5; h_5 alone
  lets the first benchmark step take T ≈ 0.25 s with L ≈ 0.7 m (T_min(L) ≈ 0.28 s). With h_6
  the controller respects both swing-speed readings, the one S3/S4 use and (3-40).
* A8 — with ``L_min`` the feasible set is split in L < −L_min and L > L_min; the solver then
  also starts from the mirrored point (T, −L) and keeps the better minimiser.

Solver ([not in thesis] details, spec A5, A23): modified Newton (4-32) on the 2×2 Hessian with a
closed-form eigen-decomposition, ``B = Σ max(|λ_i|, λ_min) v_i v_iᵀ`` (``eig_mode="abs"``,
default) or the thesis's literal ``max(λ_i, λ_min)`` (``eig_mode="clip"``). Both make B positive
definite, so P = −B⁻¹∇U is a descent direction (4-30); "abs" gives negative-curvature directions
their natural length instead of ~1/λ_min, which over a population of 2000 states cut the
line-search failures from 138 to 2 (all in hopeless states). The direction is scaled down to at
most (ΔT_cap, ΔL_cap) per iteration (a positive scaling keeps it a descent direction). Backtracking
(4-29): α_0 = 1, ρ = 0.9, c_1 = 1e-4, at most ``max_backtracks``; trial points with T ≤ T_0 are
rejected. Stop when ‖∇U‖ ≤ grad_tol, or the Newton decrement −∇UᵀP ≤ dec_tol·(1 + |U|) (U can
only fall by round-off), or the accepted step ≤ step_tol; else at max_iter or a failed line
search. Warm start from the previous decision if it converged and was feasible, else (T_c, L_c); a
warm-started solve that fails is retried from (T_c, L_c). Without convergence
the answer is the best feasible iterate seen (lowest U among iterates satisfying every hard
constraint), or the last iterate if none was, with ``info["converged"] = False``.

Safe fallback [not in thesis]: a plan is never executed just because the solver stopped. When
the line search fails, or the answer breaks a hard constraint, :meth:`safe_plan` replaces it
by the solution of the thesis's constrained problem (4-8)/(4-9) on a grid: among the points of
a (T, L) grid (:data:`FALLBACK_GRID`: T from T_0 + 5 ms to 3 T_c in 5 ms, L over ±L_max in
1 cm) and the solver's answer that satisfy every hard constraint (4-34) (and h_6), the one with
the lowest goal part of U, Σ R_i GF_i (4-12)/(4-13) with the weights of (4-10) (exact ties: the
point nearest (T_c, L_c)). If no such point exists (the state is beyond the controller's reach),
the executable points — |L| ≤ L_max, T ≥ T_min(L), |V̄_swing| ≤ V_max: a plan the swing leg
can carry out — with the smallest leg-distance excess max(|D_1| − L_max/2, |D_2| − L_max/2)
(with a plant's step limits, its own bounds: :meth:`OptimalStabilityController._use_legs`);
if there is none of those either, the point with the smallest largest relative excess over
all limits.
``info["optimal_fallback"]`` flags such a plan (with ``fallback_rule``), and
``info["degenerate"]`` any final plan that is not executable (then no grid point was).

Weights and margins the thesis leaves open (spec A4), chosen here (all in :data:`DEFAULTS`):

=================  ============  =============================================================
quantity           value         reasoning
=================  ============  =============================================================
R_1                1             normalisation: the q goal is the stability index itself.
Δg_1,max           0.05 m        a q error of 5 cm (≈ ¼ of q_c) costs GF = ½; keeps U = O(1..100).
R_2 = R_3 (r)      0.5 (near)    on only when near the cycle (4-10). Linearising at the cycle,
                                 the q-error ratio is E_c·(1/W_1)/(1/W_1 + a²/W_2 + 1/W_3),
                                 W_i = R_i/Δg_i², a = ωq_cE_c: 0.074 per step, i.e. fast
                                 q convergence while (T, L) are pulled to (T_c, L_c) so p → p_c.
Δg_2,max           0.1 s         a quarter of T_c.
Δg_3,max           0.1 m         a fifth of L_c.
C                  1000          stiff enough that the soft minimiser only enters the margin
                                 bands, never crosses a limit, in the Table 3-2 scenarios (SWM);
                                 C = 1e4 costs more iterations, C = 100 also works.
Δh_1 (L²)          0.05 m²       penalty starts at |L| ≈ 0.716 m (L_max = 0.75).
Δh_2 (L² ≥ L_min²) 0.01 m²       only when L_min is given (default None: not used — the thesis
                                 gives no foot length and calls the constraint optional).
Δh_3, Δh_4 (D²)    0.02 m²       penalty starts at |D| ≈ 0.347 m (limit 0.375 m).
Δh_5 (V²)          1.5 m²/s²     penalty starts at |V̄| ≈ 2.74 m/s (V_max = 3).
Δh_6               0.02 m²       penalty starts 0.02 m² before |L| = V_max(T − T_0).
ε                  0.05 m        "near" needs |q_0 − q_c| < 5 cm (a quarter of q_c).
E                  1.0 m         spec A6: small E deadlocks (q locks onto q_c while p settles at
                                 the p* of the (T, L) the solver kept, outside the band). On the
                                 SWM from the Table 3-2 starts: E = 0.1 deadlocks both
                                 (p → −0.83 / −0.28), E = 0.3 deadlocks the backward start,
                                 E = 0.5 converges in 9 / 13 steps, E = 1.0 in 9 / 8 steps.
λ_min              1e-6          (4-32) eigenvalue floor.
ΔT_cap, ΔL_cap     0.1 s, 0.2 m  per-iteration step cap (see above).
grad_tol           1e-8          on ‖∇U‖ (U dimensionless).
dec_tol            1e-10         on the Newton decrement, relative to 1 + |U|.
step_tol           1e-12         on ‖α P‖ [s, m].
max_iter           60            iteration cap; max_backtracks 80 (0.9^80 ≈ 2e-4).
=================  ============  =============================================================
"""

from __future__ import annotations

import math

import numpy as np

from pinwalk.errors import ParameterError, check_finite, check_range
from pinwalk.lipm.step import leg_distances, swing_speed
from pinwalk.params import Cycle, Limits, WalkerParams
from pinwalk.stabilizers.base import StepDecision, StepStabilizer

__all__ = ["OptimalStabilityController", "closed_form_step", "goal_function",
           "penalty_function", "DEFAULTS", "EIG_MODES", "FALLBACK_GRID"]

EIG_MODES = ("abs", "clip")

#: the safe-fallback grid: T step [s], T upper end as a multiple of T_c, L step [m]
FALLBACK_GRID = {"dT_s": 0.005, "T_hi_over_T_c": 3.0, "dL_m": 0.01}

DEFAULTS: dict[str, float] = {
    "R1": 1.0, "r": 0.5, "dg1": 0.05, "dg2": 0.1, "dg3": 0.1, "C": 1000.0,
    "dh1": 0.05, "dh2": 0.01, "dh3": 0.02, "dh4": 0.02, "dh5": 1.5, "dh6": 0.02,
    "eps": 0.05, "E": 1.0, "lambda_min": 1e-6, "dT_cap": 0.1, "dL_cap": 0.2,
    "grad_tol": 1e-8, "step_tol": 1e-12, "max_iter": 60, "max_backtracks": 80,
    "rho": 0.9, "c1": 1e-4, "dec_tol": 1e-10,
}


def goal_function(g: float, g_opt: float, dg_max: float) -> float:
    """GF = ½ (g − g_opt)²/Δg_max², thesis (4-13) (½, not 1, at the margin — spec A3)."""
    return 0.5 * (g - g_opt) ** 2 / dg_max ** 2


def penalty_function(h: float, h_ext: float, dh_min: float, direction: int) -> float:
    """PF = ½ max(0, 1 − dir (h − h_ext)/Δh_min)², thesis (4-14) with the sign of spec A1.

    ``direction`` is the thesis's dir_j: −1 for an upper bound (h ≤ h_ext), +1 for a lower
    bound. PF = 0 while h is more than Δh_min inside the limit, ½ at the limit.
    """
    s = 1.0 - direction * (h - h_ext) / dh_min
    return 0.5 * s * s if s > 0.0 else 0.0


def closed_form_step(p0: float, q0: float, p_des: float, q_des: float,
                     omega: float) -> list[tuple[float, float]]:
    """One-step solutions (T, L) of (4-2), thesis (4-3), with T > 0 or T = 0.

    ``Δ = (q^des − p^des)² + 4 p_0 q_0``; Answer(k): ``e^{ωT} = [(q^des − p^des) ∓ √Δ]/(2q_0)``,
    ``L = [−(q^des + p^des) ∓ √Δ]/2``. Returns the answers in thesis order that give a real
    T ≥ 0 (e^{ωT} ≥ 1, up to 1e-12); an empty list when Δ < 0 (no one-step solution, (4-4)).
    """
    d = (q_des - p_des) ** 2 + 4.0 * p0 * q0
    if d < 0.0 or q0 == 0.0:
        return []
    sd = math.sqrt(d)
    out = []
    for s in (-1.0, 1.0):
        E = ((q_des - p_des) + s * sd) / (2.0 * q0)
        if E >= 1.0 - 1e-12:
            out.append((math.log(max(E, 1.0)) / omega, (-(q_des + p_des) + s * sd) / 2.0))
    return out


class OptimalStabilityController(StepStabilizer):
    """The Optimal Stability Controller of thesis Chapter 4.

    Args:
        cycle, walker, limits, replan: see :class:`~pinwalk.stabilizers.base.StepStabilizer`.
        L_min: optional minimum |L| [m] (h_2 of (4-34)); None (default) disables it.
        enforce_T_min: add h_6, T ≥ |L|/V_max + T_0 ([not in thesis], default True).
        warm_start: start each solve from the previous decision (default True).
        **options: any key of :data:`DEFAULTS` (weights, margins, thresholds, solver settings),
            see the table in the module docstring.
    """

    name = "optimal"
    #: its plans must be executable (the walking loop checks every one it executes)
    respects_limits = True

    def __init__(self, cycle: Cycle | None = None, walker: WalkerParams | None = None,
                 limits: Limits | None = None, replan: str = "touchdown", *,
                 L_min: float | None = None, enforce_T_min: bool = True,
                 warm_start: bool = True, eig_mode: str = "abs", **options: float) -> None:
        super().__init__(cycle, walker, limits, replan)
        if eig_mode not in EIG_MODES:
            raise ParameterError(f"eig_mode = {eig_mode!r} is not an eigenvalue modification; "
                                 f"allowed: {', '.join(EIG_MODES)}")
        self.eig_mode = eig_mode
        unknown = sorted(set(options) - set(DEFAULTS))
        if unknown:
            raise ParameterError(f"unknown option(s) {', '.join(unknown)}; allowed: "
                                 f"{', '.join(DEFAULTS)}")
        o = dict(DEFAULTS)
        o.update(options)
        positive = ("dg1", "dg2", "dg3", "C", "dh1", "dh2", "dh3", "dh4", "dh5", "dh6",
                    "lambda_min", "dT_cap", "dL_cap", "grad_tol", "step_tol", "dec_tol", "eps", "E")
        for key in positive:
            o[key] = check_range(key, o[key], 0.0, math.inf, lo_open=True)
        for key in ("R1", "r"):
            o[key] = check_range(key, o[key], 0.0, 1e12)
        o["rho"] = check_range("rho", o["rho"], 0.0, 1.0, lo_open=True, hi_open=True)
        o["c1"] = check_range("c1", o["c1"], 0.0, 1.0, lo_open=True, hi_open=True)
        for key in ("max_iter", "max_backtracks"):
            o[key] = int(check_range(key, o[key], 1, 1e6))
        self.options = o
        self.L_max = float(self.limits.L_max)
        self.V_max = float(self.limits.V_max)
        self.T_0 = float(self.limits.T_0)
        if L_min is not None:
            L_min = check_range("L_min", L_min, 0.0, self.L_max, lo_open=True, hi_open=True,
                                unit="m")
            if L_min >= abs(self.L_c):
                raise ParameterError(f"L_min = {L_min:.6g} m must be below |L_c| = "
                                     f"{abs(self.L_c):.6g} m, allowed (0, {abs(self.L_c):.6g})")
        self.L_min = L_min
        self._use_legs(None)
        self.enforce_T_min = bool(enforce_T_min)
        self.warm_start = bool(warm_start)
        self._warm: tuple[float, float] | None = None
        # constant coefficients of U
        self._w1 = o["R1"] / o["dg1"] ** 2
        self._w2_near = o["r"] / o["dg2"] ** 2
        self._w3_near = o["r"] / o["dg3"] ** 2

    def __repr__(self) -> str:
        o = self.options
        return (f"OptimalStabilityController(L_c={self.L_c:g} m, T_c={self.T_c:g} s, "
                f"R1={o['R1']:g}, r={o['r']:g}, C={o['C']:g}, eps={o['eps']:g} m, "
                f"E={o['E']:g} m, L_min={self.L_min}, enforce_T_min={self.enforce_T_min}, "
                f"replan={self.replan!r})")

    def reset(self) -> None:
        """Forget the current decision and the warm start; take the leg limits of
        :attr:`feasibility` (set by the walking loop before it resets the stabilizer)."""
        super().reset()
        self._warm = None
        self._use_legs(self.feasibility)

    def _use_legs(self, feasibility) -> None:
        """The bounds of h_3, h_4 (|D_1|, |D_2|) and h_5 (|V̄_swing|) of (4-34): the thesis's
        L_max/2, L_max/2 and V_max, or with a plant's step limits ([not in thesis],
        :class:`~pinwalk.lipm.feasibility.StepLimits`) its own: the stance leg's reach at the
        cycle's touchdown speed ẋ_T = ω(q_c e^{ωT_c} − p_c e^{−ωT_c})/2, the landing leg's
        reach, the swing speed its joints allow, with the margins Δh_3..5 scaled by the
        squared ratio of the new limit to the thesis's (the penalty starts at the same
        fraction of its limit: |V̄| ≈ 0.91 V̄_max, |D| ≈ 0.93 D_max). h_6 (T_min(L) with
        V_max) stays the thesis's. The plan is then projected like any other
        (:meth:`project`, the clip rule), which also applies the stance reach at the plan's
        own touchdown speed."""
        half = 0.5 * self.L_max
        o = self.options
        self._dh3, self._dh4, self._dh5 = o["dh3"], o["dh4"], o["dh5"]
        if feasibility is None:
            self.D1_lim, self.D2_lim, self.Vs_lim = half, half, self.V_max
            self._D1_lim2 = self._D2_lim2 = 0.25 * (self.L_max * self.L_max)
        else:
            legs = feasibility.legs
            xd_c = 0.5 * self.omega * (self.q_c * self.E_c - self.p_c / self.E_c)
            self.D1_lim = float(legs.D1_max_m(xd_c))
            self.D2_lim = float(legs.D_max_m)
            self.Vs_lim = float(legs.V_swing_max_mps)
            self._D1_lim2, self._D2_lim2 = self.D1_lim ** 2, self.D2_lim ** 2
            # the margins Δh_3..5 of the table are for the thesis's limits: scaled with the
            # squared limit, each penalty starts at the same fraction of its limit
            self._dh3 *= self._D1_lim2 / (half * half)
            self._dh4 *= self._D2_lim2 / (half * half)
            self._dh5 *= (self.Vs_lim / self.V_max) ** 2

    # -- the index ------------------------------------------------------------------------
    def is_near(self, p0: float, q0: float) -> bool:
        """Switching rule (4-10): |q_0 − q_c| < ε and |p_0 − p_c| < E."""
        o = self.options
        return abs(q0 - self.q_c) < o["eps"] and abs(p0 - self.p_c) < o["E"]

    def weights(self, p0: float, q0: float) -> tuple[float, float, float]:
        """(W_1, W_2, W_3) = R_i/Δg_i² of the three goals, with (4-10) applied."""
        if self.is_near(p0, q0):
            return self._w1, self._w2_near, self._w3_near
        return self._w1, 0.0, 0.0

    def constraint_values(self, T: float, L: float, p0: float, q0: float,
                          L_prev: float) -> dict[str, float]:
        """Predicted constraint quantities (3-41): L, D_1, D_2, V̄_swing, T − T_min(L)."""
        w = self.omega
        E = math.exp(w * T)
        S = p0 / E + q0 * E
        V = (L_prev + L - 0.5 * (S - p0 - q0)) / (T - self.T_0) if T != self.T_0 else math.inf
        return {"L": L, "D1": 0.5 * S, "D2": L - 0.5 * S, "V_swing": V,
                "T_margin": T - (abs(L) / self.V_max + self.T_0)}

    def hard_feasible(self, T: float, L: float, p0: float, q0: float, L_prev: float) -> bool:
        """True when (T, L) satisfies every hard constraint of (4-34) (and h_6 if enforced)."""
        if not T > self.T_0:
            return False
        c = self.constraint_values(T, L, p0, q0, L_prev)
        ok = (abs(L) <= self.L_max and abs(c["D1"]) <= self.D1_lim
              and abs(c["D2"]) <= self.D2_lim and abs(c["V_swing"]) <= self.Vs_lim)
        if self.L_min is not None:
            ok = ok and abs(L) >= self.L_min
        if self.enforce_T_min:
            ok = ok and c["T_margin"] >= 0.0
        return ok

    def executable(self, T: float, L: float, p0: float, q0: float, L_prev: float) -> bool:
        """True when the swing leg can carry out (T, L): T > T_0, |L| ≤ L_max,
        T ≥ T_min(L) = |L|/V_max + T_0 (2-27) and |V̄_swing| ≤ V_max (3-41). A plan that is not
        is *degenerate* (e.g. T = T_0 with a swing speed of hundreds of m/s)."""
        if not (T > self.T_0 and math.isfinite(T) and math.isfinite(L)):
            return False
        c = self.constraint_values(T, L, p0, q0, L_prev)
        return (abs(L) <= self.L_max and c["T_margin"] >= 0.0
                and abs(c["V_swing"]) <= self.Vs_lim)

    def _grid(self, p0: float, q0: float, L_prev: float,
              candidate: tuple[float, float] | None = None) -> dict[str, np.ndarray]:
        """The (T, L) points of :data:`FALLBACK_GRID` (and ``candidate``) with their predicted
        q_{+1,0} (2-19), constraint quantities (3-41), goal part of U (4-12)/(4-13) and
        feasibility masks: ``executable`` (L_max, T_min(L), V_max) and ``hard`` (also D_1, D_2,
        and L_min if set)."""
        g = FALLBACK_GRID
        T0, Lm, Vm, w = self.T_0, self.L_max, self.V_max, self.omega
        n_T = int(round((g["T_hi_over_T_c"] * self.T_c - T0) / g["dT_s"]))
        n_L = int(round(2.0 * Lm / g["dL_m"]))
        Tg = T0 + g["dT_s"] * np.arange(1, n_T + 1)
        Lg = np.linspace(-Lm, Lm, n_L + 1)
        T, L = (a.ravel() for a in np.meshgrid(Tg, Lg, indexing="ij"))
        T_r, L_r = self._swing_speed_roots(p0, q0, L_prev, Tg, Lg)
        T, L = np.append(T, T_r), np.append(L, L_r)
        if candidate is not None and candidate[0] > T0 and all(map(math.isfinite, candidate)):
            T, L = np.append(T, candidate[0]), np.append(L, candidate[1])
        with np.errstate(over="ignore", invalid="ignore"):
            D1, D2 = leg_distances(p0, q0, L, T, w)
            V = swing_speed(p0, q0, L_prev, L, T, w, T0)
            T_margin = T - (np.abs(L) / Vm + T0)
            W1, W2, W3 = self.weights(p0, q0)
            q_next = q0 * np.exp(w * T) - L                   # g_1 (4-33), (2-19)
            r1 = q_next - self.q_c
            goal = 0.5 * (W1 * r1 * r1 + W2 * (T - self.T_c) ** 2 + W3 * (L - self.L_c) ** 2)
        executable = ((np.abs(L) <= Lm) & (T_margin >= 0.0) & (np.abs(V) <= self.Vs_lim)
                      & np.isfinite(goal))
        d_excess = np.maximum(np.abs(D1) - self.D1_lim, np.abs(D2) - self.D2_lim)
        hard = executable & (d_excess <= 0.0)
        if self.L_min is not None:
            hard &= np.abs(L) >= self.L_min
        return {"T": T, "L": L, "q_next": q_next, "goal": goal, "V": V, "T_margin": T_margin,
                "d_excess": d_excess, "executable": executable, "hard": hard}

    def _swing_speed_roots(self, p0: float, q0: float, L_prev: float, Tg: np.ndarray,
                           Lg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T, L): per step length of ``Lg`` whose predicted swing speed (3-41) changes sign
        over (T_0, max ``Tg``], the first step time where it does (bisection to 1e-10 s).

        V̄_swing(T) = [L_{i−1} + L − Δx(T)]/(T − T_0) is ±∞ just after T_0 and changes sign
        where the body's travel Δx catches up with the foot's, so step times near that zero
        are executable as far as V_max goes; a grid of finite step can jump over the
        |V̄| ≤ V_max band (it is narrow where T − T_0 is small), the roots cannot."""
        w, T0 = self.omega, self.T_0
        Ta = np.concatenate([[T0 + 1e-9], Tg])
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            sg = np.nan_to_num(np.sign(swing_speed(p0, q0, L_prev, Lg[None, :], Ta[:, None],
                                                   w, T0)))
        change = sg[:-1] * sg[1:] < 0.0
        cols = np.flatnonzero(change.any(axis=0))
        k = np.argmax(change[:, cols], axis=0)
        lo, hi, s_lo, Lc = Ta[k], Ta[k + 1], sg[k, cols], Lg[cols]
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            with np.errstate(over="ignore", invalid="ignore"):
                same = np.sign(swing_speed(p0, q0, L_prev, Lc, mid, w, T0)) == s_lo
            lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
        return 0.5 * (lo + hi), Lc

    def lowest_next_q(self, p0: float, q0: float, L_prev: float) -> float | None:
        """Smallest predicted q_{+1,0} [m] over the hard-feasible points of the fallback grid
        (None if there is none): if it is not below q0, no once-per-step plan within the
        limits lowers q from this state."""
        G = self._grid(p0, q0, L_prev)
        return float(G["q_next"][G["hard"]].min()) if G["hard"].any() else None

    def safe_plan(self, p0: float, q0: float, L_prev: float,
                  candidate: tuple[float, float] | None = None) -> tuple[float, float, str]:
        """The safe fallback plan (T, L, rule) of the module docstring: the best point of the
        (T, L) grid :data:`FALLBACK_GRID` (and ``candidate``) under (4-8)/(4-9)'s hard
        constraints, by the goal part of U (4-12)/(4-13); rule is "hard_feasible",
        "executable" (no hard-feasible point: smallest leg-distance excess) or "least_excess"
        (not even an executable point)."""
        G = self._grid(p0, q0, L_prev, candidate)
        T, L, goal, d_excess = G["T"], G["L"], G["goal"], G["d_excess"]
        near = ((T - self.T_c) / self.options["dg2"]) ** 2 + \
            ((L - self.L_c) / self.options["dg3"]) ** 2
        if G["hard"].any():
            rule, ok, keys = "hard_feasible", G["hard"], (near, goal)
        elif G["executable"].any():
            rule, ok, keys = "executable", G["executable"], (near, goal, d_excess)
        else:
            with np.errstate(invalid="ignore"):
                worst = np.nanmax(np.vstack([np.abs(L) / self.L_max - 1.0,
                                             -G["T_margin"] / self.T_c,
                                             np.abs(G["V"]) / self.Vs_lim - 1.0,
                                             d_excess / self.D2_lim]), axis=0)
            rule, ok, keys = "least_excess", np.isfinite(worst), (near, goal, worst)
        idx = np.flatnonzero(ok)
        best = idx[np.lexsort(tuple(k[idx] for k in keys))[0]]   # last key is the primary
        return float(T[best]), float(L[best]), rule

    def index(self, T: float, L: float, p0: float, q0: float, L_prev: float,
              weights: tuple[float, float, float] | None = None) -> float:
        """Composite index U(T, L), thesis (4-12); +inf for T ≤ T_0 (A7)."""
        return self._eval(T, L, p0, q0, L_prev, weights or self.weights(p0, q0), False)[0]

    def index_derivatives(self, T: float, L: float, p0: float, q0: float, L_prev: float,
                          weights: tuple[float, float, float] | None = None
                          ) -> tuple[float, tuple[float, float], tuple[float, float, float]]:
        """U, ∇U = (U_T, U_L) and ∇²U = (U_TT, U_TL, U_LL), thesis (4-15)–(4-19), exact."""
        U, gT, gL, hTT, hTL, hLL = self._eval(T, L, p0, q0, L_prev,
                                              weights or self.weights(p0, q0), True)
        return U, (gT, gL), (hTT, hTL, hLL)

    def _eval(self, T: float, L: float, p0: float, q0: float, L_prev: float,
              W: tuple[float, float, float], deriv: bool):
        """U and (optionally) its exact gradient and Hessian; plain floats for speed."""
        T0 = self.T_0
        tau = T - T0
        w = self.omega
        if not (tau > 0.0 and w * T < 700.0):          # T ≤ T_0 (A7) or e^{ωT} overflow
            return (math.inf, 0.0, 0.0, 0.0, 0.0, 0.0)
        o = self.options
        C = o["C"]
        E = math.exp(w * T)
        a = p0 / E
        b = q0 * E
        S = a + b
        W1, W2, W3 = W
        # goals (4-13), (4-33)
        r1 = b - L - self.q_c
        U = 0.5 * W1 * r1 * r1
        if W2:
            dT = T - self.T_c
            dL = L - self.L_c
            U += 0.5 * (W2 * dT * dT + W3 * dL * dL)
        # constraints (4-34): (h, σ, h_ext, Δh) with σ = −dir (A1)
        Lmax2 = self.L_max * self.L_max
        h1 = L * L
        D1 = 0.5 * S
        h3 = D1 * D1
        D2 = L - D1
        h4 = D2 * D2
        N = L_prev + L - 0.5 * (S - p0 - q0)
        V = N / tau
        h5 = V * V
        s1 = 1.0 + (h1 - Lmax2) / o["dh1"]
        s3 = 1.0 + (h3 - self._D1_lim2) / self._dh3
        s4 = 1.0 + (h4 - self._D2_lim2) / self._dh4
        s5 = 1.0 + (h5 - self.Vs_lim * self.Vs_lim) / self._dh5
        P = 0.0
        if s1 > 0.0:
            P += s1 * s1
        if s3 > 0.0:
            P += s3 * s3
        if s4 > 0.0:
            P += s4 * s4
        if s5 > 0.0:
            P += s5 * s5
        s2 = s6 = -math.inf                             # disabled constraints
        if self.L_min is not None:
            s2 = 1.0 - (h1 - self.L_min * self.L_min) / o["dh2"]
            if s2 > 0.0:
                P += s2 * s2
        if self.enforce_T_min:
            Vm2 = self.V_max * self.V_max
            h6 = h1 - Vm2 * tau * tau
            s6 = 1.0 + h6 / o["dh6"]
            if s6 > 0.0:
                P += s6 * s6
        U += 0.5 * C * P
        if not deriv:
            return (U, 0.0, 0.0, 0.0, 0.0, 0.0)

        # ---- exact gradient and Hessian, (4-15)–(4-19) with the derivatives of spec ch4 §1.4
        ST = w * (b - a)
        STT = w * w * S
        # g1: ∇ = (ωb, −1), ∇² = [[ω²b, 0], [0, 0]]
        gbT = w * b
        gT = W1 * r1 * gbT
        gL = -W1 * r1
        hTT = W1 * (gbT * gbT + r1 * w * gbT)
        hTL = -W1 * gbT
        hLL = W1
        if W2:
            gT += W2 * (T - self.T_c)
            gL += W3 * (L - self.L_c)
            hTT += W2
            hLL += W3

        def pen(s, sig, dh, xT, xL, xTT, xTL, xLL):
            # PF' = σ s/Δh, PF'' = 1/Δh² (active side); adds C(PF'∇h + PF''∇h∇hᵀ)
            d1 = C * sig * s / dh
            d2 = C / (dh * dh)
            return (d1 * xT, d1 * xL, d1 * xTT + d2 * xT * xT, d1 * xTL + d2 * xT * xL,
                    d1 * xLL + d2 * xL * xL)

        terms = []
        if s1 > 0.0:                                   # h1 = L²
            terms.append(pen(s1, 1.0, o["dh1"], 0.0, 2.0 * L, 0.0, 0.0, 2.0))
        if s2 > 0.0:                                    # h2 = L² (lower bound)
            terms.append(pen(s2, -1.0, o["dh2"], 0.0, 2.0 * L, 0.0, 0.0, 2.0))
        if s3 > 0.0:                                    # h3 = S²/4
            terms.append(pen(s3, 1.0, self._dh3, 0.5 * S * ST, 0.0,
                             0.5 * (ST * ST + S * STT), 0.0, 0.0))
        if s4 > 0.0:                                    # h4 = D2²
            terms.append(pen(s4, 1.0, self._dh4, -D2 * ST, 2.0 * D2,
                             0.5 * ST * ST - D2 * STT, -ST, 2.0))
        if s5 > 0.0:                                    # h5 = V²
            VT = -ST / (2.0 * tau) - N / (tau * tau)
            VL = 1.0 / tau
            VTT = -STT / (2.0 * tau) + ST / (tau * tau) + 2.0 * N / (tau * tau * tau)
            VTL = -1.0 / (tau * tau)
            terms.append(pen(s5, 1.0, self._dh5, 2.0 * V * VT, 2.0 * V * VL,
                             2.0 * (VT * VT + V * VTT), 2.0 * (VT * VL + V * VTL),
                             2.0 * VL * VL))
        if s6 > 0.0:                                    # h6 = L² − V_max²τ²
            Vm2 = self.V_max * self.V_max
            terms.append(pen(s6, 1.0, o["dh6"], -2.0 * Vm2 * tau, 2.0 * L, -2.0 * Vm2, 0.0,
                             2.0))
        for t in terms:
            gT += t[0]
            gL += t[1]
            hTT += t[2]
            hTL += t[3]
            hLL += t[4]
        return (U, gT, gL, hTT, hTL, hLL)

    # -- the solver -------------------------------------------------------------------------
    def newton_direction(self, g: tuple[float, float],
                         H: tuple[float, float, float]) -> tuple[float, float]:
        """Modified-Newton direction P = −B⁻¹∇U, B = Σ max(λ_i, λ_min) v_i v_iᵀ, thesis (4-32)."""
        gT, gL = g
        a, b, c = H
        lam_min = self.options["lambda_min"]
        # closed-form eigen-decomposition of [[a, b], [b, c]]
        m = 0.5 * (a + c)
        d = math.hypot(0.5 * (a - c), b)
        l1 = m + d
        l2 = m - d
        if d == 0.0:
            v1T, v1L = 1.0, 0.0
        elif a - c >= 0.0:
            # eigenvector of l1: (l1 − c, b) (well conditioned when a ≥ c)
            v1T, v1L = l1 - c, b
        else:
            v1T, v1L = b, l1 - a
        n = math.hypot(v1T, v1L)
        v1T /= n
        v1L /= n
        v2T, v2L = -v1L, v1T
        if self.eig_mode == "abs":
            l1 = abs(l1)
            l2 = abs(l2)
        l1 = l1 if l1 > lam_min else lam_min
        l2 = l2 if l2 > lam_min else lam_min
        c1 = (v1T * gT + v1L * gL) / l1
        c2 = (v2T * gT + v2L * gL) / l2
        return -(c1 * v1T + c2 * v2T), -(c1 * v1L + c2 * v2L)

    def backtrack(self, T: float, L: float, PT: float, PL: float, U: float, slope: float,
                  p0: float, q0: float, L_prev: float, W: tuple[float, float, float]
                  ) -> tuple[float, int, float, float]:
        """Backtracking line search (4-29) on the sufficient-decrease condition (4-27-1).

        From α = 1, shrink α ← ρα until ``U(X + αP) ≤ U(X) + c_1 α ∇UᵀP`` with ``T > T_0``
        (A7). Returns (α, number of shrinks, T + αP_T, L + αP_L); the number of shrinks exceeds
        ``max_backtracks`` when it failed.
        """
        o = self.options
        rho, c1, max_bt, T0 = o["rho"], o["c1"], o["max_backtracks"], self.T_0
        alpha = 1.0
        k = 0
        while True:
            Tt = T + alpha * PT
            Lt = L + alpha * PL
            if Tt > T0:                                  # reject T ≤ T_0 (A7)
                Ut = self._eval(Tt, Lt, p0, q0, L_prev, W, False)[0]
                if Ut <= U + c1 * alpha * slope:         # sufficient decrease (4-27-1)
                    return alpha, k, Tt, Lt
            k += 1
            if k > max_bt:
                return alpha, k, Tt, Lt
            alpha *= rho

    def solve(self, p0: float, q0: float, L_prev: float = 0.0,
              start: tuple[float, float] | None = None) -> tuple[float, float, dict]:
        """Minimise U from ``start`` (default (T_c, L_c)); returns (T, L, info).

        info: iterations, backtracks, grad_norm, converged, reason, U, near (rule (4-10)).
        """
        o = self.options
        W = self.weights(p0, q0)
        T, L = start if start is not None else (self.T_c, self.L_c)
        T0 = self.T_0
        if not T > T0:
            T = T0 + 0.5 * (self.T_c - T0)
        U, gT, gL, hTT, hTL, hLL = self._eval(T, L, p0, q0, L_prev, W, True)
        dT_cap, dL_cap = o["dT_cap"], o["dL_cap"]
        grad_tol, step_tol, dec_tol = o["grad_tol"], o["step_tol"], o["dec_tol"]
        max_bt = o["max_backtracks"]
        best = None
        if self.hard_feasible(T, L, p0, q0, L_prev):
            best = (U, T, L)
        it = 0
        n_bt = 0
        reason = "max_iter"
        converged = False
        gnorm = math.hypot(gT, gL)
        while it < o["max_iter"]:
            if gnorm <= grad_tol:
                reason, converged = "grad_tol", True
                break
            PT, PL = self.newton_direction((gT, gL), (hTT, hTL, hLL))
            if -(gT * PT + gL * PL) <= dec_tol * (1.0 + abs(U)):   # Newton decrement
                reason, converged = "decrement", True
                break
            scale = 1.0
            if abs(PT) > dT_cap:
                scale = dT_cap / abs(PT)
            if abs(PL) * scale > dL_cap:
                scale = dL_cap / abs(PL)
            PT *= scale
            PL *= scale
            slope = gT * PT + gL * PL                    # < 0: descent direction (4-30)
            if not slope < 0.0:
                reason = "no_descent"
                break
            alpha, k, Tt, Lt = self.backtrack(T, L, PT, PL, U, slope, p0, q0, L_prev, W)
            n_bt += k
            it += 1
            if k > max_bt:
                reason = "line_search"
                break
            step = alpha * math.hypot(PT, PL)
            T, L = Tt, Lt
            U, gT, gL, hTT, hTL, hLL = self._eval(T, L, p0, q0, L_prev, W, True)
            gnorm = math.hypot(gT, gL)
            if best is None or U < best[0]:
                if self.hard_feasible(T, L, p0, q0, L_prev):
                    best = (U, T, L)
            if step <= step_tol:
                reason, converged = "step_tol", True
                break
        if not converged and best is not None:
            U, T, L = best
        info = {"iterations": it, "backtracks": n_bt, "grad_norm": gnorm,
                "converged": converged, "reason": reason, "U": U, "near": W[1] > 0.0}
        return T, L, info

    def decide(self, p0: float, q0: float, L_prev: float = 0.0) -> StepDecision:
        """(T_i, L_i) minimising U, warm-started from the previous decision, Chapter 4.

        ``alpha`` is the predicted q-error ratio (q_{i+1,0} − q_c)/(q_{i,0} − q_c);
        ``feasible`` is the predicted satisfaction of every hard constraint; ``info`` holds
        iterations, backtracks, final gradient norm, converged flag and stop reason.
        """
        p0 = check_finite("p0", p0)
        q0 = check_finite("q0", q0)
        L_prev = check_finite("L_prev", L_prev)
        start = self._warm if (self.warm_start and self._warm is not None) else None
        T, L, info = self.solve(p0, q0, L_prev, start)
        if start is not None and not info["converged"]:     # cold retry from (T_c, L_c)
            T2, L2, info2 = self.solve(p0, q0, L_prev, None)
            if info2["converged"] or info2["U"] < info["U"]:
                T, L, info = T2, L2, info2
        if self.L_min is not None:                       # A8: also try the other branch
            s0 = start or (self.T_c, self.L_c)
            T2, L2, info2 = self.solve(p0, q0, L_prev, (s0[0], -s0[1]))
            if info2["U"] < info["U"]:
                T, L, info = T2, L2, info2
        feasible = self.hard_feasible(T, L, p0, q0, L_prev)
        if info["reason"] == "line_search" or not feasible:
            # never execute what a failed solve left behind: the safe plan (module docstring)
            solver_plan = (T, L)
            T, L, rule = self.safe_plan(p0, q0, L_prev, solver_plan if feasible else None)
            info = dict(info, optimal_fallback=True, fallback_rule=rule,
                        solver_plan=solver_plan)
            feasible = self.hard_feasible(T, L, p0, q0, L_prev)
        if not self.executable(T, L, p0, q0, L_prev):
            info = dict(info, degenerate=True)
        # warm-start the next solve only from a converged, feasible answer: a start stuck at
        # T ≈ T_0 (where h_5 is singular) would trap the next solves
        self._warm = (T, L) if (info["converged"] and feasible
                                and not info.get("optimal_fallback")) else None
        e = q0 - self.q_c
        q_next = q0 * math.exp(self.omega * T) - L
        alpha = (q_next - self.q_c) / e if e != 0.0 else 0.0
        W1, W2, W3 = self.weights(p0, q0)
        return StepDecision(L=L, T=T, p0=p0, q0=q0, alpha=alpha,
                            gains={"W1": W1, "W2": W2, "W3": W3, "C": self.options["C"]},
                            saturated=not feasible, feasible=feasible, info=info)
