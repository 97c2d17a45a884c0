"""A sweep from start to end: its variants made, the finished ones (``resume``) skipped, the rest run on an
engine, every result written as it arrives, the results and the report written once all are in (or at
Ctrl-C, which keeps the finished rows)."""

from __future__ import annotations

import multiprocessing as mp
import shutil
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from sawyer_trace.atomic import prepare_folder
from sawyer_trace.cores import available_cores
from sawyer_trace.errors import UserError
from sawyer_trace.progress import Progress
from sawyer_trace.sweep.local import pool_context, run_local
from sawyer_trace.sweep.plots import plot_metrics
from sawyer_trace.sweep.ray import run_ray
from sawyer_trace.sweep.results import (
    Row,
    SweepResults,
    columns,
    rank_rows,
    read_finished,
    write_csv,
    write_parquet,
    write_report,
    write_variant,
)
from sawyer_trace.sweep.runs import Outcome
from sawyer_trace.sweep.signals import SignalsDeferred, SignalsIgnored
from sawyer_trace.sweep.tasks import plan_tasks
from sawyer_trace.sweep.variants import Variant, make_variants, points, toml_text

ENGINES = ("local", "ray")

#: ``--batch``: ``auto`` runs the gain variants that share a plan together, ``off`` one run per variant.
BATCH_MODES = ("auto", "off")


class _Bar(Progress):
    """The progress bar over variants, its unit showing the running count of failures."""

    def count(self, failures: int) -> None:
        unit = f"variants, {failures} failed"
        if unit != self.unit:
            self.unit = unit
            self._shown_percent = -1  # redraw: the count changed
        self.update(1)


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
        if getattr(mp.current_process(), "_inheriting", False):
            raise UserError("sweep(jobs > 1) ran while a worker process imported the main module: guard the "
                            "script's top level with `if __name__ == \"__main__\":`")
        pool_context()  # the forkserver imports the simulation while this process validates the variants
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
            with SignalsDeferred():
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
            with SignalsIgnored():
                shutil.rmtree(scratch, ignore_errors=True)
    results = SweepResults(rows[v.id].as_dict() for v in variants if v.id in rows)
    results.keys = keys
    with SignalsIgnored() if interrupted else SignalsDeferred():  # the results are written whole
        bar.close(note="interrupted" if interrupted else None)
        if folder is not None:
            results.out_dir = folder
            names = columns(results, keys)
            write_csv(folder / "results.csv", results, names)
            write_parquet(folder / "results.parquet", results, names)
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

