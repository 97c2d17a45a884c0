"""``video.mp4``: the run rendered offscreen by MuJoCo and encoded as browser-playable H.264.

Frames are taken on the simulation clock: frame ``i`` shows the first state
with ``t >= i / fps``, so a run of ``T`` s gives ``T x fps`` frames (rounded
up). Each frame draws the scene from one of the model's named cameras
(``front``, ``side``, ``top``, ``wrist``), the current target waypoint (a
sphere), optionally the arm at the reference configuration (``output.ghost``,
translucent) and the overlay polylines (:class:`Overlay`): the end-effector
trail (points ``output.trace_spacing`` apart along the path so far).

A frame depends only on the recorded state of its row and the overlay points
kept up to it, so frames are rendered out of order, in worker processes
(:class:`FrameRenderer`, each with its own offscreen OpenGL context), while the
simulation runs and after it; the main process encodes them in frame order.
The bytes do not depend on the number of workers (environment variable
``SAWYER_TRACE_VIDEO_WORKERS``; default one per CPU core but one, at least 1 and at most 16,
with ``LP_NUM_THREADS`` = cores // workers for Mesa's llvmpipe). A worker that dies
fails the video (:class:`VideoWorkerError`, no file) rather than cutting it short.

Rendering is offscreen OpenGL: EGL when ``MUJOCO_GL`` is unset and there is no
display (Mesa's software EGL works without a GPU), else what ``MUJOCO_GL``
names. Shadows, multisampling and the floor reflection are off by default: on a
software renderer they cost 2-20x. From a camera fixed in the world the geoms
welded to the world and the sky are rendered once (the static layer, colour and
depth); each frame renders the moving geoms and takes the static layer's pixel
where it is nearer (:class:`FrameRenderer`). The render context uses
``numstacks`` = :data:`RENDER_STACKS`. Frames are read back as RGBA (the fast
format of ``glReadPixels``) and converted to yuv420p in the worker.

Encoding: libx264 through PyAV, yuv420p, constant rate factor ``output.crf``,
``preset=veryfast``, ``tune=zerolatency``, no B-frames, a keyframe every
second with SPS/PPS repeated on it, one thread (the same bytes on every
machine). Every encoded access unit (Annex B) goes into the MP4 (moov atom in
front: ``movflags=+faststart``) and, in frame order, to the listeners, e.g. the
MCAP recorder's ``/camera/NAME`` channel: a frame once it is ``LAG_FRAMES``
behind the newest frame taken (the simulation waits for the workers if need
be), the rest when the video is closed, so where they fall among the other
messages does not depend on the workers.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fractions
import math
import multiprocessing
import os
import sys
from collections.abc import Callable
from multiprocessing.connection import wait as wait_connections
from pathlib import Path

import mujoco
import numpy as np

from sawyer_trace.atomic import atomic_path, is_write_error
from sawyer_trace.cores import available_cores
from sawyer_trace.errors import RunFailed, UserError, WriteFailed
from sawyer_trace.names import TRAIL_RGBA
from sawyer_trace.progress import Progress
from sawyer_trace.record.sampling import ArcSelector, RateSelector
from sawyer_trace.scenario import OutputConfig
from sawyer_trace.sim import SimContext, SimOutcome, SimSubscriber, StateChunk

#: Most trail segments drawn per frame (a longer trail is drawn with a stride).
MAX_TRAIL_SEGMENTS = 1000
TARGET_RGBA = (0.10, 0.80, 0.30, 0.6)
TARGET_RADIUS = 0.008  # m
_ZERO3 = np.zeros(3)
_IDENTITY9 = np.eye(3).ravel()
GHOST_RGBA = (0.30, 0.60, 1.00, 0.35)  # the reference arm: translucent blue
GHOST_INFLATE = 1.01  # its primitive geoms' sizes, scaled (where it coincides with the arm it tints it)
#: Frames per job handed to a worker (consecutive frames share most of their overlay geometry).
BATCH_FRAMES = 8
#: Most worker processes (environment variable SAWYER_TRACE_VIDEO_WORKERS overrides, up to 64).
MAX_WORKERS = 16
WORKERS_ENV = "SAWYER_TRACE_VIDEO_WORKERS"
#: Frames the listeners (the MCAP's camera channel) lag behind the simulation: older frames are handed on
#: during the run, in order, waiting for the workers if need be; enough to keep many workers busy.
LAG_FRAMES = 256
#: ``vis.quality.numstacks`` of the video's render context: the subdivisions of MuJoCo's built-in spheres
#: (latitude), cylinder sides and caps (MuJoCo's default: 16). At 8 the frames differ from 16's in a few
#: hundred pixels of 307 200, by one level in all but a few edge pixels, for 15-20 % less time for a full
#: render and about a third less for the moving geoms alone on a software renderer (docs/video.md).
RENDER_STACKS = 8
_OPAQUE_ALPHA = 0.995  # mjr_render draws a geom with a smaller alpha as transparent


def _own_geom(geom) -> None:
    """Set the fields of an added scene geom that ``mjv_initGeom`` leaves as they were (they steer how
    ``mjr_render`` draws it, and whatever the slot held before would make frames depend on history)."""
    geom.category = mujoco.mjtCatBit.mjCAT_DECOR
    geom.objtype = mujoco.mjtObj.mjOBJ_UNKNOWN
    geom.objid = -1
    geom.segid = -1
    geom.camdist = 0.0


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
                        "libegl1 libopengl0 libgl1-mesa-dri, or set output.video = false",
                        field="output.video") from None
    return context


def probe_gl() -> None:
    """Raise :class:`UserError` when no offscreen OpenGL context can be created here."""
    context = open_gl_context(16, 16)
    context.free()


def _add_sphere(scene: mujoco.MjvScene, centre: np.ndarray, radius: float, rgba) -> bool:
    """Append a sphere to ``scene``; False when it is full."""
    if scene.ngeom >= scene.maxgeom:
        return False
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, radius),
                        np.asarray(centre, dtype=float), _IDENTITY9, np.asarray(rgba, dtype=np.float32))
    _own_geom(geom)
    scene.ngeom += 1
    return True


_CURRENT_RENDERER = None  # the OffscreenRenderer whose context is current in this process


class OffscreenRenderer:
    """Renders ``model`` from one of its cameras into ``(height, width, 3)`` uint8 RGB frames.

    ``shadows`` turns MuJoCo's shadow maps on; ``reflections`` the floor's reflection (MuJoCo's
    default, on here for compatibility); ``multisamples`` sets ``model.vis.quality.offsamples`` and
    ``stacks`` (None: the model's) ``model.vis.quality.numstacks`` while the render context is made
    (restored after).
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, camera: str, *,
                 shadows: bool = False, multisamples: int = 0, max_geom: int = 10000, reflections: bool = True,
                 stacks: int | None = None):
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
        quality = model.vis.quality
        saved = quality.offsamples, quality.numstacks
        quality.offsamples = multisamples
        if stacks is not None:
            quality.numstacks = int(stacks)
        try:
            self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        finally:
            quality.offsamples, quality.numstacks = saved
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        global _CURRENT_RENDERER
        _CURRENT_RENDERER = self
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(shadows)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = int(reflections)
        self._multisamples = multisamples
        self._rgba = np.empty((height, width, 4), dtype=np.uint8)
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = cam
        self.camera_id = cam
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._pixels = np.empty((height, width, 3), dtype=np.uint8)

    def update(self, data: mujoco.MjData, categories: int = mujoco.mjtCatBit.mjCAT_ALL) -> None:
        """Fill the scene from ``data`` (positions, cameras and lights must be current) with the geoms of
        ``categories`` (``mjtCatBit`` bits)."""
        mujoco.mjv_updateScene(self.model, data, self._option, self._perturb, self._camera, int(categories),
                               self.scene)

    def add_line(self, start: np.ndarray, end: np.ndarray, rgba, width: float = 3.0) -> bool:
        """Append a line segment (``width`` pixels) to the scene; False when the scene is full."""
        scene = self.scene
        if scene.ngeom >= scene.maxgeom:
            return False
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, _ZERO3, _ZERO3, _IDENTITY9,
                            np.asarray(rgba, dtype=np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width, start, end)
        geom.emission = 1.0  # its own colour, whatever the lighting
        geom.specular = 0.0
        _own_geom(geom)
        scene.ngeom += 1
        return True

    def add_sphere(self, centre: np.ndarray, radius: float, rgba) -> bool:
        """Append a sphere to the scene; False when the scene is full."""
        return _add_sphere(self.scene, centre, radius, rgba)

    def _current(self) -> None:
        """Make this renderer's context the current one (several renderers may live in one thread)."""
        global _CURRENT_RENDERER
        if _CURRENT_RENDERER is not self:
            self._gl.make_current()
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
            _CURRENT_RENDERER = self

    def render(self) -> np.ndarray:
        """Render the scene; returns the frame, row 0 at the top (a view reused by the next call)."""
        self._current()
        mujoco.mjr_render(self._rect, self.scene, self._context)
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._context)
        return self._pixels[::-1]

    def render_rgba(self, overlay: Callable[[], None] | None = None) -> np.ndarray:
        """Render the scene; returns ``(height, width, 4)`` RGBA, row 0 at the *bottom* (a buffer reused by
        the next call). ``overlay()`` is called after ``mjr_render``, with MuJoCo's camera matrices and depth
        buffer still in place, to draw more with OpenGL. RGBA is the format ``glReadPixels`` copies without
        repacking (the RGB that ``mjr_readPixels`` reads costs the same here)."""
        self._current()
        mujoco.mjr_render(self._rect, self.scene, self._context)
        if overlay is not None:
            overlay()
        if self._multisamples:  # resolved into the second framebuffer by MuJoCo's own read-back
            mujoco.mjr_readPixels(self._pixels, None, self._rect, self._context)
            self._rgba[..., :3] = self._pixels
            self._rgba[..., 3] = 255
            return self._rgba
        from OpenGL import GL

        GL.glReadPixels(0, 0, self.width, self.height, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, self._rgba)
        return self._rgba

    def close(self) -> None:
        global _CURRENT_RENDERER
        if self._gl is not None:
            _CURRENT_RENDERER = None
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
        self.path = Path(path)
        self.failed = False  # a write failed: close() discards the file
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
        return self._encode(frame)

    def write_yuv(self, planes: np.ndarray) -> list[bytes]:
        """Encode one yuv420p frame.

        Its planes are stacked as ``(height * 3 / 2, width)`` uint8 (see :func:`to_yuv420p`).
        """
        return self._encode(self._av.VideoFrame.from_ndarray(planes, format="yuv420p"))

    def _encode(self, frame) -> list[bytes]:
        frame.pts = self.frames
        frame.time_base = self.time_base
        self.frames += 1
        return self._mux(self._encoder.encode(frame))

    def _mux(self, packets) -> list[bytes]:
        out = []
        for packet in packets:
            out.append(bytes(packet))
            packet.stream = self._stream
            try:
                self._container.mux(packet)
            except OSError as error:  # a full disk: one line naming video.mp4, and no half-written file
                if not is_write_error(error):
                    raise
                self.failed = True
                raise WriteFailed.from_os_error(self.path, error) from None
        return out

    def close(self, keep: bool = True) -> list[bytes]:
        """Flush the encoder and finish the file (moved into place when ``keep``, else removed);
        returns the access units still in the encoder."""
        if self._stack is None:
            return []
        stack, self._stack = self._stack, None
        if not keep or self.failed:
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


