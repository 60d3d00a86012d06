"""Analytic N-step capturability of the LIPM and the largest capturable push impulse.

Reference: T. Koolen, T. de Boer, J. Rebula, A. Goswami, J. Pratt, "Capturability-based analysis
and control of legged locomotion, Part 1: Theory and application to three simple gait models",
IJRR 31(9), 2012 (§5, the 3D-LIPM with point foot / finite foot). Carried onto the thesis's SWM.

Model (derived here for the SWM, thesis (2-8), (2-15)). The instantaneous capture point (ICP) is
``ξ = x + ẋ/ω``; relative to the stance-foot centre z_i it is the divergent component,
``ξ − z_i = q`` (2-15). With the CoP at ``z = z_i + Δz`` and a horizontal push force F:

    ξ̇ = ω (ξ − z) + F/(M ω).                                                        (C-1)

A walker *N-step capturable* can come to rest in N steps or fewer. Its limits: the CoP stays on
the foot, ``−r⁻ ≤ Δz ≤ r⁺`` (r = 0: point foot); step length ``|L| ≤ l_max``; a step lasts at
least ``Δt_s`` (Koolen) — or, for the thesis's walker, ``T ≥ T_min(L) = |L|/V_max + T_0`` (2-27).

Capture offsets (Koolen's d_N, forward side; the backward side mirrors with r⁻). Let ``d`` be the
ICP offset from the stance-foot centre at the start of a step. Holding the CoP at the foot edge
r (the best one can do), ``ξ − z_i − r`` grows as ``e^{ωt}``; stepping after ``Δt`` by ``L`` gives
the new offset ``r + (d − r) e^{ωΔt} − L``. Requiring it to be (N−1)-step capturable:

    d_0 = r,     d_N = r + max_L e^{−ωΔt(L)} (L + d_{N−1} − r).                      (C-2)

* Independent limits (Koolen's setting, Δt(L) = Δt_s, best L = l_max), with b = e^{−ωΔt_s}:

      d_N = r + l_max Σ_{k=1}^{N} b^k = r + l_max b (1 − b^N)/(1 − b),
      d_∞ = r + l_max b/(1 − b) = r + l_max/(e^{ωΔt_s} − 1).                          (C-3)

  (The sum starts at k = 1: the first step can only land after Δt_s, so even the first step's
  reach l_max is discounted by b. This is Koolen's d_N written with u_N = d_N − r; r enters
  once, because every step can use the edge of its own foot.)
* Coupled limit of the thesis, Δt(L) = |L|/V_max + T_0: the maximiser of e^{−ωΔt(L)}(L + u) is
  ``L* = clip(V_max/ω − u, 0, l_max)`` (set the derivative to zero), so (C-2) is explicit;
  d_∞ is its fixed point, iterated to convergence. With the thesis's numbers and r = 0 the
  constant-step fixed point L = L_max gives L_max/(e^{ωT_min(L_max)} − 1) = 0.4815 m, which is
  S4's controllable region (3-32); the coupled optimum (shorter, quicker steps) is larger.

Mid-step, after a push. At local time ``t_0`` of a step that began at t = 0, the first step can
land only after ``τ_0(L) = max(0, Δt(L) − t_0)`` more seconds, so with ICP offset ``a`` the
walker is N-step capturable (N ≥ 1) iff

    a ≤ r + max_L e^{−ωτ_0(L)} (L + d_{N−1} − r)        (and mirrored for a < 0).       (C-4)

A rectangular push of impulse J [N·s] over [t_0, t_0 + d] is handled exactly by anticipating it:
``ξ̃ = ξ + ∫_t^∞ F(s)/(Mω) e^{−ω(s−t)} ds`` obeys the undisturbed (C-1) and equals ξ once the push
is over, so the post-push capturability is the undisturbed question for

    a = q(t_0) + β J,     β = (1 − e^{−ωd})/(M ω² d)   [m/(N·s)],   β → 1/(Mω) as d → 0.  (C-5)

Hence the largest capturable forward / backward impulses (:func:`capturable_impulse_range`):
``J_fwd = (a_max − q(t_0))/β``, ``J_back = (−a_min − q(t_0))/β`` with a_max, a_min of (C-4).

Any walker obeying these limits that returns to a capturable gait (the forward cycle is one)
from a pushed state was capturable there, so (C-4) with N = ∞ bounds every push-recovery map.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from pinwalk.errors import check_range

__all__ = ["capture_offsets_koolen", "capture_offsets", "capture_offset_inf",
           "capturable_offset_range", "impulse_gain", "capturable_impulse_range"]

#: N meaning "infinitely many steps"
INF = math.inf


def capture_offsets_koolen(n_max: int, omega: float, l_max: float, dt_s: float,
                           r: float = 0.0) -> np.ndarray:
    """Koolen's capture offsets d_0 … d_{n_max} with independent limits, (C-3) [m].

    Args:
        n_max: largest N. omega: √(g/h) [1/s]. l_max: max step length [m].
        dt_s: minimum step time [s]. r: foot half-length (CoP reach) [m]; 0 = point foot.
    """
    b = math.exp(-omega * dt_s)
    n = np.arange(n_max + 1, dtype=float)
    return r + l_max * b * (1.0 - b**n) / (1.0 - b)


def _best_gain(u: float, omega: float, l_max: float, V_max: float, T_0: float,
               elapsed: float = 0.0) -> float:
    """max over 0 ≤ L ≤ l_max of e^{−ω max(0, T_min(L) − elapsed)} (L + u), T_min of (2-27)."""
    # the unconstrained maximiser of e^{−ωL/V}(L + u) is L* = V/ω − u; with the wait clipped at
    # zero the objective is L + u (increasing) for T_min(L) ≤ elapsed, so check the kink too
    cands = {0.0, l_max, min(max(V_max / omega - u, 0.0), l_max)}
    kink = (elapsed - T_0) * V_max
    if 0.0 < kink < l_max:
        cands.add(kink)
    best = -math.inf
    for L in cands:
        wait = max(0.0, L / V_max + T_0 - elapsed)
        best = max(best, math.exp(-omega * wait) * (L + u))
    return best


def capture_offsets(n_max: int, omega: float, l_max: float, V_max: float, T_0: float,
                    r: float = 0.0) -> np.ndarray:
    """Capture offsets d_0 … d_{n_max} for the thesis walker, T ≥ |L|/V_max + T_0, (C-2) [m]."""
    u = [0.0]
    for _ in range(n_max):
        u.append(_best_gain(u[-1], omega, l_max, V_max, T_0))
    return r + np.asarray(u)


def capture_offset_inf(omega: float, l_max: float, V_max: float, T_0: float,
                       r: float = 0.0, tol: float = 1e-13) -> float:
    """d_∞, the fixed point of (C-2) for the thesis walker [m]."""
    u = 0.0
    for _ in range(100000):
        u_new = _best_gain(u, omega, l_max, V_max, T_0)
        if abs(u_new - u) <= tol:
            return r + u_new
        u = u_new
    return r + u  # pragma: no cover - the map is a contraction near its fixed point


def capturable_offset_range(n_steps: float, t0: float, omega: float, l_max: float,
                            V_max: float, T_0: float, r_fwd: float = 0.0,
                            r_back: float = 0.0) -> tuple[float, float]:
    """Interval (a_min, a_max) of ICP offsets a = ξ − z_i at local time ``t0`` from which the
    walker is ``n_steps``-step capturable, (C-4) [m]. ``n_steps`` may be ``math.inf``.

    Args:
        t0: time since the touchdown that started the current step [s].
        r_fwd, r_back: CoP reach toward the toe / the heel [m] (≥ 0).
    """
    check_range("t0", t0, 0.0, 1e3, unit="s")
    if n_steps == 0:
        return -r_back, r_fwd
    out = []
    for r in (r_fwd, r_back):
        if math.isinf(n_steps):
            u_prev = capture_offset_inf(omega, l_max, V_max, T_0) if n_steps > 1 else 0.0
        else:
            u_prev = float(capture_offsets(int(n_steps) - 1, omega, l_max, V_max, T_0)[-1])
        out.append(r + _best_gain(u_prev, omega, l_max, V_max, T_0, elapsed=t0))
    return -out[1], out[0]


def impulse_gain(omega: float, mass_kg: float, duration_s: float) -> float:
    """β of (C-5): the anticipated ICP shift per N·s of a rectangular push [m/(N·s)]."""
    if duration_s <= 0.0:
        return 1.0 / (mass_kg * omega)
    x = omega * duration_s
    return -math.expm1(-x) / (mass_kg * omega * x)


def capturable_impulse_range(q_t0: ArrayLike, t0: ArrayLike, n_steps: float, omega: float,
                             mass_kg: float, duration_s: float, l_max: float, V_max: float,
                             T_0: float, r_fwd: float = 0.0,
                             r_back: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Largest N-step capturable backward and forward horizontal impulses, (C-4)/(C-5) [N·s].

    Args:
        q_t0: divergent component (ICP offset from the stance-foot centre) just before the push
            starts [m]. t0: push start, local time in the step [s] (broadcast together).
        n_steps: N (0, 1, 2, …, or ``math.inf``). omega, mass_kg: ω [1/s], M [kg].
        duration_s: push duration d [s]. l_max, V_max, T_0: step limits of (2-26)/(2-27).
        r_fwd, r_back: CoP reach [m] (0 for a stepping stabilizer with Δz = 0).

    Returns:
        (J_back, J_fwd): impulses J with J_back ≤ J ≤ J_fwd are capturable (J_back ≤ 0 when the
        unpushed state is capturable).
    """
    q_t0, t0 = np.broadcast_arrays(np.asarray(q_t0, float), np.asarray(t0, float))
    beta = impulse_gain(omega, mass_kg, duration_s)
    lo = np.empty(q_t0.shape)
    hi = np.empty(q_t0.shape)
    cache: dict[float, tuple[float, float]] = {}
    for idx in np.ndindex(q_t0.shape):
        t = float(t0[idx])
        if t not in cache:
            cache[t] = capturable_offset_range(n_steps, t, omega, l_max, V_max, T_0, r_fwd,
                                               r_back)
        a_min, a_max = cache[t]
        lo[idx] = (a_min - q_t0[idx]) / beta
        hi[idx] = (a_max - q_t0[idx]) / beta
    return lo, hi
