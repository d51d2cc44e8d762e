"""Coarse-graining of silo and incline runs (drumflow.geometry) against exact answers.

Runs are manufactured in memory as types.Run with a ``geometry`` and the placeholder drum the
simulator gives them (radius half the box diagonal, centre the box centre, omega 0).
"""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial import ConvexHull, Voronoi

from drumflow.coarse import (
    analysis_grid,
    coarse_grain,
    coarse_grain_runs,
    geometry_walls,
    incline_stream_function,
    mean_diameter,
    silo_stream_function,
    voronoi_cells,
)
from drumflow.geometry import Geometry, Segment
from drumflow.types import Drum, DrumflowError, Frame, Run

G = 9.81
D = 2e-3  # bead diameter (m)
TOP = 0.5 + np.sqrt(3) / 4 + np.pi / 6  # a unit square cell open upwards, capped by the unit disk


def placeholder_drum(geo):
    x0, z0, x1, z1 = geo.box
    return Drum(radius=0.5 * np.hypot(x1 - x0, z1 - z0), center=(0.5 * (x0 + x1), 0.5 * (z0 + z1)),
                omega=0.0, gravity=geo.gravity)


def geometry_run(geo, diameter, frames, stress=None):
    """A types.Run of the geometry from (position, velocity) pairs (contact_stress per frame optional)."""
    return Run(drum=placeholder_drum(geo), diameter=np.asarray(diameter, dtype=float),
               frame_list=tuple(Frame(step=k, time=0.01 * k, position=p, velocity=v, contact_stress=stress)
                                for k, (p, v) in enumerate(frames)),
               geometry=geo)


class DenseRun:
    """Run-like with a known bead density, for the stress fields."""

    def __init__(self, run, density):
        self.drum, self.diameter, self.geometry = run.drum, run.diameter, run.geometry
        self.n_frames, self._run, self.bead_density = run.n_frames, run, density

    def frames(self):
        return self._run.frames()


def square_lattice(x_lo, x_hi, z_lo, z_hi, a=1.0):
    """Centres a (i + 1/2), a (j + 1/2) inside [x_lo, x_hi] x [z_lo, z_hi] (any unit)."""
    x = np.arange(x_lo + 0.5 * a, x_hi, a)
    z = np.arange(z_lo + 0.5 * a, z_hi, a)
    X, Z = np.meshgrid(x, z)
    return X.ravel(), Z.ravel()


# -- Voronoi cells --------------------------------------------------------------------------------

def test_silo_lattice_cells_fill_the_box_and_leave_the_outlet_open():
    """Analytic: a unit square lattice filling a silo of width 10, outlet 2 (units of d): every cell
    is its unit square (the walls and the floor cut it on the wall), except the top row and the two
    beads over the outlet, whose cells open onto the cap disk: 1/2 + sqrt 3/4 + pi/6 each."""
    geo = Geometry.silo(width=10.0, height=20.0, outlet=2.0, d_max=1.0)
    x, z = square_lattice(-5.0, 5.0, 0.0, 10.0)
    n = x.size
    res = voronoi_cells(x, z, np.zeros(n), np.zeros(n), np.ones(n), cap=1.0, **geometry_walls(geo, 1.0))
    open_ = (z == z.max()) | ((z == 0.5) & (np.abs(x) < 1.0))
    assert np.abs(res.area[~open_] - 1.0).max() < 1e-12
    assert np.abs(res.area[open_] - TOP).max() < 1e-12
    assert abs(res.area.sum() - (100.0 + (TOP - 1.0) * open_.sum())) < 1e-9
    assert np.abs(res.nu[~open_] - np.pi / 4).max() < 1e-12
    # beads on a wall or under the cap have no q; the others are interior
    at_wall = (np.abs(x) == 4.5) | ((z == 0.5) & (np.abs(x) > 1.0))
    assert not res.interior[open_ | at_wall].any()
    assert res.interior[~open_ & ~at_wall].all()


