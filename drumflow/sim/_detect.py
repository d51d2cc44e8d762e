"""Numba kernels: contact detection with a cell list, and the warm-start match.

Contacts come out sorted by (i, j), bead i < bead j, with wall w of the geometry's wall table
written as body j = N + w (past the last bead; the drum's one wall is N) and so listed last for
each bead; that order makes the warm start a linear merge with the previous step's list.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .._threading_layer import prefer_openmp

prefer_openmp()  # before any parallel kernel runs: TBB costs 76x per step here (drumflow/_threading_layer.py)

_PER_BEAD = 24  # partners j > i per bead in the first pass (more: a second pass with a wider buffer)

#: Index type of the kernels (here and in _nlgs): numba adds negative-index wraparound code to every
#: access through a signed index, and a contact update of the sweep makes about 25 of them;
#: unsigned indices skip it (15-25 % less time per contact update, the same arithmetic;
#: benchmarks/sweep_kernel.py).
_U = np.uint64


#: wall kinds of the wall table (drumflow.geometry: ARC, SEGMENT, DISK; columns kind, ax, az, bx, bz,
#: radius, omega)
_ARC, _SEGMENT, _DISK = 0, 1, 2


def wall_table_of_drum(cx, cz, R, omega=0.0):
    """The wall table (1, 7) of a drum: one arc (drumflow.geometry.Geometry.wall_table)."""
    return np.array([[_ARC, cx, cz, 0.0, 0.0, R, omega]])


def grid_of(box, cell, period):
    """The cell list's grid for a box (x_min, z_min, x_max, z_max) m and a spacing cell (m):
    (x0, z0, ncx, ncz, width) with a margin of one cell around the box; periodic x (period > 0):
    ncx cells of width period / ncx >= cell across one period from x_min, no margin."""
    bx0, bz0, bx1, bz1 = box
    z0 = bz0 - cell
    ncz = int((bz1 - bz0 + 2.0 * cell) / cell) + 1
    if period > 0.0:
        ncx = int(period / cell)
        if ncx < 3:
            raise ValueError(f"periodic length {period!r} m is below 3 cell-list cells ({3 * cell!r} m)")
        return bx0, z0, ncx, ncz, period / ncx
    return bx0 - cell, z0, int((bx1 - bx0 + 2.0 * cell) / cell) + 1, ncz, cell


@njit(cache=True, inline="always")
def _cell(px, pz, x0, z0, ncx, ncz, width, cell, period):
    """The cell-list cell of a point (m): columns of ``width`` from x0, wrapped when period > 0,
    rows of ``cell`` from z0, points beyond the grid in its edge cells."""
    if period > 0.0:
        ix = int(np.floor((px - x0) / width)) % ncx
    else:
        ix = min(max(int((px - x0) / width), 0), ncx - 1)
    iz = min(max(int((pz - z0) / cell), 0), ncz - 1)
    return iz * ncx + ix


@njit(cache=True)
def _bin_beads(x, x0, z0, ncx, ncz, width, cell, period):
    """Cell list: (cell_of, counts, order) with the beads of cell c at order[counts[c]:counts[c+1]];
    columns of ``width`` (m) from x0, wrapped when period > 0, rows of ``cell`` from z0; beads
    beyond the grid go to its edge cells."""
    n = x.shape[0]
    cell_of = np.empty(n, np.int64)
    counts = np.zeros(ncx * ncz + 1, np.int64)
    for i in range(n):
        c = _cell(x[i, 0], x[i, 1], x0, z0, ncx, ncz, width, cell, period)
        cell_of[i] = c
        counts[c + 1] += 1
    for c in range(ncx * ncz):
        counts[c + 1] += counts[c]
    order = np.empty(n, np.int64)
    fill = counts[:-1].copy()
    for i in range(n):
        order[fill[cell_of[i]]] = i
        fill[cell_of[i]] += 1
    return cell_of, counts, order


@njit(cache=True, inline="always")
def image(dx, period):
    """The shortest periodic image of an x separation (m); dx itself when period = 0."""
    if period > 0.0:
        return dx - period * np.floor(dx / period + 0.5)
    return dx


@njit(cache=True, inline="always")
def _partners(i, x, r, alert, ncx, ncz, period, cell_of, counts, order, out, cap):
    """Partners j > i of bead i within gap ``alert``, written into out[:k] in the cells' order
    (unsorted: :func:`_copy_sorted` sorts them as it copies); returns k (k > cap: the buffer was too
    small and out holds only its first cap entries).  out has cap + 1 entries: the last one takes
    the writes of the non-partners."""
    k = 0
    icx = cell_of[i] % ncx
    icz = cell_of[i] // ncx
    # the three cells of a row are consecutive in the cell list, so their beads are one stretch of
    # order (one loop of about ten beads instead of three of about three: fewer mispredicted loop
    # exits); a row that wraps around periodic x is three stretches
    wraps = period > 0.0 and (icx == 0 or icx == ncx - 1)
    for jz in range(max(icz - 1, 0), min(icz + 2, ncz)):
        for a in range(3 if wraps else 1):
            if wraps:
                cc = jz * ncx + (icx - 1 + a + ncx) % ncx
                lo, hi = counts[cc], counts[cc + 1]
            else:
                lo = counts[jz * ncx + max(icx - 1, 0)]
                hi = counts[jz * ncx + min(icx + 1, ncx - 1) + 1]
            for q in range(lo, hi):
                j = order[q]
                ju = _U(j)
                dx = image(x[i, 0] - x[ju, 0], period)
                dz = x[i, 1] - x[ju, 1]
                lim = r[i] + r[ju] + alert
                # without branches (whether j > i is a coin toss for the branch predictor): j is
                # written to the next free slot, which is kept only when j is a partner
                out[min(k, cap)] = j
                k += (j > i) & (dx * dx + dz * dz < lim * lim)
    return k


_RANKED = 8  # rows of up to this many partners are sorted by rank (a fixed 8 x 8 comparison)


@njit(cache=True, inline="always")
def _copy_sorted(row, k, i, ci, cj, o):
    """Write the pairs (i, row[a]) for a < k to ci, cj[o:o + k], sorted by partner.  The partners
    must be distinct (a bead is in one cell, a row's cells are distinct).  Up to _RANKED of them each
    goes to its rank (how many are smaller), counted over a fixed 8 x 8 comparison with the unused
    entries above every bead, which has no branch to mispredict (an insertion sort's branches are a
    coin toss on near-random partners, and cost a third of the search); more are sorted in place
    first."""
    if k <= _RANKED:
        big = np.iinfo(np.int64).max
        for a in range(k, _RANKED):  # row has cap + 1 >= _RANKED + 1 entries
            row[a] = big
        for a in range(_RANKED):
            rank = 0
            for b in range(_RANKED):
                rank += row[b] < row[a]
            if a < k:
                ci[o + rank] = i
                cj[o + rank] = row[a]
    else:
        row[:k].sort()
        for a in range(k):
            ci[o + a] = i
            cj[o + a] = row[a]


@njit(cache=True, inline="always")
def wall_gap(walls, w, px, pz, ri, period):
    """Gap (m) of a bead (centre px, pz, radius ri) to wall w of the table, and (dx, dz, dist):
    the vector from the wall's contact side to the bead, whose direction is the contact normal
    (towards the beads), and its length.  An arc is seen from inside (the vector points from
    the bead to the centre), a segment from either side, a glued bead from outside."""
    kind = int(walls[w, 0])
    ax = walls[w, 1]
    az = walls[w, 2]
    if kind == _ARC:
        dx = ax - px
        dz = az - pz
        dist = np.sqrt(dx * dx + dz * dz)
        return walls[w, 5] - dist - ri, dx, dz, dist
    if kind == _SEGMENT:
        ex = walls[w, 3] - ax
        ez = walls[w, 4] - az
        s = ((px - ax) * ex + (pz - az) * ez) / (ex * ex + ez * ez)
        s = min(max(s, 0.0), 1.0)
        dx = px - (ax + s * ex)
        dz = pz - (az + s * ez)
        dist = np.sqrt(dx * dx + dz * dz)
        return dist - ri, dx, dz, dist
    dx = image(px - ax, period)
    dz = pz - az
    dist = np.sqrt(dx * dx + dz * dz)
    return dist - ri - walls[w, 5], dx, dz, dist


def candidate_pairs(x, r, cx, cz, R, alert, cell):
    """Bead-bead and bead-wall pairs of a drum whose gap is below ``alert`` (m), by a cell list.

    x: (N, 2) centres, r: (N,) radii, (cx, cz): drum centre, R: drum radius,
    cell: cell-list spacing (>= max diameter + alert).  Returns (ci, cj), sorted
    by (i, j), the wall as j = N.  (:func:`candidate_pairs_into` takes any wall table.)
    """
    walls = wall_table_of_drum(cx, cz, R)
    x0, z0, ncx, ncz, width = grid_of((cx - R, cz - R, cx + R, cz + R), cell, 0.0)
    return candidate_pairs_into(x, r, walls, 0.0, x0, z0, ncx, ncz, width, alert, cell,
                                np.empty((x.shape[0], _PER_BEAD + 1), np.int64))


@njit(cache=True, parallel=True)
def candidate_pairs_into(x, r, walls, period, x0, z0, ncx, ncz, width, alert, cell, part):
    """Bead-bead and bead-wall pairs whose gap is below ``alert`` (m), sorted by (i, j), wall w of
    the table ``walls`` (:func:`wall_gap`) as j = N + w; the grid (x0, z0, ncx, ncz, width) from
    :func:`grid_of`; period (m) of periodic x, 0 for none.  part (N, _PER_BEAD + 1) is scratch
    (reused from one search to the next).  Each bead's partners are searched in parallel (the
    list does not depend on the thread count)."""
    if period > 0.0 and ncx < 3:  # fewer columns would show a bead twice to a wrapped row (grid_of refuses them)
        raise ValueError("candidate_pairs_into: a periodic grid needs at least 3 columns")
    n = x.shape[0]
    n_walls = walls.shape[0]
    cell_of, counts, order = _bin_beads(x, x0, z0, ncx, ncz, width, cell, period)
    k_of = np.empty(n, np.int64)
    n_wall = np.empty(n, np.int64)
    for i in prange(n):
        k_of[i] = _partners(i, x, r, alert, ncx, ncz, period, cell_of, counts, order, part[i], _PER_BEAD)
        m = 0
        for w in range(n_walls):
            g, _, _, _ = wall_gap(walls, w, x[i, 0], x[i, 1], r[i], period)
            if g < alert:
                m += 1
        n_wall[i] = m
    kmax = 0
    for i in range(n):
        kmax = max(kmax, k_of[i])
    if kmax > _PER_BEAD:  # crowded beads (a very wide alert): search again with room for all
        part = np.empty((n, kmax + 1), np.int64)
        for i in prange(n):
            _partners(i, x, r, alert, ncx, ncz, period, cell_of, counts, order, part[i], kmax)
    start = np.empty(n + 1, np.int64)
    start[0] = 0
    for i in range(n):
        start[i + 1] = start[i] + k_of[i] + n_wall[i]
    m = start[n]
    ci = np.empty(m, np.int64)
    cj = np.empty(m, np.int64)
    for i in prange(n):
        o = start[i]
        _copy_sorted(part[i], k_of[i], i, ci, cj, o)
        o += k_of[i]
        if n_wall[i] > 0:
            for w in range(n_walls):
                g, _, _, _ = wall_gap(walls, w, x[i, 0], x[i, 1], r[i], period)
                if g < alert:
                    ci[o] = i
                    cj[o] = n + w
                    o += 1
    return ci, cj


def detect_contacts(x, r, cx, cz, R, alert, cell):
    """Bead-bead and bead-wall contacts of a drum whose gap is below ``alert`` (m).

    Returns (ci, cj, nx, nz, gap), sorted by (i, j), the wall as j = N, with n
    along the line of centres from j to i (towards the drum centre for the wall).

    A plain Python composition of the two kernels, on purpose: a cached non-parallel numba
    function calling the parallel ``filter_candidates`` can crash when loaded from numba's cache
    (numba issue 8578).
    """
    ci, cj = candidate_pairs(x, r, cx, cz, R, alert, cell)
    return filter_candidates(x, r, cx, cz, R, alert, ci, cj)


_CHUNK = 4096  # list entries per task of the chunked parallel loops (the result does not depend on it)


@njit(cache=True, inline="always")
def _before(i, j, i2, j2):
    """(i, j) < (i2, j2) in the lists' order."""
    return i < i2 or (i == i2 and j < j2)


