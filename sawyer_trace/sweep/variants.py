"""The variants of a sweep: ``--grid`` and ``--random`` parsed into points, each point a validated scenario.

A *variant* is the scenario with some keys overridden (``--grid KEY=V1,V2``, ``--random KEY=LO:HI``, on
top of the sweep's own ``--set`` overrides), named by a short stable id (a hash of its resolved overrides).
Every variant is validated before any runs: bad input in one (an unknown key, an invalid value) is the sweep's
error, one line naming the key and the value (:func:`make_variants`); variants that differ only in the
controller gains (:data:`GAIN_KEYS`) share one plan (:meth:`Variant.plan_key`).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sawyer_trace.errors import UserError
from sawyer_trace.scenario import LoadedScenario, load_scenario, parse_override, scenario_to_dict, toml_value

#: Keys whose variants share one plan and can be simulated together (the controller gains).
GAIN_KEYS = ("control.natural_frequency", "control.damping_ratio")

#: Overrides every variant gets unless the sweep records (``--record``).
RECORDINGS_OFF = ("output.mcap=false", "output.video=false", "output.plots=false")


@dataclass(frozen=True)
class Variant:
    """One point of the sweep: ``values`` (swept key -> value), ``overrides`` (every ``KEY=VALUE`` text it
    applies, the sweep's own first), ``id`` (stable hash of the resolved overrides), and either ``loaded``
    (the validated scenario) or ``error`` (why it is bad input)."""

    id: str
    values: dict
    overrides: tuple[str, ...]
    loaded: LoadedScenario | None = None
    error: str = ""

    def plan_key(self) -> str | None:
        """Variants with the same key share one plan (they differ only in :data:`GAIN_KEYS`) and are simulated
        together; None: never (bad input, supervisor mode, computed torque, recordings)."""
        if self.loaded is None:
            return None
        s = self.loaded.scenario
        if s.control.mode != "trajectory" or s.control.law != "feedforward_pd" or not s.control.enabled \
                or s.output.mcap or s.output.video or s.output.plots:
            return None
        data = scenario_to_dict(s)
        for dotted in GAIN_KEYS:
            section, key = dotted.split(".")
            data[section].pop(key, None)
        return json.dumps([self.loaded.source, str(self.loaded.base_dir), data], sort_keys=True, default=str)


def split_values(text: str) -> list[str]:
    """``V1,V2,...`` split at the commas outside brackets and quotes (``[0.6, 0, 0.2],[0.5, 0, 0.2]`` is two)."""
    parts, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts]


def parse_grid(texts: Iterable[str]) -> dict[str, list[str]]:
    """``--grid KEY=V1,V2`` options -> {key: [value texts]} (a key given twice is bad input)."""
    grid: dict[str, list[str]] = {}
    for text in texts:
        if "=" not in text:
            raise UserError(f"--grid {text!r}: expected KEY=V1,V2,... (e.g. --grid control.natural_frequency=10,20)")
        key, raw = (part.strip() for part in text.split("=", 1))
        parse_override(f"{key}=0")  # checks the key is a dotted name
        values = split_values(raw)
        if key in grid:
            raise UserError(f"--grid {text!r}: {key} is swept twice")
        if not raw or any(not v for v in values):
            raise UserError(f"--grid {text!r}: expected one or more values separated by commas")
        grid[key] = values
    return grid


def parse_random(texts: Iterable[str]) -> dict[str, tuple[float, float]]:
    """``--random KEY=LO:HI`` options -> {key: (lo, hi)}."""
    ranges: dict[str, tuple[float, float]] = {}
    for text in texts:
        key, _, raw = text.partition("=")
        key = key.strip()
        try:
            lo, hi = (float(v) for v in raw.split(":"))
        except ValueError:
            raise UserError(f"--random {text!r}: expected KEY=LO:HI with two numbers (e.g. "
                            f"--random control.damping_ratio=0.5:1.5)") from None
        parse_override(f"{key}=0")
        if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
            raise UserError(f"--random {text!r}: expected finite LO <= HI")
        if key in ranges:
            raise UserError(f"--random {text!r}: {key} is sampled twice")
        ranges[key] = (lo, hi)
    return ranges


def _lists(value: Any) -> Any:
    """Tuples (at any depth) as lists, which the scenario's TOML writer takes."""
    if isinstance(value, (list, tuple)):
        return [_lists(v) for v in value]
    return value


def toml_text(value: Any) -> str:
    """A Python value as the TOML text ``--set`` reads back (numbers keep every digit), written by the
    scenario's TOML value writer."""
    try:
        return toml_value(_lists(value))
    except TypeError:
        raise UserError(f"cannot sweep over {value!r}: expected numbers, strings, booleans or lists of them") from None


def points(grid: Mapping[str, Sequence[str]], ranges: Mapping[str, tuple[float, float]] | None = None,
           samples: int = 0, seed: int = 0) -> list[dict[str, str]]:
    """Every combination of the grid values (first key slowest), each with each of ``samples`` random
    points drawn uniformly from ``ranges`` (numpy's default generator seeded with ``seed``): {key: value text}."""
    ranges = dict(ranges or {})
    combos: list[dict[str, str]] = [{}]
    for key, values in grid.items():
        combos = [{**c, key: v} for c in combos for v in values]
    if ranges:
        if samples < 1:
            raise UserError("--random needs --samples N (N >= 1)")
        overlap = sorted(set(ranges) & set(grid))
        if overlap:
            raise UserError(f"--random {overlap[0]}: the key is also in --grid")
        rng = np.random.default_rng(seed)
        draws = [{key: repr(float(rng.uniform(lo, hi))) for key, (lo, hi) in ranges.items()} for _ in range(samples)]
        combos = [{**c, **d} for c in combos for d in draws]
    elif samples:
        raise UserError("--samples needs at least one --random KEY=LO:HI")
    return combos


def _lookup(data: dict, dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(data, dict) or part not in data:
            return None
        data = data[part]
    return data


def variant_id(resolved: Mapping[str, Any]) -> str:
    """A short stable id of a variant: the first 10 hex digits of SHA-256 of its resolved overrides."""
    text = json.dumps(dict(sorted(resolved.items())), sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:10]


def make_variants(scenario: str | Path | None, combos: Sequence[Mapping[str, str]], sets: Sequence[str] = (),
                  record: bool = False) -> list[Variant]:
    """Load and validate every variant before any runs. The sweep's own ``sets`` must be valid on their own
    (checked first); then a variant that is bad input (an unknown key, an invalid value) is the whole sweep's
    :class:`UserError`, one line naming the variant's swept keys and values and what is wrong: nothing has run
    and nothing is written."""
    base = tuple(([] if record else list(RECORDINGS_OFF)) + list(sets))
    load_scenario(scenario, base)  # the scenario and --set themselves: bad input stops the sweep
    variants: list[Variant] = []
    seen: dict[str, dict] = {}
    for combo in combos:
        swept = tuple(f"{key}={text}" for key, text in combo.items())
        values = {key: parse_override(f"{key}={text}")[1] for key, text in combo.items()}
        overrides = base + swept
        keys = [parse_override(o)[0] for o in overrides]
        try:
            loaded = load_scenario(scenario, overrides)
        except UserError as exc:
            named = ", ".join(f"{key}={text}" for key, text in combo.items())
            what = ": ".join(p for p in (exc.field, exc.problem) if p)
            raise UserError(f"variant {named}: {what}", file=exc.file) from None
        data = scenario_to_dict(loaded.scenario)
        resolved = {".".join(k): _lookup(data, ".".join(k)) for k in keys}
        vid = variant_id(resolved)
        if vid in seen:
            raise UserError(f"variants {seen[vid]} and {dict(values)} are the same scenario (repeated grid value?)")
        seen[vid] = dict(values)
        variants.append(Variant(id=vid, values=values, overrides=overrides, loaded=loaded))
    return variants
