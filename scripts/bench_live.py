"""Benchmark: `sawyer-trace run --live` at full speed, messages per second served to one client.

Runs ``sawyer-trace run SCENARIO --live --live-speed 0`` (video and plots off) with one WebSocket
client (the `websockets` package, subprotocol ``foxglove.sdk.v1``) that subscribes to every channel.
Printed: the messages and bytes the client received, over the time from its first message to its
last, against the messages in the run.mcap written alongside (the server drops the oldest messages
of a client that falls behind; the latched ones are sent again once a second, so received can exceed
recorded), and the wall time against the same run without --live.

    python scripts/bench_live.py [SCENARIO] [--port 8799]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import re
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import websockets
from mcap.reader import make_reader


async def _client(port: int, deadline: float) -> tuple[int, int, float]:
    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.05)
    count = size = 0
    first = last = 0.0
    subscribed: dict[int, int] = {}
    try:
        async for frame in ws:
            if isinstance(frame, str):
                message = json.loads(frame)
                if message["op"] == "advertise":
                    subs = []
                    for c in message["channels"]:
                        subscribed[c["id"]] = len(subscribed) + 1
                        subs.append({"id": subscribed[c["id"]], "channelId": c["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                unknown = re.fullmatch(r"Unknown channel ID: (\d+)", message.get("message", ""))
                if unknown:  # advertised a moment before it accepts subscriptions: again
                    cid = int(unknown.group(1))
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": subscribed[cid], "channelId": cid}]}))
            elif frame[0] == 1:
                struct.unpack_from("<IQ", frame, 1)
                now = time.perf_counter()
                if not count:
                    first = now
                last = now
                count += 1
                size += len(frame)
    except websockets.ConnectionClosed:
        pass
    return count, size, last - first


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="coins")
    parser.add_argument("--port", type=int, default=8799)
    args = parser.parse_args()
    script = Path(sys.executable).with_name("sawyer-trace")
    command = [str(script)] if script.is_file() else [sys.executable, "-m", "sawyer_trace.cli"]
    base = [*command, "run", args.scenario, "--quiet", "--set", "output.video=false", "--set", "output.plots=false"]
    tmp = Path(tempfile.mkdtemp(prefix="bench_live_"))
    start = time.perf_counter()
    subprocess.run([*base, "--out", str(tmp / "plain")], check=True, capture_output=True)
    plain = time.perf_counter() - start
    start = time.perf_counter()
    process = subprocess.Popen([*base, "--out", str(tmp / "live"), "--live", "--live-speed", "0",
                                "--port", str(args.port)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    count, size, span = asyncio.run(_client(args.port, time.monotonic() + 120))
    process.wait(timeout=600)
    live = time.perf_counter() - start
    with open(tmp / "live" / "run.mcap", "rb") as handle:
        recorded = make_reader(handle).get_summary().statistics.message_count
    print(f"scenario {args.scenario}: run.mcap holds {recorded} messages")
    print(f"one client, --live-speed 0: received {count} messages ({size / 1e6:.1f} MB) in {span:.2f} s "
          f"(first to last): {count / span:,.0f} messages/s, {size / span / 1e6:.1f} MB/s")
    print(f"wall time of the run command: {live:.2f} s with --live, {plain:.2f} s without "
          f"(ratio {plain / live:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
