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
import sys
import time
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from pinwalk.errors import ParameterError, check_choice, check_range
from pinwalk.gait import DIVERGED_DISTANCE_M, DIVERGED_SPEED_MPS, walk
from pinwalk.lipm.capturability import capturable_impulse_range
from pinwalk.output.files import print_json
from pinwalk.params import PushSpec
from pinwalk.plants import PLANTS, make_plant
from pinwalk.plants.base import InitialState
from pinwalk.plants.swm import SwmPlant
from pinwalk.progress import Progress
from pinwalk.stabilizers import REPLAN_MODES, STABILIZERS, make_stabilizer
from pinwalk.stabilizers.cop import CopModulation
from pinwalk.studies.cluster import ClusterSpec, Engine, Job, RunStats, worker_cache
from pinwalk.studies.scenarios import BENCHMARK_XD0, benchmark_initial_state, cycle_initial_state

__all__ = ["Grid", "SweepConfig", "decide_batch", "simulate_swm_batch", "run_sweep",
           "run_sweeps", "walk_cases", "fall_kind", "reason_kind", "map_codes", "plot_maps",
           "sweep", "summarize", "NUMERICAL_FAILURE",
           "CLI_ENGINES", "VECTOR_STABILIZERS", "FORMAT_VERSION"]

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

    def __post_init__(self) -> None:
        check_choice("plant", self.plant, PLANTS)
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

    def make_plant(self, **kwargs):
        return make_plant(self.plant, dt=self.dt, **kwargs)

    def push(self, J: float, t0: float) -> PushSpec:
        return PushSpec(ratio=1.0, step=self.push_step, t_start_s=float(t0),
                        duration_s=self.duration_s, impulse_x_Ns=float(J), impulse_z_Ns=0.0,
                        impulse_pitch_Nms=0.0)

    def header(self) -> dict:
        """The parameters that determine the results, JSON-ready."""
        d = asdict(self)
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


# -- generic engine: gait.walk per case, on Dask (pinwalk.studies.cluster) -------------------
def _robot_model():
    """The seven-link robot's Pinocchio model (loaded once per worker, :func:`worker_cache`)."""
    # lazy: Pinocchio only in the processes that walk the robot
    from pinwalk.multibody.model import load_robot

    return load_robot()


#: the fall kind of a walk that ended in a non-finite or blown-up state (not a fall)
NUMERICAL_FAILURE = "numerical_failure"


def reason_kind(reason: str | None) -> str | None:
    """The kind of a fall from its reason string (the simulator's and ``gait.walk``'s
    wording): ``numerical_failure`` (non-finite or blown-up state), ``body_on_ground`` (a
    non-foot body touched the ground), ``pelvis_low``, ``penetration``, ``diverged``,
    ``stalled``, or ``other``; None without a reason."""
    if not reason:
        return None
    if reason.startswith(("non-finite", "blow-up")):
        return NUMERICAL_FAILURE
    if "touched the ground" in reason:
        return "body_on_ground"
    for prefix, kind in (("pelvis height", "pelvis_low"), ("diverged", "diverged"),
                         ("stalled", "stalled")):
        if reason.startswith(prefix):
            return kind
    return "penetration" if "penetrates" in reason else "other"


def fall_kind(res) -> str | None:
    """What ended a walk: None (no fall), ``numerical_failure`` (not a fall, a failure of the
    numerics) or the fall's cause (:func:`reason_kind`). A ``fall_kind`` or
    ``numerical_failure`` the walk result carries itself wins over its reason's wording."""
    given = getattr(res, "fall_kind", None)
    if given:
        return str(given)
    if getattr(res, "numerical_failure", False):
        return NUMERICAL_FAILURE
    return reason_kind(res.fall_reason) if res.fell else None


def walk_cases(cfg: SweepConfig, cases: list[tuple[int, float, float]]) -> list[dict]:
    """Run :func:`pinwalk.gait.walk` for each (index, J, t0); one result row per case.

    Each case walks a plant and a stabilizer of its own (the robot plant built on the model
    this worker loaded once), so a row does not depend on the cases run before it. The row:
    index, impulse [N·s], push time [s], verdict (``recovered``, ``fell``, ``fall_reason``,
    :func:`fall_kind`, ``steps_to_recover``), the fraction of the pulse applied and
    ``q_last_m``, the divergent component q_{n,0} [m] of the last step started (what the
    verdict is judged on; it pins the whole trajectory to the last bit)."""
    init = cfg.initial_state()
    kw = {"robot": worker_cache(("robot", "seven_link"), _robot_model)} \
        if cfg.plant == "robot" else {}
    out = []
    for i, J, t0 in cases:
        res = walk(cfg.make_plant(**kw), cfg.make_stabilizer(), init, cfg.n_steps,
                   cfg.push(J, t0), tol_m=cfg.tol_m, tol_cycle_m=cfg.tol_cycle_m,
                   record_signals=False, max_step_s=MAX_STEP_S)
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
                    "fall_kind": fall_kind(res), "steps_to_recover": res.steps_to_recover,
                    "q_last_m": float(res.steps[-1].q0) if res.steps else math.nan})
    return out


