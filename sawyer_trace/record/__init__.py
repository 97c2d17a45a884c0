"""Recordings of a run, as simulation subscribers: ``run.mcap`` (Foxglove), ``video.mp4``, ``ink.png``, ``plots/``.

:func:`make_recorders` builds the ones the scenario's ``[output]`` section
enables (and ``ink.png`` with the pen), each a :class:`Recorder`; the runner
hands them every chunk of the run and then calls ``close(summary)`` on each, in
list order (the video first, so its last frames reach the MCAP before that file
is finished). ``close`` returns the files written; it also runs when the run
failed (``summary`` is then None) or was interrupted, and leaves complete files
or none.

:func:`sawyer_trace.record.reader.load_recording` reads a ``run.mcap`` back
into numpy arrays.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from sawyer_trace.cores import Parallelism
from sawyer_trace.errors import UserError
from sawyer_trace.resources import asset_path
from sawyer_trace.scenario import Scenario
from sawyer_trace.sim import SimContext, SimEvent, SimOutcome, StateChunk

if TYPE_CHECKING:  # for the annotation only: foxglove-sdk stays out of the render workers (make_recorders)
    from sawyer_trace.record.live import LiveServer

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


def make_recorders(scenario: Scenario, out_dir: str | Path, *, parallel: Parallelism = Parallelism(),
                   progress: bool = True, live: LiveServer | None = None) -> list[Recorder]:
    """The recorders ``scenario.output`` enables, writing into ``out_dir``.

    Everything the recorders need about the robot arrives with the run's
    :class:`~sawyer_trace.sim.SimContext`. ``parallel``: how the recording may use the cores (the MCAP
    recorder in a process of its own where one is spare, ``parallel.pipeline``; the video's render workers,
    ``parallel.video_workers``); the files do not depend on it. ``progress`` shows the video's
    progress bar on stderr. When video is on but no offscreen OpenGL context
    can be created here, the run goes on without ``video.mp4`` and one line on
    stderr says why and how to get it. ``live``: a
    :class:`~sawyer_trace.record.live.LiveServer` the MCAP recorder mirrors every message to
    (it needs ``output.mcap``).
    """
    # The recorders are imported here, each where it is needed, not at the top: the video's render workers are
    # spawned processes that import sawyer_trace.record.video, and so this package; importing the recorders
    # with it would load the planning stack, foxglove-sdk and matplotlib into every worker (measured: 0.6 CPU-s
    # and 70 MB a worker's imports become 3.4 CPU-s and 310 MB), and a run without plots need not load matplotlib.
    out_dir = Path(out_dir)
    output = scenario.output
    recorders: list[Recorder] = []
    video = None
    if output.video:
        from sawyer_trace.record.video import VideoRecorder, probe_gl

        try:
            probe_gl()
        except UserError as error:
            print(f"sawyer-trace: warning: no {VIDEO_NAME}: {error} (set output.video=false to silence this)",
                  file=sys.stderr)
        else:
            video = VideoRecorder(out_dir / VIDEO_NAME, output, progress=progress, workers=parallel.video_workers)
            recorders.append(video)
    if output.mcap:
        from sawyer_trace.record.mcap import McapRecorder

        recorded = output if video is not None else dataclasses.replace(output, video=False)  # no camera channels
        mcap = McapRecorder(out_dir / MCAP_NAME, recorded, scenario, live=live, may_fork=parallel.pipeline)
        if video is not None:
            video.add_listener(mcap.log_video_frame)
        recorders.append(mcap)
    elif live is not None:
        raise UserError("--live serves the recording's channels: it needs output.mcap = true", field="output.mcap")
    if scenario.tool.kind == "pen":  # the drawing: ink.png
        from sawyer_trace.record.ink import INK_NAME, InkRecorder

        recorders.append(InkRecorder(out_dir / INK_NAME, scenario))
    if output.plots:
        from sawyer_trace.record.plots import PlotRecorder

        recorders.append(PlotRecorder(out_dir / PLOTS_DIR, scenario))
    return recorders


def layout_path() -> Path:
    """The Foxglove layout shipped with the package (3D scene, camera, plots)."""
    return asset_path("foxglove", "sawyer-trace-layout.json")


def open_hint(mcap_path: str | Path) -> str:
    """How to look at a recording: a few lines for the ``run`` command to print."""
    return (f"open {mcap_path} in Foxglove (app.foxglove.dev or the desktop app; Lichtblick works too): "
            f"Open local file, then Layouts > Import from file > {layout_path()}; "
            f"`sawyer-trace inspect {mcap_path}` lists its channels")


__all__ = ["Recorder", "make_recorders", "layout_path", "open_hint", "MCAP_NAME", "VIDEO_NAME", "PLOTS_DIR"]
