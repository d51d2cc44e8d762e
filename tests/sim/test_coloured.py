"""The coloured interfaces (solver.interfaces = "coloured"): many domains, shared out from both ends.

The interface between D domains is cut by boundary; the boundaries k|k+1 of even k share no bead,
nor do those of odd k, so each colour is swept in parallel like the domains.  On 2 threads a phase of
more than 2 groups is shared out from both ends (thread 0 from the front, thread 1 from the back), so
which thread sweeps a group depends on the threads' speeds: the result must not.  Checked: the
grouping is a stable partition whose phases' groups share no bead; the sweep on 1 and 2 threads is
the serial Gauss-Seidel sweep of the same order, bit for bit; a pile run is thread-independent.
"""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as hs

from drumflow.sim import _nlgs, _packets, simulate
from drumflow.sim.config import SolverConfig
from drumflow.types import DrumflowError

from ._util import small_pile


def _expected_groups(ci, cj, dom, n, n_dom):
    """Each contact's group by the rule group_phases states (written out independently)."""
    di = dom[ci]
    dj = np.where(cj >= n, di, dom[np.minimum(cj, n - 1)])
    lo, hi = np.minimum(di, dj), np.maximum(di, dj)
    n_even = n_dom // 2
    return np.where(di == dj, di,
                    np.where(hi - lo > 1, 2 * n_dom - 1,
                             np.where(lo % 2 == 0, n_dom + lo // 2, n_dom + n_even + lo // 2)))


@settings(max_examples=25, deadline=None)
@given(seed=hs.integers(0, 2**31 - 1), n_dom=hs.integers(2, 12), nc=hs.integers(0, 8000),
       reach=hs.sampled_from([3, 60, 5000]))
def test_coloured_grouping_is_a_stable_partition_whose_phases_share_no_bead(seed, n_dom, nc, reach):
    """domain_order(coloured=True): the stable sort of the contacts by group (domains, even
    boundaries, odd boundaries, across more than one), starts from the counts; within each phase of
    group_phases no bead is in two groups (walls, never moved by a sweep, may be)."""
    rng = np.random.default_rng(seed)
    n = 3000
    # beads numbered along x, contacts to beads at most ``reach`` numbers on: short reaches cross one
    # boundary at most, long ones many
    x = np.column_stack([np.sort(rng.uniform(-1, 1, n)), rng.uniform(-1, 1, n)])
    ci = np.sort(rng.integers(0, n - 1, nc))
    cj = np.minimum(ci + rng.integers(1, reach + 1, nc), n - 1)
    cj = np.where(rng.uniform(size=nc) < 0.1, n + rng.integers(0, 2, nc), cj)
    splits = np.quantile(x[:, 0], np.arange(1, n_dom) / n_dom)
    perm, starts = _nlgs.domain_order(ci, cj, x, splits, n, _nlgs.ORDER_LIST, 0.0, 1.0, 1, 1, True)
    phases = _nlgs.group_phases(n_dom, True)
    dom = np.searchsorted(splits, x[:, 0])
    group = _expected_groups(ci, cj, dom, n, n_dom)
    assert phases[0] == 0 and phases[-1] == 2 * n_dom and np.all(np.diff(phases) >= 0)
    np.testing.assert_array_equal(perm, np.argsort(group, kind="stable"))
    np.testing.assert_array_equal(starts, np.concatenate([[0], np.cumsum(np.bincount(group, minlength=2 * n_dom))]))
    for f in range(phases.shape[0] - 1):
        owner = {}
        for g in range(phases[f], phases[f + 1]):
            c = perm[starts[g]:starts[g + 1]]
            for b in set(ci[c].tolist()) | {j for j in cj[c].tolist() if j < n}:
                assert owner.setdefault(b, g) == g, f"bead {b} in groups {owner[b]} and {g} of phase {f}"


def test_one_interface_is_the_layout_of_before():
    """interfaces "one": the domains, then the interface, as group_phases gave it before the option;
    coloured with a single domain is the same."""
    np.testing.assert_array_equal(_nlgs.group_phases(3, False), [0, 3, 4])
    np.testing.assert_array_equal(_nlgs.group_phases(1, True), [0, 1, 2])
    np.testing.assert_array_equal(_nlgs.group_phases(8, True), [0, 8, 12, 15, 16])
    np.testing.assert_array_equal(_nlgs.group_phases(5, True), [0, 5, 7, 9, 10])


def _local_problem(rng, n_beads=2400, nc=20000):
    """A table of local contacts (j a few beads after i, or a wall) with impulses in their cones, and
    beads along x in bead order (so that domains by x are ranges of beads)."""
    from .test_packets import _random_problem

    ci, cj, C, V, rb, im, iI = _random_problem(rng, n_beads, 3, nc)
    near = cj < n_beads
    cj[near] = np.minimum(ci[near] + rng.integers(1, 6, near.sum()), n_beads - 1)
    keep = (cj >= n_beads) | (ci < cj)
    order = np.lexsort((cj[keep], ci[keep]))
    x = np.column_stack([np.arange(n_beads) / n_beads, np.zeros(n_beads)])
    return ci[keep][order], cj[keep][order], C[keep][order], V, rb, im, iI, x


@pytest.mark.parametrize("lanes", [1, 4])
@pytest.mark.parametrize("symmetric", [0, 1])
@pytest.mark.parametrize("extrapolated", [False, True])
def test_shared_out_sweep_is_the_serial_sweep_of_its_order(lanes, symmetric, extrapolated):
    """8 domains, coloured: the parallel sweep with its phases shared out from both ends (on 1 and 2
    threads) or by the static schedule gives, after 30 sweeps, the velocities of the one-thread serial
    Gauss-Seidel sweep over the same order (nlgs_serial on the permuted table): bit for bit between the
    thread counts and schedules always; against the serial sweep bit for bit for the plain scalar
    sweep, to rounding for the packets (lanes = 4, test_packets.py) and with the extrapolation (its
    beads stepped domain by domain before each domain's sweep, its coefficient from sums added group by
    group: another rounding of the same arithmetic)."""
    import numba

    from drumflow.sim import _accelerate

    rng = np.random.default_rng(11)
    ci, cj, C, V, rb, im, iI, x = _local_problem(rng)
    n = x.shape[0]
    n_dom = 8
    splits = np.quantile(x[:, 0], np.arange(1, n_dom) / n_dom)
    perm, starts = _nlgs.domain_order(ci, cj, x, splits, n, _nlgs.ORDER_LIST, 0.0, 1.0, 4, 16, True)
    phases = _nlgs.group_phases(n_dom, True)
    assert np.all(np.diff(starts)[n_dom:2 * n_dom - 1] > 0)  # every boundary has contacts
    rule = _nlgs.SweepRule(tol=0.0, max_it=30, criterion=_nlgs.CRIT_IMPULSE, v_ref=1.0, relax=1.0,
                           symmetric=symmetric, gamma_max=2.0)
    Cs, cis, cjs = C[perm].copy(), ci[perm].copy(), cj[perm].copy()
    nc, nb = cis.shape[0], V.shape[0]
    dom = np.searchsorted(splits, x[:, 0])

    def scratch(grouped):
        if not extrapolated:
            return None
        ext = _accelerate.extrapolation_scratch(nc, nb, n_dom if grouped else 0)
        if grouped:
            _accelerate.group_beads(dom, ext)
        return ext

    Vs = V.copy()
    # symmetric: the serial kernel's backward sweep runs the whole order backwards, as the domain
    # kernel's does (the phases in reverse, each group backwards)
    _nlgs.nlgs_serial(_nlgs.SweepTable(np.arange(nc), Cs.copy(), cis, cjs),
                      _nlgs.Bodies(x=None, V=Vs, rb=rb, im=im, iI=iI), rule, scratch(False))
    # (threads, shared out from both ends): on one thread both ends are one thread's turns
    cases = [(1, 1)] + ([(2, 1), (2, 0)] if numba.config.NUMBA_NUM_THREADS >= 2 else [])
    before = numba.get_num_threads()
    out = []
    try:
        for t, two_ended in cases:
            numba.set_num_threads(t)
            rule = rule._replace(two_ended=two_ended)
            if lanes == 1:
                Vt = V.copy()
                _nlgs.nlgs_domains(starts, phases, _nlgs.SweepTable(np.arange(nc), Cs.copy(), cis, cjs),
                                   _nlgs.Bodies(x=None, V=Vt, rb=rb, im=im, iI=iI), rule, scratch(True))
            else:
                ps = _packets.packet_starts(starts)
                pk = _packets.packet_scratch(int(ps[-1]))
                _packets.build(starts, phases, ps, np.arange(cis.shape[0]), Cs, cis, cjs,
                               _nlgs.Bodies(x=None, V=None, rb=rb, im=im, iI=iI), n, pk)
                V4 = np.zeros((V.shape[0], 4))
                _packets.pad_velocities(V, V4)
                _packets.nlgs_packets(ps, phases, nc, pk, _nlgs.Bodies(x=None, V=V4, rb=rb, im=im, iI=iI), rule,
                                      scratch(True))
                Vt = V.copy()
                _packets.unpad_velocities(V4, Vt)
            out.append(Vt)
    finally:
        numba.set_num_threads(before)
    for Vt in out[1:]:
        np.testing.assert_array_equal(Vt, out[0])
    if lanes == 1 and not extrapolated:
        np.testing.assert_array_equal(out[0], Vs)
    else:
        np.testing.assert_allclose(out[0], Vs, rtol=0, atol=1e-8 * np.abs(Vs).max())
    assert not np.allclose(out[0], V)  # the sweeps moved the velocities


def test_coloured_run_is_thread_independent_and_another_order(short_stretches):
    """A pile of 8 domains, coloured, on 1 and 2 threads: the same bits; interfaces "one" with the
    same domains: another (valid) trajectory, so the option acts."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 numba threads")
    runs = {}
    for interfaces, threads in (("coloured", 1), ("coloured", 2), ("one", 2)):
        sim = simulate(small_pile(**{"solver.domains": 8, "solver.interfaces": interfaces, "solver.threads": threads,
                                     "drum.rpm": 10.0, "protocol.settle_time": 0.2}))
        runs[interfaces, threads] = [f.position for f in sim]
    for a, b in zip(runs["coloured", 1], runs["coloured", 2]):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(runs["coloured", 2][-1], runs["one", 2][-1])


def test_interfaces_takes_one_or_coloured_and_is_stored_only_when_coloured():
    import json

    from drumflow.sim import preset, with_overrides
    from drumflow.sim.config import config_from_dict

    with pytest.raises(DrumflowError, match="solver.interfaces"):
        SolverConfig(interfaces="striped")
    cfg = preset("paper")
    assert cfg.solver.interfaces == "one"
    assert "interfaces" not in json.loads(cfg.to_json())["solver"]  # config_hash of every file before it kept
    coloured = with_overrides(cfg, **{"solver.interfaces": "coloured"})
    data = json.loads(coloured.to_json())
    assert data["solver"]["interfaces"] == "coloured"
    assert config_from_dict(data, stored=True).solver.interfaces == "coloured"
