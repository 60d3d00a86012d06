"""pinwalk: momentum-based stability control of walking bipeds.

Reference implementation of M. Ghobadi Shahreza, *Stability Control of Walking Biped Robots
based on Total Momentum*, M.Sc. thesis, Isfahan University of Technology, 2012, carried onto a
Pinocchio multibody robot.

The public API is ``pinwalk.__all__`` (README "API")::

    import pinwalk
    robot = pinwalk.load_robot("seven_link")                 # the model (Pinocchio)
    plant = pinwalk.RobotPlant(robot)                        # QP controller + contact simulator
    log = pinwalk.walk(plant, pinwalk.StepLengthTime(k=3.0), n_steps=10,
                       push=pinwalk.Push(impulse_Ns=(-20.0, 0.0, 0.0), step=4))
    log.com, log.contact_forces["left_toe", "z"], log.write("runs/mine")

``import pinwalk`` loads nothing but this file: each name is imported from its module on first
use (PEP 562 ``__getattr__``), so a light command or a point-mass study never pays for
Pinocchio, ProxSuite, matplotlib or Meshcat it does not use.

Conventions: thesis axes are X forward, Y up; code uses x forward, **z up** (thesis ``y`` is code
``z``), pitch about y. The thesis's ``z`` (CoP, a horizontal coordinate) keeps its name ``z`` only
inside :mod:`pinwalk.lipm`, where no vertical axis appears. SI units throughout.
"""

# ruff: noqa: F401 - the TYPE_CHECKING imports at the end only declare the lazy names to tools

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import types
from typing import TYPE_CHECKING, Any

#: when pinwalk started loading: (wall clock [s], perf_counter [s]) — ``pinwalk walk --profile``
#: splits the command's time at it (start-up before, imports after)
_T_LOAD = (__import__("time").time(), __import__("time").perf_counter())

__version__ = "0.1.0"

#: public name -> the module that defines it (imported on first use)
_EXPORTS: dict[str, str] = {
    # walking: push, one-call walk, the stepping object, the result
    **dict.fromkeys(("Push", "walk", "Walker", "WalkLog", "TickState", "ContactForces",
                     "FORCE_AXES", "MOMENTUM_AXES", "robot_gait", "run_spec"), "pinwalk.api"),
    # models (Pinocchio)
    **dict.fromkeys(("load_robot", "Robot", "PostureTargets", "ACTUATED_JOINTS",
                     "CONTACT_POINTS"), "pinwalk.multibody.model"),
    "robot_names": "pinwalk.multibody.catalogue",
    "WholeBodyController": "pinwalk.multibody.wbc", "WbcParams": "pinwalk.multibody.wbc",
    "Simulator": "pinwalk.multibody.simulator", "SimParams": "pinwalk.multibody.simulator",
    # plants
    **dict.fromkeys(("RobotPlant", "RobotPlantParams"), "pinwalk.plants.robot"),
    "SwmPlant": "pinwalk.plants.swm", "CwmPlant": "pinwalk.plants.cwm",
    "TorsoWalker": "pinwalk.plants.torso",
    **dict.fromkeys(("Plant", "InitialState", "Measurement", "Wrench", "PLANTS", "make_plant"),
                    "pinwalk.plants"),
    # stabilizers
    **dict.fromkeys(("StepStabilizer", "StepState", "StepPlan", "StepDecision", "CopModulation",
                     "StepLength", "StepTime", "StepLengthTime", "OptimalStabilityController",
                     "CapturePointStepping", "DcmStepTimingQP", "STABILIZERS",
                     "make_stabilizer"), "pinwalk.stabilizers"),
    # thesis parameters and math
    **dict.fromkeys(("WalkerParams", "Cycle", "Limits"), "pinwalk.params"),
    "simple_cycle": "pinwalk.lipm.cycles", "step_map": "pinwalk.lipm.step",
    # starts
    **dict.fromkeys(("benchmark_initial_state", "backward_initial_state",
                     "cycle_initial_state"), "pinwalk.studies.scenarios"),
    "standing_start": "pinwalk.studies.runner",
    # walks by name (the CLI's) and the studies
    "WalkSpec": "pinwalk.studies.runner", "run_bench": "pinwalk.studies.bench",
    "record_robot_walk": "pinwalk.studies.recording",
    # the Dask engine of the sweeps and the push campaign (docs/distributed.md)
    **dict.fromkeys(("ClusterSpec", "Engine", "Job"), "pinwalk.studies.cluster"),
    # viewing
    **dict.fromkeys(("ReplayFrames", "write_replay_html", "LiveViewer", "LiveWalkView",
                     "ViewerUnavailable"), "pinwalk.output.viewer"),
    **dict.fromkeys(("prepare", "walk_and_write", "check_viz", "close_live_view"),
                    "pinwalk.studies.runner"),
    # errors, progress and the scripts' plumbing
    **dict.fromkeys(("ParameterError", "CycleInfeasibleError", "ModelError", "SignalError"),
                    "pinwalk.errors"),
    "Progress": "pinwalk.progress",
    "script_entry": "pinwalk.arguments", "Parser": "pinwalk.arguments",
    "add_viz_args": "pinwalk.arguments",
    **dict.fromkeys(("ensure_out_dir", "print_json", "check_out_file"), "pinwalk.output.files"),
    **dict.fromkeys(("check_int", "check_range"), "pinwalk.errors"),
    "check_zmq_url": "pinwalk.studies.runner",
}
#: public modules under a short name: figures (matplotlib) and push-recovery sweeps
_MODULES: dict[str, str] = {"plots": "pinwalk.output.plots", "sweep": "pinwalk.studies.sweep",
                            "reliability": "pinwalk.studies.reliability",
                            "campaign": "pinwalk.studies.campaign"}

