"""The ``[output]`` section of a scenario: what a run records beside summary.json (run.mcap, video.mp4, plots/).

The fields' ``Optional[...]`` stay ``typing.Optional`` (see :mod:`sawyer_trace.scenario.schema`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Optional

from sawyer_trace.scenario.fields import option


@dataclass(frozen=True)
class OutputConfig:
    """What a run records beside summary.json: run.mcap (Foxglove), video.mp4 and plots/."""

    mcap: bool = option(True, "Write run.mcap: the whole run in Foxglove schemas, for Foxglove or Lichtblick.")
    tf_rate: float = option(50.0, "Rate of /tf (link transforms of the arm) in run.mcap (Hz, simulation time; the "
                                  "viewer warns above 60 Hz).",
                            min=0, exclusive_min=True, max=1000)
    state_rate: float = option(50.0, "Rate of /joint_states, /ee/pose, /target/pose and /tracking in run.mcap (Hz).",
                               min=0, exclusive_min=True, max=1000)
    trace_rate: float = option(5.0, "Rate of /trace, the end-effector path as increments (the points since the last "
                                    "message, one line strip each) and of /ink (Hz).",
                               min=0, exclusive_min=True, max=100)
    snapshot_period: float = option(5.0, "Every this many seconds (simulated) /trace/so_far and /ink/so_far carry the "
                                          "whole path and ink so far, one message each: a viewer that seeks shows "
                                          "only the last message of each topic before the new time, so after a seek "
                                          "the increments of /trace and /ink alone would show one piece (s; 0: off).",
                                    min=0)
    trace_spacing: float = option(0.001,
                                  "Distance between kept points of the end-effector path in /trace and the video "
                                  "trail (m).",
                                  min=0, exclusive_min=True)
    video: bool = option(True, "Render video.mp4 (H.264, yuv420p) offscreen; also on /camera/<camera> in run.mcap.")
    camera: Literal["front", "side", "top", "wrist"] = option("front", "The scene camera the video is rendered from.")
    width: int = option(640, "Video width (pixels, even).", min=16, max=1920)
    height: int = option(480, "Video height (pixels, even).", min=16, max=1080)
    fps: float = option(30.0, "Video frame rate (frames per second of simulation time).", min=1, max=240)
    crf: int = option(23, "H.264 constant rate factor: lower is better quality and larger files (0-51).", min=0, max=51)
    shadows: bool = option(False, "Render shadows (slow on a software renderer).")
    multisamples: int = option(0, "Multisample anti-aliasing samples per pixel (0 = off, fast on a software renderer).",
                               min=0, max=16)
    reflections: bool = option(False, "Render the floor's reflection of the robot (draws the scene twice: about 2x the "
                               "render time on a software renderer).")
    ghost: bool = option(False,
                         "Draw the arm at the reference configuration (the plan's q_ref) translucent in the video "
                                "too; run.mcap always carries it as /reference/robot.")
    plots: bool = option(True,
                         "Write PNG plots into plots/: X-Y or surface plot of the path, tracking error, joint torques.")
    reference_rate: Optional[float] = option(
        None, "Rate of /reference/tf, the link transforms of the reference ghost, in run.mcap (Hz); default: tf_rate, "
              "so that the ghost and the arm are drawn at the same instants (the viewer holds each transform until "
              "the next one: at another rate the ghost is drawn up to 1 / rate away in time from the arm, an offset "
              "of the tool speed times that).",
        min=0, exclusive_min=True, max=1000)

    def __post_init__(self) -> None:
        if self.width % 2 or self.height % 2:
            raise ValueError(f"width {self.width} and height {self.height} must be even (H.264 yuv420p)")
