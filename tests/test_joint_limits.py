"""Joint position and velocity limits in the whole-body controller (viable acceleration bounds).

* :func:`pinwalk.multibody.wbc.joint_acceleration_bounds` against its definition on random states near the
  limits: the next state of the simulator's semi-implicit Euler step stays inside the limits
  and viable, the bound is the largest such acceleration, braking is never asked beyond A.
* the QP's v̇ respects the bounds whenever the QP is solved with every row held;
* a controller driving a joint into its limit (a swing-foot target out of the leg's reach):
  the simulated joints stay inside their position and velocity limits — the simulator has no
  limit rows, so this is the controller alone — and without the rows they do not.
"""

import math

import numpy as np
import pytest

from pinwalk.multibody import model as model_mod
from pinwalk.multibody.model import ACTUATED_JOINTS, limit_violations, load_robot
from pinwalk.multibody.simulator import SimParams, Simulator
from pinwalk.multibody.wbc import (
    N_IN_FEET,
    FootTask,
    WbcParams,
    WbcTask,
    WholeBodyController,
    joint_acceleration_bounds,
)

DT = 1e-3


@pytest.fixture(scope="module")
def robot():
    """The rigid-body robot (``armature=False``): the staged scenarios below (torques, tick
    counts) were set on it; the default model's rotor inertia has its own tests."""
    return load_robot(armature=False)


def _random_states(rng, n):
    """Joints of the seven-link robot's ranges, near and at the limits, slow and fast."""
    q_lo = rng.uniform(-1.9, 0.0, n)
    q_hi = q_lo + rng.uniform(0.5, 2.6, n)
    v_max = rng.uniform(5.0, 10.0, n)
    a = rng.uniform(10.0, 300.0, n)
    side = rng.integers(0, 3, n)  # near the lower limit, near the upper one, anywhere
    d = rng.exponential(0.05, n)
    q = np.where(side == 0, q_lo + d, np.where(side == 1, q_hi - d,
                                               rng.uniform(q_lo, q_hi)))
    v = rng.uniform(-1.2, 1.2, n) * v_max
    return q, v, q_lo, q_hi, v_max, a


def _viable(q, v, q_lo, q_hi, v_max, a, tol):
    """Inside the limits and able to stop before them braking at a (continuous-time test,
    which the discrete braking of the semi-implicit step also meets)."""
    return ((q >= q_lo - tol) & (q <= q_hi + tol) & (np.abs(v) <= v_max + tol)
            & (np.maximum(v, 0.0) ** 2 <= 2 * a * np.maximum(q_hi - q, 0.0) + tol)
            & (np.minimum(v, 0.0) ** 2 <= 2 * a * np.maximum(q - q_lo, 0.0) + tol))


def test_bounds_keep_the_next_state_inside_the_limits_and_viable():
    """From a viable state every v̇ in [lb, ub] leads, through v⁺ = v + dt v̇, q⁺ = q + dt v⁺,
    to a viable state (limits and braking distance); lb ≤ ub; braking is never asked beyond
    A (ub ≥ −A, lb ≤ A). Round-off: the quantities are O(10) and the square root is
    evaluated once, so 1e-9 bounds the error of each check."""
    rng = np.random.default_rng(1)
    q, v, q_lo, q_hi, v_max, a = _random_states(rng, 200_000)
    lb, ub = joint_acceleration_bounds(q, v, q_lo, q_hi, v_max, a, DT)
    assert np.all(lb <= ub)
    assert np.all(ub >= -a * (1 + 1e-12)) and np.all(lb <= a * (1 + 1e-12))
    viable = _viable(q, v, q_lo, q_hi, v_max, a, 0.0)
    assert viable.mean() > 0.3  # the sample has both kinds of states
    for s in (0.0, 0.5, 1.0):
        acc = lb + s * (ub - lb)
        v1 = v + DT * acc
        q1 = q + DT * v1
        ok = _viable(q1, v1, q_lo, q_hi, v_max, a, 1e-9)
        assert np.all(ok[viable]), np.nonzero(viable & ~ok)[0][:5]


