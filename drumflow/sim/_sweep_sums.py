"""Numba helpers shared by the scalar sweeps (:mod:`._nlgs`) and the packet sweeps (:mod:`._packets`):
the stopping rules, how a sweep's sums are kept per group, and how the groups of a phase of the sweep
(drumflow.sim._nlgs.group_phases) are handed to the threads."""

from __future__ import annotations

import numpy as np
from numba import njit

from ._atomics import take

# stopping rules (SweepRule.criterion): the relative impulse change of a sweep, or the RMS change
# of the contacts' relative velocities over SweepRule.v_ref (LMGC90 offers both kinds)
CRIT_IMPULSE = 0
CRIT_VELOCITY = 1


@njit(cache=True, inline="always")
def stopping_measure(num, den, dv, nc, criterion, v_ref):
    """The stopping measure of a sweep: sqrt(sum |dP|^2 / sum |P|^2) (``CRIT_IMPULSE``) or
    the RMS change of the contacts' relative velocities over v_ref (``CRIT_VELOCITY``)."""
    if criterion == CRIT_VELOCITY:
        return np.sqrt(dv / nc) / v_ref if nc > 0 else 0.0
    return np.sqrt(num / den) if den > 0.0 else 0.0


@njit(cache=True, inline="always")
def put_sums(part, k, sums):
    """Row k of part takes a sweep's five sums (|dP|^2, |P|^2, |du|^2 and the extrapolation's two; a
    tuple's store into a row slice costs numba seconds of compile in a parallel kernel)."""
    part[k, 0] = sums[0]
    part[k, 1] = sums[1]
    part[k, 2] = sums[2]
    part[k, 3] = sums[3]
    part[k, 4] = sums[4]


@njit(cache=True, inline="always")
def put_sums3(part, k, sums):
    """Row k of part takes a plain sweep's three sums (:func:`put_sums` without the extrapolation's)."""
    part[k, 0] = sums[0]
    part[k, 1] = sums[1]
    part[k, 2] = sums[2]


# how the groups of a phase are swept (phase_schedule): on the calling thread, one parallel task per
# group (the OpenMP layer's static schedule), or by 2 tasks from both ends
SERIAL = 0
STATIC = 1
TWO_ENDED = 2


@njit(cache=True, inline="always")
def phase_schedule(f, n_groups, two_ended):
    """How phase f of n_groups groups is swept: ``SERIAL`` past the first phase when it has one group
    or none (the interface after the domains), ``TWO_ENDED`` when it has more than 2 and the caller
    runs 2 threads (two_ended, SweepRule.two_ended), else ``STATIC``.  Groups of a phase share no
    bead, so the schedule never changes the result."""
    if f > 0 and n_groups < 2:
        return SERIAL
    if n_groups > 2 and two_ended != 0:
        return TWO_ENDED
    return STATIC


@njit(cache=True, inline="always")
def phase_tasks(schedule, n_groups):
    """(tasks, turns): the parallel tasks of a phase of n_groups groups and the groups a task tries at most."""
    if schedule == TWO_ENDED:
        return 2, n_groups
    return n_groups, 1


@njit(cache=True, inline="always")
def group_of(schedule, t, a, g0, g1, flags):
    """The group that task t sweeps at its turn a in the phase of groups g0..g1-1, or -1 when it has no
    more: ``STATIC``, group g0 + t; ``TWO_ENDED``, task 0 from the front and task 1 from the back, each
    group claimed by its flag (flags[8 g], a cache line each, 0 while free) until a task meets one the
    other took.  So each thread keeps sweeping the same groups from sweep to sweep, in its cache, and
    only those where the two meet follow the threads' speeds."""
    if schedule != TWO_ENDED:
        return g0 + t
    g = g0 + a if t == 0 else g1 - 1 - a
    return g if take(flags, 8 * g) == 0 else -1


@njit(cache=True, inline="always")
def end_phase(schedule, g0, g1, flags):
    """After a phase (its parallel region ended): its groups' flags free again."""
    if schedule == TWO_ENDED:
        for g in range(g0, g1):
            flags[8 * g] = 0
