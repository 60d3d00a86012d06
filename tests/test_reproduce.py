"""`pinwalk reproduce`: the thesis push benchmark on the torso walker, both reference clocks."""

import json
import math
import subprocess
import sys

import pytest

from pinwalk.cli import main
from pinwalk.studies.reproduce import (
    KINEMATIC,
    ReproduceConfig,
    markdown,
    max_push_ratio,
    reproduce,
    run_case,
)


def test_max_push_ratio_is_the_recovered_prefix_of_the_scan():
    """The tolerance is the largest r with every grid ratio in [0, r] recovered: a pass after
    a failure does not extend it (tolerance is not monotone in the push), and a run that does
    not settle even without a push tolerates nothing (None)."""
    r = [0.0, 0.05, 0.1, 0.15, 0.2]
    assert max_push_ratio(r, [True, True, False, True, True]) == 0.05
    assert max_push_ratio(r, [True] * 5) == 0.2
    assert max_push_ratio(r, [True, False, False, False, False]) == 0.0
    assert max_push_ratio(r, [False, True, True, True, True]) is None


def test_config_grid_and_bad_input():
    from pinwalk.errors import ParameterError

    cfg = ReproduceConfig()
    assert cfg.ratios[0] == 0.0 and cfg.ratios[-1] == 3.0 and len(cfg.ratios) == 61
    assert all(abs(b - a - 0.05) < 1e-9 for a, b in zip(cfg.ratios, cfg.ratios[1:], strict=False))
    with pytest.raises(ParameterError, match="clock = 'tick'"):
        ReproduceConfig(clocks=("tick",))
    with pytest.raises(ParameterError, match="controller = 's9'"):
        ReproduceConfig(controllers=("s9",))
    with pytest.raises(ParameterError, match="ratio_step"):
        ReproduceConfig(ratio_step=0.0)


@pytest.mark.parametrize("clock", ["printed", "step"])
def test_online_optimal_scenarios_respect_every_kinematic_constraint(clock):
    """Ch. 4 Scenario A (S4's start, 120 % push, delivered in full) and Scenario B (backward
    start) with the controller re-solving U(T, L, t) online: recovered / converged, and none of
    |L| ≤ L_max, T ≥ T_min(L), |D1|, |D2| ≤ L_max/2, |V̄_swing| ≤ V_max is broken at any step,
    measured on the torso walker."""
    a = run_case("optimal_online", clock, 1.2)
    assert a.recovered and not a.fell
    assert not {k: n for k, n in a.violation_counts().items() if n and k in KINEMATIC}
    assert a.delivered_impulse_Ns == pytest.approx((12.0, -12.0, -12.0), rel=1e-12)
    b = run_case("optimal_online", clock, 0.0, start="backward")
    assert b.steps_to_converge is not None and b.steps[0].L < 0
    assert not {k: n for k, n in b.violation_counts().items() if n and k in KINEMATIC}


def test_thesis_mode_optimal_cannot_lower_q_after_the_120_percent_push():
    """Once per step, the 120 % push leaves step 8 at a q from which no (T, L) inside every
    hard limit lowers q (SWM prediction (2-19) on the controller's fallback grid), so the
    thesis-mode controller cannot recover it — the reason reproduce gives for the miss — and
    it still executes no degenerate plan."""
    from pinwalk.stabilizers import make_stabilizer

    res = run_case("optimal", "printed", 1.2)
    s8, s7 = res.steps[7], res.steps[6]
    assert s8.i == 8
    low = make_stabilizer("optimal").lowest_next_q(s8.p0, s8.q0, s7.L)
    assert low is None or low > s8.q0
    assert not res.recovered
    assert res.summary()["degenerate_plans"] == 0


def test_small_scan_report(tmp_path):
    """A coarse scan through the whole report path: per clock and controller the scan's
    pattern, the scan-based maximum and the numbers at it; the report files."""
    cfg = ReproduceConfig(ratio_step=0.5, ratio_max=1.0, clocks=("step",),
                          controllers=("s2", "s4"), workers=1, figures=False)
    rep = reproduce(cfg, out=tmp_path, progress=False)
    st = rep["clocks"]["step"]["stabilizers"]
    for key in ("s2", "s4"):
        e = st[key]
        assert len(e["scan"]["pattern"]) == 3
        assert e["max_push_ratio"] == max_push_ratio(cfg.ratios, e["scan"]["recovered"])
        if e["max_push_ratio"]:
            r = e["max_push_ratio"]
            assert e["delivered_impulse_Ns"] == pytest.approx([10 * r, -10 * r, -10 * r],
                                                              rel=1e-12)
    assert rep["degenerate_plans_total"] == 0
    md = (tmp_path / "report.md").read_text()
    assert "step clock" in md and "Pass/fail pattern" in md
    assert json.loads((tmp_path / "report.json").read_text())["clocks"]["step"]
    assert (tmp_path / "push_scan.png").stat().st_size > 5_000
    assert markdown(rep) == md


