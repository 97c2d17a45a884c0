"""Protobuf wire encoding of Foxglove messages with a fixed layout, many rows at once (numpy).

The high-rate channels of a recording (``/tf``, ``/joint_states``, the poses)
carry the same message shape in every row: the same frame names, the same
number of joints, only numbers change. Building foxglove-sdk message objects
costs about 1.7 µs per nested object in Python, more than the simulation step
itself; here a message is instead compiled once into a byte layout and the
rows of a whole chunk are filled in by numpy:

* every double is written explicitly (wire type 1, 8 bytes little-endian), so a
  message's length depends only on its layout; proto3 readers accept fields
  that carry their default value;
* the one variable-width part, the ``google.protobuf.Timestamp`` varints, is
  grouped by width: rows whose ``sec`` and ``nsec`` varints have the same widths
  share a compiled layout.

The encodings decode to exactly the values given (doubles are stored bit for
bit); ``tests/test_record_mcap.py`` decodes them with the protobuf runtime and
compares against foxglove-sdk's own encoder.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from sawyer_trace.record.sampling import NS_PER_S

WIRE_VARINT, WIRE_I64, WIRE_LEN = 0, 1, 2


def varint(value: int) -> bytes:
    """Base-128 varint of a non-negative integer."""
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def key(field_number: int, wire_type: int) -> bytes:
    """A field's key: ``varint(field_number << 3 | wire_type)``."""
    return varint(field_number << 3 | wire_type)


#: 128, 128², ...: a value at or above the k-th limit needs more than k + 1 varint bytes.
_VARINT_LIMITS = np.array([1 << (7 * n) for n in range(1, 10)], dtype=np.uint64)


def varint_width(values: np.ndarray) -> np.ndarray:
    """Bytes each non-negative integer takes as a varint (1 for 0)."""
    return np.searchsorted(_VARINT_LIMITS, np.asarray(values, dtype=np.uint64), side="right") + 1


def varint_columns(values: np.ndarray, width: int) -> np.ndarray:
    """``(N, width)`` uint8: the varints of ``values``, all of exactly ``width`` bytes."""
    values = np.asarray(values, dtype=np.uint64)
    shifts = np.arange(width, dtype=np.uint64) * np.uint64(7)
    groups = ((values[:, None] >> shifts) & np.uint64(0x7F)).astype(np.uint8)
    groups[:, :-1] |= 0x80
    return groups


@dataclass(frozen=True)
class Column:
    """A per-row slot of ``size`` bytes, filled from input column ``index``."""

    index: int
    size: int


Part = bytes | Column


def length(parts: Sequence[Part]) -> int:
    return sum(len(p) if isinstance(p, bytes) else p.size for p in parts)


def nested(field_number: int, parts: Sequence[Part]) -> list[Part]:
    """A length-delimited sub-message (or string) field wrapping ``parts``."""
    return [key(field_number, WIRE_LEN) + varint(length(parts)), *parts]


def string(field_number: int, text: str) -> list[Part]:
    return nested(field_number, [text.encode("utf-8")])


def double(field_number: int, index: int) -> list[Part]:
    """A double field whose value comes from input column ``index``."""
    return [key(field_number, WIRE_I64), Column(index, 8)]


def timestamp(field_number: int, sec_width: int, nsec_width: int) -> list[Part]:
    """A ``google.protobuf.Timestamp`` field from the varint columns ``-1`` (sec) and ``-2`` (nsec)."""
    return nested(field_number, [key(1, WIRE_VARINT), Column(-1, sec_width),
                                 key(2, WIRE_VARINT), Column(-2, nsec_width)])


class Layout:
    """A compiled message: constant bytes, and the bytes of each row's slots gathered in one
    numpy indexing operation from a source row ``[doubles (8 C bytes) | sec varint | nsec varint]``."""

    def __init__(self, parts: Sequence[Part], n_columns: int, sec_width: int):
        self.size = length(parts)
        self.const = np.zeros(self.size, dtype=np.uint8)
        positions, sources = [], []
        offset = 0
        for part in parts:
            if isinstance(part, bytes):
                self.const[offset:offset + len(part)] = np.frombuffer(part, dtype=np.uint8)
                offset += len(part)
                continue
            if part.index >= 0:
                start = 8 * part.index
            else:
                start = 8 * n_columns + (0 if part.index == -1 else sec_width)
            positions.append(np.arange(offset, offset + part.size))
            sources.append(np.arange(start, start + part.size))
            offset += part.size
        self.positions = np.concatenate(positions).astype(np.intp) if positions else np.zeros(0, np.intp)
        self.sources = np.concatenate(sources).astype(np.intp) if sources else np.zeros(0, np.intp)

    def encode(self, source: np.ndarray) -> np.ndarray:
        """``(N, size)`` uint8 rows from the ``(N, S)`` uint8 source rows."""
        out = np.empty((len(source), self.size), dtype=np.uint8)
        out[:] = self.const
        out[:, self.positions] = source[:, self.sources]
        return out


