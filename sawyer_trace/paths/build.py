"""Scenario -> strokes -> :class:`~sawyer_trace.pathtypes.TaskPath`: runs the configured shape source. No robot.

Three steps, each plain data in and out:

1. :func:`build_strokes` reads ``scenario.source`` and ``scenario.mapping`` into :class:`ShapeStrokes`, the
   source's strokes in world metres, oriented but not ordered, with their reference shape:

   * ``image``: boundaries found in ``source.image`` (:mod:`~sawyer_trace.paths.image`), mapped to the world
     (:mod:`~sawyer_trace.paths.mapping`), oriented (``source.direction`` about the plane normal) and resampled
     every ``source.spacing`` metres; the reference is each full-resolution sub-pixel boundary;
   * ``membrane``: the segments across MATLAB's membrane (:mod:`~sawyer_trace.paths.membrane`), following the
     surface every ``source.spacing`` (or MATLAB's sparse chords with ``source.membrane.follow_surface =
     false``), hovering along world +z; the reference is the surface;
   * ``csv``: waypoints from ``source.csv`` (:mod:`~sawyer_trace.paths.csvfile`); a file with a kind column is
     a whole path already (:attr:`ShapeStrokes.path`: nothing to order or compose);
   * ``circle``, ``rectangle``, ``spiral``: :mod:`~sawyer_trace.paths.parametric`;
   * ``svg`` and ``text``: the strokes of ``source.svg`` (:mod:`~sawyer_trace.paths.svg`) or of ``source.text``
     in a Hershey font (:mod:`~sawyer_trace.paths.text`); the reference is the exact curves, densely sampled.

2. An order (:class:`~sawyer_trace.paths.order.StrokeOrder`): ``source.order``, or the kind's own
   (:attr:`ShapeStrokes.default_order`: ``joint_time`` for svg and text, ``nearest`` for images, ``input`` for
   the others). :func:`task_space_order` gives ``input`` and ``nearest``; ``joint_time`` needs the robot and
   is the planning layer's (:mod:`sawyer_trace.stroke_order`).
3. :func:`compose_strokes` puts the strokes in that order and adds the approach and hover points
   (:mod:`~sawyer_trace.paths.compose`). Strokes may be open or closed: each is pen-down at its first point and
   pen-up at its last.

:func:`build_task_path` does all three for the orders that need no robot.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sawyer_trace.errors import UserError
from sawyer_trace.paths import csvfile, parametric
from sawyer_trace.paths.cleanup import clean_strokes, reloop
from sawyer_trace.paths.compose import approach_start, compose_path
from sawyer_trace.paths.image import find_boundaries, plausibility_warning
from sawyer_trace.paths.mapping import pixels_to_world, plane_normal, tool_quaternion
from sawyer_trace.paths.membrane import membrane_segments
from sawyer_trace.paths.order import StrokeOrder, input_order, nearest_order
from sawyer_trace.paths.resample import orient, resample
from sawyer_trace.paths.svg import Strokes, svg_strokes
from sawyer_trace.paths.text import text_strokes
from sawyer_trace.pathtypes import Kind, TaskPath
from sawyer_trace.reference import PolylineReference, SurfaceReference
from sawyer_trace.resources import resolve_data_path
from sawyer_trace.scenario import MappingConfig, Scenario

#: Orders a stroke source accepts (``source.order``); ``joint_time`` is planned with the robot.
TASK_SPACE_ORDERS = ("input", "nearest")


@dataclass(frozen=True, eq=False)
class ShapeStrokes:
    """A shape source's strokes, before they are ordered.

    ``traces[k]`` ``(M_k, 3)`` world m, the points of stroke k (a closed stroke does not repeat its first
    point); ``closed[k]``; ``references[k]`` the exact curve of stroke k for the metrics, and
    ``reference_closed[k]`` whether it is a loop; ``surface`` instead, for the membrane; ``quats`` per-point tool
    orientations (w, x, y, z) of each stroke where the source gives them (CSV), else ``quat`` for every point;
    ``up`` the unit hover direction; ``default_order`` the kind's own order; ``path`` a whole task path where
    the source is one already (a CSV with a kind column: no strokes).
    """

    traces: tuple[np.ndarray, ...]
    closed: tuple[bool, ...]
    references: tuple[np.ndarray, ...]
    reference_closed: tuple[bool, ...]
    up: np.ndarray
    quat: np.ndarray
    default_order: str
    surface: SurfaceReference | None = None
    quats: tuple[np.ndarray, ...] | None = None
    path: TaskPath | None = None
    reloop: bool = False  # source.reloop, for the sources it applies to (svg, text, image)
    cleanup: str = ""  # what the clean-up did, one line (or "")

    def __len__(self) -> int:
        return len(self.traces)

    def order_method(self, asked: str | None) -> str:
        """The order to use: ``asked`` (``source.order``), else the kind's own."""
        return asked or self.default_order


