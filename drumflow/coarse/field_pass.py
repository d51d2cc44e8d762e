"""The passes over one run's frames and the Fields they make (docs/method.md, "Coarse-graining").

Each pass calls ``run.frames()`` afresh (memory does not grow with the number of frames):

- the field pass (:func:`accumulate_run`): per bead drum-frame velocity, Voronoi nu and q,
  binned into mergeable per-cell (count, mean, M2) on the grid of the surface pass
  (:func:`~.axes.analysis_grid`);
- only for ``temperature="local"``, the temperature pass (:func:`accumulate_local_temperature`):
  per-bead ``1/2 |c - v(r_i)|^2`` with v bilinearly interpolated;
- :func:`fields_from_accumulators` (and :func:`subset_fields` for a leave-one-out set): the
  merged accumulators as Fields.

The driver that runs these passes over a set of runs and merges them (``coarse_grain``, and the
pipeline's files) is :mod:`.passes`.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from drumflow.types import DrumflowError, Fields, Snapshot

from ._kernels import bilinear
from ._validate import check_frame, check_run, compare_drums, geometry_key, run_geometry, run_label
from .accumulators import GridAccumulator
from .axes import AnalysisGrid, _progress, free_surface_slope, time_blocks
from .observables import OBSERVABLES, frame_observables
from .stream import incline_stream_function, phase_map, silo_stream_function, stream_function
from .stress import StressAccumulator, bead_density, rotate, stress_fields
from .voronoi import geometry_walls, voronoi_cells

__all__ = ["accumulate_run", "accumulate_local_temperature", "fields_from_accumulators", "subset_fields",
           "FIELD_NAMES"]

FIELD_NAMES = ("vx", "vz", "nu", "q")
CAP_D = 1.0          # free-surface cap radius about each bead (d)
WALL_TOL_D = 1e-4    # largest outward offset of the polygonal wall (d)


def _check_against_grid(run, grid: AnalysisGrid, label):
    if geometry_key(run_geometry(run, label)) != geometry_key(grid.geometry):
        raise DrumflowError(f"{label}: geometry differs from that of the analysis grid; the grid must be "
                            "built from runs of the same geometry")
    compare_drums(grid.drum, "the analysis grid", run.drum, label)


def _cells_of(grid: AnalysisGrid):
    """frame (x, z, vx, vz, diameter, all in d and sqrt(g d)) -> VoronoiCells, for the grid's walls."""
    if grid.geometry is None:
        return lambda x, z, vx, vz, diam: voronoi_cells(x, z, vx, vz, diam, drum_center=grid.center_d,
                                                        drum_radius=grid.radius_d, cap=CAP_D,
                                                        wall_tolerance=WALL_TOL_D)
    walls = geometry_walls(grid.geometry, grid.d_mean_m)
    return lambda x, z, vx, vz, diam: voronoi_cells(x, z, vx, vz, diam, cap=CAP_D, **walls)


