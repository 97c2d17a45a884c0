"""A 2-D drawing put onto a part (``mapping.project``), and the part's own 2-D coordinates for ink.png.

* ``along``: each point of the drawing (in its mapping plane) moves along ``mapping.project_direction``
  (default: the tool axis) to where that line first meets the part;
* ``wrap``: the mapping plane is rolled onto the side of a cylinder (``surface.kind = "cylinder"``, or a mesh
  around ``surface``'s local z axis through ``surface.position``): the plane is taken as tangent to the
  cylinder where the axis's perpendicular through ``mapping.origin`` meets it, the distance along the plane
  around the axis becomes arc length and the distance along the axis stays. A drawing that reads the right way
  round seen from the plane normal's tip reads the right way round from outside the cylinder.

The tool axis stays the mapping's (``mapping.tool_axis = "fixed"``) or turns onto the surface normal at each
point (``"normal"``, the least rotation from the fixed orientation). Points whose line misses the part, and
points whose normal leans more than ``mapping.tool_cone`` from the fixed tool axis (the part faces away from
the pen there), are not dropped: :func:`project_path` raises a :class:`~sawyer_trace.errors.UserError`
counting them and naming the first. Hover and approach points keep their distance from their stroke's end,
along the surface normal there.

:func:`flatten` is the inverse: world points on the part back to the mapping plane (the unrolled cylinder for
``wrap``), the frame ink.png is drawn in.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sawyer_trace.errors import UserError
from sawyer_trace.pathtypes import Kind, TaskPath
from sawyer_trace.reference import PolylineReference
from sawyer_trace.rotations import matrices_to_quats, quat_to_mat
from sawyer_trace.scenario import Scenario
from sawyer_trace.surface.parts import part_pose, part_surface

#: Rays of ``along`` start this far (m) behind the drawing's point.
RAY_BACK = 1.0


def _tool_rotation(scenario: Scenario) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    mapping = scenario.mapping
    if mapping.tool_quat is not None:
        w, x, y, z = mapping.tool_quat
        return Rotation.from_quat([x, y, z, w]).as_matrix()
    return Rotation.from_euler("ZYX", mapping.tool_euler_zyx).as_matrix()


def _wrap_frame(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """The cylinder's centre, axis, the outward radial and the tangent (axis x radial) at the origin, radius."""
    rotation, centre = part_pose(scenario.surface)
    axis = rotation[:, 2]
    offset = np.asarray(scenario.mapping.origin, dtype=float) - centre
    radial = offset - (offset @ axis) * axis
    if np.linalg.norm(radial) < 1e-9:
        raise UserError("mapping.origin lies on the cylinder's axis: put it on the side to wrap from",
                        field="mapping.origin")
    radial /= np.linalg.norm(radial)
    return centre, axis, radial, np.cross(axis, radial), float(scenario.surface.radius)


def _direction(scenario: Scenario) -> np.ndarray:
    given = scenario.mapping.project_direction
    d = _tool_rotation(scenario)[:, 2] if given is None else np.asarray(given, dtype=float)
    return d / np.linalg.norm(d)


