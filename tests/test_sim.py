"""Physical properties of the contact simulator (pinwalk.multibody.simulator)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pinwalk import gait
from pinwalk.multibody import simulator as sim_mod
from pinwalk.errors import ModelError, ParameterError
from pinwalk.gait import walk
from pinwalk.plants.base import InitialState
from pinwalk.plants.robot import RobotPlant
from pinwalk.multibody.model import ACTUATED_JOINTS, CONTACT_POINTS, load_robot
from pinwalk.multibody.simulator import FALL_KINDS, NUMERICAL_FAILURE_KINDS, Push, SimParams, Simulator
from pinwalk.stabilizers import make_stabilizer

G = 9.8  # thesis gravity, load_robot/SimParams default


@pytest.fixture(scope="module")
def robot():
    """The rigid-body robot (``armature=False``): the staged scenarios below (torques, tick
    counts) were set on it; the default model's rotor inertia has its own tests."""
    return load_robot(armature=False)


@pytest.fixture(scope="module")
def armature_robot():
    """The robot with its actuators' rotor inertia (0.1 kg m² per joint, an option)."""
    return load_robot(armature=True)


@pytest.fixture(params=[
    "numpy",
    pytest.param("compiled", marks=pytest.mark.skipif(
        sim_mod._sim_kernel is None, reason="the C extension pinwalk.multibody._sim_kernel is not built")),
])
def kernel(request):
    """Both paths of the step numerics (tests/test_sim_kernel.py compares them step by step)."""
    return request.param


def posture_controller(robot, qa_ref=None, kp=1500.0, kd=60.0):
    """Joint PD about a posture + gravity compensation through the 4 contact points.

    Gravity compensation: the static torques tau_g of ``S^T tau + J_c^T f = g(q)`` (least-norm
    solution over (tau, f)), i.e. what holds the posture still when all four points are loaded.
    """
    ref = robot.joint_angles(robot.q_standing) if qa_ref is None else qa_ref

    def ctrl(t, q, v):
        r = ref(t) if callable(ref) else ref
        return (robot.contact_gravity_torques(q) + kp * (r - q[robot.actuated_q])
                - kd * v[robot.actuated_v])

    return ctrl


# ----------------------------------------------------------------------------- free flight
def _free_flight(robot, dt, T=0.5):
    q0 = robot.q_standing.copy()
    q0[robot.idx_q["base_z"]] += 3.0  # far above the ground: no contact candidate
    v0 = np.array([1.0, 2.0, 0.5, 1.0, -2.0, 1.5, -1.0, 2.0, -1.5])
    sim = Simulator(robot, dt=dt, q0=q0, v0=v0)
    c0, vc0 = robot.com(q0, v0)
    L0 = robot.centroidal_momentum(q0, v0)[4]
    err_c, err_c_discrete, err_L = 0.0, 0.0, 0.0
    for _ in range(int(round(T / dt))):
        res = sim.step(np.zeros(6))
        assert not res.active.any()
        t = sim.t
        c, _ = robot.com(sim.q, sim.v)
        parabola = c0 + vc0 * t - 0.5 * np.array([0.0, 0.0, G]) * t * t
        # symplectic Euler on a point mass lands exactly on parabola - g dt t / 2 (see below)
        discrete = parabola - 0.5 * np.array([0.0, 0.0, G]) * dt * t
        err_c = max(err_c, np.abs(c - parabola).max())
        err_c_discrete = max(err_c_discrete, np.abs(c - discrete).max())
        err_L = max(err_L, abs(robot.centroidal_momentum(sim.q, sim.v)[4] - L0))
    return err_c, err_c_discrete, err_L, L0


def test_free_flight_com_parabola_and_angular_momentum(robot):
    """Ballistic CoM and conserved angular momentum about the CoM, to the integrator's order.

    Semi-implicit Euler on z'' = -g gives z_N = z0 + v0 t - g t^2/2 - g dt t/2 exactly, so the
    CoM leaves the continuous parabola by g dt T / 2 = 2.45 mm at T = 0.5 s, dt = 1 ms: that
    bound (plus 5 %) is asserted, and the error must halve with dt (first order). The remaining
    deviation from the *discrete* parabola comes from the rotating links (O(dt) too): 0.1 mm.
    Angular momentum: per step the update is exact at (q_k, v_k) and the O(dt^2) local error
    comes from A_G(q_{k+1}) - A_G(q_k); globally O(dt): 1e-4 relative at dt = 1 ms, halving.
    """
    e1, e1d, l1, L0 = _free_flight(robot, 1e-3)
    e2, _, l2, _ = _free_flight(robot, 5e-4)
    assert e1 <= 1.05 * 0.5 * G * 1e-3 * 0.5
    assert e1d < 1e-4
    assert 1.9 < e1 / e2 < 2.1
    assert l1 < 1e-4 * abs(L0)
    assert 1.8 < l1 / l2 < 2.2


