"""The tool's geometric path for ``trajectory.kind = "exact"``: the waypoints joined by smooth runs and corner
blends, sampled densely along its arc length.

The path between two rests is a *piece*. Inside a piece every interior waypoint is a vertex with a turning angle
φ (0: straight on). A *corner* is a vertex turning by more than :data:`CORNER_ANGLE`, or one the caller marks
(``kink``: a vertex of the drawn polyline itself, a glyph's or a polygon's); smaller turns are the sampling of a
smooth curve (image boundaries, circles, SVG curves, the membrane's surface). A corner is either

* a **stop**: the piece ends there and the next one starts there (both at rest): trace corners with
  ``corner_tolerance = 0`` or turning by more than ``corner_stop_angle``, and cusps (φ > :data:`CUSP_ANGLE`)
  always (:func:`corner_stops`); or
* a **blend**: a cubic Bézier ``P0, V, V, P3`` from the point ``P0`` a tangent length ``L`` before the vertex
  ``V`` to the point ``P3`` as far after it, both inner control points on the vertex. Its curvature is 0 at
  both ends, as the chords' (``B″ ∥ B′`` there), so the path is curvature-continuous and the joint accelerations
  do not jump where a blend begins and ends. Its middle ``V + L (t₃ − t₀) / 8`` passes the vertex at
  ``L sin(φ/2) / 4``: ``L = 4 · BLEND_AIM · δ / sin(φ/2)`` puts it at :data:`BLEND_AIM` of its tolerance δ (the
  junction deviation of plotter firmware), at most 0.45 of either segment. It turns fastest at its middle,
  peak curvature ``(2/3) tan²(φ/2) / d`` at the distance ``d`` from the vertex. Trace corners blend within
  ``corner_tolerance``, the corners of approach and travel within ``travel_corner_tolerance``.

Between corners (and rests) a *run* is the C2 cubic spline through its waypoints in their chord length (two
waypoints: their line), its end slopes the chords' directions where it meets a blend (not-a-knot at a rest); it
passes through every waypoint. The arc length ``s`` of this path (G1 inside a piece: its tangent is continuous; G2
where a blend meets a straight run: its curvature too) is
the trajectory's path parameter; samples lie at every waypoint, at most :data:`LINE_STEP` apart, and on a blend
evenly in ``s / LINE_STEP + θ / ARC_STEP_ANGLE`` (θ the turn), so that none is longer than :data:`LINE_STEP`
nor turns more than :data:`ARC_STEP_ANGLE`. The tool orientation is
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
BLEND_AIM = 0.95
"""A blend passes its corner at this fraction of its tolerance (the rest: the IK's residual, q(s) between samples)."""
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
                 kink: np.ndarray | None = None, stop_angle: float = CUSP_ANGLE,
                 travel_stop_angle: float = CUSP_ANGLE) -> np.ndarray:
    """(M,) bool: interior waypoints the path stops at for its geometry (cusps; corners of trace segments with
    ``corner_tolerance = 0`` or turning by more than ``stop_angle`` rad; other corners turning by more than
    ``travel_stop_angle`` rad)."""
    stops = np.zeros(len(position), dtype=bool)
    if len(position) < 3:
        return stops
    angle = turning_angles(position)
    both_trace = trace[:-1] & trace[1:]
    corner = angle > CORNER_ANGLE
    if kink is not None:
        corner |= kink[1:-1] & (angle > 1e-6)
    limit = np.where(both_trace, stop_angle, travel_stop_angle)
    stops[1:-1] = (angle > CUSP_ANGLE) | (corner & (angle > limit)) | (both_trace & corner & (corner_tolerance <= 0))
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


def _arc_samples(curve, slope, lo: float, hi: float, step: float, turn: float, count: int | None = None):
    """Samples of a curve on its parameter range [lo, hi], with their arc length from ``lo``: (parameter, s).
    They are even in ``s / step + θ / ARC_STEP_ANGLE`` (θ the tangent's turn so far), so that no interval is
    longer than ``step`` nor turns more than :data:`ARC_STEP_ANGLE` (a blend turns fastest at its middle);
    ``count`` intervals if given, else the fewest that do (never under 2)."""
    fine = np.linspace(lo, hi, 1025)
    p = curve(fine)
    ds = np.linalg.norm(np.diff(p, axis=0), axis=1)
    tangent = slope(fine)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    dtheta = np.arccos(np.clip(np.einsum("ij,ij->i", tangent[1:], tangent[:-1]), -1.0, 1.0))
    measure = np.r_[0.0, np.cumsum(ds / step + dtheta / ARC_STEP_ANGLE)]
    n = count if count is not None else max(2, math.ceil(measure[-1] - 1e-9), math.ceil(turn / ARC_STEP_ANGLE))
    par = np.interp(np.linspace(0.0, measure[-1], n + 1), measure, fine)
    pts = curve(par)
    return par, np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]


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
    # each corner's blend: a cubic Bezier between the points at distance L before and after it on the runs, its
    # inner control points L along their tangents (on the vertex, between chords): no curvature at its ends
    tangent_len = np.zeros(w)
    for v in np.flatnonzero(corner):
        half = 0.5 * angle[v]
        tangent_len[v] = min(4.0 * BLEND_AIM * delta[v] / math.sin(half), 0.45 * length[v - 1], 0.45 * length[v])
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
            arm = tangent_len[v]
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
                par, s = _arc_samples(curve, slope, lo, hi, LINE_STEP, turn, count=m + 1)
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