# -- resumable results files ----------------------------------------------------------------
def results_path(out: Path, cfg: SweepConfig) -> Path:
    return Path(out) / f"{cfg.plant}__{cfg.stabilizer}.jsonl"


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


def _open_sweep(cfg: SweepConfig, out: Path, force: bool, limit: int | None) -> dict:
    """The stored rows of one sweep and the cases still to compute (at most ``limit``)."""
    path = results_path(out, cfg)
    rows = _open_results(path, cfg.header(), force)
    J, T = cfg.grid.cases()
    todo = [i for i in range(J.size) if i not in rows]
    if limit is not None:
        todo = todo[: max(0, int(limit))]
    return {"cfg": cfg, "path": path, "rows": rows, "n_stored": len(rows), "todo": todo,
            "J": J, "T": T}


def _run_vector(o: dict, f, bar: Progress, done: int) -> int:
    cfg, J, T, rows = o["cfg"], o["J"], o["T"], o["rows"]
    step = 200_000
    for s in range(0, len(o["todo"]), step):
        idx = np.asarray(o["todo"][s:s + step], dtype=int)
        r = simulate_swm_batch(cfg, J[idx], T[idx])
        new = [{"i": int(i), "J": float(J[i]), "t0": float(T[i]),
                "recovered": bool(rc), "fell": bool(fl), "applied": float(ap)}
               for i, rc, fl, ap in zip(idx, r["recovered"], r["fell"], r["applied"],
                                        strict=True)]
        _append(f, new)
        rows.update({x["i"]: x for x in new})
        done += idx.size
        bar.update(done)
    return done


def run_sweeps(cfgs: list[SweepConfig], out: str | Path, *,
               cluster: ClusterSpec | Engine | None = None, force: bool = False,
               limit: int | None = None, progress: bool = True) -> list[dict]:
    """Run (or resume) several (plant, stabilizer) sweeps into ``out``; their result arrays.

    Every results file is opened (and its header checked) before anything is computed. The
    vectorised sweeps run here; the cases of all the others go to one :class:`Engine` session
    (:mod:`pinwalk.studies.cluster`), their rows appended to their files as each task returns.

    Args:
        cfgs: the sweeps (distinct plant/stabilizer pairs). out: output directory (created).
        cluster: where walk cases run — a :class:`ClusterSpec` (default: a local cluster of
            this machine's cores) or an open :class:`Engine` to reuse.
        force: discard stored results whose parameters differ (default: refuse).
        limit: compute at most this many new cases per sweep, then stop (the rest on a rerun).
        progress: progress bar and the Dask dashboard's address on stderr.

    Returns:
        per sweep a dict with ``config`` (the header), ``recovered``/``fell``/``applied``/
        ``numerical`` (the fall was a numerical failure) arrays shaped (n_J, n_t) (NaN where
        not yet computed), ``n_computed`` (this call),
        ``n_stored`` (reused from the file), ``complete``, ``compute_s``, ``cases_per_s``,
        ``path``, ``engine`` (vector | dask | serial), ``workers``, ``walk_s_per_case``,
        ``overhead_per_case_s`` and ``run`` (the engine's :class:`RunStats`, or None).
    """
    out = Path(out)
    names = [(c.plant, c.stabilizer) for c in cfgs]
    if len(set(names)) != len(names):
        raise ParameterError(f"sweeps {names} repeat a plant/stabilizer pair; give each once")
    opened = [_open_sweep(cfg, out, force, limit) for cfg in cfgs]
    files = {}
    stats = None
    try:
        vec = [o for o in opened if o["cfg"].resolved_engine == "vector" and o["todo"]]
        for o in vec:
            t0 = time.perf_counter()
            with open(o["path"], "a", encoding="utf-8") as f, \
                    Progress(len(o["todo"]), f"sweep {o['cfg'].plant}/{o['cfg'].stabilizer}",
                             enabled=progress) as bar:
                _run_vector(o, f, bar, 0)
            o["compute_s"] = time.perf_counter() - t0
        walks = [o for o in opened if o["cfg"].resolved_engine == "walk" and o["todo"]]
        if walks:
            jobs = []
            for o in walks:
                f = files[o["path"]] = open(o["path"], "a", encoding="utf-8")  # noqa: SIM115
                J, T = o["J"], o["T"]
                jobs.append(Job(walk_cases, o["cfg"],
                                [(i, float(J[i]), float(T[i])) for i in o["todo"]],
                                partial(_store_rows, f, o["rows"]), name=o["cfg"].stabilizer))
            plants = sorted({o["cfg"].plant for o in walks})
            label = f"sweep {'/'.join(plants)} ({', '.join(j.name for j in jobs)})"
            if isinstance(cluster, Engine):
                stats = cluster.run(jobs, label=label, progress=progress)
            else:
                with Engine(cluster or ClusterSpec(), verbose=progress) as eng:
                    stats = eng.run(jobs, label=label, progress=progress)
            for k, o in enumerate(walks):
                o["stats_k"] = k
    finally:
        for f in files.values():
            f.close()
    if isinstance(cluster, Engine):
        walk_engine = cluster.name
    else:
        walk_engine = "serial" if cluster is not None and cluster.in_process else "dask"
    return [_sweep_result(o, stats, walk_engine) for o in opened]