# ----------------------------------------------------------------------------- drop / impact
def test_dropped_robot_lands_inelastically(robot, kernel):
    """Passive robot dropped 5 cm: inelastic landing, no penetration, energy never increases.

    Energy slack 1e-4 J per step: semi-implicit Euler removes m g^2 dt^2 / 2 = 3.7 mJ per step in
    free fall; after landing the only sources of an increase are the O(dt) energy oscillation of
    symplectic Euler on rotating links and the Baumgarte push-out (1/2 m (beta phi/dt)^2 with
    phi ~ um), both << 1e-4 J here. Measured max step change: -3.5 mJ (always a decrease).
    """
    q0 = robot.q_standing.copy()
    q0[robot.idx_q["base_z"]] += 0.05
    sim = Simulator(robot, q0=q0, params=SimParams(kernel=kernel))
    fids = [robot.frame_id(n) for n in CONTACT_POINTS]
    m, d = robot.model, robot.model.createData()
    E = [sim.energy()]
    first = None
    min_gap = np.inf
    for k in range(300):
        q_start = sim.q.copy()
        res = sim.step(np.zeros(6))
        E.append(sim.energy())
        min_gap = min(min_gap, res.points[:, 1].min())
        if first is None and res.in_contact.any():
            first = k
        if first is not None and first < k <= first + 20:
            # post-impact normal velocity of every loaded point (constraint Jacobian at the step
            # start) is exactly u_n = -phi/dt: it closes the residual gap phi and stops (no
            # bounce). After touchdown phi < 20 um (second-order rotation effect of the linear
            # position update; measured <= 6.3 um), so |u_n| < 0.02 m/s vs ~1 m/s impact speed.
            pin.computeJointJacobians(m, d, q_start)
            pin.updateFramePlacements(m, d)
            for k2, (fid, loaded) in enumerate(zip(fids, res.in_contact, strict=True)):
                if loaded:
                    J = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
                    phi = res.points[k2, 1]
                    assert abs(J[2] @ sim.v + phi / sim.params.dt_s) < 1e-6
                    assert 0.0 <= phi < 2e-5
        assert not res.fallen, res.fall_reason
    assert first is not None and 90 <= first <= 110  # t_hit = sqrt(2 h / g) = 101 ms
    assert min_gap > -1e-3  # penetration < 1 mm (measured: none, gaps >= 0)
    assert np.max(np.diff(E)) <= 1e-4
    assert E[-1] < E[0]


def test_contact_impulses_satisfy_coulomb_ncp(robot, kernel):
    """Every step of a landing: lambda_n >= 0, |lambda_t| <= mu lambda_n, and complementarity
    with the post-step point velocity (loaded points: u_n = -phi/dt; sticking: u_t = 0)."""
    q0 = robot.q_standing.copy()
    q0[robot.idx_q["base_z"]] += 0.02
    q0[robot.idx_q["base_pitch"]] += 0.05  # land heel-first with a tilted body
    sim = Simulator(robot, q0=q0, mu=0.5, params=SimParams(kernel=kernel))
    ctrl = posture_controller(robot, kp=300.0, kd=3.0)
    m, d = robot.model, robot.model.createData()
    fids = [robot.frame_id(n) for n in CONTACT_POINTS]
    mu = sim.params.mu
    n_loaded = 0
    for _ in range(250):
        res = sim.step(ctrl(sim.t, sim.q, sim.v))
        pin.computeJointJacobians(m, d, sim.q - sim.params.dt_s * sim.v)  # step-start q
        pin.updateFramePlacements(m, d)
        lam = res.impulses
        assert np.all(lam[:, 1] >= 0.0)
        assert np.all(np.abs(lam[:, 0]) <= mu * lam[:, 1] + 1e-9)
        for k, fid in enumerate(fids):
            if lam[k, 1] <= 1e-9:
                continue
            n_loaded += 1
            J = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
            un, ut = J[2] @ sim.v, J[0] @ sim.v
            phi = res.points[k, 1]
            c = phi / sim.params.dt_s if phi >= 0 else sim.params.baumgarte * phi / sim.params.dt_s
            assert abs(un + c) < 1e-6  # solver tolerance 1e-10 N s x W ~ 1 / kg, plus eps
            if abs(lam[k, 0]) < mu * lam[k, 1] * (1 - 1e-6):
                assert abs(ut) < 1e-6
            else:
                # friction opposes the slip (|u_t| ~ 1e-11 m/s: regularisation-level creep)
                assert lam[k, 0] * ut <= 0.0 or abs(ut) < 1e-6
    assert n_loaded > 500


