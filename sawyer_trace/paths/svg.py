"""SVG drawings -> world strokes (``source.kind = "svg"``).

The file is parsed by svgelements, which applies the SVG rules: group and element
transforms, the root ``viewBox`` mapped onto ``width``/``height`` with their units
(96 CSS px per inch), ``use`` references, and the basic shapes (``rect`` with rounded
corners, ``circle``, ``ellipse``, ``line``, ``polyline``, ``polygon``) turned into paths.
Coordinates come out in CSS px of the outermost viewport, with x to the right and y
down the page; this is the "SVG user unit" of ``mapping.scale``. ``text`` elements are
not drawn (convert text to paths first, or use ``source.kind = "text"``); elements
with ``display: none`` are skipped.

Every subpath (a ``moveto`` and what follows it) is one stroke; a subpath that ends
with ``closepath`` or returns to its start point is closed. Each path segment (line,
quadratic or cubic Bézier, elliptical arc) is sampled separately, so that corners are
kept:

1. a dense table of exact curve points ``C(t_i)`` is built by halving the parameter
   step until every dense chord deviates from the curve by less than a 20th of the
   tolerance at its parameter midpoint; its cumulative chord length is the arc length
   ``s(t)`` (relative error of order ``(tol / L)²``);
2. the segment of length ``L`` is cut into ``n = max(round(L / spacing), 1)`` pieces of
   equal arc length; the piece ends are the curve points at ``t(s_k)`` (exact points
   of the curve, the parameter interpolated in the dense table);
3. the chord error of each piece is the largest distance of the dense curve points
   within it to the chord; while it exceeds 0.9 ``tolerance``, ``n`` grows by the
   factor ``sqrt(error / (0.8 tolerance))`` (the sagitta of a short arc goes as the
   chord squared).

So the spacing along a segment is uniform and at most ``spacing`` (within
``spacing / 2n`` of it where the tolerance does not ask for more points), and the
traced polyline stays within ``tolerance`` of the exact curve (Hausdorff distance).
Spacing and tolerance are metres in the world; they are turned into SVG units with
the scale of the mapping.

Placement (see :func:`drawing_to_world`): SVG point ``(x, y)`` maps to
``origin + s (x - x0) u_axis + s (y - y0) v_axis``, as an image pixel (column x, row y) maps
(:mod:`~sawyer_trace.paths.mapping`): with ``mapping.scale`` ``s`` is the scale and
``(x0, y0) = (0, 0)``; with ``mapping.fit = [W, H]`` ``s`` fits the drawing's bounding box
into W x H and ``(x0, y0)`` is the box's centre, placed on the origin. With the default
axes the drawing reads the right way round seen from the side the tool comes from.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sawyer_trace.errors import UserError, read_input
from sawyer_trace.progress import Progress
from sawyer_trace.scenario import MappingConfig

#: SVG coordinates beyond this many user units are absurd (1e9 CSS px is 265 km): refused before any sampling.
MAX_COORDINATE = 1e9
#: A drawing placed farther than this from mapping.origin (m) is refused before it is sampled.
MAX_EXTENT_M = 100.0
#: The most trace points a drawing may ask for (as the path's own limit, paths.build.MAX_WAYPOINTS).
MAX_POINTS = 1_000_000
_DENSE_FRACTION = 1.0 / 20.0  # dense chords deviate less than this fraction of the tolerance
_MAX_DENSE = 1 << 17
_MAX_ROUNDS = 60


@dataclass(frozen=True, eq=False)
class Strokes:
    """Strokes of a drawing in world metres.

    ``traces[k]`` ``(M_k, 3)`` the sampled points of stroke k in drawing order (a closed
    stroke does not repeat its first point); ``closed[k]`` whether it is closed;
    ``references[k]`` the dense exact-curve polyline of the same stroke (for metrics).
    """

    traces: list[np.ndarray]
    closed: list[bool]
    references: list[np.ndarray]


@dataclass(frozen=True, eq=False)
class _Stroke2D:
    points: np.ndarray  # (M, 2) drawing units, exact curve points
    dense: np.ndarray  # (D, 2) dense exact curve points
    closed: bool


# ------------------------------------------------------------------------------- parsing


def _segments_of(shape) -> list[list]:
    """The drawable segments of each subpath of a shape (transforms applied by svgelements)."""
    import svgelements as se

    path = se.Path(shape)
    subpaths = []
    current: list = []
    for segment in path.segments():
        if isinstance(segment, se.Move):
            if current:
                subpaths.append(current)
            current = []
            continue
        if isinstance(segment, (se.Line, se.Close, se.QuadraticBezier, se.CubicBezier, se.Arc)):
            if segment.start is None or segment.end is None:
                continue
            current.append(segment)
    if current:
        subpaths.append(current)
    return subpaths


def read_svg(path: str | Path) -> list[list]:
    """Parse an SVG file into subpaths (lists of svgelements segments, in CSS px).

    A file that is not XML or holds malformed path data is a one-line UserError.
    """
    from xml.etree.ElementTree import ParseError

    import svgelements as se

    raw = read_input(path, "SVG", field="source.svg", text=False)
    try:
        document = se.SVG.parse(io.BytesIO(raw), reify=True, ppi=96.0, on_error="raise")
    except ParseError as error:
        raise UserError(f"malformed SVG (not well-formed XML: {error})", file=path, field="source.svg") from None
    except (ValueError, IndexError, TypeError) as error:
        detail = f": {error}" if str(error) else ""
        raise UserError(f"malformed SVG (bad path data or attribute{detail})", file=path, field="source.svg") from None
    subpaths = []
    for element in document.elements():
        if isinstance(element, se.Shape):
            subpaths.extend(_segments_of(element))
    return subpaths


# ------------------------------------------------------------------------------- sampling


def _points(segment, t: np.ndarray) -> np.ndarray:
    import svgelements as se

    if isinstance(segment, se.Close):  # a straight line back to the subpath start
        a = np.array([segment.start.x, segment.start.y], dtype=float)
        b = np.array([segment.end.x, segment.end.y], dtype=float)
        return a + np.asarray(t, dtype=float)[:, None] * (b - a)
    return np.asarray(segment.npoint(np.asarray(t, dtype=float)), dtype=float).reshape(-1, 2)


def _chord_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each ``points[i]`` to the chord ``a[i] b[i]`` (segments, not lines)."""
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    u = np.where(dd > 0, np.einsum("ij,ij->i", points - a, d) / np.where(dd > 0, dd, 1.0), 0.0)
    nearest = a + np.clip(u, 0.0, 1.0)[:, None] * d
    return np.linalg.norm(points - nearest, axis=1)


