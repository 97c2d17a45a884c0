"""The pen: a felt-tip pen in a spring-loaded holder at the ``right_hand`` frame, and how it is planned and fed forward.

Geometry (tool frame = the ``right_hand`` site frame, z along the tool axis, pointing from the flange to the tip):

* the **holder**, a cylinder rigid with the last link (``right_l6``) from the flange to ``holder_length``;
* the **pen**, a body on a slide joint ``pen:slide`` along the tool axis (positive = pushed into the holder),
  range ``[0, travel]``; a capsule barrel (visual) and the **tip**, a sphere of ``tip_radius`` whose lowest
  point (the site ``pen:tip``) is ``length`` from the flange with the spring at its stop. The tip is the only
  part that collides, and only with the drawing surface (contact bit 2, :data:`~sawyer_trace.surface.CONTACT_BIT`);
* the **spring**: force ``preload + stiffness * c`` at compression ``c`` (a joint spring with its reference
  at ``-preload / stiffness``), viscous ``damping``; the stop at ``c = 0`` is the joint limit.

``pen:tip_rest`` is the tip's lowest point with the spring at its stop, rigid with ``right_l6``: the frame the
IK and the trajectory plan, so the arm joints stay the only planned joints.

Planning a press (:func:`contact_path`): for a contact point ``p`` with surface normal ``n`` and the pen axis
``a`` (unit, from the tip into the holder), the tip sphere touches ``p`` when its centre is at ``p + r n``, i.e.
its lowest point at ``p + r (n − a)``. A normal force ``N`` with sliding friction ``μ`` against the motion
direction ``v̂`` needs the axial force ``S = N (n·a − μ v̂·a)``; the spring gives it at the compression
``c = (S − preload − m g a_z) / k`` (the pen's weight ``m g`` helps when it points down). The rest tip is
planned ``c`` past the contact along ``−a``; touch-down and lift-off are rest-to-rest moves of
``ramp_time`` from ``c = 0`` (just touching) to ``c``, so the force ramps smoothly (no impact).

Feed-forward (:class:`ContactFeedforward`): at every feed-forward knot the rest tip of the reference
configuration gives the planned compression (its depth past the surface), hence the expected contact force
``f = N n − μ N v̂``; the arm torques get ``−Jᵀ f`` (J the Jacobian of the tip point) on top of the inverse
dynamics, which runs with the pen at that compression.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import mujoco
import numpy as np

from sawyer_trace.kinematics import hinge_chain, site_poses
from sawyer_trace.model import Robot
from sawyer_trace.pathtypes import Kind, TaskPath
from sawyer_trace.rotations import matrices_to_quats, quat_to_mat
from sawyer_trace.scenario import ControlConfig, ToolConfig
from sawyer_trace.surface import CONTACT_BIT
from sawyer_trace.surface.choose import Surface

#: Names of the pen's elements in the model.
SLIDE_JOINT = "pen:slide"
PEN_BODY = "pen"
TIP_GEOM = "pen:tip"
TIP_SITE = "pen:tip"
REST_SITE = "pen:tip_rest"
TOUCH_SITE = "pen:touch"
TOUCH_SENSOR = "pen:force"
CONTACT_SENSOR = "pen:contact"
SLIDE_SENSOR = "pen:compression"
GRAVITY = 9.81
#: The touch-down and lift-off ramps start and end with the tip this far clear of the surface (m): the pen's
#: preload (a step from 0 to preload + weight the instant the pen leaves its stop) is crossed mid-ramp.
CLEARANCE = 0.0005
#: The expected friction force of the feed-forward grows linearly from 0 at rest to mu N at this tip speed (m/s).
FRICTION_TAPER = 0.01
GEOM_GROUP_TOOL = 1


@dataclass(frozen=True)
class Pen:
    """The pen's parameters (a :class:`~sawyer_trace.scenario.ToolConfig`) and the force ↔ compression law."""

    config: ToolConfig

    def compression_for(self, axial, axis_z) -> np.ndarray:
        """Compression (m) at which the spring balances the axial contact force ``axial`` (N), the pen's weight
        helping by ``m g a_z`` (``axis_z``: world z of the axis from the tip into the holder); 0 where the force
        is below what the stop already holds, at most ``travel``."""
        cfg = self.config
        c = (np.asarray(axial, dtype=float) - cfg.preload - cfg.pen_mass * GRAVITY * np.asarray(axis_z)) / cfg.stiffness
        return np.clip(c, 0.0, cfg.travel)

    def axial_for(self, normal_force, n_dot_a, v_dot_a) -> np.ndarray:
        """Axial force (N) that gives the normal force ``normal_force`` with friction sliding along v̂."""
        return np.asarray(normal_force) * (np.asarray(n_dot_a) - self.config.friction * np.asarray(v_dot_a))

    def normal_for_compression(self, compression, axis_z, n_dot_a, v_dot_a) -> np.ndarray:
        """Inverse of the plan: normal force (N) of a contact at this compression (m); 0 where not compressed."""
        cfg = self.config
        c = np.asarray(compression, dtype=float)
        axial = cfg.preload + cfg.stiffness * c + cfg.pen_mass * GRAVITY * np.asarray(axis_z)
        denom = np.maximum(np.asarray(n_dot_a) - cfg.friction * np.asarray(v_dot_a), 1e-3)
        return np.where(c > 0, axial / denom, 0.0)


