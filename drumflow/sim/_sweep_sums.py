"""Numba helpers shared by the scalar sweeps (:mod:`._nlgs`) and the packet sweeps (:mod:`._packets`):
the stopping rules and how a sweep's sums are kept per domain."""

from __future__ import annotations

import numpy as np
from numba import njit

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