__all__ = sorted([*_EXPORTS, *_MODULES])


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    elif name in _MODULES:
        value = importlib.import_module(_MODULES[name])
    else:
        raise AttributeError(f"module 'pinwalk' has no attribute {name!r}")
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # what type checkers and IDEs see (never executed)
    from pinwalk.api import (
        FORCE_AXES,
        MOMENTUM_AXES,
        ContactForces,
        Push,
        TickState,
        Walker,
        WalkLog,
        robot_gait,
        run_spec,
        walk,
    )
    from pinwalk.arguments import Parser, add_viz_args, script_entry
    from pinwalk.errors import (
        CycleInfeasibleError,
        ModelError,
        ParameterError,
        SignalError,
        check_int,
        check_range,
    )
    from pinwalk.lipm.cycles import simple_cycle
    from pinwalk.lipm.step import step_map
    from pinwalk.multibody.catalogue import robot_names
    from pinwalk.multibody.model import (
        ACTUATED_JOINTS,
        CONTACT_POINTS,
        PostureTargets,
        Robot,
        load_robot,
    )
    from pinwalk.multibody.simulator import SimParams, Simulator
    from pinwalk.multibody.wbc import WbcParams, WholeBodyController
    from pinwalk.output import plots
    from pinwalk.output.files import check_out_file, ensure_out_dir, print_json
    from pinwalk.output.viewer import (
        LiveViewer,
        LiveWalkView,
        ReplayFrames,
        ViewerUnavailable,
        write_replay_html,
    )
    from pinwalk.params import Cycle, Limits, WalkerParams
    from pinwalk.plants import PLANTS, InitialState, Measurement, Plant, Wrench, make_plant
    from pinwalk.plants.cwm import CwmPlant
    from pinwalk.plants.robot import RobotPlant, RobotPlantParams
    from pinwalk.plants.swm import SwmPlant
    from pinwalk.plants.torso import TorsoWalker
    from pinwalk.progress import Progress
    from pinwalk.stabilizers import (
        STABILIZERS,
        CapturePointStepping,
        CopModulation,
        DcmStepTimingQP,
        OptimalStabilityController,
        StepDecision,
        StepLength,
        StepLengthTime,
        StepPlan,
        StepStabilizer,
        StepState,
        StepTime,
        make_stabilizer,
    )
    from pinwalk.studies import campaign, reliability, sweep
    from pinwalk.studies.bench import run_bench
    from pinwalk.studies.cluster import ClusterSpec, Engine, Job
    from pinwalk.studies.recording import record_robot_walk
    from pinwalk.studies.runner import (
        WalkSpec,
        check_viz,
        check_zmq_url,
        close_live_view,
        prepare,
        standing_start,
        walk_and_write,
    )
    from pinwalk.studies.scenarios import (
        backward_initial_state,
        benchmark_initial_state,
        cycle_initial_state,
    )

def _use_generic_proxsuite() -> None:
    """Load ProxSuite's generic (SSE2) build instead of its AVX2 / AVX-512 ones.

    ``proxsuite`` picks its vectorised extension by the CPU's instruction set. With the AVX2
    build (0.8.0, measured on this project's machine) the arithmetic of a solve depends on the
    16- vs 32-byte alignment of the heap blocks it works in: the same QP, fed the same bytes,
    gives different iterates in processes whose heap is laid out differently (valgrind with
    ``--alignment=16`` vs ``64``: a fixed, different result each; ASLR and Python's hash seed
    vary the layout from run to run), and near-infeasible solves then differ in their
    iteration count and their last bits. The generic build's results do not depend on the
    alignment (same valgrind check), so pinwalk's walks are bit-reproducible across processes.
    Done before ``proxsuite`` is first imported, by shadowing its instruction-set probe; if
    it was imported before pinwalk (or the generic build is missing), nothing changes — see
    :data:`pinwalk.multibody.wbc.PROXSUITE_BUILD`. ``PINWALK_PROXSUITE=native`` keeps the vectorised
    build.
    """
    if "proxsuite" in sys.modules or os.environ.get("PINWALK_PROXSUITE") == "native":
        return
    spec = importlib.util.find_spec("proxsuite")
    if spec is None or not spec.submodule_search_locations:
        return
    if not any(f.startswith("proxsuite_pywrap.") for loc in spec.submodule_search_locations
               for f in os.listdir(loc)):
        return
    probe = types.ModuleType("proxsuite.instructionset")
    probe.has_AVX2 = probe.has_AVX512F = lambda: False
    sys.modules["proxsuite.instructionset"] = probe


_use_generic_proxsuite()
