"""The compiled step numerics (pinwalk/multibody/_sim_kernel.c) equal the NumPy ones (pinwalk/multibody/simulator.py).

Both paths solve the same NCP from the same Pinocchio pass: the kernel builds the contact
Jacobians from the joint Jacobians and factorises with its own Cholesky / LU, NumPy takes
``getFrameJacobian`` and LAPACK. Stepped in lock-step from the same state (and warm start) over
a recorded robot walk, a tilted landing with pushes (impacts, the Gauss-Seidel fallback, steps
with no contact) and a push that topples the robot, they must pick the same candidate points,
contact modes, solver path and iterations, flag the same falls, and give the same state:
q, v to 1e-12 relative (measured 1e-14), the normal impulses and each foot's total impulse to
1e-12 of the largest impulse (measured 2e-14). Not the tangential split between the heel and
the toe of a flat foot: their two tangential rows are identical, so the split is fixed by the
1e-9 regularisation only (module docstring of sim.py) and round-off of 1e-16 becomes ~1e-7
there (measured 6e-7 of the largest impulse); it is compared to 1e-5, and it moves neither the
robot nor the foot's total. The joint-limit impulses (stops and speed bounds, alone or in the
same step as contacts) are compared like the normal impulses, to 1e-12 of the step's largest
impulse (measured 4e-14 of it).
"""

import copy
import dataclasses

import numpy as np
import pytest

from pinwalk.errors import ParameterError
from pinwalk.multibody import simulator as sim_mod
from pinwalk.multibody.model import load_robot
from pinwalk.multibody.simulator import Push, SimParams, Simulator

needs_kernel = pytest.mark.skipif(sim_mod._sim_kernel is None,
                                  reason="the C extension pinwalk.multibody._sim_kernel is not built")


#: compiled steps whose forces, limit torques and CoP came from the kernel (``derived()``)
DERIVED_CHECKED = [0]


def _check_derived(res) -> None:
    """A compiled step's forces, net limit torques and CoP, as its kernel wrote them, are the
    StepResult properties' own formulas on its impulses, to the bit (the same operations in
    the same order); a step the kernel did not finish (the Gauss-Seidel fallback) has none."""
    if res._derived is None:
        return
    got = (res.forces.copy(), res.limit_torques.copy(), res.cop_x)
    ref = dataclasses.replace(res)  # the same fields, the derived values recomputed
    assert ref._derived is None
    assert np.array_equal(ref.forces, got[0]) and np.array_equal(ref.limit_torques, got[1])
    assert (ref.cop_x == got[2]) or (np.isnan(ref.cop_x) and np.isnan(got[2]))
    assert not res.forces.flags.writeable and not res.limit_torques.flags.writeable
    DERIVED_CHECKED[0] += 1


def _lockstep(robot, params, q0, v0, steps, pushes=()):
    """Step a compiled and a NumPy simulator on the same inputs ``steps`` [(tau, f_ext)],
    the compiled one reset to the NumPy state before every step; returns the solver paths and
    the number of steps with a limit impulse and with a limit and a contact impulse."""
    sims = [Simulator(robot, params=SimParams(**{**params.__dict__, "kernel": k}), q0=q0,
                      v0=v0, pushes=pushes) for k in ("compiled", "numpy")]
    c, n = sims
    assert (c.kernel, n.kernel) == ("compiled", "numpy")
    paths = set()
    n_lim = n_both = 0
    for tau, f_ext in steps:
        c.q, c.v, c.t = n.q.copy(), n.v.copy(), n.t
        c._modes[:] = n._modes
        c._lam_prev[:] = n._lam_prev
        a, b = c.step(tau, f_ext), n.step(tau, f_ext)
        assert (a.active_mask, a.solver, a.iterations) == (b.active_mask, b.solver, b.iterations)
        assert np.array_equal(c._modes, n._modes)
        assert np.array_equal(a.positions, b.positions)
        assert (a.fallen, a.fall_reason) == (b.fallen, b.fall_reason)
        for x, y in ((c.q, n.q), (c.v, n.v)):
            assert np.max(np.abs(x - y)) <= 1e-12 * (1.0 + np.max(np.abs(y)))
        scale = 1e-300 + np.max(np.abs(b.impulses))
        la, lb = a.impulses, b.impulses
        assert np.max(np.abs(la[:, 1] - lb[:, 1])) <= 1e-12 * scale
        feet_a, feet_b = la[0::2] + la[1::2], lb[0::2] + lb[1::2]  # CONTACT_POINTS: heel, toe
        assert np.max(np.abs(feet_a - feet_b)) <= 1e-12 * scale
        assert np.max(np.abs(la[:, 0] - lb[:, 0])) <= 1e-5 * scale
        # one linear solve gives the contact and limit impulses: round-off is relative to its
        # largest entry (N s and N m s are commensurate here: the contact levers are ~1 m)
        scale_l = max(scale, np.max(b.limit_impulses))
        assert np.max(np.abs(a.limit_impulses - b.limit_impulses)) <= 1e-12 * scale_l
        assert (a.fall_kind, a.numerical_failure) == (b.fall_kind, b.numerical_failure)
        _check_derived(a)
        paths.add(a.solver)
        has_lim = bool(b.limit_impulses.any())
        n_lim += has_lim
        n_both += has_lim and bool(b.in_contact.any())
    return paths, n_lim, n_both


