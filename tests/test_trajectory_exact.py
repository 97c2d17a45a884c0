"""trajectory.kind = "exact": the tool on the path, corners, speeds and limits, checked from the plan's samples
(plan.npz) with forward kinematics and MuJoCo's inverse dynamics, independently of the planner."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sawyer_trace.kinematics import site_poses
from sawyer_trace.paths.mapping import plane_normal
from sawyer_trace.pipeline import plan_scenario
from sawyer_trace.plan import trace_steps, write_plan
from sawyer_trace.reference import PolylineReference
from sawyer_trace.scenario import load_scenario
from sawyer_trace.trajectory import ExactTrajectory
from sawyer_trace.trajectory.topp import interval_times, solve

SCENES = ["circle", "coins", "text", "svg-logo", "membrane", "draw-circle", "draw-coins", "draw-membrane", "draw-mug",
          "draw-sphere"]


def test_the_scenes_are_every_embedded_scene():
    from sawyer_trace.resources import scene_path  # noqa: PLC0415

    assert sorted(SCENES) == sorted(p.stem for p in scene_path().glob("*.toml"))


def planned(name: str, *overrides: str):
    loaded = load_scenario(name, overrides)
    return plan_scenario(loaded.scenario, source=loaded.source, progress=False), loaded.scenario


def plan_error(run, sample) -> np.ndarray:
    """Distance (m) of the planned tool point (FK of the samples) to the shape on the trace steps, as the run's
    ``trace.plan_max_mm`` measures it (the IK's end effector; the pen: its rest tip, so only scenes without it)."""
    plan = run.plan
    wp = plan.waypoints()
    target = np.minimum(np.searchsorted(wp.time, sample.t, side="right"), len(wp.time) - 1)
    on = trace_steps(plan, wp.index[target])
    pos, _ = site_poses(run.plan_robot.model, sample.q, run.plan_robot.ee_site)
    ref = plan.task_path.reference
    d = np.zeros(len(pos))
    if isinstance(ref, PolylineReference):
        seg = np.asarray(plan.task_path.segment)[wp.index[target]]
        for g in np.unique(seg[on]):
            rows = on & (seg == g)
            d[rows] = ref.distance(pos[rows], segment=int(g))
    else:
        d[on] = ref.distance(pos[on])
    return d[on]


@pytest.mark.parametrize("name", SCENES)
def test_every_scene_plans_exact_within_its_limits(name, tmp_path):
    run, scenario = planned(name)
    plan = run.plan
    assert isinstance(plan.trajectory, ExactTrajectory)
    write_plan(plan, tmp_path / "plan.npz")
    data = np.load(tmp_path / "plan.npz")
    q, qd, qdd = data["q"], data["qd"], data["qdd"]
    robot = run.plan_robot
    names = list(data["joint_names"])
    assert names == list(robot.joint_names)
    # velocities and accelerations against the URDF's and the scenario's limits, not the planner's arrays
    vmax = np.asarray(robot.velocity_limits) * scenario.trajectory.velocity_fraction
    assert np.all(np.abs(qd) <= vmax + 1e-12)
    arm = [names.index(j) for j in robot.arm_joint_names]
    assert np.abs(qdd[:, arm]).max() <= scenario.trajectory.acceleration_limit
    # the joint jerk, from the file's accelerations differenced between its samples, within the bound
    jerk = np.abs(np.diff(qdd[:, arm], axis=0)) / np.diff(data["t"])[:, None]
    assert scenario.trajectory.jerk_limit > 0 and jerk.max() <= scenario.trajectory.jerk_limit
    # torques by MuJoCo's inverse dynamics (damping included) within the effort limits
    model = robot.model
    mdata = mujoco.MjData(model)
    tau = np.empty((len(q), model.nv))
    for k, (a, b, c) in enumerate(zip(q, qd, qdd)):
        mdata.qpos[:], mdata.qvel[:], mdata.qacc[:] = a, b, c
        mujoco.mj_inverse(model, mdata)
        tau[k] = mdata.qfrc_inverse
    effort = np.asarray(robot.effort_limits)
    assert np.all(np.abs(tau[:, arm]) <= effort[arm])
    # the tool (FK of the samples: the IK's point) within travel_speed everywhere, trace_speed on trace steps
    pos, _ = site_poses(robot.model, q, robot.ee_site)
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=1) / np.diff(data["t"])
    assert speed.max() <= scenario.trajectory.travel_speed * (1 + 1e-3)
    # at rest at both ends
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-12)
    if scenario.tool.kind != "pen":
        sample = plan.sample(2000.0)
        assert plan_error(run, sample).max() <= 5e-5


