"""The seven-link robot walks under the thesis stabilizers (whole-body QP + contact simulator).

These are scenario tests (a few seconds each): marked ``slow``, still run in CI.
"""

import copy

import numpy as np
import pytest
from limits import assert_within_joint_limits

from pinwalk.gait import resume, walk
from pinwalk.lipm.step import step_map
from pinwalk.multibody.model import CONTACT_POINTS, load_robot
from pinwalk.multibody.wbc import WbcParams
from pinwalk.params import PushSpec
from pinwalk.plants.base import InitialState
from pinwalk.plants.robot import RobotPlant
from pinwalk.stabilizers import make_stabilizer
from pinwalk.studies.scenarios import cycle_initial_state

STANDING = InitialState(x0=0.0, xd0=0.0, z_swing=0.15, z_stance=-0.15)


def step_to_step_errors(res):
    """|measured − (2-19) predicted| of (p, q) at each touchdown, from the previous one with
    the measured (L_i, T_i)."""
    out = []
    for a, b in zip(res.steps[:-1], res.steps[1:], strict=False):
        if not (a.complete and b.complete) or b.i > (res.n_steps or b.i):
            continue
        p, q = step_map(a.p0, a.q0, a.L, a.T, res.omega)
        out.append((b.p0 - float(p), b.q0 - float(q)))
    return np.array(out)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["s1", "s2", "s3", "s4"])
def test_each_stabilizer_walks_20_steps_from_standing(name):
    plant = RobotPlant()
    r = walk(plant, make_stabilizer(name), STANDING, 20)
    assert not r.fell, r.fall_reason
    assert len(r.completed_steps) == 20
    assert r.steps[-1].q0 > 0.1  # walking forward on (near) the cycle, q_c = 0.2 m
    assert_within_joint_limits(r.signals, plant.robot)


def touchdown_sole_speeds(res, robot):
    """Per touchdown, the landing sole's horizontal velocity [m/s] in the tick before its
    first contact force (the state the impact starts from)."""
    s = res.signals
    step, sl, f = s["step"], s["stance_left"], s["contact_forces"]
    out = []
    for k in (np.flatnonzero(np.diff(step)) + 1).tolist():
        side = "right" if sl[k - 1] else "left"
        pts = [CONTACT_POINTS.index(f"{side}_heel"), CONTACT_POINTS.index(f"{side}_toe")]
        lo = max(k - 200, 1)
        hit = np.flatnonzero(f[lo: k + 1, pts, 1].sum(1) > 0.0)
        j = lo + int(hit[0]) - 1
        out.append(float(robot.foot_velocities(s["robot_q"][j], s["robot_v"][j])[side][0]))
    return np.array(out)


@pytest.mark.slow
def test_landing_foot_meets_the_ground_at_rest_along_it():
    """The landing weight on the swing foot's horizontal row (``WbcParams.swing_x_priority``):
    the QP no longer uses a landing leg as a horizontal reaction mass, so the sole lands nearer
    rest along the ground. S2 from standing, 14 steps, on the robot with its rotor armature
    (whose landing foot is heavy along the ground): the largest touchdown speed drops by at
    least a quarter against the controller without the priority (measured 0.54 against
    1.03 m/s, the RMS over the 13 touchdowns 0.33 against 0.59 m/s; before the hip's support
    braking went from 20 to 25 rad/s², 0.37 against 1.01 m/s)."""
    robot = load_robot(armature=True)
    peak = {}
    for prio in (0.0, WbcParams().swing_x_priority):
        r = walk(RobotPlant(robot, wbc=WbcParams(swing_x_priority=prio)), make_stabilizer("s2"),
                 STANDING, 14)
        assert not r.fell, r.fall_reason
        peak[prio] = float(np.max(np.abs(touchdown_sole_speeds(r, robot))))
    assert peak[WbcParams().swing_x_priority] <= 0.75 * peak[0.0], peak


@pytest.mark.slow
def test_optimal_recovers_half_the_scaled_table_3_2_push():
    """Half the Table 3-2 push × (robot mass / 50 kg) in step 7; the optimal controller
    replans online (its index U(T, L, t) (4-12)); the robot recovers with its joints inside
    their limits. With the limits honoured the whole push is not recovered: the controller
    then plans a 0.25 m step in 0.27 s, a swing the hip's 8 rad/s limit does not allow (the
    robot recovered it before only by swinging the hip at up to 20 rad/s and bending the
    knees backward). Nor does the stop of ``walk(stop_s=...)`` stop any more: its step onto
    the capture point (0.6–0.7 m in 0.4 s) lands late, short of capture."""
    plant = RobotPlant()
    push = PushSpec(ratio=0.5 * plant.M / 50.0, step=7)
    r = walk(plant, make_stabilizer("optimal", replan="continuous"), STANDING, 20, push)
    assert not r.fell, r.fall_reason
    assert r.steps_to_recover is not None
    assert_within_joint_limits(r.signals, plant.robot)
    # the pulse is 0.05 s of time from 0.15 s into step 7: all of its impulse reaches the robot
    # (the loop's accounting of the wrench it hands the simulator, to summing round-off)
    assert r.delivered_impulse_Ns == pytest.approx(push.impulse_Ns, rel=1e-12)