@needs_kernel
def test_compiled_step_equals_numpy_step_on_a_robot_walk(recorded_walk):
    w = recorded_walk
    # mode solves (and, since the controller honours the joint limits, a touchdown that needs
    # the Gauss-Seidel fallback): every step of either kind compared
    n0 = DERIVED_CHECKED[0]
    assert "mode" in _lockstep(w.robot, w.sim_params, w.q0, w.v0, w.sim_inputs)[0]
    assert DERIVED_CHECKED[0] - n0 >= len(w.sim_inputs) // 2  # (the kernel finished them)


def _posture_inputs(robot, sim, n, kp, kd, f_ext=lambda k: None):
    """The inputs [(tau, f_ext)] of ``n`` steps of ``sim`` under a joint PD about the standing
    posture + gravity compensation (until a fall)."""
    qa0 = robot.joint_angles(robot.q_standing)
    steps = []
    for k in range(n):
        tau = (robot.contact_gravity_torques(sim.q) + kp * (qa0 - sim.q[robot.actuated_q])
               - kd * sim.v[robot.actuated_v])
        steps.append((tau, f_ext(k)))
        if sim.step(*steps[-1]).fallen:
            break
    return steps


@needs_kernel
def test_compiled_step_equals_numpy_step_through_impacts_and_pushes():
    """A tilted landing (heel-first impact, steps with no contact), a scheduled push and a
    per-step external wrench (the generalized-force path). The active-set iterations solve
    every step of it; with one mode solve allowed (``max_mode_solves=1``) the impacts go through
    the Gauss-Seidel fallback, which both paths must finish alike. On the rigid-body robot
    (``armature=False``), on which the scenario was staged (with the rotor inertia the
    Gauss-Seidel fallback also ends inexact, another path)."""
    robot = load_robot(armature=False)
    q0 = robot.q_standing.copy()
    q0[robot.idx_q["base_z"]] += 0.02
    q0[robot.idx_q["base_pitch"]] += 0.05
    pushes = [Push("pelvis", 0.15, 0.05, (150.0, 0.0))]
    sim = Simulator(robot, q0=q0, mu=0.5, params=SimParams(kernel="numpy"), pushes=pushes)
    steps = _posture_inputs(robot, sim, 400, 300.0, 3.0,
                            lambda k: {"torso": (0.0, 0.0, 5.0)} if 200 < k < 220 else None)
    assert not sim.fallen
    paths, _, _ = _lockstep(robot, SimParams(mu=0.5), q0, np.zeros(robot.nv), steps, pushes)
    assert paths == {"none", "mode"}
    paths, _, _ = _lockstep(robot, SimParams(mu=0.5, max_mode_solves=1), q0,
                            np.zeros(robot.nv), steps, pushes)
    assert paths == {"none", "mode", "gs"}


@needs_kernel
def test_compiled_step_equals_numpy_step_until_a_fall():
    """A push topples the robot: the kernel's fall screen flags the same step, with the same
    reason, as the NumPy fall check."""
    robot = load_robot()
    pushes = [Push("shoulder", 0.1, 0.2, (400.0, 0.0))]
    sim = Simulator(robot, params=SimParams(kernel="numpy"), pushes=pushes)
    steps = _posture_inputs(robot, sim, 3000, 800.0, 40.0)
    assert sim.fallen
    _lockstep(robot, SimParams(), robot.q_standing, np.zeros(robot.nv), steps, pushes)


