"""Drawing with the pen (issue 12): force, ink, contact events against independently derived numbers.

One full run of draw-circle and draw-coins (the issue's bounds); the property tests use a 2 cm circle
(a couple of seconds of simulated drawing).
"""

from __future__ import annotations

import json

import cv2
import mujoco
import numpy as np
import pytest

from sawyer_trace.errors import UserError
from sawyer_trace.paths.image import find_boundaries
from sawyer_trace.plan import trace_steps
from sawyer_trace.reference import point_polyline_distance
from sawyer_trace.runner import prepare_run, run_scenario
from sawyer_trace.scenario import load_scenario
from sawyer_trace.tool import GRAVITY, SLIDE_JOINT, TIP_GEOM, Pen

QUIET = ["output.mcap=false", "output.video=false", "output.plots=false"]
SMALL_CIRCLE = ["source.shape.radius=0.02"]


class Collect:
    """Keeps every chunk of a run."""

    def __init__(self):
        self.chunks = []

    def on_start(self, context):
        self.context = context

    def on_chunk(self, chunk):
        self.chunks.append(chunk)

    def on_event(self, event): ...

    def on_finish(self, outcome): ...

    def cat(self, name):
        return np.concatenate([getattr(c, name) for c in self.chunks])


def run(tmp_path, name, *overrides, collect=False):
    loaded = load_scenario(name, [*QUIET, *overrides])
    collector = Collect() if collect else None
    result = run_scenario(loaded, tmp_path, progress=False, extra_subscribers=[collector] if collect else [])
    assert result.outcome.ok, result.outcome.reason
    return (result, collector) if collect else result


def assert_draws_within_the_issue_bounds(contact: dict) -> None:
    setpoint = contact["setpoint_n"]
    assert contact["force_samples"] > 1000
    assert contact["force_rms_error_n"] <= 0.10 * setpoint
    assert contact["force_max_error_n"] <= 0.50 * setpoint
    assert contact["coverage"] >= 0.99
    assert contact["longest_gap_mm"] <= 1.0
    assert contact["spill"] <= 0.01
    assert contact["tangential_rms_mm"] <= 0.1
    assert contact["over_limit_steps"] == 0
    assert contact["touchdowns"] == contact["liftoffs"] == contact["planned_touchdowns"]


@pytest.fixture(scope="module")
def small_circle(tmp_path_factory):
    return run(tmp_path_factory.mktemp("small"), "draw-circle", *SMALL_CIRCLE, collect=True)


def test_draw_circle_within_the_issue_bounds(tmp_path):
    summary = run(tmp_path, "draw-circle").summary
    assert_draws_within_the_issue_bounds(summary["contact"])
    assert summary["contact"]["planned_touchdowns"] == 1
    # the ink is the circle: its length is the circumference (2 pi r) within the ink tolerance
    assert summary["contact"]["ink_length_mm"] == pytest.approx(2 * np.pi * 50, abs=2.0)


def test_draw_coins_within_the_issue_bounds_and_ink_png_over_the_photo(tmp_path):
    result = run(tmp_path, "draw-coins")
    contact = result.summary["contact"]
    assert_draws_within_the_issue_bounds(contact)
    trace = result.summary["trace"]  # issue 22: the ink within 0.1 mm of the coins' boundaries, the plan within 0.05
    assert trace["metric"] == "ink point to boundary" and trace["max_mm"] <= 0.1 and trace["plan_max_mm"] <= 0.05
    assert contact["planned_touchdowns"] == len(result.plan.task_path.reference.boundaries) == 10
    scenario = load_scenario("draw-coins").scenario
    photo = cv2.imread(scenario.source.image, cv2.IMREAD_UNCHANGED)
    ink = cv2.imread(str(tmp_path / "ink.png"), cv2.IMREAD_UNCHANGED)
    assert ink.shape[:2] == photo.shape[:2] and ink.shape[2] == 4
    rows, cols = np.nonzero(ink[:, :, 3])
    assert len(rows) > 1000
    # every ink pixel lies within 1 px of a boundary segmented from the photo itself (pixel frame)
    outlines = find_boundaries(scenario.source.image, scenario.source.segmentation).outlines
    distance = point_polyline_distance(np.column_stack([cols, rows]).astype(float), list(outlines),
                                       [True] * len(outlines))
    assert distance.max() <= 1.0


