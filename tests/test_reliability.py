"""Reliability: the signal store, run directories that cannot collide or lie, the sweep's
results file after an interrupted write, one-line errors for bad input, and the guard that the
suite never writes into the checkout."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest
from conftest import checkout_files

from pinwalk.errors import CliError
from pinwalk.gait import walk
from pinwalk.output.files import INCOMPLETE_MARKER, claim_run_dir, ensure_out_dir
from pinwalk.signals import HEADER_BYTES, SignalStore, StreamedSignals, load_log, write_npz
from pinwalk.studies import reliability
from pinwalk.studies.runner import WalkSpec, prepare, run, write_run
from pinwalk.studies.store import append_rows, open_results


# ------------------------------------------------------------------------------ signal store
def _torso_walk(steps: int = 4, **kw):
    plant, stab, init, push = prepare(WalkSpec(plant="torso", stabilizer="s4", steps=steps,
                                               push_ratio=1.0, push_step=2))
    return walk(plant, stab, init, steps, push, **kw)


def test_streamed_signals_are_the_in_memory_ones_bit_for_bit(tmp_path, monkeypatch):
    """Blocks of 100 ticks (a walk of ~1600 ticks: many blocks and a partial last one),
    streamed to disk, read back whole, every k-th row, and through log.npz: the same arrays,
    dtypes and shapes as the in-memory store's (which are the loop's rows stacked)."""
    import pinwalk.gait as gait

    mem = _torso_walk().signals
    monkeypatch.setattr(gait, "SignalStore",
                        lambda sink: SignalStore(sink, block_ticks=100))
    res = _torso_walk(signal_sink=tmp_path / "sink")
    sig = res.signals
    assert isinstance(sig, StreamedSignals) and set(sig) == set(mem)
    n = len(mem["t"])
    assert n > 1000 and n % 100 != 0 and sig.n_rows == n
    every7 = sig.strided(7)
    write_npz(tmp_path / "log.npz", sig)
    sig.moved_to(tmp_path / "log.npz")
    assert not (tmp_path / "sink").exists()
    back, again = load_log(tmp_path / "log.npz"), dict(sig)
    for k, a in mem.items():
        for b in (back[k], again[k]):
            assert b.dtype == a.dtype and b.shape == a.shape and a.tobytes() == b.tobytes(), k
        assert every7[k].tobytes() == a[::7].tobytes(), k
    assert sig.strided(7)["t"].tobytes() == every7["t"].tobytes()  # from the npz too


def test_in_memory_store_joins_blocks_exactly():
    rows = [(0.1 * k, k, k % 3 == 0, np.array([k, -k], float)) for k in range(1001)]
    s = SignalStore(block_ticks=64)
    s.start(("t", "i", "flag", "v"))
    for r in rows:
        s.append(r)
    out = s.finish()
    assert out["t"].tobytes() == np.asarray([r[0] for r in rows]).tobytes()
    assert out["i"].dtype == np.asarray([1]).dtype and out["flag"].dtype == bool
    assert out["v"].shape == (1001, 2) and out["v"][1000, 1] == -1000.0


def test_a_streamed_file_says_zero_rows_until_finished(tmp_path):
    """An interrupted walk's files are never read as complete: their header says 0 rows."""
    s = SignalStore(tmp_path, block_ticks=10)
    s.start(("t",))
    for k in range(25):
        s.append((float(k),))
    assert (tmp_path / "t.npy").stat().st_size == HEADER_BYTES + 20 * 8
    assert np.load(tmp_path / "t.npy").shape == (0,)
    assert np.load(tmp_path / "t.npy").shape == (0,)
    s.finish()
    assert np.array_equal(np.load(tmp_path / "t.npy"), np.arange(25.0))


def test_a_signal_that_changes_type_is_an_error(tmp_path):
    s = SignalStore(tmp_path, block_ticks=2)
    s.start(("x",))
    for v in (1, 2, 0.5, 0.25):
        try:
            s.append((v,))
        except ValueError as e:
            assert "'x' changed" in str(e)
            return
    pytest.fail("an int signal that turned float was accepted")