def _store_rows(f, rows: dict, new: list[dict]) -> None:
    """Sink of the engine: append a task's rows to the results file, keep them in memory."""
    _append(f, new)
    rows.update({x["i"]: x for x in new})


def _sweep_result(o: dict, stats: RunStats | None, walk_engine: str) -> dict:
    cfg, rows, J = o["cfg"], o["rows"], o["J"]
    shape = (cfg.grid.n_J, cfg.grid.n_t)
    arrs = {k: np.full(J.size, np.nan) for k in ("recovered", "fell", "applied", "numerical")}
    for i, r in rows.items():
        if 0 <= i < J.size:
            for k in ("recovered", "fell", "applied"):
                v = r.get(k)
                arrs[k][i] = np.nan if v is None else float(v)
            kind = r.get("fall_kind") or (reason_kind(r.get("fall_reason"))
                                          if r.get("fell") else None)
            arrs["numerical"][i] = float(kind == NUMERICAL_FAILURE)
    n = len(o["todo"])
    res = {"config": cfg.header(), **{k: v.reshape(shape) for k, v in arrs.items()},
           "n_computed": n, "n_stored": o["n_stored"], "complete": len(rows) >= J.size,
           "path": str(o["path"]),
           "engine": "vector" if cfg.resolved_engine == "vector" else walk_engine, "workers": 1,
           "compute_s": o.get("compute_s", 0.0), "walk_s_per_case": None,
           "overhead_per_case_s": None, "run": None}
    res["cases_per_s"] = n / res["compute_s"] if n and res["compute_s"] > 0 else None
    if "stats_k" in o:
        k = o["stats_k"]
        job = stats.jobs[k]
        rate = stats.job_rate(k)
        res.update({"engine": stats.engine, "workers": stats.workers, "cases_per_s": rate,
                    "compute_s": n / rate if rate else stats.wall_s,
                    "walk_s_per_case": job["walk_s"] / job["cases"] if job["cases"] else None,
                    "overhead_per_case_s": stats.overhead_per_case_s,
                    "run": stats.as_dict()})
    return res


def run_sweep(cfg: SweepConfig, out: str | Path, **kwargs) -> dict:
    """Run (or resume) one (plant, stabilizer) sweep into ``out`` (:func:`run_sweeps`)."""
    return run_sweeps([cfg], out, **kwargs)[0]


def map_codes(run: dict) -> list[str]:
    """The map as text, one string per impulse (rows: ``grid.impulses``; characters: push
    times): ``R`` recovered, ``N`` not recovered (no fall), ``F`` fell, ``X`` numerical
    failure (a blown-up or non-finite state, :func:`fall_kind`), ``-`` push not (fully)
    applied, ``?`` not computed — the categories of :func:`plot_map`."""
    rec, fell, app = run["recovered"], run["fell"], run["applied"]
    num = run.get("numerical", np.zeros_like(rec))
    code = np.full(rec.shape, "?", dtype="<U1")
    code[rec == 1] = "R"
    code[(rec == 0) & (fell == 0)] = "N"
    code[fell == 1] = "F"
    code[(fell == 1) & (num == 1)] = "X"
    code[app < 1.0 - 1e-9] = "-"
    return ["".join(r) for r in code]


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


