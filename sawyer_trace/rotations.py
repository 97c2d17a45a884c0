"""Rotations: quaternions (w, x, y, z, MuJoCo's order) and rotation matrices, one place for the whole package.

Single rotations go through MuJoCo's ``mju_*`` functions; batches (many
quaternions at once, for every simulation step or every recorded sample) are
written out in numpy so that they vectorise. scipy's
:class:`~scipy.spatial.transform.Rotation` serves where neither is on a hot
path or feeds a recorded number (Euler angles, see
:mod:`sawyer_trace.paths.mapping`); the functions below keep their exact
arithmetic because recordings and summaries must stay byte-identical.
"""

from __future__ import annotations

import mujoco
import numpy as np

# ------------------------------------------------------------------ single rotations (MuJoCo)


def quat_to_mat(quat, normalize: bool = True) -> np.ndarray:
    """3x3 rotation matrix of a quaternion (normalised first unless ``normalize`` is false: a model's own
    unit quaternions are used as they are, to the last bit)."""
    quat = np.asarray(quat, dtype=float)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat / np.linalg.norm(quat) if normalize else quat)
    return mat.reshape(3, 3)


def mat_to_quat(mat) -> np.ndarray:
    """A rotation matrix (3x3, or 9 values row-major) as a unit quaternion."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(mat, dtype=float).reshape(9))
    return quat


def look_at_quat(eye, target) -> np.ndarray:
    """Camera orientation looking from ``eye`` at ``target`` with world +z up in the image (camera looks
    along its -z; straight down, image up is world +x)."""
    eye = np.asarray(eye, dtype=float)
    forward = np.asarray(target, dtype=float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-9:
        right = np.cross(forward, [1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return mat_to_quat(np.column_stack([right, up, -forward]))


def frame_with_z(axis) -> np.ndarray:
    """An orthonormal matrix whose third column is the unit vector along ``axis`` (identity for +z)."""
    z = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    if np.allclose(z, [0.0, 0.0, 1.0]):
        return np.eye(3)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


# ------------------------------------------------------------------ batches (numpy, broadcast over leading axes)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b``, broadcast over leading axes."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """``q*``: the inverse rotation of a unit quaternion."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4):
    ``v + 2 w (u × v) + 2 u × (u × v)`` with ``u = (x, y, z)``."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def quats_to_matrices(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 9), row-major as MuJoCo's ``xmat``, of unit quaternions (N, 4)."""
    w, x, y, z = np.asarray(quat, dtype=float).T
    return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                     2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                     2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)


def matrices_to_quats(rot: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4), w >= 0, of rotation matrices (N, 3, 3).

    Shepperd's method, vectorised: of 4w², 4x², 4y², 4z² (1 ± the diagonal terms) the largest gives its
    component as a square root, the other three follow from the off-diagonal sums and differences
    divided by it, so no branch divides by a small number.
    """
    m = rot
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    squares = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], axis=1)
    branch = np.argmax(squares, axis=1)
    big = np.sqrt(np.maximum(np.take_along_axis(squares, branch[:, None], axis=1)[:, 0], 1e-300)) / 2
    quarter = 0.25 / big
    d21, d02, d10 = m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]
    s01, s02, s12 = m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1]
    candidates = np.stack([
        np.stack([big, d21 * quarter, d02 * quarter, d10 * quarter], axis=1),  # w largest
        np.stack([d21 * quarter, big, s01 * quarter, s02 * quarter], axis=1),  # x largest
        np.stack([d02 * quarter, s01 * quarter, big, s12 * quarter], axis=1),  # y largest
        np.stack([d10 * quarter, s02 * quarter, s12 * quarter, big], axis=1),  # z largest
    ], axis=1)
    quat = candidates[np.arange(len(m)), branch]
    return np.where(quat[:, :1] < 0, -quat, quat)


def quat_angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (rad) of the rotation between unit quaternions a_k and b_k (K, 4).

    With d = conj(b) a = (w, v): θ = 2 atan2(|v|, |w|), accurate near zero (unlike 2 acos |a·b|).
    """
    w1, v1 = a[:, 0], a[:, 1:]
    w2, v2 = b[:, 0], b[:, 1:]
    w = np.abs(w1 * w2 + np.einsum("ij,ij->i", v1, v2))
    v = w2[:, None] * v1 - w1[:, None] * v2 - np.cross(v2, v1)
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=1), w)


def relative_rotation_vectors(quat: np.ndarray) -> np.ndarray:
    """(N-1, 3) rotation vectors (rad, world frame) of R_{i+1} R_iᵀ between consecutive unit quaternions (N, 4).

    ``mju_mulQuat(q_{i+1}, conj(q_i))`` then ``mju_quat2Vel``'s axis-angle (angle wrapped to ±π), vectorised.
    """
    quat = np.asarray(quat, dtype=float)
    if len(quat) < 2:
        return np.zeros((0, 3))
    w1, v1 = quat[1:, 0], quat[1:, 1:]
    w0, v0 = quat[:-1, 0], -quat[:-1, 1:]
    w = w1 * w0 - np.einsum("ij,ij->i", v1, v0)
    v = w1[:, None] * v0 + w0[:, None] * v1 + np.cross(v1, v0)
    s = np.linalg.norm(v, axis=1)
    angle = 2.0 * np.arctan2(s, w)
    angle = np.where(angle > np.pi, angle - 2.0 * np.pi, angle)
    return v * np.where(s > 1e-15, angle / np.where(s > 1e-15, s, 1.0), 0.0)[:, None]
