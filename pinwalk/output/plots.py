"""Matplotlib figures in the thesis's style (headless, PNG).

* :func:`phase_plane` — Fig. 2-6 / 2-11 / 2-12: hyperbolic in-step paths p·q = k, the 45°
  touchdown transfer lines, a simple cycle highlighted, the admissible-cycle region shaded.
* :func:`walk_phase_plane` — the per-run phase plane of Ch. 3/4 (Figs. 3-1, 4-9, …).
* :func:`walk_discrete` — the per-step plots (L_i, T_i, p_{i,0}, q_{i,0}, V_avg, D_1, D_2,
  V̄_swing with the cycle values and limits).
* :func:`walk_continuous` — ẋ, ẍ, Δz and, where the plant has them, the CoM height, the torso
  pitch, the angular momentum, the CoP in the stance foot, the control forces.
* :func:`robot_torques`, :func:`robot_contact_forces`, :func:`robot_momentum` — the multibody
  robot's joint torques, contact forces (normal per heel/toe point, tangential per foot, the
  friction used per foot), and ḣ_ref vs achieved + QP time.
* :func:`compare_phase_plane` — per-step (p_{i,0}, q_{i,0}) of several models on one figure.

Conventions every figure keeps (``tests/test_plots.py`` checks them): every drawn line is in a
legend; the push is marked on every time axis (a shaded span) and every step axis (a line),
and is in the legend; axes fit the data (a limit line far from the data is named in the legend
as off scale instead of squashing the data); no panel without data (a constant or missing
signal is named in the figure's footnote instead); units in brackets; the world frame is
x forward, z up (the thesis's height y is drawn as z). Signals with impact spikes (contact
forces, momentum rates) are scaled to the signal without its spikes (a 15 ms running median)
and the clipped samples are drawn as triangles on the axis edge, their extreme value in the
legend.

Axes of the phase planes: horizontal = convergent component p, vertical = divergent component
q (spec ch2 A14).
"""

from __future__ import annotations

import contextlib
import functools
import io
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.text as _mtext  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import RendererAgg  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from scipy.ndimage import median_filter  # noqa: E402

from pinwalk.lipm.cycles import admissible_q_range, simple_cycle  # noqa: E402
from pinwalk.lipm.step import flow  # noqa: E402
from pinwalk.output.files import atomic_write  # noqa: E402
from pinwalk.params import Limits, WalkerParams  # noqa: E402

__all__ = ["phase_plane", "walk_phase_plane", "walk_discrete", "walk_continuous",
           "robot_torques", "robot_contact_forces", "robot_momentum", "compare_phase_plane",
           "robust_limits", "save", "shared_text_metrics", "warm_up", "DPI"]

CYCLE_COLOR = "#d62728"
PATH_COLOR = "#1f77b4"
PUSH_COLOR = "#ff7f0e"
#: a spike shorter than this does not set a robust axis scale [s]
SPIKE_WINDOW_S = 0.015
#: a legend beside its panel (dense panels: the data stay uncovered)
_OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1.005, 1.0), "borderaxespad": 0.0}
#: contact-normal force above which a foot counts as loaded (friction use drawn) [N]
LOADED_N = 20.0


