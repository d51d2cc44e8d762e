"""Helpers shared by the io modules: error messages, output guards, unit tables."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .._atomic import atomic_output, commit, fsync_path, temp_sibling, write_text_atomic  # noqa: F401 (re-exported)
from .._config_hash import config_hash, jsonable  # noqa: F401 (re-exported: io's callers)
from ..types import DrumflowError
from ._options import Option, OptionError

# Unit systems of the importers: name -> (metres per length unit, seconds per time unit).
UNIT_SYSTEMS: dict[str, tuple[float, float]] = {
    "si": (1.0, 1.0),
    "cgs": (1e-2, 1.0),
    "mm": (1e-3, 1.0),  # mm, s (common for experimental PTV data)
    "micro": (1e-6, 1e-6),  # LAMMPS 'micro': micrometre, microsecond
    "nano": (1e-9, 1e-9),  # LAMMPS 'nano': nanometre, nanosecond
}

# Unit strings accepted on H5MD datasets written by other tools -> factor to SI.
LENGTH_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "micron": 1e-6, "nm": 1e-9}
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9, "ps": 1e-12, "fs": 1e-15}


def fail(path, message: str) -> DrumflowError:
    """A one-line DrumflowError '<path>: <message>' (returned, to be raised)."""
    text = f"{path}: {message}" if path is not None else message
    return DrumflowError(" ".join(str(text).split()))


def unit_system(name: str | None, where) -> tuple[float, float]:
    """(m per length unit, s per time unit) of a named unit system."""
    key = "si" if name is None else str(name).lower()
    if key == "lammps-si":
        key = "si"
    if key not in UNIT_SYSTEMS:
        raise OptionError(where, Option("units", repr(name)), f" is unknown: allowed {', '.join(sorted(UNIT_SYSTEMS))}")
    return UNIT_SYSTEMS[key]


def _split_unit(unit: str) -> tuple[str, str | None]:
    """'m/s' | 'm s-1' | 'm s^-1' -> ('m', 's'); 'm' -> ('m', None)."""
    u = unit.strip().replace("^", "").replace("**", "")
    if "/" in u:
        num, den = u.split("/", 1)
        return num.strip(), den.strip()
    parts = u.split()
    if len(parts) == 2 and parts[1].endswith("-1"):
        return parts[0], parts[1][:-2]
    return u, None


def unit_factor(unit, kind: str, where) -> float:
    """Factor turning a value with H5MD ``unit`` string into SI; None means SI.

    kind: 'length' (m), 'velocity' (m/s), 'time' (s), 'rate' (rad/s).
    """
    if unit is None:
        return 1.0
    if isinstance(unit, bytes):
        unit = unit.decode("utf-8", "replace")
    unit = str(unit).strip()
    if kind == "length" and unit in LENGTH_UNITS:
        return LENGTH_UNITS[unit]
    if kind == "time" and unit in TIME_UNITS:
        return TIME_UNITS[unit]
    num, den = _split_unit(unit)
    if kind == "velocity" and num in LENGTH_UNITS and den in TIME_UNITS:
        return LENGTH_UNITS[num] / TIME_UNITS[den]
    if kind == "rate":
        if unit in ("rad/s", "rad s-1", "1/s", "s-1", "rad s^-1"):
            return 1.0
        if num in ("rad", "1") and den in TIME_UNITS:
            return 1.0 / TIME_UNITS[den]
    raise fail(where, f"unsupported {kind} unit {unit!r}")


def require_file(path, what: str) -> Path:
    """``path`` must be an existing file, not a directory (one-line DrumflowError otherwise)."""
    p = Path(path)
    if not p.exists():
        raise fail(p, "no such file")
    if p.is_dir():
        raise fail(p, f"is a directory, expected {what}")
    return p


# Fragments of HDF5 error messages (lower case) that mean the bytes of the file
# are damaged, as opposed to a permission, lock or resource problem.
_CORRUPT_MARKERS = (
    "signature", "bad ", "truncated", "decod", "ran off end", "exceeds eoa", "addr overflow",
    "checksum", "unknown symbol table", "inflate", "filter returned failure", "unable to load",
    "wrong b-tree",
)


def hdf5_error(path, exc: BaseException, doing: str = "open the HDF5 file") -> DrumflowError:
    """A one-line DrumflowError for an exception raised by h5py on ``path``.

    A file another process holds for writing (HDF5's file lock), a truncated
    file (shorter than the end-of-file address its superblock records) and a
    file whose metadata or data cannot be decoded are told apart; anything else
    is "cannot <doing> (<h5py's message>)".  The error's ``reason`` attribute says which:
    "locked", "corrupt" or "other".
    """
    text = " ".join(str(exc).split())
    low = text.lower()
    if "unable to lock file" in low:
        return _reason(fail(path, "is open for writing by another process (a running simulation?); "
                                  "read it when the writer has finished"), DrumflowError.LOCKED)
    if "truncated file" in low:
        m = re.search(r"eof\s*=\s*(\d+).*stored_eof\s*=\s*(\d+)", low)
        size = f": {m.group(1)} of the {m.group(2)} bytes its header records" if m else ""
        return _reason(fail(path, f"is corrupt: the file is truncated{size} (an interrupted copy, download or "
                                  "write); copy it again or regenerate it"), DrumflowError.CORRUPT)
    if any(k in low for k in _CORRUPT_MARKERS):
        detail = re.sub(r"^unable to (synchronously )?\w+ \w+ \((.*)\)$", r"\2", text, flags=re.I)
        return _reason(fail(path, f"is corrupt: HDF5 cannot decode it ({detail}); copy it again or regenerate it"),
                       DrumflowError.CORRUPT)
    return _reason(fail(path, f"cannot {doing} ({text})"), DrumflowError.OTHER_FILE)


def _reason(err: DrumflowError, reason: str) -> DrumflowError:
    return DrumflowError(str(err), reason=reason)


def require_hdf5(path, expected: str, kind: str = "an HDF5/NetCDF-4") -> Path:
    """``path`` must be an existing, readable HDF5 (or NetCDF-4) file; ``expected`` names what it should be.

    The file is opened once read-only, so that a truncated or damaged file is
    reported as corrupt (and a file being written by another process as such)
    before any reader looks inside.
    """
    import h5py

    p = require_file(path, expected)
    try:
        ok = h5py.is_hdf5(p)
    except OSError:
        ok = False
    if not ok:
        raise _reason(fail(p, f"not {kind} file (expected {expected})"), DrumflowError.CORRUPT)
    try:
        h5file(p, "r").close()
    except (OSError, RuntimeError, ValueError) as exc:
        raise hdf5_error(p, exc) from None
    return p


def prepare_output(path, force: bool, what: str = "file") -> Path:
    """Check that ``path`` may be written: parent exists, no silent overwrite."""
    p = Path(path)
    if p.is_dir():
        raise fail(p, f"is a directory, expected a {what} path")
    if p.exists() and not force:
        raise fail(p, "already exists; refusing to overwrite it (use --force / force=True to replace it)")
    if not p.parent.exists():
        raise fail(p, f"directory {p.parent} does not exist")
    return p


def first_true(mask: np.ndarray) -> int:
    """Index of the first True in a 1-D mask, or -1."""
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else -1


def plane_axes(plane: str, where) -> tuple[int, int, int, float]:
    """Map a plane name to (index of the 2D x axis, of the 2D z axis, normal axis, spin sign).

    ``plane`` names the two 3D axes that become the 2D (x, z) (x right, z up),
    e.g. 'xz' or 'xy'.  The 2D counter-clockwise spin is ``sign * omega_normal``:
    +1 when (a, b, normal) is a right-handed (cyclic) permutation of (x, y, z),
    else -1.  So for 'xz' the normal is y and the CCW spin is ``-omegay``
    (seen with x right and z up, +y points into the page, so a rotation about +y
    is clockwise); for 'xy' it is ``+omegaz``; for 'yz' ``+omegax``.
    """
    p = str(plane).lower()
    if len(p) != 2 or p[0] == p[1] or any(c not in "xyz" for c in p):
        raise OptionError(where, Option("plane", repr(plane)), " is not two different axes of x, y, z: allowed "
                          "xz, xy, yz (or zx, yx, zy, mirrored)")
    a, b = "xyz".index(p[0]), "xyz".index(p[1])
    c = 3 - a - b
    sign = 1.0 if (a, b, c) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    return a, b, c, sign


def h5file(path, mode: str):
    """h5py.File with HDF5 file locking where the filesystem supports it.

    'best-effort' locking still refuses a file another process is writing,
    but does not fail on filesystems without locks (some network mounts).
    """
    import h5py

    try:
        return h5py.File(path, mode, locking="best-effort")
    except (TypeError, ValueError):  # h5py/HDF5 without the option
        return h5py.File(path, mode)
