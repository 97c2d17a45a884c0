"""``video.mp4``: the run rendered offscreen by MuJoCo and encoded as browser-playable H.264.

Frames are taken on the simulation clock: frame ``i`` shows the first state
with ``t >= i / fps``, so a run of ``T`` s gives ``T x fps`` frames (rounded
up). Each frame draws the scene from one of the model's named cameras
(``front``, ``side``, ``top``, ``wrist``) plus the end-effector trail (points
``output.trace_spacing`` apart along the path) and the current target
waypoint (a sphere).

Rendering is offscreen OpenGL: EGL when ``MUJOCO_GL`` is unset and there is no
display (Mesa's software EGL works without a GPU), else what ``MUJOCO_GL``
names. Shadows and multisampling are off by default: on a software renderer
they cost 2-20x.

Encoding: libx264 through PyAV, yuv420p, constant rate factor ``output.crf``,
``preset=veryfast``, ``tune=zerolatency``, no B-frames, a keyframe every
second with SPS/PPS repeated on it, one thread (the same bytes on every
machine). Every encoded access unit (Annex B) goes into the MP4 (moov atom in
front: ``movflags=+faststart``) and to the listeners, e.g. the MCAP recorder's
``/camera/NAME`` channel.
"""

from __future__ import annotations

import contextlib
import fractions
import math
import os
import sys
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np

from sawyer_trace.atomic import atomic_path
from sawyer_trace.errors import UserError
from sawyer_trace.progress import Progress
from sawyer_trace.record.sampling import ArcSelector, RateSelector
from sawyer_trace.names import TRAIL_RGBA
from sawyer_trace.scenario import OutputConfig
from sawyer_trace.simtypes import SimContext, SimSubscriber, StateChunk

#: Most trail segments drawn per frame (a longer trail is drawn with a stride).
MAX_TRAIL_SEGMENTS = 1000
TARGET_RGBA = (0.10, 0.80, 0.30, 0.6)
TARGET_RADIUS = 0.008  # m
_ZERO3 = np.zeros(3)
_TRAIL = np.array(TRAIL_RGBA, dtype=np.float32)
_IDENTITY9 = np.eye(3).ravel()


def gl_backend() -> str:
    """The OpenGL backend for offscreen rendering; sets ``MUJOCO_GL=egl`` when it is unset and
    there is no display (Linux), as MuJoCo's own renderer expects."""
    if not os.environ.get("MUJOCO_GL") and sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ["MUJOCO_GL"] = "egl"
    return os.environ.get("MUJOCO_GL", "").strip().lower() or "glfw"


def _gl_context_class():
    backend = gl_backend()
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    return GLContext


def open_gl_context(width: int, height: int):
    """An offscreen OpenGL context made current, or a :class:`UserError` that says what to install."""
    try:
        context = _gl_context_class()(width, height)
        context.make_current()
    except Exception as error:  # ImportError, RuntimeError, OpenGL errors: the platform lacks it
        raise UserError(f"cannot create an offscreen OpenGL context (MUJOCO_GL={gl_backend()}: "
                        f"{type(error).__name__}: {' '.join(str(error).split())[:200]}); on Debian/Ubuntu install "
                        "libegl1 libopengl0 libgl1-mesa-dri, or set output.video = false", field="output.video") from None
    return context


def probe_gl() -> None:
    """Raise :class:`UserError` when no offscreen OpenGL context can be created here."""
    context = open_gl_context(16, 16)
    context.free()


