"""Reading a trajectory: H5MDRun (frames streamed from disk), read_trajectory, is_h5md.

Part of drumflow.io.h5md (its docstring describes the layout; docs/formats.md, section 3)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ...types import Drum, Frame, Run
from .._common import fail, h5file, hdf5_error, require_hdf5
from ._layout import (
    _DRUM_KEYS,
    _STEP_FILL,
    CONTACT_STRESS,
    DRUM_GROUP,
    GEOMETRY_GROUP,
    VELOCITIES,
    WALL_FORCE,
    WALL_TORQUE,
    _attr_read,
)
from .foreign import Adaptation, diameters, pick_group, projection, with_units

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
        if exc_type is not None and issubclass(exc_type, KeyError) and _hdf5_message(exc):
            # h5py raises HDF5's failure to open a damaged object as a KeyError ("Unable to ...")
            raise hdf5_error(self.path, OSError(_hdf5_message(exc)), "read the HDF5 file") from None


def _hdf5_message(exc: KeyError) -> str:
    """The HDF5 library's message carried by a KeyError from h5py, '' for a plain missing key."""
    text = str(exc.args[0]) if exc.args else ""
    return text if text.lower().startswith("unable to") else ""


def is_h5md(path) -> bool:
    """True when ``path`` is an HDF5 file with an /h5md group."""
    try:
        with h5file(path, "r") as f:
            return "h5md" in f
    except (OSError, RuntimeError, ValueError):  # RuntimeError: h5py on damaged metadata
        return False


@dataclass(frozen=True)
class _Layout:
    """Where an opened file's frames are and how they become drumflow frames."""

    group: str
    velocity: str  # the dataset the frames' velocity comes from
    has_av: bool
    adapt: Adaptation  # plane and units (the identity for drumflow's own files)
    has_stress: bool = False  # contact_stress and the wall's load, beside the frames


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
                 steady_state: dict | None = None, geometry=None):
        self.path = path
        self.drum = drum
        self.geometry = geometry  # a drumflow.geometry.Geometry for a silo or incline, None for a drum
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

    @property
    def has_contact_stress(self) -> bool:
        """Whether the frames carry the contact stress and the wall's load (drumflow's simulator writes
        them since the stress was recorded; docs/formats.md, section 3)."""
        return self._layout.has_stress

    def _make_frame(self, k: int, pos, vel, av, load=None) -> Frame:
        pos, vel, av = self._layout.adapt.apply(pos, vel, av)
        for a, label in ((pos, "positions"), (vel, "velocities"), (av, "angular velocities")):
            if a is not None and not np.isfinite(a).all():
                raise fail(self.path, f"{_nonfinite_word(a)} {label} in frame {k} (step {int(self.steps[k])})")
        stress, force, torque = load if load is not None else (None, None, None)
        if force is not None and np.isnan(force).all() and np.isnan(torque):  # NaN: not known (an import)
            force = torque = None
        return Frame(step=int(self.steps[k]), time=float(self.times[k]), position=pos, velocity=vel,
                     angular_velocity=av, contact_stress=stress, wall_force=force,
                     wall_torque=None if torque is None else float(torque))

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
                load_ds = ((f[f"{g}/{CONTACT_STRESS}/value"], f[f"{WALL_FORCE}/value"], f[f"{WALL_TORQUE}/value"])
                           if self._layout.has_stress else None)
            except KeyError as exc:
                raise fail(self.path, f"dataset vanished while reading ({exc})") from None
            for k in rng:
                try:
                    pos = pos_ds[k]
                    vel = vel_ds[k]
                    av = av_ds[k] if av_ds is not None else None
                    load = tuple(ds[k] for ds in load_ds) if load_ds is not None else None
                except OSError as exc:
                    raise fail(self.path, f"cannot read frame {k} ({exc})") from None
                yield self._make_frame(k, pos, vel, av, load)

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
        return Run(drum=self.drum, diameter=self.diameter.copy(), frame_list=tuple(self.frames()),
                   geometry=self.geometry)



