"""Validation: a scenario table (nested dicts, as TOML reads them) against the schema, into the frozen
dataclasses of :mod:`sawyer_trace.scenario.schema`. An unknown key, a value of the wrong type or outside
its valid range, a failed cross-field check: each a one-line :class:`~sawyer_trace.errors.UserError`
naming the file, the dotted field and what would be valid.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, NoReturn, get_args, get_origin

from sawyer_trace.errors import UserError
from sawyer_trace.resources import resolve_data_path
from sawyer_trace.scenario.keys import type_name


class Validator:
    """Builds a section's dataclass from its TOML table, checking every key against the schema; the first
    problem is a one-line :class:`UserError` naming ``file``, the dotted field and what would be valid.
    Relative file paths resolve against ``base_dir`` (then the package's assets)."""

    def __init__(self, file: str, base_dir: Path):
        self.file = file
        self.base_dir = base_dir

    def fail(self, field_name: str, problem: str) -> NoReturn:
        raise UserError(problem, file=self.file, field=field_name)

    def build(self, cls: type, data: Any, prefix: str) -> Any:
        if not isinstance(data, dict):
            self.fail(prefix or "(top level)", f"expected a table, got {data!r}")
        hints = typing.get_type_hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(fields))
        if unknown:
            name = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
            self.fail(name, "unknown key; valid keys here: " + ", ".join(fields))
        values = {}
        for name, f in fields.items():  # default file paths resolve like given ones
            if name not in data and f.metadata.get("path") and isinstance(f.default, str):
                values[name] = str(self.resolve_path(f.default))
        for name in [n for n, f in fields.items() if n not in data and f.metadata.get("section")]:
            values[name] = self.build(hints[name], {}, f"{prefix}.{name}" if prefix else name)
        for name, value in data.items():
            f = fields[name]
            dotted = f"{prefix}.{name}" if prefix else name
            if f.metadata.get("section"):
                values[name] = self.build(hints[name], value, dotted)
            else:
                values[name] = self.value(hints[name], value, dotted, f.metadata)
        try:
            return cls(**values)
        except (ValueError, TypeError) as error:  # cross-field checks in __post_init__
            self.fail(prefix or "(top level)", str(error))

    def value(self, tp: Any, value: Any, dotted: str, meta: Mapping[str, Any]) -> Any:
        origin = get_origin(tp)
        if origin is typing.Union:
            options = [a for a in get_args(tp) if a is not type(None)]
            if value is None or (isinstance(value, str) and value.lower() == "none" and str not in options):
                return None
            if len(options) == 1:  # Optional[X]: X's own message
                return self.value(options[0], value, dotted, meta)
            for opt in options:
                try:
                    return self.value(opt, value, dotted, meta)
                except UserError:
                    continue
            self.fail(dotted, f"expected {type_name(tp)}, got {value!r}")
        if origin is Literal:
            choices = get_args(tp)
            if value not in choices:
                self.fail(dotted, f"{value!r} is not valid; valid: " + ", ".join(repr(c) for c in choices))
            return value
        if origin is tuple:
            if meta.get("packages"):
                return self.packages(value, dotted)
            if not isinstance(value, (list, tuple)):
                self.fail(dotted, f"expected {type_name(tp)}, got {value!r}")
            length = meta.get("length")
            if length is not None and len(value) != length:
                self.fail(dotted, f"expected a list of {length} values, got {len(value)}")
            inner = get_args(tp)[0]
            return tuple(self.value(inner, v, f"{dotted}[{i}]", meta) for i, v in enumerate(value))
        if tp is bool:
            if not isinstance(value, bool):
                self.fail(dotted, f"expected true or false, got {value!r}")
            return value
        if tp is int:
            if isinstance(value, bool) or not isinstance(value, int):
                self.fail(dotted, f"expected an integer, got {value!r}")
            self.check_range(dotted, value, meta)
            return value
        if tp is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                self.fail(dotted, f"expected a number, got {value!r}")
            value = float(value)
            if not math.isfinite(value):
                self.fail(dotted, f"expected a finite number, got {value!r}")
            self.check_range(dotted, value, meta)
            return value
        if tp is str:
            if not isinstance(value, str):
                self.fail(dotted, f"expected a string, got {value!r}")
            if meta.get("path"):
                if "\x00" in value:
                    self.fail(dotted, "a file name cannot contain a NUL character")
                try:
                    return str(self.resolve_path(value))
                except (OSError, ValueError) as error:  # a name too long for the file system, ...
                    self.fail(dotted, f"not a usable file name ({getattr(error, 'strerror', None) or error})")
            return value
        raise TypeError(f"scenario schema: unsupported type {tp!r} for {dotted}")  # a bug, not user input

    def check_range(self, dotted: str, value: float, meta: Mapping[str, Any]) -> None:
        lo, hi = meta.get("min"), meta.get("max")
        if lo is not None and (value < lo or (meta.get("exclusive_min") and value == lo)):
            relation = ">" if meta.get("exclusive_min") else ">="
            upper = f" and <= {hi}" if hi is not None else ""
            self.fail(dotted, f"{value!r} is out of range; valid: {relation} {lo}" + upper)
        if hi is not None and value > hi:
            self.fail(dotted, f"{value!r} is out of range; valid: <= {hi}")

    def resolve_path(self, text: str) -> Path:
        return resolve_data_path(text, self.base_dir)

    def packages(self, value: Any, dotted: str) -> tuple[str, ...]:
        """``NAME=DIR`` items (a list, or one comma-separated string) with DIR made absolute and checked."""
        items = value.split(",") if isinstance(value, str) else value
        if not isinstance(items, (list, tuple)) or not all(isinstance(i, str) for i in items):
            self.fail(dotted, f"expected a list of NAME=DIR strings, got {value!r}")
        out = []
        for item in items:
            name, sep, folder = item.strip().partition("=")
            if not sep or not name or not folder:
                self.fail(dotted, f"{item!r}: expected NAME=DIR, e.g. sawyer_description=/path/to/it")
            resolved = Path(folder).expanduser()
            resolved = resolved if resolved.is_absolute() else (self.base_dir / resolved).resolve()
            if not resolved.is_dir():
                self.fail(dotted, f"{item!r}: no such folder {resolved}")
            out.append(f"{name}={resolved}")
        return tuple(out)
