"""Physical properties of the contact simulator (pinwalk.multibody.simulator)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pinwalk.errors import ModelError, ParameterError
from pinwalk.multibody import simulator as sim_mod
from pinwalk.multibody.model import CONTACT_POINTS, load_robot
from pinwalk.multibody.simulator import Push, SimParams, Simulator

G = 9.8  # thesis gravity, load_robot/SimParams default


@pytest.fixture(scope="module")
def robot():
    return load_robot()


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
