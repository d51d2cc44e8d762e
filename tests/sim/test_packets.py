"""The sweep four contacts at a time (solver.lanes = 4): the same Gauss-Seidel sweep as one at a time.

Four contacts that share no bead touch disjoint velocities, so solving them at once (the vector
code of drumflow.sim._packets) must give what solving them one after the other gives, to rounding;
packets whose contacts share a bead must be found and solved in order.  Checked on random contact
tables against the scalar kernels of drumflow.sim._nlgs, and on a pile against lanes = 1.
"""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as hs

from drumflow.sim import _accelerate, _nlgs, _packets, simulate
from drumflow.sim.config import SolverConfig
from drumflow.types import DrumflowError

from ._util import small_pile


def _random_problem(rng, n_beads, n_walls, nc):
    """A contact table of nc contacts among n_beads beads and n_walls walls (list order, i < j),
    with impulses in their cones, and velocities."""
    ci = rng.integers(0, n_beads, nc)
    to_wall = (rng.random(nc) < 0.2) & (n_walls > 0)
    cj = np.where(to_wall, n_beads + rng.integers(0, max(n_walls, 1), nc), rng.integers(0, n_beads, nc))
    keep = (cj >= n_beads) | (ci < cj)
    ci, cj = ci[keep].astype(np.int64), cj[keep].astype(np.int64)
    nc = ci.shape[0]
    rb = np.concatenate([rng.uniform(1e-3, 2e-3, n_beads), np.zeros(n_walls)])
    im = np.concatenate([rng.uniform(50.0, 200.0, n_beads), np.zeros(n_walls)])
    iI = np.concatenate([im[:n_beads] / (0.5 * rb[:n_beads] ** 2), np.zeros(n_walls)])
    angle = rng.uniform(0.0, 2.0 * np.pi, nc)
    C = np.zeros((nc, _nlgs.N_COLS))
    C[:, _nlgs.NX], C[:, _nlgs.NZ] = np.cos(angle), np.sin(angle)
    wnn = im[ci] + im[cj]
    wtt = wnn + rb[ci] ** 2 * iI[ci] + rb[cj] ** 2 * iI[cj]
    C[:, _nlgs.WNN_INV], C[:, _nlgs.WTT_INV] = 1.0 / wnn, 1.0 / wtt
    C[:, _nlgs.MU] = rng.choice([0.0, 0.4, 0.95], nc)
    C[:, _nlgs.TARGET] = rng.normal(0.0, 0.01, nc)
    C[:, _nlgs.WUT] = np.where(cj >= n_beads, rng.normal(0.0, 0.01, nc), 0.0)
    C[:, _nlgs.PN] = rng.uniform(0.0, 1e-4, nc) * (rng.random(nc) < 0.8)
    C[:, _nlgs.PT] = C[:, _nlgs.MU] * C[:, _nlgs.PN] * rng.uniform(-1.0, 1.0, nc)
    V = np.concatenate([rng.normal(0.0, 0.05, (n_beads, 3)), np.zeros((n_walls, 3))])
    return ci, cj, C, V, rb, im, iI


def _packets_of(ci, cj, C, rb, im, iI, n_beads):
    """The packets of the whole table as one group (and an empty interface)."""
    starts = np.array([0, ci.shape[0], ci.shape[0]], np.int64)
    ps = _packets.packet_starts(starts)
    pk = _packets.packet_scratch(int(ps[-1]))
    bodies = _nlgs.Bodies(x=None, V=None, rb=rb, im=im, iI=iI)
    _packets.build(starts, _nlgs.group_phases(1, False), ps, np.arange(ci.shape[0]), C, ci, cj, bodies, n_beads, pk)
    return ps, pk


@settings(max_examples=60, deadline=None)
@given(seed=hs.integers(0, 2**31), n_beads=hs.integers(2, 400), n_walls=hs.integers(0, 3),
       nc=hs.integers(1, 120), extrapolated=hs.booleans(), backward=hs.booleans(), velocity=hs.booleans())
def test_packet_sweep_is_the_scalar_sweep_in_the_same_order(seed, n_beads, n_walls, nc, extrapolated, backward,
                                                            velocity):
    """Three sweeps over random tables (packets sharing beads among them): the same velocities,
    impulses and sums as drumflow.sim._nlgs._sweep_extrapolated visiting the contacts in order."""
    rng = np.random.default_rng(seed)
    ci, cj, C, V, rb, im, iI = _random_problem(rng, n_beads, n_walls, nc)
    nc = ci.shape[0]
    if nc == 0:
        return
    _compare_sweeps(ci, cj, C, V, rb, im, iI, n_beads, extrapolated, backward, velocity)