@njit(cache=True, parallel=True)
def warm_start(ci, cj, prev_i, prev_j, prev_pn, prev_pt, pn, pt):
    """Copy the previous impulses of persisting contacts (both lists sorted by (i, j)).

    A merge of the two lists, in chunks of the new one run in parallel (each chunk finds its
    place in the old list by bisection).  Returns the number of contacts that persisted.
    """
    na = ci.shape[0]
    nb = prev_i.shape[0]
    n_chunks = (na + _CHUNK - 1) // _CHUNK
    hits = np.zeros(n_chunks, np.int64)
    for q in prange(n_chunks):
        a0 = q * _CHUNK
        a1 = min(na, a0 + _CHUNK)
        lo = 0  # first entry of the old list not before the chunk's first contact
        hi = nb
        while lo < hi:
            mid = (lo + hi) // 2
            if _before(prev_i[mid], prev_j[mid], ci[a0], cj[a0]):
                lo = mid + 1
            else:
                hi = mid
        b = lo
        k = 0
        for a in range(a0, a1):
            pn[a] = 0.0
            pt[a] = 0.0
            while b < nb and _before(prev_i[b], prev_j[b], ci[a], cj[a]):
                b += 1
            if b < nb and prev_i[b] == ci[a] and prev_j[b] == cj[a]:
                pn[a] = prev_pn[b]
                pt[a] = prev_pt[b]
                k += 1
        hits[q] = k
    return hits.sum()


