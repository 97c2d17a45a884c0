"""The /trace strip of run.mcap stays bounded on long runs: thinned evenly, unchanged under its limit."""

from __future__ import annotations

import numpy as np

from sawyer_trace.record import wire
from sawyer_trace.record.tracestrip import DecimatedStrip


def _feed(strip: DecimatedStrip, points: np.ndarray, rng: np.random.Generator) -> None:
    """Offer ``points`` the way the MCAP recorder does: chunks of rows, each added in a few pieces."""
    start = 0
    while start < len(points):
        chunk = points[start:start + int(rng.integers(1, 400))]
        start += len(chunk)
        rows = strip.thin(np.arange(len(chunk)))
        cuts = np.sort(rng.integers(0, len(rows) + 1, size=3))
        for a, b in zip([0, *cuts], [*cuts, len(rows)]):
            strip.extend(chunk[rows[a:b]])


def test_under_its_limit_the_strip_is_every_point_as_before():
    rng = np.random.default_rng(1)
    points = np.cumsum(rng.normal(0, 1e-3, (4000, 3)), axis=0)
    strip = DecimatedStrip(limit=5000)
    _feed(strip, points, rng)
    assert bytes(strip.encoded) == wire.line_points(points)


def test_over_its_limit_it_keeps_every_stride_th_point_and_stays_bounded():
    rng = np.random.default_rng(2)
    points = np.cumsum(rng.normal(0, 1e-3, (23_456, 3)), axis=0)
    strip = DecimatedStrip(limit=1000)
    _feed(strip, points, rng)
    # 23 456 points into at most 1000: the stride doubles until 23 456 / stride fits, i.e. 32
    assert strip.stride == 32
    expected = points[::32]
    assert len(expected) <= 1000
    assert bytes(strip.encoded) == wire.line_points(expected)
