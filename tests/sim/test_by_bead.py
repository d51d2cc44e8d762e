"""The contact list indexed by bead (_detect.contacts_by_bead) and the two loops it makes parallel:
the warm-start impulses into the velocities and the contact load.

Each bead's sums must run over its contacts in list order, as one serial loop over the list does,
so that the results do not depend on the thread count: property tests of the index on random
sorted lists, and the kernels against plain Python loops over the list (the load bit for bit:
the same operations in the same order; the velocities to rounding, the kernel's compiler may fuse
a multiply and an add) on 1 and 2 threads.
"""

import numba
import numpy as np
import pytest
from hypothesis import given, settings, strategies as hs

from drumflow.sim import _nlgs, _stress
from drumflow.sim._detect import contacts_by_bead


def _contact_list(rng, n, n_walls, nc):
    """A sorted contact list (i < j, walls j >= n) of up to nc distinct pairs among n beads."""
    i = rng.integers(0, n, nc)
    j = rng.integers(0, n + n_walls, nc)
    keep = i != j
    i, j = np.minimum(i[keep], j[keep]), np.maximum(i[keep], j[keep])
    key = np.unique(i * (n + n_walls) + j)
    return (key // (n + n_walls)).astype(np.int64), (key % (n + n_walls)).astype(np.int64)


@settings(max_examples=200, deadline=None)
@given(seed=hs.integers(0, 2**32 - 1), n=hs.integers(1, 60), n_walls=hs.integers(0, 3), nc=hs.integers(0, 300))
def test_index_lists_every_contact_of_each_bead_once_in_list_order(seed, n, n_walls, nc):
    ci, cj = _contact_list(np.random.default_rng(seed), n, n_walls, nc)
    i_start, j_start, j_order = np.empty(n + 1, np.int64), np.empty(n + 1, np.int64), np.empty(ci.size, np.int64)
    contacts_by_bead(ci, cj, n, i_start, j_start, j_order)
    for b in range(n):
        as_i = np.arange(i_start[b], i_start[b + 1])
        as_j = j_order[j_start[b]:j_start[b + 1]]
        np.testing.assert_array_equal(as_i, np.flatnonzero(ci == b))
        np.testing.assert_array_equal(as_j, np.flatnonzero(cj == b))  # in list order
        assert as_j.size == 0 or as_i.size == 0 or as_j.max() < as_i.min()  # the j-contacts come first
    assert j_start[n] == int((cj < n).sum()) and i_start[n] == ci.size


def _problem(seed, n=80, n_walls=2, nc=400):
    rng = np.random.default_rng(seed)
    ci, cj = _contact_list(rng, n, n_walls, nc)
    m = ci.size
    ang = rng.uniform(0, 2 * np.pi, m)
    C = np.zeros((m, _nlgs.N_COLS))
    C[:, _nlgs.NX], C[:, _nlgs.NZ] = np.cos(ang), np.sin(ang)
    pn = np.where(rng.random(m) < 0.2, 0.0, rng.random(m))  # some contacts carry nothing
    pt = np.where(pn > 0, rng.uniform(-0.3, 0.3, m) * pn, 0.0)
    rb = np.append(rng.uniform(1e-3, 2e-3, n), np.zeros(n_walls))
    im = np.append(rng.uniform(1.0, 3.0, n), np.zeros(n_walls))
    iI = np.append(rng.uniform(1e5, 3e5, n), np.zeros(n_walls))
    V = rng.standard_normal((n + n_walls, 3))
    V[n:] = 0.0
    x = rng.uniform(-0.05, 0.05, (n, 2))
    gap = rng.uniform(-1e-5, 1e-4, m)
    return ci, cj, C, pn, pt, rb, im, iI, V, x, gap, n


@pytest.mark.parametrize("threads", [1, 2])
def test_warm_start_by_bead_is_the_serial_loop(threads):
    """Conservation check as well: the impulses change the beads' total momentum by the impulses on
    the walls only (between beads they cancel)."""
    ci, cj, C, pn, pt, rb, im, iI, V, x, gap, n = _problem(1)
    Vs = V.copy()
    for c in range(ci.size):  # the serial loop of the list (what the kernel replaces)
        if pn[c] == 0.0 and pt[c] == 0.0:
            continue
        i, j = ci[c], cj[c]
        nx, nz = C[c, _nlgs.NX], C[c, _nlgs.NZ]
        px, pz = pn[c] * nx - pt[c] * nz, pn[c] * nz + pt[c] * nx
        for b, sign in ((i, 1.0), (j, -1.0)):
            Vs[b, 0] += sign * im[b] * px
            Vs[b, 1] += sign * im[b] * pz
            Vs[b, 2] -= rb[b] * iI[b] * pt[c]
    before = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        Ck, Vk = C.copy(), V.copy()
        index = _nlgs.index_by_bead(ci, cj, n, _nlgs.bead_index(n, ci.size))
        _nlgs.apply_warm_start(Ck, _nlgs.ContactList(ci, cj, pn, pt), _nlgs.Bodies(x, Vk, rb, im, iI), index)
    finally:
        numba.set_num_threads(before)
    np.testing.assert_array_equal(Ck[:, _nlgs.PN], pn)
    np.testing.assert_array_equal(Ck[:, _nlgs.PT], pt)
    np.testing.assert_allclose(Vk, Vs, rtol=0, atol=1e-14 * np.abs(Vs).max())
    np.testing.assert_array_equal(Vk[n:], V[n:])  # the walls' velocities never change
    wall = cj >= n
    p_wall = np.array([(pn * C[:, _nlgs.NX] - pt * C[:, _nlgs.NZ])[wall].sum(),
                       (pn * C[:, _nlgs.NZ] + pt * C[:, _nlgs.NX])[wall].sum()])
    momentum = ((Vk[:n, :2] - V[:n, :2]) / im[:n, None]).sum(axis=0)
    np.testing.assert_allclose(momentum, p_wall, rtol=0, atol=1e-12 * (np.abs(pn).sum() + 1.0))


@pytest.mark.parametrize("threads", [1, 2])
def test_contact_load_by_bead_is_the_serial_loop_bit_for_bit(threads):
    ci, cj, C, pn, pt, rb, im, iI, V, x, gap, n = _problem(2)
    nx, nz = C[:, _nlgs.NX].copy(), C[:, _nlgs.NZ].copy()
    h, cx, cz = 1e-3, 0.001, -0.002
    stress, wall = np.zeros((n, 4)), np.zeros(3)
    for c in range(ci.size):  # the serial loop of the list, the same operations in the same order
        if pn[c] == 0.0 and pt[c] == 0.0:
            continue
        i, j = ci[c], cj[c]
        fn, ft = pn[c] * (1.0 / h), pt[c] * (1.0 / h)
        fx, fz = fn * nx[c] - ft * nz[c], fn * nz[c] + ft * nx[c]
        length = rb[i] + rb[j] + gap[c]
        lx, lz = length * nx[c], length * nz[c]
        if j >= n:
            stress[i] += [fx * lx, fx * lz, fz * lx, fz * lz]
            wall[0] -= fx
            wall[1] -= fz
            wall[2] += (x[i, 0] - lx - cx) * (-fz) - (x[i, 1] - lz - cz) * (-fx)
        else:
            for b in (i, j):
                stress[b] += [0.5 * fx * lx, 0.5 * fx * lz, 0.5 * fz * lx, 0.5 * fz * lz]
    before = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        sk, wk = np.zeros((n, 4)), np.zeros(3)
        index = _nlgs.index_by_bead(ci, cj, n, _nlgs.bead_index(n, ci.size))
        _stress.add_contact_load(ci, cj, nx, nz, gap, pn, pt, x, rb, h, cx, cz, sk, wk, *index)
    finally:
        numba.set_num_threads(before)
    np.testing.assert_array_equal(sk, stress)
    np.testing.assert_array_equal(wk, wall)
