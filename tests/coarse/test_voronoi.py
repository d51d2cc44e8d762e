"""Per-bead Voronoi cells: areas, volume fraction and circulation against exact answers."""

import numpy as np
from hypothesis import given, settings, strategies as st
from scipy.spatial import ConvexHull, Voronoi

from drumflow.coarse import voronoi_cells

from .manufacture import lattice


def _random_in_disk(rng, n, radius, margin):
    r = (radius - margin) * np.sqrt(rng.random(n))
    t = rng.uniform(0, 2 * np.pi, n)
    return r * np.cos(t), r * np.sin(t)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(20, 300), radius=st.floats(4.0, 15.0))
def test_uncapped_cells_tile_the_drum_and_match_scipy(seed, n, radius):
    """Analytic: with no cap the cells tile the disk, sum A_i = pi R^2 (the polygonal
    wall lies outside the circle by at most tol, so the excess is <= 2 pi R tol);
    every cell away from the wall equals the scipy/Qhull Voronoi cell."""
    rng = np.random.default_rng(seed)
    x, z = _random_in_disk(rng, n, radius, 0.05)
    tol = 1e-5
    res = voronoi_cells(x, z, np.zeros(n), np.zeros(n), np.ones(n), drum_center=(0.0, 0.0),
                        drum_radius=radius, cap=10 * radius, wall_tolerance=tol)
    total = res.area.sum()
    assert np.pi * radius**2 - 1e-9 <= total <= np.pi * radius**2 + 2 * np.pi * radius * tol
    vor = Voronoi(np.column_stack((x, z)))
    checked = 0
    for i in range(n):
        reg = vor.regions[vor.point_region[i]]
        if -1 in reg or not reg:
            continue
        v = vor.vertices[reg]
        if (np.hypot(v[:, 0], v[:, 1]) >= radius).any():
            continue
        assert res.interior[i]
        assert abs(ConvexHull(v).volume - res.area[i]) <= 1e-9 * max(1.0, res.area[i])
        checked += 1
    assert checked > 0 or n < 40


def test_isolated_bead_is_capped_by_a_disk():
    """Analytic: a lone bead far from the wall keeps the cap disk, A = pi cap^2, so
    nu = d^2 / (4 cap^2); it has no neighbour, hence no vorticity."""
    res = voronoi_cells(np.array([0.3]), np.array([-0.2]), np.zeros(1), np.zeros(1),
                        np.array([1.0]), drum_center=(0.0, 0.0), drum_radius=10.0, cap=1.3)
    assert abs(res.area[0] - np.pi * 1.3**2) < 1e-12
    assert abs(res.nu[0] - 1.0 / (4 * 1.3**2)) < 1e-12
    assert np.isnan(res.vorticity[0]) and not res.interior[0]


def test_bead_at_the_wall_is_cut_by_the_wall():
    """Analytic: a lone bead at distance a from the wall, cap rho > a: area of the disk
    of radius rho minus the circular segment beyond the (nearly straight, R >> rho) wall;
    with R = 1e4 the curvature correction is below 1e-4."""
    rho, a, R = 1.0, 0.5, 1e4
    res = voronoi_cells(np.array([R - a]), np.array([0.0]), np.zeros(1), np.zeros(1),
                        np.array([1.0]), drum_center=(0.0, 0.0), drum_radius=R, cap=rho,
                        wall_tolerance=1e-9)
    segment = rho**2 * np.arccos(a / rho) - a * np.sqrt(rho**2 - a**2)
    assert abs(res.area[0] - (np.pi * rho**2 - segment)) < 1e-4


@settings(max_examples=10, deadline=None)
@given(spacing=st.floats(1.0, 1.4), angle=st.floats(0, np.pi / 3),
       ox=st.floats(0, 1), oz=st.floats(0, 1))
