"""Joint waypoints → a timed joint trajectory q(t), q̇(t), q̈(t) within velocity and acceleration limits.

Timing
------
Segment ``i`` joins waypoints ``i`` and ``i+1``. Its duration starts as the
task-space length of the segment divided by its speed (the tracing speed on
trace segments, the travel speed on approach and travel segments), never less
than the time the fastest-moving joint needs at its velocity limit
(``max_j |Δq_j| / v_max,j``) and never less than 1 ms. The trajectory comes to
rest (q̇ = q̈ = 0) at both ends and wherever the path switches between tracing
and moving (where the tool touches down and lifts off), so it is cut into
independent *pieces*, each at rest at both of its ends.

Each piece is then *stretched*: the spline is sampled densely on every
segment, and a segment whose peak joint speed exceeds ``v_max`` by a factor
``r_v`` or whose peak joint acceleration exceeds ``a_max`` by ``r_a`` has its
duration multiplied by ``max(r_v, sqrt(r_a))`` (the factors by which a uniform
time scaling lowers speed and acceleration). This repeats until every segment
is within its limits; if it has not settled after a fixed number of rounds, the
whole piece is scaled uniformly by the worst factor, which is exact.

Interpolation kinds
-------------------
``quintic``  (minimum jerk) An interpolating quintic spline through every
    waypoint, with q̇ = q̈ = 0 at the ends of each piece. Among all curves that
    pass through the waypoints at the given times with these end conditions it
    is the one that minimises ∫ ‖d³q/dt³‖² dt. C⁴ inside a piece; C² at the rests
    between pieces. With two waypoints it is the classic 10s³ − 15s⁴ + 6s⁵ profile.
``cubic``    An interpolating cubic spline through every waypoint (C² inside a
    piece), with two extra knots (in the first and last segment of a piece) so
    that q̇ = q̈ = 0 at both ends; C² across the rests too.
``bspline``  The role of the MATLAB Polynomial Trajectory block (B-spline method):
    the waypoints are the *control points* of a clamped B-spline of degree
    ``bspline_degree`` (2–7, default 3). The curve starts and ends exactly at the
    first and last waypoint of each piece but in between only passes *near* the
    others (inside their convex hull), so it smooths the path. The first and last
    control points are repeated so the piece starts and ends at rest
    (q̇ = 0, and q̈ = 0 for degree ≥ 3); knots are the running averages of the
    waypoint times (de Boor's averaging). C^(degree−1) inside a piece.

All times are in s, joint values in rad (qpos order), speeds in rad/s,
accelerations in rad/s².
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline
from scipy.ndimage import maximum_filter1d, uniform_filter1d

KINDS = ("quintic", "cubic", "bspline")
INTERPOLATING_KINDS = ("quintic", "cubic")

MIN_SEGMENT_TIME = 1e-3
"""Shortest segment duration in s (one simulation step)."""

LIMIT_MARGIN = 0.99
"""The stretching aims at this fraction of each limit, so that sampling between its check points
(24 a segment and every knot) cannot hide an excess."""

_SAMPLES_PER_SEGMENT = 24
_LOCAL_ROUNDS = 40
_SPREAD = 3


@dataclass(frozen=True)
class TrajectorySample:
    """Joint positions (rad), velocities (rad/s) and accelerations (rad/s²) at times ``t`` (s)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


class _Piece:
    """One spline piece, at rest at both ends, on ``[times[0], times[-1]]``."""

    def __init__(self, spline: BSpline, times: np.ndarray):
        self.spline = spline
        self.d1 = spline.derivative(1)
        self.d2 = spline.derivative(2)
        self.times = times

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])


def _rest_conditions(n_joints: int, orders: Sequence[int]) -> list[tuple[int, np.ndarray]]:
    return [(order, np.zeros(n_joints)) for order in orders]


