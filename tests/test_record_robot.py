"""/robot and /scene in run.mcap, decoded and checked geom by geom against the compiled MuJoCo model.

The oracle is MuJoCo itself, not the drawing code: which geoms are visible and in what colour
comes from ``mjv_updateScene`` (the scene MuJoCo's own renderer draws, restricted to the visual
geom group), sizes and body-frame poses from ``geom_size``/``geom_pos``/``geom_quat``, world
poses from ``mj_kinematics`` (``geom_xpos``/``geom_xmat``). Capsule end spheres are placed with
scipy's Rotation. The recorder is fed the planned circle (record_support.py), on the embedded
model and on the official ``sawyer_description`` URDF with its meshes.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import OFFICIAL_DESCRIPTION
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from record_support import circle_plan, feed, planned_run
from scipy.spatial.transform import Rotation

from sawyer_trace.model import ConvertOptions, convert_urdf, load_sawyer
from sawyer_trace.names import GEOM_GROUP_VISUAL
from sawyer_trace.record import scene_update as drawing
from sawyer_trace.record.mcap import McapRecorder
from sawyer_trace.record.reader import load_recording

DURATION = 1.2  # s of the planned circle
OFFICIAL = OFFICIAL_DESCRIPTION
G = mujoco.mjtGeom


def _record(robot, tmp_path: Path) -> tuple[Path, object]:
    loaded, plan = circle_plan()
    output = dataclasses.replace(loaded.scenario.output, video=False, plots=False)
    scenario = dataclasses.replace(loaded.scenario, output=output)
    run = planned_run(scenario, plan, robot, DURATION)
    path = tmp_path / "run.mcap"
    feed([McapRecorder(path, output, scenario)], run)
    return path, run


@pytest.fixture(scope="module")
def embedded(tmp_path_factory):
    robot = load_sawyer()
    path, run = _record(robot, tmp_path_factory.mktemp("embedded"))
    return robot, path, run


@pytest.fixture(scope="module")
def official(tmp_path_factory):
    if not (OFFICIAL / "urdf" / "sawyer.urdf").is_file():
        pytest.skip(f"the official sawyer_description is not at {OFFICIAL}")
    robot = convert_urdf(OFFICIAL / "urdf" / "sawyer.urdf", ConvertOptions(packages={"sawyer_description": OFFICIAL}))
    path, run = _record(robot, tmp_path_factory.mktemp("official"))
    return robot, path, run


def _messages(path: Path, topic: str) -> list[tuple[int, object]]:
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        return [(m.log_time, d) for _s, _c, m, d in reader.iter_decoded_messages(topics=[topic])]


def _wxyz(q) -> np.ndarray:
    return np.array([q.w, q.x, q.y, q.z])


def _xyz(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


def _rgba(c) -> np.ndarray:
    return np.array([c.r, c.g, c.b, c.a])


def decoded_primitives(update) -> list[dict]:
    """Every primitive of a decoded SceneUpdate: entity frame, kind, size, pose in that frame, colour."""
    out = []
    for entity in update.entities:
        for kind, items in (("cube", entity.cubes), ("sphere", entity.spheres), ("cylinder", entity.cylinders)):
            for p in items:
                out.append(dict(frame=entity.frame_id, id=entity.id, kind=kind, size=_xyz(p.size),
                                pos=_xyz(p.pose.position), quat=_wxyz(p.pose.orientation), rgba=_rgba(p.color)))
        for p in entity.triangles:
            out.append(dict(frame=entity.frame_id, id=entity.id, kind="mesh", size=np.ones(3),
                            pos=_xyz(p.pose.position), quat=_wxyz(p.pose.orientation), rgba=_rgba(p.color),
                            points=np.array([[q.x, q.y, q.z] for q in p.points]), indices=np.array(p.indices)))
    return out


def mujoco_visible_geoms(model: mujoco.MjModel) -> dict[int, np.ndarray]:
    """geom id -> rgba of every geom of the visual group that MuJoCo's own scene draws."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    option = mujoco.MjvOption()
    option.geomgroup[:] = 0
    option.geomgroup[GEOM_GROUP_VISUAL] = 1
    scn = mujoco.MjvScene(model, maxgeom=10_000)
    mujoco.mjv_updateScene(model, data, option, None, mujoco.MjvCamera(), int(mujoco.mjtCatBit.mjCAT_ALL), scn)
    out = {}
    for k in range(scn.ngeom):
        geom = scn.geoms[k]
        if int(geom.objtype) == int(mujoco.mjtObj.mjOBJ_GEOM) and geom.rgba[3] > 0:
            out[int(geom.objid)] = np.array(geom.rgba, dtype=float)
    return out


