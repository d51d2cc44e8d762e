"""The end of a step (drumflow.sim._nlgs.finish): impulses back in list order, the new positions, and
the overlap statistics, summed in a fixed order of blocks of contacts, so that they do not depend on
the thread count (the per-contact arithmetic is checked against numpy; the statistics exactly
against the kernel's own overlaps)."""

from __future__ import annotations

from collections import namedtuple

import numba
import numpy as np
import pytest

from drumflow.sim import _nlgs
from drumflow.sim._detect import _CHUNK

from ._util import random_contact_list

_Step = namedtuple("_Step", ["h", "theta"])  # finish reads only these of a StepParams


def _problem(rng, m):
    n, n_walls = 3000, 2
    ci, cj = random_contact_list(rng, n, n_walls, m)
    C = np.zeros((m, _nlgs.N_COLS))
    angle = rng.uniform(0.0, 2.0 * np.pi, m)
    C[:, _nlgs.NX], C[:, _nlgs.NZ] = np.cos(angle), np.sin(angle)
    C[:, _nlgs.PN] = rng.uniform(0.0, 1e-3, m)
    C[:, _nlgs.PT] = rng.uniform(-1e-3, 1e-3, m)
    V = np.zeros((n + n_walls, 3))
    V[:n] = rng.normal(0.0, 0.1, (n, 3))
    rb = np.append(rng.uniform(1e-3, 2e-3, n), np.zeros(n_walls))
    gap = rng.normal(0.0, 1e-4, m)  # about half the contacts end the step overlapping
    gap[7] = np.nan  # a NaN gap leaves no overlap (max(0, NaN) is 0 in the kernel), counted nowhere
    perm = rng.permutation(m)  # sweep position a holds contact perm[a]
    table = _nlgs.SweepTable(perm=perm, C=C[perm], i=ci[perm], j=cj[perm])
    x_m = rng.uniform(0.0, 0.1, (n, 2))
    return table, V, rb, x_m, gap


def _finish(table, V, rb, x_m, gap, p, threads):
    m, n = table.perm.shape[0], x_m.shape[0]
    pn, pt, overlap = np.empty(m), np.empty(m), np.empty(m)
    bodies = _nlgs.Bodies(x=np.empty((n, 2)), V=V, rb=rb, im=None, iI=None)
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        stats = _nlgs.finish(table, bodies, x_m, gap, p, pn, pt, overlap)
    finally:
        numba.set_num_threads(before)
    return stats, pn, pt, overlap, bodies.x


@pytest.mark.parametrize("m", [50, _CHUNK, 3 * _CHUNK + 17])
def test_finish_statistics_by_blocks_in_list_order(m):
    rng = np.random.default_rng(m)
    table, V, rb, x_m, gap = _problem(rng, m)
    p = _Step(h=1e-3, theta=0.5)
    (top, total, count), pn, pt, overlap, x = _finish(table, V, rb, x_m, gap, p, 2)
    perm = table.perm
    # per contact, against numpy (the kernel is fast-math: to rounding)
    i, j, C = table.i, table.j, table.C
    un = (V[i, 0] - V[j, 0]) * C[:, _nlgs.NX] + (V[i, 1] - V[j, 1]) * C[:, _nlgs.NZ]
    want = np.empty(m)
    want[perm] = np.maximum(0.0, -(gap[perm] + p.h * p.theta * un))
    ok = np.isfinite(gap)
    assert overlap[7] == 0.0
    assert np.allclose(overlap[ok], want[ok], rtol=1e-12, atol=1e-18)
    assert np.array_equal(pn[perm], C[:, _nlgs.PN]) and np.array_equal(pt[perm], C[:, _nlgs.PT])
    assert np.array_equal(x, x_m + p.h * p.theta * V[: x_m.shape[0], :2])
    # the statistics, exactly: blocks of _CHUNK contacts in list order, each summed in order
    positive = overlap > 0.0
    assert count == int(positive.sum()) and 0 < count < m
    assert top == overlap[positive].max()
    blocks = [0.0] * ((m + _CHUNK - 1) // _CHUNK)
    for c in range(m):
        if positive[c]:
            blocks[c // _CHUNK] += float(overlap[c])
    expected = 0.0
    for b in blocks:
        expected += b
    assert total == expected
    # and the same bits on one thread
    assert _finish(table, V, rb, x_m, gap, p, 1)[0] == (top, total, count)
