"""What a path solve hands on: the joint solutions of the reachable waypoints and the report over all of them.

A waypoint is *reachable* when its iterations converged (both residuals within tolerance) and the solution is
collision-free. The report's path figures (branch flips, joint steps, limit distance, smallest singular value)
are over the reachable waypoints; :mod:`sawyer_trace.ik.report` computes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sawyer_trace.errors import UserError


@dataclass(frozen=True)
class IKReport:
    """What the solver found, per waypoint (arrays of length N, the input order) and for the path.

    ``position_error`` m, ``orientation_error`` rad, ``iterations`` QP steps taken;
    ``reachable`` = converged and collision-free. Path figures are over the
    reachable waypoints: ``branch_flips`` are the waypoint indices whose
    solution jumps from the previous reachable one by more than ``flip_threshold``
    rad in some joint beyond what the pose change asks for (see
    :func:`~sawyer_trace.ik.report.unexplained_joint_steps`); ``max_joint_step`` is the largest raw joint
    step and ``max_unexplained_step`` the largest unexplained one (rad);
    ``min_limit_distance`` rad (joint, waypoint);
    ``min_singular_value`` of the 6×7 world-frame site Jacobian of the arm
    (rows m/rad and rad/rad) and where it occurs.
    """

    position: np.ndarray
    converged: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    iterations: np.ndarray
    collision: tuple[str, ...]
    flip_threshold: float
    branch_flips: np.ndarray
    max_joint_step: float
    max_unexplained_step: float
    min_limit_distance: float
    min_limit_joint: str
    min_limit_index: int
    min_singular_value: float
    min_singular_index: int

    @property
    def reachable(self) -> np.ndarray:
        return self.converged & np.array([not c for c in self.collision], dtype=bool)

    @property
    def unreachable_indices(self) -> np.ndarray:
        return np.nonzero(~self.reachable)[0]

    def describe_waypoint(self, index: int) -> str:
        """``#i (x, y, z) m: residual … mm / …°`` plus the contact if in collision."""
        x, y, z = self.position[index]
        text = (f"#{index} ({x:.4f}, {y:.4f}, {z:.4f}) m: residual {self.position_error[index] * 1e3:.3f} mm / "
                f"{math.degrees(self.orientation_error[index]):.3f} deg")
        if not self.converged[index]:
            text += f", not converged in {self.iterations[index]} iterations"
        if self.collision[index]:
            text += f", in collision ({self.collision[index]})"
        return text

    def summary(self) -> str:
        """A few lines for the terminal."""
        n = len(self.converged)
        ok = self.reachable
        lines = [f"IK: {int(ok.sum())}/{n} waypoints reachable"
                 + (f" ({n - int(ok.sum())} left out)" if not ok.all() else "")]
        if ok.any():
            lines.append(f"  residual max {self.position_error[ok].max() * 1e3:.4f} mm, "
                         f"{math.degrees(self.orientation_error[ok].max()):.4f} deg; iterations median "
                         f"{np.median(self.iterations[ok]):.0f}, max {self.iterations[ok].max()}")
            lines.append(f"  branch flips (> {self.flip_threshold:g} rad): {len(self.branch_flips)}"
                         + (f" at {', '.join(map(str, self.branch_flips[:10]))}" if len(self.branch_flips) else "")
                         + f"; largest joint step {self.max_joint_step:.4f} rad, "
                         f"{self.max_unexplained_step:.4f} rad beyond the pose change")
            lines.append(f"  closest to a joint limit: {self.min_limit_distance:.3f} rad "
                         f"({self.min_limit_joint} at waypoint {self.min_limit_index}); "
                         f"smallest Jacobian singular value {self.min_singular_value:.4f} "
                         f"(waypoint {self.min_singular_index})")
        return "\n".join(lines)


@dataclass(frozen=True)
class IKResult:
    """Joint solutions (qpos order, rad) of the reachable waypoints and the report over all of them.

    ``q`` (M, nq); ``index`` (M,) the input index of each row; ``report`` covers all N inputs.
    """

    q: np.ndarray
    index: np.ndarray
    report: IKReport


class UnreachableWaypoints(UserError):
    """Some waypoints could not be reached; ``indices`` lists them (input order)."""

    def __init__(self, report: IKReport, *, file: str | None = None, field: str | None = None, limit: int = 10):
        self.indices = report.unreachable_indices
        shown = [report.describe_waypoint(int(i)) for i in self.indices[:limit]]
        more = f"; and {len(self.indices) - limit} more" if len(self.indices) > limit else ""
        super().__init__(f"{len(self.indices)} of {len(report.converged)} waypoints unreachable: "
                         + "; ".join(shown) + more
                         + ' (set ik.on_unreachable = "skip" to leave them out)', file=file, field=field)
