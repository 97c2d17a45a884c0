"""The MCAP recorder: a simulation subscriber that writes ``run.mcap`` from the run's start, chunks, events and
video frames, in place, on a thread, or in a forked process of its own (see :mod:`sawyer_trace.record.mcap`)."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import foxglove
import mujoco
import numpy as np
from foxglove.mcap import MCAPCompression, MCAPWriteOptions, MCAPWriter
from foxglove.messages import CompressedImage

from sawyer_trace.atomic import atomic_path
from sawyer_trace.pathtypes import Kind, TaskPath
from sawyer_trace.record import scene_update
from sawyer_trace.record.forked import ForkedRecorder
from sawyer_trace.record.layout import LAYOUT_NAME, drawing_view, run_layout, write_layout
from sawyer_trace.record.live import LiveServer
from sawyer_trace.record.mcap.channels import Channels, log_interleaved
from sawyer_trace.record.mcap.contact import ContactChannels
from sawyer_trace.record.mcap.encoding import (
    GHOST_PREFIX,
    ChunkEncoder,
    PerSecond,
    TraceLine,
    camera_calibration,
    event_message,
    optical_frame,
    static_transforms,
    string_message,
    video_message,
)
from sawyer_trace.record.mcap.metadata import write_metadata
from sawyer_trace.record.mcap.scheduling import PLACES, RECORD_BATCH, JobQueue, resolve_place
from sawyer_trace.record.mcap.source_image import annotated_source_image
from sawyer_trace.record.mcapio import CheckedMcap
from sawyer_trace.record.sampling import RateSelector, to_ns
from sawyer_trace.record.tf import WORLD_FRAME, LinkFrames
from sawyer_trace.scenario import OutputConfig, Scenario
from sawyer_trace.sim import SimContext, SimEvent, SimOutcome, SimSubscriber, StateChunk

#: /robot and /reference/robot are re-logged every second, or every ROBOT_PERIOD_LARGE s when one message
#: is over ROBOT_LARGE_BYTES (a robot drawn from meshes: megabytes a message).
ROBOT_LARGE_BYTES = 1 << 20
ROBOT_PERIOD_LARGE = 10.0


class McapRecorder(SimSubscriber):
    """A simulation subscriber that writes ``run.mcap`` (see :mod:`sawyer_trace.record.mcap`).

    ``path`` is the file to write; ``output`` the scenario's ``[output]`` section;
    ``scenario`` the validated :class:`~sawyer_trace.scenario.Scenario` (written as
    metadata); ``source_image`` the PNG for ``/source/image`` (default: for an image
    scenario, :func:`~sawyer_trace.record.mcap.source_image.annotated_source_image` of the run's model and
    path); ``live`` a :class:`~sawyer_trace.record.live.LiveServer` every message is mirrored to;
    ``where`` the recording runs, always with the same bytes:

    * ``"process"``: a child process forked when the run starts (:mod:`sawyer_trace.record.forked`), so that
      its Python and foxglove-sdk's compression run beside the loop's instead of sharing its GIL;
    * ``"loop"``: on the loop's thread, a batch of chunks at a time while MuJoCo steps the next ones
      (see :class:`~sawyer_trace.record.mcap.scheduling.JobQueue`); always with a live view;
    * ``"thread"``: on a thread of its own;
    * ``"auto"`` (the default): ``"process"`` where it has a core of its own, ``may_fork`` and a fork is safe,
      else ``"loop"`` (:func:`~sawyer_trace.record.mcap.scheduling.resolve_place`).

    ``may_fork``: whether ``"auto"`` may choose a process of its own (a run's
    :attr:`~sawyer_trace.cores.Parallelism.pipeline`; off in a sweep worker, whose pool fills the cores).
    ``batch``: on the loop's thread, how many chunks are recorded together (default
    :data:`~sawyer_trace.record.mcap.scheduling.RECORD_BATCH`; 1 with a live view). Video frames arrive
    through :meth:`log_video_frame` from a :class:`~sawyer_trace.record.video.VideoRecorder`.

    To add a channel: declare it in :class:`~sawyer_trace.record.mcap.channels.Channels` and feed it from
    :meth:`on_start` (once), :meth:`on_chunk` (from the state rows) or :meth:`on_event`.
    """

    def __init__(self, path: str | Path, output: OutputConfig, scenario: Scenario, *,
                 source_image: bytes | None = None, live: LiveServer | None = None, where: str = "auto",
                 may_fork: bool = True, batch: int | None = None):
        if where not in PLACES:
            raise ValueError(f"McapRecorder: where must be one of {', '.join(PLACES)}, not {where!r}")
        self.path = Path(path)
        self.output = output
        self.scenario = scenario
        self.source_image = source_image
        self.live = live
        self.where = "loop" if live is not None else where
        self.may_fork = may_fork
        self._child: ForkedRecorder | None = None  # where == "process": the parent's handle on the recording process
        self._batch = 1 if live is not None else (RECORD_BATCH if batch is None else max(1, int(batch)))
        self._stack: contextlib.ExitStack | None = None
        self._writer: MCAPWriter | None = None
        self._outcome: SimOutcome | None = None
        self._closed = False
        self.camera = output.camera if output.video else None

    def resolved_where(self) -> str:
        """Where the recording runs (``"auto"`` decided as :meth:`on_start` decides it, now)."""
        return resolve_place(self.where, may_fork=self.may_fork)

    # ------------------------------------------------------------------ start

    def on_start(self, context: SimContext) -> None:
        self.where = self.resolved_where()
        if self.where == "process":
            path, output, scenario, image = self.path, self.output, self.scenario, self.source_image
            # in its process the recorder has a core of its own: each chunk at once, nothing left for the end
            self._child = ForkedRecorder(lambda: McapRecorder(path, output, scenario, source_image=image, where="loop",
                                                              batch=1), path)
            self._child.start(context)
            return
        robot, model = context.robot, context.model
        self._model = model
        frames = LinkFrames(model, robot.urdf_text)
        link_of_body = frames.link_of_body()

        stack = contextlib.ExitStack()
        tmp = stack.enter_context(atomic_path(self.path))
        self._ctx = ctx = foxglove.Context()  # held as long as the file is written: its channels close with it
        # LZ4 chunks: about a fifth of zstd's compression time on this recording for a third more bytes (the
        # compression holds the GIL, on the loop's time; docs/benchmarks.md, issue 24); same bytes anywhere
        options = MCAPWriteOptions(compression=MCAPCompression.Lz4, profile="")
        try:  # through a file object of ours: a failed write stops the run (see mcapio)
            self._io = CheckedMcap(tmp, self.path, context=ctx, writer_options=options)
            self._writer = self._io.writer
        except BaseException:
            stack.__exit__(*sys.exc_info())
            raise
        self._stack = stack
        self._jobs = JobQueue(threaded=self.where == "thread", merge=bool(self.camera))  # frames by log time
        stack.callback(self._jobs.stop)
        self._chunks_held = 0  # chunks submitted in place since the jobs last ran
        self._last_end = -1  # the log time of the last chunk's last row (ns)
        # when the run is planned to end (s; trajectory mode: the plan and the settling; else never known)
        self._planned_end = (float(context.plan.trajectory.duration) + float(context.scenario.sim.settle_time)
                             if context.mode == "trajectory" else float("inf"))
        if self.source_image is None and self.scenario.source.kind == "image":
            self.source_image = annotated_source_image(model, context.plan.task_path, self.scenario.mapping)
        pen = context.scenario.tool.kind == "pen"
        self._channels = channels = Channels(ctx, self._jobs, self.live, urdf=robot.urdf_text is not None,
                                             camera=self.camera, source_image=self.source_image is not None, pen=pen)
        # the pen's /ink and /contact/force (sawyer_trace.record.mcap.contact)
        self._contact = None
        if channels.contact_force is not None and channels.ink is not None:
            self._contact = ContactChannels(context, self.output, channels.contact_force, channels.ink, WORLD_FRAME,
                                            channels.ink_so_far)
        # where the robot's joints sit in the model's qpos (a pen adds its slide): the ghost's configuration
        arm_qpos = np.array([int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)])
                             for n in robot.joint_names])
        self._chunks = ChunkEncoder(frames, arm_qpos, robot.joint_names, self.output)
        self._trace = TraceLine(self.output)
        self._second_rows = RateSelector(1.0)
        # the run's layout.json, written with the file: its topics, the drawing's middle and size
        trace = np.asarray(context.plan.task_path.position)[np.asarray(context.plan.task_path.kind) == Kind.TRACE]
        self._view = drawing_view(trace)
        self._joint_names = tuple(robot.joint_names)
        calibration = (camera_calibration(model, self.camera, self.output.width, self.output.height)
                       if self.camera else None)
        self._per_second = PerSecond(static_transforms(frames, model, link_of_body, self.camera), calibration)
        self._robot = scene_update.RobotDrawing(model, link_of_body)
        self._ghost = scene_update.RobotDrawing(model, link_of_body, prefix=GHOST_PREFIX,
                                                rgba=scene_update.GHOST_RGBA, entity_prefix="",
                                                grow=scene_update.GHOST_GROW)
        # meshes make /robot megabytes: re-log it every ROBOT_PERIOD_LARGE s instead of every second
        large = len(self._robot.encode(0)) > ROBOT_LARGE_BYTES
        self._robot_rows = RateSelector(1.0 / ROBOT_PERIOD_LARGE) if large else RateSelector(1.0)
        # the messages at t = 0 (the URDF, the scene, the picture): a job like a chunk's, so that in place
        # they are written while MuJoCo steps the first chunks
        self._jobs.submit(self._record_start, robot.urdf_text, context.plan.task_path)

    def _record_start(self, urdf_text: str | None, task_path: TaskPath) -> None:
        channels = self._channels
        if urdf_text is not None and channels.description is not None:  # an MJCF robot has no URDF to show
            channels.description.log(string_message(urdf_text), 0)
            self._jobs.flush()  # the attachment follows the first message in the file
            self._io.writer.attach(log_time=0, create_time=0, name="robot_description.urdf",
                                   media_type="application/xml", data=urdf_text.encode("utf-8"))
        # the surface, the path, the reference (through the module: scripts/bench_scene.py times it)
        channels.scene.log(scene_update.scene_update(self._model, task_path, 0), 0)
        if self.source_image is not None and channels.image is not None:
            channels.image.log(CompressedImage(timestamp=scene_update.timestamp(0), frame_id="source_image",
                                               data=self.source_image, format="png").encode(), 0)
        self._jobs.flush()
        self._flush_live(0)

    # ------------------------------------------------------------------ per chunk

    def on_chunk(self, chunk: StateChunk) -> None:
        if self._child is not None:
            if len(chunk):
                self._child.call("on_chunk", chunk)
            return
        if self._writer is None or not len(chunk):
            return
        self._chunks.add(chunk)
        self._jobs.submit(self._record_chunk, chunk)
        self._chunks_held += 1
        # in place: record the chunks held so far, encoded together; near the planned end chunk by chunk, so
        # that the last batch is not left for after MuJoCo's last step (the run's tail)
        span = float(chunk.time[-1] - chunk.time[0])
        near_end = chunk.time[-1] + self._batch * span >= self._planned_end
        if self._chunks_held >= self._batch or near_end:
            self._chunks_held = 0
            self._jobs.run()
        self._flush_live(to_ns(chunk.time[-1]))

    def _record_chunk(self, chunk: StateChunk) -> None:
        channels = self._channels
        time = chunk.time
        self._jobs.mark(self._last_end)  # the last chunk and its events are in (for the camera's merge)
        self._last_end = to_ns(time[-1])
        rows = self._chunks.rows_of(chunk)
        # every channel fed from the state stream is fed here, each from the rows its selector picks
        for k in self._second_rows.select(time):
            ns = to_ns(time[k])
            tf_static, calibration = self._per_second.messages(ns)
            channels.tf_static.log(tf_static, ns)
            if calibration is not None and channels.calibration is not None:
                channels.calibration.log(calibration, ns)
        for k in self._robot_rows.select(time):
            ns = to_ns(time[k])
            channels.robot.log(self._robot.encode(ns), ns)
            channels.ghost.log(self._ghost.encode(ns), ns)
        if rows.tf_ns:  # the measured arm on /tf, the ghost at q_ref on /reference/tf
            channels.tf.log_many(rows.tf, rows.tf_ns)
        if rows.ghost_ns:
            channels.ghost_tf.log_many(rows.ghost_tf, rows.ghost_ns)
        if rows.state_ns:
            log_interleaved(self._jobs, (channels.joints, channels.ee, channels.target, channels.tracking),
                            rows.state, rows.state_ns)
        increments, so_far = self._trace.messages(chunk)
        for data, ns in increments:
            channels.trace.log(data, ns)
        for data, ns in so_far:
            channels.trace_so_far.log(data, ns)
        if self._contact is not None:  # the pen's channels
            self._contact.log(chunk)
        self._io.check()

    def _flush_live(self, until: int | None) -> None:
        if self.live is not None:
            self.live.flush(until)

    # ------------------------------------------------------------------ events, video, end

    def on_event(self, event: SimEvent) -> None:
        if self._child is not None:
            self._child.call("on_event", event)
            return
        if self._writer is None:
            return
        self._jobs.submit(self._record_event, event)

    def _record_event(self, event: SimEvent) -> None:
        self._channels.events.log(*event_message(event))

    def log_video_frame(self, time: float, data: bytes) -> None:
        """Log one H.264 access unit (Annex B) shown at simulation time ``time`` (s) on ``/camera/NAME``."""
        if self._child is not None:
            if self.camera:
                self._child.call("log_video_frame", time, data)
            return
        if self._writer is None or not self.camera:
            return
        self._jobs.submit(self._record_video_frame, time, data)

    def _record_video_frame(self, time: float, data: bytes) -> None:
        video = self._channels.video
        if self.camera and video is not None:
            video.log(*video_message(self.camera, time, data))

    def on_finish(self, outcome: SimOutcome) -> None:
        if self._child is not None:
            self._child.call("on_finish", outcome)
        elif self._writer is not None:
            self._jobs.submit(self._record_end)
        self._outcome = outcome

    def _record_end(self) -> None:
        """The last snapshots of the path and the ink (/trace/so_far, /ink/so_far), at the last row's time."""
        if self._last_end < 0:
            return
        for data, ns in self._trace.last(self._last_end):
            self._channels.trace_so_far.log(data, ns)
        if self._contact is not None:
            self._contact.last(self._last_end)

    def close(self, summary: Mapping[str, Any] | None) -> list[Path]:
        """Write the metadata, finish the summary and index, move the file into place, write the run's
        ``layout.json`` beside it (:mod:`sawyer_trace.record.layout`); returns ``[path, layout]`` (``[]`` when
        the run never started)."""
        if self._child is not None:
            child, self._child = self._child, None
            self._closed = True
            return child.close(summary)
        if self._closed or self._stack is None or self._writer is None:
            self._closed = True
            return []
        self._closed = True
        stack, self._stack = self._stack, None
        writer, self._writer = self._writer, None
        try:
            self._jobs.drain()
            self._jobs.release()  # the frames and messages still held for the merge
            if self.live is not None and summary is not None:
                self.live.flush(None)  # what is left (a run that ends normally; not on Ctrl-C or failure)
            write_metadata(writer, self.scenario, self._outcome, summary)
            self._io.close()
            target, extent = self._view
            hidden = [optical_frame(self.camera)] if self.camera else []  # its TF line would cross the view
            layout = run_layout(self._channels.topics(), joint_names=self._joint_names, target=target,
                                extent=extent, hidden_frames=hidden)
        except BaseException:
            with contextlib.suppress(Exception):
                self._io.close()  # the SDK's writer is never left open (see mcapio)
            stack.__exit__(*sys.exc_info())  # removes the unfinished file
            raise
        stack.close()
        return [self.path, write_layout(self.path.with_name(LAYOUT_NAME), layout)]
