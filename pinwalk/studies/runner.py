"""One walk, end to end: build plant + stabilizer, walk, write the run directory.

The ``pinwalk walk`` command and the ``scripts/`` are thin over three functions:

* :func:`prepare` — a :class:`WalkSpec` (names and numbers, validated; bad input raises
  :class:`~pinwalk.errors.ParameterError` naming the value and the allowed range or names)
  becomes a plant, a stabilizer, the initial state and the push;
* :func:`run` — :func:`pinwalk.gait.walk` on them, timed, as a :class:`WalkRun` (with an
  optional per-tick observer: the live Meshcat view, the Ctrl-C stop);
* :func:`write_run` — the run directory (DESIGN §6): ``summary.json``, ``steps.json``,
  ``log.npz`` (every logged signal; read it with :func:`pinwalk.signals.load_log`), the PNG
  plots and ``replay.html`` (Meshcat, offline). Every file is written to a temporary name and
  renamed, so a file present is complete; ``summary.json`` is written last, and the
  directory holds an ``INCOMPLETE`` marker until then
  (:data:`pinwalk.output.files.INCOMPLETE_MARKER`).

:func:`walk_and_write` runs and writes one walk for ``pinwalk walk`` and ``scripts/walk.py``:
with ``--viz live`` a Meshcat view opened (its URL printed) before the walk and moved while
it simulates; Ctrl-C stops the walk and the outputs of what ran are still written.

``pinwalk walk`` (:func:`run_walk`) claims its directory before walking (an exclusive
``mkdir`` of the first free default name, :func:`pinwalk.output.files.claim_run_dir`), checks
that it can be written, and streams the signals into it in blocks while walking
(:class:`pinwalk.signals.SignalStore`), so the memory of a walk does not grow with its length;
plots and replay of walks longer than :data:`PLOT_MAX_TICKS` ticks use every k-th tick.

The push on the robot: the Table 3-2 impulses (10 N·s, −10 N·s, −10 N·m·s) are for the thesis's
50 kg torso model; on the robot they are scaled by ``robot mass / 50 kg`` so that a ratio means
the same velocity change of the CoM (:data:`PUSH_REFERENCE_MASS_KG`).
"""

from __future__ import annotations

import math
import os
import pickle
import re
import signal
import sys
import threading
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from pinwalk.arguments import walker_limits
from pinwalk.errors import CliError, ParameterError, check_choice, check_range
from pinwalk.gait import WalkResult, walk
from pinwalk.multibody.catalogue import ROBOTS, cycle_for, limits_for, walker_for
from pinwalk.multibody.model import ACTUATED_JOINTS, CONTACT_POINTS, limit_violations, load_robot
from pinwalk.multibody.mujoco_sim import (
    MujocoParams,
    check_plant_tick,
    check_sim_options,
    check_sim_param_items,
    overrides_from_options,
    params_from_options,
    simulator_name,
    simulator_summary,
)
from pinwalk.multibody.simulator import SimParams
from pinwalk.multibody.wbc import WbcParams
from pinwalk.output.files import (
    INCOMPLETE_MARKER,
    claim_run_dir,
    ensure_out_dir,
    mark_complete,
    mark_incomplete,
    print_json,
    write_json,
)
from pinwalk.params import SIMULATORS, Cycle, Limits, PushSpec, WalkerParams, check_robot_options
from pinwalk.plants import PLANTS, make_plant
from pinwalk.plants.base import InitialState, Plant
from pinwalk.plants.robot import (
    QP_STATUS_CODES,
    RobotPlantParams,
    robot_plant_params,
    robot_wbc_params,
)
from pinwalk.signals import StreamedSignals, thinned, write_npz
from pinwalk.stabilizers import REPLAN_MODES, STABILIZERS, StepStabilizer, make_stabilizer
from pinwalk.studies.scenarios import BENCHMARK_XD0, benchmark_initial_state, cycle_initial_state

__all__ = ["PUSH_REFERENCE_MASS_KG", "ROBOT_STANDING", "VIZ_MODES", "WalkSpec", "WalkRun",
           "prepare", "run", "standing_start", "StopOnInterrupt", "check_viz",
           "walk_and_write", "close_live_view",
           "write_run", "replay_frames", "default_out_dir", "run_walk"]

#: the robot's default start: standing in double support, feet ±0.15 m about the CoM, at rest
#: (the thesis's walking starts (Table 3-1) are for point masses; the robot starts from rest)
ROBOT_STANDING = InitialState(x0=0.0, xd0=0.0, z_swing=0.15, z_stance=-0.15)
#: mass of the thesis's Ch. 3 torso model, for which Table 3-2's impulses are given [kg]
PUSH_REFERENCE_MASS_KG = 50.0
VIZ_MODES = ("html", "live", "none")
#: plots and replay of a longer walk use every k-th tick, k the smallest keeping this many
#: (the figures are ~1500 px wide: 50 000 ticks is still > 30 samples per pixel)
PLOT_MAX_TICKS = 50_000
#: longest stretch of a walk drawn in replay.html [s]: a replay's page and the memory to build
#: it grow with its length (~0.2 MB of page and ~3 MB of memory per simulated second)
REPLAY_MAX_S = 30.0
#: directory inside the run directory the signals stream to while walking (removed when
#: ``log.npz`` is written)
SIGNAL_SINK = ".signals.partial"
#: a ``--zmq-url`` of ``meshcat-server``: tcp://HOST:PORT
_ZMQ_URL = re.compile(r"^tcp://[A-Za-z0-9.\-]+:(\d{1,5})$")
#: the reference clocks a walk can name, and the plants that have references
CLOCK_CHOICES = ("printed", "step")
CLOCKED_PLANTS = ("cwm", "torso", "robot")


