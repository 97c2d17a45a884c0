"""The overlay polylines a frame shows over the scene (the end-effector trail, the pen's ink): what each
looks like (:class:`Overlay`) and which of its points a frame draws (:class:`Polyline`). Plain numpy, no
OpenGL: the compositor draws the strips."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from sawyer_trace.names import TRAIL_RGBA

#: The ink's colour in the video: ``ink.png``'s dark blue (``record.ink.INK_RGBA``) as float32 RGBA.
INK_VIDEO_RGBA = np.array([20 / 255, 40 / 255, 140 / 255, 1.0], dtype=np.float32)
#: The video draws the ink this much above the contact points (m, world), so the surface does not hide it.
INK_VIDEO_LIFT = np.array([0.0, 0.0, 0.0003])

#: Most trail segments drawn per frame (a longer trail is drawn with a stride).
MAX_TRAIL_SEGMENTS = 1000


@dataclasses.dataclass(frozen=True)
class Overlay:
    """A polyline drawn over the scene, its points growing with the run (the trail, ink strokes).

    Each frame shows the first ``count`` points of the overlay's point buffer plus, optionally, a
    live tail point (the trail ends at the tool). A non-finite row breaks the line (pen up). Beyond
    ``max_segments`` segments every ``stride``-th point is drawn.
    """

    name: str
    rgba: tuple[float, float, float, float]
    width: float = 3.0  # pixels
    max_segments: int = MAX_TRAIL_SEGMENTS


TRAIL = Overlay("trail", TRAIL_RGBA)
#: The pen's ink (issue 12), drawn when the scenario's tool is a pen.
INK = Overlay("ink", (float(INK_VIDEO_RGBA[0]), float(INK_VIDEO_RGBA[1]), float(INK_VIDEO_RGBA[2]),
                      float(INK_VIDEO_RGBA[3])), width=2.0)


class Polyline:
    """One overlay's point buffer (append-only) and the cumulative count of its non-finite rows (breaks)."""

    def __init__(self, overlay: Overlay):
        self.overlay = overlay
        self.points = np.empty((0, 3))
        self.size = 0
        self.breaks = np.zeros(1, dtype=np.int64)  # breaks[i]: non-finite rows among the first i

    def extend(self, points: np.ndarray) -> None:
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        if not len(points):
            return
        need = self.size + len(points)
        if need > len(self.points):
            grown = np.empty((max(need, 2 * len(self.points), 256), 3))
            grown[:self.size] = self.points[:self.size]
            self.points = grown
        self.points[self.size:need] = points
        bad = np.cumsum(~np.isfinite(points).all(axis=1)) + self.breaks[-1]
        self.breaks = np.concatenate([self.breaks, bad])
        self.size = need

    def strips(self, count: int, tail: np.ndarray | None) -> tuple[np.ndarray, list[tuple[int, int]]]:
        """The points drawn for a frame showing ``count`` buffered points and the live ``tail`` point:
        every ``stride``-th point (at most ``max_segments`` segments, the last point always), and the runs
        ``(first, count)`` of them joined by segments (a segment over a break is left out)."""
        count = min(int(count), self.size)
        has_tail = tail is not None and bool(np.isfinite(tail).all())
        n = count + int(has_tail)
        if n < 2:
            return np.zeros((0, 3)), []
        stride = max(1, math.ceil((n - 1) / self.overlay.max_segments))
        index = np.arange(0, n, stride)
        if (n - 1) % stride:
            index = np.append(index, n - 1)
        points = np.empty((len(index), 3))
        inside = index < count
        points[inside] = self.points[index[inside]]
        if has_tail:
            points[~inside] = tail
        # segment j joins index[j] and index[j + 1]: broken when a non-finite row lies in between (ends included)
        ends = np.minimum(index, count - 1)
        broken = self.breaks[ends[1:] + 1] - self.breaks[index[:-1]] > 0
        runs, start = [], 0
        for j in np.flatnonzero(broken).tolist() + [len(index) - 1]:
            if j + 1 - start >= 2:  # at least one segment from start to j
                runs.append((start, j + 1 - start))
            start = j + 1
        return points, runs
