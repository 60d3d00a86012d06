"""The robot in MuJoCo (pinwalk.multibody.mujoco_sim) against Pinocchio and the project's
simulator: the same model, the same free flight, the same rest forces, the same walks."""

from __future__ import annotations

import copy
import functools
import json
import re
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from limits import assert_within_joint_limits
from markers import needs_erd

from pinwalk.cli import main
from pinwalk.errors import ParameterError
from pinwalk.gait import walk
from pinwalk.multibody.model import ACTUATED_JOINTS, CONTACT_POINTS, limit_violations, load_robot
from pinwalk.multibody.mujoco_sim import (
    MujocoParams,
    MujocoSimulator,
    make_simulator,
    mujoco_available,
    simulator_summary,
)
from pinwalk.multibody.simulator import Push, SimParams, Simulator
from pinwalk.plants.robot import RobotPlant, RobotPlantParams
from pinwalk.stabilizers import STABILIZERS, make_stabilizer
from pinwalk.studies.compare import step_by_step
from pinwalk.studies.scenarios import cycle_initial_state
from pinwalk.studies.sweep import SweepConfig

mujoco = pytest.importorskip("mujoco")

G = 9.8


@pytest.fixture(scope="module")
def robot():
    """The rigid-body robot (``armature=False``): the staged scenarios below (torques, tick
    counts) were set on it; the default model's rotor inertia has its own tests."""
    return load_robot(armature=False)


@pytest.fixture(scope="module")
def mj_sim(robot):
    return MujocoSimulator(robot)