@dataclass(frozen=True)
class WalkSpec:
    """What to walk. Names are registry names; numbers are SI.

    Attributes:
        plant: ``pinwalk.plants.PLANTS`` name (swm, cwm, torso, robot).
        stabilizer: ``pinwalk.stabilizers.STABILIZERS`` name (s1…s4, optimal, …).
        steps: steps to walk, 1…10000.
        x0: initial CoM position [m] (default −0.1, Table 3-1).
        xd0: initial CoM velocity [m/s] (default: the stabilizer's Table 3-2 value, or the
            desired cycle's for stabilizers without one).
        push_ratio: multiple of the Table 3-2 impulse, 0…1000 (0 = no push).
        push_step: step in which the push starts, 1…steps.
        push_t_s: push start after the start of step ``push_step`` [s], 0…100
            (:class:`~pinwalk.params.PushSpec`'s ``t_start_s``; default 0.15 s, Table 3-2).
        replan: touchdown | continuous (the optimal controller defaults to continuous).
        dt: tick [s], 1e-4…1e-2.
        walker, limits: thesis Table 3-1 parameters (point-mass plants; the seven-link robot
            uses them too).
        robot: for ``plant="robot"``, a :data:`pinwalk.multibody.catalogue.ROBOTS` name. Robots other than
            the seven-link one walk their own Froude-scaled cycle, CoM height and limits
            (:func:`pinwalk.multibody.catalogue.walker_for`, ``cycle_for``, ``limits_for``).
        clock: the momentum references' clock (:data:`CLOCK_CHOICES`): "printed" (Table 3-2
            as written, period T_c) or "step" (period T_i), spec ch3 A9; for the plants with
            references (cwm, torso, robot — whose references are the SWM's, the same on every
            clock).
        sim: for ``plant="robot"``, the simulator: ``"project"`` (the project's exact contact
            simulator) or ``"mujoco"`` (:mod:`pinwalk.multibody.mujoco_sim`, default
            :class:`~pinwalk.multibody.mujoco_sim.MujocoParams`).
        sim_params: for ``plant="robot"``, the :class:`~pinwalk.multibody.simulator.SimParams`
            of either simulator (None: the defaults; ``pinwalk walk --sim-param``).
        mujoco_params: for ``sim="mujoco"``, MuJoCo's own
            :class:`~pinwalk.multibody.mujoco_sim.MujocoParams` (None: the defaults;
            ``--mujoco-param``).
        armature: for ``plant="robot"``, the robot model with its actuators' reflected rotor
            inertia (``load_robot(..., armature=True)``, 0.1 kg m² per leg joint) or without
            it (False: the URDF's rigid bodies); None (default): on for the robot, off (not
            applicable) for the point-mass plants.
        wbc_overrides, plant_overrides: for ``plant="robot"``, fields of the whole-body QP's
            :class:`~pinwalk.multibody.wbc.WbcParams` and of the gait execution's
            :class:`~pinwalk.plants.robot.RobotPlantParams` set over the robot description's
            (name -> value; None: the description's; ``--wbc-param``, ``--plant-param``).
    """

    plant: str = "swm"
    stabilizer: str = "s4"
    steps: int = 20
    x0: float | None = None
    xd0: float | None = None
    push_ratio: float = 0.0
    push_step: int = 7
    push_t_s: float = PushSpec.t_start_s
    replan: str | None = None
    dt: float = 1e-3
    walker: WalkerParams = field(default_factory=WalkerParams)
    limits: Limits = field(default_factory=Limits)
    robot: str = "seven_link"
    clock: str = "printed"
    sim: str = "project"
    sim_params: SimParams | None = None
    mujoco_params: MujocoParams | None = None
    armature: bool | None = None
    wbc_overrides: dict | None = None
    plant_overrides: dict | None = None

    def __post_init__(self) -> None:
        if self.armature is None:  # the robot's default model has the armature
            object.__setattr__(self, "armature", self.plant == "robot")

    def validate(self) -> None:
        """Check names and numbers without building anything (cheap, before any output)."""
        check_choice("robot", self.robot, ROBOTS)
        check_choice("--sim", self.sim, SIMULATORS)
        check_robot_options(self.plant, self.sim, self.armature)
        check_sim_options(self.plant, self.sim, self.sim_params, self.mujoco_params)
        if self.sim_params is not None:
            check_plant_tick(self.sim_params, self.dt)
        check_choice("plant", self.plant, PLANTS)
        check_controller_overrides(self.plant, self.wbc_overrides, self.plant_overrides)
        check_choice("stabilizer", self.stabilizer, STABILIZERS)
        check_choice("--clock", self.clock, CLOCK_CHOICES)
        if self.clock != "printed" and self.plant not in CLOCKED_PLANTS:
            raise ParameterError(f"--clock {self.clock} needs a plant with momentum references; "
                                 f"allowed plants: {', '.join(CLOCKED_PLANTS)} (got "
                                 f"{self.plant})")
        if self.replan is not None:
            check_choice("--replan", self.replan, REPLAN_MODES)
        check_range("--steps", self.steps, 1, 10000)
        check_range("--dt", self.dt, 1e-4, 1e-2, unit="s")
        check_range("push ratio --push", self.push_ratio, 0.0, 1e3)
        check_range("push start --push-t", self.push_t_s, 0.0, 100.0, unit="s")
        if self.x0 is not None:
            check_range("--x0", self.x0, -1.0, 1.0, unit="m")
        if self.xd0 is not None:
            check_range("--xd0", self.xd0, -5.0, 5.0, unit="m/s")
        if self.push_ratio > 0 and not 1 <= self.push_step <= self.steps:
            raise ParameterError(f"--push-step = {self.push_step} is beyond the run: allowed "
                                 f"1 <= --push-step <= --steps = {self.steps}")

    @property
    def replan_mode(self) -> str:
        if self.replan is not None:
            return self.replan
        return "continuous" if self.stabilizer == "optimal" else "touchdown"

    def build(self):
        """(plant, stabilizer, initial state, push) of this spec: :func:`prepare`."""
        return prepare(self)


