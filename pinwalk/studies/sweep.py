"""Push-recovery maps: horizontal impulse × push time within the step → recovered or not.

A *case* is one walk: ``n_steps`` steps from ``init`` with a rectangular horizontal push of
impulse ``J`` [N·s] (signed: > 0 forward) and duration ``duration_s`` starting ``t0`` [s] after
step ``push_step`` started — the :class:`~pinwalk.params.PushSpec` semantics of
:func:`pinwalk.gait.walk` (force J/d, a pulse in time: it continues across a touchdown if the
step ends first, so the whole impulse is delivered — ``applied`` = 1 — unless the walk falls
before it is over). A case is *recovered* exactly when ``walk(...).recovered`` is (no fall;
the last ``settle_steps`` = 5 step starts within ``tol_cycle_m`` of q_c — and within ``tol_m``
of the last one if that is set — and without a hard-limit violation).

Two engines give the same verdicts:

* ``"vector"`` — the point-mass SWM, all cases at once in numpy. Before the push every case is
  the same walk (computed once). From the push step on, the stepping laws (S2, S3, S4 and the
  baselines) are integrated in closed form per step: the SWM flow is exact,
  ``p(t) = c + (p₀ − c)e^{−ωt}``, ``q(t) = c + (q₀ − c)e^{ωt}`` about the pivot offset c, and the
  push is the constant pivot shift ``c = −F/(Mω²)`` over the ticks it acts on (2-39) — times
  the overlap fraction on the first and last tick, as the walking loop applies it. S1 moves
  the CoP by a saturated feedback, which has no closed form under saturation: it is stepped on
  the same 1 ms ticks as the plant (zero-order hold of Δz, exact flow per tick), across cases;
  fallen cases leave the batch.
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

import hashlib
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from pinwalk.errors import ParameterError, check_choice, check_finite, check_int, check_range
from pinwalk.gait import (
    DIVERGED_DISTANCE_M,
    DIVERGED_SPEED_MPS,
    NUMERICAL_FAILURE_PREFIXES,
    SETTLE_STEPS,
    walk,
)
from pinwalk.lipm.capturability import capturable_impulse_range
from pinwalk.output.files import ensure_out_dir, print_json
from pinwalk.params import PUSH_SNAP_S, SIMULATORS, PushSpec, check_robot_options
from pinwalk.plants import PLANTS, make_plant
from pinwalk.plants.base import InitialState
from pinwalk.plants.swm import SwmPlant
from pinwalk.progress import Progress
from pinwalk.stabilizers import REPLAN_MODES, STABILIZERS, make_stabilizer
from pinwalk.stabilizers.cop import CopModulation
from pinwalk.studies.cluster import ClusterSpec, Engine, Job, RunStats, worker_cache
from pinwalk.studies.scenarios import BENCHMARK_XD0, benchmark_initial_state, cycle_initial_state
from pinwalk.studies.store import append_rows as _append
from pinwalk.studies.store import open_results as _open_results

__all__ = ["Grid", "SweepConfig", "decide_batch", "simulate_swm_batch", "run_sweep",
           "run_sweeps", "walk_cases", "fall_kind", "reason_kind", "map_codes", "plot_maps",
           "sweep", "summarize", "NUMERICAL_FAILURE",
           "CLI_ENGINES", "VECTOR_STABILIZERS", "FORMAT_VERSION"]

FORMAT_VERSION = 2   # 2: the push is a pulse in time; "recovered" over a window of steps
#: stabilizers with a vectorised law (the optimal controller is scalar only)
VECTOR_STABILIZERS = ("s1", "s2", "s3", "s4", "capture_point", "dcm_qp")
#: plants the vectorised engine models
VECTOR_PLANTS = ("swm",)
MAX_STEP_S = 5.0          # gait.walk's default stall limit
#: most steps per walk of a sweep (as for ``pinwalk walk --steps``)
MAX_STEPS = 10_000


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
        for name, v in (("IMPULSE_MIN", a), ("IMPULSE_MAX", b), ("N", n), ("T_MIN", c),
                        ("T_MAX", d), ("M", m)):
            check_finite(f"grid {name}", v)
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
        tol_m, tol_cycle_m: the convergence tolerances of :func:`pinwalk.gait.walk` (tol_m
            None: no steadiness requirement).
        engine: "auto" (vector where possible), "vector" or "walk".
        sim: simulator of the robot plant: "project" or "mujoco"
            (:mod:`pinwalk.multibody.mujoco_sim`); MuJoCo results are stored apart
            (:attr:`tag`).
        armature: the robot model with its actuators' reflected rotor inertia
            (``load_robot(..., armature=True)``; None, the default: on for the robot, off for
            the point-mass plants; False: the rigid-body robot); stored apart (:attr:`tag`).
        wbc_overrides, plant_overrides: for the robot, fields of its whole-body QP
            (``WbcParams``) and gait execution (``RobotPlantParams``) set over its
            description's (None: the description's; ``--wbc-param``, ``--plant-param``);
            stored apart (:attr:`tag`).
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
    tol_m: float | None = None
    tol_cycle_m: float = 0.05
    engine: str = "auto"
    sim: str = "project"
    armature: bool | None = None
    wbc_overrides: dict | None = None
    plant_overrides: dict | None = None

    def __post_init__(self) -> None:
        check_choice("plant", self.plant, PLANTS)
        if self.wbc_overrides or self.plant_overrides:
            # lazy: the runner loads Pinocchio; a point-mass sweep never needs it
            from pinwalk.studies.runner import check_controller_overrides

            check_controller_overrides(self.plant, self.wbc_overrides, self.plant_overrides)
        if self.armature is None:  # the robot's default model has the armature
            object.__setattr__(self, "armature", self.plant == "robot")
        check_choice("--sim", self.sim, SIMULATORS)
        check_robot_options(self.plant, self.sim, self.armature)
        check_choice("stabilizer", self.stabilizer, STABILIZERS)
        for name, lo in (("n_steps", 2), ("push_step", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < lo:
                raise ParameterError(f"{name} = {v!r} must be a whole number >= {lo}")
        check_int("n_steps (--steps)", self.n_steps, 2, MAX_STEPS)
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
        # the push is a pulse in time that runs on across touchdowns, so a push time past the
        # push step's end is still delivered (in the next step); one that starts after the
        # next step too is a push of a later step (--push-step), not a column of this map
        T_c = self.make_stabilizer().T_c
        if self.grid.t_max >= 2.0 * T_c:
            raise ParameterError(
                f"grid push time T_MAX = {self.grid.t_max:g} s is past the step after the push "
                f"step; allowed: 0 <= T_MIN <= T_MAX < 2 T_c = {2.0 * T_c:g} s (T_c = {T_c:g} s "
                "the nominal step duration; for a later push use --push-step)")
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
        """The plant's name in file names and the summary (``robot-mujoco`` in MuJoCo,
        ``robot-armature`` / ``robot-mujoco-armature`` with the armature)."""
        tag = self.plant if self.sim == "project" else f"{self.plant}-{self.sim}"
        tag = f"{tag}-armature" if self.armature else tag
        if self.wbc_overrides or self.plant_overrides:  # its own file per set of overrides
            key = json.dumps([self.wbc_overrides or {}, self.plant_overrides or {}],
                             sort_keys=True)
            tag += "-params" + hashlib.sha1(key.encode()).hexdigest()[:8]
        return tag

    def make_plant(self, **kwargs):
        if self.sim != "project":
            kwargs["sim"] = self.sim
        return make_plant(self.plant, dt=self.dt, **kwargs)

    def push(self, J: float, t0: float) -> PushSpec:
        return PushSpec(ratio=1.0, step=self.push_step, t_start_s=float(t0),
                        duration_s=self.duration_s, impulse_x_Ns=float(J), impulse_z_Ns=0.0,
                        impulse_pitch_Nms=0.0)

    def header(self) -> dict:
        """The parameters that determine the results, JSON-ready."""
        d = asdict(self)
        if self.sim == "project":  # (headers written before the option existed stay valid)
            del d["sim"]
        if not self.armature:
            del d["armature"]
        for k in ("wbc_overrides", "plant_overrides"):  # (the same: only when given)
            if not d[k]:
                del d[k]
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


def _snap(o: np.ndarray, h) -> np.ndarray:
    """Tick overlap with the pulse as the walking loop counts it (:meth:`PushSpec.overlap_s`:
    within :data:`~pinwalk.params.PUSH_SNAP_S` of 0 or h, snapped)."""
    o = np.where(o <= PUSH_SNAP_S, 0.0, o)
    return np.where(o >= h - PUSH_SNAP_S, h, o)


def _push_segments(T, a, b, dt: float):
    """The pulse [a, b) (local step time, per case) on the ticks of steps of length T (per
    case: ticks k·dt, the last one shortened to end at T), as the walking loop gives it: the
    first and last touched ticks carry the pulse's force times their overlap fraction, the
    ticks between the full force. Returns (s_a, e_a, f_a, e_b0, s_b, e_b, f_b): untouched
    [0, s_a), tick [s_a, e_a) at fraction f_a, full ticks [e_a, s_b), tick [s_b, e_b) at f_b
    (empty when the pulse touches one tick), untouched [e_b, T)."""
    a = np.clip(a, 0.0, T)
    b = np.clip(b, 0.0, T)
    on = b > a
    ka = np.floor(a / dt + 1e-9)
    kb = np.maximum(np.ceil(b / dt - 1e-9) - 1.0, ka)
    s_a = np.where(on, np.minimum(ka * dt, T), T)
    e_a = np.where(on, np.minimum((ka + 1.0) * dt, T), T)
    s_b = np.where(on & (kb > ka), np.minimum(kb * dt, T), e_a)
    e_b = np.where(on & (kb > ka), np.minimum((kb + 1.0) * dt, T), e_a)
    with np.errstate(invalid="ignore", divide="ignore"):
        f_a = np.where(on, _snap(np.minimum(e_a, b) - np.maximum(s_a, a), e_a - s_a)
                       / np.where(e_a > s_a, e_a - s_a, 1.0), 0.0)
        f_b = np.where(on & (kb > ka), _snap(np.minimum(e_b, b) - np.maximum(s_b, a),
                                             e_b - s_b) / np.where(e_b > s_b, e_b - s_b, 1.0),
                       0.0)
    return s_a, e_a, f_a, s_b, e_b, f_b


def simulate_swm_batch(cfg: SweepConfig, J, t0) -> dict[str, np.ndarray]:
    """Verdicts of ``walk(SwmPlant, stabilizer, init, n_steps, push(J, t0))`` for arrays of
    impulses ``J`` [N·s] and push times ``t0`` [s], computed together (module docstring).

    The push is a pulse in time from ``t0`` after the push step started, across touchdowns
    (:class:`~pinwalk.params.PushSpec`). The verdict is :attr:`pinwalk.gait.WalkResult.
    recovered`: no fall, and the last ``settle_steps`` step starts (after the push step) all
    within ``tol_cycle_m`` of q_c (and within ``tol_m`` of the last one in p and q, if set),
    without a hard-limit violation (:data:`pinwalk.gait.HARD_LIMITS`, measured at each step's
    end as the walking loop does).

    Returns a dict of arrays: ``recovered``, ``fell``, ``applied`` (fraction of the pulse
    delivered before the walk ended).
    """
    J = np.atleast_1d(np.asarray(J, dtype=float))
    t0 = np.atleast_1d(np.asarray(t0, dtype=float))
    J, t0 = np.broadcast_arrays(J, t0)
    n = J.size
    stab = cfg.make_stabilizer()
    plant = cfg.make_plant()
    w = stab.omega
    M = plant.mass_kg
    lim = stab.limits
    dt, d = cfg.dt, cfg.duration_s
    init = cfg.initial_state()
    s0 = init.x0 - init.z_stance
    one = _Batch([s0 - init.xd0 / w], [s0 + init.xd0 / w], [init.L_prev])
    is_s1 = isinstance(stab, CopModulation)
    K, N, W = cfg.push_step, cfg.n_steps, SETTLE_STEPS
    shift = -(J / d) / (M * w * w)                      # pivot offset −F/(Mω²) of the pulse [m]

    def hard_violation(b: _Batch, p0, q0, L, T):
        """Hard-limit violations of the step just flowed (from start (p0, q0) to b), as
        :func:`pinwalk.gait._violations` measures them."""
        D1 = 0.5 * (b.p + b.q)
        with np.errstate(invalid="ignore", divide="ignore"):
            V = (b.L_prev + L - (D1 - 0.5 * (p0 + q0))) / (T - lim.T_0)
        V = np.where(T > lim.T_0, V, np.inf)
        return ((np.abs(L) > lim.L_max) | (T < np.abs(L) / lim.V_max + lim.T_0 - 1e-12)
                | (np.abs(D1) > lim.L_max / 2) | (np.abs(L - D1) > lim.L_max / 2)
                | (np.abs(V) > lim.V_max))

    def step_closed(b: _Batch, L, T, live, pulse=None):
        """One step of a stepping law in closed form; pulse = (a, b, c): the pulse's window in
        local time and pivot offset, per case."""
        T_run = np.minimum(T, MAX_STEP_S)
        if pulse is None:
            _flow(b, T_run, 0.0, w, live)
        else:
            a, bb, c = pulse
            s_a, e_a, f_a, s_b, e_b, f_b = _push_segments(T_run, a, bb, dt)
            _flow(b, s_a, 0.0, w, live)
            _flow(b, e_a - s_a, c * f_a, w, live)
            _flow(b, s_b - e_a, c, w, live)
            _flow(b, e_b - s_b, c * f_b, w, live)
            _check_fall(b, w, live)
            _flow(b, T_run - e_b, 0.0, w, live)
        _check_fall(b, w, live)
        b.fell |= live & (T > MAX_STEP_S + dt)

    def step_s1(b: _Batch, live_idx, T: float, pulse=None):
        """One S1 step on the plant's ticks (ZOH CoP) for the cases ``live_idx``."""
        starts, hs = _tick_grid(T, dt)
        k = stab.step_gain_batch(b.q[live_idx])
        p, q = b.p[live_idx], b.q[live_idx]
        if pulse is not None:
            a, bb, c = (x[live_idx] for x in pulse)
        qdes = stab.q_c * np.exp(w * starts)
        gp, gm = np.exp(w * hs), np.exp(-w * hs)
        for j in range(starts.size):
            cc = np.clip(k * (q - qdes[j]), stab.dz_min, stab.dz_max)
            if pulse is not None:
                o = _snap(np.minimum(starts[j] + hs[j], bb) - np.maximum(starts[j], a), hs[j])
                cc = cc + np.where(o > 0.0, c * (np.maximum(o, 0.0) / hs[j]), 0.0)
            p = cc + (p - cc) * gm[j]
            q = cc + (q - cc) * gp[j]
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
            return {"recovered": np.zeros(n, bool), "fell": np.ones(n, bool),
                    "applied": np.zeros(n)}
        one.p, one.q, one.L_prev = one.p - L, one.q - L, L.copy()
    b = one.take(n)
    tau = np.zeros(n)                      # push clock at the start of the current step [s]
    delivered = np.zeros(n)                # pulse time delivered [s]
    starts_pq = {}                         # step index -> (p0, q0, hard violation of step)
    for i in range(K, N + 1):
        live = ~b.fell
        p0, q0 = b.p.copy(), b.q.copy()
        L, T = decide_batch(stab, b.p, b.q, b.L_prev)
        L = np.broadcast_to(L, (n,)).astype(float)
        T = np.broadcast_to(T, (n,)).astype(float)
        if is_s1:
            T = np.full(n, stab.T_c)
        a, bb = t0 - tau, t0 + d - tau
        pulse_now = (bb > 0.0) & (a < np.minimum(T, MAX_STEP_S)) & live
        pulse = (a, bb, shift) if pulse_now.any() else None
        if pulse is not None:
            Tr = np.minimum(T, MAX_STEP_S)
            delivered += np.where(live, np.clip(np.minimum(bb, Tr) - np.maximum(a, 0.0), 0.0,
                                                None), 0.0)
        if is_s1:
            idx = np.flatnonzero(live)
            if idx.size:
                step_s1(b, idx, stab.T_c, pulse)
        else:
            step_closed(b, L, T, live, pulse)
        starts_pq[i] = (p0, q0, hard_violation(b, p0, q0, L, T))
        tau = tau + T
        b.p, b.q, b.L_prev = b.p - L, b.q - L, np.where(live, L, b.L_prev)
    fell = b.fell
    recovered = ~fell
    first = max(K + 1, N - W + 1)
    if N - K < W:
        recovered[:] = False
    pN, qN, _ = starts_pq[N]
    for j in range(first, N + 1):
        pj, qj, vj = starts_pq[j]
        ok = (np.abs(qj - stab.q_c) < cfg.tol_cycle_m) & ~vj
        if cfg.tol_m is not None:
            ok &= (np.abs(qj - qN) < cfg.tol_m) & (np.abs(pj - pN) < cfg.tol_m)
        recovered &= ok
    recovered &= ~fell
    return {"recovered": recovered, "fell": fell, "applied": np.minimum(delivered / d, 1.0)}


