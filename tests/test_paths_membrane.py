"""The L-shaped membrane: eigenvalue, boundary, normalisation, symmetry, the PDE itself, the path."""

from __future__ import annotations

import numpy as np
import pytest

from sawyer_trace.paths import build_task_path
from sawyer_trace.paths.membrane import eigenvalue, membrane, membrane_segments
from sawyer_trace.pathtypes import Kind
from sawyer_trace.scenario import MembraneConfig, load_scenario

# Literature value (Betcke & Trefethen, SIAM Review 47 (2005); Fox, Henrici & Moler 1967).
LAMBDA_1 = 9.6397238440219410527


def test_eigenvalue_computed_to_1e_10():
    assert abs(eigenvalue() - LAMBDA_1) < 1e-10


def _edges(count=801):
    """Points on all six edges of the L: the four outer ones and the two at the re-entrant corner."""
    t = np.linspace(-1, 1, count)
    h = np.linspace(0, 1, count)
    return [(np.ones_like(h), h), (t, np.ones_like(t)), (-np.ones_like(t), t), (-h, -np.ones_like(h)),
            (h, np.zeros_like(h)), (np.zeros_like(h), -h)]


@pytest.mark.parametrize("terms,tolerance", [(9, 1e-4), (24, 1e-7)])
def test_zero_on_the_boundary_of_the_L(terms, tolerance):
    shape = membrane(terms)
    worst = max(np.abs(shape.series(x, y)).max() for x, y in _edges())
    assert worst < tolerance  # to the accuracy of the series: more terms, smaller residual
    assert max(np.abs(shape(x, y)).max() for x, y in _edges()) == 0.0  # the height itself obeys the condition


def test_maximum_one_on_the_grid_and_positive_inside():
    shape = membrane()
    xx, yy, uu = shape.grid(15)
    assert uu.shape == (31, 31)
    assert uu.max() == pytest.approx(1.0, abs=1e-15)
    inside_l = ~((xx > 0) & (yy < 0)) & (np.abs(xx) < 1) & (np.abs(yy) < 1) & ((xx != 0) | (yy != 0))
    inside_l &= ~((xx >= 0) & (yy == 0)) & ~((xx == 0) & (yy <= 0))
    assert (uu[inside_l] > 0).all()
    assert (uu[(xx > 0) & (yy < 0)] == 0).all()  # the missing quadrant
    fine = shape.grid(300)[2]
    assert 1.0 <= fine.max() < 1.001  # the grid maximum misses the true peak by a little


def test_symmetric_about_the_diagonal_of_the_L():
    _, _, uu = membrane().grid(15)
    # (x, y) -> (-y, -x): grid point (row i, column j) goes to (row 2m-j, column 2m-i)
    assert np.abs(uu - uu[::-1, ::-1].T).max() < 1e-12


def test_solves_the_helmholtz_equation():
    # an independent check of the series: finite-difference Laplacian + lambda u = 0 inside the L
    shape = membrane(24)
    rng = np.random.default_rng(7)
    pts = rng.uniform(-0.9, 0.9, size=(200, 2))
    pts = pts[~((pts[:, 0] > -0.1) & (pts[:, 1] < 0.1))]  # away from the missing quadrant and the corner
    x, y, h = pts[:, 0], pts[:, 1], 1e-3
    lap = (shape.series(x + h, y) + shape.series(x - h, y) + shape.series(x, y + h) + shape.series(x, y - h)
           - 4 * shape.series(x, y)) / h**2
    assert np.abs(lap + LAMBDA_1 * shape(x, y)).max() < 1e-4


def test_segments_lie_inside_the_task_space_box_on_the_surface():
    config = MembraneConfig(follow_surface=False)  # MATLAB's 7 x 7 samples
    segments, surface = membrane_segments(config)
    assert len(segments) == 7 and all(s.shape == (7, 3) for s in segments)
    allpts = np.vstack(segments)
    lo, hi = np.array(config.box_min), np.array(config.box_max)
    assert (allpts >= lo - 1e-12).all() and (allpts <= hi + 1e-12).all()
    # the sample grid maps linspace(-1, 1, 7) linearly onto the box: x 0.5..0.75, y -0.125..0.125
    assert np.allclose(np.unique(allpts[:, 0].round(12)), np.linspace(0.5, 0.75, 7))
    assert np.allclose(np.unique(allpts[:, 1].round(12)), np.linspace(-0.125, 0.125, 7))
    assert np.abs(surface.distance(allpts)).max() < 1e-12
    # the peak of the membrane reaches the top of the box, its boundary the bottom
    assert allpts[:, 2].min() == pytest.approx(0.25) and allpts[:, 2].max() <= 0.5 + 1e-12
    assert surface.grid_z.max() == pytest.approx(0.5)
    # serpentine: every other segment runs backwards
    assert segments[0][0, 0] < segments[0][-1, 0] and segments[1][0, 0] > segments[1][-1, 0]


