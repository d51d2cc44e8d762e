"""Checks on Run-like inputs; every failure is a one-line DrumflowError naming the fault."""

from __future__ import annotations

import numpy as np

from drumflow.types import DrumflowError


def run_label(run, index=None) -> str:
    """The file name of a run when it has a ``.path``, else "run <index>"."""
    path = getattr(run, "path", None)
    if path is not None:
        return str(path)
    return "run" if index is None else f"run {index}"


def check_drum(drum, label):
    for attr in ("radius", "center", "omega", "gravity"):
        if not hasattr(drum, attr):
            raise DrumflowError(f"{label}: drum has no attribute {attr!r}")
    radius = float(drum.radius)
    if not np.isfinite(radius) or radius <= 0:
        raise DrumflowError(f"{label}: drum radius {drum.radius!r} must be a positive number (m)")
    center = np.asarray(drum.center, dtype=float)
    if center.shape != (2,) or not np.isfinite(center).all():
        raise DrumflowError(f"{label}: drum center {drum.center!r} must be 2 finite numbers (m)")
    if not np.isfinite(float(drum.omega)):
        raise DrumflowError(f"{label}: drum omega {drum.omega!r} is not finite (rad/s)")
    gravity = np.asarray(drum.gravity, dtype=float)
    if gravity.shape != (2,) or not np.isfinite(gravity).all() or np.hypot(*gravity) == 0:
        raise DrumflowError(f"{label}: drum gravity {drum.gravity!r} must be a finite non-zero 2-vector")


def check_run(run, label) -> int:
    """Validate drum and diameters of a Run-like object; returns the bead count."""
    for attr in ("drum", "diameter", "frames"):
        if not hasattr(run, attr):
            raise DrumflowError(f"{label}: not a Run (no attribute {attr!r})")
    check_drum(run.drum, label)
    d = np.asarray(run.diameter)
    if d.ndim != 1 or d.shape[0] == 0:
        raise DrumflowError(f"{label}: diameter has shape {d.shape}, expected (N,) with N >= 1")
    d = d.astype(float)
    bad = ~(np.isfinite(d) & (d > 0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DrumflowError(f"{label}: diameter of bead {i} is {d[i]!r}; diameters must be "
                            f"positive and finite ({int(bad.sum())} bad)")
    return d.shape[0]


def same_drum(runs, labels):
    """All runs must share one drum (radius, centre, omega, gravity)."""
    for run, label in zip(runs[1:], labels[1:]):
        compare_drums(runs[0].drum, labels[0], run.drum, label)


def compare_drums(ref, ref_label, drum, label):
    """DrumflowError naming the first of radius, center, omega, gravity that differs."""
    for attr in ("radius", "center", "omega", "gravity"):
        a = np.asarray(getattr(ref, attr), dtype=float)
        b = np.asarray(getattr(drum, attr), dtype=float)
        if a.shape != b.shape or not np.allclose(a, b, rtol=1e-9, atol=1e-12):
            raise DrumflowError(
                f"{label}: drum {attr} {getattr(drum, attr)!r} differs from "
                f"{getattr(ref, attr)!r} of {ref_label}; all runs must share one drum")


def check_frame(frame, n_beads, label, index):
    """Shapes (N, 2) and finite values of one frame; returns (position, velocity) float64."""
    where = f"{label}: frame {index}"
    step = getattr(frame, "step", None)
    if step is not None:
        where += f" (step {step})"
    try:
        pos = np.asarray(frame.position, dtype=np.float64)
        vel = np.asarray(frame.velocity, dtype=np.float64)
    except AttributeError as exc:
        raise DrumflowError(f"{where}: not a Frame ({exc})") from None
    for name, arr in (("position", pos), ("velocity", vel)):
        if arr.shape != (n_beads, 2):
            raise DrumflowError(f"{where}: {name} has shape {arr.shape}, expected ({n_beads}, 2) "
                                f"to match diameter")
        fin = np.isfinite(arr)
        if not fin.all():
            bad = ~fin.all(axis=1)
            i = int(np.flatnonzero(bad)[0])
            raise DrumflowError(f"{where}: {name} is NaN or infinite for {int(bad.sum())} "
                                f"bead(s), first bead {i}")
    return np.ascontiguousarray(pos), np.ascontiguousarray(vel)


GEOMETRY_KINDS = ("drum", "silo", "incline")  # the kinds the coarse-graining knows the frame of


def run_geometry(run, label):
    """The run's Geometry when it is a silo or an incline; None for a drum (``run.geometry``
    absent, None or of kind 'drum'), which keeps the drum's own path."""
    geo = getattr(run, "geometry", None)
    if geo is None:
        return None
    kind = getattr(geo, "kind", None)
    if kind == "drum":
        return None
    if kind not in GEOMETRY_KINDS or not hasattr(geo, "box"):
        raise DrumflowError(f"{label}: geometry kind = {kind!r} cannot be coarse-grained: allowed "
                            f"{list(GEOMETRY_KINDS)}")
    return geo


def geometry_key(geo):
    """What identifies a geometry for the checks (its stored form), None for a drum."""
    return None if geo is None else geo.to_json()


def same_geometry(runs, labels):
    """All runs must share one geometry (a drum, or the same silo or incline)."""
    ref = geometry_key(run_geometry(runs[0], labels[0]))
    for run, label in zip(runs[1:], labels[1:]):
        if geometry_key(run_geometry(run, label)) != ref:
            raise DrumflowError(f"{label}: geometry differs from that of {labels[0]}; all runs must share "
                                "one geometry")
