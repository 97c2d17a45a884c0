"""Gain variants of one plan simulated together: one ``mujoco.rollout`` call over all their models per chunk.

Variants that differ only in the controller gains follow the same plan; only the plant differs (the
position actuators' ``K_p``, ``K_d`` and the torque actuators' ``K_d q̇_d + h (K_d + b) q̈_d`` term). Each
variant (:class:`GainVariant`) gets its own :class:`~sawyer_trace.sim.Simulation` (subscribers, events,
health checks), the reference of each chunk and the inverse-dynamics feed-forward of the plan
(``mj_inverse`` involves no actuator, so no gain) are computed once for all, and each chunk of every
variant is stepped by one ``mujoco.rollout`` call with one model per variant. MuJoCo's rollout sets each
rollout's full physics state, zeroes its warm start and clears its warning counters, so a rollout in the
list computes exactly what a single run's one-rollout call computes: every subscriber sees what it sees in
:func:`~sawyer_trace.sim.simulate`, bit for bit.

Warnings are counted per MjData, and one MjData serves the whole list, so when MuJoCo warns during a
chunk, the chunk is stepped again variant by variant through :meth:`Simulation.execute` (each with its own
data), which attributes the warning as a single run does; a variant that fails leaves the group, the
others go on.

Only trajectory mode with the ``feedforward_pd`` law is simulated this way (the supervisor's chunks depend
on each variant's state).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from sawyer_trace.control import Plant
from sawyer_trace.plan import Plan
from sawyer_trace.scenario import ControlConfig, SimConfig
from sawyer_trace.sim.chunks import ChunkPlan, ChunkResult
from sawyer_trace.sim.loop import Simulation, SimulationError, TrajectoryEvents
from sawyer_trace.sim.types import SimContext, SimOutcome, SimSubscriber

__all__ = ["GainVariant", "simulate_gain_variants"]


@dataclass(frozen=True)
class GainVariant:
    """One variant of the group: its ``plant`` (the shared scene with its own gains), its ``control``
    section, the ``context`` its subscribers start with, and its ``subscribers``."""

    plant: Plant
    control: ControlConfig
    context: SimContext
    subscribers: Sequence[SimSubscriber] = ()


class _Member:
    """A variant's loop, its trajectory events and, once it stopped, its outcome."""

    def __init__(self, loop: Simulation, context: SimContext):
        self.loop = loop
        self.context = context
        self.events = TrajectoryEvents(loop, loop.waypoints)
        self.outcome: SimOutcome | None = None

    def stop(self, outcome: SimOutcome) -> SimOutcome:
        self.outcome = outcome
        self.loop.emit(outcome.time, "run_end", ok=outcome.ok, reason=outcome.reason)
        for s in self.loop.subscribers:
            s.on_finish(outcome)
        return outcome


def simulate_gain_variants(plan: Plan, sim: SimConfig, variants: Sequence[GainVariant]) -> list[SimOutcome]:
    """Step every variant along ``plan`` in trajectory mode (``sim`` is the variants' shared section); their
    outcomes, in order. As in :func:`~sawyer_trace.sim.simulate`, a failure is reported in the variant's
    outcome after its subscribers got everything simulated until then."""
    waypoints = plan.waypoints()
    members = [_Member(Simulation(v.plant, waypoints, v.control, sim, plan.velocity_limits,
                                  plan.acceleration_limits, v.subscribers, ee_site=v.context.robot.ee_site,
                                  pipeline=False), v.context)
               for v in variants]
    trajectory = plan.trajectory
    lead = members[0].loop
    h = lead.h
    total = math.ceil((trajectory.duration + sim.settle_time) / h - 1e-9) + 1
    wp = lead.waypoints

    evaluated: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # this chunk's: every member asks

    def reference(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # for the same times in turn
        key = t.tobytes()
        if key not in evaluated:
            sample = trajectory.evaluate(t)
            evaluated[key] = (sample.q, sample.qd, sample.qdd)
        return evaluated[key]

    for m in members[1:]:  # the plan's inverse dynamics does not depend on the gains: computed once
        m.loop.feedforward = lead.feedforward

    def plan_at(loop: Simulation, first: int) -> ChunkPlan:
        count = min(sim.chunk_steps, total - first)
        t = (first + np.arange(count)) * h
        target = np.minimum(np.searchsorted(wp.time, t, side="right"), len(wp.time) - 1)
        return loop.prepare(reference, first, count, target)

    def controls(plans: Sequence[ChunkPlan]) -> np.ndarray:
        """The chunk's controls of every variant (a computed-torque chunk has none: it steps in Python)."""
        rows = [p.controls for p in plans if p.controls is not None]
        if len(rows) < len(plans):
            raise ValueError("gain variants step together with the feedforward_pd law only")
        return np.stack(rows)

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
                                              controls(plans))
            clean = not heard and not any(w.number for w in data.warning)
            for k, (m, p) in enumerate(zip(active, plans)):
                loop = m.loop
                if clean:
                    qpos, qvel, final, model_qpos = loop.rollout_rows(initial[k], states[k])
                    result = ChunkResult(qpos, qvel, sensors[k], final, [], [], model_qpos)
                else:  # attribute the warning: this chunk again, variant by variant, as a single run steps it
                    mujoco.set_mju_user_warning(loop.messages.append)
                    result = loop.execute(p, loop.state)
                try:
                    m.events.after(loop.finish(p, result))
                except SimulationError as error:
                    m.stop(loop.outcome(False, str(error)))
    finally:
        mujoco.set_mju_user_warning(previous_handler)
    return [m.outcome if m.outcome is not None else m.stop(m.loop.outcome(True)) for m in members]
