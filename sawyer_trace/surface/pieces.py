"""The solid under a height surface ``z = height(x, y)`` (the membrane) as convex pieces a tip slides on.

A piece is the convex hull of ``(samples + 1)²`` surface points over a rectangular cell and the cell's corners
``depth`` below the floor, so its top is the upper hull of those points. Two rules keep the hull tops close to
the surface where a tip runs on them:

* **Seams between the strokes, never along one.** Where a stroke runs along a seam, the tip rests on two pieces
  at once, and their two contacts share its load unevenly (each facet's normal leans its own way): on
  draw-membrane that pushed the tip 0.1 mm across. The cell lines along y are laid so that every stroke runs
  along the middle of a row of cells (:func:`cell_lines`), the row's middle samples exactly on its line.
* **Cells halved where the hull leaves the surface.** Over a cell where the surface curves up the upper hull
  bridges above it (and below it where it curves down), by about ``w² κ / 8`` for a cell ``w`` wide. A cell
  is split, in two along x and in three along y (so a stroke stays on a row's middle), while its hull's top
  lies more than ``tolerance`` above or below the surface at any of ``(2 samples + 1)²`` points over it
  (:func:`height_pieces`).

Every grid line given as ``fixed`` (the membrane's creases, where it meets the flat notch) is a cell edge, so
no hull bridges a crease. Neighbouring cells of one size share their edge's surface points and join without a
step; where a halved cell meets a whole one the step is within the tolerance.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.spatial import ConvexHull

#: How many times a cell may be split (each split halves it along x and thirds it along y).
MAX_SPLITS = 4


def cell_lines(lo: float, hi: float, cell: float, fixed: Sequence[float] = (),
               centred: Sequence[float] = ()) -> np.ndarray:
    """Grid lines from ``lo`` to ``hi``, no two more than ``cell`` apart: each of ``fixed`` a line, each of
    ``centred`` the middle of a cell (as wide as ``cell``, narrower where a fixed line or the next centred value
    is nearer), the gaps between filled with equal cells."""
    anchors = sorted({lo, hi, *(float(f) for f in fixed if lo < f < hi)})
    inside = sorted(float(c) for c in centred if lo < c < hi)
    lines = set(anchors)
    for k, c in enumerate(inside):
        neighbours = [abs(c - a) for a in anchors]
        neighbours += [abs(c - o) / 2 for j, o in enumerate(inside) if j != k]  # half-way to the next stroke
        half = min([cell / 2, *neighbours])
        if half > 1e-9:
            lines |= {c - half, c + half}
    ordered = np.array(sorted(lines))
    ordered = ordered[np.concatenate([[True], np.diff(ordered) > 1e-9])]
    out = [ordered[:1]]
    for a, b in zip(ordered[:-1], ordered[1:]):
        n = max(int(np.ceil((b - a) / cell - 1e-9)), 1)
        out.append(np.linspace(a, b, n + 1)[1:])
    return np.concatenate(out)


def _points(height: Callable, box: tuple[float, float, float, float], samples: int) -> np.ndarray:
    xa, xb, ya, yb = box
    grid_x, grid_y = np.meshgrid(np.linspace(xa, xb, samples + 1), np.linspace(ya, yb, samples + 1))
    gx, gy = grid_x.ravel(), grid_y.ravel()
    return np.column_stack([gx, gy, np.asarray(height(gx, gy), dtype=float)])


def hull_gap(top: np.ndarray, bottom: float, height: Callable, box: tuple[float, float, float, float],
             samples: int) -> float:
    """Largest vertical distance (m) between the upper hull of the surface points ``top`` (over the cell
    ``box`` = x0, x1, y0, y1, with the cell's corners at ``bottom``) and the surface, at ``(2 samples + 1)²``
    points over the cell."""
    xa, xb, ya, yb = box
    corners = np.array([[xa, ya, bottom], [xb, ya, bottom], [xa, yb, bottom], [xb, yb, bottom]])
    hull = ConvexHull(np.vstack([top, corners]))
    up = hull.equations[hull.equations[:, 2] > 1e-12]  # n·p + d = 0 with n pointing out of the solid
    probe = _points(height, box, 2 * samples)
    z = (-(up[:, :1] * probe[:, 0] + up[:, 1:2] * probe[:, 1] + up[:, 3:]) / up[:, 2:3]).min(axis=0)
    return float(np.abs(z - probe[:, 2]).max())


def height_pieces(height: Callable, xs: np.ndarray, ys: np.ndarray, floor: float, depth: float,
                  tolerance: float = np.inf, rows: Sequence[float] = (), samples: int = 2) -> list[np.ndarray]:
    """Convex pieces of the solid under ``height`` over the grid of cell lines ``xs`` by ``ys`` (each from
    :func:`cell_lines`): for each cell, the points of its piece ``((samples + 1)² + 4, 3)``, the surface's over the
    cell and its corners ``depth`` below ``floor``. A cell over one of ``rows`` (the y of a stroke) whose hull top
    lies more than ``tolerance`` from the surface is split, up to :data:`MAX_SPLITS` times (the cells a tip never
    runs over stay whole); cells where the surface lies on ``floor`` are left out (the floor is one box under
    them)."""
    bottom = floor - depth
    pieces: list[np.ndarray] = []
    todo = [((xa, xb, ya, yb), 0) for ya, yb in zip(ys[:-1], ys[1:]) for xa, xb in zip(xs[:-1], xs[1:])]
    while todo:
        box, splits = todo.pop(0)
        top = _points(height, box, samples)
        if not (top[:, 2] > floor + 1e-9).any():
            continue
        run_over = any(box[2] < r < box[3] for r in rows)
        if run_over and splits < MAX_SPLITS and hull_gap(top, bottom, height, box, samples) > tolerance:
            xa, xb, ya, yb = box
            xm = np.linspace(xa, xb, 3)
            ym = np.linspace(ya, yb, 4)
            todo[:0] = [((x0, x1, y0, y1), splits + 1) for y0, y1 in zip(ym[:-1], ym[1:])
                        for x0, x1 in zip(xm[:-1], xm[1:])]
            continue
        xa, xb, ya, yb = box
        corners = np.array([[xa, ya], [xb, ya], [xa, yb], [xb, yb]])
        pieces.append(np.vstack([top, np.column_stack([corners, np.full(4, bottom)])]))
    return pieces
