"""``/source/image``: the input picture of an image scenario with the boundaries traced drawn on it (PNG)."""

from __future__ import annotations

import cv2
import mujoco
import numpy as np

from sawyer_trace.names import IMAGE_PLANE
from sawyer_trace.pathtypes import TaskPath
from sawyer_trace.record.scene_update import geom_texture
from sawyer_trace.reference import PolylineReference
from sawyer_trace.scenario import MappingConfig


def annotated_source_image(model: mujoco.MjModel, task_path: TaskPath, mapping: MappingConfig) -> bytes | None:
    """The input picture of an image scenario with the boundaries traced drawn on it (PNG bytes), or None.

    Nothing is read or segmented again: the picture is the texture of the model's ``image_plane``
    (the run's scene), the boundaries are the task path's reference loops mapped back to pixels
    (``mapping`` inverted). Outer boundaries in green, holes (loops inside an odd number of others)
    in orange, 1 px anti-aliased."""
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, IMAGE_PLANE)
    reference = task_path.reference
    if g < 0 or not isinstance(reference, PolylineReference) or not reference.boundaries:
        return None
    texture = geom_texture(model, g)
    if texture is None or texture.shape[2] != 3:
        return None
    rgb = np.flipud(texture)
    image = np.ascontiguousarray(rgb[:, :, ::-1])  # BGR for OpenCV
    axes = np.array([mapping.u_axis, mapping.v_axis], dtype=float)  # world = origin + scale * [col, row] @ axes
    to_pixels = np.linalg.pinv(axes)
    loops = [((np.asarray(b, dtype=float) - np.asarray(mapping.origin, dtype=float)) / mapping.scale) @ to_pixels
             for b in reference.boundaries]
    contours = [loop.astype(np.float32).reshape(-1, 1, 2) for loop in loops]
    shift = 4  # sub-pixel vertices: fixed point with 4 fractional bits
    for k, loop in enumerate(loops):
        inside = sum(cv2.pointPolygonTest(c, (float(loop[0, 0]), float(loop[0, 1])), False) > 0
                     for j, c in enumerate(contours) if j != k)
        pts = np.round(loop * (1 << shift)).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(image, [pts], True, (0, 140, 255) if inside % 2 else (40, 220, 40), 1, cv2.LINE_AA, shift)
    ok, png = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("OpenCV could not encode the source image as PNG")
    return png.tobytes()
