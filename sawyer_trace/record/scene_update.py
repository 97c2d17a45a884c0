"""Foxglove SceneUpdate entities drawn from a MuJoCo model: the robot, the tracing surface, the path.

Every robot entity is one link: ``frame_id`` is the link name and
``frame_locked`` is true, so the viewer moves it with that frame's transform on
``/tf``; its primitives are the link's visual geoms with their poses in the
body frame (MuJoCo's ``geom_pos``/``geom_quat``). Geom types map as

=========  ==============================================================
MuJoCo     Foxglove
=========  ==============================================================
box        cube, size = 2 x half-sizes
sphere     sphere, diameter 2 r
ellipsoid  sphere with three diameters
cylinder   cylinder (2 r, 2 r, 2 h), axis along the geom's z
capsule    cylinder plus a sphere at each end
mesh       triangle list of the mesh faces
=========  ==============================================================

The tracing surface (the ``image_plane`` box with the picture as its texture,
or the ``surface`` height field) becomes a triangle grid with a colour per
vertex. Quaternions handed to Foxglove are x, y, z, w (MuJoCo's are w, x, y, z).

The ``/scene`` message (:func:`scene_update`: the surface, the desired path,
the reference) holds tens of thousands of points and colours; it is written as
protobuf bytes by numpy (:func:`sawyer_trace.record.wire.double_messages`),
the same bytes foxglove-sdk's encoder gives for the same message objects
(``tests/test_record_scene_update.py`` compares them).
"""

from __future__ import annotations

import sys
from typing import NamedTuple

import mujoco
import numpy as np
from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    LinePrimitive,
    LinePrimitiveLineType,
    Pose,
    Quaternion,
    SceneEntity,
    SpherePrimitive,
    Timestamp,
    Vector3,
)

from sawyer_trace.names import GEOM_GROUP_VISUAL, IMAGE_PLANE, SURFACE
from sawyer_trace.pathtypes import TaskPath
from sawyer_trace.record import wire
from sawyer_trace.record.sampling import NS_PER_S
from sawyer_trace.record.tf import WORLD_FRAME
from sawyer_trace.reference import PolylineReference
from sawyer_trace.rotations import quat_rotate
from sawyer_trace.world import TABLE

#: Vertices along the longer side of the grid that draws a surface.
SURFACE_GRID = 120


def timestamp(ns: int) -> Timestamp:
    """A Foxglove timestamp from integer nanoseconds."""
    return Timestamp(sec=ns // NS_PER_S, nsec=ns % NS_PER_S)


def pose(position, quat_wxyz) -> Pose:
    """A Foxglove pose from a position (m) and a quaternion in MuJoCo order w, x, y, z."""
    w, x, y, z = (float(v) for v in quat_wxyz)
    px, py, pz = (float(v) for v in position)
    return Pose(position=Vector3(x=px, y=py, z=pz), orientation=Quaternion(x=x, y=y, z=z, w=w))


def color(rgba) -> Color:
    r, g, b, a = (float(v) for v in rgba)
    return Color(r=r, g=g, b=b, a=a)


# Geom types as plain ints. Never branch on ``model.geom_type[g]`` against the enum members: with
# mujoco 4 ``numpy.int32 in (mjtGeom...,)`` compares from the enum side and is always false.
GEOM_HFIELD = int(mujoco.mjtGeom.mjGEOM_HFIELD)
GEOM_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
GEOM_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
GEOM_ELLIPSOID = int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)
GEOM_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
GEOM_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
GEOM_MESH = int(mujoco.mjtGeom.mjGEOM_MESH)


def geom_type(model: mujoco.MjModel, g: int) -> int:
    """The type of geom ``g`` as a plain int (compare with the ``GEOM_*`` constants)."""
    return int(model.geom_type[g])


class UnsupportedGeom(ValueError):
    """A visual geom of a type the robot drawing cannot show (plane, height field, SDF, ...)."""


