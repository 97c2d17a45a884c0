"""The render pool: frames rendered out of order in worker processes, each with its own offscreen
OpenGL context (:class:`~sawyer_trace.record.video.compositor.FrameRenderer`), and handed back as
yuv420p planes for the main process to encode in frame order.

A frame depends only on the recorded state of its row and the overlay points kept up to it, so the
bytes do not depend on the number of workers (:func:`default_workers` unless the run says otherwise;
each gets ``LP_NUM_THREADS`` = cores // workers for Mesa's llvmpipe). Workers are started with
``spawn`` (a fresh interpreter: no inherited GL state or threads). A worker that dies or fails fails
the video (:class:`VideoWorkerError`, no file) rather than cutting it short.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
from collections.abc import Iterator
from multiprocessing.connection import Connection
from multiprocessing.connection import wait as wait_connections
from multiprocessing.context import SpawnProcess
from multiprocessing.queues import Queue

import mujoco
import numpy as np

from sawyer_trace.cores import available_cores
from sawyer_trace.errors import RunFailed
from sawyer_trace.record.video.compositor import FrameRenderer, RenderSettings
from sawyer_trace.record.video.gl import gl_backend
from sawyer_trace.record.video.h264 import to_yuv420p

VIDEO_FILE = "video.mp4"
#: Frames per job handed to a worker (consecutive frames share most of their overlay geometry).
BATCH_FRAMES = 8
#: Most worker processes by default (a run may ask for up to :data:`sawyer_trace.cores.MAX_VIDEO_WORKERS`).
MAX_WORKERS = 16


class VideoWorkerError(RunFailed):
    """A render worker died or failed: the video is not written (never a short one)."""


def default_workers() -> int:
    """Render workers when the run does not say: one per core but one (the main process simulates and
    encodes; at least 1, at most :data:`MAX_WORKERS`). On 2 cores one worker whose llvmpipe has 2 threads
    took 17.0 s and 22.7 CPU-s for the coins run where 2 workers took 17.4-18.2 s and 25-27 CPU-s."""
    return min(MAX_WORKERS, max(1, available_cores() - 1))


@dataclasses.dataclass
class FrameBatch:
    """Consecutive frames ``first, first + 1, ...`` for a worker.

    ``qpos`` (B, nq) the measured state; ``target`` (B, 3) m the target sphere; ``ghost`` (B, nq) the
    reference (or None); per overlay name: ``points`` (M, 3) appended to its buffer before these
    frames, ``counts`` (B,) buffer points shown, ``tails`` (B, 3) the live end point (NaN: none).
    """

    first: int
    qpos: np.ndarray
    target: np.ndarray
    ghost: np.ndarray | None
    points: dict[str, np.ndarray]
    counts: dict[str, np.ndarray]
    tails: dict[str, np.ndarray]


def render_batch(renderer: FrameRenderer, batch: FrameBatch) -> Iterator[tuple[int, np.ndarray]]:
    """Render every frame of ``batch``; yields ``(frame index, yuv420p planes)`` in order."""
    renderer.extend(batch.points)
    names = [line.overlay.name for line in renderer.lines]
    for k in range(len(batch.qpos)):
        counts = {name: int(batch.counts[name][k]) for name in names if name in batch.counts}
        tails = {name: batch.tails[name][k] for name in names if name in batch.tails}
        ghost = batch.ghost[k] if batch.ghost is not None else None
        renderer.draw(batch.qpos[k], batch.target[k], ghost, counts, tails)
        yield batch.first + k, to_yuv420p(renderer.frame_rgba())


def _worker_main(model: mujoco.MjModel, settings: RenderSettings, backend: str, lp_threads: int,
                 jobs: Queue[FrameBatch | None], results: Connection) -> None:
    """A render worker: frame batches in (``jobs``), ``("frame", index, planes)`` out (``results``)."""
    os.environ["MUJOCO_GL"] = backend
    os.environ["LP_NUM_THREADS"] = str(lp_threads)  # read by Mesa when the context is made
    renderer = None
    try:
        renderer = FrameRenderer(model, settings)
        while True:
            batch = jobs.get()
            if batch is None:
                break
            for index, planes in render_batch(renderer, batch):
                results.send(("frame", index, planes))
        results.send(("done", -1, None))
    except BaseException as error:  # noqa: BLE001 - reported; the main process raises a VideoWorkerError
        with contextlib.suppress(Exception):
            results.send(("error", -1, f"{type(error).__name__}: {' '.join(str(error).split())[:300]}"))
    finally:
        if renderer is not None:
            renderer.close()
        results.close()


class RenderPool:
    """The render workers: batches round-robin in, frames back in any order."""

    def __init__(self, model: mujoco.MjModel, settings: RenderSettings, workers: int):
        context = multiprocessing.get_context("spawn")  # a fresh process: no inherited GL or threads
        lp_threads = max(1, available_cores() // workers)
        backend = gl_backend()
        self.processes: list[SpawnProcess] = []
        self.jobs: list[Queue[FrameBatch | None]] = []
        self.results: list[Connection] = []
        self._worker_of: dict[object, int] = {}  # a result pipe's worker
        for worker in range(workers):
            jobs: Queue[FrameBatch | None] = context.Queue()
            jobs.cancel_join_thread()  # a dead worker must not hang the main process at exit
            receive, send = context.Pipe(duplex=False)
            process = context.Process(target=_worker_main, args=(model, settings, backend, lp_threads, jobs, send),
                                      daemon=True, name="sawyer-trace-video")
            process.start()
            send.close()
            self.processes.append(process)
            self.jobs.append(jobs)
            self.results.append(receive)
            self._worker_of[receive] = worker
        self.open = list(range(workers))  # workers whose result pipe is still open
        self.finished: set[int] = set()

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self.processes if p.pid is not None]

    def submit(self, batch: FrameBatch, worker: int) -> None:
        self.jobs[worker].put(batch)

    def stop(self) -> None:
        for jobs in self.jobs:
            with contextlib.suppress(Exception):
                jobs.put(None)

    def receive(self, timeout: float | None) -> list[tuple[int, np.ndarray]]:
        """``(index, planes)`` of frames that arrived within ``timeout`` s (None: until one does or all are done).

        Raises :class:`VideoWorkerError` when a worker reports an error or dies before saying it is done.
        """
        frames: list[tuple[int, np.ndarray]] = []
        if not self.open:
            return frames
        ready = wait_connections([self.results[w] for w in self.open], timeout)
        for ready_connection in ready:
            worker = self._worker_of[ready_connection]
            connection = self.results[worker]
            while True:
                try:
                    kind, index, payload = connection.recv()
                except (EOFError, OSError) as err:
                    self.open.remove(worker)
                    if worker not in self.finished:
                        process = self.processes[worker]
                        process.join(5)
                        raise VideoWorkerError(f"video render worker {worker} (pid {process.pid}) died "
                                               f"(exit code {process.exitcode}); {VIDEO_FILE} not written") from err
                    break
                if kind == "error":
                    raise VideoWorkerError(f"video render worker {worker} failed: {payload}; {VIDEO_FILE} not written")
                if kind == "done":
                    self.finished.add(worker)
                else:
                    frames.append((index, payload))
                if not connection.poll():
                    break
        return frames

    def close(self) -> None:
        for process in self.processes:
            if process.is_alive():
                process.join(2)
            if process.is_alive():
                process.terminate()
                process.join(2)
        for connection in self.results:
            connection.close()
        for jobs in self.jobs:
            jobs.close()
