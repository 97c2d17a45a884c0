"""Fixed parts the pen draws on (issue 25): geometry against closed forms, projection, mesh checks, the cache,
and end-to-end drawings on a sphere mesh, a mug and the membrane (fixed convex pieces) whose exact surfaces are
known."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import trimesh
from conftest import Collect

from sawyer_trace.errors import UserError
from sawyer_trace.paths import build_strokes
from sawyer_trace.pathtypes import Kind
from sawyer_trace.plan import trace_steps
from sawyer_trace.reference import point_polyline_distance
from sawyer_trace.rotations import quat_to_mat
from sawyer_trace.runner import prepare_run, run_scenario
from sawyer_trace.scenario import load_scenario
from sawyer_trace.surface import CylinderSurface, MeshSurface, SphereSurface
from sawyer_trace.surface.parts import convex_pieces, load_part
from sawyer_trace.surface.projection import project_points
from sawyer_trace.tool import Pen

QUIET = ["output.mcap=false", "output.video=false", "output.plots=false"]
RNG = np.random.default_rng(25)


# ------------------------------------------------------------------------------- geometry


def test_sphere_and_cylinder_distances_normals_and_rays_match_closed_forms():
    sphere = SphereSurface(centre=np.array([0.6, 0.0, 0.0]), radius=0.1)
    points = sphere.centre + RNG.normal(size=(50, 3))
    assert np.allclose(sphere.signed_distance(points), np.linalg.norm(points - sphere.centre, axis=1) - 0.1)
    hit, ok = sphere.raycast(np.array([[0.6, 0.03, 1.0]]), np.array([0.0, 0.0, -1.0]))
    assert ok[0] and hit[0] == pytest.approx([0.6, 0.03, math.sqrt(0.1 ** 2 - 0.03 ** 2)])
    assert not sphere.raycast(np.array([[0.6, 0.2, 1.0]]), np.array([0.0, 0.0, -1.0]))[1][0]
    cylinder = CylinderSurface(centre=np.zeros(3), axis=np.array([0.0, 0.0, 1.0]), radius=0.05, length=0.1)
    hit, ok = cylinder.raycast(np.array([[-1.0, 0.03, 0.02]]), np.array([1.0, 0.0, 0.0]))
    assert ok[0] and hit[0] == pytest.approx([-math.sqrt(0.05 ** 2 - 0.03 ** 2), 0.03, 0.02])
    assert cylinder.normals(hit)[0] == pytest.approx(np.r_[hit[0][:2] / 0.05, 0.0])
    assert not cylinder.raycast(np.array([[-1.0, 0.0, 0.06]]), np.array([1.0, 0.0, 0.0]))[1][0]  # past its end


def test_a_fine_sphere_mesh_agrees_with_the_sphere_within_its_facet_sag():
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=0.1)
    surface, exact = MeshSurface(mesh), SphereSurface(centre=np.zeros(3), radius=0.1)
    directions = RNG.normal(size=(40, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = directions * 0.101
    sag = 0.1 * (1 - math.cos(np.max(mesh.edges_unique_length) / 0.1))  # a facet's centre below the sphere
    assert np.abs(surface.signed_distance(points) - exact.signed_distance(points)).max() <= sag
    assert np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", surface.normals(points), directions), -1, 1))).max() < 0.5
    hit, ok = surface.raycast(points * 10, -directions)
    assert ok.all() and np.abs(np.linalg.norm(hit, axis=1) - 0.1).max() <= sag


# ------------------------------------------------------------------------------- projection


def test_along_projection_lands_on_the_sphere_below_each_point_and_turns_the_tool_onto_the_normal():
    scenario = load_scenario("draw-sphere").scenario
    flat = build_strokes(scenario).traces[0]
    points, normals, hit = project_points(flat, scenario)
    assert hit.all()
    assert np.allclose(points[:, :2], flat[:, :2], atol=1e-12)  # straight down
    centre = np.asarray(scenario.surface.position)
    assert np.abs(np.linalg.norm(points - centre, axis=1) - scenario.surface.radius).max() < 1e-12
    path = prepare_run(load_scenario("draw-sphere", QUIET)).plan.task_path
    trace = np.asarray(path.kind) == Kind.TRACE
    axes = np.array([quat_to_mat(q)[:, 2] for q in np.asarray(path.quat)[trace]])
    normals = (np.asarray(path.contact)[trace] - centre) / scenario.surface.radius
    assert np.einsum("ij,ij->i", axes, -normals).min() > 1 - 1e-9  # the pen along the normal at each point


def test_wrap_keeps_arc_length_and_height():
    scenario = load_scenario("draw-mug").scenario
    origin = np.asarray(scenario.mapping.origin)
    u, v = np.asarray(scenario.mapping.u_axis), np.asarray(scenario.mapping.v_axis)
    plane = origin + np.array([[s, h] for s in (-0.03, 0.0, 0.05) for h in (-0.01, 0.02)]) @ np.array([u, v])
    points, normals, hit = project_points(plane, scenario)
    centre, radius = np.asarray(scenario.surface.position), scenario.surface.radius
    assert hit.all()
    radial = points - centre
    assert np.abs(np.linalg.norm(radial[:, :2], axis=1) - radius).max() < 1e-12
    assert np.allclose(radial[:, 2], (plane - centre)[:, 2])  # height along the axis kept
    # arc length from the point facing the robot (-x) = distance along u in the plane; +u (-y) is to the right
    # of someone outside looking at the mug along +x
    angle = np.arctan2(-radial[:, 1], -radial[:, 0])
    assert np.allclose(radius * angle, (plane - origin) @ u)


def test_wrap_onto_a_cylinder_mesh_lands_where_it_does_on_the_exact_cylinder(tmp_path):
    exact = load_scenario("draw-mug").scenario
    mesh = trimesh.creation.cylinder(radius=exact.surface.radius, height=exact.surface.length, sections=1024)
    file = _write(tmp_path, "mug.stl", mesh)
    meshed = load_scenario("draw-mug", ["surface.kind=mesh", f"surface.mesh={file}"]).scenario
    plane = np.asarray(exact.mapping.origin) + RNG.uniform(-0.03, 0.03, size=(30, 2)) @ np.array(
        [exact.mapping.u_axis, exact.mapping.v_axis])
    on_exact, _, hit_exact = project_points(plane, exact)
    on_mesh, normals, hit_mesh = project_points(plane, meshed)
    sag = exact.surface.radius * (1 - math.cos(math.pi / 1024))
    assert hit_exact.all() and hit_mesh.all()
    assert np.linalg.norm(on_mesh - on_exact, axis=1).max() <= sag + 1e-9
    radial = (on_exact - exact.surface.position) * [1, 1, 0]
    assert np.einsum("ij,ij->i", normals, radial / exact.surface.radius).min() > math.cos(math.radians(0.5))


def test_points_that_miss_or_face_away_are_reported_not_dropped():
    with pytest.raises(UserError, match="cannot be drawn on the part") as error:  # the drawing beyond the cap
        prepare_run(load_scenario("draw-sphere", [*QUIET, "mapping.fit=[0.4, 0.4]"]))
    assert "miss" in str(error.value) and "\n" not in str(error.value)
    with pytest.raises(UserError, match="face away"):
        prepare_run(load_scenario("draw-sphere", [*QUIET, "mapping.fit=[0.25, 0.25]", "mapping.tool_cone=20"]))
    with pytest.raises(UserError, match="mapping.project"):
        prepare_run(load_scenario("draw-circle", [*QUIET, "mapping.project=along"]))  # no part to project onto
    with pytest.raises(UserError, match="wrap rolls the drawing onto a cylinder"):
        prepare_run(load_scenario("draw-sphere", [*QUIET, "mapping.project=wrap"]))


# ------------------------------------------------------------------------------- meshes


def _write(tmp_path, name, mesh):
    path = tmp_path / name
    mesh.export(path)
    return str(path)


def test_bad_meshes_are_one_line_each(tmp_path):
    def fails(overrides, match):
        with pytest.raises(UserError, match=match) as error:
            prepare_run(load_scenario("draw-sphere", [*QUIET, "surface.kind=mesh", *overrides]))
        assert "\n" not in str(error.value) and "surface.mesh" in str(error.value)

    (tmp_path / "junk.stl").write_text("solid nothing here\nendsolid\n")
    fails([f"surface.mesh={tmp_path / 'junk.stl'}"], "no triangles|not a readable")
    open_box = trimesh.creation.box(extents=[0.2, 0.2, 0.2])
    open_box.update_faces(np.arange(len(open_box.faces)) != 0)
    fails([f"surface.mesh={_write(tmp_path, 'open.stl', open_box)}", "surface.collision=convex"], "not watertight")
    big = trimesh.creation.icosphere(subdivisions=4, radius=0.15)
    fails([f"surface.mesh={_write(tmp_path, 'big.stl', big)}", "surface.max_faces=1000"], "more than")
    with pytest.raises(UserError, match="surface"):
        load_scenario("draw-sphere", ["surface.kind=mesh"])  # no file named


def test_convex_decomposition_is_cached_by_content(tmp_path):
    mug = trimesh.creation.annulus(r_min=0.03, r_max=0.04, height=0.05, sections=32)
    file = _write(tmp_path, "ring.stl", mug)
    config = load_scenario("draw-sphere", ["surface.kind=mesh", f"surface.mesh={file}", "surface.collision=convex",
                                           f"surface.cache_dir={tmp_path / 'cache'}",
                                           "surface.convex_threshold=0.1"]).scenario.surface
    part = load_part(config)
    assert not part.convex
    pieces, cached = convex_pieces(config, part)
    assert not cached and len(pieces) > 1
    again, cached = convex_pieces(config, part)
    assert cached and all(np.array_equal(a[0], b[0]) for a, b in zip(pieces, again))
    # every piece is convex and together they hold the ring's volume (a decomposition, within coacd's tolerance)
    hulls = [trimesh.Trimesh(v, f).convex_hull for v, f in pieces]
    assert sum(h.volume for h in hulls) == pytest.approx(mug.volume, rel=0.15)


# ------------------------------------------------------------------------------- drawing


def _bounds(contact):
    setpoint = contact["setpoint_n"]
    assert contact["force_rms_error_n"] <= 0.10 * setpoint
    assert contact["force_max_error_n"] <= 0.50 * setpoint
    assert contact["coverage"] >= 0.99
    assert contact["longest_gap_mm"] <= 1.0
    assert contact["touchdowns"] == contact["liftoffs"] == contact["planned_touchdowns"]
    assert contact["surface_rms_mm"] <= 0.1


def _met_surface(collect, result, tip_radius):
    """The surface point the tip met on inked trace steps (see metrics/contact.py), from the raw chunks."""
    force = collect.stack("contact_force")
    on = trace_steps(result.plan, collect.stack("waypoint")) & (force >= 1.0)
    axis = np.array([quat_to_mat(q)[:, 2] for q in collect.stack("ee_quat")[on]])
    centre = collect.stack("ee_pos")[on] - tip_radius * axis
    return 2 * collect.stack("contact_pos")[on] - (centre - tip_radius * collect.stack("contact_normal")[on])


def _run(tmp_path, name, *overrides):
    collect = Collect()
    result = run_scenario(load_scenario(name, [*QUIET, *overrides]), tmp_path, progress=False,
                          extra_subscribers=[collect])
    assert result.outcome.ok, result.outcome.reason
    return result, collect


@pytest.mark.slow
def test_draw_on_a_sphere_mesh_within_the_issue_bounds_against_the_exact_sphere(tmp_path):
    scenario = load_scenario("draw-sphere").scenario
    mesh = trimesh.creation.icosphere(subdivisions=6, radius=scenario.surface.radius)
    file = _write(tmp_path, "sphere.stl", mesh)
    result, collect = _run(tmp_path, "draw-sphere", "surface.kind=mesh", f"surface.mesh={file}")
    contact = result.summary["contact"]
    _bounds(contact)
    assert contact["planned_touchdowns"] == 2  # the circle and the star
    met = _met_surface(collect, result, scenario.tool.tip_radius)
    gap = np.linalg.norm(met - np.asarray(scenario.surface.position), axis=1) - scenario.surface.radius
    assert len(gap) > 1000 and np.sqrt(np.mean(gap ** 2)) <= 1e-4


@pytest.mark.slow
def test_a_plan_2_mm_off_the_sphere_lays_no_ink(tmp_path):
    """The whole pressing plan 2 mm above the part: the planned spring compression (the press goes that far past
    the contact) plus 2 mm of stand-off. The sphere stays where it is: no contact, no ink."""
    scenario = load_scenario("draw-sphere").scenario
    press = float(Pen(scenario.tool).compression_for(scenario.control.contact_force, 1.0))  # the deepest press
    result, collect = _run(tmp_path, "draw-sphere", f"tool.standoff={press + 0.002}")
    assert result.summary["contact"]["touchdowns"] == 0 and result.summary["contact"]["ink_length_mm"] == 0.0
    assert np.all(collect.stack("contact_force") == 0.0)


@pytest.mark.slow
def test_text_wrapped_on_the_mug_within_the_bounds_and_reading_right_from_outside(tmp_path):
    result, collect = _run(tmp_path, "draw-mug")
    scenario = result.summary and load_scenario("draw-mug").scenario
    contact = result.summary["contact"]
    _bounds(contact)
    trace = result.summary["trace"]  # issue 22: the ink within 0.1 mm of the wrapped glyphs, the plan within 0.05
    assert trace["max_mm"] <= 0.1 and trace["plan_max_mm"] <= 0.05
    centre, radius = np.asarray(scenario.surface.position), scenario.surface.radius
    met = _met_surface(collect, result, scenario.tool.tip_radius)
    gap = np.linalg.norm((met - centre)[:, :2], axis=1) - radius  # against the exact cylinder, not its mesh
    assert len(gap) > 1000 and np.sqrt(np.mean(gap ** 2)) <= 1e-4
    # ink.png against the text's own strokes, both in the text's (u, v) plane: the ink pixels, shifted so their
    # box's centre is the strokes', lie on the strokes; mirrored, they do not
    mapping = scenario.mapping
    axes = np.array([mapping.u_axis, mapping.v_axis])
    strokes = [(np.asarray(p) - mapping.origin) @ axes.T for p in build_strokes(scenario).traces]
    ink = cv2.imread(str(tmp_path / "ink.png"), cv2.IMREAD_UNCHANGED)
    rows, cols = np.nonzero(ink[:, :, 3])
    pixel = scenario.tool.ink_pixel
    drawn = np.column_stack([cols, rows]) * pixel  # column along u, row along v (record/ink.py)
    reference = np.vstack(strokes)

    def middle(points):
        return (points.min(axis=0) + points.max(axis=0)) / 2

    def worst(points):  # aligned by their boxes' centres (the ink line's width spreads both sides alike)
        shifted = points - middle(points) + middle(reference)
        return point_polyline_distance(shifted, strokes, [False] * len(strokes)).max()

    assert worst(drawn) <= 0.0008
    assert worst(drawn * [-1.0, 1.0]) > 0.003


@pytest.mark.slow
def test_draw_membrane_on_the_fixed_surface_within_the_issue_bounds_against_the_analytic_membrane(tmp_path):
    """draw-membrane as it ships: the tip on the solid under the membrane as fixed convex pieces (the default,
    nothing moves), within the issue's figures; the surface the tip met, from the raw contacts, against the
    analytic membrane's height straight below it (the MATLAB membrane's own series, not the pieces)."""
    from sawyer_trace.surface.geometry import surface_height

    scenario = load_scenario("draw-membrane").scenario
    assert scenario.tool.surface_contact == "pieces"
    result, collect = _run(tmp_path, "draw-membrane")
    assert collect.context.model.nmocap == 0  # no patch: the surface does not move to meet the pen
    contact = result.summary["contact"]
    _bounds(contact)
    assert contact["planned_touchdowns"] == 6  # the six segments of num_samples = 6
    # issue 22: the ink within 0.1 mm of the line drawn on the surface (measured 0.089 mm, where a stroke climbs
    # from the floor onto the membrane and the tip sphere cannot reach into the crease)
    assert result.summary["trace"]["max_mm"] <= 0.1
    met = _met_surface(collect, result, scenario.tool.tip_radius)
    gap = met[:, 2] - surface_height(result.plan.task_path.reference)(met[:, 0], met[:, 1])
    assert len(gap) > 10000 and np.sqrt(np.mean(gap ** 2)) <= 1e-4


@pytest.mark.slow
def test_a_plan_2_mm_off_the_membrane_lays_no_ink(tmp_path):
    """The 10 cm membrane variant with its whole press planned 2 mm above the surface: the fixed pieces stay
    where the membrane is (none reaches up to the pen): no contact, no ink."""
    small = ["source.membrane.box_min=[0.55, -0.05, 0.2]", "source.membrane.box_max=[0.65, 0.05, 0.212]",
             "source.membrane.num_samples=4"]
    scenario = load_scenario("draw-membrane", small).scenario
    press = float(Pen(scenario.tool).compression_for(scenario.control.contact_force, 1.0))
    result, collect = _run(tmp_path, "draw-membrane", *small, f"tool.standoff={press + 0.002}")
    assert result.summary["contact"]["touchdowns"] == 0 and result.summary["contact"]["ink_length_mm"] == 0.0
    assert np.all(collect.stack("contact_force") == 0.0)


# ------------------------------------------------------------------------------- in the scene


def test_the_part_is_a_collision_body_with_the_pen_and_an_entity_of_scene():
    from foxglove.messages import (
        Color,
        Point3,
        Pose,
        Quaternion,
        SceneEntity,
        SpherePrimitive,
        Timestamp,
        TriangleListPrimitive,
        Vector3,
    )

    from sawyer_trace.record.scene_update import part_entity
    from sawyer_trace.world import PART

    def head(ns):
        return {"timestamp": Timestamp(sec=0, nsec=ns), "frame_id": "world", "id": "surface/part"}

    model = prepare_run(load_scenario("draw-sphere", QUIET)).plant.model
    g = model.geom(PART).id
    assert model.geom_contype[g] and model.geom_type[g] == mujoco_sphere()
    centre, radius = load_scenario("draw-sphere").scenario.surface.position, 0.15
    sdk = SceneEntity(**head(0), spheres=[SpherePrimitive(
        pose=Pose(position=Vector3(x=centre[0], y=centre[1], z=centre[2]), orientation=Quaternion(x=0, y=0, z=0, w=1)),
        size=Vector3(x=2 * radius, y=2 * radius, z=2 * radius), color=_colour(model, g, Color))])
    assert part_entity(model, 0) == sdk.encode()
    mug = prepare_run(load_scenario("draw-mug", QUIET)).plant.model  # the generated mesh, collided as its hull
    g = mug.geom(PART).id
    assert mug.geom_contype[g] and mug.geom_type[g] == mujoco_mesh()
    part = load_part(load_scenario("draw-mug").scenario.surface)
    mesh = int(mug.geom_dataid[g])
    v0, nv = int(mug.mesh_vertadr[mesh]), int(mug.mesh_vertnum[mesh])
    f0, nf = int(mug.mesh_faceadr[mesh]), int(mug.mesh_facenum[mesh])
    vertices, faces = mug.mesh_vert[v0:v0 + nv], mug.mesh_face[f0:f0 + nf]
    # the compiled mesh (MuJoCo recentres it) placed by the geom's pose is the part's mesh placed in the world
    data_pos, data_quat = _geom_world_pose(mug, g)
    world = vertices @ quat_to_mat(data_quat).T + data_pos
    placed = part.vertices @ part.rotation.T + part.position
    assert np.abs(np.sort(world, axis=0) - np.sort(placed, axis=0)).max() < 1e-7  # MuJoCo keeps float32
    sdk = SceneEntity(**head(0), triangles=[TriangleListPrimitive(
        pose=Pose(position=Vector3(x=data_pos[0], y=data_pos[1], z=data_pos[2]),
                  orientation=Quaternion(w=data_quat[0], x=data_quat[1], y=data_quat[2], z=data_quat[3])),
        points=[Point3(x=float(x), y=float(y), z=float(z)) for x, y, z in vertices], color=_colour(mug, g, Color),
        indices=[int(i) for i in faces.ravel()])])
    assert part_entity(mug, 0) == sdk.encode()


def mujoco_sphere():
    import mujoco

    return int(mujoco.mjtGeom.mjGEOM_SPHERE)


def mujoco_mesh():
    import mujoco

    return int(mujoco.mjtGeom.mjGEOM_MESH)


def _colour(model, g, Color):
    r, gr, b, a = (float(c) for c in model.geom_rgba[g])
    return Color(r=r, g=gr, b=b, a=a)


def _geom_world_pose(model, g):
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, data.geom_xmat[g])
    return data.geom_xpos[g].copy(), quat


def test_the_solid_under_a_height_grid_is_closed_and_holds_the_volume_under_it():
    from sawyer_trace.world import height_solid

    gx, gy = np.meshgrid(np.linspace(0.0, 0.1, 21), np.linspace(-0.05, 0.05, 11))
    gz = 0.2 + 0.05 * gx + 0.02 * gy  # a plane: the grid's triangles hold it exactly
    vertices, faces = height_solid(gx, gy, gz, depth=0.01)
    solid = trimesh.Trimesh(vertices, faces, process=False)
    assert solid.is_watertight and solid.is_winding_consistent and solid.volume > 0
    floor = gz.min() - 0.01
    exact = 0.1 * 0.1 * (0.2 + 0.05 * 0.05 + 0.02 * 0.0 - floor)  # mean height over the square times its area
    assert solid.volume == pytest.approx(exact, rel=1e-9)


def _membrane_pieces(piece_size):
    """A bare model of the 10 cm membrane variant as convex pieces, with its reference."""
    import mujoco

    from sawyer_trace.paths.membrane import membrane_segments
    from sawyer_trace.scenario import MembraneConfig
    from sawyer_trace.world import add_height_pieces

    config = MembraneConfig(num_samples=4, box_min=(0.55, -0.05, 0.2), box_max=(0.65, 0.05, 0.212))
    _, reference = membrane_segments(config)
    spec = mujoco.MjSpec()
    count = add_height_pieces(spec, reference, piece_size)
    return spec.compile(), reference, count


def surface_height_at(reference, x, y):
    from sawyer_trace.surface.geometry import surface_height

    return surface_height(reference)(np.array([x]), np.array([y]))[0]


def _ray_heights(model, xs, ys):
    """Where a ray straight down from above meets the model's collision geoms (group 3), at points (xs, ys)."""
    import mujoco

    model.geom_rgba[:, 3] = 1.0  # rays pass through what is not seen
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    groups = np.array([0, 0, 0, 1, 0, 0], dtype=np.uint8)
    hit = np.zeros(1, dtype=np.int32)
    out = np.empty(len(xs))
    for k, (x, y) in enumerate(zip(xs, ys)):
        out[k] = 0.3 - mujoco.mj_ray(model, data, np.array([x, y, 0.3]), np.array([0.0, 0.0, -1.0]), groups, 1, -1,
                                     hit)
    return out


