"""Benchmark: SVG and text sources -> waypoints, and the stroke-order search on 200 strokes.

Three measurements, each against a plain baseline timed in the same run (medians):

1. ``scenes/svg-logo.toml`` -> task path (parse, sample with the chord bound, order by joint time,
   compose) against svgelements alone: parse the file and take 64 points per segment;
   also the same path with ``source.order = "input"`` (no IK for the order);
2. ``scenes/text.toml`` -> task path against hershey-fonts alone (``strokes_for_text``, font loaded);
3. the joint-time order search (2-opt + Or-opt over the IK of the stroke ends) on 200 random
   strokes, against the task-space nearest-neighbour order of the same strokes; the IK of the
   400 stroke ends is timed on its own. Prints the travel times of the input, nearest and
   joint-time orders.

Usage: ``python scripts/bench_sources.py [--repeat 20]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from sawyer_trace import stroke_order
from sawyer_trace.model import load_sawyer
from sawyer_trace.paths import build_task_path
from sawyer_trace.paths.order import nearest_order
from sawyer_trace.pipeline import plan_task_path
from sawyer_trace.resources import resolve_data_path
from sawyer_trace.scenario import IKConfig, load_scenario

REPO = Path(__file__).resolve().parents[1]


def _median_seconds(work, repeat: int) -> float:
    work()  # warm up (imports, caches, first allocation)
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _line(name: str, t_full: float, t_base: float, base: str) -> None:
    print(f"  {name}: {t_full * 1e3:.1f} ms; baseline ({base}) {t_base * 1e3:.2f} ms; ratio {t_full / t_base:.1f}x")


def bench_svg(repeat: int) -> None:
    import svgelements as se

    loaded = load_scenario(REPO / "scenes" / "svg-logo.toml")
    svg = resolve_data_path(loaded.scenario.source.svg, loaded.base_dir)
    from sawyer_trace.scenario import scenario_from_dict, scenario_to_dict

    as_input = scenario_to_dict(loaded.scenario)
    as_input["source"]["order"] = "input"
    input_scenario = scenario_from_dict(as_input, base_dir=loaded.base_dir)

    def baseline():
        points = []
        for element in se.SVG.parse(str(svg)).elements():
            if isinstance(element, se.Shape):
                for segment in se.Path(element).segments():
                    if not isinstance(segment, se.Move):
                        points.append(segment.npoint(np.linspace(0, 1, 64)))
        return points

    path = plan_task_path(loaded.scenario).task_path
    t_base = _median_seconds(baseline, repeat)
    t_full = _median_seconds(lambda: plan_task_path(loaded.scenario), repeat)
    t_input = _median_seconds(lambda: build_task_path(input_scenario, loaded.base_dir), repeat)
    print(f"svg {svg.name} -> {len(path)} waypoints on {path.n_segments} strokes")
    _line("plan_task_path (order joint_time)", t_full, t_base, "svgelements parse + 64 points a segment")
    _line("build_task_path (order input)", t_input, t_base, "same")


def bench_text(repeat: int) -> None:
    from HersheyFonts import HersheyFonts

    loaded = load_scenario(REPO / "scenes" / "text.toml")
    source = loaded.scenario.source

    font = HersheyFonts()  # loaded once, as the source caches its fonts
    font.load_default_font(source.font.name)
    font.normalize_rendering(source.font.size)

    def baseline():
        return list(font.strokes_for_text(source.text))

    path = plan_task_path(loaded.scenario).task_path
    t_base = _median_seconds(baseline, repeat)
    t_full = _median_seconds(lambda: plan_task_path(loaded.scenario), repeat)
    print(f"text {source.text!r} ({source.font.name}) -> {len(path)} waypoints on {path.n_segments} strokes")
    _line("plan_task_path (order joint_time)", t_full, t_base, "hershey-fonts strokes_for_text")


def random_strokes(count: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    strokes = []
    for _ in range(count):
        a = np.array([rng.uniform(0.45, 0.8), rng.uniform(-0.25, 0.25), 0.1])
        d = rng.normal(size=2)
        d = 0.03 * d / np.linalg.norm(d)
        strokes.append(np.array([a, a + np.r_[d, 0.0]]))
    return strokes


def bench_order(repeat: int, count: int = 200) -> None:
    robot = load_sawyer()
    strokes = random_strokes(count)
    closed = np.zeros(count, dtype=bool)
    start = np.array([0.6, 0.0, 0.3])
    quat = np.array([0.0, 0.0, 1.0, 0.0])
    arm = [robot.joint_names.index(n) for n in robot.arm_joint_names]
    vmax = np.asarray(robot.velocity_limits)[arm]
    started = time.perf_counter()
    ends, q_start, _ = stroke_order.end_configurations(robot, strokes, quat, IKConfig(), start)
    t_ik = time.perf_counter() - started
    near = nearest_order(strokes, list(closed), start)

    def search():
        return stroke_order.search(ends, closed, vmax, q_start, candidates=[(near.order, near.reverse)])

    t_base = _median_seconds(lambda: nearest_order(strokes, list(closed), start), max(3, repeat // 4))
    t_search = _median_seconds(search, max(3, repeat // 4))
    order, reverse, time_joint = search()
    matrix = stroke_order.travel_matrix(ends, vmax, q_start)
    time_near = stroke_order.tour_time(matrix, near.order, near.reverse)
    time_input = stroke_order.tour_time(matrix, np.arange(count), np.zeros(count, dtype=bool))
    print(f"stroke order, {count} random strokes: estimated travel input {time_input:.2f} s, nearest "
          f"{time_near:.2f} s, joint_time {time_joint:.2f} s ({time_joint / time_input:.1%} of input, "
          f"{time_joint / time_near:.1%} of nearest)")
    print(f"  IK of the {2 * count} stroke ends: {t_ik * 1e3:.0f} ms (once)")
    _line("joint-time search (target <= 1 s)", t_search, t_base, "task-space nearest neighbour")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20, help="timed runs of each (default: 20)")
    args = parser.parse_args()
    bench_svg(args.repeat)
    bench_text(args.repeat)
    bench_order(args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