def filter_candidates(x, r, cx, cz, R, alert, cand_i, cand_j, walls=None, period=0.0):
    """The contacts (gap < alert) among candidate pairs (sorted by (i, j), e.g. from
    :func:`candidate_pairs` with a wider alert): (ci, cj, nx, nz, gap) in the same order,
    n from j to i, towards the drum centre for the wall (j = N); ``walls``: another wall table
    than the drum's (:func:`wall_gap`; then cx, cz, R are unused), period (m) of periodic x.
    """
    if walls is None:
        walls = wall_table_of_drum(cx, cz, R)
    m_all = cand_i.shape[0]
    work = [np.empty(m_all) for _ in range(3)]
    ci = np.empty(m_all, np.int64)
    cj = np.empty(m_all, np.int64)
    out = [np.empty(m_all) for _ in range(3)]
    m = filter_into(x, r, walls, period, alert, cand_i, cand_j, *work, ci, cj, *out)
    return (ci[:m].copy(), cj[:m].copy()) + tuple(a[:m].copy() for a in out)


@njit(cache=True, parallel=True)
def filter_into(x, r, walls, period, alert, cand_i, cand_j, g_all, nx_all, nz_all, ci, cj, nx, nz, gap):
    """:func:`filter_candidates` into given arrays: g_all, nx_all, nz_all are scratch, and the
    contacts go to ci, cj, nx, nz, gap[:m] (all at least as long as cand_i); returns m.
    walls: the wall table (j = N + w is wall w, :func:`wall_gap`); period (m) of periodic x.

    Chunks of the candidates are measured and counted in parallel, then each copies its
    contacts to its place in the output (the order of the candidates is kept).
    """
    n = x.shape[0]
    m_all = cand_i.shape[0]
    n_chunks = (m_all + _CHUNK - 1) // _CHUNK
    first = np.zeros(n_chunks + 1, np.int64)
    for q in prange(n_chunks):
        k = 0
        for a in range(q * _CHUNK, min(m_all, (q + 1) * _CHUNK)):
            i = _U(cand_i[a])
            j = _U(cand_j[a])
            if j >= _U(n):  # a wall: normal towards the beads' side
                g, dx, dz, dist = wall_gap(walls, j - _U(n), x[i, 0], x[i, 1], r[i], period)
                g_all[a] = g
            else:  # a bead pair: normal from j to i
                dx = image(x[i, 0] - x[j, 0], period)
                dz = x[i, 1] - x[j, 1]
                dist = np.sqrt(dx * dx + dz * dz)
                g_all[a] = dist - r[i] - r[j]
            if dist > 0.0:
                nx_all[a] = dx / dist
                nz_all[a] = dz / dist
            else:
                nx_all[a] = 0.0
                nz_all[a] = 1.0
            if g_all[a] < alert:
                k += 1
        first[q + 1] = k
    for q in range(n_chunks):
        first[q + 1] += first[q]
    for q in prange(n_chunks):
        m = first[q]
        end = first[q + 1]
        for a in range(q * _CHUNK, min(m_all, (q + 1) * _CHUNK)):
            # each candidate written to the next free place, which moves on only if it is kept:
            # no branch on the gap (kept or not is near random, and its mispredictions cost more
            # than the stores); the test on end, true until the chunk's last contact is written and
            # false after, keeps a chunk off the next chunk's places
            if m < end:
                ci[m] = cand_i[a]
                cj[m] = cand_j[a]
                nx[m] = nx_all[a]
                nz[m] = nz_all[a]
                gap[m] = g_all[a]
                m += g_all[a] < alert
    return first[n_chunks]


