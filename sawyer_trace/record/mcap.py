"""``run.mcap``: the whole run in Foxglove's schemas, for Foxglove (or Lichtblick) and for analysis.

Written with foxglove-sdk into a :class:`foxglove.Context` of its own (no
global state), zstd chunks, an index and a Statistics record. Every log time
and every message timestamp is simulation time in nanoseconds from a fixed
epoch (t = 0 of the run), and nothing in the file depends on the clock, so two
runs of the same scenario give the same bytes.

=============================  ===========================  ====================================================
topic                          schema                       content
=============================  ===========================  ====================================================
``/robot_description``         ``std_msgs/String`` (JSON)   the URDF (primitive geometry), once at t = 0; also
                                                            the attachment ``robot_description.urdf`` (none
                                                            for an MJCF robot)
``/tf``                        foxglove.FrameTransforms     every moving URDF joint, parent link -> child link,
                                                            at ``output.tf_rate`` (an MJCF robot: its bodies)
``/tf_static``                 foxglove.FrameTransforms     fixed joints, ``world -> ROOT``, camera optical
                                                            frames, the ghost's fixed edges; at t = 0 and
                                                            every second
``/robot``                     foxglove.SceneUpdate         every visual geom, frame-locked to the link frames;
                                                            at t = 0 and every second (10 s when over 1 MB)
``/reference/robot``           foxglove.SceneUpdate         the ghost: the same under ``reference/`` frames,
                                                            translucent; as ``/robot``
``/reference/tf``              foxglove.FrameTransforms     the ``reference/`` transforms at ``q_ref``; as /tf
``/scene``                     foxglove.SceneUpdate         the surface, the desired path and the reference
                                                            shape, once at t = 0
``/joint_states``              foxglove.JointStates         position, velocity, effort per joint (state_rate)
``/ee/pose``, ``/target/pose`` foxglove.PoseInFrame         measured end effector, current waypoint (world)
``/tracking``                  JSON ``sawyer_trace/...``    end-effector error to the reference pose (m) and
                                                            its norm, joint error, distance to the waypoint
``/events``                    JSON ``sawyer_trace/...``    waypoint reached, segment start/end, saturation ...
``/trace``                     foxglove.SceneUpdate         the end-effector path so far, one line strip
                                                            (points ``output.trace_spacing`` apart; at
                                                            most 5 000, thinned evenly beyond that)
``/camera/NAME``               foxglove.CompressedVideo     H.264 Annex B, one frame a message (video on)
``/camera/NAME/calibration``   foxglove.CameraCalibration   pinhole model of that camera (every second)
``/source/image``              foxglove.CompressedImage     the input image with the boundaries found (PNG)
``/ink``                       foxglove.SceneUpdate         the pen's ink strokes, one entity each (pen only)
``/contact/force``             JSON ``sawyer_trace/...``    pen tip normal force, setpoint, spring compression
=============================  ===========================  ====================================================

Metadata records: ``scenario`` (the resolved scenario as TOML), ``versions``,
``outcome`` and ``summary`` (the summary metrics, flattened to dotted keys,
without the wall-clock figures, keys ending in ``wall_s``).

The file is written to a temporary name beside ``run.mcap`` and moved into
place by :meth:`McapRecorder.close`, which always finishes the summary and the
index first (a failed or interrupted run leaves a valid, shorter recording).
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import json
import math
import os
import queue
import sys
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from itertools import chain, repeat
from pathlib import Path
from typing import Any

import foxglove
import mujoco
import numpy as np
from foxglove.mcap import MCAPWriteOptions
from foxglove.messages import (
    CameraCalibration,
    CompressedImage,
    CompressedVideo,
    FrameTransform,
    FrameTransforms,
    JointStates,
    PoseInFrame,
    Quaternion,
    SceneUpdate,
    Vector3,
)

from sawyer_trace import __version__
from sawyer_trace._compat import channel_logger
from sawyer_trace.atomic import atomic_path
from sawyer_trace.names import TRAIL_RGBA
from sawyer_trace.record import scene, wire
from sawyer_trace.record.frames import WORLD_FRAME, LinkFrames, mat_to_quat, quat_multiply
from sawyer_trace.record.mcapio import CheckedMcap
from sawyer_trace.record.sampling import NS_PER_S, ArcSelector, RateSelector, to_ns
from sawyer_trace.record.tracestrip import DecimatedStrip
from sawyer_trace.scenario import OutputConfig, dumps_toml, scenario_to_dict
from sawyer_trace.sim import SimContext, SimEvent, SimOutcome, SimSubscriber, StateChunk

#: Frame (and entity id) prefix of the reference ghost: ``/reference/robot`` is drawn in ``reference/LINK``.
GHOST_PREFIX = "reference/"
#: /robot and /reference/robot are re-logged every second, or every ROBOT_PERIOD_LARGE s when one message
#: is over ROBOT_LARGE_BYTES (a robot drawn from meshes: megabytes a message).
ROBOT_LARGE_BYTES = 1 << 20
ROBOT_PERIOD_LARGE = 10.0

#: Colour of the traced path (RGBA), the video trail's.
TRACE_COLOUR = TRAIL_RGBA

_STRING_SCHEMA = foxglove.Schema(name="std_msgs/String", encoding="jsonschema", data=json.dumps({
    "type": "object", "properties": {"data": {"type": "string"}}}).encode())
_TRACKING_SCHEMA = {
    "type": "object", "title": "sawyer_trace/Tracking",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "error": {"type": "object", "description": "measured minus reference end-effector position (m, world)",
                  "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}},
        "error_norm": {"type": "number", "description": "|error| (m)"},
        "joint_error_max": {"type": "number", "description": "max_j |q_j - q_ref_j| (rad)"},
        "target_distance": {"type": "number",
                            "description": "distance from the end effector to the current waypoint (m)"},
        "waypoint": {"type": "integer", "description": "index of the current waypoint in the task path"},
        "saturated": {"type": "boolean", "description": "a joint torque at its limit in this step"},
    },
}
_EVENT_SCHEMA = {
    "type": "object", "title": "sawyer_trace/Event",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "kind": {"type": "string", "description": "run_start, waypoint_reached, segment_start, segment_end, "
                                                  "saturation, warning or run_end"},
        "detail": {"type": "object"},
    },
}


def versions() -> dict[str, str]:
    """Versions of the packages that shape a recording."""
    out = {"sawyer-trace": __version__, "mujoco": mujoco.__version__}
    for name in ("mink", "foxglove-sdk"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "unknown"
    return out


#: Summary keys that measure the wall clock (left out of the file, which must not depend on it).
WALL_CLOCK_KEYS = ("wall_s", "real_time_factor")


def flatten_summary(summary: dict, prefix: str = "") -> dict[str, str]:
    """The nested summary as ``{dotted.key: JSON value}``, leaving out wall-clock figures (keys ending
    in ``wall_s``, and ``real_time_factor``, simulated time over wall time)."""
    out: dict[str, str] = {}
    for key, value in summary.items():
        if str(key).endswith(WALL_CLOCK_KEYS):
            continue
        dotted = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict):
            out.update(flatten_summary(value, dotted))
        else:
            out[dotted] = json.dumps(value, sort_keys=True)
    return out


#: Between the /tracking messages of a chunk while they are formatted in one go (never in the JSON).
_ROW_SEPARATOR = "\x00"
#: One /tracking message (JSON); floats as repr(), the shortest text that reads back the same double.
_TRACKING_JSON = ('{"timestamp": {"sec": %d, "nsec": %d}, "error": {"x": %r, "y": %r, "z": %r}, "error_norm": %r, '
                  '"joint_error_max": %r, "target_distance": %r, "waypoint": %d, "saturated": %s}')


def _ns(time: np.ndarray) -> np.ndarray:
    """Simulation times (s) as int64 nanoseconds (rounded), as :func:`~sawyer_trace.record.sampling.to_ns`."""
    return np.round(np.asarray(time, dtype=float) * 1e9).astype(np.int64)


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _transform(parent: str, child: str, t, q_wxyz) -> FrameTransform:
    """A transform without a timestamp (see :func:`~sawyer_trace.record.wire.stamped`)."""
    w, x, y, z = q_wxyz
    return FrameTransform(parent_frame_id=parent, child_frame_id=child,
                          translation=Vector3(x=t[0], y=t[1], z=t[2]), rotation=Quaternion(x=x, y=y, z=z, w=w))


def optical_frame(camera: str) -> str:
    """Name of a camera's optical frame (+z forward, +y down) in ``/tf_static``."""
    return f"{camera}_optical"


