"""The world around the robot: floor, sky, lights, and the shape being traced shown as a surface.

Kept apart from the robot (:mod:`sawyer_trace.model`), as MuJoCo Menagerie
keeps ``scene.xml`` apart from ``sawyer.xml``:

* :func:`add_world`: the floor under the robot, the sky, two lights (the robot
  loaders call it, and add the profile's cameras with
  :func:`sawyer_trace.model.robot.add_cameras`, unless ``ConvertOptions.scene``
  is off);
* :func:`add_tracing_surface`: the scenario's shape as a visual-only surface:
  for image sources the photo itself on a thin plane where the pixel -> world
  mapping puts it (:func:`add_image_plane`), for the membrane a height field
  over its task-space box (:func:`add_height_field`); parametric shapes and CSV
  paths add nothing.

Without a pen (``tool.kind = "none"``) the surface never collides
(``contype = conaffinity = 0``): the tool traces *on* it without contact
forces. With the pen it is a real surface the tip touches (contact bit
:data:`~sawyer_trace.surface.CONTACT_BIT`, which nothing of the robot has):

* image sources: the photo on a 1 cm board (a box whose top face is the image plane);
* parametric shapes and CSV paths: a white board in the mapping plane under the shape;
* the membrane: a height field sampled from the analytic surface every
  :data:`HFIELD_SPACING` m (and :data:`HFIELD_MARGIN` beyond the box, where the
  membrane is 0), seen only; :func:`hfield_gap` measures how closely it
  matches. The tip meets the solid under the analytic surface as fixed convex
  pieces (``tool.surface_contact = "pieces"``, the default,
  :func:`add_height_pieces`, their contacts solved with ``surface.piece_solimp``:
  :func:`piece_contact`), because MuJoCo collides a height field cell by cell
  and the cell edges drag a sliding tip (docs/drawing.md).
  With ``"patch"`` it meets a thin box on a mocap body kept tangent to the
  analytic surface at the planned contact point every step, with ``"hfield"``
  the height field itself, with ``"sdf"`` the solid through MuJoCo's octree SDF
  (:func:`add_height_solid`).

:func:`sawyer_trace.surface.contact_surface` is the same surface as geometry for the planner
(:class:`~sawyer_trace.surface.PlaneSurface` or :class:`~sawyer_trace.surface.HeightSurface`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from sawyer_trace.errors import UserError
from sawyer_trace.names import FLOOR, GEOM_GROUP_SURFACE, IMAGE_PLANE, SURFACE
from sawyer_trace.paths.mapping import plane_frame as mapping_plane_frame
from sawyer_trace.pathtypes import Kind, TaskPath
from sawyer_trace.reference import SurfaceReference
from sawyer_trace.rotations import mat_to_quat, quat_to_mat
from sawyer_trace.scenario import Scenario
from sawyer_trace.surface import CONTACT_BIT, PlaneSurface, contact_surface, plane_frame, surface_height
from sawyer_trace.surface.parts import collision_mode, convex_pieces, load_part, part_pose
from sawyer_trace.surface.pieces import cell_lines, height_pieces

#: Grid spacing of the membrane's height field when the pen draws on it (m).
HFIELD_SPACING = 0.001
#: That height field reaches this far beyond the membrane's box (m), at the membrane's boundary value.
HFIELD_MARGIN = 0.01
#: Thickness of the boards the pen draws on (m).
BOARD_THICKNESS = 0.01
#: Name of the membrane's contact patch (a mocap body and its box) and the box's half sizes (m).
PATCH = "surface:patch"
PATCH_HALF = (0.01, 0.01, 0.001)
#: The membrane's convex pieces (``tool.surface_contact = "pieces"``) reach this far below its floor (m).
PIECE_DEPTH = 0.002
#: Name of a part of ``[surface]`` (its visual geom; collision pieces are ``part:<i>``) and its colour.
PART = "part"
PART_RGBA = (0.92, 0.9, 0.84, 1.0)
#: The table a part stands on (``surface.table``): name, colour, top thickness and overhang (m).
TABLE = "table"
TABLE_RGBA = (0.55, 0.4, 0.28, 1.0)
TABLE_THICKNESS = 0.02
TABLE_MARGIN = 0.06

# ------------------------------------------------------------------------------- the world


def add_world(spec: mujoco.MjSpec, floor_z: float) -> None:
    """Floor at height ``floor_z`` (m), sky, lights; the robot's own cameras are
    :func:`~sawyer_trace.model.robot.add_cameras`."""
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    spec.visual.headlight.specular = [0.1, 0.1, 0.1]
    spec.visual.quality.shadowsize = 1024
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.78, 0.84, 0.92], rgb2=[0.30, 0.34, 0.40], width=256, height=256)
    spec.add_texture(name="floor_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.82, 0.82, 0.80], rgb2=[0.70, 0.70, 0.68],
                     width=512, height=512)
    floor_mat = spec.add_material(name=FLOOR, reflectance=0.05, texrepeat=[4, 4], texuniform=True)
    floor_mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor_grid"
    world = spec.worldbody
    world.add_geom(name=FLOOR, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.05], pos=[0, 0, floor_z],
                   material=FLOOR, group=0)
    world.add_light(name="key", pos=[1.5, -1.0, 2.5], dir=[-0.5, 0.35, -0.8], diffuse=[0.6, 0.6, 0.6],
                    castshadow=True)
    world.add_light(name="fill", pos=[-1.0, 1.5, 2.0], dir=[0.4, -0.6, -0.7], diffuse=[0.3, 0.3, 0.3],
                    castshadow=False)


# ------------------------------------------------------------------------------- tracing surfaces


def add_image_plane(spec: mujoco.MjSpec, rgb: np.ndarray, center: np.ndarray | Sequence[float],
                    size: np.ndarray | Sequence[float], quat: np.ndarray | Sequence[float] = (1.0, 0.0, 0.0, 0.0),
                    name: str = IMAGE_PLANE) -> None:
    """Show an image on a thin visual-only box.

    ``rgb`` is an (H, W, 3) uint8 array, row 0 at the top; ``center`` (m) is the
    centre of the picture's top face, ``size`` (m) its (width, height) along the
    box's local x and y; ``quat`` (w, x, y, z) its orientation. Image column ->
    local +x, image row -> local -y (the picture reads upright seen from +z).
    """
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError("rgb must be an (H, W, 3) uint8 array")
    height, width = rgb.shape[:2]
    tex = spec.add_texture(name=f"{name}_tex", type=mujoco.mjtTexture.mjTEXTURE_2D, width=width, height=height,
                           nchannel=3)
    tex.data = rgb.tobytes()  # the first row of a 2-D texture lands on the box's local +y edge
    mat = spec.add_material(name=f"{name}_mat", specular=0.1, shininess=0.1)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    thickness = 0.001
    rotation = quat_to_mat(quat)
    pos = np.asarray(center, dtype=float) - rotation @ np.array([0.0, 0.0, thickness])
    spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[size[0] / 2, size[1] / 2, thickness],
                            pos=pos.tolist(), quat=list(quat), material=mat.name, contype=0, conaffinity=0,
                            group=GEOM_GROUP_SURFACE)


def add_height_field(spec: mujoco.MjSpec, heights: np.ndarray, center_xy: Sequence[float],
                     size_xy: Sequence[float], z_range: Sequence[float],
                     rgba: Sequence[float] = (0.85, 0.45, 0.15, 0.9), name: str = SURFACE) -> None:
    """Show a surface z(x, y) sampled on a grid as a visual-only height field.

    ``heights`` is (nrow, ncol), row index along +y, column index along +x;
    values are world z (m) and must lie within ``z_range = (z_min, z_max)``.
    ``center_xy`` and ``size_xy`` (full extents, m) place the grid.
    """
    heights = np.asarray(heights, dtype=float)
    z_min, z_max = float(z_range[0]), float(z_range[1])
    span = max(z_max - z_min, 1e-9)
    normalised = np.clip((heights - z_min) / span, 0.0, 1.0)
    base = 0.002
    spec.add_hfield(name=name, nrow=heights.shape[0], ncol=heights.shape[1],
                    size=[size_xy[0] / 2, size_xy[1] / 2, span, base], userdata=normalised.ravel().tolist())
    spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=name,
                            pos=[center_xy[0], center_xy[1], z_min], rgba=list(rgba), contype=0, conaffinity=0,
                            group=GEOM_GROUP_SURFACE)


def image_plane_pose(scenario: Scenario, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the picture lies: centre (m), quaternion (w, x, y, z) and size (m) of the plane.

    Pixel ``(u, v)`` maps to ``origin + scale (u u_axis + v v_axis)``; the
    plane's local axes are x = u_axis, z = the normal on the tool's side and
    y = z x x = ±v_axis (:func:`sawyer_trace.paths.mapping.plane_frame`). Where image rows run
    along local +y (y = v_axis, as MATLAB's coins axes) while :func:`add_image_plane` shows row 0 at
    local +y, the caller flips the picture top to bottom (:func:`image_rows_along_local_y`).
    """
    mapping = scenario.mapping
    u = np.asarray(mapping.u_axis, dtype=float)
    v = np.asarray(mapping.v_axis, dtype=float)
    quat = mat_to_quat(mapping_plane_frame(mapping))
    centre = np.asarray(mapping.origin) + mapping.scale * ((width - 1) / 2 * u + (height - 1) / 2 * v)
    return centre, quat, np.array([width, height]) * mapping.scale


