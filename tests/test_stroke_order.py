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


# ------------------------------------------------------------------ at scale (issue 23)

from sawyer_trace.paths import tour  # noqa: E402
from sawyer_trace.stroke_order import _end_solver, end_configurations, solve_from_seed  # noqa: E402


def _plain_nearest(strokes, closed, start):
    """Task-space nearest neighbour by a scan over every candidate point (the k-d tree's answer must be this)."""
    position, left, order, reverse, rotation = np.asarray(start, float), set(range(len(strokes))), [], [], {}
    while left:
        best = None
        for i in sorted(left):
            candidates = strokes[i] if closed[i] else strokes[i][[0, -1]]
            for v, p in enumerate(candidates):
                d = float(np.linalg.norm(p - position))
                if best is None or d < best[0]:
                    best = (d, i, v)
        _, i, v = best
        left.remove(i)
        order.append(i)
        if closed[i]:
            rotation[i], position = v, strokes[i][v]
            reverse.append(False)
        else:
            reverse.append(v == 1)
            position = strokes[i][0] if v == 1 else strokes[i][-1]
    return order, reverse, rotation


@pytest.mark.parametrize("seed", [3, 4])
def test_nearest_order_is_the_plain_scan(seed):
    strokes, closed = random_strokes(150, seed)
    near = nearest_order(strokes, closed, START)
    order, reverse, rotation = _plain_nearest(strokes, closed, START)
    assert near.order.tolist() == order and near.reverse.tolist() == reverse
    assert all(near.rotation[i] == v for i, v in rotation.items())


def test_the_batched_end_ik_is_the_one_at_a_time_ik(robot):
    strokes, _ = random_strokes(30, seed=5)
    solver, seed, _ = _end_solver(robot, strokes, TOOL_DOWN, IKConfig(), START)
    points = np.array([s[0] for s in strokes])
    batched = solve_from_seed(solver, points, TOOL_DOWN, seed)
    one_by_one = np.array([solver.solve_pose(p, TOOL_DOWN, seed.copy())[0][solver.arm] for p in points])
    assert np.max(np.abs(batched - one_by_one)) < 1e-6
    ends, _, _ = end_configurations(robot, strokes, TOOL_DOWN, IKConfig(), START)
    assert np.max(np.abs(ends[:, 0] - one_by_one)) < 1e-6


@pytest.mark.parametrize("count, seed", [(60, 11), (250, 12)])
def test_no_worse_than_the_full_matrix_search_up_to_500_strokes(robot, count, seed):
    """Today's search (the full travel matrix, 2-opt and Or-opt over all pairs) is kept up to 500 strokes; the
    order found is never worse than it, nor than nearest neighbour, and its travel is the plain sum."""
    strokes, closed = random_strokes(count, seed)
    arm = [robot.joint_names.index(n) for n in robot.arm_joint_names]
    vmax = robot.velocity_limits[arm]
    result = joint_time_order(robot, strokes, closed, TOOL_DOWN, IKConfig(), vmax, START, START)
    ends, start = result.end_q, result.start_q
    near = nearest_order(strokes, closed, START)
    _, _, today = search(ends, np.asarray(closed), vmax, start, candidates=[(near.order, near.reverse)])
    mine = joint_time(ends, start, vmax, result.order, result.reverse)
    assert mine == pytest.approx(result.travel_time, rel=1e-9)
    assert mine <= today + 1e-9
    assert mine <= joint_time(ends, start, vmax, near.order, near.reverse) + 1e-9
    if count <= 60:
        again = joint_time_order(robot, strokes, closed, TOOL_DOWN, IKConfig(), vmax, START, START)
        assert np.array_equal(again.order, result.order) and np.array_equal(again.reverse, result.reverse)


