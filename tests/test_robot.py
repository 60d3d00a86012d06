"""Properties of the seven-link robot model (pinwalk.multibody.model, robots/seven_link.urdf)."""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from pinwalk.errors import ModelError, ParameterError
from pinwalk.multibody.model import (
    ACTUATED_JOINTS,
    BASE_JOINTS,
    CONTACT_POINTS,
    DEFAULT_URDF,
    PostureTargets,
    load_robot,
)

G = 9.8  # thesis gravity, load_robot/SimParams default


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _random_state(robot, seed):
    rng = np.random.default_rng(seed)
    q = robot.q_walking + 0.2 * rng.standard_normal(robot.nq)
    v = rng.standard_normal(robot.nv)
    return q, v


# ----------------------------------------------------------------------------- model
def test_loads_fast_with_planar_base_of_three_separate_joints(robot):
    t0 = time.perf_counter()
    load_robot()
    # "well under a second": parsing + 2 IK solves take a few ms; 0.5 s leaves CI headroom.
    assert time.perf_counter() - t0 < 0.5
    m = robot.model
    assert (m.nq, m.nv) == (9, 9)
    kinds = [m.joints[m.getJointId(n)].shortname() for n in BASE_JOINTS]
    assert kinds == ["JointModelPX", "JointModelPZ", "JointModelRY"]
    assert all("Composite" not in j.shortname() for j in m.joints)
    # the intermediate base bodies are massless: all mass sits at or below base_pitch
    for n in ("base_x", "base_z"):
        assert m.inertias[m.getJointId(n)].mass == 0.0


def test_mass_and_segment_fractions_match_winter(robot):
    # Winter Table 4.1 fractions HAT 0.678 + 2 (thigh 0.100 + shank 0.0465 + foot 0.0145) = 1
    assert robot.mass == pytest.approx(75.0, abs=1e-9)
    m = robot.model
    torso = m.inertias[m.getJointId("base_pitch")].mass
    assert torso == pytest.approx(0.678 * 75.0, abs=1e-6)
    assert m.inertias[m.getJointId("left_hip")].mass == pytest.approx(7.5, abs=1e-6)


def test_indices_are_looked_up_by_name_not_file_order(robot):
    # Reverse the order of every element in the URDF: the parser may order joints differently,
    # but the named indices must still point at the right joints.
    root = ET.parse(DEFAULT_URDF).getroot()
    children = list(root)
    for c in children:
        root.remove(c)
    for c in reversed(children):
        root.append(c)
    r2 = load_robot(urdf_xml=ET.tostring(root, encoding="unicode"))
    for name in BASE_JOINTS + ACTUATED_JOINTS:
        m = r2.model
        assert r2.idx_q[name] == m.joints[m.getJointId(name)].idx_q
    np.testing.assert_allclose(r2.joint_angles(r2.q_walking), robot.joint_angles(robot.q_walking),
                               atol=1e-8)
    assert r2.S.shape == (6, 9)
    np.testing.assert_array_equal(r2.S @ np.arange(9.0), r2.actuated_v.astype(float))


def test_foot_frames_heel_toe_sole(robot):
    q = robot.q_walking
    for side in ("left", "right"):
        heel = robot.frame_position(q, f"{side}_heel")
        toe = robot.frame_position(q, f"{side}_toe")
        sole = robot.frame_position(q, f"{side}_sole")
        assert np.linalg.norm(toe - heel) == pytest.approx(0.22, abs=1e-12)
        np.testing.assert_allclose(sole, 0.5 * (heel + toe), atol=1e-12)
    assert set(CONTACT_POINTS) <= set(robot.frame_ids)


def test_limits_from_urdf(robot):
    np.testing.assert_allclose(robot.tau_max, [280, 280, 200, 280, 280, 200])
    assert np.all(robot.q_min < robot.q_max)
    assert np.all(robot.v_max > 0)


# ----------------------------------------------------------------------------- postures (IK)
def test_standing_posture_found_by_ik(robot):
    q = robot.q_standing
    c, _ = robot.com(q)
    for side in ("left", "right"):
        np.testing.assert_allclose(robot.sole_pose(q, side), [0.0, 0.0, 0.0], atol=1e-9)
    # IK tolerance 1e-10 on the residual norm; 1e-9 is a safe margin
    assert c[0] == pytest.approx(0.0, abs=1e-9)
    assert c[2] == pytest.approx(1.03, abs=1e-9)
    assert q[robot.idx_q["base_pitch"]] == pytest.approx(0.0, abs=1e-9)


