"""Object boundaries in an image (OpenCV), in pixel coordinates with sub-pixel accuracy.

Pipeline (every step configured by :class:`~sawyer_trace.scenario.SegmentationConfig`):

1. **Read** any image OpenCV decodes (PNG, JPEG, TIFF, BMP, ...; grey, colour, 8 or 16
   bit, with or without alpha). The file's bytes are decoded by content, so an
   extension that lies about the format does not matter. Grey levels are scaled to [0, 1].
2. **Smooth** with a Gaussian of ``blur_sigma`` pixels.
3. **Polarity**: objects brighter or darker than the background. ``auto`` thresholds
   once (Otsu) and calls background the class that covers most of the image border.
   The image is then negated if needed, so that objects are bright from here on.
4. **Flatten** uneven light (optional): white top-hat, ``F - open(F, disk(flatten_radius))``,
   which subtracts the local background estimated by a grey opening.
5. **Threshold** with Otsu's method, **fill holes** (``fill_holes``; before the opening, so that a
   dim face inside a thin bright rim stays one object), then **open** (removes specks) and
   **close** (fills small gaps) with discs of ``open_radius`` / ``close_radius`` pixels.
6. **Hysteresis** (``hysteresis``): the Otsu objects are grown into every connected pixel more than
   five noise deviations above the local background (its level and noise measured on pixels well
   outside the objects, so a light gradient does not matter), less a 2 px band at the edge, and
   joined with the Otsu objects. A dim object part (a face barely above the threshold, the shaded
   side of a rim) then stays with the object it touches instead of splitting it into a fragment and
   specks. ``auto`` uses the joined objects only when the Otsu objects look wrong: one is implausible
   (solidity < 0.8 or an area under a quarter of the median), two lie in one joined object, or one
   covers less than 98 % of its joined object; pictures with clean, well-lit objects (the demo coins,
   where every Otsu object covers all of its joined object) keep the plain Otsu objects.
7. **Boundaries**: outer contours of the objects (holes filled), or also the holes'
   contours (``fill_holes = false``); those enclosing less than ``min_area`` px² are dropped.
8. **Sub-pixel refinement** (``subpixel``): each contour pixel moves along the boundary
   normal to where the smoothed image crosses the level half-way between the local
   object mean and the local background mean (Gaussian-weighted means over pixels at
   least two pixels inside each class). For a blurred step edge that half-way crossing
   is the edge itself, independent of contrast, polarity and a smooth lighting gradient.
   Where the object is much brighter right at its edge than on average (a bright rim round a
   dim face: ``(rim - object mean) / (object mean - background)`` over 0.2, fully from 0.4) the level
   moves to half-way between the rim (read from the image smoothed by 0.5 px) and the background.

:func:`implausible_boundaries` names the boundaries whose area is under a quarter of the median, and,
in a picture of round objects (at least :data:`MIN_ROUND_OBJECTS` outer boundaries whose median solidity
is at least :data:`ROUND_SOLIDITY`, as coins), those whose solidity is under 0.8; the path builder prints
them as one warning line. A letter, a logo or a signature (one boundary, or boundaries that are not round)
gets no solidity warning: a low solidity means nothing there.

Coordinates: ``(x, y) = (column, row)`` with pixel centres at integer values; pixel
``(0, 0)`` is the top-left one.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

from sawyer_trace.errors import UserError, read_input
from sawyer_trace.scenario import SegmentationConfig

_LEVEL_WINDOW_SIGMA = 6.0  # px: Gaussian window of the local object/background means
_PURE_MARGIN = 2  # px: class pixels this deep inside their class enter the local means
_PROFILE = np.arange(-2.0, 3.0001, 0.125)  # px: offsets sampled along each boundary normal
_TANGENT_REACH = 2  # contour neighbours on each side used for the tangent
_BACKGROUND_SIGMA = 12.0  # px: Gaussian window of the local background level (hysteresis)
_HYSTERESIS_NOISE = 5.0  # the grown objects take pixels this many noise deviations above the background
_RIM_REACH = 3.0  # px: how far inside the edge a bright rim is looked for
_RIM_SIGMA = 0.5  # px: the smoothing of the image a rim's level is read from (at most blur_sigma)
_RIM_ONSET = 0.2  # rim strength (peak - object mean) / (object mean - background) where the level starts to move
_EDGE_BAND = 2  # px taken off the grown objects before they join the Otsu objects
_MIN_COVER = 0.98  # an Otsu object covering less of its joined object than this calls for hysteresis
#: A boundary is implausible with a solidity (area / convex hull area) under this ...
MIN_SOLIDITY = 0.8
#: ... or an area under this fraction of the median boundary area.
MIN_AREA_OF_MEDIAN = 0.25
#: The warning judges solidity only in a picture of round objects: at least this many outer boundaries ...
MIN_ROUND_OBJECTS = 3
#: ... whose median solidity is at least this (a disc's is 1, a letter F's about 0.6).
ROUND_SOLIDITY = 0.9


@dataclass(frozen=True, eq=False)
class ImageBoundaries:
    """Closed boundaries found in an image.

    ``outlines[i]`` is ``(M_i, 2)`` float pixel coordinates ``(column, row)`` of a closed
    polygon (last point not repeated); ``holes[i]`` is true for the boundary of a hole;
    ``shape`` is the image's ``(rows, columns)``; ``objects_bright`` the polarity used.
    """

    outlines: tuple[np.ndarray, ...]
    holes: tuple[bool, ...]
    shape: tuple[int, int]
    objects_bright: bool


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Collect what C libraries (libpng, libjpeg, libtiff) print on file descriptor 2 while
    decoding, so a bad file gives one clean line instead of their raw messages."""
    messages: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield messages
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read().decode("utf-8", "replace")
            messages.extend(" ".join(line.split()) for line in text.splitlines() if line.strip())


