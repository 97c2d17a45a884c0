"""The ``sawyer-trace`` command line: parses, calls the pipeline stages, reports.

Exit status: 0 success, 1 a run that failed (diverged, supervisor timeout, a write that failed),
2 bad input (one line on stderr naming the file, the field and what is valid),
130 interrupted.

Each subcommand is a pair of functions: ``_add_NAME(subparsers)`` declares its
arguments and ``_cmd_NAME(args)`` runs it. Heavy modules are imported inside
the command functions so that ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from sawyer_trace.errors import RunFailed, UserError, WriteFailed
from sawyer_trace.version import package_version


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block) and exit status 2."""

    def error(self, message: str) -> NoReturn:  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _add_scenario_args(parser: argparse.ArgumentParser, *, required: bool = False) -> None:
    parser.add_argument(
        "scenario", nargs=None if required else "?", metavar="SCENARIO",
        help="scenario TOML file, or the name of an embedded one (coins, membrane, circle, svg-logo, text, "
             "draw-circle, draw-coins, draw-membrane, draw-sphere, draw-mug); default: coins",
    )
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
        help="override a scenario key by its dotted name, e.g. --set trajectory.trace_speed=0.05 (repeatable)",
    )


# ---------------------------------------------------------------------------- convert


def _add_convert(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "convert", help="convert a URDF (default: the embedded Sawyer) to a MuJoCo MJCF scene",
        description="Convert a URDF to a MuJoCo scene (MJCF). Without URDF the embedded Sawyer is converted. "
                    "Mesh files are copied into a folder beside the output so the scene reloads anywhere.",
    )
    p.add_argument("urdf", nargs="?", metavar="URDF", help="URDF file (default: the embedded Sawyer description)")
    p.add_argument("-o", "--output", metavar="SCENE.xml", default="scene.xml",
                   help="where to write the MJCF scene (default: scene.xml)")
    p.add_argument("--package", dest="packages", action="append", default=[], metavar="NAME=DIR",
                   help="resolve package://NAME/... in the URDF to DIR (repeatable); "
                        "ROS_PACKAGE_PATH and AMENT_PREFIX_PATH are searched after these")
    p.add_argument("--report", action="store_true", help="print every change the converter made")
    p.add_argument("--damping", type=float, default=0.0, metavar="N*m*s/rad",
                   help="joint damping added to every hinge (default: 0)")
    p.add_argument("--armature", type=float, default=0.0, metavar="kg*m^2",
                   help="rotor inertia (armature) added to every hinge (default: 0)")
    return p


def _cmd_convert(args: argparse.Namespace) -> int:
    from sawyer_trace.model import ConvertOptions, convert_urdf, parse_package_args, write_scene

    options = ConvertOptions(packages=parse_package_args(args.packages), damping=args.damping,
                             armature=args.armature)
    robot = convert_urdf(args.urdf, options)
    out = write_scene(robot, args.output)
    if args.report:
        print(robot.report.format())
    print(f"wrote {out} ({robot.model.nbody - 1} bodies, {robot.model.njnt} joints, "
          f"{robot.model.nu} actuators, {robot.model.ngeom} geoms)")
    return 0


# ---------------------------------------------------------------------------- keys


