"""The data the simulation loop hands to its subscribers (metrics, recorders, progress).

The loop (:mod:`sawyer_trace.sim.loop`) steps MuJoCo in chunks of many steps (whole
chunks run in C through ``mujoco.rollout``), then hands each chunk to every
subscriber as a :class:`StateChunk` of time-aligned arrays, and every
discrete happening as a :class:`SimEvent`. Subscribers never touch the live
``MjData``; they get plain numpy arrays, so a recorder can decimate, a metric
can accumulate, and nothing they do changes the physics.

Row ``k`` of a chunk is the state at time ``time[k]`` *before* step ``k``,
the reference the controller was given at that time and the joint torque it
applied during that step. All arrays are in MuJoCo qpos order; quaternions
are w, x, y, z.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import mujoco
import numpy as np

from sawyer_trace.model import Robot
from sawyer_trace.plan import Plan
from sawyer_trace.scenario import Scenario


@dataclass(frozen=True)
class StateChunk:
    """A run of consecutive simulation steps.

    ``time`` (K,) s; ``qpos``, ``qvel`` (K, nq) rad, rad/s: the measured state;
    ``torque`` (K, nu) N*m: total actuator torque applied at each joint (after
    clamping to the effort limits); ``q_ref``, ``qd_ref`` (K, nq): the
    reference the controller was given; ``ee_pos`` (K, 3) m and ``ee_quat``
    (K, 4) w, x, y, z: the end-effector site measured; ``target_pos`` (K, 3),
    ``target_quat`` (K, 4): the task-space waypoint being approached (the
    current waypoint in supervisor mode, the next one in trajectory mode);
    ``waypoint`` (K,) int: its index in the task path; ``saturated`` (K,) bool:
    a joint torque at its limit in that step; ``ref_ee_pos`` (K, 3) m and
    ``ref_ee_quat`` (K, 4) w, x, y, z: the end-effector site at ``q_ref``
    (forward kinematics of the reference, against which tracking is measured).

    With the pen (``tool.kind = "pen"``): ``contact_force`` (K,) N, the
    tip's normal contact force (0 off the surface); ``contact_pos`` (K, 3) m
    and ``contact_normal`` (K, 3) (out of the surface) of its strongest contact,
    NaN without one; ``compression`` (K,) m of the holder's spring. None
    without the pen.
    """

    time: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    torque: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    ee_pos: np.ndarray
    ee_quat: np.ndarray
    target_pos: np.ndarray
    target_quat: np.ndarray
    waypoint: np.ndarray
    saturated: np.ndarray
    ref_ee_pos: np.ndarray
    ref_ee_quat: np.ndarray
    contact_force: np.ndarray | None = None
    contact_pos: np.ndarray | None = None
    contact_normal: np.ndarray | None = None
    compression: np.ndarray | None = None
    model_qpos: np.ndarray | None = None

    @property
    def full_qpos(self) -> np.ndarray:
        """(K, model nq): the whole model's configuration (the pen's slide included), for posing the model."""
        return self.qpos if self.model_qpos is None else self.model_qpos

    def __len__(self) -> int:
        return len(self.time)


#: Kinds of :class:`SimEvent` and the ``detail`` keys each carries:
#:
#: * ``run_start``: ``mode``;
#: * ``segment_start``: ``segment``, when the tool sets off along a traced boundary from its first trace
#:   waypoint (trajectory mode: the planned time it is there; supervisor mode: once it was reached there);
#: * ``waypoint_reached``: ``waypoint`` (index in the task path), ``error_mm``;
#: * ``segment_end``: ``segment``, when the boundary's last trace waypoint is reached;
#: * ``saturation``: ``joints``, the names of the joints whose torque reached its limit;
#: * ``warning``: ``message``, MuJoCo's warning;
#: * ``run_end``: ``ok``, ``reason``.
EVENT_KINDS = ("run_start", "waypoint_reached", "segment_start", "segment_end", "saturation", "warning", "run_end")


@dataclass(frozen=True)
class SimEvent:
    """Something that happened at simulation time ``time`` (s).

    ``kind`` is one of :data:`EVENT_KINDS`; ``detail`` carries plain JSON-able
    values, the keys listed there.
    """

    time: float
    kind: str
    detail: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in EVENT_KINDS:
            raise ValueError(f"unknown event kind {self.kind!r}; valid: {', '.join(EVENT_KINDS)}")


@dataclass(frozen=True)
class SimContext:
    """What a subscriber may want to know before the first chunk.

    ``robot`` (a :class:`sawyer_trace.model.Robot`), ``model`` (the
    ``MjModel`` being stepped, with the tracing surface in it), ``plan`` (a
    :class:`sawyer_trace.plan.Plan`), ``scenario`` (the validated
    :class:`sawyer_trace.scenario.Scenario`), ``timestep`` (s) and ``mode``
    (``"trajectory"`` or ``"supervisor"``).
    """

    robot: Robot
    model: mujoco.MjModel
    plan: Plan
    scenario: Scenario
    timestep: float
    mode: str


@dataclass(frozen=True)
class SimOutcome:
    """How the run ended: ``ok``; ``reason`` when it did not (diverged, supervisor timeout, interrupted);
    ``steps`` simulated, the simulated time ``time`` (s) and how many waypoints were ``reached``
    (supervisor: within tolerance; trajectory: passed at their planned time)."""

    ok: bool
    steps: int
    time: float
    reason: str = ""
    reached: int = 0


class SimSubscriber(Protocol):
    """Receives the run as it happens: subclass it and override the hooks you need (each is a no-op here), or
    give any class these four hooks (it is a protocol).

    None may change the physics. The loop calls :meth:`on_start` once, then
    :meth:`on_chunk` for every chunk and :meth:`on_event` for every event in
    time order, and :meth:`on_finish` once, also when the run failed or was
    interrupted.
    """

    def on_start(self, context: SimContext) -> None:
        """Before the first chunk."""
        return None

    def on_chunk(self, chunk: StateChunk) -> None:
        """A chunk of consecutive steps."""
        return None

    def on_event(self, event: SimEvent) -> None:
        """A discrete happening."""
        return None

    def on_finish(self, outcome: SimOutcome) -> None:
        """After the last chunk."""
        return None
