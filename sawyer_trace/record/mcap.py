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
                                                            the attachment ``robot_description.urdf``
``/tf``                        foxglove.FrameTransforms     every moving URDF joint, parent link -> child link,
                                                            at ``output.tf_rate``
``/tf_static``                 foxglove.FrameTransforms     fixed joints, ``world -> ROOT``, camera optical
                                                            frames; at t = 0 and every second
``/robot``                     foxglove.SceneUpdate         the robot's visual geoms, frame-locked to the link
                                                            frames; at t = 0 and every second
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
import sys
from pathlib import Path
from typing import Any

import foxglove
import mujoco
import numpy as np
from foxglove.channels import (
    CameraCalibrationChannel, CompressedImageChannel, CompressedVideoChannel, FrameTransformsChannel, SceneUpdateChannel,
)
from foxglove.mcap import MCAPWriteOptions
from foxglove.messages import (
    CameraCalibration, CompressedImage, CompressedVideo, FrameTransform, FrameTransforms, JointStates, PoseInFrame,
    Quaternion, SceneUpdate, Vector3,
)

from sawyer_trace import __version__
from sawyer_trace.atomic import atomic_path
from sawyer_trace.record import scene, wire
from sawyer_trace.record.mcapio import CheckedMcap
from sawyer_trace.record.tracestrip import DecimatedStrip
from sawyer_trace.record.frames import WORLD_FRAME, LinkFrames, mat_to_quat, quat_multiply
from sawyer_trace.record.sampling import ArcSelector, RateSelector, to_ns
from sawyer_trace.names import TRAIL_RGBA
from sawyer_trace.scenario import OutputConfig, dumps_toml, scenario_to_dict
from sawyer_trace.simtypes import SimContext, SimEvent, SimOutcome, SimSubscriber, StateChunk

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
        "target_distance": {"type": "number", "description": "distance from the end effector to the current waypoint (m)"},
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


#: One /tracking message (JSON); floats as repr(), the shortest text that reads back the same double.
_TRACKING_JSON = ('{"timestamp": {"sec": %d, "nsec": %d}, "error": {"x": %r, "y": %r, "z": %r}, "error_norm": %r, '
                  '"joint_error_max": %r, "target_distance": %r, "waypoint": %d, "saturated": %s}')


def _ns(time: np.ndarray) -> np.ndarray:
    """Simulation times (s) as int64 nanoseconds (rounded), as :func:`~sawyer_trace.record.sampling.to_ns`."""
    return np.round(np.asarray(time, dtype=float) * 1e9).astype(np.int64)


def _protobuf_channel(topic: str, message_class, ctx) -> foxglove.Channel:
    """A channel for pre-encoded bytes in a Foxglove protobuf schema (see :mod:`sawyer_trace.record.wire`)."""
    return foxglove.Channel(topic, schema=message_class.get_schema(), message_encoding="protobuf", context=ctx)


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _transform(ns: int, parent: str, child: str, t, q_wxyz) -> FrameTransform:
    w, x, y, z = q_wxyz
    return FrameTransform(timestamp=scene.timestamp(ns), parent_frame_id=parent, child_frame_id=child,
                          translation=Vector3(x=t[0], y=t[1], z=t[2]), rotation=Quaternion(x=x, y=y, z=z, w=w))


def optical_frame(camera: str) -> str:
    """Name of a camera's optical frame (+z forward, +y down) in ``/tf_static``."""
    return f"{camera}_optical"


