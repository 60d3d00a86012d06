"""The run directory's figures read at a glance (issue 19): a program checks what it can.

Every drawn line is in a legend (or drawn under another artist's entry, ``gid`` =
``legend:<entry>``), every panel has data, axes carry units, the push is marked and named on
every time and step axis, the axes fit the data, and the contact forces are drawn per foot
(the heel/toe split of the tangential force is not determined on a rigid foot).
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.collections import LineCollection, PolyCollection  # noqa: E402
from matplotlib.patches import FancyArrowPatch  # noqa: E402

from pinwalk.multibody.model import ACTUATED_JOINTS, CONTACT_POINTS  # noqa: E402
from pinwalk.output import plots  # noqa: E402
from pinwalk.params import Limits  # noqa: E402
from pinwalk.studies.runner import WalkSpec, run  # noqa: E402


@pytest.fixture(scope="module")
def robot_run():
    wr = run(WalkSpec(plant="robot", stabilizer="s4", steps=5, push_ratio=0.3, push_step=3),
             progress=False)
    assert not wr.result.fell, wr.result.fall_reason
    return wr


@pytest.fixture(scope="module")
def torso_run():
    return run(WalkSpec(plant="torso", stabilizer="s2", steps=6, push_ratio=0.5, push_step=3),
               progress=False)


@pytest.fixture(scope="module")
def swm_run():
    return run(WalkSpec(plant="swm", stabilizer="s1", steps=6), progress=False)


def _legend_texts(ax) -> set[str]:
    leg = ax.get_legend()
    return {t.get_text() for t in leg.get_texts()} if leg is not None else set()


def _covered(artist, texts) -> bool:
    gid = artist.get_gid() or ""
    return artist.get_label() in texts or (gid.startswith("legend:") and gid[7:] in texts)


def _finite_xy(line):
    x = np.asarray(line.get_xdata(), dtype=float)
    y = np.asarray(line.get_ydata(), dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    return x[ok], y[ok]


def check_figure(fig, *, push: bool, time_axis: bool = True, fit: bool = True) -> list[str]:
    """The problems of ``fig`` (empty: it reads at a glance). ``fit``: check that the data
    fill the axes (not for the theory figure, whose extent is chosen)."""
    problems = []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        name = ax.get_ylabel().replace("\n", " ") or ax.get_title()
        texts = _legend_texts(ax)
        for ln in ax.get_lines():
            if not _covered(ln, texts):
                problems.append(f"{name}: line {ln.get_label()!r} is in no legend")
        for c in ax.collections:
            if isinstance(c, LineCollection | PolyCollection) and not _covered(c, texts):
                problems.append(f"{name}: {type(c).__name__} {c.get_label()!r} in no legend")
        for p in ax.patches:
            if not isinstance(p, FancyArrowPatch) and not _covered(p, texts):
                problems.append(f"{name}: patch {p.get_label()!r} is in no legend")
        # data: lines of 3 or more finite points (axhline / axvline references have 2)
        data = [_finite_xy(ln) for ln in ax.get_lines()]
        data = [(x, y) for x, y in data if len(x) >= 3]
        if not data:
            problems.append(f"{name}: no data drawn")
            continue
        if "[" not in ax.get_ylabel():
            problems.append(f"{name}: y label without a unit")
        if push and not any(t.startswith("push") for t in texts):
            problems.append(f"{name}: the push is not in the legend")
        # the axes fit the data: the drawn data fill at least 40 % of the y range (of its
        # logarithm on a log axis, which shows the data by decades)
        lo, hi = ax.get_ylim()
        ys = np.concatenate([y for _, y in data])
        if ax.get_yscale() == "log":
            ys, lo, hi = np.log10(ys[ys > 0]), math.log10(lo), math.log10(hi)
        inside = ys[(ys >= lo) & (ys <= hi)]
        if not fit:
            continue
        if len(inside) < 0.95 * len(ys):
            problems.append(f"{name}: {1 - len(inside) / len(ys):.0%} of the data off scale")
        if len(inside) and 0 < np.ptp(inside) < 0.4 * (hi - lo):
            problems.append(f"{name}: the data fill {np.ptp(inside) / (hi - lo):.0%} of y")
        # ...and not only their spikes: impacts are a few samples a step (< 0.5 % of them);
        # the other 99 % of the data fill a third of the axis at least
        band = np.ptp(np.percentile(ys, [0.5, 99.5]))
        if len(ys) > 200 and 0 < band < (hi - lo) / 3:
            problems.append(f"{name}: 99 % of the data fill {band / (hi - lo):.0%} of y "
                            "(spikes set the scale)")
    bottom = [ax for ax in fig.axes if ax.get_visible() and ax.get_xlabel()]
    if time_axis and not any(ax.get_xlabel() == "t [s]" for ax in bottom):
        problems.append("no time axis labelled t [s]")
    plt.close(fig)
    return problems


# ------------------------------------------------------------------ every figure of a run
def test_robot_run_figures_read_at_a_glance(robot_run):
    res = robot_run.result
    mu = robot_run.plant.sim.params.mu
    figs = {
        "continuous": plots.walk_continuous(res),
        "torques": plots.robot_torques(res, ACTUATED_JOINTS, robot_run.plant.robot.tau_max),
        "contact_forces": plots.robot_contact_forces(res, CONTACT_POINTS, mu=mu),
        "momentum": plots.robot_momentum(res),
    }
    for name, fig in figs.items():
        assert check_figure(fig, push=True) == [], name


def test_discrete_and_phase_plane_read_at_a_glance(robot_run, torso_run, swm_run):
    for wr in (robot_run, torso_run, swm_run):
        res = wr.result
        pushed = res.push is not None
        fig = plots.walk_discrete(res, Limits())
        for ax in fig.axes:  # whole steps on the step axes
            ticks = ax.get_xticks()
            assert np.allclose(ticks, np.round(ticks)), ticks
        assert check_figure(fig, push=pushed, time_axis=False) == [], res.plant
        fig = plots.walk_phase_plane(res)
        ax = fig.axes[0]
        texts = _legend_texts(ax)
        assert any("desired cycle" in t for t in texts)
        assert any("measured (p, q)" in t for t in texts)
        assert any(t.startswith("touchdown") for t in texts)
        if pushed:
            assert any(t.startswith("push starts") for t in texts)
        # the square axes fit the walk: every step's initial point and 99 % of the measured
        # path inside, and the path spans most of the larger side
        pq = res.initial_states()
        p, q = np.asarray(res.signals["p"]), np.asarray(res.signals["q"])
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        assert np.all((pq[:, 0] >= x0) & (pq[:, 0] <= x1) & (pq[:, 1] >= y0) & (pq[:, 1] <= y1))
        inside = (p >= x0) & (p <= x1) & (q >= y0) & (q <= y1)
        assert inside.mean() >= 0.99
        assert max(np.ptp(p[inside]) / (x1 - x0), np.ptp(q[inside]) / (y1 - y0)) > 0.75
        assert check_figure(fig, push=False, time_axis=False) == [], res.plant


def test_point_mass_continuous_figures(torso_run, swm_run):
    for wr in (torso_run, swm_run):
        assert check_figure(plots.walk_continuous(wr.result), push=wr.push is not None) == []


def test_robot_continuous_drops_the_empty_panels_and_names_them(robot_run):
    fig = plots.walk_continuous(robot_run.result)
    labels = [ax.get_ylabel() for ax in fig.axes if ax.get_visible()]
    notes = " ".join(t.get_text() for t in fig.texts)
    # the robot plant does not measure ẍ; S4 on the robot plans no CoP offset (Δz ≡ 0)
    assert not any("ddot" in lab for lab in labels) and "not measured" in notes
    assert not any(lab.startswith("Δz") for lab in labels) and "≡ 0" in notes
    assert any(lab.startswith("z_CoM") for lab in labels), "height is z (z up)"
    assert not any(lab.startswith("y ") for lab in labels)
    plt.close(fig)


def test_contact_forces_are_per_foot_and_within_the_friction_cone(robot_run):
    res = robot_run.result
    mu = robot_run.plant.sim.params.mu
    fig = plots.robot_contact_forces(res, CONTACT_POINTS, mu=mu)
    texts = set().union(*(_legend_texts(ax) for ax in fig.axes))
    # normal forces per point, tangential per foot only
    for point in CONTACT_POINTS:
        assert f"{point} normal f_z" in texts
        assert not any(t.startswith(f"{point} tangential") for t in texts)
    assert {"left foot tangential Σf_x (heel + toe)",
            "right foot tangential Σf_x (heel + toe)"} <= texts
    # the friction used per foot: Coulomb's |f_x| <= μ f_z at each point bounds the sum
    use = fig.axes[-1]
    for ln in use.get_lines():
        if ln.get_label().endswith("foot"):
            y = np.asarray(ln.get_ydata(), dtype=float)
            assert np.nanmax(y) <= 1.0 + 1e-6
    plt.close(fig)


def _beyond_axis(ax) -> np.ndarray:
    """The samples of ``ax``'s drawn data lines (3 or more points; not the off-scale
    markers) that lie outside its y limits."""
    lo, hi = ax.get_ylim()
    out = []
    for ln in ax.get_lines():
        if "off scale" in ln.get_label() + (ln.get_gid() or "") or len(ln.get_ydata()) < 3:
            continue
        y = np.asarray(ln.get_ydata(), dtype=float)
        out.append(y[(y > hi) | (y < lo)])
    return np.concatenate(out) if out else np.zeros(0)


def _off_scale_label_is_true(ax) -> None:
    """An "N samples off scale ... extreme V" entry iff drawn samples lie beyond the axis:
    N of them, V the largest in magnitude (to its 4 printed digits), its marker pointing
    towards it; no entry otherwise."""
    beyond = _beyond_axis(ax)
    labels = [t for t in _legend_texts(ax) if "off scale" in t and "samples" in t]
    if not len(beyond):
        assert labels == [], (ax.get_ylabel(), labels)
        return
    assert len(labels) == 1, (ax.get_ylabel(), labels)
    n = int(labels[0].split()[0])
    assert n == len(beyond), (ax.get_ylabel(), labels[0], len(beyond))
    worst = beyond[np.argmax(np.abs(beyond))]
    assert f"extreme {plots._si(float(worst), '').strip()}" in labels[0], (labels[0], worst)
    (entry,) = [ln for ln in ax.get_lines() if ln.get_label() == labels[0]]
    assert entry.get_marker() == ("^" if worst > 0 else "v")


def test_impact_spikes_do_not_set_the_contact_force_scale(robot_run):
    res = robot_run.result
    f = np.asarray(res.signals["contact_forces"], dtype=float)
    fig = plots.robot_contact_forces(res, CONTACT_POINTS, mu=0.8)
    lo, hi = fig.axes[0].get_ylim()
    # the stance load (the robot's weight, on one foot in single support) is on the scale...
    weight = robot_run.plant.M * 9.81
    assert hi >= 0.5 * weight
    # ...and the scale is robust: not set by the largest sample (an impact)
    assert hi < f[:, :, 1].max() or f[:, :, 1].max() < 1.5 * weight
    # the touchdown impacts (normal at the toe or heel, tangential per foot) are off the
    # scale and counted truthfully in the legend, on each foot's panel and the momentum rates
    for ax in fig.axes[:2]:
        assert len(_beyond_axis(ax)), ax.get_ylabel()
    for ax in [*fig.axes, *plots.robot_momentum(res).axes]:
        _off_scale_label_is_true(ax)
    plt.close("all")


def test_off_scale_label_only_for_samples_beyond_the_axis():
    t = np.arange(0.0, 1.0, 1e-3)
    y = 100.0 + 10.0 * np.sin(2 * np.pi * t)
    for spike, n in ((0.0, 0), (-5000.0, 3), (+5000.0, 3)):
        ys = y.copy()
        ys[400: 400 + n] = spike
        fig, ax = plt.subplots()
        ax.plot(t, ys, label="signal")
        lims = plots.robust_limits(t, [ys])
        ax.set_ylim(*lims)
        plots._clip_markers(ax, t, [ys], lims, "N")
        ax.legend()
        assert len(_beyond_axis(ax)) == n
        _off_scale_label_is_true(ax)
        plt.close(fig)


# ------------------------------------------------------------------ the robust scale
def test_robust_limits_ignore_short_spikes_but_not_steps():
    t = np.arange(0.0, 2.0, 1e-3)
    y = np.where(t < 1.0, 100.0, 300.0) + 10 * np.sin(2 * np.pi * t)
    spiked = y.copy()
    spiked[500:503] = 9000.0  # a 3 ms impact
    lo, hi = plots.robust_limits(t, [spiked])
    assert hi < 400.0 and lo > 0.0  # the spike is off the scale
    # the step to 300 (a lasting change) and the oscillation are on it
    assert lo <= 90.0 + 1e-9 and hi >= 310.0 - 1e-9
    # a clean signal's robust range is its range, padded by 12 %
    lo, hi = plots.robust_limits(t, [y])
    span = np.ptp(y)
    assert lo == pytest.approx(y.min() - 0.12 * span, abs=0.05 * span)
    assert hi == pytest.approx(y.max() + 0.12 * span, abs=0.05 * span)


def test_robust_limits_scale_the_window_with_the_tick():
    for dt in (1e-4, 1e-3, 1e-2):
        t = np.arange(0.0, 1.0, dt)
        y = np.zeros_like(t)
        n_spike = max(1, int(round(0.003 / dt)))  # a 3 ms spike (one sample at 10 ms)
        y[len(t) // 2: len(t) // 2 + n_spike] = 1e4
        y[: len(t) // 4] = 1.0
        lo, hi = plots.robust_limits(t, [y])
        assert hi < 2.0, dt


def test_cli_phase_plane_figure_has_labelled_lines():
    fig = plots.phase_plane([(0.5, 0.4), (0.3, 0.3)])
    assert check_figure(fig, push=False, time_axis=False, fit=False) == []


def test_the_push_label_names_step_duration_and_force(torso_run):
    res = torso_run.result
    fig = plots.walk_continuous(res)
    texts = _legend_texts(fig.axes[0])
    f = math.hypot(res.push.force_x_N, res.push.force_z_N)
    assert f"push (step 3, 0.05 s, {f:.0f} N)" in texts
    plt.close(fig)


def test_shared_text_metrics_give_the_same_png_bytes(robot_run, tmp_path):
    """The process-wide Agg text-metric cache (issue 18) measures every text as Matplotlib's
    per-renderer cache does: a figure with plain and math text (momentum: ``$\\dot h$``
    labels, a log axis) saved with and without it is the same file, byte for byte, and the
    cache is removed again on leaving the context."""
    import matplotlib.text as mtext

    before = mtext._get_text_metrics_with_cache
    plain = plots.save(plots.robot_momentum(robot_run.result), tmp_path / "plain.png")
    with plots.shared_text_metrics():
        assert mtext._get_text_metrics_with_cache is not before
        shared = plots.save(plots.robot_momentum(robot_run.result), tmp_path / "shared.png")
        again = plots.save(plots.robot_momentum(robot_run.result), tmp_path / "again.png")
    assert mtext._get_text_metrics_with_cache is before
    assert plots._agg_text_metrics.cache_info().hits > 0  # the second figure was served
    assert plain.read_bytes() == shared.read_bytes() == again.read_bytes()


def test_figures_are_made_at_the_resolution_they_are_saved_at(swm_run):
    fig = plots.walk_continuous(swm_run.result)
    try:
        assert fig.dpi == plots.DPI
    finally:
        plt.close(fig)
