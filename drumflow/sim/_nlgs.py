"""Numba kernels: Moreau-Jean steps with a nonlinear Gauss-Seidel contact solve.

Conventions (docs/method.md, "Simulation").  For a contact between bead i and body j (a
bead, or the wall, body N), n points from j to i, t is n turned by +90
degrees, and the impulse P = Pn n + Pt t acts on i (and -P on j).  The local
relative velocity of the contact points is

    u_n = (v_i - v_j) . n
    u_t = (v_i - v_j) . t - r_i w_i - r_j w_j - V_wall . t

(V_wall . t = -Omega |p - c| for the wall, 0 between beads), so an impulse
changes (u_n, u_t) through the diagonal Delassus block
W_nn = 1/m_i + 1/m_j, W_tt = W_nn + r_i^2/I_i + r_j^2/I_j.

Layout, chosen for the sweep's memory traffic (one cache line per contact,
one per body, no branch on the wall):
    bodies   V (N + 1, 3) = (v_x, v_z, w); row N is the wall (1/m = 1/I = r = 0)
    contacts C (nc, 9)    = (n_x, n_z, 1/W_nn, 1/W_tt, mu, target, V_wall.t, P_n, P_t)
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ._detect import candidate_pairs, filter_candidates, max_displacement, warm_start

NX, NZ, WNN_INV, WTT_INV, MU, TARGET, WUT, PN, PT = range(9)
N_COLS = 9


@njit(cache=True, fastmath=True)
def _relative_velocity(C, c, i, j, V, rb):
    nx = C[c, NX]
    nz = C[c, NZ]
    dvx = V[i, 0] - V[j, 0]
    dvz = V[i, 1] - V[j, 1]
    un = dvx * nx + dvz * nz
    ut = -dvx * nz + dvz * nx - rb[i] * V[i, 2] - rb[j] * V[j, 2] - C[c, WUT]
    return un, ut


@njit(cache=True, fastmath=True)
def _apply(C, c, i, j, dpn, dpt, V, rb, im, iI):
    """Add the impulse change (dpn, dpt) to bodies i and j (opposite signs)."""
    nx = C[c, NX]
    nz = C[c, NZ]
    px = dpn * nx - dpt * nz
    pz = dpn * nz + dpt * nx
    V[i, 0] += im[i] * px
    V[i, 1] += im[i] * pz
    V[i, 2] -= rb[i] * iI[i] * dpt
    V[j, 0] -= im[j] * px
    V[j, 1] -= im[j] * pz
    V[j, 2] -= rb[j] * iI[j] * dpt


@njit(cache=True, parallel=True)
def assemble(ci, cj, nx, nz, gap, x_m, V0, Vfree, rb, im, iI, cx, cz, omega, h, theta,
             e_bead, e_wall, mu_bead, mu_wall, restore, restore_free, C):
    """Fill the contact table C for one step; returns the number predicted closed.

    A contact predicted to close within the step (gap at the intermediate
    configuration + h theta u_n,free <= 0) gets Newton's law
    u_n+ >= -e u_n- (u_n- at the start of the step, only when approaching).
    Any other contact in the list keeps u_n+ >= -gap/(h theta): it gets an
    impulse only if its gap would otherwise close by the end of the step.
    restore > 0 (used only while settling) also asks a contact overlapping by
    more than restore_free (m) to separate at u_n+ >= -restore excess/(h theta),
    removing that fraction of the excess overlap per step.
    """
    nc = ci.shape[0]
    wall = V0.shape[0] - 1
    n_closed = 0
    for c in prange(nc):
        i = ci[c]
        j = cj[c]
        C[c, NX] = nx[c]
        C[c, NZ] = nz[c]
        if j == wall:
            dx = x_m[i, 0] - cx
            dz = x_m[i, 1] - cz
            C[c, WUT] = -omega * (np.sqrt(dx * dx + dz * dz) + rb[i])
            e = e_wall
            C[c, MU] = mu_wall
        else:
            C[c, WUT] = 0.0
            e = e_bead
            C[c, MU] = mu_bead
        wnn = im[i] + im[j]
        wtt = wnn + rb[i] * rb[i] * iI[i] + rb[j] * rb[j] * iI[j]
        C[c, WNN_INV] = 1.0 / wnn
        C[c, WTT_INV] = 1.0 / wtt
        un_minus, _ = _relative_velocity(C, c, i, j, V0, rb)
        un_free, _ = _relative_velocity(C, c, i, j, Vfree, rb)
        if gap[c] <= 0.0 or gap[c] + h * theta * un_free <= 0.0:
            C[c, TARGET] = -e * un_minus if un_minus < 0.0 else 0.0
            excess = gap[c] + restore_free
            if restore > 0.0 and excess < 0.0:
                C[c, TARGET] = max(C[c, TARGET], -restore * excess / (h * theta))
            n_closed += 1
        else:
            C[c, TARGET] = -gap[c] / (h * theta)
    return n_closed


@njit(cache=True, fastmath=True)
def _sweep(lo, hi, ci, cj, C, V, rb, im, iI, relax):
    """One Gauss-Seidel pass over contacts lo..hi-1; returns (sum |dP|^2, sum |P|^2).

    Each contact's 2x2 problem is solved exactly (diagonal Delassus block):
    Pn = max(0, Pn - (u_n - target)/W_nn), then Pt = Pt - u_t/W_tt clamped to
    [-mu Pn, mu Pn] (steps times ``relax``; 1 = plain Gauss-Seidel); both
    bodies' velocities are updated at once.
    """
    num = 0.0
    den = 0.0
    for c in range(lo, hi):
        i = ci[c]
        j = cj[c]
        un, ut = _relative_velocity(C, c, i, j, V, rb)
        pn_old = C[c, PN]
        pt_old = C[c, PT]
        pn_new = pn_old - relax * (un - C[c, TARGET]) * C[c, WNN_INV]
        if pn_new < 0.0:
            pn_new = 0.0
        pt_new = pt_old - relax * ut * C[c, WTT_INV]
        lim = C[c, MU] * pn_new
        pt_new = min(max(pt_new, -lim), lim)
        dpn = pn_new - pn_old
        dpt = pt_new - pt_old
        _apply(C, c, i, j, dpn, dpt, V, rb, im, iI)
        C[c, PN] = pn_new
        C[c, PT] = pt_new
        num += dpn * dpn + dpt * dpt
        den += pn_new * pn_new + pt_new * pt_new
    return num, den


@njit(cache=True, fastmath=True)
def nlgs(ci, cj, C, V, rb, im, iI, tol, max_it, relax):
    """Nonlinear Gauss-Seidel sweeps over all contacts, in list order (see :func:`_sweep`).

    The impulses already in C (warm start) must already be in V.
    Convergence: sqrt(sum |dP|^2 / sum |P|^2) < tol.  Returns (sweeps, final norm).
    """
    nc = ci.shape[0]
    err = 0.0
    it = 0
    for it in range(1, max_it + 1):
        num, den = _sweep(0, nc, ci, cj, C, V, rb, im, iI, relax)
        err = np.sqrt(num / den) if den > 0.0 else 0.0
        if err < tol:
            break
    return it, err


@njit(cache=True, parallel=True)
def nlgs_domains(starts, ci, cj, C, V, rb, im, iI, tol, max_it, relax):
    """NLGS with the contacts grouped by domain: contacts starts[k]..starts[k+1]-1
    of domain k (k < D) share no bead with another domain and are swept in
    parallel; the interface group (k = D, last) is swept after them.

    A sweep is therefore the Gauss-Seidel sweep of the ordering (domain 0, ...,
    domain D-1, interface), whatever the number of threads: results do not
    depend on it.  Returns (sweeps, final norm) as :func:`nlgs`.
    """
    n_dom = starts.shape[0] - 2
    part = np.zeros((n_dom + 1, 2))
    err = 0.0
    it = 0
    for it in range(1, max_it + 1):
        for k in prange(n_dom):
            num, den = _sweep(starts[k], starts[k + 1], ci, cj, C, V, rb, im, iI, relax)
            part[k, 0] = num
            part[k, 1] = den
        num, den = _sweep(starts[n_dom], starts[n_dom + 1], ci, cj, C, V, rb, im, iI, relax)
        part[n_dom, 0] = num
        part[n_dom, 1] = den
        num = 0.0
        den = 0.0
        for k in range(n_dom + 1):
            num += part[k, 0]
            den += part[k, 1]
        err = np.sqrt(num / den) if den > 0.0 else 0.0
        if err < tol:
            break
    return it, err


@njit(cache=True)
def domain_order(ci, cj, x_m, splits, wall):
    """Permutation grouping the contacts by domain (beads split at x = splits), interface last.

    Returns (perm, starts) with starts of length D + 2.
    """
    nc = ci.shape[0]
    n_dom = splits.shape[0] + 1
    group = np.empty(nc, np.int64)
    counts = np.zeros(n_dom + 2, np.int64)
    for c in range(nc):
        gi = np.searchsorted(splits, x_m[ci[c], 0])
        j = cj[c]
        if j == wall:
            g = gi
        else:
            gj = np.searchsorted(splits, x_m[j, 0])
            g = gi if gi == gj else n_dom
        group[c] = g
        counts[g + 1] += 1
    for g in range(n_dom + 1):
        counts[g + 1] += counts[g]
    starts = counts.copy()
    fill = counts[:-1].copy()
    perm = np.empty(nc, np.int64)
    for c in range(nc):
        g = group[c]
        perm[fill[g]] = c
        fill[g] += 1
    return perm, starts


@njit(cache=True, parallel=True)
def run_steps(n_steps, x, V, rb, im, iI, gx, gz, cx, cz, R, omega,
              h, theta, e_bead, e_wall, mu_bead, mu_wall, alert, cell,
              tol, max_it, relax, restore, restore_free, splits, prev_i, prev_j, prev_pn, prev_pt, stats,
              skin, cand_i, cand_j, x_build, cand_state):
    """Advance positions x (N, 2) and bodies V (N + 1, 3) in place by n_steps steps.

    prev_* are the contacts (sorted by (i, j)) and impulses of the step before,
    for the warm start.  splits (D - 1,) cut the beads into D domains along x
    for the parallel sweep (:func:`nlgs_domains`); empty: one serial sweep.
    Contacts come from a Verlet list: the candidate pairs (cand_i, cand_j)
    within alert + skin (m) of each other at the positions x_build, rebuilt
    (cell list) when cand_state[0] != 0 or a bead has moved by more than
    skin / 2 since; cand_state[1] counts the rebuilds.  Returns the last
    step's (ci, cj, pn, pt) and the candidates.  Row k of stats (n_steps, 8)
    receives [sweeps, final norm, contacts, contacts predicted closed,
    contacts persisted, max overlap at the end of the step (m), sum of the
    overlaps (m), number of overlapping contacts].
    """
    n = x.shape[0]
    x_m = np.empty_like(x)
    V0 = np.empty_like(V)
    ci = prev_i
    cj = prev_j
    pn_out = prev_pn
    pt_out = prev_pt
    for k in range(n_steps):
        V0[:, :] = V
        for i in prange(n):
            x_m[i, 0] = x[i, 0] + h * (1.0 - theta) * V[i, 0]
            x_m[i, 1] = x[i, 1] + h * (1.0 - theta) * V[i, 1]
            V[i, 0] += h * gx
            V[i, 1] += h * gz
        # Verlet list: candidates within alert + skin of each other at x_build stay valid
        # while every bead has moved less than skin / 2 from x_build
        if cand_state[0] != 0 or max_displacement(x_m, x_build) > 0.5 * skin:
            cand_i, cand_j = candidate_pairs(x_m, rb, cx, cz, R, alert + skin, cell + skin)
            x_build[:, :] = x_m
            cand_state[0] = 0
            cand_state[1] += 1
        ci, cj, nx, nz, gap = filter_candidates(x_m, rb, cx, cz, R, alert, cand_i, cand_j)
        nc = ci.shape[0]
        C = np.empty((nc, 9))
        pn = np.empty(nc)
        pt = np.empty(nc)
        hits = warm_start(ci, cj, prev_i, prev_j, prev_pn, prev_pt, pn, pt)
        n_closed = assemble(ci, cj, nx, nz, gap, x_m, V0, V, rb, im, iI, cx, cz, omega, h, theta,
                            e_bead, e_wall, mu_bead, mu_wall, restore, restore_free, C)
        for c in range(nc):
            C[c, PN] = pn[c]
            C[c, PT] = pt[c]
            if pn[c] != 0.0 or pt[c] != 0.0:
                _apply(C, c, ci[c], cj[c], pn[c], pt[c], V, rb, im, iI)
        if splits.shape[0] == 0:
            it, err = nlgs(ci, cj, C, V, rb, im, iI, tol, max_it, relax)
        else:
            perm, starts = domain_order(ci, cj, x_m, splits, n)
            Cp = np.empty_like(C)
            cip = np.empty_like(ci)
            cjp = np.empty_like(cj)
            for a in prange(nc):
                Cp[a, :] = C[perm[a], :]
                cip[a] = ci[perm[a]]
                cjp[a] = cj[perm[a]]
            it, err = nlgs_domains(starts, cip, cjp, Cp, V, rb, im, iI, tol, max_it, relax)
            for a in prange(nc):
                C[perm[a], :] = Cp[a, :]
        overlap = np.empty(nc)
        for c in prange(nc):
            un, _ = _relative_velocity(C, c, ci[c], cj[c], V, rb)
            overlap[c] = max(0.0, -(gap[c] + h * theta * un))
            pn[c] = C[c, PN]
            pt[c] = C[c, PT]
        # reductions in a fixed order: the statistics do not depend on the thread count
        max_overlap = 0.0
        sum_overlap = 0.0
        n_overlap = 0
        for c in range(nc):
            if overlap[c] > 0.0:
                sum_overlap += overlap[c]
                n_overlap += 1
                if overlap[c] > max_overlap:
                    max_overlap = overlap[c]
        for i in prange(n):
            x[i, 0] = x_m[i, 0] + h * theta * V[i, 0]
            x[i, 1] = x_m[i, 1] + h * theta * V[i, 1]
        stats[k, 0] = it
        stats[k, 1] = err
        stats[k, 2] = nc
        stats[k, 3] = n_closed
        stats[k, 4] = hits
        stats[k, 5] = max_overlap
        stats[k, 6] = sum_overlap
        stats[k, 7] = n_overlap
        prev_i = ci
        prev_j = cj
        prev_pn = pn
        prev_pt = pt
        pn_out = pn
        pt_out = pt
    return ci, cj, pn_out, pt_out, cand_i, cand_j
