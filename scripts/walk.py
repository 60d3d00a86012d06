#!/usr/bin/env python
"""Full-body walk of the seven-link robot (default) under a stabilizer, with a Meshcat replay.

Runs the Pinocchio robot plant (whole-body centroidal-momentum QP + contact simulation) under a
thesis stabilizer and writes the run directory (summary.json, log.npz, plots, replay.html).
A fall is a result: the script prints the fall reason and still writes the replay, so the fall
can be watched. If the robot plant cannot be built at all, it says why and walks the torso
walker instead. ``--viz live`` draws the walk on a Meshcat server while it simulates (the URL
is printed first); Ctrl-C stops the walk and still writes the outputs.

Usage: ``python scripts/walk.py [--plant robot] [--stabilizer s4] [--steps 10] [--push RATIO]
[--viz live [--realtime-factor F]]``
"""

from __future__ import annotations

import sys

from pinwalk import (
    add_viz_args,
    check_viz,
    close_live_view,
    ensure_out_dir,
    ParameterError,
    Parser,
    prepare,
    script_entry,
    walk_and_write,
    WalkSpec,
)


def main(argv=None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", default="robot", help="swm | cwm | torso | robot (default robot)")
    ap.add_argument("--stabilizer", default="s4", help="s1 | s2 | s3 | s4 | optimal | "
                    "capture_point | dcm_qp (default s4)")
    ap.add_argument("--steps", type=int, default=10, help="number of steps (default 10)")
    ap.add_argument("--push", type=float, default=0.0, metavar="RATIO",
                    help="push, multiple of the Table 3-2 impulse (robot: scaled by mass / "
                         "50 kg) (default 0)")
    ap.add_argument("--push-step", type=int, default=4, help="step of the push (default 4)")
    ap.add_argument("--out", default=None, help="run directory (default runs/script-walk-PLANT)")
    ap.add_argument("--force", action="store_true", help="write into an existing --out")
    add_viz_args(ap)
    a = ap.parse_args(argv)
    spec = WalkSpec(plant=a.plant, stabilizer=a.stabilizer, steps=a.steps, push_ratio=a.push,
                    push_step=a.push_step)
    spec.validate()
    check_viz(a.viz, a.realtime_factor, a.fps, a.zmq_url)
    out = ensure_out_dir(a.out or f"runs/script-walk-{spec.plant}", a.force)
    try:
        prepared = prepare(spec)
    except ParameterError as e:
        if a.plant != "robot":
            raise
        print(f"robot plant unavailable ({e}); walking the torso walker instead")
        spec = WalkSpec(plant="torso", stabilizer=a.stabilizer, steps=a.steps,
                        push_ratio=a.push, push_step=a.push_step)
        prepared = prepare(spec)
    wr, files, _, view = walk_and_write(spec, out, viz=a.viz, zmq_url=a.zmq_url,
                                        realtime_factor=a.realtime_factor, fps=a.fps,
                                        prepared=prepared)
    res = wr.result
    sim_s = float(res.signals["t"][-1]) if res.signals else 0.0
    print(f"{res.plant} / {res.stabilizer}: {len(res.completed_steps)} of {a.steps} steps, "
          f"{sim_s:.2f} s simulated in {wr.walk_s:.1f} s")
    if res.interrupted:
        print(f"interrupted (Ctrl-C) in step {res.steps[-1].i}: outputs of the partial walk")
    elif res.ended_early:
        print(f"{'fell' if res.fell else 'numerical failure'} at step {res.fall_step}: "
              f"{res.fall_reason}")
    else:
        print("recovered" if res.recovered else "walked without falling, not settled")
    if "replay" in files:
        print(f"replay: {files['replay']}")
    print(f"plots:  {', '.join(v for v in files.values() if v.endswith('.png'))}")
    if view is not None:
        print(view.report())
        close_live_view(view)
    return 0


if __name__ == "__main__":
    sys.exit(script_entry(main))
