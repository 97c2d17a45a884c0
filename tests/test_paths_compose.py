"""Path structure (approach, hover, trace), spacing, orientation, CSV files, parametric shapes, the CLI."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from conftest import run_cli

from sawyer_trace.errors import UserError
from sawyer_trace.paths import build_strokes, build_task_path
from sawyer_trace.paths.csvfile import read_task_path_csv, write_task_path_csv
from sawyer_trace.paths.resample import resample
from sawyer_trace.pathtypes import Kind, TaskPath
from sawyer_trace.reference import symmetric_hausdorff
from sawyer_trace.scenario import load_scenario, scenario_from_dict


@pytest.fixture(scope="module")
def coins() -> TaskPath:
    loaded = load_scenario("coins")
    return build_task_path(loaded.scenario, loaded.base_dir)


def tool_z_axis(q):
    """Third column of the rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def test_coins_approach_exactly_as_specified(coins):
    kinds, seg, pos = coins.kind, coins.segment, coins.position
    assert kinds.dtype == np.int8
    assert (kinds[:100] == Kind.APPROACH).all() and (seg[:100] == -1).all()
    assert (kinds[100:] != Kind.APPROACH).all()
    start = np.array([0.4, 0.2, 0.08 + 0.2])  # 0.2 m above the image origin
    assert np.allclose(pos[0], start, atol=1e-15)
    first_trace = coins.trace(0)[0]
    hover = first_trace + [0, 0, 0.02]
    assert kinds[100] == Kind.TRAVEL and seg[100] == 0 and np.allclose(pos[100], hover, atol=1e-15)
    expected = start + (hover - start) * (np.arange(100) / 100)[:, None]  # 100 points, equal steps, on the line
    assert np.allclose(pos[:100], expected, atol=1e-14)


def test_coins_hover_and_trace_structure(coins):
    kinds, seg, pos = coins.kind, coins.segment, coins.position
    assert coins.n_segments == 10
    rest = np.arange(100, len(coins))
    for b in range(10):
        idx = rest[seg[rest] == b]
        assert (np.diff(idx) == 1).all()  # one contiguous block per boundary, in order
        assert kinds[idx[0]] == Kind.TRAVEL and kinds[idx[-1]] == Kind.TRAVEL
        assert (kinds[idx[1:-1]] == Kind.TRACE).all()
        trace = pos[idx[1:-1]]
        assert np.array_equal(trace[0], trace[-1])  # closed loop: back to its start
        assert np.allclose(pos[idx[0]], trace[0] + [0, 0, 0.02], atol=1e-15)
        assert np.allclose(pos[idx[-1]], trace[-1] + [0, 0, 0.02], atol=1e-15)
        assert np.allclose(trace[:, 2], 0.08)
    assert (np.diff(seg[100:]) >= 0).all()
    for q in coins.quat:  # ZYX [0, pi, 0]: tool z points down everywhere
        assert np.allclose(tool_z_axis(q), [0, 0, -1], atol=1e-12)


def test_coins_spacing_orientation_and_reach(coins):
    for b in range(coins.n_segments):
        trace = coins.trace(b)
        steps = np.linalg.norm(np.diff(trace, axis=0), axis=1)
        assert np.abs(steps / 0.002 - 1).max() < 0.01  # within 1 % of the requested spacing
        x, y = trace[:-1, 0], trace[:-1, 1]
        area = 0.5 * (x @ np.roll(y, -1) - np.roll(x, -1) @ y)
        assert area > 0  # counter-clockwise seen from above (+z)
        assert coins.reference.distance(trace, b).max() < 1e-12  # trace points lie on the boundary
    trace = coins.position[coins.kind == Kind.TRACE]
    assert 0.35 < trace[:, 0].min() and trace[:, 0].max() < 0.8 and np.abs(trace[:, 1]).max() < 0.35


def test_clockwise_option_reverses_loops():
    loaded = load_scenario("coins", ["source.direction=cw"])
    path = build_task_path(loaded.scenario, loaded.base_dir)
    for b in range(path.n_segments):
        x, y = path.trace(b)[:-1, :2].T
        assert 0.5 * (x @ np.roll(y, -1) - np.roll(x, -1) @ y) < 0