# ------------------------------------------------------------------------------- the model


def _ee_frame(spec: mujoco.MjSpec, ee_site: str):
    site = spec.site(ee_site)
    if site is None:
        raise ValueError(f"the robot has no site {ee_site!r} to hold the pen")
    return site, site.parent


def add_rest_site(spec: mujoco.MjSpec, ee_site: str, config: ToolConfig) -> None:
    """Add ``pen:tip_rest`` (the tip with the spring at its stop) on the end-effector's body."""
    site, body = _ee_frame(spec, ee_site)
    rot = quat_to_mat(site.quat, normalize=False)
    pos = np.asarray(site.pos, dtype=float) + rot @ np.array([0.0, 0.0, config.length])
    body.add_site(name=REST_SITE, pos=pos.tolist(), quat=list(site.quat), group=4)


def add_pen(spec: mujoco.MjSpec, ee_site: str, config: ToolConfig) -> None:
    """Add the holder, the sliding pen, its spring and its tip to ``spec`` (see the module docstring)."""
    site, body = _ee_frame(spec, ee_site)
    # elliptic friction cones: the normal force's softness does not depend on the friction coefficient (a
    # pyramidal cone's facets scale its regularisation by mu^2, which makes a frictionless contact rigid)
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = config.impratio
    if spec.site(REST_SITE) is None:
        add_rest_site(spec, ee_site, config)
    quat = list(site.quat)
    rot = quat_to_mat(site.quat, normalize=False)
    origin = np.asarray(site.pos, dtype=float)

    def at(z: float) -> list[float]:
        return (origin + rot @ np.array([0.0, 0.0, z])).tolist()

    no_contact = {"contype": 0, "conaffinity": 0, "group": GEOM_GROUP_TOOL}
    holder = body.add_geom(name="pen:holder", type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=at(config.holder_length / 2),
                           quat=quat, size=[config.holder_radius, config.holder_length / 2, 0],
                           rgba=[0.25, 0.27, 0.3, 1.0], **no_contact)
    holder.mass = config.holder_mass
    r = config.tip_radius
    pen = body.add_body(name=PEN_BODY, pos=origin.tolist(), quat=quat)
    spring_ref = -config.preload / config.stiffness
    pen.add_joint(name=SLIDE_JOINT, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, -1], range=[0, config.travel],
                  limited=mujoco.mjtLimited.mjLIMITED_TRUE, stiffness=[config.stiffness, 0, 0], springref=spring_ref,
                  damping=[config.damping, 0, 0], solref_limit=[0.002, 1.0], armature=0.0)
    barrel_from = config.holder_length * 0.3
    barrel_to = config.length - 2 * r - 0.004
    barrel = pen.add_geom(name="pen:barrel", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                          fromto=[0, 0, barrel_from, 0, 0, barrel_to], size=[config.pen_radius, 0, 0],
                          rgba=[0.1, 0.2, 0.75, 1.0], **no_contact)
    barrel.mass = config.pen_mass * 0.95
    cone = pen.add_geom(name="pen:cone", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                        fromto=[0, 0, barrel_to, 0, 0, config.length - r], size=[max(r, 0.0008), 0, 0],
                        rgba=[0.05, 0.05, 0.1, 1.0], **no_contact)
    cone.mass = config.pen_mass * 0.04
    tip = pen.add_geom(name=TIP_GEOM, type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=[0, 0, config.length - r],
                       size=[r, 0, 0], rgba=[0.05, 0.05, 0.1, 1.0], contype=CONTACT_BIT, conaffinity=CONTACT_BIT,
                       condim=3 if config.friction > 0 else 1, group=GEOM_GROUP_TOOL, priority=1,
                       friction=[config.friction, 0.005, 0.0001], solref=list(config.solref),
                       solimp=list(config.solimp))
    tip.mass = config.pen_mass * 0.01
    pen.add_site(name=TIP_SITE, pos=[0, 0, config.length], group=4)
    pen.add_site(name=TOUCH_SITE, type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=[0, 0, config.length - r],
                 size=[2.5 * r + 0.0005, 0, 0], group=4)
    spec.add_sensor(name=TOUCH_SENSOR, type=mujoco.mjtSensor.mjSENS_TOUCH, objname=TOUCH_SITE,
                    objtype=mujoco.mjtObj.mjOBJ_SITE)
    fields = (1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND)) | (1 << int(mujoco.mjtConDataField.mjCONDATA_POS)) \
        | (1 << int(mujoco.mjtConDataField.mjCONDATA_NORMAL))
    contact = spec.add_sensor(name=CONTACT_SENSOR, type=mujoco.mjtSensor.mjSENS_CONTACT, objname=TIP_GEOM,
                              objtype=mujoco.mjtObj.mjOBJ_GEOM)
    contact.intprm[0] = fields
    contact.intprm[1] = 2  # reduce: the contact with the largest force
    contact.intprm[2] = 1
    spec.add_sensor(name=SLIDE_SENSOR, type=mujoco.mjtSensor.mjSENS_JOINTPOS, objname=SLIDE_JOINT,
                    objtype=mujoco.mjtObj.mjOBJ_JOINT)


