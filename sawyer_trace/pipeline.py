"""The one planning pipeline: scenario -> robot -> strokes -> order -> task path -> (pen) -> plan.

Every command that plans goes through here (``run``, ``plan``, ``waypoints``, ``sweep`` and the sweep's
gain-only batches), so they agree on every step:

1. the robot (``[robot]``, with the joint damping, armature and timestep of ``[sim]``), built once per run
   and handed to every later step; with the pen (``tool.kind = "pen"``), the robot the IK plans with has the
   pen's rest tip as its end effector (:func:`sawyer_trace.tool.ik_robot`);
2. the strokes of the shape source (:func:`sawyer_trace.paths.build_strokes`);
3. their order: ``input`` or ``nearest`` in task space, ``joint_time`` by the IK of the stroke ends on the robot
   the plan uses (:mod:`sawyer_trace.stroke_order`), so that with the pen the order is solved for the same
   point the plan moves;
4. the task path (:func:`sawyer_trace.paths.compose_strokes`), and with the pen the pressing path on the
   drawing surface (:func:`sawyer_trace.tool.setup_pen`);
5. IK along the path and the timed trajectory (:func:`sawyer_trace.plan.plan_path`).

:func:`plan_task_path` stops after step 4 (what ``waypoints`` writes; it builds the robot only when the order
needs it); :func:`plan_scenario` runs all five.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from sawyer_trace.errors import UserError
from sawyer_trace.model import Robot, load_robot
from sawyer_trace.paths import StrokeOrder, build_strokes, compose_strokes, task_space_order
from sawyer_trace.pathtypes import TaskPath
from sawyer_trace.plan import Plan, plan_path
from sawyer_trace.scenario import Scenario
from sawyer_trace.stroke_order import order_by_joint_time
from sawyer_trace.surface import contact_surface, drawing_path
from sawyer_trace.tool import PenSetup, ik_robot, setup_pen


@dataclass(frozen=True)
class PlannedPath:
    """The path stage's result: ``task_path`` as composed (what ``waypoints`` writes), the ``order`` its strokes
    were traced in, ``robot`` the robot as loaded (None where nothing needed it), ``plan_robot`` the robot the IK
    plans with (the pen's rest tip as end effector with the pen; else ``robot``), and ``pen`` with the pen (its
    ``task_path`` is the pressing path the plan follows)."""

    task_path: TaskPath
    order: StrokeOrder
    robot: Robot | None
    plan_robot: Robot | None
    pen: PenSetup | None
    cleanup: str = ""  # what the stroke clean-up did (one line, or ""): sawyer_trace.paths.cleanup

    @property
    def planned_path(self) -> TaskPath:
        """The path the IK solves: the pen's pressing path, or the task path."""
        return self.task_path if self.pen is None else self.pen.task_path


@dataclass(frozen=True)
class PlannedRun:
    """A scenario planned: the :class:`PlannedPath` (``path``) and the :class:`~sawyer_trace.plan.Plan`;
    ``stage_wall_s`` the wall-clock seconds of its stages (``path``: strokes, order, composition; ``plan``: IK
    along the path and the trajectory)."""

    path: PlannedPath
    plan: Plan
    stage_wall_s: dict = field(default_factory=dict)

    @property
    def robot(self) -> Robot:
        """The robot as loaded (its end effector the hand)."""
        assert self.path.robot is not None  # plan_scenario always builds it
        return self.path.robot

    @property
    def plan_robot(self) -> Robot:
        """The robot the plan was solved on."""
        assert self.path.plan_robot is not None
        return self.path.plan_robot


def check_tool(scenario: Scenario, source: str | None = None) -> None:
    """The pen draws in trajectory mode and along the membrane only: else a UserError naming the key."""
    if scenario.tool.kind != "pen":
        return
    if scenario.source.kind == "membrane" and not scenario.source.membrane.follow_surface:
        raise UserError("the pen draws on the membrane only along it: MATLAB's chords cut through the surface; "
                        "set source.membrane.follow_surface = true", file=source,
                        field="source.membrane.follow_surface")
    if scenario.control.mode == "supervisor":
        raise UserError("the pen draws in trajectory mode only: the supervisor's tolerance would be measured at a "
                        "tip that rests in the felt, deeper than the tolerance; use control.mode = \"trajectory\"",
                        file=source, field="control.mode")


def load_scenario_robot(scenario: Scenario, source: str | None = None) -> Robot:
    """The robot ``[robot]`` names, with the joint damping, armature and timestep of ``[sim]``."""
    return load_robot(scenario.robot, scenario.sim, source=source)


def plan_task_path(scenario: Scenario, robot: Robot | None = None, *, source: str | None = None,
                   progress: bool = False) -> PlannedPath:
    """Steps 1-4 of the module docstring. ``robot``: the scenario's robot when the caller has it already (else
    it is built here, and only where the order or the pen needs it); ``source`` names the scenario file in
    error messages; ``progress`` shows bars for the IK at the stroke ends and the order of many strokes."""
    check_tool(scenario, source)
    pen_on = scenario.tool.kind == "pen"
    strokes = build_strokes(scenario, progress=progress)
    method = strokes.order_method(scenario.source.order)
    needs_robot = pen_on or (method == "joint_time" and len(strokes) > 0)
    if robot is None and needs_robot:
        robot = load_scenario_robot(scenario, source)
    plan_robot = None if robot is None else (ik_robot(robot, scenario.tool) if pen_on else robot)
    if method == "joint_time" and len(strokes):
        assert plan_robot is not None
        order = order_by_joint_time(strokes, plan_robot, scenario, progress=progress)
    else:
        order = task_space_order(strokes, method, scenario.mapping)
    task_path = drawing_path(compose_strokes(strokes, order, scenario), scenario, source)  # onto a part (issue 25)
    pen = None
    if pen_on:
        assert plan_robot is not None
        pen = setup_pen(scenario.tool, scenario.control, scenario.trajectory.trace_speed,
                        contact_surface(scenario, task_path, source), plan_robot, task_path)
    return PlannedPath(task_path=task_path, order=order, robot=robot, plan_robot=plan_robot, pen=pen,
                       cleanup=strokes.cleanup)


def plan_scenario(scenario: Scenario, robot: Robot | None = None, *, source: str | None = None,
                  progress: bool = True) -> PlannedRun:
    """All five steps: the scenario planned on its robot (built here unless given). Bad input (the scenario,
    its files, unreachable waypoints) raises :class:`~sawyer_trace.errors.UserError` naming ``source``."""
    if robot is None:
        robot = load_scenario_robot(scenario, source)
    started = time.perf_counter()
    path = plan_task_path(scenario, robot, source=source, progress=progress)
    assert path.plan_robot is not None
    planned = time.perf_counter()
    plan = plan_path(path.plan_robot, path.planned_path, scenario.ik, scenario.trajectory, progress=progress,
                     source=source)
    stages = {"path": planned - started, "plan": time.perf_counter() - planned}
    return PlannedRun(path=path, plan=plan, stage_wall_s=stages)