def read_grey(path: str | Path) -> np.ndarray:
    """Read an image file as a float32 grey image in [0, 1] (colour averaged by OpenCV's
    luminance weights, alpha ignored). Bad files raise :class:`UserError`."""
    path = Path(path)
    raw = np.frombuffer(read_input(path, "image", field="source.image", text=False), dtype=np.uint8)
    if raw.size == 0:
        raise UserError("image file is empty (0 bytes)", file=path, field="source.image")
    with _captured_stderr() as messages:
        image = cv2.imdecode(raw, cv2.IMREAD_GRAYSCALE | cv2.IMREAD_ANYDEPTH)
    if image is None or image.size == 0:
        detail = f" ({messages[0]})" if messages else ""
        raise UserError(f"not an image OpenCV can decode (PNG, JPEG, TIFF, BMP, ...){detail}",
                        file=path, field="source.image")
    if image.dtype == np.uint8:
        return image.astype(np.float32) / 255.0
    if image.dtype == np.uint16:
        return image.astype(np.float32) / 65535.0
    image = image.astype(np.float32)  # float TIFF and the like: scale its own range
    lo, hi = float(np.nanmin(image)), float(np.nanmax(image))
    return (image - lo) / (hi - lo) if hi > lo else np.zeros_like(image)


def _disc(radius: float) -> np.ndarray:
    size = 2 * int(round(radius)) + 1
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))


def _otsu(image: np.ndarray) -> np.ndarray:
    """Otsu threshold of a float image (scaled to 8 bit for the histogram): the object mask."""
    lo, hi = float(image.min()), float(image.max())
    scaled = np.round((image - lo) * (255.0 / (hi - lo))).astype(np.uint8)
    _, mask = cv2.threshold(scaled, 0, 1, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return mask


def _objects_bright(smooth: np.ndarray, polarity: str) -> bool:
    if polarity != "auto":
        return polarity == "bright"
    mask = _otsu(smooth)
    border = np.concatenate([mask[0], mask[-1], mask[1:-1, 0], mask[1:-1, -1]])
    return float(border.mean()) < 0.5  # most of the border dark -> background dark -> objects bright


def _otsu_level(image: np.ndarray) -> float:
    """Otsu's threshold of a float image, in the image's own units (see :func:`_otsu`)."""
    lo, hi = float(image.min()), float(image.max())
    scaled = np.round((image - lo) * (255.0 / (hi - lo))).astype(np.uint8)
    level, _ = cv2.threshold(scaled, 0, 1, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return lo + (float(level) + 0.5) * (hi - lo) / 255.0


def _fill(mask: np.ndarray) -> np.ndarray:
    return ndimage.binary_fill_holes(mask).astype(np.uint8)


def _morphology(mask: np.ndarray, config: SegmentationConfig) -> np.ndarray:
    if config.fill_holes:  # before the opening: a dim face inside a thin bright rim stays one object
        mask = _fill(mask)
    if config.open_radius > 0:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _disc(config.open_radius))
    if config.close_radius > 0:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _disc(config.close_radius))
    return mask