def geom_rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    """The colour geom ``g`` is drawn in: its material's when it has one, else its own rgba."""
    mat = int(model.geom_matid[g])
    return np.asarray(model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g], dtype=float)


def visual_geoms(model: mujoco.MjModel, bodies) -> list[int]:
    """The geoms a drawing of ``bodies`` shows: visual group (``GEOM_GROUP_VISUAL``), not fully transparent."""
    bodies = set(bodies)
    return [g for g in range(model.ngeom) if int(model.geom_group[g]) == GEOM_GROUP_VISUAL
            and int(model.geom_bodyid[g]) in bodies and geom_rgba(model, g)[3] > 0]


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals ``(V, 3)`` of a triangle mesh's vertices: the area-weighted mean of the normals of the faces
    around each (a vertex on no face: zero)."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # twice the area, along the normal
    normals = np.zeros_like(v)
    for corner in range(3):
        np.add.at(normals, f[:, corner], cross)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)


def _triangle_list(model: mujoco.MjModel, g: int, rgba: np.ndarray, grow: float = 0.0, pos=None, quat=None) -> bytes:
    """A ``foxglove.TriangleListPrimitive`` (encoded) of the compiled mesh of geom ``g``, in the body frame (or at
    ``pos``, ``quat``); ``grow`` (m) moves every vertex that far out along its normal (:func:`vertex_normals`)."""
    mesh = int(model.geom_dataid[g])
    v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
    f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
    vertices, faces = model.mesh_vert[v0:v0 + nv], model.mesh_face[f0:f0 + nf]
    if grow:
        vertices = vertices + grow * vertex_normals(vertices, faces)
    at = pose(model.geom_pos[g] if pos is None else pos, model.geom_quat[g] if quat is None else quat)
    return wire.triangle_list(at.encode(), vertices, faces, color(rgba).encode())


