"""Reading a trajectory: H5MDRun (frames streamed from disk), read_trajectory, is_h5md.

Part of drumflow.io.h5md (its docstring describes the layout; docs/formats.md, section 3)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ...types import Drum, Frame, Run
from .._common import (
    fail,
    h5file,
    hdf5_error,
    plane_axes,
    require_hdf5,
    unit_factor,
)
from ._layout import _DRUM_KEYS, _STEP_FILL, DRUM_GROUP, PARTICLES, VELOCITIES, _attr_read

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
