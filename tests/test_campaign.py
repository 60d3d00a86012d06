"""The push campaign (pinwalk.studies.campaign): seeded cases, limit and QP counts from a walk's
log, fall causes, a resumable report, the script's one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from pinwalk.cli import build_parser
from pinwalk.errors import ParameterError
from pinwalk.multibody.model import load_robot
from pinwalk.multibody.simulator import FALL_KINDS
from pinwalk.plants.robot import QP_STATUS_CODES
from pinwalk.stabilizers import STABILIZERS
from pinwalk.studies.campaign import (
    PHYSICAL_FALLS,
    CampaignConfig,
    check_walk,
    fall_kind,
    rerun_command,
    run_campaign,
)
from pinwalk.studies.cluster import ClusterSpec
from pinwalk.studies.sweep import reason_kind

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "push_campaign.py"


def test_cases_are_seeded_per_index_and_cover_their_ranges():
    cfg = CampaignConfig(seed=7, cases=2000, push_ratio_max=1.5, push_step_min=3,
                         push_step_max=6, push_t_max_s=0.3)
    draws = [cfg.draw(i) for i in range(cfg.cases)]
    assert draws[5] == CampaignConfig(seed=7, cases=10, push_ratio_max=1.5, push_step_min=3,
                                      push_step_max=6, push_t_max_s=0.3).draw(5)
    assert draws[5] != CampaignConfig(seed=8, push_ratio_max=1.5, push_step_min=3,
                                      push_step_max=6, push_t_max_s=0.3).draw(5)
    assert {d.stabilizer for d in draws} == set(STABILIZERS)
    assert {d.push_step for d in draws} == {3, 4, 5, 6}
    r = np.array([d.push_ratio for d in draws])
    t = np.array([d.push_t_s for d in draws])
    assert r.min() >= 0 and r.max() <= 1.5 and t.min() >= 0 and t.max() <= 0.3
    # uniform: 2000 draws put each half of the range within 5 sigma (sigma = sqrt(2000)/2)
    assert abs((r < 0.75).sum() - 1000) < 5 * np.sqrt(2000) / 2


@pytest.mark.parametrize("kw", [{"cases": 0}, {"seed": -1}, {"seed": 1.5},
                                {"push_step_min": 0}, {"push_step_min": 5, "push_step_max": 4},
                                {"push_step_max": 20}, {"stabilizers": ()},
                                {"stabilizers": ("s9",)}, {"robot": "moon"},
                                {"push_ratio_max": 0.0}, {"q_tol_rad": -1e-3}])
def test_bad_config_raises(kw):
    with pytest.raises(ParameterError):
        CampaignConfig(**kw)


@pytest.mark.parametrize("reason,kind", [
    ("numerical_failure: |v[right_knee]| = 131 > 100 at t = 1.1310 s", "numerical_failure"),
    ("numerical_failure: non-finite velocity v[x] = nan at t = 0.5000 s", "numerical_failure"),
    ("penetration: left_toe is 12.0 mm in the ground (> 10.0 mm) at t = 1.0000 s",
     "numerical_failure"),
    ("fall: left_knee touched the ground (z = 10.0 mm < 20.0 mm) at t = 2.0000 s",
     "body_contact"),
    ("fall: pelvis height 0.300 m < 0.400 m at t = 2.0000 s; left_knee upper stop", "pelvis_low"),
    ("diverged: |x - z_i| = 3.1 m, |xd| = 2 m/s", "diverged"),
    ("stalled: step 4 lasted more than 5 s", "stalled"),
    ("no executable step: from (p, q) = (0.1, 0.2) m the stabilizer found no (T, L)",
     "no_executable_step"),
    ("something new", "other")])
def test_fall_kind_from_the_reason(reason, kind):
    assert reason_kind(reason) == kind
    assert fall_kind(SimpleNamespace(fell=True, fall_reason=reason)) == kind


def test_fall_kinds_are_the_simulators_and_numerical_failures_are_not_falls():
    assert set(PHYSICAL_FALLS) == set(FALL_KINDS)
    assert fall_kind(SimpleNamespace(fell=False, fall_reason=None)) is None
    assert fall_kind(SimpleNamespace(fell=False, fall_reason="numerical_failure: |v| = 200",
                                     numerical_failure=True)) == "numerical_failure"


def test_check_walk_counts_exactly_the_ticks_beyond_the_tolerances():
    robot = load_robot()
    n = 10
    q = np.zeros((n, robot.nq))
    v = np.zeros((n, robot.nv))
    q[:, robot.actuated_q] = 0.5 * (robot.q_min + robot.q_max)
    k = 1                                             # left knee
    jq, jv = robot.actuated_q[k], robot.actuated_v[k]
    q[2, jq] = robot.q_max[k] + 2e-3                  # outside by 2 mrad: counted
    q[3, jq] = robot.q_max[k] + 0.5e-3                # inside the 1 mrad tolerance
    q[4, robot.actuated_q[5]] = robot.q_min[5] - 0.1  # right ankle, 0.1 rad below
    v[5, jv] = 1.02 * robot.v_max[k]                  # 2 % above: counted
    v[6, jv] = -1.005 * robot.v_max[k]                # 0.5 % above: not
    v[7, 0] = np.nan                                  # a non-finite tick is not a limit tick
    status = np.zeros(n, int)
    status[0] = -1
    fb = np.zeros(n, bool)
    status[[3, 4]] = QP_STATUS_CODES["solved_without_torque_limits"]
    fb[[3, 4]] = True
    status[8], fb[8] = 99, True                       # another status
    forces = np.zeros((n, 4, 2))
    forces[4:, 0:2, 1] = 300.0                        # the left foot touches down at tick 4
    res = SimpleNamespace(signals={"robot_q": q, "robot_v": v, "qp_status": status,
                                   "qp_fallback": fb, "t": 1e-3 * np.arange(1, n + 1),
                                   "contact_forces": forces})
    c = check_walk(res, robot, q_tol_rad=1e-3, v_tol=0.01)
    # ticks 4..23 are within 20 ms of that impact: tick 4 (ankle) and tick 5 (knee speed)
    assert c["impacts"] == 1
    assert c["q_limit_ticks_near_impact"] == 1 and c["v_limit_ticks_near_impact"] == 1
    assert c["ticks"] == n and c["nonfinite_ticks"] == 1
    assert c["q_limit_ticks"] == 2 and c["v_limit_ticks"] == 1
    assert c["q_limit_ticks_by_joint"] == {"left_knee": 1, "right_ankle": 1}
    assert c["v_limit_ticks_by_joint"] == {"left_knee": 1}
    assert c["q_excess_max_rad"] == pytest.approx(0.1, abs=1e-12)
    assert c["v_ratio_max"] == pytest.approx(1.02, abs=1e-12)
    assert c["qp_fallbacks"] == {"solved_without_torque_limits": 2, "other": 1}


@pytest.mark.slow
def test_campaign_reports_resumes_and_extends(tmp_path):
    kw = dict(seed=3, stabilizers=("s2", "optimal"), push_ratio_max=1.0, push_step_min=1,
              push_step_max=2, steps=4)
    serial = ClusterSpec(in_process=True)
    a = run_campaign(CampaignConfig(cases=3, **kw), tmp_path, cluster=serial, progress=False)
    assert a["cases"] == 3 and a["n_computed"] == 3 and a["complete"]
    assert sum(a["outcomes"].values()) == 3
    assert sum(a["outcomes_by_stabilizer"][s].get(o, 0) for s in ("s2", "optimal")
               for o in a["outcomes"]) == 3
    rows = [json.loads(x) for x in (tmp_path / "campaign.jsonl").read_text().splitlines()[1:]]
    assert a["q_limit_ticks"] == sum(r["q_limit_ticks"] for r in rows)
    assert a["ticks"] == sum(r["ticks"] for r in rows) and all(r["ticks"] > 100 for r in rows)
    assert a["numerical_failures"] == sum(r["outcome"] == "numerical_failure" for r in rows)
    assert all(r["walk_s"] > 0 for r in rows)
    assert set(a["goals"]) == {"cases", "q_limit_ticks", "v_limit_ticks",
                               "numerical_failures", "falls_without_physical_cause"}
    assert json.loads((tmp_path / "report.json").read_text())["cases"] == 3
    by = a["limit_ticks_by_outcome"]
    assert set(by) == set(a["outcomes"])
    assert sum(b["cases"] for b in by.values()) == 3
    assert sum(b["v_limit_ticks"] for b in by.values()) == a["v_limit_ticks"]
    assert sum(b["v_limit_ticks"] - b["v_limit_ticks_outside_impacts"]
               for b in by.values()) == a["v_limit_ticks_near_impact"]
    b = run_campaign(CampaignConfig(cases=3, **kw), tmp_path, cluster=serial, progress=False)
    assert b["n_computed"] == 0 and b["n_stored"] == 3
    c = run_campaign(CampaignConfig(cases=4, **kw), tmp_path, cluster=serial, progress=False)
    assert c["n_computed"] == 1 and c["cases"] == 4
    again = [json.loads(x) for x in (tmp_path / "campaign.jsonl").read_text().splitlines()[1:4]]
    assert again == rows                             # extending recomputes nothing
    with pytest.raises(ParameterError, match="different parameters"):
        run_campaign(CampaignConfig(cases=4, **{**kw, "seed": 4}), tmp_path, cluster=serial,
                     progress=False)


def test_script_bad_input_is_one_line_exit_2(tmp_path):
    for args in (["--push-steps", "2-9"], ["--stabilizer", "s9", "--scheduler", "x:1"]):
        r = subprocess.run([sys.executable, str(SCRIPT), *args, "--out", str(tmp_path / "c")],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and r.stderr.count("\n") == 1, (args, r.stderr)
        assert "Traceback" not in r.stderr
    assert not (tmp_path / "c").exists()


def test_rerun_command_gives_pinwalk_walk_the_case_exactly():
    cfg = CampaignConfig(seed=5, cases=10)
    c = cfg.draw(7)
    row = {"stabilizer": c.stabilizer, "push_ratio": c.push_ratio, "push_step": c.push_step,
           "push_t_s": c.push_t_s}
    argv = rerun_command(row, cfg).split()
    assert argv[:2] == ["pinwalk", "walk"]
    a = build_parser().parse_args(argv[1:])
    assert (a.plant, a.robot, a.stabilizer, a.steps, a.dt) == ("robot", cfg.robot,
                                                               c.stabilizer, cfg.steps, cfg.dt)
    assert (a.push, a.push_step, a.push_t) == (c.push_ratio, c.push_step, c.push_t_s)  # exact
    assert a.armature in (None, True)                  # the walk's default: with armature
    rigid = CampaignConfig(seed=5, cases=10, armature=False)
    assert build_parser().parse_args(rerun_command(row, rigid).split()[1:]).armature is False


def test_controller_overrides_reach_every_walk_header_and_rerun_command(monkeypatch):
    """``--wbc-param`` / ``--plant-param`` of the campaign: in its header (absent when not
    given, so stored campaigns resume), in each case's walk, and in the rerun command, which
    parses back to the same values."""
    from pinwalk.multibody.mujoco_sim import overrides_from_options
    from pinwalk.multibody.wbc import WbcParams
    from pinwalk.plants.robot import RobotPlantParams

    assert "wbc_overrides" not in CampaignConfig().header()
    cfg = CampaignConfig(seed=5, cases=10, wbc_overrides={"w_torso": 3.0,
                                                          "a_brake_swing_radps2": (1.5, 2.0, 3.0)},
                         plant_overrides={"kd_angular": 10.0})
    assert cfg.header()["plant_overrides"] == {"kd_angular": 10.0}
    c = cfg.draw(7)
    row = {"stabilizer": c.stabilizer, "push_ratio": c.push_ratio, "push_step": c.push_step,
           "push_t_s": c.push_t_s}
    a = build_parser().parse_args(rerun_command(row, cfg).split()[1:])
    assert overrides_from_options(WbcParams, a.wbc_param, "--wbc-param") == cfg.wbc_overrides
    assert overrides_from_options(RobotPlantParams, a.plant_param, "--plant-param") == \
        cfg.plant_overrides
    with pytest.raises(ParameterError, match="w_torso"):
        CampaignConfig(wbc_overrides={"w_torso": -1.0})
    # each case's walk is built from a WalkSpec that carries them (stopped before it walks)
    import pinwalk.studies.campaign as campaign_module

    seen = {}

    def built(spec, robot=None):
        seen["wbc"], seen["plant"] = spec.wbc_overrides, spec.plant_overrides
        raise StopIteration

    monkeypatch.setattr(campaign_module, "prepare", built)
    with pytest.raises(StopIteration):
        campaign_module.campaign_cases(cfg, [0])
    assert seen == {"wbc": cfg.wbc_overrides, "plant": cfg.plant_overrides}