# -- generic engine: gait.walk per case, on Dask (pinwalk.studies.cluster) -------------------
def _robot_model(armature: bool = True):
    """The seven-link robot's Pinocchio model (loaded once per worker, :func:`worker_cache`),
    with the actuators' armature if asked."""
    # lazy: Pinocchio only in the processes that walk the robot
    from pinwalk.multibody.model import load_robot

    return load_robot(armature=armature)


#: the fall kind of a walk that ended in a numerical failure (a non-finite or blown-up state,
#: a contact that did not hold: :data:`pinwalk.gait.NUMERICAL_FAILURE_PREFIXES`; not a fall)
NUMERICAL_FAILURE = "numerical_failure"
#: reason prefix -> fall kind (the robot simulator's ``fall: ...`` reasons, its
#: ``FALL_KINDS``, and :func:`pinwalk.gait.walk`'s own)
_REASON_KINDS = (("fall: pelvis height", "pelvis_low"), ("diverged", "diverged"),
                 ("stalled", "stalled"), ("no executable step", "no_executable_step"))


def reason_kind(reason: str | None) -> str | None:
    """The kind of a walk's end from its reason string: ``numerical_failure`` (a reason
    starting with one of :data:`~pinwalk.gait.NUMERICAL_FAILURE_PREFIXES`), ``body_contact``
    (``fall: <body> touched the ground``), ``pelvis_low``, ``diverged``, ``stalled``,
    ``no_executable_step``, or ``other``; None without a reason."""
    if not reason:
        return None
    if reason.startswith(NUMERICAL_FAILURE_PREFIXES):
        return NUMERICAL_FAILURE
    if reason.startswith("fall: ") and "touched the ground" in reason:
        return "body_contact"
    for prefix, kind in _REASON_KINDS:
        if reason.startswith(prefix):
            return kind
    return "other"


