"""Benchmark: a sweep of 8 circle variants, serial against every core, batched against the pool, Ray against local.

All in the same run, interleaved over ``--trials`` (medians printed), through the Python API
(``sawyer_trace.sweep.sweep``) with no output folder, so the figures are the engines' (worker start-up
included, file writing and plots not):

* **pool**: 8 trace-speed variants (each needs its own plan), ``jobs = 1`` (in this process) against
  ``jobs = cores`` (worker processes). Target: on 2 cores, <= 0.6x the serial time.
* **batching**: 8 gain variants (``control.natural_frequency``; they share one plan), one run per variant
  (``batch = "off"``) against one ``mujoco.rollout`` over the list of models (``batch = "auto"``), both
  serial and at ``jobs = cores``.
* **ray**: the trace-speed variants on a local Ray instance with ``cores`` CPUs: once cold (``ray.init``
  and ``ray.shutdown`` inside the timing, as ``sawyer-trace sweep --engine ray`` does), then on an instance
  already up; the per-variant overhead is (Ray on a running instance - local pool) / 8.

* **command line**: ``sawyer-trace sweep`` end to end in a subprocess (start-up, imports, the forkserver,
  writing the folders, results, report and plots), ``--jobs 1`` against ``--jobs cores``, trace speeds.

Every configuration's results (wall-clock keys aside) are checked equal to the serial ones.

    python scripts/bench_sweep.py [--trials 3] [--jobs N] [--no-ray] [--no-cli]
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sawyer_trace.sweep import sweep

SPEEDS = [0.06, 0.065, 0.07, 0.075, 0.08, 0.085, 0.09, 0.095]
GAINS = [12.0, 14.0, 16.0, 18.0, 20.0, 24.0, 28.0, 32.0]


def _timed(**kwargs) -> tuple[float, list[dict]]:
    started = time.perf_counter()
    rows = sweep("circle", **kwargs)
    return time.perf_counter() - started, [{k: v for k, v in r.items() if k != "id"} for r in rows]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=len(os.sched_getaffinity(0)))
    parser.add_argument("--no-ray", action="store_true", help="leave the Ray engine out")
    parser.add_argument("--no-cli", action="store_true", help="leave the command-line timings out")
    args = parser.parse_args()
    cores = args.jobs
    speed_grid = {"trajectory.trace_speed": SPEEDS}
    gain_grid = {"control.natural_frequency": GAINS}
    configs = {
        "speeds serial (jobs 1)": {"grid": speed_grid, "jobs": 1},
        f"speeds pool (jobs {cores})": {"grid": speed_grid, "jobs": cores},
        "gains serial, one run each": {"grid": gain_grid, "jobs": 1, "batch": "off"},
        "gains serial, batched": {"grid": gain_grid, "jobs": 1, "batch": "auto"},
        f"gains pool (jobs {cores}), one run each": {"grid": gain_grid, "jobs": cores, "batch": "off"},
        f"gains pool (jobs {cores}), batched": {"grid": gain_grid, "jobs": cores, "batch": "auto"},
    }
    if not args.no_ray:
        configs[f"speeds ray, cold (local instance, {cores} CPUs)"] = {"grid": speed_grid, "jobs": cores,
                                                                       "engine": "ray"}
    times: dict[str, list[float]] = {name: [] for name in configs}
    reference: dict[str, list[dict]] = {}
    for trial in range(args.trials):
        for name, kwargs in configs.items():
            wall, rows = _timed(**kwargs)
            times[name].append(wall)
            group = name.split()[0]
            if group not in reference:
                reference[group] = rows
            assert rows == reference[group], f"{name}: results differ from the first {group} configuration"
        print(f"trial {trial + 1}/{args.trials} done", flush=True)
    warm_name = f"speeds ray, instance up ({cores} CPUs)"
    init_s = None
    if not args.no_ray:
        import ray

        started = time.perf_counter()
        ray.init(num_cpus=cores, include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False)
        init_s = time.perf_counter() - started
        times[warm_name] = []
        for _ in range(args.trials):
            wall, rows = _timed(grid=speed_grid, jobs=cores, engine="ray")
            assert rows == reference["speeds"]
            times[warm_name].append(wall)
        ray.shutdown()

    if not args.no_cli:
        script = Path(sys.executable).with_name("sawyer-trace")
        grid = "trajectory.trace_speed=" + ",".join(map(str, SPEEDS))
        cli_names = {1: "command line, --jobs 1", cores: f"command line, --jobs {cores}"}
        for name in cli_names.values():
            times[name] = []
        with tempfile.TemporaryDirectory() as tmp:
            for trial in range(args.trials):
                csvs = []
                for jobs, name in cli_names.items():
                    out = Path(tmp) / f"{trial}-{jobs}"
                    started = time.perf_counter()
                    subprocess.run([str(script), "sweep", "circle", "--grid", grid, "--jobs", str(jobs), "--quiet",
                                    "--out", str(out)], check=True, capture_output=True)
                    times[name].append(time.perf_counter() - started)
                    csvs.append((out / "results.csv").read_bytes())
                assert csvs[0] == csvs[1], "command line: results.csv differs between --jobs 1 and --jobs cores"

    med = {name: statistics.median(values) for name, values in times.items()}
    width = max(map(len, med))
    print(f"\n8 circle variants, {cores} jobs, medians of {args.trials} trials (wall s)")
    for name, value in med.items():
        print(f"  {name:<{width}}  {value:7.2f}")
    serial = med["speeds serial (jobs 1)"]
    pool = med[f"speeds pool (jobs {cores})"]
    print(f"\npool / serial (trace speeds):        {pool / serial:.2f}x   (target <= 0.60x on 2 cores)")
    print(f"batched / one run each, serial:      "
          f"{med['gains serial, batched'] / med['gains serial, one run each']:.2f}x")
    print(f"batched / one run each, jobs {cores}:      "
          f"{med[f'gains pool (jobs {cores}), batched'] / med[f'gains pool (jobs {cores}), one run each']:.2f}x")
    print(f"batched pool / serial (gains):       "
          f"{med[f'gains pool (jobs {cores}), batched'] / med['gains serial, one run each']:.2f}x")
    if not args.no_cli:
        print(f"command line --jobs {cores} / --jobs 1:    "
              f"{med[f'command line, --jobs {cores}'] / med['command line, --jobs 1']:.2f}x")
    if not args.no_ray:
        cold = med[f"speeds ray, cold (local instance, {cores} CPUs)"]
        warm = med[warm_name]
        print(f"ray cold / local pool:               {cold / pool:.2f}x   (ray.init here: {init_s:.2f} s)")
        print(f"ray on a running instance / pool:    {warm / pool:.2f}x   "
              f"(overhead per variant {(warm - pool) / len(SPEEDS) * 1e3:+.0f} ms; cold "
              f"{(cold - pool) / len(SPEEDS) * 1e3:+.0f} ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
