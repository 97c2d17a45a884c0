"""Forward kinematics of many configurations at once (numpy), for metrics on every simulation step.

MuJoCo's ``mj_kinematics`` handles one configuration per call (a few
microseconds each); the fidelity metrics need the pose of the end-effector
site for the *reference* configuration of every step of a run (tens of
thousands). :func:`site_poses` composes the same rigid transforms for all
configurations in one pass of batched 3x3 products:

    T_body = T_parent · (body_pos, body_quat) · Π_joints [ Trans(p_j) · Rot(a_j, q_j) · Trans(-p_j) ]
    T_site = T_body · (site_pos, site_quat)

for hinge joints (axis ``a_j`` and anchor ``p_j`` in the body frame) and slide
joints (translation ``q_j a_j``). Bodies with free or ball joints are not
supported. ``tests/test_kinematics.py`` checks it against ``mj_kinematics``.
"""

from __future__ import annotations

import weakref

import mujoco
import numpy as np

from sawyer_trace.rotations import frame_with_z, matrices_to_quats, quat_angles, quat_to_mat

__all__ = ["body_poses", "matrices_to_quats", "quat_angles", "site_chain", "site_pose_quats", "site_poses"]


def _quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    return quat_to_mat(quat, normalize=False)  # the model's own unit quaternions, to the last bit


# Poses are kept "structure of arrays": positions (3, N), rotations (3, 3, N), so that each product of
# batched 3x3 matrices is 27 vectorised multiply-adds over N (several times faster than numpy's matmul
# on N small matrices).


def _rotate_const(rot: np.ndarray, const: np.ndarray) -> np.ndarray:
    """rot (3, 3, N) @ const (3, 3) -> (3, 3, N), skipping the zero entries of ``const``."""
    out = np.zeros_like(rot)
    for j in range(3):
        for k in range(3):
            if const[j, k] != 0.0:
                out[:, k] += rot[:, j] * const[j, k]
    return out


def _apply(rot: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """rot (3, 3, N) @ vec: a constant (3,) or per-configuration (3, N) vector -> (3, N)."""
    return rot[:, 0] * vec[0] + rot[:, 1] * vec[1] + rot[:, 2] * vec[2]


def _rotate_about_axis(rot: np.ndarray, axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """rot @ R(axis, q) with Rodrigues' R = I + sin(q) K + (1 - cos(q)) K², K = [axis]x; (3, 3, N)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return rot + _rotate_const(rot, k) * np.sin(angles) + _rotate_const(rot, k @ k) * (1.0 - np.cos(angles))


def _child_pose(model: mujoco.MjModel, b: int, parent_pos: np.ndarray, parent_rot: np.ndarray,
                qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World pose of body ``b``, (3, N) and (3, 3, N), from its parent's pose and the configurations (N, nq)."""
    p = parent_pos + _apply(parent_rot, model.body_pos[b])
    r = _rotate_const(parent_rot, _quat_to_matrix(model.body_quat[b]))
    for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
        angle = qpos[:, model.jnt_qposadr[j]]
        if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE):
            rotated = _rotate_about_axis(r, model.jnt_axis[j], angle)
            anchor = model.jnt_pos[j]
            if anchor.any():  # rotation about an axis through the anchor, not the body origin
                p = p + _apply(r, anchor) - _apply(rotated, anchor)
            r = rotated
        elif int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_SLIDE):
            p = p + _apply(r, model.jnt_axis[j]) * angle
        else:
            raise ValueError(f"kinematics: joint {model.joint(j).name!r} is neither hinge nor slide")
    return p, r


def site_chain(model: mujoco.MjModel, site_id: int) -> list[int]:
    """The bodies from the world (exclusive) to site ``site_id``'s body, in that order (parents first)."""
    chain = []
    b = int(model.site_bodyid[site_id])
    while b != 0:
        chain.append(b)
        b = int(model.body_parentid[b])
    return chain[::-1]


