"""A whole run: scenario -> path -> plan -> closed-loop simulation -> metrics and recordings in a folder.

:func:`run_scenario` is what ``sawyer-trace run`` calls. It writes, into the
output folder: ``plan.npz`` (the plan, see :mod:`sawyer_trace.plan`; what ``sawyer-trace export``
reads), ``summary.json`` (the metrics, see :mod:`sawyer_trace.metrics`),
``scenario.toml`` (the scenario as resolved: every key with the value used)
and whatever the enabled recorders write (``run.mcap``, ``video.mp4``,
``plots/``). Every file is written atomically. A run that fails after it
started (divergence, a MuJoCo warning, a supervisor timeout) still writes its
summary (``"ok": false`` with the reason) and closes its recorders; its
result says so (``result.outcome.ok``). An interrupted run closes its
recorders and re-raises ``KeyboardInterrupt``. Bad input (the scenario, its
files, unreachable waypoints) raises :class:`~sawyer_trace.errors.UserError`
before anything is written.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from sawyer_trace.atomic import atomic_open, prepare_folder
from sawyer_trace.control import Plant, build_plant
from sawyer_trace.metrics import RunMetrics
from sawyer_trace.model import Robot, load_robot
from sawyer_trace.paths import build_task_path
from sawyer_trace.plan import Plan, plan_path, write_plan
from sawyer_trace.progress import Progress
from sawyer_trace.record import make_recorders
from sawyer_trace.scenario import LoadedScenario, dumps_toml, scenario_to_dict
from sawyer_trace.scene import add_tracing_surface
from sawyer_trace.sim import simulate
from sawyer_trace.simtypes import SimContext, SimOutcome, SimSubscriber, StateChunk
from sawyer_trace.tool import TIP_SITE, add_pen, setup_pen


@dataclass
class RunResult:
    """What a run produced: the ``summary`` dict, the simulation ``outcome``, the folder and its files,
    and the ``plan`` it followed."""

    summary: dict
    outcome: SimOutcome
    out_dir: Path
    files: list[Path] = field(default_factory=list)
    plan: Plan | None = None


class _SimProgress(SimSubscriber):
    """A progress bar over simulated time."""

    def __init__(self, duration: float, enabled: bool):
        self.bar = Progress(int(math.ceil(duration * 1000)), "simulate", unit="ms simulated", enabled=enabled)

    def on_chunk(self, chunk: StateChunk) -> None:
        self.bar.set(int(round(chunk.time[-1] * 1000)) + 1)

    def on_finish(self, outcome: SimOutcome) -> None:
        self.bar.close(note=None if outcome.ok else "stopped")


def write_json(path: Path, data: dict) -> Path:
    """``data`` as indented JSON with sorted keys (same input, same bytes), atomically."""
    with atomic_open(path, "w", encoding="utf-8") as handle:
        json.dump(data, handle, indent=2, sort_keys=True, allow_nan=False)
        handle.write("\n")
    return path


@dataclass(frozen=True)
class RunSetup:
    """Everything a run simulates: the robot, the planned path, the plant (scene + control) and the context."""

    robot: Robot
    plan: Plan
    plant: Plant
    context: SimContext


def prepare_run(loaded: LoadedScenario, *, progress: bool = False) -> RunSetup:
    """Robot (``[robot]``, with the joint damping, armature, timestep of ``[sim]``), path, plan, scene with
    the tracing surface, and the plant, for ``loaded.scenario``. Bad input raises UserError."""
    scenario = loaded.scenario
    robot = load_robot(scenario.robot, scenario.sim, source=loaded.source)
    task_path = build_task_path(scenario)
    pen = setup_pen(scenario, robot, task_path, loaded.source)  # the pen: its tip is the end effector, the path presses
    hand = robot.ee_site
    if pen is not None:
        robot, task_path = pen.robot, pen.task_path
    plan = plan_path(robot, task_path, scenario.ik, scenario.trajectory, progress=progress, source=loaded.source)
    spec = robot.spec.copy()
    add_tracing_surface(spec, scenario, task_path)
    if pen is None:
        plant = build_plant(spec, robot.ee_site, robot.effort_limits, plan.waypoint_q[0], scenario.control)
    else:
        add_pen(spec, hand, scenario.tool)
        plant = build_plant(spec, TIP_SITE, robot.effort_limits, plan.waypoint_q[0], scenario.control,
                            contact=pen.feedforward(), reference_pose=pen.reference_pose, patch_pose=pen.patch_pose)
    context = SimContext(robot=robot, model=plant.model, plan=plan, scenario=scenario, timestep=plant.timestep,
                         mode=scenario.control.mode)
    return RunSetup(robot=robot, plan=plan, plant=plant, context=context)


def run_scenario(loaded: LoadedScenario, out_dir: str | Path, *, progress: bool = True, record: bool = True,
                 extra_subscribers: Sequence[SimSubscriber] = ()) -> RunResult:
    """Plan and simulate ``loaded.scenario``; write the summary, resolved scenario and recordings to ``out_dir``."""
    scenario = loaded.scenario
    out_dir = Path(out_dir)
    setup = prepare_run(loaded, progress=progress)
    robot, plan, plant, context = setup.robot, setup.plan, setup.plant, setup.context
    metrics = RunMetrics(joint_names=robot.joint_names, effort_limits=robot.effort_limits)
    recorders = list(make_recorders(scenario, out_dir, progress=progress)) if record else []
    bar = _SimProgress(plan.trajectory.duration + scenario.sim.settle_time, progress)
    subscribers = [metrics, *recorders, *extra_subscribers, bar]
    files: list[Path] = []
    started = time.perf_counter()
    try:
        outcome = simulate(plant, plan, scenario.control, scenario.sim, context, subscribers)
    except BaseException:  # interrupted, or a bug: leave complete recordings or none, never temp files
        for recorder in recorders:
            recorder.close(None)
        raise
    wall = time.perf_counter() - started
    summary = metrics.summary(wall)
    summary["scenario"] = scenario.name
    prepare_folder(out_dir)
    files.append(write_plan(plan, out_dir / "plan.npz"))  # for `sawyer-trace export`
    files.append(write_json(out_dir / "summary.json", summary))
    with atomic_open(out_dir / "scenario.toml", "w", encoding="utf-8") as handle:
        handle.write(f"# {scenario.name}: the scenario as run (from {loaded.source})\n")
        handle.write(dumps_toml(scenario_to_dict(scenario)))
    files.append(out_dir / "scenario.toml")
    failures: list[BaseException] = []
    for recorder in recorders:  # every recorder finishes (or removes) its file, even when one fails
        try:
            files.extend(recorder.close(None if failures and not isinstance(failures[0], Exception) else summary))
        except BaseException as error:  # noqa: BLE001 - re-raised below, after the others closed
            failures.append(error)
    if failures:
        raise failures[0]
    return RunResult(summary=summary, outcome=outcome, out_dir=out_dir, files=files, plan=plan)


def format_summary(summary: dict) -> str:
    """The summary as an aligned two-column table (the ``run`` command prints it)."""
    rows = []

    def walk(prefix: str, value) -> None:
        if isinstance(value, dict):
            for key in value:
                walk(f"{prefix}.{key}" if prefix else key, value[key])
        else:
            rows.append((prefix, value))

    walk("", summary)
    width = max(len(k) for k, _ in rows)
    lines = []
    for key, value in rows:
        if isinstance(value, float):
            text = f"{value:.4g}" if abs(value) < 1e4 else f"{value:.0f}"
        else:
            text = str(value)
        lines.append(f"{key:<{width}}  {text}")
    return "\n".join(lines)
