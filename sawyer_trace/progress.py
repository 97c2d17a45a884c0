"""A small progress bar on stderr for long stages (IK over thousands of waypoints, simulation).

On a terminal it redraws one line (``label [#####-----]  45%  900/2000 unit``)
each time the whole percentage changes. When the stream is not a terminal, or
``CI`` is set to ``true``/``1``, nothing is drawn while it runs. Either way
:meth:`Progress.close` prints one final line (``label: 2000/2000 unit`` plus an
optional note). The output depends only on the counts, never on the clock, so
it is the same on every run.
"""

from __future__ import annotations

import os
import sys
from typing import IO


def interactive(stream: IO) -> bool:
    """True when ``stream`` is a terminal and ``CI`` is not set to true."""
    if os.environ.get("CI", "").strip().lower() in ("true", "1", "yes"):
        return False
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


class Progress:
    """Count ``total`` items of work; use as a context manager or call :meth:`close`.

    ``enabled=False`` silences it completely (for library use and benchmarks).
    """

    WIDTH = 30

    def __init__(self, total: int, label: str, *, unit: str = "", stream: IO | None = None, enabled: bool = True):
        self.total = max(int(total), 0)
        self.label = label
        self.unit = unit
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.live = enabled and interactive(self.stream)
        self.done = 0
        self._shown_percent = -1
        self._closed = False

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(note=None if exc_type is None else "interrupted")

    def _counts(self) -> str:
        return f"{self.done}/{self.total}" + (f" {self.unit}" if self.unit else "")

    def set(self, done: int) -> None:
        """Set the number of items done (redraws on a terminal when the percentage changes)."""
        self.done = min(max(int(done), 0), self.total)
        if not self.live:
            return
        percent = 100 if self.total == 0 else (100 * self.done) // self.total
        if percent == self._shown_percent:
            return
        self._shown_percent = percent
        filled = (self.WIDTH * percent) // 100
        bar = "#" * filled + "-" * (self.WIDTH - filled)
        self.stream.write(f"\r{self.label} [{bar}] {percent:3d}%  {self._counts()}")
        self.stream.flush()

    def update(self, count: int = 1) -> None:
        """Add ``count`` items done."""
        self.set(self.done + count)

    def finish(self, note: str | None = None) -> None:
        """:meth:`close` at the count reached, which becomes the total: for work whose total was an upper
        bound (a search that ended early)."""
        self.total = self.done
        self.close(note)

    def close(self, note: str | None = None) -> None:
        """Print the final line (``label: done/total unit[, note]``) once."""
        if self._closed:
            return
        self._closed = True
        if not self.enabled:
            return
        prefix = "\r\x1b[2K" if self.live else ""
        self.stream.write(f"{prefix}{self.label}: {self._counts()}" + (f", {note}" if note else "") + "\n")
        self.stream.flush()
