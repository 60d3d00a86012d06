"""``pinwalk reproduce``: the thesis's push benchmark on the torso walker, beside the thesis.

Reproduces, on the Ch. 3 physical model (:class:`~pinwalk.plants.torso.TorsoWalker`), for both
reference clocks (spec ch3 A9) — ``"printed"`` (Table 3-2 as written: period T_c on the local
step time) and ``"step"`` (the period follows the planned step time T_i):

* the Table 3-2 runs of S1–S4 from their benchmark starts (§3-3-5) and of the Chapter 4
  optimal controller from S4's, in the thesis's mode (once per step, t held fixed in (4-12))
  and online (re-solved every tick from (2-21), the thesis's future work, Ch. 5 item 9):
  steps to converge, the pass/fail pattern of a push *scan* (ratio 0 … 3 of the Table 3-2
  impulse in 0.05), the maximum tolerated push (the largest ratio r such that every grid ratio
  in [0, r] is recovered — never a bisection: "recovered" is not monotone in the push), steps
  to recover at it, constraint violations, the impulse delivered, safe-fallback plans;
* Chapter 4 Scenario A (optimal, 120 % push) and the far-backward start (§3-3-5, Scenario B)
  for S2 (with and without the L_max gain limit, spec A7), S4 and the optimal controller;

and says which clock reproduces which claim of the thesis, with one checkable sentence for
every figure that misses. Writes a Markdown report, a JSON file and figures.

The push is a physical event (:class:`~pinwalk.params.PushSpec`): 0.15 s after step 7 starts,
for 0.05 s of time, across a touchdown if step 7 ends first, so its whole impulse is delivered.
A run is *recovered* (:class:`~pinwalk.gait.WalkResult`) when it does not fall and its last
``settle_steps`` = 5 steps all start within ``tol_cycle_m`` = 0.05 m (a quarter of q_c = 0.2 m,
the optimal controller's near band ε) of q_c and violate no hard limit (L_max, T_min, D_1, D_2,
V̄_swing); steps to recover count from the push step to the first step after which it stays so.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from pinwalk.errors import ParameterError, check_choice, check_range
from pinwalk.gait import HARD_LIMITS, WalkResult, resume, walk
from pinwalk.lipm.cwm import CLOCKS
from pinwalk.lipm.step import leg_distances
from pinwalk.output.files import jsonable
from pinwalk.params import Cycle, Limits, PushSpec, WalkerParams
from pinwalk.plants.torso import TorsoWalker
from pinwalk.progress import Progress
from pinwalk.stabilizers import make_stabilizer
from pinwalk.studies.cluster import ClusterSpec, Engine, Job
from pinwalk.studies.scenarios import backward_initial_state, benchmark_initial_state

__all__ = ["THESIS", "THESIS_BACKWARD", "CONTROLLERS", "REPORT_CLOCKS", "ReproduceConfig",
           "reproduce", "max_push_ratio", "run_case", "scan", "markdown"]

#: what the thesis reports (spec ch3 §7.2, §7.3; ch4 §2.2–2.4)
THESIS = {
    "s1": {"max_push_ratio": 0.9, "steps_to_converge": 3, "steps_to_recover": 3,
           "constraints": "D1, D2, V_swing respected"},
    "s2": {"max_push_ratio": 0.5, "steps_to_converge": 5, "steps_to_recover": 6,
           "constraints": "D1, D2 partly violated (start and after the push)"},
    "s3": {"max_push_ratio": 1.3, "steps_to_converge": 5, "steps_to_recover": 5,
           "constraints": "D1, D2 respected; V_swing somewhat exceeded"},
    "s4": {"max_push_ratio": 1.4, "steps_to_converge": 6, "steps_to_recover": 9,
           "constraints": "D1, D2, V_swing partly violated"},
    "optimal": {"max_push_ratio": 1.2, "steps_to_converge": 5, "steps_to_recover": 8,
                "constraints": "all respected (tested at 120 %)"},
}
THESIS["optimal_online"] = dict(THESIS["optimal"], note="not in the thesis (its future work)")
THESIS_BACKWARD = {"s2": {"steps_to_converge": 7, "constraints": "D1, D2 violated to a large "
                          "extent"},
                   "s4": {"steps_to_converge": 6, "constraints": "D1, D2 violated to a large "
                          "extent"},
                   "optimal": {"steps_to_converge": 9, "constraints": "all respected"}}
THESIS_RANKING = ("s4", "s3", "s1", "s2")

#: report key -> (stabilizer, replanning); the optimal controller's thesis mode first
CONTROLLERS = {"s1": ("s1", "touchdown"), "s2": ("s2", "touchdown"), "s3": ("s3", "touchdown"),
               "s4": ("s4", "touchdown"), "optimal": ("optimal", "touchdown"),
               "optimal_online": ("optimal", "continuous")}
LABELS = {"s1": "S1 (CoP)", "s2": "S2 (length)", "s3": "S3 (time)", "s4": "S4 (length + time)",
          "optimal": "optimal, once per step (thesis)",
          "optimal_online": "optimal, online (future work)"}
#: the two clocks the benchmark reports (lipm.cwm.CLOCKS has more, for comparison)
REPORT_CLOCKS = ("printed", "step")
KINEMATIC = ("L_max", "T_min", "D1", "D2", "V_swing")
#: the thesis's figures within this many points (percent of the benchmark impulse) count as
#: reproduced
POINTS_TOLERANCE = 25.0


@dataclass(frozen=True)
class ReproduceConfig:
    """Settings of the reproduction (thesis values where it gives them).

    Attributes:
        n_steps: steps per run (thesis: 20). push_step: step of the push (thesis: 7).
        ratio_step, ratio_max: the push scan's grid, 0 … ratio_max in ratio_step (ratios of the
            Table 3-2 impulse).
        clocks: reference clocks to report (:data:`REPORT_CLOCKS`).
        controllers: report keys of :data:`CONTROLLERS` to run.
        tol_cycle_m: a settled step starts within this distance of q_c [m].
        settle_steps: a run is settled when this many last steps are.
        workers: processes for the walks (1 = in this process; more: a local cluster of the
            Dask engine the sweep and the campaign run on, :mod:`pinwalk.studies.cluster`).
        figures: write the thesis-style figures of the named runs when an output directory is
            given (the scan's strip plot is always written).
    """

    n_steps: int = 20
    push_step: int = 7
    ratio_step: float = 0.05
    ratio_max: float = 3.0
    clocks: tuple[str, ...] = REPORT_CLOCKS
    controllers: tuple[str, ...] = tuple(CONTROLLERS)
    tol_cycle_m: float = 0.05
    settle_steps: int = 5
    workers: int = 2
    figures: bool = True

    def __post_init__(self) -> None:
        for name in ("n_steps", "push_step", "settle_steps", "workers"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ParameterError(f"{name} = {v!r} must be a whole number >= 1")
        if self.push_step >= self.n_steps:
            raise ParameterError(f"push_step = {self.push_step} must be < n_steps = "
                                 f"{self.n_steps}")
        check_range("ratio_step", self.ratio_step, 0.0, 10.0, lo_open=True)
        check_range("ratio_max", self.ratio_max, 0.0, 100.0)
        check_range("tol_cycle_m", self.tol_cycle_m, 0.0, 1.0, lo_open=True, unit="m")
        for c in self.clocks:
            check_choice("clock", c, CLOCKS)
        for k in self.controllers:
            check_choice("controller", k, CONTROLLERS)
        if not self.clocks or not self.controllers:
            raise ParameterError("clocks and controllers must not be empty")

    @property
    def ratios(self) -> list[float]:
        """The scan's grid 0, ratio_step, …, ratio_max (rounded to 1e-9)."""
        n = int(math.floor(self.ratio_max / self.ratio_step + 1e-9))
        return [round(k * self.ratio_step, 9) for k in range(n + 1)]


# -- one run ----------------------------------------------------------------------------------
def _stab(name: str, replan: str, **kw):
    return make_stabilizer(name, cycle=Cycle(), walker=WalkerParams(), limits=Limits(),
                           replan=replan, **kw)


def run_case(key: str, clock: str, ratio: float, cfg: ReproduceConfig = ReproduceConfig(),
             start: str = "benchmark", record: bool = False, shared: bool = False,
             **kw) -> WalkResult:
    """One 20-step walk of controller ``key`` (:data:`CONTROLLERS`) on the torso walker with
    the ``clock`` references, a Table 3-2 push of ``ratio`` in step ``cfg.push_step`` (none
    for 0), from the benchmark start of the stabilizer (``start="benchmark"``; the optimal
    controller uses S4's) or the far backward one (``"backward"``); ``kw`` go to the
    stabilizer (e.g. ``enforce_L_max=False``).

    ``shared``: walk the steps before the push step once per (controller, clock, start) in
    this process and continue every ratio from a snapshot of it (:func:`pinwalk.gait.resume`;
    the same walk, bit for bit — a push scan's common part walked once)."""
    name, replan = CONTROLLERS[key]
    init = (backward_initial_state(physical=True) if start == "backward"
            else benchmark_initial_state(name, physical=True))
    push = PushSpec(ratio=ratio, step=cfg.push_step) if ratio > 0 else None
    opts = {"tol_cycle_m": cfg.tol_cycle_m, "settle_steps": cfg.settle_steps,
            "record_signals": record}
    if shared:
        ck = (key, clock, start, tuple(sorted(kw.items())), cfg.push_step, record)
        if ck not in _SNAPSHOTS:
            _SNAPSHOTS[ck] = walk(TorsoWalker(clock=clock), _stab(name, replan, **kw), init,
                                  cfg.push_step, None, snapshot_step=cfg.push_step,
                                  **opts).snapshot
        if _SNAPSHOTS[ck] is not None:   # None: the walk fell before the push step
            return resume(_SNAPSHOTS[ck], cfg.n_steps, push, **opts)
    return walk(TorsoWalker(clock=clock), _stab(name, replan, **kw), init, cfg.n_steps, push,
                **opts)


#: snapshots at the push step of the walks before it, per process (run_case(shared=True))
_SNAPSHOTS: dict = {}


def _counts(res: WalkResult, kinds=None) -> dict:
    v = res.violation_counts()
    return {k: n for k, n in v.items() if n and (kinds is None or k in kinds)}


def _tail(res: WalkResult, n: int) -> dict:
    """Ranges of q_{i,0} and T_i over the last ``n`` completed steps (what "settled" judges)."""
    c = res.completed_steps[-n:]
    if not c:
        return {}
    return {"q0_m": [min(s.q0 for s in c), max(s.q0 for s in c)],
            "T_s": [min(s.T for s in c), max(s.T for s in c)],
            "steps": [c[0].i, c[-1].i],
            "hard_violations": sorted({v for s in c for v in s.hard_violations})}


def summarize_run(res: WalkResult, cfg: ReproduceConfig) -> dict:
    """What the report needs of one run (JSON-ready, small enough to send between
    processes)."""
    s = res.summary()
    fy = [s_.info.get("F_y_min_N", math.inf) for s_ in res.completed_steps]
    return {"recovered": res.recovered, "fell": res.fell,
            "numerical_failure": res.numerical_failure, "fall_reason": res.fall_reason,
            "fall_step": res.fall_step, "steps_to_converge": res.steps_to_converge,
            "steps_to_recover": res.steps_to_recover, "violations": _counts(res),
            "delivered_impulse_Ns": list(res.delivered_impulse_Ns),
            "push_impulse_Ns": s["push_impulse_Ns"],
            "optimal_fallbacks": s["optimal_fallbacks"],
            "degenerate_plans": s["degenerate_plans"],
            "contact_steps": res.violation_counts().get("contact", 0),
            "F_y_min_N": min(fy, default=math.nan),
            "tail": _tail(res, cfg.settle_steps),
            "max_abs": s["max_abs"], "min_T_s": s["min_T"],
            "steps": [{"i": r.i, "p0": r.p0, "q0": r.q0, "L": r.L, "T": r.T, "D1": r.D1,
                       "D2": r.D2, "violations": r.violations} for r in res.steps]}


def _task(args) -> tuple:
    """Worker: one run, summarised (top level, so a process pool can call it)."""
    tag, key, clock, ratio, cfg, start, kw = args
    return tag, summarize_run(run_case(key, clock, ratio, cfg, start, shared=True, **kw), cfg)


def walk_batch(cfg: ReproduceConfig, tasks: list) -> list[dict]:
    """The Dask engine's job function (:class:`pinwalk.studies.cluster.Job`): the summaries of
    ``tasks`` as rows ``{"tag", "summary"}``. A worker keeps its pre-push snapshots between
    tasks (``run_case(shared=True)``: the same walks bit for bit), so the rows do not depend on
    the batching or on which worker ran a task."""
    return [{"tag": tag, "summary": r} for tag, r in map(_task, tasks)]


def _map(tasks: list, cfg: ReproduceConfig, bar: Progress, done0: int = 0) -> dict:
    """Run ``tasks`` (on the sweep's Dask engine, a local cluster of ``cfg.workers``
    processes, if ``cfg.workers`` > 1); {tag: summary}."""
    out = {}
    if cfg.workers == 1:
        for n, t in enumerate(tasks):
            tag, r = _task(t)
            out[tag] = r
            bar.update(done0 + n + 1)
        return out
    def sink(rows: list[dict]) -> None:
        for row in rows:
            out[row["tag"]] = row["summary"]
        bar.update(done0 + len(out))

    # the online optimal controller's walks cost several times the others: start them first
    order = sorted(tasks, key=lambda t: CONTROLLERS[t[1]][1] != "continuous")
    spec = ClusterSpec(workers=cfg.workers, scheduler="local", dashboard=False)
    with Engine(spec, verbose=False) as eng:
        eng.run([Job(walk_batch, cfg, order, sink, name="reproduce")], progress=False)
    return {t[0]: out[t[0]] for t in order}  # (the order the process pool gave)


def max_push_ratio(ratios: list[float], recovered: list[bool]) -> float | None:
    """Largest ratio r of the scan such that every grid ratio in [0, r] was recovered; None if
    even the first (no push) was not."""
    best = None
    for r, ok in zip(ratios, recovered, strict=True):
        if not ok:
            break
        best = r
    return best


def scan(key: str, clock: str, cfg: ReproduceConfig = ReproduceConfig(),
         progress: bool = False) -> dict:
    """The push scan of one controller on one clock: ``{"ratios", "recovered", "fell",
    "max_push_ratio", "pattern"}`` (pattern: one character per ratio, ``#`` recovered,
    ``.`` not settled, ``x`` fell)."""
    ratios = cfg.ratios
    tasks = [((key, clock, r), key, clock, r, cfg, "benchmark", {}) for r in ratios]
    with Progress(len(tasks), f"scan {key}/{clock}", enabled=progress) as bar:
        res = _map(tasks, cfg, bar)
    rows = [res[(key, clock, r)] for r in ratios]
    return _scan_entry(ratios, rows)


def _scan_entry(ratios: list[float], rows: list[dict]) -> dict:
    rec = [r["recovered"] for r in rows]
    return {"ratios": ratios, "recovered": rec, "fell": [r["fell"] for r in rows],
            "max_push_ratio": max_push_ratio(ratios, rec),
            "pattern": "".join("#" if r["recovered"] else "x" if r["fell"] else "."
                               for r in rows),
            "optimal_fallbacks": sum(r["optimal_fallbacks"] for r in rows),
            "degenerate_plans": sum(r["degenerate_plans"] for r in rows)}


# -- the report -------------------------------------------------------------------------------
def _pct(r: float | None) -> str:
    return "—" if r is None else f"{100 * r:.0f} %"


def _why_not_settled(row: dict, cfg: ReproduceConfig, what: str) -> str:
    """One sentence: why a run did not end settled, from its own numbers."""
    if row["fell"]:
        return f"{what} falls in step {row['fall_step']} ({row['fall_reason']})."
    if row.get("numerical_failure"):
        return (f"{what} stops for a numerical failure in step {row['fall_step']} "
                f"({row['fall_reason']}).")
    t = row["tail"]
    q_lo, q_hi = t["q0_m"]
    msg = (f"{what} does not settle: over steps {t['steps'][0]}–{t['steps'][1]} q_i,0 spans "
           f"{q_lo:.3f}–{q_hi:.3f} m and T_i {t['T_s'][0]:.3f}–{t['T_s'][1]:.3f} s "
           f"(settled: all within ±{cfg.tol_cycle_m:g} m of q_c = 0.200 m")
    if t["hard_violations"]:
        msg += f", no hard-limit violation; these break {', '.join(t['hard_violations'])}"
    return msg + ")."


def _first_failure(entry: dict) -> int | None:
    for k, ok in enumerate(entry["scan"]["recovered"]):
        if not ok:
            return k
    return None


def _optimal_miss_120(row: dict, cfg: ReproduceConfig, clock: str) -> str | None:
    """Why the thesis-mode optimal controller misses Scenario A: the post-push state."""
    if row["recovered"] and not _counts_kin(row):
        return None
    steps = {s["i"]: s for s in row["steps"]}
    nxt = steps.get(cfg.push_step + 1)
    ended_early = row["fell"] or row.get("numerical_failure", False)
    if nxt is None or ended_early and row["fall_step"] <= cfg.push_step:
        return _why_not_settled(row, cfg, f"Scenario A ({clock} clock)")
    prev = steps[cfg.push_step]
    c = _stab("optimal", "touchdown")
    q_low = c.lowest_next_q(nxt["p0"], nxt["q0"], prev["L"])
    if q_low is not None and q_low < nxt["q0"]:
        return (f"Scenario A ({clock} clock): after the 120 % push, step {nxt['i']} starts at "
                f"q = {nxt['q0']:.3f} m, from which plans within every limit can still lower q "
                f"(to {q_low:.3f} m), but " + _why_not_settled(row, cfg, "the run"))
    best = "none exists" if q_low is None else f"the best gives {q_low:.3f} m"
    return (f"Scenario A ({clock} clock): after the 120 % push, step {nxt['i']} starts at "
            f"q = {nxt['q0']:.3f} m, and no (T, L) within L_max, T_min, D1, D2 and V_max "
            f"lowers q ({best} on the controller's fallback grid), so no once-per-step plan "
            "can recover; the online mode re-plans inside the push step.")


def _why_violations(row: dict, what: str) -> str:
    """One sentence: which leg-distance limits a run broke, measured against predicted."""
    c = _stab("optimal", "touchdown")
    bad = [s for s in row["steps"] if any(v in ("D1", "D2") for v in s["violations"])]
    if not bad:
        return f"{what} breaks {_fmt(_counts_kin(row))}."
    parts = []
    for s in bad[:3]:
        d1, d2 = (float(v) for v in leg_distances(s["p0"], s["q0"], s["L"], s["T"], c.omega))
        parts.append(f"step {s['i']}: D1 = {s['D1']:.3f}, D2 = {s['D2']:.3f} m measured, "
                     f"{d1:.3f}, {d2:.3f} m predicted by (3-41)")
    return (f"{what} breaks {_fmt(_counts_kin(row))} (limit ±{c.L_max / 2:g} m; "
            + "; ".join(parts) + "): its plans keep the SWM prediction within the limits; "
            "the torso walker's height and angular-momentum motion (the Table 3-2 references "
            "and its 0.95 m / −10° start) moves the CoM away from that prediction.")


def _counts_kin(row: dict) -> dict:
    return {k: v for k, v in row["violations"].items() if k in KINEMATIC}


def reproduce(cfg: ReproduceConfig = ReproduceConfig(), out: Path | None = None,
              progress: bool = True) -> dict:
    """Run every scenario on every clock; write report.md, report.json and figures into
    ``out`` if given. Returns the report (JSON-ready)."""
    t0 = time.perf_counter()
    ratios = cfg.ratios
    tasks = []
    for clock in cfg.clocks:
        for key in cfg.controllers:
            tasks += [(("scan", clock, key, r), key, clock, r, cfg, "benchmark", {})
                      for r in ratios]
            if key.startswith("optimal") and 1.2 not in ratios:
                tasks.append((("scan", clock, key, 1.2), key, clock, 1.2, cfg, "benchmark",
                              {}))
        for label, key, kw in _backward_runs(cfg):
            tasks.append((("backward", clock, label), key, clock, 0.0, cfg, "backward", kw))
    with Progress(len(tasks), "reproduce", enabled=progress) as bar:
        rows = _map(tasks, cfg, bar)
    report: dict = {"config": asdict(cfg), "criterion": _criterion(cfg), "ratios": ratios,
                    "thesis": THESIS, "thesis_backward": THESIS_BACKWARD, "clocks": {}}
    for clock in cfg.clocks:
        report["clocks"][clock] = _clock_report(clock, cfg, rows)
    report["claims"] = _claims(report, cfg)
    report["degenerate_plans_total"] = sum(r["degenerate_plans"] for r in rows.values())
    report["optimal_fallbacks_total"] = sum(r["optimal_fallbacks"] for r in rows.values())
    report["walks"] = len(rows)
    report["walk_s"] = time.perf_counter() - t0
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        report["figures"] = _figures(report, cfg, out)
    report["runtime_s"] = time.perf_counter() - t0
    if out is not None:
        _write(out / "report.json", json.dumps(jsonable(report), indent=2))
        _write(out / "report.md", markdown(report))
    return report


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _backward_runs(cfg: ReproduceConfig) -> list[tuple[str, str, dict]]:
    runs = [("s2", "s2", {}), ("s2_no_L_max", "s2", {"enforce_L_max": False}),
            ("s4", "s4", {}), ("optimal", "optimal", {}), ("optimal_online", "optimal_online",
                                                          {})]
    return [r for r in runs if r[1] in cfg.controllers]


def _criterion(cfg: ReproduceConfig) -> dict:
    return {"settled": f"no fall, and the last {cfg.settle_steps} steps all start within "
                       f"{cfg.tol_cycle_m:g} m of q_c and violate no hard limit "
                       f"({', '.join(HARD_LIMITS)})",
            "tol_cycle_m": cfg.tol_cycle_m, "settle_steps": cfg.settle_steps,
            "recovered": "settled at the end of the run after the push; steps to recover "
                         "count from the push step to the first step after which it stays "
                         "settled",
            "max_push_ratio": f"largest r such that every ratio of the grid 0 … "
                              f"{cfg.ratio_max:g} in {cfg.ratio_step:g} up to r is recovered"}


def _clock_report(clock: str, cfg: ReproduceConfig, rows: dict) -> dict:
    ratios = cfg.ratios
    st = {}
    for key in cfg.controllers:
        scan_rows = [rows[("scan", clock, key, r)] for r in ratios]
        e = _scan_entry(ratios, scan_rows)
        free = scan_rows[0]
        r_max = e["max_push_ratio"]
        at = scan_rows[ratios.index(r_max)] if r_max is not None else None
        entry = {"replan": CONTROLLERS[key][1], "max_push_ratio": r_max,
                 "pattern": e["pattern"], "scan": e,
                 "max_push_capped": r_max is not None and r_max >= ratios[-1],
                 "steps_to_converge": free["steps_to_converge"],
                 "violations_no_push": free["violations"],
                 "contact_steps_no_push": free["contact_steps"],
                 "F_y_min_no_push_N": free["F_y_min_N"],
                 "steps_to_recover": at["steps_to_recover"] if at and r_max else None,
                 "violations": at["violations"] if at else None,
                 "delivered_impulse_Ns": at["delivered_impulse_Ns"] if at else None,
                 "optimal_fallbacks": at["optimal_fallbacks"] if at else None,
                 "at_max_push": at, "no_push": free, "thesis": THESIS[key]}
        if key.startswith("optimal"):
            a = rows[("scan", clock, key, 1.2)]
            entry["scenario_A"] = dict(a, push_ratio=1.2,
                                       thesis={"steps_to_converge": 5, "steps_to_recover": 8,
                                               "violations": "none"})
        st[key] = entry
    back = {}
    for label, key, _ in _backward_runs(cfg):
        b = rows[("backward", clock, label)]
        back[label] = dict(b, thesis=THESIS_BACKWARD.get(CONTROLLERS[key][0]),
                           first_steps_L=[round(s["L"], 4) for s in b["steps"][:4]])
    rep = {"stabilizers": st, "backward": back}
    have = [k for k in ("s1", "s2", "s3", "s4") if k in st]
    if len(have) == 4:
        val = {k: (st[k]["max_push_ratio"] if st[k]["max_push_ratio"] is not None else -1.0)
               for k in have}
        order = sorted(have, key=lambda k: -val[k])
        rep["ranking"] = {"thesis": " > ".join(k.upper() for k in THESIS_RANKING),
                          "pinwalk": " > ".join(k.upper() for k in order),
                          "holds": all(val[a] > val[b] for a, b in
                                       zip(THESIS_RANKING, THESIS_RANKING[1:],
                                           strict=False))}
    return rep


def _claims(report: dict, cfg: ReproduceConfig) -> list[dict]:
    """The thesis's claims, each judged per clock, with a sentence per miss."""
    claims = []
    clocks = report["clocks"]

    def add(claim: str, judge) -> None:
        c = {"claim": claim}
        for clock, rep in clocks.items():
            ok, why = judge(clock, rep)
            c[clock] = {"holds": ok, "why": why}
        claims.append(c)

    if all("ranking" in r for r in clocks.values()):
        add("push-tolerance ranking S4 > S3 > S1 > S2 (Table 3-2 benchmark)",
            lambda clock, rep: (rep["ranking"]["holds"],
                                None if rep["ranking"]["holds"] else
                                f"pinwalk ranks {rep['ranking']['pinwalk']}."))
    for key in ("s1", "s2", "s3", "s4"):
        if key not in cfg.controllers:
            continue

        def judge(clock, rep, key=key):
            e = rep["stabilizers"][key]
            th = 100 * THESIS[key]["max_push_ratio"]
            r = e["max_push_ratio"]
            if r is None:
                return False, _why_not_settled(e["no_push"], cfg,
                                               f"{key.upper()} without a push")
            d = 100 * r - th
            if abs(d) <= POINTS_TOLERANCE + 1e-9:
                return True, None
            k = _first_failure(e)
            if k is None:
                return False, (f"{key.upper()} recovers every ratio up to the scan's end "
                               f"({_pct(r)}).")
            row_ratio = e["scan"]["ratios"][k]
            return False, (f"{key.upper()} tolerates {_pct(r)}, {abs(d):.0f} points from the "
                           f"thesis's {th:.0f} %; at {_pct(row_ratio)}: scan says "
                           f"{'fell' if e['scan']['fell'][k] else 'not settled'}.")

        add(f"{key.upper()} tolerates {100 * THESIS[key]['max_push_ratio']:.0f} % "
            f"(within {POINTS_TOLERANCE:.0f} points)", judge)
    for key, mode in (("optimal", "once per step (thesis)"), ("optimal_online", "online")):
        if key not in cfg.controllers:
            continue

        def judge_a(clock, rep, key=key):
            a = rep["stabilizers"][key]["scenario_A"]
            kin = _counts_kin(a)
            if a["recovered"] and not kin:
                return True, None
            if key == "optimal":
                return False, _optimal_miss_120(a, cfg, clock)
            return False, (_why_not_settled(a, cfg, "Scenario A") if not a["recovered"]
                           else _why_violations(a, "Scenario A recovers but"))

        def judge_b(clock, rep, key=key):
            b = rep["backward"][key]
            kin = _counts_kin(b)
            ok = b["steps_to_converge"] is not None and not kin
            if ok:
                return True, None
            if b["steps_to_converge"] is None:
                return False, _why_not_settled(b, cfg, "Scenario B")
            return False, _why_violations(b, f"Scenario B converges in {b['steps_to_converge']}"
                                             " steps but")

        add(f"optimal controller, {mode}: Scenario A (120 % push) recovered with zero "
            "constraint violations", judge_a)
        add(f"optimal controller, {mode}: Scenario B (backward start) converges with zero "
            "constraint violations", judge_b)
    return claims


# -- figures ----------------------------------------------------------------------------------
def _figures(report: dict, cfg: ReproduceConfig, out: Path) -> dict:
    """The scan strip plot, and thesis-style figures (phase plane, per-step plots) of S1–S4 at
    their maximum push and of the optimal controller's Scenarios A and B, per clock (re-walked
    with every signal; the walks are deterministic)."""
    from pinwalk.output import plots  # lazy: matplotlib only when figures are written

    figs = {"scan": str(plot_scan(report, out / "push_scan.png"))}
    for clock in (cfg.clocks if cfg.figures else ()):
        rep = report["clocks"][clock]
        runs = []
        for key, e in rep["stabilizers"].items():
            if "scenario_A" in e:      # the optimal controller: Scenarios A and B
                runs.append((f"{clock}_{key}_scenario_A", key, 1.2, "benchmark", {}))
                runs.append((f"{clock}_{key}_scenario_B", key, 0.0, "backward", {}))
            else:                      # S1-S4 at their maximum push (unpushed if none)
                runs.append((f"{clock}_{key}_max_push", key, e["max_push_ratio"] or 0.0,
                             "benchmark", {}))
        for name, key, r, start, kw in runs:
            res = run_case(key, clock, r, cfg, start, record=True, **kw)
            title = f"torso, {clock} clock / {LABELS[key]}, push {_pct(r)}"
            figs[name] = {
                "phase_plane": str(plots.save(plots.walk_phase_plane(res, title),
                                              out / f"{name}_phase_plane.png")),
                "discrete": str(plots.save(plots.walk_discrete(res, title=title),
                                           out / f"{name}_discrete.png"))}
    return figs


def plot_scan(report: dict, path: Path) -> Path:
    """Strip plot of the push scans: one row per (clock, controller), one cell per push ratio
    (recovered / not settled / fell), the maximum tolerated push marked, the thesis's value as
    a tick."""
    # lazy: matplotlib only when figures are written
    import matplotlib

    matplotlib.use("Agg")
    # lazy: matplotlib only when figures are written
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from pinwalk.output import plots  # lazy: matplotlib only when figures are written

    ratios = np.asarray(report["ratios"])
    rows, labels, marks = [], [], []
    for clock, rep in report["clocks"].items():
        for key, e in rep["stabilizers"].items():
            s = e["scan"]
            rows.append([0 if ok else 2 if f else 1
                         for ok, f in zip(s["recovered"], s["fell"], strict=True)])
            labels.append(f"{clock} clock · {LABELS[key]}")
            marks.append((e["max_push_ratio"], THESIS[key]["max_push_ratio"]))
    code = np.asarray(rows, dtype=float)
    d = ratios[1] - ratios[0] if len(ratios) > 1 else 1.0
    edges = np.append(ratios - d / 2, ratios[-1] + d / 2)
    fig, ax = plt.subplots(figsize=(10, 0.42 * len(rows) + 1.6), dpi=110)
    cmap = ListedColormap(["#4caf50", "#ff9800", "#d32f2f"])
    ax.pcolormesh(edges * 100, np.arange(len(rows) + 1), code, cmap=cmap, vmin=-0.5,
                  vmax=2.5, shading="flat", edgecolors="white", linewidth=0.3)
    for k, (r_max, th) in enumerate(marks):
        ax.plot([100 * th] * 2, [k + 0.05, k + 0.95], color="black", lw=2.2)
        if r_max is not None:
            ax.plot(100 * (r_max + d / 2), k + 0.5, marker="<", color="white", ms=7,
                    mec="black")
    ax.set_yticks(np.arange(len(rows)) + 0.5, labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("push, % of the Table 3-2 impulse (10 N·s, −10 N·s, −10 N·m·s over 0.05 s)")
    ax.set_title("push scan on the torso walker: recovered at every ratio up to ◁ = the "
                 "maximum tolerated push; | = thesis", fontsize=9)
    handles = [Patch(color=c, label=t) for c, t in
               zip(cmap.colors, ("recovered", "not settled", "fell"), strict=True)]
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return plots.save(fig, path)


# -- Markdown ---------------------------------------------------------------------------------
def _fmt(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, dict):
        return ", ".join(f"{k} ×{n}" for k, n in v.items()) or "none"
    return str(v)


def markdown(rep: dict) -> str:
    """The report as Markdown: both clocks beside the thesis, the claims, the patterns."""
    cfg = rep["config"]
    clocks = list(rep["clocks"])
    L = ["# pinwalk reproduction of the thesis push benchmark (torso walker, §3-3-5, §4-5)", ""]
    L.append("Plant: rigid torso 50 kg / 4 kg·m², massless legs, momentum controller (3-34) with "
             "k_p = 400 s⁻², k_v = 40 s⁻¹; Table 3-2 references on two clocks: **printed** "
             "(period T_c on the local step time, as written) and **step** (period T_i, the "
             f"references stretched to the planned step). {cfg['n_steps']} steps; push "
             f"0.15 s after step {cfg['push_step']} starts, for 0.05 s of time (across a "
             "touchdown if the step ends first), (+10 N·s, −10 N·s, −10 N·m·s) × ratio.")
    L.append("")
    c = rep["criterion"]
    L.append(f"*Recovered*: {c['settled']}. *Max push*: {c['max_push_ratio']}. "
             "Violations do not count against a push outside the settled window (the thesis "
             "reports S2/S4 as tolerating pushes while violating constraints).")
    L.append("")
    head = " | ".join(f"{k} clock" for k in clocks)
    L.append(f"| controller | thesis | {head} | steps to converge (thesis; "
             f"{'; '.join(clocks)}) | steps to recover at max (thesis; {'; '.join(clocks)}) | "
             f"violations at max push ({'; '.join(clocks)}) | thesis on constraints |")
    L.append("|" + "---|" * (6 + len(clocks)))
    keys = list(next(iter(rep["clocks"].values()))["stabilizers"])
    for key in keys:
        th = rep["thesis"][key]
        es = [rep["clocks"][k]["stabilizers"][key] for k in clocks]
        cells = " | ".join(("≥ " if e["max_push_capped"] else "") + _pct(e["max_push_ratio"])
                           for e in es)
        L.append(f"| {LABELS[key]} | {_pct(th['max_push_ratio'])} | {cells} | "
                 f"{th['steps_to_converge']}; "
                 + "; ".join(_fmt(e["steps_to_converge"]) for e in es)
                 + f" | {th['steps_to_recover']}; "
                 + "; ".join(_fmt(e["steps_to_recover"]) for e in es)
                 + " | " + "; ".join(_fmt(e["violations"]) for e in es)
                 + f" | {th['constraints']} |")
    L.append("")
    for clock in clocks:
        rk = rep["clocks"][clock].get("ranking")
        if rk:
            verdict = ("the thesis's, reproduced" if rk["holds"]
                       else f"thesis {rk['thesis']}: not reproduced")
            L.append(f"Ranking on the {clock} clock: {rk['pinwalk']} ({verdict}).")
    L += ["", "## Which clock reproduces which claim", "",
          "| claim | " + " | ".join(clocks) + " |", "|---|" + "---|" * len(clocks)]
    for cl in rep["claims"]:
        L.append(f"| {cl['claim']} | " + " | ".join(
            "yes" if cl[k]["holds"] else "no" for k in clocks) + " |")
    L.append("")
    for k in clocks:
        yes = [cl["claim"] for cl in rep["claims"] if cl[k]["holds"]]
        no = [cl["claim"] for cl in rep["claims"] if not cl[k]["holds"]]
        st = rep["clocks"][k]["stabilizers"]
        pulls = [(st[n]["contact_steps_no_push"], st[n]["F_y_min_no_push_N"], n)
                 for n in ("s1", "s2", "s3", "s4") if n in st]
        cost = ", ".join(f"{c} of {n.upper()}'s (F_y down to {f:.0f} N)"
                         for c, f, n in pulls if c)
        L.append("")
        L.append(f"**{k} clock** reproduces {len(yes)} of {len(rep['claims'])} claims"
                 + (f"; misses: {'; '.join(no)}" if no else "") + ". Physical cost: "
                 + (f"the stance leg would pull on the ground in {cost} "
                    f"{cfg['n_steps']} unpushed steps" if cost
                    else "no stance-leg pull in the unpushed S1–S4 runs")
                 + ".")
    L += ["", "Why each miss (numbers from the runs themselves):", ""]
    for cl in rep["claims"]:
        for k in clocks:
            if not cl[k]["holds"]:
                L.append(f"* *{cl['claim']}*, {k} clock: {cl[k]['why']}")
    L += ["", "## The physical cost of each clock", ""]
    L.append("Steps in which the stance leg would have had to pull on the ground (F_y ≤ 0: the "
             "thesis's model keeps contact, so this is flagged `contact`, not a fall), without "
             "a push / at the maximum push, and the lowest F_y without a push:")
    L.append("")
    L.append("| controller | " + " | ".join(clocks) + " |")
    L.append("|---|" + "---|" * len(clocks))
    for key in keys:
        cells = []
        for k in clocks:
            e = rep["clocks"][k]["stabilizers"][key]
            at = e["at_max_push"]
            cells.append(f"{e['contact_steps_no_push']} / "
                         f"{at['contact_steps'] if at else '—'} "
                         f"(F_y ≥ {e['F_y_min_no_push_N']:.0f} N)")
        L.append(f"| {LABELS[key]} | " + " | ".join(cells) + " |")
    L += ["", "## Pass/fail pattern of the push scans", "",
          f"One character per push ratio 0, {cfg['ratio_step']:g}, …, {cfg['ratio_max']:g} "
          "(`#` recovered, `.` not settled, `x` fell); see also `push_scan.png`.", "", "```"]
    ratios = rep["ratios"]
    ruler = "".join("|" if abs(r * 2 - round(r * 2)) < 1e-9 else " " for r in ratios)
    L.append(f"{'':34s}{ruler}  (| every 0.5)")
    for clock in clocks:
        for key, e in rep["clocks"][clock]["stabilizers"].items():
            L.append(f"{clock + ' ' + key:34s}{e['scan']['pattern']}  "
                     f"max {_pct(e['max_push_ratio'])}")
    L += ["```", "", "## Chapter 4: the optimal controller, thesis mode first", ""]
    L.append("| mode | clock | max push | Scenario A: recovered, steps to converge / recover, "
             "violations, delivered impulse [N·s], safe-fallback steps | Scenario B: steps to "
             "converge, violations |")
    L.append("|---|---|---|---|---|")
    for key in ("optimal", "optimal_online"):
        for clock in clocks:
            e = rep["clocks"][clock]["stabilizers"].get(key)
            if not e:
                continue
            a = e["scenario_A"]
            b = rep["clocks"][clock]["backward"].get(key, {})
            J = ", ".join(f"{x:.2f}" for x in a["delivered_impulse_Ns"])
            L.append(f"| {LABELS[key]} | {clock} | {_pct(e['max_push_ratio'])} | "
                     f"{'yes' if a['recovered'] else 'no'} ({'fell, ' if a['fell'] else ''}"
                     f"{_fmt(a['steps_to_converge'])} / {_fmt(a['steps_to_recover'])}), "
                     f"{_fmt(a['violations'])}, ({J}), {a['optimal_fallbacks']} | "
                     f"{_fmt(b.get('steps_to_converge'))}, {_fmt(b.get('violations'))} |")
    L.append("")
    L.append("Thesis: Scenario A converges in 5, recovers in 8, no violation; Scenario B "
             "converges in 9, no violation.")
    L += ["", "## Far backward start (p, q) ≈ (0.57, −0.37), §3-3-5 and Scenario B", "",
          "| run | clock | fell | steps to converge | violations | first L_i | thesis |",
          "|---|---|---|---|---|---|---|"]
    for clock in clocks:
        for k, b in rep["clocks"][clock]["backward"].items():
            th = b.get("thesis") or {}
            L.append(f"| {k} | {clock} | {b['fell']} | {_fmt(b['steps_to_converge'])} | "
                     f"{_fmt(b['violations'])} | {b['first_steps_L']} | "
                     f"{th.get('steps_to_converge', '—')} steps; {th.get('constraints', '')} |")
    L += ["", "## Assumptions", "",
          "* **Clocks** (spec ch3 A9): *printed* runs the Table 3-2 references on the local "
          "step time with period T_c, so they jump at a touchdown when T_i ≠ T_c and S3's only "
          "input T_i changes the disturbance every step; *step* runs one period per planned "
          "step T_i, amplitudes as printed, so at T_i = T_min ≈ 0.22 s the height reference "
          "asks ÿ = 0.025 (2π/T_i)² ≈ 21 m/s² > g and the stance leg pulls (counted above).",
          "* **Convergence** (\"full stability\") is not quantified in the thesis (spec ch3 "
          f"A13): pinwalk's criterion is the one above, ±{cfg['tol_cycle_m']:g} m of q_c over "
          f"{cfg['settle_steps']} steps.",
          "* **Momentum-controller gains** are not given (spec A8): k_p = 400, k_v = 40 for "
          "both loops. The stance foot never leaves the ground (§3-3-1): a pull is flagged.",
          "* **S1** uses a constant k = 5 with CoP saturation at ±0.11 m (spec A4).",
          "* **S2 backward start**: q_{1,0} = −0.37 lies outside S2's region |q| < 0.300 "
          "(3-24), so with the L_max gain limit S2 provably diverges; the thesis's 7-step "
          "convergence needs the limit disabled (`s2_no_L_max`), which violates L_max (A7).",
          "* **Replanning**: S1–S4 and the optimal controller's thesis mode decide (L_i, T_i) "
          "once per step at touchdown (spec ch3 A10, ch4 §1.6: (4-12) with t held fixed); the "
          "online mode re-solves U(T, L, t) every tick from (2-21), the thesis's future work "
          "(Ch. 5 item 9). ω = √(g/h) constant in the stabilizers (spec A11).",
          "* **Safe fallback** of the optimal controller: when its line search fails or its "
          "answer breaks a hard limit it executes the best hard-feasible point of a (T, L) "
          "grid (see `pinwalk/stabilizers/optimal.py`), flagged `optimal_fallback`; "
          f"{rep['optimal_fallbacks_total']} steps of the {rep['walks']} walks used one, and "
          f"**{rep['degenerate_plans_total']} degenerate plans** (T < T_min(L), "
          "|V̄_swing| > V_max or |L| > L_max) were executed.",
          "", f"{rep['walks']} walks in {rep['walk_s']:.1f} s (workers: {cfg['workers']}); "
          f"total {rep['runtime_s']:.1f} s.", ""]
    return "\n".join(L)