def _box_segments(x0, z0, x1, z1):
    """The four walls of a closed box, counter-clockwise (beads inside)."""
    return (Segment((x0, z0), (x1, z0)), Segment((x1, z0), (x1, z1)), Segment((x1, z1), (x0, z1)),
            Segment((x0, z1), (x0, z0)))


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(10, 200), w=st.floats(3.0, 15.0), h=st.floats(3.0, 15.0))
def test_uncapped_cells_tile_a_closed_box_and_match_scipy(seed, n, w, h):
    """Analytic: with no cap the cells of points in a closed box of segments tile it, sum A_i = w h
    (exactly: the walls are straight), and every cell away from the walls is the scipy/Qhull cell."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.01, w - 0.01, n) - 0.3 * w
    z = rng.uniform(0.01, h - 0.01, n) + 1.0
    box = (-0.3 * w, 1.0, 0.7 * w, 1.0 + h)
    geo = Geometry(kind="custom", gravity=(0.0, -G), box=box, segments=_box_segments(*box))
    res = voronoi_cells(x, z, np.zeros(n), np.zeros(n), np.ones(n), cap=10 * (w + h),
                        **geometry_walls(geo, 1.0))
    assert abs(res.area.sum() - w * h) <= 1e-9 * w * h
    vor = Voronoi(np.column_stack((x, z)))
    for i in range(n):
        reg = vor.regions[vor.point_region[i]]
        if -1 in reg or not reg:
            continue
        v = vor.vertices[reg]
        if (v[:, 0] <= box[0]).any() or (v[:, 0] >= box[2]).any() or (v[:, 1] <= box[1]).any() \
                or (v[:, 1] >= box[3]).any():
            continue
        assert res.interior[i]
        assert abs(ConvexHull(v).volume - res.area[i]) <= 1e-9 * max(1.0, res.area[i])


def test_beads_outside_a_wall_get_no_cell():
    """A bead beyond a wall it projects into is outside the geometry: NaN area, like the drum's."""
    geo = Geometry.silo(width=10.0, height=20.0, outlet=2.0, d_max=1.0)
    x, z = np.array([-3.0, 0.0, 3.0]), np.array([-0.5, -0.5, 2.0])  # under the floor, in the outlet, inside
    res = voronoi_cells(x, z, np.zeros(3), np.zeros(3), np.ones(3), cap=1.0, **geometry_walls(geo, 1.0))
    assert np.isnan(res.area[0]) and not res.interior[0]
    assert abs(res.area[1] - np.pi) < 1e-12 and abs(res.area[2] - np.pi) < 1e-12


@settings(max_examples=10, deadline=None)
@given(shift=st.floats(0.0, 12.0))
def test_incline_lattice_cells_are_equal_at_the_ends_too(shift):
    """Analytic: a unit square lattice over the incline's glued base (12 base beads of diameter 1 on
    z = 0, flowing rows at z = 1 ... 5), shifted by any x: every cell is a unit square, those at the
    two ends included (periodic images), the lowest row cut by the base beads; the top row is capped."""
    geo = Geometry.incline(length=12.0, angle_deg=25.0, base_diameter=1.0, height=20.0)
    X, Z = np.meshgrid(np.arange(12) + 0.5 + shift, np.arange(1.0, 6.0))
    x, z = X.ravel(), Z.ravel()  # x beyond the period: wrapped
    n = x.size
    res = voronoi_cells(x, z, np.zeros(n), np.zeros(n), np.ones(n), cap=1.0, **geometry_walls(geo, 1.0))
    top = z == z.max()
    assert np.abs(res.area[~top] - 1.0).max() < 1e-9
    assert np.abs(res.area[top] - TOP).max() < 1e-9
    assert res.interior[~top].all() and not res.interior[top].any()


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), shift=st.integers(-30, 30))
def test_incline_cells_do_not_move_with_a_periodic_shift(seed, shift):
    """Property: shifting a random packing along the periodic x by whole base beads (the base is
    then the same) leaves each bead's area, interior flag and vorticity unchanged, for any velocity
    field (the images carry their bead's velocity), beads at the ends included."""
    rng = np.random.default_rng(seed)
    geo = Geometry.incline(length=10.0, angle_deg=20.0, base_diameter=1.0, height=20.0)
    walls = geometry_walls(geo, 1.0)
    X, Z = np.meshgrid(np.arange(10) + 0.5, np.arange(1.0, 7.0))
    x = X.ravel() + rng.normal(0, 0.08, X.size)
    z = Z.ravel() + rng.normal(0, 0.08, X.size)
    n = x.size
    vx, vz = rng.normal(0, 1, n), rng.normal(0, 1, n)
    diam = rng.uniform(0.9, 1.1, n)
    a = voronoi_cells(x, z, vx, vz, diam, cap=1.0, **walls)
    b = voronoi_cells(x + shift, z, vx, vz, diam, cap=1.0, **walls)
    assert np.allclose(a.area, b.area, rtol=0, atol=1e-9)
    assert (a.interior == b.interior).all() and a.interior.any()
    assert np.allclose(a.vorticity[a.interior], b.vorticity[a.interior], rtol=0, atol=1e-9)


