"""A silo's or incline's geometry in the trajectory file (docs/formats.md, section 3): written as
/parameters/geometry, read back as ``run.geometry``; a file without it is a drum (None), and a file
whose stored configuration names a silo gets that silo's geometry."""

from __future__ import annotations

import json

import h5py
import numpy as np

from drumflow.geometry import Geometry
from drumflow.io import TrajectoryWriter, read_trajectory
from drumflow.sim import preset

from .conftest import DRUM, make_diameter, make_frames


def _write(path, **kw):
    with TrajectoryWriter(path, DRUM, make_diameter(5), **kw) as w:
        for fr in make_frames(5, 2):
            w.write(fr)


def test_the_geometry_is_stored_and_read_back(tmp_path):
    geo = Geometry.incline(0.132, 24.0, 3.3e-3, 0.3)
    _write(tmp_path / "a.h5", geometry=geo, config_json=preset("incline").to_json())
    with h5py.File(tmp_path / "a.h5") as f:
        assert f["/parameters/geometry"].attrs["kind"] == "incline"
    run = read_trajectory(tmp_path / "a.h5")
    assert run.geometry.to_json() == geo.to_json()
    assert run.to_run().geometry.to_json() == geo.to_json()


def test_a_file_without_geometry_is_a_drum_and_a_silo_config_gives_its_geometry(tmp_path):
    _write(tmp_path / "drum.h5", config_json=preset("quick").to_json())
    assert read_trajectory(tmp_path / "drum.h5").geometry is None
    silo = preset("silo")
    assert "geometry" in json.loads(silo.to_json()) and "geometry" not in json.loads(preset("quick").to_json())
    _write(tmp_path / "silo.h5", config_json=silo.to_json())
    got = read_trajectory(tmp_path / "silo.h5").geometry
    np.testing.assert_array_equal(got.wall_table(), silo.make_geometry().wall_table())
