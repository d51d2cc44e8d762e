"""Coarse-grained stress and rate fields (docs/method.md, "Stress fields").

The field pass bins, per frame and per cell of the analysis grid, sums over the beads whose centre
lies in the cell (:class:`StressAccumulator`, mergeable by sum):

- ``a``: bead area pi d_i^2 / 4 (m^2); ``a u_x``, ``a u_z``, ``a u_x u_x``, ``a u_x u_z``,
  ``a u_z u_z`` with u the bead's **lab-frame** velocity on the analysis axes (sqrt(g d));
- ``S_xx``, ``S_xz``, ``S_zx``, ``S_zz``: the bead's contact stress share (Frame.contact_stress,
  Pa m^2, compression positive) rotated onto the analysis axes, S' = R S R^T with R = (e_x; e_z).

:func:`stress_fields` turns the sums into fields in the paper's units (stress rho_p g d, rates
sqrt(g/d)); the mass of a bead per unit thickness is rho_p pi d_i^2 / 4, so the area sums give
the kinetic stress and the mass density in units of rho_p without rho_p, while the contact
stress needs rho_p (from the run's simulation configuration, ``beads.density``) to leave Pa.
"""

from __future__ import annotations

import numpy as np

from drumflow._differences import central, with_neighbours
from drumflow.types import DrumflowError

__all__ = ["StressAccumulator", "bead_density", "stress_fields", "SUMS"]

SUMS = ("a", "a_ux", "a_uz", "a_uxux", "a_uxuz", "a_uzuz", "S_xx", "S_xz", "S_zx", "S_zz")


def bead_density(run):
    """The beads' material density rho_p (kg/m^3) of a run, or None when it is not known.

    A run's ``bead_density`` attribute when it has one, else ``beads.density`` of its simulation
    configuration (``run.config``, as a drumflow trajectory stores it); never a default."""
    rho = getattr(run, "bead_density", None)
    if rho is None:
        try:
            cfg = run.config
        except (AttributeError, DrumflowError):
            cfg = None
        beads = cfg.get("beads") if isinstance(cfg, dict) else None
        rho = beads.get("density") if isinstance(beads, dict) else None
    try:
        rho = float(rho)
    except (TypeError, ValueError):
        return None
    return rho if np.isfinite(rho) and rho > 0 else None


class StressAccumulator:
    """Per-cell sums of :data:`SUMS` over bead-frames, and the frames added (merge: sum)."""

    def __init__(self, n_cells: int, density: float):
        self.sums = np.zeros((len(SUMS), int(n_cells)))
        self.n_frames = 0
        self.density = float(density)

    def add(self, cells, area_m2, u, stress):
        """One frame: cells (N,) flat index (-1 off grid), area_m2 (N,), u (N, 2) lab velocity on the
        analysis axes (sqrt(g d)), stress (N, 2, 2) contact stress on the analysis axes (Pa m^2)."""
        ok = cells >= 0
        c = cells[ok]
        a = area_m2[ok]
        ux, uz = u[ok, 0], u[ok, 1]
        s = stress[ok]
        n = self.sums.shape[1]
        for k, w in enumerate((a, a * ux, a * uz, a * ux * ux, a * ux * uz, a * uz * uz,
                               s[:, 0, 0], s[:, 0, 1], s[:, 1, 0], s[:, 1, 1])):
            self.sums[k] += np.bincount(c, weights=w, minlength=n)
        self.n_frames += 1

    def merge(self, other: StressAccumulator) -> StressAccumulator:
        self.sums = self.sums + other.sums
        self.n_frames += other.n_frames
        return self

    def copy(self) -> StressAccumulator:
        new = StressAccumulator(self.sums.shape[1], self.density)
        new.sums = self.sums.copy()
        new.n_frames = self.n_frames
        return new


def rotate(stress, e_x, e_z):
    """S' = R S R^T for (N, 2, 2) lab tensors, R the rows e_x, e_z (lab unit vectors)."""
    R = np.array([e_x, e_z], dtype=float)
    return np.einsum("ai,nij,bj->nab", R, np.asarray(stress, dtype=float), R)


def _angle(a, b):
    """0.5 atan2(b, a) in degrees, in (-90, 90]."""
    return 0.5 * np.degrees(np.arctan2(b, a))


def _wrap90(a):
    return (a + 90.0) % 180.0 - 90.0


def _inside_drum(grid):
    """(nz, nx) True where the whole cell lies inside the drum wall (inside the geometry's walls for
    a silo or an incline: :func:`_inside_geometry`)."""
    if getattr(grid, "geometry", None) is not None:
        return _inside_geometry(grid)
    X, Z = np.meshgrid(grid.x, grid.z)
    dx = np.abs(X - grid.center_d[0]) + 0.5 * grid.cell
    dz = np.abs(Z - grid.center_d[1]) + 0.5 * grid.cell
    return np.hypot(dx, dz) < grid.radius_d


