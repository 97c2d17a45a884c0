"""Benchmark: the exact trajectory's timing against toppra's time-optimal one and against the spline timing.

For each scene (default: coins, text, svg-logo, draw-coins) the scene is planned as a run plans it, with
``trajectory.kind = "exact"`` and no jerk bound. Then, piece by piece, on the same joint path q(s) (the plan's
cubic Hermite pieces), the same grid (the plan's path samples) and the same limits (each joint's velocity,
acceleration and torque limit at the plan's 98 % aim, MuJoCo's inverse dynamics of the same model without
damping, and the tool-speed cap as a velocity limit on an extra path coordinate equal to s, whose derivative is
1), ``toppra`` 0.6 (``TOPPRA``, seidel solver, the interpolation discretization for accelerations and torques,
as the plan uses) is timed beside this package's solver (:func:`sawyer_trace.trajectory.topp.solve` with its
constraint rows):

* duration: the plan's solver / toppra's (target ≤ 1.02);
* planning time per 1,000 path samples, both including the inverse dynamics along the path: ours / toppra's
  (target ≤ 1);
* the plan against the spline timing of the same scene (``trajectory.kind = "quintic"``, the previous default):
  whole, trace and travel durations (expected: shorter on travel, equal on trace);
* ``--jerk J``: the cost of a jerk bound of J rad/s³ (the duration with it / without).

    python scripts/bench_trajectory.py [--scenes coins text svg-logo draw-coins] [--jerk 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint
from toppra.interpolator import AbstractGeometricPath

from sawyer_trace.pathtypes import trace_segments
from sawyer_trace.pipeline import plan_scenario
from sawyer_trace.scenario import load_scenario
from sawyer_trace.trajectory import ExactTrajectory, Limits, torque_limits
from sawyer_trace.trajectory.exact import LIMIT_MARGIN, TorqueModel, constraint_rows, speed_bounds
from sawyer_trace.trajectory.topp import interval_times, solve

BIG = 1e6


class HermiteForToppra(AbstractGeometricPath):
    """The plan's q(s) (arm joints) with s itself appended as a last coordinate (for the tool-speed cap)."""

    def __init__(self, path, arm):
        self.path, self.arm = path, arm

    @property
    def dof(self):
        return len(self.arm) + 1

    @property
    def path_interval(self):
        return np.array([self.path.s[0], self.path.s[-1]])

    @property
    def waypoints(self):
        return self.path.s, self.path.knots()[:, self.arm]

    def __call__(self, ss, order=0):
        ss = np.atleast_1d(np.asarray(ss, dtype=float))
        p = self.path
        i = np.clip(np.searchsorted(p.s, ss, side="right") - 1, 0, len(p.h) - 1)
        x = (ss - p.s[i])[:, None]
        c0, c1, c2, c3 = (c[i][:, self.arm] for c in (p.c0, p.c1, p.c2, p.c3))
        if order == 0:
            out = np.hstack([c0 + x * (c1 + x * (c2 + x * c3)), ss[:, None]])
        elif order == 1:
            out = np.hstack([c1 + x * (2 * c2 + 3 * x * c3), np.ones((len(ss), 1))])
        else:
            out = np.hstack([2 * c2 + 6 * x * c3, np.zeros((len(ss), 1))])
        return out


def toppra_piece(piece, limits: Limits, torque: TorqueModel, arm, template):
    """toppra's optimal x = ṡ² on the piece's grid, and the seconds it took (constraints and solve)."""
    path = piece.path
    knot_cap = np.minimum(np.r_[piece.samples.cap, np.inf], np.r_[np.inf, piece.samples.cap])
    vmax = limits.velocity[arm] * LIMIT_MARGIN
    amax = limits.acceleration[arm] * LIMIT_MARGIN
    tmax = limits.torque[arm] * LIMIT_MARGIN
    start = time.perf_counter()
    s = path.s

    def vlim(at):
        k = min(int(np.searchsorted(s, at - 1e-12)), len(s) - 1)
        cap = knot_cap[k]
        return np.vstack([np.c_[-vmax, vmax], [[-cap, cap]]])

    model, data = torque.model, torque.data

    def inverse_dynamics(q, qd, qdd):
        import mujoco  # noqa: PLC0415 (a script)
        q, qd, qdd = np.atleast_2d(q), np.atleast_2d(qd), np.atleast_2d(qdd)
        out = np.zeros((len(q), len(arm) + 1))
        for k in range(len(q)):
            data.qpos[:] = template
            data.qpos[arm] = q[k, :-1]
            data.qvel[:] = 0.0
            data.qvel[arm] = qd[k, :-1]
            data.qacc[:] = 0.0
            data.qacc[arm] = qdd[k, :-1]
            mujoco.mj_inverse(model, data)
            out[k, :-1] = data.qfrc_inverse[arm]
        return out if len(out) > 1 else out[0]

    interp = toppra.constraint.DiscretizationType.Interpolation
    constraints = [
        toppra.constraint.JointVelocityConstraintVarying(vlim),
        toppra.constraint.JointAccelerationConstraint(np.vstack([np.c_[-amax, amax], [[-BIG, BIG]]]),
                                                      discretization_scheme=interp),
    ]
    finite = np.isfinite(tmax)
    if finite.all():
        constraints.append(toppra.constraint.JointTorqueConstraint(
            inverse_dynamics, np.vstack([np.c_[-tmax, tmax], [[-BIG, BIG]]]), np.zeros(len(arm) + 1),
            discretization_scheme=interp))
    algorithm = toppra.algorithm.TOPPRA(constraints, HermiteForToppra(path, arm), gridpoints=s,
                                        solver_wrapper="seidel")
    _, sd, _ = algorithm.compute_parameterization(0, 0)
    return np.asarray(sd) ** 2, time.perf_counter() - start


