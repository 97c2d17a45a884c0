"""The numba-compiled kernels of the IK (``ik.compiled = true``; the ``fast`` extra): the sequential solver's
per-waypoint loop and the report's per-waypoint figures, written out in scalar loops.

The same problem as :mod:`sawyer_trace.ik.step`, term for term (mink's FrameTask or AxisAlignTask, PostureTask
with the warm start as its target, ConfigurationLimit as a box; Levenberg-Marquardt and global damping), and
the same path semantics as :meth:`~sawyer_trace.ik.solver.PathIK.solve_path_sequential`: every waypoint
iterates from the previous reachable solution, with full steps, until both residuals are within tolerance or
the iteration cap is hit. What changes is who does the arithmetic: one compiled loop over the whole path
(:func:`solve_path`) does, per iteration,

* the forward kinematics and world Jacobian of the arm's chain of hinges (the folded constants of
  :class:`sawyer_trace.kinematics.HingeChain`: one constant 3x3 product and one z rotation per body;
  :func:`chain_site`);
* mink's SE(3) error e = log(T⁻¹ T*) and its Jacobian −Jlog(T*⁻¹ T)·ᵇJ (:func:`se3_error_jlog`, as
  :func:`sawyer_trace.ik.se3.se3_rminus_jlog` for one frame);
* the QP  min ½ Δqᵀ H Δq + cᵀ Δq  s.t.  l ≤ Δq ≤ u,  by Cholesky where the unconstrained minimiser lies in the
  box (almost always: it is then the QP's solution, H being positive definite), else by a primal active-set
  method on the box (:func:`box_qp`), which ends at the QP's unique minimiser as daqp does.

The numbers equal the Python solver's to rounding (``tests/test_ik_compiled.py`` checks a step against
:meth:`~sawyer_trace.ik.step.WaypointIK.step` to 1e-9, :func:`box_qp` against daqp, and whole paths against
the sequential solver). :mod:`sawyer_trace.ik.compiled` hands the kernels their arrays.

numba is an optional import, here only: without it the functions stay plain Python (:func:`compiled_available`
says which). numba compiles the loop on a machine's first use (about half a minute on 2 cores) and caches it
next to this file, or in ``NUMBA_CACHE_DIR``; later processes load it in a third of a second.
"""

from __future__ import annotations

import math
from types import ModuleType

import numpy as np

from sawyer_trace.errors import UserError

numba: ModuleType | None
try:
    import numba
except ImportError:  # the ``fast`` extra is not installed: :func:`compiled_available` says so
    numba = None

#: Steps after which the active-set method gives up (on a 7-joint box it ends in a few).
BOX_ITERATIONS = 64


def compiled_available() -> bool:
    """Whether numba is installed (``pip install 'sawyer-trace[fast]'``): the kernels are compiled."""
    return numba is not None


def require_compiled(file: str | None = None) -> None:
    """Raise the :class:`~sawyer_trace.errors.UserError` of ``ik.compiled = true`` without numba."""
    if not compiled_available():
        raise UserError("true needs numba, which is not installed: pip install 'sawyer-trace[fast]' (or set "
                        "ik.compiled = false)", file=file, field="ik.compiled")


def compiled_loaded() -> bool:
    """Whether this process has the compiled loop already (else its first call loads it from numba's cache, or
    compiles it: about half a minute, once per machine and version)."""
    return compiled_available() and bool(solve_path.signatures)


def jit(function=None, *, inline: bool = False):
    """numba.njit (cached, no GIL, numpy's float rules); ``inline``: inlined into its callers (every helper of
    :func:`solve_path` is: a call between compiled functions passes each array with a reference count, which
    cost the loop a third of its time; the inlining doubles the compile time)."""
    if function is None:
        return lambda f: jit(f, inline=inline)
    if numba is None:
        return function
    return numba.njit(cache=True, nogil=True, error_model="numpy", inline="always" if inline else "never")(function)


