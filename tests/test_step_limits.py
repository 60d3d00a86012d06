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


def test_swing_speed_bound_is_where_the_reference_reaches_a_joint_speed_limit(plant):
    """V̄_swing,max is the mean relative swing speed at which the plant's own swing reference
    (cycle step, still pelvis) asks the limiting joint for exactly its speed limit. Checked
    independently of the bound's Jacobian solve: the cycle step's reference re-timed to
    T* = 2D / V̄_swing,max, followed by the test's own Gauss-Newton IK, joint rates by central
    differences of the IK positions (±δ = 1e-5 s: error O(δ²·q⃛) ~ 1e-6 relative; IK to 1e-12 m)
    at the bound's sample fractions. The peak |q̇_j| / v_max,j is 1 to that error, and the
    reference at 0.9 T* (10 % faster) asks some joint for more than its limit."""
    from pinwalk.multibody.catalogue import cycle_for
    from pinwalk.multibody.swing import SwingTrajectory

    r = plant.robot
    p = plant.params
    lim = plant.step_limits
    cyc = cycle_for(r)
    D = 0.5 * cyc.L_c
    T_star = 2.0 * D / lim.V_swing_max_mps
    q0 = r.solve_posture(PostureTargets(step_length_m=0.0, com_height_m=plant.walker.h))
    names = ["left_hip", "left_knee", "left_ankle"]
    cols, vcols = [r.idx_q[n] for n in names], [r.idx_v[n] for n in names]
    vmax = np.array([r.v_max[list(r.actuated_v).index(r.idx_v[n])] for n in names])
    x0 = r.sole_pose(q0, "left")

    def ik(q, target):
        q = q.copy()
        for _ in range(50):
            err = target - r.sole_pose(q, "left")
            if float(err @ err) < 1e-24:
                break
            J = r.frame_jacobian_planar(q, "left_sole")[:, vcols]
            q[cols] += np.linalg.solve(J, err)
        return q

    def peak_ratio(T):
        sw = SwingTrajectory(p.clearance_m, p.v_touchdown, profile=p.swing_profile,
                             ramp_fraction=p.swing_ramp_fraction)
        start = x0 - np.array([D, 0.0, 0.0])
        sw.start(start, 0.0, T, x0[0] + D)
        # positions only (no reference velocity): sample t − δ, t + δ in increasing time
        q, worst, delta = ik(q0, start), np.zeros(3), 1e-5
        for f in np.linspace(0.0, 1.0, RobotPlant.SWING_SAMPLES + 1)[1:-1]:
            qs = []
            for t in (f * T - delta, f * T + delta):
                q = ik(q, sw.update(float(t), T, x0[0] + D)[0])
                qs.append(q[cols])
            worst = np.maximum(worst, np.abs(qs[1] - qs[0]) / (2 * delta) / vmax)
        return worst

    w = peak_ratio(T_star)
    k = ["hip", "knee", "ankle"].index(lim.limiting_joint)
    assert w[k] == pytest.approx(1.0, abs=1e-4)
    assert np.all(w <= 1.0 + 1e-4)
    assert np.max(peak_ratio(0.9 * T_star)) > 1.05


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
    """From standing, pushed 1.5 × in step 2, S4 asks for L_max in its shortest time in steps
    3 and 4, with the CoM beyond the stance leg's reach at touchdown: steps.json has the
    asked plan (L_asked, T_asked: the constraints it breaks are ``projected``) beside the
    executed one (L_plan, T_plan, feasible); the measured steps beyond the robot's limits
    (a step ends where the foot lands) are flagged and counted in summary.json."""
    from pinwalk.lipm.feasibility import StepFeasibility

    spec = WalkSpec(plant="robot", stabilizer="s4", steps=4, push_ratio=1.5, push_step=2)
    wr = run(spec, progress=False)
    write_run(wr, tmp_path, replay=False)
    steps = json.loads((tmp_path / "steps.json").read_text())
    steps = steps["steps"] if isinstance(steps, dict) else steps
    summary = json.loads((tmp_path / "summary.json").read_text())
    summary = summary.get("summary", summary)
    st = wr.stabilizer
    F = StepFeasibility(wr.plant.step_limits, st.limits, st.omega, 3 * st.T_c)
    L_prev = wr.init.L_prev
    n_projected = 0
    for s in steps:
        if s["projected"]:
            n_projected += 1
            inf = s["info"]
            assert F.violations(inf["L_asked"], inf["T_asked"], s["p0"], s["q0"],
                                L_prev) == s["projected"]
            assert F.feasible(inf["L_plan"], inf["T_plan"], s["p0"], s["q0"], L_prev)
        else:
            assert "L_asked" not in s["info"]
        L_prev = s["L"]
    assert n_projected >= 1 and summary["projected_steps"] == n_projected
    lim = wr.plant.step_limits
    counts = {"D1": 0, "D2": 0, "V_swing": 0}
    for s in steps:
        want = [k for k, val, bound in (("D1", s["D1"], lim.D1_max_m(s["xdT"])),
                                        ("D2", s["D2"], lim.D_max_m),
                                        ("V_swing", s["V_swing"], lim.V_swing_max_mps))
                if abs(val) > bound]
        assert s["robot_limits"] == want, s
        for k in want:
            counts[k] += 1
    assert summary["robot_limits"]["steps"] == counts
    assert summary["robot_limits"]["D_max_m"] == pytest.approx(lim.D_max_m)
    assert counts["D1"] >= 1
