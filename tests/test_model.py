"""The Sawyer model: the embedded description, URDF -> MuJoCo conversion, and `sawyer-trace convert`.

Expected values come from the official URDF in ../shared (parsed here with ElementTree, independently of
the converter), from MuJoCo compiling the official description itself, or from geometric facts.
"""

from __future__ import annotations

import dataclasses
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import OFFICIAL_URDF, run_cli

from sawyer_trace.errors import UserError
from sawyer_trace.model import (
    ConvertOptions,
    MeshWarning,
    contact_body_pairs,
    convert_urdf,
    load_sawyer,
    sample_configurations,
    velocity_limits_from_model,
    write_scene,
)
from sawyer_trace.resources import embedded_urdf_path
from sawyer_trace.world import add_height_field, add_image_plane

JOINTS_QPOS_ORDER = ("right_j0", "head_pan", "right_j1", "right_j2", "right_j3", "right_j4", "right_j5", "right_j6")


@pytest.fixture(scope="module")
def ours():
    return load_sawyer()


@pytest.fixture(scope="module")
def official(official_description):
    return convert_urdf(OFFICIAL_URDF, ConvertOptions(packages={"sawyer_description": str(official_description)}))


def _official_joint_table(path: Path) -> dict[str, dict[str, float]]:
    root = ET.parse(path).getroot()
    table = {}
    for j in root.findall("joint"):
        if j.get("type") == "revolute":
            limit = j.find("limit")
            table[j.get("name")] = {k: float(limit.get(k)) for k in ("lower", "upper", "velocity", "effort")}
    return table


def _neutral_from_yaml(description: Path) -> dict[str, float]:
    text = (description / "params" / "named_poses.yaml").read_text()
    names = re.findall(r"joint_names: \[([^\]]*)\]", text)
    neutral = re.findall(r"neutral: \[([^\]]*)\]", text)
    pose = {}
    for name_list, values in zip(names, neutral):
        for n, v in zip(name_list.split(","), values.split(",")):
            pose[n.strip().strip("'\"")] = float(v)
    return pose


def _rotation_angle(quat_a: np.ndarray, quat_b: np.ndarray) -> float:
    """Angle (rad) of the rotation between two unit quaternions, accurate near zero."""
    dot = abs(float(np.dot(quat_a, quat_b)))
    diff = quat_a - np.sign(np.dot(quat_a, quat_b) or 1.0) * quat_b
    return float(4 * np.arcsin(min(1.0, np.linalg.norm(diff) / 2))) if dot > 0.5 else float(2 * np.arccos(dot))


def _site_poses(model: mujoco.MjModel, qs: np.ndarray, site: str = "right_hand") -> tuple[np.ndarray, np.ndarray]:
    data = mujoco.MjData(model)
    sid = model.site(site).id
    pos, quat = [], []
    for q in qs:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos.append(data.site_xpos[sid].copy())
        qq = np.zeros(4)
        mujoco.mju_mat2Quat(qq, data.site_xmat[sid])
        quat.append(qq)
    return np.array(pos), np.array(quat)


# ----------------------------------------------------------------------------- the embedded model


def test_embedded_model_joints_actuators_and_hand_site(ours):
    m = ours.model
    assert m.njnt == 8
    assert tuple(m.joint(i).name for i in range(m.njnt)) == JOINTS_QPOS_ORDER
    assert all(m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE for i in range(m.njnt))
    assert m.nu == 8
    for a in range(m.nu):
        assert m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        assert m.actuator_gainprm[a, 0] == 1.0 and m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
        assert m.joint(m.actuator_trnid[a, 0]).name == m.actuator(a).name
    assert m.site("right_hand").id >= 0
    assert m.opt.timestep == pytest.approx(0.001)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for camera in ("front", "side", "top", "wrist"):
        assert m.camera(camera).id >= 0


def test_embedded_limits_match_official(ours, official_description):
    table = _official_joint_table(OFFICIAL_URDF)
    for i, name in enumerate(ours.joint_names):
        a = ours.model.actuator(name).id
        assert ours.model.actuator_ctrlrange[a].tolist() == [-table[name]["effort"], table[name]["effort"]]
        assert ours.effort_limits[i] == table[name]["effort"]
        assert ours.velocity_limits[i] == table[name]["velocity"]
        assert (ours.lower[i], ours.upper[i]) == (table[name]["lower"], table[name]["upper"])