# --------------------------------------------------------------------------------------------- small linear algebra


@jit(inline=True)
def _cholesky_solve(a, b, free, count, out, lower):
    """Solve a[F, F] x = b[F] for the first ``count`` indices F of ``free`` (a symmetric positive definite) into
    out[F], the rest of ``out`` left alone; False if not positive definite. ``lower`` (>= count, >= count) is
    scratch for the Cholesky factor (its diagonal stored as reciprocals)."""
    for j in range(count):  # column by column; lower[j, j] holds the reciprocal of the factor's diagonal
        fj = free[j]
        total = a[fj, fj]
        for k in range(j):
            total -= lower[j, k] * lower[j, k]
        if total <= 0.0:
            return False
        root = math.sqrt(total)
        inverse = 1.0 / root
        lower[j, j] = inverse
        for i in range(j + 1, count):
            lower[i, j] = a[free[i], fj]
        for k in range(j):
            factor = lower[j, k]
            for i in range(j + 1, count):
                lower[i, j] -= lower[i, k] * factor
        for i in range(j + 1, count):
            lower[i, j] *= inverse
    for i in range(count):  # forward, in place in out[F]
        total = b[free[i]]
        for k in range(i):
            total -= lower[i, k] * out[free[k]]
        out[free[i]] = total * lower[i, i]
    for i in range(count - 1, -1, -1):
        total = out[free[i]]
        for k in range(i + 1, count):
            total -= lower[k, i] * out[free[k]]
        out[free[i]] = total * lower[i, i]
    return True


@jit(inline=True)
def box_qp(h, c, lower, upper, x, work, index, at, factor):
    """x = argmin ½ xᵀ h x + cᵀ x subject to lower ≤ x ≤ upper, h positive definite. Returns 1 when solved, 0
    when the active-set method hit :data:`BOX_ITERATIONS`, −1 when h is not positive definite, −2 when the box
    is empty. ``work`` (2, n), ``index`` (n,), ``at`` (n,) and ``factor`` (n, n) are scratch.

    First the unconstrained minimiser −h⁻¹c: if it lies in the box, it is the answer. Else a primal active-set
    method (Nocedal & Wright, Algorithm 16.3, for bounds): from the feasible point nearest 0, with the bounds it
    lies on as the working set, solve for the free variables with the fixed ones at their bounds; step towards
    that point as far as the box allows, adding the bound that stops the step; at the point, drop the fixed
    variable whose multiplier (the gradient hx + c, signed by its bound) is most negative, or stop when none is.
    """
    n = len(c)
    rhs, target = work[0], work[1]
    for i in range(n):
        if lower[i] > upper[i]:
            return -2
        rhs[i] = -c[i]
        index[i] = i
    if not _cholesky_solve(h, rhs, index, n, x, factor):
        return -1
    inside = True
    for i in range(n):
        if x[i] < lower[i] or x[i] > upper[i]:
            inside = False
    if inside:
        return 1
    for i in range(n):  # 0 free, -1 on its lower bound, +1 on its upper bound
        x[i], at[i] = 0.0, 0
        if lower[i] > 0.0:
            x[i], at[i] = lower[i], -1
        elif upper[i] < 0.0:
            x[i], at[i] = upper[i], 1
    for _ in range(BOX_ITERATIONS):
        count = 0
        for i in range(n):
            target[i] = x[i]
            if at[i] == 0:
                index[count] = i
                count += 1
        if count:
            for a in range(count):
                i = index[a]
                total = -c[i]
                for j in range(n):
                    if at[j] != 0:
                        total -= h[i, j] * x[j]
                rhs[i] = total
            if not _cholesky_solve(h, rhs, index, count, target, factor):
                return -1
        step, blocking, side = 1.0, -1, 0
        for a in range(count):
            i = index[a]
            move = target[i] - x[i]
            if move < 0.0 and target[i] < lower[i]:
                length = (lower[i] - x[i]) / move
                if length < step:
                    step, blocking, side = length, i, -1
            elif move > 0.0 and target[i] > upper[i]:
                length = (upper[i] - x[i]) / move
                if length < step:
                    step, blocking, side = length, i, 1
        if blocking >= 0:
            for a in range(count):
                i = index[a]
                x[i] += step * (target[i] - x[i])
            x[blocking] = lower[blocking] if side < 0 else upper[blocking]
            at[blocking] = side
            continue
        for a in range(count):
            i = index[a]
            x[i] = target[i]
        scale = 1.0
        for i in range(n):
            scale = max(scale, abs(c[i]), abs(h[i, i] * x[i]))
        worst, drop = -1e-13 * scale, -1  # rounding must not drop a bound that holds
        for i in range(n):
            if at[i] != 0:
                gradient = c[i]
                for j in range(n):
                    gradient += h[i, j] * x[j]
                multiplier = gradient if at[i] < 0 else -gradient
                if multiplier < worst:
                    worst, drop = multiplier, i
        if drop < 0:
            return 1
        at[drop] = 0
    return 0


