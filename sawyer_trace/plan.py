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

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sawyer_trace.atomic import atomic_path
from sawyer_trace.errors import UserError
from sawyer_trace.ik import IKResult, PathIK, UnreachableWaypoints, compiled_loaded, require_compiled
from sawyer_trace.model import Robot
from sawyer_trace.names import HEAD_PAN
from sawyer_trace.pathtypes import Kind, TaskPath, trace_segments
from sawyer_trace.progress import Progress
from sawyer_trace.scenario import IKConfig, TrajectoryConfig
from sawyer_trace.tool import ContactPath
from sawyer_trace.trajectory import (
    ExactTrajectory,
    JointTrajectory,
    Limits,
    TrajectorySample,
    exact_trajectory,
    reference_kinks,
    time_path,
    torque_limits,
)


@dataclass(frozen=True)
class Waypoints:
    """The task-space targets a plan visits, in plan order (the reachable ones).

    ``index`` (M,) into the task path; ``q`` (M, nq) their IK solutions;
    ``position`` (M, 3) m; ``quat`` (M, 4) w, x, y, z; ``kind`` and ``segment``
    (M,) as in the task path; ``time`` (M,) s: when the plan's trajectory reaches each.
    """

    index: np.ndarray
    q: np.ndarray
    position: np.ndarray
    quat: np.ndarray
    kind: np.ndarray
    segment: np.ndarray
    time: np.ndarray

    def trace_bounds(self) -> list[tuple[int, int, int]]:
        """``(segment, first, last)`` plan positions of each traced boundary's trace waypoints."""
        bounds = []
        trace = self.kind == Kind.TRACE
        for seg in np.unique(self.segment[trace]):
            where = np.flatnonzero(trace & (self.segment == seg))
            bounds.append((int(seg), int(where[0]), int(where[-1])))
        return bounds


@dataclass(frozen=True, eq=False)
class Plan:
    """Everything the closed-loop stage needs to follow a path.

    ``task_path`` all waypoints as built (a :class:`sawyer_trace.pathtypes.TaskPath`);
    ``ik`` solutions of the reachable ones (``ik.index`` into ``task_path``) and the
    report over all; ``trajectory`` through ``ik.q``; ``velocity_limits``
    (rad/s) and ``acceleration_limits`` (rad/s²) it was fitted within;
    ``sample_rate`` (Hz) the rate :meth:`sample` uses by default (``plan.npz``): ``trajectory.sample_rate``, else
    the simulation rate 1 / timestep of the robot's model. Joint arrays in qpos order.
    """

    task_path: TaskPath
    ik: IKResult
    trajectory: JointTrajectory
    joint_names: tuple[str, ...]
    velocity_limits: np.ndarray
    acceleration_limits: np.ndarray
    sample_rate: float
    trace_speed: float | None = None

    @property
    def waypoint_q(self) -> np.ndarray:
        return self.ik.q

    @property
    def waypoint_index(self) -> np.ndarray:
        return self.ik.index

    def waypoints(self) -> Waypoints:
        """The reachable waypoints with their solutions and times (what the simulator and ``plan.npz`` use)."""
        path = self.task_path
        index = np.asarray(self.ik.index)
        return Waypoints(index=index, q=np.asarray(self.ik.q), position=np.asarray(path.position)[index],
                         quat=np.asarray(path.quat)[index], kind=np.asarray(path.kind)[index],
                         segment=np.asarray(path.segment)[index], time=np.asarray(self.trajectory.waypoint_times))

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
        text = (f"{self.ik.report.summary()}\n"
                f"trajectory: {traj.kind}, {len(traj.waypoint_q)} waypoints, duration {traj.duration:.3f} s, "
                f"{len(traj.stops) - 1} piece(s); peak joint speed {fraction:.1%} of its limit ({joint})")
        if isinstance(traj, ExactTrajectory) and self.trace_speed is not None:
            fig = traj.figures(self.trace_speed)
            corner = "none" if fig.corner_speed is None else f"slowest at {fig.corner_speed * 1e3:.1f} mm/s"
            slow = "no trace" if fig.slow_fraction is None else f"{fig.slow_fraction:.1%} of the trace length"
            text += (f"\n  exact path: {fig.grid} samples; {fig.corners} corner(s), {corner}; below 95 % of "
                     f"trace_speed: {slow} (corner blends aside)")
        return text


def trace_steps(plan: Plan, waypoint: np.ndarray) -> np.ndarray:
    """(K,) bool for simulation steps heading to task-path waypoints ``waypoint`` (K,): True when that waypoint
    and the reachable waypoint before it in the plan lie on one traced boundary (the step runs along it)."""
    path = plan.task_path
    index = np.asarray(plan.ik.index)
    along = np.zeros(len(path.position), dtype=bool)
    along[index[1:]] = trace_segments(np.asarray(path.kind)[index], np.asarray(path.segment)[index])
    return along[np.asarray(waypoint, dtype=np.int64)]


