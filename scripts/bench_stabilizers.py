#!/usr/bin/env python
"""Benchmark of one ``decide`` and one ``plan`` call for every stabilizer (not a test).

Population (fixed seed): 1600 states near the desired cycle (p ~ N(p_c, 0.1), q ~ N(q_c, 0.05),
L_prev ~ N(L_c, 0.1)) plus 400 states from the closed-loop SWM trajectories of the Table 3-2
benchmark starts (x_0 = −0.1 with ẋ_0 = 1.253, 1.222, 1.895, 1.786 and the backward start
x_0 = 0.1, ẋ_0 = −1.473) under the optimal controller, cut where |q − q_c| > 1 m,
shuffled. ``plan`` is timed at touchdown (a new step each call, so it
decides) and mid-step (held decision; for S1 this is the CoP law).

Usage: ``python scripts/bench_stabilizers.py [--json] [--n N]``. Goals: median < 20 µs for
S1–S4 and < 300 µs for the optimal controller.
"""

from __future__ import annotations

import json
import math
import random
import statistics
import sys
import time

from pinwalk import (
    check_int,
    make_stabilizer,
    Parser,
    script_entry,
    STABILIZERS,
    step_map,
    StepState,
)

W = math.sqrt(9.8)


def population(n: int, seed: int = 0) -> list[tuple[float, float, float]]:
    rng = random.Random(seed)
    ref = make_stabilizer("s2")
    out = [(rng.gauss(ref.p_c, 0.1), rng.gauss(ref.q_c, 0.05), rng.gauss(ref.L_c, 0.1))
           for _ in range(int(0.8 * n))]
    starts = [(-0.1, 1.253, 0.2), (-0.1, 1.222, 0.2), (-0.1, 1.895, 0.2), (-0.1, 1.786, 0.2),
              (0.1, -1.473, -0.2)]
    opt = make_stabilizer("optimal")
    while len(out) < n:
        for x0, xd0, Lp in starts:
            opt.reset()
            p, q = x0 - xd0 / W, x0 + xd0 / W
            for _ in range(20):
                if abs(q - ref.q_c) > 1.0:           # the optimal controller cannot recover
                    break                            # the S3 start (q_0 = 0.505): stop there
                out.append((p, q, Lp))
                d = opt.decide(p, q, Lp)
                p1, q1 = step_map(p, q, d.L, d.T, W)
                p, q, Lp = float(p1), float(q1), d.L
    out = out[:n]
    rng.shuffle(out)
    return out


def stats(ns: list[int]) -> dict:
    us = sorted(x / 1000.0 for x in ns)
    return {"median_us": round(statistics.median(us), 2),
            "p99_us": round(us[min(len(us) - 1, int(0.99 * len(us)))], 2),
            "max_us": round(us[-1], 2)}


def bench(name: str, states: list[tuple[float, float, float]]) -> dict:
    s = make_stabilizer(name)
    clock = time.perf_counter_ns
    for p, q, Lp in states[:50]:                      # warm-up
        s.decide(p, q, Lp)
    s.reset()
    t_dec = []
    nonconv = 0
    for p, q, Lp in states:
        t0 = clock()
        d = s.decide(p, q, Lp)
        t_dec.append(clock() - t0)
        if d.info.get("converged") is False:
            nonconv += 1
    s.reset()
    t_plan, t_hold = [], []
    for i, (p, q, Lp) in enumerate(states):
        x, xd = 0.5 * (p + q), 0.5 * W * (q - p)
        st0 = StepState(x=x, xd=xd, z_i=0.0, t_i=0.0, step=i + 1, L_prev=Lp)
        t0 = clock()
        s.plan(st0)
        t_plan.append(clock() - t0)
        st1 = StepState(x=x + 0.05, xd=xd, z_i=0.0, t_i=0.1, step=i + 1, L_prev=Lp)
        t0 = clock()
        s.plan(st1)
        t_hold.append(clock() - t0)
    out = {"decide": stats(t_dec), "plan_touchdown": stats(t_plan),
           "plan_midstep": stats(t_hold)}
    if name == "optimal":
        out["not_converged"] = nonconv
    return out


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print JSON only")
    ap.add_argument("--n", type=int, default=2000, help="number of states (default 2000)")
    args = ap.parse_args(argv)
    check_int("--n", args.n, 1, 10**6)
    states = population(args.n)
    res = {"n_states": len(states), "results": {k: bench(k, states) for k in STABILIZERS}}
    goals = {"s1": 20, "s2": 20, "s3": 20, "s4": 20, "optimal": 300}
    res["goals_met"] = {k: res["results"][k]["decide"]["median_us"] < g
                        for k, g in goals.items()}
    if args.json:
        print(json.dumps(res, indent=2))
        return
    for k, r in res["results"].items():
        d, p, h = r["decide"], r["plan_touchdown"], r["plan_midstep"]
        print(f"{k:8s} decide median {d['median_us']:7.2f} us  p99 {d['p99_us']:7.2f} us | "
              f"plan median {p['median_us']:7.2f} us  p99 {p['p99_us']:7.2f} us | "
              f"mid-step {h['median_us']:6.2f} us")
    print(json.dumps(res))


if __name__ == "__main__":
    sys.exit(script_entry(main))
