"""A dependency-free progress bar on stderr for runs longer than about a second."""

from __future__ import annotations

import sys
import time


class Progress:
    """``with Progress(total, "walk") as bar: bar.update(n)``; silent unless enabled and slow."""

    def __init__(self, total: float, label: str = "", enabled: bool = True,
                 delay_s: float = 1.0, stream=None) -> None:
        self.total = max(float(total), 1e-12)
        self.label = label
        self.enabled = enabled
        self.delay_s = delay_s
        self.stream = stream or sys.stderr
        self._t0 = time.perf_counter()
        self._last = 0.0
        self._shown = False
        self.done = 0.0

    def __enter__(self) -> Progress:
        return self

    def update(self, done: float) -> None:
        self.done = done
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._t0 < self.delay_s or now - self._last < 0.1:
            return
        self._last = now
        self._shown = True
        frac = min(done / self.total, 1.0)
        n = int(30 * frac)
        el = now - self._t0
        eta = el * (1 - frac) / frac if frac > 0 else float("nan")
        self.stream.write(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] {100 * frac:5.1f}% "
                          f"{el:5.1f}s elapsed, ETA {eta:5.1f}s ")
        self.stream.flush()

    def __exit__(self, *exc) -> None:
        if self._shown:
            self._last = 0.0
            self.update(self.total if exc[0] is None else self.done)
            self.stream.write("\n")
            self.stream.flush()
