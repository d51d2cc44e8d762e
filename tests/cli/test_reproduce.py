"""drumflow reproduce ends with a few lines a person reads (per fields file K, nu*, slope; where to look)."""

import json

from ..reliability._util import TINY_SWEEP, drumflow, ok, write


def test_reproduce_prints_a_few_lines_and_keeps_the_json_in_sweep_json(tmp_path):
    cfg = write(tmp_path / "tiny.toml", TINY_SWEEP)
    out = tmp_path / "rep"
    p = drumflow("reproduce", "--preset", "quick", "--config", cfg, "--rpm", "30", "--runs", "1", "--out", out,
                 "--formats", "png")
    ok(p)
    lines = p.stdout.strip().splitlines()
    assert len(lines) == 2, p.stdout
    assert lines[0].startswith("30 rpm: K = ") and "nu* = " in lines[0] and "slope = " in lines[0]
    assert lines[1].startswith(f"open {out}/report/report.html")
    manifest = json.loads((out / "sweep.json").read_text())
    assert manifest["fields"] == [str(out / "fields_rpm30.nc")] and (out / "report" / "report.html").is_file()
    # the run records its contact stress, so the report carries the rheology beside the closure
    summary = json.loads((out / "report" / "summary.json").read_text())
    speed = summary["speeds"][0]
    assert speed["rheology_reason"] == "" and speed["rheology_cells"] > 0, speed.get("rheology_reason")
    assert {"stress_maps_rpm30", "rheology_rpm30"} <= set(summary["figures"])
    assert not list((out / "report").glob("*.pdf"))  # the formats asked for, only


SMALL_SILO = """
[beads]
count = 150
[geometry]
kind = "silo"
width = 0.05
height = 0.07
outlet = 0.02
transient_time = 0.2
record_time = 0.2
[protocol]
settle_time = 0.2
frames = 10
[solver]
threads = 1
"""


def test_reproduce_runs_a_silo_end_to_end_with_its_geometry_in_the_files(tmp_path):
    import h5py

    from drumflow.io import read_checkpoint, read_fields

    cfg = write(tmp_path / "silo.toml", SMALL_SILO)
    out = tmp_path / "rep"
    p = drumflow("reproduce", "--preset", "silo", "--config", cfg, "--out", out, "--formats", "png")
    ok(p)
    manifest = json.loads((out / "sweep.json").read_text())
    (fields_path,) = manifest["fields"]
    traj = sorted(out.glob("*/run00.h5"))
    assert len(traj) == 1
    with h5py.File(traj[0]) as f:
        assert f["/parameters/geometry"].attrs["kind"] == "silo"
    summary = read_checkpoint(traj[0]).attrs["summary"]
    summary = json.loads(summary) if isinstance(summary, str) else summary
    assert summary["outflow_beads"] > 0 and len(summary["outflow_series"]) == 10
    fields, result = read_fields(fields_path)
    # the closure's axes: z = 0 on the heap's free surface, the floor below it
    assert fields.attrs["geometry_kind"] == "silo" and fields.attrs["surface_shift_d"] > 5
    assert result.eos is not None and result.eos.K > 0
    figures = {p.stem for p in (out / "report").glob("*.png")}
    assert {"fields_silo", "eos_silo", "collapse"} <= figures  # named after the geometry: it does not turn
    assert p.stdout.startswith("silo: K = ")


SMALL_INCLINE = """
[beads]
count = 120
[geometry]
kind = "incline"
length = 0.066
height = 0.2
angle_deg = 22.0
transient_time = 0.3
record_time = 0.2
[protocol]
settle_time = 0.2
frames = 10
[solver]
threads = 1
"""


def test_an_incline_sweeps_into_fields_on_its_surface_axes(tmp_path):
    # the sweep of reproduce without its report (the silo test above draws one; 12 s of figures less)
    import numpy as np

    from drumflow.io import read_fields

    cfg = write(tmp_path / "incline.toml", SMALL_INCLINE)
    out = tmp_path / "rep"
    ok(drumflow("sweep", "--preset", "incline", "--config", cfg, "--out", out))
    (fields_path,) = json.loads((out / "sweep.json").read_text())["fields"]
    fields, result = read_fields(fields_path)
    assert fields.attrs["geometry_kind"] == "incline" and fields.theta_deg == 22.0
    # periodic in x: every column of the layer is filled, the base about 7 d below the surface
    h = fields.attrs["surface_shift_d"]
    assert 4.0 < h < 10.0
    z = np.asarray(fields.z)
    inside = (z > -h + 1.5) & (z < -1.5)
    assert inside.any() and np.all(np.asarray(fields.count)[inside] > 0)
    assert result.eos is not None
    assert (out / "incline" / "run00.h5").is_file() and fields_path.endswith("fields_incline.nc")
