"""The surfaces the pen draws on, as geometry: where they are, their normals, how far a point is above them.

* :class:`PlaneSurface`: a flat board, the plane through ``point`` with unit ``normal``:
  ``d(p) = (p - point) . normal``;
* :class:`HeightSurface`: a surface ``z = h(x, y)`` (the membrane), normal ``(-h_x, -h_y, 1) / |.|`` from
  one-sided differences, distance to first order ``(p_z - h(p_x, p_y)) n_z``.

* :class:`SphereSurface`, :class:`CylinderSurface`: the fixed analytic parts of ``[surface]``, exact;
* :class:`MeshSurface`: a triangle mesh (your part), distance to its closest point and smooth normals.

:data:`CONTACT_BIT` is the collision bit the pen's tip and the drawing surface share.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sawyer_trace.paths.mapping import plane_frame as mapping_plane_frame
from sawyer_trace.rotations import mat_to_quat
from sawyer_trace.scenario import MappingConfig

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


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


@dataclass(frozen=True)
class SphereSurface:
    """The outside of a sphere of ``radius`` about ``centre`` (m): exact distance and normal."""

    centre: np.ndarray
    radius: float

    def normals(self, points: np.ndarray) -> np.ndarray:
        return _unit(np.atleast_2d(np.asarray(points, dtype=float)) - self.centre)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(np.asarray(points, dtype=float))
        return np.linalg.norm(p - self.centre, axis=1) - self.radius

    def raycast(self, origins: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First hit of rays from ``origins`` (K, 3) along unit ``direction`` (K, 3) on the outside: points
        (K, 3) and a hit mask (K,)."""
        o = np.atleast_2d(origins) - self.centre
        d = np.broadcast_to(direction, o.shape)
        b = np.einsum("ij,ij->i", o, d)
        disc = b * b - (np.einsum("ij,ij->i", o, o) - self.radius ** 2)
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        hit = (disc >= 0) & (t >= 0)
        return np.atleast_2d(origins) + t[:, None] * d, hit


@dataclass(frozen=True)
class CylinderSurface:
    """The side of a cylinder of ``radius`` about the axis through ``centre`` along unit ``axis`` (m), ``length``
    long (its end caps are not drawn on): exact distance to the side and its normal."""

    centre: np.ndarray
    axis: np.ndarray
    radius: float
    length: float

    def _radial(self, points: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(np.asarray(points, dtype=float)) - self.centre
        return p - np.einsum("ij,j->i", p, self.axis)[:, None] * self.axis

    def normals(self, points: np.ndarray) -> np.ndarray:
        return _unit(self._radial(points))

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        return np.linalg.norm(self._radial(points), axis=1) - self.radius

    def raycast(self, origins: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First hit of rays on the side (within ``length``): points (K, 3), hit mask (K,)."""
        origins = np.atleast_2d(np.asarray(origins, dtype=float))
        d = np.broadcast_to(direction, origins.shape)
        o = origins - self.centre
        o_r = o - np.einsum("ij,j->i", o, self.axis)[:, None] * self.axis
        d_r = d - np.einsum("ij,j->i", d, self.axis)[:, None] * self.axis
        a = np.einsum("ij,ij->i", d_r, d_r)
        b = np.einsum("ij,ij->i", o_r, d_r)
        disc = b * b - a * (np.einsum("ij,ij->i", o_r, o_r) - self.radius ** 2)
        t = (-b - np.sqrt(np.maximum(disc, 0.0))) / np.maximum(a, 1e-12)
        points = origins + t[:, None] * d
        along = np.abs((points - self.centre) @ self.axis)
        return points, (disc >= 0) & (a > 1e-12) & (t >= 0) & (along <= self.length / 2)


#: Faces meeting at a sharper angle than this (deg) are a crease: a mesh's normals are not smoothed across it.
CREASE_DEG = 30.0


class MeshSurface:
    """A triangle mesh in world coordinates (a :class:`trimesh.Trimesh`): distance to its closest point, signed
    by the face normal there, and normals interpolated across each face from its corners' normals (smooth
    across the facets of a curved surface, not across a crease: :meth:`corner_normals`)."""

    def __init__(self, mesh):
        self.mesh = mesh
        self._query = None
        self._corners: np.ndarray | None = None

    def _closest(self, points: np.ndarray):
        import trimesh

        if self._query is None:
            self._query = trimesh.proximity.ProximityQuery(self.mesh)
        p = np.atleast_2d(np.asarray(points, dtype=float))
        closest, _, triangle = self._query.on_surface(p)
        return p, closest, np.asarray(triangle)

    def corner_normals(self) -> np.ndarray:
        """(F, 3, 3) the normal at each face's corners: the area-weighted mean of the normals of the faces at
        that vertex that lean less than :data:`CREASE_DEG` from the face's own (a crease, such as a cylinder's
        rim, keeps each side's normal)."""
        if self._corners is not None:
            return self._corners
        mesh = self.mesh
        faces, normals, area = np.asarray(mesh.faces), mesh.face_normals, mesh.area_faces
        incident = mesh.vertex_faces  # (V, K) face indices, padded with -1
        limit = np.cos(np.radians(CREASE_DEG))
        out = np.empty((len(faces), 3, 3))
        for start in range(0, len(faces), 2048):
            chunk = slice(start, start + 2048)
            own = normals[chunk]
            for j in range(3):
                near = incident[faces[chunk, j]]  # (C, K)
                n = normals[np.maximum(near, 0)]  # (C, K, 3)
                weight = np.where((near >= 0) & (np.einsum("ckd,cd->ck", n, own) >= limit),
                                  area[np.maximum(near, 0)], 0.0)
                out[chunk, j] = _unit(np.einsum("ck,ckd->cd", weight, n) + 1e-30 * own)
        self._corners = out
        return out

    def _normal_at(self, closest: np.ndarray, triangle: np.ndarray) -> np.ndarray:
        import trimesh

        corners = self.mesh.triangles[triangle]
        weights = trimesh.triangles.points_to_barycentric(corners, closest)
        return _unit(np.einsum("ij,ijk->ik", weights, self.corner_normals()[triangle]))

    def normals(self, points: np.ndarray) -> np.ndarray:
        _, closest, triangle = self._closest(points)
        return self._normal_at(closest, triangle)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        p, closest, triangle = self._closest(points)
        side = np.sign(np.einsum("ij,ij->i", p - closest, self.mesh.face_normals[triangle]))
        return np.linalg.norm(p - closest, axis=1) * np.where(side == 0, 1.0, side)

    def raycast(self, origins: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First hit of each ray on the mesh: points (K, 3) (NaN where missed), hit mask (K,)."""
        origins = np.atleast_2d(np.asarray(origins, dtype=float))
        d = np.ascontiguousarray(np.broadcast_to(direction, origins.shape))
        locations, ray, _ = self.mesh.ray.intersects_location(origins, d, multiple_hits=True)
        points = np.full(origins.shape, np.nan)
        if len(ray):
            t = np.einsum("ij,ij->i", locations - origins[ray], d[ray])
            order = np.lexsort((t, ray))  # per ray, the nearest hit first
            first = order[np.r_[True, np.diff(ray[order]) != 0]]
            points[ray[first]] = locations[first]
        return points, np.isfinite(points).all(axis=1)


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
