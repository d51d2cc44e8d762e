"""Numba kernels: Moreau-Jean steps with a nonlinear Gauss-Seidel contact solve.

(One module of about 700 lines: the kernels of a step share the contact table's layout and the
records below, and run_steps calls them all.)

Conventions (docs/method.md, "Simulation").  For a contact between bead i and body j (a
bead, or wall w of the geometry's wall table, body N + w), n points from j to i, t is n turned
by +90 degrees, and the impulse P = Pn n + Pt t acts on i (and -P on j).  The local
relative velocity of the contact points is

    u_n = (v_i - v_j) . n
    u_t = (v_i - v_j) . t - r_i w_i - r_j w_j - V_wall . t

(V_wall . t = -Omega |p - c| for an arc turning at Omega, 0 for the static walls and between
beads), so an impulse
changes (u_n, u_t) through the diagonal Delassus block
W_nn = 1/m_i + 1/m_j, W_tt = W_nn + r_i^2/I_i + r_j^2/I_j.

Layout, chosen for the sweep's memory traffic (one cache line per contact,
one per body, no branch on the wall):
    bodies   V (N + W, 3) = (v_x, v_z, w); rows N.. the W walls (1/m = 1/I = 0; r = 0 but for
             a glued bead, whose radius enters the branch vector of the stress)
    contacts C (nc, 9)    = (n_x, n_z, 1/W_nn, 1/W_tt, mu, target, V_wall.t, P_n, P_t)
"""

from __future__ import annotations

import time
from collections import namedtuple
from dataclasses import dataclass, fields

import numpy as np
from llvmlite import ir
from numba import njit, objmode, prange, types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.extending import intrinsic, overload

from ._accelerate import begin, coefficient, extrapolation_scratch, group_beads, step_beads, step_velocities
from ._detect import (
    _ARC,
    _CHUNK,
    _DISK,
    _PER_BEAD,
    _U,
    bead_block,
    candidate_pairs_into,
    filter_into,
    verlet_holds,
    warm_start,
)
from ._packets import (
    LANES,
    build,
    nlgs_packets,
    packet_scratch,
    packet_starts,
    pad_velocities,
    put_back,
    unpad_velocities,
)
from ._stress import add_contact_load
from ._sweep_sums import (  # noqa: F401 (CRIT_IMPULSE: _nlgs.CRIT_*)
    CRIT_IMPULSE,
    CRIT_VELOCITY,
    SERIAL,
    end_phase,
    group_of,
    phase_schedule,
    phase_tasks,
    put_sums,
    put_sums3,
    stopping_measure,
)

# columns of the contact table C
NX, NZ, WNN_INV, WTT_INV, MU, TARGET, WUT, PN, PT = range(9)
N_COLS = 9

# columns of the per-step statistics row written by run_steps
(S_SWEEPS, S_RESIDUAL, S_CONTACTS, S_CLOSED, S_PERSISTED, S_MAX_OVERLAP, S_SUM_OVERLAP,
 S_N_OVERLAP) = range(8)
N_STATS = 8
STAT_NAMES = ("sweeps", "residual", "contacts", "closed", "persisted", "max_overlap_m",
              "sum_overlap_m", "n_overlap")


@dataclass
class PhaseTimes:
    """Wall time (s) of each phase of a step, summed over the steps run with StepParams.profile set.

    The kernels add into an array of N_PHASES slots, T_PREDICT... in this field order; the driver
    adds that array here (:meth:`add`)."""

    predict: float = 0.0             # start of the step: intermediate positions, free velocities
    verlet_rebuild: float = 0.0      # the displacement check, and the cell-list search when due
    contact_filter: float = 0.0      # the contacts among the Verlet candidates
    warm_start_match: float = 0.0    # the previous step's impulses of persisting contacts
    assembly: float = 0.0            # the contact table C
    warm_start_apply: float = 0.0    # the warm-start impulses into the velocities
    domain_order: float = 0.0        # the sweep order (domains, interface, stretches)
    reorder: float = 0.0             # the table copied into sweep order
    nlgs: float = 0.0                # the sweeps
    overlap_and_update: float = 0.0  # impulses back in list order, new positions, overlaps

    def add(self, seconds) -> None:
        """Add the kernels' timer array (N_PHASES,) of seconds, in field order."""
        for name, t in zip(PHASE_NAMES, seconds, strict=True):
            setattr(self, name, getattr(self, name) + float(t))


# phases of a step timed by run_steps when StepParams.profile is set: slots of its timer array
PHASE_NAMES = tuple(f.name for f in fields(PhaseTimes))
N_PHASES = len(PHASE_NAMES)
(T_PREDICT, T_VERLET, T_FILTER, T_WARM, T_ASSEMBLE, T_APPLY, T_ORDER, T_GATHER, T_NLGS,
 T_FINISH) = range(N_PHASES)

# stopping rules (SweepRule.criterion): CRIT_IMPULSE, CRIT_VELOCITY (._sweep_sums)

# sweep orders (StepParams.order)
ORDER_LIST = 0     # each domain's contacts in list order (bead index, then partner)
ORDER_GRAVITY = 1  # each domain's contacts from the top of the pile down (along gravity)