def save(fig, path: str | Path) -> Path:
    """Write ``fig`` as PNG to ``path`` (atomically: a temporary file, then renamed), at
    :data:`DPI`.

    zlib level 1 instead of PIL's 6: the main job's six PNGs take 0.1–0.25 s less CPU
    (of ~2.8 s for their savefig calls) for 7 % more bytes (1.32 MB instead of 1.24)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=DPI, bbox_inches="tight",
                                                   format="png",
                                                   pil_kwargs={"compress_level": 1}))
    finally:
        plt.close(fig)
    return path


#: the resolution the figures are made and saved at [dots per inch]. Made at the resolution
#: they are saved at, a figure's layout (``tight_layout``) and its saving measure every text
#: at one size, so Matplotlib's text and mathtext caches (keyed by the resolution) serve
#: both: the main job's six figures took 3–7 % less CPU than made at 100 and saved at 120
#: (issue 18, interleaved runs), the same layout up to sub-pixel text extents.
DPI = 120


def _subplots(*args, **kw):
    """``plt.subplots`` at :data:`DPI`."""
    return plt.subplots(*args, dpi=DPI, **kw)


_ORIGINAL_TEXT_METRICS = getattr(_mtext, "_get_text_metrics_with_cache", None)


@functools.lru_cache(16)
def _agg_renderer(dpi: float) -> RendererAgg:
    return RendererAgg(1, 1, dpi)


@functools.lru_cache(16384)
def _agg_text_metrics(text, fontprop, ismath, dpi: float):
    return _agg_renderer(dpi).get_text_width_height_descent(text, fontprop, ismath)


def _shared_text_metrics(renderer, text, fontprop, ismath, dpi):
    # an Agg renderer's text metrics depend on the text, the font and the resolution only
    # (RendererAgg.get_text_width_height_descent: FreeType at renderer.dpi), not on the
    # renderer instance that Matplotlib's own cache is keyed by
    if type(renderer) is RendererAgg:
        return _agg_text_metrics(text, fontprop.copy(), ismath, renderer.dpi)
    return _ORIGINAL_TEXT_METRICS(renderer, text, fontprop, ismath, dpi)


def warm_up() -> None:
    """Draw (and discard) a small figure with what every figure has - ticks, a legend, a
    title, a footnote, mathtext - so that a process's first-use costs (the font files, the
    mathtext parser, the Agg renderer) are paid before its first real figure: in a figure
    worker while the walk runs, and once before it forks (its forks inherit them)."""
    fig, ax = _subplots(figsize=(3, 2))
    ax.plot([0.0, 1.0], [0.0, 1.0], label=r"$\dot h_{ref}$ [N·m]")
    ax.set_title("warm-up", fontsize=8, loc="left")
    ax.set_xlabel("t [s]")
    _legend(ax, **_OUTSIDE)
    fig.text(0.01, 0.002, "note", fontsize=7)
    with shared_text_metrics():
        fig.savefig(io.BytesIO(), dpi=DPI, bbox_inches="tight", format="png")
    plt.close(fig)


@contextlib.contextmanager
def shared_text_metrics():
    """While active, Agg text metrics are cached across renderers (process-wide, by text,
    font, math mode and resolution) instead of per renderer instance.

    A figure saved with ``bbox_inches="tight"`` is measured by three renderers (its layout,
    the tight-box pass, the saved drawing) and every figure by new ones, so Matplotlib 3.11's
    per-renderer cache measured each label anew — with the text shaping of 3.11
    (``FT2Font.set_text``) at ~0.3–0.8 ms a string. The metrics are the same numbers, so the
    PNG bytes are the same (``tests/test_plots.py``); with :data:`DPI` the main job's six
    figures took 10–23 % less CPU than before (issue 18). Without Matplotlib's private
    ``text._get_text_metrics_with_cache`` (another version) this does nothing. Not
    re-entrant across threads: figures are drawn in one thread per process here."""
    if _ORIGINAL_TEXT_METRICS is None:  # pragma: no cover - another Matplotlib
        yield
        return
    _mtext._get_text_metrics_with_cache = _shared_text_metrics
    try:
        yield
    finally:
        _mtext._get_text_metrics_with_cache = _ORIGINAL_TEXT_METRICS


# ---------------------------------------------------------------------------------- helpers
def _legend(ax, **kw) -> None:
    kw.setdefault("fontsize", 7)
    ax.legend(**kw)


def _shares(artist, label: str):
    """Mark ``artist`` as drawn under the legend entry ``label`` of another artist (its own
    label stays out of the legend); ``tests/test_plots.py`` accepts such an artist."""
    artist.set_label("_" + label)
    artist.set_gid("legend:" + label)
    return artist


def _push_interval(result) -> tuple[float, float] | None:
    """[t_on, t_off] of the push [s] from the log (the ticks it acted on), or None."""
    s = result.signals
    if not s or "push" not in s or not np.any(s["push"]):
        return None
    t = np.asarray(s["t"], dtype=float)
    on = np.flatnonzero(np.asarray(s["push"], dtype=bool))
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return float(t[on[0]]) - dt, float(t[on[-1]])


def _push_label(result) -> str:
    p = result.push
    f = math.hypot(p.force_x_N, p.force_z_N)
    return f"push (step {p.step}, {p.duration_s:g} s, {f:.0f} N)"


def _mark_push_time(ax, result) -> None:
    """The push as a shaded span on a time axis, in the legend."""
    iv = _push_interval(result)
    if iv is not None:
        ax.axvspan(iv[0], iv[1], color=PUSH_COLOR, alpha=0.3, label=_push_label(result))


def _mark_push_step(ax, result) -> None:
    """The push as a vertical line at its step on a step axis, in the legend."""
    if result.push and result.push.ratio > 0:
        ax.axvline(result.push.step, color=PUSH_COLOR, lw=1.2, ls="--",
                   label=_push_label(result))


def _fit_ylim(ax, data, lines: dict[str, list[float]] | None = None, pad: float = 0.08):
    """Y limits that fit ``data``; a limit line (name -> values) is drawn if including it
    keeps the data on at least half the axis, else named in the legend as off scale."""
    d = np.asarray(data, dtype=float).ravel()
    d = d[np.isfinite(d)]
    if not len(d):
        return
    lo, hi = float(d.min()), float(d.max())
    span = max(hi - lo, 1e-3 * max(1.0, abs(hi)), 1e-9)
    for name, values in (lines or {}).items():
        shown = []
        for v in values:
            if min(lo, v) >= lo - span and max(hi, v) <= hi + span:
                shown.append(v)
        kept = [v for v in values if v in shown]
        off = [v for v in values if v not in shown]
        for k, v in enumerate(kept):
            ln = ax.axhline(v, color="k", lw=2.0, label=name)
            if k:
                _shares(ln, name)
        if kept:
            lo, hi = min(lo, *kept), max(hi, *kept)
        if off:
            ax.plot([], [], color="k", lw=2.0, ls=":",
                    label=f"{name} = {', '.join(f'{v:g}' for v in off)} (off scale)")
    span = max(hi - lo, 1e-3 * max(1.0, abs(hi)), 1e-9)
    ax.set_ylim(lo - pad * span, hi + pad * span)


def _running_median(y: np.ndarray, n: int) -> np.ndarray:
    """Centred running median over n samples (edges: the signal mirrored about its end
    sample, so that a spike in the last or first tick — a walk that ends at a touchdown —
    counts once, as anywhere else, not repeated over half the window); a NaN sample takes the
    previous finite value, leading NaNs the first finite one."""
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(y)
    if not ok.any():
        return y.copy()
    if not ok.all():
        idx = np.where(ok, np.arange(len(y)), 0)
        np.maximum.accumulate(idx, out=idx)
        first = int(np.argmax(ok))
        y = y[idx]
        y[:first] = y[first]
    if n <= 1 or len(y) < n:
        return y
    return median_filter(y, size=n, mode="mirror")


def robust_limits(t, ys, window_s: float = SPIKE_WINDOW_S, pad: float = 0.12
                  ) -> tuple[float, float]:
    """Y limits of the signals ``ys`` (each (N,) over ``t`` [s]) without their short spikes:
    the range of their running median over ``window_s`` (a spike shorter than half the
    window, e.g. a 1–3 ms impact, does not move it), padded by ``pad`` of the span."""
    t = np.asarray(t, dtype=float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    n = max(3, int(round(window_s / max(dt, 1e-9))) | 1)
    lo, hi = math.inf, -math.inf
    for y in ys:
        y = np.asarray(y, dtype=float)
        m = _running_median(y, n)
        m = m[np.isfinite(m)]
        if len(m):
            lo, hi = min(lo, float(m.min())), max(hi, float(m.max()))
    if not math.isfinite(lo):
        return -1.0, 1.0
    span = max(hi - lo, 1e-6 * max(1.0, abs(hi), abs(lo)), 1e-9)
    return lo - pad * span, hi + pad * span


def _clip_markers(ax, t, ys, lims, unit: str, color: str = "k") -> None:
    """Samples of ``ys`` beyond ``lims``: triangles on the axis edge, their number and the
    extreme in the legend (one entry for the panel, its triangle pointing to the extreme's
    side); no entry if every sample is inside."""
    lo, hi = lims
    t = np.asarray(t, dtype=float)
    worst, tw, n_out, marks = 0.0, math.nan, 0, []
    for y in ys:
        y = np.asarray(y, dtype=float)
        up, dn = y > hi, y < lo
        n_out += int(up.sum() + dn.sum())
        if up.any():
            marks += ax.plot(t[up], np.full(up.sum(), hi), "^", color=color, ms=3.5,
                             clip_on=False)
        if dn.any():
            marks += ax.plot(t[dn], np.full(dn.sum(), lo), "v", color=color, ms=3.5,
                             clip_on=False)
        out = up | dn
        if out.any():
            k = int(np.argmax(np.where(out, np.abs(y), -np.inf)))
            if abs(y[k]) > abs(worst):
                worst, tw = float(y[k]), float(t[k])
    if n_out:
        label = (f"{n_out} samples off scale (spikes < {1e3 * SPIKE_WINDOW_S / 2:g} ms); "
                 f"extreme {_si(worst, unit)} at t = {tw:.2f} s")
        ax.plot([], [], "^" if worst > 0 else "v", color=color, ms=3.5, label=label)
        for m in marks:
            _shares(m, label)


def _si(v: float, unit: str) -> str:
    return f"{v / 1e3:+.3g} k{unit}" if abs(v) >= 1e4 else f"{v:+.4g} {unit}"


def _footnote(fig, text: str) -> None:
    if text:
        fig.text(0.01, 0.002, text, fontsize=7, color="0.3", ha="left", va="bottom",
                 wrap=True)


# ---------------------------------------------------------------------------------- p-q plane
def _pq_axes(ax, box: tuple[float, float, float, float], title: str) -> None:
    """p–q axes over ``box`` = (p_lo, p_hi, q_lo, q_hi) [m], equal scale, with a legend."""
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("convergent component p [m]")
    ax.set_ylabel("divergent component q [m]")
    ax.set_title(title)
    # beside the square (a "best" placement inside costs seconds on a long walk's paths)
    _legend(ax, **_OUTSIDE)


def _square_box(p, q, pad: float = 0.08, min_half: float = 0.15, cap: float = 3.0):
    """A square (p, q) box around the finite points, padded, at least ``2 min_half`` wide,
    at most ±``cap``."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    ok = np.isfinite(p) & np.isfinite(q)
    p, q = np.clip(p[ok], -cap, cap), np.clip(q[ok], -cap, cap)
    if not len(p):
        return (-1.0, 1.0, -1.0, 1.0)
    cp, cq = 0.5 * (p.min() + p.max()), 0.5 * (q.min() + q.max())
    half = max(0.5 * (p.max() - p.min()), 0.5 * (q.max() - q.min()), min_half) * (1 + pad)
    return (cp - half, cp + half, cq - half, cq + half)


