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
"""

from __future__ import annotations

import mujoco
import numpy as np
from foxglove.messages import (
    Color, CubePrimitive, CylinderPrimitive, LinePrimitive, LinePrimitiveLineType, Point3, Pose, Quaternion,
    SceneEntity, SpherePrimitive, Timestamp, TriangleListPrimitive, Vector3,
)

from sawyer_trace.names import GEOM_GROUP_VISUAL, IMAGE_PLANE, SURFACE
from sawyer_trace.record.frames import WORLD_FRAME, quat_rotate
from sawyer_trace.record.sampling import NS_PER_S

_GEOM = mujoco.mjtGeom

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


def points(array: np.ndarray) -> list[Point3]:
    """Foxglove points from an ``(N, 3)`` array (m)."""
    return [Point3(x=x, y=y, z=z) for x, y, z in np.asarray(array, dtype=float).tolist()]


def _geom_rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    mat = model.geom_matid[g]
    return model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]


def _add_geom(model: mujoco.MjModel, g: int, parts: dict[str, list]) -> None:
    """Append the primitive(s) that draw geom ``g`` (pose in its body frame) to ``parts``."""
    kind = model.geom_type[g]
    size = model.geom_size[g]
    pos, quat = model.geom_pos[g], model.geom_quat[g]
    rgba = color(_geom_rgba(model, g))
    if kind == _GEOM.mjGEOM_BOX:
        parts["cubes"].append(CubePrimitive(pose=pose(pos, quat), size=Vector3(x=2 * size[0], y=2 * size[1], z=2 * size[2]),
                                            color=rgba))
    elif kind == _GEOM.mjGEOM_SPHERE:
        d = 2 * float(size[0])
        parts["spheres"].append(SpherePrimitive(pose=pose(pos, quat), size=Vector3(x=d, y=d, z=d), color=rgba))
    elif kind == _GEOM.mjGEOM_ELLIPSOID:
        parts["spheres"].append(SpherePrimitive(pose=pose(pos, quat), size=Vector3(x=2 * size[0], y=2 * size[1],
                                                                                   z=2 * size[2]), color=rgba))
    elif kind in (_GEOM.mjGEOM_CYLINDER, _GEOM.mjGEOM_CAPSULE):
        r, h = float(size[0]), float(size[1])
        parts["cylinders"].append(CylinderPrimitive(pose=pose(pos, quat), size=Vector3(x=2 * r, y=2 * r, z=2 * h),
                                                    bottom_scale=1.0, top_scale=1.0, color=rgba))
        if kind == _GEOM.mjGEOM_CAPSULE:
            for sign in (-1.0, 1.0):
                end = pos + quat_rotate(quat, np.array([0.0, 0.0, sign * h]))
                parts["spheres"].append(SpherePrimitive(pose=pose(end, quat), size=Vector3(x=2 * r, y=2 * r, z=2 * r),
                                                        color=rgba))
    elif kind == _GEOM.mjGEOM_MESH:
        mesh = model.geom_dataid[g]
        vert = model.mesh_vert[model.mesh_vertadr[mesh]:model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
        face = model.mesh_face[model.mesh_faceadr[mesh]:model.mesh_faceadr[mesh] + model.mesh_facenum[mesh]]
        parts["triangles"].append(TriangleListPrimitive(pose=pose(pos, quat), points=points(vert), color=rgba,
                                                        indices=face.reshape(-1).astype(int).tolist()))


class RobotDrawing:
    """The robot as frame-locked entities, one per link with visual geoms (geom group 1).

    The primitives are built once; :meth:`entities` stamps them with a time.
    """

    def __init__(self, model: mujoco.MjModel, link_of_body: dict[int, str]):
        by_body: dict[int, dict[str, list]] = {}
        for g in range(model.ngeom):
            body = int(model.geom_bodyid[g])
            if model.geom_group[g] != GEOM_GROUP_VISUAL or body not in link_of_body:
                continue
            _add_geom(model, g, by_body.setdefault(body, {"cubes": [], "spheres": [], "cylinders": [], "triangles": []}))
        self._links = [(link_of_body[body], parts) for body, parts in sorted(by_body.items())]

    def entities(self, ns: int) -> list[SceneEntity]:
        """The entities at time ``ns`` (ids ``robot/LINK``, ``frame_id`` the link)."""
        stamp = timestamp(ns)
        return [SceneEntity(timestamp=stamp, frame_id=link, id=f"robot/{link}", frame_locked=True, **parts)
                for link, parts in self._links]


def _grid_triangles(rows: int, cols: int) -> list[int]:
    """Vertex indices of two triangles per cell of a ``rows x cols`` vertex grid (row-major)."""
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (r * cols + c).ravel()
    b, d, e = a + 1, a + cols, a + cols + 1
    return np.column_stack([a, b, e, a, e, d]).ravel().tolist()


def _image_plane(model: mujoco.MjModel, g: int) -> TriangleListPrimitive | None:
    """The picture on the top face of the ``image_plane`` box (column -> local +x, row -> local -y)."""
    mat = model.geom_matid[g]
    if mat < 0:
        return None
    tex = model.mat_texid[mat, mujoco.mjtTextureRole.mjTEXROLE_RGB]
    if tex < 0 or model.tex_nchannel[tex] < 3:
        return None
    h, w, nch = int(model.tex_height[tex]), int(model.tex_width[tex]), int(model.tex_nchannel[tex])
    data = model.tex_data[model.tex_adr[tex]:model.tex_adr[tex] + h * w * nch].reshape(h, w, nch)
    image = np.flipud(data[:, :, :3])  # MuJoCo's texture rows run bottom-up
    scale = SURFACE_GRID / max(h, w)
    rows, cols = max(2, int(round(h * scale))), max(2, int(round(w * scale)))
    sx, sy, thickness = model.geom_size[g]
    u = np.linspace(0.0, 1.0, cols)
    v = np.linspace(0.0, 1.0, rows)
    uu, vv = np.meshgrid(u, v)
    local = np.column_stack([(-sx + 2 * sx * uu).ravel(), (sy - 2 * sy * vv).ravel(),
                             np.full(uu.size, thickness + 2e-4)])
    pix = image[np.round(vv * (h - 1)).astype(int), np.round(uu * (w - 1)).astype(int)].reshape(-1, 3) / 255.0
    colours = [Color(r=r, g=gg, b=b, a=1.0) for r, gg, b in pix.tolist()]
    return TriangleListPrimitive(pose=pose(model.geom_pos[g], model.geom_quat[g]), points=points(local),
                                 colors=colours, indices=_grid_triangles(rows, cols))


def _height_field(model: mujoco.MjModel, g: int) -> TriangleListPrimitive:
    """The height field geom ``g`` as a triangle grid, shaded from its colour by height."""
    hf = model.geom_dataid[g]
    nrow, ncol = int(model.hfield_nrow[hf]), int(model.hfield_ncol[hf])
    sx, sy, sz, _ = model.hfield_size[hf]
    data = model.hfield_data[model.hfield_adr[hf]:model.hfield_adr[hf] + nrow * ncol].reshape(nrow, ncol)
    xx, yy = np.meshgrid(np.linspace(-sx, sx, ncol), np.linspace(-sy, sy, nrow))
    local = np.column_stack([xx.ravel(), yy.ravel(), (data * sz).ravel()])
    base = np.asarray(_geom_rgba(model, g), dtype=float)
    shade = 0.55 + 0.45 * data.ravel()
    colours = [Color(r=base[0] * s, g=base[1] * s, b=base[2] * s, a=float(base[3])) for s in shade.tolist()]
    return TriangleListPrimitive(pose=pose(model.geom_pos[g], model.geom_quat[g]), points=points(local),
                                 colors=colours, indices=_grid_triangles(nrow, ncol))


def surface_entity(model: mujoco.MjModel, ns: int) -> SceneEntity | None:
    """The tracing surface in ``model`` (``image_plane`` or ``surface``), or None when there is none."""
    triangles = []
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, IMAGE_PLANE)
    if g >= 0:
        plane = _image_plane(model, g)
        if plane is not None:
            triangles.append(plane)
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, SURFACE)
    if g >= 0 and model.geom_type[g] == _GEOM.mjGEOM_HFIELD:
        triangles.append(_height_field(model, g))
    if not triangles:
        return None
    return SceneEntity(timestamp=timestamp(ns), frame_id=WORLD_FRAME, id="surface", triangles=triangles)


#: Colours of the desired path by waypoint kind (approach, travel, trace) and of the reference shape.
PATH_COLOURS = {0: (0.55, 0.55, 0.60, 0.8), 1: (0.30, 0.55, 0.95, 0.9), 2: (0.10, 0.75, 0.30, 1.0)}
REFERENCE_COLOUR = (0.95, 0.85, 0.10, 0.9)


def path_entities(task_path, ns: int) -> list[SceneEntity]:
    """The desired path (every waypoint in order, coloured by kind) and, for polyline shapes,
    the reference boundaries (closed loops closed)."""
    position = np.asarray(task_path.position, dtype=float)
    kinds = np.asarray(task_path.kind).tolist()
    stamp = timestamp(ns)
    path = LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=0.002, points=points(position),
                         colors=[color(PATH_COLOURS.get(k, PATH_COLOURS[0])) for k in kinds])
    entities = [SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id="path/desired", lines=[path])]
    reference = getattr(task_path, "reference", None)
    boundaries = getattr(reference, "boundaries", None)
    if boundaries:
        lines = [LinePrimitive(type=LinePrimitiveLineType.LineLoop if closed else LinePrimitiveLineType.LineStrip,
                               thickness=0.0015, points=points(b), color=color(REFERENCE_COLOUR))
                 for b, closed in zip(boundaries, reference.closed)]
        entities.append(SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id="path/reference", lines=lines))
    return entities
