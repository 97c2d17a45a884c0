"""Shared test fixtures: where the reference data in ../shared lives, and helpers to run the CLI."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SAWYER_TRACE_SHARED", REPO.parent / "shared"))
OFFICIAL_DESCRIPTION = SHARED / "sawyer_description"
OFFICIAL_URDF = OFFICIAL_DESCRIPTION / "urdf" / "sawyer.urdf"


@pytest.fixture(scope="session")
def official_description() -> Path:
    """Rethink's sawyer_description in ../shared; tests that need it skip where it is absent."""
    if not OFFICIAL_URDF.is_file():
        pytest.skip(f"reference data not found: {OFFICIAL_URDF} (set SAWYER_TRACE_SHARED to the shared/ folder)")
    return OFFICIAL_DESCRIPTION


@pytest.fixture(scope="session")
def gl():
    """Offscreen OpenGL for the video tests; they skip, with the reason, where there is none."""
    from sawyer_trace.errors import UserError
    from sawyer_trace.record.video.gl import probe_gl

    try:
        probe_gl()
    except UserError as error:
        pytest.skip(f"no offscreen OpenGL here: {error}")


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``sawyer-trace ARGS`` in a subprocess, the way a user does, and capture its output.

    The installed console script is used when it is there (so the subprocess imports the same installed
    package as the tests); otherwise ``python -m sawyer_trace.cli`` from the repository.
    """
    script = Path(sys.executable).with_name("sawyer-trace")
    command = [str(script)] if script.is_file() else [sys.executable, "-m", "sawyer_trace.cli"]
    return subprocess.run([*command, *args], cwd=cwd or REPO, capture_output=True, text=True, timeout=timeout)


def tool_down_quat(yaw: float = 0.0) -> np.ndarray:
    """Quaternion (w, x, y, z) of a tool pointing straight down: Rz(yaw)·Ry(π)."""
    return np.array([0.0, -math.sin(yaw / 2), math.cos(yaw / 2), 0.0])


class Collect:
    """A subscriber that keeps every chunk and event."""

    def __init__(self):
        self.chunks, self.events = [], []

    def on_start(self, context):
        self.context = context

    def on_chunk(self, chunk):
        self.chunks.append(chunk)

    def on_event(self, event):
        self.events.append(event)

    def on_finish(self, outcome):
        self.outcome = outcome

    def stack(self, name):
        return np.concatenate([getattr(c, name) for c in self.chunks])
