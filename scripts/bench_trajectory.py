"""Benchmark: the exact trajectory's timing against toppra's time-optimal one and against the spline timing.

For each scene (default: coins, text, svg-logo, draw-coins) the scene is planned as a run plans it, with
``trajectory.kind = "exact"`` and no jerk bound. Then, piece by piece, on the same joint path q(s) (the plan's
C2 cubic spline), the same grid (the plan's path samples) and the same limits (each joint's velocity,
acceleration and torque limit at the plan's 98 % aim, MuJoCo's inverse dynamics of the same model without
damping, and the tool-speed cap as a velocity limit on an extra path coordinate equal to s, whose derivative is
1), ``toppra`` 0.6 (``TOPPRA``, seidel solver, the interpolation discretization for accelerations and torques,
as the plan uses) is timed beside this package's solver (:func:`sawyer_trace.trajectory.topp.solve` with its
constraint rows):

* duration: the plan's solver / toppra's (target ≤ 1.02), and / toppra's on the same grid with every interior
  knot split into two points either side of it (toppra's one evaluation per grid point mixes two pieces' q″ at a
  knot and slows it there; split, it sees each piece's own, and the two solvers agree);
* planning time per 1,000 path samples, both including the inverse dynamics along the path: ours / toppra's
  (target ≤ 1);
* the plan against the spline timing of the same scene (``trajectory.kind = "quintic"``, the previous default):
  whole, trace and travel durations (expected: shorter on travel, equal on trace);
* ``--jerk J``: the cost of a jerk bound of J rad/s³ (the duration with it / without), and the largest joint
  jerk of the plan sampled at 1 kHz with it and without (q̈ differenced, as a test does from ``plan.npz``);
* the pen-up travel pieces (no trace interval, at rest at both ends) of the default plan (its jerk bound) against
  a jerk-limited joint-space move between the same two configurations (``ruckig``, time-synchronised, the plan's
  joint velocity and acceleration limits at the 98 % aim and the scenario's ``jerk_limit``), with the tool's
  least clearance above the drawing plane along the move (FK every 2 ms; planar scenes), the time the plan
  would save by taking every move that keeps at least the hover clearance, and the tool's top speed on them
  (``travel_speed`` does not bind a joint-space move). Also each move from its first hover point to its last
  (the lift and the descent kept on the path, each then from and to rest: a lower bound of that variant's time).
* the cost of the check between grid points (:mod:`sawyer_trace.trajectory.sampled`) per 1,000 samples, which
  the plan pays once per piece and round on top of the solve timed above.

    python scripts/bench_trajectory.py [--scenes coins text svg-logo draw-coins] [--jerk 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import ruckig
import toppra
import toppra.algorithm
import toppra.constraint
from toppra.interpolator import AbstractGeometricPath

from sawyer_trace.kinematics import site_poses
from sawyer_trace.paths.mapping import plane_normal
from sawyer_trace.pathtypes import Kind, trace_segments
from sawyer_trace.pipeline import plan_scenario
from sawyer_trace.scenario import load_scenario
from sawyer_trace.trajectory import ExactTrajectory, Limits, torque_limits
from sawyer_trace.trajectory.exact import LIMIT_MARGIN, TorqueModel, constraint_rows, knot_table, speed_bounds
from sawyer_trace.trajectory.sampled import sampled_ratios
from sawyer_trace.trajectory.topp import interval_times, solve

BIG = 1e6


class PathForToppra(AbstractGeometricPath):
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


#: With ``split``, each interior knot of the path is two grid points this far (in s, m) either side of it.
SPLIT = 1e-9


def toppra_piece(piece, limits: Limits, torque: TorqueModel, arm, template, split: bool = False):
    """toppra's optimal x = ṡ² on the piece's grid, the grid, and the seconds it took (constraints and solve).

    toppra evaluates the path once per grid point. Where q″ jumps (a knot of a C1 path, as the plan's was before
    it became a C2 spline), its interpolation discretization then checks the end of interval i with interval
    i+1's q″ and interval i's s̈, an acceleration the path never has, and it slows down there for nothing.
    ``split`` gives it each interior knot as two points :data:`SPLIT` either side, so every interval sees its own
    one-sided derivatives, as this package's solver does."""
    path = piece.path
    cap_of = np.asarray(piece.samples.cap, dtype=float)
    knot_cap = np.minimum(np.r_[cap_of, np.inf], np.r_[np.inf, cap_of])
    vmax = limits.velocity[arm] * LIMIT_MARGIN
    amax = limits.acceleration[arm] * LIMIT_MARGIN
    tmax = limits.torque[arm] * LIMIT_MARGIN
    start = time.perf_counter()
    s = path.s
    grid = np.sort(np.r_[s[[0, -1]], s[1:-1] - SPLIT, s[1:-1] + SPLIT]) if split else s

    def vlim(at):
        k = min(int(np.searchsorted(s, at - 1e-12)), len(s) - 1)
        if abs(at - s[k]) <= 1e-12:
            cap = knot_cap[k]
        else:  # inside an interval (a split knot's side): that interval's cap
            cap = cap_of[min(max(int(np.searchsorted(s, at, side="right")) - 1, 0), len(cap_of) - 1)]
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
    algorithm = toppra.algorithm.TOPPRA(constraints, PathForToppra(path, arm), gridpoints=grid,
                                        solver_wrapper="seidel")
    _, sd, _ = algorithm.compute_parameterization(0, 0)
    return np.asarray(sd) ** 2, grid, time.perf_counter() - start


