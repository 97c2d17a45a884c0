"""Inverse kinematics along a path of end-effector poses, with mink's formulation solved directly.

The problem (mink's, term for term)
-----------------------------------
At a configuration q each iteration takes the step Δq that solves the QP

    min_Δq  ½ Δqᵀ H Δq + cᵀ Δq    s.t.   g·(q_min − q) ≤ Δq ≤ g·(q_max − q)

with, for the tasks below stacked as weighted residuals W_k Δq ≈ w_k,
``H = Σ W_kᵀ W_k + (λ + μ) I`` and ``c = −Σ w_kᵀ W_k``:

* **FrameTask** on the end-effector site (the profile's ``ee_site``, ``right_hand`` on the
  Sawyer): error e = log(T_bt) ∈ se(3), the body twist from the site to its target;
  Jacobian −Jlog(T_tb)·ᵇJ with ᵇJ the body Jacobian (site Jacobian rotated into the
  site frame). Costs: position
  (tool x, y, z) and orientation (rotation about tool x, y, z).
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

mink builds this QP with freshly allocated arrays each call (≈200 µs); here it
is assembled in preallocated buffers and handed straight to daqp, mink's
default solver (tests check the step equals ``mink.solve_ik`` to 1e-9).

Each waypoint iterates from the previous converged solution until the
position residual ‖p − p*‖ (m) and the orientation residual (rotation angle
between the site frame and its target, or, in axis mode, the angle between
the tool axis and its target direction; rad) are within tolerance, or the
iteration cap is hit. A converged configuration in which the robot touches
itself or the scene (any contact with negative distance) is unreachable too.

Quaternions are w, x, y, z (MuJoCo order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Literal

import daqp
import mujoco
import numpy as np

from sawyer_trace._compat import se3_frame_pose, se3_jlog_tb, se3_rminus
from sawyer_trace.errors import UserError
from sawyer_trace.rotations import quats_to_matrices, relative_rotation_vectors
from sawyer_trace.scenario import IKConfig

Orientation = Literal["full", "axis"]

#: Default tolerances (the schema's, ``ik.position_tolerance`` and ``ik.orientation_tolerance_deg``).
POSITION_TOLERANCE = IKConfig().position_tolerance
ORIENTATION_TOLERANCE = math.radians(IKConfig().orientation_tolerance_deg)

_rminus = se3_rminus
_jlog_tb = se3_jlog_tb
_frame_pose = se3_frame_pose


@dataclass(frozen=True)
class IKReport:
    """What the solver found, per waypoint (arrays of length N, the input order) and for the path.

    ``position_error`` m, ``orientation_error`` rad, ``iterations`` QP steps taken;
    ``reachable`` = converged and collision-free. Path figures are over the
    reachable waypoints: ``branch_flips`` are the waypoint indices whose
    solution jumps from the previous reachable one by more than ``flip_threshold``
    rad in some joint beyond what the pose change asks for (see
    :func:`unexplained_joint_steps`); ``max_joint_step`` is the largest raw joint
    step and ``max_unexplained_step`` the largest unexplained one (rad);
    ``min_limit_distance`` rad (joint, waypoint);
    ``min_singular_value`` of the 6×7 world-frame site Jacobian of the arm
    (rows m/rad and rad/rad) and where it occurs.
    """

    position: np.ndarray
    converged: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    iterations: np.ndarray
    collision: tuple[str, ...]
    flip_threshold: float
    branch_flips: np.ndarray
    max_joint_step: float
    max_unexplained_step: float
    min_limit_distance: float
    min_limit_joint: str
    min_limit_index: int
    min_singular_value: float
    min_singular_index: int

    @property
    def reachable(self) -> np.ndarray:
        return self.converged & np.array([not c for c in self.collision], dtype=bool)

    @property
    def unreachable_indices(self) -> np.ndarray:
        return np.nonzero(~self.reachable)[0]

    def describe_waypoint(self, index: int) -> str:
        """``#i (x, y, z) m: residual … mm / …°`` plus the contact if in collision."""
        x, y, z = self.position[index]
        text = (f"#{index} ({x:.4f}, {y:.4f}, {z:.4f}) m: residual {self.position_error[index] * 1e3:.3f} mm / "
                f"{math.degrees(self.orientation_error[index]):.3f} deg")
        if not self.converged[index]:
            text += f", not converged in {self.iterations[index]} iterations"
        if self.collision[index]:
            text += f", in collision ({self.collision[index]})"
        return text

    def summary(self) -> str:
        """A few lines for the terminal."""
        n = len(self.converged)
        ok = self.reachable
        lines = [f"IK: {int(ok.sum())}/{n} waypoints reachable"
                 + (f" ({n - int(ok.sum())} left out)" if not ok.all() else "")]
        if ok.any():
            lines.append(f"  residual max {self.position_error[ok].max() * 1e3:.4f} mm, "
                         f"{math.degrees(self.orientation_error[ok].max()):.4f} deg; iterations median "
                         f"{np.median(self.iterations[ok]):.0f}, max {self.iterations[ok].max()}")
            lines.append(f"  branch flips (> {self.flip_threshold:g} rad): {len(self.branch_flips)}"
                         + (f" at {', '.join(map(str, self.branch_flips[:10]))}" if len(self.branch_flips) else "")
                         + f"; largest joint step {self.max_joint_step:.4f} rad, "
                         f"{self.max_unexplained_step:.4f} rad beyond the pose change")
            lines.append(f"  closest to a joint limit: {self.min_limit_distance:.3f} rad "
                         f"({self.min_limit_joint} at waypoint {self.min_limit_index}); "
                         f"smallest Jacobian singular value {self.min_singular_value:.4f} "
                         f"(waypoint {self.min_singular_index})")
        return "\n".join(lines)


