"""The task-space path: every waypoint's pose, its kind and the boundary it belongs to.

A :class:`TaskPath` is what the shape sources (:mod:`sawyer_trace.paths`)
produce and what the IK stage consumes. It lives outside ``paths/`` so the
later stages (plan, simulation, metrics) use it without loading the shape
sources and OpenCV. Positions are metres in the world frame (the robot's base
frame: robot at the origin, x forward, z up); orientations are unit
quaternions in MuJoCo order ``w, x, y, z``.

Every waypoint has a :class:`Kind`:

* ``APPROACH`` (0): the straight descent from the start pose to the first hover
  point; its ``segment`` is ``-1``;
* ``TRAVEL`` (1): hover (lift) points above the start and end of each boundary;
  the arm moves between boundaries through them; ``segment`` is the boundary
  they belong to;
* ``TRACE`` (2): points on the shape itself; ``segment`` is the boundary index.

so that metrics can judge the trace alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from sawyer_trace.reference import PolylineReference, SurfaceReference

#: The exact shape a path traces, for fidelity metrics.
Reference = PolylineReference | SurfaceReference


class Kind(IntEnum):
    """What a waypoint is for (stored as ``int8`` in :attr:`TaskPath.kind`)."""

    APPROACH = 0
    TRAVEL = 1
    TRACE = 2


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.array(array, copy=True)
    array.setflags(write=False)
    return array


def trace_segments(kind: np.ndarray, segment: np.ndarray) -> np.ndarray:
    """(N-1,) bool: True where waypoint i → i+1 runs along one traced boundary."""
    kind = np.asarray(kind)
    segment = np.asarray(segment)
    return (kind[1:] == Kind.TRACE) & (kind[:-1] == Kind.TRACE) & (segment[1:] == segment[:-1])


@dataclass(frozen=True, eq=False)
class TaskPath:
    """An ordered list of task-space waypoints.

    Attributes:
        position: ``(N, 3)`` float, metres, world frame.
        quat: ``(N, 4)`` float, unit quaternions ``w, x, y, z`` (MuJoCo order), world frame.
        kind: ``(N,)`` int8, values of :class:`Kind`.
        segment: ``(N,)`` int64, boundary index of trace points and of the hover points
            belonging to that boundary; ``-1`` for the approach.
        reference: the shape itself, for fidelity metrics: a
            :class:`~sawyer_trace.reference.PolylineReference` (image, parametric, SVG, text and CSV
            shapes) or a :class:`~sawyer_trace.reference.SurfaceReference` (membrane);
            ``None`` for a path read back from a CSV file.
    """

    position: np.ndarray
    quat: np.ndarray
    kind: np.ndarray
    segment: np.ndarray
    reference: Reference | None = None

    def __post_init__(self) -> None:
        position = np.asarray(self.position, dtype=float)
        n = len(position)
        quat = np.asarray(self.quat, dtype=float)
        kind = np.asarray(self.kind).astype(np.int8)
        segment = np.asarray(self.segment).astype(np.int64)
        if position.shape != (n, 3) or quat.shape != (n, 4) or kind.shape != (n,) or segment.shape != (n,):
            raise ValueError(f"TaskPath arrays disagree: position {position.shape}, quat {quat.shape}, "
                             f"kind {kind.shape}, segment {segment.shape}")
        if not set(np.unique(kind)) <= {int(k) for k in Kind}:
            raise ValueError(f"TaskPath.kind has values outside {[int(k) for k in Kind]}")
        norms = np.linalg.norm(quat, axis=1)
        if n and not np.all(np.abs(norms - 1.0) < 1e-6):
            raise ValueError("TaskPath.quat must hold unit quaternions (w, x, y, z)")
        object.__setattr__(self, "position", _frozen(position))
        object.__setattr__(self, "quat", _frozen(quat))
        object.__setattr__(self, "kind", _frozen(kind))
        object.__setattr__(self, "segment", _frozen(segment))

    def __len__(self) -> int:
        return len(self.position)

    @property
    def n_segments(self) -> int:
        """Number of boundaries (trace segments)."""
        traced = self.segment[self.kind == Kind.TRACE]
        return int(traced.max()) + 1 if traced.size else 0

    def counts(self) -> dict[Kind, int]:
        """Number of waypoints of each kind."""
        return {k: int(np.count_nonzero(self.kind == k)) for k in Kind}

    def trace(self, segment: int) -> np.ndarray:
        """The ``(M, 3)`` trace points of one boundary, in path order (metres)."""
        return self.position[(self.kind == Kind.TRACE) & (self.segment == segment)]

    def length(self, trace_only: bool = False) -> float:
        """Polyline length in metres: of the whole path, or (``trace_only``) summed over the
        steps between consecutive trace points of the same boundary."""
        steps = np.linalg.norm(np.diff(self.position, axis=0), axis=1)
        if trace_only:
            steps = steps[trace_segments(self.kind, self.segment)]
        return float(steps.sum())
