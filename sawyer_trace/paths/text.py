"""Text -> world strokes in a single-stroke Hershey font (``source.kind = "text"``).

The glyphs come from the hershey-fonts package (``HersheyFonts``; its fonts are
Dr. A. V. Hershey's, see ``docs/sources.md`` for the licences). A Hershey glyph is a
list of strokes, each a polyline on an integer grid with y down the page; the font
has a cap line and a base line (the median over its glyphs, as the package computes
them). Layout, in font units:

* each glyph is placed at the pen position ``x`` shifted by its left offset, and the
  pen advances by the glyph's width (the font's own spacing, no kerning);
* line ``i`` has its baseline at ``y = i * line_spacing * cap``, where ``cap`` is the
  cap height ``base_line - cap_line``;
* ``align`` shifts each line so that it starts (left), is centred (centre) or ends
  (right) at x = 0.

The scale is ``size / cap`` metres per font unit, so a capital letter is ``size``
high; point (0, 0), the start of the first baseline for left alignment, lands on
``mapping.origin`` (:func:`~sawyer_trace.paths.svg.drawing_to_world`: with the default
axes the text reads the right way round seen from the side the tool comes from). Every Hershey stroke is
one stroke of the path (open, or closed when it returns to its start); its straight
pieces are resampled to at most ``source.spacing`` (they are exact: a polyline has no
chord error).
"""

from __future__ import annotations

import functools

import numpy as np

from sawyer_trace.errors import UserError
from sawyer_trace.paths.resample import resample
from sawyer_trace.paths.svg import MAX_EXTENT_M, MAX_POINTS, Strokes, drawing_to_world
from sawyer_trace.scenario import FontConfig, MappingConfig


@functools.lru_cache(maxsize=4)
def font_names() -> tuple[str, ...]:
    """The fonts the hershey-fonts package ships."""
    from HersheyFonts import HersheyFonts

    return tuple(HersheyFonts().default_font_names)


@functools.lru_cache(maxsize=8)
def load_font(name: str):
    """The ``HersheyFonts`` object of a built-in font; an unknown name is a one-line UserError."""
    from HersheyFonts import HersheyFonts

    if name not in font_names():
        raise UserError(f"unknown font {name!r}; valid: {', '.join(font_names())}", field="source.font.name")
    font = HersheyFonts()
    font.load_default_font(name)
    return font


def layout(text: str | None, font_config: FontConfig) -> tuple[list[np.ndarray], float]:
    """Glyph strokes of ``text`` in font units (x right, y down, first baseline at y = 0), and the cap height.

    An empty text, or a character the font has no glyph for, is a one-line UserError.
    """
    if text is None or not text.strip():
        raise UserError("the text is empty: set source.text = \"Sawyer\" (or any text)", field="source.text")
    font = load_font(font_config.name)
    glyphs = font.all_glyphs
    options = font.render_options
    cap = float(options["base_line"] - options["cap_line"])
    base = float(options["base_line"])
    missing = sorted({c for c in text if c not in glyphs and c != "\n"})
    if missing:
        raise UserError(f"font {font_config.name!r} has no glyph for {''.join(missing)!r} "
                        "(Hershey fonts cover printable ASCII)", field="source.text")
    strokes: list[np.ndarray] = []
    for row, line in enumerate(text.split("\n")):
        pen = 0.0
        line_strokes = []
        for char in line:
            glyph = glyphs[char]
            for stroke in glyph.strokes:
                points = np.array([(pen + x - glyph.left_offset, y - base) for x, y in stroke], dtype=float)
                if len(points) >= 2:
                    line_strokes.append(points)
            pen += glyph.char_width
        shift = {"left": 0.0, "centre": -pen / 2, "right": -pen}[font_config.align]
        dy = row * font_config.line_spacing * cap
        strokes.extend(p + np.array([shift, dy]) for p in line_strokes)
    if not strokes:
        raise UserError(f"the text {text!r} has nothing to draw (only spaces?)", field="source.text")
    return strokes, cap


def text_strokes(text: str | None, font_config: FontConfig, spacing: float, mapping: MappingConfig) -> Strokes:
    """The strokes of ``text`` in world metres (module docstring); ``spacing`` in m."""
    glyph_strokes, cap = layout(text, font_config)
    scale = font_config.size / cap
    # before any point is made: the text must lie within reach of sense and ask for a sane number of points
    reach = scale * max(float(np.abs(points).max()) for points in glyph_strokes)
    if not reach <= MAX_EXTENT_M:
        raise UserError(f"the text reaches {reach:.3g} m from mapping.origin at this size (more than "
                        f"{MAX_EXTENT_M:g} m; the Sawyer reaches about 1.3 m)", field="source.font.size")
    length = scale * sum(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) for p in glyph_strokes)
    if not length / spacing <= MAX_POINTS:
        raise UserError(f"the text's {length:.3g} m of strokes give about {length / spacing:.3g} points at "
                        f"source.spacing = {spacing:g} m, more than {MAX_POINTS:,}", field="source.spacing")
    traces, closed, references = [], [], []
    for points in glyph_strokes:
        steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
        points = points[np.concatenate([[True], steps > 0])]
        if len(points) < 2:
            continue
        is_closed = len(points) > 3 and bool(np.all(points[0] == points[-1]))
        world = drawing_to_world(points, mapping, scale)
        reference = world
        if is_closed:
            world = world[:-1]
        # resample each straight piece (keeps the glyph's corners exactly)
        pieces = [world[:1]]
        ring = np.vstack([world, world[:1]]) if is_closed else world
        for a, b in zip(ring[:-1], ring[1:]):
            pieces.append(resample(np.vstack([a, b]), spacing, closed=False)[1:])
        sampled = np.vstack(pieces)
        if is_closed:
            sampled = sampled[:-1]
        traces.append(sampled)
        closed.append(is_closed)
        references.append(reference)
    return Strokes(traces=traces, closed=closed, references=references)