def ours_piece(piece, limits: Limits, torque: TorqueModel, arm):
    start = time.perf_counter()
    a, b, lo, hi = constraint_rows(piece.path, limits, torque, arm)
    x_max = speed_bounds(piece.path, piece.samples.cap, limits, arm)
    x_max[0] = x_max[-1] = 0.0
    x, _ = solve(piece.path.h, a, b, lo, hi, x_max)
    return x, time.perf_counter() - start


def split(plan):
    """(whole, trace, travel) durations (s) of a plan, by its waypoint times."""
    index = plan.waypoint_index
    traced = trace_segments(np.asarray(plan.task_path.kind)[index], np.asarray(plan.task_path.segment)[index])
    dt = np.diff(plan.trajectory.waypoint_times)
    return plan.trajectory.duration, float(dt[traced].sum()), float(dt[~traced].sum())


def bench(name: str, jerk: float) -> None:
    loaded = load_scenario(name, ["trajectory.kind=exact", "trajectory.jerk_limit=0"])
    start = time.perf_counter()
    run = plan_scenario(loaded.scenario, source=loaded.source, progress=False)
    plan_wall = time.perf_counter() - start
    plan = run.plan
    traj = plan.trajectory
    assert isinstance(traj, ExactTrajectory)
    robot = run.plan_robot
    cfg = loaded.scenario.trajectory
    limits = Limits(velocity=plan.velocity_limits, acceleration=plan.acceleration_limits,
                    torque=torque_limits(robot, cfg.torque_fraction), trace_speed=cfg.trace_speed,
                    travel_speed=cfg.travel_speed)
    torque = TorqueModel(robot.model)
    from sawyer_trace.ik import PathIK  # noqa: PLC0415 (a script)
    arm = PathIK(robot, loaded.scenario.ik).problem.arm
    template = np.asarray(traj.waypoint_q[0])
    ours_t = theirs_t = 0.0
    ours_d = theirs_d = 0.0
    samples = 0
    for piece in traj.timed_pieces:
        x, dt = ours_piece(piece, limits, torque, arm)
        xt, dtt = toppra_piece(piece, limits, torque, arm, template)
        ours_t += dt
        theirs_t += dtt
        ours_d += interval_times(piece.path.h, x).sum()
        theirs_d += interval_times(piece.path.h, np.maximum(xt, 0.0)).sum()
        samples += len(piece.path.s)
    spline = plan_scenario(load_scenario(name, ["trajectory.kind=quintic"]).scenario, progress=False).plan
    whole, trace, travel = split(plan)
    s_whole, s_trace, s_travel = split(spline)
    print(f"{name}: {samples} path samples in {len(traj.timed_pieces)} pieces; plan {plan_wall:.2f} s wall")
    print(f"  duration: ours {ours_d:.3f} s, toppra {theirs_d:.3f} s: ratio {ours_d / theirs_d:.4f} (target <= 1.02)")
    print(f"  solve time per 1000 samples: ours {1e3 * ours_t / samples * 1e3:.1f} ms, toppra "
          f"{1e3 * theirs_t / samples * 1e3:.1f} ms: ratio {ours_t / theirs_t:.3f} (target <= 1)")
    print(f"  against the spline timing (quintic): whole {whole:.2f} / {s_whole:.2f} s = {whole / s_whole:.3f}; "
          f"trace {trace:.2f} / {s_trace:.2f} s = {trace / s_trace:.3f}; travel {travel:.2f} / {s_travel:.2f} s = "
          f"{travel / s_travel:.3f}")
    if jerk > 0:
        jerked = plan_scenario(load_scenario(name, ["trajectory.kind=exact", f"trajectory.jerk_limit={jerk}"]).scenario,
                               progress=False).plan
        print(f"  jerk bound {jerk:g} rad/s^3: duration {jerked.trajectory.duration:.2f} s = "
              f"{jerked.trajectory.duration / whole:.3f} x without")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", default=["coins", "text", "svg-logo", "draw-coins"])
    parser.add_argument("--jerk", type=float, default=0.0)
    args = parser.parse_args()
    for name in args.scenes:
        bench(name, args.jerk)


if __name__ == "__main__":
    main()