def image_rows_along_local_y(scenario: Scenario) -> bool:
    """Whether image rows run along the image plane's local +y (:func:`image_plane_pose`)."""
    return float(mapping_plane_frame(scenario.mapping)[:, 1] @ np.asarray(scenario.mapping.v_axis, dtype=float)) > 0


def _collide(geom) -> None:
    geom.contype = CONTACT_BIT
    geom.conaffinity = CONTACT_BIT
    geom.condim = 3


def _add_board(spec: mujoco.MjSpec, scenario: Scenario, task_path) -> str:
    """A white board in the mapping plane under the shape, 2 cm beyond the trace points on every side."""
    rotation, quat = plane_frame(scenario.mapping)
    surface = contact_surface(scenario, task_path)
    assert isinstance(surface, PlaneSurface)  # a board only for a kind other than membrane: a plane
    anchor = surface.point  # a point of the board's top face
    local = (np.asarray(task_path.position)[np.asarray(task_path.kind) == Kind.TRACE] - anchor) @ rotation
    lo, hi = local.min(axis=0)[:2] - 0.02, local.max(axis=0)[:2] + 0.02
    centre = anchor + rotation @ np.r_[(lo + hi) / 2, -BOARD_THICKNESS / 2]
    board = spec.worldbody.add_geom(name="board", type=mujoco.mjtGeom.mjGEOM_BOX,
                                    size=[(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, BOARD_THICKNESS / 2],
                                    pos=centre.tolist(), quat=quat.tolist(), rgba=[0.96, 0.96, 0.93, 1.0], group=2)
    _collide(board)
    return "board"


def membrane_hfield(reference, spacing: float = HFIELD_SPACING,
                    margin: float = HFIELD_MARGIN) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x, y, z)`` of the collision height field: the analytic surface on a regular grid (rows along y)
    over the box and ``margin`` beyond it, where the membrane is 0 (its boundary value)."""
    x0, x1 = float(reference.grid_x.min()) - margin, float(reference.grid_x.max()) + margin
    y0, y1 = float(reference.grid_y.min()) - margin, float(reference.grid_y.max()) + margin
    nx = int(np.ceil((x1 - x0) / spacing)) + 1
    ny = int(np.ceil((y1 - y0) / spacing)) + 1
    gx, gy = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny))
    return gx, gy, surface_height(reference)(gx, gy)


def height_solid(gx: np.ndarray, gy: np.ndarray, gz: np.ndarray, depth: float = BOARD_THICKNESS
                 ) -> tuple[np.ndarray, np.ndarray]:
    """A closed triangle mesh of the solid under a height grid (rows along y): the surface on top, a flat bottom
    ``depth`` below its lowest point, four walls. Returns vertices (2 ny nx, 3) and faces (F, 3), outward."""
    ny, nx = gz.shape
    top = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    bottom = top.copy()
    bottom[:, 2] = float(gz.min()) - depth
    vertices = np.vstack([top, bottom])
    index = np.arange(ny * nx).reshape(ny, nx)
    a, b, c, d = index[:-1, :-1].ravel(), index[:-1, 1:].ravel(), index[1:, 1:].ravel(), index[1:, :-1].ravel()
    faces = [np.column_stack([a, b, c]), np.column_stack([a, c, d])]  # top, normal up (x, y right-handed)
    off = ny * nx
    faces += [np.column_stack([a + off, c + off, b + off]), np.column_stack([a + off, d + off, c + off])]
    ring = np.r_[index[0, :], index[1:, -1], index[-1, -2::-1], index[-2:0:-1, 0]]  # boundary, counter-clockwise
    nxt = np.roll(ring, -1)
    faces += [np.column_stack([ring, ring + off, nxt + off]), np.column_stack([ring, nxt + off, nxt])]
    return vertices, np.vstack(faces)


def add_height_solid(spec: mujoco.MjSpec, gx: np.ndarray, gy: np.ndarray, gz: np.ndarray, sdf_depth: int) -> None:
    """The membrane as the tip feels it with ``tool.surface_contact = "sdf"``: the solid under the height grid
    (:func:`height_solid`) as a fixed mesh collided through MuJoCo's octree signed distance field (hidden)."""
    vertices, faces = height_solid(gx, gy, gz)
    name = f"{SURFACE}:solid"
    _mesh_asset(spec, name, vertices, faces)
    mesh = spec.mesh(name)
    mesh.needsdf = True
    mesh.octree_maxdepth = sdf_depth
    geom = spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_SDF, meshname=name,
                                   rgba=[0.85, 0.45, 0.15, 0.0], group=3)
    _collide(geom)