def _require(f, path, name) -> h5py.Dataset:
    if name not in f:
        raise fail(path, f"missing dataset {name}")
    obj = f[name]
    if not isinstance(obj, h5py.Dataset):
        raise fail(path, f"{name} is not a dataset")
    return obj


def _read_geometry(f, path, config_json):
    """A silo's or incline's :class:`~drumflow.geometry.Geometry`: /parameters/geometry, else the
    [geometry] of the stored configuration; None for a drum (every file without either)."""
    from ...geometry import Geometry

    if GEOMETRY_GROUP in f:
        try:
            return Geometry.from_json(str(f[GEOMETRY_GROUP].attrs["json"]))
        except (KeyError, ValueError) as exc:
            raise fail(path, f"{GEOMETRY_GROUP} is not a readable geometry ({exc})") from None
    try:
        cfg = json.loads(config_json) if config_json else {}
    except ValueError:
        return None
    if not isinstance(cfg, dict) or cfg.get("geometry", {}).get("kind", "drum") == "drum":
        return None
    from ...sim.config import config_from_dict

    return config_from_dict(cfg, stored=True).make_geometry()


def _read_drum(f, path, drum: Drum | None) -> Drum:
    """``drum`` when given, else the file's /parameters/drum (refused when absent or malformed)."""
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


def _nonfinite_word(a) -> str:
    """How a block with a non-finite value is named: "inf" when it holds an infinity, else "NaN"."""
    return "inf" if np.isinf(np.asarray(a, dtype=np.float64)).any() else "NaN"


# --------------------------------------------------------------------------- the time-dependent elements


@dataclass(frozen=True)
class _Element:
    """One time-dependent H5MD element of the particle group: its value, step and time datasets.

    name : as messages name it (position, velocity, angular_velocity), whichever velocity is read
    """

    name: str
    value: h5py.Dataset
    step: h5py.Dataset
    time: h5py.Dataset


def _elements(f, path: Path, g: str, velocity: str) -> tuple[_Element, ...]:
    """(position, velocity[, angular_velocity]) of group ``g``; velocity: a key of VELOCITIES."""
    source = VELOCITIES[velocity]
    if f"{g}/{source}" not in f:
        raise fail(path, f"no {g}/{source} in the file: velocity = {velocity!r} needs a "
                         "trajectory from drumflow's simulator (use velocity 'end')")
    sources = [("position", "position"), ("velocity", source)]
    if f"{g}/angular_velocity" in f:
        sources.append(("angular_velocity", "angular_velocity"))
    return tuple(_Element(name, *(_require(f, path, f"{g}/{src}/{part}") for part in ("value", "step", "time")))
                 for name, src in sources)


def _has_load(f, path: Path, g: str, nb: int, n_frames: int) -> bool:
    """Whether the file holds the contact stress and the wall's load of its frames (all three, of the
    frames' count and shapes; a part of them is refused)."""
    names = (f"{g}/{CONTACT_STRESS}/value", f"{WALL_FORCE}/value", f"{WALL_TORQUE}/value")
    there = [n in f for n in names]
    if not any(there):
        return False
    if not all(there):
        raise fail(path, f"{names[there.index(False)]} is missing beside the other contact-load datasets")
    shapes = [f[n].shape for n in names]
    if (shapes[0][1:] != (nb, 2, 2) or shapes[1][1:] != (2,) or shapes[2][1:] != ()
            or any(sh[0] < n_frames for sh in shapes)):
        raise fail(path, f"contact-load datasets of shapes {shapes}, expected ({n_frames}, {nb}, 2, 2), "
                         f"({n_frames}, 2), ({n_frames},)")
    return True


