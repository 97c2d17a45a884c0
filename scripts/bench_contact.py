"""Benchmark: closed-loop steps per second with the pen drawing, against bare mj_step on the same model in contact.

For a drawing scenario (default: draw-circle), the plan and the plant (robot, pen, board or membrane patch,
control actuators and sensors) are built once. Then, interleaved over several trials:

* closed loop: ``sawyer_trace.sim.simulate`` with the metrics subscriber (controller, contact feed-forward,
  contact sensors, ink and contact metrics on; recorders off), plus the final metrics summary;
* bare: a Python loop of ``mujoco.mj_step`` on the same plant model for the same number of steps, with the
  pen pressed on the surface (the state the closed loop had in the middle of its drawing, its controls held,
  the membrane's patch where it was), so every bare step pays for the contact too.

Printed: the median steps/s of each, their ratio (target >= 0.7), also with the end-of-run summary (the ink
judged against the shape) counted, the share of the closed loop's steps in contact, the contacts of the bare
loop's last step, and the real-time factor of the closed loop.

    python scripts/bench_contact.py [SCENARIO] [--trials 5] [--set KEY=VALUE ...]

With ``--prepare FACES`` (issue 25) it times instead the preparation of a part: a torus mesh of about FACES
faces (non-convex) split into convex pieces by coacd (``surface.collision = "convex"``) into an empty cache
folder, then the same again (read back by the mesh's content hash), and MuJoCo compiling the part's octree
SDF (``surface.collision = "sdf"``) at ``surface.sdf_depth``:

    python scripts/bench_contact.py --prepare 50000
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import mujoco
import numpy as np

from sawyer_trace.metrics import RunMetrics
from sawyer_trace.plan import trace_steps
from sawyer_trace.runner import prepare_run
from sawyer_trace.scenario import load_scenario
from sawyer_trace.sim import Simulation, simulate


class _Middle:
    """Keeps the whole configuration and the reference of the middle trace step (a subscriber)."""

    def __init__(self, plan, middle_time: float):
        self.plan = plan
        self.middle_time = middle_time
        self.row = None
        self.in_contact = 0
        self.steps = 0

    def on_start(self, context): ...

    def on_event(self, event): ...

    def on_finish(self, outcome): ...

    def on_chunk(self, chunk):
        self.steps += len(chunk)
        self.in_contact += int(np.count_nonzero(chunk.contact_force > 0))
        if self.row is None and chunk.time[-1] >= self.middle_time:
            k = int(np.searchsorted(chunk.time, self.middle_time))
            self.row = (float(chunk.time[k]), chunk.full_qpos[k].copy())


def prepare(faces: int, overrides: list[str]) -> int:
    """Time the preparation of a FACES-face torus: coacd cold, coacd from the cache, the octree SDF build."""
    import tempfile
    from pathlib import Path

    import trimesh

    from sawyer_trace.surface.parts import convex_pieces, load_part

    minor = max(8, int(round(np.sqrt(faces / 2 / 2.5))))
    major = max(8, int(round(faces / 2 / minor)))
    mesh = trimesh.creation.torus(major_radius=0.06, minor_radius=0.02, major_sections=major, minor_sections=minor)
    with tempfile.TemporaryDirectory() as folder:
        file = Path(folder) / "torus.stl"
        mesh.export(file)
        cache = Path(folder) / "cache"
        config = load_scenario("draw-sphere", ["surface.kind=mesh", f"surface.mesh={file}",
                                              "surface.collision=convex", f"surface.cache_dir={cache}",
                                              f"surface.max_faces={len(mesh.faces) + 1}", *overrides]).scenario.surface
        start = time.perf_counter()
        part = load_part(config)
        loaded = time.perf_counter() - start
        start = time.perf_counter()
        pieces, cached = convex_pieces(config, part)
        cold = time.perf_counter() - start
        assert not cached
        start = time.perf_counter()
        again, cached = convex_pieces(config, part)
        warm = time.perf_counter() - start
        assert cached and len(again) == len(pieces)
        spec = mujoco.MjSpec()
        body = spec.worldbody
        asset = spec.add_mesh(name="part")
        asset.uservert = part.vertices.ravel().tolist()
        asset.userface = part.faces.ravel().tolist()
        asset.needsdf = True
        asset.octree_maxdepth = config.sdf_depth
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_SDF, meshname="part")
        start = time.perf_counter()
        spec.compile()
        sdf = time.perf_counter() - start
    print(f"torus of {len(mesh.faces)} faces: read and checked in {loaded:.2f} s")
    print(f"coacd (threshold {config.convex_threshold}) {cold:8.1f} s -> {len(pieces)} convex pieces")
    print(f"from the cache    {warm:8.3f} s  (by content hash; {cold / warm:.0f}x faster)")
    print(f"MuJoCo octree SDF {sdf:8.1f} s  (depth {config.sdf_depth}, not cached: MuJoCo builds it at compile)")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="draw-circle")
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--prepare", type=int, default=0, metavar="FACES")
    args = parser.parse_args()
    if args.prepare:
        return prepare(args.prepare, args.overrides)
    loaded = load_scenario(args.scenario, args.overrides)
    scenario = loaded.scenario
    if scenario.tool.kind != "pen":
        print(f"{args.scenario}: tool.kind is {scenario.tool.kind!r}; this benchmark needs the pen", file=sys.stderr)
        return 2
    setup = prepare_run(loaded)
    robot, plan, plant, context = setup.robot, setup.plan, setup.plant, setup.context
    wp = plan.waypoints()
    trace_times = wp.time[wp.kind == 2]
    middle = _Middle(plan, float(np.median(trace_times)))

    def closed_loop(extra=()) -> tuple[float, float, int, float]:
        metrics = RunMetrics(joint_names=robot.joint_names, effort_limits=robot.effort_limits)
        start = time.perf_counter()
        outcome = simulate(plant, plan, scenario.control, scenario.sim, context, [metrics, *extra])
        loop_wall = time.perf_counter() - start
        metrics.summary(0.0)  # with the pen: force statistics, and the ink judged against the shape
        wall = time.perf_counter() - start
        assert outcome.ok, outcome.reason
        return outcome.steps / loop_wall, outcome.steps / wall, outcome.steps, outcome.time / wall

    closed_loop([middle])  # once to find the pressed state in the middle of the drawing
    t_mid, qpos_mid = middle.row
    loop = Simulation(plant, wp, scenario.control, scenario.sim, plan.velocity_limits, plan.acceleration_limits,
                      ee_site=robot.ee_site)
    step = round(t_mid / plant.timestep)

    def reference(t):
        sample = plan.trajectory.evaluate(t)
        return sample.q, sample.qd, sample.qdd

    held = loop.prepare(reference, step, 1, np.zeros(1, dtype=int))

    def bare(steps: int) -> tuple[float, int]:
        model = plant.model
        data = mujoco.MjData(model)
        data.qpos[:] = qpos_mid
        data.ctrl[:] = held.controls[0, :model.nu]
        if plant.patch_pose is not None:
            data.mocap_pos[0] = held.controls[0, model.nu:model.nu + 3]
            data.mocap_quat[0] = held.controls[0, model.nu + 3:model.nu + 7]
        for _ in range(200):  # settle onto the surface from rest
            mujoco.mj_step(model, data)
        start = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(model, data)
        return steps / (time.perf_counter() - start), int(data.ncon)

    loop_rates, summary_rates, bare_rates, rtf = [], [], [], []
    contacts = 0
    for _ in range(args.trials):
        rate, with_summary, steps, factor = closed_loop()
        loop_rates.append(rate)
        summary_rates.append(with_summary)
        rtf.append(factor)
        rate, contacts = bare(steps)
        bare_rates.append(rate)
    loop_rate, bare_rate = statistics.median(loop_rates), statistics.median(bare_rates)
    summary_rate = statistics.median(summary_rates)
    on_trace = trace_steps(plan, wp.index[np.minimum(np.searchsorted(wp.time, t_mid, side="right"),
                                                     len(wp.time) - 1)][None])
    print(f"scenario {scenario.name}: {steps} steps, {middle.in_contact / middle.steps:.0%} of them with the pen "
          f"touching; bare loop held at t = {t_mid:.3f} s (a trace step: {bool(on_trace[0])}), "
          f"{contacts} contact(s) on its last step")
    print(f"closed loop  {loop_rate:10.0f} steps/s  (simulate: control, contact feed-forward, sensors, metrics)")
    print(f"  + summary  {summary_rate:10.0f} steps/s  (and the end-of-run ink judgement; real-time factor "
          f"{statistics.median(rtf):.1f})")
    print(f"bare mj_step {bare_rate:10.0f} steps/s")
    print(f"ratio        {loop_rate / bare_rate:10.2f}  (target >= 0.7); with the summary "
          f"{summary_rate / bare_rate:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
