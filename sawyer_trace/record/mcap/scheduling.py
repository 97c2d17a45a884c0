"""Where and when the MCAP recorder's work runs: a job queue that runs in place (a batch of chunks at a time)
or on a thread of its own, and the choice of place, a forked process of its own included. Wherever it runs,
the file's bytes are the same."""

from __future__ import annotations

import heapq
import queue
import threading
from collections.abc import Callable
from typing import Any

from sawyer_trace.cores import available_cores
from sawyer_trace.record.forked import PROCESS_MIN_CORES, can_fork

#: Where a recording may run (see :class:`~sawyer_trace.record.mcap.recorder.McapRecorder`).
PLACES = ("auto", "process", "loop", "thread")

#: Chunks of the loop recorded together in place (one encoding pass for all of them; 1 with a live view).
RECORD_BATCH = 8

#: A message on its way to foxglove-sdk: the channel's write, the encoded bytes, the log time (int ns).
Pending = tuple[Callable[[bytes, int], None], bytes, int]
#: A job: a function and its arguments.
Job = tuple[Callable[..., None], tuple[Any, ...]]


def resolve_place(where: str, *, may_fork: bool) -> str:
    """``where`` (one of :data:`PLACES`) with ``"auto"`` decided now: ``"process"`` where the recording has a
    core of its own (at least :data:`~sawyer_trace.record.forked.PROCESS_MIN_CORES`: the loop's two threads
    keep two busy), ``may_fork`` (the run pipelines: not in a sweep worker, whose pool already fills the cores)
    and a fork is safe (:func:`~sawyer_trace.record.forked.can_fork`), else ``"loop"``. On two cores a third
    busy process only takes CPU time from the loop's threads: recording in place costs less there."""
    if where != "auto":
        return where
    spare = available_cores() >= PROCESS_MIN_CORES and may_fork
    return "process" if spare and can_fork() else "loop"


class JobQueue:
    """Runs the recorder's work job after job, in the order submitted, on the loop's thread (the default)
    or on a thread of its own.

    In place (``threaded=False``), a job waits until the recorder runs the jobs (:meth:`run`, every
    ``batch`` chunks): the run's first messages and the events are written with the chunks after them,
    while MuJoCo steps the following chunks on the other core (:mod:`sawyer_trace.sim` runs ahead). On a
    thread of its own, the FIFO queue and the one thread keep the same order; with two cores already busy
    (the rollout and the loop's thread), its share of the GIL delays the loop more than recording in place
    does. Either way the file's bytes are the same. Messages are collected in :attr:`pending` and handed to
    foxglove-sdk in one loop (:meth:`flush`) after each batch in place, after each job on the thread, and
    before anything is written to the file directly (an attachment, a channel of its own), so they reach
    it in the order they were logged. With ``merge`` (a recording with a camera channel), the camera frames
    (:attr:`pending_video`, which arrive late: the video renders behind the run) are merged in by log time
    instead: every message waits until its place in log-time order is known (:meth:`mark`, :meth:`release`).

    At most ``depth`` jobs wait on the thread; then the loop waits for the recorder. An error in a job is
    raised by :meth:`run` in place, by the next :meth:`submit` or :meth:`drain` on the thread.
    """

    def __init__(self, threaded: bool = False, depth: int = 64, merge: bool = False):
        self.pending: list[Pending] = []
        self.pending_video: list[Pending] = []  # camera frames, merged in by log time (``merge``)
        self._merge = merge
        self._heap: list[tuple[int, int, int, Callable[[bytes, int], None], bytes]] = []  # merge: held messages
        self._seq = 0
        self._mark = -1  # merge: every message but the camera's still to come is later than this (ns)
        self._video_mark = -1  # merge: the newest camera frame's log time
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None
        self._jobs: list[Job] = []  # in place: submitted, not yet run
        self._queue: queue.Queue[Job | threading.Event | None] = queue.Queue(maxsize=depth)
        if threaded:
            self._thread = threading.Thread(target=self._run, name="sawyer-trace-mcap", daemon=True)
            self._thread.start()

    def flush(self) -> None:
        """Hand the collected messages to foxglove-sdk (on the thread that runs the jobs); with ``merge``, those
        whose place in log-time order is known (see :meth:`mark`)."""
        pending, self.pending = self.pending, []
        if not self._merge:
            for write, data, log_time in pending:
                write(data, log_time)
            return
        heap, seq = self._heap, self._seq
        for write, data, log_time in pending:
            heapq.heappush(heap, (log_time, 0, seq, write, data))
            seq += 1
        for write, data, log_time in self.pending_video:  # frames come in frame order: the newest is the last
            heapq.heappush(heap, (log_time, 1, seq, write, data))
            seq += 1
            self._video_mark = log_time
        self.pending_video = []
        self._seq = seq
        bound = min(self._mark, self._video_mark)
        while heap and heap[0][0] <= bound:
            log_time, _rank, _seq, write, data = heapq.heappop(heap)
            write(data, log_time)

    def mark(self, log_time: int) -> None:
        """With ``merge``: every message but the camera's logged from now on is later than ``log_time`` (ns);
        the recorder marks the end of the last chunk when it starts recording the next. A message goes out once
        both marks (this one and the newest frame's) have passed it, in (log time, other before camera, order
        logged) order: the file's order then depends on the messages alone, not on when the frames came."""
        self._mark = max(self._mark, log_time)

    def release(self) -> None:
        """Hand over every message still held for the merge (the run has ended: nothing more is to come)."""
        self._mark = self._video_mark = 1 << 63
        self.flush()

    def _job(self, fn: Callable[..., None], args: tuple[Any, ...]) -> None:
        fn(*args)
        if self._thread is not None:  # in place, the batch's messages are handed over together (run())
            self.flush()

    def _run(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            if isinstance(job, threading.Event):
                job.set()
            elif self._error is None:
                try:
                    self._job(*job)
                except BaseException as error:  # raised on the loop's thread by submit() / drain()
                    self._error = error

    def _raise(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def submit(self, fn: Callable[..., None], *args: Any) -> None:
        """Run ``fn(*args)`` after every job submitted before (in place: at the next :meth:`run`)."""
        self._raise()
        if self._thread is None:
            self._jobs.append((fn, args))
        else:
            self._queue.put((fn, args))

    def run(self) -> None:
        """In place: run the jobs submitted so far (on a thread of its own they are already under way, and
        only that thread hands messages to foxglove-sdk: a second thread logging into the same writer
        deadlocks with it, the writer's lock against the GIL its file's ``write`` needs)."""
        if self._thread is not None:
            return
        while self._jobs:
            jobs, self._jobs = self._jobs, []
            for fn, args in jobs:
                self._job(fn, args)
        self.flush()

    def drain(self) -> None:
        """Wait for every job submitted (before any other write to the file)."""
        if self._thread is not None:
            done = threading.Event()
            self._queue.put(done)
            while not done.wait(0.1):
                if not self._thread.is_alive():
                    break
        else:
            self.run()  # and hands their messages over
        self._raise()

    def stop(self) -> None:
        self._jobs = []
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
            self._thread = None