class McapRecorder(SimSubscriber):
    """A simulation subscriber that writes ``run.mcap`` (see the module docstring).

    ``path`` is the file to write; ``output`` the scenario's ``[output]`` section;
    ``scenario`` the validated :class:`~sawyer_trace.scenario.Scenario` (written as
    metadata); ``source_image`` an optional ``(png_bytes)`` of the input image with
    its boundaries, for ``/source/image``. Video frames arrive through
    :meth:`log_video_frame` from a :class:`~sawyer_trace.record.video.VideoRecorder`.
    """

    def __init__(self, path: str | Path, output: OutputConfig, scenario: Any, *, source_image: bytes | None = None):
        self.path = Path(path)
        self.output = output
        self.scenario = scenario
        self.source_image = source_image
        self._stack: contextlib.ExitStack | None = None
        self._writer = None
        self._outcome: SimOutcome | None = None
        self._closed = False
        self.camera = output.camera if output.video else None

    # ------------------------------------------------------------------ start

    def on_start(self, context: SimContext) -> None:
        robot, model = context.robot, context.model
        self._model = model
        self._frames = LinkFrames(model, robot.urdf_text)
        self._joint_names = list(robot.joint_names)
        self._link_of_body = {0: self._frames.root}
        for name in self._frames.link_names:
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if body > 0:
                self._link_of_body[body] = name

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
        ctx = self._ctx
        self._ch_description = foxglove.Channel("/robot_description", schema=_STRING_SCHEMA, message_encoding="json",
                                                context=ctx)
        self._ch_tf = _protobuf_channel("/tf", FrameTransforms, ctx)
        self._ch_tf_static = FrameTransformsChannel("/tf_static", context=ctx)
        self._ch_robot = SceneUpdateChannel("/robot", context=ctx)
        self._ch_scene = SceneUpdateChannel("/scene", context=ctx)
        self._ch_joints = _protobuf_channel("/joint_states", JointStates, ctx)
        self._ch_ee = _protobuf_channel("/ee/pose", PoseInFrame, ctx)
        self._ch_target = _protobuf_channel("/target/pose", PoseInFrame, ctx)
        self._ch_tracking = foxglove.Channel("/tracking", schema=_TRACKING_SCHEMA, context=ctx)
        self._ch_events = foxglove.Channel("/events", schema=_EVENT_SCHEMA, context=ctx)
        self._ch_trace = _protobuf_channel("/trace", SceneUpdate, ctx)
        if self.camera:
            self._ch_video = CompressedVideoChannel(f"/camera/{self.camera}", context=ctx)
            self._ch_calibration = CameraCalibrationChannel(f"/camera/{self.camera}/calibration", context=ctx)
        if self.source_image is not None:
            self._ch_image = CompressedImageChannel("/source/image", context=ctx)
        self._contact = None  # the pen's /ink and /contact/force (sawyer_trace.record.ink)
        if getattr(getattr(context.scenario, "tool", None), "kind", "none") == "pen":
            from sawyer_trace.record.ink import ContactChannels

            self._contact = ContactChannels(context, self.output, ctx, WORLD_FRAME)

        self._tf_rows = RateSelector(self.output.tf_rate)
        self._state_rows = RateSelector(self.output.state_rate)
        self._trace_rows = RateSelector(self.output.trace_rate)
        self._second_rows = RateSelector(1.0)
        self._trace_keep = ArcSelector(self.output.trace_spacing)
        self._trace_strip = DecimatedStrip()  # the kept path so far, encoded, bounded in size
        self._trace_encoder = wire.LineStripUpdate("trace", WORLD_FRAME, 0.003, TRACE_COLOUR)
        self._static = self._static_transforms()
        self._robot = scene.RobotDrawing(model, self._link_of_body)
        self._tf_encoder = wire.frame_transforms(tuple((e.parent, e.child) for e in self._frames.moving))
        self._joints_encoder = wire.joint_states(tuple(self._joint_names))
        self._pose_encoder = wire.pose_in_frame(WORLD_FRAME)

        self._ch_description.log({"data": robot.urdf_text}, log_time=0)
        self._writer.attach(log_time=0, create_time=0, name="robot_description.urdf", media_type="application/xml",
                            data=robot.urdf_text.encode("utf-8"))
        entities = scene.path_entities(context.plan.task_path, 0)
        surface = scene.surface_entity(model, 0)
        if surface is not None:
            entities.insert(0, surface)
        self._ch_scene.log(SceneUpdate(entities=entities), log_time=0)
        if self.source_image is not None:
            self._ch_image.log(CompressedImage(timestamp=scene.timestamp(0), frame_id="source_image",
                                               data=self.source_image, format="png"), log_time=0)

    def _static_transforms(self) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
        """(parent, child, translation, quat w,x,y,z) of every constant transform."""
        frames, model = self._frames, self._model
        out = [(e.parent, e.child, t, q) for e, t, q in zip(frames.fixed, frames.fixed_translation, frames.fixed_quat)]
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
        self._ch_tf_static.log(FrameTransforms(transforms=[_transform(ns, p, c, t.tolist(), q.tolist())
                                                           for p, c, t, q in self._static]), log_time=ns)
        self._ch_robot.log(SceneUpdate(entities=self._robot.entities(ns)), log_time=ns)
        if self.camera:
            self._ch_calibration.log(self._calibration(ns), log_time=ns)

    def _calibration(self, ns: int) -> CameraCalibration:
        """Pinhole model of the video camera: f = (height / 2) / tan(fovy / 2) pixels, square pixels."""
        cam = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_CAMERA, self.camera)
        width, height = self.output.width, self.output.height
        f = 0.5 * height / math.tan(math.radians(float(self._model.cam_fovy[cam])) / 2)
        cx, cy = width / 2, height / 2
        return CameraCalibration(timestamp=scene.timestamp(ns), frame_id=optical_frame(self.camera), width=width,
                                 height=height, distortion_model="plumb_bob", D=[0.0] * 5,
                                 K=[f, 0, cx, 0, f, cy, 0, 0, 1], R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
                                 P=[f, 0, cx, 0, 0, f, cy, 0, 0, 0, 1, 0])

    def on_chunk(self, chunk: StateChunk) -> None:
        if self._writer is None or not len(chunk):
            return
        time = chunk.time
        for k in self._second_rows.select(time):
            self._log_every_second(to_ns(time[k]))
        self._log_tf(chunk, self._tf_rows.select(time))
        self._log_state(chunk, self._state_rows.select(time))
        self._log_trace(chunk)
        if self._contact is not None:
            self._contact.log(chunk)
        self._io.check()

    def _log_tf(self, chunk: StateChunk, rows: np.ndarray) -> None:
        if not len(rows):
            return
        translation, quat = self._frames.moving_transforms(chunk.full_qpos[rows])
        values = np.concatenate([translation, quat[..., [1, 2, 3, 0]]], axis=2).reshape(len(rows), -1)
        ns = _ns(chunk.time[rows])
        log = self._ch_tf.base.log
        for t, data in zip(ns.tolist(), self._tf_encoder.encode(ns, values)):
            log(data, t, None)

    def _log_state(self, chunk: StateChunk, rows: np.ndarray) -> None:
        if not len(rows):
            return
        ns = _ns(chunk.time[rows])
        n = len(rows)
        joints = np.stack([chunk.qpos[rows], chunk.qvel[rows], chunk.torque[rows]], axis=2).reshape(n, -1)
        ee = np.hstack([chunk.ee_pos[rows], chunk.ee_quat[rows][:, [1, 2, 3, 0]]])
        target = np.hstack([chunk.target_pos[rows], chunk.target_quat[rows][:, [1, 2, 3, 0]]])
        error = chunk.ee_pos[rows] - chunk.ref_ee_pos[rows]
        tracking = zip(error.tolist(), np.linalg.norm(error, axis=1).tolist(),
                       np.abs(chunk.qpos[rows] - chunk.q_ref[rows]).max(axis=1).tolist(),
                       np.linalg.norm(chunk.ee_pos[rows] - chunk.target_pos[rows], axis=1).tolist(),
                       chunk.waypoint[rows].tolist(), chunk.saturated[rows].tolist())
        log_joints, log_ee = self._ch_joints.base.log, self._ch_ee.base.log
        log_target, log_tracking = self._ch_target.base.log, self._ch_tracking.base.log
        for t, j, e, g, (err, norm, jerr, dist, wp, sat) in zip(
                ns.tolist(), self._joints_encoder.encode(ns, joints), self._pose_encoder.encode(ns, ee),
                self._pose_encoder.encode(ns, target), tracking):
            log_joints(j, t, None)
            log_ee(e, t, None)
            log_target(g, t, None)
            text = _TRACKING_JSON % (t // 1_000_000_000, t % 1_000_000_000, err[0], err[1], err[2], norm, jerr, dist,
                                     wp, "true" if sat else "false")
            log_tracking(text.encode(), t, None)

    def _log_trace(self, chunk: StateChunk) -> None:
        strip = self._trace_strip
        kept = strip.thin(self._trace_keep.select(chunk.ee_pos))
        cursor = 0
        for k in self._trace_rows.select(chunk.time).tolist():  # every kept point up to row k, then row k
            upto = int(np.searchsorted(kept, k, side="right"))
            strip.extend(chunk.ee_pos[kept[cursor:upto]])
            cursor = upto
            ns = to_ns(chunk.time[k])
            data = self._trace_encoder.encode(ns, bytes(strip.encoded) + wire.line_points(chunk.ee_pos[k]))
            self._ch_trace.base.log(data, ns, None)
        strip.extend(chunk.ee_pos[kept[cursor:]])

    # ------------------------------------------------------------------ events, video, end

    def on_event(self, event: SimEvent) -> None:
        if self._writer is None:
            return
        ns = to_ns(event.time)
        self._ch_events.log({"timestamp": _stamp(ns), "kind": event.kind, "detail": event.detail}, log_time=ns)

    def log_video_frame(self, time: float, data: bytes) -> None:
        """Log one H.264 access unit (Annex B) shown at simulation time ``time`` (s) on ``/camera/NAME``."""
        if self._writer is None or not self.camera:
            return
        ns = to_ns(time)
        self._ch_video.log(CompressedVideo(timestamp=scene.timestamp(ns), frame_id=optical_frame(self.camera),
                                           data=data, format="h264"), log_time=ns)

    def on_finish(self, outcome: SimOutcome) -> None:
        self._outcome = outcome

    def close(self, summary: dict | None) -> list[Path]:
        """Write the metadata, finish the summary and index, move the file into place; returns ``[path]``
        (``[]`` when the run never started)."""
        if self._closed or self._stack is None:
            self._closed = True
            return []
        self._closed = True
        stack, self._stack = self._stack, None
        writer, self._writer = self._writer, None
        try:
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


def annotated_source_image(scenario) -> bytes | None:
    """The input image of an image scenario with the boundaries it yields drawn on it (PNG bytes);
    None for other sources. Outer boundaries in green, holes in orange, 1 px anti-aliased."""
    if scenario.source.kind != "image":
        return None
    import cv2

    from sawyer_trace.paths.image import find_boundaries

    found = find_boundaries(scenario.source.image, scenario.source.segmentation)
    raw = np.fromfile(scenario.source.image, dtype=np.uint8)
    image = cv2.imdecode(raw, cv2.IMREAD_COLOR)
    if image is None:
        return None
    shift = 4  # sub-pixel vertices: fixed point with 4 fractional bits
    for outline, hole in zip(found.outlines, found.holes):
        pts = np.round(np.asarray(outline, dtype=float) * (1 << shift)).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(image, [pts], True, (0, 140, 255) if hole else (40, 220, 40), 1, cv2.LINE_AA, shift)
    ok, png = cv2.imencode(".png", image)
    return png.tobytes() if ok else None
