"""The compiled IK loop (``ik.compiled``, numba): its pieces equal their originals (daqp's box QP, MuJoCo's FK and
site Jacobian, the Python QP step that is checked against mink.solve_ik, the report's figures), and whole paths
equal the sequential solver's: the same reachable, unreachable and colliding waypoints, the same branch flips,
the joint solutions to rounding."""

from __future__ import annotations

import daqp
import mujoco
import numpy as np
import pytest
from conftest import tool_down_quat
from ik_paths import assert_on_target, flip_path, head_contact_path, random_poses, site_jacobian, wrist_limit_path
from scipy.spatial.transform import Rotation

from sawyer_trace.errors import UserError
from sawyer_trace.ik import CompiledLoop, PathIK, jacobian_figures, kernels, pose_targets, se3_rminus_jlog
from sawyer_trace.ik.compiled import jacobian_figures as compiled_figures
from sawyer_trace.model import load_sawyer
from sawyer_trace.pipeline import plan_task_path
from sawyer_trace.scenario import IKConfig, load_scenario

pytestmark = pytest.mark.skipif(not kernels.compiled_available(), reason="numba not installed (the fast extra)")


@pytest.fixture(scope="module")
def robot():
    return load_sawyer()


@pytest.fixture(scope="module")
def start(robot):
    q, *_ = PathIK(robot).solve_pose([0.6, 0.0, 0.35], tool_down_quat(), robot.neutral_q)
    return q


def _solve_box_qp(h, c, lower, upper):
    """kernels.box_qp with its scratch allocated: (x, status)."""
    n = len(c)
    x = np.zeros(n)
    status = kernels.box_qp(np.ascontiguousarray(h, dtype=float), np.ascontiguousarray(c, dtype=float),
                            np.ascontiguousarray(lower, dtype=float), np.ascontiguousarray(upper, dtype=float), x,
                            np.empty((2, n)), np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64),
                            np.empty((n, n)))
    return x, int(status)


def test_box_qp_equals_daqp():
    """Random positive definite 7x7 problems with boxes that bind a few variables, and boxes that do not hold
    0 (a joint past its limit): the active-set solution is daqp's, and it satisfies the KKT conditions."""
    rng = np.random.default_rng(4)
    bound = 0
    for trial in range(400):
        n = 7
        a = rng.normal(size=(n, n))
        h = a @ a.T + rng.uniform(1e-6, 1.0) * np.eye(n)
        c = rng.normal(size=n) * rng.choice([1e-3, 1.0, 10.0])
        lower, upper = -rng.uniform(0.0, 1.0, n), rng.uniform(0.0, 1.0, n)
        if trial % 5 == 0:  # the box does not hold 0
            shift = rng.uniform(0.1, 1.5) * rng.choice([-1, 1])
            lower, upper = lower + shift, upper + shift
        x, status = _solve_box_qp(h, c, lower, upper)
        expected, _, flag, _ = daqp.solve(h, c, np.zeros((0, n)), upper.copy(), lower.copy(), np.zeros(n, np.intc))
        assert status == 1 and flag >= 1
        np.testing.assert_allclose(x, expected, atol=1e-9 * max(1.0, np.abs(expected).max()))
        gradient = h @ x + c
        at_lower, at_upper = np.isclose(x, lower, atol=1e-12), np.isclose(x, upper, atol=1e-12)
        free = ~(at_lower | at_upper)
        assert np.all(x >= lower - 1e-12) and np.all(x <= upper + 1e-12)
        assert np.abs(gradient[free]).max(initial=0.0) < 1e-8 * max(1.0, np.abs(c).max())
        assert np.all(gradient[at_lower & ~at_upper] > -1e-8) and np.all(gradient[at_upper & ~at_lower] < 1e-8)
        bound += bool((at_lower | at_upper).any())
    assert bound > 200  # most trials exercised the active set
    _, status = _solve_box_qp(np.eye(2), np.zeros(2), np.array([0.0, 1.0]), np.array([1.0, 0.5]))
    assert status == -2  # an empty box


