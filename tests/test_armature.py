"""Reflected rotor inertia (armature) of the leg actuators in the robot model.

A rotor of inertia I_r behind a reduction N adds I_r N² to its joint's diagonal of M; the
seven-link robot is given Talos's leg actuators (talos.srdf ``<rotor_params>``: 1e-5 kg m²,
100:1 -> 0.1 kg m²), Talos reads its own. The armature is a model option, on by default
(``load_robot(..., armature=False)``, ``--no-armature``: the rigid-body robot). Tolerances:
every comparison below is between two double-precision evaluations of the same rigid-body
quantities (entries up to ~75 kg), so 1e-10 relative leaves five orders of magnitude over
their ~1e-15 rounding.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from markers import needs_erd

from pinwalk.errors import ModelError, ParameterError
from pinwalk.multibody import catalogue as robots
from pinwalk.multibody.model import ACTUATED_JOINTS, load_robot

TOL = 1e-10


def _sym(a: np.ndarray) -> np.ndarray:
    return np.triu(a) + np.triu(a, 1).T


def _state(robot, seed: int):
    rng = np.random.default_rng(seed)
    q = robot.q_walking.copy()
    q[robot.actuated_q] += rng.uniform(-0.2, 0.2, 6)
    return q, rng.normal(size=robot.nv), rng.normal(size=robot.nv) * 20.0


def _rel(a, b) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1.0))


@pytest.fixture(scope="module", params=["seven_link",
                                        pytest.param("talos_legs", marks=needs_erd)])
def robot(request):
    return load_robot(request.param, armature=True)


def test_armature_is_on_by_default():
    """The default model carries the rotor inertia of its leg actuators (0.1 kg m² on each
    actuated joint, none on the base); ``armature=False`` is the URDF's rigid bodies alone."""
    r = load_robot()
    expect = np.zeros(r.nv)
    expect[r.actuated_v] = robots.TALOS_LEG_ARMATURE_KGM2
    np.testing.assert_array_equal(np.asarray(r.model.armature), expect)
    np.testing.assert_array_equal(r.armature, np.full(6, robots.TALOS_LEG_ARMATURE_KGM2))
    bare = load_robot(armature=False)
    np.testing.assert_array_equal(np.asarray(bare.model.armature), np.zeros(bare.nv))


def test_talos_srdf_rotor_params_are_the_constants():
    """The catalogue's Talos numbers are those Pinocchio's own SRDF reader finds in the file."""
    pytest.importorskip("pinocchio")
    if not __import__("markers").HAVE_ERD:
        pytest.skip("example-robot-data is not installed")
    share = robots.erd_share_dir() / "example-robot-data/robots/talos_data"
    full = pin.buildModelFromUrdf(str(share / "robots/talos_reduced.urdf"))
    pin.loadRotorParameters(full, str(share / "srdf/talos.srdf"), False)
    for s in ("left", "right"):
        for k in range(1, 7):
            jv = full.joints[full.getJointId(f"leg_{s}_{k}_joint")].idx_v
            assert full.rotorInertia[jv] == robots.TALOS_LEG_ROTOR_INERTIA_KGM2
            assert full.rotorGearRatio[jv] == robots.TALOS_LEG_GEAR_RATIO
    arm = robots.describe("talos_legs").armature()
    assert set(arm) == set(ACTUATED_JOINTS)
    assert all(a == pytest.approx(0.1, rel=1e-12) for a in arm.values())


def test_seven_link_actuators_are_talos_leg_actuators():
    arm = robots.describe("seven_link").armature()
    assert arm == {c: robots.TALOS_LEG_ARMATURE_KGM2 for c in ACTUATED_JOINTS}
    assert robots.TALOS_LEG_ARMATURE_KGM2 == pytest.approx(0.1, rel=1e-12)


def test_armature_is_on_the_actuated_diagonal_of_M(robot):
    """M with armature − M without = diag(0.1) on the six actuated joints, 0 elsewhere (base
    rows and columns, hence the centroidal momentum, unchanged); A_G is unchanged."""
    m = robot.model
    bare = pin.Model(m)
    bare.armature = np.zeros(m.nv)
    d, db = m.createData(), bare.createData()
    expect = np.zeros(m.nv)
    expect[robot.actuated_v] = 0.1
    np.testing.assert_array_equal(robot.armature, np.full(6, 0.1))
    for seed in range(3):
        q, _, _ = _state(robot, seed)
        M, Mb = _sym(pin.crba(m, d, q)), _sym(pin.crba(bare, db, q))
        assert _rel(M - Mb, np.diag(expect)) < TOL
        assert _rel(M[robot.base_v], Mb[robot.base_v]) < TOL
        assert _rel(pin.computeCentroidalMap(m, d, q), pin.computeCentroidalMap(bare, db, q)) < TOL


