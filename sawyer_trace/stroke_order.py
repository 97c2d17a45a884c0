"""Stroke order by joint-space travel time (``source.order = "joint_time"``): the planning layer's, as it needs
the robot's IK at the stroke ends.

Between two strokes the arm lifts, travels and touches down again. How long that
takes depends on the joint motion, not on the task-space distance: two points a few
centimetres apart can ask for a large wrist turn. So the travel between the end of
stroke ``a`` and the start of stroke ``b`` is estimated from the IK solutions
``q_a``, ``q_b`` of those two points and the joint velocity limits:

    T(a, b) = max_j |q_b,j - q_a,j| / vmax_j                       [s]

(the time the slowest joint needs at full speed: a lower bound of a timed move, and
the measure :mod:`sawyer_trace.trajectory` starts from). The travel time of an order is
the sum of ``T`` over consecutive strokes, plus the move from the start configuration
(the IK of the approach start) to the first stroke.

Search (:func:`search`), deterministic and bounded:

1. candidate starts: the greedy tour in joint time (from the start configuration, the
   untraced stroke end with the least ``T`` is next; the stroke is entered there and
   left at its other end) and any tours given (the task-space nearest-neighbour
   order); the cheapest is kept;
2. local search, in passes, until a pass improves nothing or after ``max_passes``:
   *2-opt*: reverse the run of strokes at positions ``i .. j`` (their order and each
   one's direction; ``T`` is symmetric, so only the two edges at the ends of the run
   change); *Or-opt*: move a run of 1 to 3 strokes elsewhere, forwards or reversed.
   Each move is the best improving one for its ``i`` (ties: the lowest index), over
   all ``j`` or insertion points at once (NumPy).

Closed strokes are never reversed (their direction is ``source.direction``'s): their
start and end are one point. This search (:func:`search`, the full K x K matrix, O(passes K²)) is the one
of before issue 23; :func:`joint_time_order` now orders with
:func:`sawyer_trace.paths.tour.neighbour_search` (k-d tree candidates, neighbour lists, for 10⁴-10⁵
strokes) and runs :func:`search` as well up to :data:`EXHAUSTIVE_MAX` strokes, keeping the better order.
The IK of the ends is solved in batches (:func:`solve_from_seed`).

With the pen the stroke ends are solved for the point the plan moves, the pen's rest tip
(:func:`order_by_joint_time` takes the robot the plan uses).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from sawyer_trace.ik import PathIK
from sawyer_trace.ik.batched import BatchedQP
from sawyer_trace.ik.compiled import CompiledLoop
from sawyer_trace.ik.kernels import require_compiled
from sawyer_trace.ik.problem import pose_targets
from sawyer_trace.kinematics import HingeChain
from sawyer_trace.model import Robot
from sawyer_trace.paths import cleanup, tour
from sawyer_trace.paths.build import ShapeStrokes, order_start
from sawyer_trace.paths.order import StrokeOrder, nearest_order
from sawyer_trace.plan import start_configuration
from sawyer_trace.progress import Progress
from sawyer_trace.scenario import IKConfig, Scenario

MAX_PASSES = 50
_EPS = 1e-12


def travel_matrix(ends: np.ndarray, vmax: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """``(2K+1, 2K+1)`` travel times between stroke ends: node ``2i + e`` is end ``e`` (0 start, 1 end) of
    stroke ``i`` with configuration ``ends[i, e]``; node ``2K`` the start configuration (no cost from it
    when ``start`` is None). ``T = max_j |Δq_j| / vmax_j``."""
    ends = np.asarray(ends, dtype=float)
    k, _, d = ends.shape
    nodes = ends.reshape(2 * k, d)
    nodes = np.vstack([nodes, np.zeros(d) if start is None else np.asarray(start, dtype=float)])
    inv = 1.0 / np.asarray(vmax, dtype=float)
    matrix = np.zeros((2 * k + 1, 2 * k + 1))
    for row in range(0, 2 * k + 1, 64):  # in blocks: (64, 2K+1, d) at a time
        block = np.abs(nodes[row:row + 64, None, :] - nodes[None, :, :]) * inv
        matrix[row:row + 64] = block.max(axis=2)
    if start is None:
        matrix[2 * k, :] = 0.0
        matrix[:, 2 * k] = 0.0
    return matrix


def tour_time(matrix: np.ndarray, order: np.ndarray, reverse: np.ndarray) -> float:
    """Travel time of an order: from the start node to the first stroke, then stroke to stroke."""
    k = (len(matrix) - 1) // 2
    order = np.asarray(order, dtype=np.int64)
    reverse = np.asarray(reverse, dtype=np.int64)
    starts = 2 * order + reverse
    ends = 2 * order + 1 - reverse
    previous = np.concatenate([[2 * k], ends[:-1]])
    return float(matrix[previous, starts].sum())


def _greedy(matrix: np.ndarray, closed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k = len(closed)
    current = 2 * k
    free = np.ones(2 * k, dtype=bool)
    order, reverse = [], []
    for _ in range(k):
        costs = np.where(free, matrix[current, :2 * k], np.inf)
        node = int(np.argmin(costs))
        stroke, end = divmod(node, 2)
        backwards = bool(end == 1 and not closed[stroke])
        order.append(stroke)
        reverse.append(backwards)
        free[2 * stroke:2 * stroke + 2] = False
        current = 2 * stroke + (0 if backwards else 1)
    return np.array(order, dtype=np.int64), np.array(reverse, dtype=bool)


def _two_opt_pass(matrix: np.ndarray, order: np.ndarray, reverse: np.ndarray, closed: np.ndarray) -> bool:
    k = len(order)
    start_node = 2 * k
    improved = False
    for i in range(k):
        s = 2 * order + reverse
        e = 2 * order + 1 - reverse
        prev = e[i - 1] if i > 0 else start_node
        j = np.arange(i, k)
        nxt = np.where(j + 1 < k, s[np.minimum(j + 1, k - 1)], start_node)
        has_next = j + 1 < k
        old = matrix[prev, s[i]] + np.where(has_next, matrix[e[j], nxt], 0.0)
        new = matrix[prev, e[j]] + np.where(has_next, matrix[s[i], nxt], 0.0)
        delta = new - old
        best = int(np.argmin(delta))
        if delta[best] < -_EPS:
            jj = i + best
            order[i:jj + 1] = order[i:jj + 1][::-1].copy()
            reverse[i:jj + 1] = ~reverse[i:jj + 1][::-1]
            reverse[closed[order]] = False
            improved = True
    return improved


def _or_opt_pass(matrix: np.ndarray, order: np.ndarray, reverse: np.ndarray, closed: np.ndarray) -> bool:
    k = len(order)
    start_node = 2 * k
    improved = False
    for length in (1, 2, 3):
        i = 0
        while i + length <= k and k > length:
            s = 2 * order + reverse
            e = 2 * order + 1 - reverse
            prev = e[i - 1] if i > 0 else start_node
            last = i + length - 1
            has_next = last + 1 < k
            nxt = s[last + 1] if has_next else start_node
            removal = matrix[prev, s[i]] + (matrix[e[last], nxt] if has_next else 0.0) \
                - (matrix[prev, nxt] if has_next else 0.0)
            rest = np.r_[0:i, last + 1:k]  # positions left after taking the run out
            # gap g sits before rest[g] (g = len(rest): at the end); its left node is the end before it
            left = np.concatenate([[start_node], e[rest]])
            right = np.concatenate([s[rest], [-1]])
            has_right = right >= 0
            right_safe = np.where(has_right, right, start_node)
            base = np.where(has_right, matrix[left, right_safe], 0.0)
            forward = matrix[left, s[i]] + np.where(has_right, matrix[e[last], right_safe], 0.0) - base
            backward = matrix[left, e[last]] + np.where(has_right, matrix[s[i], right_safe], 0.0) - base
            gap_same = i  # putting it back where it was is no move
            forward[gap_same] = np.inf
            if length == 1 and not closed[order[i]]:
                pass  # reversing in place is a 2-opt move of one stroke; allowed here too
            else:
                backward[gap_same] = np.inf
            best_f, best_b = int(np.argmin(forward)), int(np.argmin(backward))
            gain_f, gain_b = removal - forward[best_f], removal - backward[best_b]
            if max(gain_f, gain_b) > _EPS:
                backwards = gain_b > gain_f
                gap = best_b if backwards else best_f
                run_order = order[i:last + 1].copy()
                run_reverse = reverse[i:last + 1].copy()
                if backwards:
                    run_order = run_order[::-1]
                    run_reverse = ~run_reverse[::-1]
                rest_order, rest_reverse = order[rest], reverse[rest]
                order[:] = np.concatenate([rest_order[:gap], run_order, rest_order[gap:]])
                reverse[:] = np.concatenate([rest_reverse[:gap], run_reverse, rest_reverse[gap:]])
                reverse[closed[order]] = False
                improved = True
            i += 1
    return improved


def search(ends: np.ndarray, closed: np.ndarray | Sequence[bool], vmax: np.ndarray, start: np.ndarray | None = None,
           candidates: Sequence[tuple[np.ndarray, np.ndarray]] = (), max_passes: int = MAX_PASSES
           ) -> tuple[np.ndarray, np.ndarray, float]:
    """The order and directions of the strokes with the least estimated travel time (module docstring).

    ``ends`` ``(K, 2, n)`` joint configurations of each stroke's start and end (rad); ``closed`` (K,);
    ``vmax`` (n,) rad/s; ``start`` (n,) the configuration before the first stroke (None: free start);
    ``candidates`` further ``(order, reverse)`` starting tours. Returns ``(order, reverse, time)``.
    """
    closed = np.asarray(closed, dtype=bool)
    matrix = travel_matrix(ends, vmax, start)
    tours = [_greedy(matrix, closed)] + [(np.asarray(o, dtype=np.int64).copy(), np.asarray(r, dtype=bool).copy())
                                         for o, r in candidates]
    times = [tour_time(matrix, o, r) for o, r in tours]
    best = int(np.argmin(times))
    order, reverse = tours[best][0].copy(), tours[best][1].copy()
    reverse[closed[order]] = False
    for _ in range(max_passes):
        changed = _two_opt_pass(matrix, order, reverse, closed)
        changed = _or_opt_pass(matrix, order, reverse, closed) or changed
        if not changed:
            break
    return order, reverse, tour_time(matrix, order, reverse)


def end_configurations(robot: Robot, strokes: Sequence[np.ndarray], quat: np.ndarray, ik_config: IKConfig,
                       start_position: np.ndarray | None, progress: Callable[[int], None] | None = None
                       ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """IK of every stroke's first and last point: ``(ends (K, 2, 7), start (7,) or None, arm index)``.

    All from one seed (the IK of the centroid of the strokes, itself from the IK of the start position,
    which starts from the plan's start configuration, the robot's home pose), so that neighbouring points get
    neighbouring solutions; the tool orientation ``quat`` (w, x, y, z) at every point; unconverged solutions are used
    as they are (this is an estimate; the path's IK reports unreachable points). Every end is solved from the
    seed alone, so they are solved together: the batched QP step of :class:`~sawyer_trace.ik.batched.BatchedQP`
    over :data:`END_BATCH` ends at a time (the same steps and stopping rule as one at a time, equal to rounding;
    one at a time where the arm is not a chain of hinges). ``progress(n)`` is told the ends done.
    """
    solver, seed, start = _end_solver(robot, strokes, quat, ik_config, start_position)
    k = len(strokes)
    points = np.empty((k, 2, 3))
    for i, stroke in enumerate(strokes):
        points[i, 0], points[i, 1] = stroke[0], stroke[-1]
    out = solve_from_seed(solver, points.reshape(2 * k, 3), quat, seed, progress)
    return out.reshape(k, 2, len(solver.arm)), start, solver.arm


def _end_solver(robot: Robot, strokes: Sequence[np.ndarray], quat: np.ndarray, ik_config: IKConfig,
                start_position: np.ndarray | None) -> tuple[PathIK, np.ndarray, np.ndarray | None]:
    """The solver, the seed (full qpos) and the start configuration (arm, or None) of
    :func:`end_configurations`."""
    solver = PathIK(robot, ik_config)
    q0 = np.array(start_configuration(robot, ik_config), dtype=float)
    quat = np.asarray(quat, dtype=float)
    start = None
    if start_position is not None:
        q0 = solver.solve_pose(np.asarray(start_position, dtype=float), quat, q0.copy())[0].copy()
        start = q0[solver.arm].copy()
    centroid = np.vstack([np.asarray(s, dtype=float) for s in strokes]).mean(axis=0)
    return solver, solver.solve_pose(centroid, quat, q0.copy())[0].copy(), start


def solve_from_seed(solver: PathIK, points: np.ndarray, quat: np.ndarray, seed: np.ndarray,
                    progress: Callable[[int], None] | None = None) -> np.ndarray:
    """The arm configurations (N, n_arm) of the poses at ``points`` (N, 3) with orientation ``quat``, each
    solved from ``seed`` alone (:func:`end_configurations`)."""
    arm = solver.arm
    quat = np.asarray(quat, dtype=float)
    out = np.empty((len(points), len(arm)))
    chain = solver.chain
    if solver.config.compiled:
        require_compiled()
    if solver.config.compiled and chain is not None:
        return _solve_compiled(solver, chain, points, quat, seed, out, progress)
    if chain is None:
        for i, point in enumerate(points):
            out[i] = solver.solve_pose(point, quat, seed.copy())[0][arm]
            if progress is not None and i % 256 == 255:
                progress(i + 1)
        return out
    qp = BatchedQP(solver.problem, chain)
    for lo in range(0, len(points), END_BATCH):
        chunk = points[lo:lo + END_BATCH]
        n = len(chunk)
        target, target_mat, direction = pose_targets(chunk, np.tile(quat, (n, 1)))
        solved = qp.newton(np.tile(seed, (n, 1)), target[:, 4:], target_mat.reshape(n, 3, 3), direction,
                           np.tile(seed[arm], (n, 1)), solver.problem.max_iterations)[0]
        out[lo:lo + n] = solved[:, arm]
        if progress is not None:
            progress(lo + n)
    return out


def _solve_compiled(solver: PathIK, chain: HingeChain, points: np.ndarray, quat: np.ndarray, seed: np.ndarray,
                    out: np.ndarray, progress: Callable[[int], None] | None) -> np.ndarray:
    """:func:`solve_from_seed` with ``ik.compiled = true``: the compiled loop of
    :mod:`sawyer_trace.ik.compiled` with every waypoint blocked as a warm start, so each starts from ``seed``
    with ``seed``'s arm as its posture target: the batched QP's steps and stopping rule, the numbers equal to
    rounding (an end that does not converge within ``ik.max_iterations`` may end elsewhere), 10-20 times
    faster. Being a scenario key, not whether numba is installed, it keeps the order reproducible."""
    nq = len(seed)
    for lo in range(0, len(points), END_BATCH):
        chunk = points[lo:lo + END_BATCH]
        n = len(chunk)
        target, target_mat, direction = pose_targets(chunk, np.tile(quat, (n, 1)))
        loop = CompiledLoop(solver.problem, chain, nq, target[:, 4:], target_mat.reshape(n, 3, 3), direction)
        loop.blocked[:] = True
        loop.run(0, seed)
        out[lo:lo + n] = loop.q[:, solver.arm]
        if progress is not None:
            progress(lo + n)
    return out


#: Stroke ends solved together in :func:`end_configurations` (each end's numbers do not depend on it; larger
#: batches share the per-step overhead of the few ends that take many steps: 20,000 ends 0.9 s against 1.6 s
#: in batches of 4,096; about 130 MB at the peak).
END_BATCH = 32768
#: Up to this many strokes the search also runs the full-matrix search (:func:`search`) and keeps the better.
EXHAUSTIVE_MAX = 500


def joint_time_order(robot: Robot, strokes: Sequence[np.ndarray], closed: Sequence[bool], quat: np.ndarray,
                     ik_config: IKConfig, velocity_limits: np.ndarray, start_position: np.ndarray | None,
                     nearest_from: np.ndarray, *, budget_s: float | None = None, reloop: bool = False,
                     progress: bool = False) -> StrokeOrder:
    """``source.order = "joint_time"``: closed strokes start where the nearest-neighbour order enters them,
    then the search over the IK of the stroke ends, seeded with that order too (so never worse than it; above
    :data:`EXHAUSTIVE_MAX` strokes that are all open, the nearest-neighbour order is not made):
    :func:`sawyer_trace.paths.tour.neighbour_search` on the configurations divided by the velocity limits
    (its Chebyshev distance is ``T``), and up to :data:`EXHAUSTIVE_MAX` strokes also the full-matrix
    :func:`search`, the better of the two kept (ties: the full-matrix one).

    ``velocity_limits`` (7,) rad/s of the arm joints; ``start_position`` the approach start (m) or None
    for a free start; ``nearest_from`` where the nearest-neighbour order starts (m); ``budget_s`` caps the
    local search's seconds (``source.order_budget_s``); ``reloop`` (``source.reloop``) then moves each closed
    stroke's start (:func:`sawyer_trace.paths.cleanup.reloop`, in task space), kept where the joint-time
    estimate with the IK of the new starts is no worse; ``progress`` shows a bar on stderr for the IK of the
    ends and the search. ``input_time`` is the input order's travel with the same loop starts."""
    k = len(strokes)
    closed_arr = np.asarray(closed, dtype=bool)
    if k > EXHAUSTIVE_MAX and not closed_arr.any():
        # open strokes only, many: no loop to enter, and the task-space tour is no start worth its time (it is a
        # Python loop of K steps; on 1k-10k random strokes the joint-time greedy start is 12-17 % shorter)
        nearest = None
        rotation = np.zeros(k, dtype=np.int64)
        rotated = list(strokes)
    else:
        nearest = nearest_order(strokes, closed, nearest_from)
        rotation = nearest.rotation
        rotated = [np.roll(s, -int(r), axis=0) if r else s for s, r in zip(strokes, rotation)]
    starts = () if nearest is None else ((nearest.order, nearest.reverse),)
    solver, seed, start = _end_solver(robot, rotated, quat, ik_config, start_position)
    ends_at = np.array([[s[0], s[-1]] for s in rotated], dtype=float).reshape(2 * k, 3)
    with Progress(2 * k, "IK at the stroke ends", unit="ends", enabled=progress and k >= PROGRESS_MIN) as bar:
        ends = solve_from_seed(solver, ends_at, quat, seed, bar.set).reshape(k, 2, len(solver.arm))
    ends[closed_arr, 1] = ends[closed_arr, 0]  # a loop ends where it starts
    vmax = np.asarray(velocity_limits, dtype=float)
    nodes = ends / vmax
    scaled_start = None if start is None else start / vmax
    work = int(k * (1 + tour.MAX_WORK))  # the greedy tour, then at most MAX_WORK strokes looked at per stroke
    with Progress(work, "stroke order (greedy, 2-opt, Or-opt)", unit="strokes looked at",
                  enabled=progress and k >= PROGRESS_MIN) as bar:
        found = tour.neighbour_search(nodes, closed_arr, scaled_start, budget_s=budget_s, progress=bar.set,
                                      candidates=starts)
        bar.finish(f"{found.passes} passes, estimated travel {found.cost:.2f} s")
    order, reverse, time = found.order, found.reverse, found.cost
    if k <= EXHAUSTIVE_MAX:
        o, r, t = search(ends, closed_arr, vmax, start, candidates=starts)
        if t <= time:
            order, reverse, time = o, r, t
    if reloop and closed_arr.any():
        moved = cleanup.reloop(StrokeOrder(order=order, reverse=reverse, rotation=rotation), strokes, closed,
                               start_position)
        changed = np.flatnonzero(moved.rotation != rotation)
        if len(changed):
            vertices = np.array([np.asarray(strokes[int(i)])[int(moved.rotation[i])] for i in changed], dtype=float)
            new_ends = ends.copy()
            new_ends[changed, 0] = new_ends[changed, 1] = solve_from_seed(solver, vertices, quat, seed)
            new_time = tour.tour_cost(new_ends / vmax, scaled_start, order, reverse)
            if new_time <= time:
                ends, rotation, time = new_ends, moved.rotation, new_time
    input_time = tour.tour_cost(ends / vmax, scaled_start, np.arange(k), np.zeros(k, dtype=bool))
    note = "source.order_budget_s ended the search: the order depends on this machine's speed" \
        if found.budget_hit else ""
    return StrokeOrder(order=order, reverse=reverse, rotation=rotation, travel_time=time,
                       input_time=input_time, method="joint_time", end_q=ends, start_q=start, note=note)


#: Stroke counts from which the IK of the ends and the search show a progress bar.
PROGRESS_MIN = 1000


def order_by_joint_time(strokes: ShapeStrokes, robot: Robot, scenario: Scenario, progress: bool = False
                        ) -> StrokeOrder:
    """:func:`joint_time_order` of a scenario's strokes on ``robot``, the robot the plan uses (with the pen, the
    one whose end effector is the pen's rest tip), at ``velocity_fraction`` of its joint velocity limits, from
    the approach start when the approach starts at the mapping origin (else a free start), within
    ``source.order_budget_s``."""
    mapping = scenario.mapping
    start = order_start(mapping)
    arm = [robot.joint_names.index(n) for n in robot.arm_joint_names]
    vmax = np.asarray(robot.velocity_limits, dtype=float)[arm] * scenario.trajectory.velocity_fraction
    approach_from_start = start if mapping.approach_from == "origin" and mapping.approach_points > 0 else None
    return joint_time_order(robot, strokes.traces, strokes.closed, strokes.quat, scenario.ik, vmax,
                            approach_from_start, start, budget_s=scenario.source.order_budget_s,
                            reloop=strokes.reloop, progress=progress)
