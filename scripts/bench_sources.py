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

4. (issue 23, ``--scale``) ordering at scale: ``joint_time`` order of 1k, 10k and 100k random short strokes
   (IK at the ends, search), each in a child process: its time and peak RSS, the RSS of a child that only
   loads the robot and makes the strokes measured beside it, against the budgets (10k <= 5 s and <= 500 MB,
   100k <= 60 s); and on 1k the full-matrix search of before, timed in the same run;
5. (``--scale``) pen-up travel against greedy nearest neighbour + 2-opt in task space (the method of vpype's
   ``linesort``, written here), on the same 1k and 10k strokes: task-space pen-up distance and estimated
   joint-space travel time of each order;
6. (``--run``) a 2,000-stroke SVG through ``sawyer-trace run`` (video off) in a child process: its peak RSS
   and the stage times of its summary.json.

Usage: ``python scripts/bench_sources.py [--repeat 20] [--scale] [--run] [--sizes 1000,10000,100000]``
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


# ------------------------------------------------------------------------------------------ issue 23

TOOL_DOWN = np.array([0.0, 0.0, 1.0, 0.0])
START = np.array([0.6, 0.0, 0.3])


def _child(code: str) -> dict:
    """Run ``code`` (which prints one JSON line, ``peak_mb`` its own peak RSS) in a fresh interpreter."""
    import json
    import subprocess

    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    return json.loads(result.stdout.strip().splitlines()[-1])


_SETUP = """
import json, resource, sys, time
import numpy as np
sys.path.insert(0, {scripts!r})
from bench_sources import random_strokes, TOOL_DOWN, START
from sawyer_trace.model import load_sawyer
from sawyer_trace.scenario import IKConfig
robot = load_sawyer()
arm = [robot.joint_names.index(n) for n in robot.arm_joint_names]
vmax = np.asarray(robot.velocity_limits)[arm]
strokes = random_strokes({count})
"""


def _order_child(count: int, only_setup: bool, compiled: bool = False) -> dict:
    """The order of ``count`` random strokes in a fresh interpreter: wall and CPU seconds (user + sys) of the
    order alone, the peak RSS; ``compiled``: ``ik.compiled = true`` (its kernels loaded first, outside the time)."""
    code = _SETUP.format(scripts=str(REPO / "scripts"), count=count)
    if only_setup:
        code += "print(json.dumps({'peak_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))"
    else:
        code += f"""
import hashlib
from sawyer_trace.stroke_order import joint_time_order
config = IKConfig(compiled={compiled})
if {compiled}:  # numba's cache loaded (or the kernels compiled) before the clock starts
    joint_time_order(robot, strokes[:3], [False] * 3, TOOL_DOWN, config, vmax, START, START)
def cpu():
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime
t, c = time.perf_counter(), cpu()
r = joint_time_order(robot, strokes, [False] * len(strokes), TOOL_DOWN, config, vmax, START, START)
print(json.dumps({{"seconds": time.perf_counter() - t, "cpu": cpu() - c, "travel": r.travel_time,
                  "input": r.input_time, "order": hashlib.sha1(r.order.tobytes() + r.reverse.tobytes()).hexdigest(),
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
"""
    return _child(code)


def pen_up_distance(strokes: list[np.ndarray], order: np.ndarray, reverse: np.ndarray, start: np.ndarray) -> float:
    """Task-space pen-up travel (m): from ``start`` to the first stroke, then from each stroke's end to the next."""
    firsts = np.array([strokes[i][-1 if r else 0] for i, r in zip(order, reverse)])
    lasts = np.array([strokes[i][0 if r else -1] for i, r in zip(order, reverse)])
    return float(np.linalg.norm(firsts[0] - start) + np.linalg.norm(firsts[1:] - lasts[:-1], axis=1).sum())