def add_height_pieces(spec: mujoco.MjSpec, reference, cell: float, contact: dict | None = None,
                      strokes: Sequence[float] = (), tolerance: float = np.inf, margin: float = HFIELD_MARGIN) -> int:
    """The membrane as the tip feels it with ``tool.surface_contact = "pieces"`` (the default): the solid under
    the analytic surface as fixed convex pieces (:func:`sawyer_trace.surface.pieces.height_pieces`, hidden, on a
    body of their own) over the membrane's box, and one box whose top face is the floor (the membrane's boundary
    value) under it and ``margin`` beyond. The cells are at most ``cell`` wide, the box's middle lines (the
    membrane's creases) are cell edges, every one of ``strokes`` (the y of a stroke along x) runs along the
    middle of a row of cells, and the cells it runs over are split while their hull lies more than ``tolerance``
    from the surface. ``contact``: geom attributes of all of them (:func:`piece_contact`). Returns the number of
    pieces."""
    height = surface_height(reference)
    x = (float(reference.grid_x.min()), float(reference.grid_x.max()))
    y = (float(reference.grid_y.min()), float(reference.grid_y.max()))
    floor = float(np.nanmin(reference.grid_z))
    xs = cell_lines(*x, cell, fixed=[(x[0] + x[1]) / 2])
    ys = cell_lines(*y, cell, fixed=[(y[0] + y[1]) / 2], centred=strokes)
    pieces = height_pieces(height, xs, ys, floor, PIECE_DEPTH, tolerance, rows=strokes)
    body = spec.worldbody.add_body(name=f"{SURFACE}:pieces")
    hidden = {"rgba": [0.85, 0.45, 0.15, 0.0], "group": 3}
    geoms = []
    for i, points in enumerate(pieces):
        name = f"{SURFACE}:piece:{i}"
        mesh = spec.add_mesh(name=name)
        mesh.uservert = points.ravel().tolist()  # no faces: MuJoCo collides the points' convex hull
        geoms.append(body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, **hidden))
    half = ((x[1] - x[0]) / 2 + margin, (y[1] - y[0]) / 2 + margin, BOARD_THICKNESS / 2)
    geoms.append(body.add_geom(name=f"{SURFACE}:floor", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(half),
                               pos=[(x[0] + x[1]) / 2, (y[0] + y[1]) / 2, floor - half[2]], **hidden))
    for geom in geoms:
        _collide(geom)
        for key, value in (contact or {}).items():
            setattr(geom, key, value)
    return len(pieces)