def test_force_matches_the_spring_law_of_the_measured_compression(small_circle):
    """On trace steps the normal force the contact sensor reports equals the holder's spring force at the
    compression the slide joint reports (preload + k c + m g + damping c'), a second, independent reading."""
    result, collect = small_circle
    tool = collect.context.scenario.tool
    on_trace = trace_steps(result.plan, collect.cat("waypoint"))
    force, c = collect.cat("contact_force")[on_trace], collect.cat("compression")[on_trace]
    rate = np.gradient(collect.cat("compression"), collect.context.timestep)[on_trace]
    spring = tool.preload + tool.stiffness * c + tool.pen_mass * GRAVITY + tool.damping * rate
    assert np.sqrt(np.mean((force - spring) ** 2)) < 0.02 * result.summary["contact"]["setpoint_n"]


def test_touch_down_and_lift_off_are_ramps_without_impact(small_circle):
    result, collect = small_circle
    force = collect.cat("contact_force")
    setpoint = result.summary["contact"]["setpoint_n"]
    assert force.max() <= 1.1 * setpoint  # no spike anywhere, ramps included
    # from first contact to the setpoint takes about tool.ramp_time, not a step
    first = int(np.flatnonzero(force > 0)[0])
    reached = int(np.flatnonzero(force > 0.9 * setpoint)[0])
    ramp = collect.context.scenario.tool.ramp_time
    assert (reached - first) * collect.context.timestep > 0.3 * ramp
    assert result.summary["contact"]["touchdowns"] == result.summary["contact"]["liftoffs"] == 1


def test_no_force_setpoint_lays_no_ink(tmp_path):
    contact = run(tmp_path, "draw-circle", *SMALL_CIRCLE, "control.contact_force=0").summary["contact"]
    assert contact["touchdowns"] == 0 and contact["ink_length_mm"] == 0.0 and contact["coverage"] == 0.0
    ink = cv2.imread(str(tmp_path / "ink.png"), cv2.IMREAD_UNCHANGED)
    assert not ink[:, :, 3].any()


def test_pen_5_mm_above_the_board_touches_nothing(tmp_path):
    result, collect = run(tmp_path, "draw-circle", *SMALL_CIRCLE, "tool.standoff=0.005", collect=True)
    assert result.summary["contact"]["touchdowns"] == 0
    assert np.all(collect.cat("contact_force") == 0.0)
    assert not np.isfinite(collect.cat("contact_pos")).any()


def test_friction_changes_the_tangential_tracking_measurably(small_circle, tmp_path):
    with_friction = small_circle[0].summary["contact"]
    without = run(tmp_path, "draw-circle", *SMALL_CIRCLE, "tool.friction=0").summary["contact"]
    difference = abs(with_friction["tangential_rms_mm"] - without["tangential_rms_mm"])
    assert difference > 0.2 * without["tangential_rms_mm"] and difference > 0.005
    assert with_friction["coverage"] >= 0.99 and without["coverage"] >= 0.99


def test_two_runs_give_the_same_numbers_and_the_same_ink_png(small_circle, tmp_path):
    first = small_circle[0]
    again = run(tmp_path, "draw-circle", *SMALL_CIRCLE)

    def numbers(summary):
        summary = json.loads(json.dumps(summary))
        summary["sim"].pop("wall_s")
        summary["sim"].pop("real_time_factor")
        summary.pop("stages_wall_s")  # wall-clock seconds of the stages
        return summary

    assert numbers(first.summary) == numbers(again.summary)
    assert (first.out_dir / "ink.png").read_bytes() == (tmp_path / "ink.png").read_bytes()