def _random_states(robot, n=5, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = robot.q_walking + 0.2 * rng.standard_normal(robot.nq)
        yield q, rng.standard_normal(robot.nv)


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


# ------------------------------------------------------------------ model agreement
@pytest.mark.parametrize("armature", [False, True])
def test_model_matches_pinocchio(robot, mj_sim, armature):
    """M, bias forces, CoM, contact points and their Jacobians of MuJoCo's model (built from
    the URDF by MuJoCo's own parser) equal Pinocchio's: both evaluate the same rigid-body
    quantities in double precision (agreement ~1e-16 relative), so 1e-10 relative leaves six
    orders of magnitude for round-off. With the armature option (``load_robot(armature=True)``)
    MuJoCo's joint ``armature`` and Pinocchio's ``model.armature`` give the same M."""
    if armature:
        robot = load_robot(armature=True)
        assert np.all(robot.armature > 0.0)
        mj_sim = MujocoSimulator(robot)
    m, d = mj_sim.mj_model, mujoco.MjData(mj_sim.mj_model)
    pm, pd = robot.model, robot.model.createData()
    perm = mj_sim._perm
    M = np.zeros((m.nv, m.nv))
    for q, v in _random_states(robot):
        d.qpos[perm], d.qvel[perm] = q, v
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        Mp = pin.crba(pm, pd, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        assert _rel(M[np.ix_(perm, perm)], Mp) < 1e-10
        assert _rel(d.qfrc_bias[perm], pin.nonLinearEffects(pm, pd, q, v)) < 1e-10
        assert _rel(d.subtree_com[0], pin.centerOfMass(pm, pd, q)) < 1e-10
        pin.computeJointJacobians(pm, pd, q)
        pin.updateFramePlacements(pm, pd)
        for k, name in enumerate(CONTACT_POINTS):
            sid = mj_sim._site_ids[k]
            fid = robot.frame_id(name)
            assert _rel(d.site_xpos[sid], pd.oMf[fid].translation) < 1e-10
            jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jp, jr, sid)
            J = pin.getFrameJacobian(pm, pd, fid, pin.LOCAL_WORLD_ALIGNED)
            assert _rel(jp[:, perm], J[:3]) < 1e-10
            assert _rel(jr[:, perm], J[3:]) < 1e-10


def test_limits_are_the_urdf_ones_in_radians(robot, mj_sim):
    """Joint ranges in radians (the MjSpec degree pitfall would make the knee [0, 0.042]) and
    the effort limits as control ranges."""
    m = mj_sim.mj_model
    for k, name in enumerate(ACTUATED_JOINTS):
        j = m.joint(robot.joint_names[name])
        assert bool(m.jnt_limited[j.id])
        np.testing.assert_allclose(m.jnt_range[j.id], [robot.q_min[k], robot.q_max[k]],
                                   rtol=0, atol=1e-12)
        a = m.actuator(name)
        np.testing.assert_allclose(m.actuator_ctrlrange[a.id],
                                   [-robot.tau_max[k], robot.tau_max[k]], rtol=0, atol=0)
    knee = m.joint(robot.joint_names["left_knee"]).id
    assert m.jnt_range[knee][1] == pytest.approx(2.4, abs=1e-12)
    assert MujocoSimulator(robot, SimParams(position_limits=False)).mj_model \
        .jnt_limited.sum() == 0


def _suspended(sim_cls, robot, **params):
    """The robot 1 m above the ground without gravity (no contact: the joints alone)."""
    q0 = robot.q_standing.copy()
    q0[robot.idx_q["base_z"]] += 1.0
    return sim_cls(robot, params=SimParams(gravity_mps2=0.0, **params), q0=q0)


def test_knee_stops_at_its_limit_in_mujoco(robot):
    """A constant -5 N m drives the suspended robot's left knee into its lower limit (q = 0) at
    ~8.9 rad/s. MuJoCo's limit is a soft constraint with the contact's reference dynamics: its
    damping alone, b = 2 / (d_max tau) (``solref`` = (tau, ratio), d_max = solimp[1]), stops a
    joint hitting it at v within v / b = v d_max tau / 2 (the stiffness term only stops it
    sooner): 13 mrad here (measured 9.2). The reported limit impulse is on the lower side,
    >= 0, and carries the knee from the hit on; the knee comes to rest on the limit (within the
    same bound, the torque pushing). Without the limit the same torque passes q = 0."""
    knee = ACTUATED_JOINTS.index("left_knee")
    c = robot.actuated_v[knee]
    tau = np.zeros(6)
    tau[knee] = -5.0
    sim = _suspended(MujocoSimulator, robot)
    q, v, lam = [], [], []
    for _ in range(300):
        q.append(sim.q[c])
        v.append(sim.v[c])
        lam.append(sim.step(tau).limit_impulses.copy())
    q, v, lam = np.array(q), np.array(v), np.array(lam)
    assert np.all(lam >= 0.0) and not lam[:, :, 1].any()  # lower side only
    others = np.delete(lam, knee, axis=1)
    assert not others.any()
    hit = int(np.argmax(lam[:, knee, 0] > 0.0))
    assert 10 < hit < 250 and -robot.v_max[knee] < v[hit] < -1.0  # measured 180, -8.9 rad/s
    mp = sim.mj_params
    bound = abs(v[hit]) * mp.solimp[1] * mp.solref[0] / 2.0
    assert q.min() >= robot.q_min[knee] - bound
    assert np.all(lam[hit + 5:, knee, 0] > 0.0)  # resting on the limit
    assert abs(sim.q[c] - robot.q_min[knee]) < bound and abs(sim.v[c]) < 0.1 * abs(v[hit])
    free = _suspended(MujocoSimulator, robot, position_limits=False)
    for _ in range(300):
        free.step(tau)
    assert free.q[c] < robot.q_min[knee] - 10 * bound


def test_actuator_speed_model_is_the_project_simulators(robot):
    """The actuator speed model (``SimParams.actuator_speed_limit``) is the project simulator's
    own code in MuJoCo: a constant -200 N m on the suspended robot's left hip, limits off (no
    contact, no limit: the two integrate the same dynamics with the same semi-implicit Euler,
    so they differ by round-off, ~1e-14): the same ticks have their drive torque cut once the
    hip reaches its rated 8 rad/s, and the states agree to 1e-10 after 0.12 s. The hip exceeds
    8 rad/s by at most the one tick of acceleration that reached it."""
    hip = ACTUATED_JOINTS.index("left_hip")
    tau = np.zeros(6)
    tau[hip] = -200.0
    sims = [_suspended(S, robot, position_limits=False, velocity_limits=False)
            for S in (Simulator, MujocoSimulator)]
    c = robot.actuated_v[hip]
    cut, minv, v_max = [[], []], 0.0, 0.0
    for _ in range(120):
        m = sims[0].model
        minv = max(minv, np.linalg.inv(pin.crba(m, m.createData(), sims[0].q))[c, c])
        for k, s in enumerate(sims):
            cut[k].append(s.step(tau).tau[hip] == 0.0)
        v_max = max(v_max, abs(sims[1].v[c]))
    assert cut[0] == cut[1] and sum(cut[1]) > 50 and not cut[1][0]  # measured 91 cut ticks
    np.testing.assert_allclose(sims[1].q, sims[0].q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(sims[1].v, sims[0].v, rtol=0, atol=1e-10)
    assert v_max <= robot.v_max[hip] + 200.0 * minv * sims[1].params.dt_s  # measured 8.29
    # the project simulator's speed rows (default on) have no MuJoCo counterpart: dropped,
    # and said so by the simulator's parameters and summary; their effort cap is refused
    mj = MujocoSimulator(robot, SimParams(velocity_limits=True))
    assert not mj.params.velocity_limits and not simulator_summary(mj)["velocity_limits"]
    assert Simulator(robot).params.velocity_limits
    with pytest.raises(ParameterError, match="governor_effort_cap = True caps the project"):
        MujocoSimulator(robot, SimParams(governor_effort_cap=True))


# ------------------------------------------------------------------ free flight
def test_free_flight_same_state_as_project_simulator(robot):
    """0.5 s of flight (3 m up, no contact) under the same joint PD torques and a torso push:
    MuJoCo's semi-implicit Euler at the same 1 ms step integrates the same dynamics (M, bias
    agree to 1e-16) with the same scheme (v += dt a; q += dt v) as the project's simulator, so
    the states differ by round-off (measured ~1e-14), far below 1e-8. The PD is soft enough to
    be stable explicitly on the 1 kg feet (kd dt / I_foot = 0.2 < 2; a stiff one amplifies any
    round-off by 1e3 per 10 steps and tests nothing)."""
    q0 = robot.q_standing.copy()
    q0[robot.idx_q["base_z"]] += 3.0
    v0 = np.array([1.0, 2.0, 0.5, 1.0, -2.0, 1.5, -1.0, 2.0, -1.5])
    qa = robot.joint_angles(robot.q_standing)
    push = Push("torso", 0.1, 0.1, (80.0, 20.0), 5.0)

    def ctrl(t, q, v):
        return 20.0 * (qa - q[robot.actuated_q]) - 0.5 * v[robot.actuated_v]

    sims = [Simulator(robot, q0=q0, v0=v0, pushes=[push]),
            MujocoSimulator(robot, SimParams(position_limits=False),
                            MujocoParams(substeps=1), q0=q0, v0=v0, pushes=[push])]
    logs = [s.run(ctrl, 0.5) for s in sims]
    for log in logs:
        assert log.stop_reason == "completed" and not log.in_contact.any()
        qa_log = log.q[:, robot.actuated_q]
        assert np.all(qa_log >= robot.q_min) and np.all(qa_log <= robot.q_max)  # no limit hit
    np.testing.assert_allclose(sims[1].q, sims[0].q, rtol=0, atol=1e-8)
    np.testing.assert_allclose(sims[1].v, sims[0].v, rtol=0, atol=1e-8)


# ------------------------------------------------------------------ standing
def _stand(sim, robot, T=1.0):
    qa = robot.joint_angles(robot.q_standing)

    def ctrl(t, q, v):
        return (robot.contact_gravity_torques(q) + 1500.0 * (qa - q[robot.actuated_q])
                - 60.0 * v[robot.actuated_v])

    log = sim.run(ctrl, T)
    assert log.stop_reason == "completed"
    return log.forces[-100:].mean(axis=0)  # (4, 2), the last 0.1 s


def test_standing_rest_forces(robot):
    """Standing still under a joint PD with gravity compensation: MuJoCo's normal force at each
    heel/toe point is the project simulator's within 2 % (the per-point split is set by the
    foot wrenches, which statics fixes), and the total is M g within 0.1 % (the 0.1 s mean of
    a settled stance: MuJoCo's soft contact creeps by micrometres, the torque controller holds
    the posture)."""
    f_proj = _stand(Simulator(robot), robot)
    f_mj = _stand(MujocoSimulator(robot), robot)
    Mg = robot.mass * G
    assert f_proj[:, 1].sum() == pytest.approx(Mg, rel=1e-3)
    assert f_mj[:, 1].sum() == pytest.approx(Mg, rel=1e-3)
    np.testing.assert_allclose(f_mj[:, 1], f_proj[:, 1], rtol=0.02)
    assert abs(f_mj[:, 0].sum()) < 1e-3 * Mg  # no net friction at rest


# ------------------------------------------------------------------ parameters and errors
@pytest.mark.parametrize("kw", [{"substeps": 0}, {"substeps": 1.5}, {"solref": (0.0, 1.0)},
                                {"solref": (0.002,)}, {"solimp": (0.9, 1.0, 0.001, 0.5, 2.0)},
                                {"impratio": 0.5}, {"cone": "square"}, {"mu": -1.0},
                                {"integrator": "leapfrog"}, {"point_radius_m": 0.0}])
def test_bad_params_name_the_value(kw):
    with pytest.raises(ParameterError, match="MujocoParams"):
        MujocoParams(**kw)


def test_penetration_bound_scaled_to_the_contact(robot):
    """The fall bound is the rigid simulator's plus impact speed x contact time constant."""
    for tc in (0.002, 0.02):
        s = MujocoSimulator(robot, SimParams(fall_penetration_m=0.02),
                            MujocoParams(solref=(tc, 1.0), impact_speed_mps=1.0))
        assert s.penetration_bound_m == pytest.approx(0.02 + tc, abs=1e-15)
        assert s.params.fall_penetration_m == s.penetration_bound_m


def test_a_deep_penetration_is_a_numerical_failure(robot):
    """As in the project's simulator: a contact point deeper than the (scaled) bound is the
    contact model failing, not a fall."""
    q0 = robot.q_standing.copy()
    q0[robot.idx_q["base_z"]] -= 0.05  # every point 50 mm into the ground
    s = MujocoSimulator(robot, q0=q0)
    res = s.step(np.zeros(6))
    assert res.fallen and res.numerical_failure and s.fall_kind == "penetration"
    assert res.fall_reason.startswith("penetration: ")


def test_make_simulator_and_summary(robot):
    assert type(make_simulator(robot, None, 1e-3, G)) is Simulator
    assert type(make_simulator(robot, "project", 1e-3, G)) is Simulator
    s = make_simulator(robot, "mujoco", 5e-4, G)
    assert isinstance(s, MujocoSimulator) and s.params.dt_s == 5e-4
    assert s.mj_model.opt.timestep == pytest.approx(5e-4 / MujocoParams().substeps)
    summ = simulator_summary(s)
    assert summ["name"] == "mujoco" and summ["solref"] == list(MujocoParams().solref)
    assert simulator_summary(make_simulator(robot, None, 1e-3, G))["name"] == "project"
    with pytest.raises(ParameterError, match="sim = 'bullet' is not a known sim"):
        make_simulator(robot, "bullet", 1e-3, G)
    assert mujoco_available()


def test_plant_takes_both_parameter_sets(robot):
    """``RobotPlant(sim=MujocoParams(...), sim_params=SimParams(...))``: MuJoCo gets the
    shared switches (joint limits off: its joints unlimited), the fall bounds (the penetration
    bound scaled from the given one) and friction from SimParams, its contact from
    MujocoParams; the plant's tick is the simulator's step."""
    mp = MujocoParams(solref=(0.002, 3.0))
    sp = SimParams(position_limits=False, fall_pelvis_height_m=0.4, mu=0.7,
                   fall_penetration_m=0.01)
    plant = RobotPlant(robot, sim=mp, sim_params=sp, dt=5e-4)
    s = plant.sim
    assert isinstance(s, MujocoSimulator) and s.mj_params == mp
    assert s.params.dt_s == 5e-4 and s.mj_model.opt.timestep == 5e-4
    assert not s.params.position_limits and not s.mj_model.jnt_limited.any()
    assert s.params.fall_pelvis_height_m == 0.4
    assert s.penetration_bound_m == pytest.approx(0.01 + mp.impact_speed_mps * 0.002, abs=1e-15)
    assert np.all(s.mj_model.geom_friction[s.mj_model.geom_contype == 1, 0] == 0.7)
    summ = simulator_summary(s)
    assert not summ["position_limits"] and summ["mu"] == 0.7 and summ["solref"] == [0.002, 3.0]
    # the project's simulator takes the same sim_params (and "mujoco" the default MujocoParams)
    p = RobotPlant(robot, sim="project", sim_params=sp)
    assert type(p.sim) is Simulator and p.sim.params == replace(sp, gravity_mps2=G)
    assert RobotPlant(robot, sim="mujoco", sim_params=sp).sim.mj_params == MujocoParams()


@pytest.mark.parametrize("sim, sim_params, msg", [
    (SimParams(), SimParams(), "give the SimParams once"),
    ("mujoco", SimParams(baumgarte=0.5), "SimParams.baumgarte = 0.5 is a setting of the "
                                         "project simulator's contact solver"),
    ("mujoco", SimParams(kernel="numpy"), "SimParams.kernel"),
    ("mujoco", SimParams(governor_effort_cap=True), "speed rows, which MuJoCo has not"),
    (MujocoParams(mu=0.6), SimParams(mu=0.5), "friction given twice"),
    ("project", SimParams(dt_s=5e-4), "SimParams.dt_s = 0.0005 s differs from the plant's"),
    ("mujoco", SimParams(gravity_mps2=9.81), "SimParams.gravity_mps2 = 9.81"),
    ("project", MujocoParams(), "is not a SimParams"),
])
def test_plant_parameter_combinations_that_do_not_apply(robot, sim, sim_params, msg):
    with pytest.raises(ParameterError, match=re.escape(msg)) as e:
        RobotPlant(robot, sim=sim, sim_params=sim_params)
    assert len(str(e.value).splitlines()) == 1


def test_walk_and_compare_take_both_parameter_sets(tmp_path, capsys):
    """``pinwalk walk --sim mujoco --sim-param ... --mujoco-param ...`` (one step): the
    summary's simulator has both; ``compare --sim both`` hands them to its walks."""
    out = tmp_path / "run"
    assert main(["walk", "--sim", "mujoco", "--steps", "1", "--viz", "none", "--json",
                 "--sim-param", "position_limits=false", "--sim-param", "mu=0.7",
                 "--mujoco-param", "solref=0.002,3", "--mujoco-param", "cone=pyramidal",
                 "--out", str(out)]) == 0
    sim = json.loads(capsys.readouterr().out)["summary"]["simulator"]
    assert sim["name"] == "mujoco" and not sim["position_limits"] and sim["mu"] == 0.7
    assert sim["solref"] == [0.002, 3.0] and sim["cone"] == "pyramidal"
    assert main(["compare", "--sim", "both", "--stabilizer", "s2", "--steps", "2", "--json",
                 "--sim-param", "position_limits=false", "--mujoco-param", "substeps=2"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert not res["simulators"]["project"]["position_limits"]
    assert not res["simulators"]["mujoco"]["position_limits"]
    assert res["simulators"]["mujoco"]["substeps"] == 2
    assert res["config"]["mujoco_params"]["substeps"] == 2


@needs_erd
def test_reduced_robot_is_refused():
    with pytest.raises(ParameterError, match="reduced model"):
        MujocoSimulator(load_robot("talos_legs"))


@pytest.mark.parametrize("argv, msg", [
    (["walk", "--sim", "bullet"], "--sim = 'bullet' is not a known --sim"),
    (["walk", "--sim", "mujoco", "--plant", "swm"], "needs --plant robot"),
    (["compare", "--sim", "ode"], "--sim = 'ode'"),
    (["walk", "--sim", "mujoco", "--sim-param", "baumgarte=0.5"],
     "SimParams.baumgarte = 0.5 is a setting of the project simulator's contact solver"),
    (["walk", "--mujoco-param", "substeps=2"], "--mujoco-param sets MuJoCo's parameters: it "
                                               "needs --sim mujoco (or both), got --sim project"),
    (["walk", "--plant", "swm", "--sim-param", "mu=0.5"], "they need --plant robot"),
    (["walk", "--sim", "mujoco", "--mujoco-param", "solref=1"],
     "--mujoco-param solref=1: 1 numbers; allowed: 2 numbers"),
    (["walk", "--sim", "mujoco", "--mujoco-param", "foo=1"], "allowed NAME=VALUE with NAME "
                                                            "one of substeps, solref"),
    (["walk", "--sim-param", "position_limits=maybe"], "'maybe' is not true or false"),
    (["walk", "--sim-param", "dt_s=0.0005"], "SimParams.dt_s = 0.0005 s differs"),
    (["walk", "--sim-param", "max_iterations=1.5"], "'1.5' is not a whole number"),
    (["compare", "--sim", "both", "--sim-param", "kernel=numpy"], "SimParams.kernel"),
    (["walk", "--sim", "mujoco", "--sim-param", "velocity_limits=true"],
     "--sim-param velocity_limits=true: the hard speed rows have no MuJoCo counterpart"),
    (["compare", "--sim", "both", "--sim-param", "governor_effort_cap=true"],
     "SimParams.governor_effort_cap = True caps the project simulator's speed rows"),
    (["walk", "--sim", "mujoco", "--mujoco-param", "solref=0.002,-1"],
     "MujocoParams.solref[1] (damping ratio) = -1 is outside"),
])
def test_cli_bad_sim_is_one_line(argv, msg, capsys, tmp_path):
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert msg in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()  # refused before anything is written


# ------------------------------------------------------------------ walks
@functools.cache
def _walks(name: str) -> dict:
    """The unpushed 20-step walk of ``name`` from the cycle in each simulator (computed once
    per test session)."""
    walks = {}
    for sim in ("project", "mujoco"):
        st = make_stabilizer(name, replan="continuous" if name == "optimal" else "touchdown")
        init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
        walks[sim] = walk(RobotPlant(sim=sim), st, init, 20)
    return walks


@pytest.mark.slow
@pytest.mark.parametrize("name", list(STABILIZERS))
def test_every_stabilizer_walks_20_steps_in_mujoco(name, robot):
    """The issue's first goal, per stabilizer: the unpushed 20-step walk from the cycle
    completes in MuJoCo with the controller unchanged, without a fall or a numerical failure
    and without a QP fallback, as in the project's simulator. Joint limits on the logs: the
    project's walk meets the suite's check (``tests/limits.py``); in MuJoCo no joint passes a
    position limit by 1e-3 rad (MuJoCo's soft limits are never reached: the controller keeps
    0.03 rad inside), while its soft contact rings the ankles at a touchdown, so a few ticks
    (measured 1-3 per walk, <= 3 % above v_max) fall outside the 20 ms impact window of the
    velocity count — reported in the README, not asserted here."""
    walks = _walks(name)
    for sim, res in walks.items():
        assert not res.fell and not res.numerical_failure, (sim, res.fall_reason)
        assert len(res.completed_steps) >= 20
        assert not np.any(res.signals["qp_fallback"])
    assert_within_joint_limits(walks["project"].signals, robot)
    assert limit_violations(walks["mujoco"].signals, robot)["position_ticks"] == 0


@pytest.mark.slow
def test_optimal_controller_agrees_step_by_step():
    """The issue's agreement goal, mean |ΔT_i| <= 5 ms and mean |ΔL_i| <= 10 mm, for the main
    job's controller (the optimal one, replanning continuously): measured 2.1 ms and 1.3 mm.
    The deadbeat stabilizers (S2, S4, capture point) and S3 walk a period-2 gait with the
    joint limits on in both simulators whose amplitude the contact model changes (measured
    3.4 ms / 23 mm; README), so they are compared in the README, not held to the goal here."""
    w = _walks("optimal")
    sb = step_by_step(w["project"], w["mujoco"], RobotPlantParams().ds_s)
    assert sb["compared_steps"] >= 20
    assert sb["mean_abs_dT_s"] <= 5e-3 and sb["mean_abs_dL_m"] <= 10e-3, sb


def test_step_by_step_of_a_walk_with_itself_is_zero():
    st = make_stabilizer("s2")
    res = walk(RobotPlant(), st, cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega), 3)
    sb = step_by_step(res, res, RobotPlantParams().ds_s)
    assert sb["compared_steps"] == 3
    assert sb["mean_abs_dT_s"] == sb["mean_abs_dL_m"] == 0.0
    assert sb["single_support_force_rms_N"] == {"x": 0.0, "z": 0.0}
    row = sb["steps"][0]
    assert row["T_s"][0] == row["T_s"][1] and row["com_touchdown"]["z_m"][0] > 0.9
    # the landing diagnostics: the same for a walk and itself, one per touchdown, physical
    sb = step_by_step(res, res, RobotPlantParams().ds_s, load_robot())
    la, lb = sb["landings"]
    assert la == lb and la["landings"] == 2
    for r in sb["steps"][1:]:
        a, b = r["landing"]
        assert a == b and a["first_point"] in ("heel", "toe", "both")
        assert abs(a["slide_m"]) < 0.01 and 0 <= a["unloaded_ticks"] <= 10
        assert 0.0 < a["foot_vx_mps"] < 2.0  # (the swing foot lands moving forward)


def test_compare_sim_both_reports_each_simulator(tmp_path, capsys):
    """``pinwalk compare --sim both`` (3 steps of the optimal controller): both walks, their
    step-by-step comparison, the joint-limit counts per simulator and the sensitivity floor,
    in compare.json and in the text table."""
    out = tmp_path / "cmp"
    assert main(["compare", "--sim", "both", "--stabilizer", "optimal", "--steps", "3",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "sim-to-sim: project simulator vs MuJoCo" in text and "floor dT/dL" in text
    res = json.loads((out / "compare.json").read_text())
    w = res["walks"]["optimal"]
    for sim in ("project", "mujoco"):
        assert w[sim]["completed_steps"] == 3 and not w[sim]["fell"]
        assert w[sim]["joint_limits"]["position_ticks"] == 0
    assert w["step_by_step"]["compared_steps"] == 3
    assert [la["landings"] for la in w["step_by_step"]["landings"]] == [2, 2]
    fl = w["sensitivity_floor"]
    assert fl["dxd0_mps"] > 0 and fl["compared_steps"] == 3 and fl["mean_abs_dT_s"] >= 0.0
    # the per-step differences are those whose mean and max the floor reports
    d = np.array(fl["abs_dL_by_step_m"])
    assert len(d) == 3 and d.mean() == pytest.approx(fl["mean_abs_dL_m"], rel=1e-12, abs=1e-15)
    assert d.max() == fl["max_abs_dL_m"]
    assert set(res["simulators"]) == {"project", "mujoco"}


def test_sweep_config_sim():
    assert SweepConfig(plant="robot", sim="mujoco", armature=False).tag == "robot-mujoco"
    assert SweepConfig(plant="robot", sim="mujoco").tag == "robot-mujoco-armature"
    assert SweepConfig(plant="robot", sim="mujoco").header()["sim"] == "mujoco"
    assert "sim" not in SweepConfig().header()  # stored project results keep their header
    with pytest.raises(ParameterError, match="needs --plant robot"):
        SweepConfig(plant="swm", sim="mujoco")


@pytest.mark.slow
def test_main_job_walks_in_mujoco(tmp_path, capsys, robot):
    """The main job in MuJoCo, ``pinwalk walk --sim mujoco --plant robot --stabilizer optimal
    --push 1.0``: it completes its 20 steps and recovers the push (measured: 1 step after it),
    no joint passes a position limit, no QP fallback, and the summary names the simulator and
    its parameters."""
    out = tmp_path / "run"
    assert main(["walk", "--sim", "mujoco", "--plant", "robot", "--stabilizer", "optimal",
                 "--push", "1.0", "--viz", "none", "--json", "--out", str(out)]) == 0
    rep = json.loads(capsys.readouterr().out)
    s = rep["summary"]
    assert not s["fell"] and not s["numerical_failure"] and s["recovered"], s["fall_reason"]
    assert s["simulator"]["name"] == "mujoco" and s["simulator"]["position_limits"]
    assert s["simulator"]["solref"] == list(MujocoParams().solref)
    assert sum(1 for r in rep["steps"] if r["T"] is not None) >= 20
    assert s["joint_limits"]["position_ticks"] == 0 and s["qp"]["fallback_ticks"] == 0
    assert json.loads((out / "summary.json").read_text())["simulator"]["name"] == "mujoco"
    log = np.load(out / "log.npz")
    assert limit_violations(log, robot)["position_ticks"] == 0


@pytest.mark.parametrize("sim_cls", [Simulator, MujocoSimulator])
def test_copied_simulator_steps_on_bit_for_bit(robot, sim_cls):
    """``copy.deepcopy`` of a simulator mid-motion (0.3 s of a joint PD with a 7 rad/s torque
    ripple from the standing pose, feet on the ground; then a push): the copy and the original,
    given the same torques, keep the same state, impulses and contact flags, bit for bit, for
    0.7 s more — MuJoCo's data (state, warm start, contacts, sensors) copied whole, the views
    into it and into Pinocchio's data re-made on the copy."""
    qa = robot.joint_angles(robot.q_standing)

    def ctrl(t, q, v):
        return 300.0 * (qa - q[robot.actuated_q]) - 5.0 * v[robot.actuated_v] \
            + 20.0 * np.sin(7.0 * t)

    a = sim_cls(robot, pushes=[Push("torso", 0.5, 0.05, (60.0, 0.0))])
    for _ in range(300):
        a.step(ctrl(a.t, a.q, a.v))
    b = copy.deepcopy(a)
    contacts = 0
    for _ in range(700):
        ra, rb = a.step(ctrl(a.t, a.q, a.v)), b.step(ctrl(b.t, b.q, b.v))
        assert np.array_equal(a.q, b.q) and np.array_equal(a.v, b.v) and a.t == b.t
        assert np.array_equal(ra.impulses, rb.impulses)
        assert np.array_equal(ra.in_contact, rb.in_contact)
        contacts += bool(np.any(ra.in_contact))
    assert contacts == 700 and not a.fallen


@pytest.mark.slow
@pytest.mark.parametrize("name, ratio", [("s2", 0.0), ("optimal", 1.0)])
def test_mujoco_walk_resumes_from_a_snapshot(name, ratio):
    """The robot plant in MuJoCo snapshotted at step 7 and resumed (unpushed, and with the main
    job's 1.0 push in step 7) equals the whole walk bit for bit, as in the project's
    simulator (``tests/test_robot_walk.py``)."""
    from test_robot_walk import _resume_matches

    _resume_matches("mujoco", name, ratio, 9)


def test_non_finite_state_is_a_fall(robot, tmp_path, monkeypatch):
    """MuJoCo meets a NaN torque by zeroing the controls and a NaN state by resetting its data,
    silently: both must be falls (as the project's simulator's non-finite state), reported as
    a Python warning, with no MUJOCO_LOG.TXT written into the working directory."""
    monkeypatch.chdir(tmp_path)
    s = MujocoSimulator(robot, SimParams(clip_torques=False))
    with pytest.warns(RuntimeWarning, match="MuJoCo: Nan, Inf or huge value in CTRL"):
        res = s.step(np.array([np.nan, 0.0, 0.0, 0.0, 0.0, 0.0]))
    assert res.fallen and res.numerical_failure
    assert res.fall_reason.startswith("numerical_failure: non-finite state (MuJoCo warning: "
                                      "badctrl)")
    s.reset()
    v = np.zeros(robot.nv)
    v[0] = np.nan
    s.reset(robot.q_standing, v)
    with pytest.warns(RuntimeWarning, match="MuJoCo"):
        res = s.step(np.zeros(6))
    assert res.fallen and res.numerical_failure and "non-finite state" in res.fall_reason
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("mj", [MujocoParams(), MujocoParams.engine_defaults()],
                         ids=["stiff", "mujoco-defaults"])
def test_touchdown_events_agree_on_the_same_drop(robot, mj):
    """The plant's touchdown rule (the feet's normal force above
    ``RobotPlantParams.touchdown_force_N``) fires within 2 ticks in both simulators on the same
    motion — the robot dropped flat-footed at 0.3 m/s from 1 cm under the same joint PD —, for
    the stiff default contact and for MuJoCo's own soft one (20 ms): the project's speculative
    contact catches the landing in the tick the points reach the ground, MuJoCo's in the tick
    they penetrate, where its reference damping (b v = 2 v / tau) already gives more than
    30 N; the second tick allows for the force ramp. (Measured: 18, 19, 19.)"""
    q0 = robot.q_standing.copy()
    q0[robot.idx_q["base_z"]] += 0.01
    v0 = np.zeros(robot.nv)
    v0[robot.idx_v["base_z"]] = -0.3
    qa = robot.joint_angles(robot.q_standing)

    def ctrl(t, q, v):
        return 300.0 * (qa - q[robot.actuated_q]) - 5.0 * v[robot.actuated_v]

    f_td = RobotPlantParams().touchdown_force_N
    ticks = []
    for sim in (Simulator(robot, q0=q0, v0=v0), MujocoSimulator(robot, mj_params=mj, q0=q0,
                                                                   v0=v0)):
        fz = sim.run(ctrl, 0.05).forces[:, :, 1].sum(axis=1)
        assert (fz > f_td).any()
        ticks.append(int(np.argmax(fz > f_td)))
    assert abs(ticks[1] - ticks[0]) <= 2, ticks