def test_crba_aba_rnea_minverse_and_energy_agree(robot):
    """aba's acceleration solves crba's M v̇ + nle = τ; rnea gives τ back; computeMinverse is
    M⁻¹; the kinetic energy is ½ vᵀ M v — all with the armature."""
    m, d = robot.model, robot.model.createData()
    for seed in range(3):
        q, v, tau = _state(robot, seed)
        M = _sym(pin.crba(m, d, q))
        nle = pin.nonLinearEffects(m, d, q, v).copy()
        a = pin.aba(m, d, q, v, tau, pin.Convention.WORLD).copy()
        Minv = _sym(pin.computeMinverse(m, d))
        assert _rel(M @ a + nle, tau) < TOL
        assert _rel(pin.rnea(m, d, q, v, a), tau) < TOL
        assert _rel(Minv @ M, np.eye(m.nv)) < TOL
        ek = pin.computeKineticEnergy(m, d, q, v)
        assert ek == pytest.approx(0.5 * v @ M @ v, rel=TOL)


def test_simulator_and_controller_use_the_model_with_armature(robot):
    """No consumer rebuilds a model without it: the simulator (also its private copy at
    another gravity) and the QP see the robot's armature."""
    from pinwalk.multibody.simulator import SimParams, Simulator
    from pinwalk.multibody.wbc import WholeBodyController

    expect = np.asarray(robot.model.armature)
    for sim in (Simulator(robot), Simulator(robot, params=SimParams(gravity_mps2=9.81))):
        np.testing.assert_array_equal(np.asarray(sim.model.armature), expect)
    np.testing.assert_array_equal(np.asarray(WholeBodyController(robot).model.armature), expect)


def test_bad_armature_names_the_value():
    d = robots.describe("seven_link")
    with pytest.raises(ParameterError, match="armature_kgm2.*allowed: 0..100"):
        dataclasses.replace(d, armature_kgm2={"left_hip": -1.0})
    with pytest.raises(ParameterError, match="unknown joints"):
        dataclasses.replace(d, armature_kgm2={"neck": 0.1})


@needs_erd
def test_missing_rotor_joint_is_a_model_error(tmp_path):
    srdf = tmp_path / "r.srdf"
    srdf.write_text('<robot name="x"><rotor_params><joint name="leg_left_3_joint" mass="1e-5" '
                    'gear_ratio="100."/></rotor_params></robot>')
    d = dataclasses.replace(robots.describe("talos_legs"), rotor_params=str(srdf))
    with pytest.raises(ModelError, match="has no joint 'leg_left_4_joint'"):
        d.armature()


# ------------------------------------------------------------------ the option on the commands
@pytest.mark.parametrize("argv", [["walk", "--plant", "swm", "--armature"],
                                  ["sweep", "--plant", "torso", "--armature"]])
def test_armature_on_a_point_mass_is_one_line(argv, capsys, tmp_path):
    from pinwalk.cli import main

    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--armature" in err and "needs --plant robot" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_walk_with_armature_names_it(capsys, tmp_path):
    """``pinwalk walk --plant robot``: the plant's robot carries the armature by default and
    with ``--armature`` (the summary lists it per joint); with ``--no-armature`` the list is
    zeros."""
    import json

    from pinwalk.cli import main

    arm = robots.TALOS_LEG_ARMATURE_KGM2
    for k, (flag, expect) in enumerate((([], arm), (["--armature"], arm),
                                        (["--no-armature"], 0.0))):
        out = tmp_path / f"run{k}"
        assert main(["walk", "--plant", "robot", "--steps", "1", "--viz", "none", "--json",
                     "--out", str(out), *flag]) == 0
        s = json.loads(capsys.readouterr().out)["summary"]
        assert s["armature_kgm2"] == [expect] * 6


def test_sweep_and_campaign_store_armature_results_apart():
    """A sweep or campaign with the armature is another experiment than one without: its own
    file tag / header (the headers without the key are the rigid-body robot's, as written
    before the option existed); the armature is the robot's default, the point masses have
    none."""
    from pinwalk.studies.campaign import CampaignConfig
    from pinwalk.studies.sweep import SweepConfig

    off, on = SweepConfig(plant="robot", armature=False), SweepConfig(plant="robot")
    assert (off.tag, on.tag) == ("robot", "robot-armature")
    assert "armature" not in off.header() and on.header()["armature"] is True
    assert SweepConfig(plant="robot", sim="mujoco").tag == "robot-mujoco-armature"
    assert SweepConfig(plant="swm").tag == "swm" and not SweepConfig(plant="swm").armature
    c_off, c_on = CampaignConfig(armature=False), CampaignConfig()
    assert "armature" not in c_off.header() and c_on.header()["armature"] is True
