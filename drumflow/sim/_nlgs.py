"""Numba kernels: one Moreau-Jean step with a nonlinear Gauss-Seidel contact solve.

Conventions (SPEC section 4).  For a contact between bead i and body j (a
bead, or the wall when j = -1), n points from j to i, t is n turned by +90
degrees, and the impulse P = Pn n + Pt t acts on i (and -P on j).  The local
relative velocity of the contact points is

    u_n = (v_i - v_j) . n
    u_t = (v_i - v_j) . t - r_i w_i - r_j w_j        (bead-bead)
    u_t = v_i . t - r_i w_i - V_wall . t              (bead-wall)

so that an impulse changes (u_n, u_t) through the diagonal Delassus block
W_nn = 1/m_i + 1/m_j, W_tt = W_nn + r_i^2/I_i + r_j^2/I_j.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._detect import WALL, detect_contacts, warm_start


@njit(cache=True)
def _apply(i, j, nxc, nzc, dpn, dpt, r, inv_m, inv_I, v, w):
    """Add the impulse change (dpn, dpt) to the velocities of i (and -it to j)."""
    tx = -nzc
    tz = nxc
    px = dpn * nxc + dpt * tx
    pz = dpn * nzc + dpt * tz
    v[i, 0] += inv_m[i] * px
    v[i, 1] += inv_m[i] * pz
    w[i] -= r[i] * inv_I[i] * dpt
    if j != WALL:
        v[j, 0] -= inv_m[j] * px
        v[j, 1] -= inv_m[j] * pz
        w[j] -= r[j] * inv_I[j] * dpt


@njit(cache=True)
def _local_velocity(i, j, nxc, nzc, wut, r, v, w):
    tx = -nzc
    tz = nxc
    if j != WALL:
        dvx = v[i, 0] - v[j, 0]
        dvz = v[i, 1] - v[j, 1]
        un = dvx * nxc + dvz * nzc
        ut = dvx * tx + dvz * tz - r[i] * w[i] - r[j] * w[j]
    else:
        un = v[i, 0] * nxc + v[i, 1] * nzc
        ut = v[i, 0] * tx + v[i, 1] * tz - r[i] * w[i] - wut
    return un, ut


@njit(cache=True)
def assemble(ci, cj, nx, nz, gap, x_m, v0, vfree, w0, r, inv_m, inv_I,
             cx, cz, omega, h, theta, e_bead, e_wall, mu_bead, mu_wall,
             wnn_inv, wtt_inv, mu, target, wut, active):
    """Per-contact constants of the step.

    A contact is predicted closed when its gap at the intermediate
    configuration, carried on by the free velocity over h*theta, closes
    (gap + h theta u_n,free <= 0): its target is the Newton law
    u_n+ >= -e u_n- (u_n- at the start of the step, only when approaching).
    Any other contact in the list keeps u_n+ >= -gap/(h theta): it gets an
    impulse only if its gap would otherwise close within the step.
    Returns the number of contacts predicted closed.
    """
    nc = ci.shape[0]
    n_active = 0
    for c in range(nc):
        i = ci[c]
        j = cj[c]
        nxc = nx[c]
        nzc = nz[c]
        if j == WALL:
            dx = x_m[i, 0] - cx
            dz = x_m[i, 1] - cz
            rad = np.sqrt(dx * dx + dz * dz) + r[i]
            # wall velocity omega x (p - c) projected on t = perp(n): -omega |p - c|
            wut[c] = -omega * rad
            wnn = inv_m[i]
            wtt = wnn + r[i] * r[i] * inv_I[i]
            e = e_wall
            mu[c] = mu_wall
        else:
            wut[c] = 0.0
            wnn = inv_m[i] + inv_m[j]
            wtt = wnn + r[i] * r[i] * inv_I[i] + r[j] * r[j] * inv_I[j]
            e = e_bead
            mu[c] = mu_bead
        wnn_inv[c] = 1.0 / wnn
        wtt_inv[c] = 1.0 / wtt
        un_minus, _ = _local_velocity(i, j, nxc, nzc, wut[c], r, v0, w0)
        un_free, _ = _local_velocity(i, j, nxc, nzc, wut[c], r, vfree, w0)
        if gap[c] + h * theta * un_free <= 0.0 or gap[c] <= 0.0:
            # predicted to touch within the step: Newton's impact law
            target[c] = -e * un_minus if un_minus < 0.0 else 0.0
            active[c] = 1
            n_active += 1
        else:
            # predicted open: a guard that only stops the gap closing by the
            # end of the step (u_n+ >= -gap / (h theta)), in case the impulses
            # of other contacts push the bodies together
            target[c] = -gap[c] / (h * theta)
            active[c] = 1
    return n_active


@njit(cache=True)
def nlgs(ci, cj, nx, nz, active, wnn_inv, wtt_inv, mu, target, wut,
         r, inv_m, inv_I, v, w, pn, pt, tol, max_it, relax):
    """Nonlinear Gauss-Seidel sweeps over the contacts, in list order.

    Each contact's 2x2 problem is solved exactly (diagonal Delassus block):
    Pn = max(0, Pn - (u_n - target)/W_nn), then Pt = Pt - u_t/W_tt clamped to
    [-mu Pn, mu Pn]; the two bodies' velocities are updated at once.
    Convergence: sqrt(sum |dP|^2 / sum |P|^2) over active contacts < tol.
    Returns (iterations, final norm).
    """
    nc = ci.shape[0]
    # impulses already held (warm start) enter the velocities first
    for c in range(nc):
        if active[c] == 0:
            pn[c] = 0.0
            pt[c] = 0.0
        elif pn[c] != 0.0 or pt[c] != 0.0:
            _apply(ci[c], cj[c], nx[c], nz[c], pn[c], pt[c], r, inv_m, inv_I, v, w)
    err = 0.0
    it = 0
    for it in range(1, max_it + 1):
        num = 0.0
        den = 0.0
        for c in range(nc):
            if active[c] == 0:
                continue
            i = ci[c]
            j = cj[c]
            nxc = nx[c]
            nzc = nz[c]
            un, ut = _local_velocity(i, j, nxc, nzc, wut[c], r, v, w)
            pn_old = pn[c]
            pt_old = pt[c]
            pn_new = pn_old - relax * (un - target[c]) * wnn_inv[c]
            if pn_new < 0.0:
                pn_new = 0.0
            pt_new = pt_old - relax * ut * wtt_inv[c]
            lim = mu[c] * pn_new
            if pt_new > lim:
                pt_new = lim
            elif pt_new < -lim:
                pt_new = -lim
            dpn = pn_new - pn_old
            dpt = pt_new - pt_old
            if dpn != 0.0 or dpt != 0.0:
                _apply(i, j, nxc, nzc, dpn, dpt, r, inv_m, inv_I, v, w)
            pn[c] = pn_new
            pt[c] = pt_new
            num += dpn * dpn + dpt * dpt
            den += pn_new * pn_new + pt_new * pt_new
        if den > 0.0:
            err = np.sqrt(num / den)
        else:
            err = 0.0
        if err < tol:
            break
    return it, err


@njit(cache=True)
def step(x, v, w, r, inv_m, inv_I, gx, gz, cx, cz, R, omega,
         h, theta, e_bead, e_wall, mu_bead, mu_wall, alert, cell,
         tol, max_it, relax, prev_i, prev_j, prev_pn, prev_pt, stats):
    """Advance (x, v, w) in place by one time step h.

    prev_* are the previous step's contacts (sorted) and impulses for the warm
    start.  Returns the new (ci, cj, pn, pt).  stats receives
    [iterations, final norm, contacts, active contacts, persisted,
    max overlap at the end of the step (m)].
    """
    n = x.shape[0]
    x_m = np.empty_like(x)
    v0 = v.copy()
    w0 = w.copy()
    for i in range(n):
        x_m[i, 0] = x[i, 0] + h * (1.0 - theta) * v[i, 0]
        x_m[i, 1] = x[i, 1] + h * (1.0 - theta) * v[i, 1]
        v[i, 0] += h * gx
        v[i, 1] += h * gz
    ci, cj, nx, nz, gap = detect_contacts(x_m, r, cx, cz, R, alert, cell)
    nc = ci.shape[0]
    pn = np.empty(nc)
    pt = np.empty(nc)
    hits = warm_start(ci, cj, prev_i, prev_j, prev_pn, prev_pt, pn, pt)
    wnn_inv = np.empty(nc)
    wtt_inv = np.empty(nc)
    mu = np.empty(nc)
    target = np.empty(nc)
    wut = np.empty(nc)
    active = np.empty(nc, np.int8)
    n_active = assemble(ci, cj, nx, nz, gap, x_m, v0, v, w0, r, inv_m, inv_I,
                        cx, cz, omega, h, theta, e_bead, e_wall, mu_bead, mu_wall,
                        wnn_inv, wtt_inv, mu, target, wut, active)
    it, err = nlgs(ci, cj, nx, nz, active, wnn_inv, wtt_inv, mu, target, wut,
                   r, inv_m, inv_I, v, w, pn, pt, tol, max_it, relax)
    max_overlap = 0.0
    for c in range(nc):
        if active[c] == 1:
            un, _ = _local_velocity(ci[c], cj[c], nx[c], nz[c], wut[c], r, v, w)
            g_end = gap[c] + h * theta * un
            if -g_end > max_overlap:
                max_overlap = -g_end
    for i in range(n):
        x[i, 0] = x_m[i, 0] + h * theta * v[i, 0]
        x[i, 1] = x_m[i, 1] + h * theta * v[i, 1]
    stats[0] = it
    stats[1] = err
    stats[2] = nc
    stats[3] = n_active
    stats[4] = hits
    stats[5] = max_overlap
    return ci, cj, pn, pt
