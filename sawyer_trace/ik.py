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
itself or the scene (a contact deeper than ``CONTACT_TOLERANCE``, 1 µm) is unreachable too.

Quaternions are w, x, y, z (MuJoCo order).
"""

from __future__ import annotations

import functools
import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import daqp
import mujoco
import numpy as np

from sawyer_trace import ik_compiled
from sawyer_trace._compat import se3_frame_pose, se3_jlog_tb, se3_rminus
from sawyer_trace.errors import UserError
from sawyer_trace.kinematics import site_chain
from sawyer_trace.rotations import frame_with_z, matrices_to_quats, quats_to_matrices, relative_rotation_vectors
from sawyer_trace.scenario import IKConfig

Orientation = Literal["full", "axis"]

#: Contact screens (:class:`ContactScreen`) per model and values of its joints other than the arm's.
_SCREENS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
#: Arm chains (:class:`ArmChain`) per model, site and arm joints.
_CHAINS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

#: Batched solver (:meth:`PathIK.solve_path_batched`): backbone spacing (waypoints; divided by ``BATCH_SPLIT``
#: each pass, a power of it), QP steps per pass, and the pose step that makes a jump (both ends go into the
#: backbone).
BATCH_STRIDE = 16
BATCH_ITERATIONS = 4
BATCH_SPLIT = 4
JUMP_POSITION = 0.01  # m
JUMP_ANGLE = math.radians(5.0)

#: A contact is a collision when deeper than this (m). Shallower ones are geoms that touch by construction, their
#: distance zero but for rounding: MuJoCo 4.2 puts a sphere of the official URDF's ``right_l0`` resting on the
#: pedestal's cylinder at −5.6e-17 m in some arm configurations and not in others.
CONTACT_TOLERANCE = 1e-6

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
        self.site_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, robot.ee_site)
        if self.site_id < 0:
            raise ValueError(f"the model has no site {robot.ee_site!r}")
        self.arm = np.array([robot.joint_names.index(n) for n in robot.arm_joint_names])
        self.arm_joint_ids = self.arm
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

    @functools.cached_property
    def data(self) -> mujoco.MjData:
        """The MjData of the MuJoCo calls (made on first use: the compiled solver needs it only for collisions)."""
        return mujoco.MjData(self.model)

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

    def solve_pose(self, position: np.ndarray, quat: np.ndarray,
                   q_start: np.ndarray) -> tuple[np.ndarray, int, float, float]:
        """Iterate from ``q_start`` (full qpos) to the pose.

        Returns (q, iterations, position err m, orientation err rad).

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

    def solve_path_sequential(self, position: np.ndarray, quat: np.ndarray, q_start: np.ndarray,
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
            q, iterations[i], pos_err[i], ori_err[i] = self._solve(targets[i], target_mats[i], directions[i],
                                                                   warm.copy())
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

    # ------------------------------------------------------------------ batched: many waypoints at once

    def _arm_chain(self) -> ArmChain | None:
        """The arm's :class:`ArmChain` (kept per model, site and arm joints, as the contact screens are), or None
        where the arm is not a chain of hinges."""
        if not hasattr(self, "_chain"):
            chains = _CHAINS.setdefault(self.model, {})
            key = (self.site_id, *self.arm_joint_ids.tolist())
            if key not in chains:
                try:
                    chains[key] = ArmChain(self.model, self.site_id, self.arm_joint_ids)
                except ValueError:
                    chains[key] = None
            self._chain = chains[key]
        return self._chain

    def batch_residuals(self, pos, rot, target_pos, target_rot, direction) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_residuals` for N configurations at once (positions (N, 3), rotations (N, 3, 3))."""
        position_error = np.linalg.norm(pos - target_pos, axis=1)
        if self.orientation == "axis":
            chord = np.linalg.norm(rot[:, :, 2] - direction, axis=1) / 2.0
        else:
            chord = np.linalg.norm((rot - target_rot).reshape(len(rot), 9), axis=1) / (2.0 * math.sqrt(2.0))
        return position_error, 2.0 * np.arcsin(np.minimum(chord, 1.0))

    def batch_step(self, q, pos, rot, jac, target_pos, target_rot, direction, posture) -> np.ndarray:
        """:meth:`step` for N waypoints at once: the same QP (mink's tasks, the configuration limit as a box),
        assembled for all of them in arrays. Where the unconstrained minimiser H⁻¹(−c) lies inside the box it is
        the QP's solution (H is positive definite); the few others go to daqp one by one."""
        rot_t = rot.transpose(0, 2, 1)
        body = np.concatenate([rot_t @ jac[:, :3], rot_t @ jac[:, 3:]], axis=1)
        error, jlog = se3_rminus_jlog(target_rot, target_pos, rot, pos)
        W = self._neg_cost_col * (jlog @ body)
        w = self._neg_cost * error
        mu = self.lm_damping * np.einsum("ni,ni->n", w, w)
        if self.orientation == "axis":
            d = (np.einsum("nij,j->ni", rot_t, self._axis) if direction is None
                 else np.einsum("nij,nj->ni", rot_t, direction))
            W = np.concatenate([W, self.axis_cost * (-_skew(d) @ body[:, 3:])], axis=1)
            w = np.concatenate([w, -self.axis_cost * (self._axis - d)], axis=1)
        H = W.transpose(0, 2, 1) @ W
        n = H.shape[1]
        H[:, np.arange(n), np.arange(n)] += (self._base_damping + mu)[:, None]
        q_arm = q[:, self.arm]
        c = self._posture2 * (q_arm - posture) - np.einsum("nk,nkj->nj", w, W)
        x = np.linalg.solve(H, -c[:, :, None])[:, :, 0]
        gq = self.limit_gain * q_arm
        upper, lower = self._gain_upper - gq, self._gain_lower - gq
        outside = np.flatnonzero(((x > upper) | (x < lower)).any(axis=1))
        for i in outside:
            xi, _, exitflag, _ = daqp.solve(np.ascontiguousarray(H[i]), np.ascontiguousarray(c[i]), self._no_rows,
                                            upper[i].copy(), lower[i].copy(), self._sense)
            if exitflag < 1:
                raise RuntimeError(f"daqp found no step (exit flag {exitflag})")
            x[i] = xi
        return x

    def _newton(self, q, target_pos, target_rot, direction, posture, iterations: int):
        """Up to ``iterations`` batched QP steps from ``q`` (N, nq), each waypoint stopping once within
        tolerance. Returns (q, converged, steps taken, position error, orientation error)."""
        chain = self._chain
        q = q.copy()
        n = len(q)
        steps = np.zeros(n, dtype=int)
        active = np.arange(n)
        pos_err = np.empty(n)
        ori_err = np.empty(n)
        for k in range(iterations + 1):
            pos, rot, jac = chain.site(q[active], jacobian=k < iterations)
            pe, oe = self.batch_residuals(pos, rot, target_pos[active], target_rot[active], direction[active])
            pos_err[active], ori_err[active] = pe, oe
            done = (pe <= self.position_tolerance) & (oe <= self.orientation_tolerance)
            keep = ~done
            if k == iterations or not keep.any():
                break
            moving = active[keep]
            q[moving[:, None], self.arm[None, :]] += self.batch_step(
                q[moving], pos[keep], rot[keep], jac[keep], target_pos[moving], target_rot[moving], direction[moving],
                posture[moving])
            steps[moving] += 1
            active = moving
        converged = (pos_err <= self.position_tolerance) & (ori_err <= self.orientation_tolerance)
        return q, converged, steps, pos_err, ori_err

    def solve_path(self, position: np.ndarray, quat: np.ndarray, q_start: np.ndarray,
                   progress: Callable[[int], None] | None = None, *, batched: bool | None = None,
                   compiled: bool | None = None) -> IKResult:
        """Solve every pose of a path, each on the branch of the previous reachable solution.

        ``position`` (N, 3) m, ``quat`` (N, 4) w, x, y, z; ``q_start`` (nq,) the configuration the first
        waypoint starts from (its ``head_pan`` is kept throughout). ``progress(k)`` is called with the number
        of waypoints done. ``compiled`` (default: ``ik.compiled``) runs the sequential solver's loop
        compiled (:meth:`solve_path_compiled`; numba), ahead of ``batched``. ``batched`` (default:
        ``ik.batched``) solves the path in vectorised passes
        (:meth:`solve_path_batched`; short paths and arms that are not a chain of hinges are solved in turn
        anyway); else every waypoint is warm-started from the previous solution in turn
        (:meth:`solve_path_sequential`).
        """
        if compiled is None:
            compiled = self.config.compiled
        if compiled:
            ik_compiled.require()
            if self._arm_chain() is not None:
                return self.solve_path_compiled(position, quat, q_start, progress)
        if batched is None:
            batched = self.config.batched
        if batched and self._arm_chain() is not None and len(position) > 2 * BATCH_STRIDE:
            return self.solve_path_batched(position, quat, q_start, progress)
        return self.solve_path_sequential(position, quat, q_start, progress)

    def solve_path_compiled(self, position: np.ndarray, quat: np.ndarray, q_start: np.ndarray,
                            progress: Callable[[int], None] | None = None) -> IKResult:
        """:meth:`solve_path_sequential` with the per-waypoint loop compiled (:mod:`sawyer_trace.ik_compiled`,
        numba): the same warm starts, steps and stopping rule, the numbers equal to rounding.

        The loop takes every converged solution as the next warm start; then the collision check of all of
        them at once (:class:`ContactScreen`, MuJoCo where it cannot rule a contact out) finds the first one in
        collision, which is no warm start, and the loop runs again from the waypoint after it, until no new
        one turns up. The figures of the report are :meth:`solve_path_batched`'s (``jacobian_figures``).
        """
        position = np.asarray(position, dtype=float)
        quat = np.asarray(quat, dtype=float)
        n = len(position)
        targets, target_mats, directions = pose_targets(position, quat)
        loop = CompiledLoop(self, targets[:, 4:], target_mats.reshape(n, 3, 3), directions)
        collision = [""] * n
        first, warm = 0, np.array(q_start, dtype=float)
        converged = np.zeros(n, dtype=bool)
        while first < n:
            loop.run(first, warm)
            converged = (loop.pos_err <= self.position_tolerance) & (loop.ori_err <= self.orientation_tolerance)
            if not self.check_collisions:
                break
            suspects = np.flatnonzero(converged & self._screen(q_start).may_touch(loop.frames()))
            hit = -1
            for i in suspects[suspects >= first]:
                collision[i] = self._contacts(loop.q[i])
                if collision[i]:
                    hit = int(i)
                    break
            if hit < 0:
                break
            loop.blocked[hit] = True  # no warm start: from the one after it again, from the solution before it
            earlier = np.flatnonzero(converged[:hit] & ~loop.blocked[:hit])
            first, warm = hit + 1, (loop.q[earlier[-1]].copy() if len(earlier) else np.array(q_start, dtype=float))
            collision[first:] = [""] * (n - first)
        report = self._report(position, quat, loop.q, loop.jacobians, converged, loop.pos_err, loop.ori_err,
                              loop.iterations, tuple(collision), fast=True,
                              compute_figures=ik_compiled.jacobian_figures)
        if progress is not None:
            progress(n)
        keep = report.reachable
        return IKResult(q=loop.q[keep], index=np.nonzero(keep)[0], report=report)

    def solve_path_batched(self, position: np.ndarray, quat: np.ndarray, q_start: np.ndarray,
                           progress: Callable[[int], None] | None = None) -> IKResult:
        """:meth:`solve_path_sequential`'s solutions, in vectorised passes:

        1. a backbone, solved in turn as the sequential solver does (warm start = the previous reachable
           backbone solution): every ``BATCH_STRIDE``-th waypoint, the last one, and both ends of every
           jump in the path (a pose step over ``JUMP_POSITION`` m or ``JUMP_ANGLE`` rad);
        2. the waypoints between, dividing the spacing by ``BATCH_SPLIT`` each pass: each starts from the linear
           interpolation (in path length) of its two nearest solved neighbours, which is also its posture
           target, and takes up to ``BATCH_ITERATIONS`` QP steps, all waypoints of the pass at once
           (:meth:`batch_step`);
        3. repair, in path order, with the sequential warm start from the previous reachable solution: the
           waypoints the passes left unconverged, and every branch flip the report finds, going on from a
           repaired waypoint until the solutions meet the batched ones again.

        Collisions are checked at every converged solution, as in the sequential solver. A waypoint in
        collision is no warm start and no neighbour to interpolate from; as that is rare, the passes first take
        every converged solution as reachable and check all of them at the end at once (:class:`ContactScreen`,
        then MuJoCo where it cannot rule a contact out); only if one is in collision is the path solved again
        with the check after each pass.
        """
        result = self._solve_path_batched(position, quat, q_start, progress, check_late=True)
        if result is None:
            result = self._solve_path_batched(position, quat, q_start, progress, check_late=False)
        return result

    def _solve_path_batched(self, position, quat, q_start, progress, check_late: bool) -> IKResult | None:
        """:meth:`solve_path_batched`; ``check_late``: the collision check at the end, None if one is found."""
        position = np.asarray(position, dtype=float)
        quat = np.asarray(quat, dtype=float)
        n = len(position)
        targets, target_mats, directions = pose_targets(position, quat)
        target_rot = target_mats.reshape(n, 3, 3)
        q_all = np.tile(np.asarray(q_start, dtype=float), (n, 1))
        solved = np.zeros(n, dtype=bool)
        converged = np.zeros(n, dtype=bool)
        pos_err = np.full(n, np.inf)
        ori_err = np.full(n, np.inf)
        iterations = np.zeros(n, dtype=int)
        collision = [""] * n

        def finish(i: int) -> bool:
            """Collision check of a converged waypoint; True when it is reachable."""
            if converged[i] and self.check_collisions:
                collision[i] = self._contacts(q_all[i])
            return bool(converged[i] and not collision[i])

        def finish_all(indices: np.ndarray) -> None:
            """:func:`finish` for converged waypoints at once: MuJoCo only where the screen cannot rule a contact
            out."""
            indices = indices[converged[indices]]
            if self.check_collisions and len(indices) and not check_late:
                for i in indices[self._may_touch(q_all[indices], q_start)]:
                    collision[i] = self._contacts(q_all[i])
            reachable[indices] = [not collision[i] for i in indices]

        # 1. the backbone
        steps = pose_steps(position, quat) if n > 1 else np.zeros((0, 6))
        jump = ((np.linalg.norm(steps[:, :3], axis=1) > JUMP_POSITION)
                | (np.linalg.norm(steps[:, 3:], axis=1) > JUMP_ANGLE))
        backbone = np.zeros(n, dtype=bool)
        backbone[::BATCH_STRIDE] = True
        backbone[-1] = True
        backbone[np.flatnonzero(jump)] = True
        backbone[np.flatnonzero(jump) + 1] = True
        reachable = np.zeros(n, dtype=bool)
        order = np.flatnonzero(backbone)
        # in turn, taking every converged solution as reachable; then the collision check of all at once, and
        # from the first one in collision on (its successors started from it) again, with the check in turn

        def backbone_from(first: int, warm: np.ndarray, check: bool) -> None:
            """Solve ``order[first:]`` in turn, the first from ``warm``; ``check``: the collision check of each
            in turn, else every converged one taken as reachable."""
            for i in order[first:]:
                q, iterations[i], pos_err[i], ori_err[i] = self._solve(targets[i], target_mats[i], directions[i],
                                                                       warm.copy())
                q_all[i] = q
                converged[i] = pos_err[i] <= self.position_tolerance and ori_err[i] <= self.orientation_tolerance
                solved[i] = True
                collision[i] = ""
                ok = finish(i) if check else bool(converged[i])
                if check:
                    reachable[i] = ok
                if ok:
                    warm = q

        backbone_from(0, np.array(q_start, dtype=float), check=False)
        finish_all(order)
        hit = np.flatnonzero(converged[order] & ~reachable[order])
        if len(hit):  # from the first one in collision on, again, with the check in turn
            earlier = order[:hit[0]][reachable[order[:hit[0]]]]
            backbone_from(hit[0] + 1, q_all[earlier[-1]].copy() if len(earlier) else np.array(q_start, dtype=float),
                          check=True)
        if progress is not None:
            progress(int(solved.sum()))
        # 2. the passes between
        length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(steps, axis=1))])
        stride = BATCH_STRIDE
        while stride > 1:
            stride = max(stride // BATCH_SPLIT, 1)
            new = np.flatnonzero(~solved & (np.arange(n) % stride == 0))
            known = np.flatnonzero(reachable)
            if len(new) and len(known):
                right = np.minimum(np.searchsorted(known, new), len(known) - 1)
                left = np.maximum(right - 1, 0)
                right = np.where(known[right] < new, left, right)  # past the last known one: both on the left
                lo, hi = known[left], known[right]
                span = length[hi] - length[lo]
                weight = np.where(span > 0, (length[new] - length[lo]) / np.where(span > 0, span, 1.0), 0.0)
                weight = np.clip(weight, 0.0, 1.0)[:, None]
                predicted = (1 - weight) * q_all[lo] + weight * q_all[hi]
                posture = predicted[:, self.arm]
                q, ok, taken, pe, oe = self._newton(predicted, targets[new, 4:], target_rot[new], directions[new],
                                                    posture, BATCH_ITERATIONS)
                q_all[new], converged[new], iterations[new], pos_err[new], ori_err[new] = q, ok, taken, pe, oe
                solved[new] = True
                finish_all(new)
            if progress is not None:
                progress(int(solved.sum()))
        # 3. repair: what the passes left unconverged, in path order, from the previous reachable solution
        self._repair(np.flatnonzero(~converged), q_all, converged, reachable, pos_err, ori_err,
                     iterations, collision, targets, target_mats, directions, q_start, finish)
        jacobians = np.empty((n, 6, len(self.arm)))
        frames: list = []
        _, _, jacobians[:] = self._chain.site(q_all, frames=frames)
        if check_late and self.check_collisions:
            for i in np.flatnonzero(converged & self._screen(q_start).may_touch(frames)):
                collision[i] = self._contacts(q_all[i])
                if collision[i]:
                    return None
        report = self._report(position, quat, q_all, jacobians, converged, pos_err, ori_err, iterations,
                              tuple(collision), fast=True)
        if len(report.branch_flips):  # a pass may have landed on another branch: redo those in turn
            changed = self._repair(report.branch_flips, q_all, converged, reachable, pos_err, ori_err, iterations,
                                   collision, targets, target_mats, directions, q_start, finish, follow=True)
            if changed:
                _, _, jacobians[:] = self._chain.site(q_all)
                report = self._report(position, quat, q_all, jacobians, converged, pos_err, ori_err, iterations,
                                      tuple(collision), fast=True)
        if progress is not None:
            progress(n)
        keep = report.reachable
        return IKResult(q=q_all[keep], index=np.nonzero(keep)[0], report=report)

    def _repair(self, indices, q_all, converged, reachable, pos_err, ori_err, iterations, collision, targets,
                target_mats, directions, q_start, finish, follow: bool = False) -> bool:
        """Re-solve ``indices`` in path order with the sequential warm start (the previous reachable solution).
        ``follow``: go on to the next waypoints until a re-solved one equals its earlier solution (1e-6 rad)."""
        changed = False
        pending = sorted(int(i) for i in indices)
        done_upto = -1
        for first in pending:
            if first <= done_upto:
                continue
            i = first
            while i < len(q_all):
                before = q_all[i].copy()
                earlier = np.flatnonzero(reachable[:i])
                warm = q_all[earlier[-1]].copy() if len(earlier) else np.array(q_start, dtype=float)
                q, iterations[i], pos_err[i], ori_err[i] = self._solve(targets[i], target_mats[i], directions[i], warm)
                q_all[i] = q
                converged[i] = pos_err[i] <= self.position_tolerance and ori_err[i] <= self.orientation_tolerance
                collision[i] = ""
                reachable[i] = finish(i)
                same = float(np.abs(q - before).max()) <= 1e-6
                changed |= not same
                done_upto = i
                if not follow or same:
                    break
                i += 1
        return changed

    def _may_touch(self, q: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        """(N,) bool: the configurations ``q`` (N, nq; the other joints as in ``q_start``) in which MuJoCo may
        find a contact (:class:`ContactScreen`, one per model and values of the other joints)."""
        frames: list = []
        self._chain.site(q, jacobian=False, frames=frames)
        return self._screen(q_start).may_touch(frames)

    def _screen(self, q_start: np.ndarray) -> ContactScreen:
        """The :class:`ContactScreen` of the arm with its other joints as in ``q_start`` (kept per model)."""
        others = np.ones(self.model.nq, dtype=bool)
        others[self.model.jnt_qposadr[self.arm]] = False
        key = (self.site_id, *np.asarray(q_start, dtype=float)[others].tolist())
        screens = _SCREENS.setdefault(self.model, {})
        if key not in screens:
            screens[key] = ContactScreen(self.model, self._chain, np.asarray(q_start, dtype=float))
        return screens[key]

    def _contacts(self, q: np.ndarray) -> str:
        """'' when collision-free at ``q`` (no contact deeper than :data:`CONTACT_TOLERANCE`), else the deepest
        contact as 'body1/body2 N mm'."""
        model, data = self.model, self.data
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        deepest, pair = -CONTACT_TOLERANCE, ""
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
                collision, fast: bool = False, compute_figures: Callable | None = None) -> IKReport:
        """The path figures. ``fast`` (the batched and compiled solvers): the same figures from
        ``compute_figures`` (default :func:`jacobian_figures`: linear solves, and an eigenproblem only where the
        smallest singular value may be); else from one eigendecomposition of J Jᵀ per waypoint (the sequential
        solver's figures, unchanged)."""
        reachable = converged & np.array([not c for c in collision], dtype=bool)
        index = np.nonzero(reachable)[0]
        flips = np.zeros(0, dtype=int)
        max_step = max_unexplained = 0.0
        limit_distance, limit_joint, limit_index = math.inf, "", -1
        sigma, sigma_index = math.inf, -1
        figures = None
        if len(index) > 1 and fast:
            q = q_all[index][:, self.arm]
            figures = (compute_figures or jacobian_figures)(jacobians[index], pose_steps(position[index], quat[index]))
        if figures is not None:
            predicted, k, sigma = figures
            unexplained = np.abs(np.diff(q, axis=0) - predicted).max(axis=1)
            flips = index[1:][unexplained > self.flip_threshold]
            max_step = float(np.abs(np.diff(q, axis=0)).max())
            max_unexplained = float(unexplained.max())
            distance = np.minimum(q - self.lower, self.upper - q)
            k_limit, j = np.unravel_index(np.argmin(distance), distance.shape)
            limit_distance, limit_joint, limit_index = float(distance[k_limit, j]), self.arm_names[j], \
                int(index[k_limit])
            sigma_index = int(index[k])
        elif len(index):
            q = q_all[index][:, self.arm]
            jac = jacobians[index]
            # J = U Σ Vᵀ (6 x 7): J Jᵀ = U Σ² Uᵀ gives U and σ² (a 6x6 symmetric eigenproblem, cheaper than
            # the SVD), and J⁺ = V Σ⁻¹ Uᵀ = Jᵀ U Σ⁻² Uᵀ
            squares, u = np.linalg.eigh(jac @ jac.transpose(0, 2, 1))
            squares = np.maximum(squares, 0.0)
            singular = np.sqrt(squares[:, ::-1])  # descending, as the SVD gives them
            if len(index) > 1:
                inverse = np.where(squares > 1e-24 * squares[:, -1:], 1.0 / np.maximum(squares, 1e-300), 0.0)
                pinv = jac.transpose(0, 2, 1) @ ((u * inverse[:, None, :]) @ u.transpose(0, 2, 1))  # Jᵀ U Σ⁻² Uᵀ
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


def jacobian_figures(jac: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, int, float] | None:
    """For M >= 2 Jacobians ``jac`` (M, 6, n) of full row rank and the M-1 pose ``steps`` (M-1, 6) between them:
    the trapezoidal joint steps ½(J⁺ᵢ + J⁺ᵢ₊₁)·Δxᵢ (M-1, n) of :func:`unexplained_joint_steps`, and where the
    smallest singular value of all is, and its value. None when a J Jᵀ is singular (use the SVD instead).

    J⁺Δx = Jᵀ X Δx with X = (J Jᵀ)⁻¹ = L⁻ᵀ L⁻¹ from the Cholesky factor L (batched). The smallest
    singular value of J is 1/√λmax(X): λmax(X) lies between the Rayleigh quotient of X at a vector after a
    few power steps and ‖X⁴‖_F^¼ (at most 6^⅛ above it), so only the waypoints whose bound interval reaches
    below the best upper bound get an exact eigenvalue solve.
    """
    m = len(jac)
    a = jac @ jac.transpose(0, 2, 1)
    try:
        lower = np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        return None
    factor = _lower_inverse(lower.transpose(1, 2, 0))  # L⁻¹, (6, 6, M)
    if not np.isfinite(factor).all():
        return None
    factor = factor.transpose(2, 0, 1)
    inverse = factor.transpose(0, 2, 1) @ factor  # X = L⁻ᵀ L⁻¹
    rhs = np.zeros((m, 6, 2))
    rhs[1:, :, 0] = steps  # Δx_{i-1} at waypoint i
    rhs[:-1, :, 1] = steps  # Δx_i at waypoint i
    image = jac.transpose(0, 2, 1) @ (inverse @ rhs)  # (M, n, 2): J⁺ᵢΔx_{i-1}, J⁺ᵢΔxᵢ
    predicted = 0.5 * (image[:-1, :, 1] + image[1:, :, 0])
    v = np.ones((m, 6))
    for _ in range(4):
        v = np.einsum("nij,nj->ni", inverse, v)
        v /= np.linalg.norm(v, axis=1, keepdims=True)
    rayleigh = np.einsum("ni,nij,nj->n", v, inverse, v)  # <= λmax(X)
    square = inverse @ inverse
    fourth = square @ square
    upper = np.sqrt(np.sqrt(np.sqrt(np.einsum("nij,nij->n", fourth, fourth))))  # ||X⁴||_F^¼ >= λmax(X)
    if not (np.isfinite(upper).all() and (rayleigh > 0).all()):
        return None
    return (predicted, *smallest_singular_value(jac, rayleigh, upper))


def smallest_singular_value(jac: np.ndarray, rayleigh: np.ndarray, upper: np.ndarray) -> tuple[int, float]:
    """Where the smallest singular value of the Jacobians ``jac`` (M, 6, n) is, and its value, from bounds on
    λmax(X) per waypoint, X = (J Jᵀ)⁻¹ (``rayleigh`` <= λmax <= ``upper``, see :func:`jacobian_figures`): only
    the waypoints whose upper bound reaches the largest lower bound can hold it, and get an exact eigenvalue
    solve of J Jᵀ."""
    candidates = np.flatnonzero(upper >= rayleigh.max() * (1.0 - 1e-12))  # upper >= rayleigh but for rounding
    chosen = jac[candidates]
    smallest = np.sqrt(np.maximum(np.linalg.eigvalsh(chosen @ chosen.transpose(0, 2, 1))[:, 0], 0.0))
    k = int(np.argmin(smallest))
    return int(candidates[k]), float(smallest[k])


def _lower_inverse(lower: np.ndarray) -> np.ndarray:
    """Inverses of lower-triangular matrices (k, k, M) by forward substitution, vectorised over M."""
    k = lower.shape[0]
    out = np.zeros_like(lower)
    for i in range(k):
        out[i, i] = 1.0 / lower[i, i]
        for j in range(i):
            total = lower[i, j] * out[j, j]
            for t in range(j + 1, i):
                total = total + lower[i, t] * out[t, j]
            out[i, j] = -total * out[i, i]
    return out


def pose_steps(position: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """(N-1, 6) world-frame pose changes between consecutive poses: [Δp (m), rotation vector of R_{i+1}·R_iᵀ (rad)].

    ``position`` (N, 3) m, ``quat`` (N, 4) w, x, y, z.
    """
    position = np.asarray(position, dtype=float)
    quat = np.asarray(quat, dtype=float)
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


# ---------------------------------------------------------------------------------------------------------
# Batched: the same per-waypoint problem, solved for many waypoints at once
# ---------------------------------------------------------------------------------------------------------


def _skew(v: np.ndarray) -> np.ndarray:
    """[v]x for vectors (N, 3) -> (N, 3, 3)."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _so3_log(rot: np.ndarray) -> np.ndarray:
    """Rotation vectors (N, 3) of rotation matrices (N, 3, 3), through the unit quaternion (accurate near 0)."""
    quat = matrices_to_quats(rot)
    w, v = quat[:, 0], quat[:, 1:]
    s = np.linalg.norm(v, axis=1)
    safe = np.where(s > 1e-12, s, 1.0)
    scale = np.where(s > 1e-12, 2.0 * np.arctan2(s, w) / safe, 2.0 / np.maximum(w, 1e-300))
    return v * scale[:, None]


def _series(theta: np.ndarray, exact, terms: tuple[float, float, float], small: float = 0.05) -> np.ndarray:
    """``exact(θ)`` where θ >= ``small``, else the Taylor series c0 + c1 θ² + c2 θ⁴ (no cancellation)."""
    t2 = theta * theta
    series = terms[0] + terms[1] * t2 + terms[2] * t2 * t2
    big = theta >= small
    if not big.any():
        return series
    out = series.copy()
    out[big] = exact(theta[big])
    return out


def se3_rminus_jlog(target_rot, target_pos, rot, pos) -> tuple[np.ndarray, np.ndarray]:
    """For N frames (R, p) and targets (R*, p*): mink's ``target.minus(frame)`` = log(frame⁻¹ target) (N, 6),
    tangent order [v, ω], and ``jlog(target⁻¹ frame)`` (N, 6, 6), the inverse right Jacobian of SE(3) at
    log(target⁻¹ frame) = −log(frame⁻¹ target). ``tests/test_ik.py`` checks both against mink's own."""
    rel_rot = rot.transpose(0, 2, 1) @ target_rot  # Rᵀ R*
    rel_pos = np.einsum("nji,nj->ni", rot, target_pos - pos)  # Rᵀ (p* − p)
    phi = _so3_log(rel_rot)
    theta = np.linalg.norm(phi, axis=1)
    big_phi = _skew(phi)
    phi2 = big_phi @ big_phi
    # V⁻¹(φ) = I − ½Φ + d Φ², d = 1/θ² − (1 + cos θ) / (2 θ sin θ)
    d = _series(theta, lambda t: 1.0 / t ** 2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t)), (1 / 12, 1 / 720, 1 / 30240))
    eye = np.eye(3)
    v_inv = eye - 0.5 * big_phi + d[:, None, None] * phi2
    rho = np.einsum("nij,nj->ni", v_inv, rel_pos)
    error = np.concatenate([rho, phi], axis=1)
    # τ = log(target⁻¹ frame) = −error; Jr⁻¹(τ) = [[Jr⁻¹(φ'), −Jr⁻¹(φ') Q_r Jr⁻¹(φ')], [0, Jr⁻¹(φ')]], φ' = −φ
    rho_t = -rho
    big = -big_phi  # [φ']x
    big2 = phi2
    jr_inv = eye + 0.5 * big + d[:, None, None] * big2
    # Q_r(ρ, φ) = Q_l(−ρ, −φ) (Barfoot's Q with the signs flipped)
    p = _skew(-rho_t)
    f = -big
    a = _series(theta, lambda t: (t - np.sin(t)) / t ** 3, (1 / 6, -1 / 120, 1 / 5040))[:, None, None]
    b = _series(theta, lambda t: (t * t + 2 * np.cos(t) - 2) / (2 * t ** 4),
                (1 / 24, -1 / 720, 1 / 40320))[:, None, None]
    c = _series(theta, lambda t: (2 * t - 3 * np.sin(t) + t * np.cos(t)) / (2 * t ** 5),
                (1 / 120, -1 / 2520, 1 / 120960))[:, None, None]
    fp, pf = f @ p, p @ f
    fpf = fp @ f
    ff = f @ f
    q = (0.5 * p + a * (fp + pf + fpf) + b * (ff @ p + pf @ f - 3 * fpf) + c * (fpf @ f + f @ fpf))
    jlog = np.zeros((len(rot), 6, 6))
    jlog[:, :3, :3] = jr_inv
    jlog[:, 3:, 3:] = jr_inv
    jlog[:, :3, 3:] = -jr_inv @ q @ jr_inv
    return error, jlog


class CompiledLoop:
    """The arrays of :func:`sawyer_trace.ik_compiled.solve_path` for one path of ``ik`` (a :class:`PathIK`) and its
    targets (positions (N, 3), rotations (N, 3, 3), tool-axis directions (N, 3)); :meth:`run` fills them.

    Per waypoint: ``q`` (N, nq), ``iterations``, ``pos_err``, ``ori_err``, the world Jacobian of the arm at the
    solution ``jacobians`` (N, 6, n_arm) and the chain's frames there (:meth:`frames`); ``blocked`` (N,) marks
    converged waypoints that are no warm start (in collision)."""

    def __init__(self, ik: PathIK, target_pos: np.ndarray, target_rot: np.ndarray, directions: np.ndarray,
                 max_iterations: int | None = None):
        chain = ik._arm_chain()
        if chain is None:
            raise ValueError("the compiled solver needs an arm that is a chain of hinges (see ArmChain)")
        self.ik, self.chain = ik, chain
        self.max_iterations = ik.max_iterations if max_iterations is None else max_iterations
        n, n_steps, n_arm = len(target_pos), len(chain.steps), len(ik.arm)
        self.targets = (np.ascontiguousarray(target_pos, dtype=float), np.ascontiguousarray(target_rot, dtype=float),
                        np.ascontiguousarray(directions, dtype=float))
        self.q = np.empty((n, ik.model.nq))
        self.iterations = np.zeros(n, dtype=np.int64)
        self.pos_err = np.empty(n)
        self.ori_err = np.empty(n)
        self.jacobians = np.empty((n, 6, n_arm))
        self.frames_pos = np.empty((n_steps, 3, n))
        self.frames_rot = np.empty((n_steps, 3, 3, n))
        self.blocked = np.zeros(n, dtype=np.bool_)
        self.params = np.concatenate([ik._frame_cost, [ik.axis_cost, ik.lm_damping, ik._base_damping, ik._posture2,
                                                       ik.limit_gain]])
        self.arm_adr = np.ascontiguousarray(ik.model.jnt_qposadr[ik.arm], dtype=np.int64)

    def run(self, first: int, warm: np.ndarray) -> None:
        """Waypoints ``first`` on, the first warm-started from ``warm`` (full qpos), each next one from the
        previous converged solution that is not ``blocked``."""
        ik = self.ik
        failed = ik_compiled.solve_path(
            *self.chain.compiled_constants(), self.arm_adr, *self.targets, self.params, ik._gain_lower,
            ik._gain_upper, ik.orientation == "axis", ik.position_tolerance, ik.orientation_tolerance,
            self.max_iterations, self.blocked, first, np.array(warm, dtype=float), self.q, self.iterations,
            self.pos_err, self.ori_err, self.jacobians, self.frames_pos, self.frames_rot)
        if failed >= 0:
            raise RuntimeError(f"the box QP found no step at waypoint {failed}")  # a bug: H is positive definite

    def frames(self) -> list:
        """The chain's frames at the solutions, as :meth:`ArmChain.site` gives them (for :class:`ContactScreen`)."""
        return [(self.frames_pos[s], self.frames_rot[s]) for s in range(len(self.frames_pos))]


class ArmChain:
    """Batched forward kinematics and site Jacobian of a serial chain of hinges (world -> site), numpy.

    Every hinge is folded to turn about its own frame's z axis (as :mod:`sawyer_trace.kinematics` does),
    so a body costs one constant 3x3 product and one z rotation for all configurations at once. The
    world-frame site Jacobian of the chain's joints: linear z_j x (p − o_j), angular z_j.
    """

    def __init__(self, model: mujoco.MjModel, site_id: int, joints: np.ndarray):
        self.steps = []
        self.bodies = site_chain(model, site_id)  # the body of each step, world to site
        self.folds = []  # per step F_b: the step's frame is (body position, body rotation · F_b)
        previous = np.eye(3)
        adrs = []
        for b in self.bodies:
            n = model.body_jntnum[b]
            if n == 0:
                self.steps.append((previous.T @ _quat_matrix(model.body_quat[b]) @ previous,
                                   previous.T @ model.body_pos[b], -1))
                self.folds.append(previous)
                continue
            j = model.body_jntadr[b]
            if n != 1 or model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or model.jnt_pos[j].any():
                raise ValueError("the arm is not a chain of single hinges at the body origins")
            frame = frame_with_z(model.jnt_axis[j])
            self.steps.append((previous.T @ _quat_matrix(model.body_quat[b]) @ frame, previous.T @ model.body_pos[b],
                               int(model.jnt_qposadr[j])))
            adrs.append(int(model.jnt_qposadr[j]))
            self.folds.append(frame)
            previous = frame
        if sorted(adrs) != sorted(int(model.jnt_qposadr[j]) for j in joints):
            raise ValueError("the chain to the site does not move exactly the arm joints")
        order = [int(model.jnt_qposadr[j]) for j in joints]
        self.columns = [order.index(a) for a in adrs]
        self.site_offset = previous.T @ model.site_pos[site_id]
        self.site_rotation = previous.T @ _quat_matrix(model.site_quat[site_id])

    def compiled_constants(self) -> tuple:
        """The chain as arrays for :func:`sawyer_trace.ik_compiled.chain_site`: per step the constant rotation
        (S, 3, 3) and offset (S, 3) and the qpos address of its hinge (S,; −1 none), then the site's offset (3,)
        and rotation (3, 3) in the last hinge's frame, and the arm column of each hinge (in chain order)."""
        if not hasattr(self, "_compiled"):
            self._compiled = (np.ascontiguousarray([s[0] for s in self.steps], dtype=float),
                              np.ascontiguousarray([s[1] for s in self.steps], dtype=float),
                              np.array([s[2] for s in self.steps], dtype=np.int64),
                              np.ascontiguousarray(self.site_offset, dtype=float),
                              np.ascontiguousarray(self.site_rotation, dtype=float),
                              np.array(self.columns, dtype=np.int64))
        return self._compiled

    def site(self, qpos: np.ndarray, jacobian: bool = True, frames: list | None = None):
        """Site position (N, 3), rotation (N, 3, 3) and world Jacobian (N, 6, n_arm) or None. ``frames``, a
        list, gets each step's frame, "structure of arrays": position (3, N), folded rotation (3, 3, N) (see
        ``folds``).

        Computed in that layout (each batched 3x3 product is a few vectorised multiply-adds over N, skipping
        the zeros of the constants): the same transforms as ``mj_kinematics`` to rounding."""
        n = len(qpos)
        rot = None  # (3, 3, N); before the first joint the constant ``fixed`` (3, 3)
        fixed = np.eye(3)
        pos = np.zeros(3)
        axes, origins = [], []
        angles = qpos.T
        for constant, offset, adr in self.steps:
            if rot is None:
                pos = pos + fixed @ offset
                fixed = fixed @ constant
            else:
                pos = pos + _soa_apply(rot, offset)
                rot = _soa_rotate(rot, constant)
            if adr >= 0:
                c, s = np.cos(angles[adr]), np.sin(angles[adr])
                if rot is None:  # the first joint: its frame is the constant one turned about z
                    rot = np.empty((3, 3, n))
                    rot[:, 0] = fixed[:, 0:1] * c + fixed[:, 1:2] * s
                    rot[:, 1] = fixed[:, 1:2] * c - fixed[:, 0:1] * s
                    rot[:, 2] = fixed[:, 2:3]
                    pos = np.broadcast_to(pos[:, None], (3, n))
                else:
                    x, y = rot[:, 0], rot[:, 1]
                    turned = np.empty_like(rot)
                    turned[:, 0] = x * c + y * s
                    turned[:, 1] = y * c - x * s
                    turned[:, 2] = rot[:, 2]
                    rot = turned
                axes.append(rot[:, 2])
                origins.append(pos)
            if frames is not None:
                if rot is None:
                    frames.append((np.broadcast_to(pos[:, None], (3, n)),
                                   np.broadcast_to(fixed[:, :, None], (3, 3, n))))
                else:
                    frames.append((pos, rot))
        site_pos = pos + _soa_apply(rot, self.site_offset)
        site_rot = _soa_rotate(rot, self.site_rotation)
        site_pos_n, site_rot_n = site_pos.T, site_rot.transpose(2, 0, 1)
        if not jacobian:
            return site_pos_n, site_rot_n, None
        jac = np.empty((6, len(axes), n))
        for column, z, o in zip(self.columns, axes, origins):
            r = site_pos - o  # z x r, written out
            jac[0, column] = z[1] * r[2] - z[2] * r[1]
            jac[1, column] = z[2] * r[0] - z[0] * r[2]
            jac[2, column] = z[0] * r[1] - z[1] * r[0]
            jac[3:, column] = z
        return site_pos_n, site_rot_n, jac.transpose(2, 0, 1)


def _soa_apply(rot: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """rot (3, 3, N) @ a constant vec (3,) -> (3, N), skipping zero entries."""
    out = None
    for j in range(3):
        if vec[j] != 0.0:
            term = rot[:, j] * vec[j]
            out = term if out is None else out + term
    return np.zeros(rot.shape[::2]) if out is None else out


def _soa_rotate(rot: np.ndarray, const: np.ndarray) -> np.ndarray:
    """rot (3, 3, N) @ const (3, 3) -> (3, 3, N), skipping zero entries of ``const``."""
    out = np.empty_like(rot)
    for k in range(3):
        column = None
        for j in range(3):
            if const[j, k] != 0.0:
                term = rot[:, j] * const[j, k]
                column = term if column is None else column + term
        out[:, k] = 0.0 if column is None else column
    return out


def _quat_matrix(quat: np.ndarray) -> np.ndarray:
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


class ContactScreen:
    """An exact screen in numpy before MuJoCo's collision test: which configurations of the arm *may* have a
    contact with negative distance, so that MuJoCo (:meth:`PathIK._contacts`) runs only for those.

    The geom pairs are the ones MuJoCo's collision detection can test (contype/conaffinity, different weld
    bodies, the parent filter, the model's excludes, plus its explicit pairs). Every other joint than the arm's
    keeps its value of ``q_ref`` (the path's start), so each collision geom is fixed in the frame of one step
    of :class:`ArmChain` (its nearest ancestor on the chain) or in the world. A pair fixed in one frame, or
    moved relative to each other by one arm joint only, is decided here once: MuJoCo's ``mj_geomDistance``
    over the joint's whole turn (``SAMPLES`` angles; between two samples no point of the moving geom moves
    more than ρ·δ/2, ρ its farthest reach from the axis) either keeps it clear by more than that (the pair
    is left out) or not (MuJoCo checks it every time). The other pairs are screened per configuration with
    MuJoCo's own bounding spheres (``geom_rbound``; a plane is a half-space): a pair whose spheres are
    apart cannot penetrate. ``tests/test_ik_batched.py`` checks the screen against ``mj_collision``.
    """

    SAMPLES = 120
    SLACK = 1e-4  # m, beyond the sampling bound, for the distance query's own tolerance

    def __init__(self, model: mujoco.MjModel, chain: ArmChain, q_ref: np.ndarray):
        flags = int(model.opt.disableflags)
        self.always = bool(flags & (int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
                                    | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)))  # then: no screen
        data = mujoco.MjData(model)
        data.qpos[:] = q_ref
        mujoco.mj_kinematics(model, data)
        step_of = {b: k for k, b in enumerate(chain.bodies)}
        weld, parent = model.body_weldid, model.body_parentid

        def anchor(body: int) -> int:
            while body != 0 and body not in step_of:
                body = int(parent[body])
            return step_of.get(body, -1)

        geoms = [g for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]]
        excluded = {(int(s) >> 16, int(s) & 0xFFFF) for s in model.exclude_signature}
        filter_parent = not flags & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
        pairs = set()
        for i, g1 in enumerate(geoms):
            for g2 in geoms[i + 1:]:
                if not (model.geom_contype[g1] & model.geom_conaffinity[g2]
                        or model.geom_contype[g2] & model.geom_conaffinity[g1]):
                    continue
                b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
                w1, w2 = int(weld[b1]), int(weld[b2])
                if w1 == w2 or (min(b1, b2), max(b1, b2)) in excluded:
                    continue
                if filter_parent and w1 and w2 and (w1 == weld[parent[w2]] or w2 == weld[parent[w1]]):
                    continue
                pairs.add((g1, g2))
        pairs |= {(min(a, b), max(a, b)) for a, b in zip(model.pair_geom1, model.pair_geom2)}
        # each geom in the frame of its anchor step (folded rotation), from the kinematics at q_ref
        frame_pos = [data.xpos[b] for b in chain.bodies]
        frame_rot = [data.xmat[b].reshape(3, 3) @ f for b, f in zip(chain.bodies, chain.folds)]
        joint_steps = [k for k, (_, _, adr) in enumerate(chain.steps) if adr >= 0]
        plane = int(mujoco.mjtGeom.mjGEOM_PLANE)
        self._geoms: dict[int, tuple[int, np.ndarray, np.ndarray]] = {}  # g -> (anchor, offset, plane normal)

        def local(g: int) -> tuple[int, np.ndarray, np.ndarray]:
            if g not in self._geoms:
                k = anchor(int(model.geom_bodyid[g]))
                centre, normal = data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3)[:, 2].copy()
                if k >= 0:
                    centre = frame_rot[k].T @ (centre - frame_pos[k])
                    normal = frame_rot[k].T @ normal
                self._geoms[g] = (k, centre, normal)
            return self._geoms[g]

        screened, self.checked = [], []  # checked: pairs MuJoCo must test every time
        for g1, g2 in sorted(pairs):
            types = (int(model.geom_type[g1]), int(model.geom_type[g2]))
            if types == (plane, plane):
                continue  # MuJoCo has no plane-plane test
            (k1, _, _), (k2, _, _) = local(g1), local(g2)
            lo, hi = sorted((k1, k2))
            between = [k for k in joint_steps if lo < k <= hi]
            if len(between) <= 1 and not self.always:
                clear = self._clear_throughout(model, data, g1, g2, between, chain, q_ref)
                mujoco.mj_kinematics(model, data)  # back to q_ref (the sampling moved a joint)
                if clear is True:
                    continue
                if clear is None:
                    self.checked.append((g1, g2))
                    continue
            if plane not in types and min(model.geom_rbound[g1], model.geom_rbound[g2]) <= 0:
                self.checked.append((g1, g2))
                continue
            screened.append((g1, g2))
        self.pairs = screened
        used = sorted({g for pair in screened for g in pair})
        self._column = {g: c for c, g in enumerate(used)}
        self.geoms = used
        sphere = [(g1, g2) for g1, g2 in screened if plane not in (model.geom_type[g1], model.geom_type[g2])]
        self._sphere_a = np.array([self._column[a] for a, _ in sphere], dtype=int)
        self._sphere_b = np.array([self._column[b] for _, b in sphere], dtype=int)
        self._sphere_r2 = np.array([(model.geom_rbound[a] + model.geom_rbound[b]) ** 2 for a, b in sphere])
        self._planes = [(g1, g2) if model.geom_type[g1] == plane else (g2, g1) for g1, g2 in screened
                        if plane in (model.geom_type[g1], model.geom_type[g2])]
        self._rbound = model.geom_rbound

    def _clear_throughout(self, model, data, g1, g2, between, chain, q_ref) -> bool | None:
        """True: the pair is clear for every value of the one joint between them (or for the fixed relative
        pose); None: it may touch; False: leave it to the per-configuration screen (a query failed)."""
        fromto = np.zeros(6)
        try:
            if not between:
                return True if mujoco.mj_geomDistance(model, data, g1, g2, 1.0, fromto) > self.SLACK else None
            adr = chain.steps[between[0]][2]
            joint = int(np.flatnonzero(model.jnt_qposadr == adr)[0])
            axis, point = data.xaxis[joint].copy(), data.xanchor[joint].copy()
            # the geom beyond the joint moves; its farthest reach from the axis
            mover = g2 if self._geoms[g2][0] >= between[0] else g1
            reach = float(np.linalg.norm(np.cross(data.geom_xpos[mover] - point, axis))) + model.geom_rbound[mover]
            if model.geom_type[mover] == mujoco.mjtGeom.mjGEOM_PLANE or model.geom_rbound[mover] <= 0:
                return False
            delta = 2 * math.pi / self.SAMPLES
            smallest = math.inf
            for angle in np.arange(self.SAMPLES) * delta:
                data.qpos[:] = q_ref
                data.qpos[adr] = angle
                mujoco.mj_kinematics(model, data)
                smallest = min(smallest, mujoco.mj_geomDistance(model, data, g1, g2, 1.0, fromto))
            data.qpos[:] = q_ref
            return True if smallest > reach * delta / 2 + self.SLACK else None
        except mujoco.FatalError:
            return False

    def centres(self, frames: list) -> np.ndarray:
        """World positions (G, 3, N) of the screened geoms (``geoms`` order) in the configurations of ``frames``."""
        n = frames[0][0].shape[1]
        centres = np.empty((len(self.geoms), 3, n))
        for c, g in enumerate(self.geoms):
            k, offset, _ = self._geoms[g]
            centres[c] = offset[:, None] if k < 0 else frames[k][0] + _soa_apply(frames[k][1], offset)
        return centres

    def may_touch(self, frames: list) -> np.ndarray:
        """(N,) bool: the configurations whose ``frames`` (from ``ArmChain.site(..., frames=...)``) MuJoCo
        must test; the others have no contact with negative distance."""
        n = frames[0][0].shape[1]
        if self.always or self.checked:
            return np.ones(n, dtype=bool)
        centres = self.centres(frames)
        out = np.zeros(n, dtype=bool)
        if len(self._sphere_a):
            d = centres[self._sphere_a] - centres[self._sphere_b]
            d *= d
            out |= (d.sum(axis=1) <= self._sphere_r2[:, None]).any(axis=0)
        for p, g in self._planes:
            k, point, normal = self._geoms[p]
            if k >= 0:
                point = frames[k][0] + _soa_apply(frames[k][1], point)
                normal = _soa_apply(frames[k][1], normal)
                height = ((centres[self._column[g]] - point) * normal).sum(axis=0)
            else:
                height = normal @ (centres[self._column[g]] - point[:, None])
            out |= height <= self._rbound[g]
        return out
