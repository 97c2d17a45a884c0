"""Inverse kinematics along a path of end-effector poses: :class:`PathIK`, and the choice of how to walk the path.

Every waypoint is solved on the branch of the previous reachable solution: its iterations
(:mod:`~sawyer_trace.ik.step`, mink's QP) start from that solution, which is also the posture target, and stop
within tolerance or at the iteration cap. A converged configuration in which the robot touches itself or the
scene (:mod:`~sawyer_trace.ik.collision`) is unreachable too, and no warm start. Three ways through a path give
these solutions:

* **sequential** (:meth:`PathIK.solve_path_sequential`): waypoint after waypoint, MuJoCo's kinematics and daqp;
* **batched** (``ik.batched``, :mod:`~sawyer_trace.ik.batched`): a backbone in turn, the waypoints between in
  vectorised passes, repaired where a pass fell off the branch;
* **compiled** (``ik.compiled``, :mod:`~sawyer_trace.ik.compiled`): the sequential loop in numba.

The compiled solutions equal the sequential ones to rounding; the batched ones reach the same waypoints on
the same branch, the redundant joint settling up to a few hundredths of a radian differently. Both need the
arm to be a chain of hinges (:class:`~sawyer_trace.kinematics.HingeChain`); elsewhere, and on short paths, the
path is solved in turn. All three report the same figures (:mod:`~sawyer_trace.ik.report`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import mujoco
import numpy as np

from sawyer_trace.ik.batched import BATCH_STRIDE, solve_path_batched
from sawyer_trace.ik.collision import Collisions
from sawyer_trace.ik.compiled import solve_path_compiled
from sawyer_trace.ik.kernels import require_compiled
from sawyer_trace.ik.problem import IKProblem, pose_targets
from sawyer_trace.ik.report import path_report
from sawyer_trace.ik.result import IKResult
from sawyer_trace.ik.step import WaypointIK
from sawyer_trace.kinematics import HingeChain, hinge_chain
from sawyer_trace.model import Robot
from sawyer_trace.scenario import IKConfig


class PathIK:
    """Solve a sequence of end-effector poses for the arm of ``robot`` (a :class:`sawyer_trace.model.Robot`).

    ``config`` is the scenario's ``[ik]`` section (see :meth:`IKProblem.from_robot
    <sawyer_trace.ik.problem.IKProblem.from_robot>` for its weights). ``problem`` is what every solver is handed;
    ``waypoint`` solves one pose at a time (MuJoCo, daqp); ``collisions`` checks a solution.
    """

    def __init__(self, robot: Robot, config: IKConfig = IKConfig()):
        self.config = config
        self.model: mujoco.MjModel = robot.model
        self.problem = IKProblem.from_robot(robot, config)
        self.waypoint = WaypointIK(self.model, self.problem)

    @property
    def arm(self) -> np.ndarray:
        """The arm's joints (indices into the robot's joints, also their qpos addresses)."""
        return self.problem.arm

    @functools.cached_property
    def chain(self) -> HingeChain | None:
        """The arm's :class:`~sawyer_trace.kinematics.HingeChain` (one per model, site and arm joints), or None
        where the arm is not a chain of hinges."""
        return hinge_chain(self.model, self.problem.site_id, self.problem.arm.tolist())

    @functools.cached_property
    def collisions(self) -> Collisions:
        """The collision check of the arm's solutions."""
        return Collisions(self.model, self.chain, self.problem.site_id, self.problem.arm)

    def solve_pose(self, position: np.ndarray, quat: np.ndarray,
                   q_start: np.ndarray) -> tuple[np.ndarray, int, float, float]:
        """Iterate from ``q_start`` (full qpos) to the pose: (q, iterations, position err m, orientation err rad).

        ``quat`` is w, x, y, z.
        """
        return self.waypoint.solve_pose(position, quat, q_start)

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
            require_compiled()
            if self.chain is not None:
                return self.solve_path_compiled(position, quat, q_start, progress)
        if batched is None:
            batched = self.config.batched
        if batched and self.chain is not None and len(position) > 2 * BATCH_STRIDE:
            return self.solve_path_batched(position, quat, q_start, progress)
        return self.solve_path_sequential(position, quat, q_start, progress)

    def solve_path_sequential(self, position: np.ndarray, quat: np.ndarray, q_start: np.ndarray,
                              progress: Callable[[int], None] | None = None) -> IKResult:
        """Solve every pose of a path, each warm-started from the previous reachable solution.

        ``position`` (N, 3) m, ``quat`` (N, 4) w, x, y, z; ``q_start`` (nq,) the
        configuration the first waypoint starts from (its ``head_pan`` is kept
        throughout). ``progress(k)`` is called with the number of waypoints done.
        """
        problem, waypoint = self.problem, self.waypoint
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
        jacobians = np.empty((n, 6, len(problem.arm)))
        warm = np.array(q_start, dtype=float)
        targets, target_mats, directions = pose_targets(position, quat)
        for i in range(n):
            q, iterations[i], pos_err[i], ori_err[i] = waypoint.solve(targets[i], target_mats[i], directions[i],
                                                                      warm.copy())
            q_all[i] = q
            jacobians[i] = waypoint.jacobian_here()
            converged[i] = problem.converged(pos_err[i], ori_err[i])
            if converged[i] and problem.check_collisions:
                collision[i] = self.collisions.contacts(q)
            if converged[i] and not collision[i]:
                warm = q
            if progress is not None and (i % 64 == 63 or i == n - 1):
                progress(i + 1)
        report = path_report(problem, position, quat, q_all, jacobians, converged, pos_err, ori_err, iterations,
                             tuple(collision))
        keep = report.reachable
        return IKResult(q=q_all[keep], index=np.nonzero(keep)[0], report=report)

    def solve_path_batched(self, position: np.ndarray, quat: np.ndarray, q_start: np.ndarray,
                           progress: Callable[[int], None] | None = None) -> IKResult:
        """:meth:`solve_path_sequential`'s solutions in vectorised passes (:func:`sawyer_trace.ik.batched.
        solve_path_batched`); the arm must be a chain of hinges."""
        if self.chain is None:
            raise ValueError("the batched solver needs an arm that is a chain of hinges (see HingeChain)")
        return solve_path_batched(self.waypoint, self.chain, self.collisions, position, quat, q_start, progress)

    def solve_path_compiled(self, position: np.ndarray, quat: np.ndarray, q_start: np.ndarray,
                            progress: Callable[[int], None] | None = None) -> IKResult:
        """:meth:`solve_path_sequential` with the per-waypoint loop compiled (:func:`sawyer_trace.ik.compiled.
        solve_path_compiled`, numba): the same solutions to rounding; the arm must be a chain of hinges."""
        if self.chain is None:
            raise ValueError("the compiled solver needs an arm that is a chain of hinges (see HingeChain)")
        return solve_path_compiled(self.problem, self.chain, self.collisions, self.model.nq, position, quat,
                                   q_start, progress)