@dataclass
class WalkRun:
    """A finished walk with what produced it (for writing and replaying).

    Attributes:
        result: the walking loop's :class:`~pinwalk.gait.WalkResult`.
        plant, stabilizer: the objects that walked (the plant holds the final state).
        init: the initial state. push: the push, if any.
        walk_s: wall time of the walk [s].
        spec: the :class:`WalkSpec` it was built from (None for a walk of objects,
            ``pinwalk.walk``).
    """

    result: WalkResult
    plant: Plant
    stabilizer: StepStabilizer
    init: InitialState
    push: PushSpec | None
    walk_s: float
    spec: WalkSpec | None = None

    @property
    def is_robot(self) -> bool:
        """True for the multibody robot plant (torques, contact forces, replay of the body)."""
        return self.plant.name == "robot"

    @property
    def summary(self) -> dict:
        s = self.result.summary()
        sig = self.result.signals
        s["initial_state"] = {"x0": self.init.x0, "xd0": self.init.xd0,
                              "z_swing": self.init.z_swing, "z_stance": self.init.z_stance}
        s["replan"] = self.stabilizer.replan
        # the references' clock of the plants that have them (from the plant: a run needs no spec)
        s["clock"] = (self.plant.refs.clock if self.plant.name in CLOCKED_PLANTS else None)
        s["timing"] = {"walk_wall_s": round(self.walk_s, 4),
                       "simulated_s": float(sig["t"][-1]) if sig else None,
                       "dt_s": self.plant.dt}
        if self.is_robot:
            s["simulator"] = simulator_summary(self.plant.sim)
            s["armature_kgm2"] = [float(a) for a in self.plant.robot.armature]
            # the controller's parameters as walked (the robot description's, any overrides)
            s["wbc_params"] = asdict(self.plant.wbc.params)
            s["plant_params"] = asdict(self.plant.params)
        if self.push is not None and self.spec is not None and self.is_robot:
            s["push_scaled_by_mass"] = {"robot_mass_kg": self.plant.M,
                                        "reference_mass_kg": PUSH_REFERENCE_MASS_KG}
        if "qp_solve_us" in sig:
            us = np.asarray(sig["qp_solve_us"], dtype=float)
            names = {c: n for n, c in QP_STATUS_CODES.items()}
            codes, counts = np.unique(np.asarray(sig["qp_status"]), return_counts=True)
            s["qp"] = {"solve_us_median": float(np.median(us)),
                       "solve_us_max": float(np.max(us)),
                       "fallback_ticks": int(np.sum(sig["qp_fallback"])),
                       "status_ticks": {names.get(int(c), "none" if c < 0 else str(int(c))):
                                        int(n) for c, n in zip(codes, counts, strict=True)}}
            s["joint_limits"] = limit_violations(sig, self.plant.robot)
        sl = getattr(self.plant, "step_limits", None)
        if sl is not None:
            # steps beyond the robot's own reach / swing speed (flags; the robot walks them)
            s["robot_limits"] = {"steps": self.result.robot_limit_counts(),
                                 "D_max_m": sl.D_max_m, "V_swing_max_mps": sl.V_swing_max_mps,
                                 "limiting_joint": sl.limiting_joint}
        return s


def controller_overrides(wbc_items, plant_items) -> dict:
    """Command-line ``--wbc-param`` / ``--plant-param`` ``NAME=VALUE`` items as the keywords
    ``wbc_overrides`` / ``plant_overrides`` (None where none are given) of :class:`WalkSpec`,
    ``CompareConfig``, ``CampaignConfig`` and ``SweepConfig``; bad items are one-line
    ParameterErrors."""
    return {"wbc_overrides": overrides_from_options(WbcParams, wbc_items, "--wbc-param")
            or None,
            "plant_overrides": overrides_from_options(RobotPlantParams, plant_items,
                                                      "--plant-param") or None}


def check_controller_overrides(plant: str, wbc: dict | None, params: dict | None) -> None:
    """One-line ParameterError unless the whole-body QP and gait-execution overrides are for
    the robot plant and each is a field of :class:`WbcParams` / :class:`RobotPlantParams`
    within its range."""
    for option, cls, kw in (("--wbc-param", WbcParams, wbc),
                            ("--plant-param", RobotPlantParams, params)):
        if not kw:
            continue
        if plant != "robot":
            raise ParameterError(f"{option} needs --plant robot (got --plant {plant})")
        names = [f.name for f in fields(cls)]
        for name in kw:
            if name not in names:
                raise ParameterError(f"{option} {name!r}: allowed NAME one of "
                                     f"{', '.join(names)}")
        cls(**kw)  # its own range checks


def default_out_dir(plant: str, stabilizer: str, sim: str = "project") -> Path:
    tail = "" if sim == "project" else f"-{sim}"
    return Path("runs") / f"walk-{plant}-{stabilizer}{tail}"


def _sim_tail(wr: WalkRun, fmt: str) -> str:
    """``fmt`` with the robot's simulator name if it is not the project's, else ""."""
    name = simulator_name(wr.plant.sim) if wr.is_robot else "project"
    return "" if name == "project" else fmt.format(name)


def _push(spec: WalkSpec, plant: Plant) -> PushSpec | None:
    if not spec.push_ratio:
        return None
    if spec.plant == "robot":
        k = plant.M / PUSH_REFERENCE_MASS_KG
        return PushSpec(ratio=spec.push_ratio, step=spec.push_step, t_start_s=spec.push_t_s,
                        impulse_x_Ns=10.0 * k, impulse_z_Ns=-10.0 * k,
                        impulse_pitch_Nms=-10.0 * k)
    return PushSpec(ratio=spec.push_ratio, step=spec.push_step, t_start_s=spec.push_t_s)


def standing_start(cycle: Cycle) -> InitialState:
    """The robot's default start (:data:`ROBOT_STANDING`) for a desired cycle: at rest in double
    support, the feet ±0.3 L_c about the CoM (±0.15 m at the thesis's L_c = 0.5 m)."""
    d = ROBOT_STANDING.z_swing * cycle.L_c / Cycle().L_c
    return InitialState(x0=0.0, xd0=0.0, z_swing=d, z_stance=-d)