def to_yuv420p(rgba_bottom_up: np.ndarray) -> np.ndarray:
    """yuv420p planes ``(height * 3 / 2, width)`` of an RGBA read-back whose row 0 is the bottom one."""
    import av

    top_down = np.ascontiguousarray(rgba_bottom_up[::-1])
    return av.VideoFrame.from_ndarray(top_down, format="rgba").reformat(format="yuv420p").to_ndarray()


class VideoWorkerError(RunFailed):
    """A render worker died or failed: the video is not written (never a short one)."""


@dataclasses.dataclass(frozen=True)
class Overlay:
    """A polyline drawn over the scene, its points growing with the run (the trail, ink strokes).

    Each frame shows the first ``count`` points of the overlay's point buffer plus, optionally, a
    live tail point (the trail ends at the tool). A non-finite row breaks the line (pen up). Beyond
    ``max_segments`` segments every ``stride``-th point is drawn.
    """

    name: str
    rgba: tuple[float, float, float, float]
    width: float = 3.0  # pixels
    max_segments: int = MAX_TRAIL_SEGMENTS


TRAIL = Overlay("trail", TRAIL_RGBA)
#: The pen's ink (issue 12), drawn when the scenario's tool is a pen (colour from sawyer_trace.record.ink).
INK = Overlay("ink", (0.08, 0.16, 0.55, 1.0), width=2.0)


