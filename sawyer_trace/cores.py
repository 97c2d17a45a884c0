"""How many cores this process may run on: the one count the sweep's pool, the video's render workers and the
recording's placement (a process of its own only with a core to spare) are sized from."""

from __future__ import annotations

import os


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity on Linux, else every core), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # no affinity outside Linux
        return max(1, os.cpu_count() or 1)
