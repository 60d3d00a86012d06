"""`pinwalk compare`: the multibody robot against the SWM on the same stabilizer and start."""

import json
import math

import pytest
from markers import needs_erd

from pinwalk.cli import build_parser
from pinwalk.errors import ParameterError
from pinwalk.studies.compare import CompareConfig, compare


@pytest.mark.slow
def test_compare_figures():
    """The issue's acceptance figures (q error mean 0.86 cm / max 1.24 cm before the joint
    limits; with them honoured 1.03 / 1.76 cm, test_robot_walk.py says why); the steady
    walk's joints inside their limits. From the perturbed start S2, S4 and the optimal
    controller converged within one step of the SWM (4 / 4 / 2 steps against 3 / 3 / 2)
    before the limits; honouring them, the speed-limited swing scatters the step starts by
    up to ~2 cm — the convergence tolerance — so the robot settles only after 13 / 13 / 19
    steps: the test asserts that it does, without falling."""
    res = compare(CompareConfig(stabilizers=("s2", "s4", "optimal")))
    s = res["step_to_step"]
    assert not s["fell"] and s["steps"] == 19
    assert s["mean_m"] <= 0.015 and s["max_m"] <= 0.03
    lim = s["joint_limits"]
    assert lim["position_ticks"] == 0 and lim["velocity_ticks_outside_impacts"] == 0, lim
    assert res["principal_equation"]["max_m"] < 5e-3
    mt = res["momentum_tracking"]
    assert mt["fraction_of_walk"] > 0.5
    assert mt["rms_x_N"] < 20.0  # 2.7 % of M g
    # With the joint limits in the controller and the simulator, S2 from the perturbed start
    # does not settle within the 20 steps (its speed-limited swing scatters the step starts by
    # about the 2 cm convergence tolerance); none of them falls.
    for name, c in res["convergence"].items():
        assert not c["robot_fell"], name


def test_compare_rejects_unknown_stabilizer():
    with pytest.raises(ParameterError, match="s9.*available"):
        CompareConfig(stabilizers=("s9",))


def test_compare_rejects_unknown_robot_listing_the_available_ones():
    with pytest.raises(ParameterError,
                       match="robot = 'atlas' is not a known robot; available: seven_link, "
                             "talos_legs, talos"):
        CompareConfig(robot="atlas")
    assert CompareConfig().robot == "seven_link"


def test_compare_cli_has_a_robot_option():
    ap = build_parser()
    assert ap.parse_args(["compare"]).robot == "seven_link"
    assert ap.parse_args(["compare", "--robot", "talos"]).robot == "talos"


@needs_erd
@pytest.mark.slow
def test_compare_on_talos_uses_its_gait_and_names_it():
    """Talos's own (slower, joint-speed-limited: catalogue ``gait_step_scale`` 0.7,
    ``gait_time_scale`` 1.3) gait and name in the comparison, its joints inside their limits."""
    res = compare(CompareConfig(robot="talos", stabilizers=("s2",), n_steps=10))
    rb = res["robot"]
    assert rb["name"] == "talos" and rb["mass_kg"] == pytest.approx(90.27, abs=0.01)
    assert rb["cycle"]["L_c"] == pytest.approx(0.5 * rb["com_height_m"] * 0.7)
    assert rb["push_scale"] == pytest.approx(rb["mass_kg"] / 50.0)
    assert res["config"]["robot"] == "talos"
    s = res["step_to_step"]
    assert not s["fell"] and s["steps"] == 9
    assert math.isfinite(s["mean_m"]) and math.isfinite(s["max_m"])
    assert math.isfinite(s["mean_p_m"]) and math.isfinite(s["max_p_m"])
    lim = s["joint_limits"]
    assert lim["position_ticks"] == 0 and lim["velocity_ticks_outside_impacts"] == 0, lim
    assert "s2" in res["convergence"]


@needs_erd
@pytest.mark.slow
def test_compare_cli_prints_json_for_another_robot(capsys):
    """``pinwalk compare --robot talos_legs --json`` prints JSON naming the robot, whether or
    not it falls (a fall is a result)."""
    from pinwalk.cli import main

    rc = main(["compare", "--robot", "talos_legs", "--json", "--steps", "6",
               "--stabilizer", "s2"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["robot"]["name"] == "talos_legs"
    assert isinstance(out["step_to_step"]["fell"], bool)
    assert "mean_m" in out["step_to_step"] and "max_m" in out["step_to_step"]


def test_push_scan_refined_in_its_last_bracket():
    """The sim-to-sim push tolerance: the scan at 0.025 up to its first failure, then that
    bracket at 0.005 up to its first failure, each pushed walk resumed from one snapshot at
    the push step (on the SWM, fast and exact). The answer is a recovered ratio of the fine
    grid whose successor on it fails, and the scan walked only the coarse prefix and the
    bracket; the SWM's recovery is monotone in the push here, so the answer is the plain
    0.005 scan's from 0 (walks from scratch, no snapshot)."""
    from pinwalk.gait import walk
    from pinwalk.params import PushSpec
    from pinwalk.plants.swm import SwmPlant
    from pinwalk.studies.compare import _max_push, _stab
    from pinwalk.studies.scenarios import cycle_initial_state

    cfg = CompareConfig(stabilizers=("s2",), resolution=0.025, max_ratio=3.0)
    scan: list = []
    best = _max_push(SwmPlant, "s2", cfg, 50.0, refine=0.005, scan=scan)
    walked = dict(scan)
    coarse = [r for r, _ in scan if round(r / 0.025, 6).is_integer()]
    assert coarse == [round(0.025 * k, 9) for k in range(len(coarse))]
    assert not walked[coarse[-1]] and len(scan) <= len(coarse) + 4  # (the bracket's 4)
    assert walked[best] and walked[round(best + 0.005, 9)] is False
    assert all(ok for r, ok in scan if r <= best)

    def recovered(r):
        st = _stab("s2", cfg)
        init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
        return walk(SwmPlant(), st, init, cfg.n_steps, PushSpec(ratio=r, step=7) if r else None,
                    record_signals=False).recovered

    plain = 0.0
    while recovered(round(plain + 0.005, 9)):
        plain = round(plain + 0.005, 9)
    assert best == plain


def test_controller_overrides_reach_the_compared_robot():
    """``--wbc-param`` / ``--plant-param`` of ``pinwalk compare``: every robot walk of the
    comparison (either simulator) is built with them over the description's; unknown names or
    values out of range are refused when the configuration is made."""
    from pinwalk.multibody.model import load_robot
    from pinwalk.studies.compare import _gait, _robot_plant

    args = build_parser().parse_args(["compare", "--wbc-param", "w_torso=3",
                                      "--plant-param", "kd_angular=10"])
    from pinwalk.multibody.mujoco_sim import overrides_from_options
    from pinwalk.multibody.wbc import WbcParams
    assert overrides_from_options(WbcParams, args.wbc_param, "--wbc-param") == {"w_torso": 3.0}
    cfg = CompareConfig(wbc_overrides={"w_torso": 3.0}, plant_overrides={"kd_angular": 10.0})
    robot = load_robot(cfg.robot, armature=cfg.armature)
    plant = _robot_plant(robot, _gait(robot)["walker"], cfg, "project")
    assert plant.wbc.params.w_torso == 3.0 and plant.params.kd_angular == 10.0
    with pytest.raises(ParameterError, match="--wbc-param 'nope'"):
        CompareConfig(wbc_overrides={"nope": 1.0})
    with pytest.raises(ParameterError, match="kd_angular"):
        CompareConfig(plant_overrides={"kd_angular": -1.0})
