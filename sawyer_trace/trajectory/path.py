"""The joint path q(s) of the exact trajectory and the trajectory q(t) = q(s(t)) itself.

:class:`CubicPath`: cubic pieces between dense samples ``s_0 < … < s_K`` (the C2 cubic spline through them,
:func:`spline_coefficients`), each interval ``q(s_i + σ) = c0 + c1 σ + c2 σ² + c3 σ³`` for ``0 ≤ σ ≤ h_i``.

:class:`ExactTrajectory`: on interval i the path parameter moves with constant ``s̈ = u_i`` from ``ṡ_i`` at time
``t_i``: ``σ(τ) = ṡ_i τ + u_i τ²/2``; so ``q = q(s)``, ``q̇ = q′ ṡ``, ``q̈ = q″ ṡ² + q′ s̈``. Evaluation is one
search in the interval start times and a cubic per time, vectorised: as cheap per step as the splines'.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from sawyer_trace.trajectory.sampled import table_parameter
from sawyer_trace.trajectory.spline import JointTrajectory, TrajectorySample
from sawyer_trace.trajectory.topp import interval_times


def spline_coefficients(s: np.ndarray, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per interval the cubic (c0, c1, c2, c3), each (K-1, n), of the C2 cubic spline through ``q`` (K, n) at
    ``s``, its end slopes ``dq[0]`` and ``dq[-1]`` (``dq`` (2, n) or more rows; scipy's ``CubicSpline``,
    clamped): q″ continuous at every knot, so the joint accelerations q″ ṡ² + q′ s̈ do not jump where the timing
    is smooth."""
    spline = CubicSpline(s, q, bc_type=((1, dq[0]), (1, dq[-1])), axis=0)
    c = spline.c  # (4, K-1, n), highest power first
    return c[3].copy(), c[2].copy(), c[1].copy(), c[0].copy()


