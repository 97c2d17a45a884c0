"""Export a plan for a real Sawyer: Intera SDK CSV, ROS 2 JointTrajectory (YAML or MCAP), plain CSV.

``sawyer-trace export RUN_DIR|plan.npz --format intera|ros2|csv -o FILE`` reads the plan
(``plan.npz``, see :mod:`sawyer_trace.plan`; a run folder holds one), takes its samples at
``--rate`` Hz, checks them and writes one file. The export uses the plan's own samples,
so the rate must divide the plan's sample rate (1000 Hz by default: 1000 / n Hz, e.g.
500, 250, 200, 125, 100, 50, 25, 20, 10): every exported value is the planned value at
that time, not an interpolation. Rows are at ``t_k = k / rate``, ``k = 0 .. ceil(duration
rate)``; the last one, at or after the end, is the final configuration at rest. Only the
arm joints ``right_j0 .. right_j6`` are exported (``head_pan`` is dropped).

Formats
-------
``intera``
    The CSV that the Intera SDK's ``joint_trajectory_file_playback.py`` reads (and
    ``joint_recorder.py`` writes): header
    ``time,right_j0,right_j1,right_j2,right_j3,right_j4,right_j5,right_j6,right_gripper``,
    then one row per sample: seconds from 0, the seven joint angles (rad) and the gripper
    position (m, constant ``--gripper``, default fully open). Every row carries every
    column (the playback script looks each joint up by name in every row).
``ros2``
    A ``trajectory_msgs/msg/JointTrajectory``: ``joint_names`` and, per sample, positions,
    velocities and accelerations (so that ros2_controllers' joint_trajectory_controller
    interpolates quintically) with ``time_from_start``; ``header.stamp = 0`` (start on
    receipt). As YAML (flow style, parsed by the YAML loader ``ros2 topic pub`` and
    ``ros2 action send_goal`` use), or, when the output ends in ``.mcap``, one message on
    topic ``/joint_trajectory`` in an MCAP file with ROS 2 (CDR) message encoding, written
    by mcap-ros2-support without a ROS install.
``csv``
    ``t`` and, per joint, ``q_*`` (rad), ``qd_*`` (rad/s), ``qdd_*`` (rad/s²).

Checks before writing (:func:`check_trajectory`), over every sample of the plan: joint
ranges and velocity limits of the URDF, the acceleration limit (the scenario's, from the
run folder's ``scenario.toml``, or ``--acceleration-limit``), the effort limits (MuJoCo's inverse dynamics of
the robot, without the tool, every 10 ms: the exact trajectory is planned within ``trajectory.torque_fraction`` of
them), and self-collision: MuJoCo
contacts with penetration between two bodies of the robot (pairs the model excludes, such
as neighbouring links, do not count; the floor is not part of the robot) at the plan's
configurations every 10 ms. The first violation in time is a one-line UserError (exit 2);
nothing is written then.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from sawyer_trace.atomic import atomic_open
from sawyer_trace.errors import UserError
from sawyer_trace.ik import CONTACT_TOLERANCE
from sawyer_trace.model import load_robot, load_sawyer
from sawyer_trace.scenario import TrajectoryConfig, load_scenario, read_toml

FORMATS = ("intera", "ros2", "csv")
ARM_JOINTS = tuple(f"right_j{i}" for i in range(7))
GRIPPER_OPEN = 0.041667
"""Open position of the Sawyer electric gripper (m): the upper end of ``right_gripper``'s range (0 to ~0.0417)."""
DEFAULT_ACCELERATION_LIMIT = TrajectoryConfig().acceleration_limit
"""rad/s², the default ``trajectory.acceleration_limit`` (used for a bare plan.npz without ``--acceleration-limit``)."""
COLLISION_INTERVAL = 0.01
"""s between the configurations checked for self-collision."""
ROS2_TOPIC = "/joint_trajectory"
_LIMIT_SLACK = 1e-6  # relative: the spline timing aims at 99 % of each limit; this only absorbs rounding

JOINT_TRAJECTORY_MSGDEF = """std_msgs/Header header
string[] joint_names
JointTrajectoryPoint[] points
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: trajectory_msgs/JointTrajectoryPoint
float64[] positions
float64[] velocities
float64[] accelerations
float64[] effort
builtin_interfaces/Duration time_from_start
================================================================================
MSG: builtin_interfaces/Duration
int32 sec
uint32 nanosec
"""
"""The message definition of trajectory_msgs/msg/JointTrajectory and its dependencies (ROS 2 msg syntax)."""


