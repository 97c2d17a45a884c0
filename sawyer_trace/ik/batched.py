"""A path in vectorised passes: the sequential solver's solutions, the QP of many waypoints assembled at once.

**The QP, batched** (:class:`BatchedQP`): the same problem as :mod:`~sawyer_trace.ik.step` (mink's tasks, the
configuration limit as a box) for N waypoints at once, from the folded chain's site poses and Jacobians
(:class:`~sawyer_trace.kinematics.HingeChain`) and the batched SE(3) error and log Jacobian
(:mod:`~sawyer_trace.ik.se3`). Where the unconstrained minimiser −H⁻¹c lies inside the box it is the QP's
solution (H is positive definite); the few others go to daqp one by one.

**The path** (:func:`solve_path_batched`):

1. a backbone, solved in turn as the sequential solver does (warm start = the previous reachable backbone
   solution): every ``BATCH_STRIDE``-th waypoint, the last one, and both ends of every jump in the path (a pose
   step over ``JUMP_POSITION`` m or ``JUMP_ANGLE`` rad);
2. the waypoints between, dividing the spacing by ``BATCH_SPLIT`` each pass: each starts from the linear
   interpolation (in path length) of its two nearest solved neighbours, which is also its posture target, and
   takes up to ``BATCH_ITERATIONS`` QP steps, all waypoints of the pass at once;
3. repair, in path order, with the sequential warm start from the previous reachable solution: the waypoints
   the passes left unconverged, and every branch flip the report finds, going on from a repaired waypoint until
   the solutions meet the batched ones again.

Collisions are checked at every converged solution, as in the sequential solver. A waypoint in collision is no
warm start and no neighbour to interpolate from; as that is rare, the passes first take every converged solution
as reachable and check all of them at the end at once (the contact screen of :mod:`~sawyer_trace.ik.collision`,
then MuJoCo where it cannot rule a contact out); only if one is in collision is the path solved again with the
check after each pass.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import daqp
import numpy as np

from sawyer_trace.ik.collision import Collisions
from sawyer_trace.ik.problem import IKProblem, pose_targets
from sawyer_trace.ik.report import path_report, pose_steps
from sawyer_trace.ik.result import IKResult
from sawyer_trace.ik.se3 import se3_rminus_jlog, skew
from sawyer_trace.ik.step import WaypointIK
from sawyer_trace.kinematics import HingeChain

#: Backbone spacing (waypoints; divided by ``BATCH_SPLIT`` each pass, a power of it), QP steps per pass, and
#: the pose step that makes a jump (both ends go into the backbone).
BATCH_STRIDE = 16
BATCH_ITERATIONS = 4
BATCH_SPLIT = 4
JUMP_POSITION = 0.01  # m
JUMP_ANGLE = math.radians(5.0)


class BatchedQP:
    """The QP step of ``problem`` for many waypoints at once, on the arm's ``chain``."""

    def __init__(self, problem: IKProblem, chain: HingeChain):
        self.problem, self.chain = problem, chain
        n = len(problem.arm)
        self._no_rows = np.zeros((0, n))
        self._sense = np.zeros(n, dtype=np.intc)
        self._axis = np.array([0.0, 0.0, 1.0])
        self._neg_cost = -problem.frame_cost
        self._neg_cost_col = -problem.frame_cost[:, None]

    def residuals(self, pos: np.ndarray, rot: np.ndarray, target_pos: np.ndarray, target_rot: np.ndarray,
                  direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`~sawyer_trace.ik.step.WaypointIK.residuals` for N configurations at once (site positions
        (N, 3), rotations (N, 3, 3))."""
        position_error = np.linalg.norm(pos - target_pos, axis=1)
        if self.problem.orientation == "axis":
            chord = np.linalg.norm(rot[:, :, 2] - direction, axis=1) / 2.0
        else:
            chord = np.linalg.norm((rot - target_rot).reshape(len(rot), 9), axis=1) / (2.0 * math.sqrt(2.0))
        return position_error, 2.0 * np.arcsin(np.minimum(chord, 1.0))

    def step(self, q: np.ndarray, pos: np.ndarray, rot: np.ndarray, jac: np.ndarray, target_pos: np.ndarray,
             target_rot: np.ndarray, direction: np.ndarray, posture: np.ndarray) -> np.ndarray:
        """:meth:`~sawyer_trace.ik.step.WaypointIK.step` for N waypoints at once (full qpos (N, nq), site poses and
        world Jacobians (N, 6, n) there, targets, posture targets (N, n)): Δq (N, n)."""
        problem = self.problem
        rot_t = rot.transpose(0, 2, 1)
        body = np.concatenate([rot_t @ jac[:, :3], rot_t @ jac[:, 3:]], axis=1)
        error, jlog = se3_rminus_jlog(target_rot, target_pos, rot, pos)
        W = self._neg_cost_col * (jlog @ body)
        w = self._neg_cost * error
        mu = problem.lm_damping * np.einsum("ni,ni->n", w, w)
        if problem.orientation == "axis":
            d = np.einsum("nij,nj->ni", rot_t, direction)
            W = np.concatenate([W, problem.axis_cost * (-skew(d) @ body[:, 3:])], axis=1)
            w = np.concatenate([w, -problem.axis_cost * (self._axis - d)], axis=1)
        H = W.transpose(0, 2, 1) @ W
        n = H.shape[1]
        H[:, np.arange(n), np.arange(n)] += (problem.base_damping + mu)[:, None]
        q_arm = q[:, problem.arm]
        c = problem.posture2 * (q_arm - posture) - np.einsum("nk,nkj->nj", w, W)
        x = np.linalg.solve(H, -c[:, :, None])[:, :, 0]
        gq = problem.limit_gain * q_arm
        upper, lower = problem.gain_upper - gq, problem.gain_lower - gq
        outside = np.flatnonzero(((x > upper) | (x < lower)).any(axis=1))
        for i in outside:
            xi, _, exitflag, _ = daqp.solve(np.ascontiguousarray(H[i]), np.ascontiguousarray(c[i]), self._no_rows,
                                            upper[i].copy(), lower[i].copy(), self._sense)
            if exitflag < 1:
                raise RuntimeError(f"daqp found no step (exit flag {exitflag})")
            x[i] = xi
        return x

    def newton(self, q: np.ndarray, target_pos: np.ndarray, target_rot: np.ndarray, direction: np.ndarray,
               posture: np.ndarray, iterations: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                              np.ndarray]:
        """Up to ``iterations`` batched QP steps from ``q`` (N, nq), each waypoint stopping once within
        tolerance. Returns (q, converged, steps taken, position error, orientation error)."""
        problem, arm = self.problem, self.problem.arm
        q = q.copy()
        n = len(q)
        steps = np.zeros(n, dtype=int)
        active = np.arange(n)
        pos_err = np.empty(n)
        ori_err = np.empty(n)
        for k in range(iterations + 1):
            pos, rot, jac = self.chain.site(q[active], jacobian=k < iterations)
            pe, oe = self.residuals(pos, rot, target_pos[active], target_rot[active], direction[active])
            pos_err[active], ori_err[active] = pe, oe
            done = problem.converged(pe, oe)
            keep = ~done
            if k == iterations or not keep.any():
                break
            assert jac is not None
            moving = active[keep]
            q[moving[:, None], arm[None, :]] += self.step(
                q[moving], pos[keep], rot[keep], jac[keep], target_pos[moving], target_rot[moving], direction[moving],
                posture[moving])
            steps[moving] += 1
            active = moving
        converged = problem.converged(pos_err, ori_err)
        return q, converged, steps, pos_err, ori_err


def solve_path_batched(waypoint: WaypointIK, chain: HingeChain, collisions: Collisions, position: np.ndarray,
                       quat: np.ndarray, q_start: np.ndarray,
                       progress: Callable[[int], None] | None = None) -> IKResult:
    """The sequential solver's solutions for the poses ``position`` (N, 3) m, ``quat`` (N, 4) w, x, y, z from
    ``q_start`` (nq,), in vectorised passes (see the module): ``waypoint`` solves one waypoint in turn,
    ``chain`` is the arm's, ``collisions`` checks the solutions. ``progress(k)`` is called with the number of
    waypoints done."""
    result = _solve(waypoint, chain, collisions, position, quat, q_start, progress, check_late=True)
    if result is None:
        result = _solve(waypoint, chain, collisions, position, quat, q_start, progress, check_late=False)
    assert result is not None  # checked in turn, a contact is no reason to start again
    return result


def _solve(waypoint: WaypointIK, chain: HingeChain, collisions: Collisions, position, quat, q_start, progress,
           check_late: bool) -> IKResult | None:
    """:func:`solve_path_batched`; ``check_late``: the collision check at the end, None if one is found."""
    problem = waypoint.problem
    qp = BatchedQP(problem, chain)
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
        if converged[i] and problem.check_collisions:
            collision[i] = collisions.contacts(q_all[i])
        return bool(converged[i] and not collision[i])

    def finish_all(indices: np.ndarray) -> None:
        """:func:`finish` for converged waypoints at once: MuJoCo only where the screen cannot rule a contact
        out."""
        indices = indices[converged[indices]]
        if problem.check_collisions and len(indices) and not check_late:
            for i in indices[collisions.may_touch(q_all[indices], q_start)]:
                collision[i] = collisions.contacts(q_all[i])
        reachable[indices] = [not collision[i] for i in indices]

    def repair(indices: np.ndarray, follow: bool = False) -> bool:
        """Re-solve ``indices`` in path order with the sequential warm start (the previous reachable solution).
        ``follow``: go on to the next waypoints until a re-solved one equals its earlier solution (1e-6 rad).
        True when some solution changed."""
        changed = False
        pending = sorted(int(i) for i in indices)
        done_upto = -1
        for first in pending:
            if first <= done_upto:
                continue
            i = first
            while i < n:
                before = q_all[i].copy()
                earlier = np.flatnonzero(reachable[:i])
                warm = q_all[earlier[-1]].copy() if len(earlier) else np.array(q_start, dtype=float)
                q, iterations[i], pos_err[i], ori_err[i] = waypoint.solve(targets[i], target_mats[i], directions[i],
                                                                          warm)
                q_all[i] = q
                converged[i] = problem.converged(pos_err[i], ori_err[i])
                collision[i] = ""
                reachable[i] = finish(i)
                same = float(np.abs(q - before).max()) <= 1e-6
                changed |= not same
                done_upto = i
                if not follow or same:
                    break
                i += 1
        return changed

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
            q, iterations[i], pos_err[i], ori_err[i] = waypoint.solve(targets[i], target_mats[i], directions[i],
                                                                      warm.copy())
            q_all[i] = q
            converged[i] = problem.converged(pos_err[i], ori_err[i])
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
            posture = predicted[:, problem.arm]
            q, ok, taken, pe, oe = qp.newton(predicted, targets[new, 4:], target_rot[new], directions[new], posture,
                                             BATCH_ITERATIONS)
            q_all[new], converged[new], iterations[new], pos_err[new], ori_err[new] = q, ok, taken, pe, oe
            solved[new] = True
            finish_all(new)
        if progress is not None:
            progress(int(solved.sum()))
    # 3. repair: what the passes left unconverged, in path order, from the previous reachable solution
    repair(np.flatnonzero(~converged))
    jacobians = np.empty((n, 6, len(problem.arm)))
    frames: list = []
    _, _, jacobians[:] = chain.site(q_all, frames=frames)
    if check_late and problem.check_collisions:
        for i in np.flatnonzero(converged & collisions.screen(q_start).may_touch(frames)):
            collision[i] = collisions.contacts(q_all[i])
            if collision[i]:
                return None
    report = path_report(problem, position, quat, q_all, jacobians, converged, pos_err, ori_err, iterations,
                         tuple(collision), fast=True)
    if len(report.branch_flips):  # a pass may have landed on another branch: redo those in turn
        if repair(report.branch_flips, follow=True):
            _, _, jacobians[:] = chain.site(q_all)
            report = path_report(problem, position, quat, q_all, jacobians, converged, pos_err, ori_err, iterations,
                                 tuple(collision), fast=True)
    if progress is not None:
        progress(n)
    keep = report.reachable
    return IKResult(q=q_all[keep], index=np.nonzero(keep)[0], report=report)
