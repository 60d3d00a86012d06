"""Every script in ``scripts/`` documents itself (``--help``) and runs from a fresh shell."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
NAMES = ("walk", "push_recovery", "compare_models", "thesis_figures", "push_campaign")


def _run(name: str, *args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPTS / f"{name}.py"), *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("name", NAMES)
def test_script_help(name):
    r = _run(name, "--help")
    assert r.returncode == 0, r.stderr
    assert "usage:" in r.stdout and "--out" in r.stdout


def test_push_recovery_bad_plant_is_one_line_exit_2(tmp_path):
    r = _run("push_recovery", "--plant", "nope", "--out", str(tmp_path / "x"))
    assert r.returncode == 2
    assert "swm, cwm, torso, robot" in r.stderr and r.stderr.count("\n") == 1


def test_compare_models_writes_figure_and_table(tmp_path):
    r = _run("compare_models", "--steps", "4", "--out", str(tmp_path / "c"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "c" / "compare_phase_plane.png").is_file()
    rows = json.loads((tmp_path / "c" / "compare.json").read_text())
    assert [row["i"] for row in rows] == [1, 2, 3, 4]
    assert rows[0]["cwm"]["dp"] == pytest.approx(0.0, abs=1e-9)  # same start


def test_bench_instructions_documents_itself_and_refuses_bad_input():
    r = _run("bench_instructions", "--help")
    assert r.returncode == 0, r.stderr
    assert "usage:" in r.stdout and "--walk" in r.stdout and "callgrind" in r.stdout
    r = _run("bench_instructions", "--steps", "1")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "[2, 40]" in r.stderr


def test_bench_instructions_walks_count_the_same_ticks_with_and_without_signals():
    """The walk the benchmark runs under valgrind (its ``--child`` mode): logging the signals
    does not change the walk, so both S2 walks take the same ticks (2 steps of ~0.4 s at
    1 kHz, with the double support: 800 or so)."""
    a, b = (_run("bench_instructions", "--child", w, "2") for w in ("s2", "s2-nosignals"))
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    ticks = int(a.stdout.split()[-1])
    assert ticks == int(b.stdout.split()[-1])
    assert 600 <= ticks <= 1000
