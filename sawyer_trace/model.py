"""URDF -> MuJoCo: mesh resolution, repairs, actuators and the scene around the robot.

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
3. Repairs: inertia matrices that are not positive definite (or violate the
   triangle inequality of principal moments) get their products of inertia
   zeroed, then their principal moments raised to the smallest valid value.
   Every link attached by a fixed joint keeps its frame as a site of the same
   name (``right_hand``, ``head_camera``, ...), then static bodies are fused
   into their moving parents.
4. One torque (motor) actuator per joint, ``ctrlrange`` = +/- the URDF
   effort; joint damping and armature as asked; 1 ms timestep; the
   ``implicitfast`` integrator (implicit in velocity-dependent forces, so
   actuator damping and joint damping stay stable at 1 ms).
5. The scene: floor under the lowest point of the robot, lights, named cameras
   ``front``, ``side``, ``top`` and ``wrist``.
6. Collision pairs that overlap in *every* one of a set of sampled in-limit
   configurations can never separate: they become excludes. Pairs that
   separate in some sample stay, so genuine self-collisions are detected.

Every change is recorded in a :class:`ConversionReport`.

The tracing surface (an image plane or a height field) is added to a scene by
:func:`add_image_plane` / :func:`add_height_field`; it is visual only
(``contype = conaffinity = 0``), so a tool tracing *on* it makes no contact.
"""

from __future__ import annotations

import functools
import os
import shutil
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import mujoco
import numpy as np

from sawyer_trace.atomic import atomic_open
from sawyer_trace.errors import UserError, read_input
from sawyer_trace.resources import embedded_urdf_path

#: Mesh formats MuJoCo reads.
READABLE_MESH_SUFFIXES = (".stl", ".obj", ".msh")

#: Sawyer's neutral pose, from sawyer_description/params/named_poses.yaml (right_j0..right_j6), rad.
SAWYER_NEUTRAL_ARM = (0.00, -1.18, 0.00, 2.18, 0.00, 0.57, 3.3161)
#: Head neutral pose (head_pan), rad.
SAWYER_NEUTRAL_HEAD = 0.00
#: The end-effector frame of the Sawyer.
SAWYER_EE_SITE = "right_hand"

GEOM_GROUP_VISUAL = 1
GEOM_GROUP_COLLISION = 3  # hidden by default in MuJoCo's viewer and our renderer
GEOM_GROUP_SURFACE = 2


class MeshWarning(UserWarning):
    """A visual mesh was dropped because no readable file could be found for it."""


# ------------------------------------------------------------------------------- options, report


@dataclass(frozen=True)
class ConvertOptions:
    """How to convert a URDF.

    ``packages`` maps ROS package names to folders (searched before
    ``ROS_PACKAGE_PATH`` / ``AMENT_PREFIX_PATH``). ``damping`` (N*m*s/rad) and
    ``armature`` (kg*m^2) are added to every hinge. ``exclude_samples`` random
    in-limit configurations (seeded by ``seed``) decide which collision pairs
    are excluded. ``timestep`` in s.
    """

    packages: Mapping[str, str] = field(default_factory=dict)
    damping: float = 0.0
    armature: float = 0.0
    timestep: float = 0.001
    exclude_samples: int = 200
    seed: int = 0
    scene: bool = True

    def __hash__(self) -> int:  # packages is a dict: hash its items
        return hash((tuple(sorted(self.packages.items())), self.damping, self.armature, self.timestep,
                     self.exclude_samples, self.seed, self.scene))