def dense_curve(segment, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Parameters ``t`` and exact points ``C(t)`` so fine that each chord deviates from the curve
    by less than ``tolerance / 20`` at its parameter midpoint (or 2^17 pieces)."""
    n = 16
    target = tolerance * _DENSE_FRACTION
    linear = _is_linear(segment)
    while True:
        t = np.linspace(0.0, 1.0, n + 1)
        p = _points(segment, t)
        if linear:  # a straight chord is the curve: the check below passes at once (rounding), so skip it
            return t, p
        mid = _points(segment, 0.5 * (t[:-1] + t[1:]))
        worst = float(_chord_distance(mid, p[:-1], p[1:]).max()) if n else 0.0
        if worst <= target or n >= _MAX_DENSE:
            return t, p
        n *= 2


def _is_linear(segment) -> bool:
    import svgelements as se

    return isinstance(segment, se.Linear)  # Line, Close


def sample_segment(segment, spacing: float, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Points along one segment equally spaced by arc length, at most ``spacing`` apart and with chord
    error at most ``tolerance`` (module docstring); returns ``(samples, dense points)`` or empty arrays for
    a segment of zero length. Units are those of the segment (CSS px)."""
    t_dense, p_dense = dense_curve(segment, tolerance)
    linear = _is_linear(segment)
    s_dense = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p_dense, axis=0), axis=1))])
    length = float(s_dense[-1])
    if length <= 0.0:
        return np.empty((0, 2)), np.empty((0, 2))
    keep = np.concatenate([[True], np.diff(s_dense) > 0])
    s_dense, t_dense, p_dense = s_dense[keep], t_dense[keep], p_dense[keep]
    n = max(int(round(length / spacing)), 1)
    for _ in range(_MAX_ROUNDS):
        s = np.linspace(0.0, length, n + 1)
        t = np.interp(s, s_dense, t_dense)
        t[0], t[-1] = 0.0, 1.0
        samples = _points(segment, t)
        if linear:  # equal spacing on a straight chord: no chord error (the check would pass, to rounding)
            break
        piece = np.clip(np.searchsorted(s, s_dense, side="right") - 1, 0, n - 1)
        error = _chord_distance(p_dense, samples[piece], samples[piece + 1])
        worst = float(error.max())
        if worst <= 0.9 * tolerance:
            break
        n = max(n + 1, int(math.ceil(n * math.sqrt(worst / (0.8 * tolerance)))))
    return samples, p_dense


