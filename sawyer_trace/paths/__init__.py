"""Shape sources -> strokes -> task-space waypoints, in world metres. No robot, no IK.

:func:`build_strokes` runs the source, :func:`compose_strokes` orders and composes them into a
:class:`~sawyer_trace.pathtypes.TaskPath` (:func:`build_task_path` both, for orders in task space); the modules:

* :mod:`~sawyer_trace.paths.build`: the dispatch on ``source.kind``, :class:`ShapeStrokes`, the size checks;
* :mod:`~sawyer_trace.paths.image`: object boundaries in an image (OpenCV), sub-pixel;
* :mod:`~sawyer_trace.paths.mapping`: pixel -> world, tool orientation;
* :mod:`~sawyer_trace.paths.membrane`: MATLAB's L-shaped membrane surface and its path;
* :mod:`~sawyer_trace.paths.parametric`: circle, rectangle, spiral;
* :mod:`~sawyer_trace.paths.csvfile`: waypoint CSV files;
* :mod:`~sawyer_trace.paths.svg`, :mod:`~sawyer_trace.paths.text`: SVG drawings, Hershey text;
* :mod:`~sawyer_trace.paths.resample`: arc-length resampling and orientation;
* :mod:`~sawyer_trace.paths.order`: stroke orders in task space (input, nearest);
* :mod:`~sawyer_trace.paths.compose`: approach, hover points.

The order by joint-space time is the planning layer's (:mod:`sawyer_trace.stroke_order`); the whole path of a
scenario, whatever its order, comes from :func:`sawyer_trace.pipeline.plan_task_path`.
"""

from sawyer_trace.paths.build import (
    ShapeStrokes,
    build_strokes,
    build_task_path,
    compose_strokes,
    summary,
    task_space_order,
)
from sawyer_trace.paths.order import StrokeOrder

__all__ = ["ShapeStrokes", "StrokeOrder", "build_strokes", "build_task_path", "compose_strokes", "summary",
           "task_space_order"]
