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
    perimeter = sum(float(np.linalg.norm(np.diff(o, axis=0, append=o[:1]), axis=1).sum()) for o in found.outlines)
    _check_sizes(scenario, perimeter * mapping.scale)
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


#: The most points a path may have (a 10-minute drawing at 2 mm spacing has about 15 000).
MAX_WAYPOINTS = 1_000_000


def _check_count(count: float, field: str, what: str) -> None:
    """Refuse a path of more than :data:`MAX_WAYPOINTS` points before any array is made."""
    if not count <= MAX_WAYPOINTS:  # also inf and nan
        shown = f"{count:.3g}" if isinstance(count, float) else str(count)
        raise UserError(f"{what} gives {shown} points, more than {MAX_WAYPOINTS:,}", field=field)


def _check_sizes(scenario: Scenario, perimeter_m: float | None = None) -> None:
    source = scenario.source
    _check_count(scenario.mapping.approach_points, "mapping.approach_points", "the approach")
    shape = source.shape
    length = {"circle": 2 * np.pi * shape.radius, "rectangle": 2 * (shape.width + shape.height),
              "spiral": 2 * np.pi * shape.turns * 0.5 * (shape.inner_radius + shape.radius)}.get(source.kind, perimeter_m)
    if length is not None:
        _check_count(float(length) / source.spacing, "source.spacing", f"a {length:.3g} m shape at this spacing")


#: Waypoints farther than this along a world axis (m) are a mistake (the Sawyer reaches about 1.3 m).
MAX_DISTANCE = 100.0
_PLACING_KEYS = {"image": "mapping.origin, mapping.scale", "membrane": "source.membrane.box_min, box_max",
                 "csv": "the x, y, z of source.csv"}


def build_task_path(scenario: Scenario, base_dir: str | Path | None = None) -> TaskPath:
    """The task-space path of a scenario. ``base_dir`` resolves relative file names (the scenario's
    folder; default the working directory), with the package's ``assets/`` as fallback. A path
    of more than :data:`MAX_WAYPOINTS` points, or one reaching farther than :data:`MAX_DISTANCE`,
    is a UserError naming the keys that place it."""
    _check_sizes(scenario)
    path = _build_task_path(scenario, base_dir)
    far = float(np.max(np.abs(path.position), initial=0.0))  # largest coordinate: no overflow on the way
    if not far <= MAX_DISTANCE:  # also inf and nan
        keys = _PLACING_KEYS.get(scenario.source.kind, "source.shape.centre, source.shape size")
        keys += ", mapping.approach_height, mapping.hover_height"
        raise UserError(f"the path reaches {far:.3g} m along a world axis (more than {MAX_DISTANCE:g} m; the "
                        f"Sawyer reaches about 1.3 m): check {keys}", field="mapping" if scenario.source.kind == "image"
                        else "source")
    return path


def _build_task_path(scenario: Scenario, base_dir: str | Path | None = None) -> TaskPath:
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
