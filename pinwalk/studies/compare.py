"""Multibody versus point mass: how far the thesis's point-mass stabilizers carry onto the robot.

``pinwalk compare`` runs the same stabilizer from the same initial state on the SWM, the torso
walker and a multibody robot of the registry (:mod:`pinwalk.multibody.catalogue`; default the seven-link
robot, ``--robot talos`` / ``talos_legs``) and reports, with plainly named figures:

* ``step_to_step``: at each touchdown the robot's measured (p_{i,0}, q_{i,0}) against the SWM
  prediction (2-19) from the previous touchdown with the same measured (L_i, T_i) — mean and
  worst error over 20 steps of steady walking (from the cycle);
* ``convergence``: steps to converge from the same perturbed start on the robot and the SWM;
* ``push_tolerance``: the maximum tolerated push ratio (Table 3-2 push, scaled to the plant's
  mass) on the robot beside the torso walker's and the thesis's: the largest ratio of the scan
  0, ``resolution``, …, ``max_ratio`` up to which every ratio is recovered (a scan, not a
  bisection: "recovered" need not be monotone in the push);
  the torso walker is the thesis's (h = 1 m, 50 kg, thesis stabilizers) for every robot;
* ``principal_equation``: the CoP of the contact forces against the Principal Equation (2-2)
  evaluated from Pinocchio's centroidal momentum rate, along the whole walk;
* ``momentum_tracking``: RMS of the achieved (contact-force) minus the reference momentum rate
  on the ticks where no constraint is active (QP solved, CoP at least 1 cm inside the foot).

The robot runs in the simulator of ``--sim``: the project's (``project``, default) or MuJoCo
(``mujoco``, :mod:`pinwalk.multibody.mujoco_sim`). ``--sim both`` is the sim-to-sim comparison
instead (:func:`sim_to_sim`): per stabilizer the same unpushed walk from the cycle in both
simulators, step by step (T_i, L_i, the CoM at each touchdown, the ground force in single
support) with the mean |ΔT_i|, |ΔL_i|, and with ``--push`` each stabilizer's push tolerance in
each simulator and their ratio (MuJoCo / project).

Every robot runs its own gait: the stabilizers, the SWM and the perturbed start use
``catalogue.walker_for/cycle_for/limits_for(robot)`` (the thesis values Froude-scaled to the robot's
CoM height; for the seven-link robot exactly the thesis's), pushes are scaled by robot mass /
50 kg, and the JSON names the robot (``robot``). A walk that falls is a result (``fell``, the
figures of the steps it took), never an error.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass, is_dataclass, replace

import numpy as np

from pinwalk.errors import ParameterError, check_choice, check_int, check_range
from pinwalk.gait import WalkResult, resume, walk
from pinwalk.lipm.step import step_map
from pinwalk.multibody import catalogue
from pinwalk.multibody.model import limit_violations, load_robot
from pinwalk.multibody.mujoco_sim import (
    MujocoParams,
    check_sim_options,
    check_sim_param_items,
    params_from_options,
    simulator_summary,
)
from pinwalk.multibody.simulator import SimParams
from pinwalk.output.files import ensure_out_dir, print_json, write_json
from pinwalk.params import SIMULATORS, PushSpec
from pinwalk.plants.base import InitialState
from pinwalk.plants.robot import RobotPlant, robot_plant_params, robot_wbc_params
from pinwalk.plants.swm import SwmPlant
from pinwalk.plants.torso import TorsoWalker
from pinwalk.stabilizers import STABILIZERS, make_stabilizer
from pinwalk.studies.reproduce import max_push_ratio
from pinwalk.studies.runner import check_controller_overrides, controller_overrides
from pinwalk.studies.scenarios import cycle_initial_state

__all__ = ["CompareConfig", "compare", "step_to_step_errors", "momentum_tracking_rms",
           "principal_equation_residual", "sim_to_sim", "step_by_step"]

THESIS_PUSH = {"s1": 0.9, "s2": 0.5, "s3": 1.3, "s4": 1.4, "optimal": 1.2}
#: scan step of the push tolerances compared between simulators (--sim both), and the
#: finer step of the scan of its last bracket (the tolerances' resolution)
SIM_TO_SIM_RESOLUTION = 0.025
SIM_TO_SIM_REFINE = 0.005
#: --sim both's sensitivity floor: the project's walk against itself from a start this much
#: faster [m/s] (1 mm/s, far below any simulator difference at touchdown): a step-by-step
#: difference between the simulators at the level of this one says nothing about them, only
#: that the closed-loop gait amplifies any small difference that much
SENSITIVITY_DXD_MPS = 1e-3


#: steadiness tolerance of the convergence count [m]: a perturbed start (q + 3.2 cm) is inside
#: the benchmark's ±5 cm band from the first step, so "converged" here also asks every later
#: step start to be within 2 cm of the last one in p and q
CONVERGE_TOL_M = 0.02


@dataclass(frozen=True)
class CompareConfig:
    """Settings of the comparison.

    Attributes:
        stabilizers: which laws to compare (registry names).
        n_steps: steps per walk. perturb_xd: the perturbed start is the cycle start with the
            CoM velocity raised by this [m/s] (q raised by perturb_xd/ω = 3.2 cm). At 0.15 m/s
            the deadbeat S2/S4 ask the robot for a 0.69 m first step (a 1.19 m swing in
            0.35 s) and it falls — a robot limit, reported, not hidden.
        push: also scan for the maximum tolerated push ratio (expensive on the robot).
        resolution, max_ratio: of the push scan (grid 0, resolution, …, max_ratio).
        optimal_replan: replanning of the optimal controller (continuous: its U(T, L, t)).
        robot: registered robot name (:data:`pinwalk.multibody.catalogue.ROBOTS`); its gait
            comes from ``catalogue.walker_for/cycle_for/limits_for``.
        sim: simulator of the robot, "project" or "mujoco"; "both" = :func:`sim_to_sim`.
        sim_params: the robot simulator's :class:`~pinwalk.multibody.simulator.SimParams`
            (either simulator; None: the defaults). mujoco_params: MuJoCo's
            :class:`~pinwalk.multibody.mujoco_sim.MujocoParams` (sim "mujoco" or "both").
        armature: the robot model with its actuators' reflected rotor inertia
            (``load_robot(..., armature=True)``); default on (False: the rigid-body robot).
        wbc_overrides, plant_overrides: fields of the robot's
            :class:`~pinwalk.multibody.wbc.WbcParams` and
            :class:`~pinwalk.plants.robot.RobotPlantParams` set over its description's
            (None: the description's; ``--wbc-param``, ``--plant-param``).
    """

    stabilizers: tuple[str, ...] = ("s2", "s4", "optimal")
    n_steps: int = 20
    perturb_xd: float = 0.10
    push: bool = False
    resolution: float = 0.1
    max_ratio: float = 3.0
    optimal_replan: str = "continuous"
    robot: str = "seven_link"
    sim: str = "project"
    sim_params: SimParams | None = None
    mujoco_params: MujocoParams | None = None
    armature: bool = True
    wbc_overrides: dict | None = None
    plant_overrides: dict | None = None

    def __post_init__(self) -> None:
        check_choice("robot", self.robot, catalogue.robot_names())
        check_controller_overrides("robot", self.wbc_overrides, self.plant_overrides)
        check_choice("--sim", self.sim, (*SIMULATORS, "both"))
        check_sim_options("robot", self.sim, self.sim_params, self.mujoco_params)
        for s in self.stabilizers:
            check_choice("stabilizer", s, STABILIZERS)
        check_int("--steps", self.n_steps, 2, 10000)
        check_range("--perturb-xd", self.perturb_xd, -1.0, 1.0, unit="m/s")


def step_to_step_errors(res: WalkResult) -> np.ndarray:
    """(n, 2) errors (p, q) of each measured step start against (2-19) from the previous one
    with the measured (L, T); only steps of the stabilizer (not the stop steps)."""
    out = []
    last = res.n_steps or res.steps[-1].i
    for a, b in zip(res.steps[:-1], res.steps[1:], strict=False):
        if a.complete and b.i <= last:
            p, q = step_map(a.p0, a.q0, a.L, a.T, res.omega)
            out.append((b.p0 - float(p), b.q0 - float(q)))
    return np.array(out).reshape(-1, 2)


def principal_equation_residual(res: WalkResult, M: float, g: float) -> float:
    """max |CoP(contact forces) − (2-2)(centroidal momentum rate)| over loaded ticks [m]."""
    s = res.signals
    dt = np.diff(s["t"])
    Lx, Lz = M * np.diff(s["xd"]) / dt, M * np.diff(s["yd"]) / dt
    Hd = np.diff(s["H"]) / dt
    z = s["x"][:-1] + (Hd - s["y"][:-1] * Lx) / (M * g + Lz)
    cop = s["cop"][1:]
    loaded = (s["contact_forces"][1:, :, 1].sum(1) > 0.1 * M * g) & ~s["push"][1:]
    loaded &= np.isfinite(cop)
    return float(np.max(np.abs(z[loaded] - cop[loaded]))) if loaded.any() else math.nan


def momentum_tracking_rms(res: WalkResult, M: float, g: float, margin_m: float = 0.01,
                          foot_half_m: float = 0.11, transfer_s: float = 0.06) -> dict:
    """RMS of achieved − reference momentum rate (x, z in N) on unconstrained ticks: QP
    solved, no push, single support (``t_i ≥ transfer_s``: the touchdown impact and the
    double-support transfer are contact switching, not tracking), CoP ``margin_m`` inside the
    foot (the CoP limit inactive)."""
    s = res.signals
    f = s["contact_forces"]
    ach = np.stack([f[:, :, 0].sum(1), f[:, :, 1].sum(1) - M * g], axis=1)
    ref = s["hdot_ref"][:, :2]
    free = (s["qp_status"] == 0) & ~s["push"] & np.isfinite(s["cop"])
    free &= np.abs(s["cop"] - (s["z_i"] + s["dz"])) < foot_half_m - margin_m
    free &= s["t_i"] >= transfer_s
    free[0] = False
    e = (ach - ref)[free]
    return {"rms_x_N": float(np.sqrt(np.mean(e[:, 0] ** 2))) if len(e) else math.nan,
            "rms_z_N": float(np.sqrt(np.mean(e[:, 1] ** 2))) if len(e) else math.nan,
            "ticks": int(free.sum()), "fraction_of_walk": float(free.mean())}


def _stab(name: str, cfg: CompareConfig, gait: dict | None = None):
    """Stabilizer ``name`` on the robot's gait (``gait`` = cycle, walker, limits; None = the
    thesis's, for the torso walker)."""
    replan = cfg.optimal_replan if name == "optimal" else "touchdown"
    return make_stabilizer(name, replan=replan, **(gait or {}))


def _perturbed(st, dxd: float) -> InitialState:
    c = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
    return InitialState(x0=c.x0, xd0=c.xd0 + dxd, z_swing=c.z_swing, z_stance=c.z_stance)


def _max_push(make_plant, name: str, cfg: CompareConfig, mass_kg: float,
              gait: dict | None = None, refine: float | None = None,
              scan: list | None = None) -> float | None:
    """Largest push ratio (of the mass-scaled Table 3-2 push) of the scan 0, resolution, …,
    max_ratio such that every ratio up to it is recovered (None if not even the unpushed walk
    is); the scan stops at the first failure, which fixes the answer. ``refine``: then the
    bracket between the last recovered ratio and that failure is scanned at this finer step
    (again up to its first failure), so the answer has the resolution ``refine``. The pushed
    walks continue from one snapshot of the walk at the push step
    (:func:`pinwalk.gait.resume`, bit for bit the whole walk). ``scan``: a list that gets
    the (ratio, recovered) pairs walked."""
    st = _stab(name, cfg, gait)
    init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
    step = 7
    base = walk(make_plant(), st, init, step, snapshot_step=step, record_signals=False)

    def recovered(r: float) -> bool:
        if base.snapshot is None:  # (ended before the push step)
            return False
        push = PushSpec(ratio=r * mass_kg / 50.0, step=step) if r > 0 else None
        ok = resume(base.snapshot, cfg.n_steps, push, record_signals=False).recovered
        if scan is not None:
            scan.append((r, ok))
        return ok

    n = int(math.floor(cfg.max_ratio / cfg.resolution + 1e-9))
    ratios = [round(k * cfg.resolution, 9) for k in range(n + 1)]
    rec = []
    for r in ratios:
        rec.append(recovered(r))
        if not rec[-1]:
            break
    best = max_push_ratio(ratios[:len(rec)], rec)
    if refine is None or best is None or len(rec) == len(ratios):
        return best
    finest = best
    for k in range(1, int(round(cfg.resolution / refine))):
        r = round(best + k * refine, 9)
        if not recovered(r):
            break
        finest = r
    return finest


def _robot_plant(robot, walker, cfg: CompareConfig, sim: str) -> RobotPlant:
    """The robot plant in simulator ``sim`` with the configuration's simulator parameters."""
    return RobotPlant(robot, walker, sim=(cfg.mujoco_params or sim) if sim == "mujoco" else sim,
                      sim_params=cfg.sim_params,
                      wbc=robot_wbc_params(robot, **(cfg.wbc_overrides or {})),
                      params=robot_plant_params(robot, **(cfg.plant_overrides or {})))


def _gait(robot) -> dict:
    return {"cycle": catalogue.cycle_for(robot), "walker": catalogue.walker_for(robot),
            "limits": catalogue.limits_for(robot)}


def _limit_counts(res: WalkResult, robot) -> dict:
    """The joint-limit counts of a robot walk (:func:`limit_violations`) and the largest
    position excess over the joints [rad] (MuJoCo's limits are soft)."""
    lim = limit_violations(res.signals, robot)
    out = {k: v for k, v in lim.items() if not isinstance(v, dict)}
    out["max_position_excess_rad"] = max(lim["max_position_excess_rad"].values())
    return out


#: landing diagnostics (:func:`landings`): the landing foot's slide is measured over this
#: long after the touchdown tick [s], its unloaded ticks over this long [s]
LANDING_SLIDE_S, LANDING_BOUNCE_S = 0.05, 0.01


def landings(res: WalkResult, robot) -> dict[int, dict]:
    """How each foot landed (the tick-level causes of a step-by-step difference between
    simulators), per step ``i`` >= 2 that starts with a touchdown: ``first_point`` — which of
    the landing foot's points carries force in the touchdown tick ("heel", "toe", "both");
    ``foot_vx_mps`` — the sole's horizontal speed in the tick before; ``slide_m`` — how far the
    sole centre moves in x over :data:`LANDING_SLIDE_S` after the touchdown (the project's
    rigid contact stops a foot in 1-2 ticks; a soft contact lets it slide while the force
    builds up); ``unloaded_ticks`` — ticks of :data:`LANDING_BOUNCE_S` after the touchdown in
    which neither point of the landing foot carries 1 N (a bounce, or the heel-toe seesaw of
    a heel-only first contact that the stance-foot QP then drives)."""
    s = res.signals
    t = np.asarray(s["t"])
    if len(t) < 2:
        return {}
    dt = float(t[1] - t[0])
    F, Q, V, left = (np.asarray(s[k]) for k in ("contact_forces", "robot_q", "robot_v",
                                                  "stance_left"))
    n_slide, n_bounce = int(round(LANDING_SLIDE_S / dt)), int(round(LANDING_BOUNCE_S / dt))
    out = {}
    for r in res.steps[1:]:
        k = int(np.searchsorted(t, r.t_start_s - 1e-9))  # the touchdown tick's state
        if k < 1 or k + n_slide >= len(t):
            continue
        side = "right" if left[k - 1] else "left"  # (the stance before the touchdown)
        pts = [0, 1] if side == "left" else [2, 3]
        fz = F[:, pts, 1]
        loaded = fz[k] > 1.0
        out[r.i] = {
            "first_point": "both" if loaded.all() else "heel" if loaded[0] else "toe"
            if loaded[1] else "none",
            "foot_vx_mps": float(robot.foot_velocities(Q[k - 1], V[k - 1])[side][0]),
            "slide_m": float(robot.sole_pose(Q[k + n_slide], side)[0]
                             - robot.sole_pose(Q[k], side)[0]),
            "unloaded_ticks": int(np.sum(fz[k + 1: k + 1 + n_bounce].max(axis=1) < 1.0))}
    return out


def _landing_means(d: dict[int, dict]) -> dict:
    vals = list(d.values())
    if not vals:
        return {}
    return {"landings": len(vals),
            "mean_abs_slide_m": float(np.mean([abs(v["slide_m"]) for v in vals])),
            "max_abs_slide_m": float(np.max([abs(v["slide_m"]) for v in vals])),
            "mean_unloaded_ticks": float(np.mean([v["unloaded_ticks"] for v in vals])),
            "first_point": {p: sum(v["first_point"] == p for v in vals)
                            for p in ("heel", "toe", "both", "none")}}


def step_by_step(a: WalkResult, b: WalkResult, ds_s: float, robot=None) -> dict:
    """Two walks of the same stabilizer from the same start compared step by step: per step
    T_i [s], L_i [m], the CoM (x, z) [m] and velocity x [m/s] at the step's touchdown, the mean
    ground force (f_x, f_z) [N] in single support (``t_i >= ds_s``); the mean and max |ΔT_i|,
    |ΔL_i| over the steps both completed (and each one's |ΔL_i|), and the RMS of the
    tick-by-tick ground-force difference in single support (ticks aligned by the time in the
    step). With ``robot``
    (the walks' :class:`~pinwalk.multibody.model.Robot`) each row also has ``landing``, the
    two walks' :func:`landings` of that step, and the result their means (``landings``)."""
    def touchdown_state(res: WalkResult) -> dict[int, tuple]:
        s = res.signals
        t = np.asarray(s["t"])
        out = {}
        for r in res.steps:
            k = min(int(np.searchsorted(t, r.t_start_s - 1e-9)), len(t) - 1)
            out[r.i] = (float(s["x"][k]), float(s["y"][k]), float(s["xd"][k]))
        return out

    def stance_forces(res: WalkResult) -> dict[int, np.ndarray]:
        s = res.signals
        f = np.asarray(s["contact_forces"]).sum(axis=1)
        step, ti = np.asarray(s["step"]), np.asarray(s["t_i"])
        return {r.i: f[(step == r.i) & (ti >= ds_s)] for r in res.steps}

    rows, dT, dL, df = [], [], [], []
    ca, cb = touchdown_state(a), touchdown_state(b)
    fa, fb = stance_forces(a), stance_forces(b)
    last = min(a.n_steps or a.steps[-1].i, b.n_steps or b.steps[-1].i)
    sb = {r.i: r for r in b.steps}
    la, lb = (landings(a, robot), landings(b, robot)) if robot is not None else ({}, {})
    for ra in a.steps:
        rb = sb.get(ra.i)
        if rb is None or ra.i > last:
            continue
        row = {"i": ra.i, "T_s": [ra.T, rb.T], "L_m": [ra.L, rb.L],
               "com_touchdown": {"x_m": [ca[ra.i][0], cb[rb.i][0]],
                                 "z_m": [ca[ra.i][1], cb[rb.i][1]],
                                 "xd_mps": [ca[ra.i][2], cb[rb.i][2]]},
               "single_support_force_N": [fa[ra.i].mean(axis=0).tolist() if len(fa[ra.i])
                                          else None,
                                          fb[rb.i].mean(axis=0).tolist() if len(fb[rb.i])
                                          else None]}
        if ra.i in la or ra.i in lb:
            row["landing"] = [la.get(ra.i), lb.get(ra.i)]
        rows.append(row)
        if ra.complete and rb.complete:
            dT.append(abs(ra.T - rb.T))
            dL.append(abs(ra.L - rb.L))
            n = min(len(fa[ra.i]), len(fb[rb.i]))
            if n:
                df.append(fa[ra.i][:n] - fb[rb.i][:n])
    dT, dL = np.array(dT), np.array(dL)
    e = np.concatenate(df) if df else np.zeros((0, 2))
    extra = {"landings": [_landing_means(la), _landing_means(lb)]} if robot is not None else {}
    # abs_dL_by_step_m: |ΔL_i| of each compared step, in order (whether a difference stays at
    # its first size or grows from step to step, a chaotic walk, is what bounds an agreement)
    return {"steps": rows, "compared_steps": len(dT), **extra,
            "abs_dL_by_step_m": dL.tolist(),
            "mean_abs_dT_s": float(dT.mean()) if len(dT) else math.nan,
            "max_abs_dT_s": float(dT.max()) if len(dT) else math.nan,
            "mean_abs_dL_m": float(dL.mean()) if len(dL) else math.nan,
            "max_abs_dL_m": float(dL.max()) if len(dL) else math.nan,
            "single_support_force_rms_N": {
                "x": float(np.sqrt(np.mean(e[:, 0] ** 2))) if len(e) else math.nan,
                "z": float(np.sqrt(np.mean(e[:, 1] ** 2))) if len(e) else math.nan}}


def sim_to_sim(cfg: CompareConfig, progress: bool = False) -> dict:
    """``--sim both``: per stabilizer the same unpushed walk from the cycle in the project's
    simulator and in MuJoCo (:func:`step_by_step`, each walk's completion, fall and joint-limit
    counts), the sensitivity floor (the project's walk against its own from a start
    :data:`SENSITIVITY_DXD_MPS` faster; its |ΔL_i| per step in ``abs_dL_by_step_m``), and with
    ``cfg.push`` the push tolerance of each stabilizer in each simulator, scanned at
    :data:`SIM_TO_SIM_RESOLUTION` and its last bracket at :data:`SIM_TO_SIM_REFINE`, and their
    ratio MuJoCo / project (the issue's goal: >= 0.8)."""
    robot = load_robot(cfg.robot, armature=cfg.armature)
    gait = _gait(robot)
    walker = gait["walker"]
    plants = {name: (lambda name=name: _robot_plant(robot, walker, cfg, name))
              for name in SIMULATORS}
    out: dict = {"simulators": {n: simulator_summary(f().sim) for n, f in plants.items()}}
    rows = {}
    for name in cfg.stabilizers:
        walks = {}
        for sim, make in plants.items():
            st = _stab(name, cfg, gait)
            init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
            walks[sim] = walk(make(), st, init, cfg.n_steps, progress=progress)
        a, b = walks["project"], walks["mujoco"]
        st = _stab(name, cfg, gait)
        init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
        near = walk(plants["project"](), st, replace(init, xd0=init.xd0 + SENSITIVITY_DXD_MPS),
                    cfg.n_steps)
        row = {sim: {"completed_steps": len(w.completed_steps), "fell": w.fell,
                     "numerical_failure": w.numerical_failure,
                     "fall_reason": w.fall_reason, "steps_to_converge": w.steps_to_converge,
                     "qp_fallback_ticks": int(np.sum(w.signals["qp_fallback"])),
                     "joint_limits": _limit_counts(w, robot)}
               for sim, w in walks.items()}
        ds_s = plants["project"]().params.ds_s
        row["step_by_step"] = step_by_step(a, b, ds_s, robot)
        floor = step_by_step(a, near, ds_s)
        row["sensitivity_floor"] = {"dxd0_mps": SENSITIVITY_DXD_MPS,
                                    **{k: v for k, v in floor.items() if k != "steps"}}
        rows[name] = row
    out["walks"] = rows
    if cfg.push:
        M = plants["project"]().M
        out["push_tolerance"] = {}
        # a ratio of two scans needs a finer step than the comparison's 0.1: at a
        # tolerated ratio of 0.5 a 0.1 step alone is 20 % of it, and at S2's 0.125 one
        # 0.025 step is; so the scan at 0.025 is refined in its last bracket to 0.005
        fine = replace(cfg, resolution=min(cfg.resolution, SIM_TO_SIM_RESOLUTION))
        out["push_resolution"] = SIM_TO_SIM_REFINE
        out["push_scan_step"] = fine.resolution
        for name in cfg.stabilizers:
            pt, scans = {}, {}
            for sim, make in plants.items():
                scans[sim] = []
                pt[sim] = _max_push(make, name, fine, M, gait, refine=SIM_TO_SIM_REFINE,
                                    scan=scans[sim])
            pt["scans"] = {sim: [[r, ok] for r, ok in sc] for sim, sc in scans.items()}
            pt["ratio"] = (pt["mujoco"] / pt["project"] if pt["project"] and pt["mujoco"]
                           is not None else math.nan)
            out["push_tolerance"][name] = pt
    return out


def compare(cfg: CompareConfig = CompareConfig(), progress: bool = False) -> dict:
    """Run the comparison (see the module docstring); returns a JSON-ready dict."""
    t0 = time.perf_counter()
    out: dict = {"config": {k: (list(v) if isinstance(v, tuple) else asdict(v)
                                if is_dataclass(v) else v) for k, v in cfg.__dict__.items()}}
    if cfg.sim == "both":
        out.update(sim_to_sim(cfg, progress))
        out["runtime_s"] = time.perf_counter() - t0
        return out
    robot = load_robot(cfg.robot, armature=cfg.armature)
    gait = _gait(robot)
    walker = gait["walker"]

    def make_robot_plant() -> RobotPlant:
        return _robot_plant(robot, walker, cfg, cfg.sim)

    robot_plant = make_robot_plant()
    out["simulator"] = simulator_summary(robot_plant.sim)
    M, g = robot_plant.M, robot_plant.walker.g
    lim = gait["limits"]
    out["robot"] = {"name": robot.name, "mass_kg": M, "com_height_m": robot.com_height,
                    "armature_kgm2": [float(a) for a in robot.armature],
                    "cycle": {"L_c": gait["cycle"].L_c, "T_c": gait["cycle"].T_c},
                    "limits": {"L_max": lim.L_max, "V_max": lim.V_max, "T_0": lim.T_0,
                               "dz_min": lim.dz_min, "dz_max": lim.dz_max},
                    "push_scale": M / 50.0}
    st = _stab("s2", cfg, gait)
    steady = walk(robot_plant, st, cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega),
                  cfg.n_steps, progress=progress)
    e = np.abs(step_to_step_errors(steady))
    out["step_to_step"] = {
        "stabilizer": "s2", "steps": len(e), "fell": steady.ended_early,
        "fall_reason": steady.fall_reason, "steps_walked": len(steady.completed_steps),
        "mean_m": float(e[:, 1].mean()) if len(e) else math.nan,
        "max_m": float(e[:, 1].max()) if len(e) else math.nan,
        "mean_p_m": float(e[:, 0].mean()) if len(e) else math.nan,
        "max_p_m": float(e[:, 0].max()) if len(e) else math.nan,
        "robot_pq": [[s.p0, s.q0] for s in steady.steps],
        "swm_predicted_pq": [[s.p0 - d[0], s.q0 - d[1]] for s, d in
                             zip(steady.steps[1:], step_to_step_errors(steady), strict=False)],
    }
    out["step_to_step"]["joint_limits"] = {
        k: v for k, v in limit_violations(steady.signals, robot).items()
        if not isinstance(v, dict)}
    out["principal_equation"] = {"max_m": principal_equation_residual(steady, M, g)}
    out["momentum_tracking"] = momentum_tracking_rms(
        steady, M, g, foot_half_m=min(-lim.dz_min, lim.dz_max))
    conv = {}
    for name in cfg.stabilizers:
        stab = _stab(name, cfg, gait)
        init = _perturbed(stab, cfg.perturb_xd)
        # convergence counted finely: also steady within CONVERGE_TOL_M in p and q
        rr = walk(make_robot_plant(), stab, init, cfg.n_steps, record_signals=False,
                  progress=progress, tol_m=CONVERGE_TOL_M)
        rs = walk(SwmPlant(walker, mass_kg=M), _stab(name, cfg, gait), init, cfg.n_steps,
                  record_signals=False, tol_m=CONVERGE_TOL_M)
        conv[name] = {"robot": rr.steps_to_converge, "swm": rs.steps_to_converge,
                      "robot_fell": rr.ended_early, "within_one_step": (
                          rr.steps_to_converge is not None and rs.steps_to_converge is not None
                          and abs(rr.steps_to_converge - rs.steps_to_converge) <= 1)}
    out["convergence"] = conv
    if cfg.push:
        pt = {}
        for name in cfg.stabilizers:
            pt[name] = {"robot": _max_push(make_robot_plant, name, cfg, M, gait),
                        "torso": _max_push(TorsoWalker, name, cfg, 50.0),
                        "thesis": THESIS_PUSH.get(name)}
        out["push_tolerance"] = pt
    out["runtime_s"] = time.perf_counter() - t0
    out["_steady_walk"] = steady
    return out


