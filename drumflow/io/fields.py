"""Coarse-grained fields as NetCDF-4 files (docs/formats.md, section 4), CF-style attributes.

Layout written by :func:`write_fields` (paper units: length d, velocity
sqrt(g d), temperature g d, vorticity sqrt(g/d), stream function d sqrt(g d))::

    coordinates  x (x), z (z)           cell centres, analysis axes (d)
                 psi_bin (psi_bin)      log-bin centres (d sqrt(g d))        [with closure]
    on (z, x)    vx vz T nu q psi count phase
                 <name>_var             Fields.variances (squared units)
                 closure arrays whose dims are (z, x)
    on psi_bin   F G F_count                                                  [with closure]
    psi_edges    (psi_edge = len(psi_bin) + 1) bin edges                     [with closure]
    on bead      snapshot_x snapshot_z snapshot_T snapshot_nu snapshot_q     [with snapshot]
    other dims   ClosureResult.arrays with new dimension names, as given
    global attrs K K_err nu_star nu_star_err R2_F R2_G                        [with closure]
                 theta_deg omega_rpm d_mean_m g n_frames n_runs threshold
                 origin_m (2,) drum_radius_d center_d (2,)
                 every ClosureResult.scalars entry and every Fields.attrs entry
                 length_scale_m time_scale_s velocity_scale_m_s
                 temperature_scale_m2_s2 vorticity_scale_1_s stream_function_scale_m2_s
                 Conventions="CF-1.8", title, source, drumflow_layout (JSON)

Without a closure result the psi_bin coordinate, F, G, F_count, psi_edges and
the closure attributes (K, nu_star, R2_F, ...) are absent, and
:func:`read_fields` returns ``(fields, None)``.  ``drumflow_layout`` records
which attributes came from ``ClosureResult.scalars`` and which from
``Fields.attrs`` (names that clash with reserved ones are stored with a
``closure_`` / ``attr_`` prefix) and which values are JSON-encoded (bool,
None, lists, tuples, dicts; these come back as JSON types, tuples as lists),
so the file round-trips exactly.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..types import FRAME_SERIES, ClosureResult, DrumflowError, Fields, Snapshot
from ._common import commit, fail, h5file, jsonable as _jsonable, prepare_output, require_hdf5, temp_sibling

__all__ = ["write_fields", "read_fields", "is_fields_file", "GRID_VARIABLES", "UNITS"]

GRID_VARIABLES = ("vx", "vz", "T", "nu", "q", "psi", "count", "phase")
BIN_VARIABLES = ("F", "G", "F_count")
SNAPSHOT_VARIABLES = ("x", "z", "T", "nu", "q")
FORMAT = "drumflow-fields"
FORMAT_VERSION = 1

UNITS = {
    "x": "d",
    "z": "d",
    "vx": "sqrt(g d)",
    "vz": "sqrt(g d)",
    "T": "g d",
    "nu": "1",
    "q": "sqrt(g/d)",
    "psi": "d sqrt(g d)",
    "count": "1",
    "phase": "1",
    "psi_bin": "d sqrt(g d)",
    "psi_edges": "d sqrt(g d)",
    "F": "g d",
    "G": "sqrt(g/d)",
    "F_count": "1",
    "T_ref": "g d",
}

LONG_NAMES = {
    "x": "cell centre along the free surface, downhill (analysis axes)",
    "z": "cell centre along the outward normal of the free surface (z < 0 in the pile)",
    "vx": "mean drum-frame velocity along x",
    "vz": "mean drum-frame velocity along z",
    "T": "granular temperature",
    "nu": "Voronoi volume fraction",
    "q": "vorticity q = dz vx - dx vz",
    "psi": "stream function (vx = dz psi, psi = 0 on the drum wall)",
    "count": "number of samples (bead-frames) in the cell",
    "phase": "phase: 1 flowing, 0 static, NaN outside",
    "psi_bin": "centre of the logarithmic psi bin",
    "psi_edges": "edges of the logarithmic psi bins",
    "F": "F(psi): count-weighted bin mean of T",
    "G": "G(psi): bin mean of q + K F'(psi) log T_ref",
    "F_count": "samples per psi bin",
}

# global attributes that write_fields owns (other names never shadow them)
_RESERVED_ATTRS = {
    "K", "K_err", "nu_star", "nu_star_err", "R2_F", "R2_G",
    "theta_deg", "omega_rpm", "d_mean_m", "g", "n_frames", "n_runs", "threshold",
    "origin_m", "drum_radius_d", "center_d",
    "length_scale_m", "time_scale_s", "velocity_scale_m_s", "temperature_scale_m2_s2",
    "vorticity_scale_1_s", "stream_function_scale_m2_s",
    "Conventions", "title", "source", "comment", "drumflow_layout",
}
_FIELDS_REQUIRED_ATTRS = ("theta_deg", "omega_rpm", "d_mean_m", "g", "n_frames", "n_runs")
_CLOSURE_REQUIRED_ATTRS = ("K", "nu_star", "R2_F", "R2_G")

def _squared(unit: str | None) -> str | None:
    if unit is None:
        return None
    return "1" if unit == "1" else f"({unit})^2"


# --------------------------------------------------------------------------- attribute codec

_NAME_OK = re.compile(r"[^A-Za-z0-9_.@+\-]")


def _sanitize(name: str) -> str:
    s = _NAME_OK.sub("_", str(name)) or "attr"
    if not s[0].isalnum():
        s = "a" + s
    return s


def _unique(name: str, prefix: str, used: set[str]) -> str:
    cand = _sanitize(name)
    if cand in used:
        cand = _sanitize(prefix + name)
    base, i = cand, 2
    while cand in used:
        cand = f"{base}_{i}"
        i += 1
    used.add(cand)
    return cand


def _encode(value, where) -> tuple[Any, bool]:
    """(netCDF attribute value, JSON-encoded?)."""
    if isinstance(value, (bool, np.bool_)) or value is None:
        return json.dumps(_jsonable(value)), True
    if isinstance(value, str):
        return value, False
    if isinstance(value, (int, np.integer)):
        if -(2**63) <= int(value) < 2**63:
            return np.int64(value), False
        return json.dumps(int(value)), True
    if isinstance(value, (float, np.floating)):
        return np.float64(value), False
    if isinstance(value, np.ndarray) and value.ndim == 1 and value.size > 0 and (
        np.issubdtype(value.dtype, np.floating) or np.issubdtype(value.dtype, np.signedinteger)
    ):
        return value.astype(np.float64 if np.issubdtype(value.dtype, np.floating) else np.int64), False
    try:
        return json.dumps(_jsonable(value), allow_nan=True), True
    except (TypeError, ValueError) as exc:
        raise fail(where, f"attribute value {value!r} cannot be stored ({exc})") from None


def _decode(value, is_json: bool):
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if is_json:
        return json.loads(value)
    if isinstance(value, np.ndarray):
        if value.ndim == 0:
            return value.item()
        return value
    if isinstance(value, np.generic):
        return value.item()
    return value


def _decode_attr(path, name: str, value, is_json: bool):
    """_decode, with an attribute that is not the JSON its layout says refused in one line."""
    try:
        return _decode(value, is_json)
    except ValueError as exc:  # json.JSONDecodeError: a damaged file
        raise fail(path, f"attribute {name} is not valid JSON ({exc})") from None


# --------------------------------------------------------------------------- writing


def _grid(where, name, a, shape) -> np.ndarray:
    a = np.asarray(a)
    if a.shape != shape:
        raise fail(where, f"{name} has shape {a.shape}, expected {shape} (z, x)")
    return a


def write_fields(path, fields: Fields, closure: ClosureResult | None = None, *, force: bool = False) -> Path:
    """Write fields (and the closure result, if any) to a NetCDF-4 file (engine h5netcdf).

    Refuses to overwrite an existing file unless ``force``; the file is written
    to a temporary name and moved into place, so a failure leaves no partial file.
    Returns the path written.
    """
    import xarray as xr

    path = prepare_output(path, force, "fields file")
    where = path
    x = np.asarray(fields.x)
    z = np.asarray(fields.z)
    if x.ndim != 1 or z.ndim != 1:
        raise fail(where, f"x and z must be 1-D, got shapes {x.shape} and {z.shape}")
    shape = (z.size, x.size)
    coords: dict[str, Any] = {
        "x": xr.Variable(("x",), x, {"units": UNITS["x"], "long_name": LONG_NAMES["x"], "axis": "X"}),
        "z": xr.Variable(("z",), z, {"units": UNITS["z"], "long_name": LONG_NAMES["z"], "axis": "Z", "positive": "up"}),
    }
    data: dict[str, Any] = {}
    layout: dict[str, Any] = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "has_closure": closure is not None,
        "has_snapshot": fields.snapshot is not None,
        "variances": {},
        "series": {},
        "closure_arrays": {},
        "closure_scalars": {},
        "fields_attrs": {},
        "json_attrs": [],
    }
    for name in GRID_VARIABLES:
        a = _grid(where, name, getattr(fields, name), shape)
        attrs = {"units": UNITS[name], "long_name": LONG_NAMES[name]}
        if name == "phase":
            attrs["flag_values"] = np.array([0.0, 1.0])
            attrs["flag_meanings"] = "static flowing"
        data[name] = xr.Variable(("z", "x"), a, attrs)
    used_vars = set(data) | set(coords)
    for key, a in dict(fields.variances).items():
        a = _grid(where, f"variances[{key!r}]", a, shape)
        stored = _unique(f"{key}_var", "variance_", used_vars)
        attrs = {"long_name": f"per-cell variance of {key}"}
        u = _squared(UNITS.get(key))
        if u:
            attrs["units"] = u
        data[stored] = xr.Variable(("z", "x"), a, attrs)
        layout["variances"][stored] = key
    series = {k: np.asarray(v, float) for k, v in dict(fields.series).items()}
    lengths = {a.shape for a in series.values()}
    if series and (len(lengths) != 1 or len(next(iter(lengths))) != 1):
        raise fail(where, f"series must be 1-D arrays of one length (one value per frame), got shapes "
                          f"{ {k: a.shape for k, a in series.items()} }")
    for key, a in series.items():
        stored = _unique(f"frame_{key}", "series_", used_vars)
        unit, meaning = FRAME_SERIES.get(key, (None, key))
        attrs = {"long_name": f"per-frame {meaning}"}
        if unit:
            attrs["units"] = unit
        data[stored] = xr.Variable(("frame",), a, attrs)
        used_vars.add(stored)
        layout["series"][stored] = key
    if fields.snapshot is not None:
        s = fields.snapshot
        arrs = {k: np.asarray(getattr(s, k)) for k in SNAPSHOT_VARIABLES}
        nb = arrs["x"].shape
        for k, a in arrs.items():
            if a.ndim != 1 or a.shape != nb:
                raise fail(where, f"snapshot.{k} has shape {a.shape}, expected {nb} like snapshot.x")
            data[f"snapshot_{k}"] = xr.Variable(
                ("bead",), a, {"units": UNITS[k], "long_name": f"per-bead {LONG_NAMES[k]} (one frame)"}
            )
            used_vars.add(f"snapshot_{k}")

    if closure is not None:
        c_scalars, c_arrays, c_units = closure.flatten()
        sizes: dict[str, int | None] = {"z": shape[0], "x": shape[1], "bead": None}
        core = []
        if closure.fpsi is not None:
            core = ["F", "F_count"] + (["G"] if closure.gpsi is not None else [])
        elif "psi_bin" in c_arrays:  # a foreign result that has bins but no F part
            raise fail(where, "closure psi_bin is given without F")
        if core:
            pb = np.asarray(closure.psi_bin)
            if pb.ndim != 1:
                raise fail(where, f"closure psi_bin must be 1-D, got shape {pb.shape}")
            coords["psi_bin"] = xr.Variable(("psi_bin",), pb, {"units": UNITS["psi_bin"],
                                                               "long_name": LONG_NAMES["psi_bin"]})
            pe = np.asarray(closure.psi_edges)
            if pe.shape != (pb.size + 1,):
                raise fail(where, f"closure psi_edges has shape {pe.shape}, expected ({pb.size + 1},)")
            data["psi_edges"] = xr.Variable(("psi_edge",), pe, {"units": UNITS["psi_edges"],
                                                                "long_name": LONG_NAMES["psi_edges"]})
            for name in core:
                a = np.asarray(getattr(closure, name))
                if a.shape != pb.shape:
                    raise fail(where, f"closure {name} has shape {a.shape}, expected {pb.shape} like psi_bin")
                data[name] = xr.Variable(("psi_bin",), a, {"units": UNITS[name], "long_name": LONG_NAMES[name]})
            used_vars |= {"psi_bin", "psi_edges", *core}
            sizes.update(psi_bin=pb.size, psi_edge=pb.size + 1)
        for name, item in c_arrays.items():
            try:
                dims, values = item
            except (TypeError, ValueError):
                raise fail(where, f"closure array {name!r} must be (dims, values)") from None
            dims = tuple(str(dd) for dd in dims)
            values = np.asarray(values)
            if values.ndim != len(dims):
                raise fail(where, f"closure array {name!r} has {values.ndim} dimensions but dims {dims}")
            for dd, n in zip(dims, values.shape):
                if sizes.get(dd) is None:
                    sizes[dd] = n
                elif sizes[dd] != n:
                    raise fail(where, f"closure array {name!r}: dimension {dd!r} has length {n}, elsewhere {sizes[dd]}")
            stored = _unique(name, "closure_", used_vars)
            attrs = {"long_name": f"closure result {name}"}
            u = c_units.get(str(name), UNITS.get(str(name)))
            if u:
                attrs["units"] = u
            data[stored] = xr.Variable(dims, values, attrs)
            layout["closure_arrays"][stored] = str(name)

    # global attributes
    d = float(fields.d_mean_m)
    g = float(fields.g)
    with np.errstate(invalid="ignore", divide="ignore"):
        scales = {
            "length_scale_m": d,
            "time_scale_s": math.sqrt(d / g) if d >= 0 and g > 0 else float("nan"),
            "velocity_scale_m_s": math.sqrt(g * d) if g * d >= 0 else float("nan"),
            "temperature_scale_m2_s2": g * d,
            "vorticity_scale_1_s": math.sqrt(g / d) if d > 0 and g >= 0 else float("nan"),
            "stream_function_scale_m2_s": d * math.sqrt(g * d) if g * d >= 0 else float("nan"),
        }
    from .. import __version__

    gattrs: dict[str, Any] = {
        "Conventions": "CF-1.8",
        "title": "drumflow coarse-grained fields" + (" and closure analysis" if closure is not None else ""),
        "source": f"drumflow {__version__}",
        "comment": (
            "Paper units: length d (mean bead diameter, length_scale_m), time sqrt(d/g), velocity sqrt(g d), "
            "temperature g d, vorticity sqrt(g/d), stream function d sqrt(g d); "
            "the *_scale_* attributes give them in SI."
        ),
        "theta_deg": np.float64(fields.theta_deg),
        "omega_rpm": np.float64(fields.omega_rpm),
        "d_mean_m": np.float64(d),
        "g": np.float64(g),
        "n_frames": np.int64(fields.n_frames),
        "n_runs": np.int64(fields.n_runs),
        "threshold": np.float64(fields.threshold),
        "origin_m": np.asarray(fields.origin_m, dtype=np.float64).reshape(2),
        "drum_radius_d": np.float64(fields.drum_radius_d),
        "center_d": np.asarray(fields.center_d, dtype=np.float64).reshape(2),
        **{k: np.float64(v) for k, v in scales.items()},
    }
    if closure is not None:
        for k in ("K", "K_err", "nu_star", "nu_star_err", "R2_F", "R2_G"):
            gattrs[k] = np.float64(getattr(closure, k))
    used = set(_RESERVED_ATTRS)
    if closure is not None:
        for key, value in c_scalars.items():
            stored = _unique(str(key), "closure_", used)
            gattrs[stored], is_json = _encode(value, f"{where}: closure scalar {key!r}")
            layout["closure_scalars"][stored] = str(key)
            if is_json:
                layout["json_attrs"].append(stored)
    for key, value in dict(fields.attrs).items():
        stored = _unique(str(key), "attr_", used)
        gattrs[stored], is_json = _encode(value, f"{where}: Fields.attrs[{key!r}]")
        layout["fields_attrs"][stored] = str(key)
        if is_json:
            layout["json_attrs"].append(stored)
    gattrs["drumflow_layout"] = json.dumps(layout)

    try:
        ds = xr.Dataset(data_vars=data, coords=coords, attrs=gattrs)
    except (ValueError, TypeError) as exc:
        raise fail(where, f"inconsistent arrays ({exc})") from None
    encoding = {name: {"_FillValue": None} for name in coords}
    # gzip (deflate, level 6, byte shuffle) on the grids: the cells outside the pile are NaN and compress away;
    # every NetCDF-4 reader (xarray, netCDF4, ParaView, h5py) decompresses it transparently
    for name, var in ds.data_vars.items():
        if var.ndim >= 1 and var.size >= 64:
            encoding[name] = {"zlib": True, "complevel": 6, "shuffle": True}
    tmp = temp_sibling(path)
    try:
        ds.to_netcdf(tmp, engine="h5netcdf", encoding=encoding)
        commit(tmp, path)  # fsynced, then renamed: a kill leaves the old file or the complete new one
    except (OSError, ValueError, TypeError) as exc:
        raise fail(where, f"cannot write the NetCDF file ({exc})") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


# --------------------------------------------------------------------------- reading


def is_fields_file(path) -> bool:
    """True when ``path`` is a NetCDF-4/HDF5 file with the (z, x) variable ``vx``."""
    try:
        with h5file(path, "r") as f:
            return "vx" in f and "x" in f and "z" in f and "h5md" not in f
    except (OSError, RuntimeError, ValueError):  # RuntimeError: h5py on damaged metadata
        return False


def _open(path: Path):
    import xarray as xr

    require_hdf5(path, "a drumflow fields .nc file", "a NetCDF-4/HDF5")
    try:
        ds = xr.open_dataset(path, engine="h5netcdf")
        ds.load()
    except Exception as exc:  # any decoding failure of a foreign file is a user-facing fault
        raise fail(path, f"cannot read as NetCDF ({type(exc).__name__}: {exc})") from None
    return ds


def _edges_from_bins(pb: np.ndarray) -> np.ndarray:
    """Bin edges from log-bin centres (geometric midpoints), used for foreign files."""
    pb = np.asarray(pb, dtype=np.float64)
    if pb.size == 0:
        return np.array([np.nan])
    if pb.size == 1 or np.any(pb <= 0):
        mid = 0.5 * (pb[1:] + pb[:-1])
        step = (pb[1] - pb[0]) if pb.size > 1 else 1.0
        return (np.r_[pb[0] - 0.5 * step, mid, pb[-1] + 0.5 * step] if pb.size > 1
                else np.array([pb[0] - 0.5, pb[0] + 0.5]))
    lg = np.log(pb)
    mid = 0.5 * (lg[1:] + lg[:-1])
    return np.exp(np.r_[lg[0] - (mid[0] - lg[0]), mid, lg[-1] + (lg[-1] - mid[-1])])


def read_fields(path) -> tuple[Fields, ClosureResult | None]:
    """Read a fields file written by :func:`write_fields`: ``(fields, closure or None)``.

    Raises a one-line :class:`DrumflowError` naming the file and the fault (not
    an HDF5/NetCDF-4 file, missing variables or attributes, wrong dimensions).
    """
    path = Path(path)
    ds = _open(path)
    try:
        return _from_dataset(ds, path)
    finally:
        ds.close()


def _from_dataset(ds, path: Path) -> tuple[Fields, ClosureResult | None]:
    missing = [n for n in ("x", "z", *GRID_VARIABLES) if n not in ds.variables]
    if missing:
        raise fail(path, f"missing variable(s) {', '.join(missing)} (not a drumflow fields file?)")
    for name in GRID_VARIABLES:
        if ds[name].dims != ("z", "x"):
            raise fail(path, f"variable {name} has dimensions {ds[name].dims}, expected ('z', 'x')")
    attrs = dict(ds.attrs)
    missing = [k for k in _FIELDS_REQUIRED_ATTRS if k not in attrs]
    if missing:
        raise fail(path, f"missing global attribute(s) {', '.join(missing)}")
    try:
        layout = json.loads(attrs.get("drumflow_layout", "{}"))
        if not isinstance(layout, dict):
            raise ValueError("not an object")
    except ValueError as exc:
        raise fail(path, f"attribute drumflow_layout is not valid JSON ({exc})") from None
    json_attrs = set(layout.get("json_attrs", []))

    def num(key, default=None, kind=float):
        if key not in attrs:
            return default
        v = np.asarray(attrs[key])
        if v.size != 1:
            raise fail(path, f"attribute {key} must be a scalar, got {v.shape}")
        try:
            return kind(v.reshape(()).item())
        except (TypeError, ValueError):
            raise fail(path, f"attribute {key} = {attrs[key]!r} is not a number") from None

    def pair(key):
        if key not in attrs:
            return (0.0, 0.0)
        v = np.asarray(attrs[key], dtype=np.float64).reshape(-1)
        if v.size != 2:
            raise fail(path, f"attribute {key} must hold 2 values, got {v.size}")
        return (float(v[0]), float(v[1]))

    def arr(name):
        return np.asarray(ds[name].values)

    variances = {}
    vmap = layout.get("variances")
    if vmap is None:  # foreign file: any <name>_var on (z, x)
        vmap = {n: n[:-4] for n in ds.data_vars if str(n).endswith("_var") and ds[n].dims == ("z", "x")}
    for stored, key in vmap.items():
        if stored not in ds.variables:
            raise fail(path, f"missing variable {stored} (variance of {key})")
        variances[key] = arr(stored)

    series = {}
    for stored, key in layout.get("series", {}).items():
        if stored not in ds.variables:
            raise fail(path, f"missing variable {stored} (per-frame {key})")
        series[key] = arr(stored)

    snapshot = None
    has_snap = layout.get("has_snapshot", "snapshot_x" in ds.variables)
    if has_snap:
        missing = [f"snapshot_{k}" for k in SNAPSHOT_VARIABLES if f"snapshot_{k}" not in ds.variables]
        if missing:
            raise fail(path, f"missing variable(s) {', '.join(missing)}")
        snapshot = Snapshot(**{k: arr(f"snapshot_{k}") for k in SNAPSHOT_VARIABLES})

    fattrs: dict[str, Any] = {}
    fmap = layout.get("fields_attrs")
    if fmap is None:
        skip = _RESERVED_ATTRS | set(_CLOSURE_REQUIRED_ATTRS)
        fmap = {k: k for k in attrs if k not in skip}
    for stored, key in fmap.items():
        if stored in attrs:
            fattrs[key] = _decode_attr(path, stored, attrs[stored], stored in json_attrs)

    fields = Fields(
        x=arr("x"),
        z=arr("z"),
        **{name: arr(name) for name in GRID_VARIABLES},
        theta_deg=num("theta_deg"),
        omega_rpm=num("omega_rpm"),
        d_mean_m=num("d_mean_m"),
        g=num("g"),
        n_frames=num("n_frames", kind=int),
        n_runs=num("n_runs", kind=int),
        threshold=num("threshold", 0.2),
        origin_m=pair("origin_m"),
        drum_radius_d=num("drum_radius_d", float("nan")),
        center_d=pair("center_d"),
        snapshot=snapshot,
        variances=variances,
        series=series,
        attrs=fattrs,
    )

    has_closure = layout.get("has_closure", "F" in ds.variables)
    if not has_closure:
        return fields, None
    scalars = {}
    for stored, key in layout.get("closure_scalars", {}).items():
        if stored in attrs:
            scalars[key] = _decode_attr(path, stored, attrs[stored], stored in json_attrs)
    # a file that records the closure steps lacks the core variables of the steps that failed
    steps = {name: str(scalars.get(f"step_{name}", "ok")) for name in ("F", "G")}
    need = [n for n, step in (("psi_bin", "F"), ("F", "F"), ("F_count", "F"), ("G", "G"))
            if steps[step] in ("ok", "partial")]
    missing = [n for n in need if n not in ds.variables]
    if missing:
        raise fail(path, f"missing closure variable(s) {', '.join(missing)}")
    missing = [k for k in _CLOSURE_REQUIRED_ATTRS if k not in attrs]
    if missing:
        raise fail(path, f"missing closure attribute(s) {', '.join(missing)}")
    core = {}
    if "psi_bin" in ds.variables:
        psi_bin = arr("psi_bin")
        core = dict(psi_bin=psi_bin, F=arr("F") if "F" in ds.variables else None,
                    F_count=arr("F_count") if "F_count" in ds.variables else None,
                    G=arr("G") if "G" in ds.variables else None,
                    psi_edges=arr("psi_edges") if "psi_edges" in ds.variables else _edges_from_bins(psi_bin))
    arrays = {}
    for stored, key in layout.get("closure_arrays", {}).items():
        if stored not in ds.variables:
            raise fail(path, f"missing variable {stored} (closure array {key})")
        arrays[key] = (tuple(str(dd) for dd in ds[stored].dims), arr(stored))
    try:
        closure = ClosureResult.from_flat(
            K=num("K"), K_err=num("K_err", float("nan")), nu_star=num("nu_star"),
            nu_star_err=num("nu_star_err", float("nan")), R2_F=num("R2_F"), R2_G=num("R2_G"),
            scalars=scalars, arrays=arrays, **core)
    except DrumflowError as exc:
        raise fail(path, str(exc)) from None
    return fields, closure
