"""Import trajectories from other tools into drumflow's H5MD layout (SPEC section 8, ``import``).

Every importer streams frame by frame into :class:`~drumflow.io.h5md.TrajectoryWriter`
(one frame in memory at a time) and returns the written file opened with
:func:`~drumflow.io.h5md.read_trajectory`.  Errors are one-line
:class:`~drumflow.types.DrumflowError` messages naming the file, the line
number and, where it applies, the column.

Beads are stored sorted by id, so bead order is fixed across frames, and the
source ids are kept in ``/particles/beads/id``.
"""

from __future__ import annotations

import gzip
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from ..types import Drum, DrumflowError, Frame
from ._common import fail, plane_axes, prepare_output, require_file, unit_system
from .h5md import H5MDRun, TrajectoryWriter, copy_trajectory, read_trajectory

__all__ = ["import_lammps", "import_csv", "import_h5md", "import_trajectory", "IMPORT_FORMATS"]

IMPORT_FORMATS = ("lammps", "csv", "h5md")


def _id_change(ref_ids: np.ndarray, ids: np.ndarray) -> str | None:
    """None if a frame holds exactly the first frame's (sorted) ids, else what changed."""
    if ids.shape == ref_ids.shape and not np.any(ids != ref_ids):
        return None
    missing = np.setdiff1d(ref_ids, ids)
    extra = np.setdiff1d(ids, ref_ids)
    return f"id {missing[0]} missing" if missing.size else f"new id {extra[0]}"


def _open_text(path: Path):
    require_file(path, "a text file")
    try:
        if path.suffix == ".gz":
            return io.TextIOWrapper(gzip.open(path, "rb"), encoding="utf-8", errors="replace")
        return open(path, "r", encoding="utf-8", errors="replace")
    except OSError as exc:
        raise fail(path, f"cannot open ({exc.strerror or exc})") from None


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
            return fail(f"{path}:{first_line + i}", f"row has {len(toks)} values but the header lists {len(columns)} columns")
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
                raise fail(f"{path}:{ln}", f"expected 'ITEM: TIMESTEP', got {line.strip()[:60]!r} (not a LAMMPS text dump?)")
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
                    if len(set(columns)) != len(columns):
                        raise fail(f"{path}:{ln}", f"ITEM: ATOMS lists a column twice ({' '.join(columns)})")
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
                    raise fail(f"{path}:{ln}", f"file ends inside the ATOMS block of step {step} (line {header_line}): {len(lines)} of {n_atoms} atoms")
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
    for n in names:
        if n in fr.columns:
            return fr.columns.index(n)
    if required:
        raise fail(
            f"{fr.path}:{fr.atoms_line - 1}",
            f"ITEM: ATOMS has no column {' or '.join(repr(n) for n in names)} for {what} (columns: {' '.join(fr.columns)})",
        )
    return None


