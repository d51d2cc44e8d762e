"""Numba kernels: the solver's internal numbering of the beads, and the contact lists under it.

Each call of the kernels renumbers the beads along a space-filling walk (drumflow.sim.solver's
``_ordering``) and carries the previous step's contacts over to the new numbers. In numpy these
were a lexsort and two argsorts per call, 1.5 ms of Python per 50 steps of the paper drum, on one
thread; here they are counting sorts, whose results are the same permutations exactly: the strips
hold a few hundred beads and a bead a handful of contacts, so each bucket is sorted on its own.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, parallel=True)
def strip_walk(strip, z):
    """The permutation sorting the beads by strip (integers >= 0), then by z, ties by index:
    ``np.lexsort((z, strip))``, exactly (-0.0 and 0.0 tie, as there)."""
    n = strip.shape[0]
    n_strips = 0
    for i in range(n):
        if strip[i] < 0:
            raise ValueError("strip_walk: strip numbers must be >= 0")
        n_strips = max(n_strips, strip[i] + 1)
    start = np.zeros(n_strips + 1, np.int64)
    for i in range(n):
        start[strip[i] + 1] += 1
    for s in range(n_strips):
        start[s + 1] += start[s]
    order = np.empty(n, np.int64)
    fill = start[:-1].copy()
    for i in range(n):  # by strip, index order kept within a strip
        order[fill[strip[i]]] = i
        fill[strip[i]] += 1
    for s in prange(n_strips):
        lo, hi = start[s], start[s + 1]
        if hi - lo > 1:
            seg = order[lo:hi].copy()
            by_z = np.argsort(z[seg], kind="mergesort")  # stable: ties keep index order
            for a in range(hi - lo):
                order[lo + a] = seg[by_z[a]]
    return order


@njit(cache=True)
def relabel(ci, cj, pn, pt, new_of_old, n):
    """Contacts (ci, cj; impulses pn, pt) under a new numbering of the n beads (bead b becomes
    new_of_old[b]; walls, j >= n, keep theirs), each pair as (min, max), sorted by (i, j).  Returns
    (i, j, pn, pt), new arrays.  The pairs must be distinct (a contact list's are); an index out of
    range raises ValueError."""
    m = ci.shape[0]
    a = np.empty(m, np.int64)
    b = np.empty(m, np.int64)
    for c in range(m):
        if ci[c] < 0 or ci[c] >= n or cj[c] < 0:
            raise ValueError("relabel: a contact's bead index is out of range (i in [0, n), j >= 0)")
        u = new_of_old[ci[c]]
        v = cj[c] if cj[c] >= n else new_of_old[cj[c]]
        a[c] = min(u, v)
        b[c] = max(u, v)
    start = np.zeros(n + 1, np.int64)  # i < n always: the smaller of a pair is a bead
    for c in range(m):
        start[a[c] + 1] += 1
    for k in range(n):
        start[k + 1] += start[k]
    i_out = np.empty(m, np.int64)
    j_out = np.empty(m, np.int64)
    pn_out = np.empty(m)
    pt_out = np.empty(m)
    fill = start[:-1].copy()
    for c in range(m):
        s = fill[a[c]]
        fill[a[c]] += 1
        # insertion by j into bead a[c]'s stretch (a handful of entries)
        while s > start[a[c]] and j_out[s - 1] > b[c]:
            i_out[s] = i_out[s - 1]
            j_out[s] = j_out[s - 1]
            pn_out[s] = pn_out[s - 1]
            pt_out[s] = pt_out[s - 1]
            s -= 1
        i_out[s] = a[c]
        j_out[s] = b[c]
        pn_out[s] = pn[c]
        pt_out[s] = pt[c]
    return i_out, j_out, pn_out, pt_out
