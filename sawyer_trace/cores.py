"""How many cores this process may run on: the one count the sweep's pool, the video's render workers and the
recording's placement (a process of its own only with a core to spare) are sized from; and
:class:`Parallelism`, how a run may use them."""

from __future__ import annotations

import os
from dataclasses import dataclass

from sawyer_trace.errors import UserError


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity on Linux, else every core), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # no affinity outside Linux
        return max(1, os.cpu_count() or 1)


#: Most video render workers a run may ask for.
MAX_VIDEO_WORKERS = 64


@dataclass(frozen=True)
class Parallelism:
    """How one run may spread over the machine's cores. Never part of a recording: the same scenario gives
    the same bytes whatever these say.

    ``pipeline``: the simulation prepares the next chunk on a second thread while the subscribers take the
    current one, and the MCAP recorder may run in a forked process of its own when a core is spare (a sweep
    worker turns both off: its pool fills the cores already). ``video_workers``: render processes for
    ``video.mp4`` (1 to :data:`MAX_VIDEO_WORKERS`); None, one per core but one, at most 16.
    """

    pipeline: bool = True
    video_workers: int | None = None

    def __post_init__(self) -> None:
        if self.video_workers is not None and not 1 <= self.video_workers <= MAX_VIDEO_WORKERS:
            raise UserError(f"expected a whole number of render workers from 1 to {MAX_VIDEO_WORKERS}, got "
                            f"{self.video_workers}", field="--video-workers")
