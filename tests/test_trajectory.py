"""Timed joint trajectories: interpolation, continuity, rest, limits, timing."""

from __future__ import annotations

import numpy as np
import pytest

from sawyer_trace.trajectory import (
    INTERPOLATING_KINDS,
    KINDS,
    fit_trajectory,
    rest_points,
    segment_durations,
    time_path,
)

VMAX = np.array([1.0, 0.8, 1.5])
AMAX = np.array([3.0, 3.0, 3.0])


def loop_path(n: int = 300):
    """A closed loop in task space (radius 5 cm) with smooth joint values; 40 travel segments first."""
    th = np.linspace(0.0, 2 * np.pi, n)
    positions = np.c_[0.6 + 0.05 * np.cos(th), 0.05 * np.sin(th), 0.3 + 0.0 * th]
    q = np.c_[0.3 * np.cos(th), 0.2 * np.sin(th), 0.1 * np.cos(2 * th) + 0.05 * np.sin(5 * th)]
    trace = np.ones(n - 1, dtype=bool)
    trace[:40] = False
    return q, positions, trace


def build(kind: str, degree: int = 3, vmax=VMAX, amax=AMAX, trace_speed=0.05, travel_speed=0.2):
    q, positions, trace = loop_path()
    return time_path(q, positions, trace, kind=kind, degree=degree, trace_speed=trace_speed,
                     travel_speed=travel_speed, velocity_limits=vmax, acceleration_limits=amax), q


def test_two_point_quintic_and_degree5_bspline_are_the_minimum_jerk_profile():
    """Rest-to-rest between two points: 10s³ − 15s⁴ + 6s⁵ (the classic minimum-jerk solution)."""
    q = np.array([[0.2, -0.1], [1.2, 0.4]])
    for kind in ("quintic", "bspline"):
        traj = fit_trajectory(q, np.array([2.0]), np.array([0, 1]), kind=kind, degree=5,
                              velocity_limits=np.array([10.0, 10.0]), acceleration_limits=np.array([10.0, 10.0]))
        assert traj.duration == pytest.approx(2.0)
        t = np.linspace(0, 2.0, 41)
        s = t / 2.0
        expected = q[0] + (q[1] - q[0]) * (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]
        sample = traj.evaluate(t)
        np.testing.assert_allclose(sample.q, expected, atol=1e-12)
        np.testing.assert_allclose(sample.qd, (q[1] - q[0]) * ((30 * s**2 - 60 * s**3 + 30 * s**4) / 2.0)[:, None],
                                   atol=1e-12)


@pytest.mark.parametrize("kind", INTERPOLATING_KINDS)
def test_interpolating_kinds_pass_through_every_waypoint(kind):
    traj, q = build(kind)
    np.testing.assert_allclose(traj.evaluate(traj.waypoint_times).q, q, rtol=0, atol=1e-9)


