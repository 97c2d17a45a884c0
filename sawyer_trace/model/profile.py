"""The robot profile: what the pipeline must know about a robot beyond its URDF or MJCF, as data.

A :class:`RobotProfile` names the end-effector site, the arm joints the IK
moves, the joints held still (with their angles), the home pose every plan
starts from (also written into the model as the keyframe ``home``) and the
placement of the scene cameras around the workspace. The embedded Sawyer's
profile is ``assets/sawyer/profile.toml``; a scenario's ``robot.*`` keys
override its entries for another robot (:meth:`RobotProfile.replace`).
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

from sawyer_trace.errors import UserError, read_input
from sawyer_trace.resources import asset_path


@dataclass(frozen=True)
class CameraPlacement:
    """A fixed scene camera: ``eye`` and ``target`` (m, base frame), vertical field of view ``fovy`` (degrees)."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    fovy: float = 45.0


@dataclass(frozen=True)
class WristCamera:
    """The camera on the end effector, looking along the site's +z: ``offset`` (m) in the site frame."""

    offset: tuple[float, float, float] = (0.07, 0.0, -0.05)
    fovy: float = 70.0


@dataclass(frozen=True)
class RobotProfile:
    """The robot-specific facts, in one place (see the module docstring).

    ``arm_joints`` may be empty: then every hinge and slide joint not in
    ``held`` is an arm joint. ``home`` and ``held`` map joint names to angles
    (rad); joints ``home`` leaves out stay at 0. ``collision_excludes`` are body pairs never checked against
    each other (pairs naming a body the model lacks are skipped).
    """

    name: str
    ee_site: str
    arm_joints: tuple[str, ...] = ()
    held: Mapping[str, float] = field(default_factory=dict)
    home: Mapping[str, float] = field(default_factory=dict)
    cameras: Mapping[str, CameraPlacement] = field(default_factory=dict)
    wrist_camera: WristCamera | None = WristCamera()
    collision_excludes: tuple[tuple[str, str], ...] = ()

    def __hash__(self) -> int:
        return hash((self.name, self.ee_site, self.arm_joints, tuple(sorted(self.held.items())),
                     tuple(sorted(self.home.items())), tuple(sorted(self.cameras.items())), self.wrist_camera,
                     self.collision_excludes))

    def replace(self, **changes) -> RobotProfile:
        """A copy with some entries changed (``None`` values are ignored)."""
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    def arm_joint_names(self, joint_names: Sequence[str]) -> tuple[str, ...]:
        """The arm joints among ``joint_names`` (qpos order)."""
        if self.arm_joints:
            return tuple(n for n in joint_names if n in self.arm_joints)
        return tuple(n for n in joint_names if n not in self.held)

    def home_q(self, joint_names: Sequence[str], lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """The home pose in qpos order, clipped into the joint ranges (``lower``/``upper``, rad; inf: none)."""
        q = np.array([float(self.home.get(n, 0.0)) for n in joint_names])
        return np.clip(q, lower, upper)


def _triple(value, where: str, file: Path) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3 or not all(isinstance(v, (int, float)) for v in value):
        raise UserError(f"expected a list of 3 numbers, got {value!r}", file=file, field=where)
    x, y, z = (float(v) for v in value)
    return x, y, z


def _angles(table, where: str, file: Path) -> dict[str, float]:
    if not isinstance(table, dict) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                              for v in table.values()):
        raise UserError("expected a table of joint = angle (rad)", file=file, field=where)
    return {str(k): float(v) for k, v in table.items()}


def load_profile(path: str | Path) -> RobotProfile:
    """Read a profile TOML file (keys as in ``assets/sawyer/profile.toml``); bad content is a UserError."""
    path = Path(path)
    try:
        data = tomllib.loads(read_input(path, "robot profile"))
    except tomllib.TOMLDecodeError as error:
        raise UserError(f"malformed TOML: {error}", file=path) from None
    known = {"name", "ee_site", "arm_joints", "held", "home", "cameras", "wrist_camera", "collision_excludes"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise UserError(f"unknown key; valid keys: {', '.join(sorted(known))}", file=path, field=unknown[0])
    if not isinstance(data.get("ee_site"), str):
        raise UserError("expected the name of the end-effector site", file=path, field="ee_site")
    arm = data.get("arm_joints", [])
    if not isinstance(arm, list) or not all(isinstance(n, str) for n in arm):
        raise UserError("expected a list of joint names", file=path, field="arm_joints")
    cameras = {}
    for name, table in data.get("cameras", {}).items():
        where = f"cameras.{name}"
        if not isinstance(table, dict):
            raise UserError("expected a table with eye, target, fovy", file=path, field=where)
        cameras[name] = CameraPlacement(eye=_triple(table.get("eye"), f"{where}.eye", path),
                                        target=_triple(table.get("target"), f"{where}.target", path),
                                        fovy=float(table.get("fovy", 45.0)))
    excludes = data.get("collision_excludes", [])
    if not isinstance(excludes, list) or not all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(b, str) for b in p) for p in excludes):
        raise UserError("expected a list of [body, body] pairs", file=path, field="collision_excludes")
    wrist = data.get("wrist_camera")
    wrist_camera = None if wrist is None else WristCamera(
        offset=_triple(wrist.get("offset", [0.07, 0.0, -0.05]), "wrist_camera.offset", path),
        fovy=float(wrist.get("fovy", 70.0)))
    return RobotProfile(name=str(data.get("name", path.stem)), ee_site=data["ee_site"], arm_joints=tuple(arm),
                        held=_angles(data.get("held", {}), "held", path),
                        home=_angles(data.get("home", {}), "home", path), cameras=cameras, wrist_camera=wrist_camera,
                        collision_excludes=tuple((a, b) for a, b in excludes))


def sawyer_profile() -> RobotProfile:
    """The embedded Sawyer's profile (``assets/sawyer/profile.toml``)."""
    return _SAWYER if _SAWYER is not None else _load_sawyer()


_SAWYER: RobotProfile | None = None


def _load_sawyer() -> RobotProfile:
    global _SAWYER
    _SAWYER = load_profile(asset_path("sawyer", "profile.toml"))
    return _SAWYER
