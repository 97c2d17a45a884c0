"""Time-optimal timing of a fixed path by reachability analysis (TOPP-RA, Pham & Pham 2018), numpy only.

The path is a grid ``s_0 < … < s_N``; the state at grid point i is ``x_i = ṡ_i²`` and the control on interval i
(from ``s_i`` to ``s_{i+1}``, length ``Δ_i``) is a constant ``u_i = s̈``, so ``x_{i+1} = x_i + 2 Δ_i u_i``. Every
constraint of interval i is linear in (u_i, x_i): ``lo ≤ a u + b x ≤ hi`` (joint accelerations
``q′ u + q″ x``, torques ``a(s) u + b(s) x + c(s)``, at both ends of the interval), plus ``0 ≤ x_i ≤ x̄_i``
(joint and tool speeds).

1. **Backward pass** (controllable sets): ``K_N = {0}`` (rest at the end); ``K_i`` is the interval of x_i
   from which some admissible u_i reaches ``K_{i+1}``. The set of (x, u) admissible on an interval is a convex
   polygon; its x-range with the strip ``x + 2Δu ∈ K_{i+1}`` is found in closed form: every constraint bounds u
   from below or above by a line in x, and x is feasible exactly where every lower line lies below every upper
   line (pairs of static rows are computed once for all intervals, vectorised; only the pairs with the strip
   change from step to step).
2. **Forward pass**: from ``x_0 = 0`` take on each interval the largest admissible u that stays in
   ``K_{i+1}``. This greedy profile is time-optimal (the theorem of TOPP-RA).

The time of interval i is ``2 Δ_i / (ṡ_i + ṡ_{i+1})``.
"""

from __future__ import annotations

import numpy as np

from sawyer_trace.errors import UserError

_EPS_A = 1e-12
_BIG = 1e300


class Infeasible(UserError):
    """No admissible timing: the path cannot be followed from rest to rest within the limits (at some point
    even standing still breaks a limit, e.g. a torque limit under gravity)."""


