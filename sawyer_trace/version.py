"""The package's version, read once: the installed distribution's, else (a source tree that is not installed)
``pyproject.toml``'s, else ``0+unknown``. Recordings store it (``run.mcap``'s ``versions`` metadata)."""

from __future__ import annotations

import functools
import sys
from importlib import metadata
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib


@functools.cache
def package_version() -> str:
    """``sawyer-trace``'s version string."""
    try:
        return metadata.version("sawyer-trace")
    except metadata.PackageNotFoundError:
        pass
    pyproject = Path(__file__).resolve().parent.parent / "pyproject.toml"
    try:
        project = tomllib.loads(pyproject.read_text(encoding="utf-8")).get("project", {})
    except (OSError, ValueError):
        return "0+unknown"
    return str(project.get("version", "0+unknown")) if project.get("name") == "sawyer-trace" else "0+unknown"