def _json_schema(schema: dict) -> foxglove.Schema:
    """A JSON Schema as foxglove-sdk writes one for a channel given a dict (encoding ``jsonschema``)."""
    return foxglove.Schema(name=schema.get("title", ""), encoding="jsonschema", data=json.dumps(schema).encode())


class _Worker:
    """Runs the recorder's work job after job, in the order submitted, on the loop's thread (the default)
    or on a thread of its own.

    In place (``threaded=False``), a job waits until the recorder runs the jobs (:meth:`run`, every
    ``batch`` chunks): the run's first messages and the events are written with the chunks after them,
    while MuJoCo steps the following chunks on the other core (:mod:`sawyer_trace.sim` runs ahead). On a
    thread of its own, the FIFO queue and the one thread keep the same order; with two cores already busy
    (the rollout and the loop's thread), its share of the GIL delays the loop more than recording in place
    does. Either way the file's bytes are the same. Messages are collected in :attr:`pending` and handed to
    foxglove-sdk in one loop (:meth:`flush`) after each batch in place, after each job on the thread, and
    before anything is written to the file directly (an attachment, a channel of its own), so they reach
    it in the order they were logged.

    At most ``depth`` jobs wait on the thread; then the loop waits for the recorder. An error in a job is
    raised by :meth:`run` in place, by the next :meth:`submit` or :meth:`drain` on the thread.
    """

    def __init__(self, threaded: bool = False, depth: int = 64):
        self.pending: list[tuple[Callable[[bytes, int], None], bytes, int]] = []  # (Topic.write, data, ns)
        self._error: BaseException | None = None
        self._thread = None
        self._jobs: list[tuple[Callable, tuple]] = []  # in place: submitted, not yet run
        if threaded:
            self._queue: queue.Queue = queue.Queue(maxsize=depth)
            self._thread = threading.Thread(target=self._run, name="sawyer-trace-mcap", daemon=True)
            self._thread.start()

    def flush(self) -> None:
        """Hand the collected messages to foxglove-sdk (on the thread that runs the jobs)."""
        pending, self.pending = self.pending, []
        for write, data, log_time in pending:
            write(data, log_time)

    def _job(self, fn, args) -> None:
        fn(*args)
        if self._thread is not None:  # in place, the batch's messages are handed over together (run())
            self.flush()

    def _run(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            if isinstance(job, threading.Event):
                job.set()
            elif self._error is None:
                try:
                    self._job(*job)
                except BaseException as error:  # raised on the loop's thread by submit() / drain()
                    self._error = error

    def _raise(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def submit(self, fn, *args) -> None:
        """Run ``fn(*args)`` after every job submitted before (in place: at the next :meth:`run`)."""
        self._raise()
        if self._thread is None:
            self._jobs.append((fn, args))
        else:
            self._queue.put((fn, args))

    def run(self) -> None:
        """In place: run the jobs submitted so far (on a thread of its own they are already under way)."""
        while self._jobs:
            jobs, self._jobs = self._jobs, []
            for fn, args in jobs:
                self._job(fn, args)
        self.flush()

    def drain(self) -> None:
        """Wait for every job submitted (before any other write to the file)."""
        if self._thread is not None:
            done = threading.Event()
            self._queue.put(done)
            while not done.wait(0.1):
                if not self._thread.is_alive():
                    break
        else:
            self.run()  # and hands their messages over
        self._raise()

    def stop(self) -> None:
        self._jobs = []
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
            self._thread = None


class Topic:
    """One channel of the recording, logged with pre-encoded bytes: in the file (through a
    :class:`_Worker`) and, with a live view, mirrored to it. The file's channel and the writer
    thread are the one place that hands messages to foxglove-sdk.

    ``schema`` is a foxglove-sdk message class (protobuf), a :class:`foxglove.Schema`, or a JSON Schema
    dict; ``latch`` resends the last message to a live client that subscribes later (messages logged once
    or every second)."""

    def __init__(self, topic: str, schema, ctx: foxglove.Context, writer: _Worker, live=None, *,
                 latch: bool = False):
        if isinstance(schema, dict):
            schema, encoding = _json_schema(schema), "json"
        elif isinstance(schema, foxglove.Schema):
            encoding = "json" if schema.encoding == "jsonschema" else "protobuf"
        else:
            schema, encoding = schema.get_schema(), "protobuf"
        self.topic = topic
        self.channel = foxglove.Channel(topic, schema=schema, message_encoding=encoding, context=ctx)
        self.write = channel_logger(self.channel)  # write(data, ns): into the file (the writer's thread only)
        self._mirror = live.channel(topic, schema=schema, message_encoding=encoding) if live is not None else None
        self._live = live
        self._latch = latch
        self._writer = writer

    def log(self, data: bytes, ns: int) -> None:
        """Log one encoded message at simulation time ``ns`` (int nanoseconds)."""
        self._writer.pending.append((self.write, data, ns))
        if self._mirror is not None:
            self._live.queue(self._mirror, data, ns, latch=self._latch)

    def log_many(self, data: list[bytes], ns: list[int]) -> None:
        """Log encoded messages at their times (lists of equal length)."""
        self._writer.pending.extend(zip(repeat(self.write), data, ns))
        self.mirror(data, ns)

    def mirror(self, data: list[bytes], ns: list[int]) -> None:
        """Hand messages the file has (logged by the caller) to the live view, if there is one."""
        if self._mirror is not None:
            for d, t in zip(data, ns):
                self._live.queue(self._mirror, d, t, latch=self._latch)


@dataclass(frozen=True, eq=False)
class _ChunkRows:
    """The encoded high-rate messages of one chunk: /tf and /reference/tf at ``tf_ns``; /joint_states,
    /ee/pose, /target/pose and /tracking (``state``, one list each) at ``state_ns`` (int ns)."""

    chunk: StateChunk
    tf_ns: list[int]
    tf: list[bytes]
    ghost_tf: list[bytes]
    state_ns: list[int]
    state: tuple[list[bytes], ...]


#: Where a recording may run (see McapRecorder).
PLACES = ("auto", "process", "loop", "thread")

#: Chunks of the loop recorded together in place (one encoding pass for all of them; 1 with a live view).
RECORD_BATCH = 8


class McapRecorder(SimSubscriber):
    """A simulation subscriber that writes ``run.mcap`` (see the module docstring).

    ``path`` is the file to write; ``output`` the scenario's ``[output]`` section;
    ``scenario`` the validated :class:`~sawyer_trace.scenario.Scenario` (written as
    metadata); ``source_image`` the PNG for ``/source/image`` (default: for an image
    scenario, :func:`annotated_source_image` of the run's model and path); ``live`` a
    :class:`~sawyer_trace.record.live.LiveServer` every message is mirrored to;
    ``where`` the recording runs, always with the same bytes:

    * ``"process"``: a child process forked when the run starts (:mod:`sawyer_trace.record.forked`), so that
      its Python and foxglove-sdk's compression run beside the loop's instead of sharing its GIL;
    * ``"loop"``: on the loop's thread, a batch of chunks at a time while MuJoCo steps the next ones
      (see :class:`_Worker`); always with a live view;
    * ``"thread"``: on a thread of its own;
    * ``"auto"`` (the default): ``"process"`` where it has a core of its own (at least
      :data:`~sawyer_trace.record.forked.PROCESS_MIN_CORES`: the loop's two threads keep two busy), the
      loop pipelines (not in a sweep worker, whose pool already fills the cores) and a fork is safe
      (:func:`~sawyer_trace.record.forked.can_fork`), else ``"loop"``. On two cores a third busy process
      only takes CPU time from the loop's threads: recording in place costs less there.

    ``batch``: on the loop's thread, how many chunks are recorded together (default :data:`RECORD_BATCH`;
    1 with a live view). Video frames arrive through :meth:`log_video_frame` from a
    :class:`~sawyer_trace.record.video.VideoRecorder`.

    To add a channel: declare it in :meth:`_declare_channels` (a :class:`Topic`) and feed it from
    :meth:`on_start` (once), :meth:`on_chunk` (from the state rows) or :meth:`on_event`.
    """

    def __init__(self, path: str | Path, output: OutputConfig, scenario: Any, *, source_image: bytes | None = None,
                 live=None, where: str = "auto", batch: int | None = None):
        if where not in PLACES:
            raise ValueError(f"McapRecorder: where must be one of {', '.join(PLACES)}, not {where!r}")
        self.path = Path(path)
        self.output = output
        self.scenario = scenario
        self.source_image = source_image
        self.live = live
        self.where = "loop" if live is not None else where
        self._child = None  # where == "process": the parent's handle on the recording process
        self._batch = 1 if live is not None else (RECORD_BATCH if batch is None else max(1, int(batch)))
        self._stack: contextlib.ExitStack | None = None
        self._writer = None
        self._outcome: SimOutcome | None = None
        self._closed = False
        self.camera = output.camera if output.video else None

    # ------------------------------------------------------------------ start

    def _declare_channels(self, ctx: foxglove.Context) -> None:
        """Every channel of the file, in the order their records are written."""
        live = self.live

        def topic(name, schema, latch=False) -> Topic:
            return Topic(name, schema, ctx, self._file, live, latch=latch)

        if self._has_urdf:
            self._ch_description = topic("/robot_description", _STRING_SCHEMA, latch=True)
        self._ch_tf = topic("/tf", FrameTransforms)
        self._ch_tf_static = topic("/tf_static", FrameTransforms, latch=True)
        self._ch_robot = topic("/robot", SceneUpdate, latch=True)
        self._ch_ghost = topic("/reference/robot", SceneUpdate, latch=True)
        self._ch_ghost_tf = topic("/reference/tf", FrameTransforms)
        self._ch_scene = topic("/scene", SceneUpdate, latch=True)
        self._ch_joints = topic("/joint_states", JointStates)
        self._ch_ee = topic("/ee/pose", PoseInFrame)
        self._ch_target = topic("/target/pose", PoseInFrame)
        self._ch_tracking = topic("/tracking", _TRACKING_SCHEMA)
        self._ch_events = topic("/events", _EVENT_SCHEMA)
        self._ch_trace = topic("/trace", SceneUpdate)
        if self.camera:
            self._ch_video = topic(f"/camera/{self.camera}", CompressedVideo)
            self._ch_calibration = topic(f"/camera/{self.camera}/calibration", CameraCalibration, latch=True)
        if self.source_image is not None:
            self._ch_image = topic("/source/image", CompressedImage, latch=True)

    def resolved_where(self) -> str:
        """Where the recording runs (``"auto"`` decided as :meth:`on_start` decides it, now)."""
        if self.where != "auto":
            return self.where
        from sawyer_trace.cores import available_cores
        from sawyer_trace.record.forked import PROCESS_MIN_CORES, can_fork

        # the loop's switch, read here until make_recorders takes cores.Parallelism (the sim takes it as a parameter)
        pipelined = os.environ.get("SAWYER_TRACE_SIM_PIPELINE", "1").strip() != "0"
        spare = available_cores() >= PROCESS_MIN_CORES and pipelined
        return "process" if spare and can_fork() else "loop"

    def on_start(self, context: SimContext) -> None:
        self.where = self.resolved_where()
        if self.where == "process":
            from sawyer_trace.record.forked import ForkedRecorder

            path, output, scenario, image = self.path, self.output, self.scenario, self.source_image
            # in its process the recorder has a core of its own: each chunk at once, nothing left for the end
            self._child = ForkedRecorder(lambda: McapRecorder(path, output, scenario, source_image=image, where="loop",
                                                              batch=1), path)
            self._child.start(context)
            return
        robot, model = context.robot, context.model
        self._model = model
        self._frames = LinkFrames(model, robot.urdf_text)
        self._has_urdf = robot.urdf_text is not None
        self._joint_names = list(robot.joint_names)
        self._link_of_body = self._frames.link_of_body()

        stack = contextlib.ExitStack()
        tmp = stack.enter_context(atomic_path(self.path))
        self._ctx = foxglove.Context()
        options = MCAPWriteOptions(compression_threads=0, profile="")  # one zstd thread: the same bytes anywhere
        try:  # through a file object of ours: a failed write stops the run (see mcapio)
            self._io = CheckedMcap(tmp, self.path, context=self._ctx, writer_options=options)
            self._writer = self._io.writer
        except BaseException:
            stack.__exit__(*sys.exc_info())
            raise
        self._stack = stack
        self._file = _Worker(threaded=self.where == "thread")
        stack.callback(self._file.stop)
        self._chunks_held = 0  # chunks submitted in place since the jobs last ran
        self._lock = threading.Lock()  # guards _waiting (filled by the loop, taken by whoever records)
        self._waiting: list[StateChunk] = []  # chunks whose messages are not encoded yet
        self._ready: deque[_ChunkRows] = deque()  # encoded, not yet logged
        if self.source_image is None and getattr(self.scenario.source, "kind", None) == "image":
            self.source_image = annotated_source_image(model, context.plan.task_path, self.scenario.mapping)
        self._declare_channels(self._ctx)
        self._contact = None  # the pen's /ink and /contact/force (sawyer_trace.record.ink)
        if getattr(getattr(context.scenario, "tool", None), "kind", "none") == "pen":
            from sawyer_trace.record.ink import ContactChannels

            self._contact = ContactChannels(context, self.output, self._ctx, WORLD_FRAME)
        # where the robot's joints sit in the model's qpos (a pen adds its slide): the ghost's configuration
        self._arm_qpos = np.array([int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)])
                                   for n in self._joint_names])

        self._tf_rows = RateSelector(self.output.tf_rate)
        self._state_rows = RateSelector(self.output.state_rate)
        self._trace_rows = RateSelector(self.output.trace_rate)
        self._second_rows = RateSelector(1.0)
        self._trace_keep = ArcSelector(self.output.trace_spacing)
        self._trace_strip = DecimatedStrip()  # the kept path so far, encoded, bounded in size
        self._trace_encoder = wire.LineStripUpdate("trace", WORLD_FRAME, 0.003, TRACE_COLOUR)
        self._static = self._static_transforms()
        self._per_second: tuple[list[bytes], bytes | None, dict[int, list[bytes]]] | None = None
        self._robot = scene.RobotDrawing(model, self._link_of_body)
        self._ghost = scene.RobotDrawing(model, self._link_of_body, prefix=GHOST_PREFIX, rgba=scene.GHOST_RGBA,
                                         entity_prefix="")
        # meshes make /robot megabytes: re-log it every ROBOT_PERIOD_LARGE s instead of every second
        large = len(self._robot.encode(0)) > ROBOT_LARGE_BYTES
        self._robot_rows = RateSelector(1.0 / ROBOT_PERIOD_LARGE) if large else RateSelector(1.0)
        edges = tuple((e.parent, e.child) for e in self._frames.moving)
        self._tf_encoder = wire.frame_transforms(edges)
        self._ghost_tf_encoder = wire.frame_transforms(tuple((GHOST_PREFIX + p, GHOST_PREFIX + c) for p, c in edges))
        self._joints_encoder = wire.joint_states(tuple(self._joint_names))
        self._pose_encoder = wire.pose_in_frame(WORLD_FRAME)
        # the messages at t = 0 (the URDF, the scene, the picture): a job like a chunk's, so that in place
        # they are written while MuJoCo steps the first chunks
        self._file.submit(self._record_start, robot.urdf_text, context.plan.task_path)

    def _record_start(self, urdf_text: str | None, task_path) -> None:
        model = self._model
        if urdf_text is not None:  # an MJCF robot has no URDF to show
            self._ch_description.log(json.dumps({"data": urdf_text}).encode(), 0)
            self._file.flush()  # the attachment follows the first message in the file
            self._io.writer.attach(log_time=0, create_time=0, name="robot_description.urdf",
                                media_type="application/xml", data=urdf_text.encode("utf-8"))
        self._ch_scene.log(scene.scene_update(model, task_path, 0), 0)  # the surface, the path, the reference
        if self.source_image is not None:
            self._ch_image.log(CompressedImage(timestamp=scene.timestamp(0), frame_id="source_image",
                                               data=self.source_image, format="png").encode(), 0)
        self._file.flush()
        self._flush_live(0)

    def _static_transforms(self) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
        """(parent, child, translation, quat w,x,y,z) of every constant transform."""
        frames, model = self._frames, self._model
        out = [(e.parent, e.child, t, q) for e, t, q in zip(frames.fixed, frames.fixed_translation, frames.fixed_quat)]
        # the ghost's tree: world -> reference/ROOT is the identity, its fixed joints those of the arm
        out += [(p if p == WORLD_FRAME else GHOST_PREFIX + p, GHOST_PREFIX + c, t, q) for p, c, t, q in out]
        if self.camera:
            cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, self.camera)
            body = int(model.cam_bodyid[cam])
            parent = WORLD_FRAME if body == 0 else self._link_of_body[body]
            flip = mat_to_quat(np.diag([1.0, -1.0, -1.0]))  # MuJoCo cameras look along -z; optical +z forward
            out.append((parent, optical_frame(self.camera), model.cam_pos[cam].copy(),
                        quat_multiply(model.cam_quat[cam], flip)))
        return out

    # ------------------------------------------------------------------ per chunk

    def _log_every_second(self, ns: int) -> None:
        """/tf_static and the camera's calibration at ``ns``: messages that differ only in their timestamps,
        encoded once without them (:meth:`_per_second_parts`), stamped here."""
        if self._per_second is None:
            self._per_second = self._per_second_parts()
        transforms, calibration, heads = self._per_second
        stamp = wire.timestamp_field(ns)
        if len(stamp) not in heads:  # each transform's key and length, for stamps of this length
            heads[len(stamp)] = [wire.field_head(1, len(stamp) + len(t)) for t in transforms]
        self._ch_tf_static.log(b"".join(chain.from_iterable(zip(heads[len(stamp)], repeat(stamp), transforms))), ns)
        if calibration is not None:
            self._ch_calibration.log(stamp + calibration, ns)

    def _per_second_parts(self) -> tuple[list[bytes], bytes | None, dict[int, list[bytes]]]:
        """Each constant transform (a ``FrameTransform`` of ``/tf_static``) and the camera calibration,
        encoded by foxglove-sdk without a timestamp (field 1 of both), and room for the transforms' heads."""
        transforms = [_transform(p, c, t.tolist(), q.tolist()).encode() for p, c, t, q in self._static]
        return transforms, (self._calibration().encode() if self.camera else None), {}

    def _calibration(self) -> CameraCalibration:
        """Pinhole model of the video camera, without a timestamp: f = (height / 2) / tan(fovy / 2) pixels,
        square pixels."""
        cam = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_CAMERA, self.camera)
        width, height = self.output.width, self.output.height
        f = 0.5 * height / math.tan(math.radians(float(self._model.cam_fovy[cam])) / 2)
        cx, cy = width / 2, height / 2
        return CameraCalibration(frame_id=optical_frame(self.camera), width=width, height=height,
                                 distortion_model="plumb_bob", D=[0.0] * 5,
                                 K=[f, 0, cx, 0, f, cy, 0, 0, 1], R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
                                 P=[f, 0, cx, 0, 0, f, cy, 0, 0, 0, 1, 0])

    def on_chunk(self, chunk: StateChunk) -> None:
        if self._child is not None:
            if len(chunk):
                self._child.call("on_chunk", chunk)
            return
        if self._writer is None or not len(chunk):
            return
        with self._lock:
            self._waiting.append(chunk)
        self._file.submit(self._record_chunk, chunk)
        self._chunks_held += 1
        if self._chunks_held >= self._batch:  # in place: record the chunks held so far, encoded together
            self._chunks_held = 0
            self._file.run()
        self._flush_live(to_ns(chunk.time[-1]))

    def _record_chunk(self, chunk: StateChunk) -> None:
        time = chunk.time
        rows = self._rows_of(chunk)
        # every channel fed from the state stream is fed here, each from the rows its selector picks
        for k in self._second_rows.select(time):
            self._log_every_second(to_ns(time[k]))
        for k in self._robot_rows.select(time):
            ns = to_ns(time[k])
            self._ch_robot.log(self._robot.encode(ns), ns)
            self._ch_ghost.log(self._ghost.encode(ns), ns)
        if rows.tf_ns:  # the measured arm on /tf, the ghost at q_ref on /reference/tf
            self._ch_tf.log_many(rows.tf, rows.tf_ns)
            self._ch_ghost_tf.log_many(rows.ghost_tf, rows.tf_ns)
        if rows.state_ns:
            topics = (self._ch_joints, self._ch_ee, self._ch_target, self._ch_tracking)
            self._log_rows(topics, rows.state, rows.state_ns)
        self._log_trace(chunk)
        if self._contact is not None:  # logs to its own channels: after this chunk's other messages
            self._file.flush()
            self._contact.log(chunk)
        self._io.check()

    def _flush_live(self, until: int | None) -> None:
        if self.live is not None:
            self.live.flush(until)

    def _rows_of(self, chunk: StateChunk) -> _ChunkRows:
        """The /tf, /reference/tf and state messages of ``chunk``, encoded with every chunk waiting after it."""
        if not self._ready:
            with self._lock:
                chunks, self._waiting = self._waiting, []
            self._ready.extend(self._encode(chunks))
        rows = self._ready.popleft()
        if rows.chunk is not chunk:  # pragma: no cover - the jobs run in the order the chunks came
            raise RuntimeError("run.mcap: chunks recorded out of order")
        return rows

    def _encode(self, chunks: list[StateChunk]) -> list[_ChunkRows]:
        """The high-rate messages of several chunks, in one pass: the rows each selector picks per chunk (in
        order, as chunk by chunk), one forward-kinematics pass and one encoding per channel for all of them,
        then split per chunk. Every message has the bytes it has when encoded alone."""
        tf_rows = [self._tf_rows.select(c.time) for c in chunks]
        state_rows = [self._state_rows.select(c.time) for c in chunks]

        def split(items: list, rows: list[np.ndarray]) -> list[list]:
            bounds = np.cumsum([0] + [len(r) for r in rows]).tolist()
            return [items[a:b] for a, b in zip(bounds[:-1], bounds[1:])]

        def gather(field: str, rows: list[np.ndarray]) -> np.ndarray:
            return np.concatenate([getattr(c, field)[r] for c, r in zip(chunks, rows)])

        empty = [[] for _ in chunks]
        tf = ghost_tf = tf_ns = empty
        if sum(len(r) for r in tf_rows):
            ns = _ns(gather("time", tf_rows))
            measured = np.concatenate([c.full_qpos[r] for c, r in zip(chunks, tf_rows)])
            reference = measured.copy()
            reference[:, self._arm_qpos] = gather("q_ref", tf_rows)
            values = self._transform_values(np.vstack([measured, reference]))
            tf = split(self._tf_encoder.encode(ns, values[:len(ns)]), tf_rows)
            ghost_tf = split(self._ghost_tf_encoder.encode(ns, values[len(ns):]), tf_rows)
            tf_ns = split(ns.tolist(), tf_rows)
        state, state_ns = [()] * len(chunks), empty
        if sum(len(r) for r in state_rows):
            ns = _ns(gather("time", state_rows))
            fields = {f: gather(f, state_rows) for f in ("qpos", "qvel", "torque", "ee_pos", "ee_quat", "target_pos",
                                                         "target_quat", "ref_ee_pos", "q_ref", "waypoint", "saturated")}
            payloads = [split(p, state_rows) for p in self._state_messages(ns, **fields)]
            state = list(zip(*payloads))
            state_ns = split(ns.tolist(), state_rows)
        return [_ChunkRows(c, *parts) for c, *parts in zip(chunks, tf_ns, tf, ghost_tf, state_ns, state)]

    def _transform_values(self, qpos: np.ndarray) -> np.ndarray:
        """The moving link transforms at configurations ``qpos`` ``(N, nq)`` as encoder columns ``(N, 7 E)``:
        translation x, y, z and rotation x, y, z, w of each edge."""
        translation, quat = self._frames.moving_transforms(qpos)
        return np.concatenate([translation, quat[..., [1, 2, 3, 0]]], axis=2).reshape(len(qpos), -1)

    def _state_messages(self, ns: np.ndarray, *, qpos, qvel, torque, ee_pos, ee_quat, target_pos, target_quat,
                        ref_ee_pos, q_ref, waypoint, saturated) -> tuple[list[bytes], ...]:
        """/joint_states, /ee/pose, /target/pose and /tracking of the rows given (arrays of the StateChunk fields)."""
        n = len(ns)
        joints = np.stack([qpos, qvel, torque], axis=2).reshape(n, -1)
        ee = np.hstack([ee_pos, ee_quat[:, [1, 2, 3, 0]]])
        target = np.hstack([target_pos, target_quat[:, [1, 2, 3, 0]]])
        error = ee_pos - ref_ee_pos
        tracking_columns = (np.linalg.norm(error, axis=1), np.abs(qpos - q_ref).max(axis=1),
                            np.linalg.norm(ee_pos - target_pos, axis=1), waypoint)
        sec, nsec = np.divmod(ns, NS_PER_S)
        columns = [sec.tolist(), nsec.tolist(), *error.T.tolist(), *[c.tolist() for c in tracking_columns],
                   ["true" if v else "false" for v in saturated.tolist()]]
        texts = (_ROW_SEPARATOR.join([_TRACKING_JSON] * n) % tuple(chain.from_iterable(zip(*columns))))
        tracking = [t.encode() for t in texts.split(_ROW_SEPARATOR)]
        return (self._joints_encoder.encode(ns, joints), self._pose_encoder.encode(ns, ee),
                self._pose_encoder.encode(ns, target), tracking)

    def _log_rows(self, topics: tuple[Topic, ...], payloads: tuple[list[bytes], ...], times: list[int]) -> None:
        """Row by row, one message on each of ``topics`` (payloads[i][row] on topics[i]) at ``times[row]``."""
        self._file.pending.extend(chain.from_iterable(zip(*[zip(repeat(topic.write), data, times)
                                                            for topic, data in zip(topics, payloads)])))
        for topic, data in zip(topics, payloads):
            topic.mirror(data, times)

    def _log_trace(self, chunk: StateChunk) -> None:
        strip = self._trace_strip
        kept = strip.thin(self._trace_keep.select(chunk.ee_pos))
        cursor = 0
        for k in self._trace_rows.select(chunk.time).tolist():  # every kept point up to row k, then row k
            upto = int(np.searchsorted(kept, k, side="right"))
            strip.extend(chunk.ee_pos[kept[cursor:upto]])
            cursor = upto
            ns = to_ns(chunk.time[k])
            with memoryview(strip.encoded) as so_far:  # released before the path grows again
                data = self._trace_encoder.encode(ns, so_far, wire.line_points(chunk.ee_pos[k]))
            self._ch_trace.log(data, ns)
        strip.extend(chunk.ee_pos[kept[cursor:]])

    # ------------------------------------------------------------------ events, video, end

    def on_event(self, event: SimEvent) -> None:
        if self._child is not None:
            self._child.call("on_event", event)
            return
        if self._writer is None:
            return
        self._file.submit(self._record_event, event)

    def _record_event(self, event: SimEvent) -> None:
        ns = to_ns(event.time)
        self._ch_events.log(json.dumps({"timestamp": _stamp(ns), "kind": event.kind,
                                        "detail": event.detail}).encode(), ns)

    def log_video_frame(self, time: float, data: bytes) -> None:
        """Log one H.264 access unit (Annex B) shown at simulation time ``time`` (s) on ``/camera/NAME``."""
        if self._child is not None:
            if self.camera:
                self._child.call("log_video_frame", time, data)
            return
        if self._writer is None or not self.camera:
            return
        self._file.submit(self._record_video_frame, time, data)

    def _record_video_frame(self, time: float, data: bytes) -> None:
        ns = to_ns(time)
        self._ch_video.log(CompressedVideo(timestamp=scene.timestamp(ns), frame_id=optical_frame(self.camera),
                                           data=data, format="h264").encode(), ns)

    def on_finish(self, outcome: SimOutcome) -> None:
        if self._child is not None:
            self._child.call("on_finish", outcome)
        self._outcome = outcome

    def close(self, summary: dict | None) -> list[Path]:
        """Write the metadata, finish the summary and index, move the file into place; returns ``[path]``
        (``[]`` when the run never started)."""
        if self._child is not None:
            child, self._child = self._child, None
            self._closed = True
            return child.close(summary)
        if self._closed or self._stack is None:
            self._closed = True
            return []
        self._closed = True
        stack, self._stack = self._stack, None
        writer, self._writer = self._writer, None
        try:
            self._file.drain()
            if self.live is not None and summary is not None:
                self.live.flush(None)  # what is left (a run that ends normally; not on Ctrl-C or failure)
            writer.write_metadata("scenario", {"name": str(self.scenario.name),
                                               "toml": dumps_toml(scenario_to_dict(self.scenario))})
            writer.write_metadata("versions", versions())
            if self._outcome is not None:
                o = self._outcome
                writer.write_metadata("outcome", {"ok": json.dumps(o.ok), "steps": str(o.steps),
                                                  "time": repr(float(o.time)), "reason": o.reason})
            if summary:
                writer.write_metadata("summary", flatten_summary(summary))
            self._io.close()
        except BaseException:
            with contextlib.suppress(Exception):
                self._io.close()  # the SDK's writer is never left open (see mcapio)
            stack.__exit__(*sys.exc_info())  # removes the unfinished file
            raise
        stack.close()
        return [self.path]


