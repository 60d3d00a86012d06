"""Benchmarks (never timed in tests): ``pinwalk bench --json`` / ``scripts/bench.py``.

Reports medians and p99 over repetitions, on this machine, with the machine described.
"""

from __future__ import annotations

import math
import os
import platform
import time

import numpy as np
import pinocchio as pin

from pinwalk.errors import check_choice
from pinwalk.gait import finish_walk, walk, walk_ticks
from pinwalk.lipm.step import step_map
from pinwalk.params import SIMULATORS, WalkerParams
from pinwalk.plants import make_plant
from pinwalk.plants.robot import RobotPlant
from pinwalk.stabilizers import make_stabilizer
from pinwalk.studies.runner import WalkSpec, prepare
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
    """The machine: CPU model, cores, Python, NumPy, and the load average at the start (the
    machine may be shared; timings under load are slower, ratios less so)."""
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover - not on every platform
        load = None
    return {"cpu_model": cpu_model(), "python": platform.python_version(),
            "machine": platform.machine(), "cpus": os.cpu_count(), "numpy": np.__version__,
            "load_average": load}


def bench_replanning(n_steps: int = 20) -> dict:
    """The optimal controller's continuous replanning in the main job's walk (the robot from
    standing, 1.0 × the Table 3-2 push in step 7): the cost of ``OptimalStabilityController
    .plan`` per tick (a modified-Newton solve of U(T, L, t) warm-started from the previous
    tick's decision, Ch. 4 (4-12)) — median and p99 of its wall time, its CPU time per tick
    (the walk's CPU time in plan over the ticks: load-independent), and the Newton iterations
    per tick."""
    plant, stab, init, push = prepare(WalkSpec(plant="robot", stabilizer="optimal",
                                               push_ratio=1.0, steps=n_steps))
    plan0, decide0 = stab.plan, stab.decide
    wall: list[float] = []
    iters: list[int] = []
    cpu = [0.0]

    def decide(*a, **k):
        d = decide0(*a, **k)
        iters.append(int(d.info.get("iterations", 0)))
        return d

    def plan(state):
        c0, t0 = time.process_time(), time.perf_counter()
        out = plan0(state)
        wall.append((time.perf_counter() - t0) * 1e6)
        cpu[0] += time.process_time() - c0
        return out

    stab.plan, stab.decide = plan, decide
    walk(plant, stab, init, n_steps, push=push, record_signals=False)
    it = np.array(iters)
    return {"plan": _stats(wall), "plan_cpu_us_per_tick": cpu[0] / len(wall) * 1e6,
            "newton_iterations": {"mean": float(it.mean()), "max": int(it.max()),
                                  "share_0_or_1": float(np.mean(it <= 1))},
            "warm_start": bool(stab.warm_start)}


