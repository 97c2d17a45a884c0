"""Bringing your own robot: the official URDF with its meshes, an MJCF, and bad robot files.

Expected values: the embedded Sawyer's own run (an MJCF written from it must run to the same numbers),
MuJoCo's forward kinematics (for the kinematic URDF of an MJCF robot, composed here with scipy), and the
tracking bound of the issue (0.05 mm RMS).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from conftest import OFFICIAL_URDF, run_cli
from scipy.spatial.transform import Rotation

from sawyer_trace.errors import UserError
from sawyer_trace.model import load_mjcf, load_robot, load_sawyer, write_scene
from sawyer_trace.names import GEOM_GROUP_VISUAL, HOME_KEYFRAME
from sawyer_trace.runner import run_scenario
from sawyer_trace.scenario import load_scenario

#: A shorter circle run (less settling, a short approach), recordings off.
SHORT = ("sim.settle_time=0.05", "mapping.approach_points=5", "trajectory.trace_speed=0.1", "output.mcap=false",
         "output.video=false", "output.plots=false")
WALL = ("wall_s", "real_time_factor")


def _without_wall_clock(summary: dict) -> dict:
    return {k: (_without_wall_clock(v) if isinstance(v, dict) else v) for k, v in summary.items()
            if not k.endswith(WALL)}


@pytest.fixture(scope="module")
def embedded_run(tmp_path_factory):
    return run_scenario(load_scenario("circle", SHORT), tmp_path_factory.mktemp("embedded"), progress=False)


def test_official_urdf_with_meshes_traces_the_circle(official_description, tmp_path):
    overrides = (*SHORT, f"robot.urdf={OFFICIAL_URDF}", f"robot.packages=sawyer_description={official_description}")
    loaded = load_scenario("circle", overrides)
    robot = load_robot(loaded.scenario.robot, loaded.scenario.sim)
    visual_meshes = [g for g in range(robot.model.ngeom) if robot.model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
                     and robot.model.geom_group[g] == GEOM_GROUP_VISUAL]
    assert len(visual_meshes) >= 10  # the official STL meshes are what the video and Foxglove show
    result = run_scenario(loaded, tmp_path, progress=False)
    assert result.outcome.ok, result.outcome.reason
    assert result.summary["tracking"]["rms_mm"] <= 0.05
    assert result.summary["ik"]["failed"] == 0


def test_mjcf_written_by_convert_runs_like_the_embedded_urdf(embedded_run, tmp_path):
    scene = write_scene(load_sawyer(), tmp_path / "sawyer.xml")
    result = run_scenario(load_scenario("circle", (*SHORT, f"robot.mjcf={scene}")), tmp_path / "run", progress=False)
    assert result.outcome.ok
    assert _without_wall_clock(result.summary) == _without_wall_clock(embedded_run.summary)


def test_mjcf_robot_keeps_limits_and_writes_its_home_keyframe(tmp_path):
    source = load_sawyer()
    robot = load_mjcf(write_scene(source, tmp_path / "sawyer.xml"))
    assert robot.joint_names == source.joint_names
    np.testing.assert_array_equal(robot.velocity_limits, source.velocity_limits)
    np.testing.assert_array_equal(robot.effort_limits, source.effort_limits)
    key = robot.model.key(HOME_KEYFRAME).id
    np.testing.assert_array_equal(robot.model.key_qpos[key], source.home_q)
    assert robot.model.nkey == 1  # the written keyframe was replaced, not doubled


def test_kinematic_urdf_of_an_mjcf_robot_composes_to_mujocos_poses(tmp_path):
    """Joint origins (xyz, rpy) composed from the root reproduce MuJoCo's body poses at qpos0."""
    robot = load_mjcf(write_scene(load_sawyer(), tmp_path / "sawyer.xml"))
    model = robot.model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    root = ET.fromstring(robot.urdf_text)
    pose = {}
    for joint in root.findall("joint"):  # parents come first: MuJoCo orders bodies that way
        origin = joint.find("origin")
        offset = np.array([float(v) for v in origin.get("xyz").split()])
        rotation = Rotation.from_euler("xyz", [float(v) for v in origin.get("rpy").split()])
        parent = pose.get(joint.find("parent").get("link"), (np.zeros(3), Rotation.identity()))
        pose[joint.find("child").get("link")] = (parent[0] + parent[1].apply(offset), parent[1] * rotation)
    assert len(pose) == model.nbody - 1
    for b in range(1, model.nbody):
        position, rotation = pose[model.body(b).name]
        np.testing.assert_allclose(position, data.xpos[b], atol=1e-12)
        mujoco_rotation = Rotation.from_matrix(data.xmat[b].reshape(3, 3))
        assert (rotation.inv() * mujoco_rotation).magnitude() <= 1e-9
    moving = {j.get("name") for j in root.findall("joint") if j.get("type") != "fixed"}
    assert moving == set(robot.joint_names)