def test_the_pen_model_spring_and_contact_parameters():
    setup = prepare_run(load_scenario("draw-circle", SMALL_CIRCLE))
    model, tool = setup.plant.model, load_scenario("draw-circle").scenario.tool
    slide = model.joint(SLIDE_JOINT)
    assert model.nq == model.nu // 2 + 1  # one passive joint beside the actuated ones
    assert model.jnt_stiffness[slide.id] == tool.stiffness
    # spring force at the stop is the preload: k (0 - springref)
    assert tool.stiffness * (0 - model.qpos_spring[slide.qposadr[0]]) == pytest.approx(tool.preload)
    tip = model.geom(TIP_GEOM).id
    assert model.geom_size[tip][0] == tool.tip_radius
    assert list(model.geom_solref[tip]) == list(tool.solref) and model.geom_friction[tip][0] == tool.friction
    # the pen's compression law inverts: the normal force a planned compression gives is the one asked for
    pen = Pen(tool)
    for force, n_dot_a, v_dot_a in [(2.0, 1.0, 0.0), (3.0, 0.9, 0.2), (2.0, 0.8, -0.3)]:
        axial = pen.axial_for(force, n_dot_a, v_dot_a)
        c = pen.compression_for(axial, 1.0)
        assert pen.normal_for_compression(c, 1.0, n_dot_a, v_dot_a) == pytest.approx(force)


def test_board_is_a_collision_surface_only_with_the_pen():
    with_pen = prepare_run(load_scenario("draw-circle", SMALL_CIRCLE)).plant.model
    without = prepare_run(load_scenario("draw-circle", [*SMALL_CIRCLE, "tool.kind=none"])).plant.model
    board = with_pen.geom("board").id
    assert with_pen.geom_contype[board] and with_pen.geom_conaffinity[board]
    assert mujoco.mj_name2id(without, mujoco.mjtObj.mjOBJ_GEOM, "board") == -1
    assert without.nq == 8 and mujoco.mj_name2id(without, mujoco.mjtObj.mjOBJ_JOINT, SLIDE_JOINT) == -1


def test_a_bad_tool_key_is_one_line_naming_the_field():
    with pytest.raises(UserError) as error:
        load_scenario("draw-circle", ["tool.solimp=[0.9, 0.8, 0.001, 0.5, 2]"])
    assert "tool" in str(error.value) and "\n" not in str(error.value)
    with pytest.raises(UserError, match="tool.kind"):
        load_scenario("draw-circle", ["tool.kind=brush"])
    with pytest.raises(UserError, match="control.mode"):  # the supervisor's tolerance is not a pen's
        prepare_run(load_scenario("draw-circle", ["control.mode=supervisor"]))
    with pytest.raises(UserError, match="follow_surface"):  # chords through the membrane cannot be drawn
        prepare_run(load_scenario("draw-membrane", ["source.membrane.follow_surface=false"]))


# ------------------------------------------------------------------------------- the membrane

SMALL_MEMBRANE = ["source.membrane.box_min=[0.55, -0.05, 0.2]", "source.membrane.box_max=[0.65, 0.05, 0.212]",
                  "source.membrane.num_samples=4"]  # draw-membrane scaled to 10 cm (the same slopes), 4 segments


@pytest.fixture(scope="module")
def small_membrane(tmp_path_factory):
    """The small membrane with the moving patch (an option; the fixed pieces, the default, are in test_surface)."""
    return run(tmp_path_factory.mktemp("membrane"), "draw-membrane", *SMALL_MEMBRANE, "tool.surface_contact=patch",
               collect=True)


def test_draw_membrane_on_the_patch_within_the_issue_bounds(small_membrane):
    result, _ = small_membrane
    assert_draws_within_the_issue_bounds(result.summary["contact"])
    assert result.summary["contact"]["planned_touchdowns"] == 4


