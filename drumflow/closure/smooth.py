"""Smooth representations of F(psi) and G(psi) that the 2D solver differentiates (docs/method.md).

Every representation is a callable ``curve(psi, nu)`` giving the value (nu = 0), d/dpsi (1) and
d2/dpsi2 (2) at any psi (also outside the bins, where the solver may wander):

* :class:`LogSpline` ("logspline"): a penalised cubic B-spline (P-spline, Eilers & Marx 1996) of
  the bin means against u = log psi, optionally constrained nondecreasing (its B-spline
  coefficients nondecreasing, which makes the curve nondecreasing), penalty by generalised
  cross-validation on a fixed grid.  Derivatives by the chain rule: y' = y_u / psi,
  y'' = (y_uu - y_u) / psi^2; the penalty on the second difference of the coefficients in u
  keeps y_u and y_uu smooth across the decades of the log bins.
* :class:`PhaseForms` ("forms"): the paper's per-phase forms, T = c0 + c psi^2, G = d psi in the
  static phase and T = a0 + a psi, G = b in the flowing phase, joined by the measured
  probability that a cell of stream function psi is flowing, p(psi) = (1 + tanh(log(psi/psi_j)/delta))/2
  (a logistic fit of the phase against log psi): y = (1 - p) y_static + p y_flowing.
* :class:`drumflow.closure.binning.PsiSpline` ("spline"): the cubic smoothing spline in psi
  that gives F' for G (kept for comparison).

Continuation outside the fitted range (LogSpline): the Taylor polynomial of degree 2 in psi at the
end point (value, slope and curvature continuous), so that the source of the 2D problem and its
derivative are continuous at any psi the solver visits.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline
from scipy.optimize import lsq_linear, minimize

from drumflow.types import DrumflowError

__all__ = ["LogSpline", "PhaseForms", "Continued", "logistic_phase_fit"]


def _design(u, t, k=3):
    return BSpline.design_matrix(np.clip(u, t[k], t[-k - 1]), t, k).toarray()


class LogSpline:
    """Penalised cubic B-spline of bin means y against u = log psi (see the module docstring).

    psi, y     : bin abscissae (> 0) and values; w : weights (inverse variances), 0 = left out
    space      : "log" fits s(u) = log y (weights y^2 w, the delta method), y = exp(s), for a
                 positive curve (F: a temperature), so that the penalty acts on the curvature of
                 log y against log psi (power laws such as c psi^2 and a psi cost nothing) and
                 relative noise is treated alike over the decades; bins whose mean is not
                 significantly positive (y < 2 / sqrt(w)) are left out.  "linear" fits s(u) = y.
                 "auto": "log" when every weighted bin is significantly positive, else "linear".
    monotone   : constrain the curve nondecreasing in psi (B-spline coefficients nondecreasing)
    lam        : penalty on the squared second differences of the coefficients, in units of
                 tr(B^T W B) / tr(D^T D) (weights scaled by their median); None = generalised
                 cross-validation (modified, gamma = 1.4) over 10^-8 .. 10^4
    n_segments : knot intervals over the fitted range (default: one per two points, 4 .. 20)
    """

    def __init__(self, psi, y, w=None, *, space: str = "log", monotone: bool = False,
                 lam: float | None = None, n_segments: int | None = None, name: str = "F"):
        psi = np.asarray(psi, float)
        y = np.asarray(y, float)
        w = np.ones_like(y) if w is None else np.asarray(w, float)
        if space not in ("log", "linear", "auto"):
            raise DrumflowError(f"LogSpline space: {space!r} is not 'log', 'linear' or 'auto'")
        ok = np.isfinite(psi) & (psi > 0) & np.isfinite(y) & np.isfinite(w) & (w > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            positive = ok & (y * np.sqrt(w) > 2.0)
        if space == "auto":
            space = "log" if positive.sum() == ok.sum() else "linear"
        if space == "log":
            ok = positive
        if ok.sum() < 5:
            raise DrumflowError(f"{name}: only {int(ok.sum())} usable psi bins (non-empty, enough cells"
                                f"{', significantly > 0' if space == 'log' else ''}); the smooth fit of "
                                f"{name}(psi) needs at least 5")
        o = np.argsort(psi[ok])
        p, yy, ww = psi[ok][o], y[ok][o], w[ok][o]
        if space == "log":
            ww = ww * yy**2
            yy = np.log(yy)
        ww = ww / np.median(ww)
        u = np.log(p)
        self.monotone, self.name, self.space = bool(monotone), name, space
        nseg = n_segments or int(np.clip(u.size // 2, 4, 20))
        k = 3
        inner = np.linspace(u[0], u[-1], nseg + 1)
        t = np.r_[[u[0]] * k, inner, [u[-1]] * k]
        B = _design(u, t, k)
        m = B.shape[1]
        D = np.diff(np.eye(m), 2, axis=0)
        self.shift = float(np.mean(yy)) if space == "log" else 0.0
        self.scale = float(np.max(np.abs(yy - self.shift))) or 1.0
        ys = (yy - self.shift) / self.scale
        sw = np.sqrt(ww)
        self.lam_unit = float(np.trace((B.T * ww) @ B) / np.trace(D.T @ D))
        if lam is None:
            lam = self._gcv(B, D, ys, ww, self.lam_unit) / self.lam_unit
        self.lam = float(lam)
        A = np.vstack([B * sw[:, None], np.sqrt(self.lam * self.lam_unit) * D])
        rhs = np.r_[ys * sw, np.zeros(D.shape[0])]
        if self.monotone:
            # beta = C gamma, gamma_0 free, gamma_j >= 0: nondecreasing coefficients (log is monotone)
            C = np.tril(np.ones((m, m)))
            lb = np.r_[-np.inf, np.zeros(m - 1)]
            sol = lsq_linear(A @ C, rhs, bounds=(lb, np.full(m, np.inf)), method="bvls", tol=1e-12)
            beta = C @ sol.x
        else:
            beta = np.linalg.lstsq(A, rhs, rcond=None)[0]
        self.spline = BSpline(t, beta * self.scale + self.shift, k, extrapolate=False)
        self.d1 = self.spline.derivative(1)
        self.d2 = self.spline.derivative(2)
        self.p_lo, self.p_hi = float(p[0]), float(p[-1])
        self.n_points = int(u.size)
        self.n_segments = nseg
        (self.y_lo,), (self.s_lo,), (self.c_lo,) = self._inside(np.array([self.p_lo]))
        (self.y_hi,), (self.s_hi,), (self.c_hi,) = self._inside(np.array([self.p_hi]))

    @staticmethod
    def _gcv(B, D, y, w, unit, gamma=1.4):
        n = y.size
        BtW = B.T * w
        N = BtW @ B
        P = D.T @ D
        best, best_lam = np.inf, unit
        for lk in np.arange(-8.0, 4.01, 0.25):
            lam = unit * 10.0**lk
            try:
                Minv = np.linalg.inv(N + lam * P)
            except np.linalg.LinAlgError:
                continue
            H = B @ Minv @ BtW
            r = y - H @ y
            tr = gamma * np.trace(H)
            if n - tr <= 1e-9 * n:
                continue
            V = n * np.sum(w * r * r) / (n - tr) ** 2
            if V < best * (1 - 1e-9):
                best, best_lam = V, lam
        return best_lam

    def _inside(self, p):
        """y, dy/dpsi, d2y/dpsi2 at p inside [p_lo, p_hi] (chain rule from u = log psi)."""
        u = np.log(p)
        s, s1, s2 = self.spline(u), self.d1(u), self.d2(u)
        if self.space == "log":
            y = np.exp(s)
            return y, y * s1 / p, y * (s2 + s1**2 - s1) / p**2
        return s, s1 / p, (s2 - s1) / p**2

    def __call__(self, psi, nu: int = 0):
        if nu not in (0, 1, 2):
            raise ValueError("nu must be 0, 1 or 2")
        psi = np.asarray(psi, float)
        out = np.full(psi.shape, np.nan)
        lo = psi < self.p_lo
        hi = psi > self.p_hi
        mid = ~lo & ~hi & np.isfinite(psi)
        out[mid] = self._inside(psi[mid])[nu]
        # beyond the ends: the Taylor polynomial of degree 2 at the end point (C2, so that the
        # Jacobian of the 2D problem is continuous there)
        for sel, p0, y0, s0, c0 in ((hi, self.p_hi, self.y_hi, self.s_hi, self.c_hi),
                                    (lo, self.p_lo, self.y_lo, self.s_lo, self.c_lo)):
            q = psi[sel] - p0
            out[sel] = (y0 + s0 * q + 0.5 * c0 * q**2, s0 + c0 * q, c0 + 0 * q)[nu]
        return out


def logistic_phase_fit(psi, flowing, weights):
    """Weighted logistic fit p(psi) = (1 + tanh(log(psi/psi_j)/delta))/2 of the phase (1 flowing,
    0 static) against log psi over cells with psi > 0.  Returns (psi_j, delta)."""
    psi = np.asarray(psi, float)
    y = np.asarray(flowing, float)
    w = np.asarray(weights, float)
    ok = np.isfinite(psi) & (psi > 0) & np.isfinite(y) & (w > 0)
    u, y, w = np.log(psi[ok]), y[ok], w[ok] / np.sum(w[ok])
    if not (np.any(y == 1) and np.any(y == 0)):
        raise DrumflowError("phase: the cells are all flowing or all static; the join of the 1D forms needs both")
    u0 = 0.5 * (np.average(u[y == 1], weights=w[y == 1]) + np.average(u[y == 0], weights=w[y == 0]))

    def nll(th):
        s = (u - th[0]) / np.exp(th[1])
        # log p = -log(1 + exp(-2 s)), log(1 - p) = -log(1 + exp(2 s))
        return float(np.sum(w * (y * np.logaddexp(0, -2 * s) + (1 - y) * np.logaddexp(0, 2 * s))))

    best = min((minimize(nll, [u0, np.log(d0)], method="Nelder-Mead",
                         options={"xatol": 1e-8, "fatol": 1e-12, "maxiter": 4000}) for d0 in (0.2, 1.0)),
               key=lambda r: r.fun)
    delta = float(np.clip(np.exp(best.x[1]), 0.05, 5.0))
    return float(np.exp(best.x[0])), delta


class PhaseForms:
    """y = (1 - p) y_s + p y_f with p(psi) = (1 + tanh(log(psi/psi_j)/delta))/2 (module docstring).

    static, flowing : polynomial coefficients in psi, lowest order first (F: (c0, 0, c) and
                      (a0, a); G: (0, d) and (b,))
    psi_j, delta    : the join (from :func:`logistic_phase_fit`)
    """

    def __init__(self, static, flowing, psi_j: float, delta: float, name: str = "F"):
        self.static = np.polynomial.Polynomial(np.asarray(static, float))
        self.flowing = np.polynomial.Polynomial(np.asarray(flowing, float))
        if not (np.all(np.isfinite(self.static.coef)) and np.all(np.isfinite(self.flowing.coef))):
            raise DrumflowError(f"{name}: the per-phase forms have non-finite constants (too few cells in a phase)")
        if not (psi_j > 0 and delta > 0):
            raise DrumflowError(f"{name}: join psi_j = {psi_j:g}, delta = {delta:g} must be > 0")
        self.psi_j, self.delta, self.name = float(psi_j), float(delta), name

    def _p(self, psi):
        """p, dp/dpsi, d2p/dpsi2; p -> 0 for psi <= 0 (static), smoothly."""
        # below psi_j 1e-8 the tanh has saturated (p = 0, sech^2 = 0 exactly): the floor only
        # keeps 1/psi finite there
        a = np.maximum(np.abs(psi), 1e-8 * self.psi_j)
        s = np.log(a / self.psi_j) / self.delta
        th = np.tanh(s)
        p = 0.5 * (1 + th)
        sech2 = 1 - th**2
        dp_ds = 0.5 * sech2
        d2p_ds2 = -sech2 * th
        ds = 1.0 / (self.delta * a)
        dp = dp_ds * ds
        d2p = d2p_ds2 * ds**2 - dp_ds / (self.delta * a**2)
        # psi <= 0 (the wall side): p and its derivatives are ~0 there (psi_j >> |psi|)
        return p, np.sign(psi) * dp, d2p

    def __call__(self, psi, nu: int = 0):
        psi = np.asarray(psi, float)
        p, dp, d2p = self._p(psi)
        ys, yf = self.static(psi), self.flowing(psi)
        if nu == 0:
            return (1 - p) * ys + p * yf
        d1s, d1f = self.static.deriv(1)(psi), self.flowing.deriv(1)(psi)
        if nu == 1:
            return (1 - p) * d1s + p * d1f + dp * (yf - ys)
        if nu == 2:
            d2s, d2f = self.static.deriv(2)(psi), self.flowing.deriv(2)(psi)
            return (1 - p) * d2s + p * d2f + 2 * dp * (d1f - d1s) + d2p * (yf - ys)
        raise ValueError("nu must be 0, 1 or 2")



class Continued:
    """A fitted curve inside its range [p_lo, p_hi], continued beyond with the Taylor polynomial
    of degree ``order`` at the end point: 1 (linear: for F) or 0 (constant: for G).

    Why: inside the bins G and F' are tied (G = q + K F' log T_ref binned), so that G' follows
    K F'' <log T_ref>; beyond the data a linear F (F'' = 0) with a constant G keeps that tie, and
    the source's psi-derivative -K F'' log T_ref + G' is zero there: the Laplacian alone governs
    the cells outside the bins (at the wall, psi below the lowest bin, often negative from noise).
    A G continued with its end slope instead can make the problem run away there.
    """

    def __init__(self, curve, order: int):
        if order not in (0, 1):
            raise DrumflowError(f"Continued order: {order!r} is not 0 or 1")
        self.curve, self.order = curve, order
        self.p_lo, self.p_hi = float(curve.p_lo), float(curve.p_hi)
        ends = np.array([self.p_lo, self.p_hi])
        self.y, self.s = curve(ends, 0), curve(ends, 1)
        self.psi_j = getattr(curve, "psi_j", None)

    def __call__(self, psi, nu: int = 0):
        if nu not in (0, 1, 2):
            raise ValueError("nu must be 0, 1 or 2")
        psi = np.asarray(psi, float)
        out = np.asarray(self.curve(np.clip(psi, self.p_lo, self.p_hi), nu), float).copy()
        for k, sel in enumerate((psi < self.p_lo, psi > self.p_hi)):
            q = psi[sel] - (self.p_lo, self.p_hi)[k]
            slope = self.s[k] if self.order == 1 else 0.0
            out[sel] = (self.y[k] + slope * q, slope + 0 * q, 0 * q)[nu]
        return out