@pytest.mark.parametrize("scale", [1e-3, 0.05, 0.6, 2.0])
def test_se3_error_and_jacobian_equal_the_numpy_ones(scale):
    """mink's SE(3) error and log Jacobian, one frame at a time, against the batched numpy version (itself checked
    against mink in tests/test_ik_batched.py): small angles (the series), large ones, and near π."""
    rng = np.random.default_rng(12)
    frame_rot = Rotation.random(8, random_state=3).as_matrix()
    frame_pos = rng.normal(size=(8, 3))
    target_rot = frame_rot @ Rotation.from_rotvec(rng.normal(size=(8, 3)) * scale).as_matrix()
    target_pos = frame_pos + rng.normal(size=(8, 3)) * scale
    expected_error, expected_jlog = se3_rminus_jlog(target_rot, target_pos, frame_rot, frame_pos)
    for i in range(8):
        error, jlog = np.empty(6), np.empty((6, 6))
        kernels.se3_error_jlog(target_rot[i], target_pos[i], frame_rot[i], frame_pos[i], error, jlog,
                                   np.empty((14, 3, 3)))
        np.testing.assert_allclose(error, expected_error[i], atol=1e-12)
        np.testing.assert_allclose(jlog, expected_jlog[i], atol=1e-10)


def _one_waypoint(ik, q, position, quat, max_iterations):
    targets, mats, directions = pose_targets(position[None], quat[None])
    loop = CompiledLoop(ik.problem, ik.chain, ik.model.nq, targets[:, 4:], mats.reshape(1, 3, 3), directions,
                        max_iterations=max_iterations)
    loop.run(0, q)
    return loop


def test_chain_kinematics_equal_mujoco(robot):
    """With no iteration the loop evaluates the warm start: its Jacobian and frames are MuJoCo's."""
    ik = PathIK(robot)
    q, positions, quats = random_poses(robot, ik, 20, seed=6)
    data = mujoco.MjData(robot.model)
    chain = ik.chain
    for i in range(len(q)):
        loop = _one_waypoint(ik, q[i], positions[i], quats[i], max_iterations=0)
        data.qpos[:] = q[i]
        mujoco.mj_kinematics(robot.model, data)
        np.testing.assert_allclose(loop.jacobians[0], site_jacobian(robot, ik, q[i]), atol=1e-12)
        site = ik.problem.site_id
        assert loop.pos_err[0] == pytest.approx(np.linalg.norm(data.site_xpos[site] - positions[i]), abs=1e-12)
        frames: list = []
        chain.site(q[i][None], jacobian=False, frames=frames)
        for (p, r), (p2, r2) in zip(frames, loop.frames()):
            np.testing.assert_allclose(p2, p, atol=1e-12)
            np.testing.assert_allclose(r2, r, atol=1e-12)
        np.testing.assert_array_equal(loop.q[0], q[i])


@pytest.mark.parametrize("orientation", ["full", "axis"])
def test_step_equals_the_python_step(robot, orientation):
    """One iteration from q: q + Δq with Δq the Python solver's step (itself equal to mink.solve_ik to 1e-9,
    tests/test_ik.py), in both orientation modes, with the joint-limit box binding in some samples."""
    ik = PathIK(robot, IKConfig(orientation=orientation))
    q, positions, quats = random_poses(robot, ik, 24, seed=9)
    targets, _, directions = pose_targets(positions, quats)
    bound = 0
    for i in range(len(q)):
        loop = _one_waypoint(ik, q[i], positions[i], quats[i], max_iterations=1)
        ik.waypoint.data.qpos[:] = q[i]
        mujoco.mj_kinematics(robot.model, ik.waypoint.data)
        step = ik.waypoint.step(q[i], targets[i], directions[i], q[i, ik.arm])
        assert loop.iterations[0] == 1
        np.testing.assert_allclose(loop.q[0, ik.arm] - q[i, ik.arm], step, atol=1e-9)
        bound += bool(np.isclose(step, 0.95 * (robot.upper[ik.arm] - q[i, ik.arm]), atol=1e-12).any())
    assert bound >= 1, "no sample exercised an active joint limit"


