"""The thesis's motion constraints (3-37)–(3-40) with the robot's own numbers (issue 15 item 3):
the reach of its legs and the swing speed its joint speed limits allow, flagged per step."""

import json
import math

import numpy as np
import pytest

from pinwalk.gait import StepRecord, robot_limit_flags, walk
from pinwalk.multibody.model import PostureTargets
from pinwalk.plants import make_plant
from pinwalk.plants.base import InitialState, StepLimits
from pinwalk.plants.robot import RobotPlant
from pinwalk.stabilizers import make_stabilizer
from pinwalk.studies.runner import WalkSpec, run, write_run

STANDING = InitialState(x0=0.0, xd0=0.0, z_swing=0.15, z_stance=-0.15)


@pytest.fixture(scope="module")
def plant():
    return RobotPlant()


def test_reach_is_the_straight_leg_from_the_walking_hip_height(plant):
    """D_max = √(ℓ² − z_hip²) (3-37 with the robot's leg): from the model's frames directly."""
    r = plant.robot
    q = r.q_walking
    ell = float(np.linalg.norm(r.frame_position(r.neutral(), "left_hip")
                               - r.frame_position(r.neutral(), "left_sole")))
    z_hip = float(r.frame_position(q, "left_hip")[2])
    # the same closed form from independently read frames: equal to round-off
    assert plant.step_limits.D_max_m == pytest.approx(math.sqrt(ell**2 - z_hip**2), rel=1e-12)
    assert 0.3 < plant.step_limits.D_max_m < ell


def test_swing_speed_bound_matches_a_finite_difference_of_the_leg_ik(plant):
    """The joint rates per unit foot speed that define V̄_swing,max (J⁻¹ at the swing apex)
    against moving the raised sole ±δ horizontally by the plant's own Gauss-Newton IK: the
    central difference is exact to O(δ²) ~ 1e-8 relative, the IK converges to 1e-12 m."""
    r = plant.robot
    q0 = r.solve_posture(PostureTargets(step_length_m=0.0, com_height_m=plant.walker.h))
    q0 = plant._lift_foot(q0, "left", plant.params.clearance_m)
    names = ["left_hip", "left_knee", "left_ankle"]
    cols = [r.idx_q[n] for n in names]
    delta = 1e-4

    def moved(dx):
        q = q0.copy()
        target = r.sole_pose(q0, "left") + np.array([dx, 0.0, 0.0])
        vcols = [r.idx_v[n] for n in names]
        for _ in range(50):
            err = target - r.sole_pose(q, "left")
            if float(err @ err) < 1e-26:
                break
            J = r.frame_jacobian_planar(q, "left_sole")[:, vcols]
            q[cols] += np.linalg.solve(J, err)
        return q[cols]

    rate = np.abs((moved(delta) - moved(-delta)) / (2 * delta))
    vmax = np.array([r.v_max[list(r.actuated_v).index(r.idx_v[n])] for n in names])
    expected = float(np.min(vmax / (RobotPlant.QUINTIC_PEAK_FACTOR * rate)))
    assert plant.step_limits.V_swing_max_mps == pytest.approx(expected, rel=1e-6)
    assert plant.step_limits.limiting_joint in ("hip", "knee", "ankle")


def test_flags_compare_each_constraint_with_its_bound():
    lim = StepLimits(D_max_m=0.4, V_swing_max_mps=2.0)
    rec = StepRecord(i=1, z_i=0.0, t_start_s=0.0, p0=0.0, q0=0.0)
    rec.D1, rec.D2, rec.V_swing = 0.4, -0.4, -2.0
    assert robot_limit_flags(rec, lim) == []
    rec.D1, rec.D2, rec.V_swing = 0.4 + 1e-9, -0.4 - 1e-9, 2.0 + 1e-9
    assert robot_limit_flags(rec, lim) == ["D1", "D2", "V_swing"]
    rec.D1, rec.D2, rec.V_swing = 0.0, 0.0, math.inf  # a step no longer than T_0
    assert robot_limit_flags(rec, lim) == ["V_swing"]


def test_point_masses_have_no_robot_flags():
    r = walk(make_plant("swm"), make_stabilizer("s2"),
             InitialState(x0=-0.1, xd0=1.0, z_swing=-0.2, z_stance=0.0), 3)
    assert len(r.completed_steps) == 3
    assert all(s.robot_limits == [] for s in r.steps)


@pytest.mark.slow
def test_steps_json_and_summary_carry_the_flags(tmp_path):
    """From standing the optimal controller's second step ends with the CoM 0.46 m ahead of
    the trailing foot (D1), beyond the 0.40 m the legs reach: that step is flagged in
    steps.json and counted in summary.json."""
    spec = WalkSpec(plant="robot", stabilizer="optimal", steps=4)
    wr = run(spec, progress=False)
    write_run(wr, tmp_path, replay=False)
    steps = json.loads((tmp_path / "steps.json").read_text())
    steps = steps["steps"] if isinstance(steps, dict) else steps
    summary = json.loads((tmp_path / "summary.json").read_text())
    summary = summary.get("summary", summary)
    lim = wr.plant.step_limits
    counts = {"D1": 0, "D2": 0, "V_swing": 0}
    for s in steps:
        want = [k for k, val, bound in (("D1", s["D1"], lim.D_max_m),
                                        ("D2", s["D2"], lim.D_max_m),
                                        ("V_swing", s["V_swing"], lim.V_swing_max_mps))
                if abs(val) > bound]
        assert s["robot_limits"] == want, s
        for k in want:
            counts[k] += 1
    assert summary["robot_limits"]["steps"] == counts
    assert summary["robot_limits"]["D_max_m"] == pytest.approx(lim.D_max_m)
    assert counts["D1"] >= 1
