"""Per-tick signals of a walk: a store of fixed-size blocks, optionally streamed to disk.

The walking loop (:func:`pinwalk.gait.walk`) appends one row (a tuple, one entry per signal) per
tick to a :class:`SignalStore`. Every ``block_ticks`` rows the block becomes one array per
signal, so the Python rows never hold more than one block:

* without a sink the arrays of each block are kept and joined at the end (short walks, tests,
  studies): :meth:`SignalStore.finish` returns a ``dict`` of arrays, as the loop always did;
* with a sink directory each block is appended to ``NAME.npy`` there and dropped, so the peak
  memory of a walk does not grow with its length; :meth:`SignalStore.finish` returns a
  :class:`StreamedSignals` mapping that reads the files back on demand.

Why appended ``.npy`` and not HDF5/zarr: no new dependency (h5py and zarr are not in the
project's environment), the bytes on disk are the array's own bytes (a block is appended with
one ``write``), a file can be read back in chunks (:meth:`StreamedSignals.strided`) or
memory-mapped, and the finished files are exactly the members of an ``.npz``:
:func:`write_npz` copies them into ``log.npz`` in fixed-size chunks, and ``np.load`` (or
:func:`load_log`) reads a streamed log exactly as one written at once.

An appended file starts with a ``.npy`` header of fixed length (:data:`HEADER_BYTES`) whose
shape is rewritten with the final row count in :meth:`SignalStore.finish`; until then it says
0 rows, so a file of an interrupted walk is never read as complete.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np

__all__ = ["BLOCK_TICKS", "HEADER_BYTES", "SignalStore", "StreamedSignals", "load_log",
           "n_rows", "stride_for", "thinned", "write_npz"]

#: rows per block: ~2 MB of arrays for the robot's ~500 B per tick, ~14 MB of Python rows
BLOCK_TICKS = 4096
#: length of an appended file's ``.npy`` header (magic, version, length, dict, padding) [B]
HEADER_BYTES = 256
#: bytes copied at a time into ``log.npz`` and read at a time by :meth:`StreamedSignals.strided`
COPY_CHUNK_BYTES = 1 << 22


def _header(dtype: np.dtype, shape: tuple[int, ...]) -> bytes:
    """A version-1.0 ``.npy`` header of exactly :data:`HEADER_BYTES` bytes."""
    d = {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False, "shape": shape}
    text = repr(d).encode("latin1")
    pad = HEADER_BYTES - len(np.lib.format.magic(1, 0)) - 2 - len(text) - 1
    if pad < 0:  # pragma: no cover - a signal of > 40 dimensions
        raise ValueError(f"signal header {text!r} longer than {HEADER_BYTES} bytes")
    body = text + b" " * pad + b"\n"
    return np.lib.format.magic(1, 0) + len(body).to_bytes(2, "little") + body


class SignalStore:
    """Rows of per-tick signals kept in blocks of ``block_ticks`` rows.

    Args:
        sink: directory to stream the blocks to (one ``NAME.npy`` per signal; created), or
            None to keep them in memory.
        block_ticks: rows per block, ≥ 1.

    Call :meth:`start` with the signal names before the first :meth:`append`, and
    :meth:`finish` once at the end.
    """

    def __init__(self, sink: str | Path | None = None, block_ticks: int = BLOCK_TICKS):
        if int(block_ticks) < 1:
            raise ValueError(f"block_ticks = {block_ticks!r} must be >= 1")
        self.block_ticks = int(block_ticks)
        self.sink = None if sink is None else Path(sink)
        self.names: tuple[str, ...] = ()
        self._rows: list[tuple] = []
        self._blocks: list[list[np.ndarray]] = []
        self._files: list = []
        self._dtypes: list[np.dtype] = []
        self._shapes: list[tuple[int, ...]] = []
        self.n_rows = 0

    def copy(self) -> SignalStore:
        """An independent copy of an in-memory store (for :class:`pinwalk.gait.WalkSnapshot`):
        appending to either leaves the other unchanged. A streaming store (with a sink) cannot
        be copied: its blocks are in files another walk would append to."""
        if self.sink is not None:
            raise ValueError(f"a store streaming to {self.sink} cannot be copied")
        new = SignalStore(None, self.block_ticks)
        new.names = self.names
        new._rows = list(self._rows)  # rows are tuples, never changed
        new._blocks = [[c.copy() for c in b] for b in self._blocks]
        new.n_rows = self.n_rows
        return new

    def start(self, names: tuple[str, ...]) -> None:
        """Name the signals (the order of a row's entries)."""
        self.names = tuple(names)
        if self.sink is not None:
            self.sink.mkdir(parents=True, exist_ok=True)

    def append(self, row: tuple) -> None:
        """Add one tick's row (one entry per signal, in the order of :attr:`names`)."""
        rows = self._rows
        rows.append(row)
        if len(rows) >= self.block_ticks:
            self._flush()

    def _flush(self) -> None:
        rows, self._rows = self._rows, []
        if not rows:
            return
        cols = [np.asarray(c) for c in zip(*rows, strict=True)]
        if len(cols) != len(self.names):
            raise ValueError(f"a row has {len(cols)} entries for {len(self.names)} signals")
        self.n_rows += len(rows)
        if self.sink is None:
            self._blocks.append(cols)
            return
        if not self._files:  # the first block fixes each file's dtype and row shape
            self._dtypes = [c.dtype for c in cols]
            self._shapes = [c.shape[1:] for c in cols]
            for name, c in zip(self.names, cols, strict=True):
                f = open(self.sink / f"{name}.npy", "wb")  # noqa: SIM115 - closed in finish
                f.write(_header(c.dtype, (0, *c.shape[1:])))
                self._files.append(f)
        for name, c, dt, shp, f in zip(self.names, cols, self._dtypes, self._shapes,
                                       self._files, strict=True):
            if c.shape[1:] != shp or not np.can_cast(c.dtype, dt, "same_kind"):
                raise ValueError(f"signal {name!r} changed from {dt}{shp} to "
                                 f"{c.dtype}{c.shape[1:]} during the walk")
            f.write(np.ascontiguousarray(c, dtype=dt).tobytes())
            f.flush()  # on disk block by block: an interrupted walk keeps its blocks

    def finish(self) -> dict[str, np.ndarray] | StreamedSignals:
        """All rows: a dict of arrays (in memory) or a :class:`StreamedSignals` (sink)."""
        self._flush()
        if self.sink is None:
            blocks, self._blocks = self._blocks, []
            if len(blocks) == 1:
                return dict(zip(self.names, blocks[0], strict=True))
            per_signal = zip(*blocks, strict=True)
            return {k: np.concatenate(cs) for k, cs in zip(self.names, per_signal, strict=True)}
        for f, dt, shp in zip(self._files, self._dtypes, self._shapes, strict=True):
            f.seek(0)
            f.write(_header(dt, (self.n_rows, *shp)))
            f.close()
        self._files = []
        return StreamedSignals(self.sink, self.names)


def _read_header(f):
    """(dtype, shape) of the ``.npy`` stream ``f``, left at the start of the data."""
    version = np.lib.format.read_magic(f)
    read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
            else np.lib.format.read_array_header_2_0)
    shape, fortran, dtype = read(f)
    if fortran:  # pragma: no cover - the store and np.savez write C order
        raise ValueError("a Fortran-ordered signal")
    return dtype, shape


