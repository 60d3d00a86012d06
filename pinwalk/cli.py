"""``pinwalk`` command line: a thin layer over the library.

Every command prints a human-readable table by default and only JSON on stdout with ``--json``.
Bad input (a non-physical number, an unknown name, an infeasible cycle) is one line on stderr
and exit status 2 — never a traceback.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence

from pinwalk.arguments import USER_ERRORS, Parser, add_viz_args, add_walker_args, walker_limits
from pinwalk.errors import CliError, check_choice, check_range
from pinwalk.lipm.cycles import describe_cycle
from pinwalk.multibody.catalogue import robot_names
from pinwalk.output.files import check_out_file, ensure_out_dir, print_json
from pinwalk.plants import PLANTS
from pinwalk.stabilizers import STABILIZERS
from pinwalk.studies.sweep import Grid

_T_CLI_LOADED = time.perf_counter()  # (``walk --profile``: the end of the CLI's imports)

__all__ = ["main", "build_parser"]


# -- commands ---------------------------------------------------------------------------------
def cmd_cycles(args) -> int:
    walker, limits = walker_limits(args)
    rep = describe_cycle(args.L, args.T, walker, limits)
    if args.json:
        print_json(rep.as_dict())
        return 0
    print(f"simple {rep.direction} cycle (thesis (2-23)), omega = {rep.omega:.6f} 1/s")
    print(f"  p_c = {rep.p_c:+.6f} m    q_c = {rep.q_c:+.6f} m")
    print(f"  L_c = {rep.L_c:+.6f} m    T_c = {rep.T_c:.6f} s    V_c = {rep.V_c:+.6f} m/s")
    print(f"  step-map eigenvalues (saddle, (2-32)/(2-33)): {rep.eigenvalues[0]:.6f}, "
          f"{rep.eigenvalues[1]:.6f}")
    lm = rep.limits
    print(f"  |L_c| = {lm['L_max']['value_m']:.4g} m of L_max = {lm['L_max']['limit_m']:.4g} m "
          f"(margin {100 * lm['L_max']['margin']:.1f} %)")
    print(f"  T_c = {lm['T_min']['value_s']:.4g} s above T_min = {lm['T_min']['limit_s']:.4g} s "
          f"(margin {100 * lm['T_min']['margin']:.1f} %)")
    print(f"  nearest limit: {rep.binding}")
    return 0


def cmd_phase_plane(args) -> int:
    from pinwalk.output import plots  # lazy: matplotlib only for the commands that draw

    walker, limits = walker_limits(args)
    cycles = [(L, T) for L, T in zip(args.L, args.T, strict=False)] if args.L else None
    if args.L and len(args.L) != len(args.T):
        raise CliError(f"--L given {len(args.L)} times but --T {len(args.T)} times; give one "
                       "--T per --L")
    for L, T in cycles or ():
        describe_cycle(L, T, walker, limits)
    check_out_file(args.out)
    out = plots.save(plots.phase_plane(cycles, walker, limits), args.out)
    if args.json:
        print_json({"figure": str(out)})
    else:
        print(f"phase plane written to {out}")
    return 0


def _process_age_s() -> float | None:
    """Seconds since this process started (Linux ``/proc``, 10 ms resolution), else None."""
    try:
        with open("/proc/self/stat", encoding="ascii") as f:
            start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])  # field 22, starttime
        with open("/proc/uptime", encoding="ascii") as f:
            uptime = float(f.read().split()[0])
        return uptime - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, AttributeError):  # pragma: no cover - not Linux
        return None


def cmd_walk(args) -> int:
    t_import = time.perf_counter()
    from pinwalk.studies.runner import run_walk  # lazy: Pinocchio, matplotlib only for walk

    prof: dict[str, float] | None = {} if args.profile else None
    if prof is not None:
        t_load = sys.modules["pinwalk"]._T_LOAD[1]  # (the package, loaded before this module)
        # imports: pinwalk, pinwalk.cli and the walk's modules (runner: NumPy, Pinocchio, ...)
        prof["imports_s"] = (_T_CLI_LOADED - t_load) + (time.perf_counter() - t_import)
        prof["parser_s"] = t_import - _T_CLI_LOADED
        age = _process_age_s()
        prof["startup_s"] = (age - (time.perf_counter() - t_load)) if age is not None \
            else math.nan
    rc = run_walk(args, profile=prof)
    if prof is not None:
        age = _process_age_s()
        prof["total_s"] = age if age is not None else math.nan
        prof["other_s"] = prof["total_s"] - sum(prof[k] for k in (
            "startup_s", "imports_s", "parser_s", "setup_s", "walk_s", "outputs_s"))
        t = os.times()  # CPU time (this process and its figure workers): load-independent
        prof["cpu_s"] = t.user + t.system + t.children_user + t.children_system
        keys = ("startup_s", "imports_s", "parser_s", "setup_s", "walk_s", "outputs_s",
                "other_s", "total_s", "cpu_s")
        line = " · ".join(f"{k[:-2]} {prof[k]:.2f} s" for k in keys)
        print(f"profile (wall time; cpu: CPU time of this process and its figure workers) | "
              f"{line}", file=sys.stderr)
    return rc


def cmd_reproduce(args) -> int:
    # lazy: the study and matplotlib load only for its command
    from pinwalk.studies.reproduce import ReproduceConfig, markdown, reproduce

    check_choice("--clock", args.clock, ("both", "printed", "step"))
    check_range("--workers", args.workers, 1, 64)
    clocks = ("printed", "step") if args.clock == "both" else (args.clock,)
    cfg = ReproduceConfig(clocks=clocks, workers=args.workers, figures=not args.no_figures)
    out = ensure_out_dir(args.out, args.force)
    rep = reproduce(cfg, out=out, progress=not args.json)
    if args.json:
        print_json(rep)
        return 0
    print(markdown(rep))
    if out is not None:
        print(f"report written to {out / 'report.md'} (JSON: {out / 'report.json'})",
              file=sys.stderr)
    return 0


def cmd_bench(args) -> int:
    from pinwalk.studies.bench import run_bench  # lazy: Pinocchio only for bench

    res = run_bench(quick=args.quick, sim=args.sim)
    if args.json:
        print_json(res)
    else:
        for k, v in res.items():
            print(f"{k}: {v}")
    return 0


def cmd_sweep(args) -> int:
    from pinwalk.studies.sweep import cmd_sweep  # lazy: matplotlib only for sweep

    return cmd_sweep(args)


def cmd_compare(args) -> int:
    from pinwalk.studies.compare import cmd_compare  # lazy: keeps Pinocchio off light commands

    return cmd_compare(args)


def _add_sim(p, both: bool = False, params: bool = False) -> None:
    """The ``--sim`` option: which simulator integrates the multibody robot; with ``params``
    also ``--sim-param`` and ``--mujoco-param`` (their parameters)."""
    p.add_argument("--sim", default="project",
                   help="simulator of the robot: project (default: the project's exact "
                        "contact simulator) | mujoco (MuJoCo, pinwalk.multibody.mujoco_sim; "
                        "needs the mujoco extra)" + (" | both (the same walks in each, side by "
                                                     "side)" if both else ""))
    if not params:
        return
    p.add_argument("--sim-param", dest="sim_param", action="append", metavar="NAME=VALUE",
                   help="a SimParams field of the robot's simulator, either one (repeat): "
                        "e.g. position_limits=false, fall_pelvis_height_m=0.4, mu=0.7; with "
                        "MuJoCo the project solver's own settings (contact_gap_m, baumgarte, "
                        "regularization, max_mode_solves, max_iterations, tolerance, kernel), "
                        "velocity_limits=true and governor_effort_cap=true are refused (MuJoCo "
                        "runs without the speed rows)")
    p.add_argument("--mujoco-param", dest="mujoco_param", action="append",
                   metavar="NAME=VALUE",
                   help="a MujocoParams field (repeat; --sim mujoco or both): e.g. "
                        "solref=0.002,3, substeps=2, cone=pyramidal, impratio=1")


def _add_controller_params(p) -> None:
    """``--wbc-param`` and ``--plant-param``: fields of the robot's whole-body QP and gait
    execution set over its description's."""
    p.add_argument("--wbc-param", dest="wbc_param", action="append", metavar="NAME=VALUE",
                   help="a WbcParams field of the robot's whole-body QP, over the robot "
                        "description's (repeat): e.g. w_torso=3, w_ang=200, kp_swing=900")
    p.add_argument("--plant-param", dest="plant_param", action="append", metavar="NAME=VALUE",
                   help="a RobotPlantParams field of the robot's gait execution, over the "
                        "robot description's (repeat): e.g. kd_angular=10, ds_s=0.05, "
                        "landing_lead_s=0.02")