@dataclass(frozen=True)
class IKResult:
    """Joint solutions (qpos order, rad) of the reachable waypoints and the report over all of them.

    ``q`` (M, nq); ``index`` (M,) the input index of each row; ``report`` covers all N inputs.
    """

    q: np.ndarray
    index: np.ndarray
    report: IKReport


class UnreachableWaypoints(UserError):
    """Some waypoints could not be reached; ``indices`` lists them (input order)."""

    def __init__(self, report: IKReport, *, file: str | None = None, field: str | None = None, limit: int = 10):
        self.indices = report.unreachable_indices
        shown = [report.describe_waypoint(int(i)) for i in self.indices[:limit]]
        more = f"; and {len(self.indices) - limit} more" if len(self.indices) > limit else ""
        super().__init__(f"{len(self.indices)} of {len(report.converged)} waypoints unreachable: "
                         + "; ".join(shown) + more
                         + ' (set ik.on_unreachable = "skip" to leave them out)', file=file, field=field)


class PathIK:
    """Solve a sequence of end-effector poses for the arm of ``robot`` (a :class:`sawyer_trace.model.Robot`).

    ``config`` is the scenario's ``[ik]`` section. ``config.weights`` is the MATLAB
    ``inverseKinematics`` weight vector ``[rot_x rot_y rot_z pos_x pos_y pos_z]`` (orientation first), mapped onto the
    frame task's orientation and position costs. In axis mode the roll weight
    (``rot_z``, about the tool axis) is unused and the axis-align cost is the mean
    of ``rot_x`` and ``rot_y``.
    """

    #: Global damping λ of the QP (tiny: it only keeps H positive definite) and mink's limit gain g.
    DAMPING = 1e-12
    LIMIT_GAIN = 0.95

    def __init__(self, robot, config: IKConfig = IKConfig()):
        if config.orientation not in ("full", "axis"):
            raise ValueError(f"orientation must be 'full' or 'axis', not {config.orientation!r}")
        self.robot = robot
        self.config = config
        self.model: mujoco.MjModel = robot.model
        self.data = mujoco.MjData(self.model)
        self.site_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, robot.ee_site)
        if self.site_id < 0:
            raise ValueError(f"the model has no site {robot.ee_site!r}")
        self.arm = np.array([robot.joint_names.index(n) for n in robot.arm_joint_names])
        if not np.array_equal(self.model.jnt_dofadr[self.arm], self.model.jnt_qposadr[self.arm]):
            raise ValueError("expected hinge joints with qpos index = dof index")
        self.arm_names = tuple(robot.arm_joint_names)
        self.lower = np.asarray(robot.lower, float)[self.arm]
        self.upper = np.asarray(robot.upper, float)[self.arm]
        weights = np.asarray(config.weights, dtype=float)
        self.orientation = orientation = config.orientation
        self.position_cost = weights[3:6].copy()
        self.orientation_cost = weights[0:3].copy() if orientation == "full" else np.zeros(3)
        self.axis_cost = float(np.mean(weights[0:2]))
        self.position_tolerance = config.position_tolerance
        self.orientation_tolerance = math.radians(config.orientation_tolerance_deg)
        self.max_iterations = config.max_iterations
        self.lm_damping = config.lm_damping
        self.damping = damping = self.DAMPING
        self.posture_cost = posture_cost = config.posture_cost
        self.limit_gain = limit_gain = self.LIMIT_GAIN
        self.flip_threshold = config.flip_threshold
        self.check_collisions = config.check_collisions
        n = len(self.arm)
        nv = self.model.nv
        self._jac = np.zeros((6, nv))
        self._frame_cost = np.concatenate([self.position_cost, self.orientation_cost])
        self._no_rows = np.zeros((0, n))
        self._sense = np.zeros(n, dtype=np.intc)
        self._axis = np.array([0.0, 0.0, 1.0])
        self._adjoint = np.zeros((6, 6))
        self._neg_cost = -self._frame_cost
        self._neg_cost_col = -self._frame_cost[:, None]
        self._posture2 = posture_cost ** 2
        self._base_damping = damping + posture_cost ** 2
        self._gain_upper = limit_gain * self.upper
        self._gain_lower = limit_gain * self.lower

    # ------------------------------------------------------------------ one QP step

    def _residuals(self, target: np.ndarray, target_mat: np.ndarray, direction: np.ndarray) -> tuple[float, float]:
        """Position (m) and orientation (rad) residual at the current kinematics.

        Full pose: the rotation angle θ between site and target frames, from
        ‖R − R*‖_F = 2√2·sin(θ/2) (well conditioned at small angles). Axis mode: the
        angle between the tool axis z and its target d, from ‖z − d‖ = 2·sin(θ/2).
        """
        data = self.data
        position_error = math.dist(data.site_xpos[self.site_id], target[4:])
        xmat = data.site_xmat[self.site_id]
        if self.orientation == "axis":
            chord = float(np.linalg.norm(xmat[2::3] - direction)) / 2.0
        else:
            chord = float(np.linalg.norm(xmat - target_mat)) / (2.0 * math.sqrt(2.0))
        return position_error, 2.0 * math.asin(min(chord, 1.0))

    def step(self, q: np.ndarray, target: np.ndarray, direction: np.ndarray, posture: np.ndarray) -> np.ndarray:
        """The QP step Δq (arm joints, rad) at ``q`` (full qpos, kinematics already computed there).

        ``target`` is the SE(3) target ``[w x y z, x y z]``, ``direction`` the tool-axis
        target (axis mode), ``posture`` the posture target of the arm joints.
        """
        model, data = self.model, self.data
        mujoco.mj_comPos(model, data)
        jac = self._jac
        mujoco.mj_jacSite(model, data, jac[:3], jac[3:], self.site_id)
        xmat = data.site_xmat[self.site_id]
        frame = _frame_pose(xmat, data.site_xpos[self.site_id])
        adjoint = self._adjoint  # blockdiag(Rᵀ, Rᵀ): world-aligned site Jacobian -> body Jacobian
        rot_t = xmat.reshape(3, 3).T
        adjoint[:3, :3] = rot_t
        adjoint[3:, 3:] = rot_t
        body = (adjoint @ jac)[:, self.arm]
        W = (self._neg_cost_col * _jlog_tb(target, frame)) @ body  # cost-weighted FrameTask Jacobian
        w = self._neg_cost * _rminus(target, frame)  # cost-weighted FrameTask error, -cost * e
        mu = self.lm_damping * float(w @ w)
        if self.orientation == "axis":
            d = rot_t @ direction
            skew = np.array([[0.0, d[2], -d[1]], [-d[2], 0.0, d[0]], [d[1], -d[0], 0.0]])
            W = np.vstack([W, self.axis_cost * (skew @ body[3:])])
            w = np.concatenate([w, -self.axis_cost * (self._axis - d)])
        H = W.T @ W
        H.flat[:: H.shape[0] + 1] += self._base_damping + mu
        q_arm = q[self.arm]
        c = self._posture2 * (q_arm - posture) - w @ W
        gq = self.limit_gain * q_arm
        x, _, exitflag, _ = daqp.solve(H, c, self._no_rows, self._gain_upper - gq, self._gain_lower - gq, self._sense)
        if exitflag < 1:
            raise RuntimeError(f"daqp found no step (exit flag {exitflag})")  # a bug: the box always holds 0
        return x

    # ------------------------------------------------------------------ one waypoint

    def solve_pose(self, position: np.ndarray, quat: np.ndarray, q_start: np.ndarray) -> tuple[np.ndarray, int, float, float]:
        """Iterate from ``q_start`` (full qpos) to the pose; returns (q, iterations, position err m, orientation err rad).

        ``quat`` is w, x, y, z.
        """
        target, target_mat, direction = pose_targets(np.atleast_2d(position), np.atleast_2d(quat))
        return self._solve(target[0], target_mat[0], direction[0], np.array(q_start, dtype=float))

    def _solve(self, target: np.ndarray, target_mat: np.ndarray, direction: np.ndarray,
               q: np.ndarray) -> tuple[np.ndarray, int, float, float]:
        model, data, arm = self.model, self.data, self.arm
        posture = q[arm].copy()
        iterations = 0
        while True:
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            position_error, orientation_error = self._residuals(target, target_mat, direction)
            if (position_error <= self.position_tolerance and orientation_error <= self.orientation_tolerance) \
                    or iterations == self.max_iterations:
                return q, iterations, position_error, orientation_error
            q[arm] += self.step(q, target, direction, posture)
            iterations += 1

    # ------------------------------------------------------------------ a path

    def solve_path(self, position: np.ndarray, quat: np.ndarray, q_start: np.ndarray,
                   progress: Callable[[int], None] | None = None) -> IKResult:
        """Solve every pose of a path, each warm-started from the previous reachable solution.

        ``position`` (N, 3) m, ``quat`` (N, 4) w, x, y, z; ``q_start`` (nq,) the
        configuration the first waypoint starts from (its ``head_pan`` is kept
        throughout). ``progress(k)`` is called with the number of waypoints done.
        """
        position = np.asarray(position, dtype=float)
        quat = np.asarray(quat, dtype=float)
        n = len(position)
        nq = self.model.nq
        q_all = np.empty((n, nq))
        converged = np.zeros(n, dtype=bool)
        pos_err = np.empty(n)
        ori_err = np.empty(n)
        iterations = np.empty(n, dtype=int)
        collision = [""] * n
        jacobians = np.empty((n, 6, len(self.arm)))
        warm = np.array(q_start, dtype=float)
        targets, target_mats, directions = pose_targets(position, quat)
        for i in range(n):
            q, iterations[i], pos_err[i], ori_err[i] = self._solve(targets[i], target_mats[i], directions[i], warm.copy())
            q_all[i] = q
            jacobians[i] = self._jacobian_here()
            converged[i] = pos_err[i] <= self.position_tolerance and ori_err[i] <= self.orientation_tolerance
            if converged[i] and self.check_collisions:
                collision[i] = self._contacts(q)
            if converged[i] and not collision[i]:
                warm = q
            if progress is not None and (i % 64 == 63 or i == n - 1):
                progress(i + 1)
        report = self._report(position, quat, q_all, jacobians, converged, pos_err, ori_err, iterations,
                              tuple(collision))
        keep = report.reachable
        return IKResult(q=q_all[keep], index=np.nonzero(keep)[0], report=report)

    def _contacts(self, q: np.ndarray) -> str:
        """'' when collision-free at ``q``, else the deepest contact as 'body1/body2 N mm'."""
        model, data = self.model, self.data
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        deepest, pair = 0.0, ""
        for k in range(data.ncon):
            contact = data.contact[k]
            if contact.dist < deepest:
                deepest = contact.dist
                pair = (f"{model.body(model.geom_bodyid[contact.geom1]).name}/"
                        f"{model.body(model.geom_bodyid[contact.geom2]).name} {-deepest * 1e3:.1f} mm deep")
        return pair

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """World-frame site Jacobian of the arm joints at ``q``: (6, 7), rows [linear m/rad; angular rad/rad]."""
        self.data.qpos[:] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self._jacobian_here()

    def _jacobian_here(self) -> np.ndarray:
        """:meth:`jacobian` at the configuration whose kinematics were computed last."""
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_jacSite(self.model, self.data, self._jac[:3], self._jac[3:], self.site_id)
        return self._jac[:, self.arm]

    def _report(self, position, quat, q_all, jacobians, converged, pos_err, ori_err, iterations,
                collision) -> IKReport:
        reachable = converged & np.array([not c for c in collision], dtype=bool)
        index = np.nonzero(reachable)[0]
        flips = np.zeros(0, dtype=int)
        max_step = max_unexplained = 0.0
        limit_distance, limit_joint, limit_index = math.inf, "", -1
        sigma, sigma_index = math.inf, -1
        if len(index):
            q = q_all[index][:, self.arm]
            u, singular, vt = np.linalg.svd(jacobians[index], full_matrices=False)
            if len(index) > 1:
                inverse = np.where(singular > 1e-12 * singular[:, :1], 1.0 / np.maximum(singular, 1e-300), 0.0)
                pinv = np.einsum("nji,nj,nkj->nik", vt, inverse, u)  # V Σ⁺ Uᵀ
                unexplained = unexplained_joint_steps(q, pinv, pose_steps(position[index], quat[index]))
                flips = index[1:][unexplained > self.flip_threshold]
                max_step = float(np.abs(np.diff(q, axis=0)).max())
                max_unexplained = float(unexplained.max())
            distance = np.minimum(q - self.lower, self.upper - q)
            k, j = np.unravel_index(np.argmin(distance), distance.shape)
            limit_distance, limit_joint, limit_index = float(distance[k, j]), self.arm_names[j], int(index[k])
            smallest = singular[:, -1]
            k = int(np.argmin(smallest))
            sigma, sigma_index = float(smallest[k]), int(index[k])
        return IKReport(position=position, converged=converged, position_error=pos_err, orientation_error=ori_err,
                        iterations=iterations, collision=collision, flip_threshold=self.flip_threshold,
                        branch_flips=flips, max_joint_step=max_step, max_unexplained_step=max_unexplained,
                        min_limit_distance=limit_distance, min_limit_joint=limit_joint, min_limit_index=limit_index,
                        min_singular_value=sigma, min_singular_index=sigma_index)