def _hyperbolas(ax, omega: float, box) -> None:
    """In-step streamlines p·q = k (2-13) with the time direction (2-12), in the legend."""
    P, Q = np.meshgrid(np.linspace(box[0], box[1], 25), np.linspace(box[2], box[3], 25))
    sp = ax.streamplot(P, Q, -omega * P, omega * Q, color="0.8", density=0.9, linewidth=0.6,
                       arrowsize=0.7)
    sp.lines.set_label("in-step flow p·q = const (2-13)")


def _cycle_path(ax, p_c: float, q_c: float, L_c: float, T_c: float, omega: float,
                label: str | None = "desired cycle") -> None:
    t = np.linspace(0.0, T_c, 100)
    p, q = flow(p_c, q_c, t, omega)
    label = label or "desired cycle"
    ax.plot(p, q, color=CYCLE_COLOR, lw=3.0, alpha=0.75, zorder=5,
            label=f"{label} (p_c, q_c) = ({p_c:+.2f}, {q_c:+.2f}) m")
    ax.plot([p[-1], p[-1] - L_c], [q[-1], q[-1] - L_c], color=CYCLE_COLOR, lw=1.5, ls="--",
            alpha=0.8, zorder=5, label=f"{label}: touchdown transfer by L_c = {L_c:g} m")
    (pt,) = ax.plot([p_c], [q_c], "o", color=CYCLE_COLOR, ms=5, zorder=6)
    _shares(pt, f"{label} (p_c, q_c) = ({p_c:+.2f}, {q_c:+.2f}) m")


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
    box = (-lim, lim, -lim, lim)
    fig, ax = _subplots(figsize=(9.6, 6.0))
    _hyperbolas(ax, w, box)
    p = np.linspace(-lim, -1e-6, 400)
    lo, hi = admissible_q_range(p, w, limits)
    ok = hi > lo
    ax.fill_between(p, np.where(ok, lo, np.nan), np.where(ok, hi, np.nan), color="#2ca02c",
                    alpha=0.15, label="admissible forward cycles (2-25)–(2-27)")
    ax.fill_between(-p, np.where(ok, -hi, np.nan), np.where(ok, -lo, np.nan), color="#9467bd",
                    alpha=0.15, label="admissible backward cycles")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    shared = "dashed: each cycle's touchdown transfer by its L (2-17)"
    for k, (L, T) in enumerate(cycles):
        pc, qc = (float(v) for v in simple_cycle(L, T, w))
        t = np.linspace(0.0, T, 100)
        pp, qq = flow(pc, qc, t, w)
        c = CYCLE_COLOR if len(cycles) == 1 else colors[k % len(colors)]
        ax.plot(pp, qq, color=c, lw=2.5, alpha=0.75, label=f"cycle L = {L:g} m, T = {T:g} s")
        (tr,) = ax.plot([pp[-1], pp[-1] - L], [qq[-1], qq[-1] - L], color=c, lw=1.2, ls="--",
                        alpha=0.8, label=shared)
        if k:
            _shares(tr, shared)
        (pt,) = ax.plot([pc], [qc], "o", color=c, ms=4)
        _shares(pt, f"cycle L = {L:g} m, T = {T:g} s")
    _pq_axes(ax, box, title or f"SWM phase plane (ω = {w:.4g} 1/s)")
    return fig