@needs_kernel
def test_compiled_step_equals_numpy_step_with_limit_rows():
    """Limit rows alone and together with contacts, both paths in lock-step (same candidate
    rows, modes - those of the limit rows included -, solver paths, iterations, state):

    - the robot suspended without gravity, -200 N m on its left hip: the hip runs at its speed
      limit, then onto its stop (-1.9 rad); the passive joints hit their own limits;
    - standing, both knees driven straight (their PD target ramped to -0.1 rad over 0.6 s):
      the knee stops (q = 0) carry the robot together with the foot contacts, until it tips
      onto a toe; and the same with one mode solve allowed (the Gauss-Seidel fallback with limit
      rows).

    On the rigid-body robot (``armature=False``), on which the scenario's tick counts were set.
    """
    robot = load_robot(armature=False)
    q0 = robot.q_standing.copy()
    q0[robot.idx_q["base_z"]] += 1.0
    tau = np.zeros(6)
    tau[0] = -200.0
    flight = SimParams(gravity_mps2=0.0, velocity_limits=True)  # the hard speed rows
    paths, n_lim, _ = _lockstep(robot, flight, q0, np.zeros(robot.nv), [(tau, None)] * 400)
    assert paths == {"none", "mode"} and n_lim > 300
    rows = {"velocity_limits": True, "actuator_speed_limit": False}  # every kind of limit row
    sim = Simulator(robot, params=SimParams(kernel="numpy", **rows))
    qa0 = robot.joint_angles(robot.q_standing)
    steps = []
    for _ in range(800):
        qa = qa0.copy()
        qa[[1, 4]] = qa0[1] + min(1.0, sim.t / 0.6) * (-0.1 - qa0[1])
        steps.append((robot.contact_gravity_torques(sim.q) + 1500.0 * (qa - sim.q[robot.actuated_q])
                      - 60.0 * sim.v[robot.actuated_v], None))
        assert not sim.step(steps[-1][0]).fallen
    z = np.zeros(robot.nv)
    paths, _, n_both = _lockstep(robot, SimParams(**rows), robot.q_standing, z, steps)
    assert "mode" in paths and n_both > 100
    paths, _, n_both = _lockstep(robot, SimParams(max_mode_solves=1, **rows), robot.q_standing, z,
                                 steps)
    assert "gs" in paths and n_both > 100


@needs_kernel
def test_compiled_step_equals_numpy_step_with_a_saturated_governor():
    """The effort-capped speed governor (``governor_effort_cap``): a 300 N m moment on the
    suspended robot's left foot overpowers its ankle's 200 N m brake. The kernel rejects a mode
    solution above a row's cap, as the NumPy path does, and both finish the step alike in
    Python (Gauss-Seidel with the box projection, the polish with saturated rows): same paths,
    modes, impulses and state in lock-step; then the ankle is stopped by its stop (position
    rows too) and a torque drives the knee at its speed (an active, unsaturated row). With the
    actuators' armature, as in test_sim's governor test (without it the foot is at 21 rad/s
    after one tick)."""
    robot = load_robot(armature=True)
    q0 = robot.q_standing.copy()
    q0[robot.idx_q["base_z"]] += 1.0
    params = SimParams(gravity_mps2=0.0, velocity_limits=True, governor_effort_cap=True)
    tau = np.zeros(6)
    tau[1] = -60.0
    steps = [(np.zeros(6), {"left_foot": (0.0, 0.0, 300.0)})] * 30 + [(tau, None)] * 200
    paths, n_lim, _ = _lockstep(robot, params, q0, np.zeros(robot.nv), steps)
    assert "gs" in paths and n_lim > 100


