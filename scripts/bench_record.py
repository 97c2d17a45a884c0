"""Benchmark: what recording costs, against baselines measured in the same run.

The plan and the plant of a scenario (default: the circle) are built once. Then, interleaved over
several trials:

* MCAP: closed-loop steps/s of ``sawyer_trace.sim.simulate`` with the metrics subscriber alone, and
  with the metrics plus :class:`~sawyer_trace.record.mcap.McapRecorder` (file closed inside the timing),
  recording where it records by default (``where="auto"``: a forked process where it can) and, for
  comparison, on the loop's thread (``"loop"``) and on a thread of its own (``"thread"``).
  Printed: the file's bytes per simulated second, the medians and the ratios (target: MCAP on / off >= 0.90),
  the median of the trials' own on / off ratios, the CPU time per simulated second of each (steadier than the
  wall clock on a shared host), and how long each run goes on after MuJoCo's last chunk (the loop's backlog of
  metrics and recording).
* Video: the states of one closed-loop run are kept; then frames/s, from the first state to the closed
  MP4, of

  - the recorder as it was before issue 15 (``legacy``, re-implemented here: one process, render, the
    trail as up to 1000 line geoms rebuilt every frame, ``mjr_readPixels`` RGB, floor reflection on,
    H.264 encode and MP4 mux, frame after frame);
  - :class:`~sawyer_trace.record.video.VideoRecorder` (worker processes, the default count and one other:
    1, or 2 where the default is 1), with the floor reflection off (the default, with the static layer)
    and on (the full render);
  - the bare renderer (``mjv_updateScene`` + ``mjr_render`` + ``mjr_readPixels`` of the same frames, no
    trail, no encoding) for reference.

  Printed: medians and the ratio recorder / legacy (target >= 2).

    python scripts/bench_record.py [SCENARIO] [--trials 5] [--video-trials 1] [--width 640 --height 480]
                                   [--skip-mcap] [--no-video] [--spare-core] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from sawyer_trace.cores import available_cores
from sawyer_trace.metrics import RunMetrics
from sawyer_trace.names import TRAIL_RGBA
from sawyer_trace.record.mcap import McapRecorder
from sawyer_trace.record.sampling import ArcSelector, RateSelector
from sawyer_trace.record.video.compositor import TARGET_RADIUS, TARGET_RGBA
from sawyer_trace.record.video.gl import OffscreenRenderer
from sawyer_trace.record.video.h264 import H264Writer
from sawyer_trace.record.video.overlays import MAX_TRAIL_SEGMENTS
from sawyer_trace.record.video.pool import default_workers
from sawyer_trace.record.video.recorder import VideoRecorder
from sawyer_trace.runner import prepare_run
from sawyer_trace.scenario import load_scenario
from sawyer_trace.sim import Simulation, simulate


class _Keep:
    """A subscriber that keeps every chunk (for replaying the run into the video recorder)."""

    def __init__(self):
        self.chunks = []

    def on_start(self, context): ...

    def on_chunk(self, chunk):
        self.chunks.append(chunk)

    def on_event(self, event): ...

    def on_finish(self, outcome): ...


def _cpu() -> float:
    """CPU seconds of this process and of its children that have ended (the render workers)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def spare_core(closed_loop, trials: int) -> None:
    """MCAP off and in a forked process with the loop's two threads pinned to core 0 and the recording process
    to core 1: the recorder on a core of its own, as on a machine with one to spare (the loop on one core is
    slower than on two, so only the ratio carries over)."""
    import os

    from sawyer_trace.record import forked

    start = forked.ForkedRecorder.start

    def pinned_start(self, context):
        start(self, context)
        os.sched_setaffinity(self._process.pid, {1})

    everything = os.sched_getaffinity(0)
    forked.ForkedRecorder.start = pinned_start
    os.sched_setaffinity(0, {0})
    try:
        rates = {"off": [], "process": []}
        for _ in range(trials):
            for where in rates:
                wall, steps = closed_loop(where != "off", where)
                rates[where].append(steps / wall)
    finally:
        os.sched_setaffinity(0, everything)
        forked.ForkedRecorder.start = start
    off, on = statistics.median(rates["off"]), statistics.median(rates["process"])
    print(f"with a core to spare (loop on core 0, recording process on core 1): MCAP off {off:.0f} steps/s, "
          f"in a forked process {on:.0f} steps/s, on / off {on / off:.3f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="circle")
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--video-trials", type=int, default=1)
    parser.add_argument("--skip-mcap", action="store_true", help="only the video part")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--no-video", action="store_true", help="measure the MCAP part only")
    parser.add_argument("--spare-core", action="store_true",
                        help="also: MCAP off / in a forked process with the loop pinned to core 0 and the recording "
                             "process to core 1 (what a machine with a core to spare gives; Linux, 2+ cores)")
    args = parser.parse_args()
    loaded = load_scenario(args.scenario, args.overrides)
    scenario = loaded.scenario
    setup = prepare_run(loaded)
    robot, plan, plant, context = setup.robot, setup.plan, setup.plant, setup.context
    output = dataclasses.replace(scenario.output, video=False, width=args.width, height=args.height)
    tmp = Path(tempfile.mkdtemp(prefix="bench_record_"))

    def closed_loop(with_mcap: bool, where: str = "auto") -> tuple[float, int]:
        metrics = RunMetrics(joint_names=robot.joint_names, effort_limits=robot.effort_limits)
        subscribers = [metrics]
        recorder = None
        if with_mcap:
            recorder = McapRecorder(tmp / "run.mcap", output, scenario, where=where)
            subscribers.append(recorder)
        start, cpu = time.perf_counter(), time.process_time()
        outcome = simulate(plant, plan, scenario.control, scenario.sim, context, subscribers)
        if recorder is not None:
            recorder.close(metrics.summary(0.0))
        end = time.perf_counter()
        cpu_seconds[where if with_mcap else "off"].append(time.process_time() - cpu)
        tails[where if with_mcap else "off"].append(end - last_chunk_end[0])
        return end - start, outcome.steps

    # when MuJoCo ended its last chunk: what the run takes after it is the caller's backlog (metrics, recording)
    last_chunk_end = [0.0]
    execute = Simulation.execute

    def timed_execute(self, chunk_plan, initial):
        result = execute(self, chunk_plan, initial)
        last_chunk_end[0] = time.perf_counter()
        return result

    Simulation.execute = timed_execute

    places = ("auto", "loop", "thread", "process")
    cpu_seconds: dict[str, list[float]] = {where: [] for where in ("off", *places)}
    tails: dict[str, list[float]] = {where: [] for where in ("off", *places)}
    if not args.skip_mcap:
        closed_loop(True)  # warm-up (imports, first-call costs)
        rates: dict[str, list[float]] = {where: [] for where in ("off", *places)}
        for _ in range(args.trials):
            for where in rates:
                wall, steps = closed_loop(where != "off", where)
                rates[where].append(steps / wall)
        size = (tmp / "run.mcap").stat().st_size
        median = {where: statistics.median(r) for where, r in rates.items()}
        print(f"scenario {scenario.name}: {steps} steps ({steps * plant.timestep:.2f} s simulated), "
              f"{args.trials} trials, run.mcap {size / 1e6:.2f} MB, {size / (steps * plant.timestep) / 1e3:.1f} kB per "
              f"simulated second (video off)")
        print(f"closed loop, MCAP off: {median['off']:10.0f} steps/s (median)")
        labels = {"auto": f"MCAP on (default, here {McapRecorder(tmp / 'x', output, scenario).resolved_where()!r})",
                  "loop": "MCAP on the loop's thread", "thread": "MCAP on a thread of its own",
                  "process": "MCAP in a forked process"}
        for where in places:
            print(f"closed loop, {labels[where]}: {median[where]:10.0f} steps/s (median), "
                  f"on / off {median[where] / median['off']:.3f}")
        print(f"MCAP on / off: {median['auto'] / median['off']:.3f}  (target >= 0.90)")
        paired = statistics.median(on / off for on, off in zip(rates["auto"], rates["off"]))
        print(f"MCAP on / off, the median of the {args.trials} trials' own ratios (each off run next to its on "
              f"run; steadier when the host's speed drifts): {paired:.3f}")
        simulated = steps * plant.timestep
        cpu = {k: statistics.median(v[1:] if len(v) > 1 else v) for k, v in cpu_seconds.items()}
        print("CPU of this process (all threads; not the recording process) per simulated second: "
              + ", ".join(f"{where} {1e3 * cpu[where] / simulated:.1f} ms" for where in cpu))
        print("after MuJoCo's last chunk, until the file is closed (median; the loop's backlog): "
              + ", ".join(f"{where} {1e3 * statistics.median(v[1:] if len(v) > 1 else v):.0f} ms"
                          for where, v in tails.items() if v))
        if args.spare_core:
            spare_core(closed_loop, args.trials)
    if args.no_video:
        return 0


    keep = _Keep()
    simulate(plant, plan, scenario.control, scenario.sim, context, [keep])
    video_output = dataclasses.replace(output, video=True)
    frames = len(RateSelector(video_output.fps).select(np.concatenate([c.time for c in keep.chunks])))

    def bare() -> float:
        renderer = OffscreenRenderer(plant.model, args.width, args.height, video_output.camera,
                                     shadows=video_output.shadows, multisamples=video_output.multisamples)
        data = mujoco.MjData(plant.model)
        rows = RateSelector(video_output.fps)
        start = time.perf_counter()
        for chunk in keep.chunks:
            for k in rows.select(chunk.time):
                data.qpos[:] = chunk.qpos[k]
                mujoco.mj_kinematics(plant.model, data)
                mujoco.mj_camlight(plant.model, data)
                renderer.update(data)
                renderer.render()
        wall = time.perf_counter() - start
        renderer.close()
        return frames / wall

    def legacy() -> float:
        """The recorder before issue 15, frame after frame in this process (its code, re-implemented)."""
        start = time.perf_counter()
        renderer = OffscreenRenderer(plant.model, args.width, args.height, video_output.camera,
                                     shadows=video_output.shadows, multisamples=video_output.multisamples)
        writer = H264Writer(tmp / "legacy.mp4", args.width, args.height, video_output.fps, video_output.crf)
        data = mujoco.MjData(plant.model)
        rows, keep_trail, trail = RateSelector(video_output.fps), ArcSelector(video_output.trace_spacing), []
        rgba = np.array(TRAIL_RGBA, dtype=np.float32)
        for chunk in keep.chunks:
            kept = keep_trail.select(chunk.ee_pos)
            cursor = 0
            for k in rows.select(chunk.time).tolist():
                upto = int(np.searchsorted(kept, k, side="right"))
                trail.extend(chunk.ee_pos[kept[cursor:upto]])
                cursor = upto
                data.qpos[:] = chunk.qpos[k]
                mujoco.mj_kinematics(plant.model, data)
                mujoco.mj_camlight(plant.model, data)
                renderer.update(data)
                points = trail + [chunk.ee_pos[k]]
                stride = max(1, math.ceil((len(points) - 1) / MAX_TRAIL_SEGMENTS))
                points = points[::stride] + ([points[-1]] if (len(points) - 1) % stride else [])
                for a, b in zip(points[:-1], points[1:]):
                    if not renderer.add_line(a, b, rgba):
                        break
                renderer.add_sphere(chunk.target_pos[k], TARGET_RADIUS, TARGET_RGBA)
                writer.write(renderer.render())
            trail.extend(chunk.ee_pos[kept[cursor:]])
        writer.close()
        renderer.close()
        return frames / (time.perf_counter() - start)

    def recorder(workers: int, reflections: bool) -> float:
        out = dataclasses.replace(video_output, reflections=reflections)
        start = time.perf_counter()
        video = VideoRecorder(tmp / "video.mp4", out, progress=False, workers=workers)
        video.on_start(context)
        for chunk in keep.chunks:
            video.on_chunk(chunk)
        video.on_finish(outcome)
        video.close({})
        return frames / (time.perf_counter() - start)

    outcome = simulate(plant, plan, scenario.control, scenario.sim, context, [])
    workers = default_workers()
    other = 2 if workers == 1 else 1  # the other worker count, for comparison
    runs = {"legacy": legacy, "bare": bare,
            f"recorder, {workers} workers": lambda: recorder(workers, False),
            f"recorder, {other} workers": lambda: recorder(other, False),
            f"recorder, {workers} workers, reflection on": lambda: recorder(workers, True)}
    rates: dict[str, list[float]] = {name: [] for name in runs}
    per_cpu: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(max(1, args.video_trials)):
        for name, run in runs.items():
            before = _cpu()
            rates[name].append(run())
            per_cpu[name].append(frames / (_cpu() - before))
    med = {name: statistics.median(v) for name, v in rates.items()}
    cpu = {name: statistics.median(v) for name, v in per_cpu.items()}
    print(f"video {args.width}x{args.height}, {frames} frames at {video_output.fps:g} fps "
          f"(shadows {video_output.shadows}, multisamples {video_output.multisamples}), "
          f"{available_cores()} cores, median of {max(1, args.video_trials)}:")
    for name in runs:
        print(f"  {name + ':':42s} {med[name]:7.1f} frames/s wall, {cpu[name]:7.1f} frames per CPU-second "
              "(this process and its workers)")
    ratio = med[f"recorder, {workers} workers"] / med["legacy"]
    print(f"video recorder / legacy recorder: {ratio:.2f}  (target >= 2); per CPU-second: "
          f"{cpu[f'recorder, {workers} workers'] / cpu['legacy']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