def test_no_contacts_at_neutral(ours, official_description):
    pose = _neutral_from_yaml(official_description)
    q = np.array([pose[n] for n in ours.joint_names])
    np.testing.assert_array_equal(q, ours.neutral_q)
    data = mujoco.MjData(ours.model)
    assert contact_body_pairs(ours.model, data, q) == {}


def test_embedded_file_has_no_meshes_and_valid_inertias():
    root = ET.parse(embedded_urdf_path()).getroot()
    assert root.findall(".//mesh") == []
    shapes = {g.tag for g in root.findall(".//geometry/*")}
    assert shapes <= {"box", "cylinder", "sphere", "capsule"}
    for inertia in root.findall(".//inertia"):
        v = {k: float(inertia.get(k)) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")}
        matrix = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"],
                                                                                            v["izz"]]])
        assert np.linalg.eigvalsh(matrix).min() > 0


def test_embedded_numbers_are_the_official_ones(official_description):
    """Every joint origin, axis, limit and every inertial element carries the official text, digit for digit."""
    ours_root = ET.parse(embedded_urdf_path()).getroot()
    official_root = ET.parse(OFFICIAL_URDF).getroot()
    dummy = {"right_hand", "right_l1_2", "right_l2_2", "right_l4_2"}

    def joints(root):
        return {j.get("name"): (j.get("type"), j.find("parent").get("link"), j.find("child").get("link"),
                                j.find("origin").attrib, None if j.find("axis") is None else j.find("axis").attrib,
                                None if j.find("limit") is None else j.find("limit").attrib)
                for j in root.findall("joint")}

    assert joints(ours_root) == joints(official_root)
    ours_links = {link.get("name"): link for link in ours_root.findall("link")}
    assert set(ours_links) == {link.get("name") for link in official_root.findall("link")}
    for link in official_root.findall("link"):
        mine = ours_links[link.get("name")].find("inertial")
        theirs = link.find("inertial")
        assert (mine is None) == (theirs is None), link.get("name")
        if theirs is None:
            continue
        assert mine.find("origin").attrib == theirs.find("origin").attrib
        assert mine.find("mass").attrib == theirs.find("mass").attrib
        inertia_mine, inertia_theirs = dict(mine.find("inertia").attrib), dict(theirs.find("inertia").attrib)
        if link.get("name") in dummy:  # singular published matrix: products of inertia zeroed here
            for key in ("ixy", "ixz", "iyz"):
                assert float(inertia_mine.pop(key)) == 0.0
                inertia_theirs.pop(key)
        assert inertia_mine == inertia_theirs, link.get("name")


# ----------------------------------------------------------------------------- against the official URDF


def test_official_conversion_replaces_dae_and_repairs_inertias(official):
    report = official.report
    assert len(report.replaced_meshes) == 10
    assert all(a.endswith(".DAE") and b.endswith(".STL") for _, a, b in report.replaced_meshes)
    assert sorted(b for b, _ in report.repaired_inertias) == ["right_hand", "right_l1_2", "right_l2_2", "right_l4_2"]
    assert official.model.nmesh == 10
    assert "right_hand" in [s for s, _ in report.frame_sites]


def test_forward_kinematics_matches_official(ours, official):
    qs = sample_configurations(ours.model, 500, seed=11)
    pos_a, quat_a = _site_poses(ours.model, qs)
    pos_b, quat_b = _site_poses(official.model, qs)
    assert np.abs(pos_a - pos_b).max() <= 1e-9
    assert max(_rotation_angle(a, b) for a, b in zip(quat_a, quat_b)) <= 1e-9


def test_hand_site_reproduces_the_unfused_official_frame(official_description):
    """MuJoCo's own compile of the official URDF, static bodies kept: right_hand is a body there."""
    text = OFFICIAL_URDF.read_text().replace("package://sawyer_description/", f"{official_description}/")
    text = text.replace(".DAE", ".STL").replace('ixy="1.0E-08" ixz="1.0E-08"', 'ixy="0" ixz="0"')
    text = text.replace('iyz="1.0E-08"', 'iyz="0"').replace(
        '<robot name="sawyer">',
        '<robot name="sawyer"><mujoco><compiler fusestatic="false" strippath="false"/></mujoco>')
    raw = mujoco.MjSpec.from_string(text).compile()
    ours = load_sawyer()
    qs = sample_configurations(ours.model, 50, seed=5)
    data = mujoco.MjData(raw)
    pos, quat = _site_poses(ours.model, qs)
    for q, p, qq in zip(qs, pos, quat):
        data.qpos[:] = q
        mujoco.mj_kinematics(raw, data)
        np.testing.assert_allclose(data.body("right_hand").xpos, p, atol=1e-12)
        assert _rotation_angle(data.body("right_hand").xquat, qq) <= 1e-9


