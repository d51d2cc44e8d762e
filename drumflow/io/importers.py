"""Import trajectories from other tools into drumflow's H5MD layout (``drumflow import``, docs/formats.md).

Every text importer is a reader that yields one frame at a time as :class:`~drumflow.io._ingest.Particles`
(each value checked where it stands in the file); :func:`~drumflow.io._ingest.ingest` makes the checks
every format shares and writes the H5MD file (``--format vtk`` is such a reader too, in
:mod:`drumflow.io.vtk_particles`).  Each returns the written file opened with
:func:`~drumflow.io.h5md.read_trajectory`.  Errors are one-line
:class:`~drumflow.types.DrumflowError` messages naming the file, the line
number and, where it applies, the column.  An option at fault is named by its
``drumflow import`` flag (``--timestep``, ``--units``, ``--first-step``,
``--plane``, ``--columns``, ...); the Python keyword is the same word with
underscores (``timestep=``, ``units=``, ``first_step=``, ``plane=``,
``columns=``).

Beads are stored sorted by id, so bead order is fixed across frames, and the
source ids are kept in ``/particles/beads/id``.
"""

from __future__ import annotations

import gzip
import io
import json
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ..types import Drum, DrumflowError
from ._common import fail, plane_axes, prepare_output, require_file, unit_system
from ._ingest import Particles, ingest
from .h5md import H5MDRun, copy_trajectory, read_trajectory

__all__ = ["import_lammps", "import_csv", "import_h5md", "import_trajectory", "parse_columns", "cli_options",
           "cli_drum", "IMPORT_FORMATS", "CSV_FIELDS"]

IMPORT_FORMATS = ("lammps", "liggghts", "csv", "h5md", "vtk", "lmgc90")


def _check_first_step(first_step) -> None:
    if first_step is None:
        return
    if isinstance(first_step, bool) or not isinstance(first_step, (int, np.integer)) or first_step < 0:
        raise DrumflowError(f"--first-step {first_step!r} is out of range: allowed an integer step in [0, inf)")


def _check_timestep(timestep) -> None:
    if timestep is None:
        return
    ok = isinstance(timestep, (int, float, np.floating, np.integer)) and not isinstance(timestep, bool)
    if not ok or not np.isfinite(timestep) or timestep <= 0:
        raise DrumflowError(f"--timestep {timestep!r} is out of range: allowed (0, inf) in the dump's time units")


def _open_text(path: Path):
    require_file(path, "a text file")
    try:
        if path.suffix == ".gz":
            return io.TextIOWrapper(gzip.open(path, "rb"), encoding="utf-8", errors="replace")
        return open(path, encoding="utf-8", errors="replace")
    except OSError as exc:
        raise fail(path, f"cannot open ({exc.strerror or exc})") from None


def _guarded(path: Path, frames: Iterator) -> Iterator:
    """The frames of a text source, with a damaged or truncated gzip stream reported in one line."""
    try:
        yield from frames
    except EOFError:
        raise fail(path, "is corrupt: the gzip stream ends before its end marker (a truncated file); "
                         "copy it again or regenerate it") from None
    except (gzip.BadGzipFile, zlib.error) as exc:
        raise fail(path, f"is corrupt: not a valid gzip stream ({exc}); copy it again or regenerate it") from None
    except OSError as exc:
        raise fail(path, f"cannot read ({exc.strerror or exc})") from None


def _sources(src) -> list[Path]:
    if isinstance(src, (str, Path)):
        return [Path(src)]
    paths = [Path(p) for p in src]
    if not paths:
        raise DrumflowError("no source file given")
    return paths


def _bad_value(path, line_no: int, lines: Sequence[str], columns: Sequence[str], first_line: int) -> DrumflowError:
    """Locate the first malformed number in a block of rows."""
    for i, line in enumerate(lines):
        toks = line.split()
        if len(toks) != len(columns):
            return fail(f"{path}:{first_line + i}",
                        f"row has {len(toks)} values but the header lists {len(columns)} columns")
        for j, t in enumerate(toks):
            try:
                float(t)
            except ValueError:
                return fail(f"{path}:{first_line + i}", f"column {j + 1} ({columns[j]!r}): {t!r} is not a number")
    return fail(f"{path}:{line_no}", "malformed rows")


# --------------------------------------------------------------------------- LAMMPS


@dataclass
class _DumpFrame:
    path: Path
    line: int  # line of 'ITEM: TIMESTEP'
    step: int
    time: float | None
    units: str | None
    box: np.ndarray | None  # (3, 2) lo, hi (orthogonal bounds)
    triclinic: bool
    columns: list[str]
    data: np.ndarray | None  # (n, ncols), None when skipped
    atoms_line: int  # line of the first atom row


