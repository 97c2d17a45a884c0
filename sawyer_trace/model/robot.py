"""The robot the pipeline runs: a compiled MuJoCo scene, its joint data and its profile.

:class:`Robot` is what the loaders return (:func:`sawyer_trace.model.urdf.convert_urdf`
for a URDF, :func:`sawyer_trace.model.mjcf.load_mjcf` for an MJCF) and what the
later stages read: IK (arm joints, end-effector site, limits), the plan (home
pose, held joints, velocity limits), the plant (effort limits, the spec), the
recorders (the URDF text for ``/tf``). :class:`ConvertOptions` says how to
build it, :class:`ConversionReport` what was changed on the way.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from sawyer_trace.model.profile import RobotProfile
from sawyer_trace.names import VELOCITY_LIMIT_PREFIX, WRIST_CAMERA
from sawyer_trace.rotations import look_at_quat, mat_to_quat, quat_to_mat
from sawyer_trace.scenario import SimConfig

_SIM = SimConfig()  # the schema states the defaults


@dataclass(frozen=True)
class ConvertOptions:
    """How to convert a URDF.

    ``packages`` maps ROS package names to folders (searched before
    ``ROS_PACKAGE_PATH`` / ``AMENT_PREFIX_PATH``). ``damping`` (N*m*s/rad) and
    ``armature`` (kg*m^2) are added to every hinge. ``exclude_samples`` random
    in-limit configurations (seeded by ``seed``) decide which collision pairs
    are excluded. ``timestep`` in s. Defaults: the schema's ``sim.joint_damping``, ``sim.armature`` and
    ``sim.timestep``.
    """

    packages: Mapping[str, str] = field(default_factory=dict)
    damping: float = _SIM.joint_damping
    armature: float = _SIM.armature
    timestep: float = _SIM.timestep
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

    ``velocity_limits`` (rad/s) and ``effort_limits`` (N*m) come from the URDF
    (or the MJCF's ``velocity_limit:JOINT`` numerics and force ranges);
    ``lower``/``upper`` (rad) are the joint ranges. ``spec`` is the MjSpec the
    model was compiled from: copy it (``spec.copy()``) before adding to it.
    ``urdf_text`` is the URDF the robot came from (for an MJCF robot, a kinematic URDF made from the model,
    :func:`sawyer_trace.model.mjcf.kinematic_urdf`);
    ``profile`` the robot-specific facts (end-effector site, arm, home pose).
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
    profile: RobotProfile

    @property
    def source(self) -> str:
        """The file the robot was loaded from."""
        return self.urdf_path

    @property
    def ee_site(self) -> str:
        """The end-effector site."""
        return self.profile.ee_site

    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        """The joints the IK moves, in qpos order (the Sawyer: ``right_j0..6``, not ``head_pan``)."""
        return self.profile.arm_joint_names(self.joint_names)

    @property
    def home_q(self) -> np.ndarray:
        """The profile's home pose in qpos order (joints it does not name at 0, clipped into range)."""
        return self.profile.home_q(self.joint_names, self.lower, self.upper)

    @property
    def neutral_q(self) -> np.ndarray:
        """The home pose (the Sawyer's named neutral pose); same as :attr:`home_q`."""
        return self.home_q


def add_torque_actuators(spec: mujoco.MjSpec, efforts: Mapping[str, float], options: ConvertOptions,
                         report: ConversionReport) -> None:
    """One torque (motor) actuator per hinge and slide joint, named after it, ``ctrlrange`` = +/- its effort
    limit (N*m; none where ``efforts`` has no finite value); the options' damping and armature on every joint."""
    for joint in spec.joints:
        if int(joint.type) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            continue
        if options.damping:
            joint.damping = [options.damping, 0.0, 0.0]
        if options.armature:
            joint.armature = options.armature
        effort = efforts.get(joint.name, np.inf)
        act = spec.add_actuator(name=joint.name, target=joint.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.gainprm[0] = 1.0
        act.gear[0] = 1.0
        if np.isfinite(effort) and effort > 0:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [-effort, effort]
        report.actuators.append((joint.name, effort))


def velocity_limits_from_model(model: mujoco.MjModel) -> dict[str, float]:
    """The URDF velocity limits (rad/s) a converted scene carries as ``velocity_limit:JOINT`` numerics."""
    limits = {}
    for i in range(model.nnumeric):
        name = model.numeric(i).name
        if name.startswith(VELOCITY_LIMIT_PREFIX):
            limits[name[len(VELOCITY_LIMIT_PREFIX):]] = float(model.numeric_data[model.numeric_adr[i]])
    return limits


def joint_ranges(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper joint limits (rad or m) in qpos order; -inf / inf for unlimited joints."""
    limited = model.jnt_limited.astype(bool)
    return (np.where(limited, model.jnt_range[:, 0], -np.inf), np.where(limited, model.jnt_range[:, 1], np.inf))


def add_cameras(spec: mujoco.MjSpec, profile: RobotProfile) -> None:
    """The profile's cameras around the workspace (on the world body) and its wrist camera (behind the tool point,
    on the end-effector site's body), as the robot's part of the scene :func:`sawyer_trace.world.add_world` lays."""
    world = spec.worldbody
    for name, camera in profile.cameras.items():
        world.add_camera(name=name, pos=list(camera.eye), quat=look_at_quat(camera.eye, camera.target).tolist(),
                         fovy=camera.fovy)
    site = spec.site(profile.ee_site)
    if site is not None and profile.wrist_camera is not None:
        # behind the tool point, looking along the tool axis (+z of the site): camera -z = site +z
        frame = quat_to_mat(np.array(site.quat))
        rotation = frame @ np.diag([1.0, -1.0, -1.0])
        offset = frame @ np.array(profile.wrist_camera.offset)
        site.parent.add_camera(name=WRIST_CAMERA, pos=(np.array(site.pos) + offset).tolist(),
                               quat=mat_to_quat(rotation).tolist(), fovy=profile.wrist_camera.fovy)
