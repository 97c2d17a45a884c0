"""The closed loop: MuJoCo steps the dynamics, the controller traces the shape, the metrics say how well.

Independent checks: the circle's shape error from the analytic circle; tracking error from MuJoCo's own
mj_kinematics of the reference; the sensor rows against mj_kinematics of the recorded state; physics
facts (an uncontrolled arm falls, PD alone lags far behind).
"""

from __future__ import annotations

import dataclasses
import json

import mujoco
import numpy as np
import pytest
from conftest import Collect, run_cli

from sawyer_trace.control import build_plant
from sawyer_trace.cores import Parallelism
from sawyer_trace.model import load_sawyer
from sawyer_trace.paths import build_task_path
from sawyer_trace.plan import plan_path, trace_steps
from sawyer_trace.runner import run_scenario
from sawyer_trace.scenario import load_scenario
from sawyer_trace.sim import SimContext, simulate
from sawyer_trace.sim import loop as sim_loop


def _run(name, tmp_path, *overrides, record=False, pipeline=True):
    collect = Collect()
    loaded = load_scenario(name, ["output.mcap=false", "output.video=false", "output.plots=false", *overrides])
    result = run_scenario(loaded, tmp_path / name, progress=False, record=record, extra_subscribers=[collect],
                          parallel=Parallelism(pipeline=pipeline))
    return result, collect


@pytest.fixture(scope="module")
def circle(tmp_path_factory):
    return _run("circle", tmp_path_factory.mktemp("circle"))


@pytest.fixture(scope="module")
def coins(tmp_path_factory):
    return _run("coins", tmp_path_factory.mktemp("coins"))


@pytest.fixture(scope="module")
def membrane(tmp_path_factory):
    return _run("membrane", tmp_path_factory.mktemp("membrane"))


def _trace_rows(collect, plan):
    return trace_steps(plan, collect.stack("waypoint"))


def test_the_hausdorff_kept_during_the_run_is_that_of_the_whole_traced_path(coins):
    """The metrics keep both halves of each boundary's Hausdorff distance chunk by chunk; computed once from the
    whole traced path of each boundary (every trace step's end effector, in order) it is the same."""
    result, collect = coins
    path = result.plan.task_path
    rows = _trace_rows(collect, result.plan)
    segments = np.asarray(path.segment)[collect.stack("waypoint")]
    ee = collect.stack("ee_pos")
    whole = max(path.reference.hausdorff(ee[rows & (segments == seg)], int(seg), closed=False)
                for seg in np.unique(segments[rows]))
    assert result.summary["trace"]["hausdorff_mm"] == pytest.approx(whole * 1e3, rel=1e-12)


@pytest.mark.parametrize("name", ["coins", "membrane"])
def test_metrics_reduced_in_batches_are_those_of_chunk_by_chunk(name, request, monkeypatch):
    """The metrics reduce a batch of chunks at a time: every summary number is bit for bit what chunk-by-chunk
    reduction gives (batch 1), for batches that divide the run's chunks and ones that do not; and on the
    coins the trace RMS is that of brute-force distances to every boundary segment."""
    from sawyer_trace.metrics import tracking as metrics_module
    from sawyer_trace.metrics.tracking import RunMetrics

    result, collect = request.getfixturevalue(name)
    robot = collect.context.robot
    summaries = []
    for batch in (1, 3, metrics_module.CHUNKS_REDUCED_TOGETHER):
        monkeypatch.setattr(metrics_module, "CHUNKS_REDUCED_TOGETHER", batch)
        metrics = RunMetrics(joint_names=robot.joint_names, effort_limits=robot.effort_limits)
        metrics.on_start(collect.context)
        for chunk in collect.chunks:
            metrics.on_chunk(chunk)
        metrics.on_finish(collect.outcome)
        summaries.append(metrics.summary(0.0))
    assert summaries[1] == summaries[0] and summaries[2] == summaries[0]
    assert summaries[0]["trace"] == result.summary["trace"]
    assert summaries[0]["tracking"] == result.summary["tracking"]
    if name != "coins":
        return

    path = result.plan.task_path
    rows = _trace_rows(collect, result.plan)
    segments = np.asarray(path.segment)[collect.stack("waypoint")][rows]
    ee = collect.stack("ee_pos")[rows]
    squared = []
    for seg in np.unique(segments):
        points = ee[segments == seg]
        line = np.asarray(path.reference.boundaries[seg])
        a, d = line, np.roll(line, -1, axis=0) - line  # closed loops: every vertex starts a segment
        t = np.clip(np.einsum("ksj,sj->ks", points[:, None] - a[None], d) / np.einsum("sj,sj->s", d, d), 0, 1)
        gap = points[:, None] - (a[None] + t[..., None] * d[None])
        squared.append(np.einsum("ksj,ksj->ks", gap, gap).min(axis=1))
    brute = np.sqrt(np.mean(np.concatenate(squared)))
    assert summaries[0]["trace"]["rms_mm"] == pytest.approx(brute * 1e3, rel=1e-9)


