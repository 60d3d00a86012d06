"""The public API as users meet it: the README's API example runs as written (and stays within
12 lines), the scripts import only public names, and the progress bar behaves off a terminal."""

from __future__ import annotations

import ast
import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from markers import needs_erd

import pinwalk
from pinwalk.progress import Progress

ROOT = Path(__file__).resolve().parents[1]


def _api_blocks() -> list[str]:
    """The ```python blocks of the README's "API" section, in order."""
    readme = (ROOT / "README.md").read_text()
    section = readme.split("\n## API", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, re.S)


def _run(code: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True,
                          text=True, timeout=900, env=env)


def test_readme_api_example_runs_as_written(tmp_path):
    code = _api_blocks()[0]
    lines = [ln for ln in code.splitlines() if ln.strip()]
    assert len(lines) <= 12, f"the README's API example has {len(lines)} lines (goal: <= 12)"
    assert "pinwalk.Push(" in code and "StepLengthTime(" in code  # custom push and gain
    r = _run(code, tmp_path)
    assert r.returncode == 0, r.stderr
    out = [ln for ln in r.stdout.splitlines() if ln.startswith("k=")]
    assert len(out) == 2, r.stdout  # one line per gain
    run = tmp_path / "runs" / "api-example"
    for name in ("summary.json", "log.npz", "contact_forces.png", "replay.html"):
        assert (run / name).is_file(), name


@pytest.mark.slow
@needs_erd
def test_readme_api_section_runs_as_written(tmp_path):
    """Every block of the section in order (the later ones use the first one's names)."""
    blocks = _api_blocks()
    assert len(blocks) == 3
    r = _run("\n".join(blocks), tmp_path)
    assert r.returncode == 0, r.stderr


def test_scripts_import_only_the_public_api():
    bad = []
    for path in sorted((ROOT / "scripts").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("pinwalk"):
                if node.module != "pinwalk":
                    bad.append(f"{path.name}:{node.lineno}: from {node.module} import ...")
                bad += [f"{path.name}:{node.lineno}: {a.name} is not in pinwalk.__all__"
                        for a in node.names if a.name not in pinwalk.__all__]
            elif isinstance(node, ast.Import):
                bad += [f"{path.name}:{node.lineno}: import {a.name}" for a in node.names
                        if a.name.startswith("pinwalk.")]
    assert not bad, "scripts reaching past the public API:\n" + "\n".join(bad)


def test_progress_off_a_terminal_is_a_few_plain_lines():
    stream = io.StringIO()  # not a terminal
    with Progress(20, "walk", delay_s=0.0, stream=stream) as bar:
        for k in range(1, 21):
            bar.update(k)
    text = stream.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) == 4  # 25, 50, 75, 100 %
    assert lines[0].startswith("walk:  25%") and lines[-1].startswith("walk: 100%")


def test_progress_is_silent_for_short_runs_and_when_disabled():
    for kw in ({"delay_s": 60.0}, {"delay_s": 0.0, "enabled": False}):
        stream = io.StringIO()
        with Progress(10, "x", stream=stream, **kw) as bar:
            bar.update(10)
        assert stream.getvalue() == ""


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_on_a_terminal_is_a_tqdm_bar():
    stream = _Tty()
    with Progress(10, "walk", delay_s=0.0, stream=stream) as bar:
        for k in range(1, 11):
            bar.update(k)
    assert "\r" in stream.getvalue() and "10/10" in stream.getvalue()