@pytest.mark.slow
def test_reproduce_full(tmp_path):
    """The full report (both clocks, 0 … 3 in 0.05, every controller). What it pins, from the
    issue's goals: on the step clock the thesis's ranking S4 > S3 > S1 > S2 holds and S1–S4 are
    each within 25 points of 90/50/130/140 %; on the printed clock S3 never settles, so the
    ranking does not hold; no degenerate plan is executed; every miss has a reason."""
    rep = reproduce(ReproduceConfig(figures=False), out=tmp_path, progress=False)
    step, printed = rep["clocks"]["step"], rep["clocks"]["printed"]
    assert step["ranking"]["holds"] is True
    for key, th in (("s1", 0.9), ("s2", 0.5), ("s3", 1.3), ("s4", 1.4)):
        assert abs(step["stabilizers"][key]["max_push_ratio"] - th) <= 0.25 + 1e-9, key
    assert printed["stabilizers"]["s3"]["max_push_ratio"] is None
    assert printed["ranking"]["holds"] is False
    assert rep["degenerate_plans_total"] == 0
    for c in rep["claims"]:
        for clock in ("printed", "step"):
            assert c[clock]["holds"] or c[clock]["why"], c
    assert (tmp_path / "push_scan.png").stat().st_size > 10_000


def test_reproduce_refuses_existing_output(tmp_path, capsys):
    d = tmp_path / "exists"
    d.mkdir()
    (d / "x").write_text("keep me")
    assert main(["reproduce", "--out", str(d)]) == 2
    assert "exists" in capsys.readouterr().err
    assert (d / "x").read_text() == "keep me"


def test_reproduce_cli_bad_clock(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--clock", "tick"]) == 2
    assert "--clock = 'tick'" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err


def test_walk_cli_bad_push_and_step(capsys):
    assert main(["walk", "--plant", "torso", "--push", "-1"]) == 2
    assert "push ratio" in capsys.readouterr().err
    assert main(["walk", "--steps", "5", "--push", "1", "--push-step", "9"]) == 2
    assert "beyond the run" in capsys.readouterr().err


def test_walk_cli_json_only_stdout(tmp_path):
    p = subprocess.run([sys.executable, "-m", "pinwalk.cli", "walk", "--plant", "torso",
                        "--stabilizer", "s2", "--steps", "8", "--json",
                        "--out", str(tmp_path / "run")],
                       capture_output=True, text=True, check=True, cwd=tmp_path)
    data = json.loads(p.stdout)
    assert data["summary"]["steps"] == 8 and len(data["steps"]) == 8
    assert math.isfinite(data["summary"]["delivered_impulse_Ns"][0])


def test_reproduce_on_the_dask_engine_gives_the_same_rows():
    """``workers`` > 1 runs the walks on the Dask engine of the sweeps (a local cluster of
    processes): the same summaries as the walks in this process, bit for bit (compared as
    their JSON text, NaN included)."""
    from pinwalk.output.files import jsonable
    from pinwalk.progress import Progress
    from pinwalk.studies.reproduce import _map

    kw = {"ratio_step": 0.5, "ratio_max": 1.0, "clocks": ("step",),
          "controllers": ("s2", "optimal_online"), "figures": False}
    rows = {}
    for workers in (1, 2):
        cfg = ReproduceConfig(workers=workers, **kw)
        tasks = [(("scan", "step", k, r), k, "step", r, ReproduceConfig(workers=1, **kw),
                  "benchmark", {}) for k in cfg.controllers for r in cfg.ratios]
        with Progress(len(tasks), "t", enabled=False) as bar:
            rows[workers] = _map(tasks, cfg, bar)
    assert len(rows[1]) == 6
    assert set(rows[1]) == set(rows[2])
    for tag, r in rows[1].items():
        assert json.dumps(jsonable(r), sort_keys=True) == \
            json.dumps(jsonable(rows[2][tag]), sort_keys=True), tag
