"""Scenario -> :class:`~sawyer_trace.pathtypes.TaskPath`: runs the configured shape source.

``build_task_path(scenario, base_dir)`` reads ``scenario.source`` and ``scenario.mapping``:

* ``image``: boundaries found in ``source.image`` (:mod:`~sawyer_trace.paths.image`), mapped to
  the world (:mod:`~sawyer_trace.paths.mapping`), oriented (``source.direction`` about the plane
  normal), resampled every ``source.spacing`` metres and ordered to shorten travel. The
  reference is each full-resolution sub-pixel boundary in world metres (the trace points lie on it).
* ``membrane``: the segments across MATLAB's membrane (:mod:`~sawyer_trace.paths.membrane`),
  following the surface every ``source.spacing`` (or MATLAB's sparse chords with
  ``source.membrane.follow_surface = false``), hovering along world +z; the reference is the surface.
* ``csv``: waypoints from ``source.csv`` (:mod:`~sawyer_trace.paths.csvfile`).
* ``circle``, ``rectangle``, ``spiral``: :mod:`~sawyer_trace.paths.parametric`.
* ``svg``: the strokes of ``source.svg`` (:mod:`~sawyer_trace.paths.svg`); the reference is the
  exact curves, densely sampled.
* ``text``: ``source.text`` in a Hershey font (:mod:`~sawyer_trace.paths.text`).

``source.order`` then orders the strokes (:mod:`~sawyer_trace.paths.order`; default joint_time for
svg and text, the kind's own order for the others, so their paths are unchanged), and
:mod:`~sawyer_trace.paths.compose` adds the approach and hover points. Strokes may be open or
closed: each is pen-down at its first point and pen-up at its last.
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
from sawyer_trace.paths.order import (
    StrokeOrder,
    input_order,
    joint_time_order,
    nearest_order,
)
from sawyer_trace.paths.resample import orient, resample
from sawyer_trace.pathtypes import Kind, TaskPath
from sawyer_trace.reference import PolylineReference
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


def _from_csv(scenario: Scenario, base_dir: str | Path | None) -> tuple[TaskPath, StrokeOrder | None]:
    if scenario.source.csv is None:
        raise UserError("source.kind is csv but no file is given; set source.csv = \"waypoints.csv\"",
                        field="source.csv")
    file = resolve_data_path(scenario.source.csv, base_dir)
    table = csvfile.read_waypoint_table(file)
    if table.kind is not None:
        path = csvfile.task_path_from_table(table, file)
        traces = [path.trace(s) for s in range(path.n_segments)]
        return TaskPath(position=path.position, quat=path.quat, kind=path.kind, segment=path.segment,
                        reference=PolylineReference(tuple(traces), tuple(False for _ in traces))), None
    slices = csvfile.split_segments(table)
    lines = [table.position[s] for s in slices]
    quats = None if table.quat is None else [table.quat[s] for s in slices]
    order = order_strokes(lines, [False] * len(lines), scenario, scenario.source.order or "input")
    reference = PolylineReference(tuple(lines[i] for i in order.order), tuple(False for _ in lines))
    if quats is not None:
        quats = order.apply(quats)
    return compose_path(order.apply(lines), [False] * len(lines), scenario.mapping, plane_normal(scenario.mapping),
                        tool_quaternion(scenario.mapping), reference, quats=quats), order


def order_strokes(strokes: list[np.ndarray], closed: list[bool], scenario: Scenario, method: str) -> StrokeOrder:
    """The order of ``strokes`` (world m) for ``method`` = input | nearest | joint_time."""
    mapping = scenario.mapping
    normal = plane_normal(mapping)
    start = approach_start(mapping, np.asarray(mapping.origin, dtype=float), normal)
    if method == "input" or len(strokes) == 0:
        return input_order(len(strokes))
    if method == "nearest":
        return nearest_order(strokes, closed, start)
    from sawyer_trace.model import load_robot

    robot = load_robot(scenario.robot, scenario.sim)
    arm = [robot.joint_names.index(n) for n in robot.arm_joint_names]
    vmax = np.asarray(robot.velocity_limits, dtype=float)[arm] * scenario.trajectory.velocity_fraction
    approach_from_start = start if mapping.approach_from == "origin" and mapping.approach_points > 0 else None
    return joint_time_order(robot, strokes, closed, tool_quaternion(mapping), scenario.ik, vmax,
                            approach_from_start, start)


def _drawing_path(strokes, scenario: Scenario) -> tuple[TaskPath, StrokeOrder]:
    """Orient the closed strokes of an SVG or text source, order them all, compose the path."""
    source, mapping = scenario.source, scenario.mapping
    normal = plane_normal(mapping)
    traces = [orient(t, normal, source.direction) if c else t for t, c in zip(strokes.traces, strokes.closed)]
    references = [orient(r, normal, source.direction) if c else r for r, c in zip(strokes.references, strokes.closed)]
    order = order_strokes(traces, list(strokes.closed), scenario, source.order or "joint_time")
    ordered = order.apply(traces)
    closed = [strokes.closed[i] for i in order.order]
    reference = PolylineReference(tuple(references[i] for i in order.order), tuple(False for _ in order.order))
    return compose_path(ordered, closed, mapping, normal, tool_quaternion(mapping), reference), order


def build_task_path_ordered(scenario: Scenario,
                            base_dir: str | Path | None = None) -> tuple[TaskPath, StrokeOrder | None]:
    """:func:`build_task_path` and the stroke order it used (None where the kind has no strokes to order:
    a CSV with a kind column). A path of more than :data:`MAX_WAYPOINTS` points, or one reaching
    farther than :data:`MAX_DISTANCE`, is a UserError naming the keys that place it."""
    _check_sizes(scenario)
    path, order = _build_ordered(scenario, base_dir)
    far = float(np.max(np.abs(path.position), initial=0.0))  # largest coordinate: no overflow on the way
    if not far <= MAX_DISTANCE:  # also inf and nan
        keys = _PLACING_KEYS.get(scenario.source.kind, "source.shape.centre, source.shape size")
        keys += ", mapping.approach_height, mapping.hover_height"
        raise UserError(f"the path reaches {far:.3g} m along a world axis (more than {MAX_DISTANCE:g} m; the "
                        f"Sawyer reaches about 1.3 m): check {keys}", field="mapping" if scenario.source.kind == "image"
                        else "source")
    return path, order


def _build_ordered(scenario: Scenario, base_dir: str | Path | None = None) -> tuple[TaskPath, StrokeOrder | None]:
    source, mapping = scenario.source, scenario.mapping
    quat = tool_quaternion(mapping)
    if source.kind == "svg":
        if source.svg is None:
            raise UserError("source.kind is svg but no file is given; set source.svg = \"drawing.svg\"",
                            field="source.svg")
        from sawyer_trace.paths.svg import svg_strokes

        strokes = svg_strokes(resolve_data_path(source.svg, base_dir), source.spacing, source.tolerance, mapping)
        return _drawing_path(strokes, scenario)
    if source.kind == "text":
        from sawyer_trace.paths.text import text_strokes

        return _drawing_path(text_strokes(source.text, source.font, source.spacing, mapping), scenario)
    if source.kind == "image":
        traces, references = image_loops(scenario, base_dir)
        normal = plane_normal(mapping)
        if source.order in (None, "nearest"):  # the image's own order (unchanged): nearest loop first
            start = approach_start(mapping, np.asarray(mapping.origin, dtype=float), normal)
            traces, order_index = order_loops(traces, start)
            order = StrokeOrder(order=np.asarray(order_index), reverse=np.zeros(len(traces), dtype=bool),
                                rotation=np.zeros(len(traces), dtype=np.int64), method="nearest")
        else:
            order = order_strokes(traces, [True] * len(traces), scenario, source.order)
            traces = order.apply(traces)
        reference = PolylineReference(tuple(references[i] for i in order.order), tuple(True for _ in order.order))
        return compose_path(traces, [True] * len(traces), mapping, normal, quat, reference), order
    if source.kind == "membrane":
        segments, surface = membrane_segments(source.membrane, source.spacing, source.tolerance)
        order = order_strokes(segments, [False] * len(segments), scenario, source.order or "input")
        return compose_path(order.apply(segments), [False] * len(segments), mapping, np.array([0.0, 0.0, 1.0]),
                            quat, surface), order
    if source.kind == "csv":
        return _from_csv(scenario, base_dir)
    shape = parametric.SHAPES[source.kind](source.shape, mapping, source.spacing, source.direction)
    order = order_strokes([shape.trace], [shape.closed], scenario, source.order or "input")
    reference = PolylineReference((shape.reference,), (shape.closed,))
    return compose_path(order.apply([shape.trace]), [shape.closed], mapping, plane_normal(mapping), quat,
                        reference), order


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
              "spiral": 2 * np.pi * shape.turns * 0.5 * (shape.inner_radius + shape.radius)}.get(
        source.kind, perimeter_m)
    if source.kind == "membrane":  # num_samples segments, none longer than the box's diagonal three times over
        membrane = source.membrane
        _check_count(membrane.num_samples ** 2, "source.membrane.num_samples", "the membrane's segments")
        _check_count((2 * membrane.grid + 1) ** 2, "source.membrane.grid", "the membrane's surface grid")
        if getattr(membrane, "follow_surface", False):
            diagonal = float(np.linalg.norm(np.subtract(membrane.box_max, membrane.box_min)))
            length = 3 * membrane.num_samples * diagonal
    if length is not None:
        _check_count(float(length) / source.spacing, "source.spacing", f"a {length:.3g} m shape at this spacing")


#: Waypoints farther than this along a world axis (m) are a mistake (the Sawyer reaches about 1.3 m).
MAX_DISTANCE = 100.0
_PLACING_KEYS = {"image": "mapping.origin, mapping.scale", "membrane": "source.membrane.box_min, box_max",
                 "csv": "the x, y, z of source.csv", "svg": "mapping.origin, mapping.scale",
                 "text": "mapping.origin, mapping.scale"}


def build_task_path(scenario: Scenario, base_dir: str | Path | None = None) -> TaskPath:
    """The task-space path of a scenario. ``base_dir`` resolves relative file names (the scenario's
    folder; default the working directory), with the package's ``assets/`` as fallback."""
    return build_task_path_ordered(scenario, base_dir)[0]


def summary(path: TaskPath) -> str:
    """One line: waypoint counts per kind, boundaries and lengths."""
    counts = path.counts()
    per_kind = ", ".join(f"{counts[k]} {k.name.lower()}" for k in Kind)
    return (f"{len(path)} waypoints ({per_kind}) on {path.n_segments} boundaries; "
            f"path length {path.length():.3f} m, traced {path.length(trace_only=True):.3f} m")
