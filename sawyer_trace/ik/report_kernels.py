"""The report's per-waypoint figures compiled with numba (the compiled solver's report; the ``fast`` extra).

:func:`figures` does, waypoint by waypoint in scalar loops, what :func:`sawyer_trace.ik.report.jacobian_figures`
does in batched numpy: X = (J Jᵀ)⁻¹ = L⁻ᵀ L⁻¹ from the Cholesky factor L of J Jᵀ, the trapezoidal joint steps
½(J⁺ᵢ + J⁺ᵢ₊₁)·Δxᵢ with J⁺Δx = Jᵀ X Δx, and the bounds on λmax(X) (the Rayleigh quotient after four power steps,
‖X⁴‖_F^¼) from which :func:`sawyer_trace.ik.report.smallest_singular_value` finds the smallest singular value.
The same figures to rounding (``tests/test_ik_compiled.py``); :func:`sawyer_trace.ik.compiled.jacobian_figures`
hands them their arrays. Compiled with :func:`sawyer_trace.ik.kernels.jit` (plain Python without numba).
"""

from __future__ import annotations

import math

import numpy as np

from sawyer_trace.ik.kernels import jit


@jit
def figures(jac, steps, predicted, rayleigh, upper):
    """Per waypoint: the pieces of :func:`sawyer_trace.ik.report.jacobian_figures`. ``predicted`` (M-1, n) gets the
    trapezoidal joint steps ½(J⁺ᵢΔxᵢ + J⁺ᵢ₊₁Δxᵢ), ``rayleigh`` and ``upper`` (M,) the bounds on λmax(X), X =
    (J Jᵀ)⁻¹. False where a J Jᵀ is not positive definite or a figure is not finite."""
    m, rows, n = jac.shape
    a = np.empty((rows, rows))
    lower = np.empty((rows, rows))
    inverse = np.empty((rows, rows))
    x = np.empty((rows, rows))
    square = np.empty((rows, rows))
    v = np.empty(rows)
    u = np.empty(rows)
    image = np.empty(n)
    for t in range(m):
        j = jac[t]
        _gram(j, a)
        for c in range(rows):  # Cholesky, a = L Lᵀ; ``inverse`` gets 1 / L_cc on its diagonal
            total = a[c, c]
            for k in range(c):
                total -= lower[c, k] * lower[c, k]
            if not total > 0.0:
                return False
            lower[c, c] = math.sqrt(total)
            reciprocal = 1.0 / lower[c, c]
            inverse[c, c] = reciprocal
            for r in range(c + 1, rows):
                total = a[r, c]
                for k in range(c):
                    total -= lower[r, k] * lower[c, k]
                lower[r, c] = total * reciprocal
        for c in range(rows):  # L⁻¹ by forward substitution
            for r in range(c):
                inverse[r, c] = 0.0
            for r in range(c + 1, rows):
                total = 0.0
                for k in range(c, r):
                    total += lower[r, k] * inverse[k, c]
                inverse[r, c] = -total * inverse[r, r]
        for r in range(rows):  # X = L⁻ᵀ L⁻¹ (symmetric)
            for s in range(r + 1):
                total = 0.0
                for k in range(r, rows):
                    total += inverse[k, r] * inverse[k, s]
                x[r, s] = total
                x[s, r] = total
        for side in range(2):  # J⁺Δx = Jᵀ X Δx for the step before (side 0) and after (side 1) waypoint t
            step = t - 1 if side == 0 else t
            if step < 0 or step >= m - 1:
                continue
            for r in range(rows):
                total = 0.0
                for s in range(rows):
                    total += x[r, s] * steps[step, s]
                u[r] = total
            for k in range(n):
                total = 0.0
                for r in range(rows):
                    total += j[r, k] * u[r]
                image[k] = total
            for k in range(n):
                if side == 1:
                    predicted[step, k] = image[k]
                else:
                    predicted[step, k] = 0.5 * (predicted[step, k] + image[k])
        for r in range(rows):
            v[r] = 1.0
        for _ in range(4):  # power steps
            norm = 0.0
            for r in range(rows):
                total = 0.0
                for s in range(rows):
                    total += x[r, s] * v[s]
                u[r] = total
                norm += total * total
            scale = 1.0 / math.sqrt(norm)
            for r in range(rows):
                v[r] = u[r] * scale
        total = 0.0
        for r in range(rows):
            for s in range(rows):
                total += v[r] * x[r, s] * v[s]
        rayleigh[t] = total
        _gram(x, square)  # X² (X symmetric)
        total = 0.0  # ||X⁴||_F² from the upper triangle of the symmetric X⁴ = (X²)²
        for r in range(rows):
            for s in range(r, rows):
                entry = 0.0
                for k in range(rows):
                    entry += square[r, k] * square[k, s]
                total += entry * entry if s == r else 2.0 * entry * entry
        upper[t] = math.sqrt(math.sqrt(math.sqrt(total)))
        if not (math.isfinite(upper[t]) and rayleigh[t] > 0.0):
            return False
    return True


@jit(inline=True)
def _gram(m, out):
    """out = m mᵀ (symmetric: each entry computed once)."""
    rows, columns = m.shape
    for r in range(rows):
        for s in range(r + 1):
            total = 0.0
            for k in range(columns):
                total += m[r, k] * m[s, k]
            out[r, s] = total
            out[s, r] = total
