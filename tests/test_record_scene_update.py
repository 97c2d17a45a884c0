"""The t = 0 ``/scene`` message, encoded in numpy (``record/scene_update.py``, ``record/wire.py``), against
foxglove-sdk's own encoder: byte equality on the real coins picture and membrane height field, and on
random inputs full of the values proto3 treats specially (0.0, -0.0, NaN) and of extremes."""

from __future__ import annotations

import functools
import struct
from types import SimpleNamespace

import cv2
import mujoco
import numpy as np
import pytest
from foxglove.messages import (
    Color,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    TriangleListPrimitive,
    Vector3,
)

from sawyer_trace.paths import build_task_path
from sawyer_trace.record import scene_update
from sawyer_trace.record.tf import WORLD_FRAME
from sawyer_trace.reference import PolylineReference
from sawyer_trace.scenario import load_scenario
from sawyer_trace.world import add_tracing_surface

# ---------------------------------------------------------------- the second method: foxglove-sdk objects


def sdk_points(array) -> list[Point3]:
    return [Point3(x=x, y=y, z=z) for x, y, z in np.asarray(array, dtype=float).reshape(-1, 3).tolist()]


def sdk_colours(array) -> list[Color]:
    return [Color(r=r, g=g, b=b, a=a) for r, g, b, a in np.asarray(array, dtype=float).reshape(-1, 4).tolist()]


def sdk_triangles(grid: scene_update.SurfaceGrid) -> TriangleListPrimitive:
    return TriangleListPrimitive(pose=grid.pose, points=sdk_points(grid.points), colors=sdk_colours(grid.colors),
                                 indices=np.asarray(grid.indices).tolist())


def sdk_surface(grids, ns: int) -> SceneEntity:
    return SceneEntity(timestamp=scene_update.timestamp(ns), frame_id=WORLD_FRAME, id="surface",
                       triangles=[sdk_triangles(g) for g in grids])


def sdk_path_entities(task_path, ns: int) -> list[SceneEntity]:
    """The desired path and the reference, one foxglove-sdk object per point and colour."""
    kinds = np.asarray(task_path.kind).tolist()
    colours = [Color(**dict(zip("rgba", map(float, scene_update.PATH_COLOURS.get(k, scene_update.PATH_COLOURS[0])))))
               for k in kinds]
    path = LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=1.5, scale_invariant=True,
                         points=sdk_points(task_path.position), colors=colours)
    entities = [SceneEntity(timestamp=scene_update.timestamp(ns), frame_id=WORLD_FRAME, id="path/desired",
                            lines=[path])]
    reference = getattr(task_path, "reference", None)
    if getattr(reference, "boundaries", None):
        yellow = Color(**dict(zip("rgba", scene_update.REFERENCE_COLOUR)))
        lines = [LinePrimitive(type=LinePrimitiveLineType.LineLoop if closed else LinePrimitiveLineType.LineStrip,
                               thickness=1.5, scale_invariant=True, points=sdk_points(b), color=yellow)
                 for b, closed in zip(reference.boundaries, reference.closed)]
        entities.append(SceneEntity(timestamp=scene_update.timestamp(ns), frame_id=WORLD_FRAME, id="path/reference",
                                    lines=lines))
    return entities


# ---------------------------------------------------------------- real surfaces


@functools.cache
def surface_scene(name: str):
    """The scenario, its tracing surface alone in a model, and its task path."""
    loaded = load_scenario(name)
    task_path = build_task_path(loaded.scenario)
    spec = mujoco.MjSpec()
    add_tracing_surface(spec, loaded.scenario, task_path)
    return loaded.scenario, spec.compile(), task_path


@pytest.mark.parametrize("name", ["coins", "membrane"])
def test_the_real_surface_and_path_encode_as_foxglove_sdk_does(name):
    _, model, task_path = surface_scene(name)
    grids = scene_update.surface_grids(model)
    assert len(grids) == 1 and len(grids[0].points) > 900  # the picture or the height field, a full grid
    for ns in (0, 1_500_000_123):
        ours = scene_update.surface_entity(model, ns)
        assert ours == sdk_surface(grids, ns).encode()
        paths = scene_update.path_entities(task_path, ns)
        reference = sdk_path_entities(task_path, ns)
        assert paths == [e.encode() for e in reference]
        assert scene_update.scene_update(model, task_path, ns) == SceneUpdate(entities=[sdk_surface(grids, ns),
                                                                                 *reference]).encode()