# ----------------------------------------------------------------------------- standing
def test_standing_forces_and_principal_equation(robot):
    """Standing under PD + gravity compensation: sum f_z = M g at rest, and at every step the CoP
    from the contact forces equals the Principal Equation (2-2) from Pinocchio's momentum rate.

    (2-2): z = x + (Hdot - y Ldot_x) / (M g + Ldot_y) in thesis axes (X fwd, Y up, CCW +). Code
    axes are x fwd, z up, pitch about +y = from z toward x, which is *clockwise* seen with x right
    and z up: so H_thesis = -h_G[4] and Hdot_thesis = -hdot_G[4]; y_thesis = z_com.
    hdot_G = A_G(q) (v+ - v)/dt + dA_G(q, v) v is exact for the discrete step (the base rows of
    M (v+ - v)/dt + h = S^T tau + J^T lambda/dt are the centroidal equations at (q, v)), so the
    only error is round-off: 1e-8 m.
    """
    qa0 = robot.joint_angles(robot.q_standing)
    sway = np.zeros(6)
    sway[[0, 3]] = 0.08  # both hips: torso sways back and forth, feet stay flat

    sim = Simulator(robot)
    ctrl = posture_controller(robot, lambda t: qa0 + sway * np.sin(2 * np.pi * 1.5 * t))
    M = robot.mass
    n = 0
    for _ in range(800):
        q, v = sim.q.copy(), sim.v.copy()
        res = sim.step(ctrl(sim.t, q, v))
        assert res.in_contact.any() and not res.fallen  # toes lift at times: heel-toe rolling
        A = robot.centroidal_map(q)
        hdot = A @ ((sim.v - v) / sim.params.dt_s) + robot.centroidal_bias(q, v)
        c, _ = robot.com(q)
        Hdot = -hdot[4]
        z_pe = c[0] + (Hdot - c[2] * hdot[0]) / (M * G + hdot[2])
        assert res.cop_x == pytest.approx(z_pe, abs=1e-8)
        np.testing.assert_allclose(res.total_force, hdot[[0, 2]] + [0.0, M * G], atol=1e-6)
        n += abs(res.cop_x - c[0]) > 1e-3  # the motion is not trivial
    assert n > 100
    # at rest: normal forces carry the weight
    sim = Simulator(robot)
    log = sim.run(posture_controller(robot), 1.0)
    assert log.stop_reason == "completed"
    # rest is reached to ~1e-12 m/s; the force balance is then exact to round-off
    assert log.forces[-1, :, 1].sum() == pytest.approx(M * G, rel=1e-9)
    assert np.abs(log.v[-1]).max() < 1e-6
    assert log.forces[-1, :, 1].min() > 0.0  # all four points loaded
    assert -1e-3 < sim.step(np.zeros(6)).points[:, 1].min()  # resting penetration < 1 mm


# ----------------------------------------------------------------------------- friction
@pytest.mark.parametrize(("fraction", "slips"), [(0.9, False), (1.15, True)])
def test_friction_limit(robot, fraction, slips):
    """A slowly ramped horizontal force F on the pelvis (with the torque -h F that cancels its
    moment about the ground, so the robot does not tip) slips the feet iff F > mu M g.

    Ramp 0.6 s + hold 0.4 s keeps the body quasi-static (a step force would overshoot the
    static demand). Sticking: heel drift < 1e-6 m (regularisation-level creep ~1e-8 m).
    Slipping: at 1.15 mu M g the net 0.15 mu M g accelerates the robot: > 5 mm in 0.5 s.
    """
    mu = 0.1
    sim = Simulator(robot, mu=mu)
    ctrl = posture_controller(robot)
    F = fraction * mu * robot.mass * G
    h = robot.frame_position(sim.q, "pelvis")[2]
    x0 = robot.frame_position(sim.q, "left_heel")[0]
    ratio = 0.0
    for _ in range(1000):
        s = min(1.0, sim.t / 0.6)
        fx = F * s * s * (3 - 2 * s)
        res = sim.step(ctrl(sim.t, sim.q, sim.v), f_ext={"pelvis": (fx, 0.0, -h * fx)})
        ratio = max(ratio, abs(res.total_force[0]) / res.total_force[1])
        assert not res.fallen
    dx = robot.frame_position(sim.q, "left_heel")[0] - x0
    if slips:
        assert dx > 5e-3
        assert ratio == pytest.approx(mu, rel=1e-9)  # sliding friction sits on the cone
    else:
        assert abs(dx) < 1e-6
        assert ratio < mu


