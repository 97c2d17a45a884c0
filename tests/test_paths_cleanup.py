"""Stroke clean-up: joining strokes whose ends touch, dropping exact duplicates and moving loop starts, on
hand-made cases whose answers are worked out by hand; and through the waypoints command."""

from __future__ import annotations

import numpy as np
import pytest

from sawyer_trace import cli
from sawyer_trace.paths.cleanup import clean_strokes, drop_duplicates, merge_strokes, reloop
from sawyer_trace.paths.order import StrokeOrder

TOL = 5e-5  # the default source.merge_tolerance (m)


def _p(*xy: tuple[float, float]) -> np.ndarray:
    return np.array([[x, y, 0.1] for x, y in xy], dtype=float)


def _merge(strokes, closed=None):
    closed = [False] * len(strokes) if closed is None else closed
    return merge_strokes(strokes, closed, strokes, TOL)


def test_a_chain_is_joined_reversing_the_stroke_that_runs_backwards():
    a = _p((0.00, 0.0), (0.01, 0.0))
    b = _p((0.02, 0.0), (0.01, 0.00003))  # runs backwards; its end is 0.03 mm from a's end
    c = _p((0.02, 0.00001), (0.03, 0.0))  # starts 0.01 mm from b's start
    out = _merge([a, b, c])
    assert out.merged == 3 and out.joined == 1 and out.closed == [False]
    # a, then b reversed without its first point (a's end stands for it), then c without its first point
    assert np.array_equal(out.traces[0], _p((0.0, 0.0), (0.01, 0.0), (0.02, 0.0), (0.03, 0.0)))


def test_the_chain_runs_from_its_far_end_when_a_later_stroke_leads_into_the_first():
    a = _p((0.01, 0.0), (0.02, 0.0))
    b = _p((0.00, 0.0), (0.01, 0.0))  # b ends where a starts: the chain is b, a
    out = _merge([a, b])
    assert len(out.traces) == 1
    assert np.array_equal(out.traces[0], _p((0.0, 0.0), (0.01, 0.0), (0.02, 0.0)))


def test_four_sides_given_every_which_way_close_into_one_loop():
    s = 0.01
    sides = [_p((0, 0), (s, 0)), _p((s, s), (s, 0)), _p((s, s), (0, s)), _p((0, 0), (0, s))]
    out = _merge(sides)
    assert out.closed == [True] and out.merged == 4 and out.joined == 1
    # from the first side forwards: (0,0) (s,0) (s,s) (0,s), the return to (0,0) left out
    assert np.array_equal(out.traces[0], _p((0, 0), (s, 0), (s, s), (0, s)))


def test_ends_farther_apart_than_the_tolerance_stay_apart_and_closed_strokes_are_kept():
    a = _p((0.0, 0.0), (0.01, 0.0))
    b = _p((0.01 + 1e-4, 0.0), (0.02, 0.0))  # 0.1 mm gap
    loop = _p((0.0, 0.0), (0.01, 0.0), (0.0, 0.01))
    out = _merge([a, b, loop], [False, False, True])
    assert out.merged == 0 and len(out.traces) == 3 and out.closed == [False, False, True]
    assert all(np.array_equal(x, y) for x, y in zip(out.traces, [a, b, loop]))


def test_at_a_junction_of_three_ends_the_closest_two_join():
    a = _p((0.0, 0.0), (0.01, 0.0))
    b = _p((0.01 + 4e-5, 0.0), (0.02, 0.0))  # 0.04 mm from a's end
    c = _p((0.01 + 1e-5, 1e-5), (0.01, 0.01))  # 0.014 mm from a's end, 0.032 mm from b's start: a-c join
    out = _merge([a, b, c])
    assert out.joined == 1 and out.merged == 2 and len(out.traces) == 2
    assert np.array_equal(out.traces[0], np.vstack([a, c[1:]]))
    assert np.array_equal(out.traces[1], b)


def test_exact_duplicates_are_dropped_in_either_direction():
    a = _p((0.0, 0.0), (0.01, 0.0), (0.01, 0.01))
    b = _p((0.0, 0.0), (0.01, 0.0), (0.01, 0.0101))  # not the same
    assert drop_duplicates([a, b, a.copy(), a[::-1].copy(), b], [False] * 5) == [0, 1]
    assert drop_duplicates([a, a.copy()], [False, True]) == [0, 1]  # an open and a closed stroke differ
    out = clean_strokes([a, a[::-1].copy(), b], [False] * 3, [a, a, b], 0.0)
    assert out.duplicates == 1 and out.merged == 0 and len(out.traces) == 2
    assert out.describe(TOL) == "stroke clean-up: dropped 1 exact duplicate stroke"


