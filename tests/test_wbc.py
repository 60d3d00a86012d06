"""The centroidal-momentum QP (ProxSuite) on the seven-link robot: physical properties."""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pinwalk.multibody.model import load_robot
from pinwalk.multibody.simulator import Simulator
from pinwalk.multibody.wbc import FootTask, WbcParams, WbcTask, WholeBodyController
from pinwalk.plants.base import InitialState, Wrench
from pinwalk.plants.robot import RobotPlant
from pinwalk.stabilizers.base import StepDecision, StepPlan

ROOT = Path(__file__).resolve().parent.parent
STAND = StepPlan(StepDecision(L=0.0, T=math.inf, p0=math.nan, q0=math.nan))


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _stand_ticks(plant, n, wrench_at=None):
    """Stand in double support with DCM feedback on the CoP over the support polygon."""
    r = plant.robot
    lo = min(r.sole_pose(plant.sim.q, s)[0] for s in ("left", "right")) - 0.09
    hi = max(r.sole_pose(plant.sim.q, s)[0] for s in ("left", "right")) + 0.09
    mid = 0.5 * (lo + hi)
    w = plant.walker.omega
    log = []
    for k in range(n):
        m = plant.measure()
        xi = m.x + m.xd / w
        z = min(max(xi + 1.0 * (xi - mid), lo), hi)
        wr = wrench_at(k) if wrench_at else Wrench()
        plant.advance(z, mid, 0.0, plant.dt, wr, STAND)
        log.append((m.x, m.xd, plant.measure().extra["contact_forces"].copy(),
                    plant.measure().extra["qp_status"]))
        if plant.fallen:
            break
    return log


def test_standing_forces_sum_to_weight(robot):
    """At rest in double support the QP's normal forces carry M g (sim and QP agree)."""
    plant = RobotPlant(robot=robot)
    plant.reset(InitialState(x0=0.0, xd0=0.0, z_swing=0.15, z_stance=-0.15))
    log = _stand_ticks(plant, 300)
    f = log[-1][2]
    # after 0.3 s the transient of the start has decayed: |residual| well below 1 %
    assert f[:, 1].sum() == pytest.approx(robot.mass * robot.gravity, rel=1e-3)
    assert not plant.fallen
    assert all(s == 0 for *_, s in log)


def test_standing_balance_under_a_small_push_without_stepping(robot):
    """A 10 N·s horizontal push on the torso (0.13 m/s of CoM velocity for 75 kg) is absorbed
    in double support: no fall, every contact point keeps a positive normal force, the CoM
    comes back to rest (|ẋ| < 1 cm/s after 2 s)."""
    plant = RobotPlant(robot=robot)
    plant.reset(InitialState(x0=0.0, xd0=0.0, z_swing=0.15, z_stance=-0.15))
    push = (lambda k: Wrench(100.0, 0.0, 0.0) if 200 <= k < 300 else Wrench())
    log = _stand_ticks(plant, 2300, push)
    assert not plant.fallen
    fz = np.array([f[:, 1] for _, _, f, _ in log[10:]])
    assert fz.min() > 0.0
    assert abs(log[-1][1]) < 0.01
    assert max(abs(x) for x, *_ in log) > 0.005  # the push did move the CoM


def test_qp_torques_reproduce_qp_accelerations_in_the_simulator(robot):
    """While contacts hold, the QP's torques fed to the simulator give back the QP's v̇.

    The QP solves rigid-contact dynamics with the sole acceleration J v̇ = −J̇ v − K_d J v; the
    simulator resolves the same contacts at the velocity level (exact NCP) with semi-implicit
    Euler. With sticking contacts and J v ≈ 0 both are the same rigid-body dynamics, so the
    difference is the simulator's O(dt) discretisation and the QP tolerance (1e-6): 1e-3 rad/s²
    (relative 1e-4 of the largest acceleration here) bounds it with margin.
    """
    wbc = WholeBodyController(robot)
    sim = Simulator(robot, q0=robot.q_walking)
    M = robot.mass
    worst = 0.0
    for k in range(400):
        c, cd = robot.com(sim.q, sim.v)
        # sway the CoM sinusoidally in double support: a non-trivial momentum reference
        a_ref = 0.5 * math.sin(2 * math.pi * k / 400) - 20.0 * cd[0]
        hd = np.array([M * a_ref, M * (400.0 * (1.0 - c[2]) - 40.0 * cd[2]), 0.0])
        out = wbc.solve(sim.q, sim.v, WbcTask(hd, {"left": FootTask(), "right": FootTask()}))
        v0 = sim.v.copy()
        res = sim.step(out.tau)
        assert out.status == "solved" and not res.fallen
        if k > 50:
            worst = max(worst, float(np.max(np.abs((sim.v - v0) / sim.params.dt_s - out.vdot))))
    assert worst < 1e-3


