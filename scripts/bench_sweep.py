#!/usr/bin/env python
"""Benchmark of the push-recovery sweep engines (not a test).

* vectorised SWM engine: cases per second of :func:`pinwalk.studies.sweep.simulate_swm_batch`
  for S1–S4 and the baselines on a grid of ``--cases`` cases (default ≈ 10^5: 201 impulses in
  ±80 N·s × 500 push times in [0, 0.35] s; 20 steps, push in step 7). Goal ≥ 10^5 cases/s.
* Dask engine (:mod:`pinwalk.studies.cluster`):
  - the scheduler alone: no-op tasks per second through a local cluster of 2 workers, and the
    round trip of one task submitted after the other;
  - robot walks (S4, 20 steps, push in step 7, ``--robot-cases`` of them): cases per second on
    local clusters of 1 and 2 workers, interleaved (1, 2, 1, 2, ...: ``--repeats``), the
    overhead per case (slot time not spent walking or loading the model), the model load per
    worker, the cluster start-up, and the size of a result row.

Usage: ``python scripts/bench_sweep.py [--json] [--cases N] [--robot-cases M] [--repeats R]``.
On a shared machine compare the ratios of one run, not absolute times.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import statistics
import sys
import tempfile
import time

from pinwalk import (
    ClusterSpec,
    Engine,
    Job,
    Parser,
    check_int,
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


def _noop(spec, cases):
    return [{"i": i} for i in cases]


def bench_scheduler(n_tasks: int = 1000, workers: int = 2) -> dict:
    """No-op tasks through a local cluster: throughput (all submitted at once, batch 1) and
    the round trip of one task at a time."""
    with Engine(ClusterSpec(workers=workers, batch=1, dashboard=False), verbose=False) as eng:
        st = eng.run([Job(_noop, None, list(range(n_tasks)), lambda rows: None)],
                     progress=False)
        t = time.perf_counter()
        for i in range(50):
            eng.run([Job(_noop, None, [i], lambda rows: None)], progress=False)
        rt = (time.perf_counter() - t) / 50
    return {"workers": workers, "tasks": n_tasks, "tasks_per_s": round(n_tasks / st.wall_s, 1),
            "client_s_per_task": round(st.wall_s / n_tasks, 5), "round_trip_s": round(rt, 4),
            "startup_s": round(st.startup_s, 2)}


def bench_robot(n_cases: int, repeats: int) -> dict:
    n_t = 4
    grid = sweep.Grid(-30.0, 30.0, max(1, math.ceil(n_cases / n_t)), 0.05, 0.3, n_t)
    cfg = sweep.SweepConfig(plant="robot", stabilizer="s4", grid=grid)
    runs = {1: [], 2: []}
    row_bytes = None
    for _ in range(repeats):
        for w in (1, 2):
            with tempfile.TemporaryDirectory() as d:
                r = sweep.run_sweep(cfg, d, cluster=ClusterSpec(workers=w, dashboard=False),
                              progress=False)
                if row_bytes is None:
                    with open(r["path"], encoding="utf-8") as f:
                        rows = [json.loads(line) for line in f.readlines()[1:]]
                    row_bytes = {"pickle": len(pickle.dumps(rows)) / len(rows),
                                 "json": sum(len(json.dumps(x)) + 1 for x in rows) / len(rows)}
            runs[w].append(r["run"])

    def med(w, key):
        return statistics.median(x[key] for x in runs[w])

    out = {f"workers_{w}": {"cases": runs[w][0]["cases"],
                            "cases_per_s": round(med(w, "cases_per_s"), 3),
                            "walk_s_per_case": round(med(w, "walk_s_per_case"), 4),
                            "overhead_per_case_s": round(med(w, "overhead_per_case_s"), 4),
                            "overhead_fraction": round(med(w, "overhead_fraction"), 4),
                            "model_load_s_per_worker": round(med(w, "setup_s") / w, 4),
                            "cpu_s_per_case": round(med(w, "cpu_s_per_case"), 4),
                            "cpu_share": round(med(w, "cpu_share"), 3),
                            "startup_s": round(med(w, "startup_s"), 2),
                            "all_cases_per_s": [round(x["cases_per_s"], 3) for x in runs[w]]}
           for w in (1, 2)}
    out["speedup_2_over_1"] = round(out["workers_2"]["cases_per_s"]
                                    / out["workers_1"]["cases_per_s"], 3)
    out["row_bytes"] = {k: round(v) for k, v in row_bytes.items()}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print only JSON")
    ap.add_argument("--cases", type=int, default=100_000, help="vectorised cases (default 1e5)")
    ap.add_argument("--robot-cases", type=int, default=24,
                    help="robot walks per engine run (default 24)")
    ap.add_argument("--repeats", type=int, default=2,
                    help="interleaved runs per worker count (default 2)")
    ap.add_argument("--skip-vector", action="store_true", help="only the Dask engine")
    a = ap.parse_args(argv)
    check_int("--cases", a.cases, 1, 10**7)
    check_int("--robot-cases", a.robot_cases, 1, 10**4)
    check_int("--repeats", a.repeats, 1, 100)
    res = {"load_average_start": [round(x, 2) for x in os.getloadavg()],
           "cores": os.cpu_count()}
    if not a.skip_vector:
        res["vector_swm"] = bench_vector(a.cases)
    res["dask_scheduler"] = bench_scheduler()
    res["dask_robot"] = bench_robot(a.robot_cases, a.repeats)
    res["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    if a.json:
        print(json.dumps(res, indent=2))
        return 0
    for k, v in res.get("vector_swm", {}).items():
        print(f"swm/{k:<14} {v['cases_per_s']:>10} cases/s ({v['cases']} cases)")
    s = res["dask_scheduler"]
    print(f"dask scheduler: {s['tasks_per_s']} no-op tasks/s, round trip {s['round_trip_s']} s")
    r = res["dask_robot"]
    for w in (1, 2):
        x = r[f"workers_{w}"]
        print(f"robot/s4 on {w} worker(s): {x['cases_per_s']} cases/s, walk "
              f"{x['walk_s_per_case']} s/case (CPU {x['cpu_s_per_case']} s, share "
              f"{x['cpu_share']}), overhead {x['overhead_per_case_s']} s/case "
              f"({100 * x['overhead_fraction']:.1f} %)")
    print(f"speed-up 2/1 workers: {r['speedup_2_over_1']} (load average "
          f"{res['load_average_start']} -> {res['load_average_end']} on {res['cores']} cores)")
    return 0


if __name__ == "__main__":
    sys.exit(script_entry(main))
