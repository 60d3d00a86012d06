"""The one engine of the studies that walk case after case: Dask distributed.

A *job* is a function ``fn(spec, cases) -> rows`` (importable by name on every worker), a
picklable ``spec`` and a list of ``cases``; its rows come back to a ``sink`` in this process as
each task finishes (the sweep and the campaign append them to their resumable JSONL store).
:class:`Engine` runs jobs

* on a **local cluster** (:class:`distributed.LocalCluster`: one worker *process* per core, one
  thread each, on 127.0.0.1; the default),
* on an **existing cluster** (``ClusterSpec(scheduler="tcp://HOST:8786")``, or the environment
  variable ``DASK_SCHEDULER_ADDRESS``): every worker needs the same pinwalk installed — each
  task returns its worker's :func:`code_fingerprint` and a mismatch stops the run, since a
  different tree (or a missing C extension) would give different numbers;
* or **in this process** (``ClusterSpec(in_process=True)``, no Dask): the reference the
  distributed runs are compared with, and a debugging aid.

Batching: a task carries several cases so that scheduling is amortised. Measured on this
2-core machine (docs/distributed.md) a Dask task costs ~4.5 ms of scheduler and client time
(~220 no-op tasks/s, the scheduler sharing the 2 cores with the workers) and a round trip
~27 ms, against ~0.8 s for one 20-step robot or torso walk and ~40 ms for a point-mass walk. So
the batch is chosen adaptively: the first task of a job holds one case; from then on a batch
holds ``target_task_s`` (default 1 s) worth of cases at the measured time per case, but never
more than a share ``remaining / (2 · slots)`` of what is left, so the last tasks stay short and
no worker idles long at the end (:func:`choose_batch`). About ``2 · slots`` tasks are kept in
flight: every worker has one running and one queued, and results stream back as they finish.

Workers load heavy objects (the robot's Pinocchio model) once per worker thread through
:func:`worker_cache`, never per case; a case builds its own plant and stabilizer from them
(~1 ms), so its result does not depend on which cases ran before it on the same worker (a
reused robot plant carries the QP's warm start from the previous walk: a different history
changed torques by up to 89 N·m on a QP-switch tick and the CoM by 1e-8 m). Results are thus
bit-identical whatever the batching, the number of workers or the cluster.

A killed client (``kill -9``) leaves none of its local cluster's workers behind: each worker
process of :class:`distributed.LocalCluster` is a child of the client holding a pipe to it and
exits as soon as that pipe closes (``distributed.process.AsyncProcess``: measured, all gone
within 1 s; ``tests/test_cluster.py`` checks 10 s). Nothing that was written is lost: rows are
appended and flushed as each task returns.

Accounting (:class:`RunStats`): ``walk_s`` is the time spent inside ``fn`` on the workers but
outside :func:`worker_cache` misses, ``setup_s`` the time of those misses (model loads), and
the overhead per case is ``(slot-seconds of the run − walk_s − setup_s) / cases``: scheduling,
transfer, imports on a fresh worker, the client's writing and the idle time at the end —
everything that is neither walking nor loading a model. Cluster start-up is reported apart
(``startup_s``). ``cpu_share`` is the CPU time the tasks got over the slot-seconds: 1 on idle
cores; on a machine shared with other work it is what bounds the speed-up.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import logging
import math
import os
import re
import socket
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from pinwalk.errors import CliError, ParameterError, check_range
from pinwalk.progress import Progress

__all__ = ["ClusterSpec", "Engine", "Job", "RunStats", "choose_batch", "code_fingerprint",
           "local_cores", "worker_cache"]

#: address schemes Dask's comms accept for a scheduler
SCHEMES = ("tcp", "tls", "ws", "wss")
_ADDRESS = re.compile(r"^(?P<scheme>[a-z]+)://(?P<host>\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+)"
                      r":(?P<port>[0-9]{1,5})$")


def local_cores() -> int:
    """Cores this process may run on (the local cluster's default size)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class ClusterSpec:
    """Where the cases run.

    Attributes:
        workers: worker processes of the local cluster, 1…1024 (default: this machine's cores).
            Ignored on an existing cluster.
        scheduler: ``SCHEME://HOST:PORT`` of an existing Dask scheduler (SCHEME one of
            :data:`SCHEMES`); ``"local"`` forces a local cluster; default: the environment
            variable ``DASK_SCHEDULER_ADDRESS`` if set, else a local cluster.
        in_process: run every case in this process, one after the other (no Dask).
        batch: cases per task, 1…10^6 (default: adaptive, :func:`choose_batch`).
        target_task_s: wall time of one task the adaptive batching aims at [s], (0, 3600].
        dashboard: serve the Dask dashboard of a local cluster (on 127.0.0.1, a free port).
        connect_timeout_s: wait this long for an existing scheduler to answer [s], (0, 600].
        worker_wait_s: then this long for its first worker [s], (0, 3600].
    """

    workers: int | None = None
    scheduler: str | None = None
    in_process: bool = False
    batch: int | None = None
    target_task_s: float = 1.0
    dashboard: bool = True
    connect_timeout_s: float = 10.0
    worker_wait_s: float = 60.0

    def __post_init__(self) -> None:
        for name, hi in (("workers", 1024), ("batch", 1e6)):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or int(v) != v or not 1 <= v <= hi):
                raise ParameterError(f"{name} = {v!r} must be a whole number in [1, {hi:g}]")
        check_range("target_task_s", self.target_task_s, 0.0, 3600.0, lo_open=True, unit="s")
        check_range("connect_timeout_s", self.connect_timeout_s, 0.0, 600.0, lo_open=True,
                    unit="s")
        check_range("worker_wait_s", self.worker_wait_s, 0.0, 3600.0, lo_open=True, unit="s")
        if self.scheduler is not None and self.scheduler != "local":
            _check_address(self.scheduler, "scheduler")
        self.address  # noqa: B018 - checks DASK_SCHEDULER_ADDRESS before anything runs

    @property
    def address(self) -> str | None:
        """The existing scheduler to use, or None for a local cluster."""
        if self.in_process or self.scheduler == "local":
            return None
        if self.scheduler is not None:
            return self.scheduler
        env = os.environ.get("DASK_SCHEDULER_ADDRESS", "").strip()
        return _check_address(env, "DASK_SCHEDULER_ADDRESS") if env else None

    @property
    def local_workers(self) -> int:
        return int(self.workers) if self.workers is not None else local_cores()


