"""Polyline geometry shared by the sources: arc-length resampling and orientation.

Works on points of any dimension (pixels ``(M, 2)`` or metres ``(M, 3)``).
"""

from __future__ import annotations

import numpy as np


def arc_length(polyline: np.ndarray, closed: bool) -> np.ndarray:
    """Cumulative arc length at each vertex, plus the total as the last entry when ``closed``."""
    pts = np.asarray(polyline, dtype=float)
    if closed:
        pts = np.vstack([pts, pts[:1]])
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def resample(polyline: np.ndarray, spacing: float, closed: bool, min_points: int = 3) -> np.ndarray:
    """Points equally spaced by arc length along a polyline.

    With perimeter (or length) ``L`` the polyline is cut into ``n = max(round(L / spacing), 1)``
    equal pieces of length ``L / n``, so the actual spacing differs from ``spacing`` by at most
    ``spacing / (2 n)`` (under 1 % once ``n >= 50``). A closed polyline gives the ``n`` piece
    starts (the first point is not repeated; at least ``min_points``); an open one gives the
    ``n + 1`` piece ends, both end points included. Points lie on the input polyline (linear
    interpolation between vertices).
    """
    if spacing <= 0:
        raise ValueError("spacing must be positive")
    pts = np.asarray(polyline, dtype=float)
    s = arc_length(pts, closed)
    total = s[-1]
    if total == 0:
        raise ValueError("polyline has zero length")
    n = max(int(round(total / spacing)), 1)
    if closed:
        n = max(n, min_points)
        targets = np.arange(n) * (total / n)
        pts = np.vstack([pts, pts[:1]])
    else:
        targets = np.linspace(0.0, total, n + 1)
    # drop repeated vertices so that the arc-length parameter is strictly increasing
    keep = np.concatenate([[True], np.diff(s) > 0])
    s, pts = s[keep], pts[keep]
    return np.column_stack([np.interp(targets, s, pts[:, k]) for k in range(pts.shape[1])])


def vector_area(polygon: np.ndarray) -> np.ndarray:
    """Vector area ``½ Σ p_i × p_{i+1}`` of a closed 3-D polygon: its direction is the normal about
    which the vertices turn counter-clockwise, its length the enclosed area (for a planar loop)."""
    p = np.asarray(polygon, dtype=float)
    return 0.5 * np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)


def orient(polygon: np.ndarray, normal: np.ndarray, direction: str = "ccw") -> np.ndarray:
    """A closed 3-D polygon with its vertex order reversed if needed, so that it turns
    counter-clockwise (``"ccw"``) or clockwise (``"cw"``) seen from the tip of ``normal``."""
    turns_ccw = float(np.dot(vector_area(polygon), normal)) >= 0
    if turns_ccw != (direction == "ccw"):
        return np.ascontiguousarray(polygon[::-1])
    return polygon