def _add_geom(model: mujoco.MjModel, g: int, parts: dict[str, list], rgba=None, grow: float = 0.0,
              at: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """Append the primitive(s) that draw geom ``g`` (pose in its body frame, or ``at``: a position and a w, x, y, z
    quaternion) to ``parts``, in the geom's colour or ``rgba``, ``grow`` (m) larger on every side. Meshes go in as
    encoded bytes (``parts["meshes"]``).
    Raises :class:`UnsupportedGeom` for any other type than box, sphere, ellipsoid, cylinder, capsule and mesh."""
    kind = geom_type(model, g)
    size = np.asarray(model.geom_size[g], dtype=float) + grow  # half-sizes and radii, grown
    pos, quat = (model.geom_pos[g], model.geom_quat[g]) if at is None else at
    rgba = np.asarray(geom_rgba(model, g) if rgba is None else rgba, dtype=float)
    fill = color(rgba)
    if kind == GEOM_BOX:
        parts["cubes"].append(CubePrimitive(pose=pose(pos, quat), size=_size(2 * size), color=fill))
    elif kind == GEOM_SPHERE:
        parts["spheres"].append(SpherePrimitive(pose=pose(pos, quat), size=_size(np.full(3, 2 * size[0])), color=fill))
    elif kind == GEOM_ELLIPSOID:
        parts["spheres"].append(SpherePrimitive(pose=pose(pos, quat), size=_size(2 * size), color=fill))
    elif kind in (GEOM_CYLINDER, GEOM_CAPSULE):
        r, h = size[0], size[1] - (grow if kind == GEOM_CAPSULE else 0.0)  # a capsule grows at its end caps
        parts["cylinders"].append(CylinderPrimitive(pose=pose(pos, quat), size=_size([2 * r, 2 * r, 2 * h]),
                                                    bottom_scale=1.0, top_scale=1.0, color=fill))
        if kind == GEOM_CAPSULE:  # a cylinder and a sphere on each end cap
            for sign in (-1.0, 1.0):
                end = pos + quat_rotate(quat, np.array([0.0, 0.0, sign * h]))
                parts["spheres"].append(SpherePrimitive(pose=pose(end, quat), size=_size(np.full(3, 2 * r)),
                                                        color=fill))
    elif kind == GEOM_MESH:
        parts["meshes"].append(_triangle_list(model, g, rgba, grow, pos, quat))
    else:
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"#{g}"
        raise UnsupportedGeom(f"geom {name!r} has type {mujoco.mjtGeom(kind).name}, which the robot drawing "
                              f"does not show")


def _size(values) -> Vector3:
    x, y, z = (float(v) for v in values)
    return Vector3(x=x, y=y, z=z)


#: Colour of the reference ghost (``/reference/robot``): translucent light blue.
GHOST_RGBA = (0.30, 0.60, 1.00, 0.30)
#: The ghost is drawn this much larger on every side than the arm (m): a shell around the arm where the arm
#: follows its reference, so the two surfaces never coincide (no z-fighting); where the arm lags by more, it
#: shows through the shell or beside it.
GHOST_GROW = 0.004


class RobotDrawing:
    """The robot as frame-locked entities, one per link with visual geoms (see :func:`visual_geoms`).

    ``prefix`` goes in front of every frame id and entity id (``reference/`` for the ghost); ``rgba``
    paints every geom in one colour instead of its own; ``grow`` (m) draws every geom that much larger on
    every side (the ghost: :data:`GHOST_GROW`). The entities are encoded once; :meth:`encode`
    stamps them with a time (one small timestamp per link). A geom type the drawing cannot show is
    left out with one warning line on stderr, or raises :class:`UnsupportedGeom` when ``strict``.
    """

    def __init__(self, model: mujoco.MjModel, link_of_body: dict[int, str], *, prefix: str = "", rgba=None,
                 strict: bool = False, entity_prefix: str = "robot/", grow: float = 0.0):
        by_body: dict[int, dict[str, list]] = {}
        self.skipped: list[int] = []
        for g in visual_geoms(model, link_of_body):
            parts = by_body.setdefault(int(model.geom_bodyid[g]),
                                       {"cubes": [], "spheres": [], "cylinders": [], "meshes": []})
            try:
                _add_geom(model, g, parts, rgba, grow)
            except UnsupportedGeom as error:
                if strict:
                    raise
                self.skipped.append(g)
                print(f"sawyer-trace: warning: {error}; it is missing from the recording's robot", file=sys.stderr)
        self.frames: list[str] = []
        self._bodies: list[bytes] = []
        self._heads: dict[int, list[bytes]] = {}  # each entity's key and length, by the stamp's length
        for body, parts in sorted(by_body.items()):
            frame = prefix + link_of_body[body]
            meshes = parts.pop("meshes")
            entity = SceneEntity(frame_id=frame, id=f"{entity_prefix}{prefix}{link_of_body[body]}", frame_locked=True,
                                 cubes=parts["cubes"], spheres=parts["spheres"], cylinders=parts["cylinders"]).encode()
            entity += b"".join(wire.key(12, wire.WIRE_LEN) + wire.varint(len(m)) + m for m in meshes)  # triangles
            self.frames.append(frame)
            self._bodies.append(entity)

    def encode(self, ns: int) -> bytes:
        """The ``foxglove.SceneUpdate`` at time ``ns``, encoded: each entity's key and length (they depend only
        on the stamp's length, kept per length) and the stamp, field 1 of an entity, before its fields."""
        stamp = wire.timestamp_field(ns)  # what foxglove-sdk writes for SceneEntity(timestamp=...)
        heads = self._heads.get(len(stamp))
        if heads is None:
            heads = self._heads[len(stamp)] = [wire.field_head(2, len(stamp) + len(body)) for body in self._bodies]
        return b"".join([part for head, body in zip(heads, self._bodies) for part in (head, stamp, body)])


def _grid_triangles(rows: int, cols: int) -> np.ndarray:
    """Vertex indices of two triangles per cell of a ``rows x cols`` vertex grid (row-major), uint32:
    for the cell whose top-left vertex is ``a``, ``(a, a + 1, a + cols + 1)`` and ``(a, a + cols + 1, a + cols)``."""
    a = np.arange(rows - 1, dtype=np.uint32)[:, None] * np.uint32(cols) + np.arange(cols - 1, dtype=np.uint32)
    out = np.empty((a.size, 6), dtype=np.uint32)
    np.add(a.reshape(-1, 1), np.array([0, 1, cols + 1, 0, cols + 1, cols], dtype=np.uint32), out=out)
    return out.reshape(-1)


class SurfaceGrid(NamedTuple):
    """A tracing surface as a triangle grid: ``pose`` of the geom, ``points`` ``(V, 3)`` (m) in its frame,
    ``colors`` ``(V, 4)`` rgba per vertex, ``indices`` ``(3 F,)`` uint32 (see :func:`triangle_list`)."""

    pose: Pose
    points: np.ndarray
    colors: np.ndarray
    indices: np.ndarray


def geom_texture(model: mujoco.MjModel, g: int) -> np.ndarray | None:
    """The RGB texture of geom ``g``'s material as MuJoCo stores it, ``(height, width, channels)`` uint8 with
    its rows bottom-up, or None when the geom has no material or the material no RGB texture."""
    mat = int(model.geom_matid[g])
    tex = int(model.mat_texid[mat, mujoco.mjtTextureRole.mjTEXROLE_RGB]) if mat >= 0 else -1
    if tex < 0:
        return None
    h, w, nch = int(model.tex_height[tex]), int(model.tex_width[tex]), int(model.tex_nchannel[tex])
    return model.tex_data[model.tex_adr[tex]:model.tex_adr[tex] + h * w * nch].reshape(h, w, nch)


#: ``/scene`` draws the tracing surface this much below where it is (m, along its normal): the path, the
#: reference outlines, the trace and the ink, which lie on it (the ink a little into the pen's felt dent),
#: then show over it from every side instead of sharing its depth; a millimetre is not seen at the
#: layout's distance.
SURFACE_DROP = 0.001


def _image_plane(model: mujoco.MjModel, g: int) -> SurfaceGrid | None:
    """The picture on the top face of the ``image_plane`` box as MuJoCo shows it: texture column -> local +x,
    the texture's first row (MuJoCo stores 2-D textures bottom row first) on the local +y edge
    (:func:`sawyer_trace.world.add_image_plane`), :data:`SURFACE_DROP` below the face. Where the box lies,
    and so where the picture's pixels land in the world, is the mapping's (``world.image_plane_pose``: local
    x along ``mapping.u_axis``, y along ``mapping.v_axis``), whatever those axes are."""
    data = geom_texture(model, g)
    if data is None or data.shape[2] < 3:
        return None
    h, w = data.shape[:2]
    scale = SURFACE_GRID / max(h, w)
    rows, cols = max(2, int(round(h * scale))), max(2, int(round(w * scale)))
    sx, sy, thickness = model.geom_size[g]
    u = np.linspace(0.0, 1.0, cols)  # across the columns (x), then down the rows (y)
    v = np.linspace(0.0, 1.0, rows)
    local = np.empty((rows, cols, 3))  # vertex (i, j) at (u[j], v[i]); filled in place, no temporaries
    local[:, :, 0] = -sx + 2 * sx * u
    local[:, :, 1] = (sy - 2 * sy * v)[:, None]
    local[:, :, 2] = thickness - SURFACE_DROP
    # the nearest texel of each vertex: texture row 0 at local +y (v = 0), as MuJoCo maps it
    row = np.round(v * (h - 1)).astype(int)
    col = np.round(u * (w - 1)).astype(int)
    colours = np.empty((rows, cols, 4))
    np.divide(data.take(row, axis=0).take(col, axis=1)[:, :, :3], 255.0, out=colours[:, :, :3])
    colours[:, :, 3] = 1.0
    return SurfaceGrid(pose(model.geom_pos[g], model.geom_quat[g]), local.reshape(-1, 3), colours.reshape(-1, 4),
                       _grid_triangles(rows, cols))


def _height_field(model: mujoco.MjModel, g: int) -> SurfaceGrid:
    """The height field geom ``g`` as a triangle grid, shaded from its colour by height."""
    hf = model.geom_dataid[g]
    nrow, ncol = int(model.hfield_nrow[hf]), int(model.hfield_ncol[hf])
    sx, sy, sz, _ = model.hfield_size[hf]
    data = model.hfield_data[model.hfield_adr[hf]:model.hfield_adr[hf] + nrow * ncol].reshape(nrow, ncol)
    local = np.empty((nrow, ncol, 3))
    local[:, :, 0] = np.linspace(-sx, sx, ncol)
    local[:, :, 1] = np.linspace(-sy, sy, nrow)[:, None]
    local[:, :, 2] = data * sz - SURFACE_DROP
    base = geom_rgba(model, g)
    shade = (0.55 + 0.45 * data.reshape(-1)).astype(float)  # in the height field's float32, as MuJoCo stores it
    colours = np.empty((nrow * ncol, 4))
    np.multiply(shade[:, None], base[:3], out=colours[:, :3])
    colours[:, 3] = base[3]
    return SurfaceGrid(pose(model.geom_pos[g], model.geom_quat[g]), local.reshape(-1, 3), colours,
                       _grid_triangles(nrow, ncol))


def surface_grids(model: mujoco.MjModel) -> list[SurfaceGrid]:
    """The tracing surfaces in ``model``: the ``image_plane`` picture and the ``surface`` height field."""
    grids = []
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, IMAGE_PLANE)
    if g >= 0:
        plane = _image_plane(model, g)
        if plane is not None:
            grids.append(plane)
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, SURFACE)
    if g >= 0 and geom_type(model, g) == GEOM_HFIELD:
        grids.append(_height_field(model, g))
    return grids