def run_bench(quick: bool = False, sim: str = "project") -> dict:
    """All benchmarks; ``sim`` = the simulator of the control-loop walks ("project" or
    "mujoco"; MuJoCo adds :func:`bench_sim_step_ratio`)."""
    check_choice("--sim", sim, SIMULATORS)
    reps = 5 if quick else 20
    out = {"machine": machine(), "step_map_1e6": bench_step_map(reps=reps),
           "control_loop": bench_control_loop(2.0 if quick else 10.0, sim=sim),
           "optimal_replanning": bench_replanning(8 if quick else 20),
           "observer_hook": bench_observer_hook(reps=5 if quick else 15)}
    if sim == "mujoco":
        out["sim_step_mujoco_vs_project"] = bench_sim_step_ratio(2.0 if quick else 4.0)
    out["load_average_end"] = machine()["load_average"]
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
    Returns (simulated s, wall s, controller rows, simulator rows, plant): a controller row is
    (tick µs, Pinocchio µs, build µs, solve µs, path, double support, q, v, layout), a
    simulator row (step µs, q, v, full torque or None); the states are copied outside the
    timed spans."""
    pc = time.perf_counter
    st = make_stabilizer("s2")
    init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
    n = max(1, int(round(sim_seconds / st.T_c)))
    plant = RobotPlant(sim=sim)
    rows: list[tuple] = []
    sims: list[tuple] = []
    if timed:
        wbc, sm = plant.wbc, plant.sim
        solve0, step0 = wbc.solve, sm.step

        def solve(q, v, task):
            t0 = pc()
            out = solve0(q, v, task)
            dt_us = (pc() - t0) * 1e6
            ds = all(f.mode != "swing" for f in task.feet.values())
            rows.append((dt_us, out.pinocchio_time_us, out.build_time_us,
                         out.solve_time_us, out.path, ds, q.copy(), v.copy(), wbc._lay))
            return out

        def step(tau, f_ext=None):
            q, v = sm.q.copy(), sm.v.copy()
            t0 = pc()
            res = step0(tau, f_ext)
            dt_us = (pc() - t0) * 1e6
            tf = getattr(sm, "_tau_full", None)
            sims.append((dt_us, q, v, None if tf is None else tf.copy()))
            return res

        wbc.solve, sm.step = solve, step
    t0 = pc()
    r = walk(plant, st, init, n, record_signals=record)
    wall = pc() - t0
    if r.ended_early:
        raise RuntimeError(f"the benchmark walk ended early in the {sim} simulator: "
                           f"{r.fall_reason}")
    return sum(s.T for s in r.completed_steps), wall, rows, sims, plant


def bench_sim_step_ratio(sim_seconds: float = 4.0, reps: int = 3) -> dict:
    """The simulator step (with its Python call) in MuJoCo against the project's simulator:
    the same S2 walk in each, interleaved ``reps`` times (timings on a shared machine drift:
    only a ratio measured in one run means something): each walk's median step [µs], their
    medians, and the ratio as the median of the rounds' ratios (each round's two walks ran
    back to back; the issue's goal: MuJoCo <= 2x the project's)."""
    med: dict[str, list[float]] = {"project": [], "mujoco": []}
    for _ in range(reps):
        for sim in med:
            sims = _timed_walk(sim, False, True, sim_seconds)[3]
            med[sim].append(float(np.median([row[0] for row in sims])))
    p, m = float(np.median(med["project"])), float(np.median(med["mujoco"]))
    ratios = [b / a for a, b in zip(med["project"], med["mujoco"], strict=True)]
    return {"project_step_median_us": p, "mujoco_step_median_us": m,
            "ratio": float(np.median(ratios)), "round_ratios": ratios, "runs_us": med,
            "goal_ratio": 2.0}


def cpu_model() -> str:
    """The CPU's model name from ``/proc/cpuinfo`` (Linux; else ``platform.processor()``)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _stats(a) -> dict | None:
    a = np.asarray(a, dtype=float)
    if not len(a):
        return None
    return {"median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99)),
            "ticks": int(len(a))}


