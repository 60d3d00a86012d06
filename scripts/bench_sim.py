#!/usr/bin/env python3
"""Benchmark one simulator step in steady double-support standing (4 candidate contact points).

Prints JSON: per path of the step numerics ("compiled": the C kernel pinwalk.multibody._sim_kernel,
"numpy": the reference; see pinwalk/multibody/simulator.py) the median and p99 of one ``Simulator.step``
[us], the same for one ``pinocchio.computeAllTerms`` call measured in the same run, and their
ratio.

    /tmp/venv/bin/python scripts/bench_sim.py [--steps 2000]

The robot first settles for 0.5 s under a joint PD + gravity-compensation controller; the timed
steps keep the PD with the settled gravity torques frozen (a few numpy ops, outside the timer),
so the contact solver sees the steady 4-point sticking case. Timing excludes the controller.
"""

from __future__ import annotations

import json
import platform
import sys
import time

import numpy as np
import pinocchio as pin

from pinwalk import (
    check_int,
    load_robot,
    ParameterError,
    Parser,
    script_entry,
    SimParams,
    Simulator,
)

KP, KD = 1500.0, 60.0


def _settle(robot, sim: Simulator, T: float = 0.5) -> np.ndarray:
    qa0 = robot.joint_angles(robot.q_standing)
    tau = np.zeros(6)
    for _ in range(int(T / sim.params.dt_s)):
        q, v = sim.q, sim.v
        tau_g = robot.contact_gravity_torques(q)
        tau = tau_g + KP * (qa0 - q[robot.actuated_q]) - KD * v[robot.actuated_v]
        sim.step(tau)
    return tau_g


def _stats(ns: np.ndarray) -> dict[str, float]:
    us = ns / 1e3
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(us.mean())}


def bench_path(robot, kernel: str, steps: int) -> dict:
    """Timings of ``steps`` steady standing steps with the step numerics ``kernel``."""
    sim = Simulator(robot, params=SimParams(kernel=kernel))
    tau_g = _settle(robot, sim)
    qa0 = robot.joint_angles(robot.q_standing)
    iq, iv = robot.actuated_q, robot.actuated_v

    def pd() -> np.ndarray:
        return tau_g + KP * (qa0 - sim.q[iq]) - KD * sim.v[iv]

    clock = time.perf_counter_ns
    for _ in range(200):  # warm-up
        sim.step(pd())
    step_ns = np.empty(steps)
    solvers: dict[str, int] = {}
    n_contact = 0
    for k in range(steps):
        tau = pd()
        t0 = clock()
        res = sim.step(tau)
        step_ns[k] = clock() - t0
        solvers[res.solver] = solvers.get(res.solver, 0) + 1
        n_contact += int(res.in_contact.sum())
    m, d = robot.model, robot.model.createData()
    q, v = sim.q.copy(), sim.v.copy()
    cat_ns = np.empty(steps)
    for k in range(steps):
        t0 = clock()
        pin.computeAllTerms(m, d, q, v)
        cat_ns[k] = clock() - t0
    s, c = _stats(step_ns), _stats(cat_ns)
    return {"sim_step": s, "computeAllTerms": c, "ratio_median": s["median_us"] / c["median_us"],
            "ratio_p99": s["p99_us"] / c["p99_us"], "mean_points_in_contact": n_contact / steps,
            "solver_paths": solvers, "fallen": sim.fallen}


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="timed steps (default 2000)")
    args = ap.parse_args(argv)
    check_int("--steps", args.steps, 1, 10**6)
    robot = load_robot()
    out = {"benchmark": "Simulator.step, steady double-support standing, 4 candidate points",
           "steps": args.steps, "dt_s": SimParams().dt_s}
    for kernel in ("compiled", "numpy"):
        try:
            out[kernel] = bench_path(robot, kernel, args.steps)
        except ParameterError as e:  # the extension is not built
            out[kernel] = f"not available: {e}"
    goal = 12.0
    med = out["compiled"]["sim_step"]["median_us"] if isinstance(out["compiled"], dict) else None
    out.update({"goal_median_us_compiled": goal, "goal_met": med is not None and med <= goal,
                "versions": {"python": platform.python_version(), "pinocchio": pin.__version__,
                             "numpy": np.__version__}})
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    sys.exit(script_entry(main))
