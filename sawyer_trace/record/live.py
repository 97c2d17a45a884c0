"""The live view: a run's channels served over the Foxglove WebSocket protocol while it runs.

``sawyer-trace run --live`` starts a :class:`LiveServer` (foxglove-sdk's
WebSocket server, on a :class:`foxglove.Context` of its own) before planning,
so a busy port fails at once and a viewer can connect while the path is
planned. The MCAP recorder declares every channel twice, once in the file's
context and once here, writes each message to the file as always and hands a
copy to :meth:`LiveServer.queue`; :meth:`LiveServer.flush` sends the queued
messages in log-time order, paced so that simulation time runs ``speed`` times
wall time (0: as fast as possible). The file is therefore written exactly as
without ``--live``, byte for byte.

The first messages wait half a second after the run's channels appear (a viewer that connected
during planning subscribes meanwhile). What the recorder logs once (``/robot_description``, ``/scene``,
``/source/image``) or every second is sent again to the live view when a client
subscribes to it, so a viewer that connects mid-run still sees the robot and
the surface. The server also broadcasts the simulation time (the viewer's
clock follows the run).
"""

from __future__ import annotations

import threading
import time as _time
from dataclasses import dataclass

import foxglove

from sawyer_trace.errors import UserError


@dataclass(frozen=True)
class LiveOptions:
    """Where and how fast to serve: ``host``, ``port`` (0: any free port), ``speed`` (simulated seconds
    per wall second; 0 = as fast as possible)."""

    host: str = "127.0.0.1"
    port: int = 8765
    speed: float = 1.0


#: Seconds after a subscription before its latched message is sent again.
RESEND_AFTER = 0.05
#: Seconds the first flush waits after the run's channels appeared, so that a viewer connected while the
#: path was planned can subscribe to them before the run's first messages go out.
START_GRACE = 0.5
#: Seconds the last flush waits for the server to deliver what it queued.
DELIVERY_GRACE = 0.5
#: Every so many wall-clock seconds every latched message is sent again (a subscription the server
#: registered late, a client that joined in between).
RESEND_PERIOD = 1.0


class _Listener(foxglove.ServerListener):
    """Notes which channels a client subscribed to, so their latched message goes out again."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.subscribed: dict[int, float] = {}  # channel id -> when (perf_counter)

    def on_subscribe(self, client, channel) -> None:  # called on the server's thread
        with self.lock:
            self.subscribed[int(channel.id)] = _time.perf_counter()


class LiveServer:
    """A Foxglove WebSocket server the MCAP recorder mirrors its channels to (see the module docstring).

    Raises :class:`~sawyer_trace.errors.UserError` when it cannot listen on ``host:port``.
    """

    def __init__(self, options: LiveOptions = LiveOptions()):
        self.options = options
        self.context = foxglove.Context()
        self._listener = _Listener()
        try:
            self._server = foxglove.start_server(
                name="sawyer-trace", host=options.host, port=options.port, context=self.context,
                server_listener=self._listener, capabilities=[foxglove.Capability.Time])
        except RuntimeError as error:
            reason = str(error).split(": ", 1)[-1]
            raise UserError(f"--live: cannot serve on {options.host}:{options.port}: {reason}") from None
        self.port = int(self._server.port)
        self._queue: list[tuple[int, int, foxglove.Channel, bytes]] = []
        self._latched: dict[int, tuple[foxglove.Channel, bytes, int]] = {}
        self._order = 0
        self._wall_start: float | None = None
        self._last_resend = _time.perf_counter()
        self._sim_start = 0
        self.sent = 0
        self._stopped = False

    @property
    def url(self) -> str:
        return f"ws://{self.options.host}:{self.port}"

    def channel(self, topic: str, *, schema, message_encoding: str) -> foxglove.Channel:
        """A channel in the live context with the file channel's topic, schema and encoding."""
        return foxglove.Channel(topic, schema=schema, message_encoding=message_encoding, context=self.context)

    def queue(self, channel: foxglove.Channel, data: bytes, log_time: int, *, latch: bool = False) -> None:
        """Send ``data`` on ``channel`` at simulation time ``log_time`` (ns) with the next :meth:`flush`;
        ``latch`` keeps it to send again when a client subscribes to that channel."""
        self._queue.append((log_time, self._order, channel, data))
        self._order += 1
        if latch:
            self._latched[channel.id()] = (channel, data, log_time)

    def flush(self, until: int | None = None) -> None:
        """Send the queued messages with log times up to ``until`` ns (all when None), in time order,
        sleeping so that simulation time keeps pace with ``speed`` times the wall clock."""
        if self._stopped:
            return
        if self._wall_start is None and self._queue:  # the first flush of the run
            _time.sleep(START_GRACE)
        if until is None:  # the last flush: let recent subscriptions settle and get their latched messages
            _time.sleep(RESEND_AFTER)
        self._resend_latched(every=until is None or _time.perf_counter() - self._last_resend >= RESEND_PERIOD)
        if until is None:
            due, self._queue = self._queue, []
        else:
            due = [m for m in self._queue if m[0] <= until]
            self._queue = [m for m in self._queue if m[0] > until]
        due.sort(key=lambda m: (m[0], m[1]))
        speed = self.options.speed
        for log_time, _order, channel, data in due:
            if speed > 0:
                self._wait_for(log_time, speed)
            channel.log(data, log_time=log_time)
            self.sent += 1
        if due:
            self._server.broadcast_time(due[-1][0])
        if until is None:  # the server sends from a queue of its own: give it time before the run stops it
            _time.sleep(DELIVERY_GRACE)

    def _wait_for(self, log_time: int, speed: float) -> None:
        now = _time.perf_counter()
        if self._wall_start is None:
            self._wall_start, self._sim_start = now, log_time
        delay = self._wall_start + (log_time - self._sim_start) / 1e9 / speed - now
        if delay > 0.002:  # a few ms of slack: batch what is due together
            _time.sleep(delay)

    def _resend_latched(self, every: bool = False) -> None:
        """Send again the latched messages of channels subscribed to at least RESEND_AFTER s ago (the
        callback can run before the subscription takes effect), or all of them when ``every``."""
        now = _time.perf_counter()
        with self._listener.lock:
            pending = self._listener.subscribed
            wanted = {cid for cid, when in pending.items() if now - when >= RESEND_AFTER}
            for cid in wanted:
                del pending[cid]
        if every:
            wanted = set(self._latched)
            self._last_resend = now
        for cid in sorted(wanted):
            if cid in self._latched:
                channel, data, log_time = self._latched[cid]
                channel.log(data, log_time=log_time)

    def stop(self) -> None:
        """Stop serving (idempotent); the port is free afterwards."""
        if not self._stopped:
            self._stopped = True
            self._server.stop()
