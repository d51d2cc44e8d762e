"""Numba kernel: the contact forces of a step added to each bead's contact stress and to the walls' load.

A contact c between bead i and body j (a bead, or wall w, body N + w) carries the impulse
P = Pn n + Pt t on i over the step h, so the force f = P / h (N/m: 2D, per unit thickness) at the
intermediate positions of the step, where n and the gap were found.  Its branch vector is
l = (r_i + r_j + gap) n: x_i - x_j between beads (and to a glued bead), x_i - x_c from a flat
or curved wall's contact point x_c to the bead (r = 0 for those walls).  The contact's share of
the stress, f (x) l (N: Pa m^2), compression positive, goes half to each bead of a bead pair (the
tensor is the same seen from i and from j), whole to the bead of a wall contact (a glued bead is
a wall: it takes no share).  Summed over the beads of an area A and divided by A it is the
contact stress (Pa) of that area (docs/method.md, "Contact stress").  The walls receive -f at
x_c: their total force (N/m) and torque about the drum centre (N; the origin without a drum).

Layout: ``stress`` (N, 4) rows (xx, xz, zx, zz) of sum f_a l_b, ``wall`` (3,) = (F_x, F_z, torque);
both are sums over the steps, divided by the number of steps when a frame is recorded.
"""

from __future__ import annotations

from numba import njit, prange

from ._detect import _U, bead_block

XX, XZ, ZX, ZZ = range(4)
WALL_FX, WALL_FZ, WALL_TORQUE = range(3)


@njit(cache=True, inline="always")
def _bead_share(stress, b, half, fx, fz, lx, lz):
    """Add bead b's share (half of a bead pair's, or the whole of a wall contact's) of f (x) l."""
    if half:
        stress[b, XX] += 0.5 * fx * lx
        stress[b, XZ] += 0.5 * fx * lz
        stress[b, ZX] += 0.5 * fz * lx
        stress[b, ZZ] += 0.5 * fz * lz
    else:
        stress[b, XX] += fx * lx
        stress[b, XZ] += fx * lz
        stress[b, ZX] += fz * lx
        stress[b, ZZ] += fz * lz


@njit(cache=True, inline="always")
def _force_and_branch(c, i, j, nx, nz, gap, pn, pt, rb, inv_h):
    """(f_x, f_z, l_x, l_z) of contact c (bead i, body j)."""
    fn = pn[c] * inv_h
    ft = pt[c] * inv_h
    ex = nx[c]
    ez = nz[c]
    length = rb[i] + rb[j] + gap[c]
    return fn * ex - ft * ez, fn * ez + ft * ex, length * ex, length * ez


@njit(cache=True, inline="always")
def _load_block(p, parts, ci, cj, nx, nz, gap, pn, pt, rb, inv_h, stress, n):
    """Block p of :func:`add_contact_load`: its beads' shares, in list order."""
    b0, b1, a0, a1 = bead_block(ci, n, parts, p)
    for a in range(a0):  # contacts of the beads before, reaching these as bead j
        c = _U(a)
        j = cj[c]
        if j >= b0 and j < b1 and (pn[c] != 0.0 or pt[c] != 0.0):
            fx, fz, lx, lz = _force_and_branch(c, _U(ci[c]), _U(j), nx, nz, gap, pn, pt, rb, inv_h)
            _bead_share(stress, _U(j), True, fx, fz, lx, lz)
    for a in range(a0, a1):
        c = _U(a)
        if pn[c] == 0.0 and pt[c] == 0.0:
            continue
        i = _U(ci[c])
        j = _U(cj[c])
        fx, fz, lx, lz = _force_and_branch(c, i, j, nx, nz, gap, pn, pt, rb, inv_h)
        if j >= _U(n):
            _bead_share(stress, i, False, fx, fz, lx, lz)
        else:
            _bead_share(stress, i, True, fx, fz, lx, lz)
            if j < _U(b1):
                _bead_share(stress, j, True, fx, fz, lx, lz)


@njit(cache=True, parallel=True)
def add_contact_load(ci, cj, nx, nz, gap, pn, pt, x_m, rb, h, cx, cz, stress, wall, parts):
    """Add one step's contacts to ``stress`` and ``wall``.  ci, cj, nx, nz, gap: the step's contacts
    in list order (sorted by (i, j), j >= N a wall); pn, pt their impulses (N s/m); x_m (N, 2) the
    intermediate positions (m); rb (N + W,) radii (m, 0 for the walls but glued beads); (cx, cz) the
    point the torque is taken about (m).  Each bead's terms are added in list order, by ``parts``
    blocks of beads in parallel (:func:`drumflow.sim._detect.bead_block`: the contacts that reach a
    block's beads as bead j lie before the block's own; parts is the domain count, one block without
    a parallel region), the walls' in list order after them: the sums do not depend on the parts or
    the thread count."""
    n = x_m.shape[0]
    inv_h = 1.0 / h
    parts = max(1, min(parts, n))
    if parts == 1:
        _load_block(0, 1, ci, cj, nx, nz, gap, pn, pt, rb, inv_h, stress, n)
    else:
        for p in prange(parts):
            _load_block(p, parts, ci, cj, nx, nz, gap, pn, pt, rb, inv_h, stress, n)
    for a in range(ci.shape[0]):  # the walls' load, in list order
        c = _U(a)
        j = _U(cj[c])
        if j < _U(n) or (pn[c] == 0.0 and pt[c] == 0.0):
            continue
        i = _U(ci[c])
        fx, fz, lx, lz = _force_and_branch(c, i, j, nx, nz, gap, pn, pt, rb, inv_h)
        wall[WALL_FX] -= fx
        wall[WALL_FZ] -= fz
        px = x_m[i, 0] - lx - cx  # the contact point, from the drum centre
        pz = x_m[i, 1] - lz - cz
        wall[WALL_TORQUE] += px * (-fz) - pz * (-fx)