def test_ordering_shortens_travel(coins):
    # greedy order: each next boundary starts at its point nearest the previous end; compare with
    # the travel of the same loops in image-contour order
    loaded = load_scenario("coins")
    loops = build_strokes(loaded.scenario, loaded.base_dir).traces
    naive = sum(np.linalg.norm(b[0] - a[0]) for a, b in zip(loops[:-1], loops[1:]))
    ordered = sum(np.linalg.norm(coins.trace(b + 1)[0] - coins.trace(b)[-1]) for b in range(9))
    assert ordered < naive


def test_resample_spacing_on_a_known_polyline():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)  # perimeter 4
    pts = resample(square, 0.01, closed=True)
    assert len(pts) == 400
    steps = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1)
    assert np.abs(steps - 0.01).max() < 1e-12  # every piece exactly 4/400 (chords equal arcs on straight sides)
    line = resample(np.array([[0.0, 0.0], [0.0, 1.0]]), 0.3, closed=False)  # 1/0.3 -> 3 pieces of 1/3
    assert np.allclose(line[:, 1], [0, 1 / 3, 2 / 3, 1])


def test_circle_scene():
    loaded = load_scenario("circle")
    path = build_task_path(loaded.scenario, loaded.base_dir)
    trace = path.trace(0)
    centre = np.array([0.6, 0.0, 0.2])
    assert np.allclose(np.linalg.norm(trace - centre, axis=1), 0.05, atol=1e-12)  # 10 cm diameter
    n = round(2 * math.pi * 0.05 / 0.002)
    assert len(trace) == n + 1  # closed: first point repeated
    chord = 2 * 0.05 * math.sin(math.pi / n)
    assert np.allclose(np.linalg.norm(np.diff(trace, axis=0), axis=1), chord, rtol=1e-9)
    assert abs(chord / 0.002 - 1) < 0.01
    sagitta = 0.05 * (1 - math.cos(math.pi / n))
    assert symmetric_hausdorff(trace[:-1], path.reference.boundaries[0]) == pytest.approx(sagitta, rel=0.02)
    assert np.allclose(path.position[0], trace[0] + [0, 0, 0.1])  # approach from 0.1 m above the first point


def test_rectangle_and_spiral():
    rect = build_task_path(scenario_from_dict({"source": {"kind": "rectangle", "shape": {"width": 0.1,
                                                                                         "height": 0.06}}}))
    trace = rect.trace(0)
    local = trace - [0.6, 0.0, 0.2]
    # on the outline: |along one side| = half-width or |along the other| = half-height (u = -y, v = +x)
    on_side = np.isclose(np.abs(local[:, 1]), 0.05) | np.isclose(np.abs(local[:, 0]), 0.03)
    assert on_side.all() and np.abs(local[:, 1]).max() <= 0.05 + 1e-12 and np.abs(local[:, 0]).max() <= 0.03 + 1e-12
    spiral = build_task_path(scenario_from_dict({"source": {"kind": "spiral"}}))
    t = spiral.trace(0) - [0.6, 0.0, 0.2]
    r = np.hypot(t[:, 0], t[:, 1])
    assert r[0] == pytest.approx(0.01) and r[-1] == pytest.approx(0.05)
    assert (np.diff(r) > 0).all()  # an open spiral moving outwards
    assert spiral.reference.closed == (False,)


def test_csv_round_trip_is_exact(coins, tmp_path):
    file = write_task_path_csv(coins, tmp_path / "coins.csv")
    with open(file, newline="") as handle:
        header = next(csv.reader(handle))
    assert header == ["x", "y", "z", "qw", "qx", "qy", "qz", "kind", "segment"]
    back = read_task_path_csv(file)
    for name in ("position", "quat", "kind", "segment"):
        assert np.array_equal(getattr(back, name), getattr(coins, name)), name
    # the file as a source: a complete path is taken as it is
    scenario = scenario_from_dict({"source": {"kind": "csv", "csv": str(file)}})
    again = build_task_path(scenario)
    assert np.array_equal(again.position, coins.position) and np.array_equal(again.kind, coins.kind)