def _iter_dump(path: Path, min_step: int | None) -> Iterator[_DumpFrame]:
    """Frames of one LAMMPS/LIGGGHTS text dump (``dump custom`` format)."""
    with _open_text(path) as fh:
        ln = 0

        def nextline(what):
            nonlocal ln
            line = fh.readline()
            if not line:
                raise fail(f"{path}:{ln}", f"file ends while reading {what}")
            ln += 1
            return line

        def value(what, kind):
            line = nextline(what)
            try:
                return kind(line.split()[0])
            except (ValueError, IndexError):
                raise fail(f"{path}:{ln}", f"{what}: {line.strip()!r} is not a valid {kind.__name__}") from None

        while True:
            line = fh.readline()
            if not line:
                return
            ln += 1
            if not line.strip():
                continue
            if not line.startswith("ITEM: TIMESTEP"):
                raise fail(f"{path}:{ln}",
                           f"expected 'ITEM: TIMESTEP', got {line.strip()[:60]!r} (not a LAMMPS text dump?)")
            start = ln
            step = value("TIMESTEP", int)
            time = None
            units = None
            n_atoms = None
            box = None
            triclinic = False
            while True:
                line = nextline("the frame header")
                if not line.startswith("ITEM:"):
                    raise fail(f"{path}:{ln}", f"expected an 'ITEM:' line, got {line.strip()[:60]!r}")
                item = line[5:].strip()
                if item.startswith("TIME"):
                    time = value("TIME", float)
                elif item.startswith("UNITS"):
                    units = nextline("UNITS").strip()
                elif item.startswith("NUMBER OF ATOMS"):
                    n_atoms = value("NUMBER OF ATOMS", int)
                    if n_atoms < 0:
                        raise fail(f"{path}:{ln}", f"negative NUMBER OF ATOMS {n_atoms}")
                elif item.startswith("BOX BOUNDS"):
                    triclinic = "xy" in item.split()[2:]
                    rows = []
                    for _ in range(3):
                        bl = nextline("BOX BOUNDS")
                        try:
                            rows.append([float(t) for t in bl.split()[:2]])
                        except ValueError:
                            raise fail(f"{path}:{ln}", f"BOX BOUNDS: {bl.strip()!r} is not two numbers") from None
                        if len(rows[-1]) != 2:
                            raise fail(f"{path}:{ln}", f"BOX BOUNDS: {bl.strip()!r} is not two numbers")
                    box = np.array(rows)
                elif item.startswith("ATOMS"):
                    columns = item.split()[1:]
                    if not columns:
                        raise fail(f"{path}:{ln}", "ITEM: ATOMS lists no columns")
                    break
                else:
                    raise fail(f"{path}:{ln}", f"unsupported item 'ITEM: {item[:40]}'")
            if n_atoms is None:
                raise fail(f"{path}:{ln}", f"frame of step {step} has no 'ITEM: NUMBER OF ATOMS' before ITEM: ATOMS")
            header_line = ln
            atoms_line = ln + 1
            lines = []
            for _ in range(n_atoms):
                row = fh.readline()
                if not row or (not row.endswith("\n") and len(lines) + 1 < n_atoms):
                    if row:
                        ln += 1
                    raise fail(f"{path}:{ln}", f"file ends inside the ATOMS block of step {step} (line {header_line}): "
                                               f"{len(lines)} of {n_atoms} atoms")
                ln += 1
                lines.append(row)
            data = None
            if min_step is None or step >= min_step:
                try:
                    data = np.array([r.split() for r in lines], dtype=np.float64)
                    if data.shape != (n_atoms, len(columns)) and n_atoms > 0:
                        raise ValueError
                except ValueError:
                    raise _bad_value(path, atoms_line, lines, columns, atoms_line) from None
                if n_atoms == 0:
                    data = np.zeros((0, len(columns)))
            yield _DumpFrame(path, start, step, time, units, box, triclinic, columns, data, atoms_line)


def _col(fr: _DumpFrame, names: Sequence[str], what: str, required: bool = True) -> int | None:
    """Index of the first of ``names`` in ITEM: ATOMS; a column that is read must appear once."""
    for n in names:
        if n in fr.columns:
            if fr.columns.count(n) > 1:
                raise fail(f"{fr.path}:{fr.atoms_line - 1}",
                           f"ITEM: ATOMS lists column {n!r} twice ({' '.join(fr.columns)})")
            return fr.columns.index(n)
    if required:
        raise fail(
            f"{fr.path}:{fr.atoms_line - 1}",
            f"ITEM: ATOMS has no column {' or '.join(repr(n) for n in names)} for {what} "
            f"(columns: {' '.join(fr.columns)})",
        )
    return None


