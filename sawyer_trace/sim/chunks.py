"""A chunk of steps, before and after MuJoCo steps it: what it follows, and what stepping it gave.

The loop prepares a chunk (:class:`ChunkPlan`: times, the reference and its end-effector pose, the rollout
controls) without any simulation state, has MuJoCo step it (:class:`ChunkResult`: the states before each
step, their sensors, the final state, the warnings), and reads the pen's sensors from the result
(:class:`ContactSensors`). The references a chunk follows are :data:`Reference` functions of time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from sawyer_trace.control import sensor_slice
from sawyer_trace.tool import CONTACT_SENSOR, SLIDE_SENSOR, TOUCH_SENSOR

#: A reference: times (K,) s -> (q, q̇, q̈), each (K, nq).
Reference = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class ChunkPlan:
    """What a chunk will follow: times ``t`` (K,) s, the reference and its end-effector pose, the rollout
    controls (None: computed torque, stepped in Python) and ``target`` (K,) plan positions of the waypoint
    approached."""

    t: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    controls: np.ndarray | None
    target: np.ndarray
    ref_ee_pos: np.ndarray
    ref_ee_quat: np.ndarray


class ChunkResult(NamedTuple):
    """A simulated chunk, as :meth:`sawyer_trace.sim.Simulation.execute` returns it: ``qpos`` (K, nq),
    ``qvel`` (K, nv) and ``sensors`` (K, nsensordata) of the states *before* each step, the ``final`` state
    (mjSTATE_FULLPHYSICS), MuJoCo's ``warnings`` counters raised (name, count) and the warning texts
    (``messages``) it printed; ``model_qpos`` (K, model nq): the whole model's configuration of those states
    (the pen's slide included)."""

    qpos: np.ndarray
    qvel: np.ndarray
    sensors: np.ndarray
    final: np.ndarray
    warnings: list[tuple[str, int]]
    messages: list[str]
    model_qpos: np.ndarray | None = None


def _sensor(model: mujoco.MjModel, name: str) -> slice:
    found = sensor_slice(model, name)
    if found is None:
        raise ValueError(f"the model has no sensor {name!r} (the pen adds it)")
    return found


class ContactSensors:
    """The pen's sensors in ``sensordata``: normal force (touch), the strongest contact's point and normal,
    the spring compression (see :mod:`sawyer_trace.tool`)."""

    def __init__(self, model: mujoco.MjModel):
        self.force = _sensor(model, TOUCH_SENSOR)
        contact = _sensor(model, CONTACT_SENSOR)  # found, pos (3), normal (3)
        self.found = contact.start
        self.pos = slice(contact.start + 1, contact.start + 4)
        self.normal = slice(contact.start + 4, contact.start + 7)
        self.slide = _sensor(model, SLIDE_SENSOR)

    def fields(self, sensors: np.ndarray, model_qpos: np.ndarray | None) -> dict:
        """The pen's fields of a :class:`~sawyer_trace.sim.StateChunk` from the chunk's sensor rows."""
        found = sensors[:, self.found] > 0
        pos = np.where(found[:, None], sensors[:, self.pos], np.nan)
        return {"contact_force": sensors[:, self.force.start].copy(), "contact_pos": pos,
                "model_qpos": model_qpos,
                "contact_normal": np.where(found[:, None], -sensors[:, self.normal], np.nan),
                "compression": sensors[:, self.slide.start].copy()}