def test_the_picture_grid_corners_are_the_picture_corners():
    """The image plane's first vertex (local (-sx, +sy)) shows the picture's bottom-left pixel, the last one
    (local (+sx, -sy)) its top-right one: rows run along local +y (the mapping's v_axis), MuJoCo's texture
    row 0 (the picture's last row) lies on the +y edge; both a millimetre below the plate's top face."""
    scenario, model, _ = surface_scene("coins")
    rgb = cv2.cvtColor(cv2.imread(str(scenario.source.image), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    grid, = scene_update.surface_grids(model)
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "image_plane")
    sx, sy, half_thickness = model.geom_size[g]
    np.testing.assert_array_equal(np.round(grid.colors[[0, -1], :3] * 255), rgb[[-1, 0], [0, -1]])
    np.testing.assert_array_equal(grid.colors[:, 3], 1.0)
    top = half_thickness - scene_update.SURFACE_DROP
    np.testing.assert_allclose(grid.points[[0, -1]], [[-sx, sy, top], [sx, -sy, top]], atol=1e-15)


# ---------------------------------------------------------------- random inputs

NAN_WITH_PAYLOAD = struct.unpack("<d", bytes.fromhex("0100000000f8ff7f"))[0]
SPECIAL = np.array([0.0, -0.0, np.nan, -np.nan, NAN_WITH_PAYLOAD, 5e-324, -1e-310, 1e-300, 1e300,
                    -1.7976931348623157e308, np.inf, -np.inf, 1.0, -1.0])


def awkward(rng: np.random.Generator, shape) -> np.ndarray:
    """Normal values, about half of them replaced by one of :data:`SPECIAL` (many exact zeros)."""
    values = rng.normal(size=shape) * 10.0 ** rng.integers(-5, 5, size=shape)
    special = rng.random(shape) < 0.5
    values[special] = rng.choice(SPECIAL, size=int(special.sum()))
    return values


def test_random_triangle_lists_encode_as_foxglove_sdk_does():
    rng = np.random.default_rng(15)
    for n in (0, 1, 2, 3, 50):
        for _ in range(4):
            p, q = awkward(rng, 3).tolist(), awkward(rng, 4).tolist()
            pose = Pose(position=Vector3(x=p[0], y=p[1], z=p[2]),
                        orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))
            indices = rng.integers(0, 2**32, size=int(rng.integers(0, 10)) * 3, dtype=np.uint64).astype(np.uint32)
            if len(indices):
                indices[0], indices[-1] = 0, 2**32 - 1
            grid = scene_update.SurfaceGrid(pose, awkward(rng, (n, 3)), awkward(rng, (n, 4)), indices)
            assert scene_update.triangle_list(grid) == sdk_triangles(grid).encode()
    # empty elements
    zero = scene_update.SurfaceGrid(Pose(), np.zeros((2, 3)), -np.zeros((2, 4)), np.zeros(0, np.uint32))
    assert scene_update.triangle_list(zero) == sdk_triangles(zero).encode()


def test_random_paths_encode_as_foxglove_sdk_does():
    """Paths of 0, 1 and more points, kinds outside PATH_COLOURS, references with empty and one-point
    boundaries, or none."""
    rng = np.random.default_rng(16)
    for n in (0, 1, 2, 40):
        for case in range(4):
            kinds = rng.choice([0, 1, 2, 3, 7, -1], size=n)
            sizes = rng.choice([0, 1, 2, 25], size=int(rng.integers(1, 4)))
            reference = (None if case == 0 else PolylineReference(boundaries=() if case == 1 else
                                                                  tuple(awkward(rng, (s, 3)) for s in sizes),
                                                                  closed=tuple(rng.random(len(sizes)) < 0.5)))
            task_path = SimpleNamespace(position=awkward(rng, (n, 3)), kind=kinds, reference=reference)
            ns = int(rng.integers(0, 10**12))
            reference = sdk_path_entities(task_path, ns)
            assert scene_update.path_entities(task_path, ns) == [e.encode() for e in reference]
            # a model without a tracing surface: the path entities alone
            assert scene_update.scene_update(EMPTY_MODEL, task_path, ns) == SceneUpdate(entities=reference).encode()
    assert scene_update.surface_entity(EMPTY_MODEL, 0) is None


