"""Writing scenarios back as TOML: the one TOML value writer (:func:`toml_value`), tables of them
(:func:`dumps_toml`, a run folder's ``scenario.toml``) and a scenario as plain nested dicts
(:func:`scenario_to_dict`).

Reading is ``tomllib``'s (:func:`sawyer_trace.scenario.loading.read_toml`); what is written here reads
back to the same values.
"""

from __future__ import annotations

import dataclasses
from typing import Any

#: Characters a TOML basic string must escape, besides ``"`` and ``\\``: the control characters other
#: than tab (TOML allows a tab as it is), with the short escapes TOML has for some of them.
_CONTROL_ESCAPES = {**{chr(c): f"\\u{c:04x}" for c in [*range(0x00, 0x09), *range(0x0A, 0x20), 0x7F]},
                    "\b": "\\b", "\n": "\\n", "\f": "\\f", "\r": "\\r"}
_STRING_ESCAPES = str.maketrans({"\\": "\\\\", '"': '\\"', **_CONTROL_ESCAPES})


def toml_value(value: Any) -> str:
    """A Python value as TOML text (``true``, ``0.02``, ``"text"``, ``[0, 3.14, 0]``) that reads back to it.

    Numbers keep every digit (``repr``: also ``nan``, ``inf``, ``-inf``); a string is a basic string with
    ``"``, ``\\`` and the control characters (tab aside) escaped, everything else as it is (UTF-8); lists
    and tuples are arrays of these. Anything else (``None``, a dict, an object) is a ``TypeError``.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.translate(_STRING_ESCAPES) + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def dumps_toml(data: dict, _prefix: str = "") -> str:
    """Write nested dicts of scalars and lists as TOML (tables after the plain keys)."""
    lines = [f"{k} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    chunks = ["\n".join(lines)] if lines else []
    for key, value in data.items():
        if isinstance(value, dict):
            name = f"{_prefix}.{key}" if _prefix else key
            body = dumps_toml(value, name)
            chunks.append(f"[{name}]\n{body}" if any(not isinstance(v, dict) for v in value.values()) else body)
    return "\n\n".join(c for c in chunks if c) + ("\n" if not _prefix else "")


def scenario_to_dict(obj: Any) -> dict[str, Any]:
    """The scenario as nested plain dicts/lists (tuples become lists; ``None`` fields are left out)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = scenario_to_dict(value)
        elif value is None:
            continue
        elif isinstance(value, tuple):
            out[f.name] = list(value)
        else:
            out[f.name] = value
    return out