def test_bspline_uses_waypoints_as_control_points():
    traj, q = build("bspline")
    at_knots = traj.evaluate(traj.waypoint_times).q
    np.testing.assert_allclose(at_knots[[0, -1]], q[[0, -1]], atol=1e-12)  # the ends, exactly
    assert np.abs(at_knots - q).max() > 1e-4  # elsewhere near, not through
    # a B-spline stays in the convex hull of its control points: per joint within their range
    sample = traj.sample(500.0)
    assert np.all(sample.q >= q.min(axis=0) - 1e-12) and np.all(sample.q <= q.max(axis=0) + 1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_at_rest_at_both_ends_and_outside(kind):
    traj, q = build(kind)
    ends = traj.evaluate(np.array([-1.0, 0.0, traj.duration, traj.duration + 1.0]))
    np.testing.assert_allclose(ends.qd, 0.0, atol=1e-9)
    np.testing.assert_allclose(ends.qdd, 0.0, atol=1e-7)
    np.testing.assert_allclose(ends.q[[0, 1]], q[[0, 0]], atol=1e-12)
    np.testing.assert_allclose(ends.q[[2, 3]], q[[-1, -1]], atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_velocity_and_acceleration_continuous(kind):
    """Across every knot, every waypoint time and the rests between pieces: one-sided limits agree."""
    traj, _ = build(kind)
    assert len(traj.stops) == 3  # start, the switch from travel to trace, end
    eps = 1e-7
    times = traj.waypoint_times[1:-1]
    left, right = traj.evaluate(times - eps), traj.evaluate(times + eps)
    sample = traj.sample(1000.0)
    jerk_scale = np.abs(np.diff(sample.qdd, axis=0)).max() * 1000.0  # |q'''| bound from the samples
    accel_scale = np.abs(sample.qdd).max()
    assert np.abs(right.qd - left.qd).max() <= 2 * eps * accel_scale * 1.01 + 1e-12
    assert np.abs(right.qdd - left.qdd).max() <= 2 * eps * jerk_scale * 1.5 + 1e-9


@pytest.mark.parametrize("kind,degree", [("quintic", 3), ("cubic", 3), ("bspline", 3), ("bspline", 5)])
def test_limits_hold_on_a_dense_grid(kind, degree):
    traj, _ = build(kind, degree)
    sample = traj.sample(5000.0)
    assert np.all(np.abs(sample.qd) <= VMAX)
    assert np.all(np.abs(sample.qdd) <= AMAX)


def test_stretching_reaches_the_binding_limit_without_waste():
    """With a tight velocity limit the peak speed ends close to it (stretched, but not too much)."""
    tight = np.array([0.05, 0.05, 0.05])
    traj, _ = build("quintic", vmax=tight, amax=np.array([50.0, 50.0, 50.0]))
    peak = np.abs(traj.sample(5000.0).qd).max() / 0.05
    assert 0.9 <= peak <= 1.0


def test_unconstrained_segments_keep_their_speed():
    """Far from the rests and with loose limits, a trace segment lasts length / trace speed exactly."""
    q, positions, trace = loop_path()
    traj = time_path(q, positions, trace, kind="quintic", degree=3, trace_speed=0.05, travel_speed=0.2,
                     velocity_limits=np.full(3, 100.0), acceleration_limits=np.full(3, 1000.0))
    length = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    middle = slice(100, 250)
    np.testing.assert_allclose(np.diff(traj.waypoint_times)[middle], length[middle] / 0.05, rtol=1e-12)
    travel = slice(10, 30)
    np.testing.assert_allclose(np.diff(traj.waypoint_times)[travel], length[travel] / 0.2, rtol=1e-12)


def test_segment_durations_respect_joint_speed_and_the_minimum():
    positions = np.array([[0, 0, 0], [0.01, 0, 0], [0.01, 0, 0]], dtype=float)
    q = np.array([[0.0, 0.0], [0.001, 0.0], [0.5, 0.0]])
    h = segment_durations(positions, q, np.array([True, True]), 0.05, 0.2, np.array([1.0, 1.0]))
    np.testing.assert_allclose(h, [0.01 / 0.05, 0.499 / 1.0])
    h = segment_durations(positions[[0, 0]], q[[0, 0]], np.array([True]), 0.05, 0.2, np.array([1.0, 1.0]))
    np.testing.assert_allclose(h, [1e-3])


def test_rest_points_at_every_switch():
    trace = np.array([False, False, True, True, True, False, True])
    assert list(rest_points(trace)) == [0, 2, 5, 6, 7]


def test_repeated_waypoint_is_one_knot():
    """An exact repeat is reached at the same time and changes nothing else."""
    q, positions, trace = loop_path()
    common = dict(kind="quintic", degree=3, trace_speed=0.05, travel_speed=0.2, velocity_limits=VMAX,
                  acceleration_limits=AMAX)
    plain = time_path(q, positions, trace, **common)
    repeated = time_path(np.insert(q, 150, q[150], axis=0), np.insert(positions, 150, positions[150], axis=0),
                         np.insert(trace, 150, True), **common)
    assert repeated.duration == pytest.approx(plain.duration, rel=1e-12)
    assert repeated.waypoint_times[150] == repeated.waypoint_times[151]
    np.testing.assert_allclose(np.delete(repeated.waypoint_times, 151), plain.waypoint_times, rtol=1e-12)
    t = np.linspace(0, plain.duration, 1001)
    np.testing.assert_allclose(repeated.evaluate(t).q, plain.evaluate(t).q, atol=1e-12)