@dataclasses.dataclass(frozen=True)
class RenderSettings:
    """What a frame looks like: size, camera, render flags, the ghost, the overlays (drawn in this order)."""

    width: int
    height: int
    camera: str
    shadows: bool = False
    multisamples: int = 0
    reflections: bool = False
    ghost: bool = False
    overlays: tuple[Overlay, ...] = (TRAIL,)

    @classmethod
    def from_output(cls, output: OutputConfig, overlays: tuple[Overlay, ...] = (TRAIL,)) -> RenderSettings:
        return cls(width=output.width, height=output.height, camera=output.camera, shadows=output.shadows,
                   multisamples=output.multisamples, reflections=bool(getattr(output, "reflections", False)),
                   ghost=bool(getattr(output, "ghost", False)), overlays=overlays)


@dataclasses.dataclass
class FrameBatch:
    """Consecutive frames ``first, first + 1, ...`` for a worker.

    ``qpos`` (B, nq) the measured state; ``target`` (B, 3) m the target sphere; ``ghost`` (B, nq) the
    reference (or None); per overlay name: ``points`` (M, 3) appended to its buffer before these
    frames, ``counts`` (B,) buffer points shown, ``tails`` (B, 3) the live end point (NaN: none).
    """

    first: int
    qpos: np.ndarray
    target: np.ndarray
    ghost: np.ndarray | None
    points: dict[str, np.ndarray]
    counts: dict[str, np.ndarray]
    tails: dict[str, np.ndarray]


class _Polyline:
    """One overlay's point buffer (append-only) and the cumulative count of its non-finite rows (breaks)."""

    def __init__(self, overlay: Overlay):
        self.overlay = overlay
        self.points = np.empty((0, 3))
        self.size = 0
        self.breaks = np.zeros(1, dtype=np.int64)  # breaks[i]: non-finite rows among the first i

    def extend(self, points: np.ndarray) -> None:
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        if not len(points):
            return
        need = self.size + len(points)
        if need > len(self.points):
            grown = np.empty((max(need, 2 * len(self.points), 256), 3))
            grown[:self.size] = self.points[:self.size]
            self.points = grown
        self.points[self.size:need] = points
        bad = np.cumsum(~np.isfinite(points).all(axis=1)) + self.breaks[-1]
        self.breaks = np.concatenate([self.breaks, bad])
        self.size = need

    def strips(self, count: int, tail: np.ndarray | None) -> tuple[np.ndarray, list[tuple[int, int]]]:
        """The points drawn for a frame showing ``count`` buffered points and the live ``tail`` point:
        every ``stride``-th point (at most ``max_segments`` segments, the last point always), and the runs
        ``(first, count)`` of them joined by segments (a segment over a break is left out)."""
        count = min(int(count), self.size)
        has_tail = tail is not None and bool(np.isfinite(tail).all())
        n = count + int(has_tail)
        if n < 2:
            return np.zeros((0, 3)), []
        stride = max(1, math.ceil((n - 1) / self.overlay.max_segments))
        index = np.arange(0, n, stride)
        if (n - 1) % stride:
            index = np.append(index, n - 1)
        points = np.empty((len(index), 3))
        inside = index < count
        points[inside] = self.points[index[inside]]
        if has_tail:
            points[~inside] = tail
        # segment j joins index[j] and index[j + 1]: broken when a non-finite row lies in between (ends included)
        ends = np.minimum(index, count - 1)
        broken = self.breaks[ends[1:] + 1] - self.breaks[index[:-1]] > 0
        runs, start = [], 0
        for j in np.flatnonzero(broken).tolist() + [len(index) - 1]:
            if j + 1 - start >= 2:  # at least one segment from start to j
                runs.append((start, j + 1 - start))
            start = j + 1
        return points, runs


