"""One walk, end to end: build plant + stabilizer, walk, write the run directory.

The ``pinwalk walk`` command and the ``scripts/`` are thin over three functions:

* :func:`prepare` — a :class:`WalkSpec` (names and numbers, validated; bad input raises
  :class:`~pinwalk.errors.ParameterError` naming the value and the allowed range or names)
  becomes a plant, a stabilizer, the initial state and the push;
* :func:`run` — :func:`pinwalk.gait.walk` on them, timed, as a :class:`WalkRun`;
* :func:`write_run` — the run directory (DESIGN §6): ``summary.json``, ``steps.json``,
  ``log.npz`` (every logged signal), the PNG plots and ``replay.html`` (Meshcat, offline).
  Every file is written to a temporary name and renamed, so a file present is complete.

The push on the robot: the Table 3-2 impulses (10 N·s, −10 N·s, −10 N·m·s) are for the thesis's
50 kg torso model; on the robot they are scaled by ``robot mass / 50 kg`` so that a ratio means
the same velocity change of the CoM (:data:`PUSH_REFERENCE_MASS_KG`).
"""

from __future__ import annotations

import io
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pinwalk.arguments import walker_limits
from pinwalk.errors import ParameterError, check_choice, check_range
from pinwalk.gait import WalkResult, walk
from pinwalk.multibody.catalogue import ROBOTS, cycle_for, limits_for, walker_for
from pinwalk.multibody.model import ACTUATED_JOINTS, CONTACT_POINTS, load_robot
from pinwalk.output.files import atomic_bytes, ensure_out_dir, print_json, write_json
from pinwalk.params import Cycle, Limits, PushSpec, WalkerParams
from pinwalk.plants import PLANTS, make_plant
from pinwalk.plants.base import InitialState, Plant
from pinwalk.stabilizers import REPLAN_MODES, STABILIZERS, make_stabilizer
from pinwalk.studies.scenarios import BENCHMARK_XD0, benchmark_initial_state, cycle_initial_state

__all__ = ["PUSH_REFERENCE_MASS_KG", "ROBOT_STANDING", "VIZ_MODES", "WalkSpec", "WalkRun",
           "prepare", "run",
           "write_run", "replay_frames", "default_out_dir", "run_walk", "play_live"]