def vpype_like(strokes: list[np.ndarray], start: np.ndarray, passes: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Greedy nearest neighbour over the stroke ends (either end, the stroke flipped when entered at its last
    point) from ``start``, then 2-opt passes on the task-space pen-up distance: what vpype's ``linesort``
    (with its two-opt option) does, written here from its description."""
    from scipy.spatial import cKDTree

    k = len(strokes)
    ends = np.array([[s[0], s[-1]] for s in strokes]).reshape(2 * k, 3)
    tree = cKDTree(ends)
    free = np.ones(k, dtype=bool)
    order, reverse = np.empty(k, dtype=np.int64), np.zeros(k, dtype=bool)
    position = np.asarray(start, dtype=float)
    for step in range(k):
        ask = 8
        while True:
            _, idx = tree.query(position, k=min(ask, 2 * k))
            alive = [int(i) for i in np.atleast_1d(idx) if free[int(i) // 2]]
            if alive:
                break
            ask *= 4
        node = alive[0]
        stroke, end = divmod(node, 2)
        order[step], reverse[step] = stroke, end == 1
        free[stroke] = False
        position = ends[2 * stroke + (0 if end == 1 else 1)]
    # 2-opt: reverse the run i..j when the two moves it replaces are longer than the two it makes
    for _ in range(passes):
        improved = False
        for i in range(k):
            s = np.where(reverse[:, None], ends[2 * order + 1], ends[2 * order])
            e = np.where(reverse[:, None], ends[2 * order], ends[2 * order + 1])
            prev = e[i - 1] if i > 0 else start
            j = np.arange(i, k)
            has_next = j + 1 < k
            nxt = s[np.minimum(j + 1, k - 1)]
            old = np.linalg.norm(s[i] - prev) + np.where(has_next, np.linalg.norm(nxt - e[j], axis=1), 0.0)
            new = np.linalg.norm(e[j] - prev, axis=1) + np.where(has_next, np.linalg.norm(nxt - s[i], axis=1), 0.0)
            best = int(np.argmin(new - old))
            if new[best] - old[best] < -1e-12:
                jj = i + best
                order[i:jj + 1] = order[i:jj + 1][::-1].copy()
                reverse[i:jj + 1] = ~reverse[i:jj + 1][::-1]
                improved = True
        if not improved:
            break
    return order, reverse


def bench_scale(sizes: list[int]) -> None:
    import os

    from sawyer_trace.paths import tour
    from sawyer_trace.stroke_order import end_configurations, joint_time_order

    print("stroke order at scale (issue 23): joint_time order of N random 3 cm strokes, each N in a child process; "
          f"load average {os.getloadavg()[0]:.1f} at the start")
    for count in sizes:
        base = _order_child(count, only_setup=True)
        budget = {10_000: (5.0, 500.0), 100_000: (60.0, None)}.get(count)
        note = "" if budget is None else (f" (budget {budget[0]:g} s" + (f", {budget[1]:g} MB" if budget[1] else "")
                                          + ")")
        orders = []
        for compiled in (False, True):
            got = _order_child(count, only_setup=False, compiled=compiled)
            orders.append(got["order"])
            extra = got["peak_mb"] - base["peak_mb"]
            print(f"  {count:>6} strokes, ik.compiled = {str(compiled).lower():5}: {got['seconds']:.2f} s wall, "
                  f"{got['cpu']:.2f} s CPU, peak RSS {got['peak_mb']:.0f} MB ({extra:+.0f} MB over the robot and "
                  f"the strokes alone, {base['peak_mb']:.0f} MB){note}; estimated travel {got['travel']:.2f} s "
                  f"(input order {got['input']:.1f} s)")
        print(f"  {count:>6} strokes: the same order with and without the compiled IK: {orders[0] == orders[1]}")
    robot = load_sawyer()
    arm = [robot.joint_names.index(n) for n in robot.arm_joint_names]
    vmax = np.asarray(robot.velocity_limits)[arm]
    for count in [c for c in sizes if c <= 10_000]:
        strokes = random_strokes(count)
        closed = np.zeros(count, dtype=bool)
        started = time.perf_counter()
        ours = joint_time_order(robot, strokes, list(closed), TOOL_DOWN, IKConfig(), vmax, START, START)
        t_ours = time.perf_counter() - started
        ends, q_start, _ = end_configurations(robot, strokes, TOOL_DOWN, IKConfig(), START)
        started = time.perf_counter()
        v_order, v_reverse = vpype_like(strokes, START, passes=10 if count <= 1000 else 2)
        t_vpype = time.perf_counter() - started
        v_time = tour.tour_cost(ends / vmax, q_start / vmax, v_order, v_reverse)
        mine = pen_up_distance(strokes, ours.order, ours.reverse, START)
        print(f"  pen-up travel, {count} strokes: joint_time order {mine:.2f} m, "
              f"estimated {ours.travel_time:.1f} s ({t_ours:.1f} s to order); greedy NN + 2-opt in task space "
              f"{pen_up_distance(strokes, v_order, v_reverse, START):.2f} m, estimated {v_time:.1f} s "
              f"({t_vpype:.1f} s); input order {pen_up_distance(strokes, np.arange(count), closed, START):.2f} m")
        if count <= 1000:
            near = nearest_order(strokes, list(closed), START)
            started = time.perf_counter()
            _, _, before = stroke_order.search(ends, closed, vmax, q_start, candidates=[(near.order, near.reverse)])
            t_before = time.perf_counter() - started
            print(f"  the full-matrix search of before on the same {count}: {t_before:.1f} s, estimated {before:.1f} s")


def bench_run(count: int = 2000) -> None:
    import json
    import resource
    import subprocess
    import tempfile

    rng = np.random.default_rng(23)
    with tempfile.TemporaryDirectory() as folder:
        svg = Path(folder) / "many.svg"
        lines = []
        for _ in range(count):  # 2-6 mm strokes in a 120 x 120 mm square
            x, y = rng.uniform(0, 120, 2)
            a = rng.uniform(0, 2 * np.pi)
            r = rng.uniform(2, 6)
            lines.append(f'<path d="M {x:.3f} {y:.3f} L {x + r * np.cos(a):.3f} {y + r * np.sin(a):.3f}"/>')
        svg.write_text('<svg xmlns="http://www.w3.org/2000/svg" width="120mm" height="120mm" viewBox="0 0 120 120">'
                       + "".join(lines) + "</svg>", encoding="utf-8")
        out = Path(folder) / "run"
        args = [sys.executable, "-m", "sawyer_trace.cli", "run", "svg-logo", "--quiet", "--out", str(out),
                "--set", f"source.svg={svg}", "--set", "mapping.fit=[0.12, 0.12]", "--set", "output.video=false",
                "--set", "sim.max_time=20000"]
        started = time.perf_counter()
        result = subprocess.run(args, capture_output=True, text=True, cwd=REPO, check=False)
        wall = time.perf_counter() - started
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        if result.returncode != 0:
            print(f"  the {count}-stroke run failed ({result.returncode}): {result.stderr[-2000:]}")
            return
        summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
        stages = ", ".join(f"{k} {v:.1f} s" for k, v in summary["stages_wall_s"].items())
        print(f"{count}-stroke SVG through `run` (video off): {wall:.0f} s, peak RSS {peak:.0f} MB (budget 1500 MB); "
              f"{summary['sim']['time_s']:.0f} s simulated; stages: {stages}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20, help="timed runs of each (default: 20)")
    parser.add_argument("--scale", action="store_true", help="ordering at scale and pen-up travel (issue 23)")
    parser.add_argument("--run", action="store_true", help="a 2,000-stroke SVG through run (issue 23)")
    parser.add_argument("--sizes", default="1000,10000,100000", help="stroke counts of --scale")
    args = parser.parse_args()
    if args.scale or args.run:
        if args.scale:
            bench_scale([int(v) for v in args.sizes.split(",")])
        if args.run:
            bench_run()
        return 0
    bench_svg(args.repeat)
    bench_text(args.repeat)
    bench_order(args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
