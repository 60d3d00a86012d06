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
    return {"machine": machine(), "step_map_1e6": bench_step_map(reps=reps),
            "control_loop": bench_control_loop(2.0 if quick else 10.0)}


def bench_control_loop(sim_seconds: float = 10.0) -> dict:
    """One control tick of the robot, split, over a walk of ``sim_seconds`` at 1 kHz.

    The walk (RobotPlant, the "s2" stabilizer, from the cycle) runs with its controller's
    ``solve`` wrapped to keep each tick's timings and path. Reports median/p99 of: the Pinocchio
    calls (the unavoidable part), the QP assembly with the unconstrained minimiser (``build −
    pinocchio``), the ProxSuite solve on the ticks that need it, the whole controller tick
    (``WholeBodyController.solve``), the simulator step; the real-time factor of the whole walk
    (simulated / wall time, walking loop included); the ratio of the controller tick's median
    to the Pinocchio calls' median, from the same ticks.
    """
    from .gait import walk
    from .plants.robot import RobotPlant
    from .scenarios import cycle_initial_state
    from .stabilizers import make_stabilizer

    st = make_stabilizer("s2")
    plant = RobotPlant()
    rows: list[tuple[float, float, float, float, bool]] = []
    solve0, pc = plant.wbc.solve, time.perf_counter

    def timed_solve(q, v, task):
        t0 = pc()
        out = solve0(q, v, task)
        rows.append(((pc() - t0) * 1e6, out.pinocchio_time_us, out.build_time_us,
                     out.solve_time_us, out.path == "proxsuite"))
        return out

    plant.wbc.solve = timed_solve
    n = max(1, int(round(sim_seconds / st.T_c)))
    t0 = pc()
    r = walk(plant, st, cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega), n)
    wall = pc() - t0
    s = r.signals
    tick, pin_us, build, solve, prox = (np.array(c) for c in zip(*rows, strict=True))
    prox = prox.astype(bool)

    def stats(a):
        if not len(a):
            return None
        return {"median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99))}

    return {
        "walk": {"steps": len(r.completed_steps), "fell": r.fell, "sim_s": float(s["t"][-1]),
                 "wall_s": wall, "real_time_factor": float(s["t"][-1]) / wall},
        "assembly": plant.wbc.assembly,
        "pinocchio": stats(pin_us),
        "qp_assembly": stats(build - pin_us),
        "proxsuite_solve": stats(solve[prox]),
        "proxsuite_fraction": float(prox.mean()),
        "controller_tick": stats(tick),
        "controller_tick_on_proxsuite_ticks": stats(tick[prox]),
        "sim_step": stats(s["sim_step_us"][1:]),
        "ratio_tick_to_pinocchio": float(np.median(tick) / np.median(pin_us)),
        "goals": {"controller_tick_median_us": 25.0, "real_time_factor": 20.0,
                  "ratio": 3.0},
    }
