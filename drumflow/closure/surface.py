"""A silo's or incline's fields on the closure's axes: z = 0 on the free surface, z < 0 below it.

The closure reads depth below a free surface (the equation of state's T_ref = -z cos(theta) / K,
docs/method.md "Closure and consistency"); the drum's analysis axes put it at z = 0.  The silo's and
the incline's axes are the geometry's (docs/method.md, "Geometries"): origin at the outlet or on the
base.  This step finds the free surface from the packing fraction, half the bulk value crossed
from above in each column as the drum's surface is, takes the median height over the columns
(the incline's surface is flat; the silo's heap dips over the outlet: the median is the heap away
from the crater, and the dip is left in the data, stated in the attrs) and shifts z by it.  The
wall distances of the closure then come from the empty cells (drum_radius_d = NaN).  The silo
flows down, so its flowing phase is the speed above the threshold, not v_x.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import DrumflowError

__all__ = ["surface_frame", "free_surface_height"]


def free_surface_height(fields) -> tuple[float, np.ndarray]:
    """(median height, per-column heights) of the free surface (d, on the fields' z): where nu
    first reaches half its bulk value (the median over the filled cells) coming down each column."""
    z = np.asarray(fields.z, float)
    nu = np.asarray(fields.nu, float)
    filled = np.isfinite(nu) & (np.asarray(fields.count) > 0)
    if filled.sum() < 10:
        raise DrumflowError(f"surface: only {int(filled.sum())} filled cells; need at least 10 to find the free "
                            "surface")
    half = 0.5 * float(np.median(nu[filled]))
    order = np.argsort(z)[::-1]  # top row first
    heights = np.full(nu.shape[1], np.nan)
    for i in range(nu.shape[1]):
        col = np.where(filled[order, i], nu[order, i], 0.0)
        above = np.flatnonzero(col >= half)
        if above.size == 0:
            continue
        k = above[0]
        if k == 0:
            heights[i] = z[order[0]]
            continue
        z1, z0 = z[order[k - 1]], z[order[k]]  # the cell above (below half) and the first at half
        v1, v0 = col[k - 1], col[k]
        heights[i] = z0 + (half - v0) * (z1 - z0) / (v1 - v0)
    if not np.isfinite(heights).any():
        raise DrumflowError("surface: no column reaches half the bulk packing fraction")
    return float(np.nanmedian(heights)), heights


def surface_frame(fields, shift_d: float | None = None):
    """The fields of a silo or incline (``attrs["geometry_kind"]``) with z = 0 on the free surface;
    a drum's fields unchanged.  shift_d: the surface height (d) to use instead of the measured one
    (the subsets of a run take the whole run's).  The shift and the surface's spread over the
    columns go to attrs."""
    kind = fields.attrs.get("geometry_kind", "drum")
    if kind == "drum" or "surface_shift_d" in fields.attrs:
        return fields
    h, heights = free_surface_height(fields)
    if shift_d is not None:
        h = float(shift_d)
    attrs = dict(fields.attrs)
    ok = np.isfinite(heights)
    attrs.update(surface_shift_d=h, surface_min_d=float(heights[ok].min()) - h,
                 surface_max_d=float(heights[ok].max()) - h,
                 surface_rule="nu = half its bulk value, coming down each column; median over the columns")
    snap = fields.snapshot
    if snap is not None:
        snap = replace(snap, z=np.asarray(snap.z, float) - h)
    out = replace(fields, z=np.asarray(fields.z, float) - h, drum_radius_d=float("nan"),
                  center_d=(float(fields.center_d[0]), float(fields.center_d[1]) - h), attrs=attrs, snapshot=snap)
    if kind == "silo":
        # below the floor (z = 0 on the geometry's axes) the beads fall freely to be re-injected: not
        # part of the flow in the silo, so those rows are dropped (count 0, NaN) before any fit
        out = _drop_rows(out, np.asarray(fields.z, float) < 0.0)
        attrs["dropped"] = "the rows below the silo's floor (free fall to the re-injection)"
        speed = np.hypot(np.asarray(out.vx, float), np.asarray(out.vz, float))
        with np.errstate(invalid="ignore"):
            phase = np.where(np.asarray(out.count) > 0, (speed > fields.threshold).astype(float), np.nan)
        attrs["phase_rule"] = "flowing where the speed |v| exceeds the threshold (the silo flows down)"
        out = replace(out, phase=phase, attrs=attrs)
    return out


def _drop_rows(fields, rows):
    """The fields with the grid rows ``rows`` (a (nz,) mask) emptied: count 0, every field NaN."""
    def empty(a):
        a = np.array(a, dtype=float, copy=True)
        a[rows, ...] = np.nan
        return a

    names = ("vx", "vz", "T", "nu", "q", "psi", "phase")
    count = np.array(fields.count, dtype=float, copy=True)
    count[rows, ...] = 0.0
    stress = None if fields.stress is None else {k: empty(v) for k, v in fields.stress.items()}
    variances = {k: empty(v) for k, v in fields.variances.items()}
    return replace(fields, count=count, stress=stress, variances=variances,
                   **{n: empty(getattr(fields, n)) for n in names})
