"""Scenario files: the schema, loading from TOML, ``--set`` overrides, validation.

A scenario is a TOML file with one table per pipeline stage (``[source]``,
``[mapping]``, ``[ik]``, ``[trajectory]``, ...). Each table is described by a
frozen dataclass (:mod:`~sawyer_trace.scenario.schema`); every field has a default, a type and a one-line
``doc``. Loading checks every key against the schema: an unknown key, a value
of the wrong type or outside its valid range is a :class:`~sawyer_trace.errors.UserError`
naming the file, the dotted field and what would be valid.

Relative file paths in a scenario (fields marked ``path=True``) are resolved
against the folder of the scenario file; a bare name that does not exist there
is looked up in the package's ``assets/`` (so ``image = "images/coins.png"``
works from any scenario).

``--set KEY=VALUE`` overrides a key by its dotted name; the value is read as a
TOML value (``0.02``, ``true``, ``[0, 3.14, 0]``, ``"text"``) and, when that
fails, taken as a plain string (``--set source.image=photo.jpg``). A relative
file path given with ``--set`` names a file in the working folder when there is
one there (otherwise it resolves like a path in the file).

The package, bottom up: :mod:`~sawyer_trace.scenario.toml` (the TOML value writer, ``scenario.toml``),
:mod:`~sawyer_trace.scenario.schema` (the dataclasses), :mod:`~sawyer_trace.scenario.keys` (the key table),
:mod:`~sawyer_trace.scenario.validation` (a table against the schema) and
:mod:`~sawyer_trace.scenario.loading` (files, embedded scenarios, ``--set``).
"""

from sawyer_trace.scenario.keys import describe_schema
from sawyer_trace.scenario.loading import (
    LoadedScenario,
    apply_overrides,
    embedded_scenarios,
    load_scenario,
    locate_scenario,
    override_texts,
    parse_override,
    read_toml,
    scenario_from_dict,
)
from sawyer_trace.scenario.schema import (
    ControlConfig,
    FontConfig,
    IKConfig,
    MappingConfig,
    MembraneConfig,
    OutputConfig,
    RobotConfig,
    Scenario,
    SegmentationConfig,
    ShapeConfig,
    SimConfig,
    SourceConfig,
    SupervisorConfig,
    SurfaceConfig,
    ToolConfig,
    TrajectoryConfig,
)
from sawyer_trace.scenario.toml import dumps_toml, scenario_to_dict, toml_value

__all__ = [
    "ControlConfig",
    "FontConfig",
    "IKConfig",
    "LoadedScenario",
    "MappingConfig",
    "MembraneConfig",
    "OutputConfig",
    "RobotConfig",
    "Scenario",
    "SegmentationConfig",
    "ShapeConfig",
    "SimConfig",
    "SourceConfig",
    "SupervisorConfig",
    "SurfaceConfig",
    "ToolConfig",
    "TrajectoryConfig",
    "apply_overrides",
    "describe_schema",
    "dumps_toml",
    "embedded_scenarios",
    "load_scenario",
    "locate_scenario",
    "override_texts",
    "parse_override",
    "read_toml",
    "scenario_from_dict",
    "scenario_to_dict",
    "toml_value",
]