def _background(work: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, float]:
    """Local background level (Gaussian-weighted mean of pixels well outside the objects) and the
    background's noise (robust standard deviation about that level)."""
    outside = cv2.erode(1 - mask, _disc(_PURE_MARGIN + 1), borderType=cv2.BORDER_REPLICATE).astype(np.float32)
    if outside.sum() < 16:
        outside = (1 - mask).astype(np.float32)
    if outside.sum() == 0:
        return np.full_like(work, float(work.min())), 0.0
    total = cv2.GaussianBlur(outside, (0, 0), _BACKGROUND_SIGMA)
    value = cv2.GaussianBlur(work * outside, (0, 0), _BACKGROUND_SIGMA)
    fallback = float((work * outside).sum() / outside.sum())
    level = np.where(total > 1e-3, value / np.maximum(total, 1e-12), fallback).astype(np.float32)
    residual = (work - level)[outside > 0]
    noise = 1.4826 * float(np.median(np.abs(residual - np.median(residual))))
    return level, noise


def _hysteresis(work: np.ndarray, seeds: np.ndarray, threshold: float) -> np.ndarray:
    """Objects grown from the Otsu objects (``seeds``) into every connected pixel clearly above the
    local background: a dim part of an object (a face barely above the threshold, the shaded side
    of a rim) joins the object it touches instead of splitting it."""
    background, noise = _background(work, seeds)
    low = np.minimum(background + _HYSTERESIS_NOISE * max(noise, 1.0 / 255.0), threshold)
    count, labels = cv2.connectedComponents((work > low).astype(np.uint8), connectivity=8)
    keep = np.zeros(count, dtype=bool)
    keep[np.unique(labels[seeds > 0])] = True
    keep[0] = False
    return keep[labels].astype(np.uint8)


