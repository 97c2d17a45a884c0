"""Gain variants simulated together: one plan, one ``mujoco.rollout`` call over a list of models per chunk.

Variants of a sweep that differ only in the controller gains
(:data:`sawyer_trace.sweep.BATCH_KEYS`) have the same task path, IK and
trajectory; only the plant differs (the position actuators' ``K_p``, ``K_d``
and the torque actuators' ``K_d q̇_d + h (K_d + b) q̈_d`` term). So the plan
is made once, every variant gets its own plant from the same scene
(:func:`sawyer_trace.control.build_plant`, as a single run builds it) and its
own :class:`sawyer_trace.sim.Simulation` (metrics, events, health checks),
the reference of each chunk and the inverse-dynamics feed-forward of the
plan (``mj_inverse`` involves no actuator, so no gain) are computed once for
all, and each chunk of every variant is stepped by one ``mujoco.rollout`` call
with one model per variant. MuJoCo's rollout sets each rollout's full
physics state, zeroes its warm start and clears its warning counters, so a
rollout in the list computes exactly what the single run's one-rollout
call computes: the summaries are equal bit for bit (wall-clock keys aside;
``sim.wall_s`` is the batch's simulation time divided by its variants).

Warnings are counted per MjData, and one MjData serves the whole list, so
when MuJoCo warns during a batched chunk, the chunk is stepped again variant
by variant through :meth:`Simulation.execute` (each with its own data),
which attributes the warning as a single run does; a variant that fails
leaves the batch, the others go on.

Only trajectory mode with the ``feedforward_pd`` law and no recordings is
batched (the supervisor's chunks depend on each variant's state).
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Sequence

import mujoco
import numpy as np
from mujoco import rollout

from sawyer_trace.control import build_plant
from sawyer_trace.errors import UserError
from sawyer_trace.metrics import RunMetrics
from sawyer_trace.runner import prepare_run
from sawyer_trace.scenario import LoadedScenario, dumps_toml, scenario_to_dict
from sawyer_trace.sim import (
    ChunkResult,
    Simulation,
    SimulationError,
    Waypoints,
    _TrajectoryEvents,
)
from sawyer_trace.simtypes import SimContext, SimOutcome
from sawyer_trace.world import add_tracing_surface


class _Member:
    """One variant of the batch: its scenario, plant, metrics and simulation loop."""

    def __init__(self, vid: str, loaded: LoadedScenario, plant, setup, waypoints: Waypoints):
        scenario = loaded.scenario
        robot, plan = setup.robot, setup.plan
        self.id, self.loaded = vid, loaded
        self.metrics = RunMetrics(joint_names=robot.joint_names, effort_limits=robot.effort_limits)
        self.context = SimContext(robot=robot, model=plant.model, plan=plan, scenario=scenario,
                                  timestep=plant.timestep, mode=scenario.control.mode)
        self.loop = Simulation(plant, waypoints, scenario.control, scenario.sim, plan.velocity_limits,
                               plan.acceleration_limits, [self.metrics], ee_site=robot.ee_site)
        self.events = _TrajectoryEvents(self.loop, waypoints)
        self.outcome: SimOutcome | None = None

    def stop(self, outcome: SimOutcome) -> None:
        self.outcome = outcome
        self.loop.emit(outcome.time, "run_end", ok=outcome.ok, reason=outcome.reason)
        for s in self.loop.subscribers:
            s.on_finish(outcome)


def _outcome(loop: Simulation, ok: bool, reason: str = "") -> SimOutcome:
    """The outcome as :func:`sawyer_trace.sim.simulate` reports it."""
    return SimOutcome(ok=ok, steps=loop.step, time=loop.step * loop.h, reason=reason, reached=loop.reached)


def _build(items: Sequence[tuple[str, LoadedScenario]]):
    first = items[0][1]
    setup = prepare_run(first)
    robot, plan = setup.robot, setup.plan
    waypoints = plan.waypoints()
    spec = robot.spec.copy()  # the scene as prepare_run builds it, for the other variants' plants
    add_tracing_surface(spec, first.scenario, plan.task_path)
    members = [_Member(items[0][0], first, setup.plant, setup, waypoints)]
    for vid, loaded in items[1:]:
        plant = build_plant(spec, robot.ee_site, robot.effort_limits, plan.waypoint_q[0], loaded.scenario.control)
        members.append(_Member(vid, loaded, plant, setup, waypoints))
    return setup, members


def simulate_batch(setup, members: Sequence[_Member]) -> float:
    """Step every member along the shared plan; returns the wall time (s). Each member ends with its outcome."""
    plan = setup.plan
    trajectory = plan.trajectory
    lead = members[0].loop
    h, sim = lead.h, lead.sim
    total = math.ceil((trajectory.duration + sim.settle_time) / h - 1e-9) + 1
    wp = lead.waypoints

    evaluated: dict[bytes, tuple] = {}  # this chunk's: every member asks for the same times in turn

    def reference(t: np.ndarray):
        key = t.tobytes()
        if key not in evaluated:
            sample = trajectory.evaluate(t)
            evaluated[key] = (sample.q, sample.qd, sample.qdd)
        return evaluated[key]

    for m in members[1:]:  # the plan's inverse dynamics does not depend on the gains: computed once
        m.loop.feedforward = lead.feedforward

    def plan_at(loop: Simulation, first: int):
        count = min(sim.chunk_steps, total - first)
        t = (first + np.arange(count)) * h
        target = np.minimum(np.searchsorted(wp.time, t, side="right"), len(wp.time) - 1)
        return loop.prepare(reference, first, count, target)

    started = time.perf_counter()
    for m in members:
        for s in m.loop.subscribers:
            s.on_start(m.context)
        m.loop.emit(0.0, "run_start", mode=m.context.mode)
    heard: list[str] = []
    data = mujoco.MjData(lead.model)
    previous_handler = mujoco.get_mju_user_warning()
    try:
        for first in range(0, total, sim.chunk_steps):
            active = [m for m in members if m.outcome is None]
            if not active:
                break
            evaluated.clear()
            plans = [plan_at(m.loop, first) for m in active]
            heard.clear()
            mujoco.set_mju_user_warning(heard.append)
            initial = np.stack([m.loop.state for m in active])
            states, sensors = rollout.rollout([m.loop.model for m in active], data, initial,
                                              np.stack([p.controls for p in plans]))
            clean = not heard and not any(w.number for w in data.warning)
            for k, (m, p) in enumerate(zip(active, plans)):
                loop = m.loop
                if clean:
                    before = np.vstack([initial[k][None], states[k, :-1]])
                    result = ChunkResult(before[:, loop._qpos_slice], before[:, loop._qvel_slice], sensors[k],
                                         states[k, -1].copy(), [], [])
                else:  # attribute the warning: this chunk again, variant by variant, as a single run steps it
                    mujoco.set_mju_user_warning(loop.messages.append)
                    result = loop.execute(p, loop.state)
                try:
                    m.events.after(loop.finish(p, result))
                except SimulationError as error:
                    m.stop(_outcome(loop, False, str(error)))
    finally:
        mujoco.set_mju_user_warning(previous_handler)
    for m in members:
        if m.outcome is None:
            m.stop(_outcome(m.loop, True))
    return time.perf_counter() - started


def _files(member: _Member, wall: float) -> dict[str, bytes]:
    """summary.json and scenario.toml as :func:`sawyer_trace.runner.run_scenario` writes them."""
    loaded = member.loaded
    summary = member.metrics.summary(wall)
    summary["scenario"] = loaded.scenario.name
    text = json.dumps(summary, indent=2, sort_keys=True, allow_nan=False) + "\n"  # runner.write_json's bytes
    files = {"summary.json": text.encode("utf-8")}
    toml = f"# {loaded.scenario.name}: the scenario as run (from {loaded.source})\n"
    toml += dumps_toml(scenario_to_dict(loaded.scenario))
    files["scenario.toml"] = toml.encode("utf-8")
    return files


def run_batch(items: Sequence[tuple[str, LoadedScenario]], scratch: str | None = None) -> list:
    """Run variants that share a plan together; their outcomes, in order (see :mod:`sawyer_trace.batch`).

    Bad input in the shared plan is every variant's; anything unexpected falls back to one run each.
    """
    from sawyer_trace.sweep import Outcome, run_one

    try:
        setup, members = _build(items)
        wall = simulate_batch(setup, members)
        outcomes = []
        for m in members:
            status = "ok" if m.outcome.ok else "failed"
            outcomes.append(Outcome(m.id, status, m.outcome.reason, _files(m, wall / len(members))))
        return outcomes
    except UserError as error:
        return [Outcome(vid, "bad_input", str(error)) for vid, _ in items]
    except Exception as error:  # noqa: BLE001 - a problem of the batch, not of a variant: run them one by one
        print(f"sawyer-trace: sweep: batch of {len(items)} variants failed ({type(error).__name__}: {error}); "
              "running them one by one", file=sys.stderr)
        return [run_one(vid, loaded, scratch) for vid, loaded in items]
