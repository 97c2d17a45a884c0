"""Benchmark: what recording costs, against baselines measured in the same run.

The plan and the plant of a scenario (default: the circle) are built once. Then, interleaved over
several trials:

* MCAP: closed-loop steps/s of ``sawyer_trace.sim.simulate`` with the metrics subscriber alone, and
  with the metrics plus :class:`~sawyer_trace.record.mcap.McapRecorder` (file closed inside the timing).
  Printed: both medians and their ratio (target: MCAP on / off >= 0.90).
* Video: the states of one closed-loop run are kept; then frames/s of
  :class:`~sawyer_trace.record.video.VideoRecorder` on them (render, trail, target, H.264 encode and MP4
  mux), against the bare renderer (``mjv_updateScene`` + ``mjr_render`` + ``mjr_readPixels`` of the same
  frames, no encoding).

    python scripts/bench_record.py [SCENARIO] [--trials 5] [--width 640 --height 480] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import time
from pathlib import Path

import mujoco

from sawyer_trace.metrics import RunMetrics
from sawyer_trace.record.mcap import McapRecorder, annotated_source_image
from sawyer_trace.record.sampling import RateSelector
from sawyer_trace.record.video import OffscreenRenderer, VideoRecorder
from sawyer_trace.runner import prepare_run
from sawyer_trace.scenario import load_scenario
from sawyer_trace.sim import simulate


class _Keep:
    """A subscriber that keeps every chunk (for replaying the run into the video recorder)."""

    def __init__(self):
        self.chunks = []

    def on_start(self, context): ...

    def on_chunk(self, chunk):
        self.chunks.append(chunk)

    def on_event(self, event): ...

    def on_finish(self, outcome): ...


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="circle")
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args()
    loaded = load_scenario(args.scenario, args.overrides)
    scenario = loaded.scenario
    setup = prepare_run(loaded)
    robot, plan, plant, context = setup.robot, setup.plan, setup.plant, setup.context
    output = dataclasses.replace(scenario.output, video=False, width=args.width, height=args.height)
    source_image = annotated_source_image(scenario)
    tmp = Path(tempfile.mkdtemp(prefix="bench_record_"))

    def closed_loop(with_mcap: bool) -> tuple[float, int]:
        metrics = RunMetrics(joint_names=robot.joint_names, effort_limits=robot.effort_limits)
        subscribers = [metrics]
        recorder = None
        if with_mcap:
            recorder = McapRecorder(tmp / "run.mcap", output, scenario, source_image=source_image)
            subscribers.append(recorder)
        start = time.perf_counter()
        outcome = simulate(plant, plan, scenario.control, scenario.sim, context, subscribers)
        if recorder is not None:
            recorder.close(metrics.summary(0.0))
        return time.perf_counter() - start, outcome.steps

    closed_loop(True)  # warm-up (imports, first-call costs)
    on, off = [], []
    for _ in range(args.trials):
        for flag, sink in ((False, off), (True, on)):
            wall, steps = closed_loop(flag)
            sink.append(steps / wall)
    size = (tmp / "run.mcap").stat().st_size
    ratio = statistics.median(on) / statistics.median(off)
    print(f"scenario {scenario.name}: {steps} steps ({steps * plant.timestep:.2f} s simulated), "
          f"{args.trials} trials, run.mcap {size / 1e6:.2f} MB")
    print(f"closed loop, MCAP off: {statistics.median(off):10.0f} steps/s (median)")
    print(f"closed loop, MCAP on:  {statistics.median(on):10.0f} steps/s (median)")
    print(f"MCAP on / off: {ratio:.3f}  (target >= 0.90)")

    keep = _Keep()
    simulate(plant, plan, scenario.control, scenario.sim, context, [keep])
    video_output = dataclasses.replace(output, video=True)
    bare, full = [], []
    frames = 0
    for _ in range(max(1, args.trials // 2)):
        renderer = OffscreenRenderer(plant.model, args.width, args.height, video_output.camera,
                                     shadows=video_output.shadows, multisamples=video_output.multisamples)
        data = mujoco.MjData(plant.model)
        rows = RateSelector(video_output.fps)
        frames = 0
        start = time.perf_counter()
        for chunk in keep.chunks:
            for k in rows.select(chunk.time):
                data.qpos[:] = chunk.qpos[k]
                mujoco.mj_kinematics(plant.model, data)
                mujoco.mj_camlight(plant.model, data)
                renderer.update(data)
                renderer.render()
                frames += 1
        bare.append(frames / (time.perf_counter() - start))
        renderer.close()
        recorder = VideoRecorder(tmp / "video.mp4", video_output, progress=False)
        start = time.perf_counter()
        recorder.on_start(context)
        for chunk in keep.chunks:
            recorder.on_chunk(chunk)
        recorder.close({})
        full.append(frames / (time.perf_counter() - start))
    print(f"video {args.width}x{args.height}, {frames} frames at {video_output.fps:g} fps "
          f"(shadows {video_output.shadows}, multisamples {video_output.multisamples}):")
    print(f"bare render (no encoding): {statistics.median(bare):7.1f} frames/s (median)")
    print(f"video recorder (render, trail, H.264, MP4): {statistics.median(full):7.1f} frames/s (median)")
    print(f"video recorder / bare render: {statistics.median(full) / statistics.median(bare):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
