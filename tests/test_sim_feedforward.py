"""The loop's feed-forward torque: inverse dynamics on the knot grid, linearly interpolated, chunk by chunk,
equals np.interp of mj_inverse at every knot (computed here directly), bit for bit."""

from __future__ import annotations

import mujoco
import numpy as np

from sawyer_trace.runner import prepare_run
from sawyer_trace.scenario import load_scenario
from sawyer_trace.sim.feedforward import Feedforward


def test_chunked_feedforward_equals_interp_of_inverse_dynamics_at_the_knots():
    loaded = load_scenario("circle", [])
    setup = prepare_run(loaded, progress=False)
    plant, trajectory = setup.plant, setup.plan.trajectory
    interval, h, nq = loaded.scenario.control.feedforward_interval, plant.timestep, plant.model.nq

    def reference(t):
        sample = trajectory.evaluate(t)
        return sample.q, sample.qd, sample.qdd

    feedforward = Feedforward(plant, interval, True)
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


def test_inverse_dynamics_is_m_qdd_plus_bias_whichever_way_the_joints_are_addressed():
    """InverseDynamics addresses consecutive joints with a slice, scattered ones with an index array: the same
    torques, and both are M(q) q̈ + c(q, q̇) − passive(q̇) from mj_fullM."""
    from sawyer_trace.control import InverseDynamics

    setup = prepare_run(load_scenario("circle", []), progress=False)
    plant = setup.plant
    model, nq = plant.dynamics, plant.dynamics.nq
    rng = np.random.default_rng(7)
    q, qd, qdd = rng.uniform(-1, 1, (3, 20, nq))
    consecutive = InverseDynamics(plant)
    scattered = InverseDynamics(plant)
    scattered._qpos, scattered._dof = np.arange(nq), np.arange(nq)
    tau = consecutive(q, qd, qdd)
    assert np.array_equal(scattered(q, qd, qdd), tau)
    tau_m, inertia = scattered.with_inertia(q, qd, qdd)
    data = mujoco.MjData(model)
    mass = np.empty((model.nv, model.nv))
    for k in range(len(q)):
        data.qpos[:], data.qvel[:] = q[k], qd[k]
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, mass)
        expected = mass @ qdd[k] + data.qfrc_bias - data.qfrc_passive
        np.testing.assert_allclose(tau[k], expected, rtol=1e-9, atol=1e-9)
        # the inertia taken from the same mj_inverse pass is mj_forward's M
        np.testing.assert_array_equal(inertia[k].reshape(nq, nq), mass)
    # and the same torques as without it
    assert np.array_equal(tau_m, tau)


def test_knots_prefetched_for_several_chunks_give_the_same_torques_in_one_evaluation():
    """prefetch() computes the knots of a group of chunks at once; the chunks' calls then evaluate nothing
    more and return the bits they return without it."""
    loaded = load_scenario("circle", [])
    setup = prepare_run(loaded, progress=False)
    plant, trajectory = setup.plant, setup.plan.trajectory
    interval, h, nq = loaded.scenario.control.feedforward_interval, plant.timestep, plant.model.nq
    evaluations = []

    def reference(t):
        evaluations.append(len(t))
        sample = trajectory.evaluate(t)
        return sample.q, sample.qd, sample.qdd

    chunks = [(first + np.arange(count)) * h for first, count in [(0, 1000), (1000, 1000), (2000, 333), (2333, 667)]]
    alone = Feedforward(plant, interval, True)
    expected = [alone(reference, t, nq) for t in chunks]
    grouped = Feedforward(plant, interval, True)
    evaluations.clear()
    grouped.prefetch(reference, np.concatenate(chunks[:3]), nq)
    got = [grouped(reference, t, nq) for t in chunks[:3]]
    assert len(evaluations) == 1  # the three chunks' knots in one evaluation
    got.append(grouped(reference, chunks[3], nq))  # past the prefetched knots: computed as before
    assert len(evaluations) == 2
    for a, b in zip(got, expected):
        assert np.array_equal(a, b)
