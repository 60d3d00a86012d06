"""Steps the legs can take (issue 15 item 3): a stabilizer's plan (L, T) projected onto what a
plant's legs can do (:mod:`pinwalk.lipm.feasibility`) — a feasible plan unchanged, an infeasible
one mapped onto the boundary, the point masses untouched."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pinwalk.errors import ParameterError
from pinwalk.gait import walk
from pinwalk.lipm.feasibility import T_TOL_S, StepFeasibility, StepLimits
from pinwalk.params import Limits, WalkerParams
from pinwalk.plants import make_plant
from pinwalk.plants.base import InitialState
from pinwalk.stabilizers import make_stabilizer

W = WalkerParams().omega
LIM = Limits()
#: the seven-link robot's numbers, rounded (a reach that shrinks with the touchdown speed)
LEGS = StepLimits(D_max_m=0.40, V_swing_max_mps=2.43,
                  stance_reach=((0.0, 0.40), (1.0, 0.38), (2.0, 0.32), (3.0, 0.0)))
F = StepFeasibility(LEGS, LIM, W, 3 * 0.4)

states = st.tuples(st.floats(-0.9, -0.3), st.floats(0.1, 0.45), st.floats(0.3, 0.7))
plans = st.tuples(st.floats(0.0, 0.75), st.floats(0.3, 0.6))


def _fits(L, T, p0, q0, L_prev):
    """(L, T) inside the feasible set by the predicates the projections bisect on (no
    round-off allowance on the L interval)."""
    lo, hi = F.interval(T, p0, q0, L_prev)
    return bool(lo <= L <= hi) and bool(F.time_ok(T, p0, q0, L_prev))


def _on_boundary(L, T, p0, q0, L_prev):
    """The plan is feasible and on the boundary of the feasible set: L at an end of the
    interval of feasible lengths at T (to round-off: the ends are plain arithmetic of
    O(1 m) terms, 1e-12 m), or a time within 2 T_TOL_S (the bisection's resolution) at which
    the same L is outside."""
    assert F.feasible(L, T, p0, q0, L_prev), F.violations(L, T, p0, q0, L_prev)
    lo, hi = (float(v) for v in F.interval(T, p0, q0, L_prev))
    at_end = min(abs(L - lo), abs(L - hi)) <= 1e-12
    at_time = any(not _fits(L, T + s * 2 * T_TOL_S, p0, q0, L_prev) for s in (-1, 1))
    return at_end or at_time


@settings(max_examples=200, deadline=None)
@given(states, plans)
def test_clip_keeps_a_feasible_plan_and_puts_an_infeasible_one_on_the_boundary(s, plan):
    p0, q0, L_prev = s
    L, T = plan
    L2, T2, broken = F.clip(L, T, p0, q0, L_prev)
    if F.feasible(L, T, p0, q0, L_prev):
        assert (L2, T2, broken) == (L, T, [])
        return
    assert broken == F.violations(L, T, p0, q0, L_prev) != []
    if F.feasible(L2, T2, p0, q0, L_prev):
        assert _on_boundary(L2, T2, p0, q0, L_prev)
    else:  # no feasible neighbour: returned as asked (the walk executes it, flagged)
        assert (L2, T2) == (L, T)
        G = np.linspace(LIM.T_0 + 1e-6, F.T_hi_s, 4000)
        lo, hi = F.interval(G, p0, q0, L_prev)
        assert not np.any(F.time_ok(G, p0, q0, L_prev) & (lo <= hi))


def test_clip_raises_T_to_the_swing_speed_bound():
    """A plan the stance leg reaches but whose swing foot would need more than V̄_swing,max:
    the length is kept and T is raised exactly to where |V̄_swing| = V̄_swing,max (3-40)."""
    p0, q0, L_prev, L, T = -0.7, 0.2, 0.7, 0.5, 0.3
    assert F.violations(L, T, p0, q0, L_prev) == ["V_swing"]
    L2, T2, _ = F.clip(L, T, p0, q0, L_prev)
    tau, _, dx, _ = F._at(T2, p0, q0, L_prev)
    assert L2 == L and T2 > T
    # V̄ continuous in T with |dV/dT| ≲ 20 m/s² here: within T_TOL_S of the bound ⇒ 2e-9 m/s
    assert (L_prev + L - float(dx)) / float(tau) == pytest.approx(LEGS.V_swing_max_mps,
                                                                  abs=2e-8)


@settings(max_examples=100, deadline=None)
@given(states, plans, st.floats(0.15, 0.25))
def test_closest_outcome_is_the_best_feasible_outcome(s, plan, q_target):
    """S4's projection: no feasible plan of a dense (L, T) grid predicts a q_{i+1,0} nearer
    the target (to the grid's resolution: |∂q/∂T| = ω q_0 e^{ωT} ≤ 30 m/s times half the
    0.5 ms step, 1 cm steps in L), and a feasible asked plan is kept."""
    p0, q0, L_prev = s
    L, T = plan
    L2, T2, broken = F.closest_outcome(L, T, p0, q0, L_prev, q_target, 0.5, 0.4)
    if not broken:
        assert (L2, T2) == (L, T)
        return
    Tg = np.arange(LIM.T_0 + 5e-4, F.T_hi_s, 5e-4)
    Lg = np.arange(-0.75, 0.7501, 0.01)
    TT, LL = (a.ravel() for a in np.meshgrid(Tg, Lg, indexing="ij"))
    lo, hi = F.interval(TT, p0, q0, L_prev)
    ok = F.time_ok(TT, p0, q0, L_prev) & (lo <= LL) & (LL <= hi)
    if not F.feasible(L2, T2, p0, q0, L_prev):
        assert (L2, T2) == (L, T) and not ok.any()
        return
    err = abs(q0 * math.exp(W * T2) - L2 - q_target)
    if ok.any():
        best = np.min(np.abs(q0 * np.exp(W * TT[ok]) - LL[ok] - q_target))
        assert err <= best + 1e-12
    assert _on_boundary(L2, T2, p0, q0, L_prev) or err <= 1e-9


def test_s4_projects_onto_the_boundary_and_reports_the_asked_plan():
    """After a push S4 asks for L_max in its shortest time; with the robot's stance reach
    that step ends with the CoM beyond it (D1): the executed plan is the pair on the
    boundary nearest S4's deadbeat target, the asked one kept in the decision's info."""
    s4 = make_stabilizer("s4")
    s4.feasibility = F
    p0, q0 = -0.47, 0.43
    d0 = make_stabilizer("s4").decide(p0, q0, 0.25)
    d = s4.project(d0, 0.25)
    assert d is not d0 and d.info["projected"] == F.violations(d0.L, d0.T, p0, q0, 0.25)
    assert (d.info["L_asked"], d.info["T_asked"]) == (d0.L, d0.T)
    assert _on_boundary(d.L, d.T, p0, q0, 0.25)
    # its predicted ratio is recomputed for the executed pair (2-19)
    assert d.alpha == pytest.approx((q0 * math.exp(W * d.T) - d.L - s4.q_c) / (q0 - s4.q_c),
                                    rel=1e-12)
    feasible = make_stabilizer("s4").decide(-0.7, 0.2, 0.5)
    assert s4.project(feasible, 0.5) is feasible


def test_stance_reach_interpolates_and_never_exceeds_the_straight_leg():
    assert LEGS.D1_max_m(0.5) == pytest.approx(0.39, rel=1e-12)
    assert LEGS.D1_max_m(-2.0) == pytest.approx(0.32, rel=1e-12)
    assert LEGS.D1_max_m(9.0) == 0.0
    assert StepLimits(0.4, 2.0).D1_max_m(5.0) == 0.4
    assert np.allclose(LEGS.D1_max_m(np.array([0.0, 1.5])), [0.40, 0.35], rtol=1e-12)
    with pytest.raises(ParameterError, match="strictly increasing"):
        StepLimits(0.4, 2.0, stance_reach=((1.0, 0.3), (0.5, 0.35)))


def test_scalar_reach_is_the_interpolated_reach():
    """D1_max_m of a float (the per-tick check's plain-float interpolation) is its value for
    an array (NumPy's interp): at the nodes exactly, between them to the rounding of one
    interpolation (1e-15 m on 0.4 m), beyond the ends the end values, NaN for NaN, and
    D_max_m without a table."""
    xs = np.r_[np.linspace(-4.0, 4.0, 1601), [s for s, _ in LEGS.stance_reach]]
    ref = LEGS.D1_max_m(xs)
    got = np.array([LEGS.D1_max_m(float(x)) for x in xs])
    assert np.max(np.abs(got - ref)) <= 1e-15
    for s_mps, d_m in LEGS.stance_reach:
        assert LEGS.D1_max_m(float(s_mps)) == min(d_m, LEGS.D_max_m)
    assert math.isnan(LEGS.D1_max_m(math.nan))
    assert StepLimits(0.4, 2.0).D1_max_m(5.0) == 0.4


@settings(max_examples=300, deadline=None)
@given(states, st.tuples(st.floats(-0.9, 0.9), st.floats(0.0, 1.5)))
def test_violations_agree_with_the_array_predicates(s, plan):
    """The per-tick check (scalar math) names a broken reach or swing-speed bound exactly where
    the array predicates the projections use (interval, time_ok) fail, away from the round-off
    band of REL_TOL at a boundary. (The predicates get T as an array: their NumPy path.)"""
    p0, q0, L_prev = s
    L, T = plan
    names = set(F.violations(L, T, p0, q0, L_prev))
    lo, hi = (float(v[0]) for v in F.interval(np.array([T]), p0, q0, L_prev))
    t_ok = bool(F.time_ok(np.array([T]), p0, q0, L_prev)[0])
    margin = 1e-6
    if lo + margin < L < hi - margin and t_ok:
        assert not names & {"L_max", "T_min", "D2", "V_swing"}, names
    if L < lo - margin or L > hi + margin:
        assert names & {"L_max", "T_min", "D2", "V_swing"}, (L, lo, hi)
    if not t_ok and T > LIM.T_0 + margin:
        assert "D1" in names


@pytest.mark.parametrize("plant", ["swm", "cwm", "torso"])
@pytest.mark.parametrize("name", ["s2", "s4", "optimal"])
def test_point_masses_execute_every_plan_as_decided(plant, name, monkeypatch):
    """A plant without step limits never reaches the projection: the walk is the one of the
    law alone (projecting would raise here), with nothing recorded as projected."""
    stab = make_stabilizer(name)

    def boom(*a, **k):
        raise AssertionError("projected on a point mass")

    monkeypatch.setattr(type(stab), "project", boom)
    r = walk(make_plant(plant), stab, InitialState(x0=-0.1, xd0=1.4, z_swing=-0.2,
                                                    z_stance=0.0), 5)
    assert stab.feasibility is None
    assert r.summary()["projected_steps"] == 0
    assert all(s.projected == [] and "L_asked" not in s.info for s in r.steps)


def test_robot_stance_reach_is_where_a_joint_stops_being_viable():
    """The seven-link robot's stance reach at the cycle's speed, checked independently of the
    plant's solve: the touchdown state (double support, stance sole D behind the CoM, the
    landing sole L_c/2 ahead) with the stance sole still, the landing leg's joints still, the
    CoM at (ẋ, 0) and the centroidal angular momentum zero, solved here by least squares over
    the same nine conditions. At D1,max every stance-leg joint is viable as the QP keeps it
    (q̇² ≤ 2 A d, |q̇| ≤ v_max) up to round-off (1e-9 relative), 0.1 mm further one is not
    (the table is bisected to 1e-5 m); the reach shrinks with speed and never exceeds the
    straight leg's."""
    import pinocchio as pin

    from pinwalk.multibody.catalogue import cycle_for
    from pinwalk.multibody.model import PostureTargets
    from pinwalk.plants.robot import RobotPlant

    plant = RobotPlant()
    r, w, lim = plant.robot, plant.wbc, plant.step_limits
    D = [d for _, d in lim.stance_reach]
    assert all(b <= a + 1e-12 for a, b in zip(D, D[1:], strict=False)) and max(D) <= lim.D_max_m
    cyc = cycle_for(r)
    xd = next(s for s, _ in lim.stance_reach if s >= cyc.L_c / cyc.T_c)
    D1 = lim.D1_max_m(xd)
    assert 0.2 < D1 < lim.D_max_m
    m = r.model
    data = m.createData()
    names = ["right_hip", "right_knee", "right_ankle"]  # the rear foot of solve_posture
    cols, qc = [r.idx_v[n] for n in names], [r.idx_q[n] for n in names]
    k = [list(r.actuated_v).index(c) for c in cols]
    A = np.asarray(w.params.a_brake_support_radps2)

    def worst(Dx):
        L2 = 0.5 * cyc.L_c
        q = r.solve_posture(PostureTargets(step_length_m=Dx + L2, com_height_m=plant.walker.h,
                                           com_x_m=0.5 * (Dx - L2)))
        pin.computeCentroidalMap(m, data, q)
        rows = [r.frame_jacobian_planar(q, "right_sole"),
                pin.jacobianCenterOfMass(m, data, q)[[0, 2]], data.Ag[4:5]]
        for n in ("left_hip", "left_knee", "left_ankle"):
            e = np.zeros((1, m.nv))
            e[0, r.idx_v[n]] = 1.0
            rows.append(e)
        rhs = np.zeros(m.nv)
        rhs[3] = xd
        v = np.linalg.lstsq(np.vstack(rows), rhs, rcond=None)[0][cols]
        room = np.where(v > 0, w.q_hi[k] - q[qc], q[qc] - w.q_lo[k])
        return max(np.max(v * v / (2 * A * np.maximum(room, 1e-300))),
                   np.max(np.abs(v) / w.v_max[k]))

    assert worst(D1) <= 1.0 + 1e-9
    assert worst(D1 + 1e-4) > 1.0
