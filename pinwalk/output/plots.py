"""Matplotlib figures in the thesis's style (headless, PNG).

* :func:`phase_plane` — Fig. 2-6 / 2-11 / 2-12: hyperbolic in-step paths p·q = k, the 45°
  touchdown transfer lines, a simple cycle highlighted, the admissible-cycle region shaded.
* :func:`walk_phase_plane` — the per-run phase plane of Ch. 3/4 (Figs. 3-1, 4-9, …).
* :func:`walk_discrete` — the per-step plots (L_i, T_i, p_{i,0}, q_{i,0}, V_avg, D_1, D_2,
  V̄_swing with the cycle values and limits).
* :func:`walk_continuous` — ẋ, ẍ, Δz (and y, θ, forces where the plant has them).
* :func:`robot_torques`, :func:`robot_contact_forces`, :func:`robot_momentum` — the multibody
  robot's joint torques, contact forces per heel/toe point, and ḣ_ref vs achieved + QP time.
* :func:`compare_phase_plane` — per-step (p_{i,0}, q_{i,0}) of several models on one figure.

Axes: horizontal = convergent component p, vertical = divergent component q (spec ch2 A14).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pinwalk.lipm.cycles import admissible_q_range, simple_cycle  # noqa: E402
from pinwalk.lipm.step import flow  # noqa: E402
from pinwalk.output.files import atomic_write  # noqa: E402
from pinwalk.params import Limits, WalkerParams  # noqa: E402

__all__ = ["phase_plane", "walk_phase_plane", "walk_discrete", "walk_continuous",
           "robot_torques", "robot_contact_forces", "robot_momentum", "compare_phase_plane",
           "save"]

CYCLE_COLOR = "#d62728"
PATH_COLOR = "#1f77b4"


def save(fig, path: str | Path) -> Path:
    """Write ``fig`` as PNG to ``path`` (atomically: a temporary file, then renamed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, bbox_inches="tight",
                                                   format="png"))
    finally:
        plt.close(fig)
    return path


def _pq_axes(ax, lim: float, title: str) -> None:
    """Square p–q axes of half-width ``lim`` [m] in the thesis's orientation, with a legend."""
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("convergent component p [m]")
    ax.set_ylabel("divergent component q [m]")
    ax.set_title(title)
    ax.legend(loc="lower left", fontsize=7)


def _hyperbolas(ax, omega: float, lim: float) -> None:
    """In-step streamlines p·q = k (2-13) with the time direction (2-12)."""
    P, Q = np.meshgrid(np.linspace(-lim, lim, 25), np.linspace(-lim, lim, 25))
    ax.streamplot(P, Q, -omega * P, omega * Q, color="0.8", density=0.9, linewidth=0.6,
                  arrowsize=0.7)
    ax.axhline(0, color="0.5", lw=0.6)
    ax.axvline(0, color="0.5", lw=0.6)


def _cycle_path(ax, p_c: float, q_c: float, L_c: float, T_c: float, omega: float,
                label: str | None = "desired cycle") -> None:
    t = np.linspace(0.0, T_c, 100)
    p, q = flow(p_c, q_c, t, omega)
    ax.plot(p, q, color=CYCLE_COLOR, lw=3.0, alpha=0.45, label=label)
    ax.plot([p[-1], p[-1] - L_c], [q[-1], q[-1] - L_c], color=CYCLE_COLOR, lw=1.5, ls="--",
            alpha=0.6)
    ax.plot([p_c], [q_c], "o", color=CYCLE_COLOR, ms=5)


