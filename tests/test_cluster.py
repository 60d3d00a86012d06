"""The Dask engine of the sweeps and the campaign (pinwalk.studies.cluster): the same rows on
this process, a local cluster of 1 and 2 workers and a real scheduler + worker started as
processes; no worker left after ``kill -9`` of the client, and a resume that loses nothing;
one-line errors for bad addresses; the batching rule.

Bit-identity needs walks that are deterministic functions of their inputs. The point-mass and
torso plants are; so is a robot walk since pinwalk loads ProxSuite's generic build (issue 16,
tests/test_determinism.py). Before that, on the Dask branch, a cold-start re-solve of one and
the same QP (``wbc.WholeBodyController``, fallback 1) took 1144 or 1235 iterations in fresh QP
objects — the AVX2 build's dependence on heap alignment that issue 16 found. The robot cases
here still touch no QP fallback, so this test does not depend on that fix."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from pinwalk.errors import CliError, ParameterError
from pinwalk.studies.cluster import ClusterSpec, Engine, Job, choose_batch, code_fingerprint
from pinwalk.studies.sweep import Grid, SweepConfig, run_sweep, run_sweeps, walk_cases

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(
    [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]), "MPLBACKEND": "Agg"}
ENV.pop("DASK_SCHEDULER_ADDRESS", None)


def _rows(path: Path) -> dict[int, str]:
    """Stored rows by case index, as the exact JSON text (bit-identity of every float); a
    line cut by a kill is skipped, as the store's reader does."""
    out = {}
    for line in path.read_text().splitlines()[1:]:
        try:
            out[json.loads(line)["i"]] = line
        except (json.JSONDecodeError, KeyError, TypeError):
            continue
    return out


# -- the batching rule and the specification ----------------------------------------------------
def test_choose_batch():
    assert choose_batch(None, 500, 2) == 1                   # unknown case time: one case
    assert choose_batch(0.04, 500, 2, target_task_s=1.0) == 25
    assert choose_batch(0.8, 500, 2, target_task_s=1.0) == 1
    assert choose_batch(0.001, 40, 2, target_task_s=1.0) == 10   # ≤ remaining / (2 slots)
    assert choose_batch(0.001, 3, 8) == 1
    assert choose_batch(0.5, 7, 2, fixed=4) == 4 and choose_batch(0.5, 3, 2, fixed=4) == 3
    assert choose_batch(0.5, 0, 2) == 0
    for case_s in (1e-6, 1e-3, 0.1, 10.0, math.inf):
        for rem in (1, 2, 17, 1000):
            b = choose_batch(case_s, rem, 3)
            assert 1 <= b <= rem


def test_cluster_spec_validation(monkeypatch):
    for kw in ({"workers": 0}, {"workers": 2.5}, {"workers": True}, {"batch": 0},
               {"target_task_s": 0.0}, {"connect_timeout_s": -1.0}):
        with pytest.raises(ParameterError):
            ClusterSpec(**kw)
    for bad in ("localhost:8786", "tcp://", "tcp://host", "udp://h:1", "tcp://h:70000",
                "tcp://h:1 x"):
        with pytest.raises(ParameterError, match="SCHEME://HOST:PORT"):
            ClusterSpec(scheduler=bad)
    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS", raising=False)
    assert ClusterSpec().address is None and ClusterSpec(workers=3).local_workers == 3
    assert ClusterSpec(scheduler="tcp://10.0.0.5:8786").address == "tcp://10.0.0.5:8786"
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://[::1]:8786")
    assert ClusterSpec().address == "tcp://[::1]:8786"
    assert ClusterSpec(scheduler="local").address is None
    assert ClusterSpec(in_process=True).address is None
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "nonsense")
    with pytest.raises(ParameterError, match="DASK_SCHEDULER_ADDRESS"):
        ClusterSpec()


def test_bad_scheduler_is_one_line_exit_2_before_any_work(tmp_path):
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "pinwalk.cli", "sweep", "--plant", "torso",
                        "--scheduler", "localhost:8786", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120, env=ENV, cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "scheduler = 'localhost:8786'" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists() and time.perf_counter() - t0 < 60