def ours_piece(piece, limits: Limits, torque: TorqueModel, arm):
    start = time.perf_counter()
    a, b, lo, hi = constraint_rows(piece.path, limits, torque, arm)
    x_max = speed_bounds(piece.path, piece.samples.cap, limits, arm)
    x_max[0] = x_max[-1] = 0.0
    x, _ = solve(piece.path.h, a, b, lo, hi, x_max)
    return x, time.perf_counter() - start


def ruckig_move(q0, q1, vmax, amax, jmax, step=0.002):
    """A time-synchronised jerk-limited rest-to-rest move q0 -> q1: its duration and its samples every ``step``."""
    n = len(q0)
    otg, inp, out = ruckig.Ruckig(n), ruckig.InputParameter(n), ruckig.Trajectory(n)
    inp.current_position, inp.target_position = list(q0), list(q1)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(vmax), list(amax), [jmax] * n
    otg.calculate(inp, out)
    times = np.r_[np.arange(0.0, out.duration, step), out.duration]
    return out.duration, np.array([out.at_time(t)[0] for t in times]), times


def travel_moves(name: str) -> None:
    """The default plan's pen-up travel pieces against ruckig joint-space moves (see the module)."""
    loaded = load_scenario(name, [])
    scenario = loaded.scenario
    run = plan_scenario(scenario, source=loaded.source, progress=False)
    plan, robot = run.plan, run.plan_robot
    traj = plan.trajectory
    assert isinstance(traj, ExactTrajectory)
    from sawyer_trace.ik import PathIK  # noqa: PLC0415 (a script)
    arm = PathIK(robot, scenario.ik).problem.arm
    vmax = plan.velocity_limits[arm] * LIMIT_MARGIN
    amax = plan.acceleration_limits[arm] * LIMIT_MARGIN
    jmax = scenario.trajectory.jerk_limit or 1e4
    kind = np.asarray(plan.task_path.kind)[plan.waypoint_index]
    wpos = np.asarray(plan.task_path.position)[plan.waypoint_index]
    normal = plane_normal(scenario.mapping)
    floor = float((wpos[kind == Kind.TRACE] @ normal).min())
    planar = float((wpos[kind == Kind.TRACE] @ normal).max()) - floor < 1e-4
    hover = scenario.mapping.hover_height
    traced = trace_segments(kind, np.asarray(plan.task_path.segment)[plan.waypoint_index])
    times = traj.waypoint_times
    path_t = ruck_t = saved = 0.0
    moves = taken = 0
    worst_clear, top_speed = np.inf, 0.0
    hop_path = hop_best = hop_dip = hop_speed = 0.0
    stops = list(traj.stops)
    for a, b in zip(stops[:-1], stops[1:]):
        if traced[a:b].any():
            continue  # a piece with trace segments
        t_path = float(times[b] - times[a])
        q0, q1 = traj.waypoint_q[a][arm], traj.waypoint_q[b][arm]
        t_r, qs, ts = ruckig_move(q0, q1, vmax, amax, jmax)
        full = np.repeat(np.asarray(traj.waypoint_q[a])[None], len(qs), axis=0)
        full[:, arm] = qs
        pos, _ = site_poses(robot.model, full, robot.ee_site)
        clear = float((pos @ normal).min()) - floor
        speed = float((np.linalg.norm(np.diff(pos, axis=0), axis=1) / np.diff(ts)).max()) if len(ts) > 1 else 0.0
        moves += 1
        path_t += t_path
        ruck_t += t_r
        worst_clear = min(worst_clear, clear)
        if planar and clear >= hover * (1 - 1e-3) and t_r < t_path:
            taken += 1
            saved += t_path - t_r
            top_speed = max(top_speed, speed)
        # from the first hover point to the last: lift and descent on the path (rest to rest, here at best the
        # path's own time on them), the move between by ruckig
        inner = [k for k in range(a + 1, b) if kind[k] == Kind.TRAVEL]
        if len(inner) >= 2:
            h0, h1 = inner[0], inner[-1]
            t_hop, hq, hts = ruckig_move(traj.waypoint_q[h0][arm], traj.waypoint_q[h1][arm], vmax, amax, jmax)
            full = np.repeat(np.asarray(traj.waypoint_q[h0])[None], len(hq), axis=0)
            full[:, arm] = hq
            pos, _ = site_poses(robot.model, full, robot.ee_site)
            ends = min(float(wpos[h0] @ normal), float(wpos[h1] @ normal))
            hop_dip = max(hop_dip, ends - float((pos @ normal).min()))
            if len(hts) > 1:
                hop_speed = max(hop_speed, float((np.linalg.norm(np.diff(pos, axis=0), axis=1) / np.diff(hts)).max()))
            hop_path += t_path
            hop_best += float(times[h0] - times[a]) + t_hop + float(times[b] - times[h1])
    if moves == 0:
        print(f"  {name}: no pen-up travel pieces")
        return
    fast = f", tool up to {top_speed:.3f} m/s (travel_speed {scenario.trajectory.travel_speed})" if taken else ""
    print(f"  {name}: {moves} travel pieces: path {path_t:.2f} s, ruckig joint-space {ruck_t:.2f} s (ratio "
          f"{ruck_t / path_t:.3f}); least clearance along the ruckig moves {worst_clear * 1e3:.2f} mm "
          f"(hover {hover * 1e3:.0f} mm{'' if planar else '; the surface is not a plane: not taken'}); taken "
          f"{taken}, saving {saved:.2f} s of {traj.duration:.2f} s{fast}")
    if hop_path > 0:
        print(f"    hover to hover by ruckig, lift and descent at the path's times: {hop_best:.2f} s against "
              f"{hop_path:.2f} s (ratio {hop_best / hop_path:.3f}, a lower bound); the moves dip up to "
              f"{hop_dip * 1e3:.2f} mm below the lower hover point, tool up to {hop_speed:.3f} m/s")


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
    ours_t = theirs_t = check_t = 0.0
    ours_d = theirs_d = split_d = 0.0
    samples = 0
    for piece in traj.timed_pieces:
        x, dt = ours_piece(piece, limits, torque, arm)
        start = time.perf_counter()
        sampled_ratios(piece.path, knot_table(piece.path, x), limits, arm, None, None, piece.samples.cap)
        check_t += time.perf_counter() - start
        xt, _, dtt = toppra_piece(piece, limits, torque, arm, template)
        xs, grid, _ = toppra_piece(piece, limits, torque, arm, template, split=True)
        ours_t += dt
        theirs_t += dtt
        ours_d += interval_times(piece.path.h, x).sum()
        theirs_d += interval_times(piece.path.h, np.maximum(xt, 0.0)).sum()
        split_d += interval_times(np.diff(grid), np.maximum(xs, 0.0)).sum()
        samples += len(piece.path.s)
    spline = plan_scenario(load_scenario(name, ["trajectory.kind=quintic"]).scenario, progress=False).plan
    whole, trace, travel = split(plan)
    s_whole, s_trace, s_travel = split(spline)
    print(f"{name}: {samples} path samples in {len(traj.timed_pieces)} pieces; plan {plan_wall:.2f} s wall")
    print(f"  duration: ours {ours_d:.3f} s, toppra {theirs_d:.3f} s: ratio {ours_d / theirs_d:.4f} (target <= 1.02); "
          f"the plan itself (held within the limits between grid points too) {traj.duration:.3f} s: "
          f"{traj.duration / theirs_d:.4f}")
    print(f"  toppra on the grid with its knots split (one-sided q'' at each, see toppra_piece) {split_d:.3f} s: "
          f"ours / that {ours_d / split_d:.4f}")
    print(f"  solve time per 1000 samples: ours {1e3 * ours_t / samples * 1e3:.1f} ms, toppra "
          f"{1e3 * theirs_t / samples * 1e3:.1f} ms: ratio {ours_t / theirs_t:.3f} (target <= 1); the check between "
          f"grid points {1e3 * check_t / samples * 1e3:.1f} ms per 1000 samples and round")
    print(f"  against the spline timing (quintic): whole {whole:.2f} / {s_whole:.2f} s = {whole / s_whole:.3f}; "
          f"trace {trace:.2f} / {s_trace:.2f} s = {trace / s_trace:.3f}; travel {travel:.2f} / {s_travel:.2f} s = "
          f"{travel / s_travel:.3f}")
    if jerk > 0:
        jerked = plan_scenario(load_scenario(name, ["trajectory.kind=exact", f"trajectory.jerk_limit={jerk}"]).scenario,
                               progress=False).plan
        def largest_jerk(plan) -> float:  # the plan sampled at 1 kHz (as plan.npz), q̈ differenced, arm joints
            sampled = plan.sample(1000.0)
            return float((np.abs(np.diff(sampled.qdd[:, arm], axis=0)) / np.diff(sampled.t)[:, None]).max())

        print(f"  jerk bound {jerk:g} rad/s^3: duration {jerked.trajectory.duration:.2f} s = "
              f"{jerked.trajectory.duration / whole:.3f} x without; the sampled plan's largest joint jerk "
              f"{largest_jerk(jerked):.0f} rad/s^3 (without the bound {largest_jerk(plan):.0f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", default=["coins", "text", "svg-logo", "draw-coins"])
    parser.add_argument("--jerk", type=float, default=0.0)
    args = parser.parse_args()
    for name in args.scenes:
        bench(name, args.jerk)
    print("pen-up travel: the default plan's pieces against ruckig joint-space moves")
    for name in args.scenes:
        travel_moves(name)


if __name__ == "__main__":
    main()
