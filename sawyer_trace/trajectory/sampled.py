"""The limits of a timed piece between its grid points: the trajectory it will be sampled from, checked densely.

TOPP-RA holds the joint limits at the grid points (both ends of every interval, at the knots' ṡ² and the
interval's s̈). Between them the joint path's slope and curvature change, and with a jerk bound the profile
followed is the smoothed table, not the knots' (x, u): a sampled plan can pass a limit by a little (0.2 % on the
text scene with ``acceleration_limit = 3``). :func:`sampled_ratios` evaluates the piece as the trajectory will
(:func:`table_parameter`, the cubic q(s)) on the table's time grid, at the quarters of its steps and at both
sides of every knot, and gives per knot the worst ratio of a joint speed, joint acceleration, torque (its
coefficients interpolated linearly along each interval from the rows' ends) or tool speed to its limit, in the
units of x = ṡ² (a speed ratio squared), so that the timing can lower its bound where a ratio passes 1.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

SAMPLED_AIM = 0.999
"""The dense check holds the sampled plan within this fraction of each limit (the sampling of ``plan.npz``
falls between the check's points)."""


CAP_TOLERANCE = 1e-4
"""The tool speed may pass its cap by this fraction (the jerk smoothing's rescaling of s to the path's length)."""


def table_parameter(table: tuple[np.ndarray, np.ndarray, np.ndarray] | np.ndarray, t: np.ndarray,
                    side: Literal["left", "right"] = "right") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s, ṡ and s̈ at times ``t`` of a table (t, s, ṡ): the cubic Hermite of (s, ṡ) between its times (exact
    where s̈ is constant between them). ṡ is clipped at 0. At a table time s̈ is the step's after it
    (``side = "right"``) or before it (``"left"``)."""
    tt, ts, tv = table
    j = np.clip(np.searchsorted(tt, t, side=side) - 1, 0, len(tt) - 2)
    span = tt[j + 1] - tt[j]
    r = (t - tt[j]) / span
    s0, s1, v0, v1 = ts[j], ts[j + 1], tv[j] * span, tv[j + 1] * span
    r2, r3 = r * r, r * r * r
    s = (2 * r3 - 3 * r2 + 1) * s0 + (r3 - 2 * r2 + r) * v0 + (-2 * r3 + 3 * r2) * s1 + (r3 - r2) * v1
    sd = ((6 * r2 - 6 * r) * s0 + (3 * r2 - 4 * r + 1) * v0 + (-6 * r2 + 6 * r) * s1 + (3 * r2 - 2 * r) * v1) / span
    sdd = ((12 * r - 6) * s0 + (6 * r - 4) * v0 + (-12 * r + 6) * s1 + (6 * r - 2) * v1) / (span * span)
    return s, np.maximum(sd, 0.0), sdd


def check_points(path, table) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where the piece is checked: (interval, σ, ṡ, s̈) of the table's times, the quarters of every step between
    them and both sides of every knot (s̈ steps there without a jerk bound)."""
    tt = np.asarray(table[0])
    step = np.diff(tt)
    times = np.r_[tt, tt[:-1] + 0.25 * step, tt[:-1] + 0.5 * step, tt[:-1] + 0.75 * step]
    s, sd, sdd = table_parameter(table, times)
    i, sigma = path.locate(s)
    rel = path.s - path.s[0]
    # the knots, from both sides, at the moment the table passes them
    knot_t = np.interp(rel, np.asarray(table[1]), tt)
    _, ksd, ksdd = table_parameter(table, knot_t)
    _, _, lsdd = table_parameter(table, knot_t, side="left")  # approached from before (a step of s̈ there)
    inner = np.arange(1, len(rel) - 1)
    left, right = inner - 1, inner
    i = np.r_[i, left, right, 0, len(path.h) - 1]
    sigma = np.r_[sigma, path.h[left], np.zeros(len(right)), 0.0, path.h[-1]]
    sd = np.r_[sd, ksd[inner], ksd[inner], ksd[0], ksd[-1]]
    sdd = np.r_[sdd, lsdd[inner], ksdd[inner], ksdd[0], lsdd[-1]]
    return i, sigma, sd, sdd


def sampled_ratios(path, table, limits, joints: np.ndarray, torque_ends=None, torque_limit=None,
                   caps: np.ndarray | None = None) -> np.ndarray:
    """(K,) per knot the worst ratio (in units of ṡ²: a speed's ratio squared, an acceleration's or a torque's
    dynamic part as it is) of the piece's sampled trajectory to the limits, over the check points of its two
    intervals (:func:`check_points`). ``limits``: :class:`~sawyer_trace.trajectory.exact.Limits`;
    ``torque_ends``: ((a, b, c) at the intervals' starts, (a, b, c) at their ends), each (I, R) for the
    ``torque_limit`` (R,) columns; ``caps`` (I,) the tool-speed caps."""
    i, sigma, sd, sdd = check_points(path, table)
    dq, ddq = path.derivatives(i, sigma, joints)
    x = (sd * sd)[:, None]
    vel = np.abs(dq) * sd[:, None] / limits.velocity[joints]
    acc = np.abs(ddq * x + dq * sdd[:, None]) / limits.acceleration[joints]
    ratio = np.maximum((vel * vel).max(axis=1), acc.max(axis=1))
    if caps is not None:
        # the cap is a target (at it, not under it), to the smoothing's rounding
        ratio = np.maximum(ratio, (sd / caps[i]) ** 2 * SAMPLED_AIM / (1.0 + CAP_TOLERANCE) ** 2)
    if torque_ends is not None and torque_limit is not None and len(torque_limit):
        f = (sigma / path.h[i])[:, None]
        (a0, b0, c0), (a1, b1, c1_) = torque_ends
        ta = a0[i] + f * (a1[i] - a0[i])
        tb = b0[i] + f * (b1[i] - b0[i])
        tc = c0[i] + f * (c1_[i] - c0[i])
        dynamic = ta * sdd[:, None] + tb * x
        room = np.where(dynamic >= 0, torque_limit - tc, torque_limit + tc)
        with np.errstate(divide="ignore", invalid="ignore"):
            t_ratio = np.where(room > 0, np.abs(dynamic) / room, np.where(np.abs(dynamic) > 0, np.inf, 0.0))
        ratio = np.maximum(ratio, t_ratio.max(axis=1))
    per_interval = np.zeros(len(path.h))
    np.maximum.at(per_interval, i, ratio)
    return np.maximum(np.r_[per_interval, 0.0], np.r_[0.0, per_interval]) / SAMPLED_AIM


def sampled_jerk(path, table, joints: np.ndarray) -> float:
    """The largest joint jerk (rad/s³) of the piece as the trajectory follows its table: the joint accelerations
    q″ ṡ² + q′ s̈ at the middle of every step of the table, differenced over the steps (so a jump of s̈ or of q″
    between two steps counts as that jump over one step), and from rest at the start and to rest at the end
    (over half a step)."""
    tt = np.asarray(table[0])
    if len(tt) < 3:
        return 0.0
    mid = 0.5 * (tt[1:] + tt[:-1])
    s, sd, sdd = table_parameter(table, mid)
    dq, ddq = path.derivatives(*path.locate(s), joints)
    acc = ddq * (sd * sd)[:, None] + dq * sdd[:, None]
    # from rest and to rest: the pieces before and after start and end at rest with no acceleration
    rest = np.zeros((1, acc.shape[1]))
    times = np.r_[tt[0], mid, tt[-1]]
    return float((np.abs(np.diff(np.vstack([rest, acc, rest]), axis=0)) / np.diff(times)[:, None]).max())


__all__ = ["CAP_TOLERANCE", "SAMPLED_AIM", "check_points", "sampled_jerk", "sampled_ratios", "table_parameter"]
