"""Joint control: inverse-dynamics feed-forward plus PD, and computed torque.

Two control laws, both with the same closed-loop error dynamics
``ë + 2ζω ė + ω² e = 0`` per joint when the model is exact (e = q_d − q):

``feedforward_pd`` (the coins example's form, the default)
    τ = ID(q_d, q̇_d, q̈_d) + K_p e + K_d ė,  K_p = ω² M_ii(q₀),  K_d = 2ζω M_ii(q₀).

    The feed-forward depends only on the plan, so it is computed ahead of
    time (``mj_inverse`` every ``feedforward_interval`` seconds, linearly
    interpolated to every step). The PD part runs inside MuJoCo as one
    position actuator per joint (``gain = K_p``, ``bias = [0, −K_p, −K_d]``,
    control = q_d), beside the joint's torque actuator (control =
    τ_ff + K_d q̇_d). MuJoCo's ``implicitfast`` integrator treats the K_d term
    implicitly, so the light wrist stays stable at 1 ms with gains scaled by
    its small inertia. Because the implicit step solves
    ``(M + h (K_d + b)) q̈ = f`` (b the joint damping), the torque actuator also
    carries ``h (K_d + b) q̈_d``, which makes the discrete step reproduce q̈_d
    exactly when e = ė = 0.

``computed_torque``
    τ = M(q)(q̈_d + ω² e + 2ζω ė) + c(q, q̇), evaluated every step by
    ``mj_inverse`` on the measured state (a Python call per step: slower).

With a pen (``tool.kind = "pen"``, :mod:`sawyer_trace.tool`) the model has one
more joint, the pen's passive slide in its holder: it gets no actuator and no
gains; the control, the reference and every per-joint array stay on the robot's
own joints (``Plant.qpos_index`` / ``Plant.dof_index`` locate them in the
model), and the inverse-dynamics feed-forward carries the expected contact
wrench ``−Jᵀ f`` of the planned press (:class:`sawyer_trace.tool.ContactFeedforward`).

The total actuator torque at each joint is clamped by MuJoCo to the URDF
effort limit (the joint's ``actuatorfrcrange``); a step in which any joint is
at its limit counts as saturated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from sawyer_trace.names import EE_POS_SENSOR, EE_QUAT_SENSOR, SERVO_PREFIX, TORQUE_SENSOR_PREFIX
from sawyer_trace.scenario import ControlConfig
from sawyer_trace.tool import SLIDE_JOINT, ContactFeedforward

#: Joint positions (K, n) -> a pose along them: positions (K, 3) m and quaternions (K, 4) w, x, y, z.
PoseFunction = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Gains:
    """Per-joint PD gains in qpos order: ``kp`` (N*m/rad) and ``kd`` (N*m*s/rad)."""

    kp: np.ndarray
    kd: np.ndarray


def joint_inertias(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    """Diagonal of the joint-space mass matrix M(q) (kg*m^2, armature included), qpos order."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return np.diag(full).copy()


def mass_scaled_gains(model: mujoco.MjModel, q: np.ndarray, natural_frequency: float, damping_ratio: float) -> Gains:
    """K_p = ω² M_ii(q), K_d = 2ζω M_ii(q): every joint gets the same error dynamics at ``q``."""
    inertia = joint_inertias(model, q)
    return Gains(kp=natural_frequency ** 2 * inertia, kd=2.0 * damping_ratio * natural_frequency * inertia)