def test_voronoi_cells_refuses_a_drum_and_walls_together_and_no_wall():
    one = np.zeros(1)
    with pytest.raises(DrumflowError, match="not both"):
        voronoi_cells(one, one, one, one, one + 1, drum_center=(0, 0), drum_radius=5.0, period=(0.0, 10.0))
    with pytest.raises(DrumflowError, match="no wall"):
        voronoi_cells(one, one, one, one, one + 1)
    with pytest.raises(DrumflowError, match="period length"):
        voronoi_cells(one, one, one, one, one + 1, period=(0.0, 1.0))


# -- stream functions ----------------------------------------------------------------------------

def test_silo_stream_function_of_a_uniform_downward_flow_is_linear_in_x():
    """Analytic: vz = -U everywhere gives psi = U (x - x_wall), psi = 0 on the left wall, the
    discharge U w at the right; empty cells inside a row are integrated through, vx = dz psi = 0."""
    x = -4.5 + np.arange(10.0)
    z = 0.5 + np.arange(6.0)
    vz = np.full((6, 10), -0.3)
    vz[2, 4] = np.nan
    psi, filled = silo_stream_function(vz, x, z, x_wall=-5.0, return_filled=True)
    assert filled == 1
    assert np.abs(psi - 0.3 * (x[None, :] + 5.0)).max() < 1e-12


def test_incline_stream_function_of_a_linear_shear_is_quadratic():
    """Analytic: vx = s z gives psi = s z^2 / 2 from psi = 0 on the base (the trapezoid rule and the
    linear extrapolation to the base are exact for a linear profile)."""
    x = 0.5 + np.arange(8.0)
    z = 1.5 + np.arange(7.0)
    vx = np.repeat((0.2 * z)[:, None], 8, axis=1)
    psi = incline_stream_function(vx, x, z, z_base=0.0)
    assert np.abs(psi - 0.1 * z[:, None] ** 2).max() < 1e-12


# -- the whole coarse-graining -----------------------------------------------------------------

def _silo_lattice_run(n_frames=4, U=0.05, stress=None):
    geo = Geometry.silo(width=10 * D, height=20 * D, outlet=2 * D, d_max=D)
    x, z = square_lattice(-5.0, 5.0, 0.0, 10.0)
    pos = np.column_stack((x, z)) * D
    vel = np.column_stack((np.zeros(x.size), np.full(x.size, -U)))
    return geo, geometry_run(geo, np.full(x.size, D), [(pos, vel)] * n_frames, stress=stress)