@pytest.mark.parametrize("name", ["circle", "coins", "membrane"])
def test_trajectory_mode_tracks_within_bounds(name, request):
    result, collect = request.getfixturevalue(name)
    s = result.summary
    assert s["ok"], s["reason"]
    assert s["tracking"]["rms_mm"] <= 0.05
    assert s["tracking"]["max_mm"] <= 0.2
    assert s["torque"]["saturated_steps"] == 0 and s["torque"]["peak_ratio"] < 1.0
    assert s["sim"]["warnings"] == 0
    assert s["ik"]["failed"] == 0
    if name in ("circle", "coins"):
        assert s["trace"]["rms_mm"] <= 0.1
        assert s["trace"]["hausdorff_mm"] is not None
    else:  # the membrane: vertical distance to the surface
        assert s["trace"]["metric"] == "vertical distance to surface"
        assert s["trace"]["hausdorff_mm"] is None
        path = result.plan.task_path
        rows = _trace_rows(collect, result.plan)
        p = collect.stack("ee_pos")[rows]
        box = load_scenario("membrane").scenario.source.membrane  # points a hair outside the box: its edge
        x, y = np.clip(p[:, 0], box.box_min[0], box.box_max[0]), np.clip(p[:, 1], box.box_min[1], box.box_max[1])
        vertical = np.abs(p[:, 2] - path.reference.height(x, y))
        assert s["trace"]["samples"] == rows.sum() > 1000
        assert s["trace"]["max_mm"] == pytest.approx(vertical.max() * 1e3, rel=1e-9)
        # following the surface (the default): planned and executed paths on it to 0.1 mm RMS
        assert s["trace"]["rms_mm"] == pytest.approx(np.sqrt(np.mean(vertical ** 2)) * 1e3, rel=1e-9)
        assert s["trace"]["rms_mm"] <= 0.1 and s["trace"]["plan_rms_mm"] <= 0.1
        # on its waypoints (which lie on the surface) the tool is on the surface, to the tracking error
        reached = {e.detail["waypoint"]: e.detail["error_mm"] for e in collect.events if e.kind == "waypoint_reached"}
        trace_waypoints = np.flatnonzero(np.asarray(path.kind) == 2)
        assert max(reached[int(i)] for i in trace_waypoints) <= 0.2


def test_membrane_with_matlab_chords_reproduces_the_original_example(tmp_path):
    """follow_surface = false: MATLAB's 7 x 7 samples joined by joint-space chords, which leave the surface
    by up to 18.5 cm (the figures of the release before surface following: 32.67 mm RMS, 184.79 mm max)."""
    result, _ = _run("membrane", tmp_path, "source.membrane.follow_surface=false", "trajectory.kind=quintic",
                     "trajectory.acceleration_limit=4")
    trace = result.summary["trace"]
    assert result.summary["ik"]["waypoints"] == 49 + 7 * 2 + 50
    assert trace["plan_rms_mm"] == pytest.approx(32.674, abs=1e-3)
    assert trace["plan_max_mm"] == pytest.approx(184.788, abs=1e-3)


