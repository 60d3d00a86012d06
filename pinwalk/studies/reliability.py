"""Reliability checks of the command line, each in fresh processes (``scripts/reliability.py``).

* :func:`determinism` — the same robot walk in N fresh processes: ``log.npz`` compared array by
  array, bit for bit (the wall-clock timing signals ``*_us`` excluded: they are measurements
  of this machine, not results), and ``steps.json``;
* :func:`race` — two ``pinwalk walk`` runs started together with the same default ``--out``:
  two directories, both complete (``summary.json``, no ``INCOMPLETE`` marker);
* :data:`BAD_INPUTS` / :func:`bad_inputs` — every class of bad input of ``pinwalk`` and the
  scripts: exit status, one line on stderr naming the value, no traceback, time taken;
* :func:`sweep_kill_resume` — ``kill -9`` of a running sweep: its worker processes afterwards,
  a cut last line repaired on resume (and said so), a cut header reported as such;
* :func:`peak_rss` — peak resident memory of ``pinwalk walk --plant robot --steps N``.

Every run happens in a temporary directory (its own working directory: default outputs land
there, never in the checkout).
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pinwalk.signals import load_log

__all__ = ["BAD_INPUTS", "BadInput", "bad_inputs", "determinism", "peak_rss", "race",
           "run_bad_input", "sweep_kill_resume"]

REPO = Path(__file__).resolve().parents[2]
SCRIPTS = REPO / "scripts"
#: signals that are wall-clock measurements of the machine (excluded from bit comparisons)
TIMING_SUFFIX = "_us"


def _env() -> dict:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1")
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    return env


def command(argv: list[str]) -> list[str]:
    """``["pinwalk", ...]`` or ``["scripts/NAME.py", ...]`` as a command of this Python."""
    if argv[0] == "pinwalk":
        return [sys.executable, "-m", "pinwalk.cli", *argv[1:]]
    return [sys.executable, str(REPO / argv[0]), *argv[1:]]


def _run(argv: list[str], cwd: Path, timeout: float = 600.0) -> subprocess.CompletedProcess:
    return subprocess.run(command(argv), cwd=cwd, env=_env(), capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


# ------------------------------------------------------------------------------ determinism
def compare_logs(a: Path, b: Path) -> dict:
    """Bitwise comparison of two ``log.npz``: the signals that differ, with the first
    differing tick and the largest absolute difference."""
    la, lb = load_log(a), load_log(b)
    out = {"signals": 0, "differ": {}}
    for k in sorted(set(la) | set(lb)):
        if k.endswith(TIMING_SUFFIX):
            continue
        out["signals"] += 1
        x, y = la.get(k), lb.get(k)
        if x is None or y is None or x.shape != y.shape or x.dtype != y.dtype:
            out["differ"][k] = {"shape": [None if x is None else list(x.shape),
                                          None if y is None else list(y.shape)]}
            continue
        if x.tobytes() == y.tobytes():
            continue
        xf, yf = x.astype(float).reshape(len(x), -1), y.astype(float).reshape(len(y), -1)
        same = (xf == yf) | (np.isnan(xf) & np.isnan(yf))  # a NaN in both is no difference
        rows = np.nonzero(~same.all(axis=1))[0]
        d = np.where(same, 0.0, np.abs(xf - yf))
        out["differ"][k] = {"first_tick": int(rows[0]) if len(rows) else None,
                            "max_abs": float(np.nanmax(d)) if np.isfinite(d).any() else None}
    return out


def determinism(n: int = 3, argv: tuple[str, ...] = (
        "pinwalk", "walk", "--plant", "robot", "--stabilizer", "optimal", "--push", "1.0",
        "--viz", "none")) -> dict:
    """Run ``argv`` in ``n`` fresh processes (each its own ``--out``); compare every run's
    ``log.npz`` and ``steps.json`` with the first's, bit for bit."""
    with tempfile.TemporaryDirectory(prefix="pinwalk-det-") as tmp:
        tmp = Path(tmp)
        outs = []
        for k in range(n):
            out = tmp / f"run{k}"
            r = _run([*argv, "--out", str(out)], tmp)
            if r.returncode != 0:
                return {"runs": n, "error": f"run {k} exited {r.returncode}: "
                                            f"{r.stderr.strip()[-300:]}"}
            outs.append(out)
        ref = outs[0]
        pairs = []
        for o in outs[1:]:
            c = compare_logs(ref / "log.npz", o / "log.npz")
            c["steps_json_identical"] = ((ref / "steps.json").read_bytes()
                                         == (o / "steps.json").read_bytes())
            pairs.append(c)
        identical = all(not c["differ"] and c["steps_json_identical"] for c in pairs)
        return {"runs": n, "command": " ".join(argv), "bit_identical": identical,
                "signals_compared": pairs[0]["signals"] if pairs else 0,
                "excluded": f"*{TIMING_SUFFIX} (wall-clock timings)", "pairs": pairs}