def phase_plane_figure(res: dict):
    """The robot's and the SWM's (p, q) per step on one phase plane (the README figure):
    left the whole walk with the in-step paths, right a zoom on the step starts, where each
    robot touchdown (dot) sits next to the SWM's prediction from the previous one (cross)."""
    from pinwalk.output import plots  # lazy: matplotlib only when the figure is drawn

    steady: WalkResult = res["_steady_walk"]
    fig = plots.walk_phase_plane(steady, "robot, S2: measured paths")
    ax = fig.axes[0]
    pr = np.array(res["step_to_step"]["robot_pq"])
    ps = np.array(res["step_to_step"]["swm_predicted_pq"])
    fig.set_size_inches(12.0, 6.0)
    ax.set_position([0.05, 0.1, 0.42, 0.8])
    if ax.get_legend() is not None:  # inside its panel: outside right it would cover the zoom
        ax.legend(loc="upper left", fontsize=7, framealpha=0.9)
    az = fig.add_axes([0.55, 0.1, 0.42, 0.8])
    az.plot(pr[:, 0], pr[:, 1], "o", color="#1f77b4", ms=6, label="robot (p_{i,0}, q_{i,0})")
    if len(ps):
        az.plot(ps[:, 0], ps[:, 1], "x", color="#d62728", ms=8,
                label="SWM prediction (2-19) from the previous touchdown")
        for a, b in zip(pr[1:], ps, strict=False):
            az.plot([a[0], b[0]], [a[1], b[1]], "-", color="0.6", lw=0.6)
    az.plot([steady.p_c], [steady.q_c], "*", color="k", ms=12, label="desired cycle (p_c, q_c)")
    e = res["step_to_step"]
    az.set_title(f"step starts (zoom): q error mean {100 * e['mean_m']:.2f} cm, "
                 f"max {100 * e['max_m']:.2f} cm")
    az.set_xlabel("convergent component p [m]")
    az.set_ylabel("divergent component q [m]")
    az.grid(True, lw=0.3)
    az.legend(loc="best", fontsize=8)
    return fig