#: Scalars of a step; one record, so that no two floats can be swapped silently.
StepParams = namedtuple("StepParams", [
    "gx", "gz",            # gravity (m/s^2)
    "walls",               # the wall table (W, 7) of drumflow.geometry.Geometry.wall_table: wall w is body N + w
    "period",              # periodic length along x (m), 0 for none
    "grid",                # the cell list's (x0, z0, ncx, ncz, width) for spacing cell + skin (_detect.grid_of)
    "tcx", "tcz",          # the point the wall torque is taken about (m): the drum's centre
    "h", "theta",          # time step (s), theta-method parameter
    "e_bead", "e_wall",    # Newton restitution coefficients
    "mu_bead", "mu_wall",  # Coulomb friction coefficients
    "alert", "cell",       # alert distance (m), cell-list spacing (m)
    "nlgs",                # a SweepRule: how the NLGS sweeps and when it stops
    "restore", "restore_free",  # settling only: overlap fraction removed per step, overlap left (m)
    "skin",                # Verlet skin (m)
    "order",               # ORDER_LIST or ORDER_GRAVITY
    "interleave",          # K: each domain's sweep takes its contacts from K stretches in turn
    "min_stretch",         # ... but from no more stretches than leave each this many contacts
    "lanes",               # 1: the scalar sweep; 4: four contacts at a time (:mod:`._packets`)
    "coloured",            # 1: the interface cut by boundary, in two colours swept in parallel (group_phases)
    "profile",             # 1: accumulate the wall time of each phase in the timers array (T_*)
])
#: How the NLGS sweeps and when it stops (StepParams.nlgs).
SweepRule = namedtuple("SweepRule", [
    "tol", "max_it",       # tolerance of the stopping measure, sweep cap per step
    "criterion", "v_ref",  # CRIT_IMPULSE or CRIT_VELOCITY; the velocity scale (m/s) of the latter
    "relax",               # over-relaxation of the local solve (1 = plain Gauss-Seidel)
    "symmetric",           # 1: every second sweep runs backwards (symmetric Gauss-Seidel)
    "gamma_max",           # the extrapolation's step (when there is one): at most this many times the last change
    "two_ended",           # 1: phases of more than 2 groups shared out from both ends by 2 threads (the
                           # caller's thread count: numba's get_num_threads in a kernel stops its caching;
                           # the solver sets it for solver.interfaces = "coloured" only, so that the one-
                           # interface layout keeps the static schedule the packet fill relies on)
], defaults=(0,))
#: The beads as the kernels see them: x (N, 2) m; V (N + W, 3) = (v_x, v_z, w), rows N.. the W walls;
#: rb, im, iI (N + W,) radius (m), 1/m, 1/I; 1/m = 1/I = 0 for the walls, r = 0 but for glued beads.
Bodies = namedtuple("Bodies", ["x", "V", "rb", "im", "iI"])
#: A contact list sorted by (i, j), wall w as j = N + w, with its impulses (N s/m per unit thickness).
ContactList = namedtuple("ContactList", ["i", "j", "pn", "pt"])
#: Verlet list of candidate pairs built at positions x_build; state = [rebuild now, rebuilds so far].
Verlet = namedtuple("Verlet", ["cand_i", "cand_j", "x_build", "state"])
#: The contacts of a step as the filter finds them, in list order (sorted by (i, j), wall w as
#: j = N + w): unit normal (nx, nz) from j to i, gap (m) at the intermediate positions.
Contacts = namedtuple("Contacts", ["i", "j", "nx", "nz", "gap"])
#: The contact load summed over the steps (:mod:`._stress`): stress (N, 4) the beads' shares of f (x) l
#: (N, rows xx, xz, zx, zz), wall (3,) the force (N/m) and torque (N) the beads exert on the wall.
Load = namedtuple("Load", ["stress", "wall"])
#: The contact table in sweep order: row a of C, i, j is contact perm[a] of the list.
SweepTable = namedtuple("SweepTable", ["perm", "C", "i", "j"])
#: The work arrays of run_steps, kept from one call to the next (fresh arrays of a few MB cost a
#: page fault per 4 kB page, about 2 us each on the 2-core virtual machine of docs/results/performance.md
#: 3m: some 3 ms per call of 50 steps of the paper drum): the filter's (:data:`FilterScratch`), the two contact buffers
#: (:data:`ContactList`) the steps alternate between, the step's (:data:`StepScratch`), the
#: extrapolation's (or None), the packets (._packets.Packets), the padded velocities V4, and the
#: per-bead x_m, V0, dom and the candidate search's part.  Grown by run_steps when too small.
Workspace = namedtuple("Workspace", ["filt", "fill", "spare", "work", "ext", "packets", "V4", "x_m", "V0", "dom",
                                     "part"])
#: Work arrays of the contact filter for up to cap candidate pairs: its scratch (gap_all, nx_all,
#: nz_all) and its output beside the pairs (nx, nz, gap).
FilterScratch = namedtuple("FilterScratch", ["gap_all", "nx_all", "nz_all", "nx", "nz", "gap"])
#: Work arrays of a step for up to cap contacts: the table C, its sweep-ordered copy (C_sweep,
#: i_sweep, j_sweep) and permutation, each contact's group, the overlaps at the end of the step.
StepScratch = namedtuple("StepScratch", ["C", "C_sweep", "i_sweep", "j_sweep", "perm", "group", "overlap"])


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
def assemble(found, x_m, V0, bodies, p, C):
    """Fill the contact table C for one step; returns the number predicted closed.

    found: the step's :data:`Contacts`; x_m (N, 2) the intermediate positions (m); V0 the
    velocities at the start of the step, bodies.V the free ones (:func:`predict`); p: the
    :data:`StepParams` (walls, h, theta, materials, restore).  Arcs move at their omega; the
    other walls are static; a glued bead (DISK) has the beads' restitution and friction, the
    other walls the wall's.

    A contact predicted to close within the step (gap at the intermediate
    configuration + h theta u_n,free <= 0) gets Newton's law
    u_n+ >= -e u_n- (u_n- at the start of the step, only when approaching).
    Any other contact in the list keeps u_n+ >= -gap/(h theta): it gets an
    impulse only if its gap would otherwise close by the end of the step.
    restore > 0 (used only while settling) also asks a contact overlapping by
    more than restore_free (m) to separate at u_n+ >= -restore excess/(h theta),
    removing that fraction of the excess overlap per step.
    """
    ci, cj, nx, nz, gap = found.i, found.j, found.nx, found.nz, found.gap
    Vfree, rb, im, iI = bodies.V, bodies.rb, bodies.im, bodies.iI
    walls, h, theta = p.walls, p.h, p.theta
    e_bead, e_wall, mu_bead, mu_wall = p.e_bead, p.e_wall, p.mu_bead, p.mu_wall
    restore, restore_free = p.restore, p.restore_free
    nc = ci.shape[0]
    n = _U(x_m.shape[0])
    n_closed = 0
    for c in prange(nc):
        i = _U(ci[c])
        j = _U(cj[c])
        C[c, NX] = nx[c]
        C[c, NZ] = nz[c]
        if j >= n:
            w = j - n
            kind = int(walls[w, 0])
            if kind == _ARC:
                dx = x_m[i, 0] - walls[w, 1]
                dz = x_m[i, 1] - walls[w, 2]
                C[c, WUT] = -walls[w, 6] * (np.sqrt(dx * dx + dz * dz) + rb[i])
            else:
                C[c, WUT] = 0.0
            if kind == _DISK:
                e = e_bead
                C[c, MU] = mu_bead
            else:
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


@njit(cache=True, fastmath=True, inline="always")
def _local_solve(c, ci, cj, C, V, rb, im, iI, relax):
    """Solve contact c's 2x2 problem exactly (diagonal Delassus block) and apply it.

    Pn = max(0, Pn - (u_n - target)/W_nn), then Pt = Pt - u_t/W_tt clamped to
    [-mu Pn, mu Pn] (steps times ``relax``; 1 = plain Gauss-Seidel); both bodies'
    velocities are updated at once.  Returns (dPn, dPt, Pn, Pt) of the contact.
    """
    return _local_solve_from(c, C[c, PN], C[c, PT], ci, cj, C, V, rb, im, iI, relax)


@njit(cache=True, fastmath=True, inline="always")
def _local_solve_from(c, pn_old, pt_old, ci, cj, C, V, rb, im, iI, relax):
    """:func:`_local_solve` from the impulses (pn_old, pt_old) instead of those in C (the velocities
    V must be those of these impulses); the result goes to C."""
    i = _U(ci[c])
    j = _U(cj[c])
    un, ut = _relative_velocity(C, c, i, j, V, rb)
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
    return dpn, dpt, pn_new, pt_new


