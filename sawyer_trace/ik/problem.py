"""The IK problem of one arm, as numbers: which joints, their limits, the task costs, the tolerances.

At a configuration q each iteration takes the step Δq that solves mink's QP (term for term)

    min_Δq  ½ Δqᵀ H Δq + cᵀ Δq    s.t.   g·(q_min − q) ≤ Δq ≤ g·(q_max − q)

with, for the tasks below stacked as weighted residuals W_k Δq ≈ w_k,
``H = Σ W_kᵀ W_k + (λ + μ) I`` and ``c = −Σ w_kᵀ W_k``:

* **FrameTask** on the end-effector site (the profile's ``ee_site``, ``right_hand`` on the
  Sawyer): error e = log(T_bt) ∈ se(3), the body twist from the site to its target;
  Jacobian −Jlog(T_tb)·ᵇJ with ᵇJ the body Jacobian (site Jacobian rotated into the
  site frame). Costs: position (tool x, y, z) and orientation (rotation about tool x, y, z).
* **AxisAlignTask** (``orientation="axis"``: the tool's +z axis along a direction,
  roll free, 5 constrained DoF) instead of the orientation part of the frame
  task: error a − Rᵀt, Jacobian −[Rᵀt]ₓ·ᵇJ_ω.
* **PostureTask** with a small cost, its target the warm start of the
  current waypoint: it fixes the one redundant DoF of the 7-joint arm (least
  joint motion) without pulling the converged pose off its target (see
  NOTES-mujoco.md: a fixed posture target biases the solution by ~0.01 mm).
* **ConfigurationLimit** with gain g = 0.95, written as the box above.

``μ = lm_damping·‖w_frame‖²`` is mink's Levenberg–Marquardt term (it vanishes at
convergence, keeping Newton's quadratic rate) and λ a tiny global damping.
The step is full (mink's ``dt = 1``). Joints that are not arm joints (the Sawyer's ``head_pan``) are no
part of any task: their columns are left out of the QP and they keep the values they are given.

A waypoint has converged when the position residual ‖p − p*‖ (m) and the orientation residual (rotation
angle between the site frame and its target, or, in axis mode, the angle between the tool axis and its target
direction; rad) are within tolerance.

:class:`IKProblem` holds these numbers for one robot and ``[ik]`` section; every solver takes it (the
MuJoCo step of :mod:`~sawyer_trace.ik.step`, the batched one of :mod:`~sawyer_trace.ik.batched`, the compiled
loop of :mod:`~sawyer_trace.ik.compiled`). Quaternions are w, x, y, z (MuJoCo order).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from sawyer_trace.model import Robot
from sawyer_trace.rotations import quats_to_matrices
from sawyer_trace.scenario import IKConfig

Orientation = Literal["full", "axis"]

#: Default tolerances (the schema's, ``ik.position_tolerance`` and ``ik.orientation_tolerance_deg``).
POSITION_TOLERANCE = IKConfig().position_tolerance
ORIENTATION_TOLERANCE = math.radians(IKConfig().orientation_tolerance_deg)

#: Global damping λ of the QP (tiny: it only keeps H positive definite) and mink's limit gain g.
DAMPING = 1e-12
LIMIT_GAIN = 0.95


@dataclass(frozen=True, eq=False)
class IKProblem:
    """The numbers of the IK of one arm (see the module): made by :meth:`from_robot`.

    ``site_id`` the end-effector site; ``arm`` the arm's joints (indices into the robot's joints, which are
    also their qpos and dof addresses), ``arm_qpos`` their qpos addresses, ``arm_names``, ``lower`` and
    ``upper`` their limits (rad). Costs: ``position_cost`` and ``orientation_cost`` (3,) of the frame task
    (the orientation's zero in axis mode), ``axis_cost`` of the axis-align task, ``posture_cost``;
    ``lm_damping`` (μ's factor), ``damping`` λ, ``limit_gain`` g. A waypoint stops after ``max_iterations``
    steps or within ``position_tolerance`` (m) and ``orientation_tolerance`` (rad). ``flip_threshold`` (rad)
    and ``check_collisions`` are the report's and the path's.
    """

    site_id: int
    arm: np.ndarray
    arm_qpos: np.ndarray
    arm_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    orientation: Orientation
    position_cost: np.ndarray
    orientation_cost: np.ndarray
    axis_cost: float
    posture_cost: float
    lm_damping: float
    position_tolerance: float
    orientation_tolerance: float
    max_iterations: int
    flip_threshold: float
    check_collisions: bool
    damping: float = DAMPING
    limit_gain: float = LIMIT_GAIN

    @classmethod
    def from_robot(cls, robot: Robot, config: IKConfig = IKConfig()) -> IKProblem:
        """The problem of ``robot``'s arm (a :class:`sawyer_trace.model.Robot`) with the ``[ik]`` section ``config``.

        ``config.weights`` is the MATLAB ``inverseKinematics`` weight vector ``[rot_x rot_y rot_z pos_x pos_y
        pos_z]`` (orientation first), mapped onto the frame task's orientation and position costs. In axis mode
        the roll weight (``rot_z``, about the tool axis) is unused and the axis-align cost is the mean of
        ``rot_x`` and ``rot_y``."""
        if config.orientation not in ("full", "axis"):
            raise ValueError(f"orientation must be 'full' or 'axis', not {config.orientation!r}")
        model = robot.model
        site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, robot.ee_site)
        if site_id < 0:
            raise ValueError(f"the model has no site {robot.ee_site!r}")
        arm = np.array([robot.joint_names.index(n) for n in robot.arm_joint_names])
        if not np.array_equal(model.jnt_dofadr[arm], model.jnt_qposadr[arm]):
            raise ValueError("expected hinge joints with qpos index = dof index")
        weights = np.asarray(config.weights, dtype=float)
        return cls(site_id=site_id, arm=arm, arm_qpos=np.ascontiguousarray(model.jnt_qposadr[arm], dtype=np.int64),
                   arm_names=tuple(robot.arm_joint_names), lower=np.asarray(robot.lower, float)[arm],
                   upper=np.asarray(robot.upper, float)[arm], orientation=config.orientation,
                   position_cost=weights[3:6].copy(),
                   orientation_cost=weights[0:3].copy() if config.orientation == "full" else np.zeros(3),
                   axis_cost=float(np.mean(weights[0:2])), posture_cost=config.posture_cost,
                   lm_damping=config.lm_damping, position_tolerance=config.position_tolerance,
                   orientation_tolerance=math.radians(config.orientation_tolerance_deg),
                   max_iterations=config.max_iterations, flip_threshold=config.flip_threshold,
                   check_collisions=config.check_collisions)

    @functools.cached_property
    def frame_cost(self) -> np.ndarray:
        """The frame task's costs (6,), in its error's order [position, orientation]."""
        return np.concatenate([self.position_cost, self.orientation_cost])

    @functools.cached_property
    def posture2(self) -> float:
        """The posture cost squared (the posture task's weight on H's diagonal and in c)."""
        return self.posture_cost ** 2

    @functools.cached_property
    def base_damping(self) -> float:
        """H's diagonal term apart from μ: λ + posture cost²."""
        return self.damping + self.posture_cost ** 2

    @functools.cached_property
    def gain_lower(self) -> np.ndarray:
        """g·q_min (the box's lower bound is g·q_min − g·q)."""
        return self.limit_gain * self.lower

    @functools.cached_property
    def gain_upper(self) -> np.ndarray:
        """g·q_max."""
        return self.limit_gain * self.upper

    def converged(self, position_error, orientation_error):
        """Whether residuals (m, rad; scalars or arrays) are within the tolerances: the waypoint has converged."""
        return (position_error <= self.position_tolerance) & (orientation_error <= self.orientation_tolerance)


def pose_targets(position: np.ndarray, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Targets for N poses: SE(3) ``[w x y z, x y z]`` (N, 7) with normalised quaternions,
    rotation matrices (N, 9, row-major as MuJoCo's ``site_xmat``) and tool-axis (+z) directions (N, 3).

    ``position`` (N, 3) m; ``quat`` (N, 4) w, x, y, z.
    """
    position = np.asarray(position, dtype=float)
    quat = np.asarray(quat, dtype=float)
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    mats = quats_to_matrices(quat)
    return np.hstack([quat, position]), mats, mats[:, 2::3].copy()
