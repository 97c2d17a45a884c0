"""A jerk bound on the time-optimal profile (``trajectory.jerk_limit``, rad/s³), by smoothing it in time.

The optimal profile is bang-bang in s̈: the joint accelerations jump where the binding limit changes. Averaging
the path speed ṡ(t) over a moving window of ``w`` seconds (a box filter, the profile padded with rest at both
ends) makes s̈ the difference quotient of ṡ over the window, hence continuous, and the jerk at most the jump of
the acceleration divided by w; the speeds and accelerations are averages of the optimal ones, so they stay
within the joint and tool limits wherever those limits do not change within the window (the window's span of
the path, at most ``w`` times the peak speed). ``w`` is the largest jump of a joint acceleration between
neighbouring intervals divided by the bound. The piece lasts ``w`` longer, and the distance is unchanged (the
filter keeps the integral). Where the smoothed profile still exceeds a limit at a grid point (a limit that
changes within the window), the piece is slowed uniformly by the factor that brings it back (a uniform time
scaling divides speeds by k, accelerations by k², jerks by k³).
"""

from __future__ import annotations

import numpy as np

from sawyer_trace.trajectory.topp import interval_times

TIME_STEP = 5e-4
"""Spacing (s) of the time grid the profile is smoothed on."""


def joint_accelerations(path, x: np.ndarray, u: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """(I, n) the joint accelerations at the start of every interval: q′ u + q″ x."""
    dq0, ddq0, _, _ = path.end_derivatives()
    return dq0[:, joints] * u[:, None] + ddq0[:, joints] * x[:-1, None]


def window(path, x: np.ndarray, u: np.ndarray, jerk: float, joints: np.ndarray) -> float:
    """The smoothing window (s) for a jerk bound: the largest jump of a joint acceleration (between neighbouring
    intervals, and from and to rest) divided by the bound."""
    acc = joint_accelerations(path, x, u, joints)
    jump = float(np.abs(np.diff(acc, axis=0)).max()) if len(acc) > 1 else 0.0
    jump = max(jump, float(np.abs(acc[0]).max()), float(np.abs(acc[-1]).max()))
    return jump / jerk


def sliding_min(s: np.ndarray, values: np.ndarray, reach: float) -> np.ndarray:
    """(K,) the least of ``values`` (K,) over the knots within ``reach`` of each knot ``s`` (increasing): a
    sparse table of minima over power-of-two spans, two lookups per knot."""
    lo = np.searchsorted(s, s - reach, side="left")
    hi = np.searchsorted(s, s + reach, side="right")  # exclusive
    table = [values]
    span = 1
    while 2 * span <= len(values):
        prev = table[-1]
        table.append(np.minimum(prev[:-span], prev[span:]))
        span *= 2
    length = hi - lo
    level = np.floor(np.log2(np.maximum(length, 1))).astype(int)
    out = np.empty_like(values)
    for k in np.unique(level):
        rows = level == k
        width = 1 << k
        out[rows] = np.minimum(table[k][lo[rows]], table[k][hi[rows] - width])
    return out


def smooth_profile(path, x: np.ndarray, u: np.ndarray, width: float):
    """The profile (x = ṡ², u = s̈ at the knots) of one piece (rest to rest) with ṡ(t) averaged over ``width``
    seconds (see the module), and its table on a time grid of :data:`TIME_STEP`: (t, s from the piece's start,
    ṡ), which the trajectory interpolates (the knots alone are too far apart in time for a smooth s̈)."""
    h = path.h
    dt = interval_times(h, x)
    knot_t = np.r_[0.0, np.cumsum(dt)]
    total = knot_t[-1]
    grid = np.arange(0.0, total + TIME_STEP, TIME_STEP)
    i = np.clip(np.searchsorted(knot_t, grid, side="right") - 1, 0, len(h) - 1)
    speed = np.maximum(np.sqrt(x[i]) + u[i] * (grid - knot_t[i]), 0.0)
    speed[-1] = 0.0
    n = max(1, int(round(width / TIME_STEP)))
    smooth = np.convolve(speed, np.ones(n) / n, mode="full")  # zero padding: at rest before and after
    s_grid = np.r_[0.0, np.cumsum(0.5 * (smooth[1:] + smooth[:-1]) * TIME_STEP)]
    length = path.s[-1] - path.s[0]
    s_grid *= length / s_grid[-1]
    t_smooth = np.arange(len(smooth)) * TIME_STEP
    t_knot = np.interp(path.s - path.s[0], s_grid, t_smooth)
    v_knot = np.interp(t_knot, t_smooth, smooth)
    v_knot[0] = v_knot[-1] = 0.0
    x_new = v_knot ** 2
    u_new = (x_new[1:] - x_new[:-1]) / (2.0 * h)
    return x_new, u_new, (t_smooth, s_grid, smooth)


def uniform_slowdown(x: np.ndarray, u: np.ndarray, table, factor: float):
    """The profile (and its table) run ``factor`` (≥ 1) times slower: t·k, ṡ / k, s̈ / k²."""
    k2 = factor * factor
    return x / k2, u / k2, None if table is None else (table[0] * factor, table[1], table[2] / factor)