@njit(cache=True, fastmath=True)
def _sweep(lo, hi, backward, ci, cj, C, V, rb, im, iI, relax):
    """One Gauss-Seidel pass (:func:`_local_solve`) over contacts lo..hi-1, backwards
    if ``backward``; returns (sum |dP|^2, sum |P|^2, 0)."""
    num = 0.0
    den = 0.0
    if backward:
        for a in range(hi - lo):
            dpn, dpt, pn, pt = _local_solve(_U(hi - 1 - a), ci, cj, C, V, rb, im, iI, relax)
            num += dpn * dpn + dpt * dpt
            den += pn * pn + pt * pt
    else:
        for a in range(hi - lo):
            dpn, dpt, pn, pt = _local_solve(_U(lo + a), ci, cj, C, V, rb, im, iI, relax)
            num += dpn * dpn + dpt * dpt
            den += pn * pn + pt * pt
    return num, den, 0.0


@njit(cache=True, fastmath=True)
def _sweep_velocity(lo, hi, backward, ci, cj, C, V, rb, im, iI, relax):
    """:func:`_sweep` that also sums |du|^2, du = (W_nn dPn, W_tt dPt) the change of each
    contact's relative velocity (a separate loop: the two divisions would slow the other)."""
    num = 0.0
    den = 0.0
    dv = 0.0
    step = -1 if backward else 1
    first = hi - 1 if backward else lo
    for a in range(hi - lo):
        c = _U(first + step * a)
        dpn, dpt, pn, pt = _local_solve(c, ci, cj, C, V, rb, im, iI, relax)
        num += dpn * dpn + dpt * dpt
        den += pn * pn + pt * pt
        dun = dpn / C[c, WNN_INV]
        dut = dpt / C[c, WTT_INV]
        dv += dun * dun + dut * dut
    return num, den, dv


@njit(cache=True, inline="always")
def _sweep_any(lo, hi, backward, ci, cj, C, V, rb, im, iI, relax, velocity):
    """:func:`_sweep_velocity` when ``velocity``, else :func:`_sweep`."""
    if velocity:
        return _sweep_velocity(lo, hi, backward, ci, cj, C, V, rb, im, iI, relax)
    return _sweep(lo, hi, backward, ci, cj, C, V, rb, im, iI, relax)


@njit(cache=True, fastmath=True)
def _sweep_extrapolated(lo, hi, backward, ci, cj, C, V, rb, im, iI, relax, velocity, gamma, fd):
    """:func:`_sweep_velocity` (with ``velocity``; else without its sum) that starts each contact from
    its impulse stepped by gamma along D (fd[:, 2:]), the change between the last two sweeps' results
    (the velocities V must already have taken that step: :mod:`._accelerate`), and records the new f
    (fd[:, :2], this sweep's change) and D.  Returns (num, den, dv) and the sums of gamma's coefficient,
    (f - f_before) . f and |f - f_before|^2."""
    num = 0.0
    den = 0.0
    dv = 0.0
    sa = 0.0
    sb = 0.0
    step = -1 if backward else 1
    first = hi - 1 if backward else lo
    for a in range(hi - lo):
        c = _U(first + step * a)
        gn = C[c, PN]  # the last sweep's result, before the step
        gt = C[c, PT]
        dpn, dpt, pn_new, pt_new = _local_solve_from(c, gn - gamma * fd[c, 2], gt - gamma * fd[c, 3], ci, cj, C,
                                                     V, rb, im, iI, relax)
        en = dpn - fd[c, 0]
        et = dpt - fd[c, 1]
        sa += en * dpn + et * dpt
        sb += en * en + et * et
        fd[c, 0] = dpn
        fd[c, 1] = dpt
        fd[c, 2] = pn_new - gn
        fd[c, 3] = pt_new - gt
        num += dpn * dpn + dpt * dpt
        den += pn_new * pn_new + pt_new * pt_new
        if velocity:
            dun = dpn / C[c, WNN_INV]
            dut = dpt / C[c, WTT_INV]
            dv += dun * dun + dut * dut
    return num, den, dv, sa, sb


@njit(cache=True)
def _nlgs_serial_extrapolated(table, bodies, rule, ext):
    """:func:`nlgs_serial` with the extrapolation between sweeps (:mod:`._accelerate`)."""
    ci, cj, C = table.i, table.j, table.C
    V, rb, im, iI = bodies.V, bodies.rb, bodies.im, bodies.iI
    tol, max_it, relax, gamma_max = rule.tol, rule.max_it, rule.relax, rule.gamma_max
    symmetric, criterion, v_ref = rule.symmetric, rule.criterion, rule.v_ref
    nc = ci.shape[0]
    velocity = criterion == CRIT_VELOCITY
    fd = ext.fd
    begin(nc, V, ext)
    gamma = 0.0
    err = 0.0
    it = 0
    for it in range(1, max_it + 1):
        backward = symmetric != 0 and it % 2 == 0
        if it > 1:
            step_velocities(V, ext, gamma)
        num, den, dv, sa, sb = _sweep_extrapolated(0, nc, backward, ci, cj, C, V, rb, im, iI, relax, velocity, gamma,
                                                   fd)
        gamma = coefficient(sa, sb, gamma_max) if it > 1 else 0.0
        err = stopping_measure(num, den, dv, nc, criterion, v_ref)
        if err < tol:
            break
    return it, err


def _serial_of(table, bodies, rule, ext):
    """The sweeps of :func:`nlgs_serial` for ext's type (in compiled code only)."""


@overload(_serial_of)
def _serial_of_type(table, bodies, rule, ext):
    # chosen by the type of ext as numba compiles the caller: a run compiles the sweeps it uses
    # only (``if ext is None`` prunes the branch not taken when ext is None, not when it is not)
    if isinstance(ext, types.NoneType):
        return lambda table, bodies, rule, ext: _nlgs_serial_plain(table, bodies, rule)
    return lambda table, bodies, rule, ext: _nlgs_serial_extrapolated(table, bodies, rule, ext)


def _domains_of(starts, phases, table, bodies, rule, ext):
    """The sweeps of :func:`nlgs_domains` for ext's type (in compiled code only)."""


@overload(_domains_of)
def _domains_of_type(starts, phases, table, bodies, rule, ext):
    if isinstance(ext, types.NoneType):
        return lambda starts, phases, table, bodies, rule, ext: _nlgs_domains_plain(starts, phases, table, bodies,
                                                                                     rule)
    return lambda starts, phases, table, bodies, rule, ext: _nlgs_domains_extrapolated(starts, phases, table, bodies,
                                                                                        rule, ext)


@njit(cache=True)
def nlgs_serial(table, bodies, rule, ext):
    """NLGS over all contacts of the :data:`SweepTable` in its order, on one thread (one domain):
    the same sweeps as :func:`nlgs_domains` with a single domain and an empty interface, without
    a parallel region per sweep.  bodies: :data:`Bodies`; rule: :data:`SweepRule`; ext: None (plain
    sweeps) or the extrapolation's work arrays (:func:`._accelerate.extrapolation_scratch`;
    :func:`_nlgs_serial_extrapolated`), chosen by its type when numba compiles (:func:`_serial_of`).
    Returns (sweeps, final norm)."""
    return _serial_of(table, bodies, rule, ext)


