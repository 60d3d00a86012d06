#!/usr/bin/env python
"""A pushed walk (thesis Table 3-2 benchmark push) on a chosen plant and stabilizer.

Walks from the stabilizer's benchmark start, pushes in step ``--push-step`` with ``--push``
times the Table 3-2 impulse (10 N·s forward, −10 N·s vertical, −10 N·m·s pitch over 0.05 s;
on the robot scaled by its mass / 50 kg), reports whether and how fast it recovered, and writes
the run directory with the replay (replay.html) and the plots.

Usage: ``python scripts/push_recovery.py --plant torso --stabilizer s4 --push 1.2``
"""

from __future__ import annotations

import sys

from pinwalk import (
    ensure_out_dir,
    Parser,
    run_spec,
    script_entry,
    WalkSpec,
)


def main(argv=None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", default="torso", help="swm | cwm | torso | robot (default torso)")
    ap.add_argument("--stabilizer", default="s4", help="s1 | s2 | s3 | s4 | optimal | "
                    "capture_point | dcm_qp (default s4)")
    ap.add_argument("--push", type=float, default=1.0, metavar="RATIO",
                    help="multiple of the Table 3-2 impulse, >= 0 (default 1.0)")
    ap.add_argument("--push-step", type=int, default=7, help="step of the push (default 7)")
    ap.add_argument("--steps", type=int, default=20, help="number of steps (default 20)")
    ap.add_argument("--sim", default="project",
                    help="simulator of --plant robot: project (default) | mujoco")
    ap.add_argument("--out", default=None,
                    help="run directory (default runs/push-PLANT-STABILIZER)")
    ap.add_argument("--force", action="store_true", help="write into an existing --out")
    a = ap.parse_args(argv)
    spec = WalkSpec(plant=a.plant, stabilizer=a.stabilizer, steps=a.steps, push_ratio=a.push,
                    push_step=a.push_step, sim=a.sim)
    spec.validate()
    tail = "" if a.sim == "project" else f"-{a.sim}"
    out = ensure_out_dir(a.out or f"runs/push-{a.plant}-{a.stabilizer}{tail}", a.force)
    log = run_spec(spec)
    files = log.write(out, force=a.force)
    s = log.summary()
    p = log.run.push
    if p is not None:
        print(f"push {p.ratio:g} x Table 3-2 in step {p.step}: impulse "
              f"{p.force_x_N * p.duration_s:+.1f} N s forward, "
              f"{p.force_z_N * p.duration_s:+.1f} N s up, {p.torque_Nm * p.duration_s:+.1f} "
              f"N m s pitch")
    if s["fell"]:
        print(f"FELL at step {s['fall_step']}: {s['fall_reason']}")
    elif s["steps_to_recover"] is not None:
        print(f"recovered {s['steps_to_recover']} steps after the push")
    else:
        print("did not fall, but did not settle back on the cycle")
    print(f"violations: {', '.join(f'{k} x{n}' for k, n in s['violations'].items() if n) or '-'}")
    print(f"replay: {files.get('replay', '-')}")
    print(f"plots:  {', '.join(v for v in files.values() if v.endswith('.png'))}")
    return 0


if __name__ == "__main__":
    sys.exit(script_entry(main))
