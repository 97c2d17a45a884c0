"""The geometric shape a path traces, kept beside the waypoints for fidelity metrics.

* :class:`PolylineReference`: boundaries as world polylines (image outlines,
  parametric shapes, CSV traces). ``distance`` is the Euclidean distance from
  each point to the nearest point on any of the polylines (segments included,
  not only vertices).
* :class:`SurfaceReference`: a height field ``z = h(x, y)`` (the membrane).
  ``distance`` is the *vertical* distance ``|z - h(x, y)|``.

All lengths are metres in the world frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


def polyline_segments(polyline: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Start points and direction vectors ``(S, D)`` of a polyline's segments (closing one included)."""
    polyline = np.asarray(polyline, dtype=float)
    ends = np.roll(polyline, -1, axis=0) if closed else polyline[1:]
    starts = polyline if closed else polyline[:-1]
    return starts, ends - starts


#: Points per nearest-point query batch (a million-point query would otherwise hold GBs of temporaries).
QUERY_BATCH = 8192


class PolylineIndex:
    """Nearest-point queries against fixed polylines: the segments and a k-d tree over their midpoints.

    For a segment ``a + t d``, ``t in [0, 1]``, the nearest point to ``p`` has
    ``t = clip((p - a)·d / |d|², 0, 1)``. Exact, without testing every segment:
    the tree gives the ``k`` segments with the nearest midpoints ``m_s`` and the
    best distance ``d*`` among them; since ``dist(p, s) >= |p - m_s| - L_s / 2``,
    only segments whose midpoint lies within ``d* + max L / 2`` can be nearer, so
    a point is settled once its ``k``-th nearest midpoint is farther than that
    (``k`` grows until every point is settled). Build it once, query it many times.
    """

    def __init__(self, polylines: list[np.ndarray] | tuple, closed: list[bool] | tuple):
        from scipy.spatial import cKDTree

        starts, dirs = [], []
        for line, is_closed in zip(polylines, closed):
            line = np.asarray(line, dtype=float)
            if len(line) == 1:
                s, d = line, np.zeros_like(line)
            else:
                s, d = polyline_segments(line, is_closed)
            starts.append(s)
            dirs.append(d)
        self.a = np.concatenate(starts)
        self.d = np.concatenate(dirs)
        dd = np.einsum("ij,ij->i", self.d, self.d)
        self.dd = np.where(dd > 0, dd, 1.0)
        self.tree = cKDTree(self.a + self.d / 2)
        self.reach = float(np.sqrt(dd.max())) / 2
        self._a = [np.ascontiguousarray(c) for c in self.a.T]  # per coordinate, for gathers of (K, k)
        self._d = [np.ascontiguousarray(c) for c in self.d.T]

    def _distances(self, points: np.ndarray, near: np.ndarray) -> np.ndarray:
        """Distance from each point ``(K, D)`` to the nearest of its candidate segments ``near`` ``(K, k)``:
        ``|p - (a + clip((p - a)·d / |d|², 0, 1) d)|``, coordinate by coordinate on ``(K, k)`` arrays (a
        gather of each coordinate, then in place); the square root is taken of the smallest squared
        distance (it is monotonic)."""
        columns = [(points[:, j:j + 1], a[near], d[near]) for j, (a, d) in enumerate(zip(self._a, self._d))]
        t = None
        for p, a, d in columns:
            term = p - a
            term *= d
            t = term if t is None else np.add(t, term, out=t)
        t /= self.dd[near]
        np.clip(t, 0.0, 1.0, out=t)
        squared = None
        for p, a, d in columns:
            d *= t
            d += a
            np.subtract(p, d, out=d)
            d *= d
            squared = d if squared is None else np.add(squared, d, out=squared)
        assert squared is not None  # one column per coordinate, D >= 1
        return np.sqrt(squared.min(axis=1))

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each of ``points`` ``(K, D)`` to the nearest point on any of the polylines
        (in batches of :data:`QUERY_BATCH` points: the same result in bounded memory)."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        if len(points) <= QUERY_BATCH:
            return self._distance(points)
        return np.concatenate([self._distance(points[i:i + QUERY_BATCH]) for i in range(0, len(points), QUERY_BATCH)])

    def _distance(self, points: np.ndarray) -> np.ndarray:
        out = np.empty(len(points))
        todo = np.arange(len(points))
        n = len(self.a)
        k = min(4, n)  # most points of a traced path settle with their 4 nearest midpoints
        while len(todo):
            radius, near = self.tree.query(points[todo], k=k)
            best = self._distances(points[todo], near.reshape(len(todo), -1))
            if k == n:
                out[todo] = best
                break
            settled = radius.reshape(len(todo), -1)[:, -1] > best + self.reach
            out[todo[settled]] = best[settled]
            todo = todo[~settled]
            k = min(4 * k, n)
        return out


    def distance_guided(self, points: np.ndarray, guide: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The distances of ``points`` and of ``guide`` ``(K, D)`` (row by row close to them: the end effector
        and its reference), from one tree query of ``guide``: as :meth:`distance` gives them, bit for bit.

        A segment outside the guide's ``k`` nearest midpoints has ``|g − m_s| ≥ r_k``, so for the point ``p``
        of the same row, ``e = |p − g|`` from its guide, ``dist(p, s) ≥ r_k − e − L/2``; a point whose best
        candidate is nearer than that has its nearest segment among the candidates, and the same distance
        (each candidate's is computed alike, the minimum is the same). Rows not settled that way are
        measured by :meth:`distance`."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        guide = np.atleast_2d(np.asarray(guide, dtype=float))
        if len(points) > QUERY_BATCH or len(points) != len(guide) or not len(points):
            return self.distance(points), self.distance(guide)
        k = min(4, len(self.a))
        radius, near = self.tree.query(guide, k=k)
        radius, near = radius.reshape(len(guide), -1)[:, -1], near.reshape(len(guide), -1)
        off = np.linalg.norm(points - guide, axis=1)
        out = self._distances(points, near), self._distances(guide, near)
        if k == len(self.a):
            return out
        for values, slack, rows in ((out[0], off, points), (out[1], 0.0, guide)):
            open_ = np.flatnonzero(radius - slack <= values + self.reach)
            if len(open_):
                values[open_] = self._distance(rows[open_])
        return out


def point_polyline_distance(points: np.ndarray, polylines: list[np.ndarray] | tuple,
                            closed: list[bool] | tuple) -> np.ndarray:
    """Distance from each of ``points`` ``(K, D)`` to the nearest point on any polyline (see PolylineIndex)."""
    return PolylineIndex(polylines, closed).distance(points)


def symmetric_hausdorff(a: np.ndarray, b: np.ndarray, closed_a: bool = True, closed_b: bool = True) -> float:
    """Symmetric Hausdorff distance between two polylines (vertices of each to the segments of the other).

    ``max(max_i dist(a_i, B), max_j dist(b_j, A))``. With vertices as dense as the
    polylines' curvature requires, this is the Hausdorff distance of the curves.
    """
    ab = point_polyline_distance(a, [b], [closed_b]).max()
    ba = point_polyline_distance(b, [a], [closed_a]).max()
    return float(max(ab, ba))


@dataclass(frozen=True, eq=False)
class PolylineReference:
    """Boundaries as world polylines: ``boundaries[i]`` is ``(M_i, 3)`` metres, ``closed[i]`` says
    whether the last vertex joins the first. Index ``i`` is the path's segment index."""

    boundaries: tuple[np.ndarray, ...]
    closed: tuple[bool, ...]

    def _index(self, segment: int | None) -> PolylineIndex:
        """The nearest-point index of all boundaries (``None``) or of one, built on first use."""
        cache = self.__dict__.setdefault("_indices", {})
        if segment not in cache:
            if segment is None:
                cache[segment] = PolylineIndex(self.boundaries, self.closed)
            else:
                cache[segment] = PolylineIndex([self.boundaries[segment]], [self.closed[segment]])
        return cache[segment]

    def distance(self, points: np.ndarray, segment: int | None = None) -> np.ndarray:
        """Distance (m) from each point ``(K, 3)`` to the nearest point on the boundaries
        (all of them, or only boundary ``segment``)."""
        return self._index(segment).distance(points)

    def distance_guided(self, points: np.ndarray, guide: np.ndarray, segment: int | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
        """The distances (m) of ``points`` and of ``guide`` (row by row near them) to the boundaries, as
        :meth:`distance` gives them, from one query (see :meth:`PolylineIndex.distance_guided`)."""
        return self._index(segment).distance_guided(points, guide)

    def distance_from_boundary(self, segment: int, points: np.ndarray, closed: bool = False) -> np.ndarray:
        """Distance (m) from each vertex of boundary ``segment`` to the polyline through ``points``."""
        return point_polyline_distance(self.boundaries[segment], [points], [closed])

    def hausdorff(self, points: np.ndarray, segment: int, closed: bool | None = None) -> float:
        """Symmetric Hausdorff distance (m) between a traced polyline ``points`` ``(K, 3)`` and
        boundary ``segment``; ``closed`` says whether ``points`` is a loop (default: as the boundary)."""
        is_closed = self.closed[segment] if closed is None else closed
        to_boundary = self.distance(points, segment).max()
        return float(max(to_boundary, self.distance_from_boundary(segment, points, is_closed).max()))


@dataclass(frozen=True, eq=False)
class SurfaceReference:
    """A height field ``z = height(x, y)`` in world metres, with a grid for plots.

    ``grid_x``, ``grid_y``, ``grid_z`` are equal-shape 2-D arrays (metres) of the
    surface sampled on a regular grid (rows along world y, columns along world x).
    """

    height: Callable[[np.ndarray, np.ndarray], np.ndarray]
    grid_x: np.ndarray
    grid_y: np.ndarray
    grid_z: np.ndarray

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Vertical distance ``|z - height(x, y)|`` (m) of each point ``(K, 3)`` from the surface.

        A point just outside the grid's footprint (a tool tracing the edge of the
        surface, off by a tracking error) is measured against the nearest edge:
        its x, y are clipped to the footprint first.
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        x = np.clip(points[:, 0], self.grid_x.min(), self.grid_x.max())
        y = np.clip(points[:, 1], self.grid_y.min(), self.grid_y.max())
        return np.abs(points[:, 2] - self.height(x, y))
