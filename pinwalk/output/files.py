"""Files a run leaves behind: JSON encoding, atomic writes, output directories.

Shared by the command line (:mod:`pinwalk.cli`), the studies (:mod:`pinwalk.studies`) and the
scripts, so that every output of the project is encoded and written the same way:

* JSON: NumPy scalars and arrays become numbers and lists; non-finite floats (not valid JSON)
  become ``null`` (:func:`jsonable`, :func:`print_json`);
* a file is written under a temporary name and renamed, so a file present is complete
  (:func:`atomic_bytes`, :func:`write_json`);
* an output directory that exists and is not empty is refused unless ``force``
  (:func:`ensure_out_dir`, :class:`~pinwalk.errors.CliError`).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from pinwalk.errors import CliError

__all__ = ["atomic_bytes", "clean", "ensure_out_dir", "json_default", "jsonable", "print_json",
           "write_json"]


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


def atomic_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(path)
    return path


def write_json(path: Path, obj) -> Path:
    """Write ``obj`` as indented JSON to ``path``, atomically."""
    return atomic_bytes(path, (json.dumps(jsonable(obj), indent=2) + "\n").encode())


def ensure_out_dir(path: str | Path | None, force: bool = False) -> Path | None:
    """Create the directory ``path``; refuse (CliError) an existing non-empty one unless
    ``force``. None stays None (no output asked for)."""
    if path is None:
        return None
    p = Path(path)
    if p.exists() and any(p.iterdir()) and not force:
        raise CliError(f"output directory {p} exists and is not empty; use --force to "
                       "overwrite it")
    p.mkdir(parents=True, exist_ok=True)
    return p