@dataclass
class ConversionReport:
    """Every change the converter made to the URDF on its way to MuJoCo."""

    source: str
    resolved_meshes: list[tuple[str, str]] = field(default_factory=list)  # (URI in URDF, file used)
    replaced_meshes: list[tuple[str, str, str]] = field(default_factory=list)  # (link, original, replacement)
    dropped_meshes: list[tuple[str, str, str]] = field(default_factory=list)  # (link, file, reason)
    repaired_inertias: list[tuple[str, str]] = field(default_factory=list)  # (body, what was done)
    frame_sites: list[tuple[str, str]] = field(default_factory=list)  # (site, body it lives on)
    fused_bodies: list[tuple[str, str]] = field(default_factory=list)  # (body, fused into)
    excludes: list[tuple[str, str, str]] = field(default_factory=list)  # (body, body, reason)
    actuators: list[tuple[str, float]] = field(default_factory=list)  # (joint, effort limit)

    def format(self) -> str:
        """A human-readable report, one change a line."""
        lines = [f"conversion report for {self.source}"]

        def block(title: str, rows: Sequence[str]) -> None:
            lines.append(f"{title}: {len(rows) if rows else 'none'}")
            lines.extend(f"  {r}" for r in rows)

        block("meshes resolved", [f"{uri} -> {path}" for uri, path in self.resolved_meshes])
        block("meshes replaced", [f"{link}: {a} -> {b}" for link, a, b in self.replaced_meshes])
        block("meshes dropped", [f"{link}: {f} ({why})" for link, f, why in self.dropped_meshes])
        block("inertias repaired", [f"{b}: {what}" for b, what in self.repaired_inertias])
        block("fixed frames kept as sites", [f"{s} (on {b})" for s, b in self.frame_sites])
        block("static bodies fused", [f"{b} -> {into}" for b, into in self.fused_bodies])
        block("collision pairs excluded", [f"{a} / {b}: {why}" for a, b, why in self.excludes])
        block("torque actuators added", [f"{j} (ctrlrange +/-{e:g} N*m)" for j, e in self.actuators])
        return "\n".join(lines)


@dataclass(frozen=True)
class Robot:
    """A compiled robot scene and the joint data later stages need (arrays in qpos order).

    ``velocity_limits`` (rad/s) and ``effort_limits`` (N*m) come from the URDF;
    ``lower``/``upper`` (rad) are the joint ranges. ``spec`` is the MjSpec the
    model was compiled from: copy it (``spec.copy()``) before adding to it.
    """

    model: mujoco.MjModel
    spec: mujoco.MjSpec
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity_limits: np.ndarray
    effort_limits: np.ndarray
    report: ConversionReport
    urdf_path: str
    urdf_text: str
    ee_site: str = SAWYER_EE_SITE

    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        """The arm joints (``right_j*``) in qpos order; excludes ``head_pan``."""
        return tuple(n for n in self.joint_names if n.startswith("right_j"))

    @property
    def neutral_q(self) -> np.ndarray:
        """The named neutral pose in qpos order (joints it does not name stay at 0, clipped to range)."""
        return _neutral_for(self.joint_names, self.model)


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
    text = read_input(path, "URDF")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as error:
        raise UserError(f"malformed XML: {error}", file=path) from None
    if root.tag != "robot":
        raise UserError(f"not a URDF: the root element is <{root.tag}>, expected <robot>", file=path)
    return text, root


def _float_attr(element: ET.Element | None, name: str, default: float, path: Path, where: str) -> float:
    if element is None or element.get(name) is None:
        return default
    try:
        return float(element.get(name))
    except ValueError:
        raise UserError(f"{name}={element.get(name)!r} is not a number", file=path, field=where) from None


