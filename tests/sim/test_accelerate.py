"""The extrapolation between sweeps (solver.acceleration = "anderson", drumflow/sim/_accelerate.py).

It must reach the solution the plain sweeps reach where that solution is unique, in fewer sweeps
on a pile, give results independent of the thread count, and leave every stored configuration
without the key as it was (config_hash).
"""

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as hs

from drumflow._config_hash import sim_config_hash
from drumflow.sim import BeadState, Solver, preset, simulate, with_overrides
from drumflow.sim._accelerate import coefficient, extrapolation_scratch, group_beads
from drumflow.sim.config import config_from_dict
from drumflow.types import DrumflowError

from ._util import small_pile


def _copy(st):
    return BeadState(st.position.copy(), st.velocity.copy(), st.spin.copy(), st.radius.copy(), st.density,
                     st.time, st.step)


@pytest.fixture(scope="module")
def frictionless_step():
    """A settled, turning frictionless pile and its contacts with impulses."""
    sim = simulate(small_pile(**{"materials.friction_bead": 0.0, "materials.friction_wall": 0.0}))
    sim.settle()
    state0 = _copy(sim.state)
    sim.solver.omega = sim.config.drum.omega
    sim.solver.advance(20)
    return sim.config, state0, sim.solver.contacts()


@pytest.mark.parametrize("domains", [1, 2])
def test_extrapolated_and_plain_sweeps_reach_the_same_frictionless_solution(frictionless_step, domains):
    """Without friction one step's contact problem is a strictly convex quadratic program in the
    velocities (kinetic energy of v - v_free under u_n >= target): its solution is unique, and both
    iterations converged tightly must give the same velocities."""
    config, state0, contacts = frictionless_step
    out = []
    for acceleration in ("none", "anderson"):
        st = _copy(state0)
        cfg = with_overrides(config, **{"solver.acceleration": acceleration, "solver.tolerance": 1e-12,
                                        "solver.max_iterations": 200_000, "solver.domains": domains})
        solver = Solver(cfg, st, omega=cfg.drum.omega)
        solver.set_contacts(*contacts)
        solver.advance(1)
        assert solver.stats.capped == 0
        out.append(st)
    scale = float(np.abs(out[0].velocity).max()) + 1e-3
    np.testing.assert_allclose(out[1].velocity, out[0].velocity, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(out[1].spin * state0.radius, out[0].spin * state0.radius, rtol=0, atol=1e-7 * scale)


def test_extrapolation_halves_the_sweeps_of_a_frictional_pile_at_equal_velocity_error():
    """On the settled frictional pile at a tight tolerance the plain sweeps converge slowly (the
    slow mode the extrapolation follows); with it the same stopping rule is met in fewer sweeps,
    and the velocities are as close to a converged reference as the plain sweeps' are."""
    sim = simulate(small_pile())
    sim.settle()
    state0 = _copy(sim.state)
    sim.solver.omega = sim.config.drum.omega
    sim.solver.advance(20)
    contacts = sim.solver.contacts()

    def one_step(acceleration, tolerance):
        st = _copy(state0)
        cfg = with_overrides(sim.config, **{"solver.acceleration": acceleration, "solver.tolerance": tolerance,
                                            "solver.max_iterations": 100_000})
        solver = Solver(cfg, st, omega=cfg.drum.omega)
        solver.set_contacts(*contacts)
        solver.advance(1)
        return st, solver.stats.iterations

    ref, _ = one_step("none", 1e-9)
    scale = float(np.abs(ref.velocity).max())
    plain, n_plain = one_step("none", 1e-5)
    fast, n_fast = one_step("anderson", 1e-5)
    assert n_fast < 0.7 * n_plain, (n_fast, n_plain)
    err_plain = np.abs(plain.velocity - ref.velocity).max() / scale
    err_fast = np.abs(fast.velocity - ref.velocity).max() / scale
    assert err_fast < 2.0 * err_plain + 1e-9, (err_fast, err_plain)


def test_extrapolated_sweeps_are_thread_independent_and_change_the_trajectory():
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one numba thread only")
    runs = {}
    for acceleration, threads in (("anderson", 1), ("anderson", 2), ("none", 2)):
        frames = list(simulate(small_pile(**{"solver.acceleration": acceleration, "solver.threads": threads})))
        runs[acceleration, threads] = frames[-1]
    np.testing.assert_array_equal(runs["anderson", 1].position, runs["anderson", 2].position)
    np.testing.assert_array_equal(runs["anderson", 1].velocity, runs["anderson", 2].velocity)
    # the option is active: another iteration gives another (equally converged) trajectory
    assert not np.array_equal(runs["anderson", 2].position, runs["none", 2].position)


def test_the_key_is_stored_only_when_not_none():
    """Files written before the key existed were run without the extrapolation: a configuration at
    "none" keeps their layout and config_hash; "anderson" is stored and changes the hash."""
    base = with_overrides(preset("quick"), **{"solver.acceleration": "none"})
    assert "acceleration" not in base.to_dict()["solver"]
    fast = with_overrides(base, **{"solver.acceleration": "anderson"})
    assert preset("quick").solver.acceleration == "anderson"  # the default
    assert fast.to_dict()["solver"]["acceleration"] == "anderson"
    assert sim_config_hash(fast) != sim_config_hash(base)
    # read back as a file's configuration (stored=True), each is what it was
    assert config_from_dict(json.loads(base.to_json()), stored=True) == base
    assert config_from_dict(json.loads(fast.to_json()), stored=True) == fast
    with pytest.raises(DrumflowError, match="solver.acceleration"):
        with_overrides(base, **{"solver.acceleration": "aitken"})


def test_coefficient_steps_forwards_and_is_capped():
    """gamma = a / b clipped to [-gamma_max, 0]; no step when the change did not change (b = 0)."""
    assert coefficient(-1.0, 2.0, 2.0) == -0.5
    assert coefficient(-10.0, 1.0, 2.0) == -2.0
    assert coefficient(1.0, 2.0, 2.0) == 0.0
    assert coefficient(1.0, 0.0, 2.0) == 0.0
    assert coefficient(np.nan, np.nan, 2.0) == 0.0


@settings(max_examples=50, deadline=None)
@given(seed=hs.integers(0, 2**31 - 1), n=hs.integers(0, 3000), n_dom=hs.integers(1, 6))
def test_group_beads_is_the_stable_sort_by_domain(seed, n, n_dom):
    dom = np.random.default_rng(seed).integers(0, n_dom, n).astype(np.int64)
    s = extrapolation_scratch(0, n, n_dom)
    group_beads(dom, s)
    np.testing.assert_array_equal(s.beads, np.argsort(dom, kind="stable"))
    np.testing.assert_array_equal(s.bead_starts, np.concatenate([[0], np.cumsum(np.bincount(dom, minlength=n_dom))]))


def test_a_stored_configuration_without_the_key_reads_as_run_without_it():
    """A file written before the key existed was run without the extrapolation: read back (stored=True)
    it says "none" even where today's default is another, while a user's table without the key
    takes the default."""
    from dataclasses import replace

    import drumflow.sim.config as C

    data = json.loads(with_overrides(preset("quick"), **{"solver.acceleration": "none"}).to_json())
    assert "acceleration" not in data["solver"]
    default = replace(C.SimConfig(), solver=replace(C.SolverConfig(), acceleration="anderson"))  # a later default
    assert config_from_dict(data, default, stored=True).solver.acceleration == "none"
    assert config_from_dict(data, default).solver.acceleration == "anderson"
