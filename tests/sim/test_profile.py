"""The solver's phase timers (Solver.profile): named, filled only when profiling, and no change to the run."""

import dataclasses

import numpy as np

from drumflow.sim import preset, simulate, with_overrides
from drumflow.sim._nlgs import PHASE_NAMES, PhaseTimes


def _solver(profile):
    cfg = with_overrides(preset("quick"), **{"drum.diameter": 0.05, "beads.count": 120, "solver.domains": 2})
    solver = simulate(cfg).solver
    solver.profile = profile
    solver.advance(60)  # two numba calls (Solver.CHUNK = 50): the timers add up across them
    return solver


def test_phase_timers_are_named_and_filled_only_when_profiling():
    on, off = _solver(True), _solver(False)
    for a, b in ((on.state.position, off.state.position), (on.state.velocity, off.state.velocity),
                 (on.state.spin, off.state.spin)):
        np.testing.assert_array_equal(a, b)  # reading the clock changes nothing in the run
    assert off.timers == PhaseTimes()
    seconds = dataclasses.asdict(on.timers)
    assert tuple(seconds) == PHASE_NAMES
    assert all(t >= 0.0 for t in seconds.values())
    assert on.timers.nlgs > 0.0 and on.timers.predict > 0.0
