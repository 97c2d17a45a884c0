"""mink's SE(3) error and its log Jacobian for many frames at once (numpy), for the batched QP step.

For a frame T = (R, p) and its target T* = (R*, p*), tangent order [v, ω]:

    error  e = log(T⁻¹ T*) = [V⁻¹(φ) ρ, φ],   φ = log(Rᵀ R*) (through the unit quaternion),  ρ = Rᵀ (p* − p)
    V⁻¹(φ) = I − ½Φ + d Φ²,   Φ = [φ]ₓ,   d = 1/θ² − (1 + cos θ) / (2 θ sin θ),   θ = ‖φ‖

and ``jlog(T*⁻¹ T)``, the inverse right Jacobian of SE(3) at τ = log(T*⁻¹ T) = −e:

    Jr⁻¹(τ) = [[Jr⁻¹(φ'), −Jr⁻¹(φ') Q_r(ρ', φ') Jr⁻¹(φ')], [0, Jr⁻¹(φ')]],   (ρ', φ') = −e,
    Jr⁻¹(φ') = I + ½[φ']ₓ + d [φ']ₓ²,   Q_r(ρ, φ) = Q_l(−ρ, −φ) (Barfoot's Q with the signs flipped)

with Q's coefficients (θ − sin θ)/θ³, (θ² + 2 cos θ − 2)/(2θ⁴), (2θ − 3 sin θ + θ cos θ)/(2θ⁵). Below θ = 0.05 each
coefficient is its Taylor series to θ⁴ (no cancellation). mink itself computes one frame at a time
(:mod:`sawyer_trace._compat`); ``tests/test_ik_batched.py`` checks both results against mink's own.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sawyer_trace.rotations import matrices_to_quats


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x for vectors (N, 3) -> (N, 3, 3)."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def so3_log(rot: np.ndarray) -> np.ndarray:
    """Rotation vectors (N, 3) of rotation matrices (N, 3, 3), through the unit quaternion (accurate near 0)."""
    quat = matrices_to_quats(rot)
    w, v = quat[:, 0], quat[:, 1:]
    s = np.linalg.norm(v, axis=1)
    safe = np.where(s > 1e-12, s, 1.0)
    scale = np.where(s > 1e-12, 2.0 * np.arctan2(s, w) / safe, 2.0 / np.maximum(w, 1e-300))
    return v * scale[:, None]


def _series(theta: np.ndarray, exact: Callable[[np.ndarray], np.ndarray], terms: tuple[float, float, float],
            small: float = 0.05) -> np.ndarray:
    """``exact(θ)`` where θ >= ``small``, else the Taylor series c0 + c1 θ² + c2 θ⁴ (no cancellation)."""
    t2 = theta * theta
    series = terms[0] + terms[1] * t2 + terms[2] * t2 * t2
    big = theta >= small
    if not big.any():
        return series
    out = series.copy()
    out[big] = exact(theta[big])
    return out


def se3_rminus_jlog(target_rot: np.ndarray, target_pos: np.ndarray, rot: np.ndarray,
                    pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For N frames (R, p) and targets (R*, p*): mink's ``target.minus(frame)`` = log(frame⁻¹ target) (N, 6),
    tangent order [v, ω], and ``jlog(target⁻¹ frame)`` (N, 6, 6), the inverse right Jacobian of SE(3) at
    log(target⁻¹ frame) = −log(frame⁻¹ target) (see the module)."""
    rel_rot = rot.transpose(0, 2, 1) @ target_rot  # Rᵀ R*
    rel_pos = np.einsum("nji,nj->ni", rot, target_pos - pos)  # Rᵀ (p* − p)
    phi = so3_log(rel_rot)
    theta = np.linalg.norm(phi, axis=1)
    big_phi = skew(phi)
    phi2 = big_phi @ big_phi
    # V⁻¹(φ) = I − ½Φ + d Φ², d = 1/θ² − (1 + cos θ) / (2 θ sin θ)
    d = _series(theta, lambda t: 1.0 / t ** 2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t)), (1 / 12, 1 / 720, 1 / 30240))
    eye = np.eye(3)
    v_inv = eye - 0.5 * big_phi + d[:, None, None] * phi2
    rho = np.einsum("nij,nj->ni", v_inv, rel_pos)
    error = np.concatenate([rho, phi], axis=1)
    # τ = log(target⁻¹ frame) = −error; Jr⁻¹(τ) = [[Jr⁻¹(φ'), −Jr⁻¹(φ') Q_r Jr⁻¹(φ')], [0, Jr⁻¹(φ')]], φ' = −φ
    rho_t = -rho
    big = -big_phi  # [φ']x
    big2 = phi2
    jr_inv = eye + 0.5 * big + d[:, None, None] * big2
    # Q_r(ρ, φ) = Q_l(−ρ, −φ) (Barfoot's Q with the signs flipped)
    p = skew(-rho_t)
    f = -big
    a = _series(theta, lambda t: (t - np.sin(t)) / t ** 3, (1 / 6, -1 / 120, 1 / 5040))[:, None, None]
    b = _series(theta, lambda t: (t * t + 2 * np.cos(t) - 2) / (2 * t ** 4),
                (1 / 24, -1 / 720, 1 / 40320))[:, None, None]
    c = _series(theta, lambda t: (2 * t - 3 * np.sin(t) + t * np.cos(t)) / (2 * t ** 5),
                (1 / 120, -1 / 2520, 1 / 120960))[:, None, None]
    fp, pf = f @ p, p @ f
    fpf = fp @ f
    ff = f @ f
    q = (0.5 * p + a * (fp + pf + fpf) + b * (ff @ p + pf @ f - 3 * fpf) + c * (fpf @ f + f @ fpf))
    jlog = np.zeros((len(rot), 6, 6))
    jlog[:, :3, :3] = jr_inv
    jlog[:, 3:, 3:] = jr_inv
    jlog[:, :3, 3:] = -jr_inv @ q @ jr_inv
    return error, jlog