def walk_phase_plane(result, title: str | None = None):
    """Phase plane of one walk: measured in-step paths (logged p, q), the touchdown transfers,
    the step initial points, the desired cycle on top, the pushed step and the push marked;
    the axes fit the walk."""
    fig, ax = _subplots(figsize=(9.6, 6.0))
    sig = result.signals
    pq0 = result.initial_states()
    has = bool(sig) and len(sig.get("p", [])) > 0
    ps, qs = [pq0[:, 0]] if len(pq0) else [], [pq0[:, 1]] if len(pq0) else []
    tc = np.linspace(0.0, result.T_c, 50)
    pc, qc = flow(result.p_c, result.q_c, tc, result.omega)
    ps += [pc, pc[-1:] - result.L_c]
    qs += [qc, qc[-1:] - result.L_c]
    if has:
        # the trace's own extent, without a diverging tail (0.5 % at each end)
        for a, lst in ((sig["p"], ps), (sig["q"], qs)):
            a = np.asarray(a, dtype=float)
            a = a[np.isfinite(a)]
            if len(a):
                lst.append(np.percentile(a, [0.5, 99.5]))
    box = _square_box(np.concatenate(ps), np.concatenate(qs))
    _hyperbolas(ax, result.omega, box)
    pushed = result.push.step if result.push and result.push.ratio > 0 else None
    # one LineCollection per kind of line, not one Line2D per step: a 10 000-step walk held
    # 20 000 lines (+260 MB and 16.7 s to draw; as collections +18 MB and 1.2 s)
    last = {}  # step index -> row of its last logged tick
    if has:
        steps, p, q = (np.asarray(sig[k]) for k in ("step", "p", "q"))
        ends = np.r_[np.flatnonzero(np.diff(steps)) + 1, len(steps)]  # steps are contiguous
        starts = np.r_[0, ends[:-1]]
        last = {int(steps[b - 1]): b - 1 for b in ends}
        paths = [np.column_stack([p[a:b], q[a:b]]) for a, b in zip(starts, ends, strict=True)
                 if steps[a] != pushed]
        if paths:  # zorder of a line: under the desired cycle, drawn later
            ax.add_collection(LineCollection(paths, colors=PATH_COLOR, linewidths=1.0,
                                             alpha=0.8, zorder=2,
                                             label="measured (p, q) in each step"))
        if pushed is not None and pushed in last:
            m = steps == pushed
            ax.plot(p[m], q[m], color=PUSH_COLOR, lw=1.6, label=f"step {pushed} (pushed)")
            on = np.flatnonzero(np.asarray(sig.get("push", []), dtype=bool))
            if len(on):
                k = on[0]
                ax.plot(p[k], q[k], "X", color=PUSH_COLOR, ms=9, mec="k",
                        mew=0.6, zorder=7, label=f"push starts (t = {sig['t'][k]:.2f} s)")
    transfer = []
    for a, b in zip(result.steps[:-1], result.steps[1:], strict=False):
        if a.complete:
            pe, qe = (p[last[a.i]], q[last[a.i]]) if a.i in last else (a.p0, a.q0)
            transfer.append([(pe, qe), (b.p0, b.q0)])
    if transfer:
        ax.add_collection(LineCollection(transfer, colors="0.3", linewidths=0.8,
                                         linestyles=":", zorder=2,
                                         label="touchdown: (p, q) → (p − L_i, q − L_i) (2-17)"))
    _cycle_path(ax, result.p_c, result.q_c, result.L_c, result.T_c, result.omega)
    if len(pq0):
        ax.plot(*pq0[0], "s", color="k", ms=6, zorder=7, label="first step's initial point")
        ax.plot(*pq0[-1], "*", color="#ffbf00", ms=12, mec="k", mew=0.5, zorder=7,
                label="last step's initial point")
    if has and result.ended_early:
        why = "fell" if result.fell else "numerical failure"
        ax.plot([], [], " ", label=f"{why} in step {result.fall_step}: the path leaves the axes")
    _pq_axes(ax, box, title or f"{result.plant} / {result.stabilizer}")
    return fig


