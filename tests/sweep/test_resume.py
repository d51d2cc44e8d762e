"""Interrupted runs resume exactly; completed work is never silently overwritten."""

import numpy as np
import pytest

from drumflow.io import TrajectoryWriter, read_checkpoint, read_trajectory
from drumflow.sim import preset, with_overrides
from drumflow import pipeline as tasks
from drumflow.types import DrumflowError


def tiny():
    return with_overrides(preset("quick"), **{
        "drum.diameter": 0.05, "drum.rpm": 10.0, "beads.count": 60, "protocol.settle_time": 0.2,
        "protocol.transient_turns": 0.02, "protocol.record_turns": 0.05, "protocol.frames": 25})


def test_interrupted_run_resumes_to_the_same_trajectory(tmp_path, monkeypatch):
    cfg = tiny()
    full = tmp_path / "full.h5"
    tasks.simulate_to_file(cfg, full)

    cut = tmp_path / "cut.h5"
    real_write = TrajectoryWriter.write
    calls = {"n": 0}

    def failing_write(self, frame):
        calls["n"] += 1
        if calls["n"] == 16:
            raise KeyboardInterrupt
        real_write(self, frame)

    monkeypatch.setattr(TrajectoryWriter, "write", failing_write)
    with pytest.raises(KeyboardInterrupt):
        tasks.simulate_to_file(cfg, cut)
    monkeypatch.setattr(TrajectoryWriter, "write", real_write)
    assert read_trajectory(cut).n_frames == 15
    assert read_checkpoint(cut).n_frames == 10

    tasks.simulate_to_file(cfg, cut, resume=True)
    a, b = read_trajectory(full), read_trajectory(cut)
    assert a.n_frames == b.n_frames == cfg.protocol.frames
    for fa, fb in zip(a.frames(), b.frames()):
        assert fa.step == fb.step
        np.testing.assert_array_equal(fa.position, fb.position)
        np.testing.assert_array_equal(fa.velocity, fb.velocity)
    assert tasks.run_is_complete(cut)


def test_existing_output_is_not_overwritten(tmp_path):
    cfg = tiny()
    out = tmp_path / "r.h5"
    out.write_bytes(b"precious")
    with pytest.raises(DrumflowError, match="--force"):
        tasks.simulate_to_file(cfg, out)
    assert out.read_bytes() == b"precious"
