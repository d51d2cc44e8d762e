"""The laws other flows than the drum are checked against (docs/method.md, "Geometries"): the silo's
discharge (2D Beverloo) and the inclined plane's Bagnold profile.  Plain arrays in, small frozen
results out; no I/O.

- Beverloo, in 2D: Q = C rho_2D sqrt(g) (D - k d)^(3/2), Q the mass discharge per unit thickness
  (kg/(m s)), rho_2D = nu_bulk rho the bulk density, D the outlet width, d the mean diameter
  (W. A. Beverloo, H. A. Leniger, J. van de Velde, Chem. Eng. Sci. 15, 260, 1961; the 2D form and
  data: C. Mankoc et al., Granular Matter 9, 407, 2007).  Fitted by least squares on Q^(2/3),
  which is linear in D: Q^(2/3) = (C rho_2D sqrt g)^(2/3) (D - k d).
- Bagnold: in steady uniform flow down a slope, v_x(z) = v_s - A (h - z)^(3/2) below the surface
  h, i.e. the shear rate grows as (h - z)^(1/2) (R. A. Bagnold, Proc. R. Soc. A 225, 49, 1954;
  GDR MiDi, Eur. Phys. J. E 14, 341, 2004).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DrumflowError

__all__ = ["BeverlooFit", "fit_beverloo", "discharge_rate", "BagnoldFit", "fit_bagnold"]


@dataclass(frozen=True)
class BeverlooFit:
    """C and k of the 2D Beverloo law with their 95 % intervals (dimensionless; k in bead diameters).

    outlet_d : (M,) the outlet widths D/d fitted; q : (M,) Q / (rho_2D sqrt(g) d^(3/2)), the
    discharge in those units; residual : the RMS relative misfit of Q."""

    C: float
    k: float
    C_interval: tuple[float, float]
    k_interval: tuple[float, float]
    outlet_d: np.ndarray
    q: np.ndarray
    residual: float


def fit_beverloo(outlet_d, q, q_error=None) -> BeverlooFit:
    """Fit q = C (D/d - k)^(3/2) to discharges q (in rho_2D sqrt(g) d^(3/2)) at outlets D/d.

    A weighted straight line through q^(2/3) against D/d (weights from q_error, the standard errors
    of q, when given); the intervals from the line's covariance (t quantile, M - 2 dof) carried to
    C = slope^(3/2) and k = -intercept/slope by the delta method.  At least 3 outlets."""
    D = np.asarray(outlet_d, dtype=float)
    q = np.asarray(q, dtype=float)
    if D.shape != q.shape or D.size < 3:
        raise DrumflowError(f"beverloo: need at least 3 outlets with a discharge each, got {D.size} and {q.size}")
    if not (np.all(np.isfinite(q)) and np.all(q > 0)):
        raise DrumflowError("beverloo: every discharge must be a positive finite number")
    y = q ** (2.0 / 3.0)
    if q_error is None:
        w = np.ones_like(y)
    else:
        sy = (2.0 / 3.0) * q ** (-1.0 / 3.0) * np.asarray(q_error, dtype=float)  # error of q^(2/3)
        w = 1.0 / np.maximum(sy, 1e-12 * y) ** 2
    A = np.column_stack([D, np.ones_like(D)])
    Aw = A * np.sqrt(w)[:, None]
    yw = y * np.sqrt(w)
    coef, *_ = np.linalg.lstsq(Aw, yw, rcond=None)
    slope, icpt = coef
    dof = D.size - 2
    res = yw - Aw @ coef
    s2 = float(res @ res) / dof if dof > 0 else 0.0
    cov = s2 * np.linalg.inv(Aw.T @ Aw)
    from scipy.stats import t as student

    tq = float(student.ppf(0.975, dof)) if dof > 0 else float("inf")
    C = slope**1.5
    k = -icpt / slope
    gC = np.array([1.5 * slope**0.5, 0.0])
    gk = np.array([icpt / slope**2, -1.0 / slope])
    sC = float(np.sqrt(gC @ cov @ gC))
    sk = float(np.sqrt(gk @ cov @ gk))
    pred = C * np.clip(D - k, 0.0, None) ** 1.5
    residual = float(np.sqrt(np.mean((pred / q - 1.0) ** 2)))
    return BeverlooFit(C=float(C), k=float(k), C_interval=(C - tq * sC, C + tq * sC),
                       k_interval=(k - tq * sk, k + tq * sk), outlet_d=D, q=q, residual=residual)


def discharge_rate(counts, dt_frame: float, blocks: int = 5) -> tuple[float, float, float]:
    """Beads per second from the cumulative counts at evenly spaced frames (dt_frame s apart):
    (rate over the whole record, its standard error from ``blocks`` equal blocks, the relative
    difference between the first and the second half: a steadiness check)."""
    c = np.asarray(counts, dtype=float)
    if c.size < 2 * blocks + 1:
        raise DrumflowError(f"discharge: need at least {2 * blocks + 1} frames, got {c.size}")
    span = (c.size - 1) * dt_frame
    rate = (c[-1] - c[0]) / span
    edges = np.linspace(0, c.size - 1, blocks + 1).round().astype(int)
    per = np.diff(c[edges]) / (np.diff(edges) * dt_frame)
    err = float(per.std(ddof=1) / np.sqrt(blocks))
    mid = (c.size - 1) // 2
    first = (c[mid] - c[0]) / (mid * dt_frame)
    second = (c[-1] - c[mid]) / ((c.size - 1 - mid) * dt_frame)
    return float(rate), err, float((second - first) / rate) if rate > 0 else float("nan")


@dataclass(frozen=True)
class BagnoldFit:
    """v_x(z) = v_s - A (h - z)^(3/2) fitted below the surface h (paper units: d, sqrt(g d)).

    exponent : the free-exponent fit of v_s - v_x against h - z (Bagnold: 3/2), with its 95 %
    interval; residual : RMS misfit of the 3/2 law over the fitted points (sqrt(g d))."""

    surface_speed: float
    amplitude: float
    exponent: float
    exponent_interval: tuple[float, float]
    residual: float


def fit_bagnold(z, vx, h, *, z_min=1.0) -> BagnoldFit:
    """Fit the Bagnold profile to a layer's v_x(z) (d, sqrt(g d)) below its surface h (d), from
    z_min above the base up to h - 1 (the base's slip layer and the saltating surface left out)."""
    z = np.asarray(z, dtype=float)
    vx = np.asarray(vx, dtype=float)
    sel = np.isfinite(vx) & (z >= z_min) & (z <= h - 1.0)
    if sel.sum() < 4:
        raise DrumflowError(f"bagnold: fewer than 4 levels with a velocity between z = {z_min} and h - 1 = {h - 1}")
    depth = h - z[sel]
    u = vx[sel]
    # 3/2 law: u = v_s - A depth^1.5, linear in (v_s, A)
    M = np.column_stack([np.ones_like(depth), -depth**1.5])
    (vs, A), *_ = np.linalg.lstsq(M, u, rcond=None)
    residual = float(np.sqrt(np.mean((M @ (vs, A) - u) ** 2)))
    # free exponent: log(v_s - u) = log A + n log depth, at v_s of the top level's speed + the fit
    gap = vs - u
    ok = gap > 0
    X = np.column_stack([np.ones(ok.sum()), np.log(depth[ok])])
    coef, *_ = np.linalg.lstsq(X, np.log(gap[ok]), rcond=None)
    r = np.log(gap[ok]) - X @ coef
    dof = max(int(ok.sum()) - 2, 1)
    cov = float(r @ r) / dof * np.linalg.inv(X.T @ X)
    from scipy.stats import t as student

    half = float(student.ppf(0.975, dof)) * float(np.sqrt(cov[1, 1]))
    n = float(coef[1])
    return BagnoldFit(surface_speed=float(vs), amplitude=float(A), exponent=n, exponent_interval=(n - half, n + half),
                      residual=residual)