def sample_subpath(segments: list, spacing: float, tolerance: float) -> _Stroke2D | None:
    """One stroke from the segments of a subpath; None when it has no length."""
    pieces: list[np.ndarray] = []
    dense: list[np.ndarray] = []
    for segment in segments:
        samples, p_dense = sample_segment(segment, spacing, tolerance)
        if len(samples):
            pieces.append(samples if not pieces else samples[1:])
            dense.append(p_dense if not dense else p_dense[1:])
    if not pieces:
        return None
    points = np.vstack(pieces)
    dense_points = np.vstack(dense)
    import svgelements as se

    start = np.array([segments[0].start.x, segments[0].start.y], dtype=float)
    end = np.array([segments[-1].end.x, segments[-1].end.y], dtype=float)
    extent = float(np.ptp(dense_points, axis=0).max())
    closed = any(isinstance(s, se.Close) for s in segments) or \
        float(np.linalg.norm(end - start)) <= 1e-9 * max(extent, 1.0)
    if closed and len(points) > 1 and float(np.linalg.norm(points[-1] - points[0])) <= 1e-9 * max(extent, 1.0):
        points = points[:-1]
    if closed and len(points) < 3:
        closed = False
    return _Stroke2D(points=points, dense=dense_points, closed=closed)


# ------------------------------------------------------------------------------- placement


def drawing_to_world(points: np.ndarray, mapping: MappingConfig, scale: float,
                     offset: np.ndarray | None = None) -> np.ndarray:
    """Drawing points ``(M, 2)`` (x right, y down) -> world ``(M, 3)``:
    ``origin + scale ((x - x0) u_axis + (y - y0) v_axis)`` with ``offset = (x0, y0)``."""
    offset = np.zeros(2) if offset is None else np.asarray(offset, dtype=float)
    local = np.asarray(points, dtype=float) - offset
    axes = np.array([mapping.u_axis, mapping.v_axis], dtype=float)
    return np.asarray(mapping.origin, dtype=float) + scale * local @ axes


def _bounding_box(subpaths: list[list]) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner of all subpaths, from svgelements' exact segment bounding boxes."""
    lo = np.full(2, np.inf)
    hi = np.full(2, -np.inf)
    for segments in subpaths:
        for segment in segments:
            box = segment.bbox()
            if box is None:
                continue
            lo = np.minimum(lo, [box[0], box[1]])
            hi = np.maximum(hi, [box[2], box[3]])
    return lo, hi


def placement(subpaths: list[list], mapping: MappingConfig, file: str | Path | None = None,
              box: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[float, np.ndarray]:
    """The scale (m per drawing unit) and offset ``(x0, y0)`` of :func:`drawing_to_world` for the mapping."""
    if mapping.fit is None:
        return float(mapping.scale), np.zeros(2)
    lo, hi = _bounding_box(subpaths) if box is None else box
    size = hi - lo
    ratios = [w / e for w, e in zip(mapping.fit, size) if e > 0]
    if not ratios:
        raise UserError("the drawing has no extent to fit", file=file, field="mapping.fit")
    return float(min(ratios)), (lo + hi) / 2


def _control_length(segment) -> float:
    """An upper bound of a segment's length: its control polygon (lines, Béziers), its bounding box's
    perimeter (an elliptical arc, part of a convex curve inside it)."""
    import svgelements as se

    if isinstance(segment, se.Arc):
        box = segment.bbox()
        return 2.0 * ((box[2] - box[0]) + (box[3] - box[1])) if box is not None else 0.0
    points = [segment.start] + [getattr(segment, name) for name in ("control", "control1", "control2")
                                if getattr(segment, name, None) is not None] + [segment.end]
    xy = np.array([[p.x, p.y] for p in points], dtype=float)
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())


