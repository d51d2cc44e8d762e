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

from numba import njit

from ._detect import _U

XX, XZ, ZX, ZZ = range(4)
WALL_FX, WALL_FZ, WALL_TORQUE = range(3)


@njit(cache=True)
def add_contact_load(ci, cj, nx, nz, gap, pn, pt, x_m, rb, h, cx, cz, stress, wall):
    """Add one step's contacts (list order: the sums do not depend on the thread count) to ``stress``
    and ``wall``.  ci, cj, nx, nz, gap: the step's contacts (j >= N a wall); pn, pt their impulses
    (N s/m); x_m (N, 2) the intermediate positions (m); rb (N + W,) radii (m, 0 for the walls but
    glued beads); (cx, cz) the point the torque is taken about (m)."""
    n = x_m.shape[0]
    inv_h = 1.0 / h
    for c in range(ci.shape[0]):
        fn = pn[c] * inv_h
        ft = pt[c] * inv_h
        if fn == 0.0 and ft == 0.0:
            continue
        i = _U(ci[c])
        j = _U(cj[c])
        ex = nx[c]
        ez = nz[c]
        fx = fn * ex - ft * ez
        fz = fn * ez + ft * ex
        length = rb[i] + rb[j] + gap[c]
        lx = length * ex
        lz = length * ez
        if j >= _U(n):
            stress[i, XX] += fx * lx
            stress[i, XZ] += fx * lz
            stress[i, ZX] += fz * lx
            stress[i, ZZ] += fz * lz
            wall[WALL_FX] -= fx
            wall[WALL_FZ] -= fz
            px = x_m[i, 0] - lx - cx  # the contact point, from the drum centre
            pz = x_m[i, 1] - lz - cz
            wall[WALL_TORQUE] += px * (-fz) - pz * (-fx)
        else:
            for b in (i, j):
                stress[b, XX] += 0.5 * fx * lx
                stress[b, XZ] += 0.5 * fx * lz
                stress[b, ZX] += 0.5 * fz * lx
                stress[b, ZZ] += 0.5 * fz * lz
