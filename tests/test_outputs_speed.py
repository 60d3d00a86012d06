"""The main command's speed paths, checked for what they must not change.

* The walk's modules load neither matplotlib nor scipy.special (figures load matplotlib in
  their workers; the (2-27) bound, the only scipy.special user, on its first call).
* Figures drawn in :class:`~pinwalk.studies.runner.FigureWorkers` are the figures drawn in the
  main process, byte for byte (the same code on the same data; Agg is deterministic).
* ``pinwalk walk --profile`` reports every part, none counted twice.
* The replay's quaternions (Shepperd's method in floats) are Meshcat's (an eigendecomposition)
  to a few ulp; ``log.npz`` is stored, not deflated, and reads back exactly.
"""

import subprocess
import sys
import zipfile
from pathlib import Path

import meshcat.transformations as tf
import numpy as np

from pinwalk.cli import main
from pinwalk.studies.runner import FigureWorkers, WalkSpec, run, write_run

ROOT = Path(__file__).resolve().parent.parent


def test_walk_modules_load_no_matplotlib_nor_scipy_special():
    code = ("import sys; import pinwalk.cli, pinwalk.studies.runner, pinwalk.plants.robot, "
            "pinwalk.stabilizers.optimal; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib' "
            "or m.startswith('scipy.special')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout
    assert out.strip() == "[]"


def test_figures_in_workers_equal_figures_drawn_here(tmp_path):
    wr = run(WalkSpec(plant="torso", stabilizer="s4", steps=3, push_ratio=1.0, push_step=2),
             progress=False)
    here = write_run(wr, tmp_path / "here", replay=False)
    with FigureWorkers(2) as fw:
        assert fw.pool is not None
        there = write_run(wr, tmp_path / "there", replay=False, workers=fw)
    assert list(here) == list(there)  # the same files, in the same order
    pngs = [k for k, v in here.items() if v.endswith(".png")]
    assert len(pngs) >= 3
    for k in pngs:
        assert Path(here[k]).read_bytes() == Path(there[k]).read_bytes(), k


def test_shared_drawing_hands_back_every_figure_and_its_error(tmp_path):
    """The helper and its fork take the figures from one queue: every figure is drawn once
    (by one of the two processes), and a figure that raises comes back as its exception."""
    from pinwalk.studies.runner import _draw_shared

    wr = run(WalkSpec(plant="torso", stabilizer="s4", steps=3), progress=False)
    tasks = [("phase_plane", wr.result, ("t",), str(tmp_path / "a.png")),
             ("no_such_figure", wr.result, (), str(tmp_path / "b.png")),
             ("discrete", wr.result, (wr.stabilizer.limits,), str(tmp_path / "c.png"))]
    out = _draw_shared(tasks, 2)
    assert set(out) == {"phase_plane", "no_such_figure", "discrete"}
    assert out["phase_plane"] == tasks[0][3] and out["discrete"] == tasks[2][3]
    assert isinstance(out["no_such_figure"], KeyError)
    assert not (tmp_path / "b.png").exists()


def test_auto_figure_workers_leave_a_busy_machine_alone(monkeypatch):
    from pinwalk.studies import runner

    monkeypatch.setattr(runner.os, "sched_getaffinity", lambda pid: {0, 1})
    for load, n in ((0.1, 2), (0.6, 1), (1.2, 1), (1.6, 0), (9.0, 0)):
        monkeypatch.setattr(runner.os, "getloadavg", lambda load=load: (load, load, load))
        assert runner.auto_figure_workers() == n, load


def test_walk_profile_reports_every_part(tmp_path, capsys):
    rc = main(["walk", "--plant", "torso", "--stabilizer", "s4", "--steps", "3",
               "--out", str(tmp_path / "r"), "--profile"])
    assert rc == 0
    line = [s for s in capsys.readouterr().err.splitlines() if s.startswith("profile")]
    assert len(line) == 1
    parts = dict(p.rsplit(" ", 2)[:2] for p in line[0].split(" | ", 1)[1].split(" · "))
    vals = {k: float(v) for k, v in parts.items()}
    assert set(vals) == {"startup", "imports", "parser", "setup", "walk", "outputs", "other",
                         "total", "cpu"}
    assert all(v >= 0.0 for k, v in vals.items() if k != "other")
    # no part counted twice: what the parts leave of the total (other: the table and the
    # messages) is not negative, up to the 0.01 s resolution of the process start (/proc)
    # and the 2-decimal rounding
    assert vals["other"] >= -0.03
    assert vals["walk"] + vals["outputs"] <= vals["total"]


def test_replay_quaternions_are_meshcats():
    """``viewer._js_list`` against ``meshcat.transformations.quaternion_from_matrix`` on
    planar rotations (the robot's), random ones, and each branch of Shepperd's method (trace
    ≤ 0: rotations by ~π about each axis). Both are normalised and take w ≥ 0; a rotation
    matrix from Pinocchio is orthonormal to ~1e-16, so they agree to a few ulp: 1e-14."""
    from pinwalk.output.viewer import _js_list

    rng = np.random.default_rng(7)
    mats = [tf.rotation_matrix(a, [0.0, 1.0, 0.0]) for a in rng.uniform(-np.pi, np.pi, 200)]
    mats += [tf.random_rotation_matrix(rng.random(3)) for _ in range(300)]
    mats += [tf.rotation_matrix(np.pi - 1e-3 * rng.random(), axis + 0.1 * rng.normal(size=3))
             for axis in np.eye(3) for _ in range(50)]
    mats.append(np.eye(4))
    for T in mats:
        T = T.copy()
        T[:3, 3] = rng.normal(size=3)
        q = tf.quaternion_from_matrix(T)
        pos, quat = _js_list(T)
        assert pos == T[:3, 3].tolist()
        assert quat[3] >= 0.0
        np.testing.assert_allclose(quat, [q[1], q[2], q[3], q[0]], rtol=0, atol=1e-14)


def test_log_npz_is_stored_and_exact(tmp_path):
    from pinwalk.signals import SignalStore, load_log, write_npz

    rng = np.random.default_rng(3)
    rows = [(float(k), k, rng.normal(size=9), bool(k % 2)) for k in range(50)]
    for sink in (None, tmp_path / "sink"):
        store = SignalStore(sink, block_ticks=16)
        store.start(("t", "step", "robot_q", "push"))
        for r in rows:
            store.append(r)
        sig = store.finish()
        path = write_npz(tmp_path / f"log_{sink is None}.npz", sig)
        with zipfile.ZipFile(path) as zf:
            assert {i.compress_type for i in zf.infolist()} == {zipfile.ZIP_STORED}
        back = load_log(path)
        assert back["robot_q"].dtype == np.float64
        np.testing.assert_array_equal(back["robot_q"], np.array([r[2] for r in rows]))
        np.testing.assert_array_equal(back["step"], np.arange(50))
        np.testing.assert_array_equal(back["push"], np.arange(50) % 2 == 1)


def test_python_mode_solves_load_scipys_lapack_without_scipy_linalg():
    """The simulator's Python mode solves (the NumPy path, the compiled path's Gauss-Seidel
    fallback) use ``scipy.linalg._flapack`` loaded on its own: the same function objects as
    ``scipy.linalg.lapack``'s, without importing the ``scipy.linalg`` package (0.2–0.44 s)."""
    code = ("import sys; from pinwalk.multibody import simulator as S; m = S._lapack(); "
            "print(sorted(k for k in sys.modules if k.startswith('scipy.linalg'))); "
            "from scipy.linalg import lapack; print(lapack.dposv is m.dposv, "
            "lapack.dgesv is m.dgesv)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout.splitlines()
    assert out == ["['scipy.linalg._flapack']", "True True"]
