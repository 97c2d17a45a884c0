"""Shape sources -> task-space waypoints.

``build_task_path(scenario, base_dir) -> TaskPath`` is the entry point; the modules:

* :mod:`~sawyer_trace.paths.image`: object boundaries in an image (OpenCV), sub-pixel;
* :mod:`~sawyer_trace.paths.mapping`: pixel -> world, tool orientation;
* :mod:`~sawyer_trace.paths.membrane`: MATLAB's L-shaped membrane surface and its path;
* :mod:`~sawyer_trace.paths.parametric`: circle, rectangle, spiral;
* :mod:`~sawyer_trace.paths.csvfile`: waypoint CSV files;
* :mod:`~sawyer_trace.paths.resample`: arc-length resampling and orientation;
* :mod:`~sawyer_trace.paths.compose`: order, approach, hover points;
* :mod:`~sawyer_trace.reference`: the traced shape, for fidelity metrics;
* :class:`TaskPath` and :class:`Kind` live in :mod:`sawyer_trace.pathtypes` (re-exported here).
"""

from sawyer_trace.paths.build import build_task_path, summary
from sawyer_trace.pathtypes import Kind, TaskPath
from sawyer_trace.reference import PolylineReference, SurfaceReference, symmetric_hausdorff

__all__ = ["build_task_path", "summary", "Kind", "TaskPath", "PolylineReference", "SurfaceReference",
           "symmetric_hausdorff"]
