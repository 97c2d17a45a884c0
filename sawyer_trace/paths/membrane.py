"""MATLAB's ``membrane(1)``: the first eigenfunction of the L-shaped membrane, and paths across it.

The L is the square ``[-1, 1]²`` without the quadrant ``x > 0, y < 0``. We seek
``Δu + λu = 0`` in the L with ``u = 0`` on its boundary. Around the re-entrant corner
at the origin, with ``θ`` measured from the positive x axis (``θ ∈ [0, 3π/2]`` covers the
L), the functions

    φ_j(r, θ) = J_{α_j}(√λ r) sin(α_j θ),     α_j = 2(2j − 1)/3,  j = 1, 2, ...

solve the equation and vanish on both edges that meet at the corner; these fractional
orders are the ones symmetric about the L's diagonal (``θ = 3π/4``, i.e. the reflection
``(x, y) -> (−y, −x)``), the symmetry class of the first mode.

**Eigenvalue** (method of particular solutions, Betcke & Trefethen 2005): for a trial ``λ``
evaluate the basis at points on the four outer edges (``A_B``) and inside the L (``A_I``),
factor ``[A_B; A_I] = QR`` and take ``σ(λ)``, the smallest singular value of ``Q_B``: the
smallest relative boundary residual any combination of the basis achieves. ``σ`` dips to
(nearly) zero at an eigenvalue; its minimiser near 9.64 is ``λ₁`` = 9.6397238440219...
computed here to about 1e-12 with 24 basis functions.

**Surface**: with that ``λ``, the coefficients ``c`` of ``terms`` basis functions (MATLAB's ``n``,
default 9) are the right singular vector of ``Q_B`` for ``σ`` mapped back through ``R⁻¹``; the
sum is evaluated on the ``(2m+1)²`` grid ``x, y ∈ linspace(−1, 1, 2m+1)`` (MATLAB's ``m``,
default 15), set to 0 on the L's boundary and in the missing quadrant, and scaled so that the grid maximum is 1
(MATLAB's normalisation; the continuous maximum exceeds 1 by less than 1e-3).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy import optimize, special

from sawyer_trace.reference import SurfaceReference
from sawyer_trace.scenario import MembraneConfig

EIGENVALUE_TERMS = 24  # basis functions for the eigenvalue itself (exponential convergence)
_BRACKET = (9.0, 9.7, 10.5)
# extra points at spacing / 2**k, k = 1..4, on both sides of a kink of the surface path
# (of _BRACKET: σ(9.7) is below σ at both ends; λ₂ ≈ 15.2 is far away)
KINK_GRADING = 4


def orders(terms: int) -> np.ndarray:
    """Fractional Bessel orders ``α_j = 2(2j − 1)/3`` of the diagonal-symmetric basis."""
    return 2.0 * (2.0 * np.arange(1, terms + 1) - 1.0) / 3.0


def _polar(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = np.hypot(x, y)
    theta = np.mod(np.arctan2(y, x), 2.0 * np.pi)  # [0, 2π); the L is θ ≤ 3π/2
    return r, theta


def _basis(lam: float, alphas: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    r, theta = _polar(np.ravel(x), np.ravel(y))
    return special.jv(alphas[None, :], np.sqrt(lam) * r[:, None]) * np.sin(alphas[None, :] * theta[:, None])


#: :meth:`Membrane.series` reads its Bessel factors from a table out to this radius (of the ``[-1, 1]²`` square;
#: the corners are at √2) at this step; beyond it, and for other orders, it evaluates them.
TABLE_RADIUS = 1.5
TABLE_STEP = 1e-4


@functools.lru_cache(maxsize=8)
def _bessel_table(lam: float, alphas: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``g_j(r) = J_αj(k r) / (k r)^αj`` (``k = √λ``) and its slope ``g_j′(r) = −k J_αj+1(k r) / (k r)^αj`` on
    ``r = 0, TABLE_STEP, … TABLE_RADIUS``: smooth (entire) functions of r, interpolated as cubic Hermite pieces
    (accurate to about ``TABLE_STEP⁴ λ² / 384`` relative: to rounding)."""
    a = np.asarray(alphas)
    k = np.sqrt(lam)
    r = np.arange(0.0, TABLE_RADIUS + TABLE_STEP / 2, TABLE_STEP)
    z = k * r[1:, None]
    value, slope = np.empty((len(r), len(a))), np.zeros((len(r), len(a)))
    scale = z ** a[None, :]
    value[1:] = special.jv(a[None, :], z) / scale
    slope[1:] = -k * special.jv(a[None, :] + 1.0, z) / scale
    value[0] = 1.0 / (2.0 ** a * special.gamma(a + 1.0))  # the limits at 0 (the slope's is 0)
    return value, slope