def test_circle_shape_error_from_the_analytic_circle(circle):
    """Distance of the measured tool point to the true circle (centre, radius, plane from the scenario)."""
    result, collect = circle
    shape = load_scenario("circle").scenario.source.shape
    centre, radius = np.asarray(shape.centre), shape.radius
    rows = _trace_rows(collect, result.plan)
    p = collect.stack("ee_pos")[rows]
    rho = np.linalg.norm(p[:, :2] - centre[:2], axis=1)
    distance = np.hypot(rho - radius, p[:, 2] - centre[2])
    assert len(distance) == result.summary["trace"]["samples"]
    np.testing.assert_allclose(distance.max() * 1e3, result.summary["trace"]["max_mm"], rtol=0.02, atol=2e-3)
    assert np.sqrt(np.mean(distance ** 2)) * 1e3 <= 0.1
    # the circle is traced at the asked speed: 10 cm diameter in 4 s
    t = collect.stack("time")[rows]
    assert t[-1] - t[0] == pytest.approx(4.0, abs=0.1)


def test_tracking_error_against_mujoco_kinematics(coins):
    """The summary's tracking error, recomputed on every 25th step with MuJoCo's own FK of the reference."""
    result, collect = coins
    model = collect.context.model
    data = mujoco.MjData(model)
    q_ref, ee = collect.stack("q_ref")[::25], collect.stack("ee_pos")[::25]
    errors = []
    for q, p in zip(q_ref, ee):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        errors.append(np.linalg.norm(p - data.site("right_hand").xpos))
    errors = np.array(errors) * 1e3
    assert errors.max() <= result.summary["tracking"]["max_mm"] + 1e-9
    assert np.sqrt(np.mean(errors ** 2)) == pytest.approx(result.summary["tracking"]["rms_mm"], rel=0.1)


def test_sensor_rows_are_the_state_before_each_step(circle):
    _, collect = circle
    model = collect.context.model
    data = mujoco.MjData(model)
    qpos, ee = collect.stack("qpos"), collect.stack("ee_pos")
    for k in range(0, len(qpos), 397):
        data.qpos[:] = qpos[k]
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(ee[k], data.site("right_hand").xpos, atol=1e-12)
    times = collect.stack("time")
    np.testing.assert_allclose(np.diff(times), model.opt.timestep, rtol=0, atol=1e-12)


def test_events_mark_waypoints_and_segments(coins):
    result, collect = coins
    kinds = [e.kind for e in collect.events]
    path = result.plan.task_path
    assert kinds.count("waypoint_reached") == len(path.position)
    assert kinds.count("segment_start") == kinds.count("segment_end") == path.n_segments == 10
    assert kinds[0] == "run_start" and kinds[-1] == "run_end"
    assert "saturation" not in kinds and "warning" not in kinds
    reached = [e.detail["waypoint"] for e in collect.events if e.kind == "waypoint_reached"]
    assert reached == sorted(reached)


def test_computed_torque_law_tracks_too(tmp_path):
    result, _ = _run("circle", tmp_path, "control.law=computed_torque")
    assert result.summary["ok"]
    assert result.summary["tracking"]["rms_mm"] <= 0.05
    assert result.summary["tracking"]["max_mm"] <= 0.2


def test_without_feedforward_the_error_grows_by_a_large_factor(circle, tmp_path):
    pd_only, _ = _run("circle", tmp_path, "control.feedforward=false")
    full = circle[0].summary["tracking"]["rms_mm"]
    assert pd_only.summary["tracking"]["rms_mm"] > 50 * full


def test_with_the_controller_off_the_arm_falls(tmp_path):
    result, collect = _run("circle", tmp_path, "control.enabled=false", "sim.settle_time=0")
    ee = collect.stack("ee_pos")
    qvel = collect.stack("qvel")
    assert ee[0, 2] - ee[:, 2].min() > 0.1  # the tool drops by more than 10 cm
    assert np.abs(qvel).max() > 2.0
    assert np.abs(collect.stack("torque")).max() == 0.0


