"""Trajectories as H5MD 1.1 files (docs/formats.md, section 3), written frame by frame.

Layout written by :class:`TrajectoryWriter` (SI units, lab frame)::

    /h5md                     attrs version=[1,1]
    /h5md/author              attrs name
    /h5md/creator             attrs name="drumflow", version
    /h5md/modules/units       attrs version=[1,0], system="SI"    (H5MD units module)
    /particles/beads/box      attrs dimension=2, boundary=["none","none"]
    /particles/beads/position/{value,step,time}          value (frames, N, 2), unit "m"
    /particles/beads/velocity/{value,step,time}          value (frames, N, 2), unit "m/s"
    /particles/beads/angular_velocity/{value,step,time}  value (frames, N), unit "rad/s" (+CCW)
    /particles/beads/diameter                            (N,), unit "m"
    /particles/beads/id                                  (N,) int, optional (source ids on import)
    /parameters/drum          attrs radius (m), center (2,) (m), omega (rad/s, +CCW),
                              gravity (2,) (m/s^2), config (JSON string)
    /checkpoint               optional, see :meth:`TrajectoryWriter.write_checkpoint`

``step`` (int64) and ``time`` (float64, unit "s") are explicit per-frame datasets;
those of velocity and angular_velocity are HDF5 hard links to the position ones
(H5MD allows this for elements sampled together).  The file is flushed after
every frame, so a writer killed half-way leaves a valid file with the frames
written so far; :func:`read_trajectory` drops a trailing, partially written
frame (lengths are taken as the minimum over value/step/time, and a trailing
frame still holding the fill values, step -1 or time NaN, is ignored).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .._faults import hit
from ..types import Drum, DrumflowError, Frame, Run
from ._common import (
    fail,
    h5file,
    hdf5_error,
    jsonable as _jsonable,
    plane_axes,
    prepare_output,
    require_hdf5,
    unit_factor,
)

__all__ = [
    "TrajectoryWriter",
    "H5MDRun",
    "Checkpoint",
    "read_trajectory",
    "read_checkpoint",
    "read_run_config",
    "is_h5md",
]

H5MD_VERSION = (1, 1)
PARTICLES = "/particles/beads"
DRUM_GROUP = "/parameters/drum"
STEP_MEAN_VELOCITY = "velocity_step_mean"  # extension: displacement over the frame's last step / dt
VELOCITIES = {"end": "velocity", "step_mean": STEP_MEAN_VELOCITY}  # read_trajectory(velocity=...)
CHECKPOINT = "/checkpoint"
_STEP_FILL = -1
_DRUM_KEYS = ("radius", "center", "omega", "gravity")


def _version() -> str:
    from .. import __version__

    return str(__version__)


def _frames_per_chunk(n: int, ncomp: int) -> int:
    """Frames per HDF5 chunk: about 1 MiB per chunk, at least one frame."""
    per_frame = max(1, n * ncomp * 8)
    return int(max(1, min(64, (1 << 20) // per_frame)))


def _check_json(config_json, where) -> str:
    if config_json is None:
        return "{}"
    if not isinstance(config_json, str):
        raise fail(where, "config_json must be a JSON string")
    try:
        json.loads(config_json)
    except ValueError as exc:
        raise fail(where, f"config_json is not valid JSON ({exc})") from None
    return config_json


def _drum_attrs(drum: Drum) -> dict[str, Any]:
    return {
        "radius": float(drum.radius),
        "center": np.asarray(drum.center, dtype=np.float64).reshape(2),
        "omega": float(drum.omega),
        "gravity": np.asarray(drum.gravity, dtype=np.float64).reshape(2),
    }


def _same_drum(a: Drum, b: Drum) -> bool:
    va = np.r_[a.radius, a.center, a.omega, a.gravity].astype(float)
    vb = np.r_[b.radius, b.center, b.omega, b.gravity].astype(float)
    return bool(np.allclose(va, vb, rtol=1e-12, atol=0.0))


# --------------------------------------------------------------------------- writer


class TrajectoryWriter:
    """Write one run as an H5MD 1.1 file, frame by frame (context manager).

    path      : output file (.h5)
    drum      : the drum (SI); stored in /parameters/drum
    diameter  : (N,) bead diameters (m)
    config_json : the run's configuration as a JSON string (None: "{}"; in
                append mode None keeps the stored one)
    author    : /h5md/author name
    force     : replace an existing file (otherwise DrumflowError)
    with_angular_velocity : write /particles/beads/angular_velocity (rad/s)
    with_step_mean_velocity : also write /particles/beads/velocity_step_mean (m/s), the
                displacement over each frame's last step divided by the step
                (docs/formats.md); in append mode the file's own layout decides
    append    : open an existing file and continue it (N, diameters, drum and
                the angular-velocity flag must match); a trailing partial frame
                is dropped first
    ids       : optional (N,) integer ids stored as /particles/beads/id
    compression : None (default), "gzip" or "lzf" for the value datasets
    flush_every : flush to disk every this many frames (1: crash-safe per frame)
    config_hash : stored as /parameters/drum attribute ``config_hash`` (docs/formats.md):
                the hash of the configuration that produces this file
    label     : the name error messages give the file (default ``path``; a writer of a
                temporary file that will replace ``label`` names ``label``)
    steady_state : optional mapping stored as JSON in the /parameters/drum attribute
                ``steady_state`` (docs/formats.md, section 3): when the recorded frames start and
                when the flow was measured to be steady at that speed

    ``write(frame)`` appends a :class:`~drumflow.types.Frame`;
    ``write_checkpoint(arrays, attrs)`` stores solver state to resume from.
    """

    def __init__(
        self,
        path,
        drum: Drum,
        diameter,
        *,
        config_json: str | None = None,
        author: str = "drumflow",
        force: bool = False,
        with_angular_velocity: bool = True,
        with_step_mean_velocity: bool = False,
        append: bool = False,
        ids=None,
        compression: str | None = None,
        flush_every: int = 1,
        config_hash: str | None = None,
        label=None,
        steady_state: Mapping[str, Any] | None = None,
    ):
        self.path = Path(path)
        self.steady_state = dict(steady_state) if steady_state else None
        self.label = Path(label) if label is not None else None
        self.config_hash = config_hash
        self.drum = drum
        d = np.asarray(diameter, dtype=np.float64)
        if d.ndim != 1 or d.size == 0:
            raise fail(self._where, f"diameter must be a non-empty (N,) array, got shape {d.shape}")
        if not np.all(np.isfinite(d)) or np.any(d <= 0):
            raise fail(self._where, "diameters must be finite and positive "
                                    f"(bead {int(np.flatnonzero(~(np.isfinite(d) & (d > 0)))[0])})")
        self.diameter = d
        self.n_beads = int(d.size)
        self.with_angular_velocity = bool(with_angular_velocity)
        self.with_step_mean_velocity = bool(with_step_mean_velocity)
        self.flush_every = max(1, int(flush_every))
        self._since_flush = 0
        self._file: h5py.File | None = None
        if append:
            if not self.path.exists():
                raise fail(self._where, "cannot append: file does not exist")
            self._open_append(config_json)
        else:
            config = _check_json(config_json, self.path)
            if ids is not None:
                ids = np.asarray(ids)
                if ids.shape != (self.n_beads,) or not np.issubdtype(ids.dtype, np.integer):
                    raise fail(self._where, f"ids must be ({self.n_beads},) integers, got {ids.dtype} {ids.shape}")
                ids = ids.astype(np.int64)
            prepare_output(self.path, force, "trajectory file")
            self._create(config, author, ids, compression)

    @property
    def _where(self) -> Path:
        return self.label if self.label is not None else self.path

    # -- creation / reopening

    def _create(self, config: str, author: str, ids, compression) -> None:
        if self.path.exists():
            try:
                self.path.unlink()
            except OSError as exc:
                raise fail(self._where, f"cannot remove the existing file ({exc.strerror})") from None
        try:
            f = h5file(self.path, "w")
        except OSError as exc:
            raise fail(self._where, f"cannot create the file ({exc})") from None
        self._file = f
        try:
            h5 = f.create_group("h5md")
            h5.attrs["version"] = np.array(H5MD_VERSION, dtype=np.int32)
            f.create_group("h5md/author").attrs["name"] = str(author)
            cr = f.create_group("h5md/creator")
            cr.attrs["name"] = "drumflow"
            cr.attrs["version"] = _version()
            un = f.create_group("h5md/modules/units")
            un.attrs["version"] = np.array((1, 0), dtype=np.int32)
            un.attrs["system"] = "SI"

            beads = f.create_group(PARTICLES)
            box = beads.create_group("box")
            box.attrs["dimension"] = np.int32(2)
            box.attrs["boundary"] = np.array([b"none", b"none"], dtype="S4")
            ds = beads.create_dataset("diameter", data=self.diameter)
            ds.attrs["unit"] = "m"
            if ids is not None:
                beads.create_dataset("id", data=ids)

            n = self.n_beads
            kw = {}
            if compression:
                kw["compression"] = compression
            pos = beads.create_group("position")
            step = pos.create_dataset("step", shape=(0,), maxshape=(None,), chunks=(4096,), dtype=np.int64,
                                      fillvalue=_STEP_FILL)
            time = pos.create_dataset("time", shape=(0,), maxshape=(None,), chunks=(4096,), dtype=np.float64,
                                      fillvalue=np.nan)
            time.attrs["unit"] = "s"
            elements = [("position", (n, 2), "m"), ("velocity", (n, 2), "m/s")]
            if self.with_angular_velocity:
                elements.append(("angular_velocity", (n,), "rad/s"))
            if self.with_step_mean_velocity:
                elements.append((STEP_MEAN_VELOCITY, (n, 2), "m/s"))
            for name, shape, unit in elements:
                grp = beads.require_group(name)
                fpc = _frames_per_chunk(n, shape[-1] if len(shape) == 2 else 1)
                v = grp.create_dataset(
                    "value",
                    shape=(0,) + shape,
                    maxshape=(None,) + shape,
                    chunks=(fpc,) + shape,
                    dtype=np.float64,
                    fillvalue=np.nan,
                    **kw,
                )
                v.attrs["unit"] = unit
                if name != "position":
                    grp["step"] = step  # hard links: one step/time for all elements
                    grp["time"] = time

            drum_grp = f.create_group(DRUM_GROUP)
            for k, val in _drum_attrs(self.drum).items():
                drum_grp.attrs[k] = val
            drum_grp.attrs["config"] = config
            if self.config_hash is not None:
                drum_grp.attrs["config_hash"] = str(self.config_hash)
            if self.steady_state is not None:
                drum_grp.attrs["steady_state"] = json.dumps(_jsonable(self.steady_state), sort_keys=True)
            f.flush()
        except DrumflowError:
            self.close()
            raise
        except (OSError, ValueError, TypeError) as exc:
            self.close()
            raise fail(self._where, f"cannot write the H5MD layout ({exc})") from None
        self._n = 0

    def _open_append(self, config_json) -> None:
        # validates the layout; a run checkpointed in its settling or transient has no frame yet
        run = read_trajectory(self.path, validate=False, allow_empty=True)
        if run.n_beads != self.n_beads:
            raise fail(self._where, f"cannot append: the file has {run.n_beads} beads, the writer {self.n_beads}")
        if not np.allclose(run.diameter, self.diameter, rtol=1e-12, atol=0.0):
            raise fail(self._where, "cannot append: bead diameters differ from the file's")
        if not _same_drum(run.drum, self.drum):
            raise fail(self._where, f"cannot append: drum {self.drum} differs from the file's {run.drum}")
        if run.has_angular_velocity != self.with_angular_velocity:
            have = "has" if run.has_angular_velocity else "has no"
            raise fail(self._where, f"cannot append: the file {have} angular_velocity but "
                                    f"with_angular_velocity={self.with_angular_velocity}")
        try:
            self._file = h5file(self.path, "r+")
        except OSError as exc:
            raise fail(self._where, f"cannot open for appending ({exc})") from None
        if self._file[PARTICLES + "/position/value"].maxshape[0] is not None:
            self.close()
            raise fail(self._where, "cannot append: position/value is not resizable")
        self.with_step_mean_velocity = STEP_MEAN_VELOCITY in self._file[PARTICLES]
        self._n = run.n_frames
        self._resize(self._n)  # drop a trailing partial frame
        if config_json is not None:
            self._file[DRUM_GROUP].attrs["config"] = _check_json(config_json, self.path)
        self._file.flush()

    # -- writing

    def _datasets(self):
        f = self._file
        names = ["position", "velocity"] + (["angular_velocity"] if self.with_angular_velocity else [])
        if self.with_step_mean_velocity:
            names.append(STEP_MEAN_VELOCITY)
        return [f[f"{PARTICLES}/{n}/value"] for n in names]

    def _resize(self, n: int) -> None:
        f = self._file
        for ds in self._datasets():
            ds.resize(n, axis=0)
        f[PARTICLES + "/position/step"].resize((n,))
        f[PARTICLES + "/position/time"].resize((n,))

    @property
    def n_frames(self) -> int:
        """Frames written so far."""
        return int(self._n)

    def write(self, frame: Frame) -> None:
        """Append one frame (SI, lab frame); flushed to disk every ``flush_every`` frames."""
        if self._file is None:
            raise fail(self._where, "writer is closed")
        n = self.n_beads
        where = f"{self._where} (frame {self._n}, step {frame.step})"
        pos = np.asarray(frame.position, dtype=np.float64)
        vel = np.asarray(frame.velocity, dtype=np.float64)
        if pos.shape != (n, 2):
            raise fail(where, f"position has shape {pos.shape}, expected ({n}, 2)")
        if vel.shape != (n, 2):
            raise fail(where, f"velocity has shape {vel.shape}, expected ({n}, 2)")
        bad = ~np.isfinite(pos).all(axis=1)
        if bad.any():
            raise fail(where, f"non-finite position of bead {int(np.flatnonzero(bad)[0])}")
        bad = ~np.isfinite(vel).all(axis=1)
        if bad.any():
            raise fail(where, f"non-finite velocity of bead {int(np.flatnonzero(bad)[0])}")
        arrays = [pos, vel]
        if self.with_angular_velocity:
            if frame.angular_velocity is None:
                raise fail(where, "frame has no angular_velocity but the writer was opened with "
                                  "with_angular_velocity=True")
            w = np.asarray(frame.angular_velocity, dtype=np.float64)
            if w.shape != (n,):
                raise fail(where, f"angular_velocity has shape {w.shape}, expected ({n},)")
            if not np.isfinite(w).all():
                raise fail(where, f"non-finite angular_velocity of bead {int(np.flatnonzero(~np.isfinite(w))[0])}")
            arrays.append(w)
        if self.with_step_mean_velocity:
            vm = frame.step_mean_velocity
            if vm is None:
                raise fail(where, "frame has no step_mean_velocity but the file records velocity_step_mean")
            vm = np.asarray(vm, dtype=np.float64)
            if vm.shape != (n, 2):
                raise fail(where, f"step_mean_velocity has shape {vm.shape}, expected ({n}, 2)")
            if not np.isfinite(vm).all():
                raise fail(where, "non-finite step_mean_velocity of bead "
                                  f"{int(np.flatnonzero(~np.isfinite(vm).all(axis=1))[0])}")
            arrays.append(vm)
        t = float(frame.time)
        if not math.isfinite(t):
            raise fail(where, f"time {frame.time!r} is not finite")
        k = self._n
        try:
            self._resize(k + 1)
            for ds, a in zip(self._datasets(), arrays):
                ds[k] = a
            f = self._file
            f[PARTICLES + "/position/step"][k] = int(frame.step)
            f[PARTICLES + "/position/time"][k] = t  # written last: marks the frame complete
            self._n = k + 1
            self._since_flush += 1
            if self._since_flush >= self.flush_every:
                f.flush()
                self._since_flush = 0
        except OSError as exc:
            raise fail(where, f"write failed ({exc})") from None

    def truncate(self, n_frames: int) -> None:
        """Keep only the first ``n_frames`` frames (e.g. back to a checkpoint)."""
        n_frames = int(n_frames)
        if not 0 <= n_frames <= self._n:
            raise fail(self._where, f"cannot truncate to {n_frames} frames (file has {self._n})")
        self._resize(n_frames)
        self._n = n_frames
        self._file.flush()

    def write_checkpoint(self, arrays: Mapping[str, Any], attrs: Mapping[str, Any] | None = None) -> None:
        """Store solver state to resume a run, atomically replacing the previous one.

        arrays : name -> numeric/bool array (positions, velocities, spins,
                 contact impulses, ...); names must not contain '/'
        attrs  : name -> str, int, float, bool, numeric array, or any JSON-able
                 value (dict, list, None; e.g. ``step``, ``time``, the rng state)

        Layout: two slots ``/checkpoint/a`` and ``/checkpoint/b`` written
        alternately; ``/checkpoint`` attr ``current`` names the complete one and
        is switched only after the new slot is flushed, so a crash mid-write
        keeps the previous checkpoint.  Each slot also records ``n_frames``,
        the number of trajectory frames written when it was taken.
        """
        if self._file is None:
            raise fail(self._where, "writer is closed")
        f = self._file
        root = f.require_group(CHECKPOINT)
        cur = root.attrs.get("current", "")
        if isinstance(cur, bytes):
            cur = cur.decode()
        slot_name = "b" if cur == "a" else "a"
        slot = root.require_group(slot_name)
        prepared = {}
        for name, value in arrays.items():
            name = str(name)
            if not name or "/" in name or name.startswith("."):
                raise fail(self._where, f"checkpoint array name {name!r} is not allowed")
            a = np.asarray(value)
            if not (np.issubdtype(a.dtype, np.number) or a.dtype == np.bool_):
                raise fail(self._where, f"checkpoint array {name!r} has unsupported dtype {a.dtype}")
            prepared[name] = a
        try:
            for name in list(slot.keys()):
                if name not in prepared:
                    del slot[name]
            for name, a in prepared.items():
                ds = slot.get(name)
                reusable = (
                    ds is not None
                    and ds.dtype == a.dtype
                    and ds.ndim == a.ndim
                    and a.ndim > 0
                    and ds.maxshape is not None
                    and all(m is None for m in ds.maxshape)
                )
                if reusable:  # overwrite in place: space is reused when sizes are stable
                    ds.resize(a.shape)
                    ds[...] = a
                else:
                    if ds is not None:
                        del slot[name]
                    if a.ndim == 0:
                        slot.create_dataset(name, data=a)
                    else:
                        chunks = tuple(max(1, s) for s in a.shape)
                        slot.create_dataset(name, data=a, maxshape=(None,) * a.ndim, chunks=chunks)
            for key in list(slot.attrs.keys()):
                del slot.attrs[key]
            hit("checkpoint")  # the slot half written (new arrays, no attributes)
            json_keys = []
            for key, value in (attrs or {}).items():
                key = str(key)
                stored = _attr_value(value)
                if stored is None:
                    slot.attrs[key] = json.dumps(_jsonable(value))
                    json_keys.append(key)
                else:
                    slot.attrs[key] = stored
            slot.attrs["_json_keys"] = json.dumps(json_keys)
            slot.attrs["_n_frames"] = np.int64(self._n)
            f.flush()
            root.attrs["current"] = slot_name
            f.flush()
        except (OSError, TypeError, ValueError) as exc:
            raise fail(self._where, f"cannot write the checkpoint ({exc})") from None

    def move_to(self, path) -> None:
        """Rename the open file to ``path`` (replacing it) after flushing and fsyncing it.

        Used by ``simulate --force``: the new run is written under a temporary name and
        takes the old file's place once it holds its first checkpoint (docs/formats.md).
        """
        from ._common import commit

        if self._file is None:
            raise fail(self._where, "writer is closed")
        path = Path(path)
        try:
            self._file.flush()
            commit(self.path, path)
        except OSError as exc:
            raise fail(path, f"cannot replace the file ({exc.strerror or exc})") from None
        self.path = path
        self.label = None

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()
            self._since_flush = 0

    def close(self) -> None:
        if self._file is not None:
            try:
                self._file.flush()
            finally:
                self._file.close()
                self._file = None

    def __enter__(self) -> TrajectoryWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def _attr_value(value):
    """An HDF5-native attribute value, or None when it must go through JSON."""
    if isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)) and -(2**63) <= int(value) < 2**63:
        return np.int64(value)
    if isinstance(value, (float, np.floating)):
        return np.float64(value)
    if isinstance(value, np.ndarray) and value.dtype != np.bool_ and np.issubdtype(value.dtype, np.number):
        return value
    return None


def _attr_read(value):
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.generic):
        return value.item()
    return value


@dataclass(frozen=True)
class Checkpoint:
    """Solver state stored by :meth:`TrajectoryWriter.write_checkpoint`.

    arrays   : name -> array
    attrs    : name -> value (JSON-encoded ones decoded)
    n_frames : trajectory frames in the file when the checkpoint was taken
    """

    arrays: dict[str, np.ndarray]
    attrs: dict[str, Any]
    n_frames: int


def read_run_config(path) -> tuple[str | None, str | None]:
    """(config JSON, config_hash) of a trajectory file's /parameters/drum, None where absent.

    Reads only those attributes, so it works on a file with no frame yet (a run killed
    while settling); the file must be an HDF5 file (a damaged one is refused as corrupt).
    """
    path = Path(path)
    with _open_h5(path) as f:
        grp = f.get(DRUM_GROUP)
        if not isinstance(grp, h5py.Group):
            return None, None
        config = _attr_read(grp.attrs["config"]) if "config" in grp.attrs else None
        digest = _attr_read(grp.attrs["config_hash"]) if "config_hash" in grp.attrs else None
    return (None if config is None else str(config)), (None if digest is None else str(digest))


def read_checkpoint(path) -> Checkpoint | None:
    """The latest complete checkpoint of a trajectory file, or None if it has none."""
    path = Path(path)
    with _open_h5(path) as f:
        root = f.get(CHECKPOINT)
        if root is None:
            return None
        cur = _attr_read(root.attrs.get("current", ""))
        if cur not in ("a", "b") or cur not in root:
            return None
        slot = root[cur]
        try:
            arrays = {name: slot[name][()] for name in slot.keys()}
            arrays = {k: (np.asarray(v) if not isinstance(v, np.ndarray) else v) for k, v in arrays.items()}
            json_keys = set(json.loads(_attr_read(slot.attrs.get("_json_keys", "[]"))))
            attrs = {}
            for key, value in slot.attrs.items():
                if key in ("_json_keys", "_n_frames"):
                    continue
                value = _attr_read(value)
                attrs[key] = json.loads(value) if key in json_keys else value
            n_frames = int(slot.attrs.get("_n_frames", -1))
        except (OSError, KeyError, ValueError) as exc:
            raise fail(path, f"unreadable checkpoint /checkpoint/{cur} ({exc})") from None
    return Checkpoint(arrays=arrays, attrs=attrs, n_frames=n_frames)


# --------------------------------------------------------------------------- reader


class _open_h5:
    """Open an HDF5 file read-only, turning every failure into a DrumflowError."""

    def __init__(self, path: Path):
        self.path = path
        self.f = None

    def __enter__(self) -> h5py.File:
        p = require_hdf5(self.path, "an H5MD trajectory", "an HDF5")
        try:
            self.f = h5file(p, "r")
        except (OSError, RuntimeError) as exc:
            raise hdf5_error(p, exc) from None
        return self.f

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.f is not None:
            self.f.close()
        if exc_type is not None and issubclass(exc_type, (OSError, RuntimeError)):
            # h5py's errors on damaged metadata or chunks, raised while reading
            raise hdf5_error(self.path, exc, "read the HDF5 file") from None


def is_h5md(path) -> bool:
    """True when ``path`` is an HDF5 file with an /h5md group."""
    try:
        with h5file(path, "r") as f:
            return "h5md" in f
    except (OSError, RuntimeError, ValueError):  # RuntimeError: h5py on damaged metadata
        return False


def _series(ds: h5py.Dataset, n: int, where, name: str) -> np.ndarray:
    """An H5MD step or time dataset as an explicit (n,) array (scalar = fixed interval)."""
    if ds.ndim == 0:
        inc = ds[()]
        off = ds.attrs.get("offset", 0)
        return off + inc * np.arange(n)
    if ds.ndim != 1:
        raise fail(where, f"{name} has shape {ds.shape}, expected (frames,)")
    return ds[:n]


@dataclass(frozen=True)
class _Layout:
    group: str
    velocity: str  # the dataset the frames' velocity comes from
    has_av: bool
    av_vector: bool  # angular_velocity stored as (frames, N, 3)
    dim: int  # 2 or 3
    axes: tuple[int, int]  # columns giving the 2D x and z
    spin_axis: int
    spin_sign: float
    f_pos: float
    f_vel: float
    f_av: float
    f_time: float


class H5MDRun:
    """A trajectory file opened for reading; frames stream from disk.

    Stands in for :class:`drumflow.types.Run`: ``drum``, ``diameter`` (m),
    ``frames()`` (a fresh iterator of :class:`Frame` per call), ``n_frames``.
    Also ``path``, ``config_json``, ``config_hash`` (None for files written before
    drumflow stored one), ``steady_state`` (the dict the simulation recorded, or None),
    ``steps``, ``times`` (s), ``ids`` (or None),
    ``has_angular_velocity``, ``frame(k)``.  Holds no open file handle (it can
    be pickled to worker processes).
    """

    def __init__(self, path: Path, drum: Drum, diameter: np.ndarray, n_frames: int, config_json: str,
                 steps: np.ndarray, times: np.ndarray, ids, layout: _Layout, config_hash: str | None = None,
                 steady_state: dict | None = None):
        self.path = path
        self.drum = drum
        self.diameter = diameter
        self.n_frames = int(n_frames)
        self.config_json = config_json
        self.steps = steps
        self.times = times
        self.ids = ids
        self._layout = layout
        self.config_hash = config_hash
        self.steady_state = steady_state

    @property
    def n_beads(self) -> int:
        return int(self.diameter.size)

    @property
    def has_angular_velocity(self) -> bool:
        return self._layout.has_av

    @property
    def config(self) -> dict:
        """The run's configuration, parsed from ``config_json``."""
        try:
            return json.loads(self.config_json)
        except ValueError as exc:
            raise fail(self.path, f"/parameters/drum attribute config is not valid JSON ({exc})") from None

    def __len__(self) -> int:
        return self.n_frames

    def __repr__(self) -> str:
        return f"H5MDRun({str(self.path)!r}, n_frames={self.n_frames}, n_beads={self.n_beads}, drum={self.drum})"

    def _make_frame(self, k: int, pos, vel, av) -> Frame:
        lay = self._layout
        if lay.dim == 3:
            pos = pos[:, lay.axes]
            vel = vel[:, lay.axes]
        pos = np.ascontiguousarray(pos, dtype=np.float64) * lay.f_pos
        vel = np.ascontiguousarray(vel, dtype=np.float64) * lay.f_vel
        if av is not None:
            if lay.av_vector:
                av = lay.spin_sign * av[:, lay.spin_axis]
            av = np.asarray(av, dtype=np.float64) * lay.f_av
        where = f"{self.path}"
        for a, label in ((pos, "positions"), (vel, "velocities"), (av, "angular velocities")):
            if a is not None and not np.isfinite(a).all():
                raise fail(where, f"{_nonfinite_word(a)} {label} in frame {k} (step {int(self.steps[k])})")
        return Frame(step=int(self.steps[k]), time=float(self.times[k]), position=pos, velocity=vel,
                     angular_velocity=av)

    def frames(self, start: int = 0, stop: int | None = None, stride: int = 1) -> Iterator[Frame]:
        """A fresh iterator of frames ``start:stop:stride``, read one at a time from disk."""
        rng = range(self.n_frames)[slice(start, stop, stride)]
        return self._iter(rng)

    def _iter(self, rng) -> Iterator[Frame]:
        g = self._layout.group
        with _open_h5(self.path) as f:
            try:
                pos_ds = f[g + "/position/value"]
                vel_ds = f[g + f"/{self._layout.velocity}/value"]
                av_ds = f[g + "/angular_velocity/value"] if self._layout.has_av else None
            except KeyError as exc:
                raise fail(self.path, f"dataset vanished while reading ({exc})") from None
            for k in rng:
                try:
                    pos = pos_ds[k]
                    vel = vel_ds[k]
                    av = av_ds[k] if av_ds is not None else None
                except OSError as exc:
                    raise fail(self.path, f"cannot read frame {k} ({exc})") from None
                yield self._make_frame(k, pos, vel, av)

    def frame(self, k: int) -> Frame:
        """Frame ``k`` (negative counts from the end)."""
        k = int(k)
        if k < 0:
            k += self.n_frames
        if not 0 <= k < self.n_frames:
            raise fail(self.path, f"frame {k} out of range (file has {self.n_frames} frames)")
        return next(self._iter([k]))

    def to_run(self) -> Run:
        """Load every frame into an in-memory :class:`~drumflow.types.Run`."""
        return Run(drum=self.drum, diameter=self.diameter.copy(), frame_list=tuple(self.frames()))