EMPTY_MODEL = mujoco.MjSpec().compile()


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 1_000_000_000, 1_500_000_000, 55_751_000_000, 2**40])
def test_per_second_messages_stamped_by_hand_are_foxglove_sdks(ns):
    """/tf_static and the camera calibration are encoded once without a timestamp and stamped every second
    (wire.stamped): the bytes foxglove-sdk gives the whole message, at times with zero seconds, zero
    nanoseconds, both and neither."""
    from foxglove.messages import CameraCalibration, FrameTransform, FrameTransforms, Timestamp

    from sawyer_trace.record import wire

    stamp = Timestamp(sec=ns // 10**9, nsec=ns % 10**9)
    parts = [("world", "base", [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
             ("base", "cam", [0.1, -0.0, 2.5], [0.5, 0.5, -0.5, 0.5])]
    transforms = [dict(parent_frame_id=p, child_frame_id=c, translation=Vector3(x=t[0], y=t[1], z=t[2]),
                       rotation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])) for p, c, t, q in parts]
    whole = FrameTransforms(transforms=[FrameTransform(timestamp=stamp, **t) for t in transforms]).encode()
    by_hand = b"".join(wire.length_delimited(1, wire.stamped(ns, FrameTransform(**t).encode())) for t in transforms)
    assert by_hand == whole
    calibration = dict(frame_id="front_optical", width=640, height=480, distortion_model="plumb_bob", D=[0.0] * 5,
                       K=[579.4, 0, 320, 0, 579.4, 240, 0, 0, 1], R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
                       P=[579.4, 0, 320, 0, 0, 579.4, 240, 0, 0, 0, 1, 0])
    assert wire.stamped(ns, CameraCalibration(**calibration).encode()) == \
        CameraCalibration(timestamp=stamp, **calibration).encode()


# ---------------------------------------------------------------- the picture where the path is

_TURN = np.radians(35.0)
MAPPINGS = {  # (u_axis, v_axis, origin): MATLAB's axes (columns along -y, rows along +x), them turned half a turn
    # about z, and turned 35 degrees about z with the origin moved
    "matlab": ([0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.4, 0.2, 0.08]),
    "half-turn": ([0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.8, -0.2, 0.08]),
    "turned-35": ([np.sin(_TURN), -np.cos(_TURN), 0.0], [np.cos(_TURN), np.sin(_TURN), 0.0], [0.35, 0.1, 0.12]),
}


def _decoded_surface(update: bytes):
    """The surface entity's triangle list of an encoded /scene message (the protobuf runtime decodes it)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    schema = SceneUpdate.get_schema()
    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(fd)
    message = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString(update)
    surface, = [e for e in message.entities if e.id == "surface"]
    triangles, = surface.triangles
    return triangles


def _world_points(triangles) -> np.ndarray:
    """The triangle list's vertices in the world: its pose applied to its points."""
    from scipy.spatial.transform import Rotation

    q, p = triangles.pose.orientation, triangles.pose.position
    local = np.array([[v.x, v.y, v.z] for v in triangles.points])
    return Rotation.from_quat([q.x, q.y, q.z, q.w]).apply(local) + [p.x, p.y, p.z]


@pytest.mark.parametrize("name", sorted(MAPPINGS))
def test_the_scene_picture_lies_where_the_traced_boundaries_are(name):
    """In /scene, each coin of the picture (its bright vertices, one connected blob a coin) is centred on
    the outline traced around it: blob centroid against the boundary polygon's area centroid (both in the
    world, independently: the picture from the texture MuJoCo shows, the outline from the segmentation mapped
    by the scenario's mapping), within one pixel, for MATLAB's axes and for two other mappings. (Before issue
    24 the picture was mirrored: each blob 2 (x_c - x) away from its outline.)"""
    u, v, origin = ([float(c) for c in axis] for axis in MAPPINGS[name])
    overrides = [f"mapping.u_axis=[{u[0]!r},{u[1]!r},{u[2]!r}]", f"mapping.v_axis=[{v[0]!r},{v[1]!r},{v[2]!r}]",
                 f"mapping.origin=[{origin[0]!r},{origin[1]!r},{origin[2]!r}]"]
    scenario = load_scenario("coins", overrides).scenario
    task_path = build_task_path(scenario)
    spec = mujoco.MjSpec()
    add_tracing_surface(spec, scenario, task_path)
    model = spec.compile()
    triangles = _decoded_surface(scene_update.scene_update(model, task_path, 0))
    world = _world_points(triangles)
    colours = np.array([[c.r, c.g, c.b] for c in triangles.colors])
    cols = int(triangles.indices[5])  # a row's vertex count: the first cell's second triangle ends at (row 1, col 0)
    world = world.reshape(-1, cols, 3)
    bright = (colours.mean(axis=1) > 100 / 255).reshape(-1, cols).astype(np.uint8)
    count, labels = cv2.connectedComponents(bright, connectivity=4)
    blobs = [world[labels == k].mean(axis=0) for k in range(1, count) if (labels == k).sum() >= 20]
    axes = np.array([scenario.mapping.u_axis, scenario.mapping.v_axis], dtype=float)

    def centroid(loop: np.ndarray) -> np.ndarray:  # area centroid of a closed polygon, in the mapping plane
        x, y = (loop @ axes.T).T
        cross = x * np.roll(y, -1) - np.roll(x, -1) * y
        area = cross.sum() / 2
        c = np.array([((x + np.roll(x, -1)) * cross).sum(), ((y + np.roll(y, -1)) * cross).sum()]) / (6 * area)
        return c @ axes + loop.mean(axis=0) @ np.cross(*axes) * np.cross(*axes)

    outlines = [centroid(np.asarray(b)) for b in task_path.reference.boundaries]
    assert len(blobs) == len(outlines) >= 5
    pixel = scenario.mapping.scale
    for blob in blobs:
        gaps = np.linalg.norm(np.array(outlines)[:, :2] - blob[:2], axis=1)
        assert gaps.min() <= pixel, f"{name}: a coin of the picture lies {gaps.min() / pixel:.1f} px from its outline"
        assert abs(blob[2] - (origin[2] - scene_update.SURFACE_DROP)) < 1e-9  # a millimetre under the path


# ---------------------------------------------------------------- the table under the part


def _decoded_entities(update: bytes) -> dict:
    """The entities of an encoded /scene message by id (the protobuf runtime decodes it)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    schema = SceneUpdate.get_schema()
    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(fd)
    message = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString(update)
    return {e.id: e for e in message.entities}


def test_the_table_under_the_mug_is_in_the_scene_where_mujoco_has_it():
    """draw-mug (``surface.table``): /scene holds the table as MuJoCo's model has it, the top a cube of the
    geom's size at its place and each leg a cylinder, in the world; its top face is where the mug's lowest
    point is and the legs stand on the floor. A scene without a table has none."""
    import mujoco

    from sawyer_trace.names import FLOOR
    from sawyer_trace.runner import prepare_run
    from sawyer_trace.surface.parts import load_part

    loaded = load_scenario("draw-mug", ["output.mcap=false", "output.video=false", "output.plots=false"])
    prepared = prepare_run(loaded)
    model = prepared.plant.model
    table = _decoded_entities(scene_update.scene_update(model, prepared.plan.task_path, 0))["surface/table"]
    assert table.frame_id == WORLD_FRAME

    def geom(name: str) -> tuple[np.ndarray, np.ndarray, int]:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert g >= 0 and model.geom_bodyid[g] == 0  # on the world body: its pos is its place in the world
        return np.array(model.geom_pos[g]), np.array(model.geom_size[g]), int(model.geom_type[g])

    def vec(v) -> np.ndarray:
        return np.array([v.x, v.y, v.z])

    (top,) = table.cubes
    pos, size, kind = geom("table")
    assert kind == int(mujoco.mjtGeom.mjGEOM_BOX)
    assert np.abs(vec(top.pose.position) - pos).max() < 1e-12 and np.abs(vec(top.size) - 2 * size).max() < 1e-12
    turn = top.pose.orientation
    assert (turn.w, turn.x, turn.y, turn.z) == (1, 0, 0, 0)
    legs = sorted(table.cylinders, key=lambda c: (c.pose.position.x, c.pose.position.y))
    expected = sorted((geom(f"table:leg:{i}") for i in range(4)), key=lambda g: (g[0][0], g[0][1]))
    assert len(legs) == 4
    for leg, (pos, size, kind) in zip(legs, expected):
        assert kind == int(mujoco.mjtGeom.mjGEOM_CYLINDER)
        assert np.abs(vec(leg.pose.position) - pos).max() < 1e-12
        assert np.abs(vec(leg.size) - [2 * size[0], 2 * size[0], 2 * size[1]]).max() < 1e-12
    mug_bottom = load_part(loaded.scenario.surface).world_mesh().bounds[0][2]
    assert abs(top.pose.position.z + top.size.z / 2 - mug_bottom) < 1e-6  # MuJoCo keeps float32 sizes
    floor = model.geom_pos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR)][2]
    assert all(abs(leg.pose.position.z - leg.size.z / 2 - floor) < 1e-6 for leg in legs)
    assert abs(top.pose.position.z - top.size.z / 2 - (legs[0].pose.position.z + legs[0].size.z / 2)) < 1e-6
    _, coins, _ = surface_scene("coins")
    assert scene_update.table_entity(coins, 0) is None
