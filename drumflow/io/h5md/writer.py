"""Writing a trajectory: TrajectoryWriter (frame by frame, checkpoints) and copy_trajectory.

Part of drumflow.io.h5md (its docstring describes the layout; docs/formats.md, section 3)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ..._faults import hit
from ...types import Drum, DrumflowError, Frame, RunIdentity
from .._common import (
    fail,
    h5file,
    jsonable as _jsonable,
    prepare_output,
)
from ._layout import (
    _STEP_FILL,
    CHECKPOINT,
    CONTACT_STRESS,
    DRUM_GROUP,
    GEOMETRY_GROUP,
    H5MD_VERSION,
    PARTICLES,
    STEP_MEAN_VELOCITY,
    WALL_FORCE,
    WALL_TORQUE,
    _attr_value,
    _check_json,
    _drum_attrs,
    _frames_per_chunk,
    _same_drum,
    _version,
)
from .reader import read_trajectory

# --------------------------------------------------------------------------- writer


class TrajectoryWriter:
    """Write one run as an H5MD 1.1 file, frame by frame (context manager).

    ``write(frame)`` appends a :class:`~drumflow.types.Frame`; ``write_checkpoint(arrays, attrs)``
    stores solver state to resume from.

    Parameters
    ----------
    path : str or Path
        Output file (.h5).
    drum : Drum
        The drum (SI); stored in /parameters/drum.
    diameter : array_like, shape (N,)
        Bead diameters (m).
    identity : RunIdentity or None
        What the file records of the run that made it: configuration JSON, config hash, steady
        state, and the name error messages give the file (None: none of them; appending: the
        stored configuration is kept unless ``identity.config_json`` is given).
    author : str
        /h5md/author name.
    force : bool
        Replace an existing file (otherwise DrumflowError).
    with_angular_velocity : bool
        Write /particles/beads/angular_velocity (rad/s).
    with_step_mean_velocity : bool
        Also write /particles/beads/velocity_step_mean (m/s), the displacement over each frame's
        last step divided by the step (docs/formats.md); in append mode the file's own layout
        decides.
    with_contact_stress : bool
        Also write /particles/beads/contact_stress (Pa m^2, (N, 2, 2): each bead's share of
        sum f (x) l, the mean over the steps since the previous frame) and /observables/wall_force
        (N/m), /observables/wall_torque (N) (docs/formats.md, section 3).
    append : bool
        Open an existing file and continue it (N, diameters, drum and the angular-velocity flag
        must match); a trailing partial frame is dropped first.
    ids : array_like of int, shape (N,), or None
        Optional integer ids stored as /particles/beads/id.
    compression : {None, "gzip", "lzf"}
        Compression of the value datasets (default None).
    flush_every : int
        Flush to disk every this many frames (1: crash-safe per frame).
    config_json, config_hash, label, steady_state
        The fields of ``identity`` one by one, as before it existed (still accepted; not together
        with ``identity``).
    geometry : drumflow.geometry.Geometry or None
        A silo's or incline's walls, written as /parameters/geometry (docs/formats.md, section 3);
        None or a drum: not written.

    Raises
    ------
    DrumflowError
        One line, naming the file and the fault (an existing file without ``force``, bad
        diameters or ids, a file to append to that does not exist or does not match).
    """

    def __init__(
        self,
        path,
        drum: Drum,
        diameter,
        identity: RunIdentity | None = None,
        *,
        author: str = "drumflow",
        force: bool = False,
        with_angular_velocity: bool = True,
        with_step_mean_velocity: bool = False,
        with_contact_stress: bool = False,
        append: bool = False,
        ids=None,
        compression: str | None = None,
        flush_every: int = 1,
        config_json: str | None = None,
        config_hash: str | None = None,
        label=None,
        steady_state: Mapping[str, Any] | None = None,
        geometry=None,
    ):
        self.path = Path(path)
        self.geometry = None if geometry is None or geometry.kind == "drum" else geometry
        loose = RunIdentity(config_json=config_json, config_hash=config_hash, steady_state=steady_state, label=label)
        if identity is None:
            identity = loose
        elif loose != RunIdentity():
            raise DrumflowError("TrajectoryWriter: give the run's identity as identity=RunIdentity(...) or as "
                                "config_json/config_hash/steady_state/label, not both")
        self.identity = identity
        config_json = identity.config_json
        self.steady_state = dict(identity.steady_state) if identity.steady_state else None
        self.label = Path(identity.label) if identity.label is not None else None
        self.config_hash = identity.config_hash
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
        self.with_contact_stress = bool(with_contact_stress)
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
            if self.with_contact_stress:
                elements.append((CONTACT_STRESS, (n, 2, 2), "Pa m2"))
            for name, shape, unit in elements:
                grp = beads.require_group(name)
                fpc = _frames_per_chunk(n, int(np.prod(shape[1:])))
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
            if self.with_contact_stress:
                for name, shape, unit in ((WALL_FORCE, (2,), "N/m"), (WALL_TORQUE, (), "N")):
                    grp = f.require_group(name)
                    v = grp.create_dataset("value", shape=(0,) + shape, maxshape=(None,) + shape,
                                           chunks=(4096,) + shape, dtype=np.float64, fillvalue=np.nan)
                    v.attrs["unit"] = unit
                    grp["step"] = step
                    grp["time"] = time

            drum_grp = f.create_group(DRUM_GROUP)
            for k, val in _drum_attrs(self.drum).items():
                drum_grp.attrs[k] = val
            drum_grp.attrs["config"] = config
            if self.geometry is not None:  # a silo or incline: its walls (docs/formats.md, section 3)
                geo_grp = f.create_group(GEOMETRY_GROUP)
                geo_grp.attrs["kind"] = self.geometry.kind
                geo_grp.attrs["json"] = self.geometry.to_json()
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
        self.with_contact_stress = CONTACT_STRESS in self._file[PARTICLES]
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
        paths = [f"{PARTICLES}/{n}/value" for n in names]
        if self.with_contact_stress:
            paths += [f"{PARTICLES}/{CONTACT_STRESS}/value", f"{WALL_FORCE}/value", f"{WALL_TORQUE}/value"]
        return [f[p] for p in paths]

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
        """Append one frame (SI, lab frame); flushed to disk every ``flush_every`` frames.

        Parameters
        ----------
        frame : Frame
            The frame: N beads, finite values, the angular and step-mean velocities the file records.

        Raises
        ------
        DrumflowError
            One line, naming the file, frame and step: a closed writer, or a frame that does not fit.
        """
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
        if self.with_contact_stress:
            arrays += self._load(frame, where)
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

    def _load(self, frame: Frame, where: str) -> list:
        """The frame's contact stress (N, 2, 2), wall force (2,) and torque, checked."""
        n = self.n_beads
        if frame.contact_stress is None:
            raise fail(where, "frame has no contact stress and wall load but the file records contact_stress")
        unknown = frame.wall_force is None and frame.wall_torque is None  # an import: the source has no wall load
        if not unknown and (frame.wall_force is None or frame.wall_torque is None):
            raise fail(where, "frame has a wall force or a wall torque but not both")
        s = np.asarray(frame.contact_stress, dtype=np.float64)
        fw = np.full(2, np.nan) if unknown else np.asarray(frame.wall_force, dtype=np.float64)
        torque = np.nan if unknown else float(frame.wall_torque)
        if s.shape != (n, 2, 2) or fw.shape != (2,):
            raise fail(where, f"contact_stress has shape {s.shape}, wall_force {fw.shape}: expected ({n}, 2, 2), (2,)")
        if not (np.isfinite(s).all() and (unknown or (np.isfinite(fw).all() and math.isfinite(torque)))):
            raise fail(where, "non-finite contact stress or wall load")
        return [s, fw, np.float64(torque)]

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
        from .._common import commit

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