def bench_control_loop(sim_seconds: float = 10.0, reps: int = 3, floor_reps: int = 5,
                       sim: str = "project") -> dict:
    """One control tick of the robot, split, over walks of ``sim_seconds`` at 1 kHz.

    A walk (RobotPlant, the "s2" stabilizer, from the cycle) runs with the controller's
    ``solve`` and the simulator's ``step`` wrapped to keep every tick's timings, its path and
    its phase (``double_support``: both feet on the ground, ``single_support``: one swinging),
    and the state each was called with. Reported, per phase, median and p99 of the whole
    controller tick (``WholeBodyController.solve``) and of its parts (the Pinocchio block as
    timed inside the walk, the QP assembly, the solve on the ticks that need one), and the
    **floor**: the same Pinocchio calls (:meth:`WholeBodyController._pinocchio_terms`) made
    bare and hot, right after the walk in the same process, on every recorded tick's state,
    ``floor_reps`` times back to back (the fastest of them per tick: the hot cost), then its
    median per phase. ``ratio_tick_to_floor``: the phase's median (p50) and p99 tick over
    that floor's median — the goal ≤ 2 (p50) and ≤ 4 (p99) for both phases. The simulator
    step the same way: its time in the walk against its own Pinocchio pass (aba, M⁻¹, joint
    Jacobians, frame placements) made bare on the recorded states. The real-time factor
    (simulated / wall time, walking loop included): the median of ``reps`` walks each with
    every signal recorded (as ``pinwalk walk``) and without (as a sweep runs), interleaved.
    ``sim``: the robot's simulator ("project" or "mujoco"; the simulator's bare Pinocchio
    pass only for the project's).
    """
    sim_name, pc = sim, time.perf_counter
    n = max(1, int(round(sim_seconds / make_stabilizer("s2").T_c)))  # (as _timed_walk)
    sim_s, _, rows, sims, plant = _timed_walk(sim_name, True, True, sim_seconds)
    wbc, sim = plant.wbc, plant.sim

    # the floors: the same Pinocchio calls, bare and hot, on the recorded states
    floor = np.empty(len(rows))
    for i, (*_, q, v, lay) in enumerate(rows):
        best = math.inf
        for _ in range(floor_reps):
            wbc._pinocchio_terms(q, v, lay)
            best = min(best, wbc.last_pinocchio_us)
        floor[i] = best
    sim_floor = np.full(len(sims), np.nan)
    if sim_name == "project":  # the project simulator's own Pinocchio pass (MuJoCo has none)
        m, d = sim.model, sim.data
        aba, minv, jac, fpl = pin.aba, pin.computeMinverse, pin.computeJointJacobians, \
            pin.updateFramePlacements
        world = pin.Convention.WORLD
        for i, (_, q, v, tf) in enumerate(sims):
            best = math.inf
            for _ in range(floor_reps):
                t0 = pc()
                aba(m, d, q, v, tf, world)
                minv(m, d)
                jac(m, d)
                fpl(m, d)
                best = min(best, pc() - t0)
            sim_floor[i] = best * 1e6

    tick = np.array([r[0] for r in rows])
    pin_us = np.array([r[1] for r in rows])
    build = np.array([r[2] for r in rows])
    solve_us = np.array([r[3] for r in rows])
    path = np.array([r[4] for r in rows])
    ds = np.array([r[5] for r in rows], dtype=bool)
    sim_us = np.array([s[0] for s in sims])

    def phase(mask) -> dict:
        fl = float(np.median(floor[mask]))
        t = tick[mask]
        paths = {str(k): int(c) for k, c in zip(*np.unique(path[mask], return_counts=True),
                                                strict=True)}
        return {"fraction_of_ticks": float(mask.mean()), "controller_tick": _stats(t),
                "pinocchio_in_walk": _stats(pin_us[mask]), "floor": _stats(floor[mask]),
                "qp_assembly": _stats((build - pin_us)[mask]),
                "solve": {p_: _stats(solve_us[mask & (path == p_)]) for p_ in paths},
                "paths": paths,
                "ratio_tick_to_floor": {"p50": float(np.median(t)) / fl,
                                        "p99": float(np.percentile(t, 99)) / fl}}

    # real-time factor, with and without signals, interleaved (each first in turn)
    f_with: list[float] = []
    f_without: list[float] = []
    for k in range(reps):
        for rec in ((True, False) if k % 2 == 0 else (False, True)):
            s_, w_, *_ = _timed_walk(sim_name, rec, False, sim_seconds)
            (f_with if rec else f_without).append(s_ / w_)
    prox = path == "proxsuite"
    sim_fl = float(np.median(sim_floor)) if sim_name == "project" else math.nan
    n_ticks = sim_s / plant.dt
    # what logging every signal costs per tick: the walks' wall time with and without
    signal_us = (sim_s / float(np.median(f_with)) - sim_s / float(np.median(f_without))) \
        / n_ticks * 1e6
    return {
        "simulator": sim_name,
        "walk": {"steps": n, "sim_s": sim_s, "real_time_factor": float(np.median(f_with)),
                 "real_time_factor_runs": f_with,
                 "real_time_factor_without_signals": float(np.median(f_without)),
                 "real_time_factor_without_signals_runs": f_without,
                 "signal_cost_us_per_tick": signal_us},
        "assembly": wbc.assembly,
        "sim_kernel": sim.kernel,
        "double_support": phase(ds),
        "single_support": phase(~ds),
        "pinocchio": _stats(pin_us),
        "pinocchio_floor": _stats(floor),
        "qp_assembly": _stats(build - pin_us),
        "proxsuite_solve": _stats(solve_us[prox]),
        "proxsuite_fraction": float(prox.mean()),
        "controller_tick": _stats(tick),
        "controller_tick_on_proxsuite_ticks": _stats(tick[prox]),
        "sim_step": _stats(sim_us),
        "sim_pinocchio_floor": _stats(sim_floor) if sim_name == "project" else None,
        "ratio_sim_step_to_floor": (float(np.median(sim_us)) / sim_fl
                                    if sim_name == "project" else None),
        "ratio_tick_to_pinocchio": float(np.median(tick) / np.median(pin_us)),
        "ratio_tick_to_floor": float(np.median(tick) / np.median(floor)),
        "goals": {"ratio_tick_to_floor_p50": 2.0, "ratio_tick_to_floor_p99": 4.0,
                  "real_time_factor": 20.0, "ratio_sim_step_to_floor": 1.5},
    }
