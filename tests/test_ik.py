"""IK: the directly assembled QP equals mink's, paths converge, unreachable waypoints are listed."""

from __future__ import annotations

import math

import mink
import mujoco
import numpy as np
import pytest
from conftest import tool_down_quat
from ik_paths import site_jacobian

from sawyer_trace.ik import PathIK, UnreachableWaypoints, pose_steps, pose_targets, unexplained_joint_steps
from sawyer_trace.model import load_sawyer
from sawyer_trace.scenario import IKConfig


@pytest.fixture(scope="module")
def robot():
    return load_sawyer()


@pytest.fixture(scope="module")
def start(robot):
    """A configuration with the tool down above the membrane box (solved from neutral)."""
    ik = PathIK(robot)
    q, _, p, o = ik.solve_pose([0.6, 0.0, 0.35], tool_down_quat(), robot.neutral_q)
    assert p < 1e-5 and o < math.radians(0.01)
    return q


def membrane_grid() -> np.ndarray:
    """7 × 7 points of the membrane box (x 0.5–0.75, y −0.125–0.125, z 0.25–0.5), serpentine,
    z varying with the point as a surface would."""
    xs = np.linspace(0.5, 0.75, 7)
    ys = np.linspace(-0.125, 0.125, 7)
    points = []
    for i, x in enumerate(xs):
        row = ys if i % 2 == 0 else ys[::-1]
        for y in row:
            z = 0.25 + 0.25 * (0.5 + 0.5 * math.cos(4 * (x - 0.5)) * math.cos(6 * y))
            points.append((x, y, z))
    return np.array(points)


def fk(robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Site position (m) and rotation matrix from a fresh MjData (independent of the solver's)."""
    data = mujoco.MjData(robot.model)
    data.qpos[:] = q
    mujoco.mj_kinematics(robot.model, data)
    site = robot.model.site(robot.ee_site).id
    return data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()


def quat_matrix(quat: np.ndarray) -> np.ndarray:
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, float))
    return out.reshape(3, 3)


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.acos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1))


@pytest.mark.parametrize("orientation", ["full", "axis"])
def test_step_equals_mink_solve_ik(robot, orientation):
    """One QP step equals mink.solve_ik (FrameTask [+ AxisAlignTask] + PostureTask + ConfigurationLimit, daqp)."""
    model = robot.model
    weights = (0.7, 0.8, 0.9, 1.0, 1.2, 1.1)
    ik = PathIK(robot, IKConfig(orientation=orientation, weights=weights))
    rng = np.random.default_rng(7)
    limited = 0
    for _ in range(12):
        q = np.clip(robot.neutral_q + rng.normal(0, 0.4, model.nq), robot.lower + 0.01, robot.upper - 0.01)
        near = rng.choice(ik.arm, 3, replace=False)  # three joints within a few mrad of a limit
        q[near] = np.where(rng.random(3) < 0.5, robot.lower[near] + 0.003, robot.upper[near] - 0.003)
        posture = q[ik.arm] + rng.normal(0, 0.05, len(ik.arm))
        position = np.array([0.6, 0.05, 0.3]) + rng.normal(0, 0.1, 3)
        targets, _, directions = pose_targets(position[None], tool_down_quat(rng.uniform(-3, 3))[None])
        target, direction = targets[0], directions[0]
        ik.waypoint.data.qpos[:] = q
        mujoco.mj_kinematics(model, ik.waypoint.data)
        step = ik.waypoint.step(q, target, direction, posture)

        configuration = mink.Configuration(model, q)
        if orientation == "full":
            frame = mink.FrameTask(robot.ee_site, "site", position_cost=weights[3:], orientation_cost=weights[:3],
                                   lm_damping=1e-3)
            tasks = [frame]
        else:
            frame = mink.FrameTask(robot.ee_site, "site", position_cost=weights[3:], orientation_cost=0.0,
                                   lm_damping=1e-3)
            axis = mink.AxisAlignTask(robot.ee_site, "site", cost=np.mean(weights[:2]))
            axis.set_target(direction)
            tasks = [frame, axis]
        frame.set_target(mink.SE3(wxyz_xyz=target))
        posture_task = mink.PostureTask(model, cost=1e-3)
        posture_full = q.copy()
        posture_full[ik.arm] = posture
        posture_task.set_target(posture_full)
        velocity = mink.solve_ik(configuration, tasks + [posture_task], dt=1.0, solver="daqp", damping=1e-12,
                                 limits=[mink.ConfigurationLimit(model, gain=0.95)])
        np.testing.assert_allclose(step, velocity[ik.arm], rtol=0, atol=1e-9)
        assert velocity[list(robot.joint_names).index("head_pan")] == pytest.approx(0.0, abs=1e-12)
        q_next = q[ik.arm] + step
        limited += np.any(np.isclose(q_next, q[ik.arm] + 0.95 * (robot.upper[ik.arm] - q[ik.arm]))
                          | np.isclose(q_next, q[ik.arm] + 0.95 * (robot.lower[ik.arm] - q[ik.arm])))
    assert limited >= 1, "no sample exercised an active joint limit"


