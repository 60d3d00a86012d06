"""The push as a physical event, the settled window, and resuming a walk from a snapshot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pinwalk.errors import ParameterError
from pinwalk.gait import StepRecord, WalkResult, resume, walk
from pinwalk.params import PushSpec
from pinwalk.plants.swm import SwmPlant
from pinwalk.plants.torso import TorsoWalker
from pinwalk.stabilizers import make_stabilizer
from pinwalk.studies.runner import WalkSpec, prepare, run
from pinwalk.studies.scenarios import benchmark_initial_state, cycle_initial_state


def _pushed_ticks(res, step):
    s = res.signals
    return int(np.sum(s["push"][s["step"] == step]))


@pytest.mark.parametrize("replan,kw,ticks", [("touchdown", {"E": 0.5}, (2, 49)),
                                             ("continuous", {}, (44, 6))])
def test_a_push_cannot_be_dodged_by_ending_the_step(replan, kw, ticks):
    """Issue 17, item 4: the optimal controller ends step 7 before the Table 3-2 pulse does
    (once per step with E = 0.5: T_7 = 0.151 s; online at 400 %: T_7 = 0.194 s). The pulse is
    0.05 s of *time* from 0.15 s into step 7, so it continues into step 8 and the whole
    impulse 4 × (10, −10, −10) is delivered — to the round-off of summing ~50 ticks (1e-12)."""
    r = walk(TorsoWalker(), make_stabilizer("optimal", replan=replan, **kw),
             benchmark_initial_state("optimal", physical=True), 9, PushSpec(4.0))
    assert r.steps[6].T < 0.2                 # step 7 ends inside the pulse
    assert r.delivered_impulse_Ns == pytest.approx((40.0, -40.0, -40.0), rel=1e-12)
    assert (_pushed_ticks(r, 7), _pushed_ticks(r, 8)) == ticks
    assert r.summary()["delivered_impulse_Ns"] == pytest.approx([40.0, -40.0, -40.0],
                                                                rel=1e-12)


def test_pulse_across_a_touchdown_and_off_the_tick_grid():
    """On the SWM (S2, T_i = T_c = 0.4 s), a pulse from 0.3803 s to 0.4303 s: its first tick
    and its last are partial, 20 ticks fall in the push step and the rest in the next; the
    plant receives the whole horizontal impulse, and none of the vertical and angular ones,
    which the SWM does not model (``ignored_channels``)."""
    st = make_stabilizer("s2")
    init = cycle_initial_state(st.p_c, st.q_c, st.L_c, st.omega)
    push = PushSpec(1.0, step=3, t_start_s=0.3803)
    r = walk(SwmPlant(), st, init, 6, push)
    assert r.steps[2].T == pytest.approx(0.4, abs=1e-12)
    assert (_pushed_ticks(r, 3), _pushed_ticks(r, 4)) == (20, 31)
    assert r.delivered_impulse_Ns == pytest.approx((10.0, 0.0, 0.0), rel=1e-12, abs=1e-15)


def test_overlap_fractions_sum_to_the_pulse():
    """PushSpec.overlap_s over any tick partition of the push clock sums to the duration."""
    p = PushSpec(1.0, t_start_s=0.1503, duration_s=0.05)
    rng = np.random.default_rng(2)
    for _ in range(20):
        h = rng.uniform(1e-4, 2e-3, 600)
        tau = np.concatenate([[0.0], np.cumsum(h)[:-1]])
        assert sum(p.overlap_s(a, b) for a, b in zip(tau, h, strict=True)) == \
            pytest.approx(0.05, abs=1e-12)
    assert p.overlap_s(0.0, 0.1) == 0.0 and p.overlap_s(0.16, 0.001) == 0.001


def _result(q0s, viol=None, push_step=None, n=None):
    steps = []
    for i, q in enumerate(q0s, start=1):
        steps.append(StepRecord(i=i, z_i=0.0, t_start_s=0.4 * i, p0=-0.7, q0=q, L=0.5, T=0.4,
                                violations=list((viol or {}).get(i, [])), complete=True))
    return WalkResult(plant="swm", stabilizer="x", omega=3.13, p_c=-0.7, q_c=0.2, L_c=0.5,
                      T_c=0.4, steps=steps, signals={}, fell=False, fall_reason=None,
                      fall_step=None,
                      push=PushSpec(1.0, step=push_step) if push_step else None,
                      n_steps=n or len(steps))


def test_settled_needs_a_window_of_steps_near_q_c():
    """Issue 17, item 3: a gait that wanders and passes near q_c only at the last steps is not
    settled; five last step starts within ±5 cm of q_c are, and the steps to recover count from
    the push step to the first step after which it stays so."""
    wander = [0.2, 0.35, 0.1, 0.3, 0.12, 0.28, 0.14, 0.3, 0.21, 0.22]
    assert not _result(wander).recovered
    assert not _result(wander[:6] + [0.2] * 4).recovered          # 4 settled steps: too few
    r = _result(wander[:5] + [0.2] * 5)
    assert r.recovered and r.steps_to_converge == 5
    p = _result([0.2] * 4 + [0.6, 0.4, 0.3] + [0.23, 0.18, 0.2, 0.21, 0.19, 0.2], push_step=4)
    assert p.recovered and p.steps_to_recover == 4 and p.steps_to_converge == 0


def test_settled_window_excludes_hard_limit_violations():
    """A hard-limit violation (L_max, T_min, D1, D2, V_swing) in the settled window breaks it;
    a stance-leg pull ("contact", a flag of the thesis's persistent-contact model) does not."""
    q = [0.2] * 10
    assert not _result(q, viol={8: ["D2"]}).recovered
    assert _result(q, viol={8: ["D2"]}, push_step=None).steps_to_converge is None
    assert _result(q, viol={8: ["contact"]}).recovered
    assert _result(q, viol={4: ["V_swing"]}).steps_to_converge == 4      # before the window


def test_resume_equals_the_whole_walk():
    """A walk resumed from a snapshot at the push step equals the walk it stands for, bit for
    bit (records, verdict, delivered impulse, every signal), for a held and an online plan."""
    for name, replan in (("s4", "touchdown"), ("optimal", "continuous")):
        init = benchmark_initial_state(name, physical=True)
        base = walk(TorsoWalker(clock="step"), make_stabilizer(name, replan=replan), init, 7,
                    snapshot_step=7)
        for ratio in (0.0, 1.1):
            push = PushSpec(ratio) if ratio else None
            a = walk(TorsoWalker(clock="step"), make_stabilizer(name, replan=replan), init, 12,
                     push)
            b = resume(base.snapshot, 12, push)
            assert a.summary() == b.summary()
            assert [(s.p0, s.q0, s.L, s.T) for s in a.steps] == \
                [(s.p0, s.q0, s.L, s.T) for s in b.steps]
            for k in a.signals:
                assert np.array_equal(a.signals[k], b.signals[k], equal_nan=True), k


def test_snapshot_and_resume_bad_input():
    init = benchmark_initial_state("s2")
    with pytest.raises(ParameterError, match="snapshot_step = 5 is after the push step 3"):
        walk(SwmPlant(), make_stabilizer("s2"), init, 8, PushSpec(1.0, step=3),
             snapshot_step=5)
    snap = walk(SwmPlant(), make_stabilizer("s2"), init, 5, snapshot_step=5,
                record_signals=False).snapshot
    with pytest.raises(ParameterError, match="push step = 2 is before the snapshot's step 5"):
        resume(snap, 8, PushSpec(1.0, step=2), record_signals=False)
    with pytest.raises(ParameterError, match="record_signals"):
        resume(snap, 8, None, record_signals=True)
    assert not math.isnan(resume(snap, 8, None, record_signals=False).steps[-1].T)


def test_resume_after_a_flushed_signal_block_and_a_walk_that_went_on():
    """The snapshot copies the in-memory signal store: taken after the store has turned rows
    into a block (> BLOCK_TICKS ticks) in a walk that then goes on, resuming it still gives
    the whole walk, and resuming twice gives the same."""
    from pinwalk.signals import BLOCK_TICKS

    init = benchmark_initial_state("s2", physical=True)
    a = walk(TorsoWalker(), make_stabilizer("s2"), init, 13, snapshot_step=12)
    assert len(a.signals["t"]) > BLOCK_TICKS + 100
    assert a.snapshot.store.n_rows >= BLOCK_TICKS   # a block was flushed before the snapshot
    for _ in range(2):
        b = resume(a.snapshot, 13)
        assert a.summary() == b.summary()
        for k in a.signals:
            assert np.array_equal(a.signals[k], b.signals[k], equal_nan=True), k


def test_snapshot_and_resume_refuse_a_signal_sink(tmp_path):
    """Signals streamed to a sink cannot be snapshotted (the snapshot copies the in-memory
    store): snapshot_step or resume with a sink is one clear error; without recording, a sink
    is irrelevant and allowed."""
    init = benchmark_initial_state("s2")
    with pytest.raises(ParameterError, match="signal_sink"):
        walk(SwmPlant(), make_stabilizer("s2"), init, 5, snapshot_step=3,
             signal_sink=tmp_path / "sink")
    snap = walk(SwmPlant(), make_stabilizer("s2"), init, 5, snapshot_step=3).snapshot
    with pytest.raises(ParameterError, match="signal_sink"):
        resume(snap, 5, signal_sink=tmp_path / "sink2")
    assert not (tmp_path / "sink").exists() and not (tmp_path / "sink2").exists()
    r = resume(snap, 5)
    assert r.steps[-1].complete and len(r.signals["t"]) > 0


def test_walk_push_start_reaches_the_walk(tmp_path):
    """``pinwalk walk --push-t`` (WalkSpec.push_t_s) is the push's start in its step: the
    first pushed tick of the walk is the one containing push_step's start + push_t_s, and a
    start outside [0, 100] s is refused by name."""
    spec = WalkSpec(plant="swm", stabilizer="s2", steps=4, push_ratio=1.0, push_step=2,
                    push_t_s=0.21)
    assert prepare(spec)[3].t_start_s == 0.21
    wr = run(spec, progress=False)
    sig = wr.result.signals
    start = float(sig["t"][sig["step"] == 2][0] - sig["t_i"][sig["step"] == 2][0])
    pushed = sig["t"][np.asarray(sig["push"]) != 0]
    # the log's t is a tick's end: the first pushed tick ends within one tick after the start
    assert 0.0 < pushed[0] - (start + 0.21) <= spec.dt + 1e-12
    with pytest.raises(ParameterError, match="--push-t"):
        WalkSpec(plant="swm", push_ratio=1.0, push_t_s=-0.1).validate()


def test_dcm_qp_resumes_bit_for_bit():
    """The DCM step-timing QP keeps a warm-started ProxSuite QP, which does not deep-copy (its
    pickle drops the box constraints; a snapshot's copy crashed in its next solve): its own
    copy rebuilds the QP, and a walk resumed at the push step equals the whole walk, bit for
    bit, unpushed and pushed."""
    init = benchmark_initial_state("s2", physical=True)
    base = walk(TorsoWalker(), make_stabilizer("dcm_qp"), init, 7, snapshot_step=7)
    for ratio in (0.0, 0.5):
        push = PushSpec(ratio) if ratio else None
        a = walk(TorsoWalker(), make_stabilizer("dcm_qp"), init, 14, push)
        b = resume(base.snapshot, 14, push)
        assert a.summary() == b.summary()
        for k in a.signals:
            assert np.array_equal(a.signals[k], b.signals[k], equal_nan=True), k