def compare_phase_plane(results: dict, title: str | None = None):
    """Per-step initial points (p_{i,0}, q_{i,0}) of several walks (one per model) on one
    phase plane, joined in step order, with the desired cycle of the first."""
    fig, ax = _subplots(figsize=(9.6, 6.0))
    first = next(iter(results.values()))
    pts = np.vstack([r.initial_states() for r in results.values()])
    tc = np.linspace(0.0, first.T_c, 50)
    pc, qc = flow(first.p_c, first.q_c, tc, first.omega)
    box = _square_box(np.r_[pts[:, 0], pc, pc[-1] - first.L_c],
                      np.r_[pts[:, 1], qc, qc[-1] - first.L_c])
    _hyperbolas(ax, first.omega, box)
    _cycle_path(ax, first.p_c, first.q_c, first.L_c, first.T_c, first.omega)
    markers = "osD^v<>"
    for k, (name, r) in enumerate(results.items()):
        pq = r.initial_states()
        lab = name + (f" (fell at step {r.fall_step})" if r.fell else
                      f" (numerical failure at step {r.fall_step})" if r.numerical_failure
                      else "")
        ax.plot(pq[:, 0], pq[:, 1], marker=markers[k % len(markers)], ms=max(8 - 2 * k, 3),
                lw=1.6 - 0.3 * k, ls=("-", "--", ":", "-.")[k % 4], label=lab)
    _pq_axes(ax, box, title or f"per-step (p, q) under {first.stabilizer}")
    return fig