#: Parts of an encoded message, to join once.
Parts = list[bytes | memoryview]


def _triangle_parts(grid: SurfaceGrid) -> Parts:
    """The encoded ``foxglove.TriangleListPrimitive`` of ``grid`` in parts (bytes and views, to join once):
    pose (1), points (2), colors (4), indices (5), the field order of foxglove-sdk's encoder; the parts
    it leaves out (no single colour, no points, no indices) are left out."""
    pose_bytes = grid.pose.encode()
    indices = wire.packed_fixed32(grid.indices)
    parts: Parts = [wire.field_head(1, len(pose_bytes)), pose_bytes, wire.double_messages(2, grid.points),
             wire.double_messages(4, grid.colors)]
    if len(indices):
        parts += [wire.field_head(5, len(indices)), indices]
    return parts


def triangle_list(grid: SurfaceGrid) -> bytes:
    """``grid`` as an encoded ``foxglove.TriangleListPrimitive`` with a colour per vertex (no single colour),
    the bytes of foxglove-sdk's encoder built in numpy."""
    return b"".join(_triangle_parts(grid))


def _entity_head(ns: int, entity_id: str) -> bytes:
    """The encoded fields 1..3 (timestamp, frame id, id) of a ``foxglove.SceneEntity`` in the world frame."""
    return SceneEntity(timestamp=timestamp(ns), frame_id=WORLD_FRAME, id=entity_id).encode()


