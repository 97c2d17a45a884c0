"""Recordings of real closed-loop runs (`sawyer-trace run`, the short circle): what a user opens.

* run.mcap reads with the `mcap` reader and with @mcap/core under Node (installed from the npm
  registry into tests/.node/ by the fixture): every channel with its schema, counts equal to the
  Statistics record, CRCs valid, log times = simulation times;
* composing /tf (with /tf_static) reproduces MuJoCo's body poses (xpos, xquat) to 1e-9, MuJoCo run
  here on the recorded joint positions;
* two runs give byte-identical files; a run interrupted with SIGINT leaves a valid, shorter MCAP;
* video.mp4: frame count = duration x fps, the size asked for, h264, yuv420p;
* plots exist, are not blank, and the X-Y plot's traced path lies on the drawn boundary.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import av
import mujoco
import numpy as np
import pytest
from conftest import REPO, run_cli
from matplotlib.image import imread
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from sawyer_trace.model import load_sawyer
from sawyer_trace.record.reader import JsonDecoderFactory, load_recording

SHORT = ["--set", "source.shape.radius=0.02", "--set", "mapping.approach_height=0.03", "--set",
         "mapping.approach_points=5", "--set", "sim.settle_time=0.1"]
VIDEO = ["--set", "output.width=160", "--set", "output.height=120", "--set", "output.fps=10"]
NODE_DIR = REPO / "tests" / ".node"


def _gl_available() -> str | None:
    from sawyer_trace.errors import UserError
    from sawyer_trace.record.video.gl import probe_gl

    try:
        probe_gl()
    except UserError as error:
        return str(error)
    return None


@pytest.fixture(scope="module")
def video_args():
    reason = _gl_available()
    return VIDEO if reason is None else ["--set", "output.video=false"]


def _run(out: Path, extra=()) -> subprocess.CompletedProcess:
    result = run_cli("run", "circle", "--out", str(out), "--quiet", *SHORT, *extra)
    assert result.returncode == 0, result.stderr
    return result


@pytest.fixture(scope="module")
def runs(tmp_path_factory, video_args):
    base = tmp_path_factory.mktemp("e2e")
    (base / "a.stdout").write_text(_run(base / "a", video_args).stdout)
    _run(base / "b", video_args)
    return base / "a", base / "b"


@pytest.fixture(scope="module")
def pen_run(tmp_path_factory):
    """A short draw-circle run (the pen), recordings but the video and plots off; its printout beside it."""
    out = tmp_path_factory.mktemp("e2e_pen") / "run"
    result = run_cli("run", "draw-circle", "--out", str(out), "--quiet", "--set", "source.shape.radius=0.02",
                     "--set", "output.video=false", "--set", "output.plots=false")
    assert result.returncode == 0, result.stderr
    return out, result.stdout


def _report_names_the_files(out: Path, printed: str) -> None:
    lines = printed.strip().splitlines()
    assert 3 <= len(lines) <= 15, printed
    files, = [line for line in lines if line.startswith(f"files in {out}/: ")]
    named = files.split(": ", 1)[1].split(", ")
    on_disk = sorted(p.name + ("/" if p.is_dir() else "") for p in out.iterdir())
    assert sorted(n.split(" ")[0] for n in named) == on_disk  # every file written, nothing else
    assert any(line.startswith("shape error: ") for line in lines) and any(line.startswith("time: ") for line in lines)


def test_the_printout_is_short_and_names_the_files(runs, pen_run):
    """`run` prints at most 15 lines naming every file it wrote (the circle, the pen's draw-circle), with the
    pen its force error, coverage and gaps; `--verbose` is not needed for the figures that matter."""
    run_dir, _ = runs
    printed = (run_dir.parent / "a.stdout").read_text()
    _report_names_the_files(run_dir, printed)
    assert "pen:" not in printed and "tracking: " in printed
    out, printed = pen_run
    _report_names_the_files(out, printed)
    pen, = [line for line in printed.splitlines() if line.startswith("pen: ")]
    summary = json.loads((out / "summary.json").read_text())["contact"]
    assert f"{summary['force_rms_error_n']:.3g} N rms" in pen and "gap" in pen and "covers" in pen


@pytest.mark.parametrize("scene", sorted(p.stem for p in (REPO / "scenes").glob("*.toml")))
def test_the_printout_fits_for_every_embedded_scene(scene, runs, pen_run):
    """Every embedded scene's report, from a real run's summary of its kind (pen or not), at its longest (the
    run failed and every warning raised): at most 15 lines, what was traced first, the files named."""
    from sawyer_trace.runner import REPORT_LINES, run_report
    from sawyer_trace.scenario import load_scenario

    scenario = load_scenario(scene).scenario
    out = pen_run[0] if scenario.tool.kind == "pen" else runs[0]
    summary = json.loads((out / "summary.json").read_text())
    summary |= {"ok": False, "reason": "the state became non-finite near t = 1.000 s (diverged)"}
    summary["ik"] |= {"failed": 3}
    summary["sim"] |= {"warnings": 2}
    summary["torque"] |= {"saturated_steps": 5}
    if "contact" in summary:
        summary["contact"] |= {"over_limit_steps": 4}
    files = sorted(out.iterdir())
    text = run_report(summary, scenario, out_dir=out, files=files, wall_s=12.5, hint="view: ...")
    lines = text.splitlines()
    assert len(lines) <= REPORT_LINES == 15
    assert lines[0].startswith(f"{summary['scenario']}: ") and lines[1].startswith("FAILED: ")
    assert all(p.name in text for p in files) and lines[-1] == "view: ..."
    assert ("pen: " in text) == (scenario.tool.kind == "pen")


def _messages(path: Path):
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        summary = reader.get_summary()
        return summary, list(reader.iter_decoded_messages())


def test_mcap_reads_with_every_channel_counts_matching_statistics_and_sim_time(runs, video_args):
    run_dir, _ = runs
    summary, messages = _messages(run_dir / "run.mcap")
    schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    expected = {"/robot_description", "/tf", "/tf_static", "/robot", "/scene", "/joint_states", "/ee/pose",
                "/target/pose", "/tracking", "/events", "/trace", "/trace/so_far", "/reference/robot", "/reference/tf"}
    if video_args is VIDEO:
        expected |= {"/camera/front", "/camera/front/calibration"}
        assert schemas["/camera/front"] == "foxglove.CompressedVideo"
    assert set(schemas) == expected
    from sawyer_trace.record.layout import layout_topics  # the run's layout: only topics the file has, no pen's

    layout = layout_topics(json.loads((run_dir / "layout.json").read_text()))
    assert layout <= set(schemas) and "/ink" not in layout and "/trace" in layout
    assert schemas["/tf"] == "foxglove.FrameTransforms" and schemas["/robot_description"] == "std_msgs/String"
    counts: dict[int, int] = {}
    for _s, channel, _m, _d in messages:
        counts[channel.id] = counts.get(channel.id, 0) + 1
    assert counts == dict(summary.statistics.channel_message_counts)
    sim = json.loads((run_dir / "summary.json").read_text())["sim"]
    steps = sim["steps"]
    tf = [m.log_time for _s, c, m, _d in messages if c.topic == "/tf"]
    assert tf == [k * 20_000_000 for k in range(math.ceil(steps / 20))]  # 50 Hz of simulated time, from t = 0
    assert summary.statistics.message_end_time <= round(sim["time_s"] * 1e9)
    for _s, channel, message, decoded in messages:  # every header stamp is the log time
        if channel.topic in ("/joint_states", "/ee/pose", "/target/pose"):
            assert decoded.timestamp.seconds * 10**9 + decoded.timestamp.nanos == message.log_time


@pytest.fixture(scope="module")
def node_reader():
    node, npm = shutil.which("node"), shutil.which("npm")
    if not node or not npm:
        pytest.skip("node and npm are needed for the independent @mcap/core reader (not found on PATH)")
    modules = NODE_DIR / "node_modules"
    if not all((modules / name).is_dir() for name in ("@mcap/core", "fzstd", "lz4js")):
        NODE_DIR.mkdir(parents=True, exist_ok=True)
        result = subprocess.run([npm, "install", "--no-audit", "--no-fund", "--no-save", "--prefix", str(NODE_DIR),
                                 "@mcap/core@^2", "fzstd@^0.1", "lz4js@^0.2"], capture_output=True, text=True,
                                timeout=300)
        assert result.returncode == 0, f"npm install @mcap/core fzstd lz4js failed: {result.stderr[-2000:]}"
    script = REPO / "tests" / "js" / "read_mcap.mjs"

    def read(path: Path) -> dict:
        result = subprocess.run([node, str(script), str(path)], capture_output=True, text=True, timeout=120,
                                env={**os.environ, "MCAP_NODE_MODULES": str(NODE_DIR / "node_modules")})
        report = json.loads(result.stdout)
        assert result.returncode == 0 if report["ok"] else result.returncode in (1, 2)  # 2: unreadable
        return report
    return read


def test_independent_node_reader_agrees(runs, node_reader):
    run_dir, _ = runs
    report = node_reader(run_dir / "run.mcap")
    assert report["ok"], report["failures"]
    assert report["dataCrcOk"] is True and report["summaryCrcOk"] is True
    rec = load_recording(run_dir / "run.mcap")
    assert {t: v["count"] for t, v in report["topics"].items()} == {t: c.count for t, c in rec.channels.items()}
    assert {t: v["schema"] for t, v in report["topics"].items()} == {t: c.schema for t, c in rec.channels.items()}
    assert report["messageCount"] == rec.message_count
    assert report["attachments"] == 1
    assert report["metadata"] == ["scenario", "versions", "outcome", "summary"]


def test_node_reader_rejects_a_truncated_file(runs, node_reader, tmp_path):
    data = (runs[0] / "run.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    assert node_reader(cut)["ok"] is False


def _matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat_wxyz, dtype=float))
    return out.reshape(3, 3)


def test_composed_tf_reproduces_mujoco_body_poses(runs):
    run_dir, _ = runs
    rec = load_recording(run_dir / "run.mcap")
    model = load_sawyer().model
    data = mujoco.MjData(model)
    joint_index = {round(t * 1e9): i for i, t in enumerate(rec.joints.time)}
    parents = {c: p for p, c in rec.tf_static.edges}
    parents.update({c: p for p, c in rec.tf.edges})
    static = {c: (rec.tf_static.translation[-1, e], rec.tf_static.quat[-1, e])
              for e, (_p, c) in enumerate(rec.tf_static.edges)}
    checked = 0
    for i, t in enumerate(rec.tf.time):
        j = joint_index.get(round(t * 1e9))
        if j is None:
            continue
        moving = {c: (rec.tf.translation[i, e], rec.tf.quat[i, e]) for e, (_p, c) in enumerate(rec.tf.edges)}
        data.qpos[:] = rec.joints.position[j]
        mujoco.mj_kinematics(model, data)
        for b in range(1, model.nbody):
            frame, position, rotation = model.body(b).name, np.zeros(3), np.eye(3)
            chain = []
            while frame != "world":
                chain.append(moving.get(frame) or static[frame])
                frame = parents[frame]
            for translation, quat in reversed(chain):  # world -> ... -> body, with rotation matrices
                position = position + rotation @ translation
                rotation = rotation @ _matrix(quat)
            np.testing.assert_allclose(position, data.xpos[b], atol=1e-9, rtol=0)
            np.testing.assert_allclose(rotation, _matrix(data.xquat[b]), atol=1e-9, rtol=0)
        checked += 1
    assert checked >= 50


def test_camera_frames_are_in_log_time_order_with_the_other_channels(runs, video_args):
    """The video renders behind the run; run.mcap still holds the camera's messages where their log times put
    them among the others (file order, not the index's)."""
    if video_args is not VIDEO:
        pytest.skip(f"no offscreen OpenGL here: {_gl_available()}")
    run_dir, _ = runs
    with open(run_dir / "run.mcap", "rb") as handle:
        order = [(c.topic, m.log_time) for _s, c, m in make_reader(handle).iter_messages(log_time_order=False)]
    frames = [i for i, (topic, _t) in enumerate(order) if topic == "/camera/front"]
    assert len(frames) > 10
    for i in frames:  # every message before a frame is at most as late as it, every one after later
        assert max(t for _topic, t in order[:i + 1]) == order[i][1]
        assert all(t > order[i][1] for _topic, t in order[i + 1:i + 200] if _topic != "/camera/front")


def test_two_runs_give_identical_bytes(runs):
    a, b = runs
    assert (a / "run.mcap").read_bytes() == (b / "run.mcap").read_bytes()
    if (a / "video.mp4").exists():
        assert (a / "video.mp4").read_bytes() == (b / "video.mp4").read_bytes()


def test_video_has_duration_times_fps_frames_of_the_asked_size(runs, video_args):
    if video_args is not VIDEO:
        pytest.skip(f"no offscreen OpenGL here: {_gl_available()}")
    run_dir, _ = runs
    sim_time = json.loads((run_dir / "summary.json").read_text())["sim"]["time_s"]
    with av.open(str(run_dir / "video.mp4")) as container:
        stream = container.streams.video[0]
        assert (stream.codec_context.name, stream.codec_context.pix_fmt) == ("h264", "yuv420p")
        frames = [f for f in container.decode(video=0)]
    assert len(frames) == math.ceil(sim_time * 10 - 1e-9)  # duration x fps, the last part-frame included
    assert abs(len(frames) - sim_time * 10) < 1
    assert {(f.width, f.height) for f in frames} == {(160, 120)}
    assert load_recording(run_dir / "run.mcap").channels["/camera/front"].count == len(frames)


def test_plots_exist_are_not_blank_and_the_traced_path_lies_on_the_boundary(runs):
    run_dir, _ = runs
    names = sorted(p.name for p in (run_dir / "plots").iterdir())
    assert names == ["joint_torques.png", "path_xy.png", "tracking_error.png"]
    for name in names:
        image = imread(run_dir / "plots" / name)[..., :3]
        assert image.std() > 0.05
    image = (imread(run_dir / "plots" / "path_xy.png")[..., :3] * 255).astype(int)
    red = (np.abs(image - [214, 39, 40]).max(axis=2) < 50)  # the traced path
    blue = (np.abs(image - [31, 95, 191]).max(axis=2) < 60)  # the boundary
    rows, cols = np.nonzero(red)
    legend = image.shape[0] // 2 - 60, image.shape[0] // 2 + 60  # the legend's sample lines sit mid-plot
    assert len(rows) > 500
    near = [blue[max(0, r - 3):r + 4, max(0, c - 3):c + 4].any() for r, c in zip(rows[::7], cols[::7])
            if not (legend[0] < r < legend[1] and abs(c - image.shape[1] // 2) < 90)]
    assert np.mean(near) > 0.97


def test_sigint_halfway_leaves_a_valid_shorter_mcap(tmp_path):
    out = tmp_path / "interrupted"
    args = [sys.executable, "-m", "sawyer_trace.cli", "run", "circle", "--out", str(out), "--quiet",
            "--set", "output.width=320", "--set", "output.height=240", "--set", "output.plots=false",
            "--set", "sim.settle_time=120"]  # long enough to be caught running even without video
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 120
    started = None
    while time.monotonic() < deadline and process.poll() is None:
        partial = list(out.glob(".run.mcap.*.part")) if out.exists() else []
        if partial and started is None:
            started = time.monotonic()  # the recorder has opened its file: the loop is running
        if started is not None and time.monotonic() - started > 3.0:  # several chunks in, even on a busy machine
            break
        time.sleep(0.02)
    assert process.poll() is None, f"the run ended before it could be interrupted: {process.communicate()}"
    process.send_signal(signal.SIGINT)
    _stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert not list(out.glob(".*.part")), "temporary files left behind"
    assert not (out / "summary.json").exists()
    summary, messages = _messages(out / "run.mcap")
    assert summary.statistics.message_count == len(messages) > 0
    rec = load_recording(out / "run.mcap")
    assert rec.channels["/tf"].count == len(rec.tf.time)
    assert 0.1 < rec.end_time < 100.0  # stopped part-way through the 125 s run
    assert "summary" not in rec.metadata
    if (out / "video.mp4").exists():
        with av.open(str(out / "video.mp4")) as container:
            assert sum(1 for _ in container.decode(video=0)) == rec.channels["/camera/front"].count