def test_masses_and_inertias_match_official(ours, official):
    mo, mf = ours.model, official.model
    assert mo.nbody == mf.nbody
    for i in range(1, mo.nbody):
        j = mf.body(mo.body(i).name).id
        assert mo.body_mass[i] == mf.body_mass[j]
        np.testing.assert_array_equal(mo.body_inertia[i], mf.body_inertia[j])
        np.testing.assert_array_equal(mo.body_ipos[i], mf.body_ipos[j])
        assert _rotation_angle(mo.body_iquat[i], mf.body_iquat[j]) <= 1e-12


def test_excluded_pairs_overlap_in_every_configuration(official_description):
    """The converter's excludes, checked against 600 fresh samples of the model without them."""
    options = ConvertOptions(packages={"sawyer_description": str(official_description)})
    robot = convert_urdf(OFFICIAL_URDF, options)
    profile_pairs = {tuple(sorted(p)) for p in robot.profile.collision_excludes}
    sampled = [(a, b, why) for a, b, why in robot.report.excludes if tuple(sorted((a, b))) not in profile_pairs]
    assert {tuple(sorted((a, b))) for a, b, _ in robot.report.excludes} >= profile_pairs
    for _a, _b, reason in sampled:
        assert "in contact in all" in reason
    bare = convert_urdf(OFFICIAL_URDF, ConvertOptions(packages=options.packages, exclude_samples=0),
                        dataclasses.replace(robot.profile, collision_excludes=()))
    bare_spec = bare.spec.copy()
    for exclude in list(bare_spec.excludes):
        bare_spec.delete(exclude)
    model = bare_spec.compile()
    data = mujoco.MjData(model)
    # the sampled excludes, and the profile's head / right_l1 (the official 0.18 m head sphere), never separate
    excluded = {tuple(sorted((a, b))) for a, b, _ in sampled} | {("head", "right_l1")}
    seen = {pair: 0 for pair in excluded}
    samples = sample_configurations(model, 600, seed=1234)
    separating = set()
    for q in samples:
        pairs = contact_body_pairs(model, data, q)
        for pair in excluded:
            seen[pair] += pair in pairs
        separating |= set(pairs)
    assert all(count == len(samples) for count in seen.values()), seen
    # pairs that separate somewhere were kept: they still collide in the converted model
    kept = separating - excluded
    assert kept, "other pairs separate in some configurations and must stay detectable"


def test_folded_back_elbow_still_collides(ours, official):
    for robot in (ours, official):
        q = robot.neutral_q.copy()
        q[list(robot.joint_names).index("right_j3")] = 3.0
        pairs = contact_body_pairs(robot.model, mujoco.MjData(robot.model), q)
        assert ("right_l1", "right_l4") in pairs or ("right_l1", "right_l5") in pairs, pairs


def test_gravity_torques_at_neutral_are_the_arm_alone(ours):
    m = ours.model
    data = mujoco.MjData(m)
    data.qpos[:] = ours.neutral_q
    mujoco.mj_inverse(m, data)
    with_contacts = data.qfrc_inverse.copy()
    m2 = ours.spec.copy().compile()
    m2.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    data2 = mujoco.MjData(m2)
    data2.qpos[:] = ours.neutral_q
    mujoco.mj_inverse(m2, data2)
    np.testing.assert_allclose(with_contacts, data2.qfrc_inverse, rtol=0, atol=1e-12)
    # and it is gravity: the same as the bias force at rest, of the order of the link weights times lever arms
    assert np.abs(with_contacts).max() < 80.0
    assert abs(with_contacts[list(ours.joint_names).index("right_j1")]) > 1.0


# ----------------------------------------------------------------------------- writing and reloading MJCF


@pytest.mark.parametrize("which", ["ours", "official"])
def test_written_mjcf_reloads_with_same_kinematics(which, tmp_path, request):
    robot = request.getfixturevalue(which)
    out = write_scene(robot, tmp_path / "scene.xml")
    reloaded = mujoco.MjModel.from_xml_path(str(out))
    assert reloaded.nmesh == robot.model.nmesh
    assert reloaded.nu == 8 and reloaded.opt.timestep == robot.model.opt.timestep
    qs = sample_configurations(robot.model, 100, seed=3)
    pos_a, quat_a = _site_poses(robot.model, qs)
    pos_b, quat_b = _site_poses(reloaded, qs)
    assert np.abs(pos_a - pos_b).max() <= 1e-9
    assert max(_rotation_angle(a, b) for a, b in zip(quat_a, quat_b)) <= 1e-9
    limits = velocity_limits_from_model(reloaded)
    assert [limits[n] for n in robot.joint_names] == robot.velocity_limits.tolist()