def _pick_group(f: h5py.File, path: Path, group: str | None) -> str:
    if "particles" not in f or not isinstance(f["particles"], h5py.Group):
        raise fail(path, "missing group /particles")
    if group is not None:
        g = f"/particles/{group}"
        if g not in f:
            raise fail(path, f"missing group {g}")
        return g
    if "beads" in f["particles"]:
        return PARTICLES
    names = [k for k, v in f["particles"].items() if isinstance(v, h5py.Group)]
    if len(names) == 1:
        return f"/particles/{names[0]}"
    raise fail(path, f"missing group {PARTICLES} (particle groups: {', '.join(names) or 'none'}; pass group=)")


def _require(f, path, name):
    if name not in f:
        raise fail(path, f"missing dataset {name}")
    obj = f[name]
    if not isinstance(obj, h5py.Dataset):
        raise fail(path, f"{name} is not a dataset")
    return obj


def _read_drum(f, path, drum: Drum | None) -> Drum:
    if drum is not None:
        if not isinstance(drum, Drum):
            raise fail(path, "drum must be a drumflow.types.Drum")
        return drum
    grp = f.get(DRUM_GROUP)
    if grp is None:
        raise fail(path, f"missing group {DRUM_GROUP} (attributes {', '.join(_DRUM_KEYS)}); "
                         "pass the drum (drum=Drum(...) or the drum options)")
    missing = [k for k in _DRUM_KEYS if k not in grp.attrs]
    if missing:
        raise fail(path, f"{DRUM_GROUP} lacks attribute(s) {', '.join(missing)}; "
                         "pass the drum (drum=Drum(...) or the drum options)")
    try:
        radius = float(np.asarray(grp.attrs["radius"]).reshape(()))
        center = np.asarray(grp.attrs["center"], dtype=np.float64).reshape(2)
        omega = float(np.asarray(grp.attrs["omega"]).reshape(()))
        gravity = np.asarray(grp.attrs["gravity"], dtype=np.float64).reshape(2)
    except (ValueError, TypeError) as exc:
        raise fail(path, f"{DRUM_GROUP} attributes radius (scalar), center (2,), omega (scalar), gravity (2,) "
                         f"are malformed ({exc})") from None
    if not (math.isfinite(radius) and radius > 0):
        raise fail(path, f"{DRUM_GROUP} radius {radius} must be positive")
    if not (np.isfinite(center).all() and math.isfinite(omega) and np.isfinite(gravity).all()):
        raise fail(path, f"{DRUM_GROUP} center, omega and gravity must be finite")
    return Drum(radius=radius, center=(float(center[0]), float(center[1])), omega=omega,
                gravity=(float(gravity[0]), float(gravity[1])))


