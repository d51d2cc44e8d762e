"""Per-frame observables of the flow, for the steady-state test (docs/method.md, "Steady state").

One number per frame and observable, computed from the frame's beads on the analysis axes (x, z in
d, drum-frame velocity in sqrt(g d)); vectorised over beads:

- ``kinetic_energy`` (g d): 1/2 <|c - Omega x r|^2> over the beads, the drum frame's kinetic energy
  per unit mass;
- ``slope_deg`` (deg): the free-surface slope of the frame: theta of the axes plus the tilt of the
  line through the highest bead centre of each 2 d wide column over the central half of the drum;
- ``layer_d`` (d): in the centre column (|x| < 1 d), from its highest bead centre down to the
  deepest bead faster than the phase threshold (0 when none is).
"""

from __future__ import annotations

import numpy as np

__all__ = ["frame_observables", "OBSERVABLES"]

OBSERVABLES = ("kinetic_energy", "slope_deg", "layer_d")  # units: drumflow.types.FRAME_SERIES
COLUMN_D = 2.0  # width of the surface columns (d)


def frame_observables(x, z, vx, vz, *, theta_deg: float, radius_d: float, threshold: float) -> tuple:
    """(kinetic_energy, slope_deg, layer_d) of one frame; inputs on the analysis axes (d, sqrt(g d))."""
    x, z, vx, vz = (np.asarray(a, float) for a in (x, z, vx, vz))
    speed2 = vx * vx + vz * vz
    ke = 0.5 * float(np.mean(speed2)) if speed2.size else float("nan")
    half = 0.5 * float(radius_d)
    sel = np.abs(x) <= half
    slope = float("nan")
    if sel.any():
        ncol = max(1, int(np.ceil(2 * half / COLUMN_D)))
        idx = np.minimum(((x[sel] + half) / COLUMN_D).astype(np.int64), ncol - 1)
        top = np.full(ncol, -np.inf)
        np.maximum.at(top, idx, z[sel])
        ok = np.isfinite(top)
        if ok.sum() >= 3:
            centres = -half + (np.arange(ncol) + 0.5) * COLUMN_D
            b = np.polyfit(centres[ok], top[ok], 1)[0]
            slope = float(theta_deg) - float(np.degrees(np.arctan(b)))  # e_x downhill: steeper is b < 0
    col = np.abs(x) < 1.0
    layer = float("nan")
    if col.any():
        fast = col & (vx > threshold)
        layer = float(z[col].max() - z[fast].min()) if fast.any() else 0.0
    return ke, slope, layer