def fall_kind(res) -> str | None:
    """What ended a walk: None (no fall), ``numerical_failure`` (``res.numerical_failure``:
    not a fall, a failure of the numerics) or the fall's cause (:func:`reason_kind`)."""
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
    kw = {"robot": worker_cache(("robot", "seven_link", cfg.armature),
                                lambda: _robot_model(cfg.armature))} \
        if cfg.plant == "robot" else {}
    if kw and (cfg.wbc_overrides or cfg.plant_overrides):
        from pinwalk.plants.robot import robot_plant_params, robot_wbc_params  # lazy: Pinocchio

        kw["wbc"] = robot_wbc_params(kw["robot"], **(cfg.wbc_overrides or {}))
        kw["params"] = robot_plant_params(kw["robot"], **(cfg.plant_overrides or {}))
    out = []
    for i, J, t0 in cases:
        res = walk(cfg.make_plant(**kw), cfg.make_stabilizer(), init, cfg.n_steps,
                   cfg.push(J, t0), tol_m=cfg.tol_m, tol_cycle_m=cfg.tol_cycle_m,
                   record_signals=False, max_step_s=MAX_STEP_S)
        got = res.delivered_impulse_Ns[0]
        s = res.summary()
        out.append({"i": int(i), "J": float(J), "t0": float(t0),
                    "recovered": bool(res.recovered), "fell": bool(res.fell),
                    "numerical_failure": bool(res.numerical_failure),
                    "applied": got / J if J else 1.0, "fall_reason": res.fall_reason,
                    "fall_kind": fall_kind(res), "steps_to_recover": res.steps_to_recover,
                    "optimal_fallbacks": s["optimal_fallbacks"],
                    "degenerate_plans": s["degenerate_plans"],
                    "degenerate_plans_refused": s["degenerate_plans_refused"],
                    "q_last_m": float(res.steps[-1].q0) if res.steps else math.nan})
    return out


