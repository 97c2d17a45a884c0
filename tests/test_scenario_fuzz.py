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


# ------------------------------------------------------------------ SVG documents and sweep grids (issue 23)

SVG_NUMBERS = st.one_of(st.sampled_from([0, 1, -1, 0.5, 10, 100, 1e-9, 1e9, 1e12, -1e12, 1e200, 1e308, -1e308,
                                         5e-324]),
                        st.floats(allow_nan=False, allow_infinity=False, width=32),
                        st.integers(min_value=-500, max_value=500))
SVG_WORDS = st.sampled_from(["nan", "inf", "-inf", "1e", "--1", ".", "1.2.3", "e5", "", ","])


def _svg_number(value) -> str:
    return repr(float(value)) if isinstance(value, float) else str(value)


@st.composite
def path_data(draw) -> str:
    """Random SVG path data: every command letter, numbers from tiny to absurd, now and then a bad token."""
    parts = ["M", _svg_number(draw(SVG_NUMBERS)), _svg_number(draw(SVG_NUMBERS))]
    arity = {"M": 2, "L": 2, "H": 1, "V": 1, "C": 6, "S": 4, "Q": 4, "T": 2, "A": 7, "Z": 0}
    for _ in range(draw(st.integers(0, 8))):
        letter = draw(st.sampled_from(sorted(arity)))
        parts.append(letter if draw(st.booleans()) else letter.lower())
        for k in range(arity[letter]):
            if letter == "A" and k in (3, 4):
                parts.append(draw(st.sampled_from(["0", "1"])))
            else:
                parts.append(draw(SVG_WORDS) if draw(st.integers(0, 30)) == 0 else _svg_number(draw(SVG_NUMBERS)))
    return " ".join(parts)


@st.composite
def transforms(draw) -> str:
    kind = draw(st.sampled_from(["translate", "scale", "rotate", "skewX", "skewY", "matrix", "bogus"]))
    count = {"translate": 2, "scale": 2, "rotate": 1, "skewX": 1, "skewY": 1, "matrix": 6, "bogus": 1}[kind]
    return f"{kind}({', '.join(_svg_number(draw(SVG_NUMBERS)) for _ in range(count))})"


@st.composite
def svg_documents(draw) -> str:
    unit = draw(st.sampled_from(["", "px", "mm", "cm", "in", "pt", "%", "em", "furlong"]))
    size = _svg_number(draw(SVG_NUMBERS))
    head = f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}{unit}" height="{size}{unit}"'
    if draw(st.booleans()):
        head += " viewBox=\"" + " ".join(_svg_number(draw(SVG_NUMBERS)) for _ in range(4)) + "\""
    body = ""
    for _ in range(draw(st.integers(1, 4))):
        element = draw(st.sampled_from(["path", "rect", "circle", "line", "polyline"]))
        if element == "path":
            shape = f'<path d="{draw(path_data())}"'
        elif element == "rect":
            shape = '<rect x="{}" y="{}" width="{}" height="{}" rx="{}"'.format(
                *(_svg_number(draw(SVG_NUMBERS)) for _ in range(5)))
        elif element == "circle":
            shape = '<circle cx="{}" cy="{}" r="{}"'.format(*(_svg_number(draw(SVG_NUMBERS)) for _ in range(3)))
        elif element == "line":
            shape = '<line x1="{}" y1="{}" x2="{}" y2="{}"'.format(*(_svg_number(draw(SVG_NUMBERS)) for _ in range(4)))
        else:
            shape = '<polyline points="{}"'.format(" ".join(_svg_number(draw(SVG_NUMBERS)) for _ in range(6)))
        if draw(st.booleans()):
            shape += f' transform="{draw(transforms())}"'
        shape += "/>"
        for _ in range(draw(st.integers(0, 3))):  # nested in groups, each with its own transform
            shape = f'<g transform="{draw(transforms())}">{shape}</g>'
        body += shape
    return head + ">" + body + "</svg>"


def _waypoints(args: list[str]) -> tuple[int, str]:
    import contextlib
    import io

    from sawyer_trace import cli

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = cli.main(args)
    return code, err.getvalue()


@settings(max_examples=40, **FUZZ)
@given(document=svg_documents(), fit=st.booleans())
@example(document='<svg xmlns="http://www.w3.org/2000/svg"><path d="M 0 0 L 1e308 10 L 20 20"/></svg>', fit=False)
@example(document='<svg xmlns="http://www.w3.org/2000/svg"><path d="M 0 0 L 1e308 10 L 20 20"/></svg>', fit=True)
@example(document='<svg xmlns="http://www.w3.org/2000/svg"><g transform="scale(1e300)"><path d="M 0 0 L 1 1"/>'
                  '</g></svg>', fit=False)
def test_waypoints_of_any_svg_exit_0_or_2_with_one_line(tmp_path_factory, document, fit):
    folder = tmp_path_factory.mktemp("svg-fuzz")
    svg = folder / "d.svg"
    svg.write_text(document, encoding="utf-8")
    args = ["waypoints", "circle", "--set", "source.kind=svg", "--set", f"source.svg={svg}",
            "--set", "source.order=nearest", "-o", str(folder / "w.csv")]
    if fit:
        args += ["--set", "mapping.fit=[0.1, 0.1]"]
    code, err = _waypoints(args)
    assert code in (0, 2), err
    assert "Traceback" not in err
    if code == 2:
        assert len(err.strip().splitlines()) == 1, err
        assert not (folder / "w.csv").exists()


GRID_KEYS = st.one_of(st.sampled_from(KEYS), st.sampled_from(["nosuch.key", "control.nosuch", "control", "a.b.c"]))
GRID_VALUES = st.one_of(st.sampled_from(["abc", "1", "2", "0", "-1", "1e308", "inf", "nan", "true", "[1,2]",
                                         "[0.6,0,0.2]", '"x"', "", "none"]),
                        st.floats(allow_nan=True, allow_infinity=True).map(repr))


@settings(max_examples=80, **FUZZ)
@given(grid=st.dictionaries(GRID_KEYS, st.lists(GRID_VALUES, min_size=1, max_size=3), min_size=1, max_size=2))
def test_any_sweep_grid_is_refused_in_one_line_before_running_or_every_variant_loads(tmp_path_factory, grid):
    from sawyer_trace.sweep import parse_grid, points
    from sawyer_trace.sweep.variants import make_variants

    texts = [f"{key}={','.join(values)}" for key, values in grid.items()]
    try:
        variants = make_variants(BASE, points(parse_grid(texts)))
    except UserError as error:
        assert "\n" not in str(error)
        # the command refuses it the same way: exit 2, one line, nothing written, nothing run
        out = tmp_path_factory.mktemp("sweep-fuzz") / "s"
        args = ["sweep", BASE, "--quiet", "--jobs", "1", "--out", str(out)]
        for text in texts:
            args += ["--grid", text]
        code, err = _waypoints(args)
        assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
        assert not out.exists()
        return
    assert all(v.loaded is not None for v in variants)