class CubicPath:
    """q(s) on the knots ``s`` (K,): interval coefficients ``c0 … c3`` (K-1, n)."""

    def __init__(self, s: np.ndarray, c0: np.ndarray, c1: np.ndarray, c2: np.ndarray, c3: np.ndarray):
        self.s = np.asarray(s, dtype=float)
        self.h = np.diff(self.s)
        self.c0, self.c1, self.c2, self.c3 = c0, c1, c2, c3

    @property
    def q0(self) -> np.ndarray:
        return self.c0

    @property
    def q1(self) -> np.ndarray:
        h = self.h[:, None]
        return self.c0 + h * (self.c1 + h * (self.c2 + h * self.c3))

    def end_derivatives(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q′ and q″ at the start and at the end of every interval (K-1, n) each."""
        h = self.h[:, None]
        return (self.c1, 2.0 * self.c2, self.c1 + h * (2.0 * self.c2 + 3.0 * h * self.c3),
                2.0 * self.c2 + 6.0 * h * self.c3)

    def locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The interval (M,) each arc length ``s`` (M,) from the path's start lies on and how far into it, σ."""
        rel = self.s - self.s[0]
        i = np.clip(np.searchsorted(rel, s, side="right") - 1, 0, len(self.h) - 1)
        return i, np.clip(s - rel[i], 0.0, self.h[i])

    def derivatives(self, i: np.ndarray, sigma: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q′ and q″ (M, len(joints)) at σ (M,) into the intervals ``i`` (M,), of the ``joints`` columns."""
        sg = sigma[:, None]
        c1, c2, c3 = self.c1[i][:, joints], self.c2[i][:, joints], self.c3[i][:, joints]
        return c1 + sg * (2.0 * c2 + 3.0 * sg * c3), 2.0 * c2 + 6.0 * sg * c3

    def knot_slopes(self) -> np.ndarray:
        """q′ at every knot (K, n)."""
        return np.concatenate([self.c1, self.end_derivatives()[2][-1:]])

    def knots(self) -> np.ndarray:
        """q at every knot (K, n)."""
        return np.concatenate([self.c0, self.q1[-1:]])


@dataclass(frozen=True)
class PlanFigures:
    """What the exact trajectory reports: ``corners`` (count on trace segments), ``corner_speed`` (m/s, the
    slowest; 0 where one is a stop; None without corners), ``slow_fraction`` (of the trace length, away from
    corner blends, where the tool runs below 95 % of ``trace_speed``; None without trace), ``grid`` (path
    samples), ``stops`` (pieces)."""

    corners: int
    corner_speed: float | None
    slow_fraction: float | None
    grid: int
    pieces: int


class ExactTrajectory(JointTrajectory):
    """The time-optimal trajectory along the exact path (:mod:`sawyer_trace.trajectory.exact`), with the
    interface of :class:`~sawyer_trace.trajectory.spline.JointTrajectory`: ``waypoint_q`` (M, n) the waypoints'
    IK solutions, ``waypoint_times`` (M,) when the tool passes each (a blended corner: the middle of its arc),
    ``stops`` the waypoints it rests at.

    Interval arrays (all pieces in order): ``t0`` start times, ``sd0`` ṡ at the start, ``u`` s̈, ``h`` length,
    ``coef`` (4, I, n) the cubic of q(s); ``knot_s`` (I+1,) their arc length from the start of the whole path
    (each piece's from its own start, pieces one after another), ``trace``/``blend`` (I,) bool."""

    def __init__(self, waypoint_q: np.ndarray, waypoint_times: np.ndarray, stops: np.ndarray,
                 intervals: dict[str, np.ndarray], figures: dict[str, Any]):
        self.waypoint_q = waypoint_q
        self.waypoint_times = waypoint_times
        self.stops = stops
        self.kind = "exact"
        self.degree = 3
        self._pieces = []
        self._starts = np.zeros(0)
        self.t0 = intervals["t0"]
        self.sd0 = intervals["sd0"]
        self.u = intervals["u"]
        self.h = intervals["h"]
        self.coef = intervals["coef"]
        self.trace = intervals["trace"]
        self.blend = intervals["blend"]
        self.cap = intervals["cap"]
        self.s0 = intervals["s0"]
        self.table = intervals["table"]
        self.corner_speeds = figures["corner_speeds"]
        self._duration = float(figures["duration"])
        self.piece_count = int(figures["pieces"])
        #: the timed pieces (:class:`~sawyer_trace.trajectory.exact.PieceTiming`) it was joined from
        self.timed_pieces: list[Any] = []

    @property
    def duration(self) -> float:
        return self._duration

    @property
    def n_joints(self) -> int:
        return int(self.waypoint_q.shape[1])

    def speeds(self) -> np.ndarray:
        """ṡ at the start of every interval (m/s: the tool's speed)."""
        return self.sd0

    def path_parameter(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s (from the start of the whole path), ṡ and s̈ at times ``t`` (clipped to [0, duration]): the cubic
        Hermite of (s, ṡ) between the table's times (exact where s̈ is constant between them)."""
        return table_parameter(self.table, t)

    def evaluate(self, t: float | np.ndarray) -> TrajectorySample:
        t_in = np.asarray(t, dtype=float)
        flat = np.clip(t_in.ravel(), 0.0, self.duration)
        s, sd, sdd = self.path_parameter(flat)
        i = np.clip(np.searchsorted(self.s0, s, side="right") - 1, 0, len(self.s0) - 1)
        sigma = np.clip(s - self.s0[i], 0.0, self.h[i])[:, None]
        sd, sdd = sd[:, None], sdd[:, None]
        c0, c1, c2, c3 = self.coef[0][i], self.coef[1][i], self.coef[2][i], self.coef[3][i]
        q = c0 + sigma * (c1 + sigma * (c2 + sigma * c3))
        dq = c1 + sigma * (2.0 * c2 + 3.0 * sigma * c3)
        ddq = 2.0 * c2 + 6.0 * sigma * c3
        qd = dq * sd
        qdd = ddq * sd * sd + dq * sdd
        outside = (t_in.ravel() <= 0.0) | (t_in.ravel() >= self.duration)
        qd[outside] = 0.0
        qdd[outside] = 0.0
        shape = t_in.shape + (self.n_joints,)
        return TrajectorySample(t=t_in, q=q.reshape(shape), qd=qd.reshape(shape), qdd=qdd.reshape(shape))

    def figures(self, trace_speed: float) -> PlanFigures:
        """The corners and the evenness of the trace speed (see :class:`PlanFigures`)."""
        speeds = self.corner_speeds
        on = self.trace & ~self.blend
        total = float(self.h[on].sum())
        return PlanFigures(corners=len(speeds), corner_speed=float(min(speeds)) if len(speeds) else None,
                           slow_fraction=float((self.slow_part(0.95 * trace_speed) * self.h)[on].sum() / total)
                           if total > 0 else None, grid=len(self.h) + 1, pieces=self.piece_count)

    def slow_part(self, speed: float) -> np.ndarray:
        """(I,) the fraction of each interval's length where ṡ < ``speed`` (ṡ² is linear in s on an interval)."""
        x0 = self.sd0 ** 2
        x1 = np.maximum(x0 + 2.0 * self.u * self.h, 0.0)
        xt = speed * speed
        with np.errstate(divide="ignore", invalid="ignore"):
            cross = np.clip((xt - x0) / (x1 - x0), 0.0, 1.0)
        part = np.where(x1 > x0, cross, 1.0 - cross)  # rising: below before the crossing; falling: after it
        part = np.where((x0 < xt) & (x1 < xt), 1.0, np.where((x0 >= xt) & (x1 >= xt), 0.0, part))
        return part

    @classmethod
    def from_pieces(cls, pieces: Sequence[Any], waypoint_q: np.ndarray, owner: np.ndarray, stops: np.ndarray,
                    kept: np.ndarray) -> ExactTrajectory:
        """Join the timed pieces (:class:`~sawyer_trace.trajectory.exact.PieceTiming`) of the kept waypoints
        ``kept`` (their rests at ``stops``, indices into ``kept``); ``owner`` (M,) the kept waypoint each waypoint
        is reached with."""
        t_start = 0.0
        cols: dict[str, list] = {k: [] for k in ("t0", "sd0", "u", "h", "trace", "blend", "cap", "s0")}
        coef: list[list[np.ndarray]] = [[], [], [], []]
        kept_times = np.zeros(len(kept))
        corner_speeds: list[float] = []
        table: list[list[np.ndarray]] = [[], [], []]
        s_start = 0.0
        for p, (piece, a) in enumerate(zip(pieces, stops[:-1])):
            s_rel = piece.path.s - piece.path.s[0]
            if piece.table is None:  # constant s̈ on each interval: its knots are the table (exact, s quadratic)
                dt = interval_times(piece.path.h, piece.x)
                knot_t = t_start + np.r_[0.0, np.cumsum(dt)]
                tab = (knot_t - t_start, s_rel, np.sqrt(np.maximum(piece.x, 0.0)))
            else:
                tab = piece.table
                knot_t = t_start + np.interp(s_rel, tab[1], tab[0])
            first = 0 if p == 0 else 1  # the previous piece ended in this state, at rest
            table[0].append(tab[0][first:] + t_start)
            table[1].append(tab[1][first:] + s_start)
            table[2].append(tab[2][first:])
            cols["s0"].append(piece.path.s[:-1] - piece.path.s[0] + s_start)
            s_start += float(s_rel[-1])
            cols["t0"].append(knot_t[:-1])
            cols["sd0"].append(np.sqrt(np.maximum(piece.x[:-1], 0.0)))
            cols["u"].append(piece.u)
            cols["h"].append(piece.path.h)
            cols["trace"].append(piece.samples.trace)
            cols["blend"].append(piece.samples.blend)
            cols["cap"].append(piece.samples.cap)
            for k, c in enumerate((piece.path.c0, piece.path.c1, piece.path.c2, piece.path.c3)):
                coef[k].append(c)
            wk = piece.samples.waypoint_knot
            kept_times[a:a + len(wk)] = knot_t[wk]
            corner_speeds.extend(np.sqrt(np.maximum(piece.x[piece.samples.corner_knot], 0.0)).tolist())
            # a stop inside the path on trace segments on both sides is a corner passed at rest
            if p > 0 and piece.samples.trace[:1].all() and pieces[p - 1].samples.trace[-1:].all():
                corner_speeds.append(0.0)
            t_start = float(table[0][-1][-1])
        intervals = {k: np.concatenate(v) for k, v in cols.items()}
        intervals["table"] = np.stack([np.concatenate(c) for c in table])
        intervals["coef"] = np.stack([np.concatenate(c) for c in coef])
        figures = {"corner_speeds": corner_speeds, "duration": t_start, "pieces": len(pieces)}
        out = cls(waypoint_q, kept_times[owner], kept[stops], intervals, figures)
        out.timed_pieces = list(pieces)
        return out


__all__ = ["CubicPath", "ExactTrajectory", "PlanFigures", "spline_coefficients"]
