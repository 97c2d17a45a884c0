"""The plan stage on the shipped scenes: IK converges, the trajectory follows the trace, plan.npz, the CLI."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from conftest import run_cli

from sawyer_trace.ik import UnreachableWaypoints
from sawyer_trace.model import load_sawyer
from sawyer_trace.paths import build_task_path
from sawyer_trace.pathtypes import Kind, trace_segments
from sawyer_trace.pipeline import plan_scenario
from sawyer_trace.plan import plan_path
from sawyer_trace.scenario import IKConfig, load_scenario


def loaded_plan(name: str, *overrides: str):
    loaded = load_scenario(name, overrides)
    return plan_scenario(loaded.scenario, source=loaded.source, progress=False).plan


@pytest.fixture(scope="module")
def coins():
    return loaded_plan("coins")


def site_positions(q: np.ndarray) -> np.ndarray:
    """FK of the right_hand site for each row of ``q`` (fresh MjData)."""
    robot = load_sawyer()
    data = mujoco.MjData(robot.model)
    site = robot.model.site(robot.ee_site).id
    out = np.empty((len(q), 3))
    for k, row in enumerate(q):
        data.qpos[:] = row
        mujoco.mj_kinematics(robot.model, data)
        out[k] = data.site_xpos[site]
    return out


def quat_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) between unit quaternions (w, x, y, z), row-wise."""
    return 2 * np.arccos(np.clip(np.abs((a * b).sum(axis=1)), 0, 1))


@pytest.mark.parametrize("name", ["coins", "membrane"])
def test_every_waypoint_converges_on_target_without_flips(name, coins):
    plan = coins if name == "coins" else loaded_plan(name)
    report = plan.ik.report
    path = plan.task_path
    assert report.converged.all() and report.reachable.all()
    assert len(plan.waypoint_q) == len(path.position)
    assert len(report.branch_flips) == 0
    np.testing.assert_allclose(site_positions(plan.waypoint_q), path.position, rtol=0, atol=1e-5)
    robot = load_sawyer()
    data = mujoco.MjData(robot.model)
    quats = np.empty((len(plan.waypoint_q), 4))
    for k, q in enumerate(plan.waypoint_q):
        data.qpos[:] = q
        mujoco.mj_kinematics(robot.model, data)
        mujoco.mju_mat2Quat(quats[k], data.site_xmat[robot.model.site(robot.ee_site).id])
    assert quat_angle(quats, np.asarray(path.quat)).max() <= math.radians(0.01) + 1e-9


def test_trajectory_stays_on_the_coins_trace(coins):
    """FK of the trajectory (2 kHz) within 0.05 mm of the straight segment between consecutive trace
    waypoints, at the default spacing (2 mm) and the default kind (quintic)."""
    plan = coins
    sample = plan.sample(2000.0)
    x = site_positions(sample.q)
    index = plan.waypoint_index
    points = np.asarray(plan.task_path.position)[index]
    traced = trace_segments(np.asarray(plan.task_path.kind)[index], np.asarray(plan.task_path.segment)[index])
    times = plan.trajectory.waypoint_times
    seg = np.clip(np.searchsorted(times, sample.t, side="right") - 1, 0, len(times) - 2)
    on_trace = traced[seg]
    a, b = points[seg[on_trace]], points[seg[on_trace] + 1]
    p = x[on_trace]
    u = np.clip(((p - a) * (b - a)).sum(axis=1) / ((b - a) ** 2).sum(axis=1), 0, 1)
    distance = np.linalg.norm(p - (a + u[:, None] * (b - a)), axis=1)
    assert on_trace.sum() > 0.6 * len(sample.t)
    assert distance.max() <= 5e-5


def test_trajectory_limits_and_timing_on_coins(coins):
    plan = coins
    sample = plan.sample(4000.0)
    assert np.all(np.abs(sample.qd) <= plan.velocity_limits)
    assert np.all(np.abs(sample.qdd) <= plan.acceleration_limits)
    # the default (exact) trajectory reaches each waypoint at its time: its IK solution re-solved along the exact
    # path (within the IK's position tolerance, 0.01 mm) or, at a trace corner, the middle of its blend (within
    # trajectory.corner_tolerance, 0.02 mm); travel corners within travel_corner_tolerance (2 mm)
    at_waypoints = site_positions(plan.trajectory.evaluate(plan.trajectory.waypoint_times).q)
    miss = np.linalg.norm(at_waypoints - np.asarray(plan.task_path.position)[plan.waypoint_index], axis=1)
    trace = np.asarray(plan.task_path.kind)[plan.waypoint_index] == Kind.TRACE
    assert miss[trace].max() <= 1e-5 + 2e-5
    assert miss.max() <= 2e-3
    head = list(plan.joint_names).index("head_pan")
    assert np.all(sample.q[:, head] == plan.waypoint_q[0, head])
    # the tool moves at the tracing speed in the middle of a long trace (away from the rests)
    x = site_positions(plan.sample(1000.0).q)
    speed = np.linalg.norm(np.diff(x, axis=0), axis=1) * 1000.0
    t_mid = plan.trajectory.waypoint_times[np.nonzero(np.asarray(plan.task_path.kind) == Kind.TRACE)[0][60]]
    k = int(t_mid * 1000)
    assert speed[k - 200:k + 200].mean() == pytest.approx(load_scenario("coins").scenario.trajectory.trace_speed,
                                                          rel=0.05)


