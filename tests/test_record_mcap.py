"""run.mcap, the recorder alone: fed the planned circle as if it were measured (record_support.py).

What is checked against what:
* the hand-compiled protobuf encodings (record/wire.py) against foxglove-sdk's own encoder, both
  decoded by the protobuf runtime;
* every channel, schema and count against the file's Statistics record, read by the `mcap` reader;
* log times against the simulation times of the rows, and against each message's own timestamp;
* the reader's arrays against the rows fed in; the metadata against the summary handed to close();
* a recorder closed mid-run (as on SIGINT) leaves a complete file; identical input, identical bytes.
End-to-end checks with the closed loop are in test_record_e2e.py.
"""

from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest
from conftest import run_cli
from foxglove.messages import (
    FrameTransform,
    FrameTransforms,
    JointState,
    JointStates,
    Pose,
    PoseInFrame,
    Quaternion,
    Timestamp,
    Vector3,
)
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from record_support import circle_plan, feed, planned_run

from sawyer_trace.cores import Parallelism
from sawyer_trace.model import load_sawyer
from sawyer_trace.record import recorders as recorders_module
from sawyer_trace.record import wire
from sawyer_trace.record.base import layout_path
from sawyer_trace.record.mcap import McapRecorder
from sawyer_trace.record.mcap.metadata import summary_record
from sawyer_trace.record.reader import JsonDecoderFactory, load_recording
from sawyer_trace.record.recorders import make_recorders
from sawyer_trace.record.sampling import ArcSelector, RateSelector

DURATION = 1.5  # s of the planned circle fed to the recorder

EXPECTED = {  # topic -> schema name, for a run without video of a parametric shape
    "/robot_description": "std_msgs/String", "/tf": "foxglove.FrameTransforms",
    "/tf_static": "foxglove.FrameTransforms", "/robot": "foxglove.SceneUpdate", "/scene": "foxglove.SceneUpdate",
    "/joint_states": "foxglove.JointStates", "/ee/pose": "foxglove.PoseInFrame",
    "/target/pose": "foxglove.PoseInFrame", "/tracking": "sawyer_trace.Tracking", "/events": "sawyer_trace/Event",
    "/trace": "foxglove.SceneUpdate", "/reference/robot": "foxglove.SceneUpdate",
    "/reference/tf": "foxglove.FrameTransforms", "/trace/so_far": "foxglove.SceneUpdate",
}


@pytest.fixture(scope="module")
def planned():
    loaded, plan = circle_plan()
    output = dataclasses.replace(loaded.scenario.output, video=False, plots=False)
    scenario = dataclasses.replace(loaded.scenario, output=output)
    return scenario, planned_run(scenario, plan, load_sawyer(), DURATION, reference_offset=REFERENCE_OFFSET)


REFERENCE_OFFSET = (1e-4, -2e-4, 3e-4)  # m: the tracking error fed in, measured minus reference
SUMMARY = {"ok": True, "tracking": {"rms_mm": 0.02, "max_mm": 0.05}, "sim": {"steps": 1500, "wall_s": 0.123,
                                                                              "real_time_factor": 12.0}}


@pytest.fixture(scope="module")
def recording(planned, tmp_path_factory):
    scenario, run = planned
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    files = feed([McapRecorder(path, scenario.output, scenario)], run, SUMMARY)
    assert files == [path, path.with_name("layout.json")]
    return path


def _message_class(schema_data: bytes, name: str):
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


