"""Baseline: DCM step location and timing adaptation as a small QP (ProxSuite).

Reference: M. Khadiv, A. Herzog, S. A. A. Moosavian, L. Righetti, "Walking control based on step
timing adaptation", IEEE Transactions on Robotics 36(3), 2020.

Khadiv et al. write the DCM ξ at the end of the step as ``ξ_T − u_T = (ξ_0 − u_0) e^{ωT}`` and
optimise the next footstep u_T, the timing variable τ = e^{ωT} and the DCM offset
b = ξ_T − u_T, keeping the problem linear. On the thesis's SWM the DCM offset from the stance
foot is the divergent component q (2-15), so with decision vector ``x = (L, τ, b)``:

    min   w_L (L − L_c)² + w_τ (τ − E_c)² + w_b (b − q_c)²
    s.t.  q_{i,0} τ − L − b = 0                       (DCM relation = (2-19) for q, b = q_{i+1,0})
          −L_max ≤ L ≤ L_max                          (2-26)
          e^{ωT_min} ≤ τ ≤ e^{ωT_max},  T_min = T_min(L_max) = L_max/V_max + T_0   (2-27)

then ``L_i = L``, ``T_i = ln(τ)/ω``, ``Δz_i = 0``. The nominal values are the desired cycle:
``E_c = e^{ωT_c}``, and the nominal DCM offset ``b_nom = L_c/(e^{ωT_c} − 1)`` of Khadiv et al. is
exactly q_c (2-23).

Choices (this baseline's own; Khadiv et al. tune theirs on a robot):

* T_min(L) = |L|/V_max + T_0 is convex in L, so τ ≥ e^{ωT_min(|L|)} could be kept exactly as
  an epigraph; the box uses the worst case T_min(L_max) = 0.30 s instead (as the thesis's S4
  does, (3-31)), valid for every |L| ≤ L_max and keeping the QP a pure box + 1 equality QP.
* T_max = 2 T_c (default 0.8 s): the slowest step allowed.
* b is free, so the QP is always feasible: when L and τ saturate, b absorbs the remainder.
* Weights = 1/(tolerated deviation)²: w_L = 1/0.25² = 16 m⁻² (0.25 m = L_max − L_c, the reach
  left beyond the nominal step), w_τ = 1/(E_c − e^{ωT_min})² ≈ 1.13 (the whole shortening range
  costs 1), w_b = 1/0.01² = 10⁴ m⁻² (1 cm of DCM-offset error costs as much as using up the step
  reach: stability first). Near the cycle this splits a correction ≈ 64 % step length, 36 %
  timing (ratio 1/w_L : q_c²/w_τ) and leaves a q error ratio of ≈ 10⁻³ per step.

Solver: one persistent ``proxqp.dense.QP(3, 1, 0, box_constraints=True)``; each decision
updates the equality row (it contains q_{i,0}) and re-solves warm-started from the previous
result. If the status is not ``PROXQP_SOLVED`` (or the answer is not finite), the decision
falls back to the capture-point step with nominal timing,
``L = clip(q_{i,0} E_c − q_c, ±L_max)``, ``T = T_c``, and is flagged
``info["qp_status"]`` (the solver status name) and ``info["fallback"] = True``.

:meth:`DcmStepTimingQP.decide_batch` solves the same QP in closed form (eliminate b, then the
box-constrained 2-variable strictly convex QP by enumerating its 9 faces); a test checks it
against ProxSuite. It exists so push sweeps over 10⁵ cases do not call the solver 10⁶ times.
"""

from __future__ import annotations

import copy
import math

import numpy as np
from numpy.typing import ArrayLike

from pinwalk.errors import check_finite, check_range
from pinwalk.params import Cycle, Limits, WalkerParams
from pinwalk.stabilizers.base import StepDecision, StepStabilizer

__all__ = ["DcmStepTimingQP"]

_NO_BOUND = 1e20