@dataclass(frozen=True, eq=False)
class PlanSamples:
    """A plan read from plan.npz: ``t`` (K,) s, ``q``/``qd``/``qdd`` (K, n) in ``joint_names`` order."""

    file: Path
    joint_names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    duration: float
    rate: float
    acceleration_limit: float | None = None  # from the run folder's scenario.toml
    scenario_file: Path | None = None  # the run folder's scenario.toml


@dataclass(frozen=True, eq=False)
class Exported:
    """The exported rows: ``t`` (R,) s, ``q``/``qd``/``qdd`` (R, 7) of ``ARM_JOINTS``, at ``rate`` Hz."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    rate: float
    duration: float


# ------------------------------------------------------------------------------- reading


def locate_plan(source: str | Path) -> tuple[Path, Path | None]:
    """``plan.npz`` and the run's ``scenario.toml`` (or None) for a run folder or a plan file."""
    source = Path(source)
    if source.is_dir():
        plan = source / "plan.npz"
        if not plan.exists():
            raise UserError("no plan.npz in this folder (runs made before plan.npz was added have none: rerun it, "
                            "or write one with `sawyer-trace plan SCENARIO -o plan.npz`)", file=source)
        scenario = source / "scenario.toml"
        return plan, scenario if scenario.exists() else None
    if not source.exists():
        raise UserError("no such run folder or plan file", file=source)
    sibling = source.parent / "scenario.toml"
    return source, sibling if sibling.exists() else None


def read_plan(source: str | Path) -> PlanSamples:
    """Read plan.npz (from a run folder or the file itself); a missing or malformed file is a UserError."""
    import zipfile

    plan_file, scenario_file = locate_plan(source)
    if not zipfile.is_zipfile(plan_file):
        raise UserError("not a plan.npz file (not a NumPy .npz archive)", file=plan_file)
    try:
        with np.load(plan_file, allow_pickle=False) as data:
            arrays = {k: data[k] for k in ("joint_names", "t", "q", "qd", "qdd", "waypoint_t") if k in data}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise UserError(f"not a plan.npz file ({' '.join(str(error).split()) or type(error).__name__})",
                        file=plan_file) from None
    missing = [k for k in ("joint_names", "t", "q", "qd", "qdd") if k not in arrays]
    if missing:
        raise UserError(f"not a plan.npz file: no {', '.join(missing)}", file=plan_file)
    names = tuple(str(n) for n in arrays["joint_names"])
    t = np.asarray(arrays["t"], dtype=float)
    n = len(names)
    for key in ("q", "qd", "qdd"):
        if arrays[key].shape != (len(t), n):
            raise UserError(f"{key} has shape {arrays[key].shape}, expected ({len(t)}, {n})", file=plan_file)
    if len(t) < 2 or not np.all(np.diff(t) > 0) or t[0] != 0.0:
        raise UserError("t must start at 0 and increase, with at least two samples", file=plan_file)
    absent = [j for j in ARM_JOINTS if j not in names]
    if absent:
        raise UserError(f"the plan has no joint {absent[0]} (joints: {', '.join(names)})", file=plan_file)
    rate = 1.0 / float(t[1] - t[0])
    duration = float(arrays["waypoint_t"][-1]) if "waypoint_t" in arrays and len(arrays["waypoint_t"]) else float(t[-1])
    return PlanSamples(file=plan_file, joint_names=names, t=t, q=np.asarray(arrays["q"], float),
                       qd=np.asarray(arrays["qd"], float), qdd=np.asarray(arrays["qdd"], float),
                       duration=duration, rate=rate, acceleration_limit=_scenario_acceleration(scenario_file),
                       scenario_file=scenario_file)


