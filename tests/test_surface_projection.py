"""A drawing's boundaries put onto a curved part as curves (surface.projection.project_curve).

Independent check: the cylinder's own radius. A straight stroke wrapped round the mug is a helix; the chord of its
projected ends cuts under the side by ``L² / 8R``, and every chord of the projected curve stays within
``source.tolerance`` of the side.
"""

from __future__ import annotations

import numpy as np

from sawyer_trace.scenario import load_scenario
from sawyer_trace.surface.projection import project_curve, project_points


def _radial(points, centre):
    return np.linalg.norm((points - centre)[:, :2], axis=1)  # the mug's axis is vertical


def test_a_straight_stroke_wraps_round_the_mug_as_a_curve_within_tolerance():
    scenario = load_scenario("draw-mug").scenario
    origin, u, v = (np.asarray(getattr(scenario.mapping, k), dtype=float) for k in ("origin", "u_axis", "v_axis"))
    centre, radius, tolerance = np.asarray(scenario.surface.position), scenario.surface.radius, \
        scenario.source.tolerance
    stroke = np.array([origin - 0.01 * u + 0.003 * v, origin + 0.012 * u - 0.004 * v])  # 2.3 cm, slanted
    ends = project_points(stroke, scenario)[0]
    sag = radius - _radial(ends.mean(axis=0, keepdims=True), centre)[0]
    assert sag > 10 * tolerance  # the chord alone cuts deep under the side
    curve = project_curve(stroke, False, scenario)
    np.testing.assert_allclose(curve[[0, -1]], ends, atol=1e-15)  # the stroke's own ends kept
    np.testing.assert_allclose(_radial(curve, centre), radius, atol=1e-12)  # every vertex on the side
    middles = 0.5 * (curve[:-1] + curve[1:])
    assert (radius - _radial(middles, centre)).max() <= tolerance  # and every chord within tolerance of it
    # the length along the side is the stroke's (wrapping keeps arc length); the chords are a little shorter
    np.testing.assert_allclose(np.linalg.norm(np.diff(curve, axis=0), axis=1).sum(),
                               np.linalg.norm(stroke[1] - stroke[0]), rtol=1e-3)  # chords: a little short


def test_a_closed_boundary_keeps_its_vertices_and_does_not_repeat_the_first():
    scenario = load_scenario("draw-mug").scenario
    origin, u, v = (np.asarray(getattr(scenario.mapping, k), dtype=float) for k in ("origin", "u_axis", "v_axis"))
    square = origin + 0.008 * np.array([[0, 0], [1, 0], [1, 1], [0, 1]]) @ np.vstack([u, v])
    curve = project_curve(square, True, scenario)
    corners = project_points(square, scenario)[0]
    found = [np.flatnonzero(np.linalg.norm(curve - c, axis=1) < 1e-15) for c in corners]
    assert all(len(f) == 1 for f in found) and np.all(np.diff([f[0] for f in found]) > 0)
    assert not np.allclose(curve[0], curve[-1])