def test_membrane_grid_converges_with_fk_on_target(robot, start):
    ik = PathIK(robot, IKConfig())
    points = membrane_grid()
    quat = np.tile(tool_down_quat(), (len(points), 1))
    q_start = start.copy()
    q_start[1] = 0.3  # head_pan: held where it is put
    result = ik.solve_path(points, quat, q_start)
    report = result.report
    assert report.converged.all() and report.reachable.all()
    assert len(result.q) == len(points) and np.array_equal(result.index, np.arange(len(points)))
    assert len(report.branch_flips) == 0
    assert np.all(result.q[:, 1] == 0.3)
    target_rotation = quat_matrix(tool_down_quat())
    for q, p in zip(result.q, points):
        position, rotation = fk(robot, q)
        assert np.linalg.norm(position - p) <= 1e-5
        assert rotation_angle(rotation, target_rotation) <= math.radians(0.01)
        assert np.all(q >= robot.lower) and np.all(q <= robot.upper)


def test_report_figures_match_independent_computation(robot, start):
    ik = PathIK(robot)
    points = membrane_grid()
    result = ik.solve_path(points, np.tile(tool_down_quat(), (len(points), 1)), start)
    report = result.report
    arm = ik.arm
    q = result.q[:, arm]
    distance = np.minimum(q - robot.lower[arm], robot.upper[arm] - q)
    assert report.min_limit_distance == pytest.approx(distance.min(), abs=1e-12)
    assert report.min_limit_joint == robot.arm_joint_names[np.unravel_index(distance.argmin(), distance.shape)[1]]
    # Jacobian by central differences of FK: linear rows from positions, angular rows from rotations.
    k = report.min_singular_index
    jac = np.zeros((6, len(arm)))
    eps = 1e-6
    for j, dof in enumerate(arm):
        plus, minus = result.q[k].copy(), result.q[k].copy()
        plus[dof] += eps
        minus[dof] -= eps
        (p1, r1), (p0, r0) = fk(robot, plus), fk(robot, minus)
        jac[:3, j] = (p1 - p0) / (2 * eps)
        skew = (r1 - r0) / (2 * eps) @ fk(robot, result.q[k])[1].T
        jac[3:, j] = [skew[2, 1], skew[0, 2], skew[1, 0]]
    assert np.linalg.svd(jac, compute_uv=False)[-1] == pytest.approx(report.min_singular_value, rel=1e-5)
    assert report.max_joint_step == pytest.approx(np.abs(np.diff(q, axis=0)).max())


