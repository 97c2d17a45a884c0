"""Benchmark: how a sliding pen tip meets a fixed curved surface in MuJoCo, for each collision representation
(issue 25; figures in docs/drawing.md and docs/benchmarks.md).

A rig, not the robot: a 0.5 mm tip sphere (the pen's contact parameters) on three slide joints, x and y held
by stiff position actuators along a closed path, z pushed down with 2 N; 4 s at 1 ms. Printed per case: the
tip's depth against the true surface (median, and the RMS and max of its deviation from the median), the
normal force (mean, spread, range), the contacts per step, the largest angle between a contact normal and the
true normal, and steps/s.

    python scripts/bench_surfaces.py sphere,cylinder prim,mesh,margin,sdf     # R = 0.1 m sphere, cylinder
    python scripts/bench_surfaces.py mug prim,hull,coacd,sdf                 # a hollow mug lying on its side

prim: the MuJoCo primitive; mesh: a fine mesh (its convex hull); margin: the same with margin 1 mm; sdf: the
mesh's octree SDF (needsdf); hull/coacd on the mug: the ring's convex hull / its coacd pieces (threshold 0.05).

Issue 25, second session: ``pieces`` (the membrane's ``tool.surface_contact = "pieces"``,
:func:`sawyer_trace.world.height_pieces`): the sphere's top (the 10 cm square around its pole) as a height
function tiled by convex pieces at most PIECE m wide (``sawyer_trace.world`` default 1 cm; a third argument
overrides it), and the ``flat`` shape (a 10 cm square board: prim, the box; pieces, the same tiled):

    python scripts/bench_surfaces.py flat,sphere prim,pieces [PIECE]
"""

import sys
import time

import coacd
import mujoco
import numpy as np
import trimesh

R = 0.1
r = 0.0005
F = 2.0


def add_tip(s, w):
    """The pen's tip as a ball of radius r on three slide joints: x, y held on a stiff spring-damper to the
    commanded point, z pushed down by the commanded force."""
    b = w.add_body(name="p", pos=[0, 0, 0])
    for i, ax in enumerate("xyz"):
        a = [0, 0, 0]
        a[i] = 1
        b.add_joint(name=ax, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=a)
    b.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[r, 0, 0],
        mass=0.02,
        friction=[0.3, 0.005, 0.0001],
        solref=[0.01, 0.7],
        solimp=[0.9, 0.9, 0.001, 0.5, 2],
        priority=1,
        condim=3,
    )
    for ax in "xy":
        s.add_actuator(
            target=ax,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gainprm=[2000] + [0] * 9,
            biasprm=[0, -2000, -60] + [0] * 7,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
        )
    s.add_actuator(target="z", trntype=mujoco.mjtTrn.mjTRN_JOINT)


def slide(model, data, xy, distance):
    """Step the rig with the tip commanded along ``xy`` (n, 2) and pressed with F. Past the first 0.5 s, per
    step: the tip's distance from the true surface and ``distance(qpos)`` -> (distance, true normal), the
    normal force, the contact count, the angle (deg) between the last contact's normal and the true one, and
    the tip's lag behind the commanded point. Returns those as arrays/lists and the steps per second."""
    err, fn, ncon, ang_err, lag = [], [], [], [], []
    f = np.zeros(6)
    wall = time.perf_counter()
    for k in range(len(xy)):
        data.ctrl[:] = [xy[k, 0], xy[k, 1], -F]
        mujoco.mj_step(model, data)
        c = data.qpos.copy()
        d, nt = distance(c)
        tot = 0.0
        nn = None
        for i in range(data.ncon):
            mujoco.mj_contactForce(model, data, i, f)
            tot += f[0]
            nn = data.contact[i].frame[:3]
        if k > 500:
            err.append(d)
            fn.append(tot)
            ncon.append(data.ncon)
            lag.append(np.hypot(*(c[:2] - xy[k])))
            if nn is not None:
                ang_err.append(np.degrees(np.arccos(min(1, abs(nn @ nt)))))
    wall = time.perf_counter() - wall
    return np.array(err), np.array(fn), np.array(ncon), ang_err, lag, len(xy) / wall


def pieces_of(spec, body, height, centre, piece):
    """The surface ``z = height(x, y)`` over the 10 cm square around ``centre`` as the membrane's convex pieces."""
    import sawyer_trace.model  # noqa: F401  (sawyer_trace.world is imported through the model package)
    from sawyer_trace.world import height_pieces

    x, y = (centre[0] - 0.05, centre[0] + 0.05), (centre[1] - 0.05, centre[1] + 0.05)
    corners = height(np.array([x[0], x[1], x[0], x[1]]), np.array([y[0], y[0], y[1], y[1]]))
    floor = float(np.min(corners)) - 0.001  # below the whole square: every cell a piece
    for i, points in enumerate(height_pieces(height, x, y, piece, floor)):
        mesh = spec.add_mesh(name=f"piece{i}")
        mesh.uservert = points.ravel().tolist()
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"piece{i}")