def import_lammps(
    src,
    out,
    drum: Drum,
    *,
    force: bool = False,
    plane: str = "xz",
    units: str | None = None,
    dt: float | None = None,
    min_step: int | None = None,
    config_json: str | None = None,
    check_drum: bool = True,
) -> H5MDRun:
    """Import a LAMMPS/LIGGGHTS text dump (``dump custom``, optionally .gz) into H5MD.

    src    : a dump file, or a sequence of files read in the given order
             (frames with the same step as the previous frame are skipped, a
             decreasing step is an error)
    out    : the H5MD file to write (refused if it exists, unless ``force``)
    drum   : the drum in the 2D lab frame of the chosen plane (SI)
    plane  : the two dump axes forming the 2D (x right, z up): 'xz' (default),
             'xy' or 'yz'.  The CCW spin of the 2D convention is ``-omegay`` for
             'xz' (+y points into the page when x is right and z up, so a
             positive omegay is clockwise), ``+omegaz`` for 'xy', ``+omegax``
             for 'yz'
    units  : the dump's LAMMPS unit style: 'si' (m, s), 'cgs' (cm, s),
             'micro', 'nano' ('lammps-si' = 'si'); default: the dump's
             ``ITEM: UNITS`` if present, else 'si'
    dt     : timestep size (dump time units) to compute time = step * dt when
             the dump has no ``ITEM: TIME``
    min_step : skip frames before this step (e.g. the filling phase)
    check_drum : refuse when first-frame beads lie outside the drum (catches a
             wrong plane, unit or drum)

    Columns are found by header name, in any order: ``id``; positions ``x``/``xu``
    (or scaled ``xs``/``xsu``, orthogonal boxes) for the plane's axes; velocities
    ``vx vy vz``; ``radius`` (diameter = 2 radius) or ``diameter``; optional
    ``omegax omegay omegaz`` (angular velocity, rad per time unit).  Atoms are
    sorted by id; every frame must hold the same ids and diameters.
    """
    sources = _sources(src)
    out = prepare_output(out, force, "trajectory file")
    a, b, c, sign = plane_axes(plane, sources[0])
    ax = "xyz"
    writer = None
    ref_ids = ref_d = None
    last_step = None
    length = tscale = None
    n_written = 0
    try:
        for path in sources:
            for fr in _iter_dump(path, min_step):
                if fr.data is None:
                    continue
                where = f"{path}:{fr.line}"
                if last_step is not None and fr.step == last_step:
                    continue
                if last_step is not None and fr.step < last_step:
                    raise fail(where, f"step {fr.step} comes after step {last_step} (files out of order?)")
                if length is None:
                    style = units if units is not None else (fr.units or "si")
                    if units is not None and fr.units and fr.units.lower() != str(units).lower().replace("lammps-", ""):
                        raise fail(where, f"dump says ITEM: UNITS {fr.units} but units={units!r} was given")
                    length, tscale = unit_system(style, where)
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
                ids_f = data[:, i_id]
                ids = ids_f.astype(np.int64)
                if np.any(ids != ids_f):
                    j = int(np.flatnonzero(ids != ids_f)[0])
                    raise fail(f"{path}:{fr.atoms_line + j}", f"column {i_id + 1} ('id'): {ids_f[j]!r} is not an integer")
                order = np.argsort(ids, kind="stable")
                ids_sorted = ids[order]
                dup = np.flatnonzero(np.diff(ids_sorted) == 0)
                if dup.size:
                    raise fail(where, f"atom id {ids_sorted[dup[0]]} appears twice in step {fr.step}")
                d = (2.0 * data[:, i_r] if i_d is None else data[:, i_d])[order] * length
                pos = np.empty((ids.size, 2))
                for col, (j, scaled, k) in enumerate(pos_cols):
                    v = data[:, j]
                    if scaled:
                        if fr.box is None or fr.triclinic:
                            raise fail(where, f"scaled coordinate column {fr.columns[j]!r} needs orthogonal ITEM: BOX BOUNDS")
                        lo, hi = fr.box[k]
                        v = lo + v * (hi - lo)
                    pos[:, col] = v[order] * length
                vel = np.stack([data[order, i_v[0]], data[order, i_v[1]]], axis=1) * (length / tscale)
                spin = None if i_w is None else sign * data[order, i_w] / tscale
                if fr.time is not None:
                    t = fr.time * tscale
                elif dt is not None:
                    t = fr.step * float(dt) * tscale
                else:
                    raise fail(where, "the dump has no 'ITEM: TIME'; pass dt= (the LAMMPS timestep, dump time units) to compute the time")
                if writer is None:
                    if ids.size == 0:
                        raise fail(where, f"step {fr.step} holds no atoms")
                    bad = ~(np.isfinite(d) & (d > 0))
                    if bad.any():
                        raise fail(f"{path}:{fr.atoms_line + int(order[np.flatnonzero(bad)[0]])}", "bead size is not positive")
                    if check_drum:
                        _check_inside(where, pos, d, drum, f"plane={plane!r}, units")
                    ref_ids, ref_d = ids_sorted, d
                    cfg = config_json or json.dumps({"source": [str(p) for p in sources], "format": "lammps",
                                                     "plane": plane, "units": units or fr.units or "si"})
                    writer = TrajectoryWriter(out, drum, d, config_json=cfg, force=force,
                                              with_angular_velocity=spin is not None, ids=ids_sorted)
                else:
                    what = _id_change(ref_ids, ids_sorted)
                    if what:
                        raise fail(where, f"step {fr.step} has {ids.size} atoms, the first frame {ref_ids.size} ({what}); atoms must not be inserted or deleted")
                    if not np.allclose(d, ref_d, rtol=1e-9, atol=0.0):
                        j = int(np.flatnonzero(~np.isclose(d, ref_d, rtol=1e-9, atol=0.0))[0])
                        raise fail(where, f"diameter of atom id {ref_ids[j]} changes in step {fr.step}")
                    if (spin is None) == writer.with_angular_velocity:
                        raise fail(where, f"step {fr.step}: column omega{ax[c]} present in some frames only")
                writer.write(Frame(step=fr.step, time=t, position=pos, velocity=vel, angular_velocity=spin))
                last_step = fr.step
                n_written += 1
    except BaseException:
        if writer is not None:
            writer.close()
            _remove(out)
        raise
    if writer is None:
        raise fail(sources[0], "no frames found" + (f" at or after step {min_step}" if min_step is not None else ""))
    writer.close()
    return read_trajectory(out)


