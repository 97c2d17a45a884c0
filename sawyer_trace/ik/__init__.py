"""Inverse kinematics along a path of end-effector poses, with mink's formulation solved directly.

The package's modules, each one idea, bottom up (a module imports only those above it in this list):

* :mod:`~sawyer_trace.ik.result`: what a solve hands on (:class:`IKResult`, :class:`IKReport`,
  :class:`UnreachableWaypoints`);
* :mod:`~sawyer_trace.ik.problem`: the problem of one arm as numbers (:class:`IKProblem`; mink's QP, written
  out there) and the pose targets;
* :mod:`~sawyer_trace.ik.se3`: mink's SE(3) error and log Jacobian for many frames at once;
* :mod:`~sawyer_trace.ik.step`: one waypoint with MuJoCo's kinematics and daqp (:class:`WaypointIK`);
* :mod:`~sawyer_trace.ik.report`: the report's figures (branch flips, limits, singular values);
* :mod:`~sawyer_trace.ik.collision`: MuJoCo's collision test and the contact screen before it;
* :mod:`~sawyer_trace.ik.batched`: a path in vectorised passes;
* :mod:`~sawyer_trace.ik.kernels`, :mod:`~sawyer_trace.ik.report_kernels`: the numba kernels (numba is
  optional, imported in ``kernels`` only);
* :mod:`~sawyer_trace.ik.compiled`: a path with the compiled loop, and what the kernels are handed;
* :mod:`~sawyer_trace.ik.solver`: :class:`PathIK`, the sequential path and the choice between the three.

Quaternions are w, x, y, z (MuJoCo order).
"""

from sawyer_trace.ik.collision import CONTACT_TOLERANCE, ContactScreen
from sawyer_trace.ik.compiled import CompiledLoop
from sawyer_trace.ik.kernels import compiled_available, compiled_loaded, require_compiled
from sawyer_trace.ik.problem import ORIENTATION_TOLERANCE, POSITION_TOLERANCE, IKProblem, pose_targets
from sawyer_trace.ik.report import jacobian_figures, pose_steps, unexplained_joint_steps
from sawyer_trace.ik.result import IKReport, IKResult, UnreachableWaypoints
from sawyer_trace.ik.se3 import se3_rminus_jlog
from sawyer_trace.ik.solver import PathIK
from sawyer_trace.ik.step import WaypointIK

__all__ = ["CONTACT_TOLERANCE", "ORIENTATION_TOLERANCE", "POSITION_TOLERANCE", "CompiledLoop", "ContactScreen",
           "IKProblem", "IKReport", "IKResult", "PathIK", "UnreachableWaypoints", "WaypointIK", "compiled_available",
           "compiled_loaded", "jacobian_figures", "pose_steps", "pose_targets", "require_compiled",
           "se3_rminus_jlog", "unexplained_joint_steps"]
