"""The contact stress and the wall's load out of the solver (docs/method.md, "Contact stress"),
against exact laws of the scheme:

- momentum: over any steps, in any flow, sum_i m_i (v_end - v_start) = n h M g - n h F_wall, with
  F_wall the mean force the beads exert on the wall;
- the discrete virial of one step: h sum_i S_i = sum_i (m_i dv_i - h m_i g) (x) x_m,i
  - sum_wall P_c (x) x_c (the impulses acting at the intermediate positions x_m, x_c the wall
  contact points), in a flowing drum;
- a two-bead column at rest: the stress of each bead and the wall's force by hand;
- a pile at rest: the wall carries the weight; the stress is symmetric and compressive.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from drumflow.sim import BeadState, Solver, preset, simulate, with_overrides

from ._util import random_contact_list

G = 9.81


def _flowing(**over):
    """A small drum turning at 30 rpm, flowing after a settle and a short transient."""
    cfg = with_overrides(preset("quick"), **{"drum.diameter": 0.06, "beads.count": 120, "drum.rpm": 30.0,
                                            "solver.threads": 1,
                                            "protocol.settle_time": 0.5, "protocol.transient_turns": 0.1,
                                            "protocol.frames": 1, "protocol.record_turns": 0.01, **over})
    sim = simulate(cfg)
    next(iter(sim))  # settled and turning
    return sim


def test_the_load_is_summed_only_over_recorded_steps(monkeypatch):
    """Settling and the transient record no frame, so their steps add nothing to the contact load (it
    would be thrown away when the first frame resets it): the record phase starts from an empty sum,
    and each frame's load is the mean over that frame's steps."""
    cfg = with_overrides(preset("quick"), **{"drum.diameter": 0.06, "beads.count": 120, "drum.rpm": 30.0,
                                            "solver.threads": 1, "protocol.settle_time": 0.2,
                                            "protocol.transient_turns": 0.02, "protocol.frames": 2,
                                            "protocol.record_turns": 0.01})
    sim = simulate(cfg)
    solver = sim.solver
    sim.settle()
    assert solver.measure_load and solver._load_steps == 0  # on again for a caller who steps the solver
    summed_before_reset = []
    reset = solver.reset_load

    def spy():
        summed_before_reset.append(solver._load_steps)
        reset()

    monkeypatch.setattr(solver, "reset_load", spy)
    frames = list(sim)
    assert solver.measure_load
    spf = sim.steps_per_frame
    # each frame: its reset (the transient summed nothing before the first), then take_load's after spf steps
    assert summed_before_reset == [0, spf, 0, spf]
    for frame in frames:
        assert np.isfinite(frame.contact_stress).all() and np.abs(frame.contact_stress).max() > 0.0


def test_a_caller_who_turns_the_load_off_keeps_it_off():
    """Settling and the transient turn the load off and then back to what the caller set: a run whose
    caller asked for no load sums none, on the recorded steps either."""
    cfg = with_overrides(preset("quick"), **{"drum.diameter": 0.06, "beads.count": 120, "drum.rpm": 30.0,
                                            "solver.threads": 1, "protocol.settle_time": 0.2,
                                            "protocol.transient_turns": 0.02, "protocol.frames": 1,
                                            "protocol.record_turns": 0.01})
    sim = simulate(cfg)
    sim.solver.measure_load = False
    (frame,) = list(sim)
    assert not sim.solver.measure_load and sim.solver._load_steps == 0
    assert np.abs(frame.contact_stress).max() == 0.0


def test_momentum_balance_gives_the_wall_force_in_a_flowing_drum():
    sim = _flowing()
    st, s = sim.state, sim.solver
    m = st.mass
    p0 = (m[:, None] * st.velocity).sum(axis=0)
    s.reset_load()
    n = 137
    s.advance(n)
    load = s.take_load()
    p1 = (m[:, None] * st.velocity).sum(axis=0)
    h = sim.config.solver.dt
    weight = m.sum() * np.array([0.0, -G])
    expected = weight - (p1 - p0) / (n * h)  # the mean force of the beads on the wall
    assert load.steps == n
    assert np.abs(p1 - p0).max() > 1e-6 * n * h * m.sum() * G  # the beads do accelerate: not a rest state
    np.testing.assert_allclose(load.wall_force, expected, rtol=0, atol=1e-10 * m.sum() * G)
    assert load.stress.shape == (st.position.shape[0], 2, 2)


def _wall_terms(s, st, x_m):
    """sum over the last step's wall contacts of P (x) x_c and their count, the contact points x_c on the
    wall at the intermediate positions."""
    ci, cj, pn, pt = s.contacts()
    n = st.position.shape[0]
    c = np.array(s.center, float)
    out = np.zeros((2, 2))
    for i, j, a, b in zip(ci, cj, pn, pt):
        if j != n or (a == 0.0 and b == 0.0):
            continue
        d = x_m[i] - c
        e = -d / np.hypot(*d)  # the normal from the wall to the bead: towards the centre
        t = np.array([-e[1], e[0]])
        P = a * e + b * t
        out += np.outer(P, c + s.R * d / np.hypot(*d))
    return out


def test_discrete_virial_of_one_step_in_a_flowing_drum():
    sim = _flowing()
    st, s = sim.state, sim.solver
    cfg = sim.config
    h, theta = cfg.solver.dt, cfg.solver.theta
    m = st.mass
    g = np.array([0.0, -G])
    for _ in range(3):
        x0, v0 = st.position.copy(), st.velocity.copy()
        s.reset_load()
        s.advance(1)
        load = s.take_load()
        x_m = x0 + h * (1.0 - theta) * v0
        dv = st.velocity - v0
        lhs = h * load.stress.sum(axis=0)
        rhs = np.einsum("ia,ib->ab", m[:, None] * dv - h * m[:, None] * g, x_m) - _wall_terms(s, st, x_m)
        scale = np.abs(lhs).max()
        assert scale > 0
        np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-9 * scale)


def _column(r1=1.5e-3, r2=1.8e-3, drum_d=0.06):
    """Two beads stacked on the lowest point of a drum at rest (exactly on its axis: they stay there)."""
    cfg = with_overrides(preset("quick"), **{"drum.diameter": drum_d, "beads.count": 2, "solver.dt": 1e-4,
                                            "solver.domains": 1, "solver.threads": 1, "solver.tolerance": 1e-9,
                                            "solver.max_iterations": 10000})
    R = 0.5 * drum_d
    st = BeadState(position=np.array([[0.0, -R + r1], [0.0, -R + 2 * r1 + r2]]), velocity=np.zeros((2, 2)),
                   spin=np.zeros(2), radius=np.array([r1, r2]), density=2700.0)
    return cfg, st, R


def test_two_bead_column_at_rest():
    cfg, st, R = _column()
    s = Solver(cfg, st)
    s.advance(2000)  # the impacts of the first steps die out
    s.reset_load()
    s.advance(500)
    load = s.take_load()
    m1, m2 = st.mass
    r1, r2 = st.radius
    l12 = st.position[1, 1] - st.position[0, 1]  # r1 + r2 + gap, at rest
    l1w = R - abs(st.position[0, 1])  # the bottom bead's branch to the wall, r1 + gap
    top = 0.5 * m2 * G * l12
    bottom = 0.5 * m2 * G * l12 + (m1 + m2) * G * l1w
    np.testing.assert_allclose(load.stress[1], [[0.0, 0.0], [0.0, top]], rtol=0, atol=1e-9 * top)
    np.testing.assert_allclose(load.stress[0], [[0.0, 0.0], [0.0, bottom]], rtol=0, atol=1e-9 * bottom)
    np.testing.assert_allclose(load.wall_force, [0.0, -(m1 + m2) * G], rtol=1e-9, atol=1e-12)
    assert load.wall_torque == pytest.approx(0.0, abs=1e-15)
    assert abs(l12 - (r1 + r2)) < 1e-3 * r1  # nearly touching: the branch is the sum of the radii


def test_pile_at_rest_carries_its_weight_on_the_wall():
    cfg = with_overrides(preset("quick"), **{"drum.diameter": 0.06, "beads.count": 120, "solver.threads": 1,
                                            "protocol.settle_time": 3.0,
                                            "protocol.settle_speed": 1e-5, "solver.tolerance": 1e-7})
    sim = simulate(cfg)
    sim.settle()
    st, s = sim.state, sim.solver
    s.omega = 0.0
    s.reset_load()
    s.advance(200)
    load = s.take_load()
    weight = st.mass.sum() * G
    np.testing.assert_allclose(load.wall_force, [0.0, -weight], rtol=0, atol=1e-4 * weight)
    # torque balance at rest: the antisymmetric part of the total, sum over contacts of f_t times the
    # branch (the beads' torques, and the wall's branches r_i), vanishes; a bead's own share need not
    # (a pair's branch r_i + r_j is shared half and half between unequal beads)
    total = load.stress.sum(axis=0)
    assert abs(total[0, 1] - total[1, 0]) < 1e-4 * np.abs(total).max()
    pressure = 0.5 * np.trace(load.stress, axis1=1, axis2=2)
    assert (pressure >= -1e-9 * pressure.max()).all() and pressure.sum() > 0  # compression positive
    # the deepest beads carry the most: pressure grows with depth
    depth = -st.position[:, 1]
    assert np.corrcoef(depth, pressure)[0, 1] > 0.5


@njit
def _load_in_list_order(ci, cj, nx, nz, gap, pn, pt, x_m, rb, h, cx, cz, stress, wall):
    """The contact load of docs/method.md, "Contact stress", one contact after the other in list order
    (the kernel as it was before its blocks of beads, issue 30): the same arithmetic, serial."""
    n = x_m.shape[0]
    inv_h = 1.0 / h
    for c in range(ci.shape[0]):
        fn = pn[c] * inv_h
        ft = pt[c] * inv_h
        if fn == 0.0 and ft == 0.0:
            continue
        i, j = ci[c], cj[c]
        ex, ez = nx[c], nz[c]
        fx, fz = fn * ex - ft * ez, fn * ez + ft * ex
        length = rb[i] + rb[j] + gap[c]
        lx, lz = length * ex, length * ez
        if j >= n:
            stress[i, 0] += fx * lx
            stress[i, 1] += fx * lz
            stress[i, 2] += fz * lx
            stress[i, 3] += fz * lz
            wall[0] -= fx
            wall[1] -= fz
            px, pz = x_m[i, 0] - lx - cx, x_m[i, 1] - lz - cz
            wall[2] += px * (-fz) - pz * (-fx)
        else:
            for b in (i, j):
                stress[b, 0] += 0.5 * fx * lx
                stress[b, 1] += 0.5 * fx * lz
                stress[b, 2] += 0.5 * fz * lx
                stress[b, 3] += 0.5 * fz * lz


@pytest.mark.parametrize("seed, m", [(0, 150), (1, 150), (2, 150), (3, 0)])
def test_the_load_summed_by_blocks_of_beads_is_the_list_order_sum_whatever_the_parts(seed, m):
    """The kernel adds each bead's terms in list order by blocks of beads in parallel: the sums of one
    pass in list order, bit for bit, for any number of parts (the solver passes its domain count)."""
    from drumflow.sim._stress import add_contact_load

    rng = np.random.default_rng(seed)
    n, n_walls = 60, 3
    if m:
        ci, cj = random_contact_list(rng, n, n_walls, m)
    else:
        ci, cj = np.empty(0, np.int64), np.empty(0, np.int64)
    angle = rng.uniform(0.0, 2.0 * np.pi, m)
    nx, nz, gap = np.cos(angle), np.sin(angle), rng.uniform(-1e-4, 1e-4, m)
    pn, pt = rng.uniform(0.0, 1e-3, m), rng.uniform(-1e-3, 1e-3, m)
    pn[::7] = 0.0
    pt[::7] = 0.0  # contacts without impulse add nothing
    x_m = rng.uniform(-0.05, 0.05, (n, 2))
    rb = np.append(rng.uniform(1e-3, 2e-3, n), np.zeros(n_walls))
    args = (ci, cj, nx, nz, gap, pn, pt, x_m, rb, 1e-3, 0.01, -0.02)
    start_stress, start_wall = rng.normal(0.0, 1.0, (n, 4)), rng.normal(0.0, 1.0, 3)  # it adds to what is there
    want_stress, want_wall = start_stress.copy(), start_wall.copy()
    _load_in_list_order(*args, want_stress, want_wall)
    for parts in (1, 2, 3, 5, n + 4):
        stress, wall = start_stress.copy(), start_wall.copy()
        add_contact_load(*args, stress, wall, parts)
        assert np.array_equal(stress, want_stress) and np.array_equal(wall, want_wall), parts