@pytest.mark.parametrize("ns", [0, 127, 128, 16_383, 16_384, 999_999_999, 1_000_000_000, 200_123_456_789])
def test_wire_encodings_decode_like_foxglove_sdk(ns):
    rng = np.random.default_rng(ns % 1000)
    sec, nsec = ns // 1_000_000_000, ns % 1_000_000_000
    stamp = Timestamp(sec=sec, nsec=nsec)
    edges = (("base", "right_l0"), ("right_l0", "right_l1"))
    tf = rng.normal(size=(1, 14))
    sdk = FrameTransforms(transforms=[FrameTransform(
        timestamp=stamp, parent_frame_id=p, child_frame_id=c,
        translation=Vector3(x=tf[0, 7 * e], y=tf[0, 7 * e + 1], z=tf[0, 7 * e + 2]),
        rotation=Quaternion(x=tf[0, 7 * e + 3], y=tf[0, 7 * e + 4], z=tf[0, 7 * e + 5], w=tf[0, 7 * e + 6]))
        for e, (p, c) in enumerate(edges)])
    names = ("right_j0", "head_pan")
    js = rng.normal(size=(1, 6))
    sdk_js = JointStates(timestamp=stamp, joints=[JointState(name=n, position=js[0, 3 * j], velocity=js[0, 3 * j + 1],
                                                             effort=js[0, 3 * j + 2]) for j, n in enumerate(names)])
    pose = rng.normal(size=(1, 7))
    sdk_pose = PoseInFrame(timestamp=stamp, frame_id="world", pose=Pose(
        position=Vector3(x=pose[0, 0], y=pose[0, 1], z=pose[0, 2]),
        orientation=Quaternion(x=pose[0, 3], y=pose[0, 4], z=pose[0, 5], w=pose[0, 6])))
    cases = [(FrameTransforms, sdk, wire.frame_transforms(edges), tf), (JointStates, sdk_js, wire.joint_states(names),
                                                                        js),
             (PoseInFrame, sdk_pose, wire.pose_in_frame("world"), pose)]
    for cls, reference, encoder, values in cases:
        schema = cls.get_schema()
        message = _message_class(schema.data, schema.name)
        ours = encoder.encode(np.array([ns]), values)[0]
        assert message.FromString(ours) == message.FromString(reference.encode()), cls.__name__


@pytest.mark.parametrize("count", [0, 1, 250])
def test_line_strip_update_decodes_like_foxglove_sdk(count):
    from foxglove.messages import Color, LinePrimitive, LinePrimitiveLineType, Point3, SceneEntity, SceneUpdate

    points = np.random.default_rng(count).normal(size=(count, 3))
    rgba = (0.95, 0.1, 0.85, 1.0)
    reference = SceneUpdate(entities=[SceneEntity(
        timestamp=Timestamp(sec=3, nsec=200_000_000), frame_id="world", id="trace/7",
        lines=[LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=2.5, scale_invariant=True,
                             points=[Point3(x=x, y=y, z=z) for x, y, z in points.tolist()],
                             color=Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]))])])
    ours = wire.LineStripUpdate("world", 2.5, rgba, scale_invariant=True).encode(
        3_200_000_000, "trace/7", wire.line_points(points[:2]), wire.line_points(points[2:]))
    schema = SceneUpdate.get_schema()
    message = _message_class(schema.data, schema.name)
    assert message.FromString(ours) == message.FromString(reference.encode())


def test_varint_columns_match_scalar_varints():
    values = np.array([0, 1, 127, 128, 300, 16_383, 16_384, 2**28 - 1, 2**28, 999_999_999])
    widths = wire.varint_width(values)
    for v, w in zip(values.tolist(), widths.tolist()):
        assert bytes(wire.varint_columns(np.array([v]), w)[0]) == wire.varint(v)


def _read_all(path):
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        summary = reader.get_summary()
        messages = list(reader.iter_decoded_messages())
    return summary, messages


def test_channels_schemas_and_counts_match_statistics(recording):
    summary, messages = _read_all(recording)
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert topics == EXPECTED
    counted: dict[int, int] = {}
    for _schema, channel, _message, _decoded in messages:
        counted[channel.id] = counted.get(channel.id, 0) + 1
    assert counted == dict(summary.statistics.channel_message_counts)
    assert summary.statistics.message_count == len(messages)
    by_topic = {summary.channels[cid].topic: n for cid, n in counted.items()}
    steps = int(round(DURATION * 1000))
    assert by_topic["/tf"] == steps // 20  # 50 Hz on a 1 kHz run
    assert by_topic["/joint_states"] == steps // 20  # 50 Hz
    assert by_topic["/robot"] == by_topic["/tf_static"] == int(np.ceil(DURATION))  # t = 0 and every second
    assert by_topic["/reference/robot"] == by_topic["/robot"]
    assert by_topic["/reference/tf"] == by_topic["/tf"]  # output.reference_rate: as /tf, at the same instants


