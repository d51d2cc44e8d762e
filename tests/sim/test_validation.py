"""Each solver feature against a case with a known answer (issue 2)."""

import math

import numpy as np
import pytest

from drumflow.sim import BeadState, Solver, preset, with_overrides

G = 9.81


def one_bead(pos, vel=(0.0, 0.0), spin=0.0, r=1.5e-3, **over):
    cfg = with_overrides(preset("quick"), **over)
    st = BeadState(position=np.array([pos], float), velocity=np.array([vel], float),
                   spin=np.array([spin], float), radius=np.array([r]), density=2700.0)
    return cfg, st


def test_free_fall_is_exact_to_the_scheme():
    """theta-method with constant gravity: v = v0 + g t and x = x0 + v0 t - g t^2 / 2 exactly."""
    cfg, st = one_bead((0.0, 0.0), vel=(0.3, 0.5), **{"solver.dt": 1e-3})
    s = Solver(cfg, st)
    s.advance(40)
    t = 40 * 1e-3
    assert st.velocity[0, 1] == pytest.approx(0.5 - G * t, abs=1e-12)
    assert st.position[0, 1] == pytest.approx(0.5 * t - 0.5 * G * t * t, abs=1e-12)
    assert st.position[0, 0] == pytest.approx(0.3 * t, abs=1e-12)
    assert st.velocity[0, 0] == pytest.approx(0.3, abs=1e-14)


def impact_ratios(vz):
    idx = np.where((vz[:-1] < 0) & (vz[1:] > 0))[0]
    return [-vz[i + 1] / vz[i] for i in idx]


def test_drop_on_drum_bottom_rebounds_with_restitution():
    """Newton's law: rebound speed / impact speed = e = 0.46 (bead-wall)."""
    cfg, st = one_bead((0.0, -0.05), **{"solver.dt": 1e-4})
    s = Solver(cfg, st)
    vz = np.empty(3000)
    for k in range(vz.size):
        s.advance(1)
        vz[k] = st.velocity[0, 1]
    ratios = impact_ratios(vz)
    assert len(ratios) >= 2
    # the step that resolves the impact also adds h g: ratio exact to O(h g / v)
    assert ratios[0] == pytest.approx(cfg.materials.restitution_wall, rel=0.01)
    # falling 5 cm - r: impact speed sqrt(2 g h)
    R = cfg.drum.radius
    h = R - 1.5e-3 - 0.05
    assert vz.min() == pytest.approx(-math.sqrt(2 * G * h), rel=0.01)


def pendulum_period(friction, n_periods=3):
    R0 = preset("quick").drum.radius
    r = 1.5e-3
    L = R0 - r
    a0 = 0.08  # rad, small angle
    pos = (L * math.sin(a0), -L * math.cos(a0))
    cfg, st = one_bead(pos, r=r, **{"solver.dt": 2e-4, "materials.friction_wall": friction,
                                    "materials.restitution_wall": 0.0})
    s = Solver(cfg, st)
    dt = cfg.solver.dt
    n = int(n_periods * 2 * math.pi * math.sqrt(3 * L / (2 * G)) / dt) + 200
    ang = np.empty(n)
    slip = np.empty(n)
    for k in range(n):
        s.advance(1)
        x, z = st.position[0]
        ang[k] = math.atan2(x, -z)
        # wall at rest: contact-point velocity = v . t - r w with t = perp(n)
        nrm = -st.position[0] / np.hypot(x, z)
        t = np.array([-nrm[1], nrm[0]])
        slip[k] = st.velocity[0] @ t - r * st.spin[0]
    cross = np.where((ang[:-1] > 0) & (ang[1:] <= 0))[0]
    tc = cross * dt + dt * ang[cross] / (ang[cross] - ang[cross + 1])
    return np.diff(tc).mean(), L, slip, ang


def test_rolling_pendulum_period():
    """Rolling without slip on the wall: T = 2 pi sqrt(3 (R - r) / (2 g))."""
    period, L, slip, ang = pendulum_period(friction=0.95)
    assert period == pytest.approx(2 * math.pi * math.sqrt(1.5 * L / G), rel=0.02)
    assert np.abs(slip[10:]).max() < 1e-3 * np.abs(ang).max() * math.sqrt(G * L)


def test_frictionless_pendulum_period():
    """Sliding without friction: T = 2 pi sqrt((R - r) / g)."""
    period, L, slip, _ = pendulum_period(friction=0.0)
    assert period == pytest.approx(2 * math.pi * math.sqrt(L / G), rel=0.02)


def test_head_on_collision_conserves_momentum_and_applies_restitution():
    """Two free beads: total momentum conserved, relative normal speed reversed times e."""
    cfg = with_overrides(preset("quick"), **{"solver.dt": 1e-4})
    r = np.array([1.5e-3, 1.8e-3])
    st = BeadState(position=np.array([[-0.01, 0.0], [0.01, 0.0]]),
                   velocity=np.array([[0.4, 0.0], [-0.2, 0.0]]), spin=np.zeros(2), radius=r, density=2700.0)
    m = st.mass
    p0 = (m[:, None] * st.velocity).sum(axis=0)
    s = Solver(cfg, st, gravity=(0.0, 0.0))
    s.advance(600)
    p1 = (m[:, None] * st.velocity).sum(axis=0)
    np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-14)
    rel_after = st.velocity[1, 0] - st.velocity[0, 0]
    assert rel_after == pytest.approx(cfg.materials.restitution_bead * 0.6, rel=1e-9)
    assert np.all(st.spin == 0.0)