# ------------------------------------------------------------------------------ concurrency
def race(argv: tuple[str, ...] = ("pinwalk", "walk", "--plant", "torso", "--stabilizer", "s4",
                                  "--viz", "none"), n: int = 2) -> dict:
    """Start ``n`` runs of ``argv`` (default ``--out``) together in one working directory:
    the run directories they wrote, and whether each is complete."""
    with tempfile.TemporaryDirectory(prefix="pinwalk-race-") as tmp:
        tmp = Path(tmp)
        procs = [subprocess.Popen(command(list(argv)), cwd=tmp, env=_env(),
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  stdin=subprocess.DEVNULL) for _ in range(n)]
        codes = [p.wait(timeout=600) for p in procs]
        for p in procs:
            p.stdout.close()
            p.stderr.close()
        dirs = sorted(p for p in (tmp / "runs").iterdir()) if (tmp / "runs").is_dir() else []
        complete = [d.name for d in dirs
                    if (d / "summary.json").is_file() and not (d / "INCOMPLETE").exists()]
        return {"runs": n, "exit_codes": codes, "directories": [d.name for d in dirs],
                "complete": complete,
                "ok": all(c == 0 for c in codes) and len(complete) == n == len(dirs)}


# ------------------------------------------------------------------------------ bad inputs
@dataclass(frozen=True)
class BadInput:
    """One bad invocation: its class, the command (``{tmp}``: an empty directory, ``{file}``:
    a regular file) and a text its one-line error must contain (the value or option)."""

    kind: str
    argv: tuple[str, ...]
    names: str


def _b(kind: str, names: str, *argv: str) -> BadInput:
    return BadInput(kind, tuple(argv), names)


