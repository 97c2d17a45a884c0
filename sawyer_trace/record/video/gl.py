"""The OpenGL backend: an offscreen context (EGL, OSMesa or GLFW, as ``MUJOCO_GL`` says) and
:class:`OffscreenRenderer`, MuJoCo's scene rendered from one of the model's cameras into pixels.

Rendering is offscreen OpenGL: EGL when ``MUJOCO_GL`` is unset and there is no display (Mesa's software
EGL works without a GPU), else what ``MUJOCO_GL`` names. :func:`probe_gl` says whether a context can be
made here at all (a :class:`~sawyer_trace.errors.UserError` naming what to install).

PyOpenGL (``OpenGL.GL``) is imported inside the functions that call it, never at module level: it is
bound to a platform (``PYOPENGL_PLATFORM``, which MuJoCo's backend module sets) and loads the system's
GL libraries on its first import, so it must come after the backend is chosen, and a machine without
those libraries still imports this package (the run goes on without ``video.mp4``).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from typing import Literal, Protocol

import mujoco
import numpy as np

from sawyer_trace.errors import UserError

ZERO3 = np.zeros(3)
IDENTITY9 = np.eye(3).ravel()


class GLContext(Protocol):
    """What MuJoCo's ``GLContext`` classes (``mujoco.egl``, ``mujoco.osmesa``, ``mujoco.glfw``) offer."""

    def make_current(self) -> None: ...

    def free(self) -> None: ...


def gl_backend() -> str:
    """The OpenGL backend for offscreen rendering; sets ``MUJOCO_GL=egl`` when it is unset and
    there is no display (Linux), as MuJoCo's own renderer expects."""
    if not os.environ.get("MUJOCO_GL") and sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ["MUJOCO_GL"] = "egl"
    return os.environ.get("MUJOCO_GL", "").strip().lower() or "glfw"


def _gl_context_class() -> Callable[[int, int], GLContext]:
    # optional third party: one backend module of three works on a given machine (each loads its system
    # library on import, and mujoco.egl sets PYOPENGL_PLATFORM)
    backend = gl_backend()
    if backend == "egl":
        from mujoco.egl import GLContext as EGLContext

        return EGLContext
    if backend == "osmesa":
        from mujoco.osmesa import GLContext as OSMesaContext

        return OSMesaContext
    from mujoco.glfw import GLContext as GLFWContext

    return GLFWContext


def open_gl_context(width: int, height: int) -> GLContext:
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


#: What :func:`read_pixels` reads: the names of its GL format and type.
PIXELS = {"rgba": ("GL_RGBA", "GL_UNSIGNED_BYTE"), "depth": ("GL_DEPTH_COMPONENT", "GL_FLOAT"),
          "stencil": ("GL_STENCIL_INDEX", "GL_UNSIGNED_BYTE")}


def read_pixels(x: int, y: int, width: int, height: int, what: Literal["rgba", "depth", "stencil"],
                out: np.ndarray) -> None:
    """``glReadPixels`` of the current framebuffer into ``out``, row 0 at the bottom: ``rgba`` as
    ``(height, width, 4)`` uint8, ``depth`` as ``(height, width)`` float32, ``stencil`` as ``(height, width)``
    uint8 (C-contiguous arrays)."""
    from OpenGL import GL  # optional third party, imported once a backend is chosen (module docstring)

    pixel_format, pixel_type = (getattr(GL, name) for name in PIXELS[what])
    # numpy's stubs make an ndarray a Buffer from Python 3.12 only (mypy checks 3.11); PyOpenGL takes it
    GL.glReadPixels(x, y, width, height, pixel_format, pixel_type, out)  # type: ignore[arg-type]


def own_geom(geom: mujoco.MjvGeom) -> None:
    """Set the fields of an added scene geom that ``mjv_initGeom`` leaves as they were (they steer how
    ``mjr_render`` draws it, and whatever the slot held before would make frames depend on history)."""
    geom.category = mujoco.mjtCatBit.mjCAT_DECOR
    geom.objtype = mujoco.mjtObj.mjOBJ_UNKNOWN
    geom.objid = -1
    geom.segid = -1
    geom.camdist = 0.0


def add_sphere(scene: mujoco.MjvScene, centre: np.ndarray, radius: float, rgba: Sequence[float] | np.ndarray) -> bool:
    """Append a sphere to ``scene``; False when it is full."""
    if scene.ngeom >= scene.maxgeom:
        return False
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, radius),
                        np.asarray(centre, dtype=float), IDENTITY9, np.asarray(rgba, dtype=np.float32))
    own_geom(geom)
    scene.ngeom += 1
    return True


_CURRENT_RENDERER: OffscreenRenderer | None = None  # the renderer whose context is current in this process


