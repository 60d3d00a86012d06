#!/usr/bin/env python
"""Push campaign: seeded random pushed walks of the multibody robot, checked for physical validity.

Each case (drawn from ``--seed``: stabilizer, push ratio, push step, push start in the step)
is a logged ``pinwalk walk --plant robot`` walk; the report gives the cases, their outcomes,
falls by cause, numerical failures, ticks outside the URDF position (> --q-tol rad) and
velocity (> --v-tol above) limits, QP fallbacks by status and the wall time per case, and
whether the goals of the physical-validity issue are met. Resumable: a rerun with the same
parameters computes only the missing cases (``--out``/campaign.jsonl). The walks run on Dask
(a local cluster of --workers processes, or --scheduler). Logic: ``pinwalk.studies.campaign``.

Usage: ``python scripts/push_campaign.py --n 300 --seed 0 [--json] [--out DIR]``
"""

from __future__ import annotations

import argparse
import sys

from pinwalk import (
    STABILIZERS,
    ParameterError,
    Parser,
    check_int,
    ensure_out_dir,
    print_json,
    script_entry,
)


def main(argv=None) -> int:
    ap = Parser(prog="push_campaign.py", description=__doc__.splitlines()[0])
    ap.add_argument("--cases", "--n", dest="cases", type=int, default=300,
                    help="walks, 1..10^6 (default 300)")
    ap.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    ap.add_argument("--stabilizer", default="all",
                    help=f"comma list of {', '.join(STABILIZERS)}, or all (default all)")
    ap.add_argument("--push-max", dest="push_max", type=float, default=2.0, metavar="RATIO",
                    help="largest push ratio (Table 3-2 impulse multiples, mass-scaled), "
                         "(0, 1000] (default 2)")
    ap.add_argument("--push-steps", dest="push_steps", default="2:10", metavar="MIN:MAX",
                    help="range of the push step, 1 <= MIN <= MAX < --steps (default 2:10)")
    ap.add_argument("--push-t-max", dest="push_t_max", type=float, default=0.35,
                    help="latest push start in the step [s], 0..10 (default 0.35)")
    ap.add_argument("--steps", type=int, default=20, help="steps per walk (default 20)")
    ap.add_argument("--robot", default="seven_link",
                    help="robot of the catalogue (default seven_link)")
    ap.add_argument("--armature", action=argparse.BooleanOptionalAction, default=True,
                    help="robot model with the leg actuators' reflected rotor inertia "
                         "(talos.srdf: 0.1 kg m^2 per joint; default on); --no-armature: "
                         "the rigid-body robot")
    ap.add_argument("--wbc-param", dest="wbc_param", action="append", metavar="NAME=VALUE",
                    help="a WbcParams field of the robot's whole-body QP over its "
                         "description's, in every walk (repeat): e.g. w_torso=3")
    ap.add_argument("--plant-param", dest="plant_param", action="append", metavar="NAME=VALUE",
                    help="a RobotPlantParams field of its gait execution (repeat): e.g. "
                         "kd_angular=10")
    ap.add_argument("--q-tol", dest="q_tol", type=float, default=1e-3,
                    help="a tick counts outside a position limit beyond this [rad] "
                         "(default 1e-3)")
    ap.add_argument("--v-tol", dest="v_tol", type=float, default=0.01,
                    help="... above a velocity limit by more than this fraction "
                         "(default 0.01)")
    ap.add_argument("--workers", type=int, default=None,
                    help="local Dask cluster processes (default: this machine's cores)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="existing Dask scheduler tcp://HOST:PORT (default "
                         "$DASK_SCHEDULER_ADDRESS, else a local cluster)")
    ap.add_argument("--serial", action="store_true",
                    help="run every walk in this process (no Dask)")
    ap.add_argument("--out", default="runs/campaign",
                    help="directory of campaign.jsonl and report.json (default runs/campaign)")
    ap.add_argument("--force", action="store_true",
                    help="discard stored results whose parameters differ (default: refuse)")
    ap.add_argument("--json", action="store_true", help="print only the JSON report")
    a = ap.parse_args(argv)
    check_int("--cases", a.cases, 1, 10**6)
    check_int("--steps", a.steps, 2, 10_000)
    if a.workers is not None:
        check_int("--workers", a.workers, 1, 1024)
    try:
        lo, hi = (int(x) for x in a.push_steps.split(":"))
    except ValueError:
        raise ParameterError(f"--push-steps = {a.push_steps!r} is not MIN:MAX with whole "
                             "numbers, e.g. 2:10") from None
    # lazy: the campaign loads Pinocchio; --help and bad input stay light
    from pinwalk import ClusterSpec, campaign

    stabs = tuple(STABILIZERS) if a.stabilizer.strip() == "all" else tuple(
        s.strip() for s in a.stabilizer.split(",") if s.strip())
    cfg = campaign.CampaignConfig(seed=a.seed, cases=a.cases, stabilizers=stabs,
                         push_ratio_max=a.push_max, push_step_min=lo, push_step_max=hi,
                         push_t_max_s=a.push_t_max, steps=a.steps, robot=a.robot,
                         armature=a.armature, q_tol_rad=a.q_tol, v_tol=a.v_tol,
                         **campaign.controller_overrides(a.wbc_param, a.plant_param))
    cluster = ClusterSpec(workers=a.workers, scheduler=a.scheduler, in_process=a.serial)
    ensure_out_dir(a.out, force=True)  # resuming into a non-empty one is the point
    rep = campaign.run_campaign(cfg, a.out, cluster=cluster, force=a.force,
                       progress=not a.json or sys.stderr.isatty())
    if a.json:
        print_json(rep)
        return 0
    w = rep["wall_s_per_case"]
    print(f"{rep['cases']} cases (seed {cfg.seed}; {rep['n_computed']} computed now, "
          f"{rep['n_stored']} resumed); wall time per case: mean {w['mean']:.2f} s, "
          f"max {w['max']:.2f} s (CPU {rep['cpu_s_per_case']['mean']:.2f} s)")
    print(f"outcomes: {rep['outcomes']}")
    print(f"falls by cause: {rep['falls_by_cause'] or 'none'}; numerical failures: "
          f"{rep['numerical_failures']}")
    print(f"ticks outside a position limit (> {cfg.q_tol_rad:g} rad): {rep['q_limit_ticks']} "
          f"in {rep['cases_with_q_limit_ticks']} cases {rep['q_limit_ticks_by_joint'] or ''}"
          f"; worst {rep['q_excess_max_rad']:.3g} rad")
    print(f"ticks above a velocity limit (> {100 * cfg.v_tol:g} %): {rep['v_limit_ticks']} in "
          f"{rep['cases_with_v_limit_ticks']} cases {rep['v_limit_ticks_by_joint'] or ''}; "
          f"worst |v|/v_max {rep['v_ratio_max']:.3g}")
    print(f"QP fallback ticks by status: {rep['qp_fallbacks_by_status'] or 'none'}")
    for k, g in rep["goals"].items():
        print(f"  goal {k} {g['goal']}: {g['value']} -> {'met' if g['met'] else 'NOT met'}")
    print(f"(results in {rep['results']}, report.json beside it)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(script_entry(main))