def pose_steps(position: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """(N-1, 6) world-frame pose changes between consecutive poses: [Δp (m), rotation vector of R_{i+1}·R_iᵀ (rad)].

    ``position`` (N, 3) m, ``quat`` (N, 4) w, x, y, z.
    """
    steps = np.zeros((len(position) - 1, 6))
    steps[:, :3] = np.diff(position, axis=0)
    steps[:, 3:] = relative_rotation_vectors(quat)
    return steps


def unexplained_joint_steps(q: np.ndarray, pinv: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Per consecutive pair, max over joints of |Δq − ½(J⁺ᵢ + J⁺ᵢ₊₁)·Δx| (rad).

    ``q`` (N, n) solutions, ``pinv`` (N, n, 6) pseudo-inverses J⁺ of the world-frame site Jacobians at them,
    ``steps`` (N-1, 6) the pose changes (:func:`pose_steps`). Following a pose change Δx
    along one IK branch moves the joints by about the (trapezoidal) pseudo-inverse
    image of Δx; a solution that jumped to another branch (elbow or wrist flipped,
    a joint wrapped by 2π) moves them far more.
    """
    predicted = 0.5 * np.einsum("nij,nj->ni", pinv[:-1] + pinv[1:], steps)
    return np.abs(np.diff(q, axis=0) - predicted).max(axis=1)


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
