"""With the pen: the ``contact`` keys of ``summary.json`` (documented in docs/drawing.md).

:class:`ContactMetrics` (fed by :class:`~sawyer_trace.metrics.tracking.RunMetrics`) judges the normal force
against ``control.contact_force`` on trace steps (the touch-down and lift-off ramps lie outside them), counts
steps over ``tool.max_force``, and compares the ink (:class:`~sawyer_trace.metrics.ink.InkTrace`) with the
reference curves: both are densified to points :data:`JUDGE_SPACING` apart, each standing for half of its two
neighbouring pieces; a reference point is *covered* when ink lies within :data:`INK_TOLERANCE` of it
(``coverage`` = covered length / reference length; ``gaps``, the maximal uncovered stretches), an ink point is
*spill* when no reference lies within it (``spill`` = spilled ink length / ink length). The tracking error is
split into its part along the surface normal and its tangential rest.

``surface_rms_mm`` / ``surface_max_mm``: where the surface the tip actually met lies against the true surface
(the planner's geometry: the analytic sphere, cylinder or membrane, the part's mesh), on inked trace steps.
MuJoCo reports the contact point midway between the tip's deepest point and the surface it meets, so that
surface point is ``2 p - (c - r n)`` (``c`` the tip sphere's centre, ``r`` its radius, ``n`` the contact normal);
its distance from the true surface is 0 for an exact collision body, a facet's sag for a mesh, and shows a
collision body that drags the tip or sits where the plan put it instead of where the part is.
"""

from __future__ import annotations

import numpy as np

from sawyer_trace.metrics.ink import InkTrace
from sawyer_trace.metrics.stats import Stat
from sawyer_trace.pathtypes import Kind
from sawyer_trace.plan import trace_steps
from sawyer_trace.reference import PolylineIndex, PolylineReference
from sawyer_trace.rotations import quat_rotate
from sawyer_trace.sim import SimContext, StateChunk
from sawyer_trace.surface import contact_surface
from sawyer_trace.tool import ContactPath

#: Ink within this distance of the reference covers it; farther, it is spill (m).
INK_TOLERANCE = 0.0005
#: The reference and the ink are judged at points this far apart along them (m).
JUDGE_SPACING = 0.0001


def densify(polyline: np.ndarray, closed: bool, spacing: float = JUDGE_SPACING) -> tuple[np.ndarray, np.ndarray]:
    """Points along a polyline at most ``spacing`` apart (its vertices included) and the length each stands for
    (half of each neighbouring piece): ``(points (P, 3), weights (P,))``."""
    line = np.asarray(polyline, dtype=float)
    if closed:
        line = np.vstack([line, line[:1]])
    if len(line) < 2:
        return line, np.zeros(len(line))
    lengths = np.linalg.norm(np.diff(line, axis=0), axis=1)
    counts = np.maximum(1, np.ceil(lengths / spacing).astype(np.int64))  # pieces per segment
    segment = np.repeat(np.arange(len(counts)), counts)
    fraction = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)) / counts[segment]
    points = np.vstack([line[segment] + (line[segment + 1] - line[segment]) * fraction[:, None], line[-1:]])
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    weights = np.r_[steps, 0.0] / 2 + np.r_[0.0, steps] / 2
    if closed:  # the last point is the first again
        weights[0] += weights[-1]
        points, weights = points[:-1], weights[:-1]
    return points, weights


def uncovered_runs(covered: np.ndarray, weights: np.ndarray, closed: bool) -> list[float]:
    """Lengths (m) of the maximal stretches of uncovered points along a densified curve (wrapping if closed)."""
    if covered.all():
        return []
    if closed and not covered.any():
        return [float(weights.sum())]
    if closed:  # start the walk at a covered point so no run is cut in two by the wrap
        start = int(np.flatnonzero(covered)[0])
        covered, weights = np.roll(covered, -start), np.roll(weights, -start)
    runs, current, inside = [], 0.0, False
    for c, w in zip(covered, weights):
        if not c:
            current += w
            inside = True
        elif inside:
            runs.append(current)
            current, inside = 0.0, False
    if inside:
        runs.append(current)
    return runs