def _check_address(text: str, name: str) -> str:
    m = _ADDRESS.match(str(text))
    if not m or m["scheme"] not in SCHEMES or not 1 <= int(m["port"]) <= 65535:
        raise ParameterError(f"{name} = {text!r} is not a scheduler address; expected "
                             f"SCHEME://HOST:PORT with SCHEME one of {', '.join(SCHEMES)} and "
                             "PORT in [1, 65535], e.g. tcp://10.0.0.5:8786 (or 'local')")
    return str(text)


def choose_batch(case_s: float | None, remaining: int, slots: int, target_task_s: float = 1.0,
                 fixed: int | None = None) -> int:
    """Cases in the next task of a job: ``fixed`` if given; one while the time per case is
    unknown; else ``target_task_s / case_s`` cases, at most ``remaining / (2 · slots)``
    (rounded up) so the end of the run stays balanced; always 1…``remaining``."""
    if remaining <= 0:
        return 0
    if fixed is not None:
        return max(1, min(int(fixed), remaining))
    if case_s is None or not math.isfinite(case_s):
        return 1
    b = int(target_task_s / max(case_s, 1e-9))
    b = min(b, math.ceil(remaining / (2 * max(1, slots))))
    return max(1, min(b, remaining))


# -- the worker side ----------------------------------------------------------------------------
_LOCAL = threading.local()


