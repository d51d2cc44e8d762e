"""Closure step "flow": the shape of the steady flow, the numbers the paper quotes per speed.

From the coarse-grained fields alone (paper units): the flowing-layer thickness at x = 0 (depth
below the free surface where the drum-frame v_x falls to the phase threshold, linear between
cell centres), the largest drum-frame v_x over the central half of the drum (|x| <= R/2), the
count-weighted mean T of the flowing cells and their share of the pile.  Cells with fewer than
``min_count`` samples are left out.  The free-surface slope is Fields.theta_deg.
"""

from __future__ import annotations

import numpy as np

from drumflow.types import DrumflowError, FlowResult

__all__ = ["flow_step", "MIN_COUNT"]

MIN_COUNT = 20  # samples a cell needs to enter the profile and the maxima


def flow_step(fields, *, threshold: float | None = None, min_count: int = MIN_COUNT) -> FlowResult:
    """Flowing-layer thickness, maximum surface speed and mean flowing T (see the module docstring)."""
    x = np.asarray(fields.x, float)
    z = np.asarray(fields.z, float)
    vx = np.asarray(fields.vx, float)
    T = np.asarray(fields.T, float)
    count = np.nan_to_num(np.asarray(fields.count, float))
    thr = float(fields.threshold if threshold is None else threshold)
    ok = (count >= min_count) & np.isfinite(vx)
    if not ok.any():
        raise DrumflowError(f"flow: no cell has {min_count} samples or more")
    col = int(np.argmin(np.abs(x)))
    prof = np.where(ok[:, col], vx[:, col], np.nan)
    order = np.argsort(z)[::-1]  # from the free surface down
    zs, vs = z[order], prof[order]
    thickness = np.nan
    seen = False
    for k in range(len(zs) - 1):
        if not np.isfinite(vs[k]):
            continue
        seen = seen or vs[k] > thr
        if seen and np.isfinite(vs[k + 1]) and vs[k] > thr >= vs[k + 1]:
            zc = zs[k] + (thr - vs[k]) * (zs[k + 1] - zs[k]) / (vs[k + 1] - vs[k])
            thickness = -zc
            break
    R = float(fields.drum_radius_d)
    half = 0.5 * R if np.isfinite(R) else 0.5 * float(np.ptp(x))
    central = ok & (np.abs(x)[None, :] <= half)
    if not central.any():
        raise DrumflowError("flow: no cell with enough samples in the central half of the drum")
    flowing = ok & (vx > thr)
    w = np.where(flowing, count, 0.0)
    return FlowResult(
        flowing_thickness_d=float(thickness),
        max_surface_speed=float(np.nanmax(np.where(central, vx, np.nan))),
        mean_T_flowing=float(np.sum(np.where(flowing, np.nan_to_num(T), 0.0) * w) / w.sum()) if w.sum() else np.nan,
        flowing_fraction=float(w.sum() / count[ok].sum()),
        vx_profile_x0=prof,
    )
