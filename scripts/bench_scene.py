"""Benchmark: building and encoding the t = 0 ``/scene`` message, against the object-by-object way, in one run.

For each scenario (default: coins and membrane) the plant is prepared once (``prepare_run``); then,
interleaved over the trials, the ``foxglove.SceneUpdate`` that ``McapRecorder._record_start`` logs on
``/scene`` (the tracing surface, the desired path, the reference) is built

* as the recorder builds it now (``scene_update.scene_update``: the bytes written in numpy, see
  ``record/wire.py``), and
* as it was built before (``legacy``, re-implemented here: a foxglove-sdk ``Point3`` per vertex, a
  ``Color`` per vertex and per waypoint, then ``SceneUpdate.encode()``).

Both must give the same bytes (checked). Printed: the first call of each (cold), the median and the best
of the trials, and the ratios legacy / now. Then (``--runs``) the closed loop is run with the MCAP
recorder on the loop's thread, alternately building the message each way, and what building it cost
there is printed: wall and the thread's CPU time (``time.thread_time``), the MuJoCo rollout thread
running beside it, which is where a run pays it.

    python scripts/bench_scene.py [SCENARIO ...] [--trials 15] [--runs 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
from foxglove.messages import (
    Color,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    SceneEntity,
    SceneUpdate,
    TriangleListPrimitive,
)

from sawyer_trace.metrics import RunMetrics
from sawyer_trace.names import IMAGE_PLANE, SURFACE
from sawyer_trace.record import scene_update
from sawyer_trace.record.mcap import McapRecorder
from sawyer_trace.record.tf import WORLD_FRAME
from sawyer_trace.runner import prepare_run
from sawyer_trace.scenario import load_scenario
from sawyer_trace.sim import simulate

# ----------------------------------------------------------------------------- legacy (before issue 15's session 3)


def _points(array) -> list[Point3]:
    return [Point3(x=x, y=y, z=z) for x, y, z in np.asarray(array, dtype=float).tolist()]


def _legacy_grid_triangles(rows: int, cols: int) -> list[int]:
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (r * cols + c).ravel()
    b, d, e = a + 1, a + cols, a + cols + 1
    return np.column_stack([a, b, e, a, e, d]).ravel().tolist()


def _legacy_image_plane(model, g):
    data = scene_update.geom_texture(model, g)  # the texture read as before; the objects below are what is timed
    if data is None or data.shape[2] < 3:
        return None
    h, w = data.shape[:2]
    image = np.flipud(data[:, :, :3])
    scale = scene_update.SURFACE_GRID / max(h, w)
    rows, cols = max(2, int(round(h * scale))), max(2, int(round(w * scale)))
    sx, sy, thickness = model.geom_size[g]
    uu, vv = np.meshgrid(np.linspace(0.0, 1.0, cols), np.linspace(0.0, 1.0, rows))
    local = np.column_stack([(-sx + 2 * sx * uu).ravel(), (sy - 2 * sy * vv).ravel(),
                             np.full(uu.size, thickness + 2e-4)])
    pix = image[np.round(vv * (h - 1)).astype(int), np.round(uu * (w - 1)).astype(int)].reshape(-1, 3) / 255.0
    colours = [Color(r=r, g=gg, b=b, a=1.0) for r, gg, b in pix.tolist()]
    return TriangleListPrimitive(pose=scene_update.pose(model.geom_pos[g], model.geom_quat[g]), points=_points(local),
                                 colors=colours, indices=_legacy_grid_triangles(rows, cols))


def _legacy_height_field(model, g):
    hf = model.geom_dataid[g]
    nrow, ncol = int(model.hfield_nrow[hf]), int(model.hfield_ncol[hf])
    sx, sy, sz, _ = model.hfield_size[hf]
    data = model.hfield_data[model.hfield_adr[hf]:model.hfield_adr[hf] + nrow * ncol].reshape(nrow, ncol)
    xx, yy = np.meshgrid(np.linspace(-sx, sx, ncol), np.linspace(-sy, sy, nrow))
    local = np.column_stack([xx.ravel(), yy.ravel(), (data * sz).ravel()])
    base = scene_update.geom_rgba(model, g)
    shade = 0.55 + 0.45 * data.ravel()
    colours = [Color(r=base[0] * s, g=base[1] * s, b=base[2] * s, a=float(base[3])) for s in shade.tolist()]
    return TriangleListPrimitive(pose=scene_update.pose(model.geom_pos[g], model.geom_quat[g]), points=_points(local),
                                 colors=colours, indices=_legacy_grid_triangles(nrow, ncol))


def legacy_scene(model, task_path, ns: int = 0) -> bytes:
    """The /scene message as ``_record_start`` built it before: foxglove-sdk objects, then one encode."""
    stamp = scene_update.timestamp(ns)
    triangles = []
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, IMAGE_PLANE)
    if g >= 0 and (plane := _legacy_image_plane(model, g)) is not None:
        triangles.append(plane)
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, SURFACE)
    if g >= 0 and scene_update.geom_type(model, g) == scene_update.GEOM_HFIELD:
        triangles.append(_legacy_height_field(model, g))
    kinds = np.asarray(task_path.kind).tolist()
    path = LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=0.002, points=_points(task_path.position),
                         colors=[scene_update.color(scene_update.PATH_COLOURS.get(k, scene_update.PATH_COLOURS[0]))
                                 for k in kinds])
    entities = [SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id="path/desired", lines=[path])]
    reference = getattr(task_path, "reference", None)
    if getattr(reference, "boundaries", None):
        lines = [LinePrimitive(type=LinePrimitiveLineType.LineLoop if closed else LinePrimitiveLineType.LineStrip,
                               thickness=0.0015, points=_points(b),
                               color=scene_update.color(scene_update.REFERENCE_COLOUR))
                 for b, closed in zip(reference.boundaries, reference.closed)]
        entities.append(SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id="path/reference", lines=lines))
    if triangles:
        entities.insert(0, SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id="surface", triangles=triangles))
    return SceneUpdate(entities=entities).encode()


def current_scene(model, task_path, ns: int = 0, *, _build=scene_update.scene_update) -> bytes:
    """The /scene message as ``McapRecorder._record_start`` builds it now (the function itself, even while
    :func:`in_run` has put a timer in its place)."""
    return _build(model, task_path, ns)


def _timed(build, *args) -> tuple[float, bytes]:
    start = time.perf_counter()
    out = build(*args)
    return time.perf_counter() - start, out


def in_run(setup, build, where: str) -> tuple[float, float, bytes]:
    """One closed-loop run of ``setup`` recorded to a scratch MCAP (``where``), the /scene message built by
    ``build``: its wall and thread-CPU seconds as ``McapRecorder._record_start`` paid them, and its bytes."""
    seen = []

    def timed(model, task_path, ns):
        wall, cpu = time.perf_counter(), time.thread_time()
        out = build(model, task_path, ns)
        seen.append((time.perf_counter() - wall, time.thread_time() - cpu, out))
        return out

    scenario = setup.context.scenario
    output = dataclasses.replace(scenario.output, video=False)
    robot = setup.robot
    with tempfile.TemporaryDirectory(prefix="bench_scene_") as tmp:
        metrics = RunMetrics(joint_names=robot.joint_names, effort_limits=robot.effort_limits)
        recorder = McapRecorder(Path(tmp) / "run.mcap", output, scenario, where=where)
        original, scene_update.scene_update = scene_update.scene_update, timed  # what _record_start calls
        try:
            simulate(setup.plant, setup.plan, scenario.control, scenario.sim, setup.context, [metrics, recorder])
            recorder.close(metrics.summary(0.0))
        finally:
            scene_update.scene_update = original
    (wall, cpu, out), = seen
    return wall, cpu, out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=["coins", "membrane"],
                        help="scenarios (default: coins membrane)")
    parser.add_argument("--trials", type=int, default=15, help="interleaved trials after the first call (default 15)")
    parser.add_argument("--runs", type=int, default=3,
                        help="also: closed-loop runs recorded on the loop's thread, each way, interleaved, timing "
                             "the message where the recorder builds it (default 3; 0: none)")
    args = parser.parse_args()
    for name in args.scenarios:
        setup = prepare_run(load_scenario(name, []))
        model, task_path = setup.plant.model, setup.context.plan.task_path
        first_new, new = _timed(current_scene, model, task_path)  # the first call: what a run pays
        first_old, old = _timed(legacy_scene, model, task_path)
        if new != old:
            raise SystemExit(f"{name}: the /scene bytes differ from the legacy encoding")
        olds, news = [], []
        for _ in range(args.trials):
            olds.append(_timed(legacy_scene, model, task_path)[0])
            news.append(_timed(current_scene, model, task_path)[0])
        ms = 1e3
        print(f"{name}: /scene at t = 0, {len(new)} bytes ({len(task_path.position)} waypoints); identical bytes")
        print(f"  first call  legacy {first_old * ms:7.2f} ms   now {first_new * ms:6.2f} ms   "
              f"ratio {first_old / first_new:5.1f}x")
        old_median, new_median = statistics.median(olds), statistics.median(news)
        print(f"  median      legacy {old_median * ms:7.2f} ms   now {new_median * ms:6.2f} ms   "
              f"ratio {old_median / new_median:5.1f}x")
        print(f"  best        legacy {min(olds) * ms:7.2f} ms   now {min(news) * ms:6.2f} ms   "
              f"ratio {min(olds) / min(news):5.1f}x")
        if args.runs:
            runs: dict[str, list] = {"legacy": [], "now": []}
            for _ in range(args.runs):
                for label, build in (("legacy", legacy_scene), ("now", current_scene)):
                    wall, cpu, out = in_run(setup, build, "loop")
                    if out != new:
                        raise SystemExit(f"{name}: the /scene bytes in the run differ")
                    runs[label].append((wall, cpu))
            (old_wall, old_cpu), (new_wall, new_cpu) = ([statistics.median(x) for x in zip(*runs[k])]
                                                        for k in ("legacy", "now"))
            print(f"  in a run ({args.runs} each, recorded on the loop's thread, medians):")
            print(f"    wall        legacy {old_wall * ms:7.2f} ms   now {new_wall * ms:6.2f} ms   "
                  f"ratio {old_wall / new_wall:5.1f}x")
            print(f"    thread CPU  legacy {old_cpu * ms:7.2f} ms   now {new_cpu * ms:6.2f} ms   "
                  f"ratio {old_cpu / new_cpu:5.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
