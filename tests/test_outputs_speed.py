"""The main command's speed paths, checked for what they must not change.

* The walk's modules load neither matplotlib nor scipy.special (figures load matplotlib in
  their workers; the (2-27) bound, the only scipy.special user, on its first call).
* Figures drawn in :class:`~pinwalk.studies.runner.FigureWorkers` are the figures drawn in the
  main process, byte for byte (the same code on the same data; Agg is deterministic).
* ``pinwalk walk --profile`` reports every part, none counted twice.
"""

import subprocess
import sys
from pathlib import Path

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
