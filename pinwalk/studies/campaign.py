"""The push campaign of the physical-validity issue: random pushed robot walks, checked.

A campaign is ``cases`` walks of the multibody robot (``pinwalk walk --plant robot``: standing
start, the stabilizer's default replanning), case ``i`` drawn from the seeded generator
``numpy.random.default_rng([seed, i])`` — so a case does not depend on how many there are, and
a longer campaign extends a shorter one: a stabilizer (uniform over ``stabilizers``), a push
ratio (uniform in [0, ``push_ratio_max``] times the mass-scaled Table 3-2 impulse, as
``pinwalk walk --push``), a push step (uniform integer in [``push_step_min``,
``push_step_max``]) and a push start in that step (uniform in [0, ``push_t_max_s``] s).

Each walk logs every tick, and :func:`check_walk` reports, from that log and the robot's URDF
limits (``Robot.q_min``, ``q_max``, ``v_max``; DESIGN §1.2):

* ticks with a joint more than ``q_tol_rad`` outside its position range, or more than
  ``v_tol`` (a fraction) above its velocity limit, per joint, and the worst excess; those
  within 20 ms after a touchdown impact also apart (an inelastic impact changes the joint
  velocities within one step; :func:`pinwalk.multibody.model.limit_violations`);
* the speed governor's work (the simulator's speed rows, ``SimParams.velocity_limits``):
  ticks it brakes a joint, ticks its braking exceeds the joint's effort limit (what a real
  drive of that effort could not give alone) and the largest braking / effort ratio;
* QP fallback ticks by solver status (the ``qp_status`` / ``qp_fallback`` signals of
  :class:`~pinwalk.plants.robot.RobotPlant`);
* the outcome: recovered, not recovered, fell — with the fall's cause — or a numerical
  failure (:func:`pinwalk.studies.sweep.fall_kind`).

Results are resumable: one JSONL line per case in ``<out>/campaign.jsonl`` after a header with
every parameter (the sweep's store, :mod:`pinwalk.studies.store`); the walks run on the Dask
engine (:mod:`pinwalk.studies.cluster`); :func:`report` sums them up (``report.json``).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

import numpy as np

from pinwalk.errors import ParameterError, check_choice, check_range
from pinwalk.gait import walk
from pinwalk.multibody.catalogue import ROBOTS
from pinwalk.multibody.model import limit_violations, load_robot
from pinwalk.multibody.simulator import FALL_KINDS
from pinwalk.output.files import write_json
from pinwalk.plants.robot import QP_STATUS_CODES
from pinwalk.stabilizers import STABILIZERS
from pinwalk.studies.cluster import ClusterSpec, Engine, Job, worker_cache
from pinwalk.studies.runner import (
    WalkSpec,
    check_controller_overrides,
    controller_overrides,
    prepare,
)
from pinwalk.studies.store import append_rows, open_results
from pinwalk.studies.sweep import NUMERICAL_FAILURE, fall_kind

__all__ = ["CampaignConfig", "CaseDraw", "campaign_cases", "check_walk", "fall_kind",
           "rerun_command", "run_campaign", "controller_overrides", "report", "GOALS",
           "PHYSICAL_FALLS", "FORMAT_VERSION"]

#: 3: the speed governor's work (the hard speed rows, on by default); 2: limit ticks near
#: touchdown impacts; falls named as the simulator's
FORMAT_VERSION = 3
#: fall kinds with a physical cause (a body on the ground, the pelvis low: the simulator's
#: ``FALL_KINDS``, DESIGN §1.2); the others (diverged, stalled, ...) are not physical causes
PHYSICAL_FALLS = FALL_KINDS
#: logged qp_status code -> name (``QP_STATUS_CODES``; 99 another status, -1 no tick yet)
_STATUS_NAME = {v: k for k, v in QP_STATUS_CODES.items()} | {99: "other", -1: "no_tick"}


@dataclass(frozen=True)
class CampaignConfig:
    """Everything that determines a campaign's cases and checks (module docstring).

    Attributes:
        seed: generator seed, 0…2^63−1. cases: number of walks, 1…10^6.
        stabilizers: the stabilizers drawn from (:data:`pinwalk.stabilizers.STABILIZERS`).
        push_ratio_max: largest push ratio, (0, 1000] (Table 3-2 impulse multiples).
        push_step_min, push_step_max: range of the push step, 1 ≤ min ≤ max < steps.
        push_t_max_s: latest push start in the step [s], [0, 10].
        steps: steps per walk, 2…10000. robot: robot of the catalogue. dt: tick [s].
        q_tol_rad: a tick counts as outside a position limit beyond this [rad], [0, 1].
        v_tol: ... and above a velocity limit by more than this fraction, [0, 10].
        armature: the robot model with its actuators' reflected rotor inertia
            (``load_robot(..., armature=True)``); default on (False: the rigid-body robot).
        wbc_overrides, plant_overrides: fields of the robot's whole-body QP (``WbcParams``)
            and gait execution (``RobotPlantParams``) set over its description's in every
            walk (None: the description's; ``--wbc-param``, ``--plant-param``).
    """

    seed: int = 0
    cases: int = 300
    stabilizers: tuple[str, ...] = tuple(STABILIZERS)
    push_ratio_max: float = 2.0
    push_step_min: int = 2
    push_step_max: int = 10
    push_t_max_s: float = 0.35
    steps: int = 20
    robot: str = "seven_link"
    dt: float = 1e-3
    q_tol_rad: float = 1e-3
    v_tol: float = 0.01
    armature: bool = True
    wbc_overrides: dict | None = None
    plant_overrides: dict | None = None

    def __post_init__(self) -> None:
        for name, lo, hi in (("seed", 0, 2**63 - 1), ("cases", 1, 10**6), ("steps", 2, 10000),
                             ("push_step_min", 1, 10000), ("push_step_max", 1, 10000)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
                raise ParameterError(f"{name} = {v!r} must be a whole number in [{lo}, {hi}]")
        if not self.push_step_min <= self.push_step_max < self.steps:
            raise ParameterError(f"push steps {self.push_step_min}..{self.push_step_max} must "
                                 f"satisfy 1 <= min <= max < steps = {self.steps} (recovery "
                                 "is judged after the push step)")
        if not self.stabilizers:
            raise ParameterError("stabilizers is empty; give at least one of "
                                 f"{', '.join(STABILIZERS)}")
        for s in self.stabilizers:
            check_choice("stabilizer", s, STABILIZERS)
        check_choice("robot", self.robot, ROBOTS)
        check_range("push_ratio_max", self.push_ratio_max, 0.0, 1000.0, lo_open=True)
        check_range("push_t_max_s", self.push_t_max_s, 0.0, 10.0, unit="s")
        check_range("dt", self.dt, 1e-4, 1e-2, unit="s")
        check_range("q_tol_rad", self.q_tol_rad, 0.0, 1.0, unit="rad")
        check_range("v_tol", self.v_tol, 0.0, 10.0)
        check_controller_overrides("robot", self.wbc_overrides, self.plant_overrides)

    def header(self) -> dict:
        """What determines the rows (not ``cases``: a longer campaign extends a shorter)."""
        d = asdict(self)
        del d["cases"]
        if not self.armature:  # (headers written before the option existed stay valid)
            del d["armature"]
        for k in ("wbc_overrides", "plant_overrides"):  # (the same: only when given)
            if not d[k]:
                del d[k]
        d["stabilizers"] = list(self.stabilizers)
        d["format"] = FORMAT_VERSION
        return json.loads(json.dumps(d))

    def draw(self, i: int) -> CaseDraw:
        """Case ``i``: its own generator ``default_rng([seed, i])``."""
        rng = np.random.default_rng([self.seed, int(i)])
        return CaseDraw(i=int(i),
                        stabilizer=self.stabilizers[int(rng.integers(len(self.stabilizers)))],
                        push_ratio=float(rng.uniform(0.0, self.push_ratio_max)),
                        push_step=int(rng.integers(self.push_step_min, self.push_step_max + 1)),
                        push_t_s=float(rng.uniform(0.0, self.push_t_max_s)))


@dataclass(frozen=True)
class CaseDraw:
    """One drawn case: index, stabilizer, push ratio, push step, push start in the step [s]."""

    i: int
    stabilizer: str
    push_ratio: float
    push_step: int
    push_t_s: float


# -- checks of one walk -------------------------------------------------------------------------
#: touchdown impacts: limit ticks this close after one are also counted apart [s]
IMPACT_WINDOW_S = 0.02


def check_walk(res, robot, q_tol_rad: float = 1e-3, v_tol: float = 0.01,
               impact_window_s: float = IMPACT_WINDOW_S) -> dict:
    """Joint-limit and QP checks of a robot walk logged with ``record_signals=True``.

    The limit ticks are :func:`pinwalk.multibody.model.limit_violations`'s (the check every
    robot walking test makes): ticks with a joint more than ``q_tol_rad`` outside its position
    range or more than ``v_tol`` (a fraction) above its velocity limit — in all and within
    ``impact_window_s`` after a touchdown (``*_near_impact``) — per joint, the worst position
    excess [rad] and velocity ratio |v|/v_max; also ticks with a non-finite state, and the QP
    fallback ticks by solver status."""
    sig = res.signals
    lim = limit_violations(sig, robot, pos_tol_rad=q_tol_rad, vel_tol=v_tol,
                           impact_window_s=impact_window_s)
    finite = (np.isfinite(np.asarray(sig["robot_q"], dtype=float)).all(axis=1)
              & np.isfinite(np.asarray(sig["robot_v"], dtype=float)).all(axis=1))
    status = np.asarray(sig["qp_status"], dtype=int)
    fb = np.asarray(sig["qp_fallback"], dtype=bool)
    codes, counts = np.unique(status[fb], return_counts=True)

    def worst(d: dict, floor: float) -> float:
        vals = [v for v in d.values() if math.isfinite(v)]
        return float(max(max(vals, default=floor), floor))

    return {
        "ticks": lim["ticks"], "nonfinite_ticks": int((~finite).sum()),
        "impacts": lim["impacts"],
        "q_limit_ticks": lim["position_ticks"], "v_limit_ticks": lim["velocity_ticks"],
        "q_limit_ticks_near_impact": lim["position_ticks"]
        - lim["position_ticks_outside_impacts"],
        "v_limit_ticks_near_impact": lim["velocity_ticks"]
        - lim["velocity_ticks_outside_impacts"],
        "q_limit_ticks_by_joint": {j: n for j, n in lim["position_ticks_by_joint"].items() if n},
        "v_limit_ticks_by_joint": {j: n for j, n in lim["velocity_ticks_by_joint"].items() if n},
        "q_excess_max_rad": worst(lim["max_position_excess_rad"], 0.0),
        "v_ratio_max": worst(lim["max_velocity_ratio"], 0.0),
        "governor_ticks": lim["governor_ticks"],
        "governor_over_effort_ticks": lim["governor_over_effort_ticks"],
        "governor_torque_ratio_max": worst(lim["max_governor_torque_ratio"], 0.0),
        "qp_fallbacks": {_STATUS_NAME.get(int(c), "other"): int(n)
                         for c, n in zip(codes, counts, strict=True)},
    }


# -- the worker side ----------------------------------------------------------------------------
def campaign_cases(cfg: CampaignConfig, indices: list[int]) -> list[dict]:
    """Walk and check the cases ``indices``; one row per case (``walk_s``: its wall time,
    ``cpu_s``: the CPU time of this process meanwhile — on a shared machine the two differ)."""
    robot = worker_cache(("robot", cfg.robot, cfg.armature),
                         partial(load_robot, cfg.robot, armature=cfg.armature))
    rows = []
    for i in indices:
        c = cfg.draw(i)
        spec = WalkSpec(plant="robot", stabilizer=c.stabilizer, steps=cfg.steps,
                        push_ratio=c.push_ratio, push_step=c.push_step, push_t_s=c.push_t_s,
                        dt=cfg.dt, robot=cfg.robot, armature=cfg.armature,
                        wbc_overrides=cfg.wbc_overrides, plant_overrides=cfg.plant_overrides)
        plant, stab, init, push = prepare(spec, robot=robot)
        t0, c0 = time.perf_counter(), time.process_time()
        res = walk(plant, stab, init, cfg.steps, push, record_signals=True)
        walk_s, cpu_s = time.perf_counter() - t0, time.process_time() - c0
        kind = fall_kind(res)
        outcome = (NUMERICAL_FAILURE if kind == NUMERICAL_FAILURE else
                   "fell" if kind else "recovered" if res.recovered else "not_recovered")
        rows.append({**asdict(c), "outcome": outcome, "fall_kind": kind,
                     "fall_reason": res.fall_reason, "fall_step": res.fall_step,
                     "steps_done": len(res.completed_steps),
                     "steps_to_recover": res.steps_to_recover,
                     **check_walk(res, plant.robot, cfg.q_tol_rad, cfg.v_tol),
                     "walk_s": walk_s, "cpu_s": cpu_s})
    return rows


# -- the client side ----------------------------------------------------------------------------
def run_campaign(cfg: CampaignConfig, out: str | Path, *, cluster: ClusterSpec | Engine | None
                 = None, force: bool = False, progress: bool = True) -> dict:
    """Run (or resume) ``cfg`` into ``out``: missing cases only, rows appended as tasks finish;
    writes and returns the :func:`report` (``report.json``)."""
    out = Path(out)
    path = out / "campaign.jsonl"
    rows = open_results(path, cfg.header(), force)
    n_stored = len(rows)
    todo = [i for i in range(cfg.cases) if i not in rows]
    stats = None
    if todo:
        def sink(new: list[dict]) -> None:
            append_rows(f, new)
            rows.update({r["i"]: r for r in new})

        with open(path, "a", encoding="utf-8") as f:
            job = Job(campaign_cases, cfg, todo, sink, name="campaign")
            label = f"campaign {cfg.robot} ({cfg.cases} cases)"
            if isinstance(cluster, Engine):
                stats = cluster.run([job], label=label, progress=progress)
            else:
                with Engine(cluster or ClusterSpec(), verbose=progress) as eng:
                    stats = eng.run([job], label=label, progress=progress)
    rep = report([rows[i] for i in sorted(rows) if i < cfg.cases], cfg)
    rep.update({"n_stored": n_stored, "n_computed": len(todo), "results": str(path),
                "engine": stats.as_dict() if stats else None})
    write_json(out / "report.json", rep)
    return rep


def rerun_command(row: dict, cfg: CampaignConfig) -> str:
    """The ``pinwalk walk`` command that walks a campaign case again (its log, plots and
    replay in a run directory): the same walk, to the last bit."""
    return (f"pinwalk walk --plant robot --robot {cfg.robot} --stabilizer {row['stabilizer']} "
            f"--steps {cfg.steps} --dt {cfg.dt!r} --push {row['push_ratio']!r} "
            f"--push-step {row['push_step']} --push-t {row['push_t_s']!r}"
            + ("" if cfg.armature else " --no-armature")
            + "".join(f" {option} {name}={_option_text(value)}"
                      for option, kw in (("--wbc-param", cfg.wbc_overrides),
                                         ("--plant-param", cfg.plant_overrides))
                      for name, value in (kw or {}).items()))


def _option_text(value) -> str:
    """``value`` as a ``NAME=VALUE`` option writes it (exact: floats by repr)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list)):
        return ",".join(repr(float(v)) for v in value)
    return repr(value) if isinstance(value, float) else str(value)