class OffscreenRenderer:
    """Renders ``model`` from one of its cameras into ``(height, width, 3)`` uint8 RGB frames.

    ``shadows`` turns MuJoCo's shadow maps on; ``reflections`` the floor's reflection (MuJoCo's
    default, on here for compatibility); ``multisamples`` sets ``model.vis.quality.offsamples`` and
    ``stacks`` (None: the model's) ``model.vis.quality.numstacks`` while the render context is made
    (restored after).

    ``scene`` is filled by :meth:`update` (and the ``add_*`` methods); ``context`` (the ``MjrContext``),
    ``rect`` (the frame's region of the offscreen buffer), ``option``, ``perturb``, ``camera`` and ``rgba``
    (the read-back buffer of :meth:`render_rgba`) are there for a caller that renders more itself.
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
        self._gl: GLContext | None = open_gl_context(width, height)
        quality = model.vis.quality
        saved = quality.offsamples, quality.numstacks
        quality.offsamples = multisamples
        if stacks is not None:
            quality.numstacks = int(stacks)
        try:
            self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        finally:
            quality.offsamples, quality.numstacks = saved
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
        global _CURRENT_RENDERER
        _CURRENT_RENDERER = self
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(shadows)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = int(reflections)
        self._multisamples = multisamples
        self.rgba = np.empty((height, width, 4), dtype=np.uint8)
        self.option = mujoco.MjvOption()
        self.perturb = mujoco.MjvPerturb()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.camera.fixedcamid = cam
        self.camera_id = cam
        self.rect = mujoco.MjrRect(0, 0, width, height)
        self._pixels = np.empty((height, width, 3), dtype=np.uint8)

    def update(self, data: mujoco.MjData, categories: int = mujoco.mjtCatBit.mjCAT_ALL) -> None:
        """Fill the scene from ``data`` (positions, cameras and lights must be current) with the geoms of
        ``categories`` (``mjtCatBit`` bits)."""
        mujoco.mjv_updateScene(self.model, data, self.option, self.perturb, self.camera, int(categories),
                               self.scene)

    def add_line(self, start: np.ndarray, end: np.ndarray, rgba: Sequence[float], width: float = 3.0) -> bool:
        """Append a line segment (``width`` pixels) to the scene; False when the scene is full."""
        scene = self.scene
        if scene.ngeom >= scene.maxgeom:
            return False
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, ZERO3, ZERO3, IDENTITY9,
                            np.asarray(rgba, dtype=np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width, start, end)
        geom.emission = 1.0  # its own colour, whatever the lighting
        geom.specular = 0.0
        own_geom(geom)
        scene.ngeom += 1
        return True

    def add_sphere(self, centre: np.ndarray, radius: float, rgba: Sequence[float] | np.ndarray) -> bool:
        """Append a sphere to the scene; False when the scene is full."""
        return add_sphere(self.scene, centre, radius, rgba)

    def make_current(self) -> None:
        """Make this renderer's context the current one (several renderers may live in one thread)."""
        global _CURRENT_RENDERER
        if _CURRENT_RENDERER is not self:
            if self._gl is None:
                raise RuntimeError("the renderer is closed")
            self._gl.make_current()
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
            _CURRENT_RENDERER = self

    def render(self) -> np.ndarray:
        """Render the scene; returns the frame, row 0 at the top (a view reused by the next call)."""
        self.make_current()
        mujoco.mjr_render(self.rect, self.scene, self.context)
        mujoco.mjr_readPixels(self._pixels, None, self.rect, self.context)
        return self._pixels[::-1]

    def render_rgba(self, overlay: Callable[[], None] | None = None) -> np.ndarray:
        """Render the scene; returns ``(height, width, 4)`` RGBA, row 0 at the *bottom* (a buffer reused by
        the next call). ``overlay()`` is called after ``mjr_render``, with MuJoCo's camera matrices and depth
        buffer still in place, to draw more with OpenGL. RGBA is the format ``glReadPixels`` copies without
        repacking (the RGB that ``mjr_readPixels`` reads costs the same here)."""
        self.make_current()
        mujoco.mjr_render(self.rect, self.scene, self.context)
        if overlay is not None:
            overlay()
        if self._multisamples:  # resolved into the second framebuffer by MuJoCo's own read-back
            mujoco.mjr_readPixels(self._pixels, None, self.rect, self.context)
            self.rgba[..., :3] = self._pixels
            self.rgba[..., 3] = 255
            return self.rgba
        read_pixels(0, 0, self.width, self.height, "rgba", self.rgba)
        return self.rgba

    def close(self) -> None:
        global _CURRENT_RENDERER
        if self._gl is not None:
            _CURRENT_RENDERER = None
            self._gl.make_current()
            self.context.free()
            self._gl.free()
            self._gl = None
