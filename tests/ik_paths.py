"""IK test support: the paths that exercise a path solver's edge cases, and the checks every solution passes.

Shared by the tests of the batched (``tests/test_ik_batched.py``) and the compiled (``tests/test_ik_compiled.py``)
solvers, which both compare against the sequential one on the same paths.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from conftest import tool_down_quat
from scipy.spatial.transform import Rotation

from sawyer_trace.ik import pose_targets


def flip_path(n: int = 150) -> tuple[np.ndarray, np.ndarray]:
    """Two dense lines with a jump between them that swings the wrist: a branch flip at waypoint ``n``."""
    first = np.stack([np.full(n, 0.6), np.linspace(-0.35, -0.15, n), np.full(n, 0.3)], axis=1)
    second = np.stack([np.full(n, 0.55), np.linspace(0.45, 0.65, n), np.full(n, 0.25)], axis=1)
    return np.vstack([first, second]), np.array([tool_down_quat(0.0)] * n + [tool_down_quat(2.5)] * n)


def wrist_limit_path(n: int = 300) -> tuple[np.ndarray, np.ndarray]:
    """The tool turned about its axis until the wrist roll meets its limit: the rest of the path is unreachable."""
    yaw = -np.linspace(0, 2 * math.pi, n)
    position = np.array([0.6, 0.0, 0.35]) + np.stack([0.1 * np.sin(yaw / 2), 0 * yaw, 0 * yaw], axis=1)
    return position, np.array([tool_down_quat(y) for y in yaw])


def head_contact_path(m: int = 150) -> tuple[np.ndarray, np.ndarray]:
    """Out to a pose where the forearm touches the head and back: a stretch of waypoints in collision."""
    a = np.linspace(0.0, 1.0, m)[:, None]
    near, far = np.array([0.6, 0.0, 0.35]), np.array([0.2, -0.2, 0.3])
    return np.vstack([near * (1 - a) + far * a, far * (1 - a) + near * a]), np.tile(tool_down_quat(), (2 * m, 1))


def random_poses(robot, ik, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` arm configurations (a third with the wrist 1 mrad from its upper limit, where the joint-limit box
    binds) and a target pose near each one's site pose: (q (n, nq), positions (n, 3), quats (n, 4) w, x, y, z)."""
    rng = np.random.default_rng(seed)
    q = np.clip(robot.neutral_q + rng.normal(0, 0.5, (n, robot.model.nq)), robot.lower + 0.01, robot.upper - 0.01)
    q[: n // 3, ik.arm[5]] = robot.upper[ik.arm[5]] - 1e-3
    pos, rot, _ = ik.chain.site(q)
    positions = pos + rng.normal(0, 0.05, (n, 3))
    turned = rot @ Rotation.from_rotvec(rng.normal(0, 0.2, (n, 3))).as_matrix()
    return q, positions, Rotation.from_matrix(turned).as_quat()[:, [3, 0, 1, 2]]


def site_jacobian(robot, ik, q: np.ndarray) -> np.ndarray:
    """MuJoCo's world-frame site Jacobian of the arm joints at ``q``: (6, n_arm), rows [linear; angular]."""
    data = mujoco.MjData(robot.model)
    data.qpos[:] = q
    mujoco.mj_kinematics(robot.model, data)
    mujoco.mj_comPos(robot.model, data)
    jac = np.zeros((6, robot.model.nv))
    mujoco.mj_jacSite(robot.model, data, jac[:3], jac[3:], ik.problem.site_id)
    return jac[:, ik.arm]


def assert_on_target(robot, ik, result, position: np.ndarray, quat: np.ndarray) -> None:
    """Every solution of ``result`` (an IKResult) puts the site on its pose within the tolerances by MuJoCo's own
    FK (the orientation in full mode), within the joint limits."""
    data = mujoco.MjData(robot.model)
    targets, mats, _ = pose_targets(position[result.index], quat[result.index])
    for q, target, mat in zip(result.q, targets, mats):
        data.qpos[:] = q
        mujoco.mj_kinematics(robot.model, data)
        assert np.linalg.norm(data.site_xpos[ik.problem.site_id] - target[4:]) <= ik.problem.position_tolerance
        if ik.problem.orientation == "full":
            chord = np.linalg.norm(data.site_xmat[ik.problem.site_id] - mat) / (2 * math.sqrt(2))
            assert 2 * math.asin(min(chord, 1.0)) <= ik.problem.orientation_tolerance
        assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
