"""The house: the layers contract (import-linter), no import cycles, small modules, imports at module level,
types checked (mypy), and docs/architecture.md true to all of it."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "sawyer_trace"
ARCHITECTURE = ROOT / "docs" / "architecture.md"
MAX_LINES = 600
#: Modules that may import the package's own modules inside functions, and why (docs/architecture.md says so):
#: the public API loads each name on first use, the CLI imports a command's modules when it runs.
LAZY_IMPORTERS = {"sawyer_trace": "the lazy public API", "sawyer_trace.cli": "a command's start stays fast"}


def _modules() -> dict[str, Path]:
    out = {}
    for file in sorted(PACKAGE.rglob("*.py")):
        parts = file.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = file
    return out


def _contract() -> dict:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["importlinter"]
    return next(c for c in config["contracts"] if c["type"] == "layers")


def _layers() -> list[list[str]]:
    """The stage contract's layers, top first, each a list of its top-level module names."""
    return [[name.strip() for name in re.split(r"[:|]", layer)] for layer in _contract()["layers"]]


def test_the_layers_contract_holds():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    lint = Path(sys.executable).with_name("lint-imports")
    result = subprocess.run([str(lint), "--no-cache"], cwd=ROOT, env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    assert re.search(r"Contracts: \d+ kept, 0 broken", result.stdout), result.stdout[-2000:]


def test_no_import_cycles_not_even_through_imports_in_functions():
    # grimp counts every import statement of a module, at module level or inside a function alike
    graph = grimp.build_graph("sawyer_trace", include_external_packages=False)
    modules = sorted(m for m in graph.modules if m != "sawyer_trace")
    edges = {m: {i for i in graph.find_modules_directly_imported_by(m) if i != "sawyer_trace" and i in graph.modules}
             for m in modules}
    # importing a.b.c runs a.b's __init__ first: an edge to every package above an imported module, except the
    # importer's own packages (already being imported), so a cycle through a package's __init__ counts too
    for m in modules:
        for i in list(edges[m]):
            parts = i.split(".")
            for k in range(2, len(parts)):
                package = ".".join(parts[:k])
                if package in graph.modules and not (m + ".").startswith(package + "."):
                    edges[m].add(package)
    # a module importing the package root imports the whole public API: a cycle through the root
    roots = sorted(m for m in modules if "sawyer_trace" in graph.find_modules_directly_imported_by(m))
    assert roots == [], f"modules that import the package root: {roots}"
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []
    sys.setrecursionlimit(10000)

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for module in modules:
        if module not in index:
            visit(module)
    assert cycles == []


def test_no_module_is_over_600_lines():
    long = {name: n for name, file in _modules().items() if (n := file.read_text().count("\n")) > MAX_LINES}
    assert long == {}


def test_own_modules_are_imported_at_module_level():
    """An import of the package's own modules inside a function (or an if/try block) hides what a module
    depends on; only the modules of LAZY_IMPORTERS have them."""
    found = {}
    for name, file in _modules().items():
        tree = ast.parse(file.read_text())
        top = {id(node) for node in tree.body}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                targets = [node.module or ""] if node.level == 0 else ["sawyer_trace"]
            elif isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                continue
            if id(node) not in top and any(t == "sawyer_trace" or t.startswith("sawyer_trace.") for t in targets):
                found.setdefault(name, []).append(node.lineno)
    assert set(found) <= set(LAZY_IMPORTERS), {k: v for k, v in found.items() if k not in LAZY_IMPORTERS}


def test_architecture_page_lists_every_module_in_its_layer():
    """docs/architecture.md has one table row a layer (top first, as in the contract) naming every module of it."""
    page = ARCHITECTURE.read_text(encoding="utf-8")
    section = page.split("## Layers", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and not line.startswith("| layer")
            and not line.startswith("|---")]
    layers = _layers()
    assert len(rows) == len(layers), "one row a layer in docs/architecture.md"
    listed: dict[str, int] = {}
    for depth, row in enumerate(rows):
        for module in re.findall(r"`([a-z_][a-z_0-9./]*)`", row.split("|")[2]):
            listed[module.removesuffix(".py").replace("/", ".")] = depth
    for depth, layer in enumerate(layers):
        for top in layer:
            assert listed.get(top) == depth, f"{top}: row {listed.get(top)} of the page, layer {depth} of the contract"
    named = set(listed) | {".".join(m.split(".")[:k]) for m in listed for k in range(1, m.count(".") + 1)}
    for name in _modules():
        if name == "sawyer_trace":
            continue
        tail = name.removeprefix("sawyer_trace.")
        assert tail in named, f"docs/architecture.md does not name {tail}"
    lazy = page.split("## Imports inside functions")[1].split("\n## ")[0]
    for module in LAZY_IMPORTERS:
        assert f"`{'__init__' if module == 'sawyer_trace' else module.removeprefix('sawyer_trace.')}`" in lazy


@pytest.mark.slow
def test_mypy_passes_on_the_package():
    mypy = pytest.importorskip("mypy.api")
    stdout, stderr, status = mypy.run(["--config-file", str(ROOT / "pyproject.toml"), str(PACKAGE)])
    assert status == 0, stdout[-4000:] + stderr[-1000:]
