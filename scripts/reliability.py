#!/usr/bin/env python
"""Reliability report of the command line, every check in fresh processes and temporary
directories (:mod:`pinwalk.studies.reliability`):

* determinism: the same robot walk (optimal controller, Table 3-2 push) in 3 fresh processes,
  ``log.npz`` compared array by array bit for bit (wall-clock ``*_us`` timings excluded) and
  ``steps.json`` byte for byte;
* the concurrency race: two ``pinwalk walk`` with the same default ``--out`` started together;
* every bad input of ``pinwalk`` and the scripts: exit status, one stderr line, no traceback;
* ``kill -9`` of a running sweep (walk engine): its workers afterwards, the resume's repair of a
  cut last line, a cut header (the kill point is drawn from ``--seed``);
* peak RSS of ``pinwalk walk --plant robot --steps N`` for each N of ``--rss-steps``.

    python scripts/reliability.py --json [--seed 0] [--rss-steps 200,2000] [--only NAME,...]
"""

from __future__ import annotations

import json
import sys

from pinwalk import ParameterError, Parser, check_int, reliability, script_entry

CHECKS = ("determinism", "race", "bad_inputs", "sweep_kill_resume", "peak_rss")


def _steps_list(text: str) -> list[int]:
    try:
        vals = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ParameterError(f"--rss-steps = {text!r} is not a comma list of whole numbers "
                             "(e.g. 200,2000)") from None
    return [check_int("--rss-steps", v, 1, 10000) for v in vals]


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print only JSON on stdout")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sweep's kill point (0)")
    ap.add_argument("--rss-steps", default="200,2000",
                    help="comma list of robot walk lengths for peak RSS, 1..10000 "
                         "(default 200,2000)")
    ap.add_argument("--only", default=",".join(CHECKS),
                    help=f"comma list of checks to run (default all: {', '.join(CHECKS)})")
    a = ap.parse_args(argv)
    steps = _steps_list(a.rss_steps)
    only = [c.strip() for c in a.only.split(",") if c.strip()]
    for c in only:
        if c not in CHECKS:
            raise ParameterError(f"--only {c!r} is not a check; available: {', '.join(CHECKS)}")
    out: dict = {"seed": a.seed}
    log = (lambda m: None) if a.json else (lambda m: print(m, file=sys.stderr, flush=True))
    if "determinism" in only:
        log("determinism: 3 fresh processes ...")
        out["determinism"] = reliability.determinism(3)
    if "race" in only:
        log("race: two default runs at once ...")
        out["race"] = reliability.race()
    if "bad_inputs" in only:
        log(f"bad inputs: {len(reliability.BAD_INPUTS)} commands ...")
        out["bad_inputs"] = reliability.bad_inputs()
    if "sweep_kill_resume" in only:
        log("sweep: kill -9 and resume ...")
        out["sweep_kill_resume"] = reliability.sweep_kill_resume(a.seed)
    if "peak_rss" in only:
        out["peak_rss"] = []
        for n in steps:
            log(f"peak RSS: pinwalk walk --plant robot --steps {n} ...")
            out["peak_rss"].append(reliability.peak_rss(n))
    if a.json:
        print(json.dumps(out, indent=2))
        return 0
    for k, v in out.items():
        if k == "bad_inputs":
            print(f"bad_inputs: {v['ok']}/{v['cases']} one-line exit 2, {v['tracebacks']} "
                  "tracebacks")
            for r in v["rows"]:
                if not r["ok"]:
                    print(f"   FAIL {r['command']}: exit {r['exit']}, {r['stderr']}")
        else:
            print(f"{k}: {json.dumps(v)}")
    return 0


if __name__ == "__main__":
    sys.exit(script_entry(main))
