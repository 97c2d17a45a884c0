"""Forward kinematics of many configurations at once (numpy): the site poses of the metrics, the folded hinge
chain of the IK.

MuJoCo's ``mj_kinematics`` handles one configuration per call (a few microseconds each); the fidelity metrics
need the pose of the end-effector site for the *reference* configuration of every step of a run (tens of
thousands), and the batched IK the site pose and Jacobian of every waypoint of a pass. Both compose the same
rigid transforms for all configurations in one pass of batched 3x3 products:

    T_body = T_parent · (body_pos, body_quat) · Π_joints [ Trans(p_j) · Rot(a_j, q_j) · Trans(-p_j) ]
    T_site = T_body · (site_pos, site_quat)

for hinge joints (axis ``a_j`` and anchor ``p_j`` in the body frame) and slide joints (translation ``q_j a_j``).

**The folded hinge chain** (:class:`HingeChain`, every URDF arm): each body on the way to the site has one hinge
at its origin, or none. For a hinge with unit axis a, Rot(a, q) = A Rz(q) Aᵀ with A orthonormal and A e_z = a.
Carrying r̃ = r A instead of r: r̃_b = r̃_p (A_pᵀ C_b A_b) Rz(q_b), p_b = p_p + r̃_p (A_pᵀ t_b), C_b and t_b the
body's rotation and offset in its parent (A_b = A_p for a body without a hinge). Each body then costs one
constant 3x3 product and one z rotation of two columns. The world-frame site Jacobian of the hinges follows
from the frames: linear z_j × (p − o_j), angular z_j (z_j the hinge's axis, o_j its origin, p the site).

Poses are kept "structure of arrays": positions (3, N), rotations (3, 3, N), so that each product of batched
3x3 matrices is a few vectorised multiply-adds over N, skipping the zeros of the constants (several times faster
than numpy's matmul on N small matrices). Bodies with free or ball joints are not supported.
``tests/test_kinematics.py`` and ``tests/test_ik_batched.py`` check both paths against ``mj_kinematics``.
"""

from __future__ import annotations

import functools
import weakref
from collections.abc import Sequence

import mujoco
import numpy as np

from sawyer_trace.rotations import frame_with_z, matrices_to_quats, quat_to_mat

__all__ = ["HingeChain", "hinge_chain", "site_chain", "site_pose_quats", "site_poses"]


