"""Joint waypoints → a timed joint trajectory q(t), q̇(t), q̈(t) within the joint limits.

* :mod:`~sawyer_trace.trajectory.spline`: splines through (or near) the waypoints, timed by the task-space
  length and stretched into the velocity and acceleration limits (``trajectory.kind`` = quintic, cubic, bspline);
* the exact path, time-optimal along it (``trajectory.kind = "exact"``, the default):
  :mod:`~sawyer_trace.trajectory.geometry` (the tool's path, its corners blended, sampled densely),
  :mod:`~sawyer_trace.trajectory.topp` (time-optimal timing by reachability analysis),
  :mod:`~sawyer_trace.trajectory.jerk` (the jerk bound), :mod:`~sawyer_trace.trajectory.path` (q(s) and
  q(s(t))), :mod:`~sawyer_trace.trajectory.exact` (the IK along the path and the whole).
"""

from sawyer_trace.trajectory.exact import Limits, exact_trajectory, reference_kinks, torque_limits
from sawyer_trace.trajectory.path import ExactTrajectory, PlanFigures
from sawyer_trace.trajectory.spline import (
    INTERPOLATING_KINDS,
    KINDS,
    LIMIT_MARGIN,
    MIN_SEGMENT_TIME,
    JointTrajectory,
    TrajectorySample,
    fit_trajectory,
    rest_points,
    segment_durations,
    time_path,
)

__all__ = ["INTERPOLATING_KINDS", "KINDS", "LIMIT_MARGIN", "MIN_SEGMENT_TIME", "ExactTrajectory", "JointTrajectory",
           "Limits", "PlanFigures", "TrajectorySample", "exact_trajectory", "fit_trajectory", "rest_points",
           "reference_kinks", "segment_durations", "time_path", "torque_limits"]