def _surface_parts(model: mujoco.MjModel, ns: int) -> Parts | None:
    """:func:`surface_entity` in parts (bytes and views, to join once), or None."""
    grids = surface_grids(model)
    if not grids:
        return None
    parts: Parts = [_entity_head(ns, "surface")]
    for grid in grids:  # SceneEntity.triangles (12)
        triangle = _triangle_parts(grid)
        parts += [wire.field_head(12, sum(len(p) for p in triangle)), *triangle]
    return parts


def surface_entity(model: mujoco.MjModel, ns: int) -> bytes | None:
    """The tracing surface in ``model`` (``image_plane`` or ``surface``) as an encoded ``foxglove.SceneEntity``,
    or None when there is none."""
    parts = _surface_parts(model, ns)
    return None if parts is None else b"".join(parts)


#: Colours of the desired path by waypoint kind (approach, travel, trace) and of the reference shape.
PATH_COLOURS = {0: (0.55, 0.55, 0.60, 0.8), 1: (0.30, 0.55, 0.95, 0.9), 2: (0.10, 0.75, 0.30, 1.0)}
REFERENCE_COLOUR = (0.95, 0.85, 0.10, 0.9)
#: Widths on screen (pixels, whatever the zoom) of the desired path and of the reference outlines.
PATH_WIDTH_PX = 1.5
REFERENCE_WIDTH_PX = 1.5  # under the trace (3 px) and the ink (6 px): see INK_WIDTH_PX


