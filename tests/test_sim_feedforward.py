"""The loop's feed-forward torque: inverse dynamics on the knot grid, linearly interpolated, chunk by chunk,
equals np.interp of mj_inverse at every knot (computed here directly), bit for bit."""

from __future__ import annotations

import mujoco
import numpy as np

from sawyer_trace.runner import prepare_run
from sawyer_trace.scenario import load_scenario
from sawyer_trace.sim import _Feedforward


def test_chunked_feedforward_equals_interp_of_inverse_dynamics_at_the_knots():
    loaded = load_scenario("circle", [])
    setup = prepare_run(loaded, progress=False)
    plant, trajectory = setup.plant, setup.plan.trajectory
    interval, h, nq = loaded.scenario.control.feedforward_interval, plant.timestep, plant.model.nq

    def reference(t):
        sample = trajectory.evaluate(t)
        return sample.q, sample.qd, sample.qdd

    feedforward = _Feedforward(plant, interval, True)
    data = mujoco.MjData(plant.dynamics)
    calls = [(0, 1000), (1000, 1000), (2000, 333), (2333, 1), (2334, 667)]
    for first, count in calls + [("forget", 0), (40, 500)]:
        if first == "forget":
            feedforward.forget()
            continue
        t = (first + np.arange(count)) * h
        got = feedforward(reference, t, nq)
        knots = np.arange(np.floor(t[0] / interval + 1e-9), np.ceil(t[-1] / interval - 1e-9) + 1)
        q, qd, qdd = reference(knots * interval)
        tau = np.empty((len(knots), nq))
        for k in range(len(knots)):
            data.qpos[:], data.qvel[:], data.qacc[:] = q[k], qd[k], qdd[k]
            mujoco.mj_inverse(plant.dynamics, data)
            tau[k] = data.qfrc_inverse
        expected = np.repeat(tau, len(t), axis=0) if len(knots) == 1 else np.stack(
            [np.interp(t, knots * interval, tau[:, j]) for j in range(nq)], axis=1)
        assert np.array_equal(got, expected)