def build(rep, shape):
    s = mujoco.MjSpec()
    s.option.timestep = 0.001
    s.option.gravity = [0, 0, 0]
    s.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    w = s.worldbody
    C = np.array([0.6, 0, 0.1])
    piece = float(sys.argv[3]) if len(sys.argv) > 3 and rep == "pieces" else 0.01
    if shape == "flat":
        if rep == "prim":
            w.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.05, 0.005], pos=[C[0], C[1], C[2] + R - 0.005])
        else:
            pieces_of(s, w.add_body(name="pieces"), lambda x, y: np.full(np.shape(x), C[2] + R), C, piece)
        add_tip(s, w)
        s.compile()
        return s, C
    if shape == "sphere" and rep == "pieces":
        pieces_of(s, w.add_body(name="pieces"),
                  lambda x, y: C[2] + np.sqrt(R**2 - (np.asarray(x) - C[0]) ** 2 - (np.asarray(y) - C[1]) ** 2), C,
                  piece)
        add_tip(s, w)
        s.compile()
        return s, C
    if shape == "sphere":
        if rep == "prim":
            w.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[R, 0, 0], pos=C.tolist())
        else:
            tm = trimesh.creation.icosphere(subdivisions=6, radius=R)
    else:  # cylinder axis along x, length 0.2
        if rep == "prim":
            w.add_geom(
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[R, 0.1, 0],
                pos=C.tolist(),
                quat=[np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0],
            )
        else:
            tm = trimesh.creation.cylinder(radius=R, height=0.2, sections=512)
            tm.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    if rep != "prim":
        m = s.add_mesh(name="m")
        m.uservert = tm.vertices.ravel().tolist()
        m.userface = tm.faces.ravel().tolist()
        if rep == "sdf":
            m.needsdf = True
            m.octree_maxdepth = int(sys.argv[3]) if len(sys.argv) > 3 else 8
            g = w.add_geom(type=mujoco.mjtGeom.mjGEOM_SDF, meshname="m", pos=C.tolist())
        else:
            g = w.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="m", pos=C.tolist())
            if rep == "margin":
                g.margin = 0.001
    add_tip(s, w)
    s.compile()
    return s, C


def run(rep, shape):
    if shape == "mug":
        return run_mug(rep)
    s, C = build(rep, shape)
    model = s.compile()
    data = mujoco.MjData(model)
    # path: circle radius 3 cm in xy about the top (sphere); for cylinder a line along x plus sideways arc
    T = 4.0
    n = int(T / 0.001)
    t = np.arange(n) * 0.001
    if shape in ("sphere", "flat"):
        ang = 2 * np.pi * t / T
        xy = np.c_[C[0] + 0.03 * np.cos(ang), C[1] + 0.03 * np.sin(ang)]
    else:
        ang = 2 * np.pi * t / T
        xy = np.c_[C[0] + 0.05 * np.sin(ang), C[1] + 0.04 * np.sin(2 * ang)]

    def zs(x, y):
        if shape == "flat":
            return C[2] + R
        if shape == "sphere":
            return C[2] + np.sqrt(R**2 - (x - C[0]) ** 2 - (y - C[1]) ** 2)
        return C[2] + np.sqrt(R**2 - (y - C[1]) ** 2)

    data.qpos[:] = [xy[0, 0], xy[0, 1], zs(*xy[0]) + r]
    mujoco.mj_forward(model, data)

    def distance(c):
        if shape == "flat":
            return c[2] - C[2] - R - r, np.array([0.0, 0.0, 1.0])
        v = c - C
        if shape != "sphere":
            v[0] = 0  # the cylinder's axis is along x
        return np.linalg.norm(v) - R - r, v / np.linalg.norm(v)

    err, fn, ncon, ang_err, _, steps_per_s = slide(model, data, xy, distance)
    print(
        f"{shape:8s} {rep:7s} depth median {np.median(err) * 1e3:7.4f} mm; dev rms {np.std(err) * 1e3:.4f} max {np.abs(err - np.median(err)).max() * 1e3:.4f} mm; "  # noqa: E501
        f"N mean {fn.mean():.3f} std {fn.std():.3f} min {fn.min():.3f} max {fn.max():.3f}; ncon max {max(ncon)} zero {sum(np.array(ncon) == 0)}; normal err max {max(ang_err):.2f} deg; {steps_per_s:.0f} steps/s"  # noqa: E501
    )