class FrameRenderer:
    """Renders frames of a run from recorded states (one offscreen context; one per worker process).

    The overlay polylines are drawn with OpenGL right after ``mjr_render``, one line strip per unbroken
    run, with MuJoCo's camera matrices and depth buffer (the pixels MuJoCo's own ``mjGEOM_LINE`` geoms of
    the same width and colour cover, at a fraction of the cost: one draw call instead of one per segment).
    They are not mirrored in the floor (``reflections``).

    The static layer (``static_layer``, where it applies: see :meth:`_can_layer`): the geoms welded to the
    world and the sky look the same in every frame from a camera fixed in the world, so they are rendered
    once, colour and depth; each frame renders the moving geoms alone and takes the static layer's pixel
    wherever the static layer is nearer (the z-buffer's own rule, on the two depth maps). The target
    sphere, the one translucent geom, is rendered opaque on its own in a second region of the offscreen
    buffer and blended over the composite the way ``mjr_render`` blends it (twice: front to back, back to
    front); the trail is drawn over it, as before. Frames equal the full render's up to the rounding of
    that blend (a test compares them).
    """

    def __init__(self, model: mujoco.MjModel, settings: RenderSettings, *, static_layer: bool = True):
        self.model = model
        self.settings = settings
        self.lines = [_Polyline(o) for o in settings.overlays]
        self.renderer = OffscreenRenderer(model, settings.width, settings.height, settings.camera,
                                          shadows=settings.shadows, multisamples=settings.multisamples,
                                          reflections=settings.reflections, max_geom=2 * (model.ngeom + 64) + 1,
                                          stacks=RENDER_STACKS)
        self.data = mujoco.MjData(model)
        self.reference = mujoco.MjData(model) if settings.ghost else None
        self._ghost_rgba = np.asarray(GHOST_RGBA, dtype=np.float32)
        self._strips: list[tuple[np.ndarray, Overlay, list[tuple[int, int]]]] = []
        self.layered = bool(static_layer) and self._can_layer()
        self._layer: tuple[np.ndarray, np.ndarray] | None = None  # the static layer: RGBA as uint32, depth
        self._target: tuple[np.ndarray, float, np.ndarray] | None = None  # centre, radius, rgba of the sphere
        if self.layered:
            w, h = settings.width, settings.height
            self._depth = np.empty((h, w), dtype=np.float32)
            room = model.vis.global_
            self._second = mujoco.MjrRect(w, 0, w, h) if room.offwidth >= 2 * w else mujoco.MjrRect(0, h, w, h)
            self._sphere_scene = mujoco.MjvScene(model, maxgeom=4)
            for flag in (mujoco.mjtRndFlag.mjRND_SKYBOX, mujoco.mjtRndFlag.mjRND_SHADOW,
                         mujoco.mjtRndFlag.mjRND_REFLECTION):
                self._sphere_scene.flags[flag] = 0

    def _can_layer(self) -> bool:
        """Whether the static layer gives the full render's picture here: no shadows, floor reflection,
        multisampling or ghost (the moving geoms would change the static ones' pixels, or translucent
        geoms would lie over them), a camera and lights fixed in the world, and room in the offscreen
        buffer for the target sphere's second region. (Translucent geoms of the model itself are checked
        when the layer is made.)"""
        s, m = self.settings, self.model
        if s.shadows or s.reflections or s.multisamples or s.ghost:
            return False
        fixed = mujoco.mjtCamLight.mjCAMLIGHT_FIXED
        cam = self.renderer.camera_id
        if m.cam_mode[cam] != fixed or m.body_weldid[m.cam_bodyid[cam]] != 0:
            return False
        if m.nlight and (np.any(m.light_mode != fixed) or np.any(m.body_weldid[m.light_bodyid] != 0)):
            return False
        room = m.vis.global_
        return room.offwidth >= 2 * s.width or room.offheight >= 2 * s.height

    def _make_layer(self, data: mujoco.MjData) -> None:
        """Render the static layer (or give it up where the model has a visible translucent geom, or a plane
        seen from behind, which ``mjr_render`` draws translucent)."""
        renderer, scene = self.renderer, self.renderer.scene
        renderer.update(data)
        head = 0.5 * (np.asarray(scene.camera[0].pos) + np.asarray(scene.camera[1].pos))
        for i in range(scene.ngeom):
            geom = scene.geoms[i]
            normal = np.asarray(geom.mat).reshape(3, 3)[:, 2]
            if geom.rgba[3] < _OPAQUE_ALPHA or (geom.type == mujoco.mjtGeom.mjGEOM_PLANE
                                                 and float(np.dot(head - np.asarray(geom.pos), normal)) < 0):
                self.layered = False
                return
        from OpenGL import GL

        w, h = self.settings.width, self.settings.height
        renderer.update(data, mujoco.mjtCatBit.mjCAT_STATIC)
        renderer._current()
        mujoco.mjr_render(renderer._rect, scene, renderer._context)
        colour = np.empty((h, w, 4), dtype=np.uint8)
        depth = np.empty((h, w), dtype=np.float32)
        GL.glReadPixels(0, 0, w, h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, colour)
        GL.glReadPixels(0, 0, w, h, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT, depth)
        self._layer = (colour.view(np.uint32)[..., 0], depth)

    def extend(self, points: dict[str, np.ndarray]) -> None:
        """Append points to the overlays' buffers (by overlay name)."""
        for line in self.lines:
            if line.overlay.name in points:
                line.extend(points[line.overlay.name])

    def draw(self, qpos: np.ndarray, target: np.ndarray | None, ghost: np.ndarray | None,
             counts: dict[str, int], tails: dict[str, np.ndarray | None]) -> None:
        """Fill the scene for one frame: the model at ``qpos``, the ghost at ``ghost``, the target sphere,
        then each overlay's first ``counts[name]`` buffered points and its tail point. (With the static
        layer, the scene holds the moving geoms only.)"""
        model, data, scene = self.model, self.data, self.renderer.scene
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        if self.layered and self._layer is None:
            self._make_layer(data)
        self.renderer.update(data, (mujoco.mjtCatBit.mjCAT_DYNAMIC | mujoco.mjtCatBit.mjCAT_DECOR) if self.layered
                             else mujoco.mjtCatBit.mjCAT_ALL)
        if self.reference is not None and ghost is not None:
            first = scene.ngeom
            self.reference.qpos[:] = ghost
            mujoco.mj_kinematics(model, self.reference)
            mujoco.mjv_addGeoms(model, self.reference, self.renderer._option, self.renderer._perturb,
                                mujoco.mjtCatBit.mjCAT_DYNAMIC, scene)
            for i in range(first, scene.ngeom):
                geom = scene.geoms[i]
                if geom.type != mujoco.mjtGeom.mjGEOM_MESH:  # a hair larger: no depth fight where the arms coincide
                    geom.size = np.asarray(geom.size) * GHOST_INFLATE
                geom.rgba = self._ghost_rgba
                geom.texid = -1
                geom.matid = -1
                geom.castshadow = 0
        self._target = None
        if target is not None and self.renderer.add_sphere(target, TARGET_RADIUS, TARGET_RGBA):
            self._target = (np.asarray(target, dtype=float), TARGET_RADIUS, np.asarray(TARGET_RGBA, dtype=np.float32))
        self._strips = []
        for line in self.lines:
            name = line.overlay.name
            points, runs = line.strips(counts.get(name, 0), tails.get(name))
            if runs:
                self._strips.append((np.ascontiguousarray(points), line.overlay, runs))

    def _draw_overlays(self, mark: bool = False) -> None:
        """Draw the overlay strips; ``mark``: also set the stencil to 1 where they pass the depth test."""
        if not self._strips:
            return
        from OpenGL import GL

        GL.glPushAttrib(GL.GL_ENABLE_BIT | GL.GL_CURRENT_BIT | GL.GL_LINE_BIT | GL.GL_STENCIL_BUFFER_BIT)
        try:
            GL.glDisable(GL.GL_LIGHTING)
            GL.glDisable(GL.GL_TEXTURE_2D)
            GL.glDisable(GL.GL_BLEND)
            GL.glEnable(GL.GL_DEPTH_TEST)
            if mark:
                GL.glEnable(GL.GL_STENCIL_TEST)
                GL.glStencilMask(0xFF)
                GL.glStencilFunc(GL.GL_ALWAYS, 1, 0xFF)
                GL.glStencilOp(GL.GL_KEEP, GL.GL_KEEP, GL.GL_REPLACE)
            GL.glEnableClientState(GL.GL_VERTEX_ARRAY)
            for points, overlay, runs in self._strips:
                GL.glColor4f(*(float(c) for c in overlay.rgba))
                GL.glLineWidth(float(overlay.width))
                GL.glVertexPointer(3, GL.GL_DOUBLE, 0, points)
                for first, count in runs:
                    GL.glDrawArrays(GL.GL_LINE_STRIP, first, count)
            GL.glDisableClientState(GL.GL_VERTEX_ARRAY)
        finally:
            GL.glPopAttrib()

    def _sphere_box(self, centre: np.ndarray, radius: float) -> tuple[int, int, int, int] | None:
        """The pixels ``(x0, y0, x1, y1)`` (row 0 at the bottom, ends excluded) that hold a sphere, from the
        camera matrices ``mjr_render`` left in place; None where it is out of view."""
        from OpenGL import GL

        w, h = self.settings.width, self.settings.height
        projection = np.array(GL.glGetDoublev(GL.GL_PROJECTION_MATRIX), dtype=float).reshape(4, 4).T
        view = np.array(GL.glGetDoublev(GL.GL_MODELVIEW_MATRIX), dtype=float).reshape(4, 4).T
        corners = centre + radius * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        clip = (projection @ view @ np.hstack([corners, np.ones((8, 1))]).T).T
        if not (clip[:, 3] > 1e-9).all():  # partly behind the camera: the whole frame
            return 0, 0, w, h
        ndc = clip[:, :2] / clip[:, 3:]
        x = (ndc[:, 0] + 1) * 0.5 * w
        y = (ndc[:, 1] + 1) * 0.5 * h
        x0, x1 = max(0, math.floor(x.min()) - 2), min(w, math.ceil(x.max()) + 2)
        y0, y1 = max(0, math.floor(y.min()) - 2), min(h, math.ceil(y.max()) + 2)
        return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None

    def _render_layered(self) -> np.ndarray:
        from OpenGL import GL

        renderer, scene = self.renderer, self.renderer.scene
        w, h = self.settings.width, self.settings.height
        renderer._current()
        count, sky = scene.ngeom, scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX]
        if self._target is not None:
            scene.ngeom = count - 1  # the target sphere, added last: blended below
        scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0  # in the static layer
        try:
            mujoco.mjr_render(renderer._rect, scene, renderer._context)
        finally:
            scene.ngeom = count
            scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = sky
        box = None if self._target is None else self._sphere_box(*self._target[:2])
        if box is not None:  # the stencil marks where the overlays are drawn (they go over the sphere)
            x0, y0, x1, y1 = box
            GL.glEnable(GL.GL_SCISSOR_TEST)
            GL.glScissor(x0, y0, x1 - x0, y1 - y0)
            GL.glStencilMask(0xFF)
            GL.glClearStencil(0)
            GL.glClear(GL.GL_STENCIL_BUFFER_BIT)
            GL.glDisable(GL.GL_SCISSOR_TEST)
        self._draw_overlays(mark=box is not None)
        if box is not None:
            self._render_target()  # before any read-back: the rasteriser takes both scenes in one go
        rgba = renderer._rgba
        GL.glReadPixels(0, 0, w, h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, rgba)
        GL.glReadPixels(0, 0, w, h, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT, self._depth)
        colour, depth = self._layer
        nearer = depth > self._depth  # MuJoCo's depth runs from 1 (near) to 0 (far, cleared); ties: the moving geom
        np.copyto(rgba.view(np.uint32)[..., 0], colour, where=nearer)
        if box is not None:
            self._blend_target(box, nearer)
        return rgba

    def _render_target(self) -> None:
        """Render the target sphere alone, opaque, in the second region of the offscreen buffer (``mjr_render``
        clears that region only), with the frame's lights and camera."""
        centre, radius, rgba = self._target
        renderer, sphere_scene = self.renderer, self._sphere_scene
        mujoco.mjv_updateScene(self.model, self.data, renderer._option, renderer._perturb, renderer._camera, 0,
                               sphere_scene)  # the lights and the camera only
        opaque = rgba.copy()
        opaque[3] = 1.0
        _add_sphere(sphere_scene, centre, radius, opaque)
        mujoco.mjr_render(self._second, sphere_scene, renderer._context)

    def _blend_target(self, box: tuple[int, int, int, int], nearer: np.ndarray) -> None:
        """Blend the target sphere over the composite inside ``box``: where it is drawn, in front of the
        opaque scene, and not under an overlay line (the stencil marks), ``c <- a s + (1 - a) c`` twice
        (``mjr_render`` draws transparent geoms front to back, then back to front), ``s`` its colour
        rendered opaque (:meth:`_render_target`)."""
        from OpenGL import GL

        x0, y0, x1, y1 = box
        bw, bh = x1 - x0, y1 - y0
        left, bottom = self._second.left, self._second.bottom
        marks = np.empty((bh, bw), dtype=np.uint8)
        lit = np.empty((bh, bw, 4), dtype=np.uint8)
        lit_depth = np.empty((bh, bw), dtype=np.float32)
        GL.glReadPixels(x0, y0, bw, bh, GL.GL_STENCIL_INDEX, GL.GL_UNSIGNED_BYTE, marks)
        GL.glReadPixels(left + x0, bottom + y0, bw, bh, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, lit)
        GL.glReadPixels(left + x0, bottom + y0, bw, bh, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT, lit_depth)
        scene_depth = np.maximum(self._depth[y0:y1, x0:x1], self._layer[1][y0:y1, x0:x1])
        line = (marks != 0) & ~nearer[y0:y1, x0:x1]  # an overlay pixel the static layer did not cover
        shown = (lit_depth > 0) & (lit_depth >= scene_depth) & ~line
        if not shown.any():
            return
        out = self.renderer._rgba[y0:y1, x0:x1, :3]
        alpha = float(self._target[2][3])
        source = lit[..., :3][shown].astype(np.float32)
        blended = out[shown].astype(np.float32)
        for _ in range(2):
            blended = np.rint(alpha * source + (1.0 - alpha) * blended)
        out[shown] = np.clip(blended, 0, 255).astype(np.uint8)

    def frame_rgba(self) -> np.ndarray:
        """Render the filled scene and the overlays: RGBA, row 0 at the bottom."""
        if self.layered and self._layer is not None and not self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT]:
            return self._render_layered()
        return self.renderer.render_rgba(self._draw_overlays)

    def render_batch(self, batch: FrameBatch):
        """Render every frame of ``batch``; yields ``(frame index, yuv420p planes)`` in order."""
        self.extend(batch.points)
        names = [line.overlay.name for line in self.lines]
        for k in range(len(batch.qpos)):
            counts = {name: int(batch.counts[name][k]) for name in names if name in batch.counts}
            tails = {name: batch.tails[name][k] for name in names if name in batch.tails}
            ghost = batch.ghost[k] if batch.ghost is not None else None
            self.draw(batch.qpos[k], batch.target[k], ghost, counts, tails)
            yield batch.first + k, self.frame_yuv()

    def frame_yuv(self) -> np.ndarray:
        return to_yuv420p(self.frame_rgba())

    def close(self) -> None:
        self.renderer.close()