@dataclass(frozen=True)
class Plant:
    """The model that is stepped: the robot scene plus the control actuators and the measurement sensors.

    Actuators: ``nq`` torque actuators (ids ``motor``), then, for
    ``feedforward_pd``, ``nq`` position actuators (ids ``servo``). Sensors, in
    ``sensordata`` order: the total actuator torque at each joint (N*m,
    slice ``torque``), the end-effector position (m, ``ee_pos``) and
    orientation (w, x, y, z, ``ee_quat``).
    """

    model: mujoco.MjModel
    dynamics: mujoco.MjModel  # the same robot without contacts: the controller's model for inverse dynamics
    law: str  # "feedforward_pd", "computed_torque", or "off" (no control at all)
    gains: Gains
    effort_limits: np.ndarray
    motor: np.ndarray
    servo: np.ndarray
    torque: slice
    ee_pos: slice
    ee_quat: slice
    qpos_index: np.ndarray | None = None  # qpos addresses of the controlled joints (None: all of qpos)
    dof_index: np.ndarray | None = None  # their dof addresses
    contact: ContactFeedforward | None = None  # when the pen is on
    reference_pose: PoseFunction | None = None  # q_ref (K, n) -> traced point (K, 3), (K, 4); None: FK of ee_site
    patch_pose: PoseFunction | None = None  # q_ref (K, n) -> the mocap contact patch's pose; None: no patch

    def __post_init__(self) -> None:
        if self.qpos_index is None:
            object.__setattr__(self, "qpos_index", np.arange(self.model.nq))
        if self.dof_index is None:
            object.__setattr__(self, "dof_index", np.arange(self.model.nv))

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def state(self, q: np.ndarray, qd: np.ndarray | None = None, time: float = 0.0) -> np.ndarray:
        """A full physics state vector (mjSTATE_FULLPHYSICS) at configuration ``q`` and velocity ``qd``."""
        data = mujoco.MjData(self.model)
        data.qpos[self.qpos_index] = q
        if qd is not None:
            data.qvel[self.dof_index] = qd
        data.time = time
        out = np.zeros(mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
        mujoco.mj_getState(self.model, data, out, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        return out


def build_plant(spec: mujoco.MjSpec, ee_site: str, effort_limits: np.ndarray, q0: np.ndarray,
                config: ControlConfig, *, contact=None, reference_pose=None, patch_pose=None) -> Plant:
    """Add the control actuators and sensors to a copy of ``spec`` (the robot scene) and compile it.

    ``spec`` must carry one torque actuator per controlled joint named after
    it (as :func:`sawyer_trace.model.convert_urdf` makes); other joints (the
    pen's slide) stay passive. Gains are scaled by the joint inertias at
    ``q0``. ``contact`` and ``reference_pose``: see :class:`Plant` (the pen).
    """
    spec = spec.copy()
    actuated = {a.name for a in spec.actuators}
    joint_names = [j.name for j in spec.joints if j.name in actuated]
    for actuator in spec.actuators:  # the joint's actuatorfrcrange clamps the total torque instead
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    base_model = spec.compile()
    qpos_index = np.array([base_model.jnt_qposadr[base_model.joint(n).id] for n in joint_names])
    dof_index = np.array([base_model.jnt_dofadr[base_model.joint(n).id] for n in joint_names])
    full_q0 = mujoco.MjData(base_model).qpos.copy()
    full_q0[qpos_index] = q0
    full_gains = mass_scaled_gains(base_model, full_q0, config.natural_frequency, config.damping_ratio)
    gains = Gains(kp=full_gains.kp[dof_index], kd=full_gains.kd[dof_index])
    law = config.law if config.enabled else "off"  # off: the torque actuators stay at zero, no servos
    if law == "feedforward_pd":
        for name, kp, kd in zip(joint_names, gains.kp, gains.kd):
            servo = spec.add_actuator(name=SERVO_PREFIX + name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            servo.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            servo.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            servo.gainprm[0] = kp
            servo.biasprm[:3] = [0.0, -kp, -kd]
    for name in joint_names:
        spec.add_sensor(name=f"{TORQUE_SENSOR_PREFIX}{name}", type=mujoco.mjtSensor.mjSENS_JOINTACTFRC, objname=name,
                        objtype=mujoco.mjtObj.mjOBJ_JOINT)
    spec.add_sensor(name=EE_POS_SENSOR, type=mujoco.mjtSensor.mjSENS_FRAMEPOS, objname=ee_site,
                    objtype=mujoco.mjtObj.mjOBJ_SITE)
    spec.add_sensor(name=EE_QUAT_SENSOR, type=mujoco.mjtSensor.mjSENS_FRAMEQUAT, objname=ee_site,
                    objtype=mujoco.mjtObj.mjOBJ_SITE)
    model = spec.compile()
    dynamics = spec.compile()
    dynamics.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    n = len(joint_names)
    first = _added_sensor(model, f"{TORQUE_SENSOR_PREFIX}{joint_names[0]}").start  # the torques are consecutive
    motor = np.array([model.actuator(name).id for name in joint_names])
    servo = np.array([model.actuator(SERVO_PREFIX + name).id for name in joint_names]) if law == "feedforward_pd" \
        else np.zeros(0, dtype=int)
    return Plant(model=model, dynamics=dynamics, law=law, gains=gains, effort_limits=np.asarray(effort_limits, float),
                 motor=motor, servo=servo, torque=slice(first, first + n), ee_pos=_added_sensor(model, EE_POS_SENSOR),
                 ee_quat=_added_sensor(model, EE_QUAT_SENSOR),
                 qpos_index=qpos_index, dof_index=dof_index, contact=contact, reference_pose=reference_pose,
                 patch_pose=patch_pose if model.nmocap else None)


def sensor_slice(model: mujoco.MjModel, name: str) -> slice | None:
    """Where sensor ``name`` lies in ``sensordata``, or None when the model has no such sensor."""
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
    if sid < 0:
        return None
    adr = int(model.sensor_adr[sid])
    return slice(adr, adr + int(model.sensor_dim[sid]))


def _added_sensor(model: mujoco.MjModel, name: str) -> slice:
    """:func:`sensor_slice` of a sensor :func:`build_plant` added to ``model`` (so there is one)."""
    found = sensor_slice(model, name)
    assert found is not None, name
    return found


class InverseDynamics:
    """τ = ID(q, q̇, q̈) of the plant's contact-free dynamics model, for many samples (N*m, qpos order); with
    ``inertia`` also the joint-space inertia M(q) of the controlled joints that the same ``mj_inverse`` pass
    computed (``mj_fullM`` of its ``qM``: no second position pass)."""

    def __init__(self, plant: Plant):
        self._model = plant.dynamics
        self._data = mujoco.MjData(self._model)
        assert plant.qpos_index is not None and plant.dof_index is not None  # Plant.__post_init__ fills them
        self._qpos = _as_slice(plant.qpos_index)
        self._dof = _as_slice(plant.dof_index)
        self._block = np.ix_(plant.dof_index, plant.dof_index)
        self._whole = np.array_equal(plant.dof_index, np.arange(self._model.nv))  # M is the whole of mj_fullM's
        self._full = np.zeros((self._model.nv, self._model.nv))
        self._contact = plant.contact
        if plant.contact is not None:
            self._slide = int(self._model.jnt_qposadr[self._model.joint(SLIDE_JOINT).id])

    def __call__(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return self._run(q, qd, qdd, None)

    def with_inertia(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """τ (K, n) and M (K, n·n, row-major) of the controlled joints at every sample, from one pass."""
        q = np.atleast_2d(q)
        inertia = np.empty((len(q), q.shape[1], q.shape[1]))
        return self._run(q, qd, qdd, inertia), inertia.reshape(len(q), -1)

    def _run(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, inertia: np.ndarray | None) -> np.ndarray:
        q, qd, qdd = np.atleast_2d(q), np.atleast_2d(qd), np.atleast_2d(qdd)
        out = np.empty_like(q)
        model, data, inverse = self._model, self._data, mujoco.mj_inverse
        # MjData's arrays fetched once (each attribute read makes a new view): a thousand samples a second
        # pass through here; the joints' addresses are slices where they are consecutive (see _as_slice)
        qpos, qvel, qacc, force = data.qpos, data.qvel, data.qacc, data.qfrc_inverse
        joints, dofs = self._qpos, self._dof
        full, block, full_m, whole = self._full, self._block, mujoco.mj_fullM, self._whole
        if self._contact is None:
            compression, wrench = np.zeros(len(q)), None
        else:  # the pen at its planned compression
            compression, wrench = self._contact.states(q, qd)
        slide = self._slide if self._contact is not None else None
        for k, (q_k, qd_k, qdd_k, c_k, out_k) in enumerate(zip(q, qd, qdd, compression, out)):
            qpos[joints] = q_k
            qvel[dofs] = qd_k
            qacc[dofs] = qdd_k
            if slide is not None:
                qpos[slide] = c_k
            inverse(model, data)
            out_k[:] = force[dofs]
            if inertia is None:
                continue
            if whole:  # straight into the output row
                full_m(model, data, inertia[k])
            else:
                full_m(model, data, full)
                inertia[k] = full[block]
        return out if wrench is None else out + wrench  # and the pen's contact force on the arm


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """A run of consecutive addresses as a slice (cheaper to index MjData with), else the index array."""
    index = np.asarray(index)
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


def feedforward_controls(plant: Plant, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray,
                         tau_ff: np.ndarray) -> np.ndarray:
    """The control vector of every step for ``feedforward_pd`` (K, nu).

    Torque actuators: τ_ff + K_d q̇_d + h (K_d + b) q̈_d, b the joint damping
    (the last term undoes the implicit integrator's damping of the commanded
    acceleration); position actuators: q_d.
    """
    controls = np.zeros((len(q_ref), plant.model.nu))
    kd = plant.gains.kd
    implicit = kd + plant.model.dof_damping[plant.dof_index]
    controls[:, plant.motor] = tau_ff + kd * qd_ref + plant.timestep * implicit * qdd_ref
    controls[:, plant.servo] = q_ref
    return controls


def computed_torque(inverse: InverseDynamics, q: np.ndarray, qd: np.ndarray, q_ref: np.ndarray,
                    qd_ref: np.ndarray, qdd_ref: np.ndarray, natural_frequency: float,
                    damping_ratio: float) -> np.ndarray:
    """τ = M(q)(q̈_d + ω² e + 2ζω ė) + c(q, q̇) at one measured state (N*m, qpos order)."""
    qacc = qdd_ref + natural_frequency ** 2 * (q_ref - q) + 2.0 * damping_ratio * natural_frequency * (qd_ref - qd)
    return inverse(q, qd, qacc)[0]
