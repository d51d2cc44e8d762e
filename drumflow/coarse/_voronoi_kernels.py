"""Numba kernels: bounded Voronoi cells, Voronoi area and circulation per bead.

Each bead's cell is built by half-plane clipping (the cell-list approach of
voro++): start from the square of half-side ``cap`` about the bead, clip by the
perpendicular bisector of every neighbour that can still cut it (nearest
first, stopping once every untested bead lies farther than twice the cell's
farthest vertex), then by tangent lines of the drum wall where the cell pokes
out of the drum.  The area kept is ``cell ∩ drum ∩ disk(bead, cap)``; the disk
is the free-surface cap.  Every polygon edge remembers what made it: a
neighbour's index, ``CAP`` or ``WALL``.  Vertices are stored relative to the
bead centre, counter-clockwise.

Other geometries (:func:`walls_voronoi_kernel`): the same clipping, with the walls' segments as
half-planes (clipped first, each only for the beads in its span) instead of the drum, and extra
seeds (periodic images, glued beads) that cut the beads' cells but get none of their own.

Lengths are in whatever unit the caller uses (the driver passes units of d).
"""

from __future__ import annotations

import numpy as np
from numba import njit

CAP = -1
WALL = -2
MAXV = 512  # vertex buffer of a polygon, grown per call when the wall needs more tangent lines


@njit(cache=True)
def _clip(px, pz, pl, n, wx, wz, c, label, qx, qz, ql, f):
    """Clip polygon (px, pz, pl)[:n] to {u : u.w <= c}; result in (qx, qz, ql).

    Returns the new vertex count, or -1 when the polygon lies inside already.
    """
    fmax = -np.inf
    for k in range(n):
        fk = px[k] * wx + pz[k] * wz - c
        f[k] = fk
        if fk > fmax:
            fmax = fk
    if fmax <= 0.0:
        return -1
    m = 0
    for k in range(n):
        k1 = k + 1
        if k1 == n:
            k1 = 0
        fa = f[k]
        fb = f[k1]
        if fa <= 0.0:
            qx[m] = px[k]
            qz[m] = pz[k]
            ql[m] = pl[k]
            m += 1
            if fb > 0.0:
                t = fa / (fa - fb)
                qx[m] = px[k] + t * (px[k1] - px[k])
                qz[m] = pz[k] + t * (pz[k1] - pz[k])
                ql[m] = label
                m += 1
        elif fb <= 0.0:
            t = fa / (fa - fb)
            qx[m] = px[k] + t * (px[k1] - px[k])
            qz[m] = pz[k] + t * (pz[k1] - pz[k])
            ql[m] = pl[k]
            m += 1
        if m >= qx.shape[0] - 1:
            raise ValueError("Voronoi polygon exceeds its vertex buffer")
    return m


@njit(cache=True)
def _apply(px, pz, pl, n, wx, wz, c, label, qx, qz, ql, f):
    """Clip in place; returns the new vertex count."""
    m = _clip(px, pz, pl, n, wx, wz, c, label, qx, qz, ql, f)
    if m < 0:
        return n
    for k in range(m):
        px[k] = qx[k]
        pz[k] = qz[k]
        pl[k] = ql[k]
    return m


@njit(cache=True)
def _r2max(px, pz, n):
    r2 = 0.0
    for k in range(n):
        v = px[k] * px[k] + pz[k] * pz[k]
        if v > r2:
            r2 = v
    return r2


@njit(cache=True)
def _piece(sx, sz, ex, ez, r, inside):
    cr = sx * ez - sz * ex
    if inside:
        return 0.5 * cr
    return 0.5 * r * r * np.arctan2(cr, sx * ex + sz * ez)


@njit(cache=True)
def _segment_disk_area(ax, az, bx, bz, r):
    """Signed area of triangle (0, a, b) intersected with the disk |u| <= r.

    The segment a-b meets the circle at t1 <= t2; the part between them is inside
    (a triangle from the origin), the rest outside (a circular sector).
    """
    dx = bx - ax
    dz = bz - az
    aa = dx * dx + dz * dz
    if aa == 0.0:
        return 0.0
    bb = ax * dx + az * dz
    cc = ax * ax + az * az - r * r
    disc = bb * bb - aa * cc
    if disc <= 0.0:
        return _piece(ax, az, bx, bz, r, False)
    sq = np.sqrt(disc)
    t1 = min(max((-bb - sq) / aa, 0.0), 1.0)
    t2 = min(max((-bb + sq) / aa, 0.0), 1.0)
    p1x = ax + t1 * dx
    p1z = az + t1 * dz
    p2x = ax + t2 * dx
    p2z = az + t2 * dz
    return (_piece(ax, az, p1x, p1z, r, False) + _piece(p1x, p1z, p2x, p2z, r, True)
            + _piece(p2x, p2z, bx, bz, r, False))