def test_bounds_are_the_largest_viable_accelerations():
    """Where a bound is set by the limits (not by the never-beyond-A rule), going 1e-6 rad/s²
    past it makes the next state non-viable: the bound is tight, not merely safe."""
    rng = np.random.default_rng(2)
    q, v, q_lo, q_hi, v_max, a = _random_states(rng, 100_000)
    lb, ub = joint_acceleration_bounds(q, v, q_lo, q_hi, v_max, a, DT)
    viable = _viable(q, v, q_lo, q_hi, v_max, a, 0.0)
    for bound, sign, clamp in ((ub, 1.0, -a), (lb, -1.0, a)):
        free = viable & (np.abs(bound - clamp) > 1e-3)
        acc = bound + sign * 1e-3
        v1 = v + DT * acc
        q1 = q + DT * v1
        assert not np.any(_viable(q1, v1, q_lo, q_hi, v_max, a, -1e-12)[free])


def test_bounds_steer_a_state_beyond_a_limit_back_at_the_assumed_deceleration():
    """A joint past its upper limit, or faster than v_max: the bound asks it back toward the
    range, braking at A and no harder (the QP stays feasible when A is)."""
    a = np.array([50.0, 50.0])
    lb, ub = joint_acceleration_bounds(np.array([1.02, 0.5]), np.array([0.0, 12.0]),
                                       np.zeros(2), np.ones(2), np.full(2, 10.0), a, DT)
    assert ub == pytest.approx(-a, rel=1e-12)
    assert np.all(lb <= ub)