def urdf_joints(root: ET.Element, path: Path) -> list[UrdfJoint]:
    """The joints of a URDF with their limits (revolute/prismatic/continuous/fixed...)."""
    joints = []
    for j in root.findall("joint"):
        name = j.get("name", "")
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None or not parent.get("link") or not child.get("link"):
            raise UserError("joint needs <parent link=...> and <child link=...>", file=path, field=f"joint {name!r}")
        limit = j.find("limit")
        where = f"joint {name!r} <limit>"
        joints.append(UrdfJoint(
            name=name, type=j.get("type", ""), parent=parent.get("link"), child=child.get("link"),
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


# ------------------------------------------------------------------------------- repairs


def _inertia_is_valid(full: np.ndarray) -> bool:
    """MuJoCo's test: positive principal moments satisfying the triangle inequality A + B >= C."""
    ixx, iyy, izz, ixy, ixz, iyz = full
    matrix = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    moments = np.linalg.eigvalsh(matrix)
    if moments[0] <= 0:
        return False
    a, b, c = moments
    return a + b >= c * (1 - 1e-9)


def _repair_inertias(spec: mujoco.MjSpec, report: ConversionReport) -> None:
    for body in spec.bodies:
        if not body.explicitinertial or np.isnan(body.fullinertia[0]):
            continue
        full = np.array(body.fullinertia, dtype=float)
        if _inertia_is_valid(full):
            continue
        repaired = full.copy()
        repaired[3:] = 0.0
        what = "singular inertia matrix: products of inertia set to 0"
        if not _inertia_is_valid(repaired):
            smallest = max(float(np.max(repaired[:3])), 1e-12)
            repaired[:3] = np.maximum(repaired[:3], smallest * 0.5)
            what += "; principal moments raised to satisfy the triangle inequality"
        body.fullinertia = repaired.tolist()
        report.repaired_inertias.append((body.name, what + f" (was {', '.join(f'{v:g}' for v in full)})"))


def _keep_fixed_frames_and_fuse(spec: mujoco.MjSpec, fixed_links: set[str], report: ConversionReport) -> None:
    """Give each fixed link a site at its frame, then fuse static bodies into their moving ancestor."""
    for body in spec.bodies:
        if body.name in fixed_links:
            body.add_site(name=body.name, group=4)

    def moving_ancestor(body: mujoco.MjsBody) -> str:
        while body.name != "world" and not body.joints:
            body = body.parent
        return body.name

    fused = [(b.name, moving_ancestor(b)) for b in spec.bodies if b.name != "world" and not b.joints]
    spec.fuse_static()
    report.fused_bodies.extend(fused)
    for site in spec.sites:
        if site.name in fixed_links:
            report.frame_sites.append((site.name, site.parent.name))


def _name_and_group_geoms(spec: mujoco.MjSpec) -> None:
    """Name every geom ``BODY/visual/K`` or ``BODY/collision/K``; visual geoms (contype 0) go to group 1,
    collision geoms to the hidden group 3 unless nothing else shows their body."""
    has_visual = {g.parent.name for g in spec.geoms if g.contype == 0 and g.conaffinity == 0}
    counts: dict[tuple[str, str], int] = {}
    for geom in spec.geoms:
        visual = geom.contype == 0 and geom.conaffinity == 0
        kind = "visual" if visual else "collision"
        key = (geom.parent.name, kind)
        if not geom.name:
            geom.name = f"{geom.parent.name}/{kind}/{counts.get(key, 0)}"
        counts[key] = counts.get(key, 0) + 1
        if visual:
            geom.group = GEOM_GROUP_VISUAL
        elif geom.parent.name in has_visual:
            geom.group = GEOM_GROUP_COLLISION
            geom.rgba = [0.2, 0.6, 0.9, 0.4]


def _add_actuators(spec: mujoco.MjSpec, joints: Mapping[str, UrdfJoint], options: ConvertOptions,
                   report: ConversionReport) -> None:
    for joint in spec.joints:
        if int(joint.type) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            continue
        if options.damping:
            joint.damping = [options.damping, 0.0, 0.0]
        if options.armature:
            joint.armature = options.armature
        effort = joints[joint.name].effort if joint.name in joints else np.inf
        act = spec.add_actuator(name=joint.name, target=joint.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.gainprm[0] = 1.0
        act.gear[0] = 1.0
        if np.isfinite(effort) and effort > 0:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [-effort, effort]
        report.actuators.append((joint.name, effort))


def _add_scene(spec: mujoco.MjSpec, floor_z: float) -> None:
    """Floor, sky, lights and the named cameras ``front``, ``side``, ``top``, ``wrist``."""
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    spec.visual.headlight.specular = [0.1, 0.1, 0.1]
    spec.visual.quality.shadowsize = 1024
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.78, 0.84, 0.92], rgb2=[0.30, 0.34, 0.40], width=256, height=256)
    spec.add_texture(name="floor_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.82, 0.82, 0.80], rgb2=[0.70, 0.70, 0.68],
                     width=512, height=512)
    floor_mat = spec.add_material(name="floor", reflectance=0.05, texrepeat=[4, 4], texuniform=True)
    floor_mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor_grid"
    world = spec.worldbody
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.05], pos=[0, 0, floor_z],
                   material="floor", group=0)
    world.add_light(name="key", pos=[1.5, -1.0, 2.5], dir=[-0.5, 0.35, -0.8], diffuse=[0.6, 0.6, 0.6],
                    castshadow=True)
    world.add_light(name="fill", pos=[-1.0, 1.5, 2.0], dir=[0.4, -0.6, -0.7], diffuse=[0.3, 0.3, 0.3],
                    castshadow=False)
    views = {  # eye, target (m): the workspace in front of the robot, where shapes are traced
        "front": ([1.7, 0.62, 0.85], [0.30, 0.0, 0.20]),
        "side": ([0.35, -2.1, 0.60], [0.30, 0.0, 0.20]),
        "top": ([0.58, 0.0, 1.60], [0.58, 0.0, 0.08]),
    }
    for name, (eye, target) in views.items():
        world.add_camera(name=name, pos=eye, quat=_look_at_quat(np.array(eye), np.array(target)), fovy=45)
    hand = _body_of_site(spec, SAWYER_EE_SITE)
    if hand is not None:
        site = spec.site(SAWYER_EE_SITE)
        # 6 cm behind the tool point, looking along the tool axis (+z of right_hand): camera -z = site +z
        rotation = _quat_to_mat(np.array(site.quat)) @ np.diag([1.0, -1.0, -1.0])
        offset = _quat_to_mat(np.array(site.quat)) @ np.array([0.07, 0.0, -0.05])
        hand.add_camera(name="wrist", pos=(np.array(site.pos) + offset).tolist(), quat=_mat_to_quat(rotation),
                        fovy=70)


