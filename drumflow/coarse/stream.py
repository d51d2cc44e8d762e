"""Derived fields on the analysis grid: stream function (drum, silo, incline) and flowing/static phase."""

from __future__ import annotations

import numpy as np

__all__ = ["stream_function", "silo_stream_function", "incline_stream_function", "phase_map"]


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
        dx = x[i] - cx
        zw = cz - np.sqrt(max(radius * radius - dx * dx, 0.0))
        filled += _line_integral(vx[:, i], z, h, zw, psi[:, i])
    return (psi, filled) if return_filled else psi


def silo_stream_function(vz, x, z, *, x_wall, return_filled=False):
    """psi(x, z) = -integral of vz(u, z) du from the left wall x_wall to x (psi = 0 on that wall).

    vz     : (nz, nx) cell means (sqrt(g d)), NaN where a cell has no sample
    x, z   : cell centres (d), uniform spacing in x; x_wall : the left wall (d)
    The sign keeps the drum's relations vx = dz psi, vz = -dx psi (docs/formats.md), so a steady
    flow has psi at the right wall = the discharge per unit thickness through the row (d sqrt(g d),
    > 0 for a downward flow).  Each row as a column of :func:`stream_function` (piecewise-linear
    profile through the sampled centres, empty cells interpolated, exact integral from the wall).
    Returns (nz, nx) psi, NaN outside each row's sampled range (and the filled count).
    """
    vz = np.asarray(vz, dtype=float)
    x = np.asarray(x, dtype=float)
    nz, nx = vz.shape
    h = float(x[1] - x[0]) if nx > 1 else 1.0
    psi = np.full((nz, nx), np.nan)
    filled = 0
    for j in range(nz):
        filled += _line_integral(vz[j, :], x, h, float(x_wall), psi[j, :])
    psi = -psi
    return (psi, filled) if return_filled else psi


def incline_stream_function(vx, x, z, *, z_base=0.0, return_filled=False):
    """psi(x, z) = integral of vx(x, u) du from the base z_base to z (psi = 0 on the base line).

    vx : (nz, nx) cell means (sqrt(g d)), NaN where empty; x, z : cell centres (d), uniform in z;
    z_base : the base line (d). Each column as in :func:`stream_function`, from z_base.
    Returns (nz, nx) psi (d sqrt(g d)), NaN outside each column's sampled range (and the filled count).
    """
    vx = np.asarray(vx, dtype=float)
    z = np.asarray(z, dtype=float)
    nz, nx = vx.shape
    h = float(z[1] - z[0]) if nz > 1 else 1.0
    psi = np.full((nz, nx), np.nan)
    filled = 0
    for i in range(nx):
        filled += _line_integral(vx[:, i], z, h, float(z_base), psi[:, i])
    return (psi, filled) if return_filled else psi


def _line_integral(col, z, h, zw, out) -> int:
    """Integral from zw of the piecewise-linear profile ``col`` (NaN: empty) through the centres z
    (spacing h), written into ``out`` over the sampled range; returns the empty cells filled."""
    fin = np.isfinite(col)
    if not fin.any():
        return 0
    idx = np.flatnonzero(fin)
    jlo, jhi = int(idx[0]), int(idx[-1])
    zz = z[jlo:jhi + 1]
    v = col[jlo:jhi + 1].copy()
    gap = ~fin[jlo:jhi + 1]
    filled = 0
    if gap.any():
        v[gap] = np.interp(zz[gap], zz[~gap], v[~gap])
        filled = int(gap.sum())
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
    out[jlo:jhi + 1] = F - Fw
    return filled


def phase_map(vx, count, threshold):
    """1 where vx > threshold (flowing), 0 where sampled and not (static), NaN where count == 0."""
    vx = np.asarray(vx, dtype=float)
    return np.where(np.asarray(count) > 0, (vx > threshold).astype(float), np.nan)