def order_start(mapping: MappingConfig) -> np.ndarray:
    """Where stroke orders start from (m): the approach start above the mapping origin."""
    return approach_start(mapping, np.asarray(mapping.origin, dtype=float), plane_normal(mapping))


def task_space_order(strokes: ShapeStrokes, method: str, mapping: MappingConfig) -> StrokeOrder:
    """The order of ``strokes`` for ``method`` = input | nearest (module docstring); no strokes, whatever the
    method, are in input order."""
    if method == "input" or len(strokes) == 0:
        return input_order(len(strokes))
    if method not in TASK_SPACE_ORDERS:
        raise ValueError(f"task_space_order orders by {TASK_SPACE_ORDERS}, not {method!r}")
    order = nearest_order(strokes.traces, strokes.closed, order_start(mapping))
    if strokes.reloop:
        order = reloop(order, strokes.traces, strokes.closed, order_start(mapping))
    return order


def _image_loops(scenario: Scenario, base_dir: str | Path | None = None) -> tuple[list[np.ndarray], list[np.ndarray]]:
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


def _from_csv(scenario: Scenario, base_dir: str | Path | None) -> ShapeStrokes:
    if scenario.source.csv is None:
        raise UserError("source.kind is csv but no file is given; set source.csv = \"waypoints.csv\"",
                        field="source.csv")
    mapping = scenario.mapping
    file = resolve_data_path(scenario.source.csv, base_dir)
    table = csvfile.read_waypoint_table(file)
    if table.kind is not None:  # a whole path: its trace points are its reference
        path = csvfile.task_path_from_table(table, file)
        traces = [path.trace(s) for s in range(path.n_segments)]
        whole = TaskPath(position=path.position, quat=path.quat, kind=path.kind, segment=path.segment,
                         reference=PolylineReference(tuple(traces), tuple(False for _ in traces)))
        return ShapeStrokes(traces=(), closed=(), references=(), reference_closed=(), up=plane_normal(mapping),
                            quat=tool_quaternion(mapping), default_order="input", path=whole)
    slices = csvfile.split_segments(table)
    lines = tuple(table.position[s] for s in slices)
    quats = None if table.quat is None else tuple(table.quat[s] for s in slices)
    return ShapeStrokes(traces=lines, closed=(False,) * len(lines), references=lines,
                        reference_closed=(False,) * len(lines), up=plane_normal(mapping),
                        quat=tool_quaternion(mapping), default_order="input", quats=quats)


def _drawing(strokes: Strokes, scenario: Scenario) -> ShapeStrokes:
    """The strokes of an SVG or text source, cleaned up (:func:`~sawyer_trace.paths.cleanup.clean_strokes`:
    exact duplicates dropped, touching ends joined), the closed ones oriented by ``source.direction``."""
    source, mapping, direction = scenario.source, scenario.mapping, scenario.source.direction
    cleaned = clean_strokes(strokes.traces, strokes.closed, strokes.references, source.merge_tolerance)
    normal = plane_normal(mapping)
    closed = tuple(cleaned.closed)
    traces = tuple(orient(t, normal, direction) if c else t for t, c in zip(cleaned.traces, closed))
    references = tuple(orient(r, normal, direction) if c else r for r, c in zip(cleaned.references, closed))
    # the reference curves are sampled to the end (a closed one repeats its start): open polylines, all
    return ShapeStrokes(traces=traces, closed=closed, references=references, reference_closed=(False,) * len(closed),
                        up=normal, quat=tool_quaternion(mapping), default_order="joint_time", reloop=source.reloop,
                        cleanup=cleaned.describe(source.merge_tolerance))


def build_strokes(scenario: Scenario, base_dir: str | Path | None = None, *, progress: bool = False) -> ShapeStrokes:
    """The scenario's strokes (module docstring, step 1). ``base_dir`` resolves relative file names (the
    scenario's folder; default the working directory), with the package's ``assets/`` as fallback. A path of
    more than :data:`MAX_WAYPOINTS` points is a UserError naming the key that sizes it, raised before any
    array is made. ``progress``: a bar for the sampling of an SVG of many paths."""
    _check_sizes(scenario)
    source, mapping = scenario.source, scenario.mapping
    quat = tool_quaternion(mapping)
    if source.kind == "svg":
        if source.svg is None:
            raise UserError("source.kind is svg but no file is given; set source.svg = \"drawing.svg\"",
                            field="source.svg")
        return _drawing(svg_strokes(resolve_data_path(source.svg, base_dir), source.spacing, source.tolerance,
                                    mapping, progress), scenario)
    if source.kind == "text":
        return _drawing(text_strokes(source.text, source.font, source.spacing, mapping), scenario)
    if source.kind == "image":
        traces, references = _image_loops(scenario, base_dir)
        return ShapeStrokes(traces=tuple(traces), closed=(True,) * len(traces), references=tuple(references),
                            reference_closed=(True,) * len(traces), up=plane_normal(mapping), quat=quat,
                            default_order="nearest", reloop=source.reloop)
    if source.kind == "membrane":
        segments, surface = membrane_segments(source.membrane, source.spacing, source.tolerance)
        return ShapeStrokes(traces=tuple(segments), closed=(False,) * len(segments), references=(),
                            reference_closed=(), up=np.array([0.0, 0.0, 1.0]), quat=quat, default_order="input",
                            surface=surface)
    if source.kind == "csv":
        return _from_csv(scenario, base_dir)
    shape = parametric.SHAPES[source.kind](source.shape, mapping, source.spacing, source.direction)
    return ShapeStrokes(traces=(shape.trace,), closed=(shape.closed,), references=(shape.reference,),
                        reference_closed=(shape.closed,), up=plane_normal(mapping), quat=quat, default_order="input")


