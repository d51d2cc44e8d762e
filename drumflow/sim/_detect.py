"""Numba kernels: contact detection with a cell list, and the warm-start match.

Contacts come out sorted by (i, j), bead i < bead j, with the wall written as
body j = N (one past the last bead) and so listed last for each bead; that
order makes the warm start a linear merge with the previous step's list.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True)
def candidate_pairs(x, r, cx, cz, R, alert, cell):
    """Bead-bead and bead-wall pairs whose gap is below ``alert`` (m), by a cell list.

    x: (N, 2) centres, r: (N,) radii, (cx, cz): drum centre, R: drum radius,
    cell: cell-list spacing (>= max diameter + alert).  Returns (ci, cj), sorted
    by (i, j), the wall as j = N.
    """
    n = x.shape[0]
    x0 = cx - R - cell
    z0 = cz - R - cell
    ncx = int((2.0 * R + 2.0 * cell) / cell) + 1
    ncz = ncx
    cell_of = np.empty(n, np.int64)
    counts = np.zeros(ncx * ncz + 1, np.int64)
    for i in range(n):
        ix = min(max(int((x[i, 0] - x0) / cell), 0), ncx - 1)
        iz = min(max(int((x[i, 1] - z0) / cell), 0), ncz - 1)
        c = iz * ncx + ix
        cell_of[i] = c
        counts[c + 1] += 1
    for c in range(ncx * ncz):
        counts[c + 1] += counts[c]
    order = np.empty(n, np.int64)
    fill = counts[:-1].copy()
    for i in range(n):
        order[fill[cell_of[i]]] = i
        fill[cell_of[i]] += 1

    cap = 4 * n + 16
    ci = np.empty(cap, np.int64)
    cj = np.empty(cap, np.int64)
    m = 0
    buf = np.empty(64, np.int64)
    for i in range(n):
        k = 0
        icx = cell_of[i] % ncx
        icz = cell_of[i] // ncx
        for jz in range(max(icz - 1, 0), min(icz + 2, ncz)):
            for jx in range(max(icx - 1, 0), min(icx + 2, ncx)):
                cc = jz * ncx + jx
                for p in range(counts[cc], counts[cc + 1]):
                    j = order[p]
                    if j <= i:
                        continue
                    dx = x[i, 0] - x[j, 0]
                    dz = x[i, 1] - x[j, 1]
                    lim = r[i] + r[j] + alert
                    if dx * dx + dz * dz < lim * lim:
                        if k == buf.shape[0]:
                            buf = _grow(buf, 2 * k)
                        buf[k] = j
                        k += 1
        buf[:k].sort()
        dist = np.sqrt((x[i, 0] - cx) ** 2 + (x[i, 1] - cz) ** 2)
        if m + k + 1 > cap:
            cap = 2 * cap + k + 1
            ci = _grow(ci, cap)
            cj = _grow(cj, cap)
        for a in range(k):
            ci[m] = i
            cj[m] = buf[a]
            m += 1
        if R - dist - r[i] < alert:
            ci[m] = i
            cj[m] = n
            m += 1
    return ci[:m].copy(), cj[:m].copy()


@njit(cache=True)
def _grow(a, cap):
    out = np.empty(cap, np.int64)
    out[: a.shape[0]] = a
    return out


def detect_contacts(x, r, cx, cz, R, alert, cell):
    """Bead-bead and bead-wall contacts whose gap is below ``alert`` (m).

    Returns (ci, cj, nx, nz, gap), sorted by (i, j), the wall as j = N, with n
    along the line of centres from j to i (towards the drum centre for the wall).

    A plain Python composition of the two kernels, on purpose: a cached non-parallel numba
    function calling the parallel ``filter_candidates`` can crash when loaded from numba's cache
    (numba issue 8578).
    """
    ci, cj = candidate_pairs(x, r, cx, cz, R, alert, cell)
    return filter_candidates(x, r, cx, cz, R, alert, ci, cj)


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


@njit(cache=True, parallel=True)
def filter_candidates(x, r, cx, cz, R, alert, cand_i, cand_j):
    """The contacts (gap < alert) among candidate pairs (sorted by (i, j), e.g. from
    :func:`candidate_pairs` with a wider alert): (ci, cj, nx, nz, gap) in the same order,
    n from j to i, towards the drum centre for the wall (j = N).
    """
    n = x.shape[0]
    m_all = cand_i.shape[0]
    g_all = np.empty(m_all)
    nx_all = np.empty(m_all)
    nz_all = np.empty(m_all)
    for a in prange(m_all):
        i = cand_i[a]
        j = cand_j[a]
        if j == n:  # the wall: normal towards the drum centre
            dx = cx - x[i, 0]
            dz = cz - x[i, 1]
            dist = np.sqrt(dx * dx + dz * dz)
            g_all[a] = R - dist - r[i]
        else:  # a bead pair: normal from j to i
            dx = x[i, 0] - x[j, 0]
            dz = x[i, 1] - x[j, 1]
            dist = np.sqrt(dx * dx + dz * dz)
            g_all[a] = dist - r[i] - r[j]
        if dist > 0.0:
            nx_all[a] = dx / dist
            nz_all[a] = dz / dist
        else:
            nx_all[a] = 0.0
            nz_all[a] = 1.0
    m = 0
    for a in range(m_all):
        if g_all[a] < alert:
            m += 1
    ci = np.empty(m, np.int64)
    cj = np.empty(m, np.int64)
    nx = np.empty(m)
    nz = np.empty(m)
    gap = np.empty(m)
    m = 0
    for a in range(m_all):
        if g_all[a] < alert:
            ci[m] = cand_i[a]
            cj[m] = cand_j[a]
            nx[m] = nx_all[a]
            nz[m] = nz_all[a]
            gap[m] = g_all[a]
            m += 1
    return ci, cj, nx, nz, gap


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