def annotated_source_image(model: mujoco.MjModel, task_path, mapping) -> bytes | None:
    """The input picture of an image scenario with the boundaries traced drawn on it (PNG bytes), or None.

    Nothing is read or segmented again: the picture is the texture of the model's ``image_plane``
    (the run's scene), the boundaries are the task path's reference loops mapped back to pixels
    (``mapping`` inverted). Outer boundaries in green, holes (loops inside an odd number of others)
    in orange, 1 px anti-aliased."""
    import cv2

    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "image_plane")
    reference = getattr(task_path, "reference", None)
    boundaries = getattr(reference, "boundaries", None)
    if g < 0 or not boundaries:
        return None
    texture = scene.geom_texture(model, g)
    if texture is None or texture.shape[2] != 3:
        return None
    rgb = np.flipud(texture)
    image = np.ascontiguousarray(rgb[:, :, ::-1])  # BGR for OpenCV
    axes = np.array([mapping.u_axis, mapping.v_axis], dtype=float)  # world = origin + scale * [col, row] @ axes
    to_pixels = np.linalg.pinv(axes)
    loops = [((np.asarray(b, dtype=float) - np.asarray(mapping.origin, dtype=float)) / mapping.scale) @ to_pixels
             for b in boundaries]
    contours = [loop.astype(np.float32).reshape(-1, 1, 2) for loop in loops]
    shift = 4  # sub-pixel vertices: fixed point with 4 fractional bits
    for k, loop in enumerate(loops):
        inside = sum(cv2.pointPolygonTest(c, (float(loop[0, 0]), float(loop[0, 1])), False) > 0
                     for j, c in enumerate(contours) if j != k)
        pts = np.round(loop * (1 << shift)).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(image, [pts], True, (0, 140, 255) if inside % 2 else (40, 220, 40), 1, cv2.LINE_AA, shift)
    ok, png = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("OpenCV could not encode the source image as PNG")
    return png.tobytes()