def import_lammps(
    src,
    out,
    drum: Drum,
    *,
    force: bool = False,
    plane: str | None = None,
    units: str | None = None,
    timestep: float | None = None,
    first_step: int | None = None,
    config_json: str | None = None,
    check_drum: bool = True,
) -> H5MDRun:
    """Import a LAMMPS/LIGGGHTS text dump (``dump custom``, optionally .gz) into H5MD.

    src    : a dump file, or a sequence of files read in the given order
             (frames with the same step as the previous frame are skipped, a
             decreasing step is an error)
    out    : the H5MD file to write (refused if it exists, unless ``force``)
    drum   : the drum in the 2D lab frame of the chosen plane (SI)
    plane  : the two dump axes forming the 2D (x right, z up): 'xz', 'xy' or
             'yz'; default: the two axes that vary when the first frame's
             third coordinate is constant (a LAMMPS ``dimension 2`` run: 'xy'),
             else 'xz'.  The CCW spin of the 2D convention is ``-omegay`` for
             'xz' (+y points into the page when x is right and z up, so a
             positive omegay is clockwise), ``+omegaz`` for 'xy', ``+omegax``
             for 'yz'
    units  : the dump's LAMMPS unit style: 'si' (m, s), 'cgs' (cm, s),
             'micro', 'nano' ('lammps-si' = 'si'); default: the dump's
             ``ITEM: UNITS`` if present, else 'si'
    timestep : the LAMMPS timestep (dump time units), to compute
             time = step * timestep for frames without ``ITEM: TIME`` (LAMMPS
             writes that item only with ``dump_modify ... time yes``)
    first_step : skip frames before this step (e.g. the filling phase)
    check_drum : refuse when first-frame beads lie outside the drum (catches a
             wrong plane, unit or drum)

    Columns are found by header name, in any order: ``id``; positions ``x``/``xu``
    (or scaled ``xs``/``xsu``, orthogonal boxes) for the plane's axes; velocities
    ``vx vy vz``; ``radius`` (diameter = 2 radius) or ``diameter``; optional
    ``omegax omegay omegaz`` (angular velocity, rad per time unit).  Other
    columns (forces, image flags, LIGGGHTS's repeated ``type``) are ignored.
    Atoms are sorted by id; every frame must hold the same ids and diameters.
    """
    sources = _sources(src)
    _check_first_step(first_step)
    _check_timestep(timestep)
    if plane is not None:
        plane_axes(plane, sources[0])
    if units is not None:
        unit_system(units, sources[0])
    out = prepare_output(out, force, "trajectory file")
    found = {}  # what the first frame decides: the plane and the unit style, recorded in the configuration

    def config() -> str:
        return config_json or json.dumps({"source": [str(p) for p in sources], "format": "lammps",
                                          "plane": found["plane"], "units": found["units"], "timestep": timestep,
                                          "first_step": first_step})

    return ingest(_dump_particles(sources, plane, units, timestep, first_step, found), out, drum, config,
                  force=True, check_drum=check_drum, hint=f"--plane (now {plane or 'from the first frame'}), --units",
                  noun="atoms")


