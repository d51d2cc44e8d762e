"""drumflow.closure.surface: a silo's or incline's fields moved onto the closure's axes, z = 0 on the
free surface (docs/method.md, "Geometries"), against layers built with a known surface."""

from __future__ import annotations

import numpy as np
import pytest

from drumflow.closure.surface import free_surface_height, surface_frame
from drumflow.types import DrumflowError, Fields


def _layer(h, kind, vz=0.0, dip=None, z_min=0.0):
    """A layer of nu = 0.8 up to 2 d below z = h (d), falling linearly to 0 at 2 d above it (half
    the bulk value exactly at h, and linear between cell centres), on 40 columns, empty above;
    with ``dip``, the middle 4 columns' surface lies that much lower (a silo's crater)."""
    x = np.arange(-19.5, 20.0)
    z = np.arange(z_min + 0.5, 40.0)
    Z, X = np.meshgrid(z, x, indexing="ij")
    top = np.full(x.size, h, float)
    if dip is not None:
        top[np.abs(x) < 2] -= dip
    frac = np.clip((top[None, :] + 2.0 - Z) / 4.0, 0.0, 1.0)
    inside = frac > 0
    nu = np.where(frac > 0, 0.8 * frac, np.nan)
    count = np.where(frac > 0, 100.0, 0.0)
    vx = np.where(inside, 0.05 * Z, np.nan)
    vzf = np.where(inside, vz, np.nan)
    one = np.ones_like(nu)
    return Fields(x=x, z=z, vx=vx, vz=vzf, T=one, nu=nu, q=one, psi=one, count=count,
                  phase=np.where(count > 0, (vx > 0.2).astype(float), np.nan), theta_deg=24.0, omega_rpm=0.0,
                  d_mean_m=3.3e-3, g=9.81, n_frames=10, n_runs=1, drum_radius_d=30.0,
                  attrs={"geometry_kind": kind})


def test_the_surface_of_a_flat_layer_is_found_and_moved_to_z_0():
    f = _layer(17.3, "incline")
    h, heights = free_surface_height(f)
    assert h == pytest.approx(17.3, abs=1e-9)
    np.testing.assert_allclose(heights, 17.3, atol=1e-9)
    g = surface_frame(f)
    np.testing.assert_allclose(g.z, f.z - 17.3)
    assert np.isnan(g.drum_radius_d) and g.attrs["surface_shift_d"] == pytest.approx(17.3)
    assert surface_frame(g) is g  # moved once


def test_a_silo_takes_the_heap_away_from_its_crater_and_its_flowing_phase_from_the_speed():
    f = _layer(25.0, "silo", vz=-0.5, dip=6.0)
    g = surface_frame(f)
    assert g.attrs["surface_shift_d"] == pytest.approx(25.0, abs=1e-9)  # the median column
    assert g.attrs["surface_min_d"] == pytest.approx(-6.0, abs=1e-9)
    # v_x alone would call the slow bottom rows static; the speed |v| = 0.5 > 0.2 flows everywhere
    filled = np.asarray(f.count) > 0
    assert np.all(g.phase[filled] == 1.0)
    assert np.any(f.phase[filled] == 0.0)


def test_the_silo_drops_the_free_fall_below_its_floor():
    f = _layer(25.0, "silo", vz=-0.5, z_min=-6.0)  # 6 rows below the floor z = 0, filled (falling beads)
    g = surface_frame(f)
    below = np.asarray(f.z) < 0
    assert np.all(np.asarray(g.count)[below] == 0) and np.all(np.isnan(np.asarray(g.T)[below]))
    assert np.all(np.asarray(g.count)[~below] == np.asarray(f.count)[~below])


def test_a_drum_is_left_alone_and_an_empty_field_is_refused():
    f = _layer(10.0, "drum")
    assert surface_frame(f) is f
    empty = _layer(10.0, "incline")
    from dataclasses import replace

    empty = replace(empty, count=np.zeros_like(empty.count), nu=np.full_like(empty.nu, np.nan))
    with pytest.raises(DrumflowError, match="filled cells"):
        surface_frame(empty)