def test_the_membrane_as_convex_pieces_lies_on_the_analytic_surface_and_joins_without_steps():
    """tool.surface_contact = "pieces": MuJoCo's own rays onto the compiled pieces against the analytic membrane
    (every 1 mm over the box), and across every seam no step."""
    from sawyer_trace.surface.geometry import surface_height

    model, reference, count = _membrane_pieces(0.005)
    assert count == 300 and model.nbody == 2  # 20 x 20 cells of 5 mm, the missing quadrant left to the floor box
    assert model.nmocap == 0  # nothing moves: no patch
    xs, ys = np.meshgrid(np.arange(0.5505, 0.6496, 0.001), np.arange(-0.0495, 0.0496, 0.001))
    xs, ys = xs.ravel(), ys.ravel()
    gap = _ray_heights(model, xs, ys) - surface_height(reference)(xs, ys)
    # measured 0.024 mm RMS, 99th percentile 0.086 mm; the hull of a cell's samples bridges a saddle by up to
    # 0.15 mm away from the re-entrant corner, 0.39 mm at its cusp
    assert np.sqrt(np.mean(gap ** 2)) < 0.03e-3 and np.percentile(np.abs(gap), 99) < 0.1e-3
    assert np.abs(gap[np.hypot(xs - 0.6, ys) > 0.005]).max() < 0.2e-3
    floor = (xs > 0.6) & (ys < 0.0)  # the L's missing quadrant: the floor box's top, exactly
    assert np.abs(gap[floor]).max() < 1e-9
    seams = np.linspace(0.55, 0.65, 21)[1:-1]  # cell edges along x, crossed at y = 0.02 (inside the L)
    before = _ray_heights(model, seams - 1e-7, np.full(len(seams), 0.02))
    after = _ray_heights(model, seams + 1e-7, np.full(len(seams), 0.02))
    assert np.abs(after - before).max() < 1e-6  # the slope times 0.2 µm: no step where two pieces meet