def _print_sim_to_sim(res: dict, out, as_json: bool) -> int:
    if out is not None:
        write_json(out / "compare.json", res)
    if as_json:
        print_json(res)
        return 0
    mj = res["simulators"]["mujoco"]
    print(f"sim-to-sim: project simulator vs MuJoCo {mj['version']} (timestep "
          f"{1e3 * mj['timestep_s']:g} ms, solref {mj['solref']}, solimp {mj['solimp']}, "
          f"impratio {mj['impratio']:g}, {mj['cone']} cone)")
    print(f"{'stabilizer':<14} {'steps':>9} {'conv':>7} {'mean|dT|':>9} {'max|dT|':>8} "
          f"{'mean|dL|':>9} {'max|dL|':>8} {'floor dT/dL':>14} {'push':>13} {'ratio':>6}")
    for name, w in res["walks"].items():
        sb = w["step_by_step"]
        pt = res.get("push_tolerance", {}).get(name)
        push = "/".join("-" if pt[k] is None else f"{pt[k]:.3f}"
                        for k in ("project", "mujoco")) if pt else "-"
        ratio = f"{pt['ratio']:.2f}" if pt else "-"
        steps = f"{w['project']['completed_steps']}/{w['mujoco']['completed_steps']}"
        conv = f"{w['project']['steps_to_converge']}/{w['mujoco']['steps_to_converge']}"
        fl = w["sensitivity_floor"]
        floor = f"{1e3 * fl['mean_abs_dT_s']:.1f}ms/{1e3 * fl['mean_abs_dL_m']:.1f}mm"
        print(f"{name:<14} {steps:>9} {conv:>7} {1e3 * sb['mean_abs_dT_s']:>7.1f}ms "
              f"{1e3 * sb['max_abs_dT_s']:>6.1f}ms {1e3 * sb['mean_abs_dL_m']:>7.1f}mm "
              f"{1e3 * sb['max_abs_dL_m']:>6.1f}mm {floor:>14} {push:>13} {ratio:>6}")
    print("(steps, conv: completed steps and steps to converge, project/MuJoCo; floor: mean "
          f"|dT|, |dL| of the project's walk against its own from a start "
          f"{1e3 * SENSITIVITY_DXD_MPS:g} mm/s faster; push: max tolerated Table 3-2 push "
          "ratio, project/MuJoCo)")
    return 0


