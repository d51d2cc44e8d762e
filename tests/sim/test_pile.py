"""A settled pile in a drum at rest stays at rest; the same config and seed give the same run."""

import numpy as np
import pytest

from drumflow.sim import preset, simulate, with_overrides


def small_pile(**over):
    base = {"drum.diameter": 0.06, "beads.count": 120, "protocol.settle_time": 1.0,
            "protocol.transient_turns": 0.0, "protocol.frames": 3, "protocol.record_turns": 0.01}
    base.update(over)
    return with_overrides(preset("quick"), **base)


ACCELERATIONS = ("none", "anderson")  # solver.acceleration: both must hold a pile at rest


def _settled(tol, acceleration, seed=0):
    sim = simulate(small_pile(seed=seed, **{"solver.tolerance": tol, "protocol.settle_time": 3.0,
                                            "protocol.settle_speed": 1e-5, "solver.acceleration": acceleration}))
    sim.settle()
    return sim


def _energy(st):
    """Kinetic + potential energy (J/m), gravity along -z."""
    return st.kinetic_energy() + float(np.sum(st.mass * 9.81 * st.position[:, 1]))


def _energy_gain(sim, steps=1000, every=100):
    """The largest rise of the energy over the run above its lowest value before it, in m g d (the
    energy the solver fed in: a settled pile only loses energy), and the speeds at each sample."""
    st = sim.state
    scale = float(st.mass.sum()) * 9.81 * float(sim.diameter.mean())
    energies, speeds = [_energy(st)], []
    for _ in range(steps // every):
        sim.solver.advance(every)
        energies.append(_energy(st))
        speeds.append(np.abs(st.velocity).max())
    e = np.asarray(energies)
    return float(np.max(e - np.minimum.accumulate(e))) / scale, speeds


@pytest.mark.parametrize("acceleration", ACCELERATIONS)
def test_settled_pile_stays_at_rest_when_converged(acceleration):
    """No forcing (drum at rest), NLGS converged tightly: no drift, speeds decay, and the energy the
    solver feeds in is an error of the solve, which vanishes with the tolerance: 100 times tighter,
    at least 10 times less.  Measured at 1e-7 / 1e-9: 7.6e-8 / 7.8e-10 m g d for none, 1.02e-7 / 1.5e-9
    for anderson.  The overlap correction of the settled pile (max 1.6e-3 d) would feed the same
    energy at any tolerance.  The bound at 1e-7, 1e-6 m g d, is ten times the larger measured gain:
    it catches a gain that shrinks with the tolerance but is large.  (The old single-tolerance check,
    1e-9 m g d above the settled state, was met by the plain sweeps only because their pile first
    sank 4.7e-7 d; they gain 7.6e-8 after that.)"""
    gains = {}
    for tol in (1e-7, 1e-9):
        sim = _settled(tol, acceleration)
        st = sim.state
        d = float(sim.diameter.mean())
        x0 = st.position.copy()
        gains[tol], speeds = _energy_gain(sim)
        assert np.abs(st.position - x0).max() / d < 1e-4
        assert speeds[-1] < speeds[0]
        assert sim.solver.stats.max_overlap / d < 0.05
    assert gains[1e-7] < 1e-6
    assert gains[1e-9] <= 0.1 * gains[1e-7]  # (both 0, no energy fed in at all, passes)


def _rms_displacement(sim, x0):
    """RMS over the beads of their displacement since x0, in d."""
    d = float(sim.diameter.mean())
    return float(np.sqrt(np.mean(np.sum((sim.state.position - x0) ** 2, axis=1)))) / d


@pytest.mark.parametrize("acceleration", ACCELERATIONS)
def test_settled_pile_default_tolerance_jitters_but_does_not_creep(acceleration):
    """At the default tolerance the pile jitters (the relative impulse criterion is met after one or
    two warm-started sweeps while a velocity error of ~1e-4 m/s remains).  Averaged over three
    packings (one bead's rearrangement moves the largest displacement of a single packing by 0.01-0.04 d,
    either acceleration), the beads' RMS displacement stays below 0.01 d and grows between 1000 and 2000
    steps by less than 1.3: a pile that diffuses would grow by sqrt(2) = 1.41, one that creeps at a
    steady rate by 2, bounded jitter by 1.  Measured on packings 0-2: RMS 0.0036 / 0.0038 d at 2000 steps,
    growth 1.10 / 1.16 (none / anderson).  The energy the jitter feeds in stays below 1e-3 m g d per
    bead at every 100 steps (measured: it saturates at ~6e-4)."""
    at_1000, at_2000 = [], []
    for seed in range(3):
        sim = _settled(preset("quick").solver.tolerance, acceleration, seed)
        st = sim.state
        x0 = st.position.copy()
        e0 = _energy(st)
        scale = float(st.mass.sum()) * 9.81 * float(sim.diameter.mean())
        for block in range(20):
            sim.solver.advance(100)
            assert _energy(st) - e0 < 1e-3 * scale
            if block == 9:
                at_1000.append(_rms_displacement(sim, x0))
        at_2000.append(_rms_displacement(sim, x0))
    assert np.mean(at_2000) < 0.01
    assert np.mean(at_2000) < 1.3 * np.mean(at_1000)


def test_same_seed_same_run_other_seed_other_run():
    def run(seed):
        sim = simulate(small_pile(seed=seed, **{"drum.rpm": 10.0, "protocol.settle_time": 0.2}))
        return [f.position for f in sim]

    a, b, c = run(3), run(3), run(4)
    for fa, fb in zip(a, b):
        np.testing.assert_array_equal(fa, fb)
    assert not np.array_equal(a[-1], c[-1])


def test_results_do_not_depend_on_the_thread_count():
    """The domain-parallel sweep is one Gauss-Seidel order whatever the threads: identical arrays."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 numba threads")
    out = []
    before = numba.get_num_threads()
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            sim = simulate(small_pile(**{"drum.rpm": 10.0, "protocol.settle_time": 0.2, "solver.domains": 2}))
            out.append([f.position for f in sim])
    finally:
        numba.set_num_threads(before)
    for a, b in zip(*out):
        np.testing.assert_array_equal(a, b)
