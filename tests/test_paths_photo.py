"""Segmentation of photo-like coin pictures: the count exact, every area within 3 %, and a warning
for an implausible boundary.

The pictures are made here, seeded: ten coins (radius 28-45 px) on a dark table, each with a
bright rim (4 px, lit from the upper left: from 5 to 80 grey levels above the face) round a
textured face. Every other coin is dim: its face mean lies within 5 grey levels of the image's
Otsu threshold (the fixture checks it on the finished picture). A 40-level light gradient runs
across the whole picture, objects included; then optics blur (0.7 px), Gaussian noise
(sigma = 3 levels) and JPEG at quality 60. The true area of a coin is pi r^2 (the picture is drawn
by area coverage on a 4 x 4 sub-pixel grid), independent of the code under test.

The plain pipeline (Otsu, no hysteresis) splits the dim coins whose shaded rim dips under the
threshold (an inner fragment and specks, or a boundary cut short): the test shows it does on these
pictures, so that they test the robust default and not an easy case.
"""

from __future__ import annotations

import functools
import re

import cv2
import numpy as np
import pytest

from sawyer_trace import cli
from sawyer_trace.paths.image import boundaries_from_grey, implausible, polygon_solidity
from sawyer_trace.scenario import SegmentationConfig

W, H, SUB = 560, 420, 4
RIM = 4.0  # px
GRADIENT = 40.0  # grey levels, left to right
FACE_OFFSETS = (-4.0, -1.0, 2.0, 5.0, 3.0)  # dim faces: mean minus the Otsu threshold (grey levels)
SEEDS = (0, 1, 2)


def layout(rng: np.random.Generator, count: int = 10, radii=(28.0, 45.0), gap: float = 14.0):
    coins = []
    while len(coins) < count:
        r = rng.uniform(*radii)
        x, y = rng.uniform(r + gap, W - 1 - r - gap), rng.uniform(r + gap, H - 1 - r - gap)
        if all(np.hypot(x - a, y - b) > r + c + gap for a, b, c in coins):
            coins.append((float(x), float(y), float(r)))
    return coins


@functools.lru_cache(maxsize=4)
def _scene(seed: int):
    """What does not depend on the threshold: the layout, the sub-pixel grid, the face texture
    (smoothed noise, unit deviation) and the sensor noise (sigma = 3 levels)."""
    rng = np.random.default_rng(seed)
    coins = layout(rng)
    yy, xx = np.mgrid[0:H * SUB, 0:W * SUB].astype(np.float32)
    xx, yy = (xx + 0.5) / SUB - 0.5, (yy + 0.5) / SUB - 0.5  # pixel centres at integers
    texture = cv2.GaussianBlur(rng.normal(0, 1, (H, W)).astype(np.float32), (0, 0), 3.0)
    texture = cv2.resize(texture / texture.std(), (W * SUB, H * SUB), interpolation=cv2.INTER_LINEAR)
    return coins, xx, yy, texture, rng.normal(0, 3.0, (H, W))


