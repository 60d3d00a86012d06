"""Files a run leaves behind: JSON encoding, atomic writes, output directories.

Shared by the command line (:mod:`pinwalk.cli`), the studies (:mod:`pinwalk.studies`) and the
scripts, so that every output of the project is encoded and written the same way:

* JSON: NumPy scalars and arrays become numbers and lists; non-finite floats (not valid JSON)
  become ``null`` (:func:`jsonable`, :func:`print_json`);
* a file is written under a temporary name and renamed, so a file present is complete
  (:func:`atomic_bytes`, :func:`write_json`);
* an output directory that exists and is not empty is refused unless ``force``, and one that
  is a file, cannot be created or cannot be written is refused before any computation
  (:func:`ensure_out_dir`, :class:`~pinwalk.errors.CliError`, one line naming the path);
* a run directory of a default name is *claimed*: created with an exclusive ``mkdir`` of the
  first free name ``base``, ``base-2``, ``base-3``, … so two runs started together never share
  one (:func:`claim_run_dir`); while it is being written it holds a marker file
  :data:`INCOMPLETE_MARKER`, removed after its last file (``summary.json``) is written
  (:func:`mark_incomplete`, :func:`mark_complete`) — a directory without ``summary.json`` or
  with the marker is the partial output of an interrupted run.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from pinwalk.errors import CliError

__all__ = ["INCOMPLETE_MARKER", "atomic_bytes", "atomic_write", "check_out_file", "claim_run_dir",
           "clean", "ensure_out_dir", "json_default", "jsonable", "mark_complete",
           "mark_incomplete", "print_json", "probe_writable", "write_json"]

#: file present in a run directory while it is being written (removed when it is complete)
INCOMPLETE_MARKER = "INCOMPLETE"
#: highest suffix tried by :func:`claim_run_dir` (``base-2`` … ``base-N``)
MAX_RUN_SUFFIX = 100_000


def json_default(o):
    """``json.dumps`` hook: NumPy scalars and arrays as Python numbers and lists."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def clean(o):
    """Replace non-finite floats (not valid JSON) by None, recursively."""
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [clean(v) for v in o]
    return o


def jsonable(o):
    """``o`` as plain JSON values (NumPy converted, non-finite floats as None)."""
    return clean(json.loads(json.dumps(o, default=json_default)))


def print_json(obj, stream=None) -> None:
    """Print ``obj`` as indented JSON (the only output of a ``--json`` command)."""
    stream = sys.stdout if stream is None else stream
    json.dump(jsonable(obj), stream, indent=2, allow_nan=False)
    stream.write("\n")


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` on a fresh temporary file beside ``path``, then rename it to
    ``path``; on any failure the temporary file is removed (nothing half-written stays)."""
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def atomic_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def write_json(path: Path, obj) -> Path:
    """Write ``obj`` as indented JSON to ``path``, atomically."""
    return atomic_bytes(path, (json.dumps(jsonable(obj), indent=2) + "\n").encode())


def _why(e: OSError) -> str:
    return e.strerror or type(e).__name__


def probe_writable(p: Path, option: str = "--out") -> None:
    """Raise CliError unless a file can be created in the directory ``p`` (it is removed)."""
    try:
        fd, name = tempfile.mkstemp(prefix=".write-probe-", dir=p)
        os.close(fd)
        os.unlink(name)
    except OSError as e:
        raise CliError(f"{option} {p} is not writable ({_why(e)}); give a writable "
                       "directory") from None


def _make_dirs(p: Path, option: str) -> None:
    """``mkdir -p p`` with every failure as one CliError line naming the path."""
    for parent in (p, *p.parents):
        if parent.exists() and not parent.is_dir():
            raise CliError(f"{option} {p}: {parent} is a file, not a directory; give a "
                           "directory path")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CliError(f"{option} {p} cannot be created ({_why(e)}); give a writable "
                       "directory") from None


def ensure_out_dir(path: str | Path | None, force: bool = False,
                   option: str = "--out") -> Path | None:
    """Create the directory ``path`` and check that it can be written; refuse (CliError, one
    line naming ``option`` and the path) a file, an uncreatable or unwritable directory, and
    an existing non-empty one unless ``force``. None stays None (no output asked for)."""
    if path is None:
        return None
    p = Path(path)
    if p.is_dir() and any(p.iterdir()) and not force:
        raise CliError(f"output directory {p} exists and is not empty; use --force to "
                       "overwrite it")
    _make_dirs(p, option)
    probe_writable(p, option)
    return p


def claim_run_dir(base: str | Path, option: str = "--out") -> Path:
    """Create and return the first free directory of ``base``, ``base-2``, ``base-3``, …

    Each name is tried with an exclusive ``mkdir`` (atomic: of two processes trying the same
    name, exactly one gets it), so concurrent runs never share a directory; an existing
    directory, even empty, is never reused. The directory is probed for writability.
    """
    base = Path(base)
    _make_dirs(base.parent, option)
    for n in range(1, MAX_RUN_SUFFIX + 1):
        cand = base if n == 1 else base.with_name(f"{base.name}-{n}")
        try:
            cand.mkdir()
        except FileExistsError:
            continue
        except OSError as e:
            raise CliError(f"{option} {cand} cannot be created ({_why(e)}); give a writable "
                           "directory") from None
        probe_writable(cand, option)
        return cand
    raise CliError(f"{option}: {base} and {base}-2 … -{MAX_RUN_SUFFIX} are all taken; give "
                   "--out or remove old runs")


def mark_incomplete(out: Path, what: str) -> Path:
    """Put the :data:`INCOMPLETE_MARKER` file into ``out`` (``what`` says what writes it)."""
    return atomic_bytes(out / INCOMPLETE_MARKER, (
        f"{what} (pid {os.getpid()}) is writing this directory; if that process is gone, it "
        "was interrupted and the files here are partial. The marker is removed after the "
        "last file (summary.json) is written.\n").encode())


def mark_complete(out: Path) -> None:
    """Remove the :data:`INCOMPLETE_MARKER` of ``out`` (after its last file is written)."""
    (out / INCOMPLETE_MARKER).unlink(missing_ok=True)


def check_out_file(path: str | Path, option: str = "--out") -> Path:
    """Check before any computation that the file ``path`` can be written: not a directory,
    its directory creatable and writable (CliError naming ``option`` and the path)."""
    p = Path(path)
    if p.is_dir():
        raise CliError(f"{option} {p} is a directory; give a file name (e.g. {p / 'out.png'})")
    _make_dirs(p.parent, option)
    probe_writable(p.parent, option)
    return p
