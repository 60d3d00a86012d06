#!/usr/bin/env python
"""The same stabilizer and initial state on the SWM, the CWM and the torso walker (and the
multibody robot with ``--robot``): per-step (p, q) of every model on one phase plane, and a
table of the step-to-step differences from the SWM.

The initial state is the stabilizer's Table 3-1 start on the point-mass model (x₀ = −0.1 m,
ẋ₀ from Table 3-2, z₀ = −0.2 m, CoM height h, upright), for every model.

Usage: ``python scripts/compare_models.py [--stabilizer s4] [--steps 12] [--robot]``
"""

from __future__ import annotations

import json
import sys

from pinwalk import (
    check_int,
    ensure_out_dir,
    Parser,
    plots,
    script_entry,
    walk,
    WalkSpec,
)


def main(argv=None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--stabilizer", default="s4", help="s1 | s2 | s3 | s4 | optimal | "
                    "capture_point | dcm_qp (default s4)")
    ap.add_argument("--steps", type=int, default=12, help="number of steps (default 12)")
    ap.add_argument("--robot", action="store_true", help="also the seven-link robot")
    ap.add_argument("--out", default=None, help="output directory (default runs/compare-STAB)")
    ap.add_argument("--force", action="store_true", help="write into an existing --out")
    a = ap.parse_args(argv)
    check_int("--steps", a.steps, 1, 10000)
    models = ["swm", "cwm", "torso"] + (["robot"] if a.robot else [])
    for m in models:
        WalkSpec(plant=m, stabilizer=a.stabilizer, steps=a.steps).validate()
    out = ensure_out_dir(a.out or f"runs/compare-{a.stabilizer}", a.force)
    init = WalkSpec(plant="swm", stabilizer=a.stabilizer).build()[2]
    results = {}
    for m in models:
        plant, stab, _, _ = WalkSpec(plant=m, stabilizer=a.stabilizer, steps=a.steps).build()
        results[m] = walk(plant, stab, a.steps, start=init, progress=True, record=False).result
    fig = plots.save(plots.compare_phase_plane(results), out / "compare_phase_plane.png")
    ref = {s.i: s for s in results["swm"].steps}
    rows = []
    print(f"stabilizer {a.stabilizer}, start x0={init.x0:+.3f} m, xd0={init.xd0:+.3f} m/s")
    print("step-to-step differences from the SWM, (p_{i,0} - p_swm, q_{i,0} - q_swm) [m]:")
    print(f"{'i':>3} " + " ".join(f"{m + ' dp':>10} {m + ' dq':>10}" for m in models[1:]))
    for i in sorted(ref):
        row = {"i": i, "swm": {"p0": ref[i].p0, "q0": ref[i].q0}}
        cells = []
        for m in models[1:]:
            s = {r.i: r for r in results[m].steps}.get(i)
            d = (s.p0 - ref[i].p0, s.q0 - ref[i].q0) if s else (float("nan"),) * 2
            row[m] = {"p0": s.p0 if s else None, "q0": s.q0 if s else None,
                      "dp": d[0], "dq": d[1]}
            cells.append(f"{d[0]:+10.4f} {d[1]:+10.4f}")
        rows.append(row)
        print(f"{i:>3} " + " ".join(cells))
    for m, r in results.items():
        if r.ended_early:
            print(f"{m}: {'fell' if r.fell else 'numerical failure'} at step {r.fall_step}: "
                  f"{r.fall_reason}")
    (out / "compare.json").write_text(json.dumps(rows, indent=2, allow_nan=True))
    print(f"figure: {fig}\ntable:  {out / 'compare.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(script_entry(main))
