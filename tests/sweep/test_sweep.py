"""Sweeps: members coarse-grained separately (serially or on dask workers) merge exactly."""

import numpy as np
import pytest

from drumflow.coarse import coarse_grain
from drumflow.io import read_trajectory
from drumflow.sim import preset, with_overrides
from drumflow.sweep import _Executor, coarse_grain_members, plan_sweep, run_sweep
from drumflow.sweep import tasks
from drumflow.types import DrumflowError


def tiny():
    return with_overrides(preset("quick"), **{
        "drum.diameter": 0.05, "drum.rpm": 10.0, "beads.count": 60, "protocol.settle_time": 0.2,
        "protocol.transient_turns": 0.05, "protocol.record_turns": 0.05, "protocol.frames": 8})


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("members")
    paths = []
    for seed in (0, 1):
        p = d / f"run{seed}.h5"
        tasks.simulate_to_file(with_overrides(tiny(), seed=seed), p)
        paths.append(p)
    return paths


def _same_fields(a, b):
    for name in ("vx", "vz", "T", "nu", "q", "psi", "count"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-12,
                                   equal_nan=True, err_msg=name)
    assert a.theta_deg == pytest.approx(b.theta_deg, abs=1e-12)
    assert (a.n_frames, a.n_runs) == (b.n_frames, b.n_runs)


def test_members_merge_exactly_serial(two_runs):
    """Chan et al.'s merge: per-member accumulators merged == one pass over all runs."""
    ex = _Executor(None, None, progress=False)
    merged = coarse_grain_members(two_runs, ex)
    whole = coarse_grain([read_trajectory(p) for p in two_runs])
    _same_fields(merged, whole)
    assert merged.n_runs == 2 and merged.count.sum() == 2 * 8 * 60


def test_members_merge_exactly_on_dask_workers(two_runs):
    ex = _Executor(2, None, progress=False)
    try:
        merged = coarse_grain_members(two_runs, ex)
    finally:
        ex.close()
    whole = coarse_grain([read_trajectory(p) for p in two_runs])
    _same_fields(merged, whole)


def test_plan_and_refusals(tmp_path):
    members = plan_sweep([2.0, 6.0], 3, tmp_path, base_seed=10)
    assert len(members) == 6 and {m.seed for m in members} == {10, 11, 12}
    assert members[0].path.name == "run00.h5" and members[0].path.parent.name == "rpm2"
    with pytest.raises(DrumflowError, match="runs"):
        plan_sweep([6.0], 0, tmp_path)
    with pytest.raises(DrumflowError, match="workers"):
        _Executor(0, None, progress=False)


def test_sweep_keeps_completed_members(tmp_path):
    cfg = tiny()
    out = tmp_path / "sw"
    first = run_sweep(cfg, [10.0], 1, out, analyze=False, report=False, progress=False)
    path = out / "rpm10" / "run00.h5"
    stamp = path.stat().st_mtime_ns
    assert first["members"][0]["status"] == "simulated"
    assert (out / "sweep.json").exists()
    again = run_sweep(cfg, [10.0], 1, out, analyze=False, report=False, progress=False)
    assert again["members"][0]["status"] == "complete (kept)"
    assert path.stat().st_mtime_ns == stamp
