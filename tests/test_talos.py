"""Talos legs (example-robot-data, offline) as a planar robot of the registry (pinwalk.robots)."""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from pinwalk import robots
from pinwalk.errors import ModelError
from pinwalk.robot import ACTUATED_JOINTS, BASE_JOINTS, CONTACT_POINTS, load_robot

try:
    robots.erd_share_dir()
    HAVE_ERD = True
except ModelError:  # pragma: no cover - the project's venv has example-robot-data 6
    HAVE_ERD = False
needs_erd = pytest.mark.skipif(not HAVE_ERD, reason="example-robot-data is not installed")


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
    with pytest.raises(ModelError, match="'atlas'.*available: seven_link, talos_legs"):
        load_robot("atlas")
    with pytest.raises(ModelError, match="available: seven_link, talos_legs"):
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

    r = load_robot("talos_legs")
    w, lim, cyc = robots.walker_for(r), robots.limits_for(r), robots.cycle_for(r)
    d = 0.3 * cyc.L_c
    res = walk(RobotPlant(w, robot=r),
               make_stabilizer("s2", cycle=cyc, walker=w, limits=lim),
               InitialState(x0=0.0, xd0=0.0, z_swing=d, z_stance=-d), 10,
               record_signals=False)
    assert not res.fell, res.fall_reason
    assert len(res.completed_steps) == 10