def render(seed: int, threshold: float, cut: int | None = None):
    """The picture (uint8 grey, JPEG-decoded), its coins ``(x, y, r)`` and face means; ``cut``: the
    index of a coin split by a 6 px gap of table centred on a chord 0.6 r from its centre."""
    coins, xx, yy, texture, noise = _scene(seed)
    light = GRADIENT * xx / (W - 1)
    image = 35.0 + light
    faces = []
    for i, (cx, cy, r) in enumerate(coins):
        face = threshold + FACE_OFFSETS[(i // 2) % len(FACE_OFFSETS)] if i % 2 == 0 else threshold + 45.0
        faces.append(face)
        box = (slice(max(0, int((cy - r - 2) * SUB)), int((cy + r + 3) * SUB)),
               slice(max(0, int((cx - r - 2) * SUB)), int((cx + r + 3) * SUB)))
        x, y = xx[box], yy[box]
        d = np.hypot(x - cx, y - cy)
        tilt = light[box] - GRADIENT * cx / (W - 1)  # the light gradient over the coin, zero at its centre
        rim = face + 5.0 + 37.5 * (1.0 + np.cos(np.arctan2(y - cy, x - cx) - 2.3)) + tilt
        relief = texture[box] - texture[box][d < r - RIM].mean()  # zero mean over the face
        value = np.where(d < r - RIM, face + tilt + 8.0 * relief, rim)
        if cut == i:
            value = np.where(np.abs((x - cx) - 0.6 * r) < 3.0, image[box], value)
        image[box] = np.where(d < r, value, image[box])
    image = cv2.resize(image, (W, H), interpolation=cv2.INTER_AREA)
    image = cv2.GaussianBlur(image, (0, 0), 0.7) + noise
    ok, jpeg = cv2.imencode(".jpg", np.clip(np.round(image), 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 60])
    assert ok
    return cv2.imdecode(jpeg, cv2.IMREAD_GRAYSCALE), coins, faces, jpeg.tobytes()


def otsu_threshold(picture: np.ndarray) -> float:
    """Otsu's threshold (grey levels) of the picture smoothed by 1 px, as the segmentation sees it."""
    smooth = cv2.GaussianBlur(picture.astype(np.float32), (0, 0), 1.0)
    lo, hi = float(smooth.min()), float(smooth.max())
    level, _ = cv2.threshold(np.round((smooth - lo) * 255 / (hi - lo)).astype(np.uint8), 0, 1,
                             cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return lo + (level + 0.5) * (hi - lo) / 255


def photo(seed: int, cut: int | None = None):
    """``render`` with the dim faces placed relative to the picture's own Otsu threshold (iterated:
    the threshold depends on the faces)."""
    threshold = 100.0
    for _ in range(8):
        picture, coins, faces, jpeg = render(seed, threshold, cut)
        measured = otsu_threshold(picture)
        if abs(measured - threshold) < 0.5:
            break
        threshold = measured
    return picture, coins, faces, jpeg, measured


@pytest.fixture(scope="module")
def photos():
    return {seed: photo(seed) for seed in SEEDS}


def polygon_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def enclosing(outlines, x: float, y: float) -> list[np.ndarray]:
    return [o for o in outlines if cv2.pointPolygonTest(o.astype(np.float32).reshape(-1, 1, 2), (x, y), False) > 0]


def area_errors(outlines, coins) -> list[float]:
    """Per coin: the relative area error of the one boundary around its centre (inf if not one)."""
    errors = []
    for x, y, r in coins:
        around = enclosing(outlines, x, y)
        errors.append(polygon_area(around[0]) / (np.pi * r * r) - 1.0 if len(around) == 1 else np.inf)
    return errors


def test_the_pictures_are_what_they_claim(photos):
    for picture, coins, _faces, _, threshold in photos.values():
        yy, xx = np.mgrid[0:H, 0:W]
        for i, (x, y, r) in enumerate(coins):
            if i % 2:
                continue
            face = picture[np.hypot(xx - x, yy - y) < r - RIM - 2]
            assert abs(float(face.mean()) - threshold) <= 5.0 + 1.0  # the JPEG moves a mean by < 1 level
        table = picture[:, :8].mean(), picture[:, -8:].mean()
        assert 30 < table[1] - table[0] < 50  # the light gradient


def test_plain_otsu_fails_on_these_pictures(photos):
    failures = 0
    for picture, coins, *_ in photos.values():
        found = boundaries_from_grey(picture.astype(np.float32) / 255, SegmentationConfig(hysteresis="off"))
        failures += len(found.outlines) != len(coins) or max(np.abs(area_errors(found.outlines, coins))) > 0.03
    assert failures == len(photos)


@pytest.mark.parametrize("seed", SEEDS)
def test_every_coin_is_one_boundary_with_its_true_area(photos, seed):
    picture, coins, *_ = photos[seed]
    found = boundaries_from_grey(picture.astype(np.float32) / 255, SegmentationConfig())
    assert len(found.outlines) == len(coins)
    errors = np.abs(area_errors(found.outlines, coins))
    assert errors.max() < 0.03, errors


def test_solidity_and_area_flags():
    u_shape = np.array([[0, 0], [3, 0], [3, 3], [2, 3], [2, 1], [1, 1], [1, 3], [0, 3]], dtype=float)
    area, solidity = polygon_solidity(u_shape)
    assert area == pytest.approx(7.0) and solidity == pytest.approx(7.0 / 9.0)
    flags = implausible([100.0, 110.0, 90.0, 20.0, 105.0], [0.95, 0.97, 7 / 9, 0.99, 0.9])
    assert flags.tolist() == [False, False, True, True, False]  # 20 < 100 / 4; 7/9 < 0.8


@pytest.fixture(scope="module")
def split_photo(tmp_path_factory):
    cut = 3  # a bright coin, cut by a gap of table into a cap (~14 % of it) and the rest
    picture, coins, _, jpeg, _ = photo(SEEDS[0], cut=cut)
    path = tmp_path_factory.mktemp("photo") / "split.jpg"
    path.write_bytes(jpeg)
    x, y, r = coins[cut]
    t = np.arccos((0.6 * r + 3.0) / r)  # the cap lies beyond the gap
    cap_area = r * r * (t - np.sin(t) * np.cos(t))
    cap_x = x + 2 * (r * np.sin(t)) ** 3 / (3 * cap_area)  # centroid of a circular segment
    return path, (cap_x, y), coins


def _warnings(text: str) -> list[str]:
    return [line for line in text.splitlines() if "warning" in line]


def test_waypoints_warns_once_naming_the_split_off_piece(split_photo, tmp_path, capsys):
    path, (cap_x, cap_y), coins = split_photo
    code = cli.main(["waypoints", "coins", "--set", f"source.image={path}", "--set", "mapping.scale=0.0005",
                     "-o", str(tmp_path / "w.csv")])
    err = capsys.readouterr().err
    assert code == 0, err
    warnings = _warnings(err)
    assert len(warnings) == 1 and str(path) in warnings[0], err
    named = re.search(r"boundary \d+ of (\d+) near column (\d+), row (\d+) \(area", warnings[0])
    assert named, warnings[0]
    assert int(named[1]) == len(coins) + 1  # the cut coin is two boundaries
    assert abs(int(named[2]) - cap_x) <= 2 and abs(int(named[3]) - cap_y) <= 2, (warnings[0], cap_x, cap_y)
    assert "under a quarter of the median" in warnings[0]
    assert warnings[0].count("boundary ") == 1


def test_a_clean_photo_gives_no_warning(photos, tmp_path, capsys):
    path = tmp_path / "clean.jpg"
    path.write_bytes(photos[SEEDS[0]][3])
    code = cli.main(["waypoints", "coins", "--set", f"source.image={path}", "--set", "mapping.scale=0.0005",
                     "-o", str(tmp_path / "w.csv")])
    err = capsys.readouterr().err
    assert code == 0 and _warnings(err) == [], err


def test_run_warns_too_and_a_run_longer_than_max_time_is_bad_input(split_photo, tmp_path, capsys):
    path, _, _ = split_photo
    code = cli.main(["run", "coins", "--quiet", "--out", str(tmp_path / "run"), "--set", f"source.image={path}",
                     "--set", "mapping.scale=0.0005", "--set", "sim.max_time=1"])
    lines = capsys.readouterr().err.splitlines()
    assert code == 2, lines
    assert len(lines) == 2 and "warning" in lines[0] and "under a quarter of the median" in lines[0], lines
    assert "sim.max_time" in lines[1] and "planned run takes" in lines[1], lines
    assert not (tmp_path / "run").exists(), "nothing is written for bad input"