def accumulate_run(run, grid: AnalysisGrid, *, snapshot_frame=None, progress=False,
                   label=None, blocks: int = 0, threshold: float = 0.2) -> GridAccumulator:
    """Field pass over one run: per-cell (count, mean, M2) of vx, vz, nu, q.

    run            : Run-like (drum, diameter, frames())
    grid           : AnalysisGrid from :func:`analysis_grid`
    snapshot_frame : frame index (negative counts from the end) whose per-bead
                     values are kept for Fields.snapshot; None keeps none
    blocks         : when >= 2 and the run knows its ``n_frames``, also the accumulator of each
                     of that many consecutive blocks of frames, in ``.blocks`` (time-block errors)
    threshold      : flowing phase threshold (sqrt(g d)) of the per-frame layer thickness
    Also the per-frame observables of :mod:`.observables` and the frame times, in ``.series``,
    and, when every frame carries ``contact_stress`` and the run's bead density is known
    (:func:`~.stress.bead_density`), the per-cell sums of the stress fields in ``.stress``
    (:class:`~.stress.StressAccumulator`; ``.stress_note`` says why not otherwise).
    Units: vx, vz sqrt(g d) (drum frame, analysis axes), nu -, q sqrt(g/d).
    A silo or an incline (``run.geometry``, the grid's): lab velocity on its axes, cells clipped
    by its walls (:func:`~.voronoi.geometry_walls`).
    """
    label = label or run_label(run)
    n_beads = check_run(run, label)
    _check_against_grid(run, grid, label)
    acc = GridAccumulator(grid, FIELD_NAMES)
    acc.n_runs = 1
    diam_d = np.asarray(run.diameter, dtype=float) / grid.d_mean_m
    keep = None
    if snapshot_frame is not None:
        snapshot_frame = int(snapshot_frame)
        keep = deque(maxlen=-snapshot_frame) if snapshot_frame < 0 else None
    snap = None
    q_boundary = 0
    series = {name: [] for name in ("time_s", *OBSERVABLES)}
    block_of = time_blocks(getattr(run, "n_frames", None), blocks)
    if block_of is not None:
        acc.blocks = [GridAccumulator(grid, FIELD_NAMES) for _ in range(int(block_of.max()) + 1)]
        for b in acc.blocks:
            b.n_runs = 1
    rho_p = bead_density(run)
    stress = None
    stress_ok = True
    bead_area = np.pi * np.asarray(run.diameter, dtype=float) ** 2 / 4.0
    rot = np.array([grid.e_x, grid.e_z])
    cells_of = _cells_of(grid)
    for k, frame in enumerate(_progress(run.frames(), progress, f"{label}: field pass", run)):
        pos, vel = check_frame(frame, n_beads, label, k)
        x, z, vx, vz = grid.transform(pos, vel)
        block = acc.blocks[block_of[k]] if block_of is not None and k < block_of.size else None
        stress_ok, stress = _add_stress(acc, stress, stress_ok, frame, k, rho_p, grid, rot, bead_area, vel,
                                        x, z, n_beads, label, block)
        vor = cells_of(x, z, vx, vz, diam_d)
        cells, n_out = grid.cells(x, z)
        values = np.column_stack((vx, vz, vor.nu, vor.vorticity))
        series["time_s"].append(float(getattr(frame, "time", np.nan)))
        for name, v in zip(OBSERVABLES, frame_observables(x, z, vx, vz, theta_deg=grid.theta_deg,
                                                           radius_d=grid.radius_d, threshold=threshold)):
            series[name].append(v)
        in_drum = np.isfinite(vor.area)
        targets = [acc]
        if block_of is not None and k < block_of.size:
            targets.append(acc.blocks[block_of[k]])
        for a in targets:
            a.cells.add(cells, values)
            a.n_frames += 1
            a.n_samples += n_beads
            a.outside += n_out
            a.outside_drum += int(n_beads - in_drum.sum())
        q_boundary += int((in_drum & ~vor.interior).sum())
        if snapshot_frame is not None:
            rec = dict(x=x, z=z, vx=vx, vz=vz, nu=vor.nu, q=vor.vorticity, cells=cells,
                       frame=k, step=int(getattr(frame, "step", k)),
                       time=float(getattr(frame, "time", np.nan)), run=label)
            if keep is not None:
                keep.append(rec)
            elif k == snapshot_frame:
                snap = rec
    if acc.n_frames == 0:
        raise DrumflowError(f"{label}: trajectory has no frames")
    if block_of is not None and acc.n_frames != block_of.size:
        acc.blocks = []  # the run held another number of frames than it announced: no blocks
    acc.series = {k: np.asarray(v, float) for k, v in series.items()}
    acc.series["run"] = np.zeros(acc.n_frames)
    if snapshot_frame is not None:
        if keep is not None:
            snap = keep[0] if len(keep) == keep.maxlen else None
        if snap is None:
            raise DrumflowError(f"{label}: snapshot_frame {snapshot_frame} is out of range for "
                                f"{acc.n_frames} frames")
        acc.snapshot = snap
    acc.tally("q_boundary_samples", q_boundary)
    acc.stress = stress if stress_ok else None
    if not stress_ok:
        for b in acc.blocks:
            b.stress = None
    return acc