def test_packet_sweep_with_mostly_vector_packets():
    """A sparse table: most packets are solved as vectors, and still as the scalar sweep."""
    rng = np.random.default_rng(7)
    ci, cj, C, V, rb, im, iI = _random_problem(rng, 4000, 2, 400)
    ps, pk = _packets_of(ci, cj, C, rb, im, iI, 4000)
    assert (pk.real[:ps[-1]] == 0).mean() > 0.8
    for extrapolated in (False, True):
        _compare_sweeps(ci, cj, C, V, rb, im, iI, 4000, extrapolated, False, True)


def _compare_sweeps(ci, cj, C, V, rb, im, iI, n_beads, extrapolated, backward, velocity):
    nc = ci.shape[0]
    ps, pk = _packets_of(ci, cj, C, rb, im, iI, n_beads)
    Vs, Cs = V.copy(), C.copy()
    Vp = np.zeros((V.shape[0], 4))
    _packets.pad_velocities(V, Vp)
    fd = np.zeros((nc, 4))
    gamma = -0.7 if extrapolated else 0.0
    for _ in range(3):
        if extrapolated:
            s_ref = _nlgs._sweep_extrapolated(0, nc, backward, ci, cj, Cs, Vs, rb, im, iI, 1.0, velocity, gamma, fd)
        else:
            s_ref = _nlgs._sweep_velocity(0, nc, backward, ci, cj, Cs, Vs, rb, im, iI, 1.0) + (0.0, 0.0)
        s_pk = _packets._sweep_packets(ps[0], ps[1], backward, pk, Vp, 1.0, velocity, gamma, extrapolated)
        scale = np.abs(np.array(s_ref)).max() + 1e-300
        np.testing.assert_allclose(np.array(s_pk)[[0, 1, 3, 4]], np.array(s_ref)[[0, 1, 3, 4]], rtol=1e-9,
                                   atol=1e-12 * scale)
        if velocity:
            np.testing.assert_allclose(s_pk[2], s_ref[2], rtol=1e-9, atol=1e-12 * scale)
    Cp = C.copy()
    _packets.put_back(int(ps[-1]), pk, np.arange(nc), Cp)
    np.testing.assert_allclose(Vp[:, :3], Vs, rtol=0, atol=1e-12 * (np.abs(Vs).max() + 1e-30))
    np.testing.assert_allclose(Cp[:, _nlgs.PN:], Cs[:, _nlgs.PN:], rtol=0,
                               atol=1e-12 * (np.abs(Cs[:, _nlgs.PN:]).max() + 1e-30))


def test_packets_sharing_a_bead_are_found_and_walls_may_be_shared():
    n = 10  # beads 0..9, walls 10, 11
    ci = np.array([0, 2, 4, 6,   0, 2, 4, 0,   1, 3, 5, 7,   1, 3], np.int64)
    cj = np.array([1, 3, 5, 10,  1, 3, 5, 9,   10, 10, 11, 11, 2, 4], np.int64)
    nc = ci.shape[0]
    C = np.zeros((nc, _nlgs.N_COLS))
    rb, im, iI = np.ones(12), np.ones(12), np.ones(12)
    ps, pk = _packets_of(ci, cj, C, rb, im, iI, n)
    assert ps.tolist() == [0, 4, 4]
    # disjoint beads: a vector packet; bead 0 twice: lane by lane; walls shared only: a vector packet;
    # the last two contacts: a short packet, lane by lane
    assert pk.real[:4].tolist() == [0, 4, 0, 2]
    assert pk.first[:4].tolist() == [0, 4, 8, 12]


def test_lanes_must_be_one_or_four():
    with pytest.raises(DrumflowError, match="solver.lanes = 2 is not allowed: allowed 1, 4"):
        SolverConfig(lanes=2)
    assert SolverConfig(lanes=4, interleave=6).lanes == 4


