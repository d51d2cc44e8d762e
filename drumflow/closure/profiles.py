"""The 1D forms of the closure (paper section 4.4), z < 0 measured from the free surface.

Flowing phase, F = a psi, G = b:    psi'' = -a K log(-z cos theta / K) + b.
The paper's eq. (integrgas),
    psi = (b - aK log(cos theta/K)) z^2/2 + (3/2) aK z - (aK/2) z^2 log(-z),
does NOT satisfy that ODE: since (z^2 log(-z))'' = 2 log(-z) + 3, its second
derivative is b - aK log(-z cos theta/K) - (3/2) aK.  The term (3/2) aK z must
read (3/2) aK z^2/2 (it is linear in z, so it drops out of psi'' as printed),
and the two constants of integration A z + B, omitted in the paper, are needed
to meet the data:
    psi = (b - aK log(cos theta/K) + 3aK/2) z^2/2 - (aK/2) z^2 log(-z) + A z + B.
:func:`psi_flowing_1d` is that corrected solution; A, B are fixed by psi and
psi' = v_x at the flowing/static interface.  :func:`psi_flowing_1d_as_printed`
keeps the printed formula for comparison.

Static phase, F = c psi^2, G = d psi:  psi'' = (d - 2cK log T_ref) psi,
psi = psi0 exp(h), h'^2 + h'' = d - 2cK log T_ref (eq. integrstat).  Integrated
numerically as the equivalent linear ODE for psi (h = log(psi/psi0)), either as
an initial-value problem from the interface (psi, psi' given, the paper's
reading) or as a two-point problem (psi at the interface, psi = 0 on the wall).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import solve_banded

__all__ = [
    "psi_flowing_1d",
    "psi_flowing_1d_as_printed",
    "flowing_constants",
    "psi_static_1d_ivp",
    "psi_static_1d_bvp",
]


def _particular(z, a, b, K, cos_t):
    """Particular solution (A = B = 0) of psi'' = -aK log(-z cos/K) + b, and its derivative."""
    z = np.asarray(z, float)
    C = b - a * K * np.log(cos_t / K) + 1.5 * a * K
    L = np.log(-z)
    p = C * z**2 / 2 - 0.5 * a * K * z**2 * L
    dp = C * z - a * K * z * L - 0.5 * a * K * z
    return p, dp


def flowing_constants(z_i, psi_i, dpsi_i, a, b, K, theta_deg):
    """Constants A, B of the corrected eq. (integrgas) with psi(z_i) = psi_i, psi'(z_i) = dpsi_i."""
    cos_t = np.cos(np.deg2rad(theta_deg))
    p, dp = _particular(z_i, a, b, K, cos_t)
    A = dpsi_i - dp
    B = psi_i - p - A * z_i
    return float(A), float(B)


def psi_flowing_1d(z, a, b, K, theta_deg, A=0.0, B=0.0):
    """Corrected eq. (integrgas): solution of psi'' = -aK log(-z cos theta/K) + b for z < 0 (d sqrt(g d))."""
    cos_t = np.cos(np.deg2rad(theta_deg))
    p, _ = _particular(z, a, b, K, cos_t)
    return p + A * np.asarray(z, float) + B


def psi_flowing_1d_as_printed(z, a, b, K, theta_deg):
    """Eq. (integrgas) exactly as printed in the paper (does not satisfy its ODE; kept for comparison)."""
    z = np.asarray(z, float)
    cos_t = np.cos(np.deg2rad(theta_deg))
    return (b - a * K * np.log(cos_t / K)) * z**2 / 2 + 1.5 * a * K * z - 0.5 * a * K * z**2 * np.log(-z)


def _kappa2(z, c, d, K, cos_t):
    return d - 2.0 * c * K * np.log(-np.asarray(z, float) * cos_t / K)


def psi_static_1d_ivp(z_eval, z_i, psi_i, dpsi_i, c, d, K, theta_deg, *, rtol=1e-10, atol=1e-14):
    """psi'' = (d - 2cK log T_ref) psi integrated from the interface z_i (psi_i, psi'(z_i) = dpsi_i)
    to the points z_eval (all < 0).  Returns psi at z_eval (NaN if the integration fails)."""
    cos_t = np.cos(np.deg2rad(theta_deg))
    z_eval = np.asarray(z_eval, float)
    out = np.full(z_eval.shape, np.nan)
    if z_eval.size == 0:
        return out

    def rhs(z, y):
        return [y[1], _kappa2(z, c, d, K, cos_t) * y[0]]

    for sel, span_end in ((z_eval < z_i, z_eval.min()), (z_eval >= z_i, z_eval.max())):
        if not sel.any() or span_end == z_i:
            out[sel & (z_eval == z_i)] = psi_i
            continue
        zs = z_eval[sel]
        order = np.argsort(zs)[::-1] if span_end < z_i else np.argsort(zs)
        sol = solve_ivp(rhs, (z_i, span_end), [psi_i, dpsi_i], method="DOP853", t_eval=zs[order],
                        rtol=rtol, atol=atol)
        if sol.success:
            vals = np.empty(zs.size)
            vals[order] = sol.y[0]
            out[sel] = vals
    return out


def psi_static_1d_bvp(z_eval, z_i, psi_i, z_wall, c, d, K, theta_deg, *, n=4000):
    """psi'' = (d - 2cK log T_ref) psi on [z_wall, z_i] with psi(z_i) = psi_i, psi(z_wall) = 0.

    Second-order finite differences on n intervals (tridiagonal solve), linear
    interpolation to z_eval.  Returns (psi at z_eval, psi'(z_i) of the solution).
    """
    cos_t = np.cos(np.deg2rad(theta_deg))
    zz = np.linspace(z_wall, z_i, n + 1)
    hh = zz[1] - zz[0]
    k2 = _kappa2(zz[1:-1], c, d, K, cos_t)
    m = n - 1
    ab = np.zeros((3, m))
    ab[0, 1:] = 1.0
    ab[1, :] = -2.0 - hh**2 * k2
    ab[2, :-1] = 1.0
    rhs = np.zeros(m)
    rhs[-1] -= psi_i
    inner = solve_banded((1, 1), ab, rhs)
    psi = np.concatenate([[0.0], inner, [psi_i]])
    # one-sided second-order derivative at the interface, corrected with psi'' = k2 psi
    dpsi_i = (psi[-1] - psi[-2]) / hh + 0.5 * hh * _kappa2(z_i, c, d, K, cos_t) * psi_i
    return np.interp(np.asarray(z_eval, float), zz, psi, left=np.nan, right=np.nan), float(dpsi_i)
