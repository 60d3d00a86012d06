"""`pinwalk reproduce`: the thesis push benchmark on the torso walker."""

import json
import subprocess
import sys
import time

import pytest

from pinwalk.cli import main
from pinwalk.params import PushSpec
from pinwalk.studies.reproduce import KINEMATIC, ReproduceConfig, _run, max_push_ratio, reproduce
from pinwalk.studies.scenarios import backward_initial_state, benchmark_initial_state


def test_scenario_A_optimal_respects_every_constraint():
    """Ch. 4 Scenario A: S4's start, 120 % push in step 7: the optimal controller (online, as its
    index U(T, L, t) is defined) recovers and violates none of |L| < L_max, |D1|, |D2| < L_max/2,
    |V̄_swing| < V_max, T > T_min(L) at any of the 20 steps, measured on the torso walker."""
    cfg = ReproduceConfig()
    r = _run("optimal", benchmark_initial_state("optimal", physical=True), PushSpec(1.2), cfg)
    assert not r.fell
    assert r.steps_to_recover is not None
    assert r.violation_counts() == {"L_max": 0, "T_min": 0, "D1": 0, "D2": 0, "V_swing": 0}


def test_scenario_B_optimal_backward_start_without_violations():
    """Ch. 4 Scenario B: from (p, q) ≈ (0.57, −0.37) the optimal controller reaches the forward
    cycle, stepping backward first, with every kinematic constraint respected."""
    r = _run("optimal", backward_initial_state(physical=True), None, ReproduceConfig())
    assert not r.fell and r.steps_to_converge is not None
    assert r.steps[0].L < 0
    v = r.violation_counts()
    assert all(v[k] == 0 for k in KINEMATIC), v


def test_max_push_bisection_brackets_the_answer():
    """The bisection result r is tolerated and r + resolution is not (monotone bracket)."""
    from pinwalk.studies.reproduce import tolerated

    cfg = ReproduceConfig()
    r = max_push_ratio("s2", cfg)
    assert tolerated("s2", r, cfg)
    assert not tolerated("s2", r + cfg.resolution + 1e-9, cfg)


@pytest.mark.slow
def test_reproduce_report(tmp_path):
    """The full report: JSON fields, the thesis numbers beside ours, the orderings that hold.

    The thesis ranks S4 > S3 > S1 > S2. pinwalk reproduces S4 > S1 > S2 and the optimal
    controller's ≥ 120 % without violations; S3 falls out of the ranking (see the report's
    assumptions: spec ch3 A9), which this test pins so a change in that finding is noticed.
    """
    out = tmp_path / "rep"
    out.mkdir()
    cpu0 = time.process_time()
    rep = reproduce(out=out, progress=False)
    cpu_s = time.process_time() - cpu0
    st = rep["stabilizers"]
    for name in ("s1", "s2", "s3", "s4", "optimal"):
        e = st[name]
        for key in ("max_push_ratio", "steps_to_converge", "steps_to_recover", "violations",
                    "thesis"):
            assert key in e
    assert st["s4"]["max_push_ratio"] > st["s1"]["max_push_ratio"] > st["s2"]["max_push_ratio"]
    assert st["optimal"]["max_push_ratio"] >= 1.2
    assert st["optimal"]["scenario_A"]["violations"] == {}
    assert rep["ranking"]["holds"] is False
    # its cost bounded in CPU time: the wall time (rep["runtime_s"], 30 s on an idle 2-core
    # machine) is 4x that when the machine is shared (483 s measured), the CPU time is not
    assert rep["runtime_s"] > 0 and cpu_s < 120
    assert (out / "report.md").read_text().count("|") > 50
    assert json.loads((out / "report.json").read_text())["stabilizers"]["s1"]["thesis"]
    assert (out / "scenario_A_phase_plane.png").stat().st_size > 10_000


def test_reproduce_refuses_existing_output(tmp_path, capsys):
    d = tmp_path / "exists"
    d.mkdir()
    (d / "x").write_text("keep me")
    assert main(["reproduce", "--out", str(d)]) == 2
    assert "exists" in capsys.readouterr().err
    assert (d / "x").read_text() == "keep me"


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
