"""Ink as people see it: ``ink.png``, and the pen's channels in ``run.mcap``.

The ink itself (where the tip pressed with at least ``tool.ink_threshold`` newtons, as strokes) is
:class:`~sawyer_trace.metrics.ink.InkTrace`; :class:`InkRecorder` follows it and rasterises it, and
:class:`~sawyer_trace.record.mcap.contact.ContactChannels` puts it and the contact force on the MCAP
channels ``/ink`` and ``/contact/force``.

``ink.png`` is the drawing itself, dark blue ink on a transparent background
(RGBA, lines ``tool.ink_width`` wide, at least one pixel, drawn without
anti-aliasing so that the same run gives the same bytes):

* image sources: in the source image's pixel frame (same width and height,
  pixel ``(u, v)`` where the mapping puts pixel ``(u, v)`` of the photo), so it
  lies over the input photo as is;
* every other source: in surface coordinates, ``tool.ink_pixel`` metres a
  pixel: world x, y for the membrane (column along +x, row along −y, the top-left
  pixel at the largest y), the mapping plane's ``u_axis``, ``v_axis`` for
  shapes on a board (the board's extent); a drawing projected onto a part
  (``mapping.project``) in its own plane (the unrolled cylinder for ``wrap``:
  :func:`sawyer_trace.surface.projection.flatten`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from sawyer_trace.atomic import atomic_open
from sawyer_trace.metrics.ink import InkTrace
from sawyer_trace.pathtypes import Kind, TaskPath
from sawyer_trace.reference import SurfaceReference
from sawyer_trace.scenario import Scenario
from sawyer_trace.sim import SimContext
from sawyer_trace.surface.projection import flatten

#: File name of the drawing in the run folder.
INK_NAME = "ink.png"
INK_RGBA = (20, 40, 140, 255)  # dark blue felt-tip ink
_SHIFT = 4  # fractional bits of cv2's sub-pixel line positions


# ------------------------------------------------------------------------------- ink.png


#: World points ``(M, 3)`` (m) to ink.png pixel coordinates ``(M, 2)`` (column, row).
ToPixels = Callable[[np.ndarray], np.ndarray]


def ink_frame(scenario: Scenario, task_path: TaskPath,
              image_size: tuple[int, int] | None) -> tuple[ToPixels, tuple[int, int]]:
    """How world points map to ink.png pixels: ``(to_pixels, (width, height))``, ``to_pixels`` taking
    (M, 3) m to (M, 2) pixel coordinates (column, row), pixel centres at integers (module docstring)."""
    kind = scenario.source.kind
    mapping = scenario.mapping
    if kind == "image" and image_size is not None:
        origin = np.asarray(mapping.origin, dtype=float)
        axes = np.array([mapping.u_axis, mapping.v_axis], dtype=float)

        def image_pixels(points: np.ndarray) -> np.ndarray:
            return (np.asarray(points) - origin) @ axes.T / mapping.scale

        return image_pixels, image_size
    pixel = scenario.tool.ink_pixel
    reference = task_path.reference
    if kind == "membrane" and isinstance(reference, SurfaceReference):
        x0, x1 = float(reference.grid_x.min()), float(reference.grid_x.max())
        y0, y1 = float(reference.grid_y.min()), float(reference.grid_y.max())
        size = (round((x1 - x0) / pixel) + 1, round((y1 - y0) / pixel) + 1)

        def surface_pixels(points: np.ndarray) -> np.ndarray:
            p = np.asarray(points)
            return np.column_stack([(p[:, 0] - x0) / pixel, (y1 - p[:, 1]) / pixel])

        return surface_pixels, size
    u = np.asarray(mapping.u_axis, dtype=float)
    v = np.asarray(mapping.v_axis, dtype=float)
    trace = np.asarray(task_path.position)[np.asarray(task_path.kind) == Kind.TRACE]
    flat = flatten(scenario)  # a drawing projected onto a part: back into its plane, a cylinder unrolled (issue 25)
    if flat is not None:
        trace = flat(trace)
    local = trace @ np.array([u, v]).T
    lo, hi = local.min(axis=0) - 0.02, local.max(axis=0) + 0.02  # the board's extent (world.py)
    size = (round((hi[0] - lo[0]) / pixel) + 1, round((hi[1] - lo[1]) / pixel) + 1)

    def to_pixels(points: np.ndarray) -> np.ndarray:
        points = np.asarray(points) if flat is None else flat(np.asarray(points))
        return (points @ np.array([u, v]).T - lo) / pixel

    return to_pixels, size


def rasterise(strokes: list[np.ndarray], to_pixels: ToPixels, size: tuple[int, int], width_px: float) -> np.ndarray:
    """The strokes drawn into an (H, W, 4) RGBA image: ink colour where drawn, transparent elsewhere."""
    width, height = size
    mask = np.zeros((height, width), dtype=np.uint8)
    thickness = max(1, round(width_px))
    scale = 1 << _SHIFT
    for stroke in strokes:
        pixels = np.round(to_pixels(stroke) * scale).astype(np.int32)
        if len(pixels) == 1:
            pixels = np.vstack([pixels, pixels])
        cv2.polylines(mask, [pixels.reshape(-1, 1, 2)], isClosed=False, color=255, thickness=thickness,
                      lineType=cv2.LINE_8, shift=_SHIFT)
    image = np.zeros((height, width, 4), dtype=np.uint8)
    image[mask > 0] = INK_RGBA
    return image


def write_png(path: Path, rgba: np.ndarray) -> Path:
    """Write an RGBA image as PNG (fixed compression level: the same pixels give the same bytes), atomically."""
    bgra = cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA)
    ok, png = cv2.imencode(".png", bgra, [cv2.IMWRITE_PNG_COMPRESSION, 6])
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise RuntimeError("PNG encoding failed")
    with atomic_open(path, "wb") as handle:
        handle.write(png.tobytes())
    return path


class InkRecorder(InkTrace):
    """Follows the ink and writes ``ink.png`` into the run folder on close (see the module docstring)."""

    def __init__(self, path: str | Path, scenario: Scenario):
        super().__init__(scenario.tool.ink_threshold)
        self.path = Path(path)
        self.scenario = scenario
        self._frame: tuple[ToPixels, tuple[int, int]] | None = None
        self._width_px = 1.0

    def on_start(self, context: SimContext) -> None:
        scenario = self.scenario
        size = None
        if scenario.source.kind == "image":
            image = cv2.imread(str(scenario.source.image), cv2.IMREAD_UNCHANGED)
            if image is not None:
                size = (image.shape[1], image.shape[0])
        self._frame = ink_frame(scenario, context.plan.task_path, size)
        pixel = scenario.mapping.scale if (scenario.source.kind == "image" and size) else scenario.tool.ink_pixel
        self._width_px = scenario.tool.ink_width / pixel

    def close(self, summary: Mapping[str, Any] | None) -> list[Path]:
        if self._frame is None:
            return []
        to_pixels, size = self._frame
        return [write_png(self.path, rasterise(self.strokes, to_pixels, size, self._width_px))]