def phase_plane(cycles: list[tuple[float, float]] | None = None,
                walker: WalkerParams | None = None, limits: Limits | None = None,
                lim: float = 1.2, title: str | None = None):
    """Phase plane of the SWM (thesis Figs. 2-6, 2-11, 2-12(b)).

    Args:
        cycles: list of (L_c, T_c) simple cycles to highlight (default: the thesis cycle).
        walker, limits: for ω and the admissible-cycle region (2-25)–(2-27).
        lim: half-width of the plotted square [m].
    Returns:
        the matplotlib Figure.
    """
    walker = walker or WalkerParams()
    limits = limits or Limits()
    w = walker.omega
    cycles = cycles or [(0.5, 0.4)]
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    _hyperbolas(ax, w, lim)
    p = np.linspace(-lim, -1e-6, 400)
    lo, hi = admissible_q_range(p, w, limits)
    ok = hi > lo
    ax.fill_between(p, np.where(ok, lo, np.nan), np.where(ok, hi, np.nan), color="#2ca02c",
                    alpha=0.15, label="admissible forward cycles (2-25)–(2-27)")
    ax.fill_between(-p, np.where(ok, -hi, np.nan), np.where(ok, -lo, np.nan), color="#9467bd",
                    alpha=0.15, label="admissible backward cycles")
    for k, (L, T) in enumerate(cycles):
        pc, qc = (float(v) for v in simple_cycle(L, T, w))
        _cycle_path(ax, pc, qc, L, T, w,
                    label=f"cycle L={L:g} m, T={T:g} s" if k < 6 else None)
    _pq_axes(ax, lim, title or f"SWM phase plane (ω = {w:.4g} 1/s)")
    return fig


def walk_phase_plane(result, title: str | None = None):
    """Phase plane of one walk: in-step paths (logged p, q), transfer lines at touchdown,
    first and last initial points, the last step and the desired cycle highlighted."""
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    sig = result.signals
    pq0 = result.initial_states()
    lim = max(1.0, float(np.nanmax(np.abs(pq0))) * 1.2 if len(pq0) else 1.0)
    if sig and len(sig.get("p", [])):
        lim = max(lim, float(np.nanpercentile(np.abs(np.r_[sig["p"], sig["q"]]), 99)) * 1.1)
    lim = min(lim, 3.0)
    _hyperbolas(ax, result.omega, lim)
    _cycle_path(ax, result.p_c, result.q_c, result.L_c, result.T_c, result.omega)
    if sig and len(sig.get("p", [])):
        steps = sig["step"]
        for i in np.unique(steps):
            m = steps == i
            ax.plot(sig["p"][m], sig["q"][m], color=PATH_COLOR, lw=1.0)
    for a, b in zip(result.steps[:-1], result.steps[1:], strict=False):
        if a.complete:
            pe, qe = a.p0, a.q0
            if sig and len(sig.get("p", [])):
                m = np.nonzero(sig["step"] == a.i)[0]
                pe, qe = sig["p"][m[-1]], sig["q"][m[-1]]
            ax.plot([pe, b.p0], [qe, b.q0], color="0.3", lw=0.8, ls=":")
    if len(pq0):
        ax.plot(*pq0[0], "s", color="k", ms=6, label="first step initial point")
        ax.plot(*pq0[-1], "*", color="#ff7f0e", ms=10, label="after the last step")
    _pq_axes(ax, lim, title or f"{result.plant} / {result.stabilizer}")
    return fig


