"""Ink: where the pen's tip presses on the surface with at least ``tool.ink_threshold`` newtons.

:class:`InkTrace` (a simulation subscriber) follows the tip's contact step by
step: every step whose normal contact force reaches the threshold lays ink at
the contact point MuJoCo reports (the middle of the tip's penetration into the
surface). Consecutive inked steps form one *stroke*; a stroke keeps a point
every :data:`INK_SPACING` m of its length and its last point, so a stroke is a
polyline as dense as the contact is smooth. The strokes are what
``contact.coverage``, ``contact.gaps`` and ``contact.spill`` judge
(:mod:`sawyer_trace.metrics.contact`), and what the recorders show and rasterise
(:mod:`sawyer_trace.record.ink`).
"""

from __future__ import annotations

import numpy as np

#: Points of a stroke are kept this far apart along it (m).
INK_SPACING = 0.0001


class InkTrace:
    """The ink strokes of a run (a :class:`~sawyer_trace.sim.SimSubscriber`).

    ``strokes``: list of (M, 3) world polylines (m) in the order they were drawn; ``touchdowns`` and
    ``liftoffs``: how many strokes started and ended; ``inked_steps``: steps that laid ink.
    """

    def __init__(self, threshold: float, spacing: float = INK_SPACING):
        self.threshold = float(threshold)
        self.spacing = float(spacing)
        self.strokes: list[np.ndarray] = []
        self._current: list[np.ndarray] = []
        self._last: np.ndarray | None = None  # the last contact point of the stroke being drawn (None: pen up)
        self._pending: np.ndarray | None = None  # that point when it is not kept (yet)
        self._arc = 0.0  # arc length of the stroke being drawn so far (m)
        self.touchdowns = 0
        self.liftoffs = 0
        self.inked_steps = 0

    def on_start(self, context) -> None: ...

    def on_event(self, event) -> None: ...

    def on_chunk(self, chunk) -> None:
        self.feed(chunk, 0, len(chunk))

    def feed(self, chunk, start: int, stop: int) -> None:
        """Follow rows ``start`` to ``stop`` (exclusive) of a chunk (a recorder drawing frames in between)."""
        if chunk.contact_force is None or stop <= start:
            return
        force, pos = chunk.contact_force[start:stop], chunk.contact_pos[start:stop]
        inked = (force >= self.threshold) & np.isfinite(pos).all(axis=1)
        self.inked_steps += int(inked.sum())
        edges = np.flatnonzero(np.diff(np.r_[0, inked.astype(np.int8), 0]))  # run starts and ends, alternating
        if self._last is not None and (not len(edges) or edges[0] != 0):
            self._end()  # the stroke being drawn ended on this call's first row
        for run_start, run_end in zip(edges[::2], edges[1::2]):
            self._lay_run(pos[run_start:run_end])
            if run_end < len(inked):
                self._end()

    def _lay_run(self, points: np.ndarray) -> None:
        """Add consecutive inked contact points (M, 3): the first of a stroke, then a point each time the arc
        length along them crosses a multiple of ``spacing`` (the last one is added when the stroke ends)."""
        if self._last is None:  # touch-down
            self.touchdowns += 1
            self._current = [points[0].copy()]
            self._last = points[0].copy()
            self._arc = 0.0
            self._pending = None
            points = points[1:]
            if not len(points):
                return
        steps = np.linalg.norm(np.diff(np.vstack([self._last[None], points]), axis=0), axis=1)
        arc = self._arc + np.cumsum(steps)
        slot = np.floor(arc / self.spacing)
        keep = np.flatnonzero(slot > np.r_[np.floor(self._arc / self.spacing), slot[:-1]])
        self._current.extend(points[keep])
        self._arc, self._last = float(arc[-1]), points[-1].copy()
        self._pending = None if len(keep) and keep[-1] == len(points) - 1 else points[-1].copy()

    def _end(self) -> None:
        if self._pending is not None:
            self._current.append(self._pending)
        self.strokes.append(np.array(self._current))
        self.liftoffs += 1
        self._current, self._last, self._pending, self._arc = [], None, None, 0.0

    def on_finish(self, outcome) -> None:
        if self._last is not None:  # the run ended with the pen down: the stroke ends there (no lift-off)
            if self._pending is not None:
                self._current.append(self._pending)
            self.strokes.append(np.array(self._current))
            self._current, self._last, self._pending, self._arc = [], None, None, 0.0

    def current(self) -> list[np.ndarray]:
        """The strokes so far, the one being drawn included (for the video and the MCAP)."""
        if self._last is None:
            return self.strokes
        return self.strokes + [np.array(self._current + ([self._pending] if self._pending is not None else []))]

    @property
    def drawing(self) -> list[np.ndarray]:
        """The kept points of the stroke being drawn, in order (empty with the pen up)."""
        return self._current

    @property
    def unkept(self) -> np.ndarray | None:
        """The newest contact point of the stroke being drawn where it is not kept (yet), else None."""
        return self._pending

    @property
    def length(self) -> float:
        """Total ink length (m)."""
        return float(sum(np.linalg.norm(np.diff(s, axis=0), axis=1).sum() for s in self.strokes if len(s) > 1))