def _worker_main(model: mujoco.MjModel, settings: RenderSettings, backend: str, lp_threads: int, jobs, results) -> None:
    """A render worker: frame batches in (``jobs``), ``("frame", index, planes)`` out (``results``)."""
    os.environ["MUJOCO_GL"] = backend
    os.environ["LP_NUM_THREADS"] = str(lp_threads)  # read by Mesa when the context is made
    renderer = None
    try:
        renderer = FrameRenderer(model, settings)
        while True:
            batch = jobs.get()
            if batch is None:
                break
            for index, planes in renderer.render_batch(batch):
                results.send(("frame", index, planes))
        results.send(("done", -1, None))
    except BaseException as error:  # noqa: BLE001 - reported; the main process raises a VideoWorkerError
        with contextlib.suppress(Exception):
            results.send(("error", -1, f"{type(error).__name__}: {' '.join(str(error).split())[:300]}"))
    finally:
        if renderer is not None:
            renderer.close()
        results.close()


def default_workers() -> int:
    """Render workers: ``SAWYER_TRACE_VIDEO_WORKERS`` when set (1-64), else one per core but one (the main
    process simulates and encodes; at least 1, at most 16). On 2 cores one worker whose llvmpipe has 2
    threads took 17.0 s and 22.7 CPU-s for the coins run where 2 workers took 17.4-18.2 s and 25-27 CPU-s."""
    text = os.environ.get(WORKERS_ENV, "").strip()
    if text:
        try:
            value = int(text)
        except ValueError:
            value = 0
        if not 1 <= value <= 64:
            raise UserError(f"{WORKERS_ENV}={text!r}: expected a whole number of render workers from 1 to 64")
        return value
    return min(MAX_WORKERS, max(1, available_cores() - 1))