# ---------------------------------------------------------------------------------- per step
def walk_discrete(result, limits: Limits | None = None, title: str | None = None):
    """Per-step plots (thesis Figs. 3-3, 3-6, …, 4-11): L, T, p_{i,0}, q_{i,0}, V, D_1, D_2."""
    limits = limits or Limits()
    st = result.completed_steps
    i = np.array([s.i for s in st])
    g = (lambda k: np.array([getattr(s, k) for s in st], dtype=float))
    fig, axs = _subplots(3, 2, figsize=(10, 8), sharex=True)
    ax = axs[0, 0]
    ax.plot(i, g("L"), "o-", label="L_i")
    ax.axhline(result.L_c, color=CYCLE_COLOR, lw=1.5, alpha=0.6, label="L_c (cycle)")
    _fit_ylim(ax, np.r_[g("L"), result.L_c], {"L_max": [limits.L_max],
                                               "−L_max": [-limits.L_max]})
    ax.set_ylabel("step length L_i [m]")
    ax = axs[0, 1]
    ax.plot(i, g("T"), "o-", label="T_i")
    t_min = np.array([limits.T_min(L) for L in g("L")])
    ax.plot(i, t_min, "k-", lw=2.5, label="T_min(L_i) (3-41)")
    ax.axhline(result.T_c, color=CYCLE_COLOR, lw=1.5, alpha=0.6, label="T_c (cycle)")
    _fit_ylim(ax, np.r_[g("T"), t_min, result.T_c])
    ax.set_ylabel("step duration T_i [s]")
    ax = axs[1, 0]
    pq0 = result.initial_states()
    k0 = np.array([s.i for s in result.steps])
    ax.plot(k0, pq0[:, 0], "o-", label="p_{i,0}")
    ax.plot(i + 1, g("p_star"), "x", color="0.4", label="p*_i (3-2), at step i + 1")
    ax.axhline(result.p_c, color=CYCLE_COLOR, lw=1.5, alpha=0.6, label="p_c (cycle)")
    _fit_ylim(ax, np.r_[pq0[:, 0], g("p_star"), result.p_c])
    ax.set_ylabel("convergent component p [m]")
    ax = axs[1, 1]
    ax.plot(k0, pq0[:, 1], "o-", label="q_{i,0}")
    ax.axhline(result.q_c, color=CYCLE_COLOR, lw=1.5, alpha=0.6, label="q_c (cycle)")
    _fit_ylim(ax, np.r_[pq0[:, 1], result.q_c])
    ax.set_ylabel("divergent component q [m]")
    ax = axs[2, 0]
    ax.plot(i, g("V_swing"), "o-", label="V̄_swing (3-40)")
    ax.plot(i, g("V_avg"), "s-", label="V_avg (3-17)")
    ax.axhline(result.L_c / result.T_c, color=CYCLE_COLOR, lw=1.5, alpha=0.6,
               label="V_c = L_c / T_c")
    _fit_ylim(ax, np.r_[g("V_swing"), g("V_avg"), result.L_c / result.T_c],
              {"V_max": [limits.V_max]})
    ax.set_ylabel("speed [m/s]")
    ax.set_xlabel("step i")
    ax = axs[2, 1]
    ax.plot(i, g("D1"), "o-", label="D_{i,1} (3-38)")
    ax.plot(i, g("D2"), "s-", label="D_{i,2} (3-39)")
    _fit_ylim(ax, np.r_[g("D1"), g("D2")], {"L_max / 2": [limits.L_max / 2],
                                            "−L_max / 2": [-limits.L_max / 2]})
    ax.set_ylabel("CoM–foot distance D [m]")
    ax.set_xlabel("step i")
    for a in axs.flat:
        _mark_push_step(a, result)
        a.xaxis.set_major_locator(MaxNLocator(integer=True))
        a.grid(alpha=0.3)
        _legend(a)
    fig.suptitle(title or f"{result.plant} / {result.stabilizer}: per-step quantities")
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------------- continuous
def _is_robot(result) -> bool:
    return "robot_q" in (result.signals or {})


def _continuous_panels(result) -> list[tuple[str, str, str, np.ndarray]]:
    """Candidate (name, y label, legend text, values) of :func:`walk_continuous`, z up."""
    s = result.signals
    robot = _is_robot(result)
    f = (lambda k: np.asarray(s[k], dtype=float) if k in s else np.array([]))
    theta = ("torso (base link) pitch, + leaning back" if robot
             else "torso pitch (thesis θ, counter-clockwise +)")
    out = [("xd", r"$\dot x$ [m/s]", "CoM velocity, forward", f("xd")),
           ("xdd", r"$\ddot x$ [m/s²]", "CoM acceleration, forward", f("xdd")),
           ("dz", "Δz [m]", "CoP offset Δz of the stabilizer", f("dz")),
           ("y", "z_CoM [m]", "CoM height (thesis y)", f("y")),
           ("theta", "θ [rad]", theta, f("theta")),
           ("H", "H [kg·m²/s]", "angular momentum about the CoM (thesis sense)", f("H"))]
    if "cop" in s and "z_i" in s:
        out.append(("cop", "CoP − z_i [m]",
                    "CoP relative to the stance foot z_i (between the feet in double support)",
                    f("cop") - f("z_i")))
    out += [("F_x", "F_x [N]", "leg force, forward", f("F_x")),
            ("F_y", "F_z [N]", "leg force, up (thesis F_y)", f("F_y")),
            ("T_z", "T_z [N·m]", "torque on the body about the CoM (thesis T_z)", f("T_z")),
            ("mu_required", "μ_required [-]", "friction required |F_x / F_z|",
             f("mu_required"))]
    return out


def _why_not_drawn(v: np.ndarray) -> str | None:
    """Why a signal gets no panel ("" = it gets one; None = not a signal of this plant)."""
    fin = v[np.isfinite(v)] if len(v) else v
    if not len(v):
        return None
    if not len(fin):
        return "not measured on this plant"
    # constant up to rounding (e.g. a CoP at the foot computed as x − (x − z) ≈ 1e-17)
    if np.ptp(fin) <= 1e-9 * max(1.0, float(np.max(np.abs(fin)))):
        return f"≡ {float(np.median(fin)):.3g}"
    return ""