def soa_apply(rot: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """rot (3, 3, N) @ a constant vec (3,) -> (3, N), skipping zero entries."""
    out = None
    for j in range(3):
        if vec[j] != 0.0:
            term = rot[:, j] * vec[j]
            out = term if out is None else out + term
    return np.zeros(rot.shape[::2]) if out is None else out


def _soa_rotate(rot: np.ndarray, const: np.ndarray) -> np.ndarray:
    """rot (3, 3, N) @ const (3, 3) -> (3, 3, N), skipping zero entries of ``const``."""
    out = np.empty_like(rot)
    for k in range(3):
        column = None
        for j in range(3):
            if const[j, k] != 0.0:
                term = rot[:, j] * const[j, k]
                column = term if column is None else column + term
        out[:, k] = 0.0 if column is None else column
    return out


def site_chain(model: mujoco.MjModel, site_id: int) -> list[int]:
    """The bodies from the world (exclusive) to site ``site_id``'s body, in that order (parents first)."""
    chain = []
    b = int(model.site_bodyid[site_id])
    while b != 0:
        chain.append(b)
        b = int(model.body_parentid[b])
    return chain[::-1]


class HingeChain:
    """The folded chain from the world to site ``site_id`` (see the module): batched site poses, world-frame
    site Jacobians and the frame of every step. Raises ValueError where a body on the way has another joint
    than one hinge at its origin, or none has a hinge.

    ``joints`` (joint ids, default the chain's hinges in chain order) orders the Jacobian's columns; the chain
    must move exactly these joints. Per step (one per body, world to site): ``steps`` (constant (3, 3), offset
    (3,), qpos address of its hinge or −1), ``bodies`` the body, ``folds`` F_b (the step's frame is (body
    position, body rotation · F_b)); ``columns`` the Jacobian column of each hinge in chain order;
    ``site_offset`` and ``site_rotation`` the site in the last step's frame.
    """

    def __init__(self, model: mujoco.MjModel, site_id: int, joints: Sequence[int] | None = None):
        self.steps: list[tuple[np.ndarray, np.ndarray, int]] = []
        self.bodies = site_chain(model, site_id)
        self.folds: list[np.ndarray] = []
        previous = np.eye(3)
        adrs = []
        for b in self.bodies:
            n = model.body_jntnum[b]
            body_rotation = quat_to_mat(model.body_quat[b], normalize=False)  # the model's own, to the last bit
            if n == 0:
                self.steps.append((previous.T @ body_rotation @ previous, previous.T @ model.body_pos[b], -1))
                self.folds.append(previous)
                continue
            j = model.body_jntadr[b]
            if n != 1 or model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or model.jnt_pos[j].any():
                raise ValueError("not a chain of single hinges at the body origins")
            frame = frame_with_z(model.jnt_axis[j])
            self.steps.append((previous.T @ body_rotation @ frame, previous.T @ model.body_pos[b],
                               int(model.jnt_qposadr[j])))
            adrs.append(int(model.jnt_qposadr[j]))
            self.folds.append(frame)
            previous = frame
        if not adrs:
            raise ValueError("the chain to the site has no hinge")
        order = adrs if joints is None else [int(model.jnt_qposadr[j]) for j in joints]
        if sorted(adrs) != sorted(order):
            raise ValueError("the chain to the site does not move exactly the given joints")
        self.columns = [order.index(a) for a in adrs]
        self.site_offset = previous.T @ model.site_pos[site_id]
        self.site_rotation = previous.T @ quat_to_mat(model.site_quat[site_id], normalize=False)

    @property
    def hinged(self) -> bool:
        """Whether every body on the chain has a hinge (no fixed body between them)."""
        return all(adr >= 0 for _, _, adr in self.steps)

    @functools.cached_property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The chain as contiguous arrays (for compiled code): per step the constant rotation (S, 3, 3) and
        offset (S, 3) and the qpos address of its hinge (S,; −1 none), then ``site_offset`` (3,),
        ``site_rotation`` (3, 3) and ``columns`` (n,)."""
        return (np.ascontiguousarray([s[0] for s in self.steps], dtype=float),
                np.ascontiguousarray([s[1] for s in self.steps], dtype=float),
                np.array([s[2] for s in self.steps], dtype=np.int64),
                np.ascontiguousarray(self.site_offset, dtype=float),
                np.ascontiguousarray(self.site_rotation, dtype=float),
                np.array(self.columns, dtype=np.int64))

    def site(self, qpos: np.ndarray, jacobian: bool = True, frames: list | None = None, *,
             termwise: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Site position (N, 3), rotation (N, 3, 3) and world Jacobian (N, 6, n) or None, for configurations
        ``qpos`` (N, nq). ``frames``, a list, gets each step's frame, position (3, N) and folded rotation
        (3, 3, N) (see ``folds``).

        ``termwise``: each hinged step's offset is added to the position term by term, p + r₀t₀ + r₁t₁ + r₂t₂
        (how :func:`site_poses` has always summed), instead of p + (r t) with the zero terms left out (how the
        IK has): the same transforms as ``mj_kinematics`` to rounding either way, different in the last bit,
        and each kept as it was."""
        n = len(qpos)
        rot = None  # (3, 3, N); before the first hinge the constant ``fixed`` (3, 3)
        fixed = np.eye(3)
        pos = np.zeros(3)
        axes, origins = [], []
        angles = qpos.T
        for constant, offset, adr in self.steps:
            if rot is None:
                pos = pos + fixed @ offset
                fixed = fixed @ constant
            elif termwise:
                pos = pos + rot[:, 0] * offset[0] + rot[:, 1] * offset[1] + rot[:, 2] * offset[2]
                rot = _soa_rotate(rot, constant)
            else:
                pos = pos + soa_apply(rot, offset)
                rot = _soa_rotate(rot, constant)
            if adr >= 0:
                c, s = np.cos(angles[adr]), np.sin(angles[adr])
                if rot is None:  # the first hinge: its frame is the constant one turned about z
                    rot = np.empty((3, 3, n))
                    rot[:, 0] = fixed[:, 0:1] * c + fixed[:, 1:2] * s
                    rot[:, 1] = fixed[:, 1:2] * c - fixed[:, 0:1] * s
                    rot[:, 2] = fixed[:, 2:3]
                    pos = np.broadcast_to(pos[:, None], (3, n))
                else:
                    x, y = rot[:, 0], rot[:, 1]
                    turned = np.empty_like(rot)
                    turned[:, 0] = x * c + y * s
                    turned[:, 1] = y * c - x * s
                    turned[:, 2] = rot[:, 2]
                    rot = turned
                axes.append(rot[:, 2])
                origins.append(pos)
            if frames is not None:
                if rot is None:
                    frames.append((np.broadcast_to(pos[:, None], (3, n)),
                                   np.broadcast_to(fixed[:, :, None], (3, 3, n))))
                else:
                    frames.append((pos, rot))
        assert rot is not None  # the chain has a hinge
        site_pos = pos + soa_apply(rot, self.site_offset)
        site_rot = _soa_rotate(rot, self.site_rotation)
        site_pos_n, site_rot_n = site_pos.T, site_rot.transpose(2, 0, 1)
        if not jacobian:
            return site_pos_n, site_rot_n, None
        jac = np.empty((6, len(axes), n))
        for column, z, o in zip(self.columns, axes, origins):
            r = site_pos - o  # z x r, written out
            jac[0, column] = z[1] * r[2] - z[2] * r[1]
            jac[1, column] = z[2] * r[0] - z[0] * r[2]
            jac[2, column] = z[0] * r[1] - z[1] * r[0]
            jac[3:, column] = z
        return site_pos_n, site_rot_n, jac.transpose(2, 0, 1)


#: Folded chains per model, site and joints (None where the chain is not one of hinges); a model that is no
#: longer used anywhere drops its entries.
_CHAINS: weakref.WeakKeyDictionary[mujoco.MjModel, dict[tuple[int, tuple[int, ...] | None], HingeChain | None]] = \
    weakref.WeakKeyDictionary()


def hinge_chain(model: mujoco.MjModel, site_id: int, joints: Sequence[int] | None = None) -> HingeChain | None:
    """The :class:`HingeChain` to ``site_id`` (made once per model, site and joints), or None where the chain
    is not one of hinges."""
    chains = _CHAINS.setdefault(model, {})
    key = (site_id, None if joints is None else tuple(int(j) for j in joints))
    if key not in chains:
        try:
            chains[key] = HingeChain(model, site_id, joints)
        except ValueError:
            chains[key] = None
    return chains[key]


# ------------------------------------------------------------------ the general path (anchors, slides)


def _rotate_about_axis(rot: np.ndarray, axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """rot @ R(axis, q) with Rodrigues' R = I + sin(q) K + (1 - cos(q)) K², K = [axis]x; (3, 3, N)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return rot + _soa_rotate(rot, k) * np.sin(angles) + _soa_rotate(rot, k @ k) * (1.0 - np.cos(angles))


def _child_pose(model: mujoco.MjModel, b: int, parent_pos: np.ndarray, parent_rot: np.ndarray,
                qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World pose of body ``b``, (3, N) and (3, 3, N), from its parent's pose and the configurations (N, nq)."""
    p = parent_pos + soa_apply(parent_rot, model.body_pos[b])
    r = _soa_rotate(parent_rot, quat_to_mat(model.body_quat[b], normalize=False))
    for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
        angle = qpos[:, model.jnt_qposadr[j]]
        if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE):
            rotated = _rotate_about_axis(r, model.jnt_axis[j], angle)
            anchor = model.jnt_pos[j]
            if anchor.any():  # rotation about an axis through the anchor, not the body origin
                p = p + soa_apply(r, anchor) - soa_apply(rotated, anchor)
            r = rotated
        elif int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_SLIDE):
            p = p + soa_apply(r, model.jnt_axis[j]) * angle
        else:
            raise ValueError(f"kinematics: joint {model.joint(j).name!r} is neither hinge nor slide")
    return p, r


