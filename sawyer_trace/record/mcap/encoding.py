"""Chunks of the run as ``run.mcap`` messages, encoded: the high-rate channels of several chunks in one pass
(/tf, /reference/tf, /joint_states, /ee/pose, /target/pose, /tracking), /trace as increments, the per-second
messages (/tf_static, the camera calibration: encoded once, stamped each time), events and video frames.

Every message has the bytes foxglove-sdk's encoder (or ``json.dumps``) gives it, whichever way the chunks
were grouped (see :mod:`sawyer_trace.record.wire`).
"""

from __future__ import annotations

import json
import math
import threading
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain, repeat

import mujoco
import numpy as np
from foxglove.messages import CameraCalibration, CompressedVideo, FrameTransform, Quaternion, Vector3

from sawyer_trace.names import TRAIL_RGBA
from sawyer_trace.record import scene_update, wire
from sawyer_trace.record.mcap import schemas
from sawyer_trace.record.sampling import ArcSelector, RateSelector, to_ns
from sawyer_trace.record.tf import WORLD_FRAME, LinkFrames
from sawyer_trace.rotations import mat_to_quat, quat_multiply
from sawyer_trace.scenario import OutputConfig
from sawyer_trace.sim import SimEvent, StateChunk

#: Frame (and entity id) prefix of the reference ghost: ``/reference/robot`` is drawn in ``reference/LINK``.
GHOST_PREFIX = "reference/"
#: Colour of the traced path (RGBA), the video trail's.
TRACE_COLOUR = TRAIL_RGBA

#: (parent, child, translation, quaternion w, x, y, z) of a constant transform.
StaticTransform = tuple[str, str, np.ndarray, np.ndarray]


def ns_array(time: np.ndarray) -> np.ndarray:
    """Simulation times (s) as int64 nanoseconds (rounded), as :func:`~sawyer_trace.record.sampling.to_ns`."""
    return np.round(np.asarray(time, dtype=float) * 1e9).astype(np.int64)


def stamp(ns: int) -> dict[str, int]:
    """A JSON message's ``timestamp``."""
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def transform(parent: str, child: str, t: Sequence[float], q_wxyz: Sequence[float]) -> FrameTransform:
    """A transform without a timestamp (see :func:`~sawyer_trace.record.wire.stamped`)."""
    w, x, y, z = q_wxyz
    return FrameTransform(parent_frame_id=parent, child_frame_id=child,
                          translation=Vector3(x=t[0], y=t[1], z=t[2]), rotation=Quaternion(x=x, y=y, z=z, w=w))


def optical_frame(camera: str) -> str:
    """Name of a camera's optical frame (+z forward, +y down) in ``/tf_static``."""
    return f"{camera}_optical"


def string_message(text: str) -> bytes:
    """A ``std_msgs/String`` message (JSON)."""
    return json.dumps({"data": text}).encode()


def event_message(event: SimEvent) -> tuple[bytes, int]:
    """An ``/events`` message and its log time (ns): ``json.dumps`` of ``{"timestamp", "kind", "detail"}``,
    the fixed part formatted directly (a thousand events a run on coins)."""
    ns = to_ns(event.time)
    sec, nsec = divmod(ns, 1_000_000_000)
    kind = f'"{event.kind}"' if event.kind.isidentifier() else json.dumps(event.kind)  # run_start, ...
    text = f'{{"timestamp": {{"sec": {sec}, "nsec": {nsec}}}, "kind": {kind}, ' \
           f'"detail": {json.dumps(event.detail)}}}'
    return text.encode(), ns


def video_message(camera: str, time: float, data: bytes) -> tuple[bytes, int]:
    """A ``/camera/NAME`` message (one H.264 access unit, Annex B) shown at ``time`` (s) and its log time (ns)."""
    ns = to_ns(time)
    return CompressedVideo(timestamp=scene_update.timestamp(ns), frame_id=optical_frame(camera), data=data,
                           format="h264").encode(), ns


# ------------------------------------------------------------------ the high-rate channels


@dataclass(frozen=True, eq=False)
class ChunkRows:
    """The encoded high-rate messages of one chunk: /tf at ``tf_ns``, /reference/tf at ``ghost_ns``;
    /joint_states, /ee/pose, /target/pose and /tracking (``state``, one list each) at ``state_ns`` (int ns)."""

    chunk: StateChunk
    tf_ns: list[int]
    tf: list[bytes]
    ghost_ns: list[int]
    ghost_tf: list[bytes]
    state_ns: list[int]
    state: tuple[list[bytes], ...]


