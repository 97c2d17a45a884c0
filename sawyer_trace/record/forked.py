"""A recorder in a process of its own, forked at the start of the run: its Python runs beside the loop's.

The simulation loop is two threads: MuJoCo stepping (``mujoco.rollout``, which
releases the GIL) and the loop's own Python (preparing controls, metrics). A
recorder on either thread, or on a third, shares that one GIL: everything it
does in Python, and foxglove-sdk's compression (which holds the GIL), comes off
the loop's time. :class:`ForkedRecorder` runs it in a child process instead,
forked when the run starts so that it inherits the run's model, plan and
scenario as they are (nothing is pickled but the chunks as they come). The
child records exactly as in place, so the file has the same bytes.

Protocol (one pipe): the parent sends lists of ``(method, args)``, the subscriber
calls (``on_event``, ``on_finish``, ``log_video_frame``) since the last chunk and
the ``on_chunk`` that ends them, and ``("close", (summary,))`` last; the child
answers only an error (as soon as it happens; the parent raises it at its next
chunk, as a thread would) and the result of ``close`` (the files written, or the
error closing raised).

Failure cases:

* an error in the child (a full disk): raised on the loop's thread at the next call, and the file is then
  closed the way the recorder closes it in place;
* the child killed: the parent's next call raises :class:`RecordingProcessDied` (one line, with the exit
  status); its temporary file is removed;
* the parent killed (SIGKILL): the child reads the end of the pipe and ends too, leaving its temporary
  file as a killed run leaves its own (the next run into the folder removes it: it names a process that is
  gone); Ctrl-C is left to the parent (the child ignores SIGINT), which closes the recording as usual.

A fork is only safe while the process has one thread (a thread holding a lock at the fork would leave it
locked in the child), so :func:`can_fork` is false otherwise, and where ``os.fork`` is missing; the caller
then records in place.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import pickle
import queue
import signal
import sys
import threading
from collections.abc import Callable, Mapping
from multiprocessing.connection import Connection
from multiprocessing.context import ForkContext, ForkProcess
from multiprocessing.reduction import ForkingPickler
from pathlib import Path
from typing import Any

from sawyer_trace.atomic import remove_stale_temporaries
from sawyer_trace.errors import RunFailed
from sawyer_trace.record.base import Recorder
from sawyer_trace.sim import SimContext

#: A call handed to the child: the recorder's method and its arguments.
Call = tuple[str, tuple[Any, ...]]

#: Cores a process-recorded run wants: the loop's two threads (MuJoCo stepping, the loop's Python) and the
#: recording process. With fewer, the recorder only takes CPU time from the loop (measured: on 2 cores the
#: run is slower than recording on the loop's thread, docs/benchmarks.md).
PROCESS_MIN_CORES = 3


class RecordingProcessDied(RunFailed):
    """The recording process ended before the run did (killed, out of memory). Exit status 1."""


def can_fork() -> bool:
    """Whether a recorder may be forked here now: POSIX ``fork`` (not macOS, where system libraries are not
    fork-safe) and no thread but this one."""
    return hasattr(os, "fork") and sys.platform != "darwin" and threading.active_count() == 1


class ForkedRecorder:
    """The parent's handle on a recorder that ``make()`` builds in a forked child (see the module docstring).

    ``path``: the file the recorder writes (its folder is cleaned of the child's temporary if it dies).
    """

    def __init__(self, make: Callable[[], Recorder], path: str | os.PathLike[str]):
        self._make = make
        self.path = Path(path)
        self._conn: _Channel | None = None
        self._process: ForkProcess | None = None
        self._failed = False
        self._outbox: list[Call] = []  # calls not sent yet

    def start(self, context: SimContext) -> None:
        """Fork the child and start its recorder with the run's ``context``."""
        fork = multiprocessing.get_context("fork")
        parent, child = _pipes(fork)
        self._process = fork.Process(target=_serve, args=(child, parent, self._make, context), daemon=True,
                                     name="sawyer-trace-mcap")
        self._process.start()
        child.close()
        parent.start_sending()  # after the fork: the child has no copy of the thread
        self._conn = parent

    def call(self, method: str, *args: Any) -> None:
        """Hand ``recorder.method(*args)`` to the child: calls are sent together with the next ``on_chunk``
        (one message, one pickling pass); then an error the child reported since is raised."""
        if self._conn is None or self._failed:
            return
        self._outbox.append((method, args))
        if method == "on_chunk":
            self._send()

    def _send(self) -> None:
        outbox, self._outbox = self._outbox, []
        self._check()
        if self._conn is None:  # pragma: no cover - _check raises when the child is gone
            return
        try:
            self._conn.send(outbox)
        except (BrokenPipeError, ConnectionResetError, EOFError):
            self._died()

    def close(self, summary: Mapping[str, Any] | None) -> list[Path]:
        """Close the child's recorder (``summary`` as for ``close`` in place) and wait for it; the files written."""
        conn, self._conn = self._conn, None
        if conn is None:
            return []
        unraised = None  # an error of the last calls, reported after the parent last looked
        try:
            conn.send([*(self._outbox if not self._failed else []), ("close", (summary,))])
            self._outbox = []
            while True:
                kind, payload = conn.recv()
                if kind == "closed":
                    if unraised is not None:
                        raise unraised
                    return payload
                error, closing = payload
                if closing:  # the error closing raised
                    raise error
                if not self._failed:
                    self._failed, unraised = True, error
        except (BrokenPipeError, ConnectionResetError, EOFError):
            self._conn = conn
            self._died()
        finally:
            conn.close()
            self._join()
        return []  # pragma: no cover - _died raises

    def _check(self) -> None:
        while self._conn is not None and self._conn.poll():
            try:
                kind, (error, _closing) = self._conn.recv()
            except (EOFError, OSError):
                self._died()
            if kind == "error":
                self._failed = True  # the child has stopped recording; close() still finishes its file
                raise error

    def _died(self) -> None:
        process = self._process
        code = None
        if process is not None:
            process.join(5)
            code = process.exitcode
        with contextlib.suppress(OSError):
            remove_stale_temporaries(self.path.parent)
        conn, self._conn = self._conn, None
        if conn is not None:
            with contextlib.suppress(OSError):
                conn.close()  # the sending thread ends
        how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit status {code}"
        raise RecordingProcessDied(f"{self.path.name}: the recording process ended before the run ({how}); "
                                   "nothing was written")

    def _join(self) -> None:
        if self._process is not None:
            self._process.join(10)
            if self._process.is_alive():  # pragma: no cover - a child that does not finish its file
                self._process.terminate()
                self._process.join(2)


#: Bytes the pipe to the child holds (two chunks of the loop): a send returns at once while the child is busy.
PIPE_BYTES = 1 << 20


class _Sender:
    """Writes messages into a pipe from a thread of its own: the caller pickles a message and goes on, and
    only this thread waits when the pipe is full (while the child is busy); at most ``depth`` messages wait.
    A failed write (the child is gone) is raised by the next :meth:`send`."""

    def __init__(self, connection: Connection, depth: int = 32):
        self._connection = connection
        self._queue: queue.Queue[memoryview | None] = queue.Queue(maxsize=depth)
        self._error: OSError | None = None
        self._thread = threading.Thread(target=self._run, name="sawyer-trace-mcap-send", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while (data := self._queue.get()) is not None:
            if self._error is None:
                try:
                    self._connection.send_bytes(data)
                except OSError as error:  # the child is gone: raised on the loop's thread
                    self._error = error

    def send(self, obj: object) -> None:
        if self._error is not None:
            raise self._error
        self._queue.put(ForkingPickler.dumps(obj))

    def close(self) -> None:
        """Write what is queued, stop the thread, close the pipe."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        self._connection.close()


class _Channel:
    """Two one-way pipes as one connection: ``send`` into one (directly, or through a :class:`_Sender` once
    :meth:`start_sending` was called), ``recv`` and ``poll`` from the other."""

    def __init__(self, receive: Connection, send: Connection):
        self._receive: Connection = receive
        self._send: Connection | _Sender = send

    def start_sending(self) -> None:
        """Send through a :class:`_Sender` from now on (a thread: start it after the fork)."""
        if isinstance(self._send, Connection):
            self._send = _Sender(self._send)

    def send(self, obj: object) -> None:
        self._send.send(obj)

    def recv(self) -> Any:
        return self._receive.recv()

    def poll(self) -> bool:
        return self._receive.poll()

    def close(self) -> None:
        self._receive.close()
        self._send.close()


def _pipes(fork: ForkContext) -> tuple[_Channel, _Channel]:
    """The parent's and the child's end. The pipe down to the child is made to hold :data:`PIPE_BYTES`
    where Linux allows it (a socket pair's buffer is capped lower), so the loop never waits on a send while
    the recorder is busy."""
    down_receive, down_send = fork.Pipe(duplex=False)
    up_receive, up_send = fork.Pipe(duplex=False)
    with contextlib.suppress(ImportError, AttributeError, OSError):
        import fcntl  # POSIX only (Linux's F_SETPIPE_SZ): elsewhere the pipe keeps its size

        fcntl.fcntl(down_send.fileno(), fcntl.F_SETPIPE_SZ, PIPE_BYTES)
    return _Channel(up_receive, down_send), _Channel(down_receive, up_send)


def _portable(error: BaseException) -> BaseException:
    """``error`` if it survives pickling, else a RuntimeError with its text (one line)."""
    try:
        pickle.loads(pickle.dumps(error))
    except Exception:
        return RuntimeError(f"{type(error).__name__}: {error}")
    return error


def _serve(conn: _Channel, parent_end: _Channel, make: Callable[[], Recorder], context: SimContext) -> None:
    """The child: build the recorder, feed it what the parent sends, close it when told (or end when the
    parent is gone)."""
    parent_end.close()  # the fork's copy: the pipe must end when the parent does
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when the recording ends
    sys.setswitchinterval(5e-4)  # the pipe's reader gets the GIL soon after a chunk arrives
    inbox: queue.SimpleQueue[list[Call] | None] = queue.SimpleQueue()

    def read() -> None:  # the pipe is drained while the recorder works: the parent never waits on a send
        try:
            while True:
                inbox.put(conn.recv())
        except (EOFError, OSError):
            inbox.put(None)

    threading.Thread(target=read, name="sawyer-trace-mcap-inbox", daemon=True).start()
    failed = False

    def report(error: BaseException, closing: bool) -> None:
        with contextlib.suppress(OSError):
            conn.send(("error", (_portable(error), closing)))

    recorder: Recorder | None = None
    try:
        recorder = make()
        recorder.on_start(context)
    except BaseException as error:
        failed = True
        report(error, False)
    while True:
        calls = inbox.get()
        if calls is None:  # the parent was killed: end as it did, leaving the temporary file (no clean-up runs)
            os._exit(0)
        for method, args in calls:
            if method == "close":
                try:
                    result = recorder.close(*args) if recorder is not None else []
                except BaseException as error:
                    report(error, True)
                else:
                    with contextlib.suppress(OSError):
                        conn.send(("closed", result))
                return
            if failed:
                continue
            try:
                getattr(recorder, method)(*args)
            except BaseException as error:
                failed = True
                report(error, False)
