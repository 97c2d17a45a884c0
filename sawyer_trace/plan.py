"""Plan a scenario: task-space path → IK → timed joint trajectory, as one plain :class:`Plan`.

The closed-loop stage consumes the :class:`Plan` directly (its trajectory is
evaluable at any time); ``sawyer-trace plan`` writes it as ``plan.npz``:

=================  ===========  ==========================================================
key                shape        meaning
=================  ===========  ==========================================================
joint_names        (n,) str     joint order of every array below (MuJoCo qpos order)
waypoint_q         (M, n) rad   IK solution of every reachable waypoint
waypoint_t         (M,) s       when the trajectory reaches it (bspline: its control time)
waypoint_index     (M,) int     index of the waypoint in the task path
waypoint_position  (M, 3) m     its target position (world)
waypoint_quat      (M, 4)       its target orientation, quaternion w, x, y, z
waypoint_kind      (M,) int8    0 approach, 1 travel, 2 trace
t                  (K,) s       sample times k / sample_rate, k = 0 … ceil(duration·rate)
q, qd, qdd         (K, n)       joint positions (rad), velocities (rad/s), accelerations (rad/s²)
=================  ===========  ==========================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sawyer_trace.atomic import atomic_path
from sawyer_trace.errors import UserError
from sawyer_trace.ik import IKResult, PathIK, UnreachableWaypoints
from sawyer_trace.progress import Progress
from sawyer_trace.scenario import IKConfig, Scenario, TrajectoryConfig
from sawyer_trace.trajectory import JointTrajectory, TrajectorySample, time_path

if TYPE_CHECKING:
    from sawyer_trace.model import Robot
    from sawyer_trace.paths import TaskPath

TRACE_KIND = 2  # sawyer_trace.paths.Kind.TRACE (not imported here: the paths stack loads OpenCV)


@dataclass(frozen=True, eq=False)
class Plan:
    """Everything the closed-loop stage needs to follow a path.

    ``task_path`` all waypoints as built (a :class:`sawyer_trace.paths.TaskPath`);
    ``ik`` solutions of the reachable ones (``ik.index`` into ``task_path``) and the
    report over all; ``trajectory`` through ``ik.q``; ``velocity_limits``
    (rad/s) and ``acceleration_limits`` (rad/s²) it was fitted within;
    ``sample_rate`` (Hz) the simulation rate. Joint arrays in qpos order.
    """

    task_path: TaskPath
    ik: IKResult
    trajectory: JointTrajectory
    joint_names: tuple[str, ...]
    velocity_limits: np.ndarray
    acceleration_limits: np.ndarray
    sample_rate: float

    @property
    def waypoint_q(self) -> np.ndarray:
        return self.ik.q

    @property
    def waypoint_index(self) -> np.ndarray:
        return self.ik.index

    def sample(self, rate: float | None = None) -> TrajectorySample:
        """The trajectory on the grid k / rate (default: the simulation rate)."""
        return self.trajectory.sample(self.sample_rate if rate is None else rate)

    def peak_speed(self, sample: TrajectorySample | None = None) -> tuple[float, str]:
        """Largest |q̇| / v_max over the samples and joints, and that joint."""
        sample = self.sample() if sample is None else sample
        ratio = (np.abs(sample.qd) / self.velocity_limits).max(axis=0)
        j = int(np.argmax(ratio))
        return float(ratio[j]), self.joint_names[j]

    def summary(self, sample: TrajectorySample | None = None) -> str:
        """The IK report and the trajectory figures, a few lines."""
        fraction, joint = self.peak_speed(sample)
        traj = self.trajectory
        return (f"{self.ik.report.summary()}\n"
                f"trajectory: {traj.kind}, {len(traj.waypoint_q)} waypoints, duration {traj.duration:.3f} s, "
                f"{len(traj.stops) - 1} piece(s); peak joint speed {fraction:.1%} of its limit ({joint})")


def trace_segments(kind: np.ndarray, segment: np.ndarray) -> np.ndarray:
    """(N-1,) bool: True where waypoint i → i+1 runs along one traced boundary."""
    kind = np.asarray(kind)
    segment = np.asarray(segment)
    return (kind[1:] == TRACE_KIND) & (kind[:-1] == TRACE_KIND) & (segment[1:] == segment[:-1])


def trace_steps(plan: "Plan", waypoint: np.ndarray) -> np.ndarray:
    """(K,) bool for simulation steps heading to task-path waypoints ``waypoint`` (K,): True when that waypoint
    and the reachable waypoint before it in the plan lie on one traced boundary (the step runs along it)."""
    path = plan.task_path
    index = np.asarray(plan.ik.index)
    along = np.zeros(len(path.position), dtype=bool)
    along[index[1:]] = trace_segments(np.asarray(path.kind)[index], np.asarray(path.segment)[index])
    return along[np.asarray(waypoint, dtype=np.int64)]


def _contact_timing(task_path, index: np.ndarray) -> dict:
    """The pen's force ramps (a :class:`sawyer_trace.tool.ContactPath`): segment minimum durations and rests,
    over the reachable waypoints ``index``."""
    min_time = getattr(task_path, "min_time", None)
    if min_time is None:
        return {}
    # a segment between reachable waypoints spans the path's segments in between: the longest minimum counts
    spans = np.maximum.reduceat(np.r_[np.asarray(min_time, dtype=float), 0.0], index)[:-1] if len(index) > 1 \
        else np.zeros(0)
    return {"min_durations": spans, "rests": np.asarray(task_path.rest)[index]}


def path_ik(robot: Robot, config: IKConfig) -> PathIK:
    """The IK solver a scenario's ``[ik]`` section describes."""
    return PathIK(robot, weights=config.weights, orientation=config.orientation,
                  position_tolerance=config.position_tolerance,
                  orientation_tolerance=math.radians(config.orientation_tolerance_deg),
                  max_iterations=config.max_iterations, lm_damping=config.lm_damping,
                  posture_cost=config.posture_cost, flip_threshold=config.flip_threshold,
                  check_collisions=config.check_collisions)