def walk_continuous(result, title: str | None = None):
    """Continuous signals (thesis Figs. 3-2, 3-17, 4-10): ẋ, ẍ, Δz and, where the plant has
    them, the CoM height z, the torso pitch θ, the angular momentum H about the CoM, the CoP in
    the stance foot, the control forces and μ_required. A signal that is constant or missing
    is named in the footnote instead of drawing an empty panel."""
    s = result.signals
    panels, dropped = [], []
    for name, lab, text, v in _continuous_panels(result):
        why = _why_not_drawn(v)
        if why == "":
            panels.append((name, lab, text, v))
        elif why is not None:
            dropped.append(f"{text}: {why}")
    n = len(panels)
    rows = max(1, math.ceil(n / 2))
    fig, axs = _subplots(rows, 2, figsize=(10, 2.3 * rows + 0.4), sharex=True,
                            squeeze=False)
    t = np.asarray(s["t"], dtype=float)
    for ax, (name, lab, text, v) in zip(axs.flat, panels, strict=False):
        ax.plot(t, v, lw=0.9, label=text)
        if _is_robot(result) and name in ("H", "cop"):
            lims = robust_limits(t, [v])
            ax.set_ylim(*lims)
            _clip_markers(ax, t, [v], lims, lab.split("[")[-1].rstrip("]"))
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        _mark_push_time(ax, result)
        _legend(ax, loc="upper right")
    for ax in axs.flat[n:]:
        ax.set_visible(False)
    for ax in axs[-1]:
        ax.set_xlabel("t [s]")
    if n % 2 and rows > 1:
        axs[-2, 1].xaxis.set_tick_params(labelbottom=True)
        axs[-2, 1].set_xlabel("t [s]")
    fig.suptitle(title or f"{result.plant} / {result.stabilizer}: continuous signals")
    fig.tight_layout(rect=(0, 0.03 if dropped else 0, 1, 1))
    _footnote(fig, ("not drawn: " + "; ".join(dropped)) if dropped else "")
    return fig


# ---------------------------------------------------------------------------------- robot
def robot_torques(result, joint_names, tau_max=None, title: str | None = None):
    """Joint torques τ [N·m] of the multibody robot, one panel per leg, limits dashed.

    Args:
        result: a robot walk (signal ``tau`` (N, 6) in ``joint_names`` order).
        joint_names: actuated joint names, e.g. ``left_hip`` … ``right_ankle``.
        tau_max: torque limits [N·m] (6,), drawn as ± dashed lines (one legend entry per
            distinct limit, naming its joints).
    """
    s = result.signals
    tau = np.asarray(s["tau"], dtype=float)
    t = np.asarray(s["t"], dtype=float)
    sides = sorted({n.split("_")[0] for n in joint_names})
    fig, axs = _subplots(len(sides), 1, figsize=(10, 2.8 * len(sides)), sharex=True,
                            squeeze=False)
    styles = ("--", "-.", ":")
    for ax, side in zip(axs[:, 0], sides, strict=True):
        limits: dict[float, list[str]] = {}
        for j, name in enumerate(joint_names):
            if not name.startswith(side + "_"):
                continue
            ax.plot(t, tau[:, j], lw=0.9, label=f"{name} τ")
            if tau_max is not None:
                limits.setdefault(float(tau_max[j]), []).append(name.split("_", 1)[1])
        for k, (lim, joints) in enumerate(sorted(limits.items(), reverse=True)):
            lab = f"±τ_max = {lim:g} N·m ({', '.join(joints)})"
            ax.axhline(lim, color="0.25", lw=0.9, ls=styles[k % len(styles)], label=lab)
            _shares(ax.axhline(-lim, color="0.25", lw=0.9, ls=styles[k % len(styles)]), lab)
        ax.set_ylabel(f"{side} leg joint torque τ [N·m]")
        ax.grid(alpha=0.3)
        _mark_push_time(ax, result)
        _legend(ax, loc="upper right", ncol=2)
    axs[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title or f"{result.plant} / {result.stabilizer}: joint torques")
    fig.tight_layout()
    return fig


def robot_contact_forces(result, point_names, title: str | None = None,
                         mu: float | None = None):
    """Contact forces of the multibody robot, per foot: the normal force f_z of its heel and
    toe points and the foot's net tangential force Σf_x (heel + toe); below (with ``mu``),
    the friction used |Σf_x| / (μ Σf_z) of each loaded foot (1 = on the friction cone).

    The tangential force is drawn per foot, not per point: on a rigid foot only the sum of
    the heel and toe tangential forces is determined by the motion (a pair of opposite
    tangential forces cancels), and the simulator's split of it is not a least-norm one
    (:mod:`pinwalk.multibody.simulator`: heel and toe often on opposite cone edges), so the
    per-point tangential forces (and per-point friction margins) carry no information.

    Args:
        result: a robot walk (signal ``contact_forces`` (N, n_points, 2) = (f_x, f_z) [N] in
            ``point_names`` order, ``<side>_heel`` / ``<side>_toe``).
        mu: the Coulomb friction coefficient of the simulation [-], or None.
    """
    s = result.signals
    f = np.asarray(s["contact_forces"], dtype=float)
    t = np.asarray(s["t"], dtype=float)
    sides = []
    for name in point_names:
        side = name.split("_")[0]
        if side not in sides:
            sides.append(side)
    fig, axs = _subplots(len(sides) + 1, 1, figsize=(12, 2.6 * len(sides) + 2.2),
                            sharex=True, squeeze=False,
                            gridspec_kw={"height_ratios": [2.6] * len(sides) + [1.8]})
    use_ax = axs[-1, 0]
    for ax, side in zip(axs[:-1, 0], sides, strict=True):
        idx = [k for k, n in enumerate(point_names) if n.split("_")[0] == side]
        fz = [f[:, k, 1] for k in idx]
        fx_net = f[:, idx, 0].sum(axis=1)
        fz_net = f[:, idx, 1].sum(axis=1)
        for k, y in zip(idx, fz, strict=True):
            ax.plot(t, y, lw=0.9, label=f"{point_names[k]} normal f_z")
        ax.plot(t, fx_net, lw=0.9, color="k",
                label=f"{side} foot tangential Σf_x (heel + toe)")
        ys = [*fz, fx_net]
        if mu is not None:
            with np.errstate(all="ignore"):
                use = np.where(fz_net > LOADED_N, np.abs(fx_net) / (mu * fz_net), np.nan)
            use_ax.plot(t, use, lw=0.9, label=f"{side} foot")
        lims = robust_limits(t, ys)
        ax.set_ylim(*lims)
        _clip_markers(ax, t, ys, lims, "N")
        ax.set_ylabel(f"{side} foot contact force [N]")
        ax.grid(alpha=0.3)
        _mark_push_time(ax, result)
        _legend(ax, **_OUTSIDE)
    if mu is not None:
        use_ax.axhline(1.0, color="k", lw=1.5, label="1 = on the friction cone (slipping)")
        use_ax.set_ylim(0.0, 1.1)
        use_ax.set_ylabel("friction used\n|Σf_x| / (μ Σf_z) [-]")
        use_ax.grid(alpha=0.3)
        _mark_push_time(use_ax, result)
        _legend(use_ax, **_OUTSIDE)
    else:
        use_ax.set_visible(False)
        axs[-2, 0].xaxis.set_tick_params(labelbottom=True)
    (axs[-1, 0] if mu is not None else axs[-2, 0]).set_xlabel("t [s]")
    fig.suptitle(title or f"{result.plant} / {result.stabilizer}: contact forces "
                 "(normal per heel/toe point, tangential per foot)")
    fig.tight_layout(rect=(0, 0.035, 1, 1))
    _footnote(fig, "Tangential forces per foot: on a rigid foot only the heel + toe sum is "
                   "determined; the simulator's split of it is not least-norm and is not drawn. "
                   f"Friction used where the foot carries more than {LOADED_N:g} N.")
    return fig


