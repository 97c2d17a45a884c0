"""The channels of ``run.mcap``: which topics, in which schemas, declared in the order of the file's records;
and :class:`Topic`, one channel logged with encoded bytes (into the file and, with a live view, mirrored)."""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from itertools import chain, repeat
from typing import Any

import foxglove
from foxglove.messages import (
    CameraCalibration,
    CompressedImage,
    CompressedVideo,
    FrameTransforms,
    JointStates,
    PoseInFrame,
    SceneUpdate,
)

from sawyer_trace._compat import channel_logger
from sawyer_trace.record.live import LiveServer
from sawyer_trace.record.mcap import schemas
from sawyer_trace.record.mcap.scheduling import JobQueue, Pending

STRING_SCHEMA = foxglove.Schema(name="std_msgs/String", encoding="jsonschema", data=json.dumps({
    "type": "object", "properties": {"data": {"type": "string"}}}).encode())
EVENT_SCHEMA = {
    "type": "object", "title": "sawyer_trace/Event",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "kind": {"type": "string", "description": "run_start, waypoint_reached, segment_start, segment_end, "
                                                  "saturation, warning or run_end"},
        "detail": {"type": "object"},
    },
}


def json_schema(schema: dict[str, Any]) -> foxglove.Schema:
    """A JSON Schema as foxglove-sdk writes one for a channel given a dict (encoding ``jsonschema``)."""
    return foxglove.Schema(name=schema.get("title", ""), encoding="jsonschema", data=json.dumps(schema).encode())


class Topic:
    """One channel of the recording, logged with pre-encoded bytes: in the file (through a
    :class:`~sawyer_trace.record.mcap.scheduling.JobQueue`) and, with a live view, mirrored to it. The file's
    channel and the thread running the jobs are the one place that hands messages to foxglove-sdk.

    ``schema`` is a foxglove-sdk message class (protobuf), a :class:`foxglove.Schema`, or a JSON Schema
    dict; ``latch`` resends the last message to a live client that subscribes later (messages logged once
    or every second)."""

    def __init__(self, topic: str, schema: Any, ctx: foxglove.Context, jobs: JobQueue,
                 live: LiveServer | None = None, *, latch: bool = False, video: bool = False):
        if isinstance(schema, dict):
            schema, encoding = json_schema(schema), "json"
        elif isinstance(schema, foxglove.Schema):
            encoding = "json" if schema.encoding == "jsonschema" else "protobuf"
        else:
            schema, encoding = schema.get_schema(), "protobuf"
        self.topic = topic
        self.channel = foxglove.Channel(topic, schema=schema, message_encoding=encoding, context=ctx)
        self.write = channel_logger(self.channel)  # write(data, ns): into the file (the jobs' thread only)
        self._mirror = live.channel(topic, schema=schema, message_encoding=encoding) if live is not None else None
        self._live = live
        self._latch = latch
        self._jobs = jobs
        self._video = video  # camera frames: merged in by log time (JobQueue.pending_video)
        self.logged = False  # a message was logged (the file has the channel: foxglove-sdk writes it then)

    def rows(self, data: Sequence[bytes], ns: Sequence[int]) -> Iterator[Pending]:
        """The one place a message is logged: marks the topic as logged (when ``data`` is not empty), hands the
        messages to the live view, if there is one, and returns the file's entries for them (the channel's
        write, the bytes, the time), for the caller to put in the job queue's list in its own order."""
        if len(data):
            self.logged = True
        if self._mirror is not None and self._live is not None:
            for d, t in zip(data, ns):
                self._live.queue(self._mirror, d, t, latch=self._latch)
        return zip(repeat(self.write), data, ns)

    def log(self, data: bytes, ns: int) -> None:
        """Log one encoded message at simulation time ``ns`` (int nanoseconds)."""
        (self._jobs.pending_video if self._video else self._jobs.pending).extend(self.rows((data,), (ns,)))

    def log_many(self, data: list[bytes], ns: list[int]) -> None:
        """Log encoded messages at their times (lists of equal length)."""
        self._jobs.pending.extend(self.rows(data, ns))


def log_interleaved(jobs: JobQueue, topics: Sequence[Topic], payloads: Sequence[list[bytes]],
                    times: list[int]) -> None:
    """Row by row, one message on each of ``topics`` (``payloads[i][row]`` on ``topics[i]``) at ``times[row]``:
    in the file, the rows' messages one instant after the other, as if logged one by one."""
    jobs.pending.extend(chain.from_iterable(zip(*[topic.rows(data, times) for topic, data in zip(topics, payloads)])))


class Channels:
    """Every channel of the file, declared
    in the order their records are written: ``/robot_description`` with a URDF (``urdf``), the camera's two
    with a ``camera``, ``/source/image`` with a ``source_image``, ``/contact/force`` and ``/ink`` with a
    ``pen`` (see the table in :mod:`sawyer_trace.record.mcap`).

    To add a channel: declare it here and feed it from the recorder's ``on_start`` (once), ``on_chunk``
    (from the state rows) or ``on_event``.
    """

    def __init__(self, ctx: foxglove.Context, jobs: JobQueue, live: LiveServer | None, *, urdf: bool,
                 camera: str | None, source_image: bool, pen: bool = False):
        def topic(name: str, schema: Any, latch: bool = False, video: bool = False) -> Topic:
            return Topic(name, schema, ctx, jobs, live, latch=latch, video=video)

        self.description = topic("/robot_description", STRING_SCHEMA, latch=True) if urdf else None
        self.tf = topic("/tf", FrameTransforms)
        self.tf_static = topic("/tf_static", FrameTransforms, latch=True)
        self.robot = topic("/robot", SceneUpdate, latch=True)
        self.ghost = topic("/reference/robot", SceneUpdate, latch=True)
        self.ghost_tf = topic("/reference/tf", FrameTransforms)
        self.scene = topic("/scene", SceneUpdate, latch=True)
        self.joints = topic("/joint_states", JointStates)
        self.ee = topic("/ee/pose", PoseInFrame)
        self.target = topic("/target/pose", PoseInFrame)
        self.tracking = topic("/tracking", schemas.schema("Tracking"))
        self.events = topic("/events", EVENT_SCHEMA)
        self.trace = topic("/trace", SceneUpdate)
        self.trace_so_far = topic("/trace/so_far", SceneUpdate, latch=True)
        self.video = topic(f"/camera/{camera}", CompressedVideo, video=True) if camera else None
        self.calibration = topic(f"/camera/{camera}/calibration", CameraCalibration, latch=True) if camera else None
        self.image = topic("/source/image", CompressedImage, latch=True) if source_image else None
        # the pen's (fed by sawyer_trace.record.mcap.contact.ContactChannels), declared after the others
        self.contact_force = topic("/contact/force", schemas.schema("ContactForce")) if pen else None
        self.ink = topic("/ink", SceneUpdate) if pen else None
        self.ink_so_far = topic("/ink/so_far", SceneUpdate, latch=True) if pen else None

    def topics(self) -> list[str]:
        """The topics of the file (those with a message: foxglove-sdk writes a channel with its first), in the
        order declared."""
        return [t.topic for t in vars(self).values() if isinstance(t, Topic) and t.logged]