def strokes_along_x(task_path: TaskPath) -> list[float]:
    """The y (m) of every trace segment that runs along x at one y (the membrane's strokes), in order: its
    median y, where its points stay within 1 mm of one y (a pen's rest tip, pressed past the surface along the
    tool axis, leans a little off its stroke's line on a slope)."""
    trace = np.asarray(task_path.kind) == Kind.TRACE
    segment = np.asarray(task_path.segment)
    position = np.asarray(task_path.position)
    out = []
    for k in np.unique(segment[trace]):
        y = position[trace & (segment == k), 1]
        if np.ptp(y) < 1e-3:
            out.append(float(np.median(y)))
    return out


def piece_contact(scenario: Scenario) -> dict:
    """How the tip's contacts with the membrane's pieces are solved: the tool's friction and solref, and
    ``surface.piece_solimp``, on geoms of a priority above the tip's (so MuJoCo takes theirs). Where the tip
    slides along a seam, two pieces share its load; with the tip's solimp (a constant impedance) each contact
    is then half as deep, and the soft contact's sliding friction lifts the tip out of both for a step (7
    touch-downs for 6 on draw-membrane). An impedance rising from 0.8 at first touch to 0.99 within 0.1 mm
    keeps it on them, measured at every piece size from 2.4 mm to 1 cm (docs/drawing.md)."""
    tool = scenario.tool
    return {"priority": 2, "friction": [tool.friction, 0.005, 0.0001], "condim": 3 if tool.friction > 0 else 1,
            "solref": list(tool.solref), "solimp": list(scenario.surface.piece_solimp)}