def _scenario_acceleration(scenario_file: Path | None) -> float | None:
    if scenario_file is None:
        return None
    value = read_toml(scenario_file).get("trajectory", {}).get("acceleration_limit")
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def select_rows(plan: PlanSamples, rate: float) -> Exported:
    """The plan's samples at ``rate`` Hz (``rate`` must divide the plan's sample rate), arm joints only."""
    if not (rate > 0 and math.isfinite(rate)):
        raise UserError(f"--rate must be a positive number of Hz, got {rate!r}")
    step = plan.rate / rate
    if abs(step - round(step)) > 1e-6 or round(step) < 1:
        raise UserError(f"--rate {rate:g} Hz does not divide the plan's sample rate {plan.rate:g} Hz; valid: "
                        f"{plan.rate:g} / n Hz, e.g. " + ", ".join(f"{plan.rate / k:g}" for k in (1, 2, 5, 10, 20, 100)
                                                                      if plan.rate / k >= 1))
    step = int(round(step))
    count = int(math.ceil(plan.duration * rate - 1e-9)) + 1
    index = np.minimum(np.arange(count) * step, len(plan.t) - 1)
    columns = [plan.joint_names.index(j) for j in ARM_JOINTS]
    q = plan.q[index][:, columns]
    qd = plan.qd[index][:, columns]
    qdd = plan.qdd[index][:, columns]
    beyond = np.arange(count) * step > len(plan.t) - 1  # past the plan's last sample: held at rest
    qd[beyond] = 0.0
    qdd[beyond] = 0.0
    return Exported(t=np.arange(count) / rate, q=q, qd=qd, qdd=qdd, rate=rate, duration=plan.duration)


# ------------------------------------------------------------------------------- checks


def _first(mask: np.ndarray) -> tuple[int, int] | None:
    hits = np.argwhere(mask)
    return None if not len(hits) else (int(hits[0, 0]), int(hits[0, 1]))


def plan_robot(plan: PlanSamples):
    """The robot to check against: the run's own when its scenario.toml names a URDF or MJCF in ``[robot]``,
    else the embedded Sawyer."""
    if plan.scenario_file is not None:
        robot_table = read_toml(plan.scenario_file).get("robot", {})
        if isinstance(robot_table, dict) and (robot_table.get("urdf") or robot_table.get("mjcf")):
            scenario = load_scenario(plan.scenario_file).scenario
            return load_robot(scenario.robot, scenario.sim, source=str(plan.scenario_file))
    return load_sawyer()


def check_trajectory(plan: PlanSamples, acceleration_limit: float, robot=None) -> None:
    """Raise a one-line UserError naming the first (in time) sample over a joint, velocity, acceleration or
    effort limit, or in self-collision (module docstring). ``robot`` defaults to :func:`plan_robot`."""
    if robot is None:
        robot = plan_robot(plan)
    names = list(robot.joint_names)
    joints = [n for n in plan.joint_names if n in names]
    plan_cols = [plan.joint_names.index(j) for j in joints]
    robot_cols = [names.index(j) for j in joints]
    q, qd, qdd = plan.q[:, plan_cols], plan.qd[:, plan_cols], plan.qdd[:, plan_cols]
    lower, upper = np.asarray(robot.lower)[robot_cols], np.asarray(robot.upper)[robot_cols]
    vmax = np.asarray(robot.velocity_limits)[robot_cols]
    tol = 1e-9
    problems = []  # (sample index, message)
    hit = _first((q < lower - tol) | (q > upper + tol))
    if hit:
        k, j = hit
        problems.append((k, (f"{joints[j]} at {q[k, j]:.4f} rad is outside its range "
                             f"[{lower[j]:.4f}, {upper[j]:.4f}] rad")))
    hit = _first(np.abs(qd) > vmax * (1 + _LIMIT_SLACK))
    if hit:
        k, j = hit
        problems.append((k, (f"{joints[j]} moves at {abs(qd[k, j]):.4f} rad/s, over its velocity limit "
                             f"{vmax[j]:.4f} rad/s")))
    hit = _first(np.abs(qdd) > acceleration_limit * (1 + _LIMIT_SLACK))
    if hit:
        k, j = hit
        problems.append((k, (f"{joints[j]} accelerates at {abs(qdd[k, j]):.4f} rad/s^2, over the acceleration "
                             f"limit {acceleration_limit:g} rad/s^2")))
    torque = first_torque_excess(robot, plan, limit_index=min(p[0] for p in problems) if problems else None)
    if torque:
        problems.append(torque)
    collision = first_self_collision(robot, plan, limit_index=min(p[0] for p in problems) if problems else None)
    if collision:
        problems.append(collision)
    if problems:
        k, message = min(problems, key=lambda p: p[0])
        raise UserError(f"refused: at t = {plan.t[k]:.3f} s {message}; nothing written", file=plan.file)


def _check_indices(plan: PlanSamples, limit_index: int | None) -> np.ndarray:
    """The samples checked every :data:`COLLISION_INTERVAL` s (and the last), up to ``limit_index``."""
    step = max(1, int(round(COLLISION_INTERVAL * plan.rate)))
    indices = np.arange(0, len(plan.t), step)
    if indices[-1] != len(plan.t) - 1:
        indices = np.r_[indices, len(plan.t) - 1]
    return indices if limit_index is None else indices[indices <= limit_index]


