"""The metadata records of ``run.mcap``: the scenario as TOML, the versions of what shapes a recording, how the
run ended, and the summary metrics (flattened to dotted keys, without the wall-clock figures)."""

from __future__ import annotations

import importlib.metadata
import json
from collections.abc import Mapping
from typing import Any

import mujoco
from foxglove.mcap import MCAPWriter

from sawyer_trace.scenario import Scenario, dumps_toml, scenario_to_dict
from sawyer_trace.sim import SimOutcome
from sawyer_trace.summary import flatten
from sawyer_trace.version import package_version


def versions() -> dict[str, str]:
    """Versions of the packages that shape a recording."""
    out = {"sawyer-trace": package_version(), "mujoco": mujoco.__version__}
    for name in ("mink", "foxglove-sdk"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "unknown"
    return out


def summary_record(summary: Mapping[str, Any]) -> dict[str, str]:
    """The summary as ``{dotted.key: JSON value}``, without the wall-clock figures
    (:func:`sawyer_trace.summary.flatten`): the file must not depend on the clock."""
    return {key: json.dumps(value, sort_keys=True) for key, value in flatten(summary, wall_clock=False).items()}


def write_metadata(writer: MCAPWriter, scenario: Scenario, outcome: SimOutcome | None,
                   summary: Mapping[str, Any] | None) -> None:
    """The records ``scenario``, ``versions``, ``outcome`` (when the run ended) and ``summary`` (when it has
    one), in this order."""
    writer.write_metadata("scenario", {"name": str(scenario.name), "toml": dumps_toml(scenario_to_dict(scenario))})
    writer.write_metadata("versions", versions())
    if outcome is not None:
        writer.write_metadata("outcome", {"ok": json.dumps(outcome.ok), "steps": str(outcome.steps),
                                          "time": repr(float(outcome.time)), "reason": outcome.reason})
    if summary:
        writer.write_metadata("summary", summary_record(summary))