def expected_primitives(model: mujoco.MjModel, link_of_body: dict[int, str], prefix: str = "",
                        rgba_override=None, grow: float = 0.0) -> list[dict]:
    """What each visible visual geom must be drawn as, in its body frame, from the model's own arrays;
    ``grow`` (m) larger on every side (a mesh's vertices: each ``grow`` from the model's, checked apart)."""
    out = []
    for g, rgba in sorted(mujoco_visible_geoms(model).items()):
        body = int(model.geom_bodyid[g])
        assert body in link_of_body, f"visual geom {g} sits on body {body}, which is no URDF link"
        frame = prefix + link_of_body[body]
        size, pos, quat = model.geom_size[g].astype(float) + grow, model.geom_pos[g].astype(float), model.geom_quat[g]
        colour = np.asarray(rgba if rgba_override is None else rgba_override, dtype=float)
        base = dict(frame=frame, pos=pos, quat=np.asarray(quat, float), rgba=colour, geom=g)
        kind = int(model.geom_type[g])
        if kind == int(G.mjGEOM_BOX):
            out.append(base | dict(kind="cube", size=2 * size))
        elif kind == int(G.mjGEOM_SPHERE):
            out.append(base | dict(kind="sphere", size=np.full(3, 2 * size[0])))
        elif kind == int(G.mjGEOM_ELLIPSOID):
            out.append(base | dict(kind="sphere", size=2 * size))
        elif kind == int(G.mjGEOM_CYLINDER):
            out.append(base | dict(kind="cylinder", size=np.array([2 * size[0], 2 * size[0], 2 * size[1]])))
        elif kind == int(G.mjGEOM_CAPSULE):  # grown at its caps: the half-length stays
            half = size[1] - grow
            out.append(base | dict(kind="cylinder", size=np.array([2 * size[0], 2 * size[0], 2 * half])))
            axis = Rotation.from_quat(quat, scalar_first=True).apply([0.0, 0.0, half])
            for end in (pos - axis, pos + axis):
                out.append(base | dict(kind="sphere", size=np.full(3, 2 * size[0]), pos=end))
        elif kind == int(G.mjGEOM_MESH):
            mesh = int(model.geom_dataid[g])
            v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
            out.append(base | dict(kind="mesh", size=np.ones(3), points=model.mesh_vert[v0:v0 + nv].astype(float),
                                   indices=model.mesh_face[f0:f0 + nf].reshape(-1)))
        else:
            raise AssertionError(f"the test model has a visual geom of type {kind}")
    return out


def _same_rotation(a, b, atol) -> bool:
    return abs(abs(float(np.dot(a / np.linalg.norm(a), b / np.linalg.norm(b)))) - 1.0) < atol


def match_one_to_one(expected: list[dict], decoded: list[dict], atol: float, grow: float = 0.0) -> None:
    """Every expected primitive matches exactly one decoded primitive and nothing is left over."""
    left = list(decoded)
    for e in expected:
        hits = [i for i, d in enumerate(left) if d["frame"] == e["frame"] and d["kind"] == e["kind"]
                and np.allclose(d["size"], e["size"], rtol=0, atol=atol)
                and np.allclose(d["pos"], e["pos"], rtol=0, atol=atol) and _same_rotation(d["quat"], e["quat"], atol)
                and np.allclose(d["rgba"], e["rgba"], rtol=0, atol=1e-6)]
        assert len(hits) == 1, f"geom {e['geom']} ({e['kind']} on {e['frame']}): {len(hits)} matching primitives"
        d = left.pop(hits[0])
        if e["kind"] == "mesh" and grow:  # every vertex moved out by grow
            np.testing.assert_allclose(np.linalg.norm(d["points"] - e["points"], axis=1), grow, rtol=0, atol=1e-9)
            np.testing.assert_array_equal(d["indices"], e["indices"])
        elif e["kind"] == "mesh":
            np.testing.assert_array_equal(d["points"], e["points"])
            np.testing.assert_array_equal(d["indices"], e["indices"])
    assert not left, f"{len(left)} primitives in the recording that no visual geom explains: {left[:3]}"


