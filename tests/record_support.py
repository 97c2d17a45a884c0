"""Recorder test support: a run's data stream built from a real plan, without the physics.

The recorder tests check the recorders (what they write and how), not the
dynamics, so they feed them the *planned* trajectory as if it were measured:
``qpos = q(t)``, ``qvel = q̇(t)`` on the 1 kHz grid, the end effector from
MuJoCo's forward kinematics (``mj_kinematics``), torques from ``mj_inverse``.
End-to-end tests with the closed loop use ``sawyer-trace run`` instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from sawyer_trace.pipeline import plan_scenario
from sawyer_trace.scenario import load_scenario
from sawyer_trace.sim import SimContext, SimEvent, SimOutcome, StateChunk


@lru_cache(maxsize=4)
def circle_plan(*overrides: str):
    loaded = load_scenario("circle", overrides)
    return loaded, plan_scenario(loaded.scenario, progress=False).plan


@dataclass
class PlannedRun:
    context: SimContext
    chunks: list[StateChunk]
    events: list[SimEvent]
    outcome: SimOutcome


def planned_run(scenario, plan, robot, duration: float, chunk_steps: int = 250,
                reference_offset=(0.0, 0.0, 0.0)) -> PlannedRun:
    """The first ``duration`` s of ``plan`` as StateChunks of ``chunk_steps`` rows (1 kHz).

    The measured state is the plan itself; the reference end-effector position is the measured one minus
    ``reference_offset`` (m), so the tracking error a recorder sees is exactly that offset.
    """
    model = robot.model
    dt = model.opt.timestep
    steps = int(round(duration / dt))
    time = np.arange(steps) * dt
    sample = plan.trajectory.evaluate(time)
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, robot.ee_site)
    ee_pos = np.empty((steps, 3))
    ee_quat = np.empty((steps, 4))
    torque = np.empty((steps, model.nu))
    for k in range(steps):
        data.qpos[:] = sample.q[k]
        data.qvel[:] = sample.qd[k]
        data.qacc[:] = sample.qdd[k]
        mujoco.mj_inverse(model, data)
        torque[k] = data.qfrc_inverse
        ee_pos[k] = data.site_xpos[site]
        mujoco.mju_mat2Quat(ee_quat[k], data.site_xmat[site])
    index = np.asarray(plan.waypoint_index)
    times = np.asarray(plan.trajectory.waypoint_times)
    current = np.clip(np.searchsorted(times, time, side="left"), 0, len(index) - 1)
    waypoint = index[current]
    path = plan.task_path
    target_pos = np.asarray(path.position)[waypoint]
    target_quat = np.asarray(path.quat)[waypoint]
    saturated = np.zeros(steps, dtype=bool)
    chunks = []
    for lo in range(0, steps, chunk_steps):
        s = slice(lo, min(lo + chunk_steps, steps))
        chunks.append(StateChunk(time=time[s], qpos=sample.q[s], qvel=sample.qd[s], torque=torque[s], q_ref=sample.q[s],
                                 qd_ref=sample.qd[s], ee_pos=ee_pos[s], ee_quat=ee_quat[s], target_pos=target_pos[s],
                                 target_quat=target_quat[s], waypoint=waypoint[s], saturated=saturated[s],
                                 ref_ee_pos=ee_pos[s] - np.asarray(reference_offset), ref_ee_quat=ee_quat[s]))
    reached = [SimEvent(float(t), "waypoint_reached", {"waypoint": int(i)}) for t, i in zip(times,
                                                                                            index) if t < duration]
    events = [SimEvent(0.0, "run_start", {})] + reached + [SimEvent(steps * dt, "run_end", {})]
    context = SimContext(robot=robot, model=model, plan=plan, scenario=scenario, timestep=dt, mode="trajectory")
    return PlannedRun(context, chunks, events, SimOutcome(ok=True, steps=steps, time=steps * dt))


def feed(recorders, run: PlannedRun, summary: dict | None = None) -> list:
    """Drive ``recorders`` through ``run`` the way the simulation loop does; returns the closed files."""
    for r in recorders:
        r.on_start(run.context)
    events = sorted(run.events, key=lambda e: e.time)
    for chunk in run.chunks:
        end = chunk.time[-1]
        while events and events[0].time <= end:
            event = events.pop(0)
            for r in recorders:
                r.on_event(event)
        for r in recorders:
            r.on_chunk(chunk)
    for event in events:
        for r in recorders:
            r.on_event(event)
    for r in recorders:
        r.on_finish(run.outcome)
    files = []
    for r in recorders:
        files.extend(r.close(summary))
    return files
