"""Long runs in bounded memory: a 10-minute simulated drawing with recordings on.

The drawing is the embedded ``circle`` scenario turned into a 40-turn Archimedean spiral (radius
1 cm to 10 cm, about 13.8 m of line) traced slowly enough for the whole run (approach, spiral,
settle) to take about 600 s of simulated time. Recorded: ``run.mcap`` (default rates) and the
plots; the video is off unless ``--video`` (18 000 software-rendered frames dominate the wall
time). Printed:

* wall time of the first and of the second half of the simulated time, and their ratio
  (second / first: the per-step cost stays flat when it is about 1; the issue asks >= 0.9 of the
  speed, i.e. ``first / second >= 0.9``);
* the same two halves of a baseline run in the same process with nothing recorded, and the
  recording's cost as a ratio against it;
* resident memory at the start, middle and end of the simulation, and the peak of the recorded
  run (``getrusage``; it runs first, in a fresh process), which must stay under 1.5 GB;
* the size of ``run.mcap``.

Usage: ``python scripts/bench_long.py [--turns 40] [--duration 600] [--video] [--no-baseline] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

from sawyer_trace.paths import build_task_path
from sawyer_trace.runner import run_scenario
from sawyer_trace.scenario import load_scenario


class HalfTimer:
    """A simulation subscriber: wall time spent up to the middle of the simulated time and after it."""

    def __init__(self):
        self.middle = self.duration = None
        self.start = self.split = self.end = None

    def on_start(self, context) -> None:
        self.duration = float(context.plan.trajectory.duration) + float(context.scenario.sim.settle_time)
        self.middle = self.duration / 2
        self.rss = [rss_mb()]  # resident memory at the start, the middle and the end of the simulation
        self.peak_before = peak_rss_mb()  # the peak of the planning
        self.start = time.perf_counter()
        self.cpu = [time.process_time()]  # CPU time of this process: less moved by other jobs on the machine

    def on_chunk(self, chunk) -> None:
        if self.split is None and float(chunk.time[-1]) >= self.middle:
            self.split = time.perf_counter()
            self.cpu.append(time.process_time())
            self.rss.append(rss_mb())

    def on_event(self, event) -> None: ...

    def on_finish(self, outcome) -> None:
        self.end = time.perf_counter()
        self.cpu.append(time.process_time())
        self.rss.append(rss_mb())
        self.peak_during = peak_rss_mb()

    def halves(self) -> tuple[float, float]:
        return self.split - self.start, self.end - self.split

    def cpu_halves(self) -> tuple[float, float]:
        return self.cpu[1] - self.cpu[0], self.cpu[2] - self.cpu[1]


def spiral_overrides(turns: float, speed: float, max_time: float, video: bool, record: bool) -> list[str]:
    sets = ["source.kind=\"spiral\"", f"source.shape.turns={turns}", "source.shape.radius=0.1",
            "source.shape.inner_radius=0.01", "source.shape.centre=[0.6, 0.0, 0.2]", f"trajectory.trace_speed={speed}",
            f"sim.max_time={max_time}", "name=\"long-spiral\""]
    sets.append(f"output.video={'true' if video and record else 'false'}")
    if not record:
        sets += ["output.mcap=false", "output.plots=false"]
    return sets


def rss_mb() -> float:
    """Resident memory of this process now (MB), from /proc (0 where there is none)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux


def run(overrides: list[str], out: Path, record: bool):
    loaded = load_scenario("circle", overrides)
    length = build_task_path(loaded.scenario, loaded.base_dir).length(trace_only=True)
    timer = HalfTimer()
    started = time.perf_counter()
    result = run_scenario(loaded, out, progress=False, record=record, extra_subscribers=[timer])
    total = time.perf_counter() - started
    return result, timer, timer.duration, length, total


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--turns", type=float, default=40.0, help="spiral turns (default 40)")
    parser.add_argument("--duration", type=float, default=600.0, help="simulated seconds wanted (default 600)")
    parser.add_argument("--video", action="store_true", help="record video.mp4 too (slow: software rendering)")
    parser.add_argument("--no-baseline", action="store_true", help="skip the run with nothing recorded")
    parser.add_argument("--keep", type=Path, help="write the recordings here instead of a temporary folder")
    args = parser.parse_args()

    probe = load_scenario("circle", spiral_overrides(args.turns, 0.05, 1e6, False, False))
    length = build_task_path(probe.scenario, probe.base_dir).length(trace_only=True)
    speed = length / (args.duration - 1.5)  # the approach, hovers and settle take the other ~1.5 s
    max_time = args.duration * 1.2
    folder = args.keep or Path(tempfile.mkdtemp(prefix="bench-long-"))
    rows = []
    try:
        for label, record in ([("recorded", True)] + ([] if args.no_baseline else [("baseline", False)])):
            out = folder / label
            result, timer, duration, length, total = run(
                spiral_overrides(args.turns, speed, max_time, args.video, record), out, record)
            first, second = timer.halves()
            cpu1, cpu2 = timer.cpu_halves()
            rows.append((label, first, second, cpu1, cpu2))
            if record:
                recorded_peak = peak_rss_mb()  # the process's peak after the recorded run (it runs first)
            print(f"{label}: {duration:.1f} s simulated ({length:.2f} m traced at {speed * 1000:.1f} mm/s, "
                  f"{result.summary['sim']['steps']} steps, ok={result.outcome.ok}); wall: first half {first:.2f} s, "
                  f"second half {second:.2f} s, speed ratio first/second {first / second:.3f} (CPU {cpu1:.2f} s / "
                  f"{cpu2:.2f} s: {cpu1 / cpu2:.3f}); whole run with planning "
                  f"and closing {total:.1f} s; RSS at start/middle/end of the simulation "
                  f"{'/'.join(f'{m:.0f}' for m in timer.rss)} MB; peak RSS by the start of the simulation "
                  f"{timer.peak_before:.0f} MB, by its end {timer.peak_during:.0f} MB; "
                  f"peak RSS so far {peak_rss_mb():.0f} MB")
            if record:
                mcap = out / "run.mcap"
                if mcap.exists():
                    print(f"  run.mcap {mcap.stat().st_size / 1e6:.1f} MB; files: "
                          + ", ".join(str(p.relative_to(out)) for p in result.files))
        if len(rows) == 2:
            (_, a1, a2, c1, c2), (_, b1, b2, d1, d2) = rows
            print(f"recording cost: {(a1 + a2) / (b1 + b2):.2f}x the baseline's wall time "
                  f"(first half {a1 / b1:.2f}x, second half {a2 / b2:.2f}x); CPU time {(c1 + c2) / (d1 + d2):.2f}x "
                  f"(first half {c1 / d1:.2f}x, second half {c2 / d2:.2f}x)")
        peak = recorded_peak
        ratio = rows[0][1] / rows[0][2]
        print(f"peak RSS of the recorded run {peak:.0f} MB (limit 1536 MB: {'ok' if peak <= 1536 else 'OVER'}); "
              f"recorded speed ratio first/second half {ratio:.3f} (>= 0.9: {'ok' if ratio >= 0.9 else 'NO'})")
    finally:
        if args.keep is None:
            shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
