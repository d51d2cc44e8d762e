"""Writing another code's particle frames as a drumflow trajectory: the checks every importer makes.

An importer reads its format into :class:`Particles` (one frame: ids, 2D positions and
velocities in SI, diameters, optional spin) and hands them to :func:`ingest`, which sorts the
beads by id and refuses, in one line naming the file (and frame), duplicate ids, non-finite
values, non-positive sizes, beads outside the drum, beads inserted or deleted, a diameter that
changes, a spin present in some frames only and steps out of order; then writes the H5MD file
atomically (temporary sibling, rename).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._atomic import commit, temp_sibling
from .._faults import hit
from ..types import Drum, DrumflowError, Frame
from ._common import config_hash, fail, prepare_output
from ._options import Option, OptionError
from .h5md import H5MDRun, TrajectoryWriter, read_trajectory

__all__ = ["Particles", "ingest", "check_inside", "finish", "id_change", "source_paths"]

# What a message about a bead outside the drum or a flat axis asks to check: the options of the
# importer that set the plane and units (text, and the Option each names).
Hint = Sequence[str | Option]
PLANE_AND_UNITS: Hint = (Option("plane"), ", ", Option("units"))


@dataclass(frozen=True)
class Particles:
    """One frame of a foreign file, SI, 2D lab frame of the drum plane (x right, z up).

    where : the file (and frame) error messages name
    step, time (s); ids (N,) int; position, velocity (N, 2) m, m/s; diameter (N,) m;
    spin (N,) rad/s counter-clockwise, or None
    """

    where: str
    step: int
    time: float
    ids: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    diameter: np.ndarray
    spin: np.ndarray | None = None


def source_paths(src) -> list[Path]:
    """An importer's ``src``: one file, or a sequence of files (refused when empty)."""
    if isinstance(src, (str, Path)):
        return [Path(src)]
    paths = [Path(p) for p in src]
    if not paths:
        raise DrumflowError("no source file given")
    return paths


def check_inside(where, pos, d, drum: Drum, hint: Hint) -> None:
    """Refuse (one line) beads whose edge lies beyond the drum wall by more than 2 %: a wrong plane,
    unit or drum."""
    r = np.hypot(pos[:, 0] - drum.center[0], pos[:, 1] - drum.center[1]) + 0.5 * d
    outside = r > drum.radius * 1.02 + 1e-12
    if outside.any():
        k = int(outside.sum())
        raise OptionError(
            where,
            f"{k} of {pos.shape[0]} beads lie outside the drum (radius {drum.radius} m, centre {tuple(drum.center)} m; "
            f"farthest edge at {r.max():.4g} m from the centre); check ", *hint, " and ", Option("drum.radius"), "/",
            Option("drum.center"),
        )


def finish(writer, tmp: Path, out: Path) -> H5MDRun:
    """Close an import's temporary file and move it onto ``out`` (fsync, rename): never a partial ``out``."""
    writer.close()
    try:
        commit(tmp, out)
    except OSError as exc:
        if Path(tmp).exists():
            Path(tmp).unlink()
        raise fail(out, f"cannot write the file ({exc.strerror or exc})") from None
    return read_trajectory(out)


def id_change(ref_ids: np.ndarray, ids: np.ndarray) -> str | None:
    """None if a frame holds exactly the first frame's (sorted) ids, else what changed."""
    if ids.shape == ref_ids.shape and not np.any(ids != ref_ids):
        return None
    missing = np.setdiff1d(ref_ids, ids)
    extra = np.setdiff1d(ids, ref_ids)
    return f"id {missing[0]} missing" if missing.size else f"new id {extra[0]}"


def ingest(frames: Iterable[Particles], out, drum: Drum, config_json, *, force: bool = False,
           check_drum: bool = True, hint: Hint = PLANE_AND_UNITS,
           noun: str = "particles") -> H5MDRun:
    """Check and write ``frames`` (in recording order) as the H5MD trajectory ``out``.

    config_json : the JSON recorded as the trajectory's configuration, or a callable giving it at the
                  first frame (a reader that learns its plane or units there)
    hint        : the options a bead outside the drum or a flat axis asks to check (besides the drum)
    noun        : what the messages call the particles ("atoms" for a LAMMPS dump, "beads", ...)
    """
    out = prepare_output(out, force, "trajectory file")
    tmp = temp_sibling(out)
    single = noun[:-1] if noun.endswith("s") else noun  # "atom", "bead", "particle"
    writer = None
    ref_ids = ref_d = None
    last_step = None
    try:
        for p in frames:
            ids = np.asarray(p.ids)
            if ids.size == 0:
                raise fail(p.where, "holds no particles")
            order = np.argsort(ids, kind="stable")
            ids_sorted = ids[order].astype(np.int64)
            dup = np.flatnonzero(np.diff(ids_sorted) == 0)
            if dup.size:
                raise fail(p.where, f"{single} id {ids_sorted[dup[0]]} appears twice")
            pos = np.asarray(p.position, float)[order]
            vel = np.asarray(p.velocity, float)[order]
            d = np.asarray(p.diameter, float)[order]
            spin = None if p.spin is None else np.asarray(p.spin, float)[order]
            for name, a in (("position", pos), ("velocity", vel), ("size", d), ("angular velocity", spin)):
                if a is not None and not np.isfinite(a).all():
                    k = int(np.flatnonzero(~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1))[0])
                    raise fail(p.where, f"the {name} of {single} id {ids_sorted[k]} is not finite")
            if last_step is not None and p.step <= last_step:
                raise fail(p.where, f"step {p.step} comes after step {last_step} (files out of order?)")
            if check_drum:
                check_inside(p.where, pos, d, drum, hint)
            if writer is None:
                if np.any(d <= 0):
                    raise fail(p.where, f"the size of {single} id {ids_sorted[int(np.argmin(d))]} is not positive")
                flat = [ax for ax, col in (("x", 0), ("z", 1)) if ids.size > 1 and np.ptp(pos[:, col]) == 0.0]
                if flat:
                    raise OptionError(p.where, f"every {single} has the same {flat[0]} in step {p.step}: it is not "
                                               "an axis of the drum plane; check ", *hint)
                ref_ids, ref_d = ids_sorted, d
                cfg = config_json() if callable(config_json) else config_json
                writer = TrajectoryWriter(tmp, drum, d, config_json=cfg, force=True,
                                          with_angular_velocity=spin is not None, ids=ids_sorted,
                                          config_hash=config_hash(cfg), label=out)
            else:
                what = id_change(ref_ids, ids_sorted)
                if what:
                    raise fail(p.where, f"step {p.step} has {ids.size} {noun}, the first frame {ref_ids.size} "
                                        f"({what}); {noun} must not be inserted or deleted")
                if not np.allclose(d, ref_d, rtol=1e-9, atol=0.0):
                    j = int(np.flatnonzero(~np.isclose(d, ref_d, rtol=1e-9, atol=0.0))[0])
                    raise fail(p.where, f"the diameter of {single} id {ref_ids[j]} changes in step {p.step}")
                if (spin is None) == writer.with_angular_velocity:
                    raise fail(p.where, f"step {p.step}: an angular velocity in some frames only")
            writer.write(Frame(step=int(p.step), time=float(p.time), position=pos, velocity=vel,
                               angular_velocity=spin))
            hit("import")
            last_step = int(p.step)
        if writer is None:
            raise fail(out, "no frames to import")
    except BaseException:
        if writer is not None:
            writer.close()
        if Path(tmp).exists():
            Path(tmp).unlink()
        raise
    return finish(writer, tmp, out)