def _body_of_site(spec: mujoco.MjSpec, name: str) -> mujoco.MjsBody | None:
    site = spec.site(name)
    return None if site is None else site.parent


def _quat_to_mat(quat: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float) / np.linalg.norm(quat))
    return mat.reshape(3, 3)


def _mat_to_quat(mat: np.ndarray) -> list[float]:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(mat, dtype=float).ravel())
    return quat.tolist()


def _look_at_quat(eye: np.ndarray, target: np.ndarray) -> list[float]:
    """Camera orientation (w, x, y, z) looking from ``eye`` at ``target`` with world +z up in the image."""
    forward = target - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-9:  # looking straight down: image up is world +x
        right = np.cross(forward, [1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return _mat_to_quat(np.column_stack([right, up, -forward]))  # camera looks along its -z


def _lowest_static_point(model: mujoco.MjModel) -> float:
    """Lowest z of the geoms fixed to the world (the pedestal's feet), from their bounding boxes."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    lows = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != 0 or int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_PLANE):
            continue
        center = data.geom_xpos[g] + data.geom_xmat[g].reshape(3, 3) @ model.geom_aabb[g, :3]
        half = np.abs(data.geom_xmat[g].reshape(3, 3)) @ model.geom_aabb[g, 3:]
        lows.append(center[2] - half[2])
    return float(min(lows)) if lows else 0.0


def _compile(spec: mujoco.MjSpec, source: Path) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as error:
        raise UserError(f"MuJoCo cannot compile it: {' '.join(str(error).split())}", file=source) from None


def sample_configurations(model: mujoco.MjModel, count: int, seed: int) -> np.ndarray:
    """``count`` joint configurations uniform within the joint ranges (unlimited hinges: +/- pi), qpos order."""
    rng = np.random.default_rng(seed)
    lo = np.where(model.jnt_limited.astype(bool), model.jnt_range[:, 0], -np.pi)
    hi = np.where(model.jnt_limited.astype(bool), model.jnt_range[:, 1], np.pi)
    return lo + (hi - lo) * rng.random((count, model.nq))


def contact_body_pairs(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> dict[tuple[str, str], float]:
    """Body pairs in contact at configuration ``q``, with their deepest penetration (m, positive)."""
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)
    pairs: dict[tuple[str, str], float] = {}
    for c in data.contact[: data.ncon]:
        a = model.body(model.geom_bodyid[c.geom1]).name
        b = model.body(model.geom_bodyid[c.geom2]).name
        key = tuple(sorted((a, b)))
        pairs[key] = max(pairs.get(key, 0.0), -float(c.dist))
    return pairs


def _exclude_permanent_overlaps(spec: mujoco.MjSpec, model: mujoco.MjModel, options: ConvertOptions,
                                report: ConversionReport, neutral: np.ndarray) -> None:
    data = mujoco.MjData(model)
    samples = np.vstack([neutral, sample_configurations(model, options.exclude_samples, options.seed)])
    common: dict[tuple[str, str], float] | None = None
    for q in samples:
        pairs = contact_body_pairs(model, data, q)
        common = pairs if common is None else {k: min(v, pairs[k]) for k, v in common.items() if k in pairs}
        if not common:
            return
    for (a, b), depth in sorted(common.items()):
        spec.add_exclude(bodyname1=a, bodyname2=b)
        report.excludes.append((a, b, f"in contact in all {len(samples)} sampled configurations "
                                      f"(neutral pose and {options.exclude_samples} random in-limit ones), "
                                      f"at least {depth * 1000:.1f} mm deep"))


# ------------------------------------------------------------------------------- conversion


def convert_urdf(urdf: str | os.PathLike | None = None, options: ConvertOptions = ConvertOptions()) -> Robot:
    """Convert a URDF to a compiled MuJoCo robot scene (see the module docstring for every step)."""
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
    _repair_inertias(spec, report)
    _keep_fixed_frames_and_fuse(spec, fixed_links, report)
    _name_and_group_geoms(spec)
    _add_actuators(spec, joints, options, report)
    spec.option.timestep = options.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for joint_name, joint in joints.items():
        if joint.type in ("revolute", "continuous", "prismatic") and np.isfinite(joint.velocity):
            spec.add_numeric(name=f"velocity_limit:{joint_name}", data=[joint.velocity])
    model = _compile(spec, path)
    if options.scene:
        _add_scene(spec, _lowest_static_point(model))
        model = _compile(spec, path)

    names = tuple(model.joint(i).name for i in range(model.njnt))
    neutral = _neutral_for(names, model)
    _exclude_permanent_overlaps(spec, model, options, report, neutral)
    if report.excludes:
        model = _compile(spec, path)

    def per_joint(attr: str, default: float) -> np.ndarray:
        return np.array([getattr(joints[n], attr) if n in joints else default for n in names], dtype=float)

    limited = model.jnt_limited.astype(bool)
    return Robot(
        model=model, spec=spec, joint_names=names,
        lower=np.where(limited, model.jnt_range[:, 0], -np.inf),
        upper=np.where(limited, model.jnt_range[:, 1], np.inf),
        velocity_limits=per_joint("velocity", np.inf), effort_limits=per_joint("effort", np.inf),
        report=report, urdf_path=str(path), urdf_text=text,
    )


def _neutral_for(names: Sequence[str], model: mujoco.MjModel) -> np.ndarray:
    named = dict(zip([f"right_j{i}" for i in range(7)], SAWYER_NEUTRAL_ARM))
    named["head_pan"] = SAWYER_NEUTRAL_HEAD
    q = np.array([named.get(n, 0.0) for n in names])
    limited = model.jnt_limited.astype(bool)
    return np.where(limited, np.clip(q, model.jnt_range[:, 0], model.jnt_range[:, 1]), q)


@functools.lru_cache(maxsize=8)
def load_sawyer(options: ConvertOptions = ConvertOptions()) -> Robot:
    """The embedded Sawyer, converted once per set of options and cached (do not mutate the result)."""
    return convert_urdf(None, options)


# ------------------------------------------------------------------------------- tracing surfaces


def add_image_plane(spec: mujoco.MjSpec, rgb: np.ndarray, center: Sequence[float], size: Sequence[float],
                    quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0), name: str = "image_plane") -> None:
    """Show an image on a thin visual-only box.

    ``rgb`` is an (H, W, 3) uint8 array, row 0 at the top; ``center`` (m) is the
    centre of the picture's top face, ``size`` (m) its (width, height) along the
    box's local x and y; ``quat`` (w, x, y, z) its orientation. Image column ->
    local +x, image row -> local -y (the picture reads upright seen from +z).
    """
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError("rgb must be an (H, W, 3) uint8 array")
    height, width = rgb.shape[:2]
    tex = spec.add_texture(name=f"{name}_tex", type=mujoco.mjtTexture.mjTEXTURE_2D, width=width, height=height,
                           nchannel=3)
    tex.data = rgb.tobytes()  # the first row of a 2-D texture lands on the box's local +y edge
    mat = spec.add_material(name=f"{name}_mat", specular=0.1, shininess=0.1)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    thickness = 0.001
    rotation = _quat_to_mat(np.asarray(quat, dtype=float))
    pos = np.asarray(center, dtype=float) - rotation @ np.array([0.0, 0.0, thickness])
    spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[size[0] / 2, size[1] / 2, thickness],
                            pos=pos.tolist(), quat=list(quat), material=mat.name, contype=0, conaffinity=0,
                            group=GEOM_GROUP_SURFACE)


def add_height_field(spec: mujoco.MjSpec, heights: np.ndarray, center_xy: Sequence[float],
                     size_xy: Sequence[float], z_range: Sequence[float], rgba: Sequence[float] = (0.85, 0.45, 0.15, 0.9),
                     name: str = "surface") -> None:
    """Show a surface z(x, y) sampled on a grid as a visual-only height field.

    ``heights`` is (nrow, ncol), row index along +y, column index along +x;
    values are world z (m) and must lie within ``z_range = (z_min, z_max)``.
    ``center_xy`` and ``size_xy`` (full extents, m) place the grid.
    """
    heights = np.asarray(heights, dtype=float)
    z_min, z_max = float(z_range[0]), float(z_range[1])
    span = max(z_max - z_min, 1e-9)
    normalised = np.clip((heights - z_min) / span, 0.0, 1.0)
    base = 0.002
    spec.add_hfield(name=name, nrow=heights.shape[0], ncol=heights.shape[1],
                    size=[size_xy[0] / 2, size_xy[1] / 2, span, base], userdata=normalised.ravel().tolist())
    spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=name,
                            pos=[center_xy[0], center_xy[1], z_min], rgba=list(rgba), contype=0, conaffinity=0,
                            group=GEOM_GROUP_SURFACE)


# ------------------------------------------------------------------------------- writing MJCF


def write_scene(robot: Robot, output: str | os.PathLike) -> Path:
    """Write the robot scene as MJCF that reloads with ``MjModel.from_xml_path``.

    Mesh files are copied into ``<stem>_meshes/`` beside the XML and referenced
    relative to it; in-memory textures are saved as PNG files there too.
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
    output.parent.mkdir(parents=True, exist_ok=True)
    folder = output.parent / asset_dir_name
    if copies or textures:
        folder.mkdir(exist_ok=True)
        for source, name in copies:
            if not (folder / name).is_file() or (folder / name).stat().st_size != source.stat().st_size:
                with atomic_open(folder / name, "wb") as handle, open(source, "rb") as original:
                    shutil.copyfileobj(original, handle)
        for name, pixels in textures:
            ok, png = cv2.imencode(".png", cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR))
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
            if int(model.geom_type[i]) == int(mujoco.mjtGeom.mjGEOM_MESH):  # compiled pose includes the mesh's own offset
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


def velocity_limits_from_model(model: mujoco.MjModel) -> dict[str, float]:
    """The URDF velocity limits (rad/s) a converted scene carries as ``velocity_limit:JOINT`` numerics."""
    limits = {}
    for i in range(model.nnumeric):
        name = model.numeric(i).name
        if name.startswith("velocity_limit:"):
            limits[name.split(":", 1)[1]] = float(model.numeric_data[model.numeric_adr[i]])
    return limits


__all__ = [
    "ConvertOptions", "ConversionReport", "MeshWarning", "Robot", "add_height_field", "add_image_plane",
    "contact_body_pairs", "convert_urdf", "load_sawyer", "parse_package_args", "sample_configurations",
    "urdf_joints", "velocity_limits_from_model", "write_scene",
]