def robot_momentum(result, title: str | None = None):
    """Centroidal momentum rate: ḣ_ref (the stabilizer's, (3-34)) vs the QP's achieved
    A_G v̇ + Ȧ_G v, for (x [N], z [N], pitch [N·m]), and the QP solve time [µs] (log scale)."""
    s = result.signals
    t = np.asarray(s["t"], dtype=float)
    ref = np.asarray(s["hdot_ref"], dtype=float)
    ach = np.asarray(s["hdot_achieved"], dtype=float)
    labels = ((r"$\dot h_x$ [N]", "N", "rate of linear momentum, forward (x)"),
              (r"$\dot h_z$ [N]", "N", "rate of linear momentum, up (z)"),
              (r"$\dot k_{pitch}$ [N·m]", "N·m",
               "rate of angular momentum about the CoM, pitch (about +y)"))
    fig, axs = _subplots(4, 1, figsize=(12, 9), sharex=True)
    for j, ax in enumerate(axs[:3]):
        ax.plot(t, ref[:, j], lw=1.2, label=r"reference $\dot h_{ref}$ (3-34)")
        ax.plot(t, ach[:, j], lw=0.8, ls="--",
                label=r"achieved by the QP ($A_G \dot v + \dot A_G v$)")
        lims = robust_limits(t, [ref[:, j], ach[:, j]])
        ax.set_ylim(*lims)
        _clip_markers(ax, t, [ref[:, j], ach[:, j]], lims, labels[j][1])
        ax.set_ylabel(labels[j][0])
        ax.set_title(labels[j][2], fontsize=8, loc="left")
        ax.grid(alpha=0.3)
        _mark_push_time(ax, result)
        _legend(ax, **_OUTSIDE)
    us = np.asarray(s["qp_solve_us"], dtype=float)
    us_pos = np.where(us > 0, us, np.nan)
    ax = axs[3]
    ax.plot(t, us_pos, lw=0.6, color="0.6",
            label="solve time per tick (the unconstrained minimiser, or the verified "
                  "active-set step, when they hold)")
    if "qp_iterations" in s:
        prox = np.asarray(s["qp_iterations"]) > 0
        ax.plot(t[prox], us[prox], ".", ms=2.0, color="k",
                label=f"ticks solved by ProxSuite: {prox.mean():.1%}")
    ax.set_yscale("log")
    # the scale of 99 % of the ticks, in decades: a tick the OS preempted takes ms, and the
    # solve paths alternate tick by tick (so a running median would hide the slower ones)
    fin = np.isfinite(us_pos)
    if fin.any():
        llo, lhi = np.percentile(np.log10(us_pos[fin]), [0.5, 99.5])
        pad = 0.12 * max(lhi - llo, 0.3)
        lims = (10.0 ** (llo - pad), 10.0 ** (lhi + pad))
        ax.set_ylim(*lims)
        _clip_markers(ax, t, [us_pos], lims, "µs")
    ax.set_ylabel("QP solve time [µs]")
    ax.set_title("the controller's QP", fontsize=8, loc="left")
    ax.grid(alpha=0.3)
    _mark_push_time(ax, result)
    _legend(ax, **_OUTSIDE)
    ax.set_xlabel("t [s]")
    fig.suptitle(title or f"{result.plant} / {result.stabilizer}: momentum rate and QP")
    fig.tight_layout()
    return fig