def test_unreachable_scheduler_is_a_cli_error():
    with socket.socket() as s:                   # a port on 127.0.0.1 nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(CliError, match="cannot reach the Dask scheduler"):
        with Engine(ClusterSpec(scheduler=f"tcp://127.0.0.1:{port}", connect_timeout_s=1.0),
                    verbose=False):
            pass


def _double(spec, cases):
    return [{"i": i, "y": spec * i} for i in cases]


def test_in_process_engine_streams_every_row_to_its_sink():
    got: list = []
    jobs = [Job(_double, 2, list(range(5)), got.extend, name="a"),
            Job(_double, 3, [7, 8], got.extend, name="b")]
    with Engine(ClusterSpec(in_process=True)) as eng:
        st = eng.run(jobs, progress=False)
    assert got == [{"i": i, "y": 2 * i} for i in range(5)] + [{"i": 7, "y": 21},
                                                                {"i": 8, "y": 24}]
    assert st.engine == "serial" and st.cases == 7 and st.tasks == 7 and st.workers == 1
    assert [j["cases"] for j in st.jobs] == [5, 2]
    assert st.overhead_per_case_s >= 0 and len(code_fingerprint()) == 16


# -- the same numbers everywhere --------------------------------------------------------------
def _start(cmd: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(cmd, cwd=cwd, env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)


def _stop(procs: list[subprocess.Popen]) -> None:
    """Kill the process groups this test started (each in a session of its own)."""
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        p.wait(timeout=10)


def test_a_robot_case_does_not_depend_on_the_cases_run_before_it():
    """Each case walks a plant of its own: a robot plant reused from a falling walk carries its
    QP warm start into the next walk (measured: q_{n,0} of the next case moved by 1e-9 m), so
    a worker's history would change rows. Case (-25 N s, 0.1 s) touches no QP fallback (at
    most 7 ProxSuite iterations a tick), so its walk is reproducible to the last bit."""
    cfg = SweepConfig(plant="robot", stabilizer="s4", grid=Grid(-25.0, 30.0, 2, 0.05, 0.1, 2),
                      n_steps=5, push_step=2)
    alone = walk_cases(cfg, [(1, -25.0, 0.1)])
    after = walk_cases(cfg, [(2, 30.0, 0.05), (1, -25.0, 0.1)])
    assert after[0]["fell"]                           # the case before it fell (pelvis low)
    assert json.dumps(after[1]) == json.dumps(alone[0])


#: robot cases that need no QP fallback (deterministic; see test_cluster's module docstring)
ROBOT = SweepConfig(plant="robot", stabilizer="s4", grid=Grid(-25.0, -25.0, 1, 0.1, 0.1, 1),
                    n_steps=5, push_step=2)
#: torso cases recovered and not (8 steps: recovery is judged over the 5 step starts after the
#: push step, gait.SETTLE_STEPS)
TORSO = SweepConfig(plant="torso", stabilizer="s2", grid=Grid(-40.0, 20.0, 3, 0.05, 0.3, 2),
                    n_steps=8, push_step=2)


@pytest.mark.slow
def test_rows_identical_in_process_on_1_and_2_local_workers_and_a_real_cluster(tmp_path):
    """Every float of every row (``q_last_m``: the last step's divergent component, 17
    digits) is the same in this process, on a local cluster of 1 and of 2 workers, and on a
    scheduler and a worker started as processes — whatever the batching."""
    ref = run_sweeps([TORSO, ROBOT], tmp_path / "serial", cluster=ClusterSpec(in_process=True),
                     progress=False)
    assert all(r["complete"] and r["engine"] == "serial" for r in ref)
    want = [_rows(Path(r["path"])) for r in ref]
    assert {json.loads(r)["recovered"] for r in want[0].values()} == {True, False}
    for name, spec in (("local1", ClusterSpec(workers=1, dashboard=False)),
                       ("local2", ClusterSpec(workers=2, batch=1, dashboard=False))):
        got = run_sweeps([TORSO, ROBOT], tmp_path / name, cluster=spec, progress=False)
        for r, w in zip(got, want, strict=True):
            assert r["engine"] == "dask" and r["workers"] == int(name[-1]) and r["complete"]
            assert _rows(Path(r["path"])) == w, name

    # a scheduler and a worker, each its own process, on 127.0.0.1 only
    sched_file = tmp_path / "scheduler.json"
    procs = [_start([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1",
                     "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
                    tmp_path)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() or not sched_file.read_text().strip():
            assert procs[0].poll() is None, procs[0].stderr.read().decode()
            assert time.monotonic() < deadline, "the scheduler did not start in 60 s"
            time.sleep(0.2)
        addr = json.loads(sched_file.read_text())["address"]
        assert addr.startswith("tcp://127.0.0.1:")
        procs.append(_start([sys.executable, "-m", "dask", "worker", addr, "--nthreads", "1",
                             "--no-nanny", "--no-dashboard", "--host", "127.0.0.1",
                             "--death-timeout", "60"], tmp_path))
        out = tmp_path / "cluster"
        r = subprocess.run([sys.executable, "-m", "pinwalk.cli", "sweep", "--plant", "torso",
                            "--stabilizer", "s2", f"--grid={TORSO.grid}", "--steps", "8",
                            "--push-step", "2", "--engine", "dask", "--scheduler", addr,
                            "--batch", "2", "--out", str(out), "--json"],
                           capture_output=True, text=True, timeout=600, env=ENV, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        row = json.loads(r.stdout)["torso/s2"]
        assert row["engine"] == "dask" and row["workers"] == 1
        assert row["cases_per_s"] > 0 and row["overhead_per_case_s"] >= 0
        assert row["run"]["scheduler"] == addr and len(row["map"]["rows"]) == 3
        assert _rows(out / "torso__s2.jsonl") == want[0]
        robot = run_sweep(ROBOT, out, cluster=ClusterSpec(scheduler=addr), progress=False)
        assert robot["workers"] == 1 and _rows(Path(robot["path"])) == want[1]
    finally:
        _stop(procs)


@pytest.mark.slow
def test_kill_9_of_the_client_leaves_no_worker_and_resume_loses_nothing(tmp_path):
    grid = "-30:30:7,0.05:0.3:3"
    cmd = [sys.executable, "-m", "pinwalk.cli", "sweep", "--plant", "torso", "--stabilizer",
           "s2", f"--grid={grid}", "--steps", "6", "--push-step", "2", "--workers", "2",
           "--batch", "1", "--out", str(tmp_path / "run"), "--json"]
    client = _start(cmd, tmp_path)
    store = tmp_path / "run" / "torso__s2.jsonl"
    try:
        deadline = time.monotonic() + 240
        while not store.exists() or len(_rows(store)) < 2:
            assert client.poll() is None, client.stderr.read().decode()
            assert time.monotonic() < deadline, "no two rows within 240 s"
            time.sleep(0.1)
        workers = psutil.Process(client.pid).children(recursive=True)
        assert len(workers) >= 2
        os.kill(client.pid, signal.SIGKILL)
        client.wait(timeout=10)
        t_kill = time.monotonic()
        _, alive = psutil.wait_procs(workers, timeout=10)
        alive = [p for p in alive if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
        assert not alive, f"alive {time.monotonic() - t_kill:.1f} s after kill -9: {alive}"
    finally:
        _stop([client])
    kept = _rows(store)
    assert 2 <= len(kept) < 21
    cfg = SweepConfig(plant="torso", stabilizer="s2", grid=Grid.parse(grid), n_steps=6,
                      push_step=2)
    r = run_sweep(cfg, tmp_path / "run", cluster=ClusterSpec(in_process=True), progress=False)
    assert r["n_stored"] == len(kept) and r["n_computed"] == 21 - len(kept) and r["complete"]
    after = _rows(store)
    assert all(after[i] == line for i, line in kept.items())          # nothing lost or redone
    ref = run_sweep(cfg, tmp_path / "ref", cluster=ClusterSpec(in_process=True), progress=False)
    assert after == _rows(Path(ref["path"]))
