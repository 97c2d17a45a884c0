"""reference: nearest-point distances to polylines, guided by a nearby path, against brute force."""

from __future__ import annotations

import numpy as np
import pytest

from sawyer_trace.reference import PolylineIndex


def _brute(points: np.ndarray, line: np.ndarray, closed: bool) -> np.ndarray:
    """Distance to every segment, the smallest: the definition, with no index."""
    a = line if closed else line[:-1]
    d = (np.roll(line, -1, axis=0) if closed else line[1:]) - a
    t = np.clip(np.einsum("kij,ij->ki", points[:, None] - a[None], d) / np.einsum("ij,ij->i", d, d), 0, 1)
    return np.linalg.norm(points[:, None] - (a[None] + t[..., None] * d[None]), axis=2).min(axis=1)


@pytest.mark.parametrize("closed", [True, False])
def test_guided_distances_are_those_of_each_point_alone(closed):
    """An end effector near its reference (0.1 mm), some rows far off it (5 mm: the guide's candidates do not
    settle them): both distances bit for bit as queried alone, and equal to brute force."""
    rng = np.random.default_rng(7)
    t = np.linspace(0, 2 * np.pi, 160, endpoint=False)
    r = 0.02 * (1 + 0.3 * np.sin(5 * t))
    line = np.column_stack([r * np.cos(t), r * np.sin(t), np.zeros_like(t)])
    index = PolylineIndex([line], [closed])
    s = np.linspace(0, 2 * np.pi, 3000)
    rs = 0.02 * (1 + 0.3 * np.sin(5 * s))
    guide = np.column_stack([rs * np.cos(s), rs * np.sin(s), np.zeros_like(s)]) + rng.normal(0, 5e-5, (3000, 3))
    points = guide + rng.normal(0, 1e-4, (3000, 3))
    points[::97] += 0.005  # far from their guide
    measured, planned = index.distance_guided(points, guide)
    assert np.array_equal(measured, index.distance(points)) and np.array_equal(planned, index.distance(guide))
    np.testing.assert_allclose(measured, _brute(points, line, closed), rtol=0, atol=1e-15)
    np.testing.assert_allclose(planned, _brute(guide, line, closed), rtol=0, atol=1e-15)
