"""The tool's geometric path for ``trajectory.kind = "exact"``: the waypoints joined by smooth runs and corner
blends, sampled densely along its arc length.

The path between two rests is a *piece*. Inside a piece every interior waypoint is a vertex with a turning angle
φ (0: straight on). A *corner* is a vertex turning by more than :data:`CORNER_ANGLE`, or one the caller marks
(``kink``: a vertex of the drawn polyline itself, a glyph's or a polygon's); smaller turns are the sampling of a
smooth curve (image boundaries, circles, SVG curves, the membrane's surface). A corner is either

* a **stop**: the piece ends there and the next one starts there (both at rest): trace corners with
  ``corner_tolerance = 0``, and cusps (φ > :data:`CUSP_ANGLE`) always (:func:`corner_stops`); or
* a **blend**: a cubic Bézier tangent to both sides, laid out as the circular arc whose middle passes the
  vertex at :data:`BLEND_AIM` of its tolerance δ (the junction deviation of plotter firmware): radius
  ``r = δ cos(φ/2) / (1 − cos(φ/2))``, tangent length ``L = r tan(φ/2)`` (at most 0.45 of either segment),
  control arms ``4/3 tan(φ/4) r`` along the tangents. Trace corners blend within ``corner_tolerance``, the
  corners of approach and travel within ``travel_corner_tolerance``.

Between corners (and rests) a *run* is the C2 cubic spline through its waypoints in their chord length (two
waypoints: their line), its end slopes the chords' directions where it meets a blend (not-a-knot at a rest); it
passes through every waypoint. The arc length ``s`` of this path (G1: its tangent is continuous inside a piece) is
the trajectory's path parameter; samples lie at every waypoint, at most :data:`LINE_STEP` apart, and on a blend
every :data:`ARC_STEP_ANGLE` of turn (at least :data:`ARC_SAMPLES` intervals). The tool orientation is
interpolated between the waypoints' (normalised linear interpolation of the quaternions) by the polyline
position each sample stands for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

CORNER_ANGLE = math.radians(20.0)
"""A vertex turning by more than this is a corner (reported; a stop with ``corner_tolerance = 0``)."""
CUSP_ANGLE = math.radians(175.0)
"""A vertex turning by more than this (the path doubles back) is always a stop."""
LINE_STEP = 0.001
"""Largest spacing of the samples along a run (m)."""
ARC_STEP_ANGLE = math.radians(3.0)
"""Largest turn between samples along a blend (rad)."""
ARC_SAMPLES = 4
"""Fewest intervals on a blend (and a run of two waypoints has at least two)."""
BLEND_AIM = 0.95
"""A blend is laid out for this fraction of its tolerance (the cubic differs from the circular arc a little)."""
MIN_SEGMENT = 1e-9
"""Segments shorter than this (m) join their neighbours (a repeated waypoint)."""


@dataclass(frozen=True)
class PathSamples:
    """The dense samples of one piece (at rest at both ends), in order along it.

    ``s`` (K,) m arc length from the piece's start; ``position`` (K, 3) m; ``tangent`` (K, 3) unit d position/ds;
    ``quat`` (K, 4) w, x, y, z; ``warm`` (K, nq) joint values interpolated between the waypoints' IK solutions
    (the IK's start and posture target); ``cap`` (K-1,) m/s the tool-speed cap of each interval;
    ``trace`` (K-1,) bool intervals on trace segments; ``blend`` (K-1,) bool intervals on the arc of a corner;
    ``waypoint_knot`` (W,) the sample standing for each waypoint of the piece (a blended corner: its blend's middle);
    ``corner_knot`` the samples of the piece's blended trace corners (their middles).
    """

    s: np.ndarray
    position: np.ndarray
    tangent: np.ndarray
    quat: np.ndarray
    warm: np.ndarray
    cap: np.ndarray
    trace: np.ndarray
    blend: np.ndarray
    waypoint_knot: np.ndarray
    corner_knot: np.ndarray


def turning_angles(position: np.ndarray) -> np.ndarray:
    """(M-2,) turning angle (rad) at each interior vertex of a polyline (M, 3); 0 where a neighbour segment has no
    length."""
    d = np.diff(position, axis=0)
    length = np.linalg.norm(d, axis=1)
    unit = d / np.where(length > 0, length, 1.0)[:, None]
    cos = np.clip(np.einsum("ij,ij->i", unit[:-1], unit[1:]), -1.0, 1.0)
    angle = np.arccos(cos)
    return np.where((length[:-1] > MIN_SEGMENT) & (length[1:] > MIN_SEGMENT), angle, 0.0)


def corner_stops(position: np.ndarray, trace: np.ndarray, corner_tolerance: float,
                 kink: np.ndarray | None = None) -> np.ndarray:
    """(M,) bool: interior waypoints the path stops at for its geometry (cusps; corners of trace segments with
    ``corner_tolerance = 0``)."""
    stops = np.zeros(len(position), dtype=bool)
    if len(position) < 3:
        return stops
    angle = turning_angles(position)
    both_trace = trace[:-1] & trace[1:]
    corner = angle > CORNER_ANGLE
    if kink is not None:
        corner |= kink[1:-1] & (angle > 1e-6)
    stops[1:-1] = (angle > CUSP_ANGLE) | ((corner_tolerance <= 0) & both_trace & corner)
    return stops


def _nlerp(q0: np.ndarray, q1: np.ndarray, f: np.ndarray) -> np.ndarray:
    q1 = np.where((q0 * q1).sum() < 0, -q1, q1)
    q = (1 - f)[:, None] * q0 + f[:, None] * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _run_curve(points: np.ndarray, start_tangent: np.ndarray | None, end_tangent: np.ndarray | None):
    """A smooth run of waypoints as a function of the chord-length parameter u: (u knots, curve, derivative).
    Two points: their line; more: the C2 cubic spline through them, its end slopes the given unit tangents
    (blended corners: the chord's direction) or not-a-knot."""
    u = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    if len(points) == 2:
        d = (points[1] - points[0]) / u[1]
        return u, (lambda x: points[0] + np.asarray(x)[:, None] * d), (lambda x: np.repeat(d[None], len(x), 0))
    bc_start: Any = (1, start_tangent) if start_tangent is not None else "not-a-knot"
    bc_end: Any = (1, end_tangent) if end_tangent is not None else "not-a-knot"
    if len(points) == 3 and (start_tangent is None) != (end_tangent is None):
        bc_start = (1, start_tangent) if start_tangent is not None else (2, np.zeros(3))
        bc_end = (1, end_tangent) if end_tangent is not None else (2, np.zeros(3))
    elif len(points) == 3 and start_tangent is None:
        bc_start = bc_end = (2, np.zeros(3))
    spline = CubicSpline(u, points, bc_type=(bc_start, bc_end), axis=0)
    return u, spline, spline.derivative(1)


def _bezier(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray):
    def curve(x):
        x = np.asarray(x)[:, None]
        return (1 - x) ** 3 * p0 + 3 * (1 - x) ** 2 * x * p1 + 3 * (1 - x) * x * x * p2 + x ** 3 * p3

    def slope(x):
        x = np.asarray(x)[:, None]
        return 3 * (1 - x) ** 2 * (p1 - p0) + 6 * (1 - x) * x * (p2 - p1) + 3 * x * x * (p3 - p2)
    return curve, slope


def _arc_samples(curve, slope, lo: float, hi: float, step: float, turn: float):
    """Samples of a curve on its parameter range [lo, hi] about every ``step`` of arc length (fewer than
    :data:`ARC_SAMPLES` intervals never), with their arc length from ``lo``: (parameter, s)."""
    fine = np.linspace(lo, hi, 257)
    p = curve(fine)
    ds = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(ds)]
    n = max(2, math.ceil(s[-1] / step - 1e-9), math.ceil(turn / ARC_STEP_ANGLE))
    target = np.linspace(0.0, s[-1], n + 1)
    return np.interp(target, s, fine), target


def sample_piece(position: np.ndarray, quat: np.ndarray, q: np.ndarray, trace: np.ndarray, cap: np.ndarray,
                 kink: np.ndarray, corner_tolerance: float, travel_tolerance: float) -> PathSamples:
    """The dense samples of one piece: waypoints ``position`` (W, 3), ``quat`` (W, 4), their IK solutions ``q``
    (W, nq); per segment ``trace`` (W-1,) bool and the tool-speed ``cap`` (W-1,) m/s; ``kink`` (W,) bool waypoints
    that are corners whatever their turn. Tolerances in m (see the module)."""
    w = len(position)
    d = np.diff(position, axis=0)
    length = np.linalg.norm(d, axis=1)
    unit = d / length[:, None]
    chord_u = np.r_[0.0, np.cumsum(length)]  # the polyline position of every waypoint
    angle = np.zeros(w)
    angle[1:-1] = turning_angles(position)
    corner = np.zeros(w, dtype=bool)
    corner[1:-1] = (angle[1:-1] > CORNER_ANGLE) | (kink[1:-1] & (angle[1:-1] > 1e-6))
    both_trace = np.zeros(w, dtype=bool)
    both_trace[1:-1] = trace[:-1] & trace[1:]
    delta = np.where(both_trace, corner_tolerance, travel_tolerance)
    # each corner's blend: a cubic Bezier between the points at distance L before and after it on the runs,
    # as close to the arc of radius r tangent to both chords as a cubic comes (control arms 4/3 tan(phi/4) r)
    tangent_len = np.zeros(w)
    for v in np.flatnonzero(corner):
        half = 0.5 * angle[v]
        r = BLEND_AIM * delta[v] * math.cos(half) / max(1.0 - math.cos(half), 1e-300)
        tangent_len[v] = min(r * math.tan(half), 0.45 * length[v - 1], 0.45 * length[v])
    ends = np.r_[0, np.flatnonzero(corner), w - 1]
    runs = []
    for a, b in zip(ends[:-1], ends[1:]):
        start_t = unit[a] if corner[a] else None
        end_t = unit[b - 1] if corner[b] else None
        runs.append((a, b, *_run_curve(position[a:b + 1], start_t, end_t)))
    elements = []  # (curve, slope, lo, hi, polyline position at lo and hi, segment at lo/hi, blend?, turn)
    for k, (a, b, u, curve, slope) in enumerate(runs):
        lo = tangent_len[a] if corner[a] else 0.0
        hi = u[-1] - (tangent_len[b] if corner[b] else 0.0)
        elements.append((curve, slope, lo, hi, chord_u[a], u, False, 0.0, a))
        if k + 1 < len(runs):
            v = b
            p0 = curve(np.array([hi]))[0]
            t0 = slope(np.array([hi]))[0]
            t0 = t0 / np.linalg.norm(t0)
            nxt = runs[k + 1]
            p3 = nxt[3](np.array([tangent_len[v]]))[0]
            t3 = nxt[4](np.array([tangent_len[v]]))[0]
            t3 = t3 / np.linalg.norm(t3)
            r = tangent_len[v] / math.tan(0.5 * angle[v])
            arm = 4.0 / 3.0 * math.tan(0.25 * angle[v]) * r
            bc, bs = _bezier(p0, p0 + arm * t0, p3 - arm * t3, p3)
            elements.append((bc, bs, 0.0, 1.0, chord_u[v] - tangent_len[v], np.array([0.0, 2 * tangent_len[v]]),
                             bool(both_trace[v]), float(angle[v]), v))
    s_parts, p_parts, t_parts, f_parts, blend_parts = [], [], [], [], []
    waypoint_knot = np.zeros(w, dtype=int)
    corner_knots = []
    s0, count = 0.0, 0
    for curve, slope, lo, hi, u_start, u, is_blend, turn, first in elements:
        if is_blend or turn > 0:
            par, s = _arc_samples(curve, slope, lo, hi, LINE_STEP, turn)
            m = len(par) - 1
            if m % 2:  # even: the middle is a sample (where the corner's waypoint is reached)
                par, s = _arc_samples(curve, slope, lo, hi, s[-1] / (m + 1) * (1 + 1e-9), turn)
            along = u_start + (par - lo) * (u[-1] - u[0]) / (hi - lo)
        else:
            # the waypoints of the run are samples (their own parameter values), the spans between subdivided
            knots = np.r_[lo, u[(u > lo + 1e-12) & (u < hi - 1e-12)], hi]
            pieces = [np.linspace(x0, x1, max(1, math.ceil((x1 - x0) / LINE_STEP - 1e-9)) + 1)[:-1]
                      for x0, x1 in zip(knots[:-1], knots[1:])]
            par = np.r_[np.concatenate(pieces), hi]
            if len(par) == 2:
                par = np.linspace(lo, hi, 3)
            pts = curve(par)
            s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
            along = u_start + par
        start = 0 if count == 0 else 1
        pos = curve(par)
        tan = slope(par)
        tan = tan / np.linalg.norm(tan, axis=1, keepdims=True)
        s_parts.append(s0 + s[start:])
        p_parts.append(pos[start:])
        t_parts.append(tan[start:])
        f_parts.append(along[start:])
        blend_parts.append(np.full(len(par) - start, is_blend))
        if turn > 0:
            mid = count + (len(par) - 1) // 2 - start
            waypoint_knot[first] = mid
            if is_blend:
                corner_knots.append(mid)
        else:
            for j in range(first, first + len(u)):
                hit = np.flatnonzero(np.isclose(par, u[j - first], rtol=0, atol=1e-12))
                if len(hit) and not (j > first and corner[j] and j < w - 1 and j == first + len(u) - 1):
                    waypoint_knot[j] = count + int(hit[0]) - start
        count += len(par) - start
        s0 += s[-1]
    s = np.concatenate(s_parts)
    along = np.clip(np.concatenate(f_parts), 0.0, chord_u[-1])
    seg = np.clip(np.searchsorted(chord_u, along, side="right") - 1, 0, w - 2)
    frac = np.clip((along - chord_u[seg]) / length[seg], 0.0, 1.0)
    blend_point = np.concatenate(blend_parts)
    quat_out = np.empty((len(s), 4))
    warm = (1 - frac)[:, None] * q[seg] + frac[:, None] * q[seg + 1]
    for k in np.unique(seg):
        mask = seg == k
        quat_out[mask] = _nlerp(quat[k], quat[k + 1], frac[mask])
    interval_seg = seg[1:]  # an interval belongs to the segment of its far end
    blend = blend_point[1:]  # intervals ending on a corner's blend lie on it
    return PathSamples(s=s, position=np.concatenate(p_parts), tangent=np.concatenate(t_parts), quat=quat_out,
                       warm=warm, cap=cap[interval_seg], trace=trace[interval_seg], blend=blend,
                       waypoint_knot=waypoint_knot, corner_knot=np.array(corner_knots, dtype=int))
