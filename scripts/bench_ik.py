"""Benchmark: converged IK waypoints per second, against baselines in the same run.

Paths: the demo coins path (1,197 poses, tool down) and a 2,000-point circle (r 0.1 m, tool down). Every
solver starts from the neutral pose and warm-starts each waypoint from the previous solution, to the default
tolerance (0.01 mm, 0.01 deg); a waypoint counts as converged when MuJoCo's ``mj_kinematics`` at the
returned configuration puts the site within that tolerance (checked after the timing, the same for all):

* compiled: ``PathIK.solve_path(compiled=True)`` (the sequential solver's loop compiled with numba; needs the
  ``fast`` extra), including the collision check and the path report;
* batched: ``sawyer_trace.ik.PathIK.solve_path(batched=True)`` (the vectorised passes; mink's tasks and limits),
  including the collision check and the path report;
* sequential: ``PathIK.solve_path(batched=False)`` (mink's QP assembled in place, daqp, waypoint by waypoint);
* DLS: a plain damped-least-squares Newton iteration, Δq = Jᵀ(JJᵀ + λ²I)⁻¹e with MuJoCo's site
  Jacobian and numpy, clipped to the joint range (no report, no collision check);
* RTB: Robotics Toolbox for Python's C++ ``ETS.ik_LM`` (Levenberg-Marquardt, Chan's damping, joint
  limits on, one search per waypoint, its tolerance set so that its solutions pass the same FK check), on
  an ETS of the arm built from the MuJoCo model (joints numbered 0-6); needs the ``bench`` extra;
* mink: ``mink.solve_ik`` called in the obvious way (same tasks, daqp), for reference (coins only).

Figures are medians over trials of (converged waypoints) / (wall time). Printed: compiled and batched / RTB
(target >= 3) and / DLS (target >= 1.5) per path. ``--stages`` prints instead where the batched solver's time
goes (CPU ms per solve, median of the trials: the sequential solves of the backbone and repairs, the batched
Newton passes with their FK and Jacobians, the contact screen and MuJoCo's collision checks, the report).

``--scenarios`` prints instead, for every embedded scenario as a run plans it, the compiled solver's CPU time
against the sequential one's and whether their solutions agree.

    python scripts/bench_ik.py [--trials 7] [--mink-trials 3] [--scenario coins] [--circle-points 2000]
                               [--clock cpu] [--stages | --scenarios]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time

import mink
import mujoco
import numpy as np

from sawyer_trace.ik import ORIENTATION_TOLERANCE, POSITION_TOLERANCE, ContactScreen, PathIK, compiled_available
from sawyer_trace.model import load_sawyer
from sawyer_trace.pipeline import plan_task_path
from sawyer_trace.rotations import frame_with_z
from sawyer_trace.scenario import load_scenario


def run_batched(robot, position, quat) -> np.ndarray:
    result = PathIK(robot).solve_path(position, quat, robot.neutral_q, batched=True)
    return _scatter(robot, len(position), result.index, result.q)


def run_compiled(robot, position, quat) -> np.ndarray:
    result = PathIK(robot).solve_path(position, quat, robot.neutral_q, compiled=True)
    return _scatter(robot, len(position), result.index, result.q)


def run_sequential(robot, position, quat) -> np.ndarray:
    result = PathIK(robot).solve_path(position, quat, robot.neutral_q, batched=False)
    return _scatter(robot, len(position), result.index, result.q)


def _scatter(robot, n, index, q) -> np.ndarray:
    out = np.full((n, robot.model.nq), np.nan)
    out[index] = q
    return out


def run_dls(robot, position, quat, damping: float = 1e-3, max_iterations: int = 100) -> np.ndarray:
    """Plain damped least squares on the world-frame site Jacobian; returns the configurations."""
    model = robot.model
    data = mujoco.MjData(model)
    site = model.site(robot.ee_site).id
    arm = np.array([robot.joint_names.index(n) for n in robot.arm_joint_names])
    lower, upper = robot.lower[arm], robot.upper[arm]
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    error = np.zeros(6)
    current, inverse, difference = np.empty(4), np.empty(4), np.empty(4)
    q = robot.neutral_q.copy()
    out = np.empty((len(position), model.nq))
    for i, (p, target) in enumerate(zip(position, quat)):
        mujoco.mju_negQuat(inverse, target)
        for iteration in range(max_iterations + 1):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            error[:3] = p - data.site_xpos[site]
            mujoco.mju_mat2Quat(current, data.site_xmat[site])
            mujoco.mju_mulQuat(difference, target, np.array([current[0], -current[1], -current[2], -current[3]]))
            mujoco.mju_quat2Vel(error[3:], difference, 1.0)  # world-frame rotation vector to the target
            if np.linalg.norm(error[:3]) <= POSITION_TOLERANCE and np.linalg.norm(error[3:]) <= ORIENTATION_TOLERANCE:
                break
            if iteration == max_iterations:
                break
            mujoco.mj_comPos(model, data)
            mujoco.mj_jacSite(model, data, jacp, jacr, site)
            jac = np.vstack([jacp[:, arm], jacr[:, arm]])
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping ** 2 * np.eye(6), error)
            q[arm] = np.clip(q[arm] + step, lower, upper)
        out[i] = q
    return out


def run_mink(robot, position, quat, max_iterations: int = 100) -> np.ndarray:
    """mink.solve_ik in a loop (same tasks and limit as ours); returns the configurations."""
    model = robot.model
    configuration = mink.Configuration(model, robot.neutral_q)
    frame = mink.FrameTask(robot.ee_site, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1e-3)
    posture = mink.PostureTask(model, cost=1e-3)
    limits = [mink.ConfigurationLimit(model, gain=0.95)]
    site = model.site(robot.ee_site).id
    current, difference = np.empty(4), np.empty(4)
    out = np.empty((len(position), model.nq))
    for i, (p, target) in enumerate(zip(position, quat)):
        frame.set_target(mink.SE3(wxyz_xyz=np.concatenate([target, p])))
        posture.set_target_from_configuration(configuration)
        for iteration in range(max_iterations + 1):
            data = configuration.data
            mujoco.mju_mat2Quat(current, data.site_xmat[site])
            mujoco.mju_mulQuat(difference, np.array([target[0], -target[1], -target[2], -target[3]]), current)
            angle = 2 * math.atan2(np.linalg.norm(difference[1:]), abs(difference[0]))
            if np.linalg.norm(data.site_xpos[site] - p) <= POSITION_TOLERANCE and angle <= ORIENTATION_TOLERANCE:
                break
            if iteration == max_iterations:
                break
            velocity = mink.solve_ik(configuration, [frame, posture], dt=1.0, solver="daqp", damping=1e-12,
                                     limits=limits)
            configuration.integrate_inplace(velocity, 1.0)
        out[i] = configuration.q
    return out


def rtb_arm(robot):
    """The arm as a Robotics Toolbox ETS, from the MuJoCo model: per body its constant offset and rotation,
    then its hinge folded onto z (joints numbered 0-6 in chain order, with their limits), then the site."""
    import roboticstoolbox as rtb

    model = robot.model
    site = model.site(robot.ee_site).id
    chain, b = [], model.site_bodyid[site]
    while b != 0:
        chain.append(int(b))
        b = model.body_parentid[b]
    elements, previous, columns = [], np.eye(3), []

    def constant(rotation, offset):
        transform = np.eye(4)
        transform[:3, :3], transform[:3, 3] = rotation, offset
        return rtb.ET.SE3(transform)

    for b in reversed(chain):
        rotation = previous.T @ _quat_matrix(model.body_quat[b])
        offset = previous.T @ model.body_pos[b]
        if model.body_jntnum[b] == 0:
            elements.append(constant(rotation @ previous, offset))
            continue
        j = model.body_jntadr[b]
        frame = frame_with_z(model.jnt_axis[j])
        elements.append(constant(rotation @ frame, offset))
        elements.append(rtb.ET.Rz(jindex=len(columns), qlim=[model.jnt_range[j][0], model.jnt_range[j][1]]))
        columns.append(int(model.jnt_qposadr[j]))
        previous = frame
    elements.append(constant(previous.T @ _quat_matrix(model.site_quat[site]), previous.T @ model.site_pos[site]))
    return rtb.ETS(elements), np.array(columns)


def _quat_matrix(quat) -> np.ndarray:
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


def run_rtb(robot, position, quat, ets_columns, tol: float = 5e-11) -> np.ndarray:
    """Robotics Toolbox's C++ ik_LM, warm-started from the previous solution; returns the configurations.

    Its stopping test is E = ½|e|² < tol with e = [position error (m), rotation error (rad)]: tol = ½(1e-5)²
    is the loosest that guarantees both of our tolerances (0.01 mm; 0.01 deg = 1.7e-4 rad)."""
    ets, columns = ets_columns
    out = np.tile(robot.neutral_q, (len(position), 1))
    q = robot.neutral_q[columns].copy()
    targets = np.zeros((len(position), 4, 4))
    targets[:, 3, 3] = 1.0
    for i, (p, w) in enumerate(zip(position, quat)):
        targets[i, :3, :3] = _quat_matrix(w)
        targets[i, :3, 3] = p
    for i in range(len(position)):
        solution = ets.ik_LM(targets[i], q0=q, ilimit=100, slimit=1, tol=tol, joint_limits=True)
        if solution.success:
            q = solution.q
        out[i, columns] = solution.q
    return out


def fk_converged(robot, position, quat, q: np.ndarray) -> int:
    """Waypoints whose configuration puts the site on its pose within the tolerance, by mj_kinematics."""
    model = robot.model
    data = mujoco.MjData(model)
    site = model.site(robot.ee_site).id
    count = 0
    for p, w, x in zip(position, quat, q):
        if not np.isfinite(x).all():
            continue
        data.qpos[:] = x
        mujoco.mj_kinematics(model, data)
        target = _quat_matrix(w)
        chord = np.linalg.norm(data.site_xmat[site].reshape(3, 3) - target) / (2 * math.sqrt(2))
        count += bool(np.linalg.norm(data.site_xpos[site] - p) <= POSITION_TOLERANCE
                      and 2 * math.asin(min(chord, 1.0)) <= ORIENTATION_TOLERANCE)
    return count


def scenario_agreement(trials: int) -> None:
    """For every embedded scenario, its own robot (the pen's tip where it has one), path and ``[ik]`` section as a
    run plans them: the compiled solver against the sequential one (CPU ms, best of ``trials``), and whether they
    agree: the same unreachable waypoints, branch flips and iterations, the largest joint difference."""
    from sawyer_trace.pipeline import load_scenario_robot, plan_task_path
    from sawyer_trace.plan import start_configuration
    from sawyer_trace.scenario import embedded_scenarios

    print(f"compiled against sequential on the embedded scenarios (CPU ms, best of {trials}):")
    for name in embedded_scenarios():
        scenario = load_scenario(name).scenario
        planned = plan_task_path(scenario, load_scenario_robot(scenario), source=name)
        robot, task_path = planned.plan_robot, planned.planned_path
        ik = PathIK(robot, scenario.ik)
        position, quat = np.asarray(task_path.position), np.asarray(task_path.quat)
        q_start = start_configuration(robot, scenario.ik)
        results, cpu = {}, {}
        for compiled in (False, True):
            for _ in range(trials):
                start = time.process_time()
                results[compiled] = ik.solve_path(position, quat, q_start, batched=False, compiled=compiled)
                cpu[compiled] = min(cpu.get(compiled, math.inf), time.process_time() - start)
        s, c = results[False], results[True]
        agree = (np.array_equal(s.report.unreachable_indices, c.report.unreachable_indices)
                 and np.array_equal(s.report.branch_flips, c.report.branch_flips)
                 and np.array_equal(s.report.iterations, c.report.iterations))
        apart = float(np.abs(s.q - c.q).max()) if np.array_equal(s.index, c.index) and len(s.q) else math.nan
        print(f"  {name:14s} {len(position):5d} waypoints: sequential {1e3 * cpu[False]:6.1f} ms, compiled "
              f"{1e3 * cpu[True]:5.1f} ms ({cpu[False] / cpu[True]:4.1f}x); same unreachable, flips and "
              f"iterations: {agree}; joints apart at most {apart:.1e} rad")


def stage_profile(robot, paths: dict, trials: int) -> None:
    """CPU ms per batched solve spent in each stage (wrapped methods; nested stages are also in their callers)."""
    from sawyer_trace.ik import batched

    ik = PathIK(robot)
    spent: dict[str, float] = {}
    calls: dict[str, int] = {}

    def wrap(owner, name: str, label: str) -> None:
        original = getattr(owner, name)

        def timed(*args, **kwargs):
            start = time.process_time()
            try:
                return original(*args, **kwargs)
            finally:
                spent[label] = spent.get(label, 0.0) + time.process_time() - start
                calls[label] = calls.get(label, 0) + 1

        setattr(owner, name, timed)

    stages = [(ik.waypoint, "solve", "sequential solves (backbone, repairs)"),
              (batched.BatchedQP, "newton", "batched Newton passes (with their FK)"),
              (ik.chain, "site", "  FK + Jacobians (HingeChain.site, all calls)"),
              (batched.BatchedQP, "step", "  QP steps (BatchedQP.step)"),
              (ContactScreen, "may_touch", "contact screen (numpy)"),
              (ik.collisions, "contacts", "MuJoCo collision checks"),
              (batched, "path_report", "report"),
              (batched, "_solve", "total")]
    for owner, name, label in stages:
        wrap(owner, name, label)
    for label, (position, quat) in paths.items():
        per_trial = []
        for trial in range(trials + 1):
            spent.clear()
            calls.clear()
            ik.solve_path(position, quat, robot.neutral_q, batched=True)
            if trial:  # the first one builds the contact screen
                per_trial.append((dict(spent), dict(calls)))
        print(f"{label}: {len(position)} waypoints, CPU ms per solve (median of {trials}), calls")
        for _, _, name in stages:
            values = [t.get(name, 0.0) for t, _ in per_trial]
            print(f"  {name:44s} {statistics.median(values) * 1e3:7.2f}  {per_trial[-1][1].get(name, 0)}")
        top = [name for _, _, name in stages if not name.startswith(" ") and name != "total"]
        rest = [t["total"] - sum(t.get(name, 0.0) for name in top) for t, _ in per_trial]
        print(f"  {'rest (targets, interpolation, report FK, ...)':44s} {statistics.median(rest) * 1e3:7.2f}")


def circle_path(points: int, radius: float = 0.1, centre=(0.65, 0.0, 0.25)) -> tuple[np.ndarray, np.ndarray]:
    """``points`` poses on a horizontal circle, tool pointing down (the last one closes the loop)."""
    angle = np.linspace(0.0, 2 * math.pi, points)
    position = np.asarray(centre) + radius * np.stack([np.cos(angle), np.sin(angle), 0 * angle], axis=1)
    return position, np.tile([0.0, 0.0, 1.0, 0.0], (points, 1))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=7)
    parser.add_argument("--mink-trials", type=int, default=3)
    parser.add_argument("--scenario", default="coins")
    parser.add_argument("--circle-points", type=int, default=2000)
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="time with the wall clock (default) or this process's CPU time (a loaded machine)")
    parser.add_argument("--stages", action="store_true", help="print the batched solver's time per stage")
    parser.add_argument("--scenarios", action="store_true",
                        help="print instead the compiled solver against the sequential one on every embedded scenario")
    args = parser.parse_args()
    if args.scenarios:
        scenario_agreement(args.trials)
        return 0
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    loaded = load_scenario(args.scenario)
    path = plan_task_path(loaded.scenario).task_path
    robot = load_sawyer()
    paths = {f"{args.scenario} path": (np.asarray(path.position), np.asarray(path.quat)),
             f"{args.circle_points}-point circle": circle_path(args.circle_points)}
    if args.stages:
        stage_profile(robot, paths, args.trials)
        return 0
    try:
        arm = rtb_arm(robot)
    except ImportError:
        arm = None
        print("roboticstoolbox-python not installed (pip install -e '.[bench]'): no RTB figures")
    runs = {"batched": run_batched, "sequential": run_sequential, "DLS": run_dls}
    if compiled_available():
        runs = {"compiled": run_compiled, **runs}
        start = time.perf_counter()
        run_compiled(robot, *(a[:80] for a in paths[f"{args.scenario} path"]))  # compiles or loads from the cache
        print(f"compiled solver: first call {time.perf_counter() - start:.2f} s (numba compiles the loop once per "
              f"machine, then loads it from its cache)")
    else:
        print("numba not installed (pip install -e '.[fast]'): no compiled figures")
    if arm is not None:
        runs["RTB ik_LM"] = lambda r, p, w: run_rtb(r, p, w, arm)
    runs["mink.solve_ik"] = run_mink
    run_batched(robot, paths[f"{args.scenario} path"][0][:80], paths[f"{args.scenario} path"][1][:80])  # warm up
    print(f"tolerance {POSITION_TOLERANCE * 1e3:g} mm / {math.degrees(ORIENTATION_TOLERANCE):g} deg, warm-started "
          f"from neutral; converged = on target by mj_kinematics; median of {args.trials} trials, "
          f"{args.clock} clock")
    for label, (position, quat) in paths.items():
        rates: dict[str, list[float]] = {}
        converged: dict[str, int] = {}
        for trial in range(args.trials):
            for name, run in runs.items():
                if name == "mink.solve_ik" and (trial >= args.mink_trials or "circle" in label):
                    continue
                start = clock()
                q = run(robot, position, quat)
                wall = clock() - start
                converged[name] = fk_converged(robot, position, quat, q)
                rates.setdefault(name, []).append(converged[name] / wall)
        med = {k: statistics.median(v) for k, v in rates.items()}
        print(f"{label}: {len(position)} waypoints")
        for name in med:
            print(f"  {name + ':':16s} {med[name]:9.0f} converged waypoints/s ({converged[name]}/{len(position)})")
        if "compiled" in med:
            print(f"  ratio compiled / sequential: {med['compiled'] / med['sequential']:.2f}")
            print(f"  ratio compiled / DLS:        {med['compiled'] / med['DLS']:.2f}  (target >= 1.5)")
            if "RTB ik_LM" in med:
                print(f"  ratio compiled / RTB ik_LM:  {med['compiled'] / med['RTB ik_LM']:.2f}  (target >= 3)")
        print(f"  ratio batched / sequential: {med['batched'] / med['sequential']:.2f}")
        print(f"  ratio batched / DLS:        {med['batched'] / med['DLS']:.2f}  (target >= 1.5)")
        if "RTB ik_LM" in med:
            print(f"  ratio batched / RTB ik_LM:  {med['batched'] / med['RTB ik_LM']:.2f}  (target >= 3)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
