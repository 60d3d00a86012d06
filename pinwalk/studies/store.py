"""The resumable results file of a sweep: JSON Lines, a header line then one line per case.

Line 1 is ``{"header": {...}}`` (the parameters that determine the results); every further
line is one case ``{"i": index, ...}``, appended and flushed as cases finish. A sweep that is
killed can leave its *last* line cut; a rerun with the same parameters resumes:

* a cut (unparseable, or unterminated) last line is removed from the file and the rerun says
  so on stderr (``repaired …: dropped a cut last line``), the case is computed again;
* any other unparseable line is dropped the same way (the file is rewritten without it, and
  said so) — appends are sequential, so only a damaged file has one;
* the header is written through a temporary file and a rename, so it is never cut by this
  code; a header line that cannot be read is reported as such — if no results follow it the
  file is started anew (nothing was lost), else the sweep refuses (use ``--force``).

:func:`open_results` returns the rows stored under the same header; :func:`append_rows`
appends rows.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path

from pinwalk.errors import ParameterError
from pinwalk.output.files import atomic_bytes

__all__ = ["append_rows", "open_results", "read_results"]


def _say(msg: str) -> None:
    print(msg, file=sys.stderr)


def _parse(line: bytes):
    try:
        return json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None


def read_results(path: Path, report: Callable[[str], None] = _say
                 ) -> tuple[dict | None, dict[int, dict], bool]:
    """(header, {case index: row}, header readable) of the results file ``path``; a cut last
    line or other unreadable row lines are removed from the file (and reported)."""
    path = Path(path)
    data = path.read_bytes()
    lines = data.split(b"\n")
    ends_cut = lines[-1] != b""          # no newline after the last line: its write was cut
    if not ends_cut:
        lines.pop()
    header_obj = _parse(lines[0]) if lines else None
    header = header_obj.get("header") if isinstance(header_obj, dict) else None
    header_ok = isinstance(header, dict) and not (ends_cut and len(lines) == 1)
    rows: dict[int, dict] = {}
    bad: list[int] = []
    for n, line in enumerate(lines[1:], start=2):
        obj = _parse(line) if not (ends_cut and n == len(lines)) else None
        if isinstance(obj, dict) and isinstance(obj.get("i"), int):
            rows[obj["i"]] = obj
        else:
            bad.append(n)
    if not header_ok:
        return None, rows, False
    if bad == [len(lines)]:              # the usual case: only the last line, cut
        keep = len(data) - len(lines[-1]) - (0 if ends_cut else 1)
        with open(path, "rb+") as f:
            f.truncate(keep)
        report(f"repaired {path}: dropped a cut last line (line {bad[0]}, "
               f"{len(data) - keep} bytes, from an interrupted write); its case is computed "
               "again")
    elif bad:
        good = [lines[0]] + [ln for n, ln in enumerate(lines[1:], start=2) if n not in bad]
        atomic_bytes(path, b"".join(ln + b"\n" for ln in good))
        report(f"repaired {path}: dropped {len(bad)} unreadable line(s) (line(s) "
               f"{', '.join(map(str, bad[:10]))}{' …' if len(bad) > 10 else ''}); their cases "
               "are computed again")
    return header, rows, True


def open_results(path: str | Path, header: dict, force: bool,
                 report: Callable[[str], None] = _say) -> dict[int, dict]:
    """Rows already stored in ``path`` under the same ``header``; a new file gets the header.

    A different header refuses (ParameterError naming the keys that differ) unless ``force``,
    which discards the file; an unreadable header line is reported as such (see the module).
    """
    path = Path(path)
    if path.exists() and path.stat().st_size > 0:
        stored, rows, header_ok = read_results(path, report)
        if not header_ok:
            if rows and not force:
                raise ParameterError(
                    f"{path}: its header line (line 1) is cut or unreadable, and {len(rows)} "
                    "results follow it; their parameters are unknown, so they are neither "
                    "resumed nor overwritten — use another --out, or --force to discard them")
            report(f"{path}: its header line (line 1) is cut or unreadable (an interrupted "
                   f"start); {'discarding its results' if rows else 'no results follow it'}, "
                   "starting the file anew")
        elif stored == header:
            return rows
        elif not force:
            diff = sorted(k for k in set(header) | set(stored)
                          if stored.get(k) != header.get(k))
            raise ParameterError(
                f"{path} holds a sweep with different parameters (differs in: "
                f"{', '.join(diff)}); refusing to mix or overwrite it — use another --out, "
                "the same parameters to resume, or --force to discard the stored results")
        path.unlink()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_bytes(path, (json.dumps({"header": header}) + "\n").encode())
    return {}


def append_rows(f, rows: list[dict]) -> None:
    """Append ``rows`` to the open results file ``f``, one line each, and flush them to the
    operating system (a killed process then loses at most the line being written)."""
    f.write("".join(json.dumps(r) + "\n" for r in rows))
    f.flush()