def path_colours(kinds) -> np.ndarray:
    """``(N, 4)`` rgba of the waypoints of kinds ``kinds`` (:data:`PATH_COLOURS`; another kind as kind 0)."""
    kinds = np.asarray(kinds).reshape(-1)
    if kinds.dtype.kind in "iu" and len(kinds) and 0 <= kinds.min() and kinds.max() < 256:  # a table by kind
        values, which = np.arange(int(kinds.max()) + 1), kinds
    else:
        values, which = np.unique(kinds, return_inverse=True)
    palette = np.array([PATH_COLOURS.get(k, PATH_COLOURS[0]) for k in values.tolist()], dtype=float).reshape(-1, 4)
    return palette[which.reshape(-1)]


def _line(kind: LinePrimitiveLineType, thickness: float, vertices: np.ndarray, *, rgba=None, colours=None) -> bytes:
    """An encoded ``foxglove.LinePrimitive``: type (1), thickness (3) in pixels (scale invariant, 4), points
    (5), one colour (6) or a colour per point (7); no pose, no indices."""
    parts: Parts = [LinePrimitive(type=kind, thickness=thickness, scale_invariant=True).encode(),
                    wire.double_messages(5, np.asarray(vertices, dtype=float).reshape(-1, 3))]
    if rgba is not None:
        parts.append(wire.length_delimited(6, color(rgba).encode()))
    if colours is not None:
        parts.append(wire.double_messages(7, colours))
    return b"".join(parts)


def path_entities(task_path: TaskPath, ns: int) -> list[bytes]:
    """The desired path (every waypoint in order, coloured by kind) and, for polyline shapes,
    the reference boundaries (closed loops closed), as encoded ``foxglove.SceneEntity`` messages."""
    path = _line(LinePrimitiveLineType.LineStrip, PATH_WIDTH_PX, task_path.position,
                 colours=path_colours(task_path.kind))
    entities = [_entity_head(ns, "path/desired") + wire.length_delimited(11, path)]
    reference = task_path.reference
    if isinstance(reference, PolylineReference) and reference.boundaries:
        lines = b"".join(wire.length_delimited(11, _line(LinePrimitiveLineType.LineLoop if closed
                                                         else LinePrimitiveLineType.LineStrip,
                                                         REFERENCE_WIDTH_PX, b, rgba=REFERENCE_COLOUR))
                         for b, closed in zip(reference.boundaries, reference.closed))
        entities.append(_entity_head(ns, "path/reference") + lines)
    return entities


