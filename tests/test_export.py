"""Export: Intera CSV read back as the playback script parses it, ROS 2 YAML and MCAP read back, refusals."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from sawyer_trace.cli import main
from sawyer_trace.model import load_sawyer, sample_configurations

ARM = [f"right_j{i}" for i in range(7)]
DURATION = 2.0
RATE = 1000.0
DELTA = np.array([0.3, -0.2, 0.25, 0.3, -0.3, 0.2, 0.4])  # rad, arm joints


@pytest.fixture(scope="module")
def robot():
    return load_sawyer()


def min_jerk(robot, t, duration=DURATION, delta=DELTA):
    """q, qd, qdd of a minimum-jerk move from the neutral pose by ``delta`` (arm joints), analytically."""
    names = list(robot.joint_names)
    arm = [names.index(j) for j in ARM]
    tau = np.clip(np.asarray(t) / duration, 0.0, 1.0)[:, None]
    s = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
    ds = (30 * tau ** 2 - 60 * tau ** 3 + 30 * tau ** 4) / duration
    dds = (60 * tau - 180 * tau ** 2 + 120 * tau ** 3) / duration ** 2
    q = np.tile(robot.neutral_q, (len(tau), 1))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    q[:, arm] += s * delta
    qd[:, arm] = ds * delta
    qdd[:, arm] = dds * delta
    return q, qd, qdd


def write_plan_file(path, robot, q, qd, qdd, t, duration):
    np.savez(path, joint_names=np.array(robot.joint_names), t=t, q=q, qd=qd, qdd=qdd,
             waypoint_t=np.array([0.0, duration]))
    return path


@pytest.fixture()
def plan_file(tmp_path, robot):
    t = np.arange(int(DURATION * RATE) + 1) / RATE
    return write_plan_file(tmp_path / "plan.npz", robot, *min_jerk(robot, t), t, DURATION)


def expected(robot, times):
    names = list(robot.joint_names)
    arm = [names.index(j) for j in ARM]
    q, qd, qdd = min_jerk(robot, np.asarray(times))
    return q[:, arm], qd[:, arm], qdd[:, arm]


def test_intera_csv_as_the_playback_script_reads_it(tmp_path, robot, plan_file, capsys):
    out = tmp_path / "traj.csv"
    assert main(["export", str(plan_file), "--format", "intera", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "duration 2.000 s" in printed and "201 rows at 100 Hz" in printed and "first configuration" in printed
    # joint_trajectory_file_playback.py: names from the split header, floats of every non-empty field,
    # the first column as time whatever its name, the rest zipped with the names
    lines = out.read_text().splitlines()
    joint_names = lines[0].rstrip().split(",")
    assert joint_names == ["time", *ARM, "right_gripper"]
    times, commands = [], []
    for line in lines[1:]:
        values = [float(x) for x in line.rstrip().split(",") if len(x) > 0]
        times.append(values[0])
        commands.append(dict(zip(joint_names[1:], values[1:])))
    times = np.array(times)
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    assert np.allclose(np.diff(times), 0.01, atol=1e-12) and len(times) == 201
    for command in commands:  # every row carries every joint and the gripper
        assert set(command) == {*ARM, "right_gripper"} and command["right_gripper"] == pytest.approx(0.041667)
    q, _, _ = expected(robot, times)
    assert np.abs(np.array([[c[j] for j in ARM] for c in commands]) - q).max() < 1e-9
    assert main(["export", str(plan_file), "--format", "intera", "-o", str(out), "--gripper", "0.01"]) == 0
    assert out.read_text().splitlines()[1].endswith(",0.01")


def _check_points(robot, points):
    times = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in points])
    assert np.allclose(times, np.arange(len(points)) / 100.0, atol=1e-9)
    q, qd, qdd = expected(robot, np.arange(len(points)) / 100.0)
    for key, want in (("positions", q), ("velocities", qd), ("accelerations", qdd)):
        got = np.array([p[key] for p in points], dtype=float)
        assert got.shape == want.shape and np.abs(got - want).max() < 1e-9


def test_ros2_yaml_reads_back_for_topic_pub_and_send_goal(tmp_path, robot, plan_file):
    out = tmp_path / "traj.yaml"
    assert main(["export", str(plan_file), "--format", "ros2", "-o", str(out)]) == 0
    text = out.read_text()
    message = yaml.safe_load(text)  # the loader ros2 topic pub uses
    assert message["joint_names"] == ARM and message["header"]["stamp"] == {"sec": 0, "nanosec": 0}
    _check_points(robot, message["points"])
    goal = yaml.safe_load("{trajectory: " + text + "}")  # ros2 action send_goal ... "{trajectory: $(cat FILE)}"
    assert goal["trajectory"]["points"][-1] == message["points"][-1]
    assert all(isinstance(v, float) for p in message["points"] for v in p["velocities"])


def test_ros2_mcap_reads_back(tmp_path, robot, plan_file):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = tmp_path / "traj.mcap"
    assert main(["export", str(plan_file), "--format", "ros2", "-o", str(out)]) == 0
    with out.open("rb") as handle:
        messages = list(make_reader(handle, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(messages) == 1
    schema, channel, _, msg = messages[0]
    assert channel.topic == "/joint_trajectory" and channel.message_encoding == "cdr"
    assert schema.name == "trajectory_msgs/msg/JointTrajectory" and schema.encoding == "ros2msg"
    assert list(msg.joint_names) == ARM
    points = [{"positions": p.positions, "velocities": p.velocities, "accelerations": p.accelerations,
               "time_from_start": {"sec": p.time_from_start.sec, "nanosec": p.time_from_start.nanosec}}
              for p in msg.points]
    _check_points(robot, points)


def _refused(capsys, *args) -> str:
    assert main(["export", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


def test_over_the_velocity_limit_is_refused(tmp_path, robot, capsys):
    duration = 0.25  # the same move 8 times faster: peak speed 1.875 * 0.4 / 0.25 = 3 rad/s on right_j6
    t = np.arange(int(duration * RATE) + 1) / RATE
    plan = write_plan_file(tmp_path / "fast.npz", robot, *min_jerk(robot, t, duration), t, duration)
    out = tmp_path / "x.csv"
    err = _refused(capsys, str(plan), "--format", "csv", "-o", str(out), "--acceleration-limit", "1000")
    vmax = dict(zip(robot.joint_names, robot.velocity_limits))
    # the first joint to exceed its limit: the one with the largest |delta| / vmax
    first = ARM[int(np.argmax(np.abs(DELTA) / np.array([vmax[j] for j in ARM])))]
    assert "velocity limit" in err and first in err and "nothing written" in err and not out.exists()


def test_acceleration_limit_of_the_run_and_joint_range(tmp_path, robot, plan_file, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "plan.npz").write_bytes(plan_file.read_bytes())
    (run / "scenario.toml").write_text("[trajectory]\nacceleration_limit = 0.5\n")
    # peak |qdd| = 5.7735 |delta| / T^2 = 0.577 rad/s^2 on right_j6 > 0.5
    err = _refused(capsys, str(run), "--format", "intera", "-o", str(tmp_path / "a.csv"))
    assert "acceleration limit 0.5" in err and "right_j6" in err
    t = np.arange(101) / RATE
    q, qd, qdd = min_jerk(robot, t, 0.1, np.zeros(7))
    q[:, list(robot.joint_names).index("right_j0")] = robot.upper[list(robot.joint_names).index("right_j0")] + 0.01
    plan = write_plan_file(tmp_path / "range.npz", robot, q, qd, qdd, t, 0.1)
    err = _refused(capsys, str(plan), "--format", "intera", "-o", str(tmp_path / "b.csv"))
    assert "right_j0" in err and "outside its range" in err and "t = 0.000 s" in err


def test_over_the_effort_limit_is_refused(tmp_path, robot, capsys):
    """At rest in the neutral pose but asked for 200 rad/s² on right_j1 (within --acceleration-limit): the
    inverse dynamics needs far more than its 80 N·m; at 0 rad/s² only gravity, which it holds."""
    t = np.arange(21) / RATE
    q = np.tile(robot.neutral_q, (len(t), 1))
    qdd = np.zeros_like(q)
    qdd[10:, list(robot.joint_names).index("right_j1")] = 200.0
    plan = write_plan_file(tmp_path / "push.npz", robot, q, np.zeros_like(q), qdd, t, 0.02)
    err = _refused(capsys, str(plan), "--format", "csv", "-o", str(tmp_path / "d.csv"), "--acceleration-limit",
                   "1000")
    assert "right_j1" in err and "effort limit 80" in err and "t = 0.010 s" in err


def test_self_collision_is_refused(tmp_path, robot, capsys):
    import mujoco

    data = mujoco.MjData(robot.model)
    colliding = None
    for q in sample_configurations(robot.model, 400, seed=11):  # in range, but folded onto itself
        data.qpos[:] = q
        mujoco.mj_kinematics(robot.model, data)
        mujoco.mj_collision(robot.model, data)
        bodies = [(robot.model.geom_bodyid[c.geom1], robot.model.geom_bodyid[c.geom2])
                  for c in data.contact[:data.ncon] if c.dist < -1e-3]
        if any(a != 0 and b != 0 for a, b in bodies):
            colliding = q.copy()
            break
    assert colliding is not None
    t = np.arange(11) / RATE
    q = np.tile(colliding, (len(t), 1))
    plan = write_plan_file(tmp_path / "fold.npz", robot, q, np.zeros_like(q), np.zeros_like(q), t, 0.01)
    err = _refused(capsys, str(plan), "--format", "ros2", "-o", str(tmp_path / "c.yaml"))
    assert "collides with itself" in err and "mm deep" in err


def test_bad_rate_and_missing_plan(tmp_path, plan_file, capsys):
    err = _refused(capsys, str(plan_file), "--format", "csv", "-o", str(tmp_path / "x.csv"), "--rate", "33")
    assert "--rate 33 Hz does not divide" in err
    (tmp_path / "empty").mkdir()
    err = _refused(capsys, str(tmp_path / "empty"), "--format", "csv", "-o", str(tmp_path / "x.csv"))
    assert "no plan.npz" in err


def test_plain_csv_columns(tmp_path, robot, plan_file):
    import csv

    out = tmp_path / "plain.csv"
    assert main(["export", str(plan_file), "--format", "csv", "-o", str(out), "--rate", "50"]) == 0
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 101 and float(rows[1]["t"]) == 0.02
    q, _, qdd = expected(robot, [float(r["t"]) for r in rows])
    for j, name in enumerate(ARM):
        assert np.abs(np.array([float(r[f"qdd_{name}"]) for r in rows]) - qdd[:, j]).max() < 1e-9
        assert np.abs(np.array([float(r[f"q_{name}"]) for r in rows]) - q[:, j]).max() < 1e-9


def test_run_folder_of_the_text_scene_exports(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", "text", "--out", str(run), "--quiet", "--set", "output.video=false",
                 "--set", "output.plots=false", "--set", "output.mcap=false"]) == 0
    capsys.readouterr()
    out = tmp_path / "text.csv"
    assert main(["export", str(run), "--format", "intera", "-o", str(out)]) == 0
    with np.load(run / "plan.npz") as plan:
        names = list(plan["joint_names"])
        first = plan["q"][0, [names.index(j) for j in ARM]]
        duration = float(plan["waypoint_t"][-1])
    rows = out.read_text().splitlines()
    assert len(rows) - 1 == int(np.ceil(duration * 100 - 1e-9)) + 1
    assert np.array_equal(np.array([float(x) for x in rows[1].split(",")[1:8]]), first)
