"""Progress on stderr for runs longer than about a second (``tqdm``).

On a terminal: a tqdm bar, redrawn in place. Anywhere else (a log file, a pipe, a CI console):
no carriage returns — one plain line in tqdm's format each time another ``every_pct`` percent
is done, and a last one at the end. Runs shorter than ``delay_s`` show nothing at all.
"""

from __future__ import annotations

import sys
import time

from tqdm import tqdm

__all__ = ["Progress"]


class Progress:
    """``with Progress(total, "walk") as bar: bar.update(n)`` (``n`` = amount done so far).

    Args:
        total: amount of work (steps, cases, ...), > 0.
        label: prefix of the bar / line.
        enabled: False = silent.
        delay_s: nothing is shown before this much wall time [s].
        stream: where to write (default ``sys.stderr``, looked up when the bar starts).
        every_pct: off a terminal, one line per this many percent done.
    """

    def __init__(self, total: float, label: str = "", enabled: bool = True,
                 delay_s: float = 1.0, stream=None, every_pct: float = 25.0) -> None:
        self.total = max(float(total), 1e-12)
        self.label = label
        self.enabled = enabled
        self.delay_s = delay_s
        self.stream = stream or sys.stderr
        self.every = every_pct / 100.0
        self.done = 0.0
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self._t0 = time.perf_counter()
        self._bar: tqdm | None = None
        self._next = self.every  # the fraction at which the next plain line is due
        self._shown = False

    def __enter__(self) -> Progress:
        if self.enabled and self.tty:
            self._bar = tqdm(total=self.total, desc=self.label, file=self.stream,
                             delay=self.delay_s, mininterval=0.1, dynamic_ncols=True,
                             leave=True)
        return self

    def _line(self) -> None:
        self.stream.write(tqdm.format_meter(self.done, self.total,
                                            time.perf_counter() - self._t0,
                                            prefix=self.label) + "\n")
        self.stream.flush()
        self._shown = True

    def update(self, done: float) -> None:
        self.done = done
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(done - self._bar.n)
            return
        frac = done / self.total
        if frac >= self._next and time.perf_counter() - self._t0 >= self.delay_s:
            self._line()
            while self._next <= frac:
                self._next += self.every

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.close()
        elif self.enabled and (self._shown or time.perf_counter() - self._t0 >= self.delay_s):
            if not self._shown or self.done < self.total:  # the final state, once
                self._line()