@njit(cache=True)
def _nlgs_serial_plain(table, bodies, rule):
    """:func:`nlgs_serial` with the plain sweeps."""
    ci, cj, C = table.i, table.j, table.C
    V, rb, im, iI = bodies.V, bodies.rb, bodies.im, bodies.iI
    tol, max_it, relax = rule.tol, rule.max_it, rule.relax
    symmetric, criterion, v_ref = rule.symmetric, rule.criterion, rule.v_ref
    nc = ci.shape[0]
    velocity = criterion == CRIT_VELOCITY
    err = 0.0
    it = 0
    for it in range(1, max_it + 1):
        backward = symmetric != 0 and it % 2 == 0
        num, den, dv = _sweep_any(0, nc, backward, ci, cj, C, V, rb, im, iI, relax, velocity)
        err = stopping_measure(num, den, dv, nc, criterion, v_ref)
        if err < tol:
            break
    return it, err


@njit(cache=True, parallel=True)
def _nlgs_domains_extrapolated(starts, phases, table, bodies, rule, ext):
    """:func:`nlgs_domains` with the extrapolation between sweeps (:mod:`._accelerate`).

    With the beads grouped by domain (ext.bead_starts) each domain's thread steps its own beads'
    velocities before its sweep (the walls' never change); otherwise, and before a backward sweep
    (interface first), one pass over the bodies does.

    The groups of each phase are handed to the threads as :func:`._sweep_sums.phase_schedule` says
    (a phase of more than 2 groups on 2 threads from both ends, :func:`._sweep_sums.group_of`); which
    thread sweeps a group does not change the result."""
    ci, cj, C = table.i, table.j, table.C
    V, rb, im, iI = bodies.V, bodies.rb, bodies.im, bodies.iI
    tol, max_it, relax, gamma_max = rule.tol, rule.max_it, rule.relax, rule.gamma_max
    symmetric, criterion, v_ref = rule.symmetric, rule.criterion, rule.v_ref
    n_dom = phases[1]
    n_groups = phases[-1]
    n_phases = phases.shape[0] - 1
    nc = starts[n_groups]
    velocity = criterion == CRIT_VELOCITY
    fd, vg, beads, bead_starts = ext.fd, ext.vg, ext.beads, ext.bead_starts
    grouped = bead_starts.shape[0] == n_dom + 1
    part = np.zeros((n_groups, 5))
    total = np.zeros(5)
    flags = np.zeros(8 * n_groups, np.int64)
    begin(nc, V, ext)
    gamma = 0.0
    err = 0.0
    it = 0
    for it in range(1, max_it + 1):
        backward = symmetric != 0 and it % 2 == 0
        by_domain = it > 1 and grouped and not backward
        if it > 1 and not by_domain:
            step_velocities(V, ext, gamma)
        for s in range(n_phases):
            f = n_phases - 1 - s if backward else s
            g0, g1 = phases[f], phases[f + 1]
            how = phase_schedule(f, g1 - g0, rule.two_ended)
            if how == SERIAL:  # one group (or none) on this thread
                for g in range(g0, g1):
                    put_sums(part, g, _sweep_extrapolated(starts[g], starts[g + 1], backward, ci, cj, C, V, rb, im,
                                                          iI, relax, velocity, gamma, fd))
                continue
            tasks, turns = phase_tasks(how, g1 - g0)
            for t in prange(tasks):
                for a in range(turns):
                    g = group_of(how, t, a, g0, g1, flags)
                    if g < 0:
                        break
                    if by_domain and g < n_dom:
                        step_beads(V, vg, beads, bead_starts[g], bead_starts[g + 1], gamma)
                    put_sums(part, g, _sweep_extrapolated(starts[g], starts[g + 1], backward, ci, cj, C, V, rb, im,
                                                          iI, relax, velocity, gamma, fd))
            end_phase(how, g0, g1, flags)
        total[:] = 0.0
        for g in range(n_groups):  # in a fixed order: the sums do not depend on the thread count
            for q in range(5):
                total[q] += part[g, q]
        gamma = coefficient(total[3], total[4], gamma_max) if it > 1 else 0.0
        err = stopping_measure(total[0], total[1], total[2], nc, criterion, v_ref)
        if err < tol:
            break
    return it, err


@njit(cache=True)
def nlgs_domains(starts, phases, table, bodies, rule, ext):
    """NLGS with the contacts of the :data:`SweepTable` grouped as :func:`domain_order` groups
    them: group g is contacts starts[g]..starts[g+1]-1, the groups of a phase (:func:`group_phases`:
    the domains, then the interface or its colours) share no bead and are swept in parallel, the
    phases in turn.

    A sweep is therefore the Gauss-Seidel sweep of the ordering (domain 0, ..., domain D-1, the
    interface's groups), whatever the number of threads: results do not depend on it.  With
    ``symmetric`` every second sweep runs that ordering backwards (interface first).  The impulses
    already in C (warm start) must already be in V.  Convergence:
    :func:`._sweep_sums.stopping_measure` < tol over a sweep, its sums added group by group in
    order.  bodies: :data:`Bodies`; rule: :data:`SweepRule`; ext: as for :func:`nlgs_serial`
    (:func:`_nlgs_domains_extrapolated`).  Returns (sweeps, final norm).
    """
    if phases[-1] != starts.shape[0] - 1:
        raise ValueError("nlgs_domains: phases must end at the number of groups in starts")
    return _domains_of(starts, phases, table, bodies, rule, ext)


@njit(cache=True, parallel=True)
def _nlgs_domains_plain(starts, phases, table, bodies, rule):
    """:func:`nlgs_domains` with the plain sweeps (the phases handed out as
    :func:`_nlgs_domains_extrapolated` hands them out)."""
    ci, cj, C = table.i, table.j, table.C
    V, rb, im, iI = bodies.V, bodies.rb, bodies.im, bodies.iI
    tol, max_it, relax = rule.tol, rule.max_it, rule.relax
    symmetric, criterion, v_ref = rule.symmetric, rule.criterion, rule.v_ref
    n_groups = phases[-1]
    n_phases = phases.shape[0] - 1
    nc = starts[n_groups]
    velocity = criterion == CRIT_VELOCITY
    part = np.zeros((n_groups, 3))
    flags = np.zeros(8 * n_groups, np.int64)
    err = 0.0
    it = 0
    for it in range(1, max_it + 1):
        backward = symmetric != 0 and it % 2 == 0
        for s in range(n_phases):
            f = n_phases - 1 - s if backward else s
            g0, g1 = phases[f], phases[f + 1]
            how = phase_schedule(f, g1 - g0, rule.two_ended)
            if how == SERIAL:
                for g in range(g0, g1):
                    put_sums3(part, g, _sweep_any(starts[g], starts[g + 1], backward, ci, cj, C, V, rb, im, iI, relax,
                                              velocity))
                continue
            tasks, turns = phase_tasks(how, g1 - g0)
            for t in prange(tasks):
                for a in range(turns):
                    g = group_of(how, t, a, g0, g1, flags)
                    if g < 0:
                        break
                    put_sums3(part, g, _sweep_any(starts[g], starts[g + 1], backward, ci, cj, C, V, rb, im, iI, relax,
                                              velocity))
            end_phase(how, g0, g1, flags)
        num = 0.0
        den = 0.0
        dv = 0.0
        for g in range(n_groups):
            num += part[g, 0]
            den += part[g, 1]
            dv += part[g, 2]
        err = stopping_measure(num, den, dv, nc, criterion, v_ref)
        if err < tol:
            break
    return it, err


