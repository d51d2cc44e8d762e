"""Numba kernels of the coarse-graining: frame transforms, binning, Welford/Chan updates."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def to_analysis_frame(pos, vel, cx, cz, omega, ox, oz, exx, exz, ezx, ezz, inv_len, inv_vel,
                      x, z, vx, vz):
    """Lab positions/velocities (SI) -> analysis axes, drum-frame velocity, paper units.

    c_rel = c - Omega x (r - C), with Omega x r = Omega (-r_z, r_x) in 2D.
    x, z = (r - O).e_x / d, (r - O).e_z / d ; vx, vz = c_rel.e / sqrt(g d).
    """
    n = pos.shape[0]
    for i in range(n):
        rx = pos[i, 0] - cx
        rz = pos[i, 1] - cz
        cxr = vel[i, 0] + omega * rz
        czr = vel[i, 1] - omega * rx
        px = pos[i, 0] - ox
        pz = pos[i, 1] - oz
        x[i] = (px * exx + pz * exz) * inv_len
        z[i] = (px * ezx + pz * ezz) * inv_len
        vx[i] = (cxr * exx + czr * exz) * inv_vel
        vz[i] = (cxr * ezx + czr * ezz) * inv_vel


@njit(cache=True)
def cell_index(x, z, x0, z0, cell, nx, nz, out):
    """Flat index iz * nx + ix of the square cell holding each point; -1 outside.

    Returns the number of points outside the grid.
    """
    outside = 0
    for i in range(x.shape[0]):
        fx = (x[i] - x0) / cell
        fz = (z[i] - z0) / cell
        if fx >= 0.0 and fz >= 0.0 and fx < nx and fz < nz:
            out[i] = int(fz) * nx + int(fx)
        else:
            out[i] = -1
            outside += 1
    return outside


@njit(cache=True)
def welford_add(count, mean, m2, cells, values):
    """Add samples to per-cell (count, mean, M2); values (M, k), cells (M,).

    Cells < 0 and non-finite values are skipped.  This is Chan et al.'s merge
    with a one-sample batch (Welford's update), so it is exact in the same sense.
    """
    k = values.shape[1]
    for s in range(cells.shape[0]):
        c = cells[s]
        if c < 0:
            continue
        for a in range(k):
            v = values[s, a]
            if not np.isfinite(v):
                continue
            n = count[a, c] + 1
            count[a, c] = n
            dlt = v - mean[a, c]
            mean[a, c] += dlt / n
            m2[a, c] += dlt * (v - mean[a, c])


@njit(cache=True)
def histogram_spread(px, pz, w, width, x0, z0, bx, bz, nx, nz, hist):
    """Deposit weight w_i spread uniformly over the square of side ``width`` centred on
    (px_i, pz_i) into the 2D histogram hist[(z - z0)/bz, (x - x0)/bx] (exact overlaps).

    Returns the number of points whose centre is off the histogram.
    """
    outside = 0
    half = 0.5 * width
    for i in range(px.shape[0]):
        fx = (px[i] - x0) / bx
        fz = (pz[i] - z0) / bz
        if not (fx >= 0.0 and fz >= 0.0 and fx < nx and fz < nz):
            outside += 1
            continue
        xa = (px[i] - half - x0) / bx
        xb = (px[i] + half - x0) / bx
        za = (pz[i] - half - z0) / bz
        zb = (pz[i] + half - z0) / bz
        norm = w[i] / ((xb - xa) * (zb - za))
        for iz in range(max(int(np.floor(za)), 0), min(int(np.floor(zb)) + 1, nz)):
            lz = min(zb, iz + 1.0) - max(za, float(iz))
            if lz <= 0.0:
                continue
            for ix in range(max(int(np.floor(xa)), 0), min(int(np.floor(xb)) + 1, nx)):
                lx = min(xb, ix + 1.0) - max(xa, float(ix))
                if lx > 0.0:
                    hist[iz, ix] += norm * lx * lz
    return outside


@njit(cache=True)
def bilinear(field, x0c, z0c, cell, x, z, own):
    """Bilinear interpolation of a cell-centred field (nz, nx) at points (x, z).

    x0c, z0c : centre of cell (0, 0).  Empty (NaN) or off-grid corners are
    dropped and the remaining weights renormalised; with no usable corner the
    point's own cell value (flat index ``own``) is used.
    """
    nz, nx = field.shape
    out = np.empty(x.shape[0])
    flat = field.ravel()
    for i in range(x.shape[0]):
        fx = (x[i] - x0c) / cell
        fz = (z[i] - z0c) / cell
        ix = int(np.floor(fx))
        iz = int(np.floor(fz))
        tx = fx - ix
        tz = fz - iz
        acc = 0.0
        wsum = 0.0
        for dz in range(2):
            jz = iz + dz
            if jz < 0 or jz >= nz:
                continue
            wz = tz if dz == 1 else 1.0 - tz
            for dx in range(2):
                jx = ix + dx
                if jx < 0 or jx >= nx:
                    continue
                v = field[jz, jx]
                if not np.isfinite(v):
                    continue
                w = wz * (tx if dx == 1 else 1.0 - tx)
                acc += w * v
                wsum += w
        if wsum > 1e-12:
            out[i] = acc / wsum
        elif own[i] >= 0:
            out[i] = flat[own[i]]
        else:
            out[i] = np.nan
    return out