@njit(cache=True)
def _wrap(a):
    while a > np.pi:
        a -= 2.0 * np.pi
    while a <= -np.pi:
        a += 2.0 * np.pi
    return a


# -- the seeds' cell list and their bisectors: shared by the drum's kernel and the other walls' --------

@njit(cache=True)
def _seed_bins(x, z, h):
    """Cell list of the seeds: (nbx, nbz, bin_of, start, items), bins of side h from the seeds' minimum."""
    n_seeds = x.shape[0]
    xmin = x[0]
    xmax = x[0]
    zmin = z[0]
    zmax = z[0]
    for i in range(n_seeds):
        xmin = min(xmin, x[i])
        xmax = max(xmax, x[i])
        zmin = min(zmin, z[i])
        zmax = max(zmax, z[i])
    nbx = int((xmax - xmin) / h) + 1
    nbz = int((zmax - zmin) / h) + 1
    nbins = nbx * nbz
    bin_of = np.empty(n_seeds, np.int64)
    start = np.zeros(nbins + 1, np.int64)
    for i in range(n_seeds):
        bi = min(int((x[i] - xmin) / h), nbx - 1)
        bj = min(int((z[i] - zmin) / h), nbz - 1)
        b = bj * nbx + bi
        bin_of[i] = b
        start[b + 1] += 1
    for b in range(nbins):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    items = np.empty(n_seeds, np.int64)
    for i in range(n_seeds):
        b = bin_of[i]
        items[fill[b]] = i
        fill[b] += 1
    return nbx, nbz, bin_of, start, items


@njit(cache=True)
def _clip_by_seeds(i, x, z, h, nbx, nbz, bin_of, start, items, px, pz, pl, n, qx, qz, ql, f, cand, cand_d2):
    """Clip the polygon of seed i by the bisector of every seed that can still cut it: the 3 x 3
    bins nearest first, then rings of bins until every untested seed lies farther than twice the
    polygon's farthest vertex.  Returns the vertex count."""
    xi = x[i]
    zi = z[i]
    r2max = _r2max(px, pz, n)
    b = bin_of[i]
    bi = b % nbx
    bj = b // nbx
    nc = 0
    for jj in range(max(bj - 1, 0), min(bj + 2, nbz)):
        for ii in range(max(bi - 1, 0), min(bi + 2, nbx)):
            bb = jj * nbx + ii
            for s in range(start[bb], start[bb + 1]):
                j = items[s]
                if j == i:
                    continue
                dx = x[j] - xi
                dz = z[j] - zi
                d2 = dx * dx + dz * dz
                if d2 == 0.0:
                    continue
                k = nc
                while k > 0 and cand_d2[k - 1] > d2:
                    cand_d2[k] = cand_d2[k - 1]
                    cand[k] = cand[k - 1]
                    k -= 1
                cand_d2[k] = d2
                cand[k] = j
                nc += 1
    for s in range(nc):
        d2 = cand_d2[s]
        if d2 >= 4.0 * r2max:
            break
        j = cand[s]
        n = _apply(px, pz, pl, n, x[j] - xi, z[j] - zi, 0.5 * d2, j, qx, qz, ql, f)
        r2max = _r2max(px, pz, n)
    big = max(nbx, nbz) + 1
    ring = 1
    while 4.0 * r2max > (ring * h) * (ring * h):
        ring += 1
        j0 = bj - ring
        j1 = bj + ring
        i0 = bi - ring
        i1 = bi + ring
        if ring > big or (i0 < 0 and j0 < 0 and i1 >= nbx and j1 >= nbz):
            break
        for jj in range(max(j0, 0), min(j1 + 1, nbz)):
            edge_row = jj == j0 or jj == j1
            ii = max(i0, 0)
            while ii < min(i1 + 1, nbx):
                if not edge_row and ii != i0 and ii != i1:
                    ii = i1  # interior of the ring's row: jump to the right edge
                    continue
                bb = jj * nbx + ii
                for s in range(start[bb], start[bb + 1]):
                    j = items[s]
                    dx = x[j] - xi
                    dz = z[j] - zi
                    d2 = dx * dx + dz * dz
                    if d2 == 0.0 or d2 >= 4.0 * r2max:
                        continue
                    n = _apply(px, pz, pl, n, dx, dz, 0.5 * d2, j, qx, qz, ql, f)
                    r2max = _r2max(px, pz, n)
                ii += 1
    return n