# Inlined into the cached kernels of _nlgs and _stress: numba's cache keys a function by its own file,
# so after editing bead_block clear drumflow/sim/__pycache__/*.nb[ci] (make clean) before timing or testing.
@njit(cache=True, inline="always")
def bead_block(ci, n, parts, p):
    """Part p of ``parts`` of the n beads, for a list sorted by (i, j) with i < j: beads b0..b1-1
    and the list positions a0..a1-1 of their contacts as bead i, (b0, b1, a0, a1).  The contacts that
    reach these beads as bead j lie before a0, so a part that reads the list up to a1 adds its beads'
    terms in list order: each bead's sums are those of one pass in list order, whatever the parts."""
    b0 = p * n // parts
    b1 = (p + 1) * n // parts
    return b0, b1, np.searchsorted(ci, b0), np.searchsorted(ci, b1)


@njit(cache=True)
def max_displacement(x, x_ref):
    """Largest distance (m) between matching rows of x and x_ref; NaN if a row holds a NaN."""
    dmax = 0.0
    for i in range(x.shape[0]):
        dx = x[i, 0] - x_ref[i, 0]
        dz = x[i, 1] - x_ref[i, 1]
        d = dx * dx + dz * dz
        if d != d:
            return np.nan
        if d > dmax:
            dmax = d
    return np.sqrt(dmax)


