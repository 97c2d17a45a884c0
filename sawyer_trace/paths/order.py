"""Stroke order: the order and direction in which the strokes of a drawing are traced.

A :class:`StrokeOrder` says, for K strokes, which is traced k-th, whether backwards, and where each closed
stroke starts. Two orders need no robot:

* :func:`input_order`: the strokes as given (``source.order = "input"``);
* :func:`nearest_order`: task-space nearest neighbour (``source.order = "nearest"``): from the current
  position the stroke with the nearest end (open strokes) or vertex (closed strokes, then rotated to start
  there) is next.

The order by joint-space travel time (``"joint_time"``) needs the robot's IK at the stroke ends and is the
planning layer's: :mod:`sawyer_trace.stroke_order`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sawyer_trace.paths.tour import NearestFree


@dataclass(frozen=True, eq=False)
class StrokeOrder:
    """An order of K strokes: ``order[k]`` the stroke traced k-th, ``reverse[k]`` whether backwards;
    ``rotation[i]`` the vertex closed stroke ``i`` starts at (0 for open strokes and unrotated loops);
    ``travel_time`` and ``input_time`` the estimated joint-space travel (s) of this order and of the
    input order (``nan`` when not estimated)."""

    order: np.ndarray
    reverse: np.ndarray
    rotation: np.ndarray
    travel_time: float = float("nan")
    input_time: float = float("nan")
    method: str = "input"
    end_q: np.ndarray | None = None  # (K, 2, 7) the IK of each stroke's ends (joint_time only), input order
    start_q: np.ndarray | None = None  # (7,) the start configuration, or None for a free start
    note: str = ""  # what the one-line description adds (a time budget that ended the search)

    def apply(self, strokes: Sequence[np.ndarray]) -> list[np.ndarray]:
        """The strokes in this order, rotated and reversed as it says."""
        out = []
        for index, backwards in zip(self.order, self.reverse):
            points = np.roll(strokes[index], -int(self.rotation[index]), axis=0)
            out.append(np.ascontiguousarray(points[::-1]) if backwards else points)
        return out

    def describe(self) -> str:
        """One line: the estimated travel time and what it saved against the input order."""
        if not np.isfinite(self.travel_time):
            return f"stroke order {self.method}: {len(self.order)} strokes"
        saved = self.input_time - self.travel_time
        share = saved / self.input_time if self.input_time > 0 else 0.0
        return (f"stroke order {self.method}: {len(self.order)} strokes, estimated joint-space travel "
                f"{self.travel_time:.2f} s (input order {self.input_time:.2f} s, saved {saved:.2f} s, {share:.0%})"
                + (f"; {self.note}" if self.note else ""))


def input_order(count: int) -> StrokeOrder:
    """The strokes as given."""
    return StrokeOrder(order=np.arange(count), reverse=np.zeros(count, dtype=bool),
                       rotation=np.zeros(count, dtype=np.int64))


# ------------------------------------------------------------------------------- task space


def nearest_order(strokes: Sequence[np.ndarray], closed: Sequence[bool], start: np.ndarray) -> StrokeOrder:
    """Task-space nearest neighbour from ``start`` (m): closed strokes are entered at their nearest
    vertex (and rotated to start there), open ones at their nearer end. Ties: the lowest stroke index,
    then the first vertex. The candidates come from a k-d tree (:class:`~sawyer_trace.paths.tour.NearestFree`),
    the same answer as a scan over every candidate point, in ``O(K log K)``."""
    count = len(strokes)
    candidates, owner, vertex = [], [], []
    for i, (points, is_closed) in enumerate(zip(strokes, closed)):
        points = np.asarray(points, dtype=float)
        chosen = points if is_closed else points[[0, -1]]
        candidates.append(chosen)
        owner.append(np.full(len(chosen), i))
        vertex.append(np.arange(len(chosen)))
    points_all = np.vstack(candidates)
    owner_all = np.concatenate(owner)
    vertex_all = np.concatenate(vertex)
    sizes = np.bincount(owner_all, minlength=count)
    search = NearestFree(points_all, owner_all, 2.0, neighbours=8)
    position = np.asarray(start, dtype=float)
    here = -1  # the candidate point the tour is at (-1: the start)
    order, reverse = [], []
    rotation = np.zeros(count, dtype=np.int64)
    for _ in range(count):
        best_point = search.nearest(position, here)
        best, v = int(owner_all[best_point]), int(vertex_all[best_point])
        if closed[best]:
            rotation[best] = v
            reverse.append(False)
            position = np.asarray(strokes[best][v], dtype=float)
            here = best_point
        else:
            reverse.append(v == 1)
            position = np.asarray(strokes[best][0 if v == 1 else -1], dtype=float)
            here = best_point - v + (0 if v == 1 else 1)  # the stroke's other end
        order.append(best)
        search.retire(best, int(sizes[best]))
    return StrokeOrder(order=np.array(order, dtype=np.int64), reverse=np.array(reverse, dtype=bool),
                       rotation=rotation, method="nearest")
