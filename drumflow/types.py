"""Small frozen containers passed between the pipeline stages.

The stages (``sim``, ``coarse``, ``closure``, ``plots``) never import each
other; they exchange these plain containers, and ``io`` turns them into the
files of docs/formats.md.  Units are stated per field: SI for trajectories,
the paper's units (length ``d``, velocity ``sqrt(g d)``, temperature ``g d``,
vorticity ``sqrt(g/d)``, stream function ``d sqrt(g d)``) for fields.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

__all__ = ["Drum", "Frame", "Run", "Snapshot", "Fields", "ClosureResult", "DrumflowError"]


class DrumflowError(ValueError):
    """A user-facing error: the message names the file, key or value at fault.

    The CLI prints it on one line and exits non-zero, without a traceback.
    """


@dataclass(frozen=True)
class Drum:
    """The rigid circular drum, lab frame, SI.

    radius  : inner radius R (m)
    center  : (x, z) of the drum centre (m)
    omega   : angular velocity (rad/s), positive counter-clockwise
    gravity : gravity vector (m/s^2), normally (0, -9.81)
    """

    radius: float
    center: tuple[float, float] = (0.0, 0.0)
    omega: float = 0.0
    gravity: tuple[float, float] = (0.0, -9.81)

    @property
    def g(self) -> float:
        """Magnitude of gravity (m/s^2)."""
        return float(np.hypot(*self.gravity))

    @property
    def omega_rpm(self) -> float:
        """Rotation speed (rpm), rounded to 1e-9 rpm so that 10 rpm reads 10, not 9.999999999999998."""
        return round(float(self.omega * 60.0 / (2.0 * np.pi)), 9)


@dataclass(frozen=True)
class Frame:
    """One recorded instant of a trajectory, lab frame, SI.

    step             : time-step index
    time             : simulated time (s)
    position         : (N, 2) bead centres (m)
    velocity         : (N, 2) bead velocities of that step (m/s)
    angular_velocity : (N,) spins (rad/s, +CCW) or None when unknown
    """

    step: int
    time: float
    position: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray | None = None


@dataclass(frozen=True)
class Snapshot:
    """Per-bead values of one instantaneous frame (the paper's figure 7a, c, e).

    x, z : bead centres on the analysis axes (units of d)
    T    : per-bead granular temperature (g d)
    nu   : per-bead Voronoi volume fraction (-)
    q    : per-bead vorticity (sqrt(g/d))
    """

    x: np.ndarray
    z: np.ndarray
    T: np.ndarray
    nu: np.ndarray
    q: np.ndarray


@dataclass(frozen=True)
class Fields:
    """Coarse-grained fields on square cells of side d, analysis axes, paper units.

    Arrays on the grid have shape (nz, nx); ``x`` and ``z`` are the cell
    centres (units of d) with z = 0 on the free surface and z < 0 in the pile.
    Cells with no sample hold NaN (``count`` 0).

    vx, vz : mean drum-frame velocity (sqrt(g d))
    T      : granular temperature (g d)
    nu     : Voronoi volume fraction (-)
    q      : vorticity, q = dz vx - dx vz (sqrt(g/d))
    psi    : stream function, vx = dz psi, psi = 0 on the wall (d sqrt(g d))
    count  : number of samples (bead-frames) per cell
    phase  : 1 flowing (vx > threshold), 0 static, NaN outside
    theta_deg : free-surface slope used for the axes (degrees)
    origin_m  : lab position (m) of the analysis origin
    drum_radius_d : drum radius in units of d (wall at distance R from the centre)
    center_d  : drum centre on the analysis axes (units of d)
    variances : optional per-cell variances (name -> (nz, nx)) for error bars
    attrs     : everything else worth keeping (method choices, tallies)
    """

    x: np.ndarray
    z: np.ndarray
    vx: np.ndarray
    vz: np.ndarray
    T: np.ndarray
    nu: np.ndarray
    q: np.ndarray
    psi: np.ndarray
    count: np.ndarray
    phase: np.ndarray
    theta_deg: float
    omega_rpm: float
    d_mean_m: float
    g: float
    n_frames: int
    n_runs: int
    threshold: float = 0.2
    origin_m: tuple[float, float] = (0.0, 0.0)
    drum_radius_d: float = float("nan")
    center_d: tuple[float, float] = (0.0, 0.0)
    snapshot: Snapshot | None = None
    variances: Mapping[str, np.ndarray] = field(default_factory=dict)
    attrs: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ClosureResult:
    """Outcome of the closure analysis (SPEC section 6), paper units.

    K, nu_star (+ standard errors) : equation of state nu = nu* + K nu* T/(z cos theta)
    psi_bin   : centres of the logarithmic psi bins (d sqrt(g d))
    psi_edges : bin edges, len(psi_bin) + 1
    F, G      : count-weighted bin means of T and of q + K F'(psi) log T_ref
    F_count   : number of cells (count-weighted samples) per bin
    R2_F, R2_G: collapse quality (1 - weighted residual / weighted variance)
    scalars   : every other scalar (per-phase R2, null model, 1D fit constants,
                2D consistency errors, ...) -> NetCDF attributes and summary.json
    arrays    : other arrays, name -> (dims, values) with dims drawn from
                ("z", "x", "psi_bin", or a new dimension name)
    """

    K: float
    K_err: float
    nu_star: float
    nu_star_err: float
    psi_bin: np.ndarray
    psi_edges: np.ndarray
    F: np.ndarray
    G: np.ndarray
    F_count: np.ndarray
    R2_F: float
    R2_G: float
    scalars: Mapping[str, float] = field(default_factory=dict)
    arrays: Mapping[str, tuple[tuple[str, ...], np.ndarray]] = field(default_factory=dict)


@dataclass(frozen=True)
class Run:
    """One trajectory held in memory: the drum, the bead diameters and its frames.

    Anything with the attributes ``drum``, ``diameter`` and a ``frames()``
    method that returns a fresh iterator of :class:`Frame` can stand in for a
    Run (``drumflow.io`` returns such a reader for H5MD files, so frames
    stream from disk and can be read more than once).
    """

    drum: Drum
    diameter: np.ndarray
    frame_list: tuple[Frame, ...]

    def frames(self):
        return iter(self.frame_list)

    @property
    def n_frames(self) -> int:
        return len(self.frame_list)
