"""Batched IK: its pieces equal their per-waypoint originals (mink's SE(3) log and Jacobian, MuJoCo's FK and
site Jacobian, the QP step), and whole paths solved batched equal the sequential warm start: the same
reachable and unreachable waypoints, the same branch flips, every solution on target by MuJoCo's FK, and
joint solutions within a small fraction of the flip threshold of each other (the redundant joint may settle a
little differently: both are least-motion solutions, from different warm starts)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from conftest import tool_down_quat
from ik_paths import assert_on_target, flip_path, head_contact_path, random_poses, site_jacobian, wrist_limit_path
from mink.lie import SE3
from scipy.spatial.transform import Rotation

from sawyer_trace.ik import PathIK, pose_targets, se3_rminus_jlog
from sawyer_trace.ik.batched import BatchedQP
from sawyer_trace.ik.report import path_report
from sawyer_trace.model import load_sawyer
from sawyer_trace.paths import build_task_path
from sawyer_trace.scenario import load_scenario


@pytest.fixture(scope="module")
def robot():
    return load_sawyer()


@pytest.fixture(scope="module")
def start(robot):
    q, *_ = PathIK(robot).solve_pose([0.6, 0.0, 0.35], tool_down_quat(), robot.neutral_q)
    return q


@pytest.mark.parametrize("scale", [1e-3, 0.05, 0.6, 2.0])
def test_se3_log_and_jacobian_equal_minks(scale):
    rng = np.random.default_rng(11)
    frame_rot = Rotation.random(6, random_state=2).as_matrix()
    frame_pos = rng.normal(size=(6, 3))
    target_rot = frame_rot @ Rotation.from_rotvec(rng.normal(size=(6, 3)) * scale).as_matrix()
    target_pos = frame_pos + rng.normal(size=(6, 3)) * scale
    error, jlog = se3_rminus_jlog(target_rot, target_pos, frame_rot, frame_pos)
    for i in range(6):
        target = SE3.from_rotation_and_translation(_so3(target_rot[i]), target_pos[i])
        frame = SE3.from_rotation_and_translation(_so3(frame_rot[i]), frame_pos[i])
        np.testing.assert_allclose(error[i], target.minus(frame), atol=1e-12)
        np.testing.assert_allclose(jlog[i], (target.inverse() @ frame).jlog(), atol=1e-9)


def _so3(matrix):
    from mink.lie import SO3

    return SO3.from_matrix(matrix)


def test_batched_kinematics_and_step_equal_mujoco_and_the_sequential_step(robot):
    ik = PathIK(robot)
    model = robot.model
    n = 24
    q, positions, quats = random_poses(robot, ik, n, seed=5)  # a third near a limit: the box binds, daqp takes those
    pos, rot, jac = ik.chain.site(q)
    targets, mats, directions = pose_targets(positions, quats)
    posture = q[:, ik.arm] + np.random.default_rng(5).normal(0, 0.01, (n, len(ik.arm)))
    batch = BatchedQP(ik.problem, ik.chain).step(q, pos, rot, jac, targets[:, 4:], mats.reshape(n, 3, 3), directions,
                                                 posture)
    bound = 0
    for i in range(n):
        ik.waypoint.data.qpos[:] = q[i]
        mujoco.mj_kinematics(model, ik.waypoint.data)
        np.testing.assert_allclose(pos[i], ik.waypoint.data.site_xpos[ik.problem.site_id], atol=1e-12)
        np.testing.assert_allclose(rot[i].ravel(), ik.waypoint.data.site_xmat[ik.problem.site_id], atol=1e-12)
        np.testing.assert_allclose(jac[i], site_jacobian(robot, ik, q[i]), atol=1e-12)
        ik.waypoint.data.qpos[:] = q[i]
        mujoco.mj_kinematics(model, ik.waypoint.data)
        step = ik.waypoint.step(q[i], targets[i], directions[i], posture[i])
        np.testing.assert_allclose(batch[i], step, atol=1e-9)
        bound += bool(np.isclose(q[i, ik.arm] + step, q[i, ik.arm] + 0.95 * (robot.upper[ik.arm] - q[i, ik.arm])).any())
    assert bound >= 1, "no sample exercised an active joint limit"


def _compare(robot, ik, position, quat, q_start):
    sequential = ik.solve_path(position, quat, q_start, batched=False)
    batched = ik.solve_path(position, quat, q_start, batched=True)
    s, b = sequential.report, batched.report
    np.testing.assert_array_equal(b.unreachable_indices, s.unreachable_indices)
    np.testing.assert_array_equal(b.branch_flips, s.branch_flips)
    np.testing.assert_array_equal(batched.index, sequential.index)
    assert_on_target(robot, ik, batched, position, quat)
    difference = np.abs(batched.q - sequential.q).max() if len(batched.q) else 0.0
    assert difference < 0.25 * ik.problem.flip_threshold
    return sequential, batched


@pytest.mark.parametrize("name", ["coins", "membrane", "circle"])
def test_batched_equals_sequential_on_the_embedded_paths(robot, name):
    loaded = load_scenario(name)
    path = build_task_path(loaded.scenario)
    ik = PathIK(robot, loaded.scenario.ik)
    position, quat = np.asarray(path.position), np.asarray(path.quat)
    assert len(position) > 64  # long enough for the batched passes
    sequential, _ = _compare(robot, ik, position, quat, robot.neutral_q)
    assert sequential.report.reachable.all()


def test_batched_reports_the_same_branch_flip(robot, start):
    """Two dense lines with a jump between them that swings the wrist: the flip is found at the jump by both."""
    sequential, batched = _compare(robot, PathIK(robot), *flip_path(150), start)
    assert list(sequential.report.branch_flips) == [150]


def test_batched_reports_the_same_unreachable_waypoints(robot, start):
    """The tool turned about its axis until the wrist roll meets its limit: the rest is unreachable, for both."""
    n = 300
    position, quat = wrist_limit_path(n)
    ik = PathIK(robot)
    sequential = ik.solve_path(position, quat, start, batched=False)
    batched = ik.solve_path(position, quat, start, batched=True)
    unreachable = sequential.report.unreachable_indices
    assert 10 < len(unreachable) < n // 2 and np.array_equal(unreachable, np.arange(unreachable[0], n))
    np.testing.assert_array_equal(batched.report.unreachable_indices, unreachable)
    np.testing.assert_array_equal(batched.index, sequential.index)


@pytest.mark.parametrize("head_pan", [0.0, 0.6])
def test_contact_screen_never_clears_a_configuration_mujoco_finds_in_contact(robot, head_pan):
    """Random arm configurations (many touching the pedestal or the arm itself): every one that MuJoCo's
    mj_collision finds with a contact of negative distance is one the screen leaves to MuJoCo."""
    ik = PathIK(robot)
    rng = np.random.default_rng(3)
    n = 1500
    q_start = robot.neutral_q.copy()
    q_start[robot.joint_names.index("head_pan")] = head_pan
    q = np.tile(q_start, (n, 1))
    q[:, ik.arm] = rng.uniform(robot.lower[ik.arm], robot.upper[ik.arm], (n, len(ik.arm)))
    may_touch = ik.collisions.may_touch(q, q_start)
    touching = np.array([bool(ik.collisions.contacts(x)) for x in q])
    assert touching.sum() > 100 and (~may_touch).sum() > 100  # both kinds are exercised
    assert not np.any(touching & ~may_touch)


def test_fast_report_figures_equal_the_eigendecomposition(robot, start):
    """The batched solver's report (linear solves, eigenvalues only where the minimum may be) gives the
    figures of the per-waypoint eigendecomposition: on coins, and on a path with a branch flip."""
    ik = PathIK(robot)
    loaded = load_scenario("coins")
    path = build_task_path(loaded.scenario)
    n = 150
    line = np.stack([np.full(n, 0.6), np.linspace(-0.35, -0.15, n), np.full(n, 0.3)], axis=1)
    jumped = np.vstack([line, line[::-1] + [-0.05, 0.8, -0.05]])
    quat = np.array([tool_down_quat(0.0)] * n + [tool_down_quat(2.5)] * n)
    for position, quats, q0 in [(np.asarray(path.position), np.asarray(path.quat), robot.neutral_q),
                                (jumped, quat, start)]:
        result = ik.solve_path(position, quats, q0, batched=False)
        r = result.report
        q_all = np.tile(q0, (len(position), 1))
        q_all[result.index] = result.q
        jacobians = np.zeros((len(position), 6, len(ik.arm)))
        jacobians[result.index] = [site_jacobian(robot, ik, q) for q in result.q]
        args = (position, quats, q_all, jacobians, r.converged, r.position_error, r.orientation_error,
                r.iterations, r.collision)
        slow, fast = path_report(ik.problem, *args), path_report(ik.problem, *args, fast=True)
        np.testing.assert_array_equal(fast.branch_flips, slow.branch_flips)
        assert fast.min_singular_index == slow.min_singular_index
        assert fast.min_limit_index == slow.min_limit_index and fast.min_limit_joint == slow.min_limit_joint
        assert fast.min_singular_value == pytest.approx(slow.min_singular_value, rel=1e-9)
        assert fast.max_unexplained_step == pytest.approx(slow.max_unexplained_step, rel=1e-9, abs=1e-12)
        assert fast.max_joint_step == slow.max_joint_step
    assert len(slow.branch_flips) == 1


def test_batched_reports_the_same_collisions(robot, start):
    """Out to a pose where the forearm touches the head and back: the waypoints in collision are those of the
    sequential solver, but where the sequential contact is under 0.5 mm deep at the edges (the redundant joint
    settles a little differently); every waypoint the batched solver keeps is free of contact by mj_collision."""
    position, quat = head_contact_path(150)
    ik = PathIK(robot)
    sequential = ik.solve_path(position, quat, start, batched=False)
    batched = ik.solve_path(position, quat, start, batched=True)
    in_collision = {int(i) for i in sequential.report.unreachable_indices}
    assert len(in_collision) > 5 and all(sequential.report.collision[i] for i in in_collision)
    differ = in_collision ^ {int(i) for i in batched.report.unreachable_indices}
    for i in differ:
        depth = float(sequential.report.collision[i].split()[-3])
        assert i in in_collision and depth < 0.5, (i, sequential.report.collision[i])
    data = mujoco.MjData(robot.model)
    for q in batched.q:
        data.qpos[:] = q
        mujoco.mj_kinematics(robot.model, data)
        mujoco.mj_collision(robot.model, data)
        assert all(data.contact[k].dist >= 0 for k in range(data.ncon))


def test_contact_screen_geoms_are_where_mujoco_puts_them(robot):
    """The screen's geom centres, from the batched FK frames and offsets fixed at the start, equal MuJoCo's
    geom_xpos in random configurations (head turned)."""
    ik = PathIK(robot)
    q_start = robot.neutral_q.copy()
    q_start[robot.joint_names.index("head_pan")] = -0.4
    rng = np.random.default_rng(8)
    q = np.tile(q_start, (20, 1))
    q[:, ik.arm] = rng.uniform(robot.lower[ik.arm], robot.upper[ik.arm], (20, len(ik.arm)))
    screen = ik.collisions.screen(q_start)
    frames: list = []
    ik.chain.site(q, jacobian=False, frames=frames)
    centres = screen.centres(frames)
    assert len(screen.geoms) > 5
    data = mujoco.MjData(robot.model)
    for i in range(len(q)):
        data.qpos[:] = q[i]
        mujoco.mj_kinematics(robot.model, data)
        np.testing.assert_allclose(centres[:, :, i], data.geom_xpos[screen.geoms], atol=1e-12)