#: the campaign's goals (issue 15, item 6), checked by :func:`report`
GOALS = {"cases": ">= 300", "q_limit_ticks": "0", "v_limit_ticks": "0",
         "numerical_failures": "0", "falls_without_physical_cause": "0"}


def report(rows: list[dict], cfg: CampaignConfig) -> dict:
    """Totals of a campaign's rows: outcomes (per stabilizer too), falls by cause, numerical
    failures, limit ticks (those within :data:`IMPACT_WINDOW_S` after a touchdown apart too;
    cases with any; per outcome: without the simulator's speed rows a falling robot's joints
    are driven past their rated speed by gravity and the ground), the speed governor's work
    (ticks, ticks above the effort limit, per outcome too), QP fallbacks by status, wall and
    CPU time per case, and :data:`GOALS` met or not."""
    def total(key):
        return int(sum(r[key] for r in rows))

    def add(dicts):
        out: dict = {}
        for d in dicts:
            for k, n in d.items():
                out[k] = out.get(k, 0) + n
        return dict(sorted(out.items()))

    outcomes = add({r["outcome"]: 1} for r in rows)
    by_stab = {s: add({r["outcome"]: 1} for r in rows if r["stabilizer"] == s)
               for s in cfg.stabilizers}
    falls = add({r["fall_kind"]: 1} for r in rows if r["outcome"] == "fell")
    walk_s = np.array([r["walk_s"] for r in rows]) if rows else np.zeros(0)
    cpu_s = np.array([r.get("cpu_s", math.nan) for r in rows]) if rows else np.zeros(0)
    rep = {
        "config": cfg.header(), "cases": len(rows), "complete": len(rows) >= cfg.cases,
        "outcomes": outcomes, "outcomes_by_stabilizer": by_stab, "falls_by_cause": falls,
        "numerical_failures": outcomes.get("numerical_failure", 0),
        "falls_without_physical_cause": sum(n for k, n in falls.items()
                                            if k not in PHYSICAL_FALLS),
        "ticks": total("ticks") if rows else 0,
        "q_limit_ticks": total("q_limit_ticks") if rows else 0,
        "v_limit_ticks": total("v_limit_ticks") if rows else 0,
        "q_limit_ticks_near_impact": total("q_limit_ticks_near_impact") if rows else 0,
        "v_limit_ticks_near_impact": total("v_limit_ticks_near_impact") if rows else 0,
        "cases_with_q_limit_ticks": sum(1 for r in rows if r["q_limit_ticks"]),
        "cases_with_v_limit_ticks": sum(1 for r in rows if r["v_limit_ticks"]),
        "q_limit_ticks_by_joint": add(r["q_limit_ticks_by_joint"] for r in rows),
        "v_limit_ticks_by_joint": add(r["v_limit_ticks_by_joint"] for r in rows),
        "q_excess_max_rad": max((r["q_excess_max_rad"] for r in rows), default=0.0),
        "v_ratio_max": max((r["v_ratio_max"] for r in rows), default=0.0),
        "governor_ticks": total("governor_ticks"),
        "governor_over_effort_ticks": total("governor_over_effort_ticks"),
        "cases_with_governor_over_effort": sum(1 for r in rows
                                               if r["governor_over_effort_ticks"]),
        "governor_torque_ratio_max": max((r["governor_torque_ratio_max"] for r in rows),
                                         default=0.0),
        "limit_ticks_by_outcome": {
            o: {"cases": n,
                "q_limit_ticks": sum(r["q_limit_ticks"] for r in rows if r["outcome"] == o),
                "v_limit_ticks": sum(r["v_limit_ticks"] for r in rows if r["outcome"] == o),
                "v_limit_ticks_outside_impacts": sum(
                    r["v_limit_ticks"] - r["v_limit_ticks_near_impact"]
                    for r in rows if r["outcome"] == o),
                "governor_ticks": sum(r["governor_ticks"] for r in rows
                                      if r["outcome"] == o),
                "governor_over_effort_ticks": sum(r["governor_over_effort_ticks"]
                                                  for r in rows if r["outcome"] == o),
                "governor_torque_ratio_max": max(r["governor_torque_ratio_max"]
                                                 for r in rows if r["outcome"] == o)}
            for o, n in outcomes.items()},
        "qp_fallbacks_by_status": add(r["qp_fallbacks"] for r in rows),
        "wall_s_per_case": {"mean": float(walk_s.mean()) if rows else None,
                            "median": float(np.median(walk_s)) if rows else None,
                            "max": float(walk_s.max()) if rows else None},
        "cpu_s_per_case": {"mean": float(cpu_s.mean()) if rows else None,
                           "median": float(np.median(cpu_s)) if rows else None},
    }
    rep["numerical_failure_cases"] = [
        {"i": r["i"], "fall_reason": r["fall_reason"], "command": rerun_command(r, cfg)}
        for r in rows if r["outcome"] == NUMERICAL_FAILURE]
    rep["goals"] = {
        "cases": {"value": rep["cases"], "goal": GOALS["cases"], "met": rep["cases"] >= 300},
        **{k: {"value": rep[k], "goal": GOALS[k], "met": rep[k] == 0}
           for k in ("q_limit_ticks", "v_limit_ticks", "numerical_failures",
                     "falls_without_physical_cause")}}
    return rep
