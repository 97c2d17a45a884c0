"""The recording's own protobuf schemas: ``sawyer_trace.Tracking`` (``/tracking``) and
``sawyer_trace.ContactForce`` (``/contact/force``), with their row encoders.

Both were JSON until issue 24; as protobuf their rows are laid out by numpy like the Foxglove messages
(:mod:`sawyer_trace.record.wire`: every field written, doubles bit for bit), and the viewer's plots read
them by the same paths (``/tracking.error_norm``, ``/contact/force.force``). The schema travels in the file
as a ``FileDescriptorSet`` (with ``google/protobuf/timestamp.proto``), so any MCAP reader decodes it.
"""

from __future__ import annotations

from functools import cache

import foxglove
import numpy as np
from google.protobuf import descriptor_pb2, timestamp_pb2

from sawyer_trace.record import wire

_PACKAGE = "sawyer_trace"
_F = descriptor_pb2.FieldDescriptorProto

#: Field kinds: (protobuf type, type name, wire type, bytes of the value on the wire).
_KINDS = {
    "double": (_F.TYPE_DOUBLE, None, wire.WIRE_I64, 8),
    "sfixed32": (_F.TYPE_SFIXED32, None, 5, 4),
    "bool": (_F.TYPE_BOOL, None, wire.WIRE_VARINT, 1),
}

#: The schemas: message name -> fields (name, kind) numbered from 2 (1 is the timestamp); kind ``vector``
#: is a ``sawyer_trace.Vector3`` (x, y, z doubles).
MESSAGES: dict[str, tuple[tuple[str, str], ...]] = {
    "Tracking": (("error", "vector"), ("error_norm", "double"), ("joint_error_max", "double"),
                 ("target_distance", "double"), ("waypoint", "sfixed32"), ("saturated", "bool")),
    "ContactForce": (("force", "double"), ("setpoint", "double"), ("compression", "double"), ("inking", "bool")),
}


def _file(name: str) -> descriptor_pb2.FileDescriptorProto:
    file = descriptor_pb2.FileDescriptorProto(name=f"sawyer_trace/{name}.proto", package=_PACKAGE, syntax="proto3",
                                              dependency=["google/protobuf/timestamp.proto"])
    vector = file.message_type.add(name="Vector3")
    for number, axis in enumerate("xyz", start=1):
        vector.field.add(name=axis, number=number, type=_F.TYPE_DOUBLE, label=_F.LABEL_OPTIONAL)
    message = file.message_type.add(name=name)
    message.field.add(name="timestamp", number=1, type=_F.TYPE_MESSAGE, type_name=".google.protobuf.Timestamp",
                      label=_F.LABEL_OPTIONAL)
    for number, (field, kind) in enumerate(MESSAGES[name], start=2):
        if kind == "vector":
            message.field.add(name=field, number=number, type=_F.TYPE_MESSAGE, type_name=f".{_PACKAGE}.Vector3",
                              label=_F.LABEL_OPTIONAL)
        else:
            message.field.add(name=field, number=number, type=_KINDS[kind][0], label=_F.LABEL_OPTIONAL)
    return file


@cache
def schema(name: str) -> foxglove.Schema:
    """The :class:`foxglove.Schema` of message ``name`` (a key of :data:`MESSAGES`): protobuf, named
    ``sawyer_trace.NAME``, its data a ``FileDescriptorSet``."""
    files = descriptor_pb2.FileDescriptorSet()
    timestamp_pb2.DESCRIPTOR.CopyToProto(files.file.add())
    files.file.append(_file(name))
    return foxglove.Schema(name=f"{_PACKAGE}.{name}", encoding="protobuf", data=files.SerializeToString())


@cache
def encoder(name: str) -> wire.MessageEncoder:
    """Rows of message ``name`` (every field written): input columns in :data:`MESSAGES` order, a vector as
    three; ``sfixed32`` and ``bool`` columns hold the value's int64 bits (see :func:`int_column`)."""
    fields = MESSAGES[name]

    def build(a: int, b: int) -> list[wire.Part]:
        parts: list[wire.Part] = wire.timestamp(1, a, b)
        column = 0
        for number, (_field, kind) in enumerate(fields, start=2):
            if kind == "vector":
                parts += wire.nested(number, wire.double(1, column) + wire.double(2, column + 1)
                                     + wire.double(3, column + 2))
                column += 3
            else:
                _type, _name, wire_type, size = _KINDS[kind]
                parts += [wire.key(number, wire_type), wire.Column(column, size)]
                column += 1
        return parts

    columns = sum(3 if kind == "vector" else 1 for _f, kind in fields)
    return wire.MessageEncoder(build, columns)


def int_column(values) -> np.ndarray:
    """Non-negative integers (or booleans) as a float64 column whose 8 bytes are the int64's (little-endian):
    what a ``sfixed32`` (its low 4 bytes) or ``bool`` (its low byte) column of :func:`encoder` reads."""
    return np.asarray(values, dtype="<i8").view("<f8")