def walk_discrete(result, limits: Limits | None = None, title: str | None = None):
    """Per-step plots (thesis Figs. 3-3, 3-6, …, 4-11): L, T, p_{i,0}, q_{i,0}, V, D_1, D_2."""
    limits = limits or Limits()
    st = result.completed_steps
    i = np.array([s.i for s in st])
    g = (lambda k: np.array([getattr(s, k) for s in st], dtype=float))
    fig, axs = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
    ax = axs[0, 0]
    ax.plot(i, g("L"), "o-", label="L_i")
    ax.axhline(result.L_c, color=CYCLE_COLOR, lw=1.5, alpha=0.6, label="L_c")
    ax.axhline(limits.L_max, color="k", lw=2.5, label="±L_max")
    ax.axhline(-limits.L_max, color="k", lw=2.5)
    ax.set_ylabel("L_i [m]")
    ax.legend(fontsize=7)
    ax = axs[0, 1]
    ax.plot(i, g("T"), "o-", label="T_i")
    ax.plot(i, [limits.T_min(L) for L in g("L")], "k-", lw=2.5, label="T_min(L_i)")
    ax.axhline(result.T_c, color=CYCLE_COLOR, lw=1.5, alpha=0.6, label="T_c")
    ax.set_ylabel("T_i [s]")
    ax.legend(fontsize=7)
    ax = axs[1, 0]
    pq0 = result.initial_states()
    k0 = np.array([s.i for s in result.steps])
    ax.plot(k0, pq0[:, 0], "o-", label="p_{i,0}")
    ax.plot(i + 1, g("p_star"), "x", color="0.4", label="p*_i (3-2)")
    ax.axhline(result.p_c, color=CYCLE_COLOR, lw=1.5, alpha=0.6, label="p_c")
    ax.set_ylabel("p [m]")
    ax.legend(fontsize=7)
    ax = axs[1, 1]
    ax.plot(k0, pq0[:, 1], "o-", label="q_{i,0}")
    ax.axhline(result.q_c, color=CYCLE_COLOR, lw=1.5, alpha=0.6, label="q_c")
    ax.set_ylabel("q [m]")
    ax.legend(fontsize=7)
    ax = axs[2, 0]
    ax.plot(i, g("V_swing"), "o-", label="V̄_swing (3-40)")
    ax.plot(i, g("V_avg"), "s-", label="V_avg (3-17)")
    ax.axhline(limits.V_max, color="k", lw=2.5, label="V_max")
    ax.axhline(result.L_c / result.T_c, color=CYCLE_COLOR, lw=1.5, alpha=0.6, label="V_c")
    ax.set_ylabel("speed [m/s]")
    ax.set_xlabel("step i")
    ax.legend(fontsize=7)
    ax = axs[2, 1]
    ax.plot(i, g("D1"), "o-", label="D_{i,1} (3-38)")
    ax.plot(i, g("D2"), "s-", label="D_{i,2} (3-39)")
    for sgn in (1, -1):
        ax.axhline(sgn * limits.L_max / 2, color="k", lw=2.5)
    ax.set_ylabel("D [m]")
    ax.set_xlabel("step i")
    ax.legend(fontsize=7)
    if result.push and result.push.ratio > 0:
        for a in axs.flat:
            a.axvline(result.push.step, color="#ff7f0e", lw=1, ls="--")
    fig.suptitle(title or f"{result.plant} / {result.stabilizer}: per-step quantities")
    fig.tight_layout()
    return fig


def walk_continuous(result, title: str | None = None):
    """Continuous signals (thesis Figs. 3-2, 3-17, 4-10): ẋ, ẍ, Δz and, where present,
    y, θ, the control forces and μ_required."""
    s = result.signals
    panels = [("xd", "ẋ [m/s]"), ("xdd", "ẍ [m/s²]"), ("dz", "Δz [m]")]
    for k, lab in (("y", "y [m]"), ("theta", "θ [rad]"), ("F_x", "F_x [N]"),
                   ("F_y", "F_y [N]"), ("T_z", "T_z [N·m]"), ("mu_required", "μ_required")):
        vals = np.asarray(s.get(k, []), dtype=float)
        vals = vals[np.isfinite(vals)]
        if len(vals) and np.std(vals) > 0:
            panels.append((k, lab))
    n = len(panels)
    rows = math.ceil(n / 2)
    fig, axs = plt.subplots(rows, 2, figsize=(10, 2.2 * rows), sharex=True, squeeze=False)
    for ax, (k, lab) in zip(axs.flat, panels, strict=False):
        ax.plot(s["t"], s[k], lw=0.9)
        ax.set_ylabel(lab)
        if "push" in s and np.any(s["push"]):
            tp = s["t"][np.asarray(s["push"], dtype=bool)]
            ax.axvspan(tp[0], tp[-1], color="#ff7f0e", alpha=0.3)
    for ax in axs.flat[n:]:
        ax.set_visible(False)
    for ax in axs[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title or f"{result.plant} / {result.stabilizer}: continuous signals")
    fig.tight_layout()
    return fig


def _push_span(ax, s) -> None:
    if "push" in s and np.any(s["push"]):
        tp = s["t"][np.asarray(s["push"], dtype=bool)]
        ax.axvspan(tp[0], tp[-1], color="#ff7f0e", alpha=0.3)


def robot_torques(result, joint_names, tau_max=None, title: str | None = None):
    """Joint torques τ [N·m] of the multibody robot, one panel per leg, limits dashed.

    Args:
        result: a robot walk (signal ``tau`` (N, 6) in ``joint_names`` order).
        joint_names: actuated joint names, e.g. ``left_hip`` … ``right_ankle``.
        tau_max: torque limits [N·m] (6,), drawn as ± dashed lines.
    """
    s = result.signals
    tau = np.asarray(s["tau"], dtype=float)
    sides = sorted({n.split("_")[0] for n in joint_names})
    fig, axs = plt.subplots(len(sides), 1, figsize=(10, 2.6 * len(sides)), sharex=True,
                            squeeze=False)
    for ax, side in zip(axs[:, 0], sides, strict=True):
        for j, name in enumerate(joint_names):
            if not name.startswith(side + "_"):
                continue
            (ln,) = ax.plot(s["t"], tau[:, j], lw=0.9, label=name)
            if tau_max is not None:
                for sgn in (1, -1):
                    ax.axhline(sgn * float(tau_max[j]), color=ln.get_color(), lw=0.8, ls="--")
        ax.set_ylabel(f"{side} τ [N·m]")
        ax.legend(fontsize=7, loc="upper right")
        _push_span(ax, s)
    axs[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title or f"{result.plant} / {result.stabilizer}: joint torques")
    fig.tight_layout()
    return fig