def _add_stress(acc, stress, ok, frame, k, rho_p, grid, rot, bead_area, vel, x, z, n_beads, label, block=None):
    """One frame into the stress sums (and into ``block``'s, the frame's time block, when given);
    returns (still ok, accumulator). A run whose first frame has no contact stress, or whose bead
    density is unknown, gets none, with the reason in acc.stress_note."""
    if not ok:
        return False, None
    S = getattr(frame, "contact_stress", None)
    if S is None:
        if k > 0:
            acc.stress_note = f"absent: {label}: frame {k} carries no contact stress where frame 0 does"
        else:
            acc.stress_note = f"absent: {label} carries no contact stress (an older trajectory or an import)"
        return False, None
    if rho_p is None:
        acc.stress_note = (f"absent: {label}: the bead density is unknown (no beads.density in its "
                           "configuration), so the stress has no paper unit and the mass no value")
        return False, None
    S = np.asarray(S, dtype=float)
    if S.shape != (n_beads, 2, 2) or not np.isfinite(S).all():
        raise DrumflowError(f"{label}: frame {k}: contact_stress must be finite of shape ({n_beads}, 2, 2), "
                            f"got {S.shape}")
    if stress is None:
        stress = StressAccumulator(grid.n_cells, rho_p)
    cells, _ = grid.cells(x, z)
    u = (np.asarray(vel, dtype=float) @ rot.T) / grid.velocity_scale
    S_axes = rotate(S, grid.e_x, grid.e_z)
    stress.add(cells, bead_area, u, S_axes)
    if block is not None:
        if block.stress is None:
            block.stress = StressAccumulator(grid.n_cells, rho_p)
        block.stress.add(cells, bead_area, u, S_axes)
    return True, stress


def _mean_grids(acc: GridAccumulator, grid: AnalysisGrid):
    shape = (grid.nz, grid.nx)
    return (acc.cells.means("vx").reshape(shape), acc.cells.means("vz").reshape(shape))


def accumulate_local_temperature(run, grid: AnalysisGrid, fields_acc: GridAccumulator, *,
                                 progress=False, label=None) -> GridAccumulator:
    """Extra pass: per-cell stats of T_i = 1/2 |c_i - v(r_i)|^2 (g d), v bilinear at the bead.

    fields_acc : the merged field accumulator (all runs) whose mean velocity is subtracted.
    """
    label = label or run_label(run)
    n_beads = check_run(run, label)
    _check_against_grid(run, grid, label)
    if fields_acc.grid_key != grid.key:
        raise DrumflowError("the field accumulator was built on a different analysis grid")
    mvx, mvz = _mean_grids(fields_acc, grid)
    x0c = grid.x0 + 0.5 * grid.cell
    z0c = grid.z0 + 0.5 * grid.cell
    acc = GridAccumulator(grid, ("T",))
    acc.n_runs = 1
    for k, frame in enumerate(_progress(run.frames(), progress, f"{label}: temperature pass",
                                        run)):
        pos, vel = check_frame(frame, n_beads, label, k)
        x, z, vx, vz = grid.transform(pos, vel)
        cells, n_out = grid.cells(x, z)
        ux = bilinear(mvx, x0c, z0c, grid.cell, x, z, cells)
        uz = bilinear(mvz, x0c, z0c, grid.cell, x, z, cells)
        acc.cells.add(cells, 0.5 * ((vx - ux) ** 2 + (vz - uz) ** 2))
        acc.n_frames += 1
        acc.n_samples += n_beads
        acc.outside += n_out
    if acc.n_frames == 0:
        raise DrumflowError(f"{label}: trajectory has no frames")
    return acc


def _snapshot(snap, grid, mvx, mvz, local):
    if snap is None:
        return None
    cells = snap["cells"]
    if local:
        x0c = grid.x0 + 0.5 * grid.cell
        z0c = grid.z0 + 0.5 * grid.cell
        ux = bilinear(mvx, x0c, z0c, grid.cell, snap["x"], snap["z"], cells)
        uz = bilinear(mvz, x0c, z0c, grid.cell, snap["x"], snap["z"], cells)
    else:
        ok = cells >= 0
        ux = np.full(cells.shape, np.nan)
        uz = np.full(cells.shape, np.nan)
        ux[ok] = mvx.ravel()[cells[ok]]
        uz[ok] = mvz.ravel()[cells[ok]]
    T = 0.5 * ((snap["vx"] - ux) ** 2 + (snap["vz"] - uz) ** 2)
    return Snapshot(x=snap["x"], z=snap["z"], T=T, nu=snap["nu"], q=snap["q"])