@njit(cache=True)
def voronoi_kernel(x, z, vx, vz, cx, cz, radius, cap, h, wall_dphi,
                   area, circulation, interior):
    """Bounded Voronoi cell of every bead.

    x, z       : (N,) bead centres
    vx, vz     : (N,) velocities used for the circulation
    cx, cz     : drum centre; radius : drum radius
    cap        : cap radius about each bead (free-surface / dilute cap)
    h          : cell-list bin size
    wall_dphi  : angular step of the tangent lines approximating the wall
    area       : out (N,) area of cell ∩ drum ∩ disk(bead, cap); NaN for a
                 bead whose centre is outside the drum
    circulation: out (N,) clockwise circulation sum_j c_j . s_j around the
                 cell dilated by 2 (NaN unless interior)
    interior   : out (N,) True where every edge is a bisector with a real
                 neighbour and the cell lies within ``cap`` of its bead
    """
    n_beads = x.shape[0]
    nbx, nbz, bin_of, start, items = _seed_bins(x, z, h)

    # a polygon has at most 4 cap corners, one edge per neighbour and one per wall tangent line
    # (2 pi / wall_dphi of them around the whole drum), each clip adding at most one vertex
    maxv = max(MAXV, int(2.0 * np.pi / wall_dphi) + 2 * n_beads + 16)
    px = np.empty(maxv)
    pz = np.empty(maxv)
    pl = np.empty(maxv, np.int64)
    qx = np.empty(maxv)
    qz = np.empty(maxv)
    ql = np.empty(maxv, np.int64)
    f = np.empty(maxv)
    cand = np.empty(n_beads, np.int64)
    cand_d2 = np.empty(n_beads)
    r2cap = cap * cap

    for i in range(n_beads):
        xi = x[i]
        zi = z[i]
        dxc = xi - cx
        dzc = zi - cz
        rc2 = dxc * dxc + dzc * dzc
        if not rc2 < radius * radius:
            area[i] = np.nan
            circulation[i] = np.nan
            interior[i] = False
            continue
        px[0] = -cap
        pz[0] = -cap
        px[1] = cap
        pz[1] = -cap
        px[2] = cap
        pz[2] = cap
        px[3] = -cap
        pz[3] = cap
        for k in range(4):
            pl[k] = CAP
        n = 4
        # the neighbours' bisectors, nearest first, until none left can cut the cell
        n = _clip_by_seeds(i, x, z, h, nbx, nbz, bin_of, start, items, px, pz, pl, n, qx, qz, ql, f, cand, cand_d2)
        r2max = _r2max(px, pz, n)

        # drum wall: tangent half-planes over the cell's angular extent
        outside = False
        for k in range(n):
            ux = xi + px[k] - cx
            uz = zi + pz[k] - cz
            if ux * ux + uz * uz > radius * radius:
                outside = True
                break
        if outside:
            phib = np.arctan2(dzc, dxc)
            if rc2 > 4.0 * r2max:
                dmin = np.inf
                dmax = -np.inf
                for k in range(n):
                    a = _wrap(np.arctan2(zi + pz[k] - cz, xi + px[k] - cx) - phib)
                    if a < dmin:
                        dmin = a
                    if a > dmax:
                        dmax = a
            else:
                dmin = -np.pi
                dmax = np.pi
            nl = int(np.ceil((dmax - dmin) / wall_dphi))
            if nl < 1:
                nl = 1
            for m in range(nl + 1):
                phi = phib + dmin + (dmax - dmin) * m / nl
                nx_ = np.cos(phi)
                nz_ = np.sin(phi)
                c = radius - (dxc * nx_ + dzc * nz_)
                n = _apply(px, pz, pl, n, nx_, nz_, c, WALL, qx, qz, ql, f)
            r2max = _r2max(px, pz, n)

        inner = r2max <= r2cap
        if inner:
            for k in range(n):
                if pl[k] < 0:
                    inner = False
                    break
        interior[i] = inner
        if inner:
            a2 = 0.0
            gam = 0.0
            for k in range(n):
                k1 = k + 1
                if k1 == n:
                    k1 = 0
                a2 += px[k] * pz[k1] - pz[k] * px[k1]
                j = pl[k]
                gam += vx[j] * (px[k1] - px[k]) + vz[j] * (pz[k1] - pz[k])
            area[i] = 0.5 * a2
            # dilated edges are 2x; clockwise sense is minus the CCW sum
            circulation[i] = -2.0 * gam
        else:
            a = 0.0
            for k in range(n):
                k1 = k + 1
                if k1 == n:
                    k1 = 0
                a += _segment_disk_area(px[k], pz[k], px[k1], pz[k1], cap)
            area[i] = a
            circulation[i] = np.nan