def robot_contact_forces(result, point_names, title: str | None = None):
    """Contact forces per heel/toe point [N]: normal f_z and tangential f_x (signal
    ``contact_forces`` (N, n_points, 2) = (f_x, f_z) in ``point_names`` order)."""
    s = result.signals
    f = np.asarray(s["contact_forces"], dtype=float)
    n = len(point_names)
    rows = math.ceil(n / 2)
    fig, axs = plt.subplots(rows, 2, figsize=(10, 2.6 * rows), sharex=True, squeeze=False)
    for k, (ax, name) in enumerate(zip(axs.flat, point_names, strict=False)):
        ax.plot(s["t"], f[:, k, 1], lw=0.9, label="normal f_z")
        ax.plot(s["t"], f[:, k, 0], lw=0.9, label="tangential f_x")
        ax.set_ylabel(f"{name} [N]")
        ax.legend(fontsize=7, loc="upper right")
        _push_span(ax, s)
    for ax in axs[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title or f"{result.plant} / {result.stabilizer}: contact forces per point")
    fig.tight_layout()
    return fig


def robot_momentum(result, title: str | None = None):
    """Centroidal momentum rate: ḣ_ref (the stabilizer's, (3-34)) vs the QP's achieved
    A_G v̇ + Ȧ_G v, for (x [N], z [N], pitch [N·m]), and the QP solve time [µs]."""
    s = result.signals
    ref = np.asarray(s["hdot_ref"], dtype=float)
    ach = np.asarray(s["hdot_achieved"], dtype=float)
    labels = ("ḣ_x [N]", "ḣ_z [N]", "k̇_pitch [N·m]")
    fig, axs = plt.subplots(4, 1, figsize=(10, 8), sharex=True)
    for j, ax in enumerate(axs[:3]):
        ax.plot(s["t"], ref[:, j], lw=1.2, label="reference")
        ax.plot(s["t"], ach[:, j], lw=0.8, ls="--", label="achieved (QP)")
        ax.set_ylabel(labels[j])
        ax.legend(fontsize=7, loc="upper right")
        _push_span(ax, s)
    axs[3].plot(s["t"], s["qp_solve_us"], lw=0.6, color="0.3")
    axs[3].set_ylabel("QP solve [µs]")
    axs[3].set_xlabel("t [s]")
    fig.suptitle(title or f"{result.plant} / {result.stabilizer}: momentum rate and QP")
    fig.tight_layout()
    return fig


def compare_phase_plane(results: dict, title: str | None = None):
    """Per-step initial points (p_{i,0}, q_{i,0}) of several walks (one per model) on one
    phase plane, joined in step order, with the desired cycle of the first."""
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    first = next(iter(results.values()))
    pts = np.vstack([r.initial_states() for r in results.values()])
    lim = min(3.0, max(1.0, float(np.nanmax(np.abs(pts))) * 1.2))
    _hyperbolas(ax, first.omega, lim)
    _cycle_path(ax, first.p_c, first.q_c, first.L_c, first.T_c, first.omega)
    markers = "osD^v<>"
    for k, (name, r) in enumerate(results.items()):
        pq = r.initial_states()
        lab = name + (f" (fell at step {r.fall_step})" if r.fell else
                      f" (numerical failure at step {r.fall_step})" if r.numerical_failure
                      else "")
        ax.plot(pq[:, 0], pq[:, 1], marker=markers[k % len(markers)], ms=max(8 - 2 * k, 3),
                lw=1.6 - 0.3 * k, ls=("-", "--", ":", "-.")[k % 4], label=lab)
    _pq_axes(ax, lim, title or f"per-step (p, q) under {first.stabilizer}")
    return fig