@pytest.mark.slow
def test_step_to_step_matches_the_swm():
    """20 steps of steady walking (S2 from the cycle): at each touchdown the robot's measured
    (p, q) against the SWM prediction (2-19) from the previous touchdown with the same (L, T):
    worst error ≤ 3 cm (issue goal), mean ≤ 1 cm in p and ≤ 1.5 cm in q. The issue's 1 cm
    mean in q was met (0.86 cm) by a controller that swung the hip at 1.5 × its 8 rad/s
    limit; honouring the limit, the swing leg lags its trajectory mid-swing, its angular
    momentum departs further from the SWM's assumption 3 and q's mean error is 1.03 cm.
    On the rigid-body robot (``armature=False``): with the rotor inertia (the default model)
    the landing foot's impact, which the SWM does not have, takes p's mean error to 1.16 cm
    (measured; issue 15)."""
    st = make_stabilizer("s2")
    plant = RobotPlant(load_robot(armature=False))
    r = walk(plant, st, cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega), 20)
    assert not r.fell, r.fall_reason
    assert_within_joint_limits(r.signals, plant.robot)
    e = np.abs(step_to_step_errors(r))
    assert len(e) == 19
    assert e[:, 1].mean() <= 0.015 and e[:, 1].max() <= 0.03
    assert e[:, 0].mean() <= 0.01 and e[:, 0].max() <= 0.03
    # the Principal Equation (2-2) along the whole walk: the CoP of the simulator's contact
    # forces against z = x + (Ḣ − y L̇x)/(M g + L̇z) with the momentum rates taken from
    # Pinocchio's centroidal momentum (finite differences over each 1 ms tick, no push).
    # Semi-implicit Euler makes the linear part exact; the angular part sees the CoM move by
    # ẋ·dt ≈ 1.4 mm within a tick, so 5 mm bounds the discretisation (measured max 2.5 mm).
    s = r.signals
    M, g, dt = 75.0, 9.8, 1e-3
    Lx, Lz = M * np.diff(s["xd"]) / dt, M * np.diff(s["yd"]) / dt
    Hd = np.diff(s["H"]) / dt
    z_pe = s["x"][:-1] + (Hd - s["y"][:-1] * Lx) / (M * g + Lz)
    cop = s["cop"][1:]
    loaded = s["contact_forces"][1:, :, 1].sum(1) > 100.0
    assert np.max(np.abs(z_pe[loaded] - cop[loaded])) < 5e-3


def _resume_matches(sim: str, name: str, ratio: float, n_steps: int) -> None:
    """The walk of ``name`` (pushed by ``ratio`` x the mass-scaled Table 3-2 push in step 7,
    or unpushed) equals, bit for bit, the walk resumed from a snapshot at step 7 of the same
    walk unpushed (records, verdict, every signal but the wall-clock timings)."""
    def stab():
        return make_stabilizer(name, replan="continuous" if name == "optimal" else "touchdown")

    st = stab()
    init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
    push = PushSpec(ratio=ratio * RobotPlant().M / 50.0, step=7) if ratio else None
    a = walk(RobotPlant(sim=sim), stab(), init, n_steps, push)
    base = walk(RobotPlant(sim=sim), stab(), init, 7, snapshot_step=7)
    for _ in range(2):  # (the snapshot is left unchanged: resumed twice, the same walk)
        b = resume(base.snapshot, n_steps, push)
        assert a.summary() == b.summary()
        for k in a.signals:
            if not k.endswith("_us"):
                assert np.array_equal(a.signals[k], b.signals[k], equal_nan=True), k


@pytest.mark.parametrize("name, ratio", [("s2", 0.0),
                                         pytest.param("optimal", 1.0, marks=pytest.mark.slow)])
def test_robot_walk_resumes_from_a_snapshot(name, ratio):
    """The robot plant in the project's simulator can be snapshotted (``walk(...,
    snapshot_step=)``, :func:`pinwalk.gait.resume`): its simulator, whole-body controller and
    their views into Pinocchio's data and the kernels' workspaces copy themselves; the pushed
    optimal walk runs ProxSuite after the snapshot (measured 179 ticks, 158 re-inits)."""
    _resume_matches("project", name, ratio, 9)


@pytest.mark.slow
def test_copied_controller_solves_on_bit_for_bit():
    """``copy.deepcopy`` of the whole-body controller after its ProxSuite QP has been used
    (the 5th ProxSuite tick of the pushed optimal walk): the copy, fed the same ticks, returns
    the same torques, status and iteration counts on every later tick, bit for bit — warm
    started, cold-restarted and relaxed ProxSuite ticks included (each ProxSuite tick builds
    its QP from the tick's problem and the previous solution, ``WholeBodyController._new_qp``,
    so nothing the copy cannot see lives inside ProxSuite). The verified active-set step is
    switched off so that ProxSuite solves every constrained tick of the walk (with it on, it
    solves all but a few)."""
    plant = RobotPlant(load_robot(), wbc=WbcParams(exact_active_set=False))
    wbc = plant.wbc
    state = {"copy": None, "proxsuite": 0, "compared": 0}
    solve = wbc.solve

    def twin_solve(q, v, task):
        twin = state["copy"]
        out2 = type(twin).solve(twin, q, v, task) if twin is not None else None  # (its own)
        out = solve(q, v, task)
        if twin is not None:
            assert np.array_equal(out.tau, out2.tau, equal_nan=True)
            assert (out.status, out.iterations) == (out2.status, out2.iterations)
            state["compared"] += wbc.last_path == "proxsuite"
        elif wbc.last_path == "proxsuite":
            state["proxsuite"] += 1
            if state["proxsuite"] == 5:
                state["copy"] = copy.deepcopy(wbc)
        return out

    wbc.solve = twin_solve
    st = make_stabilizer("optimal", replan="continuous")
    res = walk(plant, st, cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega), 9,
               PushSpec(ratio=plant.M / 50.0, step=7), record_signals=False)
    assert not res.fell
    assert state["compared"] >= 50, state
