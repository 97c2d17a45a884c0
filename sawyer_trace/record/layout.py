"""The Foxglove / Lichtblick layout of a run: ``layout.json`` beside ``run.mcap``, made from the topics the
recording has (:func:`run_layout`), and the generic one shipped as ``assets/foxglove/sawyer-trace-layout.json``.

What it shows:

* a 3-D panel looking at the drawing area from in front of and above it (the tray, the pen and the arm
  reaching over it, not the upper arm from behind): ``/robot``, the ghost ``/reference/robot``, ``/scene``,
  ``/trace``, the waypoint on ``/target/pose`` and, with a pen, ``/ink``; the camera's optical frame hidden
  (its TF line would cross the view from the world origin);
* the camera's video (an Image panel tied to its ``/camera/NAME/calibration``) and the source picture;
* plots: the tracking error, the joints' positions and torques, with a pen the contact force and its setpoint.

Every panel has its title where the viewers read it: ``foxglovePanelTitle`` (Foxglove) and
``lichtblickPanelTitle`` (Lichtblick); a ``title`` key is read by neither.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sawyer_trace.atomic import atomic_open

#: File name of the run's layout in the run folder.
LAYOUT_NAME = "layout.json"

#: The 3-D view: degrees from straight down, and the azimuth (Foxglove's ``thetaOffset``: the camera sits at
#: -sin(theta), -cos(theta) of its distance, seen from above): -70 puts it in front of the robot (+x), a
#: little to its right.
VIEW_PHI = 50.0
VIEW_THETA = -70.0


def _titled(config: dict[str, Any], title: str) -> dict[str, Any]:
    return {**config, "foxglovePanelTitle": title, "lichtblickPanelTitle": title}


def _plot(title: str, series: Sequence[tuple[str, str]]) -> dict[str, Any]:
    return _titled({
        "paths": [{"value": value, "enabled": True, "timestampMethod": "receiveTime", "label": label}
                  for value, label in series],
        "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True, "legendDisplay": "floating",
        "showPlotValuesInLegend": False, "isSynced": True, "xAxisVal": "timestamp", "sidebarDimension": 240,
    }, title)


def _image(title: str, topic: str, calibration: str | None = None) -> dict[str, Any]:
    mode: dict[str, Any] = {"imageTopic": topic}
    if calibration is not None:
        mode["calibrationTopic"] = calibration
    return _titled({
        "cameraState": {"distance": 20, "perspective": True, "phi": 60, "target": [0, 0, 0],
                        "targetOffset": [0, 0, 0], "targetOrientation": [0, 0, 0, 1], "thetaOffset": 45,
                        "fovy": 45, "near": 0.5, "far": 5000},
        "followMode": "follow-pose", "scene": {"transforms": {"enablePreloading": True}}, "transforms": {},
        "topics": {}, "layers": {}, "publish": {}, "imageMode": mode,
    }, title)


def _scene(topics: set[str], target: Sequence[float], extent: float, hidden_frames: Sequence[str]) -> dict[str, Any]:
    shown = {"/robot": {"visible": True}, "/reference/robot": {"visible": True}, "/scene": {"visible": True},
             "/trace": {"visible": True}, "/ink": {"visible": True},
             "/trace/so_far": {"visible": True}, "/ink/so_far": {"visible": True},
             "/target/pose": {"visible": True, "type": "axis", "axisScale": 0.04},
             "/ee/pose": {"visible": False, "type": "axis", "axisScale": 0.04},
             "/robot_description": {"visible": False}}
    shown |= {t: {"visible": False} for t in sorted(topics) if t.startswith("/camera/")}
    distance = round(max(1.0, 3.0 * extent), 3)
    return _titled({
        "cameraState": {"perspective": True, "distance": distance, "phi": VIEW_PHI, "thetaOffset": VIEW_THETA,
                        "targetOffset": [round(float(c), 4) for c in target], "target": [0, 0, 0],
                        "targetOrientation": [0, 0, 0, 1], "fovy": 45, "near": 0.01, "far": 5000},
        "followMode": "follow-none", "followTf": "world",
        # no transform preloading here: while Lichtblick preloads, each batch loaded resets its transform tree to
        # the transforms preloaded so far, /tf and /reference/tf each at its own pace, so after a seek the arm and
        # the ghost stand where they were early in the run (and apart) until the whole file is read (checked in
        # Lichtblick 1.28.1, issue 24). Without it, a seek shows the last /tf and /reference/tf before the new
        # time at once; every entity here is frame-locked or in the world, so nothing needs older transforms.
        "scene": {"enableStats": False,
                  "transforms": {"enablePreloading": False, "showLabel": False, "axisScale": 0.05, "lineWidth": 1}},
        "transforms": {f"frame:{frame}": {"visible": False} for frame in hidden_frames},
        "topics": {t: v for t, v in shown.items() if t in topics},
        "layers": {"grid": {"layerId": "foxglove.Grid", "visible": True, "frameId": "world", "size": 4,
                            "divisions": 40, "lineWidth": 1, "color": "#248eff40", "position": [0, 0, -0.92],
                            "rotation": [0, 0, 0], "order": 1}},
        "publish": {"type": "point", "poseTopic": "/move_base_simple/goal", "pointTopic": "/clicked_point",
                    "poseEstimateTopic": "/initialpose", "poseEstimateXDeviation": 0.5,
                    "poseEstimateYDeviation": 0.5, "poseEstimateThetaDeviation": 0.26179939},
        "imageMode": {},
    }, "Robot, path and drawing (3D)")


def _split(direction: str, first: Any, second: Any, percent: float) -> Any:
    if first is None or second is None:
        return first if second is None else second
    return {"direction": direction, "first": first, "second": second, "splitPercentage": percent}


def run_layout(topics: Sequence[str], *, joint_names: Sequence[str], target: Sequence[float] = (0.6, 0.0, 0.1),
               extent: float = 0.3, hidden_frames: Sequence[str] = ()) -> dict[str, Any]:
    """The layout for a recording with ``topics``: only panels whose topics are there (a pen adds ``/ink`` to
    the 3-D panel and the contact-force plot; a camera its video), the 3-D view aimed at ``target`` (m, world:
    the middle of the drawing) from far enough to see ``extent`` (m, the drawing's size) and the arm;
    ``hidden_frames``: TF frames whose axes and parent line the 3-D panel does not draw."""
    have = set(topics)
    panels: dict[str, Any] = {"3D!sawyer": _scene(have, target, extent, hidden_frames)}
    camera = next((t for t in sorted(have) if t.startswith("/camera/") and not t.endswith("/calibration")), None)
    if camera is not None:
        calibration = f"{camera}/calibration"
        panels["Image!camera"] = _image(f"Camera {camera.rsplit('/', 1)[-1]} (video)", camera,
                                        calibration if calibration in have else None)
    if "/source/image" in have:
        panels["Image!source"] = _image("Source picture and the boundaries traced", "/source/image")
    panels["Plot!tracking"] = _plot("Tracking error (m)", [("/tracking.error_norm", "|error|"),
                                                           ("/tracking.error.x", "x"), ("/tracking.error.y", "y"),
                                                           ("/tracking.error.z", "z")])
    if "/contact/force" in have:
        panels["Plot!force"] = _plot("Pen force (N)", [("/contact/force.force", "force"),
                                                        ("/contact/force.setpoint", "setpoint")])
    for key, title, field in (("Plot!joints", "Joint positions (rad)", "position"),
                              ("Plot!torques", "Joint torques (N\u00b7m)", "effort")):
        panels[key] = _plot(title, [(f'/joint_states.joints[:]{{name=="{name}"}}.{field}', name)
                                    for name in joint_names])
    images = _split("row", "Image!camera" if "Image!camera" in panels else None,
                    "Image!source" if "Image!source" in panels else None, 60)
    errors = _split("row", "Plot!tracking", "Plot!force" if "Plot!force" in panels else None, 50)
    plots = _split("column", errors, _split("row", "Plot!joints", "Plot!torques", 50), 45)
    return {"configById": panels, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1},
            "layout": _split("row", "3D!sawyer", _split("column", images, plots, 38), 55)}


def layout_topics(layout: dict[str, Any]) -> set[str]:
    """Every topic a layout names: the 3-D panels' topics, the images' (and calibrations'), the plots'."""
    out: set[str] = set()
    for panel in layout["configById"].values():
        out |= set(panel.get("topics", {}))
        mode = panel.get("imageMode", {})
        out |= {mode[k] for k in ("imageTopic", "calibrationTopic") if k in mode}
        out |= {series["value"].split(".")[0] for series in panel.get("paths", [])}
    return out


def drawing_view(points: np.ndarray) -> tuple[list[float], float]:
    """Where the 3-D view looks for a drawing whose points are ``points`` ``(N, 3)`` (m): the middle of their
    bounding box and its largest side (at least 5 cm)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if not len(points):
        return [0.6, 0.0, 0.1], 0.3
    lo, hi = points.min(axis=0), points.max(axis=0)
    extent = float(max(0.05, (hi - lo)[:2].max()))
    return [float(c) for c in (lo + hi) / 2], extent if math.isfinite(extent) else 0.3


def write_layout(path: str | Path, layout: dict[str, Any]) -> Path:
    """``layout`` as indented JSON (sorted panel order as built; same layout, same bytes), atomically."""
    path = Path(path)
    with atomic_open(path, "w", encoding="utf-8") as handle:
        handle.write(json.dumps(layout, indent=2) + "\n")
    return path