def test_csv_source_of_points_gets_approach_and_hover(tmp_path):
    file = tmp_path / "pts.csv"
    file.write_text("X,Y,Z,segment\n0.5,0.0,0.1,0\n0.55,0.0,0.1,0\n0.6,0.05,0.12,3\n0.6,0.1,0.12,3\n")
    path = build_task_path(scenario_from_dict({"source": {"kind": "csv", "csv": str(file)},
                                               "mapping": {"approach_from": "first", "approach_points": 5}}))
    assert path.n_segments == 2
    assert list(path.kind) == [0] * 5 + [1, 2, 2, 1, 1, 2, 2, 1]
    assert list(path.segment) == [-1] * 5 + [0, 0, 0, 0, 1, 1, 1, 1]
    assert np.allclose(path.position[0], [0.5, 0.0, 0.3])
    assert np.allclose(path.position[8], [0.55, 0.0, 0.12])  # hover 2 cm above the end of the first line


@pytest.mark.parametrize("text,problem", [
    ("x,y\n1,2\n", "lacks column z"),
    ("x,y,z,colour\n1,2,3,red\n", "unknown column 'colour'"),
    ("x,y,z\n1,2,abc\n", "line 2: column z: 'abc' is not a number"),
    ("x,y,z\n1,2\n", "line 2: expected 3 values, got 2"),
    ("x,y,z,qw\n1,2,3,1\n", "all of qw, qx, qy, qz"),
    ("x,y,z\n", "no waypoints"),
    ("", "empty"),
])
def test_bad_csv_is_one_clear_line(tmp_path, text, problem):
    file = tmp_path / "bad.csv"
    file.write_text(text)
    with pytest.raises(UserError) as caught:
        build_task_path(scenario_from_dict({"source": {"kind": "csv", "csv": str(file)}}))
    message = str(caught.value)
    assert problem in message and str(file) in message and "\n" not in message


def test_waypoints_command(tmp_path):
    out = tmp_path / "sub" / "coins.csv"
    result = run_cli("waypoints", "coins", "-o", str(out), timeout=120)
    assert result.returncode == 0, result.stderr
    assert "100 approach" in result.stdout and "20 travel" in result.stdout and "10 strokes;" in result.stdout
    path = read_task_path_csv(out)
    assert path.n_segments == 10 and path.counts()[Kind.APPROACH] == 100
    assert f"path length {path.length():.3f} m" in result.stdout
    # --set overrides any key; a wrong key is one line naming the valid ones, exit 2
    result = run_cli("waypoints", "coins", "-o", str(tmp_path / "c.csv"), "--set", "source.kind=circle",
                     "--set", "source.shape.radius=0.03", timeout=120)
    assert result.returncode == 0 and "1 stroke;" in result.stdout
    result = run_cli("waypoints", "coins", "-o", str(tmp_path / "x.csv"), "--set", "source.colour=1", timeout=120)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert "valid keys here: kind, image, csv" in result.stderr and not (tmp_path / "x.csv").exists()


def test_nearest_segment_index_equals_brute_force():
    """PolylineIndex (k-d tree over segment midpoints, candidates grown until settled) against the distance
    to every segment of every polyline, computed one point at a time by projection."""
    from sawyer_trace.reference import PolylineIndex

    rng = np.random.default_rng(7)
    for _ in range(6):
        lines = [np.cumsum(rng.normal(0, 0.01, (int(rng.integers(2, 120)), 3)), axis=0)
                 for _ in range(int(rng.integers(1, 4)))]
        closed = [bool(rng.integers(0, 2)) for _ in lines]
        points = rng.normal(0, 0.05, (300, 3))
        expected = []
        for p in points:
            best = math.inf
            for line, is_closed in zip(lines, closed):
                ends = list(zip(line[:-1], line[1:])) + ([(line[-1], line[0])] if is_closed else [])
                for a, b in ends:
                    d = b - a
                    t = min(max(float(np.dot(p - a, d) / np.dot(d, d)), 0.0), 1.0)
                    best = min(best, float(np.linalg.norm(p - (a + t * d))))
            expected.append(best)
        assert PolylineIndex(lines, closed).distance(points) == pytest.approx(expected, abs=1e-15)