# ----------------------------------------------------------------------------- pushes / falls
def test_push_and_fall_detection_keeps_log(robot):
    """A big push on the torso topples the posture-controlled robot; the fall ends the run with a
    reason, the log is kept, and further steps are refused (state frozen)."""
    sim = Simulator(robot, pushes=[Push("shoulder", 0.1, 0.2, (400.0, 0.0))])
    log = sim.run(posture_controller(robot, kp=800.0, kd=40.0), 3.0)
    assert log.fallen and log.stop_reason.startswith("fallen")
    assert sim.fall_kind in FALL_KINDS and not sim.numerical_failure
    assert log.fall_kind == sim.fall_kind and log.fall_reason.startswith("fall: ")
    assert 0 < len(log) < 3000
    assert log.t[-1] < 3.0
    q, t = sim.q.copy(), sim.t
    res = sim.step(np.zeros(6))
    assert res.fallen and res.fall_reason == sim.fall_reason
    np.testing.assert_array_equal(sim.q, q)
    assert sim.t == t


def test_run_keeps_log_when_controller_raises(robot):
    sim = Simulator(robot)

    def bad(t, q, v):
        if t > 0.0095:
            raise RuntimeError("boom")
        return np.zeros(6)

    with pytest.raises(RuntimeError, match="boom"):
        sim.run(bad, 1.0)
    assert len(sim.last_log) == 10
    assert "boom" in sim.last_log.stop_reason