def _grouped_problem(rng, n_beads=600, nc=1500):
    """A table of local contacts (j a few beads after i, or a wall; the last wall a glued bead with a
    radius) in the groups of drumflow.sim._nlgs.nlgs_domains: beads below n_beads / 2 in domain 0,
    the others in domain 1, contacts between the two in the interface; each group interleaved from 4
    stretches.  Returns the table in sweep order, the bodies, starts and the beads' domains."""
    ci, cj, C, V, rb, im, iI = _random_problem(rng, n_beads, 3, nc)
    near = cj < n_beads
    cj[near] = np.minimum(ci[near] + rng.integers(1, 6, near.sum()), n_beads - 1)
    keep = (cj >= n_beads) | (ci < cj)
    ci, cj, C = ci[keep], cj[keep], C[keep]
    rb[-1] = 1.5e-3  # a glued bead: a radius, but no mass or inertia to move
    dom = (np.arange(n_beads) >= n_beads // 2).astype(np.int64)
    group = np.where((cj >= n_beads) | (dom[ci] == dom[np.minimum(cj, n_beads - 1)]), dom[ci], 2)
    order = []
    for g in range(3):
        seg = np.nonzero(group == g)[0].astype(np.int64)
        _nlgs._interleave(seg, 4)
        order.append(seg)
    perm = np.concatenate(order)
    starts = np.array([0, len(order[0]), len(order[0]) + len(order[1]), len(perm)], np.int64)
    return ci[perm].copy(), cj[perm].copy(), C[perm].copy(), V, rb, im, iI, starts, dom


@pytest.mark.parametrize("extrapolated, symmetric, relax, criterion", [
    (True, 0, 1.0, _nlgs.CRIT_IMPULSE), (False, 0, 1.3, _nlgs.CRIT_IMPULSE), (True, 1, 1.0, _nlgs.CRIT_IMPULSE),
    (False, 1, 1.0, _nlgs.CRIT_IMPULSE), (True, 0, 1.0, _nlgs.CRIT_VELOCITY), (False, 1, 1.3, _nlgs.CRIT_VELOCITY)])
def test_packet_solver_is_the_domain_solver(extrapolated, symmetric, relax, criterion):
    """nlgs_packets against nlgs_domains on the same grouped, interleaved table (2 domains and the
    interface, the extrapolation's velocity steps by domain; forward and symmetric sweeps, both
    stopping measures): after 40 sweeps the same stopping measure, velocities and impulses to
    rounding, and the walls' velocities (a glued bead's among them) left exactly as they were.  The
    packets are built from, and put back into, a list-ordered table through a shuffled permutation,
    as run_steps builds them."""
    rng = np.random.default_rng(3)
    ci, cj, C, V, rb, im, iI, starts, dom = _grouped_problem(rng)
    nc, nb = ci.shape[0], V.shape[0]
    rule = _nlgs.SweepRule(tol=0.0, max_it=40, criterion=criterion, v_ref=1.0, relax=relax,
                           symmetric=symmetric, gamma_max=2.0)  # tolerance 0: 40 sweeps each
    # the list-ordered table: sweep position s holds list contact perm[s]
    perm = rng.permutation(nc).astype(np.int64)
    C_list, ci_list, cj_list = np.empty_like(C), np.empty_like(ci), np.empty_like(cj)
    C_list[perm], ci_list[perm], cj_list[perm] = C, ci, cj

    def scratch():
        if not extrapolated:
            return None
        ext = _accelerate.extrapolation_scratch(nc, nb, 2)
        _accelerate.group_beads(dom, ext)
        return ext

    Cs, Vs = C.copy(), V.copy()
    phases = _nlgs.group_phases(starts.shape[0] - 2, False)
    it_s, err_s = _nlgs.nlgs_domains(starts, phases, _nlgs.SweepTable(np.arange(nc), Cs, ci, cj),
                                     _nlgs.Bodies(x=None, V=Vs, rb=rb, im=im, iI=iI), rule, scratch())
    ps = _packets.packet_starts(starts)
    pk = _packets.packet_scratch(int(ps[-1]))
    _packets.build(starts, phases, ps, perm, C_list, ci_list, cj_list,
                   _nlgs.Bodies(x=None, V=None, rb=rb, im=im, iI=iI), rb.shape[0] - 3, pk)
    assert (pk.real[:ps[-1]] == 0).mean() > 0.5  # most packets solved as vectors
    V4 = np.zeros((nb, 4))
    _packets.pad_velocities(V, V4)
    it_p, err_p = _packets.nlgs_packets(ps, phases, nc, pk, _nlgs.Bodies(x=None, V=V4, rb=rb, im=im, iI=iI), rule,
                                        scratch())
    Vp = V.copy()
    _packets.unpad_velocities(V4, Vp)
    Cp = C_list.copy()
    _packets.put_back(int(ps[-1]), pk, perm, Cp)
    assert it_s == it_p == 40
    np.testing.assert_allclose(err_p, err_s, rtol=1e-6)
    np.testing.assert_allclose(Vp, Vs, rtol=0, atol=1e-8 * np.abs(Vs).max())
    np.testing.assert_allclose(Cp[perm, _nlgs.PN:], Cs[:, _nlgs.PN:], rtol=0,
                               atol=1e-8 * np.abs(Cs[:, _nlgs.PN:]).max())
    np.testing.assert_array_equal(Vp[-3:], V[-3:])


def test_lanes_four_is_thread_independent_and_follows_lanes_one(short_stretches):
    """A pile run with lanes = 4 on 1 and 2 threads gives the same bits; against lanes = 1 it
    differs by rounding only over a few steps at a tight tolerance."""
    import numba

    runs = {}
    cases = [(4, 1), (1, 1)] + ([(4, 2)] if numba.config.NUMBA_NUM_THREADS >= 2 else [])
    for lanes, threads in cases:
        sim = simulate(small_pile(**{"solver.lanes": lanes, "solver.threads": threads, "solver.tolerance": 1e-10,
                                "solver.max_iterations": 20_000, "solver.interleave": 4,
                                "protocol.settle_time": 0.02}))
        sim.settle()
        runs[lanes, threads] = sim.state
    if (4, 2) in runs:
        np.testing.assert_array_equal(runs[4, 1].position, runs[4, 2].position)
        np.testing.assert_array_equal(runs[4, 1].velocity, runs[4, 2].velocity)
    d = 2.0 * runs[1, 1].radius.mean()
    np.testing.assert_allclose(runs[4, 1].position, runs[1, 1].position, rtol=0, atol=1e-6 * d)
    assert not np.array_equal(runs[4, 1].position, runs[1, 1].position)  # the packets did sweep


def test_lanes_four_without_four_stretches_is_lanes_one_exactly():
    """A drum too small for four stretches per domain (this one: straight through) is swept by the
    scalar kernels under lanes = 4 too: the same bits as lanes = 1."""
    states = []
    for lanes in (1, 4):
        sim = simulate(small_pile(**{"solver.lanes": lanes, "solver.threads": 1, "protocol.settle_time": 0.02}))
        sim.settle()
        states.append(sim.state)
    np.testing.assert_array_equal(states[0].position, states[1].position)
    np.testing.assert_array_equal(states[0].velocity, states[1].velocity)


def _settled_state(cfg):
    sim = simulate(cfg)
    sim.settle()
    return sim.state


@pytest.mark.parametrize("case", ["drum, 1 domain", "incline", "silo"])
def test_lanes_four_follows_lanes_one_in_every_geometry(short_stretches, case):
    """The packet sweep in the other flows (the incline's glued base beads and periodic x, the
    silo's segments) and with one domain (the extrapolation's velocity steps for the single group):
    a short settle at a tight tolerance differs from lanes = 1 by rounding only."""
    from drumflow.sim import preset, with_overrides

    tight = {"solver.tolerance": 1e-10, "solver.max_iterations": 20_000, "solver.interleave": 4,
             "solver.threads": 1, "protocol.settle_time": 0.02}
    if case == "incline":
        base = with_overrides(preset("incline"), **{"beads.count": 200, "geometry.length": 0.06, **tight})
    elif case == "silo":
        base = with_overrides(preset("silo"), **{"beads.count": 150, "geometry.width": 0.05,
                                                 "geometry.height": 0.08, **tight})
    else:
        base = small_pile(**{"solver.domains": 1, **tight})
    one, four = (_settled_state(with_overrides(base, **{"solver.lanes": lanes})) for lanes in (1, 4))
    d = 2.0 * one.radius.mean()
    np.testing.assert_allclose(four.position, one.position, rtol=0, atol=1e-6 * d)
    np.testing.assert_allclose(four.velocity, one.velocity, rtol=0, atol=1e-6 * np.abs(one.velocity).max())
    assert not np.array_equal(four.position, one.position)  # the packets did sweep
