"""Benchmark: closed-loop steps per second against bare mj_step on the same model, in one run.

For a scenario (default: the coins example in trajectory mode), the plan and the plant (robot scene, tracing
surface, control actuators and sensors) are built once. Then, interleaved over several trials:

* closed loop: ``sawyer_trace.sim.simulate`` with the metrics subscriber (controller and metrics on,
  recorders off), plus the final metrics summary;
* bare: a Python loop of ``mujoco.mj_step`` on the same plant model for the same number of steps, holding
  the first configuration with constant controls.

Printed: the median steps/s of each, their ratio (target >= 0.9), the real-time factor of the
closed loop (simulated seconds per wall-clock second), and the CPU seconds of the loop's two threads:
the main thread (prepares the next chunk's controls, feeds the subscribers) and the one that runs
``mujoco.rollout``. The loop keeps up with MuJoCo while the main thread needs less than the rollout
thread; on a loaded machine these CPU times are steadier than the wall-clock rates.

    python scripts/bench_sim.py [SCENARIO] [--trials 5] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import mujoco

from sawyer_trace.metrics import RunMetrics
from sawyer_trace.runner import prepare_run
from sawyer_trace.scenario import load_scenario
from sawyer_trace.sim import Simulation, simulate


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="coins")
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args()
    loaded = load_scenario(args.scenario, args.overrides)
    scenario = loaded.scenario
    setup = prepare_run(loaded)
    robot, plan, plant, context = setup.robot, setup.plan, setup.plant, setup.context

    rollout_cpu = [0.0]
    execute = Simulation.execute

    def timed_execute(self, chunk_plan, initial):
        start = time.thread_time()
        try:
            return execute(self, chunk_plan, initial)
        finally:
            rollout_cpu[0] += time.thread_time() - start

    Simulation.execute = timed_execute
    main_cpu, thread_cpu = [], []

    def closed_loop() -> tuple[float, int, float]:
        metrics = RunMetrics(joint_names=robot.joint_names, effort_limits=robot.effort_limits)
        rollout_cpu[0] = 0.0
        start, cpu = time.perf_counter(), time.thread_time()
        outcome = simulate(plant, plan, scenario.control, scenario.sim, context, [metrics])
        metrics.summary(0.0)
        wall = time.perf_counter() - start
        main_cpu.append(time.thread_time() - cpu)
        thread_cpu.append(rollout_cpu[0])
        assert outcome.ok, outcome.reason
        return outcome.steps / wall, outcome.steps, outcome.time / wall

    def bare(steps: int) -> float:
        data = mujoco.MjData(plant.model)
        data.qpos[:] = plan.waypoint_q[0]
        start = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(plant.model, data)
        return steps / (time.perf_counter() - start)

    loop_rates, bare_rates, rtf = [], [], []
    for _ in range(args.trials):
        rate, steps, factor = closed_loop()
        loop_rates.append(rate)
        rtf.append(factor)
        bare_rates.append(bare(steps))
    loop, base = statistics.median(loop_rates), statistics.median(bare_rates)
    print(f"scenario {scenario.name}, {scenario.control.mode} mode, {scenario.control.law}: {steps} steps "
          f"({steps * plant.timestep:.1f} s simulated), median of {args.trials}")
    print(f"closed loop (controller + metrics): {loop:9.0f} steps/s")
    print(f"bare mj_step, same model:           {base:9.0f} steps/s")
    print(f"ratio closed loop / bare:           {loop / base:.2f}")
    print(f"real-time factor of the closed loop: {statistics.median(rtf):.0f}x")
    print(f"CPU of the loop's threads: main {statistics.median(main_cpu):.3f} s, rollout "
          f"{statistics.median(thread_cpu):.3f} s "
          f"(main / rollout {statistics.median(main_cpu) / statistics.median(thread_cpu):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