def test_log_times_are_simulation_times(recording, planned):
    _scenario, run = planned
    times = np.concatenate([c.time for c in run.chunks])
    _summary, messages = _read_all(recording)
    by_topic: dict[str, list] = {}
    for _schema, channel, message, decoded in messages:
        by_topic.setdefault(channel.topic, []).append((message.log_time, decoded))
        stamp = None
        if hasattr(decoded, "transforms"):
            stamp = decoded.transforms[0].timestamp
        elif hasattr(decoded, "timestamp") and not isinstance(decoded, dict):
            stamp = decoded.timestamp
        elif hasattr(decoded, "entities"):
            stamp = decoded.entities[0].timestamp
        elif isinstance(decoded, dict) and "timestamp" in decoded:
            stamp = decoded["timestamp"]
        if stamp is not None:
            sec, nsec = (stamp["sec"], stamp["nsec"]) if isinstance(stamp, dict) else (stamp.seconds, stamp.nanos)
            assert sec * 1_000_000_000 + nsec == message.log_time, channel.topic
    tf_times = np.array([t for t, _ in by_topic["/tf"]])
    np.testing.assert_array_equal(tf_times, np.round(times[::20] * 1e9).astype(np.int64))
    event_times = [t for t, _ in by_topic["/events"]]
    assert event_times == [int(round(e.time * 1e9)) for e in sorted(run.events, key=lambda e: e.time)]


def test_reader_returns_the_rows_fed_in(recording, planned):
    _scenario, run = planned
    rows = {name: np.concatenate([getattr(c, name) for c in run.chunks]) for name in
            ("time", "qpos", "qvel", "torque", "ee_pos", "ee_quat", "target_pos", "waypoint")}
    rec = load_recording(recording)
    every = slice(None, None, 20)  # 50 Hz on a 1 kHz run
    ns = lambda t: np.round(np.asarray(t) * 1e9).astype(np.int64)  # noqa: E731 - log times are integer ns
    np.testing.assert_array_equal(ns(rec.joints.time), ns(rows["time"][every]))
    np.testing.assert_array_equal(rec.joints.position, rows["qpos"][every])
    np.testing.assert_array_equal(rec.joints.velocity, rows["qvel"][every])
    np.testing.assert_array_equal(rec.joints.effort, rows["torque"][every])
    np.testing.assert_array_equal(rec.ee.position, rows["ee_pos"][every])
    np.testing.assert_array_equal(rec.ee.quat, rows["ee_quat"][every])
    np.testing.assert_array_equal(rec.target.position, rows["target_pos"][every])
    np.testing.assert_array_equal(rec.tracking["waypoint"], rows["waypoint"][every])
    # the tracking error fed in is a known constant offset
    error = rec.tracking["error"]
    np.testing.assert_allclose(error, np.broadcast_to(REFERENCE_OFFSET, error.shape), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.tracking["error_norm"], np.linalg.norm(REFERENCE_OFFSET), rtol=0, atol=1e-12)
    assert rec.joints.names == load_sawyer().joint_names
    # the trace, its increments joined: the end effector every trace_spacing of path (ArcSelector) and at
    # every message (5 Hz), in order, from the first row to the last message's
    picked = set(ArcSelector(0.001).select(rows["ee_pos"]).tolist())
    messages = RateSelector(5.0).select(rows["time"])
    picked = sorted((picked | set(messages.tolist())) & set(range(messages[-1] + 1)))
    np.testing.assert_array_equal(rec.trace, rows["ee_pos"][picked])
    assert len(rec.trace) > 10
    assert rec.robot_description == load_sawyer().urdf_text
    assert rec.attachments["robot_description.urdf"].decode() == load_sawyer().urdf_text