class ChunkEncoder:
    """The high-rate messages of the run's chunks, in order: :meth:`add` each chunk as it arrives (on the
    loop's thread), :meth:`rows_of` it when it is recorded (on whichever thread records); the chunks waiting
    by then are encoded together, in one forward-kinematics pass and one encoding per channel.

    ``frames`` poses the robot's links, ``arm_qpos`` are the robot's joints in the model's ``qpos`` (a pen adds
    its slide: the ghost's configuration); rates from ``output``.
    """

    def __init__(self, frames: LinkFrames, arm_qpos: np.ndarray, joint_names: Sequence[str], output: OutputConfig):
        self._frames = frames
        self._arm_qpos = arm_qpos
        self._tf_rows = RateSelector(output.tf_rate)
        self._ghost_rows = RateSelector(output.tf_rate if output.reference_rate is None else output.reference_rate)
        self._state_rows = RateSelector(output.state_rate)
        edges = tuple((e.parent, e.child) for e in frames.moving)
        self._tf_encoder = wire.frame_transforms(edges)
        self._ghost_tf_encoder = wire.frame_transforms(tuple((GHOST_PREFIX + p, GHOST_PREFIX + c) for p, c in edges))
        self._joints_encoder = wire.joint_states(tuple(joint_names))
        self._pose_encoder = wire.pose_in_frame(WORLD_FRAME)
        self._tracking_encoder = schemas.encoder("Tracking")
        self._lock = threading.Lock()  # guards _waiting (filled by the loop, taken by whoever records)
        self._waiting: list[StateChunk] = []  # chunks whose messages are not encoded yet
        self._ready: deque[ChunkRows] = deque()  # encoded, not yet taken

    def add(self, chunk: StateChunk) -> None:
        """A chunk of the run, in order (before its job is submitted)."""
        with self._lock:
            self._waiting.append(chunk)

    def rows_of(self, chunk: StateChunk) -> ChunkRows:
        """The messages of ``chunk`` (the oldest one added and not yet taken), encoded with every chunk
        waiting after it."""
        if not self._ready:
            with self._lock:
                chunks, self._waiting = self._waiting, []
            self._ready.extend(self._encode(chunks))
        rows = self._ready.popleft()
        if rows.chunk is not chunk:  # pragma: no cover - the jobs run in the order the chunks came
            raise RuntimeError("run.mcap: chunks recorded out of order")
        return rows

    def _encode(self, chunks: list[StateChunk]) -> list[ChunkRows]:
        """The high-rate messages of several chunks, in one pass: the rows each selector picks per chunk (in
        order, as chunk by chunk), one forward-kinematics pass and one encoding per channel for all of them,
        then split per chunk. Every message has the bytes it has when encoded alone."""
        tf_rows = [self._tf_rows.select(c.time) for c in chunks]
        ghost_rows = [self._ghost_rows.select(c.time) for c in chunks]
        state_rows = [self._state_rows.select(c.time) for c in chunks]

        def split(items: list, rows: list[np.ndarray]) -> list[list]:
            bounds = np.cumsum([0] + [len(r) for r in rows]).tolist()
            return [items[a:b] for a, b in zip(bounds[:-1], bounds[1:])]

        def gather(field: str, rows: list[np.ndarray]) -> np.ndarray:
            return np.concatenate([getattr(c, field)[r] for c, r in zip(chunks, rows)])

        empty: list[list] = [[] for _ in chunks]
        tf = ghost_tf = tf_ns = ghost_ns = empty
        n_tf, n_ghost = sum(len(r) for r in tf_rows), sum(len(r) for r in ghost_rows)
        if n_tf + n_ghost:  # one forward-kinematics pass: the measured rows, then the ghost's
            measured = np.concatenate([c.full_qpos[r] for c, r in zip(chunks, tf_rows)])
            reference = np.concatenate([c.full_qpos[r] for c, r in zip(chunks, ghost_rows)])
            reference[:, self._arm_qpos] = gather("q_ref", ghost_rows)
            values = self._transform_values(np.vstack([measured, reference]))
            ns = ns_array(gather("time", tf_rows))
            stamps = wire.Stamps(ns)
            tf = split(self._tf_encoder.encode(stamps, values[:n_tf]), tf_rows)
            tf_ns = split(ns.tolist(), tf_rows)
            same = n_ghost == n_tf and all(np.array_equal(a, b) for a, b in zip(tf_rows, ghost_rows))
            if not same:  # the ghost at a rate of its own
                ns = ns_array(gather("time", ghost_rows))
                stamps = wire.Stamps(ns)
            ghost_tf = split(self._ghost_tf_encoder.encode(stamps, values[n_tf:]), ghost_rows)
            ghost_ns = tf_ns if same else split(ns.tolist(), ghost_rows)
        state: list[tuple[list[bytes], ...]] = [()] * len(chunks)
        state_ns = empty
        if sum(len(r) for r in state_rows):
            ns = ns_array(gather("time", state_rows))
            fields = {f: gather(f, state_rows) for f in ("qpos", "qvel", "torque", "ee_pos", "ee_quat", "target_pos",
                                                         "target_quat", "ref_ee_pos", "q_ref", "waypoint", "saturated")}
            payloads = [split(p, state_rows) for p in self._state_messages(ns, **fields)]
            state = list(zip(*payloads))
            state_ns = split(ns.tolist(), state_rows)
        return [ChunkRows(c, *parts) for c, *parts in zip(chunks, tf_ns, tf, ghost_ns, ghost_tf, state_ns, state)]

    def _transform_values(self, qpos: np.ndarray) -> np.ndarray:
        """The moving link transforms at configurations ``qpos`` ``(N, nq)`` as encoder columns ``(N, 7 E)``:
        translation x, y, z and rotation x, y, z, w of each edge."""
        translation, quat = self._frames.moving_transforms(qpos)
        return np.concatenate([translation, quat[..., [1, 2, 3, 0]]], axis=2).reshape(len(qpos), -1)

    def _state_messages(self, ns: np.ndarray, *, qpos: np.ndarray, qvel: np.ndarray, torque: np.ndarray,
                        ee_pos: np.ndarray, ee_quat: np.ndarray, target_pos: np.ndarray, target_quat: np.ndarray,
                        ref_ee_pos: np.ndarray, q_ref: np.ndarray, waypoint: np.ndarray,
                        saturated: np.ndarray) -> tuple[list[bytes], ...]:
        """/joint_states, /ee/pose, /target/pose and /tracking of the rows given (arrays of the StateChunk fields)."""
        n = len(ns)
        joints = np.stack([qpos, qvel, torque], axis=2).reshape(n, -1)
        ee = np.hstack([ee_pos, ee_quat[:, [1, 2, 3, 0]]])
        target = np.hstack([target_pos, target_quat[:, [1, 2, 3, 0]]])
        error = ee_pos - ref_ee_pos
        tracking = np.column_stack([error, np.linalg.norm(error, axis=1), np.abs(qpos - q_ref).max(axis=1),
                                    np.linalg.norm(ee_pos - target_pos, axis=1), schemas.int_column(waypoint),
                                    schemas.int_column(saturated)])
        stamps = wire.Stamps(ns)  # the four channels' rows share their times
        return (self._joints_encoder.encode(stamps, joints), self._pose_encoder.encode(stamps, ee),
                self._pose_encoder.encode(stamps, target), self._tracking_encoder.encode(stamps, tracking))


