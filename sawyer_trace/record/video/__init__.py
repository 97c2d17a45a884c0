"""``video.mp4``: the run rendered offscreen by MuJoCo and encoded as browser-playable H.264.

Frames are taken on the simulation clock: frame ``i`` shows the first state with ``t >= i / fps``, so a
run of ``T`` s gives ``T x fps`` frames (rounded up). Each frame draws the scene from one of the model's
named cameras (``front``, ``side``, ``top``, ``wrist``), the current target waypoint (a sphere),
optionally the arm at the reference configuration (``output.ghost``, translucent) and the overlay
polylines: the end-effector trail (points ``output.trace_spacing`` apart along the path so far) and,
with the pen, its ink.

The package, bottom up:

* :mod:`~sawyer_trace.record.video.gl`: the OpenGL backend (an offscreen context, :func:`probe_gl`,
  :class:`OffscreenRenderer`);
* :mod:`~sawyer_trace.record.video.overlays`: the overlay polylines (:class:`Overlay`, ``TRAIL``, ``INK``);
* :mod:`~sawyer_trace.record.video.compositor`: what a frame shows (:class:`FrameRenderer`: the static
  layer, the ghost, the target, the overlays);
* :mod:`~sawyer_trace.record.video.h264`: the H.264 writer (:class:`H264Writer`, PyAV);
* :mod:`~sawyer_trace.record.video.pool`: the render workers (:class:`~.pool.RenderPool`);
* :mod:`~sawyer_trace.record.video.recorder`: :class:`VideoRecorder`, the simulation subscriber that
  ties them together and hands every access unit to its listeners (the MCAP's ``/camera/NAME``).

The bytes do not depend on the number of render workers (``VideoRecorder(workers=...)``, the run's
``--video-workers N``; default one per CPU core but one, at least 1 and at most 16).
"""

from sawyer_trace.record.video.compositor import (
    GHOST_RGBA,
    RENDER_STACKS,
    TARGET_RADIUS,
    TARGET_RGBA,
    FrameRenderer,
    RenderSettings,
)
from sawyer_trace.record.video.gl import OffscreenRenderer, gl_backend, probe_gl
from sawyer_trace.record.video.h264 import H264Writer, to_yuv420p
from sawyer_trace.record.video.overlays import INK, MAX_TRAIL_SEGMENTS, TRAIL, Overlay
from sawyer_trace.record.video.pool import VIDEO_FILE, VideoWorkerError, default_workers
from sawyer_trace.record.video.recorder import LAG_FRAMES, VideoRecorder

__all__ = [
    "FrameRenderer", "GHOST_RGBA", "H264Writer", "INK", "LAG_FRAMES", "MAX_TRAIL_SEGMENTS", "OffscreenRenderer",
    "Overlay", "RENDER_STACKS", "RenderSettings", "TARGET_RADIUS", "TARGET_RGBA", "TRAIL", "VIDEO_FILE",
    "VideoRecorder", "VideoWorkerError", "default_workers", "gl_backend", "probe_gl", "to_yuv420p",
]
