"""Units of work for the engines: one variant, or the gain variants that share a plan, run in any process."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from sawyer_trace.cores import Parallelism
from sawyer_trace.scenario import LoadedScenario
from sawyer_trace.sweep.gains import run_gain_variants
from sawyer_trace.sweep.runs import Outcome, run_one
from sawyer_trace.sweep.variants import Variant


@dataclass(frozen=True)
class Task:
    """A unit of work for one worker: one variant, or several that share a plan (``shared_plan``)."""

    items: tuple[tuple[str, LoadedScenario], ...]
    shared_plan: bool = False
    scratch: str | None = None  # where its runs' temporary folders go (None: the system's temporary folder)


def run_task(task: Task, parallel: Parallelism) -> list[Outcome]:
    """Run a task's variants (together when they share a plan), each run using the cores as ``parallel``
    says; KeyboardInterrupt propagates."""
    if task.shared_plan and len(task.items) > 1:
        return run_gain_variants(task.items, task.scratch, parallel)
    return [run_one(vid, loaded, task.scratch, parallel) for vid, loaded in task.items]


def _item(v: Variant) -> tuple[str, LoadedScenario]:
    if v.loaded is None:
        raise ValueError(f"variant {v.id} is bad input ({v.error}): it is a row, not a task")
    return v.id, v.loaded


def plan_tasks(variants: Sequence[Variant], batch: str, workers: int, scratch: str | None = None) -> list[Task]:
    """Units of work: variants that share a plan are run together (``batch = "auto"``), split into at most
    ``workers`` parts so every worker gets some; every other variant is a task of its own."""
    groups: dict[str, list[Variant]] = {}
    singles: list[Variant] = []
    for v in variants:
        key = v.plan_key() if batch == "auto" else None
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
            tasks.append(Task(tuple(_item(v) for v in part), shared_plan=len(part) > 1, scratch=scratch))
    tasks.extend(Task((_item(v),), scratch=scratch) for v in singles)
    order = {v.id: i for i, v in enumerate(variants)}
    tasks.sort(key=lambda t: order[t.items[0][0]])
    return tasks