#: Width of the /trace line on screen (pixels, whatever the zoom).
TRACE_WIDTH_PX = 3.0  # between the reference outlines (1.5 px) and the ink (6 px): see INK_WIDTH_PX


class TraceLine:
    """``/trace``: the end-effector path as increments, a message at ``output.trace_rate``, each one
    line-strip entity ``trace/N`` (N = 0, 1, ...) that persists (no lifetime): the points kept since the
    previous message (``output.trace_spacing`` apart) between the previous message's end point and the end
    effector's current one, so the pieces join into one line. A message carries only what is new: its
    size depends on the interval, not on the path so far. Drawn :data:`TRACE_WIDTH_PX` pixels wide in
    :data:`TRACE_COLOUR`.

    Every ``output.snapshot_period`` s, :meth:`messages` also gives a ``/trace/so_far`` message: one entity
    ``trace/so_far`` (each replaces the last) holding the pieces so far joined, the point where they meet
    once; :meth:`last` gives one more at the end. A viewer that seeks shows only the last message of a topic
    before the new time: with it the path is there again, up to the snapshot."""

    def __init__(self, output: OutputConfig):
        self._rows = RateSelector(output.trace_rate)
        self._keep = ArcSelector(output.trace_spacing)
        self._encoder = wire.LineStripUpdate(WORLD_FRAME, TRACE_WIDTH_PX, TRACE_COLOUR, scale_invariant=True)
        self._snapshots = RateSelector(1.0 / output.snapshot_period) if output.snapshot_period > 0 else None
        self._piece = 0
        self._last: bytes = b""  # the previous piece's end point, encoded (the next piece starts there)
        self._held = b""  # the points kept since the last message, encoded
        self._joined = bytearray()  # every piece's points but the point it starts from (the last one's end)
        self._snapshot_due = False  # pieces were sent since the last snapshot

    def messages(self, chunk: StateChunk) -> tuple[list[tuple[bytes, int]], list[tuple[bytes, int]]]:
        """The ``/trace`` messages of ``chunk`` and their log times (ns), and the ``/trace/so_far`` ones.
        The chunk's kept points and the messages' end points are encoded in two passes (each point's bytes
        are the same however many are encoded together), then cut per message."""
        kept = self._keep.select(chunk.ee_pos)
        rows = self._rows.select(chunk.time)
        size = wire.POINT_BYTES
        points = wire.line_points(chunk.ee_pos[kept])
        ends = wire.line_points(chunk.ee_pos[rows])
        snapshot = np.zeros(len(rows), dtype=bool)
        if self._snapshots is not None:  # with the first message on or after each multiple of the period
            snapshot[self._snapshots.select(chunk.time[rows])] = True
        # message m takes the kept points before its row (the ones before row k, not k itself)
        upto = np.searchsorted(kept, rows, side="left").tolist()
        after = np.searchsorted(kept, rows, side="right").tolist()
        cursor = 0
        out, so_far = [], []
        for m, k in enumerate(rows.tolist()):
            new = points[size * cursor:size * upto[m]]
            if self._held:
                new, self._held = self._held + new, b""
            end = ends[size * m:size * (m + 1)]
            ns = to_ns(chunk.time[k])
            out.append((self._encoder.encode(ns, f"trace/{self._piece}", self._last, new, end), ns))
            self._joined += new
            self._joined += end
            if snapshot[m]:
                so_far.append((self._encoder.encode(ns, "trace/so_far", memoryview(self._joined)), ns))
            self._piece += 1
            self._last = end
            cursor = after[m]
        self._held += points[size * cursor:]
        if len(rows):  # a chunk without a message leaves it as it was
            self._snapshot_due = not snapshot[-1]
        return out, so_far

    def last(self, ns: int) -> list[tuple[bytes, int]]:
        """At the end of the run (``ns``, the last row's time): a last ``/trace/so_far`` message, the pieces
        sent, joined (none when the last message was a snapshot, or with snapshots off)."""
        if self._snapshots is None or not self._snapshot_due:
            return []
        self._snapshot_due = False
        return [(self._encoder.encode(ns, "trace/so_far", memoryview(self._joined)), ns)]