def test_one_bead_rolls_on_the_turning_drum():
    """Drum at Omega with wall friction: after the slip phase the bead rolls (contact speed = wall speed),
    oscillating like the rolling pendulum, with spin averaging Omega R / r."""
    R0 = preset("quick").drum.radius
    r = 1.5e-3
    L = R0 - r
    omega = 0.3  # rad/s
    cfg, st = one_bead((0.0, -L), r=r, **{"solver.dt": 2e-4, "materials.restitution_wall": 0.0})
    s = Solver(cfg, st, omega=omega)
    dt = cfg.solver.dt
    period = 2 * math.pi * math.sqrt(1.5 * L / G)
    s.advance(int(0.5 / dt))  # slip phase
    n = int(4 * period / dt)
    spin = np.empty(n)
    ang = np.empty(n)
    slip = np.empty(n)
    for k in range(n):
        s.advance(1)
        x, z = st.position[0]
        ang[k] = math.atan2(x, -z)
        nrm = -st.position[0] / np.hypot(x, z)
        t = np.array([-nrm[1], nrm[0]])
        # wall velocity at the contact point . t = -omega R
        slip[k] = st.velocity[0] @ t - r * st.spin[0] + omega * R0
        spin[k] = st.spin[0]
    # rolling: slip is only the O(h) difference between the mid-step normal the solver
    # uses and the end-of-step normal used here; a sliding bead slips at O(omega R)
    assert np.abs(slip).max() < 1e-4 * omega * R0
    mean_ang = ang.mean()
    cross = np.where((ang[:-1] > mean_ang) & (ang[1:] <= mean_ang))[0]
    tc = cross * dt
    assert np.diff(tc).mean() == pytest.approx(period, rel=0.02)
    k0, k1 = cross[0], cross[-1]
    assert spin[k0:k1].mean() == pytest.approx(omega * R0 / r, rel=0.01)


def test_guard_stops_a_run_that_leaves_the_drum():
    """Runtime guard: a bead placed 1 d_min through the wall (a state no converged NSCD step
    produces; Newton's law only stops the approach, it does not push the bead back) stops the run
    with a message naming the bead and the time."""
    from drumflow.sim import SimulationDiverged

    r = 1.5e-3
    cfg, st = one_bead((0.0, 0.0), r=r, **{"solver.dt": 1e-3})
    R = cfg.drum.radius
    st.position[0] = (0.0, -(R - r + 2 * r))  # centre 2 r = 1 d_min beyond the contact position
    with pytest.raises(SimulationDiverged, match=r"t = 0.0010 s \(step 1\): bead 0 is 1.00 d_min outside"):
        Solver(cfg, st).advance(1)


def test_guard_stops_on_non_finite_state():
    from drumflow.sim import SimulationDiverged

    cfg, st = one_bead((0.0, 0.0), vel=(float("nan"), 0.0))
    with pytest.raises(SimulationDiverged, match="non-finite position or velocity of bead 0"):
        Solver(cfg, st).advance(1)


def test_guard_stops_when_the_cap_is_hit_too_often():
    """A pile solved with a cap of one sweep and a tolerance no sweep reaches: every step is capped."""
    from drumflow.sim import SimulationDiverged, simulate

    cfg = with_overrides(preset("quick"), **{
        "drum.diameter": 0.05, "beads.count": 60, "protocol.settle_time": 0.3,
        "solver.max_iterations": 1, "solver.tolerance": 1e-12, "solver.guard_capped_share": 0.5})
    sim = simulate(cfg)
    with pytest.raises(SimulationDiverged, match="steps hit solver.max_iterations = 1"):
        sim.settle()


def test_thread_count_is_restored_after_advance():
    import numba

    before = numba.get_num_threads()
    cfg, st = one_bead((0.0, 0.0), **{"solver.threads": 1})
    Solver(cfg, st).advance(3)
    assert numba.get_num_threads() == before


@pytest.mark.parametrize("over", [{"solver.order": "gravity"}, {"solver.symmetric": True}])
def test_sweep_variants_are_thread_independent_and_keep_the_physics(over):
    """The sweep orders are permutations of one Gauss-Seidel sweep: results do not depend on the
    thread count, and a free fall (no contact) is still exact to the scheme."""
    import numba

    from drumflow.sim import simulate

    cfg = with_overrides(preset("quick"), **{
        "drum.diameter": 0.05, "drum.rpm": 10.0, "beads.count": 60, "protocol.settle_time": 0.2,
        "protocol.transient_turns": 0.05, "protocol.record_turns": 0.02, "protocol.frames": 2,
        "solver.domains": 2, **over})
    runs = []
    for threads in (1, 2):
        if threads > numba.config.NUMBA_NUM_THREADS:
            pytest.skip("one numba thread only")
        frames = list(simulate(with_overrides(cfg, **{"solver.threads": threads})))
        runs.append(frames[-1])
    np.testing.assert_array_equal(runs[0].position, runs[1].position)
    np.testing.assert_array_equal(runs[0].velocity, runs[1].velocity)
    c2, st = one_bead((0.0, 0.0), vel=(0.3, 0.5), **{"solver.dt": 1e-3, **over})
    Solver(c2, st).advance(40)
    assert st.velocity[0, 1] == pytest.approx(0.5 - G * 0.04, abs=1e-12)