def first_torque_excess(robot, plan: PlanSamples, limit_index: int | None = None) -> tuple[int, str] | None:
    """The first plan sample (every :data:`COLLISION_INTERVAL` s, up to ``limit_index``) where MuJoCo's inverse
    dynamics of the robot (its joint damping and armature; no tool, no contact) asks a joint for more than its
    effort limit, as ``(index, message)``; None if there is none."""
    model = robot.model.__copy__()  # free of contacts and constraints: the torque the motion itself needs
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    data = mujoco.MjData(model)
    names = list(robot.joint_names)
    effort = np.asarray(robot.effort_limits, dtype=float)
    joints = [n for n in names if n in plan.joint_names]
    plan_cols = [plan.joint_names.index(n) for n in joints]
    ids = [model.joint(n).id for n in joints]
    qadr, dadr = model.jnt_qposadr[ids], model.jnt_dofadr[ids]
    limit = effort[[names.index(n) for n in joints]]
    checked = np.isfinite(limit) & (limit > 0)
    if not checked.any():
        return None
    full = np.array(robot.neutral_q, dtype=float)
    for k in _check_indices(plan, limit_index):
        full[qadr] = plan.q[k, plan_cols]
        data.qpos[:] = full
        data.qvel[:] = 0.0
        data.qacc[:] = 0.0
        data.qvel[dadr] = plan.qd[k, plan_cols]
        data.qacc[dadr] = plan.qdd[k, plan_cols]
        mujoco.mj_inverse(model, data)
        tau = np.abs(data.qfrc_inverse[dadr])
        over = checked & (tau > limit * (1 + _LIMIT_SLACK))
        if over.any():
            j = int(np.flatnonzero(over)[0])
            return int(k), (f"{joints[j]} needs {tau[j]:.2f} N*m (inverse dynamics), over its effort limit "
                            f"{limit[j]:g} N*m")
    return None


def first_self_collision(robot, plan: PlanSamples, limit_index: int | None = None) -> tuple[int, str] | None:
    """The first plan sample (every :data:`COLLISION_INTERVAL` s, and up to ``limit_index``) where two robot
    bodies penetrate, as ``(index, message)``; None if there is none."""
    model = robot.model
    data = mujoco.MjData(model)
    names = list(robot.joint_names)
    full = np.array(robot.neutral_q, dtype=float)
    plan_cols = [plan.joint_names.index(n) for n in names if n in plan.joint_names]
    robot_cols = [names.index(n) for n in names if n in plan.joint_names]
    for k in _check_indices(plan, limit_index):
        full[robot_cols] = plan.q[k, plan_cols]
        data.qpos[:] = full
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        for c in data.contact[: data.ncon]:
            b1, b2 = int(model.geom_bodyid[c.geom1]), int(model.geom_bodyid[c.geom2])
            if c.dist < -CONTACT_TOLERANCE and b1 != 0 and b2 != 0:
                return int(k), (f"the robot collides with itself: {model.body(b1).name} / {model.body(b2).name} "
                                f"{-c.dist * 1e3:.1f} mm deep")
    return None


# ------------------------------------------------------------------------------- writers


def _number(value: float) -> str:
    """A float as the shortest text that reads back to the same value, with a '.' so that YAML 1.1
    loaders (PyYAML, used by the ros2 CLI) read it as a float (``1e-05`` would be a string)."""
    text = repr(float(value))
    if "e" in text and "." not in text:
        text = text.replace("e", ".0e")
    return text


def intera_csv(rows: Exported, gripper: float) -> str:
    """The Intera SDK playback CSV (module docstring)."""
    out = io.StringIO()
    out.write("time," + ",".join(ARM_JOINTS) + ",right_gripper\n")
    g = _number(gripper)
    for t, q in zip(rows.t, rows.q):
        out.write(_number(t) + "," + ",".join(_number(v) for v in q) + "," + g + "\n")
    return out.getvalue()