def cmd_compare(args) -> int:
    """``pinwalk compare``: see ``pinwalk compare --help``."""
    names = tuple(s.strip() for s in args.stabilizer.split(",") if s.strip())
    if not names:
        raise ParameterError("--stabilizer is empty; give a comma list of stabilizer names")
    check_sim_param_items(args.sim, args.sim_param)
    cfg = CompareConfig(stabilizers=names, n_steps=args.steps, perturb_xd=args.perturb_xd,
                        push=args.push, robot=args.robot, sim=args.sim,
                        sim_params=params_from_options(SimParams, args.sim_param,
                                                       "--sim-param"),
                        mujoco_params=params_from_options(MujocoParams, args.mujoco_param,
                                                          "--mujoco-param"),
                        armature=args.armature is not False,
                        **controller_overrides(args.wbc_param, args.plant_param))
    out = ensure_out_dir(args.out, args.force)  # after the checks: nothing written on bad input
    res = compare(cfg, progress=not args.json)
    if cfg.sim == "both":
        return _print_sim_to_sim(res, out, args.json)
    if out is not None:
        from pinwalk.output import plots  # lazy: matplotlib only when the figure is drawn

        res["figure"] = str(plots.save(phase_plane_figure(res), out / "compare_phase_plane.png"))
    res.pop("_steady_walk")
    if out is not None:
        write_json(out / "compare.json", res)
    if args.json:
        print_json(res)
        return 0
    s = res["step_to_step"]
    rb = res["robot"]
    print(f"robot {rb['name']}: {rb['mass_kg']:.1f} kg, h = {rb['com_height_m']:.3f} m, cycle "
          f"L_c = {rb['cycle']['L_c']:.3f} m, T_c = {rb['cycle']['T_c']:.3f} s; simulator "
          f"{res['simulator']['name']}")
    if s["fell"]:
        print(f"steady walk (S2 from the cycle) FELL after {s['steps_walked']} steps: "
              f"{s['fall_reason']}")
    print(f"step-to-step (S2, {s['steps']} touchdowns): q error mean {100 * s['mean_m']:.2f} cm,"
          f" max {100 * s['max_m']:.2f} cm; p error mean {100 * s['mean_p_m']:.2f} cm")
    print(f"Principal Equation (2-2) residual along the walk: max "
          f"{1000 * res['principal_equation']['max_m']:.2f} mm")
    mt = res["momentum_tracking"]
    print(f"momentum-rate tracking (single support, no constraint active, "
          f"{100 * mt['fraction_of_walk']:.0f} % of ticks): RMS x {mt['rms_x_N']:.1f} N, "
          f"z {mt['rms_z_N']:.1f} N")
    for k, v in res["convergence"].items():
        print(f"convergence {k}: robot {v['robot']} steps, SWM {v['swm']} steps"
              f"{' (robot fell)' if v['robot_fell'] else ''}")
    for k, v in res.get("push_tolerance", {}).items():
        print(f"max push {k}: robot {100 * v['robot']:.0f} %, torso {100 * v['torso']:.0f} %, "
              f"thesis {100 * v['thesis']:.0f} %" if v["thesis"] else f"max push {k}: {v}")
    if out is not None:
        print(f"figure: {res['figure']}", file=sys.stderr)
    return 0
