"""``drumflow import`` then ``drumflow analyze`` on a real LAMMPS dump, a LIGGGHTS-style dump and a CSV.

The data in tests/data/lammps_drum/ were made by tools/make_lammps_drum_dump.py
(LAMMPS's GRANULAR package, a 2D drum of 300 discs); drum.json holds what that
run had.  LAMMPS is not needed here.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from drumflow.cli import main
from drumflow.io import read_fields, read_trajectory

DATA = Path(__file__).resolve().parents[1] / "data" / "lammps_drum"
TRUTH = json.loads((DATA / "drum.json").read_text())
CSV_COLUMNS = "frame=snapshot,time=t_s,id=particle,x=x_mm,z=y_mm,vx=u_mm_s,vz=v_mm_s,diameter=d_mm,omega=spin_rad_s"
# tokens of the Python API that a command-line user cannot type
PYTHON_WORDS = ("dt=", "min_step", "first_step=", "timestep=", "plane=", "units=", "group=", "diameter=",
                "drum=", "columns=", "Drum(")


def drum_flags():
    dr = TRUTH["drum"]
    return ["--drum-radius", str(dr["radius_m"]), "--rpm", str(dr["rpm"]),
            "--drum-center", str(dr["center_m"][0]), str(dr["center_m"][1]), "--gravity", str(dr["gravity_m_s2"])]


SOURCES = {
    "lammps": [str(DATA / "drum.dump.gz"), "--format", "lammps", "--plane", "xy",
               "--timestep", repr(TRUTH["timestep_s"]), "--first-step", str(TRUTH["first_step"])],
    "liggghts": [*sorted(str(p) for p in (DATA / "liggghts").glob("dump*.liggghts.gz")), "--format", "liggghts",
                 "--plane", "xz", "--timestep", repr(TRUTH["timestep_s"])],
    "csv": [str(DATA / "drum.csv.gz"), "--format", "csv", "--units", "mm", "--columns", CSV_COLUMNS],
}


def run_cli(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err.strip().splitlines()


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    """Each source imported and analysed once through the command line."""
    d = tmp_path_factory.mktemp("imports")
    done = {}
    for name, argv in SOURCES.items():
        h5, nc = d / f"{name}.h5", d / f"{name}.nc"
        assert main(["import", *argv, *drum_flags(), "--out", str(h5)]) == 0, name
        assert main(["analyze", str(h5), "--out", str(nc), "--no-progress"]) == 0, name
        done[name] = (h5, nc)
    return done


def test_the_data_are_small_and_from_lammps():
    assert sum(p.stat().st_size for p in DATA.rglob("*") if p.is_file()) < 1_000_000
    assert (DATA / "drum.dump.gz").stat().st_size < 400_000
    assert TRUTH["producer"].startswith("LAMMPS ")
    import gzip

    with gzip.open(DATA / "drum.dump.gz", "rt") as fh:
        head = [next(fh) for _ in range(9)]
    assert head[0] == "ITEM: TIMESTEP\n" and head[1] == "0\n"  # LAMMPS's default: no ITEM: TIME, no UNITS
    assert head[8].split()[2:] == ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius", "omegaz"]


@pytest.mark.parametrize("name", list(SOURCES))
def test_import_has_the_producing_runs_beads_frames_drum_and_times(name, imported):
    run = read_trajectory(imported[name][0])
    assert run.n_beads == TRUTH["beads"]
    assert run.n_frames == TRUTH["recorded_frames"]
    np.testing.assert_array_equal(run.steps if name != "csv" else np.arange(run.n_frames),
                                  TRUTH["recorded_steps"] if name != "csv" else np.arange(TRUTH["recorded_frames"]))
    np.testing.assert_allclose(run.times, np.array(TRUTH["recorded_steps"]) * TRUTH["timestep_s"], rtol=1e-9)
    dr = TRUTH["drum"]
    assert run.drum.radius == dr["radius_m"] and run.drum.center == tuple(dr["center_m"])
    assert run.drum.omega == pytest.approx(dr["omega_rad_s"], rel=1e-12)
    assert run.drum.gravity == (0.0, -dr["gravity_m_s2"])
    dm = TRUTH["diameter_m"]
    assert run.diameter.mean() == pytest.approx(dm["mean"], rel=1e-5)
    assert run.diameter.min() == pytest.approx(dm["min"], rel=1e-5)
    assert run.diameter.max() == pytest.approx(dm["max"], rel=1e-5)
    assert np.array_equal(run.ids, np.arange(1, TRUTH["beads"] + 1))
    for fr in run.frames():  # every bead inside the drum, spins present
        r = np.hypot(*(fr.position - np.array(dr["center_m"])).T) + 0.5 * run.diameter
        assert r.max() <= dr["radius_m"] * 1.02
        assert fr.angular_velocity is not None


@pytest.mark.parametrize("name", list(SOURCES))
def test_analyze_measures_the_producing_runs_slope(name, imported):
    fields, _ = read_fields(imported[name][1])
    assert fields.n_frames == TRUTH["recorded_frames"] and fields.n_runs == 1
    assert fields.omega_rpm == pytest.approx(TRUTH["drum"]["rpm"], rel=1e-9)
    # the producing run's slope, measured from the top of the pile (drum.json); drumflow's comes from the
    # half-bulk density line: two estimates of one surface
    assert fields.theta_deg == pytest.approx(TRUTH["slope_deg"], abs=2.0)
    # counter-clockwise drum: the surface rises towards +x, as in LAMMPS's frame
    assert float(fields.attrs["lab_slope_deg"]) > 0


def test_the_three_sources_give_the_same_fields(imported):
    ref, _ = read_fields(imported["lammps"][1])
    for name in ("liggghts", "csv"):
        got, _ = read_fields(imported[name][1])
        assert got.theta_deg == pytest.approx(ref.theta_deg, abs=0.2), name
        assert got.vx.shape == ref.vx.shape
        both = np.isfinite(ref.vx) & np.isfinite(got.vx)
        assert both.sum() > 0.8 * np.isfinite(ref.vx).sum()
        np.testing.assert_allclose(got.vx[both], ref.vx[both], atol=0.05, err_msg=name)


def test_first_step_skips_the_filling_phase(tmp_path, capsys):
    argv = [str(DATA / "drum.dump.gz"), "--format", "lammps", "--plane", "xy", "--timestep", repr(TRUTH["timestep_s"])]
    code, out, _ = run_cli(["import", *argv, *drum_flags(), "--out", tmp_path / "all.h5"], capsys)
    assert code == 0
    summary = json.loads(out)
    assert summary["frames"] == TRUTH["dump_frames"] and summary["steps"][0] == 0
    code, out, _ = run_cli(["import", *argv, "--first-step", TRUTH["first_step"], *drum_flags(),
                            "--out", tmp_path / "rec.h5"], capsys)
    assert code == 0 and json.loads(out)["frames"] == TRUTH["recorded_frames"]


def test_default_plane_of_a_2d_lammps_dump_is_xy(tmp_path, capsys):
    """A LAMMPS 'dimension 2' run has z = 0: without --plane the importer takes x, y."""
    argv = [str(DATA / "drum.dump.gz"), "--format", "lammps", "--timestep", repr(TRUTH["timestep_s"]),
            "--first-step", TRUTH["first_step"], *drum_flags()]
    assert run_cli(["import", *argv, "--out", tmp_path / "auto.h5"], capsys)[0] == 0
    assert run_cli(["import", *argv, "--plane", "xy", "--out", tmp_path / "xy.h5"], capsys)[0] == 0
    a, b = read_trajectory(tmp_path / "auto.h5"), read_trajectory(tmp_path / "xy.h5")
    np.testing.assert_array_equal(a.frame(3).position, b.frame(3).position)


# --------------------------------------------------------------------------- errors name the flags


def _h5md_3d(path):
    with h5py.File(path, "w") as f:
        f.create_group("h5md").attrs["version"] = [1, 1]
        g = f.create_group("particles/grains")
        for name in ("position", "velocity"):
            gg = g.create_group(name)
            gg["value"] = np.zeros((2, 3, 3))
            gg["step"] = np.arange(2)
            gg["time"] = np.arange(2.0)
    return path


DUMP = str(DATA / "drum.dump.gz")
CSV = str(DATA / "drum.csv.gz")


@pytest.mark.parametrize("argv, words", [
    ([DUMP, "--format", "lammps", "--plane", "xy", "--drum-radius", "0.1", "--rpm", "15"], ["--timestep"]),
    ([DUMP, "--format", "lammps", "--timestep", "0", "--drum-radius", "0.1", "--rpm", "15"],
     ["--timestep 0.0", "(0, inf)"]),
    ([DUMP, "--format", "lammps", "--timestep", "1e-4", "--units", "furlongs", "--drum-radius", "0.1", "--rpm", "15"],
     ["--units 'furlongs'", "allowed", "si"]),
    ([DUMP, "--format", "lammps", "--timestep", "1e-4", "--plane", "xx", "--drum-radius", "0.1", "--rpm", "15"],
     ["--plane 'xx'", "xz, xy, yz"]),
    ([DUMP, "--format", "lammps", "--timestep", "1e-4", "--first-step", "-5", "--drum-radius", "0.1", "--rpm", "15"],
     ["--first-step -5", "[0, inf)"]),
    ([DUMP, "--format", "lammps", "--timestep", "1e-4", "--first-step", "99999999",
      "--drum-radius", "0.1", "--rpm", "15"],
     ["no frames", "--first-step"]),
    ([DUMP, "--format", "lammps", "--timestep", "1e-4", "--plane", "xz", "--drum-radius", "0.1", "--rpm", "15"],
     ["every atom has the same z", "--plane (now xz"]),
    ([DUMP, "--format", "lammps", "--timestep", "1e-4", "--columns", "x=a", "--drum-radius", "0.1", "--rpm", "15"],
     ["--columns does not apply to --format lammps", "csv"]),
    ([CSV, "--format", "csv", "--timestep", "1e-4", "--drum-radius", "0.1", "--rpm", "15"],
     ["--timestep does not apply to --format csv", "lammps"]),
    ([CSV, "--format", "csv", "--units", "mm", "--drum-radius", "0.1", "--rpm", "15"],
     ["header lacks", "--columns FIELD=NAME"]),
    ([CSV, "--format", "csv", "--columns", "colour=x_mm", "--drum-radius", "0.1", "--rpm", "15"],
     ["--columns: unknown field 'colour'", "allowed"]),
    ([CSV, "--format", "csv", "--columns", CSV_COLUMNS.replace("x=x_mm", "x=px"),
      "--drum-radius", "0.1", "--rpm", "15"],
     ["--columns x=px", "no column 'px'"]),
    ([CSV, "--format", "csv", "--columns", CSV_COLUMNS, "--drum-radius", "0.1", "--rpm", "15"],
     ["outside the drum", "--units"]),
    ([CSV, "--format", "csv", "--units", "mm", "--columns", CSV_COLUMNS], ["--drum-radius"]),
    ([CSV, "--format", "csv", "--units", "mm", "--columns", CSV_COLUMNS, "--drum-radius", "0.1"], ["--omega", "--rpm"]),
    ([CSV, "--format", "csv", "--drum-radius", "0.1", "--omega", "1", "--rpm", "15"], ["--omega", "--rpm", "not both"]),
    ([CSV, "--format", "csv", "--drum-radius", "-0.1", "--rpm", "15"], ["--drum-radius -0.1", "(0, inf)"]),
    ([CSV, "--format", "csv", "--drum-radius", "0.1", "--rpm", "15", "--gravity", "0"], ["--gravity 0.0", "(0, inf)"]),
    (["{tmp}/3d.h5", "--format", "h5md", "--drum-radius", "0.1", "--rpm", "15"], ["3D data", "--plane"]),
    (["{tmp}/3d.h5", "--format", "h5md", "--plane", "xz", "--drum-radius", "0.1", "--rpm", "15"], ["--diameter"]),
    (["{tmp}/3d.h5", "--format", "h5md", "--plane", "xz", "--diameter", "0.003"], ["--drum-radius"]),
    (["{tmp}/3d.h5", "--format", "h5md", "--group", "beads", "--drum-radius", "0.1", "--rpm", "1"], ["--group beads"]),
    (["{tmp}/3d.h5", "--format", "h5md", "--timestep", "1", "--drum-radius", "0.1", "--rpm", "1"],
     ["--timestep does not apply to --format h5md"]),
    (["{tmp}/3d.h5", DUMP, "--format", "h5md", "--plane", "xz", "--diameter", "0.003"],
     ["--format h5md reads one source file, got 2"]),
    (["{tmp}/3d.h5", "--format", "h5md", "--plane", "xz", "--diameter", "-1", "--drum-radius", "0.1", "--rpm", "1"],
     ["--diameter -1.0 is out of range"]),
    ([DUMP, "--format", "lmgc90", "--drum-radius", "0.1", "--rpm", "15"],
     ["--format lmgc90 needs the bodies file: --bodies BODIES.DAT"]),
])
def test_import_mistakes_name_the_flag(argv, words, tmp_path, capsys):
    _h5md_3d(tmp_path / "3d.h5")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code, _, err = run_cli(["import", *argv, "--out", tmp_path / "out.h5"], capsys)
    assert code == 2
    assert len(err) == 1 and err[0].startswith("drumflow import: error:"), err
    for w in words:
        assert w in err[0], (w, err[0])
    for py in PYTHON_WORDS:
        assert py not in err[0], (py, err[0])
    assert not (tmp_path / "out.h5").exists()


def test_vtk_mistakes_name_the_flag(tmp_path, capsys):
    pytest.importorskip("vtkmodules")
    code, _, err = run_cli(["import", DUMP, "--format", "vtk", "--columns", "mass=m", "--drum-radius", "0.1",
                            "--rpm", "15", "--out", tmp_path / "out.h5"], capsys)
    assert code == 2 and err == ["drumflow import: error: --columns: unknown field 'mass' for --format vtk; "
                                 "allowed id, velocity, radius, diameter, omega"]


def test_h5md_import_with_plane_diameter_and_first_step(tmp_path, capsys):
    src = tmp_path / "3d.h5"
    with h5py.File(src, "w") as f:
        f.create_group("h5md").attrs["version"] = [1, 1]
        g = f.create_group("particles/grains")
        pos = np.zeros((4, 3, 3))
        pos[..., 0] = 0.01 * np.arange(3)
        pos[..., 2] = -0.02
        for name, val in (("position", pos), ("velocity", np.ones((4, 3, 3)))):
            gg = g.create_group(name)
            gg["value"] = val
            gg["step"] = 10 * np.arange(4)
            gg["time"] = 0.5 * np.arange(4)
    code, out, err = run_cli(["import", src, "--format", "h5md", "--plane", "xz", "--diameter", "0.003",
                              "--first-step", "15", "--drum-radius", "0.1", "--omega", "2", "--out",
                              tmp_path / "x.h5"], capsys)
    assert code == 0, err
    run = read_trajectory(tmp_path / "x.h5")
    assert list(run.steps) == [20, 30] and run.n_beads == 3
    np.testing.assert_array_equal(run.diameter, np.full(3, 0.003))
    np.testing.assert_array_equal(run.frame(0).position, pos[2][:, [0, 2]])
    assert run.drum.omega == 2.0
