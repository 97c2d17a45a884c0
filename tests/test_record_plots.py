"""plots/, the recorder alone, fed planned runs (record_support.py).

Each figure is checked for what it claims: the X-Y plot's traced path lies on the analytic circle and
is drawn (pixels of its colour) where the axes put those points; the membrane path lies on the
surface; the tracking-error curve shows a known 1 mm offset as 1 mm; the torque panels show the rows
fed in and the effort limits. Files exist and are not blank (pixel variance).
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import matplotlib.colors as mcolors
import numpy as np
import pytest
from matplotlib.image import imread
from record_support import circle_plan, feed, planned_run

from sawyer_trace.model import load_sawyer
from sawyer_trace.pipeline import plan_scenario
from sawyer_trace.record.plots import TRACED_COLOUR, PlotRecorder, save_figure
from sawyer_trace.scenario import load_scenario
from sawyer_trace.sim import StateChunk


@lru_cache(maxsize=1)
def _circle_run():
    loaded, plan = circle_plan()
    return loaded.scenario, planned_run(loaded.scenario, plan, load_sawyer(), plan.trajectory.duration)


def _recorder(scenario, run, tmp_path):
    recorder = PlotRecorder(tmp_path / "plots", scenario)
    recorder.on_start(run.context)
    for chunk in run.chunks:
        recorder.on_chunk(chunk)
    return recorder


def _not_blank(path):
    image = imread(path)[..., :3]
    assert image.shape[0] > 200 and image.shape[1] > 200
    assert image.std() > 0.05  # not a flat page
    assert len(np.unique((image * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50


def test_circle_run_writes_three_plots_that_are_not_blank(tmp_path):
    scenario, run = _circle_run()
    files = feed([PlotRecorder(tmp_path / "plots", scenario)], run, {"ok": True})
    assert sorted(p.name for p in files) == ["joint_torques.png", "path_xy.png", "tracking_error.png"]
    for path in files:
        assert path.parent == tmp_path / "plots"
        _not_blank(path)


def test_xy_plot_traced_path_lies_on_the_circle_and_is_drawn_there(tmp_path):
    scenario, run = _circle_run()
    figure = _recorder(scenario, run, tmp_path).figures()["path_xy.png"]
    ax = figure.axes[0]
    traced = [line for line in ax.lines if mcolors.to_hex(line.get_color()) == TRACED_COLOUR]
    assert traced
    points = np.vstack([line.get_xydata() for line in traced])
    shape = scenario.source.shape
    radius = np.linalg.norm(points - np.array(shape.centre[:2]), axis=1)
    assert np.abs(radius - shape.radius).max() < 2e-4  # on the boundary (m), from the circle's own equation
    angles = np.unwrap(np.arctan2(points[:, 1] - shape.centre[1], points[:, 0] - shape.centre[0]))
    assert np.ptp(angles) > 1.9 * np.pi  # all the way round
    figure.canvas.draw()
    pixels = ax.transData.transform(points[:: max(1, len(points) // 200)])
    path = save_figure(figure, tmp_path / "xy.png")
    image = (imread(path)[..., :3] * 255).astype(int)
    height = image.shape[0]
    target = np.array(mcolors.to_rgb(TRACED_COLOUR)) * 255
    hits = 0
    for x, y in pixels:
        col, row = int(round(x)), int(round(height - y))
        patch = image[max(0, row - 2):row + 3, max(0, col - 2):col + 3].reshape(-1, 3)
        hits += bool((np.abs(patch - target).max(axis=1) < 60).any())
    assert hits / len(pixels) > 0.95


def test_tracking_error_plot_shows_a_known_offset(tmp_path):
    scenario, run = _circle_run()
    offset = np.array([0.0006, -0.0008, 0.0])  # 1 mm measured off the reference everywhere
    shifted = [dataclasses.replace(c, ee_pos=c.ee_pos + offset) for c in run.chunks]
    recorder = PlotRecorder(tmp_path / "plots", scenario)
    recorder.on_start(run.context)
    for chunk in shifted:
        recorder.on_chunk(chunk)
    figure = recorder.figures()["tracking_error.png"]
    (curve,) = figure.axes[0].lines
    np.testing.assert_allclose(curve.get_ydata(), 1.0, atol=1e-6)  # mm
    assert "mm" in figure.axes[0].get_ylabel()


def test_torque_panels_show_the_rows_and_the_limits(tmp_path):
    scenario, run = _circle_run()
    recorder = _recorder(scenario, run, tmp_path)
    figure = recorder.figures()["joint_torques.png"]
    robot = load_sawyer()
    torque = np.concatenate([c.torque for c in run.chunks])[::5]  # 200 Hz of a 1 kHz run
    time = np.concatenate([c.time for c in run.chunks])[::5]
    for j, name in enumerate(robot.joint_names):
        ax = figure.axes[j]
        assert name in ax.get_ylabel()
        curve, *limits = ax.lines
        np.testing.assert_array_equal(curve.get_xdata(), time)
        np.testing.assert_array_equal(curve.get_ydata(), torque[:, j])
        assert sorted(line.get_ydata()[0] for line in limits) == [-robot.effort_limits[j], robot.effort_limits[j]]


def test_membrane_run_plots_the_path_through_the_surface_points(tmp_path):
    # the timing these figures were measured with (the default before issue 22's second session): where the
    # samples fall along the path is the timing's
    loaded = load_scenario("membrane", ["mapping.approach_points=5", "trajectory.acceleration_limit=4"])
    plan = plan_scenario(loaded.scenario, progress=False).plan
    run = planned_run(loaded.scenario, plan, load_sawyer(), plan.trajectory.duration, chunk_steps=1000)
    recorder = _recorder(loaded.scenario, run, tmp_path)
    figures = recorder.figures()
    assert set(figures) == {"surface_3d.png", "tracking_error.png", "joint_torques.png"}
    ax = figures["surface_3d.png"].axes[0]
    traced = [line for line in ax.lines if mcolors.to_hex(line.get_color()) == TRACED_COLOUR]
    drawn = np.column_stack([np.concatenate(parts) for parts in zip(*[line.get_data_3d() for line in traced])])
    task = plan.task_path
    on_surface = task.position[task.kind == 2]  # the trace waypoints: points of the surface (membrane(1))
    assert np.abs(on_surface[:, 2] - task.reference.height(on_surface[:, 0], on_surface[:, 1])).max() < 1e-12
    gaps = np.linalg.norm(on_surface[:, None] - drawn[None], axis=2).min(axis=1)
    assert gaps.max() < 5e-4  # the drawn path passes through every one of them (m)
    (surface,) = ax.collections
    figures["surface_3d.png"].canvas.draw()
    assert len(surface.get_paths()) > 100  # the surface is drawn: a mesh of many faces, projected
    path = save_figure(figures["surface_3d.png"], tmp_path / "surface.png")
    _not_blank(path)


@pytest.mark.parametrize("rows", [0])
def test_nothing_recorded_writes_nothing(tmp_path, rows):
    scenario, run = _circle_run()
    recorder = PlotRecorder(tmp_path / "plots", scenario)
    assert recorder.close(None) == []
    recorder.on_start(run.context)
    first = run.chunks[0]
    empty = StateChunk(*[None if getattr(first, f.name) is None else getattr(first, f.name)[:rows]
                         for f in dataclasses.fields(StateChunk)])  # the pen's fields are None here
    recorder.on_chunk(empty)
    assert recorder.close(None) == []
    assert not (tmp_path / "plots").exists()


def test_importing_the_plots_leaves_the_backend_alone():
    """A notebook keeps its backend: the module sets none and registers no figure with pyplot."""
    import subprocess
    import sys

    code = ("import matplotlib, numpy as np; matplotlib.use('svg'); import sawyer_trace.record.plots as p; "
            "import matplotlib.pyplot as plt; "
            "f = p.plot_tracking_error(np.arange(3.0), np.zeros(3), np.ones(3, bool)); "
            "print(matplotlib.get_backend(), plt.get_fignums(), type(f.canvas).__name__)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["svg", "[]", "FigureCanvasAgg"]
