"""Scenario -> :class:`~sawyer_trace.paths.waypoints.TaskPath`: runs the configured shape source.

``build_task_path(scenario, base_dir)`` reads ``scenario.source`` and ``scenario.mapping``:

* ``image``: boundaries found in ``source.image`` (:mod:`~sawyer_trace.paths.image`), mapped to
  the world (:mod:`~sawyer_trace.paths.mapping`), oriented (``source.direction`` about the plane
  normal), resampled every ``source.spacing`` metres and ordered to shorten travel. The
  reference is each full-resolution sub-pixel boundary in world metres (the trace points lie on it).
* ``membrane``: the segments across MATLAB's membrane (:mod:`~sawyer_trace.paths.membrane`),
  hovering along world +z; the reference is the surface.
* ``csv``: waypoints from ``source.csv`` (:mod:`~sawyer_trace.paths.csvfile`).
* ``circle``, ``rectangle``, ``spiral``: :mod:`~sawyer_trace.paths.parametric`.

then adds the approach and hover points (:mod:`~sawyer_trace.paths.compose`).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from sawyer_trace.errors import UserError
from sawyer_trace.paths import csvfile, parametric
from sawyer_trace.paths.compose import approach_start, compose_path, order_loops
from sawyer_trace.paths.image import find_boundaries, plausibility_warning
from sawyer_trace.paths.mapping import pixels_to_world, plane_normal, tool_quaternion
from sawyer_trace.paths.membrane import membrane_segments
from sawyer_trace.paths.reference import PolylineReference
from sawyer_trace.paths.resample import orient, resample
from sawyer_trace.paths.waypoints import Kind, TaskPath
from sawyer_trace.resources import resolve_data_path
from sawyer_trace.scenario import Scenario


def image_loops(scenario: Scenario, base_dir: str | Path | None = None) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """World boundaries of the image source: ``(trace loops, reference loops)``, oriented and
    resampled but not yet ordered (metres)."""
    source, mapping = scenario.source, scenario.mapping
    image = resolve_data_path(source.image, base_dir)
    found = find_boundaries(image, source.segmentation)
    warning = plausibility_warning(found, image)
    if warning:  # one line on stderr, for the waypoints, plan and run commands alike
        print(warning, file=sys.stderr)
    normal = plane_normal(mapping)
    traces, references = [], []
    for outline in found.outlines:
        world = orient(pixels_to_world(outline, mapping), normal, source.direction)
        references.append(world)
        traces.append(resample(world, source.spacing, closed=True))
    return traces, references


def _from_csv(scenario: Scenario, base_dir: str | Path | None) -> TaskPath:
    if scenario.source.csv is None:
        raise UserError("source.kind is csv but no file is given; set source.csv = \"waypoints.csv\"",
                        field="source.csv")
    table = csvfile.read_waypoint_table(resolve_data_path(scenario.source.csv, base_dir))
    if table.kind is not None:
        path = csvfile.read_task_path_csv(resolve_data_path(scenario.source.csv, base_dir))
        traces = [path.trace(s) for s in range(path.n_segments)]
        return TaskPath(position=path.position, quat=path.quat, kind=path.kind, segment=path.segment,
                        reference=PolylineReference(tuple(traces), tuple(False for _ in traces)))
    slices = csvfile.split_segments(table)
    lines = [table.position[s] for s in slices]
    quats = None if table.quat is None else [table.quat[s] for s in slices]
    reference = PolylineReference(tuple(lines), tuple(False for _ in lines))
    return compose_path(lines, [False] * len(lines), scenario.mapping, plane_normal(scenario.mapping),
                        tool_quaternion(scenario.mapping), reference, quats=quats)


def build_task_path(scenario: Scenario, base_dir: str | Path | None = None) -> TaskPath:
    """The task-space path of a scenario. ``base_dir`` resolves relative file names (the scenario's
    folder; default the working directory), with the package's ``assets/`` as fallback."""
    source, mapping = scenario.source, scenario.mapping
    quat = tool_quaternion(mapping)
    if source.kind == "image":
        traces, references = image_loops(scenario, base_dir)
        normal = plane_normal(mapping)
        start = approach_start(mapping, np.asarray(mapping.origin, dtype=float), normal)
        traces, order = order_loops(traces, start)
        reference = PolylineReference(tuple(references[i] for i in order), tuple(True for _ in order))
        return compose_path(traces, [True] * len(traces), mapping, normal, quat, reference)
    if source.kind == "membrane":
        segments, surface = membrane_segments(source.membrane)
        return compose_path(segments, [False] * len(segments), mapping, np.array([0.0, 0.0, 1.0]), quat, surface)
    if source.kind == "csv":
        return _from_csv(scenario, base_dir)
    shape = parametric.SHAPES[source.kind](source.shape, mapping, source.spacing, source.direction)
    reference = PolylineReference((shape.reference,), (shape.closed,))
    return compose_path([shape.trace], [shape.closed], mapping, plane_normal(mapping), quat, reference)


def summary(path: TaskPath) -> str:
    """One line: waypoint counts per kind, boundaries and lengths."""
    counts = path.counts()
    per_kind = ", ".join(f"{counts[k]} {k.name.lower()}" for k in Kind)
    return (f"{len(path)} waypoints ({per_kind}) on {path.n_segments} boundaries; "
            f"path length {path.length():.3f} m, traced {path.length(trace_only=True):.3f} m")