def _contact_timing(task_path: TaskPath, index: np.ndarray) -> dict:
    """The pen's force ramps (a :class:`sawyer_trace.tool.ContactPath`): segment minimum durations and rests,
    over the reachable waypoints ``index``."""
    if not isinstance(task_path, ContactPath) or task_path.min_time is None:
        return {}
    min_time = task_path.min_time
    # a segment between reachable waypoints spans the path's segments in between: the longest minimum counts
    spans = np.maximum.reduceat(np.r_[np.asarray(min_time, dtype=float), 0.0], index)[:-1] if len(index) > 1 \
        else np.zeros(0)
    return {"min_durations": spans, "rests": np.asarray(task_path.rest)[index]}


def _drawn_points(task_path: TaskPath) -> np.ndarray:
    """The points of the path that lie on its shape: the waypoints, or with the pen (a
    :class:`sawyer_trace.tool.ContactPath`) the surface points its tip touches, where it touches one (the
    waypoints are the rest tip, pressed past them)."""
    position = np.asarray(task_path.position, dtype=float)
    contact = task_path.contact if isinstance(task_path, ContactPath) else None
    if contact is None:
        return position
    contact = np.asarray(contact, dtype=float)
    return np.where(np.isfinite(contact).all(axis=1, keepdims=True), contact, position)


def start_configuration(robot: Robot, ik_config: IKConfig) -> np.ndarray:
    """Where a plan starts: the robot's home pose, its held joints at their profile angles (``ik.head_pan``
    for a held ``head_pan``)."""
    q = np.array(robot.home_q, dtype=float)
    held = dict(robot.profile.held)
    if HEAD_PAN in held:
        held[HEAD_PAN] = ik_config.head_pan
    names = list(robot.joint_names)
    for name, value in held.items():
        q[names.index(name)] = value
    return q


def plan_path(robot: Robot, task_path: TaskPath, ik_config: IKConfig = IKConfig(),
              trajectory_config: TrajectoryConfig = TrajectoryConfig(),
              *, progress: bool = True, source: str | None = None) -> Plan:
    """IK over ``task_path`` (a TaskPath) from the neutral pose, then the timed trajectory.

    Raises :class:`~sawyer_trace.ik.UnreachableWaypoints` (a UserError naming ``source``)
    when a waypoint is unreachable and ``ik_config.on_unreachable`` is ``"error"``.
    """
    solver = PathIK(robot, ik_config)
    q_start = start_configuration(robot, ik_config)
    if ik_config.compiled:
        require_compiled(source)
        if progress and not compiled_loaded():
            print("IK: loading the compiled loop (numba compiles it on a machine's first use: about half a minute)",
                  file=sys.stderr)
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
    traced = trace_segments(task_path.kind[index], task_path.segment[index])
    trajectory: JointTrajectory
    if trajectory_config.kind == "exact":
        limits = Limits(velocity=vmax, acceleration=amax,
                        torque=torque_limits(robot, trajectory_config.torque_fraction),
                        trace_speed=trajectory_config.trace_speed, travel_speed=trajectory_config.travel_speed,
                        jerk=trajectory_config.jerk_limit)
        with Progress(len(result.q), "trajectory", unit="waypoints", enabled=progress) as bar:
            trajectory = exact_trajectory(robot, ik_config, trajectory_config, result.q, task_path.position[index],
                                          task_path.quat[index], traced, limits,
                                          kinks=reference_kinks(task_path.reference, _drawn_points(task_path)[index]),
                                          progress=bar.set, **_contact_timing(task_path, index))
    else:
        trajectory = time_path(result.q, task_path.position[index], traced,
                               kind=trajectory_config.kind, degree=trajectory_config.bspline_degree,
                               trace_speed=trajectory_config.trace_speed, travel_speed=trajectory_config.travel_speed,
                               velocity_limits=vmax, acceleration_limits=amax,
                               **_contact_timing(task_path, index))
    return Plan(task_path=task_path, ik=result, trajectory=trajectory, joint_names=tuple(robot.joint_names),
                velocity_limits=vmax, acceleration_limits=amax,
                sample_rate=trajectory_config.sample_rate or 1.0 / float(robot.model.opt.timestep),
                trace_speed=trajectory_config.trace_speed)


def write_plan(plan: Plan, destination: str | Path, sample: TrajectorySample | None = None) -> Path:
    """Write ``plan.npz`` (keys in the module docstring) atomically; returns its path."""
    sample = plan.sample() if sample is None else sample
    wp = plan.waypoints()
    destination = Path(destination)
    with atomic_path(destination) as tmp:
        with open(tmp, "wb") as handle:
            np.savez_compressed(
                handle, joint_names=np.array(plan.joint_names), waypoint_q=wp.q, waypoint_t=wp.time,
                waypoint_index=wp.index, waypoint_position=wp.position, waypoint_quat=wp.quat,
                waypoint_kind=wp.kind, t=sample.t, q=sample.q, qd=sample.qd, qdd=sample.qdd)
    return destination