def _compare(robot, ik, position, quat, q_start):
    sequential = ik.solve_path(position, quat, q_start, batched=False)
    compiled = ik.solve_path(position, quat, q_start, compiled=True)
    s, c = sequential.report, compiled.report
    np.testing.assert_array_equal(c.unreachable_indices, s.unreachable_indices)
    np.testing.assert_array_equal(c.branch_flips, s.branch_flips)
    np.testing.assert_array_equal(compiled.index, sequential.index)
    assert [bool(x) for x in c.collision] == [bool(x) for x in s.collision]
    np.testing.assert_array_equal(c.iterations, s.iterations)
    np.testing.assert_allclose(compiled.q, sequential.q, atol=1e-6)
    if len(compiled.index) > 1:
        assert c.min_singular_index == s.min_singular_index and c.min_limit_index == s.min_limit_index
        assert c.min_singular_value == pytest.approx(s.min_singular_value, rel=1e-6)
        # a joint step less its prediction: off by at most twice the solutions' difference (and rounding)
        apart = float(np.abs(compiled.q - sequential.q).max())
        assert c.max_unexplained_step == pytest.approx(s.max_unexplained_step, abs=2 * apart + 1e-9)
    assert_on_target(robot, ik, compiled, position, quat)
    return sequential, compiled


@pytest.mark.parametrize("name", ["coins", "membrane", "circle", "text"])
def test_compiled_equals_sequential_on_the_embedded_paths(robot, name):
    loaded = load_scenario(name)
    path = plan_task_path(loaded.scenario).task_path
    ik = PathIK(robot, loaded.scenario.ik)
    sequential, _ = _compare(robot, ik, np.asarray(path.position), np.asarray(path.quat), robot.neutral_q)
    assert sequential.report.reachable.all()


def test_compiled_reports_the_same_branch_flip(robot, start):
    """Two dense lines with a jump between them that swings the wrist: the flip is found at the jump by both."""
    sequential, _ = _compare(robot, PathIK(robot), *flip_path(150), start)
    assert list(sequential.report.branch_flips) == [150]


def test_compiled_reports_the_same_unreachable_waypoints(robot, start):
    """The tool turned about its axis until the wrist roll meets its limit: the rest is unreachable, for both."""
    n = 300
    sequential, _ = _compare(robot, PathIK(robot), *wrist_limit_path(n), start)
    unreachable = sequential.report.unreachable_indices
    assert 10 < len(unreachable) < n // 2 and np.array_equal(unreachable, np.arange(unreachable[0], n))


def test_compiled_reports_the_same_collisions(robot, start):
    """Out to a pose where the forearm touches the head and back: the waypoints in collision are the sequential
    solver's, each no warm start for the next (the loop runs again after each one it finds)."""
    sequential, compiled = _compare(robot, PathIK(robot), *head_contact_path(150), start)
    in_collision = sequential.report.unreachable_indices
    assert len(in_collision) > 5 and all(sequential.report.collision[i] for i in in_collision)
    def pairs(report):  # the bodies in contact at each waypoint ('' where none)
        return [c.split()[0] if c else "" for c in report.collision]

    assert pairs(compiled.report) == pairs(sequential.report)


def test_compiled_report_figures_equal_numpys(robot):
    """The compiled figures of the report equal the numpy jacobian_figures' on random Jacobians (some near singular)."""
    rng = np.random.default_rng(1)
    jac = rng.normal(size=(300, 6, 7))
    steps = rng.normal(size=(299, 6)) * 1e-3
    expected, got = jacobian_figures(jac, steps), compiled_figures(jac, steps)
    np.testing.assert_allclose(got[0], expected[0], rtol=1e-9, atol=1e-12)
    assert got[1] == expected[1] == int(np.argmin(np.linalg.svd(jac, compute_uv=False)[:, -1]))
    assert got[2] == pytest.approx(expected[2], rel=1e-12)
    assert compiled_figures(np.zeros((3, 6, 7)), np.zeros((2, 6))) is None  # J Jᵀ singular


def test_without_numba_the_key_names_the_extra(robot, monkeypatch):
    monkeypatch.setattr(kernels, "numba", None)
    with pytest.raises(UserError, match=r"ik\.compiled: .*sawyer-trace\[fast\]"):
        PathIK(robot).solve_path(np.array([[0.6, 0.0, 0.35]]), np.array([tool_down_quat()]), robot.neutral_q,
                                 compiled=True)
