"""Talos (example-robot-data, offline) as planar robots of the registry (pinwalk.multibody.catalogue):
``talos_legs`` (legs + pelvis) and ``talos`` (the whole robot, upper body locked)."""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from limits import assert_within_joint_limits
from markers import needs_erd

from pinwalk.errors import ModelError
from pinwalk.multibody import catalogue as robots
from pinwalk.multibody.model import ACTUATED_JOINTS, BASE_JOINTS, CONTACT_POINTS, load_robot


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos_legs")


@needs_erd
def test_loads_from_installed_files_reduced_to_the_planar_nine_dof(talos):
    m = talos.model
    assert (m.nq, m.nv) == (9, 9)
    kinds = [m.joints[m.getJointId(n)].shortname() for n in BASE_JOINTS]
    assert kinds == ["JointModelPX", "JointModelPZ", "JointModelRY"]
    assert all("Composite" not in j.shortname() for j in m.joints)
    assert "example-robot-data" in talos.urdf and talos.urdf.endswith("talos_reduced.urdf")
    # the six pitch joints under their canonical keys; the lateral joints are gone
    assert talos.joint_names["left_hip"] == "leg_left_3_joint"
    assert talos.joint_names["right_ankle"] == "leg_right_5_joint"
    for n in ("leg_left_1_joint", "leg_left_2_joint", "leg_left_6_joint", "torso_1_joint"):
        assert not m.existJointName(n)
    for n in ACTUATED_JOINTS:
        assert m.joints[m.getJointId(talos.joint_names[n])].shortname() == "JointModelRY"
    # example-robot-data's talos_legs is 48.7 kg (legs + pelvis, shared notes §4)
    assert talos.mass == pytest.approx(48.687, abs=1e-2)
    np.testing.assert_allclose(talos.tau_max, [160, 300, 160, 160, 300, 160])
    assert talos.visual_model.ngeoms > 0  # meshes found through package_dirs


@needs_erd
def test_canonical_frames_exist(talos):
    q = talos.q_walking
    names = set(talos.frame_ids)
    assert set(CONTACT_POINTS) <= names
    assert {"left_sole", "right_sole", "torso", "pelvis", "left_knee", "right_knee"} <= names
    for side in ("left", "right"):
        heel = talos.frame_position(q, f"{side}_heel")
        toe = talos.frame_position(q, f"{side}_toe")
        sole = talos.frame_position(q, f"{side}_sole")
        assert np.linalg.norm(toe - heel) == pytest.approx(0.21, abs=1e-12)
        np.testing.assert_allclose(sole, 0.5 * (heel + toe), atol=1e-12)
        # the alias sits exactly on Talos' own sole frame
        np.testing.assert_allclose(sole, talos.frame_position(q, f"{side}_sole_link"), atol=0)
    assert talos.frame_position(q, "pelvis")[1] == pytest.approx(0.0, abs=1e-12)


@needs_erd
def test_foot_length_matches_the_collision_box_of_the_urdf():
    share = robots.erd_share_dir()
    root = ET.parse(share / "example-robot-data/robots/talos_data/robots/"
                    "talos_reduced_box.urdf").getroot()
    link = next(lk for lk in root.iter("link") if lk.get("name") == "leg_left_6_link")
    box = link.find("collision/geometry/box")
    x_len = float(box.get("size").split()[0])
    x_c = float(link.find("collision/origin").get("xyz").split()[0])
    f = robots.describe("talos_legs").feet["left"]
    assert (f.heel_x_m, f.toe_x_m) == pytest.approx((x_c - x_len / 2, x_c + x_len / 2))


