"""drumflow import --geometry: a silo run of another code (LAMMPS, tests/data/lammps_silo, made by
tools/make_lammps_silo_dump.py) imported with its walls as segments, then analysed on the silo's
axes (docs/formats.md, section 7)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from drumflow.cli import main
from drumflow.io import read_fields, read_trajectory

DATA = Path(__file__).resolve().parents[1] / "data" / "lammps_silo"
PRODUCED = json.loads((DATA / "silo.json").read_text())


def _import(tmp_path, *extra):
    out = tmp_path / "silo.h5"
    argv = ["import", "--format", "lammps", str(DATA / "silo.dump.gz"), "--timestep", str(PRODUCED["timestep_s"]),
            "--geometry", str(DATA / "geometry.toml"), "--out", str(out), *extra]
    return out, main(argv)


def test_a_lammps_silo_imports_with_its_walls_and_analyses_on_the_silo_axes(tmp_path, capsys):
    out, code = _import(tmp_path)
    assert code == 0
    run = read_trajectory(out)
    geo = run.geometry
    assert geo.kind == "silo" and len(geo.segments) == 4
    np.testing.assert_allclose([geo.params["width"], geo.params["outlet"]],
                               [PRODUCED["silo"]["width_m"], PRODUCED["silo"]["outlet_m"]])
    assert run.n_frames == PRODUCED["frames"] and run.n_beads == PRODUCED["beads"]
    # the discharge LAMMPS made: the discs below the floor at each frame, counted by the producing run
    below = [int((f.position[:, 1] < 0.0).sum()) for f in run.frames()]
    assert below == PRODUCED["below_floor_per_frame"]
    fields_path = tmp_path / "silo.nc"
    assert main(["analyze", str(out), "--out", str(fields_path)]) == 0
    fields, result = read_fields(fields_path)
    assert fields.attrs["geometry_kind"] == "silo"
    # the heap stands about 22 d above the floor at the start of the discharge: z = 0 on it
    assert 15.0 < fields.attrs["surface_shift_d"] < 30.0
    assert result.eos is not None and np.isfinite(result.K)
    # the rows below the floor (the discs falling to the catch plane) are out of the fields
    assert np.all(np.asarray(fields.count)[np.asarray(fields.z) < -fields.attrs["surface_shift_d"]] == 0)


@pytest.mark.parametrize("extra, says", [(("--drum-radius", "0.1"), "--geometry replaces the drum options"),
                                         (("--rpm", "6"), "drop --rpm")])
def test_geometry_and_drum_options_together_are_refused(tmp_path, capsys, extra, says):
    out, code = _import(tmp_path, *extra)
    assert code != 0 and says in capsys.readouterr().err


def test_a_bad_geometry_file_is_refused_naming_it(tmp_path, capsys):
    bad = tmp_path / "walls.toml"
    bad.write_text('kind = "silo"\ngravity = [0.0, -9.81]\nsegments = [[[0, 0], [0, 0]]]\nbox = [-1, -1, 1, 1]\n')
    code = main(["import", "--format", "lammps", str(DATA / "silo.dump.gz"), "--geometry", str(bad),
                 "--out", str(tmp_path / "x.h5")])
    err = capsys.readouterr().err
    assert code != 0 and "walls.toml" in err and "zero length" in err
