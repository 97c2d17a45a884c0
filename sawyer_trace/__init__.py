"""sawyer-trace: a simulated Rethink Sawyer arm tracing shapes under full rigid-body dynamics.

Pipeline (each stage takes and returns plain data)::

    load_scenario -> plan_scenario (robot, path, order, IK, trajectory) -> simulate -> summary.json, run.mcap, ...
      Scenario       PlannedRun (.plan: Plan)                              StateChunk / SimEvent -> subscribers

From Python, the whole run in two calls::

    import sawyer_trace as st
    loaded = st.load_scenario("circle", {"output.video": False})
    result = st.run_scenario(loaded, "runs/circle")
    result.summary["tracking"]["rms_mm"]

or stage by stage: :func:`build_task_path` (or :func:`plan_task_path` for orders that need the robot),
:func:`load_robot`, :func:`plan_path`, :func:`prepare_run`, :func:`simulate` (see ``docs/api.md``).

Conventions: SI units (m, rad, s, N*m); quaternions in MuJoCo order (w, x, y, z);
joint vectors in MuJoCo ``qpos`` order. Bad input raises :class:`UserError`
(one line naming the file, the field and what is valid).

Importing the package is cheap: every name below is loaded from its module on
first use (MuJoCo, mink and OpenCV are imported only when a name needs them).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: Public name -> the module that defines it. Names load on first attribute access (PEP 562).
_EXPORTS: dict[str, str] = {
    # scenario: the schema, loading, overrides
    "load_scenario": "sawyer_trace.scenario",
    "scenario_from_dict": "sawyer_trace.scenario",
    "embedded_scenarios": "sawyer_trace.scenario",
    "describe_schema": "sawyer_trace.scenario",
    "LoadedScenario": "sawyer_trace.scenario",
    "Scenario": "sawyer_trace.scenario",
    # task-space path
    "build_task_path": "sawyer_trace.paths",
    "TaskPath": "sawyer_trace.pathtypes",
    "Kind": "sawyer_trace.pathtypes",
    # robot model
    "load_robot": "sawyer_trace.model",
    "load_sawyer": "sawyer_trace.model",
    "convert_urdf": "sawyer_trace.model",
    "load_mjcf": "sawyer_trace.model",
    "write_scene": "sawyer_trace.model",
    "ConvertOptions": "sawyer_trace.model",
    "Robot": "sawyer_trace.model",
    "RobotProfile": "sawyer_trace.model",
    # planning: IK and trajectory
    "plan_path": "sawyer_trace.plan",
    "plan_scenario": "sawyer_trace.pipeline",
    "plan_task_path": "sawyer_trace.pipeline",
    "PlannedRun": "sawyer_trace.pipeline",
    "PlannedPath": "sawyer_trace.pipeline",
    "write_plan": "sawyer_trace.plan",
    "Plan": "sawyer_trace.plan",
    "Waypoints": "sawyer_trace.plan",
    "PathIK": "sawyer_trace.ik",
    "IKResult": "sawyer_trace.ik",
    "JointTrajectory": "sawyer_trace.trajectory",
    # closed loop
    "build_plant": "sawyer_trace.control",
    "Plant": "sawyer_trace.control",
    "simulate": "sawyer_trace.sim",
    "StateChunk": "sawyer_trace.sim",
    "SimEvent": "sawyer_trace.sim",
    "SimContext": "sawyer_trace.sim",
    "SimOutcome": "sawyer_trace.sim",
    "SimSubscriber": "sawyer_trace.sim",
    "RunMetrics": "sawyer_trace.metrics",
    # whole runs
    "run_scenario": "sawyer_trace.runner",
    "prepare_run": "sawyer_trace.runner",
    "format_summary": "sawyer_trace.runner",
    "RunResult": "sawyer_trace.runner",
    "RunSetup": "sawyer_trace.runner",
    # recordings
    "make_recorders": "sawyer_trace.record.recorders",
    "load_recording": "sawyer_trace.record.reader",
    "Recording": "sawyer_trace.record.reader",
    # errors
    "UserError": "sawyer_trace.errors",
    "RunFailed": "sawyer_trace.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    if name == "__version__":
        from sawyer_trace.version import package_version

        value: Any = package_version()
    elif name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    else:
        raise AttributeError(f"module 'sawyer_trace' has no attribute {name!r}")
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # static checkers and IDEs see the real objects
    from sawyer_trace.control import Plant, build_plant
    from sawyer_trace.errors import RunFailed, UserError
    from sawyer_trace.ik import IKResult, PathIK
    from sawyer_trace.metrics import RunMetrics
    from sawyer_trace.model import (
        ConvertOptions,
        Robot,
        RobotProfile,
        convert_urdf,
        load_mjcf,
        load_robot,
        load_sawyer,
        write_scene,
    )
    from sawyer_trace.paths import build_task_path
    from sawyer_trace.pathtypes import Kind, TaskPath
    from sawyer_trace.pipeline import PlannedPath, PlannedRun, plan_scenario, plan_task_path
    from sawyer_trace.plan import Plan, Waypoints, plan_path, write_plan
    from sawyer_trace.record.reader import Recording, load_recording
    from sawyer_trace.record.recorders import make_recorders
    from sawyer_trace.runner import RunResult, RunSetup, format_summary, prepare_run, run_scenario
    from sawyer_trace.scenario import (
        LoadedScenario,
        Scenario,
        describe_schema,
        embedded_scenarios,
        load_scenario,
        scenario_from_dict,
    )
    from sawyer_trace.sim import SimContext, SimEvent, SimOutcome, SimSubscriber, StateChunk, simulate
    from sawyer_trace.trajectory import JointTrajectory

    __version__: str
