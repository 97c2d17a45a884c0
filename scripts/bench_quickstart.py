"""Benchmark: the quick start's wall time (``sawyer-trace run``, the default coins scenario with video and plots),
against baselines measured in the same run.

Every trial runs, one after another (interleaved, so that a slower minute of a shared machine hits all alike):

* ``sawyer-trace run SCENARIO`` of the installed package, as a new user runs it (a fresh process, imports
  included);
* the same with ``--set output.video=false``: what the rest of the run takes, so the video's share shows;
* with ``--baseline REV``: the same run of another revision of this repository (``git archive REV``
  unpacked into a temporary folder and put first on ``PYTHONPATH``; same interpreter, same dependencies).

Printed: the median wall time and CPU time (the child process and its workers) of each, and the ratios
(target: the quick start <= 20 s on 2 cores; issue 15 measured 52 s before it).

    python scripts/bench_quickstart.py [SCENARIO] [--trials 3] [--baseline REV]
"""

from __future__ import annotations

import argparse
import io
import os
import resource
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

from sawyer_trace.cores import available_cores

REPO = Path(__file__).resolve().parents[1]


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(args: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float]:
    """Wall and CPU seconds of one ``sawyer-trace run`` in a fresh interpreter (fails loudly if the run does).
    ``cwd`` is a folder with no package in it: ``python -m`` puts the working folder first on ``sys.path``."""
    cpu, start = _children_cpu(), time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "sawyer_trace.cli", "run", *args], env=env, cwd=cwd,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - start
    if result.returncode != 0:
        raise SystemExit(f"bench_quickstart: the run failed ({result.returncode}): {result.stderr.strip()[-400:]}")
    return wall, _children_cpu() - cpu


def _export(rev: str, into: Path) -> Path:
    """``git archive REV`` of this repository unpacked into ``into``; the folder to put on PYTHONPATH."""
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev], capture_output=True, check=False)
    if archive.returncode != 0:
        raise SystemExit(f"bench_quickstart: --baseline {rev}: {archive.stderr.decode().strip()}")
    with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
        tar.extractall(into, filter="data")
    return into


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="coins")
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--baseline", metavar="REV", help="also time this revision of the repository (git)")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_quickstart_"))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.setdefault("MUJOCO_GL", "egl")
    variants = {"quick start": ([], env), "video off": (["--set", "output.video=false"], env)}
    if args.baseline:
        source = _export(args.baseline, tmp / "baseline-src")
        variants[f"quick start at {args.baseline}"] = ([], {**env, "PYTHONPATH": str(source)})
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in variants}
    for trial in range(args.trials):
        for name, (extra, run_env) in variants.items():
            out = tmp / f"{name.replace(' ', '-')}-{trial}"
            times[name].append(_run([args.scenario, "--quiet", "--out", str(out), *extra], run_env, tmp))
            print(f"  trial {trial + 1}, {name}: {times[name][-1][0]:.1f} s", file=sys.stderr)
    median = {name: (statistics.median(w for w, _ in t), statistics.median(c for _, c in t))
              for name, t in times.items()}
    print(f"scenario {args.scenario}, {args.trials} trials (interleaved), {available_cores()} cores:")
    for name, (wall, cpu) in median.items():
        print(f"  {name:28s} {wall:6.1f} s wall (median), {cpu:6.1f} CPU-s")
    wall = median["quick start"][0]
    print(f"quick start: {wall:.1f} s (target <= 20 s); video off / quick start: {median['video off'][0] / wall:.2f}")
    if args.baseline:
        base = median[f"quick start at {args.baseline}"][0]
        print(f"quick start / at {args.baseline}: {wall / base:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
