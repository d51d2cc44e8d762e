"""Importer options of ``drumflow import``: CSV column mapping, radius, first_step, the default plane."""

from __future__ import annotations

import pytest

from drumflow.cli import _import_drum, _import_options
from drumflow.io import import_csv, import_lammps
from drumflow.io.importers import parse_columns
from drumflow.types import DrumflowError

from .conftest import DRUM, make_diameter, make_frames
from .test_importers import IDS, N, check_import, csv_text, dump_text


def _renamed(text: str, names: dict[str, str]) -> str:
    lines = text.splitlines(keepends=True)
    header = lines[1].rstrip("\n").split(",")
    lines[1] = ",".join(names.get(c, c) for c in header) + "\n"
    return "".join(lines)


def test_csv_column_mapping_radius_and_first_step(tmp_path):
    frames, d = make_frames(N, 4), make_diameter(N)
    cols = ["frame", "time", "id", "x", "z", "vx", "vz", "diameter", "omega", "step"]
    text = csv_text(frames, d / 2, IDS, columns=cols)  # the 'diameter' column now holds radii
    names = {"frame": "Snap", "time": "T", "id": "PID", "x": "X1", "z": "X2", "vx": "V1", "vz": "V2",
             "diameter": "R", "omega": "W", "step": "N"}
    src = tmp_path / "own.csv"
    src.write_text(_renamed(text, names))
    mapping = {"frame": "snap", "time": "t", "id": "pid", "x": "x1", "z": "x2", "vx": "v1", "vz": "v2",
               "radius": "r", "omega": "w", "step": "n"}
    run = import_csv(src, tmp_path / "run.h5", DRUM, columns=mapping)
    check_import(run, frames, d, IDS)
    spec = ",".join(f"{k}={v.upper()}" for k, v in mapping.items())  # the --columns form, any case
    run = import_csv(src, tmp_path / "run2.h5", DRUM, columns=spec, first_step=frames[2].step)
    check_import(run, frames[2:], d, IDS)
    with pytest.raises(DrumflowError, match=r"no frames at or after step 100000 \(first_step\)"):
        import_csv(src, tmp_path / "run3.h5", DRUM, columns=mapping, first_step=100000)
    assert not (tmp_path / "run3.h5").exists()


@pytest.mark.parametrize("spec, words", [
    ("x", ["'x' is not FIELD=NAME"]),
    ("speed=v", ["unknown field 'speed'", "frame, time, id"]),
    ("x=a,x=b", ["'x' is mapped twice"]),
    ("x=a,z=a", ["'a' is mapped to two fields"]),
    ("diameter=d,radius=r", ["diameter or radius, not both"]),
    ("x=", ["empty column name"]),
])
def test_columns_spec_errors(spec, words):
    with pytest.raises(DrumflowError) as e:
        parse_columns(spec)
    assert str(e.value).startswith("columns: ") and "--" not in str(e.value)  # the keyword, not the flag
    for w in words:
        assert w in str(e.value)


def test_lammps_repeated_unused_column_is_ignored_a_repeated_used_one_refused(tmp_path):
    frames, d = make_frames(N, 2), make_diameter(N)
    text = dump_text(frames, d, IDS, plane="xz")
    src = tmp_path / "dump.liggghts"
    src.write_text(text.replace("ITEM: ATOMS id type x", "ITEM: ATOMS id fx x"))  # 'fx' twice, never read
    check_import(import_lammps(src, tmp_path / "a.h5", DRUM, plane="xz"), frames, d, IDS)
    src.write_text(text.replace("ITEM: ATOMS id type x", "ITEM: ATOMS id x x"))
    with pytest.raises(DrumflowError, match="lists column 'x' twice"):
        import_lammps(src, tmp_path / "b.h5", DRUM, plane="xz")


def test_lammps_default_plane_follows_the_constant_axis(tmp_path):
    frames, d = make_frames(N, 2), make_diameter(N)
    for plane in ("xy", "yz", "xz"):
        text = dump_text(frames, d, IDS, plane=plane)
        normal = "xyz"[3 - "xyz".index(plane[0]) - "xyz".index(plane[1])]
        # make the normal coordinate exactly constant, as in a 2D run
        lines = text.splitlines(keepends=True)
        out, cols = [], None
        for ln in lines:
            if ln.startswith("ITEM: ATOMS"):
                cols = ln.split()[2:]
                out.append(ln)
                continue
            toks = ln.split()
            if cols and len(toks) == len(cols) and not ln.startswith("ITEM"):
                toks[cols.index(normal)] = "0"
                ln = " ".join(toks) + "\n"
            elif ln.startswith("ITEM"):
                cols = None
            out.append(ln)
        src = tmp_path / f"dump.{plane}"
        src.write_text("".join(out))
        run = import_lammps(src, tmp_path / f"{plane}.h5", DRUM)
        check_import(run, frames, d, IDS)


def test_cli_option_helpers():
    assert _import_options("lammps", timestep=1e-4, units=None, first_step=5, plane="xy", columns=None) == {
        "timestep": 1e-4, "first_step": 5, "plane": "xy"}
    with pytest.raises(DrumflowError, match="--group does not apply to --format csv"):
        _import_options("csv", group="beads")
    with pytest.raises(DrumflowError, match=r"^first_step 1.5 is out of range"):
        import_lammps("nothing", "x.h5", DRUM, first_step=1.5)
    drum = _import_drum("csv", radius=0.2, center=(0.1, -0.1), omega=None, rpm=6.0, gravity=9.0)
    assert drum.radius == 0.2 and drum.center == (0.1, -0.1) and drum.gravity == (0.0, -9.0)
    assert drum.omega == pytest.approx(0.6283185307179586)
    assert _import_drum("h5md", radius=None, center=(0, 0), omega=None, rpm=None, gravity=9.81) is None


def test_option_errors_name_keywords_and_translate_to_flags():
    import pickle

    from drumflow.io._options import Option, OptionError

    e = OptionError("f.dump:3", "no 'ITEM: TIME'; pass ", Option("timestep", "S"), ", or check ", Option("first_step"),
                    " and ", Option("fmt", "vtk", api="import_vtk"))
    assert isinstance(e, DrumflowError)
    assert str(e) == "f.dump:3: no 'ITEM: TIME'; pass timestep S, or check first_step and import_vtk"
    assert e.naming(lambda k: "--" + k.replace("_", "-")) == \
        "f.dump:3: no 'ITEM: TIME'; pass --timestep S, or check --first-step and --fmt vtk"
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is OptionError and str(back) == str(e) and back.parts == e.parts


def test_units_and_plane_errors_name_the_api_keywords(tmp_path):
    """From Python the message names the keyword (units, plane); drumflow import names its flags
    (tests/cli/test_import.py)."""
    frames, d = make_frames(N, 2), make_diameter(N)
    src = tmp_path / "run.dump"
    src.write_text(dump_text(frames, d / 2, IDS))
    with pytest.raises(DrumflowError, match=r"units 'furlongs' is unknown") as err:
        import_lammps(src, tmp_path / "a.h5", DRUM, units="furlongs")
    assert "--units" not in str(err.value)
    with pytest.raises(DrumflowError, match=r"plane 'xx' is not two different axes") as err:
        import_lammps(src, tmp_path / "b.h5", DRUM, plane="xx")
    assert "--plane" not in str(err.value)