def domain_order(ci, cj, x_m, splits, wall, order, upx, upz, interleave, min_stretch, coloured=False):
    """Permutation grouping the contacts by domain (beads split at x = splits), interface last.

    Within a group the contacts keep list order (``ORDER_LIST``) or run from the
    highest to the lowest along the up direction (upx, upz) (``ORDER_GRAVITY``, the
    order in which the weight of the pile is passed down).  With interleave = K > 1
    that order is then cut into equal stretches, taken one contact from each in turn
    (:func:`_interleave`): K of them, or fewer where a stretch would hold less than
    min_stretch contacts.  With ``coloured`` the interface is cut by boundary
    (:func:`group_phases`).  Returns (perm, starts): the groups' first contacts and the end,
    D + 2 entries (2 D + 1 coloured).
    """
    nc = ci.shape[0]
    perm = np.empty(nc, np.int64)
    starts = domain_order_into(ci, cj, x_m, splits, wall, order, upx, upz, interleave, min_stretch,
                               group_phases(splits.shape[0] + 1, bool(coloured)), np.empty(x_m.shape[0], np.int64),
                               np.empty(nc, np.int64), perm)
    return perm, starts


@njit(cache=True)
def group_phases(n_dom, coloured):
    """The phases of a sweep over the groups of :func:`domain_order`: phase f is groups
    phases[f]..phases[f+1]-1, which share no bead and may be swept at once; the phases run in turn.

    One interface (coloured False): the n_dom domains, then the interface (the contacts between
    beads of two domains).  Coloured: the domains; then the boundaries between domains k and k+1 for
    even k, which share no bead (a domain is wider than a contact), then those for odd k; then the
    contacts across more than one boundary (a domain narrower than a contact), one group."""
    if not coloured or n_dom < 2:
        return np.array([0, n_dom, n_dom + 1], np.int64)
    n_even = n_dom // 2  # boundaries 0, 2, ... of the n_dom - 1
    return np.array([0, n_dom, n_dom + n_even, 2 * n_dom - 1, 2 * n_dom], np.int64)


@njit(cache=True, parallel=True)
def domain_order_into(ci, cj, x_m, splits, wall, order, upx, upz, interleave, min_stretch, phases, dom, group,
                      perm):
    """:func:`domain_order` into given arrays, for the groups' phases (:func:`group_phases` of the
    splits' domains): dom (beads) and group (contacts) are scratch, the permutation goes to perm (as
    long as ci); returns starts.

    The contacts are counted per group in chunks in parallel, and each chunk writes its
    contacts to its place in every group (list order is kept within a group).
    """
    nc = ci.shape[0]
    n_dom = splits.shape[0] + 1
    n = x_m.shape[0]
    n_groups = phases[-1]
    n_even = phases[2] - phases[1]
    for i in prange(n):  # each bead's domain
        dom[i] = np.searchsorted(splits, x_m[i, 0])
    n_chunks = (nc + _CHUNK - 1) // _CHUNK
    place = np.zeros((n_chunks, n_groups), np.int64)  # count, then first slot, per chunk and group
    for q in prange(n_chunks):
        for c in range(q * _CHUNK, min(nc, (q + 1) * _CHUNK)):
            gi = dom[_U(ci[c])]
            j = _U(cj[c])
            if j >= _U(wall) or gi == dom[j]:
                g = gi
            elif n_groups == n_dom + 1:
                g = n_dom
            else:
                gj = dom[j]
                lo = min(gi, gj)
                if max(gi, gj) - lo != 1:
                    g = n_groups - 1  # across more than one boundary
                elif lo % 2 == 0:
                    g = n_dom + lo // 2
                else:
                    g = n_dom + n_even + lo // 2
            group[c] = g
            place[q, g] += 1
    starts = np.zeros(n_groups + 1, np.int64)
    slot = 0
    for g in range(n_groups):
        starts[g] = slot
        for q in range(n_chunks):
            count = place[q, g]
            place[q, g] = slot
            slot += count
    starts[n_groups] = slot
    for q in prange(n_chunks):
        for c in range(q * _CHUNK, min(nc, (q + 1) * _CHUNK)):
            g = group[c]
            perm[place[q, g]] = c
            place[q, g] += 1
    if order == ORDER_GRAVITY:
        for g in range(n_groups):
            seg = perm[starts[g]:starts[g + 1]].copy()
            depth = np.empty(seg.shape[0])
            for a in range(seg.shape[0]):
                c = seg[a]
                i = ci[c]
                j = cj[c]
                hi_ = x_m[i, 0] * upx + x_m[i, 1] * upz
                if j < wall:
                    hi_ = 0.5 * (hi_ + x_m[j, 0] * upx + x_m[j, 1] * upz)
                depth[a] = -hi_
            perm[starts[g]:starts[g + 1]] = seg[np.argsort(depth, kind="mergesort")]
    if interleave > 1:
        # the domains in parallel, then the interface's groups (a loop over all n_dom + 1 groups gave
        # one thread both domains when the schedule cut 3 groups as 2 + 1)
        for g in prange(n_dom):
            _interleave_group(perm, starts, g, interleave, min_stretch)
        for g in range(n_dom, n_groups):
            _interleave_group(perm, starts, g, interleave, min_stretch)
    return starts


@njit(cache=True, inline="always")
def _interleave_group(perm, starts, g, interleave, min_stretch):
    k = _stretches(starts[g + 1] - starts[g], interleave, min_stretch)
    if k > 1:
        _interleave(perm[starts[g]:starts[g + 1]], k)