def test_deterministic_bit_identical(robot, kernel):
    def run():
        q0 = robot.q_standing.copy()
        q0[robot.idx_q["base_z"]] += 0.01
        sim = Simulator(robot, q0=q0, pushes=[Push("pelvis", 0.05, 0.05, (60.0, 0.0))],
                        params=SimParams(kernel=kernel))
        return sim.run(posture_controller(robot), 0.3)

    a, b = run(), run()
    for key in ("q", "v", "tau", "forces", "in_contact"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan")])
def test_bad_dt(robot, dt):
    with pytest.raises(ParameterError, match="dt"):
        Simulator(robot, dt=dt)
    with pytest.raises(ParameterError, match="dt_s"):
        SimParams(dt_s=dt)


@pytest.mark.parametrize("mu", [0.0, -0.5])
def test_bad_mu(robot, mu):
    with pytest.raises(ParameterError, match=r"mu = .* outside the allowed range \(0"):
        Simulator(robot, mu=mu)


def test_bad_push_and_torque(robot):
    with pytest.raises(ParameterError, match="duration_s"):
        Push("torso", 0.0, 0.0, (1.0, 0.0))
    with pytest.raises(ModelError, match="no frame 'nose'"):
        Simulator(robot, pushes=[Push("nose", 0.0, 0.1)])
    sim = Simulator(robot)
    with pytest.raises(ParameterError, match=r"tau must have shape \(6,\)"):
        sim.step(np.zeros(9))


def test_repr_shows_params(robot):
    s = repr(Simulator(robot, dt=5e-4, mu=0.6))
    assert "dt_s=0.0005" in s and "mu=0.6" in s


# ----------------------------------------------------------------------------- joint limits
def _suspended(robot, kernel, **params):
    """The robot 1 m above the ground without gravity: no contact candidate, so the limit rows
    act alone; with zero initial velocity, only the applied torque does work."""
    q0 = robot.q_standing.copy()
    q0[robot.idx_q["base_z"]] += 1.0
    return Simulator(robot, q0=q0, params=SimParams(gravity_mps2=0.0, kernel=kernel, **params))


def _drive(sim, tau, n):
    """Step ``sim`` ``n`` times under the constant torques ``tau``; per step: the state before,
    the result, the impulse's kinetic-energy change at fixed q, ``1/2 (v+^T M v+ - v_free^T M
    v_free)`` (``v_free`` from ABA at the step start, ``M`` from CRBA), the free kinetic energy,
    and ``diag(M^-1)``."""
    m, d = sim.model, sim.model.createData()
    tf = np.zeros(sim.model.nv)
    tf[sim.robot.actuated_v] = tau
    out = []
    for _ in range(n):
        q, v = sim.q.copy(), sim.v.copy()
        v_free = v + sim.params.dt_s * pin.aba(m, d, q, v, tf)
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        res = sim.step(tau)
        k_free = 0.5 * v_free @ M @ v_free
        out.append((q, v, res, 0.5 * sim.v @ M @ sim.v - k_free, k_free,
                    np.diag(np.linalg.inv(M))))
    return out


def _slack(sim, rows, lam_max):
    """What an active limit row leaves of its bound, from the solver's construction: the mode
    solve makes ``(W + eps) lambda + b = 0`` exact, so the true row velocity misses its bound by
    ``eps lambda`` (``eps = regularization W_ll``), and an inactive row is accepted down to the
    velocity slack ``10 tol W_ll + 1e-12``; ``W_ll = (M^-1)_cc``. Returns the velocity slack
    [rad/s] with the largest ``W_ll`` of the run; a position overshoot is then at most ``dt``
    times this per step, of which Baumgarte removes ``beta`` per step: ``dt slack / beta``."""
    p = sim.params
    w = max(float(r[5][c]) for r in rows for c in sim.robot.actuated_v)
    return p.regularization * w * lam_max + 10.0 * p.tolerance * w + 1e-12


def test_knee_stop_is_inelastic_and_never_adds_energy(robot, kernel):
    """A constant -5 N m drives the suspended robot's left knee into its lower stop (q = 0); it
    arrives at ~8 rad/s, below its speed limit (10 rad/s; a larger torque reaches that first).

    - the knee never passes the stop by more than the solver's slack allows (``_slack``:
      3e-9 rad here; measured 7e-12 rad), and after the impact it rests on it;
    - every limit impulse is >= 0;
    - the impact is inelastic (no restitution): in the impact step the knee's velocity is
      exactly -phi/dt (it closes the remaining gap and stops on the stop), the next steps ~0;
    - in every step the impulses change the kinetic energy at fixed q by ``-lambda c -
      lambda^T W lambda / 2 <= 0`` (module docstring): they never add energy, to round-off
      (1e-12 of the kinetic energy: a few hundred float operations). The torque does work only
      while the knee moves (tau dq); at the stop dq = 0 and it does none.
    """
    knee = ACTUATED_JOINTS.index("left_knee")
    c = robot.actuated_v[knee]
    tau = np.zeros(6)
    tau[knee] = -5.0
    sim = _suspended(robot, kernel)
    rows = _drive(sim, tau, 300)
    lam = np.array([r[2].limit_impulses for r in rows])
    assert np.all(lam >= 0.0)
    knee_lam = lam[:, knee, 0]
    hit = int(np.argmax(knee_lam > 0.0))
    assert knee_lam[hit] > 0.0 and 10 < hit < 250  # the knee reaches its stop (measured 182)
    dt, beta, q_min = sim.params.dt_s, sim.params.baumgarte, robot.q_min[knee]
    slack = _slack(sim, rows, lam.max())
    q_after = np.array([r[0][c] for r in rows[1:]] + [sim.q[c]])
    assert q_after.min() >= q_min - dt * slack / beta
    q_hit, v_hit = rows[hit][0][c], rows[hit][1][c]
    assert -robot.v_max[knee] < v_hit < -1.0  # it arrives fast (measured -8 rad/s)
    v_after_hit = rows[hit + 1][1][c]
    assert v_after_hit == pytest.approx(-(q_hit - q_min) / dt, abs=slack)
    assert np.all(np.abs([r[1][c] for r in rows[hit + 2:]]) <= slack + 1e-12)
    assert np.all(knee_lam[hit + 1:] > 0.0)  # resting on the stop, the torque pushing
    for _, _, res, dk, k_free, _ in rows:
        assert dk <= 1e-12 * (1.0 + k_free)
        assert not res.fallen
    assert rows[hit][3] < -1e-3  # the impact step dissipates (measured -4.5 mJ)


def test_speed_limit_holds_under_a_constant_torque(robot, kernel):
    """The hard speed rows (``velocity_limits=True``, the default): a constant -200 N m on
    the suspended robot's left hip: the hip accelerates to its speed limit (8 rad/s) in ~30 ms,
    is held there until it reaches its stop (-1.9 rad), and stops there. |v| of every joint stays
    within v_max + the solver's slack (``_slack``: 3e-6 rad/s here; measured 6e-10), the limit
    impulses are >= 0 and never add energy (as for the stop)."""
    hip = ACTUATED_JOINTS.index("left_hip")
    c = robot.actuated_v[hip]
    tau = np.zeros(6)
    tau[hip] = -200.0
    sim = _suspended(robot, kernel, velocity_limits=True, actuator_speed_limit=False)
    rows = _drive(sim, tau, 400)
    lam = np.array([r[2].limit_impulses for r in rows])
    assert np.all(lam >= 0.0)
    slack = _slack(sim, rows, lam.max())
    v = np.array([r[1][robot.actuated_v] for r in rows[1:]] + [sim.v[robot.actuated_v]])
    assert np.all(np.abs(v) <= robot.v_max + slack)
    at_limit = np.abs(v[:, hip]) >= robot.v_max[hip] - slack
    assert at_limit.sum() > 100  # held at 8 rad/s for > 0.1 s, not just touched
    q = np.array([r[0][c] for r in rows[1:]] + [sim.q[c]])
    dt, beta = sim.params.dt_s, sim.params.baumgarte
    assert q.min() >= robot.q_min[hip] - dt * slack / beta
    assert q[-1] == pytest.approx(robot.q_min[hip], abs=1e-9)  # ends on its stop
    for _, _, _, dk, k_free, _ in rows:
        assert dk <= 1e-12 * (1.0 + k_free)


def _governed(robot, kernel, T_Nm, n, cap=True):
    """The suspended robot (no gravity), no actuator torque, an external moment ``T_Nm`` about
    +y on its left foot for ``n`` steps, the speed rows on (``governor_effort_cap`` = ``cap``).
    No position limits (the speed rows alone). Per step (as :func:`_drive`): the state before,
    the result, the impulses' kinetic-energy change at fixed q, ``1/2 (v+^T M v+ - v_free^T M
    v_free)``, the free kinetic energy and ``diag(M^-1)``."""
    sim = _suspended(robot, kernel, velocity_limits=True, governor_effort_cap=cap,
                     actuator_speed_limit=False, position_limits=False)
    m, d = sim.model, sim.model.createData()
    fid = robot.frame_id("left_foot")
    out = []
    for _ in range(n):
        q, v = sim.q.copy(), sim.v.copy()
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        gen = T_Nm * pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)[4]
        v_free = v + sim.params.dt_s * pin.aba(m, d, q, v, gen)
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        res = sim.step(np.zeros(6), {"left_foot": (0.0, 0.0, T_Nm)})
        k_free = 0.5 * v_free @ M @ v_free
        out.append((q, v, res, 0.5 * sim.v @ M @ sim.v - k_free, k_free,
                    np.diag(np.linalg.inv(M))))
    return sim, out


