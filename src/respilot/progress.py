"""A dependency-free progress bar on stderr for long jobs (offline retargeting, benchmarks)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """``with Progress(total, "retarget") as bar: bar.update()`` - redraws at most 10 times a second.

    On a terminal it redraws one line; elsewhere (logs, CI) it prints a line every 10 %.
    """

    def __init__(self, total: int, label: str, *, enabled: bool = True, stream: TextIO | None = None) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.count = 0
        self._start = time.monotonic()
        self._last_draw = 0.0
        self._last_decile = -1
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def update(self, n: int = 1) -> None:
        self.count += n
        if not self.enabled:
            return
        now = time.monotonic()
        if self._tty:
            if now - self._last_draw >= 0.1 or self.count >= self.total:
                self._last_draw = now
                self._draw(now, end="\r")
        else:
            decile = 10 * self.count // self.total
            if decile != self._last_decile:
                self._last_decile = decile
                self._draw(now, end="\n")

    def _draw(self, now: float, end: str) -> None:
        fraction = min(self.count / self.total, 1.0)
        elapsed = now - self._start
        rate = self.count / elapsed if elapsed > 0 else 0.0
        filled = int(30 * fraction)
        bar = "#" * filled + "-" * (30 - filled)
        self.stream.write(f"{self.label} [{bar}] {self.count}/{self.total} {100 * fraction:5.1f}% {rate:8.1f}/s{end}")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self._tty:
            self.stream.write("\n")
            self.stream.flush()