def _inside_geometry(grid):
    """(nz, nx) True where the whole cell lies in the geometry's box (any x when periodic) and on the
    beads' side of every segment wall that its centre projects into (the silo's floor, not its
    outlet; analysis axes = lab axes, units of d)."""
    geo = grid.geometry
    d, h = grid.d_mean_m, 0.5 * grid.cell
    X, Z = np.meshgrid(grid.x, grid.z)
    x_min, z_min, x_max, z_max = (v / d for v in geo.box)
    inside = (Z - h >= z_min) & (Z + h <= z_max)
    if geo.periodic is None:
        inside &= (X - h >= x_min) & (X + h <= x_max)
    for seg in geo.segments:
        p0, p1 = np.asarray(seg.p0) / d, np.asarray(seg.p1) / d
        e = p1 - p0
        t = ((X - p0[0]) * e[0] + (Z - p0[1]) * e[1]) / (e @ e)
        nx_, nz_ = seg.inward_normal
        # the corner of the cell nearest the wall: h (|n_x| + |n_z|) closer than the centre
        gap = (X - p0[0]) * nx_ + (Z - p0[1]) * nz_ - h * (abs(nx_) + abs(nz_))
        inside &= ~((t >= 0) & (t <= 1)) | (gap >= 0)
    return inside


def _median(a, mask):
    v = a[mask & np.isfinite(a)]
    return float(np.median(v)) if v.size else float("nan")