def check_extent(subpaths: list[list], mapping: MappingConfig, spacing: float, file: str | Path | None = None,
                 box: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """Refuse non-finite or absurd coordinates (beyond :data:`MAX_COORDINATE` user units) before any work:
    a one-line UserError naming the file. ``box``: the subpaths' bounding box where the caller has it."""
    lo, hi = _bounding_box(subpaths) if box is None else box
    worst = float(np.max(np.abs(np.concatenate([lo, hi]))))
    if not np.isfinite(worst) or worst > MAX_COORDINATE:
        shown = "a non-finite coordinate" if not np.isfinite(worst) else f"a coordinate of {worst:.3g} user units"
        raise UserError(f"the drawing has {shown} (more than {MAX_COORDINATE:.0e} is refused): check the file's "
                        f"path data and transforms", file=file, field="source.svg")


def check_size(subpaths: list[list], scale: float, offset: np.ndarray, spacing: float,
               file: str | Path | None = None, box: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """Refuse a drawing placed more than :data:`MAX_EXTENT_M` from the origin, or one that asks for more than
    :data:`MAX_POINTS` trace points, before it is sampled (one line each)."""
    lo, hi = _bounding_box(subpaths) if box is None else box
    reach = scale * float(np.max(np.abs(np.concatenate([lo - offset, hi - offset]))))
    if not reach <= MAX_EXTENT_M:
        raise UserError(f"the drawing reaches {reach:.3g} m from mapping.origin at this scale (more than "
                        f"{MAX_EXTENT_M:g} m; the Sawyer reaches about 1.3 m): check mapping.scale or the file's "
                        f"coordinates", file=file, field="mapping.scale")
    length = scale * sum(_control_length(segment) for segments in subpaths for segment in segments)
    if not length / spacing <= MAX_POINTS:
        raise UserError(f"the drawing's {length:.3g} m of strokes give about {length / spacing:.3g} points at "
                        f"source.spacing = {spacing:g} m, more than {MAX_POINTS:,}", file=file, field="source.spacing")


def strokes_2d(subpaths: list[list], spacing: float, tolerance: float, progress: bool = False) -> list[_Stroke2D]:
    """Sample every subpath (drawing units); zero-length ones are dropped. ``progress``: a bar on stderr from
    :data:`PROGRESS_MIN` subpaths."""
    out = []
    with Progress(len(subpaths), "SVG paths sampled", unit="paths",
                  enabled=progress and len(subpaths) >= PROGRESS_MIN) as bar:
        for i, segments in enumerate(subpaths):
            stroke = sample_subpath(segments, spacing, tolerance)
            if stroke is not None:
                out.append(stroke)
            if i % 256 == 255:
                bar.set(i + 1)
        bar.set(len(subpaths))
    return out


#: Subpaths from which sampling them shows a progress bar.
PROGRESS_MIN = 1000


def svg_strokes(path: str | Path, spacing: float, tolerance: float, mapping: MappingConfig,
                progress: bool = False) -> Strokes:
    """The strokes of an SVG file in world metres (module docstring); ``spacing`` and ``tolerance`` in m.
    ``progress``: a bar for the sampling of many paths.

    A malformed file or one without a drawable path is a one-line UserError.
    """
    subpaths = read_svg(path)
    if not subpaths:
        raise UserError("no drawable path (path, line, polyline, polygon, rect, circle, ellipse) in the SVG; "
                        "text elements must be converted to paths", file=path, field="source.svg")
    box = _bounding_box(subpaths)
    check_extent(subpaths, mapping, spacing, path, box)
    scale, offset = placement(subpaths, mapping, path, box)
    check_size(subpaths, scale, offset, spacing, path, box)
    sampled = strokes_2d(subpaths, spacing / scale, tolerance / scale, progress)
    if not sampled:
        raise UserError("every path in the SVG has zero length: nothing to draw", file=path, field="source.svg")
    return Strokes(traces=[drawing_to_world(s.points, mapping, scale, offset) for s in sampled],
                   closed=[s.closed for s in sampled],
                   references=[drawing_to_world(s.dense, mapping, scale, offset) for s in sampled])
