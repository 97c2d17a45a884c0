"""The local engine: worker processes on this machine, forked from a forkserver that imported the simulation once.

The workers start with the BLAS thread counts at 1 (:data:`WORKER_ENV`, set before numpy loads there: the
pool already fills the cores) and run their variants with one thread each
(:data:`~sawyer_trace.sweep.runs.WORKER_PARALLELISM`); where there is no forkserver they are spawned, with
the same environment. ``jobs = 1`` runs in this process, each run as ``sawyer-trace run`` runs it. Ctrl-C
stops the workers; the results that arrived are kept.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import tempfile
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.connection import Connection, wait
from multiprocessing.context import BaseContext
from types import FrameType
from typing import Any

from sawyer_trace.cores import Parallelism
from sawyer_trace.errors import UserError
from sawyer_trace.sweep.runs import WORKER_PARALLELISM, Outcome
from sawyer_trace.sweep.signals import SignalsIgnored
from sawyer_trace.sweep.tasks import Task, run_task

#: Environment of a worker process, set before numpy is imported there.
WORKER_ENV = {
    "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "BLIS_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1",
}


@contextlib.contextmanager
def _worker_environment() -> Iterator[None]:
    """This process's environment with :data:`WORKER_ENV` inside (a process started meanwhile inherits it),
    as it was afterwards."""
    saved = {key: os.environ.get(key) for key in WORKER_ENV}
    os.environ.update(WORKER_ENV)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _interrupt_once(signum: int, frame: FrameType | None) -> None:  # a worker's SIGINT: stop this run, ignore the rest
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def _worker_main(conn: Connection) -> None:
    """A local worker: run the tasks it is sent until None."""
    os.environ.update(WORKER_ENV)
    signal.signal(signal.SIGINT, _interrupt_once)
    try:
        while True:
            task = conn.recv()
            if task is None:
                return
            outcomes = run_task(task, WORKER_PARALLELISM)
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # a result is sent whole: the driver keeps it
            conn.send(outcomes)
            signal.signal(signal.SIGINT, _interrupt_once)
    except (KeyboardInterrupt, EOFError, OSError):  # interrupted, or the sweep closed the pipe
        return


class _Worker:
    def __init__(self, ctx: Any):
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_worker_main, args=(child,), daemon=True, name="sawyer-trace-sweep")
        if ctx.get_start_method() == "forkserver":  # its children inherit the server's ignored SIGINT
            self.process.start()
        else:  # spawned: with the workers' environment, SIGINT ignored until _worker_main handles it
            with SignalsIgnored(), _worker_environment():
                self.process.start()
        child.close()
        self.task: Task | None = None


def _crashed(task: Task, code: int | None) -> list[Outcome]:
    return [Outcome(vid, "error", f"the worker process died (exit code {code})") for vid, _ in task.items]


def run_local(tasks: Sequence[Task], jobs: int, on_done: Callable[[list[Outcome]], None]) -> None:
    """Run ``tasks`` on ``jobs`` worker processes (in this process for ``jobs = 1``), results to ``on_done``
    as they arrive. Interrupted, the workers are stopped, the results that already arrived are handed over
    and KeyboardInterrupt propagates."""
    if jobs <= 1:
        for task in tasks:
            on_done(run_task(task, Parallelism()))
        return
    ctx = pool_context()
    pending = deque(tasks)
    workers: list[_Worker] = []
    crashes = 0  # in a row: workers that die before any result (e.g. an unguarded main module) stop the sweep

    def crashed(i: int, w: _Worker, task: Task) -> None:
        nonlocal crashes
        w.task = None
        w.process.join(1)
        if w.process.is_alive():
            w.process.terminate()
            w.process.join()
        w.conn.close()
        on_done(_crashed(task, w.process.exitcode))
        crashes += 1
        if crashes > len(workers) + 1:
            left = list(pending)
            pending.clear()
            for t in left:
                on_done([Outcome(vid, "error", "not run: the worker processes keep dying (see the errors above)")
                         for vid, _ in t.items])
        workers[i] = _Worker(ctx)

    try:
        workers = [_Worker(ctx) for _ in range(min(jobs, len(tasks)))]
        while pending or any(w.task for w in workers):
            for i, w in enumerate(workers):
                if w.task is None and pending:
                    w.task = sent = pending.popleft()
                    try:
                        w.conn.send(sent)
                    except OSError:  # the worker is gone: its task is a row, a new worker takes its place
                        crashed(i, w, sent)
            busy = [w for w in workers if w.task is not None]
            if not busy:
                continue
            ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
            for i, w in enumerate(workers):
                running = w.task
                if running is None or (w.conn not in ready and w.process.sentinel not in ready):
                    continue
                try:
                    outcomes = w.conn.recv() if w.conn.poll() else None
                except (EOFError, OSError):
                    outcomes = None
                if outcomes is not None:
                    w.task = None
                    crashes = 0
                    on_done(outcomes)
                    continue
                crashed(i, w, running)
    except KeyboardInterrupt:
        with SignalsIgnored():
            _stop_workers(workers)
        raise
    except BaseException:  # e.g. the sweep folder became unwritable: no worker outlives the sweep
        for w in workers:
            w.process.terminate()
            w.process.join()
        raise
    else:
        for w in workers:
            try:
                w.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        for w in workers:
            w.process.join(10)
            if w.process.is_alive():
                w.process.terminate()
                w.process.join()


def pool_context() -> BaseContext:
    """The forkserver (POSIX), started with :data:`WORKER_ENV` and SIGINT ignored, that has imported the
    simulation once, so that each worker is a cheap fork of it; spawn elsewhere (each worker then imports
    it itself, started with the same environment)."""
    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    from multiprocessing import forkserver  # POSIX only

    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["sawyer_trace.sweep"])  # runner, sim, numpy, mujoco
    with _worker_environment(), SignalsIgnored(), _socket_folder():
        try:
            forkserver.ensure_running()
        except OSError as error:  # a socket path too long all the same (a temporary folder made before)
            if "too long" not in str(error):
                raise
            raise UserError(f"the forkserver's socket path is too long ({error}): set TMPDIR to a shorter "
                            "folder, or run with --jobs 1", field="TMPDIR") from None
    return ctx


#: The longest socket path the forkserver can listen on (``sun_path`` is 108 bytes on Linux, 104 on macOS and
#: the BSDs, the closing NUL included), and its length inside the temporary folder: ``/pymp-XXXXXXXX`` (the
#: folder multiprocessing makes there) plus ``/listener-XXXXXXXX``.
SOCKET_PATH_MAX = 103
SOCKET_NAME_LENGTH = len("/pymp-xxxxxxxx/listener-xxxxxxxx")
#: Short folders for the socket where TMPDIR is too long for one, the first writable one taken.
SHORT_FOLDERS = ("/tmp", "/var/tmp", "/dev/shm")


def socket_folder(temporary: str, candidates: Sequence[str] | None = None) -> str | None:
    """Where the forkserver's socket goes: None (the temporary folder ``temporary`` itself) where a socket path
    in it fits :data:`SOCKET_PATH_MAX`, else the first of ``candidates`` (default :data:`SHORT_FOLDERS`) that is
    a writable folder short enough. None fits: a :class:`UserError` naming TMPDIR and its length."""
    candidates = SHORT_FOLDERS if candidates is None else candidates

    def fits(folder: str) -> bool:
        return len(os.fsencode(folder)) + SOCKET_NAME_LENGTH <= SOCKET_PATH_MAX

    if fits(temporary):
        return None
    for folder in candidates:
        if fits(folder) and os.path.isdir(folder) and os.access(folder, os.W_OK | os.X_OK):
            return folder
    raise UserError(f"the temporary folder is {len(os.fsencode(temporary))} characters long, too long for the "
                    f"forkserver's socket (at most {SOCKET_PATH_MAX - SOCKET_NAME_LENGTH}), and none of "
                    f"{', '.join(candidates) or 'no short folder'} can be used instead: set TMPDIR to a shorter "
                    "folder, or run with --jobs 1", field="TMPDIR")


@contextlib.contextmanager
def _socket_folder() -> Iterator[None]:
    """While the forkserver starts, temporary files go to :func:`socket_folder` where TMPDIR is too long for a
    socket (``tempfile.tempdir``, restored after; multiprocessing keeps the folder it made there for this
    process's sockets)."""
    folder = socket_folder(tempfile.gettempdir())
    if folder is None:
        yield
        return
    before = tempfile.tempdir
    tempfile.tempdir = folder
    try:
        yield
    finally:
        tempfile.tempdir = before


def _stop_workers(workers: Sequence[_Worker]) -> None:
    """Interrupt the busy workers (once more: they may have had the terminal's SIGINT already) and close the
    pipes, so that an idle worker reads the end and a busy one stops its run (or fails to send its result,
    which a ``resume`` runs again); after 20 s the rest are terminated."""
    for w in workers:
        if w.task is not None and w.process.is_alive() and w.process.pid:
            try:
                os.kill(w.process.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
        w.conn.close()
    deadline = time.monotonic() + 20
    for w in workers:
        w.process.join(max(0.0, deadline - time.monotonic()))
        if w.process.is_alive():
            w.process.terminate()
            w.process.join()
