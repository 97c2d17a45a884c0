"""Stroke order by joint-space time: against nearest neighbour and the input order, determinism."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sawyer_trace.model import load_sawyer
from sawyer_trace.paths.order import nearest_order
from sawyer_trace.scenario import IKConfig
from sawyer_trace.stroke_order import joint_time_order, search

TOOL_DOWN = np.array([0.0, 0.0, 1.0, 0.0])  # w, x, y, z: tool z axis along world -z
START = np.array([0.6, 0.0, 0.3])


def random_strokes(count: int, seed: int) -> tuple[list[np.ndarray], list[bool]]:
    """Short straight and bent open strokes and a few closed squares on a table, in random order."""
    rng = np.random.default_rng(seed)
    strokes, closed = [], []
    for k in range(count):
        a = np.array([rng.uniform(0.45, 0.8), rng.uniform(-0.25, 0.25), 0.1])
        if k % 8 == 7:
            side = 0.01
            strokes.append(a + np.array([[0, 0, 0], [side, 0, 0], [side, side, 0], [0, side, 0]]))
            closed.append(True)
            continue
        d = rng.normal(size=2)
        d = 0.03 * d / np.linalg.norm(d)
        bend = np.array([-d[1], d[0]]) * rng.uniform(-0.3, 0.3)
        strokes.append(np.array([a, a + np.r_[d / 2 + bend, 0], a + np.r_[d, 0]]))
        closed.append(False)
    return strokes, closed


def joint_time(ends: np.ndarray, start: np.ndarray, vmax: np.ndarray, order, reverse) -> float:
    """The travel time of an order, summed plainly: start -> first stroke, then end -> next start."""
    total, previous = 0.0, start
    for stroke, backwards in zip(order, reverse):
        first, last = (ends[stroke, 1], ends[stroke, 0]) if backwards else (ends[stroke, 0], ends[stroke, 1])
        total += float(np.max(np.abs(first - previous) / vmax))
        previous = last
    return total


@pytest.fixture(scope="module")
def robot():
    return load_sawyer()


def test_joint_time_beats_nearest_and_input_on_40_strokes(robot):
    strokes, closed = random_strokes(40, seed=7)
    arm = [robot.joint_names.index(n) for n in robot.arm_joint_names]
    vmax = robot.velocity_limits[arm]
    result = joint_time_order(robot, strokes, closed, TOOL_DOWN, IKConfig(), vmax, START, START)
    assert sorted(result.order.tolist()) == list(range(40))  # every stroke once
    assert not result.reverse[np.asarray(closed)[result.order]].any()  # loops keep their direction
    ends, start = result.end_q, result.start_q
    # the IK estimates reach the stroke ends (forward kinematics; closed strokes start at the rotated vertex)
    data = mujoco.MjData(robot.model)
    site = robot.model.site(robot.ee_site).id
    for i in (0, 7, 20):
        for e in (0, 1):
            data.qpos[:] = robot.neutral_q
            data.qpos[arm] = ends[i, e]
            mujoco.mj_kinematics(robot.model, data)
            target = np.roll(strokes[i], -int(result.rotation[i]), axis=0)[0 if (e == 0 or closed[i]) else -1]
            assert np.linalg.norm(data.site_xpos[site] - target) < 1e-4
    mine = joint_time(ends, start, vmax, result.order, result.reverse)
    assert mine == pytest.approx(result.travel_time, rel=1e-12)
    near = nearest_order(strokes, closed, START)
    assert np.array_equal(near.rotation, result.rotation)
    nearest = joint_time(ends, start, vmax, near.order, near.reverse)
    given = joint_time(ends, start, vmax, np.arange(40), np.zeros(40, dtype=bool))
    assert given == pytest.approx(result.input_time, rel=1e-12)
    assert mine <= nearest
    assert mine <= 0.7 * given
    again = joint_time_order(robot, strokes, closed, TOOL_DOWN, IKConfig(), vmax, START, START)
    assert np.array_equal(again.order, result.order) and np.array_equal(again.reverse, result.reverse)
    assert again.travel_time == result.travel_time


def test_search_finds_the_obvious_tour():
    # strokes on a line in joint space, given shuffled and some backwards: the best tour walks along the line
    rng = np.random.default_rng(3)
    k = 12
    position = np.arange(k, dtype=float)
    ends = np.zeros((k, 2, 7))
    ends[:, 0, 0] = position
    ends[:, 1, 0] = position + 0.5  # each stroke moves +0.5 on joint 0
    shuffle = rng.permutation(k)
    flips = rng.random(k) < 0.5
    ends = ends[shuffle]
    ends[flips] = ends[flips][:, ::-1]
    vmax = np.ones(7)
    order, reverse, time = search(ends, np.zeros(k, dtype=bool), vmax, start=np.zeros(7))
    assert time == pytest.approx(0.5 * (k - 1), abs=1e-12)  # only the 0.5 gaps between strokes remain
    assert np.array_equal(shuffle[order], np.arange(k)) and np.array_equal(reverse, flips[order])