def test_the_tip_meets_the_membrane_pieces_with_their_impedance_and_the_tools_friction():
    """surface.piece_solimp (not the tip's tool.solimp) is what MuJoCo solves a tip's contact with a piece with;
    friction and solref stay the tool's."""
    import mujoco

    from sawyer_trace.paths.membrane import membrane_segments
    from sawyer_trace.scenario import MembraneConfig
    from sawyer_trace.surface import CONTACT_BIT
    from sawyer_trace.world import add_height_pieces, piece_contact

    scenario = load_scenario("draw-membrane", ["surface.piece_solimp=[0.7, 0.98, 0.0002, 0.5, 2]",
                                               "tool.friction=0.2", "tool.solref=[0.012, 0.8]"]).scenario
    _, reference = membrane_segments(MembraneConfig(num_samples=4, box_min=(0.55, -0.05, 0.2),
                                                    box_max=(0.65, 0.05, 0.212)))
    spec = mujoco.MjSpec()
    add_height_pieces(spec, reference, 0.01, piece_contact(scenario))
    ball = spec.worldbody.add_body(pos=[0.575, -0.025, 0.3])  # over the L, on the surface after the fall below
    ball.add_freejoint()
    ball.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.0005, 0, 0], priority=1, solimp=[0.9, 0.9, 0.001, 0.5, 2],
                  solref=[0.02, 1.0], friction=[0.9, 0.005, 0.0001], condim=3, contype=CONTACT_BIT,
                  conaffinity=CONTACT_BIT, mass=0.001)
    model = spec.compile()
    data = mujoco.MjData(model)
    height = float(surface_height_at(reference, 0.575, -0.025))
    data.qpos[2] = height + 0.0004  # the ball 0.1 mm into the surface
    mujoco.mj_forward(model, data)
    assert data.ncon >= 1
    for contact in data.contact[:data.ncon]:
        assert np.allclose(contact.solimp, [0.7, 0.98, 0.0002, 0.5, 2])
        assert np.allclose(contact.solref, [0.012, 0.8]) and contact.friction[0] == pytest.approx(0.2)


