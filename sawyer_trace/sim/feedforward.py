"""The loop's feed-forward torque: inverse dynamics of the reference on a knot grid, linearly interpolated.

``mj_inverse`` at every step would cost as much as the simulation; the torque changes slowly, so
:class:`Feedforward` computes it at knots every ``control.feedforward_interval`` seconds (one global grid,
each knot once) and interpolates between them, chunk after chunk.

What does not change slowly is the reference's acceleration where a time-optimal timing switches it (issue 22:
``trajectory.kind = "exact"``): a step in q̈ between two knots is a ramp in the interpolated torque, and the arm
lags. Given the steps' own q̈ (``qdd``), the interpolation adds the inertia times the part of q̈ that the
interpolation of the knots' q̈ misses: ``τ(t) = lerp(τ_k) + lerp(M_k) (q̈(t) − lerp(q̈_k))``, equal to the
knots' values at the knots and exact for a piecewise-constant q̈ at a constant configuration. ``M_k`` is the
joint-space inertia of the dynamics model at the knot (the controlled joints), taken from the knot's own
``mj_inverse`` pass (:meth:`~sawyer_trace.control.InverseDynamics.with_inertia`; with the pen, at its planned
compression, like the torque).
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
        self._extra: np.ndarray | None = None  # per knot: q̈ (nq) and M (nq × nq), flattened

    def _span(self, t: np.ndarray) -> tuple[int, int]:
        """The first and last knot the times ``t`` (increasing) are interpolated between."""
        return math.floor(t[0] / self.interval + 1e-9), math.ceil(t[-1] / self.interval - 1e-9)

    def _knots(self, reference: Reference, lo: int, hi: int, nq: int) -> np.ndarray:
        """The values of knots ``lo`` … ``hi``, the missing ones computed (in one evaluation of the reference)."""
        values, extra = self._values, self._extra
        if values is None or extra is None or not self._first <= lo <= self._first + len(values):
            self._first, values, extra = lo, np.empty((0, nq)), np.empty((0, nq + nq * nq))
        values = values[lo - self._first:]  # knots before this chunk are not needed again
        extra = extra[lo - self._first:]
        self._first = lo
        if lo + len(values) <= hi:
            missing = np.arange(lo + len(values), hi + 1)
            q, qd, qdd = reference(missing * self.interval)
            tau, inertia = self.inverse.with_inertia(q, qd, qdd)
            values = np.concatenate([values, tau])
            extra = np.concatenate([extra, np.hstack([qdd, inertia])])
        self._values, self._extra = values, extra
        return values[:hi + 1 - lo]

    def prefetch(self, reference: Reference, t: np.ndarray, nq: int) -> None:
        """Compute now the knots of the steps ``t`` (several chunks) for the calls that follow: the same
        values, with one evaluation of the reference instead of one per chunk."""
        if self.enabled and len(t):
            self._knots(reference, *self._span(t), nq)

    def __call__(self, reference: Reference, t: np.ndarray, nq: int, qdd: np.ndarray | None = None) -> np.ndarray:
        """τ_ff at the steps ``t``; with the steps' reference accelerations ``qdd`` (len(t), nq), the inertial
        correction of the module docstring."""
        if not self.enabled:
            return np.zeros((len(t), nq))
        lo, hi = self._span(t)
        values = self._knots(reference, lo, hi, nq)
        if qdd is not None:
            assert self._extra is not None
            values = np.hstack([values, self._extra[lo - self._first:hi + 1 - self._first]])
        if len(values) == 1:
            out = np.repeat(values, len(t), axis=0)
        else:
            times = np.arange(lo, hi + 1) * self.interval
            j = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
            slope = (values[j + 1] - values[j]) / (times[j + 1] - times[j])[:, None]
            out = slope * (t - times[j])[:, None] + values[j]
            at_knot = t == times[j]
            out[at_knot] = values[j[at_knot]]
            out[t < times[0]] = values[0]
            out[t >= times[-1]] = values[-1]
        if qdd is None:
            return out
        tau, acc, inertia = out[:, :nq], out[:, nq:2 * nq], out[:, 2 * nq:].reshape(len(t), nq, nq)
        return tau + np.einsum("kij,kj->ki", inertia, qdd - acc)

    def forget(self) -> None:
        """Drop cached knots (a new reference starts: the supervisor's next move)."""
        self._values = None
        self._extra = None
