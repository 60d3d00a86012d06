"""Fixtures shared by several test modules, and the guard that the suite leaves the checkout
as it found it (tests write into ``tmp_path`` or an ``--out`` there, never into the tree)."""

import os
from pathlib import Path

import pytest

from pinwalk.studies.recording import RecordedWalk, record_robot_walk

ROOT = Path(__file__).resolve().parents[1]
#: what a build or an interpreter leaves in a checkout (not outputs of the tests)
_SKIP_DIRS = {".git", "__pycache__", ".pytest_cache", ".ruff_cache", ".hypothesis", "build"}
_SKIP_SUFFIXES = (".so", ".pyc", ".egg-info")


def checkout_files(root: Path = ROOT) -> dict[str, tuple[int, int]]:
    """{relative path: (size, mtime_ns)} of every file of the checkout, less build and cache
    files (and any ``.venv*``)."""
    out = {}
    for d, dirs, files in os.walk(root):
        dirs[:] = [x for x in dirs if x not in _SKIP_DIRS and not x.startswith(".venv")
                   and not x.endswith(_SKIP_SUFFIXES)]
        for f in files:
            if f.endswith(_SKIP_SUFFIXES):
                continue
            p = Path(d, f)
            try:
                st = p.lstat()
            except FileNotFoundError:  # pragma: no cover - removed while walking
                continue
            out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


@pytest.fixture(scope="session", autouse=True)
def checkout_unchanged():
    """Fails the session (an error at teardown naming the files) if any test created,
    changed or removed a file of the checkout."""
    before = checkout_files()
    yield
    after = checkout_files()
    changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
    assert not changed, ("the test suite wrote into the checkout (use tmp_path or --out): "
                         + ", ".join(changed[:20]))


@pytest.fixture(scope="session")
def recorded_walk() -> RecordedWalk:
    """A 4-step robot walk (S2 from the cycle) with every controller and simulator input."""
    rec = record_robot_walk(4)
    assert not rec.result.fell and len(rec.sim_inputs) > 1000
    return rec