def test_a_part_on_a_table_stands_on_its_top_face_and_the_table_touches_nothing():
    import mujoco

    from sawyer_trace.world import TABLE, add_part

    scenario = load_scenario("draw-mug").scenario
    assert scenario.surface.table
    spec = mujoco.MjSpec()
    add_part(spec, scenario, pen=True)
    model = spec.compile()
    top = model.geom(TABLE)
    bottom = scenario.surface.position[2] - scenario.surface.length / 2  # the mug stands upright
    assert top.pos[2] + top.size[2] == pytest.approx(bottom, abs=1e-12)
    assert abs(top.pos[0] - scenario.surface.position[0]) < 1e-9 and top.size[0] > scenario.surface.radius
    tables = [g for g in range(model.ngeom) if model.geom(g).name.startswith(TABLE)]
    assert len(tables) == 5 and all(model.geom_contype[g] == 0 == model.geom_conaffinity[g] for g in tables)


def test_the_strokes_run_along_the_middle_of_pieces_whose_tops_keep_within_the_tolerance():
    """surface.piece_tolerance: on the 10 cm membrane with four strokes along x, every piece a stroke runs over
    has the stroke on its middle line (no seam along a stroke), and MuJoCo's rays down each stroke's line onto
    the compiled pieces meet the analytic membrane within the tolerance (measured 0.009 mm; whole 1 cm cells 0.55 mm
    off, near the re-entrant corner)."""
    import mujoco

    from sawyer_trace.paths.membrane import membrane_segments
    from sawyer_trace.scenario import MembraneConfig
    from sawyer_trace.surface.geometry import surface_height
    from sawyer_trace.world import add_height_pieces

    config = MembraneConfig(num_samples=4, box_min=(0.55, -0.05, 0.2), box_max=(0.65, 0.05, 0.212),
                            side_margin=0.005)
    segments, reference = membrane_segments(config)
    strokes = [float(s[0, 1]) for s in segments]
    assert np.allclose(strokes, np.linspace(-0.045, 0.045, 4))
    height = surface_height(reference)
    gaps = {}
    for tolerance in (np.inf, 1e-5):
        spec = mujoco.MjSpec()
        count = add_height_pieces(spec, reference, 0.01, strokes=strokes, tolerance=tolerance)
        model = spec.compile()
        for g in range(model.ngeom):
            if model.geom(g).name.startswith("surface:piece:"):
                mesh = model.geom_dataid[g]
                v = model.mesh_vert[model.mesh_vertadr[mesh]:model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
                lo, hi = v[:, 1].min(), v[:, 1].max()
                for y in strokes:
                    if lo < y < hi:
                        assert abs((lo + hi) / 2 - y) < 1e-9  # the stroke on the piece's middle line
        xs = np.concatenate([np.linspace(0.5505, 0.6495, 991)] * len(strokes))
        ys = np.repeat(strokes, 991)
        gaps[tolerance] = (count, np.abs(_ray_heights(model, xs, ys) - height(xs, ys)).max())
    assert gaps[np.inf][1] > 5e-5  # whole cells bridge the membrane's saddles
    assert gaps[1e-5][1] < 1.5e-5 and gaps[1e-5][0] > gaps[np.inf][0]
