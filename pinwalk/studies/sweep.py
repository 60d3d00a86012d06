"""Push-recovery maps: horizontal impulse × push time within the step → recovered or not.

A *case* is one walk: ``n_steps`` steps from ``init`` with a rectangular horizontal push of
impulse ``J`` [N·s] (signed: > 0 forward) and duration ``duration_s`` starting at local time
``t0`` [s] of step ``push_step`` — the :class:`~pinwalk.params.PushSpec` semantics of
:func:`pinwalk.gait.walk` (force J/d; the pulse acts only inside step ``push_step``, on the
ticks whose mid-point lies in [t0, t0 + d); a pulse starting after that step has ended is never
applied, and is reported with ``applied < 1``). A case is *recovered* exactly when
``walk(...).recovered`` is (no fall; the last step starts with |q_{n,0} − q_c| < tol_cycle_m).

Two engines give the same verdicts:

* ``"vector"`` — the point-mass SWM, all cases at once in numpy. Before the push every case is
  the same walk (computed once). From the push step on, the stepping laws (S2, S3, S4 and the
  baselines) are integrated in closed form per step: the SWM flow is exact,
  ``p(t) = c + (p₀ − c)e^{−ωt}``, ``q(t) = c + (q₀ − c)e^{ωt}`` about the pivot offset c, and the
  push is the constant pivot shift ``c = −F/(Mω²)`` over the ticks it acts on (2-39). S1 moves
  the CoP by a saturated feedback, which has no closed form under saturation: it is stepped on
  the same 1 ms ticks as the plant (zero-order hold of Δz, exact flow per tick), across cases;
  cases whose verdict is settled (the error unsaturated and inside the tolerance — it then
  decays monotonically — or fallen) leave the batch.
* ``"walk"`` — anything else (the torso walker, the optimal controller, continuous replanning,
  later the multibody robot): :func:`pinwalk.gait.walk` per case in a process pool.

Vectorised laws. Every stabilizer of :data:`VECTOR_STABILIZERS` carries a numpy
``decide_batch(p0, q0, L_prev) -> (L, T)`` next to its scalar ``decide`` (S1 also
``step_gain_batch``); this module only calls them (:func:`decide_batch`).
``tests/test_sweep.py`` checks each class's two paths agree to 1e-12 on random and edge states.

Results are resumable: each (plant, stabilizer) writes ``<out>/<plant>__<stabilizer>.jsonl``,
first line a header with every parameter that determines the results, then one line per
finished case. A rerun with the same parameters computes only missing cases; with different
parameters it raises :class:`~pinwalk.errors.ParameterError` and leaves the file untouched
(``force=True`` discards it). Also written: a heat map PNG per (plant, stabilizer) with the
analytic capturability bounds (N = 1, 2, ∞; :mod:`pinwalk.lipm.capturability`) on point-mass maps,
and ``summary.json`` (max tolerated impulse forward/backward, cases per second).
"""

from __future__ import annotations

import json
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from pinwalk.errors import ParameterError, check_choice, check_range
from pinwalk.gait import DIVERGED_DISTANCE_M, DIVERGED_SPEED_MPS, walk
from pinwalk.lipm.capturability import capturable_impulse_range
from pinwalk.output.files import print_json
from pinwalk.params import SIMULATORS, PushSpec
from pinwalk.plants import PLANTS, make_plant
from pinwalk.plants.base import InitialState
from pinwalk.plants.swm import SwmPlant
from pinwalk.progress import Progress
from pinwalk.stabilizers import REPLAN_MODES, STABILIZERS, make_stabilizer
from pinwalk.stabilizers.cop import CopModulation
from pinwalk.studies.scenarios import BENCHMARK_XD0, benchmark_initial_state, cycle_initial_state

__all__ = ["Grid", "SweepConfig", "decide_batch", "simulate_swm_batch", "run_sweep",
           "sweep", "summarize", "VECTOR_STABILIZERS", "FORMAT_VERSION"]

FORMAT_VERSION = 1
#: stabilizers with a vectorised law (the optimal controller is scalar only)
VECTOR_STABILIZERS = ("s1", "s2", "s3", "s4", "capture_point", "dcm_qp")
#: plants the vectorised engine models
VECTOR_PLANTS = ("swm",)
MAX_STEP_S = 5.0          # gait.walk's default stall limit