#: map categories (:func:`map_codes`), their colours and legend labels
_MAP_CODES = "RNFX-"
_MAP_COLOURS = ("#4caf50", "#ff9800", "#d32f2f", "#7b1fa2", "#bdbdbd")
_TITLES = {"s1": "S1 (CoP)", "s2": "S2 (step length)", "s3": "S3 (step time)",
           "s4": "S4 (length + time)", "optimal": "optimal (Ch. 4)",
           "capture_point": "capture point (Pratt 2006)", "dcm_qp": "DCM QP (Khadiv 2020)"}
_MAP_LABELS = ("recovered", "not recovered", "fell", "numerical failure (blow-up)",
               "push not (fully) applied")


def _draw_map(ax, run: dict, cfg: SweepConfig, bounds: dict | None = None) -> None:
    """One map on ``ax``: the :func:`map_codes` categories over push time × impulse, the
    capturability bounds as lines when given."""
    # lazy: matplotlib only when a map is drawn
    from matplotlib.colors import ListedColormap

    g = cfg.grid
    value = {c: float(k) for k, c in enumerate(_MAP_CODES)} | {"?": np.nan}
    code = np.array([[value[c] for c in row] for row in map_codes(run)])

    def edges(v):
        if v.size == 1:
            return np.array([v[0] - 0.5, v[0] + 0.5])
        d = np.diff(v)
        return np.concatenate([[v[0] - d[0] / 2], v[:-1] + d / 2, [v[-1] + d[-1] / 2]])

    ax.pcolormesh(edges(g.times), edges(g.impulses), code, cmap=ListedColormap(_MAP_COLOURS),
                  vmin=-0.5, vmax=len(_MAP_CODES) - 0.5, shading="flat")
    if bounds:
        styles = {"1": ":", "2": "--", "inf": "-"}
        for key, ls in styles.items():
            if key in bounds:
                b = bounds[key]
                lab = f"capturable, N = {'∞' if key == 'inf' else key}"
                ax.plot(bounds["t0_s"], b["forward_Ns"], "k" + ls, lw=1.2, label=lab)
                ax.plot(bounds["t0_s"], b["backward_Ns"], "k" + ls, lw=1.2)
        ax.set_ylim(g.J_min - 1e-9, g.J_max + 1e-9)


def _category_handles():
    # lazy: matplotlib only when a map is drawn
    from matplotlib.patches import Patch

    return [Patch(color=c, label=t) for c, t in zip(_MAP_COLOURS, _MAP_LABELS, strict=True)]


def _pyplot():
    # lazy: matplotlib only when a map is drawn
    import matplotlib

    matplotlib.use("Agg")
    # lazy: matplotlib only when a map is drawn
    import matplotlib.pyplot as plt

    return plt