def test_tracing_surfaces_are_visual_only(ours):
    spec = ours.spec.copy()
    rgb = np.zeros((30, 40, 3), dtype=np.uint8)
    rgb[:, :20] = 255
    add_image_plane(spec, rgb, center=(0.6, 0.0, 0.08), size=(0.06, 0.045))
    x, y = np.meshgrid(np.linspace(-1, 1, 12), np.linspace(-1, 1, 10))
    add_height_field(spec, 0.3 + 0.05 * x * y, center_xy=(0.6, 0.0), size_xy=(0.25, 0.25), z_range=(0.25, 0.35))
    model = spec.compile()
    for name in ("image_plane", "surface"):
        g = model.geom(name)
        assert g.contype == 0 and g.conaffinity == 0
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    top = data.geom_xpos[model.geom("image_plane").id][2] + model.geom_size[model.geom("image_plane").id][2]
    assert top == pytest.approx(0.08, abs=1e-12)
    assert model.hfield_nrow[0] == 10 and model.hfield_ncol[0] == 12


# ----------------------------------------------------------------------------- the CLI and bad input


def test_convert_cli_writes_reloadable_scene(tmp_path):
    result = run_cli("convert", "-o", str(tmp_path / "scene.xml"), "--report")
    assert result.returncode == 0, result.stderr
    assert "conversion report" in result.stdout and "torque actuators added: 8" in result.stdout
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "scene.xml"))
    assert model.nu == 8 and model.site("right_hand").id >= 0


def test_convert_cli_resolves_ros_package_path(tmp_path, official_description):
    import os

    env_before = os.environ.get("ROS_PACKAGE_PATH")
    os.environ["ROS_PACKAGE_PATH"] = str(official_description.parent)
    try:
        result = run_cli("convert", str(OFFICIAL_URDF), "-o", str(tmp_path / "official.xml"))
    finally:
        if env_before is None:
            del os.environ["ROS_PACKAGE_PATH"]
        else:
            os.environ["ROS_PACKAGE_PATH"] = env_before
    assert result.returncode == 0, result.stderr
    assert len(list((tmp_path / "official_meshes").glob("*.STL"))) == 10
    assert mujoco.MjModel.from_xml_path(str(tmp_path / "official.xml")).nmesh == 10


def _write_urdf(folder: Path, body: str) -> Path:
    path = folder / "robot.urdf"
    path.write_text(f'<?xml version="1.0"?>\n<robot name="r">\n<link name="base"/>\n{body}\n</robot>\n')
    return path


_ONE_LINK = ("""<link name="a"><inertial><mass value="1"/>"""
             """<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
{geometry}</link>
<joint name="j" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
<limit effort="5" lower="-1" upper="1" velocity="2"/></joint>""")


@pytest.mark.parametrize("case", ["missing", "malformed", "missing_mesh", "unknown_package", "not_urdf"])
def test_bad_input_is_one_line_and_exit_2(case, tmp_path):
    out = tmp_path / "out" / "scene.xml"
    if case == "missing":
        urdf, expect = tmp_path / "nope.urdf", "URDF file not found"
    elif case == "malformed":
        urdf = tmp_path / "bad.urdf"
        urdf.write_text("<robot name='x'><link name='a'></robot>")
        expect = "malformed XML"
    elif case == "missing_mesh":
        urdf = _write_urdf(tmp_path, _ONE_LINK.format(
            geometry='<collision><geometry><mesh filename="meshes/gone.stl"/></geometry></collision>'))
        expect = "mesh file not found"
    elif case == "unknown_package":
        urdf = _write_urdf(tmp_path, _ONE_LINK.format(
            geometry='<visual><geometry><mesh filename="package://no_such_pkg/m.stl"/></geometry></visual>'))
        expect = "unknown package 'no_such_pkg'"
    else:
        urdf = tmp_path / "model.urdf"
        urdf.write_text("<mujoco/>")
        expect = "not a URDF"
    result = run_cli("convert", str(urdf), "-o", str(out))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert str(urdf) in lines[0] and expect in lines[0]
    assert "Traceback" not in result.stderr
    assert not out.parent.exists()