class StreamedSignals(Mapping):
    """The signals of a streamed walk, read on demand from their ``NAME.npy`` files — in the
    sink directory while the run is written, then from the members of ``log.npz``
    (:meth:`moved_to`).

    ``signals[name]`` loads one whole signal; :meth:`strided` reads every k-th row of all of
    them in chunks of :data:`COPY_CHUNK_BYTES` (bounded memory for plots of long walks).
    """

    def __init__(self, directory: Path, names: tuple[str, ...]):
        self.directory: Path | None = Path(directory)
        self.npz: Path | None = None
        self.names = tuple(names)

    def path(self, name: str) -> Path:
        """The sink file of signal ``name`` (only before :meth:`moved_to`)."""
        if self.directory is None:
            raise FileNotFoundError(f"the signals were moved to {self.npz}")
        return self.directory / f"{name}.npy"

    @contextlib.contextmanager
    def _open(self, name: str):
        if name not in self.names:
            raise KeyError(name)
        if self.directory is not None:
            with open(self.path(name), "rb") as f:
                yield f
        else:
            with zipfile.ZipFile(self.npz) as zf, zf.open(f"{name}.npy") as f:
                yield f

    def __getitem__(self, name: str) -> np.ndarray:
        with self._open(name) as f:
            dtype, shape = _read_header(f)
            return self._read(f, dtype, shape, 1)

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)

    @property
    def n_rows(self) -> int:
        with self._open(self.names[0]) as f:
            return _read_header(f)[1][0]

    @staticmethod
    def _read(f, dtype: np.dtype, shape: tuple[int, ...], k: int) -> np.ndarray:
        row = int(np.prod(shape[1:], dtype=np.int64))
        row_bytes = max(1, row * dtype.itemsize)
        n_out = -(-shape[0] // k)
        out = np.empty((n_out, *shape[1:]), dtype)
        chunk = max(k, (COPY_CHUNK_BYTES // row_bytes) // k * k)  # a multiple of k rows
        left, j = shape[0], 0
        while left > 0:
            n = min(chunk, left)
            buf = f.read(n * row_bytes)
            if len(buf) != n * row_bytes:
                raise ValueError(f"signal file ends after {shape[0] - left} of {shape[0]} rows")
            a = np.frombuffer(buf, dtype=dtype).reshape((n, *shape[1:]))[::k]
            out[j:j + len(a)] = a
            j += len(a)
            left -= n
        return out

    def strided(self, stride: int) -> dict[str, np.ndarray]:
        """Rows 0, k, 2k, … (k = ``stride`` ≥ 1) of every signal, as a dict of arrays."""
        k = int(stride)
        if k < 1:
            raise ValueError(f"stride = {stride!r} must be >= 1")
        out = {}
        for name in self.names:
            with self._open(name) as f:
                dtype, shape = _read_header(f)
                out[name] = self._read(f, dtype, shape, k)
        return out

    def moved_to(self, npz: str | Path) -> None:
        """Read from ``npz`` (written by :func:`write_npz`) from now on and delete the sink."""
        if self.directory is not None:
            shutil.rmtree(self.directory, ignore_errors=True)
        self.directory, self.npz = None, Path(npz)


def write_npz(path: str | Path, signals: Mapping[str, np.ndarray]) -> Path:
    """Write ``signals`` to the ``.npz`` file ``path`` (stored, not deflated; through a
    temporary name).

    Every signal keeps its dtype (float64 for q, v, τ and the forces: the log is the run's
    evidence). Not deflated: deflating the main job's 4.3 MB log took 0.15–0.2 s of its
    outputs (zlib level 1 or 6 alike) for 28 % fewer bytes (3.1 MB); stored it takes
    ~0.01 s. A :class:`StreamedSignals` is copied file by file in chunks (memory
    independent of the walk's length); a dict is written as ``np.savez`` does. ``np.load(path)`` or
    :func:`load_log` reads either.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        if isinstance(signals, StreamedSignals):
            with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED,
                                 allowZip64=True) as zf:
                for name in signals.names:
                    with open(signals.path(name), "rb") as src, \
                            zf.open(f"{name}.npy", "w", force_zip64=True) as dst:
                        shutil.copyfileobj(src, dst, COPY_CHUNK_BYTES)
        else:
            with open(tmp, "wb") as f:
                np.savez(f, **signals)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_log(path: str | Path) -> dict[str, np.ndarray]:
    """Every signal of a run's ``log.npz`` as a dict of arrays (one row per tick).

    The one documented way to read a run's log (``np.load(path)`` reads the same file).
    """
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def stride_for(n_rows: int, max_rows: int) -> int:
    """The smallest stride k ≥ 1 that keeps ``ceil(n_rows / k) <= max_rows``."""
    return max(1, math.ceil(n_rows / max(1, max_rows)))


def n_rows(signals: Mapping[str, np.ndarray]) -> int:
    """Ticks recorded in ``signals`` (a dict of arrays or a :class:`StreamedSignals`)."""
    if isinstance(signals, StreamedSignals):
        return signals.n_rows
    return len(next(iter(signals.values()))) if signals else 0


def thinned(signals: Mapping[str, np.ndarray], max_rows: int) -> tuple[dict, int]:
    """(every k-th row of ``signals`` as a dict of arrays, k) with the smallest k ≥ 1 that
    keeps at most ``max_rows`` rows; k = 1 returns the signals unchanged (as a dict)."""
    k = stride_for(n_rows(signals), max_rows)
    if isinstance(signals, StreamedSignals):
        return signals.strided(k), k
    return ({name: v[::k] for name, v in signals.items()} if k > 1 else dict(signals)), k
