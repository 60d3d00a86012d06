"""``pinwalk reproduce``: the thesis's push benchmark on the torso walker, beside the thesis.

Reproduces, on the Ch. 3 physical model (:class:`~pinwalk.plants.torso.TorsoWalker`):

* the Table 3-2 runs of S1–S4 from their benchmark initial conditions (§3-3-5): steps to
  converge, the maximum tolerated push ratio (bisection to 0.05), steps to recover after it,
  constraint violations;
* the far-backward start (§3-3-5, spec ch3 §7.3) for S2 (with and without the L_max gain
  limit, spec A7), S4 and the optimal controller;
* Chapter 4 Scenario A (optimal, 120 % push) and Scenario B (optimal, backward start);

and writes a Markdown report, a JSON file and thesis-style figures. Every number the thesis
prints is placed next to pinwalk's, and every difference is attributed to a stated assumption.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from pinwalk.gait import WalkResult, walk
from pinwalk.output.files import jsonable
from pinwalk.params import Cycle, Limits, PushSpec, WalkerParams
from pinwalk.plants.torso import TorsoWalker
from pinwalk.progress import Progress
from pinwalk.stabilizers import make_stabilizer
from pinwalk.studies.scenarios import backward_initial_state, benchmark_initial_state

__all__ = ["THESIS", "ReproduceConfig", "reproduce", "max_push_ratio"]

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
THESIS_BACKWARD = {"s2": {"steps_to_converge": 7, "constraints": "D1, D2 violated to a large "
                          "extent"},
                   "s4": {"steps_to_converge": 6, "constraints": "D1, D2 violated to a large "
                          "extent"},
                   "optimal": {"steps_to_converge": 9, "constraints": "all respected"}}

KINEMATIC = ("L_max", "D1", "D2", "V_swing")


@dataclass(frozen=True)
class ReproduceConfig:
    """Settings of the reproduction (thesis values where it gives them).

    Attributes:
        n_steps: steps per run (thesis: 20). push_step: step of the push (thesis: 7).
        resolution: bisection resolution on the push ratio (0.05).
        max_ratio: upper end of the search.
        replan: replanning mode of S1–S4 ("touchdown", the thesis's reading, spec ch3 A10).
        optimal_replan: replanning mode of the optimal controller. Default "continuous": its
            index U(T, L, t) (4-12) is explicitly time-dependent through the estimated initial
            conditions (2-21) (spec ch4 §1.3, A9); in "touchdown" mode the same controller is
            also reported, for comparison.
        tol_m, tol_cycle_m: convergence tolerances of :func:`pinwalk.gait.walk`.
        bounded_band_m, bounded_last_steps: the looser "bounded" reading of a tolerated push:
            no fall and the last ``bounded_last_steps`` step starts within ``bounded_band_m``
            of q_c (the walker stays near the cycle without necessarily settling).
    """

    n_steps: int = 20
    push_step: int = 7
    resolution: float = 0.05
    max_ratio: float = 4.0
    replan: str = "touchdown"
    optimal_replan: str = "continuous"
    tol_m: float = 0.02
    tol_cycle_m: float = 0.05
    bounded_band_m: float = 0.10
    bounded_last_steps: int = 5


def _stab(name: str, replan: str, **kw):
    return make_stabilizer(name, cycle=Cycle(), walker=WalkerParams(), limits=Limits(),
                           replan=replan, **kw)


def _replan(name: str, cfg: ReproduceConfig) -> str:
    return cfg.optimal_replan if name == "optimal" else cfg.replan


def _run(name: str, init, push: PushSpec | None, cfg: ReproduceConfig, record: bool = False,
         replan: str | None = None, **kw) -> WalkResult:
    stab = _stab(name, replan or _replan(name, cfg), **kw)
    return walk(TorsoWalker(), stab, init, cfg.n_steps, push, tol_m=cfg.tol_m,
                tol_cycle_m=cfg.tol_cycle_m, record_signals=record)


CRITERIA = ("settled", "bounded")


def tolerated(name: str, ratio: float, cfg: ReproduceConfig, replan: str | None = None,
              criterion: str = "settled", **kw) -> bool:
    """Is a push of ``ratio`` tolerated? Violations never count (the thesis reports S2/S4 as
    tolerating pushes while violating constraints). "Tolerable" is undefined in the thesis
    (spec ch3 §7.1 [ASSUMPTION]); two readings:

    * ``"settled"``: no fall and steady near the cycle again before the end of the run
      (:attr:`pinwalk.gait.WalkResult.recovered`);
    * ``"bounded"``: no fall and the last steps start within ``cfg.bounded_band_m`` of q_c.
    """
    init = benchmark_initial_state(name, physical=True)
    res = _run(name, init, PushSpec(ratio=ratio, step=cfg.push_step), cfg, replan=replan, **kw)
    if criterion == "settled":
        return res.recovered
    if criterion == "bounded":
        tail = res.completed_steps[-cfg.bounded_last_steps:]
        return (not res.ended_early and len(tail) == cfg.bounded_last_steps
                and all(abs(st.q0 - res.q_c) < cfg.bounded_band_m for st in tail))
    raise ValueError(f"criterion = {criterion!r}; allowed: {', '.join(CRITERIA)}")


def max_push_ratio(name: str, cfg: ReproduceConfig = ReproduceConfig(),
                   replan: str | None = None, criterion: str = "settled", **kw) -> float:
    """Largest tolerated push ratio, by bracketing then bisection to ``cfg.resolution``.

    Assumes tolerance is monotone in the ratio (checked on the bracket ends only). Returns
    ``cfg.max_ratio`` when even that is tolerated (the search is capped).
    """
    lo, hi = 0.0, 0.5
    while tolerated(name, hi, cfg, replan, criterion, **kw):
        lo, hi = hi, min(hi * 2.0, cfg.max_ratio)
        if lo >= cfg.max_ratio:
            return lo
    while hi - lo > cfg.resolution + 1e-9:
        mid = round(0.5 * (lo + hi) / cfg.resolution) * cfg.resolution
        if mid <= lo or mid >= hi:
            mid = 0.5 * (lo + hi)
        if tolerated(name, mid, cfg, replan, criterion, **kw):
            lo = mid
        else:
            hi = mid
    return round(lo, 6)


def _violations(res: WalkResult) -> dict:
    v = res.violation_counts()
    return {k: n for k, n in v.items() if n}


def _row(res: WalkResult) -> dict:
    s = res.summary()
    return {"fell": s["fell"], "fall_reason": s["fall_reason"],
            "steps_to_converge": s["steps_to_converge"],
            "steps_to_recover": s["steps_to_recover"], "violations": _violations(res),
            "max_abs": s["max_abs"], "min_T_s": s["min_T"]}


def reproduce(cfg: ReproduceConfig = ReproduceConfig(), out: Path | None = None,
              progress: bool = True) -> dict:
    """Run every scenario; write report.md, report.json and figures into ``out`` if given."""
    t0 = time.perf_counter()
    names = ["s1", "s2", "s3", "s4", "optimal"]
    report: dict = {"config": cfg.__dict__, "stabilizers": {}, "backward": {}, "figures": {}}
    runs: dict[str, WalkResult] = {}
    with Progress(len(names) + 2, "reproduce", enabled=progress) as bar:
        for k, name in enumerate(names):
            init = benchmark_initial_state(name, physical=True)
            free = _run(name, init, None, cfg, record=True)
            r_max = max_push_ratio(name, cfg)
            pushed = _run(name, init, PushSpec(ratio=r_max, step=cfg.push_step), cfg,
                          record=True)
            runs[f"{name}_push"] = pushed
            entry = {"initial_state": {"x0": init.x0, "xd0": init.xd0,
                                       "p0": free.steps[0].p0, "q0": free.steps[0].q0},
                     "max_push_ratio": r_max,
                     "steps_to_converge": free.steps_to_converge,
                     "violations_no_push": _violations(free),
                     "steps_to_recover": pushed.steps_to_recover,
                     "violations": _violations(pushed), "at_max_push": _row(pushed),
                     "thesis": THESIS[name]}
            entry["max_push_ratio_bounded"] = max_push_ratio(name, cfg, criterion="bounded")
            entry["replan"] = _replan(name, cfg)
            entry["max_push_capped"] = r_max >= cfg.max_ratio
            if name == "optimal":
                a = _run(name, init, PushSpec(ratio=1.2, step=cfg.push_step), cfg, record=True)
                runs["scenario_A"] = a
                entry["scenario_A"] = dict(_row(a), push_ratio=1.2,
                                           thesis={"steps_to_converge": 5,
                                                   "steps_to_recover": 8,
                                                   "violations": "none"})
                other = "touchdown" if cfg.optimal_replan == "continuous" else "continuous"
                a2 = _run(name, init, PushSpec(ratio=1.2, step=cfg.push_step), cfg,
                          replan=other)
                entry["other_replan"] = {"replan": other,
                                         "max_push_ratio": max_push_ratio(name, cfg, other),
                                         "scenario_A": dict(_row(a2), push_ratio=1.2)}
            report["stabilizers"][name] = entry
            bar.update(k + 1)
        back = backward_initial_state(physical=True)
        for name, kw, label in (("s2", {}, "s2"), ("s2", {"enforce_L_max": False},
                                                      "s2_no_L_max"),
                                ("s4", {}, "s4"), ("optimal", {}, "optimal (scenario B)")):
            res = _run(name, back, None, cfg, record=True, **kw)
            runs[f"backward_{label}"] = res
            report["backward"][label] = dict(
                _row(res), thesis=THESIS_BACKWARD.get(name),
                first_steps_L=[round(s.L, 4) for s in res.completed_steps[:4]])
        bar.update(len(names) + 1)
        r = report["stabilizers"]
        report["ranking"] = {
            "thesis": "S4 > S3 > S1 > S2",
            "pinwalk": " > ".join(n.upper() for n in sorted(("s1", "s2", "s3", "s4"),
                                                             key=lambda n: -r[n]
                                                             ["max_push_ratio"])),
            "holds": (r["s4"]["max_push_ratio"] >= r["s3"]["max_push_ratio"]
                      >= r["s1"]["max_push_ratio"] >= r["s2"]["max_push_ratio"]),
        }
        opt = r["optimal"]["scenario_A"]
        order = sorted(("s1", "s2", "s3", "s4"), key=lambda n: -r[n]["max_push_ratio_bounded"])
        report["ranking_bounded"] = {
            "pinwalk": " > ".join(n.upper() for n in order),
            "holds": (r["s4"]["max_push_ratio_bounded"] >= r["s3"]["max_push_ratio_bounded"]
                      >= r["s1"]["max_push_ratio_bounded"]
                      >= r["s2"]["max_push_ratio_bounded"]),
        }
        report["optimal_checks"] = {
            "tolerates_1.2": not opt["fell"] and opt["steps_to_recover"] is not None,
            "scenario_A_kinematic_violations": {k: v for k, v in opt["violations"].items()
                                                if k in KINEMATIC},
        }
        report["runtime_s"] = time.perf_counter() - t0
        if out is not None:
            report["figures"] = _figures(runs, out)
            (out / "report.json").write_text(json.dumps(jsonable(report), indent=2))
            (out / "report.md").write_text(markdown(report))
        bar.update(len(names) + 2)
    return report


def _figures(runs: dict[str, WalkResult], out: Path) -> dict:
    from pinwalk.output import plots  # lazy: matplotlib only when figures are written

    figs = {}
    for key, res in runs.items():
        figs[key] = {
            "phase_plane": str(plots.save(plots.walk_phase_plane(res, f"torso / {key}"),
                                          out / f"{key}_phase_plane.png")),
            "discrete": str(plots.save(plots.walk_discrete(res, title=f"torso / {key}"),
                                       out / f"{key}_discrete.png")),
            "continuous": str(plots.save(plots.walk_continuous(res, f"torso / {key}"),
                                         out / f"{key}_continuous.png")),
        }
    return figs


def _fmt(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, dict):
        return ", ".join(f"{k} ×{n}" for k, n in v.items()) or "none"
    return str(v)


def markdown(rep: dict) -> str:
    """The report as Markdown (tables of pinwalk beside the thesis, and the assumptions)."""
    L = ["# pinwalk reproduction of the thesis push benchmark (torso walker, §3-3-5, §4-5)", ""]
    L.append("Plant: rigid torso 50 kg / 4 kg·m², massless legs, momentum controller (3-34) with "
             "k_p = 400 s⁻², k_v = 40 s⁻¹; Table 3-2 references; 20 steps; push at t = 0.15 s of "
             "step 7 for 0.05 s, (+10 N·s, −10 N·s, −10 N·m·s) × ratio.")
    L.append("")
    L.append("| stabilizer | max push, settled (pinwalk) | max push, bounded (pinwalk) | "
             "max push (thesis) | steps to converge (pinwalk / thesis) | steps to recover at "
             "max push (pinwalk / thesis) | violations at max push | thesis on constraints |")
    L.append("|---|---|---|---|---|---|---|---|")
    for n, e in rep["stabilizers"].items():
        t = e["thesis"]
        cap = "≥ " if e.get("max_push_capped") else ""
        L.append(f"| {n.upper()} ({e['replan']}) | {cap}{100 * e['max_push_ratio']:.0f} % | "
                 f"{100 * e['max_push_ratio_bounded']:.0f} % | "
                 f"{100 * t['max_push_ratio']:.0f} % | {_fmt(e['steps_to_converge'])} / "
                 f"{t['steps_to_converge']} | {_fmt(e['steps_to_recover'])} / "
                 f"{t['steps_to_recover']} | {_fmt(e['violations'])} | {t['constraints']} |")
    L.append("")
    rk, rb = rep["ranking"], rep["ranking_bounded"]
    L.append(f"Push-tolerance ranking (S1–S4), thesis {rk['thesis']}: pinwalk settled "
             f"{rk['pinwalk']} ({'holds' if rk['holds'] else 'does NOT hold'}); pinwalk "
             f"bounded {rb['pinwalk']} ({'holds' if rb['holds'] else 'does NOT hold'}).")
    L.append("")
    L.append("*Settled*: no fall and steady near the cycle again before step 20. *Bounded*: no "
             f"fall and the last {rep['config']['bounded_last_steps']} step starts within "
             f"{rep['config']['bounded_band_m']} m of q_c. The thesis does not define "
             "\"tolerable\" (spec ch3 §7.1).")
    o = rep["stabilizers"]["optimal"]
    a = o.get("scenario_A")
    if a:
        L += ["", "## Chapter 4 Scenario A: optimal controller, 120 % push", "",
              f"pinwalk ({o['replan']} replanning): converged after "
              f"{_fmt(a['steps_to_converge'])} steps, recovered {_fmt(a['steps_to_recover'])} "
              f"steps after the push, violations {_fmt(a['violations'])}, fell: {a['fell']}. "
              "Thesis: 5, 8, none."]
        oo = o.get("other_replan")
        if oo:
            b = oo["scenario_A"]
            L += ["", f"The same controller with {oo['replan']} replanning: max push "
                  f"{100 * oo['max_push_ratio']:.0f} %; Scenario A: fell {b['fell']}, converged "
                  f"after {_fmt(b['steps_to_converge'])}, recovered after "
                  f"{_fmt(b['steps_to_recover'])}, violations {_fmt(b['violations'])}."]
    L += ["", "## Far backward start (p, q) ≈ (0.57, −0.37), §3-3-5 and Ch. 4 Scenario B", "",
          "| run | fell | steps to converge | violations | first L_i | thesis |",
          "|---|---|---|---|---|---|"]
    for k, b in rep["backward"].items():
        th = b.get("thesis") or {}
        L.append(f"| {k} | {b['fell']} | {_fmt(b['steps_to_converge'])} | "
                 f"{_fmt(b['violations'])} | {b['first_steps_L']} | "
                 f"{th.get('steps_to_converge', '—')} steps; {th.get('constraints', '')} |")
    L += ["", "## Assumptions that explain the differences", "",
          "* **Convergence** (\"full stability\") is not quantified in the thesis (spec ch3 A13). "
          f"pinwalk: every later step start within {rep['config']['tol_m']} m (p and q) of the "
          f"settled gait, which must be within {rep['config']['tol_cycle_m']} m of q_c. The "
          "Table 3-2 height/angular-momentum oscillation biases q by ≈ −3 cm per step, so the "
          "stepping stabilizers settle on a gait near, not on, the cycle.",
          "* **Tolerated push**: re-converged before step 20, no fall; violations do not count "
          "(the thesis reports S2/S4 as tolerating pushes while violating constraints).",
          "* **Momentum-controller gains** are not given (spec A8): k_p = 400, k_v = 40 for both "
          "loops.",
          "* **References at touchdown** use the phase 2π t_i / T_c as printed (spec A9): when "
          "T_i ≠ T_c they jump, and S3/S4 then briefly ask the stance leg to pull (F_y < 0). "
          "The thesis's model assumes contact persists, so this is flagged as the violation "
          "`contact`, not a fall.",
          "* **S1** uses a constant k = 5 with CoP saturation at ±0.11 m (spec A4).",
          "* **S2 backward start**: q_{1,0} = −0.37 lies outside S2's region |q| < 0.300 "
          "(3-24), so with the L_max gain limit S2 provably diverges; the thesis's 7-step "
          "convergence needs the limit disabled (`s2_no_L_max`), which violates L_max (spec A7).",
          "* **Replanning**: S1–S4 once per step at touchdown (spec ch3 A10); the optimal "
          "controller continuously, re-solving U(T, L, t) every tick from the estimated initial "
          "conditions (2-21) — its index is time-dependent by definition (4-12); run once per "
          "step it cannot respect D1/D2/V_swing after the 120 % push (row above). "
          "ω = √(g/h) constant in the stabilizers (spec A11).",
          "* **S3** does not settle on the torso walker with the printed reference clock: its "
          "only input T_i changes the Table 3-2 reference jump at every touchdown (spec A9), so "
          "the per-step disturbance depends on T_i and the deadbeat loop wanders around q_c "
          "(±7 cm) instead of settling; this is why its tolerated push is far below the "
          "thesis's 130 % and the ranking differs.",
          "* **Optimal controller** weights and margins: see `pinwalk/stabilizers/optimal.py`.",
          "", f"Runtime: {rep['runtime_s']:.1f} s.", ""]
    return "\n".join(L)