# ------------------------------------------------------------------------------ run directories
def test_claim_run_dir_gives_every_claimant_its_own_directory(tmp_path):
    """16 threads claiming the same default name at once: 16 distinct new directories."""
    base = tmp_path / "runs" / "walk-x"
    (tmp_path / "runs").mkdir()
    base.mkdir()  # taken (even empty: never reused)
    got, barrier = [], threading.Barrier(16)

    def claim():
        barrier.wait()
        got.append(claim_run_dir(base))

    threads = [threading.Thread(target=claim) for _ in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(set(got)) == 16 and base not in got
    assert {p.name for p in got} == {f"walk-x-{n}" for n in range(2, 18)}


@pytest.mark.parametrize("make, expect", [
    (lambda p: (p.write_text("x"), p)[1], "is a file"),
    (lambda p: (p.write_text("x"), p / "sub")[1], "is a file"),
    (lambda p: (p.mkdir(), (p / "old").write_text("x"), p)[2], "not empty"),
])
def test_unusable_out_dirs_are_one_clear_error(tmp_path, make, expect):
    with pytest.raises(CliError, match=expect):
        ensure_out_dir(make(tmp_path / "o"))


def test_two_concurrent_default_runs_write_two_complete_directories():
    r = reliability.race()
    assert r["exit_codes"] == [0, 0], r
    assert r["directories"] == ["walk-torso-s4", "walk-torso-s4-2"], r
    assert sorted(r["complete"]) == r["directories"], r


def test_write_run_is_marked_incomplete_until_summary(tmp_path, monkeypatch):
    """A write that fails half-way leaves the INCOMPLETE marker and no summary.json; a
    finished one has summary.json (written last) and no marker, and no sink or temp files."""
    from pinwalk.output import plots

    spec = WalkSpec(plant="torso", stabilizer="s4", steps=3)
    wr = run(spec, progress=False, signal_sink=tmp_path / "a" / ".signals.partial")
    real_save = plots.save

    def failing_save(fig, path):
        if Path(path).name == "continuous.png":
            raise OSError(28, "No space left on device")
        return real_save(fig, path)

    monkeypatch.setattr(plots, "save", failing_save)
    with pytest.raises(OSError):
        write_run(wr, tmp_path / "a", replay=False)
    assert (tmp_path / "a" / INCOMPLETE_MARKER).is_file()
    assert not (tmp_path / "a" / "summary.json").exists()
    monkeypatch.setattr(plots, "save", real_save)
    files = write_run(wr, tmp_path / "a", replay=False)
    names = {p.name for p in (tmp_path / "a").iterdir()}
    assert INCOMPLETE_MARKER not in names and ".signals.partial" not in names
    assert not [n for n in names if n.endswith(".tmp")]
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["plot_stride"] == 1 and summary["replay_window_s"] is None
    assert max((tmp_path / "a" / n).stat().st_mtime_ns for n in names) == \
        (tmp_path / "a" / "summary.json").stat().st_mtime_ns
    assert len(load_log(files["log"])["t"]) == wr.result.signals.n_rows > 100


def test_long_walks_are_plotted_from_every_kth_tick(tmp_path, monkeypatch):
    """Past PLOT_MAX_TICKS ticks the figures and the replay use every k-th tick and the
    replay a window of REPLAY_MAX_S; log.npz keeps every tick."""
    import pinwalk.studies.runner as runner

    monkeypatch.setattr(runner, "PLOT_MAX_TICKS", 500)
    monkeypatch.setattr(runner, "REPLAY_MAX_S", 1.0)
    wr = run(WalkSpec(plant="torso", stabilizer="s4", steps=8, push_ratio=1.0, push_step=5),
             progress=False, signal_sink=tmp_path / "r" / ".signals.partial")
    n = wr.result.signals.n_rows
    write_run(wr, tmp_path / "r", replay=True)
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["plot_stride"] == -(-n // 500) > 1
    t0, t1 = s["replay_window_s"]
    push_t = next(r.t_start_s for r in wr.result.steps if r.i == 5)
    assert t1 - t0 == pytest.approx(1.0) and t0 <= push_t <= t1
    assert len(load_log(tmp_path / "r" / "log.npz")["t"]) == n
    assert (tmp_path / "r" / "replay.html").stat().st_size > 0


# ------------------------------------------------------------------------------ sweep store
HEADER = {"plant": "torso", "stabilizer": "s4", "format": 1}


def _store(tmp_path, extra: bytes = b"") -> Path:
    path = tmp_path / "r.jsonl"
    open_results(path, HEADER, force=False, report=lambda m: None)
    with open(path, "a", encoding="utf-8") as f:
        append_rows(f, [{"i": 0, "recovered": True}, {"i": 1, "recovered": False}])
    with open(path, "ab") as f:
        f.write(extra)
    return path


def test_resume_repairs_a_cut_last_line_and_says_so(tmp_path):
    path = _store(tmp_path, b'{"i": 2, "recov')
    said = []
    rows = open_results(path, HEADER, force=False, report=said.append)
    assert sorted(rows) == [0, 1]
    assert len(said) == 1 and "dropped a cut last line" in said[0] and "line 4" in said[0]
    assert path.read_bytes().endswith(b'"recovered": false}\n')
    with open(path, "a", encoding="utf-8") as f:
        append_rows(f, [{"i": 2, "recovered": True}])
    assert sorted(open_results(path, HEADER, force=False, report=said.append)) == [0, 1, 2]
    assert len(said) == 1  # nothing more to repair


def test_an_unterminated_but_complete_last_line_is_recomputed(tmp_path):
    """A last line without its newline was cut (possibly right before it): dropped."""
    path = _store(tmp_path, b'{"i": 2, "recovered": true}')
    said = []
    assert sorted(open_results(path, HEADER, force=False, report=said.append)) == [0, 1]
    assert said and "cut last line" in said[0]


def test_unreadable_middle_lines_are_dropped_and_reported(tmp_path):
    path = _store(tmp_path)
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(lines[0] + b"garbage\n" + b"".join(lines[1:]))
    said = []
    assert sorted(open_results(path, HEADER, force=False, report=said.append)) == [0, 1]
    assert "1 unreadable line(s) (line(s) 2)" in said[0]
    assert b"garbage" not in path.read_bytes()


def test_a_cut_header_is_reported_as_such(tmp_path):
    path = tmp_path / "r.jsonl"
    path.write_bytes(b'{"header": {"plant": "tor')
    said = []
    assert open_results(path, HEADER, force=False, report=said.append) == {}
    assert "header line (line 1) is cut" in said[0] and "no results follow" in said[0]
    assert json.loads(path.read_text()) == {"header": HEADER}
    # a damaged header with results after it: refused, named as such
    path.write_bytes(b'{"head\n{"i": 0, "recovered": true}\n')
    with pytest.raises(Exception, match=r"header line \(line 1\) is cut or unreadable, and 1"):
        open_results(path, HEADER, force=False, report=said.append)


def test_a_different_header_names_what_differs(tmp_path):
    path = _store(tmp_path)
    with pytest.raises(Exception, match="differs in: stabilizer"):
        open_results(path, dict(HEADER, stabilizer="s2"), force=False, report=print)


# ------------------------------------------------------------------------------ bad input
KINDS = sorted({c.kind for c in reliability.BAD_INPUTS})


@pytest.mark.parametrize("kind", KINDS)
def test_bad_input_is_one_line_exit_2_before_any_work(kind, tmp_path):
    """The first case of each class (the whole list: test_every_bad_input): exit status 2, one
    line on stderr naming the value, no traceback, nothing written."""
    case = next(c for c in reliability.BAD_INPUTS if c.kind == kind)
    r = reliability.run_bad_input(case, tmp_path)
    assert r["exit"] == 2 and r["stderr_lines"] == 1 and not r["traceback"], r
    assert r["names_value"] and r["wrote"] == [], r


@pytest.mark.slow
def test_every_bad_input():
    r = reliability.bad_inputs()
    assert r["tracebacks"] == 0
    bad = [(x["command"], x["exit"], x["stderr"], x["wrote"]) for x in r["rows"]
           if not x["ok"] or x["wrote"]]
    assert not bad


def test_compare_logs_is_bitwise_and_nan_aware(tmp_path):
    """The determinism check: equal NaNs are no difference, one changed bit is, at its tick;
    the wall-clock *_us signals are not compared."""
    t = np.arange(5.0)
    a = {"t": t, "v": np.array([np.nan, 1.0, 2.0, 3.0, 4.0]), "solve_us": t}
    b = dict(a, v=a["v"].copy(), solve_us=t + 1)
    b["v"][3] = np.nextafter(3.0, 4.0)
    np.savez(tmp_path / "a.npz", **a)
    np.savez(tmp_path / "b.npz", **b)
    np.savez(tmp_path / "c.npz", **dict(a, solve_us=t * 2))
    assert reliability.compare_logs(tmp_path / "a.npz", tmp_path / "c.npz") == \
        {"signals": 2, "differ": {}}
    d = reliability.compare_logs(tmp_path / "a.npz", tmp_path / "b.npz")
    assert d["signals"] == 2 and list(d["differ"]) == ["v"]
    assert d["differ"]["v"] == {"first_tick": 3, "max_abs": np.nextafter(3.0, 4.0) - 3.0}


# ------------------------------------------------------------------------------ the guard
def test_checkout_guard_sees_a_new_or_changed_file_but_not_caches(tmp_path):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    before = checkout_files(tmp_path)
    (tmp_path / "pkg" / "__pycache__").mkdir()
    (tmp_path / "pkg" / "__pycache__" / "a.pyc").write_bytes(b"\0")
    assert checkout_files(tmp_path) == before
    (tmp_path / "runs" / "walk").mkdir(parents=True)
    (tmp_path / "runs" / "walk" / "summary.json").write_text("{}")
    (tmp_path / "pkg" / "a.py").write_text("x = 22\n")
    after = checkout_files(tmp_path)
    assert set(after) - set(before) == {"runs/walk/summary.json"}
    assert after["pkg/a.py"] != before["pkg/a.py"]