def _dump_particles(sources, plane, units, timestep, first_step, found) -> Iterator[Particles]:
    """The frames of LAMMPS/LIGGGHTS text dumps as Particles, each value checked where it stands."""
    axes = None if plane is None else plane_axes(plane, sources[0])
    ax = "xyz"
    last_step = None
    length = tscale = None
    n_yielded = 0
    for path in sources:
        for fr in _guarded(path, _iter_dump(path, first_step)):
            if fr.data is None:
                continue
            where = f"{path}:{fr.line}"
            if last_step is not None and fr.step == last_step:
                continue  # the same frame again at a file boundary
            if last_step is not None and fr.step < last_step:
                raise fail(where, f"step {fr.step} comes after step {last_step} (files out of order?)")
            if length is None:
                style = units if units is not None else (fr.units or "si")
                if units is not None and fr.units and fr.units.lower() != str(units).lower().replace("lammps-", ""):
                    raise fail(where, f"dump says ITEM: UNITS {fr.units} but --units {units} was given")
                length, tscale = unit_system(style, where)
                found["units"] = units or fr.units or "si"
            if axes is None:
                plane = _auto_plane(fr)
                axes = plane_axes(plane, where)
            found["plane"] = plane
            a, b, c, sign = axes
            i_id = _col(fr, ["id"], "the atom ids")
            pos_cols = []
            for k in (a, b):
                nm = ax[k]
                j = _col(fr, [nm, nm + "u", nm + "s", nm + "su"], f"the {nm} position")
                scaled = fr.columns[j].endswith("s") or fr.columns[j].endswith("su")
                pos_cols.append((j, scaled, k))
            i_v = [_col(fr, ["v" + ax[k]], f"the {ax[k]} velocity") for k in (a, b)]
            i_r = _col(fr, ["radius"], "", required=False)
            i_d = _col(fr, ["diameter"], "", required=False)
            if i_r is None and i_d is None:
                _col(fr, ["radius", "diameter"], "the bead size")
            i_w = _col(fr, ["omega" + ax[c]], "", required=False)
            data = fr.data
            used = [i_id, *(j for j, _, _ in pos_cols), *i_v, *(j for j in (i_r, i_d, i_w) if j is not None)]
            bad = ~np.isfinite(data[:, used])
            if bad.any():  # named "inf" or "nan" as in the file, with its line and column
                r, k = (int(v[0]) for v in np.nonzero(bad))
                j = used[k]
                raise fail(f"{path}:{fr.atoms_line + r}",
                           f"column {j + 1} ({fr.columns[j]!r}): {float(data[r, j])!r} is not finite")
            ids_f = data[:, i_id]
            ids = ids_f.astype(np.int64)
            if np.any(ids != ids_f):
                j = int(np.flatnonzero(ids != ids_f)[0])
                raise fail(f"{path}:{fr.atoms_line + j}", f"column {i_id + 1} ('id'): {ids_f[j]!r} is not an integer")
            if ids.size == 0:
                raise fail(where, f"step {fr.step} holds no atoms")
            d = 2.0 * data[:, i_r] * length if i_d is None else data[:, i_d] * length
            if n_yielded == 0 and not (np.isfinite(d) & (d > 0)).all():
                raise fail(f"{path}:{fr.atoms_line + int(np.flatnonzero(~(d > 0))[0])}", "bead size is not positive")
            pos = np.empty((ids.size, 2))
            for col, (j, scaled, k) in enumerate(pos_cols):
                v = data[:, j]
                if scaled:
                    if fr.box is None or fr.triclinic:
                        raise fail(where, f"scaled coordinate column {fr.columns[j]!r} needs orthogonal "
                                          "ITEM: BOX BOUNDS")
                    lo, hi = fr.box[k]
                    v = lo + v * (hi - lo)
                pos[:, col] = v * length
            vel = np.stack([data[:, i_v[0]], data[:, i_v[1]]], axis=1) * (length / tscale)
            spin = None if i_w is None else sign * data[:, i_w] / tscale
            if fr.time is not None:
                t = fr.time * tscale
            elif timestep is not None:
                t = fr.step * float(timestep) * tscale
            else:
                raise fail(where, "the dump has no 'ITEM: TIME' (LAMMPS's default); pass --timestep S, the LAMMPS "
                                  "timestep in the dump's time units, to compute time = step x S")
            n_yielded += 1
            last_step = fr.step
            yield Particles(where=where, step=fr.step, time=t, ids=ids, position=pos, velocity=vel, diameter=d,
                            spin=spin)
    if n_yielded == 0:
        raise fail(sources[0], "no frames found" + (f" at or after step {first_step} (--first-step)"
                                                    if first_step is not None else ""))


def _auto_plane(fr: _DumpFrame) -> str:
    """The drum plane of a dump: the two axes left when one coordinate is constant (or absent), else 'xz'."""
    flat = []
    for k, nm in enumerate("xyz"):
        j = next((fr.columns.index(n) for n in (nm, nm + "u", nm + "s", nm + "su") if n in fr.columns), None)
        if j is None or fr.data.shape[0] == 0 or np.ptp(fr.data[:, j]) == 0.0:
            flat.append(k)
    if len(flat) == 1:
        return "".join(nm for k, nm in enumerate("xyz") if k != flat[0])
    return "xz"


# --------------------------------------------------------------------------- CSV

_CSV_REQUIRED = ("frame", "time", "id", "x", "z", "vx", "vz")
_CSV_SIZE = ("diameter", "radius")  # one of them
_CSV_OPTIONAL = ("omega", "step")
CSV_FIELDS = _CSV_REQUIRED + _CSV_SIZE + _CSV_OPTIONAL


def parse_columns(spec) -> dict[str, str]:
    """``--columns`` mapping: 'x=px,z=py' or a mapping -> {drumflow field: the file's column name}.

    Fields: frame, time, id, x, z, vx, vz, diameter or radius, omega, step
    (see :func:`import_csv`); names are matched case-insensitively.
    """
    if spec is None:
        return {}
    if isinstance(spec, str):
        items = []
        for part in spec.split(","):
            if not part.strip():
                continue
            if "=" not in part:
                raise DrumflowError(f"--columns: {part.strip()!r} is not FIELD=NAME "
                                    f"(fields: {', '.join(CSV_FIELDS)})")
            k, v = part.split("=", 1)
            items.append((k.strip(), v.strip()))
    else:
        items = list(dict(spec).items())
    out: dict[str, str] = {}
    for k, v in items:
        key = str(k).lower()
        if key not in CSV_FIELDS:
            raise DrumflowError(f"--columns: unknown field {k!r}: allowed {', '.join(CSV_FIELDS)}")
        if not str(v):
            raise DrumflowError(f"--columns: field {k!r} maps to an empty column name")
        if key in out:
            raise DrumflowError(f"--columns: field {k!r} is mapped twice")
        out[key] = str(v).lower()
    if "diameter" in out and "radius" in out:
        raise DrumflowError("--columns: map diameter or radius, not both")
    names = list(out.values())
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise DrumflowError(f"--columns: column {sorted(dup)[0]!r} is mapped to two fields")
    return out