def test_skip_leaves_unreachable_waypoints_out():
    loaded = load_scenario("circle")
    path = build_task_path(loaded.scenario, loaded.base_dir)
    position = np.array(path.position)
    position[50] = [2.0, 0.0, 0.3]
    moved = type(path)(position=position, quat=path.quat, kind=path.kind, segment=path.segment,
                       reference=path.reference)
    with pytest.raises(UnreachableWaypoints) as caught:
        plan_path(load_sawyer(), moved, IKConfig(), progress=False, source="circle.toml")
    assert list(caught.value.indices) == [50]
    plan = plan_path(load_sawyer(), moved, IKConfig(on_unreachable="skip"), progress=False)
    assert 50 not in plan.waypoint_index and len(plan.waypoint_index) == len(position) - 1
    assert plan.ik.report.reachable.sum() == len(position) - 1


def test_cli_plan_writes_the_npz(tmp_path):
    out = tmp_path / "plan.npz"
    result = run_cli("plan", "circle", "-o", str(out), "--set", "trajectory.kind=cubic")
    assert result.returncode == 0, result.stderr
    assert "IK: 190/190 waypoints reachable" in result.stdout
    assert "peak joint speed" in result.stdout and "duration" in result.stdout
    data = np.load(out)
    for key in ("joint_names", "waypoint_q", "t", "q", "qd", "qdd"):
        assert key in data
    assert list(data["joint_names"]) == list(load_sawyer().joint_names)
    np.testing.assert_allclose(np.diff(data["t"]), 1e-3, atol=1e-12)
    assert data["q"].shape == data["qd"].shape == data["qdd"].shape == (len(data["t"]), 8)
    np.testing.assert_allclose(data["q"][0], data["waypoint_q"][0], atol=1e-12)
    np.testing.assert_allclose(data["q"][-1], data["waypoint_q"][-1], atol=1e-12)
    np.testing.assert_allclose(data["qd"][[0, -1]], 0.0, atol=1e-9)
    # q̇ is the derivative of q: central differences agree
    np.testing.assert_allclose((data["q"][2:] - data["q"][:-2]) / 2e-3, data["qd"][1:-1], atol=1e-4)


def test_cli_plan_unreachable_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "plan.npz"
    result = run_cli("plan", "circle", "-o", str(out), "--set", "source.shape.centre=[2.0, 0.0, 0.2]")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert lines[-1].startswith("sawyer-trace: error: ") and "waypoints unreachable: #0 (" in lines[-1]
    assert "Traceback" not in result.stderr
    assert not out.exists() and not list(tmp_path.iterdir())


def test_cli_plan_bad_kind_names_the_field(tmp_path):
    result = run_cli("plan", "circle", "-o", str(tmp_path / "p.npz"), "--set", "trajectory.kind=linear")
    assert result.returncode == 2
    assert "trajectory.kind" in result.stderr and "'quintic'" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_the_pen_finds_the_corners_of_its_drawing_where_the_bare_tool_does():
    """The corners the exact trajectory blends (``reference_kinks``) are the drawing's vertices the path passes.
    With the pen, the waypoints are the rest tip, pressed millimetres past the surface, so they are looked up by
    the surface points the tip touches: on the mug's wrapped text it finds the same corners as the bare tool,
    whose waypoints are those points."""
    from sawyer_trace.pipeline import plan_task_path  # noqa: PLC0415 (the test's own import)
    from sawyer_trace.plan import _drawn_points  # noqa: PLC0415
    from sawyer_trace.trajectory import reference_kinks  # noqa: PLC0415

    found = {}
    for tool in ("pen", "none"):
        scenario = load_scenario("draw-mug", [f"tool.kind={tool}"]).scenario
        planned = plan_task_path(scenario)
        path = planned.task_path if planned.pen is None else planned.pen.task_path  # the pen: its rest tip's
        kinks = reference_kinks(path.reference, _drawn_points(path))
        # the corners, as points: the pen's ramps add waypoints at the same surface points
        found[tool] = np.unique(np.round(_drawn_points(path)[kinks], 10), axis=0)
        if tool == "pen":  # the rest tips themselves lie on few of them (where the pen just touches)
            missed = reference_kinks(path.reference, path.position).sum()
    assert len(found["pen"]) > 50 and missed < len(found["pen"]) / 10
    np.testing.assert_allclose(found["pen"], found["none"], atol=1e-12)