def _link_of_body(robot) -> dict[int, str]:
    model = robot.model
    out = {0: "base"}
    for b in range(1, model.nbody):
        out[b] = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
    return out


def _check_body_frames(robot, path, period=1):
    robot_msgs = _messages(path, "/robot")
    assert [t for t, _ in robot_msgs] == [int(s * 1e9) for s in range(0, int(np.ceil(DURATION)), period)]
    expected = expected_primitives(robot.model, _link_of_body(robot))
    for _t, update in robot_msgs:
        assert all(e.frame_locked and e.id == f"robot/{e.frame_id}" for e in update.entities)
        match_one_to_one(expected, decoded_primitives(update), atol=1e-9)
    return expected


def _check_world_poses(robot, path, run, samples=(0, 23, 59)):
    """/robot's primitives posed with the recorded /tf at recorded times against geom_xpos/geom_xmat."""
    rec = load_recording(path)
    model = robot.model
    data = mujoco.MjData(model)
    times = np.concatenate([c.time for c in run.chunks])
    qpos = np.concatenate([c.qpos for c in run.chunks])
    visible = mujoco_visible_geoms(model)
    update = _messages(path, "/robot")[0][1]
    prims = decoded_primitives(update)
    for i in samples:
        row = int(np.flatnonzero(np.round(times * 1e9) == np.round(rec.tf.time[i] * 1e9))[0])
        data.qpos[:] = qpos[row]
        mujoco.mj_kinematics(model, data)
        world_expected = []
        for g in visible:
            xpos, xmat = data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3)
            centres = [xpos]
            if int(model.geom_type[g]) == int(G.mjGEOM_CAPSULE):
                centres += [xpos - xmat[:, 2] * model.geom_size[g, 1], xpos + xmat[:, 2] * model.geom_size[g, 1]]
            world_expected += [(g, c, xmat) for c in centres]
        left = list(world_expected)
        for p in prims:
            link_pos, link_quat = rec.link_pose(p["frame"], i)
            r_link = Rotation.from_quat(link_quat, scalar_first=True)
            pos = link_pos + r_link.apply(p["pos"])
            mat = (r_link * Rotation.from_quat(p["quat"], scalar_first=True)).as_matrix()
            hits = [k for k, (_g, c, m) in enumerate(left) if np.allclose(pos, c, rtol=0, atol=1e-6)
                    and np.allclose(mat, m, rtol=0, atol=1e-6)]
            assert hits, f"{p['kind']} on {p['frame']} at t = {rec.tf.time[i]} s: no geom at {pos}"
            left.pop(hits[0])
        assert not left, f"geoms MuJoCo places that /robot does not draw: {[g for g, _c, _m in left]}"


def test_robot_holds_every_visual_geom_once(embedded):
    robot, path, _run = embedded
    expected = _check_body_frames(robot, path)
    model = robot.model
    visual = [g for g in range(model.ngeom) if int(model.geom_group[g]) == GEOM_GROUP_VISUAL]
    assert {e["geom"] for e in expected} == set(visual)  # every link of the arm and the pedestal column
    assert {e["kind"] for e in expected} == {"cube", "sphere", "cylinder"}  # cylinders: what the enum test dropped
    assert int(G.mjGEOM_CYLINDER) in {int(model.geom_type[g]) for g in visual}


def test_robot_posed_by_tf_matches_mujoco_world_poses(embedded):
    robot, path, run = embedded
    _check_world_poses(robot, path, run)


def test_official_urdf_meshes_in_robot(official):
    robot, path, run = official
    expected = _check_body_frames(robot, path, period=10)  # megabytes a message: re-logged every 10 s
    assert sum(e["kind"] == "mesh" for e in expected) >= 8  # the arm's links are meshes
    _check_world_poses(robot, path, run, samples=(41,))