def stress_fields(sacc: StressAccumulator, grid, phase) -> tuple[dict, dict]:
    """The stress and rate fields (name -> (nz, nx), paper units) and their attributes.

    Units (drumflow.types.STRESS_FIELDS for each name): stresses sigma_*, pressure, shear_stress in
    rho_p g d; strain rates and shear_rate in sqrt(g/d); ux_lab, uz_lab in sqrt(g d); angles in deg;
    mu, inertial_number, nu_mass, momentum_residual_rel dimensionless; momentum_residual_x, _z in
    rho_p g. Compression positive, analysis axes.

    sacc  : the merged StressAccumulator; grid : its AnalysisGrid; phase : (nz, nx) 1 flowing,
    0 static, NaN empty (the Fields' phase map)
    """
    if sacc.n_frames == 0:
        raise DrumflowError("stress accumulator has no frames")
    shape = (grid.nz, grid.nx)
    s = {name: sacc.sums[k].reshape(shape) for k, name in enumerate(SUMS)}
    d, g, rho_p = grid.d_mean_m, grid.g, sacc.density
    area = (grid.cell * d) ** 2          # cell area (m^2)
    norm = sacc.n_frames * area
    scale = rho_p * g * d                # Pa per paper unit of stress
    sampled = s["a"] > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(sampled, s["a"], np.nan)
        nu_m = s["a"] / norm                          # area fraction of the binned centres
        ux, uz = s["a_ux"] / a, s["a_uz"] / a         # mass-weighted lab mean velocity (sqrt(g d))
        kxx = np.where(sampled, (s["a_uxux"] - s["a_ux"] * ux) / norm, np.nan)
        kxz = np.where(sampled, (s["a_uxuz"] - s["a_ux"] * uz) / norm, np.nan)
        kzz = np.where(sampled, (s["a_uzuz"] - s["a_uz"] * uz) / norm, np.nan)
        c = {ab: np.where(sampled, s[f"S_{ab}"] / norm / scale, np.nan) for ab in ("xx", "xz", "zx", "zz")}
        sxx, sxz, szx, szz = c["xx"] + kxx, c["xz"] + kxz, c["zx"] + kxz, c["zz"] + kzz
        P = 0.5 * (sxx + szz)
        sym = 0.5 * (sxz + szx)
        tau = np.hypot(0.5 * (sxx - szz), sym)
        mu = np.where(P > 0, tau / P, np.nan)
        stress_angle = _angle(sxx - szz, 2 * sym)
        h = grid.cell
        dux_dx, dux_dz = central(ux, 1, h), central(ux, 0, h)
        duz_dx, duz_dz = central(uz, 1, h), central(uz, 0, h)
        exx, ezz, exz = dux_dx, duz_dz, 0.5 * (dux_dz + duz_dx)
        gdot = 2.0 * np.hypot(0.5 * (exx - ezz), exz)
        rate_angle = _angle(-(exx - ezz), -2 * exz)
        misalign = _wrap90(stress_angle - rate_angle)
        inertial = np.where(P > 0, gdot / np.sqrt(P), np.nan)
        # momentum balance, steady in the lab frame: 0 = -d_b sigma_ab + rho g_a - rho u_b d_b u_a
        R = np.array([grid.e_x, grid.e_z])
        gravity = grid.drum.gravity if getattr(grid, "geometry", None) is None else grid.geometry.gravity
        gh = R @ (np.asarray(gravity, dtype=float) / g)
        div_x = central(sxx, 1, h) + central(sxz, 0, h)
        div_z = central(szx, 1, h) + central(szz, 0, h)
        conv_x = nu_m * (ux * dux_dx + uz * dux_dz)
        conv_z = nu_m * (ux * duz_dx + uz * duz_dz)
        res_x = -div_x + nu_m * gh[0] - conv_x
        res_z = -div_z + nu_m * gh[1] - conv_z
        res_rel = np.hypot(res_x, res_z) / nu_m
    inside = _inside_drum(grid)
    stencil = with_neighbours(sampled & inside)
    for arr in (res_x, res_z, res_rel):
        arr[~stencil] = np.nan
    # the bulk: stencil cells 2 cells inside the stencil's region and 2 cells below the free surface
    if getattr(grid, "geometry", None) is None:
        bulk = stencil & (grid.z[:, None] < -2 * grid.cell)
    else:  # no free surface is known here: the stencil cells 2 cells inside their region
        bulk = stencil.copy()
    for _ in range(2):
        bulk = with_neighbours(bulk)
    flowing, static = phase == 1, phase == 0
    out = {
        "nu_mass": nu_m, "ux_lab": ux, "uz_lab": uz,
        "sigma_c_xx": c["xx"], "sigma_c_xz": c["xz"], "sigma_c_zx": c["zx"], "sigma_c_zz": c["zz"],
        "sigma_k_xx": kxx, "sigma_k_xz": kxz, "sigma_k_zz": kzz,
        "sigma_xx": sxx, "sigma_xz": sxz, "sigma_zx": szx, "sigma_zz": szz,
        "pressure": P, "shear_stress": tau, "mu": mu, "stress_angle_deg": stress_angle,
        "strain_rate_xx": exx, "strain_rate_xz": exz, "strain_rate_zz": ezz, "shear_rate": gdot,
        "strain_rate_angle_deg": rate_angle, "misalignment_deg": misalign, "inertial_number": inertial,
        "momentum_residual_x": res_x, "momentum_residual_z": res_z, "momentum_residual_rel": res_rel,
    }
    fl = flowing & np.isfinite(inertial)
    means = {}
    for name, m in (("flowing", flowing), ("static", static)):
        mm = stencil & m
        for axis, comp in (("x", res_x), ("z", res_z)):
            v = comp[mm] / nu_m[mm]
            means[f"momentum_residual_mean_{axis}_{name}"] = float(v.mean()) if v.size else float("nan")
    attrs = {
        "stress": "present",
        "bead_density_kg_m3": rho_p,
        "stress_scale_Pa": scale,
        "shear_rate_scale_1_s": float(np.sqrt(g / d)),
        "stress_frames": int(sacc.n_frames),
        "stress_definition": (
            "compression positive; sigma = sigma_c + sigma_k per cell of area A over F frames: sigma_c = "
            "sum_frames sum_(beads in cell) R S_i R^T / (F A), S_i = Frame.contact_stress; sigma_k = "
            "sum m_i u'_i u'_i / (F A), u' the lab velocity about the cell's mass-weighted mean, "
            "m_i = rho_p pi d_i^2 / 4; P = (s_xx + s_zz) / 2, tau = sqrt(((s_xx - s_zz) / 2)^2 + "
            "((s_xz + s_zx) / 2)^2), mu = tau / P; stress in rho_p g d"),
        "strain_rate_definition": (
            "e = sym grad u of the cell-mean lab velocity (mass-weighted), central differences on the "
            "grid; shear_rate = 2 sqrt(((e_xx - e_zz) / 2)^2 + e_xz^2) (= du_x/dz in simple shear), "
            "sqrt(g/d); I = shear_rate d / sqrt(P / rho_p)"),
        "angle_definition": (
            "stress_angle_deg: major (most compressive) principal axis of sym sigma, "
            "strain_rate_angle_deg: axis of largest compression rate (of -e), both from e_x towards e_z, "
            "in (-90, 90]; misalignment_deg = their difference wrapped to [-90, 90)"),
        "momentum_definition": (
            "steady momentum balance in the lab frame (where the mean flow is steady): r = -div sigma "
            "+ rho g - rho (u . grad) u, (div sigma)_a = d_b sigma_ab, rho = nu_mass rho_p, u the lab "
            "mean velocity; momentum_residual_x, _z in rho_p g, momentum_residual_rel = |r| / (rho g); "
            "only where the cell and its 4 neighbours hold beads and lie wholly inside the wall; "
            "momentum_residual_median_<phase>: median of |r| / (rho g) over those cells of the phase "
            "(scatter and bias), momentum_residual_mean_<x|z>_<phase>: mean of r / (rho g) (the bias)"),
        "momentum_cells": int(stencil.sum()),
        "momentum_bulk_cells": int(bulk.sum()),
        "momentum_residual_median_flowing": _median(res_rel, flowing),
        "momentum_residual_median_static": _median(res_rel, static),
        "momentum_residual_median_bulk_flowing": _median(res_rel, flowing & bulk),
        "momentum_residual_median_bulk_static": _median(res_rel, static & bulk),
        **means,
        "median_pressure_flowing": _median(P, fl),
        "median_mu_flowing": _median(mu, fl),
        "median_inertial_number_flowing": _median(inertial, fl),
    }
    return out, attrs