class OffscreenRenderer:
    """Renders ``model`` from one of its cameras into ``(height, width, 3)`` uint8 RGB frames.

    ``shadows`` turns MuJoCo's shadow maps on; ``multisamples`` sets
    ``model.vis.quality.offsamples`` while the render context is made (restored after).
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, camera: str, *,
                 shadows: bool = False, multisamples: int = 0, max_geom: int = 10000):
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise UserError(f"{width}x{height} is larger than the model's offscreen buffer "
                            f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}", field="output.width")
        cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise UserError(f"the model has no camera {camera!r}; cameras: {', '.join(names)}", field="output.camera")
        self.model = model
        self.width, self.height = width, height
        self._gl = open_gl_context(width, height)
        saved = model.vis.quality.offsamples
        model.vis.quality.offsamples = multisamples
        try:
            self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        finally:
            model.vis.quality.offsamples = saved
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(shadows)
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = cam
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._pixels = np.empty((height, width, 3), dtype=np.uint8)

    def update(self, data: mujoco.MjData) -> None:
        """Fill the scene from ``data`` (positions, cameras and lights must be current)."""
        mujoco.mjv_updateScene(self.model, data, self._option, self._perturb, self._camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)

    def add_line(self, start: np.ndarray, end: np.ndarray, rgba, width: float = 3.0) -> bool:
        """Append a line segment (``width`` pixels) to the scene; False when the scene is full."""
        scene = self.scene
        if scene.ngeom >= scene.maxgeom:
            return False
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, _ZERO3, _ZERO3, _IDENTITY9, np.asarray(rgba, dtype=np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width, start, end)
        geom.emission = 1.0  # its own colour, whatever the lighting
        geom.specular = 0.0
        scene.ngeom += 1
        return True

    def add_sphere(self, centre: np.ndarray, radius: float, rgba) -> bool:
        """Append a sphere to the scene; False when the scene is full."""
        scene = self.scene
        if scene.ngeom >= scene.maxgeom:
            return False
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, radius),
                            np.asarray(centre, dtype=float), _IDENTITY9, np.asarray(rgba, dtype=np.float32))
        scene.ngeom += 1
        return True

    def render(self) -> np.ndarray:
        """Render the scene; returns the frame, row 0 at the top (a view reused by the next call)."""
        mujoco.mjr_render(self._rect, self.scene, self._context)
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._context)
        return self._pixels[::-1]

    def close(self) -> None:
        if self._gl is not None:
            self._gl.make_current()
            self._context.free()
            self._gl.free()
            self._gl = None


class H264Writer:
    """Encodes RGB frames to H.264 (yuv420p) and muxes them into an MP4 with the moov atom first.

    :meth:`write` returns the Annex B access unit of the frame (SPS/PPS on every keyframe).
    """

    def __init__(self, path: str | Path, width: int, height: int, fps: float, crf: int = 23):
        import av

        self._av = av
        rate = fractions.Fraction(fps).limit_denominator(1001)
        self.time_base = 1 / rate
        keyint = max(1, int(round(fps)))
        encoder = av.CodecContext.create("libx264", "w")
        encoder.width, encoder.height, encoder.pix_fmt = width, height, "yuv420p"
        encoder.time_base, encoder.framerate = self.time_base, rate
        encoder.gop_size, encoder.max_b_frames = keyint, 0
        encoder.options = {"preset": "veryfast", "tune": "zerolatency", "crf": str(crf), "threads": "1",
                           "x264-params": f"repeat-headers=1:bframes=0:scenecut=0:keyint={keyint}:min-keyint={keyint}"}
        encoder.open()
        self._encoder = encoder
        self._stack = contextlib.ExitStack()
        tmp = self._stack.enter_context(atomic_path(path))
        self._container = av.open(str(tmp), "w", format="mp4", options={"movflags": "+faststart"})
        stream = self._container.add_stream("h264", rate=rate)
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        stream.time_base = self.time_base
        self._stream = stream
        self.frames = 0

    def write(self, rgb: np.ndarray) -> list[bytes]:
        """Encode one frame ``(height, width, 3)`` uint8 RGB; returns the access units it produced."""
        frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24").reformat(format="yuv420p")
        frame.pts = self.frames
        frame.time_base = self.time_base
        self.frames += 1
        return self._mux(self._encoder.encode(frame))

    def _mux(self, packets) -> list[bytes]:
        out = []
        for packet in packets:
            out.append(bytes(packet))
            packet.stream = self._stream
            self._container.mux(packet)
        return out

    def close(self, keep: bool = True) -> list[bytes]:
        """Flush the encoder and finish the file (moved into place when ``keep``, else removed);
        returns the access units still in the encoder."""
        if self._stack is None:
            return []
        stack, self._stack = self._stack, None
        if not keep:
            with contextlib.suppress(Exception):
                self._container.close()
            stack.__exit__(RuntimeError, RuntimeError("discarded"), None)  # removes the unfinished file
            return []
        try:
            rest = self._mux(self._encoder.encode(None))
            self._container.close()
        except BaseException:
            stack.__exit__(*sys.exc_info())
            raise
        stack.close()
        return rest


class VideoRecorder(SimSubscriber):
    """A simulation subscriber that renders and encodes ``video.mp4`` (see the module docstring).

    ``listeners`` get ``(time_s, access_unit_bytes)`` for every encoded frame.
    """

    def __init__(self, path: str | Path, output: OutputConfig, *, progress: bool = True):
        self.path = Path(path)
        self.output = output
        self.progress_enabled = progress
        self.listeners: list[Callable[[float, bytes], None]] = []
        self._renderer: OffscreenRenderer | None = None
        self._writer: H264Writer | None = None
        self._progress: Progress | None = None
        self._frame_times: list[float] = []

    def add_listener(self, listener: Callable[[float, bytes], None]) -> None:
        self.listeners.append(listener)

    def on_start(self, context: SimContext) -> None:
        out = self.output
        model = context.model
        self._model = model
        self._data = mujoco.MjData(model)
        self._renderer = OffscreenRenderer(model, out.width, out.height, out.camera, shadows=out.shadows,
                                           multisamples=out.multisamples)
        self._writer = H264Writer(self.path, out.width, out.height, out.fps, out.crf)
        self._frames = RateSelector(out.fps)
        self._trail_keep = ArcSelector(out.trace_spacing)
        self._trail: list[np.ndarray] = []
        self._ink = None  # the pen's ink strokes, drawn on the surface (sawyer_trace.record.ink)
        if getattr(getattr(context.scenario, "tool", None), "kind", "none") == "pen":
            from sawyer_trace.record.ink import InkTrace

            self._ink = InkTrace(context.scenario.tool.ink_threshold, spacing=out.trace_spacing / 2)
        settle = float(context.scenario.sim.settle_time)
        expected = math.ceil((float(context.plan.trajectory.duration) + settle) * out.fps)  # trajectory mode
        self._progress = Progress(expected, "video", unit="frames", enabled=self.progress_enabled)

    def on_chunk(self, chunk: StateChunk) -> None:
        if self._writer is None or not len(chunk):
            return
        kept = self._trail_keep.select(chunk.ee_pos)
        cursor = cursor_ink = 0
        for k in self._frames.select(chunk.time).tolist():
            upto = int(np.searchsorted(kept, k, side="right"))
            self._trail.extend(chunk.ee_pos[kept[cursor:upto]])
            if self._ink is not None:
                self._ink.feed(chunk, cursor_ink, k + 1)
                cursor_ink = k + 1
            cursor = upto
            self._frame(chunk, k)
        self._trail.extend(chunk.ee_pos[kept[cursor:]])
        if self._ink is not None:
            self._ink.feed(chunk, cursor_ink, len(chunk))

    def _frame(self, chunk: StateChunk, k: int) -> None:
        model, data, renderer = self._model, self._data, self._renderer
        data.qpos[:] = chunk.full_qpos[k]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        renderer.update(data)
        trail = self._trail + [chunk.ee_pos[k]]
        stride = max(1, math.ceil((len(trail) - 1) / MAX_TRAIL_SEGMENTS))
        points = trail[::stride] + ([trail[-1]] if (len(trail) - 1) % stride else [])
        for a, b in zip(points[:-1], points[1:]):
            if not renderer.add_line(a, b, _TRAIL):
                break
        if self._ink is not None:  # ink that stays, under the trail
            from sawyer_trace.record.ink import INK_VIDEO_LIFT, INK_VIDEO_RGBA, display_strokes

            for stroke in display_strokes(self._ink.current(), MAX_TRAIL_SEGMENTS):
                stroke = stroke + INK_VIDEO_LIFT  # contact points lie in the felt's dent: draw them on the paper
                for a, b in zip(stroke[:-1], stroke[1:]):
                    renderer.add_line(a, b, INK_VIDEO_RGBA, 2.0)
        renderer.add_sphere(chunk.target_pos[k], TARGET_RADIUS, TARGET_RGBA)
        time = float(chunk.time[k])
        for unit in self._writer.write(renderer.render()):
            self._emit(time, unit)
        self._frame_times.append(time)
        if self._progress is not None:
            self._progress.update()

    def _emit(self, time: float, unit: bytes) -> None:
        for listener in self.listeners:
            listener(time, unit)

    def close(self, summary: dict | None) -> list[Path]:
        """Finish ``video.mp4`` (``[]`` and no file when not a single frame was rendered)."""
        writer, self._writer = self._writer, None
        if self._progress is not None:
            self._progress.close(None if summary is not None else "run did not finish")
            self._progress = None
        try:
            if writer is None:
                return []
            keep = writer.frames > 0
            rest = writer.close(keep=keep)
            for unit in rest:  # zerolatency emits every frame at once; nothing is expected here
                self._emit(self._frame_times[-1], unit)
            return [self.path] if keep else []
        finally:
            if self._renderer is not None:
                self._renderer.close()
                self._renderer = None
