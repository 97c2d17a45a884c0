"""The recorders a run's ``[output]`` section enables: :func:`make_recorders`.

Kept apart from the package's ``__init__`` (which imports nothing): the video's render workers are spawned
processes that import :mod:`sawyer_trace.record.video`, and so the ``record`` package, and need none of the
other recorders (foxglove-sdk, matplotlib).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from sawyer_trace.cores import Parallelism
from sawyer_trace.errors import UserError
from sawyer_trace.record.base import MCAP_NAME, PLOTS_DIR, VIDEO_NAME, Recorder
from sawyer_trace.record.ink import INK_NAME, InkRecorder
from sawyer_trace.record.live import LiveServer
from sawyer_trace.record.mcap import McapRecorder
from sawyer_trace.record.plots import PlotRecorder
from sawyer_trace.record.video.gl import probe_gl
from sawyer_trace.record.video.recorder import LIVE_LAG_FRAMES, VideoRecorder
from sawyer_trace.scenario import Scenario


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
    out_dir = Path(out_dir)
    output = scenario.output
    recorders: list[Recorder] = []
    video = None
    if output.video:
        try:
            probe_gl()
        except UserError as error:
            print(f"sawyer-trace: warning: no {VIDEO_NAME}: {error} (set output.video=false to silence this)",
                  file=sys.stderr)
        else:
            lag = LIVE_LAG_FRAMES if live is not None else None  # a live view gets frames within a second
            video = VideoRecorder(out_dir / VIDEO_NAME, output, progress=progress, workers=parallel.video_workers,
                                  lag=lag)
            recorders.append(video)
    if output.mcap:
        recorded = output if video is not None else dataclasses.replace(output, video=False)  # no camera channels
        mcap = McapRecorder(out_dir / MCAP_NAME, recorded, scenario, live=live, may_fork=parallel.pipeline)
        if video is not None:
            video.add_listener(mcap.log_video_frame)
        recorders.append(mcap)
    elif live is not None:
        raise UserError("--live serves the recording's channels: it needs output.mcap = true", field="output.mcap")
    if scenario.tool.kind == "pen":  # the drawing: ink.png
        recorders.append(InkRecorder(out_dir / INK_NAME, scenario))
    if output.plots:
        recorders.append(PlotRecorder(out_dir / PLOTS_DIR, scenario))
    return recorders