def _method_attrs(acc: GridAccumulator, grid: AnalysisGrid, local: bool, filled: int) -> dict:
    """The attributes that say how the fields were made: method choices, tallies, the paper units in SI."""
    d, g = grid.d_mean_m, grid.g
    vs = grid.velocity_scale
    surf = grid.surface
    attrs = {
        "temperature": "local" if local else "paper",
        "temperature_definition": (
            "1/2 |c_i - v(r_i)|^2, v bilinear in the cell-centre means at the bead"
            if local else "1/2 |c_i - v(cell of i)|^2 averaged per cell = 1/2 (M2_vx + M2_vz)/n"),
        "cell_d": grid.cell,
        "cell_m": grid.cell * d,
        "outside": int(acc.outside),
        "outside_drum": int(acc.outside_drum),
        "n_samples": int(acc.n_samples),
        "theta_method": grid.theta_method,
        "lab_slope_deg": grid.lab_slope_deg,
        "e_x_lab": list(grid.e_x),
        "e_z_lab": list(grid.e_z),
        "mirrored": int(grid.mirrored),
        "axes": "e_x downhill along the free surface, e_z outward normal, origin on the surface "
                "closest to the drum centre, z < 0 in the pile",
        "surface_columns": int(surf.get("n_columns", 0)),
        "surface_rms_d": float(surf.get("rms_d", np.nan)),
        "surface_bulk_nu": float(surf.get("bulk_nu", np.nan)),
        "velocity_frame": "drum frame: c - Omega x (r - center)",
        "voronoi": f"Voronoi cell clipped by the drum wall and by a disk of radius {CAP_D:g} d "
                   "about the bead (free-surface cap)",
        "cap_radius_d": CAP_D,
        "vorticity": "circulation around the Voronoi cell dilated by 2 over its area (4 A_i), "
                     "clockwise, q = dz vx - dx vz",
        "vorticity_boundary": "beads whose cell touches the wall or the cap get no q and are "
                              "left out of the q average (q_count in variances)",
        "q_boundary_samples": int(acc.extra.get("q_boundary_samples", 0)),
        "psi_method": "trapezoid in z from the exact wall position; empty cells in a column "
                      "interpolated linearly in z",
        "psi_filled_cells": int(filled),
        **({} if grid.geometry is None else _geometry_attrs(grid)),
        "variances": "per-sample population variance M2/n per cell",
        "length_scale_m": d,
        "velocity_scale_m_s": vs,
        "temperature_scale_m2_s2": g * d,
        "vorticity_scale_1_s": float(np.sqrt(g / d)),
        "stream_function_scale_m2_s": d * vs,
    }
    return attrs


def _geometry_attrs(grid: AnalysisGrid) -> dict:
    """The method attributes that differ for a silo or an incline (replacing the drum's)."""
    kind = grid.geometry.kind
    walls = {"silo": "the silo's wall and floor segments (a floor segment clips only the beads above it, "
                     "so the outlet stays open)",
             "incline": "the glued base beads (seeds whose own cells are dropped), periodic x (images of the "
                        "beads near the ends)"}[kind]
    psi = {"silo": "psi = -integral of vz dx along each row from psi = 0 on the left wall (trapezoid in x "
                   "from the exact wall position, empty cells interpolated linearly in x); vx = dz psi, "
                   "vz = -dx psi, psi at the right wall = the row's discharge",
           "incline": "psi = integral of vx dz up each column from psi = 0 on the base line z = 0 "
                      "(trapezoid in z, empty cells interpolated linearly in z)"}[kind]
    return {
        "geometry_kind": kind,
        "axes": grid.theta_method,
        "surface_columns": 0,
        "velocity_frame": "lab frame (static walls)",
        "voronoi": f"Voronoi cell clipped by {walls} and by a disk of radius {CAP_D:g} d about the bead "
                   "(free-surface cap)",
        "psi_method": psi,
    }


