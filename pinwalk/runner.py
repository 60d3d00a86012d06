"""``pinwalk walk``: build plant + stabilizer from CLI arguments, walk, report, write outputs."""

from __future__ import annotations

import json
import sys

import numpy as np

from .cli import _ensure_out_dir, _walker_limits, print_json
from .errors import ParameterError, check_range
from .gait import walk
from .params import Cycle, PushSpec
from .plants import make_plant
from .scenarios import BENCHMARK_XD0, benchmark_initial_state, cycle_initial_state

__all__ = ["run_walk", "write_run"]


def _stabilizer(name: str, walker, limits, replan: str):
    from .stabilizers import make_stabilizer

    return make_stabilizer(name, cycle=Cycle(), walker=walker, limits=limits, replan=replan)


def write_run(result, out, limits) -> dict:
    """Write summary.json, steps.json, log.npz and the PNG plots of a walk into ``out``."""
    from . import plots

    files = {}
    (out / "summary.json").write_text(json.dumps(_jsonable(result.summary()), indent=2))
    (out / "steps.json").write_text(json.dumps(_jsonable(result.step_table()), indent=2))
    files["summary"] = str(out / "summary.json")
    if result.signals:
        np.savez_compressed(out / "log.npz", **result.signals)
        files["log"] = str(out / "log.npz")
    files["phase_plane"] = str(plots.save(plots.walk_phase_plane(result), out / "phase_plane.png"))
    if result.completed_steps:
        files["discrete"] = str(plots.save(plots.walk_discrete(result, limits),
                                           out / "discrete.png"))
    if result.signals:
        files["continuous"] = str(plots.save(plots.walk_continuous(result),
                                             out / "continuous.png"))
    return files


def _jsonable(o):
    from .cli import _clean, _json_default

    return _clean(json.loads(json.dumps(o, default=_json_default)))


def run_walk(args) -> int:
    walker, limits = _walker_limits(args)
    check_range("--steps", args.steps, 1, 10000)
    out = _ensure_out_dir(args.out, args.force)
    stab = _stabilizer(args.stabilizer, walker, limits, args.replan)
    plant = make_plant(args.plant, walker=walker, dt=args.dt)
    physical = args.plant == "torso"
    x0 = -0.1 if args.x0 is None else args.x0
    if args.stabilizer in BENCHMARK_XD0 or args.xd0 is not None:
        init = benchmark_initial_state(args.stabilizer, physical=physical, xd0=args.xd0, x0=x0)
    else:
        init = cycle_initial_state(stab.p_c, stab.q_c, stab.L_c, stab.omega)
    push = None
    if args.push:
        push = PushSpec(ratio=args.push, step=args.push_step)
        if push.step > args.steps:
            raise ParameterError(f"--push-step = {push.step} is beyond the run: allowed 1 <= "
                                 f"--push-step <= --steps = {args.steps}")
    res = walk(plant, stab, init, args.steps, push, progress=not args.json)
    summary = res.summary()
    if out is not None:
        summary["files"] = write_run(res, out, limits)
    if args.json:
        print_json({"summary": summary, "steps": res.step_table()})
        return 0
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
    if push is not None and not res.fell:
        print(f"recovered {summary['steps_to_recover']} steps after the push"
              if summary["steps_to_recover"] is not None else "did not recover from the push")
    if out is not None:
        print(f"outputs in {out}", file=sys.stderr)
    return 0
