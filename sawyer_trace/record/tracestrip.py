"""The end-effector path so far as one line strip (``/trace`` in ``run.mcap``), in bounded size.

Each ``/trace`` message carries the whole path so far, so without a bound a long run writes
messages that grow without end (a 10-minute drawing: 14 000 points, 400 kB, a message at the end) and the
cost of a simulated second grows with the time already simulated. :class:`DecimatedStrip` keeps at
most ``limit`` points: when it fills up, every other point is dropped and from then on only every
other new point is taken (and so on: the spacing doubles each time). Under the limit it keeps
every point it is given, so the file of a run that never fills it is unchanged.
"""

from __future__ import annotations

import numpy as np

from sawyer_trace.record import wire

#: Most points in the strip (5 m of path at the default 1 mm spacing; the demo runs keep fewer).
TRACE_POINT_LIMIT = 5_000


class DecimatedStrip:
    """Points ``(K, 3)`` of a growing path, encoded (:func:`~sawyer_trace.record.wire.line_points`),
    at most ``limit`` of them, thinned evenly along the path.

    Use: ``rows = strip.thin(picks)`` for the row indices picked in a chunk, then
    ``strip.extend(points[rows[a:b]])`` for consecutive pieces of them. The strip holds the points
    offered whose running number is a multiple of :attr:`stride` (1, then 2, 4, ... as it fills up).
    """

    def __init__(self, limit: int = TRACE_POINT_LIMIT):
        self.limit = int(limit)
        self.stride = 1
        self._offered = 0  # running number of the next point offered
        self._numbers = np.zeros(0, dtype=np.int64)  # running numbers of the rows thin() returned, not yet added
        self._points: list[np.ndarray] = []
        self._size = 0
        self.encoded = bytearray()

    def thin(self, picks: np.ndarray) -> np.ndarray:
        """The ones of ``picks`` (row indices of the points about to be offered, in order) to add."""
        numbers = self._offered + np.arange(len(picks), dtype=np.int64)
        self._offered += len(picks)
        keep = numbers % self.stride == 0
        self._numbers = np.concatenate([self._numbers, numbers[keep]])
        return np.asarray(picks)[keep]

    def extend(self, points: np.ndarray) -> None:
        """Add the next ``len(points)`` of the rows :meth:`thin` returned; drop every other point of the
        strip whenever it is full."""
        if not len(points):
            return
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        numbers, self._numbers = self._numbers[:len(points)], self._numbers[len(points):]
        if self.stride > 1:  # the strip thinned since thin() returned these rows
            points = points[numbers % self.stride == 0]
        self._points.append(points)
        self._size += len(points)
        self.encoded += wire.line_points(points)
        while self._size > self.limit:
            every = np.vstack(self._points)[::2]  # running numbers 0, 2s, 4s, ...: multiples of the new stride
            self._points, self._size, self.stride = [every], len(every), self.stride * 2
            self.encoded = bytearray(wire.line_points(every))