def test_robot_encoding_equals_foxglove_sdk_messages():
    """The pre-encoded SceneUpdate decodes to what foxglove-sdk's own objects give (one geom of each type)."""
    from foxglove.messages import (
        Color,
        Point3,
        SceneEntity,
        SceneUpdate,
        TriangleListPrimitive,
    )
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    spec = mujoco.MjSpec()
    spec.add_mesh(name="tetra", uservert=[0, 0, 0, 0.1, 0, 0, 0, 0.1, 0, 0, 0, 0.1])
    body = spec.worldbody.add_body(name="link", pos=[0.1, 0.2, 0.3])
    body.add_freejoint()
    shapes = [(G.mjGEOM_BOX, [0.1, 0.2, 0.3]), (G.mjGEOM_SPHERE, [0.05, 0, 0]), (G.mjGEOM_ELLIPSOID, [0.1, 0.2, 0.3]),
              (G.mjGEOM_CYLINDER, [0.04, 0.2, 0]), (G.mjGEOM_CAPSULE, [0.03, 0.1, 0])]
    for k, (kind, size) in enumerate(shapes):
        body.add_geom(type=kind, size=size, pos=[k * 0.1, 0, 0], quat=[0.9, 0.1, 0.3, 0.2], rgba=[0.1 * k, 0.5, 0.2, 1],
                      group=GEOM_GROUP_VISUAL)
    body.add_geom(type=G.mjGEOM_MESH, meshname="tetra", group=GEOM_GROUP_VISUAL, rgba=[1, 0, 0, 1])
    model = spec.compile()
    ours = drawing.RobotDrawing(model, {1: "link"}, strict=True).encode(1_500_000_000)
    parts = {"cubes": [], "spheres": [], "cylinders": []}
    triangles = []
    for g in range(model.ngeom):
        if int(model.geom_type[g]) == int(G.mjGEOM_MESH):
            m = int(model.geom_dataid[g])
            vert = model.mesh_vert[model.mesh_vertadr[m]:model.mesh_vertadr[m] + model.mesh_vertnum[m]]
            face = model.mesh_face[model.mesh_faceadr[m]:model.mesh_faceadr[m] + model.mesh_facenum[m]]
            triangles.append(TriangleListPrimitive(
                pose=drawing.pose(model.geom_pos[g], model.geom_quat[g]), color=Color(r=1, g=0, b=0, a=1),
                points=[Point3(x=x, y=y, z=z) for x, y, z in vert.astype(float).tolist()],
                indices=face.reshape(-1).tolist()))
        else:
            drawing._add_geom(model, g, parts | {"meshes": []})
    reference = SceneUpdate(entities=[SceneEntity(timestamp=drawing.timestamp(1_500_000_000), frame_id="link",
                                                  id="robot/link", frame_locked=True, triangles=triangles, **parts)])
    assert [len(parts[k]) for k in ("cubes", "spheres", "cylinders")] == [1, 4, 2]
    schema = SceneUpdate.get_schema()
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    message = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    assert message.FromString(ours) == message.FromString(reference.encode())
    assert ours == reference.encode()  # same field order as well


def test_unhandled_visual_geom_is_an_error_when_strict(capsys):
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(name="floorish", type=G.mjGEOM_PLANE, size=[1, 1, 0.1], group=GEOM_GROUP_VISUAL)
    spec.worldbody.add_geom(type=G.mjGEOM_BOX, size=[0.1, 0.1, 0.1], group=GEOM_GROUP_VISUAL)
    model = spec.compile()
    with pytest.raises(drawing.UnsupportedGeom, match="'floorish' has type mjGEOM_PLANE"):
        drawing.RobotDrawing(model, {0: "base"}, strict=True)
    lenient = drawing.RobotDrawing(model, {0: "base"})
    assert lenient.skipped == [0]
    assert capsys.readouterr().err.count("\n") == 1