def copy_trajectory(run, out, *, force: bool = False, config_json: str | None = None, author: str = "drumflow") -> Path:
    """Write any Run-like object (drum, diameter, frames()) to ``out`` in drumflow's H5MD layout.

    The file is written under a temporary name and moved onto ``out`` when complete (fsync,
    rename): a failure or a kill leaves ``out`` as it was.  Its ``config_hash`` is the run's own
    when the run keeps its configuration (a trajectory read back: the hash its simulation stored,
    which leaves out the result-neutral keys, docs/formats.md section 3), else that of ``config_json``.
    """
    from .._common import commit, config_hash, temp_sibling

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
        identity = RunIdentity(config_json=config_json, label=out,
                               config_hash=digest if digest is not None else config_hash(config_json))
        with TrajectoryWriter(tmp, run.drum, run.diameter, identity, author=author, force=True,
                              with_angular_velocity=with_av, ids=ids) as w:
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


def set_geometry(path, geometry) -> None:
    """Record a silo's or incline's walls in an existing trajectory file (/parameters/geometry,
    docs/formats.md section 3), e.g. after an import whose source files hold no drum: the file then
    reads back with ``run.geometry``.  A drum geometry is refused (its file needs no such group)."""
    if geometry is None or geometry.kind == "drum":
        raise DrumflowError(f"{path}: set_geometry takes a silo's or incline's geometry, not a drum")
    with h5py.File(path, "r+") as f:
        if GEOMETRY_GROUP in f:
            del f[GEOMETRY_GROUP]
        grp = f.create_group(GEOMETRY_GROUP)
        grp.attrs["kind"] = geometry.kind
        grp.attrs["json"] = geometry.to_json()
