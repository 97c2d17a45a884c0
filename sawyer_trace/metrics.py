"""How well a run traced its shape: tracking error and shape error, kept apart.

*Tracking* error is the measured end effector against the forward kinematics
of the reference the controller was given, over the whole run: how good the
controller is. *Shape* error is the measured end effector against the
geometric shape itself, on trace segments only: how faithful the whole
pipeline (waypoints, IK, interpolation, control) is. For boundaries
(images, parametric shapes, CSV traces) it is the Euclidean distance to the
nearest point of the boundary polyline, plus the symmetric Hausdorff distance
between the traced path and the boundary; for the membrane it is the vertical
distance to the surface (no Hausdorff: a surface is not a curve to match).
The same shape error of the *reference* (FK of q_ref) is what the plan
promises. For boundaries the executed error is at most it plus the tracking
error (triangle inequality); for a surface the vertical distance can also grow
by the surface slope times the horizontal part of the tracking error.

A step counts as tracing when the waypoint being approached and the reachable
waypoint before it in the plan are trace waypoints of the same boundary
(:func:`sawyer_trace.plan.trace_steps`).

:class:`RunMetrics` is a simulation subscriber: it reduces each chunk as it
arrives (nothing is kept per step except the traced points for Hausdorff)
and :meth:`RunMetrics.summary` returns the nested dict written to
``summary.json`` (every key is documented in docs/control.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sawyer_trace.paths.reference import PolylineReference
from sawyer_trace.plan import Plan, trace_steps
from sawyer_trace.rotations import quat_angles
from sawyer_trace.simtypes import SimContext, SimEvent, SimOutcome, SimSubscriber, StateChunk


@dataclass
class _Stat:
    """Running sum of squares, count and maximum of a non-negative quantity."""

    sum_sq: float = 0.0
    count: int = 0
    max: float = 0.0

    def add(self, values: np.ndarray) -> None:
        if len(values):
            self.sum_sq += float(np.dot(values, values))
            self.count += len(values)
            self.max = max(self.max, float(values.max()))

    @property
    def rms(self) -> float:
        return math.sqrt(self.sum_sq / self.count) if self.count else 0.0


@dataclass
class RunMetrics(SimSubscriber):
    """Accumulates the fidelity metrics of a run (a :class:`~sawyer_trace.simtypes.SimSubscriber`)."""

    joint_names: tuple[str, ...]
    effort_limits: np.ndarray
    plan: Plan | None = None
    tracking: _Stat = field(default_factory=_Stat)
    orientation: _Stat = field(default_factory=_Stat)
    trace: _Stat = field(default_factory=_Stat)
    trace_plan: _Stat = field(default_factory=_Stat)
    trace_orientation: _Stat = field(default_factory=_Stat)
    joint_sum_sq: np.ndarray | None = None
    joint_max: np.ndarray | None = None
    torque_peak: np.ndarray | None = None
    steps: int = 0
    saturated_steps: int = 0
    reached: list[int] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    outcome: SimOutcome | None = None
    traced_points: dict[int, list[np.ndarray]] = field(default_factory=dict)
    mode: str = "trajectory"

    # ------------------------------------------------------------------ subscriber
    def on_start(self, context: SimContext) -> None:
        self.plan = context.plan
        self.mode = context.mode
        path = self.plan.task_path
        self._segment = np.asarray(path.segment)
        self._reference = path.reference
        self._polylines = isinstance(path.reference, PolylineReference)
        n = len(self.joint_names)
        self.joint_sum_sq = np.zeros(n)
        self.joint_max = np.zeros(n)
        self.torque_peak = np.zeros(n)

    def on_chunk(self, chunk: StateChunk) -> None:
        ref_pos = chunk.ref_ee_pos
        self.tracking.add(np.linalg.norm(chunk.ee_pos - ref_pos, axis=1))
        self.orientation.add(quat_angles(chunk.ee_quat, chunk.ref_ee_quat))
        joint_error = np.abs(chunk.q_ref - chunk.qpos)
        self.joint_sum_sq += np.sum(joint_error ** 2, axis=0)
        self.joint_max = np.maximum(self.joint_max, joint_error.max(axis=0))
        self.torque_peak = np.maximum(self.torque_peak, np.abs(chunk.torque).max(axis=0))
        self.steps += len(chunk)
        self.saturated_steps += int(chunk.saturated.sum())
        self._trace_rows(chunk, ref_pos)

    def _trace_rows(self, chunk: StateChunk, ref_pos: np.ndarray) -> None:
        target = chunk.waypoint
        on_trace = trace_steps(self.plan, target)
        if not on_trace.any() or self._reference is None:
            return
        self.trace_orientation.add(quat_angles(chunk.ee_quat[on_trace], chunk.target_quat[on_trace]))
        segments = self._segment[target]
        for seg in np.unique(segments[on_trace]):
            rows = on_trace & (segments == seg)
            points = chunk.ee_pos[rows]
            if self._polylines:
                distances = self._reference.distance(points, segment=int(seg))
                self.trace.add(distances)
                self.trace_plan.add(self._reference.distance(ref_pos[rows], segment=int(seg)))
                self.traced_points.setdefault(int(seg), []).append(points)
            else:
                self.trace.add(self._reference.distance(points))
                self.trace_plan.add(self._reference.distance(ref_pos[rows]))

    def on_event(self, event: SimEvent) -> None:
        if event.kind == "waypoint_reached" and self.mode == "supervisor":
            self.reached.append(int(event.detail["waypoint"]))
        elif event.kind == "warning":
            self.warnings.append(str(event.detail.get("message", "")))

    def on_finish(self, outcome: SimOutcome) -> None:
        self.outcome = outcome

    # ------------------------------------------------------------------ results
    def hausdorff(self) -> float | None:
        """The largest symmetric Hausdorff distance (m) between a traced boundary and its shape, or None.

        Per boundary, :meth:`~sawyer_trace.paths.reference.PolylineReference.hausdorff` of the traced path
        (an open polyline) and the boundary.
        """
        if not self.traced_points or not self._polylines:
            return None
        return max(self._reference.hausdorff(np.vstack(parts), seg, closed=False)
                   for seg, parts in sorted(self.traced_points.items()))

    def summary(self, wall_s: float) -> dict:
        """The nested metrics dict of ``summary.json`` (lengths in mm, angles in degrees)."""
        ik_report = self.plan.ik.report
        n_waypoints = len(self.plan.task_path.position)
        failed = n_waypoints - len(self.plan.ik.index)
        peak_ratio = self.torque_peak / self.effort_limits
        worst = int(np.argmax(peak_ratio))
        steps = max(self.steps, 1)
        hausdorff = self.hausdorff()
        outcome = self.outcome
        summary = {
            "ok": bool(outcome.ok) if outcome else False,
            "reason": outcome.reason if outcome else "not run",
            "mode": self.mode,
            "tracking": {"rms_mm": self.tracking.rms * 1e3, "max_mm": self.tracking.max * 1e3},
            "trace": {
                "metric": "distance to boundary" if self._polylines else "vertical distance to surface",
                "samples": self.trace.count,
                "rms_mm": self.trace.rms * 1e3, "max_mm": self.trace.max * 1e3,
                "hausdorff_mm": None if hausdorff is None else hausdorff * 1e3,
                "plan_rms_mm": self.trace_plan.rms * 1e3, "plan_max_mm": self.trace_plan.max * 1e3,
            },
            "orientation": {"max_deg": math.degrees(self.orientation.max),
                            "trace_max_deg": math.degrees(self.trace_orientation.max)},
            "joints": {
                "rms_rad": float(np.sqrt(self.joint_sum_sq.sum() / (steps * len(self.joint_names)))),
                "max_rad": float(self.joint_max.max()),
                "max_rad_by_joint": dict(zip(self.joint_names, map(float, self.joint_max))),
            },
            "torque": {
                "peak_ratio": float(peak_ratio[worst]), "peak_joint": self.joint_names[worst],
                "peak_ratio_by_joint": dict(zip(self.joint_names, map(float, peak_ratio))),
                "saturated_steps": self.saturated_steps,
            },
            "ik": {"waypoints": n_waypoints, "failed": failed,
                   "max_position_residual_mm":
                       float(np.max(ik_report.position_error[ik_report.reachable], initial=0.0)) * 1e3},
            "sim": {"steps": self.steps, "time_s": (outcome.time if outcome else 0.0), "wall_s": wall_s,
                    "real_time_factor": (outcome.time / wall_s) if outcome and wall_s > 0 else None,
                    "warnings": len(self.warnings)},
        }
        if self.mode == "supervisor":
            planned = [int(i) for i in self.plan.ik.index]
            summary["supervisor"] = {"reached": len(self.reached), "waypoints": len(planned),
                                     # the reached waypoints are the plan's, in plan order, none skipped
                                     "in_order": self.reached == planned[:len(self.reached)]}
        return summary
