"""The public API at the top of the package: cheap to import, every name resolves, overrides as a mapping,
the version stated once, and the worked example of docs/api.md run as it stands."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

import sawyer_trace as st

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

REPO = Path(__file__).resolve().parents[1]
API_PAGE = REPO / "docs" / "api.md"
HEAVY = ("mujoco", "mink", "cv2", "matplotlib", "av", "foxglove", "scipy", "mcap")


def _python(code: str, *flags: str, cwd: Path = REPO, env: dict | None = None) -> str:
    done = subprocess.run([sys.executable, *flags, "-c", code], cwd=cwd, capture_output=True, text=True,
                          timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_import_loads_no_heavy_module():
    out = _python("import json, sys, sawyer_trace; sawyer_trace.__version__; sawyer_trace.__all__; dir(sawyer_trace);"
                  f" print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))")
    assert json.loads(out) == []


def test_every_public_name_resolves():
    assert len(st.__all__) == len(set(st.__all__))
    assert set(st.__all__) <= set(dir(st))
    for name in st.__all__:
        value = getattr(st, name)
        if name != "__version__":
            assert value.__module__.startswith("sawyer_trace."), (name, value.__module__)
            assert value.__name__ == name
    namespace: dict = {}
    exec("from sawyer_trace import *", namespace)
    assert set(st.__all__) <= set(namespace)
    for name in ("load_scenario", "run_scenario", "build_task_path", "plan_path", "simulate", "load_sawyer",
                 "TaskPath", "Plan", "Scenario", "UserError"):
        assert name in st.__all__
    with pytest.raises(AttributeError, match="no_such_name"):
        st.no_such_name  # noqa: B018


def test_the_exports_are_the_pipeline_objects():
    from sawyer_trace.pathtypes import TaskPath
    from sawyer_trace.plan import plan_path

    assert st.TaskPath is TaskPath and st.plan_path is plan_path
    assert issubclass(st.UserError, Exception)


def test_version_is_stated_once_in_pyproject(capsys):
    stated = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]["version"]
    assert st.__version__ == stated == metadata.version("sawyer-trace")
    from sawyer_trace.cli import main

    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.split() == ["sawyer-trace", stated]
    assert "__version__ =" not in (REPO / "sawyer_trace" / "__init__.py").read_text(encoding="utf-8")


def test_version_of_a_source_tree_that_is_not_installed(tmp_path):
    """Without site-packages (python -S) there is no metadata: the version comes from pyproject.toml."""
    if sys.version_info < (3, 11):
        pytest.skip("reading pyproject.toml without site-packages needs tomllib (Python 3.11)")
    stated = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]["version"]
    code = (f"import sys; sys.path.insert(0, {str(REPO)!r}); import importlib.metadata as m, sawyer_trace\n"
            "try:\n    m.version('sawyer-trace'); print('installed')\nexcept m.PackageNotFoundError:\n"
            "    print('not installed')\nprint(sawyer_trace.__version__)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    assert _python(code, "-S", "-I", cwd=tmp_path, env=env).split() == ["not", "installed", stated]


def test_overrides_as_a_mapping_match_the_command_line_form():
    as_text = st.load_scenario("circle", ["trajectory.trace_speed=0.02", "source.shape.centre=[0.5, 0.1, 0.2]",
                                          "output.video=false", "mapping.tool_quat=[0.0, 1.0, 0.0, 0.0]"])
    as_mapping = st.load_scenario("circle", {"trajectory.trace_speed": np.float64(0.02),
                                             "source": {"shape": {"centre": np.array([0.5, 0.1, 0.2])}},
                                             "output.video": False, "mapping.tool_quat": (0.0, 1.0, 0.0, 0.0)})
    assert as_mapping.scenario == as_text.scenario
    assert as_mapping.scenario.trajectory.trace_speed == 0.02
    assert st.load_scenario("circle", "output.video=false").scenario.output.video is False
    reset = st.load_scenario("circle", {"mapping.tool_quat": (0.0, 1.0, 0.0, 0.0)}).scenario
    assert st.load_scenario("circle", {"mapping": {"tool_quat": None}}).scenario.mapping.tool_quat is None
    assert reset.mapping.tool_quat == (0.0, 1.0, 0.0, 0.0)


def test_bad_mapping_overrides_are_one_line_errors():
    with pytest.raises(st.UserError, match=r"circle\.toml: trajectory\.trace_sped: unknown key"):
        st.load_scenario("circle", {"trajectory.trace_sped": 0.02})
    with pytest.raises(st.UserError, match=r"trajectory\.trace_speed: -1\.0 is out of range"):
        st.load_scenario("circle", {"trajectory": {"trace_speed": -1.0}})
    with pytest.raises(st.UserError, match="cannot use"):
        st.load_scenario("circle", {"name": object()})


def test_mapping_file_paths_resolve_from_the_working_folder(tmp_path, monkeypatch):
    (tmp_path / "path.csv").write_text("x,y,z\n0.6,0.0,0.2\n0.62,0.0,0.2\n", encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    loaded = st.load_scenario("circle", {"source.kind": "csv", "source.csv": "path.csv"})
    assert Path(loaded.scenario.source.csv) == (tmp_path / "path.csv").resolve()


# ---------------------------------------------------------------------------- the worked example


def _example_code() -> str:
    text = API_PAGE.read_text(encoding="utf-8")
    section = text.split("## Worked example", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, re.S)[0]


def _subscriber_code() -> str:
    """The page's st.simulate snippet (it continues the worked example), and a line printing what it measured."""
    section = API_PAGE.read_text(encoding="utf-8").split("## Subscribers", 1)[1]
    code = re.findall(r"```python\n(.*?)```", section, re.S)[0]
    return code + ('print(f"direct: {outcome.ok} {outcome.steps} {summary[\'tracking\'][\'rms_mm\']:.6f} "\n'
                   '      f"{result.summary[\'tracking\'][\'rms_mm\']:.6f}")\n')