def prepare(spec: WalkSpec, robot=None):
    """(plant, stabilizer, initial state, push) of ``spec``; raises ParameterError.

    ``robot``: an already loaded :class:`~pinwalk.multibody.model.Robot` of ``spec.robot`` (with
    the armature if ``spec.armature``) to build the robot plant on (studies that walk many
    cases load it once per process)."""
    spec.validate()
    walker, limits, cycle = spec.walker, spec.limits, Cycle()
    plant_kw = {"clock": spec.clock} if spec.plant in CLOCKED_PLANTS else {}
    if spec.plant == "robot" and spec.sim != "project":
        plant_kw["sim"] = spec.mujoco_params or spec.sim
    if spec.plant == "robot" and spec.sim_params is not None:
        plant_kw["sim_params"] = spec.sim_params
    if spec.plant == "robot":
        robot = robot or load_robot(spec.robot, armature=spec.armature)
    if spec.plant == "robot" and spec.robot != "seven_link":
        walker, limits, cycle = walker_for(robot), limits_for(robot), cycle_for(robot)
    if spec.plant == "robot" and robot is not None:
        plant_kw["robot"] = robot
    if spec.plant == "robot" and spec.wbc_overrides:
        plant_kw["wbc"] = robot_wbc_params(robot, **spec.wbc_overrides)
    if spec.plant == "robot" and spec.plant_overrides:
        plant_kw["params"] = robot_plant_params(robot, **spec.plant_overrides)
    stab = make_stabilizer(spec.stabilizer, cycle=cycle, walker=walker, limits=limits,
                           replan=spec.replan_mode)
    plant = make_plant(spec.plant, walker=walker, dt=spec.dt, **plant_kw)
    x0 = -0.1 if spec.x0 is None else spec.x0
    if spec.plant == "robot" and spec.x0 is None and spec.xd0 is None:
        init = standing_start(cycle)
    elif spec.stabilizer in BENCHMARK_XD0 or spec.xd0 is not None:
        init = benchmark_initial_state(spec.stabilizer, physical=spec.plant == "torso",
                                       xd0=spec.xd0, x0=x0)
    else:
        init = cycle_initial_state(stab.p_c, stab.q_c, stab.L_c, stab.omega)
    return plant, stab, init, _push(spec, plant)


def run(spec: WalkSpec, *, progress: bool = True, signal_sink: str | Path | None = None,
        observer=None, prepared=None) -> WalkRun:
    """Walk ``spec`` (a progress bar on stderr for runs longer than a second); with
    ``signal_sink`` the signals stream to that directory, ``observer`` sees every tick (see
    :func:`pinwalk.gait.walk`); ``prepared``: ``prepare(spec)``'s result, if already made (the
    live view needs the plant before the walk)."""
    plant, stab, init, push = prepared if prepared is not None else prepare(spec)
    t0 = time.perf_counter()
    res = walk(plant, stab, init, spec.steps, push, progress=progress,
               signal_sink=signal_sink, observer=observer)
    return WalkRun(res, plant, stab, init, push, time.perf_counter() - t0, spec)


