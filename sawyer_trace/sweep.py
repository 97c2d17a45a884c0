"""Many runs at once: a grid or random sample of scenario variants, on every core or on a Ray cluster.

A *variant* is the scenario with some keys overridden (``--grid KEY=V1,V2``,
``--random KEY=LO:HI``, on top of the sweep's own ``--set`` overrides). Every
variant becomes an ordinary run folder under the sweep folder, named by a
short stable id (a hash of its resolved overrides), holding ``summary.json``
and ``scenario.toml`` as ``sawyer-trace run`` writes them (recordings off
unless ``record``), plus ``variant.json`` (its swept values and outcome,
written last: a folder with it is finished, which ``resume`` relies on).
The sweep folder gets ``results.csv`` (one row per variant: ``id``, the
swept keys, the summary metrics flattened to dotted names without the
wall-clock keys, then ``ok`` and ``reason``), ``results.parquet`` when
pyarrow is importable, ``report.md`` (best and worst variants by a metric)
and ``plots/`` (every metric against every swept key).

Engines:

``local``
    worker processes (``jobs``, default: the cores), forked from a forkserver
    that imported the simulation once (spawned where there is no forkserver);
    the server starts with the BLAS thread counts at 1 and the simulation's
    second-thread pipelining off (:data:`WORKER_ENV`; the pool already fills
    the cores), set before it imports numpy. ``jobs = 1`` runs in this process.
``ray``
    the same units of work as Ray tasks, on a cluster (``address``) or a
    local Ray instance; the tasks return the files and the driver writes
    them, so workers need no shared file system.

Variants that differ only in controller gains (:data:`BATCH_KEYS`) share
their plan, and the ones that share a plan are simulated together, one
``mujoco.rollout`` call over a list of models per chunk
(:mod:`sawyer_trace.batch`); their results equal the per-variant runs'.

Bad input in a variant (a value out of range, an unreachable waypoint) and a
run that diverges are rows with ``ok = false`` and the one-line reason; the
sweep goes on. Interrupted (Ctrl-C), the workers stop, the finished rows are
kept and the results so far written; ``resume`` skips finished variants.

This module imports no numpy at the top (a spawned worker must set its
thread counts before numpy loads).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import shutil
import signal
import sys
import tempfile
import time
import traceback
import types
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sawyer_trace.atomic import atomic_open, atomic_path, prepare_folder
from sawyer_trace.cores import available_cores
from sawyer_trace.errors import UserError
from sawyer_trace.progress import Progress
from sawyer_trace.scenario import (
    LoadedScenario,
    load_scenario,
    parse_override,
    scenario_to_dict,
)

#: Summary keys that measure the wall clock, not the run: kept in summary.json, left out of results.csv.
WALL_CLOCK_KEYS = ("sim.wall_s", "sim.real_time_factor")

#: Keys whose variants share one plan and can be simulated together (the controller gains).
BATCH_KEYS = ("control.natural_frequency", "control.damping_ratio")

#: Overrides every variant gets unless the sweep records (``--record``).
RECORDINGS_OFF = ("output.mcap=false", "output.video=false", "output.plots=false")

#: Environment of a worker process, set before numpy is imported there.
WORKER_ENV = {
    "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "BLIS_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1", "SAWYER_TRACE_SIM_PIPELINE": "0",
}

ENGINES = ("local", "ray")
BATCH_MODES = ("auto", "off")
VARIANT_FILE = "variant.json"
HEADLINE = ("trace.rms_mm", "trace.max_mm", "tracking.rms_mm", "torque.peak_ratio")


# ============================================================================ variants


@dataclass(frozen=True)
class Variant:
    """One point of the sweep: ``values`` (swept key -> value), ``overrides`` (every ``KEY=VALUE`` text it
    applies, the sweep's own first), ``id`` (stable hash of the resolved overrides), and either ``loaded``
    (the validated scenario) or ``error`` (why it is bad input)."""

    id: str
    values: dict
    overrides: tuple[str, ...]
    loaded: LoadedScenario | None = None
    error: str = ""

    def batch_key(self) -> str | None:
        """Variants with the same key share one plan (they differ only in :data:`BATCH_KEYS`); None: never
        batched (bad input, supervisor mode, computed torque, recordings)."""
        if self.loaded is None:
            return None
        s = self.loaded.scenario
        if s.control.mode != "trajectory" or s.control.law != "feedforward_pd" or not s.control.enabled \
                or s.output.mcap or s.output.video or s.output.plots:
            return None
        data = scenario_to_dict(s)
        for dotted in BATCH_KEYS:
            section, key = dotted.split(".")
            data[section].pop(key, None)
        return json.dumps([self.loaded.source, str(self.loaded.base_dir), data], sort_keys=True, default=str)


def split_values(text: str) -> list[str]:
    """``V1,V2,...`` split at the commas outside brackets and quotes (``[0.6, 0, 0.2],[0.5, 0, 0.2]`` is two)."""
    parts, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts]


def parse_grid(texts: Iterable[str]) -> dict[str, list[str]]:
    """``--grid KEY=V1,V2`` options -> {key: [value texts]} (a key given twice is bad input)."""
    grid: dict[str, list[str]] = {}
    for text in texts:
        if "=" not in text:
            raise UserError(f"--grid {text!r}: expected KEY=V1,V2,... (e.g. --grid control.natural_frequency=10,20)")
        key, raw = (part.strip() for part in text.split("=", 1))
        parse_override(f"{key}=0")  # checks the key is a dotted name
        values = split_values(raw)
        if key in grid:
            raise UserError(f"--grid {text!r}: {key} is swept twice")
        if not raw or any(not v for v in values):
            raise UserError(f"--grid {text!r}: expected one or more values separated by commas")
        grid[key] = values
    return grid


def parse_random(texts: Iterable[str]) -> dict[str, tuple[float, float]]:
    """``--random KEY=LO:HI`` options -> {key: (lo, hi)}."""
    ranges: dict[str, tuple[float, float]] = {}
    for text in texts:
        key, _, raw = text.partition("=")
        key = key.strip()
        try:
            lo, hi = (float(v) for v in raw.split(":"))
        except ValueError:
            raise UserError(f"--random {text!r}: expected KEY=LO:HI with two numbers (e.g. "
                            f"--random control.damping_ratio=0.5:1.5)") from None
        parse_override(f"{key}=0")
        if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
            raise UserError(f"--random {text!r}: expected finite LO <= HI")
        if key in ranges:
            raise UserError(f"--random {text!r}: {key} is sampled twice")
        ranges[key] = (lo, hi)
    return ranges


def toml_text(value: Any) -> str:
    """A Python value as the TOML text ``--set`` reads back (numbers keep every digit)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_text(v) for v in value) + "]"
    raise UserError(f"cannot sweep over {value!r}: expected numbers, strings, booleans or lists of them")


