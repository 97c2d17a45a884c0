"""The one planning pipeline (sawyer_trace.pipeline): the robot built once, the stroke order solved for the point
the plan moves, the path stage without a robot."""

from __future__ import annotations

import numpy as np
import pytest

import sawyer_trace.model as model_package
from sawyer_trace.errors import UserError
from sawyer_trace.kinematics import site_poses
from sawyer_trace.paths import build_strokes, build_task_path
from sawyer_trace.pipeline import plan_scenario, plan_task_path
from sawyer_trace.plan import start_configuration
from sawyer_trace.resources import embedded_urdf_path
from sawyer_trace.runner import prepare_run
from sawyer_trace.scenario import load_scenario
from sawyer_trace.tool import REST_SITE

#: A short text with a few strokes: the order is solved by joint time.
SHORT_TEXT = ["source.text=Sa", "trajectory.trace_speed=0.1"]


def _count_conversions(monkeypatch) -> list[str]:
    """Every URDF conversion ``load_robot`` makes from here on, by file."""
    calls: list[str] = []
    convert = model_package.convert_urdf

    def counting(urdf, *args, **kwargs):
        calls.append(str(urdf))
        return convert(urdf, *args, **kwargs)

    monkeypatch.setattr(model_package, "convert_urdf", counting)
    return calls


def test_a_joint_time_run_converts_its_robot_once(monkeypatch):
    # the embedded URDF named as a file is converted anew each time (only the default robot is cached)
    overrides = [*SHORT_TEXT, f"robot.urdf={embedded_urdf_path()}"]
    calls = _count_conversions(monkeypatch)
    setup = prepare_run(load_scenario("text", overrides))
    assert calls == [str(embedded_urdf_path())]
    assert setup.plan.task_path.n_segments >= 2
    # every stage before the simulation is timed, the scene and plant build included (issue 23)
    assert list(setup.stage_wall_s) == ["path", "plan", "scene"]
    assert all(np.isfinite(v) and v >= 0 for v in setup.stage_wall_s.values())
    calls.clear()
    planned = plan_scenario(load_scenario("text", overrides).scenario, progress=False)
    assert len(calls) == 1 and planned.path.order.method == "joint_time"


def test_with_the_pen_the_order_is_solved_for_the_point_the_plan_moves():
    planned = plan_task_path(load_scenario("text", [*SHORT_TEXT, "tool.kind=pen"]).scenario)
    robot, order = planned.plan_robot, planned.order
    assert robot is not None and planned.pen is not None
    assert robot.ee_site == REST_SITE and planned.pen.robot is robot  # the plan's IK robot is the ordering's
    # the IK of every stroke end, put through the forward kinematics of that robot, lands on the stroke end
    strokes = build_strokes(load_scenario("text", SHORT_TEXT).scenario)
    ends = np.array([[np.roll(s, -int(r), axis=0)[0], np.roll(s, -int(r), axis=0)[-1]]
                     for s, r in zip(strokes.traces, order.rotation)])
    arm = [robot.joint_names.index(n) for n in robot.arm_joint_names]
    q = np.repeat(start_configuration(robot, load_scenario("text").scenario.ik)[None], ends.size // 3, axis=0)
    q[:, arm] = order.end_q.reshape(-1, len(arm))
    tip, _ = site_poses(robot.model, q, REST_SITE)
    assert np.max(np.linalg.norm(tip - ends.reshape(-1, 3), axis=1)) < 1e-4
    # ...while the bare hand is a pen's length away from them
    hand, _ = site_poses(robot.model, q, planned.robot.ee_site)
    assert np.min(np.linalg.norm(hand - ends.reshape(-1, 3), axis=1)) > 0.5 * load_scenario("text").scenario.tool.length


def test_the_path_stage_needs_no_robot_for_task_space_orders(monkeypatch):
    calls = _count_conversions(monkeypatch)
    scenario = load_scenario("text", [*SHORT_TEXT, "source.order=nearest", f"robot.urdf={embedded_urdf_path()}"])
    planned = plan_task_path(scenario.scenario)
    assert planned.robot is None and calls == []
    same = build_task_path(scenario.scenario)
    assert np.array_equal(same.position, planned.task_path.position)


def test_the_geometry_stage_refuses_an_order_it_cannot_make():
    with pytest.raises(UserError, match="joint_time"):
        build_task_path(load_scenario("text").scenario)