def test_scene_holds_the_surface_and_the_path(tmp_path):
    """/scene on a model with a height field: every surface-group geom drawn once, its vertices in the world
    on the heights handed to the model (float32 storage), the desired path on the task path's waypoints."""
    from sawyer_trace.names import GEOM_GROUP_SURFACE
    from sawyer_trace.world import add_height_field

    loaded, plan = circle_plan()
    output = dataclasses.replace(loaded.scenario.output, video=False, plots=False)
    scenario = dataclasses.replace(loaded.scenario, output=output)
    robot = load_sawyer()
    x = np.linspace(0.5, 0.8, 31)
    y = np.linspace(-0.2, 0.1, 21)
    xx, yy = np.meshgrid(x, y)
    heights = 0.1 + 0.02 * np.sin(8 * xx) * np.cos(5 * yy)
    spec = robot.spec.copy()
    add_height_field(spec, heights, (0.65, -0.05), (0.3, 0.3), (float(heights.min()), float(heights.max())))
    model = spec.compile()
    run = planned_run(scenario, plan, robot, 0.05)
    run.context = dataclasses.replace(run.context, model=model)
    path = tmp_path / "run.mcap"
    feed([McapRecorder(path, output, scenario)], run)
    (time, update), = _messages(path, "/scene")
    assert time == 0
    surfaces = [g for g in range(model.ngeom) if int(model.geom_group[g]) == GEOM_GROUP_SURFACE]
    entities = {e.id: e for e in update.entities}
    assert list(entities) == ["surface", "path/desired", "path/reference"]
    triangles = entities["surface"].triangles
    assert len(surfaces) == len(triangles) == 1
    g, tri = surfaces[0], triangles[0]
    np.testing.assert_allclose(_xyz(tri.pose.position), model.geom_pos[g], rtol=0, atol=1e-12)
    local = np.array([[p.x, p.y, p.z] for p in tri.points])
    world = Rotation.from_quat(_wxyz(tri.pose.orientation), scalar_first=True).apply(local) + model.geom_pos[g]
    # a millimetre under the surface it draws: the path and outlines on it show over it
    np.testing.assert_allclose(world[:, 2], heights.ravel() - drawing.SURFACE_DROP, rtol=0, atol=1e-6)
    np.testing.assert_allclose(world[:, :2], np.column_stack([xx.ravel(), yy.ravel()]), rtol=0, atol=1e-9)
    assert len(tri.indices) == 6 * (len(x) - 1) * (len(y) - 1)  # two triangles a grid cell
    assert all(abs(c.a - model.geom_rgba[g, 3]) < 1e-6 for c in tri.colors)
    line = entities["path/desired"].lines[0]
    np.testing.assert_array_equal(np.array([[p.x, p.y, p.z] for p in line.points]), plan.task_path.position)
    reference = plan.task_path.reference
    lines = entities["path/reference"].lines
    assert len(lines) == len(reference.boundaries)
    for drawn, boundary in zip(lines, reference.boundaries):
        np.testing.assert_array_equal(np.array([[p.x, p.y, p.z] for p in drawn.points]), boundary)