def _series_fast(lam: float, alphas: np.ndarray, coefficients: np.ndarray, x: np.ndarray,
                 y: np.ndarray) -> np.ndarray:
    """``Σ_j c_j J_αj(√λ r) sin(αj θ)`` for the orders ``αj = 2(2j − 1)/3`` (:func:`orders`), with ``r ≤
    TABLE_RADIUS``: ``J_αj(√λ r) sin(αj θ) = g_j(r) Im(w^(2j−1))`` with ``w = (√λ r)^(2/3) e^(i 2θ/3)``, so one
    complex power and a multiplication per order replace the Bessel function and the sine."""
    r, theta = _polar(x, y)
    value, slope = _bessel_table(lam, tuple(float(a) for a in alphas))
    at = r / TABLE_STEP  # the uniform grid: each row's interval and where in it, for all orders at once
    i = np.minimum(at.astype(np.int64), len(value) - 2)
    t = (at - i)[:, None]
    t2, t3 = t * t, t * t * t
    g = ((2 * t3 - 3 * t2 + 1) * value[i] + (t3 - 2 * t2 + t) * TABLE_STEP * slope[i]
         + (3 * t2 - 2 * t3) * value[i + 1] + (t3 - t2) * TABLE_STEP * slope[i + 1])
    w = np.cbrt(np.sqrt(lam) * r) ** 2 * np.exp(2j / 3 * theta)
    powers = np.empty((len(r), len(alphas)), dtype=complex)
    powers[:, 0] = w
    step = w * w
    for j in range(1, len(alphas)):
        powers[:, j] = powers[:, j - 1] * step
    return (g * powers.imag) @ coefficients


def _sample_points(count: int) -> tuple[np.ndarray, np.ndarray]:
    """Boundary points on the outer edges of one half of the L (the other half follows by
    symmetry): ``x = 1, y ∈ (0, 1]`` and ``y = 1, x ∈ [−1, 1]``; interior points in the L."""
    s = (np.arange(count) + 0.5) / count
    boundary = np.vstack([np.column_stack([np.ones(count), s]),
                          np.column_stack([2 * s - 1, np.ones(count)])])
    g = (np.arange(count) + 0.5) / count * 2 - 1
    gx, gy = np.meshgrid(g, g)
    keep = ~((gx > 0) & (gy < 0))
    interior = np.column_stack([gx[keep], gy[keep]])
    return boundary, interior