def add_contact_patch(spec: mujoco.MjSpec) -> None:
    """The membrane as the tip feels it: a thin box on a mocap body whose top face the run keeps tangent to the
    analytic surface at the planned contact point, every step (:meth:`sawyer_trace.tool.PenSetup.patch_pose`).
    Hidden (group 3); the height field shows the surface."""
    body = spec.worldbody.add_body(name=PATCH, mocap=True)
    box = body.add_geom(name=PATCH, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(PATCH_HALF),
                        pos=[0.0, 0.0, -PATCH_HALF[2]], rgba=[0.85, 0.45, 0.15, 0.0], group=3)
    _collide(box)


def _mesh_asset(spec: mujoco.MjSpec, name: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    mesh = spec.add_mesh(name=name)
    mesh.uservert = np.asarray(vertices, dtype=float).ravel().tolist()
    mesh.userface = np.asarray(faces, dtype=np.int64).ravel().tolist()


def add_table(spec: mujoco.MjSpec, bounds: np.ndarray) -> None:
    """A table for a part to stand on (``surface.table``), seen only (no contacts): its top face at the part's
    lowest point, :data:`TABLE_MARGIN` beyond the part's footprint (``bounds``: its world box, (2, 3)), on four
    legs down to the floor."""
    (x0, y0, z0), (x1, y1, _) = np.asarray(bounds, dtype=float)
    half = np.array([(x1 - x0) / 2 + TABLE_MARGIN, (y1 - y0) / 2 + TABLE_MARGIN, TABLE_THICKNESS / 2])
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, z0 - half[2]])
    seen = {"rgba": list(TABLE_RGBA), "group": GEOM_GROUP_SURFACE, "contype": 0, "conaffinity": 0}
    world = spec.worldbody
    world.add_geom(name=TABLE, type=mujoco.mjtGeom.mjGEOM_BOX, size=half.tolist(), pos=centre.tolist(), **seen)
    floor = spec.geom(FLOOR)
    bottom = float(floor.pos[2]) if floor is not None else centre[2] - 0.5
    leg = (z0 - TABLE_THICKNESS - bottom) / 2
    if leg <= 0:
        return
    for i, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1))):
        at = centre + [sx * (half[0] - 0.02), sy * (half[1] - 0.02), 0.0]
        world.add_geom(name=f"{TABLE}:leg:{i}", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.015, leg, 0],
                       pos=[at[0], at[1], bottom + leg], **seen)


