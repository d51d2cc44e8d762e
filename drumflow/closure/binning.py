"""Logarithmic psi bins, count-weighted bin statistics and the smooth fit of F and G.

F'(psi) comes from a cubic smoothing spline of the bin means against psi
(scipy's ``make_smoothing_spline``: penalised least squares, penalty on
int F''(psi)^2 dpsi chosen by generalised cross-validation, weights = number of
inverse variances of the bin means, each within-bin variance shrunk towards the
median of its neighbours'), differentiated analytically.
Outside the range of bin means the curve is continued linearly in psi with the
end value and slope (C1), so F', F'' and G, G' are defined for every psi that
the 2D Newton solver may visit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import make_smoothing_spline

from drumflow.types import DrumflowError

__all__ = ["BinStats", "log_edges", "bin_stats", "interp_bins", "weighted_r2", "PsiSpline", "gcv_lambda"]


@dataclass(frozen=True)
class BinStats:
    """Count-weighted statistics of values in coordinate bins.

    edges   : bin edges (len n + 1)
    centre  : geometric bin centres sqrt(e_k e_{k+1})
    coord_mean : count-weighted mean coordinate of the cells in each bin (NaN if empty)
    mean, std  : count-weighted mean and standard deviation of the values (NaN if empty)
    weight  : sum of weights (samples) per bin
    n_cells : number of cells per bin
    """

    edges: np.ndarray
    centre: np.ndarray
    coord_mean: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    weight: np.ndarray
    n_cells: np.ndarray

    @property
    def filled(self) -> np.ndarray:
        return self.n_cells > 0

    def precision(self, prior_dof: float = 5.0, window: int = 2) -> np.ndarray:
        """Weights of the bin means for the smooth fit: n_cells / v (inverse variance of the mean).

        v is the within-bin variance shrunk towards the local median m_k of the variances of
        the filled bins within +-window filled bins, v = ((n - 1) s^2 + k m_k) / (n - 1 + k),
        k = prior_dof: a bin of two or three nearly equal cells (s^2 ~ 0) cannot claim a large
        weight among noisy neighbours. Variances are floored at (1e-6 max|bin mean|)^2 so
        rounding noise never sets a weight. 0 for empty bins.
        """
        f = np.flatnonzero(self.filled)
        out = np.zeros(self.n_cells.shape)
        if f.size == 0:
            return out
        # variances below (1e-6 max|mean|)^2 are rounding noise (e.g. cells of identical values)
        floor = max((1e-6 * float(np.max(np.abs(self.mean[f])))) ** 2, 1e-300)
        vf = np.maximum(np.nan_to_num(self.std[f] ** 2), floor)
        nf = self.n_cells[f]
        m = np.empty(f.size)
        for i in range(f.size):
            sl = slice(max(i - window, 0), i + window + 1)
            ref = vf[sl][nf[sl] >= 2]
            m[i] = np.median(ref) if ref.size else np.max(vf)
        n1 = np.maximum(nf - 1, 0)
        shrunk = (n1 * vf + prior_dof * m) / (n1 + prior_dof)
        out[f] = nf / shrunk
        return out


def weighted_quantile(v, w, q):
    o = np.argsort(v)
    cw = np.cumsum(w[o])
    return float(v[o][np.searchsorted(cw, q * cw[-1])])


def log_edges(coord, weights, n_bins: int, coord_range=None, lo_quantile: float = 0.005, name: str = "psi"):
    """n_bins logarithmically spaced edges over coord > 0.

    coord_range : (lo, hi) or None; None takes lo = the count-weighted
    ``lo_quantile`` of the positive values (so a few near-zero noisy cells do
    not stretch the bins over many empty decades) and hi = the largest value.
    """
    coord = np.asarray(coord, float)
    weights = np.asarray(weights, float)
    pos = np.isfinite(coord) & (coord > 0) & (weights > 0)
    if not pos.any():
        raise DrumflowError(f"{name}: no positive values in the pile; log-spaced bins need {name} > 0")
    if n_bins < 5:
        raise DrumflowError(f"n_bins: {n_bins} is too few; need at least 5 bins")
    if coord_range is None:
        lo = weighted_quantile(coord[pos], weights[pos], lo_quantile) if lo_quantile > 0 else coord[pos].min()
        hi = coord[pos].max()
    else:
        lo, hi = map(float, coord_range)
    if not (0 < lo < hi):
        raise DrumflowError(f"{name}: bin range ({lo:g}, {hi:g}) is empty or not positive")
    return np.geomspace(lo, hi * (1 + 1e-12), n_bins + 1)


def bin_stats(coord, values, weights, edges) -> BinStats:
    """Count-weighted mean, std and tallies of ``values`` in the bins of ``coord``.

    Cells outside [edges[0], edges[-1]) or with non-finite value/coordinate are left out.
    """
    coord = np.asarray(coord, float).ravel()
    values = np.asarray(values, float).ravel()
    weights = np.asarray(weights, float).ravel()
    nb = len(edges) - 1
    ok = np.isfinite(coord) & np.isfinite(values) & (weights > 0) & (coord >= edges[0]) & (coord < edges[-1])
    # sum in a canonical order (by coordinate, then value, weight) so that the bin statistics do
    # not depend on how the grid is laid out, down to the last bit
    o = np.lexsort((weights[ok], values[ok], coord[ok]))
    coord, values, weights = coord[ok][o], values[ok][o], weights[ok][o]
    ok = np.ones(coord.size, bool)
    k = np.searchsorted(edges, coord[ok], side="right") - 1
    w = weights[ok]
    sw = np.bincount(k, w, nb)
    n = np.bincount(k, None, nb).astype(int)
    with np.errstate(invalid="ignore", divide="ignore"):
        m = np.bincount(k, w * values[ok], nb) / sw
        cm = np.exp(np.bincount(k, w * np.log(coord[ok]), nb) / sw)
        var = np.bincount(k, w * (values[ok] - m[k]) ** 2, nb) / sw
    empty = n == 0
    m[empty] = cm[empty] = var[empty] = np.nan
    return BinStats(
        edges=np.asarray(edges, float),
        centre=np.sqrt(edges[:-1] * edges[1:]),
        coord_mean=cm,
        mean=m,
        std=np.sqrt(var),
        weight=sw,
        n_cells=n,
    )


def interp_bins(stats: BinStats, coord):
    """Bin means interpolated linearly in log(coord) at each coord.

    Between the first and last bin means: linear interpolation; cells of the end
    bins lying beyond their bin's mean: linear extrapolation from the two end bins.
    Coordinates outside the binned range [edges[0], edges[-1]) give NaN.
    """
    coord = np.asarray(coord, float)
    f = stats.filled
    out = np.full(coord.shape, np.nan)
    inside = np.isfinite(coord) & (coord >= stats.edges[0]) & (coord < stats.edges[-1])
    u = np.log(coord[inside])
    uk = np.log(stats.coord_mean[f])
    yk = stats.mean[f]
    v = np.interp(u, uk, yk)
    if uk.size >= 2:
        lo = u < uk[0]
        hi = u > uk[-1]
        v[lo] = yk[0] + (u[lo] - uk[0]) * (yk[1] - yk[0]) / (uk[1] - uk[0])
        v[hi] = yk[-1] + (u[hi] - uk[-1]) * (yk[-1] - yk[-2]) / (uk[-1] - uk[-2])
    out[inside] = v
    return out


def weighted_r2(values, model, weights) -> float:
    """R2 = 1 - sum w (y - model)^2 / sum w (y - <y>_w)^2 over finite entries (NaN if < 2)."""
    y = np.asarray(values, float).ravel()
    f = np.asarray(model, float).ravel()
    w = np.asarray(weights, float).ravel()
    ok = np.isfinite(y) & np.isfinite(f) & (w > 0)
    if ok.sum() < 2:
        return float("nan")
    y, f, w = y[ok], f[ok], w[ok]
    ybar = np.sum(w * y) / np.sum(w)
    den = np.sum(w * (y - ybar) ** 2)
    if den <= 0:
        return float("nan")
    return float(1.0 - np.sum(w * (y - f) ** 2) / den)


def gcv_lambda(x, y, w=None, per_decade: int = 4, decades=(-12, 2), gamma: float = 1.4) -> float:
    """Penalty of the cubic smoothing spline minimising the weighted, modified GCV score
    V = n sum w (y - yhat)^2 / (n - gamma tr H)^2, searched on a fixed log grid of
    lam = span(x)^3 * 10^k (k from decades[0] to decades[1], per_decade steps).
    gamma = 1.4 (instead of 1) is the usual guard against GCV's undersmoothing of few,
    noisy points (Kim & Gu 2004); an undersmoothed F makes F'' noisy and the 2D problem
    ill-posed.

    A fixed grid makes the choice deterministic: rounding-level changes of the
    data (e.g. another summation order) cannot move it, unlike a continuous
    optimiser on a flat GCV curve.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    n = x.size
    w = np.ones(n) if w is None else np.asarray(w, float)
    span = x[-1] - x[0]
    ks = np.arange(decades[0] * per_decade, decades[1] * per_decade + 1) / per_decade
    eye = np.eye(n)
    best, best_lam = np.inf, None
    for k in ks:
        lam = span**3 * 10.0**k
        H = make_smoothing_spline(x, eye, w=w, lam=lam)(x)  # column j: fit of the unit vector e_j
        yhat = H @ y
        tr = gamma * np.trace(H)
        if n - tr <= 1e-9 * n:
            continue
        V = n * np.sum(w * (y - yhat) ** 2) / (n - tr) ** 2
        if V < best * (1 - 1e-9):
            best, best_lam = V, lam
    return float(best_lam if best_lam is not None else span**3 * 10.0 ** decades[0])