def test_governor_brakes_with_its_effort_and_is_overpowered_beyond_it(armature_robot, kernel):
    """The speed governor capped by the effort (``governor_effort_cap``): a 300 N m moment on
    the suspended robot's left foot spins its ankle (effort 200 N m, rated 8 rad/s). The
    robot has its actuators' armature (the governor is the drive's, its rotor included;
    without it the 4.9e-3 kg m² foot is at 21 rad/s after the first 1 ms tick, measured,
    and the braking is not resolved in time). The
    governor brakes it with at most what the drive has, ``lambda <= dt (tau_max - s tau)`` =
    0.2 N m s per step here (no commanded torque): once the ankle passes its rated speed the
    row saturates (impulse = the cap, to the impulse slack ``tolerance``) and the ankle keeps
    accelerating, slower than without the brake (by the brake's impulses times (M^-1)_cc, at
    least half of it: M varies along the motion). The impulses never add energy (an impulse
    opposing the motion; 1e-12 of the kinetic energy: round-off). With the hard rows
    (uncapped) the same moment is held at 8 rad/s (the solver's slack, ``_slack``), braking
    beyond the actuator's effort."""
    robot = armature_robot
    ank = ACTUATED_JOINTS.index("left_ankle")
    c = robot.actuated_v[ank]
    sim, rows = _governed(robot, kernel, 300.0, 40)
    dt, tol = sim.params.dt_s, sim.params.tolerance
    cap = dt * robot.tau_max[ank]
    lam = np.array([r[2].limit_impulses for r in rows])
    assert np.all(lam >= 0.0)
    assert np.all(lam[:, ank] <= cap + tol)
    v = np.array([r[1][c] for r in rows[1:]] + [sim.v[c]])
    over = np.abs(v) > robot.v_max[ank] * 1.01
    assert over.sum() > 20  # overpowered: beyond its rated speed for most of the 40 ms
    sat = lam[:, ank].max(axis=1) >= cap - tol
    assert sat.sum() > 20 and np.all(sat[1:][over[:-1]])  # braking at its full effort then
    assert {r[2].solver for r in rows} <= {"none", "mode", "gs"}  # saturated rows: polished
    for _, _, _, dk, k_free, _ in rows:
        assert dk <= 1e-12 * (1.0 + k_free)
    free = _suspended(robot, kernel, velocity_limits=False, actuator_speed_limit=False,
                      position_limits=False)
    for _ in range(40):
        free.step(np.zeros(6), {"left_foot": (0.0, 0.0, 300.0)})
    braked = sum(float(lam[k, ank].sum()) * rows[k][5][c] for k in range(40))
    assert abs(free.v[c]) - abs(sim.v[c]) > 0.5 * braked > 0.0
    hard, hrows = _governed(robot, kernel, 300.0, 40, cap=False)
    hl = np.array([r[2].limit_impulses for r in hrows])
    hv = np.array([r[1][c] for r in hrows[1:]] + [hard.v[c]])
    assert np.all(np.abs(hv) <= robot.v_max[ank] + _slack(hard, hrows, hl.max()))
    assert hl[:, ank].max() > cap  # the hard row brakes beyond the actuator's effort