def site_poses(model: mujoco.MjModel, qpos: np.ndarray, site: str) -> tuple[np.ndarray, np.ndarray]:
    """World position (N, 3) m and rotation matrix (N, 3, 3) of ``site`` for each configuration (N, nq).

    Only the chain of bodies from the world to the site is composed; a chain of single hinges, one on every
    body (every URDF arm), takes the folded fast path of :class:`HingeChain`.
    """
    qpos = np.atleast_2d(np.asarray(qpos, dtype=float))
    sid = model.site(site).id
    chain = hinge_chain(model, sid)
    if chain is not None and chain.hinged:
        pos_n, rot_n, _ = chain.site(qpos, jacobian=False, termwise=True)
        return pos_n.copy(), rot_n.copy()
    pos = np.zeros((3, len(qpos)))
    rot = np.broadcast_to(np.eye(3)[:, :, None], (3, 3, len(qpos)))
    for b in site_chain(model, sid):
        pos, rot = _child_pose(model, b, pos, rot, qpos)
    site_pos = pos + soa_apply(rot, model.site_pos[sid])
    site_rot = _soa_rotate(rot, quat_to_mat(model.site_quat[sid], normalize=False))
    return site_pos.T.copy(), site_rot.transpose(2, 0, 1).copy()


def site_pose_quats(model: mujoco.MjModel, qpos: np.ndarray, site: str) -> tuple[np.ndarray, np.ndarray]:
    """World position (N, 3) m and orientation (N, 4) w, x, y, z (w >= 0) of ``site`` for configurations (N, nq)."""
    pos, rot = site_poses(model, qpos, site)
    return pos, matrices_to_quats(rot)