def test_ghost_is_the_plan_at_the_recorded_times(tmp_path):
    """/reference/tf poses the reference/ frames at the plan's q_d(t), while /tf follows the measured state
    (here lagging by a known offset); /reference/robot is /robot under reference/ frames, translucent."""
    from sawyer_trace.record.tf import LinkFrames

    loaded, plan = circle_plan()
    output = dataclasses.replace(loaded.scenario.output, video=False, plots=False)
    scenario = dataclasses.replace(loaded.scenario, output=output)
    robot = load_sawyer()
    run = planned_run(scenario, plan, robot, 0.6)
    lag = np.linspace(0.02, 0.09, robot.model.nq)  # rad: measured = reference + lag
    run.chunks = [dataclasses.replace(c, qpos=c.q_ref + lag) for c in run.chunks]
    path = tmp_path / "run.mcap"
    feed([McapRecorder(path, output, scenario)], run)
    rec = load_recording(path)
    np.testing.assert_array_equal(rec.reference_tf.time, rec.tf.time)  # the ghost at the arm's instants
    assert rec.reference_tf.edges == tuple((f"reference/{p}", f"reference/{c}") for p, c in rec.tf.edges)
    model = robot.model
    data = mujoco.MjData(model)
    links = [name for name in LinkFrames(model, robot.urdf_text).link_names
             if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) > 0]
    assert len(links) >= 8
    for i in range(0, len(rec.reference_tf.time), 3):
        q_d = plan.trajectory.evaluate(np.array([rec.reference_tf.time[i]])).q[0]
        for q, prefix, index in ((q_d, "reference/", i), (q_d + lag, "", i)):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            for link in links:
                body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link)
                pos, quat = rec.link_pose(prefix + link, index)
                np.testing.assert_allclose(pos, data.xpos[body], rtol=0, atol=1e-9)
                assert _same_rotation(quat, data.xquat[body], 1e-9)
    (_t, ghost), = _messages(path, "/reference/robot")
    assert all(e.frame_locked and e.id == e.frame_id and e.frame_id.startswith("reference/") for e in ghost.entities)
    expected = expected_primitives(model, _link_of_body(robot), prefix="reference/", rgba_override=drawing.GHOST_RGBA,
                                   grow=drawing.GHOST_GROW)
    match_one_to_one(expected, decoded_primitives(ghost), atol=1e-9, grow=drawing.GHOST_GROW)
    assert 0 < drawing.GHOST_RGBA[3] < 1 and drawing.GHOST_GROW >= 0.002  # a shell around the arm, never on it


def test_run_command_with_the_official_urdf_records_its_meshes(tmp_path):
    """`sawyer-trace run` with robot.urdf / robot.packages: /robot of the file against the run's own compiled
    model, geom by geom, and posed with /tf at a recorded time against MuJoCo at the recorded joint state."""
    from conftest import run_cli

    from sawyer_trace.runner import prepare_run
    from sawyer_trace.scenario import load_scenario

    if not (OFFICIAL / "urdf" / "sawyer.urdf").is_file():
        pytest.skip(f"the official sawyer_description is not at {OFFICIAL}")
    overrides = [f"robot.urdf={OFFICIAL / 'urdf' / 'sawyer.urdf'}", f"robot.packages=sawyer_description={OFFICIAL}",
                 "ik.on_unreachable=skip",  # the official head collides with right_l2 at the circle's start
                 "output.video=false", "output.plots=false"]
    result = run_cli("run", "circle", "--quiet", "--out", str(tmp_path / "run"),
                     *[arg for o in overrides for arg in ("--set", o)])
    assert result.returncode in (0, 1), result.stderr
    path = tmp_path / "run" / "run.mcap"
    setup = prepare_run(load_scenario("circle", overrides))
    model = setup.plant.model
    link_of_body = {0: "base"} | {b: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
                                 for b in range(1, model.nbody)}
    expected = expected_primitives(model, link_of_body)
    assert sum(e["kind"] == "mesh" for e in expected) >= 8
    (_t, update), *_rest = _messages(path, "/robot")
    prims = decoded_primitives(update)
    match_one_to_one(expected, prims, atol=1e-9)
    rec = load_recording(path)
    i = len(rec.tf.time) // 2
    assert rec.joints.time[i] == rec.tf.time[i]
    data = mujoco.MjData(model)
    data.qpos[:] = rec.joints.position[i]
    mujoco.mj_kinematics(model, data)
    for p in prims:
        link_pos, link_quat = rec.link_pose(p["frame"], i)
        r_link = Rotation.from_quat(link_quat, scalar_first=True)
        pos = link_pos + r_link.apply(p["pos"])
        mat = (r_link * Rotation.from_quat(p["quat"], scalar_first=True)).as_matrix()
        g = next(e["geom"] for e in expected if e["frame"] == p["frame"] and np.allclose(e["pos"], p["pos"], atol=1e-12)
                 and e["kind"] == p["kind"])
        if p["kind"] != "sphere" or int(model.geom_type[g]) != int(G.mjGEOM_CAPSULE):
            np.testing.assert_allclose(pos, data.geom_xpos[g], rtol=0, atol=1e-6)
            np.testing.assert_allclose(mat, data.geom_xmat[g].reshape(3, 3), rtol=0, atol=1e-6)
    # the ghost of the closed-loop run: /reference/tf at the plan's q_d(t), t the recorded times
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, setup.robot.ee_site)
    times = rec.reference_tf.time
    q_d = setup.plan.trajectory.evaluate(times).q
    np.testing.assert_array_equal(times, rec.tf.time)  # output.reference_rate: as /tf
    assert len(times) > 20
    for i in range(0, len(times), 25):
        data.qpos[:] = q_d[i]
        mujoco.mj_kinematics(model, data)
        pos, _quat = rec.link_pose(f"reference/{setup.robot.ee_site}", i)
        np.testing.assert_allclose(pos, data.site_xpos[site], rtol=0, atol=1e-9)


