"""The loop's feed-forward torque: inverse dynamics of the reference on a knot grid, linearly interpolated.

``mj_inverse`` at every step would cost as much as the simulation; the torque changes slowly, so
:class:`Feedforward` computes it at knots every ``control.feedforward_interval`` seconds (one global grid,
each knot once) and interpolates between them, chunk after chunk.
"""

from __future__ import annotations

import math

import numpy as np

from sawyer_trace.control import InverseDynamics, Plant
from sawyer_trace.sim.chunks import Reference


class Feedforward:
    """τ_ff of a reference on a global knot grid (every ``interval`` s), interpolated linearly to any time.

    Knots are computed once, in order: the values of the contiguous knots from ``_first`` on are kept (a
    chunk's first knot is the previous chunk's last). The interpolation is ``np.interp``'s, done for all
    joints at once with the same arithmetic (the same bits).
    """

    def __init__(self, plant: Plant, interval: float, enabled: bool):
        self.inverse = InverseDynamics(plant)
        self.interval = max(interval, plant.timestep)
        self.enabled = enabled
        self._first = 0
        self._values: np.ndarray | None = None

    def _span(self, t: np.ndarray) -> tuple[int, int]:
        """The first and last knot the times ``t`` (increasing) are interpolated between."""
        return math.floor(t[0] / self.interval + 1e-9), math.ceil(t[-1] / self.interval - 1e-9)

    def _knots(self, reference: Reference, lo: int, hi: int, nq: int) -> np.ndarray:
        """The values of knots ``lo`` … ``hi``, the missing ones computed (in one evaluation of the reference)."""
        values = self._values
        if values is None or not self._first <= lo <= self._first + len(values):
            self._first, values = lo, np.empty((0, nq))
        values = values[lo - self._first:]  # knots before this chunk are not needed again
        self._first = lo
        if lo + len(values) <= hi:
            missing = np.arange(lo + len(values), hi + 1)
            q, qd, qdd = reference(missing * self.interval)
            values = np.concatenate([values, self.inverse(q, qd, qdd)])
        self._values = values
        return values[:hi + 1 - lo]

    def prefetch(self, reference: Reference, t: np.ndarray, nq: int) -> None:
        """Compute now the knots of the steps ``t`` (several chunks) for the calls that follow: the same
        values, with one evaluation of the reference instead of one per chunk."""
        if self.enabled and len(t):
            self._knots(reference, *self._span(t), nq)

    def __call__(self, reference: Reference, t: np.ndarray, nq: int) -> np.ndarray:
        if not self.enabled:
            return np.zeros((len(t), nq))
        lo, hi = self._span(t)
        values = self._knots(reference, lo, hi, nq)
        if len(values) == 1:
            return np.repeat(values, len(t), axis=0)
        times = np.arange(lo, hi + 1) * self.interval
        j = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
        slope = (values[j + 1] - values[j]) / (times[j + 1] - times[j])[:, None]
        out = slope * (t - times[j])[:, None] + values[j]
        at_knot = t == times[j]
        out[at_knot] = values[j[at_knot]]
        out[t < times[0]] = values[0]
        out[t >= times[-1]] = values[-1]
        return out

    def forget(self) -> None:
        """Drop cached knots (a new reference starts: the supervisor's next move)."""
        self._values = None