# -- resumable results files ----------------------------------------------------------------
def results_path(out: Path, cfg: SweepConfig) -> Path:
    return Path(out) / f"{cfg.tag}__{cfg.stabilizer}.jsonl"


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
        ``numerical`` (the walk ended in a numerical failure) and :data:`PLAN_COUNTS` arrays
        shaped (n_J, n_t) (NaN where not yet computed), ``n_computed`` (this call),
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
    arrs = {k: np.full(J.size, np.nan)
            for k in ("recovered", "fell", "applied", "numerical") + PLAN_COUNTS}
    for i, r in rows.items():
        if 0 <= i < J.size:
            for k in ("recovered", "fell", "applied") + PLAN_COUNTS:
                v = r.get(k)
                arrs[k][i] = np.nan if v is None else float(v)
            arrs["numerical"][i] = float(bool(r.get("numerical_failure", False)))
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
    failure (not a fall: a blown-up or non-finite state, :func:`fall_kind`), ``-`` push not
    (fully) applied although the walk neither fell nor failed, ``?`` not computed — the
    categories of :func:`plot_map`."""
    rec, fell, app = run["recovered"], run["fell"], run["applied"]
    num = run.get("numerical", np.zeros_like(rec))
    code = np.full(rec.shape, "?", dtype="<U1")
    code[rec == 1] = "R"
    code[(rec == 0) & (fell == 0)] = "N"
    code[fell == 1] = "F"
    code[num == 1] = "X"
    code[(app < 1.0 - 1e-9) & (fell == 0) & (num != 1)] = "-"
    return ["".join(r) for r in code]


#: per-case counts of the walk engine (the vector engine's laws have no solver: NaN there)
PLAN_COUNTS = ("optimal_fallbacks", "degenerate_plans", "degenerate_plans_refused")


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
    fwd, back = [], []
    for j in range(grid.n_t):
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
            "compute_s": run["compute_s"], "cases_per_s": run["cases_per_s"],
            "push_applied_min": (float(np.nanmin(run["applied"]))
                                 if np.isfinite(run["applied"]).any() else None),
            # counted over the cases of the walk engine (None: no case counted them)
            **{k: (int(np.nansum(run[k])) if k in run and np.isfinite(run[k]).any() else None)
               for k in PLAN_COUNTS}}


def prepush_icp(cfg: SweepConfig, t0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ICP offset q = ξ − z_i [m] of the unpushed SWM walk when the pulse starts, ``t0`` after
    the push step started, and that start in local time of the step it falls in [s]; q is NaN
    where the pulse does not lie inside one step (the N-step bounds assume it does)."""
    stab = cfg.make_stabilizer()
    K = cfg.push_step
    res = walk(SwmPlant(dt=cfg.dt), stab, cfg.initial_state(), K + 3, None,
               record_signals=True, max_step_s=MAX_STEP_S)
    sig = res.signals
    w = stab.omega
    t0 = np.asarray(t0, float)
    q = np.full(t0.shape, np.nan)
    a = t0.copy()          # (where q is NaN the bounds are NaN; the time stays finite)
    tau = 0.0
    for rec in (s for s in res.steps if s.i >= K and s.complete):
        m = sig["step"] == rec.i
        starts, hs = _tick_grid(rec.T, cfg.dt)
        q_ticks = np.concatenate([[rec.q0], sig["q"][m]])[:starts.size]
        dz = sig["dz"][m][:starts.size]
        loc = t0 - tau
        inside = (loc >= 0.0) & (loc + cfg.duration_s <= rec.T + 1e-12)
        j = np.clip(np.searchsorted(starts, loc, side="right") - 1, 0, starts.size - 1)
        # exact SWM flow from the tick start to the pulse start, CoP offset of that tick
        qa = dz[j] + (q_ticks[j] - dz[j]) * np.exp(w * (loc - starts[j]))
        q = np.where(inside, qa, q)
        a = np.where(inside, loc, a)
        tau += rec.T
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
        row.update({"plant": cfg.plant, "sim": cfg.sim, "stabilizer": cfg.stabilizer,
                    "engine": run["engine"],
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
            row["map_png"] = str(plot_map(run, cfg, out / f"{cfg.tag}__{cfg.stabilizer}.png",
                                          bounds))
        new[f"{cfg.tag}/{cfg.stabilizer}"] = row
    if plots and len(cfgs) > 1 and all(r["complete"] for r in runs):
        both = str(plot_maps(runs, cfgs, out / f"{cfgs[0].tag}__maps.png"))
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


def _controller_overrides(args) -> dict:
    """``--wbc-param`` / ``--plant-param`` as SweepConfig keywords (none when not given, so a
    point-mass sweep never loads the robot's modules)."""
    if not (getattr(args, "wbc_param", None) or getattr(args, "plant_param", None)):
        return {}
    from pinwalk.studies.runner import controller_overrides  # lazy: Pinocchio

    return controller_overrides(args.wbc_param, args.plant_param)


def cmd_sweep(args) -> int:
    """``pinwalk sweep``: returns the exit code; bad input raises ParameterError."""
    names = _parse_stabilizers(args.stabilizer)
    grid = Grid.parse(args.grid)
    engine = check_choice("--engine", args.engine, CLI_ENGINES)
    cfg_engine = {"dask": "walk", "serial": "walk"}.get(engine, engine)
    overrides = _controller_overrides(args)
    for name in names:  # every parameter checked before the output directory is touched
        SweepConfig(plant=args.plant, stabilizer=name, grid=grid, n_steps=args.steps,
                    push_step=args.push_step, duration_s=args.duration, init=args.init,
                    replan=args.replan, engine=cfg_engine, sim=args.sim,
                    armature=args.armature, **overrides)
    for opt, v, hi in (("--workers", args.workers, 1024), ("--batch", args.batch, 10**6)):
        if v is not None:
            check_int(opt, v, 1, hi)
    cluster = ClusterSpec(workers=args.workers, scheduler=args.scheduler, batch=args.batch,
                          in_process=engine == "serial")
    ensure_out_dir(args.out, force=True)  # resuming into a non-empty one is the point
    table = sweep(args.plant, names, args.out, grid=grid, cluster=cluster, force=args.force,
                  progress=not args.json or sys.stderr.isatty(), n_steps=args.steps,
                  push_step=args.push_step, duration_s=args.duration, init=args.init,
                  replan=args.replan, engine=cfg_engine, sim=args.sim,
                  armature=args.armature, **overrides)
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
