"""Closure step "consistency_2d": does psi follow from F and G?  (docs/method.md, "2D problem")

Problem: Laplacian psi = -K F'(psi) log T_ref + G(psi) on the pile cells below the free surface
(5-point Laplacian on the cell grid).  Boundary conditions: the top pile cell of each column keeps
the measured psi (the free surface); every neighbour outside the pile is wall, psi = 0.
Start: the harmonic field of those boundary values (no measured psi inside the domain).
Solver: pseudo-transient continuation (:func:`drumflow.closure.solve2d.solve_psi_ptc`), converged
when the RMS residual is <= tol times the larger RMS of the two sides.

F and G enter as smooth curves (:mod:`drumflow.closure.smooth`), one solve per representation:
"spline" (the smoothing spline in psi, fitted even for F and odd for G about psi = 0), "forms" (the
paper's per-phase forms joined by the measured flowing fraction), "logspline" (P-spline in log psi,
F nondecreasing).  For
each, G is re-binned with that representation's F' (q + K F_r'(psi) log T_ref), so that F and G
of one solve belong together.
"""

from __future__ import annotations

import numpy as np

from drumflow.types import Check2DResult, DrumflowError, EOSResult, Solve2DResult

from .binning import PsiSpline, bin_stats
from .fg import FBins, fit_weights, g_cells
from .forms1d import phase_fits
from .smooth import Continued, LogSpline, PhaseForms, logistic_phase_fit
from .solve2d import laplacian_system, solve_psi_ptc

__all__ = ["check_2d_step", "representation_curves", "problem_2d"]


def _rel(a, b, sel):
    """||a - b|| / ||b|| over sel (finite entries), NaN when empty."""
    m = sel & np.isfinite(a) & np.isfinite(b)
    if not m.any():
        return float("nan")
    nb = np.linalg.norm(b[m])
    return float(np.linalg.norm(a[m] - b[m]) / nb) if nb > 0 else float("nan")


def representation_curves(rep: str, cells, fb: FBins, K: float, logTref, *, smoothing=None, min_bin_cells=5):
    """(F curve, G curve, G bin statistics) of one representation; raises DrumflowError when it
    cannot be built (too few bins, a phase without cells)."""
    st = fb.stats
    w = fit_weights(st, min_bin_cells)
    if rep == "spline":
        Fc = PsiSpline(st.coord_mean, st.mean, w, lam=smoothing, name="F", parity="even")
    elif rep == "logspline":
        Fc = LogSpline(st.coord_mean, st.mean, w, space="log", monotone=True, name="F")
    elif rep == "forms":
        fits = phase_fits(cells, fb.binned, None)
        psi_j, delta = logistic_phase_fit(cells.psi[fb.binned], cells.phase[fb.binned], cells.cnt[fb.binned])
        Fc = PhaseForms((fits["c0_static"], 0.0, fits["c_static"]), (fits["a0_flow"], fits["a_flow"]), psi_j, delta,
                        name="F")
    else:
        raise DrumflowError(f"closure option representations: {rep!r} is not logspline, forms or spline")
    if rep != "forms":
        Fc = Continued(Fc, 1)
    cell = g_cells(cells, lambda p: Fc(p, 1), K, logTref)
    pile = cells.pile
    gst = bin_stats(cells.psi[pile], cell[pile], cells.cnt[pile], fb.edges)
    gw = fit_weights(gst, min_bin_cells)
    if rep == "spline":
        Gc = PsiSpline(gst.coord_mean, gst.mean, gw, lam=smoothing, name="G", parity="odd")
    elif rep == "logspline":
        Gc = LogSpline(gst.coord_mean, gst.mean, gw, space="auto", monotone=False, name="G")
    else:
        gf = phase_fits(cells, fb.binned, cell)
        Gc = PhaseForms((0.0, gf["d_static"]), (gf["b_flow"],), Fc.psi_j, Fc.delta, name="G")
    if rep != "forms":
        Gc = Continued(Gc, 0)
    return Fc, Gc, gst


def problem_2d(cells):
    """Masks of the 2D problem on the grid padded by one wall cell: (pile, surface, unknown_padded,
    values_padded) with values = measured psi on the pile, 0 elsewhere."""
    pile = cells.pile
    above = np.zeros(pile.shape, bool)
    if cells.up_axis == 1:
        above[:-1] = pile[1:]
    else:
        above[1:] = pile[:-1]
    surface = pile & ~above
    unknown = pile & ~surface
    unk_p = np.pad(unknown, 1, constant_values=False)
    values = np.pad(np.where(pile, cells.psi, 0.0), 1, constant_values=0.0)
    return surface, unknown, unk_p, values