class MessageEncoder:
    """Encodes one message shape for many rows: ``build(sec_width, nsec_width)`` returns the parts
    of the message; :meth:`encode` groups the rows by timestamp width and returns one ``bytes`` a row."""

    def __init__(self, build, n_columns: int):
        self.n_columns = n_columns
        self._build = build
        self._layouts: dict[tuple[int, int], Layout] = {}

    def _layout(self, sec_width: int, nsec_width: int) -> Layout:
        widths = (sec_width, nsec_width)
        if widths not in self._layouts:
            self._layouts[widths] = Layout(self._build(*widths), self.n_columns, sec_width)
        return self._layouts[widths]

    def encode(self, ns: np.ndarray | Stamps, values: np.ndarray) -> list[bytes]:
        """``ns`` (N,) int64 timestamps (or their :class:`Stamps`, shared by channels logged at the same
        times); ``values`` (N, C) float64: input column ``c`` of every row. Rows with the same timestamp
        widths are encoded together; with several widths (rows crossing a second, or 0.268 s, where the
        nanoseconds' varint grows) the groups are laid out in one padded buffer in row order."""
        stamps = ns if isinstance(ns, Stamps) else Stamps(ns)
        n = stamps.count
        values = np.ascontiguousarray(values, dtype="<f8").reshape(n, self.n_columns)
        value_bytes = values.view(np.uint8)
        if not stamps.groups:
            return []
        if len(stamps.groups) == 1:  # every row has the same timestamp widths
            (a, b), _ = stamps.groups[0]
            layout = self._layout(a, b)
            data = layout.encode(np.hstack([value_bytes, *stamps.varints(a, b, None)])).tobytes()
            size = layout.size
            return [data[i:i + size] for i in range(0, len(data), size)]
        sizes = np.zeros(n, dtype=np.intp)
        layouts = [self._layout(a, b) for (a, b), _ in stamps.groups]
        width = max(layout.size for layout in layouts)
        padded = np.empty((n, width), dtype=np.uint8)  # each row's message, then padding
        for ((a, b), rows), layout in zip(stamps.groups, layouts):
            padded[rows, :layout.size] = layout.encode(np.hstack([value_bytes[rows], *stamps.varints(a, b, rows)]))
            sizes[rows] = layout.size
        data = padded.tobytes()
        starts = range(0, width * n, width)
        return [data[a:a + size] for a, size in zip(starts, sizes.tolist())]


