#!/usr/bin/env python
"""Benchmark of the push-recovery sweep engines (not a test).

* vectorised SWM engine: cases per second of :func:`pinwalk.studies.sweep.simulate_swm_batch` for S1–S4
  and the baselines on a grid of ``--cases`` cases (default ≈ 10^5: 201 impulses in ±80 N·s ×
  500 push times in [0, 0.35] s; 20 steps, push in step 7). Goal ≥ 10^5 cases/s.
* generic engine: cases per second of :func:`pinwalk.studies.sweep.run_sweep` with ``gait.walk`` per case
  in a process pool (``--workers``, default 2) on the torso walker (S4, 20 steps), resumable
  JSONL output in a temporary directory.

Usage: ``python scripts/bench_sweep.py [--json] [--cases N] [--torso-cases M] [--workers W]``.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time

from pinwalk import (
    check_int,
    Parser,
    script_entry,
    sweep,
)


def bench_vector(n_cases: int, repeats: int = 2) -> dict:
    n_t = 500 if n_cases >= 5000 else 10
    n_J = max(1, math.ceil(n_cases / n_t))
    grid = sweep.Grid(-80.0, 80.0, n_J, 0.0, 0.35, n_t)
    out = {}
    for name in sweep.VECTOR_STABILIZERS:
        cfg = sweep.SweepConfig(stabilizer=name, grid=grid)
        J, T = grid.cases()
        best = math.inf
        for _ in range(repeats):
            t = time.perf_counter()
            r = sweep.simulate_swm_batch(cfg, J, T)
            best = min(best, time.perf_counter() - t)
        out[name] = {"cases": int(J.size), "seconds": round(best, 4),
                     "cases_per_s": round(J.size / best), "recovered_fraction":
                     round(float(r["recovered"].mean()), 4)}
    return out


def bench_walk(n_cases: int, workers: int) -> dict:
    n_t = 2
    grid = sweep.Grid(-20.0, 20.0, max(1, n_cases // n_t), 0.1, 0.2, n_t)
    cfg = sweep.SweepConfig(plant="torso", stabilizer="s4", grid=grid)
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        r = sweep.run_sweep(cfg, d, workers=workers, progress=False, chunk=1)
        wall = time.perf_counter() - t
    return {"plant": "torso", "stabilizer": "s4", "cases": r["n_computed"],
            "workers": workers, "seconds": round(wall, 3),
            "cases_per_s": round(r["n_computed"] / wall, 3)}


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print only JSON")
    ap.add_argument("--cases", type=int, default=100_000, help="vectorised cases (default 1e5)")
    ap.add_argument("--torso-cases", type=int, default=16, help="walk-engine cases (default 16)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    a = ap.parse_args(argv)
    check_int("--cases", a.cases, 1, 10**7)
    check_int("--torso-cases", a.torso_cases, 1, 10**4)
    check_int("--workers", a.workers, 1, 256)
    res = {"vector_swm": bench_vector(a.cases), "walk_pool": bench_walk(a.torso_cases, a.workers)}
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        for k, v in res["vector_swm"].items():
            print(f"swm/{k:<14} {v['cases_per_s']:>10} cases/s ({v['cases']} cases)")
        w = res["walk_pool"]
        print(f"torso/s4 walk pool  {w['cases_per_s']:>10} cases/s ({w['cases']} cases, "
              f"{w['workers']} workers)")


if __name__ == "__main__":
    sys.exit(script_entry(main))
