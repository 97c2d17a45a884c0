"""MJCF in and out: a robot from an MJCF file, and the full-precision MJCF writer (``sawyer-trace convert``).

:func:`load_mjcf` reads an MJCF robot (one written by ``sawyer-trace convert``,
or another such as MuJoCo Menagerie's ``rethink_robotics_sawyer/sawyer.xml``):
its own actuators are replaced by one torque actuator per hinge or slide joint
(``ctrlrange`` = +/- the joint's force range, or the range its actuator could
apply: ``gear * ctrlrange`` of a motor, ``forcerange`` otherwise), velocity
limits come from ``velocity_limit:JOINT`` numerics where the file has them
(unlimited otherwise), the world dressing is added unless the file has a
``floor`` geom already, and the profile's home pose becomes the keyframe
``home``. An end-effector name that is a body but not a site gets a site at
the body's origin.

:func:`write_scene` writes a robot scene so that it reloads with the same
kinematics to the last bit of every pose value.
"""

from __future__ import annotations

import dataclasses
import filecmp
import os
import shutil
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from sawyer_trace.atomic import atomic_open, prepare_folder
from sawyer_trace.errors import UserError, read_xml
from sawyer_trace.model import repair
from sawyer_trace.model.profile import RobotProfile, sawyer_profile
from sawyer_trace.model.robot import ConversionReport, ConvertOptions, Robot, add_torque_actuators
from sawyer_trace.model.urdf import finish_robot
from sawyer_trace.names import FLOOR, VELOCITY_LIMIT_PREFIX

# ------------------------------------------------------------------------------- reading MJCF


def _effort_limit(spec: mujoco.MjSpec, joint: mujoco.MjsJoint) -> float:
    if joint.actfrclimited == mujoco.mjtLimited.mjLIMITED_TRUE or \
            (joint.actfrclimited == mujoco.mjtLimited.mjLIMITED_AUTO and joint.actfrcrange[1] > joint.actfrcrange[0]):
        return float(max(abs(joint.actfrcrange[0]), abs(joint.actfrcrange[1])))
    for actuator in spec.actuators:
        if actuator.trntype != mujoco.mjtTrn.mjTRN_JOINT or actuator.target != joint.name:
            continue
        if actuator.forcerange[1] > actuator.forcerange[0]:
            return float(max(abs(actuator.forcerange[0]), abs(actuator.forcerange[1])))
        if actuator.gaintype == mujoco.mjtGain.mjGAIN_FIXED and actuator.biastype == mujoco.mjtBias.mjBIAS_NONE \
                and actuator.ctrlrange[1] > actuator.ctrlrange[0]:  # a motor: force = gear * gain * control
            scale = abs(actuator.gear[0] * actuator.gainprm[0])
            return float(scale * max(abs(actuator.ctrlrange[0]), abs(actuator.ctrlrange[1])))
    return np.inf


def load_mjcf(mjcf: str | os.PathLike, options: ConvertOptions = ConvertOptions(),
              profile: RobotProfile | None = None) -> Robot:
    """A robot from an MJCF file (see the module docstring); ``profile`` defaults to the Sawyer's where it fits."""
    path = Path(mjcf)
    _, root = read_xml(path, "MJCF", root="mujoco", name="an MJCF file")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as error:
        raise UserError(f"MuJoCo cannot read it: {' '.join(str(error).split())}", file=path) from None
    report = ConversionReport(source=str(path))
    efforts = {j.name: _effort_limit(spec, j) for j in spec.joints}
    velocity = {}
    for numeric in list(spec.numerics):
        if numeric.name.startswith(VELOCITY_LIMIT_PREFIX):
            velocity[numeric.name[len(VELOCITY_LIMIT_PREFIX):]] = float(numeric.data[0])
    for actuator in list(spec.actuators):
        spec.delete(actuator)
    add_torque_actuators(spec, efforts, options, report)
    spec.option.timestep = options.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    ee_site = (profile or sawyer_profile()).ee_site
    if spec.site(ee_site) is None and spec.body(ee_site) is not None:
        spec.body(ee_site).add_site(name=ee_site, group=4)
        report.frame_sites.append((ee_site, ee_site))
    dressed = any(g.name == FLOOR for g in spec.geoms)
    model = repair.compile_spec(spec, path)
    if dressed:
        options = dataclasses.replace(options, scene=False)
    robot = finish_robot(spec, model, path, options, report, profile, velocity=velocity, effort=efforts,
                         urdf_text="")  # no URDF yet: the kinematic one is made from the finished model
    return dataclasses.replace(robot, urdf_text=kinematic_urdf(robot.model))


