"""Text source: size, alignment, lines, spacing and the one-line errors."""

from __future__ import annotations

import numpy as np
import pytest

from sawyer_trace.cli import main
from sawyer_trace.paths.text import text_strokes
from sawyer_trace.reference import PolylineIndex
from sawyer_trace.scenario import FontConfig, MappingConfig

# world = origin + s (x u_axis + y v_axis): with u = +x and v = -y, text runs along +x and its up is +y
MAPPING = MappingConfig(origin=(0.5, 0.0, 0.1), u_axis=(1.0, 0.0, 0.0), v_axis=(0.0, -1.0, 0.0))


def points(text: str, **font) -> np.ndarray:
    strokes = text_strokes(text, FontConfig(**font), 0.002, MAPPING)
    return np.vstack(strokes.traces)


def test_capital_height_is_the_size_and_the_baseline_on_the_origin():
    h = points("H", size=0.04)
    # H is two uprights from the base line to the cap line and a bar: its height is the cap height
    assert h[:, 1].min() == pytest.approx(0.0, abs=1e-12)  # baseline through the origin
    assert h[:, 1].max() == pytest.approx(0.04, abs=1e-12)
    assert np.allclose(h[:, 2], 0.1)
    uprights = np.unique(np.round(h[np.abs(h[:, 1] - 0.02) > 0.005, 0], 12))
    assert len(uprights) == 2  # away from the bar, only the two vertical strokes


def test_alignment_shifts_lines_by_their_advance():
    left, centre, right = (points("Sawyer", align=a) for a in ("left", "centre", "right"))
    shift = left[:, 0] - right[:, 0]
    assert np.ptp(shift) < 1e-12 and shift[0] > 0.1  # the same shift everywhere: the line's advance
    assert np.allclose(left[:, 0] - centre[:, 0], shift / 2, atol=1e-12)
    assert np.allclose(left[:, 1:], right[:, 1:]) and np.allclose(left[:, 1:], centre[:, 1:])
    assert left[:, 0].min() >= 0.5 - 1e-12  # left: the line starts at the origin


def test_second_line_one_line_spacing_lower():
    one = points("HI", size=0.02)
    two = points("HI\nHI", size=0.02, line_spacing=1.5)
    assert len(two) == 2 * len(one)
    assert np.allclose(two[len(one):, 1], one[:, 1] - 1.5 * 0.02, atol=1e-12)
    assert np.allclose(two[len(one):, 0], one[:, 0], atol=1e-12)


def test_points_on_the_glyphs_and_spaced_at_most_spacing():
    strokes = text_strokes("Sawyer o", FontConfig(size=0.03), 0.002, MAPPING)
    index = PolylineIndex(strokes.references, [False] * len(strokes.references))
    for trace, closed in zip(strokes.traces, strokes.closed):
        assert index.distance(trace).max() < 1e-12
        ring = np.vstack([trace, trace[:1]]) if closed else trace
        assert np.linalg.norm(np.diff(ring, axis=0), axis=1).max() <= 0.002 * 1.5 + 1e-12
    assert sum(strokes.closed) == 1 and len(strokes.closed) > 10  # the "o" is a loop, every other stroke open


@pytest.mark.parametrize("override, words", [
    ("source.font.name=nosuchfont", "unknown font 'nosuchfont'; valid: futural"),
    ("source.text=''", "the text is empty"),
    ("source.text='   '", "the text is empty"),
    ("source.text='caf\u00e9'", "no glyph"),
])
def test_text_errors_are_one_line_exit_2(tmp_path, capsys, override, words):
    code = main(["waypoints", "text", "--set", override, "-o", str(tmp_path / "w.csv")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and words in err and "source." in err
    assert not (tmp_path / "w.csv").exists()
