"""Ordered boundaries -> a full task path: approach, hover (lift) points, trace.

Given world boundaries (strokes) ``B_0 .. B_{K-1}`` (closed loops or open polylines: every
stroke is pen-down at its first point and pen-up at its last, so strokes need not be closed), an "up"
unit vector ``n``, hover height ``h`` and approach settings, the path is:

1. **Approach** (``APPROACH``, segment -1): ``N = approach_points`` points equally spaced on
   the line from the start ``A`` towards the first hover point ``H_0``:
   ``A + (H_0 - A) * k / N`` for ``k = 0 .. N-1`` (``H_0`` itself follows as a travel point).
   ``A`` is ``approach_height * n`` above the mapping origin (``approach_from = "origin"``)
   or above the first trace point (``"first"``).
2. For each boundary ``b``: a hover point ``B_b[0] + h n`` (``TRAVEL``, segment b), the trace
   points (``TRACE``, segment b; a closed loop repeats its first point at the end), and a
   hover point above the last trace point (``TRAVEL``, segment b). Moving from one boundary's
   last hover point to the next one's first is the travel between boundaries. With ``h = 0``
   there are no hover points.

The order of the boundaries is decided before (:mod:`sawyer_trace.paths.order`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sawyer_trace.pathtypes import Kind, TaskPath
from sawyer_trace.reference import PolylineReference, SurfaceReference
from sawyer_trace.scenario import MappingConfig


def approach_start(mapping: MappingConfig, first_point: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Where the approach begins: ``approach_height`` along ``up`` from the origin or the first point."""
    base = np.asarray(mapping.origin, dtype=float) if mapping.approach_from == "origin" else np.asarray(first_point)
    return base + mapping.approach_height * np.asarray(up, dtype=float)


def compose_path(boundaries: Sequence[np.ndarray], closed: Sequence[bool], mapping: MappingConfig,
                 up: np.ndarray, quat: np.ndarray,
                 reference: PolylineReference | SurfaceReference | None,
                 quats: Sequence[np.ndarray] | None = None) -> TaskPath:
    """Assemble the :class:`TaskPath` (structure in the module docstring).

    ``boundaries[b]`` is ``(M_b, 3)`` metres in traversal order; ``up`` the unit hover direction;
    ``quat`` the tool orientation ``(w, x, y, z)`` for every waypoint, or per-trace-point
    orientations in ``quats[b]`` ``(M_b, 4)`` (hover points take their neighbour's).
    """
    if not boundaries:
        raise ValueError("compose_path needs at least one boundary")
    up = np.asarray(up, dtype=float)
    h = mapping.hover_height
    positions, orientations, kinds, segments = [], [], [], []

    def add(points: np.ndarray, q: np.ndarray, kind: Kind, segment: int) -> None:
        points = np.atleast_2d(points)
        positions.append(points)
        orientations.append(np.broadcast_to(q, (len(points), 4)))
        kinds.append(np.full(len(points), int(kind), dtype=np.int8))
        segments.append(np.full(len(points), segment, dtype=np.int64))

    traces = []
    for b, (points, is_closed) in enumerate(zip(boundaries, closed)):
        q = np.asarray(quat, dtype=float) if quats is None else np.asarray(quats[b], dtype=float)
        if is_closed:
            points = np.vstack([points, points[:1]])
            q = q if q.ndim == 1 else np.vstack([q, q[:1]])
        traces.append((points, q))

    first_points, first_q = traces[0]
    n_approach = mapping.approach_points
    if n_approach > 0:
        a = approach_start(mapping, first_points[0], up)
        target = first_points[0] + h * up
        fractions = np.arange(n_approach)[:, None] / n_approach
        add(a + (target - a) * fractions, first_q if first_q.ndim == 1 else first_q[0], Kind.APPROACH, -1)

    for b, (points, q) in enumerate(traces):
        q_first = q if q.ndim == 1 else q[0]
        q_last = q if q.ndim == 1 else q[-1]
        if h > 0:
            add(points[0] + h * up, q_first, Kind.TRAVEL, b)
        add(points, q, Kind.TRACE, b)
        if h > 0:
            add(points[-1] + h * up, q_last, Kind.TRAVEL, b)

    return TaskPath(position=np.vstack(positions), quat=np.vstack(orientations), kind=np.concatenate(kinds),
                    segment=np.concatenate(segments), reference=reference)