def _fit_piece(times: np.ndarray, q: np.ndarray, kind: str, degree: int) -> BSpline:
    """The spline of one piece: waypoints ``q`` (M, n) at ``times`` (M,), at rest at both ends."""
    n = q.shape[1]
    if kind == "quintic":
        rest = _rest_conditions(n, (1, 2))
        return make_interp_spline(times, q, k=5, bc_type=(rest, rest), axis=0)
    if kind == "cubic":
        # Two extra knots give the two extra conditions q̈ = 0 at the ends (q̇ = 0 takes the other two).
        if len(times) == 2:
            extra = [times[0] + (times[1] - times[0]) / 3, times[0] + 2 * (times[1] - times[0]) / 3]
        else:
            extra = [0.5 * (times[0] + times[1]), 0.5 * (times[-2] + times[-1])]
        knots = np.r_[[times[0]] * 4, extra[0], times[1:-1], extra[1], [times[-1]] * 4]
        rest = _rest_conditions(n, (1, 2))
        return make_interp_spline(times, q, k=3, t=knots, bc_type=(rest, rest), axis=0)
    if kind == "bspline":
        repeats = min(2, degree - 1)
        repeats = max(repeats, math.ceil((degree + 1 - len(times)) / 2))
        control = np.concatenate([np.repeat(q[:1], repeats, axis=0), q, np.repeat(q[-1:], repeats, axis=0)])
        tau = np.concatenate([np.full(repeats, times[0]), times, np.full(repeats, times[-1])])
        count = len(control)
        window = np.convolve(tau, np.ones(degree) / degree, mode="valid")  # means of `degree` consecutive tau
        interior = window[1:count - degree]
        knots = np.r_[[times[0]] * (degree + 1), interior, [times[-1]] * (degree + 1)]
        return BSpline(knots, control, degree, extrapolate=False)
    raise ValueError(f"unknown trajectory kind {kind!r}; valid: {', '.join(KINDS)}")