def worker_cache(key, factory: Callable[[], object]):
    """``factory()`` once per worker thread and ``key`` (the robot model, ...): a model shared
    by the cases a thread runs; never shared between threads (a Pinocchio ``Data`` is not
    thread-safe). Time spent in ``factory`` counts as setup (:class:`RunStats`)."""
    cache = getattr(_LOCAL, "cache", None)
    if cache is None:
        cache = _LOCAL.cache = {}
        _LOCAL.setup_s = 0.0
    if key not in cache:
        t0 = time.perf_counter()
        cache[key] = factory()
        _LOCAL.setup_s += time.perf_counter() - t0
    return cache[key]


def _setup_s() -> float:
    return getattr(_LOCAL, "setup_s", 0.0)


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """A hash of what determines the numbers: pinwalk's Python sources, the robot files next to
    the package, which C extensions are built, and the versions of the numerical packages."""
    pkg = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    files = sorted(pkg.rglob("*.py")) + sorted((pkg.parent / "robots").glob("*.urdf"))
    for p in files:
        h.update(str(p.relative_to(pkg.parent)).encode() + b"\0" + p.read_bytes() + b"\0")
    for mod in ("pinwalk.multibody._wbc_kernel", "pinwalk.multibody._sim_kernel"):
        h.update(f"{mod}={importlib.util.find_spec(mod) is not None}\0".encode())
    for dist in ("numpy", "scipy", "pin", "proxsuite", "example-robot-data", "mujoco"):
        try:
            h.update(f"{dist}={importlib.metadata.version(dist)}\0".encode())
        except importlib.metadata.PackageNotFoundError:
            h.update(f"{dist}=none\0".encode())
    return h.hexdigest()[:16]


def run_batch(fn: Callable, spec, cases: list) -> dict:
    """One task: ``fn(spec, cases)`` timed (walking apart from :func:`worker_cache` misses),
    with the worker's identity and fingerprint."""
    s0 = _setup_s()
    t0, c0 = time.perf_counter(), time.process_time()
    rows = fn(spec, cases)
    setup = _setup_s() - s0
    return {"rows": rows, "walk_s": time.perf_counter() - t0 - setup, "setup_s": setup,
            "cpu_s": time.process_time() - c0,
            "fingerprint": code_fingerprint(), "pid": os.getpid(), "host": socket.gethostname()}


# -- the client side ----------------------------------------------------------------------------
@dataclass
class Job:
    """Cases of one kind: ``fn(spec, cases[k:k+b])`` returns their rows, handed to ``sink``."""

    fn: Callable
    spec: object
    cases: Sequence
    sink: Callable[[list[dict]], None]
    name: str = "cases"
    done: int = 0
    walk_s: float = 0.0
    setup_s: float = 0.0


@dataclass
class RunStats:
    """What a run of jobs cost (see the module docstring for the accounting)."""

    engine: str
    workers: int
    cases: int = 0
    tasks: int = 0
    startup_s: float = 0.0
    wall_s: float = 0.0
    slot_s: float = 0.0
    walk_s: float = 0.0
    setup_s: float = 0.0
    cpu_s: float = 0.0
    dashboard: str | None = None
    scheduler: str | None = None
    jobs: list[dict] = field(default_factory=list)

    @property
    def cases_per_s(self) -> float | None:
        return self.cases / self.wall_s if self.cases and self.wall_s > 0 else None

    @property
    def overhead_per_case_s(self) -> float | None:
        if not self.cases:
            return None
        return max(0.0, self.slot_s - self.walk_s - self.setup_s) / self.cases

    @property
    def walk_s_per_case(self) -> float | None:
        return self.walk_s / self.cases if self.cases else None

    def as_dict(self) -> dict:
        return {"engine": self.engine, "workers": self.workers, "cases": self.cases,
                "tasks": self.tasks, "startup_s": self.startup_s, "wall_s": self.wall_s,
                "cases_per_s": self.cases_per_s, "walk_s_per_case": self.walk_s_per_case,
                "overhead_per_case_s": self.overhead_per_case_s,
                "overhead_fraction": (self.overhead_per_case_s / self.walk_s_per_case
                                      if self.cases and self.walk_s > 0 else None),
                "setup_s": self.setup_s,
                "cpu_s_per_case": self.cpu_s / self.cases if self.cases else None,
                "cpu_share": self.cpu_s / self.slot_s if self.slot_s > 0 else None,
                "dashboard": self.dashboard,
                "scheduler": self.scheduler}

    def job_rate(self, k: int) -> float | None:
        """Cases per second of job ``k``: its cases over its share of the wall time (the share
        of the run's walk time that was its own)."""
        j = self.jobs[k]
        if not j["cases"] or self.walk_s <= 0 or self.wall_s <= 0:
            return None
        return j["cases"] / (self.wall_s * j["walk_s"] / self.walk_s)


