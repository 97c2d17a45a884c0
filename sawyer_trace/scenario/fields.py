"""The two field kinds of the scenario schema: a key (:func:`option`: its default, one-line doc and valid
range, read by the validator and the key table) and a nested table (:func:`section`)."""

from __future__ import annotations

from dataclasses import field
from typing import Any


def option(default: Any, doc: str, *, min: float | None = None, max: float | None = None,
           exclusive_min: bool = False, path: bool = False, length: int | None = None,
           packages: bool = False) -> Any:
    """A scenario field: default value, one-line documentation and its valid range.

    ``min``/``max`` bound numbers (and every element of a number list);
    ``exclusive_min`` makes ``min`` strict; ``path`` marks a file path resolved
    against the scenario's folder; ``length`` fixes the length of a list; ``packages`` marks a list of
    ``NAME=DIR`` items whose folders resolve like paths.
    """
    meta = {"doc": doc, "min": min, "max": max, "exclusive_min": exclusive_min, "path": path, "length": length,
            "packages": packages}
    if isinstance(default, (list, dict)):
        raise TypeError("use a tuple for list defaults")
    return field(default=default, metadata=meta)


def section(cls: type, doc: str) -> Any:
    """A nested table of the scenario, with a default built from its own defaults."""
    return field(default_factory=cls, metadata={"doc": doc, "section": True})