def test_walking_posture_found_by_ik(robot):
    q = robot.q_walking
    c, _ = robot.com(q)
    np.testing.assert_allclose(robot.sole_pose(q, "left"), [0.25, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(robot.sole_pose(q, "right"), [-0.25, 0.0, 0.0], atol=1e-9)
    assert c[2] == pytest.approx(1.0, abs=1e-9)  # thesis h = 1 m
    knees = q[[robot.idx_q["left_knee"], robot.idx_q["right_knee"]]]
    # flexed, not straight (reach for D1, D2 = 0.25 m at h = 1 m; robots/README.md): 3..46 deg
    assert np.all((knees > 0.05) & (knees < 0.8))


def test_unreachable_posture_is_a_clear_error(robot):
    with pytest.raises(ModelError, match="com_height_m=1.3"):
        robot.solve_posture(PostureTargets(step_length_m=0.5, com_height_m=1.3))
    with pytest.raises(ParameterError, match="step_length_m"):
        robot.solve_posture(PostureTargets(step_length_m=-0.1))


# ----------------------------------------------------------------------------- kinematics
def test_planar_jacobian_matches_velocity(robot):
    q, v = _random_state(robot, 1)
    vel = robot.foot_velocities(q, v)
    for side in ("left", "right"):
        J = robot.frame_jacobian_planar(q, f"{side}_sole")
        np.testing.assert_allclose(J @ v, vel[side], atol=1e-12)
    # centroidal map: linear rows = m J_com (Orin & Goswami)
    A = robot.centroidal_map(q)
    Jc = pin.jacobianCenterOfMass(robot.model, robot.model.createData(), q)
    np.testing.assert_allclose(A[:3], robot.mass * Jc, atol=1e-10)
    c, vc = robot.com(q, v)
    np.testing.assert_allclose(robot.centroidal_momentum(q, v)[:3], robot.mass * vc, atol=1e-10)


def _fd(fun, q, v, eps=1e-6):
    """Central difference of fun(q) along q(t) = q + t v (all joints Euclidean); error O(eps^2)."""
    return (fun(q + eps * v) - fun(q - eps * v)) / (2 * eps)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_centroidal_bias_matches_finite_differences(robot, seed):
    # d/dt (A_G(q(t)) v) with qdot = v, vdot = 0 equals dA_G v. Central differences with
    # eps = 1e-6 have truncation ~eps^2 |d3| and round-off ~1e-16 |h| / eps ~ 1e-9: 1e-6 abs.
    q, v = _random_state(robot, seed)
    fd = _fd(lambda x: robot.centroidal_map(x) @ v, q, v)
    np.testing.assert_allclose(robot.centroidal_bias(q, v), fd, atol=1e-6)
    np.testing.assert_allclose(robot.centroidal_map_time_variation(q, v) @ v, fd, atol=1e-6)


@pytest.mark.parametrize("frame", ["left_toe", "right_heel", "left_sole", "pelvis"])
def test_frame_drift_matches_finite_differences(robot, frame):
    # classical drift dJ v = d/dt (J(q(t)) v); same FD error budget as above.
    q, v = _random_state(robot, 3)
    fd = _fd(lambda x: robot.frame_jacobian_planar(x, frame) @ v, q, v)
    np.testing.assert_allclose(robot.frame_drift_planar(q, v, frame), fd, atol=1e-6)
    m, d = robot.model, robot.model.createData()
    pin.computeJointJacobiansTimeVariation(m, d, q, v)
    dJ = pin.getFrameJacobianTimeVariation(m, d, robot.frame_id(frame), pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(dJ[[0, 2, 4]] @ v, fd, atol=1e-6)


def test_composite_base_bug_is_avoided(robot):
    """Pinocchio 4.1: a JointModelComposite planar base gives a wrong dA_G (notes §1.6).

    Build the same robot on a composite PX+PZ+RY root and compare with finite differences. If the
    bug is present, this test documents it and pins that `load_robot` does not use a composite
    base (its dA_G matches FD, see above). If Pinocchio fixes it, the comparison still passes.
    """
    root = pin.JointModelComposite(3)
    for j in (pin.JointModelPX(), pin.JointModelPZ(), pin.JointModelRY()):
        root.addJoint(j)
    mc = pin.buildModelFromXML(DEFAULT_URDF.read_text(), root)
    dc = mc.createData()
    q, v = _random_state(robot, 4)  # same coordinate order: x, z, pitch, then joints by name
    fd = _fd(lambda x: pin.computeCentroidalMap(mc, dc, x) @ v, q, v)
    composite_err = np.abs(pin.computeCentroidalMapTimeVariation(mc, dc, q, v) @ v - fd).max()
    ours_err = np.abs(robot.centroidal_map_time_variation(q, v) @ v - fd).max()
    assert ours_err < 1e-6
    if composite_err > 1e-3:  # bug present (observed error O(1) in pin 4.1.0)
        assert all("Composite" not in j.shortname() for j in robot.model.joints)


def test_dccrba_stale_vcom_pitfall_is_handled(robot):
    """Pinocchio 4.1: computeCentroidalMapTimeVariation after centerOfMass(q, v) on the same Data
    returns a wrong dA_G (stale data.vcom). Robot's helper must still match finite differences."""
    q, v = _random_state(robot, 5)
    q1, v1 = _random_state(robot, 6)
    m = robot.model
    fd = _fd(lambda x: robot.centroidal_map(x) @ v, q, v)
    d = m.createData()
    pin.centerOfMass(m, d, q1, v1)
    raw_err = np.abs(pin.computeCentroidalMapTimeVariation(m, d, q, v) @ v - fd).max()
    robot.com(q1, v1)  # pollute the robot's own Data the same way
    np.testing.assert_allclose(robot.centroidal_map_time_variation(q, v) @ v, fd, atol=1e-6)
    np.testing.assert_allclose(robot.centroidal_bias(q, v), fd, atol=1e-6)  # not affected
    assert raw_err >= 0.0  # raw_err ~ 1..10 in pin 4.1.0; kept for the record, not asserted


# ----------------------------------------------------------------------------- bad input
def test_missing_urdf_file():
    with pytest.raises(ModelError, match="not found: .*nope.urdf"):
        load_robot("/nonexistent/nope.urdf")


def test_malformed_urdf_string_and_file(tmp_path):
    with pytest.raises(ModelError, match="malformed URDF XML in <string>"):
        load_robot(urdf_xml="<robot name='x'><link name='a'></robot>")
    p = tmp_path / "broken.urdf"
    p.write_text("<robot><link name='torso'>")
    with pytest.raises(ModelError, match="malformed URDF XML in .*broken.urdf"):
        load_robot(p)
    with pytest.raises(ModelError, match="expected <robot>"):
        load_robot(urdf_xml="<sdf/>")


def test_urdf_lacking_a_frame(tmp_path):
    text = DEFAULT_URDF.read_text()
    root = ET.fromstring(text)
    for el in list(root):
        if el.get("name") in ("left_toe", "left_toe_joint"):
            root.remove(el)
    p = tmp_path / "no_toe.urdf"
    p.write_text(ET.tostring(root, encoding="unicode"))
    with pytest.raises(ModelError, match=r"no_toe.urdf lacks required frames .*'left_toe'"):
        load_robot(p)


def test_urdf_with_wrong_joint_axis():
    text = DEFAULT_URDF.read_text()
    root = ET.fromstring(text)
    for j in root.iter("joint"):
        if j.get("name") == "right_knee":
            j.find("axis").set("xyz", "1 0 0")
    with pytest.raises(ModelError, match="right_knee.*pitch axis"):
        load_robot(urdf_xml=ET.tostring(root, encoding="unicode"))


def test_unknown_frame_and_side(robot):
    with pytest.raises(ModelError, match="no frame 'left_ear'"):
        robot.frame_position(robot.q_standing, "left_ear")
    with pytest.raises(ModelError, match="side must be one of"):
        robot.sole_pose(robot.q_standing, "middle")


def test_repr_shows_parameters(robot):
    s = repr(robot)
    assert "mass=75.00 kg" in s and "left_hip" in s