def ik_robot(robot: Robot, config: ToolConfig) -> Robot:
    """The robot the IK and the trajectory plan with: the same joints, ``pen:tip_rest`` as its end effector."""
    spec = robot.spec.copy()
    add_rest_site(spec, robot.ee_site, config)
    model = spec.compile()
    profile = dataclasses.replace(robot.profile, ee_site=REST_SITE)
    return dataclasses.replace(robot, model=model, spec=spec, profile=profile)


def sphere_compression(surface, pole: np.ndarray, axis: np.ndarray, radius: float) -> np.ndarray:
    """How far (m) a tip sphere whose lowest point would be at ``pole`` (K, 3), on the axis ``axis`` (K, 3)
    (from the tip into the holder), must slide back along ``axis`` to rest on the surface; ≤ 0 when it is clear."""
    centre = pole + radius * axis
    c = np.zeros(len(pole))
    for _ in range(3):  # Newton steps on d(centre + c a) - r = 0 (exact in one for a plane)
        at = centre + c[:, None] * axis
        gap = surface.signed_distance(at) - radius
        slope = np.einsum("ij,ij->i", surface.normals(at), axis)
        c = c - gap / np.maximum(slope, 1e-3)
    return c


# ------------------------------------------------------------------------------- the path


@dataclass(frozen=True, eq=False)
class ContactPath(TaskPath):
    """A :class:`TaskPath` for the pen's rest tip, with what the plan of the press needs.

    ``min_time`` (N-1,) s: shortest duration of each segment (the force ramps); ``rest`` (N,) bool: waypoints
    the trajectory comes to rest at (touch-down and lift-off points); ``compression`` (N,) m: planned spring
    compression; ``contact`` (N, 3) m: the surface point the tip touches (NaN off the surface);
    ``setpoint`` N: the normal force on trace waypoints.
    """

    min_time: np.ndarray | None = None
    rest: np.ndarray | None = None
    compression: np.ndarray | None = None
    contact: np.ndarray | None = None
    setpoint: float = 0.0