def add_part(spec: mujoco.MjSpec, scenario: Scenario, pen: bool, source: str | None = None) -> str:
    """The part of ``[surface]`` as a fixed body: a visible geom named :data:`PART` (the sphere or cylinder
    itself, or the mesh) and, with the pen, what the tip collides with (``surface.collision``): the primitive,
    the mesh's convex hull, its convex pieces (``part:<i>``, hidden) or its SDF. Returns :data:`PART`."""
    config = scenario.surface
    rotation, position = part_pose(config)
    quat = mat_to_quat(rotation).tolist()
    mode = collision_mode(config, None if config.kind != "mesh" else load_part(config, source))
    body = spec.worldbody.add_body(name=PART, pos=position.tolist(), quat=quat)
    visual = {"rgba": list(PART_RGBA), "group": GEOM_GROUP_SURFACE, "contype": 0, "conaffinity": 0}
    if config.table:
        add_table(spec, load_part(config, source).world_mesh().bounds)
    if mode == "primitive":
        if config.kind == "sphere":
            geom = body.add_geom(name=PART, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[config.radius, 0, 0], **visual)
        else:
            geom = body.add_geom(name=PART, type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                                 size=[config.radius, config.length / 2, 0], **visual)
        if pen:
            _collide(geom)
        return PART
    part = load_part(config, source)
    _mesh_asset(spec, PART, part.vertices, part.faces)
    if mode == "sdf":
        mesh = spec.mesh(PART)
        mesh.needsdf = True
        mesh.octree_maxdepth = config.sdf_depth
    geom = body.add_geom(name=PART, type=mujoco.mjtGeom.mjGEOM_SDF if mode == "sdf" else mujoco.mjtGeom.mjGEOM_MESH,
                         meshname=PART, **visual)
    if not pen:
        return PART
    if mode in ("hull", "sdf"):
        _collide(geom)
        return PART
    pieces, _ = convex_pieces(config, part)
    for i, (vertices, faces) in enumerate(pieces):
        name = f"{PART}:{i}"
        _mesh_asset(spec, name, vertices, faces)
        piece = body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, rgba=[0.8, 0.5, 0.2, 0.0],
                              group=3)
        _collide(piece)
    return PART