def test_governor_needs_the_speed_rows():
    with pytest.raises(ParameterError, match="governor_effort_cap = True needs velocity_limits"):
        SimParams(velocity_limits=False, governor_effort_cap=True)


def test_actuator_gives_no_torque_beyond_its_rated_speed(robot, kernel):
    """The default actuator model of the velocity limits: a constant -200 N m on the suspended
    robot's left hip. Once the hip reaches its rated 8 rad/s the actuator's drive is cut, so
    the hip never exceeds it by more than the one tick of acceleration that reached it
    (|a| dt with a = 200 N m * diag(M^-1)); the cut torque is reported, and the hip coasts
    (zero gravity, no other torque) at a constant speed until its stop."""
    hip = ACTUATED_JOINTS.index("left_hip")
    c = robot.actuated_v[hip]
    tau = np.zeros(6)
    tau[hip] = -200.0
    sim = _suspended(robot, kernel, velocity_limits=False)  # the actuator model alone
    assert not sim.params.velocity_limits and sim.params.actuator_speed_limit
    rows = _drive(sim, tau, 120)
    dt = sim.params.dt_s
    one_tick = max(200.0 * r[5][c] for r in rows) * dt
    v = np.array([r[1][c] for r in rows[1:]] + [sim.v[c]])
    assert np.all(np.abs(v) <= robot.v_max[hip] + one_tick)
    cut = [r[2].tau[hip] == 0.0 for r in rows]
    assert any(cut) and not cut[0]
    for _, _, _, dk, k_free, _ in rows:
        assert dk <= 1e-12 * (1.0 + k_free)


def test_joint_beyond_its_stop_is_pushed_back_by_baumgarte(robot, kernel):
    """A knee 1e-7 rad beyond its lower stop (passive, suspended; the solver's own slack leaves
    ~1e-11): the row's bias ``beta phi / dt`` (phi < 0) gives it exactly the velocity ``-beta
    phi / dt`` in the first step (the excess shrinks by ``1 - beta``), and it never moves faster
    than that (a unilateral row only pushes): it is back within its range after a few steps.
    A state beyond a stop by more than 1e-6 rad is refused at reset (the push-out of a large
    excess would launch the joint at up to its speed limit: energy from nothing)."""
    knee = ACTUATED_JOINTS.index("left_knee")
    c = robot.actuated_v[knee]
    sim = _suspended(robot, kernel)
    q0 = sim.q.copy()
    q0[c] = robot.q_min[knee] - 0.05
    with pytest.raises(ParameterError, match=r"left_knee = -0.05 rad is beyond its position "
                                             r"limits \[0, 2.4\] rad"):
        sim.reset(q0)
    q0[c] = robot.q_min[knee] - 1e-7
    sim.reset(q0)
    dt, beta = sim.params.dt_s, sim.params.baumgarte
    rows = _drive(sim, np.zeros(6), 10)
    slack = _slack(sim, rows, max(r[2].limit_impulses.max() for r in rows))
    phi = [r[0][c] - robot.q_min[knee] for r in rows] + [sim.q[c] - robot.q_min[knee]]
    v_push = beta * 1e-7 / dt
    assert rows[1][1][c] == pytest.approx(v_push, abs=slack)
    assert phi[1] == pytest.approx((1.0 - beta) * phi[0], abs=dt * slack)
    assert all(a < b for a, b in zip(phi[:-1], phi[1:], strict=True))
    assert phi[-1] >= 0.0
    assert all(abs(r[1][c]) <= v_push + slack for r in rows)


def test_limits_can_be_switched_off(robot):
    """Without the limit rows the same torque drives the knee through its stop (the old
    behaviour, for comparisons), and without the speed rows the hip exceeds 8 rad/s."""
    off = {"position_limits": False, "velocity_limits": False, "actuator_speed_limit": False}
    for joint, torque, n in (("left_knee", -5.0, 300), ("left_hip", -200.0, 100)):
        j = ACTUATED_JOINTS.index(joint)
        tau = np.zeros(6)
        tau[j] = torque
        rows = _drive(_suspended(robot, "numpy", **off), tau, n)
        assert not any(r[2].limit_impulses.any() for r in rows)
        if joint == "left_knee":
            assert min(r[0][robot.actuated_q[j]] for r in rows) < robot.q_min[j] - 0.1
        else:
            assert max(abs(r[1][robot.actuated_v[j]]) for r in rows) > 1.5 * robot.v_max[j]