def body_poses(model: mujoco.MjModel, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions (N, nbody, 3) m and rotation matrices (N, nbody, 3, 3) of every body."""
    qpos = np.atleast_2d(np.asarray(qpos, dtype=float))
    n = len(qpos)
    pos = [np.zeros((3, n))]
    rot = [np.broadcast_to(np.eye(3)[:, :, None], (3, 3, n))]
    for b in range(1, model.nbody):  # MuJoCo orders bodies so that a parent comes before its children
        parent = model.body_parentid[b]
        p, r = _child_pose(model, b, pos[parent], rot[parent], qpos)
        pos.append(p)
        rot.append(r)
    return np.stack(pos).transpose(2, 0, 1), np.stack(rot).transpose(3, 0, 1, 2)


class _HingeChain:
    """A serial chain of bodies with one hinge each (anchor at the body origin) from the world to a site,
    with its constants folded so that every joint turns about its frame's z axis.

    For a hinge with unit axis a, Rot(a, q) = A Rz(q) Aᵀ with A orthonormal and A e_z = a. Carrying
    r̃ = r A instead of r: r̃_b = r̃_p (A_pᵀ C_b A_b) Rz(q_b), p_b = p_p + r̃_p (A_pᵀ t_b), C_b and t_b
    the body's rotation and offset in its parent. Each body then costs one constant 3x3 product and one
    z rotation of two columns, in structure-of-arrays form.
    """

    def __init__(self, model: mujoco.MjModel, site: str):
        sid = model.site(site).id
        self.steps = []
        previous = np.eye(3)
        for b in site_chain(model, sid):
            j = model.body_jntadr[b]
            axis = model.jnt_axis[j]
            frame = frame_with_z(axis)
            constant = previous.T @ _quat_to_matrix(model.body_quat[b]) @ frame
            self.steps.append((constant, previous.T @ model.body_pos[b], int(model.jnt_qposadr[j])))
            previous = frame
        self.site_offset = previous.T @ model.site_pos[sid]
        self.site_rotation = previous.T @ _quat_to_matrix(model.site_quat[sid])

    @staticmethod
    def applies(model: mujoco.MjModel, site: str) -> bool:
        for b in site_chain(model, model.site(site).id):
            j = model.body_jntadr[b]
            if (model.body_jntnum[b] != 1 or int(model.jnt_type[j]) != int(mujoco.mjtJoint.mjJNT_HINGE)
                    or model.jnt_pos[j].any()):
                return False
        return True

    def poses(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(qpos)
        rot = [[np.full(n, float(i == k)) for k in range(3)] for i in range(3)]
        pos = [np.zeros(n) for _ in range(3)]
        for constant, offset, adr in self.steps:
            pos = [pos[i] + rot[i][0] * offset[0] + rot[i][1] * offset[1] + rot[i][2] * offset[2] for i in range(3)]
            x = [[sum(rot[i][j] * constant[j, k] for j in range(3) if constant[j, k] != 0.0) for k in range(3)]
                 for i in range(3)]
            c, s = np.cos(qpos[:, adr]), np.sin(qpos[:, adr])
            rot = [[x[i][0] * c + x[i][1] * s, x[i][1] * c - x[i][0] * s, x[i][2]] for i in range(3)]
        r = np.array([[rot[i][k] * np.ones(n) for k in range(3)] for i in range(3)])  # (3, 3, N)
        site_pos = np.array(pos) + _apply(r, self.site_offset)
        site_rot = _rotate_const(r, self.site_rotation)
        return site_pos.T.copy(), site_rot.transpose(2, 0, 1).copy()


#: Folded chains per model and site; a model that is no longer used anywhere drops its entries.
_CHAINS: weakref.WeakKeyDictionary[mujoco.MjModel, dict[str, _HingeChain | None]] = weakref.WeakKeyDictionary()


def site_poses(model: mujoco.MjModel, qpos: np.ndarray, site: str) -> tuple[np.ndarray, np.ndarray]:
    """World position (N, 3) m and rotation matrix (N, 3, 3) of ``site`` for each configuration (N, nq).

    Only the chain of bodies from the world to the site is composed; a chain of single hinges (every
    URDF arm) takes the folded fast path of :class:`_HingeChain`.
    """
    qpos = np.atleast_2d(np.asarray(qpos, dtype=float))
    chains = _CHAINS.setdefault(model, {})
    if site not in chains:
        chains[site] = _HingeChain(model, site) if _HingeChain.applies(model, site) else None
    chain = chains[site]
    if chain is not None:
        return chain.poses(qpos)
    sid = model.site(site).id
    pos = np.zeros((3, len(qpos)))
    rot = np.broadcast_to(np.eye(3)[:, :, None], (3, 3, len(qpos)))
    for b in site_chain(model, sid):
        pos, rot = _child_pose(model, b, pos, rot, qpos)
    site_pos = pos + _apply(rot, model.site_pos[sid])
    site_rot = _rotate_const(rot, _quat_to_matrix(model.site_quat[sid]))
    return site_pos.T.copy(), site_rot.transpose(2, 0, 1).copy()


def site_pose_quats(model: mujoco.MjModel, qpos: np.ndarray, site: str) -> tuple[np.ndarray, np.ndarray]:
    """World position (N, 3) m and orientation (N, 4) w, x, y, z (w >= 0) of ``site`` for configurations (N, nq)."""
    pos, rot = site_poses(model, qpos, site)
    return pos, matrices_to_quats(rot)