def _segment_peaks(spline: BSpline, times: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """Per segment: max over joints and samples of max(|q̇|/v_max, sqrt(|q̈|/a_max)).

    Samples: ``_SAMPLES_PER_SEGMENT`` evenly spaced points on every segment plus every
    knot of the spline (where a cubic's q̈, piecewise linear, peaks).
    """
    s = np.linspace(0.0, 1.0, _SAMPLES_PER_SEGMENT)
    grid = (times[:-1, None] + np.diff(times)[:, None] * s[None, :]).ravel()
    points = np.concatenate([grid, np.unique(spline.t)])
    segment = np.clip(np.searchsorted(times, points, side="right") - 1, 0, len(times) - 2)
    rv = (np.abs(spline.derivative(1)(points)) / vmax).max(axis=1)
    ra = (np.abs(spline.derivative(2)(points)) / amax).max(axis=1)
    peaks = np.zeros(len(times) - 1)
    np.maximum.at(peaks, segment, np.maximum(rv, np.sqrt(ra)))
    return peaks


def _ramp_durations(q: np.ndarray, h: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """Segment durations with a start-up and a slow-down ramp at the ends of a piece.

    ``h`` are the cruise durations. The cruise time ``u`` (cumulative ``h``) is mapped
    to real time as if the pace accelerated uniformly from rest to cruise over a ramp
    of ``τ_r`` seconds (``t = 2·sqrt(u·u_r)`` for ``u ≤ u_r = τ_r/2``, mirrored at the
    end). ``τ_r`` is the time the joints need to reach their cruise speeds
    ``|Δq|/h`` over the first (last) five segments at their acceleration limits.
    Pieces of one or two segments are left as they are: such a rest-to-rest spline
    accelerates and brakes within its segments anyway.
    """
    if len(h) <= 2:
        return np.maximum(h, MIN_SEGMENT_TIME)
    count = min(5, len(h))
    speed = np.abs(np.diff(q, axis=0)) / h[:, None]
    ramp_start = float((speed[:count] / amax).max())
    ramp_end = float((speed[-count:] / amax).max())
    u = np.concatenate([[0.0], np.cumsum(h)])
    total = u[-1]
    ur_start, ur_end = 0.5 * ramp_start, 0.5 * ramp_end
    if ur_start + ur_end > total:  # too short to reach cruise: a triangular pace profile
        scale = total / (ur_start + ur_end)
        ur_start, ur_end = ur_start * scale, ur_end * scale
    head = u < ur_start
    t = np.where(head, 2.0 * np.sqrt(u * ur_start), u + ur_start)
    tail = u > total - ur_end
    t_end_cruise = total - ur_end + ur_start
    t = np.where(tail, t_end_cruise + 2.0 * ur_end - 2.0 * np.sqrt(np.maximum(total - u, 0.0) * ur_end), t)
    return np.maximum(np.diff(t), MIN_SEGMENT_TIME)


def _stretch_piece(q: np.ndarray, durations: np.ndarray, kind: str, degree: int, vmax: np.ndarray,
                   amax: np.ndarray) -> np.ndarray:
    """Lengthen segment durations until the piece's q̇ and q̈ stay within ``LIMIT_MARGIN`` of the limits.

    Each round, the per-segment excess factors are spread over their neighbours
    (a running maximum, then a running mean, both over ``2·_SPREAD + 1`` segments;
    the result is never below the factor it came from) so that the durations stay
    smooth and the spline does not ring.
    """
    vt, at = vmax * LIMIT_MARGIN, amax * LIMIT_MARGIN
    h = _ramp_durations(q, durations.astype(float), at)
    width = 2 * _SPREAD + 1
    for _ in range(_LOCAL_ROUNDS):
        times = np.concatenate([[0.0], np.cumsum(h)])
        factor = _segment_peaks(_fit_piece(times, q, kind, degree), times, vt, at)
        if np.all(factor <= 1.0):
            return h
        spread = uniform_filter1d(maximum_filter1d(np.maximum(factor, 1.0), width, mode="nearest"), width,
                                  mode="nearest")
        h = h * np.maximum(spread, 1.0)
    # Not settled by local stretching: a uniform time scaling by the worst factor is exact
    # (speeds scale by 1/s, accelerations by 1/s²).
    times = np.concatenate([[0.0], np.cumsum(h)])
    worst = float(_segment_peaks(_fit_piece(times, q, kind, degree), times, vt, at).max())
    return h * max(worst, 1.0)


class JointTrajectory:
    """A timed joint trajectory made of spline pieces, each at rest at both ends.

    ``waypoint_q`` (N, n) rad, qpos order; ``waypoint_times`` (N,) s: the time
    each waypoint is reached (interpolating kinds) or the time of its control
    point (``bspline``). Outside ``[0, duration]`` the trajectory holds its end
    configuration at rest.
    """

    def __init__(self, waypoint_q: np.ndarray, waypoint_times: np.ndarray, stops: np.ndarray, kind: str,
                 degree: int, pieces: list[_Piece]):
        self.waypoint_q = waypoint_q
        self.waypoint_times = waypoint_times
        self.stops = stops
        self.kind = kind
        self.degree = degree
        self._pieces = pieces
        self._starts = np.array([p.start for p in pieces])

    @property
    def duration(self) -> float:
        """Total duration in s."""
        return float(self.waypoint_times[-1])

    @property
    def n_joints(self) -> int:
        return int(self.waypoint_q.shape[1])

    def evaluate(self, t: float | np.ndarray) -> TrajectorySample:
        """q, q̇, q̈ at time(s) ``t`` (s); arrays of shape ``t.shape + (n_joints,)``. Vectorized."""
        t_in = np.asarray(t, dtype=float)
        flat = t_in.ravel()
        clipped = np.clip(flat, 0.0, self.duration)
        which = np.clip(np.searchsorted(self._starts, clipped, side="right") - 1, 0, len(self._pieces) - 1)
        q = np.empty((flat.size, self.n_joints))
        qd = np.empty_like(q)
        qdd = np.empty_like(q)
        for index in np.unique(which):
            piece = self._pieces[index]
            mask = which == index
            local = np.clip(clipped[mask], piece.start, piece.end)
            q[mask] = piece.spline(local)
            qd[mask] = piece.d1(local)
            qdd[mask] = piece.d2(local)
        outside = (flat <= 0.0) | (flat >= self.duration)
        qd[outside] = 0.0
        qdd[outside] = 0.0
        shape = t_in.shape + (self.n_joints,)
        return TrajectorySample(t=t_in, q=q.reshape(shape), qd=qd.reshape(shape), qdd=qdd.reshape(shape))

    def sample(self, rate: float) -> TrajectorySample:
        """The trajectory on the grid ``t_k = k / rate``, k = 0 … ceil(duration·rate) (the last sample at rest)."""
        count = int(math.ceil(self.duration * rate - 1e-9)) + 1
        return self.evaluate(np.arange(count) / rate)


def segment_durations(positions: np.ndarray, waypoint_q: np.ndarray, trace_segment: np.ndarray,
                      trace_speed: float, travel_speed: float, velocity_limits: np.ndarray) -> np.ndarray:
    """Initial segment durations (s): task-space length / speed, at least the joint-speed bound and 1 ms.

    ``positions`` (N, 3) m; ``waypoint_q`` (N, n) rad; ``trace_segment`` (N-1,) bool
    (True: tracing speed, False: travel speed), speeds in m/s, ``velocity_limits`` (n,) rad/s.
    """
    length = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    speed = np.where(trace_segment, trace_speed, travel_speed)
    joint_bound = (np.abs(np.diff(waypoint_q, axis=0)) / velocity_limits).max(axis=1)
    return np.maximum.reduce([length / speed, joint_bound, np.full(len(length), MIN_SEGMENT_TIME)])


def rest_points(trace_segment: np.ndarray) -> np.ndarray:
    """Waypoint indices where the trajectory comes to rest: both ends and every switch between
    tracing and moving segments."""
    switches = np.nonzero(trace_segment[1:] != trace_segment[:-1])[0] + 1
    return np.unique(np.r_[0, switches, len(trace_segment)])


def fit_trajectory(waypoint_q: np.ndarray, durations: np.ndarray, stops: np.ndarray, *, kind: str = "quintic",
                   degree: int = 3, velocity_limits: np.ndarray, acceleration_limits: np.ndarray) -> JointTrajectory:
    """Fit the spline pieces between consecutive ``stops`` and stretch them into the limits.

    ``waypoint_q`` (N, n) rad; ``durations`` (N-1,) s initial segment durations;
    ``stops`` sorted waypoint indices starting at 0 and ending at N-1;
    ``velocity_limits``/``acceleration_limits`` (n,) rad/s and rad/s².
    """
    if kind not in KINDS:
        raise ValueError(f"unknown trajectory kind {kind!r}; valid: {', '.join(KINDS)}")
    waypoint_q = np.asarray(waypoint_q, dtype=float)
    if waypoint_q.ndim != 2 or len(waypoint_q) < 2:
        raise ValueError("a trajectory needs at least two waypoints, as an (N, n_joints) array")
    stops = np.asarray(stops, dtype=int)
    if stops[0] != 0 or stops[-1] != len(waypoint_q) - 1 or np.any(np.diff(stops) <= 0):
        raise ValueError("stops must increase from 0 to N-1")
    vmax = np.asarray(velocity_limits, dtype=float)
    amax = np.broadcast_to(np.asarray(acceleration_limits, dtype=float), vmax.shape)
    h = np.asarray(durations, dtype=float).copy()
    for a, b in zip(stops[:-1], stops[1:]):
        h[a:b] = _stretch_piece(waypoint_q[a:b + 1], h[a:b], kind, degree, vmax, amax)
    times = np.concatenate([[0.0], np.cumsum(h)])
    pieces = [_Piece(_fit_piece(times[a:b + 1], waypoint_q[a:b + 1], kind, degree), times[a:b + 1])
              for a, b in zip(stops[:-1], stops[1:])]
    return JointTrajectory(waypoint_q, times, stops, kind, degree, pieces)


def time_path(waypoint_q: np.ndarray, positions: np.ndarray, trace_segment: np.ndarray, *, kind: str,
              degree: int, trace_speed: float, travel_speed: float, velocity_limits: np.ndarray,
              acceleration_limits: np.ndarray | float, min_durations: np.ndarray | None = None,
              rests: np.ndarray | None = None) -> JointTrajectory:
    """Joint waypoints along a task-space path → a timed trajectory (see the module docstring).

    ``waypoint_q`` (N, n) rad, qpos order; ``positions`` (N, 3) m, the task-space
    waypoints they reach; ``trace_segment`` (N-1,) bool, True where segment i→i+1
    is traced; speeds in m/s; limits in rad/s and rad/s² per joint.

    A waypoint repeating the previous one exactly (same q) is reached at the same
    time as it and is no knot of the spline. ``min_durations`` (N-1,) s, optional:
    the shortest duration of each segment (the pen's force ramps); ``rests`` (N,)
    bool, optional: more waypoints to come to rest at (touch-down, lift-off).
    """
    waypoint_q = np.asarray(waypoint_q, dtype=float)
    positions = np.asarray(positions, dtype=float)
    trace_segment = np.asarray(trace_segment, dtype=bool)
    vmax = np.asarray(velocity_limits, dtype=float)
    amax = np.broadcast_to(np.asarray(acceleration_limits, dtype=float), vmax.shape)
    distinct = np.r_[True, np.abs(np.diff(waypoint_q, axis=0)).max(axis=1) > 0.0]
    kept = np.nonzero(distinct)[0]
    if len(kept) < len(waypoint_q):
        trace_segment = np.logical_and.reduceat(trace_segment, kept[:-1]) if len(kept) > 1 else trace_segment[:0]
    durations = segment_durations(positions[kept], waypoint_q[kept], trace_segment, trace_speed, travel_speed, vmax)
    stops = rest_points(trace_segment)
    if min_durations is not None and len(kept) > 1:
        durations = np.maximum(durations, np.maximum.reduceat(np.asarray(min_durations, dtype=float), kept[:-1]))
    if rests is not None:
        stops = np.union1d(stops, np.cumsum(distinct)[np.flatnonzero(rests)] - 1)
    fitted = fit_trajectory(waypoint_q[kept], durations, stops, kind=kind, degree=degree,
                            velocity_limits=vmax, acceleration_limits=amax)
    if len(kept) == len(waypoint_q):
        return fitted
    times = fitted.waypoint_times[np.cumsum(distinct) - 1]
    return JointTrajectory(waypoint_q, times, kept[fitted.stops], kind, degree, fitted._pieces)