def points(grid: Mapping[str, Sequence[str]], ranges: Mapping[str, tuple[float, float]] = (),
           samples: int = 0, seed: int = 0) -> list[dict[str, str]]:
    """Every combination of the grid values (first key slowest), each with each of ``samples`` random
    points drawn uniformly from ``ranges`` (numpy's default generator seeded with ``seed``): {key: value text}."""
    ranges = dict(ranges)
    combos: list[dict[str, str]] = [{}]
    for key, values in grid.items():
        combos = [{**c, key: v} for c in combos for v in values]
    if ranges:
        if samples < 1:
            raise UserError("--random needs --samples N (N >= 1)")
        overlap = sorted(set(ranges) & set(grid))
        if overlap:
            raise UserError(f"--random {overlap[0]}: the key is also in --grid")
        import numpy as np

        rng = np.random.default_rng(seed)
        draws = [{key: repr(float(rng.uniform(lo, hi))) for key, (lo, hi) in ranges.items()} for _ in range(samples)]
        combos = [{**c, **d} for c in combos for d in draws]
    elif samples:
        raise UserError("--samples needs at least one --random KEY=LO:HI")
    return combos


def _lookup(data: dict, dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(data, dict) or part not in data:
            return None
        data = data[part]
    return data


def variant_id(resolved: Mapping[str, Any]) -> str:
    """A short stable id of a variant: the first 10 hex digits of SHA-256 of its resolved overrides."""
    text = json.dumps(dict(sorted(resolved.items())), sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:10]


def make_variants(scenario: str | Path | None, combos: Sequence[Mapping[str, str]], sets: Sequence[str] = (),
                  record: bool = False) -> list[Variant]:
    """Load and validate every variant (bad input becomes the variant's ``error``). The sweep's own
    ``sets`` must be valid on their own (checked first: a bad ``--set`` is the whole sweep's error)."""
    base = tuple(([] if record else list(RECORDINGS_OFF)) + list(sets))
    load_scenario(scenario, base)  # the scenario and --set themselves: bad input stops the sweep
    variants, seen = [], {}
    for combo in combos:
        swept = tuple(f"{key}={text}" for key, text in combo.items())
        values = {key: parse_override(f"{key}={text}")[1] for key, text in combo.items()}
        overrides = base + swept
        keys = [parse_override(o)[0] for o in overrides]
        try:
            loaded = load_scenario(scenario, overrides)
            error = ""
            data = scenario_to_dict(loaded.scenario)
            resolved = {".".join(k): _lookup(data, ".".join(k)) for k in keys}
        except UserError as exc:
            loaded, error = None, str(exc)
            resolved = {".".join(k): parse_override(o)[1] for k, o in zip(keys, overrides)}
        vid = variant_id(resolved)
        if vid in seen:
            raise UserError(f"variants {seen[vid]} and {dict(values)} are the same scenario (repeated grid value?)")
        seen[vid] = dict(values)
        variants.append(Variant(id=vid, values=values, overrides=overrides, loaded=loaded, error=error))
    return variants


# ============================================================================ running (in any process)


@dataclass
class Outcome:
    """What running a variant returned: ``status`` ``ok`` | ``failed`` (the run stopped: diverged, a MuJoCo
    warning, a timeout) | ``bad_input`` | ``error`` (a bug: ``detail`` holds the traceback); ``files``
    (relative name -> bytes) of its run folder."""

    id: str
    status: str
    reason: str = ""
    files: dict[str, bytes] = field(default_factory=dict)
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def summary(self) -> dict | None:
        raw = self.files.get("summary.json")
        return None if raw is None else json.loads(raw)


@dataclass(frozen=True)
class Task:
    """A unit of work for one worker: one variant, or several that share a plan (``batch``)."""

    items: tuple[tuple[str, LoadedScenario], ...]
    batch: bool = False
    scratch: str | None = None  # where its runs' temporary folders go (None: the system's temporary folder)


def _read_tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _remove_tree(folder: Path) -> None:
    """Remove ``folder`` whole, even when Ctrl-C lands meanwhile (then re-raised once it is gone)."""
    interrupted = False
    for _ in range(5):
        try:
            shutil.rmtree(folder, ignore_errors=True)
            break
        except KeyboardInterrupt:
            interrupted = True
    if interrupted:
        raise KeyboardInterrupt


def run_one(vid: str, loaded: LoadedScenario, scratch: str | None = None) -> Outcome:
    """Run one variant exactly as ``sawyer-trace run`` would, in a private temporary folder (in ``scratch``);
    return its files."""
    from sawyer_trace.runner import run_scenario

    tmp = None
    try:
        tmp = Path(tempfile.mkdtemp(prefix="sawyer-trace-sweep-", dir=scratch))
        result = run_scenario(loaded, tmp / "run", progress=False)
        files = _read_tree(tmp / "run")
    except UserError as error:
        return Outcome(vid, "bad_input", str(error))
    except Exception as error:  # noqa: BLE001 - a bug in one variant must not cost the others; the traceback travels along
        return Outcome(vid, "error", f"{type(error).__name__}: {' '.join(str(error).split())}",
                       detail=traceback.format_exc())
    finally:
        if tmp is not None:
            _remove_tree(tmp)
    ok = result.outcome.ok
    return Outcome(vid, "ok" if ok else "failed", "" if ok else result.outcome.reason, files)


def run_task(task: Task) -> list[Outcome]:
    """Run a task's variants (together when it is a batch); KeyboardInterrupt propagates."""
    if task.batch and len(task.items) > 1:
        from sawyer_trace.batch import run_batch

        return run_batch(task.items, task.scratch)
    return [run_one(vid, loaded, task.scratch) for vid, loaded in task.items]


def plan_tasks(variants: Sequence[Variant], batch: str, workers: int, scratch: str | None = None) -> list[Task]:
    """Units of work: variants that share a plan form batches (``batch = "auto"``), split into at most
    ``workers`` parts so every worker gets some; every other variant is a task of its own."""
    groups: dict[str, list[Variant]] = {}
    singles: list[Variant] = []
    for v in variants:
        key = v.batch_key() if batch == "auto" else None
        if key is None:
            singles.append(v)
        else:
            groups.setdefault(key, []).append(v)
    tasks: list[Task] = []
    for members in groups.values():
        if len(members) == 1:
            singles.extend(members)
            continue
        parts = max(1, min(workers, len(members) // 2))  # at least two variants share each plan
        size = math.ceil(len(members) / parts)
        for i in range(0, len(members), size):
            part = members[i:i + size]
            tasks.append(Task(tuple((v.id, v.loaded) for v in part), batch=len(part) > 1, scratch=scratch))
    tasks.extend(Task(((v.id, v.loaded),), scratch=scratch) for v in singles)
    order = {v.id: i for i, v in enumerate(variants)}
    tasks.sort(key=lambda t: order[t.items[0][0]])
    return tasks


# ============================================================================ engines


def _interrupt_once(signum, frame):  # a worker's SIGINT: stop this run, ignore the rest
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def _worker_main(conn) -> None:
    """A local worker: thread counts to 1 before numpy loads, then run the tasks it is sent until None."""
    os.environ.update(WORKER_ENV)
    signal.signal(signal.SIGINT, _interrupt_once)
    try:
        while True:
            task = conn.recv()
            if task is None:
                return
            outcomes = run_task(task)
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # a result is sent whole: the driver keeps it
            conn.send(outcomes)
            signal.signal(signal.SIGINT, _interrupt_once)
    except (KeyboardInterrupt, EOFError, OSError):  # interrupted, or the sweep closed the pipe
        return


class _SignalsIgnored:
    """SIGINT ignored inside (main thread only): child processes start with it ignored, and cleanup after
    an interrupt is not itself interrupted."""

    def __enter__(self):
        try:
            self.previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        except ValueError:  # not the main thread
            self.previous = None
        return self

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


class _SignalsDeferred:
    """SIGINT held back inside (main thread only) and raised as KeyboardInterrupt on the way out: a variant's
    folder and its row are kept together."""

    def __enter__(self):
        self.caught = False
        try:
            self.previous = signal.signal(signal.SIGINT, self._catch)
        except ValueError:  # not the main thread
            self.previous = None
        return self

    def _catch(self, signum, frame):
        self.caught = True

    def __exit__(self, exc_type, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
        if self.caught and exc_type is None:
            raise KeyboardInterrupt


class _Worker:
    def __init__(self, ctx):
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_worker_main, args=(child,), daemon=True, name="sawyer-trace-sweep")
        if ctx.get_start_method() == "forkserver":  # its children inherit the server's ignored SIGINT
            self.process.start()
        else:  # spawned: start with SIGINT ignored until _worker_main handles it
            with _SignalsIgnored():
                self.process.start()
        child.close()
        self.task: Task | None = None


def _crashed(task: Task, code) -> list[Outcome]:
    return [Outcome(vid, "error", f"the worker process died (exit code {code})") for vid, _ in task.items]


def run_local(tasks: Sequence[Task], jobs: int, on_done: Callable[[list[Outcome]], None]) -> None:
    """Run ``tasks`` on ``jobs`` worker processes (in this process for ``jobs = 1``), results to ``on_done``
    as they arrive. Interrupted, the workers are stopped, the results that already arrived are handed over
    and KeyboardInterrupt propagates."""
    if jobs <= 1:
        for task in tasks:
            on_done(run_task(task))
        return
    from multiprocessing.connection import wait

    ctx = _context()
    pending = deque(tasks)
    workers: list[_Worker] = []
    crashes = 0  # in a row: workers that die before any result (e.g. an unguarded main module) stop the sweep

    def crashed(i: int, w: _Worker) -> None:
        nonlocal crashes
        task, w.task = w.task, None
        w.process.join(1)
        if w.process.is_alive():
            w.process.terminate()
            w.process.join()
        w.conn.close()
        on_done(_crashed(task, w.process.exitcode))
        crashes += 1
        if crashes > len(workers) + 1:
            left = [t for t in pending]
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
                    w.task = pending.popleft()
                    try:
                        w.conn.send(w.task)
                    except OSError:  # the worker is gone: its task is a row, a new worker takes its place
                        crashed(i, w)
            busy = [w for w in workers if w.task is not None]
            if not busy:
                continue
            ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
            for i, w in enumerate(workers):
                if w.task is None or (w.conn not in ready and w.process.sentinel not in ready):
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
                crashed(i, w)
    except KeyboardInterrupt:
        with _SignalsIgnored():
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


def _context():
    """The forkserver (POSIX), started with :data:`WORKER_ENV` and SIGINT ignored, that has imported the
    simulation once, so that each worker is a cheap fork of it; spawn elsewhere (each worker then imports
    it itself, with the environment set by :func:`_worker_main` first)."""
    import multiprocessing as mp

    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    from multiprocessing import forkserver

    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["sawyer_trace.batch"])  # runner, sim, numpy, mujoco
    saved = {key: os.environ.get(key) for key in WORKER_ENV}
    os.environ.update(WORKER_ENV)
    try:
        with _SignalsIgnored():
            forkserver.ensure_running()
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    return ctx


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


def _remote_task(task: Task) -> list[Outcome]:
    """A Ray task. Ray's worker has numpy loaded already, with ``OMP_NUM_THREADS`` = the task's one CPU
    (Ray's default), which OpenBLAS follows; the pipelining switch is read when the run starts."""
    os.environ["SAWYER_TRACE_SIM_PIPELINE"] = "0"
    return run_task(task)


def run_ray(tasks: Sequence[Task], jobs: int | None, address: str | None,
            on_done: Callable[[list[Outcome]], None]) -> None:
    """Run ``tasks`` as Ray tasks (one CPU each) on the cluster at ``address`` or a local Ray instance with
    ``jobs`` CPUs; the returned files are handed to ``on_done`` (the driver writes them)."""
    try:
        import ray
    except ImportError:
        raise UserError('--engine ray needs Ray: pip install "sawyer-trace[ray]"') from None
    import logging

    started = not ray.is_initialized()
    if started:
        options = {"include_dashboard": False, "logging_level": logging.ERROR, "log_to_driver": False}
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
        with _SignalsIgnored():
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
            with _SignalsIgnored():
                ray.shutdown()


# ============================================================================ outputs


def flatten(summary: Mapping, prefix: str = "") -> dict[str, Any]:
    """Nested summary -> {dotted name: leaf}."""
    out: dict[str, Any] = {}
    for key, value in summary.items():
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, Mapping):
            out.update(flatten(value, name))
        else:
            out[name] = value
    return out


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass
class Row:
    variant: Variant
    status: str
    reason: str
    summary: dict | None

    def as_dict(self) -> dict:
        out = {"id": self.variant.id, **self.variant.values}
        if self.summary is not None:
            out.update({k: v for k, v in flatten(self.summary).items()
                        if k not in WALL_CLOCK_KEYS and k not in ("ok", "reason")})
        out["ok"] = self.status == "ok"
        out["reason"] = self.reason
        return out


class SweepResults(list):
    """The rows of a sweep as dicts (``id``, the swept keys, the metrics, ``ok``, ``reason``), in variant order.

    ``out_dir`` is the sweep folder (None when nothing was written); :meth:`frame` gives a pandas DataFrame.
    """

    out_dir: Path | None = None
    keys: tuple[str, ...] = ()

    def frame(self):
        """The rows as a pandas DataFrame (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise UserError("as_frame / frame() need pandas: pip install pandas") from None
        return pd.DataFrame(list(self))


def _columns(rows: Sequence[dict], keys: Sequence[str]) -> list[str]:
    metrics: dict[str, None] = {}
    for row in rows:
        for name in row:
            if name not in ("id", "ok", "reason") and name not in keys:
                metrics.setdefault(name)
    return ["id", *keys, *metrics, "ok", "reason"]


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return toml_text(list(value))
    return str(value)


def write_csv(path: Path, rows: Sequence[dict], columns: Sequence[str]) -> Path:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_csv_cell(row.get(c)) for c in columns])
    with atomic_open(path, "w", encoding="utf-8", newline="") as handle:
        handle.write(buffer.getvalue())
    return path


def write_parquet(path: Path, rows: Sequence[dict], columns: Sequence[str]) -> Path | None:
    """``results.parquet`` when pyarrow is importable (a column of mixed types is written as text)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    arrays = {}
    for name in columns:
        values = [row.get(name) for row in rows]
        kinds = {type(v) for v in values if v is not None}
        if kinds <= {int, float} and kinds:
            values = [None if v is None else float(v) for v in values] if float in kinds else values
        elif len(kinds) > 1 or kinds & {list, tuple, dict}:
            values = [None if v is None else _csv_cell(v) for v in values]
        arrays[name] = pa.array(values)
    table = pa.table(arrays)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if value is None:
        return ""
    return str(value).replace("|", "\\|")


def rank_rows(rows: Sequence[dict], rank: str) -> tuple[str, bool, list[dict]]:
    """``rank`` is ``METRIC`` (lower is better) or ``METRIC:max``; the ok rows with a number there, best first."""
    metric, _, order = rank.partition(":")
    if order not in ("", "min", "max"):
        raise UserError(f"--rank {rank!r}: expected METRIC, METRIC:min or METRIC:max")
    higher = order == "max"
    ranked = [r for r in rows if r.get("ok") and _is_number(r.get(metric))]
    ranked.sort(key=lambda r: (-r[metric] if higher else r[metric], r["id"]))
    return metric, higher, ranked


def write_report(path: Path, rows: Sequence[dict], keys: Sequence[str], rank: str, title: str,
                 interrupted: bool, total: int, plots: Sequence[str]) -> Path:
    metric, higher, ranked = rank_rows(rows, rank)
    failed = [r for r in rows if not r.get("ok")]
    lines = [f"# Sweep: {title}", ""]
    lines.append(f"{len(rows)} of {total} variants finished, {len(rows) - len(failed)} ok, {len(failed)} failed"
                 + (" (interrupted: rerun with --resume to finish)" if interrupted else "") + ".")
    lines.append(f"Swept: {', '.join(keys) or '(nothing)'}. Ranked by `{metric}` "
                 f"({'higher' if higher else 'lower'} is better).")
    lines.append("")
    shown = [metric] + [h for h in HEADLINE if h != metric]

    def table(selection: Sequence[dict]) -> list[str]:
        cols = ["id", *keys, *[c for c in shown if any(c in r for r in rows)]]
        out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        out += ["| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |" for r in selection]
        return out

    if ranked:
        n = min(5, len(ranked))
        lines += [f"## Best {n}", "", *table(ranked[:n]), "", f"## Worst {n}", "", *table(ranked[::-1][:n]), ""]
    else:
        numeric = sorted({k for r in rows for k, v in r.items() if _is_number(v) and k not in keys})
        lines += [f"No ok variant has a number in `{metric}`; numeric metrics: "
                  + (", ".join(f"`{k}`" for k in numeric) or "none") + ".", ""]
    if failed:
        lines += ["## Failed", "", "| id | " + " | ".join(keys) + " | reason |", "|" + "---|" * (len(keys) + 2)]
        lines += ["| " + " | ".join([r["id"], *[_fmt(r.get(k)) for k in keys], _fmt(r["reason"])]) + " |"
                  for r in failed]
        lines.append("")
    if plots:
        lines += ["## Plots", ""] + [f"![{p}]({p})" for p in plots] + [""]
    _, constant = plotted_metrics(rows, keys)
    if constant:
        lines += ["The same in every ok variant (not plotted): "
                  + ", ".join(f"`{c}` = {_fmt(next(r[c] for r in rows if r.get('ok')))}" for c in constant) + ".", ""]
    with atomic_open(path, "w", encoding="utf-8") as handle:
        handle.write("\n".join(lines))
    return path


def plotted_metrics(rows: Sequence[dict], keys: Sequence[str]) -> tuple[list[str], list[str]]:
    """The numeric metrics of the ok rows (per-joint breakdowns aside): (those that vary, those the same in
    every ok variant)."""
    ok = [r for r in rows if r.get("ok")]
    varying, constant = [], []
    for c in _columns(ok, keys):
        if c in ("id", "ok", "reason") or c in keys or "_by_joint." in c:
            continue
        values = [r.get(c) for r in ok if _is_number(r.get(c))]
        if values:
            (varying if len(set(values)) > 1 else constant).append(c)
    return varying, constant


def plot_metrics(folder: Path, rows: Sequence[dict], keys: Sequence[str]) -> list[str]:
    """``plots/<key>.png``: every metric that varies over the ok rows (per-joint breakdowns aside) against
    each swept key, one panel per metric. Matplotlib's Agg canvas on a figure of its own (no pyplot, no
    global backend switch)."""
    ok = [r for r in rows if r.get("ok")]
    metrics, _ = plotted_metrics(rows, keys)
    if not ok or not metrics or not keys:
        return []
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    written = []
    for key in keys:
        xs = [r.get(key) for r in ok]
        numeric = all(_is_number(x) for x in xs)
        labels = sorted({_csv_cell(x) for x in xs}) if not numeric else []
        x = xs if numeric else [labels.index(_csv_cell(v)) for v in xs]
        ncols = min(4, len(metrics))
        nrows = math.ceil(len(metrics) / ncols)
        height = 2.3 * nrows + 0.8
        fig = Figure(figsize=(3.2 * ncols, height))
        FigureCanvasAgg(fig)
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.5 / height, top=1 - 0.8 / height,
                            wspace=0.4, hspace=0.7)
        for i, metric in enumerate(metrics):
            ax = fig.add_subplot(nrows, ncols, i + 1)
            pairs = sorted((xi, r[metric]) for xi, r in zip(x, ok) if _is_number(r.get(metric)))
            ax.plot([p[0] for p in pairs], [p[1] for p in pairs], "o", markersize=4)
            ax.set_title(metric, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.yaxis.set_major_locator(MaxNLocator(4))
            ax.ticklabel_format(axis="y", useOffset=False)
            if numeric:
                ax.xaxis.set_major_locator(MaxNLocator(4))
            else:
                ax.set_xticks(range(len(labels)), labels)
        fig.suptitle(f"metrics against {key} ({len(ok)} ok variants)", fontsize=10)
        name = f"plots/{key}.png"
        with atomic_path(folder / name) as tmp:
            fig.savefig(tmp, format="png", dpi=72)
        written.append(name)
    return written


def write_variant(folder: Path, variant: Variant, outcome: Outcome) -> None:
    """A variant's run folder: its files, then ``variant.json`` (last: it marks the folder finished)."""
    target = prepare_folder(folder / variant.id)
    for name, data in outcome.files.items():
        with atomic_open(target / name, "wb") as handle:
            handle.write(data)
    record = {"id": variant.id, "values": variant.values, "overrides": list(variant.overrides),
              "status": outcome.status, "ok": outcome.ok, "reason": outcome.reason}
    with atomic_open(target / VARIANT_FILE, "w", encoding="utf-8") as handle:
        json.dump(record, handle, indent=2, sort_keys=True, default=str)
        handle.write("\n")


def read_finished(folder: Path, variant: Variant) -> Row | None:
    """The row of a variant finished by an earlier sweep into ``folder`` (None if it is not finished)."""
    try:
        record = json.loads((folder / variant.id / VARIANT_FILE).read_text(encoding="utf-8"))
        summary_path = folder / variant.id / "summary.json"
        summary = json.loads(summary_path.read_text(encoding="utf-8")) if summary_path.exists() else None
    except (OSError, ValueError):
        return None
    if record.get("id") != variant.id or record.get("status") in (None, "error"):
        return None  # errors (bugs, crashed workers) are tried again
    return Row(variant, record["status"], record.get("reason", ""), summary)


class _Bar(Progress):
    """The progress bar over variants, its unit showing the running count of failures."""

    def count(self, failures: int) -> None:
        unit = f"variants, {failures} failed"
        if unit != self.unit:
            self.unit = unit
            self._shown_percent = -1  # redraw: the count changed
        self.update(1)


# ============================================================================ the sweep


def run_sweep(scenario: str | Path | None, *, grid: Mapping[str, Sequence[str]] | None = None,
              random: Mapping[str, tuple[float, float]] | None = None, samples: int = 0, seed: int = 0,
              sets: Sequence[str] = (), jobs: int | None = None, engine: str = "local",
              address: str | None = None, rank: str = "trace.rms_mm", record: bool = False,
              resume: bool = False, out: str | Path | None = None, batch: str = "auto",
              progress: bool = True) -> SweepResults:
    """The sweep with value *texts* (as the command line gives them); see :func:`sweep`."""
    if engine not in ENGINES:
        raise UserError(f"--engine {engine!r}: valid: {', '.join(ENGINES)}")
    if batch not in BATCH_MODES:
        raise UserError(f"--batch {batch!r}: valid: {', '.join(BATCH_MODES)}")
    if jobs is not None and jobs < 1:
        raise UserError(f"--jobs {jobs}: expected 1 or more")
    if address and engine != "ray":
        raise UserError("--address needs --engine ray")
    rank_rows([], rank)
    if engine == "local" and (jobs or available_cores()) > 1:
        import multiprocessing as mp

        if getattr(mp.current_process(), "_inheriting", False):
            raise UserError("sweep(jobs > 1) ran while a worker process imported the main module: guard the "
                            "script's top level with `if __name__ == \"__main__\":`")
        _context()  # the forkserver imports the simulation while this process validates the variants
    grid = dict(grid or {})
    combos = points(grid, random or {}, samples, seed)
    keys = tuple(combos[0]) if combos else ()
    variants = make_variants(scenario, combos, sets, record)
    folder = None
    if out is not None:
        folder = Path(out)
        if folder.exists() and not folder.is_dir():
            raise UserError("--out: exists and is not a folder", file=folder)
        prepare_folder(folder)
    elif resume or record:
        raise UserError("--resume and --record need an output folder (--out)")
    jobs = jobs or available_cores()

    rows: dict[str, Row] = {}
    todo: list[Variant] = []
    for v in variants:
        done = read_finished(folder, v) if (resume and folder is not None) else None
        if done is not None:
            rows[v.id] = done
        elif v.loaded is None:
            rows[v.id] = Row(v, "bad_input", v.error, None)
            if folder is not None:
                write_variant(folder, v, Outcome(v.id, "bad_input", v.error))
        else:
            todo.append(v)
    by_id = {v.id: v for v in variants}
    failures = sum(r.status != "ok" for r in rows.values())
    bar = _Bar(len(variants), "sweep", unit=f"variants, {failures} failed", enabled=progress)
    bar.set(len(rows))

    def on_done(outcomes: list[Outcome]) -> None:
        nonlocal failures
        for o in outcomes:
            v = by_id[o.id]
            with _SignalsDeferred():
                if folder is not None:
                    write_variant(folder, v, o)
                rows[o.id] = Row(v, o.status, o.reason, o.summary())
            if o.detail:
                print(f"sawyer-trace: sweep: variant {o.id} {v.values}: {o.reason}\n{o.detail}", file=sys.stderr)
            failures += not o.ok
            bar.count(failures)

    # local runs keep their temporary folders in one of the sweep's own, removed when the workers are done
    # (whatever instant Ctrl-C caught them at); Ray's workers use their machines' temporary folders
    scratch = tempfile.mkdtemp(prefix="sawyer-trace-sweep-") if engine == "local" and todo else None
    tasks = plan_tasks(todo, batch, jobs, scratch)
    interrupted = False
    try:
        if engine == "ray" and tasks:
            run_ray(tasks, jobs, address, on_done)
        else:
            run_local(tasks, jobs, on_done)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if scratch is not None:
            with _SignalsIgnored():
                shutil.rmtree(scratch, ignore_errors=True)
    results = SweepResults(rows[v.id].as_dict() for v in variants if v.id in rows)
    results.keys = keys
    with _SignalsIgnored() if interrupted else _SignalsDeferred():  # the results are written whole
        bar.close(note="interrupted" if interrupted else None)
        if folder is not None:
            results.out_dir = folder
            columns = _columns(results, keys)
            write_csv(folder / "results.csv", results, columns)
            write_parquet(folder / "results.parquet", results, columns)
            plots = [] if interrupted else plot_metrics(folder, results, keys)
            name = scenario if scenario is not None else "coins"
            write_report(folder / "report.md", results, keys, rank, f"{name} ({len(variants)} variants)",
                         interrupted, len(variants), plots)
    if interrupted:
        raise KeyboardInterrupt
    return results


def sweep(scenario: str | Path | None = None, grid: Mapping[str, Sequence[Any]] | None = None, *,
          random: Mapping[str, tuple[float, float]] | None = None, samples: int = 0, seed: int = 0,
          set: Mapping[str, Any] | Sequence[str] = (), jobs: int | None = None, engine: str = "local",
          address: str | None = None, rank: str = "trace.rms_mm", record: bool = False, resume: bool = False,
          out: str | Path | None = None, batch: str = "auto", progress: bool = False, as_frame: bool = False):
    """Run every variant of ``scenario`` (a TOML file or an embedded name) and return the rows.

    ``grid``: {dotted key: [values]} (every combination); ``random``: {key: (lo, hi)} with ``samples`` points
    drawn with ``seed``; ``set``: fixed overrides ({key: value} or ``"KEY=VALUE"`` texts); ``jobs``: worker
    processes (default: the cores); ``engine``: ``"local"`` or ``"ray"`` (``address`` of a cluster, else a
    local Ray instance); ``out``: the sweep folder (None: nothing is written); ``record``: keep the
    scenario's recordings on; ``resume``: skip the variants already finished in ``out``; ``batch``:
    ``"auto"`` simulates gain variants that share a plan together, ``"off"`` one by one.

    Returns a :class:`SweepResults` (a list of dicts, one per variant: ``id``, the swept keys, the summary
    metrics flattened, ``ok``, ``reason``), or a pandas DataFrame with ``as_frame=True``. Bad input in the
    sweep itself raises :class:`~sawyer_trace.errors.UserError`; a variant's is its row.
    """
    texts = {key: [toml_text(v) for v in values] for key, values in (grid or {}).items()}
    if isinstance(set, Mapping):
        sets = [f"{k}={toml_text(v)}" for k, v in set.items()]
    else:
        sets = list(set)
    results = run_sweep(scenario, grid=texts, random=random, samples=samples, seed=seed, sets=sets, jobs=jobs,
                        engine=engine, address=address, rank=rank, record=record, resume=resume, out=out,
                        batch=batch, progress=progress)
    return results.frame() if as_frame else results



class _CallableModule(types.ModuleType):
    """``sawyer_trace.sweep`` is this module and, called, the :func:`sweep` function: importing the module
    (``import sawyer_trace.sweep``) makes it the package's ``sweep`` attribute, which would otherwise hide a
    top-level ``sawyer_trace.sweep(...)`` function of the same name."""

    def __call__(self, *args, **kwargs):
        return sweep(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