def plot_map(run: dict, cfg: SweepConfig, path: Path, bounds: dict | None = None) -> Path:
    """Heat map: x push time in the step [s], y impulse [N·s]; the :func:`map_codes`
    categories; the capturability bounds as lines when given."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 5), dpi=110)
    _draw_map(ax, run, cfg, bounds)
    leg = ax.legend(handles=_category_handles(), loc="upper right", fontsize=7)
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


def plot_maps(runs: list[dict], cfgs: list[SweepConfig], path: Path,
              title: str | None = None) -> Path:
    """The maps of several sweeps of one grid side by side (shared axes, one legend)."""
    plt = _pyplot()
    n = len(runs)
    ncols = min(n, 4)
    nrows = math.ceil(n / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.0 * ncols + 0.4, 2.7 * nrows + 0.9),
                             dpi=110, sharex=True, sharey=True, squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.set_axis_off()
            continue
        _draw_map(ax, runs[k], cfgs[k])
        ax.set_title(_TITLES.get(cfgs[k].stabilizer, cfgs[k].stabilizer), fontsize=9)
        if k % ncols == 0:
            ax.set_ylabel("impulse [N·s]")
        if k // ncols == nrows - 1 or k + ncols >= n:
            ax.set_xlabel(f"push start in step {cfgs[k].push_step} [s]")
            ax.xaxis.set_tick_params(labelbottom=True)
    c = cfgs[0]
    fig.legend(handles=_category_handles(), loc="lower right", fontsize=8,
               bbox_to_anchor=(0.98, 0.04) if n % ncols else (0.98, 0.0),
               ncol=1 if n % ncols else 4)
    fig.suptitle(title or f"push recovery on {c.plant}: {c.n_steps} steps, "
                 f"{c.duration_s * 1e3:g} ms pulse in step {c.push_step}", fontsize=10)
    fig.tight_layout(rect=(0, 0.04 if not n % ncols else 0, 1, 1))
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def sweep(plant: str, stabilizers: list[str], out: str | Path, *, grid: Grid | None = None,
          cluster: ClusterSpec | Engine | None = None, force: bool = False,
          progress: bool = True, plots: bool = True, limit: int | None = None,
          **cfg_kw) -> dict:
    """Sweep each stabilizer on ``plant``; write JSONL, PNG maps (one per stabilizer and, for
    several, ``<plant>__maps.png`` with all of them) and ``summary.json`` in ``out``; return
    the summary table ``{"plant/stabilizer": {...}}`` (with the map as :func:`map_codes`).
    Walk cases run on ``cluster`` (:func:`run_sweeps`)."""
    out = Path(out)
    stabilizers = list(dict.fromkeys(stabilizers))
    cfgs = [SweepConfig(plant=plant, stabilizer=s, grid=grid or Grid(), **cfg_kw)
            for s in stabilizers]                      # validate everything before running
    summary_path = out / "summary.json"
    table: dict = {}
    if summary_path.exists():
        try:
            table = json.loads(summary_path.read_text())
        except (OSError, json.JSONDecodeError):
            table = {}
    runs = run_sweeps(cfgs, out, cluster=cluster, force=force, limit=limit, progress=progress)
    new = {}
    for cfg, run in zip(cfgs, runs, strict=True):
        row = summarize(run, cfg.grid)
        row.update({"plant": cfg.plant, "stabilizer": cfg.stabilizer, "engine": run["engine"],
                    "workers": run["workers"], "walk_s_per_case": run["walk_s_per_case"],
                    "overhead_per_case_s": run["overhead_per_case_s"], "run": run["run"],
                    "results": run["path"], "grid": str(cfg.grid),
                    "map": {"impulses_Ns": cfg.grid.impulses.tolist(),
                            "t0_s": cfg.grid.times.tolist(), "rows": map_codes(run),
                            "legend": dict(zip(_MAP_CODES + "?",
                                               (*_MAP_LABELS, "not computed"), strict=True))}})
        bounds = None
        if cfg.plant in VECTOR_PLANTS:
            bounds = capture_bounds(cfg)
            bounds["inf"] = bounds.pop(str(math.inf))
            row["capturable_Ns"] = {k: {"forward_min_over_t": float(np.nanmin(v["forward_Ns"])),
                                        "backward_min_over_t": float(np.nanmax(
                                            v["backward_Ns"]))}
                                    for k, v in bounds.items() if isinstance(v, dict)}
        if plots and run["complete"]:
            row["map_png"] = str(plot_map(run, cfg, out / f"{cfg.plant}__{cfg.stabilizer}.png",
                                          bounds))
        new[f"{cfg.plant}/{cfg.stabilizer}"] = row
    if plots and len(cfgs) > 1 and all(r["complete"] for r in runs):
        both = str(plot_maps(runs, cfgs, out / f"{plant}__maps.png"))
        for row in new.values():
            row["maps_png"] = both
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


#: ``pinwalk sweep --engine``: auto (vectorised where possible, else Dask), vector, dask, or
#: serial (every walk in this process, no Dask: the reference and a debugging aid)
CLI_ENGINES = ("auto", "vector", "dask", "serial")


def cmd_sweep(args) -> int:
    """``pinwalk sweep``: returns the exit code; bad input raises ParameterError."""
    names = _parse_stabilizers(args.stabilizer)
    grid = Grid.parse(args.grid)
    engine = check_choice("--engine", args.engine, CLI_ENGINES)
    cluster = ClusterSpec(workers=args.workers, scheduler=args.scheduler, batch=args.batch,
                          in_process=engine == "serial")
    table = sweep(args.plant, names, args.out, grid=grid, cluster=cluster, force=args.force,
                  progress=not args.json or sys.stderr.isatty(), n_steps=args.steps,
                  push_step=args.push_step, duration_s=args.duration, init=args.init,
                  replan=args.replan,
                  engine={"dask": "walk", "serial": "walk"}.get(engine, engine))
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
    run = next((r["run"] for r in table.values() if r.get("run")), None)
    if run and run["cases"]:
        print(f"{run['engine']}: {run['workers']} worker{'s' if run['workers'] > 1 else ''}, "
              f"{run['cases']} walks in "
              f"{run['wall_s']:.1f} s ({run['cases_per_s']:.3g} cases/s, start-up "
              f"{run['startup_s']:.1f} s); overhead {1e3 * run['overhead_per_case_s']:.1f} "
              f"ms per case ({100 * run['overhead_fraction']:.1f} % of a walk); the walks got "
              f"{100 * run['cpu_share']:.0f} % of their workers' time on a CPU")
    print(f"(max tolerated impulse at the worst / best push time; results in {args.out})")
    return 0
