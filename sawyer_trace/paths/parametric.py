"""Parametric shapes for quick runs: circle, rectangle, spiral (world metres).

Each shape lies in the plane through ``centre`` spanned by the mapping's ``u_axis``
(``e1``) and ``e2 = n x e1`` (``n`` the plane normal on the tool's side,
:func:`~sawyer_trace.paths.mapping.plane_normal`: world +z with the defaults, and ``e2`` world
+x), and turns counter-clockwise about ``n`` unless ``direction = "cw"``:

* circle: ``c + r (cos t e1 + sin t e2)``, closed;
* rectangle: sides ``width`` along ``e1`` and ``height`` along ``e2``, centred on ``c``, closed,
  starting at the corner ``c − width/2 e1 − height/2 e2``;
* spiral (Archimedean, open): ``ρ(t) = r_in + (r − r_in) t / (2π turns)``, ``t ∈ [0, 2π turns]``,
  ``c + ρ(t) (cos t e1 + sin t e2)``.

The trace points are spaced ``spacing`` apart by arc length (see
:func:`~sawyer_trace.paths.resample.resample`); the reference polyline is the same shape
sampled 16 times more densely (the circle: its chord error is then below ``r (π / 16n)² / 2``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sawyer_trace.paths.mapping import plane_normal
from sawyer_trace.paths.resample import resample
from sawyer_trace.scenario import MappingConfig, ShapeConfig

REFERENCE_REFINEMENT = 16


@dataclass(frozen=True, eq=False)
class ParametricShape:
    """A shape's trace points ``(M, 3)``, its dense reference polyline ``(R, 3)`` and whether it is closed."""

    trace: np.ndarray
    reference: np.ndarray
    closed: bool


def _frame(config: ShapeConfig, mapping: MappingConfig, direction: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    e1 = np.asarray(mapping.u_axis, dtype=float)
    e2 = np.cross(plane_normal(mapping), e1)
    return np.asarray(config.centre, dtype=float), e1, (e2 if direction == "ccw" else -e2)


def _in_plane(centre: np.ndarray, e1: np.ndarray, e2: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return centre + a[:, None] * e1 + b[:, None] * e2


def circle(config: ShapeConfig, mapping: MappingConfig, spacing: float, direction: str = "ccw") -> ParametricShape:
    """A circle of ``config.radius`` with ``n = max(round(2πr / spacing), 3)`` equally spaced points."""
    c, e1, e2 = _frame(config, mapping, direction)
    n = max(int(round(2 * np.pi * config.radius / spacing)), 3)

    def points(count: int) -> np.ndarray:
        t = 2 * np.pi * np.arange(count) / count
        return _in_plane(c, e1, e2, config.radius * np.cos(t), config.radius * np.sin(t))

    return ParametricShape(trace=points(n), reference=points(n * REFERENCE_REFINEMENT), closed=True)


def rectangle(config: ShapeConfig, mapping: MappingConfig, spacing: float, direction: str = "ccw") -> ParametricShape:
    """A ``width`` x ``height`` rectangle; the reference is its four corners (exact)."""
    c, e1, e2 = _frame(config, mapping, direction)
    hw, hh = config.width / 2, config.height / 2
    corners = _in_plane(c, e1, e2, np.array([-hw, hw, hw, -hw]), np.array([-hh, -hh, hh, hh]))
    return ParametricShape(trace=resample(corners, spacing, closed=True), reference=corners, closed=True)


def spiral(config: ShapeConfig, mapping: MappingConfig, spacing: float, direction: str = "ccw") -> ParametricShape:
    """An Archimedean spiral from ``inner_radius`` out to ``radius`` over ``turns`` turns (open)."""
    c, e1, e2 = _frame(config, mapping, direction)
    total = 2 * np.pi * config.turns
    mean_radius = 0.5 * (config.inner_radius + config.radius)
    n = max(int(round(total * mean_radius / spacing)), 2)
    t = np.linspace(0.0, total, n * REFERENCE_REFINEMENT * 4 + 1)
    rho = config.inner_radius + (config.radius - config.inner_radius) * t / total
    dense = _in_plane(c, e1, e2, rho * np.cos(t), rho * np.sin(t))
    return ParametricShape(trace=resample(dense, spacing, closed=False), reference=dense, closed=False)


SHAPES = {"circle": circle, "rectangle": rectangle, "spiral": spiral}