class PsiSpline:
    """Smooth curve y(psi) through bin means: cubic smoothing spline in psi.

    psi, y : bin abscissae (> 0) and values; w : weights (e.g. cells per bin)
    lam    : smoothing penalty on int y''(psi)^2 dpsi, None = chosen by generalised
             cross-validation over a fixed grid of penalties (:func:`gcv_lambda`)
    parity : None, or "even" / "odd": fit the points together with their mirror images about
             psi = 0 (y(-psi) = y(psi) or -y(psi)), so the curve has y'(0) = 0 (even) or
             y(0) = 0 (odd) and covers psi <= 0 too
    Call ``curve(psi, nu)`` for the value (nu=0), dy/dpsi (nu=1) or d2y/dpsi2 (nu=2).
    Beyond the data range the curve continues linearly in psi (value and slope of
    the end point), so nu=2 is 0 there.

    The spline lives in psi, not log psi: the curvature penalty in psi makes
    wiggles on the tiny psi intervals of the lowest log bins expensive, so the
    noise of the near-zero bins is not amplified into F' (a spline in log psi
    gives F' = F_u / psi, which multiplies that noise by 1/psi).
    """

    def __init__(self, psi, y, w=None, lam=None, name: str = "F", parity: str | None = None):
        psi = np.asarray(psi, float)
        y = np.asarray(y, float)
        ok = np.isfinite(psi) & np.isfinite(y) & (psi > 0)
        if w is not None:
            w = np.asarray(w, float)
            ok &= np.isfinite(w) & (w > 0)
        if ok.sum() < 5:
            raise DrumflowError(
                f"{name}: only {int(ok.sum())} usable psi bins (non-empty, enough cells); "
                f"the smooth fit of {name}(psi) needs at least 5"
            )
        o = np.argsort(psi[ok])
        p = psi[ok][o]
        ww = None if w is None else w[ok][o] / np.mean(w[ok])
        yy = y[ok][o]
        if parity is not None:  # mirror the points about psi = 0: an even or odd curve
            if parity not in ("even", "odd"):
                raise DrumflowError(f"PsiSpline parity: {parity!r} is not 'even' or 'odd'")
            sign = 1.0 if parity == "even" else -1.0
            p, yy = np.r_[-p[::-1], p], np.r_[sign * yy[::-1], yy]
            ww = None if ww is None else np.r_[ww[::-1], ww]
        self.parity = parity
        if lam is None:
            lam = gcv_lambda(p, yy, ww)
        self.lam = float(lam)
        self.spline = make_smoothing_spline(p, yy, w=ww, lam=lam)
        self.d1 = self.spline.derivative(1)
        self.d2 = self.spline.derivative(2)
        self.p_lo, self.p_hi = float(p[0]), float(p[-1])
        self.y_lo, self.y_hi = float(self.spline(p[0])), float(self.spline(p[-1]))
        self.s_lo, self.s_hi = float(self.d1(p[0])), float(self.d1(p[-1]))

    def __call__(self, psi, nu: int = 0):
        psi = np.asarray(psi, float)
        out = np.full(psi.shape, np.nan)
        lo = psi < self.p_lo
        hi = psi > self.p_hi
        mid = ~lo & ~hi & np.isfinite(psi)
        p = psi[mid]
        if nu == 0:
            out[mid] = self.spline(p)
            out[lo] = self.y_lo + self.s_lo * (psi[lo] - self.p_lo)
            out[hi] = self.y_hi + self.s_hi * (psi[hi] - self.p_hi)
        elif nu == 1:
            out[mid] = self.d1(p)
            out[lo] = self.s_lo
            out[hi] = self.s_hi
        elif nu == 2:
            out[mid] = self.d2(p)
            out[lo] = 0.0
            out[hi] = 0.0
        else:
            raise ValueError("nu must be 0, 1 or 2")
        return out
