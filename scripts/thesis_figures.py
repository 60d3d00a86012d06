#!/usr/bin/env python
"""Regenerate the thesis-style figures into a directory.

* ``fig2-11_cycles.png`` — simple cycles in the SWM phase plane (Fig. 2-11: forward
  L_c = 0.4, 0.6, 0.7 m with T_c = 0.8, 0.6, 0.45 s and their backward mirror images);
* ``fig2-12_admissible.png`` — the admissible-cycle region (2-25)–(2-27) (Fig. 2-12);
* ``s1_…`` to ``s4_…`` — S1–S4 on the SWM from their Table 3-1 starts, each as phase plane,
  continuous signals and per-step quantities (the style of Figs. 3-1…3-12, three per
  stabilizer);
* ``ch4_scenario_A_…`` — the optimal controller on the torso walker with a 120 % push in step
  7 (Ch. 4 Scenario A); ``ch4_scenario_B_…`` — from the far-backward start (Scenario B).

The thesis's Fig. 2-11 numbers use ω = 3.1 1/s; here ω = √(g/h) with the Table 3-1 g = 9.8
m/s², h = 1 m (ω = 3.13 1/s), so the cycles differ in the third decimal.

Usage: ``python scripts/thesis_figures.py [--out runs/thesis_figures] [--force]``
"""

from __future__ import annotations

import sys

from pinwalk import (
    backward_initial_state,
    benchmark_initial_state,
    ensure_out_dir,
    make_stabilizer,
    Parser,
    plots,
    Progress,
    Push,
    run_spec,
    script_entry,
    TorsoWalker,
    walk,
    WalkSpec,
)

FIG_2_11 = [(0.4, 0.8), (0.6, 0.6), (0.7, 0.45), (-0.4, 0.8), (-0.6, 0.6), (-0.7, 0.45)]


def _three(res, out, key, title, limits=None) -> list:
    return [plots.save(plots.walk_phase_plane(res, title), out / f"{key}_phase_plane.png"),
            plots.save(plots.walk_continuous(res, title), out / f"{key}_continuous.png"),
            plots.save(plots.walk_discrete(res, limits, title), out / f"{key}_discrete.png")]


def main(argv=None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/thesis_figures", help="output directory "
                    "(default runs/thesis_figures; refused if not empty, unless --force)")
    ap.add_argument("--force", action="store_true", help="write into an existing --out")
    a = ap.parse_args(argv)
    out = ensure_out_dir(a.out, a.force)
    files = [plots.save(plots.phase_plane(FIG_2_11, lim=1.2,
                                          title="simple cycles (thesis Fig. 2-11 style)"),
                        out / "fig2-11_cycles.png"),
             plots.save(plots.phase_plane([(0.5, 0.4)], lim=2.0,
                                          title="admissible cycles (2-25)-(2-27), Fig. 2-12"),
                        out / "fig2-12_admissible.png")]
    with Progress(6, "thesis figures") as bar:
        for k, name in enumerate(("s1", "s2", "s3", "s4")):
            log = run_spec(WalkSpec(plant="swm", stabilizer=name), progress=False)
            files += _three(log.result, out, name, f"SWM / {name.upper()} (Ch. 3 style)")
            bar.update(k + 1)
        opt = make_stabilizer("optimal", replan="continuous")
        a_start = benchmark_initial_state("optimal", physical=True)
        a_run = walk(TorsoWalker(), opt, 20, start=a_start, push=Push.table_3_2(1.2, step=7)).result
        files += _three(a_run, out, "ch4_scenario_A", "torso / optimal, 120 % push (Scen. A)")
        bar.update(5)
        opt = make_stabilizer("optimal", replan="continuous")
        b_run = walk(TorsoWalker(), opt, 20, start=backward_initial_state(physical=True)).result
        files += _three(b_run, out, "ch4_scenario_B", "torso / optimal, backward (Scen. B)")
        bar.update(6)
    for f in files:
        print(f)
    print(f"{len(files)} figures in {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(script_entry(main))
