"""What a frame of the video shows, and how it is put together: the model at the recorded state, the
arm at the reference configuration (the ghost, translucent), the target waypoint (a translucent sphere)
and the overlay polylines (trail, ink), drawn by :class:`FrameRenderer` in one offscreen context.

From a camera fixed in the world the geoms welded to the world and the sky are rendered once (the static
layer, colour and depth); each frame renders the moving geoms and takes the static layer's pixel where it
is nearer. Shadows, multisampling and the floor reflection are off by default: on a software renderer
they cost 2-20x. The render context uses ``numstacks`` = :data:`RENDER_STACKS`.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from sawyer_trace.record.video.gl import OffscreenRenderer, add_sphere, read_pixels
from sawyer_trace.record.video.overlays import TRAIL, Overlay, Polyline
from sawyer_trace.scenario import OutputConfig

TARGET_RGBA = (0.10, 0.80, 0.30, 0.6)
TARGET_RADIUS = 0.008  # m
GHOST_RGBA = (0.30, 0.60, 1.00, 0.35)  # the reference arm: translucent blue
GHOST_INFLATE = 1.01  # its primitive geoms' sizes, scaled (where it coincides with the arm it tints it)
#: ``vis.quality.numstacks`` of the video's render context: the subdivisions of MuJoCo's built-in spheres
#: (latitude), cylinder sides and caps (MuJoCo's default: 16). At 8 the frames differ from 16's in a few
#: hundred pixels of 307 200, by one level in all but a few edge pixels, for 15-20 % less time for a full
#: render and about a third less for the moving geoms alone on a software renderer (docs/video.md).
RENDER_STACKS = 8
_OPAQUE_ALPHA = 0.995  # mjr_render draws a geom with a smaller alpha as transparent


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
                   multisamples=output.multisamples, reflections=bool(output.reflections), ghost=bool(output.ghost),
                   overlays=overlays)


#: The static layer: the colour (RGBA as one uint32 a pixel) and the depth, row 0 at the bottom.
Layer = tuple[np.ndarray, np.ndarray]
#: The target sphere of a frame: centre (m), radius (m), RGBA.
Target = tuple[np.ndarray, float, np.ndarray]
#: The overlay strips of a frame: the points drawn, their overlay, the runs ``(first, count)`` joined.
Strip = tuple[np.ndarray, Overlay, list[tuple[int, int]]]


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

    OpenGL (PyOpenGL) is imported inside the methods that call it, once a context exists
    (:mod:`sawyer_trace.record.video.gl` says why).
    """

    def __init__(self, model: mujoco.MjModel, settings: RenderSettings, *, static_layer: bool = True):
        self.model = model
        self.settings = settings
        self.lines = [Polyline(o) for o in settings.overlays]
        self.renderer = OffscreenRenderer(model, settings.width, settings.height, settings.camera,
                                          shadows=settings.shadows, multisamples=settings.multisamples,
                                          reflections=settings.reflections, max_geom=2 * (model.ngeom + 64) + 1,
                                          stacks=RENDER_STACKS)
        self.data = mujoco.MjData(model)
        self.reference = mujoco.MjData(model) if settings.ghost else None
        self._ghost_rgba = np.asarray(GHOST_RGBA, dtype=np.float32)
        self._strips: list[Strip] = []
        self.layered = bool(static_layer) and self._can_layer()
        self._layer: Layer | None = None
        self._target: Target | None = None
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
        return bool(room.offwidth >= 2 * s.width or room.offheight >= 2 * s.height)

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
        w, h = self.settings.width, self.settings.height
        renderer.update(data, mujoco.mjtCatBit.mjCAT_STATIC)
        renderer.make_current()
        mujoco.mjr_render(renderer.rect, scene, renderer.context)
        colour = np.empty((h, w, 4), dtype=np.uint8)
        depth = np.empty((h, w), dtype=np.float32)
        read_pixels(0, 0, w, h, "rgba", colour)
        read_pixels(0, 0, w, h, "depth", depth)
        self._layer = (colour.view(np.uint32)[..., 0], depth)

    def extend(self, points: dict[str, np.ndarray]) -> None:
        """Append points to the overlays' buffers (by overlay name)."""
        for line in self.lines:
            if line.overlay.name in points:
                line.extend(points[line.overlay.name])

    def draw(self, qpos: np.ndarray, target: np.ndarray | None, ghost: np.ndarray | None,
             counts: dict[str, int], tails: dict[str, np.ndarray]) -> None:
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
            mujoco.mjv_addGeoms(model, self.reference, self.renderer.option, self.renderer.perturb,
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
        from OpenGL import GL  # optional third party, imported once a backend is chosen (gl.py's docstring)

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
                # numpy's stubs make an ndarray a Buffer from Python 3.12 only (mypy checks 3.11); PyOpenGL takes it
                GL.glVertexPointer(3, GL.GL_DOUBLE, 0, points)  # type: ignore[arg-type]
                for first, count in runs:
                    GL.glDrawArrays(GL.GL_LINE_STRIP, first, count)
            GL.glDisableClientState(GL.GL_VERTEX_ARRAY)
        finally:
            GL.glPopAttrib()

    def _sphere_box(self, centre: np.ndarray, radius: float) -> tuple[int, int, int, int] | None:
        """The pixels ``(x0, y0, x1, y1)`` (row 0 at the bottom, ends excluded) that hold a sphere, from the
        camera matrices ``mjr_render`` left in place; None where it is out of view."""
        from OpenGL import GL  # optional third party, imported once a backend is chosen (gl.py's docstring)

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

    def _render_layered(self, layer: Layer) -> np.ndarray:
        from OpenGL import GL  # optional third party, imported once a backend is chosen (gl.py's docstring)

        renderer, scene = self.renderer, self.renderer.scene
        w, h = self.settings.width, self.settings.height
        renderer.make_current()
        count, sky = scene.ngeom, scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX]
        target = self._target
        if target is not None:
            scene.ngeom = count - 1  # the target sphere, added last: blended below
        scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0  # in the static layer
        try:
            mujoco.mjr_render(renderer.rect, scene, renderer.context)
        finally:
            scene.ngeom = count
            scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = sky
        box = None if target is None else self._sphere_box(target[0], target[1])
        if box is not None:  # the stencil marks where the overlays are drawn (they go over the sphere)
            x0, y0, x1, y1 = box
            GL.glEnable(GL.GL_SCISSOR_TEST)
            GL.glScissor(x0, y0, x1 - x0, y1 - y0)
            GL.glStencilMask(0xFF)
            GL.glClearStencil(0)
            GL.glClear(GL.GL_STENCIL_BUFFER_BIT)
            GL.glDisable(GL.GL_SCISSOR_TEST)
        self._draw_overlays(mark=box is not None)
        if target is not None and box is not None:
            self._render_target(target)  # before any read-back: the rasteriser takes both scenes in one go
        rgba = renderer.rgba
        read_pixels(0, 0, w, h, "rgba", rgba)
        read_pixels(0, 0, w, h, "depth", self._depth)
        colour, depth = layer
        nearer = depth > self._depth  # MuJoCo's depth runs from 1 (near) to 0 (far, cleared); ties: the moving geom
        np.copyto(rgba.view(np.uint32)[..., 0], colour, where=nearer)
        if target is not None and box is not None:
            self._blend_target(target, layer, box, nearer)
        return rgba

    def _render_target(self, target: Target) -> None:
        """Render the target sphere alone, opaque, in the second region of the offscreen buffer (``mjr_render``
        clears that region only), with the frame's lights and camera."""
        centre, radius, rgba = target
        renderer, sphere_scene = self.renderer, self._sphere_scene
        mujoco.mjv_updateScene(self.model, self.data, renderer.option, renderer.perturb, renderer.camera, 0,
                               sphere_scene)  # the lights and the camera only
        opaque = rgba.copy()
        opaque[3] = 1.0
        add_sphere(sphere_scene, centre, radius, opaque)
        mujoco.mjr_render(self._second, sphere_scene, renderer.context)

    def _blend_target(self, target: Target, layer: Layer, box: tuple[int, int, int, int], nearer: np.ndarray) -> None:
        """Blend the target sphere over the composite inside ``box``: where it is drawn, in front of the
        opaque scene, and not under an overlay line (the stencil marks), ``c <- a s + (1 - a) c`` twice
        (``mjr_render`` draws transparent geoms front to back, then back to front), ``s`` its colour
        rendered opaque (:meth:`_render_target`)."""
        x0, y0, x1, y1 = box
        bw, bh = x1 - x0, y1 - y0
        left, bottom = self._second.left, self._second.bottom
        marks = np.empty((bh, bw), dtype=np.uint8)
        lit = np.empty((bh, bw, 4), dtype=np.uint8)
        lit_depth = np.empty((bh, bw), dtype=np.float32)
        read_pixels(x0, y0, bw, bh, "stencil", marks)
        read_pixels(left + x0, bottom + y0, bw, bh, "rgba", lit)
        read_pixels(left + x0, bottom + y0, bw, bh, "depth", lit_depth)
        scene_depth = np.maximum(self._depth[y0:y1, x0:x1], layer[1][y0:y1, x0:x1])
        line = (marks != 0) & ~nearer[y0:y1, x0:x1]  # an overlay pixel the static layer did not cover
        shown = (lit_depth > 0) & (lit_depth >= scene_depth) & ~line
        if not shown.any():
            return
        out = self.renderer.rgba[y0:y1, x0:x1, :3]
        alpha = float(target[2][3])
        source = lit[..., :3][shown].astype(np.float32)
        blended = out[shown].astype(np.float32)
        for _ in range(2):
            blended = np.rint(alpha * source + (1.0 - alpha) * blended)
        out[shown] = np.clip(blended, 0, 255).astype(np.uint8)

    def frame_rgba(self) -> np.ndarray:
        """Render the filled scene and the overlays: RGBA, row 0 at the bottom."""
        if (self.layered and self._layer is not None
                and not self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT]):
            return self._render_layered(self._layer)
        return self.renderer.render_rgba(self._draw_overlays)

    def close(self) -> None:
        self.renderer.close()
