"""The order of many strokes by a travel cost between their ends: greedy tour and local search on neighbour lists,
for 10⁴-10⁵ strokes (:func:`neighbour_search`).

Every stroke ``k`` has two end *nodes*, ``2k`` (its first point) and ``2k + 1`` (its last), each a point ``x`` in
a space whose travel cost is the Chebyshev distance ``T(a, b) = max_j |x_a,j - x_b,j|``; the planning layer
hands joint configurations divided by the joint velocity limits, so that ``T`` is the joint-time estimate of
:mod:`sawyer_trace.stroke_order`. A tour starts at the start point (or anywhere with a free start), enters each
stroke at one end and leaves at the other (a closed stroke's two nodes are one point and it is never reversed);
its cost is the sum of ``T`` over the moves between strokes.

1. **Greedy**: from the start, the untraced stroke end nearest in ``T`` is next: the first untraced one among
   the current end's :data:`NEIGHBOURS` nearest ends, else the answer of a k-d tree
   (:class:`scipy.spatial.cKDTree`, Chebyshev metric; :class:`NearestFree`) of the ends not yet traced:
   ``O(K log K)`` instead of the ``O(K²)`` of a full matrix.
2. **Local search** in passes. *2-opt* reverses the run of strokes at positions ``i .. j`` (each stroke's
   direction too), which replaces the moves into ``i`` and out of ``j``; *Or-opt* moves a run of 1 to 3
   strokes (of one above :data:`LONG_RUNS_UP_TO` strokes) to another gap, forwards or reversed. The
   candidates ``j`` and gaps come from each end's :data:`NEIGHBOURS` nearest ends (one k-d tree query of all
   ends), not from all pairs, and every position's candidates are priced at once (NumPy). The improving
   2-opt moves are then made one after the other, the largest gain first, each while the two moves it
   replaces are still in the tour and reconnecting them still makes the two it was priced for; the
   improving Or-opt moves that touch no common position are made together (:class:`_Claims`). After the
   first pass over every stroke, only the strokes next to a move in the tour or near it in space (in the
   neighbour lists of its ends), and those whose improving move was not made, are looked at again; when
   none are left, another pass over every stroke, at most :data:`MAX_FULL_PASSES` in all. The search ends
   there, once :data:`MAX_WORK` strokes per stroke have been looked at in all, after ``max_passes``
   passes, or after ``budget_s`` seconds (the order found so far is returned).

Everything but the time budget is deterministic: the same ends give the same order on any machine. A budget that
is hit makes the order depend on the machine's speed (:attr:`TourResult.budget_hit` says so).
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

#: Nearest ends each end is offered as candidates in the local search.
NEIGHBOURS = 8
#: Local-search passes at most (each pass: 2-opt, then Or-opt at the positions of the strokes looked at).
MAX_PASSES = 200
#: Passes over every stroke at most (the first included); between them, passes over the strokes whose moves
#: changed, until there are none.
MAX_FULL_PASSES = 2
#: The run lengths Or-opt moves, up to :data:`LONG_RUNS_UP_TO` strokes; above, runs of one stroke only (half the
#: search time, 0.7 % more travel on 10,000 random strokes).
OR_OPT_LENGTHS = (1, 2, 3)
LONG_RUNS_UP_TO = 2000
#: Strokes looked at in all passes together, at most, per stroke (a pass over every stroke is 1).
MAX_WORK = 30.0
_EPS = 1e-9  # gains below this (s) are rounding: no move, so no cycling between equal tours
_FIRST_ASK = 16


@dataclass(frozen=True)
class TourResult:
    """``order`` (K,) the stroke traced k-th, ``reverse`` (K,) whether backwards, ``cost`` the tour's cost,
    ``passes`` the local-search passes run, ``budget_hit`` whether ``budget_s`` ended the search."""

    order: np.ndarray
    reverse: np.ndarray
    cost: float
    passes: int
    budget_hit: bool


def tour_cost(nodes: np.ndarray, start: np.ndarray | None, order: np.ndarray, reverse: np.ndarray) -> float:
    """The cost of a tour: ``nodes`` (K, 2, d), from ``start`` (d,) (None: free) to the first stroke, then
    stroke to stroke."""
    order = np.asarray(order, dtype=np.int64)
    reverse = np.asarray(reverse, dtype=np.int64)
    first = nodes[order, reverse]
    last = nodes[order, 1 - reverse]
    cost = float(np.abs(first[1:] - last[:-1]).max(axis=1).sum()) if len(order) > 1 else 0.0
    if start is not None and len(order):
        cost += float(np.abs(first[0] - start).max())
    return cost


class NearestFree:
    """The nearest point whose owner is not yet retired, many times over: a k-d tree of ``points`` (N, d) asked
    for its 16 nearest and more when all of those are retired, rebuilt over the points left once half of those
    it holds are retired. The distances of the candidates are recomputed plainly (``p = inf``: max |Δ|; ``p =
    2``: Euclidean), and ties go to the lower index, so the answer is that of a scan over every point.

    With ``neighbours``, each point's that many nearest points are listed once (one query of all points);
    :meth:`nearest` asked from a point of the set looks at its list first: the nearest live point of the list
    is the nearest live point (up to an exact tie with a point just beyond the list)."""

    def __init__(self, points: np.ndarray, owner: np.ndarray, p: float, neighbours: int = 0):
        self.points = np.asarray(points, dtype=float)
        self.owner = np.asarray(owner, dtype=np.int64)
        self.p = p
        self.alive = np.ones(int(self.owner.max(initial=-1)) + 1, dtype=bool)
        self._build(np.arange(len(self.points)))
        self.near = None
        if neighbours and len(self.points) > 1:
            count = min(neighbours + 1, len(self.points))
            self.near = np.atleast_2d(self.tree.query(self.points, k=count, p=p)[1])

    def _build(self, pool: np.ndarray) -> None:
        self.pool = pool
        self.tree = cKDTree(self.points[pool])
        self.held = len(pool)  # live points among those the tree holds

    def _distance(self, index: np.ndarray, x: np.ndarray) -> np.ndarray:
        d = self.points[index] - x
        return np.abs(d).max(axis=1) if self.p == np.inf else np.linalg.norm(d, axis=1)

    def nearest(self, x: np.ndarray, at: int = -1) -> int:
        """The index of the nearest live point to ``x`` (point ``at`` of the set, where it is one)."""
        if at >= 0 and self.near is not None:
            listed = self.near[at]
            listed = listed[self.alive[self.owner[listed]]]
            if len(listed):
                dist = self._distance(listed, x)
                return int(listed[dist <= dist.min()].min())
        ask = _FIRST_ASK
        while True:
            count = min(ask, len(self.pool))
            _, idx = self.tree.query(x, k=count, p=self.p)
            candidates = self.pool[np.atleast_1d(idx)]
            candidates = candidates[self.alive[self.owner[candidates]]]
            if len(candidates):
                dist = self._distance(candidates, x)
                best = dist.min()
                # exact near-ties the tree may order either way: every candidate within rounding of the best
                return int(candidates[dist <= best].min())
            if count == len(self.pool):
                raise ValueError("no live point left")
            ask *= 4

    def retire(self, owner: int, points: int) -> None:
        """Owner ``owner`` (holding ``points`` points) is done."""
        self.alive[owner] = False
        self.held -= points
        if 0 < self.held < len(self.pool) // 2:
            self._build(self.pool[self.alive[self.owner[self.pool]]])


def greedy(nodes: np.ndarray, closed: np.ndarray, start: np.ndarray | None,
           progress: Callable[[int], None] | None = None, near: np.ndarray | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    """Step 1 of the module docstring: ``(order, reverse)``. ``near`` (:func:`neighbour_lists`): each end's
    nearest ends, nearest first; the first untraced one of them is the nearest untraced end, and only where all
    of them are traced is the k-d tree asked."""
    k = len(nodes)
    flat = nodes.reshape(2 * k, -1)
    search = NearestFree(flat, np.arange(2 * k) // 2, np.inf)
    order: list[int] = []
    reverse: list[bool] = []
    shut = np.asarray(closed, dtype=bool).tolist()
    # plain Python lists: a step looks at a few small integers, which numpy calls would cost ten times over
    listed = [] if near is None else np.asarray(near).tolist()
    untraced = [True] * k
    current = None if start is None else np.asarray(start, dtype=float)
    exit_node = -1
    for step in range(k):
        node = -1
        if exit_node >= 0 and listed:
            for candidate in listed[exit_node]:  # nearest first: the first untraced one
                if untraced[candidate >> 1]:
                    node = candidate
                    break
        if node < 0:
            node = 0 if current is None else search.nearest(current)  # a free start: the first stroke as given
        stroke, end = node >> 1, node & 1
        backwards = end == 1 and not shut[stroke]
        order.append(stroke)
        reverse.append(backwards)
        untraced[stroke] = False
        search.retire(stroke, 2)
        exit_node = 2 * stroke + (0 if backwards else 1)
        current = flat[exit_node]
        if progress is not None and step % 1024 == 1023:
            progress(step + 1)
    return np.array(order, dtype=np.int64), np.array(reverse, dtype=bool)


class _Tour:
    """The tour as arrays by position: ``first[p]``/``last[p]`` the nodes stroke ``order[p]`` is entered and
    left at, ``at[stroke]`` its position. In move arrays node ``-1`` is the start and ``-2`` none (the tour's
    end): moves from or to them cost nothing, except from a given start."""

    def __init__(self, nodes: np.ndarray, closed: np.ndarray, start: np.ndarray | None, order: np.ndarray,
                 reverse: np.ndarray):
        k = len(nodes)
        self.k = k
        self.closed = closed
        self.any_closed = bool(closed.any())
        self.positions = np.arange(k, dtype=np.int64)
        flat = nodes.reshape(2 * k, -1)
        points = np.vstack([flat, np.zeros((2, flat.shape[1])) if start is None
                            else np.vstack([np.zeros(flat.shape[1]), start])])  # rows -2, -1
        # by coordinate (d rows of 2K + 2): gathering from d flat rows and taking T slab by slab is ~8x faster
        # than gathering (..., d) rows and reducing the short last axis; max and |Δ| are exact: the same numbers
        self.cols = list(np.ascontiguousarray(points.T))
        self.free_start = start is None
        self.order = np.asarray(order, dtype=np.int64).copy()
        self.reverse = np.asarray(reverse, dtype=bool) & ~closed[self.order]
        self.refresh()

    def refresh(self) -> None:
        o, r = self.order, self.reverse.astype(np.int64)
        self.first = 2 * o + r
        self.last = 2 * o + 1 - r
        self.at = np.empty(self.k, dtype=np.int64)
        self.at[o] = np.arange(self.k)

    def cost(self, a: np.ndarray, b: np.ndarray, pa: list[np.ndarray] | None = None,
             pb: list[np.ndarray] | None = None) -> np.ndarray:
        """``T`` between node arrays ``a`` and ``b`` (broadcast together); ``pa``, ``pb`` their points
        (:meth:`gather`) where the caller has them already."""
        pa = self.gather(a) if pa is None else pa
        pb = self.gather(b) if pb is None else pb
        out = np.abs(pa[0] - pb[0])
        for j in range(1, len(pa)):  # slab by slab: the same max as over the axis, without the (d, ...) array
            diff = pa[j] - pb[j]
            np.abs(diff, out=diff)
            np.maximum(out, diff, out=out)
        none = (a == -2) | (b == -2)
        if self.free_start:
            none |= (a == -1) | (b == -1)
        return np.where(none, 0.0, out)

    def gather(self, nodes: np.ndarray) -> list[np.ndarray]:
        """The points of the node array ``nodes``, by coordinate: ``d`` arrays shaped as ``nodes``."""
        return [c.take(nodes) for c in self.cols]

    def before(self, p: np.ndarray) -> np.ndarray:
        """The node the move into position ``p`` comes from (-1: the start)."""
        return np.where(p > 0, self.last[np.clip(p - 1, 0, self.k - 1)], -1)

    def after(self, p: np.ndarray) -> np.ndarray:
        """The node the move out of position ``p`` goes to (-2: none, the tour ends; -1 before the first)."""
        return np.where(p < self.k - 1, self.first[np.clip(p + 1, 0, self.k - 1)], -2)

    def boundary(self, a: int, b: int) -> int:
        """The position boundary ``β`` (between positions ``β - 1`` and ``β``) where the move between nodes ``a``
        and ``b`` is (in either direction), or -1 when they are not next to each other."""
        k = self.k
        for u, v in ((a, b), (b, a)):
            if u == -1:
                if k and self.first[0] == v:
                    return 0
                continue
            if u == -2 or v == -1:
                continue
            p = int(self.at[u // 2])
            if self.last[p] == u and ((p + 1 < k and self.first[p + 1] == v) or (p + 1 == k and v == -2)):
                return p + 1
        return -1

    def node_left(self, beta: int) -> int:
        return int(self.last[beta - 1]) if beta > 0 else -1

    def node_right(self, beta: int) -> int:
        return int(self.first[beta]) if beta < self.k else -2

    def reverse_run(self, lo: int, hi: int) -> None:
        """Reverse the strokes at positions ``lo .. hi`` (their order and directions)."""
        run = slice(lo, hi + 1)
        o = self.order[run][::-1].copy()
        r = ~self.reverse[run][::-1]
        # an open stroke turned round is entered where it was left: the node arrays are swapped, reversed copies
        first, last = self.last[run][::-1].copy(), self.first[run][::-1].copy()
        if self.any_closed:  # a closed stroke is never reversed: its nodes stay 2s, 2s + 1
            shut = self.closed[o]
            r &= ~shut
            first[shut] = 2 * o[shut]
            last[shut] = first[shut] + 1
        self.order[run], self.reverse[run], self.first[run], self.last[run] = o, r, first, last
        self.at[o] = self.positions[run]

    def apply(self, keys: np.ndarray, flip: np.ndarray) -> None:
        """Reorder by ``keys`` (positions, moved runs given keys between those of their new neighbours) and
        reverse the strokes at the positions ``flip``."""
        reverse = self.reverse ^ flip
        by = np.argsort(keys, kind="stable")
        self.order = self.order[by]
        self.reverse = reverse[by] & ~self.closed[self.order]
        self.refresh()


class _Claims:
    """Disjoint position intervals taken by the moves of one round (moves that touch no common position are
    independent: each one's gain holds after the others)."""

    def __init__(self) -> None:
        self.lo: list[int] = []
        self.hi: list[int] = []

    def free(self, lo: int, hi: int) -> bool:
        at = bisect.bisect_right(self.lo, hi) - 1
        return at < 0 or self.hi[at] < lo

    def take(self, lo: int, hi: int) -> None:
        at = bisect.bisect_right(self.lo, lo)
        self.lo.insert(at, lo)
        self.hi.insert(at, hi)


def _best_per_row(gain: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    gain = np.where(valid, gain, -np.inf)
    col = np.argmax(gain, axis=1)
    return col, gain[np.arange(len(gain)), col]


def _two_opt(tour: _Tour, near: np.ndarray, i: np.ndarray) -> np.ndarray:
    """2-opt moves at the positions ``i`` at once; the independent improving ones are applied, the largest gain
    first (ties: the lower position). Returns the strokes at the ends of the moves made."""
    k = tour.k
    a = tour.before(i)
    b = tour.first[i]
    # j candidates: a stroke whose exit lies near a (the new move a -> last[j]), one whose entry lies near b
    # (the new move b -> first[j + 1]), and the tail (j = k - 1)
    ca = near[np.maximum(a, 0)]
    pa = tour.at[ca // 2]
    ok_a = (a[:, None] >= 0) & ((ca == tour.last[pa]) | tour.closed[ca // 2])
    cb = near[b]
    pb = tour.at[cb // 2]
    ok_b = (cb == tour.first[pb]) | tour.closed[cb // 2]
    j = np.concatenate([pa, pb - 1, np.full((len(i), 1), k - 1)], axis=1)
    valid = np.concatenate([ok_a, ok_b, np.ones((len(i), 1), dtype=bool)], axis=1) & (j >= i[:, None])
    jc = np.clip(j, 0, k - 1)
    nxt = tour.after(jc)
    exits = tour.last[jc]
    p_exit, p_next = tour.gather(exits), tour.gather(nxt)
    old = tour.cost(a, b)[:, None] + tour.cost(exits, nxt, p_exit, p_next)
    new = tour.cost(a[:, None], exits, pb=p_exit) + tour.cost(b[:, None], nxt, pb=p_next)
    col, gain = _best_per_row(old - new, valid)
    rows = np.flatnonzero(gain > _EPS)
    if not len(rows):
        return np.zeros(0, dtype=np.int64)
    rows = rows[np.argsort(-gain[rows], kind="stable")]
    # each move replaces the moves a-b and x-y by a-x and b-y; made one after the other, largest gain first,
    # each while both moves it replaces are still in the tour and reconnecting them still makes a-x and b-y
    moves = [(int(a[r]), int(b[r]), int(exits[r, col[r]]), int(nxt[r, col[r]])) for r in rows.tolist()]
    touched: list[int] = []
    for ma, mb, mx, my in moves:
        one, two = tour.boundary(ma, mb), tour.boundary(mx, my)
        if one < 0 or two < 0 or one == two:
            touched.append(mb // 2)  # stale: looked at again
            continue
        lo, hi = min(one, two), max(one, two)
        made = {frozenset((tour.node_left(lo), tour.node_left(hi))),
                frozenset((tour.node_right(lo), tour.node_right(hi)))}
        if made != {frozenset((ma, mx)), frozenset((mb, my))}:
            touched.append(mb // 2)
            continue
        tour.reverse_run(lo, hi - 1)
        touched.extend(n // 2 for n in (ma, mb, mx, my) if n >= 0)
    return np.asarray(touched, dtype=np.int64)


def _or_opt(tour: _Tour, near: np.ndarray, length: int, i: np.ndarray) -> np.ndarray:
    """Or-opt moves of the runs of ``length`` strokes starting at the positions ``i`` at once (as
    :func:`_two_opt`)."""
    k = tour.k
    i = i[i <= k - length]
    if k <= length or not len(i):
        return np.zeros(0, dtype=np.int64)
    last_p = i + length - 1
    first, last = tour.first[i], tour.last[last_p]
    prev, nxt = tour.before(i), tour.after(last_p)
    removal = tour.cost(prev, first) + tour.cost(last, nxt) - tour.cost(prev, nxt)
    c = np.concatenate([near[first], near[last]], axis=1)
    p = tour.at[c // 2]
    # insert after position gap (-1: first): before a stroke entered near the run's end, after one left near it
    gaps = np.where((c == tour.first[p]) & ~tour.closed[c // 2], p - 1, p)
    valid = ((gaps < i[:, None] - 1) | (gaps > last_p[:, None])) & (gaps >= -1) & (gaps < k)
    left = tour.before(gaps + 1)
    right = tour.after(gaps)
    p_left, p_right = tour.gather(left), tour.gather(right)
    fl, ll = first[:, None], last[:, None]
    p_fl, p_ll = tour.gather(fl), tour.gather(ll)
    base = tour.cost(left, right, p_left, p_right)
    forward = removal[:, None] - (tour.cost(left, fl, p_left, p_fl) + tour.cost(ll, right, p_ll, p_right) - base)
    backward = removal[:, None] - (tour.cost(left, ll, p_left, p_ll) + tour.cost(fl, right, p_fl, p_right) - base)
    col_f, gain_f = _best_per_row(forward, valid)
    col_b, gain_b = _best_per_row(backward, valid)
    backwards = gain_b > gain_f
    gain = np.where(backwards, gain_b, gain_f)
    col = np.where(backwards, col_b, col_f)
    rows = np.flatnonzero(gain > _EPS)
    if not len(rows):
        return np.zeros(0, dtype=np.int64)
    rows = rows[np.argsort(-gain[rows], kind="stable")]
    claims = _Claims()
    keys = np.arange(k, dtype=float)
    flip = np.zeros(k, dtype=bool)
    step = 1.0 / (length + 1)
    ends: list[int] = []
    for r in rows.tolist():
        ii, g = int(i[r]), int(gaps[r, col[r]])
        run = (ii - 1, ii + length)
        spot = (g, g + 1)
        lo, hi = (run, spot) if run[0] < spot[0] else (spot, run)
        if claims.free(*lo) and claims.free(*hi):
            claims.take(*lo)
            claims.take(*hi)
            inside = g + step * np.arange(1, length + 1)
            keys[ii:ii + length] = inside[::-1] if backwards[r] else inside
            if backwards[r]:
                flip[ii:ii + length] = True
            ends.extend((*run, *spot, ii + length - 1))
        else:
            ends.append(ii)
    touched = tour.order[np.clip(ends, 0, k - 1)]
    tour.apply(keys, flip)
    return touched


def neighbour_lists(nodes: np.ndarray, count: int = NEIGHBOURS) -> np.ndarray:
    """``(2K, count)`` the nearest other ends of each end (Chebyshev; the stroke's own other end left out)."""
    k = len(nodes)
    flat = nodes.reshape(2 * k, -1)
    ask = min(count + 2, 2 * k)
    _, idx = cKDTree(flat).query(flat, k=ask, p=np.inf)
    idx = np.atleast_2d(idx)
    own = (idx // 2) == (np.arange(2 * k) // 2)[:, None]
    # the nearest `count` that are not the node's own stroke (stable: the tree's order)
    rank = np.cumsum(~own, axis=1)
    keep = ~own & (rank <= count)
    out = np.full((2 * k, count), -1, dtype=np.int64)
    rows, cols = np.nonzero(keep)
    out[rows, rank[rows, cols] - 1] = idx[rows, cols]
    # fewer than `count` others (tiny inputs): repeat the nearest
    missing = out < 0
    if missing.any():
        out = np.where(missing, out[:, :1], out)
    return out


def neighbour_search(nodes: np.ndarray, closed: np.ndarray, start: np.ndarray | None, *,
                     max_passes: int = MAX_PASSES, max_full: int = MAX_FULL_PASSES, max_work: float = MAX_WORK,
                     budget_s: float | None = None,
                     progress: Callable[[int], None] | None = None,
                     candidates: tuple[tuple[np.ndarray, np.ndarray], ...] = ()) -> TourResult:
    """The tour of the module docstring. ``nodes`` (K, 2, d) the two ends of each stroke (a closed stroke's
    equal); ``closed`` (K,); ``start`` (d,) or None; ``candidates`` further ``(order, reverse)`` starting tours
    (the cheapest start is searched from). ``progress(n)`` is told the work done, out of at most ``K * (1 +
    max_work)`` (the strokes of the greedy tour, then the strokes looked at in the passes)."""
    nodes = np.asarray(nodes, dtype=float)
    closed = np.asarray(closed, dtype=bool)
    k = len(nodes)
    started = time.perf_counter()
    if k == 0:
        return TourResult(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool), 0.0, 0, False)
    near = neighbour_lists(nodes) if k > 1 else np.zeros((2 * k, NEIGHBOURS), dtype=np.int64)
    tours = [greedy(nodes, closed, start, progress, near)] + [(np.asarray(o, dtype=np.int64), np.asarray(r, dtype=bool))
                                                        for o, r in candidates]
    costs = [tour_cost(nodes, start, o, r & ~closed[o]) for o, r in tours]
    best = int(np.argmin(costs))
    tour = _Tour(nodes, closed, start, *tours[best])
    passes, hit = 0, False
    active = np.ones(k, dtype=bool)  # strokes whose moves are looked at (don't-look bits: the others are not)
    full = True  # this pass looks at every stroke
    fulls = 0
    work = 0  # strokes looked at, over all passes
    while passes < max_passes and k > 1:
        if budget_s is not None and time.perf_counter() - started > budget_s:
            hit = True
            break
        if not active.any():
            if full or fulls >= max_full:  # a pass over every stroke found nothing (a local optimum), or enough
                break
            active[:], full = True, True  # the active strokes are done: a pass over all of them
        else:
            full = bool(active.all())
        fulls += full
        if work + int(active.sum()) > max_work * k:
            break
        work += int(active.sum())
        touched = [_two_opt(tour, near, np.sort(tour.at[active]))]
        for length in OR_OPT_LENGTHS if k <= LONG_RUNS_UP_TO else OR_OPT_LENGTHS[:1]:
            touched.append(_or_opt(tour, near, length, np.sort(tour.at[active])))
        moved = np.unique(np.concatenate(touched))
        # the strokes whose moves changed, their neighbours in the tour and those whose ends lie near theirs
        # are looked at again
        around = tour.at[moved]
        active[:] = False
        active[tour.order[np.clip(np.concatenate([around - 1, around, around + 1]), 0, k - 1)]] = True
        active[near[np.concatenate([2 * moved, 2 * moved + 1])].ravel() // 2] = True
        passes += 1
        if progress is not None:
            progress(k + work)
    return TourResult(tour.order, tour.reverse, tour_cost(nodes, start, tour.order, tour.reverse), passes, hit)
