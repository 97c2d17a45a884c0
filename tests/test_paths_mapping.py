"""The picture -> world mapping: every source reads the right way round by default, seen from the side the tool
comes from (a PNG of the letter F and an SVG of the same F land on the same points), and the coins scene keeps
MATLAB's placement (a reflection seen from above) by naming its axes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from sawyer_trace.paths import build_strokes
from sawyer_trace.paths.mapping import plane_normal, reads_right
from sawyer_trace.scenario import MappingConfig, load_scenario, scenario_from_dict

K = 4  # the F is drawn at 4 px per unit
# the letter F in picture coordinates (x right, y down), one closed outline: stem 15 x 80, arms 45 and 30 long
F = K * np.array([[20, 20], [80, 20], [80, 35], [35, 35], [35, 52], [65, 52], [65, 65], [35, 65], [35, 100],
                  [20, 100]], dtype=float)
WIDTH, HEIGHT = 100 * K, 120 * K


@pytest.fixture(scope="module")
def f_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("letter-f")
    png = folder / "f.png"
    picture = np.full((HEIGHT, WIDTH), 255, np.uint8)
    # fillPoly fills the pixels whose centres lie in the outline, edges included: the traced edge lies half a
    # pixel outside the outline (within 0.71 px of it at the corners)
    cv2.fillPoly(picture, [np.round(F).astype(np.int32)], 0)
    cv2.imwrite(str(png), picture)
    svg = folder / "f.svg"
    d = "M " + " L ".join(f"{x:g} {y:g}" for x, y in F) + " Z"
    svg.write_text(f'<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{HEIGHT}" '
                   f'viewBox="0 0 {WIDTH} {HEIGHT}"><path d="{d}"/></svg>', encoding="utf-8")
    return png, svg


def _strokes(kind: str, file, mapping: dict):
    scenario = scenario_from_dict({"source": {"kind": kind, kind: str(file), "spacing": 0.0005},
                                   "mapping": {"origin": [0.55, 0.1, 0.08], "scale": 0.0005, **mapping}})
    strokes = build_strokes(scenario)
    assert len(strokes) == 1
    return strokes.traces[0]


def _reading(points: np.ndarray) -> float:
    """+1 when the F in ``points`` (world, in a horizontal plane) reads the right way round seen from above
    (from +z), -1 when mirrored; from the shape alone: its long side is the stem, the stem's end with the full
    width is its top, the side with ink along the whole length is its left."""
    xy = points[:, :2]
    lo = xy.min(axis=0)
    grid = np.round((xy - lo) / 2e-4).astype(np.int32)  # a 0.2 mm raster of the outline, filled
    mask = np.zeros(tuple(grid.max(axis=0)[::-1] + 1), np.uint8)
    cv2.fillPoly(mask, [grid], 1)  # mask[row = world y, column = world x]
    long_axis = 0 if mask.shape[1] > mask.shape[0] else 1  # world axis of the stem
    along = mask.sum(axis=0) if long_axis == 0 else mask.sum(axis=1)  # ink per slice along the stem axis
    across = mask.sum(axis=1) if long_axis == 0 else mask.sum(axis=0)
    tenth_a, tenth_b = max(len(along) // 10, 1), max(len(across) // 10, 1)
    up_sign = 1.0 if along[-tenth_a:].sum() > along[:tenth_a].sum() else -1.0  # the top: the full-width end
    left_sign = 1.0 if across[-tenth_b:].sum() > across[:tenth_b].sum() else -1.0  # the stem's side
    up = np.zeros(2)
    up[long_axis] = up_sign
    right = np.zeros(2)
    right[1 - long_axis] = -left_sign
    return float(np.sign(right[0] * up[1] - right[1] * up[0]))  # right x up = +z: reads right seen from +z


PX = 0.0005  # m per pixel and per SVG unit


def _same_place(a: np.ndarray, b: np.ndarray) -> None:
    """Two outlines of one F within 2 px of each other everywhere (the traced edge is half a pixel outside, its
    corners rounded by the edge finder's blur, the points 1 px apart) and 0.75 px on average."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    assert max(d.min(axis=1).max(), d.min(axis=0).max()) <= 2 * PX
    assert max(d.min(axis=1).mean(), d.min(axis=0).mean()) <= 0.75 * PX


def test_a_png_and_an_svg_of_an_f_land_on_the_same_points_reading_right(f_files, capsys):
    png, svg = f_files
    image, drawing = _strokes("image", png, {}), _strokes("svg", svg, {})
    err = capsys.readouterr().err
    assert "warning" not in err, err  # one F: its low solidity means nothing
    # same place: pixel (x, y) and SVG point (x, y) map alike
    _same_place(image, drawing)
    assert np.allclose(image[:, 2], 0.08) and np.allclose(drawing[:, 2], 0.08)
    # the right way round seen from above, the side the tool comes from; both
    assert _reading(image) == _reading(drawing) == 1.0
    # the default: the F's top towards +x (away from the robot), its right towards -y
    top_left = 0.55 - 0.0005 * F[0, 1], 0.1 - 0.0005 * F[0, 0]
    assert np.min(np.linalg.norm(drawing[:, :2] - top_left, axis=1)) <= 1e-9


def test_the_same_f_under_matlabs_axes_is_mirrored_and_still_in_one_place(f_files):
    png, svg = f_files
    matlab = {"u_axis": [0.0, -1.0, 0.0], "v_axis": [1.0, 0.0, 0.0]}
    image, drawing = _strokes("image", png, matlab), _strokes("svg", svg, matlab)
    _same_place(image, drawing)
    assert _reading(image) == _reading(drawing) == -1.0
    assert not reads_right(MappingConfig(**{k: tuple(v) for k, v in matlab.items()}))
    assert reads_right(MappingConfig())


def test_coins_keeps_matlabs_placement_and_the_default_reads_right():
    coins = load_scenario("coins").scenario.mapping
    assert coins.u_axis == (0.0, -1.0, 0.0) and coins.v_axis == (1.0, 0.0, 0.0)  # MATLAB's: rows along +x
    strokes = build_strokes(load_scenario("coins").scenario)
    # every coin boundary is where MATLAB puts it: x = 0.4 + 0.0015 row, y = 0.2 - 0.0015 column, z = 0.08
    scenario = load_scenario("draw-coins").scenario
    assert scenario.mapping.v_axis == (-1.0, 0.0, 0.0) and reads_right(scenario.mapping)
    mirrored = build_strokes(scenario)
    assert len(strokes.references) == len(mirrored.references)
    far = scenario.mapping.origin[0]  # draw-coins puts pixel (0, 0) at the far corner: x = 0.4 + 245 s
    assert far == pytest.approx(0.4 + 245 * 0.0015)
    for a, b in zip(strokes.references, mirrored.references):
        # the same pixel (column c, row r): (0.4 + s r, y) under MATLAB's axes, (far - s r, y) under the default:
        # each boundary reflected in the line x = (0.4 + far) / 2 (traced the other way round: point sets)
        reflected = a * [-1, 1, 1] + [0.4 + far, 0, 0]
        assert np.allclose(np.sort(reflected, axis=0), np.sort(b, axis=0), atol=1e-12)
    rows = np.concatenate([(a[:, 0] - 0.4) / 0.0015 for a in strokes.references])
    assert rows.min() >= -0.5 and rows.max() <= 246  # rows run along +x from the origin (246 px high)
    rows_default = np.concatenate([(far - b[:, 0]) / 0.0015 for b in mirrored.references])
    assert rows_default.min() >= -0.5 and rows_default.max() <= 246  # and along -x by default: the same footprint
    assert np.allclose(plane_normal(coins), [0, 0, 1]) and np.allclose(plane_normal(scenario.mapping), [0, 0, 1])


def test_the_normal_is_on_the_tools_side_whatever_the_axes():
    down = MappingConfig(u_axis=(0.0, -1.0, 0.0), v_axis=(-1.0, 0.0, 0.0))  # u x v = -z, tool pointing down
    assert np.allclose(plane_normal(down), [0, 0, 1])
    up = MappingConfig(u_axis=(0.0, -1.0, 0.0), v_axis=(1.0, 0.0, 0.0))  # u x v = +z
    assert np.allclose(plane_normal(up), [0, 0, 1])
    # a wall in front of the robot (the plane x = const), the tool pointing along +x into it: the normal is -x
    wall = MappingConfig(u_axis=(0.0, -1.0, 0.0), v_axis=(0.0, 0.0, -1.0), tool_euler_zyx=(0.0, np.pi / 2, 0.0))
    assert np.allclose(plane_normal(wall), [-1, 0, 0])
    assert reads_right(wall)  # columns to the right (-y) and rows down (-z), seen from the robot's side