def corner_motion(run, vertices: np.ndarray, rate: float = 20000.0):
    """Per vertex: the smallest distance of the tool to it, its slowest speed (m/s) within 0.1 mm of it and its
    speed at the closest point."""
    plan = run.plan
    sample = plan.sample(rate)
    pos, _ = site_poses(run.plan_robot.model, sample.q, run.plan_robot.ee_site)
    speed = np.r_[0.0, np.linalg.norm(np.diff(pos, axis=0), axis=1) * rate]
    out = []
    for v in vertices:
        d = np.linalg.norm(pos - v, axis=1)
        near = d <= 1e-4
        out.append((float(d.min()), speed[near].min() if near.any() else None, speed[np.argmin(d)]))
    return out, pos


def rectangle_vertices(scenario) -> np.ndarray:
    shape = scenario.source.shape
    c = np.asarray(shape.centre)
    # the rectangle's frame (paths.parametric): e1 = u_axis, e2 = n x e1, n the plane's normal on the tool's side
    e1 = np.asarray(scenario.mapping.u_axis, dtype=float)
    e2 = np.cross(plane_normal(scenario.mapping), e1) * (1.0 if scenario.source.direction == "ccw" else -1.0)
    hw, hh = shape.width / 2, shape.height / 2
    return np.array([c + x * e1 + y * e2 for x, y in ((hw, -hh), (hw, hh), (-hw, hh))])  # the start one aside


def test_square_stops_at_its_corners_with_zero_tolerance():
    """It comes to rest (below 1 mm/s) within 0.1 mm of each vertex: on the vertex itself. (Below 1 mm/s all
    through the last 0.1 mm would need a braking of 5 mm/s², not what a time-optimal stop does.)"""
    run, scenario = planned("circle", "source.kind=rectangle", "trajectory.corner_tolerance=0")
    motion, _ = corner_motion(run, rectangle_vertices(scenario))
    for closest, near_speed, _ in motion:
        assert closest <= 1e-6  # it passes the vertex itself
        assert near_speed is not None and near_speed < 1e-3
    assert "3 corner(s), slowest at 0.0 mm/s" in run.plan.summary()


def test_square_blends_its_corners_within_the_tolerance_without_stopping():
    run, scenario = planned("circle", "source.kind=rectangle", "trajectory.corner_tolerance=0.0002")
    motion, pos = corner_motion(run, rectangle_vertices(scenario))
    for closest, _, speed_there in motion:
        assert closest <= 2e-4
        assert speed_there > 5e-3  # does not stop: it passes at several mm/s
    # the planned path stays within 0.2 mm of the square's sides
    sample = run.plan.sample(2000.0)
    assert plan_error(run, sample).max() <= 2e-4 + 1e-6


@pytest.mark.parametrize("turn_deg", [30.0, 90.0, 150.0])
def test_a_corner_blend_is_curvature_continuous_and_passes_the_corner_at_its_tolerance(turn_deg):
    """The blend between two straight segments (trajectory.geometry): its curvature is 0 where it meets them (so
    the joint accelerations do not jump there), its closest point to the vertex lies BLEND_AIM of the tolerance
    from it, and its peak curvature is the double-control-point cubic's, (2/3) tan²(φ/2) / d (d that distance)."""
    from sawyer_trace.trajectory.geometry import ARC_STEP_ANGLE, BLEND_AIM, sample_piece  # noqa: PLC0415

    phi = np.radians(turn_deg)
    vertex = np.array([0.01, 0.0, 0.3])
    position = np.array([[0.0, 0.0, 0.3], vertex, vertex + 0.01 * np.array([np.cos(phi), np.sin(phi), 0.0])])
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    tolerance = 2e-4
    samples = sample_piece(position, quat, np.zeros((3, 7)), np.ones(2, dtype=bool), np.full(2, 0.05),
                           np.zeros(3, dtype=bool), tolerance, 0.002)
    p, s = samples.position, samples.s
    gap = np.linalg.norm(p - vertex, axis=1).min()
    assert gap == pytest.approx(BLEND_AIM * tolerance, rel=1e-3)
    # curvature from the unit tangents' turn per arc length between samples
    t = samples.tangent
    turn = np.arccos(np.clip(np.einsum("ij,ij->i", t[1:], t[:-1]), -1.0, 1.0))
    kappa = turn / np.diff(s)
    on = samples.blend
    assert turn.max() <= ARC_STEP_ANGLE * (1 + 1e-6)  # the samples closest where it turns fastest
    first, last = np.flatnonzero(on)[[0, -1]]
    assert kappa[first] < 0.05 * kappa[on].max() and kappa[last] < 0.05 * kappa[on].max()
    assert kappa[~on].max() < 1e-6  # the straight runs
    assert kappa[on].max() == pytest.approx(2.0 / 3.0 * np.tan(phi / 2) ** 2 / gap, rel=0.03)


