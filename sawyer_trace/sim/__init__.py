"""The simulation: MuJoCo steps the plant in chunks while the controller follows the plan; subscribers watch.

:func:`simulate` runs one closed loop (:mod:`sawyer_trace.sim.loop`) and hands every chunk and event to
its subscribers as plain data (:mod:`sawyer_trace.sim.types`); :func:`simulate_gain_variants` steps
several gain variants of one plan together, one ``mujoco.rollout`` call over all their models per chunk
(:mod:`sawyer_trace.sim.rollout`). The simulation knows nothing about files: recorders and metrics
subscribe to it.
"""

from sawyer_trace.sim.chunks import ChunkResult, Reference
from sawyer_trace.sim.loop import Simulation, SimulationError, simulate
from sawyer_trace.sim.rollout import GainVariant, simulate_gain_variants
from sawyer_trace.sim.types import EVENT_KINDS, SimContext, SimEvent, SimOutcome, SimSubscriber, StateChunk

__all__ = [
    "EVENT_KINDS",
    "ChunkResult",
    "GainVariant",
    "Reference",
    "SimContext",
    "SimEvent",
    "SimOutcome",
    "SimSubscriber",
    "Simulation",
    "SimulationError",
    "StateChunk",
    "simulate",
    "simulate_gain_variants",
]