def test_infeasible_reference_is_handled_and_flagged(robot):
    """References the QP cannot realise never crash the controller.

    * 20 g of forward momentum rate: beyond the friction cone; the QP returns its best
      compromise, torques finite and within the limits.
    * Zero torque limits with the contact forces pinned (f_min = f_max): the actuated rows of
      the dynamics cannot hold, the QP is primal infeasible; fallback 2 drops the torque limits
      and clips the torques (status "solved_without_torque_limits", flagged).
    * A non-finite reference (NaN): no solution; the previous good torques are held, flagged,
      and the QP's accelerations are reported as NaN rather than pretended.
    """
    wbc = WholeBodyController(robot)
    q, v = robot.q_walking, np.zeros(robot.nv)
    feet = {"left": FootTask(), "right": FootTask()}
    out = wbc.solve(q, v, WbcTask(np.array([20 * 9.8 * robot.mass, 0.0, 0.0]), feet))
    assert np.all(np.abs(out.tau) <= robot.tau_max + 1e-9)
    assert np.all(np.isfinite(out.tau))
    pinned = WholeBodyController(robot, WbcParams(f_min_N=2.0, f_max_N=2.0 + 1e-9))
    pinned.tau_max = np.zeros(6)
    out0 = pinned.solve(q, v, WbcTask(np.zeros(3), feet))
    assert out0.fallback and out0.status == "solved_without_torque_limits"
    np.testing.assert_array_equal(out0.tau, np.zeros(6))
    good = wbc.solve(q, v, WbcTask(np.zeros(3), feet))
    assert good.status == "solved" and not good.fallback
    bad = wbc.solve(q, v, WbcTask(np.array([math.nan, 0.0, 0.0]), feet))
    assert bad.fallback and bad.status != "solved"
    np.testing.assert_array_equal(bad.tau, good.tau)
    assert np.all(np.isnan(bad.vdot))


def test_qp_status_and_timings_are_logged(robot):
    plant = RobotPlant(robot=robot)
    plant.reset(InitialState(x0=0.0, xd0=0.0, z_swing=0.15, z_stance=-0.15))
    _stand_ticks(plant, 20)
    ex = plant.measure().extra
    for key in ("qp_status", "qp_iterations", "qp_solve_us", "qp_build_us", "qp_fallback",
                "tau", "contact_forces", "hdot_ref", "hdot_achieved", "robot_q"):
        assert key in ex
    assert ex["qp_solve_us"] > 0.0


def test_wbc_params_validation():
    with pytest.raises(ValueError, match="mu"):
        WbcParams(mu=0.0)
    with pytest.raises(ValueError, match="f_max_N"):
        WbcParams(f_min_N=10.0, f_max_N=5.0)
    with pytest.raises(ValueError, match="foot mode"):
        r = load_robot()
        WholeBodyController(r).solve(r.q_walking, np.zeros(9),
                                     WbcTask(np.zeros(3), {"left": FootTask("fly"),
                                                           "right": FootTask()}))


# ------------------------------------------------------------------ fallback 1: the cold start
# A hard QP of fallback 1 (the warm-started solve failed), stored from a sweep case: S4, push
# +40 N s at 0.25 s of step 2, joint-limit rows off (8 rows: friction and unilateral contact);
# the cold solve ends at the iteration cap (1166 iterations here, 1387 with the native build).
HARD_QP = Path(__file__).parent / "data" / "hard_qp.npz"

COLD = """
import sys, types
pad = bytearray(int(sys.argv[1]))  # another heap layout
import numpy as np
from pinwalk.multibody import wbc
from pinwalk.multibody.model import load_robot
d = np.load(sys.argv[2])
ctrl = wbc.WholeBodyController(load_robot(), wbc.WbcParams(joint_limits=False, eps_rel=0.0))
ctrl.tau_max = d["tau_max"]
lay = types.SimpleNamespace(**{k: d[k] for k in ("H", "g", "C", "lo", "up")})
junk, out = [], set()
for k in range(12):
    junk += [np.empty(7 * k + 1), bytearray(13 * k + 5)]  # each object on other addresses
    qp = ctrl._new_qp(lay, False)
    qp.solve()
    r = qp.results
    out.add((int(r.info.iter), str(r.info.status), r.x.tobytes(), r.z.tobytes()))
print(wbc.PROXSUITE_BUILD, len(out), min(o[0] for o in out), min(o[1] for o in out))
"""


@pytest.mark.parametrize("build", ["default", "native"])
def test_cold_start_of_fallback_1_is_reproducible(build):
    """The same stored hard QP, solved cold in 12 fresh QP objects (each allocated on other
    heap addresses) in each of two fresh processes, gives one result: the same iteration
    count, x and z to the bit. ``native``: ProxSuite's vectorised build, whose arithmetic
    depends on the heap alignment; from ProxSuite's default EQUALITY_CONSTRAINED_INITIAL_GUESS
    it gave two results (1144 or 1235 iterations) on this QP, from NO_INITIAL_GUESS one."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT),
                                                       os.environ.get("PYTHONPATH", "")]))
    env.pop("PINWALK_PROXSUITE", None)
    if build == "native":
        env["PINWALK_PROXSUITE"] = "native"
    outs = []
    for pad in (1, 100003):
        r = subprocess.run([sys.executable, "-c", COLD, str(pad), str(HARD_QP)], env=env,
                           capture_output=True, text=True, timeout=300, check=True)
        outs.append(r.stdout.split())
    for built, n_results, iters, status in outs:
        assert n_results == "1", (built, outs)
        # a hard QP: the solve runs to the cap, over the many iterations where
        # the alignment-dependent arithmetic of the vectorised build diverged
        assert status.endswith("MAX_ITER_REACHED") and int(iters) > 200, outs
    assert outs[0] == outs[1]
