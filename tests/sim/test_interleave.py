"""The interleaved sweep (solver.interleave): a reordering of one Gauss-Seidel sweep.

It must visit every contact once per sweep, give results independent of the thread count,
and converge to the same solution as the straight sweep where that solution is unique.
"""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as hs

from drumflow.sim import BeadState, Solver, preset, simulate, with_overrides
from drumflow.sim._nlgs import _interleave

from ._util import small_pile


@settings(max_examples=200, deadline=None)
@given(n=hs.integers(0, 500), k=hs.integers(1, 16))
def test_interleave_is_a_permutation_taking_one_entry_per_stretch_in_turn(n, k):
    seg = np.arange(n, dtype=np.int64) * 7 + 3
    out = seg.copy()
    _interleave(out, k)
    assert sorted(out.tolist()) == seg.tolist()
    if n > k:
        stretch = -(-n // k)
        # the first k entries are the heads of the k stretches (as far as they exist)
        heads = [seg[q * stretch] for q in range(k) if q * stretch < n]
        assert out[:len(heads)].tolist() == heads
        # each stretch keeps its own order
        pos = {v: p for p, v in enumerate(out.tolist())}
        for q in range(k):
            part = [pos[v] for v in seg[q * stretch:(q + 1) * stretch].tolist()]
            assert part == sorted(part)


def test_interleaved_sweep_is_thread_independent_and_changes_the_order(short_stretches):
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one numba thread only")
    runs = {}
    for k, threads in ((4, 1), (4, 2), (1, 2)):
        frames = list(simulate(small_pile(**{"solver.interleave": k, "solver.threads": threads})))
        runs[k, threads] = frames[-1]
    np.testing.assert_array_equal(runs[4, 1].position, runs[4, 2].position)
    np.testing.assert_array_equal(runs[4, 1].velocity, runs[4, 2].velocity)
    # the option is active: another sweep order gives another (equally valid) trajectory
    assert not np.array_equal(runs[4, 2].position, runs[1, 2].position)


@pytest.mark.parametrize("domains", [1, 2])
def test_interleaved_and_straight_sweeps_reach_the_same_frictionless_solution(short_stretches, domains):
    """Without friction one step's contact problem is a strictly convex quadratic program in the
    velocities (kinetic energy of v - v_free under u_n >= target), so its solution is unique:
    any Gauss-Seidel order converged tightly must give the same velocities."""
    sim = simulate(small_pile(**{"materials.friction_bead": 0.0, "materials.friction_wall": 0.0,
                            "solver.domains": domains}))
    sim.settle()
    state0 = sim.state
    sim.solver.omega = sim.config.drum.omega
    sim.solver.advance(20)  # a few steps of rotation: contacts with impulses to start from
    ci, cj, pn, pt = sim.solver.contacts()
    out = []
    for k in (1, 4):
        st = BeadState(state0.position.copy(), state0.velocity.copy(), state0.spin.copy(),
                       state0.radius.copy(), state0.density, state0.time, state0.step)
        cfg = with_overrides(sim.config, **{"solver.interleave": k, "solver.tolerance": 1e-12,
                                            "solver.max_iterations": 200_000})
        solver = Solver(cfg, st, omega=cfg.drum.omega)
        solver.set_contacts(ci, cj, pn, pt)
        solver.advance(1)
        assert solver.stats.capped == 0
        out.append(st)
    scale = float(np.abs(out[0].velocity).max()) + 1e-3
    np.testing.assert_allclose(out[1].velocity, out[0].velocity, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(out[1].spin * state0.radius, out[0].spin * state0.radius, rtol=0,
                               atol=1e-7 * scale)


@settings(max_examples=15, deadline=None)
@given(seed=hs.integers(0, 2**31 - 1), n_dom=hs.integers(1, 5), nc=hs.integers(0, 20000))
def test_domain_grouping_is_a_stable_partition(seed, n_dom, nc):
    """domain_order (counted and filled in parallel chunks) puts each domain's contacts, then the
    interface's, in list order: the stable sort of the contacts by group."""
    from drumflow.sim._nlgs import ORDER_LIST, domain_order

    rng = np.random.default_rng(seed)
    n = 5000
    x = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)])
    ci = np.sort(rng.integers(0, n, nc))
    cj = np.where(rng.uniform(size=nc) < 0.1, n, rng.integers(0, n, nc))
    splits = np.sort(rng.uniform(-1, 1, n_dom - 1))
    perm, starts = domain_order(ci, cj, x, splits, n, ORDER_LIST, 0.0, 1.0, 1, 1)
    dom = np.searchsorted(splits, x[:, 0])
    di = dom[ci]
    dj = np.where(cj == n, di, dom[np.minimum(cj, n - 1)])
    group = np.where(di == dj, di, n_dom)
    np.testing.assert_array_equal(perm, np.argsort(group, kind="stable"))
    np.testing.assert_array_equal(starts, np.concatenate([[0], np.cumsum(np.bincount(group, minlength=n_dom + 1))]))


def test_a_stored_configuration_without_the_key_reads_as_straight():
    """Files written before solver.interleave existed were swept straight through: read back as a file's
    configuration (stored=True) one without the key says 1, while a user's table without it takes
    today's default (4); every configuration written since holds the key (its config_hash with it)."""
    import json

    from drumflow.sim.config import config_from_dict

    cfg = preset("paper")
    assert cfg.solver.interleave == 4
    data = json.loads(cfg.to_json())
    assert data["solver"]["interleave"] == 4
    assert json.loads(with_overrides(cfg, **{"solver.interleave": 1}).to_json())["solver"]["interleave"] == 1
    del data["solver"]["interleave"]
    assert config_from_dict(data, stored=True).solver.interleave == 1
    assert config_from_dict(data).solver.interleave == 4
