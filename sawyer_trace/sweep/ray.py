"""The Ray engine: the sweep's tasks as Ray tasks, one CPU each, on a cluster or a local Ray instance.

The tasks return their variants' files and the driver writes them, so the workers need no shared file
system. Ray is optional (``pip install "sawyer-trace[ray]"``): it is imported when this engine runs.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from typing import Any

from sawyer_trace.errors import UserError
from sawyer_trace.sweep.runs import WORKER_PARALLELISM, Outcome
from sawyer_trace.sweep.signals import SignalsIgnored
from sawyer_trace.sweep.tasks import Task, run_task


def _remote_task(task: Task) -> list[Outcome]:
    """A Ray task. Ray's worker has numpy loaded already, with ``OMP_NUM_THREADS`` = the task's one CPU
    (Ray's default), which OpenBLAS follows; each run uses one thread."""
    return run_task(task, WORKER_PARALLELISM)


def run_ray(tasks: Sequence[Task], jobs: int | None, address: str | None,
            on_done: Callable[[list[Outcome]], None]) -> None:
    """Run ``tasks`` as Ray tasks (one CPU each) on the cluster at ``address`` or a local Ray instance with
    ``jobs`` CPUs; the returned files are handed to ``on_done`` (the driver writes them)."""
    try:
        import ray  # optional
    except ImportError:
        raise UserError('--engine ray needs Ray: pip install "sawyer-trace[ray]"') from None

    started = not ray.is_initialized()
    if started:
        options: dict[str, Any] = {"include_dashboard": False, "logging_level": logging.ERROR,
                                   "log_to_driver": False}
        try:
            if address:
                ray.init(address=address, **options)
            else:
                ray.init(num_cpus=jobs or os.cpu_count() or 1, **options)
        except (ConnectionError, RuntimeError, ValueError) as error:
            raise UserError(f"--address {address or '(local)'}: cannot start or reach Ray: "
                            f"{' '.join(str(error).split())}") from None
    remote = ray.remote(num_cpus=1, max_retries=0)(_remote_task)
    refs = {remote.remote(task): task for task in tasks}
    try:
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            task = refs.pop(done[0])
            try:
                outcomes = ray.get(done[0])
            except ray.exceptions.RayError as error:
                text = " ".join(str(error).split())[:300]
                outcomes = [Outcome(vid, "error", f"Ray task failed: {type(error).__name__}: {text}")
                            for vid, _ in task.items]
            on_done(outcomes)
    except KeyboardInterrupt:
        with SignalsIgnored():
            ready, _ = ray.wait(list(refs), num_returns=len(refs), timeout=0) if refs else ([], [])
            for ref in ready:  # finished meanwhile: keep them
                refs.pop(ref)
                try:
                    on_done(ray.get(ref))
                except ray.exceptions.RayError:
                    pass
            for ref in refs:
                ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            with SignalsIgnored():
                ray.shutdown()