def _grown_objects(work: np.ndarray, seeds: np.ndarray, config: SegmentationConfig
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The Otsu objects joined by the inside of their grown objects: the grown objects less their
    outer :data:`_EDGE_BAND` px (the blurred edge the low threshold takes in), so that the contour
    still starts within a pixel of the edge for the sub-pixel refinement; and the grown objects
    themselves (both after the morphology of step 5)."""
    grown = _hysteresis(work, seeds, _otsu_level(work))
    filled = _fill(grown) if config.fill_holes else grown  # a textured face dipping to the background stays whole
    inner = cv2.erode(filled, _disc(_EDGE_BAND), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return _morphology(np.maximum(seeds, inner), config), _morphology(grown, config)


def _components(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(areas, solidities)`` of the outer contours of ``mask`` (pixel polygons)."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    areas = np.array([abs(cv2.contourArea(c)) for c in contours], dtype=float)
    hulls = np.array([abs(cv2.contourArea(cv2.convexHull(c))) for c in contours], dtype=float)
    return areas, np.divide(areas, hulls, out=np.ones_like(areas), where=hulls > 0)


def implausible(areas: np.ndarray, solidities: np.ndarray, min_area: float = 0.0) -> np.ndarray:
    """Which objects look wrong: solidity under :data:`MIN_SOLIDITY` or an area under
    :data:`MIN_AREA_OF_MEDIAN` of the median area (objects of at least ``min_area``)."""
    areas, solidities = np.asarray(areas, dtype=float), np.asarray(solidities, dtype=float)
    counted = areas >= max(min_area, 1.0)
    if not counted.any():
        return np.zeros(len(areas), dtype=bool)
    median = float(np.median(areas[counted]))
    return counted & ((solidities < MIN_SOLIDITY) | (areas < MIN_AREA_OF_MEDIAN * median))


def _needs_hysteresis(plain: np.ndarray, grown: np.ndarray, min_area: float) -> bool:
    """The Otsu objects are not to be trusted: one looks implausible, two of them belong to one joined
    object (``grown``: see :func:`_grown_objects`), or one covers less than :data:`_MIN_COVER` of it
    (on a clean picture, the demo coins, every Otsu object covers all of its joined object)."""
    areas, solidities = _components(plain)
    if implausible(areas, solidities, min_area).any():
        return True
    count, labels = cv2.connectedComponents(grown, connectivity=8)
    _, plain_labels = cv2.connectedComponents(plain, connectivity=8)
    inside = np.bincount(labels[plain > 0], minlength=count)[1:]
    total = np.bincount(labels.ravel(), minlength=count)[1:]
    pairs = np.unique(np.stack([labels[plain > 0], plain_labels[plain > 0]]), axis=1)  # (grown, plain) objects
    parts = np.bincount(pairs[0], minlength=count)[1:]
    big = total >= max(min_area, 1.0)
    return bool(np.any(big & ((parts > 1) | (inside < _MIN_COVER * total))))


def _work_image(grey: np.ndarray, sigma: float, bright: bool, config: SegmentationConfig,
                smooth: np.ndarray | None = None) -> np.ndarray:
    """Steps 2-4: ``grey`` smoothed with ``sigma``, objects made bright, light flattened."""
    if smooth is None:
        smooth = cv2.GaussianBlur(grey, (0, 0), sigma) if sigma > 0 else grey.copy()
    work = smooth if bright else (1.0 - smooth)
    if config.flatten_radius > 0:
        work = cv2.morphologyEx(work, cv2.MORPH_TOPHAT, _disc(config.flatten_radius))
    return work


def segment(grey: np.ndarray, config: SegmentationConfig,
            file: str | Path = "<image>") -> tuple[np.ndarray, np.ndarray, bool]:
    """Steps 2-6: ``(mask, F, objects_bright)`` with ``mask`` uint8 {0, 1} of the objects and
    ``F`` the smoothed (and flattened) image in which objects are bright."""
    if float(grey.max() - grey.min()) < 1.0 / 255.0:
        raise UserError("nothing to trace: the image is uniform (no contrast)", file=file, field="source.image")
    smooth = cv2.GaussianBlur(grey, (0, 0), config.blur_sigma) if config.blur_sigma > 0 else grey.copy()
    bright = _objects_bright(smooth, config.polarity)
    work = _work_image(grey, config.blur_sigma, bright, config, smooth)
    if float(work.max() - work.min()) < 1.0 / 255.0:
        raise UserError("nothing to trace: no contrast left after flattening", file=file, field="source.segmentation")
    seeds = _otsu(work)
    mask = _morphology(seeds, config)
    if config.hysteresis != "off":
        joined, _ = _grown_objects(work, seeds, config)
        if config.hysteresis == "on" or _needs_hysteresis(mask, joined, config.min_area):
            mask = joined
    return mask, work.astype(np.float32), bright


def _local_means(work: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The local object mean and the local background mean (the level is half-way between them)."""
    kernel = _disc(_PURE_MARGIN)
    inside = cv2.erode(mask, kernel, borderType=cv2.BORDER_REPLICATE).astype(np.float32)
    outside = cv2.erode(1 - mask, kernel, borderType=cv2.BORDER_REPLICATE).astype(np.float32)
    if inside.sum() == 0:
        inside = mask.astype(np.float32)
    if outside.sum() == 0:
        outside = (1 - mask).astype(np.float32)

    def local_mean(weight: np.ndarray) -> np.ndarray:
        total = cv2.GaussianBlur(weight, (0, 0), _LEVEL_WINDOW_SIGMA)
        value = cv2.GaussianBlur(work * weight, (0, 0), _LEVEL_WINDOW_SIGMA)
        fallback = float((work * weight).sum() / weight.sum())
        return np.where(total > 1e-3, value / np.maximum(total, 1e-12), fallback)

    return local_mean(inside), local_mean(outside)


def _sample_profiles(excess: np.ndarray, contour: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """``excess`` at ``contour + d * normal`` for every offset ``d`` in ``_PROFILE`` (bilinear)."""
    coords = (contour[:, None, :] + _PROFILE[None, :, None] * normal[:, None, :]).reshape(-1, 2)
    values = ndimage.map_coordinates(excess, [coords[:, 1], coords[:, 0]], order=1, mode="nearest")
    return values.reshape(len(contour), len(_PROFILE))


def _refine(contour: np.ndarray, excess: np.ndarray,
            rim: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Move each contour pixel along its normal to the zero crossing of ``excess`` (image minus
    level: positive on the object side) nearest half a pixel outwards, linearly interpolated.

    ``rim`` = ``(work, sharp, object mean, background mean)``, ``sharp`` the image smoothed less: where
    the object is much brighter right at its edge than on average (a bright rim around a dim face), the
    level there moves towards half-way between that rim and the background (see :data:`_RIM_ONSET` and
    :func:`_rim_shift`)."""
    k = _TANGENT_REACH
    tangent = np.roll(contour, -k, axis=0) - np.roll(contour, k, axis=0)
    normal = np.column_stack([tangent[:, 1], -tangent[:, 0]])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
    values = _sample_profiles(excess, contour, normal)
    inward = values[:, 0] < values[:, -1]  # the normal should point from object (high) to background (low)
    if inward.any():
        normal[inward] *= -1.0
        values[inward] = _sample_profiles(excess, contour[inward], normal[inward])
    if rim is not None:
        values -= _rim_shift(contour, normal, *rim)[:, None]
    crossing = (values[:, :-1] > 0) & (values[:, 1:] <= 0)
    mids = 0.5 * (_PROFILE[:-1] + _PROFILE[1:])
    score = np.where(crossing, np.abs(mids - 0.5)[None, :], np.inf)
    j = np.argmin(score, axis=1)
    rows = np.nonzero(crossing.any(axis=1) & (length[:, 0] > 0))[0]
    refined = contour.copy()
    jj = j[rows]
    v0, v1 = values[rows, jj], values[rows, jj + 1]
    d = _PROFILE[jj] + (_PROFILE[jj + 1] - _PROFILE[jj]) * v0 / (v0 - v1)
    refined[rows] = contour[rows] + d[:, None] * normal[rows]
    return refined


def _rim_shift(contour: np.ndarray, normal: np.ndarray, work: np.ndarray, sharp: np.ndarray, obj: np.ndarray,
               background: np.ndarray) -> np.ndarray:
    """How much to raise the level at each contour point for a bright rim: the rim's strength is
    ``(peak - object mean) / (object mean - background)``, ``peak`` the brightest value of ``work``
    up to :data:`_RIM_REACH` px inside; from :data:`_RIM_ONSET` to twice that the level moves from
    half-way object/background to half-way rim/background (zero below the onset), the rim's level
    taken from ``sharp``, the image smoothed less (a narrow rim loses height in the blur)."""
    offsets = np.linspace(-_RIM_REACH, 0.0, int(_RIM_REACH * 4) + 1)
    coords = (contour[:, None, :] + offsets[None, :, None] * normal[:, None, :]).reshape(-1, 2)

    def highest(image: np.ndarray) -> np.ndarray:
        values = ndimage.map_coordinates(image, [coords[:, 1], coords[:, 0]], order=1, mode="nearest")
        return values.reshape(len(contour), len(offsets)).max(axis=1)

    peak = highest(work)
    at = [contour[:, 1], contour[:, 0]]
    o = ndimage.map_coordinates(obj, at, order=1, mode="nearest")
    b = ndimage.map_coordinates(background, at, order=1, mode="nearest")
    contrast = np.maximum(o - b, 1e-6)
    strength = (peak - o) / contrast
    weight = np.clip((strength - _RIM_ONSET) / _RIM_ONSET, 0.0, 1.0)
    shift = np.zeros(len(contour))
    rows = np.nonzero(weight > 0)[0]
    if len(rows):
        coords = coords.reshape(len(contour), len(offsets), 2)[rows].reshape(-1, 2)
        contour = contour[rows]
        rim = np.maximum(highest(sharp), peak[rows])
        shift[rows] = weight[rows] * np.maximum(0.5 * (rim - o[rows]), 0.0)  # (rim + b) / 2 - (o + b) / 2
    return shift


def find_boundaries(path: str | Path, config: SegmentationConfig | None = None) -> ImageBoundaries:
    """Steps 1-8 for an image file: its closed object boundaries in pixel coordinates."""
    config = config or SegmentationConfig()
    grey = read_grey(path)
    return boundaries_from_grey(grey, config, file=path)


def boundaries_from_grey(grey: np.ndarray, config: SegmentationConfig, file: str | Path = "<image>") -> ImageBoundaries:
    """Steps 2-8 for a float grey image in [0, 1]."""
    mask, work, bright = segment(grey, config, file)
    mode = cv2.RETR_EXTERNAL if config.fill_holes else cv2.RETR_CCOMP
    contours, hierarchy = cv2.findContours(mask, mode, cv2.CHAIN_APPROX_NONE)
    rim = None
    if config.subpixel:
        obj, background = _local_means(work, mask)
        excess = work - 0.5 * (obj + background)
        rim = (work, _work_image(grey, min(config.blur_sigma, _RIM_SIGMA), bright, config), obj, background)
    else:
        excess = None
    outlines, holes, small = [], [], 0
    for index, contour in enumerate(contours):
        area = abs(cv2.contourArea(contour))
        if area < max(config.min_area, 1.0) or len(contour) < 3:
            small += 1
            continue
        points = contour[:, 0, :].astype(float)
        if excess is not None:
            points = _refine(points, excess, rim)
        outlines.append(points)
        holes.append(bool(hierarchy is not None and hierarchy[0, index, 3] >= 0))
    if not outlines:
        detail = (f"; {small} smaller ones were dropped (source.segmentation.min_area = {config.min_area:g} px^2)"
                  if small else "")
        raise UserError(f"nothing to trace: no object found{detail}", file=file, field="source.image")
    return ImageBoundaries(outlines=tuple(outlines), holes=tuple(holes), shape=grey.shape[:2], objects_bright=bright)


def polygon_solidity(outline: np.ndarray) -> tuple[float, float]:
    """``(area, solidity)`` of a closed polygon: its area (px²) and area / convex hull area."""
    points = np.asarray(outline, dtype=np.float32).reshape(-1, 1, 2)
    area = abs(float(cv2.contourArea(points)))
    hull = abs(float(cv2.contourArea(cv2.convexHull(points))))
    return area, (area / hull if hull > 0 else 1.0)


def implausible_boundaries(found: ImageBoundaries) -> list[str]:
    """A short description of each outer boundary that looks wrong (a split, merged or cut object): an area
    under :data:`MIN_AREA_OF_MEDIAN` of the median, or, in a picture of round objects (module docstring), a
    solidity under :data:`MIN_SOLIDITY`."""
    outer = [i for i, hole in enumerate(found.holes) if not hole]
    if not outer:
        return []
    stats = np.array([polygon_solidity(found.outlines[i]) for i in outer])
    round_objects = len(outer) >= MIN_ROUND_OBJECTS and float(np.median(stats[:, 1])) >= ROUND_SOLIDITY
    solidity = stats[:, 1] if round_objects else np.ones(len(outer))
    flags = implausible(stats[:, 0], solidity)
    median = float(np.median(stats[:, 0]))
    out = []
    for k in np.nonzero(flags)[0]:
        area, solidity = stats[k]
        centre = np.asarray(found.outlines[outer[k]]).mean(axis=0)
        why = (f"solidity {solidity:.2f} < {MIN_SOLIDITY:g}" if round_objects and solidity < MIN_SOLIDITY else
               f"area {area:.0f} px^2 under a quarter of the median {median:.0f} px^2")
        out.append(f"boundary {outer[k] + 1} of {len(outer)} near column {centre[0]:.0f}, row {centre[1]:.0f} ({why})")
    return out


def plausibility_warning(found: ImageBoundaries, file: str | Path) -> str | None:
    """One warning line naming every implausible boundary of ``found`` (None when all look right)."""
    items = implausible_boundaries(found)
    if not items:
        return None
    return (f"sawyer-trace: warning: {file}: source.image: {'; '.join(items)}: a split, merged or cut object? "
            "check the picture or source.segmentation")
