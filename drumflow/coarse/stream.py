"""Derived fields on the analysis grid: stream function and flowing/static phase."""

from __future__ import annotations

import numpy as np

__all__ = ["stream_function", "phase_map"]


def stream_function(vx, x, z, *, center, radius, return_filled=False):
    """psi(x, z) = integral of vx(x, u) du from the lower drum wall to z (psi = 0 on the wall).

    vx     : (nz, nx) cell means (sqrt(g d)), NaN where a cell has no sample
    x, z   : cell centres (d), uniform spacing h in z
    center : drum centre (d); radius : drum radius (d)
    Returns (nz, nx) psi (d sqrt(g d)) at the cell centres from the lowest to the
    highest sampled cell of each column, NaN elsewhere (and, with
    ``return_filled``, the number of empty cells integrated through).

    In each column vx(u) is the piecewise-linear profile through the sampled
    cell centres (empty cells in between are interpolated, linear extrapolation
    below the lowest), integrated exactly from the wall ``z_w = cz - sqrt(R^2 -
    (x - cx)^2)`` (``z_w = cz`` for a column centred beyond the drum).  Between
    centres this is the trapezoid rule, so ``(psi[j+1] - psi[j]) / h = (vx[j] +
    vx[j+1]) / 2``; cells below z_w (samples in a steep column) get psi < 0.
    """
    vx = np.asarray(vx, dtype=float)
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    nz, nx = vx.shape
    h = float(z[1] - z[0]) if nz > 1 else 1.0
    cx, cz = float(center[0]), float(center[1])
    psi = np.full((nz, nx), np.nan)
    filled = 0
    for i in range(nx):
        col = vx[:, i]
        fin = np.isfinite(col)
        if not fin.any():
            continue
        dx = x[i] - cx
        zw = cz - np.sqrt(max(radius * radius - dx * dx, 0.0))
        idx = np.flatnonzero(fin)
        jlo, jhi = int(idx[0]), int(idx[-1])
        zz = z[jlo:jhi + 1]
        v = col[jlo:jhi + 1].copy()
        gap = ~fin[jlo:jhi + 1]
        if gap.any():
            v[gap] = np.interp(zz[gap], zz[~gap], v[~gap])
            filled += int(gap.sum())
        F = np.zeros_like(v)  # integral from the lowest sampled centre
        F[1:] = np.cumsum(0.5 * h * (v[1:] + v[:-1]))
        if v.size == 1:
            Fw = (zw - zz[0]) * v[0]
        elif zw <= zz[0] or zw >= zz[-1]:
            k = 0 if zw <= zz[0] else v.size - 2
            slope = (v[k + 1] - v[k]) / h
            zref = zz[0] if k == 0 else zz[-1]
            vref = v[0] if k == 0 else v[-1]
            Fref = F[0] if k == 0 else F[-1]
            Fw = Fref + (zw - zref) * (vref + slope * 0.5 * (zw - zref))
        else:
            k = min(int((zw - zz[0]) // h), v.size - 2)
            t = (zw - zz[k]) / h
            vw = v[k] + t * (v[k + 1] - v[k])
            Fw = F[k] + (zw - zz[k]) * 0.5 * (v[k] + vw)
        psi[jlo:jhi + 1, i] = F - Fw
    return (psi, filled) if return_filled else psi


def phase_map(vx, count, threshold):
    """1 where vx > threshold (flowing), 0 where sampled and not (static), NaN where count == 0."""
    vx = np.asarray(vx, dtype=float)
    return np.where(np.asarray(count) > 0, (vx > threshold).astype(float), np.nan)
