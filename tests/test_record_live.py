"""`sawyer-trace run --live`: a Foxglove WebSocket client on 127.0.0.1 against the run command.

The client is written here with the `websockets` package from the protocol's spec (JSON
``advertise``/``subscribe``, binary message frames: opcode 1, uint32 subscription id, uint64 log
time, payload). foxglove-sdk 0.30's server accepts the subprotocol ``foxglove.sdk.v1`` (it
answers ``foxglove.websocket.v1`` with HTTP 400), and can answer a subscription to a channel it
has just advertised with "Unknown channel ID" (the client then subscribes again). What it receives
is checked against the run.mcap written alongside, decoded by the `mcap` reader; that file against a
run without --live.
"""

from __future__ import annotations

import asyncio
import json
import re
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import websockets
from conftest import REPO, run_cli
from foxglove.messages import FrameTransforms
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

RUN = ["circle", "--quiet", "--set", "output.video=false", "--set", "output.plots=false"]
SUBPROTOCOL = "foxglove.sdk.v1"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _port_open(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


async def _client(port: int, deadline: float, stop_after: int | None = None) -> tuple[dict, list]:
    """Connect (retrying until the server listens), subscribe to every advertised channel, collect
    ``(topic, log_time, payload)`` until the server goes away (or ``stop_after`` messages)."""
    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.05)
    assert ws.subprotocol == SUBPROTOCOL
    channels: dict[int, dict] = {}
    topic_of: dict[int, str] = {}
    channel_of: dict[int, int] = {}
    received = []
    try:
        async for frame in ws:
            if isinstance(frame, str):
                message = json.loads(frame)
                unknown = re.fullmatch(r"Unknown channel ID: (\d+)", message.get("message", ""))
                if message["op"] == "status" and unknown:
                    # foxglove-sdk 0.30 can advertise a channel a moment before it accepts subscriptions
                    # to it: subscribe again, as a client that saw the error would
                    await asyncio.sleep(0.05)
                    channel_id = int(unknown.group(1))
                    sid = next(s for s, c in channel_of.items() if c == channel_id)
                    again = [{"id": sid, "channelId": channel_id}]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": again}))
                if message["op"] == "advertise":
                    new = [c for c in message["channels"] if c["id"] not in channels]
                    subscriptions = []
                    for c in new:
                        channels[c["id"]] = c
                        sid = len(topic_of) + 1
                        topic_of[sid] = c["topic"]
                        channel_of[sid] = c["id"]
                        subscriptions.append({"id": sid, "channelId": c["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
            elif frame[0] == 1:  # message data
                sid, log_time = struct.unpack_from("<IQ", frame, 1)
                received.append((topic_of[sid], log_time, bytes(frame[13:])))
                if stop_after is not None and len(received) >= stop_after:
                    break
    except websockets.ConnectionClosed:
        pass
    finally:
        await ws.close()
    return {c["topic"]: c for c in channels.values()}, received


def _mcap_messages(path: Path) -> tuple[set[str], list[tuple[str, int, bytes]]]:
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        out = [(c.topic, m.log_time, bytes(m.data)) for _s, c, m in reader.iter_messages(log_time_order=False)]
    return {c.topic for c in summary.channels.values()}, out


def _frame_transforms_class():
    schema = FrameTransforms.get_schema()
    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def _poses(payload: bytes, cls) -> np.ndarray:
    msg = cls.FromString(payload)
    return np.array([[t.translation.x, t.translation.y, t.translation.z, t.rotation.x, t.rotation.y, t.rotation.z,
                      t.rotation.w] for t in msg.transforms])


def _start(args: list[str]) -> subprocess.Popen:
    script = Path(sys.executable).with_name("sawyer-trace")
    command = [str(script)] if script.is_file() else [sys.executable, "-m", "sawyer_trace.cli"]
    return subprocess.Popen([*command, *args], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_live_serves_the_recordings_channels_and_the_file_is_unchanged(tmp_path):
    port = _free_port()
    process = _start(["run", *RUN, "--out", str(tmp_path / "live"), "--live", "--port", str(port),
                      "--live-speed", "4"])
    try:
        advertised, received = asyncio.run(_client(port, time.monotonic() + 60))
        _out, err = process.communicate(timeout=120)
    finally:
        process.kill()
    assert process.returncode == 0, err
    assert f"live view on ws://127.0.0.1:{port}" in err
    assert not _port_open(port)  # nothing left listening

    topics, messages = _mcap_messages(tmp_path / "live" / "run.mcap")
    assert set(advertised) == topics
    in_file = {(t, lt, d) for t, lt, d in messages}
    assert all(m in in_file for m in received)  # every message served is a message of the file, byte for byte
    # the client connected during planning and subscribes when the run's channels appear (the first messages
    # wait for it); a subscription the server takes late can miss the first messages of that channel, the
    # latched ones are sent again
    assert {t for t, _lt, _d in received} == topics
    cls = _frame_transforms_class()
    served = {lt: _poses(d, cls) for t, lt, d in received if t == "/tf"}
    recorded = {lt: _poses(d, cls) for t, lt, d in messages if t == "/tf"}
    assert len(recorded) > 100 and len(served) >= 0.9 * len(recorded)
    for lt, poses in served.items():
        np.testing.assert_array_equal(poses, recorded[lt])
    last = max(recorded)
    assert last in served  # delivered to the end
    times = [lt for t, lt, _d in received if t == "/tf"]
    assert times == sorted(times)  # served in simulation-time order

    plain = run_cli("run", *RUN, "--out", str(tmp_path / "plain"))
    assert plain.returncode == 0, plain.stderr
    assert (tmp_path / "plain" / "run.mcap").read_bytes() == (tmp_path / "live" / "run.mcap").read_bytes()


def test_live_on_a_busy_port_is_one_line(tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        result = run_cli("run", *RUN, "--out", str(tmp_path / "run"), "--live", "--port", str(port))
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and f"cannot serve on 127.0.0.1:{port}" in result.stderr
    assert not (tmp_path / "run").exists()
    result = run_cli("run", *RUN, "--out", str(tmp_path / "run"), "--live", "--set", "output.mcap=false")
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "output.mcap" in result.stderr


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process")
def test_ctrl_c_stops_the_run_and_the_server(tmp_path):
    port = _free_port()
    process = _start(["run", *RUN, "--out", str(tmp_path / "run"), "--live", "--port", str(port),
                      "--live-speed", "0.5"])
    try:
        _advertised, received = asyncio.run(_client(port, time.monotonic() + 60, stop_after=200))
        assert len(received) == 200  # the run is under way, paced at half real time
        process.send_signal(signal.SIGINT)
        _out, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 130 and "interrupted" in err
    assert not _port_open(port)
    from sawyer_trace.record.reader import read_summary

    channels, count, _start_s, end = read_summary(tmp_path / "run" / "run.mcap")  # complete, shorter
    assert count > 0 and end < 5.0 and "/tf" in channels


PEN_VIDEO = ["draw-circle", "--quiet", "--set", "source.shape.radius=0.02", "--set", "output.plots=false",
             "--set", "output.width=160", "--set", "output.height=120", "--set", "output.fps=10"]


def test_live_serves_ink_force_and_timely_frames_and_the_files_do_not_depend_on_it(tmp_path, gl):
    """With the pen and video: a live client gets /ink and /contact/force (the file's messages, byte for
    byte), and each camera frame before anything logged more than a second of simulated time after it (the
    frames' lateness counted in simulated time: --live-speed 0, no wall clock); run.mcap and video.mp4 are
    the same bytes as a run without --live, rendered by one video worker instead of two."""
    port = _free_port()
    process = _start(["run", *PEN_VIDEO, "--out", str(tmp_path / "live"), "--live", "--port", str(port),
                      "--live-speed", "0", "--video-workers", "2"])
    try:
        _advertised, received = asyncio.run(_client(port, time.monotonic() + 60))
        _out, err = process.communicate(timeout=180)
    finally:
        process.kill()
    assert process.returncode == 0, err
    _topics, messages = _mcap_messages(tmp_path / "live" / "run.mcap")
    in_file = set(messages)
    served = {t for t, _lt, _d in received}
    assert {"/ink", "/contact/force", "/camera/front"} <= served
    assert all(m in in_file for m in received if m[0] in ("/ink", "/contact/force", "/camera/front"))
    latest = -1  # the newest log time of anything but the camera received so far
    frames = 0
    for topic, log_time, _data in received:
        if topic == "/camera/front":
            frames += 1
            assert latest - log_time <= 1_000_000_000, f"a frame {(latest - log_time) / 1e9:.2f} s late"
        else:
            latest = max(latest, log_time)
    assert frames > 20

    plain = run_cli("run", *PEN_VIDEO, "--out", str(tmp_path / "plain"), "--video-workers", "1")
    assert plain.returncode == 0, plain.stderr
    for name in ("run.mcap", "video.mp4", "layout.json"):
        assert (tmp_path / "plain" / name).read_bytes() == (tmp_path / "live" / name).read_bytes(), name
    # the run's layout: the pen's topics in it, and nothing the file does not have
    from sawyer_trace.record.layout import layout_topics

    layout = layout_topics(json.loads((tmp_path / "plain" / "layout.json").read_text()))
    topics, _messages = _mcap_messages(tmp_path / "plain" / "run.mcap")
    assert {"/ink", "/contact/force", "/camera/front", "/camera/front/calibration"} <= layout <= topics