@njit(cache=True, inline="always")
def _stretches(n, interleave, min_stretch):
    """How many stretches a group of n contacts is interleaved from: ``interleave``, but none
    shorter than min_stretch contacts (1: swept straight through)."""
    return max(1, min(interleave, n // max(min_stretch, 1)))


@njit(cache=True)
def _packed(starts, n_dom, interleave, min_stretch):
    """Whether solver.lanes = 4 sweeps this step's groups (starts, as :func:`domain_order` returns
    them) in packets: when every domain's group is interleaved from at least LANES stretches, so that
    its packets are solved as vectors (the interface, small, is packed all the same); otherwise the
    scalar sweep of the same order runs, as with lanes = 1."""
    for g in range(n_dom):
        if _stretches(starts[g + 1] - starts[g], interleave, min_stretch) < LANES:
            return False
    return True


@njit(cache=True)
def _interleave(seg, k):
    """Reorder seg in place as its k equal stretches taken one entry from each in turn:
    seg[0], seg[L], seg[2L], ..., seg[1], seg[L + 1], ... (L = ceil(len / k)).

    In list order consecutive contacts share a bead, and each update must wait for the
    one before it; entries a stretch apart share none, so the CPU runs several at once.
    Still one Gauss-Seidel sweep, of another order: the sweep count barely changes.
    """
    n = seg.shape[0]
    if n <= k:
        return
    src = seg.copy()
    stretch = (n + k - 1) // k
    pos = 0
    for b in range(stretch):
        for q in range(k):
            a = q * stretch + b
            if a < n:
                seg[pos] = src[a]
                pos += 1


@njit(cache=True, parallel=True)
def predict(bodies, x_m, V0, p):
    """Start of a Moreau-Jean step: V0 = V, the intermediate positions
    x_m = x + h (1 - theta) V, and V += h g (the free velocity of the beads).
    bodies: :data:`Bodies` (V is updated); p: :data:`StepParams` (h, theta, gravity)."""
    x, V = bodies.x, bodies.V
    h, theta, gx, gz = p.h, p.theta, p.gx, p.gz
    V0[:, :] = V
    for i in prange(x.shape[0]):
        x_m[i, 0] = x[i, 0] + h * (1.0 - theta) * V[i, 0]
        x_m[i, 1] = x[i, 1] + h * (1.0 - theta) * V[i, 1]
        V[i, 0] += h * gx
        V[i, 1] += h * gz


@intrinsic
def _fma(typingctx, a, b, c):
    """a * b + c, rounded once (llvm.fma.f64)."""
    if not (a == types.float64 and b == types.float64 and c == types.float64):
        raise TypingError("_fma: three float64")

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        return builder.call(cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]),
                                                           "llvm.fma.f64"), args)

    return types.float64(types.float64, types.float64, types.float64), codegen


@njit(cache=True, inline="always")
def _push(C, c, b, m_b, dpn, dpt, V, rb, iI):
    """Body b's share of :func:`_apply` (m_b: its 1/m, negated for body j), with the roundings the
    fast-math compilation of _apply gives it (its multiply-adds spelled out), so that the velocities
    are those of _apply bit for bit.  That holds on a CPU with fused multiply-adds (x86-64 since
    2013-2015: every CPU the simulator is tested on) and for the contractions this numba's LLVM
    chooses in _apply; without FMA the multiply-adds are rounded once here and twice there.
    tests/sim/test_warm_start.py compares the two exactly and fails if either changes."""
    nx = C[c, NX]
    nz = C[c, NZ]
    px = _fma(nx, dpn, -(nz * dpt))
    pz = _fma(nz, dpn, nx * dpt)
    V[b, 0] = _fma(m_b, px, V[b, 0])
    V[b, 1] = _fma(m_b, pz, V[b, 1])
    V[b, 2] = _fma(-iI[b], rb[b] * dpt, V[b, 2])


@njit(cache=True, inline="always")
def _warm_start_block(p, parts, C, ci, cj, pn, pt, V, rb, im, iI, n):
    """Block p of :func:`apply_warm_start`: its beads' terms in list order, its contacts' impulses."""
    b0, b1, a0, a1 = bead_block(ci, n, parts, p)
    for a in range(a0):  # contacts of the beads before, reaching these as bead j
        c = _U(a)
        j = cj[c]
        if j >= b0 and j < b1 and (pn[c] != 0.0 or pt[c] != 0.0):
            _push(C, c, _U(j), -im[_U(j)], pn[c], pt[c], V, rb, iI)
    for a in range(a0, a1):
        c = _U(a)
        C[c, PN] = pn[c]
        C[c, PT] = pt[c]
        if pn[c] != 0.0 or pt[c] != 0.0:
            i = _U(ci[c])
            _push(C, c, i, im[i], pn[c], pt[c], V, rb, iI)
            if cj[c] < b1:
                _push(C, c, _U(cj[c]), -im[_U(cj[c])], pn[c], pt[c], V, rb, iI)


@njit(cache=True, parallel=True)
def apply_warm_start(C, warm, bodies, parts):
    """Put the warm-start impulses of the :data:`ContactList` warm (its pn, pt) in the table C
    and into the velocities of the beads (:data:`Bodies`; the walls, 1/m = 1/I = 0, keep theirs).
    Each bead's terms are added in list order, by ``parts`` blocks of beads in parallel
    (:func:`._detect.bead_block`; block p reads the list up to its own contacts' end, so the work
    grows as parts x contacts / 2: parts is the domain count), one block without a parallel region:
    the velocities do not depend on the parts or the thread count."""
    ci, cj, pn, pt = warm.i, warm.j, warm.pn, warm.pt
    V, rb, im, iI = bodies.V, bodies.rb, bodies.im, bodies.iI
    n = bodies.x.shape[0]
    parts = max(1, min(parts, n))
    if parts == 1:
        _warm_start_block(0, 1, C, ci, cj, pn, pt, V, rb, im, iI, n)
        return
    for p in prange(parts):
        _warm_start_block(p, parts, C, ci, cj, pn, pt, V, rb, im, iI, n)


@njit(cache=True, parallel=True)
def gather(perm, C, ci, cj, Cp, cip, cjp):
    """Rows of (C, ci, cj) in the order perm, into (Cp, cip, cjp): row a is row perm[a]."""
    for a in prange(perm.shape[0]):
        c = _U(perm[a])
        Cp[a, :] = C[c, :]
        cip[a] = ci[c]
        cjp[a] = cj[c]


@njit(cache=True, parallel=True)
def finish(table, bodies, x_m, gap, p, pn, pt, overlap):
    """End of a step: the impulses of the swept :data:`SweepTable` back in list order (into pn, pt),
    the new positions x = x_m + h theta V (into bodies.x), and the overlaps (m) left at the end of
    the step of the contacts of gap (list order; into the scratch array overlap).  p: :data:`StepParams`.
    Returns (max overlap, sum of overlaps, number overlapping): the sum over blocks of _CHUNK
    contacts in list order, each block's sum in list order, then the blocks' in order (a fixed
    order: the statistics do not depend on the thread count)."""
    perm, Cp, cip, cjp = table.perm, table.C, table.i, table.j
    x, V, rb = bodies.x, bodies.V, bodies.rb
    h, theta = p.h, p.theta
    nc = perm.shape[0]
    for a in prange(nc):
        c = _U(perm[a])
        un, _ = _relative_velocity(Cp, a, _U(cip[a]), _U(cjp[a]), V, rb)
        overlap[c] = max(0.0, -(gap[c] + h * theta * un))
        pn[c] = Cp[a, PN]
        pt[c] = Cp[a, PT]
    # in one thread this loop cost 0.07 ms per step of the paper drum (about 2 % of a 2-thread step)
    n_blocks = (nc + _CHUNK - 1) // _CHUNK
    block = np.zeros((n_blocks, 3))  # max, sum, count of each block
    for q in prange(n_blocks):
        top = 0.0
        total = 0.0
        count = 0
        for c in range(q * _CHUNK, min(nc, (q + 1) * _CHUNK)):
            # as "if overlap > 0: add it", without a branch to mispredict (adding 0.0 changes no
            # sum; a NaN is left out, as by the branch)
            positive = overlap[c] > 0.0
            o = overlap[c] if positive else 0.0
            total += o
            count += positive
            top = max(top, o)
        block[q, 0] = top
        block[q, 1] = total
        block[q, 2] = count
    max_overlap = 0.0
    sum_overlap = 0.0
    n_overlap = 0
    for q in range(n_blocks):
        max_overlap = max(max_overlap, block[q, 0])
        sum_overlap += block[q, 1]
        n_overlap += int(block[q, 2])
    for i in prange(x.shape[0]):
        x[i, 0] = x_m[i, 0] + h * theta * V[i, 0]
        x[i, 1] = x_m[i, 1] + h * theta * V[i, 1]
    return max_overlap, sum_overlap, n_overlap