def _nodes(count: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stroke ends on a 2-D sheet in a 7-D space (as joint configurations of a drawing plane are)."""
    rng = np.random.default_rng(seed)
    basis = rng.normal(size=(2, 7))
    a = rng.uniform(0, 1, (count, 2))
    b = a + rng.normal(scale=0.01, size=(count, 2))
    nodes = np.stack([a @ basis, b @ basis], axis=1)
    closed = rng.uniform(size=count) < 0.1
    nodes[closed, 1] = nodes[closed, 0]
    return nodes, closed, rng.uniform(0, 1, 2) @ basis


def test_the_neighbour_search_is_deterministic_and_improves_on_greedy():
    nodes, closed, start = _nodes(3000, seed=1)
    first = tour.neighbour_search(nodes, closed, start)
    second = tour.neighbour_search(nodes.copy(), closed.copy(), start.copy())
    assert np.array_equal(first.order, second.order) and np.array_equal(first.reverse, second.reverse)
    assert sorted(first.order.tolist()) == list(range(3000))
    assert not first.reverse[closed[first.order]].any()
    # its cost is the plain sum of max |Δ| over the moves
    previous, total = start, 0.0
    for stroke, backwards in zip(first.order, first.reverse):
        a, b = (nodes[stroke, 1], nodes[stroke, 0]) if backwards else (nodes[stroke, 0], nodes[stroke, 1])
        total += float(np.max(np.abs(a - previous)))
        previous = b
    assert total == pytest.approx(first.cost, rel=1e-9)
    greedy = tour.tour_cost(nodes, start, *tour.greedy(nodes, closed, start))
    assert first.cost < 0.97 * greedy and not first.budget_hit


def test_a_time_budget_returns_the_best_order_so_far_and_says_so():
    nodes, closed, start = _nodes(2000, seed=2)
    cut = tour.neighbour_search(nodes, closed, start, budget_s=1e-9)
    assert cut.budget_hit and cut.passes == 0 and sorted(cut.order.tolist()) == list(range(2000))
    greedy = tour.tour_cost(nodes, start, *tour.greedy(nodes, closed, start))
    assert cut.cost == pytest.approx(greedy, rel=1e-12)  # the greedy tour, unimproved


def test_the_compiled_end_ik_gives_the_numpy_ends_and_the_same_order(robot):
    # ik.compiled = true solves the stroke ends with the compiled loop (numba), each from the one seed: the
    # numpy batched QP's numbers to rounding, and so the same order (both paths are checked here)
    pytest.importorskip("numba")
    count = 700  # above EXHAUSTIVE_MAX: the neighbour-list search alone, no nearest-neighbour tour
    strokes, _ = random_strokes(count, seed=21)
    closed = [False] * count
    arm = [robot.joint_names.index(n) for n in robot.arm_joint_names]
    vmax = robot.velocity_limits[arm]
    solver, seed, _ = _end_solver(robot, strokes, TOOL_DOWN, IKConfig(compiled=True), START)
    points = np.array([s[0] for s in strokes[:200]])
    compiled = solve_from_seed(solver, points, TOOL_DOWN, seed)
    plain, _, _ = _end_solver(robot, strokes, TOOL_DOWN, IKConfig(), START)
    assert np.max(np.abs(compiled - solve_from_seed(plain, points, TOOL_DOWN, seed))) < 1e-9
    one = joint_time_order(robot, strokes, closed, TOOL_DOWN, IKConfig(compiled=True), vmax, START, START)
    two = joint_time_order(robot, strokes, closed, TOOL_DOWN, IKConfig(), vmax, START, START)
    assert np.array_equal(one.order, two.order) and np.array_equal(one.reverse, two.reverse)
    assert one.travel_time == pytest.approx(two.travel_time, abs=1e-9)
    # and it is the greedy-then-local-search order: no worse than the greedy tour alone
    nodes = two.end_q / vmax
    greedy = tour.greedy(nodes, np.zeros(count, dtype=bool), two.start_q / vmax, None, tour.neighbour_lists(nodes))
    assert two.travel_time <= tour.tour_cost(nodes, two.start_q / vmax, *greedy) + 1e-12
