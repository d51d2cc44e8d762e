"""Sweeps: members coarse-grained separately (serially or on dask workers) merge exactly,
and a sweep's fields equal ``drumflow analyze`` on the same member files."""

import numpy as np
import pytest

from drumflow import pipeline
from drumflow.cli import main
from drumflow.coarse import coarse_grain
from drumflow.io import read_fields, read_trajectory
from drumflow.pipeline import AnalysisOptions, coarse_grain_files
from drumflow.sim import preset, with_overrides
from drumflow.sweep import _Executor, plan_sweep, run_sweep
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
        pipeline.simulate_to_file(with_overrides(tiny(), seed=seed), p)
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
    merged = coarse_grain_files(two_runs, map_fn=ex.map)
    whole = coarse_grain([read_trajectory(p) for p in two_runs])
    _same_fields(merged, whole)
    assert merged.n_runs == 2 and merged.count.sum() == 2 * 8 * 60


def test_members_merge_exactly_on_dask_workers(two_runs):
    ex = _Executor(2, None, progress=False)
    try:
        merged = coarse_grain_files(two_runs, map_fn=ex.map)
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


def test_local_temperature_and_step_mean_velocity_merge_exactly(two_runs):
    """Every option of the file path agrees with the in-memory coarse_grain on the same data."""
    opts = AnalysisOptions(temperature="local", velocity="step_mean", cell=1.5, threshold=0.1)
    merged = coarse_grain_files(two_runs, opts)
    whole = coarse_grain([read_trajectory(p, velocity="step_mean") for p in two_runs],
                         temperature="local", cell=1.5, threshold=0.1)
    _same_fields(merged, whole)
    np.testing.assert_array_equal(merged.phase, whole.phase)
    assert merged.attrs["velocity"] == "step_mean"


def test_step_mean_velocity_is_read_from_its_own_dataset(two_runs):
    """Same frames, other velocity (its physics is tested in tests/sim/test_step_mean.py)."""
    end = read_trajectory(two_runs[0])
    mean = read_trajectory(two_runs[0], velocity="step_mean")
    for a, b in zip(end.frames(), mean.frames()):
        np.testing.assert_array_equal(a.position, b.position)
        assert not np.array_equal(a.velocity, b.velocity)


@pytest.mark.parametrize("cli_opts, opts", [
    (["--temperature", "local", "--threshold", "0.1", "--cell", "1.5"],
     AnalysisOptions(temperature="local", threshold=0.1, cell=1.5)),
    (["--theta", "20", "--velocity", "step_mean"], AnalysisOptions(theta_deg=20.0, velocity="step_mean")),
])
def test_sweep_with_analysis_options_equals_analyze(tmp_path, cli_opts, opts):
    """`drumflow sweep` with non-default analysis options gives the fields of `drumflow analyze`
    on its member files (one code path, drumflow.pipeline)."""
    cfg = tiny()
    out = tmp_path / "sw"
    run_sweep(cfg, [10.0], 2, out, report=False, progress=False, analysis=opts)
    members = sorted((out / "rpm10").glob("run*.h5"))
    assert len(members) == 2
    nc = tmp_path / "analyzed.nc"
    assert main(["analyze", *map(str, members), "--out", str(nc), "--no-progress", *cli_opts]) == 0
    swept, _ = read_fields(out / "fields_rpm10.nc")
    analyzed, _ = read_fields(nc)
    _same_fields(swept, analyzed)
    assert swept.attrs["analysis_options"] == opts.to_dict() == analyzed.attrs["analysis_options"]
    assert swept.attrs["temperature"] == opts.temperature


def test_sweep_recomputes_fields_when_the_analysis_options_change(tmp_path):
    cfg = tiny()
    out = tmp_path / "sw"
    run_sweep(cfg, [10.0], 1, out, report=False, progress=False)
    first, _ = read_fields(out / "fields_rpm10.nc")
    run_sweep(cfg, [10.0], 1, out, report=False, progress=False,
              analysis=AnalysisOptions(cell=2.0))
    second, _ = read_fields(out / "fields_rpm10.nc")
    assert first.attrs["cell_d"] == 1.0 and second.attrs["cell_d"] == 2.0


def test_analyze_gives_one_run_time_block_errors_and_several_runs_packing_errors(two_runs, tmp_path):
    """One trajectory: the jackknife over its consecutive time blocks; two: over the two files. The
    whole (every field) is the same with or without the subsets, and the spread survives the file."""
    one, _ = pipeline.analyze_files(two_runs[:1], tmp_path / "one.nc", AnalysisOptions(time_blocks=4),
                                    log=lambda m: None)
    plain, _ = pipeline.analyze_files(two_runs[:1], tmp_path / "plain.nc", AnalysisOptions(time_blocks=0),
                                      log=lambda m: None)
    _same_fields(one, plain)
    _, r1 = read_fields(tmp_path / "one.nc")
    assert read_fields(tmp_path / "plain.nc")[1].spread is None
    s = r1.spread
    assert (s.kind, s.n_subsets, s.frames_per_subset) == ("time blocks", 4.0, 2.0)
    assert np.isfinite(s.slope_deg).all() and s.slope_deg.shape == (4,)
    # too few frames for the blocks asked (2 per block at least): no subsets, no error
    pipeline.analyze_files(two_runs[:1], tmp_path / "few.nc", AnalysisOptions(time_blocks=5), log=lambda m: None)
    assert read_fields(tmp_path / "few.nc")[1].spread is None
    pipeline.analyze_files(two_runs, tmp_path / "two.nc", log=lambda m: None)
    f2, r2 = read_fields(tmp_path / "two.nc")
    s2 = r2.spread
    # the per-frame observables of both runs, in member order, and a stationarity verdict per run
    assert list(f2.series["run"]) == [0.0] * 8 + [1.0] * 8 and np.isfinite(f2.series["kinetic_energy"]).all()
    assert list(r2.steady.frames) == [8.0, 8.0] and r2.steady.steady.shape == (2,)
    assert (s2.kind, s2.n_subsets, s2.frames_per_subset) == ("packings", 2.0, 8.0)
    # each leave-one-out set of two files is the other file: its slope is that file's own (measured
    # with the mean diameter of both)
    from drumflow.coarse import free_surface_slope, mean_diameter, surface_density

    runs = [read_trajectory(p) for p in two_runs]
    d = mean_diameter(runs)
    slopes = [free_surface_slope(surface_density(r, d))["theta_deg"] for r in runs]
    np.testing.assert_allclose(s2.slope_deg, slopes[::-1], rtol=1e-12)
