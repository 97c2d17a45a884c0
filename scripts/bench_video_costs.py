"""Benchmark: the per-frame costs of the video on this machine's OpenGL, one change at a time, in one run.

Renders the same frames (the coins scenario's first configurations, a 1000-segment trail ending at the
tool) in this process, and prints CPU milliseconds per frame (this process, all its threads: on a
software renderer llvmpipe's rasteriser threads are in it) and wall milliseconds for:

* render + read-back: ``mjr_readPixels`` RGB, ``glReadPixels`` RGBA, RGBA through a pixel-buffer object
  with the next frame's scene built while the read completes;
* the floor reflection on and off;
* the trail: 1000 MuJoCo line geoms added every frame (before issue 15) against one OpenGL line strip
  drawn after ``mjr_render`` (:class:`~sawyer_trace.record.video.FrameRenderer`), render included;
* RGBA -> yuv420p conversion, and H.264 encoding (libx264 veryfast, one thread) against ultrafast;
* the frame as the workers render it (:class:`~sawyer_trace.record.video.FrameRenderer`, reflection off):
  with the static layer (the default: the world-welded geoms and the sky rendered once, each frame the
  moving geoms composited by depth) against the full render, both at ``numstacks`` 8 (the video's), and
  the full render at MuJoCo's default 16 (before); the three interleaved frame by frame, with the largest
  pixel difference against the last.

The rows before the last three draw the full scene (``static_layer=False``).

    python scripts/bench_video_costs.py [--frames 60] [--width 640 --height 480]
"""

from __future__ import annotations

import argparse
import ctypes
import os
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from sawyer_trace.model import load_sawyer
from sawyer_trace.record.video import compositor
from sawyer_trace.record.video.compositor import FrameRenderer, RenderSettings
from sawyer_trace.record.video.gl import OffscreenRenderer, gl_backend
from sawyer_trace.record.video.h264 import H264Writer, to_yuv420p
from sawyer_trace.record.video.overlays import TRAIL


