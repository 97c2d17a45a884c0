"""Picking rows out of the 1 kHz simulation stream: at a fixed rate, or every so many metres of path.

Both selectors carry their state across :class:`~sawyer_trace.sim.StateChunk` s,
so the rows they pick do not depend on how the run was cut into chunks.
"""

from __future__ import annotations

import numpy as np

#: Tolerance (in sample periods) for a row time that should sit exactly on a sample instant.
_EPS = 1e-6

NS_PER_S = 1_000_000_000


def to_ns(time_s: float) -> int:
    """Simulation time (s) as integer nanoseconds from the recording's epoch (t = 0)."""
    return int(round(float(time_s) * NS_PER_S))


class RateSelector:
    """Rows on the grid ``i / rate``: row ``k`` is picked when it is the first row with
    ``time[k] >= i / rate`` for a new ``i`` (within a millionth of a period)."""

    def __init__(self, rate: float):
        self.rate = float(rate)
        self._last = -1

    def select(self, time: np.ndarray) -> np.ndarray:
        """Indices of the picked rows of ``time`` (s, increasing)."""
        slot = np.floor(np.asarray(time, dtype=float) * self.rate + _EPS).astype(np.int64)
        previous = np.concatenate([[self._last], slot[:-1]])
        picked = np.flatnonzero(slot > previous)
        if len(slot):
            self._last = int(slot[-1])
        return picked


class ArcSelector:
    """Rows every ``spacing`` metres of travelled path: row ``k`` is picked when the path length
    ``s_k = Σ |p_j - p_(j-1)|`` crosses a new multiple of ``spacing`` (the first row is always picked)."""

    def __init__(self, spacing: float):
        self.spacing = float(spacing)
        self._length = 0.0
        self._last_point: np.ndarray | None = None
        self._last_slot = -1

    def select(self, points: np.ndarray) -> np.ndarray:
        """Indices of the picked rows of ``points`` ``(K, 3)`` (m)."""
        points = np.asarray(points, dtype=float)
        if not len(points):
            return np.zeros(0, dtype=np.int64)
        start = points[:1] if self._last_point is None else self._last_point[None]
        steps = np.linalg.norm(np.diff(np.vstack([start, points]), axis=0), axis=1)
        length = self._length + np.cumsum(steps)
        slot = np.floor(length / self.spacing).astype(np.int64)
        previous = np.concatenate([[self._last_slot], slot[:-1]])
        picked = np.flatnonzero(slot > previous)
        self._length = float(length[-1])
        self._last_point = points[-1].copy()
        self._last_slot = int(slot[-1])
        return picked
