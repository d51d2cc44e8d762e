"""Derived fields on the analysis grid: stream function and flowing/static phase."""

from __future__ import annotations

import numpy as np

__all__ = ["stream_function", "phase_map"]


def stream_function(vx, x, z, *, center, radius, return_filled=False):
    """psi(x, z) = integral of vx(x, u) du from the lower drum wall to z (psi = 0 on the wall).

    vx     : (nz, nx) cell means (sqrt(g d)), NaN where a cell has no sample
    x, z   : cell centres (d), uniform spacing h in z
    center : drum centre (d); radius : drum radius (d)
    Returns (nz, nx) psi (d sqrt(g d)) at the cell centres (and, with
    ``return_filled``, the number of empty cells integrated through); NaN below the wall
    cell, above the highest sampled cell of the column and off the drum.

    Per column the wall sits at ``z_w = cz - sqrt(R^2 - (x - cx)^2)`` exactly.
    From z_w to the centre of the cell holding the wall, vx is the linear
    profile through the first two cells evaluated at the segment's midpoint;
    then the trapezoid rule between cell centres, so that
    ``(psi[j+1] - psi[j]) / h = (vx[j] + vx[j+1]) / 2``.  Empty cells below the
    column's highest sampled cell are filled by linear interpolation along z
    (from vx = 0 at the wall, which is at rest in the drum frame, when the
    gap touches the wall); the caller masks them out of the output.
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
        if abs(dx) >= radius:
            continue
        zw = cz - np.sqrt(radius * radius - dx * dx)
        col = vx[:, i]
        fin_all = np.isfinite(col)
        if not fin_all.any():
            continue
        j0 = int(np.searchsorted(z + 0.5 * h, zw, side="right"))
        jtop = int(np.flatnonzero(fin_all)[-1])
        if jtop < j0:
            continue
        v = col[j0:jtop + 1].copy()
        zz = z[j0:jtop + 1]
        fin = np.isfinite(v)
        if not fin.all():
            xp, fp = zz[fin], v[fin]
            if not fin[0]:
                xp = np.concatenate(([zw], xp))
                fp = np.concatenate(([0.0], fp))
            v[~fin] = np.interp(zz[~fin], xp, fp)
            filled += int((~fin).sum())
        slope = (v[1] - v[0]) / h if v.size > 1 else 0.0
        zmid = 0.5 * (zw + zz[0])
        p = np.empty_like(v)
        p[0] = (zz[0] - zw) * (v[0] + slope * (zmid - zz[0]))
        if v.size > 1:
            p[1:] = p[0] + np.cumsum(0.5 * h * (v[1:] + v[:-1]))
        psi[j0:jtop + 1, i] = p
    return (psi, filled) if return_filled else psi


def phase_map(vx, count, threshold):
    """1 where vx > threshold (flowing), 0 where sampled and not (static), NaN where count == 0."""
    vx = np.asarray(vx, dtype=float)
    return np.where(np.asarray(count) > 0, (vx > threshold).astype(float), np.nan)
