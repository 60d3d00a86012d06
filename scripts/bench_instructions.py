#!/usr/bin/env python3
"""Instructions per control tick of the robot walks, counted by valgrind (callgrind).

On a shared machine the wall time of one tick moves by 2x from one run to the next; the number
of instructions it executes does not (two runs of one tree agree to ~0.1 %). This counts them:
every walk runs twice in a fresh process under ``valgrind --tool=callgrind`` with
``PYTHONHASHSEED=0`` — ``--steps`` steps and one step — and the difference of the two counts
over the difference of their ticks is the walk's cost per tick (Python's start-up, the imports
and the set-up cancel). Walks:

* ``s2``: the bench walk of ``pinwalk bench`` (S2 from its cycle on the seven-link robot),
  every signal logged; ``s2-nosignals``: the same without signals (as a sweep runs);
* ``main``: the main job's walk (``pinwalk walk --plant robot --stabilizer optimal --push
  1.0``: continuous replanning, the push in step 7), every signal logged; its long walk has
  the main job's 20 steps unless ``--steps`` says otherwise (the push only in a walk that
  reaches step 7: the 1-step walk has none).

Prints a table, or JSON with ``--json``. Takes minutes: callgrind runs some 50x slower (the
walks of a case run in parallel, one process each).

    python scripts/bench_instructions.py [--walk s2 s2-nosignals main] [--steps N] [--json]

Needs ``valgrind`` on the PATH (one line and exit 2 otherwise).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

from pinwalk import (
    ParameterError,
    Parser,
    RobotPlant,
    Walker,
    WalkSpec,
    check_int,
    cycle_initial_state,
    make_stabilizer,
    run_spec,
    script_entry,
)

WALKS = ("s2", "s2-nosignals", "main")
#: the long walk's steps by default: the bench walk's ~6 (``pinwalk bench``: 10 s at T_c
#: 0.4 s would be 25; 6 keep callgrind's run short), the main job's 20
DEFAULT_STEPS = {"s2": 6, "s2-nosignals": 6, "main": 20}
#: the main job's push step (``WalkSpec.push_step``)
MAIN_PUSH_STEP = WalkSpec.push_step
_COLLECTED = re.compile(r"Collected\s*:\s*(\d+)")


def _ticks(walk: str, steps: int) -> int:
    """Walk ``walk`` for ``steps`` steps here; its number of control ticks."""
    if walk == "main":
        push = 1.0 if steps >= MAIN_PUSH_STEP else 0.0
        return len(run_spec(WalkSpec(plant="robot", stabilizer="optimal", push_ratio=push,
                                     steps=steps), progress=False))
    st = make_stabilizer("s2")
    walker = Walker(RobotPlant(), st, steps, record=walk == "s2",
                    start=cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega))
    return sum(1 for _ in walker)


def _count(walk: str, steps: int) -> tuple[int, int]:
    """(instructions, ticks) of one walk in a fresh process under callgrind."""
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable,
           os.path.abspath(__file__), "--child", walk, str(steps)]
    env = dict(os.environ, PYTHONHASHSEED="0", MPLBACKEND="Agg")
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    m = _COLLECTED.search(r.stderr)
    if r.returncode != 0 or m is None:
        tail = (r.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"the {walk} walk under valgrind failed (exit {r.returncode}): "
                           f"{tail}")
    return int(m.group(1)), int(r.stdout.split()[-1])


def measure(walk: str, steps: int) -> dict:
    """Instructions per tick of ``walk``: the ``steps``-step minus the 1-step walk."""
    with ThreadPoolExecutor(2) as pool:
        (i1, t1), (i2, t2) = pool.map(lambda n: _count(walk, n), (1, steps))
    return {"instructions_per_tick": (i2 - i1) / (t2 - t1), "ticks": t2 - t1,
            "instructions": i2 - i1}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:  # one walk, in the process valgrind runs
        print(_ticks(argv[1], int(argv[2])))
        return 0
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--walk", nargs="+", choices=WALKS, default=list(WALKS),
                    help="walks to count (default: all)")
    ap.add_argument("--steps", type=int, default=None,
                    help="steps of the long walk, 2...40 (default: 6, the main job's 20; "
                    "minus a 1-step walk)")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args(argv)
    if args.steps is not None:
        check_int("--steps", args.steps, 2, 40)
    if shutil.which("valgrind") is None:
        raise ParameterError("valgrind is not on the PATH: this benchmark counts instructions "
                             "with valgrind --tool=callgrind (e.g. apt install valgrind)")
    out = {walk: measure(walk, args.steps or DEFAULT_STEPS[walk]) for walk in args.walk}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for walk, r in out.items():
            print(f"{walk:14s} {r['instructions_per_tick'] / 1e3:8.1f} k instructions a tick "
                  f"({r['ticks']} ticks)")
    return 0


if __name__ == "__main__":
    sys.exit(script_entry(main))