# ------------------------------------------------------------------ every second


def static_transforms(frames: LinkFrames, model: mujoco.MjModel, link_of_body: dict[int, str],
                      camera: str | None) -> list[StaticTransform]:
    """Every constant transform of ``/tf_static``: the robot's fixed joints (``world -> ROOT`` first), the
    ghost's tree (``world -> reference/ROOT`` the identity, its fixed joints those of the arm), and the optical
    frame of ``camera``."""
    out = [(e.parent, e.child, t, q) for e, t, q in zip(frames.fixed, frames.fixed_translation, frames.fixed_quat)]
    out += [(p if p == WORLD_FRAME else GHOST_PREFIX + p, GHOST_PREFIX + c, t, q) for p, c, t, q in out]
    if camera:
        cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        body = int(model.cam_bodyid[cam])
        parent = WORLD_FRAME if body == 0 else link_of_body[body]
        flip = mat_to_quat(np.diag([1.0, -1.0, -1.0]))  # MuJoCo cameras look along -z; optical +z forward
        out.append((parent, optical_frame(camera), model.cam_pos[cam].copy(), quat_multiply(model.cam_quat[cam], flip)))
    return out


def camera_calibration(model: mujoco.MjModel, camera: str, width: int, height: int) -> CameraCalibration:
    """Pinhole model of ``camera`` rendering ``width`` x ``height``, without a timestamp: f = (height / 2) /
    tan(fovy / 2) pixels, square pixels."""
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    f = 0.5 * height / math.tan(math.radians(float(model.cam_fovy[cam])) / 2)
    cx, cy = width / 2, height / 2
    return CameraCalibration(frame_id=optical_frame(camera), width=width, height=height,
                             distortion_model="plumb_bob", D=[0.0] * 5,
                             K=[f, 0, cx, 0, f, cy, 0, 0, 1], R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
                             P=[f, 0, cx, 0, 0, f, cy, 0, 0, 0, 1, 0])


class PerSecond:
    """``/tf_static`` and the camera's calibration: messages that differ only in their timestamps, encoded
    once without them (by foxglove-sdk; the timestamp is field 1 of both) and stamped at each time asked."""

    def __init__(self, static: list[StaticTransform], calibration: CameraCalibration | None):
        self._transforms = [transform(p, c, t.tolist(), q.tolist()).encode() for p, c, t, q in static]
        self._calibration = calibration.encode() if calibration is not None else None
        self._heads: dict[int, list[bytes]] = {}  # each transform's key and length, by the stamp's length

    def messages(self, ns: int) -> tuple[bytes, bytes | None]:
        """The ``/tf_static`` message at ``ns`` and the calibration's (None without a camera)."""
        stamp_bytes = wire.timestamp_field(ns)
        heads = self._heads.get(len(stamp_bytes))
        if heads is None:
            heads = self._heads[len(stamp_bytes)] = [wire.field_head(1, len(stamp_bytes) + len(t))
                                                     for t in self._transforms]
        tf_static = b"".join(chain.from_iterable(zip(heads, repeat(stamp_bytes), self._transforms)))
        return tf_static, (stamp_bytes + self._calibration if self._calibration is not None else None)