def test_straight_side_runs_at_trace_speed_with_loose_limits():
    run, scenario = planned("circle", "source.kind=rectangle", "source.shape.width=0.2",
                            "trajectory.acceleration_limit=50", "trajectory.trace_speed=0.05")
    traj = run.plan.trajectory
    assert isinstance(traj, ExactTrajectory)
    sample = run.plan.sample(1000.0)
    pos, _ = site_poses(run.plan_robot.model, sample.q, run.plan_robot.ee_site)
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=1) * 1000.0
    # the middle of the first long side (0.2 m along u from the start corner): at trace_speed within 1 %
    start = rectangle_vertices(scenario)[0] - 0.2 * np.asarray(scenario.mapping.u_axis)
    rel = pos[1:] - start
    along = rel @ np.asarray(scenario.mapping.u_axis)
    across = np.linalg.norm(rel - along[:, None] * np.asarray(scenario.mapping.u_axis), axis=1)
    middle = (along > 0.05) & (along < 0.15) & (across < 1e-4)
    assert middle.sum() > 1000
    np.testing.assert_allclose(speed[middle], 0.05, rtol=0.01)


def test_binding_joint_is_at_its_limit_on_the_optimal_profile():
    """A trace speed no joint can follow: the fastest joint runs at its limit (the planner's 98 % aim) where the
    tool moves, and the tool is slower than asked."""
    run, _ = planned("circle", "trajectory.trace_speed=1.0", "trajectory.velocity_fraction=0.05",
                     "trajectory.jerk_limit=0")
    plan = run.plan
    sample = plan.sample(1000.0)
    ratio = (np.abs(sample.qd) / plan.velocity_limits).max(axis=1)
    assert ratio.max() <= 1.0
    assert np.percentile(ratio, 50) >= 0.97  # most of the time some joint is at its limit