def _motion_directions(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Unit tangential direction of travel at each point of a polyline (central differences)."""
    if len(points) < 2:
        return np.zeros_like(points)
    d = np.gradient(points, axis=0)
    d = d - np.einsum("ij,ij->i", d, normals)[:, None] * normals
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    return np.where(norm > 0, d / np.where(norm > 0, norm, 1.0), 0.0)


def contact_path(path: TaskPath, surface, pen: Pen, control: ControlConfig, speed: float) -> ContactPath:
    """The rest-tip path that draws ``path``'s trace points on ``surface`` with the pen (module docstring).

    Each boundary becomes: its hover point, a touch-down point (the tip just touching the first trace point,
    at rest), the trace points pressed, a lift-off point (just touching the last one, at rest), its hover
    point. ``speed`` is the trace speed (m/s), for nothing but the friction direction's sign convention.
    """
    cfg = pen.config
    r = cfg.tip_radius
    rows_pos, rows_quat, rows_kind, rows_seg, rows_c, rows_contact, rows_rest, rows_min = [], [], [], [], [], [], [], []
    kind, seg = np.asarray(path.kind), np.asarray(path.segment)

    def push(pos, quat, k, s, c, contact, rest, min_time):
        rows_pos.append(pos)
        rows_quat.append(quat)
        rows_kind.append(k)
        rows_seg.append(s)
        rows_c.append(c)
        rows_contact.append(contact)
        rows_rest.append(rest)
        rows_min.append(min_time)

    nan3 = np.full(3, np.nan)
    i, n = 0, len(path.position)
    while i < n:
        if kind[i] != Kind.TRACE:
            push(path.position[i], path.quat[i], kind[i], seg[i], 0.0, nan3, False, 0.0)
            i += 1
            continue
        j = i
        while j < n and kind[j] == Kind.TRACE and seg[j] == seg[i]:
            j += 1
        points = np.asarray(path.position[i:j], dtype=float)
        quats = np.asarray(path.quat[i:j], dtype=float)
        axes = -np.array([quat_to_mat(q, normalize=False)[:, 2] for q in quats])  # tip -> holder
        normals = surface.normals(points)
        n_dot_a = np.einsum("ij,ij->i", normals, axes)
        motion = _motion_directions(points, normals)
        v_dot_a = np.einsum("ij,ij->i", motion, axes)
        axial = pen.axial_for(control.contact_force, n_dot_a, v_dot_a)
        comp = pen.compression_for(axial, axes[:, 2]) if control.contact_force > 0 else np.zeros(len(points))
        pole = points + r * (normals - axes) + cfg.standoff * normals
        pressed = pole - comp[:, None] * axes
        b = int(seg[i])
        clear = CLEARANCE * normals  # touch-down and lift-off points: just clear of the surface
        push(pole[0] + clear[0], quats[0], Kind.TRAVEL, b, 0.0, points[0], True, 0.0)
        for k in range(len(points)):
            push(pressed[k], quats[k], Kind.TRACE, b, comp[k], points[k], False, cfg.ramp_time if k == 0 else 0.0)
        push(pole[-1] + clear[-1], quats[-1], Kind.TRAVEL, b, 0.0, points[-1], True, cfg.ramp_time)
        i = j
    min_time = np.asarray(rows_min[1:], dtype=float)
    return ContactPath(position=np.vstack(rows_pos), quat=np.vstack(rows_quat), kind=np.asarray(rows_kind),
                       segment=np.asarray(rows_seg), reference=path.reference, min_time=min_time,
                       rest=np.asarray(rows_rest, dtype=bool), compression=np.asarray(rows_c, dtype=float),
                       contact=np.vstack(rows_contact), setpoint=float(control.contact_force))


# ------------------------------------------------------------------------------- feed-forward


class ContactFeedforward:
    """The planned pen state and the expected contact wrench of reference configurations.

    ``kinematics``: a model with ``pen:tip_rest`` and the arm's joints (the IK robot's); ``robot_dofs``: the
    dof addresses of the robot joints in the plant, in the reference's column order.
    """

    def __init__(self, pen: Pen, surface, kinematics: mujoco.MjModel):
        self.pen = pen
        self.surface = surface
        self.model = kinematics
        self.data = mujoco.MjData(kinematics)
        self.site = kinematics.site(REST_SITE).id
        self.body = int(kinematics.site_bodyid[self.site])
        # the rest tip's chain of hinges, when it is one and the model's qpos are its dofs (an arm without free
        # or ball joints): its Jacobian columns are the dofs of the chain's hinges, in chain order
        chain = hinge_chain(kinematics, self.site)
        if chain is not None and kinematics.nq == kinematics.nv:
            adrs = [adr for _, _, adr in chain.steps if adr >= 0]
            joints = [int(np.flatnonzero(kinematics.jnt_qposadr == a)[0]) for a in adrs]
            self.chain_dofs = np.array([int(kinematics.jnt_dofadr[j]) for j in joints])[np.argsort(chain.columns)]
        else:
            chain = None
        self.chain = chain

    def states(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Planned compression (K,) m and the joint torque (K, nv of the kinematics model) the expected contact
        force needs from the arm (−Jᵀ f), at reference states ``q``, ``qd`` (K, nv)."""
        cfg = self.pen.config
        data, model = self.data, self.model
        q, qd = np.atleast_2d(q), np.atleast_2d(qd)
        count = len(q)
        if self.chain is not None:  # all configurations at once (kinematics.py, checked against MuJoCo's)
            pole, rotation, jacobian = self.chain.site(q)
            assert jacobian is not None
            axis = -rotation[:, :, 2]
            jacp, jacr = np.zeros((count, 3, model.nv)), np.zeros((count, 3, model.nv))
            jacp[:, :, self.chain_dofs], jacr[:, :, self.chain_dofs] = jacobian[:, :3], jacobian[:, 3:]
        else:
            pole, axis = np.empty((count, 3)), np.empty((count, 3))
            jacp, jacr = np.empty((count, 3, model.nv)), np.empty((count, 3, model.nv))
            for k in range(count):  # one pass of kinematics: the rest tip's pose and Jacobians
                data.qpos[:] = q[k]
                mujoco.mj_kinematics(model, data)
                mujoco.mj_comPos(model, data)
                pole[k] = data.site_xpos[self.site]
                axis[k] = -data.site_xmat[self.site].reshape(3, 3)[:, 2]
                mujoco.mj_jacSite(model, data, jacp[k], jacr[k], self.site)
        c = sphere_compression(self.surface, pole, axis, cfg.tip_radius)
        torque = np.zeros((count, model.nv))
        pressed = np.flatnonzero(c > 0)
        if not len(pressed):
            return np.maximum(c, 0.0), torque
        c = np.clip(c, 0.0, cfg.travel)
        offset = c[pressed, None] * axis[pressed]
        tip = pole[pressed] + offset
        normal = self.surface.normals(tip)
        # the tip is on the same body, offset from the rest tip: v_tip = v_rest + w x offset
        jacobians = jacp[pressed] + np.cross(jacr[pressed], offset[:, :, None], axisa=1, axisb=1, axisc=1)
        velocity = np.einsum("kij,kj->ki", jacobians, qd[pressed])
        tangential = velocity - np.einsum("ki,ki->k", velocity, normal)[:, None] * normal
        speed = np.linalg.norm(tangential, axis=1)
        # sliding friction against the motion, tapered to 0 at rest (a soft contact's friction grows with the slip
        # velocity up to mu N; at rest the arm should push nothing sideways)
        scale = np.where(speed > 1e-9, np.minimum(1.0, speed / FRICTION_TAPER) / np.maximum(speed, 1e-9), 0.0)
        direction = tangential * scale[:, None]
        a = axis[pressed]
        force = self.pen.normal_for_compression(c[pressed], a[:, 2], np.einsum("ki,ki->k", normal, a),
                                                np.einsum("ki,ki->k", direction, a))
        # where the surface is too steep for the spring (n.a small), the pen bottoms out: no more than max_force
        force = np.minimum(force, cfg.max_force)
        f = force[:, None] * normal - cfg.friction * force[:, None] * direction
        torque[pressed] = -np.einsum("kij,ki->kj", jacobians, f)
        return c, torque


