"""Contact detection against brute force (hypothesis): every pair/wall gap below the alert
distance is found once, sorted by (i, j), with unit normals from j to i."""

import numpy as np
from hypothesis import example, given, settings, strategies as st

from drumflow.sim._detect import candidate_pairs_into, detect_contacts, grid_of, warm_start


def brute(x, r, R, alert):
    n = len(r)
    out = {}
    for i in range(n):
        for j in range(i + 1, n):
            d = np.hypot(*(x[i] - x[j]))
            if d - r[i] - r[j] < alert:
                out[(i, j)] = d - r[i] - r[j]
        g = R - np.hypot(*x[i]) - r[i]
        if g < alert:
            out[(i, n)] = g
    return out


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 60), seed=st.integers(0, 2**31 - 1), alert=st.floats(1e-4, 2e-3))
def test_detection_matches_brute_force(n, seed, alert):
    rng = np.random.default_rng(seed)
    R = 0.03
    r = rng.uniform(1.5e-3, 1.8e-3, n)
    rad = np.sqrt(rng.uniform(0, 1, n)) * (R - r)
    ang = rng.uniform(0, 2 * np.pi, n)
    x = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    ci, cj, nx, nz, gap = detect_contacts(x, r, 0.0, 0.0, R, alert, 2 * r.max() + alert)
    expect = brute(x, r, R, alert)
    keys = list(zip(ci.tolist(), cj.tolist()))
    assert keys == sorted(expect)
    np.testing.assert_allclose(gap, [expect[k] for k in keys], atol=1e-15)
    np.testing.assert_allclose(np.hypot(nx, nz), 1.0, atol=1e-12)
    for c, (i, j) in enumerate(keys):
        if j < n:  # from j to i
            np.testing.assert_allclose([nx[c], nz[c]], (x[i] - x[j]) / np.hypot(*(x[i] - x[j])), atol=1e-12)
        else:  # towards the drum centre
            np.testing.assert_allclose([nx[c], nz[c]], -x[i] / np.hypot(*x[i]), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 80), seed=st.integers(0, 2**31 - 1), cells=st.integers(3, 8), alert=st.floats(1e-4, 2e-3))
