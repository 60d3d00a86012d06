#!/usr/bin/env python
"""Per-part timing of one control tick of the robot walk (controller + simulator + loop).

Records the inputs of every controller tick and simulator step of a walk (RobotPlant, the "s2"
stabilizer, the benchmark's start), then replays them offline, part by part:

* controller, for the compiled and the NumPy assembly: the Pinocchio calls, the assembly with
  the unconstrained minimiser, what follows it on unconstrained, active-set and ProxSuite
  ticks, and the whole ``WholeBodyController.solve``; for reference, ProxSuite on every tick;
* simulator: the whole ``Simulator.step``, its Pinocchio pass (aba + computeMinverse +
  computeJointJacobians + updateFramePlacements, timed on the same states), the contact solve
  and the fall check;
* the walking loop: wall time per tick of the recorded walk minus the controller and the sim
  (as the walk's signals time them, and around the whole ``wbc.solve`` / ``sim.step`` calls),
  and the loop alone: the walk replayed with the controller and the simulator returning their
  recorded outputs.

The replayed simulator must reproduce the walk bit for bit (a determinism check, printed).

    /tmp/venv/bin/python scripts/profile_tick.py [--steps 6] [--json] [--line] [--check]

``--line`` additionally runs ``line_profiler`` (if installed) over the controller's Pinocchio
block and solve and ``Simulator.step`` and prints the per-line tables. ``--check`` compares every
tick's reduced QP with the un-eliminated QP over (v̇, λ, τ) solved by ProxSuite to 1e-11.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np
import pinocchio as pin

from pinwalk import (
    check_int,
    cycle_initial_state,
    make_stabilizer,
    Parser,
    record_robot_walk,
    RobotPlant,
    script_entry,
    Simulator,
    walk,
    WbcParams,
    WholeBodyController,
)

_WORLD = pin.Convention.WORLD


def _stats(a_us) -> dict[str, float]:
    a = np.asarray(a_us, dtype=float)
    return {"median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99)),
            "mean_us": float(a.mean())}


def record(steps: int):
    """Walk ``steps`` steps; returns (plant-like record, controller inputs, sim inputs with
    the states after each step, the initial state, the loop's wall time per tick)."""
    rec = record_robot_walk(steps, record_signals=True)
    sims = [(tau, f_ext, q, v) for (tau, f_ext), (q, v) in
            zip(rec.sim_inputs, rec.sim_states, strict=True)]
    st = make_stabilizer("s2")
    init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
    # a second, uninstrumented walk for the loop's wall time
    plant2 = RobotPlant()
    t0 = time.perf_counter()
    r2 = walk(plant2, make_stabilizer("s2"), steps, start=init).result
    wall = time.perf_counter() - t0
    ticks = len(r2.signals["t"])
    sig = r2.signals
    loop = {"ticks": ticks, "sim_s": float(sig["t"][-1]), "wall_s": wall,
            "real_time_factor": float(sig["t"][-1]) / wall,
            "wall_per_tick_us": wall / ticks * 1e6,
            "tick_in_walk_median_us": float(np.median(sig["qp_build_us"] + sig["qp_solve_us"])),
            "sim_in_walk_median_us": float(np.median(sig["sim_step_us"]))}
    loop["loop_overhead_mean_us"] = loop["wall_per_tick_us"] - float(
        np.mean(sig["qp_build_us"] + sig["qp_solve_us"] + sig["sim_step_us"]))
    return rec, rec.controller_inputs, sims, (rec.q0, rec.v0), loop


def profile_loop(steps: int, reps: int = 3) -> dict:
    """Loop overhead per tick: (1) a walk timed around the whole controller and simulator calls;
    (2) the loop alone, in walks whose controller and simulator return the outputs recorded in
    (1) (same ticks, no physics or QP); best of ``reps``."""
    pc = time.perf_counter
    st = make_stabilizer("s2")
    init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
    plant = RobotPlant()
    sim, outputs, spent = plant.sim, [], [0.0]
    solve0, step0 = plant.wbc.solve, sim.step

    def solve(q, v, task):
        t0 = pc()
        out = solve0(q, v, task)
        spent[0] += pc() - t0
        outputs.append(out)
        return out

    def step(tau, f_ext=None):
        t0 = pc()
        res = step0(tau, f_ext)
        spent[0] += pc() - t0
        outputs.append((res, sim.q, sim.v, sim.t))
        return res

    plant.wbc.solve, sim.step = solve, step
    t0 = pc()
    r = walk(plant, st, steps, start=init).result
    wall = pc() - t0
    ticks = len(r.signals["t"]) - 1
    alone = []
    for _ in range(reps):
        p2 = RobotPlant()
        replay, sim2 = iter(outputs), p2.sim

        def step2(tau, f_ext=None, replay=replay, sim2=sim2):
            res, sim2.q, sim2.v, sim2.t = next(replay)
            sim2.step_count += 1
            return res

        p2.wbc.solve = lambda q, v, task, replay=replay: next(replay)
        p2.sim.step = step2
        t0 = pc()
        walk(p2, make_stabilizer("s2"), steps, start=init)
        alone.append((pc() - t0) / ticks * 1e6)
    return {"loop_overhead_outside_calls_mean_us": (wall - spent[0]) / ticks * 1e6,
            "loop_alone_per_tick_us": min(alone)}


def check_exact(robot, ctrl) -> dict:
    """Every tick's reduced QP against the un-eliminated problem over (v̇, λ, τ) solved by
    ProxSuite to eps_abs = 1e-11 (cold): the largest cost gap and v̇ / τ differences."""
    w = WholeBodyController(robot)
    dc, dv, dt, n = 0.0, 0.0, 0.0, 0
    for q, v, task in ctrl:
        out = w.solve(q, v, task)
        ref = w.reference_solution(1e-11)
        dc = max(dc, abs(ref["cost_of_solve"] - ref["cost"]) / max(abs(ref["cost"]), 1e-12))
        dv = max(dv, float(np.abs(ref["vdot"] - out.vdot).max()))
        dt = max(dt, float(np.abs(ref["tau"] - out.tau).max()))
        n += 1
    return {"ticks_checked": n, "max_rel_cost_gap": dc, "max_abs_dvdot": dv,
            "max_abs_dtau_Nm": dt}


def profile_controller(robot, ctrl) -> dict:
    """The controller tick by part, per assembly ("compiled" C kernel, "numpy" reference),
    and ProxSuite on every tick for reference."""
    pc = time.perf_counter
    out_d = {"ticks": len(ctrl)}
    for assembly in ("compiled", "numpy"):
        try:
            w = WholeBodyController(robot, WbcParams(assembly=assembly))
        except ValueError as e:  # the extension is not built
            out_d[f"{assembly}: not available"] = str(e)
            continue
        pin_us, build, solve, total, paths = [], [], [], [], []
        for q, v, task in ctrl:
            t0 = pc()
            out = w.solve(q, v, task)
            total.append((pc() - t0) * 1e6)
            pin_us.append(out.pinocchio_time_us)
            build.append(out.build_time_us)
            solve.append(out.solve_time_us)
            paths.append(out.path)
        pa, so, pin_a, build_a = (np.array(paths), np.array(solve), np.array(pin_us),
                                  np.array(build))
        unc = pa == "unconstrained"
        parts = {
            "tick (solve() wall)": _stats(total),
            "pinocchio calls": _stats(pin_a),
            "assembly + unconstrained minimiser": _stats(build_a - pin_a),
            "then, unconstrained ticks (outputs)": _stats(so[unc]) if unc.any() else None,
            "then, active-set ticks (outputs)": _stats(so[pa == "active_set"])
            if (pa == "active_set").any() else None,
            "then, ProxSuite ticks (solve + outputs)": _stats(so[pa == "proxsuite"])
            if (pa == "proxsuite").any() else None,
            "path_counts": {str(k): int(c) for k, c in zip(*np.unique(pa, return_counts=True),
                                                           strict=True)},
            "unconstrained_fraction": float(unc.mean()),
            "ratio_tick_to_pinocchio": float(np.median(total) / np.median(pin_a)),
        }
        out_d.update({f"{assembly}: {k}": v for k, v in parts.items()})
    # reference: ProxSuite on every tick (exact_unconstrained=False)
    w2 = WholeBodyController(robot, WbcParams(exact_unconstrained=False))
    so, iters = [], []
    for q, v, task in ctrl:
        out = w2.solve(q, v, task)
        so.append(out.solve_time_us)
        iters.append(out.iterations)
    out_d["reference, ProxSuite every tick: update + solve + outputs"] = _stats(so)
    out_d["reference, ProxSuite every tick: iterations (median)"] = float(np.median(iters))
    return out_d


def profile_sim(robot, sims, state0) -> dict:
    pc = time.perf_counter
    sim = Simulator(robot)
    sim.reset(*state0)
    t_contact, t_fall = [], []
    # the common step after the Pinocchio pass (free velocity, Delassus, the mode solve):
    # in the C kernel or the NumPy reference, whichever the simulator runs
    step_name = "_step_compiled" if sim.kernel == "compiled" else "_step_numpy"
    sc, cf = getattr(sim, step_name), sim._check_fall

    def solve_contacts(*a):
        t0 = pc()
        r = sc(*a)
        t_contact.append((pc() - t0) * 1e6)
        return r

    def check_fall(*a):
        t0 = pc()
        r = cf(*a)
        t_fall.append((pc() - t0) * 1e6)
        return r

    step_us, states = [], []
    exact = True
    for tau, f_ext, q_ref, v_ref in sims:
        states.append((sim.q.copy(), sim.v.copy(), tau))
        t0 = pc()
        sim.step(tau, f_ext)
        step_us.append((pc() - t0) * 1e6)
        exact &= bool(np.array_equal(sim.q, q_ref) and np.array_equal(sim.v, v_ref))
    # the same steps with the contact solve and the fall check timed (wrappers add ~0.2 us)
    sim2 = Simulator(robot)
    sim2.reset(*state0)
    setattr(sim2, step_name, solve_contacts)
    sim2._check_fall = check_fall
    for tau, f_ext, _, _ in sims:
        sim2.step(tau, f_ext)
    # the Pinocchio pass of a step, on the recorded states
    m, d = sim.model, sim.model.createData()
    tf = np.zeros(m.nv)
    act = robot.actuated_v
    t_pin = []
    for q, v, tau in states:
        tf[act] = tau
        t0 = pc()
        pin.aba(m, d, q, v, tf, _WORLD)
        pin.computeMinverse(m, d)
        pin.computeJointJacobians(m, d)
        pin.updateFramePlacements(m, d)
        t_pin.append((pc() - t0) * 1e6)
    return {"steps": len(sims), "replay_bit_exact": exact, "sim_step": _stats(step_us),
            "pinocchio_pass (aba+Minv+jacobians+frames)": _stats(t_pin),
            f"contact_solve ({step_name})": _stats(t_contact) if t_contact else None,
            "fall_check": _stats(t_fall)}


def line_profile(robot, ctrl, sims, state0) -> None:
    try:
        from line_profiler import LineProfiler
    except ImportError:
        print("line_profiler is not installed (pip install line_profiler)")
        return
    w = WholeBodyController(robot)
    sim = Simulator(robot)
    sim.reset(*state0)
    lp = LineProfiler(WholeBodyController._pinocchio_terms, WholeBodyController.solve,
                      Simulator.step, Simulator._step_compiled, Simulator._step_numpy)
    f, g = lp(w.solve), lp(sim.step)
    for q, v, task in ctrl:
        f(q, v, task)
    for tau, f_ext, _, _ in sims:
        g(tau, f_ext)
    lp.print_stats(output_unit=1e-6)


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=6, help="walking steps recorded (default 6)")
    ap.add_argument("--json", action="store_true", help="print JSON only")
    ap.add_argument("--line", action="store_true", help="also run line_profiler")
    ap.add_argument("--check", action="store_true",
                    help="check every tick's reduced QP against the full QP (ProxSuite, 1e-11)")
    args = ap.parse_args(argv)
    check_int("--steps", args.steps, 1, 1000)
    rec, ctrl, sims, state0, loop = record(args.steps)
    loop.update(profile_loop(args.steps))
    out = {"machine": {"cpus": os.cpu_count(), "loadavg": os.getloadavg()},
           "controller": profile_controller(rec.robot, ctrl),
           "simulator": profile_sim(rec.robot, sims, state0), "walk_loop": loop}
    if args.check:
        out["reduced_vs_full_qp_check"] = check_exact(rec.robot, ctrl)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for part, d in out.items():
            print(f"== {part}")
            for k, v in d.items():
                if v is None:
                    continue
                if isinstance(v, dict):
                    s = "  ".join(f"{kk.replace('_us', '')} {vv:8.2f}" for kk, vv in v.items())
                    print(f"   {k:52s} {s}  [us]")
                else:
                    print(f"   {k:52s} {v}")
    if args.line:
        line_profile(rec.robot, ctrl, sims, state0)


if __name__ == "__main__":
    sys.exit(script_entry(main))
