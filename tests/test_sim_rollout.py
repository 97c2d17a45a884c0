"""Gain variants of one plan stepped together (sim.simulate_gain_variants, one mujoco.rollout over all their
models per chunk): every subscriber sees what it sees in a separate simulate() of the variant, bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
from conftest import Collect

from sawyer_trace.control import build_plant
from sawyer_trace.runner import prepare_run
from sawyer_trace.scenario import load_scenario
from sawyer_trace.sim import GainVariant, SimContext, simulate, simulate_gain_variants
from sawyer_trace.world import add_tracing_surface

FIELDS = ("time", "qpos", "qvel", "torque", "q_ref", "ee_pos", "ee_quat", "ref_ee_pos", "saturated", "waypoint")


def test_gain_variants_stepped_together_equal_their_separate_runs():
    off = ["output.mcap=false", "output.video=false", "output.plots=false", "sim.settle_time=0.1"]
    loaded = [load_scenario("circle", [*off, f"control.natural_frequency={w}"]) for w in (20, 35)]
    setup = prepare_run(loaded[0])
    robot, plan = setup.robot, setup.plan
    spec = robot.spec.copy()
    add_tracing_surface(spec, loaded[0].scenario, plan.task_path)
    plants = [setup.plant] + [build_plant(spec, robot.ee_site, robot.effort_limits, plan.waypoint_q[0],
                                          ld.scenario.control) for ld in loaded[1:]]
    together = [Collect() for _ in loaded]
    variants = [GainVariant(plant=p, control=ld.scenario.control, subscribers=[c],
                            context=dataclasses.replace(setup.context, model=p.model, scenario=ld.scenario))
                for p, ld, c in zip(plants, loaded, together)]
    outcomes = simulate_gain_variants(plan, loaded[0].scenario.sim, variants)
    assert all(o.ok for o in outcomes)
    assert plants[0].gains.kp[0] != plants[1].gains.kp[0]
    for plant, ld, collect, outcome in zip(plants, loaded, together, outcomes):
        alone = Collect()
        context = SimContext(robot=robot, model=plant.model, plan=plan, scenario=ld.scenario,
                             timestep=plant.timestep, mode=ld.scenario.control.mode)
        assert simulate(plant, plan, ld.scenario.control, ld.scenario.sim, context, [alone]) == outcome
        assert alone.outcome == collect.outcome == outcome
        assert alone.events == collect.events
        assert [len(c) for c in alone.chunks] == [len(c) for c in collect.chunks]
        for name in FIELDS:
            a = np.concatenate([getattr(c, name) for c in alone.chunks])
            b = np.concatenate([getattr(c, name) for c in collect.chunks])
            assert np.array_equal(a, b), name
