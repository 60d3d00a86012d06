"""Benchmarks (never timed in tests): ``pinwalk bench --json`` / ``scripts/bench.py``.

Reports medians and p99 over repetitions, on this machine, with the machine described.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

__all__ = ["run_bench", "time_it"]


def time_it(fn, reps: int, warmup: int = 3) -> dict:
    """Median / p99 / min wall time of ``fn()`` over ``reps`` calls [µs]."""
    for _ in range(warmup):
        fn()
    ts = np.empty(reps)
    for k in range(reps):
        t0 = time.perf_counter()
        fn()
        ts[k] = time.perf_counter() - t0
    return {"median_us": float(np.median(ts) * 1e6), "p99_us": float(np.percentile(ts, 99) * 1e6),
            "min_us": float(ts.min() * 1e6), "reps": reps}


def bench_step_map(n: int = 1_000_000, reps: int = 20) -> dict:
    """The step-to-step map (2-19) vectorised over n states (goal: n = 10^6 in < 50 ms)."""
    from .lipm.step import step_map
    from .params import WalkerParams

    rng = np.random.default_rng(0)
    p = rng.uniform(-1, 0, n)
    q = rng.uniform(0, 0.5, n)
    L = rng.uniform(0.2, 0.7, n)
    T = rng.uniform(0.25, 0.6, n)
    w = WalkerParams().omega
    r = time_it(lambda: step_map(p, q, L, T, w), reps)
    r.update({"states": n, "goal_ms": 50.0, "median_ms": r["median_us"] / 1e3})
    return r


def machine() -> dict:
    return {"python": platform.python_version(), "machine": platform.machine(),
            "cpus": os.cpu_count(), "numpy": np.__version__}


def run_bench(quick: bool = False) -> dict:
    reps = 5 if quick else 20
    return {"machine": machine(), "step_map_1e6": bench_step_map(reps=reps)}