BAD_INPUTS: tuple[BadInput, ...] = (
    # non-finite numbers
    _b("non-finite", "nan", "pinwalk", "cycles", "--L", "nan"),
    _b("non-finite", "inf", "pinwalk", "walk", "--plant", "torso", "--h", "inf"),
    _b("non-finite", "nan", "pinwalk", "walk", "--plant", "torso", "--dt", "nan"),
    _b("non-finite", "nan", "pinwalk", "sweep", "--grid=0:1:nan,0:0.3:3", "--out", "{tmp}/s"),
    _b("non-finite", "inf", "pinwalk", "sweep", "--grid=0:inf:3,0:0.3:3", "--out", "{tmp}/s"),
    _b("non-finite", "--perturb-xd", "pinwalk", "compare", "--perturb-xd", "nan"),
    _b("non-finite", "--duration", "scripts/view_robot.py", "{tmp}/r.html", "--duration", "nan"),
    # numbers outside their range
    _b("range", "--steps", "pinwalk", "walk", "--plant", "torso", "--steps", "0"),
    _b("range", "--steps", "pinwalk", "walk", "--plant", "torso", "--steps", "10001"),
    _b("range", "push ratio", "pinwalk", "walk", "--plant", "torso", "--push", "-1"),
    _b("range", "--push-step", "pinwalk", "walk", "--plant", "torso", "--push", "1",
       "--push-step", "30"),
    _b("range", "--push-t", "pinwalk", "walk", "--plant", "torso", "--push", "1",
       "--push-t", "-1"),
    _b("range", "--steps", "pinwalk", "sweep", "--steps", "100000000", "--out", "{tmp}/s"),
    _b("range", "T_MAX = 5", "pinwalk", "sweep", "--grid=0:1:2,0:5:3", "--out", "{tmp}/s"),
    _b("range", "T_MAX = 5", "pinwalk", "sweep", "--grid=0:1:2,2.5:5:2", "--out", "{tmp}/s"),
    _b("range", "--workers", "pinwalk", "sweep", "--plant", "torso", "--workers", "0",
       "--out", "{tmp}/s"),
    _b("range", "--steps", "pinwalk", "compare", "--steps", "0"),
    _b("range", "--duration", "scripts/view_robot.py", "{tmp}/r.html", "--duration", "-1"),
    _b("range", "--steps", "scripts/bench_sim.py", "--steps", "0"),
    _b("range", "--n", "scripts/bench_stabilizers.py", "--n", "-5"),
    _b("range", "--steps", "scripts/profile_tick.py", "--steps", "0"),
    _b("range", "--cases", "scripts/bench_sweep.py", "--cases", "0"),
    _b("range", "--cases", "scripts/push_campaign.py", "--cases", "0", "--out", "{tmp}/c"),
    _b("range", "push_ratio_max", "scripts/push_campaign.py", "--push-max", "0", "--out",
       "{tmp}/c"),
    _b("range", "--steps", "scripts/walk.py", "--plant", "torso", "--steps", "0"),
    _b("range", "--steps", "scripts/compare_models.py", "--steps", "0"),
    # unknown names
    _b("name", "nope", "pinwalk", "walk", "--plant", "nope"),
    _b("name", "nope", "pinwalk", "walk", "--viz", "nope"),
    _b("name", "nope", "pinwalk", "walk", "--robot", "nope"),
    _b("name", "nope", "pinwalk", "reproduce", "--clock", "nope", "--out", "{tmp}/r"),
    _b("name", "nope", "pinwalk", "walk", "--plant", "torso", "--clock", "nope"),
    _b("name", "nope", "pinwalk", "sweep", "--stabilizer", "nope", "--out", "{tmp}/s"),
    _b("name", "nope", "pinwalk", "compare", "--robot", "nope"),
    _b("name", "nope", "scripts/push_recovery.py", "--plant", "nope"),
    _b("name", "nope", "scripts/push_campaign.py", "--stabilizer", "nope", "--out", "{tmp}/c"),
    _b("name", "localhost:8786", "pinwalk", "sweep", "--plant", "torso", "--scheduler",
       "localhost:8786", "--out", "{tmp}/s"),
    # usage (argparse)
    _b("usage", "--fast", "pinwalk", "bench", "--fast"),
    _b("usage", "'x'", "pinwalk", "walk", "--steps", "x"),
    _b("usage", "--fast", "scripts/bench.py", "--fast"),
    # unusable output paths
    _b("out", "{file}", "pinwalk", "walk", "--plant", "torso", "--out", "{file}"),
    _b("out", "{file}", "pinwalk", "walk", "--plant", "torso", "--out", "{file}/sub"),
    _b("out", "/sys/pinwalk-run", "pinwalk", "walk", "--plant", "torso", "--out",
       "/sys/pinwalk-run"),
    _b("out", "/sys/kernel", "pinwalk", "walk", "--plant", "torso", "--out", "/sys/kernel",
       "--force"),
    _b("out", "{tmp}", "pinwalk", "phase-plane", "--out", "{tmp}"),
    _b("out", "{file}", "pinwalk", "reproduce", "--out", "{file}"),
    _b("out", "{file}", "pinwalk", "sweep", "--out", "{file}"),
    _b("out", "{file}", "pinwalk", "compare", "--out", "{file}"),
    _b("out", "{tmp}", "scripts/view_robot.py", "{tmp}"),
    _b("out", "{file}", "scripts/walk.py", "--plant", "torso", "--out", "{file}"),
    _b("out", "{file}", "scripts/thesis_figures.py", "--out", "{file}"),
    _b("out", "{file}", "scripts/push_campaign.py", "--out", "{file}"),
    # the live viewer's address
    _b("zmq", "--zmq-url", "pinwalk", "walk", "--plant", "torso", "--viz", "live",
       "--zmq-url", "localhost"),
    _b("zmq", "--zmq-url", "pinwalk", "walk", "--plant", "torso", "--zmq-url",
       "tcp://127.0.0.1:6000"),
    _b("zmq", "--zmq-url", "scripts/view_robot.py", "{tmp}/r.html", "--zmq-url",
       "tcp://127.0.0.1:6000"),
)