# -- configuration ------------------------------------------------------------------------
@dataclass(frozen=True)
class Grid:
    """The case grid: ``n_J`` impulses in [J_min, J_max] N·s × ``n_t`` push times in
    [t_min, t_max] s (local time in the push step), both inclusive and evenly spaced."""

    J_min: float = -80.0
    J_max: float = 80.0
    n_J: int = 81
    t_min: float = 0.0
    t_max: float = 0.35
    n_t: int = 36

    def __post_init__(self) -> None:
        for name in ("J_min", "J_max"):
            check_range(name, getattr(self, name), -1e5, 1e5, unit="N s")
        for name in ("t_min", "t_max"):
            check_range(name, getattr(self, name), 0.0, 100.0, unit="s")
        for name in ("n_J", "n_t"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ParameterError(f"grid {name} = {v!r} must be a whole number >= 1")
        for lo, hi, n, what, u in ((self.J_min, self.J_max, self.n_J, "impulse", "N s"),
                                   (self.t_min, self.t_max, self.n_t, "time", "s")):
            if hi < lo or (n > 1 and hi == lo):
                raise ParameterError(f"grid {what} range {lo:g}:{hi:g} {u} is empty or inverted; "
                                     f"allowed: MIN < MAX (or MIN = MAX with 1 point)")
        if self.n_J * self.n_t > 10_000_000:
            raise ParameterError(f"grid has {self.n_J * self.n_t} cases; allowed <= 10^7")

    @classmethod
    def parse(cls, text: str) -> Grid:
        """``"IMPULSE_MIN:IMPULSE_MAX:N,T_MIN:T_MAX:M"`` (N·s, s) → :class:`Grid`."""
        parts = [p.strip() for p in str(text).split(",")]
        if len(parts) != 2 or any(len(p.split(":")) != 3 for p in parts):
            raise ParameterError(f"grid {text!r} is malformed; expected IMPULSE_MIN:IMPULSE_MAX:"
                                 "N,T_MIN:T_MAX:M, e.g. -80:80:81,0:0.35:36")
        try:
            (a, b, n), (c, d, m) = ([float(x) for x in p.split(":")] for p in parts)
        except ValueError:
            raise ParameterError(f"grid {text!r} has a non-numeric field; expected "
                                 "IMPULSE_MIN:IMPULSE_MAX:N,T_MIN:T_MAX:M") from None
        if n != int(n) or m != int(m):
            raise ParameterError(f"grid {text!r}: N and M must be whole numbers")
        return cls(a, b, int(n), c, d, int(m))

    @property
    def impulses(self) -> np.ndarray:
        return np.linspace(self.J_min, self.J_max, self.n_J)

    @property
    def times(self) -> np.ndarray:
        return np.linspace(self.t_min, self.t_max, self.n_t)

    def cases(self) -> tuple[np.ndarray, np.ndarray]:
        """Flat (J, t0) arrays; case index = i_J · n_t + i_t."""
        J, T = np.meshgrid(self.impulses, self.times, indexing="ij")
        return J.ravel(), T.ravel()

    def __str__(self) -> str:
        return f"{self.J_min:g}:{self.J_max:g}:{self.n_J},{self.t_min:g}:{self.t_max:g}:{self.n_t}"


INITS = ("cycle", "benchmark")
ENGINES = ("auto", "vector", "walk")


@dataclass(frozen=True)
class SweepConfig:
    """Everything that determines a sweep's results (stored in each results file's header).

    Attributes:
        plant: plant name (:data:`pinwalk.plants.PLANTS`: swm, cwm, torso; later robot).
        stabilizer: stabilizer name (:data:`pinwalk.stabilizers.STABILIZERS`).
        grid: the case grid. n_steps: steps per walk. push_step: step of the push (< n_steps).
        duration_s: push pulse length [s]. init: "cycle" (start on the desired cycle) or
            "benchmark" (the Table 3-1/3-2 start of the stabilizer; the baselines use S4's).
        replan: "touchdown" or "continuous". dt: plant tick [s].
        tol_m, tol_cycle_m: the convergence tolerances of :func:`pinwalk.gait.walk`.
        engine: "auto" (vector where possible), "vector" or "walk".
        sim: simulator of the robot plant: "project" or "mujoco"
            (:mod:`pinwalk.multibody.mujoco_sim`); MuJoCo results are stored apart
            (:attr:`tag`).
    """

    plant: str = "swm"
    stabilizer: str = "s4"
    grid: Grid = field(default_factory=Grid)
    n_steps: int = 20
    push_step: int = 7
    duration_s: float = 0.05
    init: str = "cycle"
    replan: str = "touchdown"
    dt: float = 1e-3
    tol_m: float = 0.02
    tol_cycle_m: float = 0.05
    engine: str = "auto"
    sim: str = "project"

    def __post_init__(self) -> None:
        check_choice("plant", self.plant, PLANTS)
        check_choice("--sim", self.sim, SIMULATORS)
        if self.sim != "project" and self.plant != "robot":
            raise ParameterError(f"--sim {self.sim} simulates the multibody robot: it needs "
                                 f"--plant robot, got --plant {self.plant}")
        check_choice("stabilizer", self.stabilizer, STABILIZERS)
        for name, lo in (("n_steps", 2), ("push_step", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < lo:
                raise ParameterError(f"{name} = {v!r} must be a whole number >= {lo}")
        if self.push_step >= self.n_steps:
            raise ParameterError(f"push step = {self.push_step} must be < n_steps = "
                                 f"{self.n_steps} (recovery is judged after the push step)")
        check_range("duration_s", self.duration_s, 0.0, 10.0, lo_open=True, unit="s")
        check_range("dt", self.dt, 0.0, 0.1, lo_open=True, unit="s")
        if self.init not in INITS:
            raise ParameterError(f"init = {self.init!r}; allowed: {', '.join(INITS)}")
        if self.replan not in REPLAN_MODES:
            raise ParameterError(f"replan = {self.replan!r}; allowed: {', '.join(REPLAN_MODES)}")
        if self.engine not in ENGINES:
            raise ParameterError(f"engine = {self.engine!r}; allowed: {', '.join(ENGINES)}")
        if self.engine == "vector" and not self.vectorisable:
            raise ParameterError(f"engine 'vector' covers plant {'|'.join(VECTOR_PLANTS)} with "
                                 f"stabilizers {', '.join(VECTOR_STABILIZERS)} in touchdown "
                                 f"replanning; got {self.plant}/{self.stabilizer}/{self.replan}")

    @property
    def vectorisable(self) -> bool:
        return (self.plant in VECTOR_PLANTS and self.stabilizer in VECTOR_STABILIZERS
                and self.replan == "touchdown")

    @property
    def resolved_engine(self) -> str:
        if self.engine == "auto":
            return "vector" if self.vectorisable else "walk"
        return self.engine

    def initial_state(self) -> InitialState:
        if self.init == "benchmark":
            name = self.stabilizer if self.stabilizer in BENCHMARK_XD0 else "s4"
            return benchmark_initial_state(name, physical=self.plant in ("torso", "robot"))
        s = self.make_stabilizer()
        return cycle_initial_state(s.p_c, s.q_c, s.L_c, s.omega)

    def make_stabilizer(self):
        return make_stabilizer(self.stabilizer, replan=self.replan)

    @property
    def tag(self) -> str:
        """The plant's name in file names and the summary (``robot-mujoco`` in MuJoCo)."""
        return self.plant if self.sim == "project" else f"{self.plant}-{self.sim}"

    def make_plant(self):
        if self.sim != "project":
            return make_plant(self.plant, dt=self.dt, sim=self.sim)
        return make_plant(self.plant, dt=self.dt)

    def push(self, J: float, t0: float) -> PushSpec:
        return PushSpec(ratio=1.0, step=self.push_step, t_start_s=float(t0),
                        duration_s=self.duration_s, impulse_x_Ns=float(J), impulse_z_Ns=0.0,
                        impulse_pitch_Nms=0.0)

    def header(self) -> dict:
        """The parameters that determine the results, JSON-ready."""
        d = asdict(self)
        if self.sim == "project":  # (headers written before the option existed stay valid)
            del d["sim"]
        d["grid"] = asdict(self.grid)
        d["engine"] = self.resolved_engine
        d["init_state"] = asdict(self.initial_state())
        d["format"] = FORMAT_VERSION
        return json.loads(json.dumps(d))


# -- vectorised stabilizer laws -------------------------------------------------------------
def decide_batch(stab, p0, q0, L_prev=0.0) -> tuple[np.ndarray, np.ndarray]:
    """(L_i, T_i) arrays of ``stab.decide`` for arrays of step-initial (p_{i,0}, q_{i,0}):
    the stabilizer's own ``decide_batch`` (S1–S4 and the baselines have one)."""
    batch = getattr(stab, "decide_batch", None)
    if batch is None:
        raise ParameterError(f"stabilizer {stab.name!r} has no vectorised law; run it with the "
                             "'walk' engine")
    return batch(p0, q0, L_prev)


# -- vectorised SWM engine --------------------------------------------------------------------
def _tick_grid(T: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Tick starts and lengths of one step of :func:`pinwalk.gait.walk` (same float sums)."""
    starts, hs = [], []
    t = 0.0
    while not t >= T - 1e-12 and t <= MAX_STEP_S:
        h = min(dt, T - t)
        starts.append(t)
        hs.append(h)
        t += h
    return np.asarray(starts), np.asarray(hs)


class _Batch:
    """State of a population of SWM walks: components relative to the stance foot."""

    def __init__(self, p, q, L_prev):
        self.p = np.asarray(p, dtype=float).copy()
        self.q = np.asarray(q, dtype=float).copy()
        self.L_prev = np.broadcast_to(np.asarray(L_prev, dtype=float), self.p.shape).copy()
        self.fell = np.zeros(self.p.shape, bool)

    def take(self, n: int) -> _Batch:
        b = _Batch(np.repeat(self.p, n), np.repeat(self.q, n), np.repeat(self.L_prev, n))
        b.fell = np.repeat(self.fell, n)
        return b


def _check_fall(b: _Batch, w: float, mask=None) -> None:
    s = 0.5 * (b.p + b.q)
    v = 0.5 * w * (b.q - b.p)
    bad = (np.abs(s) > DIVERGED_DISTANCE_M) | (np.abs(v) > DIVERGED_SPEED_MPS) | \
        ~np.isfinite(s)
    b.fell |= bad if mask is None else (bad & mask)


def _flow(b: _Batch, t, c, w: float, live) -> None:
    """Exact SWM flow over ``t`` about pivot offset ``c`` (2-39), only where ``live``."""
    with np.errstate(over="ignore", invalid="ignore"):
        p = c + (b.p - c) * np.exp(-w * t)
        q = c + (b.q - c) * np.exp(w * t)
    b.p = np.where(live, p, b.p)
    b.q = np.where(live, q, b.q)


def _window(T: float, dt: float, t0: np.ndarray, d: float):
    """Push window [a, b) of :meth:`PushSpec.active` on the ticks of a step of length T."""
    starts, hs = _tick_grid(T, dt)
    mids = starts + 0.5 * hs
    ia = np.searchsorted(mids, t0, side="left")
    ib = np.searchsorted(mids, t0 + d, side="left")
    ends = np.append(starts, T)
    return ends[ia], ends[ib], ia, ib, starts, hs


def simulate_swm_batch(cfg: SweepConfig, J, t0) -> dict[str, np.ndarray]:
    """Verdicts of ``walk(SwmPlant, stabilizer, init, n_steps, push(J, t0))`` for arrays of
    impulses ``J`` [N·s] and push times ``t0`` [s], computed together (module docstring).

    Returns a dict of arrays: ``recovered``, ``fell``, ``applied`` (fraction of the pulse
    inside the push step).
    """
    J = np.atleast_1d(np.asarray(J, dtype=float))
    t0 = np.atleast_1d(np.asarray(t0, dtype=float))
    J, t0 = np.broadcast_arrays(J, t0)
    n = J.size
    stab = cfg.make_stabilizer()
    plant = cfg.make_plant()
    w = stab.omega
    M = plant.mass_kg
    init = cfg.initial_state()
    s0 = init.x0 - init.z_stance
    one = _Batch([s0 - init.xd0 / w], [s0 + init.xd0 / w], [init.L_prev])
    is_s1 = isinstance(stab, CopModulation)
    K, N = cfg.push_step, cfg.n_steps
    recovered = np.zeros(n, bool)
    fell = np.zeros(n, bool)
    applied = np.zeros(n)

    def step_closed(b: _Batch, L, T, live, push=None):
        """One step of a stepping law in closed form; push = (a, bb, c) window and offset."""
        T_run = np.minimum(T, MAX_STEP_S)
        if push is None:
            _flow(b, T_run, 0.0, w, live)
        else:
            a, bb, c = push
            a = np.minimum(a, T_run)
            bb = np.minimum(bb, T_run)
            _flow(b, a, 0.0, w, live)
            _flow(b, bb - a, np.where(bb > a, c, 0.0), w, live)
            _check_fall(b, w, live)
            _flow(b, T_run - bb, 0.0, w, live)
        _check_fall(b, w, live)
        b.fell |= live & (T > MAX_STEP_S + cfg.dt)

    def step_s1(b: _Batch, live_idx, T, push=None):
        """One S1 step on the plant's ticks (ZOH CoP) for the cases ``live_idx``."""
        starts, hs = _tick_grid(T, cfg.dt)
        k = stab.step_gain_batch(b.q[live_idx])
        p, q = b.p[live_idx], b.q[live_idx]
        if push is not None:
            ia, ib, shift = (x[live_idx] for x in push)
        qdes = stab.q_c * np.exp(w * starts)
        gp, gm = np.exp(w * hs), np.exp(-w * hs)
        for j in range(starts.size):
            c = np.clip(k * (q - qdes[j]), stab.dz_min, stab.dz_max)
            if push is not None:
                c = c - np.where((ia <= j) & (j < ib), shift, 0.0)
            p = c + (p - c) * gm[j]
            q = c + (q - c) * gp[j]
        b.p[live_idx], b.q[live_idx] = p, q
        _check_fall(b, w)

    # steps 1 … K−1: the same walk for every case
    for _i in range(1, K):
        L, T = decide_batch(stab, one.p, one.q, one.L_prev)
        if is_s1:
            step_s1(one, np.arange(1), float(T[0]))
        else:
            step_closed(one, L, T, np.ones(1, bool))
        if one.fell[0]:
            return {"recovered": recovered, "fell": np.ones(n, bool), "applied": applied}
        one.p, one.q, one.L_prev = one.p - L, one.q - L, L.copy()
    b = one.take(n)
    # the push step: its (L_K, T_K) were decided at touchdown, before the push
    L, T = decide_batch(stab, b.p[:1], b.q[:1], b.L_prev[:1])
    T_K = float(T[0])
    a, bb, ia, ib, _, _ = _window(T_K, cfg.dt, t0, cfg.duration_s)
    applied = (bb - a) / cfg.duration_s
    shift = (J / cfg.duration_s) / (M * w * w)          # pivot shift F/(Mω²) [m]
    L = np.full(n, L[0])
    T = np.full(n, T_K)
    live = np.ones(n, bool)
    if is_s1:
        step_s1(b, np.arange(n), T_K, push=(ia, ib, shift))
    else:
        step_closed(b, L, T, live, push=(a, bb, -shift))
    b.p, b.q, b.L_prev = b.p - L, b.q - L, L
    settled = np.zeros(n, bool)
    for i in range(K + 1, N + 1):
        live = ~b.fell & ~settled
        if i == N:
            recovered = live & (np.abs(b.q - stab.q_c) < cfg.tol_cycle_m)
        if is_s1:
            # unsaturated and inside the tolerance: e then decays monotonically (ZOH ratio
            # e^{ωh}(1 − k) + k ∈ (0, 1) per tick), so the verdict is "recovered"
            e = b.q - stab.q_c
            ke = stab.step_gain_batch(b.q) * e
            done = live & (ke >= stab.dz_min) & (ke <= stab.dz_max) & \
                (np.abs(e) < cfg.tol_cycle_m)
            settled |= done
            live &= ~done
            idx = np.flatnonzero(live)
            if idx.size:
                step_s1(b, idx, stab.T_c)
            L = np.full(n, stab.L_c)
        else:
            L, T = decide_batch(stab, b.p, b.q, b.L_prev)
            step_closed(b, L, T, live)
        if i < N:
            b.p, b.q, b.L_prev = b.p - L, b.q - L, L
    fell = b.fell & ~settled
    recovered = (recovered | settled) & ~fell
    return {"recovered": recovered, "fell": fell, "applied": applied}


# -- generic engine: gait.walk per case in a process pool ---------------------------------
_WORKER_CACHE: dict = {}


def _walk_objects(cfg: SweepConfig):
    key = json.dumps(cfg.header(), sort_keys=True)
    if key not in _WORKER_CACHE:
        _WORKER_CACHE.clear()
        _WORKER_CACHE[key] = (cfg.make_plant(), cfg.make_stabilizer(), cfg.initial_state())
    return _WORKER_CACHE[key]


def walk_cases(cfg: SweepConfig, cases: list[tuple[int, float, float]]) -> list[dict]:
    """Run :func:`pinwalk.gait.walk` for each (index, J, t0); one result row per case."""
    plant, stab, init = _walk_objects(cfg)
    out = []
    for i, J, t0 in cases:
        res = walk(plant, stab, init, cfg.n_steps, cfg.push(J, t0), tol_m=cfg.tol_m,
                   tol_cycle_m=cfg.tol_cycle_m, record_signals=False, max_step_s=MAX_STEP_S)
        T_K = next((s.T for s in res.steps if s.i == cfg.push_step and s.complete), math.nan)
        if math.isfinite(T_K):
            _, _, ia, ib, starts, hs = _window(T_K, cfg.dt, np.array([t0]), cfg.duration_s)
            ends = np.append(starts, T_K)
            applied = float((ends[ib[0]] - ends[ia[0]]) / cfg.duration_s)
        else:
            applied = math.nan
        out.append({"i": int(i), "J": float(J), "t0": float(t0),
                    "recovered": bool(res.recovered), "fell": bool(res.fell),
                    "applied": applied, "fall_reason": res.fall_reason,
                    "steps_to_recover": res.steps_to_recover})
    return out


# -- resumable results files ----------------------------------------------------------------
def results_path(out: Path, cfg: SweepConfig) -> Path:
    return Path(out) / f"{cfg.tag}__{cfg.stabilizer}.jsonl"


def _load(path: Path) -> tuple[dict | None, dict[int, dict]]:
    header, rows = None, {}
    with open(path, encoding="utf-8") as f:
        for n, line in enumerate(f):
            try:
                obj = json.loads(line)
            except json.JSONDecodeError:
                continue                        # a line cut by an interrupted write
            if n == 0:
                header = obj.get("header") if isinstance(obj, dict) else None
            elif isinstance(obj, dict) and "i" in obj:
                rows[int(obj["i"])] = obj
    return header, rows


def _open_results(path: Path, header: dict, force: bool) -> dict[int, dict]:
    """Rows already stored under the same header; a different header refuses (or, with
    ``force``, discards the file)."""
    if path.exists() and path.stat().st_size > 0:
        stored, rows = _load(path)
        if stored == header:
            with open(path, "rb+") as f:        # make sure appends start on a new line
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    f.write(b"\n")
            return rows
        if not force:
            diff = sorted(k for k in set(header) | set(stored or {})
                          if (stored or {}).get(k) != header.get(k))
            raise ParameterError(
                f"{path} holds a sweep with different parameters (differs in: "
                f"{', '.join(diff) or 'header'}); refusing to mix or overwrite it — use another "
                "--out, the same parameters to resume, or --force to discard the stored results")
        path.unlink()
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        f.write(json.dumps({"header": header}) + "\n")
    return {}


def _append(f, rows: list[dict]) -> None:
    f.write("".join(json.dumps(r) + "\n" for r in rows))
    f.flush()


def run_sweep(cfg: SweepConfig, out: str | Path, *, workers: int = 2, force: bool = False,
              limit: int | None = None, progress: bool = True, chunk: int | None = None) -> dict:
    """Run (or resume) one (plant, stabilizer) sweep into ``out``; return its result arrays.

    Args:
        cfg: the sweep. out: output directory (created).
        workers: processes of the "walk" engine (1 = in this process).
        force: discard stored results whose parameters differ (default: refuse).
        limit: compute at most this many new cases, then stop (the rest on a rerun).
        progress: progress bar on stderr. chunk: cases per task of the "walk" engine.

    Returns:
        dict with ``config`` (the header), ``recovered``/``fell``/``applied`` arrays shaped
        (n_J, n_t) (NaN where not yet computed), ``n_computed`` (this call), ``n_stored``
        (reused from the file), ``compute_s``, ``cases_per_s`` and ``path``.
    """
    check_range("workers", workers, 1, 256)
    header = cfg.header()
    path = results_path(Path(out), cfg)
    rows = _open_results(path, header, force)
    n_stored = len(rows)
    J, T = cfg.grid.cases()
    todo = [i for i in range(J.size) if i not in rows]
    if limit is not None:
        todo = todo[: max(0, int(limit))]
    engine = cfg.resolved_engine
    t_start = time.perf_counter()
    with open(path, "a", encoding="utf-8") as f, \
            Progress(len(todo), f"sweep {cfg.plant}/{cfg.stabilizer}",
                     enabled=progress and bool(todo)) as bar:
        if engine == "vector":
            step = 200_000
            for s in range(0, len(todo), step):
                idx = np.asarray(todo[s:s + step], dtype=int)
                r = simulate_swm_batch(cfg, J[idx], T[idx])
                new = [{"i": int(i), "J": float(J[i]), "t0": float(T[i]),
                        "recovered": bool(rc), "fell": bool(fl), "applied": float(ap)}
                       for i, rc, fl, ap in zip(idx, r["recovered"], r["fell"], r["applied"],
                                                strict=True)]
                _append(f, new)
                rows.update({x["i"]: x for x in new})
                bar.update(s + idx.size)
        else:
            cases = [(i, float(J[i]), float(T[i])) for i in todo]
            size = chunk or max(1, min(16, len(cases) // (4 * workers) or 1))
            chunks = [cases[k:k + size] for k in range(0, len(cases), size)]
            done = 0
            if workers == 1:
                for c in chunks:
                    new = walk_cases(cfg, c)
                    _append(f, new)
                    rows.update({x["i"]: x for x in new})
                    done += len(new)
                    bar.update(done)
            elif chunks:
                with ProcessPoolExecutor(max_workers=int(workers)) as pool:
                    futs = [pool.submit(walk_cases, cfg, c) for c in chunks]
                    try:
                        for fut in as_completed(futs):
                            new = fut.result()
                            _append(f, new)
                            rows.update({x["i"]: x for x in new})
                            done += len(new)
                            bar.update(done)
                    except BaseException:
                        for fu in futs:
                            fu.cancel()
                        raise
    compute_s = time.perf_counter() - t_start
    shape = (cfg.grid.n_J, cfg.grid.n_t)
    arrs = {k: np.full(J.size, np.nan) for k in ("recovered", "fell", "applied")}
    for i, r in rows.items():
        if 0 <= i < J.size:
            for k in arrs:
                v = r.get(k)
                arrs[k][i] = np.nan if v is None else float(v)
    return {"config": header, **{k: v.reshape(shape) for k, v in arrs.items()},
            "n_computed": len(todo), "n_stored": n_stored, "complete": len(rows) >= J.size,
            "compute_s": compute_s,
            "cases_per_s": len(todo) / compute_s if todo and compute_s > 0 else None,
            "path": str(path)}


# -- analysis -------------------------------------------------------------------------------
def _contiguous_max(J: np.ndarray, ok: np.ndarray, sign: int) -> float | None:
    """Largest |J| on one side such that every grid impulse between 0 and it was recovered."""
    side = np.flatnonzero(sign * J > 0)
    if side.size == 0:
        return None
    order = side[np.argsort(sign * J[side])]
    best = 0.0
    for i in order:
        if ok[i] != 1.0:
            break
        best = float(abs(J[i]))
    return best


def summarize(run: dict, grid: Grid) -> dict:
    """Max tolerated impulse forward/backward: per push time, the largest grid |J| up to which
    every impulse of that sign was recovered; reported at the worst and best push time."""
    J = grid.impulses
    rec = run["recovered"]
    app = run["applied"]
    fwd, back = [], []
    for j in range(grid.n_t):
        if np.all(app[:, j] < 1.0 - 1e-9):
            fwd.append(None)
            back.append(None)
            continue
        fwd.append(_contiguous_max(J, rec[:, j], +1))
        back.append(_contiguous_max(J, rec[:, j], -1))

    def agg(xs, f):
        v = [x for x in xs if x is not None]
        return f(v) if v else None

    return {"max_forward_Ns": agg(fwd, min), "max_backward_Ns": agg(back, min),
            "max_forward_Ns_best_t": agg(fwd, max), "max_backward_Ns_best_t": agg(back, max),
            "per_t": {"t0_s": grid.times.tolist(), "forward_Ns": fwd, "backward_Ns": back},
            "recovered_fraction": float(np.nanmean(rec)) if np.isfinite(rec).any() else None,
            "cases": int(rec.size), "n_computed": run["n_computed"],
            "n_stored": run["n_stored"], "complete": run["complete"],
            "compute_s": run["compute_s"], "cases_per_s": run["cases_per_s"]}


def prepush_icp(cfg: SweepConfig, t0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ICP offset q = ξ − z_i [m] of the unpushed SWM walk at the effective push start (the
    first tick :meth:`PushSpec.active` covers) in the push step, and that start time [s]."""
    stab = cfg.make_stabilizer()
    res = walk(SwmPlant(dt=cfg.dt), stab, cfg.initial_state(), cfg.push_step, None,
               record_signals=True, max_step_s=MAX_STEP_S)
    rec = next(s for s in res.steps if s.i == cfg.push_step)
    sig = res.signals
    m = sig["step"] == cfg.push_step
    q_ticks = np.concatenate([[rec.q0], sig["q"][m]])       # at tick starts 0, h, 2h, …, T
    a, _, ia, _, starts, _ = _window(rec.T, cfg.dt, np.asarray(t0, float), cfg.duration_s)
    ok = ia < starts.size
    q = np.where(ok, q_ticks[np.minimum(ia, q_ticks.size - 1)], np.nan)
    return q, a


def capture_bounds(cfg: SweepConfig, n_steps=(1, 2, math.inf)) -> dict:
    """Analytic N-step capturable impulse range per push time of the grid (SWM), see
    :mod:`pinwalk.lipm.capturability`; the stabilizer's own CoP reach (0 for stepping laws)."""
    stab = cfg.make_stabilizer()
    plant = cfg.make_plant()
    times = cfg.grid.times
    q, a = prepush_icp(cfg, times)
    lim = stab.limits
    r_f, r_b = (lim.dz_max, -lim.dz_min) if stab.uses_cop else (0.0, 0.0)
    out = {"t0_s": times.tolist(), "t_eff_s": a.tolist(), "q_t0_m": q.tolist()}
    for N in n_steps:
        lo, hi = capturable_impulse_range(q, a, N, stab.omega, plant.mass_kg, cfg.duration_s,
                                          lim.L_max, lim.V_max, lim.T_0, r_f, r_b)
        out[str(N)] = {"backward_Ns": lo.tolist(), "forward_Ns": hi.tolist()}
    return out


def plot_map(run: dict, cfg: SweepConfig, path: Path, bounds: dict | None = None) -> Path:
    """Heat map: x push time in the step [s], y impulse [N·s]; recovered / not recovered /
    fell / push not applied; the capturability bounds as lines when given."""
    # lazy: matplotlib only when a map is drawn
    import matplotlib

    matplotlib.use("Agg")
    # lazy: matplotlib only when a map is drawn
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    g = cfg.grid
    code = np.full(run["recovered"].shape, np.nan)
    code[run["recovered"] == 1] = 0
    code[(run["recovered"] == 0) & (run["fell"] == 0)] = 1
    code[run["fell"] == 1] = 2
    code[run["applied"] < 1.0 - 1e-9] = 3
    cmap = ListedColormap(["#4caf50", "#ff9800", "#d32f2f", "#bdbdbd"])

    def edges(v):
        if v.size == 1:
            return np.array([v[0] - 0.5, v[0] + 0.5])
        d = np.diff(v)
        return np.concatenate([[v[0] - d[0] / 2], v[:-1] + d / 2, [v[-1] + d[-1] / 2]])

    fig, ax = plt.subplots(figsize=(7, 5), dpi=110)
    ax.pcolormesh(edges(g.times), edges(g.impulses), code, cmap=cmap, vmin=-0.5, vmax=3.5,
                  shading="flat")
    if bounds:
        styles = {"1": ":", "2": "--", "inf": "-"}
        for key, ls in styles.items():
            if key in bounds:
                b = bounds[key]
                lab = f"capturable, N = {'∞' if key == 'inf' else key}"
                ax.plot(bounds["t0_s"], b["forward_Ns"], "k" + ls, lw=1.2, label=lab)
                ax.plot(bounds["t0_s"], b["backward_Ns"], "k" + ls, lw=1.2)
        ax.set_ylim(g.J_min - 1e-9, g.J_max + 1e-9)
        ax.legend(loc="lower right", fontsize=7)
    # lazy: matplotlib only when a map is drawn
    from matplotlib.patches import Patch

    handles = [Patch(color=c, label=t) for c, t in zip(cmap.colors, (
        "recovered", "not recovered", "fell", "push not (fully) applied"), strict=True)]
    leg = ax.legend(handles=handles, loc="upper right", fontsize=7)
    if bounds:
        ax.add_artist(leg)
        ax.legend(loc="lower right", fontsize=7)
    ax.set_xlabel(f"push start in step {cfg.push_step} [s]")
    ax.set_ylabel(f"horizontal impulse [N·s] (pulse {cfg.duration_s * 1e3:g} ms)")
    ax.set_title(f"push recovery: {cfg.stabilizer} on {cfg.plant} ({cfg.n_steps} steps)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def sweep(plant: str, stabilizers: list[str], out: str | Path, *, grid: Grid | None = None,
          workers: int = 2, force: bool = False, progress: bool = True, plots: bool = True,
          limit: int | None = None, **cfg_kw) -> dict:
    """Sweep each stabilizer on ``plant``; write JSONL, PNG maps and ``summary.json`` in
    ``out``; return the summary table ``{"plant/stabilizer": {...}}``."""
    out = Path(out)
    cfgs = [SweepConfig(plant=plant, stabilizer=s, grid=grid or Grid(), **cfg_kw)
            for s in stabilizers]                      # validate everything before running
    summary_path = out / "summary.json"
    table: dict = {}
    if summary_path.exists():
        try:
            table = json.loads(summary_path.read_text())
        except (OSError, json.JSONDecodeError):
            table = {}
    new = {}
    for cfg in cfgs:
        run = run_sweep(cfg, out, workers=workers, force=force, limit=limit,
                        progress=progress)
        row = summarize(run, cfg.grid)
        row.update({"plant": cfg.plant, "sim": cfg.sim, "stabilizer": cfg.stabilizer,
                    "engine": cfg.resolved_engine, "results": run["path"]})
        bounds = None
        if cfg.plant in VECTOR_PLANTS:
            bounds = capture_bounds(cfg)
            bounds["inf"] = bounds.pop(str(math.inf))
            row["capturable_Ns"] = {k: {"forward_min_over_t": float(np.nanmin(v["forward_Ns"])),
                                        "backward_min_over_t": float(np.nanmax(
                                            v["backward_Ns"]))}
                                    for k, v in bounds.items() if isinstance(v, dict)}
        if plots and run["complete"]:
            row["map_png"] = str(plot_map(run, cfg, out / f"{cfg.tag}__{cfg.stabilizer}.png",
                                          bounds))
        new[f"{cfg.tag}/{cfg.stabilizer}"] = row
    table.update(new)
    out.mkdir(parents=True, exist_ok=True)
    tmp = summary_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(table, indent=2, allow_nan=False, default=_nan_none))
    os.replace(tmp, summary_path)
    return new


def _nan_none(o):  # pragma: no cover - numpy scalars
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(type(o).__name__)


# -- command line ---------------------------------------------------------------------------
def _parse_stabilizers(text: str) -> list[str]:
    if text.strip() == "all":
        return list(STABILIZERS)
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise ParameterError("--stabilizer is empty; give a comma list or 'all' (available: "
                             f"{', '.join(STABILIZERS)})")
    bad = [s for s in names if s not in STABILIZERS]
    if bad:
        raise ParameterError(f"unknown stabilizer(s) {', '.join(map(repr, bad))}; available: "
                             f"{', '.join(STABILIZERS)} (or 'all')")
    return names


def cmd_sweep(args) -> int:
    """``pinwalk sweep``: returns the exit code; bad input raises ParameterError."""
    names = _parse_stabilizers(args.stabilizer)
    grid = Grid.parse(args.grid)
    table = sweep(args.plant, names, args.out, grid=grid, workers=args.workers,
                  force=args.force, progress=not args.json, n_steps=args.steps,
                  push_step=args.push_step, duration_s=args.duration, init=args.init,
                  replan=args.replan, engine=args.engine, sim=args.sim)
    if args.json:
        print_json(table)
        return 0

    def f(x):
        return "—" if x is None else f"{x:g}"

    print(f"{'stabilizer':<14} {'engine':<7} {'fwd N·s':>8} {'back N·s':>9} "
          f"{'fwd best':>9} {'back best':>9} {'cases/s':>10}")
    for row in table.values():
        cps = row["cases_per_s"]
        print(f"{row['stabilizer']:<14} {row['engine']:<7} {f(row['max_forward_Ns']):>8} "
              f"{f(row['max_backward_Ns']):>9} {f(row['max_forward_Ns_best_t']):>9} "
              f"{f(row['max_backward_Ns_best_t']):>9} "
              f"{f'{cps:.3g}' if cps else 'resumed':>10}")
    print(f"(max tolerated impulse at the worst / best push time; results in {args.out})")
    return 0