def _remove(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


def _check_inside(where, pos, d, drum: Drum, hint: str) -> None:
    r = np.hypot(pos[:, 0] - drum.center[0], pos[:, 1] - drum.center[1]) + 0.5 * d
    outside = r > drum.radius * 1.02 + 1e-12
    if outside.any():
        k = int(outside.sum())
        raise fail(
            where,
            f"{k} of {pos.shape[0]} beads lie outside the drum (radius {drum.radius} m, centre {tuple(drum.center)} m; "
            f"farthest edge at {r.max():.4g} m from the centre); check {hint} and the drum options",
        )


# --------------------------------------------------------------------------- CSV

_CSV_REQUIRED = ("frame", "time", "id", "x", "z", "vx", "vz", "diameter")
_CSV_OPTIONAL = ("omega", "step")


def _iter_csv(path: Path) -> Iterator[tuple[int, list[int], list[list[str]], dict[str, int]]]:
    """(frame number, line numbers, rows, column index) per frame of a CSV file."""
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
                missing = [c for c in _CSV_REQUIRED if c not in header]
                if missing:
                    raise fail(f"{path}:{ln}", f"header lacks column(s) {', '.join(missing)} (need {','.join(_CSV_REQUIRED)}[,omega])")
                cols = {c: header.index(c) for c in _CSV_REQUIRED + _CSV_OPTIONAL if c in header}
                continue
            if len(toks) != len(header):
                raise fail(f"{path}:{ln}", f"row has {len(toks)} values but the header has {len(header)} columns")
            fkey = toks[cols["frame"]]
            if fkey != cur:
                if cur is not None:
                    yield cur, lines, rows, cols
                if fkey in seen:
                    raise fail(f"{path}:{ln}", f"column {cols['frame'] + 1} ('frame'): frame {fkey} appears again (rows of a frame must be contiguous)")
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
    units: str = "si",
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
    constant per bead); omega: spin (rad/s, positive counter-clockwise),
    optional; step: integer time-step index, optional (default: the frame
    number).  ``units`` scales lengths and times: 'si' (m, s), 'mm' (mm, s),
    'cgs' (cm, s), 'micro', 'nano'.
    """
    sources = _sources(src)
    out = prepare_output(out, force, "trajectory file")
    length, tscale = unit_system(units, sources[0])
    writer = None
    ref_ids = ref_d = None
    last = None
    try:
        for path in sources:
            for fkey, lines, rows, cols in _iter_csv(path):
                where = f"{path}:{lines[0]}"
                frame_no = int(_csv_block(path, lines[:1], rows[:1], cols["frame"], "frame", int)[0])
                ids = _csv_block(path, lines, rows, cols["id"], "id", int)
                order = np.argsort(ids, kind="stable")
                ids_sorted = ids[order]
                dup = np.flatnonzero(np.diff(ids_sorted) == 0)
                if dup.size:
                    j = int(order[dup[0] + 1])
                    raise fail(f"{path}:{lines[j]}", f"column {cols['id'] + 1} ('id'): id {ids_sorted[dup[0]]} appears twice in frame {fkey}")
                get = lambda name: _csv_block(path, lines, rows, cols[name], name)[order]  # noqa: E731
                times = _csv_block(path, lines, rows, cols["time"], "time")
                if np.any(times != times[0]):
                    j = int(np.flatnonzero(times != times[0])[0])
                    raise fail(f"{path}:{lines[j]}", f"column {cols['time'] + 1} ('time'): {rows[j][cols['time']]!r} differs from the frame's time {rows[0][cols['time']]!r}")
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
                pos = np.stack([get("x"), get("z")], axis=1) * length
                vel = np.stack([get("vx"), get("vz")], axis=1) * (length / tscale)
                d = get("diameter") * length
                spin = get("omega") / tscale if "omega" in cols else None
                for name, arr in (("x", pos[:, 0]), ("z", pos[:, 1]), ("vx", vel[:, 0]), ("vz", vel[:, 1]), ("diameter", d)) + (
                    (("omega", spin),) if spin is not None else ()
                ):
                    bad = ~np.isfinite(arr)
                    if bad.any():
                        j = int(order[np.flatnonzero(bad)[0]])
                        raise fail(f"{path}:{lines[j]}", f"column {cols[name] + 1} ({name!r}): {rows[j][cols[name]]!r} is not finite")
                if writer is None:
                    bad = d <= 0
                    if bad.any():
                        j = int(order[np.flatnonzero(bad)[0]])
                        raise fail(f"{path}:{lines[j]}", f"column {cols['diameter'] + 1} ('diameter'): must be positive")
                    if check_drum:
                        _check_inside(where, pos, d, drum, "units")
                    ref_ids, ref_d = ids_sorted, d
                    cfg = config_json or json.dumps({"source": [str(p) for p in sources], "format": "csv", "units": units})
                    writer = TrajectoryWriter(out, drum, d, config_json=cfg, force=force,
                                              with_angular_velocity=spin is not None, ids=ids_sorted)
                else:
                    what = _id_change(ref_ids, ids_sorted)
                    if what:
                        raise fail(where, f"frame {fkey} has {ids.size} beads, the first frame {ref_ids.size} ({what})")
                    if not np.allclose(d, ref_d, rtol=1e-9, atol=0.0):
                        j = int(np.flatnonzero(~np.isclose(d, ref_d, rtol=1e-9, atol=0.0))[0])
                        row = int(order[j])
                        raise fail(f"{path}:{lines[row]}", f"column {cols['diameter'] + 1} ('diameter'): bead id {ref_ids[j]} changes diameter")
                writer.write(Frame(step=step, time=float(times[0]) * tscale, position=pos, velocity=vel, angular_velocity=spin))
                last = frame_no
    except BaseException:
        if writer is not None:
            writer.close()
            _remove(out)
        raise
    if writer is None:
        raise fail(sources[0], "no data rows after the header")
    writer.close()
    return read_trajectory(out)


# --------------------------------------------------------------------------- H5MD from other tools


def import_h5md(src, out, drum: Drum | None = None, *, force: bool = False, group: str | None = None,
                plane: str | None = None, diameter=None, config_json: str | None = None) -> H5MDRun:
    """Re-write an H5MD file of another tool in drumflow's layout.

    ``drum`` is needed when the source has no /parameters/drum; ``plane`` for
    3D data (as in :func:`import_lammps`); ``diameter`` (m) when it has no
    diameter dataset.  See :func:`~drumflow.io.h5md.read_trajectory`.
    """
    src = Path(src)
    out = prepare_output(out, force, "trajectory file")
    if out.exists() and out.resolve() == src.resolve():
        raise fail(out, "source and output are the same file")
    run = read_trajectory(src, drum, diameter=diameter, group=group, plane=plane)
    cfg = config_json if config_json is not None else (
        run.config_json if run.config_json not in ("", "{}") else json.dumps({"source": str(src), "format": "h5md"})
    )
    try:
        copy_trajectory(run, out, force=force, config_json=cfg)
    except BaseException:
        _remove(out)
        raise
    return read_trajectory(out)


def import_trajectory(src, out, fmt: str, drum: Drum | None, **options) -> H5MDRun:
    """Dispatch on ``fmt`` ('lammps', 'csv' or 'h5md') for ``drumflow import``."""
    key = str(fmt).lower()
    if key in ("lammps", "liggghts", "dump"):
        if drum is None:
            raise DrumflowError("import --format lammps needs the drum (radius, centre, omega)")
        return import_lammps(src, out, drum, **options)
    if key == "csv":
        if drum is None:
            raise DrumflowError("import --format csv needs the drum (radius, centre, omega)")
        return import_csv(src, out, drum, **options)
    if key == "h5md":
        return import_h5md(src, out, drum, **options)
    raise DrumflowError(f"unknown import format {fmt!r} (known: {', '.join(IMPORT_FORMATS)})")
