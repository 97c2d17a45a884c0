"""The shape error of a pen: the ink point, where the tip touches the surface, against the shape.

Independent checks: the ink point of a tip pressed into a plane and a sphere from their geometry (the nearest
surface point to the tip sphere's centre); draw-circle's shape error from the analytic circle on the board; the
pen scenes drawn within the issue's figures.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import Collect

from sawyer_trace.metrics.tracking import ink_points
from sawyer_trace.plan import trace_steps
from sawyer_trace.runner import run_scenario
from sawyer_trace.scenario import load_scenario
from sawyer_trace.surface.geometry import PlaneSurface, SphereSurface

DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # w, x, y, z: the tool's z turned to -z (a pen pointing down)


def test_a_tip_pressed_into_a_plane_inks_on_it_and_one_above_it_stays_above():
    plane = PlaneSurface(point=np.array([0.0, 0.0, 0.2]), normal=np.array([0.0, 0.0, 1.0]))
    tips = np.array([[0.6, 0.1, 0.2 - 2.3e-4], [0.6, 0.1, 0.2 + 1e-3], [0.5, -0.1, 0.2]])
    ink = ink_points(plane, tips, np.tile(DOWN, (3, 1)), 5e-4)
    np.testing.assert_allclose(ink[:, :2], tips[:, :2], atol=1e-15)  # straight down: the same x, y
    np.testing.assert_allclose(ink[:, 2], [0.2, 0.2 + 1e-3, 0.2], atol=1e-15)


def test_a_tilted_tip_on_a_sphere_inks_where_its_sphere_touches():
    """A pen held vertically on a sphere's slope touches it at ``centre_tip - r n``, not at its lowest point:
    the ink point lies on the sphere, on the line from the sphere's centre through the tip's centre."""
    sphere = SphereSurface(centre=np.zeros(3), radius=0.05)
    r = 5e-4
    normal = np.array([np.sin(0.5), 0.0, np.cos(0.5)])  # 28.6 degrees off the top
    centre = (0.05 + r - 1e-4) * normal  # the tip sphere 0.1 mm into the surface
    tip = centre - r * np.array([0.0, 0.0, 1.0])  # its lowest point along the (vertical) pen axis
    ink = ink_points(sphere, tip[None], DOWN[None], r)[0]
    np.testing.assert_allclose(ink, 0.05 * normal, atol=1e-15)
    assert np.linalg.norm(ink - tip) > 1e-4  # the lowest point is not where it inks


@pytest.fixture(scope="module")
def circle(tmp_path_factory):
    collect = Collect()
    loaded = load_scenario("draw-circle", ["output.mcap=false", "output.video=false", "output.plots=false"])
    result = run_scenario(loaded, tmp_path_factory.mktemp("draw-circle"), progress=False, record=False,
                          extra_subscribers=[collect])
    return loaded, result, collect


def test_draw_circle_shape_error_from_the_analytic_circle(circle):
    """The ink point on the flat board is the tip's x, y at the board's height: its distance to the true circle
    (centre and radius from the scenario) is the shape error the run reports, and within 0.1 mm (issue 22), while
    the tip itself sinks into the felt's soft contact by more than that."""
    loaded, result, collect = circle
    shape = loaded.scenario.source.shape
    centre, radius = np.asarray(shape.centre), shape.radius
    rows = trace_steps(result.plan, collect.stack("waypoint"))
    tip = collect.stack("ee_pos")[rows]
    distance = np.abs(np.linalg.norm(tip[:, :2] - centre[:2], axis=1) - radius)
    trace = result.summary["trace"]
    assert trace["metric"] == "ink point to boundary"
    np.testing.assert_allclose(distance.max() * 1e3, trace["max_mm"], rtol=0.01, atol=1e-3)
    assert trace["max_mm"] <= 0.1 and trace["plan_max_mm"] <= 0.05
    assert (centre[2] - tip[:, 2]).max() > 1e-4  # the felt's squish, which the ink point leaves out


@pytest.mark.slow
def test_the_pen_draws_on_the_sphere_within_a_tenth_of_a_millimetre(tmp_path):
    """issue 22 on draw-sphere (a circle and a star on a sphere cap): the planned ink within 0.05 mm of the shape,
    the executed within 0.1 mm, every stroke one touch-down. draw-coins: tests/test_tool.py; draw-mug and
    draw-membrane: tests/test_surface.py, on their own runs."""
    loaded = load_scenario("draw-sphere", ["output.mcap=false", "output.video=false", "output.plots=false"])
    s = run_scenario(loaded, tmp_path / "draw-sphere", progress=False, record=False).summary
    assert s["ok"], s["reason"]
    assert s["trace"]["plan_max_mm"] <= 0.05
    assert s["trace"]["max_mm"] <= 0.1
    assert s["contact"]["touchdowns"] == s["contact"]["planned_touchdowns"]
