"""Numba kernels: contact detection with a cell list, and the warm-start match.

Contacts come out sorted by (i, j), bead i < bead j, with the wall written as
body j = N (one past the last bead) and so listed last for each bead; that
order makes the warm start a linear merge with the previous step's list.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def detect_contacts(x, r, cx, cz, R, alert, cell):
    """Bead-bead and bead-wall pairs whose gap is below ``alert`` (m).

    x: (N, 2) centres, r: (N,) radii, (cx, cz): drum centre, R: drum radius,
    cell: cell-list spacing (>= max diameter + alert).
    Returns (ci, cj, nx, nz, gap) with n along the line of centres from j to i
    (towards the drum centre for the wall).
    """
    n = x.shape[0]
    x0 = cx - R - cell
    z0 = cz - R - cell
    ncx = int((2.0 * R + 2.0 * cell) / cell) + 1
    ncz = ncx
    cell_of = np.empty(n, np.int64)
    counts = np.zeros(ncx * ncz + 1, np.int64)
    for i in range(n):
        ix = int((x[i, 0] - x0) / cell)
        iz = int((x[i, 1] - z0) / cell)
        ix = min(max(ix, 0), ncx - 1)
        iz = min(max(iz, 0), ncz - 1)
        c = iz * ncx + ix
        cell_of[i] = c
        counts[c + 1] += 1
    for c in range(ncx * ncz):
        counts[c + 1] += counts[c]
    start = counts.copy()
    order = np.empty(n, np.int64)
    fill = counts[:-1].copy()
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1

    cap = 4 * n + 16  # grown by _push when a dense packing needs more
    ci = np.empty(cap, np.int64)
    cj = np.empty(cap, np.int64)
    nx = np.empty(cap)
    nz = np.empty(cap)
    gap = np.empty(cap)
    m = 0
    buf_j = np.empty(64, np.int64)
    buf_g = np.empty(64)
    buf_nx = np.empty(64)
    buf_nz = np.empty(64)
    for i in range(n):
        xi = x[i, 0]
        zi = x[i, 1]
        ri = r[i]
        # neighbours j > i in the 3x3 block of cells
        k = 0
        c = cell_of[i]
        icx = c % ncx
        icz = c // ncx
        for oz in range(-1, 2):
            jz = icz + oz
            if jz < 0 or jz >= ncz:
                continue
            for ox in range(-1, 2):
                jx = icx + ox
                if jx < 0 or jx >= ncx:
                    continue
                cc = jz * ncx + jx
                for p in range(start[cc], start[cc + 1]):
                    j = order[p]
                    if j <= i:
                        continue
                    ddx = xi - x[j, 0]
                    ddz = zi - x[j, 1]
                    d2 = ddx * ddx + ddz * ddz
                    lim = ri + r[j] + alert
                    if d2 < lim * lim:
                        d = np.sqrt(d2)
                        if k < 64:
                            buf_j[k] = j
                            buf_g[k] = d - ri - r[j]
                            if d > 0.0:
                                buf_nx[k] = ddx / d
                                buf_nz[k] = ddz / d
                            else:
                                buf_nx[k] = 0.0
                                buf_nz[k] = 1.0
                            k += 1
        # insertion sort of this bead's neighbours by j
        for a in range(1, k):
            jj = buf_j[a]
            gg = buf_g[a]
            xx = buf_nx[a]
            zz = buf_nz[a]
            b = a - 1
            while b >= 0 and buf_j[b] > jj:
                buf_j[b + 1] = buf_j[b]
                buf_g[b + 1] = buf_g[b]
                buf_nx[b + 1] = buf_nx[b]
                buf_nz[b + 1] = buf_nz[b]
                b -= 1
            buf_j[b + 1] = jj
            buf_g[b + 1] = gg
            buf_nx[b + 1] = xx
            buf_nz[b + 1] = zz
        for a in range(k):
            ci, cj, nx, nz, gap = _push(ci, cj, nx, nz, gap, m, i, buf_j[a], buf_nx[a], buf_nz[a], buf_g[a])
            m += 1
        # wall
        dx = xi - cx
        dz = zi - cz
        dist = np.sqrt(dx * dx + dz * dz)
        gw = R - dist - ri
        if gw < alert:
            if dist > 0.0:
                ci, cj, nx, nz, gap = _push(ci, cj, nx, nz, gap, m, i, n, -dx / dist, -dz / dist, gw)
            else:
                ci, cj, nx, nz, gap = _push(ci, cj, nx, nz, gap, m, i, n, 0.0, 1.0, gw)
            m += 1
    return ci[:m].copy(), cj[:m].copy(), nx[:m].copy(), nz[:m].copy(), gap[:m].copy()


@njit(cache=True)
def _push(ci, cj, nx, nz, gap, m, i, j, nxv, nzv, g):
    """Write contact m (doubling the arrays when full); returns the arrays."""
    if m >= ci.shape[0]:
        cap = 2 * ci.shape[0]
        ci = _grow_i(ci, cap)
        cj = _grow_i(cj, cap)
        nx = _grow_f(nx, cap)
        nz = _grow_f(nz, cap)
        gap = _grow_f(gap, cap)
    ci[m] = i
    cj[m] = j
    nx[m] = nxv
    nz[m] = nzv
    gap[m] = g
    return ci, cj, nx, nz, gap


@njit(cache=True)
def _grow_i(a, cap):
    out = np.empty(cap, np.int64)
    out[: a.shape[0]] = a
    return out


@njit(cache=True)
def _grow_f(a, cap):
    out = np.empty(cap)
    out[: a.shape[0]] = a
    return out


@njit(cache=True)
def warm_start(ci, cj, prev_i, prev_j, prev_pn, prev_pt, pn, pt):
    """Copy the previous impulses of persisting contacts (both lists sorted by (i, j)).

    Returns the number of contacts that persisted.
    """
    a = 0
    b = 0
    na = ci.shape[0]
    nb = prev_i.shape[0]
    hits = 0
    while a < na:
        pn[a] = 0.0
        pt[a] = 0.0
        while b < nb and (prev_i[b] < ci[a] or (prev_i[b] == ci[a] and prev_j[b] < cj[a])):
            b += 1
        if b < nb and prev_i[b] == ci[a] and prev_j[b] == cj[a]:
            pn[a] = prev_pn[b]
            pt[a] = prev_pt[b]
            hits += 1
        a += 1
    return hits


@njit(cache=True)
def filter_candidates(x, r, cx, cz, R, alert, cand_i, cand_j):
    """The contacts (gap < alert) among candidate pairs kept from a wider search.

    Same output and order as :func:`detect_contacts` (candidates are sorted by
    (i, j)), at the cost of one gap per candidate instead of a cell-list search.
    """
    n = x.shape[0]
    m_all = cand_i.shape[0]
    ci = np.empty(m_all, np.int64)
    cj = np.empty(m_all, np.int64)
    nx = np.empty(m_all)
    nz = np.empty(m_all)
    gap = np.empty(m_all)
    m = 0
    for a in range(m_all):
        i = cand_i[a]
        j = cand_j[a]
        if j == n:
            dx = x[i, 0] - cx
            dz = x[i, 1] - cz
            dist = np.sqrt(dx * dx + dz * dz)
            g = R - dist - r[i]
            if g < alert:
                ci[m] = i
                cj[m] = j
                if dist > 0.0:
                    nx[m] = -dx / dist
                    nz[m] = -dz / dist
                else:
                    nx[m] = 0.0
                    nz[m] = 1.0
                gap[m] = g
                m += 1
        else:
            dx = x[i, 0] - x[j, 0]
            dz = x[i, 1] - x[j, 1]
            d = np.sqrt(dx * dx + dz * dz)
            g = d - r[i] - r[j]
            if g < alert:
                ci[m] = i
                cj[m] = j
                if d > 0.0:
                    nx[m] = dx / d
                    nz[m] = dz / d
                else:
                    nx[m] = 0.0
                    nz[m] = 1.0
                gap[m] = g
                m += 1
    return ci[:m], cj[:m], nx[:m], nz[:m], gap[:m]


@njit(cache=True)
def max_displacement(x, x_ref):
    """Largest distance (m) between matching rows of x and x_ref."""
    dmax = 0.0
    for i in range(x.shape[0]):
        dx = x[i, 0] - x_ref[i, 0]
        dz = x[i, 1] - x_ref[i, 1]
        d = dx * dx + dz * dz
        if d > dmax:
            dmax = d
    return np.sqrt(dmax)