def test_branch_flip_is_a_joint_step_the_pose_change_does_not_explain(robot, start):
    """The same pose reached with right_j6 wrapped by 2π is a flip; a smooth path has none."""
    ik = PathIK(robot)
    points = membrane_grid()
    quat = np.tile(tool_down_quat(), (len(points), 1))
    result = ik.solve_path(points, quat, start)
    q = result.q[:, ik.arm]
    pinv = np.linalg.pinv(np.stack([site_jacobian(robot, ik, x) for x in result.q]))
    unexplained = unexplained_joint_steps(q, pinv, pose_steps(points, quat))
    raw = np.abs(np.diff(q, axis=0)).max(axis=1)
    assert len(result.report.branch_flips) == 0
    assert unexplained.max() < 0.05 * raw.max()  # grid steps of 4 cm move the joints, all explained
    assert result.report.max_unexplained_step == pytest.approx(unexplained.max())

    neutral = robot.neutral_q.copy()  # right_j6 = 3.3161: wrapping it by -2π stays in range
    wrapped = neutral.copy()
    j6 = list(robot.joint_names).index("right_j6")
    wrapped[j6] -= 2 * math.pi
    assert robot.lower[j6] <= wrapped[j6] <= robot.upper[j6]
    (p0, r0), (p1, r1) = fk(robot, neutral), fk(robot, wrapped)
    np.testing.assert_allclose(p1, p0, atol=1e-12)
    np.testing.assert_allclose(r1, r0, atol=1e-12)
    pair = np.stack([neutral, wrapped])
    pinv = np.linalg.pinv(np.stack([site_jacobian(robot, ik, x) for x in pair]))
    flip = unexplained_joint_steps(pair[:, ik.arm], pinv, np.zeros((1, 6)))
    assert flip[0] == pytest.approx(2 * math.pi)


def test_axis_mode_leaves_roll_free(robot, start):
    """Tool axis down, roll varying wildly: axis mode converges without moving the wrist roll."""
    rng = np.random.default_rng(3)
    points = membrane_grid()
    quat = np.array([tool_down_quat(rng.uniform(-math.pi, math.pi)) for _ in points])
    result = PathIK(robot, IKConfig(orientation="axis")).solve_path(points, quat, start)
    assert result.report.reachable.all()
    assert result.report.max_joint_step < 0.5
    for q, p in zip(result.q, points):
        position, rotation = fk(robot, q)
        assert np.linalg.norm(position - p) <= 1e-5
        assert math.degrees(math.acos(np.clip(-rotation[2, 2], -1, 1))) <= 0.01  # tool +z along world -z
    # the full pose follows the roll instead, so it swings the wrist
    full = PathIK(robot).solve_path(points, quat, start)
    assert full.report.max_joint_step > 0.5


def test_unreachable_waypoints_are_listed_exactly(robot, start):
    points = membrane_grid()[:10].copy()
    points[3] = [2.0, 0.3, 0.6]       # 2 m away: beyond reach
    points[6] = [-0.02, 0.0, -0.3]    # inside the pedestal (a cylinder r 0.11 m under the base)
    quat = np.tile(tool_down_quat(), (len(points), 1))
    result = PathIK(robot).solve_path(points, quat, start)
    assert list(result.report.unreachable_indices) == [3, 6]
    assert list(result.index) == [0, 1, 2, 4, 5, 7, 8, 9]
    assert result.report.position_error[3] > 0.5
    with pytest.raises(UnreachableWaypoints) as caught:
        raise UnreachableWaypoints(result.report, file="demo.toml", field="ik")
    message = str(caught.value)
    assert "\n" not in message and message.startswith("demo.toml: ik: 2 of 10 waypoints unreachable")
    assert "#3 (2.0000, 0.3000, 0.6000) m" in message and "#6 (-0.0200, 0.0000, -0.3000) m" in message
    assert message.count("#") == 2
    assert list(caught.value.indices) == [3, 6]


def test_pose_targets_match_mujoco_rotation_matrices():
    rng = np.random.default_rng(11)
    quat = rng.normal(size=(20, 4)) * rng.uniform(0.5, 2.0, (20, 1))  # not normalised on purpose
    position = rng.normal(size=(20, 3))
    targets, mats, directions = pose_targets(position, quat)
    for k in range(20):
        expected = np.empty(9)
        mujoco.mju_quat2Mat(expected, quat[k] / np.linalg.norm(quat[k]))
        np.testing.assert_allclose(mats[k], expected, atol=1e-14)
        np.testing.assert_allclose(directions[k], expected.reshape(3, 3)[:, 2], atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(targets[:, :4], axis=1), 1.0)
    np.testing.assert_allclose(targets[:, 4:], position)
