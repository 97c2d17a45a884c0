"""Image boundaries: synthetic pictures with shapes drawn at known places, the demo coins image,
and bad image files through the CLI.

Every expected value comes from the geometry drawn here: pictures are rendered by exact
area coverage (8 x 8 sub-samples per pixel of the analytic shape), and distances to the
true outlines are computed here from the shape formulas, not by the code under test.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import REPO, run_cli
from scipy.spatial import cKDTree

from sawyer_trace.errors import UserError
from sawyer_trace.paths import build_task_path
from sawyer_trace.paths.image import find_boundaries, read_grey
from sawyer_trace.scenario import SegmentationConfig, scenario_from_dict

W, H, SUB = 320, 240, 8


# ----------------------------------------------------------------------------- the drawn truth


def regular_polygon(cx, cy, radius, sides, angle_deg):
    t = np.deg2rad(angle_deg) + 2 * np.pi * np.arange(sides) / sides
    return np.column_stack([cx + radius * np.cos(t), cy + radius * np.sin(t)])


def rectangle(cx, cy, w, h, angle_deg):
    a = np.deg2rad(angle_deg)
    local = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return local @ rot.T + [cx, cy]


SHAPES = [  # (kind, centre x (column), centre y (row), parameters); several sizes
    ("circle", 40.3, 40.7, {"r": 9.0}),
    ("circle", 110.6, 72.2, {"r": 30.0}),
    ("ellipse", 228.4, 62.8, {"a": 40.0, "b": 22.0, "angle": 25.0}),
    ("polygon", 58.2, 172.5, {"vertices": rectangle(58.2, 172.5, 36.0, 36.0, 15.0)}),
    ("polygon", 148.7, 180.3, {"vertices": regular_polygon(148.7, 180.3, 24.0, 6, 7.0)}),
    ("polygon", 205.1, 140.2, {"vertices": regular_polygon(205.1, 140.2, 13.0, 5, 90.0)}),
    ("polygon", 262.3, 190.6, {"vertices": rectangle(262.3, 190.6, 60.0, 26.0, -30.0)}),
]


def inside(kind, cx, cy, p, x, y):
    if kind == "circle":
        return (x - cx) ** 2 + (y - cy) ** 2 < p["r"] ** 2
    if kind == "ellipse":
        a = np.deg2rad(p["angle"])
        u = (x - cx) * np.cos(a) + (y - cy) * np.sin(a)
        v = -(x - cx) * np.sin(a) + (y - cy) * np.cos(a)
        return (u / p["a"]) ** 2 + (v / p["b"]) ** 2 < 1
    verts = p["vertices"]  # convex, counter-clockwise in (x, y): inside = left of every edge
    result = np.ones_like(x, dtype=bool)
    for (x0, y0), (x1, y1) in zip(verts, np.roll(verts, -1, axis=0)):
        result &= (x1 - x0) * (y - y0) - (y1 - y0) * (x - x0) > 0
    return result


def outline(kind, cx, cy, p, count=4000):
    """Dense points on the true outline (pixels)."""
    if kind == "circle":
        t = np.linspace(0, 2 * np.pi, count, endpoint=False)
        return np.column_stack([cx + p["r"] * np.cos(t), cy + p["r"] * np.sin(t)])
    if kind == "ellipse":
        t = np.linspace(0, 2 * np.pi, count * 10, endpoint=False)
        a = np.deg2rad(p["angle"])
        u, v = p["a"] * np.cos(t), p["b"] * np.sin(t)
        return np.column_stack([cx + u * np.cos(a) - v * np.sin(a), cy + u * np.sin(a) + v * np.cos(a)])
    verts = p["vertices"]
    pieces = [np.linspace(a, b, count // len(verts), endpoint=False) for a, b in zip(verts, np.roll(verts, -1, axis=0))]
    return np.vstack(pieces)


def coverage():
    ys, xs = np.mgrid[0:H * SUB, 0:W * SUB].astype(np.float64)
    xs = (xs + 0.5) / SUB - 0.5
    ys = (ys + 0.5) / SUB - 0.5
    mask = np.zeros(xs.shape, dtype=bool)
    for kind, cx, cy, p in SHAPES:
        mask |= inside(kind, cx, cy, p, xs, ys)
    return mask.reshape(H, SUB, W, SUB).mean(axis=(1, 3))


@pytest.fixture(scope="module")
def drawn():
    return coverage()


def picture(cov, *, bright, noise, gradient, seed=0):
    """Objects at 0.75, background at 0.25 (or the reverse), plus an additive ramp of
    ``gradient`` across the image, a 20 % light falloff from left to right and Gaussian noise."""
    rng = np.random.default_rng(seed)
    img = 0.25 + 0.5 * cov if bright else 0.75 - 0.5 * cov
    xs = np.arange(W)[None, :] / W
    ys = np.arange(H)[:, None] / H
    img = img + gradient * (0.6 * xs + 0.4 * ys)
    img = img * (1.0 - 0.2 * xs)
    img = img + rng.normal(0, noise, img.shape)
    return np.clip(img, 0, 1)


def segment_distance(points, polygon):
    """Distance from points to a closed polygon (point-to-segment, written out here)."""
    a = polygon
    d = np.roll(polygon, -1, axis=0) - a
    rel = points[:, None, :] - a[None]
    t = np.clip((rel * d[None]).sum(-1) / (d * d).sum(-1)[None], 0, 1)
    nearest = a[None] + t[..., None] * d[None]
    return np.sqrt(((points[:, None, :] - nearest) ** 2).sum(-1)).min(axis=1)


def area_centroid(poly):
    x, y = poly.T
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = cross.sum() / 2
    return np.array([((x + x1) * cross).sum(), ((y + y1) * cross).sum()]) / (6 * area)


def compare(recovered, to_world=lambda p: p):
    """Match each recovered boundary to the nearest drawn shape; return (hausdorff, mean, centre error)
    per shape, in the units of ``to_world`` (pixels by default)."""
    assert len(recovered) == len(SHAPES)
    results = []
    used = set()
    for kind, cx, cy, p in SHAPES:
        centre = to_world(np.array([[cx, cy]]))[0]
        k = min(range(len(recovered)), key=lambda i: np.linalg.norm(centre_of(recovered[i]) - centre))
        assert k not in used
        used.add(k)
        got = recovered[k]
        truth = to_world(outline(kind, cx, cy, p))
        to_truth = cKDTree(truth).query(got)[0]  # truth is dense (<= 0.03 px apart): nearest sample ~ distance
        back = segment_distance(truth[::8], got)
        results.append((kind, max(to_truth.max(), back.max()), to_truth.mean(),
                        np.linalg.norm(centre_of(got) - centre)))
    return results


def centre_of(boundary):
    """Area centroid of a boundary given in pixels (M, 2) or as a horizontal world loop (M, 3)."""
    if boundary.shape[1] == 2:
        return area_centroid(boundary)
    return np.append(area_centroid(boundary[:, :2]), boundary[0, 2])


CASES = [
    pytest.param(True, 0.03, 0.0, id="bright-noise"),
    pytest.param(False, 0.03, 0.0, id="dark-noise"),
    pytest.param(True, 0.04, 0.3, id="bright-noise-gradient"),
    pytest.param(False, 0.04, 0.3, id="dark-noise-gradient"),
]


@pytest.mark.parametrize("bright,noise,gradient", CASES)
def test_synthetic_shapes_recovered_within_bounds(drawn, bright, noise, gradient):
    img = picture(drawn, bright=bright, noise=noise, gradient=gradient).astype(np.float32)
    from sawyer_trace.paths.image import boundaries_from_grey

    found = boundaries_from_grey(img, SegmentationConfig())
    assert found.objects_bright == bright
    for kind, hausdorff, mean, centre in compare(list(found.outlines)):
        assert hausdorff <= 1.5, (kind, hausdorff)
        assert mean <= 0.5, (kind, mean)
        assert centre <= 0.5, (kind, centre)


def test_uneven_light_needs_and_gets_flattening(drawn):
    # a strong light gradient: objects on the dark side are darker than the background on the bright side
    ramp = 0.6 * np.arange(W)[None, :] / W + 0.4 * np.arange(H)[:, None] / H
    noise = np.random.default_rng(3).normal(0, 0.02, drawn.shape)
    img = (0.05 + 0.3 * drawn + 0.6 * ramp + noise).astype(np.float32)
    from sawyer_trace.paths.image import boundaries_from_grey

    plain = boundaries_from_grey(img, SegmentationConfig())
    assert len(plain.outlines) != len(SHAPES)  # global Otsu alone fails here ...
    flat = boundaries_from_grey(img, SegmentationConfig(flatten_radius=45))
    for kind, hausdorff, mean, centre in compare(list(flat.outlines)):  # ... the top-hat fixes it
        assert hausdorff <= 1.5, (kind, hausdorff)
        assert mean <= 0.5, (kind, mean)
        assert centre <= 0.5, (kind, centre)


def test_mapped_to_world_within_bounds_times_scale(drawn, tmp_path):
    img = picture(drawn, bright=False, noise=0.03, gradient=0.2)
    file = tmp_path / "shapes.png"
    cv2.imwrite(str(file), np.round(img * 255).astype(np.uint8))
    scale = 0.0015
    scenario = scenario_from_dict({"source": {"kind": "image", "image": str(file)},
                                   "mapping": {"origin": [0.4, 0.2, 0.08], "scale": scale}})
    path = build_task_path(scenario)

    def to_world(px):  # columns along -y, rows along -x, at the origin's height (the documented default axes)
        return np.column_stack([0.4 - scale * px[:, 1], 0.2 - scale * px[:, 0], np.full(len(px), 0.08)])

    boundaries = [np.asarray(b) for b in path.reference.boundaries]
    for kind, hausdorff, mean, centre in compare(boundaries, to_world):
        assert hausdorff <= 1.5 * scale, (kind, hausdorff)
        assert mean <= 0.5 * scale, (kind, mean)
        assert centre <= 0.5 * scale, (kind, centre)
    assert path.n_segments == len(SHAPES)


def _load_coin_script():
    spec = importlib.util.spec_from_file_location("make_coins_image", REPO / "scripts" / "make_coins_image.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_demo_coins_image_gives_ten_boundaries():
    coins = _load_coin_script().coin_layout()
    found = find_boundaries(REPO / "assets" / "images" / "coins.png")
    assert len(found.outlines) == 10 == len(coins)
    for cx, cy, r in coins:  # each drawn coin is found: centre and radius as drawn, within a pixel
        got = min(found.outlines, key=lambda o: np.linalg.norm(area_centroid(o) - [cx, cy]))
        assert np.linalg.norm(area_centroid(got) - [cx, cy]) < 1.0
        assert abs(np.hypot(*(got - [cx, cy]).T).mean() - r) < 1.0


def test_the_committed_coins_image_is_what_the_script_draws():
    drawn = _load_coin_script().render()
    stored = cv2.imread(str(REPO / "assets" / "images" / "coins.png"), cv2.IMREAD_UNCHANGED)
    assert stored.shape == drawn.shape == (246, 300, 3)
    # the same picture (up to rounding that SIMD paths of OpenCV's resize/blur may differ in)
    assert np.abs(stored.astype(int) - drawn.astype(int)).max() <= 2


def test_format_is_read_by_content_not_extension(tmp_path):
    colour = cv2.imread(str(REPO / "assets" / "images" / "coins.png"), cv2.IMREAD_COLOR)
    jpeg_named_png = tmp_path / "photo.png"
    jpeg_named_png.write_bytes(cv2.imencode(".jpg", colour, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes())
    tiff16 = tmp_path / "deep.tif"
    grey16 = (cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY).astype(np.uint16) * 257)
    cv2.imwrite(str(tiff16), grey16)
    expected = cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY).astype(np.float32) / 255
    assert np.abs(read_grey(tiff16) - expected).max() < 1e-6
    assert np.abs(read_grey(jpeg_named_png) - expected).mean() < 0.02
    for file in (jpeg_named_png, tiff16):
        assert len(find_boundaries(file).outlines) == 10


def test_holes_are_traced_only_when_asked(tmp_path):
    ys, xs = np.mgrid[0:120, 0:120]
    ring = ((xs - 60) ** 2 + (ys - 60) ** 2 < 40 ** 2) & ((xs - 60) ** 2 + (ys - 60) ** 2 > 15 ** 2)
    img = np.where(ring, 0.8, 0.2).astype(np.float32)
    from sawyer_trace.paths.image import boundaries_from_grey

    assert len(boundaries_from_grey(img, SegmentationConfig()).outlines) == 1
    both = boundaries_from_grey(img, SegmentationConfig(fill_holes=False))
    assert sorted(both.holes) == [False, True]
    radii = sorted(np.hypot(*(o - 60).T).mean() for o in both.outlines)
    assert abs(radii[0] - 15) < 1.0 and abs(radii[1] - 40) < 1.0


def test_nothing_to_trace_is_a_user_error():
    from sawyer_trace.paths.image import boundaries_from_grey

    with pytest.raises(UserError, match="uniform"):
        boundaries_from_grey(np.full((50, 60), 0.4, np.float32), SegmentationConfig())
    specks = np.full((80, 80), 0.2, np.float32)
    specks[40:43, 40:43] = 0.9  # 9 px^2, below the default minimum area
    with pytest.raises(UserError, match="no object found"):
        boundaries_from_grey(specks, SegmentationConfig(open_radius=0))


# ----------------------------------------------------------------------------- bad files via the CLI


def _bad_files(tmp: Path) -> dict[str, Path]:
    files = {}
    files["empty"] = tmp / "empty.png"
    files["empty"].write_bytes(b"")
    files["text"] = tmp / "notes.png"
    files["text"].write_text("this is not a picture\n")
    png = (REPO / "assets" / "images" / "coins.png").read_bytes()
    files["truncated"] = tmp / "cut.png"
    files["truncated"].write_bytes(png[: len(png) // 3])
    files["missing"] = tmp / "nowhere.png"
    files["folder"] = tmp / "folder.png"
    files["folder"].mkdir()
    files["uniform"] = tmp / "grey.png"
    cv2.imwrite(str(files["uniform"]), np.full((40, 50), 128, np.uint8))
    return files


def test_bad_images_give_one_line_and_exit_2(tmp_path):
    for name, file in _bad_files(tmp_path).items():
        out = tmp_path / f"{name}.csv"
        result = run_cli("waypoints", "coins", "-o", str(out), "--set", f"source.image={file}", timeout=120)
        assert result.returncode == 2, (name, result.stderr)
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1, (name, result.stderr)
        assert lines[0].startswith("sawyer-trace: error: ") and str(file) in lines[0], (name, lines[0])
        assert "Traceback" not in result.stderr
        assert not out.exists(), name
