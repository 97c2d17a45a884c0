"""The world around the robot: floor, sky, lights, cameras, and the shape being traced shown as a surface.

Kept apart from the robot (:mod:`sawyer_trace.model`), as MuJoCo Menagerie
keeps ``scene.xml`` apart from ``sawyer.xml``:

* :func:`add_world`: the floor under the robot, the sky, two lights, the
  profile's cameras around the workspace and the wrist camera (called by the
  robot loaders unless ``ConvertOptions.scene`` is off);
* :func:`add_tracing_surface`: the scenario's shape as a visual-only surface:
  for image sources the photo itself on a thin plane where the pixel -> world
  mapping puts it (:func:`add_image_plane`), for the membrane a height field
  over its task-space box (:func:`add_height_field`); parametric shapes and CSV
  paths add nothing.

The surface never collides (``contype = conaffinity = 0``): the tool traces
*on* it without contact forces.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import mujoco
import numpy as np

from sawyer_trace.errors import UserError
from sawyer_trace.names import FLOOR, GEOM_GROUP_SURFACE, IMAGE_PLANE, SURFACE, WRIST_CAMERA
from sawyer_trace.rotations import look_at_quat, mat_to_quat, quat_to_mat

if TYPE_CHECKING:
    from sawyer_trace.model.profile import RobotProfile
    from sawyer_trace.pathtypes import TaskPath
    from sawyer_trace.scenario import Scenario


# ------------------------------------------------------------------------------- the world


def add_world(spec: mujoco.MjSpec, floor_z: float, profile: RobotProfile) -> None:
    """Floor at height ``floor_z`` (m), sky, lights, the profile's cameras and the wrist camera."""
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
    for name, camera in profile.cameras.items():
        world.add_camera(name=name, pos=list(camera.eye), quat=look_at_quat(camera.eye, camera.target).tolist(),
                         fovy=camera.fovy)
    site = spec.site(profile.ee_site)
    if site is not None and profile.wrist_camera is not None:
        # behind the tool point, looking along the tool axis (+z of the site): camera -z = site +z
        frame = quat_to_mat(np.array(site.quat))
        rotation = frame @ np.diag([1.0, -1.0, -1.0])
        offset = frame @ np.array(profile.wrist_camera.offset)
        site.parent.add_camera(name=WRIST_CAMERA, pos=(np.array(site.pos) + offset).tolist(),
                               quat=mat_to_quat(rotation).tolist(), fovy=profile.wrist_camera.fovy)


# ------------------------------------------------------------------------------- tracing surfaces


def add_image_plane(spec: mujoco.MjSpec, rgb: np.ndarray, center: Sequence[float], size: Sequence[float],
                    quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0), name: str = IMAGE_PLANE) -> None:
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
    plane's local axes are x = u_axis, z = u_axis x v_axis (the normal) and
    y = z x x = v_axis. Image rows therefore run along local +y, while
    :func:`add_image_plane` shows row 0 at local +y: the caller flips the
    picture top to bottom.
    """
    mapping = scenario.mapping
    u = np.asarray(mapping.u_axis, dtype=float)
    v = np.asarray(mapping.v_axis, dtype=float)
    quat = mat_to_quat(np.column_stack([u, v, np.cross(u, v)]))
    centre = np.asarray(mapping.origin) + mapping.scale * ((width - 1) / 2 * u + (height - 1) / 2 * v)
    return centre, quat, np.array([width, height]) * mapping.scale


def add_tracing_surface(spec: mujoco.MjSpec, scenario: Scenario, task_path: TaskPath,
                        image_file: str | Path | None = None) -> str | None:
    """Add the scenario's surface to ``spec``; returns the geom name (``image_plane``, ``surface``) or None.

    The image is ``image_file`` (default: ``scenario.source.image``, already absolute after validation).
    """
    from sawyer_trace.paths.reference import SurfaceReference

    kind = scenario.source.kind
    if kind == "image":
        import cv2

        image_file = scenario.source.image if image_file is None else image_file
        bgr = cv2.imread(str(image_file), cv2.IMREAD_COLOR)
        if bgr is None:  # the path stage read it already; only a file changed meanwhile gets here
            raise UserError("cannot decode the image for the scene", file=image_file, field="source.image")
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        centre, quat, size = image_plane_pose(scenario, rgb.shape[1], rgb.shape[0])
        add_image_plane(spec, np.flipud(rgb), centre, size, quat)
        return IMAGE_PLANE
    reference = task_path.reference
    if kind == "membrane" and isinstance(reference, SurfaceReference):
        gx, gy = reference.grid_x, reference.grid_y
        gz = np.nan_to_num(reference.grid_z, nan=float(np.nanmin(reference.grid_z)))
        centre = ((gx.min() + gx.max()) / 2, (gy.min() + gy.max()) / 2)
        size = (gx.max() - gx.min(), gy.max() - gy.min())
        add_height_field(spec, gz, centre, size, (float(gz.min()), float(gz.max())))
        return SURFACE
    return None