def part_entity(model: mujoco.MjModel, ns: int) -> bytes | None:
    """The part of ``[surface]`` (the fixed body ``part``, issue 25) as an encoded ``foxglove.SceneEntity`` in the
    world frame: its visible geom, a sphere, a cylinder or the mesh; None when the model has no part."""
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "part")
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "part")
    if body < 0 or g < 0:
        return None
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # a fixed body: its pose does not depend on the state
    position = data.geom_xpos[g].copy()
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, data.geom_xmat[g])
    rgba = geom_rgba(model, g)
    kind, size = geom_type(model, g), model.geom_size[g]
    stamp, entity_id = timestamp(ns), "surface/part"
    if kind == GEOM_SPHERE:
        sphere = SpherePrimitive(pose=pose(position, quat), size=_size(np.full(3, 2 * size[0])), color=color(rgba))
        return SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id=entity_id, spheres=[sphere]).encode()
    if kind == GEOM_CYLINDER:
        cylinder = CylinderPrimitive(pose=pose(position, quat), size=_size([2 * size[0], 2 * size[0], 2 * size[1]]),
                                     bottom_scale=1.0, top_scale=1.0, color=color(rgba))
        return SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id=entity_id, cylinders=[cylinder]).encode()
    mesh = int(model.geom_dataid[g])
    v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
    f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
    triangles = wire.triangle_list(pose(position, quat).encode(), model.mesh_vert[v0:v0 + nv],
                                   model.mesh_face[f0:f0 + nf], color(rgba).encode())
    head = SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id=entity_id).encode()
    return head + wire.key(12, wire.WIRE_LEN) + wire.varint(len(triangles)) + triangles  # SceneEntity.triangles


def table_geoms(model: mujoco.MjModel) -> list[int]:
    """The geoms of the table a part stands on (``surface.table``: :func:`sawyer_trace.world.add_table`): the top
    :data:`~sawyer_trace.world.TABLE` and its legs ``table:leg:I``; none without a table."""
    names = (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(model.ngeom))
    return [g for g, name in enumerate(names) if name == TABLE or name.startswith(TABLE + ":")]


def table_entity(model: mujoco.MjModel, ns: int) -> bytes | None:
    """The table of ``surface.table`` as an encoded ``foxglove.SceneEntity`` in the world frame (``surface/table``):
    each of its geoms where MuJoCo places it (the top a cube, the legs cylinders), in its colour; None without."""
    geoms = table_geoms(model)
    if not geoms:
        return None
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # fixed geoms: their poses do not depend on the state
    parts: dict[str, list] = {"cubes": [], "spheres": [], "cylinders": [], "meshes": []}
    for g in geoms:
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, data.geom_xmat[g])
        _add_geom(model, g, parts, at=(data.geom_xpos[g].copy(), quat))
    head = SceneEntity(timestamp=timestamp(ns), frame_id=WORLD_FRAME, id="surface/table", cubes=parts["cubes"],
                       spheres=parts["spheres"], cylinders=parts["cylinders"]).encode()
    return head + b"".join(wire.key(12, wire.WIRE_LEN) + wire.varint(len(m)) + m for m in parts["meshes"])


def scene_update(model: mujoco.MjModel, task_path: TaskPath, ns: int) -> bytes:
    """The encoded ``foxglove.SceneUpdate`` of the scene at ``ns`` (``/scene``): the tracing surface (when
    ``model`` has one, :func:`surface_entity`), the part and its table (:func:`part_entity`,
    :func:`table_entity`, when it has them), then :func:`path_entities`. The surface's megabyte is
    copied once, into the message."""
    surface = _surface_parts(model, ns)
    parts: Parts = [] if surface is None else [wire.field_head(2, sum(len(p) for p in surface)), *surface]
    for part in (part_entity(model, ns), table_entity(model, ns)):  # the part of [surface] and its table (issue 25)
        if part is not None:
            parts += [wire.field_head(2, len(part)), part]
    for entity in path_entities(task_path, ns):  # SceneUpdate.entities (2)
        parts += [wire.field_head(2, len(entity)), entity]
    return b"".join(parts)
