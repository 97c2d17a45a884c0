"""Every scenario key with extreme and wrong values (Hypothesis, fixed seed, bounded examples).

The loader and the path builder run in this process for most examples: the only outcomes are a
valid scenario (and path) or a :class:`UserError` whose one-line message names the key. A small
sample goes through ``sawyer-trace run`` in a subprocess (recordings off, a short ``sim.max_time``):
exit status 0, 1 or 2, at most 3 lines on stderr, no traceback, within a time limit (no hang).
"""

from __future__ import annotations

import math
import subprocess
import sys

import pytest
from conftest import REPO
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st

from sawyer_trace.errors import UserError
from sawyer_trace.paths import build_task_path
from sawyer_trace.scenario import describe_schema, load_scenario

KEYS = [row[0] for row in describe_schema()]
BASE = "circle"
#: The short circle with nothing recorded: what the subprocess runs are varied from.
QUICK = ["--set", "source.shape.radius=0.02", "--set", "mapping.approach_height=0.03", "--set",
         "mapping.approach_points=5", "--set", "sim.settle_time=0.1", "--set", "output.mcap=false",
         "--set", "output.video=false", "--set", "output.plots=false", "--set", "sim.max_time=20"]

EXTREME_NUMBERS = [0, -1, 1, 2, 3, 7, 0.5, -0.5, 1e-300, 5e-324, -1e-300, 1e-9, 1e9, -1e9, 1e30, 1e308, -1e308,
                   2 ** 31, 2 ** 63 - 1, -(2 ** 63), 10 ** 30, math.inf, -math.inf, math.nan, math.pi]
ODD_STRINGS = ["", " ", "none", "None", "true", "0", "[1, 2", "{", "\u202e\u0000x", "../../../etc/passwd", "/dev/null",
               "/", ".", "é" * 50, "x" * 5000, "\t\n", "nan", "-inf", "coins.png", "auto", "ccw"]

numbers = st.one_of(st.sampled_from(EXTREME_NUMBERS), st.floats(allow_nan=True, allow_infinity=True),
                    st.integers(min_value=-(2 ** 70), max_value=2 ** 70))
scalars = st.one_of(numbers, st.booleans(), st.sampled_from(ODD_STRINGS), st.text(max_size=30))
values = st.one_of(scalars, st.lists(numbers, max_size=0), st.lists(numbers, min_size=1, max_size=8),
                   st.lists(numbers, min_size=200, max_size=400), st.lists(scalars, max_size=5),
                   st.dictionaries(st.sampled_from(["a", "x", "kind"]), scalars, max_size=2))


def toml_text(value) -> str:
    """A value as TOML source (``inf``, ``nan``, quoted strings, arrays, inline tables)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return '"' + "".join(c if c.isprintable() and c not in '"\\' else f"\\u{ord(c):04x}" for c in value) + '"'
    if isinstance(value, list):
        return "[" + ", ".join(toml_text(v) for v in value) + "]"
    return "{" + ", ".join(f"{k} = {toml_text(v)}" for k, v in value.items()) + "}"


def _names_the_key(message: str, key: str) -> bool:
    """The message names the key, its table, or (for a value TOML cannot hold) the --set text."""
    parents = [key.rsplit(".", n)[0] for n in range(key.count(".") + 1)]
    return any(p in message for p in parents) or "(top level)" in message


#: Fixed seed, no example database, no shrinking (a failure is reported as found: CI time stays bounded).
FUZZ = dict(derandomize=True, deadline=None, database=None, phases=[Phase.explicit, Phase.generate],
            suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@settings(max_examples=300, **FUZZ)
@given(key=st.sampled_from(KEYS), value=values, raw=st.booleans(), text=st.text(max_size=40))
def test_the_loader_and_path_builder_take_any_value_of_any_key(key, value, raw, text):
    override = f"{key}={text}" if raw else f"{key}={toml_text(value)}"
    try:
        loaded = load_scenario(BASE, [override])
    except UserError as error:
        message = str(error)
        assert "\n" not in message and len(message) < 2000, message
        assert _names_the_key(message, key) or "--set" in message, (override, message)
        return
    try:
        build_task_path(loaded.scenario, loaded.base_dir)
    except UserError as error:
        assert "\n" not in str(error), str(error)


def _run(tmp_path, *settings_: str) -> subprocess.CompletedProcess:
    args = [sys.executable, "-m", "sawyer_trace.cli", "run", BASE, "--quiet", "--out", str(tmp_path / "run"), *QUICK]
    for text in settings_:
        args += ["--set", text]
    try:
        result = subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=REPO, check=False)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{settings_}: no result within 120 s")
    assert result.returncode in (0, 1, 2), (settings_, result.stderr[-3000:])
    assert "Traceback" not in result.stderr and "panicked" not in result.stderr, result.stderr[-3000:]
    assert len(result.stderr.splitlines()) <= 3, result.stderr[-3000:]
    return result


@settings(max_examples=4, **FUZZ)
@given(key=st.sampled_from([k for k in KEYS if not k.startswith("output.")]), value=scalars)
@example(key="source.shape.centre", value=[1e308, 0.0, 0.0])  # a 1e308 m centre: bad input, not an overflow
@example(key="sim.chunk_steps", value=2 ** 31 - 1)
@example(key="ik.lm_damping", value=1e308)  # these four once ended in tracebacks from the IK or the timing
@example(key="trajectory.trace_speed", value=5e-324)
@example(key="trajectory.sample_rate", value=1e9)
@example(key="control.damping_ratio", value=1e308)
def test_run_with_any_value_exits_0_1_or_2_with_a_short_message(tmp_path_factory, key, value):
    result = _run(tmp_path_factory.mktemp("fuzz"), f"{key}={toml_text(value)}")
    if result.returncode == 2:
        assert _names_the_key(result.stderr, key) or "--set" in result.stderr or "source" in result.stderr, \
            result.stderr


def test_a_run_longer_than_max_time_is_bad_input_before_simulating(tmp_path):
    result = _run(tmp_path, "sim.settle_time=1e9")
    assert result.returncode == 2
    assert "sim.max_time" in result.stderr and "settle_time 1e+09 s" in result.stderr, result.stderr
    assert not (tmp_path / "run").exists()


def test_stiff_gains_at_a_coarse_timestep_run_or_fail_naming_the_keys(tmp_path):
    result = _run(tmp_path, "sim.timestep=0.01", "control.natural_frequency=10000")
    if result.returncode != 0:
        assert result.returncode == 1
        assert "control.natural_frequency" in result.stderr and "sim.timestep" in result.stderr, result.stderr
