"""Read a ``run.mcap`` back into numpy arrays, for analysis in a notebook or a test.

>>> rec = load_recording("runs/circle/run.mcap")
>>> rec.joints.time.shape, rec.joints.position.shape      # (N,), (N, 8): rad, qpos order
>>> rec.tracking["error_norm"].max()                      # m
>>> rec.link_pose("right_l6", 10)                         # world pose at /tf sample 10

Times are simulation seconds (log time / 1e9). Quaternions are returned in
MuJoCo order w, x, y, z (the file stores Foxglove's x, y, z, w). Protobuf
channels are decoded with ``mcap-protobuf-support``, JSON channels with
:func:`json.loads`.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

from sawyer_trace.errors import UserError
from sawyer_trace.rotations import quat_multiply, quat_rotate


class JsonDecoderFactory(DecoderFactory):
    """An ``mcap`` decoder factory for channels whose message encoding is ``json``."""

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        if message_encoding != "json":
            return None
        return lambda data: json.loads(bytes(data).decode("utf-8"))


@dataclass(frozen=True)
class ChannelInfo:
    """A channel of the file: its schema name and encoding and how many messages it holds."""

    topic: str
    schema: str
    schema_encoding: str
    message_encoding: str
    count: int


@dataclass
class JointSeries:
    """``/joint_states``: ``time`` (N,) s; ``position`` rad, ``velocity`` rad/s, ``effort`` N·m, each (N, n)
    in the order of ``names`` (MuJoCo qpos order)."""

    names: tuple[str, ...]
    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass
class PoseSeries:
    """A PoseInFrame topic: ``time`` (N,) s, ``position`` (N, 3) m, ``quat`` (N, 4) w, x, y, z, in ``frame``."""

    frame: str
    time: np.ndarray
    position: np.ndarray
    quat: np.ndarray


@dataclass
class TransformSeries:
    """A FrameTransforms topic: ``edges`` (parent, child) in message order; ``time`` (N,) s,
    ``translation`` (N, E, 3) m, ``quat`` (N, E, 4) w, x, y, z of each child in its parent."""

    edges: tuple[tuple[str, str], ...]
    time: np.ndarray
    translation: np.ndarray
    quat: np.ndarray


def _empty_transforms() -> TransformSeries:
    return TransformSeries((), np.zeros(0), np.zeros((0, 0, 3)), np.zeros((0, 0, 4)))


@dataclass
class Recording:
    """Everything :func:`load_recording` read (see the attributes' classes for units)."""

    path: Path
    channels: dict[str, ChannelInfo]
    message_count: int
    start_time: float
    end_time: float
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    joints: JointSeries | None = None
    ee: PoseSeries | None = None
    target: PoseSeries | None = None
    tracking: dict[str, np.ndarray] = field(default_factory=dict)
    tf: TransformSeries = field(default_factory=_empty_transforms)
    tf_static: TransformSeries = field(default_factory=_empty_transforms)
    reference_tf: TransformSeries = field(default_factory=_empty_transforms)
    events: list[dict] = field(default_factory=list)
    trace: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    #: The pen's ink strokes, each ``(M, 3)`` (m), its /ink increments joined; the contact force series
    #: (``time``, ``force``, ``setpoint``, ``compression``, ``inking``) from /contact/force.
    ink: list[np.ndarray] = field(default_factory=list)
    #: /trace/so_far and /ink/so_far: (time s, the path so far (K, 3)) and (time, the strokes so far) per message
    trace_so_far: list[tuple[float, np.ndarray]] = field(default_factory=list)
    ink_so_far: list[tuple[float, list[np.ndarray]]] = field(default_factory=list)
    contact: dict[str, np.ndarray] = field(default_factory=dict)
    video_time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    video_frames: list[bytes] = field(default_factory=list)
    robot_description: str = ""

    @property
    def duration(self) -> float:
        """Last minus first log time (s)."""
        return self.end_time - self.start_time

    @property
    def summary(self) -> dict:
        """The summary metrics from the ``summary`` metadata record, nested again."""
        nested: dict = {}
        for dotted, text in self.metadata.get("summary", {}).items():
            keys = dotted.split(".")
            table = nested
            for key in keys[:-1]:
                table = table.setdefault(key, {})
            table[keys[-1]] = json.loads(text)
        return nested

    def link_pose(self, link: str, index: int) -> tuple[np.ndarray, np.ndarray]:
        """World pose (position m, quaternion w, x, y, z) of ``link`` at ``/tf`` sample ``index``,
        composing the transforms from ``world`` (the last ``/tf_static`` message supplies the fixed ones).
        A ``reference/LINK`` is the reference ghost's link, from ``/reference/tf`` sample ``index``."""
        parent_of: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}
        for e, (parent, child) in enumerate(self.tf_static.edges):
            parent_of[child] = (parent, self.tf_static.translation[-1, e], self.tf_static.quat[-1, e])
        series = self.reference_tf if link.startswith("reference/") else self.tf  # one tree or the other
        if len(series.time):
            for e, (parent, child) in enumerate(series.edges):
                parent_of[child] = (parent, series.translation[index, e], series.quat[index, e])
        chain = []
        frame = link
        while frame in parent_of:
            parent, t, q = parent_of[frame]
            chain.append((t, q))
            frame = parent
            if len(chain) > len(parent_of):
                raise ValueError(f"the transforms above {link!r} form a cycle")
        position, quat = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
        for t, q in reversed(chain):  # world -> ... -> link: p = p + R t, q = q ⊗ q_edge
            position = position + quat_rotate(quat, t)
            quat = quat_multiply(quat, q)
        return position, quat


