"""The internal numbering's kernels (drumflow.sim._numbering) give numpy's permutations exactly, and
run_steps' work arrays, kept from one call to the next, change no trajectory."""

from __future__ import annotations

import numpy as np
import pytest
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
        z[rng.integers(0, n, max(1, n // 20))] = np.nan  # sorted last in its strip, as by numpy
    np.testing.assert_array_equal(_numbering.strip_walk(strip, z), np.lexsort((z, strip)))


def test_strip_walk_refuses_negative_strips():
    with pytest.raises(ValueError, match="strip"):
        _numbering.strip_walk(np.array([0, -1, 2]), np.zeros(3))


@pytest.mark.parametrize("far", [1e9, np.nan, np.inf])
def test_ordering_with_a_bead_far_out_or_not_finite(far):
    """The solver's bead order with one bead far out or at a non-finite x (a diverged state): numpy's
    sort of the strips, no counting sort over a huge or wrapped range (which would write out of
    bounds); the other beads keep the order they have without it."""
    sim = simulate(small_pile())
    solver = sim.solver
    normal = solver._ordering()
    solver.state.position[5, 0] = far
    order = solver._ordering()
    assert sorted(order) == list(range(solver.state.position.shape[0]))
    rest = [i for i in order if i != 5]
    assert rest == [i for i in normal if i != 5]


def _relabel_numpy(ci, cj, pn, pt, new_of_old, n):
    a = new_of_old[ci]
    b = np.where(cj >= n, cj, new_of_old[np.minimum(cj, n - 1)])
    i, j = np.minimum(a, b), np.maximum(a, b)
    order = np.lexsort((j, i))
    return i[order], j[order], pn[order], pt[order]


def test_relabel_refuses_a_bead_out_of_range():
    ci, cj = np.array([0, 1]), np.array([1, 5])
    with pytest.raises(ValueError, match="out of range"):
        _numbering.relabel(ci + np.array([0, 3]), cj, np.zeros(2), np.zeros(2), np.arange(3), 3)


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

    def poisoned(self, bodies, splits, accelerate):
        """The kept arrays, every float in them NaN: a value one call left and the next read would
        reach the velocities."""
        ws = keep(self, bodies, splits, accelerate)
        for a in _arrays(ws):
            if a.dtype.kind == "f":
                a.fill(np.nan)
        return ws

    monkeypatch.setattr(Solver, "_workspace", poisoned)
    new = run()
    for a, b in zip(kept, new):
        np.testing.assert_array_equal(a, b)


def _arrays(item):
    """The numpy arrays in a (nested) namedtuple of them."""
    if isinstance(item, np.ndarray):
        yield item
    elif isinstance(item, tuple):
        for part in item:
            yield from _arrays(part)