def timed(function, frames: int) -> tuple[float, float]:
    """(CPU ms, wall ms) per call, after one warm-up call."""
    function(0)
    cpu, wall = time.process_time(), time.perf_counter()
    for i in range(frames):
        function(i)
    return (time.process_time() - cpu) / frames * 1e3, (time.perf_counter() - wall) / frames * 1e3


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    args = parser.parse_args()
    gl_backend()
    from OpenGL import GL

    robot = load_sawyer()
    model = robot.model
    w, h, n = args.width, args.height, args.frames
    rng = np.random.default_rng(0)
    q = robot.neutral_q + np.cumsum(rng.normal(0, 0.002, (n + 1, model.nq)), axis=0)
    data = mujoco.MjData(model)
    site = model.site(robot.ee_site).id
    tips = []
    for x in q:
        data.qpos[:] = x
        mujoco.mj_kinematics(model, data)
        tips.append(data.site_xpos[site].copy())
    tips = np.array(tips)
    trail = tips[0] + np.cumsum(rng.normal(0, 0.002, (1000 + n + 1, 3)), axis=0)
    rows: dict[str, tuple[float, float]] = {}
    for reflections in (True, False):
        fr = FrameRenderer(model, RenderSettings(w, h, "front", reflections=reflections), static_layer=False)
        fr.extend({TRAIL.name: trail})
        r = fr.renderer
        rgb = np.empty((h, w, 3), np.uint8)
        out = np.empty((h, w, 4), np.uint8)
        pbo = GL.glGenBuffers(1)
        GL.glBindBuffer(GL.GL_PIXEL_PACK_BUFFER, pbo)
        GL.glBufferData(GL.GL_PIXEL_PACK_BUFFER, w * h * 4, None, GL.GL_STREAM_READ)
        GL.glBindBuffer(GL.GL_PIXEL_PACK_BUFFER, 0)

        # The closures below and the lambdas given to timed() use this iteration's variables; timed() calls them
        # within the iteration and none is kept, so none sees a later iteration's values (hence the B023 suppressions).
        def draw(i):
            fr.draw(q[i], tips[i], None, {TRAIL.name: 1000 + i}, {TRAIL.name: tips[i]})  # noqa: B023

        def mjr(i):
            draw(i)
            mujoco.mjr_render(r.rect, r.scene, r.context)  # noqa: B023
            mujoco.mjr_readPixels(rgb, None, r.rect, r.context)  # noqa: B023

        def rgba(i):
            draw(i)
            r.render_rgba()  # noqa: B023

        def with_pbo(i):
            mujoco.mjr_render(r.rect, r.scene, r.context)  # noqa: B023
            GL.glBindBuffer(GL.GL_PIXEL_PACK_BUFFER, pbo)  # noqa: B023
            GL.glReadPixels(0, 0, w, h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, ctypes.c_void_p(0))
            draw(i + 1)  # the next frame's scene while the read completes
            pointer = GL.glMapBuffer(GL.GL_PIXEL_PACK_BUFFER, GL.GL_READ_ONLY)
            ctypes.memmove(out.ctypes.data, pointer, w * h * 4)  # noqa: B023
            GL.glUnmapBuffer(GL.GL_PIXEL_PACK_BUFFER)
            GL.glBindBuffer(GL.GL_PIXEL_PACK_BUFFER, 0)

        label = "reflection on" if reflections else "reflection off"
        rows[f"render + mjr_readPixels RGB, {label}"] = timed(mjr, n)
        rows[f"render + glReadPixels RGBA, {label}"] = timed(rgba, n)
        rows[f"render + RGBA through a PBO, {label}"] = timed(with_pbo, n)
        if not reflections:
            legacy = OffscreenRenderer(model, w, h, "front", reflections=False)  # room for 10000 geoms

            def geoms(i):
                data.qpos[:] = q[i]
                mujoco.mj_kinematics(model, data)
                mujoco.mj_camlight(model, data)
                legacy.update(data)  # noqa: B023
                points = trail[: 1000 + i: 1 + i // 1000]
                for a, b in zip(points[:-1], points[1:]):
                    assert legacy.add_line(a, b, TRAIL.rgba)  # noqa: B023
                legacy.render_rgba()  # noqa: B023

            def no_trail(i):
                fr.draw(q[i], tips[i], None, {}, {})  # noqa: B023
                fr.frame_rgba()  # noqa: B023

            rows["trail as 1000 line geoms (scene + render + read-back)"] = timed(geoms, n)
            rows["trail as one line strip (FrameRenderer: scene + render + read-back)"] = timed(
                lambda i: (draw(i), fr.frame_rgba()), n)  # noqa: B023
            rows["no trail (scene + render + read-back)"] = timed(no_trail, n)
            legacy.close()
            frame = r.render_rgba().copy()
            rows["RGBA -> yuv420p"] = timed(lambda i: to_yuv420p(frame), n)  # noqa: B023
            planes = to_yuv420p(frame)
            tmp = Path(tempfile.mkdtemp(prefix="bench_video_costs_"))
            for preset in ("veryfast", "ultrafast"):
                writer = H264Writer(tmp / f"{preset}.mp4", w, h, 30.0)
                if preset != "veryfast":
                    writer.close(keep=False)
                    writer = _writer_with_preset(tmp / f"{preset}.mp4", w, h, preset)
                rows[f"H.264 encode, {preset}, 1 thread"] = timed(lambda i: writer.write_yuv(planes), n)  # noqa: B023
                writer.close(keep=False)
        fr.close()
    rows.update(_layer_rows(model, w, h, n, q, tips, trail))
    print(f"{w}x{h}, {n} frames, MUJOCO_GL={os.environ.get('MUJOCO_GL')}, LP_NUM_THREADS="
          f"{os.environ.get('LP_NUM_THREADS', 'unset')}; per frame:")
    for name, (cpu, wall) in rows.items():
        print(f"  {name + ':':62s} {cpu:7.2f} ms CPU {wall:8.2f} ms wall")
    return 0


def _layer_rows(model, w, h, n, q, tips, trail) -> dict[str, tuple[float, float]]:
    """The static layer against the full render (numstacks 8) and the full render at numstacks 16,
    interleaved frame by frame: (CPU ms, wall ms) per frame, scene + render + read-back."""
    settings = RenderSettings(w, h, "front")
    saved = compositor.RENDER_STACKS
    try:
        made = {"static layer, numstacks 8 (default)": FrameRenderer(model, settings),
                "full render, numstacks 8": FrameRenderer(model, settings, static_layer=False)}
        compositor.RENDER_STACKS = None  # the model's own: 16
        made["full render, numstacks 16 (before)"] = FrameRenderer(model, settings, static_layer=False)
    finally:
        compositor.RENDER_STACKS = saved
    assert next(iter(made.values())).layered
    spent = {name: [0.0, 0.0] for name in made}
    frames: dict[str, list[np.ndarray]] = {name: [] for name in made}
    for fr in made.values():
        fr.extend({TRAIL.name: trail})
    for i in range(n + 1):
        for name, fr in made.items():
            cpu, wall = time.process_time(), time.perf_counter()
            fr.draw(q[i], tips[i], None, {TRAIL.name: 1000 + i}, {TRAIL.name: tips[i]})
            image = fr.frame_rgba()
            if i:  # the first frame makes the static layer
                spent[name][0] += time.process_time() - cpu
                spent[name][1] += time.perf_counter() - wall
            frames[name].append(image[..., :3].astype(np.int16))
    for fr in made.values():
        fr.close()
    before = np.array(frames["full render, numstacks 16 (before)"])
    rows = {}
    for name in made:
        diff = np.abs(np.array(frames[name]) - before).max(axis=3)
        differing = (diff > 0).mean() * w * h
        label = f"{name} (vs before: largest diff {int(diff.max())}, {differing:.0f} pixels differ per frame)"
        rows[label] = (spent[name][0] / n * 1e3, spent[name][1] / n * 1e3)
    return rows


def _writer_with_preset(path, width, height, preset):
    """An H264Writer whose encoder uses ``preset`` (for comparison only)."""
    import av

    writer = H264Writer(path, width, height, 30.0)
    encoder = av.CodecContext.create("libx264", "w")
    encoder.width, encoder.height, encoder.pix_fmt = width, height, "yuv420p"
    encoder.time_base, encoder.framerate = writer.time_base, writer._encoder.framerate
    encoder.gop_size, encoder.max_b_frames = 30, 0
    encoder.options = {"preset": preset, "tune": "zerolatency", "crf": "23", "threads": "1"}
    encoder.open()
    writer._encoder = encoder
    return writer


if __name__ == "__main__":
    sys.exit(main())