class StopOnInterrupt:
    """While entered, Ctrl-C (SIGINT) asks the walk to stop instead of killing it.

    Use it as the walk's observer (or call it from one): it returns True once Ctrl-C was
    pressed, and the walk ends after that tick with ``interrupted`` set, so the outputs of
    what ran are written. A second Ctrl-C raises KeyboardInterrupt as usual. Outside the main
    thread (where no signal handler can be set) it does nothing.
    """

    def __init__(self, out=sys.stderr) -> None:
        self.requested = False
        self._out = out
        self._old = None

    def __call__(self, *tick) -> bool:
        return self.requested

    def _handler(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print("\nCtrl-C: stopping the walk after this tick and writing the outputs "
              "(Ctrl-C again to abort)", file=self._out, flush=True)

    def __enter__(self) -> StopOnInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None


# ---------------------------------------------------------------------------------- writing
def replay_window(res: WalkResult, t: np.ndarray, max_s: float | None = None
                  ) -> tuple[float, float] | None:
    """The [t0, t1] [s] a replay of ``res`` (times ``t``) shows: None (all of it) for a walk
    of at most ``max_s`` (default :data:`REPLAY_MAX_S`) simulated seconds, else ``max_s``
    seconds from the start, or from ``0.1 max_s`` before the push step if there is a push."""
    max_s = REPLAY_MAX_S if max_s is None else max_s
    if len(t) == 0 or t[-1] - t[0] <= max_s:
        return None
    t0 = float(t[0])
    if res.push is not None and res.push.ratio > 0:
        at = [r.t_start_s for r in res.steps if r.i == res.push.step]
        if at:
            t0 = max(t0, min(at[0] - 0.1 * max_s, float(t[-1]) - max_s))
    return t0, t0 + max_s


def windowed(res: WalkResult, signals: dict, window: tuple[float, float] | None
             ) -> WalkResult:
    """``res`` with ``signals`` cut to the rows in ``window`` [s] and only the steps that
    overlap it (None: ``signals`` whole, every step)."""
    if window is None:
        return replace(res, signals=signals)
    t0, t1 = window
    t = np.asarray(signals["t"])
    keep = (t >= t0) & (t <= t1)
    starts = [r.t_start_s for r in res.steps] + [math.inf]
    steps = [r for r, nxt in zip(res.steps, starts[1:], strict=True)
             if r.t_start_s <= t1 and nxt >= t0]
    return replace(res, signals={k: v[keep] for k, v in signals.items()}, steps=steps)


def replay_frames(wr: WalkRun, result: WalkResult | None = None):
    """The :class:`~pinwalk.output.viewer.ReplayFrames` of a run (point mass or robot), from
    ``result`` (e.g. :func:`windowed` every k-th tick of a long walk; default: the run's)."""
    # lazy: matplotlib / meshcat only when outputs are written
    from pinwalk.output.viewer import ReplayFrames

    res = wr.result if result is None else result
    if not wr.is_robot:
        return ReplayFrames.from_walk(res, z0=wr.init.z_swing)
    s = res.signals
    q_sig = np.asarray(s["q"], dtype=float)
    z_i = np.asarray(s["z_i"], dtype=float)
    com = np.column_stack([s["x"], np.zeros(len(s["x"])), s["y"]])
    first = res.steps[0].i == 1  # the initial swing foot is drawn only from the start
    taken = [wr.init.z_swing] * first + [r.z_i for r in res.steps]
    taken_t = [0.0] * first + [r.t_start_s for r in res.steps]
    last = res.steps[-1]
    if last.complete and last is wr.result.steps[-1]:  # the final landing
        taken.append(last.z_i + last.L)
        taken_t.append(float(s["t"][-1]))
    planned = [(r.z_i + r.info["L_plan"], r.t_start_s) for r in res.steps if "L_plan" in r.info]
    push_force = push_point = None
    on = np.asarray(s["push"], dtype=bool)
    if wr.push is not None and on.any():
        push_force = on[:, None] * np.array([wr.push.force_x_N, wr.push.force_z_N])
        push_point = com.copy()
        frame = wr.plant.params.push_frame
        robot_q = np.asarray(s["robot_q"], dtype=float)
        for k in np.nonzero(on)[0]:
            push_point[k] = wr.plant.robot.frame_position(robot_q[k], frame)
    return ReplayFrames.from_robot_log(
        wr.plant.robot, s["t"], s["robot_q"], com=com, cop=np.asarray(s["cop"], dtype=float),
        dcm=z_i + q_sig, footsteps_planned=[x for x, _ in planned],
        footsteps_planned_t=[ts for _, ts in planned], footsteps_taken=taken,
        push_force=push_force, push_point=push_point, footsteps_taken_t=taken_t,
        step_starts=[(r.t_start_s, r.i) for r in res.steps], n_steps=res.n_steps,
        label=f"robot / {res.stabilizer}" + _sim_tail(wr, " / {}"))


def _preload_plots() -> None:
    """A figure worker's start: matplotlib and the figures module imported (while the walk
    runs), Ctrl-C left to the main process (which stops the walk and still writes)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # lazy: matplotlib only in the figure workers and when figures are drawn
    from pinwalk.output import plots

    plots.warm_up()


def _draw(kind: str, shown: WalkResult, args: tuple, path: str) -> str:
    """Draw and save one figure of a run (in a figure worker or in the main process)."""
    # lazy: matplotlib only when figures are drawn
    from pinwalk.output import plots

    make = {"phase_plane": plots.walk_phase_plane, "discrete": plots.walk_discrete,
            "continuous": plots.walk_continuous, "torques": plots.robot_torques,
            "contact_forces": plots.robot_contact_forces, "momentum": plots.robot_momentum}[kind]
    with plots.shared_text_metrics():
        if kind == "contact_forces":
            return str(plots.save(make(shown, args[0], mu=args[1]), path))
        return str(plots.save(make(shown, *args), path))


#: the figures in the order given to the figure workers: the most expensive first (their CPU
#: time in the main job, issue 18: momentum 0.85 s, discrete 0.69, contact forces 0.54,
#: continuous 0.58, phase plane 0.51, torques 0.29), so that the two workers end together
#: (longest first) instead of one drawing the momentum figure last
_DRAW_ORDER = ("momentum", "discrete", "continuous", "contact_forces", "phase_plane", "torques")


def _draw_rank(figure: tuple[str, tuple]) -> int:
    """A figure's place in :data:`_DRAW_ORDER` (a kind not listed: last)."""
    kind = figure[0]
    return _DRAW_ORDER.index(kind) if kind in _DRAW_ORDER else len(_DRAW_ORDER)


def auto_figure_workers() -> int:
    """Figure workers worth starting now: the cores the 1-minute load average leaves free,
    rounded, at most 2; 0 (draw in this process) on a busy machine, where workers only add
    their own matplotlib import — measured at load 8 on 2 cores, the main job took 27–37 s
    with two workers against 16–20 s without (when each worker imported matplotlib; the
    helper of :class:`FigureWorkers` now imports it once for both, and at load 4–5 the
    main job with it and without it were within the machine's noise, issue 18). The figures
    are the same bytes either way."""
    try:
        free = len(os.sched_getaffinity(0)) - os.getloadavg()[0]
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return 0
    return max(0, min(2, int(free + 0.5)))


class FigureWorkers:
    """Processes that draw a run's PNG figures beside the main process, with one matplotlib
    import between them.

    One helper process is forked before the walk (before the robot, a viewer or a progress
    thread exist) and imports matplotlib and the figures module while the walk runs; given
    the figures after it (:meth:`draw`), it draws them in ``n`` processes: itself and
    ``n - 1`` forks of itself made then, which inherit the import (copy-on-write), each
    taking the next figure, the most expensive first (:data:`_DRAW_ORDER`). The main process
    meanwhile writes ``steps.json``, ``replay.html`` and ``log.npz`` and never imports
    matplotlib. Two drawing processes each importing matplotlib (the former design) cost
    the walk that import twice on a busy 2-core machine (issue 18: the walk 1.6 → 2.9 s at
    load 4). Without ``fork`` (not Linux/macOS), or if the helper cannot start or breaks,
    :func:`write_run` draws in the main process as before. Use as a context manager (the
    helper ends with it).
    """

    def __init__(self, n: int = 2) -> None:
        # lazy: processes only for a command that writes figures
        import concurrent.futures
        import multiprocessing

        self.n = max(1, min(int(n), len(_DRAW_ORDER)))
        self.pool = None
        if "fork" not in multiprocessing.get_all_start_methods():  # pragma: no cover
            return
        try:
            self.pool = concurrent.futures.ProcessPoolExecutor(
                1, mp_context=multiprocessing.get_context("fork"), initializer=_preload_plots)
            self.ready = self.pool.submit(int)  # start it now
        except OSError:  # pragma: no cover - no processes to be had
            self.close()

    def draw(self, tasks: list[tuple]):
        """A future of ``{kind: path or the exception drawing it raised}`` for ``tasks``
        [(kind, shown, args, path)] (a kind missing from it: a drawing process died), or
        None (draw them in the main process)."""
        if self.pool is None:
            return None
        try:
            return self.pool.submit(_draw_shared, sorted(tasks, key=_draw_rank), self.n)
        except RuntimeError:  # a broken pool (the helper died)
            self.close()
            return None

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None

    def __enter__(self) -> FigureWorkers:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _take_figures(tasks: list[tuple], queue_fd: int) -> dict:
    """Draw the figures whose indices this process reads from the pipe ``queue_fd``, one
    byte each (a pipe read of one byte is atomic: no figure is drawn twice), until it is
    empty; ``{kind: path or exception}``."""
    done: dict = {}
    while b := os.read(queue_fd, 1):
        kind, shown, args, path = tasks[b[0]]
        try:
            done[kind] = _draw(kind, shown, args, path)
        except Exception as e:  # noqa: BLE001 - handed to the main process, raised there
            done[kind] = e
    return done


def _draw_shared(tasks: list[tuple], n: int) -> dict:
    """In the helper of :class:`FigureWorkers`: draw ``tasks`` in this process and ``n - 1``
    forks of it, each taking the next figure from one queue (in the order given)."""
    r, w = os.pipe()
    os.write(w, bytes(range(len(tasks))))  # (at most 6 figures: within a pipe's buffer)
    os.close(w)
    kids = []
    for _ in range(n - 1):
        rk, wk = os.pipe()
        pid = os.fork()
        if pid == 0:  # a drawing fork: its results to the pipe, then exit without cleanup
            code = 1
            try:
                os.close(rk)
                with os.fdopen(wk, "wb") as f:
                    pickle.dump(_take_figures(tasks, r), f)
                code = 0
            finally:
                os._exit(code)
        os.close(wk)
        kids.append((pid, rk))
    out = _take_figures(tasks, r)
    os.close(r)
    for pid, rk in kids:
        with os.fdopen(rk, "rb") as f:
            data = f.read()
        os.waitpid(pid, 0)
        if data:
            try:
                out.update(pickle.loads(data))
            except Exception:  # noqa: BLE001 - a fork died mid-write: drawn in the main process
                pass
    return out


def write_run(wr: WalkRun, out: str | Path, *, replay: bool = True,
              workers: FigureWorkers | None = None) -> dict[str, str]:
    """Write the run directory ``out`` (created if missing); returns {kind: path}.

    ``summary.json`` is written last; until then ``out`` holds the ``INCOMPLETE`` marker. A
    streamed walk's signals are copied into ``log.npz`` and their sink is removed (the
    result's signals then read from ``log.npz``). Walks longer than :data:`PLOT_MAX_TICKS`
    ticks are plotted and replayed from every k-th tick (``summary["plot_stride"]`` = k).
    ``workers``: :class:`FigureWorkers` to draw the figures in (else they are drawn here).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _begin(out)
    res, lim = wr.result, wr.stabilizer.limits
    files: dict[str, str] = {}
    window, replay_note = None, None
    steps = [dict(row, info=r.info) for row, r in zip(res.step_table(), res.steps, strict=True)]
    files["steps"] = str(write_json(out / "steps.json", steps))
    sig, stride = thinned(res.signals, PLOT_MAX_TICKS) if res.signals else ({}, 1)
    shown = replace(res, signals=sig)
    title = f"{res.plant} / {res.stabilizer}" + _sim_tail(wr, " ({})")
    figures: list[tuple[str, tuple]] = [("phase_plane", (title,))]
    if res.completed_steps:
        figures.append(("discrete", (lim,)))
    if sig:
        figures.append(("continuous", ()))
    if wr.is_robot and sig:
        robot = wr.plant.robot
        mu = getattr(getattr(getattr(wr.plant, "sim", None), "params", None), "mu", None)
        figures += [("torques", (ACTUATED_JOINTS, getattr(robot, "tau_max", None))),
                    ("contact_forces", (CONTACT_POINTS, mu)), ("momentum", ())]
    batch = None
    if workers is not None:
        batch = workers.draw([(kind, shown, args, str(out / f"{kind}.png"))
                              for kind, args in figures])
    if replay and sig:
        # lazy: matplotlib / meshcat only when outputs are written
        from pinwalk.output.viewer import write_replay_html

        window = replay_window(res, sig["t"])
        files["replay"] = str(write_replay_html(
            out / "replay.html", replay_frames(wr, windowed(res, sig, window))))
        if window is not None:
            replay_note = (f"replay.html shows t = {window[0]:.1f}..{window[1]:.1f} s of the "
                           f"{float(sig['t'][-1]):.1f} s walk (at most {REPLAY_MAX_S:g} s); "
                           "every signal is in log.npz")
    summary = wr.summary
    if res.signals:
        summary["plot_stride"] = stride
        summary["replay_window_s"] = list(window) if window is not None else None
        log = str(write_npz(out / "log.npz", res.signals))
    drawn: dict = {}
    if batch is not None:
        try:
            drawn = batch.result()
        except _broken_pool():  # the helper died: drawn here
            drawn = {}
    for kind, args in figures:  # the ones no drawing process returned, drawn here
        if kind not in drawn:
            drawn[kind] = _draw(kind, shown, args, str(out / f"{kind}.png"))
        elif isinstance(drawn[kind], Exception):
            raise drawn[kind]
    del sig, shown
    files = {"steps": files["steps"], **{k: drawn[k] for k, _ in figures}, **files}
    if res.signals:
        files["log"] = log
        if isinstance(res.signals, StreamedSignals):
            res.signals.moved_to(out / "log.npz")
    summary["files"] = dict(files, summary=str(out / "summary.json"))
    files["summary"] = str(write_json(out / "summary.json", summary))
    mark_complete(out)
    if replay_note:
        print(replay_note, file=sys.stderr)
    return files


def _broken_pool() -> type[Exception]:
    # lazy: concurrent.futures only with figure workers
    from concurrent.futures.process import BrokenProcessPool

    return BrokenProcessPool


def _begin(out: Path) -> None:
    """Mark ``out`` incomplete and drop an earlier run's summary (``--force``): a
    ``summary.json`` present is this run's, written last."""
    mark_incomplete(out, "pinwalk walk")
    (out / "summary.json").unlink(missing_ok=True)


def _out_dir(args) -> Path:
    """The run directory of ``pinwalk walk``: claimed, created and probed for writability
    before any computation (CliError naming the path otherwise)."""
    if args.out is not None:
        return ensure_out_dir(args.out, args.force)
    base = default_out_dir(args.plant, args.stabilizer, getattr(args, "sim", "project"))
    if args.force:
        return ensure_out_dir(base, True)
    out = claim_run_dir(base)
    if out != base:
        print(f"{base} is taken (use --force to overwrite it); writing to {out}",
              file=sys.stderr)
    return out


def check_zmq_url(url: str | None, live: bool, needs: str = "--viz live") -> None:
    """``--zmq-url``: only with a live viewer (``needs``, the option asking for one), of the
    form tcp://HOST:PORT, PORT 1..65535 — checked before any computation."""
    if url is None:
        return
    if not live:
        raise ParameterError(f"--zmq-url = {url!r} is only used with {needs}; add {needs} or "
                             "drop --zmq-url")
    m = _ZMQ_URL.match(url)
    if m is None or not 1 <= int(m.group(1)) <= 65535:
        raise ParameterError(f"--zmq-url = {url!r} is not a meshcat-server address; allowed: "
                             "tcp://HOST:PORT with PORT 1..65535 (e.g. tcp://127.0.0.1:6000)")


def check_viz(viz: str, realtime_factor: float = 1.0, fps: float = 30.0,
              zmq_url: str | None = None) -> None:
    """The viewing options (``--viz``, ``--realtime-factor``, ``--fps``, ``--zmq-url``),
    checked before any output is written; ParameterError naming the value and the range."""
    check_choice("--viz", viz, VIZ_MODES)
    check_zmq_url(zmq_url, viz == "live")
    if viz == "live":
        # lazy: meshcat only when a view is asked for
        from pinwalk.output.viewer import check_realtime_factor

        check_realtime_factor(realtime_factor)
        check_range("--fps", fps, 1.0, 120.0, unit="1/s")


def walk_and_write(spec: WalkSpec, out: Path, *, viz: str = "html",
                   zmq_url: str | None = None, realtime_factor: float = 1.0,
                   fps: float = 30.0, info=sys.stdout, prepared=None,
                   signal_sink: str | Path | None = None, figure_workers: int | None = None):
    """Walk ``spec`` and write its run directory ``out``; ``viz="live"`` also draws the walk
    on a Meshcat server while it simulates (the URL is printed on ``info`` before the walk
    starts). Ctrl-C during the walk stops it; the outputs of what ran are still written.

    Returns:
        (the :class:`WalkRun`, {kind: path} of the files, the writing time [s], the live
        :class:`~pinwalk.output.viewer.LiveWalkView` or None; close it with
        :func:`close_live_view`). An unavailable Meshcat server is one line on ``info``; the
        run goes on with the HTML replay. ``prepared``: ``prepare(spec)``'s result, if made.
        ``figure_workers``: processes drawing the figures (:class:`FigureWorkers`, started
        before the walk); 0: drawn in this process after the walk; None: as many as
        :func:`auto_figure_workers` finds free cores for.
    """
    check_viz(viz, realtime_factor, fps, zmq_url)
    # the figure workers first (forked before the robot, a viewer or a progress thread
    # exist): they import matplotlib while this process prepares and walks
    n_fw = auto_figure_workers() if figure_workers is None else figure_workers
    fw = FigureWorkers(n_fw) if n_fw else None
    try:
        return _walk_and_write(spec, out, viz, zmq_url, realtime_factor, fps, info, prepared,
                               signal_sink, fw)
    finally:
        if fw is not None:
            fw.close()


def _walk_and_write(spec, out, viz, zmq_url, realtime_factor, fps, info, prepared, signal_sink,
                    fw):
    prepared = prepared if prepared is not None else prepare(spec)
    view = None
    if viz == "live":
        # lazy: meshcat only when a view is asked for
        from pinwalk.output.viewer import LEGEND, LiveViewer, LiveWalkView, ViewerUnavailable

        try:
            viewer = LiveViewer(zmq_url)
        except ViewerUnavailable as e:
            print(f"live viewer unavailable ({e}); the HTML replay is written instead",
                  file=info, flush=True)
        else:
            plant, stab, init, push = prepared
            view = LiveWalkView(viewer, plant, init, stab.omega, push=push, fps=fps,
                                realtime_factor=realtime_factor, n_steps=spec.steps)
            pace = ("as fast as it simulates" if math.isinf(view.rtf)
                    else f"at {view.rtf:g}x real time")
            print(f"Meshcat live view: {viewer.url}  (the walk is drawn there as it simulates, "
                  f"{pace}, {fps:g} frames/s; {LEGEND})", file=info, flush=True)
    with StopOnInterrupt() as stop:
        if view is not None:
            view.stop = stop
        wr = run(spec, progress=True, signal_sink=signal_sink, observer=view or stop,
                 prepared=prepared)
    if view is not None:
        view.finish(wr.result, wr.plant)
    t0 = time.perf_counter()
    try:
        files = write_run(wr, out, replay=viz != "none", workers=fw)
    except OSError as e:
        raise CliError(f"writing the run directory {out} failed ({e.strerror or e}); it is "
                       f"left marked {out / INCOMPLETE_MARKER}") from None
    write_s = time.perf_counter() - t0
    return wr, files, write_s, view


def close_live_view(view, info=sys.stdout) -> None:
    """Close the live view; a Meshcat server this process started is kept until Enter first
    (interactive runs only: without a terminal it stops with the process, and the line says
    how to keep a scene)."""
    viewer = view.viewer
    try:
        viewer.flush(5.0)
        if viewer.started_server and sys.stdin.isatty():
            print(f"the live view keeps the last scene at {viewer.url}; press Enter to stop "
                  "its Meshcat server", file=info, flush=True)
            try:
                input()
            except (EOFError, KeyboardInterrupt):
                pass
        elif viewer.started_server:
            print("(not a terminal: the Meshcat server stops with this process; start "
                  "`meshcat-server` and pass --zmq-url to keep the scene)", file=info)
    finally:
        viewer.close()


# ---------------------------------------------------------------------------------- CLI
def _steps(n: int) -> str:
    """``"1 step"``, ``"2 steps"``."""
    return f"{n} step" if n == 1 else f"{n} steps"


def _table(wr: WalkRun) -> None:
    res = wr.result
    summary = res.summary()
    if wr.is_robot:
        sim = simulator_summary(wr.plant.sim)
        print(f"simulator: {sim['name']}" + ("" if sim["name"] == "project" else
              f" {sim['version']} (timestep {1e3 * sim['timestep_s']:g} ms, solref "
              f"{sim['solref']}, solimp {sim['solimp']}, impratio {sim['impratio']:g}, "
              f"{sim['cone']} cone, joint limits {'on' if sim['position_limits'] else 'off'})"))
    print(f"{res.plant} / {res.stabilizer}: cycle p_c={res.p_c:+.4f} q_c={res.q_c:+.4f} "
          f"L_c={res.L_c:.3f} T_c={res.T_c:.3f}")
    print(f"{'i':>3} {'p_i0':>8} {'q_i0':>8} {'L_i':>7} {'T_i':>6} {'V_avg':>6} {'D1':>6} "
          f"{'D2':>6} {'Vswing':>6}  violations")
    for s in res.steps:
        if not s.complete:
            print(f"{s.i:>3} {s.p0:+8.4f} {s.q0:+8.4f}")
            continue
        print(f"{s.i:>3} {s.p0:+8.4f} {s.q0:+8.4f} {s.L:+7.3f} {s.T:6.3f} {s.V_avg:6.3f} "
              f"{s.D1:+6.3f} {s.D2:+6.3f} {s.V_swing:6.3f}  {','.join(s.violations)}")
    verdict = (f"FELL at step {res.fall_step}: {res.fall_reason}" if res.fell else
               f"NUMERICAL FAILURE at step {res.fall_step}: {res.fall_reason}"
               if res.numerical_failure else
               f"INTERRUPTED (Ctrl-C) in step {res.steps[-1].i}: the outputs are of the "
               "partial walk" if res.interrupted else
               f"converged after {_steps(summary['steps_to_converge'])}"
               if summary["steps_to_converge"] is not None else "did not converge")
    print(verdict)
    if wr.push is not None and not res.ended_early:
        print(f"recovered {_steps(summary['steps_to_recover'])} after the push"
              if summary["steps_to_recover"] is not None else "did not recover from the push")
    if wr.push is not None:
        got, full = summary["delivered_impulse_Ns"], summary["push_impulse_Ns"]
        print("push impulse delivered (x, z [N s], pitch [N m s]): "
              + ", ".join(f"{a:+.3g}" for a in got) + " of " + ", ".join(f"{b:+.3g}" for b in full))
    if summary["optimal_fallbacks"]:
        print(f"{summary['optimal_fallbacks']} steps executed the optimal controller's safe "
              "fallback plan (optimal_fallback in steps.json)")


def run_walk(args, profile: dict | None = None) -> int:
    """``pinwalk walk``: see ``pinwalk walk --help``. ``profile``: a dict that gets the
    wall times [s] of the set-up (validation, the robot and plant), the walk and the outputs."""
    t0 = time.perf_counter()
    walker, limits = walker_limits(args)
    check_viz(args.viz, args.realtime_factor, args.fps, args.zmq_url)
    check_sim_param_items(getattr(args, "sim", "project"), getattr(args, "sim_param", None))
    spec = WalkSpec(plant=args.plant, stabilizer=args.stabilizer, steps=args.steps, x0=args.x0,
                    xd0=args.xd0, push_ratio=args.push, push_step=args.push_step,
                    push_t_s=args.push_t, replan=args.replan, dt=args.dt, walker=walker,
                    limits=limits,
                    robot=getattr(args, "robot", "seven_link"),
                    clock=getattr(args, "clock", "printed"),
                    sim=getattr(args, "sim", "project"),
                    sim_params=params_from_options(SimParams, getattr(args, "sim_param", None),
                                                   "--sim-param"),
                    mujoco_params=params_from_options(
                        MujocoParams, getattr(args, "mujoco_param", None), "--mujoco-param"),
                    armature=getattr(args, "armature", None),
                    **controller_overrides(getattr(args, "wbc_param", None),
                                           getattr(args, "plant_param", None)))
    spec.validate()  # before touching the disk
    out = _out_dir(args)
    _begin(out)
    info = sys.stderr if args.json else sys.stdout
    wr, files, write_s, view = walk_and_write(
        spec, out, viz=args.viz, zmq_url=args.zmq_url, realtime_factor=args.realtime_factor,
        fps=args.fps, info=info, signal_sink=out / SIGNAL_SINK)
    summary = wr.summary
    if profile is not None:
        profile["setup_s"] = time.perf_counter() - t0 - wr.walk_s - write_s
        profile["walk_s"], profile["outputs_s"] = wr.walk_s, write_s
    if args.json:
        print_json({"summary": summary, "steps": wr.result.step_table(), "files": files})
    else:
        _table(wr)
    if wr.push is not None and spec.plant == "robot":
        print(f"push: Table 3-2 impulses x {wr.plant.M / PUSH_REFERENCE_MASS_KG:.3g} "
              f"(robot mass {wr.plant.M:.1f} kg / {PUSH_REFERENCE_MASS_KG:g} kg)", file=info)
    sim_s = summary["timing"]["simulated_s"] if wr.result.signals else math.nan
    print(f"walked {sim_s:.2f} s simulated in {wr.walk_s:.2f} s wall; outputs written in "
          f"{write_s:.2f} s to {out}/", file=info)
    if view is not None:
        print(view.report(), file=info)
    if "replay" in files:
        print(f"replay: {files['replay']}  (open in a browser, works offline)", file=info)
    plots_ = [v for k, v in files.items() if v.endswith(".png")]
    print(f"plots:  {', '.join(plots_)}", file=info)
    print(f"data:   {files['summary']}, {files['steps']}, {files.get('log', '-')}", file=info)
    if view is not None:
        close_live_view(view, info)
    return 0