def plain_csv(rows: Exported) -> str:
    """``t, q_*, qd_*, qdd_*`` per joint."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["t"] + [f"q_{j}" for j in ARM_JOINTS] + [f"qd_{j}" for j in ARM_JOINTS]
                    + [f"qdd_{j}" for j in ARM_JOINTS])
    for k in range(len(rows.t)):
        writer.writerow([_number(rows.t[k])] + [_number(v) for v in rows.q[k]] + [_number(v) for v in rows.qd[k]]
                        + [_number(v) for v in rows.qdd[k]])
    return out.getvalue()


def _stamp(k: int, rate: float) -> tuple[int, int]:
    total = int(round(k * 1e9 / rate))
    return divmod(total, 1_000_000_000)


def joint_trajectory_message(rows: Exported) -> dict:
    """The JointTrajectory as nested dicts (field names of the ROS 2 message)."""
    points = []
    for k in range(len(rows.t)):
        sec, nanosec = _stamp(k, rows.rate)
        points.append({"positions": rows.q[k].tolist(), "velocities": rows.qd[k].tolist(),
                       "accelerations": rows.qdd[k].tolist(), "effort": [],
                       "time_from_start": {"sec": sec, "nanosec": nanosec}})
    return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
            "joint_names": list(ARM_JOINTS), "points": points}


def ros2_yaml(rows: Exported) -> str:
    """The JointTrajectory as one flow-style YAML mapping, one point per line."""
    def numbers(values) -> str:
        return "[" + ", ".join(_number(v) for v in values) + "]"

    lines = ["{header: {stamp: {sec: 0, nanosec: 0}, frame_id: ''},",
             " joint_names: [" + ", ".join(ARM_JOINTS) + "],", " points: ["]
    for k in range(len(rows.t)):
        sec, nanosec = _stamp(k, rows.rate)
        lines.append(f"  {{positions: {numbers(rows.q[k])}, velocities: {numbers(rows.qd[k])}, "
                     f"accelerations: {numbers(rows.qdd[k])}, effort: [], "
                     f"time_from_start: {{sec: {sec}, nanosec: {nanosec}}}}}" + ("," if k + 1 < len(rows.t) else ""))
    lines.append(" ]}")
    return "\n".join(lines) + "\n"


def write_ros2_mcap(rows: Exported, destination: Path) -> Path:
    """One JointTrajectory message on :data:`ROS2_TOPIC`, ROS 2 (CDR) encoding, atomically."""
    from mcap_ros2.writer import Writer

    with atomic_open(destination, "wb") as handle:
        writer = Writer(handle)
        schema = writer.register_msgdef("trajectory_msgs/msg/JointTrajectory", JOINT_TRAJECTORY_MSGDEF)
        writer.write_message(topic=ROS2_TOPIC, schema=schema, message=joint_trajectory_message(rows),
                             log_time=0, publish_time=0)
        writer.finish()
    return destination


# ------------------------------------------------------------------------------- the command


def export(source: str | Path, fmt: str, output: str | Path, rate: float = 100.0, gripper: float = GRIPPER_OPEN,
           acceleration_limit: float | None = None, robot=None) -> tuple[Path, Exported]:
    """Read, check and write (module docstring); returns the file written and the rows."""
    if fmt not in FORMATS:
        raise UserError(f"--format {fmt!r} is not valid; valid: {', '.join(FORMATS)}")
    if not (0.0 <= gripper <= GRIPPER_OPEN + 1e-9):
        raise UserError(f"--gripper {gripper:g} m is outside the gripper's range [0, {GRIPPER_OPEN}] m")
    plan = read_plan(source)
    rows = select_rows(plan, rate)
    limit = (acceleration_limit if acceleration_limit is not None
             else (plan.acceleration_limit or DEFAULT_ACCELERATION_LIMIT))
    check_trajectory(plan, limit, robot)
    output = Path(output)
    if fmt == "ros2" and output.suffix.lower() == ".mcap":
        return write_ros2_mcap(rows, output), rows
    writers = {"intera": lambda: intera_csv(rows, gripper), "csv": lambda: plain_csv(rows),
               "ros2": lambda: ros2_yaml(rows)}
    text = writers[fmt]()
    with atomic_open(output, "w", encoding="utf-8", newline="") as handle:
        handle.write(text)
    return output, rows


def describe(rows: Exported) -> str:
    """Duration, rate, first and last configuration (the command prints it)."""
    def config(q: np.ndarray) -> str:
        return " ".join(f"{v:+.4f}" for v in q)

    return (f"duration {rows.duration:.3f} s, {len(rows.t)} rows at {rows.rate:g} Hz "
            f"(joints {', '.join(ARM_JOINTS)})\n"
            f"first configuration (rad): {config(rows.q[0])}\n"
            f"last configuration (rad):  {config(rows.q[-1])}\n"
            "on a real arm, move to the first configuration slowly first (see docs/export.md)")

