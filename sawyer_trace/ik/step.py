"""One waypoint at a time: mink's QP step (:mod:`~sawyer_trace.ik.problem`) from MuJoCo's kinematics, solved by
daqp, iterated to convergence.

At the current kinematics (``mj_kinematics``, then ``mj_comPos`` and ``mj_jacSite``) the step assembles, for the
arm's columns of the site Jacobian J (world-aligned, rows [linear; angular]):

    ᵇJ = blockdiag(Rᵀ, Rᵀ) J                        the body Jacobian (R the site's rotation)
    W  = −cost ⊙ Jlog(T*⁻¹ T) ᵇJ,   w = −cost ⊙ log(T⁻¹ T*)      the frame task (mink's SE(3) helpers)
    axis mode: W += axis_cost · (−[d]ₓ ᵇJ_ω),  w += −axis_cost · (e_z − d),  d = Rᵀ t
    H  = WᵀW + (λ + posture_cost² + lm_damping ‖w_frame‖²) I,   c = posture_cost² (q − q_posture) − wᵀW

and hands ``(H, c)`` with the box g·(q_min − q) ≤ Δq ≤ g·(q_max − q) straight to daqp, mink's default solver.
mink builds this QP with freshly allocated arrays each call (≈200 µs); here it is assembled in preallocated
buffers (``tests/test_ik.py`` checks the step equals ``mink.solve_ik`` to 1e-9).

The residuals: position ‖p − p*‖; orientation the rotation angle θ between site and target frames, from
‖R − R*‖_F = 2√2·sin(θ/2) (well conditioned at small angles), or in axis mode the angle between the tool
axis z and its target d, from ‖z − d‖ = 2·sin(θ/2). Each waypoint iterates with full steps from its warm start
(also the posture target) until both are within tolerance or the iteration cap is hit.
"""

from __future__ import annotations

import functools
import math

import daqp
import mujoco
import numpy as np

from sawyer_trace._compat import se3_frame_pose, se3_jlog_tb, se3_rminus
from sawyer_trace.ik.problem import IKProblem, pose_targets


class WaypointIK:
    """The QP step and the iterations of one waypoint for ``problem`` on ``model``, with MuJoCo's kinematics."""

    def __init__(self, model: mujoco.MjModel, problem: IKProblem):
        self.model = model
        self.problem = problem
        n = len(problem.arm)
        self._jac = np.zeros((6, model.nv))
        self._no_rows = np.zeros((0, n))
        self._sense = np.zeros(n, dtype=np.intc)
        self._axis = np.array([0.0, 0.0, 1.0])
        self._adjoint = np.zeros((6, 6))
        self._neg_cost = -problem.frame_cost
        self._neg_cost_col = -problem.frame_cost[:, None]

    @functools.cached_property
    def data(self) -> mujoco.MjData:
        """The MjData of the MuJoCo calls (made on first use)."""
        return mujoco.MjData(self.model)

    def residuals(self, target: np.ndarray, target_mat: np.ndarray, direction: np.ndarray) -> tuple[float, float]:
        """Position (m) and orientation (rad) residual at the current kinematics (see the module)."""
        data, site = self.data, self.problem.site_id
        position_error = math.dist(data.site_xpos[site], target[4:])
        xmat = data.site_xmat[site]
        if self.problem.orientation == "axis":
            chord = float(np.linalg.norm(xmat[2::3] - direction)) / 2.0
        else:
            chord = float(np.linalg.norm(xmat - target_mat)) / (2.0 * math.sqrt(2.0))
        return position_error, 2.0 * math.asin(min(chord, 1.0))

    def step(self, q: np.ndarray, target: np.ndarray, direction: np.ndarray, posture: np.ndarray) -> np.ndarray:
        """The QP step Δq (arm joints, rad) at ``q`` (full qpos, kinematics already computed there).

        ``target`` is the SE(3) target ``[w x y z, x y z]``, ``direction`` the tool-axis
        target (axis mode), ``posture`` the posture target of the arm joints.
        """
        model, data, problem = self.model, self.data, self.problem
        site, arm = problem.site_id, problem.arm
        mujoco.mj_comPos(model, data)
        jac = self._jac
        mujoco.mj_jacSite(model, data, jac[:3], jac[3:], site)
        xmat = data.site_xmat[site]
        frame = se3_frame_pose(xmat, data.site_xpos[site])
        adjoint = self._adjoint  # blockdiag(Rᵀ, Rᵀ): world-aligned site Jacobian -> body Jacobian
        rot_t = xmat.reshape(3, 3).T
        adjoint[:3, :3] = rot_t
        adjoint[3:, 3:] = rot_t
        body = (adjoint @ jac)[:, arm]
        W = (self._neg_cost_col * se3_jlog_tb(target, frame)) @ body  # cost-weighted FrameTask Jacobian
        w = self._neg_cost * se3_rminus(target, frame)  # cost-weighted FrameTask error, -cost * e
        mu = problem.lm_damping * float(w @ w)
        if problem.orientation == "axis":
            d = rot_t @ direction
            skew = np.array([[0.0, d[2], -d[1]], [-d[2], 0.0, d[0]], [d[1], -d[0], 0.0]])
            W = np.vstack([W, problem.axis_cost * (skew @ body[3:])])
            w = np.concatenate([w, -problem.axis_cost * (self._axis - d)])
        H = W.T @ W
        H.flat[:: H.shape[0] + 1] += problem.base_damping + mu
        q_arm = q[arm]
        c = problem.posture2 * (q_arm - posture) - w @ W
        gq = problem.limit_gain * q_arm
        x, _, exitflag, _ = daqp.solve(H, c, self._no_rows, problem.gain_upper - gq, problem.gain_lower - gq,
                                       self._sense)
        if exitflag < 1:
            raise RuntimeError(f"daqp found no step (exit flag {exitflag})")  # a bug: the box always holds 0
        return x

    def solve(self, target: np.ndarray, target_mat: np.ndarray, direction: np.ndarray,
              q: np.ndarray) -> tuple[np.ndarray, int, float, float]:
        """Iterate from ``q`` (full qpos, updated in place) to the target (one row of :func:`pose_targets`).

        Returns (q, iterations, position error m, orientation error rad); the kinematics stay at q."""
        model, data, problem = self.model, self.data, self.problem
        arm = problem.arm
        posture = q[arm].copy()
        iterations = 0
        while True:
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            position_error, orientation_error = self.residuals(target, target_mat, direction)
            if problem.converged(position_error, orientation_error) or iterations == problem.max_iterations:
                return q, iterations, position_error, orientation_error
            q[arm] += self.step(q, target, direction, posture)
            iterations += 1

    def solve_pose(self, position: np.ndarray, quat: np.ndarray,
                   q_start: np.ndarray) -> tuple[np.ndarray, int, float, float]:
        """Iterate from ``q_start`` (full qpos) to the pose: (q, iterations, position err m, orientation err rad).

        ``quat`` is w, x, y, z.
        """
        target, target_mat, direction = pose_targets(np.atleast_2d(position), np.atleast_2d(quat))
        return self.solve(target[0], target_mat[0], direction[0], np.array(q_start, dtype=float))

    def jacobian_here(self) -> np.ndarray:
        """World-frame site Jacobian of the arm joints (6, n), rows [linear m/rad; angular rad/rad], at the
        configuration whose kinematics were computed last."""
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_jacSite(self.model, self.data, self._jac[:3], self._jac[3:], self.problem.site_id)
        return self._jac[:, self.problem.arm]