def _add_armature(p) -> None:
    """The ``--armature`` / ``--no-armature`` switch: the robot model with (default) or
    without its actuators' rotor inertia."""
    p.add_argument("--armature", action=argparse.BooleanOptionalAction, default=None,
                   help="robot model with the leg actuators' reflected rotor inertia (Talos's, "
                        "talos.srdf: 0.1 kg m^2 per joint; default on for --plant robot); "
                        "--no-armature: the URDF's rigid bodies alone")


def _add_compare(sub) -> None:
    """Register ``pinwalk compare``."""
    p = sub.add_parser(
        "compare", help="multibody robot vs point-mass models, step by step",
        description="Same stabilizer, same start on the SWM, the torso walker and a multibody "
                    "robot (--robot, default the seven-link one): step-to-step error vs (2-19) "
                    "[m], convergence steps, push tolerance (--push), the Principal Equation "
                    "(2-2) residual [m] and the momentum-rate tracking RMS [N]. A fall is "
                    "reported, not an error.")
    p.add_argument("--robot", default="seven_link",
                   help="robot of the registry: " + " | ".join(robot_names())
                        + " (default seven_link); its gait is the thesis's Froude-scaled to "
                          "its CoM height, pushes are scaled by its mass / 50 kg")
    p.add_argument("--stabilizer", default="s2,s4,optimal",
                   help="comma list of stabilizers for the convergence/push comparisons "
                        f"({', '.join(STABILIZERS)}; default s2,s4,optimal)")
    _add_sim(p, both=True, params=True)
    _add_controller_params(p)
    _add_armature(p)
    p.add_argument("--steps", type=int, default=20, help="steps per walk (default 20)")
    p.add_argument("--perturb-xd", dest="perturb_xd", type=float, default=0.10,
                   help="perturbed start: cycle start + this CoM velocity [m/s] (default 0.1)")
    p.add_argument("--push", action="store_true",
                   help="also scan for the max tolerated push ratio (slow: minutes)")
    p.add_argument("--out", default=None, help="directory for compare.json and the figure")
    p.add_argument("--force", action="store_true", help="write into an existing --out")
    p.add_argument("--json", action="store_true", help="print only JSON on stdout")
    p.set_defaults(func=cmd_compare)


