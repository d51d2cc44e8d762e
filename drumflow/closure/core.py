"""closure(): equation of state, F(psi), G(psi), collapse quality and consistency checks.

Cells used (``pile``): sample count > 0, finite T and psi, and z < 0 (below the
free surface, where T_ref = -z cos(theta)/K > 0).  F and G are binned on the
pile cells with psi inside the log-spaced bins; every weight is the cell's
sample count.
"""

from __future__ import annotations

import warnings
from typing import Mapping

import numpy as np

from drumflow.types import ClosureResult, DrumflowError, Fields

from .binning import PsiSpline, bin_stats, interp_bins, log_edges, weighted_r2
from .eos import EOSExclusion, eos_mask, fit_eos
from .newton import NewtonConvergenceError, solve_psi_newton
from .profiles import (
    flowing_constants,
    psi_flowing_1d,
    psi_flowing_1d_as_printed,
    psi_static_1d_bvp,
    psi_static_1d_ivp,
)

__all__ = ["closure", "ClosureWarning"]


class ClosureWarning(UserWarning):
    """A closure step could not be completed (e.g. Newton did not converge); see the scalars."""


_GRID_VARS = ("vx", "vz", "T", "nu", "q", "psi", "count", "phase")


def _validate(f: Fields):
    x = np.asarray(f.x, float)
    z = np.asarray(f.z, float)
    shape = (z.size, x.size)
    for name in _GRID_VARS:
        a = np.asarray(getattr(f, name))
        if a.shape != shape:
            raise DrumflowError(f"Fields.{name}: shape {a.shape} differs from (nz, nx) = {shape}")
    for name in ("T", "nu", "psi", "q", "vx"):
        if not np.isfinite(np.asarray(getattr(f, name), float)).any():
            raise DrumflowError(f"Fields.{name}: all values are NaN; closure needs {name} on the grid")
    if x.size < 3 or z.size < 3:
        raise DrumflowError(f"Fields.x/z: grid {shape} too small; need at least 3 x 3 cells")
    hx, hz = np.diff(x), np.diff(z)
    h = abs(hx[0])
    if not (np.allclose(np.abs(hx), h, rtol=1e-6) and np.allclose(np.abs(hz), h, rtol=1e-6)):
        raise DrumflowError("Fields.x/z: cells must be square and evenly spaced")
    if not (np.all(hx > 0) or np.all(hx < 0)) or not (np.all(hz > 0) or np.all(hz < 0)):
        raise DrumflowError("Fields.x/z: coordinates must be monotonic")
    if not (np.isfinite(f.theta_deg) and abs(f.theta_deg) < 90):
        raise DrumflowError(f"Fields.theta_deg: {f.theta_deg} is not a slope in (-90, 90) degrees")
    return h


def _fit_weights(stats, min_bin_cells):
    """Weights of the bin means in the smooth fit: inverse variance, 0 for bins of < min_bin_cells cells."""
    return np.where(stats.n_cells >= min_bin_cells, stats.precision(), 0.0)


def _wls(cols, y, w):
    """Weighted least squares y ~ cols @ beta; returns (beta, stderr) or NaNs when underdetermined."""
    A = np.column_stack(cols)
    p = A.shape[1]
    if y.size < p + 2:
        return np.full(p, np.nan), np.full(p, np.nan)
    Aw = A * w[:, None]
    N = A.T @ Aw
    try:
        beta = np.linalg.solve(N, Aw.T @ y)
        r = y - A @ beta
        s2 = np.sum(w * r * r) / (y.size - p)
        se = np.sqrt(np.diag(s2 * np.linalg.inv(N)))
    except np.linalg.LinAlgError:
        return np.full(p, np.nan), np.full(p, np.nan)
    return beta, se


def _interface_column(zc, vxc, psic, phc, pilec, threshold):
    """Flowing/static interface in one column: walk down from the top pile cell while flowing.

    Returns (z_i, psi_i, vx_i) by linear interpolation of vx = threshold, or None.
    """
    order = np.argsort(zc)[::-1]  # top (z near 0) first
    k = [i for i in order if pilec[i]]
    if not k:
        return None
    last_flow = None
    for j, i in enumerate(k):
        if phc[i] == 1:
            last_flow = j
        else:
            break
    if last_flow is None or last_flow + 1 >= len(k):
        return None
    i1, i2 = k[last_flow], k[last_flow + 1]
    v1, v2 = vxc[i1], vxc[i2]
    s = 0.5 if v1 == v2 else np.clip((v1 - threshold) / (v1 - v2), 0.0, 1.0)
    z_i = zc[i1] + s * (zc[i2] - zc[i1])
    psi_i = psic[i1] + s * (psic[i2] - psic[i1])
    vx_i = v1 + s * (v2 - v1)
    return float(z_i), float(psi_i), float(vx_i)


