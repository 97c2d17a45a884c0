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

:class:`RunMetrics` is a simulation subscriber: it reduces the chunks as they
arrive, :data:`CHUNKS_REDUCED_TOGETHER` at a time (nothing is kept per step beyond the batch but
each boundary's last traced point and its vertices' distances for Hausdorff),
and :meth:`RunMetrics.summary` returns the nested dict written to
``summary.json`` (every key is documented in docs/control.md).

With the pen (``tool.kind = "pen"``) :class:`ContactMetrics` adds the
``contact`` keys of ``summary.json`` (documented in docs/drawing.md): the
normal force against ``control.contact_force`` on trace steps (the touch-down
and lift-off ramps lie outside them), steps over ``tool.max_force``, the ink
(:class:`~sawyer_trace.metrics.ink.InkTrace`) against the reference shape
(coverage, gaps and spill within :data:`INK_TOLERANCE`), touch-downs and
lift-offs against the plan, and the tracking error split into its part along
the surface (tangential) and across it (normal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sawyer_trace.metrics.contact import ContactMetrics, tip_centres
from sawyer_trace.metrics.stats import Stat
from sawyer_trace.pathtypes import Kind
from sawyer_trace.plan import Plan, trace_steps
from sawyer_trace.reference import PolylineReference, SurfaceReference
from sawyer_trace.rotations import quat_angles
from sawyer_trace.sim import SimContext, SimEvent, SimOutcome, SimSubscriber, StateChunk
from sawyer_trace.tool import ContactPath

#: Chunks reduced together (see RunMetrics._reduce_held): numpy's and the k-d tree's overhead per call is then
#: paid once per batch.
CHUNKS_REDUCED_TOGETHER = 8


@dataclass
class RunMetrics(SimSubscriber):
    """Accumulates the fidelity metrics of a run (a :class:`~sawyer_trace.sim.SimSubscriber`)."""

    joint_names: tuple[str, ...]
    effort_limits: np.ndarray
    plan: Plan | None = None
    tracking: Stat = field(default_factory=Stat)
    orientation: Stat = field(default_factory=Stat)
    trace: Stat = field(default_factory=Stat)
    trace_plan: Stat = field(default_factory=Stat)
    trace_orientation: Stat = field(default_factory=Stat)
    joint_sum_sq: np.ndarray | None = None
    joint_max: np.ndarray | None = None
    torque_peak: np.ndarray | None = None
    steps: int = 0
    saturated_steps: int = 0
    reached: list[int] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    outcome: SimOutcome | None = None
    #: per traced boundary, the last point traced along it (m): where the next chunk's stretch joins on
    traced_last: dict[int, np.ndarray] = field(default_factory=dict)
    #: per traced boundary, the largest distance of a traced point to it so far (m): one half of the Hausdorff
    traced_to_boundary: dict[int, float] = field(default_factory=dict)
    #: per traced boundary, the distance of each of its vertices to the path traced along it so far (m): the
    #: other half, kept batch by batch (the new stretch, joined to the last point before it)
    boundary_to_traced: dict[int, np.ndarray] = field(default_factory=dict)
    mode: str = "trajectory"
    contact: ContactMetrics | None = None
    #: chunks not reduced yet
    _held: list[StateChunk] = field(default_factory=list, init=False, repr=False)

    # ------------------------------------------------------------------ subscriber
    def on_start(self, context: SimContext) -> None:
        self.plan = context.plan
        self.mode = context.mode
        path = self.plan.task_path
        self._segment = np.asarray(path.segment)
        self._reference = path.reference
        self._polylines = isinstance(path.reference, PolylineReference)
        self._pen = context.scenario.tool.kind == "pen"
        if isinstance(path, ContactPath) and isinstance(path.reference, SurfaceReference) and path.contact is not None:
            self._reference = drawn_lines(path)  # a line drawn on the surface is the shape, not the surface
            self._polylines = True
        n = len(self.joint_names)
        self.joint_sum_sq = np.zeros(n)
        self.joint_max = np.zeros(n)
        self.torque_peak = np.zeros(n)
        self._held = []
        if context.scenario.tool.kind == "pen":
            self.contact = ContactMetrics(context)

    def on_chunk(self, chunk: StateChunk) -> None:
        self._held.append(chunk)
        if len(self._held) >= CHUNKS_REDUCED_TOGETHER:
            self._reduce_held()
        if self.contact is not None:
            self.contact.on_chunk(chunk)

    def _reduce_held(self) -> None:
        """Reduce the chunks held, :data:`CHUNKS_REDUCED_TOGETHER` at a time: every per-step quantity computed
        once for all of them, the shape error in one distance query per boundary; the statistics still added
        chunk by chunk.

        Every per-step value is computed row by row (a distance is that of one point to its nearest segment,
        whatever else is in the query) and the sums are added per chunk, in order; the boundary's vertices
        are measured against the chunks' stretches joined into one polyline, which has exactly the segments
        of the stretches one by one. So the numbers are bit for bit those of reducing each chunk as it comes.
        """
        chunks, self._held = self._held, []
        if not chunks:
            return
        assert self.joint_max is not None and self.torque_peak is not None  # on_start made them, before any chunk
        bounds = np.cumsum([0, *map(len, chunks)]).tolist()
        spans = list(zip(bounds[:-1], bounds[1:]))

        def stack(name: str) -> np.ndarray:
            return np.concatenate([getattr(c, name) for c in chunks])

        ee_pos, ref_pos, ee_quat = stack("ee_pos"), stack("ref_ee_pos"), stack("ee_quat")
        tracking = np.linalg.norm(ee_pos - ref_pos, axis=1)
        orientation = quat_angles(ee_quat, stack("ref_ee_quat"))
        joint_error = np.abs(stack("q_ref") - stack("qpos"))
        for a, b in spans:  # sums in the order of the chunks (a chunk's own array, as it came)
            self.tracking.add(tracking[a:b].copy())
            self.orientation.add(orientation[a:b].copy())
            self.joint_sum_sq += np.sum(joint_error[a:b] ** 2, axis=0)
        self.joint_max = np.maximum(self.joint_max, joint_error.max(axis=0))
        self.torque_peak = np.maximum(self.torque_peak, np.abs(stack("torque")).max(axis=0))
        self.steps += bounds[-1]
        self.saturated_steps += int(stack("saturated").sum())
        if self._reference is not None:
            if self.contact is not None:  # the pen: where its ink lies, planned and measured
                ref_pos = ink_points(self.contact.surface, ref_pos, stack("ref_ee_quat"), self.contact.tip_radius)
                ee_pos = ink_points(self.contact.surface, ee_pos, ee_quat, self.contact.tip_radius)
            self._trace_rows(self._reference, spans, stack("waypoint"), ee_pos, ref_pos, ee_quat,
                             stack("target_quat"))

    def _trace_rows(self, reference: PolylineReference | SurfaceReference, spans: list[tuple[int, int]],
                    target: np.ndarray, ee_pos: np.ndarray, ref_pos: np.ndarray, ee_quat: np.ndarray,
                    target_quat: np.ndarray) -> None:
        """The shape error and the orientation error on the trace steps of the chunks ``spans`` (rows);
        ``reference``: the path's."""
        assert self.plan is not None  # on_start set it, before any chunk
        on_trace = trace_steps(self.plan, target)
        if not on_trace.any():
            return
        angles = quat_angles(ee_quat[on_trace], target_quat[on_trace])
        counts = np.cumsum([0, *(int(on_trace[a:b].sum()) for a, b in spans)]).tolist()
        segments = self._segment[target]
        held = []  # (boundary, traced points, their reference), per chunk and boundary, in order
        for (a, b), first, last in zip(spans, counts[:-1], counts[1:]):
            self.trace_orientation.add(angles[first:last].copy())
            on, seg_of = on_trace[a:b], segments[a:b]
            for seg in np.unique(seg_of[on]):
                rows = on & (seg_of == seg)
                held.append((int(seg), ee_pos[a:b][rows], ref_pos[a:b][rows]))
        measured: dict[int, np.ndarray] = {}
        planned: dict[int, np.ndarray] = {}
        for seg in dict.fromkeys(seg for seg, _, _ in held):
            mine = [(points, ref) for s, points, ref in held if s == seg]
            points = np.concatenate([p for p, _ in mine])
            if isinstance(reference, PolylineReference):  # as self._polylines
                refs = np.concatenate([r for _, r in mine])
                measured[seg], planned[seg] = reference.distance_guided(points, refs, segment=seg)
                self._keep_traced(reference, seg, points, measured[seg])
            else:
                measured[seg] = reference.distance(points)
                planned[seg] = reference.distance(np.concatenate([r for _, r in mine]))
        used = dict.fromkeys(measured, 0)
        for seg, points, _ in held:  # the statistics in the order of the rows, as chunk by chunk
            a = used[seg]
            used[seg] = b = a + len(points)
            self.trace.add(measured[seg][a:b].copy())
            self.trace_plan.add(planned[seg][a:b].copy())

    def _keep_traced(self, reference: PolylineReference, seg: int, points: np.ndarray,
                     distances: np.ndarray) -> None:
        """Both halves of boundary ``seg``'s Hausdorff distance (of ``reference``, the path's), with the traced
        ``points`` of a batch added."""
        last = self.traced_last.get(seg)
        stretch = points if last is None else np.vstack([last[None], points])  # joined to the path before
        self.traced_last[seg] = points[-1].copy()
        worst = float(distances.max())
        self.traced_to_boundary[seg] = max(self.traced_to_boundary.get(seg, worst), worst)
        near = reference.distance_from_boundary(seg, stretch, closed=False)
        kept = self.boundary_to_traced.get(seg)
        self.boundary_to_traced[seg] = near if kept is None else np.minimum(kept, near)

    def on_event(self, event: SimEvent) -> None:
        if event.kind == "waypoint_reached" and self.mode == "supervisor":
            self.reached.append(int(event.detail["waypoint"]))
        elif event.kind == "warning":
            self.warnings.append(str(event.detail.get("message", "")))

    def on_finish(self, outcome: SimOutcome) -> None:
        self._reduce_held()
        self.outcome = outcome
        if self.contact is not None:
            self.contact.ink.on_finish(outcome)

    # ------------------------------------------------------------------ results
    def hausdorff(self) -> float | None:
        """The largest symmetric Hausdorff distance (m) between a traced boundary and its shape, or None.

        Per boundary, the symmetric Hausdorff distance of the traced path (an open polyline) and the boundary
        (:meth:`~sawyer_trace.reference.PolylineReference.hausdorff`), from its two halves kept while
        the run went: the largest distance of a traced point to the boundary, and of a boundary vertex to the
        traced path.
        """
        self._reduce_held()
        if not self.traced_to_boundary or not self._polylines:
            return None
        return max(max(self.traced_to_boundary[seg], float(self.boundary_to_traced[seg].max()))
                   for seg in sorted(self.traced_to_boundary))

    def summary(self, wall_s: float) -> dict:
        """The nested metrics dict of ``summary.json`` (lengths in mm, angles in degrees)."""
        self._reduce_held()
        plan = self.plan
        assert plan is not None and self.joint_sum_sq is not None and self.joint_max is not None, \
            "on_start was not called"
        ik_report = plan.ik.report
        n_waypoints = len(plan.task_path.position)
        failed = n_waypoints - len(plan.ik.index)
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
                "metric": _metric(self._polylines, self._pen, isinstance(plan.task_path.reference, PolylineReference)),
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
        if self.contact is not None:
            summary["contact"] = self.contact.summary()
        if self.mode == "supervisor":
            planned = [int(i) for i in plan.ik.index]
            summary["supervisor"] = {"reached": len(self.reached), "waypoints": len(planned),
                                     # the reached waypoints are the plan's, in plan order, none skipped
                                     "in_order": self.reached == planned[:len(self.reached)]}
        return summary


def ink_points(surface, tips: np.ndarray, quats: np.ndarray, radius: float) -> np.ndarray:
    """Where a pen's tips lay their ink: the surface point nearest each tip sphere's centre, where the sphere
    touches it (pressed in, by the felt's squish in the soft contact, ``tool.solref``: about 0.2 mm at 2 N
    without sliding; on a slope, ``radius`` times the tilt away from the lowest point along the axis); off
    the surface, the sphere's point nearest it, as far above it as the tip is.

    ``surface``: the contact surface (``signed_distance``, ``normals``); ``tips`` (K, 3) m: the tip sphere's
    lowest point along the tool axis; ``quats`` (K, 4) w, x, y, z: the tool orientation (z from the flange to
    the tip); ``radius`` m: the tip sphere's.
    """
    centre = tip_centres(tips, quats, radius)
    normal = surface.normals(centre)
    return centre - np.minimum(surface.signed_distance(centre), radius)[:, None] * normal


def drawn_lines(path) -> PolylineReference:
    """The lines a pen draws on a surface (a membrane's trace segments) as boundaries: each trace segment's
    planned contact points, in order, indexed by segment (empty for the segments that draw nothing)."""
    kind, seg = np.asarray(path.kind), np.asarray(path.segment)
    contact = np.asarray(path.contact, dtype=float)
    count = int(seg.max()) + 1 if len(seg) else 0
    lines = tuple(contact[(kind == Kind.TRACE) & (seg == b)] for b in range(count))
    return PolylineReference(lines, (False,) * count)


def _metric(polylines: bool, pen: bool, boundary: bool) -> str:
    """``trace.metric``: what the shape error measures."""
    if not polylines:
        return "vertical distance to surface"
    if not pen:
        return "distance to boundary"
    return "ink point to boundary" if boundary else "ink point to the line drawn on the surface"