class Engine:
    """``with Engine(ClusterSpec()) as eng: stats = eng.run(jobs)`` (module docstring).

    Opening starts the local cluster or connects to the scheduler (a one-line
    :class:`~pinwalk.errors.CliError` if it cannot be reached or no worker joins) and prints
    its dashboard address on ``stream`` (stderr) when ``verbose``.
    """

    def __init__(self, spec: ClusterSpec | None = None, *, verbose: bool = True,
                 stream=None) -> None:
        self.spec = spec or ClusterSpec()
        self.verbose = verbose
        self.stream = stream or sys.stderr
        self.client = None
        self._cluster = None
        self.startup_s = 0.0
        self.dashboard: str | None = None

    @property
    def name(self) -> str:
        return "serial" if self.spec.in_process else "dask"

    def __repr__(self) -> str:
        return f"Engine({self.spec}, open={self.client is not None})"

    def __enter__(self) -> Engine:
        if self.spec.in_process:
            return self
        t0 = time.perf_counter()
        # lazy: Dask distributed only when cases run on it (keeps `pinwalk --help` light)
        from distributed import Client, LocalCluster

        addr = self.spec.address
        try:
            if addr is None:
                self._cluster = LocalCluster(
                    n_workers=self.spec.local_workers, threads_per_worker=1, processes=True,
                    host="127.0.0.1", scheduler_port=0,
                    dashboard_address="127.0.0.1:0" if self.spec.dashboard else None,
                    silence_logs=logging.ERROR)
                self.client = Client(self._cluster, set_as_default=False)
            else:
                sp = self.spec
                try:
                    self.client = Client(addr, timeout=f"{sp.connect_timeout_s:g}s",
                                         set_as_default=False)
                except (OSError, TimeoutError) as e:
                    raise CliError(f"cannot reach the Dask scheduler at {addr} within "
                                   f"{sp.connect_timeout_s:g} s ({type(e).__name__}); start "
                                   "it with `dask scheduler` or check --scheduler / "
                                   "DASK_SCHEDULER_ADDRESS") from None
                try:
                    self.client.wait_for_workers(1, timeout=sp.worker_wait_s)
                except TimeoutError:
                    raise CliError(f"no worker joined the Dask scheduler at {addr} within "
                                   f"{sp.worker_wait_s:g} s; start workers with `dask worker "
                                   f"{addr} --nthreads 1`") from None
        except BaseException:
            self.__exit__(None, None, None)
            raise
        self.startup_s = time.perf_counter() - t0
        self.dashboard = self.client.dashboard_link if (addr or self.spec.dashboard) else None
        if self.verbose:
            where = (f"local cluster of {self.slots()} worker processes on 127.0.0.1"
                     if addr is None else f"scheduler {addr}, {self.slots()} worker threads")
            dash = (f"; dashboard {self.dashboard} (its graphs need bokeh >= 3.1, the "
                    "/info/main/workers.html page does not)") if self.dashboard else ""
            print(f"dask: {where}{dash}", file=self.stream, flush=True)
        return self

    def __exit__(self, *exc) -> None:
        for obj in (self.client, self._cluster):
            if obj is not None:
                try:
                    obj.close()
                except Exception:  # noqa: BLE001 - closing must not mask the run's own error
                    pass
        self.client = self._cluster = None

    def slots(self) -> int:
        """Tasks that can run at once: the worker threads (1 when in this process)."""
        if self.client is None:
            return 1
        return max(1, sum(self.client.nthreads().values()))

    # -------------------------------------------------------------------------------- run
    def run(self, jobs: Sequence[Job], *, label: str = "cases",
            progress: bool = True) -> RunStats:
        """Run every job's cases; rows reach each job's ``sink`` as their task finishes.

        Args:
            jobs: the jobs, started in order (the next one's tasks fill the workers while the
                last tasks of the previous one finish).
            label: progress-bar label. progress: progress bar on stderr.
        """
        total = sum(len(j.cases) for j in jobs)
        st = RunStats(engine=self.name, workers=self.slots(), startup_s=self.startup_s,
                      dashboard=self.dashboard, scheduler=self.spec.address)
        with Progress(total, label, enabled=progress and total > 0) as bar:
            if total:
                if self.client is None:
                    self._run_here(jobs, st, bar)
                else:
                    self._run_dask(jobs, st, bar)
        st.jobs = [{"name": j.name, "cases": j.done, "walk_s": j.walk_s, "setup_s": j.setup_s}
                   for j in jobs]
        return st

    def _take(self, st: RunStats, job: Job, res: dict) -> None:
        job.sink(res["rows"])
        n = len(res["rows"])
        job.done += n
        job.walk_s += res["walk_s"]
        job.setup_s += res["setup_s"]
        st.cases += n
        st.tasks += 1
        st.walk_s += res["walk_s"]
        st.setup_s += res["setup_s"]
        st.cpu_s += res["cpu_s"]

    def _run_here(self, jobs: Sequence[Job], st: RunStats, bar: Progress) -> None:
        t0 = time.perf_counter()
        for job in jobs:
            for k in range(len(job.cases)):
                self._take(st, job, run_batch(job.fn, job.spec, list(job.cases[k:k + 1])))
                bar.update(st.cases)
        st.wall_s = st.slot_s = time.perf_counter() - t0

    def _run_dask(self, jobs: Sequence[Job], st: RunStats, bar: Progress) -> None:
        # lazy: Dask distributed only when cases run on it
        from distributed import as_completed

        client = self.client
        mine = code_fingerprint()
        slots = self.slots()
        cursor = [0] * len(jobs)
        inflight: dict = {}
        ac = as_completed(loop=client.loop)
        t0 = t_slots = time.perf_counter()

        def submit() -> bool:
            for k, job in enumerate(jobs):
                left = len(job.cases) - cursor[k]
                if left <= 0:
                    continue
                est = job.walk_s / job.done if job.done else None
                b = choose_batch(est, left, slots, self.spec.target_task_s, self.spec.batch)
                cases = list(job.cases[cursor[k]:cursor[k] + b])
                cursor[k] += b
                fut = client.submit(run_batch, job.fn, job.spec, cases, pure=False)
                inflight[fut] = k
                ac.add(fut)
                return True
            return False

        def fill() -> None:
            while len(inflight) < 2 * slots and submit():
                pass

        try:
            fill()
            for fut in ac:
                k = inflight.pop(fut)
                res = fut.result()
                if res["fingerprint"] != mine:
                    raise CliError(
                        f"a Dask worker (pid {res['pid']} on {res['host']}) runs different "
                        f"pinwalk code (fingerprint {res['fingerprint']}, this client {mine}); "
                        "install the same pinwalk tree, C extensions and numerical packages on "
                        "every worker")
                self._take(st, jobs[k], res)
                bar.update(st.cases)
                now = time.perf_counter()
                if now - t_slots > 5.0 and self.spec.address is not None:
                    st.slot_s += slots * (now - t_slots)     # workers may join or leave
                    t_slots, slots = now, self.slots()
                fill()
        except BaseException:
            for f in list(inflight):
                f.cancel()
            raise
        end = time.perf_counter()
        st.wall_s = end - t0
        st.slot_s += slots * (end - t_slots)