def _unit_of(ds) -> Any:
    u = ds.attrs.get("unit")
    if u is None:
        u = ds.attrs.get("units")
    return u


def _nonfinite_word(a) -> str:
    """How a block with a non-finite value is named: "inf" when it holds an infinity, else "NaN"."""
    return "inf" if np.isinf(np.asarray(a, dtype=np.float64)).any() else "NaN"


def _scan_nonfinite(ds: h5py.Dataset, n: int) -> tuple[int, str]:
    """(first frame < n holding a NaN/inf, "NaN" or "inf"), reading in blocks of ~16 MiB; (-1, "") if none."""
    per_frame = int(np.prod(ds.shape[1:])) or 1
    block = max(1, (1 << 21) // per_frame)
    for a in range(0, n, block):
        b = min(n, a + block)
        chunk = ds[a:b]
        bad = ~np.isfinite(chunk.reshape(b - a, -1)).all(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            return a + k, _nonfinite_word(chunk[k])
    return -1, ""


# A bead counts as outside the drum when its edge lies beyond 1.02 R: the importers'
# first-frame check (catching a wrong plane, unit or drum), applied to every frame read.
OUTSIDE_TOLERANCE = 1.02


def _scan_positions(ds: h5py.Dataset, n: int, cols, f_pos: float, diameter: np.ndarray, drum: Drum, path,
                    steps) -> None:
    """Every frame's positions finite and every bead inside the drum (one read of the positions)."""
    per_frame = int(np.prod(ds.shape[1:])) or 1
    block = max(1, (1 << 21) // per_frame)
    cx, cz = drum.center
    limit = drum.radius * OUTSIDE_TOLERANCE + 1e-12
    half = 0.5 * diameter
    for a in range(0, n, block):
        b = min(n, a + block)
        chunk = ds[a:b]
        if chunk.shape[-1] != 2:
            chunk = chunk[..., list(cols)]
        bad = ~np.isfinite(chunk.reshape(b - a, -1)).all(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise fail(path, f"{_nonfinite_word(chunk[k])} positions in frame {a + k} (step {int(steps[a + k])})")
        edge = np.hypot(chunk[..., 0] * f_pos - cx, chunk[..., 1] * f_pos - cz) + half
        out = edge > limit
        if out.any():
            k, j = (int(v[0]) for v in np.nonzero(out))
            raise fail(path, f"bead {j} lies outside the drum in frame {a + k} (step {int(steps[a + k])}): its edge "
                             f"is {edge[k, j]:.6g} m from the centre {tuple(drum.center)}, the drum radius "
                             f"{drum.radius:g} m (allowed: up to {OUTSIDE_TOLERANCE:g} R); check the drum "
                             "(/parameters/drum or the drum options), the plane and the units")


def read_trajectory(path, drum: Drum | None = None, *, diameter=None, group: str | None = None,
                    plane: str | None = None, validate: bool = True, velocity: str = "end",
                    allow_empty: bool = False) -> H5MDRun:
    """Open an H5MD trajectory for streaming frame by frame (docs/formats.md, section 3).

    path     : the .h5 file
    drum     : the drum, needed when the file has no /parameters/drum (files
               from other tools); when given it overrides the stored one
    diameter : (N,) diameters (m) when the file has no /particles/<group>/diameter
    group    : the particles group (default 'beads', or the only one present)
    plane    : for 3D files, the two axes forming the 2D (x, z), e.g. 'xz'
               (spin sign as in :func:`drumflow.io._common.plane_axes`)
    validate : scan every frame for NaN/inf (frames() checks each frame anyway) and for
               beads outside the drum (edge beyond 1.02 R), refused naming the frame and bead
    velocity : which bead velocity the frames carry: "end" (the end-of-step velocity,
               /velocity) or "step_mean" (displacement over the last step / dt,
               /velocity_step_mean, written by drumflow's simulator)
    allow_empty : accept a file with the layout but no frame yet (a run checkpointed before its
               first frame, being resumed); otherwise such a file is refused

    Raises a one-line :class:`DrumflowError` naming the file and the fault.
    """
    path = Path(path)
    if velocity not in VELOCITIES:
        raise fail(path, f"velocity = {velocity!r} is not one of {', '.join(map(repr, VELOCITIES))}")
    source = {"position": "position", "velocity": VELOCITIES[velocity]}
    with _open_h5(path) as f:
        if "h5md" not in f:
            raise fail(path, "not an H5MD file (no /h5md group)")
        g = _pick_group(f, path, group)
        if f"{g}/{source['velocity']}" not in f:
            raise fail(path, f"no {g}/{source['velocity']} in the file: velocity = {velocity!r} needs a "
                             "trajectory from drumflow's simulator (use velocity 'end')")
        names = ["position", "velocity"]
        vals, steps_ds, times_ds = {}, {}, {}
        for name in names:
            vals[name] = _require(f, path, f"{g}/{source[name]}/value")
            steps_ds[name] = _require(f, path, f"{g}/{source[name]}/step")
            times_ds[name] = _require(f, path, f"{g}/{source[name]}/time")
        has_av = f"{g}/angular_velocity" in f
        if has_av:
            vals["angular_velocity"] = _require(f, path, f"{g}/angular_velocity/value")
            steps_ds["angular_velocity"] = _require(f, path, f"{g}/angular_velocity/step")
            times_ds["angular_velocity"] = _require(f, path, f"{g}/angular_velocity/time")
            names.append("angular_velocity")

        pos = vals["position"]
        if pos.ndim != 3 or pos.shape[2] not in (2, 3):
            raise fail(path, f"{g}/position/value has shape {pos.shape}, expected (frames, N, 2)")
        dim = int(pos.shape[2])
        nb = int(pos.shape[1])
        vel = vals["velocity"]
        if vel.ndim != 3 or vel.shape[1:] != pos.shape[1:]:
            raise fail(path, f"{g}/velocity/value has shape {vel.shape}, position/value {pos.shape}: "
                             "N or dimension mismatch")
        av_vector = False
        if has_av:
            av = vals["angular_velocity"]
            if av.ndim == 2 and av.shape[1] == nb:
                av_vector = False
            elif av.ndim == 3 and av.shape[1] == nb and av.shape[2] == 3:
                av_vector = True
            else:
                raise fail(path, f"{g}/angular_velocity/value has shape {av.shape}, expected (frames, {nb})")
        if dim == 3 or av_vector:
            if plane is None:
                raise fail(path, "3D data; pass plane='xz', 'xy' or 'yz' to select the drum plane")
            a, b, c, sign = plane_axes(plane, path)
        else:
            a, b, c, sign = 0, 1, 2, 1.0

        # frame count: minimum over value/step/time lengths, tolerant to one trailing partial frame
        lengths = {}
        for name in names:
            lengths[f"{name}/value"] = vals[name].shape[0]
            for kind, dd in (("step", steps_ds[name]), ("time", times_ds[name])):
                if dd.ndim == 1:
                    lengths[f"{name}/{kind}"] = dd.shape[0]
                elif dd.ndim != 0:
                    raise fail(path, f"{g}/{name}/{kind} has shape {dd.shape}, expected (frames,)")
        n = min(lengths.values())
        longest = max(lengths, key=lengths.get)
        if lengths[longest] - n > 1:
            shortest = min(lengths, key=lengths.get)
            raise fail(path, f"mismatched frame counts: {g}/{longest} has {lengths[longest]} frames, "
                             f"{g}/{shortest} {n}")
        try:
            steps = np.asarray(_series(steps_ds["position"], n, path, f"{g}/position/step"))
            times = np.asarray(_series(times_ds["position"], n, path, f"{g}/position/time"), dtype=np.float64)
            for name in names[1:]:
                s2 = np.asarray(_series(steps_ds[name], n, path, f"{g}/{name}/step"))
                if not np.array_equal(s2, steps):
                    k = int(np.flatnonzero(s2 != steps)[0])
                    raise fail(path, f"{g}/{name}/step differs from position/step at frame {k} ({s2[k]} vs {steps[k]})")
            # drop trailing frames that still hold the fill values (partially written)
            while n > 0 and (steps[n - 1] == _STEP_FILL or not np.isfinite(times[n - 1])
                             or not np.isfinite(pos[n - 1]).any()):
                n -= 1
            steps = steps[:n].astype(np.int64)
            times = times[:n]
        except OSError as exc:
            raise fail(path, f"cannot read step/time ({exc})") from None
        if n == 0:
            if not allow_empty:
                raise fail(path, "empty trajectory (0 frames)")
        if not np.isfinite(times).all():
            k = int(np.flatnonzero(~np.isfinite(times))[0])
            raise fail(path, f"{_nonfinite_word(times[k])} time in frame {k}")

        if diameter is not None:
            d = np.asarray(diameter, dtype=np.float64).reshape(-1)
            f_d = 1.0
        else:
            dds = _require(f, path, f"{g}/diameter")
            d = np.asarray(dds[()], dtype=np.float64)
            if d.ndim == 2 and d.shape[0] >= 1:  # a time-dependent diameter: take the first
                d = d[0]
            f_d = unit_factor(_unit_of(dds), "length", f"{path}: {g}/diameter")
            d = d * f_d
        if d.shape != (nb,):
            raise fail(path, f"{g}/diameter has {d.size} values but position/value has N={nb} beads")
        if not (np.isfinite(d).all() and (d > 0).all()):
            j = int(np.flatnonzero(~(np.isfinite(d) & (d > 0)))[0])
            raise fail(path, f"{g}/diameter of bead {j} is {float(d[j])!r} m: allowed (0, inf) (finite and positive)")

        ids = None
        if f"{g}/id" in f and isinstance(f[f"{g}/id"], h5py.Dataset):
            raw = f[f"{g}/id"]
            if raw.ndim == 1 and raw.shape[0] == nb:
                ids = np.asarray(raw[()])
                order = np.argsort(ids, kind="stable")
                same = np.flatnonzero(ids[order][1:] == ids[order][:-1])
                if same.size:
                    j1, j2 = sorted((int(order[same[0]]), int(order[same[0] + 1])))
                    raise fail(path, f"{g}/id: id {ids[j1]} appears twice (beads {j1} and {j2}); every bead "
                                     "needs its own id")

        the_drum = _read_drum(f, path, drum)
        config = "{}"
        if DRUM_GROUP in f and "config" in f[DRUM_GROUP].attrs:
            config = _attr_read(f[DRUM_GROUP].attrs["config"])
            if not isinstance(config, str):
                config = str(config)
        stored_hash = None
        if DRUM_GROUP in f and "config_hash" in f[DRUM_GROUP].attrs:
            stored_hash = str(_attr_read(f[DRUM_GROUP].attrs["config_hash"]))
        steady = None
        if DRUM_GROUP in f and "steady_state" in f[DRUM_GROUP].attrs:
            try:
                steady = json.loads(str(_attr_read(f[DRUM_GROUP].attrs["steady_state"])))
            except ValueError:
                raise fail(path, "/parameters/drum attribute steady_state is not valid JSON") from None

        layout = _Layout(
            group=g,
            velocity=source["velocity"],
            has_av=has_av,
            av_vector=av_vector,
            dim=dim,
            axes=(a, b),
            spin_axis=c,
            spin_sign=sign,
            f_pos=unit_factor(_unit_of(pos), "length", f"{path}: {g}/position/value"),
            f_vel=unit_factor(_unit_of(vel), "velocity", f"{path}: {g}/velocity/value"),
            f_av=(unit_factor(_unit_of(vals["angular_velocity"]), "rate", f"{path}: {g}/angular_velocity/value")
                  if has_av else 1.0),
            f_time=unit_factor(_unit_of(times_ds["position"]), "time", f"{path}: {g}/position/time"),
        )
        times = times * layout.f_time

        if validate:
            try:
                _scan_positions(vals["position"], n, (a, b), layout.f_pos, d, the_drum, path, steps)
                for name, label in (("velocity", "velocities"), ("angular_velocity", "angular velocities")):
                    if name not in vals:
                        continue
                    ds = vals[name]
                    if dim == 3 and name != "angular_velocity":
                        k, word = _scan_nonfinite_cols(ds, n, (a, b))
                    else:
                        k, word = _scan_nonfinite(ds, n)
                    if k >= 0:
                        raise fail(path, f"{word} {label} in frame {k} (step {int(steps[k])})")
            except OSError as exc:
                raise fail(path, f"cannot read the frames ({exc})") from None

    return H5MDRun(path=path, drum=the_drum, diameter=d, n_frames=n, config_json=config,
                   steps=steps, times=times, ids=ids, layout=layout, config_hash=stored_hash, steady_state=steady)


def _scan_nonfinite_cols(ds, n, cols) -> tuple[int, str]:
    per_frame = int(np.prod(ds.shape[1:])) or 1
    block = max(1, (1 << 21) // per_frame)
    for a in range(0, n, block):
        b = min(n, a + block)
        chunk = ds[a:b][..., list(cols)]
        bad = ~np.isfinite(chunk.reshape(b - a, -1)).all(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            return a + k, _nonfinite_word(chunk[k])
    return -1, ""


def copy_trajectory(run, out, *, force: bool = False, config_json: str | None = None, author: str = "drumflow") -> Path:
    """Write any Run-like object (drum, diameter, frames()) to ``out`` in drumflow's H5MD layout.

    The file is written under a temporary name and moved onto ``out`` when complete (fsync,
    rename): a failure or a kill leaves ``out`` as it was.  Its ``config_hash`` is the run's own
    when the run keeps its configuration (a trajectory read back: the hash its simulation stored,
    which leaves out the result-neutral keys, docs/formats.md section 3), else that of ``config_json``.
    """
    from ._common import commit, config_hash, temp_sibling

    out = prepare_output(out, force, "trajectory file")
    it = iter(run.frames())
    first = next(it, None)
    if first is None:
        raise fail(out, "empty trajectory (0 frames) to write")
    with_av = first.angular_velocity is not None
    digest = None
    if config_json is None:
        config_json = getattr(run, "config_json", "{}")
        digest = getattr(run, "config_hash", None)  # the hash stored with that configuration
    config_json = _check_json(config_json, out)
    ids = getattr(run, "ids", None)
    tmp = temp_sibling(out)
    try:
        with TrajectoryWriter(tmp, run.drum, run.diameter, config_json=config_json, author=author, force=True,
                              with_angular_velocity=with_av, ids=ids,
                              config_hash=digest if digest is not None else config_hash(config_json),
                              label=out) as w:
            w.write(first)
            for fr in it:
                w.write(fr)
        commit(tmp, out)
    except OSError as exc:
        raise fail(out, f"cannot write the file ({exc.strerror or exc})") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return Path(out)
