"""Stroke clean-up before ordering, as plotters do (``source.merge_tolerance``, ``source.reloop``).

* :func:`drop_duplicates`: a stroke whose points equal an earlier stroke's exactly (the same points, in the same
  or the reverse order, and the same open/closed kind) is dropped; the first one is kept.
* :func:`merge_strokes`: open strokes whose ends lie within ``tolerance`` of each other are joined into one,
  reversed where needed. Each end joins at most one other end: the candidate pairs (a k-d tree's pairs within
  the tolerance, of ends of different strokes) are taken closest first (ties: the lower end indices) while both
  ends are free. The joined stroke takes the place of its strokes' first in the input and runs from one end of
  the chain (the end reached walking back from that stroke's first point); a chain that closes on itself
  starts at that stroke, forwards, and becomes a closed stroke. Where two strokes join, the second's first
  point (within the tolerance of the first's last) is left out.
* :func:`reloop`: once the order is known, each closed stroke starts at the vertex ``v`` with the least
  ``|p - v| + |v - n|``, ``p`` where the tour comes from, ``n`` where it goes next (task space; in the order,
  left to right, each choice seeing the ones before it); ties: the lower vertex.

Everything is deterministic: it depends on the points alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from sawyer_trace.paths.order import StrokeOrder


@dataclass(frozen=True)
class CleanedStrokes:
    """Strokes after :func:`clean_strokes`: ``traces``, ``closed``, ``references`` (as the source's, a
    joined stroke's reference the joined references), ``duplicates`` dropped, ``merged`` input strokes that
    were joined into ``joined`` strokes."""

    traces: list[np.ndarray]
    closed: list[bool]
    references: list[np.ndarray]
    duplicates: int = 0
    merged: int = 0
    joined: int = 0

    def describe(self, tolerance: float) -> str:
        """One line of what was done, or ``""`` when nothing was."""
        parts = []
        if self.duplicates:
            parts.append(f"dropped {self.duplicates} exact duplicate stroke{'s' if self.duplicates != 1 else ''}")
        if self.merged:
            parts.append(f"joined {self.merged} strokes into {self.joined} (ends within {tolerance * 1e3:g} mm, "
                         f"source.merge_tolerance)")
        return ("stroke clean-up: " + "; ".join(parts)) if parts else ""


def drop_duplicates(traces: Sequence[np.ndarray], closed: Sequence[bool]) -> list[int]:
    """The indices of the strokes kept (module docstring), in input order."""
    seen: set[tuple[bool, tuple[int, ...], bytes]] = set()
    kept = []
    for i, (points, is_closed) in enumerate(zip(traces, closed)):
        a = np.ascontiguousarray(points, dtype=float)
        forward, backward = a.tobytes(), np.ascontiguousarray(a[::-1]).tobytes()
        key = (bool(is_closed), a.shape, min(forward, backward))
        if key in seen:
            continue
        seen.add(key)
        kept.append(i)
    return kept


def _partners(ends: np.ndarray, tolerance: float) -> np.ndarray:
    """``partner[e]`` the end that end ``e`` (``2i`` first, ``2i + 1`` last point of open stroke ``i``) joins,
    or -1."""
    partner = np.full(len(ends), -1, dtype=np.int64)
    if tolerance <= 0 or len(ends) < 4:
        return partner
    pairs = cKDTree(ends).query_pairs(tolerance, p=2.0, output_type="ndarray")
    if not len(pairs):
        return partner
    pairs = pairs[(pairs[:, 0] // 2) != (pairs[:, 1] // 2)]  # ends of two strokes
    pairs = np.sort(pairs, axis=1)
    distance = np.linalg.norm(ends[pairs[:, 0]] - ends[pairs[:, 1]], axis=1)
    for a, b in pairs[np.lexsort((pairs[:, 1], pairs[:, 0], distance))].tolist():
        if partner[a] < 0 and partner[b] < 0:
            partner[a], partner[b] = b, a
    return partner


def merge_strokes(traces: Sequence[np.ndarray], closed: Sequence[bool], references: Sequence[np.ndarray],
                  tolerance: float) -> CleanedStrokes:
    """Join the open strokes whose ends touch (module docstring); closed strokes are kept as they are."""
    open_index = [i for i, c in enumerate(closed) if not c]
    ends = np.array([[traces[i][0], traces[i][-1]] for i in open_index], dtype=float).reshape(-1, 3)
    partner = _partners(ends, tolerance)
    slot = {stroke: k for k, stroke in enumerate(open_index)}
    done = np.zeros(len(open_index), dtype=bool)
    out_t: list[np.ndarray] = []
    out_c: list[bool] = []
    out_r: list[np.ndarray] = []
    merged = joined = 0

    def chain_from(k: int) -> tuple[list[tuple[int, bool]], bool]:
        """The chain through open stroke slot ``k``, the first of its strokes in the input: its strokes from
        one end, each (slot, backwards), and whether it closes on itself (then it starts at ``k``, forwards)."""
        first, entry = k, 2 * k  # walk back from k's first point to the chain's first stroke
        cycle = False
        while partner[entry] >= 0:
            other = int(partner[entry])
            if other // 2 == k:  # round the loop back to k
                cycle, first, entry = True, k, 2 * k
                break
            first, entry = other // 2, other ^ 1  # that stroke is entered at its end that does not touch
        chain: list[tuple[int, bool]] = []
        node = entry
        while True:
            chain.append((node // 2, node % 2 == 1))
            nxt = int(partner[node ^ 1])
            if nxt < 0 or nxt // 2 == first:
                break
            node = nxt
        return chain, cycle

    for i, points in enumerate(traces):
        if closed[i]:
            out_t.append(np.asarray(points))
            out_c.append(True)
            out_r.append(np.asarray(references[i]))
            continue
        k = slot[i]
        if done[k]:
            continue
        chain, cycle = chain_from(k)
        pieces_t: list[np.ndarray] = []
        pieces_r: list[np.ndarray] = []
        for stroke, backwards in chain:
            done[stroke] = True
            t = np.asarray(traces[open_index[stroke]], dtype=float)
            r = np.asarray(references[open_index[stroke]], dtype=float)
            if backwards:
                t, r = t[::-1], r[::-1]
            pieces_t.append(t if not pieces_t else t[1:])
            pieces_r.append(r if not pieces_r else r[1:])
        trace = np.vstack(pieces_t)
        reference = np.vstack(pieces_r)
        if cycle and len(trace) > 3:
            trace = trace[:-1]  # the loop's last point is its first
        if len(chain) > 1:
            merged += len(chain)
            joined += 1
        out_t.append(np.ascontiguousarray(trace))
        out_c.append(bool(cycle and len(trace) >= 3))
        out_r.append(np.ascontiguousarray(reference))
    return CleanedStrokes(out_t, out_c, out_r, merged=merged, joined=joined)


def clean_strokes(traces: Sequence[np.ndarray], closed: Sequence[bool], references: Sequence[np.ndarray],
                  tolerance: float) -> CleanedStrokes:
    """:func:`drop_duplicates`, then :func:`merge_strokes`."""
    kept = drop_duplicates(traces, closed)
    cleaned = merge_strokes([traces[i] for i in kept], [closed[i] for i in kept], [references[i] for i in kept],
                            tolerance)
    return replace(cleaned, duplicates=len(traces) - len(kept))


def reloop(order: StrokeOrder, traces: Sequence[np.ndarray], closed: Sequence[bool],
           start: np.ndarray | None) -> StrokeOrder:
    """``order`` with each closed stroke's start vertex chosen as the module docstring says (``start``: where the
    tour comes from, m; None: a free start)."""
    rotation = np.asarray(order.rotation, dtype=np.int64).copy()
    position = None if start is None else np.asarray(start, dtype=float)
    sequence = [(int(i), bool(r)) for i, r in zip(order.order, order.reverse)]

    def entry(stroke: int, backwards: bool) -> np.ndarray:
        points = traces[stroke]
        if closed[stroke]:
            return np.asarray(points[rotation[stroke]], dtype=float)
        return np.asarray(points[-1 if backwards else 0], dtype=float)

    for at, (stroke, backwards) in enumerate(sequence):
        if closed[stroke]:
            points = np.asarray(traces[stroke], dtype=float)
            cost = np.zeros(len(points))
            if position is not None:
                cost += np.linalg.norm(points - position, axis=1)
            if at + 1 < len(sequence):
                cost += np.linalg.norm(points - entry(*sequence[at + 1]), axis=1)
            rotation[stroke] = int(np.argmin(cost))
            position = points[rotation[stroke]]
        else:
            position = np.asarray(traces[stroke][0 if backwards else -1], dtype=float)
    return replace(order, rotation=rotation)