def test_robot_without_a_urdf_is_drawn_from_its_body_tree(tmp_path):
    """An MJCF robot (no URDF): one frame per body, /robot still every visual geom, posed right by /tf."""
    robot = dataclasses.replace(load_sawyer(), urdf_text=None)
    path, run = _record(robot, tmp_path)
    rec = load_recording(path)
    assert "/robot_description" not in rec.channels and rec.robot_description == ""
    model = robot.model
    link_of_body = {0: "world"} | {b: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
                                 for b in range(1, model.nbody)}
    (_t, update), *_rest = _messages(path, "/robot")
    match_one_to_one(expected_primitives(model, link_of_body), decoded_primitives(update), atol=1e-9)
    assert len(rec.tf.edges) == sum(int(model.body_jntnum[b]) > 0 for b in range(1, model.nbody))
    _check_world_poses(robot, path, run, samples=(0, 31))


def test_the_pen_on_its_slide_has_a_frame_and_is_drawn():
    """The pen (issue 25) is a body of its own on a slide joint under right_l6, not a URDF link: it gets a frame
    ``pen``, a moving edge right_l6 -> pen, and /robot draws its geoms frame-locked to it. Composed from the
    recorded edges, the pen frame is where MuJoCo's forward kinematics puts the pen body, with the arm anywhere
    and the spring compressed (it was left out of /robot before: the 3D panel showed the hand without the pen)."""
    from sawyer_trace.record.tf import LinkFrames
    from sawyer_trace.rotations import quat_multiply, quat_rotate
    from sawyer_trace.runner import prepare_run
    from sawyer_trace.scenario import load_scenario

    prepared = prepare_run(load_scenario("draw-circle", ["output.mcap=false", "output.video=false",
                                                         "output.plots=false"]))
    model, urdf = prepared.plant.model, prepared.robot.urdf_text
    frames = LinkFrames(model, urdf)
    pen = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "pen")
    assert pen >= 0 and frames.link_of_body()[pen] == "pen"
    assert [(e.parent, e.child) for e in frames.moving if e.child == "pen"] == [("right_l6", "pen")]
    drawing_ = drawing.RobotDrawing(model, frames.link_of_body())
    assert "pen" in drawing_.frames and not drawing_.skipped
    slide = int(model.jnt_qposadr[model.body_jntadr[pen]])
    rng = np.random.default_rng(3)
    data = mujoco.MjData(model)
    for _ in range(3):
        qpos = model.qpos0.copy()
        qpos[: slide] += rng.uniform(-0.5, 0.5, size=slide)
        qpos[slide] = model.qpos0[slide] - 0.004  # 4 mm pushed in
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        translation, quat = frames.moving_transforms(qpos[None])
        parent_of = {e.child: (e.parent, t, q) for e, t, q in zip(frames.fixed, frames.fixed_translation,
                                                                  frames.fixed_quat)}
        parent_of |= {e.child: (e.parent, t, q) for e, t, q in zip(frames.moving, translation[0], quat[0])}
        chain, frame = [], "pen"
        while frame in parent_of:
            frame, t, q = parent_of[frame][0], parent_of[frame][1], parent_of[frame][2]
            chain.append((t, q))
        position, orientation = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
        for t, q in reversed(chain):
            position, orientation = position + quat_rotate(orientation, t), quat_multiply(orientation, q)
        np.testing.assert_allclose(position, data.xpos[pen], rtol=0, atol=1e-12)
        assert abs(abs(float(np.dot(orientation, data.xquat[pen]))) - 1) < 1e-12
