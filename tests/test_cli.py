"""The ``pinwalk`` command line as a new user meets it (issue 7): help with units, one-line
errors with exit status 2, ``walk`` writing a complete run directory, ``--json`` hygiene."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pinwalk.cli import main

COMMANDS = ("cycles", "phase-plane", "walk", "reproduce", "sweep", "bench")
SHORT = ["walk", "--plant", "torso", "--stabilizer", "s4", "--steps", "3", "--push", "1",
         "--push-step", "2"]


@pytest.mark.parametrize("cmd", COMMANDS)
def test_every_command_help_exits_0(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        main([cmd, "--help"])
    assert e.value.code == 0
    assert "usage: pinwalk " + cmd in capsys.readouterr().out


def test_walk_help_states_units_and_robot_push_scaling(capsys):
    with pytest.raises(SystemExit):
        main(["walk", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for unit in ("[m]", "[m/s]", "[s]", "N s"):
        assert unit in out
    assert "robot mass / 50 kg" in out
    assert "swm | cwm | torso | robot" in out


@pytest.fixture(scope="module")
def torso_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    return out, main([*SHORT, "--out", str(out)])


def test_walk_writes_the_run_directory(torso_run):
    out, rc = torso_run
    assert rc == 0
    for name in ("summary.json", "steps.json", "log.npz", "phase_plane.png", "discrete.png",
                 "continuous.png", "replay.html"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert not list(out.glob("*.tmp")), "a temporary file was left behind"
    s = json.loads((out / "summary.json").read_text())
    assert s["plant"] == "torso" and s["steps"] == 3 and s["push"]["ratio"] == 1.0
    assert s["timing"]["walk_wall_s"] > 0 and s["files"]["replay"].endswith("replay.html")
    log = np.load(out / "log.npz")
    for k in ("t", "x", "xd", "p", "q", "cop", "z_i", "push"):
        assert k in log and len(log[k]) == len(log["t"])
    assert log["push"].any()
    assert "<script>" in (out / "replay.html").read_text()[:200_000]


def test_walk_refuses_an_existing_directory_without_force(torso_run, capsys):
    out, _ = torso_run
    before = (out / "summary.json").stat().st_mtime_ns
    assert main([*SHORT, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "exists" in err and "--force" in err and err.count("\n") == 1
    assert (out / "summary.json").stat().st_mtime_ns == before
    assert main([*SHORT, "--out", str(out), "--force", "--viz", "none"]) == 0


def test_walk_json_prints_only_json(tmp_path, capsys):
    assert main([*SHORT, "--json", "--viz", "none", "--out", str(tmp_path / "r")]) == 0
    cap = capsys.readouterr()
    rep = json.loads(cap.out)
    assert rep["summary"]["plant"] == "torso" and len(rep["steps"]) == 3
    assert "replay" not in rep["files"] and not (tmp_path / "r" / "replay.html").exists()
    assert "plots:" in cap.err  # where the outputs are goes to stderr


def test_walk_default_out_dir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["walk", "--plant", "swm", "--steps", "2", "--viz", "none"]) == 0
    assert (tmp_path / "runs" / "walk-swm-s4" / "summary.json").is_file()
    # the default directory taken: the next free one, the earlier run untouched
    assert main(["walk", "--plant", "swm", "--steps", "2", "--viz", "none"]) == 0
    assert (tmp_path / "runs" / "walk-swm-s4-2" / "summary.json").is_file()


def test_walk_defaults_to_the_full_body_robot():
    from pinwalk.cli import build_parser

    args = build_parser().parse_args(["walk"])
    assert args.plant == "robot" and args.robot == "seven_link"


def test_live_viewer_unavailable_falls_back_to_html(tmp_path, monkeypatch, capsys):
    import pinwalk.output.viewer as viz

    def unavailable(*a, **k):
        raise viz.ViewerUnavailable("no server (test)")

    monkeypatch.setattr(viz, "LiveViewer", unavailable)
    assert main(["walk", "--plant", "swm", "--steps", "2", "--viz", "live",
                 "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "live viewer unavailable" in out and "no server (test)" in out
    assert (tmp_path / "r" / "replay.html").is_file()


@pytest.mark.parametrize("args, listed", [
    (["--plant", "nope"], "swm, cwm, torso, robot"),
    (["--stabilizer", "nope"], "s1, s2, s3, s4, optimal"),
    (["--viz", "nope"], "html, live, none"),
    (["--replan", "nope"], "touchdown"),
])
def test_unknown_names_exit_2_with_the_list(args, listed, tmp_path, capsys):
    assert main(["walk", *args, "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert listed in err and err.count("\n") == 1
    assert not (tmp_path / "r").exists(), "bad input must not create the run directory"


@pytest.mark.parametrize("args, needle", [
    (["--steps", "0"], "[1, 10000]"),
    (["--dt", "1"], "[0.0001, 0.01]"),
    (["--push", "-1"], "push ratio --push = -1 is outside the allowed range [0, 1000]"),
    (["--steps", "5", "--push", "1", "--push-step", "9"], "beyond the run"),
    (["--steps", "abc"], "invalid int value"),
    (["--plant", "robot", "--wbc-param", "w_torso=-1"], "w_torso = -1 is outside the allowed"),
    (["--plant", "robot", "--wbc-param", "nope=1"], "--wbc-param 'nope=1': allowed NAME=VALUE"),
    (["--plant", "robot", "--plant-param", "gains=1"], "not settable from the command line"),
    (["--plant", "robot", "--plant-param", "kd_angular=x"], "'x' is not a number"),
    (["--plant", "swm", "--wbc-param", "w_torso=3"], "--wbc-param needs --plant robot"),
])
def test_invalid_numbers_exit_2_naming_the_range(args, needle, capsys):
    assert _rc(["walk", *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err


def _rc(argv) -> int:
    """Exit status of ``pinwalk argv`` (argparse errors exit via SystemExit)."""
    try:
        return main(argv)
    except SystemExit as e:
        return int(e.code)


def test_robot_run_has_torque_and_contact_force_plots(tmp_path):
    pytest.importorskip("pinocchio")
    out = tmp_path / "robot"
    assert main(["walk", "--plant", "robot", "--steps", "2", "--out", str(out)]) == 0
    for name in ("torques.png", "contact_forces.png", "momentum.png", "replay.html",
                 "log.npz", "summary.json"):
        assert (out / name).is_file(), name
    log = np.load(out / "log.npz")
    assert log["robot_q"].shape[1] == 9 and log["contact_forces"].shape[1:] == (4, 2)
    s = json.loads((out / "summary.json").read_text())
    assert s["fell"] in (True, False) and "qp" in s  # a fall is a result, not an error


def test_walk_clock_option(tmp_path, capsys):
    """--clock names the references' clock; a plant without references refuses a non-default
    clock in one line."""
    from pinwalk.cli import main

    assert main(["walk", "--plant", "swm", "--clock", "step", "--out", str(tmp_path / "a")]) == 2
    assert "--clock step needs a plant with momentum references" in capsys.readouterr().err
    assert main(["walk", "--plant", "torso", "--clock", "tick", "--out",
                 str(tmp_path / "b")]) == 2
    assert "--clock = 'tick'" in capsys.readouterr().err
    out = tmp_path / "c"
    assert main(["walk", "--plant", "torso", "--stabilizer", "s3", "--clock", "step",
                 "--steps", "3", "--viz", "none", "--out", str(out), "--json"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["clock"] == "step" and s["delivered_impulse_Ns"] == [0.0, 0.0, 0.0]


def test_controller_parameters_reach_the_robot_and_its_summary(tmp_path):
    """``--wbc-param`` / ``--plant-param`` set fields of the robot's QP and gait execution over
    its description's (the others keep the description's), the plant walks with them, and
    summary.json records the parameters walked."""
    pytest.importorskip("pinocchio")
    from pinwalk.multibody.model import load_robot
    from pinwalk.plants.robot import robot_plant_params, robot_wbc_params
    from pinwalk.studies.runner import WalkSpec

    spec = WalkSpec(plant="robot", stabilizer="s2", steps=1, wbc_overrides={"w_torso": 3.0},
                    plant_overrides={"kd_angular": 10.0})
    plant = spec.build()[0]
    robot = load_robot("seven_link")
    assert plant.wbc.params == robot_wbc_params(robot, w_torso=3.0)
    assert plant.params == robot_plant_params(robot, kd_angular=10.0)
    talos = load_robot("talos_legs", armature=True)  # a description with its own QP weights
    assert robot_wbc_params(talos, w_torso=3.0).w_ang == talos.description.wbc["w_ang"]
    out = tmp_path / "run"
    assert main(["walk", "--plant", "robot", "--steps", "1", "--wbc-param", "w_torso=3",
                 "--plant-param", "kd_angular=10", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["wbc_params"]["w_torso"] == 3.0 and s["plant_params"]["kd_angular"] == 10.0
    assert s["wbc_params"]["w_ang"] == robot_wbc_params(robot).w_ang