def run_bad_input(case: BadInput, tmp: Path) -> dict:
    """Run one :class:`BadInput` with ``tmp`` as working directory; what it gave."""
    file = tmp / "a-file"
    file.write_text("not a directory\n")
    empty = tmp / "empty"
    empty.mkdir(exist_ok=True)
    argv = [a.replace("{tmp}", str(empty)).replace("{file}", str(file)) for a in case.argv]
    names = case.names.replace("{tmp}", str(empty)).replace("{file}", str(file))
    before = sorted(p.name for p in tmp.iterdir())
    t0 = time.perf_counter()
    r = _run(argv, tmp, timeout=120)
    secs = time.perf_counter() - t0
    lines = r.stderr.splitlines()
    after = sorted(p.name for p in tmp.iterdir())
    return {"kind": case.kind, "command": " ".join(case.argv), "exit": r.returncode,
            "stderr_lines": len(lines), "stderr": lines[-1] if lines else "",
            "names_value": names in r.stderr, "traceback": "Traceback" in r.stderr,
            "wrote": sorted(set(after) - set(before)) + sorted(
                p.name for p in empty.iterdir()), "seconds": round(secs, 2),
            "ok": (r.returncode == 2 and len(lines) == 1 and names in r.stderr
                   and "Traceback" not in r.stderr)}


def bad_inputs(cases=BAD_INPUTS) -> dict:
    """:func:`run_bad_input` over ``cases``, each in a fresh temporary directory."""
    rows = []
    for case in cases:
        with tempfile.TemporaryDirectory(prefix="pinwalk-bad-") as tmp:
            rows.append(run_bad_input(case, Path(tmp)))
    return {"cases": len(rows), "ok": sum(r["ok"] for r in rows),
            "tracebacks": sum(r["traceback"] for r in rows), "rows": rows}


# ------------------------------------------------------------------------------ sweeps
def _pids_alive(pids: list[int]) -> list[int]:
    alive = []
    for p in pids:
        try:
            os.kill(p, 0)
        except ProcessLookupError:
            continue
        try:  # a zombie (exited, not yet reaped) is not running
            with open(f"/proc/{p}/stat") as f:
                if f.read().split(") ")[-1].startswith("Z"):
                    continue
        except OSError:
            continue
        alive.append(p)
    return alive


