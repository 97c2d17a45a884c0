"""Ctrl-C around the sweep's critical sections: ignored while workers start and cleanup runs, deferred while a
variant's folder and its row are written together."""

from __future__ import annotations

import signal
from types import FrameType
from typing import Any


class SignalsIgnored:
    """SIGINT ignored inside (main thread only): child processes start with it ignored, and cleanup after
    an interrupt is not itself interrupted."""

    def __enter__(self) -> SignalsIgnored:
        try:
            self.previous: Any = signal.signal(signal.SIGINT, signal.SIG_IGN)
        except ValueError:  # not the main thread
            self.previous = None
        return self

    def __exit__(self, *exc: object) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


class SignalsDeferred:
    """SIGINT held back inside (main thread only) and raised as KeyboardInterrupt on the way out: a variant's
    folder and its row are kept together."""

    def __enter__(self) -> SignalsDeferred:
        self.caught = False
        try:
            self.previous: Any = signal.signal(signal.SIGINT, self._catch)
        except ValueError:  # not the main thread
            self.previous = None
        return self

    def _catch(self, signum: int, frame: FrameType | None) -> None:
        self.caught = True

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
        if self.caught and exc_type is None:
            raise KeyboardInterrupt