@needs_erd
def test_postures_gait_and_limits_derived_from_the_robot(talos):
    # h = CoM height of the SRDF half_sitting (lateral joints at 0)
    assert talos.com_height == pytest.approx(0.6185, abs=1e-3)
    assert talos.leg_length_m == pytest.approx(0.38 + 0.325 + 0.107, abs=1e-9)
    c, _ = talos.com(talos.q_walking)
    assert c[2] == pytest.approx(talos.com_height, abs=1e-9)
    cyc, lim, w = robots.cycle_for(talos), robots.limits_for(talos), robots.walker_for(talos)
    h = talos.com_height
    assert w.h == h and w.g == 9.8
    assert cyc.L_c == pytest.approx(0.5 * h) and cyc.T_c == pytest.approx(0.4 * math.sqrt(h))
    assert (lim.dz_min, lim.dz_max) == (-0.105, 0.105)
    assert lim.L_max == pytest.approx(min(0.75 * h, talos.step_reach_m))
    cyc.check_feasible(lim)
    np.testing.assert_allclose(talos.sole_pose(talos.q_walking, "left"), [cyc.L_c / 2, 0, 0],
                               atol=1e-9)


def test_seven_link_gait_is_the_thesis_one():
    r = load_robot("seven_link")
    assert robots.cycle_for(r) == robots.THESIS_CYCLE
    assert robots.limits_for(r) == robots.THESIS_LIMITS
    assert robots.walker_for(r).h == 1.0
    assert r.joint_names["left_hip"] == "left_hip"


def test_unknown_robot_lists_the_available_ones():
    with pytest.raises(ModelError, match="'atlas'.*available: seven_link, talos_legs, talos"):
        load_robot("atlas")
    with pytest.raises(ModelError, match="available: seven_link, talos_legs, talos"):
        robots.describe("nao")


@needs_erd
def test_description_lacking_a_foot_frame_names_it():
    d = robots.describe("talos_legs")
    bad = dataclasses.replace(d, feet={**d.feet, "left": dataclasses.replace(
        d.feet["left"], sole_frame="left_foot_plate")})
    with pytest.raises(ModelError, match=r"lacks required frames .*'left_foot_plate'"):
        load_robot(description=bad)
    with pytest.raises(ModelError, match=r"lacks the foot of side\(s\) \['right'\]"):
        dataclasses.replace(d, feet={"left": d.feet["left"]})


@needs_erd
def test_description_with_wrong_heel_offset_is_caught():
    d = robots.describe("talos_legs")
    f = d.feet["right"]
    bad = dataclasses.replace(d, feet={**d.feet, "right": dataclasses.replace(
        f, heel_frame="right_sole_link")})  # the "heel" frame would be the sole centre
    with pytest.raises(ModelError, match="right_heel"):
        load_robot(description=bad)


@needs_erd
@pytest.mark.slow
def test_talos_walks_without_falling():
    from pinwalk.gait import walk
    from pinwalk.plants.base import InitialState
    from pinwalk.plants.robot import RobotPlant
    from pinwalk.stabilizers import make_stabilizer

    # the rigid-body legs: with the rotor inertia (the default model) this walk has 2 ticks
    # more than 1 % above a velocity limit outside touchdowns (measured; issue 15)
    r = load_robot("talos_legs", armature=False)
    w, lim, cyc = robots.walker_for(r), robots.limits_for(r), robots.cycle_for(r)
    d = 0.3 * cyc.L_c
    res = walk(RobotPlant(r, w),
               make_stabilizer("s2", cycle=cyc, walker=w, limits=lim),
               InitialState(x0=0.0, xd0=0.0, z_swing=d, z_stance=-d), 10)
    assert not res.fell, res.fall_reason
    assert len(res.completed_steps) == 10
    assert_within_joint_limits(res.signals, r)


# ----------------------------------------------------------------------------- full Talos
TALOS_DIR = "example-robot-data/robots/talos_data"
TALOS_PUSH_TOO_HARD = (
    "On Talos's slower gait (catalogue: 0.7 x the Froude-scaled step in 1.3 x the time) the "
    "optimal controller does not recover the mass-scaled Table 3-2 push x 1.0: from q = 1.07 m "
    "in step 14 its own search finds no (T, L) within T_min, V_max and L_max, the robot walks "
    "that plan as its legs can and falls (pelvis low) in the same step; without the rotor "
    "inertia it falls in step 14 too (measured on this tree)")


@pytest.fixture(scope="module")
def talos_full():
    return load_robot("talos")


def _srdf_half_sitting() -> dict[str, float]:
    root = ET.parse(robots.erd_share_dir() / TALOS_DIR / "srdf/talos.srdf").getroot()
    gs = next(g for g in root.iter("group_state") if g.get("name") == "half_sitting")
    return {j.get("name"): j.get("value") for j in gs.iter("joint")}