def _boundary_factor(lam: float, terms: int, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    alphas = orders(terms)
    boundary, interior = _sample_points(count)
    a = np.vstack([_basis(lam, alphas, *boundary.T), _basis(lam, alphas, *interior.T)])
    scale = np.linalg.norm(a, axis=0)
    q, r = np.linalg.qr(a / scale)
    return q, r, scale, len(boundary)


def subspace_angle(lam: float, terms: int = EIGENVALUE_TERMS, count: int = 60) -> float:
    """``σ(λ)``: smallest singular value of the boundary rows of the orthonormalised basis."""
    q, _, _, nb = _boundary_factor(lam, terms, count)
    return float(np.linalg.svd(q[:nb], compute_uv=False)[-1])


@functools.lru_cache(maxsize=8)
def eigenvalue(terms: int = EIGENVALUE_TERMS, count: int = 60) -> float:
    """The first eigenvalue ``λ₁`` of the L-shaped membrane, computed (not tabulated): the
    minimiser of :func:`subspace_angle` between 9 and 10.5."""
    # Brent's method: near λ₁, σ ≈ sqrt(floor² + slope² (λ − λ₁)²) is smooth and symmetric
    result = optimize.minimize_scalar(lambda lam: subspace_angle(lam, terms, count), bracket=_BRACKET,
                                      method="brent", tol=1e-15)
    return float(result.x)


@dataclass(frozen=True, eq=False)
class Membrane:
    """``u(x, y) = gain · Σ_j c_j φ_j``, the first L-membrane eigenfunction on ``[-1, 1]²`` (0 in the
    missing quadrant), scaled to grid maximum 1. ``lam`` is ``λ₁``; ``alphas``/``coefficients`` the series."""

    lam: float
    alphas: np.ndarray
    coefficients: np.ndarray
    gain: float

    def series(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The truncated series ``gain · Σ_j c_j φ_j(x, y)`` itself (not forced to 0 anywhere)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        shape = np.broadcast(x, y).shape
        x, y = np.ravel(np.broadcast_to(x, shape)), np.ravel(np.broadcast_to(y, shape))
        near = np.hypot(x, y) <= TABLE_RADIUS
        if not np.array_equal(self.alphas, orders(len(self.alphas))):  # not this basis: evaluated as it is
            near[:] = False
        out = np.empty(len(x))
        out[near] = _series_fast(self.lam, self.alphas, self.coefficients, x[near], y[near])
        far = ~near
        if far.any():
            out[far] = _basis(self.lam, self.alphas, x[far], y[far]) @ self.coefficients
        return (self.gain * out).reshape(shape)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The membrane height: the series inside the L, clipped at 0 (the first mode is positive
        inside; the series' own error near the edges is of the order of its boundary residual),
        and exactly 0 on the L's boundary and outside it (missing quadrant, beyond ``[-1, 1]²``)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        values = np.maximum(self.series(x, y), 0.0)
        x, y = np.broadcast_to(x, values.shape), np.broadcast_to(y, values.shape)
        outside = (np.abs(x) >= 1) | (np.abs(y) >= 1) | ((x >= 0) & (y <= 0))
        return np.where(outside, 0.0, values)

    def grid(self, m: int = 15) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(X, Y, U)`` on the ``(2m+1)²`` grid over ``[-1, 1]²`` (rows along y, columns along x)."""
        g = np.linspace(-1.0, 1.0, 2 * m + 1)
        xx, yy = np.meshgrid(g, g)
        return xx, yy, self(xx, yy)


@functools.lru_cache(maxsize=8)
def membrane(terms: int = 9, m: int = 15) -> Membrane:
    """MATLAB's ``membrane(1, m, terms)``: ``terms`` basis functions at the computed ``λ₁``,
    normalised to maximum 1 on the ``(2m+1)²`` grid."""
    lam = eigenvalue()
    q, r, scale, nb = _boundary_factor(lam, terms, max(60, 3 * terms))
    _, _, vt = np.linalg.svd(q[:nb])
    coefficients = np.linalg.solve(r, vt[-1]) / scale
    shape = Membrane(lam=lam, alphas=orders(terms), coefficients=coefficients, gain=1.0)
    xx, yy = np.meshgrid(np.linspace(-1.0, 1.0, 2 * m + 1), np.linspace(-1.0, 1.0, 2 * m + 1))
    u = np.where((xx > 0) & (yy < 0), 0.0, shape.series(xx, yy))
    peak = u.flat[np.argmax(np.abs(u))]  # its sign fixes the sign of the mode: positive inside
    return Membrane(lam=lam, alphas=shape.alphas, coefficients=coefficients, gain=1.0 / peak)


def _sample_surface_line(f, a: float, b: float, breaks: tuple[float, ...], spacing: float,
                         tolerance: float) -> np.ndarray:
    """Parameters ``x`` in ``[a, b]`` of points along the world curve ``c(x)`` (``f(x) -> (K, 3)``),
    spaced about ``spacing`` apart by arc length, with every chord within ``tolerance`` of the curve.

    The curve is cut at ``breaks`` (kinks of the surface: where the L's boundary crosses the line);
    each piece gets ``ceil(L / spacing)`` chords of equal arc length (arc length from a dense
    table, refined geometrically towards the breaks and ends, where the membrane's slope can grow
    without bound at the re-entrant corner). ``x`` maps linearly to world x, so the chord from
    ``c(x0)`` to ``c(x1)`` passes above or below ``c(x)`` at height
    ``z0 + (x - x0)/(x1 - x0) (z1 - z0)``; every chord is checked at 7 interior points of the exact
    curve and halved (in arc length) while this *vertical* gap (the distance the metrics measure)
    exceeds ``tolerance``. The points themselves are evaluated exactly on the surface.
    """
    knots = sorted({a, b, *(t for t in breaks if a < t < b)})
    xs: list[float] = [a]
    for lo, hi in zip(knots[:-1], knots[1:]):
        # dense table, graded towards both ends of the piece (r^(2/3) behaviour at the corner)
        g = np.geomspace(1e-9, 1.0, 400)
        u = np.unique(np.concatenate([np.linspace(0.0, 1.0, 4001), 0.5 * g, 1.0 - 0.5 * g]))
        t = lo + (hi - lo) * u
        pts = f(t)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        n = max(int(np.ceil(arc[-1] / spacing - 1e-9)), 1)
        params = list(np.interp(np.linspace(0.0, arc[-1], n + 1), arc, t))
        params[0], params[-1] = lo, hi
        # a joint-space spline rounds a kink: points graded towards it (spacing/2, /4, ... /16) keep the
        # rounding within the tolerance
        grading = spacing * 0.5 ** np.arange(1, KINK_GRADING + 1)
        near = [arc[-1] - grading if hi in breaks else (), grading if lo in breaks else ()]
        extra = np.interp(np.concatenate([np.ravel(g) for g in near]), arc, t) if any(len(g) for g in near) else []
        params = sorted(set(params) | {float(e) for e in extra if lo < e < hi})
        i = 0
        while i < len(params) - 1:
            p0, p1 = params[i], params[i + 1]
            inner = p0 + (p1 - p0) * np.linspace(0.0, 1.0, 9)[1:-1]
            ends = f(np.array([p0, p1]))
            frac = (inner - p0) / (p1 - p0)
            gap = np.abs(ends[0, 2] + frac * (ends[1, 2] - ends[0, 2]) - f(inner)[:, 2]).max()
            if gap > tolerance and p1 - p0 > 1e-12:
                mid = float(np.interp(0.5 * (np.interp(p0, t, arc) + np.interp(p1, t, arc)), arc, t))
                if not p0 < mid < p1:
                    mid = 0.5 * (p0 + p1)
                params.insert(i + 1, mid)
                continue
            i += 1
        xs.extend(params[1:])
    return np.asarray(xs)


def membrane_segments(config: MembraneConfig, spacing: float = 0.002,
                      tolerance: float = 5e-5) -> tuple[list[np.ndarray], SurfaceReference]:
    """The path across the surface and the surface itself, in world metres.

    Segment ``i`` (``i = 0 .. num_samples-1``) runs along x at ``y_i = linspace(−1, 1, num_samples)[i]``
    (every other one reversed when ``serpentine``), or ``side_margin`` metres inside the box's sides: at
    ``linspace(−1 + m, 1 − m, num_samples)`` with ``m`` that margin in the square's units. With ``overrun``
    each follows the surface on past ``x = ±1`` onto the floor (``u = 0``) for that many metres, so it
    crosses the crease where the membrane meets the floor (a kink of the path) instead of ending in it.
    With ``config.follow_surface`` (the default) its points follow the surface curve ``(x, y_i, u(x, y_i))``
    spaced ``spacing`` metres apart along it, every chord within ``tolerance`` metres of the surface
    (:func:`_sample_surface_line`; the kink where the line crosses the L's boundary is a point of the path).
    Without it the segment has MATLAB's ``num_samples`` points ``x_k = linspace(−1, 1, num_samples)[k]`` at
    height ``u(x_k, y_i)``, joined by chords that cut through the surface (the original example). The square
    maps linearly onto the box ``box_min .. box_max``: ``[-1, 1] -> [x0, x1]``, ``[-1, 1] -> [y0, y1]``,
    ``u ∈ [0, 1] -> [z0, z1]``. The reference's ``height(x, y)`` is NaN outside the box's footprint.
    """
    shape = membrane(config.terms, config.grid)
    lo = np.asarray(config.box_min, dtype=float)
    hi = np.asarray(config.box_max, dtype=float)

    def world(x, y, u):
        return (lo[0] + (x + 1) / 2 * (hi[0] - lo[0]), lo[1] + (y + 1) / 2 * (hi[1] - lo[1]),
                lo[2] + u * (hi[2] - lo[2]))

    def height(xw: np.ndarray, yw: np.ndarray) -> np.ndarray:
        x = 2 * (np.asarray(xw, dtype=float) - lo[0]) / (hi[0] - lo[0]) - 1
        y = 2 * (np.asarray(yw, dtype=float) - lo[1]) / (hi[1] - lo[1]) - 1
        z = lo[2] + shape(x, y) * (hi[2] - lo[2])
        return np.where((np.abs(x) <= 1 + 1e-12) & (np.abs(y) <= 1 + 1e-12), z, np.nan)

    xx, yy, uu = shape.grid(config.grid)
    gx, gy, gz = world(xx, yy, uu)
    reference = SurfaceReference(height=height, grid_x=gx, grid_y=gy, grid_z=gz)

    def u_on(x: np.ndarray, y: float) -> np.ndarray:  # the membrane, and its boundary value 0 past the box's ends
        inside = np.abs(x) <= 1.0
        return np.where(inside, shape(np.clip(x, -1.0, 1.0), np.full_like(x, y)), 0.0)

    s = np.linspace(-1.0, 1.0, config.num_samples)
    margin = 2 * config.side_margin / (hi[1] - lo[1])
    ys = np.linspace(-1.0 + margin, 1.0 - margin, config.num_samples)
    over = 2 * config.overrun / (hi[0] - lo[0]) if config.follow_surface else 0.0
    segments = []
    for i, y in enumerate(ys):
        if config.follow_surface:
            def curve(x, y=y):
                return np.column_stack(world(x, np.full_like(x, y), u_on(x, y)))
            kinks = (-1.0, 0.0, 1.0) if over > 0 else (0.0,)  # the ends are kinks only when the line runs on
            x = _sample_surface_line(curve, -1.0 - over, 1.0 + over, kinks, spacing, tolerance)
        else:
            x = s
        if config.serpentine and i % 2 == 1:
            x = x[::-1]
        segments.append(np.column_stack(world(x, np.full_like(x, y), u_on(x, y))))
    return segments, reference