def _number_list(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def kinematic_urdf(model: mujoco.MjModel) -> str:
    """A URDF of ``model``'s kinematic tree (no geometry, no inertia): one link per body, one joint per body
    named after its MuJoCo joint (``BODY_fixed`` for a body without one), origins from the compiled model
    (``rpy`` through scipy's Rotation), axes and limits of hinges and slides. What the recorders publish as
    ``/robot_description`` and lay ``/tf`` on for a robot that came as MJCF."""
    from scipy.spatial.transform import Rotation

    names = {model.body(i).name for i in range(model.nbody)}
    root_name = next(n for n in ("root", "mjcf_root", "mjcf_world") if n not in names)
    link = [root_name] + [model.body(b).name or f"body{b}" for b in range(1, model.nbody)]
    robot = ET.Element("robot", name=model.names[:model.names.index(b"\0")].decode() or "robot")
    for name in link:
        ET.SubElement(robot, "link", name=name)
    for b in range(1, model.nbody):
        first, count = model.body_jntadr[b], model.body_jntnum[b]
        kinds = [model.jnt_type[j] for j in range(first, first + count)]
        if count == 0:
            joint_type, joint_name = "fixed", f"{link[b]}_fixed"
        elif count == 1 and kinds[0] == mujoco.mjtJoint.mjJNT_HINGE:
            joint_type = "revolute" if model.jnt_limited[first] else "continuous"
            joint_name = model.joint(first).name
        elif count == 1 and kinds[0] == mujoco.mjtJoint.mjJNT_SLIDE:
            joint_type, joint_name = "prismatic", model.joint(first).name
        else:  # several joints, a ball or a free joint: a URDF cannot say it; its pose still moves on /tf
            joint_type, joint_name = "floating", model.joint(first).name
        joint = ET.SubElement(robot, "joint", name=joint_name, type=joint_type)
        w, x, y, z = model.body_quat[b]
        with warnings.catch_warnings():  # at gimbal lock scipy picks one of the equivalent triples: still exact
            warnings.simplefilter("ignore", UserWarning)
            rpy = Rotation.from_quat([x, y, z, w]).as_euler("xyz")
        ET.SubElement(joint, "origin", xyz=_number_list(model.body_pos[b]), rpy=_number_list(rpy))
        ET.SubElement(joint, "parent", link=link[model.body_parentid[b]])
        ET.SubElement(joint, "child", link=link[b])
        if joint_type in ("revolute", "continuous", "prismatic"):
            ET.SubElement(joint, "axis", xyz=_number_list(model.jnt_axis[first]))
            if joint_type != "continuous":
                ET.SubElement(joint, "limit", lower=repr(float(model.jnt_range[first, 0])),
                              upper=repr(float(model.jnt_range[first, 1])), effort="0", velocity="0")
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


# ------------------------------------------------------------------------------- writing MJCF


def write_scene(robot: Robot, output: str | os.PathLike) -> Path:
    """Write the robot scene as MJCF that reloads with ``MjModel.from_xml_path``.

    Mesh files are copied into ``<stem>_meshes/`` beside the XML (a copy already there is replaced when its
    content differs) and referenced relative to it; in-memory textures are saved as PNG files there too.
    A folder that cannot be made (a file in the way, no permission) is a one-line UserError.
    """
    import cv2

    output = Path(output)
    spec = robot.spec.copy()
    asset_dir_name = f"{output.stem}_meshes"
    copies: list[tuple[Path, str]] = []
    used: set[str] = set()
    for mesh in spec.meshes:
        source = Path(mesh.file)
        name = source.name
        stem, n = source.stem, 1
        while name in used:
            name, n = f"{stem}_{n}{source.suffix}", n + 1
        used.add(name)
        copies.append((source, name))
        mesh.file = name
    textures = []
    for tex in spec.textures:
        if tex.data and not tex.file:
            name = f"{tex.name}.png"
            pixels = np.frombuffer(tex.data, dtype=np.uint8).reshape(tex.height, tex.width, tex.nchannel)
            textures.append((name, pixels))
            tex.data = b""
            tex.file = f"{asset_dir_name}/{name}"
    if copies:
        spec.meshdir = asset_dir_name
    prepare_folder(output.parent)
    folder = output.parent / asset_dir_name
    if copies or textures:
        prepare_folder(folder)
        for source, name in copies:
            target = folder / name
            if not target.is_file() or not filecmp.cmp(target, source, shallow=False):
                with atomic_open(target, "wb") as handle, open(source, "rb") as original:
                    shutil.copyfileobj(original, handle)
        for name, pixels in textures:
            ok, png = cv2.imencode(".png", cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR))
            if not ok:
                raise UserError(f"OpenCV could not encode the texture {name} as PNG", file=folder / name)
            with atomic_open(folder / name, "wb") as handle:
                handle.write(png.tobytes())
    spec.modelfiledir = str(output.parent.resolve())
    model = spec.compile()
    xml = _full_precision_mjcf(spec.to_xml(), model)
    with atomic_open(output, "w", encoding="utf-8") as handle:
        handle.write(xml)
    return output