class _Pool:
    """The render workers: batches round-robin in, frames back in any order."""

    def __init__(self, model: mujoco.MjModel, settings: RenderSettings, workers: int):
        context = multiprocessing.get_context("spawn")  # a fresh process: no inherited GL or threads
        lp_threads = max(1, available_cores() // workers)
        backend = gl_backend()
        self.processes, self.jobs, self.results = [], [], []
        for _ in range(workers):
            jobs = context.Queue()
            jobs.cancel_join_thread()  # a dead worker must not hang the main process at exit
            receive, send = context.Pipe(duplex=False)
            process = context.Process(target=_worker_main, args=(model, settings, backend, lp_threads, jobs, send),
                                      daemon=True, name="sawyer-trace-video")
            process.start()
            send.close()
            self.processes.append(process)
            self.jobs.append(jobs)
            self.results.append(receive)
        self.open = list(range(workers))  # workers whose result pipe is still open
        self.finished: set[int] = set()

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self.processes]

    def submit(self, batch: FrameBatch, worker: int) -> None:
        self.jobs[worker].put(batch)

    def stop(self) -> None:
        for jobs in self.jobs:
            with contextlib.suppress(Exception):
                jobs.put(None)

    def receive(self, timeout: float | None):
        """``(index, planes)`` of frames that arrived within ``timeout`` s (None: until one does or all are done).

        Raises :class:`VideoWorkerError` when a worker reports an error or dies before saying it is done.
        """
        frames = []
        if not self.open:
            return frames
        ready = wait_connections([self.results[w] for w in self.open], timeout)
        for connection in ready:
            worker = self.results.index(connection)
            while True:
                try:
                    kind, index, payload = connection.recv()
                except (EOFError, OSError) as err:
                    self.open.remove(worker)
                    if worker not in self.finished:
                        process = self.processes[worker]
                        process.join(5)
                        raise VideoWorkerError(f"video render worker {worker} (pid {process.pid}) died "
                                               f"(exit code {process.exitcode}); {VIDEO_FILE} not written") from err
                    break
                if kind == "error":
                    raise VideoWorkerError(f"video render worker {worker} failed: {payload}; {VIDEO_FILE} not written")
                if kind == "done":
                    self.finished.add(worker)
                else:
                    frames.append((index, payload))
                if not connection.poll():
                    break
        return frames

    def close(self) -> None:
        for process in self.processes:
            if process.is_alive():
                process.join(2)
            if process.is_alive():
                process.terminate()
                process.join(2)
        for connection in self.results:
            connection.close()
        for jobs in self.jobs:
            jobs.close()