@needs_erd
def test_full_talos_loads_offline_with_the_upper_body_mass(talos_full, talos):
    import pinocchio as pin

    m = talos_full.model
    assert (m.nq, m.nv) == (9, 9)
    kinds = [m.joints[m.getJointId(n)].shortname() for n in BASE_JOINTS]
    assert kinds == ["JointModelPX", "JointModelPZ", "JointModelRY"]
    share = robots.erd_share_dir()
    path = share / TALOS_DIR / "robots/talos_reduced.urdf"
    assert talos_full.urdf == str(path)  # the installed package's file: no network
    # the whole robot's mass (free-flyer model of the same file, no joint locked) takes part
    full = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    assert talos_full.mass == pytest.approx(pin.computeTotalMass(full), abs=1e-9)
    assert talos_full.mass == pytest.approx(90.272, abs=1e-2)
    assert talos_full.mass - talos.mass == pytest.approx(41.585, abs=1e-2)  # torso, arms, head
    # upper-body joints locked (gone as joints), their links kept as frames
    for n in ("torso_1_joint", "torso_2_joint", "head_2_joint", "arm_left_4_joint",
              "gripper_right_joint", "leg_left_1_joint", "leg_right_6_joint"):
        assert not m.existJointName(n)
    for n in ("torso_2_link", "head_2_link", "arm_left_7_link", "arm_right_7_link"):
        assert m.existFrame(n)
    assert talos_full.joint_names["left_knee"] == "leg_left_4_joint"
    np.testing.assert_allclose(talos_full.tau_max, [160, 300, 160, 160, 300, 160])
    assert talos_full.visual_model.ngeoms > talos.visual_model.ngeoms


@needs_erd
def test_full_talos_upper_body_locked_at_the_srdf_half_sitting(talos_full):
    import pinocchio as pin

    hs = _srdf_half_sitting()
    d = robots.describe("talos")
    for n, v in robots.TALOS_HALF_SITTING_UPPER.items():
        assert v == pytest.approx(float(hs[n]), abs=0), n
    upper = [n for n in hs if n.startswith(("arm_", "head_", "torso_"))]
    assert sorted(upper) == sorted(robots.TALOS_HALF_SITTING_UPPER)
    for s in ("left", "right"):
        for k in (1, 2, 6):
            assert d.locked_joints[f"leg_{s}_{k}_joint"] == 0.0  # as talos_legs
        assert d.locked_joints[f"gripper_{s}_joint"] == 0.0
    # the reduced model's hand sits where the full model at half_sitting puts it (relative to
    # the pelvis, base at the identity): the lock values reached buildReducedModel
    path = robots.erd_share_dir() / TALOS_DIR / "robots/talos_reduced.urdf"
    full = pin.buildModelFromUrdf(str(path))
    qf = pin.neutral(full)
    for n, v in d.locked_joints.items():
        qf[full.joints[full.getJointId(n)].idx_q] = v
    df = full.createData()
    pin.framesForwardKinematics(full, df, qf)
    q = talos_full.neutral()
    for n in ("arm_left_7_link", "arm_right_7_link", "rgbd_link"):
        np.testing.assert_allclose(talos_full.frame_position(q, n),
                                   df.oMf[full.getFrameId(n)].translation, atol=1e-12)