def plan_path(robot: Robot, task_path: TaskPath, ik_config: IKConfig = IKConfig(), trajectory_config: TrajectoryConfig = TrajectoryConfig(),
              *, progress: bool = True, source: str | None = None) -> Plan:
    """IK over ``task_path`` (a TaskPath) from the neutral pose, then the timed trajectory.

    Raises :class:`~sawyer_trace.ik.UnreachableWaypoints` (a UserError naming ``source``)
    when a waypoint is unreachable and ``ik_config.on_unreachable`` is ``"error"``.
    """
    solver = path_ik(robot, ik_config)
    q_start = np.array(robot.neutral_q, dtype=float)
    q_start[list(robot.joint_names).index("head_pan")] = ik_config.head_pan
    with Progress(len(task_path.position), "IK solve", unit="waypoints", enabled=progress) as bar:
        result = solver.solve_path(task_path.position, task_path.quat, q_start, progress=bar.set)
    report = result.report
    if len(report.unreachable_indices) and ik_config.on_unreachable == "error":
        raise UnreachableWaypoints(report, file=source, field="ik")
    if len(result.q) < 2:
        if len(report.unreachable_indices):
            raise UnreachableWaypoints(report, file=source, field="ik")
        raise UserError(f"the path has {len(result.q)} waypoint(s); a plan needs at least two", file=source)
    if not np.any(np.abs(np.diff(result.q, axis=0)) > 0):
        raise UserError(f"all {len(result.q)} waypoints are the same pose: there is nothing to move along",
                        file=source, field="source")
    index = result.index
    vmax = np.asarray(robot.velocity_limits, dtype=float) * trajectory_config.velocity_fraction
    amax = np.full(len(vmax), trajectory_config.acceleration_limit)
    trajectory = time_path(result.q, task_path.position[index],
                           trace_segments(task_path.kind[index], task_path.segment[index]),
                           kind=trajectory_config.kind, degree=trajectory_config.bspline_degree,
                           trace_speed=trajectory_config.trace_speed, travel_speed=trajectory_config.travel_speed,
                           velocity_limits=vmax, acceleration_limits=amax,
                           **_contact_timing(task_path, index))
    return Plan(task_path=task_path, ik=result, trajectory=trajectory, joint_names=tuple(robot.joint_names),
                velocity_limits=vmax, acceleration_limits=amax, sample_rate=trajectory_config.sample_rate)


def plan_scenario(scenario: Scenario, base_dir: str | Path | None = None, *, source: str | None = None,
                  progress: bool = True) -> Plan:
    """Build the scenario's task path (``base_dir`` resolves its relative file names) and plan it
    on the embedded Sawyer; ``source`` names the scenario file in error messages."""
    from sawyer_trace.model import load_sawyer
    from sawyer_trace.paths import build_task_path

    task_path = build_task_path(scenario, base_dir)
    return plan_path(load_sawyer(), task_path, scenario.ik, scenario.trajectory, progress=progress, source=source)


def write_plan(plan: Plan, destination: str | Path, sample: TrajectorySample | None = None) -> Path:
    """Write ``plan.npz`` (keys in the module docstring) atomically; returns its path."""
    sample = plan.sample() if sample is None else sample
    index = plan.waypoint_index
    path = plan.task_path
    destination = Path(destination)
    with atomic_path(destination) as tmp:
        with open(tmp, "wb") as handle:
            np.savez_compressed(
                handle, joint_names=np.array(plan.joint_names), waypoint_q=plan.waypoint_q,
                waypoint_t=plan.trajectory.waypoint_times, waypoint_index=index,
                waypoint_position=np.asarray(path.position)[index], waypoint_quat=np.asarray(path.quat)[index],
                waypoint_kind=np.asarray(path.kind)[index], t=sample.t, q=sample.q, qd=sample.qd, qdd=sample.qdd)
    return destination