def compose_strokes(strokes: ShapeStrokes, order: StrokeOrder, scenario: Scenario) -> TaskPath:
    """The task path of ``strokes`` traced in ``order`` (module docstring, step 3), its reference in the same
    order. A path reaching farther than :data:`MAX_DISTANCE` along a world axis is a UserError naming the keys
    that place it."""
    if strokes.path is not None:
        path = strokes.path
    else:
        chosen = [int(i) for i in order.order]
        reference: PolylineReference | SurfaceReference
        if strokes.surface is not None:
            reference = strokes.surface
        else:
            reference = PolylineReference(tuple(strokes.references[i] for i in chosen),
                                          tuple(strokes.reference_closed[i] for i in chosen))
        quats = None if strokes.quats is None else order.apply(strokes.quats)
        path = compose_path(order.apply(strokes.traces), [strokes.closed[i] for i in chosen], scenario.mapping,
                            strokes.up, strokes.quat, reference, quats=quats)
    _check_reach(path, scenario)
    return path


def build_task_path(scenario: Scenario, base_dir: str | Path | None = None,
                    order: StrokeOrder | None = None) -> TaskPath:
    """The task-space path of a scenario whose strokes are ordered in task space (``source.order`` input or
    nearest), or in the given ``order``. A ``joint_time`` order needs the robot:
    :func:`sawyer_trace.pipeline.plan_task_path` plans it."""
    strokes = build_strokes(scenario, base_dir)
    if order is None:
        method = strokes.order_method(scenario.source.order)
        if method == "joint_time" and len(strokes):
            raise UserError("source.order = \"joint_time\" orders the strokes with the robot's IK: plan the path "
                            "with sawyer_trace.pipeline.plan_task_path, or set source.order = \"nearest\"",
                            field="source.order")
        order = task_space_order(strokes, method, scenario.mapping)
    return compose_strokes(strokes, order, scenario)


def _check_reach(path: TaskPath, scenario: Scenario) -> None:
    far = float(np.max(np.abs(path.position), initial=0.0))  # largest coordinate: no overflow on the way
    if not far <= MAX_DISTANCE:  # also inf and nan
        keys = _PLACING_KEYS.get(scenario.source.kind, "source.shape.centre, source.shape size")
        keys += ", mapping.approach_height, mapping.hover_height"
        raise UserError(f"the path reaches {far:.3g} m along a world axis (more than {MAX_DISTANCE:g} m; the "
                        f"Sawyer reaches about 1.3 m): check {keys}", field="mapping" if scenario.source.kind == "image"
                        else "source")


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
        if membrane.follow_surface:
            diagonal = float(np.linalg.norm(np.subtract(membrane.box_max, membrane.box_min)))
            length = 3 * membrane.num_samples * diagonal
    if length is not None:
        _check_count(float(length) / source.spacing, "source.spacing", f"a {length:.3g} m shape at this spacing")


#: Waypoints farther than this along a world axis (m) are a mistake (the Sawyer reaches about 1.3 m).
MAX_DISTANCE = 100.0
_PLACING_KEYS = {"image": "mapping.origin, mapping.scale", "membrane": "source.membrane.box_min, box_max",
                 "csv": "the x, y, z of source.csv", "svg": "mapping.origin, mapping.scale",
                 "text": "mapping.origin, mapping.scale"}


def summary(path: TaskPath) -> str:
    """One line: waypoint counts per kind, strokes (boundaries, for an image) and lengths."""
    counts = path.counts()
    per_kind = ", ".join(f"{counts[k]} {k.name.lower()}" for k in Kind)
    strokes = f"{path.n_segments} stroke{'s' if path.n_segments != 1 else ''}"
    return (f"{len(path)} waypoints ({per_kind}) on {strokes}; "
            f"path length {path.length():.3f} m, traced {path.length(trace_only=True):.3f} m")
