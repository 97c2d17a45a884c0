"""URDF -> MuJoCo: package lookup, mesh resolution, conversion into a :class:`~sawyer_trace.model.robot.Robot`.

:func:`convert_urdf` turns a URDF (the embedded Sawyer description or any
other, e.g. Rethink's official one with its STL meshes) into a compiled
:class:`mujoco.MjModel` ready for torque control:

1. ``package://NAME/...`` mesh URIs resolve through an explicit package map,
   then ``ROS_PACKAGE_PATH`` and ``AMENT_PREFIX_PATH``. A mesh MuJoCo cannot
   read (COLLADA ``.dae``) or that is missing is replaced by a readable file of
   the same stem in the same folder (``.stl``, ``.obj``, ``.msh``); a visual
   mesh with no replacement is dropped with a warning; a collision mesh with no
   replacement is an error.
2. MuJoCo parses the URDF with visuals kept and static bodies not yet fused.
3. Repairs (:mod:`sawyer_trace.model.repair`): inertias, fixed frames kept as
   sites, static bodies fused, geoms named and grouped.
4. One torque (motor) actuator per joint, ``ctrlrange`` = +/- the URDF
   effort; joint damping and armature as asked; 1 ms timestep; the
   ``implicitfast`` integrator (implicit in velocity-dependent forces, so
   actuator damping and joint damping stay stable at 1 ms).
5. The world around the robot (:func:`sawyer_trace.world.add_world`: floor
   under the lowest point of the robot, lights) and the cameras of the profile
   (:func:`~sawyer_trace.model.robot.add_cameras`);
   the profile's home pose as the keyframe ``home``.
6. Collision pairs that overlap in every sampled configuration become excludes.

Every change is recorded in a :class:`~sawyer_trace.model.robot.ConversionReport`.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from sawyer_trace.errors import UserError, read_xml
from sawyer_trace.model import repair
from sawyer_trace.model.profile import RobotProfile, sawyer_profile
from sawyer_trace.model.robot import (
    ConversionReport,
    ConvertOptions,
    Robot,
    add_cameras,
    add_torque_actuators,
    joint_ranges,
)
from sawyer_trace.names import HOME_KEYFRAME, VELOCITY_LIMIT_PREFIX
from sawyer_trace.resources import embedded_urdf_path
from sawyer_trace.world import add_world

#: Mesh formats MuJoCo reads.
READABLE_MESH_SUFFIXES = (".stl", ".obj", ".msh")


class MeshWarning(UserWarning):
    """A visual mesh was dropped because no readable file could be found for it."""


# ------------------------------------------------------------------------------- URDF parsing


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    lower: float
    upper: float
    velocity: float
    effort: float


def _read_urdf(path: Path) -> tuple[str, ET.Element]:
    return read_xml(path, "URDF", root="robot", name="a URDF")


def _float_attr(element: ET.Element | None, name: str, default: float, path: Path, where: str) -> float:
    text = None if element is None else element.get(name)
    if text is None:
        return default
    try:
        return float(text)
    except ValueError:
        raise UserError(f"{name}={text!r} is not a number", file=path, field=where) from None


def urdf_joints(root: ET.Element, path: Path) -> list[UrdfJoint]:
    """The joints of a URDF with their limits (revolute/prismatic/continuous/fixed...)."""
    joints = []
    for j in root.findall("joint"):
        name = j.get("name", "")
        parent, child = j.find("parent"), j.find("child")
        parent_link = "" if parent is None else parent.get("link", "")
        child_link = "" if child is None else child.get("link", "")
        if not parent_link or not child_link:
            raise UserError("joint needs <parent link=...> and <child link=...>", file=path, field=f"joint {name!r}")
        limit = j.find("limit")
        where = f"joint {name!r} <limit>"
        joints.append(UrdfJoint(
            name=name, type=j.get("type", ""), parent=parent_link, child=child_link,
            lower=_float_attr(limit, "lower", -np.inf, path, where),
            upper=_float_attr(limit, "upper", np.inf, path, where),
            velocity=_float_attr(limit, "velocity", np.inf, path, where),
            effort=_float_attr(limit, "effort", np.inf, path, where),
        ))
    return joints


# ------------------------------------------------------------------------------- package and mesh resolution


def parse_package_args(items: Sequence[str]) -> dict[str, str]:
    """``["NAME=DIR", ...]`` (the ``--package`` option) as a dict; a bad item is a UserError."""
    packages = {}
    for item in items:
        name, sep, folder = item.partition("=")
        if not sep or not name or not folder:
            raise UserError(f"--package {item!r}: expected NAME=DIR, e.g. --package sawyer_description=/path/to/it")
        if not Path(folder).expanduser().is_dir():
            raise UserError(f"--package {item!r}: no such folder", file=folder)
        packages[name] = str(Path(folder).expanduser().resolve())
    return packages


def _package_dir(name: str, packages: Mapping[str, str]) -> Path | None:
    if name in packages:
        return Path(packages[name])
    for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if not entry:
            continue
        root = Path(entry)
        if (root / name).is_dir():
            return root / name
        if root.name == name and root.is_dir():
            return root
        for manifest in root.glob("*/package.xml"):  # package folder named differently from the package
            try:
                if ET.parse(manifest).getroot().findtext("name") == name:
                    return manifest.parent
            except ET.ParseError:
                continue
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix and (Path(prefix) / "share" / name).is_dir():
            return Path(prefix) / "share" / name
    return None


def _resolve_uri(uri: str, urdf_dir: Path, packages: Mapping[str, str], path: Path, where: str) -> Path:
    if uri.startswith("package://"):
        name, _, rest = uri[len("package://"):].partition("/")
        folder = _package_dir(name, packages)
        if folder is None:
            raise UserError(
                f"{uri}: unknown package {name!r}; give --package {name}=DIR or add its parent folder to "
                "ROS_PACKAGE_PATH", file=path, field=where)
        return folder / rest
    if uri.startswith("file://"):
        return Path(uri[len("file://"):])
    candidate = Path(uri)
    return candidate if candidate.is_absolute() else urdf_dir / candidate


def _readable_sibling(target: Path) -> Path | None:
    """A readable mesh file with the same stem in the same folder (any letter case of the suffix)."""
    if not target.parent.is_dir():
        return None
    for suffix in READABLE_MESH_SUFFIXES:
        for candidate in sorted(target.parent.glob(target.stem + ".*")):
            if candidate.suffix.lower() == suffix and candidate.stem == target.stem:
                return candidate
    return None


def _resolve_meshes(root: ET.Element, path: Path, packages: Mapping[str, str], report: ConversionReport) -> None:
    """Rewrite every ``<mesh filename>`` to an absolute readable file, or drop the visual that holds it."""
    for link in root.findall("link"):
        link_name = link.get("name", "")
        for kind in ("visual", "collision"):
            for element in list(link.findall(kind)):
                mesh = element.find("geometry/mesh")
                if mesh is None:
                    continue
                uri = mesh.get("filename", "")
                where = f"link {link_name!r} <{kind}> mesh"
                if not uri:
                    raise UserError("<mesh> without a filename", file=path, field=where)
                target = _resolve_uri(uri, path.parent, packages, path, where)
                usable = target.is_file() and target.suffix.lower() in READABLE_MESH_SUFFIXES
                if not usable:
                    replacement = _readable_sibling(target)
                    if replacement is not None:
                        report.replaced_meshes.append((link_name, str(target), str(replacement)))
                        target = replacement
                    elif kind == "visual" and target.is_file():
                        reason = f"MuJoCo cannot read {target.suffix or 'this'} meshes and no readable file " \
                                 f"of the same stem is beside it"
                        report.dropped_meshes.append((link_name, str(target), reason))
                        warnings.warn(f"{path}: link {link_name!r}: visual mesh {target} dropped: {reason}",
                                      MeshWarning, stacklevel=3)
                        link.remove(element)
                        continue
                    else:
                        raise UserError(f"mesh file not found: {target}", file=path, field=where)
                mesh.set("filename", str(target.resolve()))
                report.resolved_meshes.append((uri, str(target.resolve())))


def _set_compiler_options(root: ET.Element) -> None:
    """Keep visuals, fuse static bodies ourselves (after their frames became sites), keep mesh paths."""
    mj = root.find("mujoco")
    if mj is None:
        mj = ET.Element("mujoco")
        root.insert(0, mj)
    compiler = mj.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(mj, "compiler")
    compiler.set("discardvisual", "false")
    compiler.set("fusestatic", "false")
    compiler.set("strippath", "false")



# ------------------------------------------------------------------------------- conversion


def finish_robot(spec: mujoco.MjSpec, model: mujoco.MjModel, path: Path, options: ConvertOptions,
                 report: ConversionReport, profile: RobotProfile | None, velocity: Mapping[str, float],
                 effort: Mapping[str, float], urdf_text: str) -> Robot:
    """The steps after the robot itself compiled: world dressing and home keyframe, excludes, the Robot.

    ``model`` is ``spec`` compiled; ``velocity`` and ``effort`` map joint names to their limits. A given
    ``profile`` must fit the model (a UserError naming the robot.* key otherwise); ``None`` takes the Sawyer's
    where it fits, else :func:`fitted_profile`.
    """
    names = tuple(model.joint(i).name for i in range(model.njnt))
    asked = profile is not None
    if profile is None:  # no profile asked for: the Sawyer's where it fits, else one made from the model
        profile = sawyer_profile()
        if not profile_fits(profile, model):
            profile = fitted_profile(profile, model)
    check_profile(profile, model, path, need_arm=asked)
    profile = dataclasses.replace(  # home and held angles of joints this robot lacks (a Sawyer's head_pan) go
        profile, home={k: v for k, v in profile.home.items() if k in names},
        held={k: v for k, v in profile.held.items() if k in names})
    lower, upper = joint_ranges(model)
    home = profile.home_q(names, lower, upper)
    bodies = {model.body(i).name for i in range(model.nbody)}
    present = {frozenset((e.bodyname1, e.bodyname2)) for e in spec.excludes}  # e.g. an MJCF written by convert
    for a, b in profile.collision_excludes:
        if a in bodies and b in bodies and frozenset((a, b)) not in present:
            spec.add_exclude(bodyname1=a, bodyname2=b)
            report.excludes.append((a, b, "the robot profile's collision_excludes"))
    if options.scene:
        add_world(spec, repair.lowest_static_point(model))
        add_cameras(spec, profile)
    set_home_keyframe(spec, home)
    model = repair.compile_spec(spec, path)
    repair.exclude_permanent_overlaps(spec, model, options, report, home)
    if report.excludes:
        model = repair.compile_spec(spec, path)

    def per_joint(limits: Mapping[str, float]) -> np.ndarray:
        return np.array([float(limits.get(n, np.inf)) for n in names], dtype=float)

    return Robot(model=model, spec=spec, joint_names=names, lower=lower, upper=upper,
                 velocity_limits=per_joint(velocity), effort_limits=per_joint(effort), report=report,
                 urdf_path=str(path), urdf_text=urdf_text, profile=profile)


def set_home_keyframe(spec: mujoco.MjSpec, home: np.ndarray) -> None:
    """Write the home pose as the keyframe ``home`` (replacing one of that name)."""
    for key in list(spec.keys):
        if key.name == HOME_KEYFRAME:
            spec.delete(key)
    spec.add_key(name=HOME_KEYFRAME, qpos=[float(v) for v in home])


def profile_fits(profile: RobotProfile, model: mujoco.MjModel) -> bool:
    """Whether every name ``profile`` uses exists in ``model``."""
    joints = {model.joint(i).name for i in range(model.njnt)}
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, profile.ee_site) >= 0 \
        and set(profile.arm_joints) <= joints and set(profile.home) <= joints and set(profile.held) <= joints


def fitted_profile(base: RobotProfile, model: mujoco.MjModel) -> RobotProfile:
    """``base`` cut down to what ``model`` has, for converting a URDF that is not a Sawyer: its end-effector
    site, or else the model's last site (none: empty), and only the joints the model has (no arm joint
    left: every joint not held is one)."""
    joints = {model.joint(i).name for i in range(model.njnt)}
    site = base.ee_site if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, base.ee_site) >= 0 else \
        (model.site(model.nsite - 1).name if model.nsite else "")
    return dataclasses.replace(
        base, name=model.names[:model.names.index(b"\0")].decode() or base.name, ee_site=site,
        arm_joints=tuple(n for n in base.arm_joints if n in joints),
        home={k: v for k, v in base.home.items() if k in joints},
        held={k: v for k, v in base.held.items() if k in joints})


def check_profile(profile: RobotProfile, model: mujoco.MjModel, path: Path, *, need_arm: bool = True) -> None:
    """The profile's end-effector site and arm joints exist in ``model`` (a UserError naming the robot.* key),
    and (``need_arm``) at least one joint is an arm joint; home and held angles of joints the model lacks are
    left out by the caller."""
    if profile.ee_site and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, profile.ee_site) < 0:
        sites = [model.site(i).name for i in range(model.nsite)]
        raise UserError(f"the robot has no site {profile.ee_site!r}; its sites: {', '.join(sites) or 'none'}",
                        file=path, field="robot.ee_site")
    joints = {model.joint(i).name for i in range(model.njnt)}
    missing = [n for n in profile.arm_joints if n not in joints]
    if missing:
        raise UserError(f"no joint {missing[0]!r} in the robot; its joints: {', '.join(sorted(joints))}",
                        file=path, field="robot.arm_joints")
    if need_arm and not profile.arm_joint_names(tuple(model.joint(i).name for i in range(model.njnt))):
        raise UserError("none of the robot's joints is an arm joint", file=path, field="robot.arm_joints")


def convert_urdf(urdf: str | os.PathLike | None = None, options: ConvertOptions = ConvertOptions(),
                 profile: RobotProfile | None = None) -> Robot:
    """Convert a URDF (default: the embedded Sawyer) to a compiled MuJoCo robot scene (see the module
    docstring for every step); ``profile`` defaults to the Sawyer's where it fits the URDF."""
    path = Path(urdf) if urdf is not None else embedded_urdf_path()
    report = ConversionReport(source=str(path))
    text, root = _read_urdf(path)
    joints = {j.name: j for j in urdf_joints(root, path)}
    fixed_links = {j.child for j in joints.values() if j.type == "fixed"}
    _resolve_meshes(root, path, options.packages, report)
    _set_compiler_options(root)
    try:
        spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    except ValueError as error:
        raise UserError(f"MuJoCo cannot read it: {' '.join(str(error).split())}", file=path) from None
    spec.modelname = root.get("name", "robot")
    repair.repair_inertias(spec, report)
    repair.keep_fixed_frames_and_fuse(spec, fixed_links, report)
    repair.name_and_group_geoms(spec)
    add_torque_actuators(spec, {n: j.effort for n, j in joints.items()}, options, report)
    spec.option.timestep = options.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for joint_name, joint in joints.items():
        if joint.type in ("revolute", "continuous", "prismatic") and np.isfinite(joint.velocity):
            spec.add_numeric(name=f"{VELOCITY_LIMIT_PREFIX}{joint_name}", data=[joint.velocity])
    model = repair.compile_spec(spec, path)
    return finish_robot(spec, model, path, options, report, profile,
                        velocity={n: j.velocity for n, j in joints.items()},
                        effort={n: j.effort for n, j in joints.items()}, urdf_text=text)


@functools.lru_cache(maxsize=8)
def load_sawyer(options: ConvertOptions = ConvertOptions()) -> Robot:
    """The embedded Sawyer, converted once per set of options and cached (do not mutate the result)."""
    return convert_urdf(None, options)
