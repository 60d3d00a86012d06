"""Push-recovery sweeps: vectorised laws = scalar laws, vector engine = gait.walk, maps are
physically possible (capturability), resumable results, input validation."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pinwalk.cli import build_parser
from pinwalk.errors import ParameterError
from pinwalk.gait import walk
from pinwalk.lipm.capturability import capturable_impulse_range
from pinwalk.stabilizers import make_stabilizer
from pinwalk.studies.cluster import ClusterSpec
from pinwalk.studies.sweep import (
    VECTOR_STABILIZERS,
    Grid,
    SweepConfig,
    decide_batch,
    map_codes,
    prepush_icp,
    run_sweep,
    simulate_swm_batch,
    sweep,
)

RNG = np.random.default_rng(3)


def _states(n=3000):
    q = np.concatenate([RNG.normal(0.2, 0.3, n), RNG.uniform(-1.5, 1.5, n),
                        [0.0, 1e-12, -1e-12, 0.2001582527599372, 0.5, -0.37]])
    p = RNG.normal(-0.7, 0.3, q.size)
    return p, q


LAWS = [("s1", {}), ("s1", {"gain_mode": "adaptive"}), ("s2", {}), ("s2", {"k": 3.0}),
        ("s2", {"enforce_L_max": False}), ("s3", {}), ("s3", {"k": 2.8}), ("s4", {}),
        ("s4", {"split": "time_first"}), ("s4", {"enforce_L_max": False}),
        ("capture_point", {}), ("capture_point", {"offset": 0.0})]


@pytest.mark.parametrize("name,kw", LAWS)
def test_vectorised_laws_equal_scalar_decide(name, kw):
    """Each class's ``decide_batch`` (and S1's ``step_gain_batch``) equals its ``decide``."""
    stab = make_stabilizer(name, **kw)
    p, q = _states()
    L, T = stab.decide_batch(p, q, 0.2)
    k = stab.step_gain_batch(q) if name == "s1" else None
    for j in range(q.size):
        d = stab.decide(float(p[j]), float(q[j]), 0.2)
        assert abs(d.L - L[j]) <= 1e-12 and abs(d.T - T[j]) <= 1e-12, (q[j], d, L[j], T[j])
        if k is not None:
            assert abs(d.gains["k"] - k[j]) <= 1e-12


def test_sweep_dispatches_to_each_stabilizers_decide_batch():
    """The vector engine's stabilizers are exactly those carrying a ``decide_batch``; the
    sweep's dispatcher only forwards to it and refuses the others."""
    from pinwalk.stabilizers import STABILIZERS

    assert set(VECTOR_STABILIZERS) == {n for n, c in STABILIZERS.items()
                                       if hasattr(c, "decide_batch")}
    rng = np.random.default_rng(5)                  # not RNG: keep the other tests' draws
    p, q = rng.normal(-0.7, 0.3, 50), np.append(rng.uniform(-1.5, 1.5, 49), 0.0)
    for name in VECTOR_STABILIZERS:
        stab = make_stabilizer(name)
        for got, want in zip(decide_batch(stab, p, q, 0.2), stab.decide_batch(p, q, 0.2),
                             strict=True):
            assert np.array_equal(got, want)
    with pytest.raises(ParameterError, match="no vectorised law"):
        decide_batch(make_stabilizer("optimal"), p, q)


@pytest.mark.parametrize("name", VECTOR_STABILIZERS)
def test_vector_engine_agrees_with_walk(name):
    cfg = SweepConfig(stabilizer=name, grid=Grid(-60, 60, 61, 0.0, 0.38, 39), n_steps=9,
                      push_step=3)
    J, t0 = cfg.grid.cases()
    t0 = t0 + RNG.uniform(0, 1e-3, t0.size) * (RNG.random(t0.size) < 0.5)  # off the tick grid
    r = simulate_swm_batch(cfg, J, t0)
    plant, stab, init = cfg.make_plant(), cfg.make_stabilizer(), cfg.initial_state()
    # a random subset, plus cases next to the recovered / not-recovered border
    border = np.flatnonzero(np.diff(r["recovered"].reshape(61, 39).astype(int), axis=0).ravel())
    pick = np.concatenate([RNG.choice(J.size, 10, replace=False),
                           RNG.choice(border, min(6, border.size), replace=False)])
    for i in pick:
        res = walk(plant, stab, init, cfg.n_steps, cfg.push(J[i], t0[i]), record_signals=False)
        assert res.recovered == r["recovered"][i], (J[i], t0[i])
        assert res.fell == r["fell"][i], (J[i], t0[i], res.fall_reason)


