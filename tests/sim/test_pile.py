"""A settled pile in a drum at rest stays at rest; the same config and seed give the same run."""

import numpy as np
import pytest

from drumflow.sim import preset, simulate, with_overrides


def small_pile(**over):
    base = {"drum.diameter": 0.06, "beads.count": 120, "protocol.settle_time": 1.0,
            "protocol.transient_turns": 0.0, "protocol.frames": 3, "protocol.record_turns": 0.01}
    base.update(over)
    return with_overrides(preset("quick"), **base)


def _settled(tol):
    sim = simulate(small_pile(**{"solver.tolerance": tol, "protocol.settle_time": 3.0,
                                 "protocol.settle_speed": 1e-5}))
    sim.settle()
    return sim


def _energy(st):
    """Kinetic + potential energy (J/m), gravity along -z."""
    return st.kinetic_energy() + float(np.sum(st.mass * 9.81 * st.position[:, 1]))


def test_settled_pile_stays_at_rest_when_converged():
    """No forcing (drum at rest), NLGS converged tightly: no drift, speeds decay, no energy gain."""
    sim = _settled(1e-7)
    st = sim.state
    d = float(sim.diameter.mean())
    x0 = st.position.copy()
    e0 = _energy(st)
    scale = float(st.mass.sum()) * 9.81 * d
    speeds = []
    for _ in range(10):
        sim.solver.advance(100)
        speeds.append(np.abs(st.velocity).max())
        assert _energy(st) - e0 < 1e-9 * scale
    assert np.abs(st.position - x0).max() / d < 1e-4
    assert speeds[-1] < speeds[0]
    assert sim.solver.stats.max_overlap / d < 0.05


def test_settled_pile_default_tolerance_jitters_but_does_not_creep():
    """At the default tolerance the pile jitters (the relative impulse criterion is met after one
    warm-started sweep while a velocity error of ~1e-4 m/s remains): the jitter stays bounded,
    and the energy it feeds in stays below 1e-3 m g d per bead (measured: it saturates at ~6e-4)."""
    sim = _settled(preset("quick").solver.tolerance)
    st = sim.state
    d = float(sim.diameter.mean())
    x0 = st.position.copy()
    e0 = _energy(st)
    scale = float(st.mass.sum()) * 9.81 * d
    drift = []
    for _ in range(10):
        sim.solver.advance(100)
        drift.append(np.abs(st.position - x0).max() / d)
        assert _energy(st) - e0 < 1e-3 * scale
    assert max(drift) < 0.01
    assert drift[-1] < 2.0 * drift[4] + 1e-4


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