def _iter_csv(path: Path, mapping: dict[str, str]) -> Iterator[tuple[int, list[int], list[list[str]], dict[str, int]]]:
    """(frame number, line numbers, rows, field -> column index) per frame of a CSV file."""
    with _open_text(path) as fh:
        header = None
        cols: dict[str, int] = {}
        cur = None
        rows: list[list[str]] = []
        lines: list[int] = []
        seen: set[str] = set()
        for ln, line in enumerate(fh, start=1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            toks = [t.strip() for t in s.split(",")]
            if header is None:
                header = [t.lower() for t in toks]
                if len(set(header)) != len(header):
                    raise fail(f"{path}:{ln}", f"header names a column twice ({s})")
                name = {c: mapping.get(c, c) for c in CSV_FIELDS}
                mapped = [c for c in mapping if mapping[c] not in header]
                if mapped:
                    c = mapped[0]
                    raise fail(f"{path}:{ln}", f"--columns {c}={mapping[c]}: the header has no column "
                                               f"{mapping[c]!r} (columns: {','.join(header)})")
                missing = [c for c in _CSV_REQUIRED if name[c] not in header]
                if name["diameter"] not in header and name["radius"] not in header:
                    missing.append("diameter (or radius)")
                if missing:
                    raise fail(f"{path}:{ln}", f"header lacks column(s) {', '.join(missing)} (need "
                                               f"{','.join(_CSV_REQUIRED)},diameter[,omega][,step], or map the "
                                               "file's names with --columns FIELD=NAME,...)")
                cols = {c: header.index(name[c]) for c in CSV_FIELDS if name[c] in header}
                if "diameter" in cols:
                    cols.pop("radius", None)
                continue
            if len(toks) != len(header):
                raise fail(f"{path}:{ln}", f"row has {len(toks)} values but the header has {len(header)} columns")
            fkey = toks[cols["frame"]]
            if fkey != cur:
                if cur is not None:
                    yield cur, lines, rows, cols
                if fkey in seen:
                    raise fail(f"{path}:{ln}", f"column {cols['frame'] + 1} ('frame'): frame {fkey} appears again "
                                               "(rows of a frame must be contiguous)")
                seen.add(fkey)
                cur, rows, lines = fkey, [], []
            rows.append(toks)
            lines.append(ln)
        if header is None:
            raise fail(path, "empty CSV file (no header)")
        if cur is not None:
            yield cur, lines, rows, cols


def _csv_block(path, lines, rows, col_index: int, name: str, kind=float) -> np.ndarray:
    vals = [r[col_index] for r in rows]
    try:
        a = np.array(vals, dtype=np.float64)
    except ValueError:
        for ln, v in zip(lines, vals):
            try:
                float(v)
            except ValueError:
                raise fail(f"{path}:{ln}", f"column {col_index + 1} ({name!r}): {v!r} is not a number") from None
        raise
    if kind is int:
        ai = a.astype(np.int64)
        bad = (ai != a) | ~np.isfinite(a)
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            raise fail(f"{path}:{lines[j]}", f"column {col_index + 1} ({name!r}): {vals[j]!r} is not an integer")
        return ai
    return a


def import_csv(
    src,
    out,
    drum: Drum,
    *,
    force: bool = False,
    units: str | None = None,
    columns=None,
    first_step: int | None = None,
    config_json: str | None = None,
    check_drum: bool = True,
) -> H5MDRun:
    """Import a plain CSV trajectory into H5MD.

    Format (comma-separated, one row per bead per frame, no quoted fields;
    blank lines and lines starting with '#' are ignored)::

        frame,time,id,x,z,vx,vz,diameter[,omega][,step]
        0,0.0,1,0.012,-0.1,0.0,0.0,0.0033,0.0
        ...

    The header names the columns (any order, case-insensitive, extra columns
    ignored).  frame: frame number (rows of one frame contiguous, frames in
    recording order); time (s); id: integer bead id (beads are sorted by id,
    every frame holds the same ids); x, z: bead centre in the drum plane (m,
    x right, z up, gravity -z); vx, vz: lab velocity (m/s); diameter (m,
    constant per bead), or radius instead; omega: spin (rad/s, positive
    counter-clockwise), optional; step: integer time-step index, optional
    (default: the frame number).

    units      : scales lengths and times: 'si' (m, s; the default), 'mm' (mm, s),
                 'cgs' (cm, s), 'micro', 'nano'
    columns    : the file's own column names, {field: name} or 'x=px,z=py,...'
                 (``--columns``; see :func:`parse_columns`); unmapped fields keep
                 their names above
    first_step : skip frames whose step (the step column, else the frame
                 number) is below it
    """
    sources = _sources(src)
    mapping = parse_columns(columns)
    _check_first_step(first_step)
    length, tscale = unit_system(units, sources[0])
    out = prepare_output(out, force, "trajectory file")
    cfg = config_json or json.dumps({"source": [str(p) for p in sources], "format": "csv", "units": units or "si",
                                     "columns": mapping, "first_step": first_step})
    return ingest(_csv_particles(sources, mapping, length, tscale, first_step), out, drum, cfg, force=True,
                  check_drum=check_drum, hint="--units", noun="beads")


def _csv_particles(sources, mapping, length, tscale, first_step) -> Iterator[Particles]:
    """The frames of CSV files as Particles, each value checked where it stands (file, line, column)."""
    last = None
    n_yielded = 0
    for path in sources:
        for fkey, lines, rows, cols in _guarded(path, _iter_csv(path, mapping)):
            where = f"{path}:{lines[0]}"
            frame_no = int(_csv_block(path, lines[:1], rows[:1], cols["frame"], "frame", int)[0])
            ids = _csv_block(path, lines, rows, cols["id"], "id", int)
            order = np.argsort(ids, kind="stable")
            ids_sorted = ids[order]
            dup = np.flatnonzero(np.diff(ids_sorted) == 0)
            if dup.size:
                j = int(order[dup[0] + 1])
                raise fail(f"{path}:{lines[j]}",
                           f"column {cols['id'] + 1} ('id'): id {ids_sorted[dup[0]]} appears twice in frame {fkey}")

            def get(name, path=path, lines=lines, rows=rows, cols=cols):
                return _csv_block(path, lines, rows, cols[name], name)

            times = get("time")
            if np.any(times != times[0]):
                j = int(np.flatnonzero(times != times[0])[0])
                raise fail(f"{path}:{lines[j]}",
                           f"column {cols['time'] + 1} ('time'): {rows[j][cols['time']]!r} "
                           f"differs from the frame's time {rows[0][cols['time']]!r}")
            if "step" in cols:
                steps = _csv_block(path, lines, rows, cols["step"], "step", int)
                if np.any(steps != steps[0]):
                    j = int(np.flatnonzero(steps != steps[0])[0])
                    raise fail(f"{path}:{lines[j]}", f"column {cols['step'] + 1} ('step'): differs within frame {fkey}")
                step = int(steps[0])
            else:
                step = frame_no
            if last is not None and frame_no <= last:
                raise fail(where, f"column {cols['frame'] + 1} ('frame'): frame {frame_no} comes after frame {last}")
            last = frame_no
            if first_step is not None and step < first_step:
                continue
            pos = np.stack([get("x"), get("z")], axis=1) * length
            vel = np.stack([get("vx"), get("vz")], axis=1) * (length / tscale)
            size = "diameter" if "diameter" in cols else "radius"
            d = get(size) * (length if size == "diameter" else 2.0 * length)
            spin = get("omega") / tscale if "omega" in cols else None
            for name, arr in (("x", pos[:, 0]), ("z", pos[:, 1]), ("vx", vel[:, 0]), ("vz", vel[:, 1]),
                              (size, d)) + ((("omega", spin),) if spin is not None else ()):
                bad = ~np.isfinite(arr)
                if bad.any():
                    j = int(np.flatnonzero(bad)[0])
                    raise fail(f"{path}:{lines[j]}",
                               f"column {cols[name] + 1} ({name!r}): {rows[j][cols[name]]!r} is not finite")
            if n_yielded == 0 and np.any(d <= 0):
                j = int(np.flatnonzero(d <= 0)[0])
                raise fail(f"{path}:{lines[j]}", f"column {cols[size] + 1} ({size!r}): must be positive")
            n_yielded += 1
            yield Particles(where=where, step=step, time=float(times[0]) * tscale, ids=ids, position=pos,
                            velocity=vel, diameter=d, spin=spin)
    if n_yielded == 0:
        if first_step is not None and last is not None:
            raise fail(sources[0], f"no frames at or after step {first_step} (--first-step)")
        raise fail(sources[0], "no data rows after the header")


# --------------------------------------------------------------------------- H5MD from other tools


class _FromStep:
    """A trajectory reader seen from its first frame at or after a step (for ``first_step``)."""

    def __init__(self, run: H5MDRun, first_step: int):
        later = np.flatnonzero(np.asarray(run.steps) >= first_step)
        if later.size == 0:
            raise fail(run.path, f"no frames at or after step {first_step} (--first-step; the last step is "
                                 f"{int(run.steps[-1])})")
        self._run, self._start = run, int(later[0])
        self.drum, self.diameter, self.ids, self.config_json = run.drum, run.diameter, run.ids, run.config_json

    def frames(self):
        return self._run.frames(self._start)


def _h5md_flags(src: Path, drum: Drum | None, group: str | None, plane: str | None, diameter) -> int | None:
    """Name the ``drumflow import`` flag that a foreign H5MD file needs, before the reader is asked.

    Returns the bead count of the particle group (None when the reader will report the layout).
    """
    from ._common import h5file, hdf5_error, require_hdf5
    from .h5md import _DRUM_KEYS, DRUM_GROUP

    require_hdf5(src, "an H5MD trajectory", "an HDF5")
    try:
        with h5file(src, "r") as f:
            if "h5md" not in f or not isinstance(f.get("particles"), h5py.Group):
                return None  # the reader names what is missing
            parts = f["particles"]
            names = [k for k, v in parts.items() if isinstance(v, h5py.Group)]
            if group is not None:
                if group not in names:
                    raise fail(src, f"--group {group}: no /particles/{group} "
                                    f"(particle groups: {', '.join(names) or 'none'})")
                g = group
            elif "beads" in names or len(names) == 1:
                g = "beads" if "beads" in names else names[0]
            else:
                raise fail(src, f"no /particles/beads and {len(names)} particle groups ({', '.join(names) or 'none'}); "
                                "pick one with --group NAME")
            grp = parts[g]
            pos = grp.get("position/value")
            av = grp.get("angular_velocity/value")
            three_d = (isinstance(pos, h5py.Dataset) and pos.ndim == 3 and pos.shape[2] == 3) or (
                isinstance(av, h5py.Dataset) and av.ndim == 3 and av.shape[2] == 3)
            if three_d and plane is None:
                raise fail(src, "3D data; pass --plane xz, xy or yz: the two axes of the drum plane (x right, z up)")
            if diameter is None and "diameter" not in grp:
                raise fail(src, f"/particles/{g} has no diameter dataset; "
                                "pass --diameter D (m, the same for every bead)")
            if drum is None:
                dg = f.get(DRUM_GROUP)
                missing = list(_DRUM_KEYS) if dg is None else [k for k in _DRUM_KEYS if k not in dg.attrs]
                if missing:
                    raise fail(src, f"no {DRUM_GROUP} attribute(s) {', '.join(missing)} (a file from another tool); "
                                    "pass --drum-radius R with --drum-center X Z, --omega W or --rpm X, --gravity G")
            return int(pos.shape[1]) if isinstance(pos, h5py.Dataset) and pos.ndim >= 2 else None
    except (OSError, RuntimeError) as exc:
        raise hdf5_error(src, exc) from None


def import_h5md(src, out, drum: Drum | None = None, *, force: bool = False, group: str | None = None,
                plane: str | None = None, diameter=None, first_step: int | None = None,
                config_json: str | None = None) -> H5MDRun:
    """Re-write an H5MD file of another tool in drumflow's layout.

    ``drum`` is needed when the source has no /parameters/drum; ``plane`` for
    3D data (as in :func:`import_lammps`); ``diameter`` (m, one value for every
    bead, or one per bead) when it has no diameter dataset; ``group`` picks the
    particle group when there are several; ``first_step`` drops the frames
    before that step.  See :func:`~drumflow.io.h5md.read_trajectory`.
    """
    srcs = _sources(src)
    if len(srcs) != 1:
        raise DrumflowError(f"--format h5md reads one source file, got {len(srcs)}")
    src = srcs[0]
    _check_first_step(first_step)
    if plane is not None:
        plane_axes(plane, src)
    n_beads = _h5md_flags(src, drum, group, plane, diameter)
    out = prepare_output(out, force, "trajectory file")
    if out.exists() and out.resolve() == src.resolve():
        raise fail(out, "source and output are the same file")
    run = read_trajectory(src, drum, diameter=_diameters(diameter, n_beads), group=group, plane=plane)
    cfg = config_json if config_json is not None else (
        run.config_json if run.config_json not in ("", "{}") else json.dumps({"source": str(src), "format": "h5md"})
    )
    view = run if first_step is None else _FromStep(run, first_step)
    copy_trajectory(view, out, force=force, config_json=cfg)  # atomic: a failure leaves out as it was
    return read_trajectory(out)


def _diameters(diameter, n_beads: int | None):
    """``diameter``: None, one value for every bead, or one value per bead (m)."""
    if diameter is None:
        return None
    d = np.asarray(diameter, dtype=np.float64).reshape(-1)
    if d.size == 0 or not (np.isfinite(d).all() and (d > 0).all()):
        raise DrumflowError(f"--diameter {diameter!r} is out of range: allowed (0, inf) m")
    if d.size == 1 and n_beads is not None:
        return np.full(n_beads, float(d[0]))
    return d


def import_trajectory(src, out, fmt: str, drum: Drum | None, **options) -> H5MDRun:
    """Dispatch on ``fmt`` (one of IMPORT_FORMATS) for ``drumflow import``."""
    key = str(fmt).lower()
    key = "lammps" if key in ("liggghts", "dump") else key
    if key not in _IMPORTERS:
        raise DrumflowError(f"--format {fmt!r} is unknown: allowed {', '.join(IMPORT_FORMATS)}")
    if drum is None and key != "h5md":  # an H5MD file may carry its drum
        raise DrumflowError(f"--format {str(fmt).lower()} needs the drum: --drum-radius R (with --drum-center X Z, "
                            "--omega W or --rpm X, --gravity G)")
    return _IMPORTERS[key]()(src, out, drum, **options)


def _vtk_importer():
    from .vtk_particles import import_vtk

    return import_vtk


def _lmgc90_importer():
    from .lmgc90 import import_lmgc90

    return import_lmgc90


# format -> (a function returning) its importer; vtk and lmgc90 load their modules when used
_IMPORTERS = {"lammps": lambda: import_lammps, "csv": lambda: import_csv, "h5md": lambda: import_h5md,
              "vtk": _vtk_importer, "lmgc90": _lmgc90_importer}


# --------------------------------------------------------------------------- the command line's options

# Which ``drumflow import`` options each format takes (the rest are refused, naming the flag).
_FORMAT_OPTIONS = {
    "lammps": ("timestep", "units", "first_step", "plane"),
    "liggghts": ("timestep", "units", "first_step", "plane"),
    "csv": ("units", "first_step", "columns"),
    "h5md": ("first_step", "plane", "group", "diameter"),
    "vtk": ("timestep", "units", "first_step", "plane", "columns", "bodies"),
    "lmgc90": ("units", "first_step", "bodies"),
}


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def cli_options(fmt: str, **given) -> dict:
    """The importer keywords for ``drumflow import --format fmt`` from its flags (None = not given).

    A flag that the format does not take is refused with a one-line error
    naming the flag and the formats that take it.
    """
    key = str(fmt).lower()
    if key not in _FORMAT_OPTIONS:
        raise DrumflowError(f"--format {fmt!r} is unknown: allowed {', '.join(IMPORT_FORMATS)}")
    options = {}
    for name, value in given.items():
        if value is None:
            continue
        if name not in _FORMAT_OPTIONS[key]:
            takers = [f for f, names in _FORMAT_OPTIONS.items() if name in names]
            raise DrumflowError(f"{_flag(name)} does not apply to --format {key} "
                                f"(it is for --format {'|'.join(takers)})")
        options[name] = value
    return options


def cli_drum(fmt: str, *, radius, center, omega, rpm, gravity) -> Drum | None:
    """The drum of ``drumflow import`` from --drum-radius, --drum-center, --omega/--rpm, --gravity."""
    key = str(fmt).lower()
    if omega is not None and rpm is not None:
        raise DrumflowError("give the drum speed once: --omega W (rad/s) or --rpm X, not both")
    if radius is None:
        if key != "h5md":
            raise DrumflowError(f"--format {key} needs the drum: --drum-radius R (m), with --omega W (rad/s) or "
                                "--rpm X (+ counter-clockwise), and --drum-center X Z, --gravity G if not 0 0 and 9.81")
        if omega is not None or rpm is not None:
            raise DrumflowError("--omega/--rpm need --drum-radius (the drum replaces the file's /parameters/drum)")
        return None
    if not (np.isfinite(radius) and radius > 0):
        raise DrumflowError(f"--drum-radius {radius!r} is out of range: allowed (0, inf) m")
    if not np.isfinite(center).all():
        raise DrumflowError(f"--drum-center {' '.join(map(str, center))} must be two finite numbers (m)")
    if not (np.isfinite(gravity) and gravity > 0):
        raise DrumflowError(f"--gravity {gravity!r} is out of range: allowed (0, inf) m/s^2")
    if omega is None and rpm is None:
        raise DrumflowError("the drum speed is missing: pass --omega W (rad/s) or --rpm X "
                            "(+ counter-clockwise in the drum plane; 0 for a drum at rest)")
    w = float(omega) if omega is not None else float(rpm) * 2.0 * np.pi / 60.0
    if not np.isfinite(w):
        raise DrumflowError(f"--{'omega' if omega is not None else 'rpm'} must be a finite number")
    return Drum(radius=float(radius), center=(float(center[0]), float(center[1])), omega=w,
                gravity=(0.0, -float(gravity)))