def _add_keys(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("keys", help="list every scenario key with its type, default and meaning",
                       description="List every scenario key with its type, default and meaning.")
    p.add_argument("--markdown", action="store_true",
                   help="print the list as the Markdown page docs/keys.md (one table per scenario table)")
    return p


KEYS_MARKDOWN_COMMAND = "sawyer-trace keys --markdown > docs/keys.md"


def keys_markdown(rows: Sequence[tuple[str, str, str, str]]) -> str:
    """``describe_schema()`` rows as the page docs/keys.md: one table per scenario table, in schema order."""
    tables: dict[str, list[str]] = {}
    for dotted, type_name, default, doc in rows:
        cells = [f"`{dotted}`", f"`{default}`", type_name, doc]
        tables.setdefault(dotted.rpartition(".")[0], []).append("| " + " | ".join(
            c.replace("|", "\\|") for c in cells) + " |")
    lines = ["# Scenario keys", "",
             "Every key of a scenario file, with its default, type and meaning, generated from the schema in "
             f"`sawyer_trace/scenario/schema.py` by `{KEYS_MARKDOWN_COMMAND}` (do not edit by hand; "
             "`tests/test_docs.py` fails when this page and the schema disagree). Override any key with "
             "`--set KEY=VALUE`, e.g. `--set trajectory.trace_speed=0.02`."]
    for table, body in tables.items():
        lines += ["", f"## `[{table}]`" if table else "## Top level", "", "| key | default | type | meaning |",
                  "|---|---|---|---|", *body]
    return "\n".join(lines) + "\n"


def _cmd_keys(args: argparse.Namespace) -> int:
    from sawyer_trace.scenario import describe_schema

    rows = describe_schema()
    if args.markdown:
        sys.stdout.write(keys_markdown(rows))
        return 0
    width = max(len(r[0]) for r in rows)
    for dotted, type_name, default, doc in rows:
        print(f"{dotted:<{width}}  {default:<14} {doc}  [{type_name}]")
    return 0


# ---------------------------------------------------------------------------- waypoints


def _add_waypoints(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "waypoints", help="write a scenario's task-space path (approach, hover and trace points) as CSV",
        description="Build the task-space path of a scenario (image boundaries, membrane, CSV, parametric "
                    "shape, SVG drawing or text) and write it as CSV with columns x,y,z,qw,qx,qy,qz,kind,segment "
                    "(metres, world frame; quaternion w,x,y,z). With source.order = joint_time it also prints "
                    "the estimated joint-space travel time between strokes and what it saved against the "
                    "input order.",
    )
    _add_scenario_args(p)
    p.add_argument("-o", "--output", metavar="PATH.csv", default="waypoints.csv",
                   help="where to write the CSV (default: waypoints.csv)")
    return p


def _cmd_waypoints(args: argparse.Namespace) -> int:
    from sawyer_trace.paths import summary
    from sawyer_trace.paths.csvfile import write_task_path_csv
    from sawyer_trace.pipeline import plan_task_path
    from sawyer_trace.scenario import load_scenario

    loaded = load_scenario(args.scenario, args.overrides)
    planned = plan_task_path(loaded.scenario, source=loaded.source, progress=True)
    path, order = planned.task_path, planned.order
    out = write_task_path_csv(path, args.output)
    print(f"wrote {out}: {summary(path)}")
    if planned.cleanup:
        print(planned.cleanup)
    if order.method == "joint_time" and len(order.order) > 1:
        print(order.describe())
    return 0


# ---------------------------------------------------------------------------- plan


def _add_plan(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "plan", help="solve IK along a scenario's path and time a joint trajectory; write plan.npz",
        description="Build the scenario's task-space path, solve IK at every waypoint (mink), fit a timed joint "
                    "trajectory within the URDF velocity limits and the acceleration limit, print the IK report "
                    "and write plan.npz (joint_names, waypoint_q, waypoint_t, t, q, qd, qdd at the simulation rate).",
    )
    _add_scenario_args(p)
    p.add_argument("-o", "--output", metavar="PLAN.npz", default="plan.npz",
                   help="where to write the plan (default: plan.npz)")
    return p


def _cmd_plan(args: argparse.Namespace) -> int:
    from sawyer_trace.pipeline import plan_scenario
    from sawyer_trace.plan import write_plan
    from sawyer_trace.scenario import load_scenario

    loaded = load_scenario(args.scenario, args.overrides)
    planned = plan_scenario(loaded.scenario, source=loaded.source)
    plan, path = planned.plan, planned.path
    if path.cleanup:  # what the stroke clean-up and the order did, as `waypoints` says it (issue 23)
        print(path.cleanup)
    if path.order.method == "joint_time" and len(path.order.order) > 1:
        print(path.order.describe())
    sample = plan.sample()
    print(plan.summary(sample))
    out = write_plan(plan, args.output, sample)
    print(f"wrote {out}: {len(sample.t)} samples at {plan.sample_rate:g} Hz")
    return 0


# ---------------------------------------------------------------------------- run


def _add_run(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "run", help="trace a scenario's shape in closed loop and report how well it was traced",
        description="Plan the scenario (paths -> IK -> trajectory), simulate the Sawyer tracing it under full "
                    "rigid-body dynamics, print the fidelity summary and write summary.json, the resolved "
                    "scenario and the recordings into the output folder. Exit status 0 on success, 1 when the "
                    "run failed (diverged, MuJoCo warning, supervisor timeout), 2 on bad input.")
    _add_scenario_args(p)
    p.add_argument("--out", metavar="DIR", help="output folder (default: runs/<scenario name>)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--verbose", action="store_true",
                   help="print every summary key (as summary.json has them) instead of the short report")
    p.add_argument("--live", action="store_true",
                   help="serve the recording's channels over the Foxglove WebSocket protocol while the run goes "
                        "(in Foxglove or Lichtblick: Open connection > Foxglove WebSocket); run.mcap is the same")
    p.add_argument("--host", default="127.0.0.1", help="with --live: the address to listen on (default: 127.0.0.1)")
    p.add_argument("--port", type=int, default=8765, help="with --live: the port to listen on (default: 8765)")
    p.add_argument("--live-speed", type=float, default=1.0, metavar="FACTOR",
                   help="with --live: simulated seconds per wall-clock second (default 1.0, real time; "
                        "0 = as fast as possible)")
    p.add_argument("--video-workers", type=int, default=None, metavar="N",
                   help="render processes for video.mp4, 1-64 (default: one per core but one, at most 16); the "
                        "video's bytes do not depend on it")
    return p


def _start_live(args: argparse.Namespace, loaded):
    """The live server of ``run --live`` (None without it); bad options and a busy port are UserErrors."""
    if not args.live:
        return None
    from sawyer_trace.record.live import LiveOptions, LiveServer

    if not args.live_speed >= 0:
        raise UserError(f"--live-speed: must be 0 (as fast as possible) or a positive factor, got {args.live_speed}")
    if not 0 <= args.port <= 65535:
        raise UserError(f"--port: must be 0..65535, got {args.port}")
    if not loaded.scenario.output.mcap:
        raise UserError("--live serves the recording's channels: it needs output.mcap = true", field="output.mcap")
    live = LiveServer(LiveOptions(host=args.host, port=args.port, speed=args.live_speed))
    print(f"sawyer-trace: live view on {live.url} (Foxglove or Lichtblick: Open connection > Foxglove WebSocket)",
          file=sys.stderr, flush=True)
    return live


def _cmd_run(args: argparse.Namespace) -> int:
    import time

    from sawyer_trace.cores import Parallelism
    from sawyer_trace.record.base import MCAP_NAME, open_hint
    from sawyer_trace.runner import failure_hint, format_summary, run_report, run_scenario
    from sawyer_trace.scenario import load_scenario

    parallel = Parallelism(video_workers=args.video_workers)  # a bad count: one line, before anything runs
    loaded = load_scenario(args.scenario, args.overrides)
    out = Path(args.out) if args.out else Path("runs") / loaded.scenario.name
    if out.exists() and not out.is_dir():  # before the planning and simulating, not after
        raise UserError("--out: exists and is not a folder", file=out)
    live = _start_live(args, loaded)
    started = time.perf_counter()
    try:
        result = run_scenario(loaded, out, progress=not args.quiet, live=live, parallel=parallel)
    finally:
        if live is not None:
            live.stop()
    mcap = out / MCAP_NAME
    hint = open_hint(mcap) if mcap in result.files else None
    if args.verbose:  # every key, then every file
        print(format_summary(result.summary))
        for path in result.files:
            print(f"wrote {path}")
        if hint:
            print(hint)
    else:
        print(run_report(result.summary, loaded.scenario, plan=result.plan, out_dir=out, files=result.files,
                         wall_s=time.perf_counter() - started, hint=hint))
    if not result.outcome.ok:
        hint = failure_hint(loaded.scenario, result.outcome.reason)
        raise RunFailed(f"{result.outcome.reason}{hint} (what was simulated until then is in {out})")
    return 0


# ---------------------------------------------------------------------------- sweep


def _add_sweep(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "sweep", help="run many variants of a scenario (a grid, random samples) on every core or a Ray cluster",
        description="Run every variant of a scenario: each combination of the --grid values (and of the --random "
                    "samples), each as an ordinary run folder under DIR named by a short stable id, with "
                    "summary.json and the resolved scenario.toml (recordings off unless --record). Writes "
                    "DIR/results.csv (id, the swept keys, the summary metrics, ok, reason), DIR/results.parquet "
                    "(when pyarrow is installed), DIR/report.md (best and worst by --rank) and DIR/plots/. A variant "
                    "that diverges or fails is a row with ok = false and the reason; the sweep goes on. "
                    "Every variant's scenario is validated before any runs: an unknown key or an invalid value is "
                    "bad input. Exit status 0 when the sweep ran and at least one variant finished, 1 when every "
                    "variant failed, 2 on bad input (nothing is written), 130 interrupted (the finished rows are "
                    "written; --resume finishes).")
    _add_scenario_args(p)
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="sweep a scenario key over these values, every combination with the other --grid keys "
                        "(repeatable; list values in brackets: --grid source.shape.centre=[0.6,0,0.2],[0.5,0,0.2])")
    p.add_argument("--random", action="append", default=[], metavar="KEY=LO:HI",
                   help="sample a number key uniformly in [LO, HI] (repeatable; needs --samples)")
    p.add_argument("--samples", type=int, default=0, metavar="N", help="random points to draw (with --random)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the random points (default: 0)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="worker processes (default: the cores; 1 runs the variants in this process)")
    p.add_argument("--engine", choices=("local", "ray"), default="local",
                   help="local: a process pool on this machine (default); ray: Ray tasks "
                        '(pip install "sawyer-trace[ray]")')
    p.add_argument("--address", metavar="ADDR",
                   help="with --engine ray: the cluster to join (auto, or host:port); default: a local Ray instance")
    p.add_argument("--rank", default="trace.rms_mm", metavar="METRIC",
                   help="the summary metric report.md ranks by, lower is better (METRIC:max: higher is better; "
                        "default: trace.rms_mm)")
    p.add_argument("--batch", choices=("auto", "off"), default="auto",
                   help="auto: variants that differ only in control.natural_frequency / control.damping_ratio "
                        "share one plan and are simulated together (default); off: one run per variant")
    p.add_argument("--record", action="store_true",
                   help="keep the scenario's recordings (run.mcap, video, plots) in every run folder")
    p.add_argument("--resume", action="store_true", help="skip the variants already finished in DIR")
    p.add_argument("--out", metavar="DIR", help="sweep folder (default: runs/<scenario>-sweep)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _cmd_sweep(args: argparse.Namespace) -> int:
    from sawyer_trace.sweep import parse_grid, parse_random, run_sweep

    grid = parse_grid(args.grid)
    ranges = parse_random(args.random)
    if not grid and not ranges:
        raise UserError("sweep: nothing to sweep; give --grid KEY=V1,V2 or --random KEY=LO:HI --samples N")
    name = Path(args.scenario).stem if args.scenario else "coins"
    out = Path(args.out) if args.out else Path("runs") / f"{name}-sweep"
    results = run_sweep(args.scenario, grid=grid, random=ranges, samples=args.samples, seed=args.seed,
                        sets=args.overrides, jobs=args.jobs, engine=args.engine, address=args.address,
                        rank=args.rank, record=args.record, resume=args.resume, out=out, batch=args.batch,
                        progress=not args.quiet)
    failed = sum(not r["ok"] for r in results)
    metric = args.rank.partition(":")[0]
    if failed < len(results) and not any(isinstance(r.get(metric), (int, float)) for r in results if r["ok"]):
        print(f"sawyer-trace: warning: --rank {metric}: not a numeric metric of these runs; report.md lists "
              f"them (rerun with --resume --rank METRIC to rank)", file=sys.stderr)
    print(f"{len(results)} variants, {len(results) - failed} ok, {failed} failed: "
          f"{out / 'results.csv'}, {out / 'report.md'}")
    if results and failed == len(results):
        raise RunFailed(f"sweep: every variant failed ({failed} of {len(results)}; reasons in {out / 'results.csv'})")
    return 0


# ---------------------------------------------------------------------------- inspect


def _add_inspect(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "inspect", help="summarise a run.mcap recording: channels, schemas, counts, duration, summary metrics",
        description="Read a recording written by `sawyer-trace run` (or any MCAP file) and print its duration, "
                    "every channel with its schema, message count and mean rate, the attachments, the metadata "
                    "(scenario, versions, outcome) and the summary metrics. Only the file's summary section and "
                    "metadata are read.")
    p.add_argument("recording", metavar="RUN.mcap", help="the MCAP file (or a run folder holding run.mcap)")
    return p


def _cmd_inspect(args: argparse.Namespace) -> int:
    from sawyer_trace.record.reader import describe

    path = Path(args.recording)
    if path.is_dir():
        from sawyer_trace.record.base import MCAP_NAME

        path = path / MCAP_NAME
    print(describe(path))
    return 0


# ---------------------------------------------------------------------------- export


def _add_export(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "export", help="export a run's plan for a real Sawyer: Intera SDK CSV, ROS 2 trajectory, plain CSV",
        description="Read a plan (a run folder's plan.npz, or a plan.npz file), check it against the joint ranges, "
                    "velocity and acceleration limits and for self-collision, and write it: --format intera: the "
                    "CSV of the Intera SDK's joint_trajectory_file_playback.py; ros2: a trajectory_msgs/"
                    "JointTrajectory as YAML for ros2 topic pub / ros2 action send_goal (FollowJointTrajectory), "
                    "or in an MCAP file when FILE ends in .mcap; csv: t, q, qd, qdd per joint. A trajectory over "
                    "a limit is refused (exit 2, nothing written). See docs/export.md before running it on an arm.")
    p.add_argument("source", metavar="RUN_DIR|plan.npz", help="a run folder (holding plan.npz) or a plan.npz file")
    p.add_argument("--format", dest="fmt", required=True, choices=["intera", "ros2", "csv"],
                   help="intera, ros2 (YAML; MCAP when FILE ends in .mcap) or csv")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="the file to write")
    p.add_argument("--rate", type=float, default=100.0, metavar="HZ",
                   help="rows per second; must divide the plan's sample rate (default: 100)")
    p.add_argument("--gripper", type=float, default=None, metavar="M",
                   help="gripper position for the Intera CSV's right_gripper column, in m (default: open, 0.041667)")
    p.add_argument("--acceleration-limit", type=float, default=None, metavar="RAD/S2",
                   help="joint acceleration limit to check against (default: the run's "
                        "trajectory.acceleration_limit, else its default, 3)")
    return p


def _cmd_export(args: argparse.Namespace) -> int:
    from sawyer_trace.export import GRIPPER_OPEN, describe, export

    out, rows = export(args.source, args.fmt, args.output, rate=args.rate,
                       gripper=GRIPPER_OPEN if args.gripper is None else args.gripper,
                       acceleration_limit=args.acceleration_limit)
    print(describe(rows))
    print(f"wrote {out}")
    size = out.stat().st_size
    if args.fmt == "ros2" and out.suffix.lower() != ".mcap" and size > 128 * 1024:
        print(f"note: {out} is {size / 1024:.0f} kB, more than Linux passes in one command-line argument (128 kB) "
              "to ros2 topic pub / send_goal: export at a lower --rate (the controller interpolates quintically) "
              "or as .mcap")
    return 0


# ---------------------------------------------------------------------------- main

_COMMANDS: list[tuple[str, Callable, Callable]] = [
    ("run", _add_run, _cmd_run),
    ("convert", _add_convert, _cmd_convert),
    ("keys", _add_keys, _cmd_keys),
    ("waypoints", _add_waypoints, _cmd_waypoints),
    ("plan", _add_plan, _cmd_plan),
    ("inspect", _add_inspect, _cmd_inspect),
    ("export", _add_export, _cmd_export),
    ("sweep", _add_sweep, _cmd_sweep),
]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="sawyer-trace",
                     description="Trace shapes with a simulated Rethink Sawyer arm under full rigid-body dynamics.")
    parser.add_argument("--version", action="version", version=f"sawyer-trace {package_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for _name, add, cmd in _COMMANDS:
        add(sub).set_defaults(handler=cmd)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "handler", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.handler(args) or 0)
    except UserError as error:
        print(f"sawyer-trace: error: {error}", file=sys.stderr)
        return 2
    except WriteFailed as error:  # a full disk or an I/O error: FILE: CAUSE, exit status 1
        print(f"sawyer-trace: error: {error}", file=sys.stderr)
        return 1
    except RunFailed as error:
        print(f"sawyer-trace: run failed: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("sawyer-trace: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`sawyer-trace keys | head`): no traceback at exit either
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
