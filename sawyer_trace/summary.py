"""The run summary (``summary.json``) as flat dotted keys, and which of its keys measure the wall clock.

A summary is a nested dict of JSON values; :func:`flatten` turns it into ``{"tracking.rms_mm": 0.12, ...}``
(keys joined with ``.`` in the summary's own order). The keys whose last part ends in one of
:data:`WALL_CLOCK_KEYS` (``sim.wall_s``, ``sim.real_time_factor``, ...) depend on the machine, not on the
scenario: recordings leave them out, and comparisons of runs ignore them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

#: Endings of the summary keys that measure the wall clock (seconds of wall time, simulated over wall time).
WALL_CLOCK_KEYS = ("wall_s", "real_time_factor")


def is_wall_clock(key: str) -> bool:
    """True for a (dotted or plain) summary key that measures the wall clock."""
    return str(key).endswith(WALL_CLOCK_KEYS)


def flatten(summary: Mapping[str, Any], prefix: str = "", *, wall_clock: bool = True) -> dict[str, Any]:
    """Nested summary -> ``{dotted.key: leaf}``, in the summary's order; ``wall_clock=False`` leaves the
    wall-clock keys (and the dicts under them) out."""
    out: dict[str, Any] = {}
    for key, value in summary.items():
        if not wall_clock and is_wall_clock(key):
            continue
        dotted = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            out.update(flatten(value, dotted, wall_clock=wall_clock))
        else:
            out[dotted] = value
    return out