def _stream(vx, vz, grid: AnalysisGrid):
    """(psi, filled) of the mean velocity from the grid's walls (docs/method.md, "Geometries beyond the drum")."""
    geo = grid.geometry
    if geo is None:
        return stream_function(vx, grid.x, grid.z, center=grid.center_d, radius=grid.radius_d, return_filled=True)
    if geo.kind == "silo":
        return silo_stream_function(vz, grid.x, grid.z, x_wall=geo.box[0] / grid.d_mean_m, return_filled=True)
    return incline_stream_function(vx, grid.x, grid.z, z_base=0.0, return_filled=True)


def fields_from_accumulators(acc: GridAccumulator, grid: AnalysisGrid, *, threshold=0.2,
                             local_temperature: GridAccumulator | None = None) -> Fields:
    """Finalize merged accumulators into Fields (paper units).

    T is ``1/2 (M2_vx + M2_vz) / n`` per cell (the paper's definition, exact from
    the accumulators) unless ``local_temperature`` (from
    :func:`accumulate_local_temperature`) is given.
    """
    if acc.grid_key != grid.key:
        raise DrumflowError("the field accumulator was built on a different analysis grid")
    if not np.isfinite(threshold):
        raise DrumflowError(f"threshold {threshold!r} must be a finite number (sqrt(g d))")
    shape = (grid.nz, grid.nx)
    cells = acc.cells
    count = cells.counts("vx").reshape(shape).copy()
    vx, vz = _mean_grids(acc, grid)
    nu = cells.means("nu").reshape(shape)
    q = cells.means("q").reshape(shape)
    local = local_temperature is not None
    if local:
        if local_temperature.grid_key != grid.key:
            raise DrumflowError("the temperature accumulator was built on a different grid")
        T = local_temperature.cells.means("T").reshape(shape)
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            T = 0.5 * (cells.m2s("vx") + cells.m2s("vz")).reshape(shape) / count
    psi, filled = _stream(vx, vz, grid)
    psi = np.where(count > 0, psi, np.nan)
    phase = phase_map(vx, count, threshold)
    variances = {name: cells.variance(name).reshape(shape) for name in FIELD_NAMES}
    variances["q_count"] = cells.counts("q").reshape(shape).copy()
    if local:
        variances["T"] = local_temperature.cells.variance("T").reshape(shape)
    snap = acc.snapshot
    attrs = _method_attrs(acc, grid, local, filled)
    stress = None
    if getattr(acc, "stress", None) is not None:
        stress, stress_attrs = stress_fields(acc.stress, grid, phase)
        attrs.update(stress_attrs)
    else:
        attrs["stress"] = getattr(acc, "stress_note", "absent")
    if snap is not None:
        attrs.update(snapshot_run=str(snap["run"]), snapshot_frame=int(snap["frame"]),
                     snapshot_step=int(snap["step"]), snapshot_time_s=float(snap["time"]))
    return Fields(
        x=grid.x, z=grid.z, vx=vx, vz=vz, T=T, nu=nu, q=q, psi=psi, count=count, phase=phase,
        theta_deg=float(grid.theta_deg), omega_rpm=grid.drum.omega_rpm,
        d_mean_m=float(grid.d_mean_m), g=float(grid.g), n_frames=int(acc.n_frames), n_runs=int(acc.n_runs),
        threshold=float(threshold), origin_m=grid.origin_m, drum_radius_d=float(grid.radius_d),
        center_d=grid.center_d, snapshot=_snapshot(snap, grid, vx, vz, local),
        variances=variances, series=dict(acc.series), attrs=attrs, stress=stress)


def subset_fields(acc: GridAccumulator, grid: AnalysisGrid, density, *, threshold=0.2) -> Fields:
    """Fields of a subset of the data (a time block of one run, or one run of several) on the
    axes of the whole, with the subset's own free-surface slope (from ``density``, its
    SurfaceDensity) as theta_deg unless the slope was given, and its own stress fields when the
    runs carry stress.  No snapshot, no variances: the subset serves only to measure how much the
    closure's and the rheology's numbers move between subsets."""
    from dataclasses import replace

    sub = fields_from_accumulators(acc, grid, threshold=threshold)
    theta = grid.theta_deg
    if density is not None and grid.geometry is None and not grid.theta_method.startswith("given"):
        theta = float(free_surface_slope(density)["theta_deg"])
    return replace(sub, theta_deg=theta, snapshot=None, variances={}, series={},
                   attrs={**sub.attrs, "subset_frames": int(acc.n_frames)})