def test_triangular_lattice_volume_fraction(spacing, angle, ox, oz):
    """Analytic: hexagonal cell area (sqrt 3 / 2) a^2, so nu = pi/(2 sqrt 3) (d/a)^2
    for every interior bead, whatever the lattice orientation and offset."""
    p = lattice(12.0, spacing, level=20.0, offset=(ox, oz))
    c, s = np.cos(angle), np.sin(angle)
    x = c * p[:, 0] - s * p[:, 1]
    z = s * p[:, 0] + c * p[:, 1]
    n = x.size
    res = voronoi_cells(x, z, np.zeros(n), np.zeros(n), np.ones(n), drum_center=(0.0, 0.0),
                        drum_radius=12.0)
    inner = np.hypot(x, z) < 12.0 - 3 * spacing
    assert inner.sum() > 50
    assert res.interior[inner].all()
    expected = np.pi / (2 * np.sqrt(3)) / spacing**2
    np.testing.assert_allclose(res.nu[inner], expected, rtol=1e-10)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), w=st.floats(-3.0, 3.0).filter(lambda v: abs(v) > 1e-3),
       ux=st.floats(-5, 5), uz=st.floats(-5, 5))
def test_solid_rotation_plus_translation_gives_minus_two_omega(seed, w, ux, uz):
    """Analytic: for v = w (-z, x) + U the per-bead circulation is exact on ANY packing
    (the neighbour's centre lies on the dilated edge, and a rotation has no component
    along the edge), so q_i = -2 w for every interior bead; U adds nothing."""
    rng = np.random.default_rng(seed)
    p = lattice(10.0, 1.1, level=20.0, jitter=0.15, rng=rng)
    x, z = p[:, 0], p[:, 1]
    res = voronoi_cells(x, z, -w * z + ux, w * x + uz, np.ones(x.size), drum_center=(0, 0),
                        drum_radius=10.0)
    q = res.vorticity[res.interior]
    assert q.size > 100
    np.testing.assert_allclose(q, -2 * w, rtol=0, atol=1e-10 * (1 + abs(w) + abs(ux) + abs(uz)))
    assert np.isnan(res.vorticity[~res.interior]).all()


def test_simple_shear_on_lattice_and_on_average():
    """Analytic: v = (s z, 0) has q = dz vx = +s.  Exact per bead on a regular lattice
    (the neighbour's centre is the dilated edge's midpoint); on a disordered packing
    only on average (the mean over ~2000 beads within 5 standard errors)."""
    s = 0.7
    p = lattice(14.0, 1.1, level=30.0, offset=(0.31, 0.17))
    x, z = p[:, 0], p[:, 1]
    res = voronoi_cells(x, z, s * z, np.zeros(x.size), np.ones(x.size), drum_center=(0, 0),
                        drum_radius=14.0)
    np.testing.assert_allclose(res.vorticity[res.interior], s, rtol=0, atol=1e-10)

    rng = np.random.default_rng(3)
    p = lattice(30.0, 1.1, level=60.0, jitter=0.12, rng=rng)
    x, z = p[:, 0], p[:, 1]
    res = voronoi_cells(x, z, s * z, np.zeros(x.size), np.ones(x.size), drum_center=(0, 0),
                        drum_radius=30.0)
    q = res.vorticity[res.interior]
    assert np.std(q) > 1e-3  # disorder does spoil the per-bead value
    assert abs(q.mean() - s) < 5 * q.std() / np.sqrt(q.size)


def test_few_beads_in_a_large_drum_with_a_tight_wall_tolerance():
    """Regression (found by hypothesis: seed 43, 25 beads, radius 11): a cell spanning a long arc of
    a finely approximated wall needs more vertices than the default buffer; the cells still tile
    the disk (analytic: sum A_i = pi R^2 within the polygonal wall's excess 2 pi R tol)."""
    rng = np.random.default_rng(43)
    radius, tol = 11.0, 1e-5
    x, z = _random_in_disk(rng, 25, radius, 0.05)
    res = voronoi_cells(x, z, np.zeros(25), np.zeros(25), np.ones(25), drum_center=(0.0, 0.0),
                        drum_radius=radius, cap=10 * radius, wall_tolerance=tol)
    assert np.pi * radius**2 - 1e-9 <= res.area.sum() <= np.pi * radius**2 + 2 * np.pi * radius * tol