def _wxyz(q) -> list[float]:
    return [q.w, q.x, q.y, q.z]


def _seconds(ns: int) -> float:
    return ns / 1e9


def read_summary(path: str | Path) -> tuple[dict[str, ChannelInfo], int, float, float]:
    """Channels with their message counts, total count, first and last log time (s), from the
    file's Statistics record (no messages decoded). A file that is not a finished MCAP is a UserError."""
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            summary = make_reader(handle).get_summary()
    except FileNotFoundError:
        raise UserError("recording not found", file=path) from None
    except IsADirectoryError:
        raise UserError("is a folder, expected an .mcap file", file=path) from None
    except Exception as error:  # the mcap reader raises assorted errors on bad input
        raise UserError(f"not a readable MCAP file ({type(error).__name__}: {error})", file=path) from None
    if summary is None or summary.statistics is None:
        raise UserError("the MCAP file has no summary section (a recording that was never closed)", file=path)
    stats = summary.statistics
    channels = {}
    for cid, channel in sorted(summary.channels.items()):
        schema = summary.schemas.get(channel.schema_id)
        channels[channel.topic] = ChannelInfo(
            topic=channel.topic, schema=schema.name if schema else "",
            schema_encoding=schema.encoding if schema else "",
            message_encoding=channel.message_encoding, count=int(stats.channel_message_counts.get(cid, 0)))
    return channels, int(stats.message_count), _seconds(stats.message_start_time), _seconds(stats.message_end_time)