def test_silo_fields_on_the_lab_axes():
    """Analytic: a lattice of beads at the cell centres falling at U: the grid covers the box
    (x from -w/2, z = 0 a row edge), vx = 0, vz = -U, psi = U (x + w/2) in paper units, nu = pi/4
    in the closed cells; the axes are the lab's, theta 0."""
    U = 0.05
    geo, run = _silo_lattice_run(U=U)
    f = coarse_grain(run)
    us = U / np.sqrt(G * D)
    assert f.attrs["geometry_kind"] == "silo" and f.theta_deg == 0.0
    assert list(f.attrs["e_x_lab"]) == [1.0, 0.0] and list(f.attrs["e_z_lab"]) == [0.0, 1.0]
    assert np.allclose(f.x, -4.5 + np.arange(10)) and np.allclose(np.diff(f.z), 1.0)
    assert f.z[0] == np.floor(geo.box[1] / D + 1e-9) + 0.5 and f.z[-1] == 19.5  # the box, z = 0 an edge
    ok = f.count > 0
    assert ok.sum() == 100 and (ok == ((f.z >= 0) & (f.z < 10))[:, None]).all()
    assert np.abs(f.vx[ok]).max() < 1e-12 and np.abs(f.vz[ok] + us).max() < 1e-12
    X = np.broadcast_to(f.x, f.count.shape)
    assert np.abs(f.psi[ok] - us * (X[ok] + 5.0)).max() < 1e-9
    assert np.isnan(f.psi[~ok]).all()
    Z = np.broadcast_to(f.z[:, None], f.count.shape)
    closed = ok & (Z < 9.0) & ~((Z == 0.5) & (np.abs(X) < 1.0))
    assert np.abs(f.nu[closed] - np.pi / 4).max() < 1e-12


def test_silo_time_blocks_and_stress_fields():
    """The leave-one-out fields of time blocks work on a silo (no surface fit per block), and an
    isotropic contact stress P0 (a share P0 A_cell per bead, one bead per cell) gives pressure
    P0 / (rho_p g d) and shear 0 on the grid, with momentum cells inside the walls."""
    P0, rho = 120.0, 2500.0
    n = 100
    S = np.zeros((n, 2, 2))
    S[:, 0, 0] = S[:, 1, 1] = P0 * D * D
    geo, run = _silo_lattice_run(stress=S)
    out = coarse_grain_runs([DenseRun(run, rho)], time_blocks=2)
    assert out.subsets == "time blocks" and len(out.leave_one_out) == 2
    f = out.fields
    assert f.stress is not None
    ok = f.count > 0
    assert np.abs(f.stress["pressure"][ok] - P0 / (rho * G * D)).max() < 1e-9
    assert np.abs(f.stress["shear_stress"][ok]).max() < 1e-9
    assert f.attrs["momentum_cells"] > 0


def _incline_shear_run(s_lab, n_frames=3, wrap_half=True):
    geo = Geometry.incline(length=12 * D, angle_deg=25.0, base_diameter=D, height=20 * D)
    X, Z = np.meshgrid(np.arange(12) + 0.5, np.arange(6) + 1.5)
    x, z = X.ravel() * D, Z.ravel() * D
    frames = []
    for k in range(n_frames):
        xk = x.copy()
        if wrap_half:  # unwrapped positions: a bead one period on, as before the simulator wraps it
            xk[k::2] += 12 * D * (1 if k % 2 else -1)
        frames.append((np.column_stack((xk, z)), np.column_stack((s_lab * z, np.zeros(z.size)))))
    return geo, geometry_run(geo, np.full(x.size, D), frames)