def _add_sweep(subparsers) -> None:
    """Register ``pinwalk sweep``."""

    p = subparsers.add_parser(
        "sweep", help="push-recovery maps (impulse x push time)",
        description="Push-recovery maps: for each stabilizer, a grid of horizontal push "
                    "impulses [N s] x push start times in the push step [s]; each case is a "
                    "walk judged recovered or not. Point-mass SWM sweeps are vectorised; the "
                    "walks of other plants run on Dask distributed (a local cluster, or "
                    "--scheduler). Results are resumable (JSONL per plant/stabilizer in --out, "
                    "appended as tasks finish); heat maps (PNG) and summary.json are written.")
    p.add_argument("--plant", default="swm",
                   help=f"plant: {' | '.join(PLANTS)} (default swm)")
    p.add_argument("--stabilizer", default="s1,s2,s3,s4",
                   help=f"comma list of {', '.join(STABILIZERS)}, or all (default s1,s2,s3,s4)")
    _add_sim(p)
    _add_controller_params(p)
    _add_armature(p)
    p.add_argument("--grid", default=str(Grid()),
                   help="IMPULSE_MIN:IMPULSE_MAX:N,T_MIN:T_MAX:M — impulses [N s] (signed, "
                        "> 0 forward) and push start times in the step [s], both inclusive "
                        f"(default {Grid()}; write --grid=... when IMPULSE_MIN is negative)")
    p.add_argument("--steps", type=int, default=20, help="steps per walk (default 20)")
    p.add_argument("--push-step", dest="push_step", type=int, default=7,
                   help="step index of the push, < --steps (default 7, thesis)")
    p.add_argument("--duration", type=float, default=0.05,
                   help="push pulse duration [s] (default 0.05, thesis)")
    p.add_argument("--init", default="cycle", help="start state: cycle (on the desired cycle, "
                   "default) | benchmark (Table 3-1/3-2 start)")
    p.add_argument("--replan", default="touchdown", help="touchdown (default) | continuous")
    p.add_argument("--engine", default="auto",
                   help="auto (default: vectorised where possible, else dask) | vector | dask "
                        "(every case a walk, on Dask distributed) | serial (every walk in this "
                        "process, no Dask)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local Dask cluster, 1..1024 (default: this "
                        "machine's cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask cluster: its scheduler's tcp://HOST:PORT "
                        "(default $DASK_SCHEDULER_ADDRESS, else a local cluster; 'local' "
                        "forces one). Workers need the same pinwalk installed; start them "
                        "with `dask worker ADDRESS --nthreads 1`")
    p.add_argument("--batch", type=int, default=None,
                   help="cases per Dask task (default: adaptive, about 1 s of walking per "
                        "task)")
    p.add_argument("--out", default="runs/sweep", help="output directory (default runs/sweep)")
    p.add_argument("--force", action="store_true",
                   help="discard stored results whose parameters differ (default: refuse)")
    p.add_argument("--json", action="store_true", help="print only JSON on stdout")
    p.set_defaults(func=cmd_sweep)


