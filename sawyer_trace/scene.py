"""The scene a run simulates: the robot plus the shape it traces, shown as a visual-only surface.

* image sources: the photo itself on a thin plane where the pixel -> world
  mapping puts it (so the video and the MCAP show the tool tracing the real
  picture);
* the membrane: the surface as a height field over its task-space box;
* parametric shapes and CSV paths: nothing is added.

Without a pen (``tool.kind = "none"``) the surface never collides
(``contype = conaffinity = 0``): the tool traces *on* it without contact
forces. With the pen it is a real surface the tip touches (contact bit
:data:`~sawyer_trace.tool.CONTACT_BIT`, which nothing else of the robot has):

* image sources: the photo on a 1 cm board (a box whose top face is the image plane);
* parametric shapes and CSV paths: a white board in the mapping plane under the shape;
* the membrane: a height field sampled from the analytic surface every
  :data:`HFIELD_SPACING` m (and 1 cm beyond the box, where the membrane is 0), so
  the collision surface and the surface the metrics use agree to a few µm
  (:func:`hfield_gap` measures it; docs/drawing.md gives the figures).

:func:`contact_surface` is the same surface as geometry for the planner
(:class:`~sawyer_trace.tool.PlaneSurface` or :class:`~sawyer_trace.tool.HeightSurface`).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import mujoco
import numpy as np

from sawyer_trace.errors import UserError
from sawyer_trace.model import add_height_field, add_image_plane
from sawyer_trace.paths.reference import SurfaceReference
from sawyer_trace.scenario import Scenario
from sawyer_trace.tool import CONTACT_BIT, HeightSurface, PlaneSurface

#: Grid spacing of the membrane's collision height field (m).
HFIELD_SPACING = 0.001
#: The membrane's collision height field reaches this far beyond its box (m), at height 0 of the membrane.
HFIELD_MARGIN = 0.01
BOARD_THICKNESS = 0.01


def image_plane_pose(scenario: Scenario, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the picture lies: centre (m), quaternion (w, x, y, z) and size (m) of the plane.

    Pixel ``(u, v)`` maps to ``origin + scale (u u_axis + v v_axis)``; the
    plane's local axes are x = u_axis, z = u_axis x v_axis (the normal) and
    y = z x x = v_axis. Image rows therefore run along local +y, while
    :func:`~sawyer_trace.model.add_image_plane` shows row 0 at local +y: the
    caller flips the picture top to bottom.
    """
    mapping = scenario.mapping
    u = np.asarray(mapping.u_axis, dtype=float)
    v = np.asarray(mapping.v_axis, dtype=float)
    rotation = np.column_stack([u, v, np.cross(u, v)])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.ravel())
    centre = np.asarray(mapping.origin) + mapping.scale * ((width - 1) / 2 * u + (height - 1) / 2 * v)
    return centre, quat, np.array([width, height]) * mapping.scale


def _collide(geom) -> None:
    geom.contype = CONTACT_BIT
    geom.conaffinity = CONTACT_BIT
    geom.condim = 3


def _plane_frame(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    u = np.asarray(scenario.mapping.u_axis, dtype=float)
    v = np.asarray(scenario.mapping.v_axis, dtype=float)
    rotation = np.column_stack([u, v, np.cross(u, v)])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.ravel())
    return rotation, quat


