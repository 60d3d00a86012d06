"""The compiled CWM tick (pinwalk/plants/_cwm_kernel.c) against the Python path: the same bits."""

from __future__ import annotations

import math
import random
import struct

import pytest

from pinwalk.gait import walk
from pinwalk.lipm.cwm import MomentumReferences
from pinwalk.lipm.momentum import MomentumGains
from pinwalk.params import PushSpec
from pinwalk.plants import cwm as cwm_mod
from pinwalk.plants.base import InitialState, Wrench
from pinwalk.plants.torso import TorsoWalker
from pinwalk.stabilizers import make_stabilizer
from pinwalk.studies.scenarios import benchmark_initial_state

pytestmark = pytest.mark.skipif(cwm_mod._cwm_kernel is None,
                                reason="pinwalk.plants._cwm_kernel not built (no C compiler)")


def _bits(xs):
    return [struct.pack("<d", float(v)) for v in xs]


def test_random_ticks_bit_identical():
    """Random states, CoP references, phase times, step durations (incl. none and standing),
    pushes, references on every clock (zero ones included) and gains: the compiled tick's new
    state and forces equal the Python path's bit for bit (signed zeros included)."""
    rng = random.Random(11)
    for n in range(3000):
        clock = rng.choice(("printed", "step", "stretch", "global"))
        refs = MomentumReferences(A_y=rng.choice((0.0, rng.uniform(0, 0.05))),
                                  A_H_ratio=rng.choice((0.0, rng.uniform(0, 0.3))),
                                  phi_y=rng.uniform(-3, 3), phi_H=rng.uniform(-3, 3),
                                  T_ref=rng.uniform(0.2, 0.8), clock=clock)
        gains = MomentumGains(*(rng.choice((0.0, rng.uniform(0, 900))) for _ in range(4)))
        r2 = random.Random(n)
        mass = r2.uniform(20, 80)
        planes = [cwm_mod.CwmPlant(mass_kg=mass, inertia_kgm2=r2.uniform(1, 8), refs=refs,
                                   gains=gains, kernel=kernel) for kernel in ("compiled",
                                                                               "python")]
        planes[1].I = planes[0].I
        init = InitialState(x0=r2.uniform(-0.3, 0.3), xd0=r2.uniform(-2, 2),
                            y0=r2.uniform(0.8, 1.1), yd0=r2.uniform(-0.5, 0.5),
                            theta0=r2.choice((0.0, r2.uniform(-0.3, 0.3))),
                            thetad0=r2.choice((0.0, r2.uniform(-2, 2))))
        T = r2.choice((None, math.inf, r2.uniform(0.1, 0.9)))

        class Plan:  # what advance reads of a StepPlan
            pass
        plan = None
        if T is not None:
            plan = Plan()
            plan.T = T
        args = (r2.uniform(-0.2, 0.2), 0.0, r2.uniform(0, 0.6), r2.choice((1e-3, 3.7e-4)),
                Wrench(*(r2.choice((0.0, r2.uniform(-300, 300))) for _ in range(3))), plan)
        out = []
        for pl in planes:
            pl.reset(init)
            pl._t_step_start = 1.25
            for _ in range(3):
                pl.advance(*args)
            out.append(tuple(pl.s) + tuple(pl._forces))
        assert _bits(out[0]) == _bits(out[1]), (n, clock)


@pytest.mark.parametrize("name,clock,ratio", [("s4", "printed", 1.2), ("s3", "step", 1.0),
                                              ("s1", "printed", 0.9),
                                              ("optimal", "stretch", 0.5)])
def test_whole_torso_walk_identical(name, clock, ratio):
    """A 10-step torso walk with a push through both paths: every step record and every logged
    signal equal."""
    res = []
    for kernel in ("compiled", "python"):
        res.append(walk(TorsoWalker(clock=clock, kernel=kernel), make_stabilizer(name),
                        benchmark_initial_state(name, physical=True), 10,
                        PushSpec(ratio, step=4)))
    a, b = res
    assert [(s.p0, s.q0, s.L, s.T, s.D1, s.violations) for s in a.steps] == \
        [(s.p0, s.q0, s.L, s.T, s.D1, s.violations) for s in b.steps]
    for k in ("x", "xd", "y", "H", "F_x", "F_y", "T_z"):
        assert _bits(a.signals[k]) == _bits(b.signals[k]), k


def test_kernel_choice():
    from pinwalk.errors import ParameterError

    with pytest.raises(ParameterError, match="kernel = 'fast'"):
        cwm_mod.CwmPlant(kernel="fast")
    assert TorsoWalker()._kernel_params() is not None
    assert TorsoWalker(kernel="python")._kernel_params() is None
