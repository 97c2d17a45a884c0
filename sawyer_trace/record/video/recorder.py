"""The video recorder: the simulation subscriber that takes frames on the simulation clock, hands them to
the render pool, encodes what comes back in frame order and passes every access unit on to its listeners
(the MCAP recorder's ``/camera/NAME`` channel).

Frame ``i`` shows the first state with ``t >= i / fps``. A frame is handed to the listeners once it is
:data:`LAG_FRAMES` behind the newest frame taken (the simulation waits for the workers if need be), the
rest when the video is closed, so where they fall among the other messages does not depend on the workers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from sawyer_trace.errors import UserError
from sawyer_trace.metrics.ink import InkTrace
from sawyer_trace.progress import Progress
from sawyer_trace.record.sampling import ArcSelector, RateSelector
from sawyer_trace.record.video.compositor import RenderSettings
from sawyer_trace.record.video.h264 import H264Writer
from sawyer_trace.record.video.overlays import INK, INK_VIDEO_LIFT, TRAIL, Overlay
from sawyer_trace.record.video.pool import (
    BATCH_FRAMES,
    VIDEO_FILE,
    FrameBatch,
    RenderPool,
    VideoWorkerError,
    default_workers,
)
from sawyer_trace.scenario import OutputConfig
from sawyer_trace.sim import SimContext, SimOutcome, SimSubscriber, StateChunk

#: Frames the listeners (the MCAP's camera channel) lag behind the simulation by default: older frames are
#: handed on during the run, in order, waiting for the workers if need be; enough to keep many workers busy.
#: (``run.mcap`` holds every message in log-time order whatever the lag; a live view asks for a short one.)
LAG_FRAMES = 256
#: The lag a live view asks for (``--live``): a frame reaches the viewer this many frames (plus one
#: chunk's rendering) after its time, a quarter of a second at 30 fps.
LIVE_LAG_FRAMES = 8

#: A frame taken, not yet handed to a worker: the model's qpos, the target, the ghost's qpos (or None), the
#: overlay points shown (by overlay name) and the live tail points.
_Frame = tuple[np.ndarray, np.ndarray, np.ndarray | None, dict[str, int], dict[str, np.ndarray]]


class VideoRecorder(SimSubscriber):
    """A simulation subscriber that renders and encodes ``video.mp4`` (see the package docstring).

    ``listeners`` get ``(time_s, access_unit_bytes)`` for every encoded frame, in frame order: during the
    run once a frame is ``lag`` (default :data:`LAG_FRAMES`) behind the newest one taken (the simulation waits
    for it if need be), the rest when the video is closed. ``workers`` render processes (None:
    :func:`default_workers`; the bytes do not depend on it); ``overlays`` the polylines drawn (their points
    come from :meth:`overlay_points`; the trail is built in).
    """

    def __init__(self, path: str | Path, output: OutputConfig, *, progress: bool = True, workers: int | None = None,
                 overlays: tuple[Overlay, ...] = (TRAIL,), lag: int | None = None):
        self.path = Path(path)
        self.output = output
        self.progress_enabled = progress
        self.listeners: list[Callable[[float, bytes], None]] = []
        self.lag = lag  # None: LAG_FRAMES (read when the run starts)
        self.workers = default_workers() if workers is None else int(workers)
        if self.workers < 1:
            raise ValueError("workers must be >= 1")
        self.settings = RenderSettings.from_output(output, overlays)
        self._pool: RenderPool | None = None
        self._writer: H264Writer | None = None
        self._progress: Progress | None = None
        self._ink: InkTrace | None = None  # the pen's ink strokes (the contact-drawing tool), drawn on the surface
        self._ink_seen = [0, 0]  # strokes finished, points of the current stroke, handed to the overlay
        self._finished = False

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
        self._ink = None
        tool = context.scenario.tool
        if tool.kind == "pen":
            self._ink = InkTrace(tool.ink_threshold, spacing=out.trace_spacing / 2)
            self._ink_seen = [0, 0]
            if INK.name not in [o.name for o in self.settings.overlays]:
                self.settings = dataclasses.replace(self.settings, overlays=(INK, *self.settings.overlays))
        # the robot's joints in the model's qpos (the model may have more: a pen's slide), for the ghost
        names = list(context.robot.joint_names)
        self._ref_index = (np.array([model.jnt_qposadr[model.joint(n).id] for n in names])
                           if names and model.njnt >= len(names) else None)
        self._writer = H264Writer(self.path, out.width, out.height, out.fps, out.crf)
        self._pool = RenderPool(model, self.settings, self.workers)
        self._frames = RateSelector(out.fps)
        self._trail_keep = ArcSelector(out.trace_spacing)
        self._names = [o.name for o in self.settings.overlays]
        self._points: dict[str, list[np.ndarray]] = {name: [] for name in self._names}  # kept overlay points
        self._point_count = dict.fromkeys(self._names, 0)
        self._sent = [dict.fromkeys(self._names, 0) for _ in range(self.workers)]
        self._pending: list[_Frame] = []  # frames not yet handed to a worker
        self._batches = 0
        self._times: list[float] = []
        self._ready: dict[int, np.ndarray] = {}
        self._encoded = 0
        self._units: list[tuple[int, float, bytes]] = []  # (frame, time, access unit) not yet handed on
        self._emitted = 0
        self._lag = LAG_FRAMES if self.lag is None else max(0, int(self.lag))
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
        pool, writer = self._pool, self._writer
        if pool is None or writer is None or not len(chunk):
            return
        kept = self._trail_keep.select(chunk.ee_pos)
        cursor = 0
        ghost = self.settings.ghost
        full_qpos = chunk.full_qpos  # the whole model's configuration
        cursor_ink = 0
        for k in self._frames.select(chunk.time).tolist():
            upto = int(np.searchsorted(kept, k, side="right"))
            self.overlay_points(TRAIL.name, chunk.ee_pos[kept[cursor:upto]])
            cursor = upto
            tails = {TRAIL.name: chunk.ee_pos[k].copy()} if TRAIL.name in self._points else {}
            if self._ink is not None:
                self._ink.feed(chunk, cursor_ink, k + 1)
                cursor_ink = k + 1
                tails[INK.name] = self._ink_points(self._ink)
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
                self._dispatch(pool)
        self.overlay_points(TRAIL.name, chunk.ee_pos[kept[cursor:]])
        if self._ink is not None:
            self._ink.feed(chunk, cursor_ink, len(chunk))
        self._collect(0.0, pool, writer)
        # hand the listeners every frame older than LAG_FRAMES, waiting for it if need be: where the camera
        # messages fall among the others in run.mcap then depends on the run alone, not on the workers
        due = len(self._times) - self._lag
        if due > self._emitted:
            if due > len(self._times) - len(self._pending):
                self._dispatch(pool)
            while self._encoded < due:
                self._collect(None, pool, writer)
                if not pool.open and self._encoded < due:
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

    def _ink_points(self, ink: InkTrace) -> np.ndarray:
        """Hand the ink laid since the last frame to the ink overlay (strokes end with a NaN row, pen up);
        returns the stroke's live end point (not yet kept by the ink trace) or NaN. The points are lifted by
        ``INK_VIDEO_LIFT``: contact points lie in the felt's dent, the ink on the paper."""
        seen = self._ink_seen
        for stroke in ink.strokes[seen[0]:]:  # strokes finished since: their rest, then pen up
            self.overlay_points(INK.name, np.vstack([stroke[seen[1]:] + INK_VIDEO_LIFT, np.full((1, 3), np.nan)]))
            seen[0] += 1
            seen[1] = 0
        current = ink.drawing
        if len(current) > seen[1]:
            self.overlay_points(INK.name, np.array(current[seen[1]:]) + INK_VIDEO_LIFT)
            seen[1] = len(current)
        unkept = ink.unkept
        return np.full(3, np.nan) if unkept is None else np.asarray(unkept, dtype=float) + INK_VIDEO_LIFT

    def _dispatch(self, pool: RenderPool) -> None:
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

    def _collect(self, timeout: float | None, pool: RenderPool, writer: H264Writer) -> None:
        """Take the frames the workers finished; encode those next in order."""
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
            if self._finished and self._times and pool is not None:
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
            if writer is not None:
                writer.close(keep=False)
            raise
        finally:
            if pool is not None:
                pool.stop()
                pool.close()
            if self._progress is not None:
                self._progress.close(None if keep else "video not written")
                self._progress = None