def project_points(points: np.ndarray, scenario: Scenario, source: str | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points of the drawing (K, 3) on the part: points (K, 3), normals (K, 3), hit mask (K,)."""
    surface = part_surface(scenario.surface, source)
    points = np.atleast_2d(np.asarray(points, dtype=float))
    if scenario.mapping.project == "wrap":
        centre, axis, radial, tangent, radius = _wrap_frame(scenario)
        offset = points - centre
        angle = (offset @ tangent) / radius
        height = offset @ axis
        out = centre + height[:, None] * axis[None] + radius * (np.cos(angle)[:, None] * radial
                                                                + np.sin(angle)[:, None] * tangent)
        if scenario.surface.kind == "mesh":  # onto the mesh along the radial, from outside
            direction = -(out - centre - height[:, None] * axis)
            direction /= np.linalg.norm(direction, axis=1, keepdims=True)
            out, hit = surface.raycast(out - RAY_BACK * direction, direction)
        else:
            hit = np.abs(height) <= scenario.surface.length / 2
    else:
        direction = _direction(scenario)
        out, hit = surface.raycast(points - RAY_BACK * direction, direction)
    out = np.where(hit[:, None], out, points)
    return out, surface.normals(out), hit


#: Most halvings of one edge of a reference boundary by :func:`project_curve` (2^12 pieces).
MAX_HALVINGS = 12


def project_curve(points: np.ndarray, closed: bool, scenario: Scenario, source: str | None = None) -> np.ndarray:
    """A polyline of the drawing (K, 3) put onto the part as the curve it becomes, within ``source.tolerance``.

    A straight edge of the drawing becomes a curve on a curved part (a glyph's stroke wrapped round a mug), and
    the chord between its projected ends cuts under the surface by up to ``L² / 8R``: 0.2 mm for an 8 mm stroke
    on a 40 mm radius. So an edge is halved, and its middle projected, while that middle lies more than
    ``source.tolerance`` from the chord of the projected ends (at most :data:`MAX_HALVINGS` times): the curve
    the pen follows on the part, against which its shape error is measured.
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    if len(points) < 2:
        return project_points(points, scenario, source)[0]
    flat = np.vstack([points, points[:1]]) if closed else points
    world = project_points(flat, scenario, source)[0]
    tolerance = scenario.source.tolerance
    pending = np.arange(len(flat) - 1)  # edges not yet checked (an edge within the tolerance stays so)
    for _ in range(MAX_HALVINGS):
        middle = 0.5 * (flat[pending] + flat[pending + 1])
        onto = project_points(middle, scenario, source)[0]
        sag = np.linalg.norm(onto - 0.5 * (world[pending] + world[pending + 1]), axis=1)
        over = sag > tolerance
        split = pending[over]
        if not len(split):
            break
        flat = np.insert(flat, split + 1, middle[over], axis=0)
        world = np.insert(world, split + 1, onto[over], axis=0)
        first = split + np.arange(len(split))  # where each split edge's first half starts now
        pending = np.sort(np.r_[first, first + 1])
    return world[:-1] if closed else world


def flatten(scenario: Scenario) -> Callable[[np.ndarray], np.ndarray] | None:
    """World points on the part -> points of the mapping plane (the unrolled cylinder for ``wrap``); None
    where the drawing is not projected (module docstring)."""
    mapping = scenario.mapping
    if mapping.project == "none" or scenario.surface.kind == "auto":
        return None
    origin = np.asarray(mapping.origin, dtype=float)
    normal = np.cross(mapping.u_axis, mapping.v_axis)
    if mapping.project == "wrap":
        centre, axis, radial, tangent, radius = _wrap_frame(scenario)

        def unroll(points: np.ndarray) -> np.ndarray:
            offset = np.atleast_2d(points) - centre
            angle = np.arctan2(offset @ tangent, offset @ radial)
            return centre + (offset @ axis)[:, None] * axis + radius * radial + (radius * angle)[:, None] * tangent

        return unroll
    direction = _direction(scenario)

    def back(points: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(points)
        t = ((p - origin) @ normal) / (direction @ normal)
        return p - t[:, None] * direction

    return back


def _least_rotation(z_from: np.ndarray, z_to: np.ndarray) -> np.ndarray:
    """Rotations (K, 3, 3) turning ``z_from`` (3,) onto each unit ``z_to`` (K, 3) about their common normal."""
    axis = np.cross(z_from, z_to)
    s = np.linalg.norm(axis, axis=1)
    c = z_to @ z_from
    k = np.where(s[:, None] > 1e-12, axis / np.maximum(s, 1e-12)[:, None], 0.0)
    K = np.zeros((len(k), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 0] = -k[:, 2], k[:, 1], k[:, 2]
    K[:, 1, 2], K[:, 2, 0], K[:, 2, 1] = -k[:, 0], -k[:, 1], k[:, 0]
    return np.eye(3) + s[:, None, None] * K + (1 - c)[:, None, None] * (K @ K)


def project_path(path: TaskPath, scenario: Scenario, source: str | None = None) -> TaskPath:
    """``path`` (composed in the mapping plane) put onto the part: its trace points projected (module
    docstring), hover and approach points moved with their stroke's nearest trace point, the tool turned onto
    the normal with ``mapping.tool_axis = "normal"``, the reference boundaries projected too."""
    kind = np.asarray(path.kind)
    trace = np.flatnonzero(kind == Kind.TRACE)
    position = np.asarray(path.position, dtype=float).copy()
    if not len(trace):
        return path
    points, normals, hit = project_points(position[trace], scenario, source)
    fixed = _tool_rotation(scenario)
    cos_limit = np.cos(np.radians(scenario.mapping.tool_cone))
    facing = normals @ -fixed[:, 2]
    bad = ~hit | (facing < cos_limit - 1e-9)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        missed = int(np.count_nonzero(~hit))
        away = int(np.count_nonzero(hit & (facing < cos_limit - 1e-9)))
        where = np.round(position[trace][first], 4).tolist()
        raise UserError(f"{int(bad.sum())} of {len(trace)} trace points cannot be drawn on the part: {missed} miss "
                        f"it, {away} face away from the pen (normal over mapping.tool_cone = "
                        f"{scenario.mapping.tool_cone:g} deg from the tool axis); the first at {where}",
                        file=source, field="mapping.project")
    # every other point follows the trace point nearest to it in the path (its stroke's end, or the first)
    nearest = trace[np.clip(np.searchsorted(trace, np.arange(len(kind))), 0, len(trace) - 1)]
    before = trace[np.clip(np.searchsorted(trace, np.arange(len(kind))) - 1, 0, len(trace) - 1)]
    index = np.arange(len(kind))
    nearest = np.where(np.abs(before - index) < np.abs(nearest - index), before, nearest)
    slot = np.searchsorted(trace, nearest)
    lift = np.linalg.norm(position - position[nearest], axis=1)
    out = points[slot] + lift[:, None] * normals[slot]
    out[trace] = points
    quat = np.asarray(path.quat, dtype=float).copy()
    if scenario.mapping.tool_axis == "normal":
        turn = _least_rotation(fixed[:, 2], -normals[slot])
        current = np.array([quat_to_mat(q) for q in quat])
        quat = matrices_to_quats(turn @ current)
    reference = path.reference
    if isinstance(reference, PolylineReference):
        boundaries = tuple(project_curve(b, closed, scenario, source)
                           for b, closed in zip(reference.boundaries, reference.closed))
        reference = PolylineReference(boundaries=boundaries, closed=reference.closed)
    return TaskPath(position=out, quat=quat, kind=path.kind, segment=path.segment, reference=reference)