def _documented_output() -> str:
    section = API_PAGE.read_text(encoding="utf-8").split("## Worked example", 1)[1].split("\n## ", 1)[0]
    return section.split("It prints", 1)[1].split("```\n", 2)[1]


def _numbers(line: str) -> list[float]:
    return [float(n) for n in re.findall(r"-?\d+(?:\.\d+)?", line)]


def _documented_summary_keys(page: str) -> set[str]:
    keys = set()
    for row in re.findall(r"^\| (.+?) \|", page, re.M):
        keys |= set(re.findall(r"`([a-z_]+\.[a-z_.*]+|[a-z_]+)`", row))
    return keys


@pytest.fixture(scope="module")
def example(tmp_path_factory) -> tuple[str, Path]:
    folder = tmp_path_factory.mktemp("api_example")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}  # video is off: no OpenGL needed
    out = _python(_example_code() + "\n" + _subscriber_code(), cwd=folder, env=env)
    lines = out.splitlines()
    direct = [line for line in lines if line.startswith("direct: ")]
    assert len(direct) == 1
    return "\n".join(line for line in lines if not line.startswith("direct: ")) + "\n", folder, direct[0]


def test_worked_example_counts_match_the_circle_geometry(example):
    out = example[0]
    toml = tomllib.loads((REPO / "scenes" / "circle.toml").read_text(encoding="utf-8"))
    radius, spacing = toml["source"]["shape"]["radius"], toml["source"]["spacing"]
    pieces = round(2 * math.pi * radius / spacing)
    lines = out.splitlines()
    total, on_circle = _numbers(lines[0])
    assert on_circle == pieces + 1  # a closed boundary ends where it starts
    hovers = 2 if toml["mapping"]["hover_height"] > 0 else 0
    assert total == toml["mapping"]["approach_points"] + hovers + on_circle
    solved, duration = _numbers(lines[1])
    assert solved == total
    assert duration >= 2 * math.pi * radius / toml["trajectory"]["trace_speed"]
    settle, timestep = st.Scenario().sim.settle_time, st.Scenario().sim.timestep
    assert "ok: True" in lines[2]
    simulated, steps = _numbers(lines[2])
    assert steps == round(simulated / timestep)
    assert 0 <= simulated - (duration + settle) <= 2 * timestep + 1e-3  # printed to 1 ms


