#!/usr/bin/env python3
"""Benchmark one simulator step in steady double-support standing (4 candidate contact points).

Prints JSON: median and p99 of one ``Simulator.step`` [us], the same for one
``pinocchio.computeAllTerms`` call measured in the same run, and their ratio.

    /tmp/venv/bin/python scripts/bench_sim.py [--steps 2000]

The robot first settles for 0.5 s under a joint PD + gravity-compensation controller; the timed
steps keep the PD with the settled gravity torques frozen (a few numpy ops, outside the timer),
so the contact solver sees the steady 4-point sticking case. Timing excludes the controller.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import pinocchio as pin

from pinwalk.robot import load_robot
from pinwalk.sim import Simulator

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="timed steps (default 2000)")
    args = ap.parse_args()
    robot = load_robot()
    sim = Simulator(robot)
    tau_g = _settle(robot, sim)
    qa0 = robot.joint_angles(robot.q_standing)
    iq, iv = robot.actuated_q, robot.actuated_v

    def pd() -> np.ndarray:
        return tau_g + KP * (qa0 - sim.q[iq]) - KD * sim.v[iv]

    clock = time.perf_counter_ns
    for _ in range(200):  # warm-up
        sim.step(pd())
    step_ns = np.empty(args.steps)
    solvers: dict[str, int] = {}
    n_contact = 0
    for k in range(args.steps):
        tau = pd()
        t0 = clock()
        res = sim.step(tau)
        step_ns[k] = clock() - t0
        solvers[res.solver] = solvers.get(res.solver, 0) + 1
        n_contact += int(res.in_contact.sum())
    m, d = robot.model, robot.model.createData()
    q, v = sim.q.copy(), sim.v.copy()
    cat_ns = np.empty(args.steps)
    for k in range(args.steps):
        t0 = clock()
        pin.computeAllTerms(m, d, q, v)
        cat_ns[k] = clock() - t0
    s, c = _stats(step_ns), _stats(cat_ns)
    out = {
        "benchmark": "Simulator.step, steady double-support standing, 4 candidate points",
        "steps": args.steps,
        "dt_s": sim.params.dt_s,
        "sim_step": s,
        "computeAllTerms": c,
        "ratio_median": s["median_us"] / c["median_us"],
        "ratio_p99": s["p99_us"] / c["p99_us"],
        "goal_median_us": 30.0,
        "goal_met": s["median_us"] < 30.0,
        "mean_points_in_contact": n_contact / args.steps,
        "solver_paths": solvers,
        "fallen": sim.fallen,
        "python": platform.python_version(),
        "pinocchio": pin.__version__,
        "numpy": np.__version__,
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