@njit(cache=True)
def _filter_scratch(cap):
    """:data:`FilterScratch` for up to cap candidate pairs."""
    return FilterScratch(gap_all=np.empty(cap), nx_all=np.empty(cap), nz_all=np.empty(cap), nx=np.empty(cap),
                         nz=np.empty(cap), gap=np.empty(cap))


@njit(cache=True)
def _contact_buffer(cap):
    """Room for a :data:`ContactList` of up to cap contacts (the filter writes the pairs, the step
    the impulses)."""
    return ContactList(i=np.empty(cap, np.int64), j=np.empty(cap, np.int64), pn=np.empty(cap), pt=np.empty(cap))


@njit(cache=True)
def _step_scratch(cap):
    """:data:`StepScratch` for up to cap contacts."""
    return StepScratch(C=np.empty((cap, N_COLS)), C_sweep=np.empty((cap, N_COLS)), i_sweep=np.empty(cap, np.int64),
                       j_sweep=np.empty(cap, np.int64), perm=np.empty(cap, np.int64),
                       group=np.empty(cap, np.int64), overlap=np.empty(cap))


@njit(cache=True, parallel=True)
def _identity(perm):
    for a in prange(perm.shape[0]):
        perm[a] = a


@njit(cache=True)
def _clock(profile):
    """Wall clock (s) when profiling, else 0 (no call into Python)."""
    t = 0.0
    if profile:
        with objmode(t="f8"):
            t = time.perf_counter()
    return t


@njit(cache=True)
def _lap(timers, phase, since, profile):
    """Add the wall time (s) since ``since`` to timers[phase] (slot T_*); returns the clock now
    (0 when not profiling: no clock is read)."""
    now = _clock(profile)
    timers[phase] += now - since
    return now


def _extrapolation(accelerate, cap, nb, n_domains):
    """The extrapolation's work arrays for cap contacts, nb bodies and n_domains domains, or None
    when accelerate is None (in compiled code only)."""


@overload(_extrapolation)
def _extrapolation_of_type(accelerate, cap, nb, n_domains):
    # by type, as :func:`_serial_of`: with ``if accelerate is None`` a boolean accelerate would make
    # the result "None or work arrays" (an optional type) in every kernel it reaches
    if isinstance(accelerate, types.NoneType):
        return lambda accelerate, cap, nb, n_domains: None
    return lambda accelerate, cap, nb, n_domains: extrapolation_scratch(cap, nb, n_domains)


def _group_beads(dom, ext):
    """:func:`._accelerate.group_beads` when there is an extrapolation (ext not None; compiled code only)."""


@overload(_group_beads)
def _group_beads_of_type(dom, ext):
    if isinstance(ext, types.NoneType):
        return lambda dom, ext: None
    return lambda dom, ext: group_beads(dom, ext)