class Stamps:
    """The ``google.protobuf.Timestamp`` varints of rows at ``ns`` (int64 ns), grouped by their widths:
    computed once for every channel logged at the same times."""

    def __init__(self, ns: np.ndarray):
        ns = np.asarray(ns, dtype=np.int64)
        self.count = len(ns)
        self.sec, self.nsec = ns // NS_PER_S, ns % NS_PER_S
        sec_width, nsec_width = varint_width(self.sec), varint_width(self.nsec)
        codes = sec_width * 16 + nsec_width  # one code per (sec, nsec) width pair (each at most 10)
        groups = np.unique(codes).tolist()
        #: ((sec width, nsec width), rows or None for all rows) per group
        self.groups: list[tuple[tuple[int, int], np.ndarray | None]] = [
            (divmod(code, 16), None if len(groups) == 1 else np.flatnonzero(codes == code)) for code in groups]
        self._varints: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def varints(self, a: int, b: int, rows: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """The sec and nsec varint columns (``a`` and ``b`` bytes) of the group's ``rows``."""
        if (a, b) not in self._varints:
            sec, nsec = (self.sec, self.nsec) if rows is None else (self.sec[rows], self.nsec[rows])
            self._varints[a, b] = varint_columns(sec, a), varint_columns(nsec, b)
        return self._varints[a, b]


# ----------------------------------------------------------------------------- Foxglove message shapes


@lru_cache(maxsize=32)
def frame_transforms(edges: tuple[tuple[str, str], ...]) -> MessageEncoder:
    """``foxglove.FrameTransforms`` with one transform per ``(parent, child)`` edge, all at the row's time.

    Input columns: for edge ``e``, ``7 e + 0..2`` translation x, y, z (m), ``7 e + 3..6`` rotation
    x, y, z, w (Foxglove's order)."""
    def build(a: int, b: int) -> list[Part]:
        parts: list[Part] = []
        for e, (parent, child) in enumerate(edges):
            c = 7 * e
            translation = double(1, c) + double(2, c + 1) + double(3, c + 2)
            rotation = double(1, c + 3) + double(2, c + 4) + double(3, c + 5) + double(4, c + 6)
            parts += nested(1, timestamp(1, a, b) + string(2, parent) + string(3, child)
                            + nested(4, translation) + nested(5, rotation))
        return parts
    return MessageEncoder(build, 7 * len(edges))


@lru_cache(maxsize=32)
def joint_states(names: tuple[str, ...]) -> MessageEncoder:
    """``foxglove.JointStates``; input columns ``3 j + 0, 1, 2``: position, velocity, effort of joint ``j``."""
    def build(a: int, b: int) -> list[Part]:
        parts: list[Part] = timestamp(1, a, b)
        for j, name in enumerate(names):
            parts += nested(2, string(1, name) + double(2, 3 * j) + double(3, 3 * j + 1) + double(5, 3 * j + 2))
        return parts
    return MessageEncoder(build, 3 * len(names))


@lru_cache(maxsize=32)
def pose_in_frame(frame_id: str) -> MessageEncoder:
    """``foxglove.PoseInFrame``; input columns 0..2 position x, y, z (m), 3..6 orientation x, y, z, w."""
    def build(a: int, b: int) -> list[Part]:
        position = double(1, 0) + double(2, 1) + double(3, 2)
        orientation = double(1, 3) + double(2, 4) + double(3, 5) + double(4, 6)
        return timestamp(1, a, b) + string(2, frame_id) + nested(3, nested(1, position) + nested(2, orientation))
    return MessageEncoder(build, 7)


_POINT3 = Layout(nested(5, double(1, 0) + double(2, 1) + double(3, 2)), 3, 0)  # LinePrimitive.points entry
#: Bytes of one point of :func:`line_points` (every point has the same length: its doubles are written in full).
POINT_BYTES = _POINT3.size


def line_points(points: np.ndarray) -> bytes:
    """``(K, 3)`` points (m) as the repeated ``points`` field (5) of a ``foxglove.LinePrimitive``."""
    points = np.ascontiguousarray(points, dtype="<f8").reshape(-1, 3)
    return _POINT3.encode(points.view(np.uint8)).tobytes() if len(points) else b""


_TRIANGLE_POINT = Layout(nested(2, double(1, 0) + double(2, 1) + double(3, 2)), 3, 0)  # TriangleListPrimitive.points


def triangle_list(pose: bytes, vertices: np.ndarray, faces: np.ndarray, colour: bytes) -> bytes:
    """A ``foxglove.TriangleListPrimitive``: ``pose`` and ``colour`` encoded ``Pose`` and ``Color`` messages,
    ``vertices`` ``(V, 3)`` (m) and ``faces`` ``(F, 3)`` vertex indices (the field order of foxglove-sdk's encoder)."""
    points = np.ascontiguousarray(vertices, dtype="<f8").reshape(-1, 3)
    indices = np.ascontiguousarray(faces, dtype="<u4").reshape(-1).tobytes()  # packed fixed32
    out = key(1, WIRE_LEN) + varint(len(pose)) + pose
    if len(points):
        out += _TRIANGLE_POINT.encode(points.view(np.uint8)).tobytes()
    out += key(3, WIRE_LEN) + varint(len(colour)) + colour
    if indices:
        out += key(5, WIRE_LEN) + varint(len(indices)) + indices
    return out


def _double_bytes(field_number: int, value: float) -> bytes:
    return key(field_number, WIRE_I64) + np.array([value], dtype="<f8").tobytes()


class LineStripUpdate:
    """A ``foxglove.SceneUpdate`` of one entity in ``frame_id`` holding one line strip, ``thickness`` wide
    (pixels when ``scale_invariant``, else metres), in ``rgba``: the entity id and the points (pre-encoded
    with :func:`line_points`) change from message to message."""

    def __init__(self, frame_id: str, thickness: float, rgba, *, scale_invariant: bool = False):
        colour = b"".join(_double_bytes(i + 1, float(c)) for i, c in enumerate(rgba))
        # LinePrimitive: type LINE_STRIP is the default (0); thickness (3); scale_invariant (4); points (5)
        # come first; color (6)
        flag = key(4, WIRE_VARINT) + b"\x01" if scale_invariant else b""
        self._line_tail = (_double_bytes(3, float(thickness)) + flag + key(6, WIRE_LEN) + varint(len(colour))
                           + colour)
        self._frame = b"".join(p for p in string(2, frame_id) if isinstance(p, bytes))

    def encode(self, ns: int, entity_id: str, *points) -> bytes:
        """The SceneUpdate at time ``ns`` drawing entity ``entity_id`` through ``points``: one or more pieces
        (bytes, bytearray or memoryview of :func:`line_points`), joined in one copy."""
        sec, nsec = divmod(int(ns), NS_PER_S)
        stamp = key(1, WIRE_VARINT) + varint(sec) + key(2, WIRE_VARINT) + varint(nsec)
        name = entity_id.encode()
        line_size = sum(len(p) for p in points) + len(self._line_tail)
        head = (key(1, WIRE_LEN) + varint(len(stamp)) + stamp + self._frame + key(3, WIRE_LEN) + varint(len(name))
                + name + key(11, WIRE_LEN) + varint(line_size))
        return b"".join([key(2, WIRE_LEN), varint(len(head) + line_size), head, *points, self._line_tail])


# ----------------------------------------------------------------------------- proto3 encodings (defaults left out)
#
# The functions below reproduce foxglove-sdk's own encoder (prost) byte for byte, for messages built once
# (the t = 0 scene): a scalar equal to its default (0.0, -0.0 included) is left out, a NaN is written with
# its bits, a repeated numeric field is packed and left out when empty, fields go in field-number order.


def field_head(field_number: int, size: int) -> bytes:
    """The key and the length of a length-delimited field of ``size`` bytes (what goes before them)."""
    return key(field_number, WIRE_LEN) + varint(size)


def length_delimited(field_number: int, payload) -> bytes:
    """A length-delimited field (a sub-message, a string, a packed array) holding ``payload``."""
    return b"".join((field_head(field_number, len(payload)), payload))


def packed_fixed32(values) -> memoryview:
    """The payload of a ``repeated fixed32`` field (packed: the values' 4 bytes each, little-endian),
    without a copy where ``values`` is a contiguous ``<u4`` array already."""
    return np.ascontiguousarray(values, dtype="<u4").reshape(-1).data.cast("B")


#: The keys of double fields 1..14 (one byte each).
_DOUBLE_KEYS = np.array([key(j, WIRE_I64)[0] for j in range(1, 15)], dtype=np.uint8)


def double_messages(field_number: int, values: np.ndarray) -> memoryview:
    """A repeated sub-message field, one element per row of ``values`` ``(N, K)``: a message whose fields
    1..K are the row's doubles (``foxglove.Point3`` with K = 3, ``foxglove.Color`` with K = 4), each left
    out where it equals 0.0 or -0.0 (proto3); an all-zero row is an empty element. Every element is laid
    out in full in one ``(N, bytes)`` array; where some value is zero, the bytes of those fields are
    then dropped by one boolean mask. Returned as a view of that array (``bytes()`` of it, or hand it to
    ``b"".join`` with the other parts of a message: the recording's large messages are copied once)."""
    values = np.ascontiguousarray(values, dtype="<f8")
    n, k = values.shape
    if k > 14:  # one-byte keys, and an element under 128 bytes so that its length is one byte
        raise ValueError(f"double_messages takes at most 14 fields, got {k}")
    if n == 0:
        return memoryview(b"")
    head = np.frombuffer(key(field_number, WIRE_LEN), dtype=np.uint8)
    start = len(head) + 1  # the fields follow the element's key and its one-byte length
    present = values != 0.0  # False for 0.0 and -0.0, True for NaN
    width = start + 9 * k
    data = np.empty((n, width), dtype=np.uint8)
    data[:, :len(head)] = head
    data[:, start:width:9] = _DOUBLE_KEYS[:k]  # each field: its key, then its 8 bytes (unaligned)
    np.ndarray((n, k), dtype="<f8", buffer=data, offset=start + 1, strides=(width, 9))[...] = values
    if present.all():
        data[:, len(head)] = 9 * k
        return data.reshape(-1).data
    count = present[:, 0].astype(np.uint8)  # column by column: numpy's sum along a short axis is slow
    for j in range(1, k):
        count += present[:, j]
    data[:, len(head)] = 9 * count
    row, column = np.nonzero(~present)
    keep = np.ones(data.size, dtype=bool)
    keep[((row * width + start + 9 * column)[:, None] + np.arange(9)).ravel()] = False
    return data.reshape(-1)[keep].data


def timestamp_field(ns: int) -> bytes:
    """Field 1 holding a ``google.protobuf.Timestamp`` of ``ns`` (integer nanoseconds, >= 0), as foxglove-sdk
    writes a message's timestamp: seconds (1) and nanos (2) left out where zero, the field itself always
    there."""
    sec, nsec = divmod(int(ns), NS_PER_S)
    stamp = (key(1, WIRE_VARINT) + varint(sec) if sec else b"") + (key(2, WIRE_VARINT) + varint(nsec) if nsec else b"")
    return field_head(1, len(stamp)) + stamp


def stamped(ns: int, rest: bytes) -> bytes:
    """A message whose field 1 is the timestamp ``ns`` (:func:`timestamp_field`) and whose other fields are
    ``rest`` (the message encoded with no timestamp; field 1 goes first, in field-number order)."""
    return timestamp_field(ns) + rest