def _children(pid: int) -> list[int]:
    import psutil  # lazy: only the kill test needs it

    try:
        return [c.pid for c in psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def sweep_kill_resume(seed: int = 0, argv: tuple[str, ...] = (
        "pinwalk", "sweep", "--plant", "torso", "--stabilizer", "s4",
        "--grid=-40:40:9,0.05:0.3:3", "--workers", "2")) -> dict:
    """``kill -9`` a running walk-engine sweep after a (seeded) number of stored cases; then:
    its worker processes still running, a cut line appended (an interrupted write) and the
    resume's report, and a file with a cut header and its report."""
    rng = random.Random(seed)
    with tempfile.TemporaryDirectory(prefix="pinwalk-sweep-") as tmp:
        tmp = Path(tmp)
        out = tmp / "sw"
        jsonl = out / "torso__s4.jsonl"
        p = subprocess.Popen(command([*argv, "--out", str(out), "--json"]), cwd=tmp,
                             env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             stdin=subprocess.DEVNULL, start_new_session=True)
        kill_after = rng.randint(2, 6)
        t0 = time.monotonic()
        rows = 0
        workers: list[int] = []
        while time.monotonic() - t0 < 300 and p.poll() is None:
            workers = sorted(set(workers) | set(_children(p.pid)))
            if jsonl.exists():
                rows = max(0, len(jsonl.read_bytes().splitlines()) - 1)
                if rows >= kill_after:
                    break
            time.sleep(0.05)
        killed = p.poll() is None
        if killed:
            os.kill(p.pid, signal.SIGKILL)
        p.wait()
        time.sleep(2.0)  # workers that follow their parent have 1 s to notice
        alive = _pids_alive(workers)
        for w in alive:  # leave nothing behind
            try:
                os.kill(w, signal.SIGKILL)
            except ProcessLookupError:
                pass
        with open(jsonl, "ab") as f:  # an interrupted append: a cut last line
            f.write(b'{"i": 99999, "J": 1.')
        r = _run([*argv, "--out", str(out), "--json"], tmp)
        resumed = json.loads(r.stdout) if r.returncode == 0 else {}
        row = next(iter(resumed.values()), {})
        # a cut header: the first write of a results file interrupted
        out2 = tmp / "sw2"
        out2.mkdir()
        (out2 / "torso__s4.jsonl").write_bytes(b'{"header": {"plant": "tor')
        r2 = _run([*argv, "--grid=0:0:1,0.1:0.1:1", "--out", str(out2), "--json"], tmp)
        return {"seed": seed, "kill_after_rows": kill_after, "rows_at_kill": rows,
                "killed": killed, "workers_seen": len(workers),
                "workers_alive_after_kill": len(alive),
                "resume_exit": r.returncode,
                "resume_repair_message": [ln for ln in r.stderr.splitlines()
                                          if "repaired" in ln],
                "resume_complete": bool(row.get("complete")),
                "cut_header_exit": r2.returncode,
                "cut_header_message": [ln for ln in r2.stderr.splitlines() if "header" in ln]}


# ------------------------------------------------------------------------------ memory
def peak_rss(steps: int, argv: tuple[str, ...] = ("pinwalk", "walk", "--plant", "robot")
             ) -> dict:
    """Peak resident set size [MB] of ``argv --steps N`` (``wait4``'s ``ru_maxrss``)."""
    with tempfile.TemporaryDirectory(prefix="pinwalk-rss-") as tmp:
        t0 = time.perf_counter()
        p = subprocess.Popen(command([*argv, "--steps", str(steps), "--out", f"{tmp}/run"]),
                             cwd=tmp, env=_env(), stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, stdin=subprocess.DEVNULL)
        err = p.stderr
        tail = b""
        while chunk := err.read(65536):
            tail = (tail + chunk)[-2000:]
        _, status, ru = os.wait4(p.pid, 0)
        p.returncode = os.waitstatus_to_exitcode(status)
        err.close()
        wall = time.perf_counter() - t0
        summary = Path(tmp, "run", "summary.json")
        s = json.loads(summary.read_text()) if summary.exists() else {}
        return {"steps": steps, "exit": p.returncode, "peak_rss_MB": round(ru.ru_maxrss / 1e3, 1),
                "wall_s": round(wall, 1),
                "simulated_s": s.get("timing", {}).get("simulated_s"),
                "steps_walked": s.get("steps"), "fell": s.get("fell"),
                "plot_stride": s.get("plot_stride"), "replay_window_s": s.get("replay_window_s"),
                "stderr_tail": tail.decode(errors="replace").replace("\r", "\n")
                .strip().splitlines()[-1:] if p.returncode else []}
