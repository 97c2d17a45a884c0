"""The robot: URDF or MJCF in, a compiled MuJoCo scene ready for torque control out.

* :mod:`~sawyer_trace.model.robot`: :class:`Robot`, :class:`ConvertOptions`, :class:`ConversionReport`,
  the torque actuators;
* :mod:`~sawyer_trace.model.profile`: :class:`RobotProfile`, the robot-specific facts as data
  (``assets/sawyer/profile.toml`` for the embedded Sawyer);
* :mod:`~sawyer_trace.model.urdf`: URDF conversion, package lookup, mesh fallbacks (:func:`convert_urdf`,
  :func:`load_sawyer`);
* :mod:`~sawyer_trace.model.repair`: inertia repair, fixed frames and fusing, geom groups, excludes;
* :mod:`~sawyer_trace.model.mjcf`: MJCF robots (:func:`load_mjcf`) and the full-precision writer
  (:func:`write_scene`);
* :func:`load_robot`: the robot a scenario's ``[robot]`` section names.

The world around the robot (floor, lights, cameras, tracing surfaces) is :mod:`sawyer_trace.world`.
"""

from __future__ import annotations

from sawyer_trace.model.mjcf import load_mjcf, write_scene
from sawyer_trace.model.profile import CameraPlacement, RobotProfile, WristCamera, load_profile, sawyer_profile
from sawyer_trace.model.repair import contact_body_pairs, sample_configurations
from sawyer_trace.model.robot import ConversionReport, ConvertOptions, Robot, velocity_limits_from_model
from sawyer_trace.model.urdf import MeshWarning, UrdfJoint, convert_urdf, load_sawyer, parse_package_args, urdf_joints
from sawyer_trace.scenario import RobotConfig, SimConfig


def load_robot(config: RobotConfig, sim: SimConfig, *, source: str | None = None) -> Robot:
    """The robot a scenario names: ``config`` (its ``[robot]`` section) picks the file and overrides the
    profile; ``sim`` gives the joint damping, armature and timestep. The embedded Sawyer is converted once
    per set of options and cached."""
    options = ConvertOptions(packages=dict(config.package_map()), damping=sim.joint_damping, armature=sim.armature,
                             timestep=sim.timestep)
    profile = config.profile(sawyer_profile(), source=source)
    if config.urdf is not None:
        return convert_urdf(config.urdf, options, profile)
    if config.mjcf is not None:
        return load_mjcf(config.mjcf, options, profile)
    if profile == sawyer_profile():
        return load_sawyer(options)
    return convert_urdf(None, options, profile)


__all__ = [
    "CameraPlacement", "ConversionReport", "ConvertOptions", "MeshWarning", "Robot", "RobotProfile", "UrdfJoint",
    "WristCamera", "contact_body_pairs", "convert_urdf", "load_mjcf", "load_profile", "load_robot",
    "load_sawyer", "parse_package_args", "sample_configurations", "sawyer_profile",
    "urdf_joints", "velocity_limits_from_model", "write_scene",
]