# -- walls of other geometries: segment half-planes, periodic images and glued beads as seeds -------

@njit(cache=True)
def walls_voronoi_kernel(x, z, vx, vz, n_cells, seg, cap, h, area, circulation, interior):
    """Bounded Voronoi cells of the first ``n_cells`` seeds, clipped by segment half-planes.

    x, z, vx, vz : (M,) all seeds: the beads (first n_cells), then those whose cells are not wanted
                   (periodic images, glued beads), with the velocities used for the circulation
    seg          : (S, 4) segments p0x, p0z, p1x, p1z, the beads on their left; a segment clips only
                   the beads that project into its span (0 <= t <= 1 along p0 -> p1), so that a gap
                   between segments (the silo's outlet) stays open
    cap, h       : cap radius about each bead; cell-list bin size
    area, circulation, interior : out (n_cells,) as for :func:`voronoi_kernel`; a bead on the wrong
                   side of a segment it projects into (outside the geometry) gets NaN, NaN, False
    """
    n_seeds = x.shape[0]
    nbx, nbz, bin_of, start, items = _seed_bins(x, z, h)
    maxv = max(MAXV, 2 * n_seeds + seg.shape[0] + 16)
    px = np.empty(maxv)
    pz = np.empty(maxv)
    pl = np.empty(maxv, np.int64)
    qx = np.empty(maxv)
    qz = np.empty(maxv)
    ql = np.empty(maxv, np.int64)
    f = np.empty(maxv)
    cand = np.empty(n_seeds, np.int64)
    cand_d2 = np.empty(n_seeds)
    r2cap = cap * cap
    for i in range(n_cells):
        xi = x[i]
        zi = z[i]
        px[0] = -cap
        pz[0] = -cap
        px[1] = cap
        pz[1] = -cap
        px[2] = cap
        pz[2] = cap
        px[3] = -cap
        pz[3] = cap
        for k in range(4):
            pl[k] = CAP
        n = 4
        outside = False
        for s in range(seg.shape[0]):
            ex = seg[s, 2] - seg[s, 0]
            ez = seg[s, 3] - seg[s, 1]
            l2 = ex * ex + ez * ez
            rx = xi - seg[s, 0]
            rz = zi - seg[s, 1]
            t = (rx * ex + rz * ez) / l2
            if t < 0.0 or t > 1.0:
                continue
            ln = np.sqrt(l2)
            nx_ = -ez / ln
            nz_ = ex / ln
            c = rx * nx_ + rz * nz_  # distance of the bead from the wall, > 0 on the beads' side
            if not c > 0.0:
                outside = True
                break
            n = _apply(px, pz, pl, n, -nx_, -nz_, c, WALL, qx, qz, ql, f)
        if outside:
            area[i] = np.nan
            circulation[i] = np.nan
            interior[i] = False
            continue
        n = _clip_by_seeds(i, x, z, h, nbx, nbz, bin_of, start, items, px, pz, pl, n, qx, qz, ql, f,
                           cand, cand_d2)
        r2max = _r2max(px, pz, n)
        inner = r2max <= r2cap
        if inner:
            for k in range(n):
                if pl[k] < 0:
                    inner = False
                    break
        interior[i] = inner
        if inner:
            a2 = 0.0
            gam = 0.0
            for k in range(n):
                k1 = k + 1
                if k1 == n:
                    k1 = 0
                a2 += px[k] * pz[k1] - pz[k] * px[k1]
                j = pl[k]
                gam += vx[j] * (px[k1] - px[k]) + vz[j] * (pz[k1] - pz[k])
            area[i] = 0.5 * a2
            circulation[i] = -2.0 * gam  # dilated edges are 2x; clockwise is minus the CCW sum
        else:
            a = 0.0
            for k in range(n):
                k1 = k + 1
                if k1 == n:
                    k1 = 0
                a += _segment_disk_area(px[k], pz[k], px[k1], pz[k1], cap)
            area[i] = a
            circulation[i] = np.nan
