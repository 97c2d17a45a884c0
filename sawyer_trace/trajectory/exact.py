"""``trajectory.kind = "exact"``: the tool on the geometric path itself, timed time-optimally along it.

1. **The path** (:mod:`~sawyer_trace.trajectory.geometry`): the reachable waypoints, cut into pieces at every
   rest (the ends, touch-down and lift-off, switches between tracing and moving, the pen's force ramps, corners
   with ``corner_tolerance = 0``, cusps), joined by splines through them and blends at their corners, sampled
   densely along its arc length s.
2. **The joint path q(s)**: the IK of every sample (batched Newton steps of the plan's IK problem, started from
   and drawn towards the joint values interpolated between the waypoints' solutions, to a 0.1 µm residual),
   joined by the C2 cubic spline through them whose end slopes are the solutions' own: the pseudo-inverse of the
   arm's Jacobian applied to the path's tangent (and orientation rate), plus the null-space part of the
   solutions' differences there. C2 in s (q″ does not jump at a sample, so neither does q̈ where the timing is smooth);
   the tool leaves the path between samples by far less than a micrometre.
3. **The timing s(t)** (:mod:`~sawyer_trace.trajectory.topp`): time-optimal from rest to rest on each piece
   under each joint's velocity limit (|q′| ṡ ≤ v_max), acceleration limit (|q′ s̈ + q″ ṡ²| ≤ a_max, at both
   ends of every interval), torque limit (MuJoCo's inverse dynamics along the path, ``a(s) s̈ + b(s) ṡ² + c(s)``
   within ``torque_fraction`` of the effort limit, at both ends), the tool-speed cap (ṡ ≤ ``trace_speed`` on
   trace segments, ``travel_speed`` elsewhere; s is the tool's arc length) and the pen's ramp durations (a cap
   of length / minimum duration on those segments). The limits are aimed at :data:`LIMIT_MARGIN` of their value,
   and every timed piece is checked between its grid points as it will be sampled
   (:mod:`~sawyer_trace.trajectory.sampled`), its bound lowered where it passes a limit there.
4. **Jerk** (``trajectory.jerk_limit`` > 0, :mod:`~sawyer_trace.trajectory.jerk`): the optimal profile's
   speed is lowered until the joint jerk between grid points stays within the bound.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial import cKDTree

from sawyer_trace.errors import UserError
from sawyer_trace.ik import PathIK
from sawyer_trace.ik.batched import BatchedQP
from sawyer_trace.ik.problem import pose_targets
from sawyer_trace.model import Robot
from sawyer_trace.reference import PolylineReference
from sawyer_trace.rotations import relative_rotation_vectors
from sawyer_trace.scenario import IKConfig, TrajectoryConfig
from sawyer_trace.trajectory.geometry import (
    CUSP_ANGLE,
    MIN_SEGMENT,
    PathSamples,
    corner_stops,
    sample_piece,
    turning_angles,
)
from sawyer_trace.trajectory.jerk import TIME_STEP, sliding_min, smooth_profile, uniform_slowdown, window
from sawyer_trace.trajectory.path import CubicPath, ExactTrajectory, spline_coefficients
from sawyer_trace.trajectory.sampled import sampled_jerk, sampled_ratios
from sawyer_trace.trajectory.spline import rest_points
from sawyer_trace.trajectory.topp import interval_times, solve, static_bounds

LIMIT_MARGIN = 0.98
"""The timing aims at this fraction of each joint limit (the constraints hold on the grid; between grid points
the path's slope changes a little)."""
DENSE_POSITION_TOLERANCE = 1e-7
"""Position residual (m) of the dense samples' IK."""
DENSE_ITERATIONS = 30
JERK_ROUNDS = 6
"""Rounds of lowering the bounds where the smoothed profile breaks a limit (then a uniform slow-down)."""
CHECK_ROUNDS = 6
"""The same without a jerk bound, where the sampled optimum passes a limit between grid points."""
JERK_AIM = 0.98
"""The sampled check holds the jerk within this fraction of ``trajectory.jerk_limit`` (the plan is sampled
between the check's points)."""
JERK_SHARE = 0.7
"""The share of ``trajectory.jerk_limit`` the path's own part of the jerk (q‴ ṡ³) may take; the rest is left to
the timing's (3 q″ ṡ s̈ + q′ s⃛, bounded by smoothing the profile)."""


@dataclass(frozen=True)
class Limits:
    """What the timing is held within: ``velocity`` (n,) rad/s, ``acceleration`` (n,) rad/s², ``torque`` (n,) N·m
    (inf: none), the tool speeds ``trace_speed`` and ``travel_speed`` m/s, ``jerk`` rad/s³ (0: none)."""

    velocity: np.ndarray
    acceleration: np.ndarray
    torque: np.ndarray
    trace_speed: float
    travel_speed: float
    jerk: float = 0.0


def _dense_ik(robot: Robot, ik_config: IKConfig, samples: PathSamples) -> np.ndarray:
    """IK of every sample (K, nq): batched Newton steps from ``samples.warm``, drawn towards it."""
    config = dataclasses.replace(ik_config, position_tolerance=DENSE_POSITION_TOLERANCE,
                                 orientation_tolerance_deg=1e-5, compiled=False, batched=True)
    solver = PathIK(robot, config)
    problem, chain = solver.problem, solver.chain
    targets, mats, directions = pose_targets(samples.position, samples.quat)
    warm = samples.warm
    if chain is None:
        result = solver.solve_path_sequential(samples.position, samples.quat, warm[0])
        if len(result.q) != len(warm):
            raise UserError("the exact path is unreachable between two waypoints; use trajectory.kind = \"quintic\"",
                            field="trajectory.kind")
        return result.q
    qp = BatchedQP(problem, chain)
    q, converged, _, pos_err, _ = qp.newton(warm, targets[:, 4:], mats.reshape(-1, 3, 3), directions,
                                            warm[:, problem.arm], DENSE_ITERATIONS)
    if not converged.all():
        k = int(np.flatnonzero(~converged)[0])
        if pos_err[k] > 1e-5:
            raise UserError(f"the exact path is unreachable near {np.round(samples.position[k], 4).tolist()} "
                            f"(IK residual {pos_err[k] * 1e3:.3f} mm between two waypoints); "
                            "use trajectory.kind = \"quintic\"", field="trajectory.kind")
    return q


def _end_slopes(robot: Robot, ik_config: IKConfig, samples: PathSamples, q: np.ndarray) -> np.ndarray:
    """dq/ds (2, nq) at the piece's first and last sample (the C2 spline's clamped ends): J⁺ (tangent,
    orientation rate) plus the null-space part of the one-sided differences of the solutions there."""
    solver = PathIK(robot, ik_config)
    arm = solver.problem.arm
    ends = [0, -1]
    ds = np.diff(samples.s)[ends]
    fd = np.zeros((2, q.shape[1]))
    fd[:, arm] = np.stack([q[1, arm] - q[0, arm], q[-1, arm] - q[-2, arm]]) / ds[:, None]
    if solver.chain is None:
        return fd
    quat = samples.quat
    omega = relative_rotation_vectors(np.stack([quat[0], quat[1], quat[-2], quat[-1]]))[[0, 2]] / ds[:, None]
    _, _, jac = solver.chain.site(q[ends])
    assert jac is not None
    pinv = np.linalg.pinv(jac)  # (2, n, 6)
    v = np.concatenate([samples.tangent[ends], omega], axis=1)
    out = np.zeros_like(fd)
    null = fd[:, arm] - np.einsum("kij,kjl,kl->ki", pinv, jac, fd[:, arm])
    out[:, arm] = np.einsum("kij,kj->ki", pinv, v) + null
    return out


class TorqueModel:
    """τ along a path as ``a(s) s̈ + b(s) ṡ² + c(s)`` by MuJoCo's inverse dynamics on the robot's model (joint
    damping left out: it is linear in ṡ, not of this form, and small; the margin covers it)."""

    def __init__(self, model: mujoco.MjModel):
        self.model = _undamped(model)
        self.data = mujoco.MjData(self.model)

    def coefficients(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> tuple[np.ndarray, ...]:
        """(a, b, c) each (K, nv) for the configurations ``q`` (K, nq), slopes dq/ds and curvatures d²q/ds²."""
        m, d = self.model, self.data
        k = len(q)
        out = np.empty((3, k, m.nv))
        zero = np.zeros(m.nv)
        for i in range(k):
            d.qpos[:] = q[i]
            d.qvel[:] = zero
            d.qacc[:] = zero
            mujoco.mj_inverse(m, d)
            out[2, i] = d.qfrc_inverse
            d.qacc[:] = dq[i]
            mujoco.mj_inverse(m, d)
            out[0, i] = d.qfrc_inverse - out[2, i]
            d.qvel[:] = dq[i]
            d.qacc[:] = ddq[i]
            mujoco.mj_inverse(m, d)
            out[1, i] = d.qfrc_inverse - out[2, i]
        return out[0], out[1], out[2]

    def knot_coefficients(self, q: np.ndarray, dq: np.ndarray, ddq_start: np.ndarray, ddq_end: np.ndarray):
        """(a, b, c) at the starts and at the ends of the intervals of a C1 path: ``q`` and ``dq`` (K, nq) at its
        knots, ``ddq_start`` / ``ddq_end`` (K-1, nq) the curvature on either side. Three ``mj_inverse`` per knot
        (c; a = M q′; the velocity product), and b = M q″ + (the velocity product) on each side, with M from the
        same pass: half the calls of :meth:`coefficients` at both ends of every interval."""
        m, d = self.model, self.data
        k, nv = len(q), m.nv
        c, a, quad = np.empty((3, k, nv))
        mass = np.empty((k, nv, nv))
        zero = np.zeros(nv)
        for i in range(k):
            d.qpos[:] = q[i]
            d.qvel[:] = zero
            d.qacc[:] = zero
            mujoco.mj_inverse(m, d)
            c[i] = d.qfrc_inverse
            mujoco.mj_fullM(m, d, mass[i])
            d.qacc[:] = dq[i]
            mujoco.mj_inverse(m, d)
            a[i] = d.qfrc_inverse - c[i]
            d.qvel[:] = dq[i]
            d.qacc[:] = zero
            mujoco.mj_inverse(m, d)
            quad[i] = d.qfrc_inverse - c[i]
        b0 = np.einsum("kij,kj->ki", mass[:-1], ddq_start) + quad[:-1]
        b1 = np.einsum("kij,kj->ki", mass[1:], ddq_end) + quad[1:]
        return (a[:-1], b0, c[:-1]), (a[1:], b1, c[1:])


def _undamped(model: mujoco.MjModel) -> mujoco.MjModel:
    copy = model.__copy__()
    copy.dof_damping[:] = 0.0
    copy.dof_frictionloss[:] = 0.0
    copy.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    return copy


def constraint_rows(path: CubicPath, limits: Limits, torque: TorqueModel | None, joints: np.ndarray):
    """The constraint rows of every interval (see :func:`sawyer_trace.trajectory.topp.solve`)."""
    return _rows(path, limits, torque, joints)[:4]


def _rows(path: CubicPath, limits: Limits, torque: TorqueModel | None, joints: np.ndarray):
    """:func:`constraint_rows` and the torque coefficients at the intervals' ends with their limits
    (``((a, b, c) at the starts, (a, b, c) at the ends)``, the limit (R,)), or None, None without them."""
    dq0, ddq0, dq1, ddq1 = path.end_derivatives()
    h = path.h[:, None]
    amax = limits.acceleration[joints] * LIMIT_MARGIN
    # accelerations at the interval's start (x_i, u_i) and end (x_i + 2Δu_i, u_i)
    a_rows = [dq0[:, joints], dq1[:, joints] + 2.0 * h * ddq1[:, joints]]
    b_rows = [ddq0[:, joints], ddq1[:, joints]]
    bound = [np.broadcast_to(amax, a_rows[0].shape)] * 2
    c_rows = [np.zeros_like(a_rows[0])] * 2
    ends, torque_limit = [], None
    if torque is not None:
        limit = limits.torque[joints] * LIMIT_MARGIN
        finite = np.isfinite(limit)
        if finite.any():
            cols = joints[finite]
            torque_limit = limits.torque[cols]
            both = torque.knot_coefficients(path.knots(), path.knot_slopes(), ddq0, ddq1)
            for (ta, tb, tc), shift in zip(both, (False, True)):
                ta, tb, tc = ta[:, cols], tb[:, cols], tc[:, cols]
                ends.append((ta, tb, tc))
                a_rows.append(ta + (2.0 * h * tb if shift else 0.0))
                b_rows.append(tb)
                c_rows.append(tc)
                bound.append(np.broadcast_to(limit[finite], ta.shape))
    a = np.concatenate(a_rows, axis=1)
    b = np.concatenate(b_rows, axis=1)
    c = np.concatenate(c_rows, axis=1)
    bnd = np.concatenate(bound, axis=1)
    return a, b, -bnd - c, bnd - c, (tuple(ends) if ends else None), torque_limit


def speed_bounds(path: CubicPath, caps: np.ndarray, limits: Limits, joints: np.ndarray) -> np.ndarray:
    """(K,) the bound on ṡ² at every sample: the joint speeds, the tool-speed caps of its intervals and, with a
    jerk bound, the path's own bending (q‴ ṡ³ within :data:`JERK_SHARE` of the bound)."""
    dq = path.knot_slopes()[:, joints]
    vmax = limits.velocity[joints] * LIMIT_MARGIN
    with np.errstate(divide="ignore"):
        joint_cap = np.min(np.where(np.abs(dq) > 0, vmax / np.abs(dq), np.inf), axis=1)
    tool = np.minimum(np.r_[caps, np.inf], np.r_[np.inf, caps])
    cap = np.minimum(joint_cap, tool)
    if limits.jerk > 0:
        # the path's own part of the jerk, q‴ ṡ³ (q‴ = 6 c3 on an interval): ṡ ≤ (J / |q‴|)^(1/3)
        third = 6.0 * np.abs(path.c3[:, joints]).max(axis=1)
        with np.errstate(divide="ignore"):
            jerk_cap = np.where(third > 0, np.cbrt(limits.jerk * JERK_SHARE / third), np.inf)
        cap = np.minimum(cap, np.minimum(np.r_[jerk_cap, np.inf], np.r_[np.inf, jerk_cap]))
    return cap ** 2


def _excess_per_knot(x: np.ndarray, u: np.ndarray, a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                     x_max: np.ndarray) -> np.ndarray:
    """(K,) per knot the worst ratio of a speed bound or of an adjacent interval's row to its limit."""
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(x_max > 0, x / x_max, np.where(x > 0, np.inf, 0.0))
        value = a * u[:, None] + b * x[:-1, None]
        room = np.where(value >= 0, hi, -lo)
        rows = np.where(room > 0, np.abs(value) / room, np.where(np.abs(value) > 0, np.inf, 0.0)).max(axis=1)
    return np.maximum(speed, np.maximum(np.r_[rows, 0.0], np.r_[0.0, rows]))


def _excess(path: CubicPath, x: np.ndarray, u: np.ndarray, a: np.ndarray, b: np.ndarray, lo: np.ndarray,
            hi: np.ndarray, x_max: np.ndarray) -> float:
    """The uniform slow-down factor k ≥ 1 that brings a profile back within its rows and speed bounds (a row
    ``lo ≤ a u + b x ≤ hi`` with c folded into the bounds scales as 1/k² in its a u + b x part; bounded by the
    worst ratio, a conservative factor)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(x_max > 0, x / x_max, np.where(x > 0, np.inf, 0.0))
    value = a * u[:, None] + b * x[:-1, None]
    # torque rows are centred on −c (their bounds are ±τ − c): the dynamic part must fit the nearer side
    room = np.where(value >= 0, hi, -lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(room > 0, np.abs(value) / room, np.where(np.abs(value) > 0, np.inf, 0.0))
    worst = max(float(speed.max(initial=0.0)), float(ratio.max(initial=0.0)))
    return float(np.sqrt(worst)) if np.isfinite(worst) else 1.0


@dataclass(frozen=True)
class PieceTiming:
    """One piece: its :class:`CubicPath`, samples, x = ṡ² (K,), u = s̈ (K-1,)."""

    path: CubicPath
    samples: PathSamples
    x: np.ndarray
    u: np.ndarray
    #: with a jerk bound: the smoothed profile on a fine time grid (t, s, ṡ), which the trajectory follows
    table: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def knot_table(path: CubicPath, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The table (t, s from the piece's start, ṡ) of a profile with constant s̈ on each interval: its knots."""
    dt = interval_times(path.h, x)
    return np.r_[0.0, np.cumsum(dt)], path.s - path.s[0], np.sqrt(np.maximum(x, 0.0))


def time_piece(robot: Robot, ik_config: IKConfig, samples: PathSamples, limits: Limits,
               torque: TorqueModel | None, joints: np.ndarray) -> PieceTiming:
    """Dense IK, q(s) and its time-optimal timing for one piece, within the limits wherever it is sampled
    (:mod:`~sawyer_trace.trajectory.sampled`: where the sampled trajectory passes a limit between grid points,
    the bound on ṡ² is lowered at the knots around it and the timing solved again; a uniform slow-down after
    :data:`CHECK_ROUNDS`)."""
    q = _dense_ik(robot, ik_config, samples)
    dq = _end_slopes(robot, ik_config, samples, q)
    path = CubicPath(samples.s, *spline_coefficients(samples.s, q, dq))
    a, b, lo, hi, torque_ends, torque_limit = _rows(path, limits, torque, joints)
    free = speed_bounds(path, samples.cap, limits, joints)
    x_max = free.copy()
    x_max[0] = x_max[-1] = 0.0

    def ratios(x, table):
        return sampled_ratios(path, knot_table(path, x) if table is None else table, limits, joints,
                              torque_ends, torque_limit, samples.cap)

    x, u = solve(path.h, a, b, lo, hi, x_max)
    table = None
    jerk_ratio = 0.0  # the smoothed table's sampled jerk over its aim (no table: no bound to hold)
    width = window(path, x, u, limits.jerk, joints) if limits.jerk > 0 else 0.0
    if width > TIME_STEP:
        # the optimum again under the bounds eroded by the window's reach, then averaged over the window
        static = static_bounds(a, b, lo, hi)
        knot_bound = np.minimum(free, np.minimum(np.r_[static, np.inf], np.r_[np.inf, static]))
        for _ in range(JERK_ROUNDS):
            reach = 0.5 * width * float(np.sqrt(x.max()))
            eroded = sliding_min(path.s, knot_bound, reach)
            eroded[0] = eroded[-1] = 0.0
            x, u = solve(path.h, a, b, lo, hi, eroded)
            x, u, table = smooth_profile(path, x, u, width)
            ratio = np.maximum(_excess_per_knot(x, u, a, b, lo, hi, x_max), ratios(x, table))
            over = ratio > 1.0 + 1e-9  # (a profile at its bound is at it to rounding)
            jerk_ratio = sampled_jerk(path, table, joints) / (JERK_AIM * limits.jerk)
            if not over.any() and jerk_ratio <= 1.0:
                break
            # where the smoothed profile breaks a limit, lower the bound there (x scales as 1/k²); where its
            # jerk passes the bound (the window was set from the first profile's jumps), widen the window
            knot_bound = np.where(over, knot_bound / (1.1 * ratio), knot_bound)
            width *= min(max(1.0, 1.05 * jerk_ratio), 2.0)  # at most doubled a round (then the slow-down)
    else:
        for _ in range(CHECK_ROUNDS):
            ratio = ratios(x, None)
            over = ratio > 1.0
            if not over.any():
                break
            x_max = np.where(over, np.minimum(x_max, x / (1.02 * ratio)), x_max)
            x, u = solve(path.h, a, b, lo, hi, x_max)
    worst = float(ratios(x, table).max())
    factor = max(_excess(path, x, u, a, b, lo, hi, x_max) if table is not None else 1.0,
                 float(np.sqrt(worst)) if np.isfinite(worst) else 1.0,
                 float(np.cbrt(jerk_ratio)))  # the last round's table, the one kept
    if factor > 1.0 + 1e-9:
        x, u, table = uniform_slowdown(x, u, table, factor * (1.0 + 1e-6))
    return PieceTiming(path=path, samples=samples, x=x, u=u, table=table)


def exact_trajectory(robot: Robot, ik_config: IKConfig, config: TrajectoryConfig, waypoint_q: np.ndarray,
                     position: np.ndarray, quat: np.ndarray, trace_segment: np.ndarray, limits: Limits,
                     min_durations: np.ndarray | None = None,
                     rests: np.ndarray | None = None, kinks: np.ndarray | None = None,
                     progress: Callable[[int], None] | None = None) -> ExactTrajectory:
    """The exact trajectory through the reachable waypoints (see the module): ``waypoint_q`` (M, nq) their IK
    solutions, ``position`` (M, 3), ``quat`` (M, 4), ``trace_segment`` (M-1,) bool; ``min_durations`` (M-1,) s and
    ``rests`` (M,) bool of the pen's ramps; ``kinks`` (M,) bool waypoints that are corners of the exact shape
    (:func:`reference_kinks`) whatever their turn; ``progress`` is told the waypoints timed so far after each
    piece."""
    waypoint_q = np.asarray(waypoint_q, dtype=float)
    position = np.asarray(position, dtype=float)
    m = len(position)
    length = np.linalg.norm(np.diff(position, axis=0), axis=1)
    # repeated points: a waypoint at its predecessor's position joins it (reached at the same time)
    distinct = np.r_[True, length > MIN_SEGMENT]
    kept = np.flatnonzero(distinct)
    owner = np.cumsum(distinct) - 1
    if len(kept) < 2:
        raise UserError("the path has no length: nothing to move along", field="source")
    trace = np.logical_and.reduceat(trace_segment, kept[:-1]) if len(kept) < m else trace_segment.copy()
    seg_len = np.linalg.norm(np.diff(position[kept], axis=0), axis=1)
    cap = np.where(trace, limits.trace_speed, limits.travel_speed)
    stop = np.zeros(len(kept), dtype=bool)
    stop[rest_points(trace)] = True
    if min_durations is not None:
        spans = np.maximum.reduceat(np.r_[np.asarray(min_durations, dtype=float), 0.0], kept)[:-1]
        cap = np.where(spans > 0, np.minimum(cap, seg_len / np.where(spans > 0, spans, 1.0)), cap)
    if rests is not None:
        stop |= np.logical_or.reduceat(np.asarray(rests, dtype=bool), kept)
    kink = np.zeros(len(kept), dtype=bool) if kinks is None else np.logical_or.reduceat(np.asarray(kinks), kept)
    # the stop angles are the jerk bound's: without it a blend is passed as fast as its curvature allows
    bound = config.jerk_limit > 0
    stop |= corner_stops(position[kept], trace, config.corner_tolerance, kink,
                         math.radians(config.corner_stop_angle) if bound else CUSP_ANGLE,
                         math.radians(config.travel_corner_stop_angle) if bound else CUSP_ANGLE)
    stop[[0, -1]] = True
    stops = np.flatnonzero(stop)
    arm = PathIK(robot, ik_config).problem.arm
    torque = TorqueModel(robot.model) if config.torque_fraction > 0 else None
    pieces = []
    for a, b in zip(stops[:-1], stops[1:]):
        samples = sample_piece(position[kept[a:b + 1]], quat[kept[a:b + 1]], waypoint_q[kept[a:b + 1]],
                               trace[a:b], cap[a:b], kink[a:b + 1], config.corner_tolerance,
                               config.travel_corner_tolerance)
        pieces.append(time_piece(robot, ik_config, samples, limits, torque, arm))
        if progress is not None:
            progress(int(kept[b]) + 1)
    return ExactTrajectory.from_pieces(pieces, waypoint_q, owner, stops, kept)


KINK_ANGLE = math.radians(2.0)
"""A waypoint on a vertex of the reference polyline that turns by more than this is a corner of the exact shape
(a glyph's vertex), whatever its turn in the waypoints."""


def reference_kinks(reference: object, position: np.ndarray) -> np.ndarray:
    """(M,) bool: the waypoints ``position`` that lie on a vertex of a :class:`~sawyer_trace.reference.
    PolylineReference` where it turns by more than :data:`KINK_ANGLE` (none for other references)."""
    out = np.zeros(len(position), dtype=bool)
    if not isinstance(reference, PolylineReference):
        return out
    vertices, turns = [], []
    for line, closed in zip(reference.boundaries, reference.closed):
        line = np.asarray(line, dtype=float)
        if len(line) < 3:
            continue
        ring = np.vstack([line[-1:], line, line[:1]]) if closed else line
        angle = turning_angles(ring)
        if not closed:
            angle = np.r_[0.0, angle, 0.0]
        vertices.append(line)
        turns.append(angle)
    if not vertices:
        return out
    tree = cKDTree(np.concatenate(vertices))
    turn = np.concatenate(turns)
    for k, hits in enumerate(tree.query_ball_point(position, 1e-7)):  # a polyline may pass a point twice
        out[k] = bool(hits) and float(turn[hits].max()) > KINK_ANGLE
    return out


def torque_limits(robot: Robot, fraction: float) -> np.ndarray:
    """(nv,) N·m: ``fraction`` of each joint's effort limit (inf where it has none)."""
    effort = np.asarray(robot.effort_limits, dtype=float)
    return np.where(np.isfinite(effort) & (effort > 0), effort * fraction, np.inf) if fraction > 0 else \
        np.full(len(effort), np.inf)


__all__ = ["LIMIT_MARGIN", "Limits", "PieceTiming", "TorqueModel", "constraint_rows", "exact_trajectory",
           "reference_kinks", "speed_bounds", "time_piece", "torque_limits"]