def _shapes(path: Path, g: str, elements) -> tuple[int, int, bool]:
    """(beads N, dimension 2 or 3, angular velocity stored as 3-vectors) of the value datasets."""
    pos, vel = elements[0].value, elements[1].value
    if pos.ndim != 3 or pos.shape[2] not in (2, 3):
        raise fail(path, f"{g}/position/value has shape {pos.shape}, expected (frames, N, 2)")
    nb = int(pos.shape[1])
    if vel.ndim != 3 or vel.shape[1:] != pos.shape[1:]:
        raise fail(path, f"{g}/velocity/value has shape {vel.shape}, position/value {pos.shape}: "
                         "N or dimension mismatch")
    av_vector = False
    if len(elements) == 3:
        av = elements[2].value
        if av.ndim == 3 and av.shape[1] == nb and av.shape[2] == 3:
            av_vector = True
        elif not (av.ndim == 2 and av.shape[1] == nb):
            raise fail(path, f"{g}/angular_velocity/value has shape {av.shape}, expected (frames, {nb})")
    return nb, int(pos.shape[2]), av_vector


def _frame_count(path: Path, g: str, elements) -> int:
    """The frames every value, step and time dataset holds, tolerant to one trailing partial frame."""
    lengths = {}
    for e in elements:
        lengths[f"{e.name}/value"] = e.value.shape[0]
        for kind, ds in (("step", e.step), ("time", e.time)):
            if ds.ndim == 1:
                lengths[f"{e.name}/{kind}"] = ds.shape[0]
            elif ds.ndim != 0:
                raise fail(path, f"{g}/{e.name}/{kind} has shape {ds.shape}, expected (frames,)")
    n = min(lengths.values())
    longest = max(lengths, key=lengths.get)
    if lengths[longest] - n > 1:
        shortest = min(lengths, key=lengths.get)
        raise fail(path, f"mismatched frame counts: {g}/{longest} has {lengths[longest]} frames, {g}/{shortest} {n}")
    return n


def _series(ds: h5py.Dataset, n: int, where, name: str) -> np.ndarray:
    """An H5MD step or time dataset as an explicit (n,) array (scalar = fixed interval)."""
    if ds.ndim == 0:
        inc = ds[()]
        off = ds.attrs.get("offset", 0)
        return off + inc * np.arange(n)
    if ds.ndim != 1:
        raise fail(where, f"{name} has shape {ds.shape}, expected (frames,)")
    return ds[:n]


def _steps_and_times(path: Path, g: str, elements, n: int, allow_empty: bool) -> tuple[np.ndarray, np.ndarray]:
    """The frames' steps (int64) and times (stored unit), the same for every element, without the trailing
    frames that still hold the fill values (written partially)."""
    pos = elements[0]
    try:
        steps = np.asarray(_series(pos.step, n, path, f"{g}/position/step"))
        times = np.asarray(_series(pos.time, n, path, f"{g}/position/time"), dtype=np.float64)
        for e in elements[1:]:
            s2 = np.asarray(_series(e.step, n, path, f"{g}/{e.name}/step"))
            if not np.array_equal(s2, steps):
                k = int(np.flatnonzero(s2 != steps)[0])
                raise fail(path, f"{g}/{e.name}/step differs from position/step at frame {k} ({s2[k]} vs {steps[k]})")
        while n > 0 and (steps[n - 1] == _STEP_FILL or not np.isfinite(times[n - 1])
                         or not np.isfinite(pos.value[n - 1]).any()):
            n -= 1
        steps = steps[:n].astype(np.int64)
        times = times[:n]
    except OSError as exc:
        raise fail(path, f"cannot read step/time ({exc})") from None
    if n == 0 and not allow_empty:
        raise fail(path, "empty trajectory (0 frames)")
    if not np.isfinite(times).all():
        k = int(np.flatnonzero(~np.isfinite(times))[0])
        raise fail(path, f"{_nonfinite_word(times[k])} time in frame {k}")
    return steps, times


# --------------------------------------------------------------------------- what the file records besides frames


def _ids(f, path: Path, g: str, n_beads: int) -> np.ndarray | None:
    """The beads' source ids (/particles/<group>/id, written on import), None when absent; refused when
    an id repeats."""
    raw = f.get(f"{g}/id")
    if not (isinstance(raw, h5py.Dataset) and raw.ndim == 1 and raw.shape[0] == n_beads):
        return None
    ids = np.asarray(raw[()])
    order = np.argsort(ids, kind="stable")
    same = np.flatnonzero(ids[order][1:] == ids[order][:-1])
    if same.size:
        j1, j2 = sorted((int(order[same[0]]), int(order[same[0] + 1])))
        raise fail(path, f"{g}/id: id {ids[j1]} appears twice (beads {j1} and {j2}); every bead needs its own id")
    return ids


