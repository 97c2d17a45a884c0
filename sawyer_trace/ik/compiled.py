"""A path with the sequential solver's per-waypoint loop compiled (``ik.compiled = true``; numba, the ``fast``
extra): what the kernels of :mod:`~sawyer_trace.ik.kernels` and :mod:`~sawyer_trace.ik.report_kernels` are
handed, and the path around them.

The kernels see plain arrays only: the solver hands over its :class:`~sawyer_trace.ik.problem.IKProblem` (costs,
damping, limits, tolerances, the arm's qpos addresses) and the arm's
:class:`~sawyer_trace.kinematics.HingeChain` (its folded constants, ``HingeChain.arrays``); :class:`CompiledLoop`
packs them with the targets and holds what the loop writes.

**The path** (:func:`solve_path_compiled`): the loop takes every converged solution as the next warm start; then
the collision check of all of them at once (the contact screen, MuJoCo where it cannot rule a contact out) finds
the first one in collision, which is no warm start, and the loop runs again from the waypoint after it, until no
new one turns up. The same warm starts, steps and stopping rule as the sequential solver, the numbers equal to
rounding; the report's figures are the batched solver's (:func:`jacobian_figures`, compiled).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sawyer_trace.ik.collision import Collisions
from sawyer_trace.ik.kernels import solve_path
from sawyer_trace.ik.problem import IKProblem, pose_targets
from sawyer_trace.ik.report import path_report, smallest_singular_value
from sawyer_trace.ik.report_kernels import figures
from sawyer_trace.ik.result import IKResult
from sawyer_trace.kinematics import HingeChain


class CompiledLoop:
    """The arrays of :func:`sawyer_trace.ik.kernels.solve_path` for one path: ``problem``, the arm's ``chain``,
    the model's ``nq`` and the targets (positions (N, 3), rotations (N, 3, 3), tool-axis directions (N, 3));
    :meth:`run` fills them. ``max_iterations`` (default the problem's) caps each waypoint's steps.

    Per waypoint: ``q`` (N, nq), ``iterations``, ``pos_err``, ``ori_err``, the world Jacobian of the arm at the
    solution ``jacobians`` (N, 6, n_arm) and the chain's frames there (:meth:`frames`); ``blocked`` (N,) marks
    converged waypoints that are no warm start (in collision)."""

    def __init__(self, problem: IKProblem, chain: HingeChain, nq: int, target_pos: np.ndarray,
                 target_rot: np.ndarray, directions: np.ndarray, max_iterations: int | None = None):
        self.problem, self.chain = problem, chain
        self.max_iterations = problem.max_iterations if max_iterations is None else max_iterations
        n, n_steps, n_arm = len(target_pos), len(chain.steps), len(problem.arm)
        self.targets = (np.ascontiguousarray(target_pos, dtype=float), np.ascontiguousarray(target_rot, dtype=float),
                        np.ascontiguousarray(directions, dtype=float))
        self.q = np.empty((n, nq))
        self.iterations = np.zeros(n, dtype=np.int64)
        self.pos_err = np.empty(n)
        self.ori_err = np.empty(n)
        self.jacobians = np.empty((n, 6, n_arm))
        self.frames_pos = np.empty((n_steps, 3, n))
        self.frames_rot = np.empty((n_steps, 3, 3, n))
        self.blocked = np.zeros(n, dtype=np.bool_)
        # qp_step's params: position cost (3), orientation cost (3), axis cost, lm damping, base damping,
        # posture cost², limit gain
        self.params = np.concatenate([problem.frame_cost, [problem.axis_cost, problem.lm_damping,
                                                           problem.base_damping, problem.posture2,
                                                           problem.limit_gain]])

    def run(self, first: int, warm: np.ndarray) -> None:
        """Waypoints ``first`` on, the first warm-started from ``warm`` (full qpos), each next one from the
        previous converged solution that is not ``blocked``."""
        problem = self.problem
        failed = solve_path(
            *self.chain.arrays, problem.arm_qpos, *self.targets, self.params, problem.gain_lower,
            problem.gain_upper, problem.orientation == "axis", problem.position_tolerance,
            problem.orientation_tolerance, self.max_iterations, self.blocked, first, np.array(warm, dtype=float),
            self.q, self.iterations, self.pos_err, self.ori_err, self.jacobians, self.frames_pos, self.frames_rot)
        if failed >= 0:
            raise RuntimeError(f"the box QP found no step at waypoint {failed}")  # a bug: H is positive definite

    def frames(self) -> list:
        """The chain's frames at the solutions, as :meth:`HingeChain.site` gives them (for the contact screen)."""
        return [(self.frames_pos[s], self.frames_rot[s]) for s in range(len(self.frames_pos))]


def jacobian_figures(jac: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, int, float] | None:
    """:func:`sawyer_trace.ik.report.jacobian_figures`, the per-waypoint work compiled
    (:func:`sawyer_trace.ik.report_kernels.figures`): the same figures to rounding."""
    m, rows, n = jac.shape
    predicted = np.empty((m - 1, n))
    rayleigh = np.empty(m)
    upper = np.empty(m)
    if not figures(np.ascontiguousarray(jac, dtype=float), np.ascontiguousarray(steps, dtype=float),
                                  predicted, rayleigh, upper):
        return None
    return (predicted, *smallest_singular_value(jac, rayleigh, upper))


def solve_path_compiled(problem: IKProblem, chain: HingeChain, collisions: Collisions, nq: int,
                        position: np.ndarray, quat: np.ndarray, q_start: np.ndarray,
                        progress: Callable[[int], None] | None = None) -> IKResult:
    """The sequential solver's path for the poses ``position`` (N, 3) m, ``quat`` (N, 4) w, x, y, z from
    ``q_start`` (nq,), the loop compiled (see the module); ``collisions`` checks the solutions.
    ``progress(N)`` is called at the end."""
    position = np.asarray(position, dtype=float)
    quat = np.asarray(quat, dtype=float)
    n = len(position)
    targets, target_mats, directions = pose_targets(position, quat)
    loop = CompiledLoop(problem, chain, nq, targets[:, 4:], target_mats.reshape(n, 3, 3), directions)
    collision = [""] * n
    first, warm = 0, np.array(q_start, dtype=float)
    converged = np.zeros(n, dtype=bool)
    while first < n:
        loop.run(first, warm)
        converged = problem.converged(loop.pos_err, loop.ori_err)
        if not problem.check_collisions:
            break
        suspects = np.flatnonzero(converged & collisions.screen(q_start).may_touch(loop.frames()))
        hit = -1
        for i in suspects[suspects >= first]:
            collision[i] = collisions.contacts(loop.q[i])
            if collision[i]:
                hit = int(i)
                break
        if hit < 0:
            break
        loop.blocked[hit] = True  # no warm start: from the one after it again, from the solution before it
        earlier = np.flatnonzero(converged[:hit] & ~loop.blocked[:hit])
        first, warm = hit + 1, (loop.q[earlier[-1]].copy() if len(earlier) else np.array(q_start, dtype=float))
        collision[first:] = [""] * (n - first)
    report = path_report(problem, position, quat, loop.q, loop.jacobians, converged, loop.pos_err, loop.ori_err,
                         loop.iterations, tuple(collision), fast=True, compute_figures=jacobian_figures)
    if progress is not None:
        progress(n)
    keep = report.reachable
    return IKResult(q=loop.q[keep], index=np.nonzero(keep)[0], report=report)