def test_topp_double_integrator_is_bang_bang():
    """A path s ∈ [0, L] with |s̈| ≤ a only: the optimum accelerates at a to the middle and brakes, T = 2√(L/a)."""
    n, length, a_max = 400, 1.0, 2.0
    delta = np.full(n, length / n)
    a = np.ones((n, 1))
    b = np.zeros((n, 1))
    x, u = solve(delta, a, b, np.full((n, 1), -a_max), np.full((n, 1), a_max), np.full(n + 1, 1e9))
    assert x[0] == 0 and x[-1] == 0
    assert interval_times(delta, x).sum() == pytest.approx(2 * np.sqrt(length / a_max), rel=1e-9)
    np.testing.assert_allclose(u[: n // 2], a_max)
    np.testing.assert_allclose(u[n // 2:], -a_max)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["text", "svg-logo"])
def test_text_is_drawn_within_a_tenth_of_a_millimetre(name, tmp_path):
    """The glyphs' and the logo's corners under the closed loop: the planned path within 0.05 mm of the strokes
    (the spline timing: 0.44 mm on text), the executed one within 0.1 mm (coins and circle: tests/test_sim_loop.py,
    on its module's runs)."""
    from sawyer_trace.runner import run_scenario  # noqa: PLC0415 (the test's own import, not the package's)

    loaded = load_scenario(name, ["output.mcap=false", "output.video=false", "output.plots=false"])
    result = run_scenario(loaded, tmp_path / name, progress=False)
    s = result.summary
    assert s["ok"], s["reason"]
    assert s["trace"]["plan_max_mm"] <= 0.05
    assert s["trace"]["max_mm"] <= 0.1
    assert s["torque"]["saturated_steps"] == 0


def test_sliding_min_against_brute_force():
    from sawyer_trace.trajectory.jerk import sliding_min  # noqa: PLC0415

    rng = np.random.default_rng(3)
    s = np.cumsum(rng.uniform(0.0001, 0.003, 500))
    values = rng.uniform(0, 1, 500)
    reach = 0.004
    brute = np.array([values[np.abs(s - x) <= reach].min() for x in s])
    np.testing.assert_array_equal(sliding_min(s, values, reach), brute)


def test_jerk_bound_costs_time_and_keeps_the_limits(tmp_path):
    """With the bound the joint jerk between 1 ms samples stays within it everywhere (without it, it reaches 10x
    that at the ends of the corner blends and in the bang-bang timing); the plan is longer, and within the
    limits."""
    whole = ("source.merge_tolerance=0", "source.reloop=false")
    free, _ = planned("text", "trajectory.jerk_limit=0", *whole)
    bound, scenario = planned("text", *whole)
    assert scenario.trajectory.jerk_limit > 0
    a, b = free.plan.sample(1000.0), bound.plan.sample(1000.0)
    # measured 1.23x: the corners slow where the blends' bending alone would pass the bound
    assert free.plan.trajectory.duration < bound.plan.trajectory.duration < 1.3 * free.plan.trajectory.duration
    jerk_free = np.abs(np.diff(a.qdd, axis=0)).max() * 1000.0
    jerk_bound = np.abs(np.diff(b.qdd, axis=0)).max() * 1000.0
    assert jerk_bound <= scenario.trajectory.jerk_limit < 0.25 * jerk_free
    assert np.all(np.abs(b.qd) <= bound.plan.velocity_limits)
    assert np.all(np.abs(b.qdd) <= bound.plan.acceleration_limits)


def test_sampled_check_sees_what_a_dense_sampling_of_the_trajectory_sees():
    """The timing's check between grid points (trajectory.sampled) against the trajectory itself sampled at
    20 kHz (ExactTrajectory.evaluate): the largest joint acceleration it finds is the dense sampling's, within
    0.1 %, and the plan keeps within the limit."""
    from sawyer_trace.trajectory.exact import Limits  # noqa: PLC0415
    from sawyer_trace.trajectory.sampled import SAMPLED_AIM, sampled_ratios  # noqa: PLC0415

    run, scenario = planned("text", "trajectory.jerk_limit=0", "trajectory.torque_fraction=0",
                            "source.merge_tolerance=0", "source.reloop=false")
    plan = run.plan
    traj = plan.trajectory
    amax = scenario.trajectory.acceleration_limit
    limits = Limits(velocity=np.full(7, np.inf), acceleration=np.full(7, amax), torque=np.full(7, np.inf),
                    trace_speed=np.inf, travel_speed=np.inf)
    checked = 0.0
    for piece in traj.timed_pieces:
        table = (np.r_[0.0, np.cumsum(interval_times(piece.path.h, piece.x))], piece.path.s - piece.path.s[0],
                 np.sqrt(np.maximum(piece.x, 0.0)))
        checked = max(checked, float(sampled_ratios(piece.path, table, limits, np.arange(7)).max()) * SAMPLED_AIM)
    dense = plan.trajectory.sample(20000.0)
    arm = [list(run.plan_robot.joint_names).index(j) for j in run.plan_robot.arm_joint_names]
    seen = float(np.abs(dense.qdd[:, arm]).max()) / amax
    assert seen == pytest.approx(checked, rel=1e-3)
    assert seen <= 1.0


def test_torque_rows_from_the_knots_equal_those_at_both_ends_of_every_interval():
    """TorqueModel.knot_coefficients (three mj_inverse per knot, M q″ on each side) against coefficients (three
    at each end of every interval, each side's curvature passed to mj_inverse itself)."""
    from sawyer_trace.trajectory.exact import TorqueModel  # noqa: PLC0415

    run, _ = planned("circle", "source.kind=rectangle")
    path = run.plan.trajectory.timed_pieces[0].path
    model = TorqueModel(run.plan_robot.model)
    dq0, ddq0, dq1, ddq1 = path.end_derivatives()
    starts, ends = model.knot_coefficients(path.knots(), path.knot_slopes(), ddq0, ddq1)
    expected = model.coefficients(path.q0, dq0, ddq0) + model.coefficients(path.q1, dq1, ddq1)
    for got, want in zip(starts + ends, expected):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