def test_incline_fields_of_a_linear_shear():
    """Analytic: v_x = s z over the base: psi = s z^2 / 2 (paper units, s' = s sqrt(d/g)) in every
    column, the same in all columns (periodic, positions wrapped), q = s' at every interior bead
    (the base beads at rest lie on the same linear profile), nu = pi/4 in the unit cells (pi/5 in
    the lowest row, whose cells reach down to the base beads), theta = the incline's angle."""
    s_lab = 3.0
    geo, run = _incline_shear_run(s_lab)
    f = coarse_grain(run)
    sp = s_lab * np.sqrt(D / G)
    assert f.attrs["geometry_kind"] == "incline" and abs(f.theta_deg - 25.0) < 1e-12
    assert np.allclose(f.x, np.arange(12) + 0.5) and f.z[0] == -0.5
    ok = f.count > 0
    assert ok.sum() == 72 and ok[:, 0].sum() == 6
    Z = np.broadcast_to(f.z[:, None], f.count.shape)
    assert np.abs(f.vx[ok] - sp * Z[ok]).max() < 1e-12
    assert np.abs(f.psi[ok] - 0.5 * sp * Z[ok] ** 2).max() < 1e-9
    top = Z == Z[ok].max()
    assert np.abs(f.q[ok & ~top] - sp).max() < 1e-9 and np.isnan(f.q[ok & top]).all()
    # the lowest row (z = 1.5) reaches down to the bisector with the base beads, z = 0.75
    low = Z == 1.5
    assert np.abs(f.nu[ok & ~top & ~low] - np.pi / 4).max() < 1e-12
    assert np.abs(f.nu[ok & low] - np.pi / 5).max() < 1e-12


def test_incline_local_temperature_is_zero_for_a_steady_shear():
    """The temperature pass wraps x too: a linear shear on the cell centres has local T = 0."""
    geo, run = _incline_shear_run(2.0)
    f = coarse_grain(run, temperature="local")
    ok = f.count > 0
    assert np.abs(f.T[ok]).max() < 1e-20


def test_geometry_runs_are_checked():
    """One geometry per set of runs; a silo's axes are not fitted (theta_deg refused); an unknown
    kind is refused; a grid of one geometry does not take a run of another."""
    _, silo = _silo_lattice_run()
    _, incline = _incline_shear_run(1.0)
    with pytest.raises(DrumflowError, match="geometry"):
        mean_diameter([silo, incline])
    with pytest.raises(DrumflowError, match="theta_deg"):
        analysis_grid([silo], theta_deg=20.0)
    grid = analysis_grid([silo])
    from drumflow.coarse import accumulate_run
    with pytest.raises(DrumflowError, match="geometry"):
        accumulate_run(incline, grid)
    custom = Geometry(kind="custom", gravity=(0.0, -G), box=(0, 0, 1, 1), segments=_box_segments(0, 0, 1, 1))
    run = geometry_run(custom, [D], [(np.array([[0.5, 0.5]]), np.zeros((1, 2)))])
    with pytest.raises(DrumflowError, match="kind"):
        analysis_grid([run])


def test_a_drum_geometry_keeps_the_drum_path():
    """A run whose geometry is a drum gives exactly the fields of the same run without it."""
    from .manufacture import lattice, rotation, run_of

    rng = np.random.default_rng(3)
    drum = Drum(radius=20 * D, omega=0.5)
    pos = lattice(20 * D, 1.05 * D, slope=np.tan(np.radians(25)), jitter=0.03 * D, rng=rng)
    frames = [(pos, rotation(pos, (0, 0), 0.5) + rng.normal(0, 0.01, pos.shape)) for _ in range(3)]
    plain = run_of(drum, np.full(pos.shape[0], D), frames)
    tagged = Run(drum=drum, diameter=plain.diameter, frame_list=plain.frame_list,
                 geometry=Geometry.drum(radius=20 * D, omega=0.5))
    a, b = coarse_grain(plain), coarse_grain(tagged)
    for name in ("vx", "vz", "T", "nu", "q", "psi", "count"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    assert a.attrs == b.attrs


def test_two_silo_runs_merge_and_the_grid_pickles():
    """Two runs of one silo merge (the leave-one-out fields of each packing), and the grid of a
    geometry survives pickling with the same key (the tasks of a dask map carry it)."""
    import pickle

    _, a = _silo_lattice_run(n_frames=2, U=0.05)
    _, b = _silo_lattice_run(n_frames=3, U=0.05)
    out = coarse_grain_runs([a, b], time_blocks=1)
    assert out.subsets == "packings" and len(out.leave_one_out) == 2
    assert out.fields.n_runs == 2 and out.fields.n_frames == 5
    grid = analysis_grid([a])
    again = pickle.loads(pickle.dumps(grid))
    assert again.key == grid.key and again.geometry.kind == "silo"
