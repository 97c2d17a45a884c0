"""Loading: a scenario file (or an embedded one by name), ``--set KEY=VALUE`` overrides, validation.

``--set`` reads its value as a TOML value (``0.02``, ``true``, ``[0, 3.14, 0]``, ``"text"``) and, when
that fails, takes it as a plain string (``--set source.image=photo.jpg``). A relative file path given
with ``--set`` names a file in the working folder when there is one there (otherwise it resolves like a
path in the file).
"""

from __future__ import annotations

import copy
import dataclasses
import sys
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

from sawyer_trace.errors import UserError, read_input
from sawyer_trace.resources import scene_path
from sawyer_trace.scenario.schema import Scenario
from sawyer_trace.scenario.toml import toml_value
from sawyer_trace.scenario.validation import Validator


@dataclass(frozen=True)
class LoadedScenario:
    """A validated scenario with where it came from."""

    scenario: Scenario
    source: str  # file path, or "<embedded NAME>"
    base_dir: Path  # folder that relative paths were resolved against


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``a.b.c=VALUE`` into its key path and a TOML-parsed value (a plain string as fallback)."""
    if "=" not in text:
        raise UserError(f"--set {text!r}: expected KEY=VALUE (e.g. --set trajectory.trace_speed=0.05)")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise UserError(f"--set {text!r}: the key must be a dotted name such as source.kind")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.split("."), value


def apply_overrides(data: dict, overrides: typing.Iterable[str]) -> dict:
    """Return a copy of the scenario table with each ``KEY=VALUE`` override set."""
    data = copy.deepcopy(data)
    for text in overrides:
        keys, value = parse_override(text)
        table = data
        for depth, key in enumerate(keys[:-1]):
            nxt = table.setdefault(key, {})
            if not isinstance(nxt, dict):
                raise UserError(f"--set {text!r}: {'.'.join(keys[:depth + 1])} is a value, not a table")
            table = nxt
        table[keys[-1]] = value
    return data


def read_toml(path: Path) -> dict:
    """Read a TOML file; a missing, unreadable or malformed file is a one-line UserError."""
    text = read_input(path, "scenario")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise UserError(f"malformed TOML: {error}", file=path) from None


def embedded_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package (``coins``, ``membrane``, ``circle``, ...)."""
    folder = scene_path()
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []


def locate_scenario(name_or_path: str | None, default: str = "coins") -> Path:
    """A scenario argument is a file path or the name of an embedded scenario; ``None`` picks ``default``."""
    if name_or_path is None:
        name_or_path = default
    candidate = Path(name_or_path)
    if candidate.exists() or candidate.suffix == ".toml" or len(candidate.parts) > 1:
        return candidate
    embedded = scene_path(f"{name_or_path}.toml")
    if embedded.exists():
        return embedded
    raise UserError(
        f"no such scenario file or embedded scenario; embedded: {', '.join(embedded_scenarios()) or 'none'}",
        file=name_or_path,
    )


def _keys_marked(mark: str, cls: type = Scenario, prefix: str = "") -> set[str]:
    """Dotted names of the schema's fields whose metadata carry ``mark`` (``path``: file names; ``packages``:
    ``NAME=DIR`` lists)."""
    keys = set()
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        dotted = f"{prefix}.{f.name}" if prefix else f.name
        if f.metadata.get("section"):
            keys |= _keys_marked(mark, hints[f.name], dotted)
        elif f.metadata.get(mark):
            keys.add(dotted)
    return keys


def _exists(path: Path) -> bool:
    """``path.exists()``, False for a name the file system cannot hold (too long, a NUL in it)."""
    try:
        return path.exists()
    except (OSError, ValueError):
        return False


def _paths_from_cwd(overrides: typing.Iterable[str]) -> list[str]:
    """A relative file path given with ``--set`` names a file in the working folder when one is there."""
    out = []
    path_keys = _keys_marked("path")
    for text in overrides:
        keys, value = parse_override(text)
        dotted = ".".join(keys)
        if dotted in path_keys and isinstance(value, str) and not Path(value).is_absolute() \
                and _exists(Path.cwd() / value):
            text = f"{dotted}={toml_value(str((Path.cwd() / value).resolve()))}"
        elif dotted in _keys_marked("packages") and isinstance(value, (str, list)):
            items = value.split(",") if isinstance(value, str) else value
            fixed = []
            for item in items:
                name, sep, folder = str(item).strip().partition("=")
                if sep and folder and not Path(folder).expanduser().is_absolute() and (Path.cwd() / folder).is_dir():
                    item = f"{name}={(Path.cwd() / folder).resolve()}"
                fixed.append(item)
            text = f"{dotted}={toml_value(fixed)}"
        out.append(text)
    return out


def override_texts(overrides: typing.Iterable[str] | typing.Mapping[str, Any]) -> list[str]:
    """``--set`` texts from a list of them (``["ik.head_pan=0.1"]``) or from a mapping of dotted keys to
    Python values (``{"ik.head_pan": 0.1, "source.shape.centre": (0.5, 0, 0.2)}``; nested tables such as
    ``{"ik": {"head_pan": 0.1}}`` too). ``None`` as a value stands for the key's ``none``."""
    if isinstance(overrides, str):
        return [overrides]
    if not isinstance(overrides, typing.Mapping):
        return list(overrides)

    def plain(value: Any) -> Any:
        if hasattr(value, "tolist"):  # numpy arrays and scalars
            value = value.tolist()
        if isinstance(value, (list, tuple)):
            return [plain(v) for v in value]
        return str(value) if isinstance(value, Path) else value

    texts = []
    for key, value in overrides.items():
        if isinstance(value, typing.Mapping):
            texts += [f"{key}.{text}" for text in override_texts(value)]
        else:
            try:
                texts.append(f"{key}=" + ("none" if value is None else toml_value(plain(value))))
            except TypeError:
                raise UserError(f"override {key!r}: cannot use {value!r} as a scenario value") from None
    return texts


def load_scenario(name_or_path: str | Path | None = None,
                  overrides: typing.Iterable[str] | typing.Mapping[str, Any] = (),
                  default: str = "coins") -> LoadedScenario:
    """Load, override and validate a scenario file (or an embedded one by name).

    ``overrides`` are ``--set`` texts (``["ik.head_pan=0.1"]``) or a mapping (``{"ik.head_pan": 0.1}``),
    see :func:`override_texts`."""
    path = locate_scenario(None if name_or_path is None else str(name_or_path), default)
    data = apply_overrides(read_toml(path), _paths_from_cwd(override_texts(overrides)))
    validator = Validator(str(path), path.resolve().parent)
    scenario = validator.build(Scenario, data, "")
    return LoadedScenario(scenario=scenario, source=str(path), base_dir=path.resolve().parent)


def scenario_from_dict(data: dict, overrides: typing.Iterable[str] = (), *, file: str = "<scenario>",
                       base_dir: Path | None = None) -> Scenario:
    """Validate a scenario given as a dict (same rules as a file)."""
    data = apply_overrides(data, override_texts(overrides))
    return Validator(file, base_dir or Path.cwd()).build(Scenario, data, "")