@pytest.mark.parametrize("name", VECTOR_STABILIZERS)
def test_no_map_recovers_beyond_infinite_step_capturability(name):
    cfg = SweepConfig(stabilizer=name, grid=Grid(-150, 150, 151, 0.0, 0.35, 36), n_steps=12,
                      push_step=4)
    J, t0 = cfg.grid.cases()
    r = simulate_swm_batch(cfg, J, t0)
    stab = cfg.make_stabilizer()
    q, a = prepush_icp(cfg, t0)
    lim = stab.limits
    rf, rb = (lim.dz_max, -lim.dz_min) if stab.uses_cop else (0.0, 0.0)
    lo, hi = capturable_impulse_range(q, a, math.inf, stab.omega, 50.0, cfg.duration_s,
                                      lim.L_max, lim.V_max, lim.T_0, rf, rb)
    full = r["applied"] > 1 - 1e-9
    outside = full & ((J < lo - 1e-9) | (J > hi + 1e-9))
    assert outside.sum() > 100
    assert not r["recovered"][outside].any()
    assert r["recovered"][full & (np.abs(J) <= 2)].all()        # small pushes are recovered


def test_prepush_icp_on_the_cycle():
    cfg = SweepConfig(stabilizer="s2", n_steps=5, push_step=2)
    s = cfg.make_stabilizer()
    q, a = prepush_icp(cfg, np.array([0.0, 0.1, 0.2]))
    assert np.allclose(q, s.q_c * np.exp(s.omega * a), atol=1e-9)


# -- resumable results ------------------------------------------------------------------------
def test_resume_skips_finished_cases_and_refuses_other_parameters(tmp_path):
    cfg = SweepConfig(stabilizer="s3", grid=Grid(-20, 20, 5, 0.0, 0.3, 4), n_steps=6,
                      push_step=2)
    a = run_sweep(cfg, tmp_path, limit=7, progress=False)          # "interrupted" after 7
    assert a["n_computed"] == 7 and not a["complete"]
    b = run_sweep(cfg, tmp_path, progress=False)
    assert b["n_stored"] == 7 and b["n_computed"] == 13 and b["complete"]
    c = run_sweep(cfg, tmp_path, progress=False)
    assert c["n_computed"] == 0
    full = simulate_swm_batch(cfg, *cfg.grid.cases())["recovered"].reshape(5, 4)
    assert np.array_equal(c["recovered"] == 1, full)
    lines = (tmp_path / "swm__s3.jsonl").read_text().splitlines()
    assert len(lines) == 21 and "header" in json.loads(lines[0])
    before = (tmp_path / "swm__s3.jsonl").read_bytes()
    other = SweepConfig(stabilizer="s3", grid=Grid(-20, 20, 6, 0.0, 0.3, 4), n_steps=6,
                        push_step=2)
    with pytest.raises(ParameterError, match="different parameters.*grid"):
        run_sweep(other, tmp_path, progress=False)
    assert (tmp_path / "swm__s3.jsonl").read_bytes() == before
    d = run_sweep(other, tmp_path, progress=False, force=True)
    assert d["n_computed"] == 24


SERIAL = ClusterSpec(in_process=True)


def test_walk_engine_resumes_on_the_torso(tmp_path):
    cfg = SweepConfig(plant="torso", stabilizer="s4", grid=Grid(-10, 10, 2, 0.1, 0.2, 2),
                      n_steps=3, push_step=1)
    assert cfg.resolved_engine == "walk"
    a = run_sweep(cfg, tmp_path, cluster=SERIAL, limit=3, progress=False)
    assert a["n_computed"] == 3 and a["engine"] == "serial"
    b = run_sweep(cfg, tmp_path, cluster=SERIAL, progress=False)
    assert b["n_computed"] == 1 and b["n_stored"] == 3 and b["complete"]
    assert np.isin(b["recovered"], [0.0, 1.0]).all()
    c = run_sweep(cfg, tmp_path, progress=False)     # nothing left: no cluster is started
    assert c["n_computed"] == 0 and c["run"] is None


