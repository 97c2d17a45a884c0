"""The README and docs/: short README, working links and pictures, docs/keys.md in step with the schema,
every command and option documented."""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import re
import typing
from pathlib import Path

import pytest

from sawyer_trace import cli
from sawyer_trace.scenario import Scenario

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
DOCS = REPO / "docs"
KEYS_PAGE = DOCS / "keys.md"


def _pages() -> list[Path]:
    return [README, *sorted(DOCS.glob("*.md"))]


def _all_text() -> str:
    return "\n".join(p.read_text(encoding="utf-8") for p in _pages())


def test_readme_is_short():
    size = README.stat().st_size
    assert size < 8 * 1024, f"README.md is {size} bytes; keep it under 8 kB and move reference text into docs/"


def test_readme_quick_start_is_what_ci_runs():
    text = README.read_text(encoding="utf-8")
    quick = text.split("## Quick start", 1)[1].split("```\n", 2)[1].splitlines()
    assert quick == ["pip install . && sawyer-trace run", 'pip install ".[test]" && pytest']
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8").strip().splitlines()
    assert ci[-1] == quick[1]


def _slug(heading: str) -> str:
    """GitHub's anchor for a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def test_links_and_pictures_resolve():
    problems = []
    for page in _pages():
        text = page.read_text(encoding="utf-8")
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+://", target):
                continue
            file, _, anchor = target.partition("#")
            path = (page.parent / file).resolve() if file else page
            if not path.exists():
                problems.append(f"{page.name}: {target}: no such file")
            elif anchor and path.suffix == ".md":
                headings = re.findall(r"^#+ (.+)$", path.read_text(encoding="utf-8"), re.M)
                if anchor not in {_slug(h) for h in headings}:
                    problems.append(f"{page.name}: {target}: no such heading")
    assert not problems, "\n".join(problems)
    for picture in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README.read_text(encoding="utf-8")):
        data = (REPO / picture).read_bytes()
        assert data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) < 200_000, picture


def _schema_keys(cls: type = Scenario, prefix: str = "") -> list[str]:
    """Every leaf key of the schema, walked from the dataclasses themselves."""
    keys = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        dotted = f"{prefix}.{f.name}" if prefix else f.name
        keys += _schema_keys(hints[f.name], dotted) if dataclasses.is_dataclass(hints[f.name]) else [dotted]
    return keys


def test_keys_page_matches_the_schema(capsys):
    assert cli.main(["keys", "--markdown"]) == 0
    generated = capsys.readouterr().out
    page = KEYS_PAGE.read_text(encoding="utf-8") if KEYS_PAGE.exists() else ""
    if page != generated:
        diff = "".join(list(difflib.unified_diff(page.splitlines(True), generated.splitlines(True), "docs/keys.md",
                                                 "sawyer-trace keys --markdown"))[:40])
        pytest.fail(f"docs/keys.md disagrees with the scenario schema; regenerate it with "
                    f"`{cli.KEYS_MARKDOWN_COMMAND}`\n{diff}")
    assert cli.main(["keys"]) == 0
    listed = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    on_page = re.findall(r"^\| `([^`]+)` \|", page, re.M)
    assert on_page == listed == _schema_keys()


def _commands() -> dict[str, argparse.ArgumentParser]:
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def test_every_command_is_in_the_readme_table():
    table = README.read_text(encoding="utf-8").split("## Commands", 1)[1].split("\n## ", 1)[0]
    listed = re.findall(r"^\| `sawyer-trace (\S+)", table, re.M)
    assert sorted(listed) == sorted(_commands())


def test_every_option_is_documented():
    text = _all_text()
    missing = []
    for name, parser in _commands().items():
        for action in parser._actions:
            for option in action.option_strings:
                if option not in ("-h", "--help") and option not in text:
                    missing.append(f"sawyer-trace {name} {option}")
    assert not missing, f"options not mentioned in README.md or docs/: {missing}"