#: the robot's default start: standing in double support, feet ±0.15 m about the CoM, at rest
#: (the thesis's walking starts (Table 3-1) are for point masses; the robot starts from rest)
ROBOT_STANDING = InitialState(x0=0.0, xd0=0.0, z_swing=0.15, z_stance=-0.15)
#: mass of the thesis's Ch. 3 torso model, for which Table 3-2's impulses are given [kg]
PUSH_REFERENCE_MASS_KG = 50.0
VIZ_MODES = ("html", "live", "none")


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
        replan: touchdown | continuous (the optimal controller defaults to continuous).
        dt: tick [s], 1e-4…1e-2.
        walker, limits: thesis Table 3-1 parameters (point-mass plants; the seven-link robot
            uses them too).
        robot: for ``plant="robot"``, a :data:`pinwalk.multibody.catalogue.ROBOTS` name. Robots other than
            the seven-link one walk their own Froude-scaled cycle, CoM height and limits
            (:func:`pinwalk.multibody.catalogue.walker_for`, ``cycle_for``, ``limits_for``).
    """

    plant: str = "swm"
    stabilizer: str = "s4"
    steps: int = 20
    x0: float | None = None
    xd0: float | None = None
    push_ratio: float = 0.0
    push_step: int = 7
    replan: str | None = None
    dt: float = 1e-3
    walker: WalkerParams = field(default_factory=WalkerParams)
    limits: Limits = field(default_factory=Limits)
    robot: str = "seven_link"

    def validate(self) -> None:
        """Check names and numbers without building anything (cheap, before any output)."""
        check_choice("robot", self.robot, ROBOTS)
        check_choice("plant", self.plant, PLANTS)
        check_choice("stabilizer", self.stabilizer, STABILIZERS)
        if self.replan is not None:
            check_choice("--replan", self.replan, REPLAN_MODES)
        check_range("--steps", self.steps, 1, 10000)
        check_range("--dt", self.dt, 1e-4, 1e-2, unit="s")
        check_range("push ratio --push", self.push_ratio, 0.0, 1e3)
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


@dataclass
class WalkRun:
    """A finished walk with what produced it (for writing and replaying)."""

    spec: WalkSpec
    result: WalkResult
    plant: Plant
    init: InitialState
    push: PushSpec | None
    walk_s: float

    @property
    def summary(self) -> dict:
        s = self.result.summary()
        sig = self.result.signals
        s["initial_state"] = {"x0": self.init.x0, "xd0": self.init.xd0,
                              "z_swing": self.init.z_swing, "z_stance": self.init.z_stance}
        s["replan"] = self.spec.replan_mode
        s["timing"] = {"walk_wall_s": round(self.walk_s, 4),
                       "simulated_s": float(sig["t"][-1]) if sig else None,
                       "dt_s": self.spec.dt}
        if self.push is not None and self.spec.plant == "robot":
            s["push_scaled_by_mass"] = {"robot_mass_kg": self.plant.M,
                                        "reference_mass_kg": PUSH_REFERENCE_MASS_KG}
        if "qp_solve_us" in sig:
            us = np.asarray(sig["qp_solve_us"], dtype=float)
            s["qp"] = {"solve_us_median": float(np.median(us)),
                       "solve_us_max": float(np.max(us)),
                       "fallback_ticks": int(np.sum(sig["qp_fallback"]))}
        return s


def default_out_dir(plant: str, stabilizer: str) -> Path:
    return Path("runs") / f"walk-{plant}-{stabilizer}"


def _push(spec: WalkSpec, plant: Plant) -> PushSpec | None:
    if not spec.push_ratio:
        return None
    if spec.plant == "robot":
        k = plant.M / PUSH_REFERENCE_MASS_KG
        return PushSpec(ratio=spec.push_ratio, step=spec.push_step, impulse_x_Ns=10.0 * k,
                        impulse_z_Ns=-10.0 * k, impulse_pitch_Nms=-10.0 * k)
    return PushSpec(ratio=spec.push_ratio, step=spec.push_step)


def prepare(spec: WalkSpec, robot=None):
    """(plant, stabilizer, initial state, push) of ``spec``; raises ParameterError.

    ``robot``: an already loaded :class:`~pinwalk.multibody.model.Robot` of ``spec.robot`` to
    build the robot plant on (studies that walk many cases load it once per process)."""
    spec.validate()
    walker, limits, cycle = spec.walker, spec.limits, Cycle()
    plant_kw = {}
    if spec.plant == "robot" and spec.robot != "seven_link":
        robot = robot or load_robot(spec.robot)
        walker, limits, cycle = walker_for(robot), limits_for(robot), cycle_for(robot)
    if spec.plant == "robot" and robot is not None:
        plant_kw["robot"] = robot
    stab = make_stabilizer(spec.stabilizer, cycle=cycle, walker=walker, limits=limits,
                           replan=spec.replan_mode)
    plant = make_plant(spec.plant, walker=walker, dt=spec.dt, **plant_kw)
    x0 = -0.1 if spec.x0 is None else spec.x0
    if spec.plant == "robot" and spec.x0 is None and spec.xd0 is None:
        d = ROBOT_STANDING.z_swing * cycle.L_c / Cycle().L_c  # ±0.3 L_c: ±0.15 m at L_c = 0.5
        init = InitialState(x0=0.0, xd0=0.0, z_swing=d, z_stance=-d)
    elif spec.stabilizer in BENCHMARK_XD0 or spec.xd0 is not None:
        init = benchmark_initial_state(spec.stabilizer, physical=spec.plant == "torso",
                                       xd0=spec.xd0, x0=x0)
    else:
        init = cycle_initial_state(stab.p_c, stab.q_c, stab.L_c, stab.omega)
    return plant, stab, init, _push(spec, plant)


def run(spec: WalkSpec, *, progress: bool = True) -> WalkRun:
    """Walk ``spec`` (a progress bar on stderr for runs longer than a second)."""
    plant, stab, init, push = prepare(spec)
    t0 = time.perf_counter()
    res = walk(plant, stab, init, spec.steps, push, progress=progress)
    return WalkRun(spec, res, plant, init, push, time.perf_counter() - t0)


# ---------------------------------------------------------------------------------- writing
def replay_frames(wr: WalkRun):
    """The :class:`~pinwalk.output.viewer.ReplayFrames` of a run (point mass or robot)."""
    # lazy: matplotlib / meshcat only when outputs are written
    from pinwalk.output.viewer import ReplayFrames

    res = wr.result
    if wr.spec.plant != "robot":
        return ReplayFrames.from_walk(res, z0=wr.init.z_swing)
    s = res.signals
    q_sig = np.asarray(s["q"], dtype=float)
    z_i = np.asarray(s["z_i"], dtype=float)
    com = np.column_stack([s["x"], np.zeros(len(s["x"])), s["y"]])
    taken = [wr.init.z_swing] + [r.z_i for r in res.steps]
    taken_t = [0.0] + [r.t_start_s for r in res.steps]
    last = res.steps[-1]
    if last.complete:  # the final landing
        taken.append(last.z_i + last.L)
        taken_t.append(float(s["t"][-1]))
    planned = [r.z_i + r.info["L_plan"] for r in res.steps if "L_plan" in r.info]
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
        dcm=z_i + q_sig, footsteps_planned=planned, footsteps_taken=taken,
        push_force=push_force, push_point=push_point, footsteps_taken_t=taken_t,
        label=f"robot / {res.stabilizer}")


def write_run(wr: WalkRun, out: str | Path, *, replay: bool = True) -> dict[str, str]:
    """Write the run directory ``out`` (created if missing); returns {kind: path}."""
    # lazy: matplotlib / meshcat only when outputs are written
    from pinwalk.output import plots

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res, lim = wr.result, wr.spec.limits
    files: dict[str, str] = {}
    steps = [dict(row, info=r.info) for row, r in zip(res.step_table(), res.steps, strict=True)]
    files["steps"] = str(write_json(out / "steps.json", steps))
    if res.signals:
        buf = io.BytesIO()
        np.savez_compressed(buf, **res.signals)
        files["log"] = str(atomic_bytes(out / "log.npz", buf.getvalue()))
    title = f"{res.plant} / {res.stabilizer}"
    files["phase_plane"] = str(plots.save(plots.walk_phase_plane(res, title),
                                          out / "phase_plane.png"))
    if res.completed_steps:
        files["discrete"] = str(plots.save(plots.walk_discrete(res, lim), out / "discrete.png"))
    if res.signals:
        files["continuous"] = str(plots.save(plots.walk_continuous(res),
                                             out / "continuous.png"))
    if wr.spec.plant == "robot" and res.signals:
        robot = wr.plant.robot
        files["torques"] = str(plots.save(
            plots.robot_torques(res, ACTUATED_JOINTS, getattr(robot, "tau_max", None)),
            out / "torques.png"))
        files["contact_forces"] = str(plots.save(plots.robot_contact_forces(res, CONTACT_POINTS),
                                                 out / "contact_forces.png"))
        files["momentum"] = str(plots.save(plots.robot_momentum(res), out / "momentum.png"))
    if replay and res.signals:
        # lazy: matplotlib / meshcat only when outputs are written
        from pinwalk.output.viewer import write_replay_html

        files["replay"] = str(write_replay_html(out / "replay.html", replay_frames(wr)))
    summary = wr.summary
    summary["files"] = dict(files, summary=str(out / "summary.json"))
    files["summary"] = str(write_json(out / "summary.json", summary))
    return files


def play_live(frames, zmq_url: str | None = None, *, wait: bool = True,
              out=sys.stderr) -> bool:
    """Play ``frames`` in real time on a (started or attached) Meshcat server.

    Returns False, after one line on ``out``, if no viewer is available.
    """
    # lazy: matplotlib / meshcat only when outputs are written
    from pinwalk.output.viewer import DEFAULT_FPS, LiveViewer, ViewerUnavailable

    try:
        viewer = LiveViewer(zmq_url)
    except ViewerUnavailable as e:
        print(f"live viewer unavailable ({e}); the HTML replay is written instead", file=out)
        return False
    try:
        print(f"Meshcat viewer: {viewer.url}  (playing the run in real time)", file=out)
        t = np.asarray(frames.t)
        for tk in np.arange(t[0], t[-1], 1.0 / DEFAULT_FPS):
            k = min(int(np.searchsorted(t, tk)), len(t) - 1)
            viewer.show(frames, k)
            time.sleep(1.0 / DEFAULT_FPS)
        if wait and zmq_url is None and sys.stdin.isatty():
            input("press Enter to stop the Meshcat server ")
    except ViewerUnavailable as e:
        print(f"live viewer stopped: {e}", file=out)
        return False
    finally:
        viewer.close()
    return True


# ---------------------------------------------------------------------------------- CLI
def _table(wr: WalkRun) -> None:
    res = wr.result
    summary = res.summary()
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
               f"converged after {summary['steps_to_converge']} steps"
               if summary["steps_to_converge"] is not None else "did not converge")
    print(verdict)
    if wr.push is not None and not res.fell:
        print(f"recovered {summary['steps_to_recover']} steps after the push"
              if summary["steps_to_recover"] is not None else "did not recover from the push")


def run_walk(args) -> int:
    """``pinwalk walk``: see ``pinwalk walk --help``."""
    walker, limits = walker_limits(args)
    if args.viz not in VIZ_MODES:
        raise ParameterError(f"unknown --viz {args.viz!r}; available: {', '.join(VIZ_MODES)}")
    spec = WalkSpec(plant=args.plant, stabilizer=args.stabilizer, steps=args.steps, x0=args.x0,
                    xd0=args.xd0, push_ratio=args.push, push_step=args.push_step,
                    replan=args.replan, dt=args.dt, walker=walker, limits=limits,
                    robot=getattr(args, "robot", "seven_link"))
    spec.validate()  # before touching the disk
    if args.out is None:
        out = default_out_dir(args.plant, args.stabilizer)
        if not args.force and out.exists() and any(out.iterdir()):
            base, n = out, 2
            while out.exists() and any(out.iterdir()):
                out, n = base.with_name(f"{base.name}-{n}"), n + 1
            print(f"{base} is taken (use --force to overwrite it); writing to {out}",
                  file=sys.stderr)
        out = ensure_out_dir(str(out), True)
    else:
        out = ensure_out_dir(args.out, args.force)
    wr = run(spec, progress=True)
    t0 = time.perf_counter()
    files = write_run(wr, out, replay=args.viz != "none")
    write_s = time.perf_counter() - t0
    info = sys.stderr if args.json else sys.stdout
    if args.json:
        print_json({"summary": wr.summary, "steps": wr.result.step_table(), "files": files})
    else:
        _table(wr)
    if wr.push is not None and spec.plant == "robot":
        print(f"push: Table 3-2 impulses x {wr.plant.M / PUSH_REFERENCE_MASS_KG:.3g} "
              f"(robot mass {wr.plant.M:.1f} kg / {PUSH_REFERENCE_MASS_KG:g} kg)", file=info)
    sim_s = float(wr.result.signals["t"][-1]) if wr.result.signals else math.nan
    print(f"walked {sim_s:.2f} s simulated in {wr.walk_s:.2f} s wall; outputs written in "
          f"{write_s:.2f} s to {out}/", file=info)
    if "replay" in files:
        print(f"replay: {files['replay']}  (open in a browser, works offline)", file=info)
    plots_ = [v for k, v in files.items() if v.endswith(".png")]
    print(f"plots:  {', '.join(plots_)}", file=info)
    print(f"data:   {files['summary']}, {files['steps']}, {files.get('log', '-')}", file=info)
    if args.viz == "live" and wr.result.signals:
        play_live(replay_frames(wr), args.zmq_url, out=info)
    return 0
