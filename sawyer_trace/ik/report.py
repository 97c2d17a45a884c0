"""The report's figures over a path's reachable solutions: branch flips, joint steps, limit distance, and the
smallest singular value of the arm's Jacobian.

**Branch flips.** Following a pose change Δx along one IK branch moves the joints by about the (trapezoidal)
pseudo-inverse image of Δx, ½(J⁺ᵢ + J⁺ᵢ₊₁)·Δxᵢ; a solution that jumped to another branch (elbow or wrist
flipped, a joint wrapped by 2π) moves them far more. A waypoint whose joint step exceeds that prediction by
more than ``flip_threshold`` in some joint is a flip (:func:`unexplained_joint_steps`). Δx is the world-frame
pose change [Δp, rotation vector of R_{i+1}·R_iᵀ] (:func:`pose_steps`).

**Two ways to the same figures.** The sequential solver's: one eigendecomposition of J Jᵀ = U Σ² Uᵀ per
waypoint gives σ and J⁺ = Jᵀ U Σ⁻² Uᵀ. The batched and compiled solvers' (:func:`jacobian_figures`, cheaper):
J⁺Δx = Jᵀ X Δx with X = (J Jᵀ)⁻¹ = L⁻ᵀ L⁻¹ from the Cholesky factor L; the smallest singular value of J is
1/√λmax(X), and λmax(X) lies between the Rayleigh quotient of X at a vector after a few power steps and
‖X⁴‖_F^¼ (at most 6^⅛ above it), so only the waypoints whose bound interval reaches the largest lower bound
get an exact eigenvalue solve (:func:`smallest_singular_value`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from sawyer_trace.ik.problem import IKProblem
from sawyer_trace.ik.result import IKReport
from sawyer_trace.rotations import relative_rotation_vectors

#: What :func:`jacobian_figures` (or its compiled twin) returns: the predicted joint steps (M-1, n), where the
#: smallest singular value is, and its value; None when a J Jᵀ is singular.
Figures = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, int, float] | None]


def _nearest_limit(q: np.ndarray, index: np.ndarray, problem: IKProblem) -> tuple[float, str, int]:
    """The smallest distance (rad) of the solutions ``q`` (M, 7) to a joint limit, that joint, and the path
    index of the waypoint where it is."""
    distance = np.minimum(q - problem.lower, problem.upper - q)
    k_limit, j = np.unravel_index(np.argmin(distance), distance.shape)
    return float(distance[k_limit, j]), problem.arm_names[j], int(index[k_limit])


def path_report(problem: IKProblem, position: np.ndarray, quat: np.ndarray, q_all: np.ndarray,
                jacobians: np.ndarray, converged: np.ndarray, pos_err: np.ndarray, ori_err: np.ndarray,
                iterations: np.ndarray, collision: tuple[str, ...], fast: bool = False,
                compute_figures: Figures | None = None) -> IKReport:
    """The report of a path: per waypoint (N) the poses ``position`` and ``quat``, solutions ``q_all``, world
    Jacobians of the arm ``jacobians`` (N, 6, n), convergence, residuals, iterations and contacts ('' none).
    ``fast`` (the batched and compiled solvers): the figures from ``compute_figures`` (default
    :func:`jacobian_figures`); else from one eigendecomposition of J Jᵀ per waypoint (the sequential solver's
    figures)."""
    reachable = converged & np.array([not c for c in collision], dtype=bool)
    index = np.nonzero(reachable)[0]
    arm = problem.arm
    flips = np.zeros(0, dtype=int)
    max_step = max_unexplained = 0.0
    limit_distance, limit_joint, limit_index = math.inf, "", -1
    sigma, sigma_index = math.inf, -1
    figures = None
    if len(index) > 1 and fast:
        q = q_all[index][:, arm]
        figures = (compute_figures or jacobian_figures)(jacobians[index], pose_steps(position[index], quat[index]))
    if figures is not None:
        predicted, k, sigma = figures
        unexplained = np.abs(np.diff(q, axis=0) - predicted).max(axis=1)
        flips = index[1:][unexplained > problem.flip_threshold]
        max_step = float(np.abs(np.diff(q, axis=0)).max())
        max_unexplained = float(unexplained.max())
        limit_distance, limit_joint, limit_index = _nearest_limit(q, index, problem)
        sigma_index = int(index[k])
    elif len(index):
        q = q_all[index][:, arm]
        jac = jacobians[index]
        # J = U Σ Vᵀ (6 x 7): J Jᵀ = U Σ² Uᵀ gives U and σ² (a 6x6 symmetric eigenproblem, cheaper than
        # the SVD), and J⁺ = V Σ⁻¹ Uᵀ = Jᵀ U Σ⁻² Uᵀ
        squares, u = np.linalg.eigh(jac @ jac.transpose(0, 2, 1))
        squares = np.maximum(squares, 0.0)
        singular = np.sqrt(squares[:, ::-1])  # descending, as the SVD gives them
        if len(index) > 1:
            inverse = np.where(squares > 1e-24 * squares[:, -1:], 1.0 / np.maximum(squares, 1e-300), 0.0)
            pinv = jac.transpose(0, 2, 1) @ ((u * inverse[:, None, :]) @ u.transpose(0, 2, 1))  # Jᵀ U Σ⁻² Uᵀ
            unexplained = unexplained_joint_steps(q, pinv, pose_steps(position[index], quat[index]))
            flips = index[1:][unexplained > problem.flip_threshold]
            max_step = float(np.abs(np.diff(q, axis=0)).max())
            max_unexplained = float(unexplained.max())
        limit_distance, limit_joint, limit_index = _nearest_limit(q, index, problem)
        smallest = singular[:, -1]
        k = int(np.argmin(smallest))
        sigma, sigma_index = float(smallest[k]), int(index[k])
    return IKReport(position=position, converged=converged, position_error=pos_err, orientation_error=ori_err,
                    iterations=iterations, collision=collision, flip_threshold=problem.flip_threshold,
                    branch_flips=flips, max_joint_step=max_step, max_unexplained_step=max_unexplained,
                    min_limit_distance=limit_distance, min_limit_joint=limit_joint, min_limit_index=limit_index,
                    min_singular_value=sigma, min_singular_index=sigma_index)


def jacobian_figures(jac: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, int, float] | None:
    """For M >= 2 Jacobians ``jac`` (M, 6, n) of full row rank and the M-1 pose ``steps`` (M-1, 6) between them:
    the trapezoidal joint steps ½(J⁺ᵢ + J⁺ᵢ₊₁)·Δxᵢ (M-1, n) of :func:`unexplained_joint_steps`, and where the
    smallest singular value of all is, and its value (see the module). None when a J Jᵀ is singular (use the
    eigendecomposition instead)."""
    m = len(jac)
    a = jac @ jac.transpose(0, 2, 1)
    try:
        lower = np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        return None
    factor = _lower_inverse(lower.transpose(1, 2, 0))  # L⁻¹, (6, 6, M)
    if not np.isfinite(factor).all():
        return None
    factor = factor.transpose(2, 0, 1)
    inverse = factor.transpose(0, 2, 1) @ factor  # X = L⁻ᵀ L⁻¹
    rhs = np.zeros((m, 6, 2))
    rhs[1:, :, 0] = steps  # Δx_{i-1} at waypoint i
    rhs[:-1, :, 1] = steps  # Δx_i at waypoint i
    image = jac.transpose(0, 2, 1) @ (inverse @ rhs)  # (M, n, 2): J⁺ᵢΔx_{i-1}, J⁺ᵢΔxᵢ
    predicted = 0.5 * (image[:-1, :, 1] + image[1:, :, 0])
    v = np.ones((m, 6))
    for _ in range(4):
        v = np.einsum("nij,nj->ni", inverse, v)
        v /= np.linalg.norm(v, axis=1, keepdims=True)
    rayleigh = np.einsum("ni,nij,nj->n", v, inverse, v)  # <= λmax(X)
    square = inverse @ inverse
    fourth = square @ square
    upper = np.sqrt(np.sqrt(np.sqrt(np.einsum("nij,nij->n", fourth, fourth))))  # ||X⁴||_F^¼ >= λmax(X)
    if not (np.isfinite(upper).all() and (rayleigh > 0).all()):
        return None
    return (predicted, *smallest_singular_value(jac, rayleigh, upper))


def smallest_singular_value(jac: np.ndarray, rayleigh: np.ndarray, upper: np.ndarray) -> tuple[int, float]:
    """Where the smallest singular value of the Jacobians ``jac`` (M, 6, n) is, and its value, from bounds on
    λmax(X) per waypoint, X = (J Jᵀ)⁻¹ (``rayleigh`` <= λmax <= ``upper``, see :func:`jacobian_figures`): only
    the waypoints whose upper bound reaches the largest lower bound can hold it, and get an exact eigenvalue
    solve of J Jᵀ."""
    candidates = np.flatnonzero(upper >= rayleigh.max() * (1.0 - 1e-12))  # upper >= rayleigh but for rounding
    chosen = jac[candidates]
    smallest = np.sqrt(np.maximum(np.linalg.eigvalsh(chosen @ chosen.transpose(0, 2, 1))[:, 0], 0.0))
    k = int(np.argmin(smallest))
    return int(candidates[k]), float(smallest[k])


def _lower_inverse(lower: np.ndarray) -> np.ndarray:
    """Inverses of lower-triangular matrices (k, k, M) by forward substitution, vectorised over M."""
    k = lower.shape[0]
    out = np.zeros_like(lower)
    for i in range(k):
        out[i, i] = 1.0 / lower[i, i]
        for j in range(i):
            total = lower[i, j] * out[j, j]
            for t in range(j + 1, i):
                total = total + lower[i, t] * out[t, j]
            out[i, j] = -total * out[i, i]
    return out


def pose_steps(position: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """(N-1, 6) world-frame pose changes between consecutive poses: [Δp (m), rotation vector of R_{i+1}·R_iᵀ (rad)].

    ``position`` (N, 3) m, ``quat`` (N, 4) w, x, y, z.
    """
    position = np.asarray(position, dtype=float)
    quat = np.asarray(quat, dtype=float)
    steps = np.zeros((len(position) - 1, 6))
    steps[:, :3] = np.diff(position, axis=0)
    steps[:, 3:] = relative_rotation_vectors(quat)
    return steps


def unexplained_joint_steps(q: np.ndarray, pinv: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Per consecutive pair, max over joints of |Δq − ½(J⁺ᵢ + J⁺ᵢ₊₁)·Δx| (rad) (see the module).

    ``q`` (N, n) solutions, ``pinv`` (N, n, 6) pseudo-inverses J⁺ of the world-frame site Jacobians at them,
    ``steps`` (N-1, 6) the pose changes (:func:`pose_steps`).
    """
    predicted = 0.5 * np.einsum("nij,nj->ni", pinv[:-1] + pinv[1:], steps)
    return np.abs(np.diff(q, axis=0) - predicted).max(axis=1)
