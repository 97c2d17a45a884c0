"""The run's scene: the photo lies where the pixel -> world mapping puts the traced boundaries.

Checked by rendering: every coin's centre (the centroid of its traced boundary, in world coordinates) is
projected into the top camera with the pinhole model of MuJoCo's camera, and the rendered picture must be a
bright coin there and the dark background well outside the coin.
"""

from __future__ import annotations

import math

import cv2
import mujoco
import numpy as np
import pytest

from sawyer_trace.errors import UserError
from sawyer_trace.model import load_sawyer
from sawyer_trace.paths import build_task_path
from sawyer_trace.paths.mapping import pixels_to_world
from sawyer_trace.resources import resolve_data_path
from sawyer_trace.scenario import load_scenario
from sawyer_trace.world import add_tracing_surface


def _project(model, data, camera: str, points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel (column, row) of world points in a MuJoCo camera (it looks along its -z, +y up)."""
    cam = model.camera(camera).id
    pos, rot = data.cam_xpos[cam], data.cam_xmat[cam].reshape(3, 3)
    local = (points - pos) @ rot
    f = (height / 2) / math.tan(math.radians(model.cam_fovy[cam]) / 2)
    return np.column_stack([width / 2 + f * local[:, 0] / -local[:, 2], height / 2 - f * local[:, 1] / -local[:, 2]])


def test_photo_lies_under_the_traced_boundaries():
    from sawyer_trace.record.video.gl import OffscreenRenderer, probe_gl

    try:
        probe_gl()
    except UserError as error:
        pytest.skip(f"no offscreen OpenGL here: {error}")
    loaded = load_scenario("coins")
    scenario = loaded.scenario
    robot = load_sawyer()
    path = build_task_path(scenario, loaded.base_dir)
    spec = robot.spec.copy()
    assert add_tracing_surface(spec, scenario, path, resolve_data_path(scenario.source.image, loaded.base_dir)) \
        == "image_plane"
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:] = robot.neutral_q
    data.qpos[list(robot.joint_names).index("right_j0")] = 2.5  # swing the arm away from the picture
    mujoco.mj_forward(model, data)
    width, height = 640, 480
    renderer = OffscreenRenderer(model, width, height, "top")
    renderer.update(data)
    image = renderer.render().astype(float).mean(axis=2)
    renderer.close()
    boundaries = path.reference.boundaries
    centres = np.array([b.mean(axis=0) for b in boundaries])
    radii = np.array([np.linalg.norm(b - b.mean(axis=0), axis=1).mean() for b in boundaries])
    # background: a grid over the picture (pixel -> world), keeping points well clear of every coin
    picture = cv2.imread(str(resolve_data_path(scenario.source.image, loaded.base_dir)))
    cols, rows = np.meshgrid(np.linspace(10, picture.shape[1] - 11, 25), np.linspace(10, picture.shape[0] - 11, 20))
    grid = pixels_to_world(np.column_stack([cols.ravel(), rows.ravel()]), scenario.mapping)
    clear = np.all(np.linalg.norm(grid[:, None, :] - centres[None], axis=2) > 1.4 * radii[None], axis=1)
    assert clear.sum() > 100

    def values(points):
        pixels = np.rint(_project(model, data, "top", points, width, height)).astype(int)
        return image[pixels[:, 1], pixels[:, 0]]

    coins, background = values(centres), values(grid[clear])
    assert coins.min() > background.max() + 20, (coins.min(), background.max())