def test_reloop_starts_a_loop_where_the_travel_to_it_and_on_from_it_is_least():
    square = _p((0, 0), (1, 0), (1, 1), (0, 1))
    after = _p((1.5, 1.5), (2.0, 1.5))
    order = StrokeOrder(order=np.array([0, 1]), reverse=np.zeros(2, dtype=bool), rotation=np.zeros(2, dtype=int))
    # from (1.5, -0.2): vertex 1 costs 0.539 + 1.581 = 2.119, vertex 2 costs 1.300 + 0.707 = 2.007, vertices 0
    # and 3 more (2.55 and 2.80)
    moved = reloop(order, [square, after], [True, False], _p((1.5, -0.2))[0])
    assert moved.rotation.tolist() == [2, 0]
    # a free start: only the way on counts, vertex 2 (0.707) is nearest to (1.5, 1.5)
    assert reloop(order, [square, after], [True, False], None).rotation.tolist() == [2, 0]
    # ties go to the lower vertex: from (0.5, -1) with nothing after, vertices 0 and 1 are 1.118 away
    alone = StrokeOrder(order=np.array([0]), reverse=np.zeros(1, dtype=bool), rotation=np.zeros(1, dtype=int))
    assert reloop(alone, [square], [True], _p((0.5, -1.0))[0]).rotation.tolist() == [0]


def test_waypoints_reports_the_strokes_it_joined(tmp_path, capsys):
    svg = tmp_path / "split.svg"
    # a 20 x 20 square drawn as four separate lines, one of them twice
    svg.write_text('<svg xmlns="http://www.w3.org/2000/svg" width="40" height="40">'
                   '<path d="M 10 10 L 30 10"/><path d="M 30 30 L 30 10"/><path d="M 30 30 L 10 30"/>'
                   '<path d="M 10 10 L 10 30"/><path d="M 10 10 L 10 30"/></svg>', encoding="utf-8")
    out = tmp_path / "w.csv"
    code = cli.main(["waypoints", "circle", "--set", "source.kind=svg", "--set", f"source.svg={svg}",
                     "--set", "source.order=nearest", "-o", str(out)])
    printed = capsys.readouterr().out
    assert code == 0
    assert "on 1 stroke;" in printed
    assert "dropped 1 exact duplicate stroke; joined 4 strokes into 1" in printed
    code = cli.main(["waypoints", "circle", "--set", "source.kind=svg", "--set", f"source.svg={svg}",
                     "--set", "source.order=nearest", "--set", "source.merge_tolerance=0", "-o", str(out)])
    printed = capsys.readouterr().out
    assert code == 0 and "on 4 strokes;" in printed and "joined" not in printed
    # `plan` says the same before its IK report (and, with joint_time, the order's line)
    code = cli.main(["plan", "circle", "--set", "source.kind=svg", "--set", f"source.svg={svg}",
                     "--set", "source.order=joint_time", "--set", "source.merge_tolerance=0",
                     "-o", str(tmp_path / "p.npz")])
    printed = capsys.readouterr().out
    assert code == 0 and printed.splitlines()[0] == "stroke clean-up: dropped 1 exact duplicate stroke"
    assert printed.splitlines()[1].startswith("stroke order joint_time: 4 strokes, estimated joint-space travel")


@pytest.mark.parametrize("seed", [0, 1])
def test_merging_keeps_every_point_once(seed):
    """Random short strokes, some chained end to end: the joined strokes hold every input point but the
    dropped joints, each once."""
    rng = np.random.default_rng(seed)
    strokes = []
    for _ in range(60):
        a = rng.uniform(0, 0.05, 2)
        strokes.append(_p(tuple(a), tuple(a + rng.uniform(-0.01, 0.01, 2))))
        if rng.uniform() < 0.4:  # a follow-on stroke from this end, within the tolerance
            end = strokes[-1][-1, :2] + rng.uniform(-1e-5, 1e-5, 2)
            strokes.append(_p(tuple(end), tuple(end + rng.uniform(-0.01, 0.01, 2))))
    out = _merge(strokes)
    total_in = sum(len(s) for s in strokes)
    total_out = sum(len(t) for t in out.traces) + sum(c for c in out.closed)
    assert total_in - total_out == out.merged - out.joined  # one point left out per joint
    assert len(out.traces) == len(strokes) - (out.merged - out.joined)
