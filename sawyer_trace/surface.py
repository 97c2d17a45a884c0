"""The surfaces the pen draws on, as geometry: where they are, their normals, how far a point is above them.

* :class:`PlaneSurface`: a flat board, the plane through ``point`` with unit ``normal``:
  ``d(p) = (p - point) . normal``;
* :class:`HeightSurface`: a surface ``z = h(x, y)`` (the membrane), normal ``(-h_x, -h_y, 1) / |.|`` from
  one-sided differences, distance to first order ``(p_z - h(p_x, p_y)) n_z``.

:func:`contact_surface` is a scenario's surface (the same one :func:`sawyer_trace.world.add_tracing_surface`
adds to the MuJoCo model as a collision body): the membrane's height (:func:`surface_height`) for the membrane,
else the mapping plane through the image origin, the shape's centre, or the first trace point.
:data:`CONTACT_BIT` is the collision bit the pen's tip and the drawing surface share.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sawyer_trace.paths.mapping import plane_frame as mapping_plane_frame
from sawyer_trace.pathtypes import Kind, TaskPath
from sawyer_trace.reference import SurfaceReference
from sawyer_trace.rotations import mat_to_quat
from sawyer_trace.scenario import MappingConfig, Scenario

#: The collision bit the tip and the drawing surface share (the robot's geoms use bit 1).
CONTACT_BIT = 2



@dataclass(frozen=True)
class PlaneSurface:
    """A flat board: the plane through ``point`` with unit ``normal`` (m, world)."""

    point: np.ndarray
    normal: np.ndarray

    def normals(self, points: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.normal, np.shape(points)).copy()

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance (m) of each point above the plane (negative below)."""
        return (np.asarray(points, dtype=float) - self.point) @ self.normal


@dataclass(frozen=True)
class HeightSurface:
    """A surface ``z = height(x, y)`` (the membrane); normals from one-sided differences of ``height``."""

    height: Callable[[np.ndarray, np.ndarray], np.ndarray]
    step: float = 0.0005  # m: about the tip's radius, the scale the tip feels the surface at

    def gradient(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The surface slope: of the one-sided differences along each axis, the smaller in size. Where the
        surface is smooth they agree (to ``step`` times its curvature); on a crease (the membrane's boundary,
        where it meets the flat) this is the flatter side, the face a tip coming down from above rests on."""
        h = self.step
        z = self.height(x, y)

        def smaller(ahead, behind):
            return np.where(np.abs(ahead) <= np.abs(behind), ahead, behind)

        gx = smaller((self.height(x + h, y) - z) / h, (z - self.height(x - h, y)) / h)
        gy = smaller((self.height(x, y + h) - z) / h, (z - self.height(x, y - h)) / h)
        return gx, gy

    def normals(self, points: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(np.asarray(points, dtype=float))
        gx, gy = self.gradient(p[:, 0], p[:, 1])
        n = np.column_stack([-gx, -gy, np.ones(len(p))])
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance (m) above the surface, to first order: the height above it times the normal's z."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        return (p[:, 2] - self.height(p[:, 0], p[:, 1])) * self.normals(p)[:, 2]


def surface_height(reference):
    """The membrane's height, extended beyond its footprint by its boundary value (the box floor)."""
    floor = float(np.nanmin(reference.grid_z))
    x0, x1 = float(reference.grid_x.min()), float(reference.grid_x.max())
    y0, y1 = float(reference.grid_y.min()), float(reference.grid_y.max())

    def height(x, y):
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        z = reference.height(np.clip(x, x0, x1), np.clip(y, y0, y1))
        return np.where(inside, np.nan_to_num(z, nan=floor), floor)

    return height


def plane_frame(mapping: MappingConfig) -> tuple[np.ndarray, np.ndarray]:
    """The mapping plane's frame: rotation (columns ``u_axis``, ``n x u_axis``, the normal ``n`` on the tool's
    side: :func:`sawyer_trace.paths.mapping.plane_frame`) and its quaternion (w, x, y, z)."""
    rotation = mapping_plane_frame(mapping)
    return rotation, mat_to_quat(rotation)


def contact_surface(scenario: Scenario, task_path: TaskPath) -> PlaneSurface | HeightSurface:
    """The surface the pen draws on, as geometry for the planner (the one
    :func:`sawyer_trace.world.add_tracing_surface` adds)."""
    kind = scenario.source.kind
    reference = task_path.reference
    if kind == "membrane" and isinstance(reference, SurfaceReference):
        return HeightSurface(surface_height(reference))
    rotation, _ = plane_frame(scenario.mapping)
    if kind == "image":
        point = np.asarray(scenario.mapping.origin, dtype=float)
    elif kind in ("circle", "rectangle", "spiral"):
        point = np.asarray(scenario.source.shape.centre, dtype=float)
    else:  # CSV, SVG, text: the board lies under the path's first trace point, in the mapping plane
        point = np.asarray(task_path.position)[np.asarray(task_path.kind) == Kind.TRACE][0]
    return PlaneSurface(point=point, normal=rotation[:, 2].copy())