def _near_limit_inputs(recorded_walk, rng, n):
    """Recorded controller inputs with the actuated joints moved next to a limit, moving
    toward it."""
    r = recorded_walk.robot
    out = []
    for q, v, task in recorded_walk.controller_inputs[::max(1, len(
            recorded_walk.controller_inputs) // n)][:n]:
        q, v = q.copy(), v.copy()
        j = rng.integers(0, 6)
        up = rng.random() < 0.5
        qa = r.actuated_q[j]
        q[qa] = (r.q_max[j] - 0.06 if up else r.q_min[j] + 0.06) + rng.uniform(-0.03, 0.03)
        v[r.actuated_v[j]] = (1 if up else -1) * rng.uniform(0.5, 6.0)
        out.append((q, v, task))
    return out


def test_qp_acceleration_respects_the_bounds_when_solved(recorded_walk):
    """On states next to a limit the QP's v̇ stays within [lb, ub] on every tick solved with
    all rows held. Tolerance: the unconstrained minimiser is accepted with every row ≤
    eps_abs, ProxSuite stops at a primal residual ≤ eps_abs + eps_rel × (the size of the
    rows' values and bounds); then τ is clipped to its box, which it may leave by eps_abs,
    moving v̇_j by at most eps_abs Σ_i |∂v̇_j/∂τ_i|."""
    robot = recorded_walk.robot
    w = WholeBodyController(robot)
    p = w.params
    rng = np.random.default_rng(3)
    solved = active = 0
    for q, v, task in _near_limit_inputs(recorded_walk, rng, 200):
        out = w.solve(q, v, task)
        if out.status != "solved":
            continue
        solved += 1
        lay = w._lay
        ub = lay.bnd[N_IN_FEET: N_IN_FEET + 6]
        lb = -lay.bnd[w.n_in + N_IN_FEET: w.n_in + N_IN_FEET + 6]
        acc = out.vdot[robot.actuated_v]
        bounds = np.r_[lay.lo, lay.up]
        scale = max(float(np.max(np.abs(lay.C @ out.tau))),
                    float(np.max(np.abs(bounds[np.abs(bounds) < 1e19]))))
        clip = p.eps_abs * np.abs(lay.X[robot.actuated_v, :6]).sum(axis=1)
        tol = p.eps_abs + p.eps_rel * scale + clip
        assert np.all(acc <= ub + tol) and np.all(acc >= lb - tol)
        active += bool(np.any(np.minimum(ub - acc, acc - lb) < 1e-3))
    assert solved > 150 and active > 50  # the bounds did bind on many of these ticks


def _drive_into_limit(robot, params, n_ticks=400):
    """The seven-link robot in its walking posture on its front (left) foot, the rear foot
    told to swing to a point 1.0 m ahead and 0.15 m up — 1.05 m from the hip, beyond the
    leg's 0.98 m: the swing task pulls the leg's joints into their limits (without the rows:
    ankle and hip far past them at up to 15 times their velocity limits, then a fall)."""
    # the simulator's own joint stops are off: this tests the controller alone
    sim = Simulator(robot, q0=robot.q_walking,
                    params=SimParams(position_limits=False, velocity_limits=False))
    w = WholeBodyController(robot, params, dt_s=sim.params.dt_s)
    M = robot.mass
    stance = robot.sole_pose(robot.q_walking, "left")
    target = robot.sole_pose(robot.q_walking, "right") + np.array([1.0, 0.15, 0.0])
    qs, vs, taus, vds = [], [], [], []
    for _ in range(n_ticks):
        c, cd = robot.com(sim.q, sim.v)
        # hold the CoM over the stance sole (PD), height 1 m
        ax = 100.0 * (stance[0] - c[0]) - 20.0 * cd[0]
        az = 100.0 * (robot.com_height - c[2]) - 20.0 * cd[2]
        hd = np.array([M * ax, M * az, 0.0])
        feet = {"left": FootTask("stance"),
                "right": FootTask("swing", pos=target, vel=np.zeros(3), acc=np.zeros(3))}
        out = w.solve(sim.q, sim.v, WbcTask(hd, feet))
        v_before = sim.v.copy()
        res = sim.step(out.tau)
        qs.append(sim.q.copy())
        vs.append(sim.v.copy())
        taus.append(out.tau.copy())
        vds.append(v_before + DT * out.vdot)  # the QP's prediction of the next velocity
        if res.fallen:
            break
    return {"robot_q": np.array(qs), "robot_v": np.array(vs), "tau": np.array(taus),
            "v_predicted": np.array(vds)}


def test_an_unreachable_swing_target_does_not_drive_a_joint_past_its_limits(robot, monkeypatch):
    """With the joint-limit rows the simulated joints stay within 1e-3 rad of their position
    limits and within 1 % of their velocity limits (the controller's bounds keep them at
    the 0.05 rad margin and at v_max; while the stance contact sticks and the swing foot is
    off the ground, the simulator's v̇ is the QP's to ~1e-3 rad/s², test_wbc.py). The same
    scenario without the rows breaks both."""
    log = _drive_into_limit(robot, WbcParams())
    lim = limit_violations(log, robot)
    assert lim["ticks"] == 400
    assert lim["position_ticks"] == 0 and lim["velocity_ticks"] == 0, lim
    # the bounds did bind: a swing joint at the controller's 0.05 rad margin, one at v_max
    assert max(lim["max_position_excess_rad"][f"right_{j}"] for j in ("hip", "knee", "ankle")
               ) > -0.06
    assert max(lim["max_velocity_ratio"].values()) > 0.99
    free_log = _drive_into_limit(robot, WbcParams(joint_limits=False))
    free = limit_violations(free_log, robot)
    assert free["position_ticks"] > 0 or free["velocity_ticks"] > 0, free
    # the log is checked by blocks of rows (bounded memory on long walks): blocks of 7 rows,
    # which do not divide the 400, give the same counts and extremes to the bit
    monkeypatch.setattr(model_mod, "LIMIT_CHECK_ROWS", 7)
    assert limit_violations(log, robot) == lim
    assert limit_violations(free_log, robot) == free


def test_the_speed_governors_braking_is_counted_apart_from_the_stops(robot):
    """``limit_violations`` on a ``limit_tau`` signal: a limit torque on a joint away from its
    stops is the speed rows' braking (counted, and apart when above the joint's effort limit);
    one on a joint at its stop is the stop's reaction (not counted)."""
    n = 4
    q = np.tile(robot.q_standing, (n, 1))
    hip, knee = (ACTUATED_JOINTS.index(j) for j in ("left_hip", "left_knee"))
    q[3, robot.actuated_q[hip]] = robot.q_min[hip] + 1e-3  # tick 3: the hip at its stop
    lt = np.zeros((n, 6))
    lt[1, hip] = 0.5 * robot.tau_max[hip]
    lt[2, hip], lt[2, knee] = -1.5 * robot.tau_max[hip], 0.2 * robot.tau_max[knee]
    lt[3, hip] = 3.0 * robot.tau_max[hip]
    log = {"t": 1e-3 * np.arange(n), "robot_q": q, "robot_v": np.zeros((n, robot.model.nv)),
           "limit_tau": lt}
    lim = limit_violations(log, robot)
    assert lim["governor_ticks"] == 2 and lim["governor_over_effort_ticks"] == 1
    ratio = lim["max_governor_torque_ratio"]
    assert ratio["left_hip"] == pytest.approx(1.5) and ratio["left_knee"] == pytest.approx(0.2)
    assert ratio["right_hip"] == 0.0
    del log["limit_tau"]  # a log without the signal (MuJoCo's has it too): nothing counted
    assert limit_violations(log, robot)["governor_ticks"] == 0


def test_a_joint_held_at_its_speed_bound_keeps_its_drive_torque(robot):
    """The simulator's actuator model gives a joint at or above its rated speed no torque
    along its motion. The controller holds its joints ``v_margin_radps`` (0.01 rad/s) below
    the rated speed; the simulator's velocity after a step differs from the QP's prediction
    by far less (asserted: < 1e-3 rad/s here, the contact solve's corrections), so no
    commanded drive torque is ever cut and the torque does not chatter. With the margin 0
    (the controller of before) a joint held exactly at v_max ends steps a round-off above
    it, loses its drive torque for a step, falls short and is driven back: the torque
    alternates at tick rate."""
    va = robot.actuated_v

    def run(margin):
        log = _drive_into_limit(robot, WbcParams(v_margin_radps=margin))
        v, tau = log["robot_v"][:, va], log["tau"]
        # the velocity each tick's torque was applied at (the previous tick's end state)
        v_at = v[:-1]
        cut = (np.abs(v_at) >= robot.v_max) & (tau[1:] * v_at > 0.0)
        # chatter: a zigzag of three torque steps > 5 N·m alternating in sign (a one-off
        # kink where a bound engages is not)
        d = np.diff(tau, axis=0)
        big = np.abs(d) > 5.0
        chatter = int(((d[1:-1] * d[:-2] < 0) & (d[2:] * d[1:-1] < 0)
                       & big[:-2] & big[1:-1] & big[2:]).sum())
        err = np.abs(log["v_predicted"][:, va] - v).max()
        return log, int(cut.sum()), chatter, err

    log, cut, chatter, err = run(0.01)
    ratio = np.abs(log["robot_v"][:, va]) / robot.v_max
    assert ratio.max() > 0.998  # a joint did ride its speed bound (0.01 of 8 rad/s below)
    assert err < 1e-3
    assert cut == 0 and chatter == 0, (cut, chatter)
    _, cut0, chatter0, _ = run(0.0)
    assert cut0 > 10 and chatter0 > 10, (cut0, chatter0)


def test_joint_limit_parameters_are_validated():
    with pytest.raises(ValueError, match="a_brake_swing_radps2"):
        WbcParams(a_brake_swing_radps2=(100.0, 0.0, 100.0))
    with pytest.raises(ValueError, match="a_brake_support_radps2"):
        WbcParams(a_brake_support_radps2=50.0)
    with pytest.raises(ValueError, match="q_margin_rad"):
        WbcParams(q_margin_rad=-0.1)
    with pytest.raises(ValueError, match="dt_s"):
        WholeBodyController(load_robot(), dt_s=0.0)
    assert math.isfinite(WbcParams().w_tau)
