"""What every recorder shares: the file names inside a run folder, the :class:`Recorder` protocol, and where
the Foxglove layout is."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

from sawyer_trace.resources import asset_path
from sawyer_trace.sim import SimContext, SimEvent, SimOutcome, StateChunk

#: File names inside the run folder.
MCAP_NAME = "run.mcap"
VIDEO_NAME = "video.mp4"
PLOTS_DIR = "plots"


class Recorder(Protocol):
    """What :func:`make_recorders` returns: a :class:`~sawyer_trace.sim.SimSubscriber` that writes files,
    and ``close(summary)``, which finishes them (``summary`` None: the run failed or was interrupted) and
    returns the files written (none when the run never started)."""

    def on_start(self, context: SimContext) -> None: ...

    def on_chunk(self, chunk: StateChunk) -> None: ...

    def on_event(self, event: SimEvent) -> None: ...

    def on_finish(self, outcome: SimOutcome) -> None: ...

    def close(self, summary: dict[str, Any] | None) -> list[Path]: ...


def layout_path() -> Path:
    """The Foxglove layout shipped with the package (3D scene, camera, plots)."""
    return asset_path("foxglove", "sawyer-trace-layout.json")


def open_hint(mcap_path: str | Path) -> str:
    """How to look at a recording: one line for the ``run`` command to print (the run's own ``layout.json``
    beside the file, else the shipped layout)."""
    mcap_path = Path(mcap_path)
    layout = mcap_path.with_name("layout.json")
    return (f"view: Foxglove or Lichtblick, Open local file {mcap_path}, then Import layout "
            f"{layout if layout.exists() else layout_path()}")


__all__ = ["Recorder", "layout_path", "open_hint", "MCAP_NAME", "VIDEO_NAME", "PLOTS_DIR"]