def _add_board(spec: mujoco.MjSpec, scenario: Scenario, task_path) -> str:
    """A white board in the mapping plane under the shape, 2 cm beyond the trace points on every side."""
    rotation, quat = _plane_frame(scenario)
    local = (np.asarray(task_path.position)[np.asarray(task_path.kind) == 2] - scenario.source.shape.centre) @ rotation
    lo, hi = local.min(axis=0)[:2] - 0.02, local.max(axis=0)[:2] + 0.02
    centre_local = np.r_[(lo + hi) / 2, -BOARD_THICKNESS / 2]
    centre = np.asarray(scenario.source.shape.centre, dtype=float) + rotation @ centre_local
    board = spec.worldbody.add_geom(name="board", type=mujoco.mjtGeom.mjGEOM_BOX,
                                    size=[(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, BOARD_THICKNESS / 2],
                                    pos=centre.tolist(), quat=quat.tolist(), rgba=[0.96, 0.96, 0.93, 1.0], group=2)
    _collide(board)
    return "board"


def membrane_hfield(reference: SurfaceReference, spacing: float = HFIELD_SPACING,
                    margin: float = HFIELD_MARGIN) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x, y, z)`` of the collision height field: the analytic surface on a regular grid (rows along y)
    over the box and ``margin`` beyond it, where the membrane is 0 (its boundary value)."""
    x0, x1 = float(reference.grid_x.min()) - margin, float(reference.grid_x.max()) + margin
    y0, y1 = float(reference.grid_y.min()) - margin, float(reference.grid_y.max()) + margin
    nx = int(np.ceil((x1 - x0) / spacing)) + 1
    ny = int(np.ceil((y1 - y0) / spacing)) + 1
    gx, gy = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny))
    return gx, gy, surface_height(reference)(gx, gy)


def surface_height(reference: SurfaceReference):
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


#: Name of the membrane's contact patch (a mocap body and its box).
PATCH = "surface:patch"
PATCH_HALF = (0.01, 0.01, 0.001)  # m: half sizes of the patch box


def add_contact_patch(spec: mujoco.MjSpec) -> None:
    """The membrane as the tip feels it: a thin box on a mocap body whose top face the run keeps tangent to the
    analytic surface at the planned contact point, every step (:meth:`sawyer_trace.tool.PenSetup.patch_pose`).
    Hidden (group 3); the height field shows the surface."""
    body = spec.worldbody.add_body(name=PATCH, mocap=True)
    box = body.add_geom(name=PATCH, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(PATCH_HALF),
                        pos=[0.0, 0.0, -PATCH_HALF[2]], rgba=[0.85, 0.45, 0.15, 0.0], group=3)
    _collide(box)


def contact_surface(scenario: Scenario, task_path):
    """The surface the pen draws on, as geometry for the planner (matches :func:`add_tracing_surface`)."""
    kind = scenario.source.kind
    reference = getattr(task_path, "reference", None)
    if kind == "membrane" and isinstance(reference, SurfaceReference):
        return HeightSurface(surface_height(reference))
    rotation, _ = _plane_frame(scenario)
    point = np.asarray(scenario.mapping.origin if kind == "image" else scenario.source.shape.centre, dtype=float)
    if kind == "csv":  # the board lies under the path's first trace point
        point = np.asarray(task_path.position)[np.asarray(task_path.kind) == 2][0]
    return PlaneSurface(point=point, normal=rotation[:, 2].copy())


def add_tracing_surface(spec: mujoco.MjSpec, scenario: Scenario, task_path, image_file: Path | None = None) -> str | None:
    """Add the scenario's surface to ``spec``; returns the geom name (``image_plane``, ``surface``, ``board``)
    or None. With the pen the surface collides with its tip (module docstring)."""
    kind = scenario.source.kind
    pen = scenario.tool.kind == "pen"
    if kind == "image" and image_file is not None:
        bgr = cv2.imread(str(image_file), cv2.IMREAD_COLOR)
        if bgr is None:  # the path stage read it already; only a file changed meanwhile gets here
            raise UserError("cannot decode the image for the scene", file=image_file, field="source.image")
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        centre, quat, size = image_plane_pose(scenario, rgb.shape[1], rgb.shape[0])
        add_image_plane(spec, np.flipud(rgb), centre, size, quat)
        if pen:
            plane = spec.geom("image_plane")
            _collide(plane)
            normal = _quat_mat(quat)[:, 2]  # a board under the picture's thin plate, flush with its top face
            plane.size = [size[0] / 2, size[1] / 2, BOARD_THICKNESS / 2]
            plane.pos = (np.asarray(centre) - normal * BOARD_THICKNESS / 2).tolist()
        return "image_plane"
    reference = getattr(task_path, "reference", None)
    if kind == "membrane" and isinstance(reference, SurfaceReference) and pen:
        gx, gy, gz = membrane_hfield(reference)
        centre = ((gx.min() + gx.max()) / 2, (gy.min() + gy.max()) / 2)
        size = (gx.max() - gx.min(), gy.max() - gy.min())
        add_height_field(spec, gz, centre, size, (float(gz.min()), float(gz.max())))
        if scenario.tool.surface_contact == "hfield":
            _collide(spec.geom("surface"))
        else:
            add_contact_patch(spec)
        return "surface"
    if kind == "membrane" and isinstance(reference, SurfaceReference):
        gx, gy = reference.grid_x, reference.grid_y
        gz = np.nan_to_num(reference.grid_z, nan=float(np.nanmin(reference.grid_z)))
        centre = ((gx.min() + gx.max()) / 2, (gy.min() + gy.max()) / 2)
        size = (gx.max() - gx.min(), gy.max() - gy.min())
        add_height_field(spec, gz, centre, size, (float(gz.min()), float(gz.max())))
        return "surface"
    if pen and kind != "membrane":
        return _add_board(spec, scenario, task_path)
    return None


def _quat_mat(quat) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


def hfield_gap(model: mujoco.MjModel, reference: SurfaceReference, spacing: float = 0.0005) -> tuple[float, float]:
    """Max and RMS vertical gap (m) between the compiled collision height field and the analytic surface:
    MuJoCo casts a ray straight down onto the height field at points every ``spacing`` m over the box."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    gid = model.geom("surface").id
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
