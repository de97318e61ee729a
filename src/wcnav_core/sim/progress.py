"""Progress for slow headless work: silent for quick jobs, a live percentage when it takes a while."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ConsoleProgress:
    """Callable ``progress(fraction)`` that reports on stderr once the job has run ``after_s``.

    On a terminal it redraws one line; elsewhere (CI logs, pipes) it prints a line every 10%.
    """

    def __init__(self, label: str, after_s: float = 1.0, stream: TextIO | None = None) -> None:
        self.label = label
        self.after_s = after_s
        self.stream = stream if stream is not None else sys.stderr
        self._t0 = time.monotonic()
        self._shown = False
        self._last_decile = -1
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def __call__(self, fraction: float) -> None:
        elapsed = time.monotonic() - self._t0
        if elapsed < self.after_s:
            return
        pct = max(0.0, min(1.0, fraction)) * 100.0
        if self._tty:
            self.stream.write(f"\r{self.label}: {pct:5.1f}% ({elapsed:.1f} s)")
            self.stream.flush()
            self._shown = True
        else:
            decile = int(pct // 10)
            if decile > self._last_decile:
                self._last_decile = decile
                self.stream.write(f"{self.label}: {pct:.0f}% ({elapsed:.1f} s)\n")
                self.stream.flush()

    def done(self) -> None:
        """The job is over: 100 %, even when it ended early (a run that reached its target before its time
        limit), so that the last figure shown is not a percentage that never finished."""
        elapsed = time.monotonic() - self._t0
        if self._tty and self._shown:
            self.stream.write(f"\r{self.label}: 100.0% ({elapsed:.1f} s)\n")
            self.stream.flush()
        elif not self._tty and 0 <= self._last_decile < 10:
            self.stream.write(f"{self.label}: 100% ({elapsed:.1f} s)\n")
            self.stream.flush()
