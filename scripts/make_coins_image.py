"""Draw the demo image ``assets/images/coins.png``: 10 coins of mixed sizes on a dark table.

A photo-like picture made from scratch (no external image): each coin is a disc with
a domed, lit face (Lambert shading from a light at the upper left), an embossed rim and
a groove inside it, a relief texture (smoothed noise and concentric rings), a slight
metal tint, and a soft drop shadow on the table. The table is dark, lit unevenly (a
gradient and a vignette) and slightly textured; the whole picture gets sensor noise
and a touch of blur. Edges are anti-aliased by drawing at 4x and averaging down.

The image is 300 x 246 pixels, like MATLAB's ``coins.png``, so that at the coins
scenario's 0.0015 m/pixel from origin (0.4, 0.2, 0.08) the whole path stays within
x 0.40..0.77 m and y -0.25..0.20 m, reachable with the tool pointing down.

Usage: ``python scripts/make_coins_image.py [-o assets/images/coins.png]``.
The layout and the noise are seeded: the same file every run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from sawyer_trace.atomic import atomic_open
from sawyer_trace.resources import asset_path

WIDTH, HEIGHT = 300, 246
SUPERSAMPLE = 4
SEED = 20240611
RADII = (17.0, 18.0, 19.0, 20.0, 22.0, 23.0, 24.0, 25.0, 28.0, 30.0)  # pixels: mixed coin sizes
GAP = 10.0  # pixels between coins and from the image border


def coin_layout(seed: int = SEED) -> list[tuple[float, float, float]]:
    """The coins as ``(column, row, radius)`` in pixels (pixel centres at integers), largest first,
    placed at random without overlap (``GAP`` pixels apart and from the border)."""
    rng = np.random.default_rng(seed)
    coins: list[tuple[float, float, float]] = []
    for r in sorted(RADII, reverse=True):
        for _ in range(10000):
            x = rng.uniform(r + GAP, WIDTH - 1 - r - GAP)
            y = rng.uniform(r + GAP, HEIGHT - 1 - r - GAP)
            if all(np.hypot(x - cx, y - cy) > r + cr + GAP for cx, cy, cr in coins):
                coins.append((float(x), float(y), float(r)))
                break
        else:  # pragma: no cover - the radii above fit easily
            raise RuntimeError("could not place the coins; reduce RADII or GAP")
    return coins


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], sigma: float) -> np.ndarray:
    noise = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), sigma)
    return noise / (noise.std() + 1e-12)


def render(seed: int = SEED) -> np.ndarray:
    """The picture as a BGR uint8 array of ``HEIGHT x WIDTH``."""
    rng = np.random.default_rng(seed + 1)
    s = SUPERSAMPLE
    h, w = HEIGHT * s, WIDTH * s
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    xx = (xx + 0.5) / s - 0.5  # pixel coordinates of the final image
    yy = (yy + 0.5) / s - 0.5

    # table: dark, uneven light (left-to-right gradient, vignette), a faint wood-like texture
    light = 0.10 + 0.06 * xx / WIDTH + 0.03 * yy / HEIGHT
    vignette = 1.0 - 0.25 * (((xx - WIDTH / 2) / WIDTH) ** 2 + ((yy - HEIGHT / 2) / HEIGHT) ** 2)
    grain = 0.012 * _smooth_noise(rng, (h, w), 6.0 * s)
    grey = (light * vignette + grain).astype(np.float32)
    tint = np.ones((h, w, 3), np.float32)

    coins = coin_layout(seed)
    shadow = np.zeros((h, w), np.float32)
    for cx, cy, r in coins:
        shadow[np.hypot(xx - cx - 2.0, yy - cy - 2.5) < r] = 1.0
    shadow = cv2.GaussianBlur(shadow, (0, 0), 2.0 * s)
    grey *= 1.0 - 0.45 * shadow

    relief = _smooth_noise(rng, (h, w), 1.5 * s)
    lx, ly, lz = -0.5, -0.6, 0.62  # light direction (towards upper left, above)
    for index, (cx, cy, r) in enumerate(coins):
        d = np.hypot(xx - cx, yy - cy)
        inside = d < r
        rho = np.clip(d / r, 0.0, 1.0)
        # a shallow dome: surface normal tilts outwards towards the edge
        tilt = 0.35 * rho
        nx = np.where(d > 0, (xx - cx) / np.maximum(d, 1e-6), 0.0) * tilt
        ny = np.where(d > 0, (yy - cy) / np.maximum(d, 1e-6), 0.0) * tilt
        nz = np.sqrt(1.0 - tilt ** 2)
        lambert = np.clip(nx * lx + ny * ly + nz * lz, 0.0, 1.0) / np.sqrt(lx * lx + ly * ly + lz * lz)
        base = 0.55 + 0.05 * (index % 3)
        rim = 0.10 * np.exp(-(((r - d) - 1.6) / 0.9) ** 2)  # raised rim just inside the edge
        groove = -0.07 * np.exp(-(((r - d) - 3.8) / 0.8) ** 2)  # groove inside the rim
        rings = 0.03 * np.cos(2 * np.pi * d / 5.0) * (rho < 0.75)
        texture = 0.035 * relief * (rho < 0.8)
        face = base * (0.7 + 0.45 * lambert) + rim + groove + rings + texture
        grey = np.where(inside, face, grey).astype(np.float32)
        metal = np.array((0.70, 0.86, 1.08) if index % 4 == 1 else (1.0, 1.0, 1.0), np.float32)  # copper or silver, BGR
        tint[inside] = metal

    colour = grey[..., None] * tint
    colour = cv2.resize(colour, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
    colour = cv2.GaussianBlur(colour, (0, 0), 0.6)
    colour += np.random.default_rng(seed + 2).normal(0.0, 0.012, colour.shape).astype(np.float32)
    return np.clip(np.round(colour * 255.0), 0, 255).astype(np.uint8)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, default=asset_path("images", "coins.png"))
    args = parser.parse_args()
    ok, data = cv2.imencode(".png", render())
    if not ok:  # pragma: no cover
        raise RuntimeError("PNG encoding failed")
    with atomic_open(args.output, "wb") as handle:
        handle.write(data.tobytes())
    print(f"wrote {args.output} ({WIDTH}x{HEIGHT}, {len(RADII)} coins)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