def _run_record(f, path: Path) -> tuple[str, str | None, dict | None]:
    """(configuration JSON, its stored hash or None, the steady-state record or None) of /parameters/drum."""
    attrs = f[DRUM_GROUP].attrs if DRUM_GROUP in f else {}
    config = "{}"
    if "config" in attrs:
        config = _attr_read(attrs["config"])
        if not isinstance(config, str):
            config = str(config)
    stored_hash = str(_attr_read(attrs["config_hash"])) if "config_hash" in attrs else None
    steady = None
    if "steady_state" in attrs:
        try:
            steady = json.loads(str(_attr_read(attrs["steady_state"])))
        except ValueError:
            raise fail(path, "/parameters/drum attribute steady_state is not valid JSON") from None
    return config, stored_hash, steady


# --------------------------------------------------------------------------- the full scan (validate=True)

# A bead counts as outside the drum when its edge lies beyond 1.02 R: the importers'
# first-frame check (catching a wrong plane, unit or drum), applied to every frame read.
OUTSIDE_TOLERANCE = 1.02


def _blocks(ds: h5py.Dataset, n: int, columns=None) -> Iterator[tuple[int, np.ndarray]]:
    """(first frame, frames) of ``ds[:n]`` in blocks of about 16 MiB; ``columns`` picks the last axis's."""
    per_frame = int(np.prod(ds.shape[1:])) or 1
    block = max(1, (1 << 21) // per_frame)
    for a in range(0, n, block):
        chunk = ds[a:min(n, a + block)]
        yield a, (chunk if columns is None else chunk[..., list(columns)])


def _first_nonfinite(chunk: np.ndarray) -> int:
    """The first frame of a block holding a NaN or inf, -1 if none."""
    bad = ~np.isfinite(chunk.reshape(chunk.shape[0], -1)).all(axis=1)
    return int(np.flatnonzero(bad)[0]) if bad.any() else -1


def _scan_positions(ds, n: int, adapt: Adaptation, diameter: np.ndarray, drum: Drum, path, steps) -> None:
    """Every frame's positions finite and every bead inside the drum (one read of the positions;
    drum None: a silo or incline, positions only finite)."""
    if drum is None:
        _scan_finite(ds, n, adapt.columns, "positions", path, steps)
        return
    cx, cz = drum.center
    limit = drum.radius * OUTSIDE_TOLERANCE + 1e-12
    half = 0.5 * diameter
    for a, chunk in _blocks(ds, n, adapt.columns):
        k = _first_nonfinite(chunk)
        if k >= 0:
            raise fail(path, f"{_nonfinite_word(chunk[k])} positions in frame {a + k} (step {int(steps[a + k])})")
        edge = np.hypot(chunk[..., 0] * adapt.f_pos - cx, chunk[..., 1] * adapt.f_pos - cz) + half
        out = edge > limit
        if out.any():
            k, j = (int(v[0]) for v in np.nonzero(out))
            raise fail(path, f"bead {j} lies outside the drum in frame {a + k} (step {int(steps[a + k])}): its edge "
                             f"is {edge[k, j]:.6g} m from the centre {tuple(drum.center)}, the drum radius "
                             f"{drum.radius:g} m (allowed: up to {OUTSIDE_TOLERANCE:g} R); check the drum "
                             "(/parameters/drum or the drum options), the plane and the units")


def _scan_finite(ds, n: int, columns, label: str, path, steps) -> None:
    """Refuse the first frame of ``ds`` holding a NaN or inf, naming it."""
    for a, chunk in _blocks(ds, n, columns):
        k = _first_nonfinite(chunk)
        if k >= 0:
            raise fail(path, f"{_nonfinite_word(chunk[k])} {label} in frame {a + k} (step {int(steps[a + k])})")


def _validate(path, elements, adapt: Adaptation, diameter, drum: Drum, steps) -> None:
    """Read every frame once: positions finite and inside the drum, velocities and spins finite."""
    n = steps.size
    try:
        _scan_positions(elements[0].value, n, adapt, diameter, drum, path, steps)
        _scan_finite(elements[1].value, n, adapt.columns, "velocities", path, steps)
        if len(elements) == 3:
            _scan_finite(elements[2].value, n, None, "angular velocities", path, steps)
    except OSError as exc:
        raise fail(path, f"cannot read the frames ({exc})") from None


# --------------------------------------------------------------------------- read_trajectory


def read_trajectory(path, drum: Drum | None = None, *, diameter=None, group: str | None = None,
                    plane: str | None = None, validate: bool = True, velocity: str = "end",
                    allow_empty: bool = False) -> H5MDRun:
    """Open an H5MD trajectory for streaming frame by frame (docs/formats.md, section 3).

    Parameters
    ----------
    path : str or Path
        The .h5 file.
    drum : Drum or None
        The drum, needed when the file has no /parameters/drum (files from other tools); when
        given it overrides the stored one.
    diameter : array_like, shape (N,), or None
        Diameters (m) when the file has no /particles/<group>/diameter.
    group : str or None
        The particles group (default 'beads', or the only one present).
    plane : str or None
        For 3D files, the two axes forming the 2D (x, z), e.g. 'xz' (spin sign as in
        :func:`drumflow.io._common.plane_axes`).
    validate : bool
        Scan every frame for NaN/inf (frames() checks each frame anyway) and for beads outside
        the drum (edge beyond 1.02 R), refused naming the frame and bead.
    velocity : {"end", "step_mean"}
        Which bead velocity the frames carry: "end" (the end-of-step velocity, /velocity) or
        "step_mean" (displacement over the last step / dt, /velocity_step_mean, written by
        drumflow's simulator).
    allow_empty : bool
        Accept a file with the layout but no frame yet (a run checkpointed before its first
        frame, being resumed); otherwise such a file is refused.

    Returns
    -------
    H5MDRun
        The trajectory, standing in for :class:`~drumflow.types.Run`; frames stream from disk.

    Raises
    ------
    DrumflowError
        One line, naming the file and the fault.
    """
    path = Path(path)
    if velocity not in VELOCITIES:
        raise fail(path, f"velocity = {velocity!r} is not one of {', '.join(map(repr, VELOCITIES))}")
    with _open_h5(path) as f:
        if "h5md" not in f:
            raise fail(path, "not an H5MD file (no /h5md group)")
        g = pick_group(f, path, group)
        elements = _elements(f, path, g, velocity)
        nb, dim, av_vector = _shapes(path, g, elements)
        adapt = projection(path, plane, dim, av_vector)
        steps, times = _steps_and_times(path, g, elements, _frame_count(path, g, elements), allow_empty)
        d = diameters(path, g, nb, None if diameter is not None else _require(f, path, f"{g}/diameter"), diameter)
        ids = _ids(f, path, g, nb)
        the_drum = _read_drum(f, path, drum)
        config, stored_hash, steady = _run_record(f, path)
        geometry = _read_geometry(f, path, config)
        has_av = len(elements) == 3
        adapt = with_units(adapt, path, g, elements[0].value, elements[1].value,
                           elements[2].value if has_av else None, elements[0].time)
        if validate:
            _validate(path, elements, adapt, d, the_drum if geometry is None else None, steps)
        has_stress = _has_load(f, path, g, nb, steps.size)
    layout = _Layout(group=g, velocity=VELOCITIES[velocity], has_av=has_av, adapt=adapt, has_stress=has_stress)
    return H5MDRun(path=path, drum=the_drum, diameter=d, n_frames=steps.size, config_json=config,
                   steps=steps, times=times * adapt.f_time, ids=ids, layout=layout, config_hash=stored_hash,
                   steady_state=steady, geometry=geometry)
