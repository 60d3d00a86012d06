"""The public API (``pinwalk.__all__``, :mod:`pinwalk.api`): light to import, every name resolves,
absolute pushes, the one-call walk and the caller-stepped Walker run the same loop, and the named
signals mean what their docstrings say (checked against the physics, not against a printout)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import pinwalk
from pinwalk.errors import ParameterError, SignalError

HEAVY = ("pinocchio", "matplotlib", "proxsuite", "meshcat")


def test_import_pinwalk_loads_no_heavy_dependency():
    code = ("import sys, pinwalk; pinwalk.__all__; pinwalk.Cycle; pinwalk.ParameterError; "
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "", f"import pinwalk (and its light names) loaded {out}"


def test_every_public_name_resolves_and_is_listed():
    names = pinwalk.__all__
    assert len(names) == len(set(names)) and names == sorted(names)
    for name in names:
        assert getattr(pinwalk, name) is not None, name
        assert name in dir(pinwalk)
    assert pinwalk.output.plots.__name__ == "pinwalk.output.plots"
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        pinwalk.nope  # noqa: B018


# ---------------------------------------------------------------------------------- Push
def test_push_is_absolute_in_code_axes():
    p = pinwalk.Push(impulse_Ns=(20.0, -5.0, 3.0), step=2, start_s=0.1, duration_s=0.04)
    s = p.spec()
    # force = impulse / duration; the pitch moment about +y is the thesis's clockwise sense
    assert (s.force_x_N, s.force_z_N, s.torque_Nm) == pytest.approx((500.0, -125.0, -75.0),
                                                                     rel=1e-15)
    # a pulse in time on the push clock (time since step 2 started): [0.1, 0.14) s
    assert s.step == 2 and s.t_start_s == 0.1 and s.t_end_s == pytest.approx(0.14, rel=1e-15)
    assert s.overlap_s(0.1, 1e-3) == 1e-3 and s.overlap_s(0.139, 1e-3) == 1e-3
    assert s.overlap_s(0.14, 1e-3) == 0.0 and s.overlap_s(0.099, 1e-3) == 0.0
    assert s.impulse_Ns == pytest.approx((20.0, -5.0, -3.0), rel=1e-15)
    assert pinwalk.Push(impulse_Ns=(0.0, 0.0, 0.0)).spec() is None


def test_table_3_2_push_is_the_thesis_benchmark_scaled_by_mass():
    p = pinwalk.Push.table_3_2(1.2, mass_kg=75.0)
    # Table 3-2: 10 N s forward, -10 N s up, -10 N m s counter-clockwise; x 1.2 x 75/50
    assert p.impulse_Ns == pytest.approx((18.0, -18.0, 18.0), rel=1e-15)
    assert p.spec().impulse_pitch_Nms == pytest.approx(-18.0, rel=1e-15)


@pytest.mark.parametrize("kw, names", [
    ({"impulse_Ns": (1.0, 2.0)}, "three numbers"),
    ({"impulse_Ns": (math.nan, 0.0, 0.0)}, "impulse_Ns[0]"),
    ({"impulse_Ns": (1.0, 0.0, 0.0), "step": 0}, "push step"),
    ({"impulse_Ns": (1.0, 0.0, 0.0), "step": 2.5}, "push step"),
    ({"impulse_Ns": (1.0, 0.0, 0.0), "start_s": -0.1}, "push start_s"),
    ({"impulse_Ns": (1.0, 0.0, 0.0), "duration_s": 0.0}, "push duration_s"),
])
def test_bad_push_is_one_line_naming_the_value(kw, names):
    with pytest.raises(ParameterError, match=names.replace("[", r"\[").replace("]", r"\]")) as e:
        pinwalk.Push(**kw)
    assert "\n" not in str(e.value)


def test_push_body_must_be_a_frame_of_the_robot_or_none_for_a_point_mass():
    swm = pinwalk.SwmPlant()
    with pytest.raises(ParameterError, match="pushed at its CoM"):
        pinwalk.Walker(swm, pinwalk.StepLength(), 3,
                       push=pinwalk.Push(impulse_Ns=(1.0, 0.0, 0.0), step=1, body="torso"))
    plant = pinwalk.RobotPlant()
    with pytest.raises(ParameterError, match="not a frame of robot 'seven_link'; available: "):
        pinwalk.Walker(plant, pinwalk.StepLength(), 3,
                       push=pinwalk.Push(impulse_Ns=(1.0, 0.0, 0.0), step=1, body="nose"))


def test_stabilizer_of_another_height_is_refused_unless_asked_for():
    plant = pinwalk.SwmPlant(pinwalk.WalkerParams(h=0.9))
    with pytest.raises(ParameterError, match=r"h = 1 m\) differs from the plant's"):
        pinwalk.walk(plant, pinwalk.StepLengthTime(), 3)
    log = pinwalk.walk(plant, pinwalk.StepLengthTime(), 3, mismatch_ok=True)
    assert len(log.steps) >= 3


# ---------------------------------------------------------------------------------- walking
def test_walker_stepped_by_the_caller_is_the_one_call_walk():
    """Same loop: every tick of a caller-stepped walk equals the one-call walk's, bit for bit
    (the same floating-point operations in the same order)."""
    push = pinwalk.Push(impulse_Ns=(8.0, 0.0, 0.0), step=3, start_s=0.1)
    ref = pinwalk.walk(pinwalk.TorsoWalker(), pinwalk.StepLengthTime(), 8, push=push)
    walker = pinwalk.Walker(pinwalk.TorsoWalker(), pinwalk.StepLengthTime(), 8, push=push)
    x = [walker.state.com[0]]
    with pytest.raises(SignalError, match="has not ended"):
        walker.log  # noqa: B018
    for tick in walker:
        x.append(tick.com[0])
    assert walker.done and walker.tick() is None
    log = walker.log
    assert np.array_equal(np.asarray(x), ref.com[:, 0])
    for key in ref.result.signals:
        assert np.array_equal(log.result.signals[key], ref.result.signals[key],
                              equal_nan=True), key
    assert log.summary()["steps"] == ref.summary()["steps"] == 8
    assert log.pushed.sum() == ref.pushed.sum() > 0


def test_walker_stop_ends_the_walk_without_a_fall():
    walker = pinwalk.Walker(pinwalk.SwmPlant(), pinwalk.StepLength(), 10)
    n = 0
    while walker.tick() is not None:
        n += 1
        if walker.state.step == 3:
            log = walker.stop()
            break
    assert walker.done and log is walker.log and log.stopped
    assert not log.fell and len(log) == n + 1  # the reset row, then one row per tick
    assert max(log.step) == 3 and log.summary()["stopped_by_caller"] is True


def test_not_a_plant_or_stabilizer_is_a_parameter_error():
    with pytest.raises(ParameterError, match="is not a pinwalk plant"):
        pinwalk.walk("robot", pinwalk.StepLength(), 3)
    with pytest.raises(ParameterError, match="is not a pinwalk stabilizer"):
        pinwalk.walk(pinwalk.SwmPlant(), "s4", 3)
    with pytest.raises(ParameterError, match="must be a pinwalk.Push"):
        pinwalk.walk(pinwalk.SwmPlant(), pinwalk.StepLength(), 3, push=1.0)


def test_point_mass_has_no_robot_signals():
    log = pinwalk.walk(pinwalk.SwmPlant(), pinwalk.StepLength(), 3)
    assert log.com.shape == (len(log), 2)
    with pytest.raises(SignalError, match="'tau' is not available: plant 'swm'"):
        log.torques  # noqa: B018
    quiet = pinwalk.walk(pinwalk.SwmPlant(), pinwalk.StepLength(), 3, record=False)
    with pytest.raises(SignalError, match="record=False"):
        quiet.com  # noqa: B018


@pytest.fixture(scope="module")
def robot_walk():
    """Four S4 steps of the seven-link robot from standing, then 0.6 s standing still."""
    robot = pinwalk.load_robot("seven_link")
    plant = pinwalk.RobotPlant(robot)
    return plant, pinwalk.walk(plant, pinwalk.StepLengthTime(), 4, stop_s=0.6)


def test_robot_signal_shapes(robot_walk):
    plant, log = robot_walk
    n = len(log)
    assert not log.fell and n > 1000
    shapes = {"t_s": (n,), "com": (n, 2), "com_velocity": (n, 2), "cop_x": (n,),
              "angular_momentum": (n,), "torques": (n, 6), "configuration": (n, 9),
              "velocity": (n, 9), "momentum_rate_ref": (n, 3), "momentum_rate": (n, 3),
              "qp_status": (n,), "qp_fallback": (n,), "stance_left": (n,),
              "limit_torques": (n, 6)}
    for name, shape in shapes.items():
        assert getattr(log, name).shape == shape, name
    f = log.contact_forces
    assert np.asarray(f).shape == (n, 4, 2) and f["left_heel"].shape == (n, 2)
    assert np.array_equal(f["right_toe", "z"], np.asarray(f)[:, 3, 1])
    assert set(log.qp_status) <= set(log.qp_status_names)
    with pytest.raises(SignalError, match="contact point 'nose'"):
        f["nose"]
    with pytest.raises(SignalError, match="force axis 'y'"):
        f["left_toe", "y"]


def test_com_velocity_is_the_rate_of_the_com_position(robot_walk):
    """q_{k+1} = q_k + v_{k+1} dt (the simulator's velocity-level step), and com_velocity_{k+1}
    = J_com(q_{k+1}) v_{k+1}: the finite difference of ``com`` differs from ``com_velocity`` only
    by the CoM's curvature along the step, |Δ| ≤ ½ dt ℓ (Σ|ω_j|)² with ω the pitch and joint
    rates and ℓ = 2 m ≥ the robot's size (second derivatives of a point of a chain of revolute
    joints are bounded by its distance to the joints)."""
    plant, log = robot_walk
    dt = plant.dt
    fd = np.diff(log.com, axis=0) / dt
    err = np.abs(fd - log.com_velocity[1:]).max(axis=1)
    omega = np.abs(log.velocity[1:, 2:]).sum(axis=1)
    assert np.all(err <= 0.5 * dt * 2.0 * omega ** 2 + 1e-9)


def test_contact_forces_carry_the_weight_when_standing(robot_walk):
    """Linear-momentum balance over the last 0.4 s of standing: Σ F_z dt − M g T = M Δż and
    Σ F_x dt = M Δẋ (contact forces are the step impulses / dt). The velocity-level step
    balances momentum exactly except for the change of the CoM Jacobian within a step, which is
    negligible at standing joint speeds: the residual must be below 0.1 % of the weight's
    impulse M g T."""
    plant, log = robot_walk
    dt, M, g = plant.dt, plant.M, plant.walker.g
    t = log.t_s
    idx = np.nonzero(t > t[-1] - 0.4 + 1e-9)[0]
    T = dt * idx.size
    F = log.contact_forces.total
    v = log.com_velocity
    k0 = idx[0] - 1  # the state before the first of these ticks
    assert abs(F[idx, 1].sum() * dt - M * g * T - M * (v[idx[-1], 1] - v[k0, 1])) < 1e-3 * M * g * T
    assert abs(F[idx, 0].sum() * dt - M * (v[idx[-1], 0] - v[k0, 0])) < 1e-3 * M * g * T
    assert np.all(np.asarray(log.contact_forces)[idx, :, 1] >= 0.0)  # unilateral contact


def test_table_3_2_push_through_the_api_is_the_cli_walk():
    """``pinwalk.walk`` with ``Push.table_3_2(1, mass)`` walks what ``pinwalk walk --plant robot
    --stabilizer s4 --push 1`` walks: the same push forces (1 × 10 N s × 75/50 is the same
    float either way), start, stabilizer and plant parameters, hence the same walk. (Two
    identical walks in one process agree to the last bit except, rarely, ~1e-11 N m in the QP's
    torques — SIMD paths of the solver; hence 1e-6 m on the CoM, far above that and far below
    any change of the gait.)"""
    spec = pinwalk.WalkSpec(plant="robot", stabilizer="s4", steps=8, push_ratio=1.0,
                            push_step=7)
    cli = pinwalk.run_spec(spec, progress=False)
    plant = pinwalk.RobotPlant(pinwalk.load_robot("seven_link"))
    api = pinwalk.walk(plant, pinwalk.StepLengthTime(), 8,
                       push=pinwalk.Push.table_3_2(1.0, mass_kg=plant.M, step=7))
    a, c = api.run, cli.run
    assert (a.push.force_x_N, a.push.force_z_N, a.push.torque_Nm) == (
        c.push.force_x_N, c.push.force_z_N, c.push.torque_Nm)
    assert a.init == c.init and repr(a.stabilizer) == repr(c.stabilizer)
    assert a.plant.params == c.plant.params and a.plant.walker == c.plant.walker
    assert len(api) == len(cli) and api.recovered == cli.recovered
    assert np.array_equal(api.pushed, cli.pushed)
    assert np.abs(api.com - cli.com).max() < 1e-6


def test_write_refuses_a_full_directory_and_writes_the_run(tmp_path):
    log = pinwalk.walk(pinwalk.SwmPlant(), pinwalk.StepLength(), 4)
    files = log.write(tmp_path / "run", replay=False)
    assert {"summary", "steps", "log", "phase_plane"} <= set(files)
    saved = np.load(files["log"])
    assert np.array_equal(saved["x"], log.com[:, 0])
    with pytest.raises(ParameterError, match="exists and is not an empty directory"):
        log.write(tmp_path / "run")
    assert log.write(tmp_path / "run", force=True, replay=False)["summary"]