def test_membrane_contact_patch_lies_on_the_analytic_surface_where_the_tip_is(small_membrane):
    """The plane the tip presses on (the mocap patch, tangent at the planned contact point) against the analytic
    membrane at the tip's actual x, y on every trace step: second-order close (curvature x tracking error^2)
    where the surface is smooth."""
    from sawyer_trace.rotations import quat_to_mat
    from sawyer_trace.world import surface_height

    result, collect = small_membrane
    setup = prepare_run(load_scenario("draw-membrane", [*SMALL_MEMBRANE, "tool.surface_contact=patch"]))
    on_trace = trace_steps(result.plan, collect.cat("waypoint"))
    q_ref, tip = collect.cat("q_ref")[on_trace], collect.cat("ee_pos")[on_trace]
    point, quat = setup.plant.patch_pose(q_ref)
    normal = np.array([quat_to_mat(q)[:, 2] for q in quat])
    plane_z = point[:, 2] - (normal[:, 0] * (tip[:, 0] - point[:, 0]) + normal[:, 1] * (tip[:, 1] - point[:, 1])) \
        / normal[:, 2]
    gap = plane_z - surface_height(result.plan.task_path.reference)(tip[:, 0], tip[:, 1])
    assert np.sqrt(np.mean(gap ** 2)) < 1e-5
    assert np.abs(gap).max() < 1e-4  # on a crease (the membrane's edge), where the patch takes the flatter face


def test_membrane_height_field_matches_the_analytic_surface():
    """MuJoCo's own ray casts onto the compiled height field against the analytic surface (docs/drawing.md)."""
    from sawyer_trace.world import hfield_gap

    setup = prepare_run(load_scenario("draw-membrane", SMALL_MEMBRANE))
    worst, rms = hfield_gap(setup.plant.model, setup.plan.task_path.reference, spacing=0.001)
    assert rms < 5e-6
    assert worst < 4e-4  # at the L's re-entrant corner, where the surface has a cusp (r^(2/3))


def test_mcap_ink_and_contact_force_channels(tmp_path):
    """/contact/force carries the force the run measured; the /ink increments of each stroke, joined, are the
    ink the summary judged: on the circle (every point within the ink tolerance of it)."""
    from sawyer_trace.record.reader import load_recording

    loaded = load_scenario("draw-circle", [*SMALL_CIRCLE, "output.video=false", "output.plots=false",
                                           "output.snapshot_period=1"])
    result = run_scenario(loaded, tmp_path, progress=False)
    rec = load_recording(tmp_path / "run.mcap")
    duration = result.outcome.time
    assert len(rec.contact["force"]) == pytest.approx(duration * loaded.scenario.output.state_rate, abs=2)
    on_trace = rec.contact["setpoint"] > 0
    error = rec.contact["force"][on_trace] - rec.contact["setpoint"][on_trace]
    assert np.sqrt(np.mean(error ** 2)) <= 0.1 * loaded.scenario.control.contact_force
    assert len(rec.ink) == 1 == result.summary["contact"]["touchdowns"]
    shape = loaded.scenario.source.shape
    radius = np.linalg.norm(rec.ink[0][:, :2] - np.asarray(shape.centre[:2]), axis=1)
    assert np.abs(radius - shape.radius).max() < 0.0005
    assert len(rec.ink[0]) > 50
    # /ink/so_far (every output.snapshot_period s): each stroke the /ink increments had by then, joined
    assert len(rec.ink_so_far) >= 2
    for _t, strokes in rec.ink_so_far:
        assert len(strokes) <= len(rec.ink)
        for so_far, whole in zip(strokes, rec.ink):
            np.testing.assert_array_equal(so_far, whole[:len(so_far)])
    assert [len(stroke) for stroke in rec.ink_so_far[-1][1]] == [len(stroke) for stroke in rec.ink]  # the end
