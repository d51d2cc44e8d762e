"""The internal numbering's kernels (drumflow.sim._numbering) give numpy's permutations exactly, and
run_steps' work arrays, kept from one call to the next, change no trajectory."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st

from drumflow.sim import Solver, _numbering, simulate

from ._util import random_contact_list, small_pile


@settings(max_examples=60, deadline=None)
@given(n=st.integers(0, 300), n_strips=st.integers(1, 12), seed=st.integers(0, 2**31), ties=st.booleans())
def test_strip_walk_is_lexsort(n, n_strips, seed, ties):
    rng = np.random.default_rng(seed)
    strip = rng.integers(0, n_strips, n).astype(np.int64)
    # ties: z on a coarse lattice (fills start so), with -0.0 beside 0.0
    z = np.round(rng.normal(0.0, 2.0, n)) * 0.5 if ties else rng.normal(0.0, 1.0, n)
    if ties and n:
        z[rng.integers(0, n, max(1, n // 5))] = -0.0
    np.testing.assert_array_equal(_numbering.strip_walk(strip, z), np.lexsort((z, strip)))


def _relabel_numpy(ci, cj, pn, pt, new_of_old, n):
    a = new_of_old[ci]
    b = np.where(cj >= n, cj, new_of_old[np.minimum(cj, n - 1)])
    i, j = np.minimum(a, b), np.maximum(a, b)
    order = np.lexsort((j, i))
    return i[order], j[order], pn[order], pt[order]


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 200), n_walls=st.integers(1, 4), share=st.floats(0.0, 1.0), seed=st.integers(0, 2**31))
def test_relabel_is_the_sort_by_pairs(n, n_walls, share, seed):
    rng = np.random.default_rng(seed)
    m = int(share * min(n * 3, n * (n - 1) // 2 + n * n_walls))  # no more than the distinct pairs
    ci, cj = random_contact_list(rng, n, n_walls, m) if m else (np.empty(0, np.int64), np.empty(0, np.int64))
    pn, pt = rng.random(ci.shape[0]), rng.normal(size=ci.shape[0])
    new_of_old = rng.permutation(n).astype(np.int64)
    got = _numbering.relabel(ci, cj, pn, pt, new_of_old, n)
    for g, w in zip(got, _relabel_numpy(ci, cj, pn, pt, new_of_old, n)):
        np.testing.assert_array_equal(g, w)


def test_work_arrays_kept_between_calls_change_nothing(short_stretches, monkeypatch):
    """The same trajectory, bit for bit, with run_steps' work arrays kept from call to call (the
    default) and with new ones for every call: nothing a call leaves in them reaches the next (the
    packet sweep, the extrapolation, 2 domains; the settling runs 200 steps, four calls)."""
    cfg = small_pile(**{"solver.lanes": 4, "solver.interleave": 4})
    assert round(cfg.protocol.settle_time / cfg.solver.dt) > 3 * Solver.CHUNK

    def run():
        sim = simulate(cfg)
        sim.settle()
        return sim.state.position.copy(), sim.state.velocity.copy(), sim.state.spin.copy()

    kept = run()
    keep = Solver._workspace

    def fresh(self, bodies, splits, accelerate):
        self._work = None
        return keep(self, bodies, splits, accelerate)

    monkeypatch.setattr(Solver, "_workspace", fresh)
    new = run()
    for a, b in zip(kept, new):
        np.testing.assert_array_equal(a, b)
