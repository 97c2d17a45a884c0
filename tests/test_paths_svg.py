"""SVG source: sampled points against exact curves computed here (analytically), placement, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from sawyer_trace.cli import main
from sawyer_trace.paths import build_task_path
from sawyer_trace.paths.svg import svg_strokes
from sawyer_trace.pathtypes import Kind
from sawyer_trace.scenario import MappingConfig, scenario_from_dict

TOL = 5e-5  # m: source.tolerance default, 0.05 mm
SPACING = 0.002
PX_PER_MM = 96 / 25.4
# world = s (x, -y, 0): SVG x along world +x, SVG y (down the page) along world -y
MAPPING = MappingConfig(origin=(0.0, 0.0, 0.0), scale=1e-3, u_axis=(1.0, 0.0, 0.0), v_axis=(0.0, -1.0, 0.0))
HEAD = '<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" {attrs}>'


def rot(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def ellipse(c, rx, ry, phi_deg=0.0, a0=0.0, a1=2 * math.pi, n=200_000):
    th = np.linspace(a0, a1, n)
    return np.asarray(c) + (np.column_stack([rx * np.cos(th), ry * np.sin(th)]) @ rot(phi_deg).T)


def bezier(points, n=200_000):
    t = np.linspace(0.0, 1.0, n)[:, None]
    p = [np.asarray(q, dtype=float) for q in points]
    if len(p) == 3:
        return (1 - t) ** 2 * p[0] + 2 * (1 - t) * t * p[1] + t ** 2 * p[2]
    return (1 - t) ** 3 * p[0] + 3 * (1 - t) ** 2 * t * p[1] + 3 * (1 - t) * t ** 2 * p[2] + t ** 3 * p[3]


# Each case: SVG body, root attributes, metres per user unit, the exact curve in user units (x, y down).
ARC_C, ARC_RX, ARC_RY, ARC_PHI = np.array([50.0, 40.0]), 30.0, 12.0, 25.0
ARC_A0, ARC_A1 = math.radians(-30), math.radians(200)  # 230 degrees: large-arc flag 1, sweep 1 (angle increasing)
_arc = ellipse(ARC_C, ARC_RX, ARC_RY, ARC_PHI, ARC_A0, ARC_A1, n=2)
GROUP = np.array([[50.0], [40.0]])  # translate(50 40) rotate(30) scale(2 0.5) of a circle r = 10 (via use)
CASES = {
    "circle": ('<circle cx="30" cy="20" r="15"/>', 'width="100" height="100"', 1e-3,
               ellipse((30, 20), 15, 15)),
    "ellipse": ('<ellipse cx="40" cy="30" rx="25" ry="10"/>', 'width="100" height="100"', 1e-3,
                ellipse((40, 30), 25, 10)),
    "cubic": ('<path d="M 10 10 C 30 -20 60 40 80 10"/>', 'width="100" height="100"', 1e-3,
              bezier([(10, 10), (30, -20), (60, 40), (80, 10)])),
    "quadratic": ('<path d="M 5 50 Q 40 0 75 50"/>', 'width="100" height="100"', 1e-3,
                  bezier([(5, 50), (40, 0), (75, 50)])),
    "arc": (f'<path d="M {float(_arc[0, 0])!r} {float(_arc[0, 1])!r} '
            f'A {ARC_RX} {ARC_RY} {ARC_PHI} 1 1 {float(_arc[1, 0])!r} {float(_arc[1, 1])!r}"/>',
            'width="100" height="100"', 1e-3, ellipse(ARC_C, ARC_RX, ARC_RY, ARC_PHI, ARC_A0, ARC_A1)),
    "group": ('<defs><circle id="c" r="10"/></defs>'
              + '<g transform="translate(50 40) rotate(30) scale(2 0.5)"><use xlink:href="#c"/></g>',
              'width="100" height="100"', 1e-3,
              (rot(30) @ np.diag([2.0, 0.5]) @ ellipse((0, 0), 10, 10).T + GROUP).T),
    # 1 user unit = 0.5 mm = 0.5 * 96 / 25.4 CSS px; scale 0.0254 / 96 m per px: drawn at the file's size
    "viewbox_mm": ('<circle cx="50" cy="40" r="30"/>', 'width="50mm" height="40mm" viewBox="0 0 100 80"',
                   0.0005, ellipse((50, 40), 30, 30)),
}


def write_svg(tmp_path, body: str, attrs: str = 'width="100" height="100"', name: str = "d.svg"):
    path = tmp_path / name
    path.write_text(HEAD.format(attrs=attrs) + body + "</svg>", encoding="utf-8")
    return path


def to_world(points_units: np.ndarray, metres_per_unit: float) -> np.ndarray:
    return np.column_stack([points_units[:, 0], -points_units[:, 1], np.zeros(len(points_units))]) * metres_per_unit


def densify(polyline: np.ndarray, closed: bool, per: int = 40) -> np.ndarray:
    pts = np.vstack([polyline, polyline[:1]]) if closed else polyline
    f = np.linspace(0.0, 1.0, per, endpoint=False)[:, None, None]
    out = (pts[:-1][None] * (1 - f) + pts[1:][None] * f).transpose(1, 0, 2).reshape(-1, pts.shape[1])
    return np.vstack([out, pts[-1:]])


@pytest.mark.parametrize("case", sorted(CASES))
def test_samples_on_the_exact_curve_and_hausdorff(tmp_path, case):
    body, attrs, metres_per_unit, exact_units = CASES[case]
    scale = 0.0254 / 96 if case == "viewbox_mm" else 1e-3
    mapping = MappingConfig(origin=(0.0, 0.0, 0.0), scale=scale, u_axis=(1.0, 0.0, 0.0), v_axis=(0.0, -1.0, 0.0))
    strokes = svg_strokes(write_svg(tmp_path, body, attrs), SPACING, TOL, mapping)
    assert len(strokes.traces) == 1
    trace = strokes.traces[0]
    closed = strokes.closed[0]
    assert closed == (case in ("circle", "ellipse", "group", "viewbox_mm"))
    exact = to_world(exact_units, metres_per_unit)
    tree = cKDTree(exact)
    on_curve, _ = tree.query(trace)
    assert on_curve.max() <= TOL  # every sampled point within 0.05 mm of the exact curve
    assert on_curve.max() <= 2e-6  # (in fact on it, to the resolution of the dense exact curve)
    polyline = densify(trace, closed)
    forward, _ = tree.query(polyline)
    backward, _ = cKDTree(polyline).query(exact)
    hausdorff = max(forward.max(), backward.max())
    assert hausdorff <= 1e-4  # the bound, 0.1 mm
    assert hausdorff <= TOL + 2e-6  # and the chord error bound itself
    steps = np.linalg.norm(np.diff(np.vstack([trace, trace[:1]]) if closed else trace, axis=0), axis=1)
    assert steps.max() <= SPACING * 1.02  # never (noticeably) coarser than the spacing
    length = float(np.linalg.norm(np.diff(exact, axis=0), axis=1).sum())
    assert len(steps) >= round(length / SPACING)  # the spacing asks for at least this many pieces


def test_fit_centres_and_scales_the_drawing(tmp_path):
    path = write_svg(tmp_path, '<rect x="10" y="20" width="40" height="10"/>')
    mapping = MappingConfig(origin=(0.6, 0.0, 0.1), fit=(0.1, 0.1), u_axis=(0.0, 1.0, 0.0), v_axis=(1.0, 0.0, 0.0))
    trace = svg_strokes(path, SPACING, TOL, mapping).traces[0]
    # 40 x 10 units into 0.1 x 0.1 m: 2.5 mm per unit, limited by the width; centred on the origin
    assert np.allclose(trace.min(axis=0), [0.6 - 0.0125, -0.05, 0.1], atol=1e-12)
    assert np.allclose(trace.max(axis=0), [0.6 + 0.0125, 0.05, 0.1], atol=1e-12)
    corner = np.array([0.6 + 0.0125, -0.05, 0.1])  # SVG (10, 20): x along +y (u), y down the page along +x (-v)
    assert np.min(np.linalg.norm(trace - corner, axis=1)) < 1e-12


def test_open_and_closed_strokes_in_the_path(tmp_path):
    svg = write_svg(tmp_path, '<path d="M 10 10 L 40 10"/><circle cx="70" cy="50" r="10"/>')
    scenario = scenario_from_dict({
        "source": {"kind": "svg", "svg": str(svg), "order": "input"},
        "mapping": {"origin": [0.5, 0.1, 0.1], "scale": 1e-3, "hover_height": 0.02, "approach_points": 0}})
    path = build_task_path(scenario)
    line, loop = path.trace(0), path.trace(1)
    # SVG (10, 10) -> origin + 1e-3 (10 u_axis + 10 v_axis), default axes u = -y, v = -x
    assert np.allclose(line[0], [0.5 - 0.010, 0.1 - 0.010, 0.1], atol=1e-12)
    # the open line: pen down at its start, up at its end, hover points straight above both
    first = np.nonzero(path.segment == 0)[0]
    assert path.kind[first[0]] == Kind.TRAVEL and path.kind[first[-1]] == Kind.TRAVEL
    assert np.allclose(path.position[first[0]], line[0] + [0, 0, 0.02])
    assert np.allclose(path.position[first[-1]], line[-1] + [0, 0, 0.02])
    assert np.linalg.norm(line[-1] - line[0]) == pytest.approx(0.030, abs=1e-12)  # not closed back
    assert np.allclose(loop[0], loop[-1])  # the closed circle returns to its first point


def _error(capsys, *args: str) -> str:
    assert main(["waypoints", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


@pytest.mark.parametrize("content, words", [
    ("<svg><path d='M 0 0 L 1", "malformed SVG"),
    (HEAD.format(attrs="") + '<path d="M 0 0 L 10 zz 5"/></svg>', "malformed SVG"),
    (HEAD.format(attrs="") + '<text x="1" y="1">hi</text></svg>', "no drawable path"),
])
def test_bad_svg_is_one_line_exit_2(tmp_path, capsys, content, words):
    svg = tmp_path / "bad.svg"
    svg.write_text(content, encoding="utf-8")
    err = _error(capsys, "circle", "--set", "source.kind=svg", "--set", f"source.svg={svg}",
                 "--set", "source.order=input", "-o", str(tmp_path / "w.csv"))
    assert words in err and "source.svg" in err and str(svg) in err
    assert not (tmp_path / "w.csv").exists()


def test_svg_logo_scene_prints_the_travel_time_saved(tmp_path, capsys):
    out = tmp_path / "logo.csv"
    assert main(["waypoints", "svg-logo", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    line = [t for t in printed.splitlines() if t.startswith("stroke order joint_time")][0]
    saved = float(line.split("saved ")[1].split(" s")[0])
    travel = float(line.split("travel ")[1].split(" s")[0])
    given = float(line.split("input order ")[1].split(" s")[0])
    assert saved == pytest.approx(given - travel, abs=0.011) and travel <= given
    rows = out.read_text().splitlines()
    assert rows[0] == "x,y,z,qw,qx,qy,qz,kind,segment" and len({r.split(",")[-1] for r in rows[1:]}) == 7
