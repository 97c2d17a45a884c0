"""The typed seams between stages: events, the subscriber base class, the supervisor's in-order check."""

from __future__ import annotations

import numpy as np
import pytest

from sawyer_trace.metrics import RunMetrics
from sawyer_trace.pipeline import plan_scenario
from sawyer_trace.scenario import load_scenario
from sawyer_trace.sim import EVENT_KINDS, SimContext, SimEvent, SimOutcome, SimSubscriber


def test_event_kinds_are_checked():
    assert SimEvent(0.0, "saturation", {"joints": ["right_j1"]}).kind in EVENT_KINDS
    with pytest.raises(ValueError, match="unknown event kind 'waypoint_reches'"):
        SimEvent(0.0, "waypoint_reches")


def test_a_subscriber_overrides_only_what_it_needs():
    class Count(SimSubscriber):
        chunks = 0

        def on_chunk(self, chunk):
            self.chunks += 1

    count = Count()
    assert count.on_start(None) is None and count.on_event(SimEvent(0.0, "run_start")) is None
    count.on_chunk(None)
    assert count.chunks == 1


@pytest.mark.parametrize("order, expected", [("plan", True), ("swapped", False), ("skipped", False)])
def test_supervisor_in_order_compares_with_the_plan(order, expected):
    loaded = load_scenario("circle", ["control.mode=supervisor"])
    plan = plan_scenario(loaded.scenario, progress=False).plan
    metrics = RunMetrics(joint_names=plan.joint_names, effort_limits=np.ones(len(plan.joint_names)))
    metrics.on_start(SimContext(robot=None, model=None, plan=plan, scenario=loaded.scenario, timestep=0.001,
                                mode="supervisor"))
    reached = [int(i) for i in plan.ik.index[:5]]
    if order == "swapped":
        reached[1], reached[2] = reached[2], reached[1]
    elif order == "skipped":
        reached = reached[:2] + reached[3:]  # still increasing, but waypoint 2 was never reached
    for i in reached:
        metrics.on_event(SimEvent(0.0, "waypoint_reached", {"waypoint": i, "error_mm": 0.0}))
    metrics.on_finish(SimOutcome(ok=False, steps=0, time=0.0, reason="stopped", reached=len(reached)))
    assert metrics.summary(1.0)["supervisor"]["in_order"] is expected


def test_plan_sample_rate_follows_the_timestep_unless_set():
    plan = plan_scenario(load_scenario("circle", ["sim.timestep=0.002"]).scenario, progress=False).plan
    assert plan.sample_rate == 500.0
    assert np.allclose(np.diff(plan.sample().t), 0.002)
    plan = plan_scenario(load_scenario("circle", ["trajectory.sample_rate=250"]).scenario, progress=False).plan
    assert plan.sample_rate == 250.0