def add_tracing_surface(spec: mujoco.MjSpec, scenario: Scenario, task_path: TaskPath,
                        image_file: str | Path | None = None) -> str | None:
    """Add the scenario's surface to ``spec``; returns the geom name (``image_plane``, ``surface``, ``board``)
    or None. With the pen the surface collides with its tip (module docstring).

    The image is ``image_file`` (default: ``scenario.source.image``, already absolute after validation).
    """
    kind = scenario.source.kind
    pen = scenario.tool.kind == "pen"
    if scenario.surface.kind != "auto":  # a part of [surface]: the one surface, whatever the source
        return add_part(spec, scenario, pen)
    if kind == "image":
        import cv2

        image_file = scenario.source.image if image_file is None else image_file
        bgr = cv2.imread(str(image_file), cv2.IMREAD_COLOR)
        if bgr is None:  # the path stage read it already; only a file changed meanwhile gets here
            raise UserError("cannot decode the image for the scene", file=image_file, field="source.image")
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        centre, quat, size = image_plane_pose(scenario, rgb.shape[1], rgb.shape[0])
        add_image_plane(spec, np.flipud(rgb) if image_rows_along_local_y(scenario) else rgb, centre, size, quat)
        if pen:  # a board under the picture's thin plate, flush with its top face
            plane = spec.geom(IMAGE_PLANE)
            _collide(plane)
            plane.size = [size[0] / 2, size[1] / 2, BOARD_THICKNESS / 2]
            plane.pos = (np.asarray(centre) - quat_to_mat(quat)[:, 2] * BOARD_THICKNESS / 2).tolist()
        return IMAGE_PLANE
    reference = task_path.reference
    if kind == "membrane" and isinstance(reference, SurfaceReference) and pen:
        margin = HFIELD_MARGIN + scenario.source.membrane.overrun  # the floor reaches past the strokes' ends
        gx, gy, gz = membrane_hfield(reference, margin=margin)
        centre_xy = ((gx.min() + gx.max()) / 2, (gy.min() + gy.max()) / 2)
        size_xy = (gx.max() - gx.min(), gy.max() - gy.min())
        add_height_field(spec, gz, centre_xy, size_xy, (float(gz.min()), float(gz.max())))
        if scenario.tool.surface_contact == "hfield":
            _collide(spec.geom(SURFACE))
        elif scenario.tool.surface_contact == "sdf":
            add_height_solid(spec, gx, gy, gz, scenario.surface.sdf_depth)
        elif scenario.tool.surface_contact == "patch":
            add_contact_patch(spec)
        else:
            add_height_pieces(spec, reference, scenario.surface.piece_size, piece_contact(scenario),
                              strokes_along_x(task_path), scenario.surface.piece_tolerance, margin)
        return SURFACE
    if kind == "membrane" and isinstance(reference, SurfaceReference):
        gx, gy = reference.grid_x, reference.grid_y
        gz = np.nan_to_num(reference.grid_z, nan=float(np.nanmin(reference.grid_z)))
        centre_xy = ((gx.min() + gx.max()) / 2, (gy.min() + gy.max()) / 2)
        size_xy = (gx.max() - gx.min(), gy.max() - gy.min())
        add_height_field(spec, gz, centre_xy, size_xy, (float(gz.min()), float(gz.max())))
        return SURFACE
    if pen and kind != "membrane":
        return _add_board(spec, scenario, task_path)
    return None


def hfield_gap(model: mujoco.MjModel, reference, spacing: float = 0.0005) -> tuple[float, float]:
    """Max and RMS vertical gap (m) between the compiled collision height field and the analytic surface:
    MuJoCo casts a ray straight down onto the height field at points every ``spacing`` m over the box."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    gid = model.geom(SURFACE).id
    top = float(model.geom_pos[gid][2] + model.hfield_size[model.geom_dataid[gid]][2]) + 0.01
    x0, x1 = float(reference.grid_x.min()), float(reference.grid_x.max())
    y0, y1 = float(reference.grid_y.min()), float(reference.grid_y.max())
    xs, ys = np.meshgrid(np.arange(x0, x1, spacing), np.arange(y0, y1, spacing))
    groups = np.zeros(6, dtype=np.uint8)
    groups[model.geom_group[gid]] = 1
    hit = np.zeros(1, dtype=np.int32)
    heights = np.empty(xs.size)
    for k, (x, y) in enumerate(zip(xs.ravel(), ys.ravel())):
        distance = mujoco.mj_ray(model, data, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), groups, 1, -1, hit)
        heights[k] = top - distance if hit[0] == gid else np.nan
    gap = heights - surface_height(reference)(xs.ravel(), ys.ravel())
    return float(np.nanmax(np.abs(gap))), float(np.sqrt(np.nanmean(gap ** 2)))