def annulus(R=0.04, wall=0.004, H=0.1, n=256):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ro, ri = R, R - wall
    V = []
    for z in (0, H):
        V += [[ro * np.cos(t), ro * np.sin(t), z] for t in a]
    for z in (wall, H):
        V += [[ri * np.cos(t), ri * np.sin(t), z] for t in a]
    V += [[0, 0, 0], [0, 0, wall]]
    V = np.array(V)
    F = []
    O0, O1, I0, I1 = 0, n, 2 * n, 3 * n
    cb, cw = 4 * n, 4 * n + 1
    for i in range(n):
        j = (i + 1) % n
        F += [[O0 + i, O0 + j, O1 + j], [O0 + i, O1 + j, O1 + i]]  # outer wall
        F += [[I0 + i, I1 + j, I0 + j], [I0 + i, I1 + i, I1 + j]]  # inner wall (facing in)
        F += [[O1 + i, O1 + j, I1 + j], [O1 + i, I1 + j, I1 + i]]  # rim
        F += [[cb, O0 + j, O0 + i]]  # bottom
        F += [[cw, I0 + i, I0 + j]]  # inner floor
    return trimesh.Trimesh(V, np.array(F), process=True)


def run_mug(rep):
    Rm = 0.04
    m = annulus()
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))  # axis along x
    parts = coacd.run_coacd(coacd.Mesh(m.vertices, m.faces), threshold=0.05) if rep == "coacd" else []

    def build(rep):
        s = mujoco.MjSpec()
        s.option.timestep = 0.001
        s.option.gravity = [0, 0, 0]
        s.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        w = s.worldbody
        C = np.array([0.6, 0, 0.1])
        if rep == "coacd":
            for i, (v, f) in enumerate(parts):
                mm = s.add_mesh(name=f"m{i}")
                mm.uservert = np.asarray(v).ravel().tolist()
                mm.userface = np.asarray(f).ravel().tolist()
                w.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"m{i}", pos=(C - [0.05, 0, 0]).tolist())
        elif rep == "prim":
            w.add_geom(
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[Rm, 0.05, 0],
                pos=C.tolist(),
                quat=[np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0],
            )
        elif rep == "hull":
            mm = s.add_mesh(name="m")
            mm.uservert = m.vertices.ravel().tolist()
            mm.userface = m.faces.ravel().tolist()
            w.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="m", pos=(C - [0.05, 0, 0]).tolist())
        else:
            mm = s.add_mesh(name="m")
            mm.uservert = m.vertices.ravel().tolist()
            mm.userface = m.faces.ravel().tolist()
            mm.needsdf = True
            mm.octree_maxdepth = 8
            w.add_geom(type=mujoco.mjtGeom.mjGEOM_SDF, meshname="m", pos=(C - [0.05, 0, 0]).tolist())
        add_tip(s, w)
        return s.compile(), C

    model, C = build(rep)
    data = mujoco.MjData(model)
    T = 4.0
    n = int(T / 0.001)
    t = np.arange(n) * 0.001
    ang = 2 * np.pi * t / T
    xy = np.c_[C[0] + 0.03 * np.sin(ang), C[1] + 0.025 * np.sin(2 * ang)]
    data.qpos[:] = [xy[0, 0], xy[0, 1], C[2] + np.sqrt(Rm**2 - (xy[0, 1] - C[1]) ** 2) + r]
    mujoco.mj_forward(model, data)

    def distance(c):
        v = c - C
        v[0] = 0  # the mug's axis is along x
        return np.linalg.norm(v) - Rm - r, v / np.linalg.norm(v)

    err, fn, nc, _, lat, steps_per_s = slide(model, data, xy, distance)
    print(
        f"mug {rep}: {len(parts) if rep == 'coacd' else 1} geoms; depth median {np.median(err) * 1e3:.4f} mm dev rms {np.std(err) * 1e3:.4f} max {np.abs(err - np.median(err)).max() * 1e3:.4f}; N mean {fn.mean():.3f} std {fn.std():.3f} min {fn.min():.3f} max {fn.max():.3f}; ncon max {nc.max()} zero-steps {int((nc == 0).sum())}; xy lag max {max(lat) * 1e3:.3f} mm; {steps_per_s:.0f} steps/s"  # noqa: E501
    )


if __name__ == "__main__":
    for shape in sys.argv[1].split(","):
        for rep in sys.argv[2].split(","):
            try:
                run(rep, shape)
            except Exception as e:  # a representation MuJoCo refuses is a result too
                print(shape, rep, "FAILED", e)