def test_candidates_across_periodic_x_match_brute_force(n, seed, cells, alert):
    """Beads in a periodic strip a few cell-list cells long (the rows that wrap around x at both
    ends among them): the pairs within the alert distance of the nearest periodic image, each once,
    sorted by (i, j) (brute force over all pairs)."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(1.5e-3, 1.8e-3, n)
    cell = 2 * r.max() + alert
    period = cells * cell * rng.uniform(1.0, 1.3)
    x = np.column_stack([rng.uniform(0.0, period, n), rng.uniform(0.0, 0.03, n)])
    x0, z0, ncx, ncz, width = grid_of((0.0, 0.0, period, 0.03), cell, period)
    ci, cj = candidate_pairs_into(x, r, np.zeros((0, 7)), period, x0, z0, ncx, ncz, width, alert, cell,
                                  np.empty((n, 25), np.int64))
    expect = []
    for i in range(n):
        for j in range(i + 1, n):
            dx = x[i, 0] - x[j, 0]
            dx -= period * np.floor(dx / period + 0.5)
            if np.hypot(dx, x[i, 1] - x[j, 1]) < r[i] + r[j] + alert:
                expect.append((i, j))
    assert list(zip(ci.tolist(), cj.tolist())) == expect


@settings(max_examples=40, deadline=None)
@given(st.sets(st.tuples(st.integers(0, 20), st.integers(0, 21)), max_size=40),
       st.sets(st.tuples(st.integers(0, 20), st.integers(0, 21)), max_size=40))
def test_warm_start_copies_exactly_the_persisting_contacts(prev, new):
    prev, new = sorted(prev), sorted(new)
    pi = np.array([p[0] for p in prev], np.int64)
    pj = np.array([p[1] for p in prev], np.int64)
    ppn = np.arange(len(prev), dtype=float) + 1.0
    ppt = -ppn
    ci = np.array([p[0] for p in new], np.int64)
    cj = np.array([p[1] for p in new], np.int64)
    pn = np.full(len(new), np.nan)
    pt = np.full(len(new), np.nan)
    hits = warm_start(ci, cj, pi, pj, ppn, ppt, pn, pt)
    lookup = {k: v for k, v in zip(prev, ppn)}
    assert hits == len(set(prev) & set(new))
    for k, key in enumerate(new):
        assert pn[k] == lookup.get(key, 0.0)
        assert pt[k] == -lookup.get(key, 0.0)


def test_detection_with_a_wide_alert_keeps_every_neighbour():
    """A dense packing searched with an alert of several diameters (more than 64 neighbours per
    bead) still matches brute force."""
    rng = np.random.default_rng(1)
    R = 0.04
    k = np.arange(-12, 13) * 3.1e-3
    x = np.array([(a, b) for a in k for b in k if np.hypot(a, b) < R - 2e-3])
    x += rng.uniform(-1e-4, 1e-4, x.shape)
    r = np.full(len(x), 1.5e-3)
    alert = 20e-3
    ci, cj, nx, nz, gap = detect_contacts(x, r, 0.0, 0.0, R, alert, 2 * r.max() + alert)
    expect = brute(x, r, R, alert)
    assert max(np.bincount(ci)) > 64
    assert list(zip(ci.tolist(), cj.tolist())) == sorted(expect)


def _sorted_pairs(rng, n_beads, size):
    """`size` distinct (i, j) pairs, i < j <= n_beads (j = n_beads: the wall), sorted by (i, j)."""
    i = rng.integers(0, n_beads, 3 * size)
    j = i + rng.integers(1, 12, 3 * size)
    j = np.minimum(j, n_beads)
    pairs = np.unique(np.column_stack([i, j]), axis=0)
    pairs = pairs[np.sort(rng.choice(len(pairs), min(size, len(pairs)), replace=False))]
    return np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1])


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_new=st.integers(4000, 14000), n_old=st.integers(0, 14000))
def test_warm_start_in_parallel_chunks_matches_a_lookup(seed, n_new, n_old):
    """Lists longer than one chunk of the parallel merge (_detect._CHUNK entries): every chunk
    finds its place in the old list, including chunks that start between or after old entries."""
    rng = np.random.default_rng(seed)
    ci, cj = _sorted_pairs(rng, 3000, n_new)
    pi, pj = _sorted_pairs(rng, 3000, n_old)
    ppn = rng.uniform(0.1, 1.0, pi.size)
    ppt = rng.uniform(-1.0, 1.0, pi.size)
    pn = np.full(ci.size, np.nan)
    pt = np.full(ci.size, np.nan)
    hits = warm_start(ci, cj, pi, pj, ppn, ppt, pn, pt)
    lookup = {(a, b): (u, v) for a, b, u, v in zip(pi.tolist(), pj.tolist(), ppn.tolist(), ppt.tolist())}
    want = [lookup.get(k, (0.0, 0.0)) for k in zip(ci.tolist(), cj.tolist())]
    assert hits == sum(k in lookup for k in zip(ci.tolist(), cj.tolist()))
    np.testing.assert_array_equal(pn, [w[0] for w in want])
    np.testing.assert_array_equal(pt, [w[1] for w in want])


def test_filter_keeps_the_candidates_order_across_chunks():
    """The contact filter's parallel compaction (chunks of _detect._CHUNK candidates) returns
    exactly the candidates with gap < alert, in their order, with their gaps and normals."""
    from drumflow.sim._detect import _CHUNK, candidate_pairs, filter_candidates

    rng = np.random.default_rng(3)
    R = 0.12
    k = np.arange(-40, 41) * 3.05e-3
    x = np.array([(a, b) for a in k for b in k if np.hypot(a, b) < R - 2e-3])
    x += rng.uniform(-2e-4, 2e-4, x.shape)
    r = rng.uniform(1.4e-3, 1.5e-3, len(x))
    n = len(x)
    cand_i, cand_j = candidate_pairs(x, r, 0.0, 0.0, R, 2e-3, 2 * r.max() + 2e-3)
    assert cand_i.size > 3 * _CHUNK
    alert = 4e-4
    ci, cj, nx, nz, gap = filter_candidates(x, r, 0.0, 0.0, R, alert, cand_i, cand_j)
    wall = cand_j == n
    pj = np.where(wall, 0, cand_j)
    d = np.where(wall, R - np.hypot(*x[cand_i].T) - r[cand_i],
                 np.hypot(*(x[cand_i] - x[pj]).T) - r[cand_i] - r[pj])
    keep = d < alert
    assert 0 < keep.sum() < cand_i.size
    np.testing.assert_array_equal(ci, cand_i[keep])
    np.testing.assert_array_equal(cj, cand_j[keep])
    np.testing.assert_allclose(gap, d[keep], rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.hypot(nx, nz), 1.0, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40), st.integers(0, 3), st.integers(1, 9), st.integers(0, 10_000))
def test_bead_blocks_cut_the_list_where_their_beads_start(n, n_walls, parts, seed):
    """bead_block's parts cover the beads and the list once, in order; a block's list positions are
    exactly the contacts of its beads as bead i, and every contact reaching its beads as bead j
    (j > i) lies before them (what the parallel sums in list order rely on)."""
    from drumflow.sim._detect import bead_block

    rng = np.random.default_rng(seed)
    pairs = sorted({(int(i), int(j)) for i, j in rng.integers(0, n + n_walls, (3 * n, 2)) if i < j and i < n})
    ci = np.array([p[0] for p in pairs], np.int64)
    cj = np.array([p[1] for p in pairs], np.int64)
    parts = min(parts, n)
    b_end = a_end = 0
    for p in range(parts):
        b0, b1, a0, a1 = bead_block(ci, n, parts, p)
        assert (b0, a0) == (b_end, a_end) and b0 <= b1 and a0 <= a1
        b_end, a_end = b1, a1
        assert np.all((ci[a0:a1] >= b0) & (ci[a0:a1] < b1))
        reach = np.nonzero((cj >= b0) & (cj < b1))[0]
        assert np.all((reach < a1) & ((reach >= a0) | (ci[reach] < b0)))
    assert (b_end, a_end) == (n, ci.shape[0])


@settings(max_examples=80, deadline=None)
@given(st.lists(st.integers(0, 10**6), unique=True, max_size=24), st.integers(0, 5), st.integers(0, 10**5))
@example([], 0, 3)
@example([9, 3, 7, 1, 8, 2, 6, 4], 2, 5)  # exactly the rank's 8
@example([9, 3, 7, 1, 8, 2, 6, 4, 0], 1, 5)  # one more: the sort
def test_partners_are_copied_sorted_by_rank_or_sort(partners, o, i):
    """_copy_sorted writes (i, j) for a row's partners sorted by j into exactly its k places, for
    rows short enough for the rank count (8 or fewer) and longer ones (numpy's sort): compared with
    sorted()."""
    from numba import njit

    from drumflow.sim._detect import _PER_BEAD, _copy_sorted

    @njit
    def copy(row, k, i, ci, cj, o):
        _copy_sorted(row, k, i, ci, cj, o)

    k = len(partners)
    row = np.full(_PER_BEAD + 1, -7, np.int64)
    row[:k] = partners
    ci = np.full(o + k + 3, -1, np.int64)
    cj = np.full(o + k + 3, -1, np.int64)
    copy(row, k, i, ci, cj, o)
    np.testing.assert_array_equal(cj[o:o + k], sorted(partners))
    np.testing.assert_array_equal(ci[o:o + k], i)
    assert np.all(ci[:o] == -1) and np.all(cj[:o] == -1) and np.all(ci[o + k:] == -1) and np.all(cj[o + k:] == -1)


def test_candidate_search_refuses_a_periodic_grid_of_two_columns():
    """Two columns would show a bead twice to a wrapped row; the search refuses them (as grid_of does)."""
    import pytest

    x = np.array([[0.001, 0.001], [0.003, 0.001]])
    r = np.full(2, 0.001)
    with pytest.raises(ValueError, match="at least 3 columns"):
        candidate_pairs_into(x, r, np.zeros((0, 7)), 0.004, 0.0, -0.01, 2, 4, 0.002, 1e-4, 0.0025,
                             np.empty((2, 25), np.int64))
