"""Benchmarks (never timed in tests): ``pinwalk bench --json`` / ``scripts/bench.py``.

Reports medians and p99 over repetitions, on this machine, with the machine described.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from pinwalk.errors import check_choice
from pinwalk.gait import finish_walk, walk, walk_ticks
from pinwalk.lipm.step import step_map
from pinwalk.params import SIMULATORS, WalkerParams
from pinwalk.plants import make_plant
from pinwalk.plants.robot import RobotPlant
from pinwalk.stabilizers import make_stabilizer
from pinwalk.studies.scenarios import cycle_initial_state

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


def run_bench(quick: bool = False, sim: str = "project") -> dict:
    """All benchmarks; ``sim`` = the simulator of the control-loop walks ("project" or
    "mujoco"; MuJoCo adds :func:`bench_sim_step_ratio`)."""
    check_choice("--sim", sim, SIMULATORS)
    reps = 5 if quick else 20
    out = {"machine": machine(), "step_map_1e6": bench_step_map(reps=reps),
           "control_loop": bench_control_loop(2.0 if quick else 10.0, sim=sim),
           "observer_hook": bench_observer_hook(reps=5 if quick else 15)}
    if sim == "mujoco":
        out["sim_step_mujoco_vs_project"] = bench_sim_step_ratio(2.0 if quick else 4.0)
    return out


def bench_observer_hook(reps: int = 15) -> dict:
    """Cost of :func:`pinwalk.gait.walk`'s per-tick observer hook [µs per tick], on the
    cheapest tick (the SWM under S4, 20 steps, no signals: the hook's share is largest).

    ``walk`` decides once, before the loop, whether to observe; unobserved it runs
    ``finish_walk(walk_ticks(...))``, the loop without the hook. Timed in process CPU time
    (not wall time: on a shared machine a walk's wall time includes the time it waited),
    interleaved, each of the three first in turn, the fastest of ``reps`` walks each:

    * ``unused_us_per_tick``: ``walk(observer=None)`` minus the bare loop — what the unused
      hook costs (goal ≤ 1 µs; zero up to timing noise by construction);
    * ``noop_observer_us_per_tick``: ``walk`` with an observer that does nothing minus the bare
      loop — what observing costs besides the observer's own work (the live view's
      per-tick bookkeeping comes on top);
    * ``walk_tick_us``: the bare loop's tick, for scale.
    """
    st = make_stabilizer("s4")
    init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
    runs = {
        "bare": lambda p: finish_walk(walk_ticks(p, st, init, 20, record_signals=False)),
        "unused": lambda p: walk(p, st, init, 20, record_signals=False, observer=None),
        "noop": lambda p: walk(p, st, init, 20, record_signals=False,
                               observer=lambda tick, plant: None),
    }

    def per_tick(fn) -> float:  # CPU time: what the walk costs, not how long it waited
        plant = make_plant("swm")
        t0 = time.process_time()
        r = fn(plant)
        cpu = time.process_time() - t0
        return cpu / (sum(s.T for s in r.completed_steps) / plant.dt)

    for fn in runs.values():  # warm up
        per_tick(fn)
    ts: dict[str, list[float]] = {k: [] for k in runs}
    names = list(runs)
    for r in range(reps):
        for k in names[r % 3:] + names[: r % 3]:  # each first in turn (no order bias)
            ts[k].append(per_tick(runs[k]))
    best = {k: float(np.min(v)) * 1e6 for k, v in ts.items()}
    return {"unused_us_per_tick": best["unused"] - best["bare"],
            "noop_observer_us_per_tick": best["noop"] - best["bare"],
            "walk_tick_us": best["bare"], "goal_unused_us_per_tick": 1.0, "reps": reps}


def _timed_walk(sim: str, record: bool, timed: bool, sim_seconds: float):
    """One S2 walk from the cycle of about ``sim_seconds`` on the robot in ``sim``, optionally
    with the controller's ``solve`` and the simulator's ``step`` wrapped to time every tick.
    Returns (simulated s, wall s, per-tick controller rows, per-tick sim step µs, plant)."""
    pc = time.perf_counter
    st = make_stabilizer("s2")
    init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
    n = max(1, int(round(sim_seconds / st.T_c)))
    plant = RobotPlant(sim=sim)
    rows: list[tuple[float, float, float, float, bool]] = []
    sim_us: list[float] = []
    if timed:
        solve0, step0 = plant.wbc.solve, plant.sim.step

        def solve(q, v, task):
            t0 = pc()
            out = solve0(q, v, task)
            rows.append(((pc() - t0) * 1e6, out.pinocchio_time_us, out.build_time_us,
                         out.solve_time_us, out.path == "proxsuite"))
            return out

        def step(tau, f_ext=None):
            t0 = pc()
            res = step0(tau, f_ext)
            sim_us.append((pc() - t0) * 1e6)
            return res

        plant.wbc.solve, plant.sim.step = solve, step
    t0 = pc()
    r = walk(plant, st, init, n, record_signals=record)
    wall = pc() - t0
    if r.ended_early:
        raise RuntimeError(f"the benchmark walk ended early in the {sim} simulator: "
                           f"{r.fall_reason}")
    return sum(s.T for s in r.completed_steps), wall, rows, sim_us, plant


def bench_sim_step_ratio(sim_seconds: float = 4.0, reps: int = 3) -> dict:
    """The simulator step (with its Python call) in MuJoCo against the project's simulator:
    the same S2 walk in each, interleaved ``reps`` times (timings on a shared machine drift:
    only a ratio measured in one run means something): each walk's median step [µs], their
    medians, and the ratio as the median of the rounds' ratios (each round's two walks ran
    back to back; the issue's goal: MuJoCo <= 2x the project's)."""
    med: dict[str, list[float]] = {"project": [], "mujoco": []}
    for _ in range(reps):
        for sim in med:
            med[sim].append(float(np.median(_timed_walk(sim, False, True, sim_seconds)[3])))
    p, m = float(np.median(med["project"])), float(np.median(med["mujoco"]))
    ratios = [b / a for a, b in zip(med["project"], med["mujoco"], strict=True)]
    return {"project_step_median_us": p, "mujoco_step_median_us": m,
            "ratio": float(np.median(ratios)), "round_ratios": ratios, "runs_us": med,
            "goal_ratio": 2.0}


def bench_control_loop(sim_seconds: float = 10.0, reps: int = 3, sim: str = "project") -> dict:
    """One control tick of the robot, split, over walks of ``sim_seconds`` at 1 kHz.

    Walks (RobotPlant, the "s2" stabilizer, from the cycle) run with the controller's ``solve``
    and the simulator's ``step`` wrapped to keep every tick's timings and the solve path.
    Reports median/p99 of: the Pinocchio calls (the unavoidable part), the QP assembly with the
    unconstrained minimiser (``build − pinocchio``), the ProxSuite solve on the ticks that need
    it, the whole controller tick (``WholeBodyController.solve``), the simulator step; the
    ratio of the controller tick's median to the Pinocchio calls' median; and the real-time
    factor (simulated / wall time, walking loop included) as the median of ``reps`` walks,
    with every signal recorded (as ``pinwalk walk``) and without (as a sweep runs). ``sim``:
    the robot's simulator ("project" or "mujoco").
    """
    n = max(1, int(round(sim_seconds / make_stabilizer("s2").T_c)))  # (as _timed_walk)

    def one_walk(record: bool, timed: bool):
        return _timed_walk(sim, record, timed, sim_seconds)

    sim_s, _, rows, sim_us, plant = one_walk(True, True)
    tick, pin_us, build, solve, prox = (np.array(c) for c in zip(*rows, strict=True))
    prox = prox.astype(bool)

    def stats(a):
        if not len(a):
            return None
        return {"median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99))}

    def rtf(record: bool) -> dict:
        f = [s / w for s, w, *_ in (one_walk(record, False) for _ in range(reps))]
        return {"median": float(np.median(f)), "runs": f}

    with_signals, without = rtf(True), rtf(False)
    return {
        "simulator": sim,
        "walk": {"steps": n, "sim_s": sim_s, "real_time_factor": with_signals["median"],
                 "real_time_factor_runs": with_signals["runs"],
                 "real_time_factor_without_signals": without["median"],
                 "real_time_factor_without_signals_runs": without["runs"]},
        "assembly": plant.wbc.assembly,
        "sim_kernel": plant.sim.kernel,
        "pinocchio": stats(pin_us),
        "qp_assembly": stats(build - pin_us),
        "proxsuite_solve": stats(solve[prox]),
        "proxsuite_fraction": float(prox.mean()),
        "controller_tick": stats(tick),
        "controller_tick_on_proxsuite_ticks": stats(tick[prox]),
        "sim_step": stats(np.array(sim_us)),
        "ratio_tick_to_pinocchio": float(np.median(tick) / np.median(pin_us)),
        "goals": {"controller_tick_median_us": 25.0, "real_time_factor": 20.0,
                  "ratio": 3.0},
    }