def test_trace_so_far_is_the_joined_increments_up_to_its_time(planned, tmp_path):
    """/trace/so_far, every snapshot_period s: the increments of /trace up to the same message, joined (what a
    viewer that seeks to any time shows of the path, up to the snapshot before it), ending at the end effector
    of that instant; and a last one at the end of the run, the whole trace."""
    scenario, run = planned
    output = dataclasses.replace(scenario.output, snapshot_period=0.5)
    path = tmp_path / "run.mcap"
    feed([McapRecorder(path, output, dataclasses.replace(scenario, output=output))], run, SUMMARY)
    rec = load_recording(path)
    times = np.concatenate([c.time for c in run.chunks])
    ee_pos = np.concatenate([c.ee_pos for c in run.chunks])
    messages = np.arange(0.0, times[-1] + 1e-9, 0.2)  # /trace at 5 Hz
    expected = [messages[messages >= j * 0.5 - 1e-9][0] for j in range(int(times[-1] / 0.5) + 1)
                if (messages >= j * 0.5 - 1e-9).any()]  # the first message on or after 0, 0.5, 1.0, ...
    *periodic, (end, whole) = rec.trace_so_far  # and one at the end: every piece sent, joined
    assert [t for t, _ in periodic] == pytest.approx(expected, abs=1e-9) and expected[-1] < messages[-1]
    assert len(expected) >= 3 and end == pytest.approx(times[-1], abs=1e-9)
    for t, points in periodic:
        np.testing.assert_array_equal(points, rec.trace[:len(points)])
        np.testing.assert_array_equal(points[-1], ee_pos[int(round(t * 1000))])
        assert len(points) < len(rec.trace)
    np.testing.assert_array_equal(whole, rec.trace)


def test_metadata_holds_scenario_versions_and_summary_without_wall_clock(recording):
    rec = load_recording(recording)
    assert set(rec.metadata) == {"scenario", "versions", "outcome", "summary"}
    assert rec.metadata["scenario"]["name"] == "circle"
    assert 'kind = "circle"' in rec.metadata["scenario"]["toml"]
    assert set(rec.metadata["versions"]) >= {"sawyer-trace", "mujoco", "mink"}
    assert rec.summary == {"ok": True, "tracking": {"rms_mm": 0.02, "max_mm": 0.05}, "sim": {"steps": 1500}}
    assert summary_record({"a": {"b_wall_s": 1.0, "c": [1, 2]}, "real_time_factor": 3.0}) == {"a.c": "[1, 2]"}


def test_identical_input_gives_identical_bytes(planned, recording, tmp_path):
    scenario, run = planned
    again = tmp_path / "run.mcap"
    feed([McapRecorder(again, scenario.output, scenario)], run, SUMMARY)
    assert again.read_bytes() == recording.read_bytes()
    for where in ("loop", "thread", "process"):  # on the loop's thread, on one of its own, in a forked process
        other = tmp_path / f"{where}.mcap"
        feed([McapRecorder(other, scenario.output, scenario, where=where)], run, SUMMARY)
        assert other.read_bytes() == recording.read_bytes(), where


def test_an_error_on_the_recording_thread_reaches_the_loop(planned, tmp_path):
    """A job that fails on the worker raises on the loop's thread (at a later chunk or at close); closing as
    the runner does after an error leaves a complete file or none, never a temporary one."""
    from sawyer_trace.record.reader import read_summary

    scenario, run = planned
    recorder = McapRecorder(tmp_path / "run.mcap", scenario.output, scenario, where="thread")
    recorder.on_start(run.context)
    broken = dataclasses.replace(run.chunks[0], qpos=run.chunks[0].qpos[:, :3])  # too few joints for the FK
    recorder.on_chunk(broken)
    with pytest.raises((ValueError, IndexError)):
        for chunk in run.chunks[1:]:
            recorder.on_chunk(chunk)
        recorder.close(None)
    recorder.close(None)  # what the runner does when the loop raised
    assert [p.name for p in tmp_path.iterdir()] in ([], ["run.mcap"])
    if (tmp_path / "run.mcap").exists():
        read_summary(tmp_path / "run.mcap")  # finished: summary section and statistics