def test_unreadable_visual_mesh_is_dropped_with_a_warning(tmp_path):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "shell.dae").write_text("<COLLADA/>")
    urdf = _write_urdf(tmp_path, _ONE_LINK.format(
        geometry='<visual><geometry><mesh filename="meshes/shell.dae"/></geometry></visual>'
                 '<collision><geometry><sphere radius="0.05"/></geometry></collision>'))
    with pytest.warns(MeshWarning, match="shell.dae"):
        robot = convert_urdf(urdf, ConvertOptions(scene=False))
    assert [Path(f).name for _, f, _ in robot.report.dropped_meshes] == ["shell.dae"]
    assert robot.model.nmesh == 0


def test_dae_falls_back_to_stl_of_same_stem(tmp_path, official_description):
    (tmp_path / "meshes").mkdir()
    stl = official_description / "meshes" / "sawyer_pv" / "head.STL"
    (tmp_path / "meshes" / "head.STL").write_bytes(stl.read_bytes())
    urdf = _write_urdf(tmp_path, _ONE_LINK.format(
        geometry='<visual><geometry><mesh filename="meshes/head.DAE"/></geometry></visual>'))
    robot = convert_urdf(urdf, ConvertOptions(scene=False))
    assert robot.model.nmesh == 1
    assert robot.report.replaced_meshes[0][2].endswith("head.STL")


def test_package_option_must_name_a_folder():
    with pytest.raises(UserError, match="NAME=DIR"):
        from sawyer_trace.model import parse_package_args
        parse_package_args(["just_a_name"])


def _stl_box(path: Path, header: bytes) -> None:
    """A binary STL of a unit-ish tetrahedron with an 80-byte ``header`` (the header does not change the shape)."""
    import struct

    corners = [(0, 0, 0), (0.05, 0, 0), (0, 0.05, 0), (0, 0, 0.05)]
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    body = b"".join(struct.pack("<12fH", 0, 0, 0, *corners[a], *corners[b], *corners[c], 0) for a, b, c in faces)
    path.write_bytes(header.ljust(80, b" ") + struct.pack("<I", len(faces)) + body)


def test_write_scene_recopies_a_changed_mesh_of_the_same_size(tmp_path):
    (tmp_path / "meshes").mkdir()
    mesh = tmp_path / "meshes" / "part.stl"
    _stl_box(mesh, b"first")
    urdf = _write_urdf(tmp_path, _ONE_LINK.format(
        geometry='<visual><geometry><mesh filename="meshes/part.stl"/></geometry></visual>'))
    out = tmp_path / "out" / "scene.xml"
    write_scene(convert_urdf(urdf, ConvertOptions(scene=False)), out)
    copy = out.parent / "scene_meshes" / "part.stl"
    assert copy.read_bytes() == mesh.read_bytes()
    _stl_box(mesh, b"second")  # same size, other bytes
    write_scene(convert_urdf(urdf, ConvertOptions(scene=False)), out)
    assert copy.read_bytes() == mesh.read_bytes()


def test_write_scene_with_a_file_in_the_way_is_a_user_error(ours, tmp_path):
    (tmp_path / "blocked").write_text("a file, not a folder")
    with pytest.raises(UserError, match="exists and is not a folder") as caught:
        write_scene(ours, tmp_path / "blocked" / "scene.xml")
    assert caught.value.file == str(tmp_path / "blocked")
    spec_with_texture = ours.spec.copy()
    add_image_plane(spec_with_texture, np.zeros((4, 4, 3), dtype=np.uint8), center=(0.6, 0, 0.1), size=(0.1, 0.1))
    (tmp_path / "scene_meshes").write_text("in the way of the texture folder")
    robot = dataclasses.replace(ours, spec=spec_with_texture)
    with pytest.raises(UserError, match="exists and is not a folder"):
        write_scene(robot, tmp_path / "scene.xml")
    assert not (tmp_path / "scene.xml").exists()


def test_home_keyframe_is_the_profile_neutral_pose(ours):
    key = ours.model.key("home").id
    named = dict(zip(ours.joint_names, ours.model.key_qpos[key]))
    assert named == {**{n: 0.0 for n in ours.joint_names}, **ours.profile.home}
    assert named["right_j3"] == 2.18 and named["right_j6"] == 3.3161  # sawyer_description's named_poses.yaml
