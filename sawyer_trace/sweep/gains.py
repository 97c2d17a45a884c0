"""Variants that differ only in the controller gains, run together: one plan, one rollout over all their models.

Such variants (:data:`~sawyer_trace.sweep.variants.GAIN_KEYS`) have the same task path, IK and trajectory;
only the plant differs. So the plan is made once (:func:`sawyer_trace.runner.prepare_run` of the first),
every variant gets its own plant from the same scene (:func:`sawyer_trace.control.build_plant`, as a
single run builds it) and its own metrics, and :func:`sawyer_trace.sim.simulate_gain_variants` steps them
all, one ``mujoco.rollout`` call per chunk. The summaries equal the single runs' bit for bit (wall-clock
keys aside: ``sim.wall_s`` is the group's simulation time divided by its variants).

Bad input in the shared plan is every variant's; anything unexpected falls back to one run each.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

from sawyer_trace.control import build_plant
from sawyer_trace.cores import Parallelism
from sawyer_trace.errors import UserError
from sawyer_trace.metrics import RunMetrics
from sawyer_trace.runner import RunSetup, prepare_run, scenario_text, summary_text
from sawyer_trace.scenario import LoadedScenario
from sawyer_trace.sim import GainVariant, SimContext, SimOutcome, simulate_gain_variants
from sawyer_trace.sweep.runs import Outcome, run_one
from sawyer_trace.world import add_tracing_surface


def _build(items: Sequence[tuple[str, LoadedScenario]]) -> tuple[RunSetup, list[GainVariant], list[RunMetrics]]:
    """The shared plan (the first variant's run set up), and every variant's plant, context and metrics."""
    first = items[0][1]
    setup = prepare_run(first)
    robot, plan = setup.robot, setup.plan
    spec = robot.spec.copy()  # the scene as prepare_run builds it, for the other variants' plants
    add_tracing_surface(spec, first.scenario, plan.task_path)
    variants, metrics = [], []
    for k, (_, loaded) in enumerate(items):
        scenario = loaded.scenario
        plant = setup.plant if k == 0 else build_plant(spec, robot.ee_site, robot.effort_limits,
                                                       plan.waypoint_q[0], scenario.control)
        context = SimContext(robot=robot, model=plant.model, plan=plan, scenario=scenario,
                             timestep=plant.timestep, mode=scenario.control.mode)
        metrics.append(RunMetrics(joint_names=robot.joint_names, effort_limits=robot.effort_limits))
        variants.append(GainVariant(plant=plant, control=scenario.control, context=context,
                                    subscribers=[metrics[-1]]))
    return setup, variants, metrics


def _files(loaded: LoadedScenario, metrics: RunMetrics, wall: float) -> dict[str, bytes]:
    """summary.json and scenario.toml as :func:`sawyer_trace.runner.run_scenario` writes them."""
    summary = metrics.summary(wall)
    summary["scenario"] = loaded.scenario.name
    return {"summary.json": summary_text(summary).encode("utf-8"),
            "scenario.toml": scenario_text(loaded).encode("utf-8")}


def run_gain_variants(items: Sequence[tuple[str, LoadedScenario]], scratch: str | None,
                      parallel: Parallelism) -> list[Outcome]:
    """Run variants that share a plan together; their outcomes, in order. ``scratch`` and ``parallel`` are
    for the fallback, one run each (see :func:`sawyer_trace.sweep.runs.run_one`)."""
    try:
        setup, variants, metrics = _build(items)
        started = time.perf_counter()
        outcomes: list[SimOutcome] = simulate_gain_variants(setup.plan, items[0][1].scenario.sim, variants)
        wall = time.perf_counter() - started
        return [Outcome(vid, "ok" if outcome.ok else "failed", outcome.reason, _files(loaded, m, wall / len(items)))
                for (vid, loaded), outcome, m in zip(items, outcomes, metrics)]
    except UserError as error:
        return [Outcome(vid, "bad_input", str(error)) for vid, _ in items]
    except Exception as error:  # noqa: BLE001 - a problem of the group, not of a variant: run them one by one
        print(f"sawyer-trace: sweep: batch of {len(items)} variants failed ({type(error).__name__}: {error}); "
              "running them one by one", file=sys.stderr)
        return [run_one(vid, loaded, scratch, parallel) for vid, loaded in items]
