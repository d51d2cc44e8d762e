"""Equation of state nu = nu* + K nu* T/(z cos theta) (paper eq. nuvsT), paper units.

The relation is linear in X = T/(z cos theta) (X <= 0 in the pile, z < 0):
nu = nu* + S X with intercept nu* and slope S = K nu*.  A weighted least-squares
fit gives (nu*, S) with their covariance; K = S / nu* and its standard error
follow by first-order propagation including the covariance of nu* and S.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drumflow.types import DrumflowError

__all__ = ["EOSExclusion", "EOSFit", "fit_eos", "eos_mask", "eos_step"]


@dataclass(frozen=True)
class EOSExclusion:
    """Which cells enter the EOS fit.

    surface_d : keep cells with |z| >= surface_d (d) below the free surface z = 0
    wall_d    : keep cells at distance >= wall_d (d) from the drum wall
    min_count : keep cells with at least min_count samples (bead-frames)
    min_cells : fewest cells the fit accepts
    """

    surface_d: float = 2.0
    wall_d: float = 2.0
    min_count: int = 10
    min_cells: int = 10


@dataclass(frozen=True)
class EOSFit:
    """Result of the EOS fit (all dimensionless).

    K, K_err, nu_star, nu_star_err : fitted constants and standard errors
    slope, slope_err               : S = K nu* and its standard error
    cov                            : 2x2 covariance of (nu*, S)
    n_cells                        : cells used
    chi2_red                       : weighted residual variance per degree of freedom
    """

    K: float
    K_err: float
    nu_star: float
    nu_star_err: float
    slope: float
    slope_err: float
    cov: np.ndarray
    n_cells: int
    chi2_red: float


def fit_eos(T, z, nu, weights=None, *, theta_deg: float, min_cells: int = 10) -> EOSFit:
    """Weighted least-squares fit of nu = nu* + K nu* T/(z cos theta).

    T (g d), z (d, < 0), nu (-) : 1D arrays of the cells to fit
    weights : per-cell weights proportional to 1/var(nu) (e.g. sample counts);
              None for equal weights.  Their overall scale does not matter: the
              covariance is scaled by the weighted residual variance
              s^2 = sum w r^2 / (n - 2), the usual estimate when the noise level
              is unknown.  Errors in T are neglected.
    """
    T = np.asarray(T, float).ravel()
    z = np.asarray(z, float).ravel()
    nu = np.asarray(nu, float).ravel()
    w = np.ones_like(T) if weights is None else np.asarray(weights, float).ravel()
    if not (T.shape == z.shape == nu.shape == w.shape):
        raise DrumflowError("fit_eos: T, z, nu and weights must have the same length")
    cos_t = np.cos(np.deg2rad(theta_deg))
    if not cos_t > 0:
        raise DrumflowError(f"theta_deg: {theta_deg} gives cos(theta) <= 0; the EOS needs |theta| < 90 deg")
    ok = np.isfinite(T) & np.isfinite(z) & np.isfinite(nu) & np.isfinite(w) & (w > 0) & (z < 0)
    n = int(ok.sum())
    if n < max(min_cells, 3):
        raise DrumflowError(
            f"EOS fit: only {n} usable cells (finite T, nu, z < 0, weight > 0); need at least {max(min_cells, 3)}"
        )
    X = T[ok] / (z[ok] * cos_t)
    y = nu[ok]
    w = w[ok]
    A = np.column_stack([np.ones(n), X])
    Aw = A * w[:, None]
    N = A.T @ Aw
    if np.ptp(X) <= 0 or np.linalg.cond(N) > 1e14:
        raise DrumflowError("T: no spread in T/(z cos theta) among the EOS cells; K cannot be fitted")
    beta = np.linalg.solve(N, Aw.T @ y)
    r = y - A @ beta
    s2 = float(np.sum(w * r * r) / (n - 2))
    cov = s2 * np.linalg.inv(N)
    nu_star, S = float(beta[0]), float(beta[1])
    K = S / nu_star
    # dK = dS/nu* - S dnu*/nu*^2
    grad = np.array([-S / nu_star**2, 1.0 / nu_star])
    K_var = float(grad @ cov @ grad)
    return EOSFit(
        K=K,
        K_err=float(np.sqrt(max(K_var, 0.0))),
        nu_star=nu_star,
        nu_star_err=float(np.sqrt(cov[0, 0])),
        slope=S,
        slope_err=float(np.sqrt(cov[1, 1])),
        cov=cov,
        n_cells=n,
        chi2_red=s2,
    )


def wall_distance(fields) -> np.ndarray:
    """Distance (d) from each cell centre to the drum wall, (nz, nx).

    Uses the drum radius and centre when known; otherwise the Euclidean distance
    to the nearest cell with no sample (a stand-in for the wall, stated).
    """
    X, Z = np.meshgrid(np.asarray(fields.x, float), np.asarray(fields.z, float))
    R = float(fields.drum_radius_d)
    if np.isfinite(R):
        cx, cz = fields.center_d
        return R - np.hypot(X - cx, Z - cz)
    from scipy.ndimage import distance_transform_edt

    filled = np.asarray(fields.count) > 0
    h = abs(float(fields.x[1] - fields.x[0])) if len(fields.x) > 1 else 1.0
    return distance_transform_edt(filled) * h


def eos_mask(fields, excl: EOSExclusion) -> np.ndarray:
    """Boolean (nz, nx) mask of the cells that enter the EOS fit."""
    Z = np.broadcast_to(np.asarray(fields.z, float)[:, None], np.shape(fields.T))
    cnt = np.nan_to_num(np.asarray(fields.count, float))
    return (
        np.isfinite(fields.T)
        & np.isfinite(fields.nu)
        & (Z <= -excl.surface_d)
        & (wall_distance(fields) >= excl.wall_d)
        & (cnt >= excl.min_count)
    )


def eos_step(cells, fields, excl: EOSExclusion, weights: str = "count", which: str = "pile"):
    """Closure step "eos": the fit over the pile cells that pass ``excl``; returns EOSResult.

    weights : "count" (samples per cell) or "equal".
    which   : "pile" (every cell that passes ``excl``) or "flowing" (those of the flowing phase);
              the other selection is fitted too and recorded (K_pile / K_flowing), NaN when it
              cannot be fitted.
    Raises DrumflowError (one line) when the chosen fit cannot be done or gives K <= 0
    (T_ref = -z cos(theta)/K would be undefined).
    """
    from drumflow.types import EOSResult

    band = eos_mask(fields, excl) & cells.pile
    masks = {"pile": band, "flowing": band & (cells.phase == 1)}
    m = masks[which]
    if m.sum() < excl.min_cells:
        raise DrumflowError(
            f"EOS fit: {int(m.sum())} cells pass the exclusion (|z| >= {excl.surface_d:g} d, "
            f"wall distance >= {excl.wall_d:g} d, count >= {excl.min_count}); need at least {excl.min_cells}"
        )
    w = cells.cnt[m] if weights == "count" else np.ones(int(m.sum()))
    fit = fit_eos(cells.T[m], cells.Z[m], cells.nu[m], w, theta_deg=cells.theta_deg, min_cells=excl.min_cells)
    if not fit.K > 0:
        raise DrumflowError(f"EOS fit: K = {fit.K:.3g} <= 0, so T_ref = -z cos(theta)/K is undefined; check nu and T")
    T_ref = np.where(cells.Z < 0, -cells.Z * cells.cos_t / fit.K, np.nan)
    alt = {}
    for name, mk in masks.items():
        try:
            wk = cells.cnt[mk] if weights == "count" else np.ones(int(mk.sum()))
            fk = fit_eos(cells.T[mk], cells.Z[mk], cells.nu[mk], wk, theta_deg=cells.theta_deg,
                         min_cells=excl.min_cells)
            alt[name] = (fk.K, fk.K_err, fk.nu_star, fk.nu_star_err, float(fk.n_cells))
        except DrumflowError:
            alt[name] = (np.nan, np.nan, np.nan, np.nan, float(mk.sum()))
    return EOSResult(
        cells=which,
        K_pile=alt["pile"][0], K_pile_err=alt["pile"][1], nu_star_pile=alt["pile"][2],
        nu_star_pile_err=alt["pile"][3], n_cells_pile=alt["pile"][4],
        K_flowing=alt["flowing"][0], K_flowing_err=alt["flowing"][1], nu_star_flowing=alt["flowing"][2],
        nu_star_flowing_err=alt["flowing"][3], n_cells_flowing=alt["flowing"][4],
        K=fit.K, K_err=fit.K_err, nu_star=fit.nu_star, nu_star_err=fit.nu_star_err, slope=fit.slope,
        slope_err=fit.slope_err, cov_nu_slope=float(fit.cov[0, 1]), n_cells=float(fit.n_cells),
        chi2_red=fit.chi2_red, surface_exclusion_d=float(excl.surface_d), wall_exclusion_d=float(excl.wall_d),
        min_count=float(excl.min_count), used=m.astype(np.int8), T_ref=T_ref,
    )