def _numbers(values: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in values)


def _full_precision_mjcf(xml: str, model: mujoco.MjModel) -> str:
    """MuJoCo's XML writer rounds to 6 significant digits; rewrite every pose with the compiled doubles.

    Frames written around fused elements are flattened: their children get their
    pose relative to the body, straight from the compiled model, so the written
    scene reloads with the same kinematics to the last bit of the pose values.
    """
    root = ET.fromstring(xml)
    kinds = {"body": mujoco.mjtObj.mjOBJ_BODY, "geom": mujoco.mjtObj.mjOBJ_GEOM, "site": mujoco.mjtObj.mjOBJ_SITE,
             "camera": mujoco.mjtObj.mjOBJ_CAMERA, "joint": mujoco.mjtObj.mjOBJ_JOINT}

    def flatten(parent: ET.Element) -> None:
        for index, child in enumerate(list(parent)):
            if child.tag == "frame":
                parent.remove(child)
                for k, grandchild in enumerate(list(child)):
                    parent.insert(index + k, grandchild)
        for child in parent:
            flatten(child)

    flatten(root)
    for element in root.iter():
        name = element.get("name")
        if element.tag not in kinds or name is None:
            continue
        i = mujoco.mj_name2id(model, kinds[element.tag], name)
        if i < 0:
            continue
        if element.tag == "body":
            element.set("pos", _numbers(model.body_pos[i]))
            element.set("quat", _numbers(model.body_quat[i]))
            inertial = element.find("inertial")
            if inertial is not None:
                inertial.attrib.pop("fullinertia", None)
                inertial.set("pos", _numbers(model.body_ipos[i]))
                inertial.set("quat", _numbers(model.body_iquat[i]))
                inertial.set("mass", repr(float(model.body_mass[i])))
                inertial.set("diaginertia", _numbers(model.body_inertia[i]))
        elif element.tag == "geom":
            pos, quat = model.geom_pos[i], model.geom_quat[i]
            # the compiled pose includes the mesh's own offset
            if int(model.geom_type[i]) == int(mujoco.mjtGeom.mjGEOM_MESH):
                mesh = model.geom_dataid[i]
                inverse, rotated = np.zeros(4), np.zeros(3)
                mujoco.mju_negQuat(inverse, model.mesh_quat[mesh])
                quat = quat.copy()
                mujoco.mju_mulQuat(quat, model.geom_quat[i], inverse)
                mujoco.mju_rotVecQuat(rotated, model.mesh_pos[mesh], quat)
                pos = model.geom_pos[i] - rotated
            element.set("pos", _numbers(pos))
            element.set("quat", _numbers(quat))
        elif element.tag == "site":
            element.set("pos", _numbers(model.site_pos[i]))
            element.set("quat", _numbers(model.site_quat[i]))
        elif element.tag == "camera":
            element.set("pos", _numbers(model.cam_pos[i]))
            element.set("quat", _numbers(model.cam_quat[i]))
        elif element.tag == "joint":
            element.set("pos", _numbers(model.jnt_pos[i]))
            element.set("axis", _numbers(model.jnt_axis[i]))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