def _solve_one(rep, cells, fb, eos, opts, unknown, unk_p, values, logT_u) -> Solve2DResult:
    K = eos.K
    logTref = np.log(eos.T_ref)
    try:
        Fc, Gc, _ = representation_curves(rep, cells, fb, K, logTref, smoothing=opts.smoothing,
                                          min_bin_cells=opts.min_bin_cells)
    except DrumflowError as exc:
        return Solve2DResult(representation=rep, converged=0.0, reason=f"representation not built: {exc}",
                             iterations=0.0)

    def source(u):
        S = -K * Fc(u, 1) * logT_u + Gc(u, 0)
        dS = -K * Fc(u, 2) * logT_u + Gc(u, 1)
        return S, dS

    h = cells.h
    L, b, _ = laplacian_system(unk_p, values, h)
    um = values[unk_p]
    Lu = L @ um + b
    S0, _ = source(um)
    meas_rel = float(np.sqrt(np.mean((Lu - S0) ** 2)) / max(np.sqrt(np.mean(Lu**2)), np.sqrt(np.mean(S0**2)), 1e-300))
    sol = solve_psi_ptc(values, unk_p, h, source, tol=opts.tol, max_iter=opts.max_iter)
    full = sol.psi[1:-1, 1:-1]
    pile = cells.pile
    psi_pred = np.where(pile, full, np.nan)
    T_pred = np.where(pile, Fc(np.where(pile, full, 0.0), 0), np.nan)
    T_meas_model = np.where(pile, Fc(np.where(pile, cells.psi, 0.0), 0), np.nan)
    vxp = _vx_of(cells, full)
    fl, st = unknown & (cells.phase == 1), unknown & (cells.phase == 0)
    return Solve2DResult(
        representation=rep, converged=float(sol.converged), reason=sol.reason, iterations=float(sol.iterations),
        residual_rms=sol.residual_rms, residual_rel=sol.residual_rel, meas_residual_rel=meas_rel,
        psi_rel_L2=_rel(psi_pred, cells.psi, unknown), psi_rel_L2_flowing=_rel(psi_pred, cells.psi, fl),
        psi_rel_L2_static=_rel(psi_pred, cells.psi, st), T_rel_L2=_rel(T_pred, cells.T, unknown),
        T_rel_L2_flowing=_rel(T_pred, cells.T, fl), T_rel_L2_static=_rel(T_pred, cells.T, st),
        T_meas_rel_L2_flowing=_rel(T_meas_model, cells.T, fl), T_meas_rel_L2_static=_rel(T_meas_model, cells.T, st),
        vx_rel_L2=_rel(np.where(unknown, vxp, np.nan), cells.vx, unknown), psi=psi_pred, T=T_pred,
        F_curve=Fc(fb.stats.centre, 0), G_curve=Gc(fb.stats.centre, 0),
    )


def _vx_of(cells, P):
    """v_x = dz psi by central differences along z (psi = 0 beyond the pile)."""
    P = np.where(cells.pile, P, 0.0)
    Pp = np.pad(P, ((1, 1), (0, 0)))
    dz_sign = 1.0 if cells.up_axis == 1 else -1.0
    return dz_sign * (Pp[2:] - Pp[:-2]) / (2 * cells.h)


def check_2d_step(cells, fb: FBins, eos: EOSResult, opts) -> tuple[Check2DResult, str, str]:
    """Solve the 2D problem with each representation of ``opts.representations``.

    Returns (result, status, reason): status "ok" when the first (reported) representation
    converged, "partial" when only another one did, "failed" when none did.
    """
    surface, unknown, unk_p, values = problem_2d(cells)
    if not unknown.any():
        raise DrumflowError("2D problem: no pile cell below the top cell of its column; nothing to solve for")
    logT_u = np.pad(np.where(cells.pile, np.log(eos.T_ref), 0.0), 1)[unk_p]
    solves = tuple(_solve_one(rep, cells, fb, eos, opts, unknown, unk_p, values, logT_u)
                   for rep in opts.representations)
    ch = solves[0]
    conv = bool(ch.converged == 1)
    shape = cells.pile.shape
    nan = np.full(shape, np.nan)
    psi_pred = ch.psi if (conv and ch.psi is not None) else nan
    if conv:
        vx_pred = np.where(unknown, _vx_of(cells, np.nan_to_num(ch.psi)), np.nan)
        m_vx = unknown & np.isfinite(cells.vx)
        errs = dict(psi_L2=float(np.sqrt(np.mean((psi_pred - cells.psi)[unknown] ** 2))), psi_rel_L2=ch.psi_rel_L2,
                    vx_L2=float(np.sqrt(np.mean((vx_pred - cells.vx)[m_vx] ** 2))) if m_vx.any() else np.nan,
                    vx_rel_L2=ch.vx_rel_L2)
    else:
        vx_pred = nan
        errs = dict(psi_L2=np.nan, psi_rel_L2=np.nan, vx_L2=np.nan, vx_rel_L2=np.nan)
    res = Check2DResult(
        chosen=ch.representation, representations=",".join(s.representation for s in solves), solves=solves,
        n_unknowns=float(unknown.sum()), converged=float(conv), iterations=ch.iterations, residual=ch.residual_rms,
        residual_rel=ch.residual_rel, meas_residual_rel=ch.meas_residual_rel, **errs, psi_pred=psi_pred,
        vx_pred=vx_pred, psi_last_iterate=None if conv else ch.psi,
    )
    others = [s for s in solves[1:] if s.converged == 1]
    if conv:
        return res, "ok", ""
    what = f"{ch.representation}: {ch.reason}"
    if others:
        return res, "partial", what + f" (converged with {', '.join(s.representation for s in others)})"
    return res, "failed", what
