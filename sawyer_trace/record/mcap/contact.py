"""The pen's channels in ``run.mcap``: ``/contact/force`` and ``/ink`` (used by
:class:`~sawyer_trace.record.mcap.McapRecorder` when the tool is a pen).

* ``/contact/force`` (protobuf ``sawyer_trace.ContactForce``, at ``output.state_rate``): the normal force (N),
  the setpoint on trace steps (0 elsewhere), the spring compression (m) and whether the tip inks;
* ``/ink`` (foxglove.SceneUpdate, at ``output.trace_rate``): the ink as increments, as ``/trace`` is sent:
  a message holds, for each stroke that grew since the last one, an entity ``ink/S/P`` (stroke S, piece P)
  drawing the contact points kept since (:class:`~sawyer_trace.metrics.ink.InkTrace`, ``output.trace_spacing``
  apart) from where the stroke's previous piece ended; entities persist, so the panel shows the whole
  drawing. Lines :data:`INK_WIDTH_PX` pixels wide in the ink's colour, at the contact points themselves
  (``/scene`` draws the surface under them, see :mod:`sawyer_trace.record.scene_update`);
* ``/ink/so_far`` (foxglove.SceneUpdate, every ``output.snapshot_period`` s): the whole drawing so far, an
  entity ``ink/so_far/S`` per stroke (each replaces the last of its stroke), the pieces joined: what a viewer
  that seeks shows, since it shows only the last message of each topic before the new time.
"""

from __future__ import annotations

import numpy as np

from sawyer_trace.metrics.ink import InkTrace
from sawyer_trace.plan import trace_steps
from sawyer_trace.record import wire
from sawyer_trace.record.ink import INK_RGBA
from sawyer_trace.record.mcap import schemas
from sawyer_trace.record.mcap.channels import Topic
from sawyer_trace.record.sampling import RateSelector, to_ns
from sawyer_trace.scenario import OutputConfig
from sawyer_trace.sim import SimContext, StateChunk

#: Width of the ink lines on screen (pixels, whatever the zoom). The ink, the pen's trace and the reference
#: outlines lie on one another; the viewers draw lines without depth writes, one over the other in an order of
#: their own (in Lichtblick 1.28.1, after a seek, the 3 px ink was hidden under the 2 px outlines and the 2.5 px
#: trace, and the outlines of two coins of ten over the trace). So the widths nest, ink 6 px > trace 3 px >
#: outlines 1.5 px: whichever is drawn last, the wider ones show as bands along its edges (issue 24).
INK_WIDTH_PX = 6.0


class ContactChannels:
    """Feeds ``/contact/force`` and ``/ink`` (``force`` and ``ink``, topics of the file) from the run's chunks
    (see the module docstring); ``frame_id`` is the world frame."""

    def __init__(self, context: SimContext, output: OutputConfig, force: Topic, ink: Topic, frame_id: str,
                 ink_so_far: Topic | None = None):
        scenario = context.scenario
        self.plan = context.plan
        self.setpoint = float(scenario.control.contact_force)
        self.ink = InkTrace(scenario.tool.ink_threshold, spacing=output.trace_spacing)
        self._force, self._ink = force, ink
        self._encoder = schemas.encoder("ContactForce")
        self._line = wire.LineStripUpdate(frame_id, INK_WIDTH_PX, tuple(c / 255 for c in INK_RGBA),
                                          scale_invariant=True)
        self._force_rows = RateSelector(output.state_rate)
        self._ink_rows = RateSelector(output.trace_rate)
        self._so_far = ink_so_far
        self._snapshots = RateSelector(1.0 / output.snapshot_period) if output.snapshot_period > 0 else None
        self._joined: list[bytearray] = []  # per stroke: its pieces' points, each piece's first point once
        self._snapshot_due = False  # ink was sent since the last snapshot
        self._stroke = 0  # the stroke being sent
        self._kept = 0  # its kept points sent so far
        self._piece = 0  # its next piece
        self._end: np.ndarray | None = None  # where its last piece ended

    def log(self, chunk: StateChunk) -> None:
        """The messages of ``chunk`` (a pen's chunks carry the contact force)."""
        if chunk.contact_force is None:
            return
        compression = chunk.compression
        assert compression is not None  # a pen's chunks carry both
        rows = self._force_rows.select(chunk.time)
        if len(rows):
            force = chunk.contact_force[rows]
            setpoint = np.where(trace_steps(self.plan, chunk.waypoint[rows]), self.setpoint, 0.0)
            values = np.column_stack([force, setpoint, compression[rows],
                                      schemas.int_column(force >= self.ink.threshold)])
            ns = [to_ns(t) for t in chunk.time[rows].tolist()]
            self._force.log_many(self._encoder.encode(np.array(ns, dtype=np.int64), values), ns)
        cursor = 0
        rows = self._ink_rows.select(chunk.time)
        snapshot = np.zeros(len(rows), dtype=bool)
        if self._snapshots is not None and self._so_far is not None:  # with the first message of each period
            snapshot[self._snapshots.select(chunk.time[rows])] = True
        for m, k in enumerate(rows.tolist()):
            self.ink.feed(chunk, cursor, k + 1)
            cursor = k + 1
            self._send(to_ns(chunk.time[k]), bool(snapshot[m]))
        self.ink.feed(chunk, cursor, len(chunk))

    def _send(self, ns: int, snapshot: bool = False) -> None:
        """One message with what the strokes gained since the last: the rest of each stroke finished since,
        then the kept points of the one being drawn and its newest contact point; with ``snapshot`` also the
        ``/ink/so_far`` message."""
        ink = self.ink
        pieces = []
        while self._stroke <= len(ink.strokes):
            finished = self._stroke < len(ink.strokes)
            if not finished and not ink.drawing:
                break  # pen up
            kept = ink.strokes[self._stroke] if finished else np.asarray(ink.drawing)
            new = [kept[self._kept:]]
            if not finished and ink.unkept is not None:
                new.append(np.asarray(ink.unkept)[None])
            points = np.vstack(([] if self._end is None else [self._end[None]]) + new)
            if len(points) > (0 if self._end is None else 1):  # something new
                encoded = wire.line_points(points)
                pieces.append(self._line.encode(ns, f"ink/{self._stroke}/{self._piece}", encoded))
                while len(self._joined) <= self._stroke:
                    self._joined.append(bytearray())
                self._joined[self._stroke] += encoded[0 if self._end is None else wire.POINT_BYTES:]
                self._piece += 1
                self._end = points[-1].copy()
            self._kept = len(kept)
            if not finished:
                break
            self._stroke, self._kept, self._piece, self._end = self._stroke + 1, 0, 0, None
        if pieces:  # one SceneUpdate: each piece is a SceneUpdate of one entity; their fields concatenate
            self._ink.log(b"".join(pieces), ns)
            self._snapshot_due = True
        if snapshot:
            self._snapshot(ns)

    def _snapshot(self, ns: int) -> None:
        """The ``/ink/so_far`` message at ``ns``: every stroke's pieces so far, joined (none before any ink)."""
        if self._so_far is not None and self._joined:
            self._so_far.log(b"".join(self._line.encode(ns, f"ink/so_far/{stroke}", memoryview(points))
                                      for stroke, points in enumerate(self._joined) if points), ns)
            self._snapshot_due = False

    def last(self, ns: int) -> None:
        """At the end of the run (``ns``, the last row's time): a last ``/ink/so_far`` message if ink was sent
        since the last one (snapshots on)."""
        if self._snapshots is not None and self._snapshot_due:
            self._snapshot(ns)