def test_worked_example_traces_the_circle(example):
    out, folder = example[:2]
    toml = tomllib.loads((REPO / "scenes" / "circle.toml").read_text(encoding="utf-8"))
    radius_mm, spacing = 1000 * toml["source"]["shape"]["radius"], toml["source"]["spacing"]
    lines = out.splitlines()
    rms, peak = _numbers(lines[3])
    assert rms < 0.05 and peak < 0.1
    shape_max, plan_max = _numbers(lines[4])
    assert shape_max <= plan_max + peak + 2e-4  # measured = reference (within tracking) ~ shape (within plan)
    in_plane, mean_r, min_r, max_r = _numbers(lines[5])
    pieces = round(2 * math.pi * radius_mm / 1000 / spacing)
    sagitta = radius_mm * (1 - math.cos(math.pi / pieces))  # chord midpoints lie this far inside the circle
    assert radius_mm - sagitta - peak - 1e-4 <= min_r <= mean_r <= max_r <= radius_mm + peak + 1e-4
    assert in_plane * st.Scenario().sim.timestep >= 2 * math.pi * radius_mm / 1000 / toml["trajectory"]["trace_speed"]
    summary = json.loads((folder / "runs" / "circle" / "summary.json").read_text(encoding="utf-8"))
    assert round(summary["tracking"]["rms_mm"], 4) == rms and summary["sim"]["steps"] == _numbers(lines[2])[1]


def test_worked_example_prints_what_the_page_says(example):
    out = example[0]
    got, documented = out.splitlines(), _documented_output().splitlines()
    assert len(got) == len(documented)
    for line, doc in zip(got, documented, strict=True):
        assert re.sub(r"[-\d.]+", "#", line) == re.sub(r"[-\d.]+", "#", doc), (line, doc)
        for a, b in zip(_numbers(line), _numbers(doc), strict=True):
            assert a == pytest.approx(b, rel=0.02, abs=2e-3), (line, doc)


def test_every_summary_key_is_documented(example):
    folder = example[1]
    summary = json.loads((folder / "runs" / "circle" / "summary.json").read_text(encoding="utf-8"))
    documented = _documented_summary_keys((REPO / "docs" / "control.md").read_text(encoding="utf-8"))

    def leaves(prefix: str, value) -> list[str]:
        if isinstance(value, dict):
            return [k for key, v in value.items() for k in leaves(f"{prefix}.{key}" if prefix else key, v)]
        return [prefix]

    missing = []
    for key in leaves("", summary):
        parent = key.rpartition(".")[0]
        if key not in documented and f"{parent}.*" not in documented:
            missing.append(key)
    assert not missing, f"summary.json keys not documented in docs/control.md: {missing}"


def test_type_checking_imports_match_the_lazy_table():
    """The imports under TYPE_CHECKING (what IDEs see) name exactly the lazily exported objects and modules."""
    import ast

    tree = ast.parse((REPO / "sawyer_trace" / "__init__.py").read_text(encoding="utf-8"))
    block = next(n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING")
    imported = {alias.name: node.module for node in block.body if isinstance(node, ast.ImportFrom)
                for alias in node.names}
    from sawyer_trace import _EXPORTS

    assert imported == _EXPORTS


def test_simulate_directly_gives_the_runs_numbers(example):
    """The page's st.simulate snippet repeats the run's closed loop: same steps, same tracking error."""
    out, _, direct = example
    ok, steps, rms_direct, rms_run = direct.split()[1:]
    assert ok == "True" and int(steps) == _numbers(out.splitlines()[2])[1]
    assert rms_direct == rms_run