# --------------------------------------------------------------------------------------------- SE(3)


@jit(inline=True)
def _series(theta, t2, small, c0, c1, c2, kind):
    """The coefficient ``kind`` of :func:`sawyer_trace.ik.se3.se3_rminus_jlog`: exact at θ >= ``small``, else its
    Taylor series c0 + c1 θ² + c2 θ⁴."""
    if theta < small:
        return c0 + c1 * t2 + c2 * t2 * t2
    if kind == 0:  # d = 1/θ² − (1 + cos θ) / (2 θ sin θ)
        return 1.0 / t2 - (1.0 + math.cos(theta)) / (2.0 * theta * math.sin(theta))
    if kind == 1:  # (θ − sin θ) / θ³
        return (theta - math.sin(theta)) / (t2 * theta)
    if kind == 2:  # (θ² + 2 cos θ − 2) / (2 θ⁴)
        return (t2 + 2.0 * math.cos(theta) - 2.0) / (2.0 * t2 * t2)
    return (2.0 * theta - 3.0 * math.sin(theta) + theta * math.cos(theta)) / (2.0 * t2 * t2 * theta)


@jit(inline=True)
def _skew(v, out):
    out[0, 0], out[0, 1], out[0, 2] = 0.0, -v[2], v[1]
    out[1, 0], out[1, 1], out[1, 2] = v[2], 0.0, -v[0]
    out[2, 0], out[2, 1], out[2, 2] = -v[1], v[0], 0.0


@jit(inline=True)
def _so3_log(m, out):
    """Rotation vector of the rotation matrix ``m`` through its unit quaternion, w >= 0 (Shepperd's method, as
    :func:`sawyer_trace.rotations.matrices_to_quats`)."""
    squares = (1.0 + m[0, 0] + m[1, 1] + m[2, 2], 1.0 + m[0, 0] - m[1, 1] - m[2, 2],
               1.0 - m[0, 0] + m[1, 1] - m[2, 2], 1.0 - m[0, 0] - m[1, 1] + m[2, 2])
    branch = 0
    for k in range(1, 4):
        if squares[k] > squares[branch]:
            branch = k
    big = math.sqrt(max(squares[branch], 1e-300)) / 2.0
    quarter = 0.25 / big
    d21, d02, d10 = m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]
    s01, s02, s12 = m[0, 1] + m[1, 0], m[0, 2] + m[2, 0], m[1, 2] + m[2, 1]
    if branch == 0:
        w, x, y, z = big, d21 * quarter, d02 * quarter, d10 * quarter
    elif branch == 1:
        w, x, y, z = d21 * quarter, big, s01 * quarter, s02 * quarter
    elif branch == 2:
        w, x, y, z = d02 * quarter, s01 * quarter, big, s12 * quarter
    else:
        w, x, y, z = d10 * quarter, s02 * quarter, s12 * quarter, big
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    scale = 2.0 * math.atan2(s, w) / s if s > 1e-12 else 2.0 / max(w, 1e-300)
    out[0], out[1], out[2] = x * scale, y * scale, z * scale


