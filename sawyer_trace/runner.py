"""A whole run: scenario -> path -> plan -> closed-loop simulation -> metrics and recordings in a folder.

:func:`run_scenario` is what ``sawyer-trace run`` calls. It writes, into the
output folder: ``plan.npz`` (the plan, see :mod:`sawyer_trace.plan`; what ``sawyer-trace export``
reads), ``summary.json`` (the metrics, see :mod:`sawyer_trace.metrics`),
``scenario.toml`` (the scenario as resolved: every key with the value used)
and whatever the enabled recorders write (``run.mcap``, ``video.mp4``,
``plots/``). Every file is written atomically. A run that fails after it
started (divergence, a MuJoCo warning, a supervisor timeout) still writes its
summary (``"ok": false`` with the reason) and closes its recorders; its
result says so (``result.outcome.ok``). An interrupted run closes its
recorders and re-raises ``KeyboardInterrupt``. Bad input (the scenario, its
files, unreachable waypoints) raises :class:`~sawyer_trace.errors.UserError`
before anything is written.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sawyer_trace.atomic import atomic_open, prepare_folder, remove_stale_temporaries
from sawyer_trace.control import Plant, build_plant
from sawyer_trace.cores import Parallelism
from sawyer_trace.errors import UserError
from sawyer_trace.metrics import RunMetrics
from sawyer_trace.model import Robot
from sawyer_trace.pipeline import plan_scenario
from sawyer_trace.plan import Plan, write_plan
from sawyer_trace.progress import Progress
from sawyer_trace.record.recorders import make_recorders
from sawyer_trace.scenario import LoadedScenario, dumps_toml, scenario_to_dict
from sawyer_trace.sim import SimContext, SimOutcome, SimSubscriber, StateChunk, simulate
from sawyer_trace.summary import flatten
from sawyer_trace.tool import TIP_SITE, add_pen
from sawyer_trace.world import add_tracing_surface


@dataclass
class RunResult:
    """What a run produced: the ``summary`` dict, the simulation ``outcome``, the folder and its files,
    and the ``plan`` it followed."""

    summary: dict
    outcome: SimOutcome
    out_dir: Path
    files: list[Path] = field(default_factory=list)
    plan: Plan | None = None


class _SimProgress(SimSubscriber):
    """A progress bar over simulated time."""

    def __init__(self, duration: float, enabled: bool):
        self.bar = Progress(int(math.ceil(duration * 1000)), "simulate", unit="ms simulated", enabled=enabled)

    def on_chunk(self, chunk: StateChunk) -> None:
        self.bar.set(int(round(chunk.time[-1] * 1000)) + 1)

    def on_finish(self, outcome: SimOutcome) -> None:
        self.bar.close(note=None if outcome.ok else "stopped")


def summary_text(summary: dict) -> str:
    """``summary.json``: indented JSON with sorted keys (same input, same bytes)."""
    return json.dumps(summary, indent=2, sort_keys=True, allow_nan=False) + "\n"


def scenario_text(loaded: LoadedScenario) -> str:
    """``scenario.toml``: the scenario as run, every key with the value used, under a line saying where from."""
    scenario = loaded.scenario
    return f"# {scenario.name}: the scenario as run (from {loaded.source})\n" + dumps_toml(scenario_to_dict(scenario))


def write_text(path: Path, text: str) -> Path:
    """``text`` into ``path``, atomically (UTF-8)."""
    with atomic_open(path, "w", encoding="utf-8") as handle:
        handle.write(text)
    return path


@dataclass(frozen=True)
class RunSetup:
    """Everything a run simulates: the robot, the planned path, the plant (scene + control) and the context."""

    robot: Robot
    plan: Plan
    plant: Plant
    context: SimContext
    stage_wall_s: dict = field(default_factory=dict)  # wall-clock seconds of the planning stages


def prepare_run(loaded: LoadedScenario, *, progress: bool = False) -> RunSetup:
    """The scenario planned by the one pipeline (:func:`sawyer_trace.pipeline.plan_scenario`: robot, path, plan),
    the scene with the tracing surface (and the pen), and the plant, for ``loaded.scenario``. Bad input raises
    UserError."""
    scenario = loaded.scenario
    planned = plan_scenario(scenario, source=loaded.source, progress=progress)
    robot, plan, pen = planned.plan_robot, planned.plan, planned.path.pen
    scene_started = time.perf_counter()  # the scene (surface, pen) and the plant: stage "scene"
    spec = robot.spec.copy()
    add_tracing_surface(spec, scenario, plan.task_path)
    if pen is None:
        plant = build_plant(spec, robot.ee_site, robot.effort_limits, plan.waypoint_q[0], scenario.control)
    else:  # the pen hangs at the hand; its tip is the end effector
        add_pen(spec, planned.robot.ee_site, scenario.tool)
        plant = build_plant(spec, TIP_SITE, robot.effort_limits, plan.waypoint_q[0], scenario.control,
                            contact=pen.feedforward(), reference_pose=pen.reference_pose, patch_pose=pen.patch_pose)
    context = SimContext(robot=robot, model=plant.model, plan=plan, scenario=scenario, timestep=plant.timestep,
                         mode=scenario.control.mode)
    stages = {**planned.stage_wall_s, "scene": time.perf_counter() - scene_started}
    return RunSetup(robot=robot, plan=plan, plant=plant, context=context, stage_wall_s=stages)


def run_scenario(loaded: LoadedScenario, out_dir: str | Path, *, progress: bool = True, record: bool = True,
                 extra_subscribers: Sequence[SimSubscriber] = (), live=None,
                 parallel: Parallelism = Parallelism()) -> RunResult:
    """Plan and simulate ``loaded.scenario``; write the summary, resolved scenario and recordings to ``out_dir``.

    Everything from opening the recorders to the last file is one guarded region: whatever fails
    there (a full disk, an interrupt, a bug) closes every recorder, leaves complete files or none
    and no temporary files, and propagates (a failed write as :class:`~sawyer_trace.errors.WriteFailed`).
    ``summary.json`` is written last, so a folder holding one holds the whole run. ``live``: a
    :class:`~sawyer_trace.record.live.LiveServer` that serves the recording's channels meanwhile. ``parallel``:
    how the run may use the cores (a second simulation thread, render workers); the outputs do not depend on it.
    """
    scenario = loaded.scenario
    out_dir = Path(out_dir)
    setup = prepare_run(loaded, progress=progress)
    check_planned_duration(setup.plan, scenario, loaded.source)
    robot, plan, plant, context = setup.robot, setup.plan, setup.plant, setup.context
    prepare_folder(out_dir)
    report_stale_temporaries(out_dir)
    metrics = RunMetrics(joint_names=robot.joint_names, effort_limits=robot.effort_limits)
    recorders = make_recorders(scenario, out_dir, parallel=parallel, progress=progress, live=live) if record else []
    bar = _SimProgress(plan.trajectory.duration + scenario.sim.settle_time, progress)
    subscribers: list[SimSubscriber] = [metrics, *recorders, *extra_subscribers, bar]
    files: list[Path] = []
    started = time.perf_counter()
    pending = list(recorders)
    try:
        outcome = simulate(plant, plan, scenario.control, scenario.sim, context, subscribers,
                           pipeline=parallel.pipeline)
        wall = time.perf_counter() - started
        summary = metrics.summary(wall)
        summary["scenario"] = scenario.name
        closing = time.perf_counter()
        failures: list[BaseException] = []
        with Progress(len(pending), "closing the recordings", unit="recorders",
                      enabled=progress and bool(pending)) as closed:
            while pending:  # every recorder finishes (or removes) its file, even when one fails
                recorder = pending.pop(0)
                try:
                    files.extend(recorder.close(None if failures and not isinstance(failures[0], Exception)
                                                else summary))
                except BaseException as error:  # noqa: BLE001 - re-raised below, after the others closed
                    failures.append(error)
                closed.set(len(recorders) - len(pending))
        if failures:
            raise failures[0]
        # wall-clock seconds per stage (the simulation's recorders write as it runs; "record" is their closing)
        summary["stages_wall_s"] = {**setup.stage_wall_s, "simulate": wall, "record": time.perf_counter() - closing}
        write_plan(plan, out_dir / "plan.npz")  # for `sawyer-trace export`
        write_text(out_dir / "scenario.toml", scenario_text(loaded))
        files[:0] = [out_dir / "plan.npz", out_dir / "summary.json", out_dir / "scenario.toml"]
        write_text(out_dir / "summary.json", summary_text(summary))
    except BaseException:  # a full disk, an interrupt, a bug: complete recordings or none, never temp files
        bar.bar.close(note="stopped")
        for recorder in pending:
            with contextlib.suppress(Exception):  # the first error is the one reported
                recorder.close(None)
        raise
    return RunResult(summary=summary, outcome=outcome, out_dir=out_dir, files=files, plan=plan)


#: Most samples of the plan written to plan.npz (a 10-minute run at 1 kHz has 600 000).
MAX_PLAN_SAMPLES = 1e7


def check_planned_duration(plan, scenario, source: str) -> None:
    """A plan longer than ``sim.max_time`` (with ``sim.settle_time``; trajectory mode: the supervisor's
    duration is only known as it runs), or one whose plan.npz would hold more than
    :data:`MAX_PLAN_SAMPLES` samples, is bad input, found before anything is simulated."""
    samples = float(plan.trajectory.duration) * float(plan.sample_rate)  # plan.npz in the run folder
    if not samples <= MAX_PLAN_SAMPLES:
        raise UserError(f"plan.npz would hold {samples:.3g} samples of the {float(plan.trajectory.duration):.6g} s "
                        f"plan, more than {MAX_PLAN_SAMPLES:.0e}; lower trajectory.sample_rate",
                        file=source, field="trajectory.sample_rate")
    if scenario.control.mode != "trajectory":
        return
    duration = float(plan.trajectory.duration) + scenario.sim.settle_time
    if not duration <= scenario.sim.max_time:
        raise UserError(f"the planned run takes {duration:.6g} s of simulated time (trajectory "
                        f"{float(plan.trajectory.duration):.6g} s + settle_time {scenario.sim.settle_time:g} s), "
                        f"more than sim.max_time = {scenario.sim.max_time:g} s; raise sim.max_time or shorten "
                        "the run (fewer waypoints, higher trajectory speeds, a shorter sim.settle_time)",
                        file=source, field="sim.max_time")


#: Keys that decide whether the closed loop is stable, as (section, field).
_STABILITY_KEYS = (("control", "natural_frequency"), ("control", "damping_ratio"), ("control", "law"),
                   ("sim", "timestep"), ("sim", "armature"), ("sim", "joint_damping"))


def failure_hint(scenario, reason: str) -> str:
    """For a run that became unstable, the keys to look at: those of :data:`_STABILITY_KEYS` set away
    from their defaults (else natural frequency and timestep); empty for other failures."""
    text = reason.lower()
    if not any(word in text for word in ("unstable", "non-finite", "diverged", "badqacc")):
        return ""
    changed = []
    for section, name in _STABILITY_KEYS:
        config = getattr(scenario, section)
        default = {f.name: f.default for f in dataclasses.fields(config)}[name]
        if getattr(config, name) != default:
            changed.append(f"{section}.{name} = {getattr(config, name)!r}")
    if not changed:
        changed = [f"control.natural_frequency = {scenario.control.natural_frequency:g}",
                   f"sim.timestep = {scenario.sim.timestep:g}"]
    omega_dt = scenario.control.natural_frequency * scenario.sim.timestep
    return f"; the closed loop is unstable with {', '.join(changed)} (w*dt = {omega_dt:.3g}): change these"


def report_stale_temporaries(out_dir: Path) -> list[Path]:
    """Remove the temporary files that killed runs left in ``out_dir``; say so in one line on stderr."""
    removed = remove_stale_temporaries(out_dir)
    if removed:
        names = ", ".join(p.name for p in removed[:3]) + (", ..." if len(removed) > 3 else "")
        print(f"sawyer-trace: removed {len(removed)} temporary file{'s' if len(removed) > 1 else ''} left in "
              f"{out_dir} by an earlier run that did not finish ({names})", file=sys.stderr)
    return removed


def format_summary(summary: dict) -> str:
    """The summary as an aligned two-column table (the ``run`` command prints it)."""
    rows = list(flatten(summary).items())
    width = max(len(k) for k, _ in rows)
    lines = []
    for key, value in rows:
        if isinstance(value, float):
            text = f"{value:.4g}" if abs(value) < 1e4 else f"{value:.0f}"
        else:
            text = str(value)
        lines.append(f"{key:<{width}}  {text}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- the report for people
#
# What ``sawyer-trace run`` prints (:func:`run_report`, at most REPORT_LINES lines): what was traced, the
# fidelity figures that matter for the run (shape error and tracking; with the pen the force error, the ink's
# coverage and gaps), the simulated and wall time, and the files written. ``run --verbose`` prints every
# summary key instead (:func:`format_summary`); ``summary.json`` holds them all either way.

#: Most lines :func:`run_report` prints.
REPORT_LINES = 15


def _mm(value: Any) -> str:
    return f"{float(value):.3g} mm"


def describe_source(scenario) -> str:
    """What a scenario traces, in a few words (its ``[source]`` section)."""
    source = scenario.source
    kind = source.kind
    if kind == "image":
        return f"the boundaries found in {Path(str(source.image)).name}"
    if kind == "svg":
        return f"the paths of {Path(str(source.svg)).name}"
    if kind == "csv":
        return f"the waypoints of {Path(str(source.csv)).name}"
    if kind == "text":
        text = " / ".join(str(source.text or "").splitlines())
        return f'the text "{text[:40]}{"..." if len(text) > 40 else ""}"'
    if kind == "membrane":
        return "a path over the MATLAB membrane surface"
    return f"a {kind}"


def _what(summary: Mapping[str, Any], scenario, plan) -> str:
    pen = scenario.tool.kind == "pen"
    verb = "drawn with the pen" if pen else "traced"
    parts = [f"{summary.get('scenario', scenario.name)}: {describe_source(scenario)}, {verb}"]
    reference = getattr(getattr(plan, "task_path", None), "reference", None)
    boundaries = getattr(reference, "boundaries", None)
    if boundaries:
        parts.append(f"{len(boundaries)} stroke{'s' if len(boundaries) != 1 else ''}")
    waypoints = summary.get("ik", {}).get("waypoints")
    if waypoints is not None:
        parts.append(f"{waypoints} waypoints")
    return ", ".join(parts)


def _fidelity(summary: Mapping[str, Any], pen: bool) -> list[str]:
    lines = []
    trace, tracking = summary.get("trace", {}), summary.get("tracking", {})
    if "rms_mm" in trace:
        plan = f"; the plan alone {_mm(trace['plan_rms_mm'])} rms" if "plan_rms_mm" in trace else ""
        lines.append(f"shape error: {_mm(trace['rms_mm'])} rms, {_mm(trace['max_mm'])} max "
                     f"({trace.get('metric', 'to the shape')}{plan})")
    if "rms_mm" in tracking:
        extra = ""
        torque = summary.get("torque", {})
        if "peak_ratio" in torque:
            extra = f"; peak torque {100 * float(torque['peak_ratio']):.0f} % of the limit ({torque.get('peak_joint')})"
        lines.append(f"tracking: {_mm(tracking['rms_mm'])} rms, {_mm(tracking['max_mm'])} max{extra}")
    contact = summary.get("contact", {})
    if pen and contact:
        force = (f"force error {float(contact['force_rms_error_n']):.3g} N rms, "
                 f"{float(contact['force_max_error_n']):.3g} N max at {float(contact['setpoint_n']):g} N"
                 if "force_rms_error_n" in contact else "no force samples")
        coverage = contact.get("coverage")
        ink = (f"; ink covers {100 * float(coverage):.1f} % of the shape, {contact.get('gaps', 0)} gap"
               f"{'s' if contact.get('gaps', 0) != 1 else ''} (longest {_mm(contact.get('longest_gap_mm', 0))})"
               if coverage is not None else "")
        lines.append(f"pen: {force}{ink}")
        lines.append(f"     {contact.get('touchdowns', 0)} touchdown(s) for {contact.get('planned_touchdowns', '?')} "
                     f"planned, {float(contact.get('ink_length_mm', 0)):.0f} mm of ink")
    return lines


def _warnings(summary: Mapping[str, Any]) -> list[str]:
    out = []
    ik, sim, torque = summary.get("ik", {}), summary.get("sim", {}), summary.get("torque", {})
    if ik.get("failed"):
        out.append(f"{ik['failed']} waypoint(s) the IK could not reach")
    if sim.get("warnings"):
        out.append(f"{sim['warnings']} MuJoCo warning(s)")
    if torque.get("saturated_steps"):
        out.append(f"{torque['saturated_steps']} step(s) with a torque at its limit")
    if summary.get("contact", {}).get("over_limit_steps"):
        out.append(f"{summary['contact']['over_limit_steps']} step(s) over the pen's force limit")
    return [f"warning: {', '.join(out)}"] if out else []


def _files(out_dir: Path, files: Sequence[Path]) -> list[str]:
    names = []
    for path in files:
        path = Path(path)
        try:
            names.append(str(path.relative_to(out_dir)))
        except ValueError:
            names.append(str(path))
    plots = [n for n in names if n.startswith("plots/") or n.startswith("plots\\")]
    names = [n for n in names if n not in plots] + ([f"plots/ ({len(plots)} PNG)"] if plots else [])
    return [f"files in {out_dir}/: {', '.join(names)}"]


def run_report(summary: Mapping[str, Any], scenario, *, plan=None, out_dir: str | Path, files: Sequence[Path],
               wall_s: float | None = None, hint: str | None = None) -> str:
    """The run's report for people (module docstring): ``summary`` the run's summary dict, ``scenario`` the
    one run, ``plan`` its plan (for the strokes), ``files`` what it wrote into ``out_dir``, ``wall_s`` the
    whole command's wall time, ``hint`` a last line (how to view the recording). At most :data:`REPORT_LINES`."""
    pen = scenario.tool.kind == "pen"
    lines = [_what(summary, scenario, plan)]
    if not summary.get("ok", True):
        lines.append(f"FAILED: {summary.get('reason', '')}")
    lines += _fidelity(summary, pen)
    lines += _warnings(summary)
    sim = summary.get("sim", {})
    if "time_s" in sim:
        factor = f" ({float(sim['real_time_factor']):.3g}x real time)" if sim.get("real_time_factor") else ""
        whole = f"; {wall_s:.1f} s in all, with planning and recording" if wall_s is not None else ""
        lines.append(f"time: {float(sim['time_s']):.2f} s simulated in {float(sim.get('wall_s', 0)):.2f} s"
                     f"{factor}{whole}")
    lines += _files(Path(out_dir), files)
    if hint:
        lines.append(hint)
    return "\n".join(lines[:REPORT_LINES])