VIDEO_FILE = "video.mp4"


class VideoRecorder(SimSubscriber):
    """A simulation subscriber that renders and encodes ``video.mp4`` (see the module docstring).

    ``listeners`` get ``(time_s, access_unit_bytes)`` for every encoded frame, in frame order: during the
    run once a frame is ``LAG_FRAMES`` behind the newest one taken (the simulation waits for it if need be),
    the rest when the video is closed. ``workers`` render processes (default :func:`default_workers`); ``overlays`` the
    polylines drawn (their points come from :meth:`overlay_points`; the trail is built in).
    """

    def __init__(self, path: str | Path, output: OutputConfig, *, progress: bool = True, workers: int | None = None,
                 overlays: tuple[Overlay, ...] = (TRAIL,)):
        self.path = Path(path)
        self.output = output
        self.progress_enabled = progress
        self.listeners: list[Callable[[float, bytes], None]] = []
        self.workers = default_workers() if workers is None else int(workers)
        if self.workers < 1:
            raise ValueError("workers must be >= 1")
        self.settings = RenderSettings.from_output(output, overlays)
        self._pool: _Pool | None = None
        self._writer: H264Writer | None = None
        self._progress: Progress | None = None

    @property
    def worker_pids(self) -> list[int]:
        return self._pool.pids if self._pool is not None else []

    def add_listener(self, listener: Callable[[float, bytes], None]) -> None:
        self.listeners.append(listener)

    def on_start(self, context: SimContext) -> None:
        out = self.output
        model = context.model
        if out.width > model.vis.global_.offwidth or out.height > model.vis.global_.offheight:
            raise UserError(f"{out.width}x{out.height} is larger than the model's offscreen buffer "
                            f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}", field="output.width")
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, out.camera) < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise UserError(f"the model has no camera {out.camera!r}; cameras: {', '.join(names)}",
                            field="output.camera")
        self._ink = None  # the pen's ink strokes (the contact-drawing tool), drawn on the surface
        tool = getattr(context.scenario, "tool", None)
        if getattr(tool, "kind", "none") == "pen":
            from sawyer_trace.metrics.ink import InkTrace
            from sawyer_trace.record.ink import INK_VIDEO_RGBA

            self._ink = InkTrace(tool.ink_threshold, spacing=out.trace_spacing / 2)
            self._ink_seen = [0, 0]  # strokes finished, points of the current stroke, handed to the overlay
            if INK.name not in [o.name for o in self.settings.overlays]:
                ink = Overlay(INK.name, tuple(float(c) for c in INK_VIDEO_RGBA), INK.width, INK.max_segments)
                self.settings = dataclasses.replace(self.settings, overlays=(ink, *self.settings.overlays))
        # the robot's joints in the model's qpos (the model may have more: a pen's slide), for the ghost
        names = list(getattr(context.robot, "joint_names", ()))
        self._ref_index = (np.array([model.jnt_qposadr[model.joint(n).id] for n in names])
                           if names and model.njnt >= len(names) else None)
        self._writer = H264Writer(self.path, out.width, out.height, out.fps, out.crf)
        self._pool = _Pool(model, self.settings, self.workers)
        self._frames = RateSelector(out.fps)
        self._trail_keep = ArcSelector(out.trace_spacing)
        self._names = [o.name for o in self.settings.overlays]
        self._points = {name: [] for name in self._names}  # kept overlay points, in arrays
        self._point_count = dict.fromkeys(self._names, 0)
        self._sent = [dict.fromkeys(self._names, 0) for _ in range(self.workers)]
        self._pending: list[tuple] = []  # frames not yet handed to a worker
        self._batches = 0
        self._times: list[float] = []
        self._ready: dict[int, np.ndarray] = {}
        self._encoded = 0
        self._units: list[tuple[int, float, bytes]] = []  # (frame, time, access unit) not yet handed on
        self._emitted = 0
        settle = float(context.scenario.sim.settle_time)
        expected = math.ceil((float(context.plan.trajectory.duration) + settle) * out.fps)  # trajectory mode
        self._progress = Progress(expected, "video", unit="frames", enabled=self.progress_enabled)
        self._finished = False

    def overlay_points(self, name: str, points: np.ndarray) -> None:
        """Append points to overlay ``name``: the frames taken from now on show them."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        if len(points):
            self._points[name].append(points)
            self._point_count[name] += len(points)

    def on_chunk(self, chunk: StateChunk) -> None:
        if self._writer is None or not len(chunk):
            return
        kept = self._trail_keep.select(chunk.ee_pos)
        cursor = 0
        ghost = self.settings.ghost
        full_qpos = getattr(chunk, "full_qpos", chunk.qpos)  # the whole model's configuration
        cursor_ink = 0
        for k in self._frames.select(chunk.time).tolist():
            upto = int(np.searchsorted(kept, k, side="right"))
            self.overlay_points(TRAIL.name, chunk.ee_pos[kept[cursor:upto]])
            cursor = upto
            tails = {TRAIL.name: chunk.ee_pos[k].copy()} if TRAIL.name in self._points else {}
            if self._ink is not None:
                self._ink.feed(chunk, cursor_ink, k + 1)
                cursor_ink = k + 1
                tails[INK.name] = self._ink_points()
            counts = dict(self._point_count)
            reference = None
            if ghost:
                reference = full_qpos[k].copy()
                if self._ref_index is not None and len(chunk.q_ref[k]) == len(self._ref_index):
                    reference[self._ref_index] = chunk.q_ref[k]
                else:
                    reference[:len(chunk.q_ref[k])] = chunk.q_ref[k]
            self._pending.append((full_qpos[k].copy(), chunk.target_pos[k].copy(), reference, counts, tails))
            self._times.append(float(chunk.time[k]))
            if len(self._pending) == BATCH_FRAMES:
                self._dispatch()
        self.overlay_points(TRAIL.name, chunk.ee_pos[kept[cursor:]])
        if self._ink is not None:
            self._ink.feed(chunk, cursor_ink, len(chunk))
        self._collect(timeout=0.0)
        # hand the listeners every frame older than LAG_FRAMES, waiting for it if need be: where the camera
        # messages fall among the others in run.mcap then depends on the run alone, not on the workers
        due = len(self._times) - LAG_FRAMES
        if due > self._emitted:
            if due > len(self._times) - len(self._pending):
                self._dispatch()
            while self._encoded < due:
                self._collect(None)
                if not self._pool.open and self._encoded < due:
                    raise VideoWorkerError(f"video render workers stopped after {self._encoded} frames; "
                                           f"{VIDEO_FILE} not written")
            self._emit_until(due)

    def _emit_until(self, frames: int) -> None:
        """Hand the access units of the frames before ``frames`` (in order) to the listeners."""
        units = self._units
        cut = 0
        while cut < len(units) and units[cut][0] < frames:
            cut += 1
        for _, time, unit in units[:cut]:
            for listener in self.listeners:
                listener(time, unit)
        del units[:cut]
        self._emitted = max(self._emitted, frames)

    def _ink_points(self) -> np.ndarray:
        """Hand the ink laid since the last frame to the ink overlay (strokes end with a NaN row, pen up);
        returns the stroke's live end point (not yet kept by the ink trace) or NaN."""
        from sawyer_trace.record.ink import INK_VIDEO_LIFT  # contact points lie in the felt's dent: on the paper

        ink, seen = self._ink, self._ink_seen
        for stroke in ink.strokes[seen[0]:]:  # strokes finished since: their rest, then pen up
            self.overlay_points(INK.name, np.vstack([stroke[seen[1]:] + INK_VIDEO_LIFT, np.full((1, 3), np.nan)]))
            seen[0] += 1
            seen[1] = 0
        current = getattr(ink, "_current", [])
        if len(current) > seen[1]:
            self.overlay_points(INK.name, np.array(current[seen[1]:]) + INK_VIDEO_LIFT)
            seen[1] = len(current)
        pending = getattr(ink, "_pending", None)
        return np.full(3, np.nan) if pending is None else np.asarray(pending, dtype=float) + INK_VIDEO_LIFT

    def _dispatch(self, pool: _Pool | None = None) -> None:
        pool = pool or self._pool
        if not self._pending:
            return
        worker = self._batches % self.workers
        sent = self._sent[worker]
        frames, self._pending = self._pending, []
        first = len(self._times) - len(frames)
        need = {name: max(f[3].get(name, 0) for f in frames) for name in self._names}
        points = {}
        for name in self._names:
            if need[name] > sent[name]:
                points[name] = np.concatenate(self._points[name])[sent[name]:need[name]]
                sent[name] = need[name]
        nan3 = np.full(3, np.nan)
        batch = FrameBatch(
            first=first, qpos=np.array([f[0] for f in frames]), target=np.array([f[1] for f in frames]),
            ghost=np.array([f[2] for f in frames]) if self.settings.ghost else None, points=points,
            counts={name: np.array([f[3].get(name, 0) for f in frames]) for name in self._names},
            tails={name: np.array([f[4].get(name, nan3) for f in frames]) for name in self._names})
        pool.submit(batch, worker)
        self._batches += 1
        for name in self._names:  # keep the kept points as one array (cheap to slice next time)
            if len(self._points[name]) > 1:
                self._points[name] = [np.concatenate(self._points[name])]

    def _collect(self, timeout: float | None, pool: _Pool | None = None, writer: H264Writer | None = None) -> None:
        """Take the frames the workers finished; encode those next in order."""
        pool = pool or self._pool
        writer = writer or self._writer
        for index, planes in pool.receive(timeout):
            self._ready[index] = planes
        while self._encoded in self._ready:
            planes = self._ready.pop(self._encoded)
            time = self._times[self._encoded]
            self._units.extend((self._encoded, time, unit) for unit in writer.write_yuv(planes))
            self._encoded += 1
            if self._progress is not None:
                self._progress.update()

    def on_finish(self, outcome: SimOutcome) -> None:
        self._finished = outcome.reason != "interrupted"

    def close(self, summary: dict | None) -> list[Path]:
        """Render and encode the frames still due, finish ``video.mp4`` and hand every access unit to the
        listeners. ``[]`` and no file when not a single frame was taken, or the simulation did not get to
        its end (interrupted, or a bug: no ``on_finish``); a run that failed (diverged, timed out) keeps
        the video of what was simulated.

        Raises :class:`VideoWorkerError` (and writes nothing) when a render worker died or failed.
        """
        writer, self._writer = self._writer, None
        pool, self._pool = self._pool, None
        keep = False
        try:
            if writer is None:
                return []
            if self._finished and self._times:
                self._dispatch(pool)
                pool.stop()
                while self._encoded < len(self._times):
                    self._collect(None, pool, writer)
                    if not pool.open and self._encoded < len(self._times):
                        raise VideoWorkerError(f"video render workers stopped after {self._encoded} of "
                                               f"{len(self._times)} frames; {VIDEO_FILE} not written")
                keep = True
            rest = writer.close(keep=keep)
            if keep:
                for unit in rest:  # zerolatency emits every frame at once; nothing is expected here
                    self._units.append((len(self._times) - 1, self._times[-1], unit))
                self._emit_until(len(self._times) + 1)
            return [self.path] if keep else []
        except BaseException:
            keep = False
            writer.close(keep=False)
            raise
        finally:
            if pool is not None:
                pool.stop()
                pool.close()
            if self._progress is not None:
                self._progress.close(None if keep else "video not written")
                self._progress = None