# -- parser -----------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    ap = Parser(
        prog="pinwalk",
        description="Momentum-based stability control of walking bipeds "
                    "(Ghobadi Shahreza 2012) on point-mass models and a multibody robot.")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("cycles", help="a simple motion cycle (2-23) and its limits",
                       description="Compute the simple cycle (p_c, q_c) of step length L and "
                                   "duration T, thesis (2-23), and check (2-25)-(2-27).")
    p.add_argument("--L", type=float, default=0.5, help="step length L_c [m] (default 0.5)")
    p.add_argument("--T", type=float, default=0.4, help="step duration T_c [s] (default 0.4)")
    add_walker_args(p)
    p.add_argument("--json", action="store_true", help="print only JSON on stdout")
    p.set_defaults(func=cmd_cycles)

    p = sub.add_parser("phase-plane", help="draw the SWM phase plane (Figs. 2-6, 2-11, 2-12)",
                       description="Phase plane p-q: in-step hyperbolas, touchdown transfer "
                                   "lines, the cycles, the admissible-cycle region.")
    p.add_argument("--out", default="phase_plane.png", help="output PNG file")
    p.add_argument("--L", type=float, action="append", help="cycle step length [m] (repeat)")
    p.add_argument("--T", type=float, action="append", help="cycle step duration [s] (repeat)")
    add_walker_args(p)
    p.add_argument("--json", action="store_true", help="print only JSON on stdout")
    p.set_defaults(func=cmd_phase_plane)

    p = sub.add_parser(
        "walk", help="walk a plant under a stabilizer; writes a run directory with a replay",
        description="Walk a plant under a step-level stabilizer from its thesis benchmark start "
                    "(Table 3-1/3-2; the robot starts standing, feet at -0.15 and +0.15 m), "
                    "print the per-step table (p_{i,0}, q_{i,0} [m], L_i [m], "
                    "T_i [s], V [m/s], D_1, D_2 [m]) and write the run directory: summary.json, "
                    "steps.json, log.npz (every signal), PNG plots and replay.html (Meshcat, "
                    "opens offline). Deterministic: there is no randomness, hence no --seed.")
    p.add_argument("--plant", default="robot",
                   help=f"plant: {' | '.join(PLANTS)} (default robot: the full-body walk)")
    p.add_argument("--robot", default="seven_link",
                   help="for --plant robot: seven_link (default) | talos (example-robot-data, "
                        "upper body locked, sagittal) | talos_legs; a robot other than the "
                        "seven-link one walks its own Froude-scaled cycle")
    p.add_argument("--stabilizer", default="s4",
                   help=f"stabilizer: {' | '.join(STABILIZERS)} (default s4)")
    _add_sim(p, params=True)
    _add_controller_params(p)
    _add_armature(p)
    p.add_argument("--steps", type=int, default=20,
                   help="number of steps, 1..10000 (default 20)")
    p.add_argument("--x0", type=float, default=None,
                   help="initial CoM position x_0 [m], -1..1 (default -0.1, Table 3-1; robot: "
                        "the standing start)")
    p.add_argument("--xd0", type=float, default=None,
                   help="initial CoM velocity [m/s], -5..5 (default: the stabilizer's "
                        "Table 3-2 value)")
    p.add_argument("--push", type=float, default=0.0, metavar="RATIO",
                   help="push as a multiple of the Table 3-2 benchmark impulse (10 N s forward, "
                        "-10 N s vertical, -10 N m s pitch, for 0.05 s of time from 0.15 s "
                        "after the push step starts, across a touchdown if the step ends "
                        "first), 0..1000 (default 0 = no push). On the robot plant the impulses "
                        "are scaled by robot mass / 50 kg (the thesis's torso model mass)")
    p.add_argument("--push-step", type=int, default=7, metavar="K",
                   help="step in which the push acts, 1..--steps (default 7, thesis)")
    p.add_argument("--push-t", dest="push_t", type=float, default=0.15, metavar="SECONDS",
                   help="push start after the push step starts [s], 0..100 (default 0.15, "
                        "Table 3-2)")
    p.add_argument("--replan", default=None,
                   help="touchdown | continuous (default: touchdown; continuous for optimal)")
    p.add_argument("--dt", type=float, default=1e-3,
                   help="tick [s], 1e-4..1e-2 (default 0.001)")
    p.add_argument("--clock", default="printed",
                   help="clock of the Table 3-2 height/angular-momentum references (torso, cwm; "
                        "the robot tracks the SWM references, alike on both): printed "
                        "(default; period T_c on the local step time, as Table 3-2 writes it) "
                        "| step (period = the planned step time T_i), spec ch3 A9")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="run directory; refused if it exists and is not empty, unless --force "
                        "(default runs/walk-<plant>-<stabilizer>; if that is taken, the next "
                        "free -2, -3, ... — an earlier run is never overwritten without --force)")
    p.add_argument("--force", action="store_true",
                   help="write into an existing non-empty --out (its files are replaced)")
    add_viz_args(p)
    p.add_argument("--json", action="store_true",
                   help="print only JSON on stdout (file locations go to stderr)")
    p.add_argument("--profile", action="store_true",
                   help="print where the command's wall time went, on stderr: start-up, "
                        "imports, parser, set-up (robot, plant), walk, outputs, other, "
                        "total [s]")
    add_walker_args(p)
    p.set_defaults(func=cmd_walk)

    p = sub.add_parser("reproduce", help="the thesis push benchmark beside the thesis's numbers",
                       description="Reproduce Table 3-2 / Ch. 4 scenarios on the torso walker "
                                   "on both reference clocks (printed: period T_c as Table 3-2 "
                                   "writes it; step: period T_i): for S1-S4 and the optimal "
                                   "controller (once per step, the thesis's mode, and online) "
                                   "a push scan over ratios 0..3 in 0.05 (max tolerated push = "
                                   "largest ratio up to which every ratio is recovered, with "
                                   "the pass/fail pattern), steps to converge and recover, "
                                   "constraint violations, delivered impulse [N s], "
                                   "safe-fallback plans; which clock reproduces which claim. "
                                   "Writes report.md, report.json and figures.")
    p.add_argument("--out", default="runs/reproduce", help="output directory "
                   "(default runs/reproduce; refused if it exists, unless --force)")
    p.add_argument("--force", action="store_true", help="write into an existing --out")
    p.add_argument("--clock", default="both",
                   help="reference clock(s): both (default) | printed | step")
    p.add_argument("--workers", type=int, default=2,
                   help="processes for the walks, 1..64 (default 2)")
    p.add_argument("--no-figures", dest="no_figures", action="store_true",
                   help="skip the PNG figures (the report and JSON only)")
    p.add_argument("--json", action="store_true", help="print only JSON on stdout")
    p.set_defaults(func=cmd_reproduce)

    _add_sweep(sub)
    _add_compare(sub)

    p = sub.add_parser("bench", help="benchmarks (JSON)",
                       description="Time the hot paths: the vectorised step-to-step map over "
                                   "10^6 states, and more as the project grows. Times are "
                                   "wall-clock seconds [s]; rates are per second [1/s].")
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.add_argument("--sim", default="project",
                   help="simulator of the control-loop walks: project (default) | mujoco (also "
                        "times the project's simulator step on the same walk, for the ratio)")
    p.add_argument("--json", action="store_true", help="print only JSON on stdout")
    p.set_defaults(func=cmd_bench)
    for sp in sub.choices.values():
        sp.set_defaults(_parser=sp)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    ap = build_parser()
    args, extra = ap.parse_known_args(argv)
    if extra:  # reported by the command's own parser: "pinwalk bench: error: ..."
        args._parser.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        return int(args.func(args) or 0)
    except USER_ERRORS as e:
        print(f"pinwalk {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pinwalk: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
