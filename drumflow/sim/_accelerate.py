"""Numba kernels: the extrapolation between two NLGS sweeps (``solver.acceleration = "anderson"``).

Anderson acceleration with a history of one (a secant step; Walker and Ni, SIAM J. Numer. Anal.
49, 2011, "Anderson acceleration for fixed-point iterations").  One sweep is a map x -> g(x) of
the contacts' impulses; with f_k = g(x_k) - x_k the change made by sweep k and
D_k = g(x_k) - g(x_{k-1}) the change between the results of two sweeps,

    gamma_k = (f_k - f_{k-1}) . f_k / |f_k - f_{k-1}|^2,   x_{k+1} = g(x_k) - gamma_k D_k,

a step along the last change of the impulses, which the slow mode of a deep pile (each sweep
moves the impulses the same way, a little less each time) makes long.  gamma is clipped to
[-gamma_max, 0]: a step forwards, never back, of at most gamma_max times that change; after the
first sweep there is no step.  The bodies' velocities are affine in the impulses, so they take
the same combination of the velocities after the two sweeps: V(x_{k+1}) = V(g_k) - gamma_k E_k
with E_k = V(g_k) - V(g_{k-1}).  The step is not projected on the Coulomb cones: the next sweep's
local solve of each contact starts from its extrapolated impulse and returns it to its cone.

The sweep itself (drumflow.sim._nlgs._sweep_extrapolated) applies the step of the impulses as it
reaches each contact, and sums the two dot products of gamma: no pass over the contacts is added.
This module holds the rest: the work arrays, the step of the velocities, gamma from the sums.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit, prange

#: Work arrays for up to cap contacts and nb bodies: fd (cap, 4) per contact the change of its (Pn, Pt)
#: made by the last sweep (f) and the change between the last two sweeps' results (D above), in one
#: row that the sweep reads and writes at once; vg (nb, 3) the velocities after the last sweep; beads
#: (nb,) the beads grouped by the parallel sweep's domain, those of domain k at
#: bead_starts[k]..bead_starts[k+1]-1 (:func:`group_beads`; bead_starts empty: not grouped), so that
#: each domain's thread steps its own beads' velocities before it sweeps their contacts.
Extrapolation = namedtuple("Extrapolation", ["fd", "vg", "beads", "bead_starts"])


@njit(cache=True)
def extrapolation_scratch(cap, nb, n_domains=0):
    """:data:`Extrapolation` for up to cap contacts and nb bodies, room to group the beads in n_domains
    (0: never grouped)."""
    return Extrapolation(fd=np.empty((cap, 4)), vg=np.empty((nb, 3)), beads=np.empty(nb if n_domains > 0 else 0,
                                                                                      np.int64),
                         bead_starts=np.empty(n_domains + 1 if n_domains > 0 else 0, np.int64))


@njit(cache=True)
def group_beads(dom, s):
    """The beads 0..len(dom)-1 grouped by their domain dom (N,) into s.beads and s.bead_starts,
    each group in bead order (a counting sort)."""
    beads, starts = s.beads, s.bead_starts
    n_dom = starts.shape[0] - 1
    starts[:] = 0
    for i in range(dom.shape[0]):
        starts[dom[i] + 1] += 1
    for k in range(n_dom):
        starts[k + 1] += starts[k]
    slot = starts[:n_dom].copy()
    for i in range(dom.shape[0]):
        beads[slot[dom[i]]] = i
        slot[dom[i]] += 1


@njit(cache=True, inline="always")
def step_beads(V, vg, beads, lo, hi, gamma):
    """:func:`step_velocities` for the bodies beads[lo:hi] only, on the calling thread."""
    for a in range(lo, hi):
        _step_body(V, vg, beads[a], gamma)


# (numba 0.68 drops the writes of a prange loop into an array reached through a namedtuple: each
# kernel takes its arrays out of the record first)

@njit(cache=True, parallel=True)
def begin(nc, V, s):
    """Before the first sweep of a step: no change remembered (f = D = 0 for nc contacts), the
    velocities V remembered."""
    fd, vg = s.fd, s.vg
    for c in prange(nc):
        for q in range(4):
            fd[c, q] = 0.0
    for i in prange(V.shape[0]):
        for q in range(3):
            vg[i, q] = V[i, q]


@njit(cache=True, inline="always")
def _step_body(V, vg, i, gamma):
    """Body i's velocity stepped by gamma along its change since vg[i], which then takes the new one."""
    for q in range(3):
        v = V[i, q]
        V[i, q] = v - gamma * (v - vg[i, q])
        vg[i, q] = v


@njit(cache=True)
def step_velocities(V, s, gamma):
    """Between two sweeps: the velocities V(g_k) now less those remembered, E_k, times gamma taken
    from V; V(g_k) remembered for the next.  On one thread (a parallel region per sweep costs more
    than it saves at 10^4 bodies; the domains' threads step their own beads: :func:`step_beads`)."""
    vg = s.vg
    for i in range(V.shape[0]):
        _step_body(V, vg, i, gamma)


@njit(cache=True, inline="always")
def coefficient(a, b, gamma_max):
    """gamma from the sweep's sums a = (f_k - f_{k-1}) . f_k and b = |f_k - f_{k-1}|^2, clipped to
    [-gamma_max, 0]; 0 when the change did not change."""
    if not b > 0.0:
        return 0.0
    return min(0.0, max(-gamma_max, a / b))