@jit(inline=True)
def _mat3(a, b, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@jit(inline=True)
def se3_error_jlog(target_rot, target_pos, rot, pos, error, jlog, m3):
    """mink's ``target.minus(frame)`` = log(frame⁻¹ target) into ``error`` (6,), [v, ω], and jlog(target⁻¹ frame)
    into ``jlog`` (6, 6): :func:`sawyer_trace.ik.se3.se3_rminus_jlog` for one frame. ``m3`` (>= 14, 3, 3) is
    scratch space."""
    rel, big_phi, phi2, v_inv, p, fp, pf, fpf, ff, q = m3[0], m3[1], m3[2], m3[3], m3[4], m3[5], m3[6], m3[7], \
        m3[8], m3[9]
    a3, b3, c3, d3 = m3[10], m3[11], m3[12], m3[13]
    for i in range(3):
        for j in range(3):
            rel[i, j] = rot[0, i] * target_rot[0, j] + rot[1, i] * target_rot[1, j] + rot[2, i] * target_rot[2, j]
    t0, t1, t2_ = target_pos[0] - pos[0], target_pos[1] - pos[1], target_pos[2] - pos[2]
    rel_pos0 = rot[0, 0] * t0 + rot[1, 0] * t1 + rot[2, 0] * t2_
    rel_pos1 = rot[0, 1] * t0 + rot[1, 1] * t1 + rot[2, 1] * t2_
    rel_pos2 = rot[0, 2] * t0 + rot[1, 2] * t1 + rot[2, 2] * t2_
    _so3_log(rel, error[3:])
    phi0, phi1, phi2_ = error[3], error[4], error[5]
    t2 = phi0 * phi0 + phi1 * phi1 + phi2_ * phi2_
    theta = math.sqrt(t2)
    _skew(error[3:], big_phi)
    _mat3(big_phi, big_phi, phi2)
    d = _series(theta, t2, 0.05, 1.0 / 12.0, 1.0 / 720.0, 1.0 / 30240.0, 0)
    for i in range(3):
        for j in range(3):
            # V⁻¹(φ) = I − ½Φ + dΦ²; the same matrix is Jr⁻¹(φ') = I + ½[φ']x + d[φ']x² for φ' = −φ
            v_inv[i, j] = (1.0 if i == j else 0.0) - 0.5 * big_phi[i, j] + d * phi2[i, j]
    for i in range(3):
        error[i] = v_inv[i, 0] * rel_pos0 + v_inv[i, 1] * rel_pos1 + v_inv[i, 2] * rel_pos2
    # Q_r(ρ', φ') with ρ' = −ρ, φ' = −φ: p = [−ρ']x = [ρ]x, f = −[φ']x = [φ]x
    _skew(error[:3], p)
    f = big_phi
    a = _series(theta, t2, 0.05, 1.0 / 6.0, -1.0 / 120.0, 1.0 / 5040.0, 1)
    b = _series(theta, t2, 0.05, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0, 2)
    cc = _series(theta, t2, 0.05, 1.0 / 120.0, -1.0 / 2520.0, 1.0 / 120960.0, 3)
    _mat3(f, p, fp)
    _mat3(p, f, pf)
    _mat3(fp, f, fpf)
    _mat3(f, f, ff)
    _mat3(ff, p, a3)  # f f p
    _mat3(pf, f, b3)  # p f f
    _mat3(fpf, f, c3)  # f p f f
    _mat3(f, fpf, d3)  # f f p f
    for i in range(3):
        for j in range(3):
            q[i, j] = (0.5 * p[i, j] + a * (fp[i, j] + pf[i, j] + fpf[i, j])
                       + b * (a3[i, j] + b3[i, j] - 3.0 * fpf[i, j]) + cc * (c3[i, j] + d3[i, j]))
    _mat3(v_inv, q, a3)
    _mat3(a3, v_inv, b3)
    for i in range(3):
        for j in range(3):
            jlog[i, j] = v_inv[i, j]
            jlog[3 + i, 3 + j] = v_inv[i, j]
            jlog[i, 3 + j] = -b3[i, j]
            jlog[3 + i, j] = 0.0


# --------------------------------------------------------------------------------------------- the arm


@jit(inline=True)
def chain_site(steps_rot, steps_pos, steps_adr, site_pos_offset, site_rot_offset, columns, q, site_pos, site_rot,
               jac, frames_pos, frames_rot, origins, turned):
    """Site position and rotation of the chain at ``q`` (full qpos) into ``site_pos`` (3,), ``site_rot`` (3, 3),
    the world Jacobian of the chain's joints into ``jac`` (6, n_arm; columns in arm order, ``columns``) and each
    step's frame into ``frames_pos`` (S, 3) and ``frames_rot`` (S, 3, 3):
    :meth:`sawyer_trace.kinematics.HingeChain.site` for one configuration. ``origins`` (n_arm, 3) and ``turned``
    (3, 3) are scratch."""
    joint = 0
    for s in range(len(steps_adr)):
        rot = frames_rot[s]
        pos = frames_pos[s]
        if s == 0:
            for i in range(3):
                pos[i] = steps_pos[0, i]
                for j in range(3):
                    turned[i, j] = steps_rot[0, i, j]
        else:
            previous, start = frames_rot[s - 1], frames_pos[s - 1]
            for i in range(3):
                pos[i] = start[i] + previous[i, 0] * steps_pos[s, 0] + previous[i, 1] * steps_pos[s, 1] \
                    + previous[i, 2] * steps_pos[s, 2]
            _mat3(previous, steps_rot[s], turned)
        adr = steps_adr[s]
        if adr >= 0:
            cos, sin = math.cos(q[adr]), math.sin(q[adr])
            column = columns[joint]
            for i in range(3):
                x, y = turned[i, 0], turned[i, 1]
                rot[i, 0] = x * cos + y * sin
                rot[i, 1] = y * cos - x * sin
                rot[i, 2] = turned[i, 2]
                jac[3 + i, column] = turned[i, 2]
                origins[joint, i] = pos[i]
            joint += 1
        else:
            for i in range(3):
                for j in range(3):
                    rot[i, j] = turned[i, j]
    last = len(steps_adr) - 1
    rot, pos = frames_rot[last], frames_pos[last]
    for i in range(3):
        site_pos[i] = pos[i] + rot[i, 0] * site_pos_offset[0] + rot[i, 1] * site_pos_offset[1] \
            + rot[i, 2] * site_pos_offset[2]
    _mat3(rot, site_rot_offset, site_rot)
    for k in range(joint):
        column = columns[k]
        z0, z1, z2 = jac[3, column], jac[4, column], jac[5, column]
        r0, r1, r2 = site_pos[0] - origins[k, 0], site_pos[1] - origins[k, 1], site_pos[2] - origins[k, 2]
        jac[0, column] = z1 * r2 - z2 * r1
        jac[1, column] = z2 * r0 - z0 * r2
        jac[2, column] = z0 * r1 - z1 * r0


# --------------------------------------------------------------------------------------------- one QP step, a path


@jit(inline=True)
def _residuals(site_pos, site_rot, target_pos, target_rot, direction, axis_mode):
    """Position (m) and orientation (rad) residuals, as :meth:`sawyer_trace.ik.step.WaypointIK.residuals`."""
    dx, dy, dz = site_pos[0] - target_pos[0], site_pos[1] - target_pos[1], site_pos[2] - target_pos[2]
    position = math.sqrt(dx * dx + dy * dy + dz * dz)
    total = 0.0
    if axis_mode:
        for i in range(3):
            diff = site_rot[i, 2] - direction[i]
            total += diff * diff
        chord = math.sqrt(total) / 2.0
    else:
        for i in range(3):
            for j in range(3):
                diff = site_rot[i, j] - target_rot[i, j]
                total += diff * diff
        chord = math.sqrt(total) / (2.0 * math.sqrt(2.0))
    return position, 2.0 * math.asin(min(chord, 1.0))


@jit(inline=True)
def _workspace(n, steps):
    """Scratch arrays for :func:`qp_step` and :func:`chain_site` (n arm joints, ``steps`` chain steps)."""
    return (np.empty((6, n)), np.empty(9), np.empty((6, 6)), np.empty((9, n)), np.empty(9), np.empty((n, n)),
            np.empty((3, n)), np.empty((14, 3, 3)), np.empty((2, n)), np.empty(n, dtype=np.int64),
            np.empty(n, dtype=np.int64), np.empty((n, n)), np.empty((n, 3)), np.empty((3, 3)))


@jit(inline=True)
def qp_step(q_arm, posture, site_pos, site_rot, jac, target_pos, target_rot, direction, params, gain_lower,
            gain_upper, axis_mode, out, ws):
    """The QP step Δq (arm joints) into ``out``: :meth:`sawyer_trace.ik.step.WaypointIK.step` from the site's
    pose and world Jacobian ``jac`` (6, n). ``params``: position cost (3), orientation cost (3), axis cost, lm
    damping, base damping (λ + posture cost²), posture cost², limit gain. ``ws``: :func:`_workspace`. Returns the
    box QP's status (:func:`box_qp`)."""
    n = len(q_arm)
    body, error, jlog, big_w, w, h, vectors, m3, work, index, at, factor = ws[0], ws[1], ws[2], ws[3], ws[4], \
        ws[5], ws[6], ws[7], ws[8], ws[9], ws[10], ws[11]
    c, lower, upper = vectors[0], vectors[1], vectors[2]
    for i in range(3):
        for k in range(n):
            body[i, k] = site_rot[0, i] * jac[0, k] + site_rot[1, i] * jac[1, k] + site_rot[2, i] * jac[2, k]
            body[3 + i, k] = site_rot[0, i] * jac[3, k] + site_rot[1, i] * jac[4, k] + site_rot[2, i] * jac[5, k]
    se3_error_jlog(target_rot, target_pos, site_rot, site_pos, error, jlog, m3)
    rows = 9 if axis_mode else 6
    mu = 0.0
    for r in range(6):  # the loops run innermost over joints: independent sums, not one long chain of adds
        cost = params[r]
        w[r] = -cost * error[r]
        mu += w[r] * w[r]
        for k in range(n):
            big_w[r, k] = 0.0
        for m in range(6):
            factor_rm = -cost * jlog[r, m]
            if factor_rm != 0.0:
                for k in range(n):
                    big_w[r, k] += factor_rm * body[m, k]
    mu *= params[7]
    if axis_mode:
        axis_cost = params[6]
        d0 = site_rot[0, 0] * direction[0] + site_rot[1, 0] * direction[1] + site_rot[2, 0] * direction[2]
        d1 = site_rot[0, 1] * direction[0] + site_rot[1, 1] * direction[1] + site_rot[2, 1] * direction[2]
        d2 = site_rot[0, 2] * direction[0] + site_rot[1, 2] * direction[1] + site_rot[2, 2] * direction[2]
        # rows axis_cost · (−[d]x · ᵇJ_ω), d = Rᵀ·direction; error axis_cost · (−(e_z − d))
        for k in range(n):
            b0, b1, b2 = body[3, k], body[4, k], body[5, k]
            big_w[6, k] = axis_cost * (d2 * b1 - d1 * b2)
            big_w[7, k] = axis_cost * (d0 * b2 - d2 * b0)
            big_w[8, k] = axis_cost * (d1 * b0 - d0 * b1)
        w[6] = axis_cost * d0
        w[7] = axis_cost * d1
        w[8] = -axis_cost * (1.0 - d2)
    diagonal = params[8] + mu
    for i in range(n):
        for j in range(n):
            h[i, j] = 0.0
        c[i] = params[9] * (q_arm[i] - posture[i])
    for r in range(rows):
        for i in range(n):
            wri = big_w[r, i]
            c[i] -= w[r] * wri
            for j in range(n):
                h[i, j] += wri * big_w[r, j]
    for i in range(n):
        h[i, i] += diagonal
        gq = params[10] * q_arm[i]
        upper[i] = gain_upper[i] - gq
        lower[i] = gain_lower[i] - gq
    return box_qp(h, c, lower, upper, out, work, index, at, factor)


@jit
def solve_path(steps_rot, steps_pos, steps_adr, site_pos_offset, site_rot_offset, columns, arm_adr,
               target_pos, target_rot, direction, params, gain_lower, gain_upper, axis_mode, position_tolerance,
               orientation_tolerance, max_iterations, blocked, first, warm,
               q_all, iterations, pos_err, ori_err, jacobians, frames_pos, frames_rot):
    """Waypoints ``first`` on, each from the previous reachable solution (the first from ``warm``, full qpos):
    :meth:`sawyer_trace.ik.step.WaypointIK.solve` in turn, a converged waypoint the next one's warm start unless
    ``blocked``. Writes, per waypoint i: ``q_all[i]``, ``iterations[i]``, the residuals, the world Jacobian of
    the arm at the solution ``jacobians[i]`` and the chain's frames there ``frames_pos[:, :, i]``,
    ``frames_rot[:, :, :, i]`` (:meth:`sawyer_trace.kinematics.HingeChain.site`'s layout). Returns the first waypoint
    whose box QP failed, or −1."""
    n_arm = len(arm_adr)
    steps = len(steps_adr)
    nq = len(warm)
    ws = _workspace(n_arm, steps)
    origins, turned = ws[12], ws[13]
    q = warm.copy()
    start = warm.copy()
    arm_vectors = np.empty((3, n_arm))
    posture, q_arm, dq = arm_vectors[0], arm_vectors[1], arm_vectors[2]
    site_pos = np.empty(3)
    site_rot = np.empty((3, 3))
    jac = np.empty((6, n_arm))
    fpos = np.empty((steps, 3))
    frot = np.empty((steps, 3, 3))
    for i in range(first, len(target_pos)):
        for k in range(nq):
            q[k] = start[k]
        for k in range(n_arm):
            posture[k] = q[arm_adr[k]]
        taken = 0
        while True:
            chain_site(steps_rot, steps_pos, steps_adr, site_pos_offset, site_rot_offset, columns, q,
                       site_pos, site_rot, jac, fpos, frot, origins, turned)
            pe, oe = _residuals(site_pos, site_rot, target_pos[i], target_rot[i], direction[i], axis_mode)
            done = pe <= position_tolerance and oe <= orientation_tolerance
            if done or taken == max_iterations:
                break
            for k in range(n_arm):
                q_arm[k] = q[arm_adr[k]]
            if qp_step(q_arm, posture, site_pos, site_rot, jac, target_pos[i], target_rot[i], direction[i], params,
                       gain_lower, gain_upper, axis_mode, dq, ws) < 1:
                return i
            for k in range(n_arm):
                q[arm_adr[k]] += dq[k]
            taken += 1
        for k in range(nq):
            q_all[i, k] = q[k]
        iterations[i] = taken
        pos_err[i] = pe
        ori_err[i] = oe
        for r in range(6):
            for k in range(n_arm):
                jacobians[i, r, k] = jac[r, k]
        for s in range(steps):
            for a in range(3):
                frames_pos[s, a, i] = fpos[s, a]
                for b in range(3):
                    frames_rot[s, a, b, i] = frot[s, a, b]
        if done and not blocked[i]:
            for k in range(nq):
                start[k] = q[k]
    return -1