@needs_kernel
def test_kernel_rejects_wrong_inputs():
    """Wrong buffers reach the kernel as clear errors, never as a crash."""
    robot = load_robot()
    sim = Simulator(robot, params=SimParams(kernel="compiled"))
    sim.q = sim.q.astype(np.float32)
    with pytest.raises(ParameterError, match="q must be a float64 vector.*Simulator.q and .v"):
        sim.step(np.zeros(6))
    k = sim_mod._sim_kernel
    with pytest.raises(TypeError, match="takes 23 arguments, got 2"):
        k.step(sim._ws, sim._meta)
    args = [sim._ws, sim._meta, *[np.zeros(9)] * 3, np.eye(9), np.zeros((6, 9)), None,
            np.zeros(16, dtype=np.int64), np.zeros(9), np.zeros(9), np.zeros(20),
            np.zeros((4, 3)), *[np.zeros(3)] * 10]
    # all points on the ground, v = 0: sticking; q = 0 is within every joint's limits (the
    # knees exactly at their lower stop, at rest: not a candidate)
    assert k.step(*args) == (15, 0, 1, 1, 1)
    bad = list(args)
    bad[1] = sim._meta[:5]
    with pytest.raises(TypeError, match="meta must be a contiguous array of format 'q' and at "
                                        "least 21 items"):
        k.step(*bad)
    bad = list(args)
    bad[10] = np.zeros(9)[::2]
    with pytest.raises(TypeError, match="v_new must be a contiguous writable array"):
        k.step(*bad)
    bad = list(args)
    bad[8] = np.zeros(16)
    with pytest.raises(TypeError, match="modes must be a contiguous writable array of format "
                                        "'q'"):
        k.step(*bad)
    bad = list(args)
    bad[6] = np.zeros((3, 9))
    with pytest.raises(TypeError, match="J must be a float64 matrix of at least 6 x 9"):
        k.step(*bad)


def test_kernel_choice_is_validated(monkeypatch):
    with pytest.raises(ParameterError, match="kernel = 'fortran' is not a known kernel"):
        SimParams(kernel="fortran")
    monkeypatch.setattr(sim_mod, "_sim_kernel", None)
    robot = load_robot()
    with pytest.raises(ParameterError, match="is not built"):
        Simulator(robot, params=SimParams(kernel="compiled"))
    assert Simulator(robot).kernel == "numpy"


@needs_kernel
@pytest.mark.parametrize("clip,speed", [(True, True), (True, False), (False, True),
                                        (False, False)])
def test_compiled_applied_torque_equals_python(clip, speed):
    """The kernel's applied torques (effort clipping, then the actuator speed model) are the
    Python ones bit for bit, on torques within, at and beyond the effort limits (NaN too) and
    velocities below, at and beyond the rated speeds of either sign; also what the step's
    Pinocchio pass reads (``_tau_full``)."""
    robot = load_robot()
    sim = Simulator(robot, params=SimParams(kernel="compiled", clip_torques=clip,
                                            actuator_speed_limit=speed))
    rng = np.random.default_rng(3)
    tm, vr, av = sim._tau_max, sim._v_rated, sim._act_v
    for _ in range(300):
        tau = rng.choice([-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5], 6) * tm
        tau[rng.random(6) < 0.1] = np.nan
        v = np.zeros(robot.nv)
        v[av] = rng.choice([-1.2, -1.0, -0.3, 0.0, 0.3, 1.0, 1.2], 6) * vr
        sim.v = v
        ref = sim._applied_torque(tau)
        got = sim._applied_torque_compiled(sim._ctx, tau)
        assert np.array_equal(got, ref, equal_nan=True)
        assert np.array_equal(sim._tau_full[av], ref, equal_nan=True)


@needs_kernel
def test_copy_of_a_compiled_simulator_steps_on_alike():
    """``copy.deepcopy`` binds the copy's kernel to its own buffers (workspace, warm start,
    Pinocchio data): copy and original, stepped alike, stay bit-identical, and stepping one
    leaves the other untouched."""
    robot = load_robot()
    sim = Simulator(robot, params=SimParams(kernel="compiled"))
    steps = _posture_inputs(robot, sim, 150, 300.0, 3.0)
    twin = copy.deepcopy(sim)
    q_before = twin.q.copy()
    a = sim.step(steps[-1][0])
    assert np.array_equal(twin.q, q_before)
    b = twin.step(steps[-1][0])
    assert np.array_equal(sim.q, twin.q) and np.array_equal(sim.v, twin.v)
    assert np.array_equal(a.impulses, b.impulses) and np.array_equal(sim._modes, twin._modes)