def test_walk_engine_on_swm_matches_vector_engine(tmp_path):
    grid = Grid(-30, 30, 4, 0.05, 0.3, 2)
    kw = dict(stabilizer="s2", grid=grid, n_steps=6, push_step=2)
    v = run_sweep(SweepConfig(**kw), tmp_path / "v", progress=False)
    w = run_sweep(SweepConfig(engine="walk", **kw), tmp_path / "w", cluster=SERIAL,
                  progress=False)
    assert np.array_equal(v["recovered"], w["recovered"])


def test_map_codes_categories():
    # a numerical failure is not a fall (fell 0); a push cut short by a fall or a failure
    # shows the fall or the failure, not "not applied"
    rec = np.array([[1.0, 0.0, 0.0, np.nan], [1.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    fell = np.array([[0.0, 0.0, 1.0, np.nan], [0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    app = np.array([[1.0, 1.0, 1.0, np.nan], [0.4, 1.0, 1.0, 1.0], [0.5, 0.5, 1.0, 1.0]])
    num = np.array([[0.0, 0.0, 0.0, np.nan], [0.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 0.0]])
    run = {"recovered": rec, "fell": fell, "applied": app}
    assert map_codes(run) == ["RNF?", "-FRN", "F-NN"]
    assert map_codes({**run, "numerical": num}) == ["RNF?", "-FRX", "FXNN"]


def test_sweep_writes_maps_and_summary(tmp_path):
    table = sweep("swm", ["s1", "s4"], tmp_path, grid=Grid(-60, 60, 13, 0.0, 0.35, 8),
                  progress=False, n_steps=8, push_step=3)
    assert set(table) == {"swm/s1", "swm/s4"}
    assert (tmp_path / "swm__s1.png").stat().st_size > 0
    assert (tmp_path / "swm__maps.png").stat().st_size > 0     # both maps in one figure
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["swm/s4"]["max_forward_Ns"] >= 0 and s["swm/s4"]["cases_per_s"] > 0
    assert "inf" in s["swm/s4"]["capturable_Ns"]
    m = s["swm/s4"]["map"]
    assert len(m["rows"]) == 13 and {len(r) for r in m["rows"]} == {8}
    assert set("".join(m["rows"])) <= set("RNF-") and m["rows"][6].count("R") >= 1  # J = 0


# -- validation -------------------------------------------------------------------------------
@pytest.mark.parametrize("text", ["", "1:0:5,0:0.3:4", "-1:1:0,0:0.3:4", "-1:1:5,0.3:0.1:4",
                                  "-1:1:5", "a:1:5,0:1:2", "-1:1:2.5,0:1:2", "-1:1:5,-1:0.3:4",
                                  "1:1:3,0:0.3:4"])
def test_bad_grid_raises(text):
    with pytest.raises(ParameterError):
        Grid.parse(text)


def test_grid_parse_roundtrip():
    g = Grid.parse("-10:20:4,0:0.3:7")
    assert g == Grid(-10, 20, 4, 0, 0.3, 7) and Grid.parse(str(g)) == g


def test_bad_config_raises():
    with pytest.raises(ParameterError, match="available"):
        SweepConfig(stabilizer="nope")
    with pytest.raises(ParameterError, match="available"):
        SweepConfig(plant="moon")
    with pytest.raises(ParameterError, match="push step"):
        SweepConfig(n_steps=5, push_step=5)
    with pytest.raises(ParameterError, match="vector"):
        SweepConfig(stabilizer="optimal", engine="vector")


def _cli(argv):
    args = build_parser().parse_args(["sweep", *argv])
    return args.func(args)


def test_cli(tmp_path, capsys):
    assert _cli(["--stabilizer", "s2,capture_point", "--grid=-20:20:5,0:0.3:3", "--steps",
                 "6", "--push-step", "2", "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["swm/s2"]["max_forward_Ns"] == out["swm/capture_point"]["max_forward_Ns"]
    with pytest.raises(ParameterError, match="available"):
        _cli(["--stabilizer", "s9", "--out", str(tmp_path)])
    with pytest.raises(ParameterError, match="empty or inverted"):
        _cli(["--grid=5:-5:3,0:0.3:3", "--out", str(tmp_path)])
    with pytest.raises(ParameterError, match="different parameters"):
        _cli(["--stabilizer", "s2", "--grid=-20:20:5,0:0.3:4", "--steps", "6",
              "--push-step", "2", "--out", str(tmp_path)])


@pytest.mark.parametrize("name", ["s1", "s2", "s3", "s4"])
def test_vector_engine_carries_the_push_across_the_touchdown(name):
    """Pushes that start late in the push step run on into the next one (the pulse is 0.05 s
    of time): the vectorised engine gives walk()'s verdicts on them, and every case receives
    its whole impulse (applied = 1)."""
    cfg = SweepConfig(stabilizer=name, grid=Grid(-40, 40, 9, 0.18, 0.42, 7), n_steps=10,
                      push_step=3)
    J, t0 = cfg.grid.cases()
    t0 = t0 + 3.7e-4                                   # off the tick grid
    r = simulate_swm_batch(cfg, J, t0)
    assert np.all(r["applied"][~r["fell"]] == pytest.approx(1.0, abs=1e-9))
    plant, stab, init = cfg.make_plant(), cfg.make_stabilizer(), cfg.initial_state()
    T3 = walk(plant, stab, init, 3, record_signals=False).steps[2].T
    crossing = np.flatnonzero(t0 + cfg.duration_s > T3)
    assert crossing.size >= 9
    for i in np.concatenate([crossing[::3], RNG.choice(J.size, 6, replace=False)]):
        res = walk(plant, stab, init, cfg.n_steps, cfg.push(J[i], t0[i]), record_signals=False)
        assert res.recovered == r["recovered"][i], (J[i], t0[i])
        assert res.fell == r["fell"][i], (J[i], t0[i])
        if not res.fell:
            assert res.delivered_impulse_Ns[0] == pytest.approx(J[i], rel=1e-12, abs=1e-12)


def test_walk_engine_counts_fallback_and_degenerate_plans(tmp_path):
    """The walk engine stores, per case, the optimal controller's safe-fallback steps and its
    degenerate plans (executed: 0 — the loop refuses them), and the summary adds them up."""
    from pinwalk.studies.sweep import summarize

    cfg = SweepConfig(stabilizer="optimal", grid=Grid(0, 60, 3, 0.1, 0.1, 1), n_steps=9,
                      push_step=3, engine="walk")
    run = run_sweep(cfg, tmp_path, cluster=SERIAL, progress=False)
    s = summarize(run, cfg.grid)
    assert s["degenerate_plans"] == 0
    assert s["optimal_fallbacks"] is not None and s["degenerate_plans_refused"] is not None
    rows = [json.loads(x) for x in (tmp_path / "swm__optimal.jsonl").read_text().splitlines()[1:]]
    assert all({"optimal_fallbacks", "degenerate_plans"} <= set(r) for r in rows)


def test_controller_overrides_of_a_robot_sweep(monkeypatch):
    """``sweep --wbc-param / --plant-param``: the robot's walks are built with them over its
    description's, the results are stored apart from the default ones (their own tag, the
    overrides in the header; a default sweep's header and tag are those of before), and a
    point-mass sweep refuses them."""
    pytest.importorskip("pinocchio")
    import pinwalk.studies.sweep as sweep_module

    base = SweepConfig(plant="robot", stabilizer="s2", n_steps=3, push_step=1)
    cfg = SweepConfig(plant="robot", stabilizer="s2", n_steps=3, push_step=1,
                      wbc_overrides={"w_torso": 3.0}, plant_overrides={"kd_angular": 10.0})
    assert base.tag == "robot-armature" and "wbc_overrides" not in base.header()
    assert cfg.tag.startswith("robot-armature-params") and cfg.tag != base.tag
    assert cfg.header()["wbc_overrides"] == {"w_torso": 3.0}
    seen = {}

    def walked(plant, *args, **kwargs):
        seen["w_torso"], seen["kd_angular"] = plant.wbc.params.w_torso, plant.params.kd_angular
        raise StopIteration

    monkeypatch.setattr(sweep_module, "walk", walked)
    with pytest.raises(StopIteration):
        sweep_module.walk_cases(cfg, [(0, 10.0, 0.1)])
    assert seen == {"w_torso": 3.0, "kd_angular": 10.0}
    with pytest.raises(ParameterError, match="needs --plant robot"):
        SweepConfig(plant="torso", wbc_overrides={"w_torso": 3.0})
    args = build_parser().parse_args(["sweep", "--plant", "robot", "--wbc-param", "w_torso=3"])
    assert sweep_module._controller_overrides(args) == {"wbc_overrides": {"w_torso": 3.0},
                                                        "plant_overrides": None}