def test_bad_limit_inputs(robot):
    with pytest.raises(ParameterError, match="position_limits = 'yes' is not a bool"):
        SimParams(position_limits="yes")
    with pytest.raises(ParameterError, match="max_mode_solves = 0 .*outside the allowed range"):
        SimParams(max_mode_solves=0)
    import copy

    r2 = copy.copy(robot)
    r2.v_max = robot.v_max.copy()
    r2.v_max[1] = 0.0
    with pytest.raises(ModelError, match=r"joint 'left_knee' has velocity limit 0 rad/s; "
                                         r"allowed: > 0"):
        Simulator(r2, params=SimParams(velocity_limits=True))
    assert Simulator(r2, params=SimParams(velocity_limits=False)).params.velocity_limits is False


# ----------------------------------------------------------------------------- named falls
def test_fall_names_the_knee_that_touched_the_ground(robot, kernel):
    """Staged: the passive robot in a kneeling posture (right knee folded, right thigh down,
    left leg folded forward, the feet off the ground), dropped from 3 cm above its right knee:
    the knee point reaches the ground first, and the fall says so by name."""
    q = robot.q_standing.copy()
    iq = robot.idx_q
    for name, a in (("right_hip", -0.3), ("right_knee", 2.0), ("right_ankle", 0.5),
                    ("left_hip", -1.8), ("left_knee", 1.8), ("left_ankle", 0.0)):
        q[iq[name]] = a
    q[iq["base_z"]] += 0.05 - robot.frame_position(q, "right_knee")[2]
    assert min(robot.frame_position(q, n)[2] for n in CONTACT_POINTS) > 0.05
    sim = Simulator(robot, q0=q, params=SimParams(kernel=kernel))
    log = sim.run(lambda t, q, v: np.zeros(6), 0.5)
    assert sim.fallen and sim.fall_kind == "body_contact" and not sim.numerical_failure
    assert sim.fall_reason.startswith("fall: right_knee touched the ground")
    # free fall of the 3 cm to the 2 cm clearance: sqrt(2 * 0.03 / g) = 78 ms
    assert 0.07 < log.t[-1] < 0.09


def test_blow_up_is_a_numerical_failure_not_a_fall(robot, kernel):
    """An absurd initial speed (1 km/s) or a NaN torque stops the simulation as a numerical
    failure naming the coordinate, not as a fall."""
    v0 = np.zeros(robot.nv)
    v0[robot.idx_v["base_x"]] = 1e3
    sim = Simulator(robot, v0=v0, params=SimParams(kernel=kernel))
    res = sim.step(np.zeros(6))
    assert res.fallen and res.numerical_failure and res.fall_kind == "numerical_failure"
    assert sim.fall_kind in NUMERICAL_FAILURE_KINDS and sim.fall_kind not in FALL_KINDS
    assert res.fall_reason.startswith("numerical_failure: |v[base_x]| = 1e+03 > 100")
    assert sim.step(np.zeros(6)).fall_kind == "numerical_failure"  # refused, still named
    sim = Simulator(robot, params=SimParams(kernel=kernel))
    tau = np.zeros(6)
    tau[2] = np.nan
    res = sim.step(tau)
    assert res.fall_kind == "numerical_failure"
    assert res.fall_reason.startswith("numerical_failure: non-finite velocity v[")


def test_walk_counts_a_numerical_failure_separately():
    """The walking loop reports a simulator's numerical failure as such (``numerical_failure``,
    not ``fell``). Staged with a speed bound no walk respects (5 cm/s): the start of the first
    step exceeds it, on real simulator output."""
    assert set(gait.NUMERICAL_FAILURE_PREFIXES) == set(NUMERICAL_FAILURE_KINDS)
    plant = RobotPlant(sim=SimParams(fall_max_speed=0.05))
    r = walk(plant, make_stabilizer("s2"), InitialState(x0=0.0, xd0=0.0, z_swing=0.15,
                                                        z_stance=-0.15), 3,
             record_signals=False)
    assert r.numerical_failure and not r.fell and r.ended_early and not r.recovered
    assert r.fall_reason.startswith("numerical_failure: |v[")
    s = r.summary()
    assert s["numerical_failure"] and not s["fell"] and s["fall_step"] == 1