# ------------------------------------------------------------------------------- a run's pen


@dataclass(frozen=True)
class PenSetup:
    """What a run with the pen plans and simulates with: ``robot`` for the IK (end effector ``pen:tip_rest``),
    the drawing ``task_path`` (a :class:`ContactPath`), the ``pen`` and the ``surface`` geometry."""

    robot: Robot
    task_path: ContactPath
    pen: Pen
    surface: Surface

    def _rest_tips(self, q_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rest tip positions (K, 3), rotations (K, 3, 3) and how far each must slide back onto the surface (K,)
        (≤ 0 clear of it), for reference configurations; the last call's answer is kept (the simulation asks
        for the reference pose and the contact patch of the same chunk)."""
        cache = self.__dict__.get("_last")
        if cache is not None and cache[0] is q_ref:
            return cache[1]
        pos, rot = site_poses(self.robot.model, q_ref, REST_SITE)
        slide = sphere_compression(self.surface, pos, -rot[:, :, 2], self.pen.config.tip_radius)
        object.__setattr__(self, "_last", (q_ref, (pos, rot, slide)))
        return pos, rot, slide

    def reference_pose(self, q_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the tip should be at each reference configuration: the rest tip, pushed back along the pen's
        axis onto the surface by the planned compression (K, 3) m, and its orientation (K, 4) w, x, y, z."""
        pos, rot, slide = self._rest_tips(q_ref)
        c = np.clip(slide, 0.0, self.pen.config.travel)
        return pos - c[:, None] * rot[:, :, 2], matrices_to_quats(rot)

    def contact_points(self, q_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the tip meets the surface when it is pushed onto it along the pen's axis from the rest tip of
        each reference configuration: contact points (K, 3) m and the surface normals there (K, 3)."""
        pos, rot, slide = self._rest_tips(q_ref)
        r = self.pen.config.tip_radius
        centre = pos - (r + slide)[:, None] * rot[:, :, 2]
        normal = self.surface.normals(centre)
        for _ in range(2):
            normal = self.surface.normals(centre - r * normal)
        return centre - r * normal, normal

    def patch_pose(self, q_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pose of the membrane's contact patch at each reference configuration: its top face's centre at the
        planned contact point, its z along the surface normal there: positions (K, 3), quaternions (K, 4)."""
        point, normal = self.contact_points(q_ref)
        helper = np.broadcast_to([1.0, 0.0, 0.0], normal.shape)
        x = helper - np.einsum("ij,ij->i", helper, normal)[:, None] * normal
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        rot = np.stack([x, np.cross(normal, x), normal], axis=2)
        return point, matrices_to_quats(rot)

    def feedforward(self) -> ContactFeedforward:
        return ContactFeedforward(self.pen, self.surface, self.robot.model)


def setup_pen(tool: ToolConfig, control: ControlConfig, trace_speed: float, surface: Surface,
              robot: Robot, task_path: TaskPath) -> PenSetup:
    """The pen of a run: ``robot`` the robot the IK plans with (:func:`ik_robot`: the pen's rest tip as its end
    effector), the drawing path pressing ``task_path``'s trace points on ``surface`` (:func:`contact_path`) with
    the force of ``control`` at ``trace_speed`` (m/s)."""
    pen = Pen(tool)
    path = contact_path(task_path, surface, pen, control, trace_speed)
    return PenSetup(robot=robot, task_path=path, pen=pen, surface=surface)