@njit(cache=True, parallel=True)
def run_steps(n_steps, bodies, p, splits, prev, stats, verlet, timers, load, accelerate, ws):
    """Advance positions and velocities (``bodies``, a :data:`Bodies`) in place by n_steps steps.

    p: :data:`StepParams`.  prev: :data:`ContactList` of the step before, for the warm start.
    splits (D - 1,) cut the beads into D domains along x for the parallel sweep
    (:func:`nlgs_domains`); empty: one serial sweep.  Contacts come from a Verlet list
    (:data:`Verlet`): the candidate pairs within alert + skin (m) of each other at the
    positions x_build, rebuilt (cell list) when state[0] != 0 or two beads near enough to touch
    may have moved by more than the skin from each other since (:func:`._detect.verlet_holds`);
    state[1] counts the rebuilds.  Row k of stats (n_steps, N_STATS)
    receives the columns S_* of step k.  With p.profile, timers (N_PHASES,) accumulates the
    wall time (s) of each phase T_* (:class:`PhaseTimes`).  Each step's contact forces are added
    to ``load`` (a :data:`Load`; empty arrays: not measured).  accelerate: None, the plain sweeps, or
    any other value (the solver passes True), the extrapolation between sweeps (:mod:`._accelerate`):
    each is its own compiled kernel, chosen by the type of accelerate.  ws: the :data:`Workspace`
    (:func:`workspace`, for the same bodies, domains, lanes and accelerate), used and grown.
    Returns (the last step's ContactList, the Verlet list, the Workspace).
    """
    x, V, rb = bodies.x, bodies.V, bodies.rb
    n = x.shape[0]
    g_norm = np.sqrt(p.gx * p.gx + p.gz * p.gz)
    upx = -p.gx / g_norm if g_norm > 0.0 else 0.0
    upz = -p.gz / g_norm if g_norm > 0.0 else 1.0
    x_m, V0, dom, part = ws.x_m, ws.V0, ws.dom, ws.part  # part: scratch of the candidate search
    cand_i, cand_j, x_build, cand_state = verlet.cand_i, verlet.cand_j, verlet.x_build, verlet.state
    prof = p.profile != 0
    # the per-contact arrays of a step live in the workspace, reused from step to step and call to
    # call (Workspace); the contact list and impulses alternate between two buffers, one of them the
    # previous step's (the caller's prev is its own arrays)
    filt, fill, spare, work = ws.filt, ws.fill, ws.spare, ws.work
    cand_cap = filt.gap.shape[0]
    contact_cap = work.overlap.shape[0]
    n_domains = splits.shape[0] + 1 if splits.shape[0] > 0 else 0
    blocks = max(n_domains, 1)  # blocks of beads of the warm start and the contact load (_detect.bead_block)
    # the packet sweeps group the beads of a single domain too (their driver always steps by domain)
    ext_domains = _ext_domains(n_domains, p.lanes)
    ext = ws.ext
    packets = ws.packets
    V4 = ws.V4  # the velocities as the packet sweeps hold them (rows only with lanes = 4)
    phases = group_phases(splits.shape[0] + 1, p.coloured != 0)  # the sweep's groups: the same every step
    for k in range(n_steps):
        t = _clock(prof)
        predict(bodies, x_m, V0, p)
        t = _lap(timers, T_PREDICT, t, prof)
        # Verlet list: candidates within alert + skin of each other at x_build stay valid while no
        # two beads near enough to touch have moved by more than the skin from each other
        gx0, gz0, ncx, ncz, width = p.grid
        if cand_state[0] != 0 or not verlet_holds(x_m, x_build, rb, p.walls, p.period, gx0, gz0, ncx, ncz, width,
                                                  p.cell + p.skin, p.alert, p.skin):
            cand_i, cand_j = candidate_pairs_into(x_m, rb, p.walls, p.period, gx0, gz0, ncx, ncz, width,
                                                  p.alert + p.skin, p.cell + p.skin, part)
            x_build[:, :] = x_m
            cand_state[0] = 0
            cand_state[1] += 1
        t = _lap(timers, T_VERLET, t, prof)
        if cand_i.shape[0] > cand_cap:  # grown with room to spare (the previous step's list is kept)
            cand_cap = cand_i.shape[0] + cand_i.shape[0] // 4 + 1024
            filt = _filter_scratch(cand_cap)
            fill = _contact_buffer(cand_cap)
            spare = _contact_buffer(cand_cap)
        nc = filter_into(x_m, rb, p.walls, p.period, p.alert, cand_i, cand_j, filt.gap_all, filt.nx_all,
                         filt.nz_all, fill.i, fill.j, filt.nx, filt.nz, filt.gap)
        found = Contacts(i=fill.i[:nc], j=fill.j[:nc], nx=filt.nx[:nc], nz=filt.nz[:nc], gap=filt.gap[:nc])
        now = ContactList(i=found.i, j=found.j, pn=fill.pn[:nc], pt=fill.pt[:nc])
        t = _lap(timers, T_FILTER, t, prof)
        if nc > contact_cap:
            contact_cap = nc + nc // 4 + 1024
            work = _step_scratch(contact_cap)
            ext = _extrapolation(accelerate, contact_cap, V.shape[0], ext_domains)
        C = work.C[:nc]
        hits = warm_start(now.i, now.j, prev.i, prev.j, prev.pn, prev.pt, now.pn, now.pt)
        t = _lap(timers, T_WARM, t, prof)
        n_closed = assemble(found, x_m, V0, bodies, p, C)
        t = _lap(timers, T_ASSEMBLE, t, prof)
        apply_warm_start(C, now, bodies, blocks)
        t = _lap(timers, T_APPLY, t, prof)
        perm = work.perm[:nc]
        straight = _stretches(nc, p.interleave, p.min_stretch) == 1
        if splits.shape[0] == 0 and p.order == ORDER_LIST and straight:
            # one domain in list order: the identity permutation, swept in place
            _identity(perm)
            table = SweepTable(perm=perm, C=C, i=now.i, j=now.j)
            t = _lap(timers, T_ORDER, t, prof)
            it, err = nlgs_serial(table, bodies, p.nlgs, ext)
        else:
            starts = domain_order_into(now.i, now.j, x_m, splits, n, p.order, upx, upz, p.interleave,
                                       p.min_stretch, phases, dom, work.group[:nc], perm)
            t = _lap(timers, T_ORDER, t, prof)
            if p.lanes == LANES and _packed(starts, phases[1], p.interleave, p.min_stretch):
                # four contacts at a time (._packets): the same order and groups, cut into packets
                ps = packet_starts(starts)
                if ps[-1] > packets.first.shape[0]:
                    packets = packet_scratch(ps[-1] + ps[-1] // 4 + 256)
                build(starts, phases, ps, perm, C, now.i, now.j, bodies, n, packets)
                pad_velocities(V, V4)
                t = _lap(timers, T_GATHER, t, prof)
                _group_beads(dom, ext)
                it, err = nlgs_packets(ps, phases, nc, packets, Bodies(x=x, V=V4, rb=rb, im=bodies.im, iI=bodies.iI),
                                       p.nlgs, ext)
                unpad_velocities(V4, V)
                put_back(ps[-1], packets, perm, C)  # into the list-ordered table, which finish then reads
                _identity(work.group[:nc])
                table = SweepTable(perm=work.group[:nc], C=C, i=now.i, j=now.j)
            else:
                table = SweepTable(perm=perm, C=work.C_sweep[:nc], i=work.i_sweep[:nc], j=work.j_sweep[:nc])
                gather(perm, C, now.i, now.j, table.C, table.i, table.j)
                t = _lap(timers, T_GATHER, t, prof)
                if splits.shape[0] == 0:  # one domain: the same sweeps without a parallel region each
                    it, err = nlgs_serial(table, bodies, p.nlgs, ext)
                else:
                    _group_beads(dom, ext)
                    it, err = nlgs_domains(starts, phases, table, bodies, p.nlgs, ext)
        t = _lap(timers, T_NLGS, t, prof)
        max_overlap, sum_overlap, n_overlap = finish(table, bodies, x_m, found.gap, p, now.pn, now.pt,
                                                     work.overlap[:nc])
        if load.stress.shape[0] == n:
            add_contact_load(found.i, found.j, found.nx, found.nz, found.gap, now.pn, now.pt, x_m, rb, p.h, p.tcx,
                             p.tcz, load.stress, load.wall, blocks)
        _lap(timers, T_FINISH, t, prof)
        stats[k, S_SWEEPS] = it
        stats[k, S_RESIDUAL] = err
        stats[k, S_CONTACTS] = nc
        stats[k, S_CLOSED] = n_closed
        stats[k, S_PERSISTED] = hits
        stats[k, S_MAX_OVERLAP] = max_overlap
        stats[k, S_SUM_OVERLAP] = sum_overlap
        stats[k, S_N_OVERLAP] = n_overlap
        prev = now
        fill, spare = spare, fill  # the next step writes the other buffer
    return (prev, Verlet(cand_i, cand_j, x_build, cand_state),
            Workspace(filt=filt, fill=fill, spare=spare, work=work, ext=ext, packets=packets, V4=V4, x_m=x_m, V0=V0,
                      dom=dom, part=part))


@njit(cache=True, inline="always")
def _ext_domains(n_domains, lanes):
    """The extrapolation's bead groups: the domains, and one for a single domain under the packet
    sweeps (their driver always steps by domain)."""
    return max(n_domains, 1) if lanes == LANES else n_domains


@njit(cache=True)
def workspace(n, nb, n_domains, lanes, accelerate):
    """An empty :data:`Workspace` (no room for contacts yet) for run_steps on n beads, nb bodies (beads
    and walls), n_domains (0: one serial sweep), lanes and accelerate as run_steps takes them."""
    return Workspace(filt=_filter_scratch(0), fill=_contact_buffer(0), spare=_contact_buffer(0), work=_step_scratch(0),
                     ext=_extrapolation(accelerate, 0, nb, _ext_domains(n_domains, lanes)), packets=packet_scratch(0),
                     V4=np.empty((nb if lanes == LANES else 0, 4)), x_m=np.empty((n, 2)), V0=np.empty((nb, 3)),
                     dom=np.empty(n, np.int64), part=np.empty((n, _PER_BEAD + 1), np.int64))