def test_a_killed_recording_process_is_an_error_and_leaves_nothing(planned, tmp_path):
    """The forked recorder killed mid-run: the loop's next call raises RecordingProcessDied naming the file and
    the signal, the child's temporary file is removed, and closing afterwards writes nothing."""
    import os
    import signal

    from sawyer_trace.record.forked import RecordingProcessDied, can_fork

    if not can_fork():
        pytest.skip("no fork here")
    scenario, run = planned
    recorder = McapRecorder(tmp_path / "run.mcap", scenario.output, scenario, where="process")
    recorder.on_start(run.context)
    recorder.on_chunk(run.chunks[0])
    child = recorder._child._process
    os.kill(child.pid, signal.SIGKILL)
    child.join(10)
    with pytest.raises(RecordingProcessDied, match=r"run\.mcap: the recording process ended .*signal 9"):
        for chunk in run.chunks[1:]:
            recorder.on_chunk(chunk)
        recorder.close(None)
    assert recorder.close(None) == []
    assert list(tmp_path.iterdir()) == []


def test_closing_mid_run_leaves_a_complete_shorter_file(planned, tmp_path):
    scenario, run = planned
    path = tmp_path / "run.mcap"
    recorder = McapRecorder(path, scenario.output, scenario)
    recorder.on_start(run.context)
    for chunk in run.chunks[:3]:  # what an interrupted run has seen
        recorder.on_chunk(chunk)
    assert not path.exists()  # written beside it until closed
    assert recorder.close(None) == [path, tmp_path / "layout.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["layout.json", "run.mcap"]
    summary, messages = _read_all(path)
    assert summary.statistics.message_count == len(messages)
    assert summary.statistics.message_end_time == int(round(run.chunks[2].time[-1] * 1e9 // 1e7 * 1e7))
    assert "summary" not in load_recording(path).metadata


def test_close_before_start_writes_nothing(planned, tmp_path):
    scenario, _run = planned
    recorder = McapRecorder(tmp_path / "run.mcap", scenario.output, scenario)
    assert recorder.close(None) == []
    assert list(tmp_path.iterdir()) == []


def test_make_recorders_hands_the_runs_parallelism_on(planned, tmp_path, monkeypatch):
    """``parallel.pipeline`` says whether the MCAP recorder may fork a process of its own, ``video_workers``
    how many render workers the video starts (no GL needed: nothing is started here)."""
    scenario, _run = planned
    (alone,) = make_recorders(scenario, tmp_path, parallel=Parallelism(pipeline=False))
    assert isinstance(alone, McapRecorder) and not alone.may_fork and alone.resolved_where() == "loop"
    assert make_recorders(scenario, tmp_path)[0].may_fork  # the default: as a run without a sweep
    monkeypatch.setattr(recorders_module, "probe_gl", lambda: None)
    with_video = dataclasses.replace(scenario, output=dataclasses.replace(scenario.output, video=True))
    video, mcap = make_recorders(with_video, tmp_path, parallel=Parallelism(video_workers=3))
    assert video.workers == 3 and mcap.may_fork and mcap.camera == scenario.output.camera


def test_tf_reproduces_the_poses_fed_in(recording, planned):
    """/tf composed from the root gives the end-effector site pose that mj_kinematics gave the chunk."""
    _scenario, run = planned
    rec = load_recording(recording)
    rows = np.round(rec.tf.time * 1000).astype(int)  # the 1 kHz rows /tf was taken from
    ee_pos = np.concatenate([c.ee_pos for c in run.chunks])[rows]
    ee_quat = np.concatenate([c.ee_quat for c in run.chunks])[rows]
    for i in range(0, len(rec.tf.time), 11):
        pos, quat = rec.link_pose("right_hand", i)
        np.testing.assert_allclose(pos, ee_pos[i], atol=1e-9)
        assert abs(abs(np.dot(quat, ee_quat[i])) - 1.0) < 1e-9


def test_inspect_lists_channels_counts_and_metrics(recording):
    result = run_cli("inspect", str(recording))
    assert result.returncode == 0, result.stderr
    text = result.stdout
    counts = {c.topic: c.count for c in load_recording(recording).channels.values()}
    for topic, count in counts.items():
        line = next(ln for ln in text.splitlines() if ln.startswith(topic + " "))
        assert EXPECTED[topic] in line and f" {count} " in line
    assert "1.500 s of simulation time" in text  # the run_end event at 1500 steps x 1 ms
    assert "tracking.rms_mm" in text and "wall_s" not in text


def test_inspect_rejects_a_file_that_is_not_mcap_in_one_line(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    result = run_cli("inspect", str(bad))
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "not a readable MCAP file" in result.stderr


def test_image_scenario_records_the_source_image_and_the_surface(tmp_path, monkeypatch):
    """A 200x160 picture of two discs: /source/image is that picture with both boundaries drawn,
    /scene carries the image plane and the reference loops."""
    from sawyer_trace.control import build_plant
    from sawyer_trace.paths import build_task_path
    from sawyer_trace.plan import plan_path
    from sawyer_trace.scenario import load_scenario
    from sawyer_trace.world import add_tracing_surface

    picture = np.full((160, 200, 3), 40, np.uint8)
    cv2.circle(picture, (60, 80), 30, (230, 230, 230), -1)
    cv2.circle(picture, (145, 80), 25, (230, 230, 230), -1)
    image = tmp_path / "discs.png"
    cv2.imwrite(str(image), picture)
    loaded = load_scenario("coins", [f"source.image={image}", "mapping.approach_points=5", "output.video=false",
                                     "output.plots=false"])
    robot = load_sawyer()
    task_path = build_task_path(loaded.scenario, loaded.base_dir)
    plan = plan_path(robot, task_path, loaded.scenario.ik, loaded.scenario.trajectory, progress=False)
    spec = robot.spec.copy()
    add_tracing_surface(spec, loaded.scenario, task_path, image)
    plant = build_plant(spec, robot.ee_site, robot.effort_limits, plan.waypoint_q[0], loaded.scenario.control)
    recorders = make_recorders(loaded.scenario, tmp_path / "run")
    run = planned_run(loaded.scenario, plan, robot, 0.3)
    run.context = dataclasses.replace(run.context, model=plant.model)
    import sawyer_trace.paths.image as image_module

    def no_second_read(*_args, **_kwargs):
        raise AssertionError("the recorder read or segmented the image again")

    with monkeypatch.context() as patch:  # the picture and its boundaries come from the run's model and path
        for owner, name in ((image_module, "find_boundaries"), (cv2, "imread"), (np, "fromfile")):
            patch.setattr(owner, name, no_second_read)
        feed(recorders, run)
    with open(tmp_path / "run" / "run.mcap", "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        images = [d for _, c, _, d in reader.iter_decoded_messages(topics=["/source/image"])]
        scenes = [d for _, c, _, d in reader.iter_decoded_messages(topics=["/scene"])]
    assert len(images) == 1 and images[0].format == "png"
    shown = cv2.imdecode(np.frombuffer(images[0].data, np.uint8), cv2.IMREAD_COLOR)
    assert shown.shape == picture.shape
    drawn = np.any(shown != picture, axis=2)  # the boundary lines
    ring = np.zeros(picture.shape[:2], np.uint8)
    cv2.circle(ring, (60, 80), 30, 1, 3)
    cv2.circle(ring, (145, 80), 25, 1, 3)
    assert drawn.sum() > 2 * np.pi * 50 and np.all(ring[drawn] == 1)  # drawn on the discs' edges only
    ids = [e.id for e in scenes[0].entities]
    assert ids == ["surface", "path/desired", "path/reference"]
    surface = scenes[0].entities[0].triangles[0]
    colours = np.array([[c.r, c.g, c.b] for c in surface.colors])
    assert colours.max() > 0.85 and colours.min() < 0.2  # the bright discs on the dark ground
    assert len(scenes[0].entities[2].lines) == 2  # one loop per disc


#: The built-in panel types of Lichtblick 1.x (its panel catalog, packages/suite-base/src/panels/index.ts);
#: Foxglove uses the same type names for these panels.
VIEWER_PANEL_TYPES = {
    "3D", "DiagnosticStatusPanel", "DiagnosticSummary", "Image", "Indicator", "Gauge", "Teleop", "map", "Plot",
    "PieChart", "Publish", "CallService", "RawMessages", "RosOut", "StateTransitions", "Table", "TopicGraph",
    "SourceInfo", "GlobalVariableSliderPanel", "NodePlayground", "Tab", "PlaybackPerformance",
}


def _layout_panels(node) -> list[str]:
    """The panel ids the layout tree places (leaves of the split tree)."""
    if isinstance(node, str):
        return [node]
    return _layout_panels(node["first"]) + _layout_panels(node["second"])


def test_layout_shows_topics_the_recorder_writes(recording):
    """The run's layout.json (no pen, no camera here) and the shipped one (a pen, the front camera, a picture):
    valid JSON, every panel placed once and of a type the viewers have, titled where they read titles,
    only topics the recording has, the 3-D view on the drawing from in front of the robot."""
    from sawyer_trace.record.layout import layout_topics, run_layout

    from_run = json.loads(recording.with_name("layout.json").read_text())
    assert layout_topics(from_run) <= set(EXPECTED) and "/ink" not in layout_topics(from_run)
    shipped = json.loads(layout_path().read_text())
    every = set(EXPECTED) | {"/camera/front", "/camera/front/calibration", "/source/image", "/ink", "/ink/so_far",
                             "/contact/force"}
    assert shipped == run_layout(sorted(every), joint_names=load_sawyer().joint_names,
                                 hidden_frames=["front_optical"])  # the asset is the generator's
    for layout, written in ((from_run, set(EXPECTED)), (shipped, every)):
        panels = layout["configById"]
        assert sorted(_layout_panels(layout["layout"])) == sorted(panels)  # every panel placed once, none missing
        assert {key.split("!")[0] for key in panels} <= VIEWER_PANEL_TYPES
        assert layout_topics(layout) <= written
        for key, panel in panels.items():
            assert panel["foxglovePanelTitle"] == panel["lichtblickPanelTitle"] != "", key
            if key.split("!")[0] == "Image":  # the image panels preload the transforms (the viewer advises it)
                assert panel["scene"]["transforms"]["enablePreloading"] is True, key
        scene = panels["3D!sawyer"]
        # the 3D panel does not: while preloading, Lichtblick draws the arm and the ghost at the transforms
        # loaded so far, not at the seek's time (seen in Lichtblick 1.28.1)
        assert scene["scene"]["transforms"]["enablePreloading"] is False
        assert scene["topics"]["/robot"]["visible"] and scene["topics"]["/reference/robot"]["visible"]
        for topic in ("/target/pose", "/ee/pose"):  # pose arrows a few cm long (axisScale is in metres)
            assert 0.01 <= scene["topics"][topic]["axisScale"] <= 0.08
        assert scene["scene"]["transforms"]["axisScale"] <= 0.08
        # the camera looks at the tracing area (x 0.43..0.75 m, |y| < 0.22 m) from in front of the robot (the
        # viewer puts it at -sin(theta), -cos(theta) of its distance), above the tray
        camera = scene["cameraState"]
        target = camera["targetOffset"]
        assert 0.43 <= target[0] <= 0.75 and abs(target[1]) < 0.22 and camera["distance"] < 2.5
        assert -np.sin(np.radians(camera["thetaOffset"])) > 0.8 and 20 <= camera["phi"] <= 70
        names = load_sawyer().joint_names
        assert {s["label"] for s in panels["Plot!joints"]["paths"]} == set(names)
    assert shipped["configById"]["3D!sawyer"]["transforms"]["frame:front_optical"] == {"visible": False}
    assert shipped["configById"]["Image!camera"]["imageMode"] == {"imageTopic": "/camera/front",
                                                                  "calibrationTopic": "/camera/front/calibration"}
    assert {s["value"] for s in shipped["configById"]["Plot!force"]["paths"]} == {"/contact/force.force",
                                                                                   "/contact/force.setpoint"}
    assert shipped["configById"]["3D!sawyer"]["topics"]["/ink"] == {"visible": True}


def test_default_tf_rate_stays_below_the_viewer_warning():
    from sawyer_trace.scenario import OutputConfig

    assert OutputConfig().tf_rate <= 60  # Foxglove and Lichtblick flag topics above 60 Hz


def test_on_a_thread_of_its_own_only_that_thread_hands_messages_over():
    """``where = "thread"``: the loop's ``run()`` (after every batch) leaves the messages to the recording
    thread. When the loop's thread logged them too, the two deadlocked in foxglove-sdk's writer (its lock
    against the GIL its file's write needs), a hang in one bench run of ten."""
    import threading

    from sawyer_trace.record.mcap.scheduling import JobQueue

    jobs = JobQueue(threaded=True)
    writers: list[int] = []
    filled, release = threading.Event(), threading.Event()

    def job() -> None:  # a batch's messages collected, still on the recording thread
        jobs.pending.extend((lambda data, t: writers.append(threading.get_ident()), b"x", k) for k in range(100))
        filled.set()
        release.wait(5)

    jobs.submit(job)
    assert filled.wait(5)
    jobs.run()  # the loop's thread, at the end of a batch, while the recording thread holds messages
    release.set()
    jobs.drain()
    jobs.stop()
    assert len(writers) == 100 and threading.get_ident() not in writers


def test_trace_so_far_at_the_end_after_chunks_without_a_message(planned):
    """The last /trace/so_far holds every piece sent, also when the chunks after the last piece sent no
    message (here: chunks of 10 rows, /trace at 5 Hz, snapshots every 60 s)."""
    from sawyer_trace.record.mcap.encoding import TraceLine

    scenario, run = planned
    output = dataclasses.replace(scenario.output, snapshot_period=60.0)
    line = TraceLine(output)
    pieces = []
    for chunk in run.chunks:
        for a in range(0, len(chunk), 10):
            increments, _ = line.messages(dataclasses.replace(chunk, **{
                f.name: getattr(chunk, f.name)[a:a + 10] for f in dataclasses.fields(chunk)
                if isinstance(getattr(chunk, f.name), np.ndarray) and len(getattr(chunk, f.name)) == len(chunk)}))
            pieces += increments
    assert len(pieces) >= 3
    (data, ns), = line.last(10**9)
    assert ns == 10**9 and len(data) > len(pieces[-1][0])


def test_a_topic_is_marked_logged_by_its_rows_only_when_they_hold_a_message():
    """Topic.rows is the one place a message is logged: ``log``, ``log_many`` and ``log_interleaved`` go
    through it, so the channel list of the layout (``Channels.topics``) holds exactly the topics with a
    message, and the interleaved rows reach the job queue row by row."""
    import foxglove

    from sawyer_trace.record.mcap.channels import Topic, log_interleaved
    from sawyer_trace.record.mcap.scheduling import JobQueue

    jobs = JobQueue()
    ctx = foxglove.Context()
    schema = {"type": "object", "title": "t"}
    a, b, c, d = (Topic(f"/{name}", schema, ctx, jobs) for name in "abcd")
    a.log_many([], [])
    log_interleaved(jobs, (a, b), ([], []), [])
    assert not a.logged and not b.logged and jobs.pending == []
    log_interleaved(jobs, (a, b), ([b"a0", b"a1"], [b"b0", b"b1"]), [10, 20])
    c.log(b"c0", 30)
    assert a.logged and b.logged and c.logged and not d.logged
    assert [(w, data, t) for w, data, t in jobs.pending] == [
        (a.write, b"a0", 10), (b.write, b"b0", 10), (a.write, b"a1", 20), (b.write, b"b1", 20), (c.write, b"c0", 30)]


def test_the_ink_is_wider_than_the_lines_it_lies_on():
    """The viewers draw lines without depth writes, in an order of their own (Lichtblick 1.28.1 hid the ink under
    the reference outlines and the trace, which lie on it, and two coins' outlines over the trace): the widths
    nest, each wider than the one inside by at least half a pixel on each side (the ink by a pixel), so each
    shows along the edges of whichever is drawn last."""
    from sawyer_trace.record import scene_update
    from sawyer_trace.record.mcap.contact import INK_WIDTH_PX
    from sawyer_trace.record.mcap.encoding import TRACE_WIDTH_PX

    assert INK_WIDTH_PX - TRACE_WIDTH_PX >= 2.0 and TRACE_WIDTH_PX - scene_update.REFERENCE_WIDTH_PX >= 1.0