@needs_erd
def test_full_talos_frames_and_gait(talos_full):
    r = talos_full
    q = r.q_walking
    assert set(CONTACT_POINTS) <= set(r.frame_ids)
    z = {n: r.frame_position(q, n)[2] for n in ("pelvis", "torso", "shoulder", "head_top")}
    assert z["pelvis"] < z["torso"] < z["shoulder"] < z["head_top"]
    for side in ("left", "right"):
        heel, toe = (r.frame_position(q, f"{side}_{k}") for k in ("heel", "toe"))
        assert np.linalg.norm(toe - heel) == pytest.approx(0.21, abs=1e-12)
    # h = CoM height of the whole-body half_sitting; the heavy upper body puts it above the hips
    assert r.com_height == pytest.approx(0.8767, abs=1e-3)
    assert r.com_height > z["pelvis"]
    cyc, lim = robots.cycle_for(r), robots.limits_for(r)
    # the slower gait: 0.7 x the Froude-scaled step in 1.3 x its time, V_max x 0.7 / 1.3
    d = r.description
    assert (d.gait_step_scale, d.gait_time_scale) == (0.7, 1.3)
    assert cyc.L_c == pytest.approx(0.5 * r.com_height * 0.7)
    assert cyc.T_c == pytest.approx(0.4 * math.sqrt(r.com_height) * 1.3)
    assert lim.V_max == pytest.approx(3.0 * math.sqrt(r.com_height) * 0.7 / 1.3)
    assert lim.T_0 == pytest.approx(0.05 * math.sqrt(r.com_height) * 1.3)
    assert lim.L_max == pytest.approx(r.step_reach_m)  # reach-limited: 0.632 < 0.75 h
    cyc.check_feasible(lim)


def _walk_talos(name, stab, start, n_steps, push_ratio=None, stop_s=0.0):
    from pinwalk.gait import walk
    from pinwalk.params import PushSpec
    from pinwalk.plants.base import InitialState
    from pinwalk.plants.robot import RobotPlant
    from pinwalk.stabilizers import make_stabilizer
    from pinwalk.studies.scenarios import cycle_initial_state

    r = load_robot(name)
    w, lim, cyc = robots.walker_for(r), robots.limits_for(r), robots.cycle_for(r)
    kw = {"replan": "continuous"} if stab == "optimal" else {}
    st = make_stabilizer(stab, cycle=cyc, walker=w, limits=lim, **kw)
    if start == "standing":
        d = 0.3 * cyc.L_c
        init = InitialState(x0=0.0, xd0=0.0, z_swing=d, z_stance=-d)
    else:
        init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
    push = None if push_ratio is None else PushSpec(ratio=push_ratio * r.mass / 50.0, step=7)
    res = walk(RobotPlant(r, w), st, init, n_steps, push, stop_s=stop_s)
    if not res.fell:  # (a fall fails the test anyway)
        assert_within_joint_limits(res.signals, r)
    return res


@needs_erd
@pytest.mark.slow
@pytest.mark.parametrize("stab", ["s1", "s2", "s3", "s4", "optimal"])
def test_full_talos_walks_20_steps_from_standing(stab):
    """Every stabilizer from standing (feet ±0.3 L_c) on Talos's slower gait (the Froude-scaled
    one needs the hips at up to 2.3 x their 5.8 rad/s): 20 steps, no fall, no tick beyond a
    position or velocity limit (``_walk_talos`` asserts them)."""
    res = _walk_talos("talos", stab, "standing", 20)
    assert not res.fell, res.fall_reason
    assert len(res.completed_steps) == 20
    assert res.steps[-1].q0 > 0.5 * res.q_c


@needs_erd
@pytest.mark.slow
def test_full_talos_steady_walk_matches_the_swm():
    """S2 from the cycle of the slower gait: the step-to-step error against (2-19) within the
    seven-link's bounds (measured q error mean 0.80 cm, max 1.55 cm; p 0.13 / 0.26 cm)."""
    from pinwalk.studies.compare import step_to_step_errors

    res = _walk_talos("talos", "s2", "cycle", 20)
    assert not res.fell, res.fall_reason
    e = np.abs(step_to_step_errors(res))
    assert len(e) == 19
    assert e[:, 1].mean() <= 0.01 and e[:, 1].max() <= 0.03
    assert e[:, 0].mean() <= 0.01 and e[:, 0].max() <= 0.03


@needs_erd
@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=TALOS_PUSH_TOO_HARD)
def test_full_talos_optimal_recovers_the_mass_scaled_push():
    """Table 3-2 push x (90.3 kg / 50 kg) in step 7, the optimal controller replanning
    continuously, from standing (the seven-link push scenario): recovered (robots/README.md,
    "Left open on talos")."""
    res = _walk_talos("talos", "optimal", "standing", 20, push_ratio=1.0)
    assert not res.fell, res.fall_reason
    assert res.recovered