def test_determinism_bit_identical_histories(circle, tmp_path):
    again, collect = _run("circle", tmp_path)
    first = circle[1]
    for name in ("qpos", "qvel", "torque", "ee_pos"):
        assert np.array_equal(first.stack(name), collect.stack(name)), name
    a, b = dict(circle[0].summary), dict(again.summary)
    for summary in (a, b):
        summary["sim"] = {k: v for k, v in summary["sim"].items() if k not in ("wall_s", "real_time_factor")}
        summary.pop("stages_wall_s", None)  # the stages' wall-clock seconds
    assert a == b


class _Slow(Collect):
    """A subscriber that takes 20 ms over some chunks (as a recorder encoding several at once) and can fail."""

    def __init__(self, fail_at: int | None = None):
        super().__init__()
        self.fail_at = fail_at

    def on_chunk(self, chunk):
        import time

        super().on_chunk(chunk)
        if self.fail_at is not None and len(self.chunks) == self.fail_at:
            raise RuntimeError("a subscriber failed")
        if len(self.chunks) % 3 == 0:
            time.sleep(0.02)


def test_running_chunks_ahead_gives_the_one_thread_histories(tmp_path, monkeypatch):
    """The simulation thread runs ahead of a slow subscriber, with chunks prepared in groups, and the history is
    that of stepping chunk after chunk on one thread (``pipeline=False``), each chunk prepared alone;
    a subscriber that raises stops the run and its thread."""
    import threading

    off = ["output.mcap=false", "output.video=false", "output.plots=false"]
    slow = _Slow()
    result = run_scenario(load_scenario("circle", off), tmp_path / "slow", progress=False, record=False,
                          extra_subscribers=[slow])
    monkeypatch.setattr(sim_loop, "PREPARE_GROUP", 1)
    _, serial = _run("circle", tmp_path / "serial", pipeline=False)
    monkeypatch.undo()
    assert result.summary["ok"]
    for name in ("time", "qpos", "qvel", "torque", "ee_pos", "q_ref", "ref_ee_pos", "ref_ee_quat"):
        assert np.array_equal(slow.stack(name), serial.stack(name)), name  # chunks prepared in groups, or one by one
    failing = _Slow(fail_at=4)
    with pytest.raises(RuntimeError, match="a subscriber failed"):
        run_scenario(load_scenario("circle", off), tmp_path / "failing", progress=False, record=False,
                     extra_subscribers=[failing])
    assert not [t for t in threading.enumerate() if t.name.startswith("sawyer-trace-sim")]
    assert len(failing.chunks) == 4


