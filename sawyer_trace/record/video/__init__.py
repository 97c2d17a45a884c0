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

This ``__init__`` imports nothing: a render worker imports only the modules it renders with (the backend, the
compositor, the overlays), not the recorder and what the recorder imports (the simulation's types and with
them the planning stack). Import names from their modules.
"""