class DcmStepTimingQP(StepStabilizer):
    """DCM step location + timing QP of Khadiv et al. (2020) on the SWM.

    Args:
        cycle, walker, limits, replan: see :class:`~pinwalk.stabilizers.base.StepStabilizer`.
        w_L: weight of (L − L_c)² [1/m²]; ``None`` = 1/(L_max − L_c)².
        w_tau: weight of (τ − E_c)² [-]; ``None`` = 1/(E_c − e^{ωT_min(L_max)})².
        w_b: weight of (b − q_c)² [1/m²]; default 1e4 (1 cm).
        T_max: longest step [s]; ``None`` = 2 T_c.
        eps_abs: ProxSuite absolute tolerance (default 1e-9); max_iter: iteration cap.
    """

    name = "dcm_qp"

    def __init__(self, cycle: Cycle | None = None, walker: WalkerParams | None = None,
                 limits: Limits | None = None, replan: str = "touchdown", *,
                 w_L: float | None = None, w_tau: float | None = None, w_b: float = 1e4,
                 T_max: float | None = None, eps_abs: float = 1e-9, max_iter: int = 200) -> None:
        super().__init__(cycle, walker, limits, replan)
        self.L_max = float(self.limits.L_max)
        self.T_min = float(self.limits.T_min(self.L_max))
        self.T_max = (2.0 * self.T_c if T_max is None else
                      check_range("T_max", T_max, self.T_c, 100.0, unit="s"))
        if self.T_min >= self.T_c:
            # the cycle must be strictly inside the timing box for the nominal point
            check_range("T_c", self.T_c, self.T_min, 100.0, lo_open=True, unit="s")
        self.tau_min = math.exp(self.omega * self.T_min)
        self.tau_max = math.exp(self.omega * self.T_max)
        self.w_L = (1.0 / (self.L_max - abs(self.L_c)) ** 2 if w_L is None else
                    check_range("w_L", w_L, 0.0, 1e12, lo_open=True, unit="1/m^2"))
        self.w_tau = (1.0 / (self.E_c - self.tau_min) ** 2 if w_tau is None else
                      check_range("w_tau", w_tau, 0.0, 1e12, lo_open=True))
        self.w_b = check_range("w_b", w_b, 0.0, 1e12, lo_open=True, unit="1/m^2")
        self.eps_abs = check_range("eps_abs", eps_abs, 0.0, 1.0, lo_open=True)
        self.max_iter = int(check_range("max_iter", max_iter, 1, 1e6))
        self._H = 2.0 * np.diag([self.w_L, self.w_tau, self.w_b])
        self._g = -2.0 * np.array([self.w_L * self.L_c, self.w_tau * self.E_c,
                                   self.w_b * self.q_c])
        self._l_box = np.array([-self.L_max, self.tau_min, -_NO_BOUND])
        self._u_box = np.array([self.L_max, self.tau_max, _NO_BOUND])
        self._qp = None

    def __repr__(self) -> str:
        return (f"DcmStepTimingQP(L_c={self.L_c:g} m, T_c={self.T_c:g} s, w_L={self.w_L:.4g}, "
                f"w_tau={self.w_tau:.4g}, w_b={self.w_b:.4g}, T=[{self.T_min:g}, "
                f"{self.T_max:g}] s, L_max={self.L_max:g} m, replan={self.replan!r})")

    # -- solver ---------------------------------------------------------------------------
    def _solver(self, A: np.ndarray):
        from proxsuite import proxqp  # lazy: only this baseline needs ProxSuite

        if self._qp is None:
            qp = proxqp.dense.QP(3, 1, 0, True)
            qp.settings.eps_abs = self.eps_abs
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = self.max_iter
            qp.settings.verbose = False
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.init(self._H, self._g, A, np.zeros(1), None, None, None,
                    self._l_box, self._u_box)
            self._qp, self._A_init = qp, A.copy()
        else:
            self._qp.update(A=A)
        return self._qp

    def solve(self, q0: float) -> tuple[np.ndarray, str, int]:
        """Solve the QP for q_{i,0} = q0: returns (x = (L, τ, b), status name, iterations)."""
        from proxsuite import proxqp  # lazy: only this baseline needs ProxSuite

        A = np.array([[-1.0, q0, -1.0]])
        qp = self._solver(A)
        qp.solve()
        status = qp.results.info.status
        x = np.array(qp.results.x, dtype=float)
        ok = status == proxqp.QPSolverOutput.PROXQP_SOLVED and bool(np.all(np.isfinite(x)))
        name = status.name if ok or status != proxqp.QPSolverOutput.PROXQP_SOLVED \
            else "NON_FINITE"
        if not ok:
            self._qp = None            # rebuild next time: no warm start from a bad answer
        return x, name, int(qp.results.info.iter)

    def reset(self) -> None:
        super().reset()
        self._qp = None

    def __deepcopy__(self, memo: dict) -> DcmStepTimingQP:
        """A copy that plans on exactly as this one would (the walking loop's snapshots,
        :func:`pinwalk.gait.resume`). ProxSuite's QP does not deep-copy (its pickle drops the
        box constraints and the workspace; a copied one crashed in its next solve): the copy's
        QP is initialised on this one's init problem (the same equilibration), updated to its
        current constraint row and proximal parameters, with its settings and last solution —
        the state ``WARM_START_WITH_PREVIOUS_RESULT`` reads."""
        new = self.__class__.__new__(self.__class__)
        memo[id(self)] = new
        new.__dict__.update({k: copy.deepcopy(v, memo) for k, v in self.__dict__.items()
                             if k != "_qp"})
        new._qp = None
        src = self._qp
        if src is not None:
            new._solver(new._A_init)  # (a fresh QP, initialised as this one was)
            qp, info = new._qp, src.results.info
            qp.update(A=src.model.A, rho=info.rho, mu_eq=info.mu_eq, mu_in=info.mu_in)
            for name in ("eps_abs", "eps_rel", "max_iter", "verbose", "initial_guess",
                         "default_rho", "default_mu_eq", "default_mu_in"):
                setattr(qp.settings, name, getattr(src.settings, name))
            r = src.results
            qp.results.x[:], qp.results.y[:], qp.results.z[:] = r.x, r.y, r.z
        return new

    def _fallback(self, q0: float) -> tuple[float, float]:
        L = min(max(q0 * self.E_c - self.q_c, -self.L_max), self.L_max)
        return L, self.T_c

    # -- the law --------------------------------------------------------------------------
    def decide(self, p0: float, q0: float, L_prev: float = 0.0) -> StepDecision:
        """(L_i, T_i) from the QP of the module docstring (ProxSuite, warm-started)."""
        p0 = check_finite("p0", p0)
        q0 = check_finite("q0", q0)
        x, status, iters = self.solve(q0)
        info = {"qp_status": status, "qp_iter": iters}
        if status == "PROXQP_SOLVED":
            L = float(min(max(x[0], -self.L_max), self.L_max))     # solver-tolerance clip
            tau = float(min(max(x[1], self.tau_min), self.tau_max))
            T = math.log(tau) / self.omega
            b = q0 * tau - L
        else:
            L, T = self._fallback(q0)
            tau = math.exp(self.omega * T)
            b = q0 * tau - L
            info["fallback"] = True
        e = q0 - self.q_c
        alpha = (b - self.q_c) / e if e != 0.0 else 0.0
        saturated = (abs(L) >= self.L_max - 1e-9 or tau <= self.tau_min * (1 + 1e-9)
                     or tau >= self.tau_max * (1 - 1e-9))
        return StepDecision(L=L, T=T, p0=p0, q0=q0, alpha=alpha,
                            gains={"tau": tau, "b": b}, saturated=saturated,
                            feasible=abs(alpha) < 1.0, info=info)

    def decide_batch(self, p0: ArrayLike, q0: ArrayLike,
                     L_prev: ArrayLike = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The same QP solved in closed form for arrays of q_{i,0}: arrays (L_i, T_i).

        With b = q0 τ − L eliminated the cost is a strictly convex quadratic in (L, τ) on a box;
        its minimiser is the cheapest feasible one among the 9 face minimisers (interior, 4
        edges with one variable fixed at a bound, 4 corners).
        """
        q0 = np.asarray(q0, dtype=float)
        wL, wt, wb = self.w_L, self.w_tau, self.w_b
        Lc, Ec, qc = self.L_c, self.E_c, self.q_c
        Llo, Lhi, tlo, thi = -self.L_max, self.L_max, self.tau_min, self.tau_max
        # stationarity:  (wL + wb) L − wb q0 τ = wL Lc − wb qc
        #               −wb q0 L + (wt + wb q0²) τ = wt Ec + wb q0 qc
        a11 = wL + wb
        a12 = -wb * q0
        a22 = wt + wb * q0 * q0
        r1 = wL * Lc - wb * qc
        r2 = wt * Ec + wb * q0 * qc
        det = a11 * a22 - a12 * a12
        cand_L = [(a22 * r1 - a12 * r2) / det]
        cand_t = [(a11 * r2 - a12 * r1) / det]
        for Lb in (Llo, Lhi):                      # L on a bound, τ free
            cand_L.append(np.full(q0.shape, Lb))
            cand_t.append((r2 + wb * q0 * Lb) / a22)
        for tb in (tlo, thi):                      # τ on a bound, L free
            cand_L.append((r1 + wb * q0 * tb) / a11)
            cand_t.append(np.full(q0.shape, tb))
        for Lb in (Llo, Lhi):
            for tb in (tlo, thi):
                cand_L.append(np.full(q0.shape, Lb))
                cand_t.append(np.full(q0.shape, tb))
        Ls = np.stack(cand_L)
        ts = np.stack(cand_t)
        tol = 1e-12
        ok = (Ls >= Llo - tol) & (Ls <= Lhi + tol) & (ts >= tlo * (1 - tol)) & \
             (ts <= thi * (1 + tol))
        cost = wL * (Ls - Lc) ** 2 + wt * (ts - Ec) ** 2 + wb * (q0 * ts - Ls - qc) ** 2
        cost = np.where(ok, cost, np.inf)
        k = np.argmin(cost, axis=0)
        L = np.clip(np.take_along_axis(Ls, k[None], 0)[0], Llo, Lhi)
        tau = np.clip(np.take_along_axis(ts, k[None], 0)[0], tlo, thi)
        return L, np.log(tau) / self.omega
