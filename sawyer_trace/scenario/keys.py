"""Every scenario key as a row: the key table behind ``sawyer-trace keys`` and ``docs/keys.md``
(:func:`describe_schema`), and a schema type in words (:func:`type_name`, also the validator's wording)."""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Literal, get_args, get_origin

from sawyer_trace.scenario.schema import Scenario
from sawyer_trace.scenario.toml import toml_value


def type_name(tp: Any) -> str:
    """A schema type in words, as the validator's messages and the key table name it ("a list of numbers")."""
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin in (tuple,):
        args = get_args(tp)
        inner = args[0] if args else Any
        return "a list of " + {float: "numbers", int: "integers", str: "strings"}.get(inner, type_name(inner))
    if origin is typing.Union:
        return " or ".join(type_name(a) for a in get_args(tp) if a is not type(None))
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false"}.get(tp, str(tp))


def describe_schema(cls: type = Scenario, prefix: str = "") -> list[tuple[str, str, str, str]]:
    """Every scenario key as ``(dotted name, type, default, doc)`` rows, in schema order."""
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        dotted = f"{prefix}.{f.name}" if prefix else f.name
        if f.metadata.get("section"):
            rows.extend(describe_schema(hints[f.name], dotted))
            continue
        default = f.default
        shown = "none" if default is None else toml_value(list(default) if isinstance(default, tuple) else default)
        extra = []
        meta = f.metadata
        if meta.get("min") is not None:
            extra.append(("> " if meta.get("exclusive_min") else ">= ") + f"{meta['min']:g}")
        if meta.get("max") is not None:
            extra.append(f"<= {meta['max']:g}")
        doc = meta.get("doc", "") + (f" ({', '.join(extra)})" if extra else "")
        rows.append((dotted, type_name(hints[f.name]), shown, doc))
    return rows