def load_recording(path: str | Path, *, video: bool = False) -> Recording:
    """Read ``path`` into a :class:`Recording` (``video`` also loads every H.264 frame's bytes)."""
    path = Path(path)
    channels, count, start, end = read_summary(path)
    metadata: dict[str, dict[str, str]] = {}
    attachments: dict[str, bytes] = {}
    rows: dict[str, list] = defaultdict(list)
    wanted = {"/joint_states", "/ee/pose", "/target/pose", "/tracking", "/tf", "/tf_static", "/reference/tf",
              "/events", "/trace", "/robot_description", "/ink", "/contact/force", "/trace/so_far", "/ink/so_far"}
    camera = next((t for t in channels if t.startswith("/camera/") and not t.endswith("/calibration")), None)
    if video and camera:
        wanted.add(camera)
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[ProtobufDecoderFactory(), JsonDecoderFactory()])
        for meta in reader.iter_metadata():
            metadata[meta.name] = dict(meta.metadata)
        for attachment in reader.iter_attachments():
            attachments[attachment.name] = bytes(attachment.data)
        for _schema, channel, message, decoded in reader.iter_decoded_messages(topics=sorted(wanted & set(channels))):
            rows[channel.topic].append((_seconds(message.log_time), decoded))
    rec = Recording(path=path, channels=channels, message_count=count, start_time=start, end_time=end,
                    metadata=metadata, attachments=attachments)
    if rows["/joint_states"]:
        first = rows["/joint_states"][0][1]
        names = tuple(j.name for j in first.joints)
        arrays = {key: np.array([[getattr(j, key) for j in m.joints] for _, m in rows["/joint_states"]])
                  for key in ("position", "velocity", "effort")}
        rec.joints = JointSeries(names, np.array([t for t, _ in rows["/joint_states"]]), **arrays)
    for topic, attr in (("/ee/pose", "ee"), ("/target/pose", "target")):
        if rows[topic]:
            msgs = rows[topic]
            setattr(rec, attr, PoseSeries(
                frame=msgs[0][1].frame_id, time=np.array([t for t, _ in msgs]),
                position=np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for _, m in msgs]),
                quat=np.array([_wxyz(m.pose.orientation) for _, m in msgs])))
    if rows["/tracking"]:  # protobuf sawyer_trace.Tracking (JSON in recordings before issue 24)
        msgs = [m for _, m in rows["/tracking"]]
        get = (lambda m, k: m[k]) if isinstance(msgs[0], dict) else getattr  # noqa: E731
        rec.tracking = {"time": np.array([t for t, _ in rows["/tracking"]]),
                        "error": np.array([[get(get(m, "error"), a) for a in "xyz"] for m in msgs])}
        for key in ("error_norm", "joint_error_max", "target_distance", "waypoint", "saturated"):
            rec.tracking[key] = np.array([get(m, key) for m in msgs])
    for topic, attr in (("/tf", "tf"), ("/tf_static", "tf_static"), ("/reference/tf", "reference_tf")):
        if rows[topic]:
            msgs = rows[topic]
            edges = tuple((t.parent_frame_id, t.child_frame_id) for t in msgs[0][1].transforms)
            setattr(rec, attr, TransformSeries(
                edges=edges, time=np.array([t for t, _ in msgs]),
                translation=np.array([[[t.translation.x, t.translation.y, t.translation.z] for t in m.transforms]
                                      for _, m in msgs]),
                quat=np.array([[_wxyz(t.rotation) for t in m.transforms] for _, m in msgs])))
    rec.events = [{"time": t, "kind": m["kind"], "detail": m.get("detail", {})} for t, m in rows["/events"]]
    if rows["/trace"]:  # increments: each piece after the first starts at the previous one's end point
        pieces = [[(p.x, p.y, p.z) for e in m.entities for line in e.lines for p in line.points]
                  for _, m in rows["/trace"]]
        points = pieces[0] + [p for piece in pieces[1:] for p in piece[1:]]
        rec.trace = np.array(points, dtype=float).reshape(-1, 3)
    strokes: dict[int, list] = {}  # /ink: entities ink/STROKE/PIECE, each piece from where the last one ended
    for _t, m in rows["/ink"]:
        for e in m.entities:
            stroke, piece = (int(k) for k in e.id.split("/")[1:3])
            points = [(p.x, p.y, p.z) for line in e.lines for p in line.points]
            strokes.setdefault(stroke, []).extend(points if piece == 0 else points[1:])
    rec.ink = [np.array(strokes[k], dtype=float).reshape(-1, 3) for k in sorted(strokes)]
    def lines(message) -> list[np.ndarray]:
        return [np.array([(p.x, p.y, p.z) for line in e.lines for p in line.points], dtype=float).reshape(-1, 3)
                for e in message.entities]

    rec.trace_so_far = [(t, lines(m)[0]) for t, m in rows["/trace/so_far"]]
    rec.ink_so_far = [(t, lines(m)) for t, m in rows["/ink/so_far"]]
    if rows["/contact/force"]:
        msgs = [m for _, m in rows["/contact/force"]]
        rec.contact = {"time": np.array([t for t, _ in rows["/contact/force"]])}
        for key in ("force", "setpoint", "compression", "inking"):
            rec.contact[key] = np.array([getattr(m, key) for m in msgs])
    if rows["/robot_description"]:
        rec.robot_description = rows["/robot_description"][0][1]["data"]
    if video and camera and rows[camera]:
        rec.video_time = np.array([t for t, _ in rows[camera]])
        rec.video_frames = [bytes(m.data) for _, m in rows[camera]]
    return rec


def describe(path: str | Path) -> str:
    """A text report of a recording: duration, channels (schema, count, mean rate), metadata, summary metrics.

    Reads the summary section and the metadata records only (no message is decoded)."""
    path = Path(path)
    channels, count, start, end = read_summary(path)
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = [(a.name, a.media_type, len(a.data)) for a in reader.iter_attachments()]
    duration = end - start
    lines = [f"{path}: {count} messages, {len(channels)} channels, {duration:.3f} s of simulation time "
             f"({start:.3f} .. {end:.3f} s)"]
    scenario = metadata.get("scenario", {}).get("name")
    if scenario:
        lines.append(f"scenario: {scenario}")
    outcome = metadata.get("outcome")
    if outcome:
        state = "ok" if outcome.get("ok") == "true" else f"failed: {outcome.get('reason', '')}"
        lines.append(f"outcome: {state}, {outcome.get('steps')} steps, {float(outcome.get('time', 0)):.3f} s simulated")
    versions = metadata.get("versions")
    if versions:
        lines.append("versions: " + ", ".join(f"{k} {v}" for k, v in sorted(versions.items())))
    width = max((len(t) for t in channels), default=5)
    swidth = max((len(c.schema) for c in channels.values()), default=6)
    lines.append("")
    lines.append(f"{'topic':<{width}}  {'schema':<{swidth}}  {'encoding':<8}  {'messages':>8}  {'rate':>9}")
    for topic in sorted(channels):
        c = channels[topic]
        rate = f"{(c.count - 1) / duration:7.1f} Hz" if duration > 0 and c.count > 1 else "        -"
        lines.append(f"{topic:<{width}}  {c.schema:<{swidth}}  {c.message_encoding:<8}  {c.count:>8}  {rate}")
    for name, media, size in attachments:
        lines.append(f"attachment: {name} ({media}, {size} bytes)")
    summary = metadata.get("summary", {})
    if summary:
        lines.append("")
        lines.append("summary metrics:")
        kw = max(len(k) for k in summary)
        for key in sorted(summary):
            lines.append(f"  {key:<{kw}}  {summary[key]}")
    return "\n".join(lines)