def closure(
    fields: Fields,
    *,
    eos_exclude: EOSExclusion | Mapping | None = None,
    n_bins: int = 40,
    psi_range: tuple[float, float] | None = None,
    psi_lo_quantile: float = 0.005,
    smoothing: float | None = None,
    min_bin_cells: int = 5,
    solve_2d: bool = True,
    newton_tol: float = 1e-9,
    newton_max_iter: int = 50,
    on_newton_failure: str = "flag",
) -> ClosureResult:
    """Closure analysis of coarse-grained fields (SPEC section 6), paper units.

    eos_exclude : EOSExclusion (or mapping of its fields): cells with |z| >= 2 d,
                  wall distance >= 2 d, count >= 10 enter the EOS fit by default
    n_bins      : number of log-spaced psi bins over psi > 0
    psi_range   : (lo, hi) of the bins; None: count-weighted ``psi_lo_quantile``
                  of the positive psi values to the largest
    smoothing   : penalty of the smoothing spline for F and G; None = GCV
    min_bin_cells : bins with fewer cells stay in F, G but not in their smooth fits
    solve_2d    : solve the 2D problem Laplacian psi = -K F'(psi) log T_ref + G(psi)
    on_newton_failure : "flag" (default): scalars['newton_converged'] = 0, the 2D
                  errors NaN, a ClosureWarning; "raise": NewtonConvergenceError
    Raises DrumflowError on unusable input (one-line message naming the variable).
    """
    if on_newton_failure not in ("flag", "raise"):
        raise DrumflowError(f"on_newton_failure: {on_newton_failure!r} is not 'flag' or 'raise'")
    if eos_exclude is None:
        excl = EOSExclusion()
    elif isinstance(eos_exclude, EOSExclusion):
        excl = eos_exclude
    else:
        excl = EOSExclusion(**dict(eos_exclude))
    h = _validate(fields)
    x = np.asarray(fields.x, float)
    z = np.asarray(fields.z, float)
    shape = (z.size, x.size)
    X, Z = np.meshgrid(x, z)
    T = np.asarray(fields.T, float)
    nu = np.asarray(fields.nu, float)
    q = np.asarray(fields.q, float)
    psi = np.asarray(fields.psi, float)
    vx = np.asarray(fields.vx, float)
    phase = np.asarray(fields.phase, float)
    cnt = np.nan_to_num(np.asarray(fields.count, float))
    cos_t = float(np.cos(np.deg2rad(fields.theta_deg)))
    scalars: dict[str, float] = {}
    arrays: dict[str, tuple[tuple[str, ...], np.ndarray]] = {}

    pile = (cnt > 0) & np.isfinite(T) & np.isfinite(psi) & (Z < 0)
    if pile.sum() < 10:
        raise DrumflowError(f"Fields: only {int(pile.sum())} cells below z = 0 with T, psi and samples; need at least 10")

    # --- equation of state -------------------------------------------------------------
    m_eos = eos_mask(fields, excl) & pile
    if m_eos.sum() < excl.min_cells:
        raise DrumflowError(
            f"EOS fit: {int(m_eos.sum())} cells pass the exclusion (|z| >= {excl.surface_d:g} d, "
            f"wall distance >= {excl.wall_d:g} d, count >= {excl.min_count}); need at least {excl.min_cells}"
        )
    eos = fit_eos(T[m_eos], Z[m_eos], nu[m_eos], cnt[m_eos], theta_deg=fields.theta_deg, min_cells=excl.min_cells)
    if not eos.K > 0:
        raise DrumflowError(f"EOS fit: K = {eos.K:.3g} <= 0, so T_ref = -z cos(theta)/K is undefined; check nu and T")
    K = eos.K
    Tref = np.where(Z < 0, -Z * cos_t / K, np.nan)
    logTref = np.log(Tref)
    scalars.update(
        K=K, K_err=eos.K_err, nu_star=eos.nu_star, nu_star_err=eos.nu_star_err,
        eos_slope=eos.slope, eos_slope_err=eos.slope_err, eos_cov_nu_slope=float(eos.cov[0, 1]),
        eos_n_cells=float(eos.n_cells), eos_chi2_red=eos.chi2_red,
        eos_surface_exclusion_d=float(excl.surface_d), eos_wall_exclusion_d=float(excl.wall_d),
        eos_min_count=float(excl.min_count),
    )
    arrays["eos_used"] = (("z", "x"), m_eos.astype(np.int8))
    arrays["T_ref"] = (("z", "x"), Tref)

    # --- F(psi) ----------------------------------------------------------------------------
    edges = log_edges(psi[pile], cnt[pile], n_bins, psi_range, psi_lo_quantile, name="Fields.psi")
    Fst = bin_stats(psi[pile], T[pile], cnt[pile], edges)
    Fcurve = PsiSpline(Fst.coord_mean, Fst.mean, _fit_weights(Fst, min_bin_cells), lam=smoothing, name="F")
    binned = pile & (psi >= edges[0]) & (psi < edges[-1])
    dF_cell = np.where(pile, Fcurve(np.where(pile, psi, 1.0), 1), np.nan)

    # --- G(psi) ----------------------------------------------------------------------------
    Gval = np.where(pile & np.isfinite(q), q + K * dF_cell * logTref, np.nan)
    Gst = bin_stats(psi[pile], Gval[pile], cnt[pile], edges)
    Gcurve = PsiSpline(Gst.coord_mean, Gst.mean, _fit_weights(Gst, min_bin_cells), lam=smoothing, name="G")

    # --- collapse quality ------------------------------------------------------------------
    F_at = np.where(binned, interp_bins(Fst, np.where(binned, psi, 1.0)), np.nan)
    G_at = np.where(binned, interp_bins(Gst, np.where(binned, psi, 1.0)), np.nan)
    depth = -Z
    d_edges = log_edges(depth[binned], cnt[binned], n_bins, None, 0.0, name="depth")
    Tz = bin_stats(depth[binned], T[binned], cnt[binned], d_edges)
    Gz = bin_stats(depth[binned], Gval[binned], cnt[binned], d_edges)
    Tz_at = np.where(binned, interp_bins(Tz, np.where(binned, depth, 1.0)), np.nan)
    Gz_at = np.where(binned, interp_bins(Gz, np.where(binned, depth, 1.0)), np.nan)
    R2 = {}
    for label, sel in (("", binned), ("_flowing", binned & (phase == 1)), ("_static", binned & (phase == 0))):
        w = np.where(sel, cnt, 0.0)
        R2["F" + label] = weighted_r2(T, F_at, w)
        R2["G" + label] = weighted_r2(Gval, G_at, w)
        R2["F_null_depth" + label] = weighted_r2(T, Tz_at, w)
        R2["G_null_depth" + label] = weighted_r2(Gval, Gz_at, w)
        sw = w.sum()
        with np.errstate(invalid="ignore"):
            scalars["rms_F" + label] = float(np.sqrt(np.nansum(w * (T - F_at) ** 2) / sw)) if sw else np.nan
            scalars["rms_G" + label] = float(np.sqrt(np.nansum(w * (Gval - G_at) ** 2) / sw)) if sw else np.nan
        scalars["n_cells" + (label or "_binned")] = float(sel.sum())
    for k, v in R2.items():
        scalars["R2_" + k] = v
    scalars["n_bins"] = float(n_bins)
    scalars["min_bin_cells"] = float(min_bin_cells)
    scalars["n_bins_in_smooth_fit"] = float(np.sum(Fst.n_cells >= min_bin_cells))
    scalars["n_cells_below_bins"] = float((pile & (psi < edges[0])).sum())

    # --- 1D forms: fits per phase ----------------------------------------------------------
    fl = binned & (phase == 1) & np.isfinite(Gval)
    st = binned & (phase == 0) & np.isfinite(Gval)
    one = np.ones(int(fl.sum()))
    (a0, a), (a0_e, a_e) = _wls([one, psi[fl]], T[fl], cnt[fl])
    (b,), (b_e,) = _wls([one], Gval[fl], cnt[fl])
    one = np.ones(int(st.sum()))
    (c0, c), (c0_e, c_e) = _wls([one, psi[st] ** 2], T[st], cnt[st])
    (d,), (d_e,) = _wls([psi[st]], Gval[st], cnt[st])
    scalars.update(
        a_flow=a, a_flow_err=a_e, a0_flow=a0, b_flow=b, b_flow_err=b_e,
        c_static=c, c_static_err=c_e, c0_static=c0, d_static=d, d_static_err=d_e,
    )
    if not np.all(np.isfinite([a, b, c, d])):
        warnings.warn("closure: too few flowing or static cells for the 1D fits (need 3 per fit); "
                      "a_flow/b_flow/c_static/d_static may be NaN", ClosureWarning, stacklevel=2)

    # --- 1D profiles at x = 0 --------------------------------------------------------------
    j0 = int(np.argmin(np.abs(x)))
    zc = z
    prof = {k: np.full(z.size, np.nan) for k in ("flow", "flow_printed", "static", "static_bvp")}
    arrays["psi_x0_measured"] = (("z",), np.where(pile[:, j0], psi[:, j0], np.nan))
    arrays["vx_x0_measured"] = (("z",), np.where(pile[:, j0], vx[:, j0], np.nan))
    scalars["x0_column_x"] = float(x[j0])
    itf = _interface_column(zc, vx[:, j0], psi[:, j0], phase[:, j0], pile[:, j0], fields.threshold)
    for key in ("z_interface_x0", "psi_interface_x0", "vx_interface_x0", "psi1d_flow_rms_error",
                "psi1d_static_rms_error", "psi1d_static_bvp_rms_error", "psi1d_flow_A", "psi1d_flow_B",
                "vx_interface_x0_bvp"):
        scalars[key] = float("nan")
    if itf is not None and np.all(np.isfinite([a, b])):
        z_i, psi_i, vx_i = itf
        scalars.update(z_interface_x0=z_i, psi_interface_x0=psi_i, vx_interface_x0=vx_i)
        up = pile[:, j0] & (zc > z_i)
        lo = pile[:, j0] & (zc < z_i)
        A, B = flowing_constants(z_i, psi_i, vx_i, a, b, K, fields.theta_deg)
        scalars.update(psi1d_flow_A=A, psi1d_flow_B=B)
        prof["flow"][up] = psi_flowing_1d(zc[up], a, b, K, fields.theta_deg, A, B)
        prof["flow_printed"][up] = psi_flowing_1d_as_printed(zc[up], a, b, K, fields.theta_deg)
        scalars["psi1d_flow_rms_error"] = float(np.sqrt(np.mean((prof["flow"][up] - psi[up, j0]) ** 2)))
        if lo.any() and np.all(np.isfinite([c, d])):
            prof["static"][lo] = psi_static_1d_ivp(zc[lo], z_i, psi_i, vx_i, c, d, K, fields.theta_deg)
            R = float(fields.drum_radius_d)
            if np.isfinite(R) and R**2 > (x[j0] - fields.center_d[0]) ** 2:
                z_wall = fields.center_d[1] - np.sqrt(R**2 - (x[j0] - fields.center_d[0]) ** 2)
            else:
                z_wall = zc[lo].min() - h / 2
            z_wall = min(z_wall, zc[lo].min())
            prof["static_bvp"][lo], dpsi_bvp = psi_static_1d_bvp(zc[lo], z_i, psi_i, z_wall, c, d, K, fields.theta_deg)
            scalars["vx_interface_x0_bvp"] = dpsi_bvp
            with np.errstate(invalid="ignore", over="ignore"):
                scalars["psi1d_static_rms_error"] = float(np.sqrt(np.mean((prof["static"][lo] - psi[lo, j0]) ** 2)))
                scalars["psi1d_static_bvp_rms_error"] = float(
                    np.sqrt(np.mean((prof["static_bvp"][lo] - psi[lo, j0]) ** 2)))
    else:
        warnings.warn("closure: no flowing/static interface in the x = 0 column (or no flowing fit); "
                      "1D profiles not computed", ClosureWarning, stacklevel=2)
    arrays["psi_1d_flow"] = (("z",), prof["flow"])
    arrays["psi_1d_flow_printed"] = (("z",), prof["flow_printed"])
    arrays["psi_1d_static"] = (("z",), prof["static"])
    arrays["psi_1d_static_bvp"] = (("z",), prof["static_bvp"])

    # --- 2D consistency: Newton ------------------------------------------------------------
    for key in ("psi2d_L2_error", "psi2d_rel_L2_error", "vx2d_L2_error", "vx2d_rel_L2_error",
                "newton_iterations", "newton_residual", "newton_residual_rel", "psi_meas_pde_residual_rel",
                "newton_n_unknowns"):
        scalars[key] = float("nan")
    scalars["newton_converged"] = float("nan")
    psi_pred = np.full(shape, np.nan)
    vx_pred = np.full(shape, np.nan)
    if solve_2d:
        up_axis = 1 if z[-1] > z[0] else -1  # index step towards larger z (the free surface)
        above = np.zeros(shape, bool)
        if up_axis == 1:
            above[:-1] = pile[1:]
        else:
            above[1:] = pile[:-1]
        surface = pile & ~above  # top pile cell of a column: Dirichlet, measured psi
        unknown = pile & ~surface
        # unknowns must not touch the grid edge: pad by one wall cell on every side
        pad = lambda a, v: np.pad(a, 1, constant_values=v)  # noqa: E731
        unk_p = pad(unknown, False)
        start = pad(np.where(pile, psi, 0.0), 0.0)
        logT_u = pad(np.where(pile, logTref, 0.0), 0.0)[unk_p]

        def source(u):
            S = -K * Fcurve(u, 1) * logT_u + Gcurve(u, 0)
            dS = -K * Fcurve(u, 2) * logT_u + Gcurve(u, 1)
            return S, dS

        scalars["newton_n_unknowns"] = float(unknown.sum())
        # how well the measured field itself satisfies the discrete problem
        from .newton import laplacian_system

        Lm, bm, _ = laplacian_system(unk_p, start, h)
        Lu = Lm @ start[unk_p] + bm
        S0, _ = source(start[unk_p])
        scalars["psi_meas_pde_residual_rel"] = float(
            np.sqrt(np.mean((Lu - S0) ** 2)) / max(np.sqrt(np.mean(Lu**2)), np.sqrt(np.mean(S0**2)), 1e-300))
        try:
            sol = solve_psi_newton(start, unk_p, h, source, tol=newton_tol, max_iter=newton_max_iter)
        except NewtonConvergenceError as err:
            if on_newton_failure == "raise":
                raise
            sol = err.solution
            warnings.warn(f"closure: {err} -- scalars['newton_converged'] = 0, 2D errors set to NaN",
                          ClosureWarning, stacklevel=2)
        scalars.update(newton_converged=float(sol.converged), newton_iterations=float(sol.iterations),
                       newton_residual=sol.residual_rms, newton_residual_rel=sol.residual_rel)
        full = sol.psi[1:-1, 1:-1]
        if sol.converged:
            psi_pred = np.where(pile, full, np.nan)
            P = np.where(pile, full, 0.0)
            Pp = np.pad(P, ((1, 1), (0, 0)))
            dz_sign = 1.0 if up_axis == 1 else -1.0
            vxp = dz_sign * (Pp[2:] - Pp[:-2]) / (2 * h)
            vx_pred = np.where(unknown, vxp, np.nan)
            e_psi = (psi_pred - psi)[unknown]
            m_vx = unknown & np.isfinite(vx)
            e_vx = (vx_pred - vx)[m_vx]
            scalars.update(
                psi2d_L2_error=float(np.sqrt(np.mean(e_psi**2))),
                psi2d_rel_L2_error=float(np.linalg.norm(e_psi) / max(np.linalg.norm(psi[unknown]), 1e-300)),
                vx2d_L2_error=float(np.sqrt(np.mean(e_vx**2))) if e_vx.size else np.nan,
                vx2d_rel_L2_error=float(np.linalg.norm(e_vx) / max(np.linalg.norm(vx[m_vx]), 1e-300))
                if e_vx.size else np.nan,
            )
        else:
            arrays["psi_last_iterate"] = (("z", "x"), np.where(pile, full, np.nan))
    arrays["psi_pred"] = (("z", "x"), psi_pred)
    arrays["vx_pred"] = (("z", "x"), vx_pred)

    # --- per-bin and per-cell arrays -------------------------------------------------------
    arrays.update(
        psi_bin_mean=(("psi_bin",), Fst.coord_mean),
        F_std=(("psi_bin",), Fst.std),
        F_ncells=(("psi_bin",), Fst.n_cells.astype(float)),
        G_std=(("psi_bin",), Gst.std),
        G_count=(("psi_bin",), Gst.weight),
        dF=(("psi_bin",), Fcurve(Fst.centre, 1)),
        F_smooth=(("psi_bin",), Fcurve(Fst.centre, 0)),
        G_smooth=(("psi_bin",), Gcurve(Fst.centre, 0)),
        G_cell=(("z", "x"), Gval),
        F_at_cell=(("z", "x"), F_at),
        null_depth_edges=(("depth_edge",), d_edges),
        T_null_depth=(("depth_bin",), Tz.mean),
        depth_bin_mean=(("depth_bin",), Tz.coord_mean),
    )
    scalars = {k: float(v) for k, v in scalars.items()}
    return ClosureResult(
        K=K,
        K_err=eos.K_err,
        nu_star=eos.nu_star,
        nu_star_err=eos.nu_star_err,
        psi_bin=Fst.centre,
        psi_edges=edges,
        F=Fst.mean,
        G=Gst.mean,
        F_count=Fst.weight,
        R2_F=R2["F"],
        R2_G=R2["G"],
        scalars=scalars,
        arrays=arrays,
    )
