"""The simulator's typed checkpoint: what it stores, and that resuming from it changes nothing."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drumflow.sim import RunCheckpoint, Simulation, preset, with_overrides
from drumflow.types import DrumflowError


def _tiny():
    cfg = preset("quick")
    return with_overrides(cfg, **{"beads.count": 60, "protocol.frames": 2, "protocol.record_turns": 0.01,
                                "protocol.transient_turns": 0.0, "protocol.settle_time": 0.05})


def test_store_round_trip_keeps_every_entry():
    """to_store -> from_store is the identity on a checkpoint taken after settling."""
    sim = Simulation(_tiny())
    sim.settle()
    ck = sim.checkpoint().with_summary({"beads": 60})
    arrays, attrs = ck.to_store()
    assert isinstance(attrs["config"], str) and json.loads(attrs["fill"])["count"] == sim.fill.count
    back = RunCheckpoint.from_store(arrays, attrs)
    assert back.config == ck.config and back.fill == ck.fill and back.summary == {"beads": 60}
    for name in RunCheckpoint._ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(ck, name))
    assert (back.step, back.time, back.phase) == (ck.step, ck.time, "transient")


def test_missing_entry_and_bad_phase_are_refused_by_name():
    sim = Simulation(_tiny())
    arrays, attrs = sim.checkpoint().to_store()
    del attrs["settle_time"]
    with pytest.raises(DrumflowError, match="missing entry 'settle_time'"):
        RunCheckpoint.from_store(arrays, attrs)
    arrays, attrs = sim.checkpoint().to_store()
    with pytest.raises(DrumflowError, match="phase 'spinning' is not one of fill, transient, record, done"):
        RunCheckpoint.from_store(arrays, dict(attrs, phase="spinning"))


def test_resume_with_other_threads_gives_the_same_frames():
    """Conservation of the trajectory: the thread count is result-neutral, so frames after a resume
    on another thread count are bit-identical to the uninterrupted run's."""
    cfg = _tiny()
    whole = list(Simulation(cfg))
    sim = Simulation(cfg)
    it = iter(sim)
    first = next(it)
    resumed = Simulation.from_checkpoint(sim.checkpoint(), threads=cfg.solver.threads + 1)
    assert resumed.config.solver.threads == cfg.solver.threads + 1
    rest = list(resumed)
    assert len(rest) == len(whole) - 1
    np.testing.assert_array_equal(first.position, whole[0].position)
    for a, b in zip(rest, whole[1:]):
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.velocity, b.velocity)