class ContactMetrics:
    """Force, ink and contact events of a run with the pen (fed by :class:`RunMetrics`)."""

    def __init__(self, context: SimContext):
        scenario = context.scenario
        self.plan = context.plan
        self.setpoint = float(scenario.control.contact_force)
        self.max_force = float(scenario.tool.max_force)
        self.ink = InkTrace(scenario.tool.ink_threshold)
        self.force_error = Stat()
        self.over_limit = 0
        self.tangential = Stat()
        self.normal = Stat()
        self.peak_force = 0.0
        self.surface_gap = Stat()
        self.tip_radius = float(scenario.tool.tip_radius)
        path = self.plan.task_path
        self.surface = contact_surface(scenario, path)
        self.curves, self.closed = self._reference_curves(path)
        index = np.asarray(self.plan.ik.index)
        trace = np.asarray(path.kind)[index] == Kind.TRACE
        self.planned_touchdowns = len(np.unique(np.asarray(path.segment)[index][trace]))

    @staticmethod
    def _reference_curves(path) -> tuple[list[np.ndarray], list[bool]]:
        """The curves the ink should cover: the boundaries of a polyline reference; on a surface the traced
        paths themselves (the contact points of each boundary's trace waypoints)."""
        reference = path.reference
        if isinstance(reference, PolylineReference):
            return [np.asarray(b) for b in reference.boundaries], list(reference.closed)
        kind, seg = np.asarray(path.kind), np.asarray(path.segment)
        contact = np.asarray(path.contact if isinstance(path, ContactPath) and path.contact is not None
                             else path.position)
        curves = [contact[(kind == Kind.TRACE) & (seg == b)] for b in np.unique(seg[kind == Kind.TRACE])]
        return curves, [False] * len(curves)

    def on_chunk(self, chunk: StateChunk) -> None:
        force = chunk.contact_force
        if force is None:
            return
        self.ink.on_chunk(chunk)
        self.over_limit += int(np.count_nonzero(force > self.max_force))
        self.peak_force = max(self.peak_force, float(force.max(initial=0.0)))
        on_trace = trace_steps(self.plan, chunk.waypoint)
        if not on_trace.any():
            return
        self.force_error.add(np.abs(force[on_trace] - self.setpoint))
        contact_pos, contact_normal = chunk.contact_pos, chunk.contact_normal
        if contact_pos is not None and contact_normal is not None:
            self._surface_gap(chunk, on_trace & (force >= self.ink.threshold) & np.isfinite(contact_pos).all(axis=1),
                              contact_pos, contact_normal)
        error = chunk.ee_pos[on_trace] - chunk.ref_ee_pos[on_trace]
        normals = self.surface.normals(chunk.ref_ee_pos[on_trace])
        along = np.einsum("ij,ij->i", error, normals)
        self.normal.add(np.abs(along))
        self.tangential.add(np.linalg.norm(error - along[:, None] * normals, axis=1))

    def _surface_gap(self, chunk: StateChunk, inked: np.ndarray, pos: np.ndarray, normal: np.ndarray) -> None:
        """The surface point the tip met on ``inked`` steps against the true surface (module docstring)."""
        if not inked.any():
            return
        centre = tip_centres(chunk.ee_pos[inked], chunk.ee_quat[inked], self.tip_radius)
        met = 2 * pos[inked] - (centre - self.tip_radius * normal[inked])
        self.surface_gap.add(np.abs(self.surface.signed_distance(met)))

    def ink_against_reference(self) -> dict:
        """Coverage, gaps and spill of the ink against the reference curves (see the module docstring)."""
        strokes = [s for s in self.ink.strokes if len(s)]
        total = covered_length = 0.0
        runs: list[float] = []
        ink_index = PolylineIndex(strokes, [False] * len(strokes)) if strokes else None
        for curve, closed in zip(self.curves, self.closed):
            points, weights = densify(curve, closed)
            total += float(weights.sum())
            if ink_index is None:
                covered = np.zeros(len(points), dtype=bool)
            else:
                covered = ink_index.distance(points) <= INK_TOLERANCE
            covered_length += float(weights[covered].sum())
            runs.extend(uncovered_runs(covered, weights, closed))
        spill_length = ink_length = 0.0
        if strokes:
            reference_index = PolylineIndex(self.curves, self.closed)
            for stroke in strokes:
                points, weights = densify(stroke, False)
                ink_length += float(weights.sum())
                spill_length += float(weights[reference_index.distance(points) > INK_TOLERANCE].sum())
        return {"coverage": covered_length / total if total > 0 else 0.0, "gaps": len(runs),
                "longest_gap_mm": max(runs, default=0.0) * 1e3,
                "spill": spill_length / ink_length if ink_length > 0 else 0.0, "ink_length_mm": ink_length * 1e3}

    def summary(self) -> dict:
        out = {"setpoint_n": self.setpoint, "force_rms_error_n": self.force_error.rms,
               "force_max_error_n": self.force_error.max, "force_samples": self.force_error.count,
               "peak_force_n": self.peak_force, "over_limit_steps": self.over_limit,
               "touchdowns": self.ink.touchdowns, "liftoffs": self.ink.liftoffs,
               "planned_touchdowns": self.planned_touchdowns,
               "tangential_rms_mm": self.tangential.rms * 1e3, "tangential_max_mm": self.tangential.max * 1e3,
               "normal_rms_mm": self.normal.rms * 1e3, "surface_rms_mm": self.surface_gap.rms * 1e3,
               "surface_max_mm": self.surface_gap.max * 1e3}
        out.update(self.ink_against_reference())
        return out


def tip_centres(tips: np.ndarray, quats: np.ndarray, radius: float) -> np.ndarray:
    """The tip sphere's centre (K, 3) m from its lowest point along the tool axis ``tips`` (K, 3) m, the tool
    orientation ``quats`` (K, 4) w, x, y, z (its z from the flange to the tip) and the sphere's ``radius`` m."""
    axis = quat_rotate(np.asarray(quats, dtype=float), np.array([0.0, 0.0, 1.0]))
    return np.asarray(tips, dtype=float) - radius * axis