def test_surface_following_segments_stay_on_the_surface_between_their_points():
    config = MembraneConfig()
    spacing, tolerance = 0.002, 5e-5
    segments, surface = membrane_segments(config, spacing, tolerance)
    lo, hi = np.array(config.box_min), np.array(config.box_max)
    rows = np.linspace(lo[1], hi[1], config.num_samples)
    for i, seg in enumerate(segments):
        assert np.abs(surface.distance(seg)).max() < 1e-12  # every point on the surface
        assert np.allclose(seg[:, 1], rows[i], atol=1e-12)  # along x at MATLAB's row y_i
        ends = sorted([seg[0, 0], seg[-1, 0]])
        assert ends == pytest.approx([lo[0], hi[0]], abs=1e-12)  # edge to edge of the box
        assert (np.diff(seg[:, 0]) > 0).all() or (np.diff(seg[:, 0]) < 0).all()  # monotone in x
        step = np.linalg.norm(np.diff(seg, axis=0), axis=1)
        assert step.max() <= spacing * (1 + 1e-9)
        # arc length of the surface curve from a fine independent sampling: the points are spaced evenly
        x = np.linspace(lo[0], hi[0], 200001)
        z = surface.height(x, np.full_like(x, rows[i]))
        length = np.hypot(np.diff(x), np.diff(z)).sum()
        assert len(seg) - 1 >= np.ceil(length / spacing - 1e-6)
        # every chord, checked at 49 points between its ends (the sampler checks 7), within the bound
        w = np.linspace(0.0, 1.0, 51)[1:-1]
        chords = seg[:-1, None, :] + w[None, :, None] * (seg[1:] - seg[:-1])[:, None, :]
        gaps = surface.distance(chords.reshape(-1, 3))
        assert gaps.max() <= 1.2 * tolerance
    # the kink where a row with y < 0 crosses the missing quadrant's edge (x = 0 of the square) is a point
    kink_x = (lo[0] + hi[0]) / 2
    for i in range(config.num_samples // 2):
        assert np.isclose(segments[i][:, 0], kink_x, atol=1e-12).any()


def test_side_margin_and_overrun_keep_the_strokes_off_the_creases_and_carry_them_onto_the_floor():
    """source.membrane.side_margin / overrun: the rows move inside the sides by the margin; each stroke runs on
    past both ends of the box by the overrun at the floor's height, the box's edges (where the membrane meets
    the floor) points of it."""
    config = MembraneConfig(num_samples=5, side_margin=0.02, overrun=0.004)
    segments, surface = membrane_segments(config)
    lo, hi = np.array(config.box_min), np.array(config.box_max)
    assert np.allclose([s[0, 1] for s in segments], np.linspace(lo[1] + 0.02, hi[1] - 0.02, 5), atol=1e-12)
    for seg in segments:
        assert sorted([seg[0, 0], seg[-1, 0]]) == pytest.approx([lo[0] - 0.004, hi[0] + 0.004], abs=1e-12)
        off = (seg[:, 0] < lo[0]) | (seg[:, 0] > hi[0])
        assert off.sum() >= 4 and np.abs(seg[off, 2] - lo[2]).max() < 1e-12  # on the floor past the ends
        inside = ~off
        assert np.abs(surface.distance(seg[inside])).max() < 1e-12  # on the membrane between
        for edge in (lo[0], hi[0]):
            assert np.isclose(seg[:, 0], edge, atol=1e-12).any()
    with pytest.raises(ValueError, match="side_margin"):
        MembraneConfig(side_margin=0.125)  # the box is 0.25 m wide along y


def test_matlab_chords_leave_the_surface():
    """The original example's sparse chords: half-way between neighbouring samples the straight line
    is more than 4 cm off the surface (what follow_surface fixes)."""
    segments, surface = membrane_segments(MembraneConfig(follow_surface=False))
    mids = np.vstack([(s[1:] + s[:-1]) / 2 for s in segments])
    assert np.nanmax(surface.distance(mids)) > 0.04


def test_membrane_scene_path():
    loaded = load_scenario("membrane", ["source.membrane.follow_surface=false"])
    path = build_task_path(loaded.scenario, loaded.base_dir)
    assert path.n_segments == 7
    assert path.counts()[Kind.TRACE] == 49
    following = build_task_path(load_scenario("membrane").scenario)
    assert following.n_segments == 7 and following.counts()[Kind.TRACE] > 20 * 49
    trace = path.position[path.kind == Kind.TRACE]
    assert np.abs(path.reference.distance(trace)).max() < 1e-12
    # pointing down: the quaternion turns the tool z axis to world -z
    w, x, y, z = path.quat[0]
    tool_z = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
    assert np.allclose(tool_z, [0, 0, -1])


def test_the_tabled_series_equals_scipys_bessel_functions():
    """Membrane.series reads J_a(kr)/(kr)^a from a table and builds sin(a theta) (kr)^a as complex powers; scipy's
    jv and numpy's sin (the basis the coefficients were solved with) give the same heights, also near the corner
    (r -> 0, where J_2/3 grows like r^(2/3)) and beyond the table (r > TABLE_RADIUS)."""
    from sawyer_trace.paths.membrane import TABLE_RADIUS, _basis  # noqa: PLC0415 (the test's own import)

    rng = np.random.default_rng(11)
    x, y = rng.uniform(-1, 1, (2, 20000))
    x = np.r_[x, 0.0, 1e-9, -3e-7, 1.2, -1.3]
    y = np.r_[y, 0.0, 2e-9, 5e-7, 1.2, -0.9]
    assert np.hypot(x, y).max() > TABLE_RADIUS
    for terms in (9, 24):
        shape = membrane(terms)
        direct = shape.gain * (_basis(shape.lam, shape.alphas, x, y) @ shape.coefficients)
        np.testing.assert_allclose(shape.series(x, y), direct, rtol=0, atol=1e-13)