def _u_bounds(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Rows ``lo ≤ a u + b x ≤ hi`` as ``u ≥ αl + βl x`` and ``u ≤ αu + βu x`` (N, R) each, plus the x-only
    bounds of rows with a ≈ 0: (N,) lower and upper bounds of x."""
    small = np.abs(a) <= _EPS_A
    safe = np.where(small, 1.0, a)
    pos = a > 0
    # u ≥ (lo − b x)/a when a > 0; u ≥ (hi − b x)/a when a < 0
    al = np.where(pos, lo, hi) / safe
    au = np.where(pos, hi, lo) / safe
    beta = -b / safe
    al = np.where(small, -_BIG, al)
    au = np.where(small, _BIG, au)
    beta = np.where(small, 0.0, beta)
    # rows with a ≈ 0: lo ≤ b x ≤ hi
    bsafe = np.where(np.abs(b) > 0, b, 1.0)
    x_hi = np.where(small & (b > 0), hi / bsafe, np.where(small & (b < 0), lo / bsafe, _BIG))
    x_lo = np.where(small & (b > 0), lo / bsafe, np.where(small & (b < 0), hi / bsafe, -_BIG))
    return al, beta, au, beta.copy(), x_lo.max(axis=1), x_hi.min(axis=1)


_PAIR_BLOCK = 2048


def _pair_bounds(al, bl, au, bu) -> tuple[np.ndarray, np.ndarray]:
    """x-range where every lower line αl + βl x lies at or below every upper line αu + βu x: (N,) lo, hi
    (in blocks of intervals, to bound the memory of the N × R × R pairs)."""
    n = len(al)
    lo, hi = np.empty(n), np.empty(n)
    for k in range(0, n, _PAIR_BLOCK):
        sl = slice(k, k + _PAIR_BLOCK)
        d = bl[sl, :, None] - bu[sl, None, :]  # (βl − βu) x ≤ αu − αl
        rhs = au[sl, None, :] - al[sl, :, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = rhs / d
        hi[sl] = np.where(d > 0, ratio, _BIG).reshape(len(d), -1).min(axis=1)
        lo[sl] = np.where(d < 0, ratio, -_BIG).reshape(len(d), -1).max(axis=1)
    return lo, hi


def static_bounds(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N,) the largest x = ṡ² at which interval i's rows admit some u at all (whatever the neighbours)."""
    al, bl, au, bu, _, xr_hi = _u_bounds(a, b, lo, hi)
    return np.minimum(_pair_bounds(al, bl, au, bu)[1], xr_hi)


def solve(delta: np.ndarray, a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray,
          x_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The time-optimal (x, u) from rest to rest: ``delta`` (N,) interval lengths; rows ``lo ≤ a u + b x ≤ hi``
    (N, R) per interval; ``x_max`` (N+1,) the bound on x at each grid point. Returns x (N+1,) and u (N,).
    Raises :class:`Infeasible` where no timing exists."""
    n = len(delta)
    al, bl, au, bu, xr_lo, xr_hi = _u_bounds(a, b, lo, hi)
    p_lo, p_hi = _pair_bounds(al, bl, au, bu)
    static_lo = np.maximum(np.maximum(p_lo, xr_lo), 0.0)
    static_hi = np.minimum(np.minimum(p_hi, xr_hi), x_max[:-1])
    k_lo = np.zeros(n + 1)
    k_hi = np.zeros(n + 1)
    inv2d = 1.0 / (2.0 * delta)
    # the strip rows: u ≥ (k_lo − x)/(2Δ), u ≤ (k_hi − x)/(2Δ): slopes −1/(2Δ)
    d_up = -inv2d[:, None] - bu  # strip lower vs static uppers: (−1/2Δ − βu) x ≤ αu − k_lo/2Δ
    d_lo = bl + inv2d[:, None]  # static lowers vs strip upper: (βl + 1/2Δ) x ≤ k_hi/2Δ − αl
    for i in range(n - 1, -1, -1):
        lo_i, hi_i = static_lo[i], static_hi[i]
        r1 = au[i] - k_lo[i + 1] * inv2d[i]
        d1 = d_up[i]
        r2 = k_hi[i + 1] * inv2d[i] - al[i]
        d2 = d_lo[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            q1 = r1 / d1
            q2 = r2 / d2
        hi_i = min(hi_i, q1[d1 > 0].min(initial=_BIG), q2[d2 > 0].min(initial=_BIG))
        lo_i = max(lo_i, q1[d1 < 0].max(initial=-_BIG), q2[d2 < 0].max(initial=-_BIG))
        if hi_i < lo_i - 1e-12 * max(1.0, abs(hi_i)):
            raise Infeasible(f"no admissible timing at path sample {i} of {n}: the limits cannot be met there "
                             "even at rest (lower trajectory.torque_fraction's demand or check the path)")
        k_lo[i], k_hi[i] = max(lo_i, 0.0), max(hi_i, 0.0)
    if k_lo[0] > 0:
        raise Infeasible("the path cannot start from rest within the limits")
    x = np.zeros(n + 1)
    u = np.zeros(n)
    for i in range(n):
        xi = x[i]
        upper = min((au[i] + bu[i] * xi).min(), (k_hi[i + 1] - xi) * inv2d[i])
        lower = max((al[i] + bl[i] * xi).max(), (k_lo[i + 1] - xi) * inv2d[i])
        ui = upper if upper >= lower else lower
        xn = min(max(xi + 2.0 * delta[i] * ui, k_lo[i + 1]), k_hi[i + 1])
        u[i] = (xn - xi) * inv2d[i]
        x[i + 1] = xn
    return x, u


def interval_times(delta: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(N,) s: the duration of each interval, ``2Δ / (ṡ_i + ṡ_{i+1})``."""
    v = np.sqrt(np.maximum(x, 0.0))
    return 2.0 * delta / np.maximum(v[:-1] + v[1:], 1e-300)
