"""Benchmark: image file -> task-space waypoints for the demo coins scenario.

Measures ``build_task_path`` for ``scenes/coins.toml`` (read, segment, sub-pixel boundaries,
map, orient, resample, order, compose) against a baseline measured in the same run: the
bare minimum any boundary tracer does with the same file, ``cv2.imread`` + Otsu threshold
+ ``cv2.findContours``. Prints the median of each and their ratio.

Usage: ``python scripts/bench_paths.py [--repeat 50]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import cv2

from sawyer_trace.paths import build_task_path
from sawyer_trace.resources import resolve_data_path
from sawyer_trace.scenario import load_scenario


def _median_seconds(work, repeat: int) -> float:
    work()  # warm up (imports, caches, first allocation)
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=50, help="timed runs of each (default: 50)")
    args = parser.parse_args()

    loaded = load_scenario("coins")  # the embedded scenes/coins.toml
    image = resolve_data_path(loaded.scenario.source.image, loaded.base_dir)

    def baseline():
        grey = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
        _, mask = cv2.threshold(grey, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        return cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0]

    def pipeline():
        return build_task_path(loaded.scenario, loaded.base_dir)

    path = pipeline()
    contours = baseline()
    t_base = _median_seconds(baseline, args.repeat)
    t_full = _median_seconds(pipeline, args.repeat)
    print(f"image {image.name} -> {len(path)} waypoints on {path.n_segments} boundaries "
          f"(baseline finds {len(contours)} contours)")
    print(f"baseline  imread + Otsu + findContours : {t_base * 1e3:8.3f} ms (median of {args.repeat})")
    print(f"pipeline  build_task_path (coins)      : {t_full * 1e3:8.3f} ms (median of {args.repeat})")
    print(f"ratio pipeline / baseline              : {t_full / t_base:8.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