#: the bound of the list's test is taken this much below the skin, against the rounding of its sums
_SKIN_MARGIN = 1e-9


@njit(cache=True)
def verlet_holds(x, x_ref, r, walls, period, x0, z0, ncx, ncz, width, cell, alert, skin):
    """Whether the candidate pairs searched at positions x_ref within alert + skin (m) still hold
    every pair within ``alert`` at x, for the same radii r, walls, period and alert as that search
    (walls fixed in place and shape; x - x_ref taken as it is, so a bead taken back into the period
    counts as moved by it, which only forces a search).  A pair's gap can have shrunk since by at
    most the length of the difference of its two beads' displacements, so the pairs hold while that
    difference stays below the skin for every pair near enough to touch.  Those pairs are in the
    same or neighbouring cells of the search's grid (x0, z0, ncx, ncz, width; rows of ``cell``;
    :func:`grid_of`, cells at least 2 r_max + alert wide) at x, so the differences are bounded over
    each cell and its neighbours by the extremes of the displacements in them.  The walls are not
    bounded: a bead that moved by the skin or more is tested against each wall at x.  Beads of a
    flowing layer move together: the bound stays below the skin for several steps after the largest
    displacement has passed half the skin, the rule that suffices when any two beads may move
    towards each other (tested first, as it costs no binning).  A sufficient test: a True never
    lets a contact be missed (filter_into then keeps the contacts a fresh search at x would give);
    a NaN position gives False."""
    n = x.shape[0]
    lim = skin * (1.0 - _SKIN_MARGIN)
    d_max = max_displacement(x, x_ref)
    if d_max != d_max:  # a NaN position
        return False
    if d_max < 0.5 * lim:
        return True
    n_cells = ncx * ncz
    # per cell the extremes of its beads' displacements: min dx, max dx, min dz, max dz
    ext = np.empty((n_cells, 4))
    ext[:, 0] = np.inf
    ext[:, 1] = -np.inf
    ext[:, 2] = np.inf
    ext[:, 3] = -np.inf
    n_walls = walls.shape[0]
    for i in range(n):
        dx = x[i, 0] - x_ref[i, 0]
        dz = x[i, 1] - x_ref[i, 1]
        if dx * dx + dz * dz >= lim * lim:  # far enough to have reached a wall unlisted
            for w in range(n_walls):
                g, _, _, _ = wall_gap(walls, w, x[i, 0], x[i, 1], r[i], period)
                if g < alert:
                    return False
        c = _cell(x[i, 0], x[i, 1], x0, z0, ncx, ncz, width, cell, period)
        ext[c, 0] = min(ext[c, 0], dx)
        ext[c, 1] = max(ext[c, 1], dx)
        ext[c, 2] = min(ext[c, 2], dz)
        ext[c, 3] = max(ext[c, 3], dz)
    lim2 = lim * lim
    for c in range(n_cells):
        if ext[c, 1] < ext[c, 0]:  # no bead
            continue
        ix = c % ncx
        iz = c // ncx
        # the cell itself and its neighbours ahead (each neighbouring pair of cells once)
        for a in range(5):
            jx = ix + (0, 1, -1, 0, 1)[a]
            jz = iz + (0, 0, 1, 1, 1)[a]
            if jz >= ncz:
                continue
            if period > 0.0:
                jx = (jx + ncx) % ncx
            elif jx < 0 or jx >= ncx:
                continue
            e = jz * ncx + jx
            if ext[e, 1] < ext[e, 0]:
                continue
            sx = max(ext[c, 1], ext[e, 1]) - min(ext[c, 0], ext[e, 0])
            sz = max(ext[c, 3], ext[e, 3]) - min(ext[c, 2], ext[e, 2])
            if sx * sx + sz * sz >= lim2:
                return False
    return True