@pytest.mark.parametrize("chunk_steps", [1000, 3000, 20000])
def test_chunks_are_prepared_in_doubling_groups_of_bounded_size(chunk_steps, tmp_path, monkeypatch):
    """Trajectory mode prepares its chunks in groups of 1, 2, 4, ... chunks, at most PREPARE_GROUP of them and
    at most PREPARE_ROWS steps (one chunk where chunks are longer), every chunk once, in order."""
    calls = []
    original = sim_loop.Simulation.prepare_group

    def spy(self, reference, first_step, counts, targets):
        calls.append((first_step, list(counts)))
        return original(self, reference, first_step, counts, targets)

    monkeypatch.setattr(sim_loop.Simulation, "prepare_group", spy)
    result, collect = _run("circle", tmp_path, f"sim.chunk_steps={chunk_steps}")
    assert result.summary["ok"]
    most = max(1, min(sim_loop.PREPARE_GROUP, sim_loop.PREPARE_ROWS // chunk_steps))
    sizes = [len(counts) for _, counts in calls]
    expected = []
    while sum(expected) < len(collect.chunks):
        expected.append(min(2 ** len(expected), most, len(collect.chunks) - sum(expected)))
    assert sizes == expected
    assert all(sum(counts) <= max(sim_loop.PREPARE_ROWS, chunk_steps) for _, counts in calls)
    firsts = [first + sum(counts[:k]) for first, counts in calls for k in range(len(counts))]
    assert firsts == [int(round(c.time[0] / collect.context.timestep)) for c in collect.chunks]


class _Cycle:
    """An object in a reference cycle: only the garbage collector frees it."""

    def __init__(self):
        self.me = self


def test_the_loop_leaves_the_objects_before_it_out_of_collections_and_still_collects_its_own(tmp_path):
    """During the loop the objects alive before it are frozen (gc.freeze), a cycle made in the loop is still
    collected, and afterwards nothing is left frozen; a caller's own frozen objects stay frozen."""
    import gc
    import weakref

    class Probe(Collect):
        def __init__(self):
            super().__init__()
            self.frozen, self.collected = [], []

        def on_chunk(self, chunk):
            super().on_chunk(chunk)
            self.frozen.append(gc.get_freeze_count())
            ref = weakref.ref(_Cycle())
            gc.collect()
            self.collected.append(ref() is None)

    assert gc.get_freeze_count() == 0
    off = ["output.mcap=false", "output.video=false", "output.plots=false", "trajectory.trace_speed=0.2"]
    probe = Probe()
    run_scenario(load_scenario("circle", off), tmp_path / "a", progress=False, record=False, extra_subscribers=[probe])
    assert probe.frozen and min(probe.frozen) > 1000  # the model, the plan, the libraries
    assert all(probe.collected)
    assert gc.get_freeze_count() == 0
    gc.freeze()
    try:
        mine = gc.get_freeze_count()
        run_scenario(load_scenario("circle", off), tmp_path / "b", progress=False, record=False)
        assert gc.get_freeze_count() > 0.9 * mine  # not unfrozen (a frozen object freed meanwhile leaves the count)
    finally:
        gc.unfreeze()


# ----------------------------------------------------------------------------- supervisor mode


def _circle_plan(*overrides):
    loaded = load_scenario("circle", list(overrides))
    scenario = loaded.scenario
    robot = load_sawyer()
    path = build_task_path(scenario, loaded.base_dir)
    plan = plan_path(robot, path, scenario.ik, scenario.trajectory, progress=False)
    return robot, scenario, plan


def _simulate(robot, scenario, plan, subscribers=()):
    plant = build_plant(robot.spec, robot.ee_site, robot.effort_limits, plan.waypoint_q[0], scenario.control)
    context = SimContext(robot=robot, model=plant.model, plan=plan, scenario=scenario, timestep=plant.timestep,
                         mode=scenario.control.mode)
    return simulate(plant, plan, scenario.control, scenario.sim, context, subscribers)


def test_supervisor_reaches_every_coins_waypoint_in_order(tmp_path):
    result, collect = _run("coins", tmp_path, "control.mode=supervisor")
    s = result.summary
    assert s["ok"], s["reason"]
    assert s["supervisor"]["reached"] == s["supervisor"]["waypoints"] == len(result.plan.task_path.position)
    assert s["supervisor"]["in_order"]
    tolerance = load_scenario("coins").scenario.control.supervisor.position_tolerance
    errors = [e.detail["error_mm"] for e in collect.events if e.kind == "waypoint_reached"]
    assert max(errors) <= tolerance * 1e3
    assert result.outcome.reached == s["supervisor"]["reached"]
    # as in trajectory mode, a boundary starts when its first trace waypoint is reached, not when the move to it does
    starts = [k for k, e in enumerate(collect.events) if e.kind == "segment_start"]
    assert len(starts) == result.plan.task_path.n_segments
    for k in starts:
        before = collect.events[k - 1]
        assert before.kind == "waypoint_reached" and before.time == collect.events[k].time
    # the reference is smooth: no step in q_ref or its velocity between consecutive steps
    q_ref, qd_ref = collect.stack("q_ref"), collect.stack("qd_ref")
    dt = collect.context.timestep
    assert np.abs(np.diff(q_ref, axis=0)).max() <= np.abs(qd_ref).max() * dt * 1.01 + 1e-12


def test_supervisor_fails_naming_an_unreachable_waypoint():
    robot, scenario, plan = _circle_plan("control.mode=supervisor", "control.supervisor.timeout=0.3")
    path = plan.task_path
    moved = np.array(path.position)
    moved[60] += [0.0, 0.0, 0.01]  # the target is 1 cm above where its joint solution puts the tool
    bad_path = dataclasses.replace(path, position=moved)
    bad_plan = dataclasses.replace(plan, task_path=bad_path)
    collect = Collect()
    outcome = _simulate(robot, scenario, bad_plan, [collect])
    assert not outcome.ok
    assert "waypoint 60 " in outcome.reason and "not reached within 0.3 s" in outcome.reason
    reached = [e.detail["waypoint"] for e in collect.events if e.kind == "waypoint_reached"]
    assert reached == list(range(60))


# ----------------------------------------------------------------------------- the CLI


def test_run_cli_writes_summary_and_resolved_scenario(tmp_path):
    out = tmp_path / "run"
    result = run_cli("run", "circle", "--out", str(out), "--quiet", "--set", "output.mcap=false",
                     "--set", "output.video=false", "--set", "output.plots=false")
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    for key in ("tracking.rms_mm", "tracking.max_mm", "trace.rms_mm", "trace.max_mm", "trace.hausdorff_mm",
                "orientation.max_deg", "ik.waypoints", "ik.failed", "torque.peak_ratio", "torque.saturated_steps",
                "sim.steps", "sim.time_s", "sim.wall_s", "sim.warnings"):
        section, name = key.split(".")
        assert name in summary[section], key
    # the printout for people (at most 15 lines; --verbose: every key, as summary.json has them)
    assert f"tracking: {summary['tracking']['rms_mm']:.3g} mm rms" in result.stdout
    assert len(result.stdout.strip().splitlines()) <= 15
    reloaded = load_scenario(out / "scenario.toml")
    assert reloaded.scenario == load_scenario("circle", ["output.mcap=false", "output.video=false",
                                                         "output.plots=false"]).scenario


def test_run_cli_bad_scenario_key_is_one_line_exit_2(tmp_path):
    result = run_cli("run", "circle", "--out", str(tmp_path / "x"), "--set", "control.gain=3")
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert "control.gain" in result.stderr and "valid keys here" in result.stderr
    assert "natural_frequency" in result.stderr
    assert not (tmp_path / "x").exists()


def test_run_cli_divergence_exits_1_and_keeps_what_was_simulated(tmp_path):
    out = tmp_path / "diverged"
    result = run_cli("run", "circle", "--out", str(out), "--quiet", "--set", "sim.timestep=0.01",
                     "--set", "control.natural_frequency=2000", "--set", "output.video=false",
                     "--set", "output.plots=false", "--set", "output.mcap=false")
    assert result.returncode == 1, result.stderr
    assert "run failed" in result.stderr and "Traceback" not in result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] is False and summary["reason"]


def test_output_paths_that_cannot_be_written_are_one_line(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    result = run_cli("run", "circle", "--out", str(blocker), "--quiet")
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert str(blocker) in result.stderr and "not a folder" in result.stderr
    folder = tmp_path / "a_folder"
    folder.mkdir()
    result = run_cli("waypoints", "circle", "-o", str(folder))
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "is a folder" in result.stderr and "Traceback" not in result.stderr


def test_a_path_of_one_repeated_pose_is_bad_input(tmp_path):
    table = tmp_path / "same.csv"
    table.write_text("x,y,z\n0.6,0.0,0.2\n0.6,0.0,0.2\n0.6,0.0,0.2\n")
    result = run_cli("plan", "circle", "-o", str(tmp_path / "plan.npz"), "--set", "source.kind=csv",
                     "--set", f"source.csv={table}", "--set", "mapping.hover_height=0",
                     "--set", "mapping.approach_points=0")
    errors = [line for line in result.stderr.splitlines() if line.startswith("sawyer-trace: error")]
    assert result.returncode == 2 and len(errors) == 1 and "Traceback" not in result.stderr, result.stderr
    assert "same pose" in errors[0] and not (tmp_path / "plan.npz").exists()


def test_the_default_exact_plan_is_traced_within_a_tenth_of_a_millimetre(circle, coins):
    """issue 22: the default trajectory (kind = "exact", acceleration_limit 3 rad/s²) plans the trace within
    0.05 mm of the shape and the closed loop executes it within 0.1 mm (coins: 0.112 mm at 4 rad/s²)."""
    for result, _ in (circle, coins):
        trace = result.summary["trace"]
        assert trace["plan_max_mm"] <= 0.05
        assert trace["max_mm"] <= 0.1