@pytest.mark.parametrize("case", ["missing_urdf", "mjcf_is_a_urdf", "both", "bad_package"])
def test_bad_robot_input_is_one_line_and_exit_2(case, tmp_path):
    if case == "missing_urdf":
        target = tmp_path / "nope.urdf"
        args, expect = [f"robot.urdf={target}"], "URDF file not found"
    elif case == "mjcf_is_a_urdf":
        target = tmp_path / "robot.xml"
        target.write_text("<robot name='r'><link name='a'/></robot>")
        args, expect = [f"robot.mjcf={target}"], "not an MJCF file"
    elif case == "both":
        args, expect = [f"robot.urdf={tmp_path / 'a.urdf'}", f"robot.mjcf={tmp_path / 'b.xml'}"], "not both"
    else:
        args, expect = ["robot.packages=sawyer_description"], "expected NAME=DIR"
    command = ["run", "circle", "--out", str(tmp_path / "out")]
    for a in args:
        command += ["--set", a]
    result = run_cli(*command)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and expect in lines[0], result.stderr
    assert "Traceback" not in result.stderr
    if case in ("missing_urdf", "mjcf_is_a_urdf"):
        assert str(target) in lines[0]
    assert not (tmp_path / "out").exists()


def test_a_malformed_mjcf_and_an_unknown_site_name_the_file_and_key(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody></mujoco>")
    loaded = load_scenario("circle", [f"robot.mjcf={bad}"])
    with pytest.raises(UserError, match="malformed XML") as caught:
        load_robot(loaded.scenario.robot, loaded.scenario.sim)
    assert caught.value.file == str(bad)
    scene = write_scene(load_sawyer(), tmp_path / "sawyer.xml")
    loaded = load_scenario("circle", [f"robot.mjcf={scene}", "robot.ee_site=no_such_site"])
    with pytest.raises(UserError, match="no site 'no_such_site'") as caught:
        load_robot(loaded.scenario.robot, loaded.scenario.sim)
    assert caught.value.field == "robot.ee_site" and "right_hand" in str(caught.value)


def test_robot_keys_override_the_profile():
    loaded = load_scenario("circle", ["robot.arm_joints=['right_j0', 'right_j1', 'right_j2', 'right_j3', "
                                      "'right_j4', 'right_j5', 'right_j6', 'head_pan']",
                                      f"robot.home=[0, -1.0, 0, 2.0, 0, 0.5, {math.pi}, 0.25]"])
    robot = load_robot(loaded.scenario.robot, loaded.scenario.sim)
    assert "head_pan" in robot.arm_joint_names and not robot.profile.held
    assert robot.home_q[robot.joint_names.index("head_pan")] == 0.25
    assert robot.home_q[robot.joint_names.index("right_j6")] == math.pi
    with pytest.raises(UserError, match="robot: home has 2 angles for 1 arm joints"):
        load_scenario("circle", ["robot.home=[0, 1]", "robot.arm_joints=['right_j0']"])
    loaded = load_scenario("circle", ["robot.home=[0, 1]"])  # the profile's seven arm joints
    with pytest.raises(UserError, match="2 angles given for the 7 arm joints") as caught:
        load_robot(loaded.scenario.robot, loaded.scenario.sim, source=loaded.source)
    assert caught.value.field == "robot.home" and caught.value.file == loaded.source
